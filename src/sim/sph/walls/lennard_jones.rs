//! A repulsive wall in Lennard-Jones form (thesis 4.7.2; Monaghan 1994), along the wall's
//! normal: a fluid particle at distance d < r0 from the wall is pushed back with
//!
//!   a = D [(r0/d)^12 − (r0/d)^4] / d,
//!
//! r0 half a spacing (where the fluid rests), D = c0². No particles stand beyond the face,
//! so the kernel's support is cut there (as at a free surface) until the force pushes back.
//! Faces use it (`WallModel::LennardJones`), and so do rigid bodies' surfaces.

/// The acceleration's magnitude at distance `d` (d below 1e-3 r0 counts as 1e-3 r0), for
/// range `r0` and strength `strength` (D).
pub fn acceleration(d: f64, r0: f64, strength: f64) -> f64 {
    let dd = d.max(1e-3 * r0);
    let q = r0 / dd;
    strength * (q.powi(12) - q.powi(4)) / dd
}

#[cfg(test)]
mod tests {
    /// Zero at r0 (the fluid's rest distance), repulsive inside it, growing as d^-13.
    #[test]
    fn repels_inside_its_range_and_rests_at_r0() {
        let (r0, c2) = (1e-3, 343.0f64 * 343.0);
        assert_eq!(super::acceleration(r0, r0, c2), 0.0);
        let near = super::acceleration(0.5 * r0, r0, c2);
        let nearer = super::acceleration(0.25 * r0, r0, c2);
        assert!(near > 0.0 && nearer > 1000.0 * near, "{near} {nearer}");
        assert!(super::acceleration(0.0, r0, c2).is_finite());
    }
}
