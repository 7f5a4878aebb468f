// Shared by every SPH kernel: the parameters (mirrored by `Params` in params.rs), the
// buffers (one bind group, the same bindings in every kernel), the smoothing kernels and the
// equation of state. Each kernel's file is appended to this text.
//
// float32 done right: a particle's position is its lattice origin plus a small displacement,
// pair distances are (o_a - o_b) + (d_a - d_b); density and energy are stored as deviations
// from rho_ref and e_ref, and pressure is computed in gauge form (PHYSICS.md Eq. 126). The
// naive formulation (naive = 1) keeps absolute positions, density, energy and pressure, to
// show the thesis' single-precision failure.

struct Params {
    n: u32,              // real particles (fluid first, then boundary)
    n_fluid: u32,
    dims: u32,
    image_capacity: u32,
    cells: vec4<u32>,    // cells per axis (x, y, z), w = all cells
    grid_lo: vec4<f32>,  // lower corner of the cell grid
    kernel: u32,         // 0 cubic spline, 1 Gaussian, 2 Wendland C2
    naive: u32,
    n_media: u32,        // media in `media` (the scene's first); more than one: the
                         // volume-weighted pair terms
    n_mirrors: u32,
    h: f32,
    support: f32,
    inv_cell: f32,
    norm: f32,           // kernel normalisation sigma / h^D
    alpha: f32,
    beta: f32,
    xsph: f32,
    state: u32,          // 0: the state at t (rates); 1: the state the leapfrog makes
                         // (which of C.wall the kernels read); 2: as 1 with the velocity
                         // at t + dt/2 (the staggered integrator's second pass)
    p0: f32,             // ambient pressure, shared by every medium
    p_offset: f32,       // added to p' in the momentum equation: 0 (gauge), p0 (absolute)
    n_points: u32,
    check_tolerance: f32, // half a spacing: how far a fluid particle may pass a wall
    gravity: vec4<f32>,
    summation: u32,       // 1: summation density (stage `density`)
    rest_setup: u32,      // 1: stage `density` records the rest sums instead
    n_faces: u32,         // face-force walls in faces_a/faces_b
    face_nodes: u32,      // rows of the flat-wall integrals in face_table
    lj_r0: f32,           // Lennard-Jones range (half a spacing) and strength (c0^2)
    lj_d: f32,
    mk_a: f32,            // Monaghan's strength 0.01 c0^2 / h (range 2h)
    table_scale: f32,     // face_table nodes per metre of wall distance
    piston: vec4<f32>,   // the moving wall: (axis, 1 min face / 2 max face / 0 none, 0, 0)
    tables: vec4<u32>,   // first-principle edges in face_table: (first edge row, first
                         // corner row, edge intervals, corner intervals); 0: none
    face_lo: vec4<f32>,  // faces' rest planes per axis (`face_plane` adds the motion)
    face_hi: vec4<f32>,
    // Mirror faces: (axis, plane rest position, plane displacement less the moving wall's,
    // 0) and (no-slip, corner, 1 on the moving wall, 0). Only the moving wall has a
    // velocity (`wall()`).
    mirror_a: array<vec4<f32>, 6>,
    mirror_b: array<vec4<f32>, 6>,
    // Face-force walls: (axis, inward sign, model: 1 Lennard-Jones, 2 Monaghan,
    // 3 first-principle, 4 first-principle-lattice, 1 / Z of an impedance face or 0) and (plane
    // rest position, plane displacement less the moving wall's, 1 on the moving wall, the
    // first-principle wall's velocity factor: 2 mirrored, else 1).
    faces_a: array<vec4<f32>, 6>,
    faces_b: array<vec4<f32>, 6>,
    // Two rows per medium (see `fn medium`).
    media: array<vec4<f32>, 16>,
    staggered: u32,      // 1: the staggered integrator (stage `staggered` advances rho, e)
    stabilisation: u32,  // 0 none, 1 delta-SPH (Molteni), 2 Riemann (`STAB_*`)
    stab_a: f32,         // delta-SPH: 2 delta h c0; Riemann: the limiter's eta
    stab_b: u32,         // Riemann: 1 when the density term is limited too
    variable_h: u32,     // 1: each particle's h = kappa (m / rho)^(1/D) (`h_of`), pairs at
                         // the mean h (Eq. 92); continuity density only
    kappa: f32,
    h_limit: f32,        // the largest h the cell grid covers (`reach` is its support)
    reach: f32,          // the cell grid's width, and how far from a mirror face images go
    n_sponges: u32,      // damping zones of absorbing faces (stage `sponge`)
    sponge_pad0: u32,
    sponge_pad1: u32,
    sponge_pad2: u32,
    // Per zone: (axis, where it starts along the axis, +1 max face / -1 min face, 1 / depth)
    // and (sigma_max, grading order, 0, 0); see `fn sponge_sigma`.
    sponge_a: array<vec4<f32>, 6>,
    sponge_b: array<vec4<f32>, 6>,
};

@group(0) @binding(0) var<uniform> P: Params;
// Lattice origin (xyz) and mass (w).
@group(0) @binding(1) var<storage, read_write> origin: array<vec4<f32>>;
// Displacement from the origin (xyz) and role (w: 0 fluid; boundary particles have bit 0,
// bit 1 when they move with the piston, bit 2 when they are Adami wall particles; bits 3
// and up hold the particle's medium).
@group(0) @binding(2) var<storage, read_write> disp: array<vec4<f32>>;
// Velocity at t - dt/2 (xyz); w carries the largest viscous mu from `interactions` to
// `time_step`.
@group(0) @binding(3) var<storage, read_write> vel_half: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> vel_now: array<vec4<f32>>;
// (rho_half, e_half, rho_now, e_now), stored as deviations (see above).
@group(0) @binding(5) var<storage, read_write> thermo: array<vec4<f32>>;
// (acceleration xyz, drho/dt) and (XSPH correction xyz, de/dt).
@group(0) @binding(6) var<storage, read_write> rates_a: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> rates_b: array<vec4<f32>>;
// Mirror images: (source particle, bit set of mirror faces).
@group(0) @binding(8) var<storage, read_write> images: array<vec2<u32>>;
// The steps' control block (mirrored by `params::Clock` and `params::counter`): the
// counters the kernels add to, the clock the `control` stage keeps, and one record per
// step of a batch, so that many steps run in one submission and the host reads back once.
struct Control {
    // 0 images, 1 dt bits (atomicMin), 2 health flags, 3 first bad particle, 4 pairs
    // visited, 5 image overflow.
    counters: array<atomic<u32>, COUNTER_COUNT>,
    dt: f32,          // this step's dt and kick (stage `clock`; the leapfrog reads them)
    kick: f32,
    first: u32,       // 1: the next step is the first (kick by dt/2 from the state at t)
    halt: u32,        // 0 run, 1 stopped (until, health, overflow), 2 the CFL dt collapsed
    t_hi: f32,        // time of the state, two floats (hi + lo)
    t_lo: f32,
    until_hi: f32,    // stop once the time reaches this (two floats)
    until_lo: f32,
    dt_prev: f32,
    step: u32,        // steps taken in this batch: the record and probe slot of the next
    device_dt: u32,   // 1: dt from the CFL reduction; 0: dt as the host wrote it
    collapsed: f32,   // the dt that collapsed (halt = 2)
    cfl: f32,
    nominal_dt: f32,
    min_dt: f32,      // a CFL dt at or below this has collapsed
    motion_kind: u32, // the moving wall's motion: 0 none, 1 constant, 2 sine, 3 table
    motion: vec4<f32>, // its constants, anchored at t0 (see `fn wall_at` in control.wgsl)
    t0_hi: f32,       // the time the batch started from (two floats)
    t0_lo: f32,
    motion_sign: f32, // +1 on a min face, -1 on a max face (motion along +axis)
    pad: u32,
    // The moving wall's (displacement, velocity, acceleration along +axis, velocity at the
    // mid-step) in the state at t (0) and the state the leapfrog makes (1).
    wall: array<vec4<f32>, 2>,
    // Per step: (dt bits, pairs, health flags, first bad), (images, overflow, 1, 0).
    history: array<vec4<u32>>,
};
@group(0) @binding(9) var<storage, read_write> C: Control;
@group(0) @binding(10) var<storage, read_write> cell_of: array<u32>;
@group(0) @binding(11) var<storage, read_write> cell_count: array<atomic<u32>>;
@group(0) @binding(12) var<storage, read_write> cell_start: array<u32>;
@group(0) @binding(13) var<storage, read_write> sorted: array<u32>;
@group(0) @binding(14) var<storage, read_write> block_sums: array<u32>;
@group(0) @binding(15) var<storage, read_write> points: array<vec4<f32>>;
@group(0) @binding(16) var<storage, read_write> samples: array<vec4<f32>>;
// Summation density, two rows per real particle: (summed density at t = 0 less rho0 from
// the f64 setup, kernel sum over its rest pairs found at t = 0, their count, 0) for fluid
// particles, and (displacement at t = 0, 0).
@group(0) @binding(17) var<storage, read_write> rest: array<vec4<f32>>;
// The kernel's flat-wall integrals at wall distance i / table_scale: (|grad gamma| over the
// continuum, over the rest lattice, gamma over the continuum, over the rest lattice), in
// rows 0 .. face_nodes; then a moving wall's velocity table, if it has one: (time,
// velocity, displacement, 0) per row (control.wgsl `wall_at`); then, where first-principle
// faces meet, the edge rows from tables.x ((E, E lattice, Q, Q lattice) at (i, j)) and the
// corner rows from tables.y ((F, F lattice, octant, octant lattice) at (i, j, k)).
@group(0) @binding(18) var<storage, read_write> face_table: array<vec4<f32>>;
// Damping zones (stage `sponge`; one row where a scene has none), per real particle: the
// density rate split by axis (each pair's v_ab . grad W by component), from `interactions`,
// and the part of the stored density deviation each axis' divergence made (x, y, z).
@group(0) @binding(19) var<storage, read_write> split_rates: array<vec4<f32>>;
@group(0) @binding(20) var<storage, read_write> split: array<vec4<f32>>;

// A flat invocation index over a 2-D dispatch (past 65 535 workgroups in x).
fn flat_index(wg: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    return (wg.y * nwg.x + wg.x) * WG + lid.x;
}

fn kernel_value(r: f32) -> f32 {
    return kernel_value_at(r, P.h, P.norm);
}

fn kernel_derivative(r: f32) -> f32 {
    return kernel_derivative_at(r, P.h, P.norm);
}

// The kernel's normalisation sigma / h^D for smoothing length h (P.norm is at P.h).
fn norm_at(h: f32) -> f32 {
    let s = P.h / h;
    if (P.dims == 1u) { return P.norm * s; }
    if (P.dims == 2u) { return P.norm * s * s; }
    return P.norm * s * s * s;
}

// The kernel's support for smoothing length h.
fn support_at(h: f32) -> f32 {
    return P.support * (h / P.h);
}

// A particle's smoothing length: P.h, or with a variable h kappa (m / rho)^(1/D) (Eq. 92),
// rho its absolute density.
fn h_of(mass: f32, rho: f32) -> f32 {
    if (P.variable_h == 0u) { return P.h; }
    let v = mass / rho;
    if (P.dims == 1u) { return P.kappa * v; }
    if (P.dims == 2u) { return P.kappa * sqrt(v); }
    return P.kappa * pow(v, 1.0 / 3.0);
}

// W(r) and W'(r) for smoothing length h, whose normalisation sigma / h^D is `norm`.
fn kernel_value_at(r: f32, h: f32, norm: f32) -> f32 {
    let q = r / h;
    if (P.kernel == 0u) {
        if (q < 1.0) { return norm * (1.0 - 1.5 * q * q + 0.75 * q * q * q); }
        if (q < 2.0) { let t = 2.0 - q; return norm * 0.25 * t * t * t; }
        return 0.0;
    }
    if (P.kernel == 1u) {
        if (q < 3.0) { return norm * (exp(-q * q) - 1.2340980408667955e-4); }
        return 0.0;
    }
    if (q < 2.0) {
        let t = 1.0 - 0.5 * q;
        if (P.dims == 1u) { return norm * t * t * t * (1.5 * q + 1.0); }
        return norm * t * t * t * t * (2.0 * q + 1.0);
    }
    return 0.0;
}

fn kernel_derivative_at(r: f32, h: f32, norm: f32) -> f32 {
    let q = r / h;
    let s = norm / h;
    if (P.kernel == 0u) {
        if (q < 1.0) { return s * (-3.0 * q + 2.25 * q * q); }
        if (q < 2.0) { let t = 2.0 - q; return s * (-0.75 * t * t); }
        return 0.0;
    }
    if (P.kernel == 1u) {
        if (q < 3.0) { return s * (-2.0 * q * exp(-q * q)); }
        return 0.0;
    }
    if (q < 2.0) {
        let t = 1.0 - 0.5 * q;
        if (P.dims == 1u) { return s * (-3.0 * q * t * t); }
        return s * (-5.0 * q * t * t * t);
    }
    return 0.0;
}

// (1 + x)^g - 1 without cancellation for small x.
fn pow1p_m1(x: f32, g: f32) -> f32 {
    if (abs(x) < 1e-3) {
        return x * g * (1.0 + x * (g - 1.0) * 0.5 * (1.0 + x * (g - 2.0) / 3.0));
    }
    return pow(1.0 + x, g) - 1.0;
}

// A medium's constants: stored density and energy are deviations from rho_ref and e_ref
// (rho0 and e0; 0 in the naive formulation). rho_shift = rho_ref less the scene medium's.
struct Medium {
    rho0: f32,
    e0: f32,
    gamma: f32,
    tait_b: f32,
    rho_ref: f32,
    e_ref: f32,
    liquid: bool,
    rho_shift: f32,
};

fn medium(k: u32) -> Medium {
    let a = P.media[2u * k];
    let b = P.media[2u * k + 1u];
    return Medium(a.x, a.y, a.z, a.w, b.x, b.y, b.z > 0.5, b.w);
}

fn role_of(i: u32) -> u32 {
    return u32(disp[i].w) & ((1u << ROLE_MEDIUM_SHIFT) - 1u);
}

fn medium_of(i: u32) -> u32 {
    return u32(disp[i].w) >> ROLE_MEDIUM_SHIFT;
}

// Gauge pressure p - p0 from stored density and energy. Every medium is at the ambient p0
// at rest ((gamma - 1) rho0 e0 = p0 for a gas).
fn gauge_pressure(m: Medium, rho_s: f32, e_s: f32) -> f32 {
    if (P.naive == 1u) {
        if (m.liquid) {
            return m.tait_b * (pow(rho_s / m.rho0, m.gamma) - 1.0);
        }
        return (m.gamma - 1.0) * rho_s * e_s - P.p0;
    }
    if (m.liquid) {
        return m.tait_b * pow1p_m1(rho_s / m.rho0, m.gamma);
    }
    // (gamma - 1)(rho e - rho0 e0) with rho = rho0 + rho', e = e0 + e'.
    return (m.gamma - 1.0) * (m.rho0 * e_s + rho_s * m.e0 + rho_s * e_s);
}

fn sound_speed(m: Medium, rho: f32, p_abs: f32) -> f32 {
    if (m.liquid) {
        return sqrt(m.gamma * (p_abs - P.p0 + m.tait_b) / rho);
    }
    return sqrt(m.gamma * max(p_abs, 0.0) / rho);
}

// The moving wall in the state the kernel reads (`Control::wall`).
fn wall() -> vec4<f32> {
    return C.wall[min(P.state, 1u)];
}

// Whether the face on `axis`, its min side (else its max), is the moving wall.
fn moves(axis: u32, min_side: bool) -> bool {
    let side = u32(P.piston.y);
    return side != 0u && u32(P.piston.x) == axis && (side == 1u) == min_side;
}

// A vector along the moving wall's axis.
fn along_piston(x: f32) -> vec3<f32> {
    var v = vec3<f32>(0.0);
    if (P.piston.y > 0.5) { v[u32(P.piston.x)] = x; }
    return v;
}

// The plane of the face on `axis` (min side, else max) and its velocity along +axis.
fn face_plane(axis: u32, min_side: bool) -> vec2<f32> {
    var pv = vec2<f32>(P.face_hi[axis], 0.0);
    if (min_side) { pv.x = P.face_lo[axis]; }
    if (moves(axis, min_side)) { pv += wall().xy; }
    return pv;
}

// Mirror plane k's position now, as (rest, displacement).
fn plane(k: u32) -> vec2<f32> {
    var pl = P.mirror_a[k].yz;
    if (P.mirror_b[k].z > 0.5) { pl.y += wall().x; }
    return pl;
}

// Mirror plane k's velocity along its axis.
fn plane_velocity(k: u32) -> f32 {
    return select(0.0, wall().y, P.mirror_b[k].z > 0.5);
}

fn axis_of(k: u32) -> u32 {
    return u32(P.mirror_a[k].x);
}

// Face-force wall k: (axis, inward sign, model, velocity along +axis). A particle's
// (origin o, displacement d) signed distance from its plane, positive inside, in two
// parts: the lattice site's (o - rest) and the motion's (d - shift); their sum is the
// distance.
fn face_offsets(k: u32, o: vec3<f32>, d: vec3<f32>) -> vec2<f32> {
    let f = P.faces_a[k];
    var b = P.faces_b[k];
    if (b.z > 0.5) { b.y += wall().x; }
    let axis = u32(f.x);
    return f.y * vec2<f32>(o[axis] - b.x, d[axis] - b.y);
}

// Face-force wall k's model (`FACE_*`).
fn face_model(k: u32) -> u32 {
    return u32(P.faces_a[k].z);
}

// Whether face-force wall k is a first-principle-lattice wall.
fn is_lattice_face(k: u32) -> bool {
    return face_model(k) == FACE_FIRST_PRINCIPLE_LATTICE;
}

// Face-force wall k's velocity along +axis.
fn face_velocity(k: u32) -> f32 {
    return select(0.0, wall().y, P.faces_b[k].z > 0.5);
}

// Column c of face_table linearly interpolated at wall distance dist (clamped to [0, R]).
fn face_lookup(dist: f32, c: u32) -> f32 {
    let nodes = P.face_nodes - 1u;
    let x = min(max(dist, 0.0) * P.table_scale, f32(nodes));
    let i = min(u32(x), nodes - 1u);
    let w = x - f32(i);
    return face_table[i][c] * (1.0 - w) + face_table[i + 1u][c] * w;
}

// Where first-principle faces meet (EdgeIntegrals): column c (0 continuum, 1 lattice) of the
// edge table E(u, v), bilinear in the two face distances (clamped to [0, R]).
fn edge_lookup(u: f32, v: f32, c: u32) -> f32 {
    let n = P.tables.z;
    let scale = f32(n) / P.support;
    let x = clamp(u * scale, 0.0, f32(n));
    let y = clamp(v * scale, 0.0, f32(n));
    let i = min(u32(x), n - 1u);
    let j = min(u32(y), n - 1u);
    let a = x - f32(i);
    let b = y - f32(j);
    let row = P.tables.x + i * (n + 1u) + j;
    let lo = face_table[row][c] * (1.0 - b) + face_table[row + 1u][c] * b;
    let hi = face_table[row + n + 1u][c] * (1.0 - b) + face_table[row + n + 2u][c] * b;
    return lo * (1.0 - a) + hi * a;
}

// The corner table F(u, v, w) (3-D), trilinear.
fn corner_lookup(u: f32, v: f32, w: f32, c: u32) -> f32 {
    let n = P.tables.w;
    let m = n + 1u;
    let scale = f32(n) / P.support;
    let x = clamp(vec3<f32>(u, v, w) * scale, vec3<f32>(0.0), vec3<f32>(f32(n)));
    let i = min(vec3<u32>(x), vec3<u32>(n - 1u));
    let f = x - vec3<f32>(i);
    var out = 0.0;
    for (var di = 0u; di < 2u; di++) {
        for (var dj = 0u; dj < 2u; dj++) {
            for (var dk = 0u; dk < 2u; dk++) {
                let row = P.tables.y + ((i.x + di) * m + i.y + dj) * m + i.z + dk;
                let wx = select(1.0 - f.x, f.x, di == 1u);
                let wy = select(1.0 - f.y, f.y, dj == 1u);
                let wz = select(1.0 - f.z, f.z, dk == 1u);
                out += face_table[row][c] * wx * wy * wz;
            }
        }
    }
    return out;
}

// One item of the interaction set (a real particle or a mirror image), in split form.
struct Item {
    origin: vec3<f32>,
    disp: vec3<f32>,
    vel: vec3<f32>,
    rho_s: f32,
    e_s: f32,
    mass: f32,
    medium: u32,
    real: u32, // index of the real particle it is (or images)
    image: bool,
};

// A real particle's velocity as the kernels see it: predicted at the state's time, or at
// t + dt/2 in the staggered integrator's second pass (state 2).
fn velocity(i: u32) -> vec3<f32> {
    if (P.state == STATE_HALF) { return vel_half[i].xyz; }
    return vel_now[i].xyz;
}

fn item(i: u32) -> Item {
    var it: Item;
    if (i < P.n) {
        it.origin = origin[i].xyz;
        it.disp = disp[i].xyz;
        it.vel = velocity(i);
        let t = thermo[i];
        it.rho_s = t.z;
        it.e_s = t.w;
        it.mass = origin[i].w;
        it.medium = medium_of(i);
        it.real = i;
        it.image = false;
        return it;
    }
    let img = images[i - P.n];
    let src = img.x;
    it.origin = origin[src].xyz;
    it.disp = disp[src].xyz;
    it.vel = velocity(src);
    for (var k = 0u; k < P.n_mirrors; k++) {
        if ((img.y & (1u << k)) == 0u) { continue; }
        let d = axis_of(k);
        let pl = plane(k);
        it.origin[d] = 2.0 * pl.x - it.origin[d];
        it.disp[d] = 2.0 * pl.y - it.disp[d];
        let vw = plane_velocity(k);
        if (P.mirror_b[k].x > 0.5) {
            var wall = vec3<f32>(0.0);
            wall[d] = vw;
            it.vel = 2.0 * wall - it.vel;
        } else {
            it.vel[d] = 2.0 * vw - it.vel[d];
        }
    }
    let t = thermo[src];
    it.rho_s = t.z;
    it.e_s = t.w;
    it.mass = origin[src].w;
    it.medium = medium_of(src);
    it.real = src;
    it.image = true;
    return it;
}

fn absolute(o: vec3<f32>, d: vec3<f32>) -> vec3<f32> {
    return o + d;
}

// The grid cell of an absolute position (clamped into the grid).
fn cell_coords(x: vec3<f32>) -> vec3<i32> {
    var c = vec3<i32>(0);
    for (var d = 0u; d < P.dims; d++) {
        let k = i32(floor((x[d] - P.grid_lo[d]) * P.inv_cell));
        c[d] = clamp(k, 0, i32(P.cells[d]) - 1);
    }
    return c;
}

fn cell_index(c: vec3<i32>) -> u32 {
    return (u32(c.z) * P.cells.y + u32(c.y)) * P.cells.x + u32(c.x);
}

// The 3^D cells around a position (clipped to the grid): every neighbour within the
// support lies in them, the cells being a support wide (`P.reach`).
struct Block {
    lo: vec3<i32>,
    hi: vec3<i32>,
};

fn cell_block(x: vec3<f32>) -> Block {
    let c = cell_coords(x);
    var b = Block(vec3<i32>(0), vec3<i32>(0));
    for (var d = 0u; d < P.dims; d++) {
        b.lo[d] = max(c[d] - 1, 0);
        b.hi[d] = min(c[d] + 1, i32(P.cells[d]) - 1);
    }
    return b;
}

// The one neighbour loop: every item (particle or image) in the cells of `cell_block(x)`,
// cell by cell (x fastest, then y, then z) and in each cell in sorted order, the order the
// sums of every kernel take them in:
//     var near = neighbours(x);
//     loop {
//         let b = next_neighbour(&near);
//         if (b == NO_NEIGHBOUR) { break; }
//         ...
//     }
const NO_NEIGHBOUR: u32 = 0xffffffffu;

struct Neighbours {
    block: Block,
    cell: vec3<i32>,  // the cell being read
    s: u32,           // its next slot in `sorted`, and its end
    end: u32,
};

fn neighbours(x: vec3<f32>) -> Neighbours {
    let block = cell_block(x);
    let first = cell_index(block.lo);
    return Neighbours(block, block.lo, cell_start[first], cell_start[first + 1u]);
}

fn next_neighbour(it: ptr<function, Neighbours>) -> u32 {
    loop {
        if ((*it).s < (*it).end) {
            let b = sorted[(*it).s];
            (*it).s += 1u;
            return b;
        }
        (*it).cell.x += 1;
        if ((*it).cell.x > (*it).block.hi.x) {
            (*it).cell.x = (*it).block.lo.x;
            (*it).cell.y += 1;
            if ((*it).cell.y > (*it).block.hi.y) {
                (*it).cell.y = (*it).block.lo.y;
                (*it).cell.z += 1;
                if ((*it).cell.z > (*it).block.hi.z) {
                    break;
                }
            }
        }
        let c = cell_index((*it).cell);
        (*it).s = cell_start[c];
        (*it).end = cell_start[c + 1u];
    }
    return NO_NEIGHBOUR;
}
