//! The shared run store: a PostgreSQL database that API nodes and workers on many machines
//! use at once (`--database postgres://…`).
//!
//! Claims lock the row they take with `FOR UPDATE SKIP LOCKED`, so concurrent workers never
//! wait on each other and never take the same run. Leases are times on the database's
//! clock (`clock_timestamp()`), so the nodes' clocks need not agree. Schema changes run
//! under an advisory lock: nodes that start together apply each migration once.
//!
//! The `postgres` client blocks on a runtime of its own, which must not run on a thread of
//! the service's async runtime; each connection therefore lives on a thread of its own
//! ([`Pool`]), and callers hand it their statement and wait for the answer, as they wait
//! for SQLite's lock.

use super::{
    Finish, Inserted, Lease, ListFilter, NewRun, Queue, RunRow, RunState, RunStore, StoreError,
    StoreResult,
};
use crate::service::time;
use ::postgres::{Client, GenericClient, Row};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Connections (and their threads) per process.
const POOL_SIZE: usize = 4;

/// The channel inserts and requeues NOTIFY (payload: the queue).
const QUEUED: &str = "sphonic_queued";

/// Each schema version's SQL ([`super::MIGRATIONS`]); `sphonic_migrations` records them.
const MIGRATION_SQL: [&str; 4] = [
    "
CREATE TABLE runs (
    seq BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    id TEXT NOT NULL UNIQUE,
    client TEXT NOT NULL,
    idempotency_key TEXT,
    scene_name TEXT NOT NULL,
    method TEXT NOT NULL,
    queue TEXT NOT NULL,
    backend TEXT NOT NULL,
    backend_used TEXT,
    adapter TEXT,
    state TEXT NOT NULL,
    source TEXT NOT NULL,
    format TEXT NOT NULL,
    estimate TEXT NOT NULL,
    progress TEXT,
    summary TEXT,
    error TEXT,
    divergence TEXT,
    attempt BIGINT NOT NULL DEFAULT 1,
    max_attempts BIGINT NOT NULL DEFAULT 2,
    retry_of TEXT,
    retried_as TEXT,
    created_at TEXT NOT NULL,
    started_at TEXT,
    finished_at TEXT
);
CREATE UNIQUE INDEX runs_idempotency ON runs(client, idempotency_key)
    WHERE idempotency_key IS NOT NULL;
CREATE INDEX runs_queue ON runs(queue, state, seq);
",
    "
ALTER TABLE runs ADD COLUMN worker TEXT;
ALTER TABLE runs ADD COLUMN lease_until BIGINT;
ALTER TABLE runs ADD COLUMN cancel_requested BOOLEAN NOT NULL DEFAULT false;
CREATE INDEX runs_leases ON runs(lease_until) WHERE state = 'running';
",
    "
ALTER TABLE runs ADD COLUMN worker_url TEXT;
",
    "
CREATE INDEX runs_next ON runs(queue, (retry_of IS NULL), seq) WHERE state = 'queued';
",
];

/// The database's clock, unix ms.
const NOW_MS: &str = "(extract(epoch from clock_timestamp()) * 1000)::bigint";

/// An arbitrary key for the migrations' advisory lock ("sphonic" in ASCII).
const MIGRATION_LOCK: i64 = 0x0073_7068_6f6e_6963;

use super::sqlite::COLUMNS;

fn row(r: &Row) -> RunRow {
    macro_rules! get {
        ($i:expr) => {
            r.get($i)
        };
    }
    super::run_row!(get)
}

type Job = Box<dyn FnOnce(&mut Client) -> StoreResult<()> + Send>;

/// A statement for a connection thread, and where to say that it failed.
type Queued = (Job, mpsc::Sender<StoreError>);

/// Where and how to connect: the client's settings and its TLS (`super::tls`).
#[derive(Clone)]
struct Server {
    config: ::postgres::Config,
    tls: tokio_postgres_rustls::MakeRustlsConnect,
}

impl Server {
    fn connect(&self) -> Result<Client, ::postgres::Error> {
        self.config.connect(self.tls.clone())
    }
}

/// Connections on threads of their own, each taking the next statement from one channel.
struct Pool {
    jobs: Mutex<Option<mpsc::Sender<Queued>>>,
}

impl Pool {
    /// `shown`: the server's URL without its password, for errors.
    fn start(config: Server, shown: String) -> Pool {
        let (tx, rx) = mpsc::channel::<Queued>();
        let rx = Arc::new(Mutex::new(rx));
        for i in 0..POOL_SIZE {
            let rx = rx.clone();
            let config = config.clone();
            let shown = shown.clone();
            let mut client: Option<Client> = None;
            let spawned = std::thread::Builder::new()
                .name(format!("postgres-{i}"))
                .spawn(move || {
                    loop {
                        let next = rx.lock().unwrap_or_else(|p| p.into_inner()).recv();
                        let Ok((job, failed)) = next else { return };
                        // A connection the server closed (restart, idle timeout) is opened
                        // again for the next statement.
                        if client.as_ref().is_none_or(|c| c.is_closed()) {
                            client = None;
                            match config.connect() {
                                Ok(c) => client = Some(c),
                                Err(e) => {
                                    let e = StoreError::from(e);
                                    let hint = if e.0.contains("certificate") {
                                        " (sslrootcert=FILE names the CA that signed the \
                                         server's certificate; sslmode=require encrypts \
                                         without checking it)"
                                    } else {
                                        ""
                                    };
                                    let _ = failed.send(StoreError(format!(
                                        "cannot connect to {shown}: {e}{hint}"
                                    )));
                                    continue;
                                }
                            }
                        }
                        let c = client.as_mut().expect("connected above");
                        if let Err(e) = job(c) {
                            let _ = failed.send(e);
                        }
                    }
                });
            if let Err(e) = spawned {
                tracing::error!("cannot start a PostgreSQL connection thread: {e}");
            }
        }
        Pool {
            jobs: Mutex::new(Some(tx)),
        }
    }

    /// Runs `f` on a pooled connection and waits for its answer.
    fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Client) -> StoreResult<T> + Send + 'static,
    ) -> StoreResult<T> {
        let (done_tx, done_rx) = mpsc::channel::<T>();
        let (fail_tx, fail_rx) = mpsc::channel::<StoreError>();
        let job: Job = Box::new(move |c| {
            let v = f(c)?;
            let _ = done_tx.send(v);
            Ok(())
        });
        {
            let jobs = self.jobs.lock().unwrap_or_else(|p| p.into_inner());
            let Some(tx) = jobs.as_ref() else {
                return Err(StoreError("the PostgreSQL store is closed".into()));
            };
            tx.send((job, fail_tx))
                .map_err(|_| StoreError("no PostgreSQL connection thread is running".into()))?;
        }
        // The job's two senders drop when it ends: one of the channels has the answer.
        match done_rx.recv() {
            Ok(v) => Ok(v),
            Err(_) => Err(fail_rx
                .recv()
                .unwrap_or_else(|_| StoreError("the PostgreSQL connection thread died".into()))),
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        // The threads end when the channel closes.
        self.jobs.lock().unwrap_or_else(|p| p.into_inner()).take();
    }
}

/// The PostgreSQL run store.
pub struct PgStore {
    pool: Pool,
    config: Server,
    shown: String,
}

impl PgStore {
    /// Connects (5 s timeout), brings the schema to the last version and opens the pool.
    pub fn connect(url: &str) -> StoreResult<PgStore> {
        let tls = super::tls::parse(url)
            .map_err(|e| StoreError(format!("--database {}: {e}", super::redact_url(url))))?;
        let mut config: ::postgres::Config = tls.url.parse().map_err(|e| {
            StoreError(format!(
                "--database {}: not a PostgreSQL URL: {e}",
                super::redact_url(url)
            ))
        })?;
        if config.get_connect_timeout().is_none() {
            config.connect_timeout(Duration::from_secs(5));
        }
        config.application_name("sphonic");
        let shown = super::redact_url(url);
        let config = Server {
            config,
            tls: tls.connector,
        };
        let pool = Pool::start(config.clone(), shown.clone());
        pool.run(migrate)?;
        Ok(PgStore {
            pool,
            config,
            shown,
        })
    }

    /// Interrupts the running runs `condition` selects (rows locked, skipping any another
    /// node is interrupting now).
    fn interrupt_where(&self, condition: &'static str, reason: &str) -> StoreResult<Vec<String>> {
        let reason = reason.to_string();
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let ids: Vec<String> = tx
                .query(
                    &format!(
                        "SELECT id FROM runs WHERE state = 'running' AND ({condition}) \
                         ORDER BY seq FOR UPDATE SKIP LOCKED"
                    ),
                    &[],
                )?
                .iter()
                .map(|r| r.get(0))
                .collect();
            for id in &ids {
                interrupt_in(&mut tx, id, &reason)?;
            }
            tx.commit()?;
            Ok(ids)
        })
    }
}

/// Applies the migrations the database lacks, under an advisory lock.
fn migrate(client: &mut Client) -> StoreResult<()> {
    let mut tx = client.transaction()?;
    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])?;
    // No NOTICE for the table that is already there.
    tx.batch_execute("SET LOCAL client_min_messages = warning")?;
    tx.batch_execute(
        "CREATE TABLE IF NOT EXISTS sphonic_migrations (
            version BIGINT PRIMARY KEY,
            description TEXT NOT NULL,
            applied_at TIMESTAMPTZ NOT NULL DEFAULT now())",
    )?;
    let at: i64 = tx
        .query_one(
            "SELECT COALESCE(MAX(version), 0) FROM sphonic_migrations",
            &[],
        )?
        .get(0);
    let last = super::MIGRATIONS.last().map_or(0, |m| m.0);
    if at > last {
        return Err(StoreError(format!(
            "the database's schema is at version {at}, newer than this sphonic's {last}: \
             upgrade sphonic"
        )));
    }
    for (sql, (version, description)) in MIGRATION_SQL.iter().zip(super::MIGRATIONS) {
        if version > at {
            tx.batch_execute(sql)?;
            tx.execute(
                "INSERT INTO sphonic_migrations (version, description) VALUES ($1, $2)",
                &[&version, &description],
            )?;
            tracing::info!(version, description, "PostgreSQL store migrated");
        }
    }
    tx.commit()?;
    Ok(())
}

fn interrupt_in(
    tx: &mut impl GenericClient,
    id: &str,
    reason: &str,
) -> Result<Option<String>, ::postgres::Error> {
    let Some(r) = tx.query_opt(
        &format!("SELECT {COLUMNS} FROM runs WHERE id = $1 AND state = 'running' FOR UPDATE"),
        &[&id],
    )?
    else {
        return Ok(None);
    };
    let r = row(&r);
    let now = time::now();
    let retry = (r.attempt < r.max_attempts).then(|| uuid::Uuid::new_v4().to_string());
    tx.execute(
        "UPDATE runs SET state = 'interrupted', error = $2, finished_at = $3, \
         retried_as = $4, worker = NULL, lease_until = NULL, worker_url = NULL \
         WHERE id = $1",
        &[&id, &reason, &now, &retry],
    )?;
    if let Some(new_id) = &retry {
        tx.execute(
            "INSERT INTO runs (id, client, scene_name, method, queue, backend, state, \
             source, format, estimate, attempt, max_attempts, retry_of, created_at) \
             SELECT $2, client, scene_name, method, queue, backend, 'queued', source, \
             format, estimate, attempt + 1, max_attempts, id, $3 FROM runs WHERE id = $1",
            &[&id, new_id, &now],
        )?;
        // Delivered when the transaction commits.
        tx.execute("SELECT pg_notify($1, $2)", &[&QUEUED, &r.queue.as_str()])?;
    }
    Ok(retry)
}

impl RunStore for PgStore {
    fn kind(&self) -> &'static str {
        "postgres"
    }

    fn schema_version(&self) -> StoreResult<i64> {
        self.pool.run(|c| {
            Ok(c.query_one(
                "SELECT COALESCE(MAX(version), 0) FROM sphonic_migrations",
                &[],
            )?
            .get(0))
        })
    }

    fn insert(&self, new: &NewRun) -> StoreResult<Inserted> {
        let new = new.clone();
        self.pool.run(move |c| {
            // ON CONFLICT: two nodes taking the same key at once give one run.
            let inserted = c.query_opt(
                &format!(
                    "INSERT INTO runs (id, client, idempotency_key, scene_name, method, queue, \
                     backend, state, source, format, estimate, max_attempts, created_at) \
                     VALUES ($1, $2, $3, $4, $5, $6, $7, 'queued', $8, $9, $10, $11, $12) \
                     ON CONFLICT (client, idempotency_key) WHERE idempotency_key IS NOT NULL \
                     DO NOTHING RETURNING {COLUMNS}"
                ),
                &[
                    &new.id,
                    &new.client,
                    &new.idempotency_key,
                    &new.scene_name,
                    &new.method,
                    &new.queue.as_str(),
                    &new.backend,
                    &new.source,
                    &new.format,
                    &new.estimate,
                    &new.max_attempts,
                    &time::now(),
                ],
            )?;
            if let Some(r) = inserted {
                c.execute("SELECT pg_notify($1, $2)", &[&QUEUED, &new.queue.as_str()])?;
                return Ok(Inserted::New(row(&r)));
            }
            let r = c.query_one(
                &format!("SELECT {COLUMNS} FROM runs WHERE client = $1 AND idempotency_key = $2"),
                &[&new.client, &new.idempotency_key],
            )?;
            Ok(Inserted::Existing(row(&r)))
        })
    }

    fn get(&self, id: &str) -> StoreResult<Option<RunRow>> {
        let id = id.to_string();
        self.pool.run(move |c| {
            Ok(
                c.query_opt(&format!("SELECT {COLUMNS} FROM runs WHERE id = $1"), &[&id])?
                    .map(|r| row(&r)),
            )
        })
    }

    fn list(&self, f: &ListFilter) -> StoreResult<Vec<RunRow>> {
        let f = f.clone();
        self.pool.run(move |c| {
            let state = f.state.map(|s| s.as_str());
            let rows = c.query(
                &format!(
                    "SELECT {COLUMNS} FROM runs WHERE ($1::text IS NULL OR state = $1) \
                     AND ($2::text IS NULL OR method = $2) \
                     AND ($3::text IS NULL OR scene_name = $3) \
                     AND ($4::bigint IS NULL OR seq < $4) ORDER BY seq DESC LIMIT $5"
                ),
                &[
                    &state,
                    &f.method,
                    &f.scene,
                    &f.before_seq,
                    &(f.limit as i64),
                ],
            )?;
            Ok(rows.iter().map(row).collect())
        })
    }

    fn claim_next(
        &self,
        queue: Queue,
        worker: &str,
        url: Option<&str>,
        lease: Duration,
    ) -> StoreResult<Option<RunRow>> {
        let (worker, url) = (worker.to_string(), url.map(str::to_string));
        let lease = lease.as_millis() as i64;
        self.pool.run(move |c| {
            Ok(c.query_opt(
                &format!(
                    "UPDATE runs SET state = 'running', started_at = $2, worker = $3, \
                     lease_until = {NOW_MS} + $4, cancel_requested = false, worker_url = $5 \
                     WHERE seq = \
                     (SELECT seq FROM runs WHERE queue = $1 AND state = 'queued' \
                      ORDER BY retry_of IS NULL, seq LIMIT 1 FOR UPDATE SKIP LOCKED) \
                     RETURNING {COLUMNS}"
                ),
                &[&queue.as_str(), &time::now(), &worker, &lease, &url],
            )?
            .map(|r| row(&r)))
        })
    }

    fn holder_url(&self, id: &str) -> StoreResult<Option<String>> {
        let id = id.to_string();
        self.pool.run(move |c| {
            Ok(c.query_opt(
                "SELECT worker_url FROM runs WHERE id = $1 AND state = 'running'",
                &[&id],
            )?
            .and_then(|r| r.get(0)))
        })
    }

    fn heartbeat(&self, id: &str, worker: &str, lease: Duration) -> StoreResult<Lease> {
        let (id, worker) = (id.to_string(), worker.to_string());
        let lease = lease.as_millis() as i64;
        self.pool.run(move |c| {
            let r = c.query_opt(
                &format!(
                    "UPDATE runs SET lease_until = {NOW_MS} + $3 WHERE id = $1 AND worker = $2 \
                     AND state = 'running' RETURNING cancel_requested"
                ),
                &[&id, &worker, &lease],
            )?;
            Ok(match r.map(|r| r.get::<_, bool>(0)) {
                None => Lease::Lost,
                Some(true) => Lease::CancelRequested,
                Some(false) => Lease::Held,
            })
        })
    }

    fn request_cancel(&self, id: &str) -> StoreResult<bool> {
        let id = id.to_string();
        self.pool.run(move |c| {
            Ok(c.execute(
                "UPDATE runs SET cancel_requested = true WHERE id = $1 AND state = 'running'",
                &[&id],
            )? == 1)
        })
    }

    fn queue_position(&self, r: &RunRow) -> StoreResult<Option<i64>> {
        if r.state != RunState::Queued {
            return Ok(None);
        }
        let (queue, seq, fresh) = (r.queue, r.seq, r.retry_of.is_none());
        self.pool.run(move |c| {
            // Ahead of it: retries before fresh runs, each in FIFO order (`claim_next`).
            let ahead: i64 = c
                .query_one(
                    "SELECT COUNT(*) FROM runs WHERE queue = $1 AND state = 'queued' AND \
                     ((retry_of IS NULL) < $3 OR ((retry_of IS NULL) = $3 AND seq < $2))",
                    &[&queue.as_str(), &seq, &fresh],
                )?
                .get(0);
            Ok(Some(ahead + 1))
        })
    }

    fn queued_by_client(&self, client: &str) -> StoreResult<i64> {
        let client = client.to_string();
        self.pool.run(move |c| {
            Ok(c.query_one(
                "SELECT COUNT(*) FROM runs WHERE client = $1 AND state = 'queued'",
                &[&client],
            )?
            .get(0))
        })
    }

    fn count_by_state(&self) -> StoreResult<Vec<(RunState, i64)>> {
        let counts: Vec<(String, i64)> = self.pool.run(|c| {
            Ok(
                c.query("SELECT state, COUNT(*) FROM runs GROUP BY state", &[])?
                    .iter()
                    .map(|r| (r.get(0), r.get(1)))
                    .collect(),
            )
        })?;
        Ok(super::every_state(&counts))
    }

    fn queue_depth(&self, queue: Queue) -> StoreResult<i64> {
        self.pool.run(move |c| {
            Ok(c.query_one(
                "SELECT COUNT(*) FROM runs WHERE queue = $1 AND state = 'queued'",
                &[&queue.as_str()],
            )?
            .get(0))
        })
    }

    fn set_progress(&self, id: &str, progress: &str) -> StoreResult<()> {
        let (id, progress) = (id.to_string(), progress.to_string());
        self.pool.run(move |c| {
            c.execute(
                "UPDATE runs SET progress = $2 WHERE id = $1",
                &[&id, &progress],
            )?;
            Ok(())
        })
    }

    fn finish(&self, id: &str, state: RunState, f: &Finish) -> StoreResult<bool> {
        let (id, f) = (id.to_string(), f.clone());
        self.pool.run(move |c| {
            let n = c.execute(
                "UPDATE runs SET state = $2, backend_used = $3, adapter = $4, progress = \
                 COALESCE($5, progress), summary = $6, error = $7, divergence = $8, \
                 finished_at = CASE WHEN $2 = 'running' THEN NULL ELSE $9 END \
                 WHERE id = $1 AND state = 'running'",
                &[
                    &id,
                    &state.as_str(),
                    &f.backend_used,
                    &f.adapter,
                    &f.progress,
                    &f.summary,
                    &f.error,
                    &f.divergence,
                    &time::now(),
                ],
            )?;
            Ok(n == 1)
        })
    }

    fn delete_ended(&self, id: &str) -> StoreResult<bool> {
        let id = id.to_string();
        self.pool.run(move |c| {
            Ok(c.execute(
                "DELETE FROM runs WHERE id = $1 AND state NOT IN ('queued', 'running')",
                &[&id],
            )? == 1)
        })
    }

    fn ended(&self) -> StoreResult<Vec<(String, String)>> {
        self.pool.run(|c| {
            Ok(c.query(
                "SELECT id, COALESCE(finished_at, created_at) AS t FROM runs \
                 WHERE state NOT IN ('queued', 'running') ORDER BY t, seq",
                &[],
            )?
            .iter()
            .map(|r| (r.get(0), r.get(1)))
            .collect())
        })
    }

    fn cancel_queued(&self, id: &str) -> StoreResult<bool> {
        let id = id.to_string();
        self.pool.run(move |c| {
            Ok(c.execute(
                "UPDATE runs SET state = 'cancelled', finished_at = $2 \
                 WHERE id = $1 AND state = 'queued'",
                &[&id, &time::now()],
            )? == 1)
        })
    }

    fn interrupt(&self, id: &str, reason: &str) -> StoreResult<Option<String>> {
        let (id, reason) = (id.to_string(), reason.to_string());
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let retry = interrupt_in(&mut tx, &id, &reason)?;
            tx.commit()?;
            Ok(retry)
        })
    }

    fn reap_expired(&self, reason: &str) -> StoreResult<Vec<String>> {
        // NOW_MS, spelled out: `interrupt_where` takes a constant.
        const EXPIRED: &str =
            "lease_until < (extract(epoch from clock_timestamp()) * 1000)::bigint";
        self.interrupt_where(EXPIRED, reason)
    }

    fn recover(&self, reason: &str) -> StoreResult<Vec<String>> {
        self.reap_expired(reason)
    }

    fn on_queued(
        &self,
        wake: Box<dyn Fn() + Send>,
        stop: Box<dyn Fn() -> bool + Send>,
    ) -> StoreResult<()> {
        let (config, shown) = (self.config.clone(), self.shown.clone());
        std::thread::Builder::new()
            .name("postgres-listen".into())
            .spawn(move || {
                // Workers poll the queue as well (every 250 ms), so a lost connection costs
                // latency, not runs; it is opened again after a pause.
                while !stop() {
                    let mut client = match config.connect() {
                        Ok(c) => c,
                        Err(e) => {
                            tracing::warn!("cannot LISTEN on {shown}: {}", StoreError::from(e));
                            std::thread::sleep(Duration::from_secs(2));
                            continue;
                        }
                    };
                    if let Err(e) = client.batch_execute(&format!("LISTEN {QUEUED}")) {
                        tracing::warn!("cannot LISTEN on {shown}: {}", StoreError::from(e));
                        std::thread::sleep(Duration::from_secs(2));
                        continue;
                    }
                    while !stop() && !client.is_closed() {
                        let mut n = client.notifications();
                        let mut it = n.timeout_iter(Duration::from_millis(200));
                        match ::postgres::fallible_iterator::FallibleIterator::next(&mut it) {
                            Ok(Some(_)) => wake(),
                            Ok(None) => {}
                            Err(_) => break,
                        }
                    }
                }
            })
            .map_err(|e| StoreError(format!("cannot start the LISTEN thread: {e}")))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether this store's connections are encrypted (`pg_stat_ssl`).
    fn encrypted(store: &PgStore) -> bool {
        store
            .pool
            .run(|c| {
                Ok(c.query_one(
                    "SELECT ssl FROM pg_stat_ssl WHERE pid = pg_backend_pid()",
                    &[],
                )?
                .get(0))
            })
            .unwrap()
    }

    fn with(url: &str, params: &str) -> String {
        let sep = if url.contains('?') { '&' } else { '?' };
        format!("{url}{sep}{params}")
    }

    /// Reference: libpq's sslmode table (`store::tls`). Measure: `pg_stat_ssl.ssl` of the
    /// connection, and the error where the certificate does not check out. Tolerance: exact.
    /// The test server (scripts/postgres-up) has a self-signed certificate for 127.0.0.1,
    /// SPHONIC_TEST_DATABASE_CA.
    #[test]
    fn tls_as_sslmode_says() {
        let Some(url) = super::super::test_server() else {
            println!("skipped: SPHONIC_TEST_DATABASE is not set");
            return;
        };
        let open = |params: &str| PgStore::connect(&with(&url, params));
        let plain = open("sslmode=disable").unwrap();
        let default = PgStore::connect(&url).unwrap();
        println!(
            "sslmode=disable: encrypted {}; default (prefer): encrypted {}",
            encrypted(&plain),
            encrypted(&default)
        );
        assert!(!encrypted(&plain));
        let Ok(ca) = std::env::var("SPHONIC_TEST_DATABASE_CA") else {
            // A server without TLS: prefer falls back to plain, require is refused.
            assert!(!encrypted(&default));
            assert!(open("sslmode=require").is_err());
            println!("the test server has no TLS (SPHONIC_TEST_DATABASE_CA is not set)");
            return;
        };
        assert!(encrypted(&default), "prefer takes the server's TLS");
        assert!(encrypted(&open("sslmode=require").unwrap()));
        let full = open(&format!("sslmode=verify-full&sslrootcert={ca}")).unwrap();
        assert!(encrypted(&full));
        // A self-signed certificate is no system root's.
        let err = open("sslmode=verify-full").err().unwrap().to_string();
        println!("verify-full against the system's roots: {err}");
        assert!(err.contains("certificate"), "{err}");
        // verify-ca takes another name for the host; verify-full does not.
        let other_name = url.replace("127.0.0.1", "localhost");
        let ca_only = PgStore::connect(&with(
            &other_name,
            &format!("sslmode=verify-ca&sslrootcert={ca}"),
        ));
        assert!(ca_only.is_ok(), "{:?}", ca_only.err());
        println!("verify-ca and verify-full with the server's CA: encrypted");
    }
}
