//! The simulation service: HTTP API, a run queue with one GPU worker and a pool of CPU
//! workers, live probe streams over WebSocket, MCAP downloads (DESIGN.md "HTTP API").
//!
//! The last stage of the data flow and the only async one. Handlers validate and store;
//! workers (threads, see [`worker`]) claim runs from the [`store`] and drive them through
//! `run::run` with an MCAP recorder and a live log as sinks; WebSocket clients read the
//! live log at their own pace ([`ws`]). [`serve`] takes its own shutdown future, so tests
//! and the CLI (SIGTERM/Ctrl-C) stop it the same way.

pub mod auth;
pub mod bench;
pub mod download;
pub mod error;
pub mod files;
pub mod http;
pub mod query;
pub mod queue_bench;
pub mod resource;
pub mod store;
pub mod time;
pub mod web;
pub mod worker;
pub mod ws;

use crate::sink::live::LiveLog;
use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use store::{Queue, RunState, Store};
use tokio::net::TcpListener;
use tokio::sync::watch;
use worker::{ActiveRun, JobBoard, StopReason};

/// Why a run that a dead process left running ended: its store record's error and its
/// repaired file's `run` metadata.
pub const INTERRUPTED: &str = "the server stopped while the run was running";

/// What the service refuses, so that no request can crash it or run it out of memory.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Request body, bytes.
    pub max_body_bytes: usize,
    /// SPH particles per scene.
    pub max_particles: usize,
    /// Lumped masses per scene.
    pub max_masses: usize,
    /// FDTD grid cells per scene.
    pub max_cells: usize,
    /// Solver steps per scene.
    pub max_steps: u64,
    /// Probe samples per scene (they are held in memory for live streams).
    pub max_probe_samples: u64,
    /// Queued runs per client.
    pub max_queued_per_client: i64,
    /// Open WebSockets, all clients together.
    pub max_websockets: usize,
    /// Estimated solver memory of one run, bytes (default: 80 % of the machine's memory).
    pub max_run_memory: u64,
    /// Estimated wall time of one run, s.
    pub max_run_seconds: f64,
    /// Queued runs, all clients together.
    pub max_queued: i64,
    /// Bytes the data folder's disk keeps free beyond a run's estimated file.
    pub min_free_disk: u64,
    /// Largest estimated run file (uncompressed), bytes: beyond it a scene is too large
    /// (422) whatever the disk holds.
    pub max_run_file: u64,
}

/// Free bytes for an unprivileged writer on the file system holding `path`, if known.
pub fn free_disk(path: &std::path::Path) -> Option<u64> {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
        let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
        // SAFETY: `c` is a NUL-terminated path and `st` a writable statvfs.
        if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
            return None;
        }
        Some(st.f_bavail as u64 * st.f_frsize as u64)
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

/// Why a run's file may not fit: its estimated size against the free space of the run
/// folder's disk less `min_free_disk`; `None` where it fits (or the space is unknown).
pub fn disk_shortfall(shared: &Shared, file_bytes: u64) -> Option<String> {
    let free = free_disk(&shared.runs_dir)?;
    let keep = shared.config.limits.min_free_disk;
    (free < file_bytes.saturating_add(keep)).then(|| {
        use crate::math::human_bytes;
        format!(
            "the run's file may take up to {} and the run folder's disk has {} free, of \
             which this server keeps {} (sphonic serve --min-free-disk)",
            human_bytes(file_bytes),
            human_bytes(free),
            human_bytes(keep)
        )
    })
}

/// The machine's physical memory, bytes (Linux: /proc/meminfo), if known.
pub fn physical_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_body_bytes: 1 << 20,
            max_particles: 20_000_000,
            max_masses: 50_000_000,
            max_cells: 200_000_000,
            max_steps: 100_000_000,
            // About 150 bytes each in memory while the run streams.
            max_probe_samples: 4_000_000,
            max_queued_per_client: 100,
            max_websockets: 256,
            max_run_memory: physical_memory().map_or(16 << 30, |m| m / 5 * 4),
            max_run_seconds: 24.0 * 3600.0,
            max_queued: 1000,
            min_free_disk: 256 << 20,
            max_run_file: 1 << 40,
        }
    }
}

/// What to do with running runs when the server is told to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OnShutdown {
    /// Stop them now; they end `interrupted` and are requeued for the next start.
    Cancel,
    /// Let them finish first (queued runs stay queued).
    Finish,
}

/// Service settings; `Config::new(dir)` gives the embedded defaults.
#[derive(Debug, Clone)]
pub struct Config {
    /// The store (`sphonic.db`, unless `database` is set) and run files (`runs/`) live here.
    pub data_dir: PathBuf,
    /// A PostgreSQL URL: the run store that API nodes and workers share
    /// (`--database`); `None`: the data folder's SQLite file, owned by this process.
    pub database: Option<String>,
    /// A bucket for the run files that every node shares (`--store s3://bucket/prefix`,
    /// `gs://…`, `az://…`); `None`: the data folder's `runs/`. With a bucket, `runs/` is
    /// where this process's workers spool the runs they record.
    pub store: Option<String>,
    /// Bytes of each part of a run file's upload to the bucket (all but the last part:
    /// S3 and GCS refuse less than 5 MiB).
    pub store_part_size: u64,
    /// This process's name in the store's leases (`{host}-{pid}` by default).
    pub node: String,
    /// Run a GPU worker (SPH queue) in this process.
    pub gpu_worker: bool,
    /// How long a claimed run stays held without a heartbeat; heartbeats come every third
    /// of it. A run whose lease runs out is interrupted and requeued by any node.
    pub lease: Duration,
    /// The URL other nodes reach this process's API at (`--advertise`): an API node streams
    /// the probes of a run this process's workers hold from there.
    pub advertise: Option<String>,
    /// When not empty, every request but the open routes must carry `Authorization: Bearer
    /// <secret>` of one of these (or a link one of them signed); a run's quota is its
    /// token's. An API node relaying a stream sends the first.
    pub tokens: Vec<auth::ApiToken>,
    /// Proxies whose `X-Forwarded-For` names the client (`--trusted-proxy`): the quota key
    /// of a server without tokens, and the access log's client.
    pub trusted_proxies: Vec<auth::Cidr>,
    /// Size of the CPU worker pool (0: none in this process).
    pub cpu_workers: usize,
    pub limits: Limits,
    pub on_shutdown: OnShutdown,
    /// Interval of WebSocket heartbeats.
    pub heartbeat: Duration,
    /// Frames a live client may fall behind before it is told `lagged` and skips ahead.
    pub max_client_lag: u64,
    /// How often a running run's progress is written to the store.
    pub progress_write_interval: Duration,
    /// Finished runs whose probe log stays in memory for late WebSocket clients (older ones
    /// are read back from their run files).
    pub kept_logs: usize,
    /// Bytes those kept logs may hold together.
    pub kept_log_bytes: usize,
    /// Host names (the `Host` header, port aside, lower case) the server answers to; `None`:
    /// any. A web page that rebinds its own name to 127.0.0.1 still sends its name here.
    pub allowed_hosts: Option<Vec<String>>,
    /// Web origins (`scheme://host[:port]`) besides the server's own that may submit and
    /// cancel runs, check scenes and read (CORS).
    pub allowed_origins: Vec<String>,
    /// Web origins that may only read (GET, WebSockets); `*`: any origin.
    pub read_origins: Vec<String>,
    /// `/metrics` answers without the token (for a scraper on a trusted network).
    pub open_metrics: bool,
    /// Retention: ended runs (record and file) are deleted this long after they ended.
    pub keep: Option<Duration>,
    /// Retention: the oldest ended runs are deleted while the run files (in the bucket,
    /// with `store`) hold more bytes.
    pub max_disk: Option<u64>,
    /// How often retention sweeps (and once at start-up).
    pub retention_interval: Duration,
    /// How long requests under way (a download) may go on once the service has stopped;
    /// their connections are dropped after it.
    pub shutdown_drain: Duration,
    /// A Foxglove WebSocket server each running run's topics are published on
    /// (`sphonic serve --foxglove`).
    pub foxglove: Option<Arc<crate::sink::foxglove::FoxgloveLive>>,
}

/// The host names a server on a loopback address answers to by default.
pub const LOOPBACK_HOSTS: [&str; 3] = ["localhost", "127.0.0.1", "::1"];

/// The web origins that may read by default: Foxglove's web app, which opens a run's MCAP
/// by URL.
pub const DEFAULT_READ_ORIGINS: [&str; 1] = ["https://app.foxglove.dev"];

impl Config {
    /// One token, named `default` (`sphonic serve --token`).
    pub fn set_token(&mut self, secret: impl Into<String>) {
        self.tokens = vec![auth::ApiToken {
            name: auth::DEFAULT_TOKEN_NAME.to_string(),
            secret: secret.into(),
        }];
    }

    pub fn new(data_dir: impl Into<PathBuf>) -> Config {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        Config {
            data_dir: data_dir.into(),
            database: None,
            store: None,
            store_part_size: 8 << 20,
            node: node_name(),
            gpu_worker: true,
            lease: Duration::from_secs(30),
            advertise: None,
            tokens: Vec::new(),
            trusted_proxies: Vec::new(),
            cpu_workers: cores.saturating_sub(1).max(1),
            limits: Limits::default(),
            on_shutdown: OnShutdown::Cancel,
            heartbeat: Duration::from_secs(15),
            max_client_lag: 8192,
            progress_write_interval: Duration::from_secs(2),
            kept_logs: 16,
            kept_log_bytes: 256 << 20,
            allowed_hosts: Some(LOOPBACK_HOSTS.map(String::from).to_vec()),
            allowed_origins: Vec::new(),
            read_origins: DEFAULT_READ_ORIGINS.map(String::from).to_vec(),
            open_metrics: false,
            keep: None,
            max_disk: None,
            retention_interval: Duration::from_secs(600),
            shutdown_drain: Duration::from_secs(10),
            foxglove: None,
        }
    }
}

/// A server the tests also run against, named by the environment variable `url` (CI starts
/// it); `None` where that is not set, which `require` (set to anything) makes a failure
/// instead of a skip.
pub fn test_server_url(url: &str, require: &str) -> Option<String> {
    let found = std::env::var(url).ok();
    assert!(
        found.is_some() || std::env::var_os(require).is_none(),
        "{require} is set but {url} is not"
    );
    found
}

/// `{host}-{pid}`: which process holds a run, in the store and the logs.
pub fn node_name() -> String {
    format!("{}-{}", host_name(), std::process::id())
}

/// This machine's host name (`localhost` where it has none).
pub fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most `len` bytes into `buf`.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let host = ok
        .then(|| {
            let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
            String::from_utf8_lossy(&buf[..end]).into_owned()
        })
        .filter(|h| !h.is_empty());
    host.unwrap_or_else(|| "localhost".into())
}

/// State shared by handlers and workers.
pub struct Shared {
    pub config: Config,
    pub store: Store,
    /// Where run files live (the data folder's `runs/` or a bucket).
    pub files: Box<dyn files::RunFiles>,
    /// Where this process's workers record (the run files themselves without a bucket).
    pub runs_dir: PathBuf,
    pub board: JobBoard,
    /// Runs a worker is executing, by id.
    active: Mutex<HashMap<String, Arc<ActiveRun>>>,
    /// Probe logs of recently finished runs, oldest first.
    kept: Mutex<VecDeque<(String, Arc<LiveLog>)>>,
    /// POST /v1/runs accepted.
    pub intake_open: AtomicBool,
    /// Workers take no new runs.
    pub stopping: AtomicBool,
    /// Set once WebSockets should close (1001).
    pub closing: watch::Sender<bool>,
    pub ws_clients: AtomicUsize,
    /// Requests to other nodes' APIs (a running run's file from the node recording it).
    pub peers: reqwest::Client,
    pub started: std::time::Instant,
    /// Worker threads still in their loop (the heartbeat outlives them).
    working: AtomicUsize,
}

impl Shared {
    fn activate(&self, run: Arc<ActiveRun>) {
        self.lock_active().insert(run.id.clone(), run);
    }

    /// Moves a finished run's live log to the kept logs, ended.
    fn retire(&self, id: &str) {
        let Some(run) = self.lock_active().remove(id) else {
            return;
        };
        run.live.end();
        let mut kept = self.kept.lock().unwrap_or_else(|p| p.into_inner());
        kept.push_back((id.to_string(), run.live.clone()));
        let total =
            |k: &VecDeque<(String, Arc<LiveLog>)>| k.iter().map(|(_, l)| l.bytes()).sum::<usize>();
        while kept.len() > self.config.kept_logs
            || (kept.len() > 1 && total(&kept) > self.config.kept_log_bytes)
        {
            kept.pop_front();
        }
    }

    /// Deletes a run that has ended: its record, its run file and its kept probe log.
    /// False when there is no such run, or it has not ended (a worker still holds it).
    pub fn delete_run(&self, id: &str) -> anyhow::Result<bool> {
        if self.active(id).is_some() || !self.store.delete_ended(id)? {
            return Ok(false);
        }
        self.kept
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .retain(|(k, _)| k != id);
        if let Err(e) = self.files.delete(id) {
            tracing::warn!(run = %id, error = %e, "deleted run's file not removed")
        }
        Ok(true)
    }

    /// The retention sweep (`Config::keep`, `Config::max_disk`): ended runs that ended
    /// longer ago than `keep`, then the earliest ended while the run files hold more than
    /// `max_disk` bytes. Returns the runs deleted.
    pub fn sweep(&self) -> anyhow::Result<Vec<String>> {
        let mut deleted = Vec::new();
        let ended = self.store.ended()?;
        let cutoff = self
            .config
            .keep
            .map(|keep| time::format_unix_ms(time::now_ms() - keep.as_millis() as i64));
        let mut left = Vec::new();
        for (id, at) in ended {
            if cutoff.as_ref().is_some_and(|c| at.as_str() < c.as_str()) {
                if self.delete_run(&id)? {
                    deleted.push(id);
                }
            } else {
                left.push(id);
            }
        }
        if let Some(max) = self.config.max_disk {
            let sizes = self.files.sizes().map_err(|e| anyhow::anyhow!(e))?;
            let mut total: u64 = sizes.values().sum();
            for id in left {
                if total <= max {
                    break;
                }
                let bytes = sizes.get(&id).copied().unwrap_or(0);
                if self.delete_run(&id)? {
                    total = total.saturating_sub(bytes);
                    deleted.push(id);
                }
            }
        }
        if !deleted.is_empty() {
            tracing::info!(runs = ?deleted, "retention deleted ended runs");
        }
        Ok(deleted)
    }

    fn lock_active(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<ActiveRun>>> {
        self.active.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn active(&self, id: &str) -> Option<Arc<ActiveRun>> {
        self.lock_active().get(id).cloned()
    }

    pub fn active_runs(&self) -> Vec<Arc<ActiveRun>> {
        self.lock_active().values().cloned().collect()
    }

    /// The probe log of a running or recently finished run.
    pub fn live_log(&self, id: &str) -> Option<Arc<LiveLog>> {
        if let Some(a) = self.active(id) {
            return Some(a.live.clone());
        }
        let kept = self.kept.lock().unwrap_or_else(|p| p.into_inner());
        kept.iter().find(|(k, _)| k == id).map(|(_, l)| l.clone())
    }
}

/// What the store knows of a run that a dead process left running, as its file's `run`
/// metadata (`sink::repair` adds what the file's messages say: steps, simulated time).
fn interrupted_run_metadata(row: &store::RunRow) -> std::collections::BTreeMap<String, String> {
    let mut run = std::collections::BTreeMap::new();
    let mut put = |k: &str, v: String| {
        run.insert(k.to_string(), v);
    };
    put("method", row.method.clone());
    put(
        "backend",
        row.backend_used
            .clone()
            .unwrap_or_else(|| row.backend.clone()),
    );
    put(
        "adapter",
        row.adapter.clone().unwrap_or_else(|| "unknown".into()),
    );
    put("outcome", RunState::Interrupted.as_str().to_string());
    put("outcome_detail", INTERRUPTED.to_string());
    let progress: Option<serde_json::Value> = row
        .progress
        .as_deref()
        .and_then(|p| serde_json::from_str(p).ok());
    if let Some(elapsed) = progress.as_ref().and_then(|p| p["elapsed"].as_f64()) {
        put("wall_time_s", format!("{elapsed:.6}"));
    }
    run
}

/// Rewrites the files of interrupted runs up to their last complete chunk, with summary
/// and footer, so that standard MCAP readers take them (their writer died in an open
/// chunk).
fn repair_files(store: &Store, files: &dyn files::RunFiles, ids: &[String]) {
    for id in ids {
        let run = match store.get(id) {
            Ok(Some(row)) => interrupted_run_metadata(&row),
            _ => Default::default(),
        };
        match files.repair(id, &run) {
            Ok(Some(kept)) => tracing::info!(
                run = %id,
                messages = kept.messages,
                chunks = kept.chunks,
                bytes_before = kept.bytes_before,
                bytes_after = kept.bytes_after,
                stopped_at = %kept.stopped_at,
                "interrupted run's file repaired"
            ),
            Ok(None) => {}
            Err(e) => {
                tracing::error!(run = %id, error = %e, "interrupted run's file not repaired")
            }
        }
    }
}

/// Why a run whose lease ran out ended.
pub const LEASE_EXPIRED: &str =
    "the worker running it stopped renewing its lease (it died or lost the database)";

/// The reaper thread of a shared store: every half lease, runs whose lease ran out are
/// interrupted (requeued where they have attempts left) and their files repaired.
fn reaper(shared: Arc<Shared>) {
    let every = (shared.config.lease / 2).max(Duration::from_millis(50));
    while !shared.stopping.load(Ordering::Acquire) {
        match shared.store.reap_expired(LEASE_EXPIRED) {
            Ok(ids) if !ids.is_empty() => {
                tracing::warn!(runs = ?ids, "runs whose lease ran out are marked interrupted");
                repair_files(&shared.store, &*shared.files, &ids);
                shared.board.notify();
            }
            Ok(_) => {}
            Err(e) => tracing::error!("store: cannot look for expired leases: {e}"),
        }
        sleep_unless(every, || shared.stopping.load(Ordering::Acquire));
    }
}

/// Sleeps `d`, waking early (within 20 ms) once `done` says so: the service's threads
/// wait this way so that a stop does not wait out their interval.
pub(crate) fn sleep_unless(d: Duration, done: impl Fn() -> bool) {
    let until = std::time::Instant::now() + d;
    while !done() {
        let left = until.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return;
        }
        std::thread::sleep(left.min(Duration::from_millis(20)));
    }
}

/// The retention thread: a sweep at start-up, then one every `retention_interval`, until
/// the service stops.
fn retention(shared: Arc<Shared>) {
    loop {
        if let Err(e) = shared.sweep() {
            tracing::error!(error = %e, "retention sweep failed");
        }
        let stopping = || shared.stopping.load(Ordering::Acquire);
        sleep_unless(shared.config.retention_interval, stopping);
        if stopping() {
            return;
        }
    }
}

/// A started service: its shared state and worker threads.
pub struct Service {
    pub shared: Arc<Shared>,
    workers: Vec<std::thread::JoinHandle<()>>,
}

impl Service {
    /// Opens the store, recovers runs a dead process left running, starts the workers.
    pub fn start(config: Config) -> anyhow::Result<Service> {
        let runs_dir = config.data_dir.join("runs");
        std::fs::create_dir_all(&runs_dir)
            .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", runs_dir.display()))?;
        let store =
            Store::open(config.database.as_deref(), &config.data_dir).map_err(|e| match &config
                .database
            {
                // The error names the (redacted) URL itself.
                Some(_) => anyhow::anyhow!("cannot open the store: {e}"),
                None => anyhow::anyhow!(
                    "cannot open the store {}: {e}",
                    config.data_dir.join("sphonic.db").display()
                ),
            })?;
        let files = files::open(config.store.as_deref(), &runs_dir, config.store_part_size)
            .map_err(|e| anyhow::anyhow!(e))?;
        let recovered = store.recover(INTERRUPTED)?;
        if !recovered.is_empty() {
            tracing::warn!(
                runs = ?recovered,
                "runs left running by an earlier process are marked interrupted"
            );
        }
        repair_files(&store, &*files, &recovered);
        let cpu_workers = config.cpu_workers;
        let shared = Arc::new(Shared {
            config,
            store,
            files,
            runs_dir,
            board: JobBoard::default(),
            active: Mutex::new(HashMap::new()),
            kept: Mutex::new(VecDeque::new()),
            intake_open: AtomicBool::new(true),
            stopping: AtomicBool::new(false),
            closing: watch::Sender::new(false),
            ws_clients: AtomicUsize::new(0),
            peers: reqwest::Client::builder()
                .connect_timeout(std::time::Duration::from_secs(3))
                .no_proxy()
                .build()
                .map_err(|e| anyhow::anyhow!("cannot make an HTTP client: {e}"))?,
            started: std::time::Instant::now(),
            working: AtomicUsize::new(0),
        });
        let mut workers = Vec::new();
        let gpu = shared
            .config
            .gpu_worker
            .then(|| ("gpu-worker".to_string(), Queue::Gpu));
        let queues = gpu
            .into_iter()
            .chain((0..cpu_workers).map(|i| (format!("cpu-worker-{i}"), Queue::Cpu)));
        for (name, queue) in queues {
            let s = shared.clone();
            shared.working.fetch_add(1, Ordering::AcqRel);
            workers.push(
                std::thread::Builder::new()
                    .name(name)
                    .spawn(move || worker::work(s, queue))?,
            );
        }
        if !workers.is_empty() {
            // Runs queued by other processes wake the workers at once.
            let (wake, stop) = (shared.clone(), shared.clone());
            shared.store.on_queued(
                Box::new(move || wake.board.notify()),
                Box::new(move || stop.stopping.load(Ordering::Acquire)),
            )?;
            let s = shared.clone();
            workers.push(
                std::thread::Builder::new()
                    .name("heartbeat".into())
                    .spawn(move || worker::heartbeat(s))?,
            );
        }
        // A shared store's runs may be held by workers elsewhere: every node looks for
        // leases that ran out, not only at start-up.
        if shared.store.kind() != "sqlite" {
            let s = shared.clone();
            workers.push(
                std::thread::Builder::new()
                    .name("reaper".into())
                    .spawn(move || reaper(s))?,
            );
        }
        if shared.config.keep.is_some() || shared.config.max_disk.is_some() {
            let s = shared.clone();
            workers.push(
                std::thread::Builder::new()
                    .name("retention".into())
                    .spawn(move || retention(s))?,
            );
        }
        Ok(Service { shared, workers })
    }

    /// Stops intake, stops or drains running runs (per `on_shutdown`), closes WebSockets
    /// with 1001 and waits for the workers.
    pub async fn stop(self) {
        let shared = self.shared.clone();
        shared.intake_open.store(false, Ordering::Release);
        shared.stopping.store(true, Ordering::Release);
        if shared.config.on_shutdown == OnShutdown::Cancel {
            // Streams close with 1001 first: the runs they follow are being cut short.
            shared.closing.send_replace(true);
            for run in shared.active_runs() {
                run.stop(StopReason::Shutdown);
            }
        }
        shared.board.notify();
        let workers = self.workers;
        let _ = tokio::task::spawn_blocking(move || {
            for w in workers {
                let _ = w.join();
            }
        })
        .await;
        shared.closing.send_replace(true);
    }
}

/// The async runtime of the service. Its threads run at a lower CPU priority than the
/// worker threads (Unix nice +10), so on a busy machine serving HTTP and WebSockets yields
/// to the solvers: a run's speed does not depend on how many clients watch it.
pub fn runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .on_thread_start(lower_priority)
        .build()
}

fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority with who = 0 changes only the calling thread's nice value.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, 10);
    }
}

/// Serves the API on `listener` until `shutdown` resolves, then stops cleanly: no new runs,
/// running runs stopped or finished, WebSockets closed with 1001, workers joined.
pub async fn serve(
    listener: TcpListener,
    config: Config,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let drain = config.shutdown_drain;
    let service = Service::start(config)?;
    let app = http::router(service.shared.clone());
    let (stopped_tx, stopped_rx) = watch::channel(false);
    let stopper = tokio::spawn(async move {
        shutdown.await;
        tracing::info!("shutting down");
        service.stop().await;
        let _ = stopped_tx.send(true);
    });
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };
    let server = axum::serve(
        listener,
        app.into_make_service_with_connect_info::<SocketAddr>(),
    )
    .with_graceful_shutdown(stopped(stopped_rx.clone()));
    // Requests under way may finish, for `drain`: a client that stalls a download does not
    // hold the process up.
    tokio::select! {
        served = server => served?,
        _ = async {
            stopped(stopped_rx).await;
            tokio::time::sleep(drain).await;
        } => tracing::warn!(
            "connections still open {} s after the service stopped are dropped",
            drain.as_secs_f64()
        ),
    }
    stopper.await?;
    Ok(())
}
