//! The stages of an SPH step, named once for both backends: what their stage timers count
//! and the keys of `sphonic bench`'s `stage_ms_per_step`.
//!
//! Both backends run `Density` (summation density only), `Walls`, `Interactions`,
//! `TimeStep`, `Leapfrog`, `Neighbours` and `Staggered` (the staggered integrator's second
//! pass: walls, interactions at the half-step velocity, ρ and e to t + dt). sph-cpu refreshes
//! the walls before and again after summation density, and runs the divergence check as
//! `Health`; sph-gpu checks inside `Leapfrog`, and samples the probes on the device at every
//! step (`Probes`), where sph-cpu samples them only when the run asks.

/// One stage of a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Density,
    Walls,
    Interactions,
    TimeStep,
    Leapfrog,
    Health,
    Neighbours,
    Probes,
    Staggered,
}

impl Stage {
    /// Every stage, in the order `stage_ms_per_step` lists them.
    pub const ALL: [Stage; 9] = [
        Stage::Density,
        Stage::Walls,
        Stage::Interactions,
        Stage::TimeStep,
        Stage::Leapfrog,
        Stage::Health,
        Stage::Neighbours,
        Stage::Probes,
        Stage::Staggered,
    ];

    /// Its key in `sphonic bench`'s output.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Density => "density",
            Stage::Walls => "walls",
            Stage::Interactions => "interactions",
            Stage::TimeStep => "time_step",
            Stage::Leapfrog => "leapfrog",
            Stage::Health => "health",
            Stage::Neighbours => "neighbours",
            Stage::Probes => "probes",
            Stage::Staggered => "staggered",
        }
    }

    /// Its place in `ALL`.
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Wall time spent in each stage, summed since the solver was built, and the neighbour
/// pairs visited in `Interactions` (each pair counted from both sides).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageTimes {
    seconds: [f64; Stage::ALL.len()],
    /// Whether a stage has run at all (a stage the scene never runs is no key).
    ran: [bool; Stage::ALL.len()],
    pub interactions_count: u64,
}

impl StageTimes {
    /// Adds `seconds` to `stage`.
    pub fn add(&mut self, stage: Stage, seconds: f64) {
        self.seconds[stage.index()] += seconds;
        self.ran[stage.index()] = true;
    }

    /// Seconds in `stage` so far.
    pub fn seconds(&self, stage: Stage) -> f64 {
        self.seconds[stage.index()]
    }

    /// Milliseconds per step in each stage that ran, between `before` and `self`, over
    /// `steps` steps.
    pub fn ms_per_step_since(&self, before: &StageTimes, steps: u64) -> Vec<(&'static str, f64)> {
        Stage::ALL
            .iter()
            .filter(|s| self.ran[s.index()] && steps > 0)
            .map(|s| {
                let ms = (self.seconds(*s) - before.seconds(*s)) * 1e3 / steps as f64;
                (s.name(), ms)
            })
            .collect()
    }
}

/// Particles a solver holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParticleCounts {
    /// Fluid particles.
    pub fluid: usize,
    /// Fluid and boundary particles (mirror images not included).
    pub all: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stage_has_its_own_place_and_name() {
        for (i, s) in Stage::ALL.iter().enumerate() {
            assert_eq!(s.index(), i, "{s:?}");
        }
        let mut names: Vec<_> = Stage::ALL.iter().map(|s| s.name()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), Stage::ALL.len());
    }

    #[test]
    fn only_stages_that_ran_are_listed() {
        let before = StageTimes::default();
        let mut t = StageTimes::default();
        t.add(Stage::Interactions, 0.5);
        t.add(Stage::Leapfrog, 0.25);
        let ms = t.ms_per_step_since(&before, 10);
        assert_eq!(ms, vec![("interactions", 50.0), ("leapfrog", 25.0)]);
        assert!(t.ms_per_step_since(&before, 0).is_empty());
    }
}
