//! `sphonic check`: validation, warnings and the cost estimate of a scene.

use super::{EXIT_FAILED, EXIT_USAGE, human_bytes, load_scene, singular};
use sphonic::sim::{self};
use std::path::Path;
use std::process::ExitCode;

pub(crate) fn cmd_check(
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
            "  solver memory ~{}, {} probe samples to record, run file up to ~{}",
            human_bytes(est.memory_bytes),
            est.probe_samples,
            human_bytes(est.file_bytes)
        );
        println!(
            "  estimated wall time ~{:.3} s (at {:.1e} {}-updates/s)",
            est.seconds,
            est.assumed_rate,
            singular(est.element_name)
        );
        if let Some(p) = &scene.fdtd {
            for line in fdtd_face_lines(&scene, p) {
                println!("  {line}");
            }
        }
        if let Some(p) = &scene.sph {
            for line in sph_zone_lines(&scene, p) {
                println!("  {line}");
            }
        }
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
pub(crate) fn body_line(scene: &sphonic::scene::Scene, b: &sphonic::scene::BodySpec) -> String {
    let dims = scene.sph.as_ref().map_or(3, |p| p.dims);
    let constraint = match &b.constraint {
        sphonic::scene::ConstraintSpec::Free { .. } => "free",
        sphonic::scene::ConstraintSpec::Fixed => "fixed",
        sphonic::scene::ConstraintSpec::Slider { .. } => "slider",
        sphonic::scene::ConstraintSpec::Pivot { .. } => "pivot",
        sphonic::scene::ConstraintSpec::Prescribed { .. } => "prescribed",
    };
    match b.shape.shape() {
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

/// What an FDTD scene's open and impedance faces are, what the layers cost and what they
/// save against a rigid box large enough to keep reflections out for the run.
fn fdtd_face_lines(scene: &sphonic::scene::Scene, p: &sphonic::scene::FdtdParams) -> Vec<String> {
    use sphonic::scene::{Face, FdtdFace};
    let rho_c = scene.medium.density * scene.medium.sound_speed;
    let mut lines = Vec::new();
    for face in Face::ALL.iter().filter(|f| f.axis() < p.dims) {
        match p.faces[*face as usize] {
            FdtdFace::Rigid => {}
            FdtdFace::Layer {
                cells,
                order,
                sigma_max,
            } => lines.push(format!(
                "{}: absorbing layer of {cells} cells ({:.4} m), sigma_max {sigma_max:.4e} 1/s, order {order}",
                face.name(),
                cells as f64 * p.spacing
            )),
            FdtdFace::Impedance { impedance } => {
                lines.push(impedance_line(*face, impedance, rho_c, ""));
            }
        }
    }
    let total = p.cell_count() as f64;
    let domain: f64 = p.cells.iter().map(|&n| n as f64).product();
    if total > domain {
        let rigid = p.rigid_equivalent_cells(scene.duration(), scene.medium.sound_speed);
        lines.push(format!(
            "the layers add {:.0} cells ({:.1} % of the grid, each about 2.2 times a domain \
             cell's work); a rigid box keeping reflections out for the run would need {rigid:.3e} \
             cells ({:.1} times this grid)",
            total - domain,
            100.0 * (total - domain) / total,
            rigid / total
        ));
    }
    lines
}

/// What an SPH scene's damping zones and impedance faces are, and the bare box that would keep reflections out
/// for the run instead: the zones' particles are the domain's own, and the zones' work is one
/// pass over the fluid per step (stage `sponge`).
fn sph_zone_lines(scene: &sphonic::scene::Scene, p: &sphonic::scene::SphParams) -> Vec<String> {
    let Some(spec) = scene.file.sph.as_ref() else {
        return Vec::new();
    };
    let s = spec.spacing;
    let mut lines: Vec<String> = p
        .sponges
        .iter()
        .map(|z| {
            format!(
                "{}: damping zone {:.4} m deep ({:.0} spacings) from {} = {:.4} m, sigma_max \
                 {:.4e} 1/s, order {}",
                z.face.name(),
                z.depth,
                z.depth / s,
                ["x", "y", "z"][z.face.axis()],
                z.start,
                z.sigma_max,
                z.order
            )
        })
        .collect();
    let rho_c = scene.medium.density * scene.medium.sound_speed;
    for &(face, z) in &p.impedances {
        lines.push(impedance_line(
            face,
            z,
            rho_c,
            " on its first-principle wall",
        ));
    }
    if p.sponges.is_empty() {
        return lines;
    }
    // A bare box: each zone replaced by the reach of sound there and back within the run.
    let reach = 0.5 * scene.medium.sound_speed * scene.duration() / s;
    let bare: f64 = (0..p.dims)
        .map(|a| {
            p.sponges
                .iter()
                .filter(|z| z.face.axis() == a)
                .fold(p.cells[a] as f64, |n, z| n - z.depth / s + reach)
        })
        .product();
    let domain: f64 = p.cells.iter().map(|&n| n as f64).product();
    lines.push(format!(
        "the zones hold the domain's own particles (no extra); a bare box keeping reflections \
         out for the run would need about {bare:.3e} fluid particles ({:.1} times this domain)",
        bare / domain
    ));
    lines
}

/// An impedance face's line (`on`: where it acts, or empty): Z, ζ, its normal-incidence
/// reflection and its random-incidence absorption.
fn impedance_line(face: sphonic::scene::Face, z: f64, rho_c: f64, on: &str) -> String {
    let zeta = z / rho_c;
    format!(
        "{}: impedance {z:.1} Pa s/m ({zeta:.3} rho0 c0){on}: normal-incidence reflection \
         {:.3}, random-incidence absorption {:.3}",
        face.name(),
        sphonic::math::plane_wave_reflection(zeta, 1.0),
        sphonic::math::paris_absorption(zeta)
    )
}
