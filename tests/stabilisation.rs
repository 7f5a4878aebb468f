//! Stabilisation of inviscid SPH for long acoustic runs (issue 17, PHYSICS.md §6), on
//! sph-cpu: δ-SPH density diffusion (Molteni & Colagrossi 2009, Antuono et al. 2010), the
//! Riemann pair terms (Zhang, Hu & Adams 2017) and the staggered integrator, each against a
//! reference: the diffusion rate of a plane wave, the exact staircase of a piston over 20
//! tube transits, a closed tube's acoustic energy, the exact Sod solution. Also: the
//! excitations of a scene superpose, and `check` warns of the measured divergences.
//! Each test prints its measured figures.

mod common;

use common::{acoustic_energy, parse, run_in_memory};
use sphonic::analysis::dispersion::{DispersionCase, run_case};
use sphonic::analysis::matrix::plateau;
use sphonic::analysis::reference::{
    fubini_harmonic, fubini_sigma_of_second_harmonic, shock_distance,
};
use sphonic::analysis::spectrum::tone_amplitude;
use sphonic::run::Outcome;
use sphonic::sim::Backend;

fn plane_wave(variant: &str, ppw: f64) -> sphonic::analysis::dispersion::DispersionPoint {
    let case = DispersionCase {
        dims: 1,
        particles_per_wavelength: ppw,
        frequency: 2000.0,
        kappa: 1.0,
        amplitude: 0.01,
        variant: variant.into(),
    };
    let point = run_case(&case, Backend::SphCpu).expect("dispersion case runs");
    println!(
        "{variant} at {ppw} particles per wavelength (1-D, 2 kHz): {}, loss {:?} dB per \
         wavelength, phase speed error {:?}, grid noise {:?}",
        point.outcome, point.loss_db_per_wavelength, point.phase_speed_error, point.grid_noise
    );
    point
}

/// Reference: dρ/dt = D ∇²ρ with D = δ h c0 (Molteni's term, PHYSICS.md §6) damps the
/// density of a wave of wavenumber k at D k²; sound keeps half its energy in the density,
/// so the amplitude falls at ½ D k², i.e. ½ δ h k² λ nepers per wavelength travelled.
/// Measure: the loss of a 2 kHz plane wave between 2 and 12 wavelengths at 20 particles
/// per wavelength, κ 1 (h = λ/20). Tolerance: 10 % of the reference (the discrete Laplacian
/// at k h = 0.31 is a little weaker than the continuum's).
#[test]
fn delta_sph_damps_a_plane_wave_at_half_its_diffusion_rate() {
    let point = plane_wave("delta-sph", 20.0);
    let loss = point.loss_db_per_wavelength.expect("the run succeeded");
    let (delta, h_over_lambda) = (0.1, 1.0 / 20.0);
    let k_lambda = 2.0 * std::f64::consts::PI;
    let want = 0.5 * delta * h_over_lambda * k_lambda * k_lambda * 20.0 / std::f64::consts::LN_10;
    println!("delta-sph loss {loss:.4} dB per wavelength, diffusion theory {want:.4}");
    assert!(
        (loss - want).abs() < 0.1 * want,
        "delta-sph loss {loss:.4} dB per wavelength, theory {want:.4} (tolerance 10 %)"
    );
}

/// Reference: Antuono's correction takes the renormalised gradient out of the density
/// difference, so it diffuses only what a linear field does not have: a resolved wave
/// loses little. Measure: the same plane wave's loss at 20 particles per wavelength, with
/// the predictor and with the staggered integrator. Tolerance: 0.05 dB per wavelength (the
/// issue's 0.5 dB per 10 wavelengths; measured 0.011), a tenth of Molteni's at equal δ.
#[test]
fn antuono_delta_sph_leaves_resolved_sound_nearly_lossless() {
    let molteni = plane_wave("delta-sph", 20.0)
        .loss_db_per_wavelength
        .unwrap();
    for variant in ["delta-sph-antuono", "staggered+delta-sph-antuono"] {
        let loss = plane_wave(variant, 20.0).loss_db_per_wavelength.unwrap();
        assert!(
            loss.abs() < 0.05,
            "{variant}: loss {loss:.4} dB per wavelength exceeds 0.05"
        );
        assert!(
            loss < 0.1 * molteni,
            "{variant}: loss {loss:.4} not a tenth of Molteni's {molteni:.4}"
        );
    }
}

/// A closed 1-D tube, 20 cm at 1 mm (κ 1, mirror walls, no viscosity), a 1 Pa pulse four
/// spacings wide, `steps` fixed steps at c0 dt / h = 0.3.
fn closed_tube(steps: usize, extra: &str) -> String {
    let dt = 0.3 * 0.001 / 343.25;
    format!(
        r#"
version = 1
method = "sph"
duration = {duration}
[sph]
dims = 1
spacing = 0.001
kappa = 1.0
dt = {dt}
domain = {{ min = [0.0], max = [0.2] }}
walls = {{ default = "mirror" }}
{extra}
[[excitation]]
kind = "pressure-pulse"
center = [0.1]
amplitude = 1.0
width = 0.004
[[probes]]
name = "middle"
at = 0.1
[output]
sample_rate = 20000
diagnostics_rate = {rate}
"#,
        duration = steps as f64 * dt,
        rate = 40.0 / (steps as f64 * dt),
    )
}

/// Reference: a closed tube without viscosity keeps its sound's energy. Measure: the
/// acoustic energy relative to the start. The thesis' predictor leapfrog diverges within
/// 12 000 steps (measured: ×26 by step 4000, diverged at step 9202; `check` warns, below);
/// the staggered integrator holds it over 20 000 steps. Tolerance: within 1 %
/// (measured: largest deviation 0.26 %).
#[test]
fn staggered_integrator_holds_a_closed_1d_tube_where_the_predictor_diverges() {
    let (rec, summary) = run_in_memory(&parse(&closed_tube(12_000, "integrator = \"predictor\"")));
    println!(
        "predictor: {} after {} steps",
        summary.outcome.name(),
        summary.steps
    );
    assert!(
        matches!(summary.outcome, Outcome::Diverged(_)),
        "the predictor leapfrog held 12 000 steps (energy {:?})",
        acoustic_energy(&rec).last()
    );
    let (rec, summary) = run_in_memory(&parse(&closed_tube(20_000, "integrator = \"staggered\"")));
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let e = acoustic_energy(&rec);
    let worst = e.iter().map(|x| (x - 1.0).abs()).fold(0.0, f64::max);
    println!(
        "staggered: acoustic energy over 20 000 steps within {:.3} % (end {:.5})",
        worst * 100.0,
        e.last().unwrap()
    );
    assert!(
        worst < 0.01,
        "staggered: acoustic energy off by {:.3} % (tolerance 1 %)",
        worst * 100.0
    );
}

/// Reference: a closed tube at rest, and with a 1 Pa pulse, keeps its energy. Setup: the
/// 1-D tube above at κ 1.3 with absolute pressure, a variable h and the staggered integrator,
/// 20 000 steps. Before sph-cpu rebuilt its interaction set after the staggered pass, each
/// h lagged ρ by a step and the particle next to a mirror wall went through it (at rest:
/// step 1066; with the pulse: step 800). Measure: the outcome, and the acoustic energy
/// relative to the start. Tolerance: no growth past 1 %, and no loss past 10 % (measured:
/// +0.9 % and −4.6 %; absolute pressure loses as much of this pulse four spacings wide with
/// a fixed h at κ 1, −4.2 %).
#[test]
fn a_variable_h_on_the_staggered_integrator_holds_a_closed_tube_at_absolute_pressure() {
    let extra = "integrator = \"staggered\"\npressure = \"absolute\"\nvariable_h = true";
    let at_rest = closed_tube(20_000, extra)
        .replace("kappa = 1.0", "kappa = 1.3")
        .replace("amplitude = 1.0", "amplitude = 0.0");
    let (_, summary) = run_in_memory(&parse(&at_rest));
    println!(
        "at rest: {} after {} steps",
        summary.outcome.name(),
        summary.steps
    );
    assert_eq!(summary.outcome, Outcome::Succeeded, "at rest");
    let pulse = closed_tube(20_000, extra).replace("kappa = 1.0", "kappa = 1.3");
    let (rec, summary) = run_in_memory(&parse(&pulse));
    assert_eq!(summary.outcome, Outcome::Succeeded, "with the pulse");
    let e = acoustic_energy(&rec);
    let (lo, hi) = e.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &x| {
        (lo.min(x), hi.max(x))
    });
    println!(
        "with the pulse: acoustic energy over 20 000 steps between {lo:.4} and {hi:.4} of the start"
    );
    assert!(
        hi < 1.01,
        "the energy grew to {hi:.4} of the start (tolerance 1 %)"
    );
    assert!(
        lo > 0.9,
        "the energy fell to {lo:.4} of the start (tolerance 10 %)"
    );
}

/// Velocity harmonics B1..B3 (relative to the piston's u0) at σ = x/x̄ = 0.5 of a 1 kHz,
/// Mach 0.02 sine piston in 1-D air, and the shock distance that B2 fits, relative to
/// 1/(β ε k), with the scene as validation resolved it. Setup: mirror walls, no viscosity,
/// the scene defaults but for `extra` (lines of `[sph]`), a tube long enough that nothing
/// reflects back within the window (8 periods from 3 ms after the front).
fn loud_sine_harmonics(
    kappa: f64,
    ppw: f64,
    extra: &str,
) -> ([f64; 3], f64, sphonic::scene::Scene) {
    let (f, mach) = (1000.0, 0.02);
    let c0 = sphonic::analysis::dispersion::air_sound_speed();
    let u0 = mach * c0;
    let x_shock = shock_distance(sphonic::math::air::GAMMA, c0, u0, f);
    let x = 0.5 * x_shock;
    let window_start = x / c0 + 3e-3;
    let duration = window_start + 8.0 / f + 2e-4;
    let length = (c0 * duration + x) / 2.0 + 0.2;
    let cells = (length / (c0 / f / ppw)).ceil();
    let rate = 100_000.0;
    let scene = parse(&format!(
        r#"
version = 1
method = "sph"
duration = {duration}
[sph]
dims = 1
spacing = {spacing:?}
kappa = {kappa}
{extra}
viscosity = {{ alpha = 0.0, beta = 0.0 }}
domain = {{ min = [0.0], max = [{length:?}] }}
walls = {{ default = "mirror" }}
piston = {{ face = "x-min", motion = {{ kind = "sine", amplitude = {u0}, frequency = {f} }} }}
[[probes]]
name = "sigma-0.5"
at = {x}
[output]
sample_rate = {rate}
"#,
        spacing = length / cells
    ));
    let (rec, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded, "κ {kappa}, {ppw} ppw");
    let t = rec.times();
    let v = rec.velocity(0);
    let first = t.iter().position(|&s| s >= window_start).unwrap();
    let window = &v[first..first + (8.0 / f * rate).round() as usize];
    let b = [1.0, 2.0, 3.0].map(|n| tone_amplitude(window, rate, n * f) / u0);
    let fitted = fubini_sigma_of_second_harmonic(b[1]).map_or(f64::NAN, |s| x / s);
    (b, fitted / x_shock, scene)
}

/// Reference: Fubini's solution for a sinusoidal piston, B_n = 2 J_n(nσ)/(nσ), and the shock
/// formation distance x̄ = 1/(β ε k) (PHYSICS.md §4), at Mach 0.02, σ = 0.5. Measure: B2 and
/// B3 against Fubini's, and x̄ fitted from B2, on the scene defaults (which resolve to the
/// staggered integrator, absolute pressure and a variable h, h ∝ 1/ρ, Eq. 92, here) and
/// with a fixed h. Tolerance (the issue's): B2 within 3 %, B3 within 10 % of B2 of
/// Fubini's, x̄ within 5 %, on the defaults at κ 1 (40 particles per wavelength) and κ 1.3
/// (80).
/// With a fixed h the count of neighbours within the kernel changes with the strain, and
/// the operators' error with it: a nonlinearity of its own that no resolution removes
/// (measured, κ 1: B2 −14 % at 40 and −13 % at 80 particles per wavelength, a spurious B3
/// at 90° growing with x; κ 1.3: B2 −66 %). `check` warns of it; this test also fails if
/// that warning goes stale.
#[test]
fn a_variable_h_follows_fubini_at_mach_0_02() {
    let cases = [
        (1.0, 40.0, ""),
        (1.3, 80.0, ""),
        (1.0, 40.0, "variable_h = false"),
    ];
    for (kappa, ppw, extra) in cases {
        let (b, shock, scene) = loud_sine_harmonics(kappa, ppw, extra);
        let sph = scene.file.sph.as_ref().unwrap();
        let variable_h = sph.variable_h();
        assert_eq!(
            sph.pressure,
            sphonic::scene::PressureMode::Absolute,
            "{extra:?}"
        );
        assert_eq!(
            sph.integrator,
            sphonic::scene::Integrator::Staggered,
            "{extra:?}"
        );
        assert_eq!(variable_h, extra.is_empty(), "{extra:?}");
        let want = [1, 2, 3].map(|n| fubini_harmonic(n, 0.5));
        let b2_err = b[1] / want[1] - 1.0;
        let b3_off = (b[2] - want[2]) / want[1];
        println!(
            "κ {kappa}, {ppw} ppw, {:?} (variable h {variable_h}): B1 {:.4} (Fubini {:.4}), B2 {:.4} \
             ({:+.2} %), B3 {:.4} (Fubini {:.4}, {:+.1} % of B2), fitted x̄ {:+.2} %",
            if extra.is_empty() { "defaults" } else { extra },
            b[0],
            want[0],
            b[1],
            b2_err * 100.0,
            b[2],
            want[2],
            b3_off * 100.0,
            (shock - 1.0) * 100.0
        );
        if variable_h {
            assert!(
                b2_err.abs() < 0.03,
                "κ {kappa}: B2 off by {:.2} %",
                b2_err * 100.0
            );
            assert!(
                b3_off.abs() < 0.1,
                "κ {kappa}: B3 off by {:.1} % of B2",
                b3_off * 100.0
            );
            assert!(
                (shock - 1.0).abs() < 0.05,
                "κ {kappa}: x̄ off by {:.2} %",
                (shock - 1.0) * 100.0
            );
        } else {
            assert!(
                b2_err < -0.1,
                "a fixed h now gives B2 within 10 % ({:+.2} %): check's warning is stale",
                b2_err * 100.0
            );
        }
    }
}

/// Reference: the exact linear staircase of the bundled piston (PHYSICS.md §4): after n
/// passages of the front, the plateau is n ρ0 c0 u0. Measure: at three probes, the median
/// of the samples within 0.3 ρ0 c0 u0 of each level n (the plateaus, whatever the arrival
/// times), relative to n ρ0 c0 u0; and the largest |p'| against 20 ρ0 c0 u0, over 58 ms (20
/// transits), on the staggered integrator, each particle wall model. Tolerance: plateaus
/// within 1 %, the largest |p'| within 2 % (measured: 0.62 % and +1.27 % at worst).
#[test]
fn the_bundled_piston_holds_20_transits_on_the_staggered_integrator() {
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml")).unwrap();
    for walls in [
        "mirror",
        "mirror-corner",
        "adami",
        "dynamic",
        "first-principle-lattice-mirrored",
    ] {
        let text = base
            .replace("duration = 0.0045", "duration = 0.058")
            .replace("default = \"mirror\"", &format!("default = \"{walls}\""))
            .replace("[sph]\n", "[sph]\nintegrator = \"staggered\"\n");
        let scene = parse(&text);
        let (rec, summary) = run_in_memory(&scene);
        assert_eq!(summary.outcome, Outcome::Succeeded, "{walls}");
        let step = scene.medium.density * scene.medium.sound_speed * 0.01;
        let (mut worst, mut worst_at, mut largest) = (0.0f64, 0, 0.0f64);
        for probe in 0..3 {
            let p: Vec<f64> = rec
                .frames
                .iter()
                .map(|f| f.values[probe].pressure)
                .collect();
            largest = p.iter().fold(largest, |m, x| m.max(x.abs()));
            for n in 1..=20 {
                let Some(err) = plateau(&p, n as f64 * step, step) else {
                    continue;
                };
                if err.abs() > worst {
                    (worst, worst_at) = (err.abs(), n);
                }
            }
        }
        let over = largest / (20.0 * step) - 1.0;
        println!(
            "{walls}: worst plateau {:.3} % (n = {worst_at}), largest |p'| {:+.3} % of 20 ρ0c0u0",
            worst * 100.0,
            over * 100.0
        );
        assert!(
            worst < 0.01,
            "{walls}: plateau {worst_at} off by {:.3} % (tolerance 1 %)",
            worst * 100.0
        );
        assert!(
            over.abs() < 0.02,
            "{walls}: largest |p'| {:+.3} % of the staircase's 20 ρ0c0u0 (tolerance 2 %)",
            over * 100.0
        );
    }
}

/// Reference: the exact Riemann solution of the Sod tube (PHYSICS.md §4). Measure: density
/// L1 at t = 0.2 relative to the exact profile's, the bundled scene with the Riemann pair
/// terms (η = 3) in place of its artificial viscosity. Tolerance: 5 %, as with viscosity.
#[test]
fn riemann_sph_holds_the_sod_shock_without_viscosity() {
    let text = std::fs::read_to_string(common::repo("scenes/sph-sod-1d.toml"))
        .unwrap()
        .replace(
            "viscosity = { alpha = 1.0, beta = 2.0 }",
            "viscosity = { alpha = 0.0, beta = 0.0 }\nstabilisation = { kind = \"riemann\" }",
        );
    let scene = parse(&text);
    assert!(!scene.file.sph.as_ref().unwrap().stabilisation.is_none());
    let (rec, summary) = run_in_memory(&scene);
    assert_eq!(summary.outcome, Outcome::Succeeded);
    let l1 = common::sod_density_l1(&scene, &rec);
    println!(
        "Sod with Riemann SPH, no viscosity: density L1 {:.3} %",
        l1 * 100.0
    );
    assert!(l1 < 0.05, "density L1 {:.3} % exceeds 5 %", l1 * 100.0);
}

fn gradient_and_pulse(pulse_first: bool) -> String {
    let pulse = "[[excitation]]\nkind = \"pressure-pulse\"\ncenter = [0.5, 0.05]\n\
                 amplitude = 1.0\nwidth = 0.02\n";
    let gradient = "[[excitation]]\nkind = \"temperature-gradient\"\naxis = 0\nfrom = 293.15\n\
                    to = 393.15\nreference = 293.15\n";
    let (first, second) = if pulse_first {
        (pulse, gradient)
    } else {
        (gradient, pulse)
    };
    format!(
        r#"
version = 1
method = "sph"
duration = 1e-6
[sph]
dims = 2
spacing = 0.005
kappa = 1.3
domain = {{ min = [0.0, 0.0], max = [1.0, 0.1] }}
walls = {{ default = "mirror" }}
{first}{second}
[[probes]]
name = "pulse"
at = [0.5, 0.05]
[[probes]]
name = "hot-end"
at = [0.95, 0.05]
[output]
sample_rate = 1e7
"#
    )
}

/// Reference: a pressure pulse superposed on a temperature gradient (at constant pressure)
/// keeps the pulse's pressure, p' = 1 Pa at its centre (the pulse's own interpolated
/// value without the gradient), and the gradient's sound speed, whatever the order the
/// scene lists them in. Measure: the first probe samples of both orders and of the pulse
/// alone. Tolerance: both orders alike to 1e-12 Pa; the pulse's p' within 1e-6 of the
/// pulse alone (relative).
#[test]
fn a_pressure_pulse_rides_on_a_temperature_gradient_in_either_order() {
    let run = |text: &str| {
        let (rec, summary) = run_in_memory(&parse(text));
        assert_eq!(summary.outcome, Outcome::Succeeded);
        rec.frames[0]
            .values
            .iter()
            .map(|v| v.pressure)
            .collect::<Vec<f64>>()
    };
    let a = run(&gradient_and_pulse(true));
    let b = run(&gradient_and_pulse(false));
    let alone = run(&gradient_and_pulse(true).replace(
        "[[excitation]]\nkind = \"temperature-gradient\"\naxis = 0\nfrom = 293.15\n\
         to = 393.15\nreference = 293.15\n",
        "",
    ));
    println!(
        "p' at t = 0: pulse then gradient {a:?}, gradient then pulse {b:?}, pulse alone {alone:?}"
    );
    for k in 0..2 {
        assert!(
            (a[k] - b[k]).abs() < 1e-12,
            "probe {k}: {} vs {}",
            a[k],
            b[k]
        );
    }
    assert!(
        (a[0] - alone[0]).abs() < 1e-6 * alone[0].abs(),
        "pulse on the gradient {} Pa, alone {} Pa",
        a[0],
        alone[0]
    );
    assert!(alone[0] > 0.5, "the pulse's centre reads {} Pa", alone[0]);
}

#[test]
fn two_temperature_gradients_are_refused_naming_both() {
    let text = gradient_and_pulse(true).replace(
        "kind = \"pressure-pulse\"\ncenter = [0.5, 0.05]\namplitude = 1.0\nwidth = 0.02",
        "kind = \"temperature-gradient\"\naxis = 1\nfrom = 293.15\nto = 300.0\nreference = 293.15",
    );
    let err = sphonic::scene::Scene::parse(&text, sphonic::scene::Format::Toml)
        .expect_err("two gradients refused")
        .to_string();
    println!("{err}");
    assert!(
        err.contains("excitation[0]") && err.contains("excitation[1]"),
        "{err}"
    );
}

#[test]
fn stabilisation_settings_are_checked_by_field() {
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml")).unwrap();
    let bad = base.replace(
        "[sph]\n",
        "[sph]\nstabilisation = { kind = \"delta-sph\", delta = -0.1 }\n",
    );
    let err = sphonic::scene::Scene::parse(&bad, sphonic::scene::Format::Toml)
        .expect_err("negative delta refused")
        .to_string();
    assert!(err.contains("sph.stabilisation.delta"), "{err}");
    let helium = std::fs::read_to_string(common::repo("scenes/sph-helium-1d.toml"))
        .unwrap()
        .replace(
            "[sph]\n",
            "[sph]\nstabilisation = { kind = \"delta-sph\" }\n",
        );
    let err = sphonic::scene::Scene::parse(&helium, sphonic::scene::Format::Toml)
        .expect_err("stabilisation with several media refused")
        .to_string();
    println!("{err}");
    assert!(err.contains("sph.stabilisation"), "{err}");
}

/// `check` warns before a run that the stability runs measured to diverge: the bundled
/// piston run for 58 ms on the thesis' leapfrog without viscosity (it diverges at step
/// 9482, 20.5 ms), and names the setting that fixes it; with it set, no such warning.
#[test]
fn check_warns_of_a_long_inviscid_1d_run_on_the_thesis_leapfrog() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replace("duration = 0.0045", "duration = 0.058");
    for (name, text, warns) in [
        (
            "predictor",
            base.replace("[sph]\n", "[sph]\nintegrator = \"predictor\"\n"),
            true,
        ),
        (
            "staggered",
            base.replace("[sph]\n", "[sph]\nintegrator = \"staggered\"\n"),
            false,
        ),
    ] {
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = common::sphonic().arg("check").arg(&path).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        println!("{name}: {stderr}");
        assert!(out.status.success());
        assert_eq!(
            stderr.contains("diverges") && stderr.contains("integrator = \"staggered\""),
            warns,
            "{name}: {stderr}"
        );
    }
}

/// `check` warns of gauge pressure under a loud rarefaction (measured: a Mach 0.02 sine
/// piston's fundamental 43 % low at half the shock distance on the staggered integrator)
/// and not of absolute pressure, which holds it.
#[test]
fn check_warns_of_gauge_pressure_under_a_mach_0_02_sine_piston() {
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replace(
            "kind = \"constant\", velocity = 0.01, ramp = 0.0002",
            "kind = \"sine\", amplitude = 6.86, frequency = 1000",
        )
        .replace("[sph]\n", "[sph]\nintegrator = \"staggered\"\n");
    let gauge = parse(&base.replace("[sph]\n", "[sph]\npressure = \"gauge\"\n"));
    println!("{:?}", gauge.warnings);
    assert!(
        gauge
            .warnings
            .iter()
            .any(|w| w.contains("Mach 0.020") && w.contains("absolute")),
        "{:?}",
        gauge.warnings
    );
    let absolute = parse(&base.replace("[sph]\n", "[sph]\npressure = \"absolute\"\n"));
    assert!(
        !absolute
            .warnings
            .iter()
            .any(|w| w.contains("sph.pressure = \"gauge\"")),
        "{:?}",
        absolute.warnings
    );
}

/// `check` warns of a fixed h under a sine piston that steepens within the domain (the
/// bundled 1 m tube at 1 kHz, Mach 0.02: the far end at 0.44 of the shock distance;
/// measured in `a_variable_h_follows_fubini_at_mach_0_02`), naming the fix; not where the
/// scene leaves `variable_h` unset (validation then turns it on, and says so in the
/// recorded scene) or sets it, and not for a 1 cm/s sine that never steepens there. Where
/// the walls rule a variable h out (Adami), unset resolves to a fixed h, and it warns.
#[test]
fn check_warns_of_a_fixed_h_under_a_steepening_sine_piston() {
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replace("[sph]\n", "[sph]\npressure = \"absolute\"\n");
    let loud = base.replace(
        "kind = \"constant\", velocity = 0.01, ramp = 0.0002",
        "kind = \"sine\", amplitude = 6.86, frequency = 1000",
    );
    let steepening = |scene: &sphonic::scene::Scene| {
        scene
            .warnings
            .iter()
            .any(|w| w.contains("sph.variable_h = false") && w.contains("variable_h = true"))
    };
    let fixed = parse(&loud.replace("[sph]\n", "[sph]\nvariable_h = false\n"));
    println!("{:?}", fixed.warnings);
    assert!(steepening(&fixed), "{:?}", fixed.warnings);
    let unset = parse(&loud);
    assert!(unset.file.sph.as_ref().unwrap().variable_h());
    assert!(!steepening(&unset), "{:?}", unset.warnings);
    let variable = parse(&loud.replace("[sph]\n", "[sph]\nvariable_h = true\n"));
    assert!(!steepening(&variable), "{:?}", variable.warnings);
    let adami = parse(&loud.replace("default = \"mirror\"", "default = \"adami\""));
    assert!(!adami.file.sph.as_ref().unwrap().variable_h());
    assert!(steepening(&adami), "{:?}", adami.warnings);
    let quiet = parse(&base.replace(
        "kind = \"constant\", velocity = 0.01, ramp = 0.0002",
        "kind = \"sine\", amplitude = 0.01, frequency = 1000",
    ));
    assert!(!quiet.file.sph.as_ref().unwrap().variable_h());
    assert!(!steepening(&quiet), "{:?}", quiet.warnings);
}

/// `check` warns of a sine-driven mirror piston face in 1-D at κ 1 on the staggered
/// integrator for more than 20 periods (the stability matrix: 0.75 dB per 10 wavelengths
/// lost to grid noise at the driven wall over 50 periods of 1 kHz, where Adami walls and
/// Antuono's δ-SPH hold), naming the fix; not with Adami walls, with the δ-SPH, or for a
/// run of a few periods.
#[test]
fn check_warns_of_a_long_sine_on_a_driven_mirror_wall_in_1d() {
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replace(
            "kind = \"constant\", velocity = 0.01, ramp = 0.0002",
            "kind = \"sine\", amplitude = 0.01, frequency = 1000",
        )
        .replace("duration = 0.0045", "duration = 0.025");
    let warnings = |text: &str| parse(text).warnings;
    let warned = warnings(&base);
    println!("{warned:?}");
    assert_eq!(warned.len(), 1, "{warned:?}");
    assert!(
        warned[0].contains("25 periods") && warned[0].contains("antuono"),
        "{}",
        warned[0]
    );
    for (what, text) in [
        (
            "adami",
            base.replace("default = \"mirror\"", "default = \"adami\""),
        ),
        (
            "antuono",
            base.replace(
                "[sph]\n",
                "[sph]\nstabilisation = { kind = \"delta-sph\", form = \"antuono\" }\n",
            ),
        ),
        (
            "4.5 periods",
            base.replace("duration = 0.025", "duration = 0.0045"),
        ),
    ] {
        let w = warnings(&text);
        assert!(w.is_empty(), "{what}: {w:?}");
    }
}

/// `check` warns of side walls other than mirror-corner along a piston's 2-D duct run for
/// 10 transits or more (the 2-D stability matrix: a 1 Pa step over 20 transits in a tube
/// four spacings across, Adami side walls: worst plateau 1.4 %, top +23 %), naming the
/// face, the model and the fix; with mirror-corner walls, or for two transits, not.
#[test]
fn check_warns_of_duct_side_walls_that_miss_the_staircase() {
    use sphonic::analysis::matrix::{MatrixCase, scene_text};
    let case = |walls: &str, transits: f64| MatrixCase {
        dims: 2,
        walls: walls.into(),
        excitation: "constant".into(),
        level: "linear".into(),
        variant: "staggered".into(),
        spacing: 0.00343,
        kappa: 1.0,
        transits,
        periods: 50.0,
    };
    let warnings = |walls: &str, transits: f64| {
        parse(&scene_text(&case(walls, transits)).unwrap())
            .warnings
            .into_iter()
            .filter(|w| w.contains("side walls"))
            .collect::<Vec<_>>()
    };
    let adami = warnings("adami", 20.0);
    println!("{adami:?}");
    assert_eq!(adami.len(), 1, "{adami:?}");
    assert!(
        adami[0].starts_with("sph.walls.y-min: adami")
            && adami[0].contains("20 transits")
            && adami[0].contains("mirror-corner"),
        "{}",
        adami[0]
    );
    assert!(warnings("mirror-corner", 20.0).is_empty());
    assert!(warnings("adami", 2.0).is_empty());
}

/// `check` warns of the face-force walls that are unusable for sound, with the figures it
/// cites measured here. Reference: linear acoustics, a piston at u0 = 1 Pa / (ρ0 c0) gives
/// a staircase of 1 Pa, then 2 Pa after the far wall's reflection. Measure: peak |p'| of the
/// bundled 1-D piston (2067 steps, sph-cpu) at its middle probe with the far face (x-max)
/// Monaghan's repulsive wall, against mirror walls. Tolerance: Monaghan's above 1 kPa
/// (the warning cites 5.7 kPa: its repulsion compresses the gas by ~0.03 ρ0c0² from the
/// first step), mirror walls' below the staircase's 2 Pa top (+5 %). `check` warns of
/// monaghan and lennard-jones faces (naming them), not of mirror walls, and not under
/// gravity (a flow, such as a dam break, may take them).
#[test]
fn check_warns_of_the_face_force_walls_that_swamp_sound() {
    let u0 = 1.0 / (1.204 * 343.25);
    let base = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replace("velocity = 0.01,", &format!("velocity = {u0},"));
    let with_walls = |model: &str| {
        base.replace(
            "walls = { default = \"mirror\" }",
            &format!("walls = {{ default = \"{model}\" }}"),
        )
    };
    let warns = |scene: &sphonic::scene::Scene, model: &str| {
        scene
            .warnings
            .iter()
            .any(|w| w.contains(&format!("sph.walls: {model} on x-max")))
    };
    let mut peaks = Vec::new();
    for model in ["monaghan", "mirror"] {
        let scene = parse(&with_walls(model));
        let (sink, summary) = run_in_memory(&scene);
        assert_eq!(summary.outcome, Outcome::Succeeded);
        let middle = scene
            .file
            .probes
            .iter()
            .position(|p| p.name == "middle")
            .unwrap();
        let peak = sphonic::analysis::peak(&sink.pressure(middle));
        println!(
            "1-D piston at 1 Pa, {model} walls, {} steps: peak |p'| mid-tube {peak:.4} Pa; warnings {:?}",
            summary.steps, scene.warnings
        );
        peaks.push(peak);
        assert_eq!(
            warns(&scene, model),
            model == "monaghan",
            "{:?}",
            scene.warnings
        );
    }
    assert!(peaks[0] > 1000.0, "Monaghan walls: peak {:.1} Pa", peaks[0]);
    assert!(
        peaks[1] < 2.1,
        "mirror walls: peak {:.4} Pa above the 2 Pa staircase",
        peaks[1]
    );
    let lj = parse(&with_walls("lennard-jones"));
    assert!(warns(&lj, "lennard-jones"), "{:?}", lj.warnings);
    let flow = parse(&with_walls("monaghan").replace("[sph]\n", "[sph]\ngravity = [-9.81]\n"));
    assert!(!warns(&flow, "monaghan"), "{:?}", flow.warnings);
}
