//! `GET /v1/runs/{id}/probes`: a run's probe samples over a WebSocket.
//!
//! Each client reads the run's live log with its own cursor (see `sink::live`), so it first
//! gets what was already recorded, then the live stream, with no gap and no duplicate, and
//! the solver never waits for it. Messages are JSON text, each with `seq`:
//!
//! - `start`: the selection (probes, decimation, first seq) and the run's state;
//! - `sample`: one probe frame, `seq` = frame index, `probes.<name>` = the exact JSON of that
//!   probe's `/probes/<name>` MCAP message;
//! - `lagged`: the client fell more than `max_client_lag` frames behind the live head and
//!   skips to `seq`;
//! - `heartbeat`: nothing new for a while (also a WebSocket ping);
//! - `status`: the run ended (`seq` = frames recorded); the server then closes with 1000.
//!
//! Query: `probes=a,b` (default all), `every=n` (frames with seq % n == 0), `from_seq=n`
//! (resume: frames with seq ≥ n). A server shutdown closes with 1001.
//!
//! A server with a token takes it as `Authorization: Bearer`, or, from a browser (which
//! cannot set that header on a WebSocket), as the subprotocol `bearer.<base64url token>`
//! offered beside `sphonic`; the server then answers with `sphonic`.
//!
//! On a shared store a run may be held by a worker in another process (`sphonic worker`).
//! The node the client reached then relays the stream of the holder's own API (its
//! `--advertise` URL, kept with the run's lease): the holder's live log does the replay,
//! `from_seq` and `lagged`, and the relay passes each message on unchanged. Where the holder
//! goes away mid-run the relay goes on from the next frame in the same socket, as for a
//! run no process holds: it waits for the run's end (its lease runs out, another node
//! requeues it) and replays the rest from the run file.

use super::Shared;
use super::error::ApiError;
use super::query::{find_run, int_param, param, query_pairs};
use super::resource::resource;
use super::store::{RunRow, RunState};
use crate::sink::live::{Frame, LiveLog};
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade, close_code};
use axum::extract::{Path, RawQuery, State};
use axum::http::StatusCode;
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use mcap::read::{MessageStream, Options};
use serde_json::json;
use std::fmt::Write;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// A client whose socket takes longer than this to accept one message is dropped.
const WRITE_TIMEOUT: Duration = Duration::from_secs(30);
/// The subprotocol a client may offer (browsers do, to send their token beside it).
pub const SUBPROTOCOL: &str = "sphonic";
/// Frames read from the log per batch.
const BATCH: usize = 512;
/// A reader woken with fewer frames than this waiting lets more gather for [`GATHER`]
/// before it reads. Each wake is one the solver's thread pays for (waking a runtime
/// thread from `LiveLog::push`); a fast run (a lumped tube pushes tens of thousands of
/// frames a second) would otherwise wake its readers for every frame.
const GATHER_FRAMES: u64 = 64;
const GATHER: Duration = Duration::from_millis(2);

/// What one client asked for.
struct Selection {
    /// Indices into the scene's probes, in scene order.
    probes: Vec<usize>,
    names: Vec<String>,
    every: u64,
    from_seq: u64,
}

pub async fn probes(
    State(shared): State<Arc<Shared>>,
    Path(id): Path<String>,
    RawQuery(raw): RawQuery,
    upgrade: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let pairs = query_pairs(raw.as_deref(), &["probes", "every", "from_seq"])?;
    let row = find_run(&shared, &id)?;
    let names = probe_names(&row)?;
    let probes = match param(&pairs, "probes") {
        None => (0..names.len()).collect(),
        Some(list) => list
            .split(',')
            .filter(|s| !s.is_empty())
            .map(|want| {
                // As wav/{probe}: a well-formed name of a probe the run lacks is 404.
                names.iter().position(|n| n == want).ok_or_else(|| {
                    ApiError::not_found(format!(
                        "query parameter `probes`: the scene has no probe `{want}` (it has {})",
                        names.join(", ")
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?,
    };
    let selection = Selection {
        names: probes.iter().map(|&i| names[i].clone()).collect(),
        probes,
        every: int_param(&pairs, "every", 1, 1 << 32)?.unwrap_or(1),
        from_seq: int_param(&pairs, "from_seq", 0, u64::MAX >> 1)?.unwrap_or(0),
    };
    let upgrade = upgrade.map_err(|e| {
        ApiError::new(
            StatusCode::UPGRADE_REQUIRED,
            "websocket-required",
            "WebSocket required",
            format!("this route is a WebSocket; connect with a WebSocket client ({e})"),
        )
    })?;
    // Count the client before the upgrade so concurrent connects cannot overshoot the limit.
    let open = shared.ws_clients.fetch_add(1, Ordering::AcqRel);
    if open >= shared.config.limits.max_websockets {
        shared.ws_clients.fetch_sub(1, Ordering::AcqRel);
        return Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "too-many-websockets",
            "Too many WebSockets",
            format!(
                "this server has {} probe streams open, its limit",
                shared.config.limits.max_websockets
            ),
        )
        .with_header(axum::http::header::RETRY_AFTER, "10"));
    }
    let guard = ClientGuard(shared.clone());
    // A browser, which cannot set `Authorization` on a WebSocket, offers the subprotocols
    // `sphonic` and `bearer.<token>` (see http::authenticate); the answer names `sphonic`.
    Ok(upgrade
        .protocols([SUBPROTOCOL])
        .on_upgrade(move |socket| async move {
            let _guard = guard;
            let id = row.id.clone();
            if let Err(e) = stream(shared, row, selection, socket).await {
                tracing::debug!(run = %id, "probe stream ended: {e}");
            }
        }))
}

struct ClientGuard(Arc<Shared>);

impl Drop for ClientGuard {
    fn drop(&mut self) {
        self.0.ws_clients.fetch_sub(1, Ordering::AcqRel);
    }
}

fn probe_names(row: &RunRow) -> Result<Vec<String>, ApiError> {
    let scene = row
        .scene()
        .map_err(|e| ApiError::internal(format!("stored scene of {}: {e}", row.id)))?;
    Ok(scene.file.probes.iter().map(|p| p.name.clone()).collect())
}

type Sender = futures_util::stream::SplitSink<WebSocket, Message>;

async fn send(tx: &mut Sender, text: String) -> Result<(), String> {
    match tokio::time::timeout(WRITE_TIMEOUT, tx.send(Message::Text(text.into()))).await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(format!("send: {e}")),
        Err(_) => Err("client too slow to read; dropped".into()),
    }
}

async fn close(tx: &mut Sender, code: u16, reason: &'static str) {
    let frame = CloseFrame {
        code,
        reason: Utf8Bytes::from_static(reason),
    };
    let _ =
        tokio::time::timeout(Duration::from_secs(5), tx.send(Message::Close(Some(frame)))).await;
}

fn sample_message(frame: &Frame, sel: &Selection) -> String {
    let mut s = String::with_capacity(64 + 128 * sel.probes.len());
    let _ = write!(
        s,
        "{{\"type\":\"sample\",\"seq\":{},\"t\":{},\"probes\":{{",
        frame.seq,
        serde_json::to_string(&frame.t).expect("a time serialises")
    );
    for (k, (&i, name)) in sel.probes.iter().zip(&sel.names).enumerate() {
        if k > 0 {
            s.push(',');
        }
        s.push_str(&serde_json::to_string(name).expect("a name serialises"));
        s.push(':');
        s.push_str(frame.probes.get(i).map_or("null", |p| p));
    }
    s.push_str("}}");
    s
}

/// The log to stream: the live one, a kept one, or one read back from the run file; waits
/// while the run is queued. `None`: the run ended without recording.
async fn wait_for_log(
    shared: &Arc<Shared>,
    id: &str,
    closing: &mut tokio::sync::watch::Receiver<bool>,
) -> Result<Option<Arc<LiveLog>>, ApiError> {
    loop {
        if let Some(log) = shared.live_log(id) {
            return Ok(Some(log));
        }
        let row = shared
            .store
            .get(id)?
            .ok_or_else(|| ApiError::not_found(id))?;
        if row.state.is_final() {
            let names = probe_names(&row)?;
            let (reader, run) = (shared.clone(), id.to_string());
            let log = tokio::task::spawn_blocking(move || {
                let bytes = reader.files.read(&run).ok().flatten()?;
                replay_log(&bytes, names)
            })
            .await
            .map_err(ApiError::internal)?;
            return Ok(log.map(Arc::new));
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            _ = closing.changed() => return Ok(None),
        }
    }
}

/// A finished run's probe frames, read back from its (possibly truncated) run file.
pub fn replay_log(buf: &[u8], names: Vec<String>) -> Option<LiveLog> {
    let complete = buf.len() >= 16 && buf[buf.len() - 8..] == *mcap::MAGIC;
    let mut options = Options::ValidateChunkCrcs.into();
    if !complete {
        options |= Options::IgnoreEndMagic;
    }
    let mut per_probe: Vec<Vec<(f64, Arc<str>)>> = vec![Vec::new(); names.len()];
    for message in MessageStream::new_with_options(buf, options).ok()? {
        let Ok(m) = message else { break };
        let Some(name) = m.channel.topic.strip_prefix("/probes/") else {
            continue;
        };
        let Some(i) = names.iter().position(|n| n == name) else {
            continue;
        };
        let Ok(text) = std::str::from_utf8(&m.data) else {
            continue;
        };
        let t = serde_json::from_str::<serde_json::Value>(text)
            .ok()
            .and_then(|v| v["t"].as_f64())
            .unwrap_or(f64::NAN);
        per_probe[i].push((t, Arc::from(text)));
    }
    // A file cut short may end mid-frame: keep whole frames only.
    let n = per_probe.iter().map(Vec::len).min().unwrap_or(0);
    let frames = (0..n)
        .map(|k| {
            let t = per_probe.first().map_or(0.0, |p| p[k].0);
            (t, per_probe.iter().map(|p| p[k].1.clone()).collect())
        })
        .collect();
    Some(LiveLog::from_frames(frames))
}

/// How relaying a run held by another process ended.
enum Relay {
    /// The stream is over (the run ended, the client left or this server is stopping).
    Done,
    /// The holder could not be reached; nothing was sent.
    Unreachable,
    /// The holder went away mid-stream; the client has had its `start` and everything
    /// before `next`.
    Lost { next: u64 },
}

/// What a message from another node means for the relay: the next frame the client
/// wants (after a `sample`'s seq, at a `lagged` one's), and whether it is the `status`
/// that ends the stream. Samples (nearly every message) are read by their fixed prefix
/// (`sample_message`), the rest parsed.
fn classify(text: &str) -> (Option<u64>, bool) {
    if let Some(rest) = text.strip_prefix("{\"type\":\"sample\",\"seq\":") {
        let digits = rest
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap_or("");
        return (digits.parse::<u64>().ok().map(|s| s + 1), false);
    }
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
        return (None, false);
    };
    match v["type"].as_str() {
        Some("lagged") => (v["seq"].as_u64(), false),
        Some("status") => (None, true),
        _ => (None, false),
    }
}

/// Relays the probe stream of the process at `url` that holds the run.
async fn relay(
    shared: &Shared,
    url: &str,
    id: &str,
    sel: &Selection,
    tx: &mut Sender,
    gone: &mut tokio::sync::oneshot::Receiver<()>,
    closing: &mut tokio::sync::watch::Receiver<bool>,
) -> Relay {
    use tokio_tungstenite::tungstenite::{self as tg, client::IntoClientRequest};
    let base = url
        .trim_end_matches('/')
        .replacen("https://", "wss://", 1)
        .replacen("http://", "ws://", 1);
    let target = format!(
        "{base}/v1/runs/{id}/probes?probes={}&every={}&from_seq={}",
        sel.names.join(","),
        sel.every,
        sel.from_seq
    );
    let Ok(mut request) = target.as_str().into_client_request() else {
        tracing::warn!(run = %id, url, "the run's holder advertises an unusable URL");
        return Relay::Unreachable;
    };
    if let Some(token) = shared.config.tokens.first()
        && let Ok(v) = format!("Bearer {}", token.secret).parse()
    {
        request.headers_mut().insert("authorization", v);
    }
    let connect = tokio_tungstenite::connect_async(request);
    let mut upstream = match tokio::time::timeout(Duration::from_secs(3), connect).await {
        Ok(Ok((ws, _))) => ws,
        Ok(Err(e)) => {
            tracing::debug!(run = %id, url, "cannot reach the run's holder: {e}");
            return Relay::Unreachable;
        }
        Err(_) => {
            tracing::debug!(run = %id, url, "the run's holder did not answer in 3 s");
            return Relay::Unreachable;
        }
    };
    let mut next = sel.from_seq;
    let mut started = false;
    let mut ended = false;
    loop {
        tokio::select! {
            m = upstream.next() => match m {
                Some(Ok(tg::Message::Text(text))) => {
                    let text = text.as_str();
                    let (seq, status) = classify(text);
                    if let Some(n) = seq {
                        next = n;
                    }
                    started = true;
                    ended |= status;
                    let send = tx.send(Message::Text(text.into()));
                    match tokio::time::timeout(WRITE_TIMEOUT, send).await {
                        Ok(Ok(())) => {}
                        _ => return Relay::Done,
                    }
                }
                Some(Ok(tg::Message::Close(frame))) if ended => {
                    let (code, reason) = frame
                        .map(|f| (u16::from(f.code), f.reason.to_string()))
                        .unwrap_or((close_code::NORMAL, String::new()));
                    let _ = tx
                        .send(Message::Close(Some(CloseFrame { code, reason: reason.into() })))
                        .await;
                    return Relay::Done;
                }
                Some(Ok(_)) => {}
                // Closed without a status (1001 from a stopping holder, a dead socket).
                _ => break,
            },
            _ = &mut *gone => {
                // Completes the close handshake the client began (it waits for the reply).
                let _ = tx.close().await;
                return Relay::Done;
            }
            _ = closing.changed() => {
                close(tx, close_code::AWAY, "server shutting down").await;
                return Relay::Done;
            }
        }
    }
    if !started {
        return Relay::Unreachable;
    }
    tracing::info!(run = %id, url, next, "the run's holder went away mid-stream; following the store");
    Relay::Lost { next }
}

async fn stream(
    shared: Arc<Shared>,
    row: RunRow,
    mut sel: Selection,
    socket: WebSocket,
) -> Result<(), String> {
    let (mut tx, mut rx) = socket.split();
    let mut closing = shared.closing.subscribe();
    // Incoming frames: only Close matters (pongs and text are ignored).
    let (gone_tx, mut gone) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        while let Some(Ok(m)) = rx.next().await {
            if matches!(m, Message::Close(_)) {
                break;
            }
        }
        let _ = gone_tx.send(());
    });
    let mut started = false;
    let remote = if shared.live_log(&row.id).is_none() && row.state == RunState::Running {
        shared
            .store
            .holder_url(&row.id)
            .ok()
            .flatten()
            .filter(|u| Some(u) != shared.config.advertise.as_ref())
    } else {
        None
    };
    if let Some(url) = remote {
        match relay(
            &shared,
            &url,
            &row.id,
            &sel,
            &mut tx,
            &mut gone,
            &mut closing,
        )
        .await
        {
            Relay::Done => return Ok(()),
            Relay::Unreachable => {}
            Relay::Lost { next } => {
                started = true;
                sel.from_seq = next;
            }
        }
    }
    if !started {
        let start = json!({
            "type": "start", "seq": sel.from_seq, "run": row.id, "state": row.state.as_str(),
            "probes": sel.names, "every": sel.every,
        });
        send(&mut tx, start.to_string()).await?;
    }
    let log = match wait_for_log(&shared, &row.id, &mut closing).await {
        Ok(log) => log,
        Err(e) => return Err(e.to_string()),
    };
    let Some(log) = log else {
        if *closing.borrow() {
            close(&mut tx, close_code::AWAY, "server shutting down").await;
            return Ok(());
        }
        return finish(&shared, &row.id, &mut tx, 0).await;
    };
    let mut head_rx = log.subscribe();
    let join_head = log.head().frames;
    let mut cursor = sel.from_seq;
    let every = sel.every;
    let mut heartbeat = tokio::time::interval(shared.config.heartbeat);
    heartbeat.tick().await;
    loop {
        let head = log.head();
        if cursor >= join_head && head.frames.saturating_sub(cursor) > shared.config.max_client_lag
        {
            let skipped = head.frames - cursor;
            cursor = head.frames;
            let msg = json!({"type": "lagged", "seq": cursor, "skipped": skipped});
            send(&mut tx, msg.to_string()).await?;
        }
        let (frames, next) = log.read(cursor, BATCH, |s| s % every == 0);
        if !frames.is_empty() {
            // One flush (one write to the socket) per batch, not per message.
            let batch = async {
                for f in &frames {
                    tx.feed(Message::Text(sample_message(f, &sel).into()))
                        .await?;
                }
                tx.flush().await
            };
            match tokio::time::timeout(WRITE_TIMEOUT, batch).await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return Err(format!("send: {e}")),
                Err(_) => return Err("client too slow to read; dropped".into()),
            }
        }
        cursor = next;
        if !frames.is_empty() {
            heartbeat.reset();
        }
        if cursor < head.frames {
            continue;
        }
        if head.ended {
            // A run cut short by this server's shutdown ends its streams with 1001 (clients
            // reconnect to the restarted server), not with the 1000 of a run that ended.
            if *closing.borrow() {
                close(&mut tx, close_code::AWAY, "server shutting down").await;
                return Ok(());
            }
            return finish(&shared, &row.id, &mut tx, head.frames).await;
        }
        tokio::select! {
            changed = head_rx.changed() => {
                if changed.is_err() {
                    return Ok(());
                }
                // 2 ms gathers 2 000 frames at a million a second, well inside the
                // default `max_client_lag` (8 192); the run's end is sent at once.
                let head = log.head();
                if !head.ended && head.frames.saturating_sub(cursor) < GATHER_FRAMES {
                    tokio::time::sleep(GATHER).await;
                }
            }
            _ = heartbeat.tick() => {
                send(&mut tx, json!({"type": "heartbeat", "seq": cursor}).to_string()).await?;
                let _ = tx.send(Message::Ping(Default::default())).await;
            }
            _ = closing.changed() => {
                close(&mut tx, close_code::AWAY, "server shutting down").await;
                return Ok(());
            }
            _ = &mut gone => {
                // Completes the close handshake the client began (it waits for the reply).
                let _ = tx.close().await;
                return Ok(());
            }
        }
    }
}

async fn finish(shared: &Shared, id: &str, tx: &mut Sender, frames: u64) -> Result<(), String> {
    let run = find_run(shared, id)
        .and_then(|r| resource(shared, &r))
        .map_err(|e| e.to_string())?;
    let msg = json!({"type": "status", "seq": frames, "state": run["state"], "run": run});
    send(tx, msg.to_string()).await?;
    close(tx, close_code::NORMAL, "run ended").await;
    Ok(())
}
