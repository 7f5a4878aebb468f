//! `sphonic study`: the studies of `sphonic::analysis`, run from the command line.

use super::{EXIT_FAILED, EXIT_USAGE, load_scene, write_outputs};
use crate::Study;
use sphonic::sim::Backend;
use std::path::PathBuf;
use std::process::ExitCode;

pub(crate) fn cmd_study(study: Study) -> ExitCode {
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
        Study::Reverberation {
            scene,
            absorption,
            backend,
            out,
        } => {
            use sphonic::analysis::reverberation::{reverberation, write};
            let base = match load_scene(&scene) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let backend = backend.unwrap_or(Backend::Auto);
            let mut rooms = Vec::new();
            if absorption.is_empty() {
                rooms.push((base.name.clone(), base.clone()));
            }
            for &alpha in &absorption {
                match sphonic::analysis::reverberation::with_absorption(&base.file, alpha) {
                    Ok(s) => rooms.push((format!("alpha {alpha}"), s)),
                    Err(e) => {
                        eprintln!("error: --absorption {alpha}: {e}");
                        return ExitCode::from(EXIT_USAGE);
                    }
                }
            }
            eprintln!("reverberation study: {} room(s)", rooms.len());
            let mut results = Vec::new();
            for (label, room) in &rooms {
                match reverberation(room, backend) {
                    Ok(r) => {
                        let theory = r.theory.as_ref().map_or(String::new(), |t| {
                            format!(
                                "; mean absorption {:.3}: Eyring {:.4} s, Sabine {:.4} s",
                                t.mean_absorption, t.eyring, t.sabine
                            )
                        });
                        eprintln!("  {label}: {:.1} s{theory}", r.wall_seconds);
                        for rec in &r.receivers {
                            let f =
                                |v: Option<f64>| v.map_or("n/a".into(), |x| format!("{x:.4} s"));
                            let against = match (&r.theory, rec.t30.or(rec.t20)) {
                                (Some(t), Some(v)) => {
                                    format!(
                                        " ({:+.1} % against Eyring)",
                                        100.0 * (v / t.eyring - 1.0)
                                    )
                                }
                                _ => String::new(),
                            };
                            eprintln!(
                                "    {}: T20 {}, T30 {}{against}; image sources T30 {}",
                                rec.probe,
                                f(rec.t20),
                                f(rec.t30),
                                f(rec.image_source_t30)
                            );
                        }
                        results.push((label.clone(), r));
                    }
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(EXIT_FAILED);
                    }
                }
            }
            write_outputs(write(&out, &results))
        }
        Study::Absorbing {
            method: crate::AbsorbingMethod::Sph,
            dims,
            cells,
            orders,
            reflections,
            angles,
            zetas,
            out,
            ..
        } => {
            use sphonic::analysis::absorbing::{
                ZoneCase, sph_impedance_reflection, write_zones, zone_reflection,
            };
            let angles_of = |d: usize| if d == 1 { vec![0.0] } else { angles.clone() };
            let total: usize = dims
                .iter()
                .map(|&d| cells.len() * orders.len() * reflections.len() * angles_of(d).len())
                .sum();
            eprintln!("absorbing study: {total} measurements (SPH damping zones)");
            let mut cases = Vec::new();
            for &d in &dims {
                for &order in &orders {
                    for &reflection in &reflections {
                        for angle in angles_of(d) {
                            for &c in &cells {
                                cases.push(ZoneCase {
                                    dims: d,
                                    spacings: c,
                                    order,
                                    reflection,
                                    angle,
                                });
                            }
                        }
                    }
                }
            }
            let zones = match measure_all(&cases, zone_reflection, |p| {
                let c = &p.case;
                format!(
                    "{}-D zone {:>3} spacings, order {}, R0 {:e}, {:>4}°: {:+7.2} dB  ({:.3e} \
                     s/step, bare wall {:.3e})",
                    c.dims,
                    c.spacings,
                    c.order,
                    c.reflection,
                    c.angle,
                    p.reflection_db,
                    p.seconds_per_step_with_zone,
                    p.seconds_per_step_without
                )
            }) {
                Ok(z) => z,
                Err(code) => return code,
            };
            let wall = "first-principle-lattice-mirrored";
            let walls = match measure_all(
                &zetas,
                |&zeta| sph_impedance_reflection(zeta, wall),
                |p| {
                    format!(
                        "1-D impedance face Z = {} ρ0c0 ({wall}): R = {:+.4} (plane wave \
                         {:+.4}, difference {:+.4})",
                        p.zeta,
                        p.measured,
                        p.theory,
                        p.measured - p.theory
                    )
                },
            ) {
                Ok(w) => w,
                Err(code) => return code,
            };
            write_outputs(write_zones(&out, &zones, &walls))
        }
        Study::Absorbing {
            cells,
            orders,
            reflections,
            angles,
            zetas,
            wall_angles,
            out,
            ..
        } => {
            use sphonic::analysis::absorbing::{
                ImpedanceCase, LayerCase, impedance_reflection, layer_reflection, write,
            };
            let total = cells.len() * orders.len() * reflections.len() * angles.len()
                + zetas.len() * wall_angles.len();
            eprintln!("absorbing study: {total} measurements (FDTD, 2-D)");
            let mut cases = Vec::new();
            for &order in &orders {
                for &reflection in &reflections {
                    for &angle in &angles {
                        for &c in &cells {
                            cases.push(LayerCase {
                                cells: c,
                                order,
                                reflection,
                                angle,
                            });
                        }
                    }
                }
            }
            let layers = match measure_all(&cases, layer_reflection, |p| {
                let c = &p.case;
                format!(
                    "layer {:>3} cells, order {}, R0 {:e}, {:>4}°: {:+7.2} dB  ({:.3e} s/step, \
                     rigid face {:.3e})",
                    c.cells,
                    c.order,
                    c.reflection,
                    c.angle,
                    p.reflection_db,
                    p.seconds_per_step_with_layer,
                    p.seconds_per_step_without
                )
            }) {
                Ok(l) => l,
                Err(code) => return code,
            };
            let wall_cases: Vec<ImpedanceCase> = zetas
                .iter()
                .flat_map(|&zeta| {
                    wall_angles
                        .iter()
                        .map(move |&angle| ImpedanceCase { zeta, angle })
                })
                .collect();
            let walls = match measure_all(&wall_cases, impedance_reflection, |p| {
                format!(
                    "wall Z = {} ρ0c0, {:>4}°: R = {:+.4} (plane wave {:+.4}, difference {:+.4})",
                    p.case.zeta,
                    p.case.angle,
                    p.measured,
                    p.theory,
                    p.measured - p.theory
                )
            }) {
                Ok(w) => w,
                Err(code) => return code,
            };
            write_outputs(write(&out, &layers, &walls))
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

/// Runs `measure` on each case in turn, printing each result's line (`show`) as it comes;
/// the first error is printed and ends the study with the usage exit code.
fn measure_all<C, P>(
    cases: &[C],
    measure: impl Fn(&C) -> Result<P, String>,
    show: impl Fn(&P) -> String,
) -> Result<Vec<P>, ExitCode> {
    let mut out = Vec::with_capacity(cases.len());
    for case in cases {
        match measure(case) {
            Ok(p) => {
                eprintln!("  {}", show(&p));
                out.push(p);
            }
            Err(e) => {
                eprintln!("error: {e}");
                return Err(ExitCode::from(EXIT_USAGE));
            }
        }
    }
    Ok(out)
}
