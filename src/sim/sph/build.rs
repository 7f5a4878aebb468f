//! sph-cpu's set-up: a validated scene turned into particles (fluid on its lattice, the
//! walls' boundary particles, bodies, media, the excitations' initial state), and the
//! `Setup` sph-gpu uploads from them.

use super::*;

impl<const D: usize> SphSolver<D> {
    /// Builds the solver for a validated SPH scene, in its initial state.
    pub fn new(scene: &Scene) -> SphSolver<D> {
        let started = std::time::Instant::now();
        let spec = scene
            .file
            .sph
            .as_ref()
            .expect("a validated SPH scene has [sph]");
        let params = scene
            .sph
            .as_ref()
            .expect("a validated SPH scene has SPH parameters");
        let m = scene.medium;
        let s = spec.spacing;
        let kernel = Kernel::new(spec.kernel, params.smoothing_length, D);
        let lo: [f64; D] = std::array::from_fn(|d| spec.domain.min.coords()[d]);
        let hi: [f64; D] = std::array::from_fn(|d| spec.domain.max.coords()[d]);
        // The scene's medium first, then those of `sph.media`.
        let media: Vec<Medium> = std::iter::once(m)
            .chain(params.media.iter().copied())
            .collect();
        // Specific internal energy; a Tait liquid carries none (its e is not evolved).
        let energy_of = |k: usize, p: f64, rho: f64| {
            let m = &media[k];
            match m.eos {
                EosKind::IdealGas => p / ((m.gamma - 1.0) * rho),
                EosKind::Tait => 0.0,
            }
        };
        let e0_of: Vec<f64> = (0..media.len())
            .map(|k| energy_of(k, media[k].pressure, media[k].density))
            .collect();
        let piston = spec
            .piston
            .as_ref()
            .map(|p| (p.face, Motion::new(&p.motion)));
        let mirrors = Face::ALL
            .iter()
            .filter(|f| f.axis() < D)
            .filter_map(|&face| match spec.walls.model(face) {
                WallModel::Dynamic
                | WallModel::Adami
                | WallModel::LennardJones
                | WallModel::Monaghan
                | WallModel::FirstPrinciple
                | WallModel::FirstPrincipleLattice
                | WallModel::FirstPrincipleMirrored
                | WallModel::FirstPrincipleLatticeMirrored => None,
                WallModel::Mirror => Some(MirrorFace {
                    face,
                    no_slip: false,
                    corner: false,
                }),
                WallModel::MirrorNoSlip => Some(MirrorFace {
                    face,
                    no_slip: true,
                    corner: false,
                }),
                WallModel::MirrorCorner => Some(MirrorFace {
                    face,
                    no_slip: false,
                    corner: true,
                }),
            })
            .collect();

        // Bodies: their shapes and bounding boxes (grown by a spacing).
        let shapes: Vec<crate::geometry::Shape> = spec
            .bodies
            .iter()
            .map(|b| b.shape.shape().expect("a validated shape"))
            .collect();
        let boxes: Vec<(V3, V3)> = shapes
            .iter()
            .map(|sh| {
                let (lo, hi) = sh.bounds(D);
                (lo - V3::repeat(s), hi + V3::repeat(s))
            })
            .collect();
        let mut body_parts: Vec<Vec<(Vector<D>, V3)>> = vec![Vec::new(); shapes.len()];
        let spheres: Vec<(Vector<D>, f64)> = spec
            .fill_spheres
            .iter()
            .map(|sp| (vector::<D>(&sp.center.coords()), sp.radius))
            .collect();
        let fill_everywhere = spec.fill.is_empty() && spheres.is_empty();

        // Lattice: fluid at lo + (i + ½) s, boundary shell continuing it outwards.
        let layers = params.boundary_layers as i64;
        let cells: [i64; D] = std::array::from_fn(|d| params.cells[d] as i64);
        let mut fluid = Vec::new();
        let mut boundary = Vec::new();
        let mut idx = [-layers; D];
        loop {
            let x = Vector::<D>::from_fn(|d, _| lo[d] + (idx[d] as f64 + 0.5) * s);
            let outside: Vec<Face> = (0..D)
                .filter_map(|d| {
                    if idx[d] < 0 {
                        Some(Face::of(d, true))
                    } else if idx[d] >= cells[d] {
                        Some(Face::of(d, false))
                    } else {
                        None
                    }
                })
                .collect();
            if outside.is_empty() {
                let inside = |b: &crate::scene::BoxSpec| {
                    let (lo_b, hi_b) = (b.min.coords(), b.max.coords());
                    (0..D).all(|d| x[d] >= lo_b[d] && x[d] <= hi_b[d])
                };
                if let Some(o) = spec.obstacles.iter().find(|o| {
                    inside(&crate::scene::BoxSpec {
                        min: o.min.clone(),
                        max: o.max.clone(),
                    })
                }) {
                    // A shell as deep as the kernel reaches in from the fluid outside; the
                    // core stays empty.
                    let (lo_o, hi_o) = (o.min.coords(), o.max.coords());
                    let depth = (0..D)
                        .map(|d| (x[d] - lo_o[d]).min(hi_o[d] - x[d]))
                        .fold(f64::INFINITY, f64::min);
                    if depth < params.support.max(layers as f64 * s) {
                        let adami = o.model == WallModel::Adami;
                        boundary.push((
                            x,
                            Role::Boundary {
                                piston: false,
                                adami,
                            },
                        ));
                    }
                } else if let Some((k, sd, n)) = (0..shapes.len()).find_map(|k| {
                    let x3 = v3_of(&x);
                    let (lo, hi) = boxes[k];
                    if (0..D).any(|d| x3[d] < lo[d] || x3[d] > hi[d]) {
                        return None;
                    }
                    let (sd, n) = shapes[k].signed_distance(&x3, D);
                    // A Lennard-Jones body keeps the fluid half a spacing off its surface
                    // (where its repulsion vanishes, less round-off); the others take the
                    // lattice inside.
                    let keep_off = if spec.bodies[k].model == WallModel::LennardJones {
                        (0.5 - 1e-6) * s
                    } else {
                        0.0
                    };
                    (sd < keep_off).then_some((k, sd, n))
                }) {
                    if spec.bodies[k].model != WallModel::LennardJones && sd >= -(layers as f64) * s
                    {
                        body_parts[k].push((x, n));
                    }
                } else if fill_everywhere
                    || spec.fill.iter().any(inside)
                    || spheres.iter().any(|(c, r)| (x - c).norm() <= *r)
                {
                    fluid.push(x);
                }
            } else {
                let models: Vec<WallModel> = outside.iter().map(|&f| spec.walls.model(f)).collect();
                let adami = models.contains(&WallModel::Adami);
                if adami || models.contains(&WallModel::Dynamic) {
                    let on_piston = outside.len() == 1
                        && piston.as_ref().is_some_and(|(pf, _)| *pf == outside[0]);
                    boundary.push((
                        x,
                        Role::Boundary {
                            piston: on_piston,
                            adami,
                        },
                    ));
                }
            }
            // Next lattice point.
            let mut d = 0;
            loop {
                if d == D {
                    break;
                }
                idx[d] += 1;
                if idx[d] < cells[d] + layers {
                    break;
                }
                idx[d] = -layers;
                d += 1;
            }
            if d == D {
                break;
            }
        }
        let n_fluid = fluid.len();
        let mut roles = vec![Role::Fluid; n_fluid];
        roles.extend(boundary.iter().map(|&(_, role)| role));
        let mut pos = fluid;
        pos.extend(boundary.iter().map(|(x, _)| *x));
        // Each body's particles follow the domain's boundary particles, body by body.
        let mut bodies = Vec::with_capacity(shapes.len());
        let mut body_of = vec![NO_BODY; pos.len()];
        for (k, (b, shape)) in spec.bodies.iter().zip(&shapes).enumerate() {
            let mut body = body::Body::new(b, shape, D);
            body.first = pos.len();
            for (x, normal) in &body_parts[k] {
                pos.push(*x);
                roles.push(Role::Boundary {
                    adami: b.model == WallModel::Adami,
                    piston: false,
                });
                body_of.push(k as u32);
                body.offsets.push(v3_of(x) - body.x0);
                body.normals.push(*normal);
            }
            if b.model == WallModel::LennardJones {
                body.surface = shape
                    .surface_samples(D, s)
                    .into_iter()
                    .map(|(x, normal)| (x - body.x0, normal))
                    .collect();
            }
            bodies.push(body);
        }
        let n = pos.len();

        // Mass: ρ0 s^D, or for summation density the mass whose lattice sum gives ρ0.
        let unit_mass = match spec.density {
            DensityMode::Continuity => m.density * s.powi(D as i32),
            DensityMode::Summation => m.density / lattice_kernel_sum::<D>(&kernel, s),
        };
        // Each fluid particle's medium: the first `sph.media` box holding it, else the scene's.
        let medium_of: Vec<u8> = (0..n)
            .map(|a| {
                if a >= n_fluid {
                    return 0;
                }
                spec.media
                    .iter()
                    .position(|r| {
                        let (lo_r, hi_r) = (r.min.coords(), r.max.coords());
                        (0..D).all(|d| pos[a][d] >= lo_r[d] && pos[a][d] < hi_r[d])
                    })
                    .map_or(0, |i| i as u8 + 1)
            })
            .collect();
        let mut rho: Vec<f64> = medium_of
            .iter()
            .map(|&k| media[k as usize].density)
            .collect();
        let mut e: Vec<f64> = medium_of.iter().map(|&k| e0_of[k as usize]).collect();
        let mut v = vec![Vector::<D>::zeros(); n];
        // Excitations superpose: the temperature gradient (validation allows one) sets the
        // background first, whatever the order in the file; pulses then add their pressure
        // adiabatically to each particle's state, so a pulse rides on the gradient.
        let mut excitations: Vec<&ExcitationSpec> = scene.file.excitation.iter().collect();
        excitations.sort_by_key(|ex| !matches!(ex, ExcitationSpec::TemperatureGradient { .. }));
        for ex in excitations {
            match ex {
                ExcitationSpec::RadialPulse {
                    center,
                    amplitude,
                    width,
                } => {
                    let c = vector::<D>(&center.coords());
                    for a in 0..n_fluid {
                        let r = pos[a] - c;
                        v[a] +=
                            r * (amplitude / width * (-r.norm_squared() / (width * width)).exp());
                    }
                }
                ExcitationSpec::PressurePulse {
                    center,
                    amplitude,
                    width,
                } => {
                    let c = vector::<D>(&center.coords());
                    for a in 0..n_fluid {
                        let k = medium_of[a] as usize;
                        let r = pos[a] - c;
                        let before = media[k].pressure(rho[a], e[a]);
                        let p = before + amplitude * (-r.norm_squared() / (width * width)).exp();
                        // Adiabatic from the particle's state: ρ ∝ p^(1/γ) at its own entropy,
                        // e = p / ((γ−1) ρ); a liquid's density follows its pressure.
                        rho[a] = match media[k].eos {
                            EosKind::IdealGas => rho[a] * (p / before).powf(1.0 / media[k].gamma),
                            EosKind::Tait => media[k].density_at(p),
                        };
                        e[a] = energy_of(k, p, rho[a]);
                    }
                }
                ExcitationSpec::TemperatureGradient {
                    axis,
                    from,
                    to,
                    reference,
                } => {
                    // At constant pressure: e ∝ T, ρ ∝ 1/T (so c ∝ √T). Boundary particles
                    // take the temperature at their position too (clamped to the ends).
                    let extent = hi[*axis] - lo[*axis];
                    for a in 0..n {
                        let k = medium_of[a] as usize;
                        let w = ((pos[a][*axis] - lo[*axis]) / extent).clamp(0.0, 1.0);
                        let ratio = (from + (to - from) * w) / reference;
                        let p = media[k].pressure(rho[a], e[a]);
                        rho[a] = media[k].density_at(p) / ratio;
                        e[a] = energy_of(k, p, rho[a]);
                    }
                }
                ExcitationSpec::Region {
                    min,
                    max,
                    density,
                    pressure,
                    velocity,
                } => {
                    let (lo_r, hi_r) = (vector::<D>(&min.coords()), vector::<D>(&max.coords()));
                    for a in 0..n_fluid {
                        let inside = (0..D).all(|d| pos[a][d] >= lo_r[d] && pos[a][d] < hi_r[d]);
                        if !inside {
                            continue;
                        }
                        let k = medium_of[a] as usize;
                        let mk = &media[k];
                        match (density, pressure, mk.eos) {
                            (Some(d), Some(p), EosKind::IdealGas) => {
                                rho[a] = *d;
                                e[a] = energy_of(k, *p, *d);
                            }
                            (Some(d), None, EosKind::IdealGas) => {
                                // Keep the pressure: e falls as the density rises.
                                let p = (mk.gamma - 1.0) * rho[a] * e[a];
                                rho[a] = *d;
                                e[a] = energy_of(k, p, *d);
                            }
                            (None, Some(p), _) => {
                                rho[a] = mk.density_at(*p);
                                e[a] = energy_of(k, *p, rho[a]);
                            }
                            // A liquid's density sets its pressure.
                            (Some(d), _, EosKind::Tait) => rho[a] = *d,
                            (None, None, _) => {}
                        }
                        if !velocity.is_empty() {
                            v[a] = vector::<D>(velocity);
                        }
                    }
                }
                // Validation keeps tube excitations out of SPH scenes.
                _ => {}
            }
        }
        // Body particles move with their body.
        for body in &bodies {
            for (j, offset) in body.offsets.iter().enumerate() {
                v[body.first + j] = vector::<D>(body.point(offset).1.as_slice());
            }
        }
        // Each particle holds its lattice cell's volume at its own density.
        let mass: Vec<f64> = rho.iter().map(|r| unit_mass * r / m.density).collect();
        let margin = (params.boundary_layers as f64 + 2.0) * s;
        let travel = piston_travel(piston.as_ref(), scene.duration());
        let grid_lo = std::array::from_fn(|d| lo[d] - margin - travel);
        let grid_hi = std::array::from_fn(|d| hi[d] + margin + travel);
        let gravity = if spec.gravity.is_empty() {
            Vector::<D>::zeros()
        } else {
            vector::<D>(&spec.gravity)
        };
        // Whether a face is a first-principle wall taking the lattice's integrals (or the
        // continuum's).
        let uses_integrals = |lattice: bool| {
            Face::ALL.iter().any(|f| {
                f.axis() < D
                    && spec
                        .walls
                        .model(*f)
                        .first_principle()
                        .is_some_and(|fp| fp.lattice == lattice)
            })
        };
        // How many axes hold a first-principle face (a lattice one): edges need two (an
        // edge of a lattice and a continuum face takes the continuum's tables).
        let fp_axes = |lattice_only: bool| {
            (0..D)
                .filter(|&d| {
                    [true, false].iter().any(|&min| {
                        spec.walls
                            .model(Face::of(d, min))
                            .first_principle()
                            .is_some_and(|fp| fp.lattice || !lattice_only)
                    })
                })
                .count()
        };
        let edges = fp_axes(false) >= 2;
        let mut solver = SphSolver {
            kernel,
            variable_h: spec.variable_h(),
            kappa: spec.kappa,
            all_h: Vec::new(),
            h_max: kernel.smoothing_length,
            media,
            medium_of,
            e0_of,
            spacing: s,
            gamma: m.gamma,
            rho0: m.density,
            p0: m.pressure,
            density_mode: spec.density,
            pressure_mode: spec.pressure,
            alpha: spec.viscosity.alpha,
            beta: spec.viscosity.beta,
            xsph: spec.xsph,
            stabilisation: spec.stabilisation,
            sponges: params.sponges.clone(),
            impedances: params.impedances.clone(),
            all_grad_rho: Vec::new(),
            gravity,
            mass,
            lo,
            hi,
            mirrors,
            piston,
            roles,
            n_fluid,
            rest: pos.clone(),
            pos,
            v_half: v.clone(),
            rho_half: rho.clone(),
            e_half: e.clone(),
            v_now: v,
            rho_now: rho,
            e_now: e,
            rates: vec![Rates::default(); n],
            rho_split: if params.sponges.is_empty() {
                Vec::new()
            } else {
                vec![Vector::<D>::zeros(); n]
            },
            all_pos: Vec::new(),
            all_vel: Vec::new(),
            all_rho: Vec::new(),
            all_mass: Vec::new(),
            all_p: Vec::new(),
            all_c: Vec::new(),
            ghost_src: Vec::new(),
            ghost_faces: Vec::new(),
            grid: CellGrid::default(),
            grid_lo,
            grid_hi,
            core: SolverCore::new(
                StagePlan::of(
                    spec.density == DensityMode::Summation,
                    spec.dt.is_none(),
                    spec.integrator == crate::scene::Integrator::Staggered,
                    !params.sponges.is_empty(),
                ),
                spec.dt,
                spec.cfl,
                params.dt,
                m.sound_speed,
                kernel.smoothing_length,
            ),
            probes: scene
                .file
                .probes
                .iter()
                .map(|p| vector::<D>(&p.at.coords()))
                .collect(),
            stage_times: StageTimes::default(),
            has_adami: false,
            staggered: spec.integrator == crate::scene::Integrator::Staggered,
            values_fresh: false,
            face_walls: Face::ALL
                .iter()
                .filter(|f| f.axis() < D)
                .map(|&f| (f, spec.walls.model(f)))
                .filter(|(_, m)| m.is_face_force())
                .collect(),
            // The quadratures only where a face uses them.
            face_integrals: if uses_integrals(false) {
                FaceIntegrals::new(&kernel)
            } else {
                FaceIntegrals::none()
            },
            lattice_integrals: if uses_integrals(true) {
                FaceIntegrals::lattice(&kernel, s, unit_mass / m.density)
            } else {
                FaceIntegrals::none()
            },
            edge_integrals: if edges {
                EdgeIntegrals::new(&kernel)
            } else {
                EdgeIntegrals::none()
            },
            lattice_edge_integrals: if edges && fp_axes(true) >= 2 {
                EdgeIntegrals::lattice(&kernel, s, unit_mass / m.density)
            } else {
                EdgeIntegrals::none()
            },
            bodies,
            body_of,
            lj_points: Vec::new(),
            lj_src: Vec::new(),
            lj_grid: CellGrid::default(),
            wall_impulse: [0.0; 3],
            wall_force: [0.0; 3],
        };
        solver.has_adami = solver
            .roles
            .iter()
            .any(|r| matches!(r, Role::Boundary { adami: true, .. }));
        solver.neighbours();
        solver.core.set_up_seconds = started.elapsed().as_secs_f64();
        solver
    }

    /// The initial state and parameters, for the GPU solver.
    pub(crate) fn setup(&self) -> Setup {
        let pad = |a: &[f64; D]| std::array::from_fn(|d| if d < D { a[d] } else { 0.0 });
        Setup {
            dims: D,
            pos: self.pos.iter().map(to3).collect(),
            vel: self.v_now.iter().map(to3).collect(),
            rho: self.rho_now.clone(),
            e: self.e_now.clone(),
            mass: self.mass.clone(),
            role: self
                .roles
                .iter()
                .map(|r| match r {
                    Role::Fluid => 0,
                    Role::Boundary { adami, piston } => {
                        use gpu::params::role;
                        role::BOUNDARY
                            | if *piston { role::PISTON } else { 0 }
                            | if *adami { role::ADAMI } else { 0 }
                    }
                })
                .collect(),
            n_fluid: self.n_fluid,
            kernel: self.kernel,
            spacing: self.spacing,
            medium: self.media[0],
            media: self
                .media
                .iter()
                .copied()
                .zip(self.e0_of.iter().copied())
                .collect(),
            medium_of: self.medium_of.clone(),
            variable_h: self.variable_h,
            alpha: self.alpha,
            beta: self.beta,
            xsph: self.xsph,
            fixed_dt: self.core.fixed_dt,
            cfl: self.core.cfl,
            nominal_dt: self.core.nominal_dt,
            gravity: to3(&self.gravity),
            lo: pad(&self.lo),
            hi: pad(&self.hi),
            grid_lo: pad(&self.grid_lo),
            grid_hi: pad(&self.grid_hi),
            mirrors: self
                .mirrors
                .iter()
                .map(|m| (m.face, m.no_slip, m.corner))
                .collect(),
            piston: self.piston.clone(),
            probes: self.probes.iter().map(to3).collect(),
            density_mode: self.density_mode,
            rest_excess: match self.density_mode {
                DensityMode::Continuity => Vec::new(),
                DensityMode::Summation => {
                    let faces = self.face_walls_now();
                    (0..self.n_fluid)
                        .into_par_iter()
                        .map(|a| self.summed_density(a, &faces) - self.rho0)
                        .collect()
                }
            },
            pressure_mode: self.pressure_mode,
            face_walls: self.face_walls.clone(),
            face_integrals: self.face_integrals.clone(),
            lattice_integrals: self.lattice_integrals.clone(),
            edge_integrals: self.edge_integrals.clone(),
            lattice_edge_integrals: self.lattice_edge_integrals.clone(),
            images: self.ghost_src.len(),
            bodies: self.bodies.len(),
            staggered: self.staggered,
            stabilisation: self.stabilisation,
            sponges: self.sponges.clone(),
            impedances: self.impedances.clone(),
        }
    }
}
