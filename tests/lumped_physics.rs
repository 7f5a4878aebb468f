//! Physics of the lumped mass model (PHYSICS.md §1) against analytic references.
//!
//! Each test names its reference, its measure and its tolerance, and prints the measured
//! value whether it passes or fails (run with `--nocapture` to see them).

mod common;

use common::{bundled, parse, run_in_memory};
use sphonic::analysis::reference::{TubeEnds, dalembert_tube, fubini_harmonic, shock_distance};
use sphonic::analysis::relative_l2;
use sphonic::analysis::spectrum::{dominant_frequencies, tone_amplitude};
use sphonic::run::Outcome;

/// Reference: open–open tube eigenfrequencies f_n = n c0 / (2L) (Eq. 44).
/// Measure: c = 2 L f1, f1 the lowest spectral peak (of those above 5 % of the strongest) of
/// the probe pressure in the bundled scene (thesis 3.4.1). Tolerance: 0.5 % of c0.
#[test]
fn open_tube_first_eigenfrequency_gives_c0() {
    let scene = bundled("lumped-open-tube.toml");
    let (rec, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let rate = scene.file.output.sample_rate;
    let peaks = dominant_frequencies(&rec.pressure(0), rate, 40);
    let strongest = peaks[0].amplitude;
    let f1 = peaks
        .iter()
        .filter(|p| p.amplitude > 0.05 * strongest && p.frequency > 20.0)
        .map(|p| p.frequency)
        .fold(f64::INFINITY, f64::min);
    let length = scene.file.tube.as_ref().unwrap().length;
    let c = 2.0 * length * f1;
    let c0 = scene.medium.sound_speed;
    let err = (c - c0).abs() / c0;
    println!(
        "open tube: f1 = {f1:.3} Hz, c = {c:.3} m/s, c0 = {c0:.3} m/s, error {:.4} %",
        err * 100.0
    );
    assert!(
        err < 0.005,
        "wave speed error {:.4} % (c = {c:.3}, c0 = {c0:.3}) exceeds 0.5 %",
        err * 100.0
    );
}

/// Reference: d'Alembert's solution for a triangle at rest in an open–open tube (two
/// half-height triangles moving apart, inverted at the open ends).
/// Measure: relative L2 error of /lines/tube against it, at every recorded time after 0.
/// Tolerance: 2 %.
#[test]
fn triangle_pulse_matches_dalembert() {
    let scene = bundled("lumped-triangle.toml");
    let (rec, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let c0 = scene.medium.sound_speed;
    let p_init = |x: f64| 100.0 * (1.0 - 2.0 * (x - 0.4).abs() / 0.2).max(0.0);
    let mut worst: (f64, f64) = (0.0, 0.0);
    for frame in rec.lines.iter().skip(1) {
        let line = &frame[0];
        let exact: Vec<f64> = line
            .positions
            .iter()
            .map(|p| dalembert_tube(&p_init, 1.0, TubeEnds::OpenOpen, c0, p[0], line.time))
            .collect();
        let e = relative_l2(&line.pressure, &exact);
        if e > worst.0 {
            worst = (e, line.time);
        }
    }
    println!(
        "triangle: worst relative L2 error {:.4} % at t = {:.4e} s over {} frames",
        worst.0 * 100.0,
        worst.1,
        rec.lines.len() - 1
    );
    assert!(
        rec.lines.len() > 10,
        "too few line frames: {}",
        rec.lines.len()
    );
    assert!(
        worst.0 < 0.02,
        "relative L2 error {:.4} % at t = {:.4e} s exceeds 2 %",
        worst.0 * 100.0,
        worst.1
    );
}

fn sine_scene(spring: &str, amplitude: f64) -> String {
    format!(
        r#"
version = 1
method = "lumped"
duration = 0.005
[tube]
length = 1.0
left = {{ kind = "closed" }}
right = {{ kind = "driven", motion = {{ kind = "sine", amplitude = {amplitude}, frequency = 500.0 }} }}
[lumped]
masses = 1000
spring = "{spring}"
courant = 0.5
[[probes]]
name = "middle"
at = 0.5
[[probes]]
name = "near-wall"
at = 0.05
[output]
sample_rate = 100000
"#
    )
}

/// Reference: the linear model. At 1e-4 m/s (0.04 Pa) the adiabatic spring's nonlinearity
/// is ~1e-7 of the signal. Measure: relative L2 difference of both probes' pressure over the
/// run (a reflection included). Tolerance: 1e-3.
#[test]
fn nonlinear_model_equals_linear_at_small_amplitude() {
    let (lin, _) = run_in_memory(&parse(&sine_scene("linear", 1e-4)));
    let (nl, _) = run_in_memory(&parse(&sine_scene("adiabatic", 1e-4)));
    for probe in 0..2 {
        let d = relative_l2(&nl.pressure(probe), &lin.pressure(probe));
        println!("probe {probe}: relative L2 difference nonlinear vs linear = {d:.3e}");
        assert!(
            d < 1e-3,
            "probe {probe}: relative difference {d:.3e} exceeds 1e-3"
        );
    }
    // And at 170 dB they differ: the nonlinear model steepens the wave.
    let (lin, _) = run_in_memory(&parse(&sine_scene("linear", 20.0)));
    let (nl, _) = run_in_memory(&parse(&sine_scene("adiabatic", 20.0)));
    let d = relative_l2(&nl.pressure(1), &lin.pressure(1));
    println!("at 20 m/s: relative L2 difference = {d:.3e}");
    assert!(
        d > 0.05,
        "at 20 m/s the models should differ, relative difference only {d:.3e}"
    );
}

/// Reference: Fubini's solution for a sinusoidal piston, B2 = 2 J2(2σ)/(2σ) (PHYSICS.md §4).
/// Setup: a 6 m tube driven at x = 0 at 2 kHz with Mach ε = 0.003, so the shock distance is
/// x̄ ≈ 7.6 m; the probe sits at σ = x/x̄ = 0.5. 50 masses per wavelength and Courant 0.95
/// keep the lattice's dispersion far below the harmonic's growth.
/// Measure: the 4 kHz amplitude of the probe's (Eulerian) velocity over 20 periods of steady
/// signal, before any reflection returns, divided by u0. Tolerance: 5 % of B2.
#[test]
fn second_harmonic_follows_fubini() {
    let (f, eps, length) = (2000.0, 0.003, 6.0);
    let medium = sphonic::scene::Scene::parse(
        "version = 1\nmethod = \"lumped\"\nduration = 1\n[tube]\nlength = 1\nleft = { kind = \"open\" }\nright = { kind = \"open\" }\n[lumped]\nmasses = 3\n",
        sphonic::scene::Format::Toml,
    )
    .unwrap()
    .medium;
    let c0 = medium.sound_speed;
    let u0 = eps * c0;
    let x_shock = shock_distance(medium.gamma, c0, u0, f);
    let sigma = 0.5;
    let x_probe = sigma * x_shock;
    let wavelength = c0 / f;
    let masses = (length / (wavelength / 50.0)).round() as usize + 1;
    let arrival = x_probe / c0;
    let window_start = arrival + 1.5e-3;
    let periods = 20.0;
    let duration = window_start + periods / f;
    let back = (2.0 * length - x_probe) / c0;
    assert!(
        duration < back,
        "the reflection would reach the probe inside the window"
    );
    let rate = 200_000.0;
    let scene = parse(&format!(
        r#"
version = 1
method = "lumped"
duration = {duration}
[tube]
length = {length}
left = {{ kind = "driven", motion = {{ kind = "sine", amplitude = {u0}, frequency = {f} }} }}
right = {{ kind = "open" }}
[lumped]
masses = {masses}
spring = "adiabatic"
courant = 0.95
[[probes]]
name = "sigma-0.5"
at = {x_probe}
[output]
sample_rate = {rate}
"#
    ));
    let (rec, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let t = rec.times();
    let v = rec.velocity(0);
    let first = t.iter().position(|&x| x >= window_start).unwrap();
    let n = (periods / f * rate).round() as usize;
    let window = &v[first..first + n];
    let b1 = tone_amplitude(window, rate, f) / u0;
    let b2 = tone_amplitude(window, rate, 2.0 * f) / u0;
    let (b1_ref, b2_ref) = (fubini_harmonic(1, sigma), fubini_harmonic(2, sigma));
    let err = (b2 - b2_ref).abs() / b2_ref;
    println!(
        "Fubini at σ = {sigma} (x = {x_probe:.3} m, x̄ = {x_shock:.3} m, {masses} masses): \
         B1 = {b1:.4} (ref {b1_ref:.4}), B2 = {b2:.4} (ref {b2_ref:.4}), B2 error {:.2} %",
        err * 100.0
    );
    assert!(
        err < 0.05,
        "B2 = {b2:.4} differs from Fubini's {b2_ref:.4} by {:.2} % (> 5 %)",
        err * 100.0
    );
}

/// Reference: a closed, undamped tube conserves energy (kinetic + spring) exactly in
/// continuous time; position Verlet keeps it bounded with O((ω dt)²) oscillation.
/// Measure: largest |E − E0| / E0 over 20 000 steps from /diagnostics. Tolerance: 1e-3.
/// And with a damper the energy only falls.
#[test]
fn closed_tube_conserves_energy_and_dampers_dissipate_it() {
    let text = |damping: f64| {
        format!(
            r#"
version = 1
method = "lumped"
duration = 0.08
[tube]
length = 1.0
left = {{ kind = "closed" }}
right = {{ kind = "closed" }}
[lumped]
masses = 400
spring = "adiabatic"
damping = {damping}
courant = 0.5
[[excitation]]
kind = "triangle"
center = 0.3
width = 0.2
amplitude = 500.0
[output]
diagnostics_rate = 5000
"#
        )
    };
    let (rec, s) = run_in_memory(&parse(&text(0.0)));
    assert!(s.steps > 20_000, "only {} steps", s.steps);
    let worst = rec
        .diagnostics
        .iter()
        .map(|d| d.energy_drift.abs())
        .fold(0.0, f64::max);
    println!(
        "undamped: worst relative energy drift {worst:.3e} over {} steps",
        s.steps
    );
    assert!(worst < 1e-3, "energy drift {worst:.3e} exceeds 1e-3");
    let (rec, _) = run_in_memory(&parse(&text(1e-3)));
    let e: Vec<f64> = rec.diagnostics.iter().map(|d| d.total_energy).collect();
    let rises = e.windows(2).filter(|w| w[1] > w[0] * (1.0 + 1e-9)).count();
    let lost = 1.0 - e[e.len() - 1] / e[0];
    println!(
        "damped: lost {:.2} % of the energy; {rises} rises",
        lost * 100.0
    );
    assert_eq!(rises, 0, "energy rose {rises} times with a damper");
    assert!(lost > 0.01, "the damper removed only {:.3} %", lost * 100.0);
}

/// Reference: position Verlet on the chain is stable only for c0 dt / Δx < 1.
/// Measure: the run's outcome at Courant 1.05. Expect: diverged, with the cause named.
#[test]
fn courant_above_one_diverges_and_says_why() {
    let scene = parse(
        r#"
version = 1
method = "lumped"
duration = 0.01
[tube]
length = 1.0
left = { kind = "closed" }
right = { kind = "open" }
[lumped]
masses = 200
courant = 1.05
[[excitation]]
kind = "impulse"
at = 0.5
pressure = 10.0
"#,
    );
    assert!(
        scene.warnings.iter().any(|w| w.contains("unstable")),
        "{:?}",
        scene.warnings
    );
    let (_, s) = run_in_memory(&scene);
    match &s.outcome {
        Outcome::Diverged(d) => {
            println!("Courant 1.05: {d}");
            assert!(d.step > 1 && d.time > 0.0, "{d:?}");
        }
        other => panic!("expected divergence at Courant 1.05, got {other:?}"),
    }
}

/// Reference: a piston at Mach 1.2 drives a shock the adiabatic lattice cannot hold.
/// Measure: outcome and cause. Expect: diverged, naming a spring and masses crossing.
#[test]
fn supersonic_piston_makes_masses_cross() {
    let scene = parse(
        r#"
version = 1
method = "lumped"
duration = 0.002
[tube]
length = 0.5
left = { kind = "driven", motion = { kind = "constant", velocity = 400.0 } }
right = { kind = "closed" }
[lumped]
masses = 500
spring = "adiabatic"
"#,
    );
    let (_, s) = run_in_memory(&scene);
    match &s.outcome {
        Outcome::Diverged(d) => {
            println!("Mach 1.2 piston: {d}");
            assert!(d.location.starts_with("spring "), "{d:?}");
            assert!(
                d.cause.contains("crossed") || d.cause.contains("not finite"),
                "{d:?}"
            );
        }
        other => panic!("expected divergence, got {other:?}"),
    }
}

/// Reference: the KdV solitary wave of the model moves at V = c0 + a A / 3 with
/// a = (γ+1)/(2 ρ0 c0) and A its peak pressure (taller is faster; this is why the tallest
/// overtakes in lumped-solitons.toml). Measure: the peak's speed from /lines over 1.6 ms,
/// against c0 + a Ā / 3 with Ā the mean recorded peak. Tolerance: 15 % of V − c0, for each
/// of two heights.
#[test]
fn solitary_wave_speed_grows_with_height() {
    let mut excess = Vec::new();
    for amplitude in [8000.0, 3000.0] {
        let scene = parse(&format!(
            r#"
version = 1
method = "lumped"
duration = 0.0018
[tube]
length = 1.0
left = {{ kind = "closed" }}
right = {{ kind = "closed" }}
[lumped]
masses = 2000
spring = "adiabatic"
[[excitation]]
kind = "solitary"
center = 0.1
amplitude = {amplitude}
[[lines]]
name = "tube"
from = 0.0
to = 1.0
points = 4001
[output]
line_rate = 10000
"#
        ));
        let (rec, _) = run_in_memory(&scene);
        let mut track = Vec::new();
        for frame in rec.lines.iter().filter(|f| f[0].time >= 2e-4) {
            let l = &frame[0];
            let (k, &peak) = l
                .pressure
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .unwrap();
            let (a, b, c) = (l.pressure[k - 1], peak, l.pressure[k + 1]);
            let shift = 0.5 * (a - c) / (a - 2.0 * b + c);
            let dx = l.distance[1] - l.distance[0];
            track.push((l.time, l.distance[k] + shift * dx, peak));
        }
        let (t0, x0, _) = track[0];
        let (t1, x1, _) = track[track.len() - 1];
        let speed = (x1 - x0) / (t1 - t0);
        let mean_peak = track.iter().map(|p| p.2).sum::<f64>() / track.len() as f64;
        let m = scene.medium;
        let a = 0.5 * (m.gamma + 1.0) / (m.density * m.sound_speed);
        let want = a * mean_peak / 3.0;
        let got = speed - m.sound_speed;
        let err = (got - want).abs() / want;
        println!(
            "solitary wave A = {amplitude} Pa (mean peak {mean_peak:.0} Pa): V − c0 = {got:.3} m/s, KdV {want:.3} m/s, error {:.1} %",
            err * 100.0
        );
        assert!(
            err < 0.15,
            "V − c0 = {got:.3} m/s vs KdV {want:.3} m/s: {:.1} % off (> 15 %)",
            err * 100.0
        );
        excess.push(got);
    }
    assert!(
        excess[0] > excess[1],
        "the taller wave must be faster: {excess:?}"
    );
}
