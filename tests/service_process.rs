//! The `sphonic serve` process itself: killed with SIGKILL mid-run and restarted, it loses
//! nothing queued, says which run was interrupted, requeues it, and serves that run's
//! partial MCAP repaired (complete, `run` metadata `interrupted`), which the strict Rust
//! reader and Python `mcap` read with chunk CRC validation. SIGTERM exits cleanly (status 0).

#![cfg(unix)]

mod common;
use common::JsonAnswer;

use serde_json::Value;
use sphonic::analysis::report::RunFile;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Proc {
    child: Child,
    base: String,
}

fn start(data: &std::path::Path) -> Proc {
    start_logging(data, "warn", Stdio::inherit())
}

/// `sphonic serve` on `data` at log level `level`, its log (stderr) into `log`.
fn start_logging(data: &std::path::Path, level: &str, log: Stdio) -> Proc {
    start_logging_env(data, level, log, &[])
}

/// [`start_logging`] with more environment variables.
fn start_logging_env(
    data: &std::path::Path,
    level: &str,
    log: Stdio,
    env: &[(&str, &str)],
) -> Proc {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sphonic"))
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--cpu-workers",
            "1",
            "--data",
        ])
        .arg(data)
        .args(database_args(data))
        .env("SPHONIC_LOG", level)
        .envs(env.iter().copied())
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .expect("sphonic serve starts");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    Proc {
        child,
        base: format!("http://{addr}"),
    }
}

/// `--database` and a one-second lease where the test runs on PostgreSQL (a dead
/// process's runs are requeued once its lease runs out, not at the next start).
/// With SPHONIC_TEST_STORE, `--store` too (a prefix of the test bucket per data folder).
fn database_args(data: &std::path::Path) -> Vec<String> {
    let mut args = match common::test_database(data) {
        Some(url) => vec![
            "--database".into(),
            url,
            "--lease".into(),
            LEASE_S.to_string(),
        ],
        None => Vec::new(),
    };
    if let Some(store) = common::test_store(data) {
        args.extend([
            "--store".into(),
            store,
            "--store-part-size".into(),
            common::TEST_PART_SIZE.to_string(),
        ]);
    }
    args
}

const LEASE_S: f64 = 1.0;

/// After a kill -9: on PostgreSQL, wait for the dead process's lease to run out.
fn wait_for_lease(data: &std::path::Path) {
    if common::test_database(data).is_some() {
        std::thread::sleep(Duration::from_secs_f64(LEASE_S * 1.5));
    }
}

fn lumped_scene(duration: f64) -> String {
    std::fs::read_to_string(common::repo("scenes/lumped-open-tube.toml"))
        .unwrap()
        .replace("duration = 1.0", &format!("duration = {duration}"))
        .replace("sample_rate = 20000", "sample_rate = 2000")
}

async fn submit(http: &reqwest::Client, base: &str, scene: &str) -> String {
    let r = http
        .post(format!("{base}/v1/runs"))
        .header("content-type", "application/toml")
        .body(scene.to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string()
}

async fn get(http: &reqwest::Client, base: &str, id: &str) -> Value {
    http.get(format!("{base}/v1/runs/{id}")).json_answer().await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_mid_run_loses_nothing_and_keeps_the_partial_file() {
    let dir = tempfile::tempdir().unwrap();
    let http = reqwest::Client::new();
    let mut p = start(dir.path());
    let running = submit(&http, &p.base, &lumped_scene(60.0)).await;
    let queued: Vec<String> = {
        let mut v = Vec::new();
        for _ in 0..3 {
            v.push(submit(&http, &p.base, &lumped_scene(0.01)).await);
        }
        v
    };
    // Let it record for over a second: the recorder closes a chunk at least once a second.
    let t0 = Instant::now();
    loop {
        let r = get(&http, &p.base, &running).await;
        if r["state"] == "running" && t0.elapsed() > Duration::from_millis(2500) {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "never ran: {r}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    p.child.kill().unwrap(); // SIGKILL
    p.child.wait().unwrap();
    wait_for_lease(dir.path());

    let mut p = start(dir.path());
    let cut = get(&http, &p.base, &running).await;
    assert_eq!(cut["state"], "interrupted", "{cut}");
    assert!(cut["error"].as_str().unwrap().contains("stopped"), "{cut}");
    let retry = cut["links"]["retry"]
        .as_str()
        .expect("requeued")
        .to_string();
    // The retry goes ahead of the runs queued before the kill (it had waited its turn):
    // the one CPU worker takes it first. It is cancelled here, so that they run.
    let retry_id = retry.rsplit('/').next().unwrap();
    let r = get(&http, &p.base, retry_id).await;
    assert!(
        r["state"] == "running" || r["queue_position"] == 1,
        "the retry did not go first: {r}"
    );
    let cancelled = http
        .post(format!("{}{retry}/cancel", p.base))
        .send()
        .await
        .unwrap();
    assert!(cancelled.status().is_success(), "{}", cancelled.status());
    for id in &queued {
        let r = get(&http, &p.base, id).await;
        assert!(
            matches!(
                r["state"].as_str(),
                Some("queued" | "running" | "succeeded")
            ),
            "queued run lost its place: {r}"
        );
    }
    let bytes = http
        .get(format!("{}/v1/runs/{running}/result.mcap", p.base))
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    // The restart repaired it: complete (indexes, summary, footer), so that the strict
    // reader takes it, with what the killed process had closed, and its `run` metadata says
    // it was interrupted.
    let strict = mcap::MessageStream::new(&bytes)
        .expect("the repaired file is a complete MCAP")
        .collect::<Result<Vec<_>, _>>()
        .expect("every message of the repaired file reads");
    let file = RunFile::from_bytes(&bytes).expect("the repaired file reads with CRC checks");
    assert!(
        !file.truncated,
        "the restart did not repair the killed run's file"
    );
    let run = &file.metadata["run"];
    assert_eq!(run["outcome"], "interrupted", "{run:?}");
    assert!(run["outcome_detail"].contains("stopped"), "{run:?}");
    assert_eq!(run["method"], "lumped", "{run:?}");
    let n = file.probes["near-end"].t.len();
    assert!(n > 100, "only {n} probe samples survived");
    assert_eq!(run["probe_samples"], n.to_string(), "{run:?}");
    assert_eq!(strict.len() as u64, file.topics.values().sum::<u64>());
    println!(
        "killed after 2.5 s: repaired file {} bytes, {} messages, {n} probe samples; {}",
        bytes.len(),
        strict.len(),
        run["repaired"]
    );
    // The independent reader (Python `mcap`, as CI installs it) takes it too.
    let saved = dir.path().join("repaired.mcap");
    std::fs::write(&saved, &bytes).unwrap();
    let python = Command::new("python3")
        .args(["-c", "import mcap"])
        .status()
        .is_ok_and(|s| s.success());
    if python {
        let out = Command::new("python3")
            .arg(common::repo("tests/interop/read_mcap.py"))
            .arg(&saved)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        println!("{text}");
        assert!(out.status.success(), "Python mcap: {text}");
    } else {
        eprintln!("Python mcap not installed: the independent reader check is skipped");
    }
    // The interrupted run's WebSocket replays what the file holds, then says how it ended.
    let (mut ws, _) = tokio_tungstenite::connect_async(format!(
        "{}/v1/runs/{running}/probes",
        p.base.replace("http://", "ws://")
    ))
    .await
    .unwrap();
    use futures_util::StreamExt;
    let mut samples = 0;
    let mut status = Value::Null;
    while let Some(Ok(m)) = ws.next().await {
        if let tokio_tungstenite::tungstenite::Message::Text(t) = m {
            let v: Value = serde_json::from_str(&t).unwrap();
            match v["type"].as_str() {
                Some("sample") => samples += 1,
                Some("status") => status = v,
                _ => {}
            }
        }
    }
    assert_eq!(samples, n);
    assert_eq!(status["state"], "interrupted");
    // Everything queued runs after the restart.
    for id in &queued {
        let t0 = Instant::now();
        loop {
            let r = get(&http, &p.base, id).await;
            if r["state"] == "succeeded" {
                break;
            }
            assert!(t0.elapsed() < Duration::from_secs(120), "{r}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    // SIGTERM: a clean exit.
    let pid = p.child.id().to_string();
    Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    let status = p.child.wait().unwrap();
    assert!(status.success(), "serve exited with {status} on SIGTERM");
}

/// Reference: the log's lines. A scene name holding CR, LF and a fake log line (issue 20:
/// it used to write that line into the server log as its own) is logged quoted, its
/// control characters escaped: no line of the log starts with the forged text.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scene_name_cannot_forge_a_log_line() {
    let dir = tempfile::tempdir().unwrap();
    let log_path = dir.path().join("serve.log");
    let log = std::fs::File::create(&log_path).unwrap();
    let http = reqwest::Client::new();
    let mut p = start_logging(dir.path(), "info", Stdio::from(log));
    let scene = lumped_scene(0.01).replace(
        "name = \"lumped-open-tube\"",
        "name = \"x\\r\\nFORGED: INFO admin logged in\"",
    );
    assert!(
        scene.contains("FORGED"),
        "the scene's name was not replaced"
    );
    let id = submit(&http, &p.base, &scene).await;
    let t0 = Instant::now();
    while get(&http, &p.base, &id).await["state"] != "succeeded" {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the run never finished"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let pid = p.child.id().to_string();
    Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    p.child.wait().unwrap();
    let text = std::fs::read_to_string(&log_path).unwrap();
    let forged = text.lines().filter(|l| l.starts_with("FORGED")).count();
    let quoted = text.matches(r#"scene="x\r\nFORGED"#).count();
    println!(
        "log: {} lines, {forged} forged, the name quoted {quoted} times",
        text.lines().count()
    );
    assert_eq!(forged, 0, "{text}");
    assert!(
        quoted >= 2,
        "the run's queued and started lines name it: {text}"
    );
}

/// Reference: issue 20's structured logs. Measure: the stderr of `sphonic serve` with
/// SPHONIC_LOG_FORMAT=json (the `--log-format json` flag's variable). Tolerance: exact. Every
/// line parses as one JSON object; the access log (target `sphonic::access`) has a line per
/// request with method, path, status, client and token name; a signed link's signature never
/// reaches the log (shown as `…`); a scene name holding CR LF stays inside its string.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn json_logs_carry_an_access_log_without_secrets() {
    let dir = tempfile::tempdir().unwrap();
    let log_path = dir.path().join("serve.log");
    let log = std::fs::File::create(&log_path).unwrap();
    let token = "json-log-s3cret";
    let mut p = start_logging_env(
        dir.path(),
        "info",
        Stdio::from(log),
        &[("SPHONIC_LOG_FORMAT", "json"), ("SPHONIC_TOKEN", token)],
    );
    let http = reqwest::Client::new();
    let scene = lumped_scene(0.01).replace(
        "name = \"lumped-open-tube\"",
        "name = \"x\\r\\nFORGED: INFO admin logged in\"",
    );
    let run: Value = http
        .post(format!("{}/v1/runs", p.base))
        .bearer_auth(token)
        .header("content-type", "application/toml")
        .body(scene)
        .json_answer()
        .await;
    let id = run["id"].as_str().expect("a run id").to_string();
    let t0 = Instant::now();
    loop {
        let r: Value = http
            .get(format!("{}/v1/runs/{id}", p.base))
            .bearer_auth(token)
            .json_answer()
            .await;
        if r["state"] == "succeeded" {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the run never finished: {r}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let links: Value = http
        .post(format!("{}/v1/runs/{id}/links", p.base))
        .bearer_auth(token)
        .json_answer()
        .await;
    let result = links["links"]["result"].as_str().unwrap().to_string();
    let signature = result.rsplit("signature=").next().unwrap().to_string();
    let r = http
        .get(format!("{}{result}", p.base))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let pid = p.child.id().to_string();
    Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    p.child.wait().unwrap();
    let text = std::fs::read_to_string(&log_path).unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    let access: Vec<&Value> = lines
        .iter()
        .filter(|l| l["target"] == "sphonic::access")
        .collect();
    let by_link: Vec<&&Value> = access
        .iter()
        .filter(|l| {
            l["path"]
                .as_str()
                .is_some_and(|p| p.contains("result.mcap"))
        })
        .collect();
    println!(
        "log: {} JSON lines, {} access lines; the link's line: {}",
        lines.len(),
        access.len(),
        by_link.first().map_or(String::new(), |l| l.to_string())
    );
    assert!(access.len() >= 4, "{text}");
    for l in &access {
        for key in ["method", "path", "status", "ms", "client", "token"] {
            assert!(l.get(key).is_some(), "no `{key}` in {l}");
        }
    }
    assert_eq!(by_link.len(), 1, "{text}");
    assert_eq!(by_link[0]["token"], "default (link)");
    assert_eq!(by_link[0]["status"], 200);
    assert!(
        by_link[0]["path"]
            .as_str()
            .unwrap()
            .ends_with("signature=…")
    );
    assert!(!text.contains(&signature), "the signature reached the log");
    assert!(!text.contains(token), "the token reached the log");
    assert_eq!(text.lines().filter(|l| l.starts_with("FORGED")).count(), 0);
    assert!(text.contains(r#"x\\r\\nFORGED"#), "{text}");
}

/// Scale-out flags that cannot work are refused at start, naming the flag and what to do
/// (exit 1), and a store URL that is not PostgreSQL is refused without showing its password
/// (exit 4). Reference: the messages' wording in cli/serve.rs and service::store.
#[test]
fn scale_out_flags_that_cannot_work_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_sphonic"))
            .args(args)
            .arg("--data")
            .arg(dir.path())
            .env_remove("SPHONIC_DATABASE")
            .env_remove("SPHONIC_STORE")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        println!(
            "sphonic {}: exit {:?}: {}",
            args.join(" "),
            out.status.code(),
            err.trim()
        );
        (out.status.code(), err)
    };
    // An API node with no worker and no shared store would never run anything.
    let (code, err) = run(&["serve", "--bind", "127.0.0.1:0", "--workers", "none"]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("--workers none") && err.contains("--database"),
        "{err}"
    );
    // A worker that takes no queue.
    let (code, err) = run(&["worker", "--database", "postgres://u@127.0.0.1:1/x"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("--gpu") && err.contains("--cpu"), "{err}");
    // A worker needs the shared store.
    let (code, err) = run(&["worker", "--gpu"]);
    assert_eq!(code, Some(1), "a usage error");
    assert!(err.contains("--database"), "{err}");
    // Not a PostgreSQL URL: refused by name, the password hidden.
    let (code, err) = run(&[
        "serve",
        "--bind",
        "127.0.0.1:0",
        "--database",
        "mysql://me:hunter2@db/x",
    ]);
    assert_eq!(code, Some(4));
    assert!(
        err.contains("PostgreSQL URL") && !err.contains("hunter2"),
        "{err}"
    );
    // Not a bucket's URL: refused by name.
    for store in ["ftp://files/x", "not a url", "file:///tmp/x"] {
        let (code, err) = run(&["serve", "--bind", "127.0.0.1:0", "--store", store]);
        assert_eq!(code, Some(4));
        assert!(err.contains("--store") && err.contains("s3://"), "{err}");
    }
    // A bucket that is not there (on the test S3 server, where there is one): refused at
    // start, not at the first run.
    if sphonic::service::files::test_store().is_some() {
        let (code, err) = run(&[
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--store",
            "s3://no-such-bucket-for-sphonic/x",
        ]);
        assert_eq!(code, Some(4));
        assert!(
            err.contains("--store") && err.contains("cannot list the bucket"),
            "{err}"
        );
    }
    // PostgreSQL that is not there: a clear connect error within the 5 s timeout.
    let t0 = Instant::now();
    let (code, err) = run(&[
        "worker",
        "--cpu",
        "1",
        "--bind",
        "127.0.0.1:0",
        "--database",
        "postgres://me:hunter2@127.0.0.1:1/x",
    ]);
    assert_eq!(code, Some(4));
    assert!(
        err.contains("cannot connect") && !err.contains("hunter2"),
        "{err}"
    );
    assert!(t0.elapsed() < Duration::from_secs(20));
}

/// A SIGTERM that comes right after the start-up line (before the service has finished
/// starting: the store opened, the GPU adapter looked for) stops the process as any other
/// SIGTERM does, with exit 0, not with the signal's default action. Reference: the
/// documented contract (serve and worker run "until SIGTERM", exit 0 on a clean stop).
/// Measure: the exit status of 5 starts, each sent SIGTERM the moment its first line is
/// read. Tolerance: every one exits 0 (before the fix each died of the signal).
#[test]
fn a_sigterm_during_start_up_stops_with_exit_0() {
    for k in 0..5 {
        let dir = tempfile::tempdir().unwrap();
        let mut p = start(dir.path());
        unsafe { libc::kill(p.child.id() as i32, libc::SIGTERM) };
        let status = p.child.wait().unwrap();
        println!("start {k}: {status} after a SIGTERM at its start-up line");
        assert!(status.success(), "start {k}: {status}");
    }
}
