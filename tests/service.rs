//! The service against real sockets: a server on an ephemeral port (in this process, with
//! its own shutdown), HTTP through reqwest, probe streams through tokio-tungstenite.
//!
//! References: the MCAP file the same run recorded (streams must equal it sample for
//! sample), the run's own sequence numbers (no gap, no duplicate), and the contract in
//! api/openapi.yaml (router and document agree; every error is problem+json, never a 5xx).

mod common;
use common::JsonAnswer;

use futures_util::StreamExt;
use serde_json::Value;
use sphonic::analysis::report::RunFile;
use sphonic::service::{Config, serve};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

struct Server {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
    http: reqwest::Client,
    token: Option<String>,
}

impl Server {
    async fn start(dir: &std::path::Path, configure: impl FnOnce(&mut Config)) -> Server {
        let mut config = Config::new(dir);
        config.cpu_workers = 1;
        config.database = common::test_database(dir);
        config.store = common::test_store(dir);
        config.store_part_size = common::TEST_PART_SIZE;
        configure(&mut config);
        let token = config.tokens.first().map(|t| t.secret.clone());
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(serve(listener, config, async {
            let _ = rx.await;
        }));
        Server {
            addr,
            stop: Some(tx),
            task,
            http: reqwest::Client::new(),
            token,
        }
    }

    fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }

    fn req(&self, method: reqwest::Method, path: &str) -> reqwest::RequestBuilder {
        let r = self.http.request(method, self.url(path));
        match &self.token {
            Some(t) => r.bearer_auth(t),
            None => r,
        }
    }

    async fn submit(&self, scene: &str) -> Value {
        self.submit_as(scene, "application/toml").await
    }

    /// Submits a scene sent as `content_type` (202 asserted); returns the run.
    async fn submit_as(&self, scene: &str, content_type: &str) -> Value {
        let r = self
            .req(reqwest::Method::POST, "/v1/runs")
            .header("content-type", content_type)
            .body(scene.to_string())
            .send()
            .await
            .unwrap();
        let status = r.status();
        let body: Value = r.json().await.unwrap();
        assert_eq!(status, 202, "submit: {body}");
        body
    }

    /// Submits a scene (202 asserted) and returns the run's id.
    async fn submit_id(&self, scene: &str) -> String {
        self.submit(scene).await["id"]
            .as_str()
            .expect("the run's id")
            .to_string()
    }

    async fn run(&self, id: &str) -> Value {
        self.req(reqwest::Method::GET, &format!("/v1/runs/{id}"))
            .json_answer()
            .await
    }

    /// Polls a run until `done` holds, failing after `limit`.
    async fn wait_for(&self, id: &str, limit: Duration, done: impl Fn(&Value) -> bool) -> Value {
        let t0 = Instant::now();
        loop {
            let r = self.run(id).await;
            if done(&r) {
                return r;
            }
            assert!(t0.elapsed() < limit, "run {id} did not get there: {r}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    async fn download(&self, id: &str) -> Vec<u8> {
        let r = self
            .req(reqwest::Method::GET, &format!("/v1/runs/{id}/result.mcap"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        r.bytes().await.unwrap().to_vec()
    }

    async fn ws(
        &self,
        id: &str,
        query: &str,
    ) -> tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>
    {
        let url = format!("ws://{}/v1/runs/{id}/probes{query}", self.addr);
        let mut request = url.into_client_request().unwrap();
        if let Some(t) = &self.token {
            request
                .headers_mut()
                .insert("authorization", format!("Bearer {t}").parse().unwrap());
        }
        tokio_tungstenite::connect_async(request).await.unwrap().0
    }

    async fn stop(mut self) {
        let _ = self.stop.take().unwrap().send(());
        self.task.await.unwrap().unwrap();
    }
}

fn finished(r: &Value) -> bool {
    !matches!(r["state"].as_str(), Some("queued" | "running"))
}

fn running_with_steps(r: &Value) -> bool {
    r["state"] == "running" && r["progress"]["steps"].as_u64().unwrap_or(0) > 0
}

/// The open-tube lumped scene over `duration` simulated seconds, sampled at `rate` Hz.
fn lumped_scene(duration: f64, rate: u32) -> String {
    let text = std::fs::read_to_string(common::repo("scenes/lumped-open-tube.toml")).unwrap();
    text.replace("duration = 1.0", &format!("duration = {duration}"))
        .replace("sample_rate = 20000", &format!("sample_rate = {rate}"))
}

/// What a probe stream delivered.
#[derive(Default)]
struct Received {
    samples: Vec<Value>,
    status: Option<Value>,
    close_code: Option<u16>,
    lagged: u64,
}

async fn read_stream<S>(ws: &mut S, stop_after: Option<usize>) -> Received
where
    S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    let mut got = Received::default();
    while let Some(m) = tokio::time::timeout(Duration::from_secs(60), ws.next())
        .await
        .expect("stream silent for 60 s")
    {
        match m.expect("websocket error") {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                match v["type"].as_str() {
                    Some("sample") => got.samples.push(v),
                    Some("status") => got.status = Some(v),
                    Some("lagged") => got.lagged += 1,
                    _ => {}
                }
                if stop_after.is_some_and(|n| got.samples.len() >= n) {
                    return got;
                }
            }
            Message::Close(frame) => {
                got.close_code = frame.map(|f| u16::from(f.code));
                break;
            }
            _ => {}
        }
    }
    got
}

/// `/probes/<name>` messages of a run file, parsed, per probe.
fn recorded_probes(bytes: &[u8]) -> BTreeMap<String, Vec<Value>> {
    let mut out: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    let options = mcap::read::Options::ValidateChunkCrcs.into();
    for m in mcap::read::MessageStream::new_with_options(bytes, options).unwrap() {
        let m = m.unwrap();
        if let Some(name) = m.channel.topic.strip_prefix("/probes/") {
            out.entry(name.to_string())
                .or_default()
                .push(serde_json::from_slice(&m.data).unwrap());
        }
    }
    out
}

fn seqs(samples: &[Value]) -> Vec<u64> {
    samples.iter().map(|s| s["seq"].as_u64().unwrap()).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn streamed_samples_equal_the_recorded_ones() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let run = server.submit(&lumped_scene(0.2, 20000)).await;
    let id = run["id"].as_str().unwrap();
    let mut ws = server.ws(id, "").await;
    let got = read_stream(&mut ws, None).await;
    let status = got.status.expect("a final status message");
    assert_eq!(status["state"], "succeeded", "{status}");
    assert_eq!(got.close_code, Some(1000));
    let recorded = recorded_probes(&server.download(id).await);
    let mic = &recorded["near-end"];
    // Reference: the MCAP file; measure: every streamed sample against its recorded twin.
    assert_eq!(
        got.samples.len(),
        mic.len(),
        "streamed {} samples, recorded {}",
        got.samples.len(),
        mic.len()
    );
    assert_eq!(
        seqs(&got.samples),
        (0..mic.len() as u64).collect::<Vec<_>>()
    );
    for (k, (s, r)) in got.samples.iter().zip(mic).enumerate() {
        assert_eq!(&s["probes"]["near-end"], r, "sample {k} differs");
    }
    assert_eq!(status["seq"].as_u64(), Some(mic.len() as u64));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn late_subscriber_and_resume_miss_nothing_and_repeat_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let run = server.submit(&lumped_scene(3.0, 4000)).await;
    let id = run["id"].as_str().unwrap().to_string();
    // Join late: the run has recorded frames already.
    server
        .wait_for(&id, Duration::from_secs(60), |r| {
            r["progress"]["fraction"].as_f64().unwrap_or(0.0) > 0.1
        })
        .await;
    let late = tokio::spawn({
        let mut ws = server.ws(&id, "").await;
        async move { read_stream(&mut ws, None).await }
    });
    // A second client reads 500 frames, drops the connection, resumes from the next seq.
    let mut first = server.ws(&id, "").await;
    let part = read_stream(&mut first, Some(500)).await;
    drop(first);
    let last = *seqs(&part.samples).last().unwrap();
    let mut again = server.ws(&id, &format!("?from_seq={}", last + 1)).await;
    let rest = read_stream(&mut again, None).await;
    let late = late.await.unwrap();
    let total = rest.status.as_ref().expect("final status")["seq"]
        .as_u64()
        .unwrap();
    assert!(
        late.status.as_ref().unwrap()["state"] == "succeeded",
        "{:?}",
        late.status
    );
    let all: Vec<u64> = (0..total).collect();
    assert_eq!(
        seqs(&late.samples),
        all,
        "late subscriber: gap or duplicate"
    );
    let mut resumed = seqs(&part.samples);
    resumed.extend(seqs(&rest.samples));
    assert_eq!(resumed, all, "resumed stream: gap or duplicate");
    assert_eq!(late.lagged + rest.lagged, 0);
    // Decimation and probe choice.
    let mut every = server.ws(&id, "?every=100&probes=near-end").await;
    let dec = read_stream(&mut every, None).await;
    assert_eq!(
        seqs(&dec.samples),
        (0..total).step_by(100).collect::<Vec<_>>()
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn cancel_queued_and_running_runs() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let long = lumped_scene(30.0, 2000);
    let a = server.submit(&long).await;
    let b = server.submit(&long).await;
    let (a, b) = (a["id"].as_str().unwrap(), b["id"].as_str().unwrap());
    server
        .wait_for(a, Duration::from_secs(30), running_with_steps)
        .await;
    let queued = server.run(b).await;
    assert_eq!(queued["state"], "queued");
    assert_eq!(queued["queue_position"], 1);
    // Queued: cancelled at once, nothing recorded.
    let r = server
        .req(reqwest::Method::POST, &format!("/v1/runs/{b}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<Value>().await.unwrap()["state"], "cancelled");
    // Running: stops within a step batch and keeps its partial run file.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let r = server
        .req(reqwest::Method::POST, &format!("/v1/runs/{a}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let t0 = Instant::now();
    let done = server.wait_for(a, Duration::from_secs(10), finished).await;
    assert_eq!(done["state"], "cancelled", "{done}");
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "cancel took {:?}",
        t0.elapsed()
    );
    let file = RunFile::from_bytes(&server.download(a).await).unwrap();
    let n = file.probes["near-end"].t.len();
    assert!(n > 0 && !file.truncated, "partial file: {n} samples");
    assert_eq!(file.metadata["run"]["outcome"], "cancelled");
    let again = server
        .req(reqwest::Method::POST, &format!("/v1/runs/{a}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(again.status(), 409);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn one_gpu_worker_runs_sph_jobs_one_at_a_time_beside_cpu_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let sph = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replace("duration = 0.0045", "duration = 0.02");
    assert!(sph.contains("duration = 0.02"), "test scene edit failed");
    let s1 = server.submit_id(&sph).await;
    let s2 = server.submit_id(&sph).await;
    server
        .wait_for(&s1, Duration::from_secs(30), running_with_steps)
        .await;
    let l = server.submit_id(&lumped_scene(0.05, 2000)).await;
    let mut lumped_ran_beside_sph = false;
    loop {
        let list: Value = server
            .req(reqwest::Method::GET, "/v1/runs?state=running")
            .json_answer()
            .await;
        let running: Vec<&str> = list["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["method"].as_str().unwrap())
            .collect();
        let sph_running = running.iter().filter(|m| **m == "sph").count();
        assert!(sph_running <= 1, "{sph_running} SPH runs at once");
        lumped_ran_beside_sph |= sph_running == 1 && running.contains(&"lumped");
        if finished(&server.run(&s2).await) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let (r1, r2) = (server.run(&s1).await, server.run(&s2).await);
    assert_eq!(
        (r1["state"].as_str(), r2["state"].as_str()),
        (Some("succeeded"), Some("succeeded"))
    );
    // FIFO on the GPU queue: the second started after the first ended.
    assert!(r2["started_at"].as_str() >= r1["finished_at"].as_str());
    let rl = server.wait_for(&l, Duration::from_secs(30), finished).await;
    assert_eq!(rl["state"], "succeeded");
    // FDTD is a CPU method: it queues for the CPU workers and runs on the fdtd backend.
    let fdtd = std::fs::read_to_string(common::repo("scenes/fdtd-pulse-2d.toml")).unwrap();
    let f = server.submit(&fdtd).await;
    assert_eq!(f["queue"], "cpu", "{f}");
    let f = server
        .wait_for(f["id"].as_str().unwrap(), Duration::from_secs(60), finished)
        .await;
    assert_eq!(
        (f["state"].as_str(), f["backend_used"].as_str()),
        (Some("succeeded"), Some("fdtd")),
        "{f}"
    );
    assert!(
        lumped_ran_beside_sph || rl["finished_at"].as_str() < r2["finished_at"].as_str(),
        "the lumped job waited for the SPH jobs: {rl}"
    );
    // A posted scene may name a bundled asset: a cone playing assets/chirp.wav. Bodies run
    // on sph-cpu (not ported to sph-gpu), and the run file records /bodies/cone.
    let speaker = r#"
version = 1
method = "sph"
duration = 0.0005
[sph]
dims = 1
spacing = 0.005
kappa = 1.0
domain = { min = [0.0], max = [0.5] }
walls = { default = "mirror" }
[[sph.bodies]]
name = "cone"
shape = { kind = "box", min = [0.1], max = [0.12] }
constraint = { kind = "prescribed", axis = [1.0], motion = { kind = "wav", path = "assets/chirp.wav", gain = 0.01 } }
[[probes]]
name = "ear"
at = 0.2
"#;
    let b = server.submit(speaker).await;
    let b = server
        .wait_for(b["id"].as_str().unwrap(), Duration::from_secs(60), finished)
        .await;
    assert_eq!(
        (b["state"].as_str(), b["backend_used"].as_str()),
        (Some("succeeded"), Some("sph-cpu")),
        "{b}"
    );
    let bytes = server.download(b["id"].as_str().unwrap()).await;
    let options = mcap::read::Options::ValidateChunkCrcs.into();
    let poses = mcap::read::MessageStream::new_with_options(&bytes, options)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/bodies/cone")
        .count();
    assert!(poses > 0, "no /bodies/cone messages");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn idempotency_key_returns_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let scene = lumped_scene(0.01, 2000);
    let post = |body: String| {
        server
            .req(reqwest::Method::POST, "/v1/runs")
            .header("idempotency-key", "abc-1")
            .body(body)
            .send()
    };
    let a: Value = post(scene.clone()).await.unwrap().json().await.unwrap();
    let r = post(scene.clone()).await.unwrap();
    assert_eq!(r.headers()["idempotent-replayed"], "true");
    let b: Value = r.json().await.unwrap();
    assert_eq!(a["id"], b["id"]);
    let other = post(lumped_scene(0.02, 2000)).await.unwrap();
    assert_eq!(other.status(), 422);
    let list: Value = server
        .req(reqwest::Method::GET, "/v1/runs")
        .json_answer()
        .await;
    assert_eq!(list["runs"].as_array().unwrap().len(), 1);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn list_pages_with_a_cursor() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let mut ids = Vec::new();
    for _ in 0..5 {
        ids.push(server.submit(&lumped_scene(0.001, 2000)).await["id"].clone());
    }
    let mut seen = Vec::new();
    let mut path = "/v1/runs?limit=2".to_string();
    loop {
        let page: Value = server.req(reqwest::Method::GET, &path).json_answer().await;
        seen.extend(
            page["runs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r["id"].clone()),
        );
        match page["next_cursor"].as_str() {
            Some(c) => path = format!("/v1/runs?limit=2&cursor={c}"),
            None => break,
        }
    }
    ids.reverse();
    assert_eq!(seen, ids, "newest first, each once");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn shutdown_closes_streams_with_1001_and_a_restart_requeues() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let id = server.submit_id(&lumped_scene(30.0, 2000)).await;
    let queued = server.submit_id(&lumped_scene(0.01, 2000)).await;
    server
        .wait_for(&id, Duration::from_secs(30), running_with_steps)
        .await;
    let mut ws = server.ws(&id, "").await;
    let reader = tokio::spawn(async move { read_stream(&mut ws, None).await });
    tokio::time::sleep(Duration::from_millis(300)).await;
    server.stop().await;
    let got = reader.await.unwrap();
    assert_eq!(got.close_code, Some(1001));
    assert!(!got.samples.is_empty());

    let server = Server::start(dir.path(), |_| {}).await;
    let cut = server.run(&id).await;
    assert_eq!(cut["state"], "interrupted", "{cut}");
    let retry = cut["links"]["retry"]
        .as_str()
        .expect("requeued")
        .to_string();
    let retry_id = retry.rsplit('/').next().unwrap();
    let r = server.run(retry_id).await;
    assert_eq!(r["attempt"], 2);
    assert!(matches!(r["state"].as_str(), Some("queued" | "running")));
    // The queued run survived the restart and runs.
    let q = server
        .wait_for(&queued, Duration::from_secs(60), |r| r["state"] != "queued")
        .await;
    assert_ne!(q["state"], "interrupted");
    let partial = RunFile::from_bytes(&server.download(&id).await).unwrap();
    assert!(!partial.probes["near-end"].t.is_empty());
    let _ = server
        .req(
            reqwest::Method::POST,
            &format!("/v1/runs/{retry_id}/cancel"),
        )
        .send()
        .await;
    server.stop().await;
}

/// One row of the bad-request table: what was sent and what must come back.
struct Bad {
    what: &'static str,
    method: reqwest::Method,
    path: String,
    headers: Vec<(&'static str, String)>,
    body: Option<Vec<u8>>,
    status: u16,
    slug: &'static str,
}

/// Reference: RFC 9110 §15.5.14 (413) and what a plain client does: write the whole body,
/// then read the answer (Python's http.client, a blocking socket). Measure: the status
/// line read back, over 5 tries of a 7 MiB body against a 64 KiB limit, and a chunked body
/// over and within the limit. Tolerance: exact, every try. Before, the server answered
/// before reading and closed the connection: 38 of 40 8-MiB posts got a broken pipe.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_oversized_body_gets_its_413_not_a_reset() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.limits.max_body_bytes = 64 * 1024).await;
    let body = vec![b'#'; 7 << 20];
    for attempt in 0..5 {
        let mut socket = tokio::net::TcpStream::connect(server.addr).await.unwrap();
        let head = format!(
            "POST /v1/runs HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\
             Content-Type: application/toml\r\n\
             Content-Length: {}\r\n\r\n",
            body.len()
        );
        socket.write_all(head.as_bytes()).await.unwrap();
        let sent = socket.write_all(&body).await;
        let mut answer = Vec::new();
        let read = socket.read_to_end(&mut answer).await;
        let answer = String::from_utf8_lossy(&answer);
        println!(
            "try {attempt}: sent {sent:?}, read {:?}: {}",
            read.as_ref().map_err(|e| e.kind()),
            answer.lines().next().unwrap_or("")
        );
        assert!(
            sent.is_ok() && read.is_ok(),
            "try {attempt}: {sent:?} {read:?}"
        );
        assert!(
            answer.starts_with("HTTP/1.1 413") && answer.contains("body-too-large"),
            "try {attempt}: {answer}"
        );
    }
    // Chunked (no Content-Length): over the limit 413, within it the scene runs.
    let chunked = |text: Vec<u8>| {
        let parts: Vec<Result<Vec<u8>, std::io::Error>> =
            text.chunks(16 * 1024).map(|c| Ok(c.to_vec())).collect();
        reqwest::Body::wrap_stream(futures_util::stream::iter(parts))
    };
    let r = server
        .req(reqwest::Method::POST, "/v1/runs")
        .header("content-type", "application/toml")
        .body(chunked(vec![b'#'; 200 * 1024]))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 413);
    let r = server
        .req(reqwest::Method::POST, "/v1/runs")
        .header("content-type", "application/toml")
        .body(chunked(lumped_scene(0.001, 200).into_bytes()))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn bad_requests_get_the_right_problem() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| {
        c.set_token("s3cret");
        c.limits.max_body_bytes = 64 * 1024;
        c.limits.max_queued_per_client = 3;
        c.limits.max_masses = 10_000;
    })
    .await;
    let done = server.submit_id(&lumped_scene(0.001, 2000)).await;
    server
        .wait_for(&done, Duration::from_secs(30), finished)
        .await;
    let auth = || ("authorization", "Bearer s3cret".to_string());
    let toml = |case: &str| {
        vec![
            auth(),
            ("content-type", "application/toml".to_string()),
            ("x-case", case.to_string()),
        ]
    };
    let json_h = vec![auth(), ("content-type", "application/json".to_string())];
    let good = lumped_scene(0.001, 2000);
    use reqwest::Method as M;
    let rows = vec![
        Bad {
            what: "no token",
            method: M::GET,
            path: "/v1/runs".into(),
            headers: vec![],
            body: None,
            status: 401,
            slug: "unauthorized",
        },
        Bad {
            what: "wrong token",
            method: M::GET,
            path: "/v1/runs".into(),
            headers: vec![("authorization", "Bearer nope".into())],
            body: None,
            status: 401,
            slug: "unauthorized",
        },
        Bad {
            what: "malformed JSON",
            method: M::POST,
            path: "/v1/runs".into(),
            headers: json_h.clone(),
            body: Some(b"{\"version\": 1,".to_vec()),
            status: 422,
            slug: "invalid-scene",
        },
        Bad {
            what: "malformed TOML",
            method: M::POST,
            path: "/v1/runs".into(),
            headers: toml("toml"),
            body: Some(b"version = = 1".to_vec()),
            status: 422,
            slug: "invalid-scene",
        },
        Bad {
            what: "unknown field",
            method: M::POST,
            path: "/v1/runs".into(),
            headers: toml("unknown"),
            body: Some(
                good.replace("[lumped]", "[lumped]\nmassez = 3")
                    .into_bytes(),
            ),
            status: 422,
            slug: "invalid-scene",
        },
        Bad {
            what: "wrong type",
            method: M::POST,
            path: "/v1/runs".into(),
            headers: toml("type"),
            body: Some(
                good.replace("masses = 300", "masses = \"many\"")
                    .into_bytes(),
            ),
            status: 422,
            slug: "invalid-scene",
        },
        Bad {
            what: "huge body",
            method: M::POST,
            path: "/v1/runs".into(),
            headers: toml("huge"),
            body: Some(vec![b'#'; 200 * 1024]),
            status: 413,
            slug: "body-too-large",
        },
        Bad {
            what: "not UTF-8",
            method: M::POST,
            path: "/v1/runs".into(),
            headers: toml("utf8"),
            body: Some(vec![0xff, 0xfe, 0x00]),
            status: 400,
            slug: "bad-body",
        },
        Bad {
            what: "media type",
            method: M::POST,
            path: "/v1/runs".into(),
            headers: vec![auth(), ("content-type", "image/png".into())],
            body: Some(good.clone().into_bytes()),
            status: 415,
            slug: "unsupported-media-type",
        },
        Bad {
            what: "too large a scene",
            method: M::POST,
            path: "/v1/runs".into(),
            headers: toml("big"),
            body: Some(good.replace("masses = 300", "masses = 20000").into_bytes()),
            status: 422,
            slug: "scene-too-large",
        },
        Bad {
            what: "unknown backend",
            method: M::POST,
            path: "/v1/runs?backend=quantum".into(),
            headers: toml("backend"),
            body: Some(good.clone().into_bytes()),
            status: 400,
            slug: "bad-query",
        },
        Bad {
            what: "backend mismatch",
            method: M::POST,
            path: "/v1/runs?backend=sph-cpu".into(),
            headers: toml("mismatch"),
            body: Some(good.clone().into_bytes()),
            status: 422,
            slug: "backend-mismatch",
        },
        Bad {
            what: "empty method filter",
            method: M::GET,
            path: "/v1/runs?method=&limit=82".into(),
            headers: vec![auth()],
            body: None,
            status: 400,
            slug: "bad-query",
        },
        Bad {
            what: "unknown method filter",
            method: M::GET,
            path: "/v1/runs?method=bem".into(),
            headers: vec![auth()],
            body: None,
            status: 400,
            slug: "bad-query",
        },
        Bad {
            what: "unknown query",
            method: M::POST,
            path: "/v1/runs?priority=high".into(),
            headers: toml("query"),
            body: Some(good.clone().into_bytes()),
            status: 400,
            slug: "bad-query",
        },
        Bad {
            what: "bad id",
            method: M::GET,
            path: "/v1/runs/not-a-uuid".into(),
            headers: vec![auth()],
            body: None,
            status: 400,
            slug: "invalid-id",
        },
        Bad {
            what: "unknown id",
            method: M::GET,
            path: format!("/v1/runs/{}", uuid::Uuid::nil()),
            headers: vec![auth()],
            body: None,
            status: 404,
            slug: "not-found",
        },
        Bad {
            what: "bad id on cancel",
            method: M::POST,
            path: "/v1/runs/42/cancel".into(),
            headers: vec![auth()],
            body: None,
            status: 400,
            slug: "invalid-id",
        },
        Bad {
            what: "range out of bounds",
            method: M::GET,
            path: format!("/v1/runs/{done}/result.mcap"),
            headers: vec![auth(), ("range", "bytes=999999999-".into())],
            body: None,
            status: 416,
            slug: "range-not-satisfiable",
        },
        Bad {
            what: "bad state filter",
            method: M::GET,
            path: "/v1/runs?state=done".into(),
            headers: vec![auth()],
            body: None,
            status: 400,
            slug: "bad-query",
        },
        Bad {
            what: "bad limit",
            method: M::GET,
            path: "/v1/runs?limit=0".into(),
            headers: vec![auth()],
            body: None,
            status: 400,
            slug: "bad-query",
        },
        Bad {
            what: "forged cursor",
            method: M::GET,
            path: "/v1/runs?cursor=zzz".into(),
            headers: vec![auth()],
            body: None,
            status: 400,
            slug: "bad-query",
        },
        Bad {
            what: "probes without upgrade",
            method: M::GET,
            path: format!("/v1/runs/{done}/probes"),
            headers: vec![auth()],
            body: None,
            status: 426,
            slug: "websocket-required",
        },
        Bad {
            // As wav/{probe}: a probe the run lacks is not found.
            what: "unknown probe",
            method: M::GET,
            path: format!("/v1/runs/{done}/probes?probes=nope"),
            headers: vec![auth()],
            body: None,
            status: 404,
            slug: "not-found",
        },
        Bad {
            what: "cancel a finished run",
            method: M::POST,
            path: format!("/v1/runs/{done}/cancel"),
            headers: vec![auth()],
            body: None,
            status: 409,
            slug: "run-finished",
        },
        Bad {
            what: "unknown route",
            method: M::GET,
            path: "/v2/runs".into(),
            headers: vec![auth()],
            body: None,
            status: 404,
            slug: "not-found",
        },
        Bad {
            what: "wrong method",
            method: M::DELETE,
            path: "/v1/runs".into(),
            headers: vec![auth()],
            body: None,
            status: 405,
            slug: "method-not-allowed",
        },
        Bad {
            what: "invalid check",
            method: M::POST,
            path: "/v1/scenes/check".into(),
            headers: toml("check"),
            body: Some(b"version = 1\nmethod = \"lumped\"\nduration = -1\n".to_vec()),
            status: 422,
            slug: "invalid-scene",
        },
    ];
    for row in rows {
        let mut r = server
            .http
            .request(row.method.clone(), server.url(&row.path));
        for (k, v) in &row.headers {
            r = r.header(*k, v);
        }
        if let Some(b) = row.body {
            r = r.body(b);
        }
        let resp = r.send().await.unwrap();
        let status = resp.status().as_u16();
        let ctype = resp
            .headers()
            .get("content-type")
            .map(|v| v.to_str().unwrap().to_string());
        let body = resp.text().await.unwrap();
        assert_eq!(status, row.status, "{}: got {status}: {body}", row.what);
        assert_eq!(
            ctype.as_deref(),
            Some("application/problem+json"),
            "{}",
            row.what
        );
        let p: Value = serde_json::from_str(&body).unwrap();
        assert_eq!(
            p["type"],
            format!("urn:sphonic:problem:{}", row.slug),
            "{}: {body}",
            row.what
        );
        assert_eq!(p["status"], row.status);
        assert!(!p["detail"].as_str().unwrap().is_empty());
    }
    // The scheme is case-insensitive; /healthz answers liveness probes without the token.
    for (what, headers) in [
        (
            "lower-case scheme",
            vec![("authorization", "bearer s3cret")],
        ),
        (
            "upper-case scheme",
            vec![("authorization", "BEARER  s3cret")],
        ),
        ("health without a token", vec![]),
    ] {
        let path = if headers.is_empty() {
            "/healthz"
        } else {
            "/v1/runs"
        };
        let mut r = server.http.get(server.url(path));
        for (k, v) in headers {
            r = r.header(k, v);
        }
        let status = r.send().await.unwrap().status().as_u16();
        assert_eq!(status, 200, "{what}: {path} answered {status}");
    }
    // Field errors name their fields.
    let r = server
        .req(M::POST, "/v1/runs")
        .body(
            good.replace("masses = 300", "masses = 1")
                .replace("[lumped]", "[lumped]\ncolour = 2"),
        )
        .send()
        .await
        .unwrap();
    let p: Value = r.json().await.unwrap();
    let paths: Vec<&str> = p["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["path"].as_str().unwrap())
        .collect();
    assert!(
        paths.contains(&"lumped.colour") && paths.contains(&"lumped.masses"),
        "{p}"
    );
    // Per-client queue limit: 3 queued, the 4th is refused with 429. The first run is
    // waited for until the (only) worker has taken it, so that exactly 3 are queued
    // whatever the scheduling.
    let long = lumped_scene(30.0, 2000);
    let mut ids = Vec::new();
    for k in 0..4 {
        ids.push(server.submit_id(&long).await);
        if k == 0 {
            server
                .wait_for(&ids[0], Duration::from_secs(30), |r| r["state"] != "queued")
                .await;
        }
    }
    let r = server
        .req(M::POST, "/v1/runs")
        .body(long.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 429, "{}", r.text().await.unwrap());
    for id in ids {
        let _ = server
            .req(M::POST, &format!("/v1/runs/{id}/cancel"))
            .send()
            .await;
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn results_download_in_ranges_with_etag() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let id = server.submit_id(&lumped_scene(0.01, 2000)).await;
    let early = server
        .req(reqwest::Method::GET, &format!("/v1/runs/{id}/result.mcap"))
        .send()
        .await
        .unwrap();
    assert!(
        matches!(early.status().as_u16(), 200 | 409),
        "{}",
        early.status()
    );
    server
        .wait_for(&id, Duration::from_secs(30), finished)
        .await;
    let whole = server.download(&id).await;
    let path = format!("/v1/runs/{id}/result.mcap");
    let r = server
        .req(reqwest::Method::GET, &path)
        .header("range", "bytes=10-19")
        .header("origin", "https://app.foxglove.dev")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 206);
    let h = r.headers().clone();
    assert_eq!(
        h["content-range"],
        format!("bytes 10-19/{}", whole.len()).as_str()
    );
    assert_eq!(h["accept-ranges"], "bytes");
    // Foxglove's web app may read by default (and only read: `hostile_hosts_and_origins_are_refused`).
    assert_eq!(h["access-control-allow-origin"], "https://app.foxglove.dev");
    assert!(
        h["access-control-expose-headers"]
            .to_str()
            .unwrap()
            .contains("content-range")
    );
    assert_eq!(r.bytes().await.unwrap().as_ref(), &whole[10..20]);
    let etag = h["etag"].to_str().unwrap().to_string();
    let r = server
        .req(reqwest::Method::GET, &path)
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 304);
    let r = server
        .req(reqwest::Method::GET, &path)
        .header("range", "bytes=-8")
        .send()
        .await
        .unwrap();
    assert_eq!(r.bytes().await.unwrap().as_ref(), &whole[whole.len() - 8..]);
    // A preflight from a browser (Foxglove) asking to send Range.
    let r = server
        .http
        .request(reqwest::Method::OPTIONS, server.url(&path))
        .header("origin", "https://app.foxglove.dev")
        .header("access-control-request-method", "GET")
        .header("access-control-request-headers", "range")
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success());
    assert!(
        r.headers()["access-control-allow-headers"]
            .to_str()
            .unwrap()
            .contains("range")
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn slow_client_is_told_it_lagged_and_the_run_does_not_wait() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.max_client_lag = 200).await;
    let id = server.submit_id(&lumped_scene(2.0, 20000)).await;
    server
        .wait_for(&id, Duration::from_secs(30), running_with_steps)
        .await;
    // A client that never reads.
    let _idle = server.ws(&id, "").await;
    // A client that reads slowly.
    let mut slow = server.ws(&id, "").await;
    let mut lagged = 0;
    let mut last_seq = None;
    let mut duplicates_or_reversals = 0;
    loop {
        let m = tokio::time::timeout(Duration::from_secs(60), slow.next())
            .await
            .unwrap();
        let Some(Ok(Message::Text(t))) = m else { break };
        let v: Value = serde_json::from_str(&t).unwrap();
        match v["type"].as_str() {
            Some("lagged") => lagged += 1,
            Some("sample") => {
                let s = v["seq"].as_u64().unwrap();
                if last_seq.is_some_and(|l| s <= l) {
                    duplicates_or_reversals += 1;
                }
                last_seq = Some(s);
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
            Some("status") => break,
            _ => {}
        }
    }
    assert!(
        lagged > 0,
        "a client 200 frames behind was never told it lagged"
    );
    assert_eq!(duplicates_or_reversals, 0);
    let done = server
        .wait_for(&id, Duration::from_secs(60), finished)
        .await;
    assert_eq!(done["state"], "succeeded");
    let _ = slow.close(None).await;
    server.stop().await;
}

#[tokio::test]
async fn openapi_document_and_router_agree() {
    // The document the server serves is the one checked here, and the repository's file.
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.set_token("s3cret")).await;
    let r = server
        .http
        .get(server.url("/v1/openapi.yaml"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "GET /v1/openapi.yaml without the token");
    let text = r.text().await.unwrap();
    let file = std::fs::read_to_string(common::repo("api/openapi.yaml")).unwrap();
    assert!(text == file, "the served document is not api/openapi.yaml");
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
    let json: Value = server
        .http
        .get(server.url("/v1/openapi.json"))
        .json_answer()
        .await;
    assert_eq!(
        json,
        serde_json::to_value(&doc).unwrap(),
        "/v1/openapi.json is not the YAML document"
    );
    let mut documented = Vec::new();
    for (path, item) in doc["paths"].as_mapping().expect("paths") {
        for (method, _) in item.as_mapping().unwrap() {
            let m = method.as_str().unwrap();
            if ["get", "post", "put", "patch", "delete"].contains(&m) {
                documented.push((m.to_string(), path.as_str().unwrap().to_string()));
            }
        }
    }
    let mut served: Vec<(String, String)> = sphonic::service::http::route_table()
        .entries
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    documented.sort();
    served.sort();
    assert_eq!(documented, served, "api/openapi.yaml and the router differ");
    // Every request example is a scene the server takes, in its own media type.
    let mut examples = 0;
    for (path, item) in doc["paths"].as_mapping().unwrap() {
        for (method, op) in item.as_mapping().unwrap() {
            let Some(content) = op["requestBody"]["content"].as_mapping() else {
                continue;
            };
            for (media, body) in content {
                let media = media.as_str().unwrap();
                let example = &body["example"];
                let text = match example {
                    serde_yaml_ng::Value::Null => panic!("{method:?} {path:?} {media}: no example"),
                    serde_yaml_ng::Value::String(t) => t.clone(),
                    other => serde_json::to_string(other).unwrap(),
                };
                let r = server
                    .req(reqwest::Method::POST, "/v1/scenes/check")
                    .header("content-type", media)
                    .body(text)
                    .send()
                    .await
                    .unwrap();
                let status = r.status();
                let answer: Value = r.json().await.unwrap();
                println!(
                    "{path:?} {media} example: {status} runnable {}",
                    answer["runnable"]
                );
                assert_eq!(status, 200, "{path:?} {media} example: {answer}");
                assert_eq!(
                    answer["runnable"], true,
                    "{path:?} {media} example: {answer}"
                );
                examples += 1;
            }
        }
    }
    assert!(examples >= 4, "{examples} request examples");
    // Every documented route is answered by the router (not 404/405).
    let id = uuid::Uuid::new_v4();
    for (m, p) in &documented {
        let path = p.replace("{id}", &id.to_string());
        let method = reqwest::Method::from_bytes(m.to_uppercase().as_bytes()).unwrap();
        let r = server.req(method, &path).send().await.unwrap();
        let status = r.status().as_u16();
        let body = r.text().await.unwrap();
        let route_missing = status == 405 || (status == 404 && body.contains("no such route"));
        assert!(!route_missing, "{m} {p}: {status} {body}");
        assert!(status < 500, "{m} {p}: {status} {body}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn websocket_limit_refuses_with_a_problem() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.limits.max_websockets = 1).await;
    let id = server.submit_id(&lumped_scene(30.0, 2000)).await;
    let _first = server.ws(&id, "").await;
    let url = format!("ws://{}/v1/runs/{id}/probes", server.addr);
    match tokio_tungstenite::connect_async(url).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => {
            assert_eq!(r.status(), 503);
            assert_eq!(
                r.headers()["content-type"],
                sphonic::service::error::PROBLEM_JSON
            );
        }
        other => panic!("a second WebSocket beyond the limit was not refused: {other:?}"),
    }
    let _ = server
        .req(reqwest::Method::POST, &format!("/v1/runs/{id}/cancel"))
        .send()
        .await;
    server.stop().await;
}

/// Reference: the browser security model (issue 20 item 2). Measure: the status, problem
/// type and CORS header of requests a hostile page or a DNS rebinding would make, and of
/// those the server must still take. Tolerance: exact. On the defaults (loopback names,
/// Foxglove's web app may read): a foreign `Host` is refused (403 host-not-allowed); a
/// foreign `Origin` may neither submit (nothing is queued), read, open a WebSocket, nor
/// pass a preflight; the server's own origin, clients without an `Origin` and Foxglove's
/// reads pass. Configured: an allowed origin may submit and gets its CORS header; `*`
/// read origins let any page read but not write; `allowed_hosts = None` takes any Host.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn hostile_hosts_and_origins_are_refused() {
    use reqwest::Method as M;
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let scene = lumped_scene(0.01, 2000);
    let own = format!("http://{}", server.addr);
    let evil = "http://attacker.example";
    let foxglove = "https://app.foxglove.dev";
    // (what, method, path, headers, status, problem slug or the CORS origin expected)
    type Case<'a> = (&'a str, M, &'a str, Vec<(&'a str, String)>, u16, &'a str);
    let cases: Vec<Case> = vec![
        (
            "foreign Host",
            M::POST,
            "/v1/runs",
            vec![("host", "attacker.example:8080".into())],
            403,
            "host-not-allowed",
        ),
        (
            "rebound name",
            M::GET,
            "/v1/runs",
            vec![("host", "rebind.attacker.example".into())],
            403,
            "host-not-allowed",
        ),
        (
            "foreign Origin submits",
            M::POST,
            "/v1/runs",
            vec![("origin", evil.into())],
            403,
            "origin-not-allowed",
        ),
        (
            "foreign Origin checks",
            M::POST,
            "/v1/scenes/check",
            vec![("origin", evil.into())],
            403,
            "origin-not-allowed",
        ),
        (
            "foreign Origin reads",
            M::GET,
            "/v1/runs",
            vec![("origin", evil.into())],
            403,
            "origin-not-allowed",
        ),
        (
            "null Origin",
            M::POST,
            "/v1/runs",
            vec![("origin", "null".into())],
            403,
            "origin-not-allowed",
        ),
        (
            "own origin checks",
            M::POST,
            "/v1/scenes/check",
            vec![("origin", own.clone())],
            200,
            "",
        ),
        (
            "no Origin (curl)",
            M::POST,
            "/v1/scenes/check",
            vec![],
            200,
            "",
        ),
        (
            "localhost by name",
            M::POST,
            "/v1/scenes/check",
            vec![("host", format!("localhost:{}", server.addr.port()))],
            200,
            "",
        ),
        (
            "Foxglove reads",
            M::GET,
            "/v1/runs",
            vec![("origin", foxglove.into())],
            200,
            foxglove,
        ),
        (
            "Foxglove may not submit",
            M::POST,
            "/v1/runs",
            vec![("origin", foxglove.into())],
            403,
            "origin-not-allowed",
        ),
    ];
    for (what, method, path, headers, status, expect) in cases {
        let mut r = server
            .http
            .request(method, server.url(path))
            .body(scene.clone());
        for (k, v) in &headers {
            r = r.header(*k, v);
        }
        let resp = r.send().await.unwrap();
        let got = resp.status().as_u16();
        let acao = resp
            .headers()
            .get("access-control-allow-origin")
            .map(|v| v.to_str().unwrap().to_string());
        let body = resp.text().await.unwrap();
        println!("{what}: {got} (allow-origin {acao:?})");
        assert_eq!(got, status, "{what}: {body}");
        if status == 403 {
            let p: Value = serde_json::from_str(&body).unwrap();
            assert_eq!(
                p["type"],
                format!("urn:sphonic:problem:{expect}"),
                "{what}: {body}"
            );
            assert_eq!(acao, None, "{what}: a refused origin got a CORS header");
        } else if !expect.is_empty() {
            assert_eq!(acao.as_deref(), Some(expect), "{what}");
        }
    }
    let listed: Value = server.req(M::GET, "/v1/runs").json_answer().await;
    assert_eq!(
        listed["runs"].as_array().map(Vec::len),
        Some(0),
        "a refused POST queued a run: {listed}"
    );
    // A preflight from the foreign page gets no CORS grant; a WebSocket from it is refused.
    let pre = server
        .http
        .request(M::OPTIONS, server.url("/v1/runs"))
        .header("origin", evil)
        .header("access-control-request-method", "POST")
        .send()
        .await
        .unwrap();
    assert!(
        pre.headers().get("access-control-allow-origin").is_none(),
        "{:?}",
        pre.headers()
    );
    let mut ws = format!(
        "ws://{}/v1/runs/{}/probes",
        server.addr,
        uuid::Uuid::new_v4()
    )
    .into_client_request()
    .unwrap();
    ws.headers_mut().insert("origin", evil.parse().unwrap());
    match tokio_tungstenite::connect_async(ws).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 403),
        other => panic!("a WebSocket from a foreign page was not refused: {other:?}"),
    }
    server.stop().await;
    // Configured: a lab page may submit; any page may read; any Host is taken.
    let dir = tempfile::tempdir().unwrap();
    let lab = "http://lab.example:3000";
    let server = Server::start(dir.path(), |c| {
        c.allowed_origins = vec![lab.into()];
        c.read_origins = vec!["*".into()];
        c.allowed_hosts = None;
    })
    .await;
    for (what, method, path, origin, status) in [
        ("lab submits", M::POST, "/v1/scenes/check", lab, 200),
        ("any page reads", M::GET, "/v1/runs", evil, 200),
        ("any page may not submit", M::POST, "/v1/runs", evil, 403),
    ] {
        let resp = server
            .http
            .request(method, server.url(path))
            .header("origin", origin)
            .header("host", "sphonic.lab.example")
            .body(scene.clone())
            .send()
            .await
            .unwrap();
        let got = resp.status().as_u16();
        let acao = resp.headers().get("access-control-allow-origin").cloned();
        println!("{what}: {got} (allow-origin {acao:?})");
        assert_eq!(got, status, "{what}: {}", resp.text().await.unwrap());
        if status == 200 {
            assert!(acao.is_some(), "{what}: no CORS header");
        }
    }
    server.stop().await;
}

/// Reference: the probes' contract (issue 20 item 3): liveness and readiness answer without
/// the token; `/metrics` needs it unless the server opens it; readiness fails, naming the
/// check, when the run folder takes no file. Measure: statuses and the problem's detail.
/// Tolerance: exact.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn health_and_readiness_are_open_and_metrics_as_configured() {
    for open_metrics in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        let server = Server::start(dir.path(), |c| {
            c.set_token("s3cret");
            c.open_metrics = open_metrics;
        })
        .await;
        let status = |path: &'static str| {
            let r = server.http.get(server.url(path)).send();
            async move { r.await.unwrap().status().as_u16() }
        };
        assert_eq!(status("/healthz").await, 200);
        assert_eq!(status("/readyz").await, 200);
        let metrics = status("/metrics").await;
        println!("open_metrics {open_metrics}: /metrics without the token answers {metrics}");
        assert_eq!(metrics, if open_metrics { 200 } else { 401 });
        assert_eq!(status("/v1/runs").await, 401);
        std::fs::remove_dir_all(dir.path().join("runs")).unwrap();
        let r = server.http.get(server.url("/readyz")).send().await.unwrap();
        assert_eq!(r.status(), 503);
        let p: Value = r.json().await.unwrap();
        println!("without its run folder: {p}");
        assert_eq!(p["type"], "urn:sphonic:problem:not-ready");
        assert!(p["detail"].as_str().unwrap().contains("run folder"), "{p}");
        server.stop().await;
    }
}

/// Reference: the contract of DELETE /v1/runs/{id} and retention (issue 20 item 5).
/// Measure: statuses, problem types, the run file on disk. Tolerance: exact. An ended run
/// deletes (204) with its file, then is gone (404, download 404, a second DELETE 404); a
/// queued or running one is refused (409 run-active) until cancelled. `keep = 0` deletes
/// ended runs at the next sweep; `max_disk` the earliest ended while the files are over it.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn ended_runs_delete_by_request_and_by_retention() {
    use reqwest::Method as M;
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let short = lumped_scene(0.01, 2000);
    let id = server.submit_id(&short).await;
    server
        .wait_for(&id, Duration::from_secs(60), finished)
        .await;
    let files = common::test_files(dir.path());
    assert!(files.exists(&id));
    let r = server
        .req(M::DELETE, &format!("/v1/runs/{id}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204, "{}", r.text().await.unwrap());
    assert!(files.meta(&id).unwrap().is_none(), "the run file stayed");
    for (method, path) in [
        (M::GET, format!("/v1/runs/{id}")),
        (M::GET, format!("/v1/runs/{id}/result.mcap")),
        (M::DELETE, format!("/v1/runs/{id}")),
    ] {
        let r = server.req(method.clone(), &path).send().await.unwrap();
        assert_eq!(r.status(), 404, "{method} {path} after the delete");
    }
    let long = server.submit_id(&lumped_scene(30.0, 2000)).await;
    let r = server
        .req(M::DELETE, &format!("/v1/runs/{long}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 409);
    let p: Value = r.json().await.unwrap();
    println!("deleting an active run: {p}");
    assert_eq!(p["type"], "urn:sphonic:problem:run-active");
    server
        .req(M::POST, &format!("/v1/runs/{long}/cancel"))
        .send()
        .await
        .unwrap();
    server
        .wait_for(&long, Duration::from_secs(60), finished)
        .await;
    let r = server
        .req(M::DELETE, &format!("/v1/runs/{long}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    // The size of one run file, for the disk limit below.
    let kept = server.submit_id(&short).await;
    server
        .wait_for(&kept, Duration::from_secs(60), finished)
        .await;
    let size = files.meta(&kept).unwrap().unwrap().len;
    server.stop().await;
    // Over the disk limit the earliest ended run goes, the latest stays.
    let server = Server::start(dir.path(), |c| {
        c.max_disk = Some(size + size / 2);
        c.retention_interval = Duration::from_millis(50);
    })
    .await;
    let newer = server.submit_id(&short).await;
    server
        .wait_for(&newer, Duration::from_secs(60), finished)
        .await;
    let t0 = Instant::now();
    while server
        .req(M::GET, &format!("/v1/runs/{kept}"))
        .send()
        .await
        .unwrap()
        .status()
        != 404
    {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the disk limit deleted nothing"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(
        server
            .req(M::GET, &format!("/v1/runs/{newer}"))
            .send()
            .await
            .unwrap()
            .status(),
        200
    );
    println!(
        "max_disk {} B: the earlier run ({size} B) deleted, the newer kept",
        size + size / 2
    );
    server.stop().await;
    // keep = 0: an ended run goes at the next sweep.
    let server = Server::start(dir.path(), |c| {
        c.keep = Some(Duration::ZERO);
        c.retention_interval = Duration::from_millis(50);
    })
    .await;
    let t0 = Instant::now();
    while server
        .req(M::GET, &format!("/v1/runs/{newer}"))
        .send()
        .await
        .unwrap()
        .status()
        != 404
    {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "keep = 0 deleted nothing"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The sweep deletes the record first (no reader finds a record without its file), then
    // the file: a GET can see 404 a moment before the file is gone.
    let t0 = Instant::now();
    loop {
        let left = files.sizes().unwrap().len();
        if left == 0 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "{left} run files left 10 s after retention deleted their records"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    server.stop().await;
}

/// Reference: the same run's file once it ended, and sphonic's reader (issue 20: files
/// readable while a run goes, up to the last closed chunk). Measure: a download of a
/// running run (status, headers, length), a range of it, If-Range with its validator, and
/// whether its bytes begin the finished file. Tolerance: exact.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_running_runs_file_downloads_up_to_its_last_closed_chunk() {
    use reqwest::Method as M;
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.shutdown_drain = Duration::from_secs(1)).await;
    // About 14 s of solver time here; it is cancelled once its file has been read.
    let id = server.submit_id(&lumped_scene(300.0, 2000)).await;
    let path = format!("/v1/runs/{id}/result.mcap");
    let t0 = Instant::now();
    let r = loop {
        let r = server.req(M::GET, &path).send().await.unwrap();
        if r.status() == 200 {
            break r;
        }
        let state = server.run(&id).await["state"].clone();
        assert_eq!(r.status(), 409, "before a chunk closed");
        assert!(
            matches!(state.as_str(), Some("queued" | "running")),
            "the run ended ({state}) before its file could be read while it ran"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no chunk closed in 30 s"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let header = |r: &reqwest::Response, name: &str| {
        r.headers()
            .get(name)
            .map(|v| v.to_str().unwrap().to_string())
    };
    assert_eq!(header(&r, "x-sphonic-complete").as_deref(), Some("false"));
    assert_eq!(header(&r, "cache-control").as_deref(), Some("no-store"));
    let etag = header(&r, "etag").unwrap();
    assert!(
        etag.starts_with("W/"),
        "a growing file's ETag is weak: {etag}"
    );
    let length: usize = header(&r, "content-length").unwrap().parse().unwrap();
    let partial = r.bytes().await.unwrap().to_vec();
    assert_eq!(partial.len(), length);
    let file = RunFile::from_bytes(&partial).unwrap();
    let samples: usize = file.probes.values().map(|p| p.t.len()).sum();
    println!(
        "after {:.1} s: {length} B of the running run, {samples} probe samples, ETag {etag}",
        t0.elapsed().as_secs_f64()
    );
    assert!(file.truncated && samples > 0, "{samples} samples");
    // A range of it; If-Range with a weak validator never matches (RFC 9110), so the
    // whole of what is closed comes back.
    let r = server
        .req(M::GET, &path)
        .header("range", "bytes=0-99")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 206);
    assert!(
        header(&r, "content-range")
            .unwrap()
            .starts_with("bytes 0-99/")
    );
    assert_eq!(r.bytes().await.unwrap().as_ref(), &partial[..100]);
    let r = server
        .req(M::GET, &path)
        .header("range", "bytes=0-99")
        .header("if-range", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let grown = r.bytes().await.unwrap();
    assert!(
        grown.starts_with(&partial),
        "a later read begins with the earlier one"
    );
    // A client that never finishes its request (hyper's graceful stop waits for it): the
    // stop below waits for it only as long as the drain (1 s here).
    let mut stalled = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    tokio::io::AsyncWriteExt::write_all(
        &mut stalled,
        format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n").as_bytes(),
    )
    .await
    .unwrap();
    server
        .req(M::POST, &format!("/v1/runs/{id}/cancel"))
        .send()
        .await
        .unwrap();
    server
        .wait_for(&id, Duration::from_secs(60), finished)
        .await;
    let whole = server.download(&id).await;
    println!("the finished file: {} B", whole.len());
    assert!(
        whole.len() > partial.len() && whole.starts_with(&partial),
        "the bytes served while it ran begin the finished file"
    );
    let t0 = Instant::now();
    server.stop().await;
    println!(
        "stopped in {:.2} s with a half-sent request open (drain 1 s)",
        t0.elapsed().as_secs_f64()
    );
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "the stop waited on a stalled client past the drain"
    );
    drop(stalled);
}

/// Reference: the per-run caps, the global queue cap and the free-space check (issue 20
/// item 5). Measure: the check's `runnable` and limit errors, and the statuses of
/// submissions. Tolerance: exact. A scene whose estimated memory or wall time passes the
/// server's cap is refused, naming the field and the flag that sets the cap; past
/// `max_queued` queued runs (all clients), a submission gets 503 queue-full with
/// Retry-After; where the disk cannot hold the run's estimated file and the reserve, 507
/// insufficient-storage.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn runs_past_the_memory_time_and_queue_caps_are_refused() {
    use reqwest::Method as M;
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| {
        c.limits.max_run_memory = 1 << 20;
        c.limits.max_run_seconds = 1.0;
        c.limits.max_queued = 1;
    })
    .await;
    let sph = std::fs::read_to_string(common::repo("scenes/sph-pulse-2d.toml")).unwrap();
    let check: Value = server
        .req(M::POST, "/v1/scenes/check")
        .body(sph.clone())
        .json_answer()
        .await;
    println!("{}", check["limit_errors"]);
    assert_eq!(check["runnable"], false, "{check}");
    let errors = check["limit_errors"].to_string();
    assert!(
        errors.contains("sph.spacing") && errors.contains("--max-run-memory"),
        "{errors}"
    );
    let long = lumped_scene(30.0, 2000);
    let r = server
        .req(M::POST, "/v1/runs")
        .body(long.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let p: Value = r.json().await.unwrap();
    assert!(p["errors"].to_string().contains("--max-run-hours"), "{p}");
    server.stop().await;
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.limits.max_queued = 1).await;
    let first = server.submit_id(&long).await;
    server
        .wait_for(&first, Duration::from_secs(30), |r| r["state"] != "queued")
        .await;
    let second = server.submit_id(&long).await;
    let r = server
        .req(M::POST, "/v1/runs")
        .body(long.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 503);
    assert!(r.headers().get("retry-after").is_some());
    let p: Value = r.json().await.unwrap();
    println!("past the queue cap: {}", p["detail"]);
    assert_eq!(p["type"], "urn:sphonic:problem:queue-full");
    for id in [first, second] {
        let _ = server
            .req(M::POST, &format!("/v1/runs/{id}/cancel"))
            .send()
            .await;
    }
    server.stop().await;
    // A disk that cannot keep the reserve beyond the run's file: 507, nothing queued.
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.limits.min_free_disk = u64::MAX / 4).await;
    let r = server
        .req(M::POST, "/v1/runs")
        .body(long.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 507);
    let p: Value = r.json().await.unwrap();
    println!("disk: {}", p["detail"]);
    assert_eq!(p["type"], "urn:sphonic:problem:insufficient-storage");
    assert!(
        p["detail"].as_str().unwrap().contains("--min-free-disk"),
        "{p}"
    );
    let listed: Value = server.req(M::GET, "/v1/runs").json_answer().await;
    assert_eq!(listed["runs"].as_array().map(Vec::len), Some(0), "{listed}");
    server.stop().await;
}

/// Reference: issue 19's contract for the web page and what it needs of the API. Measure:
/// statuses, headers, bytes. Tolerance: exact. On a server with a token: the page's files
/// (and every `/assets/` file index.html names) load without it, under a CSP that allows
/// only this origin; the API still needs it (401). A browser's WebSocket, which cannot set
/// `Authorization`, sends the token as the subprotocol `bearer.<base64url>` beside
/// `sphonic`, gets `sphonic` back and the same samples as the run file; a wrong one is 401.
/// A scene posted as `curl --data-binary` sends it (application/x-www-form-urlencoded) is
/// sniffed and queued. Each probe downloads as WAV: the run file's pressures as float32, at
/// the scene's sample rate.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_web_page_loads_and_a_browser_can_stream_and_download_with_a_token() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.set_token("s3cret/to+ken=")).await;
    let open = |path: String| {
        let r = server.http.get(server.url(&path)).send();
        async move { r.await.unwrap() }
    };
    let index = open("/".into()).await;
    assert_eq!(index.status(), 200);
    let csp = index.headers()["content-security-policy"].to_str().unwrap();
    assert!(csp.contains("default-src 'self'"), "{csp}");
    let html = index.text().await.unwrap();
    let mut assets: Vec<String> = html
        .split(['"', '\''])
        .filter(|s| s.starts_with("/assets/") || s.starts_with("/docs/"))
        .map(String::from)
        .collect();
    assets.push("/assets/api.js".into());
    for path in &assets {
        let r = open(path.clone()).await;
        let kind = r.headers()["content-type"].to_str().unwrap().to_string();
        println!("{path}: {} {kind}", r.status());
        assert_eq!(r.status(), 200, "{path}");
        assert!(!r.bytes().await.unwrap().is_empty(), "{path} is empty");
    }
    assert!(assets.len() >= 5, "index.html names {assets:?}");
    assert_eq!(open("/v1/runs".into()).await.status(), 401);

    // Submitted as curl --data-binary does it, with no content type of its own.
    let scene = lumped_scene(0.02, 20000);
    let run = server
        .submit_as(&scene, "application/x-www-form-urlencoded")
        .await;
    assert!(run.get("diagnostics").is_some(), "{run}");
    let id = run["id"].as_str().unwrap().to_string();

    let ws = |token: &str| {
        let url = format!("ws://{}/v1/runs/{id}/probes", server.addr);
        let mut request = url.into_client_request().unwrap();
        let b64 = base64::Engine::encode(
            &base64::engine::general_purpose::URL_SAFE_NO_PAD,
            token.as_bytes(),
        );
        request.headers_mut().insert(
            "sec-websocket-protocol",
            format!("sphonic, bearer.{b64}").parse().unwrap(),
        );
        tokio_tungstenite::connect_async(request)
    };
    match ws("wrong").await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => {
            assert_eq!(r.status(), 401)
        }
        other => panic!("a wrong token: {:?}", other.map(|(_, r)| r.status())),
    }
    let (mut socket, response) = ws("s3cret/to+ken=").await.expect("the subprotocol token");
    assert_eq!(response.headers()["sec-websocket-protocol"], "sphonic");
    let got = read_stream(&mut socket, None).await;
    let done = server
        .wait_for(&id, Duration::from_secs(60), finished)
        .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let recorded = recorded_probes(&server.download(&id).await);
    let streamed: Vec<&Value> = got
        .samples
        .iter()
        .map(|s| &s["probes"]["near-end"])
        .collect();
    let want: Vec<&Value> = recorded["near-end"].iter().collect();
    println!(
        "subprotocol token: {} samples streamed, {} recorded",
        streamed.len(),
        want.len()
    );
    assert_eq!(streamed, want);

    // Each probe as WAV.
    let r = server
        .req(reqwest::Method::GET, &format!("/v1/runs/{id}/wav/near-end"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "audio/wav");
    assert_eq!(r.headers()["x-sphonic-scale"], "1e0");
    let wav = r.bytes().await.unwrap();
    let mut reader = hound::WavReader::new(std::io::Cursor::new(wav.to_vec())).unwrap();
    assert_eq!(reader.spec().sample_rate, 20000);
    let samples: Vec<f32> = reader.samples::<f32>().map(Result::unwrap).collect();
    let pressures: Vec<f32> = want
        .iter()
        .map(|m| m["pressure"].as_f64().unwrap() as f32)
        .collect();
    println!("WAV: {} samples at 20 kHz", samples.len());
    assert_eq!(samples, pressures, "the WAV is not the run file's probe");
    let r = server
        .req(
            reqwest::Method::GET,
            &format!("/v1/runs/{id}/wav/near-end?normalize=true"),
        )
        .send()
        .await
        .unwrap();
    let scale: f64 = r.headers()["x-sphonic-scale"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    let peak = pressures.iter().fold(0f32, |m, p| m.max(p.abs())) as f64;
    assert!(
        (scale * peak - 0.99).abs() < 1e-6,
        "scale {scale}, peak {peak}"
    );
    for (path, want_status, needle) in [
        (format!("/v1/runs/{id}/wav/nowhere"), 404, "near-end"),
        (
            format!("/v1/runs/{id}/wav/near-end?normalize=maybe"),
            400,
            "normalize",
        ),
        (format!("/v1/runs/{id}/wav/near-end?rate=1"), 400, "rate"),
    ] {
        let r = server
            .req(reqwest::Method::GET, &path)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        let p: Value = r.json().await.unwrap();
        println!("{path}: {status} {}", p["detail"]);
        assert_eq!(status, want_status, "{path}: {p}");
        assert!(
            p["detail"].as_str().unwrap().contains(needle),
            "{path}: {p}"
        );
    }
    server.stop().await;
}

/// Submits `scene` with `headers`; the status and the body.
async fn post_run(server: &Server, headers: &[(&str, &str)], scene: &str) -> (u16, Value) {
    let mut r = server
        .http
        .post(server.url("/v1/runs"))
        .header("content-type", "application/toml")
        .body(scene.to_string());
    for (k, v) in headers {
        r = r.header(*k, *v);
    }
    let r = r.send().await.unwrap();
    (r.status().as_u16(), r.json().await.unwrap())
}

/// Reference: issue 20's quota rule. Measure: statuses. Tolerance: exact. With two named
/// tokens (a tokens file) each name has its own quota of queued runs; without tokens the
/// quota is per address, and behind a trusted proxy per forwarded address (the rightmost
/// untrusted entry of X-Forwarded-For), while an untrusted peer's X-Forwarded-For is
/// ignored. No workers, so the runs stay queued.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn quotas_are_per_token_and_per_forwarded_address_behind_a_trusted_proxy() {
    use sphonic::service::auth;
    let scene = lumped_scene(0.001, 2000);
    let queued_only = |c: &mut Config| {
        c.cpu_workers = 0;
        c.gpu_worker = false;
        c.limits.max_queued_per_client = 2;
    };
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| {
        queued_only(c);
        c.tokens = auth::parse_tokens("alice a-secret\nbob b-secret\n").unwrap();
    })
    .await;
    let alice = [("authorization", "Bearer a-secret")];
    let bob = [("authorization", "bearer b-secret")];
    assert_eq!(post_run(&server, &alice, &scene).await.0, 202);
    assert_eq!(post_run(&server, &alice, &scene).await.0, 202);
    let (status, body) = post_run(&server, &alice, &scene).await;
    println!("alice's third run: {status} {}", body["detail"]);
    assert_eq!(status, 429, "{body}");
    assert!(
        body["detail"].as_str().unwrap().contains("per token"),
        "{body}"
    );
    assert_eq!(
        post_run(&server, &bob, &scene).await.0,
        202,
        "bob's own quota"
    );
    server.stop().await;

    for trusted in [true, false] {
        let dir = tempfile::tempdir().unwrap();
        let server = Server::start(dir.path(), |c| {
            queued_only(c);
            if trusted {
                c.trusted_proxies = vec![auth::Cidr::parse("127.0.0.0/8").unwrap()];
            }
        })
        .await;
        let from = |ip: &'static str| [("x-forwarded-for", ip)];
        let a = from("198.51.100.7, 203.0.113.1");
        assert_eq!(post_run(&server, &a, &scene).await.0, 202);
        assert_eq!(post_run(&server, &a, &scene).await.0, 202);
        // The same client with a forged left part: the same quota.
        let forged = from("192.0.2.99, 203.0.113.1");
        let third = post_run(&server, &forged, &scene).await.0;
        let other = post_run(&server, &from("203.0.113.2"), &scene).await.0;
        println!(
            "trusted proxy {trusted}: the same client's third run {third}, another client's {other}"
        );
        assert_eq!(third, 429);
        assert_eq!(other, if trusted { 202 } else { 429 });
        server.stop().await;
    }
}

/// Reference: HMAC-SHA256 links (issue 20, "signed, expiring URLs"), the run file the same
/// run recorded. Measure: statuses, bytes, samples. Tolerance: exact. A link from `POST
/// /v1/runs/{id}/links` reads that run without the token: its record, its MCAP (the same
/// bytes as with the token), a probe's WAV and its WebSocket (the same samples as the file).
/// It does not read another run, list runs, cancel or make links; an altered, expired or
/// malformed one is refused (401, 401, 400). Without tokens the links are the plain paths.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn signed_links_read_one_run_without_the_token_until_they_expire() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |c| c.set_token("s3cret")).await;
    let id = server.submit_id(&lumped_scene(0.02, 20000)).await;
    let other = server.submit_id(&lumped_scene(0.001, 2000)).await;
    for run in [&id, &other] {
        let done = server
            .wait_for(run, Duration::from_secs(60), finished)
            .await;
        assert_eq!(done["state"], "succeeded", "{done}");
    }
    let links = server
        .req(
            reqwest::Method::POST,
            &format!("/v1/runs/{id}/links?expires_in=60"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(links.status(), 200);
    let links: Value = links.json().await.unwrap();
    println!("links: {links}");
    assert_eq!(links["signed"], true);
    let query = links["query"].as_str().unwrap().to_string();
    let plain = |path: &str| {
        let r = server.http.get(server.url(path)).send();
        async move { r.await.unwrap() }
    };
    let result = links["links"]["result"].as_str().unwrap();
    let r = plain(result).await;
    assert_eq!(r.status(), 200);
    let bytes = r.bytes().await.unwrap().to_vec();
    assert_eq!(
        bytes,
        server.download(&id).await,
        "the same file as with the token"
    );
    let record: Value = plain(links["links"]["self"].as_str().unwrap())
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(record["id"].as_str(), Some(id.as_str()));
    let wav = plain(links["links"]["wav"]["near-end"].as_str().unwrap()).await;
    assert_eq!(wav.status(), 200);
    assert_eq!(wav.headers()["content-type"], "audio/wav");
    // A Range request through the link, as Foxglove makes them.
    let part = server
        .http
        .get(server.url(result))
        .header("range", "bytes=0-7")
        .send()
        .await
        .unwrap();
    assert_eq!(part.status(), 206);
    assert_eq!(part.bytes().await.unwrap().as_ref(), &bytes[..8]);

    // The WebSocket, as a browser opens it: the URL only.
    let url = format!(
        "ws://{}{}",
        server.addr,
        links["links"]["probes"].as_str().unwrap()
    );
    let (mut socket, _) = tokio_tungstenite::connect_async(url)
        .await
        .expect("the link's WebSocket");
    let got = read_stream(&mut socket, None).await;
    let streamed: Vec<&Value> = got
        .samples
        .iter()
        .map(|s| &s["probes"]["near-end"])
        .collect();
    let recorded = recorded_probes(&bytes);
    let want: Vec<&Value> = recorded["near-end"].iter().collect();
    println!(
        "link WebSocket: {} samples streamed, {} recorded",
        streamed.len(),
        want.len()
    );
    assert_eq!(streamed, want);
    // Options beside the link's parameters still reach the route.
    let every = format!("ws://{}/v1/runs/{id}/probes?every=10&{query}", server.addr);
    let (mut socket, _) = tokio_tungstenite::connect_async(every).await.unwrap();
    let got = read_stream(&mut socket, None).await;
    assert_eq!(got.samples.len(), want.len().div_ceil(10));

    // What a link does not do.
    let status = |r: reqwest::Response| r.status().as_u16();
    let refused = [
        (
            "another run",
            plain(&format!("/v1/runs/{other}/result.mcap?{query}")).await,
            401,
        ),
        (
            "the listing",
            plain(&format!("/v1/runs?{query}")).await,
            401,
        ),
        (
            "cancel",
            server
                .http
                .post(server.url(&format!("/v1/runs/{id}/cancel?{query}")))
                .send()
                .await
                .unwrap(),
            401,
        ),
        (
            "more links",
            server
                .http
                .post(server.url(&format!("/v1/runs/{id}/links?{query}")))
                .send()
                .await
                .unwrap(),
            401,
        ),
        (
            "a later expiry",
            plain(&format!(
                "/v1/runs/{id}/result.mcap?{}",
                query.replacen("expires=", "expires=9", 1)
            ))
            .await,
            401,
        ),
        (
            "a malformed signature",
            plain(&format!(
                "/v1/runs/{id}/result.mcap?expires=1&key=default&signature=x"
            ))
            .await,
            400,
        ),
        (
            "half a link, with the token",
            server
                .req(reqwest::Method::GET, &format!("/v1/runs/{id}?expires=1"))
                .send()
                .await
                .unwrap(),
            400,
        ),
    ];
    for (what, r, want) in refused {
        let got = status(r);
        println!("{what}: {got}");
        assert_eq!(got, want, "{what}");
    }

    // Expiry.
    let short: Value = server
        .req(
            reqwest::Method::POST,
            &format!("/v1/runs/{id}/links?expires_in=1"),
        )
        .json_answer()
        .await;
    let short = short["links"]["result"].as_str().unwrap().to_string();
    assert_eq!(plain(&short).await.status(), 200);
    tokio::time::sleep(Duration::from_millis(2100)).await;
    let r = plain(&short).await;
    assert_eq!(r.status(), 401);
    let body: Value = r.json().await.unwrap();
    println!("expired: {}", body["detail"]);
    assert!(
        body["detail"].as_str().unwrap().contains("expired"),
        "{body}"
    );
    server.stop().await;

    // Without tokens: plain paths.
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), |_| {}).await;
    let id = server.submit_id(&lumped_scene(0.001, 2000)).await;
    let links: Value = server
        .req(reqwest::Method::POST, &format!("/v1/runs/{id}/links"))
        .json_answer()
        .await;
    assert_eq!(links["signed"], false);
    assert_eq!(
        links["links"]["result"],
        format!("/v1/runs/{id}/result.mcap")
    );
    server.stop().await;
}
