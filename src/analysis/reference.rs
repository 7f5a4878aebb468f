//! Analytic references (PHYSICS.md §4): d'Alembert in a tube, Fubini's harmonics, Bessel J_n.

/// Bessel function of the first kind J_n(x), by its power series (accurate to ~1e-15 for
/// |x| ≤ 10, which covers Fubini's nσ for σ < 1 and the first dozen harmonics).
pub fn bessel_j(n: u32, x: f64) -> f64 {
    let half = 0.5 * x;
    // First term (x/2)^n / n!
    let mut term = (1..=n).fold(1.0, |acc, k| acc * half / k as f64);
    let mut sum = term;
    for k in 1..200u32 {
        term *= -half * half / (k as f64 * (k + n) as f64);
        sum += term;
        if term.abs() < 1e-17 * sum.abs() {
            break;
        }
    }
    sum
}

/// Fubini's amplitude of the n-th harmonic of a plane wave from a sinusoidal piston,
/// B_n = 2 J_n(nσ) / (nσ), at σ = x / x̄ < 1 (PHYSICS.md §4).
pub fn fubini_harmonic(n: u32, sigma: f64) -> f64 {
    let arg = n as f64 * sigma;
    2.0 * bessel_j(n, arg) / arg
}

/// Shock formation distance x̄ = 1/(β ε k) (`math::shock_distance`; validation uses it
/// too, below this module).
pub use crate::math::shock_distance;

/// The σ = x/x̄ at which Fubini's second harmonic has amplitude `b2` (B2 rises monotonically
/// over 0 < σ ≤ 1, to 0.353 at the shock), by bisection; `None` where no σ in (0, 1]
/// gives it. A measured B2 at distance x from the piston
/// then fits the shock formation distance x̄ = x / σ.
pub fn fubini_sigma_of_second_harmonic(b2: f64) -> Option<f64> {
    let (mut lo, mut hi) = (1e-9, 1.0);
    if !(b2 > fubini_harmonic(2, lo) && b2 <= fubini_harmonic(2, hi)) {
        return None;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if fubini_harmonic(2, mid) < b2 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Whether a tube's ends are both open (pressure node) or both closed (velocity node).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TubeEnds {
    OpenOpen,
    ClosedClosed,
}

/// Pressure p'(x, t) in a tube of length L with an initial pressure p_init(x) at rest:
/// d'Alembert's two half-height copies travelling apart at c, with the ends reflecting them
/// (inverted at open ends, upright at closed ones) through the 2L-periodic odd or even
/// extension of p_init.
pub fn dalembert_tube(
    p_init: &dyn Fn(f64) -> f64,
    length: f64,
    ends: TubeEnds,
    c: f64,
    x: f64,
    t: f64,
) -> f64 {
    let extended = |y: f64| {
        let period = 2.0 * length;
        let y = y.rem_euclid(period);
        if y <= length {
            p_init(y)
        } else {
            let mirrored = p_init(period - y);
            match ends {
                TubeEnds::OpenOpen => -mirrored,
                TubeEnds::ClosedClosed => mirrored,
            }
        }
    };
    0.5 * (extended(x - c * t) + extended(x + c * t))
}

/// Bessel J0(x) by the rational and asymptotic approximations of Hart et al. as given in
/// Numerical Recipes (absolute error about 1e-8 for all x).
pub fn bessel_j0(x: f64) -> f64 {
    let ax = x.abs();
    if ax < 8.0 {
        let y = x * x;
        let num = 57_568_490_574.0
            + y * (-13_362_590_354.0
                + y * (651_619_640.7
                    + y * (-11_214_424.18 + y * (77_392.330_17 + y * -184.905_245_6))));
        let den = 57_568_490_411.0
            + y * (1_029_532_985.0
                + y * (9_494_680.718 + y * (59_272.648_53 + y * (267.853_271_2 + y))));
        num / den
    } else {
        let z = 8.0 / ax;
        let y = z * z;
        let xx = ax - std::f64::consts::FRAC_PI_4;
        let p = 1.0
            + y * (-0.109_862_862_7e-2
                + y * (0.273_451_040_7e-4 + y * (-0.207_337_063_9e-5 + y * 0.209_388_721_1e-6)));
        let q = -0.156_249_999_5e-1
            + y * (0.143_048_876_5e-3
                + y * (-0.691_114_765_1e-5 + y * (0.762_109_516_1e-6 - y * 0.934_935_152e-7)));
        (std::f64::consts::FRAC_2_PI / ax).sqrt() * (xx.cos() * p - z * xx.sin() * q)
    }
}

/// Linear-acoustics pressure p′(r, t) in 2-D from the radial velocity pulse
/// v = A (r/w) exp(−r²/w²) r̂ at rest pressure (the `radial-pulse` excitation), free field:
/// p′ = −(ρ0 c A w³ / 4) ∫₀^∞ k² exp(−k² w² / 4) J0(k r) sin(c k t) dk (a Hankel transform of
/// p_t(0) = −ρ0 c² ∇·v), by Simpson's rule over k ≤ 14/w.
pub fn radial_pulse_2d(density: f64, c: f64, amplitude: f64, width: f64, r: f64, t: f64) -> f64 {
    let f = |k: f64| {
        k * k * (-k * k * width * width / 4.0).exp() * bessel_j0(k * r) * (c * k * t).sin()
    };
    -density * c * amplitude * width.powi(3) / 4.0 * simpson(f, 14.0 / width)
}

/// Linear-acoustics pressure p′(r, t) in 2-D from the pressure pulse p′ = A exp(−r²/w²) at
/// rest, free field: p′ = (A w² / 2) ∫₀^∞ k exp(−k² w² / 4) J0(k r) cos(c k t) dk.
pub fn pressure_pulse_2d(c: f64, amplitude: f64, width: f64, r: f64, t: f64) -> f64 {
    let f =
        |k: f64| k * (-k * k * width * width / 4.0).exp() * bessel_j0(k * r) * (c * k * t).cos();
    amplitude * width * width / 2.0 * simpson(f, 14.0 / width)
}

/// ∫₀^k_max f by Simpson's rule on 6000 intervals.
fn simpson(f: impl Fn(f64) -> f64, k_max: f64) -> f64 {
    let n = 6000; // even
    let h = k_max / n as f64;
    let mut sum = f(0.0) + f(k_max);
    for i in 1..n {
        sum += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    sum * h / 3.0
}

/// Linear-acoustics pressure p′(r, t) in 3-D from the radial velocity pulse
/// v = A (r/w) exp(−r²/w²) r̂ at rest pressure, free field. v = ∇φ with
/// φ0 = −(A w / 2) exp(−r²/w²); r φ is a sum of waves in r ± ct, so with ψ(s) = s φ0(s):
/// p′ = (ρ0 c / 2r) [ψ′(r − ct) − ψ′(r + ct)], ψ′(s) = −(A w / 2) exp(−s²/w²)(1 − 2 s²/w²),
/// and p′(0, t) = −ρ0 c ψ″(ct).
pub fn radial_pulse_3d(density: f64, c: f64, amplitude: f64, width: f64, r: f64, t: f64) -> f64 {
    let w2 = width * width;
    let dpsi = |s: f64| -0.5 * amplitude * width * (-s * s / w2).exp() * (1.0 - 2.0 * s * s / w2);
    if r < 1e-9 * width {
        let s = c * t;
        let ddpsi = amplitude * s / width * (-s * s / w2).exp() * (3.0 - 2.0 * s * s / w2);
        return -density * c * ddpsi;
    }
    density * c / (2.0 * r) * (dpsi(r - c * t) - dpsi(r + c * t))
}

/// Linear-acoustics pressure p′(r, t) in 3-D from the pressure pulse p′ = A exp(−r²/w²) at
/// rest, free field: r p′ = ½ [(r − ct) p0(r − ct) + (r + ct) p0(r + ct)].
pub fn pressure_pulse_3d(c: f64, amplitude: f64, width: f64, r: f64, t: f64) -> f64 {
    let w2 = width * width;
    let p0 = |s: f64| amplitude * (-s * s / w2).exp();
    if r < 1e-9 * width {
        let s = c * t;
        return p0(s) * (1.0 - 2.0 * s * s / w2);
    }
    let (a, b) = (r - c * t, r + c * t);
    0.5 * (a * p0(a) + b * p0(b)) / r
}

/// The free-field solution of one `radial-pulse` or `pressure-pulse` in 1, 2 or 3
/// dimensions (valid until the pulse's reflections from the walls reach the point).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeFieldPulse {
    pub dims: usize,
    /// true: radial velocity pulse; false: pressure pulse.
    pub radial: bool,
    pub center: [f64; 3],
    pub amplitude: f64,
    pub width: f64,
    pub density: f64,
    pub sound_speed: f64,
}

impl FreeFieldPulse {
    /// The scene's pulse, when it is the scene's only excitation and the medium is
    /// uniform; otherwise why there is no analytic solution.
    pub fn from_scene(scene: &crate::scene::Scene) -> Result<FreeFieldPulse, String> {
        use crate::scene::ExcitationSpec as E;
        let dims = match (&scene.sph, &scene.fdtd) {
            (Some(s), _) => s.dims,
            (_, Some(f)) => f.dims,
            _ => return Err("only SPH and FDTD scenes have a free-field pulse".into()),
        };
        let [e] = scene.file.excitation.as_slice() else {
            return Err(format!(
                "the analytic reference needs exactly one pulse excitation, the scene has {}",
                scene.file.excitation.len()
            ));
        };
        let (radial, center, amplitude, width) = match e {
            E::RadialPulse {
                center,
                amplitude,
                width,
            } => (true, center, amplitude, width),
            E::PressurePulse {
                center,
                amplitude,
                width,
            } => (false, center, amplitude, width),
            _ => return Err("the analytic reference knows radial-pulse and pressure-pulse".into()),
        };
        if scene.file.sph.as_ref().is_some_and(|s| s.piston.is_some())
            || scene.file.fdtd.as_ref().is_some_and(|s| s.piston.is_some())
        {
            return Err("a piston's wave has no free-field pulse solution".into());
        }
        Ok(FreeFieldPulse {
            dims,
            radial,
            center: crate::sim::probe::to3(&center.coords()),
            amplitude: *amplitude,
            width: *width,
            density: scene.medium.density,
            sound_speed: scene.medium.sound_speed,
        })
    }

    /// p′ at point x (3-D, unused coordinates ignored) and time t.
    pub fn pressure(&self, x: [f64; 3], t: f64) -> f64 {
        let r = (0..self.dims)
            .map(|d| (x[d] - self.center[d]).powi(2))
            .sum::<f64>()
            .sqrt();
        let (rho, c, a, w) = (self.density, self.sound_speed, self.amplitude, self.width);
        match (self.dims, self.radial) {
            (1, true) => {
                // Riemann invariants p′ ± ρ0 c u travel apart: p′ = (ρ0 c / 2)[v0(x − ct) − v0(x + ct)].
                let s = x[0] - self.center[0];
                let v0 = |y: f64| a * y / w * (-y * y / (w * w)).exp();
                0.5 * rho * c * (v0(s - c * t) - v0(s + c * t))
            }
            (1, false) => {
                let s = x[0] - self.center[0];
                let p0 = |y: f64| a * (-y * y / (w * w)).exp();
                0.5 * (p0(s - c * t) + p0(s + c * t))
            }
            (2, true) => radial_pulse_2d(rho, c, a, w, r, t),
            (2, false) => pressure_pulse_2d(c, a, w, r, t),
            (_, true) => radial_pulse_3d(rho, c, a, w, r, t),
            (_, false) => pressure_pulse_3d(c, a, w, r, t),
        }
    }

    /// When the earliest wall reflection can reach point x: (distance from the centre to
    /// the nearest face + that face to x − 3w) / c; the free field holds before it.
    pub fn valid_until(&self, x: [f64; 3], domain_min: [f64; 3], domain_max: [f64; 3]) -> f64 {
        let mut best = f64::INFINITY;
        for d in 0..self.dims {
            for wall in [domain_min[d], domain_max[d]] {
                // Path via the mirror image of the centre in this wall.
                let mut image = self.center;
                image[d] = 2.0 * wall - self.center[d];
                let r = (0..self.dims)
                    .map(|k| (x[k] - image[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                best = best.min(r);
            }
        }
        ((best - 3.0 * self.width) / self.sound_speed).max(0.0)
    }
}

/// One side of a Riemann problem: density, velocity, pressure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GasState {
    pub density: f64,
    pub velocity: f64,
    pub pressure: f64,
}

/// The exact solution of the 1-D Riemann problem for an ideal gas (Toro, ch. 4): the state
/// at (x, t) for a diaphragm at x0 between `left` and `right` removed at t = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiemannSolution {
    pub left: GasState,
    pub right: GasState,
    pub gamma: f64,
    /// Pressure and velocity between the two nonlinear waves.
    pub p_star: f64,
    pub u_star: f64,
}

impl RiemannSolution {
    pub fn new(left: GasState, right: GasState, gamma: f64) -> RiemannSolution {
        // f_K(p): velocity change across the wave facing side K (shock or rarefaction).
        let f = |p: f64, s: &GasState| -> f64 {
            if p > s.pressure {
                let a = 2.0 / ((gamma + 1.0) * s.density);
                let b = (gamma - 1.0) / (gamma + 1.0) * s.pressure;
                (p - s.pressure) * (a / (p + b)).sqrt()
            } else {
                let c = (gamma * s.pressure / s.density).sqrt();
                let e = (gamma - 1.0) / (2.0 * gamma);
                2.0 * c / (gamma - 1.0) * ((p / s.pressure).powf(e) - 1.0)
            }
        };
        // Newton (derivative by central differences) on f_L(p) + f_R(p) + u_R − u_L = 0.
        let g = |p: f64| f(p, &left) + f(p, &right) + right.velocity - left.velocity;
        let mut p = 0.5 * (left.pressure + right.pressure);
        for _ in 0..100 {
            let h = 1e-7 * p;
            let slope = ((g(p + h) - g(p - h)) / (2.0 * h)).max(1e-300);
            let next = (p - g(p) / slope).max(1e-12 * p);
            let converged = (next - p).abs() < 1e-14 * p;
            p = next;
            if converged {
                break;
            }
        }
        let u = 0.5 * (left.velocity + right.velocity) + 0.5 * (f(p, &right) - f(p, &left));
        RiemannSolution {
            left,
            right,
            gamma,
            p_star: p,
            u_star: u,
        }
    }

    /// Sod's shock tube (PHYSICS.md §4): ρ = 1, p = 1 left; ρ = 0.125, p = 0.1 right; at rest.
    pub fn sod(gamma: f64) -> RiemannSolution {
        RiemannSolution::new(
            GasState {
                density: 1.0,
                velocity: 0.0,
                pressure: 1.0,
            },
            GasState {
                density: 0.125,
                velocity: 0.0,
                pressure: 0.1,
            },
            gamma,
        )
    }

    /// (density, velocity, pressure) at x − x0 = xi · t, i.e. at speed xi = (x − x0) / t.
    pub fn sample(&self, xi: f64) -> GasState {
        let g = self.gamma;
        let (ps, us) = (self.p_star, self.u_star);
        let side = |s: &GasState, sign: f64| -> GasState {
            // sign = −1 for the left wave, +1 for the right one (mirror the formulas).
            let c = (g * s.pressure / s.density).sqrt();
            if ps > s.pressure {
                // Shock.
                let ratio = ps / s.pressure;
                let speed = s.velocity
                    + sign * c * ((g + 1.0) / (2.0 * g) * ratio + (g - 1.0) / (2.0 * g)).sqrt();
                if sign * (xi - speed) > 0.0 {
                    *s
                } else {
                    let gm = (g - 1.0) / (g + 1.0);
                    GasState {
                        density: s.density * (ratio + gm) / (gm * ratio + 1.0),
                        velocity: us,
                        pressure: ps,
                    }
                }
            } else {
                // Rarefaction.
                let c_star = c * (ps / s.pressure).powf((g - 1.0) / (2.0 * g));
                let head = s.velocity + sign * c;
                let tail = us + sign * c_star;
                if sign * (xi - head) > 0.0 {
                    *s
                } else if sign * (xi - tail) < 0.0 {
                    GasState {
                        density: s.density * (ps / s.pressure).powf(1.0 / g),
                        velocity: us,
                        pressure: ps,
                    }
                } else {
                    // Inside the fan.
                    let k = 2.0 / (g + 1.0);
                    let u = k * (-sign * c + 0.5 * (g - 1.0) * s.velocity + xi);
                    let cf = k * (c - sign * 0.5 * (g - 1.0) * (s.velocity - xi));
                    let rho = s.density * (cf / c).powf(2.0 / (g - 1.0));
                    GasState {
                        density: rho,
                        velocity: u,
                        pressure: s.pressure * (cf / c).powf(2.0 * g / (g - 1.0)),
                    }
                }
            }
        };
        if xi < us {
            side(&self.left, -1.0)
        } else {
            side(&self.right, 1.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: tabulated J_n (Abramowitz & Stegun table 9.1); tolerance 1e-9.
    #[test]
    fn bessel_matches_tables() {
        let cases = [
            (0, 1.0, 0.765_197_686_6),
            (1, 1.0, 0.440_050_585_7),
            (2, 1.0, 0.114_903_484_9),
            (3, 2.0, 0.128_943_249_5),
            (0, 5.0, -0.177_596_771_3),
        ];
        for (n, x, want) in cases {
            let got = bessel_j(n, x);
            assert!((got - want).abs() < 1e-9, "J_{n}({x}) = {got}, want {want}");
        }
    }

    #[test]
    fn fubini_first_harmonic_tends_to_one() {
        assert!((fubini_harmonic(1, 1e-6) - 1.0).abs() < 1e-9);
        // B2(σ = 0.5) = 2 J2(1) / 1 = 0.2298...
        assert!((fubini_harmonic(2, 0.5) - 2.0 * 0.114_903_484_9).abs() < 1e-9);
    }

    /// Reference: Fubini's B2 itself; the fit returns the σ it was given (1e-9), and refuses
    /// amplitudes no σ < 1 reaches.
    #[test]
    fn the_second_harmonic_fits_its_sigma() {
        for sigma in [0.01, 0.25, 0.5, 0.9] {
            let got = fubini_sigma_of_second_harmonic(fubini_harmonic(2, sigma)).unwrap();
            assert!((got - sigma).abs() < 1e-9, "σ {sigma}: fitted {got}");
        }
        assert_eq!(fubini_sigma_of_second_harmonic(0.36), None);
        assert_eq!(fubini_sigma_of_second_harmonic(-0.1), None);
    }

    /// Reference: tabulated J0 (Abramowitz & Stegun 9.1); tolerance 1e-7, both branches.
    #[test]
    fn bessel_j0_matches_tables_and_the_series() {
        for (x, want) in [
            (0.0, 1.0),
            (1.0, 0.765_197_686_6),
            (5.0, -0.177_596_771_3),
            (10.0, -0.245_935_764_5),
            (25.0, 0.096_266_783_8),
        ] {
            assert!(
                (bessel_j0(x) - want).abs() < 1e-7,
                "J0({x}) = {}",
                bessel_j0(x)
            );
        }
        for x in [0.5, 3.0, 7.9] {
            assert!((bessel_j0(x) - bessel_j(0, x)).abs() < 1e-7, "J0({x})");
        }
    }

    /// Reference: p′ ≈ t · p_t(0) = −2 ρ0 c² A t / w at the centre for small t.
    #[test]
    fn radial_pulse_starts_as_its_initial_divergence() {
        let (rho, c, a, w, t) = (1.2, 343.0, 0.01, 0.04, 1e-7);
        let p = radial_pulse_2d(rho, c, a, w, 0.0, t);
        let want = -2.0 * rho * c * c * a * t / w;
        assert!((p - want).abs() < 1e-3 * want.abs(), "{p} vs {want}");
    }

    /// Reference: the 3-D closed forms against their own limits: p′(r, 0) is the initial
    /// field (0 for the velocity pulse), p′(0, t) from the r → 0 branch matches r = 1e-6 w,
    /// and at early t the velocity pulse's p′_t = −ρ0 c² ∇·v(0) = −3 ρ0 c² A / w at r = 0.
    #[test]
    fn pulse_3d_closed_forms_hold_their_limits() {
        let (rho, c, a, w) = (1.2, 343.0, 0.01, 0.08);
        assert!(radial_pulse_3d(rho, c, a, w, 0.1, 0.0).abs() < 1e-15);
        let p0 = pressure_pulse_3d(c, 2.0, w, 0.05, 0.0);
        assert!((p0 - 2.0 * (-0.05f64.powi(2) / (w * w)).exp()).abs() < 1e-12);
        for t in [1e-5, 1e-4, 3e-4] {
            let near = radial_pulse_3d(rho, c, a, w, 1e-6 * w, t);
            let at = radial_pulse_3d(rho, c, a, w, 0.0, t);
            assert!(
                (near - at).abs() < 1e-6 * at.abs().max(1e-3),
                "{near} vs {at}"
            );
            let near = pressure_pulse_3d(c, 1.0, w, 1e-6 * w, t);
            let at = pressure_pulse_3d(c, 1.0, w, 0.0, t);
            assert!((near - at).abs() < 1e-6, "{near} vs {at}");
        }
        let t = 1e-8;
        let want = -3.0 * rho * c * c * a / w * t;
        let got = radial_pulse_3d(rho, c, a, w, 0.0, t);
        assert!((got - want).abs() < 1e-4 * want.abs(), "{got} vs {want}");
    }

    /// Reference: the 2-D Hankel integral of the pressure pulse at t = 0 is the pulse.
    #[test]
    fn pressure_pulse_2d_starts_as_the_pulse() {
        for r in [0.0, 0.02, 0.05] {
            let got = pressure_pulse_2d(343.0, 1.0, 0.04, r, 0.0);
            let want = (-(r * r) / 0.0016f64).exp();
            assert!((got - want).abs() < 1e-6, "r = {r}: {got} vs {want}");
        }
    }

    /// Reference: Toro's Table 4.2, test 1 (Sod): p* = 0.30313, u* = 0.92745; tolerance 1e-5.
    /// And the sampled profile at t = 0.25: the shock at x − x0 = 1.75216 t (Toro Table 4.3).
    #[test]
    fn sod_star_state_matches_toro() {
        let s = RiemannSolution::sod(1.4);
        assert!((s.p_star - 0.30313).abs() < 1e-5, "p* = {}", s.p_star);
        assert!((s.u_star - 0.92745).abs() < 1e-5, "u* = {}", s.u_star);
        assert_eq!(s.sample(1.76).density, 0.125);
        assert!(
            (s.sample(1.74).density - 0.26557).abs() < 1e-4,
            "{:?}",
            s.sample(1.74)
        );
        assert!(
            (s.sample(0.5).density - 0.42632).abs() < 1e-4,
            "{:?}",
            s.sample(0.5)
        );
        assert_eq!(s.sample(-1.2).density, 1.0);
        // Inside the fan: continuous between the head (−1.183) and the tail (−0.0703).
        let mid = s.sample(-0.6).density;
        assert!(mid < 1.0 && mid > 0.42632, "{mid}");
    }

    #[test]
    fn dalembert_splits_and_inverts_at_open_ends() {
        let tri = |x: f64| (1.0 - (x - 0.5).abs() / 0.1).max(0.0);
        // At t = 0 the initial profile.
        assert!((dalembert_tube(&tri, 1.0, TubeEnds::OpenOpen, 1.0, 0.5, 0.0) - 1.0).abs() < 1e-12);
        // After 0.3 s the halves sit at 0.2 and 0.8.
        assert!((dalembert_tube(&tri, 1.0, TubeEnds::OpenOpen, 1.0, 0.8, 0.3) - 0.5).abs() < 1e-12);
        // After 0.7 s the right half reflected off x = 1 and comes back inverted at 0.8.
        assert!((dalembert_tube(&tri, 1.0, TubeEnds::OpenOpen, 1.0, 0.8, 0.7) + 0.5).abs() < 1e-12);
        assert!(
            (dalembert_tube(&tri, 1.0, TubeEnds::ClosedClosed, 1.0, 0.8, 0.7) - 0.5).abs() < 1e-12
        );
    }
}
