//! The part of an SPH solver above its backend, written once for sph-cpu (f64) and sph-gpu
//! (wgpu, float32): the scene's stage plan, the time loop's bookkeeping, the run's info,
//! its health figures and the divergence diagnosis.
//!
//! A backend keeps its particles and runs each stage of `SolverCore::plan`; what it reports
//! about the run it reports through this module: `SolverCore::info`, `health` over its fluid
//! particles, and `diagnose` over the particle its check found (sph-cpu checks every
//! particle on the host; sph-gpu flags one on the device and reads that one back).

use super::stages::StagePlan;
use crate::scene::Face;
use crate::scene::{EosKind, Medium};
use crate::sim::motion::{self, Motion};
use crate::sim::{Divergence, Health, SimError, SimInfo};

/// c0 Δt / h past which the leapfrog leaves its stable range (Eq. 88).
pub const STABLE_COURANT: f64 = 0.35;

/// A CFL Δt at or below this fraction of the nominal step has collapsed (both backends:
/// sph-cpu in `SolverCore::has_collapsed`, sph-gpu in stage `clock`).
pub const COLLAPSED_DT_FRACTION: f64 = 1e-4;

/// How far past a wall, in particle spacings, a fluid particle has gone through it (both
/// backends' checks: `Bounds::tolerance`, sph-gpu's `check_tolerance`).
pub const WALL_TOLERANCE_SPACINGS: f64 = 0.5;

/// Where `face` is at t: its rest position (`lo` or `hi` along its axis) moved by the
/// piston when it is the piston's face.
pub(crate) fn face_position(
    lo: &[f64],
    hi: &[f64],
    piston: Option<&(Face, Motion)>,
    face: Face,
    t: f64,
) -> f64 {
    let d = face.axis();
    let rest = if face.is_min() { lo[d] } else { hi[d] };
    rest + motion::face_shift(piston, face, t)
}

/// The time loop's bookkeeping and the step's plan.
#[derive(Debug, Clone)]
pub(crate) struct SolverCore {
    /// The stages of a step, in order.
    pub plan: StagePlan,
    /// Time of the state, s, and steps taken.
    pub time: f64,
    pub steps: u64,
    /// The last step's Δt (None before the first: its kick is half a step).
    pub dt_prev: Option<f64>,
    /// The scene's fixed Δt, else the CFL number of the adaptive one.
    pub fixed_dt: Option<f64>,
    pub cfl: f64,
    /// The nominal step (CFL at rest, or the fixed one): what a CFL Δt is measured against.
    pub nominal_dt: f64,
    /// The scene medium's speed of sound, m/s, and the smoothing length, m.
    pub c0: f64,
    pub smoothing_length: f64,
    /// Wall time the backend's set-up took, s.
    pub set_up_seconds: f64,
}

impl SolverCore {
    /// The core of a run that starts at t = 0.
    pub fn new(
        plan: StagePlan,
        fixed_dt: Option<f64>,
        cfl: f64,
        nominal_dt: f64,
        c0: f64,
        smoothing_length: f64,
    ) -> SolverCore {
        SolverCore {
            plan,
            time: 0.0,
            steps: 0,
            dt_prev: None,
            fixed_dt,
            cfl,
            nominal_dt,
            c0,
            smoothing_length,
            set_up_seconds: 0.0,
        }
    }

    /// The run's description, as both backends give it.
    pub fn info(
        &self,
        backend: &'static str,
        adapter: String,
        dims: usize,
        particles: usize,
        kernels_reused: Option<bool>,
    ) -> SimInfo {
        SimInfo {
            method: "sph",
            backend,
            adapter,
            dims,
            elements: particles,
            element_name: "particles",
            dt: self.fixed_dt.unwrap_or(self.nominal_dt),
            set_up_seconds: Some(self.set_up_seconds),
            kernels_reused,
        }
    }

    /// Books a step of `dt`.
    pub fn took_step(&mut self, dt: f64) {
        self.time += dt;
        self.steps += 1;
        self.dt_prev = Some(dt);
    }

    /// Whether a CFL Δt has collapsed (NaN, or at most 1e-4 of the nominal step).
    pub fn has_collapsed(&self, dt: f64) -> bool {
        dt.is_nan() || dt <= COLLAPSED_DT_FRACTION * self.nominal_dt
    }

    /// The divergence of a CFL time step that collapsed to `dt` in the next step.
    pub fn collapsed(&self, dt: f64) -> SimError {
        SimError::Diverged(Divergence {
            step: self.steps + 1,
            time: self.time,
            location: "whole domain".into(),
            cause: format!(
                "the CFL time step collapsed to {dt:.3e} s (nominal {:.3e} s)",
                self.nominal_dt
            ),
        })
    }

    /// The run's c0 Δt / h: past `STABLE_COURANT` the leapfrog is outside its stable range.
    pub fn courant(&self) -> f64 {
        match self.fixed_dt {
            Some(dt) => self.c0 * dt / self.smoothing_length,
            None => self.cfl,
        }
    }

    /// The divergence of the state now, at `location`, from `cause`; it adds what the time
    /// step has to do with it where the step is past the stable range.
    pub fn diverged(&self, location: String, cause: String) -> Divergence {
        let courant = self.courant();
        let hint = if courant > STABLE_COURANT {
            format!(
                " (the time step is c0 Δt / h = {courant:.3}, past the leapfrog's stable range \
                 ≤ {STABLE_COURANT}: lower sph.cfl or sph.dt)"
            )
        } else {
            String::new()
        };
        Divergence {
            step: self.steps,
            time: self.time,
            location,
            cause: cause + &hint,
        }
    }
}

/// One fluid particle as the health figures see it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FluidSample<'a> {
    pub mass: f64,
    pub speed_squared: f64,
    /// Specific internal energy above its medium's at rest, J/kg.
    pub stored: f64,
    /// Gauge pressure, Pa, and density, kg/m³.
    pub gauge: f64,
    pub density: f64,
    pub medium: &'a Medium,
}

/// The health figures of the fluid, with the run's mirror images and boundary particles.
pub(crate) fn health<'a>(
    fluid: impl Iterator<Item = FluidSample<'a>>,
    c0: f64,
    images: usize,
    boundary_particles: usize,
) -> Health {
    let (mut kinetic, mut stored, mut mass) = (0.0, 0.0, 0.0);
    let (mut max_p, mut max_v2, mut acoustic) = (0.0f64, 0.0f64, 0.0);
    for s in fluid {
        kinetic += 0.5 * s.mass * s.speed_squared;
        stored += s.mass * s.stored;
        mass += s.mass;
        max_p = max_p.max(s.gauge.abs());
        max_v2 = max_v2.max(s.speed_squared);
        acoustic += acoustic_potential(s.medium, s.mass / s.density, s.gauge);
    }
    let max_v = max_v2.sqrt();
    Health {
        kinetic_energy: kinetic,
        stored_energy: stored,
        mass,
        max_abs_pressure: max_p,
        figures: vec![
            ("max_speed", max_v),
            ("max_speed_over_c0", max_v / c0),
            ("acoustic_energy", kinetic + acoustic),
            ("images", images as f64),
            ("boundary_particles", boundary_particles as f64),
        ],
    }
}

/// A particle's acoustic potential energy V p'² / (2 ρ0 c0²), J: with the kinetic energy,
/// the second-order energy of sound, which (unlike kinetic + internal energy above rest)
/// has no first-order term p0 ΔV, so it stays level in a passive closed box whatever
/// volume the walls let the gas take (`Health` figure `acoustic_energy`).
pub(crate) fn acoustic_potential(m: &Medium, volume: f64, gauge: f64) -> f64 {
    volume * gauge * gauge / (2.0 * m.density * m.sound_speed * m.sound_speed)
}

/// Where the domain's faces are at the time of a check, and how far past them a fluid
/// particle may be.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bounds<'a> {
    pub dims: usize,
    /// The faces' rest positions, and the moving wall.
    pub lo: &'a [f64],
    pub hi: &'a [f64],
    pub piston: Option<&'a (Face, Motion)>,
    pub time: f64,
    /// Past a face by more than the kernel's support: the particle left the domain; by
    /// more than `tolerance` (`WALL_TOLERANCE_SPACINGS`): it went through the wall.
    pub support: f64,
    pub tolerance: f64,
}

impl Bounds<'_> {
    /// `tolerance` for particles of this spacing, m.
    pub fn tolerance(spacing: f64) -> f64 {
        WALL_TOLERANCE_SPACINGS * spacing
    }

    fn face(&self, face: Face) -> f64 {
        face_position(self.lo, self.hi, self.piston, face, self.time)
    }
}

/// One particle as the divergence check sees it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Checked<'a> {
    pub x: &'a [f64],
    pub v: &'a [f64],
    pub density: f64,
    /// Specific internal energy, J/kg.
    pub energy: f64,
    pub medium: &'a Medium,
    pub fluid: bool,
}

/// What is wrong with a particle, if anything: a value not finite, a density outside
/// 1e-3 .. 1e3 of its medium's, a gas's internal energy at or below 0; for a fluid particle
/// also leaving the domain or going through a wall.
pub(crate) fn diagnose(p: &Checked, bounds: &Bounds) -> Option<String> {
    let (rho, e) = (p.density, p.energy);
    if !(p.x.iter().all(|v| v.is_finite())
        && rho.is_finite()
        && e.is_finite()
        && p.v.iter().all(|v| v.is_finite()))
    {
        return Some("a position, velocity, density or energy is not finite".into());
    }
    let ratio = rho / p.medium.density;
    if !(1e-3..=1e3).contains(&ratio) {
        return Some(format!(
            "density {rho:.4e} kg/m³ is {ratio:.3e} × ρ0, outside 1e-3 .. 1e3"
        ));
    }
    if e <= 0.0 && p.medium.eos == EosKind::IdealGas {
        return Some(format!(
            "internal energy {e:.4e} J/kg ≤ 0 (absolute pressure went negative)"
        ));
    }
    if !p.fluid {
        return None;
    }
    for d in 0..bounds.dims {
        let (min, max) = (Face::of(d, true), Face::of(d, false));
        let (lo, hi) = (bounds.face(min), bounds.face(max));
        let x = p.x[d];
        if x < lo - bounds.support || x > hi + bounds.support {
            return Some(format!("the fluid particle left the domain along axis {d}"));
        }
        if x < lo - bounds.tolerance {
            return Some(format!(
                "the fluid particle penetrated the {} wall",
                min.name()
            ));
        }
        if x > hi + bounds.tolerance {
            return Some(format!(
                "the fluid particle penetrated the {} wall",
                max.name()
            ));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn air() -> Medium {
        let (gamma, density, pressure) = (1.4, 1.2, 101_325.0);
        Medium {
            eos: EosKind::IdealGas,
            gamma,
            density,
            pressure,
            sound_speed: (gamma * pressure / density).sqrt(),
        }
    }

    #[test]
    fn the_diagnosis_names_what_went_wrong_first() {
        let m = air();
        let bounds = Bounds {
            dims: 2,
            lo: &[0.0, 0.0],
            hi: &[1.0, 1.0],
            piston: None,
            time: 0.0,
            support: 0.03,
            tolerance: 0.005,
        };
        let e = 2.1e5;
        let at = |x: &[f64], rho: f64, energy: f64| {
            let p = Checked {
                x,
                v: &[0.0, 0.0],
                density: rho,
                energy,
                medium: &m,
                fluid: true,
            };
            diagnose(&p, &bounds)
        };
        assert_eq!(at(&[0.5, 0.5], m.density, e), None);
        assert!(
            at(&[f64::NAN, 0.5], m.density, e)
                .unwrap()
                .contains("not finite")
        );
        assert!(
            at(&[0.5, 0.5], -0.4, e)
                .unwrap()
                .contains("outside 1e-3 .. 1e3")
        );
        assert!(at(&[0.5, 0.5], m.density, -1.0).unwrap().contains("≤ 0"));
        let through = at(&[0.5, 1.01], m.density, e).unwrap();
        assert!(through.contains("penetrated the y-max wall"), "{through}");
        let left = at(&[-0.05, 0.5], m.density, e).unwrap();
        assert!(left.contains("left the domain along axis 0"), "{left}");
    }

    #[test]
    fn the_hint_appears_only_past_the_stable_courant_number() {
        let plan = StagePlan::of(false, false, true, false);
        let stable = SolverCore::new(plan, Some(1e-6), 0.2, 1e-6, 343.0, 0.0065);
        let d = stable.diverged("here".into(), "cause".into());
        assert_eq!(d.cause, "cause");
        let fast = SolverCore::new(plan, Some(4e-5), 0.2, 1e-6, 343.0, 0.0065);
        let d = fast.diverged("here".into(), "cause".into());
        assert!(d.cause.contains("c0 Δt / h = 2.111"), "{}", d.cause);
    }

    #[test]
    fn health_sums_the_fluid() {
        let m = air();
        let s = |v2: f64, p: f64| FluidSample {
            mass: 2.0,
            speed_squared: v2,
            stored: 1.0,
            gauge: p,
            density: m.density,
            medium: &m,
        };
        let h = health([s(4.0, -3.0), s(1.0, 2.0)].into_iter(), 343.0, 7, 5);
        assert_eq!(h.kinetic_energy, 5.0);
        assert_eq!(h.stored_energy, 4.0);
        assert_eq!(h.mass, 4.0);
        assert_eq!(h.max_abs_pressure, 3.0);
        assert_eq!(h.figures[0], ("max_speed", 2.0));
        assert_eq!(h.figures[3], ("images", 7.0));
        assert_eq!(h.figures[4], ("boundary_particles", 5.0));
    }
}
