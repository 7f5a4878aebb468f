//! The run store: every run and the queue, behind one trait with two implementations.
//!
//! - [`sqlite`] (the embedded default): one SQLite file in the data folder (WAL, so a killed
//!   process loses nothing it committed). One process owns it: at start-up every run it
//!   finds `running` was left by a dead process.
//! - [`postgres`] (`--database postgres://…`): one database shared by API nodes and
//!   `sphonic worker` processes on many machines. Claims take the row with
//!   `FOR UPDATE SKIP LOCKED`; the claimer holds a lease that its node's heartbeat renews;
//!   a run whose lease ran out (its worker died or lost the database) is interrupted and
//!   requeued by whichever node sees it first, with the same retry rules as a restart.
//!
//! The queue is the `runs` table itself: a worker claims the oldest queued run of its queue
//! (retries of interrupted runs first) and marks it running in one statement. Both
//! schemas are versioned: [`MIGRATIONS`] lists each version's change, applied in order
//! once (SQLite: `PRAGMA user_version`; PostgreSQL: the `sphonic_migrations` table).

pub mod postgres;
pub mod sqlite;
pub mod tls;

use crate::scene::{Format, Scene, SceneError};
use serde::Serialize;
use std::time::Duration;

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    Queued,
    Running,
    Succeeded,
    Failed,
    Diverged,
    Cancelled,
    /// A crash or shutdown cut the run short; its partial run file is kept.
    Interrupted,
}

impl RunState {
    pub const ALL: [RunState; 7] = [
        RunState::Queued,
        RunState::Running,
        RunState::Succeeded,
        RunState::Failed,
        RunState::Diverged,
        RunState::Cancelled,
        RunState::Interrupted,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            RunState::Queued => "queued",
            RunState::Running => "running",
            RunState::Succeeded => "succeeded",
            RunState::Failed => "failed",
            RunState::Diverged => "diverged",
            RunState::Cancelled => "cancelled",
            RunState::Interrupted => "interrupted",
        }
    }

    pub fn parse(s: &str) -> Option<RunState> {
        RunState::ALL.into_iter().find(|x| x.as_str() == s)
    }

    /// No further change will come.
    pub fn is_final(self) -> bool {
        !matches!(self, RunState::Queued | RunState::Running)
    }
}

/// Which workers take a run: the one GPU worker (SPH) or the CPU pool (lumped, FDTD).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Queue {
    Gpu,
    Cpu,
}

impl Queue {
    pub fn as_str(self) -> &'static str {
        match self {
            Queue::Gpu => "gpu",
            Queue::Cpu => "cpu",
        }
    }

    pub(crate) fn parse(s: &str) -> Queue {
        if s == "gpu" { Queue::Gpu } else { Queue::Cpu }
    }
}

/// One run as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// Insertion order: FIFO position and list cursor.
    pub seq: i64,
    pub id: String,
    pub client: String,
    pub idempotency_key: Option<String>,
    pub scene_name: String,
    pub method: String,
    pub queue: Queue,
    /// Backend asked for (`auto`, `sph-cpu`, …).
    pub backend: String,
    /// Backend and adapter that ran it.
    pub backend_used: Option<String>,
    pub adapter: Option<String>,
    pub state: RunState,
    /// The scene text as submitted.
    pub source: String,
    /// `json` or `toml`.
    pub format: String,
    /// Cost estimate at submission (JSON).
    pub estimate: String,
    /// Last progress (JSON), written at the end and now and then while running.
    pub progress: Option<String>,
    /// Run summary (JSON), when finished.
    pub summary: Option<String>,
    pub error: Option<String>,
    /// Divergence diagnosis (JSON), when diverged.
    pub divergence: Option<String>,
    pub attempt: i64,
    pub max_attempts: i64,
    pub retry_of: Option<String>,
    pub retried_as: Option<String>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// A cancel was asked for while it ran (the holding worker stops it at its next
    /// heartbeat).
    pub cancel_requested: bool,
}

/// A [`RunRow`] from a row whose columns come in `sqlite::COLUMNS` order (both stores
/// select them so); `$get!(i)` reads column `i` in the store's own way.
macro_rules! run_row {
    ($get:ident) => {{
        let state: String = $get!(10);
        let queue: String = $get!(6);
        $crate::service::store::RunRow {
            seq: $get!(0),
            id: $get!(1),
            client: $get!(2),
            idempotency_key: $get!(3),
            scene_name: $get!(4),
            method: $get!(5),
            queue: $crate::service::store::Queue::parse(&queue),
            backend: $get!(7),
            backend_used: $get!(8),
            adapter: $get!(9),
            state: $crate::service::store::RunState::parse(&state)
                .unwrap_or($crate::service::store::RunState::Failed),
            source: $get!(11),
            format: $get!(12),
            estimate: $get!(13),
            progress: $get!(14),
            summary: $get!(15),
            error: $get!(16),
            divergence: $get!(17),
            attempt: $get!(18),
            max_attempts: $get!(19),
            retry_of: $get!(20),
            retried_as: $get!(21),
            created_at: $get!(22),
            started_at: $get!(23),
            finished_at: $get!(24),
            cancel_requested: $get!(25),
        }
    }};
}
pub(crate) use run_row;

impl RunRow {
    /// The stored scene, parsed and validated again.
    pub fn scene(&self) -> Result<Scene, SceneError> {
        let format = if self.format == "json" {
            Format::Json
        } else {
            Format::Toml
        };
        Scene::parse(&self.source, format)
    }
}

/// How a scene's format is stored.
pub fn format_name(format: Format) -> &'static str {
    match format {
        Format::Json => "json",
        Format::Toml => "toml",
    }
}

/// What a submission stores.
#[derive(Debug, Clone)]
pub struct NewRun {
    pub id: String,
    pub client: String,
    pub idempotency_key: Option<String>,
    pub scene_name: String,
    pub method: String,
    pub queue: Queue,
    pub backend: String,
    pub source: String,
    pub format: String,
    pub estimate: String,
    pub max_attempts: i64,
}

/// How a run ended, for [`RunStore::finish`].
#[derive(Debug, Clone, Default)]
pub struct Finish {
    pub backend_used: Option<String>,
    pub adapter: Option<String>,
    pub progress: Option<String>,
    pub summary: Option<String>,
    pub error: Option<String>,
    pub divergence: Option<String>,
}

/// List filters.
#[derive(Debug, Clone, Default)]
pub struct ListFilter {
    pub state: Option<RunState>,
    pub method: Option<String>,
    pub scene: Option<String>,
    /// Only runs with `seq` below this (the cursor: newest first).
    pub before_seq: Option<i64>,
    pub limit: usize,
}

/// Outcome of an insert.
pub enum Inserted {
    New(RunRow),
    /// The client already submitted with this idempotency key.
    Existing(RunRow),
}

/// A store operation that failed: the database's own message.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct StoreError(pub String);

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        StoreError(e.to_string())
    }
}

impl From<::postgres::Error> for StoreError {
    fn from(e: ::postgres::Error) -> Self {
        // The server's message and detail where it sent one, not only "db error".
        if let Some(db) = e.as_db_error() {
            return StoreError(format!("{}: {}", db.severity(), db.message()));
        }
        // "error connecting to server" says little without its cause (refused, timed out).
        let mut text = e.to_string();
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            text.push_str(&format!(": {s}"));
            source = s.source();
        }
        StoreError(text)
    }
}

pub type StoreResult<T> = Result<T, StoreError>;

/// What a heartbeat found for a run its worker holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lease {
    /// Renewed: the worker still holds the run.
    Held,
    /// Renewed, and someone asked for the run to be cancelled.
    CancelRequested,
    /// The worker no longer holds the run (its lease ran out and another node requeued it,
    /// or it was deleted): stop without recording anything.
    Lost,
}

/// The schema versions, oldest first: (version, what it adds). Each backend holds the SQL
/// of each version; a database is brought to the last one at open.
pub const MIGRATIONS: [(i64, &str); 4] = [
    (1, "runs: records and queue"),
    (2, "leases: worker, lease_until (ms), cancel_requested"),
    (3, "worker_url: where other nodes stream a running run from"),
    (
        4,
        "runs_next: the queued runs in claim order, so a claim reads one index entry",
    ),
];

/// The store's operations. Every method is one statement or one transaction, so any
/// number of threads and processes may call them at once.
pub trait RunStore: Send + Sync {
    /// `sqlite` or `postgres`.
    fn kind(&self) -> &'static str;

    /// The schema version the database is at.
    fn schema_version(&self) -> StoreResult<i64>;

    /// Stores a new queued run, or returns the client's earlier run with the same key.
    fn insert(&self, new: &NewRun) -> StoreResult<Inserted>;

    fn get(&self, id: &str) -> StoreResult<Option<RunRow>>;

    /// Runs newest first, filtered.
    fn list(&self, f: &ListFilter) -> StoreResult<Vec<RunRow>>;

    /// Takes the next queued run of `queue` and marks it running, held by `worker` for
    /// `lease`: the oldest retry of an interrupted run first (it had waited its turn once
    /// already), else the oldest run. `url`: where the worker's process serves the API,
    /// for other nodes' probe streams.
    fn claim_next(
        &self,
        queue: Queue,
        worker: &str,
        url: Option<&str>,
        lease: Duration,
    ) -> StoreResult<Option<RunRow>>;

    /// Where the process holding a running run serves the API (`None`: not running, or
    /// its process serves none).
    fn holder_url(&self, id: &str) -> StoreResult<Option<String>>;

    /// Renews `worker`'s lease on a running run and says whether a cancel was asked for.
    fn heartbeat(&self, id: &str, worker: &str, lease: Duration) -> StoreResult<Lease>;

    /// Asks the worker holding a running run to cancel it (seen at its next heartbeat);
    /// false when the run is not running.
    fn request_cancel(&self, id: &str) -> StoreResult<bool>;

    /// Places in the queue: 1 for the next run to start.
    fn queue_position(&self, r: &RunRow) -> StoreResult<Option<i64>>;

    fn queued_by_client(&self, client: &str) -> StoreResult<i64>;

    /// Runs per state, every state listed.
    fn count_by_state(&self) -> StoreResult<Vec<(RunState, i64)>>;

    fn queue_depth(&self, queue: Queue) -> StoreResult<i64>;

    fn set_progress(&self, id: &str, progress: &str) -> StoreResult<()>;

    /// Records a running run's end; false when the run was no longer running (a node
    /// requeued it after its lease ran out), so nothing was written.
    fn finish(&self, id: &str, state: RunState, f: &Finish) -> StoreResult<bool>;

    /// Deletes the record of a run that has ended; false when there is no such run or it
    /// is still queued or running.
    fn delete_ended(&self, id: &str) -> StoreResult<bool>;

    /// Runs that have ended, the earliest end first: (id, finished_at).
    fn ended(&self) -> StoreResult<Vec<(String, String)>>;

    /// Cancels a run that is still queued; false when it was not queued.
    fn cancel_queued(&self, id: &str) -> StoreResult<bool>;

    /// Marks a running run interrupted and, when it has attempts left, queues a new
    /// attempt of the same scene. Returns the new attempt's id.
    fn interrupt(&self, id: &str, reason: &str) -> StoreResult<Option<String>>;

    /// Runs whose lease ran out are interrupted (and requeued where they have attempts
    /// left). Returns their ids.
    fn reap_expired(&self, reason: &str) -> StoreResult<Vec<String>>;

    /// At start-up: the runs no live worker holds are interrupted and requeued. SQLite's
    /// one process held them all; PostgreSQL's are those whose lease ran out.
    fn recover(&self, reason: &str) -> StoreResult<Vec<String>>;

    /// Calls `wake` whenever another process queues a run (PostgreSQL: LISTEN on the
    /// channel every insert and requeue NOTIFYs), from a thread of its own, until `stop`
    /// returns true. SQLite has no other process: nothing to do.
    fn on_queued(
        &self,
        wake: Box<dyn Fn() + Send>,
        stop: Box<dyn Fn() -> bool + Send>,
    ) -> StoreResult<()>;
}

/// The store a service opens: `--database` (a PostgreSQL URL) or the data folder's
/// SQLite file.
pub struct Store(Box<dyn RunStore>);

impl std::ops::Deref for Store {
    type Target = dyn RunStore;
    fn deref(&self) -> &Self::Target {
        self.0.as_ref()
    }
}

impl Store {
    /// The embedded store: an SQLite file.
    pub fn open_sqlite(path: &std::path::Path) -> StoreResult<Store> {
        Ok(Store(Box::new(sqlite::SqliteStore::open(path)?)))
    }

    pub fn open_in_memory() -> StoreResult<Store> {
        Ok(Store(Box::new(sqlite::SqliteStore::open_in_memory()?)))
    }

    /// A PostgreSQL database by URL (`postgres://user@host:port/db`, libpq's
    /// `key=value` form also taken).
    pub fn open_postgres(url: &str) -> StoreResult<Store> {
        Ok(Store(Box::new(postgres::PgStore::connect(url)?)))
    }

    /// `database` when given (it must be a PostgreSQL URL), else `sphonic.db` in `data_dir`.
    pub fn open(database: Option<&str>, data_dir: &std::path::Path) -> StoreResult<Store> {
        match database {
            Some(url) if url.starts_with("postgres://") || url.starts_with("postgresql://") => {
                Store::open_postgres(url)
            }
            Some(other) => Err(StoreError(format!(
                "--database takes a PostgreSQL URL (postgres://user@host/db), not `{}`; \
                 leave it out for the data folder's SQLite file",
                redact_url(other)
            ))),
            None => Store::open_sqlite(&data_dir.join("sphonic.db")),
        }
    }
}

/// A database URL without its password, for messages and logs.
pub fn redact_url(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        // libpq's `key=value` form.
        return url
            .split_whitespace()
            .map(|kv| match kv.split_once('=') {
                Some(("password", _)) => "password=***".to_string(),
                _ => kv.to_string(),
            })
            .collect::<Vec<_>>()
            .join(" ");
    };
    match rest.split_once('@') {
        Some((auth, host)) => {
            let user = auth.split(':').next().unwrap_or("");
            if auth.contains(':') {
                format!("{scheme}://{user}:***@{host}")
            } else {
                format!("{scheme}://{user}@{host}")
            }
        }
        None => url.to_string(),
    }
}

/// Counts per state name as a list over every state (0 where none).
fn every_state(counts: &[(String, i64)]) -> Vec<(RunState, i64)> {
    RunState::ALL
        .iter()
        .map(|s| {
            let n = counts
                .iter()
                .find(|(name, _)| name == s.as_str())
                .map_or(0, |c| c.1);
            (*s, n)
        })
        .collect()
}

/// A fresh, empty schema in the PostgreSQL database `url` names, and a URL whose
/// connections use it: each test (and each `sphonic serve` test server) gets its own.
/// Callable from any thread, async runtime or not (the client runs on a thread of its own).
pub fn fresh_postgres_schema(url: &str, name: &str) -> StoreResult<String> {
    let name: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    std::thread::scope(|s| {
        s.spawn(|| -> StoreResult<()> {
            let mut client = ::postgres::Client::connect(url, ::postgres::NoTls)?;
            client.batch_execute(&format!(
                "SET client_min_messages = warning; \
                 DROP SCHEMA IF EXISTS {name} CASCADE; CREATE SCHEMA {name}"
            ))?;
            Ok(())
        })
        .join()
        .unwrap_or_else(|_| Err(StoreError("the PostgreSQL client panicked".into())))
    })?;
    let sep = if url.contains('?') { '&' } else { '?' };
    Ok(format!("{url}{sep}options=-c%20search_path%3D{name}"))
}

/// The PostgreSQL server the tests also run against: SPHONIC_TEST_DATABASE (CI starts one
/// with scripts/postgres-up); `None` where it is not set, which SPHONIC_REQUIRE_POSTGRES=1
/// makes a failure instead of a skip.
pub fn test_server() -> Option<String> {
    super::test_server_url("SPHONIC_TEST_DATABASE", "SPHONIC_REQUIRE_POSTGRES")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn new_run(id: &str, queue: Queue, key: Option<&str>) -> NewRun {
        NewRun {
            id: id.into(),
            client: "c".into(),
            idempotency_key: key.map(Into::into),
            scene_name: "s".into(),
            method: "lumped".into(),
            queue,
            backend: "auto".into(),
            source: "x".into(),
            format: "toml".into(),
            estimate: "{}".into(),
            max_attempts: 2,
        }
    }

    const LEASE: Duration = Duration::from_secs(30);

    /// The same test on SQLite (in memory) and, where SPHONIC_TEST_DATABASE names a
    /// PostgreSQL server (CI starts one: scripts/postgres-up), on a fresh schema there.
    /// SPHONIC_REQUIRE_POSTGRES=1 makes a missing server a failure, not a skip.
    fn each_store(test: &str, f: impl Fn(&Store)) {
        f(&Store::open_in_memory().unwrap());
        match test_server() {
            Some(url) => {
                let url = fresh_postgres_schema(&url, &format!("unit_{test}")).unwrap();
                let store = Store::open_postgres(&url).unwrap();
                assert_eq!(store.kind(), "postgres");
                f(&store);
            }
            None => eprintln!("{test}: PostgreSQL skipped (no SPHONIC_TEST_DATABASE)"),
        }
    }

    #[test]
    fn fifo_claims_per_queue_and_positions() {
        each_store("fifo", |s| {
            for (id, q) in [("a", Queue::Gpu), ("b", Queue::Cpu), ("c", Queue::Gpu)] {
                s.insert(&new_run(id, q, None)).unwrap();
            }
            let c = s.get("c").unwrap().unwrap();
            assert_eq!(s.queue_position(&c).unwrap(), Some(2));
            assert_eq!(
                s.claim_next(Queue::Gpu, "w", None, LEASE)
                    .unwrap()
                    .unwrap()
                    .id,
                "a"
            );
            assert_eq!(s.queue_position(&c).unwrap(), Some(1));
            assert_eq!(
                s.claim_next(Queue::Gpu, "w", None, LEASE)
                    .unwrap()
                    .unwrap()
                    .id,
                "c"
            );
            assert!(
                s.claim_next(Queue::Gpu, "w", None, LEASE)
                    .unwrap()
                    .is_none()
            );
            assert_eq!(
                s.claim_next(Queue::Cpu, "w", None, LEASE)
                    .unwrap()
                    .unwrap()
                    .id,
                "b"
            );
            assert_eq!(s.schema_version().unwrap(), MIGRATIONS.last().unwrap().0);
        });
    }

    #[test]
    fn idempotency_key_returns_the_first_run() {
        each_store("idempotency", |s| {
            assert!(matches!(
                s.insert(&new_run("a", Queue::Cpu, Some("k"))).unwrap(),
                Inserted::New(_)
            ));
            match s.insert(&new_run("b", Queue::Cpu, Some("k"))).unwrap() {
                Inserted::Existing(r) => assert_eq!(r.id, "a"),
                Inserted::New(_) => panic!("a second run was made for the same key"),
            }
        });
    }

    #[test]
    fn recovery_interrupts_and_requeues_once() {
        each_store("recovery", |s| {
            s.insert(&new_run("a", Queue::Cpu, None)).unwrap();
            // A lease already run out: what a dead worker leaves, on either store.
            s.claim_next(Queue::Cpu, "w", None, Duration::ZERO).unwrap();
            std::thread::sleep(Duration::from_millis(5));
            // Queued while `a` ran: its retry still goes first (it had waited its turn).
            s.insert(&new_run("b", Queue::Cpu, None)).unwrap();
            assert_eq!(s.recover("died").unwrap(), ["a"]);
            let a = s.get("a").unwrap().unwrap();
            assert_eq!(a.state, RunState::Interrupted);
            assert_eq!(a.error.as_deref(), Some("died"));
            let retry = s.get(a.retried_as.as_deref().unwrap()).unwrap().unwrap();
            assert_eq!((retry.state, retry.attempt), (RunState::Queued, 2));
            let b = s.get("b").unwrap().unwrap();
            assert_eq!(s.queue_position(&retry).unwrap(), Some(1));
            assert_eq!(s.queue_position(&b).unwrap(), Some(2));
            // The second attempt dies too: no third.
            let r2 = s
                .claim_next(Queue::Cpu, "w", None, Duration::ZERO)
                .unwrap()
                .unwrap();
            assert_eq!(r2.id, retry.id);
            std::thread::sleep(Duration::from_millis(5));
            s.recover("died").unwrap();
            let r = s.get(&retry.id).unwrap().unwrap();
            assert_eq!(r.state, RunState::Interrupted);
            assert_eq!(r.retried_as, None);
            assert_eq!(
                s.claim_next(Queue::Cpu, "w", None, LEASE)
                    .unwrap()
                    .unwrap()
                    .id,
                "b"
            );
        });
    }

    #[test]
    fn leases_renew_expire_and_carry_cancel_requests() {
        each_store("leases", |s| {
            for id in ["a", "b"] {
                s.insert(&new_run(id, Queue::Gpu, None)).unwrap();
            }
            let short = Duration::from_millis(300);
            s.claim_next(Queue::Gpu, "w1", None, short)
                .unwrap()
                .unwrap();
            s.claim_next(Queue::Gpu, "w2", None, short)
                .unwrap()
                .unwrap();
            // Someone else's lease is not renewed by a heartbeat that names the wrong worker.
            assert_eq!(s.heartbeat("a", "w2", short).unwrap(), Lease::Lost);
            assert!(s.request_cancel("b").unwrap());
            assert!(!s.request_cancel("nope").unwrap());
            // w1 keeps renewing `a`; w2 goes silent.
            for _ in 0..4 {
                std::thread::sleep(Duration::from_millis(120));
                assert_eq!(s.heartbeat("a", "w1", short).unwrap(), Lease::Held);
            }
            assert_eq!(s.reap_expired("expired").unwrap(), ["b"]);
            assert!(s.reap_expired("expired").unwrap().is_empty());
            let b = s.get("b").unwrap().unwrap();
            assert_eq!(b.state, RunState::Interrupted);
            // w2 comes back: its lease is gone and its late end is refused.
            assert_eq!(s.heartbeat("b", "w2", short).unwrap(), Lease::Lost);
            assert!(
                !s.finish("b", RunState::Succeeded, &Finish::default())
                    .unwrap()
            );
            assert_eq!(s.get("b").unwrap().unwrap().state, RunState::Interrupted);
            // The retry is claimed with a fresh cancel flag; `a` ends normally.
            assert_eq!(s.holder_url("a").unwrap(), None);
            let retry = s
                .claim_next(Queue::Gpu, "w3", Some("http://w3:9"), LEASE)
                .unwrap()
                .unwrap();
            assert_eq!(
                s.holder_url(&retry.id).unwrap().as_deref(),
                Some("http://w3:9")
            );
            assert_eq!(retry.retry_of.as_deref(), Some("b"));
            assert_eq!(s.heartbeat(&retry.id, "w3", LEASE).unwrap(), Lease::Held);
            assert!(s.request_cancel(&retry.id).unwrap());
            assert_eq!(
                s.heartbeat(&retry.id, "w3", LEASE).unwrap(),
                Lease::CancelRequested
            );
            assert!(
                s.finish("a", RunState::Succeeded, &Finish::default())
                    .unwrap()
            );
            assert_eq!(s.heartbeat("a", "w1", short).unwrap(), Lease::Lost);
        });
    }

    #[test]
    fn concurrent_claims_take_each_run_once() {
        each_store("concurrent", |s| {
            for i in 0..40 {
                s.insert(&new_run(&format!("r{i:02}"), Queue::Cpu, None))
                    .unwrap();
            }
            let taken = std::sync::Mutex::new(Vec::new());
            std::thread::scope(|scope| {
                for w in 0..4 {
                    let taken = &taken;
                    scope.spawn(move || {
                        while let Some(r) = s
                            .claim_next(Queue::Cpu, &format!("w{w}"), None, LEASE)
                            .unwrap()
                        {
                            taken.lock().unwrap().push(r.id);
                        }
                    });
                }
            });
            let mut taken = taken.into_inner().unwrap();
            taken.sort();
            let expected: Vec<String> = (0..40).map(|i| format!("r{i:02}")).collect();
            assert_eq!(taken, expected);
        });
    }

    #[test]
    fn a_version_1_sqlite_file_migrates_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sphonic.db");
        {
            let conn = rusqlite::Connection::open(&path).unwrap();
            conn.execute_batch(sqlite::MIGRATION_SQL[0]).unwrap();
            conn.pragma_update(None, "user_version", 1).unwrap();
            conn.execute(
                "INSERT INTO runs (id, client, scene_name, method, queue, backend, state, \
                 source, format, estimate, created_at) VALUES ('old', 'c', 's', 'lumped', \
                 'cpu', 'auto', 'succeeded', 'x', 'toml', '{}', 't')",
                [],
            )
            .unwrap();
        }
        let s = Store::open_sqlite(&path).unwrap();
        let last = MIGRATIONS.last().unwrap().0;
        assert_eq!(s.schema_version().unwrap(), last);
        assert_eq!(s.get("old").unwrap().unwrap().state, RunState::Succeeded);
        drop(s);
        // Opening again applies nothing twice.
        assert_eq!(
            Store::open_sqlite(&path).unwrap().schema_version().unwrap(),
            last
        );
    }

    #[test]
    fn only_postgres_urls_are_taken_as_a_database() {
        let dir = tempfile::tempdir().unwrap();
        let e = Store::open(Some("mysql://u:secret@h/db"), dir.path())
            .err()
            .unwrap();
        assert!(e.0.contains("PostgreSQL URL"), "{e}");
        assert!(!e.0.contains("secret"), "the password is shown: {e}");
        assert_eq!(
            redact_url("postgres://u:pw@h:5/d"),
            "postgres://u:***@h:5/d"
        );
        assert_eq!(
            redact_url("host=h password=pw dbname=d"),
            "host=h password=*** dbname=d"
        );
    }
}
