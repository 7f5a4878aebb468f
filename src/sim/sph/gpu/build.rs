//! sph-gpu's set-up: the CPU solver's initial particles (`Setup`) in float32 split form,
//! the run's buffers and bind groups over the device's compiled kernels, and the image
//! buffer grown when the walls need more.

use super::*;

impl GpuSph {
    /// Builds the solver for a scene on `gpu`.
    pub fn new(scene: &Scene, gpu: Gpu, formulation: Formulation) -> Result<GpuSph, String> {
        let started = std::time::Instant::now();
        let s = setup_of(scene);
        if let Some(why) = unsupported(&s) {
            return Err(why);
        }
        let naive = formulation == Formulation::Naive;
        let n = s.pos.len();
        let n_fluid = s.n_fluid;
        let m = s.medium;
        let support = s.kernel.support();
        let h = s.kernel.smoothing_length;
        let kappa = h / s.spacing;
        // With a variable h the cells are as wide as the support at `H_MARGIN` times the
        // largest h at the start (`flag::H_RANGE` stops a run that outgrows them).
        let h_limit = if s.variable_h {
            let h_max = (0..n)
                .map(|a| s.kernel.variable_h(kappa, s.mass[a], s.rho[a]))
                .fold(h, f64::max);
            H_MARGIN * h_max
        } else {
            h
        };
        let reach = s.kernel.support_at(h_limit);
        // Cell grid over the whole travel of the particles and images.
        let mut cells = [1u32; 4];
        for (d, c) in cells.iter_mut().enumerate().take(s.dims) {
            *c = ((s.grid_hi[d] - s.grid_lo[d]) / reach).ceil().max(1.0) as u32;
        }
        cells[3] = cells[0] * cells[1] * cells[2];
        // Room for mirror images (grown when a step needs more); none without mirror faces.
        let image_capacity = if s.mirrors.is_empty() {
            0
        } else {
            (2 * s.images + 1024).min(8 * n_fluid.max(1)) as u32
        };
        let gases: Vec<Gas> = s
            .media
            .iter()
            .map(|(m, e0)| Gas::new(m, *e0, naive))
            .collect();
        let mut media = [[0.0f32; 4]; 2 * MAX_MEDIA];
        for (k, g) in gases.iter().enumerate() {
            let [a, b] = g.rows(&gases[0]);
            media[2 * k] = a;
            media[2 * k + 1] = b;
        }
        let mut p = Params {
            n: n as u32,
            n_fluid: n_fluid as u32,
            dims: s.dims as u32,
            image_capacity,
            cells,
            grid_lo: v4(s.grid_lo),
            kernel: kernel_code(s.kernel.kind),
            naive: naive as u32,
            n_media: gases.len() as u32,
            n_mirrors: s.mirrors.len() as u32,
            h: s.kernel.smoothing_length as f32,
            support: support as f32,
            inv_cell: (1.0 / reach) as f32,
            norm: s.kernel.norm() as f32,
            alpha: s.alpha as f32,
            beta: s.beta as f32,
            xsph: s.xsph as f32,
            p0: m.pressure as f32,
            p_offset: if naive || s.pressure_mode.is_absolute() {
                m.pressure as f32
            } else {
                0.0
            },
            n_points: 0,
            gravity: v4(s.gravity),
            check_tolerance: Bounds::tolerance(s.spacing) as f32,
            summation: (s.density_mode == DensityMode::Summation) as u32,
            n_faces: s.face_walls.len() as u32,
            lj_r0: (0.5 * s.spacing) as f32,
            lj_d: (m.sound_speed * m.sound_speed) as f32,
            mk_a: (0.01 * m.sound_speed * m.sound_speed / s.kernel.smoothing_length) as f32,
            table_scale: (FaceIntegrals::NODES as f64 / support) as f32,
            piston: match &s.piston {
                Some((face, _)) => [
                    face.axis() as f32,
                    2.0 - face.is_min() as u8 as f32,
                    0.0,
                    0.0,
                ],
                None => [0.0; 4],
            },
            media,
            staggered: s.staggered as u32,
            stabilisation: match s.stabilisation {
                Stabilisation::None => params::stabilisation::NONE,
                Stabilisation::DeltaSph { .. } => params::stabilisation::DELTA_SPH,
                Stabilisation::Riemann { .. } => params::stabilisation::RIEMANN,
            },
            stab_a: match s.stabilisation {
                Stabilisation::DeltaSph { delta, .. } => {
                    2.0 * delta * s.kernel.smoothing_length * m.sound_speed
                }
                Stabilisation::Riemann { eta, .. } => eta,
                Stabilisation::None => 0.0,
            } as f32,
            stab_b: matches!(
                s.stabilisation,
                Stabilisation::Riemann {
                    limit_density: true,
                    ..
                }
            ) as u32,
            variable_h: s.variable_h as u32,
            kappa: kappa as f32,
            h_limit: h_limit as f32,
            reach: reach as f32,
            n_sponges: s.sponges.len() as u32,
            sponge_a: std::array::from_fn(|i| {
                s.sponges.get(i).map_or([0.0; 4], |z| {
                    [
                        z.face.axis() as f32,
                        z.start as f32,
                        if z.face.is_min() { -1.0 } else { 1.0 },
                        (1.0 / z.depth) as f32,
                    ]
                })
            }),
            sponge_b: std::array::from_fn(|i| {
                s.sponges
                    .get(i)
                    .map_or([0.0; 4], |z| [z.sigma_max as f32, z.order as f32, 0.0, 0.0])
            }),
            ..Params::default()
        };
        if s.mirrors.len() > 6 || s.face_walls.len() > 6 || s.sponges.len() > 6 {
            return Err("more than 6 mirror, face-force or absorbing walls".into());
        }
        // The flat-wall integrals, only where a first-principle face reads them, then the
        // moving wall's velocity table, if it follows one, then the edge tables.
        let mut face_table: Vec<[f32; 4]> = if s
            .face_walls
            .iter()
            .any(|(_, m)| m.first_principle().is_some())
        {
            let (fp, fp_gamma) = s.face_integrals.nodes();
            let (lat, lat_gamma) = s.lattice_integrals.nodes();
            (0..=FaceIntegrals::NODES)
                .map(|i| [fp[i], lat[i], fp_gamma[i], lat_gamma[i]].map(|v| v as f32))
                .collect()
        } else {
            vec![[0.0, 0.0, 1.0, 1.0]; 2]
        };
        p.face_nodes = face_table.len() as u32;
        if let Some((
            _,
            Motion::Table {
                time,
                velocity,
                displacement,
            },
        )) = &s.piston
        {
            face_table.extend(
                (0..time.len())
                    .map(|i| [time[i], velocity[i], displacement[i], 0.0].map(|v| v as f32)),
            );
        }
        // Where first-principle faces meet: the edge rows (E, Q continuum and lattice),
        // then the corner rows (3-D).
        if !s.edge_integrals.is_empty() {
            let [e, q, f, o] = s.edge_integrals.nodes();
            let [el, ql, fl, ol] = if s.lattice_edge_integrals.is_empty() {
                [e, q, f, o]
            } else {
                s.lattice_edge_integrals.nodes()
            };
            p.tables = [
                face_table.len() as u32,
                (face_table.len() + e.len()) as u32,
                EdgeIntegrals::EDGE_NODES as u32,
                EdgeIntegrals::CORNER_NODES as u32,
            ];
            face_table.extend((0..e.len()).map(|i| [e[i], el[i], q[i], ql[i]].map(|v| v as f32)));
            face_table.extend((0..f.len()).map(|i| [f[i], fl[i], o[i], ol[i]].map(|v| v as f32)));
        }
        // Initial state in split form.
        let mut origin = Vec::with_capacity(n);
        let mut disp = Vec::with_capacity(n);
        for a in 0..n {
            let x = s.pos[a];
            let split = !naive || s.role[a] & role::PISTON != 0;
            let mut o: [f32; 4] = if split { v4(x) } else { [0.0; 4] };
            let d: [f32; 4] = std::array::from_fn(|k| {
                if k < 3 {
                    (x[k] - o[k] as f64) as f32
                } else {
                    (s.role[a] | (s.medium_of[a] as u32) << role::MEDIUM_SHIFT) as f32
                }
            });
            o[3] = s.mass[a] as f32;
            origin.push(o);
            disp.push(d);
        }
        let vel: Vec<[f32; 4]> = s.vel.iter().map(|v| v4(*v)).collect();
        let thermo: Vec<[f32; 4]> = (0..n)
            .map(|a| {
                let g = &gases[s.medium_of[a] as usize];
                let r = (s.rho[a] - g.rho_ref) as f32;
                let e = (s.e[a] - g.e_ref) as f32;
                [r, e, r, e]
            })
            .collect();
        // Summation density (stage `density`): each fluid particle's f64 excess at t = 0,
        // and every real particle's displacement at t = 0.
        let mut rest: Vec<[f32; 4]> = Vec::new();
        if s.density_mode == DensityMode::Summation {
            rest = (0..n)
                .flat_map(|a| {
                    let r = s.rest_excess.get(a).copied().unwrap_or(0.0) as f32;
                    [
                        [r, 0.0, 0.0, 0.0],
                        [disp[a][0], disp[a][1], disp[a][2], 0.0],
                    ]
                })
                .collect();
        } else {
            rest.push([0.0; 4]);
        }
        // Points sampled at once: a line's, or the probes; their samples: a line's, or the
        // probes' for each step of a batch.
        let line_points = scene.file.lines.iter().map(|l| l.points).max().unwrap_or(0);
        let point_slots = s.probes.len().max(line_points).max(1);
        let sample_slots = (BATCH * s.probes.len()).max(line_points).max(1);
        let items = n + image_capacity as usize;
        let vec_bytes = 16 * n as u64;
        let blocks = (cells[3] as u64).div_ceil(WG as u64);
        let largest = vec_bytes
            .max(4 * cells[3] as u64 + 4)
            .max(8 * image_capacity as u64)
            .max(4 * items as u64);
        let zone_rows = if s.sponges.is_empty() { 0 } else { 2 };
        let total_estimate = (7 + zone_rows) * vec_bytes
            + 8 * image_capacity as u64
            + 8 * items as u64
            + 8 * cells[3] as u64
            + 4 * blocks;
        check_fits(&gpu, largest, total_estimate)?;

        let dev = &gpu.device;
        let usage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC;
        let init = |label: &str, bytes: &[u8]| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage,
            })
        };
        let zeroed = |label: &str, size: u64| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage,
                mapped_at_creation: false,
            })
        };
        let params_buf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&p),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let buffers = vec![
            init("origin", bytemuck::cast_slice(&origin)),
            init("disp", bytemuck::cast_slice(&disp)),
            init("vel_half", bytemuck::cast_slice(&vel)),
            init("vel_now", bytemuck::cast_slice(&vel)),
            init("thermo", bytemuck::cast_slice(&thermo)),
            zeroed("rates_a", vec_bytes),
            zeroed("rates_b", vec_bytes),
            zeroed("images", 8 * image_capacity as u64),
            init("control", &initial_control()),
            zeroed("cell_of", 4 * items as u64),
            // Zero at creation; the counting sort leaves every count at zero again
            // (scatter.wgsl counts each cell down as it fills it).
            zeroed("cell_count", 4 * cells[3] as u64),
            zeroed("cell_start", 4 * (cells[3] as u64 + 1)),
            zeroed("sorted", 4 * items as u64),
            zeroed("block_sums", 4 * blocks),
            zeroed("points", 16 * point_slots as u64),
            zeroed("samples", 32 * sample_slots as u64),
            init("rest", bytemuck::cast_slice(&rest)),
            init("face_table", bytemuck::cast_slice(&face_table)),
            // Damping zones only: a row per real particle (one where there are none).
            zeroed(
                "split_rates",
                if s.sponges.is_empty() { 16 } else { vec_bytes },
            ),
            zeroed("split", if s.sponges.is_empty() { 16 } else { vec_bytes }),
        ];
        let bytes = buffers.iter().map(|b| b.size()).sum::<u64>() + params_buf.size();
        let (pipelines, pipelines_cached) = gpu.pipelines();
        let args = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("args"),
            size: 12 * size::COUNT as u64,
            usage: wgpu::BufferUsages::INDIRECT
                | wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let control_bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("sph-args"),
            layout: &pipelines.args_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: args.as_entire_binding(),
            }],
        });
        let params_now = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params-now"),
            contents: bytemuck::bytes_of(&p),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let params_half = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params-half"),
            contents: bytemuck::bytes_of(&p),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let bind = bind_groups(
            dev,
            &pipelines,
            [&params_now, &params_buf, &params_half],
            &buffers,
        );
        let pick = |i: usize| buffers[i].clone();
        let buf = Buffers {
            origin: pick(slot::ORIGIN),
            disp: pick(slot::DISP),
            vel_now: pick(slot::VEL_NOW),
            thermo: pick(slot::THERMO),
            counters: pick(slot::COUNTERS),
            points: pick(slot::POINTS),
            samples: pick(slot::SAMPLES),
            params: params_buf,
            params_now,
            params_half,
            args,
            storage: buffers,
            bytes,
        };
        p.n_points = s.probes.len() as u32;
        let probe_points: Vec<[f32; 4]> = s.probes.iter().map(|x| v4(*x)).collect();
        if !probe_points.is_empty() {
            gpu.queue
                .write_buffer(&buf.points, 0, bytemuck::cast_slice(&probe_points));
        }
        let mut solver = GpuSph {
            gpu,
            pipelines,
            pipelines_cached,
            bind,
            control_bind,
            timing: None,
            cached: None,
            buf,
            p,
            formulation,
            n,
            n_fluid,
            dims: s.dims,
            cells: cells[3],
            core: SolverCore::new(
                StagePlan::of(
                    s.density_mode == DensityMode::Summation,
                    s.fixed_dt.is_none(),
                    s.staggered,
                    !s.sponges.is_empty(),
                ),
                s.fixed_dt,
                s.cfl,
                s.nominal_dt,
                m.sound_speed,
                s.kernel.smoothing_length,
            ),
            support: s.kernel.support(),
            h_limit,
            spacing: s.spacing,
            piston: s.piston.clone(),
            mirrors: s.mirrors.clone(),
            faces: s.face_walls.clone(),
            impedances: s.impedances.clone(),
            lo: s.lo,
            hi: s.hi,
            probes: s.probes.clone(),
            p0: m.pressure,
            medium_of: s.medium_of.clone(),
            gases,
            mass_host: s.mass.clone(),
            adami: s.role.iter().any(|r| r & role::ADAMI != 0),
            pairs: 0,
            images: 0,
            submissions: 0,
        };
        solver.set_planes();
        solver.rebuild_neighbours()?;
        if solver.p.summation == 1 {
            solver.record_rest_sums();
        }
        solver.core.set_up_seconds = started.elapsed().as_secs_f64();
        tracing::info!(
            seconds = solver.core.set_up_seconds,
            kernels_reused = solver.pipelines_cached,
            compile_seconds = solver.pipelines.build_seconds,
            "sph-gpu: set up"
        );
        match solver.fault() {
            Some(f) => Err(f),
            None => Ok(solver),
        }
    }

    /// Replaces the mirror-image buffers with ones for `capacity` images and rebuilds the
    /// neighbour lists; they grow again (to twice the images needed) whenever the scene
    /// needs more, at the start or in any step.
    pub fn with_image_capacity(mut self, capacity: u32) -> Result<GpuSph, String> {
        self.grow_images(capacity)?;
        self.rebuild_neighbours()?;
        Ok(self)
    }

    /// Replaces the buffers sized by the image capacity (images, cell_of, sorted) with
    /// ones for `capacity` images, and the bind groups that name them. The particles'
    /// state is untouched.
    pub(super) fn grow_images(&mut self, capacity: u32) -> Result<(), String> {
        let capacity = capacity.max(1);
        let items = (self.n as u64 + capacity as u64) * 4;
        let images = 8 * capacity as u64;
        let max = self.gpu.limits.max_storage_buffer_binding_size;
        if images.max(items) > max {
            return Err(format!(
                "{capacity} mirror images need a {}-byte buffer; {} binds at most {max} bytes \
                 per buffer: use a coarser spacing or sph-cpu",
                images.max(items),
                self.gpu.describe()
            ));
        }
        let dev = &self.gpu.device;
        let make = |label: &str, size: u64| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_DST
                    | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        };
        let all = &mut self.buf.storage;
        let sized = [slot::IMAGES, slot::CELL_OF, slot::SORTED];
        let old: u64 = sized.iter().map(|&i| all[i].size()).sum();
        all[slot::IMAGES] = make("images", images);
        all[slot::CELL_OF] = make("cell_of", items);
        all[slot::SORTED] = make("sorted", items);
        self.buf.bytes = self.buf.bytes - old + images + 2 * items;
        let b = &self.buf;
        let params = [&b.params_now, &b.params, &b.params_half];
        self.bind = bind_groups(dev, &self.pipelines, params, &b.storage);
        self.p.image_capacity = capacity;
        tracing::info!(capacity, "sph-gpu: mirror image buffers grown");
        Ok(())
    }

    /// Summation density: the kernel sums over each fluid particle's rest pairs, and their
    /// count, at t = 0 (stage `density` in its setup mode).
    pub(super) fn record_rest_sums(&mut self) {
        self.p.rest_setup = 1;
        self.write_params();
        self.resume();
        let n_fluid = self.n_fluid as u32;
        self.submit_and_read(
            "rest sums",
            |pass| self.dispatch(pass, entry::DENSITY, n_fluid, false),
            &[],
        );
        self.p.rest_setup = 0;
        self.write_params();
    }

    /// The faces' planes into the parameters: rest positions and zero velocities, the moving
    /// wall's flagged (the device adds its motion: `Control::wall`).
    pub(super) fn set_planes(&mut self) {
        let naive = self.formulation == Formulation::Naive;
        let moving = |face: Face| matches!(&self.piston, Some((f, _)) if *f == face);
        let rest_of = |face: Face| {
            let d = face.axis();
            if face.is_min() {
                self.lo[d]
            } else {
                self.hi[d]
            }
        };
        // (rest, displacement), or (0, position) in the naive formulation.
        let plane = |face: Face| {
            let rest = rest_of(face);
            if naive {
                (0.0, rest as f32)
            } else {
                (rest as f32, 0.0)
            }
        };
        for (k, &(face, no_slip, corner)) in self.mirrors.iter().enumerate() {
            let (r, s) = plane(face);
            self.p.mirror_a[k] = [face.axis() as f32, r, s, 0.0];
            self.p.mirror_b[k] = [no_slip, corner, moving(face), false].map(|b| b as u8 as f32);
        }
        for (k, &(face, model)) in self.faces.iter().enumerate() {
            let (r, s) = plane(face);
            let (code, factor) = match (model, model.first_principle()) {
                (WallModel::LennardJones, _) => (face_model::LENNARD_JONES, 1.0),
                (WallModel::Monaghan, _) => (face_model::MONAGHAN, 1.0),
                (_, Some(fp)) if fp.lattice => {
                    (face_model::FIRST_PRINCIPLE_LATTICE, fp.velocity_factor())
                }
                (_, Some(fp)) => (face_model::FIRST_PRINCIPLE, fp.velocity_factor()),
                _ => unreachable!("face-force walls are these models"),
            };
            let inward = if face.is_min() { 1.0 } else { -1.0 };
            let admittance = self
                .impedances
                .iter()
                .find(|(f, _)| *f == face)
                .map_or(0.0, |(_, z)| 1.0 / z);
            self.p.faces_a[k] = [face.axis() as f32, inward, code as f32, admittance as f32];
            self.p.faces_b[k] = [r, s, moving(face) as u8 as f32, factor as f32];
        }
        for d in 0..self.dims.min(3) {
            self.p.face_lo[d] = rest_of(Face::of(d, true)) as f32;
            self.p.face_hi[d] = rest_of(Face::of(d, false)) as f32;
        }
    }
}
