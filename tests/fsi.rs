//! Fluid–structure interaction (PHYSICS.md §2 "Fluid–structure interaction", thesis 4.8):
//! rigid bodies in the SPH CPU solver against analytic references — rest, Archimedes, the
//! pressure-doubling push of a plane wave, the linear piston relation for a driven plate,
//! Newton–Euler in free flight and on a pivot — and meshes turned into boundary particles.
//! Each test prints its measured figures.

mod common;

use common::parse;
use sphonic::geometry::{Mesh, V3, icosphere};
use sphonic::run::Outcome;
use sphonic::scene::Scene;
use sphonic::sim::Simulation;
use sphonic::sim::sph::SphSolver;

/// Steps a solver to `t_end`, calling `each` after every step.
fn step_to<const D: usize>(
    solver: &mut SphSolver<D>,
    t_end: f64,
    mut each: impl FnMut(&SphSolver<D>),
) {
    while solver.time() < t_end {
        solver
            .step()
            .unwrap_or_else(|e| panic!("diverged at t = {}: {e:?}", solver.time()));
        each(solver);
    }
}

/// 2-D air at rest in a closed box with a free body in the middle, for one wall model.
fn resting_body_scene(model: &str) -> Scene {
    parse(&format!(
        r#"
version = 1
method = "sph"
duration = 1.0
[sph]
dims = 2
spacing = 0.005
kappa = 1.3
viscosity = {{ alpha = 0.0, beta = 0.0 }}
domain = {{ min = [0.0, 0.0], max = [0.2, 0.2] }}
walls = {{ default = "dynamic" }}
[[sph.bodies]]
name = "block"
shape = {{ kind = "box", min = [0.08, 0.07], max = [0.12, 0.13] }}
density = 50
model = "{model}"
"#
    ))
}

/// Reference: a body in fluid at rest feels no net force, so it stays at rest.
/// Measure: its largest speed over 2000 steps; tolerance 1e-9 c0 (round-off only), for the
/// dynamic, Adami and Lennard-Jones body models.
#[test]
fn a_body_at_rest_in_resting_fluid_stays_at_rest() {
    for model in ["dynamic", "adami", "lennard-jones"] {
        let scene = resting_body_scene(model);
        let c0 = scene.medium.sound_speed;
        let mut solver = SphSolver::<2>::new(&scene);
        let mut worst = 0.0f64;
        for _ in 0..2000 {
            solver.step().expect("a resting box stays finite");
            let b = &solver.body_states()[0];
            worst = worst.max(V3::from(b.velocity).norm());
            worst = worst.max(V3::from(b.angular_velocity).norm() * 0.05);
        }
        println!("{model}: largest body speed over 2000 steps {worst:.3e} m/s");
        assert!(worst < 1e-9 * c0, "{model}: {worst:.3e} m/s");
    }
}

/// A 1 m air duct, piston at x = 0 (0.01 m/s, 0.1 ms ramp), a 2 cm plate of 5000 kg/m³
/// (100 kg/m²) at 0.5 m, free, for one body model.
fn plate_scene(model: &str, walls: &str) -> Scene {
    parse(&format!(
        r#"
version = 1
method = "sph"
duration = 0.0045
[sph]
dims = 1
spacing = 0.0025
kappa = 1.0
kernel = "cubic-spline"
viscosity = {{ alpha = 0.0, beta = 0.0 }}
cfl = 0.3
domain = {{ min = [0.0], max = [1.0] }}
walls = {{ default = "{walls}" }}
piston = {{ face = "x-min", motion = {{ kind = "constant", velocity = 0.01, ramp = 0.0001 }} }}
[[sph.bodies]]
name = "plate"
shape = {{ kind = "box", min = [0.5], max = [0.52] }}
density = 5000
model = "{model}"
"#
    ))
}

/// Reference: a plane step p' = ρ0 c0 u0 meeting a heavy plate reflects (nearly) whole, so
/// the plate's face carries 2 p' and it starts at a0 = 2 p' A / m; its own motion radiates
/// 2 ρ0 c0 V off that, so V = (p'/ρ0 c0)(1 − exp(−t/τ)), τ = m / (2 ρ0 c0 A) = 0.12 s here.
/// Measure: the plate's velocity gain from 0.4 ms after the front's arrival to 2.6 ms after
/// (before any reflection returns), over the gain that law gives, times a0 — the initial
/// acceleration the run implies; tolerance 5 % for the dynamic and Adami body models.
/// A Lennard-Jones face takes its force as impacts of the nearest fluid particle, and that
/// particle, with no neighbours across the gap, is pushed by the one-sided (truncated)
/// SPH gradient of its own pressure, which over-reads the wall pressure: measured +7.7 %,
/// so it is held to 10 % as a regression bound on a known bias, not a pass. With dynamic
/// walls the fluid,
/// the plate and the walls' impulse conserve momentum: the residual relative to the
/// plate's momentum must stay below 1e-9.
#[test]
fn a_plate_in_a_tube_takes_twice_the_incident_pressure() {
    for model in ["dynamic", "adami", "lennard-jones"] {
        let scene = plate_scene(model, "dynamic");
        let (rho0, c0, u0) = (scene.medium.density, scene.medium.sound_speed, 0.01);
        let mut solver = SphSolver::<1>::new(&scene);
        let p0 = solver.momentum_budget();
        let start = p0.0[0] + p0.1[0] + p0.2[0];
        let arrival = 0.5 / c0 + 0.05e-3;
        let (t1, t2) = (arrival + 0.4e-3, arrival + 2.6e-3);
        let mut v1 = None;
        let mut residual = 0.0f64;
        let mut plate_momentum = 0.0f64;
        step_to(&mut solver, t2, |s| {
            let b = &s.body_states()[0];
            if v1.is_none() && s.time() >= t1 {
                v1 = Some((s.time(), b.velocity[0]));
            }
            let (fluid, body, walls) = s.momentum_budget();
            residual = residual.max((fluid[0] + body[0] + walls[0] - start).abs());
            plate_momentum = plate_momentum.max(body[0].abs());
        });
        let (t1, v1) = v1.expect("the run passed t1");
        let (t2, v2) = (solver.time(), solver.body_states()[0].velocity[0]);
        let mass = solver.body_states()[0].mass;
        let (got, want) =
            implied_acceleration(rho0, c0, u0, mass, 1.0, arrival, (t1, v1), (t2, v2));
        let err = got / want - 1.0;
        let conservation = residual / plate_momentum;
        println!(
            "{model}: plate acceleration {got:.5e} m/s² against 2p'A/m = {want:.5e} \
             ({:+.2} %); momentum residual / plate momentum {conservation:.2e}",
            100.0 * err
        );
        let tolerance = if model == "lennard-jones" { 0.10 } else { 0.05 };
        assert!(err.abs() < tolerance, "{model}: {:+.2} %", 100.0 * err);
        assert!(
            conservation < 1e-9,
            "{model}: momentum residual {residual:.3e} against plate {plate_momentum:.3e}"
        );
    }
}

/// The initial acceleration a0 = 2 p' A / m a plate's velocity gain from (t1, v1) to
/// (t2, v2) implies under V = (p'/ρ0 c0)(1 − exp(−(t − arrival)/τ)), τ = m / (2 ρ0 c0 A),
/// and a0 itself: (implied, a0).
#[allow(clippy::too_many_arguments)]
fn implied_acceleration(
    rho0: f64,
    c0: f64,
    u0: f64,
    mass: f64,
    area: f64,
    arrival: f64,
    (t1, v1): (f64, f64),
    (t2, v2): (f64, f64),
) -> (f64, f64) {
    let want = 2.0 * rho0 * c0 * u0 * area / mass;
    let tau = mass / (2.0 * rho0 * c0 * area);
    let law = u0 * ((-(t1 - arrival) / tau).exp() - (-(t2 - arrival) / tau).exp());
    (want * (v2 - v1) / law, want)
}

/// The same in the bundled 3-D tube (scenes/sph-plate-in-tube-3d.toml): a plate spanning a
/// 10 × 10 particle cross-section between mirror-corner walls, where most of the plate's
/// particles are within a kernel of a wall. The plate's particles have mirror images like
/// the fluid's, so a plate particle meets the fluid's images where the fluid meets the
/// plate's (without them the plate read −29 %; with the fluid's images but not its own,
/// +11 %). Reference and measure as above, from 0.3 ms to 0.9 ms after the front
/// (τ = 29 ms here); tolerance 5 %.
#[test]
fn the_bundled_plate_in_tube_3d_takes_twice_the_incident_pressure() {
    let scene = common::bundled("sph-plate-in-tube-3d.toml");
    let (rho0, c0, u0, area) = (
        scene.medium.density,
        scene.medium.sound_speed,
        0.05,
        0.04 * 0.04,
    );
    let arrival = 0.2 / c0 + 0.05e-3;
    let (t1, t2) = (arrival + 0.3e-3, arrival + 0.9e-3);
    let mut solver = SphSolver::<3>::new(&scene);
    let mut v1 = None;
    step_to(&mut solver, t2, |s| {
        if v1.is_none() && s.time() >= t1 {
            v1 = Some((s.time(), s.body_states()[0].velocity[0]));
        }
    });
    let b = &solver.body_states()[0];
    let (got, want) = implied_acceleration(
        rho0,
        c0,
        u0,
        b.mass,
        area,
        arrival,
        v1.expect("the run passed t1"),
        (solver.time(), b.velocity[0]),
    );
    let err = got / want - 1.0;
    println!(
        "3-D plate in tube: implied a0 {got:.4} m/s² against 2p'A/m = {want:.4} ({:+.2} %)",
        100.0 * err
    );
    assert!(err.abs() < 0.05, "{:+.2} %", 100.0 * err);
}

/// Reference: a plate driven at u radiates the linear piston's plane wave, p' = ρ0 c0 u ahead
/// of it and −ρ0 c0 u behind (PHYSICS.md §4). Measure: the mean pressure at 0.3 m and 0.7 m
/// (the plate at 0.5 m moving +x at 0.01 m/s) on the plateau; tolerance 2 %.
#[test]
fn a_driven_plate_radiates_the_linear_piston_pressure() {
    let scene = parse(
        r#"
version = 1
method = "sph"
duration = 0.0011
[sph]
dims = 1
spacing = 0.0025
kappa = 1.0
kernel = "cubic-spline"
viscosity = { alpha = 0.0, beta = 0.0 }
cfl = 0.3
domain = { min = [0.0], max = [1.0] }
walls = { default = "mirror" }
[[sph.bodies]]
name = "cone"
shape = { kind = "box", min = [0.49], max = [0.51] }
constraint = { kind = "prescribed", axis = [1.0], motion = { kind = "constant", velocity = 0.01, ramp = 0.0001 } }
[[probes]]
name = "behind"
at = 0.3
[[probes]]
name = "ahead"
at = 0.7
[output]
sample_rate = 200000
"#,
    );
    let (rec, summary) = common::run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let (rho0, c0) = (scene.medium.density, scene.medium.sound_speed);
    let want = rho0 * c0 * 0.01;
    // The fronts pass the probes at 0.19 m / c0 (+ the ramp); the plateau holds after.
    let t0 = 0.19 / c0 + 3e-4;
    for (i, sign, name) in [(0, -1.0, "behind"), (1, 1.0, "ahead")] {
        let v: Vec<f64> = rec
            .frames
            .iter()
            .filter(|f| f.time >= t0)
            .map(|f| f.values[i].pressure)
            .collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let err = mean / (sign * want) - 1.0;
        println!(
            "driven plate, {name}: p' = {mean:+.4} Pa against {:+.4} Pa ({:+.2} %)",
            sign * want,
            100.0 * err
        );
        assert!(err.abs() < 0.02, "{name}: {:+.2} %", 100.0 * err);
    }
}

/// Reference: Archimedes — a floating box of density ρ_b and height H settles where the
/// water it displaces weighs what it does: draft d = (ρ_b/ρ_w) H. Measure: the mean draft
/// over the last 0.6 s of 1.5 s (the water level from the fluid's volume Σ m/ρ with the
/// body's submerged part added; the heave oscillation averages out); tolerance 3 %.
#[test]
fn a_floating_box_settles_at_the_archimedes_draft() {
    let scene = parse(
        r#"
version = 1
method = "sph"
duration = 1.5
[medium]
kind = "tait"
density = 1000.0
sound_speed = 20.0
[sph]
dims = 2
spacing = 0.005
kappa = 1.3
viscosity = { alpha = 0.1, beta = 0.0 }
cfl = 0.3
gravity = [0.0, -9.81]
domain = { min = [0.0, 0.0], max = [0.4, 0.3] }
walls = { default = "adami" }
fill = [{ min = [0.0, 0.0], max = [0.4, 0.15] }]
[[sph.bodies]]
name = "box"
shape = { kind = "box", min = [0.15, 0.13], max = [0.25, 0.19] }
density = 500
model = "adami"
"#,
    );
    let (tank, width, height, ratio) = (0.4, 0.1, 0.06, 0.5);
    let want = ratio * height;
    let mut solver = SphSolver::<2>::new(&scene);
    let (mut bottom, mut volume, mut n) = (0.0, 0.0, 0.0);
    step_to(&mut solver, scene.duration(), |s| {
        if s.time() > 0.9 {
            bottom += s.body_states()[0].position[1] - height / 2.0;
            volume += s.fluid_volume();
            n += 1.0;
        }
    });
    let (bottom, volume) = (bottom / n, volume / n);
    // Level L = (V + w d) / W with d = L − bottom, solved for d.
    let draft = (volume / tank - bottom) / (1.0 - width / tank);
    let err = draft / want - 1.0;
    println!(
        "floating box: mean draft {draft:.5} m against Archimedes {want:.5} m ({:+.2} %)",
        100.0 * err
    );
    assert!(err.abs() < 0.03, "{:+.2} %", 100.0 * err);
}

/// 3-D space with a little (slow, so a long fixed step suits it) liquid in a far corner, for
/// bodies in free flight.
fn empty_scene(body: &str, gravity: &str) -> Scene {
    parse(&format!(
        r#"
version = 1
method = "sph"
duration = 1.0
[medium]
kind = "tait"
density = 1000.0
sound_speed = 5.0
[sph]
dims = 3
spacing = 0.02
dt = 1e-4
gravity = {gravity}
domain = {{ min = [0.0, 0.0, 0.0], max = [0.6, 0.6, 0.6] }}
walls = {{ default = "dynamic" }}
fill = [{{ min = [0.0, 0.0, 0.0], max = [0.04, 0.04, 0.04] }}]
[[sph.bodies]]
{body}
"#
    ))
}

/// Reference: with no fluid near it a free body falls as x0 + g t²/2 (the leapfrog is exact
/// for constant acceleration) and spins torque-free: its world angular momentum stays
/// constant and its kinetic energy too, however it tumbles (ω × Iω acts through I_w).
/// Measure: position error over 0.2 s (tolerance 1e-9 m); relative drift of |L| (1e-12)
/// and of the energy (1e-4) over 3000 steps of a box with three different moments spun
/// about a skew axis.
#[test]
fn free_bodies_follow_newton_euler() {
    let scene = empty_scene(
        r#"name = "stone"
shape = { kind = "box", min = [0.25, 0.2, 0.25], max = [0.35, 0.4, 0.55] }
density = 2000
angular_velocity = [3.0, 1.0, 2.0]"#,
        "[0.0, 0.0, -9.81]",
    );
    let mut solver = SphSolver::<3>::new(&scene);
    let first = solver.body_states()[0].clone();
    let inertia = {
        // Box 0.1 × 0.2 × 0.3 m: I = M (b² + c²)/12 ...
        let m = first.mass;
        let (a, b, c) = (0.1f64, 0.2f64, 0.3f64);
        [
            m * (b * b + c * c) / 12.0,
            m * (a * a + c * c) / 12.0,
            m * (a * a + b * b) / 12.0,
        ]
    };
    let energy = |s: &sphonic::sim::BodyState| -> (f64, f64) {
        // L and E in the body frame: rotate ω back by the orientation.
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            s.orientation[3],
            s.orientation[0],
            s.orientation[1],
            s.orientation[2],
        ));
        let w = q.inverse() * V3::from(s.angular_velocity);
        let l = V3::new(inertia[0] * w.x, inertia[1] * w.y, inertia[2] * w.z);
        (l.norm(), 0.5 * w.dot(&l))
    };
    let (l0, e0) = energy(&first);
    let (mut l_drift, mut e_drift) = (0.0f64, 0.0f64);
    let mut fall_error = 0.0f64;
    step_to(&mut solver, 0.2, |s| {
        let b = &s.body_states()[0];
        let (l, e) = energy(b);
        l_drift = l_drift.max((l / l0 - 1.0).abs());
        e_drift = e_drift.max((e / e0 - 1.0).abs());
        let t = s.time();
        fall_error =
            fall_error.max((b.position[2] - (first.position[2] - 0.5 * 9.81 * t * t)).abs());
    });
    println!(
        "free flight: fall error {fall_error:.3e} m; |L| drift {l_drift:.3e}; energy drift {e_drift:.3e}"
    );
    assert!(fall_error < 1e-9, "{fall_error:.3e} m");
    assert!(l_drift < 1e-12, "{l_drift:.3e}");
    assert!(e_drift < 1e-4, "{e_drift:.3e}");
}

/// Reference: a rigid pendulum on a pivot swings with T = 2π √(I_p / (M g l)) at small
/// amplitude (I_p about the pivot, l from the pivot to the centre of mass).
/// Measure: the period from the upward zero crossings of the angular velocity over 3
/// swings, set going at 0.05 rad amplitude; tolerance 0.2 %.
#[test]
fn a_body_on_a_pivot_swings_at_the_pendulum_period() {
    let scene = parse(
        r#"
version = 1
method = "sph"
duration = 3.0
[medium]
kind = "tait"
density = 1000.0
sound_speed = 5.0
[sph]
dims = 2
spacing = 0.01
dt = 2e-4
gravity = [0.0, -9.81]
domain = { min = [0.0, 0.0], max = [1.0, 1.0] }
walls = { default = "dynamic" }
fill = [{ min = [0.0, 0.0], max = [0.03, 0.03] }]
[[sph.bodies]]
name = "bob"
shape = { kind = "box", min = [0.45, 0.3], max = [0.55, 0.4] }
density = 1000
angular_velocity = [0.2]
constraint = { kind = "pivot", pivot = [0.5, 0.8] }
"#,
    );
    let (m, a, l) = (1000.0 * 0.01, 0.1f64, 0.45);
    let ip = m * (a * a + a * a) / 12.0 + m * l * l;
    let omega = (m * 9.81 * l / ip).sqrt();
    let want = 2.0 * std::f64::consts::PI / omega;
    let mut solver = SphSolver::<2>::new(&scene);
    let mut crossings = Vec::new();
    let mut prev = solver.body_states()[0].angular_velocity[2];
    step_to(&mut solver, 3.2 * want, |s| {
        let w = s.body_states()[0].angular_velocity[2];
        if prev < 0.0 && w >= 0.0 {
            // Linear between the steps.
            crossings.push(s.time() - 2e-4 * w / (w - prev));
        }
        prev = w;
    });
    assert!(crossings.len() >= 3, "{crossings:?}");
    let got = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    let err = got / want - 1.0;
    println!(
        "pendulum: period {got:.5} s against {want:.5} s ({:+.3} %)",
        100.0 * err
    );
    assert!(err.abs() < 0.002, "{:+.3} %", 100.0 * err);
}

fn write_binary_stl(path: &std::path::Path, mesh: &Mesh) {
    let triangles: Vec<stl_io::Triangle> = mesh
        .triangles
        .iter()
        .map(|t| {
            let v = t.map(|k| mesh.vertices[k]);
            let n = (v[1] - v[0]).cross(&(v[2] - v[0])).normalize();
            stl_io::Triangle {
                normal: stl_io::Normal::new([n.x as f32, n.y as f32, n.z as f32]),
                vertices: v.map(|p| stl_io::Vertex::new([p.x as f32, p.y as f32, p.z as f32])),
            }
        })
        .collect();
    let mut f = std::fs::File::create(path).unwrap();
    stl_io::write_stl(&mut f, triangles.iter()).unwrap();
}

fn ascii_stl(mesh: &Mesh) -> String {
    let mut s = String::from("solid sphere\n");
    for t in &mesh.triangles {
        let v = t.map(|k| mesh.vertices[k]);
        let n = (v[1] - v[0]).cross(&(v[2] - v[0])).normalize();
        s += &format!("facet normal {} {} {}\n outer loop\n", n.x, n.y, n.z);
        for p in v {
            s += &format!("  vertex {} {} {}\n", p.x, p.y, p.z);
        }
        s += " endloop\nendfacet\n";
    }
    s + "endsolid sphere\n"
}

fn obj(mesh: &Mesh) -> String {
    let mut s = String::from("# unit sphere\n");
    for v in &mesh.vertices {
        s += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    for t in &mesh.triangles {
        s += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}

/// Reference: a unit sphere. A level-3 icosphere (1280 triangles) written as binary STL,
/// ASCII STL and OBJ reads back into the same closed mesh; its Eq. 113 surface samples at
/// spacing 0.05 m carry normals within 8° of radial (dot > 0.99) and number area / s²
/// within 5 %; its volume is 4π/3 within 2 % (the facets cut inside the sphere).
#[test]
fn sphere_meshes_become_outward_boundary_particles() {
    let sphere = icosphere(V3::zeros(), 1.0, 3);
    let dir = tempfile::tempdir().unwrap();
    write_binary_stl(&dir.path().join("sphere.stl"), &sphere);
    std::fs::write(dir.path().join("ascii.stl"), ascii_stl(&sphere)).unwrap();
    std::fs::write(dir.path().join("sphere.obj"), obj(&sphere)).unwrap();
    for name in ["sphere.stl", "ascii.stl", "sphere.obj"] {
        let bytes = std::fs::read(dir.path().join(name)).unwrap();
        let mesh = Mesh::parse(&bytes, name, 1.0, V3::zeros()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(mesh.triangles.len(), 1280, "{name}");
        let volume = mesh.mass_properties().volume;
        let spacing = 0.05;
        let samples = mesh.surface_samples(spacing);
        let worst = samples
            .iter()
            .map(|(x, n)| n.dot(&x.normalize()))
            .fold(f64::INFINITY, f64::min);
        let estimate = mesh.area() / (spacing * spacing);
        let count_err = samples.len() as f64 / estimate - 1.0;
        let volume_err = volume / (4.0 / 3.0 * std::f64::consts::PI) - 1.0;
        println!(
            "{name}: {} samples against area/s² = {estimate:.0} ({:+.2} %), worst normal·radial \
             {worst:.5}, volume {:+.2} %",
            samples.len(),
            100.0 * count_err,
            100.0 * volume_err
        );
        assert!(worst > 0.99, "{name}: {worst}");
        assert!(
            count_err.abs() < 0.05,
            "{name}: {:+.2} %",
            100.0 * count_err
        );
        assert!(
            volume_err.abs() < 0.02,
            "{name}: {:+.2} %",
            100.0 * volume_err
        );
    }
}

/// A scene file names a mesh beside it: the scene loads with the mesh inline (so the
/// recorded scene holds the geometry) and the body's boundary particles carry outward normals.
/// Bad meshes are refused naming the field and the problem.
#[test]
fn mesh_bodies_load_from_scene_files_and_bad_meshes_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = icosphere(V3::new(0.5, 0.5, 0.5), 0.1, 2);
    write_binary_stl(&dir.path().join("ball.stl"), &sphere);
    let text = r#"
version = 1
method = "sph"
duration = 0.0001
[sph]
dims = 3
spacing = 0.02
domain = { min = [0.0, 0.0, 0.0], max = [1.0, 1.0, 1.0] }
walls = { default = "mirror" }
[[sph.bodies]]
name = "ball"
shape = { kind = "mesh", path = "ball.stl" }
density = 100
"#;
    let path = dir.path().join("scene.toml");
    std::fs::write(&path, text).unwrap();
    let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert!(scene.to_json().contains("\"triangles\""));
    let solver = SphSolver::<3>::new(&scene);
    let ball = &solver.body_states()[0];
    let volume = 4.0 / 3.0 * std::f64::consts::PI * 0.001;
    println!(
        "mesh ball: mass {:.4} kg against ρ V = {:.4} kg (the facets cut inside)",
        ball.mass,
        100.0 * volume
    );
    assert!((ball.mass / (100.0 * volume) - 1.0).abs() < 0.05);
    let n_fluid = solver.particle_counts().fluid;
    assert!(n_fluid > 0);

    // Open, inverted, millimetres without a scale, and a text scene naming a file.
    let mut open = sphere.clone();
    open.triangles.pop();
    write_binary_stl(&dir.path().join("open.stl"), &open);
    let mut inverted = sphere.clone();
    for t in &mut inverted.triangles {
        t.swap(1, 2);
    }
    write_binary_stl(&dir.path().join("inverted.stl"), &inverted);
    let mut big = sphere.clone();
    for v in &mut big.vertices {
        *v *= 1000.0;
    }
    write_binary_stl(&dir.path().join("mm.stl"), &big);
    for (file, want) in [
        ("open.stl", "not closed"),
        ("inverted.stl", "point inward"),
        ("mm.stl", "scale = 0.001"),
        ("missing.stl", "cannot read"),
        ("ball.wav", "must end in .stl or .obj"),
    ] {
        if file == "ball.wav" {
            std::fs::write(dir.path().join(file), b"RIFF").unwrap();
        }
        std::fs::write(&path, text.replace("ball.stl", file)).unwrap();
        let err = Scene::load(&path).unwrap_err().to_string();
        println!("{file}: {err}");
        assert!(
            err.contains("sph.bodies[0].shape") && err.contains(want),
            "{file}: {err}"
        );
    }
    let err = Scene::parse(text, sphonic::scene::Format::Toml)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sph.bodies[0].shape.path") && err.contains("triangles"),
        "{err}"
    );
    // A fine mesh on a fine lattice would take too long to turn into particles.
    write_binary_stl(
        &dir.path().join("fine.stl"),
        &icosphere(V3::new(0.5, 0.5, 0.5), 0.1, 5),
    );
    std::fs::write(
        &path,
        text.replace("ball.stl", "fine.stl")
            .replace("spacing = 0.02", "spacing = 0.002"),
    )
    .unwrap();
    let err = Scene::load(&path).unwrap_err().to_string();
    println!("fine.stl: {err}");
    assert!(
        err.contains("sph.bodies[0].shape") && err.contains("too long"),
        "{err}"
    );
}
