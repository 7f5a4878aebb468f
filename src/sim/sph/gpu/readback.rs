//! What sph-gpu reads back from the device: submissions and their staging copies, the
//! neighbour stage's counters, the particles (health, snapshots, the divergence diagnosis),
//! the stage outputs and the probe samples.

use super::*;

impl GpuSph {
    /// Submits `record`'s passes, then copies each `(buffer, bytes)` into one staging buffer, waits and returns the bytes.
    /// A readback that fails records the device's fault (`Gpu::fault`, which the step and
    /// the run check) and returns zeros.
    pub(super) fn submit_and_read(
        &self,
        label: &str,
        record: impl FnOnce(&mut wgpu::ComputePass),
        copies: &[(&wgpu::Buffer, u64)],
    ) -> Vec<Vec<u8>> {
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(label),
                timestamp_writes: None,
            });
            record(&mut pass);
        }
        self.finish_and_read(label, enc, copies)
    }

    /// Copies each `(buffer, bytes)` into one staging buffer at the end of `enc`, submits,
    /// waits and returns the bytes (zeros, with the fault recorded, when that fails).
    pub(super) fn finish_and_read(
        &self,
        label: &str,
        mut enc: wgpu::CommandEncoder,
        copies: &[(&wgpu::Buffer, u64)],
    ) -> Vec<Vec<u8>> {
        let dev = &self.gpu.device;
        let total: u64 = copies.iter().map(|c| c.1).sum();
        let staging = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: total.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut offset = 0;
        for (src, bytes) in copies {
            enc.copy_buffer_to_buffer(src, 0, &staging, offset, *bytes);
            offset += bytes;
        }
        self.gpu.queue.submit(Some(enc.finish()));
        let zeros = || copies.iter().map(|c| vec![0u8; c.1 as usize]).collect();
        let fail = |what: String| {
            self.gpu
                .report_fault(format!("sph-gpu: reading back {label}: {what}"));
            zeros()
        };
        if total == 0 {
            if let Err(e) = dev.poll(wgpu::PollType::wait_indefinitely()) {
                return fail(e.to_string());
            }
            return Vec::new();
        }
        let slice = staging.slice(..total);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        if let Err(e) = dev.poll(wgpu::PollType::wait_indefinitely()) {
            return fail(e.to_string());
        }
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return fail(e.to_string()),
            Err(_) => return fail("the map never completed".into()),
        }
        let data = match slice.get_mapped_range() {
            Ok(view) => view.to_vec(),
            Err(e) => return fail(e.to_string()),
        };
        staging.unmap();
        let mut out = Vec::new();
        let mut offset = 0usize;
        for (_, bytes) in copies {
            out.push(data[offset..offset + *bytes as usize].to_vec());
            offset += *bytes as usize;
        }
        out
    }

    pub(super) fn run_and_read(
        &self,
        label: &str,
        record: impl FnOnce(&mut wgpu::ComputePass),
        src: &wgpu::Buffer,
        bytes: u64,
    ) -> Vec<u8> {
        self.submit_and_read(label, record, &[(src, bytes)])
            .pop()
            .unwrap_or_default()
    }

    pub(super) fn counters_of(data: &[u8]) -> [u32; counter::COUNT] {
        let words: &[u32] = bytemuck::cast_slice(data);
        std::array::from_fn(|i| words[i])
    }

    /// What a step's readback holds: counters, then the probe samples.
    pub(super) fn step_copies(&self) -> Vec<(&wgpu::Buffer, u64)> {
        let mut c = vec![(&self.buf.counters, 4 * counter::COUNT as u64)];
        if !self.probes.is_empty() {
            c.push((&self.buf.samples, 32 * self.probes.len() as u64));
        }
        c
    }

    /// Takes in a step's readback: image count and overflow, probe samples.
    pub(super) fn absorb(&mut self, data: &[Vec<u8>]) -> Result<[u32; counter::COUNT], String> {
        let c = Self::counters_of(&data[0]);
        if c[counter::OVERFLOW] > 0 {
            return Err(format!(
                "{} mirror images needed, the buffer holds {}",
                c[counter::IMAGES],
                self.p.image_capacity
            ));
        }
        self.images = c[counter::IMAGES];
        let values = data
            .get(1)
            .map(|d| self.decode_samples(d, self.probes.len()))
            .unwrap_or_default();
        self.cached = Some((self.core.steps, values));
        Ok(c)
    }

    /// Stage `neighbours` (and probes) of the current state, alone, growing the image
    /// buffer when it overflows: the initial one, or after the buffers were replaced.
    pub(super) fn rebuild_neighbours(&mut self) -> Result<(), String> {
        let data = self.neighbours_again();
        let data = self.grown_if_needed(data)?;
        self.absorb(&data).map(|_| ())
    }

    /// Submits stage `neighbours` (and probes) of the current state and reads it back.
    pub(super) fn neighbours_again(&mut self) -> Vec<Vec<u8>> {
        self.write_params();
        self.resume();
        for i in [counter::IMAGES, counter::OVERFLOW] {
            let at = 4 * i as u64;
            self.gpu
                .queue
                .write_buffer(&self.buf.counters, at, &0u32.to_le_bytes());
        }
        let copies = self.step_copies();
        self.submit_and_read(
            "neighbours",
            |pass| self.record_neighbours_and_probes(pass),
            &copies,
        )
    }

    /// When the image buffer overflowed in `data`'s neighbours stage, grows it (twice the
    /// images needed) and runs the stage again; returns the readback that holds.
    pub(super) fn grown_if_needed(&mut self, data: Vec<Vec<u8>>) -> Result<Vec<Vec<u8>>, String> {
        let c = Self::counters_of(&data[0]);
        if c[counter::OVERFLOW] == 0 {
            return Ok(data);
        }
        self.grow_images(c[counter::IMAGES].saturating_mul(2).max(1024))?;
        Ok(self.neighbours_again())
    }

    /// Reads every fluid particle's (origin + displacement, velocity, stored thermo).
    pub(super) fn read_particles(&self, count: usize) -> Particles {
        let bytes = 16 * count as u64;
        if bytes == 0 {
            return (Vec::new(), Vec::new(), Vec::new());
        }
        // One submission, one wait: the four arrays side by side in one staging buffer.
        let b = &self.buf;
        let data = self.submit_and_read(
            "readback",
            |_| {},
            &[
                (&b.origin, bytes),
                (&b.disp, bytes),
                (&b.vel_now, bytes),
                (&b.thermo, bytes),
            ],
        );
        let arr = |k: usize| -> Vec<[f32; 4]> { bytemuck::cast_slice(&data[k]).to_vec() };
        let (o, d) = (arr(0), arr(1));
        let pos = o
            .iter()
            .zip(&d)
            .map(|(o, d)| std::array::from_fn(|k| o[k] as f64 + d[k] as f64))
            .collect();
        (pos, arr(2), arr(3))
    }

    /// Runs the plan's rate stages (`stages::RATE_STAGES`) on the current state, on the
    /// device, and reads back what they give per real particle (as
    /// `SphSolver::stage_outputs`); the state does not advance. The rest positions are the
    /// lattice origins of the perturbation form (the naive form keeps none: there they are
    /// the positions now).
    pub fn stage_outputs(&mut self) -> StageOutputs {
        let bytes = 16 * self.n as u64;
        let (b, all) = (&self.buf, &self.buf.storage);
        let data = self.submit_and_read(
            "stage outputs",
            |pass| {
                for stage in RATE_STAGES {
                    if self.core.plan.has(stage) {
                        self.record(pass, stage);
                    }
                }
            },
            &[
                (&b.origin, bytes),
                (&b.disp, bytes),
                (&b.thermo, bytes),
                (&all[slot::RATES_A], bytes),
                (&all[slot::RATES_B], bytes),
            ],
        );
        let arr = |k: usize| -> &[[f32; 4]] { bytemuck::cast_slice(&data[k]) };
        let (origin, disp, thermo, ra, rb) = (arr(0), arr(1), arr(2), arr(3), arr(4));
        let naive = self.formulation == Formulation::Naive;
        let rest = (0..self.n)
            .map(|a| {
                let d = if naive { disp[a] } else { [0.0; 4] };
                std::array::from_fn(|k| origin[a][k] as f64 + d[k] as f64)
            })
            .collect();
        let rho_ref = |a: usize| self.gases[self.medium_of[a] as usize].rho_ref;
        StageOutputs {
            rest,
            fluid: (0..self.n).map(|a| a < self.n_fluid).collect(),
            density: (0..self.n)
                .map(|a| thermo[a][2] as f64 + rho_ref(a))
                .collect(),
            acceleration: ra.iter().map(|r| [0, 1, 2].map(|k| r[k] as f64)).collect(),
            density_rate: ra.iter().map(|r| r[3] as f64).collect(),
            energy_rate: rb.iter().map(|r| r[3] as f64).collect(),
        }
    }

    /// Fluid particle a's gauge pressure from its stored density and energy.
    pub(super) fn gauge(&self, a: usize, rho_s: f32, e_s: f32) -> f64 {
        self.gases[self.medium_of[a] as usize].gauge(self.p0, rho_s, e_s)
    }

    /// Per point (Σw, Σw p', Σw (ρ − the scene medium's ρ_ref), ·), (Σw v, ·) → probe
    /// values.
    pub(super) fn decode_samples(&self, data: &[u8], count: usize) -> Vec<ProbeValue> {
        let s: &[[f32; 4]] = bytemuck::cast_slice(data);
        (0..count)
            .map(|k| {
                let (a, v) = (s[2 * k], s[2 * k + 1]);
                let w = a[0] as f64;
                let mut velocity = [0.0; 3];
                if w > 0.0 {
                    for d in 0..self.dims {
                        velocity[d] = v[d] as f64 / w;
                    }
                    let stored = a[2] as f64 / w;
                    ProbeValue {
                        pressure: a[1] as f64 / w,
                        density: self.gases[0].rho_ref + stored,
                        velocity,
                        displacement: None,
                    }
                } else {
                    ProbeValue {
                        pressure: 0.0,
                        density: self.gases[0].rho0,
                        velocity,
                        displacement: None,
                    }
                }
            })
            .collect()
    }

    /// Shepard samples at `points` of the current state (then the probes' points again).
    pub(super) fn sample_points(&mut self, points: &[[f64; 3]]) -> Vec<ProbeValue> {
        if points.is_empty() {
            return Vec::new();
        }
        let set = |pts: &[[f64; 3]]| {
            let v: Vec<[f32; 4]> = pts.iter().map(|x| v4(*x)).collect();
            let q = &self.gpu.queue;
            q.write_buffer(&self.buf.points, 0, bytemuck::cast_slice(&v));
            q.write_buffer(
                &self.buf.params,
                N_POINTS_OFFSET,
                &(pts.len() as u32).to_le_bytes(),
            );
        };
        set(points);
        self.resume();
        let np = points.len() as u32;
        let data = self.run_and_read(
            "sample",
            |pass| self.dispatch(pass, entry::SAMPLE, np, true),
            &self.buf.samples,
            32 * points.len() as u64,
        );
        set(&self.probes);
        self.decode_samples(&data, points.len())
    }

    /// The divergence the leapfrog's check flagged: `first` is the lowest particle it
    /// flagged. Its state is read back and diagnosed as sph-cpu diagnoses its particles
    /// (`solver::diagnose`); the flags name the cause where the f64 reading passes.
    pub(super) fn diverged(&self, flags: u32, first: u32) -> Divergence {
        let a = (first as usize).min(self.n.saturating_sub(1));
        let (pos, vel, thermo) = self.read_particles(a + 1);
        let g = &self.gases[self.medium_of[a] as usize];
        let (x, v) = (&pos[a][..self.dims], vel[a].map(|c| c as f64));
        let particle = Checked {
            x,
            v: &v[..self.dims],
            density: thermo[a][2] as f64 + g.rho_ref,
            energy: thermo[a][3] as f64 + g.e_ref,
            medium: &g.medium,
            fluid: a < self.n_fluid,
        };
        let bounds = Bounds {
            dims: self.dims,
            lo: &self.lo,
            hi: &self.hi,
            piston: self.piston.as_ref(),
            time: self.core.time,
            support: self.support,
            tolerance: Bounds::tolerance(self.spacing),
        };
        let cause = solver::diagnose(&particle, &bounds).unwrap_or_else(|| {
            if flags & flag::NOT_FINITE != 0 {
                "a position, velocity, density or energy is not finite".to_string()
            } else if flags & flag::H_RANGE != 0 {
                format!(
                    "its variable h grew past {:.4e} m, {H_MARGIN} times the largest h at the \
                     start, which sph-gpu's cell grid covers (the density fell that far); use \
                     sph-cpu",
                    self.h_limit
                )
            } else if flags & flag::DENSITY_RANGE != 0 {
                "the density left 1e-3 .. 1e3 × ρ0".to_string()
            } else if flags & flag::ENERGY != 0 {
                "the internal energy fell to ≤ 0 (absolute pressure went negative)".to_string()
            } else {
                "a fluid particle penetrated a wall or left the domain".to_string()
            }
        });
        self.core.diverged(format!("particle {a} at {x:?}"), cause)
    }
}
