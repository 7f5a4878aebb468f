//! Solvers behind one trait: `build(scene, backend)` gives a `Box<dyn Simulation>`.
//!
//! Stage 2 of the data flow. A solver only steps and answers questions about its state; the
//! clock of samples, snapshots, progress and cancellation belongs to `run::Runner`, so every
//! method behaves the same to every sink. Solvers never see sinks or the service.

pub mod fdtd;
pub mod lumped;
pub mod motion;
pub mod probe;
pub mod sph;

pub use probe::{BodyState, FieldFrame, Health, LineFrame, ProbeFrame, ProbeValue};

use crate::scene::{Method, Scene};
use std::fmt;

/// What one solver step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepStats {
    /// The step's size, s.
    pub dt: f64,
}

/// Where and why a run left the range its method can represent.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Divergence {
    /// Step number at which it was detected (1-based: the step that produced it).
    pub step: u64,
    /// Simulated time, s.
    pub time: f64,
    /// What diverged: a spring, a particle, a probe.
    pub location: String,
    /// Why, in words a user can act on.
    pub cause: String,
}

impl fmt::Display for Divergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "diverged at step {}, t = {:.6e} s, {}: {}",
            self.step, self.time, self.location, self.cause
        )
    }
}

/// A solver step that could not continue.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("{0}")]
    Diverged(Divergence),
    /// The device a solver runs on failed (lost, out of memory, an error it reported): the
    /// run ends as failed, not diverged, keeping what it recorded.
    #[error("the GPU failed: {0}")]
    Device(String),
}

/// Which implementation runs a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// The best available implementation of the scene's method.
    Auto,
    /// The 1-D lumped mass model on the CPU.
    Lumped,
    /// The SPH reference solver on the CPU (f64, rayon).
    SphCpu,
    /// The SPH solver on a GPU (wgpu, float32 with perturbation variables).
    SphGpu,
    /// Linear acoustics on a staggered grid on the CPU (f64, rayon).
    Fdtd,
}

impl Backend {
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::Lumped => "lumped",
            Backend::SphCpu => "sph-cpu",
            Backend::SphGpu => "sph-gpu",
            Backend::Fdtd => "fdtd",
        }
    }
}

/// What a solver is, for the run record.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimInfo {
    pub method: &'static str,
    pub backend: &'static str,
    /// The compute device: "cpu (N threads)" or a GPU adapter's name.
    pub adapter: String,
    /// Spatial dimension, 1..=3.
    pub dims: usize,
    /// Degrees of freedom updated per step (masses, particles, cells).
    pub elements: usize,
    /// Unit of `elements`: "masses", "particles", "cells".
    pub element_name: &'static str,
    /// Nominal time step, s.
    pub dt: f64,
    /// Wall time building the solver took, s, where the solver measures it (SPH).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub set_up_seconds: Option<f64>,
    /// GPU solvers: whether the device's kernels had been compiled by an earlier run in this
    /// process (true: reused, so `set_up_seconds` excludes compiling them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kernels_reused: Option<bool>,
}

/// A solver as the Runner drives it.
pub trait Simulation: Send {
    fn info(&self) -> SimInfo;
    /// Simulated time of the current state, s.
    fn time(&self) -> f64;
    /// Steps taken so far.
    fn steps(&self) -> u64;
    /// Advances one solver step.
    fn step(&mut self) -> Result<StepStats, SimError>;
    /// Advances one step, then more while `time() < until`, `max` at most, pushing the probe
    /// frame of the state after each step (what `sample` would give there) into `frames`.
    /// On an error, `frames` holds the steps before the failing one. Methods that run steps
    /// in batches on a device (sph-gpu) take several; the default takes one.
    fn advance(
        &mut self,
        until: f64,
        max: usize,
        frames: &mut Vec<ProbeFrame>,
    ) -> Result<(), SimError> {
        let _ = (until, max);
        self.step()?;
        let mut frame = ProbeFrame::default();
        self.sample(&mut frame);
        frames.push(frame);
        Ok(())
    }
    /// Fills `frame.values` (one per scene probe, in scene order) at `time()`.
    fn sample(&mut self, frame: &mut ProbeFrame);
    /// Fills each line (one per scene line, in scene order) at `time()`.
    fn sample_lines(&mut self, lines: &mut [LineFrame]);
    /// Energy, mass and range figures of the current state.
    fn health(&self) -> Health;
    /// Fills a snapshot of the state at `time()`; false when the method has none to give.
    fn snapshot(&mut self, _frame: &mut FieldFrame) -> bool {
        false
    }
    /// The rigid bodies' states at `time()` (none by default).
    fn bodies(&self, out: &mut Vec<BodyState>) {
        out.clear();
    }
    /// Why what `sample`, `sample_lines`, `health` or `snapshot` gave cannot be trusted (the
    /// device failed), if it cannot; the run then ends as failed before recording it.
    fn fault(&self) -> Option<String> {
        None
    }
}

/// Why a scene could not be turned into a solver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error("backend `{backend}` cannot run method `{method}`; use {supported}")]
    Unsupported {
        backend: &'static str,
        method: &'static str,
        supported: &'static str,
    },
    /// `sph-gpu` was asked for and cannot run here or cannot run this scene.
    #[error("sph-gpu: {0}")]
    Gpu(String),
}

/// Picks the backend `auto` stands for.
pub fn resolve_backend(method: Method, backend: Backend) -> Result<Backend, BuildError> {
    match (method, backend) {
        (Method::Lumped, Backend::Auto | Backend::Lumped) => Ok(Backend::Lumped),
        (Method::Sph, Backend::Auto | Backend::SphCpu) => Ok(Backend::SphCpu),
        (Method::Sph, Backend::SphGpu) => Ok(Backend::SphGpu),
        (Method::Fdtd, Backend::Auto | Backend::Fdtd) => Ok(Backend::Fdtd),
        (Method::Fdtd, other) => Err(BuildError::Unsupported {
            backend: other.as_str(),
            method: "fdtd",
            supported: "--backend fdtd (or auto)",
        }),
        (Method::Lumped, other) => Err(BuildError::Unsupported {
            backend: other.as_str(),
            method: "lumped",
            supported: "--backend lumped (or auto)",
        }),
        (Method::Sph, other) => Err(BuildError::Unsupported {
            backend: other.as_str(),
            method: "sph",
            supported: "--backend sph-cpu or sph-gpu (or auto)",
        }),
    }
}

/// Builds the solver for a validated scene. `auto` runs SPH on a hardware GPU when one is
/// present and the scene is one `sph-gpu` runs, else on `sph-cpu`. GPU runs share the
/// process's device (`device::shared`), so a second run reuses the kernels the first
/// compiled.
pub fn build(scene: &Scene, backend: Backend) -> Result<Box<dyn Simulation>, BuildError> {
    use sph::gpu::{Formulation, GpuSph, device};
    let cpu = |scene: &Scene| -> Box<dyn Simulation> {
        let dims = scene.sph.as_ref().map_or(1, |p| p.dims);
        match dims {
            1 => Box::new(sph::SphSolver::<1>::new(scene)),
            2 => Box::new(sph::SphSolver::<2>::new(scene)),
            _ => Box::new(sph::SphSolver::<3>::new(scene)),
        }
    };
    let resolved = resolve_backend(scene.method(), backend)?;
    match resolved {
        Backend::Lumped | Backend::Auto => Ok(Box::new(lumped::LumpedModel::new(scene))),
        Backend::SphCpu if backend == Backend::Auto => {
            match device::shared(false)
                .map_err(|e| e.to_string())
                .and_then(|gpu| GpuSph::new(scene, gpu, Formulation::Perturbation))
            {
                Ok(gpu) => Ok(Box::new(gpu)),
                Err(why) => {
                    tracing::debug!("auto: SPH on sph-cpu ({why})");
                    Ok(cpu(scene))
                }
            }
        }
        Backend::SphCpu => Ok(cpu(scene)),
        Backend::Fdtd => Ok(Box::new(fdtd::Fdtd::new(scene))),
        Backend::SphGpu => {
            let gpu = device::shared(true).map_err(|e| BuildError::Gpu(e.to_string()))?;
            let solver =
                GpuSph::new(scene, gpu, Formulation::Perturbation).map_err(BuildError::Gpu)?;
            Ok(Box::new(solver))
        }
    }
}

/// A rough cost of a scene, before running it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CostEstimate {
    pub method: &'static str,
    pub elements: usize,
    pub element_name: &'static str,
    pub dims: usize,
    pub dt: f64,
    pub steps: u64,
    /// Bytes of solver state.
    pub memory_bytes: u64,
    /// Probe samples the run file will hold.
    pub probe_samples: u64,
    /// Bytes the run file may take, before compression: probe samples, line frames,
    /// field snapshots and diagnostics at their recorded sizes (an upper bound; zstd chunks
    /// make it 3–5× smaller).
    pub file_bytes: u64,
    /// Wall time at the throughput this estimate assumes, s.
    pub seconds: f64,
    /// Throughput assumed for `seconds`, element-updates per second.
    pub assumed_rate: f64,
}

/// Estimates what running a scene costs.
pub fn estimate(scene: &Scene) -> CostEstimate {
    let probe_samples = ((scene.duration() * scene.file.output.sample_rate).floor() as u64 + 1)
        * scene.file.probes.len() as u64;
    let records = |rate: f64| (scene.duration() * rate).floor() + 1.0;
    let out = &scene.file.output;
    let line_points: f64 = scene.file.lines.iter().map(|l| l.points as f64).sum();
    // A probe sample's JSON message and record (~160 B with three velocity components),
    // a line point's position and pressure (~40 B), a snapshot point's 7 float32 (28 B),
    // a diagnostics record (~400 B).
    let file_bytes = |elements: usize| {
        (probe_samples as f64 * 160.0
            + records(out.line_rate) * line_points * 40.0
            + out
                .field_rate
                .map_or(0.0, |r| records(r) * elements as f64 * 28.0)
            + records(out.diagnostics_rate) * 400.0) as u64
    };
    match scene.method() {
        Method::Lumped => {
            let p = scene.lumped.expect("validated lumped scene");
            let steps = (scene.duration() / p.dt).ceil() as u64;
            let rate = lumped::ESTIMATED_UPDATES_PER_SECOND;
            CostEstimate {
                method: "lumped",
                elements: p.masses,
                element_name: "masses",
                dims: 1,
                dt: p.dt,
                steps,
                memory_bytes: (p.masses * lumped::BYTES_PER_MASS) as u64,
                probe_samples,
                file_bytes: file_bytes(p.masses),
                seconds: steps as f64 * p.masses as f64 / rate,
                assumed_rate: rate,
            }
        }
        Method::Fdtd => {
            let p = scene.fdtd.as_ref().expect("validated FDTD scene");
            let steps = (scene.duration() / p.dt).ceil() as u64;
            let rate = fdtd::ESTIMATED_CELL_UPDATES_PER_SECOND;
            let cells = p.cell_count();
            CostEstimate {
                method: "fdtd",
                elements: cells,
                element_name: "cells",
                dims: p.dims,
                dt: p.dt,
                steps,
                memory_bytes: (cells * fdtd::bytes_per_cell(p.dims)) as u64,
                probe_samples,
                file_bytes: file_bytes(cells),
                seconds: steps as f64 * cells as f64 / rate,
                assumed_rate: rate,
            }
        }
        Method::Sph => {
            let p = scene.sph.as_ref().expect("validated SPH scene");
            let steps = (scene.duration() / p.dt).ceil() as u64;
            // The staggered integrator's second neighbour pass: x1.79 per step (2-D box,
            // alternating runs, docs/studies.md "Cost").
            let staggered = scene
                .file
                .sph
                .as_ref()
                .is_some_and(|s| s.integrator == crate::scene::Integrator::Staggered);
            let rate = sph::ESTIMATED_PARTICLE_STEPS_PER_SECOND[p.dims - 1]
                / if staggered { 1.79 } else { 1.0 };
            CostEstimate {
                method: "sph",
                elements: p.max_particles,
                element_name: "particles",
                dims: p.dims,
                dt: p.dt,
                steps,
                memory_bytes: (p.max_particles * sph::bytes_per_particle(p.dims)) as u64,
                probe_samples,
                file_bytes: file_bytes(p.max_particles),
                seconds: steps as f64 * p.max_particles as f64 / rate,
                assumed_rate: rate,
            }
        }
    }
}
