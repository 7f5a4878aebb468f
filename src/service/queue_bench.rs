//! `sphonic bench --method queue`: how many runs per second the store hands out.
//!
//! Each worker does what a real worker does to the store per run, as fast as it can:
//! claim the next queued run and record its end. Workers are threads, each with a store of
//! its own (on PostgreSQL its own connections, as separate processes would have). Every
//! configuration (SQLite in a temporary file, where the embedded service's workers share
//! one connection; PostgreSQL with 1, 2 and 4 workers) runs in the same invocation, the
//! configurations taking turns over the repeats, and the figure is the median.

use super::store::{Finish, NewRun, Queue, RunState, Store};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// One configuration's measurements.
#[derive(Debug, Clone, serde::Serialize)]
pub struct QueueFigure {
    /// `sqlite` or `postgres`.
    pub store: String,
    pub workers: usize,
    /// Claim-and-finish cycles per second, one per repeat.
    pub claims_per_second: Vec<f64>,
    pub median: f64,
}

fn new_run(i: usize) -> NewRun {
    NewRun {
        id: uuid::Uuid::new_v4().to_string(),
        client: "bench".into(),
        idempotency_key: None,
        scene_name: format!("bench-{i}"),
        method: "lumped".into(),
        queue: Queue::Cpu,
        backend: "auto".into(),
        source: "[scene]".into(),
        format: "toml".into(),
        estimate: "{}".into(),
        max_attempts: 2,
    }
}

/// Queues `runs` runs on `stores[0]`, then lets one thread per store claim and finish
/// them until none is left; claims per second.
fn drain(stores: &[Arc<Store>], runs: usize) -> anyhow::Result<f64> {
    for i in 0..runs {
        stores[0].insert(&new_run(i))?;
    }
    let t0 = Instant::now();
    let claimed: Vec<anyhow::Result<usize>> = std::thread::scope(|scope| {
        let handles: Vec<_> = stores
            .iter()
            .enumerate()
            .map(|(w, store)| {
                scope.spawn(move || -> anyhow::Result<usize> {
                    let worker = format!("bench-{w}");
                    let mut n = 0;
                    while let Some(row) =
                        store.claim_next(Queue::Cpu, &worker, None, Duration::from_secs(30))?
                    {
                        store.finish(&row.id, RunState::Succeeded, &Finish::default())?;
                        n += 1;
                    }
                    Ok(n)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a worker panicked")))
            })
            .collect()
    });
    let seconds = t0.elapsed().as_secs_f64();
    let total: usize = claimed.into_iter().sum::<anyhow::Result<usize>>()?;
    anyhow::ensure!(total == runs, "{total} runs claimed of {runs}");
    Ok(runs as f64 / seconds)
}

/// Measures SQLite (1 worker, and `workers` threads on its one connection) and, with
/// `database`, PostgreSQL at each count in `workers`, `repeats` times each, taking turns.
/// `database`'s runs go to a schema of their own (`sphonic_queue_bench`, made afresh).
pub fn bench_queue(
    database: Option<&str>,
    workers: &[usize],
    runs: usize,
    repeats: usize,
) -> anyhow::Result<Vec<QueueFigure>> {
    let dir = tempfile_dir()?;
    let mut configs: Vec<(String, usize)> = workers.iter().map(|&w| ("sqlite".into(), w)).collect();
    let url = match database {
        Some(url) => {
            configs.extend(workers.iter().map(|&w| ("postgres".to_string(), w)));
            Some(super::store::fresh_postgres_schema(
                url,
                "sphonic_queue_bench",
            )?)
        }
        None => None,
    };
    let sqlite = Arc::new(Store::open_sqlite(&dir.join("bench.db"))?);
    let mut figures: Vec<QueueFigure> = configs
        .iter()
        .map(|(store, w)| QueueFigure {
            store: store.clone(),
            workers: *w,
            claims_per_second: Vec::new(),
            median: f64::NAN,
        })
        .collect();
    for _ in 0..repeats {
        for (k, (store, w)) in configs.iter().enumerate() {
            let rate = if store == "sqlite" {
                // One process: its workers share the one store, as `sphonic serve`'s do.
                let shared: Vec<Arc<Store>> = (0..*w).map(|_| sqlite.clone()).collect();
                drain(&shared, runs)?
            } else {
                let url = url.as_deref().expect("a PostgreSQL figure has a URL");
                let stores = (0..*w)
                    .map(|_| Store::open_postgres(url).map(Arc::new))
                    .collect::<Result<Vec<_>, _>>()?;
                drain(&stores, runs)?
            };
            figures[k].claims_per_second.push(rate);
        }
    }
    for f in &mut figures {
        f.median = super::bench::median(&f.claims_per_second);
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(figures)
}

fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("sphonic-queue-bench-{}", uuid::Uuid::new_v4()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
