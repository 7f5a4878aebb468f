//! Validation of an FDTD scene's grid and the derived `FdtdParams`.

use super::*;

pub(super) fn check_fdtd(
    c: &mut Checker,
    spec: &FdtdSpec,
    file: &SceneFile,
    medium: Option<&Medium>,
) -> Option<FdtdParams> {
    let before = c.errors.len();
    let dims = spec.dims;
    if !(1..=3).contains(&dims) {
        c.err("fdtd.dims", format!("must be 1, 2 or 3, got {dims}"));
        return None;
    }
    c.positive("fdtd.spacing", spec.spacing, "m");
    if let Some(dt) = spec.dt {
        c.positive("fdtd.dt", dt, "s");
    } else if !spec.courant.is_finite() || spec.courant <= 0.0 || spec.courant > 2.0 {
        c.err(
            "fdtd.courant",
            format!("must lie in (0, 2], got {}", spec.courant),
        );
    }
    let (min, max, cells) = check_domain(c, "fdtd", dims, spec.spacing, &spec.domain);
    if let Some(piston) = &spec.piston {
        check_piston(c, "fdtd", dims, piston);
    }
    let region = Region {
        what: "the domain",
        min,
        max,
    };
    if region.min.len() == dims && region.max.len() == dims {
        check_probes_and_lines(c, file, &region);
        for (i, e) in file.excitation.iter().enumerate() {
            let path = format!("excitation[{i}]");
            match e {
                ExcitationSpec::RadialPulse { .. }
                | ExcitationSpec::PressurePulse { .. }
                | ExcitationSpec::PlanePulse { .. } => check_pulse(c, &path, e, &region, medium),
                _ => c.err(
                    format!("{path}.kind"),
                    "FDTD (linear acoustics) takes radial-pulse, pressure-pulse and plane-pulse \
                     excitations",
                ),
            }
        }
    }
    let faces = check_faces(c, spec, medium);
    if c.errors.len() > before || cells.len() != dims {
        return None;
    }
    let medium = medium?;
    let faces = faces?;
    let mut all = [1usize; 3];
    all[..dims].copy_from_slice(&cells);
    let count: f64 = FdtdParams::grid_of(dims, all, &faces)
        .iter()
        .map(|&n| n as f64)
        .product();
    if count > MAX_CELLS {
        c.err(
            "fdtd.spacing",
            format!(
                "{count:.3e} cells exceeds the limit of {MAX_CELLS:.0e}; use a coarser spacing"
            ),
        );
        return None;
    }
    let limit = 1.0 / (dims as f64).sqrt();
    let dt = spec
        .dt
        .unwrap_or(spec.courant * spec.spacing / medium.sound_speed);
    let courant = medium.sound_speed * dt / spec.spacing;
    if courant > limit * (1.0 + 1e-12) {
        c.warnings.push(format!(
            "the Courant number c0 dt / dx = {courant:.4} exceeds the {dims}-D stability limit \
             1/√{dims} = {limit:.4}: expect the run to diverge"
        ));
    }
    let steps = (file.duration / dt).ceil();
    if steps * count > MAX_WORK {
        c.err(
            "fdtd.spacing",
            format!(
                "{count:.3e} cells × {steps:.3e} steps exceeds the work limit of {MAX_WORK:.0e}"
            ),
        );
        return None;
    }
    Some(FdtdParams {
        dims,
        spacing: spec.spacing,
        cells: all,
        dt,
        courant,
        faces,
    })
}

/// A face whose condition is not rigid, for a method's validation to resolve.
pub(super) struct FaceToResolve<'a> {
    pub face: Face,
    pub condition: &'a FaceSpec,
    /// Whether the scene named the face (else it takes `default`).
    pub named: bool,
    /// `<table>.faces.<face>`, or `<table>.faces.default` for an unnamed face.
    pub path: String,
}

/// The faces of `faces` (`table`: "fdtd" or "sph") that are not rigid, in `Face::ALL`
/// order: a named face past `dims`, or a named one on the piston's face (whose velocity is
/// prescribed), is an error; an unnamed piston face keeps its velocity.
pub(super) fn faces_to_resolve<'a>(
    c: &mut Checker,
    table: &str,
    faces: &'a FacesSpec,
    dims: usize,
    piston: Option<Face>,
) -> Vec<FaceToResolve<'a>> {
    let mut out = Vec::new();
    for face in Face::ALL {
        let (condition, named) = faces.of(face);
        let path = if named {
            format!("{table}.faces.{}", face.name())
        } else {
            format!("{table}.faces.default")
        };
        if face.axis() >= dims {
            if named {
                c.err(
                    &path,
                    format!("a {dims}-D domain has no {} face", face.name()),
                );
            }
            continue;
        }
        if *condition == FaceSpec::Rigid {
            continue;
        }
        if piston == Some(face) {
            if named {
                c.err(
                    &path,
                    format!(
                        "{} is the piston's face: its velocity is prescribed",
                        face.name()
                    ),
                );
            }
            continue;
        }
        out.push(FaceToResolve {
            face,
            condition,
            named,
            path,
        });
    }
    out
}

/// An absorbing face's thickness (the bool: whether it is usable), grading order and
/// round-trip reflection, checked for either method (`path`: the face's).
pub(super) fn check_layer_profile(
    c: &mut Checker,
    path: &str,
    thickness: f64,
    order: f64,
    reflection: f64,
) -> bool {
    let ok_thickness = c.positive(&format!("{path}.thickness"), thickness, "m");
    if !(order.is_finite() && (1.0..=4.0).contains(&order)) {
        c.err(
            format!("{path}.order"),
            format!("must lie in [1, 4], got {order}"),
        );
    }
    if !(reflection.is_finite() && reflection > 0.0 && reflection < 1.0) {
        c.err(
            format!("{path}.reflection"),
            format!("must lie in (0, 1), got {reflection}"),
        );
    }
    ok_thickness
}

/// σmax of a layer `depth` deep graded with `order`: a wave at speed `c0` crossing it and
/// back at normal incidence comes out `reflection` times as strong (in the continuum).
pub(super) fn layer_sigma_max(order: f64, reflection: f64, c0: f64, depth: f64) -> f64 {
    (order + 1.0) * c0 * (1.0 / reflection).ln() / (2.0 * depth)
}

/// An impedance face's Z, Pa·s/m, from `impedance` or from the random-incidence
/// `absorption` (Paris' formula, the root Z > 1.56 ρ0 c0), for either method; None where
/// it is invalid (the error names the field) or the medium is.
pub(super) fn resolve_impedance(
    c: &mut Checker,
    path: &str,
    impedance: Option<f64>,
    absorption: Option<f64>,
    medium: Option<&Medium>,
) -> Option<f64> {
    match (impedance, absorption) {
        (Some(z), None) => c
            .positive(&format!("{path}.impedance"), z, "Pa·s/m")
            .then_some(z),
        (None, Some(alpha)) => {
            let Some(zeta) = crate::math::zeta_for_absorption(alpha) else {
                c.err(
                    format!("{path}.absorption"),
                    format!(
                        "must lie in (0, {:.4}] (the most a locally reacting wall of real \
                         impedance absorbs at random incidence), got {alpha}",
                        crate::math::paris_absorption(crate::math::PARIS_PEAK_ZETA)
                    ),
                );
                return None;
            };
            medium.map(|m| zeta * m.density * m.sound_speed)
        }
        _ => {
            c.err(
                path,
                "give one of impedance (Pa·s/m) or absorption (0 < α < 0.95)",
            );
            None
        }
    }
}

/// `fdtd.faces` resolved per face (faces past `dims` stay rigid). None where one is invalid
/// or the medium is.
fn check_faces(c: &mut Checker, spec: &FdtdSpec, medium: Option<&Medium>) -> Option<[FdtdFace; 6]> {
    let dims = spec.dims;
    let before = c.errors.len();
    let mut faces = [FdtdFace::Rigid; 6];
    let piston = spec.piston.as_ref().map(|p| p.face);
    for FaceToResolve {
        face,
        condition,
        path,
        ..
    } in faces_to_resolve(c, "fdtd", &spec.faces, dims, piston)
    {
        faces[face as usize] = match condition {
            FaceSpec::Rigid => FdtdFace::Rigid,
            FaceSpec::Absorbing {
                thickness,
                order,
                reflection,
            } => {
                let ok_thickness = check_layer_profile(c, &path, *thickness, *order, *reflection);
                if !(ok_thickness && spec.spacing.is_finite() && spec.spacing > 0.0) {
                    continue;
                }
                let cells = (thickness / spec.spacing - 1e-9).ceil().max(1.0);
                if cells > 1e4 {
                    c.err(
                        format!("{path}.thickness"),
                        format!("{cells:.0} cells deep; a layer of 10 to 40 cells absorbs"),
                    );
                    continue;
                }
                let cells = cells as usize;
                if cells < 4 {
                    c.warnings.push(format!(
                        "{path}: a layer of {cells} cell(s) reflects strongly on the grid \
                         (`sphonic study absorbing` measures it); give at least 8 cells \
                         ({} m)",
                        8.0 * spec.spacing
                    ));
                }
                let Some(m) = medium else { continue };
                let depth = cells as f64 * spec.spacing;
                FdtdFace::Layer {
                    cells,
                    order: *order,
                    sigma_max: layer_sigma_max(*order, *reflection, m.sound_speed, depth),
                }
            }
            FaceSpec::Impedance {
                impedance,
                absorption,
            } => match resolve_impedance(c, &path, *impedance, *absorption, medium) {
                Some(z) => FdtdFace::Impedance { impedance: z },
                None => continue,
            },
        };
    }
    (c.errors.len() == before && medium.is_some()).then_some(faces)
}
