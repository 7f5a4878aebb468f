//! Scene validation: turns a parsed `SceneFile` into a `Scene` whose values make sense
//! together, collecting every problem (not just the first) with the path of its field.

mod body;
mod domain;
mod fdtd;
mod sph;

use body::check_body;
use domain::{check_domain, check_piston, check_pulse};
use fdtd::check_fdtd;
pub use sph::inviscid_growth;
use sph::{check_sph, resolve_integrator, resolve_loud_defaults};

use super::error::FieldError;
use super::file::*;
use super::{EosKind, FdtdFace, FdtdParams, LumpedParams, Medium, Scene, SphParams};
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
    let mut file = file;
    resolve_loud_defaults(&mut file, medium.as_ref());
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
            ExcitationSpec::PlanePulse { .. } => {
                c.err(
                    format!("{path}.kind"),
                    "this excitation belongs to method \"fdtd\"",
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
