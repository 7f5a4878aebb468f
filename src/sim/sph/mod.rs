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
//!    half-step velocity at the drifted positions.
//!
//! Pressure in the momentum equation is gauge (p − p0, Eq. 126) by default; the energy
//! equation always uses absolute pressure, since de = (p/ρ²) dρ needs the whole p.

pub(crate) mod body;
pub mod equations;
pub mod gpu;
pub mod kernel;
pub mod neighbors;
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
    DeltaForm, DensityMode, EosKind, ExcitationSpec, Face, Medium, PressureMode, Scene,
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

    /// Builds the solver for a validated SPH scene, in its initial state.
    pub fn new(scene: &Scene) -> SphSolver<D> {
        let started = std::time::Instant::now();
        let spec = scene
            .file
            .sph
            .as_ref()
            .expect("a validated SPH scene has [sph]");
        let params = scene
            .sph
            .as_ref()
            .expect("a validated SPH scene has SPH parameters");
        let m = scene.medium;
        let s = spec.spacing;
        let kernel = Kernel::new(spec.kernel, params.smoothing_length, D);
        let lo: [f64; D] = std::array::from_fn(|d| spec.domain.min.coords()[d]);
        let hi: [f64; D] = std::array::from_fn(|d| spec.domain.max.coords()[d]);
        // The scene's medium first, then those of `sph.media`.
        let media: Vec<Medium> = std::iter::once(m)
            .chain(params.media.iter().copied())
            .collect();
        // Specific internal energy; a Tait liquid carries none (its e is not evolved).
        let energy_of = |k: usize, p: f64, rho: f64| {
            let m = &media[k];
            match m.eos {
                EosKind::IdealGas => p / ((m.gamma - 1.0) * rho),
                EosKind::Tait => 0.0,
            }
        };
        let e0_of: Vec<f64> = (0..media.len())
            .map(|k| energy_of(k, media[k].pressure, media[k].density))
            .collect();
        let piston = spec
            .piston
            .as_ref()
            .map(|p| (p.face, Motion::new(&p.motion)));
        let mirrors = Face::ALL
            .iter()
            .filter(|f| f.axis() < D)
            .filter_map(|&face| match spec.walls.model(face) {
                WallModel::Dynamic
                | WallModel::Adami
                | WallModel::LennardJones
                | WallModel::Monaghan
                | WallModel::FirstPrinciple
                | WallModel::FirstPrincipleLattice
                | WallModel::FirstPrincipleMirrored
                | WallModel::FirstPrincipleLatticeMirrored => None,
                WallModel::Mirror => Some(MirrorFace {
                    face,
                    no_slip: false,
                    corner: false,
                }),
                WallModel::MirrorNoSlip => Some(MirrorFace {
                    face,
                    no_slip: true,
                    corner: false,
                }),
                WallModel::MirrorCorner => Some(MirrorFace {
                    face,
                    no_slip: false,
                    corner: true,
                }),
            })
            .collect();

        // Bodies: their shapes and bounding boxes (grown by a spacing).
        let shapes: Vec<crate::geometry::Shape> = spec
            .bodies
            .iter()
            .map(|b| b.shape.shape().expect("a validated shape"))
            .collect();
        let boxes: Vec<(V3, V3)> = shapes
            .iter()
            .map(|sh| {
                let (lo, hi) = sh.bounds(D);
                (lo - V3::repeat(s), hi + V3::repeat(s))
            })
            .collect();
        let mut body_parts: Vec<Vec<(Vector<D>, V3)>> = vec![Vec::new(); shapes.len()];
        let spheres: Vec<(Vector<D>, f64)> = spec
            .fill_spheres
            .iter()
            .map(|sp| (vector::<D>(&sp.center.coords()), sp.radius))
            .collect();
        let fill_everywhere = spec.fill.is_empty() && spheres.is_empty();

        // Lattice: fluid at lo + (i + ½) s, boundary shell continuing it outwards.
        let layers = params.boundary_layers as i64;
        let cells: [i64; D] = std::array::from_fn(|d| params.cells[d] as i64);
        let mut fluid = Vec::new();
        let mut boundary = Vec::new();
        let mut idx = [-layers; D];
        loop {
            let x = Vector::<D>::from_fn(|d, _| lo[d] + (idx[d] as f64 + 0.5) * s);
            let outside: Vec<Face> = (0..D)
                .filter_map(|d| {
                    if idx[d] < 0 {
                        Some(Face::of(d, true))
                    } else if idx[d] >= cells[d] {
                        Some(Face::of(d, false))
                    } else {
                        None
                    }
                })
                .collect();
            if outside.is_empty() {
                let inside = |b: &crate::scene::BoxSpec| {
                    let (lo_b, hi_b) = (b.min.coords(), b.max.coords());
                    (0..D).all(|d| x[d] >= lo_b[d] && x[d] <= hi_b[d])
                };
                if let Some(o) = spec.obstacles.iter().find(|o| {
                    inside(&crate::scene::BoxSpec {
                        min: o.min.clone(),
                        max: o.max.clone(),
                    })
                }) {
                    let adami = o.model == WallModel::Adami;
                    boundary.push((
                        x,
                        Role::Boundary {
                            piston: false,
                            adami,
                        },
                    ));
                } else if let Some((k, sd, n)) = (0..shapes.len()).find_map(|k| {
                    let x3 = v3_of(&x);
                    let (lo, hi) = boxes[k];
                    if (0..D).any(|d| x3[d] < lo[d] || x3[d] > hi[d]) {
                        return None;
                    }
                    let (sd, n) = shapes[k].signed_distance(&x3, D);
                    // A Lennard-Jones body keeps the fluid half a spacing off its surface
                    // (where its repulsion vanishes, less round-off); the others take the
                    // lattice inside.
                    let keep_off = if spec.bodies[k].model == WallModel::LennardJones {
                        (0.5 - 1e-6) * s
                    } else {
                        0.0
                    };
                    (sd < keep_off).then_some((k, sd, n))
                }) {
                    if spec.bodies[k].model != WallModel::LennardJones && sd >= -(layers as f64) * s
                    {
                        body_parts[k].push((x, n));
                    }
                } else if fill_everywhere
                    || spec.fill.iter().any(inside)
                    || spheres.iter().any(|(c, r)| (x - c).norm() <= *r)
                {
                    fluid.push(x);
                }
            } else {
                let models: Vec<WallModel> = outside.iter().map(|&f| spec.walls.model(f)).collect();
                let adami = models.contains(&WallModel::Adami);
                if adami || models.contains(&WallModel::Dynamic) {
                    let on_piston = outside.len() == 1
                        && piston.as_ref().is_some_and(|(pf, _)| *pf == outside[0]);
                    boundary.push((
                        x,
                        Role::Boundary {
                            piston: on_piston,
                            adami,
                        },
                    ));
                }
            }
            // Next lattice point.
            let mut d = 0;
            loop {
                if d == D {
                    break;
                }
                idx[d] += 1;
                if idx[d] < cells[d] + layers {
                    break;
                }
                idx[d] = -layers;
                d += 1;
            }
            if d == D {
                break;
            }
        }
        let n_fluid = fluid.len();
        let mut roles = vec![Role::Fluid; n_fluid];
        roles.extend(boundary.iter().map(|&(_, role)| role));
        let mut pos = fluid;
        pos.extend(boundary.iter().map(|(x, _)| *x));
        // Each body's particles follow the domain's boundary particles, body by body.
        let mut bodies = Vec::with_capacity(shapes.len());
        let mut body_of = vec![NO_BODY; pos.len()];
        for (k, (b, shape)) in spec.bodies.iter().zip(&shapes).enumerate() {
            let mut body = body::Body::new(b, shape, D);
            body.first = pos.len();
            for (x, normal) in &body_parts[k] {
                pos.push(*x);
                roles.push(Role::Boundary {
                    adami: b.model == WallModel::Adami,
                    piston: false,
                });
                body_of.push(k as u32);
                body.offsets.push(v3_of(x) - body.x0);
                body.normals.push(*normal);
            }
            if b.model == WallModel::LennardJones {
                body.surface = shape
                    .surface_samples(D, s)
                    .into_iter()
                    .map(|(x, normal)| (x - body.x0, normal))
                    .collect();
            }
            bodies.push(body);
        }
        let n = pos.len();

        // Mass: ρ0 s^D, or for summation density the mass whose lattice sum gives ρ0.
        let unit_mass = match spec.density {
            DensityMode::Continuity => m.density * s.powi(D as i32),
            DensityMode::Summation => m.density / lattice_kernel_sum::<D>(&kernel, s),
        };
        // Each fluid particle's medium: the first `sph.media` box holding it, else the scene's.
        let medium_of: Vec<u8> = (0..n)
            .map(|a| {
                if a >= n_fluid {
                    return 0;
                }
                spec.media
                    .iter()
                    .position(|r| {
                        let (lo_r, hi_r) = (r.min.coords(), r.max.coords());
                        (0..D).all(|d| pos[a][d] >= lo_r[d] && pos[a][d] < hi_r[d])
                    })
                    .map_or(0, |i| i as u8 + 1)
            })
            .collect();
        let mut rho: Vec<f64> = medium_of
            .iter()
            .map(|&k| media[k as usize].density)
            .collect();
        let mut e: Vec<f64> = medium_of.iter().map(|&k| e0_of[k as usize]).collect();
        let mut v = vec![Vector::<D>::zeros(); n];
        // Excitations superpose: the temperature gradient (validation allows one) sets the
        // background first, whatever the order in the file; pulses then add their pressure
        // adiabatically to each particle's state, so a pulse rides on the gradient.
        let mut excitations: Vec<&ExcitationSpec> = scene.file.excitation.iter().collect();
        excitations.sort_by_key(|ex| !matches!(ex, ExcitationSpec::TemperatureGradient { .. }));
        for ex in excitations {
            match ex {
                ExcitationSpec::RadialPulse {
                    center,
                    amplitude,
                    width,
                } => {
                    let c = vector::<D>(&center.coords());
                    for a in 0..n_fluid {
                        let r = pos[a] - c;
                        v[a] +=
                            r * (amplitude / width * (-r.norm_squared() / (width * width)).exp());
                    }
                }
                ExcitationSpec::PressurePulse {
                    center,
                    amplitude,
                    width,
                } => {
                    let c = vector::<D>(&center.coords());
                    for a in 0..n_fluid {
                        let k = medium_of[a] as usize;
                        let r = pos[a] - c;
                        let before = media[k].pressure(rho[a], e[a]);
                        let p = before + amplitude * (-r.norm_squared() / (width * width)).exp();
                        // Adiabatic from the particle's state: ρ ∝ p^(1/γ) at its own entropy,
                        // e = p / ((γ−1) ρ); a liquid's density follows its pressure.
                        rho[a] = match media[k].eos {
                            EosKind::IdealGas => rho[a] * (p / before).powf(1.0 / media[k].gamma),
                            EosKind::Tait => media[k].density_at(p),
                        };
                        e[a] = energy_of(k, p, rho[a]);
                    }
                }
                ExcitationSpec::TemperatureGradient {
                    axis,
                    from,
                    to,
                    reference,
                } => {
                    // At constant pressure: e ∝ T, ρ ∝ 1/T (so c ∝ √T). Boundary particles
                    // take the temperature at their position too (clamped to the ends).
                    let extent = hi[*axis] - lo[*axis];
                    for a in 0..n {
                        let k = medium_of[a] as usize;
                        let w = ((pos[a][*axis] - lo[*axis]) / extent).clamp(0.0, 1.0);
                        let ratio = (from + (to - from) * w) / reference;
                        let p = media[k].pressure(rho[a], e[a]);
                        rho[a] = media[k].density_at(p) / ratio;
                        e[a] = energy_of(k, p, rho[a]);
                    }
                }
                ExcitationSpec::Region {
                    min,
                    max,
                    density,
                    pressure,
                    velocity,
                } => {
                    let (lo_r, hi_r) = (vector::<D>(&min.coords()), vector::<D>(&max.coords()));
                    for a in 0..n_fluid {
                        let inside = (0..D).all(|d| pos[a][d] >= lo_r[d] && pos[a][d] < hi_r[d]);
                        if !inside {
                            continue;
                        }
                        let k = medium_of[a] as usize;
                        let mk = &media[k];
                        match (density, pressure, mk.eos) {
                            (Some(d), Some(p), EosKind::IdealGas) => {
                                rho[a] = *d;
                                e[a] = energy_of(k, *p, *d);
                            }
                            (Some(d), None, EosKind::IdealGas) => {
                                // Keep the pressure: e falls as the density rises.
                                let p = (mk.gamma - 1.0) * rho[a] * e[a];
                                rho[a] = *d;
                                e[a] = energy_of(k, p, *d);
                            }
                            (None, Some(p), _) => {
                                rho[a] = mk.density_at(*p);
                                e[a] = energy_of(k, *p, rho[a]);
                            }
                            // A liquid's density sets its pressure.
                            (Some(d), _, EosKind::Tait) => rho[a] = *d,
                            (None, None, _) => {}
                        }
                        if !velocity.is_empty() {
                            v[a] = vector::<D>(velocity);
                        }
                    }
                }
                // Validation keeps tube excitations out of SPH scenes.
                _ => {}
            }
        }
        // Body particles move with their body.
        for body in &bodies {
            for (j, offset) in body.offsets.iter().enumerate() {
                v[body.first + j] = vector::<D>(body.point(offset).1.as_slice());
            }
        }
        // Each particle holds its lattice cell's volume at its own density.
        let mass: Vec<f64> = rho.iter().map(|r| unit_mass * r / m.density).collect();
        let margin = (params.boundary_layers as f64 + 2.0) * s;
        let travel = piston_travel(piston.as_ref(), scene.duration());
        let grid_lo = std::array::from_fn(|d| lo[d] - margin - travel);
        let grid_hi = std::array::from_fn(|d| hi[d] + margin + travel);
        let gravity = if spec.gravity.is_empty() {
            Vector::<D>::zeros()
        } else {
            vector::<D>(&spec.gravity)
        };
        // Whether a face is a first-principle wall taking the lattice's integrals (or the
        // continuum's).
        let uses_integrals = |lattice: bool| {
            Face::ALL.iter().any(|f| {
                f.axis() < D
                    && spec
                        .walls
                        .model(*f)
                        .first_principle()
                        .is_some_and(|fp| fp.lattice == lattice)
            })
        };
        // How many axes hold a first-principle face (a lattice one): edges need two (an
        // edge of a lattice and a continuum face takes the continuum's tables).
        let fp_axes = |lattice_only: bool| {
            (0..D)
                .filter(|&d| {
                    [true, false].iter().any(|&min| {
                        spec.walls
                            .model(Face::of(d, min))
                            .first_principle()
                            .is_some_and(|fp| fp.lattice || !lattice_only)
                    })
                })
                .count()
        };
        let edges = fp_axes(false) >= 2;
        let mut solver = SphSolver {
            kernel,
            variable_h: spec.variable_h,
            kappa: spec.kappa,
            all_h: Vec::new(),
            h_max: kernel.smoothing_length,
            media,
            medium_of,
            e0_of,
            spacing: s,
            gamma: m.gamma,
            rho0: m.density,
            p0: m.pressure,
            density_mode: spec.density,
            pressure_mode: spec.pressure,
            alpha: spec.viscosity.alpha,
            beta: spec.viscosity.beta,
            xsph: spec.xsph,
            stabilisation: spec.stabilisation,
            all_grad_rho: Vec::new(),
            gravity,
            mass,
            lo,
            hi,
            mirrors,
            piston,
            roles,
            n_fluid,
            rest: pos.clone(),
            pos,
            v_half: v.clone(),
            rho_half: rho.clone(),
            e_half: e.clone(),
            v_now: v,
            rho_now: rho,
            e_now: e,
            rates: vec![Rates::default(); n],
            all_pos: Vec::new(),
            all_vel: Vec::new(),
            all_rho: Vec::new(),
            all_mass: Vec::new(),
            all_p: Vec::new(),
            all_c: Vec::new(),
            ghost_src: Vec::new(),
            ghost_faces: Vec::new(),
            grid: CellGrid::default(),
            grid_lo,
            grid_hi,
            core: SolverCore::new(
                StagePlan::of(
                    spec.density == DensityMode::Summation,
                    spec.dt.is_none(),
                    spec.integrator == crate::scene::Integrator::Staggered,
                ),
                spec.dt,
                spec.cfl,
                params.dt,
                m.sound_speed,
                kernel.smoothing_length,
            ),
            probes: scene
                .file
                .probes
                .iter()
                .map(|p| vector::<D>(&p.at.coords()))
                .collect(),
            stage_times: StageTimes::default(),
            has_adami: false,
            staggered: spec.integrator == crate::scene::Integrator::Staggered,
            values_fresh: false,
            face_walls: Face::ALL
                .iter()
                .filter(|f| f.axis() < D)
                .map(|&f| (f, spec.walls.model(f)))
                .filter(|(_, m)| m.is_face_force())
                .collect(),
            // The quadratures only where a face uses them.
            face_integrals: if uses_integrals(false) {
                FaceIntegrals::new(&kernel)
            } else {
                FaceIntegrals::none()
            },
            lattice_integrals: if uses_integrals(true) {
                FaceIntegrals::lattice(&kernel, s, unit_mass / m.density)
            } else {
                FaceIntegrals::none()
            },
            edge_integrals: if edges {
                EdgeIntegrals::new(&kernel)
            } else {
                EdgeIntegrals::none()
            },
            lattice_edge_integrals: if edges && fp_axes(true) >= 2 {
                EdgeIntegrals::lattice(&kernel, s, unit_mass / m.density)
            } else {
                EdgeIntegrals::none()
            },
            bodies,
            body_of,
            lj_points: Vec::new(),
            lj_src: Vec::new(),
            lj_grid: CellGrid::default(),
            wall_impulse: [0.0; 3],
            wall_force: [0.0; 3],
        };
        solver.has_adami = solver
            .roles
            .iter()
            .any(|r| matches!(r, Role::Boundary { adami: true, .. }));
        solver.neighbours();
        solver.core.set_up_seconds = started.elapsed().as_secs_f64();
        solver
    }

    /// The initial state and parameters, for the GPU solver.
    pub(crate) fn setup(&self) -> Setup {
        let pad = |a: &[f64; D]| std::array::from_fn(|d| if d < D { a[d] } else { 0.0 });
        Setup {
            dims: D,
            pos: self.pos.iter().map(to3).collect(),
            vel: self.v_now.iter().map(to3).collect(),
            rho: self.rho_now.clone(),
            e: self.e_now.clone(),
            mass: self.mass.clone(),
            role: self
                .roles
                .iter()
                .map(|r| match r {
                    Role::Fluid => 0,
                    Role::Boundary { adami, piston } => {
                        use gpu::params::role;
                        role::BOUNDARY
                            | if *piston { role::PISTON } else { 0 }
                            | if *adami { role::ADAMI } else { 0 }
                    }
                })
                .collect(),
            n_fluid: self.n_fluid,
            kernel: self.kernel,
            spacing: self.spacing,
            medium: self.media[0],
            media: self
                .media
                .iter()
                .copied()
                .zip(self.e0_of.iter().copied())
                .collect(),
            medium_of: self.medium_of.clone(),
            variable_h: self.variable_h,
            alpha: self.alpha,
            beta: self.beta,
            xsph: self.xsph,
            fixed_dt: self.core.fixed_dt,
            cfl: self.core.cfl,
            nominal_dt: self.core.nominal_dt,
            gravity: to3(&self.gravity),
            lo: pad(&self.lo),
            hi: pad(&self.hi),
            grid_lo: pad(&self.grid_lo),
            grid_hi: pad(&self.grid_hi),
            mirrors: self
                .mirrors
                .iter()
                .map(|m| (m.face, m.no_slip, m.corner))
                .collect(),
            piston: self.piston.clone(),
            probes: self.probes.iter().map(to3).collect(),
            density_mode: self.density_mode,
            rest_excess: match self.density_mode {
                DensityMode::Continuity => Vec::new(),
                DensityMode::Summation => {
                    let faces = self.face_walls_now();
                    (0..self.n_fluid)
                        .into_par_iter()
                        .map(|a| self.summed_density(a, &faces) - self.rho0)
                        .collect()
                }
            },
            pressure_mode: self.pressure_mode,
            face_walls: self.face_walls.clone(),
            face_integrals: self.face_integrals.clone(),
            lattice_integrals: self.lattice_integrals.clone(),
            edge_integrals: self.edge_integrals.clone(),
            lattice_edge_integrals: self.lattice_edge_integrals.clone(),
            images: self.ghost_src.len(),
            bodies: self.bodies.len(),
            staggered: self.staggered,
            stabilisation: self.stabilisation,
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
            })
            .collect()
    }

    /// Current position of a face's plane.
    fn face_position(&self, face: Face, t: f64) -> f64 {
        let d = face.axis();
        let rest = if face.is_min() {
            self.lo[d]
        } else {
            self.hi[d]
        };
        rest + motion::face_shift(self.piston.as_ref(), face, t)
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

    /// Stage `neighbours`: every `REORDER_INTERVAL` steps the fluid particles are put in
    /// cell order (neighbours then sit close in memory), then the mirror images of fluid
    /// near mirror faces and the cell grid over real and image particles are built.
    fn neighbours(&mut self) {
        if self.core.steps.is_multiple_of(REORDER_INTERVAL) {
            self.build_images_and_grid();
            self.reorder_fluid_by_cell();
        }
        self.build_images_and_grid();
        self.place_lennard_jones_points();
    }

    /// Permutes every per-particle array of the fluid so that particles follow the grid's
    /// cell order (boundary particles keep their places after the fluid).
    fn reorder_fluid_by_cell(&mut self) {
        let n_fluid = self.n_fluid;
        let perm: Vec<usize> = self
            .grid
            .order()
            .iter()
            .map(|&i| i as usize)
            .filter(|&i| i < n_fluid)
            .collect();
        debug_assert_eq!(perm.len(), n_fluid);
        fn apply<T: Copy>(v: &mut [T], perm: &[usize]) {
            let moved: Vec<T> = perm.iter().map(|&i| v[i]).collect();
            v[..perm.len()].copy_from_slice(&moved);
        }
        apply(&mut self.pos, &perm);
        apply(&mut self.rest, &perm);
        apply(&mut self.v_half, &perm);
        apply(&mut self.rho_half, &perm);
        apply(&mut self.e_half, &perm);
        apply(&mut self.v_now, &perm);
        apply(&mut self.rho_now, &perm);
        apply(&mut self.e_now, &perm);
        apply(&mut self.mass, &perm);
        apply(&mut self.medium_of, &perm);
        apply(&mut self.rates, &perm);
    }

    fn build_images_and_grid(&mut self) {
        self.values_fresh = false;
        let n = self.pos.len();
        if self.variable_h {
            let inv_d = 1.0 / D as f64;
            self.all_h.clear();
            self.all_h
                .extend((0..n).map(|a| self.kappa * (self.mass[a] / self.rho_now[a]).powf(inv_d)));
            self.h_max = self.all_h.iter().copied().fold(0.0, f64::max);
        }
        // The largest support any pair can have.
        let support = self.support_max();
        self.all_pos.clear();
        self.all_pos.extend_from_slice(&self.pos);
        self.ghost_src.clear();
        self.ghost_faces.clear();
        let planes: Vec<f64> = self
            .mirrors
            .iter()
            .map(|m| self.face_position(m.face, self.core.time))
            .collect();
        // Fluid and body particles have images (a body's, so that the fluid near a mirror
        // wall meets the body's image where the body's particle meets the fluid's).
        let body_particles = self
            .bodies
            .iter()
            .flat_map(|b| b.first..b.first + b.offsets.len());
        for a in (0..self.n_fluid).chain(body_particles) {
            let x = self.pos[a];
            let mut near: u8 = 0;
            for (k, m) in self.mirrors.iter().enumerate() {
                if (x[m.face.axis()] - planes[k]).abs() < support {
                    near |= 1 << k;
                }
            }
            if near == 0 {
                continue;
            }
            // Every non-empty subset of the near faces: singles always, combinations only
            // of corner faces on distinct axes.
            let mut subset = near;
            while subset != 0 {
                let faces: Vec<usize> = (0..self.mirrors.len())
                    .filter(|k| subset & (1 << k) != 0)
                    .collect();
                let ok = faces.len() == 1
                    || (faces.iter().all(|&k| self.mirrors[k].corner)
                        && distinct_axes(faces.iter().map(|&k| self.mirrors[k].face.axis())));
                if ok {
                    let mut y = x;
                    for &k in &faces {
                        let d = self.mirrors[k].face.axis();
                        y[d] = 2.0 * planes[k] - y[d];
                    }
                    self.all_pos.push(y);
                    self.ghost_src.push(a as u32);
                    self.ghost_faces.push(subset);
                }
                subset = (subset - 1) & near;
            }
        }
        debug_assert_eq!(self.all_pos.len(), n + self.ghost_src.len());
        self.all_mass.clear();
        self.all_mass.extend_from_slice(&self.mass);
        self.all_mass
            .extend(self.ghost_src.iter().map(|&src| self.mass[src as usize]));
        if self.variable_h {
            let images: Vec<f64> = self
                .ghost_src
                .iter()
                .map(|&src| self.all_h[src as usize])
                .collect();
            self.all_h.extend(images);
        }
        let cell = support / neighbors::CELLS_PER_RADIUS as f64;
        self.grid
            .build(&self.all_pos, cell, self.grid_lo, self.grid_hi);
        // Cells with fluid (or its images): wall particles elsewhere have nothing to feel.
        let (n_fluid, n_real) = (self.n_fluid, self.pos.len());
        self.grid.mark(|i| i < n_fluid || i >= n_real);
    }

    /// Brings the interaction set's values (v, ρ, p, c of particles and images, Adami wall
    /// states) up to date with the `now` arrays, unless nothing changed since the last time:
    /// the runner samples after every step, and the next step starts from the same state.
    fn refresh_values(&mut self) {
        if !self.values_fresh {
            self.fill_values();
            self.adami_walls();
            self.values_fresh = true;
        }
    }

    /// Stage `walls` (values): copies v, ρ, p, c of real particles and their images from the
    /// `now` arrays; boundary particles move as prescribed.
    fn fill_values(&mut self) {
        let n = self.pos.len();
        let total = self.all_pos.len();
        self.all_vel.resize(total, Vector::<D>::zeros());
        self.all_rho.resize(total, 0.0);
        self.all_p.resize(total, 0.0);
        self.all_c.resize(total, 0.0);
        for a in 0..n {
            let k = self.medium_of[a];
            let p = self.eos_pressure(k, self.rho_now[a], self.e_now[a]);
            self.all_vel[a] = self.v_now[a];
            self.all_rho[a] = self.rho_now[a];
            self.all_p[a] = p;
            self.all_c[a] = self.eos_sound_speed(k, self.rho_now[a], p);
        }
        for g in 0..self.ghost_src.len() {
            let src = self.ghost_src[g] as usize;
            let mut v = self.v_now[src];
            for (k, m) in self.mirrors.iter().enumerate() {
                if self.ghost_faces[g] & (1 << k) == 0 {
                    continue;
                }
                let d = m.face.axis();
                let vw = self.face_velocity(m.face, self.core.time);
                if m.no_slip {
                    let mut wall = Vector::<D>::zeros();
                    wall[d] = vw;
                    v = 2.0 * wall - v;
                } else {
                    v[d] = 2.0 * vw - v[d];
                }
            }
            self.all_vel[n + g] = v;
            self.all_rho[n + g] = self.all_rho[src];
            self.all_p[n + g] = self.all_p[src];
            self.all_c[n + g] = self.all_c[src];
        }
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

    /// Stage `density` (summation, Eq. 63) for fluid particles; images follow their sources.
    fn summation_density(&mut self) {
        let faces = self.face_walls_now();
        let summed: Vec<f64> = (0..self.n_fluid)
            .into_par_iter()
            .map(|a| self.summed_density(a, &faces))
            .collect();
        self.rho_now[..self.n_fluid].copy_from_slice(&summed);
        self.values_fresh = false;
    }

    /// Fluid particle a's summation density (Eq. 63) over the current neighbours: itself,
    /// fluid, boundary particles and images; near a first-principle face divided by the
    /// fluid's part γ of the kernel.
    fn summed_density(&self, a: usize, faces: &[FaceWall]) -> f64 {
        let kernel = self.kernel;
        let (grid, all_mass, all_pos) = (&self.grid, &self.all_mass, &self.all_pos);
        let mut sum;
        if self.variable_h {
            // Pairs at the mean h̄_ab (Eq. 92).
            let (all_h, ha) = (&self.all_h, self.all_h[a]);
            sum = self.mass[a] * kernel.value_at(0.0, ha);
            let reach = kernel.support_at(0.5 * (ha + self.h_max));
            grid.for_each_neighbor(&all_pos[a], all_pos, reach, |b, _, r| {
                sum += all_mass[b] * kernel.value_at(r, 0.5 * (ha + all_h[b]))
            });
        } else {
            sum = self.mass[a] * kernel.value(0.0);
            grid.for_each_neighbor(&all_pos[a], all_pos, kernel.support(), |b, _, r| {
                sum += all_mass[b] * kernel.value(r)
            });
        }
        // Near a first-principle face the sum covers only the fluid's part γ of the
        // kernel: divide it out (each face's missing part subtracted, edges and corners
        // added back).
        let gamma = FirstPrincipleNear::at(
            all_pos[a].as_slice(),
            faces,
            kernel.support(),
            self.tables(),
        )
        .gamma;
        sum / gamma.max(0.25)
    }

    /// Stage `density gradients` (δ-SPH in Antuono's form): each fluid particle's
    /// renormalised gradient ⟨∇ρ⟩_a = L_a Σ_b V_b (ρ_b − ρ_a) ∇_a W_ab with
    /// L_a = (Σ_b V_b ∇_a W_ab ⊗ (r_b − r_a))⁻¹ (Antuono et al. 2010), over the fluid and
    /// its images; an image takes its source's, mirrored; wall particles have none.
    fn density_gradients(&mut self) {
        let kernel = self.kernel;
        let support = kernel.support();
        let (n_fluid, n_real) = (self.n_fluid, self.pos.len());
        let (grid, pos, rho, mass, ghost_src) = (
            &self.grid,
            &self.all_pos,
            &self.all_rho,
            &self.all_mass,
            &self.ghost_src,
        );
        let fluid_like = |b: usize| fluid_or_image(b, n_fluid, n_real, ghost_src);
        let mut out: Vec<Vector<D>> = (0..n_fluid)
            .into_par_iter()
            .map(|a| {
                let mut m = nalgebra::SMatrix::<f64, D, D>::zeros();
                let mut s = Vector::<D>::zeros();
                grid.for_each_neighbor(&pos[a], pos, support, |b, rab, dist| {
                    if !fluid_like(b) {
                        return;
                    }
                    let vb = mass[b] / rho[b];
                    let grad = rab * (kernel.derivative(dist) / dist);
                    m -= grad * rab.transpose() * vb;
                    s += grad * ((rho[b] - rho[a]) * vb);
                });
                m.try_inverse().map_or(Vector::<D>::zeros(), |l| l * s)
            })
            .collect();
        out.resize(n_real, Vector::<D>::zeros());
        for g in 0..ghost_src.len() {
            let mut v = out[ghost_src[g] as usize];
            for (k, m) in self.mirrors.iter().enumerate() {
                if self.ghost_faces[g] & (1 << k) != 0 {
                    let d = m.face.axis();
                    v[d] = -v[d];
                }
            }
            out.push(v);
        }
        self.all_grad_rho = out;
    }

    /// Stage `interactions`: rates of every real particle, gathered over its neighbours.
    fn interactions(&mut self) {
        if matches!(
            self.stabilisation,
            Stabilisation::DeltaSph {
                form: DeltaForm::Antuono,
                ..
            }
        ) {
            self.density_gradients();
        }
        let kernel = self.kernel;
        let support = kernel.support();
        let h = kernel.smoothing_length;
        let eta2 = 0.01 * h * h;
        let (alpha, beta, xsph) = (self.alpha, self.beta, self.xsph);
        let mass = &self.all_mass;
        let p_ref = match self.pressure_mode {
            PressureMode::Gauge => self.p0,
            PressureMode::Absolute => 0.0,
        };
        let gravity = self.gravity;
        let n_fluid = self.n_fluid;
        let (grid, pos, vel, rho, p, c) = (
            &self.grid,
            &self.all_pos,
            &self.all_vel,
            &self.all_rho,
            &self.all_p,
            &self.all_c,
        );
        let roles = &self.roles;
        let body_of = &self.body_of;
        let ghost_src = &self.ghost_src;
        let n_real = roles.len();
        let faces = self.face_walls_now();
        // The rates are written while the tables and the state are read: out of `self`.
        let mut rates = std::mem::take(&mut self.rates);
        let tables = self.tables();
        let interface_form = self.media.len() > 1;
        let (variable_h, all_h, h_max) = (self.variable_h, &self.all_h, self.h_max);
        let (lj_r0, lj_d) = (0.5 * self.spacing, self.core.c0 * self.core.c0);
        // Monaghan's strength and range.
        let (mk_a, mk_range) = (0.01 * self.core.c0 * self.core.c0 / h, 2.0 * h);
        // δ-SPH's 2 δ h c0 (PHYSICS.md §6), with Antuono's gradients or without.
        let (delta_coef, antuono) = match self.stabilisation {
            Stabilisation::DeltaSph { delta, form } => {
                (2.0 * delta * h * self.core.c0, form == DeltaForm::Antuono)
            }
            _ => (0.0, false),
        };
        let riemann = match self.stabilisation {
            Stabilisation::Riemann { eta, limit_density } => Some((eta, limit_density)),
            _ => None,
        };
        let grad_rho = &self.all_grad_rho;
        // The fluid and its images: what density diffusion couples (a wall has no flux).
        let fluid_like = |b: usize| fluid_or_image(b, n_fluid, n_real, ghost_src);
        rates.par_iter_mut().enumerate().for_each(|(a, out)| {
            let mut r = Rates::<D>::default();
            // Adami wall particles take their state from the fluid each step: no rates (a
            // body's still sum the fluid's force on them).
            if matches!(roles[a], Role::Boundary { adami: true, .. }) && body_of[a] == NO_BODY {
                *out = r;
                return;
            }
            let (xa, va, rhoa, pa, ca) = (pos[a], vel[a], rho[a], p[a], c[a]);
            let pa_m = (pa - p_ref) / (rhoa * rhoa);
            let pa_e = pa / (rhoa * rhoa);
            let boundary = a >= n_fluid;
            if boundary && !grid.marked_near(&xa) {
                *out = r;
                return;
            }
            let reach = if variable_h {
                kernel.support_at(0.5 * (all_h[a] + h_max))
            } else {
                support
            };
            grid.for_each_neighbor(&xa, pos, reach, |b, rab, dist| {
                // A wall particle feels only the fluid (and its images): wall–wall pairs are
                // at rest relative to each other, or slide along a piston, which is no flow;
                // a body's particle and a body's image are a wall pair too.
                if boundary
                    && b >= n_fluid
                    && (b < n_real || ghost_src[b - n_real] as usize >= n_fluid)
                {
                    return;
                }
                // The pair's smoothing length: fixed, or the mean h̄_ab (Eq. 92).
                let hab = if variable_h {
                    let hab = 0.5 * (all_h[a] + all_h[b]);
                    if dist >= kernel.support_at(hab) {
                        return;
                    }
                    hab
                } else {
                    h
                };
                r.neighbours += 1;
                let vab = va - vel[b];
                let rhob = rho[b];
                let dw = if variable_h {
                    kernel.derivative_at(dist, hab)
                } else {
                    kernel.derivative(dist)
                };
                let grad = rab * (dw / dist);
                let vdotr = vab.dot(&rab);
                // Monaghan viscosity (Eq. 70), only for approaching pairs.
                let mut pi = 0.0;
                if vdotr < 0.0 && (alpha > 0.0 || beta > 0.0) {
                    let (hv, eta2) = if variable_h {
                        (hab, 0.01 * hab * hab)
                    } else {
                        (h, eta2)
                    };
                    let mu = hv * vdotr / (dist * dist + eta2);
                    r.max_mu = r.max_mu.max(-mu);
                    let cbar = 0.5 * (ca + c[b]);
                    let rhobar = 0.5 * (rhoa + rhob);
                    pi = (-alpha * cbar * mu + beta * mu * mu) / rhobar;
                }
                let mb = mass[b];
                if interface_form {
                    // Volume-weighted (Colagrossi & Landrini 2003): the neighbour enters by
                    // its volume V_b = m_b/ρ_b, not its mass, so a heavy medium's particles
                    // do not set a light one's density rate across an interface.
                    let vb = mb / rhob;
                    let div = vb * vab.dot(&grad);
                    r.acc -= grad * (vb / rhoa * (pa - p_ref + p[b] - p_ref) + mb * pi);
                    r.drho += rhoa * div;
                    r.de += pa / rhoa * div + 0.5 * mb * pi * vab.dot(&grad);
                } else if let Some((eta, limit_density)) = riemann {
                    // Zhang, Hu & Adams 2017 along e_ab (a towards b): left state a, right b.
                    let e = rab * (-1.0 / dist);
                    let (ul, ur) = (va.dot(&e), vel[b].dot(&e));
                    let (cbar, rhobar) = (0.5 * (ca + c[b]), 0.5 * (rhoa + rhob));
                    let z = rhobar * cbar;
                    let limiter = (eta * (ul - ur).max(0.0) / cbar).min(1.0);
                    let p_diss = 0.5 * limiter * z * (ul - ur);
                    let u_diss =
                        (pa - p[b]) / (2.0 * z) * if limit_density { limiter } else { 1.0 };
                    // v_a − v*_ab: v* = v̄ + (U* − Ū) e_ab.
                    let rel_grad = (vab * 0.5 - e * u_diss).dot(&grad);
                    let k = 2.0 * mb / (rhoa * rhob);
                    let p_star_m = 0.5 * (pa + p[b]) - p_ref + p_diss;
                    let p_star_e = 0.5 * (pa + p[b]) + p_diss;
                    r.acc -= grad * (k * p_star_m + mb * pi);
                    r.drho += 2.0 * rhoa * (mb / rhob) * rel_grad;
                    // Energy with the same pair work as momentum: conservative.
                    r.de += k * p_star_e * rel_grad + 0.5 * mb * pi * vab.dot(&grad);
                } else {
                    let inv_rhob2 = 1.0 / (rhob * rhob);
                    let (pb_m, pb_e) = ((p[b] - p_ref) * inv_rhob2, p[b] * inv_rhob2);
                    r.acc += equations::momentum(&grad, mb, pa_m, pb_m, pi);
                    r.drho += equations::continuity(&grad, mb, &vab);
                    r.de += equations::energy(&grad, mb, pa_e, pb_e, pi, &vab);
                }
                if delta_coef > 0.0 && !boundary && fluid_like(b) {
                    // δ-SPH (Molteni & Colagrossi 2009; Antuono et al. 2010): a discrete
                    // Laplacian of ρ, and e along the adiabat, de = (p/ρ²) dρ.
                    let mut diff = rhoa - rhob;
                    if antuono {
                        diff -= 0.5 * (grad_rho[a] + grad_rho[b]).dot(&rab);
                    }
                    let dd =
                        delta_coef * diff * rab.dot(&grad) / (dist * dist + eta2) * (mb / rhob);
                    r.drho += dd;
                    r.de += pa_e * dd;
                }
                if xsph > 0.0 {
                    let w = if variable_h {
                        kernel.value_at(dist, hab)
                    } else {
                        kernel.value(dist)
                    };
                    r.xsph -= vab * (xsph * mb / (0.5 * (rhoa + rhob)) * w);
                }
            });
            if a < n_fluid {
                r.acc += gravity;
                let fp = FirstPrincipleNear::at(xa.as_slice(), &faces, support, tables);
                first_principle::add_rates(&mut r, &fp, &faces, &va, pa, rhoa, p_ref);
                for f in &faces {
                    let d = f.axis;
                    // Distance to the face, positive inside the domain.
                    let dist = f.inward * (xa[d] - f.plane);
                    match f.model {
                        WallModel::LennardJones if dist < lj_r0 => {
                            r.acc[d] += f.inward * lennard_jones::acceleration(dist, lj_r0, lj_d);
                        }
                        WallModel::Monaghan if dist < mk_range => {
                            r.acc[d] += f.inward * monaghan::acceleration(dist, mk_a, mk_range);
                        }
                        _ => {}
                    }
                }
            } else {
                // Boundary particles move as prescribed (or with their body); `acc` keeps the
                // fluid's pair sum on them, the reaction of its force on the fluid, for the
                // bodies' forces and the walls' impulse.
                r.xsph = Vector::<D>::zeros();
                debug_assert!(matches!(roles[a], Role::Boundary { .. }));
            }
            *out = r;
        });
        self.rates = rates;
    }

    /// Stage `time step`: fixed, or Eq. 88–89 from the rates just found.
    fn time_step(&self) -> f64 {
        if let Some(dt) = self.core.fixed_dt {
            return dt;
        }
        let mut dt = f64::INFINITY;
        for a in 0..self.n_fluid {
            let h = if self.variable_h {
                self.all_h[a]
            } else {
                self.kernel.smoothing_length
            };
            let ca = self.all_c[a];
            let mu = self.rates[a].max_mu;
            dt = dt.min(h / (ca + 0.6 * (self.alpha * ca + self.beta * mu)));
            let f = self.rates[a].acc.norm();
            if f > 0.0 {
                dt = dt.min((h / f).sqrt());
            }
        }
        if dt.is_finite() {
            self.core.cfl * dt
        } else {
            self.core.nominal_dt
        }
    }

    /// Stage `leapfrog` (Eq. 85–87): kick to t + Δt/2, drift to t + Δt, predict at t + Δt.
    fn leapfrog(&mut self, dt: f64) {
        let kick = match self.core.dt_prev {
            None => 0.5 * dt,
            Some(prev) => 0.5 * (prev + dt),
        };
        let first = self.core.dt_prev.is_none();
        let t_mid = self.core.time + 0.5 * dt;
        let t_next = self.core.time + dt;
        let v_piston_mid = self.piston_velocity(t_mid);
        let v_piston_next = self.piston_velocity(t_next);
        let x_piston_next = self.piston_displacement(t_next);
        for a in 0..self.pos.len() {
            let r = self.rates[a];
            let base_rho = if first {
                self.rho_now[a]
            } else {
                self.rho_half[a]
            };
            let base_e = if first { self.e_now[a] } else { self.e_half[a] };
            // The staggered integrator advances ρ and e after the drift (`step`).
            if !self.staggered {
                self.rho_half[a] = base_rho + kick * r.drho;
                // A Tait liquid's pressure depends on density alone: its e is not evolved.
                let liquid = self.media[self.medium_of[a] as usize].eos == EosKind::Tait;
                let de = if liquid { 0.0 } else { r.de };
                self.e_half[a] = base_e + kick * de;
                self.rho_now[a] = self.rho_half[a] + 0.5 * dt * r.drho;
                self.e_now[a] = self.e_half[a] + 0.5 * dt * de;
            }
            match self.roles[a] {
                Role::Fluid => {
                    let base_v = if first { self.v_now[a] } else { self.v_half[a] };
                    self.v_half[a] = base_v + r.acc * kick;
                    self.pos[a] += (self.v_half[a] + r.xsph) * dt;
                    self.v_now[a] = self.v_half[a] + r.acc * (0.5 * dt);
                }
                Role::Boundary { piston, .. } => {
                    if piston {
                        self.v_half[a] = v_piston_mid;
                        self.v_now[a] = v_piston_next;
                        self.pos[a] = self.rest[a] + x_piston_next;
                    }
                }
            }
        }
        // Bodies, then their particles; the domain's walls take the fluid's impulse.
        let g = v3_of(&self.gravity);
        for body in &mut self.bodies {
            body.advance(g, dt, kick, first, t_mid, t_next);
            for (j, offset) in body.offsets.iter().enumerate() {
                let a = body.first + j;
                let (x, v) = body.point(offset);
                self.pos[a] = vector::<D>(x.as_slice());
                self.v_now[a] = vector::<D>(v.as_slice());
                self.v_half[a] = vector::<D>(body.point_half(offset).as_slice());
            }
        }
        for d in 0..3 {
            self.wall_impulse[d] += self.wall_force[d] * kick;
        }
        self.core.took_step(dt);
        self.values_fresh = false;
    }

    /// Stage `staggered`: the leapfrog kicked v to t + dt/2 and drifted the positions but
    /// left ρ and e at t (the force took them); they go to t + dt with the rates of that
    /// velocity at the new positions. (`rho_now`/`e_now` are permuted with the particles
    /// when the neighbour rebuild sorts them.)
    fn staggered_density(&mut self, dt: f64) {
        let v_pred = std::mem::replace(&mut self.v_now, self.v_half.clone());
        self.values_fresh = false;
        self.refresh_values();
        self.interactions();
        for a in 0..self.pos.len() {
            let r = self.rates[a];
            let liquid = self.media[self.medium_of[a] as usize].eos == EosKind::Tait;
            self.rho_now[a] += dt * r.drho;
            if !liquid {
                self.e_now[a] += dt * r.de;
            }
            self.rho_half[a] = self.rho_now[a];
            self.e_half[a] = self.e_now[a];
        }
        self.v_now = v_pred;
        self.values_fresh = false;
    }

    /// The fluid's force and torque on each body (its particles' reactions), and on the
    /// domain's boundary particles.
    fn body_forces(&mut self) {
        let (pos, rates, mass) = (&self.pos, &self.rates, &self.mass);
        for body in &mut self.bodies {
            // Lennard-Jones reactions were summed by `lennard_jones_bodies`.
            if body.model != WallModel::LennardJones {
                body.force = V3::zeros();
                body.torque = V3::zeros();
            }
            for j in 0..body.offsets.len() {
                let a = body.first + j;
                let f = v3_of(&rates[a].acc) * mass[a];
                body.force += f;
                body.torque += (v3_of(&pos[a]) - body.x).cross(&f);
            }
        }
        let mut wall = V3::zeros();
        for a in self.n_fluid..self.pos.len() {
            if self.body_of[a] == NO_BODY {
                wall += v3_of(&rates[a].acc) * mass[a];
            }
        }
        self.wall_force = [wall.x, wall.y, wall.z];
    }

    /// Lennard-Jones bodies (thesis 4.7.2 with Eq. 113): a fluid particle nearer than r0 =
    /// s/2 to the surface, measured along the normal of its nearest surface sample, is
    /// pushed out by a = D [(r0/d)^12 − (r0/d)^4] / d (D = c0², as the faces); the body
    /// takes −m a at the force point r − d n.
    fn lennard_jones_bodies(&mut self) {
        for body in &mut self.bodies {
            if body.model == WallModel::LennardJones {
                body.force = V3::zeros();
                body.torque = V3::zeros();
            }
        }
        if self.lj_points.is_empty() {
            return;
        }
        let (r0, strength) = (0.5 * self.spacing, self.core.c0 * self.core.c0);
        let reach = 1.5 * self.spacing;
        let (grid, points, src, bodies) =
            (&self.lj_grid, &self.lj_points, &self.lj_src, &self.bodies);
        let (pos, mass) = (&self.pos, &self.mass);
        let n_fluid = self.n_fluid;
        let reactions: Vec<(usize, V3, V3)> = self.rates[..n_fluid]
            .par_iter_mut()
            .enumerate()
            .filter_map(|(a, r)| {
                let mut nearest: Option<(f64, usize)> = None;
                grid.for_each_neighbor(&pos[a], points, reach, |k, _, dist| {
                    if nearest.is_none_or(|(d, _)| dist < d) {
                        nearest = Some((dist, k));
                    }
                });
                let (_, k) = nearest?;
                let (b, j) = src[k];
                let body = &bodies[b as usize];
                let normal = body.q * body.surface[j as usize].1;
                let x = v3_of(&pos[a]);
                let d = normal.dot(&(x - v3_of(&points[k])));
                if d >= r0 {
                    return None;
                }
                let acc = normal * lennard_jones::acceleration(d, r0, strength);
                r.acc += vector::<D>(acc.as_slice());
                Some((b as usize, -acc * mass[a], x - normal * d))
            })
            .collect();
        for (b, f, at) in reactions {
            let body = &mut self.bodies[b];
            body.force += f;
            body.torque += (at - body.x).cross(&f);
        }
    }

    /// World positions of the Lennard-Jones bodies' surface samples and their grid.
    fn place_lennard_jones_points(&mut self) {
        self.lj_points.clear();
        self.lj_src.clear();
        for (b, body) in self.bodies.iter().enumerate() {
            for (j, (offset, _)) in body.surface.iter().enumerate() {
                self.lj_points
                    .push(vector::<D>(body.point(offset).0.as_slice()));
                self.lj_src.push((b as u32, j as u32));
            }
        }
        if !self.lj_points.is_empty() {
            let cell = self.kernel.support() / neighbors::CELLS_PER_RADIUS as f64;
            self.lj_grid
                .build(&self.lj_points, cell, self.grid_lo, self.grid_hi);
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
            tolerance: 0.5 * self.spacing,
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
        self.stage_times.interactions_count +=
            self.rates.iter().map(|r| r.neighbours as u64).sum::<u64>();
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
