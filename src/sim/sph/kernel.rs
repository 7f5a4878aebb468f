//! Smoothing kernels W(r, h) and their radial derivatives (PHYSICS.md §2, Eq. 90–91, and
//! Wendland C2), normalised in 1, 2 and 3 dimensions.

use crate::scene::KernelKind;
use std::f64::consts::PI;

/// A kernel of one kind, smoothing length and dimension, with its normalisation folded in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kernel {
    pub kind: KernelKind,
    pub smoothing_length: f64,
    pub dims: usize,
    /// σ_d / h^d (the factor in front of the shape function).
    norm: f64,
    /// σ_d alone, for other smoothing lengths (variable h).
    sigma: f64,
    inv_h: f64,
    support: f64,
}

/// exp(−9): the Gaussian's value at its truncation radius 3h.
const GAUSS_TAIL: f64 = 1.234_098_040_866_795_5e-4;

/// ∫ of (exp(−q²) − exp(−9)) over the ball |q| < 3 in d dimensions. The Gaussian is shifted
/// down by its value at 3h so it reaches zero continuously: truncating it with a jump makes
/// neighbours at exactly 3h (lattice points at kappa = 1, 1.5, 3) count or not by rounding.
fn gaussian_shifted_mass(dims: usize) -> f64 {
    let erf3 = 0.999_977_909_503_001_4;
    match dims {
        1 => PI.sqrt() * erf3 - 6.0 * GAUSS_TAIL,
        2 => PI * (1.0 - GAUSS_TAIL) - 9.0 * PI * GAUSS_TAIL,
        _ => PI.powf(1.5) * (erf3 - 6.0 / PI.sqrt() * GAUSS_TAIL) - 36.0 * PI * GAUSS_TAIL,
    }
}

impl Kernel {
    pub fn new(kind: KernelKind, smoothing_length: f64, dims: usize) -> Kernel {
        let h = smoothing_length;
        let hd = h.powi(dims as i32);
        let sigma = match (kind, dims) {
            (KernelKind::CubicSpline, 1) => 2.0 / 3.0,
            (KernelKind::CubicSpline, 2) => 10.0 / (7.0 * PI),
            (KernelKind::CubicSpline, _) => 1.0 / PI,
            (KernelKind::Gaussian, d) => 1.0 / gaussian_shifted_mass(d),
            (KernelKind::WendlandC2, 1) => 5.0 / 8.0,
            (KernelKind::WendlandC2, 2) => 7.0 / (4.0 * PI),
            (KernelKind::WendlandC2, _) => 21.0 / (16.0 * PI),
        };
        let support = match kind {
            KernelKind::Gaussian => 3.0 * h,
            _ => 2.0 * h,
        };
        Kernel {
            kind,
            smoothing_length: h,
            dims,
            norm: sigma / hd,
            sigma,
            inv_h: 1.0 / h,
            support,
        }
    }

    /// Radius beyond which W = 0, m.
    pub fn support(&self) -> f64 {
        self.support
    }

    /// The normalisation σ / h^D.
    pub fn norm(&self) -> f64 {
        self.norm
    }

    /// W(r).
    #[inline(always)]
    pub fn value(&self, r: f64) -> f64 {
        self.norm * self.shape(r * self.inv_h)
    }

    /// W(r) for smoothing length h (variable h, Eq. 92).
    #[inline(always)]
    pub fn value_at(&self, r: f64, h: f64) -> f64 {
        self.sigma / h.powi(self.dims as i32) * self.shape(r / h)
    }

    /// The support radius for smoothing length h.
    #[inline(always)]
    pub fn support_at(&self, h: f64) -> f64 {
        self.support * self.inv_h * h
    }

    /// The shape function of q = r/h (W without σ_d / h^d).
    #[inline(always)]
    fn shape(&self, q: f64) -> f64 {
        match self.kind {
            KernelKind::CubicSpline => {
                if q < 1.0 {
                    1.0 - 1.5 * q * q + 0.75 * q * q * q
                } else if q < 2.0 {
                    0.25 * (2.0 - q).powi(3)
                } else {
                    0.0
                }
            }
            KernelKind::Gaussian => {
                if q < 3.0 {
                    (-q * q).exp() - GAUSS_TAIL
                } else {
                    0.0
                }
            }
            KernelKind::WendlandC2 => {
                if q < 2.0 {
                    let t = 1.0 - 0.5 * q;
                    if self.dims == 1 {
                        t * t * t * (1.5 * q + 1.0)
                    } else {
                        t * t * t * t * (2.0 * q + 1.0)
                    }
                } else {
                    0.0
                }
            }
        }
    }

    /// dW/dr at r; the gradient ∇_a W_ab is dW/dr · r_ab / |r_ab|.
    #[inline(always)]
    pub fn derivative(&self, r: f64) -> f64 {
        self.norm * self.inv_h * self.shape_derivative(r * self.inv_h)
    }

    /// dW/dr at r for smoothing length h (variable h, Eq. 92).
    #[inline(always)]
    pub fn derivative_at(&self, r: f64, h: f64) -> f64 {
        self.sigma / h.powi(self.dims as i32 + 1) * self.shape_derivative(r / h)
    }

    /// d(shape)/dq.
    #[inline(always)]
    fn shape_derivative(&self, q: f64) -> f64 {
        match self.kind {
            KernelKind::CubicSpline => {
                if q < 1.0 {
                    -3.0 * q + 2.25 * q * q
                } else if q < 2.0 {
                    -0.75 * (2.0 - q) * (2.0 - q)
                } else {
                    0.0
                }
            }
            KernelKind::Gaussian => {
                if q < 3.0 {
                    -2.0 * q * (-q * q).exp()
                } else {
                    0.0
                }
            }
            KernelKind::WendlandC2 => {
                if q < 2.0 {
                    let t = 1.0 - 0.5 * q;
                    if self.dims == 1 {
                        // d/dq [t³ (1.5q + 1)] = −1.5 t² (1.5q + 1) + 1.5 t³ = −3 q t²
                        -3.0 * q * t * t
                    } else {
                        // d/dq [t⁴ (2q + 1)] = −2 t³ (2q + 1) + 2 t⁴ = −5 q t³
                        -5.0 * q * t * t * t
                    }
                } else {
                    0.0
                }
            }
        }
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    const KINDS: [KernelKind; 3] = [
        KernelKind::CubicSpline,
        KernelKind::Gaussian,
        KernelKind::WendlandC2,
    ];

    /// ∫ W dV by the midpoint rule in shells: ∫₀^R W(r) S_d(r) dr, S_d the sphere's measure.
    fn integral(k: &Kernel) -> f64 {
        let n = 200_000;
        let dr = k.support() / n as f64;
        (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                let shell = match k.dims {
                    1 => 2.0,
                    2 => 2.0 * PI * r,
                    _ => 4.0 * PI * r * r,
                };
                k.value(r) * shell * dr
            })
            .sum()
    }

    /// Reference: a kernel integrates to 1 (PHYSICS.md §2). Measure: radial quadrature.
    /// Tolerance: 1e-6, in 1, 2 and 3 dimensions, for every kind.
    #[test]
    fn kernels_integrate_to_one() {
        for kind in KINDS {
            for dims in 1..=3 {
                let k = Kernel::new(kind, 0.013, dims);
                let s = integral(&k);
                assert!(
                    (s - 1.0).abs() < 1e-6,
                    "{kind:?} {dims}-D integrates to {s:.9}"
                );
            }
        }
    }

    /// Reference: central finite differences of W. Measure: max |dW/dr − FD| / max |dW/dr|
    /// over the support. Tolerance: 1e-6.
    #[test]
    fn derivatives_match_finite_differences() {
        for kind in KINDS {
            for dims in 1..=3 {
                let k = Kernel::new(kind, 0.5, dims);
                let (mut worst, mut scale) = (0.0f64, 0.0f64);
                let eps = 1e-6;
                for i in 1..400 {
                    let r = k.support() * i as f64 / 400.0;
                    if (r - k.support()).abs() < 2.0 * eps {
                        continue;
                    }
                    let fd = (k.value(r + eps) - k.value(r - eps)) / (2.0 * eps);
                    worst = worst.max((k.derivative(r) - fd).abs());
                    scale = scale.max(k.derivative(r).abs());
                }
                assert!(
                    worst / scale < 1e-6,
                    "{kind:?} {dims}-D: derivative off by {:.3e}",
                    worst / scale
                );
            }
        }
    }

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

    /// Reference: a kernel built for h itself. Measure: |value_at(r, h) − W_h(r)| and the
    /// same for the derivative, relative to W_h(0). Tolerance: 1e-12.
    #[test]
    fn kernels_at_another_smoothing_length_match_their_own() {
        for kind in KINDS {
            for dims in 1..=3 {
                let k = Kernel::new(kind, 0.01, dims);
                for h in [0.004, 0.01, 0.037] {
                    let own = Kernel::new(kind, h, dims);
                    assert!((k.support_at(h) - own.support()).abs() < 1e-15);
                    for i in 0..50 {
                        let r = own.support() * i as f64 / 49.0;
                        let scale = own.value(0.0);
                        assert!((k.value_at(r, h) - own.value(r)).abs() < 1e-12 * scale);
                        assert!(
                            (k.derivative_at(r, h) - own.derivative(r)).abs() < 1e-12 * scale / h
                        );
                    }
                }
            }
        }
    }
}
