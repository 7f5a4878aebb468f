//! `sphonic bench`: throughput of each method, and of the service.

use super::{EXIT_FAILED, EXIT_USAGE, load_scene};
use sphonic::bench::{Machine, bench_lumped};
use sphonic::sim::Backend;
use std::path::Path;
use std::process::ExitCode;

pub(crate) enum SphBenchSource<'a> {
    Scene(&'a Path),
    Synthetic {
        dims: usize,
        particles: usize,
        kappa: f64,
    },
}

pub(crate) fn cmd_bench_sph(
    source: SphBenchSource,
    backend: Backend,
    steps: u64,
    seconds: f64,
    json: bool,
) -> ExitCode {
    if !matches!(backend, Backend::SphCpu | Backend::SphGpu | Backend::Auto) {
        eprintln!(
            "error: --backend {} cannot run SPH; use sph-cpu or sph-gpu",
            backend.as_str()
        );
        return ExitCode::from(EXIT_USAGE);
    }
    let scene = match source {
        SphBenchSource::Scene(path) => match load_scene(path) {
            Ok(s) if s.sph.is_some() => s,
            Ok(s) => {
                eprintln!(
                    "error: {} is a {} scene; --method sph needs an SPH scene",
                    s.name,
                    s.method().as_str()
                );
                return ExitCode::from(EXIT_USAGE);
            }
            Err(code) => return code,
        },
        SphBenchSource::Synthetic {
            dims,
            particles,
            kappa,
        } => match sphonic::bench::sph_scene(dims, particles, kappa) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_USAGE);
            }
        },
    };
    let machine = Machine::detect();
    let result = if backend == Backend::SphGpu {
        sphonic::bench::bench_sph_gpu(&scene, steps, seconds)
    } else {
        sphonic::bench::bench_sph(&scene, steps, seconds)
    };
    let r = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: benchmark run failed: {e}");
            return ExitCode::from(EXIT_FAILED);
        }
    };
    if json {
        let v = serde_json::json!({ "method": "sph", "machine": machine, "result": r });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("serialisable")
        );
    } else {
        print_machine(&machine);
        println!("{} on {}", r.backend, r.adapter);
        println!(
            "{} ({}-D, {}, kappa {}): {} particles ({} fluid), {} steps in {:.3} s",
            r.scene, r.dims, r.kernel, r.kappa, r.particles, r.fluid_particles, r.steps, r.seconds
        );
        println!(
            "  {:.3e} particle-steps/s, {:.3e} interactions/s ({:.4} G/s), {:.1} neighbours/particle, {} bytes/particle",
            r.particle_steps_per_second,
            r.interactions_per_second,
            r.giga_interactions_per_second,
            r.neighbours_per_particle,
            r.bytes_per_particle
        );
        println!(
            "  fluid only: {:.3e} fluid particle-steps/s{}",
            r.fluid_particle_steps_per_second,
            r.fluid_pairs_per_fluid_particle
                .map_or(String::new(), |n| format!(
                    ", {n:.1} neighbour pairs within the support per fluid particle per step"
                ))
        );
        let stages: Vec<String> = r
            .stage_ms_per_step
            .iter()
            .map(|(k, v)| format!("{k} {v:.3}"))
            .collect();
        if !stages.is_empty() {
            println!("  ms per step: {}", stages.join(", "));
        }
    }
    ExitCode::SUCCESS
}

pub(crate) fn print_machine(machine: &Machine) {
    println!(
        "machine: {} ({} logical cores, {} rayon threads, {})",
        machine.cpu, machine.logical_cores, machine.threads, machine.os
    );
}

pub(crate) fn cmd_bench_service(
    scene: Option<&Path>,
    clients: usize,
    repeats: usize,
    json: bool,
) -> ExitCode {
    let scene = match load_scene(scene.unwrap_or(Path::new("lumped-open-tube"))) {
        Ok(s) => s,
        Err(code) => return code,
    };
    if repeats == 0 {
        eprintln!("error: --repeats must be at least 1");
        return ExitCode::from(EXIT_USAGE);
    }
    let machine = Machine::detect();
    let runtime = match sphonic::service::runtime() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::from(EXIT_FAILED);
        }
    };
    let r = match runtime.block_on(sphonic::service::bench::bench_live_clients(
        &scene, clients, repeats,
    )) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: service benchmark failed: {e:#}");
            return ExitCode::from(EXIT_FAILED);
        }
    };
    if json {
        let v = serde_json::json!({ "method": "service", "machine": machine, "result": r });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("serialisable")
        );
    } else {
        print_machine(&machine);
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.4e}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "service {}: {} steps, {} probe frames per run",
            r.scene, r.steps, r.frames
        );
        println!(
            "  no clients:        steps/s {}",
            fmt(&r.baseline_steps_per_second)
        );
        println!(
            "  {} clients ({} idle): steps/s {}",
            r.clients,
            r.idle_clients,
            fmt(&r.loaded_steps_per_second)
        );
        println!(
            "  ratio of medians (loaded / none): {:.3}; delivered {:?} samples, {:?} lagged notices",
            r.ratio, r.messages_delivered, r.lagged_notices
        );
    }
    ExitCode::SUCCESS
}

pub(crate) fn cmd_bench_fdtd(
    dims: usize,
    cells: usize,
    steps: u64,
    seconds: f64,
    json: bool,
) -> ExitCode {
    let machine = Machine::detect();
    let r = match sphonic::bench::bench_fdtd(dims, cells, steps, seconds) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    if json {
        let v = serde_json::json!({ "method": "fdtd", "machine": machine, "results": [r] });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("serialisable")
        );
    } else {
        print_machine(&machine);
        println!(
            "fdtd {}-D {} cells: {:.3e} cell-updates/s ({:.2} ns each), {} steps in {:.3} s, {} bytes/cell",
            r.dims,
            r.cells,
            r.cell_updates_per_second,
            r.ns_per_cell_update,
            r.steps,
            r.seconds,
            r.bytes_per_cell
        );
        println!(
            "  memory: {} B streamed per cell-update -> {:.2} GB/s effective; triad a = b + s c {:.2} GB/s: {:.0} % of it",
            r.bytes_moved_per_cell_update,
            r.effective_gb_per_second,
            r.triad_gb_per_second,
            100.0 * r.fraction_of_triad
        );
    }
    ExitCode::SUCCESS
}

pub(crate) fn cmd_bench_lumped(
    masses: usize,
    springs: &[String],
    steps: u64,
    seconds: f64,
    json: bool,
) -> ExitCode {
    if masses < 3 {
        eprintln!("error: --masses must be at least 3, got {masses}");
        return ExitCode::from(EXIT_USAGE);
    }
    let machine = Machine::detect();
    let mut results = Vec::new();
    for spring in springs {
        if spring != "linear" && spring != "adiabatic" {
            eprintln!("error: --spring: unknown spring law {spring:?}; use linear or adiabatic");
            return ExitCode::from(EXIT_USAGE);
        }
        match bench_lumped(masses, spring, steps, seconds) {
            Ok(r) => results.push(r),
            Err(e) => {
                eprintln!("error: benchmark diverged: {e}");
                return ExitCode::from(EXIT_FAILED);
            }
        }
    }
    if json {
        let v = serde_json::json!({ "method": "lumped", "machine": machine, "results": results });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("serialisable")
        );
    } else {
        print_machine(&machine);
        for r in &results {
            println!(
                "lumped {:<9} {} masses: {:.3e} mass-updates/s ({:.2} ns each), {} steps in {:.3} s, {} bytes/mass",
                r.spring,
                r.masses,
                r.mass_updates_per_second,
                r.ns_per_mass_update,
                r.steps,
                r.seconds,
                r.bytes_per_mass
            );
        }
    }
    ExitCode::SUCCESS
}

pub(crate) fn cmd_bench_queue(
    database: Option<&str>,
    runs: usize,
    repeats: usize,
    json: bool,
) -> ExitCode {
    if repeats == 0 || runs == 0 {
        eprintln!("error: --repeats and --runs must be at least 1");
        return ExitCode::from(EXIT_USAGE);
    }
    let machine = Machine::detect();
    let figures =
        match sphonic::service::queue_bench::bench_queue(database, &[1, 2, 4], runs, repeats) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("error: queue benchmark failed: {e:#}");
                return ExitCode::from(EXIT_FAILED);
            }
        };
    if json {
        let v = serde_json::json!({ "method": "queue", "machine": machine, "runs": runs,
            "result": figures });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("serialisable")
        );
        return ExitCode::SUCCESS;
    }
    print_machine(&machine);
    println!("claim + finish cycles per second ({runs} runs per figure, median of {repeats}):");
    for f in &figures {
        let all: Vec<String> = f
            .claims_per_second
            .iter()
            .map(|r| format!("{r:.0}"))
            .collect();
        println!(
            "  {:<8} {} worker(s): {:>8.0}/s  ({})",
            f.store,
            f.workers,
            f.median,
            all.join(", ")
        );
    }
    if database.is_none() {
        println!("  (PostgreSQL not measured: give --database postgres://…)");
    }
    ExitCode::SUCCESS
}
