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

/// Shock formation distance x̄ = 1 / (β ε k) of a plane wave of velocity amplitude u0 and
/// frequency f in a gas with γ and sound speed c0: β = (γ+1)/2, ε = u0/c0, k = 2πf/c0.
pub fn shock_distance(gamma: f64, sound_speed: f64, u0: f64, frequency: f64) -> f64 {
    let beta = 0.5 * (gamma + 1.0);
    let eps = u0 / sound_speed;
    let k = 2.0 * std::f64::consts::PI * frequency / sound_speed;
    1.0 / (beta * eps * k)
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
