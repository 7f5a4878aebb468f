//! The run store: every run and the queue, in one SQLite file (WAL, so a killed process
//! loses nothing it committed).
//!
//! The queue is the `runs` table itself: a worker claims the oldest queued run of its queue
//! in one `UPDATE … RETURNING`, the same lease a PostgreSQL store would take with
//! `FOR UPDATE SKIP LOCKED` (DESIGN.md "Scale beyond one machine"), so nothing here assumes
//! one process owns the queue.

use super::time;
use crate::scene::{Format, Scene, SceneError};
use rusqlite::{Connection, OptionalExtension, Row, params};
use serde::Serialize;
use std::path::Path;
use std::sync::Mutex;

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

    fn parse(s: &str) -> Queue {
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
}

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

/// How a run ended, for [`Store::finish`].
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

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS runs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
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
    attempt INTEGER NOT NULL DEFAULT 1,
    max_attempts INTEGER NOT NULL DEFAULT 2,
    retry_of TEXT,
    retried_as TEXT,
    created_at TEXT NOT NULL,
    started_at TEXT,
    finished_at TEXT
);
CREATE UNIQUE INDEX IF NOT EXISTS runs_idempotency ON runs(client, idempotency_key)
    WHERE idempotency_key IS NOT NULL;
CREATE INDEX IF NOT EXISTS runs_queue ON runs(queue, state, seq);
PRAGMA user_version = 1;
";

const COLUMNS: &str = "seq, id, client, idempotency_key, scene_name, method, queue, backend, \
    backend_used, adapter, state, source, format, estimate, progress, summary, error, \
    divergence, attempt, max_attempts, retry_of, retried_as, created_at, started_at, finished_at";

fn row(r: &Row) -> rusqlite::Result<RunRow> {
    let state: String = r.get(10)?;
    let queue: String = r.get(6)?;
    Ok(RunRow {
        seq: r.get(0)?,
        id: r.get(1)?,
        client: r.get(2)?,
        idempotency_key: r.get(3)?,
        scene_name: r.get(4)?,
        method: r.get(5)?,
        queue: Queue::parse(&queue),
        backend: r.get(7)?,
        backend_used: r.get(8)?,
        adapter: r.get(9)?,
        state: RunState::parse(&state).unwrap_or(RunState::Failed),
        source: r.get(11)?,
        format: r.get(12)?,
        estimate: r.get(13)?,
        progress: r.get(14)?,
        summary: r.get(15)?,
        error: r.get(16)?,
        divergence: r.get(17)?,
        attempt: r.get(18)?,
        max_attempts: r.get(19)?,
        retry_of: r.get(20)?,
        retried_as: r.get(21)?,
        created_at: r.get(22)?,
        started_at: r.get(23)?,
        finished_at: r.get(24)?,
    })
}

/// Outcome of an insert.
pub enum Inserted {
    New(RunRow),
    /// The client already submitted with this idempotency key.
    Existing(RunRow),
}

/// The SQLite run store.
pub struct Store {
    conn: Mutex<Connection>,
}

impl Store {
    pub fn open(path: &Path) -> rusqlite::Result<Store> {
        let conn = Connection::open(path)?;
        Store::init(conn)
    }

    pub fn open_in_memory() -> rusqlite::Result<Store> {
        Store::init(Connection::open_in_memory()?)
    }

    fn init(conn: Connection) -> rusqlite::Result<Store> {
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        conn.execute_batch(SCHEMA)?;
        Ok(Store {
            conn: Mutex::new(conn),
        })
    }

    fn conn(&self) -> std::sync::MutexGuard<'_, Connection> {
        // A panic while holding the lock leaves SQLite consistent (every change is a
        // statement or a transaction), so a poisoned lock is still usable.
        self.conn.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Stores a new queued run, or returns the client's earlier run with the same key.
    pub fn insert(&self, new: &NewRun) -> rusqlite::Result<Inserted> {
        let conn = self.conn();
        if let Some(key) = &new.idempotency_key {
            let existing = conn
                .query_row(
                    &format!(
                        "SELECT {COLUMNS} FROM runs WHERE client = ?1 AND idempotency_key = ?2"
                    ),
                    params![new.client, key],
                    row,
                )
                .optional()?;
            if let Some(r) = existing {
                return Ok(Inserted::Existing(r));
            }
        }
        conn.execute(
            "INSERT INTO runs (id, client, idempotency_key, scene_name, method, queue, backend, \
             state, source, format, estimate, max_attempts, created_at) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, 'queued', ?8, ?9, ?10, ?11, ?12)",
            params![
                new.id,
                new.client,
                new.idempotency_key,
                new.scene_name,
                new.method,
                new.queue.as_str(),
                new.backend,
                new.source,
                new.format,
                new.estimate,
                new.max_attempts,
                time::now()
            ],
        )?;
        drop(conn);
        Ok(Inserted::New(self.get(&new.id)?.expect("just inserted")))
    }

    pub fn get(&self, id: &str) -> rusqlite::Result<Option<RunRow>> {
        self.conn()
            .query_row(
                &format!("SELECT {COLUMNS} FROM runs WHERE id = ?1"),
                params![id],
                row,
            )
            .optional()
    }

    /// Runs newest first, filtered.
    pub fn list(&self, f: &ListFilter) -> rusqlite::Result<Vec<RunRow>> {
        let conn = self.conn();
        let mut stmt = conn.prepare(&format!(
            "SELECT {COLUMNS} FROM runs WHERE (?1 IS NULL OR state = ?1) \
             AND (?2 IS NULL OR method = ?2) AND (?3 IS NULL OR scene_name = ?3) \
             AND (?4 IS NULL OR seq < ?4) ORDER BY seq DESC LIMIT ?5"
        ))?;
        stmt.query_map(
            params![
                f.state.map(|s| s.as_str()),
                f.method,
                f.scene,
                f.before_seq,
                f.limit as i64
            ],
            row,
        )?
        .collect()
    }

    /// Takes the next queued run of `queue` and marks it running: the oldest retry of an
    /// interrupted run first (it had waited its turn once already), else the oldest run.
    pub fn claim_next(&self, queue: Queue) -> rusqlite::Result<Option<RunRow>> {
        self.conn()
            .query_row(
                &format!(
                    "UPDATE runs SET state = 'running', started_at = ?2 WHERE seq = \
                     (SELECT seq FROM runs WHERE queue = ?1 AND state = 'queued' \
                      ORDER BY retry_of IS NULL, seq LIMIT 1) RETURNING {COLUMNS}"
                ),
                params![queue.as_str(), time::now()],
                row,
            )
            .optional()
    }

    /// Places in the queue: 1 for the next run to start.
    pub fn queue_position(&self, r: &RunRow) -> rusqlite::Result<Option<i64>> {
        if r.state != RunState::Queued {
            return Ok(None);
        }
        // Ahead of it: retries before fresh runs, each in FIFO order (`claim_next`).
        let ahead: i64 = self.conn().query_row(
            "SELECT COUNT(*) FROM runs WHERE queue = ?1 AND state = 'queued' AND \
             ((retry_of IS NULL) < ?3 OR ((retry_of IS NULL) = ?3 AND seq < ?2))",
            params![r.queue.as_str(), r.seq, r.retry_of.is_none()],
            |x| x.get(0),
        )?;
        Ok(Some(ahead + 1))
    }

    pub fn queued_by_client(&self, client: &str) -> rusqlite::Result<i64> {
        self.conn().query_row(
            "SELECT COUNT(*) FROM runs WHERE client = ?1 AND state = 'queued'",
            params![client],
            |x| x.get(0),
        )
    }

    /// Runs per state.
    pub fn count_by_state(&self) -> rusqlite::Result<Vec<(RunState, i64)>> {
        let conn = self.conn();
        let mut stmt = conn.prepare("SELECT state, COUNT(*) FROM runs GROUP BY state")?;
        let counts: Vec<(String, i64)> = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<rusqlite::Result<_>>()?;
        Ok(RunState::ALL
            .iter()
            .map(|s| {
                let n = counts
                    .iter()
                    .find(|(name, _)| name == s.as_str())
                    .map_or(0, |c| c.1);
                (*s, n)
            })
            .collect())
    }

    pub fn queue_depth(&self, queue: Queue) -> rusqlite::Result<i64> {
        self.conn().query_row(
            "SELECT COUNT(*) FROM runs WHERE queue = ?1 AND state = 'queued'",
            params![queue.as_str()],
            |x| x.get(0),
        )
    }

    pub fn set_progress(&self, id: &str, progress: &str) -> rusqlite::Result<()> {
        self.conn().execute(
            "UPDATE runs SET progress = ?2 WHERE id = ?1",
            params![id, progress],
        )?;
        Ok(())
    }

    /// Records a running run's end.
    pub fn finish(&self, id: &str, state: RunState, f: &Finish) -> rusqlite::Result<()> {
        self.conn().execute(
            "UPDATE runs SET state = ?2, backend_used = ?3, adapter = ?4, progress = \
             COALESCE(?5, progress), summary = ?6, error = ?7, divergence = ?8, \
             finished_at = ?9 WHERE id = ?1",
            params![
                id,
                state.as_str(),
                f.backend_used,
                f.adapter,
                f.progress,
                f.summary,
                f.error,
                f.divergence,
                time::now()
            ],
        )?;
        Ok(())
    }

    /// Deletes the record of a run that has ended; false when there is no such run or it
    /// is still queued or running.
    pub fn delete_ended(&self, id: &str) -> rusqlite::Result<bool> {
        let n = self.conn().execute(
            "DELETE FROM runs WHERE id = ?1 AND state NOT IN ('queued', 'running')",
            params![id],
        )?;
        Ok(n == 1)
    }

    /// Runs that have ended, the earliest end first: (id, finished_at).
    pub fn ended(&self) -> rusqlite::Result<Vec<(String, String)>> {
        let conn = self.conn();
        let mut stmt = conn.prepare(
            "SELECT id, COALESCE(finished_at, created_at) AS t FROM runs \
             WHERE state NOT IN ('queued', 'running') ORDER BY t, seq",
        )?;
        let rows = stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?;
        rows.collect()
    }

    /// Cancels a run that is still queued; false when it was not queued.
    pub fn cancel_queued(&self, id: &str) -> rusqlite::Result<bool> {
        let n = self.conn().execute(
            "UPDATE runs SET state = 'cancelled', finished_at = ?2 \
             WHERE id = ?1 AND state = 'queued'",
            params![id, time::now()],
        )?;
        Ok(n == 1)
    }

    /// Marks a run interrupted and, when it has attempts left, queues a new attempt of the
    /// same scene. Returns the new attempt's id.
    pub fn interrupt(&self, id: &str, reason: &str) -> rusqlite::Result<Option<String>> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        let Some(r) = tx
            .query_row(
                &format!("SELECT {COLUMNS} FROM runs WHERE id = ?1"),
                params![id],
                row,
            )
            .optional()?
        else {
            return Ok(None);
        };
        let now = time::now();
        let retry = (r.attempt < r.max_attempts).then(|| uuid::Uuid::new_v4().to_string());
        tx.execute(
            "UPDATE runs SET state = 'interrupted', error = ?2, finished_at = ?3, \
             retried_as = ?4 WHERE id = ?1",
            params![id, reason, now, retry],
        )?;
        if let Some(new_id) = &retry {
            tx.execute(
                "INSERT INTO runs (id, client, scene_name, method, queue, backend, state, \
                 source, format, estimate, attempt, max_attempts, retry_of, created_at) \
                 SELECT ?2, client, scene_name, method, queue, backend, 'queued', source, \
                 format, estimate, attempt + 1, max_attempts, id, ?3 FROM runs WHERE id = ?1",
                params![id, new_id, now],
            )?;
        }
        tx.commit()?;
        Ok(retry)
    }

    /// At start-up: runs left `running` by a process that died are interrupted (and
    /// requeued where they have attempts left). Returns their ids.
    pub fn recover(&self) -> rusqlite::Result<Vec<String>> {
        let ids: Vec<String> = {
            let conn = self.conn();
            let mut stmt = conn.prepare("SELECT id FROM runs WHERE state = 'running'")?;
            stmt.query_map([], |r| r.get(0))?
                .collect::<rusqlite::Result<_>>()?
        };
        for id in &ids {
            self.interrupt(id, super::INTERRUPTED)?;
        }
        Ok(ids)
    }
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

    #[test]
    fn fifo_claims_per_queue_and_positions() {
        let s = Store::open_in_memory().unwrap();
        for (id, q) in [("a", Queue::Gpu), ("b", Queue::Cpu), ("c", Queue::Gpu)] {
            s.insert(&new_run(id, q, None)).unwrap();
        }
        let c = s.get("c").unwrap().unwrap();
        assert_eq!(s.queue_position(&c).unwrap(), Some(2));
        assert_eq!(s.claim_next(Queue::Gpu).unwrap().unwrap().id, "a");
        assert_eq!(s.queue_position(&c).unwrap(), Some(1));
        assert_eq!(s.claim_next(Queue::Gpu).unwrap().unwrap().id, "c");
        assert!(s.claim_next(Queue::Gpu).unwrap().is_none());
        assert_eq!(s.claim_next(Queue::Cpu).unwrap().unwrap().id, "b");
    }

    #[test]
    fn idempotency_key_returns_the_first_run() {
        let s = Store::open_in_memory().unwrap();
        assert!(matches!(
            s.insert(&new_run("a", Queue::Cpu, Some("k"))).unwrap(),
            Inserted::New(_)
        ));
        match s.insert(&new_run("b", Queue::Cpu, Some("k"))).unwrap() {
            Inserted::Existing(r) => assert_eq!(r.id, "a"),
            Inserted::New(_) => panic!("a second run was made for the same key"),
        }
    }

    #[test]
    fn recovery_interrupts_and_requeues_once() {
        let s = Store::open_in_memory().unwrap();
        s.insert(&new_run("a", Queue::Cpu, None)).unwrap();
        s.claim_next(Queue::Cpu).unwrap();
        // Queued while `a` ran: its retry still goes first (it had waited its turn).
        s.insert(&new_run("b", Queue::Cpu, None)).unwrap();
        assert_eq!(s.recover().unwrap(), ["a"]);
        let a = s.get("a").unwrap().unwrap();
        assert_eq!(a.state, RunState::Interrupted);
        let retry = s.get(a.retried_as.as_deref().unwrap()).unwrap().unwrap();
        assert_eq!((retry.state, retry.attempt), (RunState::Queued, 2));
        let b = s.get("b").unwrap().unwrap();
        assert_eq!(s.queue_position(&retry).unwrap(), Some(1));
        assert_eq!(s.queue_position(&b).unwrap(), Some(2));
        // The second attempt dies too: no third.
        assert_eq!(s.claim_next(Queue::Cpu).unwrap().unwrap().id, retry.id);
        s.recover().unwrap();
        let r = s.get(&retry.id).unwrap().unwrap();
        assert_eq!(r.state, RunState::Interrupted);
        assert_eq!(r.retried_as, None);
        assert_eq!(s.claim_next(Queue::Cpu).unwrap().unwrap().id, "b");
    }
}
