//! The SPH reference solver (sph-cpu) against analytic references (PHYSICS.md §2, §4):
//! the piston step (Eq. 116–125) and its reflection, the smoothing-length study, resting
//! boxes per wall model, energy conservation. Each test prints its measured figures.

mod common;

use common::{acoustic_energy, bundled, crossing, mean_between, parse, run_in_memory};
use sphonic::run::Outcome;
use sphonic::sink::memory::MemorySink;

/// Runs the bundled 1-D piston at the given kappa; returns (c from plateau, c from arrival,
/// plateau / (ρ0 c0 u0), reflected plateau / (2 ρ0 c0 u0)).
fn piston_figures(kappa: f64) -> (f64, f64, f64, f64) {
    piston_figures_with(kappa, "mirror")
}

/// `piston_figures` with every face (the piston's included) of the given wall model.
fn piston_figures_with(kappa: f64, walls: &str) -> (f64, f64, f64, f64) {
    let text = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replace("kappa = 1.0", &format!("kappa = {kappa}"))
        .replace("default = \"mirror\"", &format!("default = \"{walls}\""));
    let scene = parse(&text);
    let (rec, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded, "kappa {kappa} {walls}");
    let (rho0, c0, u0) = (scene.medium.density, scene.medium.sound_speed, 0.01);
    let ramp = 2e-4;
    // Probes: 0 quarter (0.25 m), 1 middle, 2 three-quarters, 3 near-end (0.98 m).
    let plateau = mean_between(&rec, 1, 0.5 / c0 + ramp + 3e-4, 1.5 / c0 - 1e-4);
    let half = 0.5 * rho0 * c0 * u0;
    let arrival = 0.5 / (crossing(&rec, 2, half) - crossing(&rec, 0, half));
    let reflected = mean_between(&rec, 3, 1.02 / c0 + ramp + 3e-4, scene.duration());
    (
        plateau / (rho0 * u0),
        arrival,
        plateau / (rho0 * c0 * u0),
        reflected / (2.0 * rho0 * c0 * u0),
    )
}

/// Reference: a piston at u0 drives p' = ρ0 c0 u0 at c0, doubled on reflection (Eq. 116–125).
/// Measure: c from the plateau (Eq. 125) and from the half-height arrival times at 0.25 and
/// 0.75 m; the plateau at 0.5 m; the reflected plateau at 0.98 m. Tolerances: 1 % (speeds),
/// 2 % (plateau), 3 % (reflection), at kappa = 1 and 2, cubic spline, mirror walls.
#[test]
fn piston_step_travels_at_c0_and_doubles_on_reflection() {
    let c0 = bundled("sph-piston-1d.toml").medium.sound_speed;
    for kappa in [1.0, 2.0] {
        let (c_plateau, c_arrival, plateau, reflected) = piston_figures(kappa);
        let (e1, e2) = ((c_plateau - c0) / c0, (c_arrival - c0) / c0);
        println!(
            "kappa {kappa}: c(plateau) {c_plateau:.3} m/s ({:+.3} %), c(arrival) {c_arrival:.3} m/s ({:+.3} %), \
             plateau {:.4} × ρ0c0u0, reflected {:.4} × 2ρ0c0u0",
            e1 * 100.0,
            e2 * 100.0,
            plateau,
            reflected
        );
        assert!(
            e1.abs() < 0.01,
            "kappa {kappa}: plateau wave speed off by {:.3} %",
            e1 * 100.0
        );
        assert!(
            e2.abs() < 0.01,
            "kappa {kappa}: arrival wave speed off by {:.3} %",
            e2 * 100.0
        );
        assert!(
            (plateau - 1.0).abs() < 0.02,
            "kappa {kappa}: plateau {plateau:.4} × ρ0c0u0"
        );
        assert!(
            (reflected - 1.0).abs() < 0.03,
            "kappa {kappa}: reflected plateau {reflected:.4} × 2ρ0c0u0"
        );
    }
}

/// Reference: the thesis' h study (Fig. 6.9/6.10): wave-speed error of the cubic spline in
/// 1-D against kappa = h / s is smallest near integer kappa and largest near half-integers.
/// Measure: |c(arrival) − c0| / c0 of the bundled 1-D piston for kappa = 0.5 .. 3 in steps
/// of 0.25. Expect: each integer kappa's error below that of its neighbouring half-integers
/// (1 < 1.5, 2 < 1.5, 2 < 2.5, 3 < 2.5). At kappa = 0.5 the support (2h) equals the spacing,
/// so no particle has a neighbour and nothing propagates: the error is 100 %.
#[test]
fn smoothing_length_study_favours_integer_kappa() {
    let c0 = bundled("sph-piston-1d.toml").medium.sound_speed;
    let mut errors = Vec::new();
    for i in 0..11 {
        let kappa = 0.5 + 0.25 * i as f64;
        let err = if i == 0 {
            1.0
        } else {
            let (_, c_arrival, _, _) = piston_figures(kappa);
            ((c_arrival - c0) / c0).abs()
        };
        println!("kappa {kappa:.2}: wave-speed error {:.3} %", err * 100.0);
        errors.push((kappa, err));
    }
    let e = |k: f64| errors.iter().find(|(x, _)| (x - k).abs() < 1e-9).unwrap().1;
    for (int, half) in [(1.0, 1.5), (2.0, 1.5), (2.0, 2.5), (3.0, 2.5)] {
        assert!(
            e(int) < e(half),
            "kappa {int}: error {:.3} % is not below kappa {half}'s {:.3} %",
            e(int) * 100.0,
            e(half) * 100.0
        );
    }
}

/// A closed box at 2.5 mm spacing, kappa 1.3, run for exactly 2000 fixed steps of
/// 0.3 h / c0, with diagnostics at 20 kHz; `extra` adds probes or excitations.
struct BoxSetup<'a> {
    dims: usize,
    min: &'a str,
    max: &'a str,
    walls: &'a str,
    pressure: &'a str,
    density: &'a str,
    extra: &'a str,
}

fn box_scene(b: &BoxSetup) -> sphonic::scene::Scene {
    let spacing = 0.0025;
    let dt = 0.3 * 1.3 * spacing / 343.25;
    parse(&format!(
        r#"
version = 1
method = "sph"
duration = {duration}
[sph]
dims = {dims}
spacing = {spacing}
kappa = 1.3
pressure = "{pressure}"
density = "{density}"
dt = {dt}
domain = {{ min = {min}, max = {max} }}
walls = {{ default = "{walls}" }}
{extra}
[output]
diagnostics_rate = 20000
sample_rate = 20000
"#,
        duration = 2000.0 * dt,
        dims = b.dims,
        pressure = b.pressure,
        density = b.density,
        min = b.min,
        max = b.max,
        walls = b.walls,
        extra = b.extra,
    ))
}

fn resting_box(
    dims: usize,
    walls: &str,
    pressure: &str,
    density: &str,
) -> (MemorySink, sphonic::run::RunSummary, f64) {
    let (min, max, probe) = match dims {
        2 => ("[0.0, 0.0]", "[0.1, 0.1]", "[0.002, 0.002]"),
        _ => (
            "[0.0, 0.0, 0.0]",
            "[0.03, 0.03, 0.03]",
            "[0.002, 0.002, 0.002]",
        ),
    };
    let extra = format!("[[probes]]\nname = \"corner\"\nat = {probe}");
    let scene = box_scene(&BoxSetup {
        dims,
        min,
        max,
        walls,
        pressure,
        density,
        extra: &extra,
    });
    let (rec, s) = run_in_memory(&scene);
    let max_v = rec
        .diagnostics
        .iter()
        .map(|d| d.figures["max_speed_over_c0"].as_f64().unwrap())
        .fold(0.0, f64::max);
    (rec, s, max_v)
}

/// Reference: a closed box of uniform gas at rest stays at rest. Setup: gauge pressure with
/// summation density, so the density is rebuilt from positions every step and any hole in a
/// wall's support shows as a pressure deficit. Measure: max |v| / c0 over 2000 steps.
/// Tolerance: 1e-4, for dynamic, corner-patched mirror and Adami walls, in 2-D and 3-D.
#[test]
fn resting_box_stays_at_rest_with_complete_walls() {
    for dims in [2, 3] {
        for walls in ["dynamic", "mirror-corner", "adami"] {
            let (rec, s, max_v) = resting_box(dims, walls, "gauge", "summation");
            let corner = rec
                .frames
                .iter()
                .map(|f| f.values[0].pressure.abs())
                .fold(0.0, f64::max);
            println!(
                "{dims}-D {walls}: {} steps, max |v|/c0 = {max_v:.3e}, max |p'| at the corner probe {corner:.3e} Pa",
                s.steps
            );
            assert_eq!(s.outcome, Outcome::Succeeded, "{dims}-D {walls}");
            assert!(s.steps >= 2000);
            assert!(
                max_v < 1e-4,
                "{dims}-D {walls}: max |v|/c0 = {max_v:.3e} ≥ 1e-4"
            );
        }
    }
}

/// Reference: thesis Fig. 6.15: plain mirror walls leave the kernel support empty beyond a
/// corner, so corner particles lose density and pressure. Measure: the most negative p' at
/// a probe one spacing from the corner, against the complete-wall runs (< 1e-6 Pa above).
/// Expect: a loss of more than 100 Pa (0.1 % of p0) in 2-D and 3-D, and motion.
#[test]
fn plain_mirror_walls_lose_pressure_at_corners() {
    for dims in [2, 3] {
        let (rec, s, max_v) = resting_box(dims, "mirror", "gauge", "summation");
        let loss = -rec
            .frames
            .iter()
            .map(|f| f.values[0].pressure)
            .fold(0.0, f64::min);
        println!(
            "{dims}-D plain mirror: corner pressure loss {loss:.1} Pa, max |v|/c0 = {max_v:.3e}, {} after {} steps",
            s.outcome.name(),
            s.steps
        );
        assert!(
            loss > 100.0,
            "{dims}-D: corner pressure loss only {loss:.3e} Pa"
        );
        assert!(
            max_v > 1e-4,
            "{dims}-D: the corner should set the gas moving, max |v|/c0 = {max_v:.3e}"
        );
    }
}

/// Reference: the gauge form (Eq. 126) is exact at full support; absolute pressure puts
/// p0 ≈ 1e5 Pa behind every lattice imperfection. Finding: in 2-D a square lattice under
/// absolute pressure is unstable even in f64 (roundoff grows to a flow of several % of c0
/// within 2000 steps: the lattice rearranges), while the gauge form keeps it at rest to
/// roundoff. Measure: max |v| / c0, dynamic walls, continuity density.
#[test]
fn absolute_pressure_destabilises_a_resting_square_lattice() {
    let (_, _, gauge) = resting_box(2, "dynamic", "gauge", "continuity");
    let (_, _, absolute) = resting_box(2, "dynamic", "absolute", "continuity");
    println!("resting 2-D box, 2000 steps: max |v|/c0 gauge {gauge:.3e}, absolute {absolute:.3e}");
    assert!(gauge < 1e-12, "gauge: {gauge:.3e}");
    assert!(
        absolute > 1e-3,
        "absolute pressure stayed at rest ({absolute:.3e}); the finding no longer holds"
    );
}

fn closed_box_energy(dims: usize, walls: &str, pressure: &str) -> (f64, u64) {
    let (min, max, c) = match dims {
        1 => ("[0.0]", "[0.2]", "[0.1]"),
        _ => ("[0.0, 0.0]", "[0.1, 0.1]", "[0.05, 0.05]"),
    };
    let extra = format!(
        "[[excitation]]\nkind = \"pressure-pulse\"\ncenter = {c}\namplitude = 100.0\nwidth = 0.01"
    );
    let scene = box_scene(&BoxSetup {
        dims,
        min,
        max,
        walls,
        pressure,
        density: "continuity",
        extra: &extra,
    });
    let (rec, s) = run_in_memory(&scene);
    assert_eq!(s.outcome, Outcome::Succeeded);
    let d = &rec.diagnostics;
    let e0 = scene.medium.pressure / ((scene.medium.gamma - 1.0) * scene.medium.density);
    // Total energy: kinetic + internal (stored is relative to e0; add the rest state back).
    let total = |k: usize| d[k].total_energy + d[k].mass * e0;
    let drift = (0..d.len())
        .map(|k| ((total(k) - total(0)) / total(0)).abs())
        .fold(0.0, f64::max);
    (drift, s.steps)
}

/// Reference: without viscosity the SPH equations conserve kinetic + internal energy.
/// Measure: largest |E(t) − E(0)| / E(0) over 2000 steps of a 100 Pa pulse in a closed box
/// with mirror walls (1-D; corner-patched in 2-D), gauge and absolute pressure in 1-D, and
/// the lattice first-principle wall in 1-D (absolute pressure). Tolerance: 1e-6.
#[test]
fn closed_box_conserves_energy_without_viscosity() {
    for (dims, walls, pressure) in [
        (1, "mirror", "gauge"),
        (1, "mirror", "absolute"),
        (2, "mirror-corner", "gauge"),
        (1, "first-principle-lattice", "absolute"),
    ] {
        let (drift, steps) = closed_box_energy(dims, walls, pressure);
        println!(
            "{dims}-D {walls} {pressure}: relative energy drift {drift:.3e} over {steps} steps"
        );
        assert!(steps >= 2000);
        assert!(
            drift < 1e-6,
            "{dims}-D {walls} {pressure}: energy drift {drift:.3e} ≥ 1e-6"
        );
    }
}

/// Reference: the exact Riemann solution of Sod's problem (PHYSICS.md §4; Toro ch. 4).
/// Measure: L1 error of the density along /lines/tube at t = 0.2, relative to the exact
/// profile's L1 norm, bundled scene (400 particles on the dense side, α = 1, β = 2).
/// Tolerance: 5 %.
#[test]
fn sod_shock_tube_matches_the_riemann_solution() {
    let scene = bundled("sph-sod-1d.toml");
    let l1 = sod_l1(&scene, "fixed h");
    assert!(
        l1 < 0.05,
        "density L1 error {:.3} % exceeds 5 %",
        l1 * 100.0
    );
}

/// Reference: the exact Riemann solution, as above, with variable h (Eq. 92: h = κ (m/ρ)^(1/d)
/// per particle, pairs at h̄_ab): the rarefied side keeps its neighbours, the shocked gas
/// its resolution. Measure: the same density L1 at t = 0.2.
/// Tolerance: 5 % (as for fixed h), and below fixed h's error (the resolution it buys).
#[test]
fn sod_shock_tube_with_variable_h_matches_the_riemann_solution() {
    let fixed = bundled("sph-sod-1d.toml");
    let text = std::fs::read_to_string(common::repo("scenes/sph-sod-1d.toml"))
        .unwrap()
        .replace("kappa = 2.0", "kappa = 2.0\nvariable_h = true");
    let variable = parse(&text);
    assert!(variable.file.sph.as_ref().unwrap().variable_h());
    let l1_fixed = sod_l1(&fixed, "fixed h");
    let l1 = sod_l1(&variable, "variable h");
    println!(
        "Sod density L1: variable h {:.3} %, fixed h {:.3} %",
        l1 * 100.0,
        l1_fixed * 100.0
    );
    assert!(
        l1 < 0.05,
        "variable h: density L1 error {:.3} % exceeds 5 %",
        l1 * 100.0
    );
    assert!(
        l1 < l1_fixed,
        "variable h ({:.3} %) no better than fixed h ({:.3} %)",
        l1 * 100.0,
        l1_fixed * 100.0
    );
}

/// Density L1 error of a Sod scene's /lines/tube at t = 0.2 against the exact solution,
/// relative to the exact profile's L1 norm.
fn sod_l1(scene: &sphonic::scene::Scene, what: &str) -> f64 {
    let (rec, summary) = run_in_memory(scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let l1 = common::sod_density_l1(scene, &rec);
    println!(
        "Sod ({what}) at t = {:.4}: density L1 error {:.3} %",
        rec.lines.last().unwrap()[0].time,
        l1 * 100.0
    );
    l1
}

/// Reference: behind a piston's front in a duct the pressure is ρ0 c0 u0, uniform over the
/// cross-section (Eq. 116–124). Measure: RMS deviation from it, as a fraction of ρ0 c0 u0,
/// of /lines/across and /lines/diagonal (the cross-section at x = 0.1 m) from 0.55 ms (the
/// front and the piston's ramp have passed) to the end, for each bundled 3-D tube scene.
/// Tolerance: below 5 % for corner-patched mirror, Adami and lattice first-principle
/// walls. The thesis' other models are pinned as failing: dynamic particles at rest add no
/// divergence next to the wall, so the narrow tube is too soft (slow, low plateau); plain
/// mirrors lose the edges' support; the continuum first-principle wall's integrals are not
/// the lattice's sums it must complete (the lattice form exists for this). The lattice
/// first-principle walls failed too while each face's integral was summed alone (31.7 %
/// thesis form, 13.1 % mirrored): along the tube's edges both faces counted the quadrant
/// beyond them; the edge tables (`EdgeIntegrals`) take it out (2.5 %, 1.4 %).
#[test]
fn tube_3d_cross_section_is_uniform_with_good_walls() {
    let mut figures = Vec::new();
    for model in [
        "dynamic",
        "mirror",
        "mirror-corner",
        "adami",
        "first-principle",
        "first-principle-mirrored",
        "first-principle-lattice",
        "first-principle-lattice-mirrored",
    ] {
        let scene = if model.starts_with("first-principle") {
            // The bundled Adami tube with every face of the lattice first-principle wall.
            let text = std::fs::read_to_string(common::repo("scenes/sph-tube-3d-adami.toml"))
                .unwrap()
                .replace("default = \"adami\"", &format!("default = \"{model}\""));
            parse(&text)
        } else {
            bundled(&format!("sph-tube-3d-{model}.toml"))
        };
        let (rec, summary) = run_in_memory(&scene);
        assert_eq!(summary.outcome, Outcome::Succeeded, "{model}");
        let plateau = scene.medium.density * scene.medium.sound_speed * 0.01;
        let (mut sum2, mut sum, mut n) = (0.0, 0.0, 0usize);
        for frame in rec.lines.iter().filter(|f| f[0].time >= 0.55e-3) {
            for line in &frame[..2] {
                for p in &line.pressure {
                    sum2 += (p - plateau).powi(2);
                    sum += p - plateau;
                    n += 1;
                }
            }
        }
        let rms = (sum2 / n as f64).sqrt() / plateau;
        let bias = sum / n as f64 / plateau;
        println!(
            "3-D tube, {model:<13}: RMS deviation {:.2} % of ρ0c0u0 (mean {:+.2} %) over {n} samples",
            rms * 100.0,
            bias * 100.0
        );
        figures.push((model, rms));
    }
    for (model, rms) in &figures {
        match *model {
            "dynamic" | "mirror" | "first-principle" | "first-principle-mirrored" => assert!(
                *rms > 0.05,
                "{model}: expected the known failure, RMS only {:.2} %",
                rms * 100.0
            ),
            _ => assert!(
                *rms < 0.05,
                "{model}: RMS deviation {:.2} % ≥ 5 %",
                rms * 100.0
            ),
        }
    }
}

/// Reference: the free-field linear solution of the 2-D radial velocity pulse (thesis 6.1,
/// `analysis::reference::radial_pulse_2d`, a Hankel transform). Measure: relative L2 error
/// of /lines/horizontal (y = 0.5 m, |x − 0.5| ≤ 0.45 m) at every frame from 0.4 ms until
/// the run stops (before the front reaches the walls); and the wave speed, as the factor s
/// for which the analytic field at s·t fits the last frame best (a wave running at s·c0
/// has travelled as far by t as the exact one by s·t). Tolerances: 5 % (L2), 1 % (|s − 1|).
#[test]
fn pulse_2d_matches_the_analytic_solution_before_the_walls() {
    pulse_2d_figures(&bundled("sph-pulse-2d.toml"), "fixed h");
}

/// The same reference, measure and tolerances with variable h (Eq. 92): in a nearly uniform
/// gas h stays κ s to within the acoustic density change, so the figures must hold.
#[test]
fn pulse_2d_with_variable_h_matches_the_analytic_solution() {
    let text = std::fs::read_to_string(common::repo("scenes/sph-pulse-2d.toml"))
        .unwrap()
        .replacen("kappa = ", "variable_h = true\nkappa = ", 1);
    let scene = parse(&text);
    assert!(scene.file.sph.as_ref().unwrap().variable_h());
    pulse_2d_figures(&scene, "variable h");
}

fn pulse_2d_figures(scene: &sphonic::scene::Scene, what: &str) {
    use sphonic::analysis::reference::radial_pulse_2d;
    let (rec, summary) = run_in_memory(scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let (rho0, c0) = (scene.medium.density, scene.medium.sound_speed);
    let (amplitude, width) = (0.01, 0.08);
    let exact_at = |line: &sphonic::sim::LineFrame, t: f64| -> (Vec<f64>, Vec<f64>) {
        line.positions
            .iter()
            .zip(&line.pressure)
            .filter(|(x, _)| (x[0] - 0.5).abs() <= 0.45)
            .map(|(x, p)| {
                (
                    *p,
                    radial_pulse_2d(rho0, c0, amplitude, width, (x[0] - 0.5).abs(), t),
                )
            })
            .unzip()
    };
    let frames: Vec<&sphonic::sim::LineFrame> = rec
        .lines
        .iter()
        .map(|f| &f[0])
        .filter(|l| l.time >= 4e-4)
        .collect();
    let mut worst = (0.0f64, 0.0);
    for line in &frames {
        let (sim, exact) = exact_at(line, line.time);
        let e = sphonic::analysis::relative_l2(&sim, &exact);
        if e > worst.0 {
            worst = (e, line.time);
        }
    }
    let last = frames.last().unwrap();
    let (best, best_err) = (0..=120)
        .map(|i| 0.97 + 0.0005 * i as f64)
        .map(|s| {
            let (sim, exact) = exact_at(last, s * last.time);
            (s, sphonic::analysis::relative_l2(&sim, &exact))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    println!(
        "2-D pulse ({what}): worst relative L2 {:.2} % at t = {:.3e} s over {} frames; best time scale {best:.4} \
         (wave speed {:+.2} % of c0, L2 there {:.2} %)",
        worst.0 * 100.0,
        worst.1,
        frames.len(),
        (best - 1.0) * 100.0,
        best_err * 100.0
    );
    assert!(frames.len() >= 5, "only {} frames", frames.len());
    assert!(
        worst.0 < 0.05,
        "relative L2 {:.2} % at t = {:.3e} s exceeds 5 %",
        worst.0 * 100.0,
        worst.1
    );
    assert!(
        (best - 1.0).abs() < 0.01,
        "wave speed off by {:+.2} %",
        (best - 1.0) * 100.0
    );
}

/// Reference: in a gas whose temperature rises linearly along the pipe the speed of sound
/// is c(x) = c0 √(T(x)/T0), so the front needs ∫ dx / c(x) from one probe to the next.
/// Setup: the bundled 1-D piston with T from 293.15 K to 393.15 K (c from 343 to 397 m/s).
/// Measure: the time between the fronts' arrivals (half of each probe's own plateau) at
/// 0.25 m and 0.75 m, against the integral. Tolerance: 1 %.
#[test]
fn temperature_gradient_sets_the_speed_of_sound() {
    let text = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replacen(
            "[[probes]]",
            "[[excitation]]\nkind = \"temperature-gradient\"\naxis = 0\nfrom = 293.15\nto = 393.15\n\n[[probes]]",
            1,
        );
    let scene = parse(&text);
    let (rec, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let c0 = scene.medium.sound_speed;
    let (t0, slope): (f64, f64) = (293.15, 100.0);
    // ∫ dx / (c0 √(T/T0)) with T = t0 + slope x.
    let travel = |x1: f64, x2: f64| {
        t0.sqrt() / c0 * 2.0 / slope * ((t0 + slope * x2).sqrt() - (t0 + slope * x1).sqrt())
    };
    let ramp = 2e-4;
    let arrival = |probe: usize, x: f64| {
        let t_est = travel(0.0, x) + 0.5 * ramp;
        let plateau = mean_between(&rec, probe, t_est + 4e-4, t_est + 6e-4);
        (crossing(&rec, probe, 0.5 * plateau), plateau)
    };
    let ((t1, p1), (t3, p3)) = (arrival(0, 0.25), arrival(2, 0.75));
    let want = travel(0.25, 0.75);
    let err = ((t3 - t1) - want) / want;
    println!(
        "temperature gradient: Δt = {:.4e} s, ∫dx/c = {want:.4e} s ({:+.3} %), uniform gas would take {:.4e} s; plateaus {p1:.3} → {p3:.3} Pa",
        t3 - t1,
        err * 100.0,
        0.5 / c0
    );
    assert!(err.abs() < 0.01, "travel time off by {:+.3} %", err * 100.0);
}

/// Reference: the piston plateau ρ0 c0 u0 (Eq. 116–124). Thesis 4.7.2 / 6.2: repulsive
/// walls make SPH noisy, since the kernel support is cut at the wall and the repulsion
/// then kicks the particles. Measure: the standard deviation of the pressure at 0.25 m over
/// 1–3 ms (the plateau), as a fraction of ρ0 c0 u0, with Lennard-Jones, Monaghan
/// (normal-distance form) and mirror walls. Expect: above 25 % for both repulsive forms (the
/// failure, pinned: Monaghan's force reaches 2h into the gas, which it compresses by about
/// ρ ∫R dy ≈ 0.027 ρ0 c0² until the pressure holds it off), below 1 % for mirror walls,
/// all on the thesis' predictor leapfrog. On the staggered integrator: Lennard-Jones below
/// 1 % (measured 0.07 %), Monaghan still above 25 %.
#[test]
fn repulsive_walls_make_the_piston_plateau_noisy() {
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml")).unwrap();
    let mut noise = Vec::new();
    let mut staggered = Vec::new();
    for (walls, integrator) in [
        ("lennard-jones", "predictor"),
        ("monaghan", "predictor"),
        ("mirror", "predictor"),
        ("lennard-jones", "staggered"),
        ("monaghan", "staggered"),
    ] {
        let scene = parse(
            &base
                .replace("default = \"mirror\"", &format!("default = \"{walls}\""))
                .replace(
                    "[sph]\n",
                    &format!("[sph]\nintegrator = \"{integrator}\"\n"),
                ),
        );
        let (rec, summary) = run_in_memory(&scene);
        assert_eq!(summary.outcome, Outcome::Succeeded, "{walls}");
        let plateau = scene.medium.density * scene.medium.sound_speed * 0.01;
        let v: Vec<f64> = rec
            .frames
            .iter()
            .filter(|f| f.time >= 1e-3 && f.time < 3e-3)
            .map(|f| f.values[0].pressure)
            .collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        println!(
            "piston plateau with {walls} walls, {integrator}: mean {:.4} × ρ0c0u0, noise (sd) {:.2} %",
            mean / plateau,
            sd / plateau * 100.0
        );
        if integrator == "predictor" {
            noise.push(sd / plateau);
        } else {
            staggered.push(sd / plateau);
        }
    }
    // On the staggered integrator (the gases' default since issue 17) the Lennard-Jones
    // wall's kicks no longer ring (measured 0.07 %): the thesis' noise was its leapfrog's;
    // Monaghan's compression stays.
    assert!(
        staggered[0] < 0.01,
        "Lennard-Jones walls on the staggered integrator: noise {:.2} %",
        staggered[0] * 100.0
    );
    assert!(
        staggered[1] > 0.25,
        "Monaghan walls quiet on the staggered integrator ({:.2} %)",
        staggered[1] * 100.0
    );
    assert!(
        noise[0] > 0.25,
        "Lennard-Jones walls were quiet ({:.2} %): the thesis' failure no longer shows",
        noise[0] * 100.0
    );
    assert!(
        noise[1] > 0.25,
        "Monaghan walls were quiet ({:.2} %): the repulsive walls' failure no longer shows",
        noise[1] * 100.0
    );
    assert!(
        noise[2] < 0.01,
        "mirror walls noisy: {:.2} %",
        noise[2] * 100.0
    );
}

/// Reference: a closed 1-D box of uniform gas at rest stays at rest; the thesis'
/// simplified first-principle wall (4.7.5) must balance the truncated interior sum
/// −2 (p/ρ) Σ_b V_b ∇W_ab exactly for that, so momentum takes the wall term with factor 2
/// (the symmetric form's truncation; the "naive" continuum form has 1). Setup: absolute
/// pressure (p0 ≈ 1e5 Pa behind every imbalance), continuity density, kappa 1.3, 2000
/// steps. Measure: max |v| / c0. Tolerance: below 1e-4 with the integrals taken over the
/// rest lattice (`first-principle-lattice`); the continuum integrals (`first-principle`,
/// the thesis' tabulated ones) differ from the lattice's quadrature by enough to set the
/// gas moving, above 1e-3 (pinned); the mirrored lattice wall below 1e-3 (its continuity
/// term, twice the thesis', answers the round-off's motion twice as hard: ~1e-4).
#[test]
fn first_principle_wall_balances_a_resting_gas_with_lattice_integrals() {
    let mut figures = Vec::new();
    for walls in [
        "first-principle-lattice",
        "first-principle",
        "first-principle-lattice-mirrored",
    ] {
        let scene = box_scene(&BoxSetup {
            dims: 1,
            min: "[0.0]",
            max: "[0.2]",
            walls,
            pressure: "absolute",
            density: "continuity",
            extra: "",
        });
        let (rec, s) = run_in_memory(&scene);
        assert_eq!(s.outcome, Outcome::Succeeded, "{walls}");
        assert!(s.steps >= 2000);
        let max_v = rec
            .diagnostics
            .iter()
            .map(|d| d.figures["max_speed_over_c0"].as_f64().unwrap())
            .fold(0.0, f64::max);
        println!("resting 1-D box, absolute pressure, {walls}: max |v|/c0 = {max_v:.3e}");
        figures.push(max_v);
    }
    assert!(
        figures[0] < 1e-4,
        "lattice first-principle: max |v|/c0 = {:.3e} ≥ 1e-4",
        figures[0]
    );
    assert!(
        figures[1] > 1e-3,
        "continuum first-principle stayed at rest ({:.3e}): the finding no longer holds",
        figures[1]
    );
    assert!(
        figures[2] < 1e-3,
        "mirrored lattice first-principle: max |v|/c0 = {:.3e} ≥ 1e-3",
        figures[2]
    );
}

/// Reference: the piston step ρ0 c0 u0 and its doubling at the closed end (Eq. 116–125),
/// with every face of the 1-D pipe, the moving piston's included, a first-principle wall
/// (the piston drives the gas through the wall term ρ (v_wall − v)·∇γ of continuity).
/// Measure: as `piston_step_travels_at_c0_and_doubles_on_reflection`, at kappa 1, 1.3, 2.
/// Tolerances: with the lattice integrals 1 % (speeds, at integer kappa), 2 % (plateau),
/// 3 % (reflection), as for mirror walls. The continuum integrals at kappa 1.3 (where the lattice quadrature
/// of the kernel is worst) miss the plateau by more than 2 % (pinned; exact at kappa 1,
/// where s Σ W over the half-lattice is ½ exactly).
#[test]
fn first_principle_piston_drives_the_plateau() {
    let c0 = bundled("sph-piston-1d.toml").medium.sound_speed;
    for kappa in [1.0, 1.3, 2.0] {
        let (c_plateau, c_arrival, plateau, reflected) =
            piston_figures_with(kappa, "first-principle-lattice");
        let (e1, e2) = ((c_plateau - c0) / c0, (c_arrival - c0) / c0);
        println!(
            "first-principle-lattice, kappa {kappa}: c(plateau) {:+.3} %, c(arrival) {:+.3} %, \
             plateau {plateau:.4} × ρ0c0u0, reflected {reflected:.4} × 2ρ0c0u0",
            e1 * 100.0,
            e2 * 100.0
        );
        if kappa.fract() == 0.0 {
            // (Between integers the kernel's own dispersion puts the front's arrival ~2 %
            // off with any wall: the h study above.)
            assert!(
                e1.abs() < 0.01,
                "kappa {kappa}: plateau speed {:+.3} %",
                e1 * 100.0
            );
            assert!(
                e2.abs() < 0.01,
                "kappa {kappa}: arrival speed {:+.3} %",
                e2 * 100.0
            );
        }
        assert!(
            (plateau - 1.0).abs() < 0.02,
            "kappa {kappa}: plateau {plateau:.4}"
        );
        assert!(
            (reflected - 1.0).abs() < 0.03,
            "kappa {kappa}: reflected {reflected:.4}"
        );
    }
    let (_, _, plateau, reflected) = piston_figures_with(1.3, "first-principle");
    println!(
        "first-principle (continuum), kappa 1.3: plateau {plateau:.4} × ρ0c0u0, reflected \
         {reflected:.4} × 2ρ0c0u0"
    );
    assert!(
        (plateau - 1.0).abs() > 0.02,
        "the continuum integrals' plateau error vanished ({plateau:.4}): the finding no longer holds"
    );
}

/// Reference: as `first_principle_piston_drives_the_plateau` (the piston step ρ0 c0 u0, its
/// doubling at the closed end), every face of the mirrored first-principle walls, with the
/// continuum and with the lattice integrals, kappa 1, 1.3 and 2. Tolerances: 0.5 % (plateau)
/// and 1 % (reflection), tighter than for any other wall model: the wall's velocity terms
/// with the factor 2 of its pressure term remove the continuum integrals' −5.7 % plateau
/// error at kappa 1.3 that the thesis' form shows.
#[test]
fn mirrored_first_principle_piston_holds_the_plateau() {
    for walls in [
        "first-principle-mirrored",
        "first-principle-lattice-mirrored",
    ] {
        for kappa in [1.0, 1.3, 2.0] {
            let (_, _, plateau, reflected) = piston_figures_with(kappa, walls);
            println!(
                "{walls}, kappa {kappa}: plateau {plateau:.4} × ρ0c0u0, reflected \
                 {reflected:.4} × 2ρ0c0u0"
            );
            assert!(
                (plateau - 1.0).abs() < 0.005,
                "{walls}, kappa {kappa}: plateau {plateau:.4}"
            );
            assert!(
                (reflected - 1.0).abs() < 0.01,
                "{walls}, kappa {kappa}: reflected {reflected:.4}"
            );
        }
    }
}

/// Reference: mirror symmetry. The bundled 1-D piston driven from the x-max face instead of
/// x-min, its probes mirrored (x → 1 − x), must record the same pressures: a max face's
/// motion is along −x, and every wall model must take the face's velocity with that sign
/// (the Adami walls' free-slip velocity once took it negated on a max face). Measure:
/// worst relative L2 between mirrored probes, per wall model. Tolerance 1e-6 (the two runs
/// differ only in the order of f64 sums).
#[test]
fn a_piston_on_the_max_face_mirrors_one_on_the_min_face() {
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml")).unwrap();
    for walls in [
        "mirror",
        "dynamic",
        "adami",
        "first-principle-lattice",
        "first-principle-mirrored",
    ] {
        let min = base.replace("default = \"mirror\"", &format!("default = \"{walls}\""));
        let max = min
            .replace("face = \"x-min\"", "face = \"x-max\"")
            .replace("at = 0.25", "at = @1")
            .replace("at = 0.75", "at = 0.25")
            .replace("at = @1", "at = 0.75")
            .replace("at = 0.98", "at = 0.02");
        assert!(max.contains("x-max") && max.contains("at = 0.02"));
        let (a, sa) = run_in_memory(&parse(&min));
        let (b, sb) = run_in_memory(&parse(&max));
        assert_eq!(sa.outcome, Outcome::Succeeded, "{walls}, x-min");
        assert_eq!(sb.outcome, Outcome::Succeeded, "{walls}, x-max");
        assert_eq!(sa.steps, sb.steps, "{walls}");
        let (worst, peak) = (0..4)
            .map(|i| {
                let (pa, pb) = (a.pressure(i), b.pressure(i));
                (
                    sphonic::analysis::relative_l2(&pb, &pa),
                    sphonic::analysis::peak(&pa),
                )
            })
            .fold((0.0, 0.0), |(w, p), (l, q)| {
                (f64::max(w, l), f64::max(p, q))
            });
        println!(
            "piston on x-max against x-min, {walls} walls, {} steps, peak {peak:.3} Pa: mirrored probes' relative L2 {worst:.3e}",
            sa.steps
        );
        assert!(peak > 1.0, "{walls}: peak {peak:.3} Pa");
        assert!(
            worst < 1e-6,
            "{walls}: mirrored probes differ by relative L2 {worst:.3e}"
        );
    }
}

/// `common::pulse_box_text` in 2-D over `steps` steps, every face of `walls`: the largest
/// |p'| at the probes over the last quarter of the run, Pa, or the divergence's step when
/// the run diverged.
fn closed_pulse_box(walls: &str, steps: usize) -> Result<f64, u64> {
    let (rec, s) = run_in_memory(&parse(&common::pulse_box_text(2, walls, steps)));
    match s.outcome {
        Outcome::Succeeded => {}
        Outcome::Diverged(_) => return Err(s.steps),
        other => panic!("{walls}: {other:?}"),
    }
    assert!(s.steps as usize >= steps, "{walls}: {} steps", s.steps);
    let late = 0.75 * rec.frames.last().map_or(0.0, |f| f.time);
    Ok(rec
        .frames
        .iter()
        .filter(|f| f.time >= late)
        .flat_map(|f| f.values.iter().map(|v| v.pressure.abs()))
        .fold(0.0, f64::max))
}

/// Reference: a closed box is passive: a 1 Pa pulse's sound can only spread and, with
/// viscosity, decay (mirror-corner walls: 0.14 Pa at the probes late in the run). Measure:
/// the largest |p'| at the probes over the last quarter of 4000 steps in the 2-D box of
/// `common::pulse_box_text` (20 cm, 5 mm, α = 0.1, a 1 Pa pulse), first-principle walls on
/// every face. Tolerance: below the pulse's
/// 1 Pa for the mirrored walls (the wall's normal velocity 2 v_wall − v_a, so its terms do
/// no net work at rest); the thesis' form (factor 1) grows a mode past 10 Pa or diverges
/// (pinned: the finding). Total energy is no measure here: in gauge form momentum leaves
/// out p0, whose work p0 ΔV on the particles' volume a face-force wall does not cancel, so
/// it swings by a first-order term (26 % of the pulse's energy, mirrored; dynamic walls
/// 29 %).
#[test]
fn mirrored_first_principle_walls_keep_a_closed_2d_box_passive() {
    for walls in [
        "first-principle-mirrored",
        "first-principle-lattice-mirrored",
        "first-principle",
        "first-principle-lattice",
    ] {
        let late = closed_pulse_box(walls, 4000);
        let figure = match late {
            Ok(p) => format!("last-quarter max |p'| {p:.3e} Pa"),
            Err(step) => format!("diverged at step {step}"),
        };
        println!("2-D closed box, 1 Pa pulse, 4000 steps, {walls}: {figure}");
        if walls.ends_with("mirrored") {
            let late = late.unwrap_or_else(|step| panic!("{walls}: diverged at step {step}"));
            assert!(
                late < 1.0,
                "{walls}: |p'| reached {late:.3e} Pa late in the run"
            );
        } else {
            assert!(
                late.is_err() || late.is_ok_and(|p| p > 10.0),
                "{walls}: the thesis' form stayed bounded ({figure}): the finding no longer holds"
            );
        }
    }
}

/// Reference: a closed box with viscosity is passive: the energy of its sound can only fall.
/// Measure: the largest acoustic energy (the `/diagnostics` figure) over 2000 steps of the
/// 2-D 1 Pa pulse box of `common::pulse_box_text` (α = 0.1), relative to the start, for
/// particle walls and the mirrored first-principle walls (the thesis' lattice form, which
/// does net work at rest, pinned above it). Tolerance: 1 + 1e-3. Kinetic +
/// internal energy above rest is no measure of this (a face-force wall does not cancel
/// p0's first-order work p0 ΔV, so it swings by tens of % of the pulse's energy); the
/// acoustic energy has no first-order term.
#[test]
fn walls_keep_the_acoustic_energy_of_a_closed_box_from_growing() {
    for walls in [
        "mirror-corner",
        "adami",
        "dynamic",
        "first-principle-mirrored",
        "first-principle-lattice-mirrored",
        "first-principle-lattice",
    ] {
        let (rec, s) = run_in_memory(&parse(&common::pulse_box_text(2, walls, 2000)));
        assert_eq!(s.outcome, Outcome::Succeeded, "{walls}");
        let e = acoustic_energy(&rec);
        let top = e.iter().copied().fold(0.0, f64::max);
        println!(
            "2-D closed box, α = 0.1, {walls}: acoustic energy at most {top:.6} of the start, \
             {:.4} at the end ({} records)",
            e[e.len() - 1],
            e.len()
        );
        if walls == "first-principle-lattice" {
            // The thesis' form does net work at rest (see the test above): pinned.
            assert!(
                top > 1.0 + 1e-3,
                "{walls}: passive ({top:.6}): the finding no longer holds"
            );
        } else {
            assert!(
                top < 1.0 + 1e-3,
                "{walls}: acoustic energy grew to {top:.6} of the start"
            );
        }
    }
}

/// Reference: without viscosity the acoustic energy of a closed box is constant. Measure:
/// its growth over the run, relative to the start: the 2-D pulse box (2000 steps at
/// dt = 0.3 h/c0, α = 0) at 1 Pa and at 0.1 Pa, the same at half the step (4000 steps),
/// and the bundled 1-D pulse (2861 steps, cfl 0.3). Pinned finding: the thesis' leapfrog
/// (Eq. 85–87: rates at t from values predicted with the previous step's rates) is weakly
/// unstable in 2-D and 3-D without viscosity: × > 10 at dt = 0.3 h/c0, the same at 0.1 Pa
/// (a linear instability, not a nonlinear one), below × 1.2 at half the step (the growth
/// per step falls as about dt^6.5); 1-D stays within 1e-3. `check` warns of it.
#[test]
fn the_thesis_leapfrog_grows_inviscid_sound_in_2d() {
    let base = common::pulse_box_text(2, "mirror-corner", 2000)
        .replace("alpha = 0.1", "alpha = 0.0")
        .replace("kappa = 1.3", "kappa = 1.3\nintegrator = \"predictor\"");
    let dt_line = base
        .lines()
        .find(|l| l.starts_with("dt = "))
        .unwrap()
        .to_string();
    let dt: f64 = dt_line[5..].trim().parse().unwrap();
    let growth = |text: &str| {
        let (rec, s) = run_in_memory(&parse(text));
        assert_eq!(s.outcome, Outcome::Succeeded);
        (*acoustic_energy(&rec).last().unwrap(), s.steps)
    };
    let (at_1pa, steps) = growth(&base);
    let (at_01pa, _) = growth(&base.replace("amplitude = 1.0", "amplitude = 0.1"));
    let (half, half_steps) = growth(&base.replace(&dt_line, &format!("dt = {}", dt / 2.0)));
    let (one_d, one_steps) = growth(
        &std::fs::read_to_string(common::repo("scenes/sph-pulse-1d.toml"))
            .unwrap()
            .replacen("[sph]\n", "[sph]\nintegrator = \"predictor\"\n", 1),
    );
    println!(
        "inviscid acoustic energy, end over start: 2-D box 1 Pa × {at_1pa:.3} ({steps} steps), \
         0.1 Pa × {at_01pa:.3}, half dt × {half:.4} ({half_steps} steps); 1-D pulse × {one_d:.5} \
         ({one_steps} steps)"
    );
    assert!(
        at_1pa > 10.0,
        "2-D: × {at_1pa:.3}: the finding no longer holds"
    );
    assert!(
        (at_01pa / at_1pa - 1.0).abs() < 0.01,
        "the growth depends on the amplitude: × {at_01pa:.3} at 0.1 Pa, × {at_1pa:.3} at 1 Pa"
    );
    assert!(half < 1.2, "half dt: × {half:.4}");
    assert!((one_d - 1.0).abs() < 1e-3, "1-D: × {one_d:.5}");
}
/// Reference: without viscosity the acoustic energy of a closed box is constant. Measure:
/// the largest |E_ac(t)/E_ac(0) − 1| over 2000 steps at dt = 0.3 h/c0, α = 0, with the
/// staggered integrator (ρ and e at whole steps, v at half steps): the 2-D 1 Pa pulse box
/// with mirror-corner and mirrored lattice first-principle walls, and the 3-D box with
/// mirror-corner walls. Tolerance: 2 % (the thesis' predictor: ×32 and ×3756, see above).
/// Adami walls gain more, held to 10 % (measured 6.2 %; the predictor ×33): the same at half
/// the step (5.5 %) and at 0.1 Pa, so a small linear net work of the wall itself, not the
/// integrator's (α = 0.02 damps it: ×0.71).
#[test]
fn the_staggered_integrator_keeps_inviscid_sound_level() {
    for (dims, walls, tolerance) in [
        (2, "mirror-corner", 0.02),
        (2, "first-principle-lattice-mirrored", 0.02),
        (3, "mirror-corner", 0.02),
        (2, "adami", 0.10),
    ] {
        let text = common::pulse_box_text(dims, walls, 2000)
            .replace("alpha = 0.1", "alpha = 0.0")
            .replace("kappa = 1.3", "kappa = 1.3\nintegrator = \"staggered\"");
        let (rec, s) = run_in_memory(&parse(&text));
        assert_eq!(s.outcome, Outcome::Succeeded, "{dims}-D {walls}");
        let e = acoustic_energy(&rec);
        let worst = e.iter().map(|x| (x - 1.0).abs()).fold(0.0, f64::max);
        println!(
            "{dims}-D closed box, α = 0, staggered, {walls}: acoustic energy within {:.3} % \
             over {} steps (end × {:.5})",
            worst * 100.0,
            s.steps,
            e[e.len() - 1]
        );
        assert!(
            worst < tolerance,
            "{dims}-D {walls}: acoustic energy changed by {:.3} % (≥ {} %)",
            worst * 100.0,
            tolerance * 100.0
        );
    }
}

/// The free-field 2-D pulse reference, measure and tolerances of
/// `pulse_2d_matches_the_analytic_solution_before_the_walls`, with the staggered integrator.
#[test]
fn pulse_2d_with_the_staggered_integrator_matches_the_analytic_solution() {
    let text = std::fs::read_to_string(common::repo("scenes/sph-pulse-2d.toml"))
        .unwrap()
        .replacen("kappa = ", "integrator = \"staggered\"\nkappa = ", 1);
    let scene = parse(&text);
    assert_eq!(
        scene.file.sph.as_ref().unwrap().integrator,
        sphonic::scene::Integrator::Staggered
    );
    pulse_2d_figures(&scene, "staggered");
}

/// The Sod reference, measure and tolerance of `sod_shock_tube_matches_the_riemann_solution`
/// with the staggered integrator: a flow, so the particles move, the neighbour rebuild
/// sorts them and ρ, e held at t must travel with them.
#[test]
fn sod_shock_tube_with_the_staggered_integrator_matches_the_riemann_solution() {
    let text = std::fs::read_to_string(common::repo("scenes/sph-sod-1d.toml"))
        .unwrap()
        .replace("kappa = 2.0", "kappa = 2.0\nintegrator = \"staggered\"");
    let scene = parse(&text);
    assert_eq!(
        scene.file.sph.as_ref().unwrap().integrator,
        sphonic::scene::Integrator::Staggered
    );
    let l1 = sod_l1(&scene, "staggered");
    assert!(
        l1 < 0.05,
        "staggered: density L1 error {:.3} % exceeds 5 %",
        l1 * 100.0
    );
}

/// Reference: the bare wall's reflection of the same pulse (0 dB), with a domain too deep
/// to reflect in the window subtracted (`analysis::absorbing::zone_reflection`: a 1 Pa
/// Gaussian pulse 8 spacings wide, 30 spacings from the face, scene defaults). Measure: a
/// damping zone 10 spacings deep on the defaults (order 3, R0 1e-6) at normal incidence in
/// 1-D and 2-D; and a 1-D zone set to send back R0 = 0.1 (−20 dB in the continuum).
/// Tolerance: below −20 dB (issue 22's bar); the partial zone within 1.5 dB of −20 dB
/// (`sphonic study absorbing --method sph` charts depth and angle).
#[test]
fn a_damping_zone_reflects_below_20_db_in_1d_and_2d() {
    use sphonic::analysis::absorbing::{ZoneCase, zone_reflection};
    let case = |dims: usize, reflection: f64| ZoneCase {
        dims,
        spacings: 10,
        order: 3.0,
        reflection,
        angle: 0.0,
    };
    for dims in [1, 2] {
        let p = zone_reflection(&case(dims, 1e-6)).unwrap();
        println!(
            "{dims}-D damping zone, 10 spacings, normal incidence: {:.2} dB (asked below −20 dB)",
            p.reflection_db
        );
        assert!(
            p.reflection_db < -20.0,
            "{dims}-D: {:.2} dB",
            p.reflection_db
        );
    }
    let partial = zone_reflection(&case(1, 0.1)).unwrap();
    println!(
        "1-D zone with R0 0.1: {:.2} dB (continuum −20 dB)",
        partial.reflection_db
    );
    assert!(
        (partial.reflection_db + 20.0).abs() < 1.5,
        "{:.2} dB",
        partial.reflection_db
    );
}

/// A closed box on a 1 mm lattice (1-D: 0.4 m; 2-D: 4 cm square) whose every face is
/// absorbing (a zone `zone` deep), a 1 Pa pulse at its centre, run for `steps` fixed
/// steps of 0.3 s / c0.
fn absorbing_box(dims: usize, side: f64, zone: f64, steps: usize) -> sphonic::scene::Scene {
    let c0 = sphonic::analysis::dispersion::air_sound_speed();
    let dt = 0.3 * 0.001 / c0;
    let (domain, center) = if dims == 1 {
        (
            format!("{{ min = [0.0], max = [{side}] }}"),
            format!("[{}]", side / 2.0),
        )
    } else {
        (
            format!("{{ min = [0.0, 0.0], max = [{side}, {side}] }}"),
            format!("[{}, {}]", side / 2.0, side / 2.0),
        )
    };
    parse(&format!(
        "version = 1\nmethod = \"sph\"\nduration = {}\n[sph]\ndims = {dims}\nspacing = 0.001\n\
         dt = {dt}\ndomain = {domain}\nfaces.default = {{ kind = \"absorbing\", thickness = {zone} }}\n\
         [[excitation]]\nkind = \"pressure-pulse\"\ncenter = {center}\namplitude = 1.0\n\
         width = 0.004\n[output]\nsample_rate = 1000\n",
        steps as f64 * dt
    ))
}

/// Reference: rest, the state the zones relax to. Measure: a closed 1-D tube and a 2-D box
/// (`absorbing_box`, zones 20 and 10 spacings deep) with a 1 Pa pulse, over 20 000 steps
/// (about 20 transits of the tube): the acoustic energy left against the start's, the
/// fluid's centroid and mean p′ (its mean density) against the start's. Tolerance: the
/// energy's size below 1e-4 of the start (−40 dB); the centroid within 1e-3 spacing; mean |p′|
/// below 1e-4 Pa, and the largest |p′| below 1e-3 Pa (no drift, no growth).
#[test]
fn absorbing_faces_hold_the_rest_state_over_20000_steps() {
    use sphonic::sim::{self, Backend, probe::FieldFrame};
    for (dims, side, zone) in [(1, 0.4, 0.02), (2, 0.04, 0.01)] {
        let steps = 20_000;
        let scene = absorbing_box(dims, side, zone, steps);
        let mut solver = sim::build(&scene, Backend::SphCpu).unwrap();
        let mut frame = FieldFrame::default();
        let centroid = |f: &FieldFrame| -> [f64; 2] {
            let n = f.positions.len() as f64;
            std::array::from_fn(|d| f.positions.iter().map(|x| x[d] as f64).sum::<f64>() / n)
        };
        assert!(solver.snapshot(&mut frame));
        let start = centroid(&frame);
        let e0 = solver.health().total_energy();
        for _ in 0..steps {
            solver.step().unwrap();
        }
        assert!(solver.snapshot(&mut frame));
        let end = centroid(&frame);
        let e1 = solver.health().total_energy();
        let n = frame.pressure.len() as f64;
        let mean_p = frame.pressure.iter().map(|p| *p as f64).sum::<f64>() / n;
        let max_p = frame
            .pressure
            .iter()
            .fold(0.0f64, |m, p| m.max(p.abs() as f64));
        let shift = (0..dims)
            .map(|d| (end[d] - start[d]).abs())
            .fold(0.0, f64::max)
            / 0.001;
        println!(
            "{dims}-D absorbing box, {steps} steps: energy {e1:.3e} of {e0:.3e} J (|.| {:.1} dB), \
             centroid moved {shift:.2e} spacings, mean p′ {mean_p:.2e} Pa, max |p′| {max_p:.2e} Pa",
            10.0 * (e1.abs() / e0).log10()
        );
        // The energy relative to rest can end a little below it (the zones take the
        // internal energy along the adiabat): its size is what counts.
        assert!(
            e1.abs() < 1e-4 * e0,
            "{dims}-D: energy {e1:.3e} of {e0:.3e}"
        );
        assert!(
            shift < 1e-3,
            "{dims}-D: centroid moved {shift:.2e} spacings"
        );
        assert!(mean_p.abs() < 1e-4, "{dims}-D: mean p′ {mean_p:.2e} Pa");
        assert!(max_p < 1e-3, "{dims}-D: max |p′| {max_p:.2e} Pa");
    }
}

/// Reference: the 2-D free-field solution (a Hankel transform), for 3 ms. Measure: relative
/// L2 of the bundled sph-free-field-2d's probes (sph-pulse-2d's 1 m box whose faces are
/// absorbing, zones 0.2 m deep; the front reaches the zones at 0.6 ms, and bare walls would
/// send it back past the probes three times by the end), and of the same box with bare walls
/// to show what the zones remove. Tolerance: 5e-2, the bar sph-pulse-2d's line meets before
/// any wall is heard (its probes at r 0.1 and 0.2 m measure 2.2e-2 over its 0.9 ms); the
/// bare box above 0.5.
#[test]
fn damping_zones_hold_the_free_field_past_the_walls_in_2d() {
    use sphonic::analysis::study::{Reference, probe_error, validate_variant};
    let scene = bundled("sph-free-field-2d.toml");
    let analytic = Reference::analytic(&scene).unwrap();
    let error_of = |scene: &sphonic::scene::Scene| {
        let (sink, summary) = run_in_memory(scene);
        assert_eq!(summary.outcome, Outcome::Succeeded);
        probe_error(&scene.file.probes, &sink.frames, &analytic).unwrap()
    };
    let open = error_of(&scene);
    let mut bare = scene.file.clone();
    bare.sph.as_mut().unwrap().faces = Default::default();
    let bare = error_of(&validate_variant(&bare).unwrap());
    println!(
        "sph-free-field-2d over 3 ms: relative L2 {:.4e} {:?}; bare walls {:.4e}",
        open.relative_l2, open.probes, bare.relative_l2
    );
    assert!(open.relative_l2 < 5e-2, "{:.4e}", open.relative_l2);
    assert!(bare.relative_l2 > 0.5, "{:.4e}", bare.relative_l2);
}

/// Reference: the background the zones must keep, which the old relaxation to ρ0 would have
/// wiped: (a) a temperature gradient along x (280 to 320 K, uniform pressure) carrying a 1 Pa
/// pulse, in a 2-D box whose every face is absorbing (zones 8 spacings deep); after 4000
/// steps (the pulse has crossed the box 30 times) the gradient alone should remain, p′ = 0
/// and v = 0; (b) a gas column under gravity, hydrostatic at the start, whose discrete
/// set-up rings a little with bare walls. Measure: the largest |v| and |p′| (a), the largest
/// |v| and |p′ − p′(0)| with zones against bare walls (b). Tolerance: (a) |p′| below 1e-3
/// Pa (−60 dB of the pulse) and |v| below 1e-5 m/s; (b) no more than with bare walls.
#[test]
fn damping_zones_keep_the_background() {
    use sphonic::sim::{self, Backend, probe::FieldFrame};
    let c0 = sphonic::analysis::dispersion::air_sound_speed();
    let dt = 0.3 * 0.001 / c0;
    let zones = "faces.default = { kind = \"absorbing\", thickness = 0.008 }";
    let base = |extra_sph: &str, excitation: &str| {
        format!(
            "version = 1\nmethod = \"sph\"\nduration = {}\n[sph]\ndims = 2\nspacing = 0.001\n\
             dt = {dt}\ndomain = {{ min = [0.0, 0.0], max = [0.04, 0.04] }}\n{extra_sph}\n\
             {excitation}[output]\nsample_rate = 1000\n",
            4000.0 * dt
        )
    };
    // Largest |v| and |p′ − p′_start| after 4000 steps (`start`: p′ at t = 0, else 0).
    let settle = |text: &str, from_start: bool| -> (f64, f64) {
        let scene = parse(text);
        let mut solver = sim::build(&scene, Backend::SphCpu).unwrap();
        let mut start = FieldFrame::default();
        assert!(solver.snapshot(&mut start));
        for _ in 0..4000 {
            solver.step().unwrap();
        }
        let mut end = FieldFrame::default();
        assert!(solver.snapshot(&mut end));
        // Fluid particles are re-sorted: match them by position (they barely move).
        let key = |x: &[f32; 3]| ((x[0] * 1e4).round() as i64, (x[1] * 1e4).round() as i64);
        let p0: std::collections::HashMap<_, _> = start
            .positions
            .iter()
            .zip(&start.pressure)
            .map(|(x, p)| (key(x), *p as f64))
            .collect();
        let dp = end
            .positions
            .iter()
            .zip(&end.pressure)
            .map(|(x, p)| {
                let before = if from_start { p0[&key(x)] } else { 0.0 };
                (*p as f64 - before).abs()
            })
            .fold(0.0f64, f64::max);
        let v = end
            .velocity
            .iter()
            .map(|v| (v[0] * v[0] + v[1] * v[1]).sqrt() as f64)
            .fold(0.0f64, f64::max);
        (v, dp)
    };
    let gradient = base(
        zones,
        "[[excitation]]\nkind = \"temperature-gradient\"\naxis = 0\nfrom = 280\nto = 320\n\
         [[excitation]]\nkind = \"pressure-pulse\"\ncenter = [0.02, 0.02]\namplitude = 1.0\n\
         width = 0.004\n",
    );
    let (v, p) = settle(&gradient, false);
    println!(
        "a 1 Pa pulse on a temperature gradient, absorbing faces, 4000 steps: max |v| {v:.2e} \
         m/s, max |p′| {p:.2e} Pa"
    );
    assert!(v < 1e-5, "gradient: |v| {v:.2e}");
    assert!(p < 1e-3, "gradient: |p′| {p:.2e}");
    let (vz, pz) = settle(&base(&format!("gravity = [0.0, -9.81]\n{zones}"), ""), true);
    let (vb, pb) = settle(&base("gravity = [0.0, -9.81]", ""), true);
    println!(
        "a gas column under gravity, 4000 steps: max |v| {vz:.2e} m/s, max |Δp′| {pz:.2e} Pa \
         with absorbing faces; {vb:.2e} m/s, {pb:.2e} Pa with bare walls"
    );
    assert!(
        vz <= vb && pz <= pb,
        "gravity: zones {vz:.2e}, {pz:.2e}; bare {vb:.2e}, {pb:.2e}"
    );
}

/// Reference: the plane-wave reflection of a locally reacting wall at normal incidence,
/// R = (ζ − 1)/(ζ + 1), ζ = Z/(ρ0 c0). Measure: the echo of a 1 Pa pulse from an impedance
/// face on a first-principle-lattice-mirrored wall (1-D, 1 mm lattice,
/// `analysis::absorbing::sph_impedance_reflection`) relative to the same wall rigid, for
/// ζ = 2, 5 and 10. Tolerance: within 0.02 of R (issue 22's 2 %, as FDTD's impedance test).
#[test]
fn an_sph_impedance_face_reflects_as_the_plane_wave_coefficient() {
    use sphonic::analysis::absorbing::sph_impedance_reflection;
    let mut worst: f64 = 0.0;
    for zeta in [2.0, 5.0, 10.0] {
        let p = sph_impedance_reflection(zeta, "first-principle-lattice-mirrored").unwrap();
        println!(
            "impedance face, Z = {zeta} ρ0c0: R = {:+.4} against {:+.4} (the rigid wall's own \
             echo {:.4} of the incident half)",
            p.measured, p.theory, p.rigid
        );
        worst = worst.max((p.measured - p.theory).abs());
    }
    println!("worst |R − (ζ − 1)/(ζ + 1)|: {worst:.4}");
    assert!(worst < 0.02, "{worst:.4}");
}
