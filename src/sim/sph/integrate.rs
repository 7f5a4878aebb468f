//! sph-cpu's integrator stages: `time_step` (CFL, Eq. 88–89), `leapfrog` (Eq. 85–87),
//! the staggered integrator's second pass and the absorbing faces' damping zones.

use super::*;

impl<const D: usize> SphSolver<D> {
    /// Stage `time step`: fixed, or Eq. 88–89 from the rates just found.
    pub(super) fn time_step(&self) -> f64 {
        if let Some(dt) = self.core.fixed_dt {
            return dt;
        }
        let mut dt = f64::INFINITY;
        for a in 0..self.n_fluid {
            let h = if self.variable_h {
                self.all_h[a]
            } else {
                self.kernel.smoothing_length
            };
            let ca = self.all_c[a];
            let mu = self.rates[a].max_mu;
            dt = dt.min(h / (ca + 0.6 * (self.alpha * ca + self.beta * mu)));
            let f = self.rates[a].acc.norm();
            if f > 0.0 {
                dt = dt.min((h / f).sqrt());
            }
        }
        if dt.is_finite() {
            self.core.cfl * dt
        } else {
            self.core.nominal_dt
        }
    }

    /// Stage `leapfrog` (Eq. 85–87): kick to t + Δt/2, drift to t + Δt, predict at t + Δt.
    pub(super) fn leapfrog(&mut self, dt: f64) {
        let kick = match self.core.dt_prev {
            None => 0.5 * dt,
            Some(prev) => 0.5 * (prev + dt),
        };
        let first = self.core.dt_prev.is_none();
        let t_mid = self.core.time + 0.5 * dt;
        let t_next = self.core.time + dt;
        let v_piston_mid = self.piston_velocity(t_mid);
        let v_piston_next = self.piston_velocity(t_next);
        let x_piston_next = self.piston_displacement(t_next);
        for a in 0..self.pos.len() {
            let r = self.rates[a];
            let base_rho = if first {
                self.rho_now[a]
            } else {
                self.rho_half[a]
            };
            let base_e = if first { self.e_now[a] } else { self.e_half[a] };
            // The staggered integrator advances ρ and e after the drift (`step`).
            if !self.staggered {
                self.rho_half[a] = base_rho + kick * r.drho;
                // A Tait liquid's pressure depends on density alone: its e is not evolved.
                let liquid = self.media[self.medium_of[a] as usize].eos == EosKind::Tait;
                let de = if liquid { 0.0 } else { r.de };
                self.e_half[a] = base_e + kick * de;
                self.rho_now[a] = self.rho_half[a] + 0.5 * dt * r.drho;
                self.e_now[a] = self.e_half[a] + 0.5 * dt * de;
            }
            match self.roles[a] {
                Role::Fluid => {
                    let base_v = if first { self.v_now[a] } else { self.v_half[a] };
                    self.v_half[a] = base_v + r.acc * kick;
                    self.pos[a] += (self.v_half[a] + r.xsph) * dt;
                    self.v_now[a] = self.v_half[a] + r.acc * (0.5 * dt);
                }
                Role::Boundary { piston, .. } => {
                    if piston {
                        self.v_half[a] = v_piston_mid;
                        self.v_now[a] = v_piston_next;
                        self.pos[a] = self.rest[a] + x_piston_next;
                    }
                }
            }
        }
        // Bodies, then their particles; the domain's walls take the fluid's impulse.
        let g = v3_of(&self.gravity);
        for body in &mut self.bodies {
            body.advance(g, dt, kick, first, t_mid, t_next);
            for (j, offset) in body.offsets.iter().enumerate() {
                let a = body.first + j;
                let (x, v) = body.point(offset);
                self.pos[a] = vector::<D>(x.as_slice());
                self.v_now[a] = vector::<D>(v.as_slice());
                self.v_half[a] = vector::<D>(body.point_half(offset).as_slice());
            }
        }
        for d in 0..3 {
            self.wall_impulse[d] += self.wall_force[d] * kick;
        }
        self.core.took_step(dt);
        self.values_fresh = false;
    }

    /// Stage `staggered`: the leapfrog kicked v to t + dt/2 and drifted the positions but
    /// left ρ and e at t (the force took them); they go to t + dt with the rates of that
    /// velocity at the new positions. (`rho_now`/`e_now` are permuted with the particles
    /// when the neighbour rebuild sorts them.)
    pub(super) fn staggered_density(&mut self, dt: f64) {
        let v_pred = std::mem::replace(&mut self.v_now, self.v_half.clone());
        self.values_fresh = false;
        self.refresh_values();
        self.interactions();
        for a in 0..self.pos.len() {
            let r = self.rates[a];
            let liquid = self.media[self.medium_of[a] as usize].eos == EosKind::Tait;
            self.rho_now[a] += dt * r.drho;
            if !liquid {
                self.e_now[a] += dt * r.de;
            }
            self.rho_half[a] = self.rho_now[a];
            self.e_half[a] = self.e_now[a];
        }
        self.v_now = v_pred;
        if self.variable_h {
            // Stage `neighbours` took each h from ρ at t; the next step's forces are at ρ
            // at t + Δt. A stale h put the constant part of an absolute pressure out of
            // step with the density and drove the particles next to a mirror wall through
            // it (a closed 1-D tube at rest, κ 1.3: penetrated at step 1066).
            self.build_images_and_grid();
        }
        self.values_fresh = false;
    }

    /// Stage `sponge`: the damping zones of absorbing faces as a split-field perfectly
    /// matched layer (Berenger 1994). In a zone normal to axis n, σ damps the velocity's
    /// n component and the part of ρ − ρ0 that the n component of the velocity divergence
    /// made (`rho_split`, accumulated from the step's `drho_axis`), each multiplied by
    /// exp(−σ dt); e loses what that density takes along the adiabat, (p/ρ²) Δρ. Where
    /// zones of two or three axes meet, each damps its own part. sph-gpu's `sponge` kernel
    /// does the same.
    pub(super) fn sponge(&mut self, dt: f64) {
        /// One particle's damping: per axis the factor exp(−σ dt) (1 outside a zone), the
        /// density taken out and the split part kept, and the energy taken out with it.
        struct Damping<const D: usize> {
            factor: [f64; D],
            removed: [f64; D],
            kept: [f64; D],
            energy: f64,
        }
        let this = &*self;
        let damping: Vec<Option<Damping<D>>> = (0..this.n_fluid)
            .into_par_iter()
            .map(|a| {
                let x = &this.pos[a];
                let mut sigma = [0.0; D];
                for z in &this.sponges {
                    let d = z.face.axis();
                    sigma[d] = f64::max(sigma[d], z.sigma(x[d]));
                }
                if sigma.iter().all(|s| *s <= 0.0) {
                    return None;
                }
                let k = this.medium_of[a];
                let gas = this.media[k as usize].eos != EosKind::Tait;
                let rho = this.rho_now[a];
                let p_over_rho2 = if gas {
                    this.eos_pressure(k, rho, this.e_now[a]) / (rho * rho)
                } else {
                    0.0
                };
                let mut out = Damping {
                    factor: [1.0; D],
                    removed: [0.0; D],
                    kept: [0.0; D],
                    energy: 0.0,
                };
                for (d, &s) in sigma.iter().enumerate() {
                    if s > 0.0 {
                        let f = (-s * dt).exp();
                        let part = this.rho_split[a][d] + dt * this.rates[a].drho_axis[d];
                        out.factor[d] = f;
                        out.removed[d] = part * (1.0 - f);
                        out.kept[d] = part - out.removed[d];
                        out.energy += p_over_rho2 * out.removed[d];
                    }
                }
                Some(out)
            })
            .collect();
        for (a, damp) in damping.into_iter().enumerate() {
            let Some(damp) = damp else { continue };
            for d in 0..D {
                if damp.factor[d] < 1.0 {
                    self.rho_split[a][d] = damp.kept[d];
                    self.rho_now[a] -= damp.removed[d];
                    self.rho_half[a] -= damp.removed[d];
                    self.v_now[a][d] *= damp.factor[d];
                    self.v_half[a][d] *= damp.factor[d];
                }
            }
            self.e_now[a] -= damp.energy;
            self.e_half[a] -= damp.energy;
        }
        self.values_fresh = false;
    }
}
