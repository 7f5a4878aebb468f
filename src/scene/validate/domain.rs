//! Validation shared by the SPH and FDTD domains: the box and its lattice, a pressure pulse
//! inside it, a piston face.

use super::*;

/// Spacings along one axis of a domain beyond which it is refused outright (1e9 cells in all
/// is the grid limit; this keeps every count well inside an integer).
const MAX_AXIS_SPACINGS: f64 = 1e9;

/// A domain box of `dims` coordinates that is a whole number of `spacing`s along each axis:
/// its corners and cells per axis (`cells` is short when something is wrong).
pub(super) fn check_domain(
    c: &mut Checker,
    table: &str,
    dims: usize,
    spacing: f64,
    domain: &BoxSpec,
) -> (Vec<f64>, Vec<f64>, Vec<usize>) {
    let (min, max) = (domain.min.coords(), domain.max.coords());
    for (path, p) in [
        (format!("{table}.domain.min"), &min),
        (format!("{table}.domain.max"), &max),
    ] {
        if p.len() != dims {
            c.err(
                path,
                format!(
                    "give {dims} coordinates for a {dims}-D scene, got {}",
                    p.len()
                ),
            );
        } else if p.iter().any(|x| !x.is_finite()) {
            c.err(path, "must be finite");
        }
    }
    let mut cells = Vec::new();
    if min.len() == dims && max.len() == dims && spacing > 0.0 {
        for d in 0..dims {
            let extent = max[d] - min[d];
            if extent.is_nan() || extent <= 0.0 {
                c.err(
                    format!("{table}.domain.max"),
                    format!(
                        "must exceed {table}.domain.min in every coordinate (axis {d}: {} ≤ {})",
                        max[d], min[d]
                    ),
                );
                continue;
            }
            let n = extent / spacing;
            if n > MAX_AXIS_SPACINGS {
                // Far past every limit on particles and cells; counts stay exact integers.
                c.err(
                    format!("{table}.spacing"),
                    format!(
                        "axis {d}: the domain's extent {extent:.3e} m is {n:.3e} spacings; at most \
                         {MAX_AXIS_SPACINGS:.0e} along an axis"
                    ),
                );
                continue;
            }
            if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
                c.err(
                    format!("{table}.spacing"),
                    format!("axis {d}: the domain's extent {extent} m is {n:.4} spacings; make it a whole number"),
                );
            }
            cells.push(n.round().max(1.0) as usize);
        }
    }
    (min, max, cells)
}

/// A radial velocity pulse or a pressure pulse inside `region`.
pub(super) fn check_pulse(
    c: &mut Checker,
    path: &str,
    e: &ExcitationSpec,
    region: &Region,
    medium: Option<&Medium>,
) {
    match e {
        ExcitationSpec::RadialPulse {
            center,
            amplitude,
            width,
        } => {
            c.point_in(&format!("{path}.center"), center, region);
            c.finite(&format!("{path}.amplitude"), *amplitude);
            c.positive(&format!("{path}.width"), *width, "m");
        }
        ExcitationSpec::PressurePulse {
            center,
            amplitude,
            width,
        } => {
            c.point_in(&format!("{path}.center"), center, region);
            if c.finite(&format!("{path}.amplitude"), *amplitude)
                && medium.is_some_and(|m| *amplitude <= -m.pressure)
            {
                c.err(
                    format!("{path}.amplitude"),
                    "absolute pressure would be ≤ 0",
                );
            }
            c.positive(&format!("{path}.width"), *width, "m");
        }
        ExcitationSpec::PlanePulse {
            center,
            direction,
            amplitude,
            width,
        } => {
            // Any point of the sheet: it need not lie in the domain.
            let dims = region.min.len();
            let coords = center.coords();
            if coords.len() != dims || !coords.iter().all(|v| v.is_finite()) {
                c.err(
                    format!("{path}.center"),
                    format!("give {dims} finite coordinates (a point of the pulse's plane)"),
                );
            }
            let dpath = format!("{path}.direction");
            if direction.len() != dims {
                c.err(
                    &dpath,
                    format!("give {dims} components, got {}", direction.len()),
                );
            } else if crate::math::unit_vector(direction).is_none() {
                c.err(&dpath, "give finite components, not all zero");
            }
            c.finite(&format!("{path}.amplitude"), *amplitude);
            c.positive(&format!("{path}.width"), *width, "m");
        }
        _ => {}
    }
}

/// A piston on a face the domain has, with a valid motion.
pub(super) fn check_piston(c: &mut Checker, table: &str, dims: usize, piston: &PistonSpec) {
    if piston.face.axis() >= dims {
        c.err(
            format!("{table}.piston.face"),
            format!("a {dims}-D domain has no {} face", piston.face.name()),
        );
    }
    check_motion(c, &format!("{table}.piston.motion"), &piston.motion);
}
