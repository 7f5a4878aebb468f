//! Scene validation: turns a parsed `SceneFile` into a `Scene` whose values make sense
//! together, collecting every problem (not just the first) with the path of its field.

use super::error::FieldError;
use super::file::*;
use super::{EosKind, FdtdParams, LumpedParams, Medium, Scene, SphParams};
use crate::geometry::Shape;
use crate::math::ideal_gas_sound_speed;

/// Most particles an SPH scene may ask for (fluid and boundary together).
pub const MAX_PARTICLES: f64 = 2e8;
/// Most mass points a lumped scene may ask for (memory: ~40 bytes each).
pub const MAX_MASSES: usize = 100_000_000;
/// Most solver work (steps × masses or particles) one scene may ask for.
pub const MAX_WORK: f64 = 1e13;
/// Most FDTD cells a scene may have (about 32 GB of f64 state).
pub const MAX_CELLS: f64 = 1e9;
/// Most probe samples one scene may record (samples × probes).
pub const MAX_SAMPLES: f64 = 2e8;
/// Most point–triangle tests turning one mesh into particles may take (lattice points in
/// the mesh's box × triangles; some seconds at 1e9, on one core).
pub const MAX_MESH_WORK: f64 = 1e9;
/// Most points in one line.
pub const MAX_LINE_POINTS: usize = 1_000_000;

/// Collects errors and warnings while walking the scene.
#[derive(Default)]
struct Checker {
    errors: Vec<FieldError>,
    warnings: Vec<String>,
}

impl Checker {
    fn err(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.errors.push(FieldError::new(path, message));
    }

    /// A finite number strictly above `min`.
    fn positive(&mut self, path: &str, value: f64, unit: &str) -> bool {
        if !value.is_finite() || value <= 0.0 {
            self.err(
                path,
                format!("must be a finite number > 0 {unit}, got {value}"),
            );
            return false;
        }
        true
    }

    fn finite(&mut self, path: &str, value: f64) -> bool {
        if !value.is_finite() {
            self.err(path, format!("must be a finite number, got {value}"));
            return false;
        }
        true
    }

    /// A position on the tube's axis, 0 ..= length.
    fn in_tube(&mut self, path: &str, x: f64, length: f64) -> bool {
        if !self.finite(path, x) {
            return false;
        }
        if x < 0.0 || x > length {
            self.err(
                path,
                format!("{x} m lies outside the tube (0 .. {length} m)"),
            );
            return false;
        }
        true
    }
}

/// Validates a parsed scene. `fallback_name` names it when the file does not.
pub fn validate(file: SceneFile, fallback_name: &str) -> Result<Scene, Vec<FieldError>> {
    let file = resolve_integrator(file);
    let mut c = Checker::default();
    if file.version != SCENE_VERSION {
        c.err(
            "version",
            format!(
                "this build reads scene format version {SCENE_VERSION}, got {}",
                file.version
            ),
        );
    }
    let name = match &file.name {
        Some(n) if n.trim().is_empty() => {
            c.err("name", "must not be empty");
            fallback_name.to_string()
        }
        Some(n) => n.clone(),
        None => fallback_name.to_string(),
    };
    c.positive("duration", file.duration, "s");
    if let Some(a) = &file.accuracy {
        if !(a.relative_error.is_finite() && a.relative_error > 0.0 && a.relative_error < 1.0) {
            c.err(
                "accuracy.relative_error",
                format!("must lie in (0, 1), got {}", a.relative_error),
            );
        }
        if file.method == Method::Lumped {
            c.err(
                "accuracy",
                "an accuracy target chooses an SPH or FDTD spacing; a lumped scene has none",
            );
        }
    }
    let medium = check_medium(&mut c, "medium", &file.medium);
    check_output(&mut c, &file.output);

    let mut lumped = None;
    let mut sph = None;
    let mut fdtd = None;
    if file.method != Method::Fdtd && file.fdtd.is_some() {
        c.err("fdtd", "[fdtd] belongs to method \"fdtd\"");
    }
    match file.method {
        Method::Fdtd => {
            match &file.fdtd {
                Some(spec) => fdtd = check_fdtd(&mut c, spec, &file, medium.as_ref()),
                None => c.err("fdtd", "method \"fdtd\" needs an [fdtd] table"),
            }
            for (present, table, why) in [
                (
                    file.tube.is_some(),
                    "tube",
                    "an FDTD scene sets its geometry in [fdtd.domain], not [tube]",
                ),
                (
                    file.lumped.is_some(),
                    "lumped",
                    "[lumped] belongs to method \"lumped\"",
                ),
                (file.sph.is_some(), "sph", "[sph] belongs to method \"sph\""),
            ] {
                if present {
                    c.err(table, why);
                }
            }
        }
        Method::Sph => {
            match &file.sph {
                Some(spec) => sph = check_sph(&mut c, spec, &file, medium.as_ref()),
                None => c.err("sph", "method \"sph\" needs an [sph] table"),
            }
            if file.tube.is_some() {
                c.err(
                    "tube",
                    "an SPH scene sets its geometry in [sph.domain], not [tube]",
                );
            }
            if file.lumped.is_some() {
                c.err("lumped", "[lumped] belongs to method \"lumped\"");
            }
        }
        Method::Lumped => {
            let tube = match &file.tube {
                Some(t) => check_tube(&mut c, t).then_some(t),
                None => {
                    c.err("tube", "method \"lumped\" needs a [tube] table");
                    None
                }
            };
            if medium.is_some_and(|m| m.eos != EosKind::IdealGas) {
                c.err(
                    "medium.kind",
                    "the lumped mass model needs an ideal gas (its springs are gas springs)",
                );
            }
            match &file.lumped {
                Some(l) => lumped = check_lumped(&mut c, l, tube, medium.as_ref(), &file),
                None => c.err("lumped", "method \"lumped\" needs a [lumped] table"),
            }
            if let Some(tube) = tube {
                check_excitations(&mut c, &file, tube, medium.as_ref());
                let region = Region {
                    what: "the tube",
                    min: vec![0.0],
                    max: vec![tube.length],
                };
                check_probes_and_lines(&mut c, &file, &region);
            }
            if file.sph.is_some() {
                c.err("sph", "[sph] belongs to method \"sph\"");
            }
        }
    }

    if !c.errors.is_empty() {
        return Err(c.errors);
    }
    Ok(Scene {
        name,
        medium: medium.expect("medium checked"),
        lumped,
        sph,
        fdtd,
        warnings: c.warnings,
        source: None,
        file,
    })
}

fn check_medium(c: &mut Checker, path: &str, m: &MediumSpec) -> Option<Medium> {
    match *m {
        MediumSpec::IdealGas {
            gamma,
            density,
            pressure,
        } => {
            let mut ok = true;
            if !gamma.is_finite() || gamma <= 1.0 || gamma > 5.0 {
                c.err(
                    format!("{path}.gamma"),
                    format!("must lie in (1, 5] for an ideal gas, got {gamma}"),
                );
                ok = false;
            }
            ok &= c.positive(&format!("{path}.density"), density, "kg/m³");
            ok &= c.positive(&format!("{path}.pressure"), pressure, "Pa");
            ok.then(|| Medium {
                eos: EosKind::IdealGas,
                gamma,
                density,
                pressure,
                sound_speed: ideal_gas_sound_speed(gamma, pressure, density),
            })
        }
        MediumSpec::Tait {
            density,
            sound_speed,
            gamma,
            pressure,
        } => {
            let mut ok = c.positive(&format!("{path}.density"), density, "kg/m³");
            ok &= c.positive(&format!("{path}.sound_speed"), sound_speed, "m/s");
            if !gamma.is_finite() || !(1.0..=10.0).contains(&gamma) {
                c.err(
                    format!("{path}.gamma"),
                    format!("must lie in [1, 10] for Tait, got {gamma}"),
                );
                ok = false;
            }
            if !pressure.is_finite() || pressure < 0.0 {
                c.err(
                    format!("{path}.pressure"),
                    format!("must be a finite number ≥ 0 Pa, got {pressure}"),
                );
                ok = false;
            }
            ok.then_some(Medium {
                eos: EosKind::Tait,
                gamma,
                density,
                pressure,
                sound_speed,
            })
        }
    }
}

fn check_output(c: &mut Checker, o: &OutputSpec) {
    if let Some(rate) = o.field_rate
        && c.positive("output.field_rate", rate, "Hz")
        && rate > 1e6
    {
        c.err(
            "output.field_rate",
            format!("{rate} Hz is above the 1e6 Hz limit"),
        );
    }
    for (path, rate) in [
        ("output.sample_rate", o.sample_rate),
        ("output.line_rate", o.line_rate),
        ("output.diagnostics_rate", o.diagnostics_rate),
        ("output.body_rate", o.body_rate),
    ] {
        if c.positive(path, rate, "Hz") && rate > 1e8 {
            c.err(path, format!("{rate} Hz is above the 1e8 Hz limit"));
        }
    }
}

fn check_tube(c: &mut Checker, t: &TubeSpec) -> bool {
    let mut ok = c.positive("tube.length", t.length, "m");
    ok &= c.positive("tube.area", t.area, "m²");
    for (path, end) in [("tube.left", &t.left), ("tube.right", &t.right)] {
        if let EndSpec::Driven { motion } = end {
            ok &= check_motion(c, &format!("{path}.motion"), motion);
        }
    }
    ok
}

/// Checks a prescribed motion; shared by every moving boundary.
fn check_motion(c: &mut Checker, path: &str, m: &MotionSpec) -> bool {
    match m {
        MotionSpec::Constant {
            velocity,
            start,
            ramp,
        } => {
            let ok = c.finite(&format!("{path}.velocity"), *velocity);
            let mut times_ok = true;
            for (name, v) in [("start", *start), ("ramp", *ramp)] {
                if !v.is_finite() || v < 0.0 {
                    c.err(
                        format!("{path}.{name}"),
                        format!("must be a finite number ≥ 0 s, got {v}"),
                    );
                    times_ok = false;
                }
            }
            ok && times_ok
        }
        MotionSpec::Sine {
            amplitude,
            frequency,
            phase,
        } => {
            let a = c.finite(&format!("{path}.amplitude"), *amplitude);
            let f = c.positive(&format!("{path}.frequency"), *frequency, "Hz");
            let p = c.finite(&format!("{path}.phase"), *phase);
            a && f && p
        }
        MotionSpec::Table { time, velocity } => {
            check_table(c, path, "time", time, "velocity", velocity, 0.0)
        }
        // Scene::load reads the file into a table; one left here came as text.
        MotionSpec::Wav { .. } => {
            c.err(
                format!("{path}.path"),
                "a wav motion reads a file beside a scene file; this scene came as text (a \
                 request body), so give the samples as a `table` motion",
            );
            false
        }
    }
}

/// Two same-length columns, the first strictly increasing and ≥ `min_x`, all finite.
fn check_table(
    c: &mut Checker,
    path: &str,
    x_name: &str,
    x: &[f64],
    y_name: &str,
    y: &[f64],
    min_x: f64,
) -> bool {
    let before = c.errors.len();
    if x.is_empty() {
        c.err(format!("{path}.{x_name}"), "needs at least one sample");
    }
    if x.len() != y.len() {
        c.err(
            format!("{path}.{y_name}"),
            format!(
                "has {} values but {x_name} has {}; give one per sample",
                y.len(),
                x.len()
            ),
        );
    }
    for (i, v) in x.iter().enumerate() {
        if !v.is_finite() {
            c.err(
                format!("{path}.{x_name}[{i}]"),
                format!("must be finite, got {v}"),
            );
        } else if *v < min_x {
            c.err(
                format!("{path}.{x_name}[{i}]"),
                format!("must be ≥ {min_x}, got {v}"),
            );
        } else if i > 0 && *v <= x[i - 1] {
            c.err(
                format!("{path}.{x_name}[{i}]"),
                format!(
                    "must be greater than the previous value {}, got {v}",
                    x[i - 1]
                ),
            );
        }
    }
    for (i, v) in y.iter().enumerate() {
        if !v.is_finite() {
            c.err(
                format!("{path}.{y_name}[{i}]"),
                format!("must be finite, got {v}"),
            );
        }
    }
    c.errors.len() == before
}

fn check_lumped(
    c: &mut Checker,
    l: &LumpedSpec,
    tube: Option<&TubeSpec>,
    medium: Option<&Medium>,
    file: &SceneFile,
) -> Option<LumpedParams> {
    let mut ok = true;
    if l.masses < 3 || l.masses > MAX_MASSES {
        c.err(
            "lumped.masses",
            format!("must lie in 3 ..= {MAX_MASSES}, got {}", l.masses),
        );
        ok = false;
    }
    if !l.damping.is_finite() || l.damping < 0.0 {
        c.err(
            "lumped.damping",
            format!("must be a finite number ≥ 0 N·s/m, got {}", l.damping),
        );
        ok = false;
    }
    if l.courant.is_some() && l.dt.is_some() {
        c.err(
            "lumped.dt",
            "give either lumped.courant or lumped.dt, not both",
        );
        ok = false;
    }
    if let Some(courant) = l.courant
        && (!courant.is_finite() || courant <= 0.0 || courant > 4.0)
    {
        c.err(
            "lumped.courant",
            format!("must lie in (0, 4], got {courant}"),
        );
        ok = false;
    }
    if let Some(dt) = l.dt {
        ok &= c.positive("lumped.dt", dt, "s");
    }
    let (tube, medium) = (tube?, medium?);
    if !ok {
        return None;
    }
    let dx = tube.length / (l.masses - 1) as f64;
    let cfl_dt = dx / medium.sound_speed;
    let dt = match (l.dt, l.courant) {
        (Some(dt), _) => dt,
        (None, Some(courant)) => courant * cfl_dt,
        (None, None) => 0.5 * cfl_dt,
    };
    let courant = dt / cfl_dt;
    if courant >= 1.0 {
        c.warnings.push(format!(
            "lumped: Courant number {courant:.3} ≥ 1: position Verlet is unstable above 1 \
             (dt = {dt:.3e} s, Δx/c0 = {cfl_dt:.3e} s); expect the run to diverge"
        ));
    }
    let steps = (file.duration / dt).ceil();
    let work = steps * l.masses as f64;
    if work > MAX_WORK {
        c.err(
            "lumped.masses",
            format!(
                "{} masses × {steps:.3e} steps = {work:.3e} mass-updates exceeds the limit of \
                 {MAX_WORK:.0e}; use fewer masses or a shorter duration",
                l.masses
            ),
        );
        return None;
    }
    Some(LumpedParams {
        masses: l.masses,
        spring: l.spring,
        damping: l.damping,
        dt,
        dx,
        courant,
    })
}

fn check_excitations(c: &mut Checker, file: &SceneFile, tube: &TubeSpec, medium: Option<&Medium>) {
    let length = tube.length;
    let adiabatic = file
        .lumped
        .as_ref()
        .is_some_and(|l| l.spring == SpringLaw::Adiabatic);
    let p0 = medium.map_or(f64::INFINITY, |m| m.pressure);
    // An adiabatic spring cannot hold an absolute pressure at or below zero.
    let check_pressure = |c: &mut Checker, path: String, p: f64| {
        if !c.finite(&path, p) {
            return;
        }
        if adiabatic && p <= -p0 {
            c.err(
                path,
                format!(
                    "{p} Pa is at or below −p0 = {} Pa: absolute pressure would be ≤ 0",
                    -p0
                ),
            );
        }
    };
    for (i, e) in file.excitation.iter().enumerate() {
        let path = format!("excitation[{i}]");
        match e {
            ExcitationSpec::Impulse { at, pressure } => {
                if c.finite(&format!("{path}.at"), *at) && (*at <= 0.0 || *at >= length) {
                    c.err(
                        format!("{path}.at"),
                        format!("{at} m lies outside the tube's interior (0 .. {length} m)"),
                    );
                }
                check_pressure(c, format!("{path}.pressure"), *pressure);
            }
            ExcitationSpec::Triangle {
                center,
                width,
                amplitude,
            } => {
                c.in_tube(&format!("{path}.center"), *center, length);
                c.positive(&format!("{path}.width"), *width, "m");
                check_pressure(c, format!("{path}.amplitude"), *amplitude);
            }
            ExcitationSpec::PressureTable { x, pressure } => {
                if check_table(c, &path, "x", x, "pressure", pressure, 0.0) {
                    if let Some(last) = x.last().filter(|&&v| v > length) {
                        c.err(
                            format!("{path}.x[{}]", x.len() - 1),
                            format!("{last} m lies outside the tube (0 .. {length} m)"),
                        );
                    }
                    for (j, p) in pressure.iter().enumerate() {
                        check_pressure(c, format!("{path}.pressure[{j}]"), *p);
                    }
                }
            }
            ExcitationSpec::RadialPulse { .. }
            | ExcitationSpec::PressurePulse { .. }
            | ExcitationSpec::TemperatureGradient { .. }
            | ExcitationSpec::Region { .. } => {
                c.err(
                    format!("{path}.kind"),
                    "this excitation belongs to method \"sph\"",
                );
            }
            ExcitationSpec::Solitary {
                center,
                width,
                amplitude,
                ..
            } => {
                c.in_tube(&format!("{path}.center"), *center, length);
                match width {
                    Some(w) => {
                        c.positive(&format!("{path}.width"), *w, "m");
                    }
                    None if !adiabatic => c.err(
                        format!("{path}.width"),
                        "is required with linear springs (a linear lattice has no solitary \
                         wave whose width could be derived)",
                    ),
                    None if *amplitude <= 0.0 => c.err(
                        format!("{path}.width"),
                        "is required for a rarefaction (amplitude ≤ 0): only compressive \
                         solitary waves have a derived width",
                    ),
                    None => {}
                }
                check_pressure(c, format!("{path}.amplitude"), *amplitude);
            }
        }
    }
}

fn check_name(c: &mut Checker, path: &str, name: &str, seen: &mut Vec<String>) {
    if name.is_empty() {
        c.err(path, "must not be empty");
    } else if let Some(bad) = name
        .chars()
        .find(|ch| !(ch.is_ascii_alphanumeric() || matches!(ch, '-' | '_' | '.')))
    {
        c.err(
            path,
            format!("{name:?} contains {bad:?}; use letters, digits, '-', '_' or '.'"),
        );
    } else if seen.iter().any(|s| s == name) {
        c.err(
            path,
            format!("{name:?} is used twice; names must be unique"),
        );
    }
    seen.push(name.to_string());
}

/// A rigid body: name, shape inside the domain, mass, inertia, initial motion, constraint
/// and wall model, each problem naming its field.
fn check_body(
    c: &mut Checker,
    path: &str,
    b: &BodySpec,
    spec: &SphSpec,
    region: &Region,
    names: &mut Vec<String>,
) {
    let dims = spec.dims;
    check_name(c, &format!("{path}.name"), &b.name, names);
    let shape_path = format!("{path}.shape");
    match &b.shape {
        ShapeSpec::Box { min, max } => {
            let lo = c.point_in(&format!("{shape_path}.min"), min, region);
            let hi = c.point_in(&format!("{shape_path}.max"), max, region);
            if let (Some(lo), Some(hi)) = (lo, hi)
                && let Some(d) = (0..dims).find(|&d| hi[d] - lo[d] < spec.spacing)
            {
                c.err(
                    format!("{shape_path}.max"),
                    format!(
                        "the box spans {} m along axis {d}, less than the spacing {} m: it \
                             would hold no particles",
                        hi[d] - lo[d],
                        spec.spacing
                    ),
                );
            }
        }
        ShapeSpec::Sphere { center, radius } => {
            c.point_in(&format!("{shape_path}.center"), center, region);
            if c.positive(&format!("{shape_path}.radius"), *radius, "m") && *radius < spec.spacing {
                c.err(
                    format!("{shape_path}.radius"),
                    format!(
                        "{radius} m is below the spacing {} m: the sphere would hold no \
                             particles",
                        spec.spacing
                    ),
                );
            }
        }
        // Loading failed and said why (or a text scene named a file it cannot read).
        ShapeSpec::Mesh { .. } => {}
        ShapeSpec::Triangles { .. } if dims != 3 => {
            c.err(
                &shape_path,
                format!("a triangle mesh is 3-D; this scene is {dims}-D (use a box or sphere)"),
            );
        }
        ShapeSpec::Triangles { .. } => match b.shape.shape() {
            Ok(shape) => {
                let (lo, hi) = shape.bounds(3);
                let size = hi - lo;
                let inside = (0..3).all(|d| lo[d] >= region.min[d] && hi[d] <= region.max[d]);
                if !inside {
                    c.err(
                        &shape_path,
                        format!(
                            "the mesh spans {:?} .. {:?} m, outside {} (a file in millimetres \
                             needs scale = 0.001)",
                            [lo.x, lo.y, lo.z],
                            [hi.x, hi.y, hi.z],
                            region.describe()
                        ),
                    );
                } else if let Shape::Mesh(mesh) = &shape
                    && let work = mesh.triangles.len() as f64
                        * (0..3)
                            .map(|d| size[d] / spec.spacing + 2.0)
                            .product::<f64>()
                    && work > MAX_MESH_WORK
                {
                    c.err(
                        &shape_path,
                        format!(
                            "{} triangles over the lattice points of the mesh's box need \
                             {work:.3e} point-triangle tests to turn into particles, too long \
                             (limit {MAX_MESH_WORK:.0e}): use a coarser mesh or spacing",
                            mesh.triangles.len(),
                        ),
                    );
                } else if size.min() < spec.spacing {
                    c.err(
                        &shape_path,
                        format!(
                            "the mesh is {:.3e} m thin along one axis, less than the spacing {} \
                             m: it would hold no particles",
                            size.min(),
                            spec.spacing
                        ),
                    );
                }
            }
            Err(why) => {
                c.err(&shape_path, why);
            }
        },
    }
    let moves = !matches!(
        b.constraint,
        ConstraintSpec::Fixed | ConstraintSpec::Prescribed { .. }
    );
    if let Some(m) = b.mass {
        c.positive(&format!("{path}.mass"), m, "kg");
    }
    if let Some(d) = b.density {
        c.positive(&format!("{path}.density"), d, "kg/m³");
    }
    if moves && b.mass.is_none() && b.density.is_none() {
        c.err(
            format!("{path}.density"),
            "a body that moves under the fluid's forces needs a density (or a mass)",
        );
    }
    let inertia_counts: &[usize] = match dims {
        1 => &[0],
        2 => &[0, 1],
        _ => &[0, 3, 9],
    };
    if !inertia_counts.contains(&b.inertia.len()) {
        c.err(
            format!("{path}.inertia"),
            match dims {
                1 => "a 1-D body does not rotate: leave inertia out".to_string(),
                2 => format!("give 1 number (about z), got {}", b.inertia.len()),
                _ => format!(
                    "give 3 numbers (the diagonal) or 9 (row by row), got {}",
                    b.inertia.len()
                ),
            },
        );
    } else if !b.inertia.is_empty() {
        let full = match b.inertia.len() {
            1 => nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, b.inertia[0])),
            3 => {
                nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::from_column_slice(&b.inertia))
            }
            _ => nalgebra::Matrix3::from_row_slice(&b.inertia),
        };
        let symmetric = (full - full.transpose()).norm() <= 1e-9 * full.norm();
        let positive = full.iter().all(|x| x.is_finite())
            && symmetric
            && full.symmetric_eigenvalues().iter().all(|&e| e > 0.0);
        if !positive {
            c.err(
                format!("{path}.inertia"),
                format!(
                    "must be a symmetric positive-definite tensor (kg m²), got {:?}",
                    b.inertia
                ),
            );
        }
    }
    if !b.velocity.is_empty()
        && (b.velocity.len() != dims || b.velocity.iter().any(|v| !v.is_finite()))
    {
        c.err(
            format!("{path}.velocity"),
            format!("give {dims} finite components (m/s), got {:?}", b.velocity),
        );
    }
    let spins = match dims {
        1 => 0,
        2 => 1,
        _ => 3,
    };
    if !b.angular_velocity.is_empty()
        && (b.angular_velocity.len() != spins || b.angular_velocity.iter().any(|v| !v.is_finite()))
    {
        c.err(
            format!("{path}.angular_velocity"),
            match dims {
                1 => "a 1-D body does not rotate: leave angular_velocity out".to_string(),
                _ => format!(
                    "give {spins} finite component(s) (rad/s), got {:?}",
                    b.angular_velocity
                ),
            },
        );
    }
    let cpath = format!("{path}.constraint");
    let axis_ok = |c: &mut Checker, field: &str, axis: &[f64], n: usize| {
        if axis.len() != n || axis.iter().any(|x| !x.is_finite()) || axis.iter().all(|x| *x == 0.0)
        {
            c.err(
                format!("{cpath}.{field}"),
                format!("give {n} finite components, not all zero, got {axis:?}"),
            );
        }
    };
    let spring_ok = |c: &mut Checker, spring: &Option<SpringSpec>| {
        if let Some(s) = spring {
            for (name, v) in [("stiffness", s.stiffness), ("damping", s.damping)] {
                if !v.is_finite() || v < 0.0 {
                    c.err(
                        format!("{cpath}.spring.{name}"),
                        format!("must be a finite number ≥ 0, got {v}"),
                    );
                }
            }
        }
    };
    match &b.constraint {
        ConstraintSpec::Free { spring } => spring_ok(c, spring),
        ConstraintSpec::Fixed => {}
        ConstraintSpec::Slider { axis, spring } => {
            axis_ok(c, "axis", axis, dims);
            spring_ok(c, spring);
        }
        ConstraintSpec::Pivot {
            pivot,
            axis,
            spring,
        } => {
            if dims == 1 {
                c.err(&cpath, "a 1-D body cannot rotate about a pivot");
            } else {
                let p = pivot.coords();
                if p.len() != dims || p.iter().any(|x| !x.is_finite()) {
                    c.err(
                        format!("{cpath}.pivot"),
                        format!("give {dims} finite coordinates (m), got {p:?}"),
                    );
                }
                if dims == 2 && !axis.is_empty() {
                    c.err(
                        format!("{cpath}.axis"),
                        "a 2-D body turns about z: leave axis out",
                    );
                } else if dims == 3 {
                    axis_ok(c, "axis", axis, 3);
                }
            }
            if !b.velocity.is_empty() {
                c.err(
                    format!("{path}.velocity"),
                    "a pivoted body's velocity follows from its angular velocity: leave it out",
                );
            }
            spring_ok(c, spring);
        }
        ConstraintSpec::Prescribed { axis, motion } => {
            axis_ok(c, "axis", axis, dims);
            check_motion(c, &format!("{cpath}.motion"), motion);
            if !b.velocity.is_empty() || !b.angular_velocity.is_empty() {
                c.err(
                    format!("{path}.velocity"),
                    "a prescribed body moves as its motion says: leave velocity and \
                     angular_velocity out",
                );
            }
        }
    }
    if !matches!(
        b.model,
        WallModel::Dynamic | WallModel::Adami | WallModel::LennardJones
    ) {
        c.err(
            format!("{path}.model"),
            "a body is dynamic, adami or lennard-jones; mirror models apply to the domain's faces",
        );
    }
}

/// Where probes and lines may lie: the tube, or the SPH domain.
struct Region {
    what: &'static str,
    min: Vec<f64>,
    max: Vec<f64>,
}

impl Region {
    fn describe(&self) -> String {
        if self.min.len() == 1 {
            format!("{} ({} .. {} m)", self.what, self.min[0], self.max[0])
        } else {
            format!("{} ({:?} .. {:?} m)", self.what, self.min, self.max)
        }
    }
}

impl Checker {
    /// A point with one coordinate per dimension, inside `region`.
    fn point_in(&mut self, path: &str, point: &Point, region: &Region) -> Option<Vec<f64>> {
        let coords = point.coords();
        let dims = region.min.len();
        if coords.len() != dims {
            self.err(
                path,
                if dims == 1 {
                    format!(
                        "{} is 1-D: give one coordinate (a number), got {} coordinates",
                        region.what,
                        coords.len()
                    )
                } else {
                    format!(
                        "{} is {dims}-D: give {dims} coordinates, got {}",
                        region.what,
                        coords.len()
                    )
                },
            );
            return None;
        }
        if let Some(bad) = coords.iter().find(|x| !x.is_finite()) {
            self.err(path, format!("must be finite, got {bad}"));
            return None;
        }
        let inside = coords
            .iter()
            .zip(region.min.iter().zip(&region.max))
            .all(|(x, (lo, hi))| x >= lo && x <= hi);
        if !inside {
            let shown = if dims == 1 {
                format!("{} m", coords[0])
            } else {
                format!("{coords:?} m")
            };
            self.err(path, format!("{shown} lies outside {}", region.describe()));
            return None;
        }
        Some(coords)
    }
}

fn check_probes_and_lines(c: &mut Checker, file: &SceneFile, region: &Region) {
    let mut names = Vec::new();
    for (i, p) in file.probes.iter().enumerate() {
        check_name(c, &format!("probes[{i}].name"), &p.name, &mut names);
        c.point_in(&format!("probes[{i}].at"), &p.at, region);
    }
    let samples = (file.duration * file.output.sample_rate).ceil() * file.probes.len() as f64;
    if samples > MAX_SAMPLES {
        c.err(
            "output.sample_rate",
            format!(
                "{samples:.3e} probe samples (duration × sample_rate × probes) exceeds the \
                 limit of {MAX_SAMPLES:.0e}"
            ),
        );
    }
    let mut names = Vec::new();
    for (i, l) in file.lines.iter().enumerate() {
        check_name(c, &format!("lines[{i}].name"), &l.name, &mut names);
        c.point_in(&format!("lines[{i}].from"), &l.from, region);
        c.point_in(&format!("lines[{i}].to"), &l.to, region);
        if l.points < 2 || l.points > MAX_LINE_POINTS {
            c.err(
                format!("lines[{i}].points"),
                format!("must lie in 2 ..= {MAX_LINE_POINTS}, got {}", l.points),
            );
        }
    }
}

/// A domain box of `dims` coordinates that is a whole number of `spacing`s along each axis:
/// its corners and cells per axis (`cells` is short when something is wrong).
fn check_domain(
    c: &mut Checker,
    table: &str,
    dims: usize,
    spacing: f64,
    domain: &BoxSpec,
) -> (Vec<f64>, Vec<f64>, Vec<usize>) {
    let (min, max) = (domain.min.coords(), domain.max.coords());
    for (path, p) in [
        (format!("{table}.domain.min"), &min),
        (format!("{table}.domain.max"), &max),
    ] {
        if p.len() != dims {
            c.err(
                path,
                format!(
                    "give {dims} coordinates for a {dims}-D scene, got {}",
                    p.len()
                ),
            );
        } else if p.iter().any(|x| !x.is_finite()) {
            c.err(path, "must be finite");
        }
    }
    let mut cells = Vec::new();
    if min.len() == dims && max.len() == dims && spacing > 0.0 {
        for d in 0..dims {
            let extent = max[d] - min[d];
            if extent.is_nan() || extent <= 0.0 {
                c.err(
                    format!("{table}.domain.max"),
                    format!(
                        "must exceed {table}.domain.min in every coordinate (axis {d}: {} ≤ {})",
                        max[d], min[d]
                    ),
                );
                continue;
            }
            let n = extent / spacing;
            if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
                c.err(
                    format!("{table}.spacing"),
                    format!("axis {d}: the domain's extent {extent} m is {n:.4} spacings; make it a whole number"),
                );
            }
            cells.push(n.round().max(1.0) as usize);
        }
    }
    (min, max, cells)
}

/// A radial velocity pulse or a pressure pulse inside `region`.
fn check_pulse(
    c: &mut Checker,
    path: &str,
    e: &ExcitationSpec,
    region: &Region,
    medium: Option<&Medium>,
) {
    match e {
        ExcitationSpec::RadialPulse {
            center,
            amplitude,
            width,
        } => {
            c.point_in(&format!("{path}.center"), center, region);
            c.finite(&format!("{path}.amplitude"), *amplitude);
            c.positive(&format!("{path}.width"), *width, "m");
        }
        ExcitationSpec::PressurePulse {
            center,
            amplitude,
            width,
        } => {
            c.point_in(&format!("{path}.center"), center, region);
            if c.finite(&format!("{path}.amplitude"), *amplitude)
                && medium.is_some_and(|m| *amplitude <= -m.pressure)
            {
                c.err(
                    format!("{path}.amplitude"),
                    "absolute pressure would be ≤ 0",
                );
            }
            c.positive(&format!("{path}.width"), *width, "m");
        }
        _ => {}
    }
}

/// A piston on a face the domain has, with a valid motion.
fn check_piston(c: &mut Checker, table: &str, dims: usize, piston: &PistonSpec) {
    if piston.face.axis() >= dims {
        c.err(
            format!("{table}.piston.face"),
            format!("a {dims}-D domain has no {} face", piston.face.name()),
        );
    }
    check_motion(c, &format!("{table}.piston.motion"), &piston.motion);
}

fn check_fdtd(
    c: &mut Checker,
    spec: &FdtdSpec,
    file: &SceneFile,
    medium: Option<&Medium>,
) -> Option<FdtdParams> {
    let before = c.errors.len();
    let dims = spec.dims;
    if !(1..=3).contains(&dims) {
        c.err("fdtd.dims", format!("must be 1, 2 or 3, got {dims}"));
        return None;
    }
    c.positive("fdtd.spacing", spec.spacing, "m");
    if let Some(dt) = spec.dt {
        c.positive("fdtd.dt", dt, "s");
    } else if !spec.courant.is_finite() || spec.courant <= 0.0 || spec.courant > 2.0 {
        c.err(
            "fdtd.courant",
            format!("must lie in (0, 2], got {}", spec.courant),
        );
    }
    let (min, max, cells) = check_domain(c, "fdtd", dims, spec.spacing, &spec.domain);
    if let Some(piston) = &spec.piston {
        check_piston(c, "fdtd", dims, piston);
    }
    let region = Region {
        what: "the domain",
        min,
        max,
    };
    if region.min.len() == dims && region.max.len() == dims {
        check_probes_and_lines(c, file, &region);
        for (i, e) in file.excitation.iter().enumerate() {
            let path = format!("excitation[{i}]");
            match e {
                ExcitationSpec::RadialPulse { .. } | ExcitationSpec::PressurePulse { .. } => {
                    check_pulse(c, &path, e, &region, medium)
                }
                _ => c.err(
                    format!("{path}.kind"),
                    "FDTD (linear acoustics) takes radial-pulse and pressure-pulse excitations",
                ),
            }
        }
    }
    if c.errors.len() > before || cells.len() != dims {
        return None;
    }
    let medium = medium?;
    let mut all = [1usize; 3];
    all[..dims].copy_from_slice(&cells);
    let count: f64 = all.iter().map(|&n| n as f64).product();
    if count > MAX_CELLS {
        c.err(
            "fdtd.spacing",
            format!(
                "{count:.3e} cells exceeds the limit of {MAX_CELLS:.0e}; use a coarser spacing"
            ),
        );
        return None;
    }
    let limit = 1.0 / (dims as f64).sqrt();
    let dt = spec
        .dt
        .unwrap_or(spec.courant * spec.spacing / medium.sound_speed);
    let courant = medium.sound_speed * dt / spec.spacing;
    if courant > limit * (1.0 + 1e-12) {
        c.warnings.push(format!(
            "the Courant number c0 dt / dx = {courant:.4} exceeds the {dims}-D stability limit \
             1/√{dims} = {limit:.4}: expect the run to diverge"
        ));
    }
    let steps = (file.duration / dt).ceil();
    if steps * count > MAX_WORK {
        c.err(
            "fdtd.spacing",
            format!(
                "{count:.3e} cells × {steps:.3e} steps exceeds the work limit of {MAX_WORK:.0e}"
            ),
        );
        return None;
    }
    Some(FdtdParams {
        dims,
        spacing: spec.spacing,
        cells: all,
        dt,
        courant,
    })
}

/// The growth of the acoustic energy that the thesis' leapfrog (rates at t from values
/// predicted with the previous step's rates) gives grid-scale sound without viscosity
/// (α = 0), over `steps` steps at Courant number `courant` = c0 dt / h (None with α > 0).
/// In 2-D and 3-D a fit to measurements (tests/sph_cpu.rs
/// `the_thesis_leapfrog_grows_inviscid_sound_in_2d`; cubic spline, κ 1.3, closed boxes):
/// per step 1.73e-3 (2-D) and 4.1e-3 (3-D) at 0.3, falling as courant^6.5 (×1.08 over
/// 4000 steps at 0.15; κ 1 and 2, at 0.39 and 0.195, within ×2 of the fit).
///
/// In 1-D the growth waits: a closed 1-D tube (a 1 Pa pulse 4 spacings wide, κ 1, mirror
/// or dynamic walls, 0.3) holds its energy within ×1.2 for 2000 steps, then grows at 4.3e-3
/// per step from about step 3300 (×26 by step 4000, ×1e5 by 6000, diverged at 9202; κ 1.3
/// at step 6251; the bundled sph-piston-1d run for 58 ms diverges at step 9482); at 0.15
/// ×1.24 by step 40 000.
pub fn inviscid_growth(dims: usize, alpha: f64, courant: f64, steps: f64) -> Option<f64> {
    if alpha > 0.0 {
        return None;
    }
    let scale = (courant / 0.3).powf(6.5);
    let exponent = match dims {
        1 => 4.3e-3 * scale * (steps - 3300.0).max(0.0),
        2 => 1.73e-3 * scale * steps,
        _ => 4.1e-3 * scale * steps,
    };
    Some(exponent.exp())
}

/// A sine-driven mirror-type piston face (mirror images, also under the mirrored
/// first-principle walls: 0.747 dB measured there) in 1-D at κ ≤ 1.15 on the staggered integrator
/// without a density diffusion, for more than 20 periods: measured to grow grid noise next
/// to the piston (docs/studies.md: the bundled tube at 2 kHz, 1 cm/s for 25 ms, 14.4 Pa
/// where the standing wave is 8.6; `sphonic study matrix`: 1 kHz at 100 particles per
/// wavelength, 0.75 dB per 10 wavelengths lost to it over 50 periods), which Antuono's
/// δ-SPH removes (8.61 Pa; 0.001 dB).
fn driven_mirror_warning(
    c: &mut Checker,
    spec: &SphSpec,
    dims: usize,
    duration: f64,
    stabilised: bool,
) {
    use crate::scene::{Integrator, MotionSpec};
    let Some(piston) = &spec.piston else { return };
    let MotionSpec::Sine { frequency, .. } = &piston.motion else {
        return;
    };
    let mirror = matches!(
        spec.walls.model(piston.face),
        WallModel::Mirror
            | WallModel::MirrorNoSlip
            | WallModel::MirrorCorner
            | WallModel::FirstPrincipleMirrored
            | WallModel::FirstPrincipleLatticeMirrored
    );
    let periods = duration * frequency;
    if dims == 1
        && mirror
        && spec.kappa <= 1.15
        && spec.integrator == Integrator::Staggered
        && !stabilised
        && periods > 20.0
    {
        c.warnings.push(format!(
            "a sine piston on a mirror wall in 1-D at kappa {} for {periods:.0} periods: \
             measured to grow grid noise next to the piston on the staggered integrator (the \
             bundled tube at 2 kHz, 1 cm/s for 25 ms: 14.4 Pa where 8.6 Pa is right; 1 kHz at \
             100 particles per wavelength: 0.75 dB per 10 wavelengths lost over 50 periods); \
             sph.stabilisation = {{ kind = \"delta-sph\", delta = 0.1, form = \"antuono\" }} \
             holds both (8.61 Pa, 0.001 dB), or use adami walls",
            spec.kappa
        ));
    }
}

/// A piston driving a 2-D or 3-D duct for 10 transits or more, on the staggered integrator,
/// with side walls other than mirror-corner: the 2-D stability matrix (a tube four spacings
/// across, a 1 Pa step for 20 transits) measured the plateaus and the top of the staircase
/// off along such side walls, where mirror-corner walls hold them (docs/studies.md).
fn duct_side_wall_warning(c: &mut Checker, spec: &SphSpec, dims: usize, duration: f64, c0: f64) {
    use crate::scene::Integrator;
    let Some(piston) = &spec.piston else { return };
    if dims < 2 || spec.integrator != Integrator::Staggered {
        return;
    }
    let axis = piston.face.axis();
    let (lo, hi) = (spec.domain.min.coords(), spec.domain.max.coords());
    // A piston face beyond the domain's dimensions is refused elsewhere; never index past it.
    if axis >= lo.len().min(hi.len()) {
        return;
    }
    let transits = duration * c0 / (hi[axis] - lo[axis]).abs().max(f64::MIN_POSITIVE);
    if transits < 10.0 {
        return;
    }
    let measured = |m: WallModel| match m {
        WallModel::Mirror | WallModel::MirrorNoSlip => Some("12 % and +47 %"),
        WallModel::Adami => Some("1.4 % and +23 %"),
        WallModel::FirstPrincipleLatticeMirrored | WallModel::FirstPrincipleMirrored => {
            Some("1.2 % and +27 %")
        }
        WallModel::Dynamic => Some("25 % and +55 %"),
        _ => None,
    };
    for face in Face::ALL
        .iter()
        .filter(|f| f.axis() < dims && f.axis() != axis)
    {
        let model = spec.walls.model(*face);
        if let Some(figures) = measured(model) {
            c.warnings.push(format!(
                "sph.walls.{}: {} side walls along a piston's duct for {transits:.0} transits: \
                 measured (a 2-D tube four spacings across, a 1 Pa step over 20 transits, \
                 staggered integrator) the worst plateau and the staircase's top off by \
                 {figures}; mirror-corner side walls hold them within 0.72 % and +1.2 %",
                face.name(),
                model.name()
            ));
            return;
        }
    }
}

/// `sph.integrator = "auto"` made concrete: the staggered leapfrog for gases (measured to
/// hold where the thesis' predictor diverges: `sphonic study matrix`, docs/studies.md), the
/// predictor where any medium is a Tait liquid.
fn resolve_integrator(mut file: SceneFile) -> SceneFile {
    use crate::scene::{Integrator, MediumSpec};
    let tait = |m: &MediumSpec| matches!(m, MediumSpec::Tait { .. });
    let liquid = tait(&file.medium)
        || file
            .sph
            .as_ref()
            .is_some_and(|s| s.media.iter().any(|r| tait(&r.medium)));
    if let Some(sph) = file.sph.as_mut()
        && sph.integrator == Integrator::Auto
    {
        sph.integrator = if liquid {
            Integrator::Predictor
        } else {
            Integrator::Staggered
        };
    }
    file
}

/// Warnings for settings the stability runs of issue 17 measured to fail within a scene's
/// duration (docs/studies.md, "Stabilisation"): each names the measurement and the setting
/// that fixes it. `stabilised`: a density-diffusing stabilisation is on.
fn sph_stability_warnings(
    c: &mut Checker,
    spec: &SphSpec,
    dims: usize,
    steps: f64,
    stabilised: bool,
    sound_speed: f64,
) {
    use crate::scene::{Integrator, MotionSpec, Stabilisation};
    let inviscid = spec.viscosity.alpha == 0.0;
    // The piston's largest speed out of the domain (a rarefaction), as a Mach number.
    let rarefaction = spec.piston.as_ref().map_or(0.0, |p| match &p.motion {
        MotionSpec::Sine { amplitude, .. } => amplitude.abs(),
        MotionSpec::Constant { velocity, .. } => (-velocity).max(0.0),
        MotionSpec::Table { velocity, .. } => velocity.iter().fold(0.0, |m: f64, v| m.max(-v)),
        MotionSpec::Wav { gain, .. } => gain.abs(),
    }) / sound_speed;
    if spec.pressure == PressureMode::Gauge && rarefaction >= 0.0195 {
        c.warnings.push(format!(
            "sph.pressure = \"gauge\" with the piston drawing back at Mach {rarefaction:.3}: \
             measured at Mach 0.02 (a 1 kHz sine piston, 1-D, kappa 1, 40 particles per \
             wavelength) the fundamental at half the shock distance is 43 % low on the \
             staggered integrator and 94 % low on the predictor (where p' < 0 the particles \
             pair up); pressure = \"absolute\" holds it within 0.3 % (second harmonic 14 % \
             below Fubini's)"
        ));
    }
    if inviscid
        && dims >= 2
        && spec.pressure == PressureMode::Absolute
        && !stabilised
        && steps > 500.0
    {
        c.warnings.push(format!(
            "sph.pressure = \"absolute\" without viscosity in {dims}-D: measured to diverge (a \
             closed box with a 1 Pa pulse, kappa 1.3: 2-D at step 660, 3-D at step 1432) where \
             gauge pressure with sph.integrator = \"staggered\" stays within 1 %; this scene \
             runs {steps:.0} steps"
        ));
    }
    let adami = Face::ALL
        .iter()
        .filter(|f| f.axis() < dims)
        .any(|&f| spec.walls.model(f) == WallModel::Adami);
    if inviscid && dims >= 2 && adami && spec.integrator == Integrator::Staggered && steps > 6000.0
    {
        c.warnings.push(format!(
            "adami walls under sph.integrator = \"staggered\" without viscosity: a closed 2-D \
             box's acoustic energy grows x1.06 in 2000 steps and x8.3 in 20 000 (mirror walls: \
             within 1 %); this scene runs {steps:.0} steps: use mirror or mirror-corner walls, \
             or viscosity alpha = 0.1"
        ));
    }
    match spec.stabilisation {
        Stabilisation::Riemann {
            limit_density: false,
            ..
        } => c.warnings.push(
            "sph.stabilisation = \"riemann\": its density term is a diffusion of delta ~ 0.5; \
             measured on a 2 kHz plane wave: a loss of 5 dB per wavelength at 20 particles per \
             wavelength (delta-sph-antuono: 0.01); fine for shocks, not for sound"
                .into(),
        ),
        Stabilisation::Riemann {
            limit_density: true,
            ..
        } if inviscid && spec.integrator == Integrator::Predictor => c.warnings.push(
            "sph.stabilisation = \"riemann\" with limit_density leaves linear sound \
             unstabilised: under the predictor leapfrog a 1-D sine piston grew to 644 Pa (a \
             4 Pa wave) in 25 ms; use sph.integrator = \"staggered\""
                .into(),
        ),
        Stabilisation::DeltaSph {
            delta,
            form: crate::scene::DeltaForm::Molteni,
        } if delta > 0.0 => c.warnings.push(format!(
            "sph.stabilisation delta-sph (Molteni) diffuses resolved sound too: measured loss \
             {:.2} dB per wavelength at 20 particles per wavelength (1-D plane wave, 2 kHz; \
             linear in delta); form = \"antuono\" loses 0.01",
            0.9 * delta / 0.1
        )),
        _ => {}
    }
}

fn check_sph(
    c: &mut Checker,
    spec: &SphSpec,
    file: &SceneFile,
    medium: Option<&Medium>,
) -> Option<SphParams> {
    let before = c.errors.len();
    let dims = spec.dims;
    if !(1..=3).contains(&dims) {
        c.err("sph.dims", format!("must be 1, 2 or 3, got {dims}"));
        return None;
    }
    c.positive("sph.spacing", spec.spacing, "m");
    if !spec.kappa.is_finite() || spec.kappa < 0.5 || spec.kappa > 4.0 {
        c.err(
            "sph.kappa",
            format!("must lie in 0.5 ..= 4, got {}", spec.kappa),
        );
    }
    for (path, v) in [
        ("sph.viscosity.alpha", spec.viscosity.alpha),
        ("sph.viscosity.beta", spec.viscosity.beta),
    ] {
        if !v.is_finite() || v < 0.0 {
            c.err(path, format!("must be a finite number ≥ 0, got {v}"));
        }
    }
    match spec.stabilisation {
        crate::scene::Stabilisation::DeltaSph { delta: v, .. } if !v.is_finite() || v < 0.0 => {
            c.err(
                "sph.stabilisation.delta",
                format!("must be a finite number ≥ 0, got {v}"),
            );
        }
        crate::scene::Stabilisation::Riemann { eta: v, .. } if !v.is_finite() || v < 0.0 => {
            c.err(
                "sph.stabilisation.eta",
                format!("must be a finite number ≥ 0, got {v}"),
            );
        }
        _ => {}
    }
    if !spec.xsph.is_finite() || !(0.0..=1.0).contains(&spec.xsph) {
        c.err(
            "sph.xsph",
            format!("must lie in 0 ..= 1, got {}", spec.xsph),
        );
    }
    if let Some(dt) = spec.dt {
        c.positive("sph.dt", dt, "s");
    }
    if !spec.cfl.is_finite() || spec.cfl <= 0.0 || spec.cfl > 2.0 {
        c.err("sph.cfl", format!("must lie in (0, 2], got {}", spec.cfl));
    }
    if !spec.gravity.is_empty() {
        if spec.gravity.len() != dims {
            c.err(
                "sph.gravity",
                format!(
                    "give {dims} components (one per dimension), got {}",
                    spec.gravity.len()
                ),
            );
        } else if spec.gravity.iter().any(|g| !g.is_finite()) {
            c.err("sph.gravity", "must be finite");
        }
    }
    let (min, max, cells) = check_domain(c, "sph", dims, spec.spacing, &spec.domain);
    for face in Face::ALL.iter().filter(|f| f.axis() >= dims) {
        let named = match face {
            Face::YMin => spec.walls.y_min,
            Face::YMax => spec.walls.y_max,
            Face::ZMin => spec.walls.z_min,
            Face::ZMax => spec.walls.z_max,
            _ => None,
        };
        if named.is_some() {
            c.err(
                format!("sph.walls.{}", face.name()),
                format!("a {dims}-D domain has no {} face", face.name()),
            );
        }
    }
    if let Some(piston) = &spec.piston {
        check_piston(c, "sph", dims, piston);
    }
    if spec.variable_h {
        let face = Face::ALL.iter().filter(|f| f.axis() < dims).find(|&&f| {
            matches!(spec.walls.model(f), WallModel::Adami)
                || spec.walls.model(f).first_principle().is_some()
        });
        if let Some(&face) = face {
            c.err(
                format!("sph.walls.{}", face.name()),
                format!(
                    "{} walls take one fixed h (their extrapolation or tabulated integrals); \
                     with sph.variable_h use dynamic, mirror or repulsive walls",
                    spec.walls.model(face).name()
                ),
            );
        }
        if spec.obstacles.iter().any(|o| o.model == WallModel::Adami) {
            c.err(
                "sph.obstacles",
                "adami obstacles take one fixed h: with sph.variable_h use dynamic obstacles",
            );
        }
        if !spec.bodies.is_empty() {
            c.err(
                "sph.variable_h",
                "rigid bodies run with a fixed h: leave variable_h out of a scene with bodies",
            );
        }
    }
    let first_principle = Face::ALL
        .iter()
        .filter(|f| f.axis() < dims)
        .find(|&&f| spec.walls.model(f).first_principle().is_some());
    if let (Some(face), DensityMode::Summation) = (first_principle, spec.density) {
        c.warnings.push(format!(
            "sph.walls.{}: a first-principle wall with summation density has no restoring \
             force normal to the wall (the kernel completeness divides out what a particle \
             moving towards it loses), so particles drift into it: use density = \
             \"continuity\"",
            face.name()
        ));
    }
    // The thesis' first-principle form does net work at a resting wall; in 1-D that stays
    // small, in 2-D and 3-D it feeds a growing mode (tests/sph_cpu.rs measures it).
    let thesis_form = Face::ALL.iter().filter(|f| f.axis() < dims).find(|&&f| {
        spec.walls
            .model(f)
            .first_principle()
            .is_some_and(|fp| !fp.mirrored)
    });
    if let (Some(&face), true) = (thesis_form, dims >= 2) {
        let model = spec.walls.model(face).name();
        c.warnings.push(format!(
            "sph.walls.{}: the thesis' {model} wall does net work on the fluid at rest (its \
             velocity terms take factor 1, its pressure term 2): in {dims}-D that grows a \
             mode (a closed 2-D box with a 1 Pa pulse diverges within 4000 steps); \
             {model}-mirrored keeps it passive",
            face.name()
        ));
    }
    let region = Region {
        what: "the domain",
        min: min.clone(),
        max: max.clone(),
    };
    let mut media = Vec::with_capacity(spec.media.len());
    for (i, region) in spec.media.iter().enumerate() {
        let path = format!("sph.media[{i}]");
        if let Some(m) = check_medium(c, &format!("{path}.medium"), &region.medium) {
            if let Some(scene) = medium
                && (m.pressure - scene.pressure).abs() > 1e-9 * scene.pressure.max(1.0)
            {
                c.err(
                    format!("{path}.medium.pressure"),
                    format!(
                        "{} Pa differs from the scene medium's ambient {} Pa: media at rest \
                         share one pressure (the gauge form subtracts it once)",
                        m.pressure, scene.pressure
                    ),
                );
            }
            media.push(m);
        }
        if region.min.coords().len() != dims || region.max.coords().len() != dims {
            c.err(
                format!("{path}.max"),
                format!("give {dims} coordinates for min and max"),
            );
        }
    }
    if !spec.media.is_empty() && spec.density == DensityMode::Summation {
        c.err(
            "sph.density",
            "summation smooths density across a media interface (a 7:1 jump between air and \
             helium becomes a pressure step): scenes with sph.media need density = \"continuity\"",
        );
    }
    if !spec.media.is_empty() && !spec.stabilisation.is_none() {
        c.err(
            "sph.stabilisation",
            "density diffusion would smooth the density jump at a media interface (it is \
             physical there): sph.stabilisation needs a scene of one medium (no sph.media)",
        );
    }
    if min.len() == dims && max.len() == dims {
        for (i, b) in spec.fill.iter().enumerate() {
            c.point_in(&format!("sph.fill[{i}].min"), &b.min, &region);
            c.point_in(&format!("sph.fill[{i}].max"), &b.max, &region);
        }
        for (i, o) in spec.obstacles.iter().enumerate() {
            c.point_in(&format!("sph.obstacles[{i}].min"), &o.min, &region);
            if o.max.coords().len() != dims {
                c.err(
                    format!("sph.obstacles[{i}].max"),
                    format!("give {dims} coordinates"),
                );
            }
            if !matches!(o.model, WallModel::Dynamic | WallModel::Adami) {
                c.err(
                    format!("sph.obstacles[{i}].model"),
                    "an obstacle is dynamic or adami; mirror models apply to the domain's faces",
                );
            }
        }
    }
    if min.len() == dims && max.len() == dims {
        check_probes_and_lines(c, file, &region);
        for (i, sphere) in spec.fill_spheres.iter().enumerate() {
            c.point_in(
                &format!("sph.fill_spheres[{i}].center"),
                &sphere.center,
                &region,
            );
            if c.positive(&format!("sph.fill_spheres[{i}].radius"), sphere.radius, "m")
                && sphere.radius < spec.spacing
            {
                c.err(
                    format!("sph.fill_spheres[{i}].radius"),
                    format!(
                        "{} m is below the spacing {} m: the sphere would hold no fluid",
                        sphere.radius, spec.spacing
                    ),
                );
            }
        }
        let mut names = Vec::new();
        for (i, b) in spec.bodies.iter().enumerate() {
            check_body(c, &format!("sph.bodies[{i}]"), b, spec, &region, &mut names);
        }
    }
    // Excitations superpose (pulses adiabatically on whatever background a temperature
    // gradient set); two gradients would each define the whole temperature field.
    let gradients: Vec<usize> = (0..file.excitation.len())
        .filter(|&i| {
            matches!(
                file.excitation[i],
                ExcitationSpec::TemperatureGradient { .. }
            )
        })
        .collect();
    if let [first, second, ..] = gradients[..] {
        c.err(
            format!("excitation[{second}]"),
            format!(
                "a second temperature gradient: excitation[{first}] and excitation[{second}] \
                 would each set every particle's temperature, so they do not superpose; give \
                 one gradient"
            ),
        );
    }
    for (i, e) in file.excitation.iter().enumerate() {
        let path = format!("excitation[{i}]");
        match e {
            ExcitationSpec::RadialPulse { .. } | ExcitationSpec::PressurePulse { .. } => {
                check_pulse(c, &path, e, &region, medium)
            }
            ExcitationSpec::TemperatureGradient {
                axis,
                from,
                to,
                reference,
            } => {
                if *axis >= dims {
                    c.err(
                        format!("{path}.axis"),
                        format!("must be below the dimension {dims}, got {axis}"),
                    );
                }
                for (name, t) in [("from", *from), ("to", *to), ("reference", *reference)] {
                    c.positive(&format!("{path}.{name}"), t, "K");
                }
                if medium.is_some_and(|m| m.eos != EosKind::IdealGas) {
                    c.err(
                        format!("{path}.kind"),
                        "a temperature gradient needs an ideal gas",
                    );
                }
            }
            ExcitationSpec::Region {
                min,
                max,
                density,
                pressure,
                velocity,
            } => {
                let box_region = Region {
                    what: "the domain",
                    min: region.min.iter().map(|x| x - spec.spacing).collect(),
                    max: region.max.iter().map(|x| x + spec.spacing).collect(),
                };
                c.point_in(&format!("{path}.min"), min, &box_region);
                c.point_in(&format!("{path}.max"), max, &box_region);
                if let Some(d) = density {
                    c.positive(&format!("{path}.density"), *d, "kg/m³");
                }
                if let Some(p) = pressure {
                    c.positive(&format!("{path}.pressure"), *p, "Pa");
                }
                if !velocity.is_empty() && velocity.len() != dims {
                    c.err(
                        format!("{path}.velocity"),
                        format!("give {dims} components, got {}", velocity.len()),
                    );
                }
            }
            _ => c.err(
                format!("{path}.kind"),
                "this excitation belongs to method \"lumped\" (a tube)",
            ),
        }
    }
    if c.errors.len() > before || cells.len() != dims {
        return None;
    }
    let medium = medium?;
    let h = spec.kappa * spec.spacing;
    let support = match spec.kernel {
        KernelKind::Gaussian => 3.0 * h,
        _ => 2.0 * h,
    };
    let layers = (support / spec.spacing - 1e-9).ceil() as usize;
    let whole: f64 = cells.iter().map(|&n| n as f64).product();
    // Boundary particles stand beyond the dynamic and Adami faces: a slab of `layers` per
    // such face, over the face's extent grown by the layers (corners counted twice).
    let shell: f64 = Face::ALL
        .iter()
        .filter(|f| f.axis() < dims)
        .filter(|&&f| matches!(spec.walls.model(f), WallModel::Dynamic | WallModel::Adami))
        .map(|f| {
            (0..dims)
                .map(|d| {
                    if d == f.axis() {
                        layers as f64
                    } else {
                        (cells[d] + 2 * layers) as f64
                    }
                })
                .product::<f64>()
        })
        .sum();
    // Fluid: the whole domain, or the fill boxes' lattice points (overlaps counted twice).
    let fluid = if spec.fill.is_empty() {
        whole
    } else {
        spec.fill
            .iter()
            .map(|b| {
                let (lo, hi) = (b.min.coords(), b.max.coords());
                (0..dims)
                    .map(|d| ((hi[d] - lo[d]) / spec.spacing).round().max(0.0))
                    .product::<f64>()
            })
            .sum::<f64>()
            .min(whole)
    };
    let fluid = fluid
        + spec
            .fill_spheres
            .iter()
            .map(|b| crate::geometry::Shape::Sphere {
                center: crate::geometry::V3::zeros(),
                radius: b.radius,
            })
            .map(|s| s.mass_properties(dims).volume / spec.spacing.powi(dims as i32))
            .sum::<f64>();
    // Bodies: at most their volume's lattice points (a shell of `layers` is kept).
    let fluid_and_bodies: f64 = spec
        .bodies
        .iter()
        .filter_map(|b| b.shape.shape().ok())
        .map(|s| s.mass_properties(dims).volume / spec.spacing.powi(dims as i32))
        .sum();
    let shell = shell + fluid_and_bodies;
    if fluid < 1.0 {
        c.err(
            "sph.fill",
            "the fill boxes span less than one spacing along some axis: they would hold no fluid",
        );
        return None;
    }
    let particles = fluid + shell;
    if particles > MAX_PARTICLES {
        c.err("sph.spacing", format!("{particles:.3e} particles exceeds the limit of {MAX_PARTICLES:.0e}; use a coarser spacing"));
        return None;
    }
    // Nominal dt: the CFL limit of the fastest medium at rest (Eq. 88), or the fixed one.
    let c_max = media
        .iter()
        .map(|m| m.sound_speed)
        .fold(medium.sound_speed, f64::max);
    let cfl_dt = spec.cfl * h / c_max;
    let dt = spec.dt.unwrap_or(cfl_dt);
    if spec.dt.is_some_and(|dt| dt > h / c_max) {
        c.warnings.push(format!(
            "sph.dt = {dt:.3e} s exceeds h / c0 = {:.3e} s: expect the run to diverge",
            h / c_max
        ));
    }
    let steps = (file.duration / dt).ceil();
    let stabilised = matches!(
        spec.stabilisation,
        crate::scene::Stabilisation::DeltaSph { delta, .. } if delta > 0.0
    ) || matches!(
        spec.stabilisation,
        crate::scene::Stabilisation::Riemann {
            limit_density: false,
            ..
        }
    );
    sph_stability_warnings(c, spec, dims, steps, stabilised, medium.sound_speed);
    driven_mirror_warning(c, spec, dims, file.duration, stabilised);
    duct_side_wall_warning(c, spec, dims, file.duration, c_max);
    if let Some(growth) = inviscid_growth(dims, spec.viscosity.alpha, c_max * dt / h, steps)
        && growth > 10.0
        && spec.integrator == crate::scene::Integrator::Predictor
        && !stabilised
    {
        c.warnings.push(format!(
            "sph.viscosity.alpha = 0: without viscosity the leapfrog (thesis Eq. 85-87) is \
             weakly unstable in {dims}-D: at c0 dt / h = {:.3} over {steps:.0} steps the \
             grid-scale sound {} (measured: a closed 2-D box \
             x32 in 2000 steps at 0.3, x1.08 at 0.15; a closed 1-D tube level for 2000 steps, \
             then x1e5 by step 6000 and diverged by 9200); half the step (sph.cfl or sph.dt) \
             gives about x{:.2}; sph.integrator = \"staggered\" keeps it within 1 % \
             over 20 000 steps, or set alpha = 0.1 (it then decays)",
            c_max * dt / h,
            if growth > 1e6 {
                "grows until the run diverges".to_string()
            } else {
                format!("grows by about x{growth:.0} in energy")
            },
            inviscid_growth(dims, 0.0, 0.5 * c_max * dt / h, 2.0 * steps).unwrap_or(1.0)
        ));
    }
    if steps * particles > MAX_WORK {
        c.err(
            "sph.spacing",
            format!("{particles:.3e} particles × {steps:.3e} steps exceeds the work limit of {MAX_WORK:.0e}"),
        );
        return None;
    }
    Some(SphParams {
        dims,
        smoothing_length: h,
        support,
        boundary_layers: layers,
        cells,
        fluid_particles: fluid as usize,
        max_particles: particles as usize,
        dt,
        media,
    })
}
