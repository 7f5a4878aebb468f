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

/// Steps `sim` three times to warm up (page in the arrays, spin up the thread pool), then
/// for at least `min_steps` and `min_seconds`: (timed steps, seconds).
fn time_steps(
    sim: &mut dyn Simulation,
    min_steps: u64,
    min_seconds: f64,
) -> Result<(u64, f64), String> {
    for _ in 0..3 {
        sim.step().map_err(|e| e.to_string())?;
    }
    let start = Instant::now();
    let mut steps = 0u64;
    while steps < min_steps || start.elapsed().as_secs_f64() < min_seconds {
        sim.step().map_err(|e| e.to_string())?;
        steps += 1;
    }
    Ok((steps, start.elapsed().as_secs_f64()))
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
    let (steps, seconds) = time_steps(&mut model, min_steps, min_seconds)?;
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

/// SPH throughput figures of one scene.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SphBench {
    pub scene: String,
    pub backend: &'static str,
    /// The device: "cpu (N threads)" or the GPU adapter with its driver.
    pub adapter: String,
    pub dims: usize,
    pub kernel: String,
    pub kappa: f64,
    pub particles: usize,
    pub fluid_particles: usize,
    pub steps: u64,
    pub seconds: f64,
    pub particle_steps_per_second: f64,
    /// Neighbour pairs evaluated per second (each pair counted from both sides, as the
    /// gather computes it).
    pub interactions_per_second: f64,
    pub giga_interactions_per_second: f64,
    pub neighbours_per_particle: f64,
    /// Fluid particles times steps per second (the figure DualSPHysics' step rate gives).
    pub fluid_particle_steps_per_second: f64,
    /// Neighbour pairs within the kernel's support per step per fluid particle, summed over
    /// the fluid only, as DualSPHysics counts them (sph-cpu; sph-gpu counts all pairs).
    pub fluid_pairs_per_fluid_particle: Option<f64>,
    /// Solver state per particle (sph-cpu), or device memory per particle (sph-gpu: every
    /// buffer of the run, grid and image buffers included, over all particles).
    pub bytes_per_particle: usize,
    /// Milliseconds per step in each stage: wall clock on sph-cpu, timestamp queries on
    /// sph-gpu (empty where the adapter has none inside compute passes).
    pub stage_ms_per_step: std::collections::BTreeMap<&'static str, f64>,
}

/// A cube (square, segment) of air holding about `particles` fluid particles at 1 cm
/// spacing, dynamic walls, a 10 Pa pressure pulse in the middle: the synthetic SPH benchmark.
pub fn sph_scene(dims: usize, particles: usize, kappa: f64) -> Result<Scene, String> {
    if !(1..=3).contains(&dims) {
        return Err(format!("--dims must be 1, 2 or 3, got {dims}"));
    }
    let n = ((particles as f64).powf(1.0 / dims as f64).round() as usize).max(4);
    let side = n as f64 * 0.01;
    let coords = |v: f64| format!("[{}]", vec![format!("{v}"); dims].join(", "));
    let text = format!(
        r#"
version = 1
name = "bench-sph-{dims}d-{total}"
method = "sph"
duration = 1e-3
[sph]
dims = {dims}
spacing = 0.01
kappa = {kappa}
domain = {{ min = {lo}, max = {hi} }}
walls = {{ default = "dynamic" }}
[[excitation]]
kind = "pressure-pulse"
center = {mid}
amplitude = 10.0
width = {width}
"#,
        total = n.pow(dims as u32),
        lo = coords(0.0),
        hi = coords(side),
        mid = coords(side / 2.0),
        width = side / 8.0,
    );
    Scene::parse(&text, Format::Toml).map_err(|e| e.to_string())
}

/// Steps an SPH scene on the CPU solver for at least `min_steps` and `min_seconds`.
pub fn bench_sph(scene: &Scene, min_steps: u64, min_seconds: f64) -> Result<SphBench, String> {
    let dims = scene
        .sph
        .as_ref()
        .ok_or("the scene is not an SPH scene")?
        .dims;
    match dims {
        1 => bench_sph_dims::<1>(scene, min_steps, min_seconds),
        2 => bench_sph_dims::<2>(scene, min_steps, min_seconds),
        _ => bench_sph_dims::<3>(scene, min_steps, min_seconds),
    }
}

fn bench_sph_dims<const D: usize>(
    scene: &Scene,
    min_steps: u64,
    min_seconds: f64,
) -> Result<SphBench, String> {
    use crate::sim::sph::{SphSolver, bytes_per_particle};
    let spec = scene.file.sph.as_ref().expect("SPH scene");
    let mut solver = SphSolver::<D>::new(scene);
    for _ in 0..2 {
        solver.step().map_err(|e| e.to_string())?;
    }
    let before = solver.stage_times().clone();
    let start = Instant::now();
    let mut steps = 0u64;
    while steps < min_steps || start.elapsed().as_secs_f64() < min_seconds {
        solver.step().map_err(|e| e.to_string())?;
        steps += 1;
    }
    let seconds = start.elapsed().as_secs_f64();
    let after = solver.stage_times();
    let counts = solver.particle_counts();
    let (particles, fluid) = (counts.all, counts.fluid);
    let interactions = (after.interactions_count - before.interactions_count) as f64;
    let fluid_pairs = (after.fluid_pairs_count - before.fluid_pairs_count) as f64;
    let stage_ms_per_step = after
        .ms_per_step_since(&before, steps)
        .into_iter()
        .collect();
    Ok(SphBench {
        scene: scene.name.clone(),
        backend: "sph-cpu",
        adapter: format!("cpu ({} threads)", rayon::current_num_threads()),
        dims: D,
        kernel: format!("{:?}", spec.kernel),
        kappa: spec.kappa,
        particles,
        fluid_particles: fluid,
        steps,
        seconds,
        particle_steps_per_second: particles as f64 * steps as f64 / seconds,
        interactions_per_second: interactions / seconds,
        giga_interactions_per_second: interactions / seconds / 1e9,
        neighbours_per_particle: interactions / (steps as f64 * particles as f64),
        fluid_particle_steps_per_second: fluid as f64 * steps as f64 / seconds,
        fluid_pairs_per_fluid_particle: Some(fluid_pairs / (steps as f64 * fluid.max(1) as f64)),
        bytes_per_particle: bytes_per_particle(D),
        stage_ms_per_step,
    })
}

/// Steps an SPH scene on the GPU solver (any adapter, software included) for at least
/// `min_steps` and `min_seconds`, after two warm-up steps.
pub fn bench_sph_gpu(scene: &Scene, min_steps: u64, min_seconds: f64) -> Result<SphBench, String> {
    use crate::sim::Simulation;
    use crate::sim::sph::gpu::{self, Formulation, GpuSph, device};
    let spec = scene
        .file
        .sph
        .as_ref()
        .ok_or("the scene is not an SPH scene")?;
    let gpu = device::acquire(true).map_err(|e| e.to_string())?;
    let mut solver = GpuSph::new(scene, gpu, Formulation::Perturbation)?;
    for _ in 0..2 {
        solver.step().map_err(|e| e.to_string())?;
    }
    let pairs_before = solver.pairs();
    let start = Instant::now();
    let mut steps = 0u64;
    // Steps in batches, as runs take them: one submission and one readback per batch.
    let mut frames = Vec::with_capacity(gpu::BATCH);
    while steps < min_steps || start.elapsed().as_secs_f64() < min_seconds {
        frames.clear();
        solver
            .advance(f64::INFINITY, gpu::BATCH, &mut frames)
            .map_err(|e| e.to_string())?;
        steps += frames.len() as u64;
    }
    let seconds = start.elapsed().as_secs_f64();
    let interactions = (solver.pairs() - pairs_before) as f64;
    // Then the stage breakdown from timestamp queries, in steps of their own (each waits
    // for its timestamps), where the adapter has them.
    let mut stage_ms_per_step = std::collections::BTreeMap::new();
    if solver.enable_stage_timing() {
        for _ in 0..steps.clamp(1, 50) {
            solver.step().map_err(|e| e.to_string())?;
        }
        stage_ms_per_step.extend(solver.stage_ms_per_step());
    }
    let info = solver.info();
    let counts = solver.particle_counts();
    let (particles, fluid) = (counts.all, counts.fluid);
    let (_, per_particle) = solver.device_bytes();
    Ok(SphBench {
        scene: scene.name.clone(),
        backend: "sph-gpu",
        adapter: solver.adapter(),
        dims: info.dims,
        kernel: format!("{:?}", spec.kernel),
        kappa: spec.kappa,
        particles,
        fluid_particles: fluid,
        steps,
        seconds,
        particle_steps_per_second: particles as f64 * steps as f64 / seconds,
        interactions_per_second: interactions / seconds,
        giga_interactions_per_second: interactions / seconds / 1e9,
        neighbours_per_particle: interactions / (steps as f64 * particles as f64),
        fluid_particle_steps_per_second: fluid as f64 * steps as f64 / seconds,
        fluid_pairs_per_fluid_particle: None,
        bytes_per_particle: per_particle.round() as usize,
        stage_ms_per_step,
    })
}

/// FDTD throughput figures of one grid.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FdtdBench {
    pub dims: usize,
    pub cells: usize,
    pub steps: u64,
    pub seconds: f64,
    pub cell_updates_per_second: f64,
    pub ns_per_cell_update: f64,
    /// Solver state per cell.
    pub bytes_per_cell: usize,
    /// Bytes a step streams per cell at the least (each array read once per pass that
    /// needs it, each written once): 8 (2 + dims) for the pressure pass, 24 per axis for the
    /// velocity pass.
    pub bytes_moved_per_cell_update: usize,
    /// cell_updates_per_second × bytes_moved_per_cell_update, GB/s.
    pub effective_gb_per_second: f64,
    /// A STREAM-like triad a = b + s c on this machine's threads, GB/s (24 B per element).
    pub triad_gb_per_second: f64,
    /// effective / triad: how much of the memory bandwidth FDTD uses.
    pub fraction_of_triad: f64,
}

/// An FDTD scene of about `cells` cells in `dims` dimensions (a cube of side n cells with
/// a pressure pulse), for benchmarking.
pub fn fdtd_scene(dims: usize, cells: usize) -> Result<Scene, String> {
    if !(1..=3).contains(&dims) {
        return Err(format!("--dims must be 1, 2 or 3, got {dims}"));
    }
    let n = ((cells as f64).powf(1.0 / dims as f64).round() as usize).max(4);
    let spacing = 1.0 / n as f64;
    let v = |x: f64| vec![x; dims];
    let text = serde_json::json!({
        "version": 1, "name": "bench-fdtd", "method": "fdtd", "duration": 1e-4,
        "fdtd": {"dims": dims, "spacing": spacing, "courant": 0.5,
                  "domain": {"min": v(0.0), "max": v(1.0)}},
        "excitation": [{"kind": "pressure-pulse", "center": v(0.5), "amplitude": 1.0, "width": 0.1}],
    })
    .to_string();
    Scene::parse(&text, Format::Json).map_err(|e| e.to_string())
}

/// GB/s of a = b + s c over arrays of 2^23 f64 (64 MiB each), best of five.
pub fn triad_bandwidth() -> f64 {
    use rayon::prelude::*;
    let n = 1 << 23;
    let (b, c) = (vec![1.0f64; n], vec![2.0f64; n]);
    let mut a = vec![0.0f64; n];
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        a.par_chunks_mut(1 << 14)
            .zip(b.par_chunks(1 << 14).zip(c.par_chunks(1 << 14)))
            .for_each(|(a, (b, c))| {
                for i in 0..a.len() {
                    a[i] = b[i] + 3.0 * c[i];
                }
            });
        best = best.min(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(&a);
    24.0 * n as f64 / best / 1e9
}

/// Steps an FDTD grid for at least `min_seconds` (and `min_steps`).
pub fn bench_fdtd(
    dims: usize,
    cells: usize,
    min_steps: u64,
    min_seconds: f64,
) -> Result<FdtdBench, String> {
    let scene = fdtd_scene(dims, cells)?;
    let mut solver = crate::sim::fdtd::Fdtd::new(&scene);
    let cells = solver.info().elements;
    let (steps, seconds) = time_steps(&mut solver, min_steps, min_seconds)?;
    let updates = steps as f64 * cells as f64;
    let rate = updates / seconds;
    let moved = 8 * (2 + dims) + 24 * dims;
    let triad = triad_bandwidth();
    let effective = rate * moved as f64 / 1e9;
    Ok(FdtdBench {
        dims,
        cells,
        steps,
        seconds,
        cell_updates_per_second: rate,
        ns_per_cell_update: 1e9 / rate,
        bytes_per_cell: crate::sim::fdtd::bytes_per_cell(dims),
        bytes_moved_per_cell_update: moved,
        effective_gb_per_second: effective,
        triad_gb_per_second: triad,
        fraction_of_triad: effective / triad,
    })
}
