//! Scene validation: turns a parsed `SceneFile` into a `Scene` whose values make sense
//! together, collecting every problem (not just the first) with the path of its field.

use super::error::FieldError;
use super::file::*;
use super::{LumpedParams, Medium, Scene};
use crate::math::ideal_gas_sound_speed;

/// Most mass points a lumped scene may ask for (memory: ~40 bytes each).
pub const MAX_MASSES: usize = 100_000_000;
/// Most solver work (steps × masses or particles) one scene may ask for.
pub const MAX_WORK: f64 = 1e13;
/// Most probe samples one scene may record (samples × probes).
pub const MAX_SAMPLES: f64 = 2e8;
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

    /// A 1-D point (a number or a one-element array) inside the tube.
    fn tube_point(&mut self, path: &str, point: &Point, length: f64) -> Option<f64> {
        let coords = point.coords();
        if coords.len() != 1 {
            self.err(
                path,
                format!(
                    "a tube is 1-D: give one coordinate (a number), got {} coordinates",
                    coords.len()
                ),
            );
            return None;
        }
        self.in_tube(path, coords[0], length).then_some(coords[0])
    }
}

/// Validates a parsed scene. `fallback_name` names it when the file does not.
pub fn validate(file: SceneFile, fallback_name: &str) -> Result<Scene, Vec<FieldError>> {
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
    let medium = check_medium(&mut c, &file.medium);
    check_output(&mut c, &file.output);

    let mut lumped = None;
    match file.method {
        Method::Lumped => {
            let tube = match &file.tube {
                Some(t) => check_tube(&mut c, t).then_some(t),
                None => {
                    c.err("tube", "method \"lumped\" needs a [tube] table");
                    None
                }
            };
            match &file.lumped {
                Some(l) => lumped = check_lumped(&mut c, l, tube, medium.as_ref(), &file),
                None => c.err("lumped", "method \"lumped\" needs a [lumped] table"),
            }
            if let Some(tube) = tube {
                check_excitations(&mut c, &file, tube, medium.as_ref());
                check_probes_and_lines(&mut c, &file, tube.length);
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
        warnings: c.warnings,
        source: None,
        file,
    })
}

fn check_medium(c: &mut Checker, m: &MediumSpec) -> Option<Medium> {
    match *m {
        MediumSpec::IdealGas {
            gamma,
            density,
            pressure,
        } => {
            let mut ok = true;
            if !gamma.is_finite() || gamma <= 1.0 || gamma > 5.0 {
                c.err(
                    "medium.gamma",
                    format!("must lie in (1, 5] for an ideal gas, got {gamma}"),
                );
                ok = false;
            }
            ok &= c.positive("medium.density", density, "kg/m³");
            ok &= c.positive("medium.pressure", pressure, "Pa");
            ok.then(|| Medium {
                gamma,
                density,
                pressure,
                sound_speed: ideal_gas_sound_speed(gamma, pressure, density),
            })
        }
    }
}

fn check_output(c: &mut Checker, o: &OutputSpec) {
    for (path, rate) in [
        ("output.sample_rate", o.sample_rate),
        ("output.line_rate", o.line_rate),
        ("output.diagnostics_rate", o.diagnostics_rate),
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
        MotionSpec::Constant { velocity, start } => {
            let ok = c.finite(&format!("{path}.velocity"), *velocity);
            let start_ok = c.finite(&format!("{path}.start"), *start);
            if start_ok && *start < 0.0 {
                c.err(
                    format!("{path}.start"),
                    format!("must be ≥ 0 s, got {start}"),
                );
                return false;
            }
            ok && start_ok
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

fn check_probes_and_lines(c: &mut Checker, file: &SceneFile, length: f64) {
    let mut names = Vec::new();
    for (i, p) in file.probes.iter().enumerate() {
        check_name(c, &format!("probes[{i}].name"), &p.name, &mut names);
        c.tube_point(&format!("probes[{i}].at"), &p.at, length);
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
        c.tube_point(&format!("lines[{i}].from"), &l.from, length);
        c.tube_point(&format!("lines[{i}].to"), &l.to, length);
        if l.points < 2 || l.points > MAX_LINE_POINTS {
            c.err(
                format!("lines[{i}].points"),
                format!("must lie in 2 ..= {MAX_LINE_POINTS}, got {}", l.points),
            );
        }
    }
}
