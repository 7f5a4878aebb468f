//! The Foxglove live view (`sphonic serve --foxglove`, `sphonic run --foxglove`) from the
//! outside: a client speaking the Foxglove WebSocket protocol the `foxglove` crate serves
//! (subprotocol `foxglove.sdk.v1`: serverInfo, advertise, subscribe, binary message data).
//!
//! Reference: the run file of the same run. Measure: each received message's bytes against
//! the MCAP message of the same topic and log time; each channel's schema name and schema
//! against the file's. Tolerance: exact. A message published before the client's
//! subscription reached the server is not sent (a live view), so what arrives on a channel
//! must be the file's messages from some point on, with none missing after it.

#![cfg(unix)]

mod common;

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::collections::{BTreeMap, HashMap};
use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// The run file's channels: topic → (schema name, schema, [(log time, bytes)]).
type Recorded = BTreeMap<String, (String, String, Vec<(u64, Vec<u8>)>)>;

fn recorded(path: &std::path::Path) -> Recorded {
    let bytes = std::fs::read(path).unwrap();
    let mut out = Recorded::new();
    for m in mcap::read::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        out.entry(m.channel.topic.clone())
            .or_insert_with(|| {
                (
                    schema.name.clone(),
                    String::from_utf8(schema.data.to_vec()).unwrap(),
                    Vec::new(),
                )
            })
            .2
            .push((m.log_time, m.data.to_vec()));
    }
    out
}

/// What a Foxglove client received of one run: per topic, the advertised schema and the
/// messages (log time, bytes).
#[derive(Default)]
struct Received {
    schemas: BTreeMap<String, (String, String)>,
    messages: BTreeMap<String, Vec<(u64, Vec<u8>)>>,
}

/// Connects to a Foxglove server, subscribes to every channel advertised with metadata
/// `run` = `run` (any run when None, which then must be the only one), and collects until
/// all of them are unadvertised (or, with `close_ends`, the server closes: `sphonic run`
/// stops its server when the run ends, which may beat the unadvertise). `ready` is sent
/// once the server's greeting arrived.
async fn watch(
    url: String,
    run: Option<String>,
    ready: tokio::sync::oneshot::Sender<()>,
    close_ends: bool,
) -> Received {
    let mut request = url.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, response) = tokio_tungstenite::connect_async(request).await.unwrap();
    assert_eq!(
        response.headers()["sec-websocket-protocol"],
        "foxglove.sdk.v1"
    );
    let mut ready = Some(ready);
    let mut topics: HashMap<u64, String> = HashMap::new();
    let mut got = Received::default();
    loop {
        let next = tokio::time::timeout(Duration::from_secs(120), ws.next())
            .await
            .expect("the Foxglove server said nothing for 120 s");
        let m = match next {
            Some(Ok(Message::Close(_))) | Some(Err(_)) | None if close_ends => return got,
            Some(m) => m.unwrap(),
            None => panic!("the Foxglove server closed before the run's channels did"),
        };
        match m {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                match v["op"].as_str().unwrap() {
                    "serverInfo" => {
                        if let Some(r) = ready.take() {
                            let _ = r.send(());
                        }
                    }
                    "advertise" => {
                        let mut subs = Vec::new();
                        for c in v["channels"].as_array().unwrap() {
                            let of_run = c["metadata"]["run"].as_str().map(String::from);
                            if run.is_some() && of_run != run {
                                continue;
                            }
                            let id = c["id"].as_u64().unwrap();
                            let topic = c["topic"].as_str().unwrap().to_string();
                            assert_eq!(c["encoding"], "json", "{c}");
                            assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
                            got.schemas.insert(
                                topic.clone(),
                                (
                                    c["schemaName"].as_str().unwrap().to_string(),
                                    c["schema"].as_str().unwrap().to_string(),
                                ),
                            );
                            topics.insert(id, topic);
                            subs.push(json!({"id": id, "channelId": id}));
                        }
                        if !subs.is_empty() {
                            let sub = json!({"op": "subscribe", "subscriptions": subs});
                            ws.send(Message::Text(sub.to_string().into()))
                                .await
                                .unwrap();
                        }
                    }
                    "unadvertise" => {
                        for id in v["channelIds"].as_array().unwrap() {
                            topics.remove(&id.as_u64().unwrap());
                        }
                        if topics.is_empty() && !got.schemas.is_empty() {
                            return got;
                        }
                    }
                    _ => {}
                }
            }
            Message::Binary(b) => {
                // opcode 1 (message data), subscription id u32, log time u64, payload.
                assert_eq!(b[0], 1, "binary opcode");
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap()) as u64;
                let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
                let topic = topics.get(&sub).expect("a message on a subscribed channel");
                got.messages
                    .entry(topic.clone())
                    .or_default()
                    .push((log_time, b[13..].to_vec()));
            }
            _ => {}
        }
    }
}

/// Checks what a client received against the run file; returns (received, recorded) of
/// `/field` and of all topics.
fn compare(got: &Received, file: &Recorded) -> ((usize, usize), (usize, usize)) {
    assert_eq!(
        got.schemas.keys().collect::<Vec<_>>(),
        file.keys().collect::<Vec<_>>(),
        "advertised topics against the file's"
    );
    let (mut all_got, mut all_rec) = (0, 0);
    let mut field = (0, 0);
    for (topic, (name, schema, messages)) in file {
        assert_eq!(
            &got.schemas[topic],
            &(name.clone(), schema.clone()),
            "{topic}'s schema"
        );
        let received = got.messages.get(topic).map_or(&[][..], |v| &v[..]);
        // The file's messages from the first one received on, in order, byte for byte.
        let start = messages.len() - received.len();
        for (k, (r, m)) in received.iter().zip(&messages[start..]).enumerate() {
            assert_eq!(r.0, m.0, "{topic}: message {k}'s log time");
            assert!(
                r.1 == m.1,
                "{topic}: message at {} ns differs from the file's",
                r.0
            );
        }
        println!(
            "{topic}: {} of {} messages received, equal to the file's",
            received.len(),
            messages.len()
        );
        all_got += received.len();
        all_rec += messages.len();
        if topic == "/field" {
            field = (received.len(), messages.len());
        }
    }
    (field, (all_got, all_rec))
}

fn spawn(args: &[&str]) -> (Child, BufReader<std::process::ChildStdout>) {
    let mut child = common::sphonic()
        .args(args)
        .env("SPHONIC_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("sphonic starts");
    let out = BufReader::new(child.stdout.take().unwrap());
    (child, out)
}

fn url_in(out: &mut BufReader<std::process::ChildStdout>, scheme: &str) -> String {
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    let at = line
        .find(scheme)
        .unwrap_or_else(|| panic!("no {scheme} address in {line:?}"));
    line[at..].split_whitespace().next().unwrap().to_string()
}

/// Must show of issue 19: a Foxglove-protocol client receives `/field` PointCloud messages
/// of a running sph-pulse-2d, submitted to `sphonic serve --foxglove`, whose bytes equal
/// the run file's for the same frames; and every other topic's messages too.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn serve_publishes_a_running_runs_topics_as_its_file_has_them() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().to_str().unwrap();
    let (mut child, mut out) = spawn(&[
        "serve",
        "--bind",
        "127.0.0.1:0",
        "--cpu-workers",
        "1",
        "--data",
        data,
        "--foxglove",
        "127.0.0.1:0",
    ]);
    let fox = url_in(&mut out, "ws://");
    let base = url_in(&mut out, "http://");
    println!("serve at {base}, Foxglove at {fox}");
    let http = reqwest::Client::new();
    let scene = std::fs::read_to_string(common::repo("scenes/sph-pulse-2d.toml")).unwrap();
    // Connected (greeted) before the run starts; subscribed to the run's channels as soon as
    // they are advertised.
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
    let watcher = tokio::spawn(watch(fox, None, ready_tx, false));
    ready_rx.await.unwrap();
    let r = http
        .post(format!("{base}/v1/runs?backend=sph-cpu"))
        .header("content-type", "application/toml")
        .body(scene)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let got = watcher.await.unwrap();
    let run = loop {
        let run: Value = http
            .get(format!("{base}/v1/runs/{id}"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if !matches!(run["state"].as_str(), Some("queued" | "running")) {
            break run;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(run["state"], "succeeded", "{run}");
    let bytes = http
        .get(format!("{base}/v1/runs/{id}/result.mcap"))
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    let path = dir.path().join("downloaded.mcap");
    std::fs::write(&path, &bytes).unwrap();
    let ((field_got, field_rec), (all_got, all_rec)) = compare(&got, &recorded(&path));
    println!(
        "serve --foxglove, sph-pulse-2d: /field {field_got} of {field_rec} PointClouds, all \
         topics {all_got} of {all_rec} messages, each equal to the file's"
    );
    assert_eq!(field_rec, 5, "sph-pulse-2d records 5 field frames");
    // At most the first frame (t = 0, before the subscription arrived) may be missed.
    assert!(
        field_got + 1 >= field_rec,
        "/field: {field_got} of {field_rec}"
    );
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert!(child.wait().unwrap().success());
}

/// `sphonic run --foxglove ADDR --foxglove-wait S` waits for a client and its subscriptions,
/// then serves the run: every message of the lumped triangle's probes, lines and
/// diagnostics arrives, equal to its file's.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn run_waits_for_a_client_and_serves_the_file_topics() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("triangle.mcap");
    let (mut child, mut out) = spawn(&[
        "run",
        "lumped-triangle",
        "--quiet",
        "-o",
        file.to_str().unwrap(),
        "--foxglove",
        "127.0.0.1:0",
        "--foxglove-wait",
        "60",
    ]);
    let fox = url_in(&mut out, "ws://");
    let (ready_tx, _ready_rx) = tokio::sync::oneshot::channel();
    let got = watch(fox, None, ready_tx, true).await;
    assert!(child.wait().unwrap().success());
    let (_, (all_got, all_rec)) = compare(&got, &recorded(&file));
    println!(
        "run --foxglove, lumped-triangle: {all_got} of {all_rec} messages, each equal to the file's"
    );
    // Each channel's first message waited for the subscription: nothing is missing.
    assert_eq!(all_got, all_rec);
}
