//! Numeric types and physical constants shared by every stage (PHYSICS.md §0).
//!
//! Solver code names `Real` rather than `f64` so that the precision is one switch.

/// The floating-point type of the CPU solvers (the reference precision).
pub type Real = f64;

/// Reference air at 20 °C (PHYSICS.md §0).
pub mod air {
    use super::Real;
    /// Ratio of specific heats of a diatomic gas.
    pub const GAMMA: Real = 1.4;
    /// Density at 20 °C, kg/m³.
    pub const DENSITY: Real = 1.204;
    /// Ambient pressure, Pa.
    pub const PRESSURE: Real = 101_325.0;
}

/// Speed of sound of an ideal gas, c = √(γ p / ρ).
pub fn ideal_gas_sound_speed(gamma: Real, pressure: Real, density: Real) -> Real {
    (gamma * pressure / density).sqrt()
}

/// `v / |v|`, also where |v|² would underflow or overflow (the components are scaled by
/// the largest first): a direction of any finite size. `None` for a vector that is all zero
/// or has a component that is not finite.
pub fn unit_vector(v: &[Real]) -> Option<Vec<Real>> {
    if v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let big = v.iter().fold(0.0, |m: Real, x| m.max(x.abs()));
    if big == 0.0 {
        return None;
    }
    let norm = v.iter().map(|x| (x / big).powi(2)).sum::<Real>().sqrt();
    Some(v.iter().map(|x| x / big / norm).collect())
}

/// Nanoseconds of simulated time, as MCAP log times use them.
pub fn seconds_to_ns(t: Real) -> u64 {
    if t <= 0.0 {
        0
    } else {
        (t * 1e9).round() as u64
    }
}

/// Shock formation distance x̄ = 1 / (β ε k) of a plane wave of velocity amplitude u0 and
/// frequency f in a gas with γ and sound speed c0: β = (γ+1)/2, ε = u0/c0, k = 2πf/c0.
pub fn shock_distance(gamma: Real, sound_speed: Real, u0: Real, frequency: Real) -> Real {
    let beta = 0.5 * (gamma + 1.0);
    let eps = u0 / sound_speed;
    let k = 2.0 * std::f64::consts::PI * frequency / sound_speed;
    1.0 / (beta * eps * k)
}

/// Random-incidence (Paris) absorption of a locally reacting wall of real normalised
/// impedance ζ = Z / (ρ0 c0): α = ∫ α(θ) sin 2θ dθ over 0..π/2 with
/// α(θ) = 4 ζ cos θ / (ζ cos θ + 1)², in closed form 8/ζ (1 + 1/(1+ζ) − 2 ln(1+ζ)/ζ).
/// Its largest value is 0.9512 at ζ = 1.5672.
pub fn paris_absorption(zeta: Real) -> Real {
    if zeta <= 0.0 {
        return 0.0;
    }
    if zeta < 1e-3 {
        // The closed form cancels; its series: 8 ζ/3 − 4 ζ² + ….
        return 8.0 * zeta / 3.0 - 4.0 * zeta * zeta;
    }
    8.0 / zeta * (1.0 + 1.0 / (1.0 + zeta) - 2.0 * (1.0 + zeta).ln() / zeta)
}

/// Plane-wave reflection coefficient of a locally reacting wall of real normalised impedance
/// ζ = Z / (ρ0 c0) at incidence cos θ: (ζ cos θ − 1) / (ζ cos θ + 1); 1 for a rigid wall
/// (ζ = ∞).
pub fn plane_wave_reflection(zeta: Real, cos_theta: Real) -> Real {
    if zeta.is_infinite() {
        return 1.0;
    }
    let z = zeta * cos_theta;
    (z - 1.0) / (z + 1.0)
}

/// Normalised impedance ζ at which `paris_absorption` peaks.
pub const PARIS_PEAK_ZETA: Real = 1.5672;

/// The normalised impedance ζ ≥ `PARIS_PEAK_ZETA` (the stiffer root, as real walls are)
/// whose random-incidence absorption is α; None unless 0 < α ≤ the peak 0.9512.
pub fn zeta_for_absorption(alpha: Real) -> Option<Real> {
    let peak = paris_absorption(PARIS_PEAK_ZETA);
    if !(alpha > 0.0 && alpha <= peak) {
        return None;
    }
    // α(ζ) falls monotonically past the peak: bisect on a bracket that holds α.
    let (mut lo, mut hi) = (PARIS_PEAK_ZETA, PARIS_PEAK_ZETA);
    while paris_absorption(hi) > alpha {
        hi *= 2.0;
        if hi > 1e12 {
            return None;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if paris_absorption(mid) > alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Bytes in kB, MB or GB (powers of 1000), two decimals.
pub fn human_bytes(b: u64) -> String {
    let b = b as f64;
    if b >= 1e9 {
        format!("{:.2} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.2} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.2} kB", b / 1e3)
    } else {
        format!("{b} B")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: the unit vector by hand (a (3, 4) direction is (0.6, 0.8), whatever its
    /// size). Measure: `unit_vector` at sizes where |v|² underflows (1e-200) or overflows
    /// (1e200), down to the smallest subnormal, and what it refuses. Tolerance: 1e-15.
    #[test]
    fn a_unit_vector_of_any_finite_size() {
        for scale in [1.0, 1e-200, 1e200, -3.2e-164, f64::MAX / 4.0, 5e-324] {
            let v = [3.0 * scale, 4.0 * scale];
            let Some(u) = unit_vector(&v) else {
                panic!("no unit vector for {v:?}");
            };
            let sign = scale.signum();
            let err = (u[0] - 0.6 * sign).abs().max((u[1] - 0.8 * sign).abs());
            println!("scale {scale:e}: unit {u:?}, error {err:e}");
            assert!(err <= 1e-15, "scale {scale:e}: {u:?}");
        }
        assert_eq!(unit_vector(&[-1e-300]), Some(vec![-1.0]));
        assert_eq!(unit_vector(&[0.0, -0.0]), None);
        assert_eq!(unit_vector(&[]), None);
        assert_eq!(unit_vector(&[1.0, f64::NAN]), None);
        assert_eq!(unit_vector(&[f64::INFINITY, 1.0]), None);
    }

    /// Reference: Paris' integral done numerically (Simpson, 2000 intervals) and Sabine's
    /// tabulated peak 0.951 at ζ ≈ 1.567. Measure: the closed form against it at five ζ,
    /// and the round trip α → ζ → α. Tolerance: 1e-9 and 1e-12.
    #[test]
    fn paris_absorption_matches_its_integral() {
        for zeta in [0.0005, 0.3, 1.5672, 4.0, 40.0] {
            let n = 2000;
            let f = |t: f64| {
                let c = t.cos();
                4.0 * zeta * c / (zeta * c + 1.0).powi(2) * (2.0 * t).sin()
            };
            let h = std::f64::consts::FRAC_PI_2 / n as f64;
            let mut sum = f(0.0) + f(std::f64::consts::FRAC_PI_2);
            for i in 1..n {
                sum += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
            }
            let numeric = sum * h / 3.0;
            let closed = paris_absorption(zeta);
            println!("ζ = {zeta}: closed form {closed:.10}, integral {numeric:.10}");
            assert!((closed - numeric).abs() < 1e-9);
        }
        assert!((paris_absorption(PARIS_PEAK_ZETA) - 0.9512).abs() < 1e-4);
        for alpha in [0.05, 0.1, 0.3, 0.5, 0.9] {
            let zeta = zeta_for_absorption(alpha).unwrap();
            assert!(zeta >= PARIS_PEAK_ZETA);
            assert!((paris_absorption(zeta) - alpha).abs() < 1e-12, "α {alpha}");
        }
        assert_eq!(zeta_for_absorption(0.96), None);
        assert_eq!(zeta_for_absorption(0.0), None);
    }

    #[test]
    fn air_sound_speed_is_343_2() {
        // Reference: PHYSICS.md §0 table, c0 ≈ 343.2 m/s.
        let c = ideal_gas_sound_speed(air::GAMMA, air::PRESSURE, air::DENSITY);
        assert!((c - 343.2).abs() < 0.1, "c0 = {c}");
    }
}
