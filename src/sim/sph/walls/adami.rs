//! The generalised wall of Adami, Hu & Adams (2012): layers of wall particles whose
//! pressure is extrapolated from the fluid each step,
//!
//!   p_w = [Σ_f p_f W_wf + (g − a_w)·Σ_f ρ_f r_wf W_wf] / Σ_f W_wf   (their Eq. 27),
//!
//! with the wall's acceleration a_w (a piston's or a body's) and gravity g, the density of
//! the adiabat through that pressure, and a free-slip velocity (the fluid's Shepard mean,
//! its normal part mirrored about the wall's own motion). The particles themselves are the
//! solver's boundary particles (`Role::Boundary { adami: true }`); on the GPU, walls.wgsl.

use crate::scene::{EosKind, Face};
use crate::sim::sph::{NO_BODY, Role, SphSolver, Vector, vector};
use rayon::prelude::*;

impl<const D: usize> SphSolver<D> {
    /// Stage `walls` (Adami, Hu & Adams 2012, Eq. 27): each Adami wall particle takes the
    /// Shepard average of its fluid neighbours' pressure plus the hydrostatic term
    /// (g − a_w)·Σ ρ_f r_wf W_wf, the density of the adiabat through that pressure, and a
    /// free-slip velocity (the fluid's, normal part mirrored about the wall's motion).
    pub(crate) fn adami_walls(&mut self) {
        if !self.has_adami {
            return;
        }
        let kernel = self.kernel;
        let support = kernel.support();
        let (gamma, p0) = (self.gamma, self.p0);
        let n_fluid = self.n_fluid;
        let accel = self.piston_acceleration(self.core.time);
        let (grid, pos, rho, p, roles) = (
            &self.grid,
            &self.all_pos,
            &self.all_rho,
            &self.all_p,
            &self.roles,
        );
        let gravity = self.gravity;
        let vel = &self.all_vel;
        let (body_of, bodies, ghost_src) = (&self.body_of, &self.bodies, &self.ghost_src);
        // Face planes and velocities now, per axis: (min, max) positions and velocities
        // along +axis (a max face moving in has a negative one).
        let faces: Vec<((f64, f64), (f64, f64))> = (0..D)
            .map(|d| {
                let (lo, hi) = (Face::of(d, true), Face::of(d, false));
                (
                    (
                        self.face_position(lo, self.core.time),
                        self.face_position(hi, self.core.time),
                    ),
                    (
                        self.face_velocity(lo, self.core.time),
                        self.face_velocity(hi, self.core.time),
                    ),
                )
            })
            .collect();
        let states: Vec<(usize, f64, Vector<D>)> = (n_fluid..self.pos.len())
            .into_par_iter()
            .filter_map(|w| {
                let Role::Boundary {
                    adami: true,
                    piston,
                } = roles[w]
                else {
                    return None;
                };
                let owner = (body_of[w] != NO_BODY).then(|| &bodies[body_of[w] as usize]);
                let a_w = match owner {
                    Some(b) => vector::<D>(b.accel.as_slice()),
                    None if piston => accel,
                    None => Vector::<D>::zeros(),
                };
                let body = gravity - a_w;
                let (mut num, mut den, mut v) = (0.0, 0.0, Vector::<D>::zeros());
                grid.for_each_neighbor(&pos[w], pos, support, |f, r_wf, dist| {
                    // Fluid particles and their mirror images, not other walls.
                    if f < n_fluid
                        || (f >= roles.len() && (ghost_src[f - roles.len()] as usize) < n_fluid)
                    {
                        let wgt = kernel.value(dist);
                        num += (p[f] + rho[f] * body.dot(&r_wf)) * wgt;
                        v += vel[f] * wgt;
                        den += wgt;
                    }
                });
                if den == 0.0 {
                    return Some((w, p0, vel[w]));
                }
                // Free slip: the fluid's tangential velocity, the normal one mirrored about
                // the wall's own (so the wall adds no spurious divergence to continuity).
                let mut v = v / den;
                if let Some(b) = owner {
                    // Mirrored about the body's surface, moving with the body there.
                    let j = w - b.first;
                    let n = vector::<D>((b.q * b.normals[j]).as_slice());
                    let v_b = vector::<D>(b.point(&b.offsets[j]).1.as_slice());
                    return Some((w, num / den, v + n * (2.0 * n.dot(&(v_b - v)))));
                }
                for (d, &((lo, hi), (v_lo, v_hi))) in faces.iter().enumerate() {
                    if pos[w][d] < lo {
                        v[d] = 2.0 * v_lo - v[d];
                    } else if pos[w][d] > hi {
                        v[d] = 2.0 * v_hi - v[d];
                    }
                }
                Some((w, num / den, v))
            })
            .collect();
        for (w, pw, v) in states {
            // A gas keeps a positive pressure; a liquid may go below ambient (suction).
            // Wall particles hold the scene's medium.
            let pw = match self.media[0].eos {
                EosKind::IdealGas => pw.max(1e-6 * p0),
                EosKind::Tait => pw,
            };
            let rho_w = self.media[0].density_at(pw);
            self.all_p[w] = pw;
            self.all_rho[w] = rho_w;
            self.all_c[w] = self.eos_sound_speed(0, rho_w, pw);
            self.all_vel[w] = v;
            self.rho_now[w] = rho_w;
            self.e_now[w] = match self.media[0].eos {
                EosKind::IdealGas => pw / ((gamma - 1.0) * rho_w),
                EosKind::Tait => 0.0,
            };
        }
    }
}
