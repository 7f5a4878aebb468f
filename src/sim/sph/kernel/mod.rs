//! Smoothing kernels W(r, h) and their radial derivatives (PHYSICS.md §2, Eq. 90–91, and
//! Wendland C2), normalised in 1, 2 and 3 dimensions.

mod integrals;

pub use integrals::{EdgeIntegrals, FaceIntegrals};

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

    /// A particle's variable smoothing length h = κ (m/ρ)^(1/d) (Eq. 92).
    #[inline(always)]
    pub fn variable_h(&self, kappa: f64, mass: f64, rho: f64) -> f64 {
        kappa * (mass / rho).powf(1.0 / self.dims as f64)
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
