//! The live view for Foxglove: a run's topics served over the Foxglove WebSocket protocol
//! (`foxglove.websocket.v1`) by the `foxglove` crate's server, while the run goes.
//!
//! The channels are the run file's: the same topics, schema names, JSON Schemas, message
//! bytes and log times (simulated ns), encoded once for both (`mcap::Tee`). Foxglove
//! (Open connection → Foxglove WebSocket, `ws://host:port`) then draws `/field` as a point
//! cloud coloured by pressure, plots `/probes/*` and moves `/bodies/*`. A run's channels are
//! advertised when it begins, with the metadata `run` = its id, and closed when it ends;
//! runs that go at the same time (`sphonic serve`'s workers) are served side by side.
//! The protocol has no authentication: the server binds where it is told (loopback by
//! default) and serves whatever runs there.

use super::mcap::TopicWriter;
use super::record::RunSummary;
use foxglove::{
    Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use std::net::SocketAddr;
use std::sync::Arc;

/// A Foxglove WebSocket server that runs' channels are published on.
pub struct FoxgloveLive {
    ctx: Arc<Context>,
    handle: Option<WebSocketServerHandle>,
    addr: SocketAddr,
    /// Channels closing after their messages had time to go out ([`DRAIN`]).
    closing: Closing,
}

type Closing = Arc<std::sync::Mutex<Vec<std::thread::JoinHandle<()>>>>;

/// How long a run's channels stay open after its last message when a client subscribed.
/// The crate sends a client's data (messages) and control (advertise, unadvertise) from two
/// queues in no fixed order, so an unadvertise sent at once can overtake the run's last
/// messages, and a client drops data of a channel it no longer knows. Closing later lets
/// the data queue empty first.
const DRAIN: std::time::Duration = std::time::Duration::from_millis(500);

/// Messages queued per client of `sphonic run --foxglove` (the crate's default, 1024, for
/// `serve`): a client that falls behind a fast run (the lumped triangle publishes 1 240
/// messages in 35 ms) gets them late rather than not at all. A run's messages are mostly
/// probe samples; its few `/field` clouds bound the memory as its run file does.
const RUN_BACKLOG: usize = 1 << 16;

fn server(ctx: &Arc<Context>, addr: SocketAddr) -> WebSocketServer {
    WebSocketServer::new()
        .name(concat!("sphonic ", env!("CARGO_PKG_VERSION")))
        .context(ctx)
        .bind(addr.ip().to_string(), addr.port())
}

impl std::fmt::Debug for FoxgloveLive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FoxgloveLive({})", self.addr)
    }
}

impl FoxgloveLive {
    /// Starts the server from synchronous code (`sphonic run`; the crate runs its own
    /// tokio runtime).
    pub fn start_blocking(addr: SocketAddr) -> Result<FoxgloveLive, String> {
        let ctx = Context::new();
        let handle = server(&ctx, addr)
            .message_backlog_size(RUN_BACKLOG)
            .start_blocking()
            .map_err(|e| format!("cannot start the Foxglove server on {addr}: {e}"))?;
        Ok(FoxgloveLive::from(ctx, handle, addr))
    }

    /// Starts the server on the caller's tokio runtime (`sphonic serve`).
    pub async fn start(addr: SocketAddr) -> Result<FoxgloveLive, String> {
        let ctx = Context::new();
        let handle = server(&ctx, addr)
            .tokio_runtime(&tokio::runtime::Handle::current())
            .start()
            .await
            .map_err(|e| format!("cannot start the Foxglove server on {addr}: {e}"))?;
        Ok(FoxgloveLive::from(ctx, handle, addr))
    }

    fn from(ctx: Arc<Context>, handle: WebSocketServerHandle, addr: SocketAddr) -> FoxgloveLive {
        let addr = SocketAddr::new(addr.ip(), handle.port());
        FoxgloveLive {
            ctx,
            handle: Some(handle),
            addr,
            closing: Closing::default(),
        }
    }

    /// Where it listens (the port chosen, when asked for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The URL to give Foxglove.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Connected Foxglove clients.
    pub fn clients(&self) -> usize {
        self.handle.as_ref().map_or(0, |h| h.client_count())
    }

    /// A writer that publishes one run's topics here, beside its run file
    /// (`McapRecorder::with_live`). With `wait_until`, a channel's first message waits
    /// (until then at the latest) for a client to subscribe to it, so that a client
    /// connected before the run sees every message (`sphonic run --foxglove-wait`).
    pub fn channels(&self, run: &str, wait_until: Option<std::time::Instant>) -> FoxgloveChannels {
        FoxgloveChannels {
            ctx: self.ctx.clone(),
            run: run.to_string(),
            channels: Vec::new(),
            wait_until,
            closing: self.closing.clone(),
        }
    }

    /// Stops the server from synchronous code: clients get what was queued for them (the
    /// run's last messages, then its channels' unadvertise), then a close.
    pub fn stop_blocking(mut self) {
        let closing: Vec<_> = self
            .closing
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .drain(..)
            .collect();
        let closed_late = !closing.is_empty();
        for c in closing {
            let _ = c.join();
        }
        if let Some(h) = self.handle.take() {
            // Stopping drops what the clients' send queues still hold (the unadvertise just
            // sent): give them a moment.
            if closed_late && h.client_count() > 0 {
                std::thread::sleep(std::time::Duration::from_millis(300));
            }
            h.stop().wait_blocking();
        }
    }
}

/// One run's channels on a [`FoxgloveLive`] server.
pub struct FoxgloveChannels {
    ctx: Arc<Context>,
    run: String,
    /// None: a channel the crate refused (logged); the view goes without it, and the run
    /// and its file are not affected.
    channels: Vec<Option<Arc<RawChannel>>>,
    wait_until: Option<std::time::Instant>,
    closing: Closing,
}

impl FoxgloveChannels {
    /// Closes the run's channels: at once where nobody subscribed, else after [`DRAIN`], on
    /// a thread of its own (the solver's thread, a service worker, goes on to its next run;
    /// `stop_blocking` waits for it).
    fn close(&mut self) {
        let channels: Vec<_> = self.channels.drain(..).flatten().collect();
        if !channels.iter().any(|c| c.has_sinks()) {
            channels.iter().for_each(|c| c.close());
            return;
        }
        let later = channels.clone();
        let closer = std::thread::Builder::new()
            .name("foxglove-close".into())
            .spawn(move || {
                std::thread::sleep(DRAIN);
                later.iter().for_each(|c| c.close());
            });
        match closer {
            Ok(t) => {
                let mut closing = self.closing.lock().unwrap_or_else(|p| p.into_inner());
                closing.retain(|t| !t.is_finished());
                closing.push(t);
            }
            Err(e) => {
                tracing::warn!(run = %self.run, "Foxglove channels closed at once: {e}");
                channels.iter().for_each(|c| c.close());
            }
        }
    }
}

impl TopicWriter for FoxgloveChannels {
    fn add_channel(
        &mut self,
        schema_name: &str,
        schema: &'static str,
        topic: &str,
    ) -> Result<usize, String> {
        let channel = self
            .ctx
            .channel_builder(topic)
            .message_encoding("json")
            .schema(Schema::new(schema_name, "jsonschema", schema.as_bytes()))
            .add_metadata("run", &self.run)
            .build_raw()
            .map_err(|e| tracing::warn!(run = %self.run, "Foxglove channel {topic}: {e}"))
            .ok();
        self.channels.push(channel);
        Ok(self.channels.len() - 1)
    }

    fn write(&mut self, channel: usize, t: f64, data: &[u8]) -> Result<(), String> {
        let Some(c) = self.channels.get(channel).and_then(Option::as_ref) else {
            return Ok(());
        };
        if let Some(until) = self.wait_until {
            while !c.has_sinks() && std::time::Instant::now() < until {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        }
        // Nobody subscribed: nothing to send (the crate would drop it anyway).
        if c.has_sinks() {
            c.log_with_meta(
                data,
                PartialMetadata {
                    log_time: Some(crate::math::seconds_to_ns(t)),
                },
            );
        }
        Ok(())
    }

    fn finish(&mut self, _summary: &RunSummary) -> Result<(), String> {
        self.close();
        Ok(())
    }
}

impl Drop for FoxgloveChannels {
    fn drop(&mut self) {
        self.close();
    }
}
