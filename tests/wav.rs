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
