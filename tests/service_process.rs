//! The `sphonic serve` process itself: killed with SIGKILL mid-run and restarted, it loses
//! nothing queued, says which run was interrupted, requeues it, and serves that run's
//! partial MCAP, which reads with chunk CRC validation. SIGTERM exits cleanly (status 0).

#![cfg(unix)]

mod common;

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
        .env("SPHONIC_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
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
    http.get(format!("{base}/v1/runs/{id}"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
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

    let mut p = start(dir.path());
    let cut = get(&http, &p.base, &running).await;
    assert_eq!(cut["state"], "interrupted", "{cut}");
    assert!(cut["error"].as_str().unwrap().contains("stopped"), "{cut}");
    let retry = cut["links"]["retry"]
        .as_str()
        .expect("requeued")
        .to_string();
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
    let file = RunFile::from_bytes(&bytes).expect("the partial file reads with CRC checks");
    assert!(file.truncated, "a killed run's file has no summary");
    let n = file.probes["near-end"].t.len();
    assert!(n > 100, "only {n} probe samples survived");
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
    let _ = http
        .post(format!("{}{retry}/cancel", p.base))
        .send()
        .await
        .unwrap();
    // SIGTERM: a clean exit.
    let pid = p.child.id().to_string();
    Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    let status = p.child.wait().unwrap();
    assert!(status.success(), "serve exited with {status} on SIGTERM");
}
