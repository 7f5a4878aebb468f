//! sph-cpu's rate stages: `density` (summation, Eq. 63), the density gradients of δ-SPH in
//! Antuono's form, `interactions` (the pair equations of `equations` summed over each
//! particle's neighbours, with the wall models' terms) and the bodies' forces.

use super::*;

impl<const D: usize> SphSolver<D> {
    /// Stage `density` (summation, Eq. 63) for fluid particles; images follow their sources.
    pub(super) fn summation_density(&mut self) {
        let faces = self.face_walls_now();
        let summed: Vec<f64> = (0..self.n_fluid)
            .into_par_iter()
            .map(|a| self.summed_density(a, &faces))
            .collect();
        self.rho_now[..self.n_fluid].copy_from_slice(&summed);
        self.values_fresh = false;
    }

    /// Fluid particle a's summation density (Eq. 63) over the current neighbours: itself,
    /// fluid, boundary particles and images; near a first-principle face divided by the
    /// fluid's part γ of the kernel.
    pub(super) fn summed_density(&self, a: usize, faces: &[FaceWall]) -> f64 {
        let kernel = self.kernel;
        let (grid, all_mass, all_pos) = (&self.grid, &self.all_mass, &self.all_pos);
        let mut sum;
        if self.variable_h {
            // Pairs at the mean h̄_ab (Eq. 92).
            let (all_h, ha) = (&self.all_h, self.all_h[a]);
            sum = self.mass[a] * kernel.value_at(0.0, ha);
            let reach = kernel.support_at(0.5 * (ha + self.h_max));
            grid.for_each_neighbor(&all_pos[a], all_pos, reach, |b, _, r| {
                sum += all_mass[b] * kernel.value_at(r, 0.5 * (ha + all_h[b]))
            });
        } else {
            sum = self.mass[a] * kernel.value(0.0);
            grid.for_each_neighbor(&all_pos[a], all_pos, kernel.support(), |b, _, r| {
                sum += all_mass[b] * kernel.value(r)
            });
        }
        // Near a first-principle face the sum covers only the fluid's part γ of the
        // kernel: divide it out (each face's missing part subtracted, edges and corners
        // added back).
        let gamma = FirstPrincipleNear::at(
            all_pos[a].as_slice(),
            faces,
            kernel.support(),
            self.tables(),
        )
        .gamma;
        sum / gamma.max(0.25)
    }

    /// Stage `density gradients` (δ-SPH in Antuono's form): each fluid particle's
    /// renormalised gradient ⟨∇ρ⟩_a = L_a Σ_b V_b (ρ_b − ρ_a) ∇_a W_ab with
    /// L_a = (Σ_b V_b ∇_a W_ab ⊗ (r_b − r_a))⁻¹ (Antuono et al. 2010), over the fluid and
    /// its images; an image takes its source's, mirrored; wall particles have none.
    pub(super) fn density_gradients(&mut self) {
        let kernel = self.kernel;
        let support = kernel.support();
        let (n_fluid, n_real) = (self.n_fluid, self.pos.len());
        let (grid, pos, rho, mass, ghost_src) = (
            &self.grid,
            &self.all_pos,
            &self.all_rho,
            &self.all_mass,
            &self.ghost_src,
        );
        let fluid_like = |b: usize| fluid_or_image(b, n_fluid, n_real, ghost_src);
        let mut out: Vec<Vector<D>> = (0..n_fluid)
            .into_par_iter()
            .map(|a| {
                let mut m = nalgebra::SMatrix::<f64, D, D>::zeros();
                let mut s = Vector::<D>::zeros();
                grid.for_each_neighbor(&pos[a], pos, support, |b, rab, dist| {
                    if !fluid_like(b) {
                        return;
                    }
                    let vb = mass[b] / rho[b];
                    let grad = rab * (kernel.derivative(dist) / dist);
                    m -= grad * rab.transpose() * vb;
                    s += grad * ((rho[b] - rho[a]) * vb);
                });
                m.try_inverse().map_or(Vector::<D>::zeros(), |l| l * s)
            })
            .collect();
        out.resize(n_real, Vector::<D>::zeros());
        for g in 0..ghost_src.len() {
            let mut v = out[ghost_src[g] as usize];
            for (k, m) in self.mirrors.iter().enumerate() {
                if self.ghost_faces[g] & (1 << k) != 0 {
                    let d = m.face.axis();
                    v[d] = -v[d];
                }
            }
            out.push(v);
        }
        self.all_grad_rho = out;
    }

    /// Stage `interactions`: rates of every real particle, gathered over its neighbours.
    pub(super) fn interactions(&mut self) {
        if matches!(
            self.stabilisation,
            Stabilisation::DeltaSph {
                form: DeltaForm::Antuono,
                ..
            }
        ) {
            self.density_gradients();
        }
        let kernel = self.kernel;
        let support = kernel.support();
        let h = kernel.smoothing_length;
        let eta2 = 0.01 * h * h;
        let (alpha, beta, xsph) = (self.alpha, self.beta, self.xsph);
        let mass = &self.all_mass;
        let p_ref = if self.pressure_mode.is_absolute() {
            0.0
        } else {
            self.p0
        };
        let gravity = self.gravity;
        let n_fluid = self.n_fluid;
        let (grid, pos, vel, rho, p, c) = (
            &self.grid,
            &self.all_pos,
            &self.all_vel,
            &self.all_rho,
            &self.all_p,
            &self.all_c,
        );
        let roles = &self.roles;
        let body_of = &self.body_of;
        let ghost_src = &self.ghost_src;
        let n_real = roles.len();
        let faces = self.face_walls_now();
        // The rates are written while the tables and the state are read: out of `self`.
        let mut rates = std::mem::take(&mut self.rates);
        let tables = self.tables();
        let interface_form = self.media.len() > 1;
        let (variable_h, all_h, h_max) = (self.variable_h, &self.all_h, self.h_max);
        let (lj_r0, lj_d) = (0.5 * self.spacing, self.core.c0 * self.core.c0);
        // Monaghan's strength and range.
        let (mk_a, mk_range) = (0.01 * self.core.c0 * self.core.c0 / h, 2.0 * h);
        // δ-SPH's 2 δ h c0 (PHYSICS.md §6), with Antuono's gradients or without.
        let (delta_coef, antuono) = match self.stabilisation {
            Stabilisation::DeltaSph { delta, form } => {
                (2.0 * delta * h * self.core.c0, form == DeltaForm::Antuono)
            }
            _ => (0.0, false),
        };
        let riemann = match self.stabilisation {
            Stabilisation::Riemann { eta, limit_density } => Some((eta, limit_density)),
            _ => None,
        };
        let grad_rho = &self.all_grad_rho;
        // Damping zones split the density rate by axis (stage `sponge`).
        let split = !self.sponges.is_empty();
        // The fluid and its images: what density diffusion couples (a wall has no flux).
        let fluid_like = |b: usize| fluid_or_image(b, n_fluid, n_real, ghost_src);
        let one = |a: usize| -> Rates<D> {
            let mut r = Rates::<D>::default();
            // Adami wall particles take their state from the fluid each step: no rates (a
            // body's still sum the fluid's force on them).
            if matches!(roles[a], Role::Boundary { adami: true, .. }) && body_of[a] == NO_BODY {
                return r;
            }
            let (xa, va, rhoa, pa, ca) = (pos[a], vel[a], rho[a], p[a], c[a]);
            let pa_m = (pa - p_ref) / (rhoa * rhoa);
            let pa_e = pa / (rhoa * rhoa);
            let boundary = a >= n_fluid;
            if boundary && !grid.marked_near(&xa) {
                return r;
            }
            let reach = if variable_h {
                kernel.support_at(0.5 * (all_h[a] + h_max))
            } else {
                support
            };
            grid.for_each_neighbor(&xa, pos, reach, |b, rab, dist| {
                // A wall particle feels only the fluid (and its images): wall–wall pairs are
                // at rest relative to each other, or slide along a piston, which is no flow;
                // a body's particle and a body's image are a wall pair too.
                if boundary
                    && b >= n_fluid
                    && (b < n_real || ghost_src[b - n_real] as usize >= n_fluid)
                {
                    return;
                }
                // The pair's smoothing length: fixed, or the mean h̄_ab (Eq. 92).
                let hab = if variable_h {
                    let hab = 0.5 * (all_h[a] + all_h[b]);
                    if dist >= kernel.support_at(hab) {
                        return;
                    }
                    hab
                } else {
                    h
                };
                r.neighbours += 1;
                let vab = va - vel[b];
                let rhob = rho[b];
                let dw = if variable_h {
                    kernel.derivative_at(dist, hab)
                } else {
                    kernel.derivative(dist)
                };
                let grad = rab * (dw / dist);
                let vdotr = vab.dot(&rab);
                // Monaghan viscosity (Eq. 70), only for approaching pairs.
                let mut pi = 0.0;
                if vdotr < 0.0 && (alpha > 0.0 || beta > 0.0) {
                    let (hv, eta2) = if variable_h {
                        (hab, 0.01 * hab * hab)
                    } else {
                        (h, eta2)
                    };
                    let mu = hv * vdotr / (dist * dist + eta2);
                    r.max_mu = r.max_mu.max(-mu);
                    let cbar = 0.5 * (ca + c[b]);
                    let rhobar = 0.5 * (rhoa + rhob);
                    pi = (-alpha * cbar * mu + beta * mu * mu) / rhobar;
                }
                let mb = mass[b];
                if interface_form {
                    // Volume-weighted (Colagrossi & Landrini 2003): the neighbour enters by
                    // its volume V_b = m_b/ρ_b, not its mass, so a heavy medium's particles
                    // do not set a light one's density rate across an interface.
                    let vb = mb / rhob;
                    let div = vb * vab.dot(&grad);
                    r.acc -= grad * (vb / rhoa * (pa - p_ref + p[b] - p_ref) + mb * pi);
                    r.drho += rhoa * div;
                    if split {
                        r.drho_axis += vab.component_mul(&grad) * (rhoa * vb);
                    }
                    r.de += pa / rhoa * div + 0.5 * mb * pi * vab.dot(&grad);
                } else if let Some((eta, limit_density)) = riemann {
                    // Zhang, Hu & Adams 2017 along e_ab (a towards b): left state a, right b.
                    let e = rab * (-1.0 / dist);
                    let (ul, ur) = (va.dot(&e), vel[b].dot(&e));
                    let (cbar, rhobar) = (0.5 * (ca + c[b]), 0.5 * (rhoa + rhob));
                    let z = rhobar * cbar;
                    let limiter = (eta * (ul - ur).max(0.0) / cbar).min(1.0);
                    let p_diss = 0.5 * limiter * z * (ul - ur);
                    let u_diss =
                        (pa - p[b]) / (2.0 * z) * if limit_density { limiter } else { 1.0 };
                    // v_a − v*_ab: v* = v̄ + (U* − Ū) e_ab.
                    let rel_grad = (vab * 0.5 - e * u_diss).dot(&grad);
                    let k = 2.0 * mb / (rhoa * rhob);
                    let p_star_m = 0.5 * (pa + p[b]) - p_ref + p_diss;
                    let p_star_e = 0.5 * (pa + p[b]) + p_diss;
                    r.acc -= grad * (k * p_star_m + mb * pi);
                    r.drho += 2.0 * rhoa * (mb / rhob) * rel_grad;
                    if split {
                        r.drho_axis += (vab * 0.5 - e * u_diss).component_mul(&grad)
                            * (2.0 * rhoa * (mb / rhob));
                    }
                    // Energy with the same pair work as momentum: conservative.
                    r.de += k * p_star_e * rel_grad + 0.5 * mb * pi * vab.dot(&grad);
                } else {
                    let inv_rhob2 = 1.0 / (rhob * rhob);
                    let (pb_m, pb_e) = ((p[b] - p_ref) * inv_rhob2, p[b] * inv_rhob2);
                    r.acc += equations::momentum(&grad, mb, pa_m, pb_m, pi);
                    r.drho += equations::continuity(&grad, mb, &vab);
                    if split {
                        r.drho_axis += vab.component_mul(&grad) * mb;
                    }
                    r.de += equations::energy(&grad, mb, pa_e, pb_e, pi, &vab);
                }
                if delta_coef > 0.0 && !boundary && fluid_like(b) {
                    // δ-SPH (Molteni & Colagrossi 2009; Antuono et al. 2010): a discrete
                    // Laplacian of ρ, and e along the adiabat, de = (p/ρ²) dρ.
                    let mut diff = rhoa - rhob;
                    if antuono {
                        diff -= 0.5 * (grad_rho[a] + grad_rho[b]).dot(&rab);
                    }
                    let dd =
                        delta_coef * diff * rab.dot(&grad) / (dist * dist + eta2) * (mb / rhob);
                    r.drho += dd;
                    if split {
                        let k = delta_coef * diff / (dist * dist + eta2) * (mb / rhob);
                        r.drho_axis += rab.component_mul(&grad) * k;
                    }
                    r.de += pa_e * dd;
                }
                if xsph > 0.0 {
                    let w = if variable_h {
                        kernel.value_at(dist, hab)
                    } else {
                        kernel.value(dist)
                    };
                    r.xsph -= vab * (xsph * mb / (0.5 * (rhoa + rhob)) * w);
                }
            });
            if a < n_fluid {
                r.acc += gravity;
                let fp = FirstPrincipleNear::at(xa.as_slice(), &faces, support, tables);
                first_principle::add_rates(&mut r, &fp, &faces, &va, pa, rhoa, p_ref);
                for f in &faces {
                    let d = f.axis;
                    // Distance to the face, positive inside the domain.
                    let dist = f.inward * (xa[d] - f.plane);
                    match f.model {
                        WallModel::LennardJones if dist < lj_r0 => {
                            r.acc[d] += f.inward * lennard_jones::acceleration(dist, lj_r0, lj_d);
                        }
                        WallModel::Monaghan if dist < mk_range => {
                            r.acc[d] += f.inward * monaghan::acceleration(dist, mk_a, mk_range);
                        }
                        _ => {}
                    }
                }
            } else {
                // Boundary particles move as prescribed (or with their body); `acc` keeps the
                // fluid's pair sum on them, the reaction of its force on the fluid, for the
                // bodies' forces and the walls' impulse.
                r.xsph = Vector::<D>::zeros();
                debug_assert!(matches!(roles[a], Role::Boundary { .. }));
            }
            r
        };
        // Particles in cell order: consecutive ones search the same cells, whose members
        // then stay in cache (the rates, and their sums' order, are those of index order).
        let real: Vec<u32> = grid
            .order()
            .iter()
            .copied()
            .filter(|&j| (j as usize) < n_real)
            .collect();
        debug_assert_eq!(real.len(), rates.len());
        let computed: Vec<Rates<D>> = real.par_iter().map(|&a| one(a as usize)).collect();
        for (&a, r) in real.iter().zip(computed) {
            rates[a as usize] = r;
        }
        self.rates = rates;
    }

    /// The fluid's force and torque on each body (its particles' reactions), and on the
    /// domain's boundary particles.
    pub(super) fn body_forces(&mut self) {
        let (pos, rates, mass) = (&self.pos, &self.rates, &self.mass);
        for body in &mut self.bodies {
            // Lennard-Jones reactions were summed by `lennard_jones_bodies`.
            if body.model != WallModel::LennardJones {
                body.force = V3::zeros();
                body.torque = V3::zeros();
            }
            for j in 0..body.offsets.len() {
                let a = body.first + j;
                let f = v3_of(&rates[a].acc) * mass[a];
                body.force += f;
                body.torque += (v3_of(&pos[a]) - body.x).cross(&f);
            }
        }
        let mut wall = V3::zeros();
        for a in self.n_fluid..self.pos.len() {
            if self.body_of[a] == NO_BODY {
                wall += v3_of(&rates[a].acc) * mass[a];
            }
        }
        self.wall_force = [wall.x, wall.y, wall.z];
    }

    /// Lennard-Jones bodies (thesis 4.7.2 with Eq. 113): a fluid particle nearer than r0 =
    /// s/2 to the surface, measured along the normal of its nearest surface sample, is
    /// pushed out by a = D [(r0/d)^12 − (r0/d)^4] / d (D = c0², as the faces); the body
    /// takes −m a at the force point r − d n.
    pub(super) fn lennard_jones_bodies(&mut self) {
        for body in &mut self.bodies {
            if body.model == WallModel::LennardJones {
                body.force = V3::zeros();
                body.torque = V3::zeros();
            }
        }
        if self.lj_points.is_empty() {
            return;
        }
        let (r0, strength) = (0.5 * self.spacing, self.core.c0 * self.core.c0);
        let reach = 1.5 * self.spacing;
        let (grid, points, src, bodies) =
            (&self.lj_grid, &self.lj_points, &self.lj_src, &self.bodies);
        let (pos, mass) = (&self.pos, &self.mass);
        let n_fluid = self.n_fluid;
        let reactions: Vec<(usize, V3, V3)> = self.rates[..n_fluid]
            .par_iter_mut()
            .enumerate()
            .filter_map(|(a, r)| {
                let mut nearest: Option<(f64, usize)> = None;
                grid.for_each_neighbor(&pos[a], points, reach, |k, _, dist| {
                    if nearest.is_none_or(|(d, _)| dist < d) {
                        nearest = Some((dist, k));
                    }
                });
                let (_, k) = nearest?;
                let (b, j) = src[k];
                let body = &bodies[b as usize];
                let normal = body.q * body.surface[j as usize].1;
                let x = v3_of(&pos[a]);
                let d = normal.dot(&(x - v3_of(&points[k])));
                if d >= r0 {
                    return None;
                }
                let acc = normal * lennard_jones::acceleration(d, r0, strength);
                r.acc += vector::<D>(acc.as_slice());
                Some((b as usize, -acc * mass[a], x - normal * d))
            })
            .collect();
        for (b, f, at) in reactions {
            let body = &mut self.bodies[b];
            body.force += f;
            body.torque += (at - body.x).cross(&f);
        }
    }
}
