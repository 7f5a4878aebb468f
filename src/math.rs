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

    #[test]
    fn air_sound_speed_is_343_2() {
        // Reference: PHYSICS.md §0 table, c0 ≈ 343.2 m/s.
        let c = ideal_gas_sound_speed(air::GAMMA, air::PRESSURE, air::DENSITY);
        assert!((c - 343.2).abs() < 0.1, "c0 = {c}");
    }
}
