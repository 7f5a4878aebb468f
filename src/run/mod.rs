//! The only time loop: `run` steps a solver, samples probes on a fixed clock, records lines
//! and diagnostics, checks health, reports progress and honours cancellation.
//!
//! Stage 3 of the data flow. Probes are sampled at t_k = k / sample_rate, independent of the
//! solver's step: the runner reads the probes after every step and interpolates linearly in
//! time between the two steps that bracket each t_k. Lines and diagnostics are recorded at
//! the first step at or after each tick of their clocks, stamped with that step's time.

pub mod schedule;

use crate::scene::Scene;
use crate::sim::probe::to3;
use crate::sim::{
    Divergence, FieldFrame, Health, LineFrame, ProbeFrame, SimError, SimInfo, Simulation,
};
use crate::sink::Sink;
pub use crate::sink::record::{Diagnostics, Outcome, Progress, RunStart, RunSummary};
use schedule::Clock;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Most steps a solver may run ahead of the loop between two looks at cancellation and
/// progress (sph-gpu runs them in one submission).
const STEPS_AHEAD: usize = 64;

/// Knobs of the time loop.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Set to stop the run at the next step.
    pub cancel: Arc<AtomicBool>,
    /// Wall time between progress reports.
    pub progress_interval: Duration,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            cancel: Arc::new(AtomicBool::new(false)),
            progress_interval: Duration::from_millis(100),
        }
    }
}

/// Runs `sim` over the scene's duration, feeding every sink. Never panics on solver trouble:
/// divergence, cancellation and sink failures all end in a `RunSummary` that every sink sees.
pub fn run(
    scene: &Scene,
    sim: &mut dyn Simulation,
    sinks: &mut [&mut dyn Sink],
    options: &RunOptions,
) -> RunSummary {
    let info = sim.info();
    let mut state = LoopState::new(scene);
    let started = Instant::now();
    let outcome = match begin(scene, &info, sinks) {
        Ok(()) => state.drive(sim, sinks, options, started),
        Err(e) => Outcome::Failed { error: e },
    };
    let mut summary = RunSummary {
        outcome,
        info,
        steps: sim.steps(),
        sim_time: sim.time(),
        wall_seconds: started.elapsed().as_secs_f64(),
        probe_samples: state.probe_samples,
        line_frames: state.line_frames,
        field_frames: state.field_frames,
        health: state.last_health.clone(),
    };
    for sink in sinks.iter_mut() {
        if let Err(e) = sink.finish(&summary)
            && summary.outcome == Outcome::Succeeded
        {
            summary.outcome = Outcome::Failed { error: e };
        }
    }
    summary
}

fn begin(scene: &Scene, info: &SimInfo, sinks: &mut [&mut dyn Sink]) -> Result<(), String> {
    let start = RunStart { scene, info };
    for sink in sinks.iter_mut() {
        sink.begin(&start)?;
    }
    Ok(())
}

/// Everything the loop carries between steps.
struct LoopState {
    duration: f64,
    probe_names: Vec<String>,
    samples: Clock,
    lines_clock: Clock,
    diagnostics_clock: Clock,
    field_clock: Option<Clock>,
    field: FieldFrame,
    body_clock: Option<Clock>,
    bodies: Vec<crate::sim::BodyState>,
    prev: ProbeFrame,
    cur: ProbeFrame,
    out: ProbeFrame,
    lines: Vec<LineFrame>,
    initial_energy: Option<f64>,
    last_health: Option<Health>,
    probe_samples: u64,
    line_frames: u64,
    field_frames: u64,
    last_progress: Instant,
    steps_at_start: u64,
}

impl LoopState {
    fn new(scene: &Scene) -> LoopState {
        let out = &scene.file.output;
        let n = scene.file.probes.len();
        LoopState {
            duration: scene.duration(),
            probe_names: scene.file.probes.iter().map(|p| p.name.clone()).collect(),
            samples: Clock::new(out.sample_rate),
            lines_clock: Clock::new(out.line_rate),
            diagnostics_clock: Clock::new(out.diagnostics_rate),
            field_clock: out.field_rate.map(Clock::new),
            field: FieldFrame::default(),
            body_clock: scene
                .file
                .sph
                .as_ref()
                .is_some_and(|s| !s.bodies.is_empty())
                .then(|| Clock::new(out.body_rate)),
            bodies: Vec::new(),
            prev: ProbeFrame::with_probes(n),
            cur: ProbeFrame::with_probes(n),
            out: ProbeFrame::with_probes(n),
            lines: scene
                .file
                .lines
                .iter()
                .map(|l| LineFrame::new(to3(&l.from.coords()), to3(&l.to.coords()), l.points))
                .collect(),
            initial_energy: None,
            last_health: None,
            probe_samples: 0,
            line_frames: 0,
            field_frames: 0,
            last_progress: Instant::now(),
            steps_at_start: 0,
        }
    }

    fn drive(
        &mut self,
        sim: &mut dyn Simulation,
        sinks: &mut [&mut dyn Sink],
        options: &RunOptions,
        started: Instant,
    ) -> Outcome {
        self.steps_at_start = sim.steps();
        sim.sample(&mut self.prev);
        // The samples at t = 0 come from the initial state itself.
        self.cur.clone_from(&self.prev);
        let result = self
            .record(sim, sinks, started, 0)
            .and_then(|()| self.step_loop(sim, sinks, options, started));
        match result {
            Ok(()) => Outcome::Succeeded,
            Err(Stop::Cancelled) => Outcome::Cancelled,
            Err(Stop::Diverged(d)) => Outcome::Diverged(d),
            Err(Stop::Failed(error)) => Outcome::Failed { error },
        }
    }

    fn step_loop(
        &mut self,
        sim: &mut dyn Simulation,
        sinks: &mut [&mut dyn Sink],
        options: &RunOptions,
        started: Instant,
    ) -> Result<(), Stop> {
        // A step that lands within a billionth of a step of the end counts as the end.
        let end = self.duration - 1e-9 * sim.info().dt;
        let mut batch = Vec::with_capacity(STEPS_AHEAD);
        while sim.time() < end {
            if options.cancel.load(Ordering::Relaxed) {
                return Err(Stop::Cancelled);
            }
            // Steps run ahead (in batches, where the method can) up to the next output that
            // reads the whole state; the probe frames of every step come back with them.
            batch.clear();
            let result = sim.advance(self.next_state_output(end), STEPS_AHEAD, &mut batch);
            let taken = batch.len();
            for (k, frame) in batch.drain(..).enumerate() {
                self.prev = std::mem::replace(&mut self.cur, frame);
                let behind = (taken - 1 - k) as u64;
                self.record(sim, sinks, started, behind)?;
            }
            match result {
                Ok(()) => {}
                Err(SimError::Diverged(d)) => return Err(Stop::Diverged(d)),
                Err(e @ SimError::Device(_)) => return Err(Stop::Failed(e.to_string())),
            }
            if self.last_progress.elapsed() >= options.progress_interval {
                self.report_progress(sim, sinks, started);
            }
        }
        self.report_progress(sim, sinks, started);
        Ok(())
    }

    /// Emits every probe sample due by the frame `cur` (`behind` steps before the solver's
    /// current state), and, from the current state only, lines, snapshots, bodies and
    /// diagnostics when due.
    fn record(
        &mut self,
        sim: &mut dyn Simulation,
        sinks: &mut [&mut dyn Sink],
        started: Instant,
        behind: u64,
    ) -> Result<(), Stop> {
        let t = self.cur.time;
        trusted(sim)?;
        if let Some(i) = self.cur.first_non_finite() {
            return Err(Stop::Diverged(Divergence {
                step: sim.steps() - behind,
                time: t,
                location: format!("probe {:?}", self.probe_names[i]),
                cause: "the probe reads a non-finite value (the state blew up)".into(),
            }));
        }
        while self.samples.due(t) && self.samples.next_time() <= self.duration * (1.0 + 1e-12) {
            let ts = self.samples.next_time();
            ProbeFrame::interpolate(&self.prev, &self.cur, ts, &mut self.out);
            for sink in sinks.iter_mut() {
                sink.probes(&self.out).map_err(Stop::Failed)?;
            }
            self.probe_samples += 1;
            self.samples.advance();
        }
        if behind > 0 {
            return Ok(());
        }
        if !self.lines.is_empty() && self.lines_clock.due(t) {
            sim.sample_lines(&mut self.lines);
            trusted(sim)?;
            if let Some(i) = self.lines.iter().position(|l| !l.is_finite()) {
                return Err(Stop::Diverged(Divergence {
                    step: sim.steps(),
                    time: t,
                    location: format!("line {i}"),
                    cause: "a line sample is not finite (the state blew up)".into(),
                }));
            }
            for sink in sinks.iter_mut() {
                sink.lines(&self.lines).map_err(Stop::Failed)?;
            }
            self.line_frames += 1;
            self.lines_clock.skip_past(t);
        }
        if let Some(clock) = self.field_clock.as_mut()
            && clock.due(t)
        {
            clock.skip_past(t);
            if sim.snapshot(&mut self.field) {
                trusted(sim)?;
                if let Some(i) = self.field.pressure.iter().position(|p| !p.is_finite()) {
                    return Err(Stop::Diverged(Divergence {
                        step: sim.steps(),
                        time: t,
                        location: format!("particle {i} of the snapshot"),
                        cause: "the snapshot holds a non-finite pressure (the state blew up)"
                            .into(),
                    }));
                }
                for sink in sinks.iter_mut() {
                    sink.field(&self.field).map_err(Stop::Failed)?;
                }
                self.field_frames += 1;
            }
        }
        if let Some(clock) = self.body_clock.as_mut()
            && clock.due(t)
        {
            clock.skip_past(t);
            sim.bodies(&mut self.bodies);
            if !self.bodies.is_empty() {
                for sink in sinks.iter_mut() {
                    sink.bodies(&self.bodies).map_err(Stop::Failed)?;
                }
            }
        }
        if self.diagnostics_clock.due(t) {
            let health = sim.health();
            trusted(sim)?;
            if !health.total_energy().is_finite() {
                return Err(Stop::Diverged(Divergence {
                    step: sim.steps(),
                    time: t,
                    location: "whole domain".into(),
                    cause: "total energy is not finite (the state blew up)".into(),
                }));
            }
            let e0 = *self.initial_energy.get_or_insert(health.total_energy());
            let elapsed = started.elapsed().as_secs_f64();
            let d = Diagnostics {
                t,
                step: sim.steps(),
                dt: sim.info().dt,
                kinetic_energy: health.kinetic_energy,
                stored_energy: health.stored_energy,
                total_energy: health.total_energy(),
                energy_drift: (health.total_energy() - e0) / e0.abs().max(f64::MIN_POSITIVE),
                mass: health.mass,
                max_abs_pressure: health.max_abs_pressure,
                steps_per_second: steps_per_second(sim.steps() - self.steps_at_start, elapsed),
                figures: health
                    .figures
                    .iter()
                    .map(|(k, v)| ((*k).to_string(), serde_json::json!(v)))
                    .collect(),
            };
            for sink in sinks.iter_mut() {
                sink.diagnostics(&d).map_err(Stop::Failed)?;
            }
            self.last_health = Some(health);
            self.diagnostics_clock.skip_past(t);
        }
        Ok(())
    }

    /// When the next output that reads the whole state (lines, a snapshot, bodies,
    /// diagnostics) falls due, or `end`: steps may run ahead to there.
    fn next_state_output(&self, end: f64) -> f64 {
        let mut at = end.min(self.diagnostics_clock.due_from());
        if !self.lines.is_empty() {
            at = at.min(self.lines_clock.due_from());
        }
        for clock in [&self.field_clock, &self.body_clock].into_iter().flatten() {
            at = at.min(clock.due_from());
        }
        at
    }

    fn report_progress(
        &mut self,
        sim: &dyn Simulation,
        sinks: &mut [&mut dyn Sink],
        started: Instant,
    ) {
        let elapsed = started.elapsed().as_secs_f64();
        let fraction = (sim.time() / self.duration).clamp(0.0, 1.0);
        let p = Progress {
            sim_time: sim.time(),
            duration: self.duration,
            fraction,
            steps: sim.steps(),
            steps_per_second: steps_per_second(sim.steps() - self.steps_at_start, elapsed),
            elapsed,
            eta: (fraction > 0.0).then(|| elapsed * (1.0 - fraction) / fraction),
        };
        for sink in sinks.iter_mut() {
            sink.progress(&p);
        }
        self.last_progress = Instant::now();
    }
}

fn steps_per_second(steps: u64, seconds: f64) -> f64 {
    if seconds > 0.0 {
        steps as f64 / seconds
    } else {
        0.0
    }
}

/// A failed device's values are not recorded: the run ends as failed.
fn trusted(sim: &dyn Simulation) -> Result<(), Stop> {
    match sim.fault() {
        Some(f) => Err(Stop::Failed(SimError::Device(f).to_string())),
        None => Ok(()),
    }
}

enum Stop {
    Cancelled,
    Diverged(Divergence),
    /// Something outside the physics failed: a sink could not write, or the device.
    Failed(String),
}
