//! The `sphonic` command line: run, check, report and bench scenes (DESIGN.md "CLI").
//!
//! Exit codes: 0 success; 1 usage or scene error; 3 the run diverged; 4 the run failed for a
//! reason outside the physics (a file could not be written); 130 cancelled with Ctrl-C.

use clap::{Parser, Subcommand, ValueEnum};
use sphonic::analysis::report::{RunFile, render};
use sphonic::bench::{Machine, bench_lumped};
use sphonic::run::{Outcome, RunOptions, RunSummary};
use sphonic::scene::{Scene, SceneError};
use sphonic::sim::{self, Backend};
use sphonic::sink::Sink;
use sphonic::sink::mcap::McapRecorder;
use sphonic::sink::progress::ProgressBarSink;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;

const EXIT_USAGE: u8 = 1;
const EXIT_DIVERGED: u8 = 3;
const EXIT_FAILED: u8 = 4;
const EXIT_CANCELLED: u8 = 130;

#[derive(Parser)]
#[command(
    name = "sphonic",
    version,
    about = "Simulate sound with particles and lumped masses"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
    Serve(ServeArgs),
}

#[derive(Subcommand)]
enum Study {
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
        /// Settings to compare, comma-separated: none, staggered, absolute, viscosity,
        /// delta-sph, delta-sph-antuono, riemann, riemann-limited, or several joined by +.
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
}

#[derive(clap::Args)]
struct ServeArgs {
    /// Address to listen on; loopback unless told otherwise. Port 0 picks a free port.
    #[arg(long, default_value = "127.0.0.1:8080")]
    bind: std::net::SocketAddr,
    /// Directory of the store (sphonic.db) and the run files (runs/).
    #[arg(long, default_value = "sphonic-data")]
    data: PathBuf,
    /// Require `Authorization: Bearer <token>` on every request.
    #[arg(long, env = "SPHONIC_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// CPU workers for lumped and FDTD runs [default: cores - 1, at least 1].
    #[arg(long)]
    cpu_workers: Option<usize>,
    /// What SIGTERM does to running runs: stop them (they are requeued at the next start)
    /// or let them finish.
    #[arg(long, value_enum, default_value = "cancel")]
    on_shutdown: sphonic::service::OnShutdown,
    /// Largest request body, bytes.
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
    /// Most queued runs per client address.
    #[arg(long, default_value_t = 100)]
    max_queued_per_client: i64,
    /// Most open probe WebSockets.
    #[arg(long, default_value_t = 256)]
    max_websockets: usize,
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchMethod {
    Lumped,
    Sph,
    /// Linear acoustics on a staggered grid: cell-updates/s against the memory bandwidth.
    Fdtd,
    /// The service: a run's steps/s with and without live probe clients.
    Service,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { EXIT_USAGE } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    // The service logs what it does; one-shot commands only warnings.
    let default_log = if matches!(cli.command, Command::Serve(_)) {
        "info"
    } else {
        "warn"
    };
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("SPHONIC_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_log)),
        )
        .init();
    match cli.command {
        Command::Run {
            scene,
            output,
            backend,
            quiet,
        } => cmd_run(&scene, output, backend, quiet),
        Command::Check {
            scene,
            json,
            target_error,
            write_scene,
        } => cmd_check(&scene, json, target_error, write_scene.as_deref()),
        Command::Report {
            run,
            json,
            plot,
            wav,
            normalize,
        } => cmd_report(&run, json, plot.as_deref(), wav.as_deref(), normalize),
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
            json,
        } => match method {
            BenchMethod::Service => cmd_bench_service(scene.as_deref(), clients, repeats, json),
            BenchMethod::Lumped => cmd_bench_lumped(masses, &spring, steps, seconds, json),
            BenchMethod::Fdtd => cmd_bench_fdtd(dims, cells, steps, seconds, json),
            BenchMethod::Sph => {
                let source = match &scene {
                    Some(path) => SphBenchSource::Scene(path),
                    None => SphBenchSource::Synthetic {
                        dims,
                        particles,
                        kappa,
                    },
                };
                cmd_bench_sph(source, backend, steps, seconds, json)
            }
        },
        Command::Serve(args) => cmd_serve(args),
        Command::Study { study } => cmd_study(study),
        Command::Schema => {
            print!("{}", sphonic::scene::json_schema());
            ExitCode::SUCCESS
        }
    }
}

fn cmd_study(study: Study) -> ExitCode {
    use sphonic::analysis::study::{self, ReferenceSpec};
    match study {
        Study::WorkPrecision {
            scene,
            resolutions,
            backend,
            reference,
            reference_spacing,
            out,
        } => {
            let scene = match load_scene(&scene) {
                Ok(s) => s,
                Err(code) => return code,
            };
            if let Some(bad) = resolutions.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
                eprintln!(
                    "error: --resolutions: every spacing must be a positive number of metres, got {bad}"
                );
                return ExitCode::from(EXIT_USAGE);
            }
            let backends = if backend.is_empty() {
                vec![Backend::Auto]
            } else {
                backend
            };
            let reference = match reference.as_deref() {
                Some("analytic") => ReferenceSpec::Analytic,
                Some("fdtd") => ReferenceSpec::Fdtd(reference_spacing),
                Some(path) => ReferenceSpec::File(PathBuf::from(path)),
                None => match ReferenceSpec::default_for(&scene) {
                    Some(ReferenceSpec::Analytic) => ReferenceSpec::Analytic,
                    _ => ReferenceSpec::Fdtd(reference_spacing),
                },
            };
            let kappa = scene.file.sph.as_ref().map(|s| s.kappa);
            eprintln!(
                "work-precision of {}: {} backend(s) × {} spacing(s)",
                scene.name,
                backends.len(),
                resolutions.len()
            );
            let result =
                study::work_precision(&scene.file, &resolutions, &backends, &reference, |p| {
                    eprintln!(
                        "  {:<8} spacing {:<8} {:>10} {:<9} {:>6} steps {:>9.3} s  error {}",
                        p.backend,
                        p.spacing,
                        p.elements,
                        p.element_name,
                        p.steps,
                        p.wall_seconds,
                        p.error
                            .map_or_else(|| p.outcome.clone(), |e| format!("{e:.4e}"))
                    );
                });
            let study = match result {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_USAGE);
                }
            };
            for f in &study.fits {
                println!(
                    "{}: convergence order {}, cost per step ∝ N^{}",
                    f.backend,
                    f.order.map_or("n/a".into(), |o| format!("{o:.3}")),
                    f.cost_exponent.map_or("n/a".into(), |x| format!("{x:.3}"))
                );
            }
            write_outputs(study.write(&out, kappa))
        }
        Study::Smoothing {
            scene,
            kappa,
            backend,
            out,
        } => {
            let scene = match load_scene(&scene) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let kappas = match study::parse_values(&kappa, "--kappa") {
                Ok(k) => k,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_USAGE);
                }
            };
            eprintln!(
                "smoothing study of {}: {} kappas on {}",
                scene.name,
                kappas.len(),
                backend.as_str()
            );
            let points = match study::smoothing(&scene.file, &kappas, backend, |p| {
                eprintln!(
                    "  kappa {:<5} {:>8.3} s  error {}  wave speed {}",
                    p.kappa,
                    p.wall_seconds,
                    p.error
                        .map_or_else(|| p.outcome.clone(), |e| format!("{e:.4e}")),
                    p.wave_speed_error
                        .map_or("n/a".into(), |e| format!("{:+.3} %", 100.0 * e))
                );
            }) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_USAGE);
                }
            };
            write_outputs(study::write_smoothing(&out, &scene.name, &points))
        }
        Study::Stability {
            scene,
            vary,
            precision,
            reference,
            threshold,
            out,
        } => {
            use sphonic::analysis::stability::{Axis, stability};
            let scene = match load_scene(&scene) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let axes = match vary
                .iter()
                .map(|v| Axis::parse(v))
                .collect::<Result<Vec<_>, _>>()
            {
                Ok(a) => a,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_USAGE);
                }
            };
            if !(threshold.is_finite() && threshold > 0.0) {
                eprintln!("error: --threshold must be a positive number, got {threshold}");
                return ExitCode::from(EXIT_USAGE);
            }
            let reference = match reference.as_deref() {
                Some("none") => None,
                Some("analytic") => Some(ReferenceSpec::Analytic),
                Some("fdtd") => Some(ReferenceSpec::Fdtd(None)),
                Some(path) => Some(ReferenceSpec::File(PathBuf::from(path))),
                None => ReferenceSpec::default_for(&scene),
            };
            let total: usize = axes.iter().map(|a| a.values.len()).product();
            eprintln!("stability study of {}: {total} runs", scene.name);
            let result = stability(
                &scene.file,
                &axes,
                precision,
                reference.as_ref(),
                threshold,
                |c| {
                    let vals: Vec<String> = c.values.iter().map(|v| v.to_string()).collect();
                    eprintln!(
                        "  [{}] {:<10} {}",
                        vals.join(", "),
                        c.class.name(),
                        c.detail
                    );
                },
            );
            match result {
                Ok(s) => write_outputs(s.write(&out)),
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(EXIT_USAGE)
                }
            }
        }
        Study::Dispersion {
            dims,
            ppw,
            variants,
            frequency,
            amplitude,
            kappa,
            backend,
            out,
        } => {
            use sphonic::analysis::dispersion::{DispersionCase, run_case, variant_lines, write};
            if let Some(e) = variants.iter().find_map(|v| variant_lines(v).err()) {
                eprintln!("error: --variants: {e}");
                return ExitCode::from(EXIT_USAGE);
            }
            if let Some(p) = ppw.iter().find(|p| !(p.is_finite() && **p >= 2.0)) {
                eprintln!("error: --ppw must be at least 2 particles per wavelength, got {p}");
                return ExitCode::from(EXIT_USAGE);
            }
            if !(frequency.is_finite() && frequency > 0.0) {
                eprintln!("error: --frequency must be a positive number of Hz, got {frequency}");
                return ExitCode::from(EXIT_USAGE);
            }
            let total = dims.len() * ppw.len() * variants.len();
            eprintln!("dispersion study: {total} runs on {}", backend.as_str());
            let mut points = Vec::new();
            for &d in &dims {
                for variant in &variants {
                    for &p in &ppw {
                        let case = DispersionCase {
                            dims: d,
                            particles_per_wavelength: p,
                            frequency,
                            kappa,
                            amplitude,
                            variant: variant.clone(),
                        };
                        match run_case(&case, backend) {
                            Ok(point) => {
                                eprintln!(
                                    "  {d}-D {variant:<24} ppw {p:<5} {:>8.2} s  {}",
                                    point.wall_seconds,
                                    match (point.loss_db_per_wavelength, point.phase_speed_error) {
                                        (Some(l), Some(c)) => format!(
                                            "loss {l:+.4} dB/wavelength  phase speed {:+.3} %  \
                                             grid noise {:.2e}",
                                            100.0 * c,
                                            point.grid_noise.unwrap_or(0.0)
                                        ),
                                        _ => point.outcome.clone(),
                                    }
                                );
                                points.push(point);
                            }
                            Err(e) => {
                                eprintln!("error: {e}");
                                return ExitCode::from(EXIT_USAGE);
                            }
                        }
                    }
                }
            }
            write_outputs(write(&out, &points, frequency, kappa))
        }
        Study::Matrix {
            dims,
            walls,
            excitations,
            levels,
            variants,
            spacing,
            kappa,
            transits,
            periods,
            threshold,
            backend,
            out,
        } => {
            use sphonic::analysis::matrix::{MatrixCase, check_case, run_cell, write};
            let mut cases = Vec::new();
            for &d in &dims {
                for w in &walls {
                    for e in &excitations {
                        for l in &levels {
                            for v in &variants {
                                cases.push(MatrixCase {
                                    dims: d,
                                    walls: w.clone(),
                                    excitation: e.clone(),
                                    level: l.clone(),
                                    variant: v.clone(),
                                    spacing,
                                    kappa,
                                    transits,
                                    periods,
                                });
                            }
                        }
                    }
                }
            }
            if let Some(e) = cases.iter().find_map(|c| check_case(c).err()) {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_USAGE);
            }
            if !(threshold.is_finite() && threshold > 0.0) {
                eprintln!("error: --threshold must be a positive number, got {threshold}");
                return ExitCode::from(EXIT_USAGE);
            }
            eprintln!(
                "stability matrix: {} cells on {}",
                cases.len(),
                backend.as_str()
            );
            let mut cells = Vec::new();
            for (i, case) in cases.iter().enumerate() {
                match run_cell(case, backend, threshold) {
                    Ok(cell) => {
                        eprintln!(
                            "  [{}/{}] {}-D {} {} {} {}: {} in {:.1} s ({} steps): {}",
                            i + 1,
                            cases.len(),
                            case.dims,
                            case.walls,
                            case.excitation,
                            case.level,
                            case.variant,
                            cell.class.name(),
                            cell.wall_seconds,
                            cell.steps,
                            cell.detail
                        );
                        cells.push(cell);
                    }
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(EXIT_USAGE);
                    }
                }
                if let Err(e) = write(&out, &cells) {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_FAILED);
                }
            }
            write_outputs(write(&out, &cells))
        }
    }
}

/// Lists the files a study wrote, or says why it could not write them.
fn write_outputs(result: Result<Vec<PathBuf>, String>) -> ExitCode {
    match result {
        Ok(files) => {
            for f in files {
                println!("wrote {}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

fn cmd_serve(args: ServeArgs) -> ExitCode {
    use sphonic::service::{Config, serve};
    let mut config = Config::new(&args.data);
    config.token = args.token.filter(|t| !t.is_empty());
    if let Some(n) = args.cpu_workers {
        config.cpu_workers = n.max(1);
    }
    config.on_shutdown = args.on_shutdown;
    config.limits.max_body_bytes = args.max_body_bytes;
    config.limits.max_particles = args.max_particles;
    config.limits.max_masses = args.max_masses;
    config.limits.max_cells = args.max_cells;
    config.limits.max_steps = args.max_steps;
    config.limits.max_probe_samples = args.max_probe_samples;
    config.limits.max_queued_per_client = args.max_queued_per_client;
    config.limits.max_websockets = args.max_websockets;
    let runtime = match sphonic::service::runtime() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::from(EXIT_FAILED);
        }
    };
    let result = runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(args.bind)
            .await
            .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", args.bind))?;
        let addr = listener.local_addr()?;
        if !addr.ip().is_loopback() && config.token.is_none() {
            eprintln!(
                "warning: listening on {addr} without --token: anyone who can reach it can run jobs"
            );
        }
        println!(
            "sphonic serve: listening on http://{addr} (data in {})",
            args.data.display()
        );
        use std::io::Write;
        let _ = std::io::stdout().flush();
        serve(listener, config, shutdown_signal()).await
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

/// Resolves on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
    }
}

fn load_scene(path: &Path) -> Result<Scene, ExitCode> {
    match Scene::load_file_or_bundled(path) {
        Ok(scene) => {
            for w in &scene.warnings {
                eprintln!("warning: {w}");
            }
            Ok(scene)
        }
        Err(e) => {
            let prefix = match &e {
                SceneError::Io { .. } => "error".to_string(),
                _ => format!("error: {} is not a valid scene", path.display()),
            };
            eprintln!("{prefix}\n{e}");
            Err(ExitCode::from(EXIT_USAGE))
        }
    }
}

fn cmd_run(path: &Path, output: Option<PathBuf>, backend: Backend, quiet: bool) -> ExitCode {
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
    let mut recorder = match McapRecorder::create(&out) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_FAILED);
        }
    };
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
    match summary.outcome {
        Outcome::Succeeded => ExitCode::SUCCESS,
        Outcome::Diverged(_) => ExitCode::from(EXIT_DIVERGED),
        Outcome::Cancelled => ExitCode::from(EXIT_CANCELLED),
        Outcome::Failed { .. } => ExitCode::from(EXIT_FAILED),
    }
}

fn print_summary(scene: &Scene, s: &RunSummary, out: &Path) {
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
        println!(
            "  last diagnostics: max |p'| {:.4e} Pa, energy {:.6e} J",
            h.max_abs_pressure,
            h.total_energy()
        );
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

fn cmd_check(
    path: &Path,
    json: bool,
    target_error: Option<f64>,
    write_scene: Option<&Path>,
) -> ExitCode {
    let scene = match load_scene(path) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let est = sim::estimate(&scene);
    let target = target_error.or(scene.file.accuracy.as_ref().map(|a| a.relative_error));
    let choice = match target {
        None => None,
        Some(t) if !(t.is_finite() && t > 0.0 && t < 1.0) => {
            eprintln!("error: --target-error must lie in (0, 1), got {t}");
            return ExitCode::from(EXIT_USAGE);
        }
        Some(t) => {
            eprintln!("choosing a model for relative error ≤ {t} (trial runs):");
            match sphonic::analysis::choose::choose(&scene.file, t, |line| eprintln!("{line}")) {
                Ok(c) => Some(c),
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_USAGE);
                }
            }
        }
    };
    if let (Some(c), Some(out)) = (&choice, write_scene) {
        let Some(chosen) = &c.scene else {
            eprintln!("error: no model met the target, so no scene was written");
            return ExitCode::from(EXIT_FAILED);
        };
        let text = match toml::to_string_pretty(chosen) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: the chosen scene does not serialise as TOML: {e}");
                return ExitCode::from(EXIT_FAILED);
            }
        };
        let header = format!(
            "# Chosen by `sphonic check` for relative error ≤ {}:\n{}\n",
            c.target,
            c.reasons
                .iter()
                .map(|r| format!("# - {r}"))
                .collect::<Vec<_>>()
                .join("\n")
        );
        if let Err(e) = std::fs::write(out, header + &text) {
            eprintln!("error: {}: {e}", out.display());
            return ExitCode::from(EXIT_FAILED);
        }
        eprintln!("wrote the chosen scene to {}", out.display());
    }
    if let Some(c) = &choice
        && !json
    {
        println!(
            "accuracy target: relative error ≤ {} (reference: {})",
            c.target, c.reference
        );
        for cand in &c.candidates {
            println!(
                "  {} {}-D ({}): order {}, spacing {}, predicted error {}, estimated ~{} s",
                cand.method,
                cand.dims,
                cand.note,
                cand.order.map_or("n/a".into(), |o| format!("{o:.2}")),
                cand.spacing.map_or("n/a".into(), |h| format!("{h:.4e} m")),
                cand.predicted_error
                    .map_or("n/a".into(), |e| format!("{e:.2e}")),
                cand.predicted_seconds
                    .map_or("n/a".into(), |t| format!("{t:.2e}"))
            );
        }
        for r in &c.reasons {
            println!("  {r}");
        }
    }
    if json {
        let v = serde_json::json!({
            "valid": true,
            "name": scene.name,
            "warnings": scene.warnings,
            "estimate": est,
            "choice": choice,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("serialisable")
        );
    } else {
        println!(
            "{}: valid ({} scene, {}-D)",
            scene.name, est.method, est.dims
        );
        println!(
            "  {} {}, dt {:.3e} s, {} steps over {:.4e} s",
            est.elements,
            est.element_name,
            est.dt,
            est.steps,
            scene.duration()
        );
        println!(
            "  solver memory ~{}, {} probe samples to record",
            human_bytes(est.memory_bytes),
            est.probe_samples
        );
        println!(
            "  estimated wall time ~{:.3} s (at {:.1e} {}-updates/s)",
            est.seconds,
            est.assumed_rate,
            singular(est.element_name)
        );
        if let Some(params) = scene.sph.as_ref().filter(|p| !p.media.is_empty()) {
            let describe = |m: &sphonic::scene::Medium| {
                format!(
                    "{} ρ0 {} kg/m³, c0 {:.1} m/s, Z {:.1} Pa s/m",
                    match m.eos {
                        sphonic::scene::EosKind::IdealGas => "ideal gas",
                        sphonic::scene::EosKind::Tait => "Tait liquid",
                    },
                    m.density,
                    m.sound_speed,
                    m.density * m.sound_speed
                )
            };
            println!("  medium (the rest): {}", describe(&scene.medium));
            for (i, m) in params.media.iter().enumerate() {
                println!("  sph.media[{i}]: {}", describe(m));
            }
        }
        for b in scene.file.sph.iter().flat_map(|s| &s.bodies) {
            println!("  {}", body_line(&scene, b));
        }
    }
    ExitCode::SUCCESS
}

/// A body's mass, volume and constraint as `check` prints them.
fn body_line(scene: &sphonic::scene::Scene, b: &sphonic::scene::BodySpec) -> String {
    let dims = scene.sph.as_ref().map_or(3, |p| p.dims);
    let constraint = match &b.constraint {
        sphonic::scene::ConstraintSpec::Free { .. } => "free",
        sphonic::scene::ConstraintSpec::Fixed => "fixed",
        sphonic::scene::ConstraintSpec::Slider { .. } => "slider",
        sphonic::scene::ConstraintSpec::Pivot { .. } => "pivot",
        sphonic::scene::ConstraintSpec::Prescribed { .. } => "prescribed",
    };
    match sphonic::geometry::Shape::from_spec(&b.shape) {
        Ok(shape) => {
            let mp = shape.mass_properties(dims);
            let mass = b.mass_for(mp.volume);
            format!(
                "body {}: volume {:.4e} m³, mass {}, centre {:?} m, {constraint}, {} particles",
                b.name,
                mp.volume,
                mass.map_or("n/a (moves as prescribed)".into(), |m| format!(
                    "{m:.4e} kg"
                )),
                &mp.center.as_slice()[..dims],
                b.model.name()
            )
        }
        Err(e) => format!("body {}: {e}", b.name),
    }
}

/// "masses" → "mass", "particles" → "particle".
fn singular(plural: &str) -> &str {
    plural
        .strip_suffix("es")
        .filter(|s| s.ends_with("ss"))
        .or_else(|| plural.strip_suffix('s'))
        .unwrap_or(plural)
}

fn human_bytes(b: u64) -> String {
    let b = b as f64;
    if b >= 1e9 {
        format!("{:.2} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.2} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.2} kB", b / 1e3)
    } else {
        format!("{b} B")
    }
}

fn cmd_report(
    path: &Path,
    json: bool,
    plot: Option<&Path>,
    wav: Option<&Path>,
    normalize: bool,
) -> ExitCode {
    let file = match RunFile::read(path) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    if json {
        let v = serde_json::json!({
            "metadata": file.metadata,
            "attachments": file.attachments,
            "topics": file.topics,
            "truncated": file.truncated,
            "probes": file.probe_figures(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("serialisable")
        );
    } else {
        print!("{}", render(&file, path));
    }
    if let Some(dir) = plot {
        match sphonic::analysis::report::plot(&file, dir) {
            Ok(files) => eprintln!("plotted {} files into {}", files.len(), dir.display()),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_FAILED);
            }
        }
    }
    if let Some(dir) = wav {
        match sphonic::analysis::wav::write_probe_wavs(&file, dir, normalize) {
            Ok(files) => {
                for f in files {
                    eprintln!(
                        "wrote {} ({} samples at {} Hz, {} per Pa)",
                        f.path.display(),
                        f.samples,
                        f.sample_rate,
                        f.scale
                    );
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_FAILED);
            }
        }
    }
    ExitCode::SUCCESS
}

enum SphBenchSource<'a> {
    Scene(&'a Path),
    Synthetic {
        dims: usize,
        particles: usize,
        kappa: f64,
    },
}

fn cmd_bench_sph(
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

fn print_machine(machine: &Machine) {
    println!(
        "machine: {} ({} logical cores, {} rayon threads, {})",
        machine.cpu, machine.logical_cores, machine.threads, machine.os
    );
}

fn cmd_bench_service(scene: Option<&Path>, clients: usize, repeats: usize, json: bool) -> ExitCode {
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

fn cmd_bench_fdtd(dims: usize, cells: usize, steps: u64, seconds: f64, json: bool) -> ExitCode {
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

fn cmd_bench_lumped(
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
