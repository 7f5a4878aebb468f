//! "Model no more than a scene needs": for a scene with an accuracy target, find the cheapest
//! method, dimension and the coarsest spacing whose error meets it, from measured runs.
//!
//! Candidates are the scene as written, its FDTD twin where the scene is linear acoustics
//! (small amplitudes, fixed or linearised walls, no free surface, gravity or obstacles),
//! and the 1-D reduction of each where the scene is a plane wave in a duct (a piston, no
//! other excitation, free-slip side walls). Each candidate runs at the scene's spacing and
//! half of it; the fit error = a·h^p gives the spacing that meets the target. The cost that
//! ranks the candidates is `sim::estimate` of the candidate at that spacing: its elements ×
//! steps at the throughput `check` assumes for the method and dimension. It is not the
//! trials' wall time scaled: those runs last milliseconds, where setup and a shared
//! machine's scheduling swamp the work (a 1-D FDTD trial timed slower than its 2-D twin in
//! one CI run and flipped the choice), and the choice must not change from run to run.
//! The reference is the analytic pulse where there is one, else the scene's FDTD twin four
//! times finer than the finest trial (linear scenes), else the scene's own finest trial
//! (self-convergence, said as such).

use super::study::{
    ReferenceSpec, build_reference, fdtd_twin, fit_power, spacing_of, validate_variant, work_point,
};
use crate::scene::{ExcitationSpec, Face, Method, MotionSpec, SceneFile, WallModel};
use crate::sim::Backend;
use crate::sim::probe::to3;

/// One candidate model of the scene.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Candidate {
    pub method: &'static str,
    pub dims: usize,
    /// (spacing m, relative error, wall seconds, elements) of the trial runs.
    pub trials: Vec<(f64, f64, f64, usize)>,
    /// Fitted error ∝ spacing^order.
    pub order: Option<f64>,
    /// The coarsest spacing predicted to meet the target (a whole number of cells).
    pub spacing: Option<f64>,
    pub predicted_error: Option<f64>,
    /// `sim::estimate`'s wall time at `spacing` (element-updates at the assumed throughput).
    pub predicted_seconds: Option<f64>,
    /// The chosen candidate's run at `spacing`: (measured error, wall seconds).
    pub verified: Option<(f64, f64)>,
    /// Why it was not chosen or could not be used.
    pub note: String,
}

/// What `sphonic check` chose for an accuracy target.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Choice {
    pub target: f64,
    pub reference: String,
    /// Index into `candidates` of the cheapest that meets the target.
    pub chosen: Option<usize>,
    pub candidates: Vec<Candidate>,
    /// The chosen model as a scene (method, dimension and spacing set).
    #[serde(skip)]
    pub scene: Option<SceneFile>,
    /// Why, in sentences.
    pub reasons: Vec<String>,
}

/// Why a scene is not linear acoustics (None when it is).
pub fn nonlinear_reason(file: &SceneFile) -> Option<String> {
    let medium = validate_variant(file).ok()?.medium;
    let (p0, c0) = (medium.pressure, medium.sound_speed);
    const SMALL: f64 = 1e-3;
    for (i, e) in file.excitation.iter().enumerate() {
        match e {
            ExcitationSpec::PressurePulse { amplitude, .. } if amplitude.abs() > SMALL * p0 => {
                return Some(format!(
                    "excitation[{i}]: {amplitude} Pa is more than {SMALL} × the ambient pressure"
                ));
            }
            ExcitationSpec::RadialPulse { amplitude, .. } if amplitude.abs() > SMALL * c0 => {
                return Some(format!(
                    "excitation[{i}]: {amplitude} m/s is more than Mach {SMALL}"
                ));
            }
            ExcitationSpec::PressurePulse { .. } | ExcitationSpec::RadialPulse { .. } => {}
            _ => return Some(format!("excitation[{i}] is not a small pulse")),
        }
    }
    if let Some(sph) = &file.sph {
        if !sph.gravity.is_empty() && sph.gravity.iter().any(|g| *g != 0.0) {
            return Some("gravity acts on the fluid".into());
        }
        if !sph.fill.is_empty() {
            return Some("the fluid has a free surface (sph.fill)".into());
        }
        if !sph.obstacles.is_empty() {
            return Some("there are obstacles inside the domain".into());
        }
        if let Some(p) = &sph.piston {
            let peak = peak_velocity(&p.motion);
            if peak > SMALL * c0 {
                return Some(format!(
                    "the piston moves at up to {peak} m/s, more than Mach {SMALL}"
                ));
            }
        }
    }
    None
}

fn peak_velocity(m: &MotionSpec) -> f64 {
    match m {
        MotionSpec::Constant { velocity, .. } => velocity.abs(),
        MotionSpec::Sine { amplitude, .. } => amplitude.abs(),
        MotionSpec::Wav { gain, .. } => gain.abs(),
        MotionSpec::Table { velocity, .. } => velocity.iter().fold(0.0, |a, v| a.max(v.abs())),
    }
}

/// The 1-D model of a plane wave in a duct: a piston on a face, no other excitation, the
/// side walls free-slip (mirror, mirror-corner or adami for SPH; FDTD walls are rigid and
/// frictionless). Probes keep their coordinate along the piston's axis; lines not along it
/// are dropped. None (with why) when the scene is not such a duct.
pub fn one_dimensional(file: &SceneFile) -> Result<SceneFile, String> {
    let (dims, piston, domain) = match (&file.sph, &file.fdtd) {
        (Some(s), _) => (s.dims, s.piston.clone(), s.domain.clone()),
        (_, Some(f)) => (f.dims, f.piston.clone(), f.domain.clone()),
        _ => return Err("only SPH and FDTD scenes reduce".into()),
    };
    if dims == 1 {
        return Err("the scene is already 1-D".into());
    }
    let piston = piston.ok_or("no piston drives a plane wave")?;
    if !file.excitation.is_empty() {
        return Err("excitations other than the piston vary across the duct".into());
    }
    let axis = piston.face.axis();
    if let Some(s) = &file.sph {
        for face in Face::ALL
            .iter()
            .filter(|f| f.axis() < dims && f.axis() != axis)
        {
            let model = s.walls.model(*face);
            if !matches!(
                model,
                WallModel::Mirror | WallModel::MirrorCorner | WallModel::Adami
            ) {
                return Err(format!(
                    "the {} wall ({model:?}) is not free-slip, so the wave varies across the duct",
                    face.name()
                ));
            }
        }
        if !s.gravity.is_empty() || !s.fill.is_empty() || !s.obstacles.is_empty() {
            return Err("gravity, a free surface or obstacles vary across the duct".into());
        }
    }
    let lo = domain.min.coords();
    let hi = domain.max.coords();
    let along = |p: &crate::scene::Point| to3(&p.coords())[axis];
    let mut out = file.clone();
    let map_face = |f: Face| match f.is_min() {
        true => Face::XMin,
        false => Face::XMax,
    };
    let box1 = crate::scene::BoxSpec {
        min: crate::scene::Point::Coords(vec![lo[axis]]),
        max: crate::scene::Point::Coords(vec![hi[axis]]),
    };
    let mut new_piston = piston.clone();
    new_piston.face = map_face(piston.face);
    if let Some(s) = out.sph.as_mut() {
        s.dims = 1;
        s.domain = box1.clone();
        s.piston = Some(new_piston.clone());
        let model = |f: Face| s.walls.model(f);
        s.walls = crate::scene::WallsSpec {
            default: s.walls.default,
            x_min: Some(model(crate::scene::Face::of(axis, true))),
            x_max: Some(model(crate::scene::Face::of(axis, false))),
            ..Default::default()
        };
        s.gravity.clear();
    }
    if let Some(f) = out.fdtd.as_mut() {
        f.dims = 1;
        f.domain = box1;
        f.piston = Some(new_piston);
    }
    for p in out.probes.iter_mut() {
        p.at = crate::scene::Point::Coords(vec![along(&p.at)]);
    }
    out.lines.retain(|l| {
        let (a, b) = (to3(&l.from.coords()), to3(&l.to.coords()));
        (0..3).all(|d| d == axis || (a[d] - b[d]).abs() < 1e-12)
    });
    for l in out.lines.iter_mut() {
        l.from = crate::scene::Point::Coords(vec![along(&l.from)]);
        l.to = crate::scene::Point::Coords(vec![along(&l.to)]);
    }
    out.name = Some(format!(
        "{}-1d",
        file.name.clone().unwrap_or_else(|| "scene".into())
    ));
    Ok(out)
}

/// The largest spacing ≤ `h` that fits a whole number of cells along every axis of the
/// scene's domain (searching n cells along the first axis).
fn fitting_spacing(file: &SceneFile, h: f64) -> Option<f64> {
    let domain = match (&file.sph, &file.fdtd) {
        (Some(s), _) => &s.domain,
        (_, Some(f)) => &f.domain,
        _ => return None,
    };
    let (lo, hi) = (domain.min.coords(), domain.max.coords());
    let extents: Vec<f64> = lo.iter().zip(&hi).map(|(a, b)| b - a).collect();
    let first = extents[0];
    let start = (first / h).ceil().max(1.0) as usize;
    (start..start + 2000).find_map(|n| {
        let s = first / n as f64;
        extents
            .iter()
            .all(|e| {
                let k = e / s;
                (k - k.round()).abs() < 1e-6 * k.max(1.0)
            })
            .then_some(s)
    })
}

/// `sim::estimate`'s wall time of `file` at spacing `h`: deterministic (elements × steps at
/// the assumed throughput of the method and dimension), so the ranking is the same on every
/// run and machine.
fn estimated_seconds(file: &SceneFile, h: f64) -> Result<f64, String> {
    let variant = super::study::with_spacing(file, h);
    let scene = validate_variant(&variant).map_err(|e| format!("spacing {h}: {e}"))?;
    Ok(crate::sim::estimate(&scene).seconds)
}

fn backend_of(file: &SceneFile) -> Backend {
    match file.method {
        Method::Fdtd => Backend::Fdtd,
        Method::Sph => Backend::SphCpu,
        Method::Lumped => Backend::Lumped,
    }
}

/// Runs the candidates and picks the cheapest that meets `target` (relative L2 of the
/// probes). `progress` hears each trial.
pub fn choose(
    file: &SceneFile,
    target: f64,
    mut progress: impl FnMut(&str),
) -> Result<Choice, String> {
    let s0 = spacing_of(file).ok_or("a lumped scene has no spacing to choose")?;
    let mut reasons = Vec::new();
    let mut models: Vec<(SceneFile, String)> = vec![(file.clone(), "the scene as written".into())];
    let linear = nonlinear_reason(file);
    if file.method == Method::Sph {
        match &linear {
            None => {
                models.push((fdtd_twin(file, s0)?, "its FDTD twin".into()));
                reasons.push(
                    "the scene is linear acoustics (small amplitudes, fixed walls), so FDTD models it"
                        .into(),
                );
            }
            Some(why) => reasons.push(format!("FDTD cannot model it: {why}")),
        }
    }
    for (m, what) in models.clone() {
        match one_dimensional(&m) {
            Ok(one) => models.push((one, format!("{what}, reduced to 1-D"))),
            Err(why) if m.method == file.method => {
                reasons.push(format!("1-D does not suffice: {why}"))
            }
            Err(_) => {}
        }
    }
    // One reference for all candidates, on the full-dimensional scene's probes.
    let reference_spec = validate_variant(file)
        .ok()
        .and_then(|s| ReferenceSpec::default_for(&s))
        .unwrap_or(ReferenceSpec::Fdtd(None));
    let self_convergence = linear.is_some() && reference_spec != ReferenceSpec::Analytic;
    let mut candidates = Vec::new();
    let mut references = Vec::new();
    let mut best: Option<(usize, f64)> = None;
    for (m, what) in &models {
        let dims = m
            .sph
            .as_ref()
            .map(|s| s.dims)
            .or(m.fdtd.as_ref().map(|f| f.dims))
            .unwrap_or(1);
        let method = m.method.as_str();
        let mut cand = Candidate {
            method,
            dims,
            trials: Vec::new(),
            order: None,
            spacing: None,
            predicted_error: None,
            predicted_seconds: None,
            verified: None,
            note: what.clone(),
        };
        let trials = [s0, s0 / 2.0];
        // The reference for this candidate: analytic, the FDTD twin 4x finer than the finest
        // trial, or (nonlinear scenes) this candidate's own run 4x finer.
        let reference = if self_convergence {
            let fine = super::study::with_spacing(m, trials[1] / 4.0);
            let scene = validate_variant(&fine).map_err(|e| e.to_string())?;
            let (sink, _) =
                super::study::run_in_memory(&scene, backend_of(m)).map_err(|e| e.to_string())?;
            super::study::Reference::from_memory(&scene, &sink)
        } else {
            // The reference is computed on the candidate's own probe positions.
            build_reference(m, &reference_spec, trials[1])?.0
        };
        for &h in &trials {
            let backend = backend_of(m);
            let p = work_point(m, h, backend, &reference)?;
            progress(&format!(
                "  {method} {dims}-D at {h} m: error {}, {:.3} s",
                p.error
                    .map_or_else(|| p.outcome.clone(), |e| format!("{e:.3e}")),
                p.wall_seconds
            ));
            if let Some(e) = p.error {
                cand.trials.push((h, e, p.wall_seconds, p.elements));
            }
        }
        let pts: Vec<(f64, f64)> = cand.trials.iter().map(|t| (t.0, t.1)).collect();
        if let Some((order, a)) = fit_power(&pts).filter(|(o, _)| *o > 0.3) {
            cand.order = Some(order);
            let h_star = (target / a).powf(1.0 / order);
            if let Some(h) = fitting_spacing(m, h_star.min(4.0 * s0)) {
                cand.spacing = Some(h);
                cand.predicted_error = Some(a * h.powf(order));
                cand.predicted_seconds = Some(estimated_seconds(m, h)?);
            }
        } else {
            cand.note
                .push_str("; its error did not fall with the spacing, so no spacing is predicted");
        }
        if let (Some(sec), Some(_)) = (cand.predicted_seconds, cand.spacing)
            && best.is_none_or(|(_, b)| sec < b)
        {
            best = Some((candidates.len(), sec));
        }
        candidates.push(cand);
        references.push(reference);
    }
    let chosen = best.map(|b| b.0);
    // Measure the choice: a prediction at the edge of the target can miss it. Refine the
    // spacing by the fitted order until the run meets the target (three tries).
    if let Some(i) = chosen {
        let (m, reference) = (&models[i].0, &references[i]);
        let c = &mut candidates[i];
        let order = c.order.expect("chosen has an order");
        for _ in 0..3 {
            let h = c.spacing.expect("chosen has a spacing");
            let p = work_point(m, h, backend_of(m), reference)?;
            let Some(e) = p.error else {
                return Err(format!(
                    "the chosen model at {h} m did not run: {}",
                    p.outcome
                ));
            };
            progress(&format!(
                "  verify {} {}-D at {h:.4e} m: error {e:.3e}, {:.3} s",
                c.method, c.dims, p.wall_seconds
            ));
            c.verified = Some((e, p.wall_seconds));
            if e <= target {
                break;
            }
            let finer = h * (0.95 * target / e).powf(1.0 / order);
            match fitting_spacing(m, finer) {
                Some(next) if next < h => c.spacing = Some(next),
                _ => break,
            }
        }
    }
    let chosen = chosen.filter(|&i| candidates[i].verified.is_some_and(|(e, _)| e <= target));
    let scene = chosen.map(|i| {
        let c = &candidates[i];
        super::study::with_spacing(&models[i].0, c.spacing.expect("chosen has a spacing"))
    });
    if let Some(i) = chosen {
        let c = &candidates[i];
        let (e, t) = c.verified.unwrap_or((f64::NAN, f64::NAN));
        reasons.push(format!(
            "chosen: {} ({}-D, {}) at spacing {:.4e} m, the cheapest of {} candidates by \
             estimated cost; measured there: error {e:.2e} ({} the target {target}) in {t:.3} s",
            c.method,
            c.dims,
            c.note,
            c.spacing.unwrap_or(f64::NAN),
            candidates.len(),
            if e <= target { "meets" } else { "misses" }
        ));
    } else {
        reasons.push("no candidate's error fell with its spacing: none was chosen".into());
    }
    Ok(Choice {
        target,
        reference: if self_convergence {
            "each candidate's own run at a quarter of its finer trial spacing (self-convergence: \
             the scene is nonlinear)"
                .into()
        } else {
            match reference_spec {
                ReferenceSpec::Analytic => "analytic free-field solution".into(),
                _ => "the scene's FDTD twin at a quarter of the finer trial spacing".into(),
            }
        },
        chosen,
        candidates,
        scene,
        reasons,
    })
}
