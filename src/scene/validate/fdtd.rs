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
                ExcitationSpec::RadialPulse { .. } | ExcitationSpec::PressurePulse { .. } => {
                    check_pulse(c, &path, e, &region, medium)
                }
                _ => c.err(
                    format!("{path}.kind"),
                    "FDTD (linear acoustics) takes radial-pulse and pressure-pulse excitations",
                ),
            }
        }
    }
    if c.errors.len() > before || cells.len() != dims {
        return None;
    }
    let medium = medium?;
    let mut all = [1usize; 3];
    all[..dims].copy_from_slice(&cells);
    let count: f64 = all.iter().map(|&n| n as f64).product();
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
    })
}
