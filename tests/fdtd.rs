//! FDTD (linear acoustics) against analytic solutions: convergence order in 3-D, the 2-D
//! pulse, the piston's plane wave, and the stability limit.

mod common;

use common::{bundled, parse, run_in_memory};
use sphonic::analysis::study::{Reference, fit_power, probe_error, validate_variant, with_spacing};
use sphonic::run::Outcome;

/// The 3-D radial pulse of fdtd-pulse-3d in a 0.64 m cube (so the finest grid stays small),
/// probes at 0.1 and 0.2 m, stopped before any wall reflection reaches them.
fn small_cube(spacing: f64) -> String {
    format!(
        r#"
version = 1
method = "fdtd"
duration = 0.00055
[fdtd]
dims = 3
spacing = {spacing}
courant = 0.5
domain = {{ min = [0.0, 0.0, 0.0], max = [0.64, 0.64, 0.64] }}
[[excitation]]
kind = "radial-pulse"
center = [0.32, 0.32, 0.32]
amplitude = 0.01
width = 0.08
[[probes]]
name = "r-0.1"
at = [0.42, 0.32, 0.32]
[[probes]]
name = "r-0.2"
at = [0.52, 0.32, 0.32]
[[probes]]
name = "diagonal-0.15"
at = [0.4066, 0.4066, 0.4066]
[output]
sample_rate = 200000
"#
    )
}

/// Reference: the closed-form 3-D free-field solution (analysis::reference::radial_pulse_3d).
/// Measure: relative L2 of the probes' pressure series at spacings 2, 1 and 0.5 cm (4, 8 and
/// 16 cells per pulse width) and the order fitted to the two finer ones.
/// Tolerance: order 1.9 ..= 2.1 (the scheme is second order); finest error below 1 %.
#[test]
fn fdtd_converges_at_second_order_on_the_3d_pulse() {
    let mut points = Vec::new();
    for spacing in [0.02, 0.01, 0.005] {
        let scene = parse(&small_cube(spacing));
        let reference = Reference::analytic(&scene).unwrap();
        let (sink, summary) = run_in_memory(&scene);
        assert_eq!(summary.outcome, Outcome::Succeeded);
        let e = probe_error(&scene.file.probes, &sink.frames, &reference).unwrap();
        println!(
            "spacing {spacing} m: relative L2 {:.4e} ({:?}), {} steps, {:.2} s",
            e.relative_l2, e.probes, summary.steps, summary.wall_seconds
        );
        points.push((spacing, e.relative_l2));
    }
    let (order, _) = fit_power(&points[1..]).unwrap();
    let (order_all, _) = fit_power(&points).unwrap();
    println!("order (1 cm, 5 mm): {order:.3}; all three: {order_all:.3}");
    assert!((1.9..=2.1).contains(&order), "order {order:.3}");
    assert!(points[2].1 < 0.01, "finest error {:.3e}", points[2].1);
}

/// Reference: the 2-D free-field solution (a Hankel transform). Measure: relative L2 of the
/// bundled fdtd-pulse-2d's probes (2.5 mm, 32 cells per pulse width). Tolerance: 5e-3.
#[test]
fn bundled_2d_pulse_matches_its_analytic_solution() {
    let scene = bundled("fdtd-pulse-2d.toml");
    let reference = Reference::analytic(&scene).unwrap();
    let (sink, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let e = probe_error(&scene.file.probes, &sink.frames, &reference).unwrap();
    println!(
        "fdtd-pulse-2d: relative L2 {:.4e} {:?}",
        e.relative_l2, e.probes
    );
    assert!(e.relative_l2 < 5e-3, "{:.4e}", e.relative_l2);
}

/// Reference: a piston's plane wave p′ = ρ0 c0 v(t − x/c0) (linear acoustics) before it
/// reflects. Measure: relative L2 at a probe on the cell centre 0.305 m from a piston moving
/// as a 1 kHz sine (34 cells per wavelength at 1 cm), from half a period after the front
/// (the sudden start's kink in acceleration rings briefly behind it). Tolerance: 1 %.
#[test]
fn a_piston_sends_the_plane_wave_of_linear_acoustics() {
    let scene = parse(
        r#"
version = 1
method = "fdtd"
duration = 0.0025
[fdtd]
dims = 1
spacing = 0.01
courant = 0.8
domain = { min = [0.0], max = [2.0] }
piston = { face = "x-min", motion = { kind = "sine", amplitude = 0.001, frequency = 1000.0 } }
[[probes]]
name = "p"
at = 0.305
[output]
sample_rate = 200000
"#,
    );
    let (sink, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let err = common::sine_piston_error(&scene, &sink, 0.305, 0.001, 1000.0, 0.0005);
    println!("piston plane wave: relative L2 {err:.4e}");
    assert!(err < 0.01, "{err:.4e}");
}

/// Reference: the 3-D stability limit c0 Δt/Δx ≤ 1/√3 ≈ 0.577. Measure: the same pulse at
/// Courant 0.55 (stable to the end) and 0.6 (diverges, with the Courant number as cause).
#[test]
fn past_the_3d_courant_limit_the_run_diverges_and_says_why() {
    let stable = parse(&small_cube(0.02).replace("courant = 0.5", "courant = 0.55"));
    assert_eq!(run_in_memory(&stable).1.outcome, Outcome::Succeeded);
    let mut file = parse(&small_cube(0.02)).file;
    file.duration = 0.01;
    file.fdtd.as_mut().unwrap().courant = 0.6;
    let scene = validate_variant(&with_spacing(&file, 0.02)).unwrap();
    assert!(
        scene.warnings.iter().any(|w| w.contains("stability limit")),
        "{:?}",
        scene.warnings
    );
    let (_, summary) = run_in_memory(&scene);
    match summary.outcome {
        Outcome::Diverged(d) => {
            println!("{d}");
            assert!(d.cause.contains("Courant"), "{}", d.cause);
        }
        other => panic!("expected a divergence, got {other:?}"),
    }
}
