//! What a run reports to its sinks: its start, its progress, its diagnostics records and
//! its summary (`run::run` makes them; `run` re-exports them).

use crate::scene::Scene;
use crate::sim::{Divergence, Health, SimInfo};

/// How a run ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "state", rename_all = "kebab-case")]
pub enum Outcome {
    Succeeded,
    /// The solver left the range its method can represent.
    Diverged(Divergence),
    /// Stopped on request.
    Cancelled,
    /// Something outside the physics failed (a sink could not write).
    Failed {
        error: String,
    },
}

impl Outcome {
    pub fn name(&self) -> &'static str {
        match self {
            Outcome::Succeeded => "succeeded",
            Outcome::Diverged(_) => "diverged",
            Outcome::Cancelled => "cancelled",
            Outcome::Failed { .. } => "failed",
        }
    }
}

/// Where a run stands, for progress bars and job records.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Progress {
    /// Simulated time reached, s.
    pub sim_time: f64,
    /// Simulated time asked for, s.
    pub duration: f64,
    /// sim_time / duration, 0..=1.
    pub fraction: f64,
    pub steps: u64,
    pub steps_per_second: f64,
    /// Wall time so far, s.
    pub elapsed: f64,
    /// Estimated wall time left, s.
    pub eta: Option<f64>,
}

/// What the run did, given to every sink at the end.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunSummary {
    pub outcome: Outcome,
    pub info: SimInfo,
    pub steps: u64,
    /// Simulated time reached, s.
    pub sim_time: f64,
    pub wall_seconds: f64,
    /// Probe frames recorded.
    pub probe_samples: u64,
    pub line_frames: u64,
    /// Snapshots recorded on /field.
    pub field_frames: u64,
    /// Health at the last diagnostics record.
    pub health: Option<Health>,
}

/// What a sink learns at the start.
pub struct RunStart<'a> {
    pub scene: &'a Scene,
    pub info: &'a SimInfo,
}

/// One `/diagnostics` record.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Diagnostics {
    pub t: f64,
    pub step: u64,
    pub dt: f64,
    pub kinetic_energy: f64,
    pub stored_energy: f64,
    pub total_energy: f64,
    /// (E − E(0)) / max(|E(0)|, smallest positive), the drift of total energy.
    pub energy_drift: f64,
    pub mass: f64,
    pub max_abs_pressure: f64,
    pub steps_per_second: f64,
    #[serde(flatten)]
    pub figures: serde_json::Map<String, serde_json::Value>,
}
