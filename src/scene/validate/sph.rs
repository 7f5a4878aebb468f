//! Validation of an SPH scene: domain, walls per face, the piston, pulses, the stability
//! and accuracy warnings of the defaults, and the derived `SphParams`.

use super::*;

/// The growth of the acoustic energy that the thesis' leapfrog (rates at t from values
/// predicted with the previous step's rates) gives grid-scale sound without viscosity
/// (α = 0), over `steps` steps at Courant number `courant` = c0 dt / h (None with α > 0).
/// In 2-D and 3-D a fit to measurements (tests/sph_cpu.rs
/// `the_thesis_leapfrog_grows_inviscid_sound_in_2d`; cubic spline, κ 1.3, closed boxes):
/// per step 1.73e-3 (2-D) and 4.1e-3 (3-D) at 0.3, falling as courant^6.5 (×1.08 over
/// 4000 steps at 0.15; κ 1 and 2, at 0.39 and 0.195, within ×2 of the fit).
///
/// In 1-D the growth waits: a closed 1-D tube (a 1 Pa pulse 4 spacings wide, κ 1, mirror
/// or dynamic walls, 0.3) holds its energy within ×1.2 for 2000 steps, then grows at 4.3e-3
/// per step from about step 3300 (×26 by step 4000, ×1e5 by 6000, diverged at 9202; κ 1.3
/// at step 6251; the bundled sph-piston-1d run for 58 ms diverges at step 9482); at 0.15
/// ×1.24 by step 40 000.
pub fn inviscid_growth(dims: usize, alpha: f64, courant: f64, steps: f64) -> Option<f64> {
    if alpha > 0.0 {
        return None;
    }
    let scale = (courant / 0.3).powf(6.5);
    let exponent = match dims {
        1 => 4.3e-3 * scale * (steps - 3300.0).max(0.0),
        2 => 1.73e-3 * scale * steps,
        _ => 4.1e-3 * scale * steps,
    };
    Some(exponent.exp())
}

/// A sine-driven mirror-type piston face (mirror images, also under the mirrored
/// first-principle walls: 0.747 dB measured there) in 1-D at κ ≤ 1.15 on the staggered integrator
/// without a density diffusion, for more than 20 periods: measured to grow grid noise next
/// to the piston (docs/studies.md: the bundled tube at 2 kHz, 1 cm/s for 25 ms, 7.94 Pa
/// with absolute pressure, `auto`'s choice there, and 14.4 Pa with gauge, where the standing
/// wave is 8.6; `sphonic study matrix`: 1 kHz at 100 particles per
/// wavelength, 0.75 dB per 10 wavelengths lost to it over 50 periods), which Antuono's
/// δ-SPH removes (8.61 Pa; 0.001 dB).
pub(super) fn driven_mirror_warning(
    c: &mut Checker,
    spec: &SphSpec,
    dims: usize,
    duration: f64,
    stabilised: bool,
) {
    use crate::scene::{Integrator, MotionSpec};
    let Some(piston) = &spec.piston else { return };
    let MotionSpec::Sine { frequency, .. } = &piston.motion else {
        return;
    };
    let mirror = matches!(
        spec.walls.model(piston.face),
        WallModel::Mirror
            | WallModel::MirrorNoSlip
            | WallModel::MirrorCorner
            | WallModel::FirstPrincipleMirrored
            | WallModel::FirstPrincipleLatticeMirrored
    );
    let periods = duration * frequency;
    if dims == 1
        && mirror
        && spec.kappa <= 1.15
        && spec.integrator == Integrator::Staggered
        && !stabilised
        && periods > 20.0
    {
        c.warnings.push(format!(
            "a sine piston on a mirror wall in 1-D at kappa {} for {periods:.0} periods: \
             measured to grow grid noise next to the piston on the staggered integrator (the \
             bundled tube at 2 kHz, 1 cm/s for 25 ms: 7.9 Pa with absolute pressure, the \
             default under a sine piston, 14.4 Pa with gauge pressure, where 8.6 Pa is right; \
             1 kHz at 100 particles per wavelength, gauge: 0.75 dB per 10 wavelengths lost \
             over 50 periods); \
             sph.stabilisation = {{ kind = \"delta-sph\", delta = 0.1, form = \"antuono\" }} \
             holds both (8.61 Pa, 0.001 dB), or use adami walls",
            spec.kappa
        ));
    }
}

/// A piston driving a 2-D or 3-D duct for 10 transits or more, on the staggered integrator,
/// with side walls other than mirror-corner: the 2-D stability matrix (a tube four spacings
/// across, a 1 Pa step for 20 transits) measured the plateaus and the top of the staircase
/// off along such side walls, where mirror-corner walls hold them (docs/studies.md).
pub(super) fn duct_side_wall_warning(
    c: &mut Checker,
    spec: &SphSpec,
    dims: usize,
    duration: f64,
    c0: f64,
) {
    use crate::scene::Integrator;
    let Some(piston) = &spec.piston else { return };
    if dims < 2 || spec.integrator != Integrator::Staggered {
        return;
    }
    let axis = piston.face.axis();
    let (lo, hi) = (spec.domain.min.coords(), spec.domain.max.coords());
    // A piston face beyond the domain's dimensions is refused elsewhere; never index past it.
    if axis >= lo.len().min(hi.len()) {
        return;
    }
    let transits = duration * c0 / (hi[axis] - lo[axis]).abs().max(f64::MIN_POSITIVE);
    if transits < 10.0 {
        return;
    }
    let measured = |m: WallModel| match m {
        WallModel::Mirror | WallModel::MirrorNoSlip => Some("12 % and +47 %"),
        WallModel::Adami => Some("1.4 % and +23 %"),
        WallModel::FirstPrincipleLatticeMirrored | WallModel::FirstPrincipleMirrored => {
            Some("1.2 % and +27 %")
        }
        WallModel::Dynamic => Some("25 % and +55 %"),
        _ => None,
    };
    for face in Face::ALL
        .iter()
        .filter(|f| f.axis() < dims && f.axis() != axis)
    {
        let model = spec.walls.model(*face);
        if let Some(figures) = measured(model) {
            c.warnings.push(format!(
                "sph.walls.{}: {} side walls along a piston's duct for {transits:.0} transits: \
                 measured (a 2-D tube four spacings across, a 1 Pa step over 20 transits, \
                 staggered integrator) the worst plateau and the staircase's top off by \
                 {figures}; mirror-corner side walls hold them within 0.72 % and +1.2 %",
                face.name(),
                model.name()
            ));
            return;
        }
    }
}

/// `sph.integrator = "auto"` made concrete: the staggered leapfrog for gases (measured to
/// hold where the thesis' predictor diverges: `sphonic study matrix`, docs/studies.md), the
/// predictor where any medium is a Tait liquid.
pub(super) fn resolve_integrator(mut file: SceneFile) -> SceneFile {
    use crate::scene::{Integrator, MediumSpec};
    let tait = |m: &MediumSpec| matches!(m, MediumSpec::Tait { .. });
    let liquid = tait(&file.medium)
        || file
            .sph
            .as_ref()
            .is_some_and(|s| s.media.iter().any(|r| tait(&r.medium)));
    if let Some(sph) = file.sph.as_mut()
        && sph.integrator == Integrator::Auto
    {
        sph.integrator = if liquid {
            Integrator::Predictor
        } else {
            Integrator::Staggered
        };
    }
    file
}

/// A sine piston's (Mach number, σ = L/x̄ at the domain's far end along its axis) in an
/// ideal gas: how loud it is and how far towards a shock it steepens within the domain.
fn sine_piston_loudness(spec: &SphSpec, medium: &Medium) -> Option<(f64, f64)> {
    use crate::math::shock_distance;
    use crate::scene::MotionSpec;
    let piston = spec.piston.as_ref()?;
    let MotionSpec::Sine {
        amplitude,
        frequency,
        ..
    } = piston.motion
    else {
        return None;
    };
    if medium.eos != crate::scene::EosKind::IdealGas {
        return None;
    }
    let axis = piston.face.axis();
    let lo = spec.domain.min.coords().get(axis).copied()?;
    let hi = spec.domain.max.coords().get(axis).copied()?;
    let x_shock = shock_distance(medium.gamma, medium.sound_speed, amplitude.abs(), frequency);
    let sigma = (hi - lo) / x_shock;
    (sigma.is_finite() && x_shock > 0.0).then_some((amplitude.abs() / medium.sound_speed, sigma))
}

/// Why a scene cannot take a variable h: the first wall, obstacle or body that holds one
/// fixed h, as (field path, message); `None` where a variable h may run.
fn variable_h_conflict(spec: &SphSpec) -> Option<(String, String)> {
    let face = Face::ALL
        .iter()
        .filter(|f| f.axis() < spec.dims)
        .find(|&&f| {
            matches!(spec.walls.model(f), WallModel::Adami)
                || spec.walls.model(f).first_principle().is_some()
        });
    if let Some(&face) = face {
        return Some((
            format!("sph.walls.{}", face.name()),
            format!(
                "{} walls take one fixed h (their extrapolation or tabulated integrals); with \
                 sph.variable_h use dynamic, mirror or repulsive walls",
                spec.walls.model(face).name()
            ),
        ));
    }
    if spec.obstacles.iter().any(|o| o.model == WallModel::Adami) {
        return Some((
            "sph.obstacles".into(),
            "adami obstacles take one fixed h: with sph.variable_h use dynamic obstacles".into(),
        ));
    }
    if !spec.bodies.is_empty() {
        return Some((
            "sph.variable_h".into(),
            "rigid bodies run with a fixed h: leave variable_h out of a scene with bodies".into(),
        ));
    }
    None
}

/// σ at the far end from which a sine piston's steepening wants a variable h (Fubini's
/// second harmonic then reaches 5 % of the fundamental within the domain).
const STEEPENING_SIGMA: f64 = 0.1;

/// `sph.pressure = "auto"` and an unset `sph.variable_h` made concrete (their docs say
/// the rules, `tests/stabilisation.rs` and docs/studies.md the measurements): absolute
/// pressure for a 1-D gas driven by a sine piston at any amplitude (over 135 ms in a 3 m
/// closed tube at 1 kHz, gauge pressure's probes are 0.75 to 23 relative L2 from the linear
/// FDTD twin between Mach 7e-6 and 0.005, absolute pressure's 0.15 to 0.52; on sph-gpu at
/// 1 Pa 0.28 against 0.75), and a variable h where a sine piston steepens
/// within the domain (σ ≥ 0.1) and the walls take one. A scene whose medium is invalid
/// resolves to gauge pressure and a fixed h (its errors are reported anyway).
pub(super) fn resolve_loud_defaults(file: &mut SceneFile, medium: Option<&Medium>) {
    let Some(spec) = file.sph.as_mut() else {
        return;
    };
    let loudness = medium.and_then(|m| sine_piston_loudness(spec, m));
    if spec.pressure == PressureMode::Auto {
        let driven_1d = spec.dims == 1 && loudness.is_some();
        spec.pressure = if driven_1d {
            PressureMode::Absolute
        } else {
            PressureMode::Gauge
        };
    }
    if spec.variable_h.is_none() {
        let steepens = loudness.is_some_and(|(_, sigma)| sigma >= STEEPENING_SIGMA);
        spec.variable_h = Some(steepens && variable_h_conflict(spec).is_none());
    }
}

/// Warnings for settings the stability runs of issue 17 measured to fail within a scene's
/// duration (docs/studies.md, "Stabilisation"): each names the measurement and the setting
/// that fixes it. `stabilised`: a density-diffusing stabilisation is on.
pub(super) fn sph_stability_warnings(
    c: &mut Checker,
    spec: &SphSpec,
    dims: usize,
    steps: f64,
    stabilised: bool,
    sound_speed: f64,
) {
    use crate::scene::{Integrator, MotionSpec, Stabilisation};
    let inviscid = spec.viscosity.alpha == 0.0;
    // The piston's largest speed out of the domain (a rarefaction), as a Mach number.
    let rarefaction = spec.piston.as_ref().map_or(0.0, |p| match &p.motion {
        MotionSpec::Sine { amplitude, .. } => amplitude.abs(),
        MotionSpec::Constant { velocity, .. } => (-velocity).max(0.0),
        MotionSpec::Table { velocity, .. } => velocity.iter().fold(0.0, |m: f64, v| m.max(-v)),
        MotionSpec::Wav { gain, .. } => gain.abs(),
    }) / sound_speed;
    if spec.pressure == PressureMode::Gauge && rarefaction >= 0.0195 {
        c.warnings.push(format!(
            "sph.pressure = \"gauge\" with the piston drawing back at Mach {rarefaction:.3}: \
             measured at Mach 0.02 (a 1 kHz sine piston, 1-D, kappa 1, 40 particles per \
             wavelength) the fundamental at half the shock distance is 43 % low on the \
             staggered integrator and 94 % low on the predictor (where p' < 0 the particles \
             pair up); pressure = \"absolute\" with sph.variable_h = true holds it within \
             0.3 % (second harmonic within 1.4 % of Fubini's)"
        ));
    }
    if inviscid
        && dims >= 2
        && spec.pressure == PressureMode::Absolute
        && !stabilised
        && steps > 500.0
    {
        c.warnings.push(format!(
            "sph.pressure = \"absolute\" without viscosity in {dims}-D: measured to diverge (a \
             closed box with a 1 Pa pulse, kappa 1.3: 2-D at step 660, 3-D at step 1432) where \
             gauge pressure with sph.integrator = \"staggered\" stays within 1 %; this scene \
             runs {steps:.0} steps"
        ));
    }
    // The face-force walls docs/scenes.md measures as unusable for sound, where no gravity
    // makes a flow of the scene (a dam break may take them).
    let piston_face = spec.piston.as_ref().map(|p| p.face);
    let faces_with = |model: WallModel| -> Vec<&'static str> {
        Face::ALL
            .iter()
            .filter(|f| f.axis() < dims && Some(**f) != piston_face)
            .filter(|&&f| spec.walls.model(f) == model)
            .map(|f| f.name())
            .collect()
    };
    if spec.gravity.iter().all(|g| *g == 0.0) {
        let monaghan = faces_with(WallModel::Monaghan);
        if !monaghan.is_empty() {
            c.warnings.push(format!(
                "sph.walls: monaghan on {}: its repulsion compresses the gas at the face by \
                 about 0.03 rho0 c0^2 from the first step; measured: a 1 Pa piston in the 1-D \
                 tube (sph-piston-1d) reads 5.7 kPa mid-tube; for sound use mirror, \
                 mirror-corner, adami or first-principle-lattice-mirrored",
                monaghan.join(", ")
            ));
        }
        let lj = faces_with(WallModel::LennardJones);
        if !lj.is_empty() {
            c.warnings.push(format!(
                "sph.walls: lennard-jones on {}: measured on the 1-D piston, its plateau's \
                 noise is 104 % of the step, and without viscosity the run is chaotic (a \
                 1e-7 change in the piston's speed changes the probes by relative L2 1.4); \
                 for sound use mirror, mirror-corner, adami or \
                 first-principle-lattice-mirrored",
                lj.join(", ")
            ));
        }
    }
    let adami = Face::ALL
        .iter()
        .filter(|f| f.axis() < dims)
        .any(|&f| spec.walls.model(f) == WallModel::Adami);
    if inviscid && dims >= 2 && adami && spec.integrator == Integrator::Staggered && steps > 6000.0
    {
        c.warnings.push(format!(
            "adami walls under sph.integrator = \"staggered\" without viscosity: a closed 2-D \
             box's acoustic energy grows x1.06 in 2000 steps and x8.3 in 20 000 (mirror walls: \
             within 1 %); this scene runs {steps:.0} steps: use mirror or mirror-corner walls, \
             or viscosity alpha = 0.1"
        ));
    }
    match spec.stabilisation {
        Stabilisation::Riemann {
            limit_density: false,
            ..
        } => c.warnings.push(
            "sph.stabilisation = \"riemann\": its density term is a diffusion of delta ~ 0.5; \
             measured on a 2 kHz plane wave: a loss of 5 dB per wavelength at 20 particles per \
             wavelength (delta-sph-antuono: 0.01); fine for shocks, not for sound"
                .into(),
        ),
        Stabilisation::Riemann {
            limit_density: true,
            ..
        } if inviscid && spec.integrator == Integrator::Predictor => c.warnings.push(
            "sph.stabilisation = \"riemann\" with limit_density leaves linear sound \
             unstabilised: under the predictor leapfrog a 1-D sine piston grew to 644 Pa (a \
             4 Pa wave) in 25 ms; use sph.integrator = \"staggered\""
                .into(),
        ),
        Stabilisation::DeltaSph {
            delta,
            form: crate::scene::DeltaForm::Molteni,
        } if delta > 0.0 => c.warnings.push(format!(
            "sph.stabilisation delta-sph (Molteni) diffuses resolved sound too: measured loss \
             {:.2} dB per wavelength at 20 particles per wavelength (1-D plane wave, 2 kHz; \
             linear in delta); form = \"antuono\" loses 0.01",
            0.9 * delta / 0.1
        )),
        _ => {}
    }
}

/// A sine piston that steepens within the domain (σ ≥ 0.1 at its far end) under a fixed h
/// (set so, or where the walls rule a variable h out): the kernel's neighbour count changes
/// with the strain, and with it the operators' error, a nonlinearity of its own
/// (`a_variable_h_follows_fubini_at_mach_0_02`).
fn fixed_h_steepening_warning(c: &mut Checker, spec: &SphSpec, medium: &Medium) {
    if spec.variable_h() {
        return;
    }
    let Some((_, sigma)) = sine_piston_loudness(spec, medium) else {
        return;
    };
    if sigma < STEEPENING_SIGMA {
        return;
    }
    c.warnings.push(format!(
        "sph.variable_h = false under a sine piston that steepens within the domain (the far \
         end at {sigma:.2} of the shock distance): with a fixed h the kernel's neighbour \
         count changes with the compression, a nonlinearity of its own; measured (1 kHz, \
         Mach 0.02, 1-D) the second harmonic at half the shock distance 14 % below Fubini's \
         at kappa 1 and 66 % at kappa 1.3, at any resolution; sph.variable_h = true with \
         pressure = \"absolute\" holds it within 1.4 % (kappa 1, 40 particles per \
         wavelength) and 2.7 % (kappa 1.3, 80)"
    ));
}

pub(super) fn check_sph(
    c: &mut Checker,
    spec: &SphSpec,
    file: &SceneFile,
    medium: Option<&Medium>,
) -> Option<SphParams> {
    let before = c.errors.len();
    let dims = spec.dims;
    if !(1..=3).contains(&dims) {
        c.err("sph.dims", format!("must be 1, 2 or 3, got {dims}"));
        return None;
    }
    c.positive("sph.spacing", spec.spacing, "m");
    if !spec.kappa.is_finite() || spec.kappa < 0.5 || spec.kappa > 4.0 {
        c.err(
            "sph.kappa",
            format!("must lie in 0.5 ..= 4, got {}", spec.kappa),
        );
    }
    for (path, v) in [
        ("sph.viscosity.alpha", spec.viscosity.alpha),
        ("sph.viscosity.beta", spec.viscosity.beta),
    ] {
        if !v.is_finite() || v < 0.0 {
            c.err(path, format!("must be a finite number ≥ 0, got {v}"));
        }
    }
    match spec.stabilisation {
        crate::scene::Stabilisation::DeltaSph { delta: v, .. } if !v.is_finite() || v < 0.0 => {
            c.err(
                "sph.stabilisation.delta",
                format!("must be a finite number ≥ 0, got {v}"),
            );
        }
        crate::scene::Stabilisation::Riemann { eta: v, .. } if !v.is_finite() || v < 0.0 => {
            c.err(
                "sph.stabilisation.eta",
                format!("must be a finite number ≥ 0, got {v}"),
            );
        }
        _ => {}
    }
    if !spec.xsph.is_finite() || !(0.0..=1.0).contains(&spec.xsph) {
        c.err(
            "sph.xsph",
            format!("must lie in 0 ..= 1, got {}", spec.xsph),
        );
    }
    if let Some(dt) = spec.dt {
        c.positive("sph.dt", dt, "s");
    }
    if !spec.cfl.is_finite() || spec.cfl <= 0.0 || spec.cfl > 2.0 {
        c.err("sph.cfl", format!("must lie in (0, 2], got {}", spec.cfl));
    }
    if !spec.gravity.is_empty() {
        if spec.gravity.len() != dims {
            c.err(
                "sph.gravity",
                format!(
                    "give {dims} components (one per dimension), got {}",
                    spec.gravity.len()
                ),
            );
        } else if spec.gravity.iter().any(|g| !g.is_finite()) {
            c.err("sph.gravity", "must be finite");
        }
    }
    let (min, max, cells) = check_domain(c, "sph", dims, spec.spacing, &spec.domain);
    for face in Face::ALL.iter().filter(|f| f.axis() >= dims) {
        let named = match face {
            Face::YMin => spec.walls.y_min,
            Face::YMax => spec.walls.y_max,
            Face::ZMin => spec.walls.z_min,
            Face::ZMax => spec.walls.z_max,
            _ => None,
        };
        if named.is_some() {
            c.err(
                format!("sph.walls.{}", face.name()),
                format!("a {dims}-D domain has no {} face", face.name()),
            );
        }
    }
    if let Some(piston) = &spec.piston {
        check_piston(c, "sph", dims, piston);
    }
    let (sponges, impedances) = check_sph_faces(c, spec, file, medium, &min, &max);
    if spec.variable_h()
        && let Some((path, why)) = variable_h_conflict(spec)
    {
        c.err(path, why);
    }
    let first_principle = Face::ALL
        .iter()
        .filter(|f| f.axis() < dims)
        .find(|&&f| spec.walls.model(f).first_principle().is_some());
    if let (Some(face), DensityMode::Summation) = (first_principle, spec.density) {
        c.warnings.push(format!(
            "sph.walls.{}: a first-principle wall with summation density has no restoring \
             force normal to the wall (the kernel completeness divides out what a particle \
             moving towards it loses), so particles drift into it: use density = \
             \"continuity\"",
            face.name()
        ));
    }
    // The thesis' first-principle form does net work at a resting wall; in 1-D that stays
    // small, in 2-D and 3-D it feeds a growing mode (tests/sph_cpu.rs measures it).
    let thesis_form = Face::ALL.iter().filter(|f| f.axis() < dims).find(|&&f| {
        spec.walls
            .model(f)
            .first_principle()
            .is_some_and(|fp| !fp.mirrored)
    });
    if let (Some(&face), true) = (thesis_form, dims >= 2) {
        let model = spec.walls.model(face).name();
        c.warnings.push(format!(
            "sph.walls.{}: the thesis' {model} wall does net work on the fluid at rest (its \
             velocity terms take factor 1, its pressure term 2): in {dims}-D that grows a \
             mode (a closed 2-D box with a 1 Pa pulse diverges within 4000 steps); \
             {model}-mirrored keeps it passive",
            face.name()
        ));
    }
    let region = Region {
        what: "the domain",
        min: min.clone(),
        max: max.clone(),
    };
    let mut media = Vec::with_capacity(spec.media.len());
    for (i, region) in spec.media.iter().enumerate() {
        let path = format!("sph.media[{i}]");
        if let Some(m) = check_medium(c, &format!("{path}.medium"), &region.medium) {
            if let Some(scene) = medium
                && (m.pressure - scene.pressure).abs() > 1e-9 * scene.pressure.max(1.0)
            {
                c.err(
                    format!("{path}.medium.pressure"),
                    format!(
                        "{} Pa differs from the scene medium's ambient {} Pa: media at rest \
                         share one pressure (the gauge form subtracts it once)",
                        m.pressure, scene.pressure
                    ),
                );
            }
            media.push(m);
        }
        if region.min.coords().len() != dims || region.max.coords().len() != dims {
            c.err(
                format!("{path}.max"),
                format!("give {dims} coordinates for min and max"),
            );
        }
    }
    if !spec.media.is_empty() && spec.density == DensityMode::Summation {
        c.err(
            "sph.density",
            "summation smooths density across a media interface (a 7:1 jump between air and \
             helium becomes a pressure step): scenes with sph.media need density = \"continuity\"",
        );
    }
    if !spec.media.is_empty() && !spec.stabilisation.is_none() {
        c.err(
            "sph.stabilisation",
            "density diffusion would smooth the density jump at a media interface (it is \
             physical there): sph.stabilisation needs a scene of one medium (no sph.media)",
        );
    }
    if min.len() == dims && max.len() == dims {
        for (i, b) in spec.fill.iter().enumerate() {
            c.point_in(&format!("sph.fill[{i}].min"), &b.min, &region);
            c.point_in(&format!("sph.fill[{i}].max"), &b.max, &region);
        }
        for (i, o) in spec.obstacles.iter().enumerate() {
            c.point_in(&format!("sph.obstacles[{i}].min"), &o.min, &region);
            if o.max.coords().len() != dims {
                c.err(
                    format!("sph.obstacles[{i}].max"),
                    format!("give {dims} coordinates"),
                );
            }
            if !matches!(o.model, WallModel::Dynamic | WallModel::Adami) {
                c.err(
                    format!("sph.obstacles[{i}].model"),
                    "an obstacle is dynamic or adami; mirror models apply to the domain's faces",
                );
            }
        }
    }
    if min.len() == dims && max.len() == dims {
        check_probes_and_lines(c, file, &region);
        for (i, sphere) in spec.fill_spheres.iter().enumerate() {
            c.point_in(
                &format!("sph.fill_spheres[{i}].center"),
                &sphere.center,
                &region,
            );
            if c.positive(&format!("sph.fill_spheres[{i}].radius"), sphere.radius, "m")
                && sphere.radius < spec.spacing
            {
                c.err(
                    format!("sph.fill_spheres[{i}].radius"),
                    format!(
                        "{} m is below the spacing {} m: the sphere would hold no fluid",
                        sphere.radius, spec.spacing
                    ),
                );
            }
        }
        let mut names = Vec::new();
        for (i, b) in spec.bodies.iter().enumerate() {
            check_body(c, &format!("sph.bodies[{i}]"), b, spec, &region, &mut names);
        }
    }
    // Excitations superpose (pulses adiabatically on whatever background a temperature
    // gradient set); two gradients would each define the whole temperature field.
    let gradients: Vec<usize> = (0..file.excitation.len())
        .filter(|&i| {
            matches!(
                file.excitation[i],
                ExcitationSpec::TemperatureGradient { .. }
            )
        })
        .collect();
    if let [first, second, ..] = gradients[..] {
        c.err(
            format!("excitation[{second}]"),
            format!(
                "a second temperature gradient: excitation[{first}] and excitation[{second}] \
                 would each set every particle's temperature, so they do not superpose; give \
                 one gradient"
            ),
        );
    }
    for (i, e) in file.excitation.iter().enumerate() {
        let path = format!("excitation[{i}]");
        match e {
            ExcitationSpec::RadialPulse { .. } | ExcitationSpec::PressurePulse { .. } => {
                check_pulse(c, &path, e, &region, medium)
            }
            ExcitationSpec::TemperatureGradient {
                axis,
                from,
                to,
                reference,
            } => {
                if *axis >= dims {
                    c.err(
                        format!("{path}.axis"),
                        format!("must be below the dimension {dims}, got {axis}"),
                    );
                }
                for (name, t) in [("from", *from), ("to", *to), ("reference", *reference)] {
                    c.positive(&format!("{path}.{name}"), t, "K");
                }
                if medium.is_some_and(|m| m.eos != EosKind::IdealGas) {
                    c.err(
                        format!("{path}.kind"),
                        "a temperature gradient needs an ideal gas",
                    );
                }
            }
            ExcitationSpec::Region {
                min,
                max,
                density,
                pressure,
                velocity,
            } => {
                let box_region = Region {
                    what: "the domain",
                    min: region.min.iter().map(|x| x - spec.spacing).collect(),
                    max: region.max.iter().map(|x| x + spec.spacing).collect(),
                };
                c.point_in(&format!("{path}.min"), min, &box_region);
                c.point_in(&format!("{path}.max"), max, &box_region);
                if let Some(d) = density {
                    c.positive(&format!("{path}.density"), *d, "kg/m³");
                }
                if let Some(p) = pressure {
                    c.positive(&format!("{path}.pressure"), *p, "Pa");
                }
                if !velocity.is_empty() && velocity.len() != dims {
                    c.err(
                        format!("{path}.velocity"),
                        format!("give {dims} components, got {}", velocity.len()),
                    );
                }
            }
            ExcitationSpec::PlanePulse { .. } => c.err(
                format!("{path}.kind"),
                "this excitation belongs to method \"fdtd\"",
            ),
            _ => c.err(
                format!("{path}.kind"),
                "this excitation belongs to method \"lumped\" (a tube)",
            ),
        }
    }
    if c.errors.len() > before || cells.len() != dims {
        return None;
    }
    let medium = medium?;
    let h = spec.kappa * spec.spacing;
    let support = match spec.kernel {
        KernelKind::Gaussian => 3.0 * h,
        _ => 2.0 * h,
    };
    // Wall layers as deep as the kernel reaches past a face from the fluid: layer k stands
    // (k − ½) s beyond it, within the support of a fluid particle on the face while
    // (k − ½) s < support. A variable h can grow past its rest value: its walls keep the
    // support's whole depth (one layer more where the two differ).
    let layers = if spec.variable_h() {
        (support / spec.spacing - 1e-9).ceil() as usize
    } else {
        ((support / spec.spacing + 0.5 - 1e-9).ceil() as usize - 1).max(1)
    };
    let whole: f64 = cells.iter().map(|&n| n as f64).product();
    // Boundary particles stand beyond the dynamic and Adami faces: a slab of `layers` per
    // such face, over the face's extent grown by the layers (corners counted twice).
    let shell: f64 = Face::ALL
        .iter()
        .filter(|f| f.axis() < dims)
        .filter(|&&f| matches!(spec.walls.model(f), WallModel::Dynamic | WallModel::Adami))
        .map(|f| {
            (0..dims)
                .map(|d| {
                    if d == f.axis() {
                        layers as f64
                    } else {
                        (cells[d] as f64) + 2.0 * layers as f64
                    }
                })
                .product::<f64>()
        })
        .sum();
    // Fluid: the whole domain, or the fill boxes' lattice points (overlaps counted twice).
    let fluid = if spec.fill.is_empty() {
        whole
    } else {
        spec.fill
            .iter()
            .map(|b| {
                let (lo, hi) = (b.min.coords(), b.max.coords());
                (0..dims)
                    .map(|d| ((hi[d] - lo[d]) / spec.spacing).round().max(0.0))
                    .product::<f64>()
            })
            .sum::<f64>()
            .min(whole)
    };
    let fluid = fluid
        + spec
            .fill_spheres
            .iter()
            .map(|b| crate::geometry::Shape::Sphere {
                center: crate::geometry::V3::zeros(),
                radius: b.radius,
            })
            .map(|s| s.mass_properties(dims).volume / spec.spacing.powi(dims as i32))
            .sum::<f64>();
    // Bodies: at most their volume's lattice points (a shell of `layers` is kept).
    let fluid_and_bodies: f64 = spec
        .bodies
        .iter()
        .filter_map(|b| b.shape.shape().ok())
        .map(|s| s.mass_properties(dims).volume / spec.spacing.powi(dims as i32))
        .sum();
    let shell = shell + fluid_and_bodies;
    if fluid < 1.0 {
        c.err(
            "sph.fill",
            "the fill boxes span less than one spacing along some axis: they would hold no fluid",
        );
        return None;
    }
    let particles = fluid + shell;
    if particles > MAX_PARTICLES {
        c.err("sph.spacing", format!("{particles:.3e} particles exceeds the limit of {MAX_PARTICLES:.0e}; use a coarser spacing"));
        return None;
    }
    // Nominal dt: the CFL limit of the fastest medium at rest (Eq. 88), or the fixed one.
    let c_max = media
        .iter()
        .map(|m| m.sound_speed)
        .fold(medium.sound_speed, f64::max);
    let cfl_dt = spec.cfl * h / c_max;
    let dt = spec.dt.unwrap_or(cfl_dt);
    if spec.dt.is_some_and(|dt| dt > h / c_max) {
        c.warnings.push(format!(
            "sph.dt = {dt:.3e} s exceeds h / c0 = {:.3e} s: expect the run to diverge",
            h / c_max
        ));
    }
    let steps = (file.duration / dt).ceil();
    let stabilised = matches!(
        spec.stabilisation,
        crate::scene::Stabilisation::DeltaSph { delta, .. } if delta > 0.0
    ) || matches!(
        spec.stabilisation,
        crate::scene::Stabilisation::Riemann {
            limit_density: false,
            ..
        }
    );
    sph_stability_warnings(c, spec, dims, steps, stabilised, medium.sound_speed);
    fixed_h_steepening_warning(c, spec, medium);
    driven_mirror_warning(c, spec, dims, file.duration, stabilised);
    duct_side_wall_warning(c, spec, dims, file.duration, c_max);
    if let Some(growth) = inviscid_growth(dims, spec.viscosity.alpha, c_max * dt / h, steps)
        && growth > 10.0
        && spec.integrator == crate::scene::Integrator::Predictor
        && !stabilised
    {
        c.warnings.push(format!(
            "sph.viscosity.alpha = 0: without viscosity the leapfrog (thesis Eq. 85-87) is \
             weakly unstable in {dims}-D: at c0 dt / h = {:.3} over {steps:.0} steps the \
             grid-scale sound {} (measured: a closed 2-D box \
             x32 in 2000 steps at 0.3, x1.08 at 0.15; a closed 1-D tube level for 2000 steps, \
             then x1e5 by step 6000 and diverged by 9200); half the step (sph.cfl or sph.dt) \
             gives about x{:.2}; sph.integrator = \"staggered\" keeps it within 1 % \
             over 20 000 steps, or set alpha = 0.1 (it then decays)",
            c_max * dt / h,
            if growth > 1e6 {
                "grows until the run diverges".to_string()
            } else {
                format!("grows by about x{growth:.0} in energy")
            },
            inviscid_growth(dims, 0.0, 0.5 * c_max * dt / h, 2.0 * steps).unwrap_or(1.0)
        ));
    }
    if steps * particles > MAX_WORK {
        c.err(
            "sph.spacing",
            format!("{particles:.3e} particles × {steps:.3e} steps exceeds the work limit of {MAX_WORK:.0e}"),
        );
        return None;
    }
    Some(SphParams {
        dims,
        smoothing_length: h,
        support,
        boundary_layers: layers,
        cells,
        fluid_particles: fluid as usize,
        max_particles: particles as usize,
        dt,
        media,
        sponges,
        impedances,
    })
}

/// `sph.faces` resolved into damping zones (`SpongeZone`) and impedance faces (face, Z):
/// an absorbing face's zone is the last `thickness` of the domain before it; an impedance
/// face needs a first-principle wall. Refused with summation density (ρ follows the
/// positions, so no part of it can be damped); a background (gravity's column, a
/// temperature gradient) stays, as the zones damp only what the flow made since the start.
/// `min`/`max`: the domain's corners.
pub(super) fn check_sph_faces(
    c: &mut Checker,
    spec: &SphSpec,
    file: &SceneFile,
    medium: Option<&Medium>,
    min: &[f64],
    max: &[f64],
) -> (Vec<crate::scene::SpongeZone>, Vec<(Face, f64)>) {
    let dims = spec.dims;
    let mut zones = Vec::new();
    let mut impedances = Vec::new();
    let (mut default_checked, mut default_ok) = (false, false);
    let piston = spec.piston.as_ref().map(|p| p.face);
    for super::fdtd::FaceToResolve {
        face,
        condition,
        named,
        path,
    } in super::fdtd::faces_to_resolve(c, "sph", &spec.faces, dims, piston)
    {
        let errors_before = c.errors.len();
        let (thickness, order, reflection) = match condition {
            FaceSpec::Rigid => continue,
            FaceSpec::Impedance {
                impedance,
                absorption,
            } => {
                let model = spec.walls.model(face);
                if model.first_principle().is_none() {
                    if named || !std::mem::replace(&mut default_checked, true) {
                        c.err(
                            format!("{path}.kind"),
                            format!(
                                "an SPH impedance face needs a first-principle wall (its \
                                 continuity takes the wall's velocity, which then follows \
                                 the pressure, u·n = p′/Z); {} is {}: use \
                                 sph.walls.{} = \"first-principle-lattice-mirrored\", or an \
                                 absorbing face with `reflection` R0 (it sends back R0 at \
                                 normal incidence)",
                                face.name(),
                                model.name(),
                                face.name()
                            ),
                        );
                    }
                    continue;
                }
                if let Some(z) =
                    super::fdtd::resolve_impedance(c, &path, *impedance, *absorption, medium)
                {
                    impedances.push((face, z));
                }
                continue;
            }
            FaceSpec::Absorbing {
                thickness,
                order,
                reflection,
            } => (*thickness, *order, *reflection),
        };
        // The default's profile is one condition however many faces take it.
        let checked_before = !named && std::mem::replace(&mut default_checked, true);
        if checked_before {
            if !default_ok {
                continue;
            }
        } else {
            let ok = super::fdtd::check_layer_profile(c, &path, thickness, order, reflection)
                && c.errors.len() == errors_before;
            if !named {
                default_ok = ok;
            }
            if !ok {
                continue;
            }
        }
        let axis = face.axis();
        let (Some(&lo), Some(&hi)) = (min.get(axis), max.get(axis)) else {
            continue;
        };
        if thickness >= hi - lo {
            c.err(
                format!("{path}.thickness"),
                format!(
                    "{thickness} m is the domain's whole extent along axis {axis} ({} m) or \
                     more: the damping zone lies inside the domain",
                    hi - lo
                ),
            );
            continue;
        }
        if spec.spacing.is_finite() && spec.spacing > 0.0 && thickness < 5.0 * spec.spacing {
            c.warnings.push(format!(
                "{path}: a damping zone {:.1} spacings deep is thinner than any `sphonic study \
                 absorbing --method sph` measured (5 spacings send back −27 dB at normal \
                 incidence, 10 spacings −32 dB); give at least 5 spacings ({} m)",
                thickness / spec.spacing,
                5.0 * spec.spacing
            ));
        }
        let Some(m) = medium else { continue };
        let start = if face.is_min() {
            lo + thickness
        } else {
            hi - thickness
        };
        zones.push(crate::scene::SpongeZone {
            face,
            start,
            depth: thickness,
            order,
            sigma_max: super::fdtd::layer_sigma_max(order, reflection, m.sound_speed, thickness),
        });
    }
    for axis in 0..dims {
        let both: Vec<&crate::scene::SpongeZone> =
            zones.iter().filter(|z| z.face.axis() == axis).collect();
        if let [a, b] = both[..] {
            let (lo_face, hi_face) = if a.face.is_min() { (a, b) } else { (b, a) };
            if lo_face.start > hi_face.start {
                c.err(
                    format!("sph.faces.{}.thickness", hi_face.face.name()),
                    format!(
                        "the damping zones of {} and {} overlap: together they are deeper \
                         than the domain along axis {axis}",
                        lo_face.face.name(),
                        hi_face.face.name()
                    ),
                );
            }
        }
    }
    if zones.is_empty() {
        return (zones, impedances);
    }
    let first = zones[0].face.name();
    if spec.density == DensityMode::Summation {
        c.err(
            "sph.density",
            format!(
                "sph.faces.{first} is absorbing: its damping zone damps part of each \
                 particle's density, which summation density recomputes from the positions; \
                 use density = \"continuity\""
            ),
        );
    }
    for (i, p) in file.probes.iter().enumerate() {
        let x = p.at.coords();
        if let Some(z) = zones
            .iter()
            .find(|z| x.get(z.face.axis()).is_some_and(|&x| z.sigma(x) > 0.0))
        {
            c.warnings.push(format!(
                "probes[{i}] ({}) lies in the damping zone of {}: it reads sound being \
                 damped",
                p.name,
                z.face.name()
            ));
        }
    }
    (zones, impedances)
}
