//! Linear acoustics by finite differences (Yee's staggered grid), the reference for SPH where
//! sound is small and walls are fixed.
//!
//! ∂p′/∂t = −ρ0 c0² ∇·u,  ∂u/∂t = −∇p′ / ρ0, with pressure at cell centres and each velocity
//! component on the faces normal to it; leapfrog in time: after k steps the state holds p′ at
//! t = k Δt and u at t = (k + ½) Δt. Both are second order in Δx and Δt. It is stable up to
//! the Courant number c0 Δt / Δx = 1/√d, and its phase speed in a direction along an axis
//! follows sin(ω Δt / 2) = C sin(k Δx / 2) (`numerical_phase_speed`).
//!
//! Walls are rigid (u·n = 0) unless the scene says otherwise; a piston face imposes
//! u·n = v(t) without moving (the linearised piston). An impedance face imposes p = Z u·n
//! (Botteldooren 1995: the face's velocity sees the pressure of its cell half a cell away and
//! the wall's p_b = Z (u^{n+½} + u^{n−½})/2, which is stable for every Z ≥ 0). An absorbing
//! face adds a perfectly matched layer outside the domain (Berenger's split field, in the
//! exponential form k-Wave uses): in the layer along axis a, ∂u_a/∂t + σ_a u_a = −∂_a p′/ρ0
//! and p′ = Σ_a p′_a with ∂p′_a/∂t + σ_a p′_a = −ρ0 c0² ∂_a u_a, stepped as
//! u ← e (e u − Δt ∂p′/ρ0), e = exp(−σ Δt/2). Only the layers' cells carry the split parts;
//! the domain's cells update p′ whole, as without a layer. Each step is two memory-bound
//! passes over the grid, rows split across rayon.

use super::motion::{Motion, face_velocity};
use super::probe::to3;
use super::{
    Divergence, FieldFrame, Health, LineFrame, ProbeFrame, ProbeValue, SimError, SimInfo,
    Simulation, StepStats,
};
use crate::scene::{ExcitationSpec, Face, FdtdFace, Scene};
use rayon::prelude::*;

/// Largest number of cells a `/field` snapshot holds; bigger grids are thinned evenly.
pub const MAX_SNAPSHOT_CELLS: usize = 1 << 18;
/// Bytes of solver state per cell (pressure and, per axis, about one face velocity; f64).
pub fn bytes_per_cell(dims: usize) -> usize {
    8 * (1 + dims)
}
/// Throughput `sphonic check` assumes on one core, cell-updates/s.
pub const ESTIMATED_CELL_UPDATES_PER_SECOND: f64 = 1.0e8;
/// Rows of the grid one rayon task takes (too few cells per task and scheduling dominates).
const MIN_ROWS_PER_TASK: usize = 16;

/// Phase speed of a plane wave of wavenumber k along a grid axis: ω/k with
/// sin(ω Δt / 2) = C sin(k Δx / 2), C = c Δt / Δx (the scheme's dispersion relation).
pub fn numerical_phase_speed(c: f64, dx: f64, dt: f64, k: f64) -> f64 {
    let courant = c * dt / dx;
    let omega = 2.0 / dt * (courant * (0.5 * k * dx).sin()).asin();
    omega / k
}

/// How a face of the grid sets its normal velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Wall {
    /// Rigid, or the piston's velocity (also the outer end of an absorbing layer).
    Velocity,
    /// p = Z u·n, Z in Pa·s/m.
    Impedance(f64),
}

/// The FDTD solver.
pub struct Fdtd {
    dims: usize,
    /// Cells per axis of the whole grid, the layers' included (1 past `dims`).
    n: [usize; 3],
    /// Cells of the absorbing layers per axis at the min and max end (0 where none).
    layers: [[usize; 2]; 3],
    /// Each face of the grid per axis, min then max.
    walls: [[Wall; 2]; 3],
    /// The layers' velocity factors per axis, indexed by face along that axis:
    /// exp(−σ Δt/2) for a full step, and for the half step that starts the leapfrog (empty
    /// where the axis has no layer).
    decay_u: [Vec<f64>; 3],
    decay_u_start: [Vec<f64>; 3],
    /// The layers' pressure factors exp(−σ Δt/2) per axis, indexed by cell along it.
    decay_p: [Vec<f64>; 3],
    /// Split pressure p′_a of the layer cells, per row of the grid (rows along x, y fastest):
    /// `dims` values per cell of `split_columns(row)` (empty where the row has none).
    split: Vec<Vec<f64>>,
    /// u^{n−½} on each impedance face per axis, min then max (one value per face cell).
    u_before: [[Vec<f64>; 2]; 3],
    dx: f64,
    dt: f64,
    density: f64,
    sound_speed: f64,
    ambient: f64,
    origin: [f64; 3],
    /// p′ at cell centres, x fastest.
    p: Vec<f64>,
    /// Face velocities per axis: axis a has n[a] + 1 faces along a (empty past `dims`).
    u: [Vec<f64>; 3],
    piston: Option<(Face, Motion)>,
    probes: Vec<[f64; 3]>,
    time: f64,
    steps: u64,
    /// |p′| beyond which the run is called diverged.
    limit: f64,
    courant: f64,
}

impl Fdtd {
    /// Builds the solver for a validated `method = "fdtd"` scene.
    pub fn new(scene: &Scene) -> Fdtd {
        let params = scene.fdtd.as_ref().expect("validated FDTD scene");
        let spec = scene.file.fdtd.as_ref().expect("validated FDTD scene");
        let dims = params.dims;
        let n = params.grid();
        let layers = params.layer_cells();
        let mut origin = to3(&spec.domain.min.coords());
        for (a, o) in origin.iter_mut().enumerate().take(dims) {
            *o -= layers[a][0] as f64 * params.spacing;
        }
        let medium = scene.medium;
        let walls = std::array::from_fn(|a| {
            [true, false].map(|min| match params.faces[Face::of(a, min) as usize] {
                FdtdFace::Impedance { impedance } if a < dims => Wall::Impedance(impedance),
                _ => Wall::Velocity,
            })
        });
        let sigma = |a: usize, staggered: bool| -> Vec<f64> {
            if layers[a] == [0, 0] || a >= dims {
                return Vec::new();
            }
            let count = if staggered { n[a] + 1 } else { n[a] };
            let shift = if staggered { 0.0 } else { 0.5 };
            (0..count)
                .map(|i| {
                    let x = i as f64 + shift;
                    let mut s = 0.0;
                    for (side, min) in [(0, true), (1, false)] {
                        if let FdtdFace::Layer {
                            cells,
                            order,
                            sigma_max,
                        } = params.faces[Face::of(a, min) as usize]
                        {
                            let depth = if min {
                                layers[a][side] as f64 - x
                            } else {
                                x - (n[a] - layers[a][side]) as f64
                            };
                            if depth > 0.0 {
                                s += sigma_max * (depth / cells as f64).powf(order);
                            }
                        }
                    }
                    s
                })
                .collect()
        };
        let decay = |sig: &[f64], tau: f64| -> Vec<f64> {
            sig.iter().map(|s| (-0.5 * s * tau).exp()).collect()
        };
        let sigma_u: [Vec<f64>; 3] = std::array::from_fn(|a| sigma(a, true));
        let sigma_p: [Vec<f64>; 3] = std::array::from_fn(|a| sigma(a, false));
        let rows = n[1] * n[2];
        let mut solver = Fdtd {
            dims,
            n,
            layers,
            walls,
            decay_u: std::array::from_fn(|a| decay(&sigma_u[a], params.dt)),
            decay_u_start: std::array::from_fn(|a| decay(&sigma_u[a], 0.5 * params.dt)),
            decay_p: std::array::from_fn(|a| decay(&sigma_p[a], params.dt)),
            split: Vec::new(),
            u_before: std::array::from_fn(|a| {
                [0, 1].map(|side| match walls[a][side] {
                    Wall::Impedance(_) => vec![0.0; boundary_cells(n, a)],
                    Wall::Velocity => Vec::new(),
                })
            }),
            dx: params.spacing,
            dt: params.dt,
            density: medium.density,
            sound_speed: medium.sound_speed,
            ambient: medium.pressure,
            origin,
            p: vec![0.0; n[0] * n[1] * n[2]],
            u: std::array::from_fn(|a| {
                if a < dims {
                    vec![0.0; face_dims(n, a).iter().product()]
                } else {
                    Vec::new()
                }
            }),
            piston: spec
                .piston
                .as_ref()
                .map(|p| (p.face, Motion::new(&p.motion))),
            probes: scene
                .file
                .probes
                .iter()
                .map(|p| to3(&p.at.coords()))
                .collect(),
            time: 0.0,
            steps: 0,
            limit: 1e3 * medium.pressure,
            courant: params.courant,
        };
        for e in &scene.file.excitation {
            solver.excite(e);
        }
        // The layers' cells start with p′ shared equally among its split parts.
        solver.split = (0..rows)
            .map(|r| {
                let cols = solver.split_columns(r);
                let row = &solver.p[r * n[0]..][..n[0]];
                let mut parts = Vec::new();
                for i in cols {
                    parts.extend(std::iter::repeat_n(row[i] / dims as f64, dims));
                }
                parts
            })
            .collect();
        // Leapfrog start: u at t = Δt/2 from u(0) and p′(0), second order.
        solver.kick(0.5 * solver.dt, 0.5 * solver.dt);
        solver
    }

    /// The cells of grid row `r` (x fastest; r = k n1 + j) inside an absorbing layer: all of
    /// them where j or k lies in a layer of y or z, else those in the layers of x.
    fn split_columns(&self, r: usize) -> impl Iterator<Item = usize> + use<> {
        split_columns(self.n, self.layers, r)
    }

    /// Adds an initial field: pressure at cell centres, velocity at face centres.
    fn excite(&mut self, e: &ExcitationSpec) {
        match e {
            ExcitationSpec::PressurePulse {
                center,
                amplitude,
                width,
            } => {
                let c = to3(&center.coords());
                let (a, w2) = (*amplitude, width * width);
                let n = self.n;
                for k in 0..n[2] {
                    for j in 0..n[1] {
                        for i in 0..n[0] {
                            let x = self.cell_center([i, j, k]);
                            let r2 = self.dist2(x, c);
                            self.p[(k * n[1] + j) * n[0] + i] += a * (-r2 / w2).exp();
                        }
                    }
                }
            }
            ExcitationSpec::RadialPulse {
                center,
                amplitude,
                width,
            } => {
                let c = to3(&center.coords());
                let (amp, w) = (*amplitude, *width);
                for a in 0..self.dims {
                    let m = face_dims(self.n, a);
                    for k in 0..m[2] {
                        for j in 0..m[1] {
                            for i in 0..m[0] {
                                let mut x = self.cell_center([i, j, k]);
                                x[a] -= 0.5 * self.dx;
                                let r2 = self.dist2(x, c);
                                self.u[a][(k * m[1] + j) * m[0] + i] +=
                                    amp * (x[a] - c[a]) / w * (-r2 / (w * w)).exp();
                            }
                        }
                    }
                }
            }
            ExcitationSpec::PlanePulse {
                center,
                direction,
                amplitude,
                width,
            } => {
                let c = to3(&center.coords());
                // Validation refused a direction with no unit vector.
                let unit = crate::math::unit_vector(direction).unwrap_or_default();
                let dir: [f64; 3] = std::array::from_fn(|d| unit.get(d).copied().unwrap_or(0.0));
                let (a, w) = (*amplitude, *width);
                let along =
                    |x: [f64; 3]| (0..self.dims).map(|d| (x[d] - c[d]) * dir[d]).sum::<f64>();
                let n = self.n;
                for k in 0..n[2] {
                    for j in 0..n[1] {
                        for i in 0..n[0] {
                            let x = self.cell_center([i, j, k]);
                            self.p[(k * n[1] + j) * n[0] + i] +=
                                a * (-(along(x) / w).powi(2)).exp();
                        }
                    }
                }
                // The velocity of the same wave at the faces (at t = 0; the start's half
                // kick brings it to Δt/2).
                let impedance = self.density * self.sound_speed;
                for ax in 0..self.dims {
                    let m = face_dims(self.n, ax);
                    for k in 0..m[2] {
                        for j in 0..m[1] {
                            for i in 0..m[0] {
                                let mut x = self.cell_center([i, j, k]);
                                x[ax] -= 0.5 * self.dx;
                                let p = a * (-(along(x) / w).powi(2)).exp();
                                self.u[ax][(k * m[1] + j) * m[0] + i] += p * dir[ax] / impedance;
                            }
                        }
                    }
                }
            }
            // Validation admits only the three pulses.
            _ => {}
        }
    }

    fn cell_center(&self, idx: [usize; 3]) -> [f64; 3] {
        std::array::from_fn(|d| {
            if d < self.dims {
                self.origin[d] + (idx[d] as f64 + 0.5) * self.dx
            } else {
                0.0
            }
        })
    }

    fn dist2(&self, x: [f64; 3], c: [f64; 3]) -> f64 {
        (0..self.dims).map(|d| (x[d] - c[d]).powi(2)).sum()
    }

    /// Velocity along +axis of the wall at the min or max face of `axis` at time t.
    fn wall_velocity(&self, axis: usize, min: bool, t: f64) -> f64 {
        face_velocity(self.piston.as_ref(), Face::of(axis, min), t)
    }

    /// u ← u − τ ∇p′ / ρ0 on interior faces (u ← e (e u − τ ∇p′ / ρ0) in a layer); velocity
    /// walls take their velocity at `t_wall`, impedance walls their update from p′.
    fn kick(&mut self, tau: f64, t_wall: f64) {
        let n = self.n;
        let f = tau / (self.density * self.dx);
        let p = &self.p;
        let rows_min = MIN_ROWS_PER_TASK;
        let start = tau < self.dt;
        let walls: [[Option<f64>; 2]; 3] = std::array::from_fn(|a| {
            [0, 1].map(|side| match self.walls[a][side] {
                Wall::Velocity => Some(self.wall_velocity(a, side == 0, t_wall)),
                Wall::Impedance(_) => None,
            })
        });
        let wall = |a: usize, side: usize| walls[a][side];
        let decay = if start {
            &self.decay_u_start
        } else {
            &self.decay_u
        };
        // x faces: rows of n0 + 1 along x.
        if self.dims >= 1 {
            let (lo, hi) = (wall(0, 0), wall(0, 1));
            let e = &decay[0];
            let lx = self.layers[0];
            self.u[0]
                .par_chunks_mut(n[0] + 1)
                .with_min_len(rows_min)
                .enumerate()
                .for_each(|(r, ux)| {
                    let pr = &p[r * n[0]..(r + 1) * n[0]];
                    // Faces inside a layer (σ > 0) decay; the domain's between them do not.
                    let (a, b) = (lx[0].max(1), n[0] - lx[1]);
                    for i in 1..a {
                        ux[i] = e[i] * (e[i] * ux[i] - f * (pr[i] - pr[i - 1]));
                    }
                    for i in a..=b.min(n[0] - 1) {
                        ux[i] -= f * (pr[i] - pr[i - 1]);
                    }
                    for i in b + 1..n[0] {
                        ux[i] = e[i] * (e[i] * ux[i] - f * (pr[i] - pr[i - 1]));
                    }
                    if let Some(v) = lo {
                        ux[0] = v;
                    }
                    if let Some(v) = hi {
                        ux[n[0]] = v;
                    }
                });
        }
        // y faces: rows of n0 along x, n1 + 1 of them per z slab.
        if self.dims >= 2 {
            let (lo, hi) = (wall(1, 0), wall(1, 1));
            let e = &decay[1];
            self.u[1]
                .par_chunks_mut(n[0])
                .with_min_len(rows_min)
                .enumerate()
                .for_each(|(r, uy)| {
                    let (k, j) = (r / (n[1] + 1), r % (n[1] + 1));
                    if j == 0 || j == n[1] {
                        if let Some(v) = if j == 0 { lo } else { hi } {
                            uy.fill(v);
                        }
                        return;
                    }
                    let a = &p[(k * n[1] + j) * n[0]..][..n[0]];
                    let b = &p[(k * n[1] + j - 1) * n[0]..][..n[0]];
                    kick_row(uy, a, b, f, e.get(j).copied());
                });
        }
        // z faces: rows of n0, n1 per slab, n2 + 1 slabs.
        if self.dims >= 3 {
            let (lo, hi) = (wall(2, 0), wall(2, 1));
            let e = &decay[2];
            let slab = n[0] * n[1];
            self.u[2]
                .par_chunks_mut(n[0])
                .with_min_len(rows_min)
                .enumerate()
                .for_each(|(r, uz)| {
                    let (k, j) = (r / n[1], r % n[1]);
                    if k == 0 || k == n[2] {
                        if let Some(v) = if k == 0 { lo } else { hi } {
                            uz.fill(v);
                        }
                        return;
                    }
                    let a = &p[k * slab + j * n[0]..][..n[0]];
                    let b = &p[(k - 1) * slab + j * n[0]..][..n[0]];
                    kick_row(uz, a, b, f, e.get(k).copied());
                });
        }
        self.kick_impedance_walls(tau);
    }

    /// The impedance faces' velocities over τ: with ζ = Z τ / (ρ0 Δx) and the cell's p′ half a
    /// cell inside, u⁺ (1 + ζ) = u⁻ (1 − ζ) ± 2 τ p′ / (ρ0 Δx) (+ on a max face, where u·n = u).
    fn kick_impedance_walls(&mut self, tau: f64) {
        let n = self.n;
        for a in 0..self.dims {
            for side in 0..2 {
                let Wall::Impedance(z) = self.walls[a][side] else {
                    continue;
                };
                let zeta = z * tau / (self.density * self.dx);
                let g = 2.0 * tau / (self.density * self.dx);
                let sign = if side == 0 { -1.0 } else { 1.0 };
                let m = face_dims(n, a);
                let (o1, o2) = other_axes(a);
                let mut slot = 0;
                for i2 in 0..n[o2] {
                    for i1 in 0..n[o1] {
                        let mut idx = [0usize; 3];
                        idx[o1] = i1;
                        idx[o2] = i2;
                        idx[a] = if side == 0 { 0 } else { n[a] - 1 };
                        let p_in = self.p_at(idx);
                        idx[a] = if side == 0 { 0 } else { n[a] };
                        let at = (idx[2] * m[1] + idx[1]) * m[0] + idx[0];
                        let old = self.u[a][at];
                        self.u_before[a][side][slot] = old;
                        self.u[a][at] = ((1.0 - zeta) * old + sign * g * p_in) / (1.0 + zeta);
                        slot += 1;
                    }
                }
            }
        }
    }

    /// p′ ← p′ − τ ρ0 c0² ∇·u (split in the layers' cells); returns the largest |p′| after.
    fn compress(&mut self, tau: f64) -> f64 {
        let n = self.n;
        let dims = self.dims;
        let layers = self.layers;
        let f = tau * self.density * self.sound_speed * self.sound_speed / self.dx;
        let [ux, uy, uz] = &self.u;
        let decay = &self.decay_p;
        self.p
            .par_chunks_mut(n[0])
            .zip(self.split.par_iter_mut())
            .with_min_len(MIN_ROWS_PER_TASK)
            .enumerate()
            .map(|(r, (pr, parts))| {
                let (k, j) = (r / n[1], r % n[1]);
                let slab = n[0] * n[1];
                let x = &ux[r * (n[0] + 1)..][..n[0] + 1];
                let y = (dims >= 2).then(|| {
                    (
                        &uy[(k * (n[1] + 1) + j) * n[0]..][..n[0]],
                        &uy[(k * (n[1] + 1) + j + 1) * n[0]..][..n[0]],
                    )
                });
                let z = (dims >= 3).then(|| {
                    (
                        &uz[k * slab + j * n[0]..][..n[0]],
                        &uz[(k + 1) * slab + j * n[0]..][..n[0]],
                    )
                });
                for i in 0..n[0] {
                    pr[i] -= f * (x[i + 1] - x[i]);
                }
                if let Some((lo, hi)) = y {
                    for i in 0..n[0] {
                        pr[i] -= f * (hi[i] - lo[i]);
                    }
                }
                if let Some((lo, hi)) = z {
                    for i in 0..n[0] {
                        pr[i] -= f * (hi[i] - lo[i]);
                    }
                }
                if !parts.is_empty() {
                    // The layers' cells: each split part decays with its own axis' σ, and p′
                    // is their sum.
                    let cols = split_columns(n, layers, r);
                    for (c, i) in cols.enumerate() {
                        let part = &mut parts[c * dims..][..dims];
                        let mut div = [x[i + 1] - x[i], 0.0, 0.0];
                        if let Some((lo, hi)) = y {
                            div[1] = hi[i] - lo[i];
                        }
                        if let Some((lo, hi)) = z {
                            div[2] = hi[i] - lo[i];
                        }
                        let at = [i, j, k];
                        let mut sum = 0.0;
                        for a in 0..dims {
                            let e = decay[a].get(at[a]).copied().unwrap_or(1.0);
                            part[a] = e * (e * part[a] - f * div[a]);
                            sum += part[a];
                        }
                        pr[i] = sum;
                    }
                }
                // NaN compares false: fold it in as infinity so it is never missed.
                pr.iter().fold(0.0f64, |m, v| {
                    let a = v.abs();
                    if a.is_nan() { f64::INFINITY } else { m.max(a) }
                })
            })
            .reduce(|| 0.0, f64::max)
    }

    /// Where |p′| is largest (or first not finite), as words.
    fn worst_cell(&self) -> String {
        let mut best = (0usize, -1.0f64);
        for (i, v) in self.p.iter().enumerate() {
            let a = if v.is_finite() {
                v.abs()
            } else {
                f64::INFINITY
            };
            if a > best.1 {
                best = (i, a);
                if a.is_infinite() {
                    break;
                }
            }
        }
        let n = self.n;
        let idx = [
            best.0 % n[0],
            (best.0 / n[0]) % n[1],
            best.0 / (n[0] * n[1]),
        ];
        let x = self.cell_center(idx);
        format!(
            "cell {:?} at {:?} m",
            &idx[..self.dims],
            x[..self.dims]
                .iter()
                .map(|v| (v * 1e6).round() / 1e6)
                .collect::<Vec<_>>()
        )
    }

    /// Velocity component `a` at face `idx` at the current time k Δt (u is held at
    /// (k + ½) Δt): u(k Δt) = u((k + ½) Δt) + (Δt/2) ∇p′ / ρ0.
    fn face_velocity_now(&self, a: usize, idx: [usize; 3]) -> f64 {
        let m = face_dims(self.n, a);
        let i = idx[a];
        if i == 0 || i == self.n[a] {
            let side = usize::from(i != 0);
            return match self.walls[a][side] {
                Wall::Velocity => self.wall_velocity(a, i == 0, self.time),
                // The trapezoid the wall's update is built on: u^n = (u^{n+½} + u^{n−½})/2.
                Wall::Impedance(_) => {
                    let (o1, o2) = other_axes(a);
                    let slot = idx[o2] * self.n[o1] + idx[o1];
                    let now = self.u[a][(idx[2] * m[1] + idx[1]) * m[0] + idx[0]];
                    0.5 * (now + self.u_before[a][side][slot])
                }
            };
        }
        let u = self.u[a][(idx[2] * m[1] + idx[1]) * m[0] + idx[0]];
        let mut below = idx;
        below[a] -= 1;
        let grad = (self.p_at(idx) - self.p_at(below)) / self.dx;
        u + 0.5 * self.dt * grad / self.density
    }

    fn p_at(&self, idx: [usize; 3]) -> f64 {
        self.p[(idx[2] * self.n[1] + idx[1]) * self.n[0] + idx[0]]
    }

    /// Multilinear interpolation of a field given at grid nodes `node(idx)`, the nodes of
    /// axis d at origin + (i + offset[d]) Δx, i < count[d]; clamped at the ends.
    fn interpolate(
        &self,
        x: [f64; 3],
        count: [usize; 3],
        offset: [f64; 3],
        node: impl Fn([usize; 3]) -> f64,
    ) -> f64 {
        let mut base = [0usize; 3];
        let mut w = [0.0f64; 3];
        for d in 0..self.dims {
            let s = (x[d] - self.origin[d]) / self.dx - offset[d];
            if count[d] < 2 {
                continue;
            }
            let i0 = (s.floor().max(0.0) as usize).min(count[d] - 2);
            base[d] = i0;
            w[d] = (s - i0 as f64).clamp(0.0, 1.0);
        }
        let mut sum = 0.0;
        for corner in 0..(1usize << self.dims) {
            let mut idx = base;
            let mut weight = 1.0;
            for d in 0..self.dims {
                let up = (corner >> d) & 1 == 1;
                if up {
                    if count[d] < 2 {
                        weight = 0.0;
                        break;
                    }
                    idx[d] += 1;
                    weight *= w[d];
                } else {
                    weight *= 1.0 - w[d];
                }
            }
            if weight != 0.0 {
                sum += weight * node(idx);
            }
        }
        sum
    }

    fn read_at(&self, x: [f64; 3]) -> ProbeValue {
        let c2 = self.sound_speed * self.sound_speed;
        let pressure = self.interpolate(x, self.n, [0.5; 3], |i| self.p_at(i));
        let mut velocity = [0.0; 3];
        for (a, v) in velocity.iter_mut().enumerate().take(self.dims) {
            let count = face_dims(self.n, a);
            let mut offset = [0.5; 3];
            offset[a] = 0.0;
            *v = self.interpolate(x, count, offset, |i| self.face_velocity_now(a, i));
        }
        ProbeValue {
            pressure,
            density: self.density + pressure / c2,
            velocity,
            displacement: None,
        }
    }

    fn cell_volume(&self) -> f64 {
        self.dx.powi(self.dims as i32)
    }
}

/// One row of face velocities normal to y or z: u ← u − f (a − b), or in a layer with the
/// row's factor e < 1, u ← e (e u − f (a − b)).
fn kick_row(u: &mut [f64], a: &[f64], b: &[f64], f: f64, e: Option<f64>) {
    match e.filter(|&e| e != 1.0) {
        None => {
            for i in 0..u.len() {
                u[i] -= f * (a[i] - b[i]);
            }
        }
        Some(e) => {
            for i in 0..u.len() {
                u[i] = e * (e * u[i] - f * (a[i] - b[i]));
            }
        }
    }
}

/// The two axes other than `a`, in order.
fn other_axes(a: usize) -> (usize, usize) {
    match a {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

/// Face cells of one boundary face normal to axis `a` of a grid of `n` cells.
fn boundary_cells(n: [usize; 3], a: usize) -> usize {
    let (o1, o2) = other_axes(a);
    n[o1] * n[o2]
}

/// The cells of grid row `r` (r = k n1 + j) inside an absorbing layer (`layers` cells at the
/// min and max end of each axis): all of them where j or k lies in a layer of y or z, else
/// those in the layers of x.
fn split_columns(
    n: [usize; 3],
    layers: [[usize; 2]; 3],
    r: usize,
) -> std::iter::Chain<std::ops::Range<usize>, std::ops::Range<usize>> {
    let (k, j) = (r / n[1], r % n[1]);
    let in_layer = |i: usize, a: usize| i < layers[a][0] || i >= n[a] - layers[a][1];
    if in_layer(j, 1) || in_layer(k, 2) {
        return (0..n[0]).chain(n[0]..n[0]);
    }
    (0..layers[0][0]).chain(n[0] - layers[0][1]..n[0])
}

/// Face counts per axis of the velocity component along axis `a`.
fn face_dims(n: [usize; 3], a: usize) -> [usize; 3] {
    let mut m = n;
    m[a] += 1;
    m
}

impl Simulation for Fdtd {
    fn info(&self) -> SimInfo {
        SimInfo {
            method: "fdtd",
            backend: "fdtd",
            adapter: format!("cpu ({} threads)", rayon::current_num_threads()),
            dims: self.dims,
            elements: self.p.len(),
            element_name: "cells",
            dt: self.dt,
            set_up_seconds: None,
            kernels_reused: None,
        }
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn step(&mut self) -> Result<StepStats, SimError> {
        let dt = self.dt;
        let peak = self.compress(dt);
        self.steps += 1;
        self.time = self.steps as f64 * dt;
        if peak.is_nan() || peak > self.limit {
            let limit = 1.0 / (self.dims as f64).sqrt();
            let cause = if self.courant > limit {
                format!(
                    "|p′| grew past {:.3e} Pa: the Courant number c0 Δt/Δx = {:.4} exceeds the \
                     {}-D stability limit 1/√{} = {limit:.4}; lower fdtd.courant or fdtd.dt",
                    self.limit, self.courant, self.dims, self.dims
                )
            } else {
                format!(
                    "|p′| grew past {:.3e} Pa (1000 × ambient), far outside linear acoustics: \
                     model this scene with method \"sph\"",
                    self.limit
                )
            };
            return Err(SimError::Diverged(Divergence {
                step: self.steps,
                time: self.time,
                location: self.worst_cell(),
                cause,
            }));
        }
        self.kick(dt, self.time + 0.5 * dt);
        Ok(StepStats { dt })
    }

    fn sample(&mut self, frame: &mut ProbeFrame) {
        frame.time = self.time;
        frame.values.clear();
        for &x in &self.probes {
            frame.values.push(self.read_at(x));
        }
    }

    fn sample_lines(&mut self, lines: &mut [LineFrame]) {
        for line in lines.iter_mut() {
            line.time = self.time;
            for k in 0..line.positions.len() {
                let v = self.read_at(line.positions[k]);
                line.pressure[k] = v.pressure;
                line.density[k] = v.density;
                line.velocity[k] = v.velocity;
            }
        }
    }

    fn health(&self) -> Health {
        let dv = self.cell_volume();
        let rho = self.density;
        let c2 = self.sound_speed * self.sound_speed;
        let stored: f64 = self.p.par_iter().map(|p| p * p).sum::<f64>() * dv / (2.0 * rho * c2);
        // Velocities brought to the pressure's time, so the sum is second-order accurate.
        let kinetic: f64 = (0..self.dims)
            .map(|a| {
                let m = face_dims(self.n, a);
                (0..self.u[a].len())
                    .into_par_iter()
                    .map(|f| {
                        let idx = [f % m[0], (f / m[0]) % m[1], f / (m[0] * m[1])];
                        self.face_velocity_now(a, idx).powi(2)
                    })
                    .sum::<f64>()
            })
            .sum::<f64>()
            * 0.5
            * rho
            * dv;
        let excess: f64 = self.p.par_iter().sum::<f64>() * dv / c2;
        let max_abs_pressure = self.p.par_iter().map(|p| p.abs()).reduce(|| 0.0, f64::max);
        Health {
            kinetic_energy: kinetic,
            stored_energy: stored,
            mass: rho * dv * self.p.len() as f64 + excess,
            max_abs_pressure,
            figures: vec![
                ("courant", self.courant),
                ("ambient_pressure", self.ambient),
            ],
        }
    }

    fn snapshot(&mut self, frame: &mut FieldFrame) -> bool {
        frame.time = self.time;
        frame.positions.clear();
        frame.pressure.clear();
        frame.velocity.clear();
        // The domain's cells, not its absorbing layers'.
        let range: [std::ops::Range<usize>; 3] =
            std::array::from_fn(|a| self.layers[a][0]..self.n[a] - self.layers[a][1]);
        let total: usize = range.iter().map(|r| r.len()).product();
        let stride = if total <= MAX_SNAPSHOT_CELLS {
            1
        } else {
            ((total as f64 / MAX_SNAPSHOT_CELLS as f64).powf(1.0 / self.dims as f64)).ceil()
                as usize
        };
        let step_of = |d: usize| if d < self.dims { stride } else { 1 };
        for k in range[2].clone().step_by(step_of(2)) {
            for j in range[1].clone().step_by(step_of(1)) {
                for i in range[0].clone().step_by(step_of(0)) {
                    let idx = [i, j, k];
                    let x = self.cell_center(idx);
                    frame.positions.push(x.map(|v| v as f32));
                    frame.pressure.push(self.p_at(idx) as f32);
                    let mut v = [0.0f32; 3];
                    for (a, va) in v.iter_mut().enumerate().take(self.dims) {
                        let mut up = idx;
                        up[a] += 1;
                        *va = (0.5
                            * (self.face_velocity_now(a, idx) + self.face_velocity_now(a, up)))
                            as f32;
                    }
                    frame.velocity.push(v);
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Format, Scene};

    fn tube(cells: usize, courant: f64) -> Scene {
        Scene::parse(&tube_text(cells, courant), Format::Toml).unwrap()
    }

    fn tube_text(cells: usize, courant: f64) -> String {
        format!(
            "version = 1\nmethod = \"fdtd\"\nduration = 0.01\n[fdtd]\ndims = 1\nspacing = {}\n\
             courant = {courant}\ndomain = {{ min = [0.0], max = [1.0] }}\n[[probes]]\n\
             name = \"a\"\nat = 0.3\n",
            1.0 / cells as f64
        )
    }

    /// Reference: the scheme's dispersion relation sin(ωΔt/2) = C sin(kΔx/2) (and, to show
    /// the test can tell, the exact ω = c k). Measure: the period of a closed tube's mode n
    /// at 10 cells per wavelength, from its pressure's zero crossings over 40 periods.
    /// Tolerance: 2e-4 relative (the two candidates differ by 1.2e-2).
    #[test]
    fn a_standing_mode_rings_at_the_schemes_dispersion_frequency() {
        let cells = 100;
        let scene = tube(cells, 0.5);
        let mut s = Fdtd::new(&scene);
        let (mode, dx) = (20.0, 1.0 / cells as f64);
        let k = std::f64::consts::PI * mode; // λ = 2L/n = 0.1 m = 10 cells
        for i in 0..cells {
            s.p[i] = (k * (i as f64 + 0.5) * dx).cos();
        }
        // Restart the leapfrog from this field.
        s.u[0].fill(0.0);
        s.kick(0.5 * s.dt, 0.5 * s.dt);
        let c = s.sound_speed;
        let expected = numerical_phase_speed(c, dx, s.dt, k) * k;
        let exact = c * k;
        let (mut last, mut crossings) = (s.p[0], Vec::new());
        while crossings.len() < 81 {
            s.step().unwrap();
            let now = s.p[0];
            if (now > 0.0) != (last > 0.0) {
                // Linear interpolation of the crossing between the two steps.
                crossings.push(s.time - s.dt * now / (now - last));
            }
            last = now;
        }
        let period = (crossings[80] - crossings[0]) / 40.0;
        let omega = 2.0 * std::f64::consts::PI / period;
        let error = (omega - expected).abs() / expected;
        println!(
            "measured ω = {omega:.6}, scheme {expected:.6}, exact {exact:.6}: \
             error against the scheme {error:.2e}"
        );
        assert!(error < 2e-4, "ω error {error:.3e}");
        assert!((omega - exact).abs() / exact > 5e-3);
    }

    /// Reference: the discrete energy of a closed tube is bounded (the Yee scheme conserves
    /// a staggered energy exactly). Measure: relative change of p²/2ρc² + ρu²/2 over 4000
    /// steps. Tolerance: 1e-3 (the sum at one instant is second-order accurate).
    #[test]
    fn a_closed_tube_keeps_its_energy() {
        let scene = tube(200, 0.9);
        let mut s = Fdtd::new(&scene);
        for i in 0..200 {
            let x = (i as f64 + 0.5) / 200.0;
            s.p[i] = (-((x - 0.4) / 0.05).powi(2)).exp();
        }
        s.u[0].fill(0.0);
        s.kick(0.5 * s.dt, 0.5 * s.dt);
        let e0 = s.health().total_energy();
        for _ in 0..4000 {
            s.step().unwrap();
        }
        let drift = (s.health().total_energy() - e0).abs() / e0;
        println!("energy drift over 4000 steps: {drift:.3e}");
        assert!(drift < 1e-3, "drift {drift:.3e}");
    }

    /// Reference: an open tube keeps nothing (the continuum layer's round trip is R0 = 1e-6,
    /// −120 dB in energy). Measure: the energy left, domain and layers, after a pulse has had
    /// twice the time to leave a 1 m tube with 10-cell layers at both ends, against the energy
    /// at the start; and the rigid tube's, which keeps it all. Tolerance: below 1e-8.
    #[test]
    fn an_open_tube_lets_its_pulse_out() {
        let text = tube_text(200, 0.5);
        let open = Scene::parse(
            &text.replace(
                "domain = { min = [0.0], max = [1.0] }",
                "domain = { min = [0.0], max = [1.0] }\nfaces.default = { kind = \"absorbing\", \
                 thickness = 0.05 }",
            ),
            Format::Toml,
        )
        .unwrap();
        let mut s = Fdtd::new(&open);
        assert_eq!(s.p.len(), 220);
        let start = |s: &mut Fdtd| {
            for i in 0..s.p.len() {
                let x = s.cell_center([i, 0, 0])[0];
                s.p[i] = (-((x - 0.4) / 0.05).powi(2)).exp();
            }
            let dims = s.dims;
            for (r, parts) in s.split.iter_mut().enumerate() {
                for (c, i) in split_columns(s.n, s.layers, r).enumerate() {
                    parts[c * dims] = s.p[i];
                }
            }
            s.u[0].fill(0.0);
            s.kick(0.5 * s.dt, 0.5 * s.dt);
            s.health().total_energy()
        };
        let e0 = start(&mut s);
        let steps = (2.0 * 1.0 / s.sound_speed / s.dt) as usize;
        for _ in 0..steps {
            s.step().unwrap();
        }
        let left = s.health().total_energy() / e0;
        let mut rigid = Fdtd::new(&tube(200, 0.5));
        let r0 = start(&mut rigid);
        for _ in 0..steps {
            rigid.step().unwrap();
        }
        let kept = rigid.health().total_energy() / r0;
        println!("energy left after {steps} steps: open {left:.3e}, rigid {kept:.6}");
        assert!(left < 1e-8, "{left:.3e}");
        assert!((kept - 1.0).abs() < 1e-3);
    }

    /// Reference: the stability limit C ≤ 1/√d. Measure: a 1-D run at C = 1.05 reports a
    /// divergence naming the Courant number.
    #[test]
    fn a_courant_number_past_the_limit_diverges_with_its_cause() {
        let mut s = Fdtd::new(&tube(100, 1.05));
        s.p[50] = 1.0;
        let err = (0..100_000).find_map(|_| s.step().err()).expect("diverges");
        let SimError::Diverged(d) = err else {
            panic!("{err}")
        };
        println!("{d}");
        assert!(d.cause.contains("Courant"), "{}", d.cause);
    }
}
