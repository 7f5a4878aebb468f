//! Studies: a scene run many times (resolutions, backends, parameters), each run measured
//! against a reference; what `sphonic study` writes as CSV, JSON and charts.
//!
//! Errors are relative L2 norms of the probes' pressure series against the reference at the
//! same instants, all probes together: ‖p − p_ref‖ / ‖p_ref‖ over every (probe, sample).
//! An analytic free-field reference is compared only while it holds (before the first wall
//! reflection can reach the probe).

use super::reference::FreeFieldPulse;
use super::report::RunFile;
use crate::run::{Outcome, RunOptions, RunSummary};
use crate::scene::{FdtdSpec, Format, Method, ProbeSpec, Scene, SceneError, SceneFile};
use crate::sim::probe::to3;
use crate::sim::{self, Backend, ProbeFrame};
use crate::sink::Sink;
use crate::sink::memory::MemorySink;

/// The scene's grid or lattice spacing, m (none for lumped scenes).
pub fn spacing_of(file: &SceneFile) -> Option<f64> {
    match file.method {
        Method::Sph => file.sph.as_ref().map(|s| s.spacing),
        Method::Fdtd => file.fdtd.as_ref().map(|s| s.spacing),
        Method::Lumped => None,
    }
}

/// The scene at another spacing: kappa, the Courant or CFL number and everything else held;
/// a fixed dt scales with the spacing.
pub fn with_spacing(file: &SceneFile, spacing: f64) -> SceneFile {
    let mut out = file.clone();
    if let Some(s) = out.sph.as_mut() {
        s.dt = s.dt.map(|dt| dt * spacing / s.spacing);
        s.spacing = spacing;
    }
    if let Some(f) = out.fdtd.as_mut() {
        f.dt = f.dt.map(|dt| dt * spacing / f.spacing);
        f.spacing = spacing;
    }
    out
}

/// The FDTD twin of an SPH scene: the same medium, domain, piston, pulses, probes, lines and
/// output, on a staggered grid of `spacing` at Courant number 0.5 (rigid walls, linear
/// acoustics). FDTD scenes come back as they are, at `spacing`.
pub fn fdtd_twin(file: &SceneFile, spacing: f64) -> Result<SceneFile, String> {
    match file.method {
        Method::Fdtd => return Ok(with_spacing(file, spacing)),
        Method::Lumped => return Err("a lumped scene has no FDTD twin".into()),
        Method::Sph => {}
    }
    let sph = file
        .sph
        .as_ref()
        .ok_or("the SPH scene has no [sph] table")?;
    let mut out = file.clone();
    out.method = Method::Fdtd;
    out.name = Some(format!(
        "{}-fdtd",
        file.name.clone().unwrap_or_else(|| "scene".into())
    ));
    out.sph = None;
    out.fdtd = Some(FdtdSpec {
        dims: sph.dims,
        spacing,
        courant: 0.5,
        dt: None,
        domain: sph.domain.clone(),
        piston: sph.piston.clone(),
    });
    Ok(out)
}

/// Validates a derived scene (a study's variant of the user's scene).
pub fn validate_variant(file: &SceneFile) -> Result<Scene, SceneError> {
    let text = serde_json::to_string(file).expect("a scene serialises");
    Scene::parse(&text, Format::Json)
}

/// What a study measures a run against.
#[derive(Debug, Clone)]
pub enum Reference {
    /// A closed-form free-field solution.
    Analytic(FreeFieldPulse, [f64; 3], [f64; 3]),
    /// Probe series by name (a fine FDTD run, or a run file), each (times, pressures).
    Series(Vec<(String, Vec<f64>, Vec<f64>)>),
}

impl Reference {
    /// The analytic reference of a scene, with its domain (for the wall reflections).
    pub fn analytic(scene: &Scene) -> Result<Reference, String> {
        let pulse = FreeFieldPulse::from_scene(scene)?;
        let domain = match (&scene.file.sph, &scene.file.fdtd) {
            (Some(s), _) => &s.domain,
            (_, Some(f)) => &f.domain,
            _ => return Err("no domain".into()),
        };
        Ok(Reference::Analytic(
            pulse,
            to3(&domain.min.coords()),
            to3(&domain.max.coords()),
        ))
    }

    /// The probes of a recorded run.
    pub fn from_run_file(file: &RunFile) -> Reference {
        Reference::Series(
            file.probes
                .iter()
                .map(|(name, s)| (name.clone(), s.t.clone(), s.pressure.clone()))
                .collect(),
        )
    }

    /// The probes of a run held in memory.
    pub fn from_memory(scene: &Scene, sink: &MemorySink) -> Reference {
        Reference::Series(
            scene
                .file
                .probes
                .iter()
                .enumerate()
                .map(|(i, p)| (p.name.clone(), sink.times(), sink.pressure(i)))
                .collect(),
        )
    }

    pub fn describe(&self) -> &'static str {
        match self {
            Reference::Analytic(..) => "analytic free-field solution",
            Reference::Series(..) => "recorded probe series",
        }
    }
}

/// A run's error against a reference.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ErrorMeasure {
    /// Relative L2 over all compared (probe, sample) pairs.
    pub relative_l2: f64,
    /// Per probe: (name, relative L2, samples compared).
    pub probes: Vec<(String, f64, usize)>,
}

/// Measures recorded probe frames against `reference`. Errors when no sample can be
/// compared (no probes, no overlap in time, probes the reference lacks).
pub fn probe_error(
    probes: &[ProbeSpec],
    frames: &[ProbeFrame],
    reference: &Reference,
) -> Result<ErrorMeasure, String> {
    let (mut num, mut den) = (0.0, 0.0);
    let mut per = Vec::new();
    for (i, probe) in probes.iter().enumerate() {
        let x = to3(&probe.at.coords());
        let (mut n, mut d, mut count) = (0.0, 0.0, 0usize);
        match reference {
            Reference::Analytic(pulse, lo, hi) => {
                let until = pulse.valid_until(x, *lo, *hi);
                for f in frames.iter().filter(|f| f.time <= until) {
                    let want = pulse.pressure(x, f.time);
                    n += (f.values[i].pressure - want).powi(2);
                    d += want * want;
                    count += 1;
                }
            }
            Reference::Series(series) => {
                let Some((_, t, p)) = series.iter().find(|(name, _, _)| *name == probe.name) else {
                    return Err(format!("the reference has no probe named {:?}", probe.name));
                };
                for f in frames {
                    if let Some(want) = interpolate(t, p, f.time) {
                        n += (f.values[i].pressure - want).powi(2);
                        d += want * want;
                        count += 1;
                    }
                }
            }
        }
        if count > 0 {
            per.push((
                probe.name.clone(),
                (n / d.max(f64::MIN_POSITIVE)).sqrt(),
                count,
            ));
            num += n;
            den += d;
        }
    }
    if per.is_empty() || den <= 0.0 {
        return Err(format!(
            "no probe sample could be compared against the {}",
            reference.describe()
        ));
    }
    Ok(ErrorMeasure {
        relative_l2: (num / den).sqrt(),
        probes: per,
    })
}

/// Linear interpolation of (t, v) at `at`; None outside [t0, t_last] (1 ns slack).
fn interpolate(t: &[f64], v: &[f64], at: f64) -> Option<f64> {
    let (first, last) = (*t.first()?, *t.last()?);
    if at < first - 1e-9 || at > last + 1e-9 {
        return None;
    }
    let k = t.partition_point(|&x| x < at);
    if k == 0 {
        return Some(v[0]);
    }
    if k >= t.len() {
        return Some(v[t.len() - 1]);
    }
    let w = (at - t[k - 1]) / (t[k] - t[k - 1]).max(f64::MIN_POSITIVE);
    Some(v[k - 1] + (v[k] - v[k - 1]) * w)
}

/// Runs a scene to the end in memory on `backend`.
pub fn run_in_memory(
    scene: &Scene,
    backend: Backend,
) -> Result<(MemorySink, RunSummary), sim::BuildError> {
    let mut solver = sim::build(scene, backend)?;
    let mut sink = MemorySink::default();
    let summary = {
        let mut sinks: Vec<&mut dyn Sink> = vec![&mut sink];
        crate::run::run(scene, solver.as_mut(), &mut sinks, &RunOptions::default())
    };
    Ok((sink, summary))
}

/// Least-squares fit of log y = log a + b log x: (b, a). None with fewer than two points
/// or no spread in x.
pub fn fit_power(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 1e-24 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = sxy / sxx;
    Some((b, (my - b * mx).exp()))
}

/// One run of a work–precision study.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorkPoint {
    pub method: &'static str,
    pub backend: &'static str,
    pub adapter: String,
    pub dims: usize,
    /// m.
    pub spacing: f64,
    pub elements: usize,
    pub element_name: &'static str,
    pub steps: u64,
    pub wall_seconds: f64,
    /// wall_seconds / steps.
    pub seconds_per_step: f64,
    pub outcome: String,
    /// Relative L2 against the reference (None when the run did not succeed).
    pub error: Option<f64>,
    pub probe_errors: Vec<(String, f64, usize)>,
}

/// Runs `file` at `spacing` on `backend` (FDTD backends run the scene's FDTD twin) and
/// measures it against `reference`.
pub fn work_point(
    file: &SceneFile,
    spacing: f64,
    backend: Backend,
    reference: &Reference,
) -> Result<WorkPoint, String> {
    let variant = if backend == Backend::Fdtd {
        fdtd_twin(file, spacing)?
    } else {
        with_spacing(file, spacing)
    };
    let scene = validate_variant(&variant).map_err(|e| format!("spacing {spacing}: {e}"))?;
    let (sink, summary) = run_in_memory(&scene, backend).map_err(|e| e.to_string())?;
    let measured = match summary.outcome {
        Outcome::Succeeded => Some(probe_error(&scene.file.probes, &sink.frames, reference)?),
        _ => None,
    };
    Ok(WorkPoint {
        method: summary.info.method,
        backend: summary.info.backend,
        adapter: summary.info.adapter.clone(),
        dims: summary.info.dims,
        spacing,
        elements: summary.info.elements,
        element_name: summary.info.element_name,
        steps: summary.steps,
        wall_seconds: summary.wall_seconds,
        seconds_per_step: summary.wall_seconds / summary.steps.max(1) as f64,
        outcome: match &summary.outcome {
            Outcome::Diverged(d) => format!("diverged: {d}"),
            Outcome::Failed { error } => format!("failed: {error}"),
            o => o.name().to_string(),
        },
        error: measured.as_ref().map(|m| m.relative_l2),
        probe_errors: measured.map(|m| m.probes).unwrap_or_default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_power_recovers_an_exponent() {
        let pts: Vec<(f64, f64)> = [0.01, 0.02, 0.04]
            .iter()
            .map(|&h| (h, 3.0 * h * h))
            .collect();
        let (b, a) = fit_power(&pts).unwrap();
        assert!((b - 2.0).abs() < 1e-12 && (a - 3.0).abs() < 1e-9, "{b} {a}");
        assert!(fit_power(&pts[..1]).is_none());
    }

    #[test]
    fn interpolation_holds_inside_and_refuses_outside() {
        let (t, v) = (vec![0.0, 1.0, 2.0], vec![0.0, 10.0, 0.0]);
        assert_eq!(interpolate(&t, &v, 0.5), Some(5.0));
        assert_eq!(interpolate(&t, &v, 2.0), Some(0.0));
        assert_eq!(interpolate(&t, &v, 2.1), None);
    }
}
