//! `sphonic run`: one scene into an MCAP file, with a progress bar and a summary.

use super::{EXIT_CANCELLED, EXIT_DIVERGED, EXIT_FAILED, EXIT_USAGE, load_scene, singular};
use sphonic::run::{Outcome, RunOptions, RunSummary};
use sphonic::scene::Scene;
use sphonic::sim::{self, Backend};
use sphonic::sink::Sink;
use sphonic::sink::foxglove::FoxgloveLive;
use sphonic::sink::mcap::McapRecorder;
use sphonic::sink::progress::ProgressBarSink;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;

pub(crate) fn cmd_run(
    path: &Path,
    output: Option<PathBuf>,
    backend: Backend,
    quiet: bool,
    foxglove: Option<std::net::SocketAddr>,
    foxglove_wait: f64,
) -> ExitCode {
    let scene = match load_scene(path) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let mut solver = match sim::build(&scene, backend) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let out = output.unwrap_or_else(|| PathBuf::from(format!("{}.mcap", scene.name)));
    let recorder = match McapRecorder::create(&out) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_FAILED);
        }
    };
    let live = match foxglove.map(FoxgloveLive::start_blocking).transpose() {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_FAILED);
        }
    };
    let mut live_channels = None;
    if let Some(live) = &live {
        // Flushed: a script waiting for the address reads it at once.
        println!(
            "Foxglove live view: {} (Open connection → Foxglove WebSocket)",
            live.url()
        );
        let _ = std::io::Write::flush(&mut std::io::stdout());
        if !(foxglove_wait >= 0.0 && foxglove_wait.is_finite()) {
            eprintln!(
                "error: --foxglove-wait must be a number of seconds ≥ 0, not {foxglove_wait}"
            );
            return ExitCode::from(EXIT_USAGE);
        }
        let t0 = std::time::Instant::now();
        while live.clients() == 0 && t0.elapsed().as_secs_f64() < foxglove_wait {
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        let until = t0 + std::time::Duration::from_secs_f64(foxglove_wait);
        live_channels = Some(live.channels(&scene.name, (foxglove_wait > 0.0).then_some(until)));
    }
    let mut recorder = recorder.with_live(live_channels);
    let options = RunOptions::default();
    let cancel = options.cancel.clone();
    // Ctrl-C stops at the next step and still finishes the run file.
    let _ = ctrlc::set_handler(move || cancel.store(true, Ordering::Relaxed));
    let show_bar = !quiet && std::io::stderr().is_terminal();
    let mut bar = ProgressBarSink::new(&scene.name);
    let mut sinks: Vec<&mut dyn Sink> = vec![&mut recorder];
    if show_bar {
        sinks.push(&mut bar);
    }
    let summary = sphonic::run::run(&scene, solver.as_mut(), &mut sinks, &options);
    print_summary(&scene, &summary, &out);
    drop(recorder);
    if let Some(live) = live {
        live.stop_blocking();
    }
    match summary.outcome {
        Outcome::Succeeded => ExitCode::SUCCESS,
        Outcome::Diverged(_) => ExitCode::from(EXIT_DIVERGED),
        Outcome::Cancelled => ExitCode::from(EXIT_CANCELLED),
        Outcome::Failed { .. } => ExitCode::from(EXIT_FAILED),
    }
}

pub(crate) fn print_summary(scene: &Scene, s: &RunSummary, out: &Path) {
    let rate = if s.wall_seconds > 0.0 {
        s.steps as f64 / s.wall_seconds
    } else {
        0.0
    };
    println!(
        "{}: {} ({} {} on {}, {} {})",
        scene.name,
        s.outcome.name(),
        s.info.method,
        s.info.dims.to_string() + "-D",
        s.info.adapter,
        s.info.elements,
        s.info.element_name
    );
    println!(
        "  simulated {:.6e} of {:.6e} s in {} steps (dt {:.3e} s), wall {:.3} s, {:.3e} steps/s, {:.3e} {}-updates/s",
        s.sim_time,
        scene.duration(),
        s.steps,
        s.info.dt,
        s.wall_seconds,
        rate,
        rate * s.info.elements as f64,
        singular(s.info.element_name)
    );
    if let Some(h) = &s.health {
        // SPH's kinetic + internal energy above rest has a first-order term (p0 ΔV) that
        // walls, pistons and damping zones move without any sound: the acoustic energy
        // (kinetic + p'² V / 2 ρ0 c0²) is the figure a user compares over a run.
        match h.figures.iter().find(|(k, _)| *k == "acoustic_energy") {
            Some((_, acoustic)) => println!(
                "  last diagnostics: max |p'| {:.4e} Pa, acoustic energy {:.6e} J (kinetic + \
                 internal above rest {:.6e} J)",
                h.max_abs_pressure,
                acoustic,
                h.total_energy()
            ),
            None => println!(
                "  last diagnostics: max |p'| {:.4e} Pa, energy {:.6e} J",
                h.max_abs_pressure,
                h.total_energy()
            ),
        }
    }
    match &s.outcome {
        Outcome::Diverged(d) => println!("  {d}"),
        Outcome::Failed { error } => println!("  failed: {error}"),
        Outcome::Cancelled => println!("  cancelled at t = {:.6e} s", s.sim_time),
        Outcome::Succeeded => {}
    }
    println!(
        "  recorded {} probe samples, {} line frames, {} field snapshots into {}",
        s.probe_samples,
        s.line_frames,
        s.field_frames,
        out.display()
    );
}
