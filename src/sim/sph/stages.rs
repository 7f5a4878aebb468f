//! The stages of an SPH step, named once for both backends: what their stage timers count
//! and the keys of `sphonic bench`'s `stage_ms_per_step`.
//!
//! A scene's `StagePlan`, derived once from its model, lists the stages of its step in the
//! order both backends run them: `Density` (summation density only), `Walls`,
//! `Interactions`, `TimeStep` (a CFL time step only), `Leapfrog`, `Health`, `Neighbours`,
//! `Staggered` (the staggered integrator's second pass: walls, interactions at the
//! half-step velocity, ρ and e to t + dt), `Sponge` (absorbing faces' damping zones only)
//! and `Probes`. Each backend records every stage of
//! the plan; a stage a backend folds into another does nothing of its own: sph-gpu checks
//! the state inside `Leapfrog` (so its `Health` is empty) and refreshes the walls only where
//! there are Adami wall particles (mirror images read their sources directly), and sph-cpu
//! samples the probes only when the run asks (its `Probes` is empty), where sph-gpu samples
//! them on the device at every step.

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
    Staggered,
    Sponge,
    Probes,
}

impl Stage {
    /// Every stage, in the order a step runs them and `stage_ms_per_step` lists them.
    pub const ALL: [Stage; 10] = [
        Stage::Density,
        Stage::Walls,
        Stage::Interactions,
        Stage::TimeStep,
        Stage::Leapfrog,
        Stage::Health,
        Stage::Neighbours,
        Stage::Staggered,
        Stage::Sponge,
        Stage::Probes,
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
            Stage::Sponge => "sponge",
        }
    }

    /// Its place in `ALL`.
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// The stages of one step of a scene, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StagePlan {
    stages: [Stage; Stage::ALL.len()],
    len: usize,
}

impl StagePlan {
    /// The plan of a scene with summation density (else continuity), a CFL time step (else
    /// a fixed one), the staggered integrator (else the thesis' predictor) and damping zones
    /// (absorbing faces).
    pub fn of(summation: bool, cfl_dt: bool, staggered: bool, sponge: bool) -> StagePlan {
        let mut plan = StagePlan {
            stages: Stage::ALL,
            len: 0,
        };
        for stage in Stage::ALL {
            let runs = match stage {
                Stage::Density => summation,
                Stage::TimeStep => cfl_dt,
                Stage::Staggered => staggered,
                Stage::Sponge => sponge,
                _ => true,
            };
            if runs {
                plan.stages[plan.len] = stage;
                plan.len += 1;
            }
        }
        plan
    }

    /// The stages, in the order a step runs them.
    pub fn stages(&self) -> &[Stage] {
        &self.stages[..self.len]
    }

    /// Whether a step runs `stage`.
    pub fn has(&self, stage: Stage) -> bool {
        self.stages().contains(&stage)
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
    /// Neighbour pairs within the support summed over the fluid particles only (a
    /// fluid–fluid pair twice, a fluid–wall pair once): the count DualSPHysics reports.
    pub fluid_pairs_count: u64,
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

/// What the rate stages of a plan (`Density`, `Walls`, `Interactions`) give for a state,
/// per real particle (fluid, then boundary particles; mirror images not included): for
/// comparing the backends stage by stage (`SphSolver::stage_outputs`,
/// `GpuSph::stage_outputs`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageOutputs {
    /// Each particle's rest position, m: where it started (boundary particles move from
    /// it). The two backends order their fluid differently; this matches them.
    pub rest: Vec<[f64; 3]>,
    pub fluid: Vec<bool>,
    /// Density after stage `density` (the state's own under continuity), kg/m³.
    pub density: Vec<f64>,
    /// Stage `interactions`: acceleration, m/s², and the density and specific internal
    /// energy rates, kg/(m³ s) and J/(kg s).
    pub acceleration: Vec<[f64; 3]>,
    pub density_rate: Vec<f64>,
    pub energy_rate: Vec<f64>,
}

/// The stages that find a state's rates, in plan order.
pub const RATE_STAGES: [Stage; 3] = [Stage::Density, Stage::Walls, Stage::Interactions];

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
    fn a_plan_runs_what_the_model_needs_in_one_order() {
        use Stage::*;
        let full = StagePlan::of(true, true, true, true);
        assert_eq!(full.stages(), &Stage::ALL);
        let plain = StagePlan::of(false, false, false, false);
        assert_eq!(
            plain.stages(),
            &[Walls, Interactions, Leapfrog, Health, Neighbours, Probes]
        );
        assert!(!plain.has(Density) && !plain.has(TimeStep) && !plain.has(Staggered));
        assert!(!plain.has(Sponge));
        let staggered = StagePlan::of(false, true, true, false);
        assert_eq!(
            staggered.stages(),
            &[
                Walls,
                Interactions,
                TimeStep,
                Leapfrog,
                Health,
                Neighbours,
                Staggered,
                Probes
            ]
        );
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
