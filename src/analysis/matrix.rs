//! Study `matrix`: the stability matrix of SPH for long acoustic runs (issue 17). Each cell
//! is one setting (a stabilisation variant, `dispersion::VARIANTS`) run on one case:
//! dimension × wall model × excitation × level, for 20 tube transits or 50 periods. Each
//! is classified stable, diverged or inaccurate against its linear (or, for a loud piston
//! step, exact shock) reference, with a measure that does not punish a small phase-speed
//! error accumulated over a long run:
//!
//! - `constant`: a piston at x = 0 moving at u0 (0.2 ms ramp) into a closed tube of 0.5 m.
//!   Linear: every plateau n ρ0 c0 u0 within 1 % at three probes (the median of the
//!   samples within 0.3 ρ0 c0 u0 of each level) and the largest |p'| within 2 % of the
//!   staircase's top. Loud: the first plateau within 1 % of the exact shock the piston
//!   drives (p2 from the Rankine–Hugoniot piston relation, ≈ 1.2 % above ρ0 c0 u0 at
//!   Mach 0.02), later levels not judged (the gas is compressed by tens of per cent).
//! - `sine-1k`, `sine-5k`: a sine piston in a tube 25.5 wavelengths long, so no reflection
//!   returns to the probes within 50 periods. Judged: the relative L2 error of the pressure
//!   half a wavelength from the piston against ρ0 c0 u(t − x/c0), over the whole run (at
//!   Mach 0.02, σ = x/x̄ = 0.076 there: Fubini's second harmonic is 4 % of the first).
//!   Linear only: the loss between 2 and 12 wavelengths (at most 0.5 dB per 10, the
//!   issue's figure) and the grid noise of the last line (at most 1 % of the energy above
//!   half the lattice's Nyquist wavenumber; `dispersion::grid_noise`).
//! - `pulse`: a Gaussian pulse four spacings wide in a closed box 0.2 m long (0.1 m across
//!   in 2-D, 0.05 m in 3-D), every face the wall model. Linear: the acoustic energy (Σ ½ m
//!   v² + V p'² / (2 ρ0 c0²)) within 1 % of its start throughout. Loud: not above 10 % of
//!   it (the second-order energy of a Mach 0.02 wave differs from the total by a few per
//!   cent; more is growth).
//!
//! Linear is 1 Pa (the piston's u0 = 1 Pa / (ρ0 c0)); loud is Mach 0.02 (u0 = 0.02 c0,
//! the pulse 0.02 ρ0 c0²). One spacing for every case (3.43 mm by default: 20 particles per
//! wavelength at 5 kHz, 100 at 1 kHz), so the frequencies differ in resolution, as they do
//! for a user.

use super::dispersion::{grid_noise, variant_lines};
use super::stability::Class;
use super::study::{run_in_memory, validate_variant};
use crate::run::Outcome;
use crate::scene::Format;
use crate::sim::Backend;
use std::collections::BTreeMap;

/// The wall models a matrix covers by default: every particle model.
pub const WALLS: [&str; 5] = [
    "dynamic",
    "mirror",
    "mirror-corner",
    "adami",
    "first-principle-lattice-mirrored",
];

/// The excitations, by name.
pub const EXCITATIONS: [&str; 4] = ["constant", "sine-1k", "sine-5k", "pulse"];

/// The amplitudes, by name.
pub const LEVELS: [&str; 2] = ["linear", "loud"];

// The scenes' medium: the default air (PHYSICS.md §0).
use super::dispersion::air_sound_speed as c0;
use crate::math::air::{DENSITY as RHO0, GAMMA, PRESSURE as P0};

/// One cell's setting.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MatrixCase {
    pub dims: usize,
    pub walls: String,
    pub excitation: String,
    pub level: String,
    pub variant: String,
    /// Lattice spacing, m.
    pub spacing: f64,
    /// kappa = h / spacing.
    pub kappa: f64,
    /// Tube transits of the constant piston and the pulse.
    pub transits: f64,
    /// Periods of the sine pistons.
    pub periods: f64,
}

/// One measured cell.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MatrixCell {
    #[serde(flatten)]
    pub case: MatrixCase,
    pub class: Class,
    pub backend: String,
    pub steps: u64,
    pub wall_seconds: f64,
    /// Why, in words: the divergence, or each judged measure against its tolerance.
    pub detail: String,
    /// The measures by name (`worst_plateau`, `largest_over_staircase`, `first_plateau`,
    /// `l2_half_wavelength`, `loss_db_per_10_wavelengths`, `grid_noise`,
    /// `acoustic_energy_drift`), each a fraction or dB.
    pub measures: BTreeMap<String, f64>,
}

fn loud(level: &str) -> bool {
    level == "loud"
}

/// The excitation's frequency (sine pistons), Hz.
fn frequency(excitation: &str) -> Option<f64> {
    match excitation {
        "sine-1k" => Some(1000.0),
        "sine-5k" => Some(5000.0),
        _ => None,
    }
}

/// The piston velocity (amplitude) of a level, m/s.
fn piston_speed(level: &str) -> f64 {
    if loud(level) {
        0.02 * c0()
    } else {
        1.0 / (RHO0 * c0())
    }
}

/// Checks a case's names and numbers before anything runs.
pub fn check_case(case: &MatrixCase) -> Result<(), String> {
    if !(1..=3).contains(&case.dims) {
        return Err(format!("--dims: 1, 2 or 3, got {}", case.dims));
    }
    if !WALLS.contains(&case.walls.as_str()) {
        return Err(format!(
            "--walls: unknown wall model {:?}: give one of {}",
            case.walls,
            WALLS.join(", ")
        ));
    }
    if !EXCITATIONS.contains(&case.excitation.as_str()) {
        return Err(format!(
            "--excitations: unknown excitation {:?}: give one of {}",
            case.excitation,
            EXCITATIONS.join(", ")
        ));
    }
    if !LEVELS.contains(&case.level.as_str()) {
        return Err(format!(
            "--levels: unknown level {:?}: give linear or loud",
            case.level
        ));
    }
    variant_lines(&case.variant).map_err(|e| format!("--variants: {e}"))?;
    if !(case.spacing.is_finite() && case.spacing > 0.0 && case.spacing <= 0.02) {
        return Err(format!(
            "--spacing: a positive length up to 0.02 m, got {}",
            case.spacing
        ));
    }
    if !(case.transits.is_finite() && case.transits >= 1.0) {
        return Err(format!("--transits: at least 1, got {}", case.transits));
    }
    // The loss window runs from period 13 to 38 (the front past 12 wavelengths, the far
    // end's reflection not yet back).
    if !(case.periods.is_finite() && (20.0..=50.0).contains(&case.periods)) {
        return Err(format!(
            "--periods: 20 to 50 (the tube is 25.5 wavelengths: a reflection reaches the \
             first probe after 50.5), got {}",
            case.periods
        ));
    }
    Ok(())
}

/// The cross-section of a tube or box: `across` metres in each of the dims − 1 directions.
fn domain(dims: usize, length: f64, across: f64) -> String {
    let max: Vec<String> = std::iter::once(length)
        .chain(std::iter::repeat_n(across, dims - 1))
        .map(|v| format!("{v}"))
        .collect();
    format!(
        "{{ min = [{}], max = [{}] }}",
        vec!["0.0"; dims].join(", "),
        max.join(", ")
    )
}

/// A point at x on the axis of a tube (the middle of its cross-section).
fn on_axis(dims: usize, x: f64, across: f64) -> String {
    if dims == 1 {
        return format!("{x}");
    }
    let rest: Vec<String> = std::iter::repeat_n(format!("{}", 0.5 * across), dims - 1).collect();
    format!("[{x}, {}]", rest.join(", "))
}

/// `x` rounded to a whole number of spacings (at least one), as the lattice needs.
fn whole(x: f64, s: f64) -> f64 {
    (x / s).round().max(1.0) * s
}

/// The length of a case's tube or box, m.
fn length(case: &MatrixCase) -> f64 {
    let l = match frequency(&case.excitation) {
        Some(f) => 25.5 * c0() / f,
        None if case.excitation == "pulse" => 0.2,
        None => 0.5,
    };
    whole(l, case.spacing)
}

/// The case's scene, as TOML.
pub fn scene_text(case: &MatrixCase) -> Result<String, String> {
    check_case(case)?;
    let d = case.dims;
    let s = case.spacing;
    let l = length(case);
    let c = c0();
    // Four spacings across a tube (each particle sees both side walls at κ 1); a box is
    // half (2-D) or a quarter (3-D) as wide as long.
    let across = match (case.excitation.as_str(), d) {
        ("pulse", 2) => whole(0.1, s),
        ("pulse", _) => whole(0.05, s),
        _ => 4.0 * s,
    };
    let u0 = piston_speed(&case.level);
    let mut body = String::new();
    let duration;
    match case.excitation.as_str() {
        "constant" => {
            duration = case.transits * l / c;
            body.push_str(&format!(
                "piston = {{ face = \"x-min\", motion = {{ kind = \"constant\", velocity = {u0}, ramp = 0.0002 }} }}\n"
            ));
        }
        "pulse" => {
            duration = case.transits * l / c;
        }
        _ => {
            let f = frequency(&case.excitation).expect("a sine");
            duration = case.periods / f;
            body.push_str(&format!(
                "piston = {{ face = \"x-min\", motion = {{ kind = \"sine\", amplitude = {u0}, frequency = {f} }} }}\n"
            ));
        }
    }
    let mut tail = String::new();
    let mut output = String::new();
    match case.excitation.as_str() {
        "constant" => {
            for (name, x) in [("quarter", 0.25), ("middle", 0.5), ("three-quarters", 0.75)] {
                tail.push_str(&format!(
                    "[[probes]]\nname = \"{name}\"\nat = {}\n",
                    on_axis(d, x * l, across)
                ));
            }
            output.push_str("sample_rate = 100000\n");
        }
        "pulse" => {
            let amplitude = if loud(&case.level) {
                0.02 * RHO0 * c * c
            } else {
                1.0
            };
            let center = if d == 1 {
                format!("[{}]", 0.45 * l)
            } else {
                format!(
                    "[{}, {}]",
                    0.45 * l,
                    vec![format!("{}", 0.5 * across); d - 1].join(", ")
                )
            };
            tail.push_str(&format!(
                "[[excitation]]\nkind = \"pressure-pulse\"\ncenter = {center}\namplitude = {amplitude}\nwidth = {}\n",
                4.0 * s
            ));
            tail.push_str(&format!(
                "[[probes]]\nname = \"middle\"\nat = {}\n",
                on_axis(d, 0.5 * l, across)
            ));
            output.push_str(&format!(
                "sample_rate = 20000\ndiagnostics_rate = {}\n",
                100.0 / duration
            ));
        }
        _ => {
            let f = frequency(&case.excitation).expect("a sine");
            let lambda = c / f;
            for (name, x) in [
                ("half-wavelength", 0.5),
                ("two-wavelengths", 2.0),
                ("twelve-wavelengths", 12.0),
            ] {
                tail.push_str(&format!(
                    "[[probes]]\nname = \"{name}\"\nat = {}\n",
                    on_axis(d, x * lambda, across)
                ));
            }
            tail.push_str(&format!(
                "[[lines]]\nname = \"tube\"\nfrom = {}\nto = {}\npoints = {}\n",
                on_axis(d, 0.0, across),
                on_axis(d, l, across),
                (l / s).round() as usize + 1
            ));
            output.push_str(&format!(
                "sample_rate = {}\nline_rate = {}\n",
                64.0 * f,
                f / 10.0
            ));
        }
    }
    Ok(format!(
        r#"version = 1
name = "matrix-{d}d-{walls}-{excitation}-{level}-{variant}"
method = "sph"
duration = {duration}
[sph]
dims = {d}
spacing = {s}
kappa = {kappa}
cfl = 0.3
domain = {domain}
walls = {{ default = "{walls}" }}
{body}{extra}
{tail}[output]
{output}"#,
        walls = case.walls,
        excitation = case.excitation,
        level = case.level,
        variant = case.variant.replace('+', "-"),
        kappa = case.kappa,
        domain = domain(d, l, across),
        extra = variant_lines(&case.variant)?,
    ))
}

/// The pressure p2 − p0 behind the shock a piston moving at u drives into gas at rest
/// (γ, p0, ρ0): the root of u = (p − p0) √(A / (p + B)), A = 2 / ((γ + 1) ρ0),
/// B = (γ − 1) / (γ + 1) p0 (Toro, Eq. 4.21), by bisection.
pub fn piston_shock_pressure(gamma: f64, p0: f64, rho0: f64, u: f64) -> f64 {
    let a = 2.0 / ((gamma + 1.0) * rho0);
    let b = (gamma - 1.0) / (gamma + 1.0) * p0;
    let speed = |p: f64| (p - p0) * (a / (p + b)).sqrt();
    let (mut lo, mut hi) = (p0, p0 + 10.0 * rho0 * (gamma * p0 / rho0).sqrt() * u + 1.0);
    while speed(hi) < u {
        hi = p0 + 2.0 * (hi - p0);
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if speed(mid) < u { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi) - p0
}

/// A plateau of a staircase: the median of the samples of `p` within 0.3 `step` of
/// `level`, relative to it; None with fewer than 20 such samples.
pub fn plateau(p: &[f64], level: f64, step: f64) -> Option<f64> {
    let mut near: Vec<f64> = p
        .iter()
        .copied()
        .filter(|x| (x - level).abs() < 0.3 * step)
        .collect();
    if near.len() < 20 {
        return None;
    }
    near.sort_by(f64::total_cmp);
    Some(near[near.len() / 2] / level - 1.0)
}

/// Runs one cell and classifies it.
pub fn run_cell(
    case: &MatrixCase,
    backend: Backend,
    l2_threshold: f64,
) -> Result<MatrixCell, String> {
    let text = scene_text(case)?;
    let (file, _) = crate::scene::parse_file(&text, Format::Toml).map_err(|e| e.to_string())?;
    let scene = validate_variant(&file).map_err(|e| format!("{}: {e}", case.variant))?;
    let mut cell = MatrixCell {
        case: case.clone(),
        class: Class::Stable,
        backend: backend.as_str().to_string(),
        steps: 0,
        wall_seconds: 0.0,
        detail: String::new(),
        measures: BTreeMap::new(),
    };
    let (sink, summary) = match run_in_memory(&scene, backend) {
        Ok(r) => r,
        Err(e) => {
            cell.class = Class::Failed;
            cell.detail = e.to_string();
            return Ok(cell);
        }
    };
    cell.backend = summary.info.backend.to_string();
    cell.steps = summary.steps;
    cell.wall_seconds = summary.wall_seconds;
    match &summary.outcome {
        Outcome::Succeeded => {}
        Outcome::Diverged(d) => {
            cell.class = Class::Diverged;
            cell.detail = format!(
                "diverged at t = {:.3e} s, step {} ({}): {}",
                d.time, d.step, d.location, d.cause
            );
            return Ok(cell);
        }
        other => {
            cell.class = Class::Failed;
            cell.detail = other.name().to_string();
            return Ok(cell);
        }
    }
    let rho_c = RHO0 * c0();
    let u0 = piston_speed(&case.level);
    let times: Vec<f64> = sink.frames.iter().map(|f| f.time).collect();
    let probe =
        |i: usize| -> Vec<f64> { sink.frames.iter().map(|f| f.values[i].pressure).collect() };
    // (name, value, tolerance): judged; (name, value): reported only.
    let mut judged: Vec<(&str, f64, f64)> = Vec::new();
    let mut noted: Vec<(&str, f64)> = Vec::new();
    match case.excitation.as_str() {
        "constant" if !loud(&case.level) => {
            let step = rho_c * u0;
            let levels = case.transits.floor() as usize;
            let (mut worst, mut largest) = (0.0f64, 0.0f64);
            for i in 0..3 {
                let p = probe(i);
                largest = largest.max(super::peak(&p));
                for n in 1..=levels {
                    if let Some(e) = plateau(&p, n as f64 * step, step) {
                        worst = worst.max(e.abs());
                    }
                }
            }
            judged.push(("worst_plateau", worst, 0.01));
            judged.push((
                "largest_over_staircase",
                (largest / (levels as f64 * step) - 1.0).abs(),
                0.02,
            ));
        }
        "constant" => {
            let p2 = piston_shock_pressure(GAMMA, P0, RHO0, u0);
            let first = plateau(&probe(0), p2, p2).unwrap_or(f64::INFINITY);
            judged.push(("first_plateau", first.abs(), 0.01));
            noted.push(("shock_over_linear", p2 / (rho_c * u0) - 1.0));
        }
        "pulse" => {
            let e: Vec<f64> = sink
                .diagnostics
                .iter()
                .filter_map(|d| d.figures.get("acoustic_energy").and_then(|v| v.as_f64()))
                .collect();
            let drift = match e.first() {
                Some(&e0) if e0 > 0.0 => e.iter().map(|x| x / e0 - 1.0).collect::<Vec<_>>(),
                _ => return Err("the run recorded no acoustic energy".into()),
            };
            if loud(&case.level) {
                let growth = drift.iter().fold(f64::MIN, |m, &x| m.max(x));
                judged.push(("acoustic_energy_growth", growth, 0.1));
            } else {
                let worst = drift.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                judged.push(("acoustic_energy_drift", worst, 0.01));
            }
        }
        _ => {
            let f = frequency(&case.excitation).expect("a sine");
            let lambda = c0() / f;
            let w = 2.0 * std::f64::consts::PI * f;
            let x = 0.5 * lambda;
            let reference: Vec<f64> = times
                .iter()
                .map(|&t| {
                    let tau = t - x / c0();
                    if tau > 0.0 {
                        rho_c * u0 * (w * tau).sin()
                    } else {
                        0.0
                    }
                })
                .collect();
            judged.push((
                "l2_half_wavelength",
                super::relative_l2(&probe(0), &reference),
                l2_threshold,
            ));
            let period = 1.0 / f;
            let t1 = (case.periods.min(38.0)) * period;
            let magnitude = |i: usize| {
                let (re, im) =
                    super::dispersion::amplitude(&times, &probe(i), f, 13.0 * period, t1);
                (re * re + im * im).sqrt()
            };
            // dB lost from 2 to 12 wavelengths, i.e. per 10 wavelengths travelled.
            let loss = 20.0 * (magnitude(1) / magnitude(2)).log10();
            let noise = sink
                .lines
                .last()
                .and_then(|l| l.first())
                .map(|l| grid_noise(&l.pressure))
                .unwrap_or(0.0);
            if loud(&case.level) {
                noted.push(("loss_db_per_10_wavelengths", loss));
                noted.push(("grid_noise", noise));
            } else {
                judged.push(("loss_db_per_10_wavelengths", loss.abs(), 0.5));
                judged.push(("grid_noise", noise, 0.01));
            }
        }
    }
    let mut words = Vec::new();
    for (name, value, tol) in &judged {
        cell.measures.insert(name.to_string(), *value);
        let bad = !(value.is_finite() && *value <= *tol);
        if bad {
            cell.class = Class::Inaccurate;
        }
        words.push(format!(
            "{name} {value:.3e} {} {tol}",
            if bad { ">" } else { "<=" }
        ));
    }
    for (name, value) in &noted {
        cell.measures.insert(name.to_string(), *value);
        words.push(format!("{name} {value:.3e} (not judged)"));
    }
    cell.detail = words.join("; ");
    Ok(cell)
}

fn level_words(level: &str) -> &'static str {
    if loud(level) { "Mach 0.02" } else { "1 Pa" }
}

/// Writes matrix.csv, matrix.json and, per dimension D and level L, the map matrix-Dd-L
/// (rows: wall × excitation; columns: variants).
pub fn write(
    dir: &std::path::Path,
    cells: &[MatrixCell],
) -> Result<Vec<std::path::PathBuf>, String> {
    use super::chart::MapChart;
    use super::study::csv_field;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv = String::from(
        "dims,walls,excitation,level,variant,spacing,kappa,backend,class,steps,wall_seconds,detail\n",
    );
    for c in cells {
        let k = &c.case;
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{:.3},{}\n",
            k.dims,
            k.walls,
            k.excitation,
            k.level,
            k.variant,
            k.spacing,
            k.kappa,
            c.backend,
            c.class.name(),
            c.steps,
            c.wall_seconds,
            csv_field(&c.detail)
        ));
    }
    let csv_path = dir.join("matrix.csv");
    std::fs::write(&csv_path, csv).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let json_path = dir.join("matrix.json");
    let json = serde_json::to_string_pretty(cells).map_err(|e| e.to_string())?;
    std::fs::write(&json_path, json).map_err(|e| format!("{}: {e}", json_path.display()))?;
    let mut written = vec![csv_path, json_path];
    let machine = crate::bench::Machine::detect();
    let mut maps: Vec<(usize, String)> = Vec::new();
    for c in cells {
        let key = (c.case.dims, c.case.level.clone());
        if !maps.contains(&key) {
            maps.push(key);
        }
    }
    maps.sort();
    for (d, level) in maps {
        let here: Vec<&MatrixCell> = cells
            .iter()
            .filter(|c| c.case.dims == d && c.case.level == level)
            .collect();
        let mut variants: Vec<String> = Vec::new();
        let mut rows: Vec<String> = Vec::new();
        let row = |c: &MatrixCell| format!("{} / {}", c.case.walls, c.case.excitation);
        for c in &here {
            if !variants.contains(&c.case.variant) {
                variants.push(c.case.variant.clone());
            }
            if !rows.contains(&row(c)) {
                rows.push(row(c));
            }
        }
        let map = MapChart {
            title: format!("{d}-D stability matrix, {level} ({})", level_words(&level)),
            x_label: "variant".into(),
            y_label: "walls / excitation".into(),
            x_values: variants.clone(),
            y_values: rows.clone(),
            cells: here
                .iter()
                .map(|c| {
                    let x = variants
                        .iter()
                        .position(|v| *v == c.case.variant)
                        .unwrap_or(0);
                    let y = rows.iter().position(|r| *r == row(c)).unwrap_or(0);
                    (x, y, c.class as usize, c.class.name().to_string())
                })
                .collect(),
            classes: vec!["stable", "diverged", "inaccurate", "failed"],
            caption: format!(
                "spacing {} m; constant piston and pulse: {} transits, sines: {} periods; {} ({} threads)",
                here[0].case.spacing,
                here[0].case.transits,
                here[0].case.periods,
                machine.cpu,
                machine.threads
            ),
        };
        written.extend(map.write(dir, &format!("matrix-{d}d-{level}"))?);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(dims: usize, excitation: &str, level: &str) -> MatrixCase {
        MatrixCase {
            dims,
            walls: "adami".into(),
            excitation: excitation.into(),
            level: level.into(),
            variant: "staggered".into(),
            spacing: 0.00343,
            kappa: 1.0,
            transits: 20.0,
            periods: 50.0,
        }
    }

    #[test]
    fn every_case_makes_a_valid_scene() {
        for d in 1..=3 {
            for e in EXCITATIONS {
                for l in LEVELS {
                    let text = scene_text(&case(d, e, l)).unwrap();
                    let (file, _) = crate::scene::parse_file(&text, Format::Toml)
                        .unwrap_or_else(|e| panic!("{e}\n{text}"));
                    validate_variant(&file).unwrap_or_else(|e| panic!("{e}\n{text}"));
                }
            }
        }
    }

    #[test]
    fn bad_names_are_refused_by_option() {
        let mut c = case(1, "constant", "linear");
        c.walls = "glass".into();
        assert!(scene_text(&c).unwrap_err().contains("--walls"));
        let mut c = case(1, "sine-2k", "linear");
        assert!(scene_text(&c).unwrap_err().contains("--excitations"));
        c.excitation = "pulse".into();
        c.level = "deafening".into();
        assert!(scene_text(&c).unwrap_err().contains("--levels"));
        let mut c = case(1, "sine-1k", "linear");
        c.periods = 60.0;
        assert!(scene_text(&c).unwrap_err().contains("--periods"));
    }

    /// Reference: the weak-shock limit p2 − p0 → ρ0 c0 u (1 + (γ + 1) M / 4) and a strong
    /// case solved by hand from Toro's relation.
    #[test]
    fn the_piston_shock_follows_the_rankine_hugoniot_relation() {
        let c = c0();
        let u = 0.02 * c;
        let p = piston_shock_pressure(GAMMA, P0, RHO0, u);
        let weak = RHO0 * c * u * (1.0 + 0.25 * (GAMMA + 1.0) * 0.02);
        assert!((p / weak - 1.0).abs() < 2e-4, "{p} vs {weak}");
        let a = 2.0 / ((GAMMA + 1.0) * RHO0);
        let b = (GAMMA - 1.0) / (GAMMA + 1.0) * P0;
        let back = p * (a / (p + P0 + b)).sqrt();
        assert!((back / u - 1.0).abs() < 1e-12);
    }
}
