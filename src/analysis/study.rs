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
use crate::scene::{FacesSpec, FdtdSpec, Format, Method, ProbeSpec, Scene, SceneError, SceneFile};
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
        faces: FacesSpec::default(),
    });
    Ok(out)
}

/// Validates a derived scene (a study's variant of the user's scene).
pub fn validate_variant(file: &SceneFile) -> Result<Scene, SceneError> {
    let text = serde_json::to_string(file).expect("a scene serialises");
    Scene::parse(&text, Format::Json)
}

fn round12(v: f64) -> f64 {
    if v == 0.0 {
        return 0.0;
    }
    let scale = 10f64.powi(11 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// Values on the command line: `FROM:TO:STEP` (inclusive, to 1e-9 of a step, at most 1000)
/// or `a,b,c`. `what` names the option in errors.
pub fn parse_values(text: &str, what: &str) -> Result<Vec<f64>, String> {
    let num = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{what}: {s:?} is not a number"))
    };
    let parts: Vec<&str> = text.split(':').collect();
    match parts.as_slice() {
        [from, to, step] => {
            let (from, to, step) = (num(from)?, num(to)?, num(step)?);
            if step <= 0.0 || to < from {
                return Err(format!("{what}: FROM:TO:STEP needs FROM ≤ TO and STEP > 0"));
            }
            let n = ((to - from) / step + 1e-9).floor() as usize;
            if n > 1000 {
                return Err(format!(
                    "{what}: {} values is too many (at most 1000)",
                    n + 1
                ));
            }
            // Rounded to 12 significant digits: 0.8 + 4 × 0.1 is 1.2, not 1.2000000000000002.
            Ok((0..=n).map(|i| round12(from + i as f64 * step)).collect())
        }
        [list] => list.split(',').map(num).collect(),
        _ => Err(format!(
            "{what}: give FROM:TO:STEP or a comma-separated list"
        )),
    }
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
    /// The analytic reference of a scene, with its domain (for the wall reflections; an
    /// absorbing face counts as none).
    pub fn analytic(scene: &Scene) -> Result<Reference, String> {
        let pulse = FreeFieldPulse::from_scene(scene)?;
        let domain = match (&scene.file.sph, &scene.file.fdtd) {
            (Some(s), _) => &s.domain,
            (_, Some(f)) => &f.domain,
            _ => return Err("no domain".into()),
        };
        let (mut lo, mut hi) = (to3(&domain.min.coords()), to3(&domain.max.coords()));
        // An absorbing face sends nothing back: the free field holds past it.
        if let Some(p) = &scene.fdtd {
            for (a, [min, max]) in p.layer_cells().into_iter().enumerate() {
                if min > 0 {
                    lo[a] = f64::NEG_INFINITY;
                }
                if max > 0 {
                    hi[a] = f64::INFINITY;
                }
            }
        }
        // SPH's damping zones lie inside the domain: the free field holds up to them.
        if let Some(p) = &scene.sph {
            for z in &p.sponges {
                let a = z.face.axis();
                if z.face.is_min() {
                    lo[a] = f64::NEG_INFINITY;
                } else {
                    hi[a] = f64::INFINITY;
                }
            }
        }
        Ok(Reference::Analytic(pulse, lo, hi))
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
    let (b, a) = fit_line(&pts)?;
    Some((b, a.exp()))
}

/// Least-squares line y = a + b x: (b, a). None with fewer than two points or no spread in x.
pub fn fit_line(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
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
    Some((b, my - b * mx))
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

    /// Reference: a Gaussian shifted by 2.3 samples. Measure: the delay found. Tolerance:
    /// 0.05 samples (the parabola's bias on a smooth peak).
    #[test]
    fn delay_finds_a_sub_sample_shift() {
        let g = |t: f64| (-(t - 50.0).powi(2) / 40.0).exp();
        let reference: Vec<f64> = (0..100).map(|i| g(i as f64)).collect();
        let late: Vec<f64> = (0..100).map(|i| g(i as f64 - 2.3)).collect();
        let d = delay(&late, &reference, 1.0, 10);
        assert!((d - 2.3).abs() < 0.05, "{d}");
    }

    #[test]
    fn interpolation_holds_inside_and_refuses_outside() {
        let (t, v) = (vec![0.0, 1.0, 2.0], vec![0.0, 10.0, 0.0]);
        assert_eq!(interpolate(&t, &v, 0.5), Some(5.0));
        assert_eq!(interpolate(&t, &v, 2.0), Some(0.0));
        assert_eq!(interpolate(&t, &v, 2.1), None);
    }
}

/// What a work–precision study compares against, as asked on the command line.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// The closed-form free-field pulse.
    Analytic,
    /// The scene's FDTD twin at this spacing (None: a quarter of the finest study spacing,
    /// coarsened until the grid holds at most `MAX_REFERENCE_CELLS`).
    Fdtd(Option<f64>),
    /// The probes of a run file.
    File(std::path::PathBuf),
}

impl ReferenceSpec {
    /// What a scene is measured against when the user does not say: its analytic pulse
    /// where it has one, else (SPH) its FDTD twin on a finer grid, else nothing.
    pub fn default_for(scene: &Scene) -> Option<ReferenceSpec> {
        if Reference::analytic(scene).is_ok() {
            Some(ReferenceSpec::Analytic)
        } else if scene.method() == Method::Sph {
            Some(ReferenceSpec::Fdtd(None))
        } else {
            None
        }
    }
}

/// Most cells of a default FDTD reference grid (about 1.6 GB of state in 3-D).
pub const MAX_REFERENCE_CELLS: f64 = 5e7;

/// Builds the reference a study measures against; says what it is in words.
pub fn build_reference(
    file: &SceneFile,
    spec: &ReferenceSpec,
    finest: f64,
) -> Result<(Reference, String), String> {
    match spec {
        ReferenceSpec::Analytic => {
            let scene = validate_variant(file).map_err(|e| e.to_string())?;
            Ok((
                Reference::analytic(&scene)?,
                "analytic free-field solution".into(),
            ))
        }
        ReferenceSpec::File(path) => {
            let run = RunFile::read(path)?;
            Ok((
                Reference::from_run_file(&run),
                format!("run file {}", path.display()),
            ))
        }
        ReferenceSpec::Fdtd(spacing) => {
            let spacing = match spacing {
                Some(s) => *s,
                None => {
                    let cells_at = |s: f64| -> f64 {
                        let twin = fdtd_twin(file, s).ok();
                        twin.and_then(|t| validate_variant(&t).ok())
                            .and_then(|sc| sc.fdtd.map(|f| f.cell_count() as f64))
                            .unwrap_or(f64::INFINITY)
                    };
                    (1..=4)
                        .rev()
                        .map(|k| finest / k as f64)
                        .find(|&s| cells_at(s) <= MAX_REFERENCE_CELLS)
                        .unwrap_or(finest)
                }
            };
            let twin = fdtd_twin(file, spacing)?;
            let scene = validate_variant(&twin).map_err(|e| format!("FDTD reference: {e}"))?;
            let (sink, summary) =
                run_in_memory(&scene, Backend::Fdtd).map_err(|e| e.to_string())?;
            if summary.outcome != Outcome::Succeeded {
                return Err(format!(
                    "the FDTD reference run ended {:?}",
                    summary.outcome
                ));
            }
            Ok((
                Reference::from_memory(&scene, &sink),
                format!("FDTD twin at {spacing} m ({} cells)", summary.info.elements),
            ))
        }
    }
}

/// A finished work–precision study.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WorkPrecision {
    pub scene: String,
    pub reference: String,
    pub machine: crate::bench::Machine,
    pub points: Vec<WorkPoint>,
    /// Per backend: the fitted convergence order (error ∝ spacing^order) and the cost
    /// exponent (seconds per step ∝ elements^exponent).
    pub fits: Vec<BackendFit>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct BackendFit {
    pub backend: String,
    pub order: Option<f64>,
    pub cost_exponent: Option<f64>,
}

/// Runs the study: every backend at every spacing, measured against the reference.
/// `progress` hears each finished run.
pub fn work_precision(
    file: &SceneFile,
    spacings: &[f64],
    backends: &[Backend],
    reference: &ReferenceSpec,
    mut progress: impl FnMut(&WorkPoint),
) -> Result<WorkPrecision, String> {
    if spacings.is_empty() {
        return Err("--resolutions: give at least one spacing".into());
    }
    if spacing_of(file).is_none() {
        return Err(
            "a lumped scene has no spacing to vary; the work-precision study takes SPH and FDTD scenes"
                .into(),
        );
    }
    let finest = spacings.iter().copied().fold(f64::INFINITY, f64::min);
    let (reference, described) = build_reference(file, reference, finest)?;
    let mut points = Vec::new();
    for &backend in backends {
        for &s in spacings {
            let p = work_point(file, s, backend, &reference)?;
            progress(&p);
            points.push(p);
        }
    }
    let mut fits = Vec::new();
    let mut names: Vec<&'static str> = points.iter().map(|p| p.backend).collect();
    names.dedup();
    for name in names {
        let mine: Vec<&WorkPoint> = points.iter().filter(|p| p.backend == name).collect();
        let err: Vec<(f64, f64)> = mine
            .iter()
            .filter_map(|p| p.error.map(|e| (p.spacing, e)))
            .collect();
        let cost: Vec<(f64, f64)> = mine
            .iter()
            .map(|p| (p.elements as f64, p.seconds_per_step))
            .collect();
        fits.push(BackendFit {
            backend: name.to_string(),
            order: fit_power(&err).map(|f| f.0),
            cost_exponent: fit_power(&cost).map(|f| f.0),
        });
    }
    Ok(WorkPrecision {
        scene: file.name.clone().unwrap_or_else(|| "scene".into()),
        reference: described,
        machine: crate::bench::Machine::detect(),
        points,
        fits,
    })
}

impl WorkPrecision {
    /// Writes work-precision.csv, work-precision.json and the three charts into `dir`.
    pub fn write(
        &self,
        dir: &std::path::Path,
        kappa: Option<f64>,
    ) -> Result<Vec<std::path::PathBuf>, String> {
        use super::chart::{Chart, Series};
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut written = Vec::new();
        let mut csv = String::from(
            "method,backend,dims,spacing_m,elements,element_name,steps,wall_seconds,seconds_per_step,relative_l2,outcome\n",
        );
        for p in &self.points {
            csv.push_str(&format!(
                "{},{},{},{},{},{},{},{:.6},{:.6e},{},{}\n",
                p.method,
                p.backend,
                p.dims,
                p.spacing,
                p.elements,
                p.element_name,
                p.steps,
                p.wall_seconds,
                p.seconds_per_step,
                p.error.map_or(String::new(), |e| format!("{e:.6e}")),
                csv_field(&p.outcome)
            ));
        }
        let path = dir.join("work-precision.csv");
        std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
        written.push(path);
        let path = dir.join("work-precision.json");
        std::fs::write(
            &path,
            serde_json::to_string_pretty(self).expect("serialisable"),
        )
        .map_err(|e| format!("{}: {e}", path.display()))?;
        written.push(path);

        let caption = format!(
            "{}; reference: {}{}; {} ({} threads)",
            self.scene,
            self.reference,
            kappa.map_or(String::new(), |k| format!("; SPH kappa {k}")),
            self.machine.cpu,
            self.machine.threads
        );
        let fit_of = |b: &str| self.fits.iter().find(|f| f.backend == b);
        let series = |f: &dyn Fn(&WorkPoint) -> Option<(f64, f64)>,
                      label: &dyn Fn(&str) -> String| {
            let mut out = Vec::new();
            for fit in &self.fits {
                let pts: Vec<(f64, f64)> = self
                    .points
                    .iter()
                    .filter(|p| p.backend == fit.backend)
                    .filter_map(f)
                    .collect();
                if !pts.is_empty() {
                    out.push(Series::measured(label(&fit.backend), pts));
                }
            }
            out
        };
        let charts = [
            (
                "work-precision",
                Chart {
                    title: "Work-precision: error against wall time".into(),
                    x_label: "wall time (s)".into(),
                    y_label: "relative L2 error of the probes".into(),
                    x_log: true,
                    y_log: true,
                    series: series(&|p| p.error.map(|e| (p.wall_seconds, e)), &|b| {
                        b.to_string()
                    }),
                    caption: caption.clone(),
                    legend_left: false,
                },
            ),
            (
                "convergence",
                Chart {
                    title: "Convergence: error against spacing".into(),
                    x_label: "spacing (m)".into(),
                    y_label: "relative L2 error of the probes".into(),
                    x_log: true,
                    y_log: true,
                    series: series(&|p| p.error.map(|e| (p.spacing, e)), &|b| match fit_of(b)
                        .and_then(|f| f.order)
                    {
                        Some(o) => format!("{b} (order {o:.2})"),
                        None => b.to_string(),
                    }),
                    caption: caption.clone(),
                    legend_left: true,
                },
            ),
            (
                "cost-per-step",
                Chart {
                    title: "Cost per step against size".into(),
                    x_label: "particles or cells".into(),
                    y_label: "wall time per step (s)".into(),
                    x_log: true,
                    y_log: true,
                    series: series(&|p| Some((p.elements as f64, p.seconds_per_step)), &|b| {
                        match fit_of(b).and_then(|f| f.cost_exponent) {
                            Some(x) => format!("{b} (∝ N^{x:.2})"),
                            None => b.to_string(),
                        }
                    }),
                    caption,
                    legend_left: true,
                },
            ),
        ];
        for (stem, chart) in charts {
            if chart.series.is_empty() {
                continue;
            }
            written.extend(chart.write(dir, stem)?);
        }
        Ok(written)
    }
}

/// A CSV field, quoted when it holds a comma or a quote.
pub(crate) fn csv_field(s: &str) -> String {
    if s.contains(',') || s.contains('"') || s.contains('\n') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Delay of `signal` behind `reference` (both sampled at the same instants `dt` apart), s,
/// from the peak of their cross-correlation over lags up to `max_lag` samples, refined by a
/// parabola through the peak and its neighbours.
pub fn delay(signal: &[f64], reference: &[f64], dt: f64, max_lag: usize) -> f64 {
    let n = signal.len().min(reference.len());
    let corr = |lag: isize| -> f64 {
        let mut s = 0.0;
        for i in 0..n as isize {
            let j = i - lag;
            if j >= 0 && (j as usize) < n {
                s += signal[i as usize] * reference[j as usize];
            }
        }
        s
    };
    let m = max_lag as isize;
    let (best, _) = (-m..=m)
        .map(|l| (l, corr(l)))
        .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
    let (a, b, c) = (corr(best - 1), corr(best), corr(best + 1));
    let denom = a - 2.0 * b + c;
    let frac = if denom.abs() > 0.0 {
        (0.5 * (a - c) / denom).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    (best as f64 + frac) * dt
}

/// One run of a smoothing-length study.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SmoothingPoint {
    pub kappa: f64,
    pub backend: &'static str,
    pub outcome: String,
    pub wall_seconds: f64,
    /// Relative L2 against the reference.
    pub error: Option<f64>,
    /// (c_measured − c0) / c0 at the probe farthest from the pulse, from its delay.
    pub wave_speed_error: Option<f64>,
    pub probe: String,
}

/// The thesis' wave speed against h (Fig. 6.9/6.10): the scene at each kappa, its error
/// against the analytic pulse and the wave speed its farthest probe measures.
pub fn smoothing(
    file: &SceneFile,
    kappas: &[f64],
    backend: Backend,
    mut progress: impl FnMut(&SmoothingPoint),
) -> Result<Vec<SmoothingPoint>, String> {
    if file.sph.is_none() {
        return Err("the smoothing study varies SPH's kappa: give an SPH scene".into());
    }
    let scene0 = validate_variant(file).map_err(|e| e.to_string())?;
    let reference = Reference::analytic(&scene0)?;
    let Reference::Analytic(pulse, lo, hi) = &reference else {
        unreachable!("analytic reference");
    };
    // The farthest probe from the pulse centre still measured in free field.
    let (index, probe) = scene0
        .file
        .probes
        .iter()
        .enumerate()
        .max_by(|a, b| {
            let r = |p: &ProbeSpec| {
                let x = to3(&p.at.coords());
                (0..3)
                    .map(|d| (x[d] - pulse.center[d]).powi(2))
                    .sum::<f64>()
            };
            r(a.1).total_cmp(&r(b.1))
        })
        .ok_or("the scene has no probes")?;
    let x = to3(&probe.at.coords());
    let r = (0..3)
        .map(|d| (x[d] - pulse.center[d]).powi(2))
        .sum::<f64>()
        .sqrt();
    let until = pulse.valid_until(x, *lo, *hi);
    let mut out = Vec::new();
    for &kappa in kappas {
        let mut variant = file.clone();
        variant.sph.as_mut().expect("SPH scene").kappa = kappa;
        let scene = validate_variant(&variant).map_err(|e| format!("kappa {kappa}: {e}"))?;
        let (sink, summary) = run_in_memory(&scene, backend).map_err(|e| e.to_string())?;
        let mut point = SmoothingPoint {
            kappa,
            backend: summary.info.backend,
            outcome: summary.outcome.name().to_string(),
            wall_seconds: summary.wall_seconds,
            error: None,
            wave_speed_error: None,
            probe: probe.name.clone(),
        };
        if summary.outcome == Outcome::Succeeded {
            point.error =
                Some(probe_error(&scene.file.probes, &sink.frames, &reference)?.relative_l2);
            let frames: Vec<&ProbeFrame> = sink.frames.iter().filter(|f| f.time <= until).collect();
            let measured: Vec<f64> = frames.iter().map(|f| f.values[index].pressure).collect();
            let want: Vec<f64> = frames.iter().map(|f| pulse.pressure(x, f.time)).collect();
            if frames.len() > 4 {
                let dt = 1.0 / scene.file.output.sample_rate;
                let travel = r / pulse.sound_speed;
                let max_lag = ((0.2 * travel / dt).ceil() as usize).max(2);
                let tau = delay(&measured, &want, dt, max_lag);
                point.wave_speed_error = Some(travel / (travel + tau) - 1.0);
            }
        }
        progress(&point);
        out.push(point);
    }
    Ok(out)
}

/// Writes smoothing.csv and the charts smoothing-error and smoothing-wave-speed into `dir`.
pub fn write_smoothing(
    dir: &std::path::Path,
    scene: &str,
    points: &[SmoothingPoint],
) -> Result<Vec<std::path::PathBuf>, String> {
    use super::chart::{Chart, Series};
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv =
        String::from("kappa,backend,outcome,wall_seconds,relative_l2,wave_speed_error,probe\n");
    for p in points {
        csv.push_str(&format!(
            "{},{},{},{:.6},{},{},{}\n",
            p.kappa,
            p.backend,
            csv_field(&p.outcome),
            p.wall_seconds,
            p.error.map_or(String::new(), |e| format!("{e:.6e}")),
            p.wave_speed_error
                .map_or(String::new(), |e| format!("{e:.6e}")),
            csv_field(&p.probe)
        ));
    }
    let path = dir.join("smoothing.csv");
    std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut written = vec![path];
    let machine = crate::bench::Machine::detect();
    let backend = points.first().map_or("sph", |p| p.backend);
    let caption = format!(
        "{scene}; {backend} against the analytic free-field pulse; {} ({} threads)",
        machine.cpu, machine.threads
    );
    let err = Chart {
        title: "Smoothing length: error against kappa = h / spacing".into(),
        x_label: "kappa = h / spacing".into(),
        y_label: "relative L2 error of the probes".into(),
        x_log: false,
        y_log: true,
        series: vec![Series::measured(
            backend,
            points
                .iter()
                .filter_map(|p| p.error.map(|e| (p.kappa, e)))
                .collect(),
        )],
        caption: caption.clone(),
        legend_left: false,
    };
    let speed = Chart {
        title: "Smoothing length: wave speed error against kappa".into(),
        x_label: "kappa = h / spacing".into(),
        y_label: "(c − c0) / c0 (%)".into(),
        x_log: false,
        y_log: false,
        series: vec![Series::measured(
            format!(
                "{backend}, probe {}",
                points.first().map_or("", |p| p.probe.as_str())
            ),
            points
                .iter()
                .filter_map(|p| p.wave_speed_error.map(|e| (p.kappa, 100.0 * e)))
                .collect(),
        )],
        caption,
        legend_left: false,
    };
    for (stem, chart) in [("smoothing-error", err), ("smoothing-wave-speed", speed)] {
        if chart.series[0].points.is_empty() {
            continue;
        }
        written.extend(chart.write(dir, stem)?);
    }
    Ok(written)
}
