//! Workers: plain threads that claim runs from the store and drive them through
//! `run::run`, never on the async runtime. One thread serves the GPU queue (SPH, one run
//! at a time: it owns the GPU), a pool serves the CPU queue (lumped, FDTD).

use super::Shared;
use super::store::{Finish, Lease, Queue, RunRow, RunState};
use crate::run::{Diagnostics, Outcome, Progress, RunOptions, RunSummary};
use crate::scene::Scene;
use crate::sim::{self, Backend};
use crate::sink::Sink;
use crate::sink::live::{LiveLog, LiveSink};
use crate::sink::mcap::McapRecorder;
use clap::ValueEnum;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Wakes idle workers when a run is queued.
#[derive(Default)]
pub struct JobBoard {
    generation: Mutex<u64>,
    posted: Condvar,
}

impl JobBoard {
    pub fn notify(&self) {
        *self.generation.lock().unwrap_or_else(|p| p.into_inner()) += 1;
        self.posted.notify_all();
    }

    /// Waits until something is posted or `timeout` passes.
    fn wait(&self, seen: u64, timeout: Duration) -> u64 {
        let guard = self.generation.lock().unwrap_or_else(|p| p.into_inner());
        let (guard, _) = self
            .posted
            .wait_timeout_while(guard, timeout, |g| *g == seen)
            .unwrap_or_else(|p| p.into_inner());
        *guard
    }

    fn generation(&self) -> u64 {
        *self.generation.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Why a running run was asked to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// `POST /v1/runs/{id}/cancel`.
    Cancelled,
    /// The server is shutting down.
    Shutdown,
    /// The run's lease ran out and another node requeued it: nothing more is recorded.
    LeaseLost,
}

/// A run a worker is executing, as the HTTP side sees it.
pub struct ActiveRun {
    pub id: String,
    /// Who holds its lease in the store (`{node}/{thread}`).
    pub worker: String,
    pub cancel: Arc<AtomicBool>,
    pub reason: Mutex<Option<StopReason>>,
    pub live: Arc<LiveLog>,
    pub progress: Mutex<Option<Progress>>,
    /// The last `/diagnostics` record, for the run resource while it runs.
    pub diagnostics: Mutex<Option<Diagnostics>>,
    /// Backend and device, once the solver is built.
    pub backend: Mutex<Option<(String, String)>>,
    /// Bytes of its spool file that are final (every closed chunk): what a download serves
    /// while it runs.
    pub closed: Arc<std::sync::atomic::AtomicU64>,
}

impl ActiveRun {
    pub fn stop(&self, reason: StopReason) {
        let mut r = self.reason.lock().unwrap_or_else(|p| p.into_inner());
        r.get_or_insert(reason);
        self.cancel.store(true, Ordering::Relaxed);
    }
}

/// The worker thread body: claim, run, record, until the service stops.
pub fn work(shared: Arc<Shared>, queue: Queue) {
    if queue == Queue::Gpu {
        say_which_gpu();
    }
    let mut seen = shared.board.generation();
    let thread = std::thread::current();
    let worker = format!(
        "{}/{}",
        shared.config.node,
        thread.name().unwrap_or(queue.as_str())
    );
    while !shared.stopping.load(Ordering::Acquire) {
        match shared.store.claim_next(
            queue,
            &worker,
            shared.config.advertise.as_deref(),
            shared.config.lease,
        ) {
            Ok(Some(row)) => {
                let id = row.id.clone();
                let result =
                    std::panic::catch_unwind(AssertUnwindSafe(|| execute(&shared, row, &worker)));
                if result.is_err() {
                    tracing::error!(run = %id, "worker panicked while running the run");
                    let _ = shared.store.finish(
                        &id,
                        RunState::Failed,
                        &Finish {
                            error: Some("internal error in the solver (see server log)".into()),
                            ..Finish::default()
                        },
                    );
                    shared.retire(&id);
                }
            }
            Ok(None) => seen = shared.board.wait(seen, Duration::from_millis(250)),
            Err(e) => {
                tracing::error!("store: cannot claim a run: {e}");
                std::thread::sleep(Duration::from_secs(1));
            }
        }
    }
    shared.working.fetch_sub(1, Ordering::AcqRel);
}

/// Logs the GPU the worker's SPH runs will use, or that there is none and `auto` runs go
/// to sph-cpu (a container without the GPU or its Vulkan driver says so here, not only in
/// each run's `backend_used`).
fn say_which_gpu() {
    use crate::sim::sph::gpu::device;
    let hardware: Vec<String> = device::adapters()
        .iter()
        .map(|a| a.get_info())
        .filter(|i| i.device_type != wgpu::DeviceType::Cpu)
        .map(|i| device::describe(&i))
        .collect();
    if hardware.is_empty() {
        tracing::warn!(
            "GPU worker: no hardware GPU adapter (Vulkan, Metal or DX12) is visible: SPH runs \
             with backend `auto` run on sph-cpu, `sph-gpu` ones on a software adapter where \
             there is one. In a container, give it the GPU (docker run --gpus all; Kubernetes \
             nvidia.com/gpu) with NVIDIA_DRIVER_CAPABILITIES including graphics"
        );
    } else {
        tracing::info!(adapters = ?hardware, "GPU worker: SPH runs on the GPU");
    }
}

/// The heartbeat thread of a process with workers: every third of the lease, renews the
/// lease of each run its workers hold, stops a run someone asked (on any node) to cancel,
/// and stops, without recording, a run whose lease another node found run out.
pub fn heartbeat(shared: Arc<Shared>) {
    let every = (shared.config.lease / 3).max(Duration::from_millis(20));
    let idle = || shared.working.load(Ordering::Acquire) == 0 && shared.active_runs().is_empty();
    while !idle() {
        for run in shared.active_runs() {
            match shared
                .store
                .heartbeat(&run.id, &run.worker, shared.config.lease)
            {
                Ok(Lease::Held) => {}
                Ok(Lease::CancelRequested) => run.stop(StopReason::Cancelled),
                Ok(Lease::Lost) => {
                    if run
                        .reason
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .is_none()
                    {
                        tracing::warn!(
                            run = %run.id,
                            "the run's lease was lost (another node requeued it): stopping it"
                        );
                    }
                    run.stop(StopReason::LeaseLost)
                }
                // The lease may run out while the database is away; the next heartbeat
                // that gets through says so.
                Err(e) => tracing::warn!(run = %run.id, "store: cannot renew the lease: {e}"),
            }
        }
        // The last worker's end ends the wait: a stop does not wait out a third of a lease.
        super::sleep_unless(every, idle);
    }
}

fn execute(shared: &Arc<Shared>, row: RunRow, worker: &str) {
    let active = Arc::new(ActiveRun {
        id: row.id.clone(),
        worker: worker.to_string(),
        cancel: Arc::new(AtomicBool::new(false)),
        reason: Mutex::new(None),
        live: Arc::new(LiveLog::new()),
        progress: Mutex::new(None),
        diagnostics: Mutex::new(None),
        backend: Mutex::new(None),
        closed: Arc::new(std::sync::atomic::AtomicU64::new(0)),
    });
    shared.activate(active.clone());
    // A shutdown that began between claim and activation still stops this run.
    if shared.stopping.load(Ordering::Acquire) {
        active.stop(StopReason::Shutdown);
    }
    // Debug-quoted: the name is the user's (no control character reaches the log raw).
    tracing::info!(run = %row.id, scene = ?row.scene_name, "run started");
    let (state, finish) = match prepare(shared, &row) {
        Ok((scene, mut solver)) => {
            let info = solver.info();
            *active.backend.lock().unwrap_or_else(|p| p.into_inner()) =
                Some((info.backend.to_string(), info.adapter.clone()));
            drive(shared, &active, &row, &scene, solver.as_mut())
        }
        Err(error) => (
            RunState::Failed,
            Finish {
                error: Some(error),
                ..Finish::default()
            },
        ),
    };
    tracing::info!(run = %row.id, state = state.as_str(), "run ended");
    let lost =
        *active.reason.lock().unwrap_or_else(|p| p.into_inner()) == Some(StopReason::LeaseLost);
    let stored = if lost {
        Ok(false)
    } else if state == RunState::Interrupted {
        shared
            .store
            .finish(&row.id, RunState::Running, &finish)
            .and_then(|_| {
                shared
                    .store
                    .interrupt(&row.id, "the server shut down while the run was running")
                    .map(|_| true)
            })
    } else {
        shared.store.finish(&row.id, state, &finish)
    };
    match stored {
        Ok(true) => {}
        Ok(false) => tracing::warn!(
            run = %row.id,
            "the run's end is not recorded: its lease ran out and another node requeued it"
        ),
        Err(e) => tracing::error!(run = %row.id, "store: cannot record the run's end: {e}"),
    }
    shared.board.notify();
    shared.retire(&row.id);
}

type Prepared = (Scene, Box<dyn sim::Simulation>);

fn prepare(shared: &Shared, row: &RunRow) -> Result<Prepared, String> {
    let scene = row
        .scene()
        .map_err(|e| format!("the stored scene no longer validates: {e}"))?;
    let backend = Backend::from_str(&row.backend, true)
        .map_err(|_| format!("unknown backend `{}`", row.backend))?;
    std::fs::create_dir_all(&shared.runs_dir)
        .map_err(|e| format!("cannot create {}: {e}", shared.runs_dir.display()))?;
    // The disk may have filled since the run was queued.
    if let Some(why) = super::disk_shortfall(shared, sim::estimate(&scene).file_bytes) {
        return Err(format!("not started: {why}"));
    }
    let solver = sim::build(&scene, backend).map_err(|e| e.to_string())?;
    Ok((scene, solver))
}

fn drive(
    shared: &Arc<Shared>,
    active: &Arc<ActiveRun>,
    row: &RunRow,
    scene: &Scene,
    solver: &mut dyn sim::Simulation,
) -> (RunState, Finish) {
    let path = shared.files.spool(&row.id);
    let live_view = shared
        .config
        .foxglove
        .as_ref()
        .map(|f| f.channels(&row.id, None));
    let closed = active.closed.clone();
    let mut recorder = match McapRecorder::create(&path) {
        Ok(r) => r.with_closed(closed.clone()).with_live(live_view),
        Err(e) => {
            let finish = Finish {
                error: Some(e),
                ..Finish::default()
            };
            return (RunState::Failed, finish);
        }
    };
    let upload = match shared.files.begin(&row.id, closed) {
        Ok(u) => u,
        Err(e) => {
            let finish = Finish {
                error: Some(format!("cannot store the run file: {e}")),
                ..Finish::default()
            };
            return (RunState::Failed, finish);
        }
    };
    let mut live = LiveSink::new(active.live.clone());
    let mut job = JobSink {
        shared: shared.clone(),
        active: active.clone(),
        last_write: Instant::now(),
    };
    let options = RunOptions {
        cancel: active.cancel.clone(),
        progress_interval: Duration::from_millis(200),
    };
    let mut sinks: Vec<&mut dyn Sink> = vec![&mut recorder, &mut live, &mut job];
    let summary = crate::run::run(scene, solver, &mut sinks, &options);
    drop(sinks);
    drop(recorder);
    let reason = *active.reason.lock().unwrap_or_else(|p| p.into_inner());
    let (mut state, mut finish) = ending(&summary, reason, active);
    if reason == Some(StopReason::LeaseLost) {
        upload.abandon();
    } else if let Err(e) = upload.finish() {
        // Any node that finds the run ended must find its file: a run whose file did not
        // reach the store failed, whatever its solver did.
        let what = format!(
            "the run {} but its file did not reach {}: {e}",
            state.as_str(),
            shared.files.describe()
        );
        finish.error = Some(match finish.error.take() {
            Some(first) => format!("{first}; {what}"),
            None => what,
        });
        state = RunState::Failed;
    }
    (state, finish)
}

fn ending(
    summary: &RunSummary,
    reason: Option<StopReason>,
    active: &ActiveRun,
) -> (RunState, Finish) {
    let progress = active
        .progress
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone()
        .map(|mut p| {
            p.sim_time = summary.sim_time;
            p.steps = summary.steps;
            p.fraction = (summary.sim_time / p.duration.max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
            p.eta = None;
            p
        });
    let mut finish = Finish {
        backend_used: Some(summary.info.backend.to_string()),
        adapter: Some(summary.info.adapter.clone()),
        progress: progress.map(|p| serde_json::to_string(&p).expect("progress serialises")),
        summary: Some(serde_json::to_string(summary).expect("summary serialises")),
        ..Finish::default()
    };
    let state = match &summary.outcome {
        Outcome::Succeeded => RunState::Succeeded,
        Outcome::Diverged(d) => {
            finish.error = Some(d.to_string());
            finish.divergence = Some(serde_json::to_string(d).expect("divergence serialises"));
            RunState::Diverged
        }
        Outcome::Cancelled
            if matches!(reason, Some(StopReason::Shutdown | StopReason::LeaseLost)) =>
        {
            RunState::Interrupted
        }
        Outcome::Cancelled => RunState::Cancelled,
        Outcome::Failed { error } => {
            finish.error = Some(error.clone());
            RunState::Failed
        }
    };
    (state, finish)
}

/// Keeps the job record's progress current.
struct JobSink {
    shared: Arc<Shared>,
    active: Arc<ActiveRun>,
    last_write: Instant,
}

impl Sink for JobSink {
    fn diagnostics(&mut self, d: &Diagnostics) -> Result<(), String> {
        *self
            .active
            .diagnostics
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = Some(d.clone());
        Ok(())
    }

    fn progress(&mut self, p: &Progress) {
        *self
            .active
            .progress
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = Some(p.clone());
        // The store sees progress now and then, so a restart shows where a run had got.
        if self.last_write.elapsed() >= self.shared.config.progress_write_interval {
            self.last_write = Instant::now();
            let json = serde_json::to_string(p).expect("progress serialises");
            if let Err(e) = self.shared.store.set_progress(&self.active.id, &json) {
                tracing::warn!(run = %self.active.id, "store: cannot record progress: {e}");
            }
        }
    }
}
