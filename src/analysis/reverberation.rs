//! A room's reverberation from its receivers' impulse responses (`sphonic study
//! reverberation`): Schroeder's backward-integrated energy decay, the decay times fitted to
//! it (T20 from −5 to −25 dB, T30 from −5 to −35 dB, both extrapolated to 60 dB), and, for an
//! FDTD room, Sabine's and Eyring's formulas from its faces' random-incidence absorption.
//!
//! Schroeder (1965): E(t) = ∫_t^∞ p²(τ) dτ is the ensemble average of the squared decays
//! over all excitations; its slope in dB gives the decay rate without the noise of one
//! response. The integral is cut at the run's end, which bends the curve's last few dB
//! down: run for about the RT60 so the −35 dB point stays clear of it.

use super::chart::{Chart, Series};
use super::study::run_in_memory;
use crate::run::Outcome;
use crate::scene::{Face, FdtdFace, Scene};
use crate::sim::Backend;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Schroeder's energy decay curve of `p`, dB relative to its start (the last sample's is
/// −∞ and left out of any fit).
pub fn energy_decay_db(p: &[f64]) -> Vec<f64> {
    let mut tail = vec![0.0; p.len()];
    let mut sum = 0.0;
    for i in (0..p.len()).rev() {
        sum += p[i] * p[i];
        tail[i] = sum;
    }
    let total = tail.first().copied().unwrap_or(0.0).max(f64::MIN_POSITIVE);
    tail.iter().map(|e| 10.0 * (e / total).log10()).collect()
}

/// The decay time (s, extrapolated to 60 dB) of a least-squares line through the energy
/// decay curve between `from` and `to` dB (e.g. −5 and −25 for T20); None when the curve does
/// not reach `to`.
pub fn decay_time(times: &[f64], edc_db: &[f64], from: f64, to: f64) -> Option<f64> {
    let pts: Vec<(f64, f64)> = times
        .iter()
        .zip(edc_db)
        .skip_while(|(_, e)| **e > from)
        .take_while(|(_, e)| **e >= to)
        .map(|(t, e)| (*t, *e))
        .collect();
    // The curve must pass `to` after the points taken (else it stopped short).
    let reached = edc_db.iter().any(|e| *e < to && e.is_finite());
    if pts.len() < 4 || !reached {
        return None;
    }
    let (slope, _) = super::study::fit_line(&pts)?;
    (slope < 0.0).then(|| -60.0 / slope)
}

/// A box room's classical decay times from its faces' random-incidence absorption.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoomTheory {
    /// m³ (or m² in 2-D).
    pub volume: f64,
    /// m² (or m in 2-D).
    pub surface: f64,
    /// Area-weighted mean absorption ᾱ: Paris' α of each impedance face, 1 for an absorbing
    /// (open) face, 0 for a rigid one.
    pub mean_absorption: f64,
    /// Sabine's decay time, s: 6 ln 10 · ℓ / (c ᾱ), with ℓ the diffuse field's mean free
    /// path (4 V / S in 3-D, so 24 ln 10 V / (c S ᾱ); π A / L in 2-D).
    pub sabine: f64,
    /// Eyring's: 6 ln 10 · ℓ / (−c ln(1 − ᾱ)).
    pub eyring: f64,
}

/// Sabine's and Eyring's decay times of an FDTD scene's box. In 2-D the diffuse field's mean
/// free path is π A / L (against 4 V / S in 3-D), so T = 6 ln 10 · π A / (c L · a) with
/// a = ᾱ (Sabine) or −ln(1 − ᾱ) (Eyring). None for other scenes.
pub fn room_theory(scene: &Scene) -> Option<RoomTheory> {
    let params = scene.fdtd.as_ref()?;
    let spec = scene.file.fdtd.as_ref()?;
    let dims = params.dims;
    if dims < 2 {
        return None;
    }
    let (lo, hi) = (spec.domain.min.coords(), spec.domain.max.coords());
    let extent: Vec<f64> = (0..dims).map(|a| hi[a] - lo[a]).collect();
    let volume: f64 = extent.iter().product();
    let rho_c = scene.medium.density * scene.medium.sound_speed;
    let (mut surface, mut absorbed) = (0.0, 0.0);
    for face in Face::ALL.iter().filter(|f| f.axis() < dims) {
        let area = volume / extent[face.axis()];
        let alpha = match params.faces[*face as usize] {
            FdtdFace::Rigid => 0.0,
            FdtdFace::Layer { .. } => 1.0,
            FdtdFace::Impedance { impedance } => crate::math::paris_absorption(impedance / rho_c),
        };
        surface += area;
        absorbed += area * alpha;
    }
    let mean = absorbed / surface;
    let c = scene.medium.sound_speed;
    let path = if dims == 3 {
        4.0 * volume / surface
    } else {
        std::f64::consts::PI * volume / surface
    };
    // T = 60 dB / (10 log10(e) · c a / path) = 6 ln 10 · path / (c a).
    let t = |a: f64| 6.0 * std::f64::consts::LN_10 * path / (c * a);
    Some(RoomTheory {
        volume,
        surface,
        mean_absorption: mean,
        sabine: t(mean),
        eyring: t(-(1.0 - mean).ln()),
    })
}

/// Schroeder's decay curve of a box room by image sources (Allen & Berkley 1979), each
/// reflection taking the plane-wave coefficient R(θ) = (ζ cos θ − 1)/(ζ cos θ + 1) of its
/// face at the image's angle (ζ = Z/ρ0c0 per face in `Face::ALL` order; `f64::INFINITY` for
/// a rigid face, 1 for an open one, which gives R = 0). Energy arrives as R²/d² at t = d/c;
/// the curve is sampled at `times` (dB relative to the total up to the last). The reference
/// for a rectangular room, which is not diffuse: its axial and tangential paths meet fewer
/// walls than the mean free path says, so its late decay is slower than Eyring's.
pub fn image_source_decay_db(
    extent: [f64; 3],
    source: [f64; 3],
    receiver: [f64; 3],
    zeta: [f64; 6],
    sound_speed: f64,
    times: &[f64],
) -> Vec<f64> {
    let t_max = times.last().copied().unwrap_or(0.0);
    let reach = sound_speed * t_max;
    // Per axis: image coordinate offsets and the reflections on its min and max faces.
    let axis_images = |a: usize| -> Vec<(f64, u32, u32)> {
        if extent[a] == 0.0 {
            return vec![(0.0, 0, 0)];
        }
        let m_max = (reach / (2.0 * extent[a])).ceil() as i64 + 1;
        let mut v = Vec::new();
        for m in -m_max..=m_max {
            for q in 0..2i64 {
                let x = (1 - 2 * q) as f64 * source[a] + 2.0 * m as f64 * extent[a];
                let d = x - receiver[a];
                if d.abs() <= reach {
                    v.push((d, (m - q).unsigned_abs() as u32, m.unsigned_abs() as u32));
                }
            }
        }
        v
    };
    let [ix, iy, iz] = [axis_images(0), axis_images(1), axis_images(2)];
    let mut arrivals: Vec<(f64, f64)> = Vec::new();
    for &(dx, x0, x1) in &ix {
        for &(dy, y0, y1) in &iy {
            let dxy = dx * dx + dy * dy;
            if dxy > reach * reach {
                continue;
            }
            for &(dz, z0, z1) in &iz {
                let d2 = dxy + dz * dz;
                if d2 > reach * reach {
                    continue;
                }
                let d = d2.sqrt().max(1e-9);
                let mut gain = 1.0;
                for (delta, lo, hi, a) in [(dx, x0, x1, 0), (dy, y0, y1, 1), (dz, z0, z1, 2)] {
                    if lo + hi == 0 {
                        continue;
                    }
                    let cos = delta.abs() / d;
                    let r2 = |z: f64| crate::math::plane_wave_reflection(z, cos).powi(2);
                    gain *= r2(zeta[2 * a]).powi(lo as i32) * r2(zeta[2 * a + 1]).powi(hi as i32);
                }
                let spread = if extent[2] == 0.0 { d } else { d2 };
                arrivals.push((d / sound_speed, gain / spread));
            }
        }
    }
    arrivals.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = arrivals
        .iter()
        .map(|a| a.1)
        .sum::<f64>()
        .max(f64::MIN_POSITIVE);
    // Energy still to come at each sample time.
    let mut out = Vec::with_capacity(times.len());
    let mut k = 0;
    let mut arrived = 0.0;
    for &t in times {
        while k < arrivals.len() && arrivals[k].0 < t {
            arrived += arrivals[k].1;
            k += 1;
        }
        out.push(10.0 * ((total - arrived).max(0.0) / total).log10());
    }
    out
}

/// One receiver's decay.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReceiverDecay {
    pub probe: String,
    pub t20: Option<f64>,
    pub t30: Option<f64>,
    /// T30 of the image-source decay of the same box, source and receiver (FDTD box rooms
    /// with one pulse).
    pub image_source_t30: Option<f64>,
    /// (time, dB) of the energy decay curve, every sample.
    #[serde(skip)]
    pub curve: Vec<(f64, f64)>,
}

/// A room's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reverberation {
    pub scene: String,
    pub backend: String,
    pub receivers: Vec<ReceiverDecay>,
    pub theory: Option<RoomTheory>,
    pub wall_seconds: f64,
}

impl Reverberation {
    /// The mean T30 over the receivers that reached −35 dB (T20 where none did).
    pub fn mean_decay_time(&self) -> Option<f64> {
        let pick = |f: fn(&ReceiverDecay) -> Option<f64>| {
            let v: Vec<f64> = self.receivers.iter().filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        pick(|r| r.t30).or_else(|| pick(|r| r.t20))
    }
}

/// `file` (an FDTD scene) with every impedance face at random-incidence absorption `alpha`,
/// validated; an error for other scenes, a scene without impedance faces, or a bad α.
pub fn with_absorption(file: &crate::scene::SceneFile, alpha: f64) -> Result<Scene, String> {
    use crate::scene::FaceSpec;
    let mut file = file.clone();
    let Some(fdtd) = file.fdtd.as_mut() else {
        return Err("takes an FDTD scene (its impedance faces)".into());
    };
    let mut found = false;
    for f in fdtd.faces.conditions_mut() {
        if matches!(f, FaceSpec::Impedance { .. }) {
            found = true;
            *f = FaceSpec::Impedance {
                impedance: None,
                absorption: Some(alpha),
            };
        }
    }
    if !found {
        return Err("the scene has no impedance face to set".into());
    }
    super::study::validate_variant(&file).map_err(|e| e.to_string())
}

/// Runs `scene` and measures each probe's decay.
pub fn reverberation(scene: &Scene, backend: Backend) -> Result<Reverberation, String> {
    let (sink, summary) = run_in_memory(scene, backend).map_err(|e| e.to_string())?;
    if summary.outcome != Outcome::Succeeded {
        return Err(format!(
            "{}: the run ended {} at {:.4e} s",
            scene.name,
            summary.outcome.name(),
            summary.sim_time
        ));
    }
    let times = sink.times();
    let images = image_source_setup(scene);
    let receivers = scene
        .file
        .probes
        .iter()
        .enumerate()
        .map(|(i, probe)| {
            let edc = energy_decay_db(&sink.pressure(i));
            ReceiverDecay {
                probe: probe.name.clone(),
                t20: decay_time(&times, &edc, -5.0, -25.0),
                t30: decay_time(&times, &edc, -5.0, -35.0),
                image_source_t30: images.as_ref().and_then(|(extent, source, zeta)| {
                    let lo = scene.file.fdtd.as_ref()?.domain.min.coords();
                    let at = probe.at.coords();
                    let receiver: [f64; 3] =
                        std::array::from_fn(|a| at.get(a).map_or(0.0, |v| v - lo[a]));
                    let c = scene.medium.sound_speed;
                    let decay = image_source_decay_db(*extent, *source, receiver, *zeta, c, &times);
                    decay_time(&times, &decay, -5.0, -35.0)
                }),
                curve: times
                    .iter()
                    .zip(&edc)
                    .filter(|(_, e)| e.is_finite())
                    .map(|(t, e)| (*t, *e))
                    .collect(),
            }
        })
        .collect();
    Ok(Reverberation {
        scene: scene.name.clone(),
        backend: summary.info.backend.to_string(),
        receivers,
        theory: room_theory(scene),
        wall_seconds: summary.wall_seconds,
    })
}

/// The box, source (relative to its min corner) and per-face ζ for `image_source_decay_db`,
/// for an FDTD scene of one pressure or radial pulse in 2-D or 3-D.
fn image_source_setup(scene: &Scene) -> Option<([f64; 3], [f64; 3], [f64; 6])> {
    use crate::scene::ExcitationSpec;
    let params = scene.fdtd.as_ref()?;
    let spec = scene.file.fdtd.as_ref()?;
    if params.dims < 2 || scene.file.excitation.len() != 1 || spec.piston.is_some() {
        return None;
    }
    let center = match &scene.file.excitation[0] {
        ExcitationSpec::PressurePulse { center, .. }
        | ExcitationSpec::RadialPulse { center, .. } => center.coords(),
        _ => return None,
    };
    let (lo, hi) = (spec.domain.min.coords(), spec.domain.max.coords());
    let extent = std::array::from_fn(|a| if a < params.dims { hi[a] - lo[a] } else { 0.0 });
    let source = std::array::from_fn(|a| {
        if a < params.dims {
            center[a] - lo[a]
        } else {
            0.0
        }
    });
    let rho_c = scene.medium.density * scene.medium.sound_speed;
    let zeta = std::array::from_fn(|f| match params.faces[f] {
        FdtdFace::Rigid => f64::INFINITY,
        FdtdFace::Layer { .. } => 1.0,
        FdtdFace::Impedance { impedance } => impedance / rho_c,
    });
    Some((extent, source, zeta))
}

/// Writes reverberation.{csv,json} and a chart of the decay curves per room into `dir`.
pub fn write(dir: &Path, rooms: &[(String, Reverberation)]) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.5}"));
    let mut csv = String::from(
        "room,probe,t20_s,t30_s,image_source_t30_s,mean_absorption,sabine_s,eyring_s,backend,\
         wall_seconds\n",
    );
    for (label, r) in rooms {
        for rec in &r.receivers {
            csv.push_str(&format!(
                "{label},{},{},{},{},{},{},{},{},{:.3}\n",
                rec.probe,
                opt(rec.t20),
                opt(rec.t30),
                opt(rec.image_source_t30),
                opt(r.theory.as_ref().map(|t| t.mean_absorption)),
                opt(r.theory.as_ref().map(|t| t.sabine)),
                opt(r.theory.as_ref().map(|t| t.eyring)),
                r.backend,
                r.wall_seconds
            ));
        }
    }
    let csv_path = dir.join("reverberation.csv");
    std::fs::write(&csv_path, csv).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let json_path = dir.join("reverberation.json");
    let json = serde_json::to_string_pretty(
        &rooms
            .iter()
            .map(|(l, r)| serde_json::json!({ "room": l, "result": r }))
            .collect::<Vec<_>>(),
    )
    .map_err(|e| e.to_string())?;
    std::fs::write(&json_path, json).map_err(|e| format!("{}: {e}", json_path.display()))?;
    let mut written = vec![csv_path, json_path];
    let machine = crate::bench::Machine::detect();
    let mut series = Vec::new();
    for (label, r) in rooms {
        if let Some(rec) = r.receivers.first() {
            // Thinned to about 400 points a curve.
            let step = (rec.curve.len() / 400).max(1);
            series.push(Series::line(
                format!("{label}, {}", rec.probe),
                rec.curve
                    .iter()
                    .step_by(step)
                    .copied()
                    .filter(|p| p.1 >= -70.0)
                    .collect(),
            ));
        }
        if let Some(t) = &r.theory {
            series.push(Series::line(
                format!("{label}: Eyring, T = {:.3} s", t.eyring),
                vec![(0.0, 0.0), (t.eyring, -60.0)],
            ));
        }
    }
    if !series.is_empty() {
        let chart = Chart {
            title: "Energy decay (Schroeder) against Eyring's slope".into(),
            x_label: "time (s)".into(),
            y_label: "energy decay (dB)".into(),
            x_log: false,
            y_log: false,
            series,
            caption: format!(
                "first receiver of each room, down to -70 dB; {} ({} threads)",
                machine.cpu, machine.threads
            ),
            legend_left: false,
        };
        written.extend(chart.write(dir, "reverberation")?);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: p = e^(−t/τ) sin(ωt) has its energy fall 60 dB in T = 3 τ ln 10
    /// (10 log10 e^(−2T/τ) = −60). Measure: T20 and T30 of such a signal sampled at 20 kHz
    /// over 3 T. Tolerance: 1 %.
    #[test]
    fn an_exponential_decay_gives_its_decay_time() {
        let tau = 0.05;
        let expected = 3.0 * tau * std::f64::consts::LN_10;
        let dt = 5e-5;
        let n = (3.0 * expected / dt) as usize;
        let times: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let p: Vec<f64> = times
            .iter()
            .map(|t| (-t / tau).exp() * (2.0 * std::f64::consts::PI * 700.0 * t).sin())
            .collect();
        let edc = energy_decay_db(&p);
        let t20 = decay_time(&times, &edc, -5.0, -25.0).unwrap();
        let t30 = decay_time(&times, &edc, -5.0, -35.0).unwrap();
        println!("T expected {expected:.5} s: T20 {t20:.5}, T30 {t30:.5}");
        assert!((t20 / expected - 1.0).abs() < 0.01);
        assert!((t30 / expected - 1.0).abs() < 0.01);
        // A curve that stops short gives none.
        assert_eq!(decay_time(&times[..50], &edc[..50], -5.0, -25.0), None);
    }
}
