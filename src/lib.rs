//! sphonic: sound simulated with particles and lumped masses.
//!
//! Modules in data-flow order (shared/DESIGN.md):
//!
//! 1. [`scene`]: scene files (TOML/JSON) → a validated [`scene::Scene`], in SI units.
//! 2. [`sim`]: `build(scene, backend)` → a [`sim::Simulation`]: the lumped mass model, or SPH
//!    on the CPU (`sim::sph`) or on a GPU (`sim::sph::gpu`, wgpu).
//! 3. [`run`]: the one time loop; owns the sample clock, health checks, progress, cancellation.
//! 4. [`sink`]: where output goes (MCAP recorder, live probe log, progress bar, memory).
//! 5. [`analysis`]: spectra, analytic references, run reports.
//! 6. [`service`]: the HTTP API, run queue, workers and live probe streams (the only async
//!    module).
//!
//! [`bench`] measures solver throughput; [`math`] holds the numeric types and constants.
//! Dependencies point down this list only.

pub mod analysis;
pub mod bench;
pub mod geometry;
pub mod math;
pub mod run;
pub mod scene;
pub mod service;
pub mod sim;
pub mod sink;
