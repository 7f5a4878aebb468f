//! Study `dispersion`: the loss (dB per wavelength) and phase-speed error of a plane sound
//! wave in SPH against particles per wavelength, for each stabilisation (PHYSICS.md §6,
//! "Measures"): the chart a user picks a resolution and a scheme from.
//!
//! The scene is built here: a tube (1-D) or a channel four supports wide with free-slip
//! mirror side walls (2-D) of 16 wavelengths, a sine piston at x = 0, the far end closed.
//! Probes at 2, 3 and 12 wavelengths read the wave from period 13 to 19, after the front
//! has passed the far probe and before the reflection from the far end returns to it
//! (period 20). Each probe's complex amplitude at the drive frequency over that window
//! gives the loss, 20 log10 |A(2λ)| / |A(12λ)| over ten wavelengths, and the phase speed:
//! the one-wavelength pair fixes the whole turns the ten-wavelength phase has, so errors up
//! to ±40 % read without aliasing.
//!
//! Grid noise is the energy of the pressure along the tube above half the lattice's Nyquist
//! wavenumber, as a fraction of the total, at the last line frame (sampled at the spacing).

use super::study::{run_in_memory, validate_variant};
use crate::run::Outcome;
use crate::scene::Format;
use crate::sim::Backend;

/// The named settings a dispersion study compares: each is TOML lines for `[sph]`.
pub const VARIANTS: [(&str, &str); 9] = [
    // The thesis' scheme (`variant_lines` names the predictor where no part sets one).
    ("none", ""),
    ("staggered", "integrator = \"staggered\""),
    ("absolute", "pressure = \"absolute\""),
    ("variable-h", "variable_h = true"),
    ("viscosity", "viscosity = { alpha = 0.1, beta = 0.0 }"),
    (
        "delta-sph",
        "stabilisation = { kind = \"delta-sph\", delta = 0.1 }",
    ),
    (
        "delta-sph-antuono",
        "stabilisation = { kind = \"delta-sph\", delta = 0.1, form = \"antuono\" }",
    ),
    ("riemann", "stabilisation = { kind = \"riemann\" }"),
    (
        "riemann-limited",
        "stabilisation = { kind = \"riemann\", limit_density = true }",
    ),
];

/// The `[sph]` lines of a variant name: one of `VARIANTS`, or several joined by `+`
/// (`staggered+delta-sph-antuono`). Every variant names its integrator, pressure form and
/// smoothing length: where none of its parts sets one, the thesis' predictor, gauge
/// pressure and a fixed h (so `none` is the thesis' scheme whatever the scenes' defaults).
/// `defaults` alone is the scenes' defaults, each resolved for the case as validation does.
pub fn variant_lines(name: &str) -> Result<String, String> {
    if name == "defaults" {
        return Ok(String::new());
    }
    let mut lines = Vec::new();
    for part in name.split('+') {
        let (_, text) = VARIANTS.iter().find(|(n, _)| *n == part).ok_or_else(|| {
            format!(
                "unknown variant {part:?} in {name:?}: give one of {} (joined by +), or \
                 defaults",
                VARIANTS.map(|v| v.0).join(", ")
            )
        })?;
        if !text.is_empty() {
            lines.push(*text);
        }
    }
    for (key, pinned) in [
        ("integrator", "integrator = \"predictor\""),
        ("pressure", "pressure = \"gauge\""),
        ("variable_h", "variable_h = false"),
    ] {
        if !lines.iter().any(|l| l.starts_with(key)) {
            lines.insert(0, pinned);
        }
    }
    Ok(lines.join("\n"))
}

/// What one run of the study is.
#[derive(Debug, Clone, PartialEq)]
pub struct DispersionCase {
    pub dims: usize,
    pub particles_per_wavelength: f64,
    pub frequency: f64,
    pub kappa: f64,
    /// Piston velocity amplitude, m/s.
    pub amplitude: f64,
    pub variant: String,
}

/// One measured run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DispersionPoint {
    pub dims: usize,
    pub variant: String,
    pub particles_per_wavelength: f64,
    pub backend: &'static str,
    pub outcome: String,
    pub wall_seconds: f64,
    pub steps: u64,
    /// Amplitude loss per wavelength travelled, dB (negative: the wave grew).
    pub loss_db_per_wavelength: Option<f64>,
    /// (c_phase − c0) / c0.
    pub phase_speed_error: Option<f64>,
    /// Energy above half the Nyquist wavenumber over the total, last line frame.
    pub grid_noise: Option<f64>,
}

/// Speed of sound of the scenes' default medium (air at 20 °C, PHYSICS.md §0), m/s.
pub fn air_sound_speed() -> f64 {
    use crate::math::air;
    crate::math::ideal_gas_sound_speed(air::GAMMA, air::PRESSURE, air::DENSITY)
}

/// The plane-wave scene of a case, as TOML.
pub fn scene_text(case: &DispersionCase) -> Result<String, String> {
    let c0 = air_sound_speed();
    let lambda = c0 / case.frequency;
    let s = lambda / case.particles_per_wavelength;
    let length = 16.0 * lambda;
    let width = 4.0 * 2.0 * case.kappa * s;
    let (domain, at): (String, Box<dyn Fn(f64) -> String>) = match case.dims {
        1 => (
            format!("{{ min = [0.0], max = [{length}] }}"),
            Box::new(|x| format!("{x}")),
        ),
        2 => (
            format!("{{ min = [0.0, 0.0], max = [{length}, {width}] }}"),
            Box::new(move |x| format!("[{x}, {}]", 0.5 * width)),
        ),
        d => {
            return Err(format!(
                "--dims {d}: the dispersion study runs in 1 or 2 dimensions"
            ));
        }
    };
    let line_to = at(length);
    let points = (length / s).round() as usize + 1;
    Ok(format!(
        r#"version = 1
name = "dispersion-{variant}-{dims}d-{ppw}"
method = "sph"
duration = {duration}
[sph]
dims = {dims}
spacing = {s}
kappa = {kappa}
cfl = 0.3
domain = {domain}
walls = {{ default = "mirror" }}
piston = {{ face = "x-min", motion = {{ kind = "sine", amplitude = {amp}, frequency = {f} }} }}
{extra}
[[probes]]
name = "two-wavelengths"
at = {p1}
[[probes]]
name = "three-wavelengths"
at = {p2}
[[probes]]
name = "twelve-wavelengths"
at = {p3}
[[lines]]
name = "tube"
from = {line_from}
to = {line_to}
points = {points}
[output]
sample_rate = {rate}
line_rate = {line_rate}
"#,
        variant = case.variant.replace('+', "-"),
        dims = case.dims,
        ppw = case.particles_per_wavelength,
        duration = 19.0 / case.frequency,
        kappa = case.kappa,
        amp = case.amplitude,
        f = case.frequency,
        extra = variant_lines(&case.variant)?,
        p1 = at(2.0 * lambda),
        p2 = at(3.0 * lambda),
        p3 = at(12.0 * lambda),
        line_from = at(0.0),
        rate = 64.0 * case.frequency,
        line_rate = case.frequency,
    ))
}

/// Complex amplitude of `signal` at `frequency` over samples in [t0, t1).
pub fn amplitude(times: &[f64], signal: &[f64], frequency: f64, t0: f64, t1: f64) -> (f64, f64) {
    let w = 2.0 * std::f64::consts::PI * frequency;
    let (mut re, mut im, mut n) = (0.0, 0.0, 0usize);
    for (&t, &p) in times.iter().zip(signal) {
        if t >= t0 && t < t1 {
            re += p * (w * t).cos();
            im -= p * (w * t).sin();
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    (2.0 * re / n, 2.0 * im / n)
}

/// Phase of b relative to a, in (−π, π].
fn phase_between(a: (f64, f64), b: (f64, f64)) -> f64 {
    // arg(b / a) = arg(b · conj(a))
    let re = b.0 * a.0 + b.1 * a.1;
    let im = b.1 * a.0 - b.0 * a.1;
    im.atan2(re)
}

/// The loss per wavelength (dB) and phase-speed error from the three probes' amplitudes
/// at 2, 3 and 12 wavelengths.
pub fn loss_and_phase(a2: (f64, f64), a3: (f64, f64), a12: (f64, f64)) -> (f64, f64) {
    let mag = |a: (f64, f64)| (a.0 * a.0 + a.1 * a.1).sqrt();
    let loss = 20.0 * (mag(a2) / mag(a12)).log10() / 10.0;
    let two_pi = 2.0 * std::f64::consts::PI;
    // k_num λ0 from one wavelength (unambiguous while it lies within (π, 3π)), then the
    // whole turns of the ten-wavelength span closest to ten times it.
    let coarse = two_pi - phase_between(a2, a3);
    let fine = -phase_between(a2, a12);
    let turns = ((10.0 * coarse - fine) / two_pi).round();
    let k_lambda = (fine + two_pi * turns) / 10.0;
    (loss, two_pi / k_lambda - 1.0)
}

/// Energy of `p` above half the Nyquist wavenumber, as a fraction of all but the mean.
pub fn grid_noise(p: &[f64]) -> f64 {
    let n = p.len();
    if n < 8 {
        return 0.0;
    }
    let mean = p.iter().sum::<f64>() / n as f64;
    let mut planner = rustfft::FftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(n);
    let mut buf: Vec<rustfft::num_complex::Complex<f64>> = p
        .iter()
        .map(|&x| rustfft::num_complex::Complex::new(x - mean, 0.0))
        .collect();
    fft.process(&mut buf);
    let half = n / 2;
    let power: Vec<f64> = buf[1..=half].iter().map(|c| c.norm_sqr()).collect();
    let total: f64 = power.iter().sum();
    if total <= 0.0 {
        return 0.0;
    }
    power[half / 2..].iter().sum::<f64>() / total
}

/// Runs one case and measures it.
pub fn run_case(case: &DispersionCase, backend: Backend) -> Result<DispersionPoint, String> {
    let text = scene_text(case)?;
    let (file, _) = crate::scene::parse_file(&text, Format::Toml).map_err(|e| e.to_string())?;
    let scene = validate_variant(&file).map_err(|e| format!("{}: {e}", case.variant))?;
    let (sink, summary) = run_in_memory(&scene, backend).map_err(|e| e.to_string())?;
    let mut point = DispersionPoint {
        dims: case.dims,
        variant: case.variant.clone(),
        particles_per_wavelength: case.particles_per_wavelength,
        backend: summary.info.backend,
        outcome: summary.outcome.name().to_string(),
        wall_seconds: summary.wall_seconds,
        steps: summary.steps,
        loss_db_per_wavelength: None,
        phase_speed_error: None,
        grid_noise: None,
    };
    if summary.outcome != Outcome::Succeeded {
        return Ok(point);
    }
    let period = 1.0 / case.frequency;
    let times: Vec<f64> = sink.frames.iter().map(|f| f.time).collect();
    let amp = |i: usize| {
        let p: Vec<f64> = sink.frames.iter().map(|f| f.values[i].pressure).collect();
        amplitude(&times, &p, case.frequency, 13.0 * period, 19.0 * period)
    };
    let (loss, phase) = loss_and_phase(amp(0), amp(1), amp(2));
    point.loss_db_per_wavelength = Some(loss);
    point.phase_speed_error = Some(phase);
    point.grid_noise = sink
        .lines
        .last()
        .and_then(|l| l.first())
        .map(|l| grid_noise(&l.pressure));
    Ok(point)
}

/// Writes dispersion.csv, dispersion.json and, per dimension D, the charts
/// dispersion-loss-Dd and dispersion-phase-speed-Dd into `dir`.
pub fn write(
    dir: &std::path::Path,
    points: &[DispersionPoint],
    frequency: f64,
    kappa: f64,
) -> Result<Vec<std::path::PathBuf>, String> {
    use super::chart::{Chart, Series};
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv = String::from(
        "dims,variant,particles_per_wavelength,backend,outcome,wall_seconds,steps,\
         loss_db_per_wavelength,phase_speed_error,grid_noise\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.6e}"));
    for p in points {
        csv.push_str(&format!(
            "{},{},{},{},{},{:.6},{},{},{},{}\n",
            p.dims,
            p.variant,
            p.particles_per_wavelength,
            p.backend,
            p.outcome.replace(',', ";"),
            p.wall_seconds,
            p.steps,
            opt(p.loss_db_per_wavelength),
            opt(p.phase_speed_error),
            opt(p.grid_noise),
        ));
    }
    let csv_path = dir.join("dispersion.csv");
    std::fs::write(&csv_path, csv).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let json_path = dir.join("dispersion.json");
    let json = serde_json::to_string_pretty(points).map_err(|e| e.to_string())?;
    std::fs::write(&json_path, json).map_err(|e| format!("{}: {e}", json_path.display()))?;
    let mut written = vec![csv_path, json_path];
    let machine = crate::bench::Machine::detect();
    let caption = format!(
        "plane wave at {frequency} Hz, kappa {kappa}, from 2 to 12 wavelengths; {} ({} threads)",
        machine.cpu, machine.threads
    );
    let mut dims: Vec<usize> = points.iter().map(|p| p.dims).collect();
    dims.sort_unstable();
    dims.dedup();
    for d in dims {
        let mut variants: Vec<&str> = Vec::new();
        for p in points.iter().filter(|p| p.dims == d) {
            if !variants.contains(&p.variant.as_str()) {
                variants.push(&p.variant);
            }
        }
        let series = |value: &dyn Fn(&DispersionPoint) -> Option<f64>| -> Vec<Series> {
            variants
                .iter()
                .map(|variant| {
                    Series::measured(
                        *variant,
                        points
                            .iter()
                            .filter(|p| p.dims == d && p.variant == *variant)
                            .filter_map(|p| value(p).map(|v| (p.particles_per_wavelength, v)))
                            .collect(),
                    )
                })
                .filter(|s| !s.points.is_empty())
                .collect()
        };
        let loss = Chart {
            title: format!("{d}-D: loss of a plane wave per wavelength travelled"),
            x_label: "particles per wavelength".into(),
            y_label: "loss (dB per wavelength; below 0: growth)".into(),
            x_log: true,
            y_log: false,
            series: series(&|p| p.loss_db_per_wavelength),
            caption: caption.clone(),
            legend_left: false,
        };
        let speed = Chart {
            title: format!("{d}-D: phase-speed error of a plane wave"),
            x_label: "particles per wavelength".into(),
            y_label: "(c − c0) / c0 (%)".into(),
            x_log: true,
            y_log: false,
            series: series(&|p| p.phase_speed_error.map(|e| 100.0 * e)),
            caption: caption.clone(),
            legend_left: false,
        };
        for (stem, chart) in [
            (format!("dispersion-loss-{d}d"), loss),
            (format!("dispersion-phase-speed-{d}d"), speed),
        ] {
            if chart.series.is_empty() {
                continue;
            }
            written.extend(chart.write(dir, &stem)?);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pure travelling wave p = cos(ω t − k x) with k = ω / c: the measure gives the
    /// loss and the phase speed it was built with.
    #[test]
    fn loss_and_phase_read_a_synthetic_wave() {
        let f = 1000.0;
        let c0 = 343.0;
        for (c, decay_db) in [(c0, 0.0), (0.9 * c0, 0.3), (1.3 * c0, 1.0)] {
            let w = 2.0 * std::f64::consts::PI * f;
            let lambda0 = c0 / f;
            let times: Vec<f64> = (0..4000).map(|i| i as f64 / (64.0 * f)).collect();
            let probe = |x_lambdas: f64| {
                let x = x_lambdas * lambda0;
                let gain = 10f64.powf(-decay_db * x_lambdas / 20.0);
                let p: Vec<f64> = times
                    .iter()
                    .map(|t| gain * (w * t - w / c * x).cos())
                    .collect();
                amplitude(&times, &p, f, 13.0 / f, 19.0 / f)
            };
            let (loss, phase) = loss_and_phase(probe(2.0), probe(3.0), probe(12.0));
            assert!(
                (loss - decay_db).abs() < 1e-6,
                "loss {loss} want {decay_db}"
            );
            assert!(
                (phase - (c / c0 - 1.0)).abs() < 1e-6,
                "phase speed error {phase} want {}",
                c / c0 - 1.0
            );
        }
    }

    #[test]
    fn grid_noise_sees_the_odd_even_mode() {
        let smooth: Vec<f64> = (0..200).map(|i| (i as f64 * 0.05).sin()).collect();
        assert!(grid_noise(&smooth) < 1e-3, "{}", grid_noise(&smooth));
        let noisy: Vec<f64> = (0..200)
            .map(|i| (i as f64 * 0.05).sin() + if i % 2 == 0 { 0.5 } else { -0.5 })
            .collect();
        assert!(grid_noise(&noisy) > 0.2, "{}", grid_noise(&noisy));
    }

    #[test]
    fn variants_join_and_name_the_unknown() {
        assert!(
            variant_lines("staggered+delta-sph")
                .unwrap()
                .contains("integrator")
        );
        let none = variant_lines("none").unwrap();
        for pinned in ["predictor", "\"gauge\"", "variable_h = false"] {
            assert!(none.contains(pinned), "{none}");
        }
        assert_eq!(variant_lines("defaults").unwrap(), "");
        let e = variant_lines("staggered+magic").unwrap_err();
        assert!(e.contains("\"magic\""), "{e}");
    }
}
