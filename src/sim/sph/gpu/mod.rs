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
//! `Params::media`). Scenes that need variable h or rigid bodies are refused with a clear
//! error (they run on `sph-cpu`).

pub mod device;
pub mod params;
pub mod pipelines;

use super::kernel::{EdgeIntegrals, FaceIntegrals};
use super::solver::{self, Bounds, Checked, FluidSample, SolverCore};
use super::stages::{RATE_STAGES, StageOutputs};
use super::{ParticleCounts, Setup, SphSolver, Stage, StagePlan, walls};
use crate::scene::{
    DeltaForm, DensityMode, EosKind, Face, Medium, PressureMode, Scene, Stabilisation, WallModel,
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

/// Every kernel: (file stem, entry point, source without the common header).
pub const KERNELS: [(&str, &str, &str); 15] = [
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
pub const TIMED_STAGES: [Stage; 8] = [
    Stage::Density,
    Stage::Walls,
    Stage::Interactions,
    Stage::TimeStep,
    Stage::Leapfrog,
    Stage::Neighbours,
    Stage::Staggered,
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

/// Index of each storage buffer in `Buffers::_all`: binding `slot + 1` of common.wgsl.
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
    if setup.variable_h {
        return Some(
            "variable h (sph.variable_h) is not ported to sph-gpu yet; use sph-cpu".into(),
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
    _all: Vec<wgpu::Buffer>,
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
    /// Bind groups with the parameters of each `state`: before (0) and after (1) the
    /// leapfrog, and after it with the half-step velocity (2).
    bind: [wgpu::BindGroup; 3],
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
    spacing: f64,
    piston: Option<(Face, Motion)>,
    mirrors: Vec<(Face, bool, bool)>,
    /// Face-force walls (Lennard-Jones, Monaghan, first-principle).
    faces: Vec<(Face, WallModel)>,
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
    /// Builds the solver for a scene on `gpu`.
    pub fn new(scene: &Scene, gpu: Gpu, formulation: Formulation) -> Result<GpuSph, String> {
        let started = std::time::Instant::now();
        let s = setup_of(scene);
        if let Some(why) = unsupported(&s) {
            return Err(why);
        }
        let naive = formulation == Formulation::Naive;
        let n = s.pos.len();
        let n_fluid = s.n_fluid;
        let m = s.medium;
        let support = s.kernel.support();
        // Cell grid over the whole travel of the particles and images.
        let mut cells = [1u32; 4];
        for (d, c) in cells.iter_mut().enumerate().take(s.dims) {
            *c = ((s.grid_hi[d] - s.grid_lo[d]) / support).ceil().max(1.0) as u32;
        }
        cells[3] = cells[0] * cells[1] * cells[2];
        // Room for mirror images (grown when a step needs more); none without mirror faces.
        let image_capacity = if s.mirrors.is_empty() {
            0
        } else {
            (2 * s.images + 1024).min(8 * n_fluid.max(1)) as u32
        };
        let gases: Vec<Gas> = s
            .media
            .iter()
            .map(|(m, e0)| Gas::new(m, *e0, naive))
            .collect();
        let mut media = [[0.0f32; 4]; 2 * MAX_MEDIA];
        for (k, g) in gases.iter().enumerate() {
            let [a, b] = g.rows(&gases[0]);
            media[2 * k] = a;
            media[2 * k + 1] = b;
        }
        let mut p = Params {
            n: n as u32,
            n_fluid: n_fluid as u32,
            dims: s.dims as u32,
            image_capacity,
            cells,
            grid_lo: v4(s.grid_lo),
            kernel: kernel_code(s.kernel.kind),
            naive: naive as u32,
            n_media: gases.len() as u32,
            n_mirrors: s.mirrors.len() as u32,
            h: s.kernel.smoothing_length as f32,
            support: support as f32,
            inv_cell: (1.0 / support) as f32,
            norm: s.kernel.norm() as f32,
            alpha: s.alpha as f32,
            beta: s.beta as f32,
            xsph: s.xsph as f32,
            p0: m.pressure as f32,
            p_offset: match (naive, s.pressure_mode) {
                (false, PressureMode::Gauge) => 0.0,
                _ => m.pressure as f32,
            },
            n_points: 0,
            gravity: v4(s.gravity),
            check_tolerance: (0.5 * s.spacing) as f32,
            summation: (s.density_mode == DensityMode::Summation) as u32,
            n_faces: s.face_walls.len() as u32,
            lj_r0: (0.5 * s.spacing) as f32,
            lj_d: (m.sound_speed * m.sound_speed) as f32,
            mk_a: (0.01 * m.sound_speed * m.sound_speed / s.kernel.smoothing_length) as f32,
            table_scale: (FaceIntegrals::NODES as f64 / support) as f32,
            piston: match &s.piston {
                Some((face, _)) => [
                    face.axis() as f32,
                    2.0 - face.is_min() as u8 as f32,
                    0.0,
                    0.0,
                ],
                None => [0.0; 4],
            },
            media,
            staggered: s.staggered as u32,
            stabilisation: match s.stabilisation {
                Stabilisation::None => params::stabilisation::NONE,
                Stabilisation::DeltaSph { .. } => params::stabilisation::DELTA_SPH,
                Stabilisation::Riemann { .. } => params::stabilisation::RIEMANN,
            },
            stab_a: match s.stabilisation {
                Stabilisation::DeltaSph { delta, .. } => {
                    2.0 * delta * s.kernel.smoothing_length * m.sound_speed
                }
                Stabilisation::Riemann { eta, .. } => eta,
                Stabilisation::None => 0.0,
            } as f32,
            stab_b: matches!(
                s.stabilisation,
                Stabilisation::Riemann {
                    limit_density: true,
                    ..
                }
            ) as u32,
            ..Params::default()
        };
        if s.mirrors.len() > 6 || s.face_walls.len() > 6 {
            return Err("more than 6 mirror or face-force walls".into());
        }
        // The flat-wall integrals, only where a first-principle face reads them, then the
        // moving wall's velocity table, if it follows one, then the edge tables.
        let mut face_table: Vec<[f32; 4]> = if s
            .face_walls
            .iter()
            .any(|(_, m)| m.first_principle().is_some())
        {
            let (fp, fp_gamma) = s.face_integrals.nodes();
            let (lat, lat_gamma) = s.lattice_integrals.nodes();
            (0..=FaceIntegrals::NODES)
                .map(|i| [fp[i], lat[i], fp_gamma[i], lat_gamma[i]].map(|v| v as f32))
                .collect()
        } else {
            vec![[0.0, 0.0, 1.0, 1.0]; 2]
        };
        p.face_nodes = face_table.len() as u32;
        if let Some((
            _,
            Motion::Table {
                time,
                velocity,
                displacement,
            },
        )) = &s.piston
        {
            face_table.extend(
                (0..time.len())
                    .map(|i| [time[i], velocity[i], displacement[i], 0.0].map(|v| v as f32)),
            );
        }
        // Where first-principle faces meet: the edge rows (E, Q continuum and lattice),
        // then the corner rows (3-D).
        if !s.edge_integrals.is_empty() {
            let [e, q, f, o] = s.edge_integrals.nodes();
            let [el, ql, fl, ol] = if s.lattice_edge_integrals.is_empty() {
                [e, q, f, o]
            } else {
                s.lattice_edge_integrals.nodes()
            };
            p.tables = [
                face_table.len() as u32,
                (face_table.len() + e.len()) as u32,
                EdgeIntegrals::EDGE_NODES as u32,
                EdgeIntegrals::CORNER_NODES as u32,
            ];
            face_table.extend((0..e.len()).map(|i| [e[i], el[i], q[i], ql[i]].map(|v| v as f32)));
            face_table.extend((0..f.len()).map(|i| [f[i], fl[i], o[i], ol[i]].map(|v| v as f32)));
        }
        // Initial state in split form.
        let mut origin = Vec::with_capacity(n);
        let mut disp = Vec::with_capacity(n);
        for a in 0..n {
            let x = s.pos[a];
            let split = !naive || s.role[a] & role::PISTON != 0;
            let mut o: [f32; 4] = if split { v4(x) } else { [0.0; 4] };
            let d: [f32; 4] = std::array::from_fn(|k| {
                if k < 3 {
                    (x[k] - o[k] as f64) as f32
                } else {
                    (s.role[a] | (s.medium_of[a] as u32) << role::MEDIUM_SHIFT) as f32
                }
            });
            o[3] = s.mass[a] as f32;
            origin.push(o);
            disp.push(d);
        }
        let vel: Vec<[f32; 4]> = s.vel.iter().map(|v| v4(*v)).collect();
        let thermo: Vec<[f32; 4]> = (0..n)
            .map(|a| {
                let g = &gases[s.medium_of[a] as usize];
                let r = (s.rho[a] - g.rho_ref) as f32;
                let e = (s.e[a] - g.e_ref) as f32;
                [r, e, r, e]
            })
            .collect();
        // Summation density (stage `density`): each fluid particle's f64 excess at t = 0,
        // and every real particle's displacement at t = 0.
        let mut rest: Vec<[f32; 4]> = Vec::new();
        if s.density_mode == DensityMode::Summation {
            rest = (0..n)
                .flat_map(|a| {
                    let r = s.rest_excess.get(a).copied().unwrap_or(0.0) as f32;
                    [
                        [r, 0.0, 0.0, 0.0],
                        [disp[a][0], disp[a][1], disp[a][2], 0.0],
                    ]
                })
                .collect();
        } else {
            rest.push([0.0; 4]);
        }
        // Points sampled at once: a line's, or the probes; their samples: a line's, or the
        // probes' for each step of a batch.
        let line_points = scene.file.lines.iter().map(|l| l.points).max().unwrap_or(0);
        let point_slots = s.probes.len().max(line_points).max(1);
        let sample_slots = (BATCH * s.probes.len()).max(line_points).max(1);
        let items = n + image_capacity as usize;
        let vec_bytes = 16 * n as u64;
        let blocks = (cells[3] as u64).div_ceil(WG as u64);
        let largest = vec_bytes
            .max(4 * cells[3] as u64 + 4)
            .max(8 * image_capacity as u64)
            .max(4 * items as u64);
        let total_estimate = 7 * vec_bytes
            + 8 * image_capacity as u64
            + 8 * items as u64
            + 8 * cells[3] as u64
            + 4 * blocks;
        check_fits(&gpu, largest, total_estimate)?;

        let dev = &gpu.device;
        let usage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC;
        let init = |label: &str, bytes: &[u8]| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage,
            })
        };
        let zeroed = |label: &str, size: u64| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage,
                mapped_at_creation: false,
            })
        };
        let params_buf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&p),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let buffers = vec![
            init("origin", bytemuck::cast_slice(&origin)),
            init("disp", bytemuck::cast_slice(&disp)),
            init("vel_half", bytemuck::cast_slice(&vel)),
            init("vel_now", bytemuck::cast_slice(&vel)),
            init("thermo", bytemuck::cast_slice(&thermo)),
            zeroed("rates_a", vec_bytes),
            zeroed("rates_b", vec_bytes),
            zeroed("images", 8 * image_capacity as u64),
            init("control", &initial_control()),
            zeroed("cell_of", 4 * items as u64),
            // Zero at creation; the counting sort leaves every count at zero again
            // (scatter.wgsl counts each cell down as it fills it).
            zeroed("cell_count", 4 * cells[3] as u64),
            zeroed("cell_start", 4 * (cells[3] as u64 + 1)),
            zeroed("sorted", 4 * items as u64),
            zeroed("block_sums", 4 * blocks),
            zeroed("points", 16 * point_slots as u64),
            zeroed("samples", 32 * sample_slots as u64),
            init("rest", bytemuck::cast_slice(&rest)),
            init("face_table", bytemuck::cast_slice(&face_table)),
        ];
        let bytes = buffers.iter().map(|b| b.size()).sum::<u64>() + params_buf.size();
        let (pipelines, pipelines_cached) = gpu.pipelines();
        let layout = &pipelines.layout;
        let args = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("args"),
            size: 12 * size::COUNT as u64,
            usage: wgpu::BufferUsages::INDIRECT
                | wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let control_bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("sph-args"),
            layout: &pipelines.args_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: args.as_entire_binding(),
            }],
        });
        let params_now = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params-now"),
            contents: bytemuck::bytes_of(&p),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let params_half = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params-half"),
            contents: bytemuck::bytes_of(&p),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let bind = [
            bind_group(dev, layout, &params_now, &buffers),
            bind_group(dev, layout, &params_buf, &buffers),
            bind_group(dev, layout, &params_half, &buffers),
        ];
        let pick = |i: usize| buffers[i].clone();
        let buf = Buffers {
            origin: pick(slot::ORIGIN),
            disp: pick(slot::DISP),
            vel_now: pick(slot::VEL_NOW),
            thermo: pick(slot::THERMO),
            counters: pick(slot::COUNTERS),
            points: pick(slot::POINTS),
            samples: pick(slot::SAMPLES),
            params: params_buf,
            params_now,
            params_half,
            args,
            _all: buffers,
            bytes,
        };
        p.n_points = s.probes.len() as u32;
        let probe_points: Vec<[f32; 4]> = s.probes.iter().map(|x| v4(*x)).collect();
        if !probe_points.is_empty() {
            gpu.queue
                .write_buffer(&buf.points, 0, bytemuck::cast_slice(&probe_points));
        }
        let mut solver = GpuSph {
            gpu,
            pipelines,
            pipelines_cached,
            bind,
            control_bind,
            timing: None,
            cached: None,
            buf,
            p,
            formulation,
            n,
            n_fluid,
            dims: s.dims,
            cells: cells[3],
            core: SolverCore::new(
                StagePlan::of(
                    s.density_mode == DensityMode::Summation,
                    s.fixed_dt.is_none(),
                    s.staggered,
                ),
                s.fixed_dt,
                s.cfl,
                s.nominal_dt,
                m.sound_speed,
                s.kernel.smoothing_length,
            ),
            support: s.kernel.support(),
            spacing: s.spacing,
            piston: s.piston.clone(),
            mirrors: s.mirrors.clone(),
            faces: s.face_walls.clone(),
            lo: s.lo,
            hi: s.hi,
            probes: s.probes.clone(),
            p0: m.pressure,
            medium_of: s.medium_of.clone(),
            gases,
            mass_host: s.mass.clone(),
            adami: s.role.iter().any(|r| r & role::ADAMI != 0),
            pairs: 0,
            images: 0,
            submissions: 0,
        };
        solver.set_planes();
        solver.rebuild_neighbours()?;
        if solver.p.summation == 1 {
            solver.record_rest_sums();
        }
        solver.core.set_up_seconds = started.elapsed().as_secs_f64();
        tracing::info!(
            seconds = solver.core.set_up_seconds,
            kernels_reused = solver.pipelines_cached,
            compile_seconds = solver.pipelines.build_seconds,
            "sph-gpu: set up"
        );
        match solver.fault() {
            Some(f) => Err(f),
            None => Ok(solver),
        }
    }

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

    /// Replaces the mirror-image buffers with ones for `capacity` images and rebuilds the
    /// neighbour lists; they grow again (to twice the images needed) whenever the scene
    /// needs more, at the start or in any step.
    pub fn with_image_capacity(mut self, capacity: u32) -> Result<GpuSph, String> {
        self.grow_images(capacity)?;
        self.rebuild_neighbours()?;
        Ok(self)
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

    /// The moving wall's (displacement, velocity, acceleration along +axis, velocity) at t,
    /// in f64 as sph-cpu takes them (the acceleration a central difference of the
    /// velocity): the state the device's clock starts a batch from.
    fn wall_at(&self, t: f64) -> [f32; 4] {
        let Some((face, _)) = &self.piston else {
            return [0.0; 4];
        };
        let v = |t: f64| crate::sim::motion::face_velocity(self.piston.as_ref(), *face, t);
        let h = 1e-3 * self.core.nominal_dt;
        let (t0, t1) = ((t - h).max(0.0), t + h);
        [
            crate::sim::motion::face_shift(self.piston.as_ref(), *face, t),
            v(t),
            (v(t1) - v(t0)) / (t1 - t0),
            v(t),
        ]
        .map(|x| x as f32)
    }

    /// The moving wall's motion anchored at t0 (`Clock::motion_kind`, `motion`, `sign`).
    fn motion_at(&self, t0: f64) -> (u32, [f32; 4], f32) {
        let Some((face, m)) = &self.piston else {
            return (motion::NONE, [0.0; 4], 0.0);
        };
        let sign = if face.is_min() { 1.0 } else { -1.0 };
        let (kind, c) = match m {
            Motion::Constant {
                velocity,
                start,
                ramp,
            } => (
                motion::CONSTANT,
                [*velocity as f32, (t0 - start) as f32, *ramp as f32, 0.0],
            ),
            Motion::Sine {
                amplitude,
                omega,
                phase,
            } => (
                motion::SINE,
                [
                    *amplitude as f32,
                    *omega as f32,
                    (omega * t0 + phase).rem_euclid(std::f64::consts::TAU) as f32,
                    m.displacement(t0) as f32,
                ],
            ),
            Motion::Table { time, .. } => (
                motion::TABLE,
                [
                    f32::from_bits(self.p.face_nodes),
                    f32::from_bits(time.len() as u32),
                    0.0,
                    0.0,
                ],
            ),
        };
        (kind, c, sign)
    }

    /// The faces' planes into the parameters: rest positions and zero velocities, the moving
    /// wall's flagged (the device adds its motion: `Control::wall`).
    fn set_planes(&mut self) {
        let naive = self.formulation == Formulation::Naive;
        let moving = |face: Face| matches!(&self.piston, Some((f, _)) if *f == face);
        let rest_of = |face: Face| {
            let d = face.axis();
            if face.is_min() {
                self.lo[d]
            } else {
                self.hi[d]
            }
        };
        // (rest, displacement), or (0, position) in the naive formulation.
        let plane = |face: Face| {
            let rest = rest_of(face);
            if naive {
                (0.0, rest as f32)
            } else {
                (rest as f32, 0.0)
            }
        };
        for (k, &(face, no_slip, corner)) in self.mirrors.iter().enumerate() {
            let (r, s) = plane(face);
            self.p.mirror_a[k] = [face.axis() as f32, r, s, 0.0];
            self.p.mirror_b[k] = [no_slip, corner, moving(face), false].map(|b| b as u8 as f32);
        }
        for (k, &(face, model)) in self.faces.iter().enumerate() {
            let (r, s) = plane(face);
            let (code, factor) = match (model, model.first_principle()) {
                (WallModel::LennardJones, _) => (face_model::LENNARD_JONES, 1.0),
                (WallModel::Monaghan, _) => (face_model::MONAGHAN, 1.0),
                (_, Some(fp)) if fp.lattice => {
                    (face_model::FIRST_PRINCIPLE_LATTICE, fp.velocity_factor())
                }
                (_, Some(fp)) => (face_model::FIRST_PRINCIPLE, fp.velocity_factor()),
                _ => unreachable!("face-force walls are these models"),
            };
            let inward = if face.is_min() { 1.0 } else { -1.0 };
            self.p.faces_a[k] = [face.axis() as f32, inward, code as f32, 0.0];
            self.p.faces_b[k] = [r, s, moving(face) as u8 as f32, factor as f32];
        }
        for d in 0..self.dims.min(3) {
            self.p.face_lo[d] = rest_of(Face::of(d, true)) as f32;
            self.p.face_hi[d] = rest_of(Face::of(d, false)) as f32;
        }
    }

    /// Writes the parameters into both uniform buffers: `params` for the state the next
    /// kernels produce ("next"), `params_now` for the state interactions read, so that one
    /// submission can hold a whole step. The two differ in `state` only: which of
    /// `Control::wall` (the moving wall at t, or at t + dt) the kernels read.
    fn write_params(&self) {
        for (buffer, state) in [
            (&self.buf.params_now, state::NOW),
            (&self.buf.params, state::NEXT),
            (&self.buf.params_half, state::HALF),
        ] {
            let p = Params { state, ..self.p };
            self.gpu
                .queue
                .write_buffer(buffer, 0, bytemuck::bytes_of(&p));
        }
    }

    /// Records one kernel over `items` invocations; `next` picks the parameters of the state
    /// after the leapfrog (else those of the state before it).
    fn dispatch(&self, pass: &mut wgpu::ComputePass, kernel: usize, items: u32, next: bool) {
        let (x, y) = groups(items);
        pass.set_pipeline(&self.pipelines.kernels[kernel]);
        pass.set_bind_group(0, &self.bind[next as usize], &[]);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Records one kernel of a step, its workgroup counts read from the `args` buffer (zero
    /// once a batch has stopped).
    fn launch(&self, pass: &mut wgpu::ComputePass, kernel: usize, size: usize, next: bool) {
        let state = if next { state::NEXT } else { state::NOW };
        self.launch_in(pass, kernel, size, state);
    }

    /// `launch` with the parameters of any `state` (the staggered pass reads `state::HALF`).
    fn launch_in(&self, pass: &mut wgpu::ComputePass, kernel: usize, size: usize, state: u32) {
        pass.set_pipeline(&self.pipelines.kernels[kernel]);
        pass.set_bind_group(0, &self.bind[state as usize], &[]);
        pass.dispatch_workgroups_indirect(&self.buf.args, 12 * size as u64);
    }

    /// Records stage `control`'s `kernel` (one invocation), the only one that writes `args`.
    fn control(&self, pass: &mut wgpu::ComputePass, kernel: usize) {
        pass.set_pipeline(&self.pipelines.kernels[kernel]);
        pass.set_bind_group(0, &self.bind[1], &[]);
        pass.set_bind_group(1, &self.control_bind, &[]);
        pass.dispatch_workgroups(1, 1, 1);
        pass.set_bind_group(1, None, &[]);
    }

    /// The workgroup counts of a running step, per `size`.
    fn run_args(&self) -> [u32; 3 * size::COUNT] {
        let items = (self.n + self.p.image_capacity as usize) as u32;
        let counts = [
            groups(self.n_fluid as u32),
            groups(self.n as u32),
            groups(items),
            groups(self.cells),
            (1, 1),
            groups(self.probes.len() as u32),
        ];
        let mut args = [1u32; 3 * size::COUNT];
        for (k, (x, y)) in counts.into_iter().enumerate() {
            args[3 * k] = x;
            args[3 * k + 1] = y;
        }
        args
    }

    /// Submits `record`'s passes, then copies each `(buffer, bytes)` into one staging buffer, waits and returns the bytes.
    /// A readback that fails records the device's fault (`Gpu::fault`, which the step and
    /// the run check) and returns zeros.
    fn submit_and_read(
        &self,
        label: &str,
        record: impl FnOnce(&mut wgpu::ComputePass),
        copies: &[(&wgpu::Buffer, u64)],
    ) -> Vec<Vec<u8>> {
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(label),
                timestamp_writes: None,
            });
            record(&mut pass);
        }
        self.finish_and_read(label, enc, copies)
    }

    /// Copies each `(buffer, bytes)` into one staging buffer at the end of `enc`, submits,
    /// waits and returns the bytes (zeros, with the fault recorded, when that fails).
    fn finish_and_read(
        &self,
        label: &str,
        mut enc: wgpu::CommandEncoder,
        copies: &[(&wgpu::Buffer, u64)],
    ) -> Vec<Vec<u8>> {
        let dev = &self.gpu.device;
        let total: u64 = copies.iter().map(|c| c.1).sum();
        let staging = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: total.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut offset = 0;
        for (src, bytes) in copies {
            enc.copy_buffer_to_buffer(src, 0, &staging, offset, *bytes);
            offset += bytes;
        }
        self.gpu.queue.submit(Some(enc.finish()));
        let zeros = || copies.iter().map(|c| vec![0u8; c.1 as usize]).collect();
        let fail = |what: String| {
            self.gpu
                .report_fault(format!("sph-gpu: reading back {label}: {what}"));
            zeros()
        };
        if total == 0 {
            if let Err(e) = dev.poll(wgpu::PollType::wait_indefinitely()) {
                return fail(e.to_string());
            }
            return Vec::new();
        }
        let slice = staging.slice(..total);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        if let Err(e) = dev.poll(wgpu::PollType::wait_indefinitely()) {
            return fail(e.to_string());
        }
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return fail(e.to_string()),
            Err(_) => return fail("the map never completed".into()),
        }
        let data = match slice.get_mapped_range() {
            Ok(view) => view.to_vec(),
            Err(e) => return fail(e.to_string()),
        };
        staging.unmap();
        let mut out = Vec::new();
        let mut offset = 0usize;
        for (_, bytes) in copies {
            out.push(data[offset..offset + *bytes as usize].to_vec());
            offset += *bytes as usize;
        }
        out
    }

    fn run_and_read(
        &self,
        label: &str,
        record: impl FnOnce(&mut wgpu::ComputePass),
        src: &wgpu::Buffer,
        bytes: u64,
    ) -> Vec<u8> {
        self.submit_and_read(label, record, &[(src, bytes)])
            .pop()
            .unwrap_or_default()
    }

    fn counters_of(data: &[u8]) -> [u32; counter::COUNT] {
        let words: &[u32] = bytemuck::cast_slice(data);
        std::array::from_fn(|i| words[i])
    }

    /// Records stage `neighbours` (images, cells, prefix sum, counting sort) and the probe
    /// samples of the new state, all with the "next" parameters.
    fn record_neighbours_and_probes(&self, pass: &mut wgpu::ComputePass) {
        self.record_neighbours(pass);
        self.record_probes(pass);
    }

    /// Records stage `neighbours` alone.
    fn record_neighbours(&self, pass: &mut wgpu::ComputePass) {
        self.timed(pass, Stage::Neighbours, |pass| {
            self.launch(pass, 0, size::FLUID, true);
            self.launch(pass, 1, size::ITEMS, true);
            self.launch(pass, 2, size::CELLS, true);
            self.launch(pass, 3, size::ONE_GROUP, true);
            self.launch(pass, 4, size::CELLS, true);
            self.launch(pass, 5, size::ITEMS, true);
        });
    }

    /// Records the probe samples of the new state.
    fn record_probes(&self, pass: &mut wgpu::ComputePass) {
        if !self.probes.is_empty() {
            self.timed(pass, Stage::Probes, |pass| {
                self.launch(pass, entry::SAMPLE, size::PROBES, true)
            });
        }
    }

    /// Records `stage` of the scene's plan. Stage `walls` runs only where there are Adami
    /// wall particles (images read their sources' values), `health` inside `leapfrog`, and
    /// `leapfrog` after stage `clock` has set the step's dt and kick.
    fn record(&self, pass: &mut wgpu::ComputePass, stage: Stage) {
        let kernel = match stage {
            Stage::Density => (entry::DENSITY, size::FLUID, false),
            Stage::Walls if self.adami => (entry::WALLS, size::ALL, false),
            Stage::Interactions => (entry::INTERACTIONS, size::ALL, false),
            Stage::TimeStep => (entry::TIME_STEP, size::FLUID, false),
            Stage::Leapfrog => {
                self.control(pass, entry::CLOCK);
                (entry::LEAPFROG, size::ALL, true)
            }
            Stage::Neighbours => return self.record_neighbours(pass),
            Stage::Staggered => return self.record_staggered(pass),
            Stage::Probes => return self.record_probes(pass),
            Stage::Walls | Stage::Health => return,
        };
        let (entry, size, next) = kernel;
        self.timed(pass, stage, |pass| self.launch(pass, entry, size, next));
    }

    /// Records the staggered integrator's second pass over the drifted state (after stage
    /// `neighbours`): Adami walls and interactions with the half-step velocity, then stage
    /// `staggered` advances ρ and e to t + dt (as `SphSolver::step` on the CPU).
    fn record_staggered(&self, pass: &mut wgpu::ComputePass) {
        self.timed(pass, Stage::Staggered, |pass| {
            if self.adami {
                self.launch_in(pass, entry::WALLS, size::ALL, state::HALF);
            }
            self.launch_in(pass, entry::INTERACTIONS, size::ALL, state::HALF);
            self.launch_in(pass, entry::STAGGERED, size::ALL, state::HALF);
        });
    }

    /// Records `f` between the timestamps of `stage` (when timing is on).
    fn timed(
        &self,
        pass: &mut wgpu::ComputePass,
        stage: Stage,
        f: impl FnOnce(&mut wgpu::ComputePass),
    ) {
        let Some(t) = &self.timing else {
            return f(pass);
        };
        let k = timed_index(stage);
        pass.write_timestamp(&t.set, 2 * k);
        f(pass);
        pass.write_timestamp(&t.set, 2 * k + 1);
    }

    /// Turns on timestamp queries around each stage (for `sphonic bench`: each step then
    /// waits for one more readback). False when the adapter has no timestamps inside
    /// compute passes.
    pub fn enable_stage_timing(&mut self) -> bool {
        if !self.gpu.has_stage_timestamps() {
            return false;
        }
        let count = 2 * TIMED_STAGES.len() as u32;
        let dev = &self.gpu.device;
        self.timing = Some(Timing {
            set: dev.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stages"),
                ty: wgpu::QueryType::Timestamp,
                count,
            }),
            resolve: dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("stage timestamps"),
                size: 8 * count as u64,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            period_ns: self.gpu.queue.get_timestamp_period() as f64,
            ns: [0.0; TIMED_STAGES.len()],
            steps: 0,
        });
        true
    }

    /// Milliseconds per step in each stage the steps since `enable_stage_timing` ran
    /// (stages a scene never runs are left out); empty when timing is off.
    pub fn stage_ms_per_step(&self) -> Vec<(&'static str, f64)> {
        let Some(t) = &self.timing else {
            return Vec::new();
        };
        let ran = self.stages_run();
        (0..TIMED_STAGES.len())
            .filter(|&k| ran[k] && t.steps > 0)
            .map(|k| (TIMED_STAGES[k].name(), t.ns[k] * 1e-6 / t.steps as f64))
            .collect()
    }

    /// Which of `TIMED_STAGES` a step of this scene records (`record`).
    fn stages_run(&self) -> [bool; TIMED_STAGES.len()] {
        TIMED_STAGES.map(|stage| {
            self.core.plan.has(stage)
                && match stage {
                    Stage::Walls => self.adami,
                    Stage::Probes => !self.probes.is_empty(),
                    _ => true,
                }
        })
    }

    /// Adds the step's stage timestamps to the sums.
    fn read_timestamps(&mut self) {
        let Some(t) = &self.timing else { return };
        let count = 2 * TIMED_STAGES.len() as u32;
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("timestamps"),
            });
        enc.resolve_query_set(&t.set, 0..count, &t.resolve, 0);
        let data = self.finish_and_read("timestamps", enc, &[(&t.resolve, 8 * count as u64)]);
        let ticks: &[u64] = bytemuck::cast_slice(&data[0]);
        let ran = self.stages_run();
        let Some(t) = &mut self.timing else { return };
        for k in 0..TIMED_STAGES.len() {
            if ran[k] {
                let (a, b) = (ticks[2 * k], ticks[2 * k + 1]);
                t.ns[k] += b.saturating_sub(a) as f64 * t.period_ns;
            }
        }
        t.steps += 1;
    }

    /// What a step's readback holds: counters, then the probe samples.
    fn step_copies(&self) -> Vec<(&wgpu::Buffer, u64)> {
        let mut c = vec![(&self.buf.counters, 4 * counter::COUNT as u64)];
        if !self.probes.is_empty() {
            c.push((&self.buf.samples, 32 * self.probes.len() as u64));
        }
        c
    }

    /// Takes in a step's readback: image count and overflow, probe samples.
    fn absorb(&mut self, data: &[Vec<u8>]) -> Result<[u32; counter::COUNT], String> {
        let c = Self::counters_of(&data[0]);
        if c[counter::OVERFLOW] > 0 {
            return Err(format!(
                "{} mirror images needed, the buffer holds {}",
                c[counter::IMAGES],
                self.p.image_capacity
            ));
        }
        self.images = c[counter::IMAGES];
        let values = data
            .get(1)
            .map(|d| self.decode_samples(d, self.probes.len()))
            .unwrap_or_default();
        self.cached = Some((self.core.steps, values));
        Ok(c)
    }

    /// Stage `neighbours` (and probes) of the current state, alone, growing the image
    /// buffer when it overflows: the initial one, or after the buffers were replaced.
    fn rebuild_neighbours(&mut self) -> Result<(), String> {
        let data = self.neighbours_again();
        let data = self.grown_if_needed(data)?;
        self.absorb(&data).map(|_| ())
    }

    /// Submits stage `neighbours` (and probes) of the current state and reads it back.
    fn neighbours_again(&mut self) -> Vec<Vec<u8>> {
        self.write_params();
        self.resume();
        for i in [counter::IMAGES, counter::OVERFLOW] {
            let at = 4 * i as u64;
            self.gpu
                .queue
                .write_buffer(&self.buf.counters, at, &0u32.to_le_bytes());
        }
        let copies = self.step_copies();
        self.submit_and_read(
            "neighbours",
            |pass| self.record_neighbours_and_probes(pass),
            &copies,
        )
    }

    /// When the image buffer overflowed in `data`'s neighbours stage, grows it (twice the
    /// images needed) and runs the stage again; returns the readback that holds.
    fn grown_if_needed(&mut self, data: Vec<Vec<u8>>) -> Result<Vec<Vec<u8>>, String> {
        let c = Self::counters_of(&data[0]);
        if c[counter::OVERFLOW] == 0 {
            return Ok(data);
        }
        self.grow_images(c[counter::IMAGES].saturating_mul(2).max(1024))?;
        Ok(self.neighbours_again())
    }

    /// Replaces the buffers sized by the image capacity (images, cell_of, sorted) with
    /// ones for `capacity` images, and the bind groups that name them. The particles'
    /// state is untouched.
    fn grow_images(&mut self, capacity: u32) -> Result<(), String> {
        let capacity = capacity.max(1);
        let items = (self.n as u64 + capacity as u64) * 4;
        let images = 8 * capacity as u64;
        let max = self.gpu.limits.max_storage_buffer_binding_size;
        if images.max(items) > max {
            return Err(format!(
                "{capacity} mirror images need a {}-byte buffer; {} binds at most {max} bytes \
                 per buffer: use a coarser spacing or sph-cpu",
                images.max(items),
                self.gpu.describe()
            ));
        }
        let dev = &self.gpu.device;
        let make = |label: &str, size: u64| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_DST
                    | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        };
        let all = &mut self.buf._all;
        let sized = [slot::IMAGES, slot::CELL_OF, slot::SORTED];
        let old: u64 = sized.iter().map(|&i| all[i].size()).sum();
        all[slot::IMAGES] = make("images", images);
        all[slot::CELL_OF] = make("cell_of", items);
        all[slot::SORTED] = make("sorted", items);
        self.buf.bytes = self.buf.bytes - old + images + 2 * items;
        self.bind = [
            bind_group(dev, &self.pipelines.layout, &self.buf.params_now, all),
            bind_group(dev, &self.pipelines.layout, &self.buf.params, all),
            bind_group(dev, &self.pipelines.layout, &self.buf.params_half, all),
        ];
        self.p.image_capacity = capacity;
        tracing::info!(capacity, "sph-gpu: mirror image buffers grown");
        Ok(())
    }

    /// Summation density: the kernel sums over each fluid particle's rest pairs, and their
    /// count, at t = 0 (stage `density` in its setup mode).
    fn record_rest_sums(&mut self) {
        self.p.rest_setup = 1;
        self.write_params();
        self.resume();
        let n_fluid = self.n_fluid as u32;
        self.submit_and_read(
            "rest sums",
            |pass| self.dispatch(pass, entry::DENSITY, n_fluid, false),
            &[],
        );
        self.p.rest_setup = 0;
        self.write_params();
    }

    /// Reads every fluid particle's (origin + displacement, velocity, stored thermo).
    fn read_particles(&self, count: usize) -> Particles {
        let bytes = 16 * count as u64;
        if bytes == 0 {
            return (Vec::new(), Vec::new(), Vec::new());
        }
        // One submission, one wait: the four arrays side by side in one staging buffer.
        let b = &self.buf;
        let data = self.submit_and_read(
            "readback",
            |_| {},
            &[
                (&b.origin, bytes),
                (&b.disp, bytes),
                (&b.vel_now, bytes),
                (&b.thermo, bytes),
            ],
        );
        let arr = |k: usize| -> Vec<[f32; 4]> { bytemuck::cast_slice(&data[k]).to_vec() };
        let (o, d) = (arr(0), arr(1));
        let pos = o
            .iter()
            .zip(&d)
            .map(|(o, d)| std::array::from_fn(|k| o[k] as f64 + d[k] as f64))
            .collect();
        (pos, arr(2), arr(3))
    }

    /// Runs the plan's rate stages (`stages::RATE_STAGES`) on the current state, on the
    /// device, and reads back what they give per real particle (as
    /// `SphSolver::stage_outputs`); the state does not advance. The rest positions are the
    /// lattice origins of the perturbation form (the naive form keeps none: there they are
    /// the positions now).
    pub fn stage_outputs(&mut self) -> StageOutputs {
        let bytes = 16 * self.n as u64;
        let (b, all) = (&self.buf, &self.buf._all);
        let data = self.submit_and_read(
            "stage outputs",
            |pass| {
                for stage in RATE_STAGES {
                    if self.core.plan.has(stage) {
                        self.record(pass, stage);
                    }
                }
            },
            &[
                (&b.origin, bytes),
                (&b.disp, bytes),
                (&b.thermo, bytes),
                (&all[slot::RATES_A], bytes),
                (&all[slot::RATES_B], bytes),
            ],
        );
        let arr = |k: usize| -> &[[f32; 4]] { bytemuck::cast_slice(&data[k]) };
        let (origin, disp, thermo, ra, rb) = (arr(0), arr(1), arr(2), arr(3), arr(4));
        let naive = self.formulation == Formulation::Naive;
        let rest = (0..self.n)
            .map(|a| {
                let d = if naive { disp[a] } else { [0.0; 4] };
                std::array::from_fn(|k| origin[a][k] as f64 + d[k] as f64)
            })
            .collect();
        let rho_ref = |a: usize| self.gases[self.medium_of[a] as usize].rho_ref;
        StageOutputs {
            rest,
            fluid: (0..self.n).map(|a| a < self.n_fluid).collect(),
            density: (0..self.n)
                .map(|a| thermo[a][2] as f64 + rho_ref(a))
                .collect(),
            acceleration: ra.iter().map(|r| [0, 1, 2].map(|k| r[k] as f64)).collect(),
            density_rate: ra.iter().map(|r| r[3] as f64).collect(),
            energy_rate: rb.iter().map(|r| r[3] as f64).collect(),
        }
    }

    /// Fluid particle a's gauge pressure from its stored density and energy.
    fn gauge(&self, a: usize, rho_s: f32, e_s: f32) -> f64 {
        self.gases[self.medium_of[a] as usize].gauge(self.p0, rho_s, e_s)
    }

    /// Per point (Σw, Σw p', Σw (ρ − the scene medium's ρ_ref), ·), (Σw v, ·) → probe
    /// values.
    fn decode_samples(&self, data: &[u8], count: usize) -> Vec<ProbeValue> {
        let s: &[[f32; 4]] = bytemuck::cast_slice(data);
        (0..count)
            .map(|k| {
                let (a, v) = (s[2 * k], s[2 * k + 1]);
                let w = a[0] as f64;
                let mut velocity = [0.0; 3];
                if w > 0.0 {
                    for d in 0..self.dims {
                        velocity[d] = v[d] as f64 / w;
                    }
                    let stored = a[2] as f64 / w;
                    ProbeValue {
                        pressure: a[1] as f64 / w,
                        density: self.gases[0].rho_ref + stored,
                        velocity,
                        displacement: None,
                    }
                } else {
                    ProbeValue {
                        pressure: 0.0,
                        density: self.gases[0].rho0,
                        velocity,
                        displacement: None,
                    }
                }
            })
            .collect()
    }

    /// Shepard samples at `points` of the current state (then the probes' points again).
    fn sample_points(&mut self, points: &[[f64; 3]]) -> Vec<ProbeValue> {
        if points.is_empty() {
            return Vec::new();
        }
        let set = |pts: &[[f64; 3]]| {
            let v: Vec<[f32; 4]> = pts.iter().map(|x| v4(*x)).collect();
            let q = &self.gpu.queue;
            q.write_buffer(&self.buf.points, 0, bytemuck::cast_slice(&v));
            q.write_buffer(
                &self.buf.params,
                N_POINTS_OFFSET,
                &(pts.len() as u32).to_le_bytes(),
            );
        };
        set(points);
        self.resume();
        let np = points.len() as u32;
        let data = self.run_and_read(
            "sample",
            |pass| self.dispatch(pass, entry::SAMPLE, np, true),
            &self.buf.samples,
            32 * points.len() as u64,
        );
        set(&self.probes);
        self.decode_samples(&data, points.len())
    }

    /// Writes the clock the next submission starts from: the host's time, dt (`None`: the
    /// device's CFL dt) and first-step state, running, at step 0 of a batch.
    fn write_clock(&self, dt: Option<f64>, until: f64) {
        let (t_hi, t_lo) = split_time(self.core.time);
        let (until_hi, until_lo) = split_time(until);
        let (motion_kind, motion, motion_sign) = self.motion_at(self.core.time);
        let wall = self.wall_at(self.core.time);
        let clock = Clock {
            dt: dt.unwrap_or(0.0) as f32,
            kick: 0.0,
            first: self.core.dt_prev.is_none() as u32,
            halt: halt::RUN,
            t_hi,
            t_lo,
            until_hi,
            until_lo,
            dt_prev: self.core.dt_prev.unwrap_or(0.0) as f32,
            step: 0,
            device_dt: dt.is_none() as u32,
            collapsed: 0.0,
            cfl: self.core.cfl as f32,
            nominal_dt: self.core.nominal_dt as f32,
            min_dt: (1e-4 * self.core.nominal_dt) as f32,
            motion_kind,
            motion,
            t0_hi: t_hi,
            t0_lo: t_lo,
            motion_sign,
            pad: 0,
            wall: [wall; 2],
        };
        let q = &self.gpu.queue;
        q.write_buffer(&self.buf.counters, CLOCK_OFFSET, bytemuck::bytes_of(&clock));
        q.write_buffer(&self.buf.args, 0, bytemuck::cast_slice(&self.run_args()));
    }

    /// Lets kernels the host dispatches alone run (a stopped batch stops every kernel), their
    /// samples in slot 0.
    fn resume(&self) {
        self.write_clock(self.core.fixed_dt, f64::INFINITY);
    }

    fn collapsed(&self, dt: f64) -> SimError {
        self.core.collapsed(dt)
    }

    /// Records `k` steps in one submission and takes in their records and probe samples (one
    /// frame per step taken into `frames`). `dt`: the host's, else the device's CFL dt;
    /// `until`: the device stops once its time reaches it.
    fn run_batch(
        &mut self,
        k: usize,
        dt: Option<f64>,
        until: f64,
        frames: &mut Vec<ProbeFrame>,
    ) -> Result<(), SimError> {
        self.write_clock(dt, until);
        self.submissions += 1;
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("steps"),
            });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("steps"),
                timestamp_writes: None,
            });
            for _ in 0..k {
                for &stage in self.core.plan.stages() {
                    self.record(&mut pass, stage);
                }
                self.control(&mut pass, entry::RECORD);
            }
        }
        let probe_bytes = 32 * self.probes.len() as u64;
        let mut copies = vec![(&self.buf.counters, HISTORY_OFFSET + RECORD_BYTES * k as u64)];
        if probe_bytes > 0 {
            copies.push((&self.buf.samples, probe_bytes * k as u64));
        }
        let data = self.finish_and_read("steps", enc, &copies);
        self.read_timestamps();
        self.check_device()?;
        let control = &data[0];
        let clock: Clock =
            bytemuck::pod_read_unaligned(&control[CLOCK_OFFSET as usize..HISTORY_OFFSET as usize]);
        let words: &[u32] = bytemuck::cast_slice(&control[HISTORY_OFFSET as usize..]);
        let before = frames.len();
        for (j, rec) in words.chunks_exact(8).take(clock.step as usize).enumerate() {
            let step_dt = dt.unwrap_or(f32::from_bits(rec[0]) as f64);
            self.core.took_step(step_dt);
            self.pairs += rec[1] as u64;
            self.images = rec[4];
            if rec[2] != 0 {
                return Err(SimError::Diverged(self.diverged(rec[2], rec[3])));
            }
            let values = if rec[5] != 0 {
                // The image buffer overflowed in this step's neighbours stage (the batch
                // stopped there): grow it and build the neighbours of this state again.
                if let Err(e) = self.rebuild_neighbours() {
                    self.check_device()?;
                    return Err(SimError::Diverged(Divergence {
                        step: self.core.steps,
                        time: self.core.time,
                        location: "mirror walls".into(),
                        cause: format!("sph-gpu ran out of image buffer: {e}"),
                    }));
                }
                self.check_device()?;
                self.cached.take().map(|c| c.1).unwrap_or_default()
            } else if probe_bytes > 0 {
                let at = (probe_bytes * j as u64) as usize;
                let slot = &data[1][at..at + probe_bytes as usize];
                self.decode_samples(slot, self.probes.len())
            } else {
                Vec::new()
            };
            frames.push(ProbeFrame {
                time: self.core.time,
                values,
            });
        }
        if frames.len() > before {
            let values = frames[frames.len() - 1].values.clone();
            self.cached = Some((self.core.steps, values));
        }
        if clock.halt == halt::COLLAPSED {
            return Err(self.collapsed(clock.collapsed as f64));
        }
        Ok(())
    }

    /// The device's fault, as the step's error.
    fn check_device(&self) -> Result<(), SimError> {
        match self.fault() {
            Some(f) => Err(SimError::Device(f)),
            None => Ok(()),
        }
    }

    /// The divergence the leapfrog's check flagged: `first` is the lowest particle it
    /// flagged. Its state is read back and diagnosed as sph-cpu diagnoses its particles
    /// (`solver::diagnose`); the flags name the cause where the f64 reading passes.
    fn diverged(&self, flags: u32, first: u32) -> Divergence {
        let a = (first as usize).min(self.n.saturating_sub(1));
        let (pos, vel, thermo) = self.read_particles(a + 1);
        let g = &self.gases[self.medium_of[a] as usize];
        let (x, v) = (&pos[a][..self.dims], vel[a].map(|c| c as f64));
        let particle = Checked {
            x,
            v: &v[..self.dims],
            density: thermo[a][2] as f64 + g.rho_ref,
            energy: thermo[a][3] as f64 + g.e_ref,
            medium: &g.medium,
            fluid: a < self.n_fluid,
        };
        let bounds = Bounds {
            dims: self.dims,
            lo: &self.lo,
            hi: &self.hi,
            piston: self.piston.as_ref(),
            time: self.core.time,
            support: self.support,
            tolerance: 0.5 * self.spacing,
        };
        let cause = solver::diagnose(&particle, &bounds).unwrap_or_else(|| {
            if flags & flag::NOT_FINITE != 0 {
                "a position, velocity, density or energy is not finite".to_string()
            } else if flags & flag::DENSITY_RANGE != 0 {
                "the density left 1e-3 .. 1e3 × ρ0".to_string()
            } else if flags & flag::ENERGY != 0 {
                "the internal energy fell to ≤ 0 (absolute pressure went negative)".to_string()
            } else {
                "a fluid particle penetrated a wall or left the domain".to_string()
            }
        });
        self.core.diverged(format!("particle {a} at {x:?}"), cause)
    }
}

fn bind_group(
    dev: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    params: &wgpu::Buffer,
    buffers: &[wgpu::Buffer],
) -> wgpu::BindGroup {
    let mut entries = vec![wgpu::BindGroupEntry {
        binding: 0,
        resource: params.as_entire_binding(),
    }];
    for (i, b) in buffers.iter().enumerate() {
        entries.push(wgpu::BindGroupEntry {
            binding: i as u32 + 1,
            resource: b.as_entire_binding(),
        });
    }
    dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("sph"),
        layout,
        entries: &entries,
    })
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
