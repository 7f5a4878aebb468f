//! The kernel's flat-wall integrals (the part of the support a face cuts off, and its
//! gradient), over the continuum and over the rest lattice, and their corrections where
//! two or three faces meet: the tables of the first-principle walls (PHYSICS.md §5).

use super::Kernel;
use std::f64::consts::PI;
/// The kernel's integrals against a flat wall (PHYSICS.md §2, "simplified first-principle
/// boundary", thesis 4.7.5), tabulated once over the distance δ from the wall:
/// - `plane(δ)` = ∫_wall W dS, the magnitude of the kernel completeness gradient |∇γ|
///   (1-D: W(δ); 2-D: ∫ W(√(δ² + y²)) dy along the line; 3-D: 2π ∫_δ^R W(r) r dr);
/// - `completeness(δ)` = γ(δ) = ∫_fluid W dV = 1 − ∫_δ^R plane(u) du, ½ at the wall and 1 from
///   one support R away.
///
/// Both are linear interpolations in tables of `FaceIntegrals::NODES` intervals over
/// [0, R]; the test below holds them to quadratures of the kernel itself.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceIntegrals {
    step: f64,
    plane: Vec<f64>,
    completeness: Vec<f64>,
}

impl FaceIntegrals {
    /// Table intervals over the support.
    pub const NODES: usize = 2048;

    pub fn new(kernel: &Kernel) -> FaceIntegrals {
        let support = kernel.support();
        let n = Self::NODES;
        let step = support / n as f64;
        // |∇γ| at each node by a fine midpoint rule.
        let fine = 4096;
        let plane_at = |delta: f64| -> f64 {
            match kernel.dims {
                1 => kernel.value(delta),
                2 => {
                    let reach = (support * support - delta * delta).max(0.0).sqrt();
                    let dy = reach / fine as f64;
                    2.0 * (0..fine)
                        .map(|i| {
                            let y = (i as f64 + 0.5) * dy;
                            kernel.value((delta * delta + y * y).sqrt()) * dy
                        })
                        .sum::<f64>()
                }
                _ => {
                    let dr = (support - delta).max(0.0) / fine as f64;
                    2.0 * PI
                        * (0..fine)
                            .map(|i| {
                                let r = delta + (i as f64 + 0.5) * dr;
                                kernel.value(r) * r * dr
                            })
                            .sum::<f64>()
                }
            }
        };
        let plane: Vec<f64> = (0..=n).map(|i| plane_at(i as f64 * step)).collect();
        // γ(δ) = 1 − ∫_δ^R plane: integrate inwards from the support (trapezoids on the
        // table, refined by Simpson's midpoints).
        let mut completeness = vec![1.0; n + 1];
        let mut outside = 0.0;
        for i in (0..n).rev() {
            let mid = plane_at((i as f64 + 0.5) * step);
            outside += step / 6.0 * (plane[i] + 4.0 * mid + plane[i + 1]);
            completeness[i] = 1.0 - outside;
        }
        FaceIntegrals {
            step,
            plane,
            completeness,
        }
    }

    /// A table for no wall at all (γ = 1, |∇γ| = 0 everywhere): what a solver without
    /// first-principle faces holds instead of paying for the quadrature.
    pub fn none() -> FaceIntegrals {
        FaceIntegrals {
            step: 1.0,
            plane: vec![0.0; Self::NODES + 1],
            completeness: vec![1.0; Self::NODES + 1],
        }
    }

    /// The same integrals as the lattice at rest sees them: a particle at distance δ from
    /// the wall on a column of the square lattice of side `spacing` whose layers stand at
    /// (j + ½) spacing from the wall, each neighbour holding `volume`. `plane(δ)` is then
    /// the normal component of Σ_b V_b ∇_a W_ab and `completeness(δ)` is Σ_b V_b W_ab over
    /// the half-lattice divided by the whole lattice's sum, so the wall terms cancel the
    /// interior sums' truncation exactly at rest, where the continuous integrals leave the
    /// lattice's quadrature error.
    pub fn lattice(kernel: &Kernel, spacing: f64, volume: f64) -> FaceIntegrals {
        let support = kernel.support();
        let n = Self::NODES;
        let step = support / n as f64;
        let reach = (support / spacing).ceil() as i64 + 1;
        let transverse: Vec<f64> = {
            // Squared transverse offsets of a lattice plane's points within the support.
            let mut t = Vec::new();
            let (i_range, k_range) = match kernel.dims {
                1 => (0..=0, 0..=0),
                2 => (-reach..=reach, 0..=0),
                _ => (-reach..=reach, -reach..=reach),
            };
            for i in i_range {
                for k in k_range.clone() {
                    t.push(((i * i + k * k) as f64) * spacing * spacing);
                }
            }
            t
        };
        let layer = |dy: f64| -> (f64, f64) {
            // (Σ W, Σ of the normal gradient component) over one plane at offset dy.
            let (mut w, mut g) = (0.0, 0.0);
            for &t2 in &transverse {
                let r = (dy * dy + t2).sqrt();
                if r < support {
                    w += kernel.value(r);
                    if r > 0.0 {
                        g += -kernel.derivative(r) * dy / r;
                    }
                }
            }
            (w, g)
        };
        let full: f64 = (-reach..=reach).map(|j| layer(j as f64 * spacing).0).sum();
        let mut plane = Vec::with_capacity(n + 1);
        let mut completeness = Vec::with_capacity(n + 1);
        for i in 0..=n {
            let delta = i as f64 * step;
            let (mut w, mut g) = (0.0, 0.0);
            for j in 0.. {
                let dy = (j as f64 + 0.5) * spacing - delta;
                if dy >= support {
                    break;
                }
                let (lw, lg) = layer(dy);
                w += lw;
                g += lg;
            }
            plane.push(volume * g);
            completeness.push((w / full).min(1.0));
        }
        FaceIntegrals {
            step,
            plane,
            completeness,
        }
    }

    fn lookup(&self, table: &[f64], delta: f64) -> f64 {
        let x = (delta.max(0.0) / self.step).min(Self::NODES as f64);
        let i = (x as usize).min(Self::NODES - 1);
        let w = x - i as f64;
        table[i] * (1.0 - w) + table[i + 1] * w
    }

    /// The tables' node values, |∇γ| then γ, at δ = i × support / `NODES` (for the GPU
    /// solver, which interpolates them as `plane` and `completeness` do).
    pub fn nodes(&self) -> (&[f64], &[f64]) {
        (&self.plane, &self.completeness)
    }

    /// |∇γ| = ∫_wall W dS at distance δ (0 beyond the support), 1/m.
    #[inline]
    pub fn plane(&self, delta: f64) -> f64 {
        self.lookup(&self.plane, delta)
    }

    /// γ = the part of the kernel inside the fluid at distance δ from the wall.
    #[inline]
    pub fn completeness(&self, delta: f64) -> f64 {
        self.lookup(&self.completeness, delta)
    }
}

/// The kernel's integrals where two or three first-principle faces meet, for the
/// inclusion–exclusion of their wall regions: each face's table (`FaceIntegrals`) is for a
/// half-space, so where two faces' kernels overlap, the quadrant beyond both is counted by
/// each, and in 3-D the octant beyond three faces by each of the three. Tabulated over the
/// distances (u, v, w) from the faces, each in [0, R]:
/// - `edge(u, v)` = E: the part of the face at distance u lying beyond the other face (at
///   distance v), the amount its |∇γ| component overcounts (2-D: ∫_{t>v} W(√(u² + t²)) dt;
///   3-D: the same of the kernel integrated across the edge; E(u, 0) = plane(u)/2);
/// - `edge_completeness(u, v)` = Q = ∫ W over the quadrant beyond both faces = ∫_u^R E(s, v) ds;
/// - `corner(u, v, w)` = F (3-D): the part of the face at u beyond both others, added back;
/// - `corner_completeness(u, v, w)` = ∫ W over the octant beyond all three.
///
/// So with faces at (u, v) the normal components of ∇γ are plane(u) − E(u, v) and
/// plane(v) − E(v, u), γ = 1 − (1 − γ(u)) − (1 − γ(v)) + Q(u, v), and with three,
/// plane(u) − E(u, v) − E(u, w) + F(u, v, w), γ adding the three Q and subtracting the
/// octant. Bilinear and trilinear interpolation in tables of `EDGE_NODES` and `CORNER_NODES`
/// intervals per distance; the tests hold them to direct quadratures.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeIntegrals {
    support: f64,
    edge: Vec<f64>,
    edge_completeness: Vec<f64>,
    corner: Vec<f64>,
    corner_completeness: Vec<f64>,
}

impl EdgeIntegrals {
    /// Intervals per distance of the edge tables.
    pub const EDGE_NODES: usize = 64;
    /// Intervals per distance of the corner tables (3-D only).
    pub const CORNER_NODES: usize = 24;

    /// Over the continuum beyond the faces.
    pub fn new(kernel: &Kernel) -> EdgeIntegrals {
        let support = kernel.support();
        let (ne, nc) = (Self::EDGE_NODES, Self::CORNER_NODES);
        if kernel.dims == 1 {
            return Self::none();
        }
        let fine = 400;
        // ∫_lo^hi f(t) dt by the midpoint rule (0 when hi ≤ lo).
        let midpoint = |lo: f64, hi: f64, f: &dyn Fn(f64) -> f64| -> f64 {
            if hi <= lo {
                return 0.0;
            }
            let dt = (hi - lo) / fine as f64;
            (0..fine)
                .map(|i| f(lo + (i as f64 + 0.5) * dt))
                .sum::<f64>()
                * dt
        };
        let reach = |rho: f64| (support * support - rho * rho).max(0.0).sqrt();
        // The kernel integrated over the rest of the dimensions at in-plane distance ρ, from
        // a transverse offset z0 on: 2-D W(ρ); 3-D ∫_{z>z0} W(√(ρ² + z²)) dz, tabulated in ρ
        // for z0 = 0 (doubled: both sides) and for each corner node.
        let rho_nodes = 1024;
        let rho_step = support / rho_nodes as f64;
        let column = |z0: f64| -> Vec<f64> {
            (0..=rho_nodes)
                .map(|i| {
                    let rho = i as f64 * rho_step;
                    midpoint(z0, reach(rho), &|z| {
                        kernel.value((rho * rho + z * z).sqrt())
                    })
                })
                .collect()
        };
        let interp = |table: &[f64], rho: f64| -> f64 {
            let x = (rho / rho_step).min(rho_nodes as f64);
            let i = (x as usize).min(rho_nodes - 1);
            let w = x - i as f64;
            table[i] * (1.0 - w) + table[i + 1] * w
        };
        let across: Box<dyn Fn(f64) -> f64> = if kernel.dims == 2 {
            Box::new(|rho: f64| kernel.value(rho))
        } else {
            let full: Vec<f64> = column(0.0).into_iter().map(|v| 2.0 * v).collect();
            Box::new(move |rho: f64| interp(&full, rho))
        };
        let (se, sc) = (support / ne as f64, support / nc as f64);
        let mut edge = vec![0.0; (ne + 1) * (ne + 1)];
        for i in 0..=ne {
            let u = i as f64 * se;
            for j in 0..=ne {
                let v = j as f64 * se;
                edge[i * (ne + 1) + j] = midpoint(v, reach(u), &|t| across((u * u + t * t).sqrt()));
            }
        }
        let edge_completeness = outward_integral(&edge, ne + 1, ne + 1, se);
        let (mut corner, mut corner_completeness) = (Vec::new(), Vec::new());
        if kernel.dims == 3 {
            let n = nc + 1;
            corner = vec![0.0; n * n * n];
            for k in 0..=nc {
                let w = k as f64 * sc;
                let beyond = column(w);
                for i in 0..=nc {
                    let u = i as f64 * sc;
                    for j in 0..=nc {
                        let v = j as f64 * sc;
                        corner[(i * n + j) * n + k] =
                            midpoint(v, reach(u), &|t| interp(&beyond, (u * u + t * t).sqrt()));
                    }
                }
            }
            corner_completeness = outward_integral(&corner, n, n * n, sc);
        }
        EdgeIntegrals {
            support,
            edge,
            edge_completeness,
            corner,
            corner_completeness,
        }
    }

    /// Over the rest lattice beyond the faces (as `FaceIntegrals::lattice`: layers at
    /// (j + ½) spacing from each face, the particle on a lattice column along the rest,
    /// each neighbour holding `volume`): E and F are the normal gradient component summed
    /// over the lattice inside the face's fluid side and beyond the other faces, Q and the
    /// octant's the kernel sums beyond both (all) faces over the whole lattice's sum.
    pub fn lattice(kernel: &Kernel, spacing: f64, volume: f64) -> EdgeIntegrals {
        let support = kernel.support();
        let (ne, nc) = (Self::EDGE_NODES, Self::CORNER_NODES);
        if kernel.dims == 1 {
            return Self::none();
        }
        let reach = (support / spacing).ceil() as i64 + 1;
        let full: f64 = {
            let z = if kernel.dims == 3 { reach } else { 0 };
            let mut sum = 0.0;
            for i in -reach..=reach {
                for j in -reach..=reach {
                    for k in -z..=z {
                        let r = spacing * ((i * i + j * j + k * k) as f64).sqrt();
                        sum += kernel.value(r);
                    }
                }
            }
            sum
        };
        // Σ over layers beyond/inside: offsets (j + ½) s − δ inside (sign +1), −(j + ½) s − δ
        // beyond (sign −1), and whole-lattice offsets k s (None) along a free direction.
        let offsets = |delta: f64, side: Option<f64>| -> Vec<f64> {
            match side {
                Some(sign) => (0..=reach)
                    .map(|j| sign * (j as f64 + 0.5) * spacing - delta)
                    .filter(|o| o.abs() < support)
                    .collect(),
                None => (-reach..=reach).map(|k| k as f64 * spacing).collect(),
            }
        };
        // (Σ W, Σ of the gradient component along the first offset).
        let sums = |xs: &[f64], ys: &[f64], zs: &[f64]| -> (f64, f64) {
            let (mut w, mut g) = (0.0, 0.0);
            for &x in xs {
                for &y in ys {
                    for &z in zs {
                        let r = (x * x + y * y + z * z).sqrt();
                        if r < support && r > 0.0 {
                            w += kernel.value(r);
                            g += -kernel.derivative(r) * x / r;
                        }
                    }
                }
            }
            (w, g)
        };
        let free = if kernel.dims == 3 {
            offsets(0.0, None)
        } else {
            vec![0.0]
        };
        let (se, sc) = (support / ne as f64, support / nc as f64);
        let mut edge = vec![0.0; (ne + 1) * (ne + 1)];
        let mut edge_completeness = vec![0.0; (ne + 1) * (ne + 1)];
        for i in 0..=ne {
            let u = i as f64 * se;
            let (inside_u, beyond_u) = (offsets(u, Some(1.0)), offsets(u, Some(-1.0)));
            for j in 0..=ne {
                let v = j as f64 * se;
                let beyond_v = offsets(v, Some(-1.0));
                edge[i * (ne + 1) + j] = volume * sums(&inside_u, &beyond_v, &free).1;
                edge_completeness[i * (ne + 1) + j] =
                    (sums(&beyond_u, &beyond_v, &free).0 / full).min(1.0);
            }
        }
        let (mut corner, mut corner_completeness) = (Vec::new(), Vec::new());
        if kernel.dims == 3 {
            let n = nc + 1;
            corner = vec![0.0; n * n * n];
            corner_completeness = vec![0.0; n * n * n];
            for i in 0..=nc {
                let u = i as f64 * sc;
                let (inside_u, beyond_u) = (offsets(u, Some(1.0)), offsets(u, Some(-1.0)));
                for j in 0..=nc {
                    let beyond_v = offsets(j as f64 * sc, Some(-1.0));
                    for k in 0..=nc {
                        let beyond_w = offsets(k as f64 * sc, Some(-1.0));
                        corner[(i * n + j) * n + k] =
                            volume * sums(&inside_u, &beyond_v, &beyond_w).1;
                        corner_completeness[(i * n + j) * n + k] =
                            (sums(&beyond_u, &beyond_v, &beyond_w).0 / full).min(1.0);
                    }
                }
            }
        }
        EdgeIntegrals {
            support,
            edge,
            edge_completeness,
            corner,
            corner_completeness,
        }
    }

    /// No edges (1-D, or fewer than two first-principle faces): every correction is 0.
    pub fn none() -> EdgeIntegrals {
        EdgeIntegrals {
            support: 1.0,
            edge: Vec::new(),
            edge_completeness: Vec::new(),
            corner: Vec::new(),
            corner_completeness: Vec::new(),
        }
    }

    /// Whether the tables hold anything (the solver skips the corrections when not).
    pub fn is_empty(&self) -> bool {
        self.edge.is_empty()
    }

    fn bilinear(&self, table: &[f64], u: f64, v: f64) -> f64 {
        if table.is_empty() {
            return 0.0;
        }
        let n = Self::EDGE_NODES;
        let (i, a) = cell(u / self.support * n as f64, n);
        let (j, b) = cell(v / self.support * n as f64, n);
        let at = |i: usize, j: usize| table[i * (n + 1) + j];
        (at(i, j) * (1.0 - b) + at(i, j + 1) * b) * (1.0 - a)
            + (at(i + 1, j) * (1.0 - b) + at(i + 1, j + 1) * b) * a
    }

    fn trilinear(&self, table: &[f64], u: f64, v: f64, w: f64) -> f64 {
        if table.is_empty() {
            return 0.0;
        }
        let n = Self::CORNER_NODES;
        let m = n + 1;
        let (i, a) = cell(u / self.support * n as f64, n);
        let (j, b) = cell(v / self.support * n as f64, n);
        let (k, c) = cell(w / self.support * n as f64, n);
        let at = |i: usize, j: usize, k: usize| table[(i * m + j) * m + k];
        let plane = |i: usize| {
            (at(i, j, k) * (1.0 - c) + at(i, j, k + 1) * c) * (1.0 - b)
                + (at(i, j + 1, k) * (1.0 - c) + at(i, j + 1, k + 1) * c) * b
        };
        plane(i) * (1.0 - a) + plane(i + 1) * a
    }

    /// E(u, v): what the |∇γ| of the face at distance u overcounts beyond the face at v.
    #[inline]
    pub fn edge(&self, u: f64, v: f64) -> f64 {
        self.bilinear(&self.edge, u, v)
    }

    /// Q(u, v): the kernel's part beyond both faces.
    #[inline]
    pub fn edge_completeness(&self, u: f64, v: f64) -> f64 {
        self.bilinear(&self.edge_completeness, u, v)
    }

    /// F(u, v, w): the part of E(u, v) + E(u, w) counted twice, beyond both other faces.
    #[inline]
    pub fn corner(&self, u: f64, v: f64, w: f64) -> f64 {
        self.trilinear(&self.corner, u, v, w)
    }

    /// The kernel's part beyond all three faces.
    #[inline]
    pub fn corner_completeness(&self, u: f64, v: f64, w: f64) -> f64 {
        self.trilinear(&self.corner_completeness, u, v, w)
    }

    /// The node values for the GPU solver: E then Q at (u, v) = (i, j) × R / `EDGE_NODES`,
    /// row i × (EDGE_NODES + 1) + j; F then the octant's at ((i × m + j) × m + k), m =
    /// CORNER_NODES + 1 (empty in 2-D).
    pub fn nodes(&self) -> [&[f64]; 4] {
        [
            &self.edge,
            &self.edge_completeness,
            &self.corner,
            &self.corner_completeness,
        ]
    }
}

/// Node i's interval and weight of x (in node units) in a table of n intervals, clamped.
fn cell(x: f64, n: usize) -> (usize, f64) {
    let x = x.clamp(0.0, n as f64);
    let i = (x as usize).min(n - 1);
    (i, x - i as f64)
}

/// ∫_u^R g(s, ·) ds along a table's first index (stride `stride`, `rows` nodes, step `step`),
/// by trapezoids from the far end (where the integral is 0).
fn outward_integral(g: &[f64], rows: usize, stride: usize, step: f64) -> Vec<f64> {
    let mut out = vec![0.0; g.len()];
    for rest in 0..stride {
        for i in (0..rows - 1).rev() {
            let (a, b) = (i * stride + rest, (i + 1) * stride + rest);
            out[a] = out[b] + 0.5 * step * (g[a] + g[b]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::KernelKind;

    const KINDS: [KernelKind; 3] = [
        KernelKind::CubicSpline,
        KernelKind::Gaussian,
        KernelKind::WendlandC2,
    ];

    /// Reference: direct quadrature of W over the half-space beyond a wall (a 2-D/3-D grid
    /// of midpoints), and its derivative. Measure: |γ(δ) − (1 − ∫_beyond W)| and
    /// |plane(δ) − dγ/dδ| (central differences of the table), relative to plane(0).
    /// Tolerances: 1e-4 (quadrature), γ(0) = ½ within 1e-6, γ(R) = 1.
    #[test]
    fn face_integrals_match_quadrature() {
        for kind in KINDS {
            for dims in 1..=3 {
                let k = Kernel::new(kind, 1.0, dims);
                let f = FaceIntegrals::new(&k);
                let r = k.support();
                assert!(
                    (f.completeness(0.0) - 0.5).abs() < 1e-6,
                    "{kind:?} {dims}-D: γ(0) = {}",
                    f.completeness(0.0)
                );
                assert_eq!(f.completeness(r), 1.0);
                assert_eq!(f.plane(2.0 * r), 0.0);
                for delta in [0.1 * r, 0.3 * r, 0.55 * r, 0.8 * r] {
                    // ∫ of W over x < −δ by midpoints on a grid (x, ρ) with the transverse
                    // measure of each dimension.
                    let n = 600;
                    let dx = (r - delta) / n as f64;
                    let mut beyond = 0.0;
                    for i in 0..n {
                        let x = delta + (i as f64 + 0.5) * dx;
                        beyond += match dims {
                            1 => k.value(x) * dx,
                            _ => {
                                let reach = (r * r - x * x).max(0.0).sqrt();
                                let dt = reach / n as f64;
                                (0..n)
                                    .map(|j| {
                                        let t = (j as f64 + 0.5) * dt;
                                        let shell = if dims == 2 { 2.0 } else { 2.0 * PI * t };
                                        k.value((x * x + t * t).sqrt()) * shell * dt
                                    })
                                    .sum::<f64>()
                                    * dx
                            }
                        };
                    }
                    let err = (f.completeness(delta) - (1.0 - beyond)).abs();
                    assert!(
                        err < 1e-4,
                        "{kind:?} {dims}-D δ = {delta:.2}: γ {:.6} vs quadrature {:.6}",
                        f.completeness(delta),
                        1.0 - beyond
                    );
                    let eps = 1e-3;
                    let fd =
                        (f.completeness(delta + eps) - f.completeness(delta - eps)) / (2.0 * eps);
                    let rel = (f.plane(delta) - fd).abs() / f.plane(0.0);
                    assert!(
                        rel < 1e-4,
                        "{kind:?} {dims}-D δ = {delta:.2}: plane {:.6} vs dγ/dδ {fd:.6}",
                        f.plane(delta)
                    );
                }
            }
        }
    }

    /// Reference: direct quadratures over a fluid quadrant (2-D, 3-D: x, y > 0) and octant
    /// (3-D: x, y, z > 0): γ as ∫ W over the fluid (a midpoint grid aligned with the faces)
    /// and ∇γ's x component as ∫ W over the x = 0 face inside the fluid. Measure: the
    /// tables' inclusion–exclusion (`EdgeIntegrals`) against them, relative to plane(0).
    /// Tolerance: 1e-3 (bilinear/trilinear interpolation on 64/24 intervals, quadrature).
    #[test]
    fn edge_integrals_match_quadrature() {
        for kind in [KernelKind::CubicSpline, KernelKind::WendlandC2] {
            for dims in 2..=3 {
                let k = Kernel::new(kind, 1.0, dims);
                let (f, e) = (FaceIntegrals::new(&k), EdgeIntegrals::new(&k));
                let r = k.support();
                let scale = f.plane(0.0);
                // Edge E(u, 0) is half the face's integral.
                for u in [0.0, 0.3 * r, 0.7 * r] {
                    let half = (e.edge(u, 0.0) - 0.5 * f.plane(u)).abs() / scale;
                    assert!(
                        half < 1e-3,
                        "{kind:?} {dims}-D: E({u}, 0) off by {half:.2e}"
                    );
                }
                let n = if dims == 2 { 600 } else { 90 };
                let step = 2.0 * r / n as f64;
                let points: &[[f64; 3]] = if dims == 2 {
                    &[
                        [0.1, 0.2, 9.0],
                        [0.45, 0.3, 9.0],
                        [0.8, 0.05, 9.0],
                        [0.25, 0.9, 9.0],
                    ]
                } else {
                    &[
                        [0.1, 0.2, 9.0],
                        [0.3, 0.4, 0.15],
                        [0.6, 0.1, 0.5],
                        [0.2, 0.2, 0.2],
                    ]
                };
                for p in points {
                    let [u, v, w] = p.map(|x| x * r);
                    let three = dims == 3 && w < r;
                    // Fluid: coordinates > 0 on the faces' axes, the particle at (u, v, w).
                    let mut gamma = 0.0;
                    let zs = if dims == 3 { n } else { 1 };
                    for i in 0..n {
                        let x = (i as f64 + 0.5) * step;
                        for j in 0..n {
                            let y = (j as f64 + 0.5) * step;
                            for l in 0..zs {
                                let (z, dz) = if dims == 2 {
                                    (w, 1.0)
                                } else if three {
                                    ((l as f64 + 0.5) * step, step)
                                } else {
                                    ((l as f64 + 0.5) * step - r + w, step)
                                };
                                let d2 = (x - u).powi(2) + (y - v).powi(2) + (z - w).powi(2);
                                gamma += k.value(d2.sqrt()) * step * step * dz;
                            }
                        }
                    }
                    let mut grad = 0.0;
                    let m = 800;
                    let st = 2.0 * r / m as f64;
                    for j in 0..m {
                        let y = (j as f64 + 0.5) * st;
                        if dims == 2 {
                            grad += k.value((u * u + (y - v).powi(2)).sqrt()) * st;
                            continue;
                        }
                        for l in 0..m / 4 {
                            let st_z = 2.0 * r / (m / 4) as f64;
                            let z = (l as f64 + 0.5) * st_z + if three { 0.0 } else { w - r };
                            let d2 = u * u + (y - v).powi(2) + (z - w).powi(2);
                            grad += k.value(d2.sqrt()) * st * st_z;
                        }
                    }
                    let mut table_gamma =
                        f.completeness(u) + f.completeness(v) - 1.0 + e.edge_completeness(u, v);
                    let mut table_grad = f.plane(u) - e.edge(u, v);
                    if three {
                        table_gamma += f.completeness(w) - 1.0
                            + e.edge_completeness(u, w)
                            + e.edge_completeness(v, w)
                            - e.corner_completeness(u, v, w);
                        table_grad += -e.edge(u, w) + e.corner(u, v, w);
                    }
                    let (dg, dgrad) = ((table_gamma - gamma).abs(), (table_grad - grad).abs());
                    assert!(
                        dg < 1e-3 && dgrad / scale < 1e-3,
                        "{kind:?} {dims}-D at {p:?} R: γ {table_gamma:.6} vs {gamma:.6}, \
                         ∇γ_x {table_grad:.6} vs {grad:.6} (plane(0) {scale:.4})"
                    );
                }
            }
        }
    }

    /// Reference: the rest lattice summed directly inside a quadrant (2-D, 3-D) and an
    /// octant (3-D), layers at (j + ½) spacing from each face. Measure: the lattice tables'
    /// ∇γ x component (face less edges plus corner) and γ against the sums, relative to
    /// plane(0). Tolerance: 1e-12 at κ = 1, where the particle sits on table nodes (the sum
    /// is what the tables hold: exact at rest), and 2e-3 at κ = 1.3 (interpolation).
    #[test]
    fn lattice_edge_integrals_are_the_lattice_sums() {
        for (kappa, tol) in [(1.0f64, 1e-12f64), (1.3, 2e-3)] {
            for dims in 2..=3 {
                let s = 1.0;
                let k = Kernel::new(KernelKind::CubicSpline, kappa * s, dims);
                let vol = s.powi(dims as i32);
                let f = FaceIntegrals::lattice(&k, s, vol);
                let e = EdgeIntegrals::lattice(&k, s, vol);
                let r = k.support();
                let reach = (r / s).ceil() as i64 + 2;
                let full: f64 = {
                    let z = if dims == 3 { reach } else { 0 };
                    let mut sum = 0.0;
                    for i in -reach..=reach {
                        for j in -reach..=reach {
                            for l in -z..=z {
                                sum += k.value(s * ((i * i + j * j + l * l) as f64).sqrt());
                            }
                        }
                    }
                    sum
                };
                // The particle on the site (a, b, c) of the fluid lattice, c = None: free z.
                let sites: &[(i64, i64, Option<i64>)] = if dims == 2 {
                    &[(0, 0, None), (0, 1, None), (1, 0, None), (2, 1, None)]
                } else {
                    &[
                        (0, 0, None),
                        (1, 0, None),
                        (0, 0, Some(0)),
                        (1, 0, Some(1)),
                        (0, 2, Some(0)),
                    ]
                };
                for &(a, b, c) in sites {
                    let (u, v) = ((a as f64 + 0.5) * s, (b as f64 + 0.5) * s);
                    let w = c.map(|c| (c as f64 + 0.5) * s);
                    let (mut sum_w, mut sum_g) = (0.0, 0.0);
                    let zr = if dims == 3 { reach } else { 0 };
                    for i in 0..=reach {
                        for j in 0..=reach {
                            for l in -zr..=zr {
                                let x = (i as f64 + 0.5) * s - u;
                                let y = (j as f64 + 0.5) * s - v;
                                let z = match (dims, w) {
                                    (2, _) => 0.0,
                                    (_, Some(w)) if l >= 0 => (l as f64 + 0.5) * s - w,
                                    (_, Some(_)) => continue,
                                    _ => l as f64 * s,
                                };
                                let d = (x * x + y * y + z * z).sqrt();
                                sum_w += k.value(d);
                                if d > 0.0 {
                                    sum_g += -k.derivative(d) * x / d * vol;
                                }
                            }
                        }
                    }
                    // As the solver takes them: nothing from a face one support away.
                    let inside = |x: f64| if x < r { f.completeness(x) } else { 1.0 };
                    let mut gamma = inside(u) + inside(v) - 1.0 + e.edge_completeness(u, v);
                    let mut grad = f.plane(u) - e.edge(u, v);
                    if let Some(w) = w {
                        gamma +=
                            inside(w) - 1.0 + e.edge_completeness(u, w) + e.edge_completeness(v, w)
                                - e.corner_completeness(u, v, w);
                        grad += -e.edge(u, w) + e.corner(u, v, w);
                    }
                    let scale = f.plane(0.0);
                    let (dg, dgrad) = ((gamma - sum_w / full).abs(), (grad - sum_g).abs() / scale);
                    assert!(
                        dg < tol.max(1e-12) && dgrad < tol,
                        "κ {kappa} {dims}-D site ({a}, {b}, {c:?}): γ {gamma:.9} vs {:.9}, \
                         ∇γ_x {grad:.9} vs {sum_g:.9}",
                        sum_w / full
                    );
                }
            }
        }
    }
}
