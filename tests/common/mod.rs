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

/// Relative L2 of probe 0's pressure against a sine piston's plane wave of linear acoustics,
/// p′ = ρ0 c0 A sin(2π f (t − x/c0)), at the probe's distance `x` from the piston, over the
/// samples from `settle` seconds after the front (the sudden start rings briefly behind it).
pub fn sine_piston_error(
    scene: &Scene,
    sink: &MemorySink,
    x: f64,
    amplitude: f64,
    frequency: f64,
    settle: f64,
) -> f64 {
    let (rho, c) = (scene.medium.density, scene.medium.sound_speed);
    let (mut num, mut den) = (0.0, 0.0);
    for f in &sink.frames {
        let tau = f.time - x / c;
        if tau < settle {
            continue;
        }
        let want = rho * c * amplitude * (2.0 * std::f64::consts::PI * frequency * tau).sin();
        num += (f.values[0].pressure - want).powi(2);
        den += want * want;
    }
    (num / den).sqrt()
}

/// The sphonic binary built for these tests.
pub fn sphonic() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_sphonic"))
}

/// Mean of probe `i`'s pressure over [t0, t1).
pub fn mean_between(rec: &MemorySink, i: usize, t0: f64, t1: f64) -> f64 {
    let v: Vec<f64> = rec
        .frames
        .iter()
        .filter(|f| f.time >= t0 && f.time < t1)
        .map(|f| f.values[i].pressure)
        .collect();
    assert!(!v.is_empty(), "no samples in [{t0}, {t1})");
    v.iter().sum::<f64>() / v.len() as f64
}

/// Time at which probe `i`'s pressure first reaches `level` (linear between samples).
pub fn crossing(rec: &MemorySink, i: usize, level: f64) -> f64 {
    let f = &rec.frames;
    for k in 1..f.len() {
        let (a, b) = (f[k - 1].values[i].pressure, f[k].values[i].pressure);
        if a < level && b >= level {
            return f[k - 1].time + (level - a) / (b - a) * (f[k].time - f[k - 1].time);
        }
    }
    panic!("probe {i} never reached {level}");
}

/// Density L1 error of a Sod run's /lines/tube at its last frame (t = 0.2) against the
/// exact Riemann solution, relative to the exact profile's L1 norm.
pub fn sod_density_l1(scene: &Scene, rec: &MemorySink) -> f64 {
    use sphonic::analysis::reference::RiemannSolution;
    let exact = RiemannSolution::sod(scene.medium.gamma);
    let line = &rec.lines.last().unwrap()[0];
    assert!(
        (line.time - 0.2).abs() < 1e-3,
        "last line at t = {}",
        line.time
    );
    let (mut err, mut norm) = (0.0, 0.0);
    for (x, rho) in line.positions.iter().zip(&line.density) {
        let want = exact.sample((x[0] - 0.5) / line.time).density;
        err += (rho - want).abs();
        norm += want.abs();
    }
    err / norm
}

/// A closed box, `steps` fixed steps of 0.3 h / c0 at 5 mm (2-D, 20 cm square) or 2.5 mm
/// (3-D, 4 × 1.5 × 1.5 cm), a 1 Pa Gaussian pressure pulse in the middle, probes on the way
/// to the walls, artificial viscosity α = 0.1 (inviscid, these small 3-D boxes grow a mode
/// after ~1000 steps on both solvers alike: |p'| reaches 40 Pa by step 2000).
pub fn pulse_box_text(dims: usize, walls: &str, steps: usize) -> String {
    let (spacing, min, max, center, probes) = match dims {
        2 => (
            0.005,
            "[0.0, 0.0]",
            "[0.2, 0.2]",
            "[0.1, 0.1]",
            ["[0.15, 0.1]", "[0.1, 0.18]", "[0.17, 0.17]"],
        ),
        _ => (
            0.0025,
            "[0.0, 0.0, 0.0]",
            "[0.04, 0.015, 0.015]",
            "[0.02, 0.0075, 0.0075]",
            [
                "[0.027, 0.0075, 0.0075]",
                "[0.036, 0.0075, 0.0075]",
                "[0.032, 0.004, 0.011]",
            ],
        ),
    };
    let width = 4.0 * spacing;
    let dt = 0.3 * 1.3 * spacing / 343.25;
    let mut text = format!(
        r#"
version = 1
method = "sph"
duration = {duration}
[sph]
dims = {dims}
spacing = {spacing}
kappa = 1.3
dt = {dt}
viscosity = {{ alpha = 0.1, beta = 0.0 }}
domain = {{ min = {min}, max = {max} }}
walls = {{ default = "{walls}" }}
[[excitation]]
kind = "pressure-pulse"
center = {center}
amplitude = 1.0
width = {width}
[output]
sample_rate = 50000
diagnostics_rate = 5000
"#,
        duration = steps as f64 * dt,
    );
    for (k, p) in probes.iter().enumerate() {
        text.push_str(&format!("[[probes]]\nname = \"p{k}\"\nat = {p}\n"));
    }
    text
}

/// The `/diagnostics` figure `acoustic_energy` (Σ ½ m v² + V p'² / (2 ρ0 c0²)) of a
/// recorded run, relative to its first record.
pub fn acoustic_energy(rec: &MemorySink) -> Vec<f64> {
    let d = &rec.diagnostics;
    let e = |k: usize| d[k].figures["acoustic_energy"].as_f64().unwrap();
    (0..d.len()).map(|k| e(k) / e(0)).collect()
}

/// The PostgreSQL store a service test runs against, if any: SPHONIC_TEST_DATABASE names
/// a server (CI starts one with scripts/postgres-up), and each `key` (a test's data folder)
/// gets a fresh schema there, the same one again when that test restarts its server.
/// `None`: the test uses the data folder's SQLite file. SPHONIC_REQUIRE_POSTGRES=1 makes a
/// missing server a failure.
#[allow(dead_code)]
pub fn test_database(key: &std::path::Path) -> Option<String> {
    static SCHEMAS: PerKey = PerKey::new();
    let url = sphonic::service::store::test_server()?;
    Some(SCHEMAS.get(key, |n| {
        let name = format!("t{}_{n}", std::process::id());
        sphonic::service::store::fresh_postgres_schema(&url, &name)
            .unwrap_or_else(|e| panic!("SPHONIC_TEST_DATABASE {url}: {e}"))
    }))
}

/// The bucket prefix a test's run files go to: with SPHONIC_TEST_STORE set (CI starts an
/// S3 server with scripts/s3-up), each `key` (a test's data folder) gets a prefix of its
/// own there, the same one again when that test restarts its server. `None`: the data
/// folder's `runs/`. SPHONIC_REQUIRE_STORE=1 makes a missing server a failure.
#[allow(dead_code)]
pub fn test_store(key: &std::path::Path) -> Option<String> {
    static PREFIXES: PerKey = PerKey::new();
    let url = sphonic::service::files::test_store()?;
    Some(PREFIXES.get(key, |n| {
        format!(
            "{}/t{}-{n}-{}",
            url.trim_end_matches('/'),
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_millis())
        )
    }))
}

/// A name made once per test data folder (`make` gets how many were made before), the
/// same one when that test restarts its server.
pub struct PerKey(std::sync::Mutex<Option<std::collections::HashMap<PathBuf, String>>>);

impl PerKey {
    pub const fn new() -> PerKey {
        PerKey(std::sync::Mutex::new(None))
    }

    pub fn get(&self, key: &std::path::Path, make: impl FnOnce(usize) -> String) -> String {
        let mut names = self.0.lock().unwrap_or_else(|p| p.into_inner());
        let names = names.get_or_insert_with(Default::default);
        let n = names.len();
        names
            .entry(key.to_path_buf())
            .or_insert_with(|| make(n))
            .clone()
    }
}

/// Parts of 64 KiB where the tests use a bucket, so that their runs go up in several parts
/// (scripts/s3-up's server takes them; S3's minimum is 5 MiB).
#[allow(dead_code)]
pub const TEST_PART_SIZE: u64 = 64 << 10;

/// The run files a test's server (data folder `key`) writes, opened as it opens them.
#[allow(dead_code)]
pub fn test_files(key: &std::path::Path) -> Box<dyn sphonic::service::files::RunFiles> {
    sphonic::service::files::open(
        test_store(key).as_deref(),
        &key.join("runs"),
        TEST_PART_SIZE,
    )
    .unwrap()
}

/// A request's JSON answer, whatever its status (the tests assert on the body).
pub trait JsonAnswer {
    fn json_answer(self) -> impl std::future::Future<Output = serde_json::Value>;
}

impl JsonAnswer for reqwest::RequestBuilder {
    async fn json_answer(self) -> serde_json::Value {
        self.send().await.unwrap().json().await.unwrap()
    }
}
