//! `sphonic bench`: solver throughput on synthetic scenes, with the machine it ran on.
//!
//! Times only solver steps (no recording), after a warm-up, so the figures compare solvers.
//! Machines here are shared and noisy: compare ratios measured in one run.

use crate::scene::{Format, Scene};
use crate::sim::Simulation;
use crate::sim::lumped::{BYTES_PER_MASS, LumpedModel};
use std::time::Instant;

/// The machine a benchmark ran on.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Machine {
    pub cpu: String,
    pub logical_cores: usize,
    pub threads: usize,
    pub os: String,
}

impl Machine {
    pub fn detect() -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            })
            .unwrap_or_else(|| std::env::consts::ARCH.to_string());
        Machine {
            cpu,
            logical_cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            threads: rayon::current_num_threads(),
            os: std::env::consts::OS.to_string(),
        }
    }
}

/// One benchmark figure set.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LumpedBench {
    pub spring: String,
    pub masses: usize,
    pub steps: u64,
    pub seconds: f64,
    pub mass_updates_per_second: f64,
    pub ns_per_mass_update: f64,
    pub bytes_per_mass: usize,
}

/// A lumped scene of `masses` masses with the given spring law, for benchmarking. Its
/// duration only bounds validation's work limit; the benchmark steps as long as it needs.
pub fn lumped_scene(masses: usize, spring: &str) -> Result<Scene, String> {
    let text = format!(
        r#"
version = 1
name = "bench-lumped"
method = "lumped"
duration = 1e-4
[tube]
length = 1.0
left = {{ kind = "closed" }}
right = {{ kind = "open" }}
[lumped]
masses = {masses}
spring = "{spring}"
courant = 0.5
[[excitation]]
kind = "triangle"
center = 0.5
width = 0.2
amplitude = 100.0
"#
    );
    Scene::parse(&text, Format::Toml).map_err(|e| e.to_string())
}

/// Steps a lumped model of `masses` masses for at least `min_seconds` (and `min_steps`).
pub fn bench_lumped(
    masses: usize,
    spring: &str,
    min_steps: u64,
    min_seconds: f64,
) -> Result<LumpedBench, String> {
    let scene = lumped_scene(masses, spring)?;
    let mut model = LumpedModel::new(&scene);
    // Warm-up: page in the arrays, spin up the thread pool.
    for _ in 0..3 {
        model.step().map_err(|e| e.to_string())?;
    }
    let start = Instant::now();
    let mut steps = 0u64;
    while steps < min_steps || start.elapsed().as_secs_f64() < min_seconds {
        model.step().map_err(|e| e.to_string())?;
        steps += 1;
    }
    let seconds = start.elapsed().as_secs_f64();
    let updates = steps as f64 * masses as f64;
    Ok(LumpedBench {
        spring: spring.to_string(),
        masses,
        steps,
        seconds,
        mass_updates_per_second: updates / seconds,
        ns_per_mass_update: seconds * 1e9 / updates,
        bytes_per_mass: BYTES_PER_MASS,
    })
}
