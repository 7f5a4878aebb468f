//! `sph-gpu`: the SPH solver on wgpu compute shaders, float32 with perturbation variables.
//!
//! The step is the CPU solver's list of stages, each a WGSL kernel (shaders/*.wgsl, one per
//! kernel, all appended to common.wgsl): `density` (summation only), `walls` (Adami only),
//! `interactions`, `time_step` (a reduction), then `leapfrog` (with the health check) and
//! `neighbours` (mirror images, cell index and count, prefix sum, counting sort), with stage
//! `control` (shaders/control.wgsl) between and after them. Particle arrays never leave the
//! device during a run: steps run in batches of up to `BATCH` per submission, the device
//! choosing dt and stopping the batch itself (`GpuSph::advance`), and the host reads back
//! each batch's records and probe samples at once (a few kB), diagnostics and snapshots
//! only when asked. The kernels are compiled once per device (`pipelines`, held by
//! `device::Gpu`); a run makes only its buffers and bind groups.
//!
//! Both solvers start from the same particles: `SphSolver::setup` builds them. What this
//! backend runs: continuity and summation density, artificial viscosity, energy, ideal gas
//! (gauge) and Tait, XSPH, gravity, CFL or fixed dt, pistons, dynamic, mirror (free-slip,
//! no-slip, corner), Adami and the face-force walls (Lennard-Jones, Monaghan, first-principle
//! and first-principle-lattice, each also mirrored, with continuity density), up to `MAX_MEDIA`
//! media (each particle's medium in its role word, each medium's constants in
//! `Params::media`), a variable h with continuity density (`h_of` in common.wgsl; the cell
//! grid sized for `H_MARGIN` times the largest h at the start). Scenes that need rigid
//! bodies, or a variable h with summation density, are refused with a clear error (they run
//! on `sph-cpu`).

mod batch;
mod build;
pub mod device;
pub mod params;
pub mod pipelines;
mod readback;
mod record;

use super::kernel::{EdgeIntegrals, FaceIntegrals};
use super::solver::{self, Bounds, COLLAPSED_DT_FRACTION, Checked, FluidSample, SolverCore};
use super::stages::{RATE_STAGES, StageOutputs};
use super::{ParticleCounts, Setup, SphSolver, Stage, StagePlan, walls};
use crate::scene::{
    DeltaForm, DensityMode, EosKind, Face, Medium, Scene, Stabilisation, WallModel,
};
use crate::sim::motion::Motion;
use crate::sim::probe::{FieldFrame, Health, LineFrame, ProbeFrame, ProbeValue};
use crate::sim::{Divergence, SimError, SimInfo, Simulation, StepStats};
use device::Gpu;
use params::{
    CLOCK_OFFSET, Clock, HISTORY_OFFSET, MAX_MEDIA, N_POINTS_OFFSET, Params, RECORD_BYTES, WG,
    counter, face_model, flag, halt, motion, role, split_time, state,
};
use pipelines::{Pipelines, STORAGE_BINDINGS};
use std::sync::Arc;
use wgpu::util::DeviceExt;

const COMMON: &str = include_str!("shaders/common.wgsl");

/// With a variable h, the cell grid covers h up to this many times the largest h at the
/// start (the neighbour search's cost grows with its d-th power).
pub const H_MARGIN: f64 = 1.25;

/// Every kernel: (file stem, entry point, source without the common header).
pub const KERNELS: [(&str, &str, &str); 17] = [
    (
        "images",
        "images_build",
        include_str!("shaders/images.wgsl"),
    ),
    ("cells", "cells_count", include_str!("shaders/cells.wgsl")),
    ("scan", "scan_blocks", include_str!("shaders/scan.wgsl")),
    ("scan", "scan_sums", include_str!("shaders/scan.wgsl")),
    ("scan", "scan_add", include_str!("shaders/scan.wgsl")),
    ("scatter", "scatter", include_str!("shaders/scatter.wgsl")),
    (
        "interactions",
        "interactions",
        include_str!("shaders/interactions.wgsl"),
    ),
    (
        "time_step",
        "time_step",
        include_str!("shaders/time_step.wgsl"),
    ),
    (
        "leapfrog",
        "leapfrog",
        include_str!("shaders/leapfrog.wgsl"),
    ),
    (
        "sample",
        "sample_points",
        include_str!("shaders/sample.wgsl"),
    ),
    ("walls", "adami_walls", include_str!("shaders/walls.wgsl")),
    ("density", "density", include_str!("shaders/density.wgsl")),
    ("control", "clock", include_str!("shaders/control.wgsl")),
    ("control", "record", include_str!("shaders/control.wgsl")),
    (
        "leapfrog",
        "staggered",
        include_str!("shaders/leapfrog.wgsl"),
    ),
    (
        "scatter",
        "order_cells",
        include_str!("shaders/scatter.wgsl"),
    ),
    ("leapfrog", "sponge", include_str!("shaders/leapfrog.wgsl")),
];

/// Indices into `KERNELS` of the kernels a step dispatches by name.
mod entry {
    pub const INTERACTIONS: usize = 6;
    pub const TIME_STEP: usize = 7;
    pub const LEAPFROG: usize = 8;
    pub const SAMPLE: usize = 9;
    pub const WALLS: usize = 10;
    pub const DENSITY: usize = 11;
    pub const CLOCK: usize = 12;
    pub const RECORD: usize = 13;
    pub const STAGGERED: usize = 14;
    pub const ORDER_CELLS: usize = 15;
    pub const SPONGE: usize = 16;
}

/// The indirect dispatch sizes in the `args` buffer (three workgroup counts each), which
/// stage `control` zeroes when a batch stops.
mod size {
    pub const FLUID: usize = 0;
    pub const ALL: usize = 1;
    pub const ITEMS: usize = 2;
    pub const CELLS: usize = 3;
    pub const ONE_GROUP: usize = 4;
    pub const PROBES: usize = 5;
    pub const COUNT: usize = 6;
}

/// Most steps one submission runs: each keeps its record and probe samples on the device
/// (a few kB), and the host reads them back once per batch.
pub const BATCH: usize = 64;

/// The full WGSL text of a kernel file: the constants shared with the host
/// (`params::wgsl_constants`), the common header, then the kernel.
pub fn shader_source(kernel: &str) -> String {
    format!("{}\n{COMMON}\n{kernel}", params::wgsl_constants())
}

/// The stages this backend times with timestamp queries (`Stage::Health` runs inside
/// `Stage::Leapfrog` here), in the order of `Stage::ALL`.
pub const TIMED_STAGES: [Stage; 9] = [
    Stage::Density,
    Stage::Walls,
    Stage::Interactions,
    Stage::TimeStep,
    Stage::Leapfrog,
    Stage::Neighbours,
    Stage::Staggered,
    Stage::Sponge,
    Stage::Probes,
];

/// The place of `stage` in `TIMED_STAGES` (its timestamps are queries 2k and 2k + 1).
fn timed_index(stage: Stage) -> u32 {
    TIMED_STAGES
        .iter()
        .position(|s| *s == stage)
        .expect("a stage sph-gpu times") as u32
}

/// Timestamp queries around each stage (two per stage), and what they summed to.
struct Timing {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
    /// Nanoseconds in each of `TIMED_STAGES`, over `steps` steps.
    ns: [f64; TIMED_STAGES.len()],
    steps: u64,
}

/// Index of each storage buffer in `Buffers::storage`: binding `slot + 1` of common.wgsl.
mod slot {
    pub const ORIGIN: usize = 0;
    pub const DISP: usize = 1;
    pub const VEL_NOW: usize = 3;
    pub const THERMO: usize = 4;
    pub const RATES_A: usize = 5;
    pub const RATES_B: usize = 6;
    pub const IMAGES: usize = 7;
    pub const COUNTERS: usize = 8;
    pub const CELL_OF: usize = 9;
    pub const SORTED: usize = 12;
    pub const POINTS: usize = 14;
    pub const SAMPLES: usize = 15;
}

/// How the float32 state is held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formulation {
    /// Lattice origin + displacement, ρ − ρ0, e − e0, gauge pressure (the default).
    Perturbation,
    /// Absolute positions, density, energy and pressure: the thesis' failing float32 form.
    Naive,
}

/// Why a scene cannot run on this backend.
pub(crate) fn unsupported(setup: &Setup) -> Option<String> {
    if setup.density_mode == DensityMode::Summation
        && let Some((_, model)) = setup
            .face_walls
            .iter()
            .find(|(_, m)| walls::unit(*m).gpu() == walls::Gpu::ContinuityOnly)
    {
        return Some(format!(
            "{} walls with summation density are not ported to sph-gpu (they want \
             continuity density anyway: `sphonic check` says why); use sph-cpu",
            model.name()
        ));
    }
    if setup.variable_h && setup.density_mode == DensityMode::Summation {
        return Some(
            "variable h (sph.variable_h) with summation density is not ported to sph-gpu \
             (its float32 sum is taken as a change since t = 0, at one h); use continuity \
             density or sph-cpu"
                .into(),
        );
    }
    if setup.media.len() > MAX_MEDIA {
        return Some(format!(
            "sph-gpu holds at most {MAX_MEDIA} media (the scene's and {} of sph.media); this \
             scene has {}: use sph-cpu",
            MAX_MEDIA - 1,
            setup.media.len()
        ));
    }
    if setup.bodies > 0 {
        return Some("rigid bodies are not ported to sph-gpu yet; use sph-cpu".into());
    }
    if let Stabilisation::DeltaSph {
        form: DeltaForm::Antuono,
        ..
    } = setup.stabilisation
    {
        return Some(
            "sph.stabilisation delta-sph with form = \"antuono\" (the renormalised density \
             gradients) is not ported to sph-gpu yet; use sph-cpu, or form = \"molteni\""
                .into(),
        );
    }
    None
}

fn setup_of(scene: &Scene) -> Setup {
    let dims = scene.sph.as_ref().map_or(1, |p| p.dims);
    match dims {
        1 => SphSolver::<1>::new(scene).setup(),
        2 => SphSolver::<2>::new(scene).setup(),
        _ => SphSolver::<3>::new(scene).setup(),
    }
}

/// A medium's constants as the GPU solver stores them, in f64 on the host.
#[derive(Debug, Clone, Copy)]
struct Gas {
    medium: Medium,
    rho0: f64,
    e0: f64,
    gamma: f64,
    tait_b: f64,
    liquid: bool,
    naive: bool,
    /// Stored density and energy are deviations from these (ρ0 and e0; 0 when naive).
    rho_ref: f64,
    e_ref: f64,
}

impl Gas {
    fn new(m: &Medium, e0: f64, naive: bool) -> Gas {
        let liquid = m.eos == EosKind::Tait;
        Gas {
            medium: *m,
            rho0: m.density,
            e0,
            gamma: m.gamma,
            tait_b: if liquid { m.tait_b() } else { 0.0 },
            liquid,
            naive,
            rho_ref: if naive { 0.0 } else { m.density },
            e_ref: if naive { 0.0 } else { e0 },
        }
    }

    /// The two rows of `Params::media` (see shaders/common.wgsl `fn medium`).
    fn rows(&self, scene: &Gas) -> [[f32; 4]; 2] {
        [
            [
                self.rho0 as f32,
                self.e0 as f32,
                self.gamma as f32,
                self.tait_b as f32,
            ],
            [
                self.rho_ref as f32,
                self.e_ref as f32,
                self.liquid as u32 as f32,
                (self.rho_ref - scene.rho_ref) as f32,
            ],
        ]
    }

    /// Gauge pressure p − p0 from stored density and energy (as `gauge_pressure` in
    /// shaders/common.wgsl, in f64).
    fn gauge(&self, p0: f64, rho_s: f32, e_s: f32) -> f64 {
        let (rho_s, e_s) = (rho_s as f64, e_s as f64);
        if self.liquid {
            let rho = self.rho_ref + rho_s;
            return self.tait_b * ((rho / self.rho0).powf(self.gamma) - 1.0);
        }
        if self.naive {
            (self.gamma - 1.0) * rho_s * e_s - p0
        } else {
            // (γ − 1)(ρ e − ρ0 e0) without forming ρ e.
            (self.gamma - 1.0) * (self.rho0 * e_s + rho_s * self.e0 + rho_s * e_s)
        }
    }
}

/// The first particles read back: positions, velocities, stored (ρ½, e½, ρ, e).
type Particles = (Vec<[f64; 3]>, Vec<[f32; 4]>, Vec<[f32; 4]>);

/// Device buffers of one run.
struct Buffers {
    params: wgpu::Buffer,
    params_now: wgpu::Buffer,
    /// The parameters of the staggered integrator's second pass (`state::HALF`).
    params_half: wgpu::Buffer,
    origin: wgpu::Buffer,
    disp: wgpu::Buffer,
    vel_now: wgpu::Buffer,
    thermo: wgpu::Buffer,
    counters: wgpu::Buffer,
    points: wgpu::Buffer,
    samples: wgpu::Buffer,
    /// The steps' indirect dispatch sizes (`size`), bound to stage `control` alone.
    args: wgpu::Buffer,
    /// Every storage buffer, in binding order (the bind group refers to them).
    storage: Vec<wgpu::Buffer>,
    /// Bytes of device memory in all.
    bytes: u64,
}

/// The SPH solver on a GPU.
pub struct GpuSph {
    gpu: Gpu,
    /// The device's compiled kernels (`Gpu::pipelines`), and whether an earlier run on it
    /// had compiled them.
    pipelines: Arc<Pipelines>,
    pipelines_cached: bool,
    /// Per kernel (`KERNELS` order), its bind groups with the parameters of each `state`:
    /// before (0) and after (1) the leapfrog, and after it with the half-step velocity (2).
    /// Each holds only the buffers that kernel uses (`Pipelines`).
    bind: Vec<[wgpu::BindGroup; 3]>,
    /// Group 1 of stage `control`: the `args` buffer.
    control_bind: wgpu::BindGroup,
    /// Stage timestamps, when `enable_stage_timing` turned them on.
    timing: Option<Timing>,
    /// Probe samples read back with step `.0`.
    cached: Option<(u64, Vec<ProbeValue>)>,
    buf: Buffers,
    p: Params,
    formulation: Formulation,
    n: usize,
    n_fluid: usize,
    dims: usize,
    cells: u32,
    /// The stage plan, time, steps and Δt (shared with sph-cpu); its `set_up_seconds`
    /// includes compiling the kernels, when `new` did.
    core: SolverCore,
    /// The kernel's support and the particle spacing, m (the divergence diagnosis).
    support: f64,
    /// With a variable h, the largest h the cell grid covers, m (else the fixed h).
    h_limit: f64,
    spacing: f64,
    piston: Option<(Face, Motion)>,
    mirrors: Vec<(Face, bool, bool)>,
    /// Face-force walls (Lennard-Jones, Monaghan, first-principle).
    faces: Vec<(Face, WallModel)>,
    /// Impedance faces among them: (face, Z in Pa·s/m).
    impedances: Vec<(Face, f64)>,
    lo: [f64; 3],
    hi: [f64; 3],
    probes: Vec<[f64; 3]>,
    p0: f64,
    /// Every medium (the scene's first) and each particle's.
    gases: Vec<Gas>,
    medium_of: Vec<u8>,
    mass_host: Vec<f64>,
    /// Whether any boundary particle is an Adami wall particle (stage `walls` runs).
    adami: bool,
    pairs: u64,
    images: u32,
    /// Submissions that ran steps (one per batch).
    submissions: u64,
}

fn kernel_code(kind: crate::scene::KernelKind) -> u32 {
    match kind {
        crate::scene::KernelKind::CubicSpline => 0,
        crate::scene::KernelKind::Gaussian => 1,
        crate::scene::KernelKind::WendlandC2 => 2,
    }
}

fn v4(v: [f64; 3]) -> [f32; 4] {
    [v[0] as f32, v[1] as f32, v[2] as f32, 0.0]
}

fn groups(items: u32) -> (u32, u32) {
    let g = items.div_ceil(WG).max(1);
    let x = g.min(65_535);
    (x, g.div_ceil(x))
}

/// The control buffer at the start: counters (dt bound and first bad particle at their
/// reduction's start), the clock (the host writes it before each submission), the records.
fn initial_control() -> Vec<u8> {
    let mut words = vec![0u32; ((HISTORY_OFFSET + RECORD_BYTES * BATCH as u64) / 4) as usize];
    words[counter::DT_BITS] = f32::MAX.to_bits();
    words[counter::FIRST_BAD] = u32::MAX;
    bytemuck::cast_slice(&words).to_vec()
}

/// Sizes a scene needs on the device, checked against the adapter before anything is made.
fn check_fits(gpu: &Gpu, largest: u64, total: u64) -> Result<(), String> {
    let max = gpu.limits.max_storage_buffer_binding_size;
    if largest > max {
        return Err(format!(
            "the scene needs a {largest}-byte buffer ({total} bytes of device memory in all); \
             {} binds at most {max} bytes per buffer: use a coarser spacing or sph-cpu",
            gpu.describe()
        ));
    }
    if gpu.limits.max_storage_buffers_per_shader_stage < STORAGE_BINDINGS {
        return Err(format!(
            "{} offers {} storage buffers per shader stage; the SPH kernels need {STORAGE_BINDINGS}",
            gpu.describe(),
            gpu.limits.max_storage_buffers_per_shader_stage
        ));
    }
    Ok(())
}

impl GpuSph {
    pub fn formulation(&self) -> Formulation {
        self.formulation
    }

    /// Bytes of device memory the run holds, and per particle.
    pub fn device_bytes(&self) -> (u64, f64) {
        (self.buf.bytes, self.buf.bytes as f64 / self.n.max(1) as f64)
    }

    /// Neighbour pairs visited in `interactions` so far (each pair counted from both sides).
    pub fn pairs(&self) -> u64 {
        self.pairs
    }

    /// Submissions that ran steps so far: one per batch of steps.
    pub fn submissions(&self) -> u64 {
        self.submissions
    }

    /// Particles in the run.
    pub fn particle_counts(&self) -> ParticleCounts {
        ParticleCounts {
            fluid: self.n_fluid,
            all: self.n,
        }
    }

    /// How many mirror images the image buffer holds now.
    pub fn image_capacity(&self) -> u32 {
        self.p.image_capacity
    }

    /// The device the solver runs on.
    pub fn device(&self) -> &Gpu {
        &self.gpu
    }

    pub fn adapter(&self) -> String {
        self.gpu.describe()
    }
}

/// Each kernel's bind groups (`GpuSph::bind`): what its layout holds, with the parameters of
/// each `state` in turn.
fn bind_groups(
    dev: &wgpu::Device,
    pipelines: &Pipelines,
    params: [&wgpu::Buffer; 3],
    buffers: &[wgpu::Buffer],
) -> Vec<[wgpu::BindGroup; 3]> {
    pipelines
        .kernels
        .iter()
        .map(|kernel| {
            params.map(|params| {
                let entries: Vec<_> = kernel
                    .bindings
                    .iter()
                    .map(|&(binding, _)| wgpu::BindGroupEntry {
                        binding,
                        resource: match binding {
                            0 => params.as_entire_binding(),
                            b => buffers[b as usize - 1].as_entire_binding(),
                        },
                    })
                    .collect();
                dev.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("sph"),
                    layout: &kernel.layout,
                    entries: &entries,
                })
            })
        })
        .collect()
}

impl Simulation for GpuSph {
    fn info(&self) -> SimInfo {
        let (backend, adapter) = ("sph-gpu", self.gpu.describe());
        let reused = Some(self.pipelines_cached);
        self.core.info(backend, adapter, self.dims, self.n, reused)
    }

    fn time(&self) -> f64 {
        self.core.time
    }

    fn steps(&self) -> u64 {
        self.core.steps
    }

    /// One step: a batch of one (see `advance`).
    fn step(&mut self) -> Result<StepStats, SimError> {
        let mut frames = Vec::with_capacity(1);
        self.advance(f64::INFINITY, 1, &mut frames)?;
        Ok(StepStats {
            dt: self.core.dt_prev.unwrap_or(self.core.nominal_dt),
        })
    }

    /// Up to `max` steps (`BATCH` at most) in one submission, stopping on the device once
    /// the time reaches `until`: rates, time step, clock, leapfrog with the health check,
    /// neighbours, probe samples and the step's record, per step, with one readback at the
    /// end; a moving wall's motion is evaluated on the device at each step's time (stage
    /// `clock`, from the constants `write_clock` anchors at the batch's start). Stage-timed
    /// steps take one step per submission.
    fn advance(
        &mut self,
        until: f64,
        max: usize,
        frames: &mut Vec<ProbeFrame>,
    ) -> Result<(), SimError> {
        self.check_device()?;
        let max = if self.timing.is_some() {
            1
        } else {
            max.clamp(1, BATCH)
        };
        let k = match self.core.fixed_dt {
            Some(dt) => {
                let (mut t, mut k) = (self.core.time + dt, 1);
                while k < max && t < until {
                    t += dt;
                    k += 1;
                }
                k
            }
            // The device stops at `until`; the estimate only bounds the work recorded.
            None => {
                let dt = self.core.dt_prev.unwrap_or(self.core.nominal_dt);
                let ahead = ((until - self.core.time) / dt).ceil();
                if ahead.is_finite() {
                    (ahead.max(0.0) as usize).saturating_add(1).min(max)
                } else {
                    max
                }
            }
        };
        self.write_params();
        let until = if self.core.fixed_dt.is_some() {
            f64::INFINITY
        } else {
            until
        };
        self.run_batch(k, self.core.fixed_dt, until, frames)
    }

    fn sample(&mut self, frame: &mut ProbeFrame) {
        frame.time = self.core.time;
        frame.values = match &self.cached {
            Some((steps, values)) if *steps == self.core.steps => values.clone(),
            _ => {
                let probes = self.probes.clone();
                self.sample_points(&probes)
            }
        };
    }

    fn sample_lines(&mut self, lines: &mut [LineFrame]) {
        for line in lines.iter_mut() {
            line.time = self.core.time;
            let values = self.sample_points(&line.positions);
            for (k, v) in values.into_iter().enumerate() {
                line.pressure[k] = v.pressure;
                line.density[k] = v.density;
                line.velocity[k] = v.velocity;
            }
        }
    }

    fn snapshot(&mut self, frame: &mut FieldFrame) -> bool {
        let (pos, vel, thermo) = self.read_particles(self.n_fluid);
        frame.time = self.core.time;
        frame.positions = pos.iter().map(|x| x.map(|c| c as f32)).collect();
        frame.velocity = vel.iter().map(|v| [v[0], v[1], v[2]]).collect();
        frame.pressure = thermo
            .iter()
            .enumerate()
            .map(|(a, t)| self.gauge(a, t[2], t[3]) as f32)
            .collect();
        true
    }

    fn fault(&self) -> Option<String> {
        self.gpu
            .fault()
            .map(|f| format!("{}: {f}", self.gpu.describe()))
    }

    fn health(&self) -> Health {
        let (_, vel, thermo) = self.read_particles(self.n_fluid);
        let fluid = (0..self.n_fluid).map(|a| {
            let g = &self.gases[self.medium_of[a] as usize];
            // Stored energy is e − e0 (f64 e0 of its medium) in the perturbation form, e in
            // the naive one.
            FluidSample {
                mass: self.mass_host[a],
                speed_squared: (0..3).map(|k| (vel[a][k] as f64).powi(2)).sum::<f64>(),
                stored: thermo[a][3] as f64 + g.e_ref - g.e0,
                gauge: self.gauge(a, thermo[a][2], thermo[a][3]),
                density: thermo[a][2] as f64 + g.rho_ref,
                medium: &g.medium,
            }
        });
        let (images, boundary) = (self.images as usize, self.n - self.n_fluid);
        solver::health(fluid, self.core.c0, images, boundary)
    }
}

impl std::fmt::Debug for GpuSph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuSph")
            .field("adapter", &self.gpu.describe())
            .field("particles", &self.n)
            .finish()
    }
}
