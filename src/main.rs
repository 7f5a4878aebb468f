//! The `sphonic` command line: its arguments (DESIGN.md "CLI"); each command lives in `cli/`.
//!
//! Exit codes: 0 success; 1 usage or scene error; 3 the run diverged; 4 the run failed for a
//! reason outside the physics (a file could not be written); 130 cancelled with Ctrl-C.

mod cli;

use clap::{Parser, Subcommand, ValueEnum};
use sphonic::sim::Backend;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sphonic",
    version,
    about = "Simulate sound with particles and lumped masses"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log lines (standard error) as text, or as one JSON object per line for a log
    /// collector. SPHONIC_LOG sets the levels (`info`, `warn,sphonic::access=info`).
    #[arg(
        long,
        global = true,
        value_enum,
        env = "SPHONIC_LOG_FORMAT",
        default_value = "text"
    )]
    log_format: LogFormat,
}

/// `--log-format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum LogFormat {
    Text,
    Json,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Run a scene and record it as an MCAP file.
    Run {
        /// Scene file (TOML, or JSON with a .json extension), or the name of a bundled scene.
        scene: PathBuf,
        /// Output run file [default: <scene name>.mcap in the current directory].
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Solver implementation.
        #[arg(long, value_enum, default_value = "auto")]
        backend: Backend,
        /// No progress bar, even on a terminal.
        #[arg(long, short)]
        quiet: bool,
        /// Serve the run live to Foxglove (its WebSocket protocol) at this address, e.g.
        /// 127.0.0.1:8765: the run file's topics while the run goes.
        #[arg(long, value_name = "ADDR")]
        foxglove: Option<std::net::SocketAddr>,
        /// With --foxglove: wait up to this many seconds (in all) for a Foxglove client to
        /// connect before the run starts, and to subscribe to each channel before its first
        /// message, so that it sees the whole run (0: start at once).
        #[arg(
            long,
            value_name = "SECONDS",
            default_value_t = 0.0,
            requires = "foxglove"
        )]
        foxglove_wait: f64,
    },
    /// Validate a scene and estimate what running it costs.
    Check {
        scene: PathBuf,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
        /// Relative error to meet (overrides the scene's `accuracy.relative_error`): runs the
        /// candidate methods and dimensions at two spacings and picks the cheapest that meets it.
        #[arg(long)]
        target_error: Option<f64>,
        /// With a target: write the chosen scene (method, dimension, spacing) here as TOML.
        #[arg(long)]
        write_scene: Option<PathBuf>,
    },
    /// Say what a run file holds and what it measured.
    Report {
        run: PathBuf,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
        /// Also draw each probe's signal and spectrum and each line's pressure over
        /// position into this folder (SVG and PNG).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Also write each probe as a WAV file (mono, 32-bit float, pressure in Pa at the
        /// probe's sample rate) into this folder, to listen to a receiver.
        #[arg(long)]
        wav: Option<PathBuf>,
        /// With --wav: scale each file to a peak of 0.99 (the scale is printed).
        #[arg(long, requires = "wav")]
        normalize: bool,
    },
    /// Measure solver throughput.
    Bench {
        /// Method to benchmark.
        #[arg(long, value_enum, default_value = "lumped")]
        method: BenchMethod,
        /// SPH: benchmark this scene (file or bundled name) instead of a synthetic cube.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// SPH: solver implementation.
        #[arg(long, value_enum, default_value = "sph-cpu")]
        backend: Backend,
        /// SPH: dimension of the synthetic scene.
        #[arg(long, default_value_t = 3)]
        dims: usize,
        /// SPH: fluid particles of the synthetic scene (rounded to a cube).
        #[arg(long, default_value_t = 100_000)]
        particles: usize,
        /// SPH: h / spacing of the synthetic scene.
        #[arg(long, default_value_t = 1.3)]
        kappa: f64,
        /// FDTD: grid cells (rounded to a square or cube of `--dims`).
        #[arg(long, default_value_t = 8_000_000)]
        cells: usize,
        /// Lumped: number of masses.
        #[arg(long, default_value_t = 1_000_000)]
        masses: usize,
        /// Spring laws to measure (both by default).
        #[arg(long, value_delimiter = ',', default_value = "linear,adiabatic")]
        spring: Vec<String>,
        /// Least number of timed steps.
        #[arg(long, default_value_t = 20)]
        steps: u64,
        /// Least timed wall time per figure, s.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// Service: probe WebSockets open during the loaded runs (one never reads).
        #[arg(long, default_value_t = 50)]
        clients: usize,
        /// Service: runs with and without clients, alternating.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Queue: a PostgreSQL server to measure besides SQLite (its runs go to a schema of
        /// their own, sphonic_queue_bench, dropped and made afresh).
        #[arg(long, env = "SPHONIC_DATABASE", hide_env_values = true)]
        database: Option<String>,
        /// Queue: runs claimed per figure.
        #[arg(long, default_value_t = 2000)]
        runs: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run a scene many times and chart speed against accuracy (CSV, JSON, SVG and PNG).
    Study {
        #[command(subcommand)]
        study: Study,
    },
    /// Print the JSON Schema of the scene format (api/scene.schema.json).
    Schema,
    /// Run the HTTP service (API in api/openapi.yaml) until SIGTERM or Ctrl-C.
    Serve(Box<ServeArgs>),
    /// Take runs from a shared PostgreSQL store and run them, with no HTTP API (scale-out:
    /// docs/operations.md), until SIGTERM or Ctrl-C.
    Worker(Box<WorkerArgs>),
}

/// Which workers `sphonic serve` runs in its own process.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum ServeWorkers {
    /// The GPU worker and the CPU pool (the single-node default).
    All,
    /// None: an API node whose runs `sphonic worker` processes take (needs --database).
    None,
    /// Only the GPU worker.
    Gpu,
    /// Only the CPU pool.
    Cpu,
}

#[derive(clap::Args)]
pub(crate) struct WorkerArgs {
    /// The shared store: a PostgreSQL URL (postgres://user:password@host:5432/db).
    #[arg(long, env = "SPHONIC_DATABASE", hide_env_values = true)]
    database: String,
    /// Directory of the run files (runs/), the same one the API nodes serve from (a shared
    /// volume); with --store, where this worker spools the runs it records.
    #[arg(long, default_value = "sphonic-data")]
    data: PathBuf,
    /// A bucket for the run files, shared by every node: s3://bucket/prefix, gs://…, az://…
    /// Credentials, region and endpoint come from the environment (AWS_ACCESS_KEY_ID,
    /// AWS_SECRET_ACCESS_KEY, AWS_REGION, AWS_ENDPOINT_URL, AWS_ALLOW_HTTP;
    /// GOOGLE_SERVICE_ACCOUNT; AZURE_STORAGE_ACCOUNT_NAME, …) [default: DATA/runs].
    #[arg(long, env = "SPHONIC_STORE", value_name = "URL")]
    store: Option<String>,
    /// Bytes of each part of a run file's upload to --store while the run goes (bytes, or
    /// with K, M, G): S3 and GCS refuse parts under 5M but the last.
    #[arg(long, default_value = "8M", value_parser = byte_size)]
    store_part_size: u64,
    /// Where this worker serves the API, from which API nodes relay the probe streams of the
    /// runs it holds. Port 0 picks a free port.
    #[arg(long, default_value = "0.0.0.0:8081")]
    bind: std::net::SocketAddr,
    /// The URL API nodes reach --bind at [default: http://<bind address or host name>:<port>].
    #[arg(long, value_name = "URL")]
    advertise: Option<String>,
    /// The API's token: API nodes send it when they relay a stream (the same SPHONIC_TOKEN).
    #[arg(long, env = "SPHONIC_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// The API's tokens file (the same SPHONIC_TOKENS_FILE as the API nodes').
    #[arg(long, env = "SPHONIC_TOKENS_FILE", value_name = "FILE")]
    tokens_file: Option<PathBuf>,
    /// Run a GPU worker: SPH runs, one at a time (start one process per GPU).
    #[arg(long)]
    gpu: bool,
    /// Run this many CPU workers: lumped and FDTD runs.
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
    /// The GPU adapter, by part of its name (as SPHONIC_ADAPTER) [default: the best one].
    #[arg(long, requires = "gpu")]
    adapter: Option<String>,
    /// Seconds a claimed run stays held without a heartbeat before any node requeues it.
    #[arg(long, default_value_t = 30.0, value_parser = positive_seconds)]
    lease: f64,
    /// What SIGTERM does to running runs: stop them (they are requeued for another worker)
    /// or let them finish.
    #[arg(long, value_enum, default_value = "cancel")]
    on_shutdown: sphonic::service::OnShutdown,
    /// Disk space to keep free beyond a run's estimated file (bytes, or with K, M, G, T).
    #[arg(long, default_value = "256M", value_parser = byte_size)]
    min_free_disk: u64,
}

/// `--lease`: seconds, at least 0.1.
fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(d) if d.is_finite() && d >= 0.1 => Ok(d),
        _ => Err(format!("{s:?} is not a number of seconds ≥ 0.1")),
    }
}

#[derive(Subcommand)]
pub(crate) enum Study {
    /// Error against wall time and against spacing (with the fitted convergence order), and
    /// cost per step against size, for each backend at each spacing.
    WorkPrecision {
        /// Scene file or bundled scene name (SPH or FDTD).
        scene: PathBuf,
        /// Spacings to run at, m, comma-separated (kappa, CFL and Courant numbers held).
        #[arg(long, value_delimiter = ',', required = true)]
        resolutions: Vec<f64>,
        /// Backends, comma-separated; `fdtd` on an SPH scene runs its FDTD twin
        /// [default: the scene's own method].
        #[arg(long, value_enum, value_delimiter = ',')]
        backend: Vec<Backend>,
        /// `analytic` (a free-field pulse), `fdtd` (the scene's FDTD twin on a finer grid)
        /// or a run file's path [default: analytic where the scene has one, else fdtd].
        #[arg(long)]
        reference: Option<String>,
        /// Spacing of the FDTD reference, m [default: a quarter of the finest resolution,
        /// coarser if that grid would exceed 5e7 cells].
        #[arg(long)]
        reference_spacing: Option<f64>,
        /// Folder for work-precision.{csv,json} and the charts.
        #[arg(long)]
        out: PathBuf,
    },
    /// Error and wave speed against kappa = h / spacing (thesis Fig. 6.9/6.10), against the
    /// scene's analytic free-field pulse.
    Smoothing {
        /// SPH scene file or bundled scene name with one pulse excitation.
        scene: PathBuf,
        /// Kappas: FROM:TO:STEP or a comma-separated list.
        #[arg(long, default_value = "0.5:3:0.25")]
        kappa: String,
        /// sph-cpu or sph-gpu.
        #[arg(long, value_enum, default_value = "sph-cpu")]
        backend: Backend,
        /// Folder for smoothing.csv and the charts.
        #[arg(long)]
        out: PathBuf,
    },
    /// A grid of runs over one or two parameters, each classified stable, diverged (with
    /// cause and time) or inaccurate (error above --threshold), drawn as a map.
    Stability {
        /// Scene file or bundled scene name.
        scene: PathBuf,
        /// PATH=v1,v2,... or PATH=FROM:TO:STEP, a field of the scene (sph.cfl, sph.dt,
        /// sph.walls.default, fdtd.courant, excitation[0].amplitude, ...); once or twice.
        #[arg(long, required = true)]
        vary: Vec<String>,
        /// f64 (CPU), f32 (sph-gpu) or f32-naive (sph-gpu without perturbation variables).
        #[arg(long, value_enum, default_value = "f64")]
        precision: sphonic::analysis::stability::Precision,
        /// `analytic`, `fdtd` (each variant's FDTD twin at half its spacing), a run file,
        /// or `none` [default: analytic where the scene has one, else fdtd for SPH, else none].
        #[arg(long)]
        reference: Option<String>,
        /// Relative L2 error above which a run that ended is called inaccurate.
        #[arg(long, default_value_t = 0.1)]
        threshold: f64,
        /// Folder for stability.{csv,json} and the map.
        #[arg(long)]
        out: PathBuf,
    },
    /// The stability matrix for long acoustic runs: each variant on each dimension × wall
    /// model × excitation × level, for 20 transits or 50 periods, classified stable,
    /// diverged or inaccurate against its reference (docs/studies.md). The files are
    /// rewritten after every cell, so a stopped study keeps what it measured.
    Matrix {
        /// Dimensions, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        dims: Vec<usize>,
        /// Wall models, comma-separated [default: every particle model].
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "dynamic,mirror,mirror-corner,adami,first-principle-lattice-mirrored"
        )]
        walls: Vec<String>,
        /// Excitations, comma-separated: constant (a piston step), sine-1k, sine-5k, pulse.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "constant,sine-1k,sine-5k,pulse"
        )]
        excitations: Vec<String>,
        /// Levels, comma-separated: linear (1 Pa), loud (Mach 0.02).
        #[arg(long, value_delimiter = ',', default_value = "linear,loud")]
        levels: Vec<String>,
        /// Settings to compare, comma-separated, as for `study dispersion` (joined by +).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "none,staggered,staggered+delta-sph-antuono"
        )]
        variants: Vec<String>,
        /// Lattice spacing of every case, m (3.43 mm: 20 particles per wavelength at 5 kHz).
        #[arg(long, default_value_t = 0.00343)]
        spacing: f64,
        /// kappa = h / spacing.
        #[arg(long, default_value_t = 1.0)]
        kappa: f64,
        /// Tube transits of the constant piston and the pulse.
        #[arg(long, default_value_t = 20.0)]
        transits: f64,
        /// Periods of the sine pistons (20 to 50).
        #[arg(long, default_value_t = 50.0)]
        periods: f64,
        /// Relative L2 error of the sine near the piston above which a cell is inaccurate.
        #[arg(long, default_value_t = 0.1)]
        threshold: f64,
        /// sph-cpu or sph-gpu.
        #[arg(long, value_enum, default_value = "sph-cpu")]
        backend: Backend,
        /// Folder for matrix.{csv,json} and the maps.
        #[arg(long)]
        out: PathBuf,
    },
    /// Loss (dB per wavelength) and phase-speed error of a plane wave against particles per
    /// wavelength, for each stabilisation: the chart to pick a resolution from.
    Dispersion {
        /// Dimensions, comma-separated: 1 (a tube), 2 (a channel with free-slip sides).
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        dims: Vec<usize>,
        /// Particles per wavelength, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "5,10,20,40")]
        ppw: Vec<f64>,
        /// Settings to compare, comma-separated: none, staggered, absolute, variable-h,
        /// viscosity, delta-sph, delta-sph-antuono, riemann, riemann-limited, or several
        /// joined by + (each pins the thesis' predictor, gauge pressure and a fixed h unless
        /// it sets them); or defaults (the scene defaults, resolved per case).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "none,staggered,delta-sph,delta-sph-antuono,riemann"
        )]
        variants: Vec<String>,
        /// Drive frequency, Hz.
        #[arg(long, default_value_t = 2000.0)]
        frequency: f64,
        /// Piston velocity amplitude, m/s (0.01: 4.1 Pa, linear).
        #[arg(long, default_value_t = 0.01)]
        amplitude: f64,
        /// kappa = h / spacing.
        #[arg(long, default_value_t = 1.0)]
        kappa: f64,
        /// sph-cpu or sph-gpu.
        #[arg(long, value_enum, default_value = "sph-cpu")]
        backend: Backend,
        /// Folder for dispersion.{csv,json} and the charts.
        #[arg(long)]
        out: PathBuf,
    },
    /// A room's decay times from its receivers' impulse responses (Schroeder's backward
    /// integration, T20 and T30) against Sabine's and Eyring's formulas (FDTD rooms).
    Reverberation {
        /// Scene file or bundled scene name (its probes are the receivers).
        scene: PathBuf,
        /// Run the room again with every impedance face at these random-incidence
        /// absorptions, comma-separated (FDTD scenes).
        #[arg(long, value_delimiter = ',')]
        absorption: Vec<f64>,
        /// fdtd, sph-cpu or sph-gpu (the scene's method by default).
        #[arg(long, value_enum)]
        backend: Option<Backend>,
        /// Folder for reverberation.{csv,json} and the chart.
        #[arg(long)]
        out: PathBuf,
    },
    /// Reflection of absorbing faces against thickness, grading and incidence (relative to
    /// the bare wall's), against a domain too large to reflect: FDTD's layers (2-D) and
    /// impedance walls (against the plane-wave coefficient (Z cos θ − ρ0c0)/(Z cos θ +
    /// ρ0c0)), or with --method sph SPH's damping zones (1-D and 2-D).
    Absorbing {
        /// fdtd (layers and impedance walls) or sph (damping zones).
        #[arg(long, value_enum, default_value = "fdtd")]
        method: AbsorbingMethod,
        /// Dimensions of the SPH runs, comma-separated (sph only).
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        dims: Vec<usize>,
        /// Layer thicknesses in cells (FDTD) or lattice spacings (SPH), comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "2,5,10,20,40")]
        cells: Vec<usize>,
        /// Grading exponents of σ, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "2,3")]
        orders: Vec<f64>,
        /// Continuum round-trip reflections R0 the layer's σmax is set from, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "1e-4,1e-6")]
        reflections: Vec<f64>,
        /// Incidence angles of the layer runs, degrees, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "0,45")]
        angles: Vec<f64>,
        /// Normalised impedances Z/(ρ0c0) of the wall runs, comma-separated (none: skip);
        /// with --method sph, 1-D impedance faces on first-principle-lattice-mirrored walls.
        #[arg(long, value_delimiter = ',', default_value = "2,5,10")]
        zetas: Vec<f64>,
        /// Incidence angles of the wall runs, degrees, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "0,30,45,60")]
        wall_angles: Vec<f64>,
        /// Folder for absorbing.{csv,json} and the charts.
        #[arg(long)]
        out: PathBuf,
    },
}

/// What `sphonic study absorbing` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum AbsorbingMethod {
    Fdtd,
    Sph,
}

#[derive(clap::Args)]
pub(crate) struct ServeArgs {
    /// Address to listen on; loopback unless told otherwise. Port 0 picks a free port.
    #[arg(long, default_value = "127.0.0.1:8080")]
    bind: std::net::SocketAddr,
    /// Also serve every running run live to Foxglove (its WebSocket protocol) at this
    /// address, e.g. 127.0.0.1:8765: the run files' topics, channels tagged with the run id.
    /// The protocol has no authentication; keep it on loopback or a trusted network.
    #[arg(long, value_name = "ADDR")]
    foxglove: Option<std::net::SocketAddr>,
    /// Directory of the store (sphonic.db) and the run files (runs/).
    #[arg(long, default_value = "sphonic-data")]
    data: PathBuf,
    /// A PostgreSQL URL (postgres://user:password@host:5432/db) for the run store, shared
    /// with other API nodes and `sphonic worker` processes [default: DATA/sphonic.db].
    #[arg(long, env = "SPHONIC_DATABASE", hide_env_values = true)]
    database: Option<String>,
    /// A bucket for the run files, shared by every node: s3://bucket/prefix, gs://…, az://…
    /// Credentials, region and endpoint come from the environment (AWS_ACCESS_KEY_ID,
    /// AWS_SECRET_ACCESS_KEY, AWS_REGION, AWS_ENDPOINT_URL, AWS_ALLOW_HTTP;
    /// GOOGLE_SERVICE_ACCOUNT; AZURE_STORAGE_ACCOUNT_NAME, …) [default: DATA/runs].
    #[arg(long, env = "SPHONIC_STORE", value_name = "URL")]
    store: Option<String>,
    /// Bytes of each part of a run file's upload to --store while the run goes (bytes, or
    /// with K, M, G): S3 and GCS refuse parts under 5M but the last.
    #[arg(long, default_value = "8M", value_parser = byte_size)]
    store_part_size: u64,
    /// Which workers run in this process: `none` makes an API node only (with --database,
    /// `sphonic worker` processes take its runs).
    #[arg(long, value_enum, default_value = "all")]
    workers: ServeWorkers,
    /// Seconds a claimed run stays held without a heartbeat before any node requeues it
    /// (with --database).
    #[arg(long, default_value_t = 30.0, value_parser = positive_seconds)]
    lease: f64,
    /// With --database and workers: the URL other API nodes reach this one at, to relay
    /// the probe streams of the runs its workers hold [default: http://<bind address or
    /// host name>:<port>].
    #[arg(long, value_name = "URL")]
    advertise: Option<String>,
    /// Require `Authorization: Bearer <token>` on every request but /healthz, /readyz, the
    /// web page and the API document (the token is named `default`).
    #[arg(long, env = "SPHONIC_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Tokens with names, one `NAME SECRET` per line (`#` comments): any of them is taken,
    /// and each name has its own run quota (--max-queued-per-client).
    #[arg(long, env = "SPHONIC_TOKENS_FILE", value_name = "FILE")]
    tokens_file: Option<PathBuf>,
    /// Proxies (addresses or CIDR ranges, comma-separated) whose X-Forwarded-For header names
    /// the client: its address is then the run quota's key on a server without tokens, and
    /// the access log's client.
    #[arg(long, value_delimiter = ',', value_parser = cidr)]
    trusted_proxy: Vec<sphonic::service::auth::Cidr>,
    /// Host names the server answers to (the Host header, any port), comma-separated; `*`
    /// for any [default: localhost, 127.0.0.1 and ::1 on a loopback address, against DNS
    /// rebinding; any otherwise].
    #[arg(long, value_delimiter = ',')]
    allowed_hosts: Option<Vec<String>>,
    /// Web origins (scheme://host[:port]) whose pages may submit, cancel and read, besides
    /// the server's own, comma-separated.
    #[arg(long = "allow-origin", value_delimiter = ',')]
    allow_origin: Vec<String>,
    /// Web origins whose pages may only read (GET, WebSockets), comma-separated; `*` for
    /// any, `none` for none [default: https://app.foxglove.dev, which opens a run by URL].
    #[arg(long = "allow-read-origin", value_delimiter = ',')]
    allow_read_origin: Option<Vec<String>>,
    /// `/metrics` without the token (a Prometheus scraper that cannot send one); `/healthz`
    /// and `/readyz` are always open.
    #[arg(long)]
    open_metrics: bool,
    /// Retention: delete ended runs (record and run file) this many days after they ended
    /// (fractions allowed) [default: keep them].
    #[arg(long, value_parser = non_negative)]
    keep_days: Option<f64>,
    /// Retention: delete the earliest ended runs while the run files hold more than this
    /// (bytes, or with a K, M, G or T suffix: 20G) [default: no limit].
    #[arg(long, value_parser = byte_size)]
    max_disk: Option<u64>,
    /// CPU workers for lumped and FDTD runs [default: cores - 1, at least 1].
    #[arg(long)]
    cpu_workers: Option<usize>,
    /// What SIGTERM does to running runs: stop them (they are requeued at the next start)
    /// or let them finish.
    #[arg(long, value_enum, default_value = "cancel")]
    on_shutdown: sphonic::service::OnShutdown,
    /// Largest request body, bytes (a larger one gets 413 once read and discarded, up to 8
    /// times this or 8 MiB; beyond that at once, with the connection closed).
    #[arg(long, default_value_t = 1 << 20)]
    max_body_bytes: usize,
    /// Most SPH particles per scene.
    #[arg(long, default_value_t = 20_000_000)]
    max_particles: usize,
    /// Most lumped masses per scene.
    #[arg(long, default_value_t = 50_000_000)]
    max_masses: usize,
    /// Most FDTD grid cells per scene.
    #[arg(long, default_value_t = 200_000_000)]
    max_cells: usize,
    /// Most solver steps per scene.
    #[arg(long, default_value_t = 100_000_000)]
    max_steps: u64,
    /// Most probe samples per scene (held in memory while a run streams, ~150 B each).
    #[arg(long, default_value_t = 4_000_000)]
    max_probe_samples: u64,
    /// Most queued runs per client: per token name on a server with tokens, per address
    /// without.
    #[arg(long, default_value_t = 100)]
    max_queued_per_client: i64,
    /// Most open probe WebSockets.
    #[arg(long, default_value_t = 256)]
    max_websockets: usize,
    /// Largest estimated solver memory of one run (bytes, or with K, M, G, T) [default:
    /// 80 % of this machine's memory].
    #[arg(long, value_parser = byte_size)]
    max_run_memory: Option<u64>,
    /// Longest estimated wall time of one run, hours.
    #[arg(long, default_value_t = 24.0, value_parser = non_negative)]
    max_run_hours: f64,
    /// Largest estimated run file (uncompressed; bytes, or with K, M, G, T): a scene beyond
    /// it is refused as too large.
    #[arg(long, default_value = "1T", value_parser = byte_size)]
    max_run_file: u64,
    /// Most queued runs, all clients together.
    #[arg(long, default_value_t = 1000)]
    max_queued: i64,
    /// Disk space to keep free beyond a run's estimated file (bytes, or with K, M, G, T):
    /// a run that would eat into it is refused (507) or, queued, not started.
    #[arg(long, default_value = "256M", value_parser = byte_size)]
    min_free_disk: u64,
}

/// `--trusted-proxy`: an address or CIDR range.
fn cidr(s: &str) -> Result<sphonic::service::auth::Cidr, String> {
    sphonic::service::auth::Cidr::parse(s)
}

/// `--keep-days`, `--max-run-hours`: a finite number ≥ 0 (fractions allowed).
fn non_negative(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(d) if d.is_finite() && d >= 0.0 => Ok(d),
        _ => Err(format!(
            "{s:?} is not a number ≥ 0 (fractions allowed: 0.5)"
        )),
    }
}

/// `--max-disk`: bytes, or a number with a K, M, G or T suffix (powers of 1024).
fn byte_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (digits, scale) = match t.chars().last().map(|c| c.to_ascii_uppercase()) {
        Some('K') => (&t[..t.len() - 1], 1u64 << 10),
        Some('M') => (&t[..t.len() - 1], 1 << 20),
        Some('G') => (&t[..t.len() - 1], 1 << 30),
        Some('T') => (&t[..t.len() - 1], 1 << 40),
        _ => (t, 1),
    };
    match digits.trim().parse::<f64>() {
        Ok(n) if n.is_finite() && n >= 0.0 && n * (scale as f64) < u64::MAX as f64 => {
            Ok((n * scale as f64) as u64)
        }
        _ => Err(format!(
            "{s:?} is not a size: give bytes or a number with K, M, G or T (20G)"
        )),
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum BenchMethod {
    Lumped,
    Sph,
    /// Linear acoustics on a staggered grid: cell-updates/s against the memory bandwidth.
    Fdtd,
    /// The service: a run's steps/s with and without live probe clients.
    Service,
    /// The run store: claims per second with 1, 2 and 4 workers, on SQLite and (with
    /// --database) on PostgreSQL.
    Queue,
}

/// Gives the process a runtime directory when it has none: the Vulkan loader's window-system
/// probe (Mesa's Wayland WSI) prints "XDG_RUNTIME_DIR is invalid or not set" twice at every
/// adapter enumeration otherwise, which service logs and CI output showed at each run. A
/// private directory under the temporary one (mode 0700, as the XDG spec asks) stands in.
fn ensure_runtime_dir() {
    let valid = std::env::var_os("XDG_RUNTIME_DIR")
        .map(PathBuf::from)
        .is_some_and(|d| d.is_absolute() && d.is_dir());
    if valid {
        return;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt, MetadataExt};
        let uid = std::fs::metadata("/proc/self")
            .map(|m| m.uid())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!("sphonic-runtime-{uid}"));
        let made = std::fs::DirBuilder::new().mode(0o700).create(&dir);
        if made.is_ok() || dir.is_dir() {
            // SAFETY: called first in `main`, before any other thread exists.
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
    }
}

fn main() -> ExitCode {
    ensure_runtime_dir();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { cli::EXIT_USAGE } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    // Commands that only print end quietly when their reader goes away (`sphonic check |
    // head`), as Unix tools do, instead of panicking in println!. Not those that serve
    // sockets: a client's reset must not kill them.
    #[cfg(unix)]
    if matches!(
        cli.command,
        Command::Check { .. } | Command::Report { .. } | Command::Schema
    ) {
        // SAFETY: before any thread starts; resets one signal's disposition.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    // The service logs what it does; one-shot commands only warnings.
    let default_log = if matches!(cli.command, Command::Serve(_) | Command::Worker(_)) {
        "info"
    } else {
        "warn"
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("SPHONIC_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_log));
    let logger = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(filter);
    match cli.log_format {
        LogFormat::Text => logger.with_ansi(std::io::stderr().is_terminal()).init(),
        // Strings are JSON-escaped there; the span list would repeat every field.
        LogFormat::Json => logger
            .json()
            .flatten_event(true)
            .with_current_span(false)
            .with_span_list(false)
            .init(),
    }
    match cli.command {
        Command::Run {
            scene,
            output,
            backend,
            quiet,
            foxglove,
            foxglove_wait,
        } => cli::run::cmd_run(&scene, output, backend, quiet, foxglove, foxglove_wait),
        Command::Check {
            scene,
            json,
            target_error,
            write_scene,
        } => cli::check::cmd_check(&scene, json, target_error, write_scene.as_deref()),
        Command::Report {
            run,
            json,
            plot,
            wav,
            normalize,
        } => cli::report::cmd_report(&run, json, plot.as_deref(), wav.as_deref(), normalize),
        Command::Bench {
            method,
            scene,
            backend,
            dims,
            particles,
            kappa,
            cells,
            masses,
            spring,
            steps,
            seconds,
            clients,
            repeats,
            database,
            runs,
            json,
        } => match method {
            BenchMethod::Queue => {
                cli::bench::cmd_bench_queue(database.as_deref(), runs, repeats, json)
            }
            BenchMethod::Service => {
                cli::bench::cmd_bench_service(scene.as_deref(), clients, repeats, json)
            }
            BenchMethod::Lumped => {
                cli::bench::cmd_bench_lumped(masses, &spring, steps, seconds, json)
            }
            BenchMethod::Fdtd => cli::bench::cmd_bench_fdtd(dims, cells, steps, seconds, json),
            BenchMethod::Sph => {
                let source = match &scene {
                    Some(path) => cli::bench::SphBenchSource::Scene(path),
                    None => cli::bench::SphBenchSource::Synthetic {
                        dims,
                        particles,
                        kappa,
                    },
                };
                cli::bench::cmd_bench_sph(source, backend, steps, seconds, json)
            }
        },
        Command::Serve(args) => cli::serve::cmd_serve(*args),
        Command::Worker(args) => cli::serve::cmd_worker(*args),
        Command::Study { study } => cli::study::cmd_study(study),
        Command::Schema => {
            print!("{}", sphonic::scene::json_schema());
            ExitCode::SUCCESS
        }
    }
}
