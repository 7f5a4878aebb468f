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
    pub pad1: u32,
    pub p0: f32,
    pub p_offset: f32,
    pub n_points: u32,
    pub check_tolerance: f32,
    pub gravity: [f32; 4],
    pub summation: u32,
    pub rest_setup: u32,
    pub n_faces: u32,
    pub pad0: u32,
    pub lj_r0: f32,
    pub lj_d: f32,
    pub mk_a: f32,
    pub table_scale: f32,
    pub piston_v_mid: [f32; 4],
    pub piston_v_next: [f32; 4],
    pub piston_x_next: [f32; 4],
    pub face_lo: [f32; 4],
    pub face_hi: [f32; 4],
    pub face_v_lo: [f32; 4],
    pub face_v_hi: [f32; 4],
    pub piston_accel: [f32; 4],
    /// (axis, plane rest position, plane displacement, wall velocity) per mirror face.
    pub mirror_a: [[f32; 4]; 6],
    /// (no-slip, corner, 0, 0) per mirror face.
    pub mirror_b: [[f32; 4]; 6],
    /// (axis, inward sign, model code, wall velocity along +axis) per face-force wall.
    pub faces_a: [[f32; 4]; 6],
    /// (plane rest position, plane displacement, 0, 0) per face-force wall.
    pub faces_b: [[f32; 4]; 6],
    /// Two rows per medium (the scene's first, then `sph.media`): (ρ0, e0, γ, Tait B) and
    /// (ρ_ref, e_ref, liquid, ρ_ref less the scene medium's); stored density and energy are
    /// deviations from ρ_ref and e_ref (ρ0 and e0, or 0 in the naive formulation).
    pub media: [[f32; 4]; 2 * MAX_MEDIA],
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
    pub pad: u32,
}

/// `halt` values.
pub mod halt {
    pub const RUN: u32 = 0;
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
}
