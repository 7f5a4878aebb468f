//! Monaghan's repulsive wall in normal-distance form (Monaghan & Kos 1999; Monaghan 2005
//! §5.8): a fluid particle at distance d < 2h from the face is pushed back with
//!
//!   a = A (1 − q) / √q,  q = d / 2h,  A = 0.01 c0² / h,
//!
//! a continuous wall (the tangential factor of discrete wall particles is 1). No particles
//! beyond the face.

/// The acceleration's magnitude at distance `d` for strength `a` (A) and range `range`
/// (2h); q below 1e-6 counts as 1e-6.
pub fn acceleration(d: f64, a: f64, range: f64) -> f64 {
    let q = (d / range).max(1e-6);
    a * (1.0 - q) / q.sqrt()
}

#[cfg(test)]
mod tests {
    /// Zero at its range, positive inside, and A (1 − q)/√q at q = 1/4: 1.5 A.
    #[test]
    fn vanishes_at_its_range_and_follows_its_formula() {
        let (a, range) = (2.0, 1e-2);
        assert_eq!(super::acceleration(range, a, range), 0.0);
        assert!((super::acceleration(0.25 * range, a, range) - 1.5 * a).abs() < 1e-12);
        assert!(super::acceleration(0.0, a, range).is_finite());
    }
}
