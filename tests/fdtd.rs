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

/// Runs `scene` to the end (it must succeed) and measures its probes against `reference`.
fn error_against(
    scene: &sphonic::scene::Scene,
    reference: &Reference,
) -> sphonic::analysis::study::ErrorMeasure {
    let (sink, summary) = run_in_memory(scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    probe_error(&scene.file.probes, &sink.frames, reference).unwrap()
}

/// Reference: the 2-D free-field solution (a Hankel transform). Measure: relative L2 of the
/// bundled fdtd-pulse-2d's probes (2.5 mm, 32 cells per pulse width). Tolerance: 5e-3.
#[test]
fn bundled_2d_pulse_matches_its_analytic_solution() {
    let scene = bundled("fdtd-pulse-2d.toml");
    let e = error_against(&scene, &Reference::analytic(&scene).unwrap());
    println!(
        "fdtd-pulse-2d: relative L2 {:.4e} {:?}",
        e.relative_l2, e.probes
    );
    assert!(e.relative_l2 < 5e-3, "{:.4e}", e.relative_l2);
}

/// Reference: the 2-D free-field solution (a Hankel transform), for 3 ms: 3.3 times as long
/// as the front takes to leave the box. Measure: relative L2 of the bundled
/// fdtd-free-field-2d's probes (a 0.6 m box with 10-cell absorbing layers on every face), and
/// of the same box with rigid faces to show what the layers remove. Tolerance: 5e-3, as for
/// fdtd-pulse-2d in its 1 m box before any reflection (which measures 1.1e-3); the rigid box
/// must be above 0.5.
#[test]
fn absorbing_layers_hold_the_free_field_past_the_walls() {
    let scene = bundled("fdtd-free-field-2d.toml");
    let reference = Reference::analytic(&scene).unwrap();
    let e = error_against(&scene, &reference);
    let mut rigid = scene.file.clone();
    rigid.fdtd.as_mut().unwrap().faces = Default::default();
    let r = error_against(&validate_variant(&rigid).unwrap(), &reference);
    println!(
        "fdtd-free-field-2d over 3 ms: relative L2 {:.4e} {:?}; the same box rigid: {:.4e}",
        e.relative_l2, e.probes, r.relative_l2
    );
    assert!(e.relative_l2 < 5e-3, "{:.4e}", e.relative_l2);
    assert!(r.relative_l2 > 0.5, "{:.4e}", r.relative_l2);
}

/// Reference: the same grid in a cube large enough that nothing comes back in the window
/// (0.64 m + 0.36 m on every side), for 2 ms: twice as long as the front takes to leave the
/// 0.64 m cube of `small_cube`. Measure: relative L2 of the probes' difference from it at
/// 2 cm, with 10-cell absorbing layers on all six faces (what the layers reflect, apart from
/// the scheme's own error), and with the faces rigid to show the measure can tell.
/// Tolerance: 1e-3 (−60 dB); the rigid cube's above 0.5.
#[test]
fn absorbing_layers_hold_the_free_field_in_3d() {
    let cube = |faces: &str, lo: f64, hi: f64| {
        parse(
            &small_cube(0.02)
                .replace("duration = 0.00055", "duration = 0.002")
                .replace("courant = 0.5\n", &format!("courant = 0.5\n{faces}\n"))
                .replace(
                    "domain = { min = [0.0, 0.0, 0.0], max = [0.64, 0.64, 0.64] }",
                    &format!("domain = {{ min = [{lo}, {lo}, {lo}], max = [{hi}, {hi}, {hi}] }}"),
                ),
        )
    };
    let open = cube(
        "faces.default = { kind = \"absorbing\", thickness = 0.2 }",
        0.0,
        0.64,
    );
    let rigid = cube("", 0.0, 0.64);
    let far = cube("", -0.36, 1.0);
    let series = |scene: &sphonic::scene::Scene| {
        let (sink, summary) = run_in_memory(scene);
        assert_eq!(summary.outcome, Outcome::Succeeded);
        Reference::from_memory(scene, &sink)
    };
    let reference = series(&far);
    let layered = error_against(&open, &reference);
    let r = error_against(&rigid, &reference);
    println!(
        "3-D cube at 2 cm over 2 ms against a cube too large to reflect: with layers {:.4e} \
         {:?}; rigid {:.4e}",
        layered.relative_l2, layered.probes, r.relative_l2
    );
    assert!(layered.relative_l2 < 1e-3, "{:.4e}", layered.relative_l2);
    assert!(r.relative_l2 > 0.5, "{:.4e}", r.relative_l2);
}

/// Reference: a rigid wall's reflection of the same pulse (0 dB) with a domain too large to
/// reflect subtracted (`analysis::absorbing::layer_reflection`). Measure: a 10-cell layer on
/// the defaults (order 3, R0 1e-6), 2-D broadband pulse, at normal incidence and at 45°.
/// Tolerance: below −40 dB and −30 dB (issue 22's bar; `sphonic study absorbing` charts
/// thickness, grading and angle).
#[test]
fn a_ten_cell_layer_reflects_below_40_db() {
    use sphonic::analysis::absorbing::{LayerCase, layer_reflection};
    for (angle, bar) in [(0.0, -40.0), (45.0, -30.0)] {
        let p = layer_reflection(&LayerCase {
            cells: 10,
            order: 3.0,
            reflection: 1e-6,
            angle,
        })
        .unwrap();
        println!(
            "10-cell layer at {angle}°: {:.2} dB (asked below {bar} dB)",
            p.reflection_db
        );
        assert!(p.reflection_db < bar, "{:.2} dB", p.reflection_db);
    }
    // The measure can tell: a layer too weak to absorb (R0 0.5) reflects about −8 dB.
    let weak = layer_reflection(&LayerCase {
        cells: 10,
        order: 3.0,
        reflection: 0.5,
        angle: 0.0,
    })
    .unwrap();
    println!("a weak layer (R0 0.5): {:.2} dB", weak.reflection_db);
    assert!(weak.reflection_db > -12.0);
}

/// Reference: the locally reacting wall's plane-wave reflection
/// R(θ) = (Z cos θ − ρ0 c0)/(Z cos θ + ρ0 c0). Measure: R from a plane pulse (8 cells wide)
/// on an impedance face (`analysis::absorbing::impedance_reflection`), Z = 2, 5 and 10 ρ0 c0
/// at 0°, 30° and 60°. Tolerance: |R − R(θ)| ≤ 0.02 (issue 22 asks 2 %).
#[test]
fn an_impedance_wall_reflects_as_the_plane_wave_coefficient() {
    use sphonic::analysis::absorbing::{ImpedanceCase, impedance_reflection};
    let mut worst: f64 = 0.0;
    for zeta in [2.0, 5.0, 10.0] {
        for angle in [0.0, 30.0, 60.0] {
            let p = impedance_reflection(&ImpedanceCase { zeta, angle }).unwrap();
            let d = p.measured - p.theory;
            println!(
                "Z = {zeta} ρ0c0 at {angle}°: R {:+.4}, plane wave {:+.4}, difference {d:+.4} \
                 ({} passes)",
                p.measured, p.theory, p.passes
            );
            worst = worst.max(d.abs());
        }
    }
    assert!(worst <= 0.02, "worst difference {worst:.4}");
}

/// Reference: the image-source decay of the same box, source and receivers, each reflection
/// at its face's plane-wave coefficient (`analysis::reverberation::image_source_decay_db`,
/// Allen & Berkley), and Eyring's and Sabine's diffuse-field formulas for comparison.
/// Measure: T30 from Schroeder's integral of the bundled fdtd-room-3d's three receivers
/// (a 2.0 × 1.6 × 1.2 m box, every wall of random-incidence absorption 0.3), their mean.
/// Tolerance: within 5 % of the image sources' mean (a box is not diffuse, so Eyring's
/// 0.115 s is a bound its late decay passes; the test prints it).
#[test]
fn a_room_with_absorbing_walls_decays_as_its_image_sources() {
    use sphonic::analysis::reverberation::reverberation;
    let scene = bundled("fdtd-room-3d.toml");
    let r = reverberation(&scene, sphonic::sim::Backend::Fdtd).unwrap();
    let theory = r.theory.clone().unwrap();
    let mean = |f: fn(&sphonic::analysis::reverberation::ReceiverDecay) -> Option<f64>| {
        r.receivers.iter().map(|x| f(x).unwrap()).sum::<f64>() / r.receivers.len() as f64
    };
    let fdtd = mean(|x| x.t30);
    let images = mean(|x| x.image_source_t30);
    for x in &r.receivers {
        println!(
            "{}: T20 {:.4} s, T30 {:.4} s, image sources {:.4} s",
            x.probe,
            x.t20.unwrap(),
            x.t30.unwrap(),
            x.image_source_t30.unwrap()
        );
    }
    println!(
        "mean T30 {fdtd:.4} s against image sources {images:.4} s ({:+.1} %), Eyring {:.4} s \
         ({:+.1} %), Sabine {:.4} s ({:+.1} %); mean absorption {:.3}",
        100.0 * (fdtd / images - 1.0),
        theory.eyring,
        100.0 * (fdtd / theory.eyring - 1.0),
        theory.sabine,
        100.0 * (fdtd / theory.sabine - 1.0),
        theory.mean_absorption
    );
    assert!((theory.mean_absorption - 0.3).abs() < 1e-9);
    assert!((fdtd / images - 1.0).abs() < 0.05);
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
