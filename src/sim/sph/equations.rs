//! The pair terms of the SPH equations (PHYSICS.md "Density", "Momentum", "Energy"), one
//! function per equation, each the contribution of neighbour b to particle a's rate. The
//! solver's `interactions` sums them over the neighbours; the volume-weighted interface
//! form and the Riemann terms are written beside them there.
//!
//! p̃ is the pressure the momentum equation takes (gauge p − p0, or absolute), p the
//! absolute pressure the energy equation takes; both over ρ² are passed in (`pa_m`,
//! `pb_m`; `pa_e`, `pb_e`), as the caller has them per particle.

use super::Vector;

/// Momentum (Eq. 68): the pair's part of dv_a/dt, −m_b (p̃_a/ρ_a² + p̃_b/ρ_b² + Π_ab) ∇_a W_ab.
pub fn momentum<const D: usize>(
    grad: &Vector<D>,
    mb: f64,
    pa_m: f64,
    pb_m: f64,
    pi: f64,
) -> Vector<D> {
    -(grad * (mb * (pa_m + pb_m + pi)))
}

/// Continuity (Eq. 64): the pair's part of dρ_a/dt, m_b v_ab · ∇_a W_ab.
pub fn continuity<const D: usize>(grad: &Vector<D>, mb: f64, vab: &Vector<D>) -> f64 {
    mb * vab.dot(grad)
}

/// Energy (Eq. 76): the pair's part of de_a/dt, ½ m_b (p_a/ρ_a² + p_b/ρ_b² + Π_ab) v_ab · ∇_a W_ab.
pub fn energy<const D: usize>(
    grad: &Vector<D>,
    mb: f64,
    pa_e: f64,
    pb_e: f64,
    pi: f64,
    vab: &Vector<D>,
) -> f64 {
    0.5 * mb * (pa_e + pb_e + pi) * vab.dot(grad)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: the pair sums' conservation properties. Measure: a's and b's terms of
    /// one pair, each from its own side (∇_b W_ba = −∇_a W_ab, v_ba = −v_ab). Tolerance:
    /// exact up to rounding (1e-15 relative).
    #[test]
    fn each_pair_conserves_momentum_and_energy() {
        let (ma, mb) = (1.2e-6, 0.8e-6);
        let grad = Vector::<2>::new(3.0e2, -1.5e2);
        let vab = Vector::<2>::new(0.01, -0.02);
        let (pa, pb, rhoa, rhob, p0) = (101_326.0, 101_324.5, 1.2041, 1.2040, 101_325.0);
        let pi = 1e-3;
        let (pa_m, pb_m) = ((pa - p0) / (rhoa * rhoa), (pb - p0) / (rhob * rhob));
        let (pa_e, pb_e) = (pa / (rhoa * rhoa), pb / (rhob * rhob));
        // Momentum: m_a dv_a + m_b dv_b = 0.
        let fa = momentum(&grad, mb, pa_m, pb_m, pi) * ma;
        let fb = momentum(&-grad, ma, pb_m, pa_m, pi) * mb;
        assert!((fa + fb).norm() <= 1e-15 * fa.norm(), "{fa} {fb}");
        // Energy: the pair's internal energy change m_a de_a + m_b de_b is the work the
        // pair force does, −f_a · v_ab (kinetic energy lost), so the total is kept.
        let ea = energy(&grad, mb, pa_e, pb_e, pi, &vab) * ma;
        let eb = energy(&-grad, ma, pb_e, pa_e, pi, &-vab) * mb;
        let work = -(momentum(&grad, mb, pa_e, pb_e, pi) * ma).dot(&vab);
        assert!(
            (ea + eb - work).abs() <= 1e-12 * work.abs(),
            "{ea} {eb} {work}"
        );
        // Continuity is symmetric: both densities change alike for equal masses.
        let da = continuity(&grad, mb, &vab);
        let db = continuity(&-grad, mb, &-vab);
        assert_eq!(da, db);
        assert!(da != 0.0);
    }
}
