//! The embedded run store: one SQLite file (WAL). One process owns it.

use super::{
    Finish, Inserted, Lease, ListFilter, NewRun, Queue, RunRow, RunState, RunStore, StoreResult,
};
use crate::service::time;
use rusqlite::{Connection, OptionalExtension, Row, params};
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

/// Each schema version's SQL ([`super::MIGRATIONS`]); `PRAGMA user_version` records the
/// last applied. Version 1 is the schema of the first release, so a file it made is
/// brought forward in place.
pub(super) const MIGRATION_SQL: [&str; 4] = [
    "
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
",
    "
ALTER TABLE runs ADD COLUMN worker TEXT;
ALTER TABLE runs ADD COLUMN lease_until INTEGER;
ALTER TABLE runs ADD COLUMN cancel_requested INTEGER NOT NULL DEFAULT 0;
",
    "
ALTER TABLE runs ADD COLUMN worker_url TEXT;
",
    "
CREATE INDEX IF NOT EXISTS runs_next ON runs(queue, (retry_of IS NULL), seq)
    WHERE state = 'queued';
",
];

pub(super) const COLUMNS: &str = "seq, id, client, idempotency_key, scene_name, method, queue, \
    backend, backend_used, adapter, state, source, format, estimate, progress, summary, error, \
    divergence, attempt, max_attempts, retry_of, retried_as, created_at, started_at, finished_at, \
    cancel_requested";

fn row(r: &Row) -> rusqlite::Result<RunRow> {
    macro_rules! get {
        ($i:expr) => {
            r.get($i)?
        };
    }
    Ok(super::run_row!(get))
}

/// The SQLite run store.
pub struct SqliteStore {
    conn: Mutex<Connection>,
}

impl SqliteStore {
    pub fn open(path: &Path) -> rusqlite::Result<SqliteStore> {
        let conn = Connection::open(path)?;
        SqliteStore::init(conn)
    }

    pub fn open_in_memory() -> rusqlite::Result<SqliteStore> {
        SqliteStore::init(Connection::open_in_memory()?)
    }

    fn init(mut conn: Connection) -> rusqlite::Result<SqliteStore> {
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        conn.busy_timeout(Duration::from_secs(5))?;
        let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let at: i64 = tx.pragma_query_value(None, "user_version", |r| r.get(0))?;
        for (sql, (version, _)) in MIGRATION_SQL.iter().zip(super::MIGRATIONS) {
            if version > at {
                tx.execute_batch(sql)?;
                tx.pragma_update(None, "user_version", version)?;
            }
        }
        tx.commit()?;
        Ok(SqliteStore {
            conn: Mutex::new(conn),
        })
    }

    fn conn(&self) -> std::sync::MutexGuard<'_, Connection> {
        // A panic while holding the lock leaves SQLite consistent (every change is a
        // statement or a transaction), so a poisoned lock is still usable.
        self.conn.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn interrupt_in(tx: &Connection, id: &str, reason: &str) -> rusqlite::Result<Option<String>> {
        let Some(r) = tx
            .query_row(
                &format!("SELECT {COLUMNS} FROM runs WHERE id = ?1 AND state = 'running'"),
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
             retried_as = ?4, worker = NULL, lease_until = NULL, worker_url = NULL \
             WHERE id = ?1",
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
        Ok(retry)
    }

    /// Interrupts the running runs `condition` selects, each in its own transaction.
    fn interrupt_where(
        &self,
        condition: &str,
        args: &[&dyn rusqlite::ToSql],
        reason: &str,
    ) -> StoreResult<Vec<String>> {
        let mut conn = self.conn();
        let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let ids: Vec<String> = {
            let mut stmt = tx.prepare(&format!(
                "SELECT id FROM runs WHERE state = 'running' AND ({condition}) ORDER BY seq"
            ))?;
            stmt.query_map(args, |r| r.get(0))?
                .collect::<rusqlite::Result<_>>()?
        };
        for id in &ids {
            SqliteStore::interrupt_in(&tx, id, reason)?;
        }
        tx.commit()?;
        Ok(ids)
    }
}

impl RunStore for SqliteStore {
    fn kind(&self) -> &'static str {
        "sqlite"
    }

    fn schema_version(&self) -> StoreResult<i64> {
        Ok(self
            .conn()
            .pragma_query_value(None, "user_version", |r| r.get(0))?)
    }

    fn insert(&self, new: &NewRun) -> StoreResult<Inserted> {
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
        let r = conn.query_row(
            &format!(
                "INSERT INTO runs (id, client, idempotency_key, scene_name, method, queue, \
                 backend, state, source, format, estimate, max_attempts, created_at) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, 'queued', ?8, ?9, ?10, ?11, ?12) \
                 RETURNING {COLUMNS}"
            ),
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
            row,
        )?;
        Ok(Inserted::New(r))
    }

    fn get(&self, id: &str) -> StoreResult<Option<RunRow>> {
        Ok(self
            .conn()
            .query_row(
                &format!("SELECT {COLUMNS} FROM runs WHERE id = ?1"),
                params![id],
                row,
            )
            .optional()?)
    }

    fn list(&self, f: &ListFilter) -> StoreResult<Vec<RunRow>> {
        let conn = self.conn();
        let mut stmt = conn.prepare(&format!(
            "SELECT {COLUMNS} FROM runs WHERE (?1 IS NULL OR state = ?1) \
             AND (?2 IS NULL OR method = ?2) AND (?3 IS NULL OR scene_name = ?3) \
             AND (?4 IS NULL OR seq < ?4) ORDER BY seq DESC LIMIT ?5"
        ))?;
        let rows = stmt
            .query_map(
                params![
                    f.state.map(|s| s.as_str()),
                    f.method,
                    f.scene,
                    f.before_seq,
                    f.limit as i64
                ],
                row,
            )?
            .collect::<rusqlite::Result<_>>()?;
        Ok(rows)
    }

    fn claim_next(
        &self,
        queue: Queue,
        worker: &str,
        url: Option<&str>,
        lease: Duration,
    ) -> StoreResult<Option<RunRow>> {
        let until = time::now_ms() + lease.as_millis() as i64;
        Ok(self
            .conn()
            .query_row(
                &format!(
                    "UPDATE runs SET state = 'running', started_at = ?2, worker = ?3, \
                     lease_until = ?4, cancel_requested = 0, worker_url = ?5 WHERE seq = \
                     (SELECT seq FROM runs WHERE queue = ?1 AND state = 'queued' \
                      ORDER BY retry_of IS NULL, seq LIMIT 1) RETURNING {COLUMNS}"
                ),
                params![queue.as_str(), time::now(), worker, until, url],
                row,
            )
            .optional()?)
    }

    fn holder_url(&self, id: &str) -> StoreResult<Option<String>> {
        Ok(self
            .conn()
            .query_row(
                "SELECT worker_url FROM runs WHERE id = ?1 AND state = 'running'",
                params![id],
                |r| r.get(0),
            )
            .optional()?
            .flatten())
    }

    fn heartbeat(&self, id: &str, worker: &str, lease: Duration) -> StoreResult<Lease> {
        let until = time::now_ms() + lease.as_millis() as i64;
        let cancel: Option<bool> = self
            .conn()
            .query_row(
                "UPDATE runs SET lease_until = ?3 WHERE id = ?1 AND worker = ?2 \
                 AND state = 'running' RETURNING cancel_requested",
                params![id, worker, until],
                |r| r.get(0),
            )
            .optional()?;
        Ok(match cancel {
            None => Lease::Lost,
            Some(true) => Lease::CancelRequested,
            Some(false) => Lease::Held,
        })
    }

    fn request_cancel(&self, id: &str) -> StoreResult<bool> {
        let n = self.conn().execute(
            "UPDATE runs SET cancel_requested = 1 WHERE id = ?1 AND state = 'running'",
            params![id],
        )?;
        Ok(n == 1)
    }

    fn queue_position(&self, r: &RunRow) -> StoreResult<Option<i64>> {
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

    fn queued_by_client(&self, client: &str) -> StoreResult<i64> {
        Ok(self.conn().query_row(
            "SELECT COUNT(*) FROM runs WHERE client = ?1 AND state = 'queued'",
            params![client],
            |x| x.get(0),
        )?)
    }

    fn count_by_state(&self) -> StoreResult<Vec<(RunState, i64)>> {
        let conn = self.conn();
        let mut stmt = conn.prepare("SELECT state, COUNT(*) FROM runs GROUP BY state")?;
        let counts: Vec<(String, i64)> = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<rusqlite::Result<_>>()?;
        Ok(super::every_state(&counts))
    }

    fn queue_depth(&self, queue: Queue) -> StoreResult<i64> {
        Ok(self.conn().query_row(
            "SELECT COUNT(*) FROM runs WHERE queue = ?1 AND state = 'queued'",
            params![queue.as_str()],
            |x| x.get(0),
        )?)
    }

    fn set_progress(&self, id: &str, progress: &str) -> StoreResult<()> {
        self.conn().execute(
            "UPDATE runs SET progress = ?2 WHERE id = ?1",
            params![id, progress],
        )?;
        Ok(())
    }

    fn finish(&self, id: &str, state: RunState, f: &Finish) -> StoreResult<bool> {
        let n = self.conn().execute(
            "UPDATE runs SET state = ?2, backend_used = ?3, adapter = ?4, progress = \
             COALESCE(?5, progress), summary = ?6, error = ?7, divergence = ?8, \
             finished_at = CASE WHEN ?2 = 'running' THEN NULL ELSE ?9 END \
             WHERE id = ?1 AND state = 'running'",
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
        Ok(n == 1)
    }

    fn delete_ended(&self, id: &str) -> StoreResult<bool> {
        let n = self.conn().execute(
            "DELETE FROM runs WHERE id = ?1 AND state NOT IN ('queued', 'running')",
            params![id],
        )?;
        Ok(n == 1)
    }

    fn ended(&self) -> StoreResult<Vec<(String, String)>> {
        let conn = self.conn();
        let mut stmt = conn.prepare(
            "SELECT id, COALESCE(finished_at, created_at) AS t FROM runs \
             WHERE state NOT IN ('queued', 'running') ORDER BY t, seq",
        )?;
        let rows = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<rusqlite::Result<_>>()?;
        Ok(rows)
    }

    fn cancel_queued(&self, id: &str) -> StoreResult<bool> {
        let n = self.conn().execute(
            "UPDATE runs SET state = 'cancelled', finished_at = ?2 \
             WHERE id = ?1 AND state = 'queued'",
            params![id, time::now()],
        )?;
        Ok(n == 1)
    }

    fn interrupt(&self, id: &str, reason: &str) -> StoreResult<Option<String>> {
        let mut conn = self.conn();
        let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let retry = SqliteStore::interrupt_in(&tx, id, reason)?;
        tx.commit()?;
        Ok(retry)
    }

    fn reap_expired(&self, reason: &str) -> StoreResult<Vec<String>> {
        self.interrupt_where("lease_until < ?1", &[&time::now_ms()], reason)
    }

    fn recover(&self, reason: &str) -> StoreResult<Vec<String>> {
        self.interrupt_where("1", &[], reason)
    }

    fn on_queued(
        &self,
        _wake: Box<dyn Fn() + Send>,
        _stop: Box<dyn Fn() -> bool + Send>,
    ) -> StoreResult<()> {
        Ok(())
    }
}
