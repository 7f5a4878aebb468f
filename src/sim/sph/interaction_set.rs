//! sph-cpu's interaction set: stage `neighbours` (the fluid re-sorted into cell order, the
//! mirror images, the cell grid, the Lennard-Jones bodies' surface points) and stage
//! `walls` (the set's values brought up to date with the state).

use super::*;

impl<const D: usize> SphSolver<D> {
    /// Stage `neighbours`: every `REORDER_INTERVAL` steps the fluid particles are put in
    /// cell order (neighbours then sit close in memory), then the mirror images of fluid
    /// near mirror faces and the cell grid over real and image particles are built.
    pub(super) fn neighbours(&mut self) {
        if self.core.steps.is_multiple_of(REORDER_INTERVAL) {
            self.build_images_and_grid();
            self.reorder_fluid_by_cell();
        }
        self.build_images_and_grid();
        self.place_lennard_jones_points();
    }

    /// Permutes every per-particle array of the fluid so that particles follow the grid's
    /// cell order (boundary particles keep their places after the fluid).
    pub(super) fn reorder_fluid_by_cell(&mut self) {
        let n_fluid = self.n_fluid;
        let perm: Vec<usize> = self
            .grid
            .order()
            .iter()
            .map(|&i| i as usize)
            .filter(|&i| i < n_fluid)
            .collect();
        debug_assert_eq!(perm.len(), n_fluid);
        fn apply<T: Copy>(v: &mut [T], perm: &[usize]) {
            let moved: Vec<T> = perm.iter().map(|&i| v[i]).collect();
            v[..perm.len()].copy_from_slice(&moved);
        }
        apply(&mut self.pos, &perm);
        apply(&mut self.rest, &perm);
        apply(&mut self.v_half, &perm);
        apply(&mut self.rho_half, &perm);
        apply(&mut self.e_half, &perm);
        apply(&mut self.v_now, &perm);
        apply(&mut self.rho_now, &perm);
        apply(&mut self.e_now, &perm);
        apply(&mut self.mass, &perm);
        apply(&mut self.medium_of, &perm);
        apply(&mut self.rates, &perm);
        if !self.rho_split.is_empty() {
            apply(&mut self.rho_split, &perm);
        }
    }

    pub(super) fn build_images_and_grid(&mut self) {
        self.values_fresh = false;
        let n = self.pos.len();
        if self.variable_h {
            self.all_h.clear();
            self.all_h.extend((0..n).map(|a| {
                self.kernel
                    .variable_h(self.kappa, self.mass[a], self.rho_now[a])
            }));
            self.h_max = self.all_h.iter().copied().fold(0.0, f64::max);
        }
        // The largest support any pair can have.
        let support = self.support_max();
        self.all_pos.clear();
        self.all_pos.extend_from_slice(&self.pos);
        self.ghost_src.clear();
        self.ghost_faces.clear();
        let planes: Vec<f64> = self
            .mirrors
            .iter()
            .map(|m| self.face_position(m.face, self.core.time))
            .collect();
        // Fluid and body particles have images (a body's, so that the fluid near a mirror
        // wall meets the body's image where the body's particle meets the fluid's).
        let body_particles = self
            .bodies
            .iter()
            .flat_map(|b| b.first..b.first + b.offsets.len());
        for a in (0..self.n_fluid).chain(body_particles) {
            let x = self.pos[a];
            let mut near: u8 = 0;
            for (k, m) in self.mirrors.iter().enumerate() {
                if (x[m.face.axis()] - planes[k]).abs() < support {
                    near |= 1 << k;
                }
            }
            if near == 0 {
                continue;
            }
            // Every non-empty subset of the near faces: singles always, combinations only
            // of corner faces on distinct axes.
            let mut subset = near;
            while subset != 0 {
                let faces: Vec<usize> = (0..self.mirrors.len())
                    .filter(|k| subset & (1 << k) != 0)
                    .collect();
                let ok = faces.len() == 1
                    || (faces.iter().all(|&k| self.mirrors[k].corner)
                        && distinct_axes(faces.iter().map(|&k| self.mirrors[k].face.axis())));
                if ok {
                    let mut y = x;
                    for &k in &faces {
                        let d = self.mirrors[k].face.axis();
                        y[d] = 2.0 * planes[k] - y[d];
                    }
                    self.all_pos.push(y);
                    self.ghost_src.push(a as u32);
                    self.ghost_faces.push(subset);
                }
                subset = (subset - 1) & near;
            }
        }
        debug_assert_eq!(self.all_pos.len(), n + self.ghost_src.len());
        self.all_mass.clear();
        self.all_mass.extend_from_slice(&self.mass);
        self.all_mass
            .extend(self.ghost_src.iter().map(|&src| self.mass[src as usize]));
        if self.variable_h {
            let images: Vec<f64> = self
                .ghost_src
                .iter()
                .map(|&src| self.all_h[src as usize])
                .collect();
            self.all_h.extend(images);
        }
        let cell = support / neighbors::CELLS_PER_RADIUS as f64;
        self.grid
            .build(&self.all_pos, cell, self.grid_lo, self.grid_hi);
        // Cells with fluid (or its images): wall particles elsewhere have nothing to feel.
        let (n_fluid, n_real) = (self.n_fluid, self.pos.len());
        self.grid.mark(|i| i < n_fluid || i >= n_real);
    }

    /// World positions of the Lennard-Jones bodies' surface samples and their grid.
    pub(super) fn place_lennard_jones_points(&mut self) {
        self.lj_points.clear();
        self.lj_src.clear();
        for (b, body) in self.bodies.iter().enumerate() {
            for (j, (offset, _)) in body.surface.iter().enumerate() {
                self.lj_points
                    .push(vector::<D>(body.point(offset).0.as_slice()));
                self.lj_src.push((b as u32, j as u32));
            }
        }
        if !self.lj_points.is_empty() {
            let cell = self.kernel.support() / neighbors::CELLS_PER_RADIUS as f64;
            self.lj_grid
                .build(&self.lj_points, cell, self.grid_lo, self.grid_hi);
        }
    }

    /// Brings the interaction set's values (v, ρ, p, c of particles and images, Adami wall
    /// states) up to date with the `now` arrays, unless nothing changed since the last time:
    /// the runner samples after every step, and the next step starts from the same state.
    pub(super) fn refresh_values(&mut self) {
        if !self.values_fresh {
            self.fill_values();
            self.adami_walls();
            self.values_fresh = true;
        }
    }

    /// Stage `walls` (values): copies v, ρ, p, c of real particles and their images from the
    /// `now` arrays; boundary particles move as prescribed.
    pub(super) fn fill_values(&mut self) {
        let n = self.pos.len();
        let total = self.all_pos.len();
        self.all_vel.resize(total, Vector::<D>::zeros());
        self.all_rho.resize(total, 0.0);
        self.all_p.resize(total, 0.0);
        self.all_c.resize(total, 0.0);
        for a in 0..n {
            let k = self.medium_of[a];
            let p = self.eos_pressure(k, self.rho_now[a], self.e_now[a]);
            self.all_vel[a] = self.v_now[a];
            self.all_rho[a] = self.rho_now[a];
            self.all_p[a] = p;
            self.all_c[a] = self.eos_sound_speed(k, self.rho_now[a], p);
        }
        for g in 0..self.ghost_src.len() {
            let src = self.ghost_src[g] as usize;
            let mut v = self.v_now[src];
            for (k, m) in self.mirrors.iter().enumerate() {
                if self.ghost_faces[g] & (1 << k) == 0 {
                    continue;
                }
                let d = m.face.axis();
                let vw = self.face_velocity(m.face, self.core.time);
                if m.no_slip {
                    let mut wall = Vector::<D>::zeros();
                    wall[d] = vw;
                    v = 2.0 * wall - v;
                } else {
                    v[d] = 2.0 * vw - v[d];
                }
            }
            self.all_vel[n + g] = v;
            self.all_rho[n + g] = self.all_rho[src];
            self.all_p[n + g] = self.all_p[src];
            self.all_c[n + g] = self.all_c[src];
        }
    }
}
