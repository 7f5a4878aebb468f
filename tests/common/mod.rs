//! Helpers shared by the integration tests.
#![allow(dead_code)]

use sphonic::run::{RunOptions, RunSummary};
use sphonic::scene::{Format, Scene};
use sphonic::sim::{self, Backend};
use sphonic::sink::Sink;
use sphonic::sink::memory::MemorySink;
use std::path::PathBuf;

/// Path of a file in the repository.
pub fn repo(path: &str) -> PathBuf {
    // At run time first: a test binary copied to another machine (scripts/gpu-check) finds
    // the repository where it runs.
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .join(path)
}

/// Loads a bundled scene.
pub fn bundled(name: &str) -> Scene {
    Scene::load(&repo(&format!("scenes/{name}"))).unwrap_or_else(|e| panic!("{name}: {e}"))
}

pub fn parse(text: &str) -> Scene {
    Scene::parse(text, Format::Toml).unwrap_or_else(|e| panic!("test scene invalid: {e}\n{text}"))
}

/// Runs a scene to the end in memory.
pub fn run_in_memory(scene: &Scene) -> (MemorySink, RunSummary) {
    // The CPU reference for SPH: `auto` would take a hardware GPU where there is one.
    let backend = match scene.method() {
        sphonic::scene::Method::Sph => Backend::SphCpu,
        _ => Backend::Auto,
    };
    let mut solver = sim::build(scene, backend).expect("buildable");
    let mut sink = MemorySink::default();
    let summary = {
        let mut sinks: Vec<&mut dyn Sink> = vec![&mut sink];
        sphonic::run::run(scene, solver.as_mut(), &mut sinks, &RunOptions::default())
    };
    (sink, summary)
}

/// The sphonic binary built for these tests.
pub fn sphonic() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_sphonic"))
}
