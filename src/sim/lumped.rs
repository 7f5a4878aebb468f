//! The 1-D lumped mass model (PHYSICS.md §1, thesis ch. 3): masses joined by gas springs.
//!
//! A tube of length L holds `masses` mass points at rest positions x_i = i Δx, Δx = L/(N−1).
//! Interior masses carry one slab, m = ρ0 A Δx (Eq. 39); the two end masses carry half a slab,
//! which puts a pressure node exactly at an open end and a velocity node exactly at a closed
//! one, so the discrete tube's eigenfrequencies are n c0 / (2L) with no end correction.
//!
//! State is the displacement u_i from rest (not the absolute position), and springs report
//! gauge force F − p0 A, so nothing subtracts two large numbers to find a small one.
//! Time integration is position Verlet (Eq. 41–43), first step by Taylor expansion.

use super::motion::Motion;
use super::probe::{Health, LineFrame, ProbeFrame, ProbeValue};
use super::{Divergence, SimError, SimInfo, Simulation, StepStats};
use crate::scene::{Direction, EndSpec, ExcitationSpec, Medium, Scene, SpringLaw};
use rayon::prelude::*;

/// Bytes of state per mass: displacement, previous displacement, spring force.
pub const BYTES_PER_MASS: usize = 3 * std::mem::size_of::<f64>();
/// Throughput `sphonic check` assumes for its time estimate (measured with `sphonic bench
/// --method lumped` on the 2-core reference machine, adiabatic springs, 1e6 masses).
pub const ESTIMATED_UPDATES_PER_SECOND: f64 = 5e7;
/// Below this many masses a step runs on one thread: rayon's fork/join would cost more.
const PARALLEL_THRESHOLD: usize = 32_768;
/// Work unit of one rayon task.
const CHUNK: usize = 8_192;

/// How a tube end behaves.
#[derive(Debug, Clone, PartialEq)]
enum End {
    /// Ambient pressure outside (gauge force 0); the end mass moves freely.
    Open,
    /// Held at rest.
    Closed,
    /// Moved as prescribed; `sign` turns "into the tube" into ±x.
    Driven { motion: Motion, sign: f64 },
}

impl End {
    fn new(spec: &EndSpec, sign: f64) -> End {
        match spec {
            EndSpec::Open {} => End::Open,
            EndSpec::Closed {} => End::Closed,
            EndSpec::Driven { motion } => End::Driven {
                motion: Motion::new(motion),
                sign,
            },
        }
    }

    fn is_free(&self) -> bool {
        matches!(self, End::Open)
    }

    /// Prescribed displacement at t, when the end is not free.
    fn displacement(&self, t: f64) -> Option<f64> {
        match self {
            End::Open => None,
            End::Closed => Some(0.0),
            End::Driven { motion, sign } => Some(sign * motion.displacement(t)),
        }
    }

    fn velocity(&self, t: f64) -> Option<f64> {
        match self {
            End::Open => None,
            End::Closed => Some(0.0),
            End::Driven { motion, sign } => Some(sign * motion.velocity(t)),
        }
    }
}

/// The spring law, in gauge form: force minus the ambient p0 A, as a function of strain.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Spring {
    law: SpringLaw,
    gamma: f64,
    /// p0 A, N.
    p0_area: f64,
}

impl Spring {
    /// Gauge force F − p0 A at strain s = l/Δx − 1 (Eq. 35 / 36).
    #[inline(always)]
    fn gauge_force(&self, strain: f64) -> f64 {
        match self.law {
            SpringLaw::Linear => -self.gamma * self.p0_area * strain,
            // p0 A ((1+s)^−γ − 1), written with exp_m1/ln_1p to keep small strains exact.
            SpringLaw::Adiabatic => self.p0_area * (-self.gamma * strain.ln_1p()).exp_m1(),
        }
    }

    /// Strain that holds gauge pressure p (the inverse of `gauge_force` / A).
    fn strain_for_pressure(&self, p: f64, p0: f64) -> f64 {
        match self.law {
            SpringLaw::Linear => -p / (self.gamma * p0),
            SpringLaw::Adiabatic => ((p / p0).ln_1p() / -self.gamma).exp_m1(),
        }
    }

    /// Energy stored in one spring relative to rest, J: −∫ F' dl from Δx to l.
    fn stored_energy(&self, strain: f64, dx: f64) -> f64 {
        match self.law {
            SpringLaw::Linear => 0.5 * self.gamma * self.p0_area * dx * strain * strain,
            SpringLaw::Adiabatic => {
                let g1 = self.gamma - 1.0;
                self.p0_area * dx * ((-g1 * strain.ln_1p()).exp_m1() / g1 + strain)
            }
        }
    }
}

/// The lumped mass model of one tube.
pub struct LumpedModel {
    medium: Medium,
    spring: Spring,
    dx: f64,
    dt: f64,
    /// Cross-section, m².
    area: f64,
    /// Mass of an interior point, kg.
    mass: f64,
    damping: f64,
    left: End,
    right: End,
    /// Displacement at the current time t.
    u: Vec<f64>,
    /// Displacement at t − dt.
    u_prev: Vec<f64>,
    /// Gauge force of each spring (scratch of the step).
    force: Vec<f64>,
    time: f64,
    steps: u64,
    probes: Vec<f64>,
}

impl LumpedModel {
    /// Builds the model of a validated lumped scene, in its initial state.
    pub fn new(scene: &Scene) -> LumpedModel {
        let params = scene
            .lumped
            .expect("a validated lumped scene has lumped parameters");
        let tube = scene
            .file
            .tube
            .as_ref()
            .expect("a validated lumped scene has a tube");
        let medium = scene.medium;
        let n = params.masses;
        let mut model = LumpedModel {
            medium,
            spring: Spring {
                law: params.spring,
                gamma: medium.gamma,
                p0_area: medium.pressure * tube.area,
            },
            dx: params.dx,
            dt: params.dt,
            area: tube.area,
            mass: medium.density * tube.area * params.dx,
            damping: params.damping,
            left: End::new(&tube.left, 1.0),
            right: End::new(&tube.right, -1.0),
            u: vec![0.0; n],
            u_prev: vec![0.0; n],
            force: vec![0.0; n - 1],
            time: 0.0,
            steps: 0,
            probes: scene.file.probes.iter().map(|p| p.at.coords()[0]).collect(),
        };
        model.set_initial_state(&scene.file.excitation);
        model
    }

    /// Displacements and velocities from the scene's excitations, then u(−dt) by Taylor
    /// expansion so that the first Verlet step is u(dt) = u + v dt + a dt²/2.
    fn set_initial_state(&mut self, excitations: &[ExcitationSpec]) {
        let n = self.u.len();
        let dx = self.dx;
        let p0 = self.medium.pressure;
        let mut pressure = vec![0.0; n - 1];
        let mut velocity = vec![0.0; n];
        for e in excitations {
            match e {
                ExcitationSpec::Impulse { at, pressure: p } => {
                    let j = ((at / dx).floor() as usize).min(n - 2);
                    pressure[j] += p;
                }
                ExcitationSpec::Triangle {
                    center,
                    width,
                    amplitude,
                } => {
                    for (j, p) in pressure.iter_mut().enumerate() {
                        let x = (j as f64 + 0.5) * dx;
                        *p += amplitude * (1.0 - 2.0 * (x - center).abs() / width).max(0.0);
                    }
                }
                ExcitationSpec::PressureTable {
                    x: xs,
                    pressure: ps,
                } => {
                    for (j, p) in pressure.iter_mut().enumerate() {
                        *p += table_value(xs, ps, (j as f64 + 0.5) * dx);
                    }
                }
                // Validation keeps SPH and FDTD excitations out of lumped scenes.
                ExcitationSpec::RadialPulse { .. }
                | ExcitationSpec::PlanePulse { .. }
                | ExcitationSpec::PressurePulse { .. }
                | ExcitationSpec::TemperatureGradient { .. }
                | ExcitationSpec::Region { .. } => {}
                ExcitationSpec::Solitary {
                    center,
                    width,
                    amplitude,
                    direction,
                } => {
                    let width = width.unwrap_or_else(|| self.solitary_width(*amplitude));
                    let profile = |x: f64| amplitude / ((x - center) / width).cosh().powi(2);
                    let sign = match direction {
                        Direction::Right => 1.0,
                        Direction::Left => -1.0,
                    };
                    for (j, p) in pressure.iter_mut().enumerate() {
                        *p += profile((j as f64 + 0.5) * dx);
                    }
                    for (i, v) in velocity.iter_mut().enumerate() {
                        *v += sign * self.simple_wave_velocity(profile(i as f64 * dx));
                    }
                }
            }
        }
        // Displacements from strains, anchored at a held end when there is one.
        let strain: Vec<f64> = pressure
            .iter()
            .map(|&p| self.spring.strain_for_pressure(p, p0))
            .collect();
        if self.left.is_free() && !self.right.is_free() {
            for j in (0..n - 1).rev() {
                self.u[j] = self.u[j + 1] - strain[j] * dx;
            }
        } else {
            for (j, s) in strain.iter().enumerate() {
                self.u[j + 1] = self.u[j] + s * dx;
            }
            // Both ends held: the tube's gas mass is fixed, so a uniform strain takes up the
            // difference and the profile is offset by its mean pressure (a static state).
            if let Some(d) = self.right.displacement(0.0) {
                let mismatch = self.u[n - 1] - d;
                for (i, u) in self.u.iter_mut().enumerate() {
                    *u -= mismatch * i as f64 / (n - 1) as f64;
                }
            }
        }
        if let Some(v) = self.left.velocity(0.0) {
            velocity[0] = v;
        }
        if let Some(v) = self.right.velocity(0.0) {
            velocity[n - 1] = v;
        }
        // Velocities enter through u(−dt); with damping the first step's damper sees them.
        let dt = self.dt;
        for ((prev, u), v) in self.u_prev.iter_mut().zip(&self.u).zip(&velocity) {
            *prev = u - v * dt;
        }
        compute_forces(
            &self.spring,
            self.damping,
            dx,
            dt,
            &self.u,
            &self.u_prev,
            &mut self.force,
        );
        for i in 0..n {
            let a = self.acceleration(i, &self.force);
            self.u_prev[i] += 0.5 * a * dt * dt;
        }
        if let Some(d) = self.left.displacement(-dt) {
            self.u_prev[0] = d;
        }
        if let Some(d) = self.right.displacement(-dt) {
            self.u_prev[n - 1] = d;
        }
    }

    /// Width of the lattice's KdV soliton of peak pressure A: the model's dispersion
    /// ω ≈ c0 k (1 − (1 − C²) k² Δx² / 24) (chain plus Verlet) balances the nonlinear speed-up
    /// c = c0 + a p', a = (γ+1)/(2 ρ0 c0), at w = √(12 δ / (a A)), δ = c0 Δx² (1 − C²) / 24.
    fn solitary_width(&self, amplitude: f64) -> f64 {
        let c0 = self.medium.sound_speed;
        let courant = c0 * self.dt / self.dx;
        let a = 0.5 * (self.medium.gamma + 1.0) / (self.medium.density * c0);
        let delta = c0 * self.dx * self.dx * (1.0 - courant * courant).max(0.0) / 24.0;
        (12.0 * delta / (a * amplitude)).sqrt().max(self.dx)
    }

    /// Particle velocity of a simple (one-way) wave carrying gauge pressure p: the Riemann
    /// invariant of the adiabatic gas, or p / (ρ0 c0) for the linear model.
    fn simple_wave_velocity(&self, p: f64) -> f64 {
        let Medium {
            gamma,
            pressure: p0,
            sound_speed: c0,
            ..
        } = self.medium;
        match self.spring.law {
            SpringLaw::Linear => p / (self.medium.density * c0),
            SpringLaw::Adiabatic => {
                let k = (gamma - 1.0) / (2.0 * gamma);
                2.0 * c0 / (gamma - 1.0) * (k * (p / p0).ln_1p()).exp_m1()
            }
        }
    }

    /// Acceleration of mass i from spring forces (Eq. 25); 0 for held ends.
    #[inline(always)]
    fn acceleration(&self, i: usize, force: &[f64]) -> f64 {
        let n = self.u.len();
        if i == 0 {
            if self.left.is_free() {
                -force[0] / (0.5 * self.mass)
            } else {
                0.0
            }
        } else if i == n - 1 {
            if self.right.is_free() {
                force[n - 2] / (0.5 * self.mass)
            } else {
                0.0
            }
        } else {
            (force[i - 1] - force[i]) / self.mass
        }
    }

    /// Gauge force of spring j from the current state (for sampling; the step has its own).
    fn spring_force_now(&self, j: usize) -> f64 {
        let s = (self.u[j + 1] - self.u[j]) / self.dx;
        let mut f = self.spring.gauge_force(s);
        if self.damping > 0.0 {
            let dv = (self.u[j + 1] - self.u_prev[j + 1] - self.u[j] + self.u_prev[j]) / self.dt;
            f -= self.damping * dv;
        }
        f
    }

    /// Velocity of mass i at the current time: (u − u_prev)/dt + a dt/2, the central
    /// difference Verlet implies; prescribed ends report their motion.
    fn mass_velocity(&self, i: usize) -> f64 {
        let n = self.u.len();
        let held = match i {
            0 => self.left.velocity(self.time),
            i if i == n - 1 => self.right.velocity(self.time),
            _ => None,
        };
        if let Some(v) = held {
            return v;
        }
        let f_left = if i > 0 {
            self.spring_force_now(i - 1)
        } else {
            0.0
        };
        let f_right = if i < n - 1 {
            self.spring_force_now(i)
        } else {
            0.0
        };
        let m = if i == 0 || i == n - 1 {
            0.5 * self.mass
        } else {
            self.mass
        };
        let a = (f_left - f_right) / m;
        (self.u[i] - self.u_prev[i]) / self.dt + 0.5 * a * self.dt
    }

    fn position(&self, i: usize) -> f64 {
        i as f64 * self.dx + self.u[i]
    }

    fn spring_strain(&self, j: usize) -> f64 {
        (self.u[j + 1] - self.u[j]) / self.dx
    }

    /// Gauge pressure of spring j, Pa.
    fn spring_pressure(&self, j: usize) -> f64 {
        self.spring.gauge_force(self.spring_strain(j)) / self.area
    }

    /// Reading at a fixed point x in space (Eulerian), interpolated linearly between masses
    /// (velocity, displacement) and between spring centres (pressure, density). Towards an
    /// open end pressure falls linearly to 0 at the end mass; at a held end it is held.
    pub fn read_at(&self, x: f64) -> ProbeValue {
        let n = self.u.len();
        // Masses stay ordered while no spring has crossed (the step checks that).
        let i = partition(n, |i| self.position(i) <= x)
            .saturating_sub(1)
            .min(n - 2);
        let (xa, xb) = (self.position(i), self.position(i + 1));
        let w = ((x - xa) / (xb - xa)).clamp(0.0, 1.0);
        let va = self.mass_velocity(i);
        let vb = self.mass_velocity(i + 1);
        let velocity = va + (vb - va) * w;
        let displacement = self.u[i] + (self.u[i + 1] - self.u[i]) * w;
        // Pressure and density between spring centres.
        let centre = |j: usize| 0.5 * (self.position(j) + self.position(j + 1));
        let state = |j: usize| {
            let s = self.spring_strain(j);
            (self.spring_pressure(j), self.medium.density / (1.0 + s))
        };
        let (pressure, density) = if x < centre(0) {
            let (p, rho) = state(0);
            if self.left.is_free() {
                let w = ((x - self.position(0)) / (centre(0) - self.position(0))).clamp(0.0, 1.0);
                (p * w, self.medium.density + (rho - self.medium.density) * w)
            } else {
                (p, rho)
            }
        } else if x >= centre(n - 2) {
            let (p, rho) = state(n - 2);
            if self.right.is_free() {
                let end = self.position(n - 1);
                let w = ((end - x) / (end - centre(n - 2))).clamp(0.0, 1.0);
                (p * w, self.medium.density + (rho - self.medium.density) * w)
            } else {
                (p, rho)
            }
        } else {
            let j = if x < centre(i) { i - 1 } else { i };
            let j = j.min(n - 3);
            let (ca, cb) = (centre(j), centre(j + 1));
            let w = ((x - ca) / (cb - ca)).clamp(0.0, 1.0);
            let (pa, ra) = state(j);
            let (pb, rb) = state(j + 1);
            (pa + (pb - pa) * w, ra + (rb - ra) * w)
        };
        ProbeValue {
            pressure,
            density,
            velocity: [velocity, 0.0, 0.0],
            displacement: Some([displacement, 0.0, 0.0]),
        }
    }
}

/// Number of leading indices in 0..n for which `pred` holds (pred true then false).
fn partition(n: usize, pred: impl Fn(usize) -> bool) -> usize {
    let (mut lo, mut hi) = (0, n);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if pred(mid) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Piecewise-linear interpolation through (xs, ys), zero outside.
fn table_value(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    if xs.len() == 1 {
        return if x == xs[0] { ys[0] } else { 0.0 };
    }
    if x < xs[0] || x > xs[xs.len() - 1] {
        return 0.0;
    }
    let i = xs.partition_point(|&v| v <= x).clamp(1, xs.len() - 1);
    let w = (x - xs[i - 1]) / (xs[i] - xs[i - 1]);
    ys[i - 1] + (ys[i] - ys[i - 1]) * w
}

/// Gauge force of every spring into `force`; returns the smallest l/Δx seen, and where
/// (NaN lengths count as crossings).
fn compute_forces(
    spring: &Spring,
    damping: f64,
    dx: f64,
    dt: f64,
    u: &[f64],
    u_prev: &[f64],
    force: &mut [f64],
) -> (f64, usize) {
    let inv_dx = 1.0 / dx;
    let kernel = |offset: usize, f: &mut [f64]| -> (f64, usize) {
        let mut min = (f64::INFINITY, 0usize);
        for (k, fj) in f.iter_mut().enumerate() {
            let j = offset + k;
            let s = (u[j + 1] - u[j]) * inv_dx;
            let ratio = 1.0 + s;
            if ratio.is_nan() {
                min = (f64::NEG_INFINITY, j);
            } else if ratio < min.0 {
                min = (ratio, j);
            }
            let mut fv = spring.gauge_force(s);
            if damping > 0.0 {
                let dv = (u[j + 1] - u_prev[j + 1] - u[j] + u_prev[j]) / dt;
                fv -= damping * dv;
            }
            *fj = fv;
        }
        min
    };
    if force.len() < PARALLEL_THRESHOLD {
        kernel(0, force)
    } else {
        force
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, f)| kernel(c * CHUNK, f))
            .reduce(|| (f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
    }
}

impl Simulation for LumpedModel {
    fn info(&self) -> SimInfo {
        SimInfo {
            method: "lumped",
            backend: "lumped",
            adapter: format!("cpu ({} threads)", rayon::current_num_threads()),
            dims: 1,
            elements: self.u.len(),
            element_name: "masses",
            dt: self.dt,
            set_up_seconds: None,
            kernels_reused: None,
        }
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    /// One position-Verlet step: spring forces at t, then u(t+dt) = 2u − u(t−dt) + a dt².
    fn step(&mut self) -> Result<StepStats, SimError> {
        let (dt, dx) = (self.dt, self.dx);
        let (min_ratio, at) = compute_forces(
            &self.spring,
            self.damping,
            dx,
            dt,
            &self.u,
            &self.u_prev,
            &mut self.force,
        );
        if min_ratio.is_nan() || min_ratio <= 0.0 {
            return Err(SimError::Diverged(Divergence {
                step: self.steps + 1,
                time: self.time,
                location: format!(
                    "spring {at} (between masses {at} and {}, rest position {:.6} m)",
                    at + 1,
                    (at as f64 + 0.5) * dx
                ),
                cause: if min_ratio.is_finite() {
                    format!(
                        "masses crossed: spring length {:.3e} m ≤ 0 (a shock the lumped model \
                         cannot hold; lower the amplitude, or the Courant number if it is ≥ 1)",
                        min_ratio * dx
                    )
                } else {
                    "spring length is not finite (the state blew up; is the Courant number ≥ 1?)"
                        .to_string()
                },
            }));
        }
        let n = self.u.len();
        let dt2 = dt * dt;
        let inv_m = 1.0 / self.mass;
        let force = &self.force;
        let u = &self.u;
        // Interior masses; u_prev becomes u(t+dt) in place.
        let update = |offset: usize, out: &mut [f64]| {
            for (k, next) in out.iter_mut().enumerate() {
                let i = offset + k;
                if i == 0 || i == n - 1 {
                    continue;
                }
                let a = (force[i - 1] - force[i]) * inv_m;
                *next = 2.0 * u[i] - *next + a * dt2;
            }
        };
        if n < PARALLEL_THRESHOLD {
            update(0, &mut self.u_prev);
        } else {
            self.u_prev
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|(c, out)| update(c * CHUNK, out));
        }
        let t_next = self.time + dt;
        for (i, end) in [(0, &self.left), (n - 1, &self.right)] {
            self.u_prev[i] = match end.displacement(t_next) {
                Some(d) => d,
                None => {
                    let a = if i == 0 {
                        -force[0] / (0.5 * self.mass)
                    } else {
                        force[n - 2] / (0.5 * self.mass)
                    };
                    2.0 * u[i] - self.u_prev[i] + a * dt2
                }
            };
        }
        std::mem::swap(&mut self.u, &mut self.u_prev);
        self.steps += 1;
        // Time as steps × dt, so it does not drift over millions of additions.
        self.time = self.steps as f64 * dt;
        Ok(StepStats { dt })
    }

    fn sample(&mut self, frame: &mut ProbeFrame) {
        frame.time = self.time;
        frame.values.clear();
        for &x in &self.probes {
            frame.values.push(self.read_at(x));
        }
    }

    fn sample_lines(&mut self, lines: &mut [LineFrame]) {
        for line in lines.iter_mut() {
            line.time = self.time;
            for k in 0..line.positions.len() {
                let v = self.read_at(line.positions[k][0]);
                line.pressure[k] = v.pressure;
                line.density[k] = v.density;
                line.velocity[k] = v.velocity;
            }
        }
    }

    fn health(&self) -> Health {
        let n = self.u.len();
        let mut kinetic = 0.0;
        for i in 0..n {
            let m = if i == 0 || i == n - 1 {
                0.5 * self.mass
            } else {
                self.mass
            };
            let v = self.mass_velocity(i);
            kinetic += 0.5 * m * v * v;
        }
        let mut stored = 0.0;
        let mut max_p: f64 = 0.0;
        let mut min_ratio = f64::INFINITY;
        for j in 0..n - 1 {
            let s = self.spring_strain(j);
            stored += self.spring.stored_energy(s, self.dx);
            max_p = max_p.max(self.spring_pressure(j).abs());
            min_ratio = min_ratio.min(1.0 + s);
        }
        // Mass between the tube's ends is fixed by construction; report the gas mass.
        let length = self.position(n - 1) - self.position(0);
        let total_mass = self.mass * (n - 1) as f64;
        Health {
            kinetic_energy: kinetic,
            stored_energy: stored,
            mass: total_mass,
            max_abs_pressure: max_p,
            figures: vec![
                ("min_spring_ratio", min_ratio),
                ("tube_length", length),
                ("courant", self.medium.sound_speed * self.dt / self.dx),
            ],
        }
    }
}
