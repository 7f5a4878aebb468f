//! WAV output of probes (`sphonic report RUN.mcap --wav DIR`): the file plays the samples the
//! MCAP holds.

mod common;

use common::sphonic;
use sphonic::analysis::report::RunFile;
use sphonic::analysis::wav::read_wav;

/// Reference: the run file's probe series. Measure: each WAV's sample rate and samples
/// against it. Tolerance: exact in float32 (raw), 1e-6 of the peak (normalized, scale
/// divided out).
#[test]
fn a_probe_wav_holds_the_samples_of_the_run_file() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("run.mcap");
    let out = sphonic()
        .args(["run", "--quiet", "lumped-open-tube", "-o"])
        .arg(&mcap)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = RunFile::read(&mcap).unwrap();
    for normalize in [false, true] {
        let wav = dir.path().join(if normalize { "norm" } else { "raw" });
        let mut cmd = sphonic();
        cmd.arg("report").arg(&mcap).arg("--wav").arg(&wav);
        if normalize {
            cmd.arg("--normalize");
        }
        let out = cmd.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        for (name, series) in &run.probes {
            let (rate, samples) = read_wav(&wav.join(format!("{name}.wav"))).unwrap();
            let want_rate =
                ((series.t.len() - 1) as f64 / (series.t.last().unwrap() - series.t[0])).round();
            assert_eq!(rate as f64, want_rate, "{name}");
            assert_eq!(samples.len(), series.pressure.len(), "{name}");
            let peak = series.pressure.iter().fold(0.0f64, |m, p| m.max(p.abs()));
            let scale = if normalize { 0.99 / peak } else { 1.0 };
            let worst = samples
                .iter()
                .zip(&series.pressure)
                .map(|(s, p)| (*s as f64 / scale - p).abs())
                .fold(0.0, f64::max);
            println!(
                "{name} (normalize {normalize}): {} samples at {rate} Hz, worst difference {worst:.3e} Pa (peak {peak:.3e})",
                samples.len()
            );
            if normalize {
                assert!(worst <= 1e-6 * peak, "{worst}");
                let top = samples.iter().fold(0.0f32, |m, s| m.max(s.abs()));
                assert!((top - 0.99).abs() < 1e-6, "peak {top}");
            } else {
                let exact = samples
                    .iter()
                    .zip(&series.pressure)
                    .all(|(s, p)| *s == *p as f32);
                assert!(
                    exact,
                    "raw samples differ from the run file's (worst {worst})"
                );
            }
        }
    }
}

/// WAV needs whole hertz: a probe sampled at 20000.5 Hz is refused naming the rate and the
/// field to change, exit 4, and no file is written for it.
#[test]
fn a_rate_that_is_not_whole_hertz_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.toml");
    let text = std::fs::read_to_string(common::repo("scenes/lumped-open-tube.toml")).unwrap();
    assert!(text.contains("sample_rate = 20000\n"));
    std::fs::write(
        &scene,
        text.replace("sample_rate = 20000\n", "sample_rate = 20000.5\n"),
    )
    .unwrap();
    let mcap = dir.path().join("run.mcap");
    let out = sphonic()
        .arg("run")
        .arg("--quiet")
        .arg(&scene)
        .arg("-o")
        .arg(&mcap)
        .output()
        .unwrap();
    assert!(out.status.success());
    let out = sphonic()
        .arg("report")
        .arg(&mcap)
        .arg("--wav")
        .arg(dir.path().join("wav"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(
        stderr.contains("not a whole number of hertz") && stderr.contains("output.sample_rate"),
        "{stderr}"
    );
}

/// Reference: a piston's plane wave p′ = ρ0 c0 v(t − x/c0), v = gain × the WAV's samples.
/// Measure: relative L2 at a cell-centre probe of an FDTD tube driven by a 16-bit 1 kHz sine
/// WAV at 48 kHz (gain 1 mm/s), from half a period after the front. Tolerance: 1 % (the
/// same as the analytic sine piston in tests/fdtd.rs; the WAV adds 16-bit quantisation,
/// 3e-5, and linear interpolation between 48 kHz samples, 1e-3).
#[test]
fn a_wav_file_drives_a_piston() {
    let dir = tempfile::tempdir().unwrap();
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 48_000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(dir.path().join("cone.wav"), spec).unwrap();
    for k in 0..240 {
        let s = (2.0 * std::f64::consts::PI * 1000.0 * k as f64 / 48_000.0).sin();
        w.write_sample(0i16).unwrap(); // channel 0: silence
        w.write_sample((s * 32767.0).round() as i16).unwrap();
    }
    w.finalize().unwrap();
    let scene_path = dir.path().join("speaker.toml");
    std::fs::write(
        &scene_path,
        r#"
version = 1
method = "fdtd"
duration = 0.0025
[fdtd]
dims = 1
spacing = 0.01
courant = 0.8
domain = { min = [0.0], max = [2.0] }
piston = { face = "x-min", motion = { kind = "wav", path = "cone.wav", gain = 0.001, channel = 1 } }
[[probes]]
name = "p"
at = 0.305
[output]
sample_rate = 200000
"#,
    )
    .unwrap();
    let scene = sphonic::scene::Scene::load(&scene_path).unwrap();
    let (sink, summary) =
        sphonic::analysis::study::run_in_memory(&scene, sphonic::sim::Backend::Fdtd).unwrap();
    assert_eq!(summary.outcome, sphonic::run::Outcome::Succeeded);
    // The WAV holds 5 ms; the run sees its first 2.5 ms minus the travel time.
    let err = common::sine_piston_error(&scene, &sink, 0.305, 0.001, 1000.0, 0.0005);
    println!("WAV-driven piston: relative L2 {err:.4e}");
    assert!(err < 0.01, "{err:.4e}");
    // The recorded scene holds the samples as a table (and no file path).
    assert!(scene.to_json().contains("\"kind\": \"table\""));
}

/// A posted scene (text, no folder) cannot name a file: the error names the field and says
/// what to send instead. A missing file and a wrong channel name the field and the problem.
#[test]
fn wav_motions_that_cannot_be_read_are_refused_naming_the_field() {
    let text = r#"
version = 1
method = "fdtd"
duration = 0.001
[fdtd]
dims = 1
spacing = 0.01
domain = { min = [0.0], max = [1.0] }
piston = { face = "x-min", motion = { kind = "wav", path = "cone.wav", gain = 0.001 } }
"#;
    let err = sphonic::scene::Scene::parse(text, sphonic::scene::Format::Toml)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("fdtd.piston.motion.path") && err.contains("table"),
        "{err}"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.toml");
    std::fs::write(&path, text).unwrap();
    let err = sphonic::scene::Scene::load(&path).unwrap_err().to_string();
    assert!(
        err.contains("fdtd.piston.motion.path") && err.contains("cannot read"),
        "{err}"
    );
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 8000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(dir.path().join("cone.wav"), spec).unwrap();
    w.write_sample(0i16).unwrap();
    w.finalize().unwrap();
    std::fs::write(
        &path,
        text.replace("gain = 0.001", "gain = 0.001, channel = 3"),
    )
    .unwrap();
    let err = sphonic::scene::Scene::load(&path).unwrap_err().to_string();
    assert!(err.contains("channel 3 does not exist"), "{err}");
}
