//! sphonic: sound simulated with particles and lumped masses.
//!
//! Modules in data-flow order (shared/DESIGN.md):
//!
//! 1. [`scene`]: scene files (TOML/JSON) → a validated [`scene::Scene`], in SI units.
//! 2. [`sim`]: `build(scene, backend)` → a [`sim::Simulation`]: the lumped mass model, FDTD,
//!    or SPH on the CPU (`sim::sph`) or on a GPU (`sim::sph::gpu`, wgpu).
//! 3. [`sink`]: where output goes (MCAP recorder, live probe log, progress bar, memory), and
//!    the records a run gives them (`sink::record`).
//! 4. [`run`]: the one time loop; owns the sample clock, health checks, progress, cancellation.
//! 5. [`bench`]: solver throughput, and the machine a figure was measured on.
//! 6. [`analysis`]: spectra, analytic references, run reports, studies, charts.
//! 7. [`service`]: the HTTP API, run queue, workers and live probe streams (the only async
//!    module).
//!
//! [`math`] (numeric types and constants) and [`geometry`] (shapes, meshes) sit below them
//! all. A module imports only from modules above it in this list (math, geometry, scene,
//! sim, sink, run, bench, analysis, service), never from one below: the solvers never see a
//! sink, the sinks never see the time loop, nothing but the service is async. The command
//! line (main.rs, cli/) sits on top.

pub mod analysis;
pub mod bench;
pub mod geometry;
pub mod math;
pub mod run;
pub mod scene;
pub mod service;
pub mod sim;
pub mod sink;
