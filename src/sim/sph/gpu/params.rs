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
    pub liquid: u32,
    pub n_mirrors: u32,
    pub h: f32,
    pub support: f32,
    pub inv_cell: f32,
    pub norm: f32,
    pub alpha: f32,
    pub beta: f32,
    pub xsph: f32,
    pub gamma: f32,
    pub rho0: f32,
    pub e0: f32,
    pub p0: f32,
    pub tait_b: f32,
    pub rho_ref: f32,
    pub e_ref: f32,
    pub p_offset: f32,
    pub n_points: u32,
    pub gravity: [f32; 4],
    pub dt: f32,
    pub kick: f32,
    pub first: u32,
    pub check_tolerance: f32,
    pub summation: u32,
    pub rest_setup: u32,
    pub pad0: u32,
    pub pad1: u32,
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
}

/// Byte offset of `n_points` (written alone before each sampling dispatch).
pub const N_POINTS_OFFSET: u64 = std::mem::offset_of!(Params, n_points) as u64;

/// Indices into the `counters` buffer.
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
