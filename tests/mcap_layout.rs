//! The run file's layout is a fixed contract (DESIGN.md "MCAP layout"). These tests run
//! scenes through the CLI and read the files back with CRC validation: topics, encodings,
//! message fields, log times, metadata, attachment, compression, summary; a diverged run's
//! file; a file cut short by a killed process.

mod common;

use common::{bundled, repo, sphonic};
use mcap::read::{MessageStream, Options, Summary};
use sphonic::analysis::report::RunFile;
use std::collections::BTreeMap;

/// `sphonic run SCENE -o OUT`; SCENE relative to the repository (or absolute).
fn run_cli(scene: &str, out: &std::path::Path) -> std::process::Output {
    sphonic()
        .arg("run")
        .arg(repo(scene))
        .arg("-o")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn run_file_holds_the_contracted_layout() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("triangle.mcap");
    let out = run_cli("scenes/lumped-triangle.toml", &path);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("succeeded"), "{stdout}");
    let buf = std::fs::read(&path).unwrap();
    let summary = Summary::read(&buf)
        .unwrap()
        .expect("the file has a summary section");

    // Topics, encodings and schemas.
    let mut topics: BTreeMap<String, (String, String)> = BTreeMap::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        topics.insert(
            ch.topic.clone(),
            (ch.message_encoding.clone(), schema.encoding.clone()),
        );
        let parsed: serde_json::Value =
            serde_json::from_slice(&schema.data).expect("schema is JSON");
        assert_eq!(parsed["type"], "object", "{}", ch.topic);
    }
    let want = [
        "/diagnostics",
        "/lines/tube",
        "/probes/first-spring",
        "/probes/middle",
    ];
    assert_eq!(topics.keys().map(String::as_str).collect::<Vec<_>>(), want);
    for (topic, (enc, schema_enc)) in &topics {
        assert_eq!(
            (enc.as_str(), schema_enc.as_str()),
            ("json", "jsonschema"),
            "{topic}"
        );
    }
    // zstd chunks, indexed.
    assert!(!summary.chunk_indexes.is_empty());
    assert!(
        summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "zstd")
    );
    assert!(
        summary
            .chunk_indexes
            .iter()
            .all(|c| !c.message_index_offsets.is_empty())
    );
    let names: Vec<&str> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, ["scene", "run"]);
    assert_eq!(summary.attachment_indexes.len(), 1);
    assert_eq!(summary.attachment_indexes[0].name, "lumped-triangle.toml");
    assert_eq!(summary.attachment_indexes[0].media_type, "application/toml");

    // Messages, CRC-checked: fields, log_time = simulated ns, samples on the fixed clock.
    let scene = bundled("lumped-triangle.toml");
    let rate = scene.file.output.sample_rate;
    let mut probe_count = 0;
    let mut k = 0u64;
    for m in MessageStream::new_with_options(&buf, Options::ValidateChunkCrcs.into()).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let t = v["t"].as_f64().unwrap();
        assert_eq!(m.log_time, (t * 1e9).round() as u64, "{}", m.channel.topic);
        if m.channel.topic == "/probes/middle" {
            assert!((t - k as f64 / rate).abs() < 1e-12, "sample {k} at t = {t}");
            k += 1;
            assert!(v["pressure"].is_f64());
            assert_eq!(v["velocity"].as_array().unwrap().len(), 1);
            assert!(v["density"].as_f64().unwrap() > 1.0);
            probe_count += 1;
        }
        if m.channel.topic == "/lines/tube" {
            let n = v["pressure"].as_array().unwrap().len();
            assert_eq!(n, 701);
            assert_eq!(v["positions"].as_array().unwrap().len(), n);
            assert_eq!(v["distance"].as_array().unwrap().len(), n);
        }
        if m.channel.topic == "/diagnostics" {
            for key in ["step", "dt", "total_energy", "mass", "max_abs_pressure"] {
                assert!(!v[key].is_null(), "/diagnostics lacks {key}: {v}");
            }
        }
    }
    let expected = (scene.duration() * rate).floor() as usize + 1;
    assert_eq!(probe_count, expected);

    // Metadata: the validated scene, and the run record.
    let file = RunFile::from_bytes(&buf).unwrap();
    assert!(!file.truncated);
    let scene_json = &file.metadata["scene"]["json"];
    let parsed: sphonic::scene::SceneFile = serde_json::from_str(scene_json).unwrap();
    assert_eq!(parsed, scene.file);
    let run = &file.metadata["run"];
    for key in [
        "sphonic_version",
        "method",
        "backend",
        "adapter",
        "outcome",
        "wall_time_s",
        "steps",
    ] {
        assert!(run.contains_key(key), "run metadata lacks {key}: {run:?}");
    }
    assert_eq!(run["outcome"], "succeeded");
    assert_eq!(run["method"], "lumped");

    // `sphonic report` reads it and names the dominant frequencies.
    let report = sphonic().arg("report").arg(&path).output().unwrap();
    let text = String::from_utf8_lossy(&report.stdout);
    assert!(report.status.success(), "{text}");
    assert!(
        text.contains("dominant frequencies") && text.contains("/probes/middle"),
        "{text}"
    );
}

#[test]
fn a_diverged_run_exits_3_and_keeps_a_readable_file() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("shock.toml");
    std::fs::write(
        &scene,
        r#"
version = 1
name = "shock"
method = "lumped"
duration = 0.01
[tube]
length = 0.5
left = { kind = "driven", motion = { kind = "constant", velocity = 250.0, start = 0.002 } }
right = { kind = "closed" }
[lumped]
masses = 500
spring = "adiabatic"
[[probes]]
name = "mid"
at = 0.25
"#,
    )
    .unwrap();
    let path = dir.path().join("shock.mcap");
    let out = sphonic()
        .arg("run")
        .arg(&scene)
        .arg("-o")
        .arg(&path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(3), "{stdout}");
    assert!(
        stdout.contains("diverged at step") && stdout.contains("spring"),
        "{stdout}"
    );
    let file = RunFile::read(&path).unwrap();
    assert!(!file.truncated);
    assert_eq!(file.metadata["run"]["outcome"], "diverged");
    assert!(
        file.metadata["run"]["outcome_detail"].contains("masses crossed"),
        "{:?}",
        file.metadata["run"]
    );
    let probe = &file.probes["mid"];
    assert!(probe.t.len() > 10, "only {} samples kept", probe.t.len());
    assert!(
        probe.pressure.iter().all(|p| p.is_finite()),
        "a non-finite value reached the file"
    );
    println!(
        "diverged run kept {} samples up to t = {:.4e} s",
        probe.t.len(),
        probe.t.last().unwrap()
    );
}

/// A process killed mid-run leaves no summary or footer; every closed chunk still reads.
#[test]
fn a_file_cut_short_reads_up_to_its_last_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tube.mcap");
    let out = run_cli("scenes/lumped-open-tube.toml", &path);
    assert!(out.status.success());
    let buf = std::fs::read(&path).unwrap();
    let whole = RunFile::from_bytes(&buf).unwrap();
    let cut = &buf[..buf.len() * 2 / 3];
    let partial = RunFile::from_bytes(cut).unwrap();
    assert!(partial.truncated);
    assert_eq!(partial.metadata["scene"]["name"], "lumped-open-tube");
    let n_whole = whole.probes["near-end"].t.len();
    let n_part = partial.probes.get("near-end").map_or(0, |p| p.t.len());
    println!("cut file kept {n_part} of {n_whole} samples");
    assert!(n_part > 0 && n_part < n_whole, "{n_part} of {n_whole}");
}

/// /field carries particle snapshots as foxglove.PointCloud: JSON with base64 `data` of
/// little-endian f32 x, y, z, pressure, vx, vy, vz per particle, stamped with the simulated
/// time, at `output.field_rate`.
#[test]
fn sph_runs_record_point_cloud_snapshots() {
    use base64::Engine;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pulse.mcap");
    let out = run_cli("scenes/sph-pulse-2d.toml", &path);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let buf = std::fs::read(&path).unwrap();
    let mut frames = 0;
    for m in MessageStream::new_with_options(&buf, Options::ValidateChunkCrcs.into()).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/field" {
            continue;
        }
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(
            (schema.name.as_str(), schema.encoding.as_str()),
            ("foxglove.PointCloud", "jsonschema")
        );
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let stamp = v["timestamp"]["sec"].as_u64().unwrap() * 1_000_000_000
            + v["timestamp"]["nsec"].as_u64().unwrap();
        assert_eq!(stamp, m.log_time);
        let stride = v["point_stride"].as_u64().unwrap() as usize;
        assert_eq!(stride, 28);
        let names: Vec<&str> = v["fields"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["x", "y", "z", "pressure", "vx", "vy", "vz"]);
        let data = base64::engine::general_purpose::STANDARD
            .decode(v["data"].as_str().unwrap())
            .unwrap();
        assert_eq!(data.len(), 40_000 * stride, "one point per fluid particle");
        let x0 = f32::from_le_bytes(data[0..4].try_into().unwrap());
        assert!((0.0..=1.0).contains(&x0), "x = {x0}");
        frames += 1;
    }
    assert_eq!(frames, 5, "field_rate 5000 Hz over 0.9 ms");
}

/// A scene with a rigid body records `/bodies/<name>` as foxglove.FrameTransform (parent
/// `sim`, child the body's name, unit quaternion) and `/bodies/<name>/wrench`
/// (sphonic.BodyWrench) at `output.body_rate`, and `sphonic report` summarises the body.
#[test]
fn bodies_are_recorded_as_frame_transforms_and_wrenches() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("plate.toml");
    std::fs::write(
        &scene,
        r#"
version = 1
method = "sph"
duration = 0.0016
[sph]
dims = 1
spacing = 0.0025
kappa = 1.0
viscosity = { alpha = 0.0, beta = 0.0 }
domain = { min = [0.0], max = [0.5] }
walls = { default = "mirror" }
piston = { face = "x-min", motion = { kind = "constant", velocity = 0.01, ramp = 0.0001 } }
[[sph.bodies]]
name = "plate"
shape = { kind = "box", min = [0.2], max = [0.22] }
density = 5000
[[probes]]
name = "p"
at = 0.1
[output]
body_rate = 10000
"#,
    )
    .unwrap();
    let path = dir.path().join("plate.mcap");
    let out = run_cli(scene.to_str().unwrap(), &path);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let buf = std::fs::read(&path).unwrap();
    let mut poses = 0;
    let mut wrenches = 0;
    for m in MessageStream::new_with_options(&buf, Options::ValidateChunkCrcs.into()).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let schema = m.channel.schema.as_ref().unwrap().name.clone();
        match m.channel.topic.as_str() {
            "/bodies/plate" => {
                assert_eq!(schema, "foxglove.FrameTransform");
                assert_eq!(v["parent_frame_id"], "sim");
                assert_eq!(v["child_frame_id"], "plate");
                let q = &v["rotation"];
                let norm: f64 = ["x", "y", "z", "w"]
                    .iter()
                    .map(|k| q[k].as_f64().unwrap().powi(2))
                    .sum();
                assert!((norm - 1.0).abs() < 1e-12, "{q}");
                let ns = v["timestamp"]["sec"].as_u64().unwrap() * 1_000_000_000
                    + v["timestamp"]["nsec"].as_u64().unwrap();
                assert_eq!(ns, m.log_time);
                poses += 1;
            }
            "/bodies/plate/wrench" => {
                assert_eq!(schema, "sphonic.BodyWrench");
                for key in [
                    "force",
                    "torque",
                    "position",
                    "velocity",
                    "angular_velocity",
                ] {
                    assert!(v[key].is_array(), "{key}: {v}");
                }
                assert_eq!(v["force"].as_array().unwrap().len(), 1, "1-D force: {v}");
                assert_eq!(m.log_time, (v["t"].as_f64().unwrap() * 1e9).round() as u64);
                wrenches += 1;
            }
            _ => {}
        }
    }
    // 10 kHz over 1.6 ms: one record per 0.1 ms from t = 0 (the step clock may skip one).
    assert!((15..=17).contains(&poses), "{poses} poses");
    assert_eq!(poses, wrenches);
    let file = RunFile::read(&path).unwrap();
    let (records, moved, speed, force) = file.bodies["plate"].figures();
    assert_eq!(records, wrenches);
    // The step reaches the plate at 0.58 ms and pushes it with 2 ρ0 c0 u0 ≈ 8.3 N/m².
    assert!(
        force > 7.0 && speed > 0.0 && moved > 0.0,
        "{force} {speed} {moved}"
    );
    let report =
        String::from_utf8_lossy(&sphonic().arg("report").arg(&path).output().unwrap().stdout)
            .to_string();
    assert!(report.contains("body plate:"), "{report}");
}
