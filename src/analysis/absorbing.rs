//! How much FDTD's open and impedance faces reflect (`sphonic study absorbing`).
//!
//! Two measurements, each against a reference with no face to reflect from in the window:
//! - An absorbing layer (PML): a broadband pressure pulse 20 cells from the face, a probe 20
//!   cells from it too, placed so that the face's reflection reaches the probe at incidence θ.
//!   The reflection is max |p′_layer − p′_far| over max |p′_rigid − p′_far| in the window,
//!   where p′_far comes from a domain whose face is beyond the window's reach and p′_rigid
//!   from the same face rigid: 0 dB is a rigid wall's reflection, at every θ.
//! - An impedance wall: a plane pulse at incidence θ (a one-way wave, smooth over 8 cells),
//!   a probe 10 cells from the wall in a domain wide enough that its side walls are not heard
//!   in the window. R = the extremum of p′_wall − p′_far over the peak of p′_far, signed,
//!   against the plane-wave coefficient R(θ) = (Z cos θ − ρ0 c0) / (Z cos θ + ρ0 c0). The
//!   start holds the part of the wave the wall has already reflected (see
//!   `impedance_reflection`), at the R measured, found as a fixed point.
//!
//! Both are 2-D (the x-max face; θ in the x–y plane) on a 1 cm grid at Courant number 0.5.

use super::chart::{Chart, Series};
use super::dispersion::air_sound_speed;
use super::peak;
use super::study::run_in_memory;
use crate::run::Outcome;
use crate::scene::{Format, Scene};
use crate::sim::Backend;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Grid spacing of both measurements, m.
const DX: f64 = 0.01;

/// One absorbing-layer measurement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LayerCase {
    /// Layer depth in cells.
    pub cells: usize,
    /// Grading exponent of σ.
    pub order: f64,
    /// The continuum round-trip reflection R0 σmax is set from.
    pub reflection: f64,
    /// Incidence, degrees.
    pub angle: f64,
}

/// Its result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LayerPoint {
    #[serde(flatten)]
    pub case: LayerCase,
    /// The layer's reflection relative to a rigid wall's, dB.
    pub reflection_db: f64,
    /// Wall time of the layer's run against the rigid face's, same grid otherwise.
    pub seconds_per_step_with_layer: f64,
    pub seconds_per_step_without: f64,
}

/// One impedance-wall measurement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImpedanceCase {
    /// Z / (ρ0 c0).
    pub zeta: f64,
    /// Incidence, degrees.
    pub angle: f64,
}

/// Its result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImpedancePoint {
    #[serde(flatten)]
    pub case: ImpedanceCase,
    pub measured: f64,
    /// (ζ cos θ − 1) / (ζ cos θ + 1).
    pub theory: f64,
    /// Runs until the start's mirrored part agreed with the measured reflection.
    pub passes: usize,
}

fn scene(text: &str) -> Result<Scene, String> {
    Scene::parse(text, Format::Toml).map_err(|e| format!("{e}\n{text}"))
}

/// The first probe's pressure of `scene` run on `backend`, and the wall time per step.
fn run_probe(scene: &Scene, backend: Backend) -> Result<(Vec<f64>, f64), String> {
    let (sink, summary) = run_in_memory(scene, backend).map_err(|e| e.to_string())?;
    if summary.outcome != Outcome::Succeeded {
        return Err(format!("the run ended {}", summary.outcome.name()));
    }
    let steps = summary.steps.max(1) as f64;
    Ok((sink.pressure(0), summary.wall_seconds / steps))
}

/// The absorbing layer's reflection (see the module's doc).
pub fn layer_reflection(case: &LayerCase) -> Result<LayerPoint, String> {
    let d = 20.0 * DX; // source and probe from the face
    let w = 4.0 * DX; // pulse width: broadband up to about 8 cells per wavelength
    let theta = case.angle.to_radians();
    if !(0.0..80.0).contains(&case.angle) {
        return Err(format!("angle {} outside [0, 80) degrees", case.angle));
    }
    // The probe beside the source along y, on a cell centre's row so extents stay whole
    // (the incidence then differs by under 0.1°: 60° is 59.9°).
    let offset = (2.0 * d * theta.tan() / DX).round() * DX;
    let path = 2.0 * d / theta.cos();
    // The window: until the pulse reflected by the layer's closing wall has passed the
    // probe (the layer's depth there and back, at the incidence).
    let depth = case.cells as f64 * DX;
    let window = path + 2.0 * depth / theta.cos() + 5.0 * w;
    let c0 = air_sound_speed();
    let duration = window / c0;
    // Other faces so far that nothing from them reaches the probe in the window.
    let margin = ((0.5 * window + 4.0 * w) / DX).ceil() * DX;
    let x_face = margin + d;
    let (y0, y1) = (0.0, margin + offset + margin);
    let ys = margin;
    let source = [x_face - d, ys];
    let probe = [x_face - d, ys + offset];
    let make = |x_max: f64, face: &str| {
        format!(
            "version = 1\nmethod = \"fdtd\"\nduration = {duration}\n[fdtd]\ndims = 2\n\
             spacing = {DX}\ncourant = 0.5\ndomain = {{ min = [0.0, {y0}], max = [{x_max}, {y1}] }}\n\
             {face}\n[[excitation]]\nkind = \"pressure-pulse\"\ncenter = [{}, {}]\namplitude = 1.0\n\
             width = {w}\n[[probes]]\nname = \"p\"\nat = [{}, {}]\n[output]\nsample_rate = {}\n\
             diagnostics_rate = 100\nline_rate = 100\n",
            source[0],
            source[1],
            probe[0],
            probe[1],
            2.0 * c0 / DX,
        )
    };
    let far = x_face + ((0.5 * window + 2.0 * w) / DX).ceil() * DX;
    let layer = format!(
        "faces.x-max = {{ kind = \"absorbing\", thickness = {}, order = {}, reflection = {} }}",
        case.cells as f64 * DX,
        case.order,
        case.reflection
    );
    let (p_far, _) = run_probe(&scene(&make(far, ""))?, Backend::Fdtd)?;
    let (p_rigid, rigid_step) = run_probe(&scene(&make(x_face, ""))?, Backend::Fdtd)?;
    let (p_layer, layer_step) = run_probe(&scene(&make(x_face, &layer))?, Backend::Fdtd)?;
    let rigid = peak(&echo(&p_rigid, &p_far));
    let absorbed = peak(&echo(&p_layer, &p_far));
    Ok(LayerPoint {
        case: case.clone(),
        reflection_db: 20.0 * (absorbed / rigid).log10(),
        seconds_per_step_with_layer: layer_step,
        seconds_per_step_without: rigid_step,
    })
}

/// One measurement of an SPH damping zone (`sph.faces`, absorbing).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ZoneCase {
    /// 1 or 2.
    pub dims: usize,
    /// Zone depth in lattice spacings.
    pub spacings: usize,
    /// Grading exponent of σ.
    pub order: f64,
    /// The continuum round-trip reflection R0 σmax is set from.
    pub reflection: f64,
    /// Incidence, degrees (2-D only).
    pub angle: f64,
}

/// Its result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ZonePoint {
    #[serde(flatten)]
    pub case: ZoneCase,
    /// The zone's reflection relative to the bare wall's, dB.
    pub reflection_db: f64,
    /// Wall time per step of the zone's run and of the bare wall's (the zone's domain is
    /// deeper by the zone), one after the other.
    pub seconds_per_step_with_zone: f64,
    pub seconds_per_step_without: f64,
}

/// Lattice spacing of the SPH measurements, m.
pub const SPH_SPACING: f64 = 0.001;

/// What a face sends back to a probe: its series `a` less the far run's `far`.
fn echo(a: &[f64], far: &[f64]) -> Vec<f64> {
    a.iter().zip(far).map(|(x, y)| x - y).collect()
}

/// The value of largest magnitude, with its sign.
fn signed_extremum(x: &[f64]) -> f64 {
    x.iter()
        .fold(0.0f64, |m, &v| if v.abs() > m.abs() { v } else { m })
}

/// An SPH damping zone's reflection, as `layer_reflection` measures FDTD's layer: a 1 Pa
/// Gaussian pulse 8 spacings wide, 30 spacings from the face, heard by a probe beside it
/// (1-D: at the source; 2-D: offset along y so that the face's echo arrives at incidence
/// θ). The zone's scene has the domain deeper by the zone, so the zone starts where the
/// bare scene's wall stands; both end in the scene's default wall (dynamic particles). The
/// reflection is max |p′_zone − p′_far| over max |p′_wall − p′_far| in the window, p′_far
/// from a domain too deep for its face to be heard. Scene defaults otherwise (staggered
/// integrator, κ 1.3 cubic spline, no viscosity), at a fixed dt of 0.3 s / c0.
pub fn zone_reflection(case: &ZoneCase) -> Result<ZonePoint, String> {
    let s = SPH_SPACING;
    if !(1..=2).contains(&case.dims) {
        return Err(format!("dims {} is not 1 or 2", case.dims));
    }
    if case.dims == 1 && case.angle != 0.0 {
        return Err("a 1-D tube has normal incidence only".into());
    }
    if !(0.0..70.0).contains(&case.angle) {
        return Err(format!("angle {} outside [0, 70) degrees", case.angle));
    }
    let c0 = air_sound_speed();
    let d = 30.0 * s;
    let w = 8.0 * s;
    let theta = case.angle.to_radians();
    let offset = (2.0 * d * theta.tan() / s).round() * s;
    let path = 2.0 * d / theta.cos();
    let depth = case.spacings as f64 * s;
    let window = path + 2.0 * depth / theta.cos() + 5.0 * w;
    let dt = 0.3 * s / c0;
    let steps = (window / c0 / dt).ceil();
    let duration = steps * dt;
    // The other faces out of reach in the window (SPH's signals travel at c0; a kernel's
    // reach more).
    let margin = ((0.5 * window + 4.0 * w) / s).ceil() * s;
    let x_face = margin + d;
    let source_x = x_face - d;
    let (y_hi, source_y, probe) = if case.dims == 2 {
        let y_hi = margin + offset + margin;
        (y_hi, margin, format!("[{source_x}, {}]", margin + offset))
    } else {
        (0.0, 0.0, format!("{source_x}"))
    };
    let make = |x_max: f64, faces: &str| {
        let (domain, center) = if case.dims == 2 {
            (
                format!("{{ min = [0.0, 0.0], max = [{x_max}, {y_hi}] }}"),
                format!("[{source_x}, {source_y}]"),
            )
        } else {
            (
                format!("{{ min = [0.0], max = [{x_max}] }}"),
                format!("[{source_x}]"),
            )
        };
        format!(
            "version = 1\nmethod = \"sph\"\nduration = {duration}\n[sph]\ndims = {}\n\
             spacing = {s}\ndt = {dt}\ndomain = {domain}\n{faces}\n[[excitation]]\n\
             kind = \"pressure-pulse\"\ncenter = {center}\namplitude = 1.0\nwidth = {w}\n\
             [[probes]]\nname = \"p\"\nat = {probe}\n[output]\nsample_rate = {}\n\
             diagnostics_rate = 100\nline_rate = 100\n",
            case.dims,
            1.0 / dt,
        )
    };
    let far = x_face + ((0.5 * window + 2.0 * w) / s).ceil() * s;
    let zone = format!(
        "faces.x-max = {{ kind = \"absorbing\", thickness = {depth}, order = {}, reflection = {} }}",
        case.order, case.reflection
    );
    let (p_far, _) = run_probe(&scene(&make(far, ""))?, Backend::SphCpu)?;
    let (p_wall, wall_step) = run_probe(&scene(&make(x_face, ""))?, Backend::SphCpu)?;
    let (p_zone, zone_step) = run_probe(&scene(&make(x_face + depth, &zone))?, Backend::SphCpu)?;
    let bare = peak(&echo(&p_wall, &p_far));
    let absorbed = peak(&echo(&p_zone, &p_far));
    Ok(ZonePoint {
        case: case.clone(),
        reflection_db: 20.0 * (absorbed / bare).log10(),
        seconds_per_step_with_zone: zone_step,
        seconds_per_step_without: wall_step,
    })
}

/// One SPH impedance-face measurement (1-D, normal incidence).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SphImpedancePoint {
    /// Z / (ρ0 c0).
    pub zeta: f64,
    /// The first-principle wall model the face has.
    pub wall: String,
    /// The reflection relative to the same wall rigid, signed.
    pub measured: f64,
    /// (ζ − 1) / (ζ + 1).
    pub theory: f64,
    /// The rigid wall's own reflection: its echo over the incident half-pulse.
    pub rigid: f64,
}

/// An SPH impedance face's reflection at normal incidence: a 1 Pa Gaussian pulse 8 spacings
/// wide, 30 spacings from the x-max face (of model `wall`, first-principle), heard at the
/// source (1 mm lattice, scene defaults, fixed dt 0.3 s / c0). The echo is the signed
/// extremum of p′_wall − p′_far, p′_far from a domain too long for its face to be heard,
/// over the same with the face rigid; against (ζ − 1)/(ζ + 1).
pub fn sph_impedance_reflection(zeta: f64, wall: &str) -> Result<SphImpedancePoint, String> {
    let s = SPH_SPACING;
    let c0 = air_sound_speed();
    let (d, w) = (30.0 * s, 8.0 * s);
    let window = 2.0 * d + 5.0 * w;
    let dt = 0.3 * s / c0;
    let duration = (window / c0 / dt).ceil() * dt;
    let margin = ((0.5 * window + 4.0 * w) / s).ceil() * s;
    let source = margin;
    let x_face = source + d;
    let make = |x_max: f64, face: &str| {
        format!(
            "version = 1\nmethod = \"sph\"\nduration = {duration}\n[sph]\ndims = 1\n\
             spacing = {s}\ndt = {dt}\ndomain = {{ min = [0.0], max = [{x_max}] }}\n\
             walls.x-max = \"{wall}\"\n{face}\n[[excitation]]\nkind = \"pressure-pulse\"\n\
             center = [{source}]\namplitude = 1.0\nwidth = {w}\n[[probes]]\nname = \"p\"\n\
             at = {source}\n[output]\nsample_rate = {}\ndiagnostics_rate = 100\nline_rate = 100\n",
            1.0 / dt,
        )
    };
    let far = x_face + ((0.5 * window + 2.0 * w) / s).ceil() * s;
    let rho_c = crate::math::air::DENSITY * c0;
    let face = format!(
        "faces.x-max = {{ kind = \"impedance\", impedance = {} }}",
        zeta * rho_c
    );
    let (p_far, _) = run_probe(&scene(&make(far, ""))?, Backend::SphCpu)?;
    let (p_rigid, _) = run_probe(&scene(&make(x_face, ""))?, Backend::SphCpu)?;
    let (p_wall, _) = run_probe(&scene(&make(x_face, &face))?, Backend::SphCpu)?;
    let rigid = signed_extremum(&echo(&p_rigid, &p_far));
    Ok(SphImpedancePoint {
        zeta,
        wall: wall.into(),
        measured: signed_extremum(&echo(&p_wall, &p_far)) / rigid,
        theory: crate::math::plane_wave_reflection(zeta, 1.0),
        rigid: rigid / 0.5,
    })
}

/// The impedance wall's plane-wave reflection (see the module's doc).
pub fn impedance_reflection(case: &ImpedanceCase) -> Result<ImpedancePoint, String> {
    let d = 10.0 * DX; // probe from the wall
    let w = 8.0 * DX;
    let theta = case.angle.to_radians();
    if !(0.0..75.0).contains(&case.angle) {
        return Err(format!("angle {} outside [0, 75) degrees", case.angle));
    }
    let c0 = air_sound_speed();
    let lead = 4.0 * w; // the pulse's centre ahead of the probe at t = 0, along n
    let window = lead + 2.0 * d * theta.cos() + 4.0 * w;
    let duration = window / c0;
    // Side walls and the x-min face out of reach: a margin of the window (the scheme's
    // influence travels a little faster than c0 off the axes).
    let margin = (1.3 * window / DX).ceil() * DX;
    let x_wall = margin + d;
    let probe = [margin, margin];
    let center = [probe[0] - lead * theta.cos(), probe[1] - lead * theta.sin()];
    // A plane wave on an infinite wall has, at t = 0, already been reflected where its sheet
    // lies beyond the wall: each run starts with that part too, the incident sheet mirrored
    // in the wall with R(θ) (1 for the far run's rigid face). Without it, the sheet's cut at
    // the wall sends an edge wave to the probe within the window. The reflection the probe
    // records forms during the run (the sheet reaches the wall opposite the probe only after
    // t = 0), so the mirrored start does not set what is measured.
    let make = |x_max: f64, face: &str, image: f64| {
        format!(
            "version = 1\nmethod = \"fdtd\"\nduration = {duration}\n[fdtd]\ndims = 2\n\
             spacing = {DX}\ncourant = 0.5\ndomain = {{ min = [0.0, 0.0], max = [{x_max}, {}] }}\n\
             {face}\n[[excitation]]\nkind = \"plane-pulse\"\ncenter = [{}, {}]\n\
             direction = [{}, {}]\namplitude = 1.0\nwidth = {w}\n\
             [[excitation]]\nkind = \"plane-pulse\"\ncenter = [{}, {}]\n\
             direction = [{}, {}]\namplitude = {image}\nwidth = {w}\n[[probes]]\nname = \"p\"\n\
             at = [{}, {}]\n[output]\nsample_rate = {}\ndiagnostics_rate = 100\nline_rate = 100\n",
            2.0 * margin,
            center[0],
            center[1],
            theta.cos(),
            theta.sin(),
            2.0 * x_max - center[0],
            center[1],
            -theta.cos(),
            theta.sin(),
            probe[0],
            probe[1],
            2.0 * c0 / DX,
        )
    };
    let theory = crate::math::plane_wave_reflection(case.zeta, theta.cos());
    let far = x_wall + (window / DX).ceil() * DX;
    let rho_c = crate::math::air::DENSITY * c0;
    let wall = format!(
        "faces.x-max = {{ kind = \"impedance\", impedance = {} }}",
        case.zeta * rho_c
    );
    let (p_far, _) = run_probe(&scene(&make(far, "", 1.0))?, Backend::Fdtd)?;
    let incident = peak(&p_far);
    let measure = |image: f64| -> Result<f64, String> {
        let (p_wall, _) = run_probe(&scene(&make(x_wall, &wall, image))?, Backend::Fdtd)?;
        let reflected = signed_extremum(&echo(&p_wall, &p_far));
        Ok(reflected / incident)
    };
    // The start's mirrored part is set to the reflection measured with it, until the two
    // agree: the fixed point is the scheme's own R, whatever the first guess (here the plane
    // wave's; an edge wave of the start's error reaches the probe at a third of its size at
    // 60°, so each pass divides the guess's error by three or more).
    let mut image = theory;
    let mut measured = measure(image)?;
    let mut passes = 1;
    while (measured - image).abs() > 2e-5 && passes < 12 {
        image = measured;
        measured = measure(image)?;
        passes += 1;
    }
    Ok(ImpedancePoint {
        case: case.clone(),
        measured,
        theory,
        passes,
    })
}

/// One measured series per distinct `key` of `points` (in first-seen order), each of its
/// points' `xy` sorted by x.
fn series_by_key<P>(
    points: &[P],
    key: impl Fn(&P) -> String,
    xy: impl Fn(&P) -> (f64, f64),
) -> Vec<Series> {
    let mut keys: Vec<String> = Vec::new();
    for p in points {
        if !keys.contains(&key(p)) {
            keys.push(key(p));
        }
    }
    keys.into_iter()
        .map(|name| {
            let mut pts: Vec<(f64, f64)> =
                points.iter().filter(|p| key(p) == name).map(&xy).collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series::measured(name, pts)
        })
        .collect()
}

/// Writes absorbing.{csv,json} and the charts into `dir`.
pub fn write(
    dir: &Path,
    layers: &[LayerPoint],
    walls: &[ImpedancePoint],
) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv = String::from(
        "measure,cells,order,reflection_r0,angle_deg,reflection_db,seconds_per_step_with_layer,\
         seconds_per_step_without,zeta,measured,theory\n",
    );
    for p in layers {
        csv.push_str(&format!(
            "layer,{},{},{:e},{},{:.3},{:.4e},{:.4e},,,\n",
            p.case.cells,
            p.case.order,
            p.case.reflection,
            p.case.angle,
            p.reflection_db,
            p.seconds_per_step_with_layer,
            p.seconds_per_step_without
        ));
    }
    for p in walls {
        csv.push_str(&format!(
            "impedance,,,,{},,,,{},{:.5},{:.5}\n",
            p.case.angle, p.case.zeta, p.measured, p.theory
        ));
    }
    let csv_path = dir.join("absorbing.csv");
    std::fs::write(&csv_path, csv).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let json_path = dir.join("absorbing.json");
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "layers": layers,
        "impedance": walls,
    }))
    .map_err(|e| e.to_string())?;
    std::fs::write(&json_path, json).map_err(|e| format!("{}: {e}", json_path.display()))?;
    let mut written = vec![csv_path, json_path];
    let machine = crate::bench::Machine::detect();
    if !layers.is_empty() {
        let key = |p: &LayerPoint| {
            format!(
                "order {}, R0 {:e}, {}°",
                p.case.order, p.case.reflection, p.case.angle
            )
        };
        let series = series_by_key(layers, key, |p| (p.case.cells as f64, p.reflection_db));
        let chart = Chart {
            title: "FDTD absorbing layer: reflection against thickness".into(),
            x_label: "layer thickness (cells)".into(),
            y_label: "reflection relative to a rigid wall (dB)".into(),
            x_log: false,
            y_log: false,
            series,
            caption: format!(
                "2-D, 1 cm grid, Courant 0.5, Gaussian pulse of width 4 cells; {} ({} threads)",
                machine.cpu, machine.threads
            ),
            legend_left: false,
        };
        written.extend(chart.write(dir, "absorbing-layer")?);
    }
    if !walls.is_empty() {
        let mut zetas: Vec<f64> = walls.iter().map(|p| p.case.zeta).collect();
        zetas.sort_by(f64::total_cmp);
        zetas.dedup();
        let mut series = Vec::new();
        for z in zetas {
            let mut measured: Vec<(f64, f64)> = walls
                .iter()
                .filter(|p| p.case.zeta == z)
                .map(|p| (p.case.angle, p.measured))
                .collect();
            measured.sort_by(|a, b| a.0.total_cmp(&b.0));
            let theory: Vec<(f64, f64)> = (0..=75)
                .map(|a| {
                    let cos = (a as f64).to_radians().cos();
                    (a as f64, crate::math::plane_wave_reflection(z, cos))
                })
                .collect();
            series.push(Series::measured(format!("Z = {z} ρ0c0, FDTD"), measured));
            series.push(Series::line(
                format!("Z = {z} ρ0c0, (Z cos θ − ρ0c0)/(Z cos θ + ρ0c0)"),
                theory,
            ));
        }
        let chart = Chart {
            title: "FDTD impedance wall: plane-wave reflection against incidence".into(),
            x_label: "incidence θ (degrees)".into(),
            y_label: "reflection coefficient R".into(),
            x_log: false,
            y_log: false,
            series,
            caption: format!(
                "2-D, 1 cm grid, Courant 0.5, plane pulse of width 8 cells; {} ({} threads)",
                machine.cpu, machine.threads
            ),
            legend_left: false,
        };
        written.extend(chart.write(dir, "impedance-wall")?);
    }
    Ok(written)
}

/// Writes absorbing-sph.{csv,json} and the chart of SPH's damping zones into `dir`.
pub fn write_zones(
    dir: &Path,
    zones: &[ZonePoint],
    walls: &[SphImpedancePoint],
) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv = String::from(
        "dims,spacings,order,reflection_r0,angle_deg,reflection_db,seconds_per_step_with_zone,\
         seconds_per_step_without\n",
    );
    for p in zones {
        csv.push_str(&format!(
            "{},{},{},{:e},{},{:.3},{:.4e},{:.4e}\n",
            p.case.dims,
            p.case.spacings,
            p.case.order,
            p.case.reflection,
            p.case.angle,
            p.reflection_db,
            p.seconds_per_step_with_zone,
            p.seconds_per_step_without
        ));
    }
    let csv_path = dir.join("absorbing-sph.csv");
    std::fs::write(&csv_path, csv).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let mut written = vec![csv_path];
    if !walls.is_empty() {
        let mut csv = String::from("zeta,wall,measured,theory,rigid_echo\n");
        for p in walls {
            csv.push_str(&format!(
                "{},{},{:.5},{:.5},{:.5}\n",
                p.zeta, p.wall, p.measured, p.theory, p.rigid
            ));
        }
        let path = dir.join("absorbing-sph-impedance.csv");
        std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
        written.push(path);
    }
    let json_path = dir.join("absorbing-sph.json");
    let json =
        serde_json::to_string_pretty(&serde_json::json!({ "zones": zones, "impedance": walls }))
            .map_err(|e| e.to_string())?;
    std::fs::write(&json_path, json).map_err(|e| format!("{}: {e}", json_path.display()))?;
    written.push(json_path);
    if zones.is_empty() {
        return Ok(written);
    }
    let key = |p: &ZonePoint| {
        format!(
            "{}-D, order {}, R0 {:e}, {}°",
            p.case.dims, p.case.order, p.case.reflection, p.case.angle
        )
    };
    let series = series_by_key(zones, key, |p| (p.case.spacings as f64, p.reflection_db));
    let machine = crate::bench::Machine::detect();
    let chart = Chart {
        title: "SPH damping zone: reflection against depth".into(),
        x_label: "zone depth (lattice spacings)".into(),
        y_label: "reflection relative to the bare wall (dB)".into(),
        x_log: false,
        y_log: false,
        series,
        caption: format!(
            "sph-cpu, 1 mm lattice, scene defaults, Gaussian pulse of width 8 spacings; {} ({} \
             threads)",
            machine.cpu, machine.threads
        ),
        legend_left: false,
    };
    written.extend(chart.write(dir, "absorbing-sph")?);
    Ok(written)
}
