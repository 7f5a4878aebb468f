//! The uniform parameters of every SPH kernel, mirrored field for field by `struct Params`
//! in shaders/common.wgsl (a test checks the sizes agree, with naga, without a GPU).

use bytemuck::{Pod, Zeroable};

/// See shaders/common.wgsl for each field's meaning. Every group of four scalars is one
/// 16-byte row of the WGSL uniform layout; vectors are `[_; 4]` (vec4).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct Params {
    pub n: u32,
    pub n_fluid: u32,
    pub dims: u32,
    pub image_capacity: u32,
    pub cells: [u32; 4],
    pub grid_lo: [f32; 4],
    pub kernel: u32,
    pub naive: u32,
    pub n_media: u32,
    pub n_mirrors: u32,
    pub h: f32,
    pub support: f32,
    pub inv_cell: f32,
    pub norm: f32,
    pub alpha: f32,
    pub beta: f32,
    pub xsph: f32,
    /// 0 in the parameters of the state at t (`params_now`), 1 in those of the state the
    /// leapfrog makes: which of `Control::wall` the kernels read.
    pub state: u32,
    pub p0: f32,
    pub p_offset: f32,
    pub n_points: u32,
    pub check_tolerance: f32,
    pub gravity: [f32; 4],
    pub summation: u32,
    pub rest_setup: u32,
    pub n_faces: u32,
    /// Rows of the flat-wall integrals at the start of `face_table` (the moving wall's
    /// table, if any, follows them).
    pub face_nodes: u32,
    pub lj_r0: f32,
    pub lj_d: f32,
    pub mk_a: f32,
    pub table_scale: f32,
    /// The moving wall (a piston): (axis, 1 for a min face, 2 for a max face, 0 for none,
    /// 0). Its motion is evaluated on the device (`Clock::motion`, `Control::wall`).
    pub piston: [f32; 4],
    /// The edge and corner tables of first-principle faces in `face_table`: (first edge
    /// row, first corner row, edge intervals, corner intervals); all 0 without edges.
    pub tables: [u32; 4],
    /// Rest planes of the faces per axis (the moving face's displacement is added on the
    /// device; only the moving face has a velocity).
    pub face_lo: [f32; 4],
    pub face_hi: [f32; 4],
    /// (axis, plane rest position, plane displacement, 0) per mirror face, the moving
    /// wall's displacement and velocity added on the device.
    pub mirror_a: [[f32; 4]; 6],
    /// (no-slip, corner, 1 when it is the moving wall, 0) per mirror face.
    pub mirror_b: [[f32; 4]; 6],
    /// (axis, inward sign, model code, 1/Z of an impedance face or 0) per face-force wall.
    pub faces_a: [[f32; 4]; 6],
    /// (plane rest position, plane displacement, 1 when it is the moving wall, the factor of
    /// the wall velocity terms: 2 on a mirrored first-principle wall, else 1) per face-force
    /// wall.
    pub faces_b: [[f32; 4]; 6],
    /// Two rows per medium (the scene's first, then `sph.media`): (ρ0, e0, γ, Tait B) and
    /// (ρ_ref, e_ref, liquid, ρ_ref less the scene medium's); stored density and energy are
    /// deviations from ρ_ref and e_ref (ρ0 and e0, or 0 in the naive formulation).
    pub media: [[f32; 4]; 2 * MAX_MEDIA],
    /// 1: the staggered integrator (the leapfrog leaves ρ and e; stage `staggered` advances
    /// them with the rates of the half-step velocity at the drifted positions).
    pub staggered: u32,
    /// `stabilisation` codes below.
    pub stabilisation: u32,
    /// δ-SPH: 2 δ h c0; Riemann: the limiter's η.
    pub stab_a: f32,
    /// Riemann: 1 when the density term is limited too.
    pub stab_b: u32,
    /// 1: a variable smoothing length, each particle's h = κ (m/ρ)^(1/d) from its current
    /// density (Eq. 92), pairs at the mean h̄_ab; continuity density only.
    pub variable_h: u32,
    /// κ = h / spacing.
    pub kappa: f32,
    /// The largest h the cell grid covers (`reach` is its support): a particle past it
    /// stops the run (`flag::H_RANGE`).
    pub h_limit: f32,
    /// The cell grid's width and the mirror images' reach from their face: the kernel's
    /// support, or with a variable h the support at `h_limit`.
    pub reach: f32,
    /// Damping zones of absorbing faces (stage `sponge`) in `sponge_a`/`sponge_b`.
    pub n_sponges: u32,
    pub sponge_pad: [u32; 3],
    /// (axis, where the zone starts along it, +1 on a max face / −1 on a min face (the
    /// direction of depth), 1 / depth) per zone.
    pub sponge_a: [[f32; 4]; 6],
    /// (σmax, grading order, 0, 0) per zone.
    pub sponge_b: [[f32; 4]; 6],
}

/// Threads per workgroup of every kernel (`WG` in the kernels; the scans and the dt
/// reduction hold one workgroup's worth in workgroup memory).
pub const WG: u32 = 256;

/// Bits of a particle's role word (`Setup::role`; on the device `disp.w`, which also
/// holds the particle's medium from bit `MEDIUM_SHIFT` up).
pub mod role {
    pub const BOUNDARY: u32 = 1;
    pub const PISTON: u32 = 2;
    pub const ADAMI: u32 = 4;
    pub const MEDIUM_SHIFT: u32 = 3;
}

/// `Params::stabilisation` codes (`STAB_*` in shaders/common.wgsl).
pub mod stabilisation {
    pub const NONE: u32 = 0;
    pub const DELTA_SPH: u32 = 1;
    pub const RIEMANN: u32 = 2;
}

/// `Params::state` values: which state the kernels read.
pub mod state {
    /// The state at t (the rates of the step).
    pub const NOW: u32 = 0;
    /// The state the leapfrog makes (positions, walls and predicted velocity at t + dt).
    pub const NEXT: u32 = 1;
    /// As `NEXT`, with the velocity at t + dt/2 (the staggered integrator's second pass).
    pub const HALF: u32 = 2;
}

/// Media a scene may hold on the GPU: the scene's and up to seven of `sph.media`.
pub const MAX_MEDIA: usize = 8;

/// `faces_a` model codes.
pub mod face_model {
    pub const LENNARD_JONES: u32 = 1;
    pub const MONAGHAN: u32 = 2;
    pub const FIRST_PRINCIPLE: u32 = 3;
    pub const FIRST_PRINCIPLE_LATTICE: u32 = 4;
}

/// The constants the kernels share with the host, as WGSL: the first lines of every
/// kernel's source (`shader_source`), so each is written once, here, and the shaders name
/// them (`WG`, `ROLE_*`, `STAB_*`, `FACE_*`, `STATE_*`, `MOTION_*`, `HALT_*`, `COUNTER_*`,
/// `FLAG_*`).
pub fn wgsl_constants() -> String {
    let mut out = String::from(
        "// Generated from the Rust constants (sim/sph/gpu/params.rs, `wgsl_constants`).\n",
    );
    let groups: [(&str, &[(&str, u32)]); 9] = [
        ("", &[("WG", WG)]),
        (
            "ROLE_",
            &[
                ("BOUNDARY", role::BOUNDARY),
                ("PISTON", role::PISTON),
                ("ADAMI", role::ADAMI),
                ("MEDIUM_SHIFT", role::MEDIUM_SHIFT),
            ],
        ),
        (
            "STAB_",
            &[
                ("NONE", stabilisation::NONE),
                ("DELTA", stabilisation::DELTA_SPH),
                ("RIEMANN", stabilisation::RIEMANN),
            ],
        ),
        (
            "FACE_",
            &[
                ("LENNARD_JONES", face_model::LENNARD_JONES),
                ("MONAGHAN", face_model::MONAGHAN),
                ("FIRST_PRINCIPLE", face_model::FIRST_PRINCIPLE),
                (
                    "FIRST_PRINCIPLE_LATTICE",
                    face_model::FIRST_PRINCIPLE_LATTICE,
                ),
            ],
        ),
        (
            "STATE_",
            &[
                ("NOW", state::NOW),
                ("NEXT", state::NEXT),
                ("HALF", state::HALF),
            ],
        ),
        (
            "MOTION_",
            &[
                ("NONE", motion::NONE),
                ("CONSTANT", motion::CONSTANT),
                ("SINE", motion::SINE),
                ("TABLE", motion::TABLE),
            ],
        ),
        (
            "HALT_",
            &[
                ("RUN", halt::RUN),
                ("STOPPED", halt::STOPPED),
                ("COLLAPSED", halt::COLLAPSED),
            ],
        ),
        (
            "COUNTER_",
            &[
                ("IMAGES", counter::IMAGES as u32),
                ("DT_BITS", counter::DT_BITS as u32),
                ("FLAGS", counter::FLAGS as u32),
                ("FIRST_BAD", counter::FIRST_BAD as u32),
                ("PAIRS", counter::PAIRS as u32),
                ("OVERFLOW", counter::OVERFLOW as u32),
                ("COUNT", counter::COUNT as u32),
            ],
        ),
        (
            "FLAG_",
            &[
                ("NOT_FINITE", flag::NOT_FINITE),
                ("DENSITY_RANGE", flag::DENSITY_RANGE),
                ("ENERGY", flag::ENERGY),
                ("WALL", flag::WALL),
                ("H_RANGE", flag::H_RANGE),
            ],
        ),
    ];
    for (prefix, constants) in groups {
        for (name, value) in constants {
            out += &format!("const {prefix}{name}: u32 = {value}u;\n");
        }
    }
    out
}

/// Byte offset of `n_points` (written alone before each sampling dispatch).
pub const N_POINTS_OFFSET: u64 = std::mem::offset_of!(Params, n_points) as u64;

/// The clock of `struct Control` in shaders/common.wgsl, after its eight counters: what the
/// host writes before a batch of steps (and stage `clock` and `record` then keep).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct Clock {
    pub dt: f32,
    pub kick: f32,
    pub first: u32,
    pub halt: u32,
    pub t_hi: f32,
    pub t_lo: f32,
    pub until_hi: f32,
    pub until_lo: f32,
    pub dt_prev: f32,
    pub step: u32,
    pub device_dt: u32,
    pub collapsed: f32,
    pub cfl: f32,
    pub nominal_dt: f32,
    pub min_dt: f32,
    /// `motion` codes below.
    pub motion_kind: u32,
    /// The moving wall's motion, anchored at the time t0 the batch starts from (so that
    /// float32 evaluates it at the small t - t0): constant (V, t0 - start, ramp, 0), sine
    /// (A, omega, (omega t0 + phase) mod 2 pi, displacement at t0), table (first row in
    /// `face_table`, rows, 0, 0, the two counts as u32 bits).
    pub motion: [f32; 4],
    pub t0_hi: f32,
    pub t0_lo: f32,
    /// +1 for a min face, -1 for a max face: the wall's motion along +axis.
    pub motion_sign: f32,
    pub pad: u32,
    /// The moving wall's (displacement, velocity, acceleration along +axis, velocity at the
    /// mid-step) in the state at t (0) and in the state the leapfrog makes (1); stage
    /// `clock` writes 1 at t + dt, `record` copies it to 0.
    pub wall: [[f32; 4]; 2],
}

/// `Clock::motion_kind` values.
pub mod motion {
    pub const NONE: u32 = 0;
    pub const CONSTANT: u32 = 1;
    pub const SINE: u32 = 2;
    pub const TABLE: u32 = 3;
}

/// `halt` values.
pub mod halt {
    pub const RUN: u32 = 0;
    /// Stopped by the device: the time reached `until`, a health flag, an image overflow.
    pub const STOPPED: u32 = 1;
    pub const COLLAPSED: u32 = 2;
}

/// Byte offsets in the control buffer: counters, the clock, then two `vec4<u32>` per step.
pub const CLOCK_OFFSET: u64 = 4 * counter::COUNT as u64;
pub const HISTORY_OFFSET: u64 = CLOCK_OFFSET + std::mem::size_of::<Clock>() as u64;
pub const RECORD_BYTES: u64 = 32;

/// A time as two floats, hi + lo (the device's clock).
pub fn split_time(t: f64) -> (f32, f32) {
    let hi = t as f32;
    if hi.is_finite() {
        (hi, (t - hi as f64) as f32)
    } else {
        (hi, 0.0)
    }
}

/// Indices into the control buffer's counters.
pub mod counter {
    pub const IMAGES: usize = 0;
    pub const DT_BITS: usize = 1;
    pub const FLAGS: usize = 2;
    pub const FIRST_BAD: usize = 3;
    pub const PAIRS: usize = 4;
    pub const OVERFLOW: usize = 5;
    pub const COUNT: usize = 8;
}

/// Health flags the leapfrog sets.
pub mod flag {
    pub const NOT_FINITE: u32 = 1;
    pub const DENSITY_RANGE: u32 = 2;
    pub const ENERGY: u32 = 4;
    pub const WALL: u32 = 8;
    /// A variable h grew past the cell grid's `h_limit`.
    pub const H_RANGE: u32 = 16;
}
