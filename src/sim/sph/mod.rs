//! SPH reference solver on the CPU, f64, rayon (PHYSICS.md §2, thesis ch. 4).
//!
//! The fluid fills an axis-aligned box (or boxes inside it) on a square lattice; each face
//! is a wall of its own model (dynamic boundary particles, mirror particles with or without
//! corner images, Adami wall particles, a Lennard-Jones or Monaghan repulsive face, or the
//! thesis' simplified first-principle boundary), one face may move as a piston, and solid
//! boxes of boundary particles may stand inside. Media: ideal gas or Tait liquid.
//! One step runs the scene's stage plan (`stages::StagePlan`, the same stages in the same
//! order as sph-gpu; `solver` holds what the two backends share above their particles):
//!
//! 1. `predict`: f(t) = f(t − Δt/2) + Δt/2 · Df(t − Δt) for v, ρ, e (Eq. 86), done at the end
//!    of the previous step and kept in the `now` arrays;
//! 2. `density` (summation mode only, Eq. 63);
//! 3. `walls`: mirror images of fluid near mirror faces (positions built after the last
//!    drift, values copied now); Adami wall states extrapolated from the fluid;
//! 4. `interactions`: momentum with Monaghan viscosity (Eq. 68–71), continuity (Eq. 64),
//!    energy (Eq. 76–77), XSPH (Eq. 84), gathered per particle over the cell grid;
//! 5. `time step` (CFL Eq. 88–89; a fixed Δt has no stage);
//! 6. `leapfrog`: kick f(t + Δt/2), drift r(t + Δt) (Eq. 85–87), prescribed boundary motion;
//! 7. `health`: non-finite values, density range, particles leaving or penetrating;
//! 8. `neighbours`: mirror positions and the cell grid for the next step and the probes
//!    (every 20 steps the fluid is first re-sorted into cell order);
//! 9. `staggered` (the staggered integrator only): ρ and e to t + Δt from the rates of the
//!    half-step velocity at the drifted positions; with a variable h the interaction set
//!    is rebuilt after it, so that each h follows the new ρ.
//!
//! Pressure in the momentum equation is gauge (p − p0, Eq. 126) by default; the energy
//! equation always uses absolute pressure, since de = (p/ρ²) dρ needs the whole p.

pub(crate) mod body;
mod build;
pub mod equations;
pub mod gpu;
mod integrate;
mod interaction_set;
pub mod kernel;
pub mod neighbors;
mod rates;
pub(crate) mod solver;
pub mod stages;
pub mod walls;

/// Largest c0 Δt / h at which the inviscid SPH leapfrog stays accurate: the stability map
/// of sph-piston-1d (docs/studies.md) turns inaccurate from 0.35–0.4 at κ 1–1.3 and
/// diverges from 0.6 (Monaghan quotes C ≈ 0.4 with viscosity).
pub use solver::STABLE_COURANT;

use super::motion::{self, Motion};
use super::probe::{BodyState, FieldFrame, Health, LineFrame, ProbeFrame, ProbeValue};
use super::{Divergence, SimError, SimInfo, Simulation, StepStats};
use crate::scene::{
    DeltaForm, DensityMode, EosKind, ExcitationSpec, Face, Medium, PressureMode, Scene, SpongeZone,
    Stabilisation, WallModel,
};
use kernel::{EdgeIntegrals, FaceIntegrals, Kernel};
use nalgebra::SVector;
use neighbors::CellGrid;
use rayon::prelude::*;
use solver::{Bounds, Checked, FluidSample, SolverCore};
pub use stages::{ParticleCounts, Stage, StageOutputs, StagePlan, StageTimes};
use walls::first_principle::{FirstPrincipleNear, WallTables};
use walls::{FaceWall, first_principle, lennard_jones, monaghan};

type Vector<const D: usize> = SVector<f64, D>;

/// Steps between re-sorting the fluid into cell order.
const REORDER_INTERVAL: u64 = 20;

/// Throughput `sphonic check` assumes, particle-steps/s, in 1, 2 and 3 dimensions (rough
/// figures from the 2-core reference machine; `sphonic bench` measures the real ones).
pub const ESTIMATED_PARTICLE_STEPS_PER_SECOND: [f64; 3] = [5e6, 1.5e6, 3.5e5];

/// Bytes of solver state per real particle in `dims` dimensions: the arrays `SphSolver`
/// holds one entry of per particle (mirror images add their interaction copies on top).
pub fn bytes_per_particle(dims: usize) -> usize {
    match dims {
        1 => bytes_per_particle_of::<1>(),
        2 => bytes_per_particle_of::<2>(),
        _ => bytes_per_particle_of::<3>(),
    }
}

fn bytes_per_particle_of<const D: usize>() -> usize {
    use std::mem::size_of;
    // pos, rest, v_half, v_now, all_pos, all_vel
    let vectors = 6 * size_of::<Vector<D>>();
    // rho_half, e_half, rho_now, e_now, all_rho, all_p, all_c
    let scalars = 7 * size_of::<f64>();
    // rates, role, grid (cell_of and order)
    vectors + scalars + size_of::<Rates<D>>() + size_of::<Role>() + 2 * size_of::<u32>()
}

/// A wall of mirror particles, as the step sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct MirrorFace {
    face: Face,
    no_slip: bool,
    /// Whether images in this face combine with other corner faces' images.
    corner: bool,
}

/// What each particle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Fluid,
    /// A boundary particle; `piston` when it moves with the piston face, `adami` when its
    /// state is extrapolated from the fluid (else it is a dynamic boundary particle).
    Boundary {
        adami: bool,
        piston: bool,
    },
}

/// Rates of one particle from one evaluation.
#[derive(Debug, Clone, Copy)]
struct Rates<const D: usize> {
    acc: Vector<D>,
    drho: f64,
    de: f64,
    xsph: Vector<D>,
    max_mu: f64,
    /// Neighbours visited.
    neighbours: u32,
    /// `drho` split by axis (each pair's v_ab · ∇W term into its components), for the
    /// damping zones' split density (stage `sponge`); zero where a scene has no zones.
    drho_axis: Vector<D>,
}

impl<const D: usize> Default for Rates<D> {
    fn default() -> Self {
        Rates {
            acc: Vector::<D>::zeros(),
            drho: 0.0,
            de: 0.0,
            xsph: Vector::<D>::zeros(),
            max_mu: 0.0,
            neighbours: 0,
            drho_axis: Vector::<D>::zeros(),
        }
    }
}

/// The SPH solver in D dimensions.
pub struct SphSolver<const D: usize> {
    kernel: Kernel,
    /// Variable smoothing length (Eq. 92): h of each particle of the interaction set (real
    /// ones, then images), from κ (m/ρ)^(1/D) when the grid is built, and their largest.
    variable_h: bool,
    kappa: f64,
    all_h: Vec<f64>,
    h_max: f64,
    /// The scene's medium (boundary particles hold it too), then those of `sph.media`.
    media: Vec<Medium>,
    /// Each real particle's medium, an index into `media`.
    medium_of: Vec<u8>,
    /// Specific internal energy of each medium at rest.
    e0_of: Vec<f64>,
    spacing: f64,
    gamma: f64,
    rho0: f64,
    p0: f64,
    density_mode: DensityMode,
    pressure_mode: PressureMode,
    alpha: f64,
    beta: f64,
    xsph: f64,
    /// δ-SPH or the Riemann pair terms (PHYSICS.md §6), or neither.
    stabilisation: Stabilisation,
    /// The damping zones of absorbing faces (stage `sponge`).
    sponges: Vec<SpongeZone>,
    /// Impedance faces (first-principle walls): (face, Z in Pa·s/m).
    impedances: Vec<(Face, f64)>,
    /// Renormalised density gradients ⟨∇ρ⟩ of the interaction set (δ-SPH in Antuono's
    /// form only), found at the start of each `interactions`.
    all_grad_rho: Vec<Vector<D>>,
    gravity: Vector<D>,
    /// Mass of each real particle, kg (ρ s^D, or ρ over the lattice kernel sum).
    mass: Vec<f64>,
    /// Faces' rest positions: lo[d], hi[d].
    lo: [f64; D],
    hi: [f64; D],
    mirrors: Vec<MirrorFace>,
    piston: Option<(Face, Motion)>,
    roles: Vec<Role>,
    n_fluid: usize,
    /// Positions at t (whole steps).
    pos: Vec<Vector<D>>,
    /// Rest positions (boundary particles move from these).
    rest: Vec<Vector<D>>,
    /// v, ρ, e at t − Δt/2.
    v_half: Vec<Vector<D>>,
    rho_half: Vec<f64>,
    e_half: Vec<f64>,
    /// v, ρ, e predicted at t.
    v_now: Vec<Vector<D>>,
    rho_now: Vec<f64>,
    e_now: Vec<f64>,
    rates: Vec<Rates<D>>,
    /// Per fluid particle in a damping zone: the part of ρ − ρ0 that each axis' velocity
    /// divergence made (Berenger's split field; stage `sponge` damps the normal axis' part).
    rho_split: Vec<Vector<D>>,
    /// Interaction set: real particles, then mirror images.
    all_pos: Vec<Vector<D>>,
    all_vel: Vec<Vector<D>>,
    all_rho: Vec<f64>,
    all_mass: Vec<f64>,
    /// Absolute pressure.
    all_p: Vec<f64>,
    all_c: Vec<f64>,
    ghost_src: Vec<u32>,
    /// Bit f set: reflected in mirror face f (index into `mirrors`).
    ghost_faces: Vec<u8>,
    grid: CellGrid<D>,
    grid_lo: [f64; D],
    grid_hi: [f64; D],
    /// The stage plan, time, steps and Δt (shared with sph-gpu).
    core: SolverCore,
    probes: Vec<Vector<D>>,
    stage_times: StageTimes,
    /// Whether any boundary particle is an Adami wall particle.
    has_adami: bool,
    /// Faces without particles that act on the fluid through their distance to it:
    /// Lennard-Jones, Monaghan and first-principle walls.
    face_walls: Vec<(Face, WallModel)>,
    /// The kernel's flat-wall integrals over the continuum (first-principle faces) and
    /// over the rest lattice (first-principle-lattice faces).
    face_integrals: FaceIntegrals,
    lattice_integrals: FaceIntegrals,
    /// The same where two or three first-principle faces meet (edges and corners: each
    /// face's half-space counts the region beyond both); empty without such a meeting.
    edge_integrals: EdgeIntegrals,
    lattice_edge_integrals: EdgeIntegrals,
    /// The staggered integrator (`Integrator::Staggered`) instead of the thesis' predictor.
    staggered: bool,
    /// Whether the interaction set's values match the current state (see `refresh_values`).
    values_fresh: bool,
    /// Rigid bodies; `body_of[a]` is particle a's body (`NO_BODY` for none).
    bodies: Vec<body::Body>,
    body_of: Vec<u32>,
    /// World positions of the Lennard-Jones bodies' surface samples, (body, sample) of each,
    /// and their cell grid.
    lj_points: Vec<Vector<D>>,
    lj_src: Vec<(u32, u32)>,
    lj_grid: CellGrid<D>,
    /// Impulse the fluid gave the domain's dynamic boundary particles (walls, piston), N s:
    /// with the fluid's and the bodies' momenta it sums to the start's (no gravity).
    wall_impulse: [f64; 3],
    /// The fluid's force on them at the last evaluation, N.
    wall_force: [f64; 3],
}

/// `body_of` of a particle that belongs to no body.
const NO_BODY: u32 = u32::MAX;

/// A solver's initial state and parameters, in three components, for the GPU solver to
/// upload: both solvers start from the same particles.
pub(crate) struct Setup {
    pub dims: usize,
    pub pos: Vec<[f64; 3]>,
    pub vel: Vec<[f64; 3]>,
    pub rho: Vec<f64>,
    pub e: Vec<f64>,
    pub mass: Vec<f64>,
    /// 0 fluid; boundary particles: bit 0 set, bit 1 on the piston, bit 2 Adami.
    pub role: Vec<u32>,
    pub n_fluid: usize,
    pub kernel: Kernel,
    pub spacing: f64,
    pub medium: Medium,
    pub alpha: f64,
    pub beta: f64,
    pub xsph: f64,
    pub fixed_dt: Option<f64>,
    pub cfl: f64,
    pub nominal_dt: f64,
    pub gravity: [f64; 3],
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub grid_lo: [f64; 3],
    pub grid_hi: [f64; 3],
    /// Mirror faces: (face, no-slip, corner).
    pub mirrors: Vec<(Face, bool, bool)>,
    pub piston: Option<(Face, Motion)>,
    pub probes: Vec<[f64; 3]>,
    pub density_mode: DensityMode,
    /// Summation density only: each fluid particle's summed density at t = 0 less ρ0, in
    /// f64 (the GPU solver adds the change of its kernel sum since then).
    pub rest_excess: Vec<f64>,
    pub pressure_mode: PressureMode,
    /// The face-force walls (Lennard-Jones, Monaghan, first-principle), with the kernel's
    /// flat-wall integrals over the continuum and over the rest lattice (first-principle
    /// and first-principle-lattice faces; empty tables where no face uses them).
    pub face_walls: Vec<(Face, WallModel)>,
    pub face_integrals: FaceIntegrals,
    pub lattice_integrals: FaceIntegrals,
    /// Their edge and corner corrections (`EdgeIntegrals`; empty where no two
    /// first-principle faces on different axes meet).
    pub edge_integrals: EdgeIntegrals,
    pub lattice_edge_integrals: EdgeIntegrals,
    /// Mirror images the initial state has.
    pub images: usize,
    /// Every medium: the scene's (`medium`) first, then those of `sph.media`, with
    /// each one's specific internal energy at rest.
    pub media: Vec<(Medium, f64)>,
    /// Each real particle's medium, an index into `media`.
    pub medium_of: Vec<u8>,
    /// Variable smoothing length (not ported to the GPU solver).
    pub variable_h: bool,
    /// Rigid bodies (not ported to the GPU solver).
    pub bodies: usize,
    /// The staggered integrator (on the GPU: stage `staggered`).
    pub staggered: bool,
    /// δ-SPH or the Riemann pair terms.
    pub stabilisation: Stabilisation,
    /// The absorbing faces' damping zones (stage `sponge`).
    pub sponges: Vec<SpongeZone>,
    /// Impedance faces (first-principle walls): (face, Z in Pa·s/m).
    pub impedances: Vec<(Face, f64)>,
}

fn to3<const D: usize>(v: &Vector<D>) -> [f64; 3] {
    std::array::from_fn(|d| if d < D { v[d] } else { 0.0 })
}

fn vector<const D: usize>(coords: &[f64]) -> Vector<D> {
    Vector::<D>::from_fn(|i, _| coords.get(i).copied().unwrap_or(0.0))
}

type V3 = crate::geometry::V3;

fn v3_of<const D: usize>(v: &Vector<D>) -> V3 {
    V3::from_fn(|i, _| if i < D { v[i] } else { 0.0 })
}

impl<const D: usize> SphSolver<D> {
    /// Stage wall times and interaction count so far.
    pub fn stage_times(&self) -> &StageTimes {
        &self.stage_times
    }

    /// Particles in the run.
    pub fn particle_counts(&self) -> ParticleCounts {
        ParticleCounts {
            fluid: self.n_fluid,
            all: self.pos.len(),
        }
    }

    /// The largest kernel support of any pair: fixed, or that of the largest h.
    fn support_max(&self) -> f64 {
        if self.variable_h {
            self.kernel.support_at(self.h_max)
        } else {
            self.kernel.support()
        }
    }

    fn tables(&self) -> WallTables<'_> {
        WallTables {
            face: &self.face_integrals,
            lattice: &self.lattice_integrals,
            edge: &self.edge_integrals,
            lattice_edge: &self.lattice_edge_integrals,
        }
    }

    /// The face-force walls at the current time.
    fn face_walls_now(&self) -> Vec<FaceWall> {
        self.face_walls
            .iter()
            .map(|&(f, model)| FaceWall {
                axis: f.axis(),
                plane: self.face_position(f, self.core.time),
                inward: if f.is_min() { 1.0 } else { -1.0 },
                velocity: self.face_velocity(f, self.core.time),
                model,
                admittance: self.admittance(f),
                ambient: self.p0,
            })
            .collect()
    }

    /// 1/Z of `face` (0 unless `sph.faces` makes it an impedance).
    fn admittance(&self, face: Face) -> f64 {
        self.impedances
            .iter()
            .find(|(f, _)| *f == face)
            .map_or(0.0, |(_, z)| 1.0 / z)
    }

    /// Current position of a face's plane.
    fn face_position(&self, face: Face, t: f64) -> f64 {
        solver::face_position(&self.lo, &self.hi, self.piston.as_ref(), face, t)
    }

    /// Velocity of a face along its axis (+ into the domain is +x for a min face).
    fn face_velocity(&self, face: Face, t: f64) -> f64 {
        motion::face_velocity(self.piston.as_ref(), face, t)
    }

    /// Piston velocity vector at t (zero without a piston).
    fn piston_velocity(&self, t: f64) -> Vector<D> {
        let mut v = Vector::<D>::zeros();
        if let Some((face, _)) = &self.piston {
            v[face.axis()] = self.face_velocity(*face, t);
        }
        v
    }

    fn piston_displacement(&self, t: f64) -> Vector<D> {
        let mut x = Vector::<D>::zeros();
        if let Some((face, motion)) = &self.piston {
            let sign = if face.is_min() { 1.0 } else { -1.0 };
            x[face.axis()] = sign * motion.displacement(t);
        }
        x
    }

    /// Piston acceleration at t (central difference of its velocity), m/s².
    fn piston_acceleration(&self, t: f64) -> Vector<D> {
        let h = 1e-3 * self.core.nominal_dt;
        (self.piston_velocity(t + h) - self.piston_velocity((t - h).max(0.0)))
            / (t + h - (t - h).max(0.0))
    }

    /// Absolute pressure of medium k from density and specific internal energy (Eq. 80 or
    /// 81).
    #[inline]
    fn eos_pressure(&self, k: u8, rho: f64, e: f64) -> f64 {
        self.media[k as usize].pressure(rho, e)
    }

    /// Speed of sound of medium k at (ρ, p).
    #[inline]
    fn eos_sound_speed(&self, k: u8, rho: f64, p: f64) -> f64 {
        let m = &self.media[k as usize];
        match m.eos {
            EosKind::IdealGas => (m.gamma * p.max(0.0) / rho).sqrt(),
            EosKind::Tait => m.sound_speed * (rho / m.density).powf(0.5 * (m.gamma - 1.0)),
        }
    }

    /// Momentum of the fluid and of the bodies at the last half step, and the impulse the
    /// domain's boundary particles took, N s (3 components). Without gravity, and with only
    /// dynamic walls (Lennard-Jones faces, mirror and Adami walls keep no account of their
    /// impulse), the three sum to the start's momentum.
    pub fn momentum_budget(&self) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let mut fluid = V3::zeros();
        for a in 0..self.n_fluid {
            fluid += v3_of(&self.v_half[a]) * self.mass[a];
        }
        let bodies: V3 = self.bodies.iter().map(|b| b.momentum_half()).sum();
        (
            [fluid.x, fluid.y, fluid.z],
            [bodies.x, bodies.y, bodies.z],
            self.wall_impulse,
        )
    }

    /// Volume the fluid fills, Σ m/ρ over the fluid particles, m^D.
    pub fn fluid_volume(&self) -> f64 {
        (0..self.n_fluid)
            .map(|a| self.mass[a] / self.rho_now[a])
            .sum()
    }

    /// The bodies' states now.
    pub fn body_states(&self) -> Vec<BodyState> {
        let mut out = Vec::new();
        self.bodies_into(&mut out);
        out
    }

    fn bodies_into(&self, out: &mut Vec<BodyState>) {
        out.clear();
        for b in &self.bodies {
            let q = b.q.coords;
            out.push(BodyState {
                name: b.name.clone(),
                time: self.core.time,
                position: [b.x.x, b.x.y, b.x.z],
                orientation: [q.x, q.y, q.z, q.w],
                velocity: [b.v_now.x, b.v_now.y, b.v_now.z],
                angular_velocity: [b.w_now.x, b.w_now.y, b.w_now.z],
                force: [b.force.x, b.force.y, b.force.z],
                torque: [b.torque.x, b.torque.y, b.torque.z],
                mass: b.mass,
            });
        }
    }

    /// Runs `stage` of the plan (`dt`: the step's, which stage `time_step` sets); false
    /// for a stage that does nothing here (the probes are sampled when the run asks).
    fn run_stage(&mut self, stage: Stage, dt: &mut f64) -> Result<bool, SimError> {
        match stage {
            Stage::Density => self.summation_density(),
            Stage::Walls => self.refresh_values(),
            Stage::Interactions => {
                self.interactions();
                self.lennard_jones_bodies();
                self.body_forces();
            }
            Stage::TimeStep => {
                *dt = self.time_step();
                if self.core.has_collapsed(*dt) {
                    return Err(self.core.collapsed(*dt));
                }
            }
            Stage::Leapfrog => self.leapfrog(*dt),
            Stage::Health => self.check().map_err(SimError::Diverged)?,
            Stage::Neighbours => self.neighbours(),
            Stage::Staggered => self.staggered_density(*dt),
            Stage::Sponge => self.sponge(*dt),
            Stage::Probes => return Ok(false),
        }
        Ok(true)
    }

    /// Runs the plan's rate stages (`stages::RATE_STAGES`) on the current state and returns
    /// what they give, per real particle; the state does not advance (the next step finds
    /// the same rates again).
    pub fn stage_outputs(&mut self) -> StageOutputs {
        let mut dt = f64::NAN;
        for stage in stages::RATE_STAGES {
            if self.core.plan.has(stage) {
                self.run_stage(stage, &mut dt)
                    .expect("a rate stage does not fail");
            }
        }
        let n = self.pos.len();
        StageOutputs {
            rest: self.rest.iter().map(to3).collect(),
            fluid: (0..n).map(|a| a < self.n_fluid).collect(),
            density: self.rho_now.clone(),
            acceleration: self.rates.iter().map(|r| to3(&r.acc)).collect(),
            density_rate: self.rates.iter().map(|r| r.drho).collect(),
            energy_rate: self.rates.iter().map(|r| r.de).collect(),
        }
    }

    /// Stage `health`: the first particle whose state left what the method can hold.
    fn check(&self) -> Result<(), Divergence> {
        for b in &self.bodies {
            let x = b.x;
            let finite = x
                .iter()
                .chain(b.v_now.iter())
                .chain(b.w_now.iter())
                .all(|v| v.is_finite());
            let outside = (0..D).any(|d| x[d] < self.grid_lo[d] || x[d] > self.grid_hi[d]);
            if !finite || outside {
                return Err(Divergence {
                    step: self.core.steps,
                    time: self.core.time,
                    location: format!("body {:?} at {:?}", b.name, x.as_slice()),
                    cause: if finite {
                        "the body's centre of mass left the domain (bodies meet the walls only \
                         through the fluid)"
                            .into()
                    } else {
                        "the body's position or velocity is not finite".into()
                    },
                });
            }
        }
        let bounds = Bounds {
            dims: D,
            lo: &self.lo,
            hi: &self.hi,
            piston: self.piston.as_ref(),
            time: self.core.time,
            support: self.kernel.support(),
            tolerance: Bounds::tolerance(self.spacing),
        };
        for a in 0..self.pos.len() {
            let particle = Checked {
                x: self.pos[a].as_slice(),
                v: self.v_now[a].as_slice(),
                density: self.rho_now[a],
                energy: self.e_now[a],
                medium: &self.media[self.medium_of[a] as usize],
                fluid: a < self.n_fluid,
            };
            if let Some(cause) = solver::diagnose(&particle, &bounds) {
                let location = format!("particle {a} at {:?}", self.pos[a].as_slice());
                return Err(self.core.diverged(location, cause));
            }
        }
        Ok(())
    }

    /// Shepard interpolation (PHYSICS.md "Probes") of fluid and image particles at x.
    fn read_at(&self, x: &Vector<D>) -> ProbeValue {
        let n = self.pos.len();
        let kernel = self.kernel;
        let mut wsum = 0.0;
        let (mut p, mut rho, mut v) = (0.0, 0.0, Vector::<D>::zeros());
        let mut visit = |b: usize, r: f64| {
            let source = if b >= n {
                self.ghost_src[b - n] as usize
            } else {
                b
            };
            if source >= self.n_fluid {
                return; // boundary particles (and their images) carry no probe values
            }
            let w = self.all_mass[b] / self.all_rho[b]
                * if self.variable_h {
                    kernel.value_at(r, self.all_h[b])
                } else {
                    kernel.value(r)
                };
            wsum += w;
            p += w * (self.all_p[b] - self.p0);
            rho += w * self.all_rho[b];
            v += self.all_vel[b] * w;
        };
        self.grid
            .for_each_within(x, &self.all_pos, self.support_max(), true, |b, _, r| {
                visit(b, r)
            });
        let mut velocity = [0.0; 3];
        if wsum > 0.0 {
            for d in 0..D {
                velocity[d] = v[d] / wsum;
            }
            ProbeValue {
                pressure: p / wsum,
                density: rho / wsum,
                velocity,
                displacement: None,
            }
        } else {
            ProbeValue {
                pressure: 0.0,
                density: self.rho0,
                velocity,
                displacement: None,
            }
        }
    }
}

/// Whether entry `b` of the interaction set (the `n_real` real particles, then one image per
/// entry of `ghost_src`) is a fluid particle or the image of one.
fn fluid_or_image(b: usize, n_fluid: usize, n_real: usize, ghost_src: &[u32]) -> bool {
    b < n_fluid || (b >= n_real && (ghost_src[b - n_real] as usize) < n_fluid)
}

fn distinct_axes(axes: impl Iterator<Item = usize>) -> bool {
    let mut seen = [false; 3];
    for a in axes {
        if seen[a] {
            return false;
        }
        seen[a] = true;
    }
    true
}

/// Largest distance a piston moves within the run (sampled), m.
fn piston_travel(piston: Option<&(Face, Motion)>, duration: f64) -> f64 {
    let Some((_, motion)) = piston else {
        return 0.0;
    };
    (0..=1000)
        .map(|i| motion.displacement(duration * i as f64 / 1000.0).abs())
        .fold(0.0, f64::max)
}

/// Σ W over an infinite square lattice of spacing s around a lattice point (itself included).
fn lattice_kernel_sum<const D: usize>(kernel: &Kernel, s: f64) -> f64 {
    let reach = (kernel.support() / s).ceil() as i64;
    let mut sum = 0.0;
    let mut idx = [-reach; D];
    loop {
        let r2: f64 = idx.iter().map(|&k| (k as f64 * s).powi(2)).sum();
        sum += kernel.value(r2.sqrt());
        let mut d = 0;
        loop {
            if d == D {
                return sum;
            }
            idx[d] += 1;
            if idx[d] <= reach {
                break;
            }
            idx[d] = -reach;
            d += 1;
        }
    }
}

impl<const D: usize> Simulation for SphSolver<D> {
    fn info(&self) -> SimInfo {
        let adapter = format!("cpu ({} threads)", rayon::current_num_threads());
        self.core.info("sph-cpu", adapter, D, self.pos.len(), None)
    }

    fn time(&self) -> f64 {
        self.core.time
    }

    fn steps(&self) -> u64 {
        self.core.steps
    }

    /// The step as the scene's stage plan, each stage timed for `sphonic bench`.
    fn step(&mut self) -> Result<StepStats, SimError> {
        let mut clock = std::time::Instant::now();
        let mut dt = self.core.fixed_dt.unwrap_or(f64::NAN);
        let plan = self.core.plan;
        for &stage in plan.stages() {
            if !self.run_stage(stage, &mut dt)? {
                continue;
            }
            let now = std::time::Instant::now();
            self.stage_times.add(stage, (now - clock).as_secs_f64());
            clock = now;
        }
        let pairs = |rates: &[Rates<D>]| rates.iter().map(|r| r.neighbours as u64).sum::<u64>();
        let (fluid, walls) = self.rates.split_at(self.n_fluid);
        let fluid_pairs = pairs(fluid);
        self.stage_times.fluid_pairs_count += fluid_pairs;
        self.stage_times.interactions_count += fluid_pairs + pairs(walls);
        Ok(StepStats { dt })
    }

    fn sample(&mut self, frame: &mut ProbeFrame) {
        self.refresh_values();
        frame.time = self.core.time;
        frame.values.clear();
        for x in &self.probes {
            frame.values.push(self.read_at(x));
        }
    }

    fn sample_lines(&mut self, lines: &mut [LineFrame]) {
        self.refresh_values();
        for line in lines.iter_mut() {
            line.time = self.core.time;
            for k in 0..line.positions.len() {
                let v = self.read_at(&vector::<D>(&line.positions[k]));
                line.pressure[k] = v.pressure;
                line.density[k] = v.density;
                line.velocity[k] = v.velocity;
            }
        }
    }

    fn snapshot(&mut self, frame: &mut FieldFrame) -> bool {
        frame.time = self.core.time;
        frame.positions.clear();
        frame.pressure.clear();
        frame.velocity.clear();
        for a in 0..self.n_fluid {
            let (x, v) = (self.pos[a], self.v_now[a]);
            frame.positions.push(std::array::from_fn(
                |d| if d < D { x[d] as f32 } else { 0.0 },
            ));
            frame.velocity.push(std::array::from_fn(
                |d| if d < D { v[d] as f32 } else { 0.0 },
            ));
            frame.pressure.push(
                (self.eos_pressure(self.medium_of[a], self.rho_now[a], self.e_now[a]) - self.p0)
                    as f32,
            );
        }
        true
    }

    fn bodies(&self, out: &mut Vec<BodyState>) {
        self.bodies_into(out);
    }

    fn health(&self) -> Health {
        let fluid = (0..self.n_fluid).map(|a| {
            let k = self.medium_of[a] as usize;
            FluidSample {
                mass: self.mass[a],
                speed_squared: self.v_now[a].norm_squared(),
                stored: self.e_now[a] - self.e0_of[k],
                gauge: self.eos_pressure(k as u8, self.rho_now[a], self.e_now[a]) - self.p0,
                density: self.rho_now[a],
                medium: &self.media[k],
            }
        });
        let boundary = self.pos.len() - self.n_fluid;
        let mut health = solver::health(fluid, self.core.c0, self.ghost_src.len(), boundary);
        let bodies = self.bodies.iter().map(|b| b.kinetic_energy()).sum();
        health.figures.push(("bodies_kinetic_energy", bodies));
        health
    }
}
