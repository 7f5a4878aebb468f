//! `sphonic bench --method service`: does a run slow down when many clients stream it?
//!
//! Starts the service on a loopback port, runs one scene with no clients and with N probe
//! WebSockets open (N − 1 reading everything, one that never reads), alternating, and
//! compares the runs' solver steps per second. The clients run in this process, so on a
//! small machine they compete with the solver for cores: the figure is an upper bound of
//! the cost of serving them.

use super::http::{Submission, submit};
use super::store::RunState;
use super::{Config, Service, http};
use crate::scene::{Format, Scene};
use crate::sim::Backend;
use futures_util::StreamExt;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// What the benchmark measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LiveClientsBench {
    pub scene: String,
    pub clients: usize,
    /// Clients that never read.
    pub idle_clients: usize,
    pub repeats: usize,
    /// Probe frames per run.
    pub frames: u64,
    pub steps: u64,
    pub baseline_steps_per_second: Vec<f64>,
    pub loaded_steps_per_second: Vec<f64>,
    /// median(loaded) / median(baseline).
    pub ratio: f64,
    /// Sample messages the reading clients received, per run, all clients together.
    pub messages_delivered: Vec<u64>,
    /// `lagged` notices sent to the reading clients, per run.
    pub lagged_notices: Vec<u64>,
}

pub(crate) fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Runs the benchmark on `scene` (validated already).
pub async fn bench_live_clients(
    scene: &Scene,
    clients: usize,
    repeats: usize,
) -> anyhow::Result<LiveClientsBench> {
    let text = scene
        .source
        .as_ref()
        .map(|s| s.text.clone())
        .ok_or_else(|| anyhow::anyhow!("the scene has no source text"))?;
    let format = match scene.source.as_ref().map(|s| s.media_type) {
        Some("application/json") => Format::Json,
        _ => Format::Toml,
    };
    let dir = std::env::temp_dir().join(format!("sphonic-bench-{}", uuid::Uuid::new_v4()));
    let mut config = Config::new(&dir);
    config.cpu_workers = 1;
    config.limits.max_websockets = clients + 8;
    let service = Service::start(config)?;
    let shared = service.shared.clone();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let addr = listener.local_addr()?;
    let app = http::router(shared.clone());
    let server = tokio::spawn(async move {
        axum::serve(
            listener,
            app.into_make_service_with_connect_info::<SocketAddr>(),
        )
        .await
    });
    let mut out = LiveClientsBench {
        scene: scene.name.clone(),
        clients,
        idle_clients: usize::from(clients > 0),
        repeats,
        frames: 0,
        steps: 0,
        baseline_steps_per_second: Vec::new(),
        loaded_steps_per_second: Vec::new(),
        ratio: f64::NAN,
        messages_delivered: Vec::new(),
        lagged_notices: Vec::new(),
    };
    let result = async {
        for _ in 0..repeats {
            for loaded in [false, true] {
                let scene = Scene::parse(&text, format)?;
                let (row, _) = submit(
                    &shared,
                    Submission {
                        scene,
                        format,
                        text: text.clone(),
                        backend: Backend::Auto,
                        max_attempts: 1,
                        client: "bench".into(),
                        idempotency_key: None,
                    },
                )
                .map_err(|e| anyhow::anyhow!("{e}"))?;
                let mut readers = Vec::new();
                let mut idle = None;
                if loaded {
                    let url = format!("ws://{addr}/v1/runs/{}/probes", row.id);
                    let (ws, _) = tokio_tungstenite::connect_async(&url).await?;
                    idle = Some(ws);
                    for _ in 1..clients {
                        let (ws, _) = tokio_tungstenite::connect_async(&url).await?;
                        readers.push(tokio::spawn(read_all(ws)));
                    }
                }
                let t0 = Instant::now();
                let done = loop {
                    let r = shared.store.get(&row.id)?.expect("run exists");
                    if r.state.is_final() {
                        break r;
                    }
                    anyhow::ensure!(
                        t0.elapsed() < Duration::from_secs(600),
                        "benchmark run took over 10 minutes"
                    );
                    tokio::time::sleep(Duration::from_millis(20)).await;
                };
                anyhow::ensure!(
                    done.state == RunState::Succeeded,
                    "benchmark run ended {}: {}",
                    done.state.as_str(),
                    done.error.unwrap_or_default()
                );
                let summary: serde_json::Value =
                    serde_json::from_str(done.summary.as_deref().unwrap_or("{}"))?;
                let steps = summary["steps"].as_u64().unwrap_or(0);
                let wall = summary["wall_seconds"].as_f64().unwrap_or(f64::NAN);
                out.steps = steps;
                out.frames = summary["probe_samples"].as_u64().unwrap_or(0);
                let rate = steps as f64 / wall;
                if loaded {
                    out.loaded_steps_per_second.push(rate);
                    let (mut delivered, mut lagged) = (0, 0);
                    for r in readers {
                        let (d, l) = r.await?;
                        delivered += d;
                        lagged += l;
                    }
                    out.messages_delivered.push(delivered);
                    out.lagged_notices.push(lagged);
                    drop(idle);
                } else {
                    out.baseline_steps_per_second.push(rate);
                }
            }
        }
        anyhow::Ok(())
    }
    .await;
    server.abort();
    service.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
    result?;
    out.ratio = median(&out.loaded_steps_per_second) / median(&out.baseline_steps_per_second);
    Ok(out)
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Reads a stream to its end: (sample messages, lagged notices).
async fn read_all(mut ws: Ws) -> (u64, u64) {
    let (mut samples, mut lagged) = (0, 0);
    while let Some(Ok(m)) = ws.next().await {
        if let tokio_tungstenite::tungstenite::Message::Text(t) = m {
            if t.starts_with("{\"type\":\"sample\"") {
                samples += 1;
            } else if t.contains("\"type\":\"lagged\"") {
                lagged += 1;
            }
        }
    }
    (samples, lagged)
}
