//! `sphonic study`: the commands write what they say (CSV, JSON, SVG and PNG charts), their
//! measured figures are the physics' (FDTD's order, SPH's cost linear in N), and bad input
//! is refused naming what is wrong.

mod common;

use common::sphonic;
use serde_json::Value;

fn png_size(path: &std::path::Path) -> (u32, u32) {
    let png = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&png[1..4], b"PNG", "{}", path.display());
    (
        u32::from_be_bytes(png[16..20].try_into().unwrap()),
        u32::from_be_bytes(png[20..24].try_into().unwrap()),
    )
}

/// Reference: FDTD is second order (tests/fdtd.rs measures it on a smaller cube). Measure:
/// the order the study fits to fdtd-pulse-3d at 2 and 1 cm against the analytic pulse.
/// Tolerance: 1.6 ..= 2.2 (at 4 and 8 cells per pulse width the error is not yet in its
/// asymptotic range; 1.83 measured here).
#[test]
fn work_precision_writes_its_table_json_and_charts() {
    let dir = tempfile::tempdir().unwrap();
    let out = sphonic()
        .args([
            "study",
            "work-precision",
            "fdtd-pulse-3d",
            "--resolutions",
            "0.02,0.01",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    println!("{stdout}\n{stderr}");
    let csv = std::fs::read_to_string(dir.path().join("work-precision.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.starts_with("method,backend,dims,spacing_m"));
    let json: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("work-precision.json")).unwrap(),
    )
    .unwrap();
    let order = json["fits"][0]["order"].as_f64().expect("an order");
    println!("fitted order {order:.3}");
    assert!((1.6..=2.2).contains(&order), "order {order}");
    assert_eq!(json["reference"], "analytic free-field solution");
    for stem in ["work-precision", "convergence", "cost-per-step"] {
        assert_eq!(
            png_size(&dir.path().join(format!("{stem}.png"))),
            (1000, 700)
        );
        let svg = std::fs::read_to_string(dir.path().join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("fdtd"), "{stem}.svg names its series");
    }
}

/// Reference: the FDTD reference of an SPH scene is its FDTD twin on a finer grid. Measure:
/// the SPH 2-D pulse at 4 and 2 cm on sph-cpu against a 5 mm FDTD twin; each run's error
/// is finite and the finer one smaller.
#[test]
fn an_sph_scene_is_measured_against_its_fdtd_twin() {
    let dir = tempfile::tempdir().unwrap();
    let out = sphonic()
        .args([
            "study",
            "work-precision",
            "sph-pulse-2d",
            "--resolutions",
            "0.04,0.02",
        ])
        .args([
            "--backend",
            "sph-cpu",
            "--reference",
            "fdtd",
            "--reference-spacing",
            "0.005",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let json: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("work-precision.json")).unwrap(),
    )
    .unwrap();
    assert!(
        json["reference"]
            .as_str()
            .unwrap()
            .starts_with("FDTD twin at 0.005 m")
    );
    let errors: Vec<f64> = json["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["error"].as_f64().expect("an error"))
        .collect();
    println!("{stderr}\nerrors {errors:?}");
    assert!(errors[1] < errors[0], "{errors:?}");
}

#[test]
fn bad_study_input_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    for (args, fragment) in [
        (
            vec!["work-precision", "fdtd-pulse-3d", "--resolutions", "0.03"],
            "fdtd.spacing",
        ),
        (
            vec!["work-precision", "fdtd-pulse-3d", "--resolutions", "-1"],
            "--resolutions",
        ),
        (
            vec![
                "work-precision",
                "lumped-open-tube",
                "--resolutions",
                "0.01",
            ],
            "SPH and FDTD scenes",
        ),
        (
            vec!["smoothing", "fdtd-pulse-3d", "--kappa", "1:2:0.5"],
            "SPH scene",
        ),
        (
            vec!["smoothing", "sph-pulse-2d", "--kappa", "2:1:0.5"],
            "--kappa",
        ),
    ] {
        let out = sphonic()
            .arg("study")
            .args(&args)
            .arg("--out")
            .arg(dir.path())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(fragment), "{args:?}: {stderr}");
    }
}

fn stability(args: &[&str]) -> (Value, String) {
    let dir = tempfile::tempdir().unwrap();
    let out = sphonic()
        .args(["study", "stability"])
        .args(args)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{args:?}: {stderr}");
    println!("{stderr}");
    assert_eq!(png_size(&dir.path().join("stability.png")), (1000, 700));
    let csv = std::fs::read_to_string(dir.path().join("stability.csv")).unwrap();
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("stability.json")).unwrap())
            .unwrap();
    assert_eq!(
        csv.lines().count(),
        json["cells"].as_array().unwrap().len() + 1
    );
    (json, stderr)
}

fn classes(json: &Value) -> Vec<(String, String)> {
    json["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["class"].as_str().unwrap().to_string(),
                c["detail"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// The thesis' failures, each where the map must show it. Reference: the FDTD twin of each
/// variant (SPH) or none (lumped). Threshold: relative L2 0.1.
/// - a CFL number too large (sph-piston-1d at C = 1, the thesis' predictor leapfrog):
///   diverged, the cause naming the step; the staggered integrator holds it;
/// - repulsive-force (Lennard-Jones) walls on the predictor: inaccurate, while dynamic,
///   mirror and Adami walls stay below the threshold;
/// - masses crossing in the nonlinear lumped model at high amplitude: diverged, "masses
///   crossed", while the thesis' 20 m/s runs to the end.
#[test]
fn the_stability_map_reproduces_the_thesis_failures() {
    // The thesis' leapfrog (the scenes' default for gases is the staggered one since issue
    // 17, which holds the piston at C = 1 too: L2 7.5e-3 against the FDTD twin).
    let (json, _) = stability(&[
        "sph-piston-1d",
        "--vary",
        "sph.cfl=0.3,1.0",
        "--vary",
        "sph.integrator=predictor,staggered",
    ]);
    let c = classes(&json);
    assert_eq!(c[0].0, "stable", "{c:?}");
    assert_eq!(c[1].0, "diverged", "{c:?}");
    assert!(c[1].1.contains("c0 Δt / h = 1.000"), "{}", c[1].1);
    assert_eq!(c[2].0, "stable", "staggered at C = 0.3: {c:?}");
    assert_eq!(c[3].0, "stable", "staggered at C = 1: {c:?}");

    let (json, _) = stability(&[
        "sph-piston-1d",
        "--vary",
        "sph.walls.default=dynamic,mirror,lennard-jones,adami",
        "--vary",
        "sph.integrator=predictor",
    ]);
    let c = classes(&json);
    let got: Vec<&str> = c.iter().map(|x| x.0.as_str()).collect();
    assert_eq!(got, ["stable", "stable", "inaccurate", "stable"], "{c:?}");

    let (json, _) = stability(&[
        "lumped-sine-nonlinear",
        "--vary",
        "tube.right.motion.amplitude=20,160",
    ]);
    let c = classes(&json);
    assert_eq!(c[0].0, "stable", "{c:?}");
    assert_eq!(c[1].0, "diverged", "{c:?}");
    assert!(c[1].1.contains("masses crossed"), "{}", c[1].1);
    assert_eq!(json["reference"], "none (cells are stable or diverged)");
}

/// Plain mirror walls lose pressure at the duct's edges and corners (thesis Fig. 6.16);
/// mirror-corner images restore it. Reference: the FDTD twin at half the spacing.
/// Measure: relative L2 of both probes. Expected: mirror inaccurate (0.67 measured),
/// mirror-corner stable (0.021).
#[test]
fn plain_mirror_walls_are_inaccurate_in_a_duct_and_corner_images_fix_them() {
    let (json, _) = stability(&[
        "sph-tube-3d-mirror",
        "--vary",
        "sph.walls.default=mirror,mirror-corner",
    ]);
    let c = classes(&json);
    assert_eq!(c[0].0, "inaccurate", "{c:?}");
    assert_eq!(c[1].0, "stable", "{c:?}");
}

/// The naive float32 gas (absolute positions, density and pressure) fails at 1 Pa, where the
/// perturbation form holds. Needs a GPU adapter (lavapipe in CI).
#[test]
fn naive_float32_is_inaccurate_where_perturbation_variables_hold() {
    if let Err(e) = sphonic::sim::sph::gpu::device::acquire(true) {
        if std::env::var_os("SPHONIC_REQUIRE_GPU").is_some() {
            panic!("SPHONIC_REQUIRE_GPU is set but there is no GPU adapter: {e}");
        }
        eprintln!("skipped: no GPU adapter ({e})");
        return;
    }
    let vary = ["--vary", "sph.piston.motion.velocity=0.0024"];
    let (naive, _) = stability(&[
        "sph-piston-1d",
        vary[0],
        vary[1],
        "--precision",
        "f32-naive",
    ]);
    let (good, _) = stability(&["sph-piston-1d", vary[0], vary[1], "--precision", "f32"]);
    assert_eq!(classes(&naive)[0].0, "inaccurate", "{naive}");
    assert_eq!(classes(&good)[0].0, "stable", "{good}");
}

#[test]
fn bad_stability_input_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    for (args, fragment) in [
        (vec!["sph-piston-1d", "--vary", "sph.cfl"], "PATH=v1,v2"),
        (
            vec!["sph-piston-1d", "--vary", "fdtd.courant=0.5"],
            "no \"fdtd\"",
        ),
        (
            vec![
                "sph-piston-1d",
                "--vary",
                "a=1",
                "--vary",
                "b=2",
                "--vary",
                "c=3",
            ],
            "one or two",
        ),
        (
            vec![
                "lumped-open-tube",
                "--vary",
                "lumped.courant=0.5",
                "--precision",
                "f32",
            ],
            "f64",
        ),
        (
            vec!["sph-piston-1d", "--vary", "sph.cfl=0.3", "--threshold", "0"],
            "--threshold",
        ),
    ] {
        let out = sphonic()
            .args(["study", "stability"])
            .args(&args)
            .arg("--out")
            .arg(dir.path())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        // An invalid variant is a failed cell, not a refusal; these are refusals.
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(fragment), "{args:?}: {stderr}");
    }
}

/// The stability matrix (issue 17; `sphonic study matrix`, docs/studies.md) on a subset
/// that fits CI: 1-D, mirror and Adami walls, linear level, the constant piston over 20
/// transits, the 5 kHz sine over 50 periods and the closed-tube pulse over 20 transits.
/// References and tolerances are each cell's (src/analysis/matrix.rs): plateaus within
/// 1 % of n ρ0c0u0 and the top within 2 %; L2 at λ/2 against ρ0c0u(t − x/c0) within 0.1,
/// loss within 0.5 dB per 10 wavelengths, grid noise within 1 %; acoustic energy within
/// 1 %. The thesis' leapfrog (none) must fail every cell (measured: the piston diverges at
/// 26 and 28 ms, the sine's L2 is 6.9 and 3.4, the pulse's energy ×16), the staggered
/// integrator pass every one (worst: plateau 0.73 %, L2 0.049, energy 0.32 %).
#[test]
fn the_stability_matrix_fails_the_thesis_leapfrog_and_passes_the_staggered_one() {
    let dir = tempfile::tempdir().unwrap();
    let out = sphonic()
        .args([
            "study",
            "matrix",
            "--dims",
            "1",
            "--walls",
            "mirror,adami",
            "--excitations",
            "constant,sine-5k,pulse",
            "--levels",
            "linear",
            "--variants",
            "none,staggered",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    println!("{stderr}");
    assert_eq!(
        png_size(&dir.path().join("matrix-1d-linear.png")),
        (1000, 700)
    );
    let csv = std::fs::read_to_string(dir.path().join("matrix.csv")).unwrap();
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("matrix.json")).unwrap())
            .unwrap();
    let cells = json.as_array().unwrap();
    assert_eq!(cells.len(), 12);
    assert_eq!(csv.lines().count(), 13);
    for c in cells {
        let (variant, class) = (c["variant"].as_str().unwrap(), c["class"].as_str().unwrap());
        let what = format!(
            "{} {} {variant}: {class}: {}",
            c["walls"], c["excitation"], c["detail"]
        );
        match variant {
            "none" => assert_ne!(class, "stable", "{what}"),
            _ => assert_eq!(class, "stable", "{what}"),
        }
        if variant == "none" && c["excitation"] == "constant" {
            assert_eq!(class, "diverged", "{what}");
        }
    }
    // Names are checked before anything runs.
    for (flag, value) in [
        ("--walls", "glass"),
        ("--excitations", "sine-2k"),
        ("--levels", "deafening"),
        ("--variants", "magic"),
        ("--periods", "60"),
    ] {
        let out = sphonic()
            .args(["study", "matrix", flag, value])
            .arg("--out")
            .arg(dir.path())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flag} {value}: {stderr}");
        assert!(stderr.contains(flag), "{flag} {value}: {stderr}");
    }
}

/// Reference: the analytic 3-D pulse. Measure: `choose` on a 0.64 m FDTD cube for a 2 %
/// target predicts a spacing from runs at 2 and 1 cm; the chosen scene, run, meets it.
#[test]
fn an_accuracy_target_picks_a_spacing_that_meets_it() {
    use sphonic::analysis::choose::choose;
    use sphonic::analysis::study::{Reference, probe_error, run_in_memory, validate_variant};
    let text = std::fs::read_to_string(common::repo("scenes/fdtd-pulse-3d.toml")).unwrap();
    let scene = common::parse(&text.replace("spacing = 0.01", "spacing = 0.02"));
    let choice = choose(&scene.file, 0.02, |l| println!("{l}")).unwrap();
    for r in &choice.reasons {
        println!("{r}");
    }
    let chosen = validate_variant(choice.scene.as_ref().expect("a choice")).unwrap();
    let spacing = chosen.fdtd.as_ref().unwrap().spacing;
    let (sink, _) = run_in_memory(&chosen, sphonic::sim::Backend::Fdtd).unwrap();
    let e = probe_error(
        &chosen.file.probes,
        &sink.frames,
        &Reference::analytic(&chosen).unwrap(),
    )
    .unwrap();
    println!(
        "chosen spacing {spacing} m: measured error {:.3e}",
        e.relative_l2
    );
    assert!(e.relative_l2 <= 0.02, "{:.3e}", e.relative_l2);
    assert!(spacing > 0.005, "not finer than it needs: {spacing}");
}

/// A 2-D duct driven by a piston at 0.01 m/s with free-slip walls is linear and a plane
/// wave: the cheapest model meeting 2 % is FDTD in 1-D, and `check` says so and why.
#[test]
fn a_linear_duct_is_modelled_in_1d_fdtd() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("duct.toml");
    std::fs::write(
        &scene,
        r#"
version = 1
name = "duct-2d"
method = "sph"
duration = 0.0006
[sph]
dims = 2
spacing = 0.005
domain = { min = [0.0, 0.0], max = [0.3, 0.04] }
walls = { default = "mirror-corner" }
piston = { face = "x-min", motion = { kind = "constant", velocity = 0.01, ramp = 0.0002 } }
[[probes]]
name = "centre"
at = [0.1, 0.02]
[accuracy]
relative_error = 0.02
[output]
sample_rate = 100000
"#,
    )
    .unwrap();
    let chosen = dir.path().join("chosen.toml");
    let out = sphonic()
        .arg("check")
        .arg(&scene)
        .arg("--write-scene")
        .arg(&chosen)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{stdout}");
    assert!(stdout.contains("chosen: fdtd (1-D"), "{stdout}");
    assert!(stdout.contains("linear acoustics"), "{stdout}");
    let written = sphonic::scene::Scene::load(&chosen).unwrap();
    assert_eq!(written.method(), sphonic::scene::Method::Fdtd);
    assert_eq!(written.fdtd.as_ref().unwrap().dims, 1);
}

/// Reference: the thesis' Fig. 6.10 (1-D, cubic spline): the wave speed is most accurate at
/// integer κ = h/s and least between. Measure: the wave speed error of sph-pulse-1d's far
/// probe (delay against d'Alembert) at κ = 1, 1.3, 1.6, 2. Expected: |error| at 1 and 2
/// below 0.2 %, at 1.3 and 1.6 above 1 % (measured −0.02, +2.2, −2.4, −0.10 %).
#[test]
fn the_wave_speed_is_best_at_integer_kappa() {
    use sphonic::analysis::study::smoothing;
    let scene = common::bundled("sph-pulse-1d.toml");
    let points = smoothing(
        &scene.file,
        &[1.0, 1.3, 1.6, 2.0],
        sphonic::sim::Backend::SphCpu,
        |_| {},
    )
    .unwrap();
    let e: Vec<f64> = points
        .iter()
        .map(|p| p.wave_speed_error.expect("measured"))
        .collect();
    println!("wave speed errors at kappa 1, 1.3, 1.6, 2: {e:?}");
    assert!(e[0].abs() < 2e-3 && e[3].abs() < 2e-3, "{e:?}");
    assert!(e[1].abs() > 1e-2 && e[2].abs() > 1e-2, "{e:?}");
}
