//! The thesis' simplified first-principle boundary (4.7.5) and the forms beyond it: the
//! surface integral standard SPH drops, taken over the flat face with the wall's pressure and
//! density the particle's own. With γ_a the part of the kernel inside the fluid and
//! |∇γ_a| = ∫ W dS over the face (tabulated once, `kernel::FaceIntegrals`; over the rest
//! lattice for the lattice forms), and n the face's normal into the fluid, ∇γ_a = |∇γ_a| n
//! (thesis Eq. 98–100):
//!
//! - momentum: dv_a/dt += 2 (p_a − p_ref)/ρ_a ∇γ_a (the factor 2 matches the symmetric
//!   interior sum's truncation);
//! - continuity: dρ_a/dt += ρ_a k (v_wall − v_a)·∇γ_a;
//! - energy: de_a/dt += (p_a/ρ_a) k (v_wall − v_a)·∇γ_a;
//! - summation density: ρ_a = Σ_b m_b W_ab / γ_a.
//!
//! k = 1 in the thesis' form, 2 in the mirrored forms (the wall's normal velocity the
//! particle's mirror image, 2 v_wall − v_a: a resting wall then does no net work). Where
//! faces on two or three axes meet, each face's half-space counts the region beyond the
//! others too: the edge and corner tables (`kernel::EdgeIntegrals`) take it out.

use super::FaceWall;
use crate::sim::sph::kernel::{EdgeIntegrals, FaceIntegrals};
use crate::sim::sph::{Rates, Vector};

/// The kernel's wall integrals a solver holds for its first-principle faces.
#[derive(Clone, Copy)]
pub(crate) struct WallTables<'a> {
    pub face: &'a FaceIntegrals,
    pub lattice: &'a FaceIntegrals,
    pub edge: &'a EdgeIntegrals,
    pub lattice_edge: &'a EdgeIntegrals,
}

/// The first-principle faces within one support of a point: up to six (index into the
/// faces, distance, the normal component of ∇γ's magnitude), and the fluid's part γ of the
/// kernel there. Where faces on two or three axes are in reach, each face's half-space
/// counts the region beyond the others too: the edge and corner tables take it out
/// (inclusion–exclusion, `EdgeIntegrals`); an edge of two lattice faces takes the lattice's.
pub(crate) struct FirstPrincipleNear {
    pub near: [(usize, f64, f64); 6],
    pub count: usize,
    pub gamma: f64,
}

impl FirstPrincipleNear {
    pub fn at(x: &[f64], faces: &[FaceWall], support: f64, t: WallTables) -> FirstPrincipleNear {
        let mut out = FirstPrincipleNear {
            near: [(0, 0.0, 0.0); 6],
            count: 0,
            gamma: 1.0,
        };
        let mut lattice = [false; 6];
        for (k, f) in faces.iter().enumerate() {
            let Some(fp) = f.model.first_principle() else {
                continue;
            };
            let dist = f.inward * (x[f.axis] - f.plane);
            // Beyond one support the face takes nothing (the lattice's table, summed over
            // layers off the particle's site, is not exactly 1 there).
            let table = if fp.lattice { t.lattice } else { t.face };
            if dist < support && out.count < 6 {
                out.gamma -= 1.0 - table.completeness(dist);
                out.near[out.count] = (k, dist, table.plane(dist));
                lattice[out.count] = fp.lattice;
                out.count += 1;
            }
        }
        if out.count < 2 || t.edge.is_empty() {
            return out;
        }
        let n = out.count;
        let axis = |i: usize| faces[out.near[i].0].axis;
        let dist: [f64; 6] = std::array::from_fn(|i| out.near[i].1);
        let mut grad: [f64; 6] = std::array::from_fn(|i| out.near[i].2);
        for i in 0..n {
            for j in i + 1..n {
                if axis(i) == axis(j) {
                    continue;
                }
                let e = if lattice[i] && lattice[j] {
                    t.lattice_edge
                } else {
                    t.edge
                };
                grad[i] -= e.edge(dist[i], dist[j]);
                grad[j] -= e.edge(dist[j], dist[i]);
                out.gamma += e.edge_completeness(dist[i], dist[j]);
                for k in j + 1..n {
                    if axis(k) == axis(i) || axis(k) == axis(j) {
                        continue;
                    }
                    let e = if lattice[i] && lattice[j] && lattice[k] {
                        t.lattice_edge
                    } else {
                        t.edge
                    };
                    grad[i] += e.corner(dist[i], dist[j], dist[k]);
                    grad[j] += e.corner(dist[j], dist[i], dist[k]);
                    grad[k] += e.corner(dist[k], dist[i], dist[j]);
                    out.gamma -= e.corner_completeness(dist[i], dist[j], dist[k]);
                }
            }
        }
        for (i, g) in grad.iter().enumerate().take(n) {
            out.near[i].2 = *g;
        }
        out
    }
}

/// Adds the first-principle faces near fluid particle a (`near`) to its rates: velocity
/// `va`, pressure `pa`, density `rhoa`; `p_ref` is what the momentum equation subtracts
/// from the pressure (p0 in gauge form, 0 absolute).
pub(in crate::sim::sph) fn add_rates<const D: usize>(
    r: &mut Rates<D>,
    near: &FirstPrincipleNear,
    faces: &[FaceWall],
    va: &Vector<D>,
    pa: f64,
    rhoa: f64,
    p_ref: f64,
) {
    for &(k, _, grad) in &near.near[..near.count] {
        let f = &faces[k];
        let (d, g) = (f.axis, grad * f.inward);
        let factor = f
            .model
            .first_principle()
            .map_or(1.0, |m| m.velocity_factor());
        // A locally reacting face recedes under the particle's overpressure (u·n = p′/Z).
        let v_wall = f.velocity - f.inward * f.admittance * (pa - f.ambient);
        let closing = factor * (v_wall - va[d]);
        r.acc[d] += 2.0 * (pa - p_ref) / rhoa * g;
        r.drho += rhoa * closing * g;
        // The wall's divergence is along its normal (a damping zone's split density).
        r.drho_axis[d] += rhoa * closing * g;
        r.de += pa / rhoa * closing * g;
    }
}
