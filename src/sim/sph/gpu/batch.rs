//! sph-gpu's steps in batches: the clock the device keeps (a moving wall's motion evaluated
//! on the device at each step's time), many steps per submission, and the records read
//! back once per batch.

use super::*;

impl GpuSph {
    /// The moving wall's (displacement, velocity, acceleration along +axis, velocity) at t,
    /// in f64 as sph-cpu takes them (the acceleration a central difference of the
    /// velocity): the state the device's clock starts a batch from.
    pub(super) fn wall_at(&self, t: f64) -> [f32; 4] {
        let Some((face, _)) = &self.piston else {
            return [0.0; 4];
        };
        let v = |t: f64| crate::sim::motion::face_velocity(self.piston.as_ref(), *face, t);
        let h = 1e-3 * self.core.nominal_dt;
        let (t0, t1) = ((t - h).max(0.0), t + h);
        [
            crate::sim::motion::face_shift(self.piston.as_ref(), *face, t),
            v(t),
            (v(t1) - v(t0)) / (t1 - t0),
            v(t),
        ]
        .map(|x| x as f32)
    }

    /// The moving wall's motion anchored at t0 (`Clock::motion_kind`, `motion`, `sign`).
    pub(super) fn motion_at(&self, t0: f64) -> (u32, [f32; 4], f32) {
        let Some((face, m)) = &self.piston else {
            return (motion::NONE, [0.0; 4], 0.0);
        };
        let sign = if face.is_min() { 1.0 } else { -1.0 };
        let (kind, c) = match m {
            Motion::Constant {
                velocity,
                start,
                ramp,
            } => (
                motion::CONSTANT,
                [*velocity as f32, (t0 - start) as f32, *ramp as f32, 0.0],
            ),
            Motion::Sine {
                amplitude,
                omega,
                phase,
            } => (
                motion::SINE,
                [
                    *amplitude as f32,
                    *omega as f32,
                    (omega * t0 + phase).rem_euclid(std::f64::consts::TAU) as f32,
                    m.displacement(t0) as f32,
                ],
            ),
            Motion::Table { time, .. } => (
                motion::TABLE,
                [
                    f32::from_bits(self.p.face_nodes),
                    f32::from_bits(time.len() as u32),
                    0.0,
                    0.0,
                ],
            ),
        };
        (kind, c, sign)
    }

    /// Writes the parameters into both uniform buffers: `params` for the state the next
    /// kernels produce ("next"), `params_now` for the state interactions read, so that one
    /// submission can hold a whole step. The two differ in `state` only: which of
    /// `Control::wall` (the moving wall at t, or at t + dt) the kernels read.
    pub(super) fn write_params(&self) {
        for (buffer, state) in [
            (&self.buf.params_now, state::NOW),
            (&self.buf.params, state::NEXT),
            (&self.buf.params_half, state::HALF),
        ] {
            let p = Params { state, ..self.p };
            self.gpu
                .queue
                .write_buffer(buffer, 0, bytemuck::bytes_of(&p));
        }
    }

    /// Writes the clock the next submission starts from: the host's time, dt (`None`: the
    /// device's CFL dt) and first-step state, running, at step 0 of a batch.
    pub(super) fn write_clock(&self, dt: Option<f64>, until: f64) {
        let (t_hi, t_lo) = split_time(self.core.time);
        let (until_hi, until_lo) = split_time(until);
        let (motion_kind, motion, motion_sign) = self.motion_at(self.core.time);
        let wall = self.wall_at(self.core.time);
        let clock = Clock {
            dt: dt.unwrap_or(0.0) as f32,
            kick: 0.0,
            first: self.core.dt_prev.is_none() as u32,
            halt: halt::RUN,
            t_hi,
            t_lo,
            until_hi,
            until_lo,
            dt_prev: self.core.dt_prev.unwrap_or(0.0) as f32,
            step: 0,
            device_dt: dt.is_none() as u32,
            collapsed: 0.0,
            cfl: self.core.cfl as f32,
            nominal_dt: self.core.nominal_dt as f32,
            min_dt: (COLLAPSED_DT_FRACTION * self.core.nominal_dt) as f32,
            motion_kind,
            motion,
            t0_hi: t_hi,
            t0_lo: t_lo,
            motion_sign,
            pad: 0,
            wall: [wall; 2],
        };
        let q = &self.gpu.queue;
        q.write_buffer(&self.buf.counters, CLOCK_OFFSET, bytemuck::bytes_of(&clock));
        q.write_buffer(&self.buf.args, 0, bytemuck::cast_slice(&self.run_args()));
    }

    /// Lets kernels the host dispatches alone run (a stopped batch stops every kernel), their
    /// samples in slot 0.
    pub(super) fn resume(&self) {
        self.write_clock(self.core.fixed_dt, f64::INFINITY);
    }

    pub(super) fn collapsed(&self, dt: f64) -> SimError {
        self.core.collapsed(dt)
    }

    /// Records `k` steps in one submission and takes in their records and probe samples (one
    /// frame per step taken into `frames`). `dt`: the host's, else the device's CFL dt;
    /// `until`: the device stops once its time reaches it.
    pub(super) fn run_batch(
        &mut self,
        k: usize,
        dt: Option<f64>,
        until: f64,
        frames: &mut Vec<ProbeFrame>,
    ) -> Result<(), SimError> {
        self.write_clock(dt, until);
        self.submissions += 1;
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("steps"),
            });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("steps"),
                timestamp_writes: None,
            });
            for _ in 0..k {
                for &stage in self.core.plan.stages() {
                    self.record(&mut pass, stage);
                }
                self.control(&mut pass, entry::RECORD);
            }
        }
        let probe_bytes = 32 * self.probes.len() as u64;
        let mut copies = vec![(&self.buf.counters, HISTORY_OFFSET + RECORD_BYTES * k as u64)];
        if probe_bytes > 0 {
            copies.push((&self.buf.samples, probe_bytes * k as u64));
        }
        let data = self.finish_and_read("steps", enc, &copies);
        self.read_timestamps();
        self.check_device()?;
        let control = &data[0];
        let clock: Clock =
            bytemuck::pod_read_unaligned(&control[CLOCK_OFFSET as usize..HISTORY_OFFSET as usize]);
        let words: &[u32] = bytemuck::cast_slice(&control[HISTORY_OFFSET as usize..]);
        let before = frames.len();
        for (j, rec) in words.chunks_exact(8).take(clock.step as usize).enumerate() {
            let step_dt = dt.unwrap_or(f32::from_bits(rec[0]) as f64);
            self.core.took_step(step_dt);
            self.pairs += rec[1] as u64;
            self.images = rec[4];
            if rec[2] != 0 {
                return Err(SimError::Diverged(self.diverged(rec[2], rec[3])));
            }
            let values = if rec[5] != 0 {
                // The image buffer overflowed in this step's neighbours stage (the batch
                // stopped there): grow it and build the neighbours of this state again.
                if let Err(e) = self.rebuild_neighbours() {
                    self.check_device()?;
                    return Err(SimError::Diverged(Divergence {
                        step: self.core.steps,
                        time: self.core.time,
                        location: "mirror walls".into(),
                        cause: format!("sph-gpu ran out of image buffer: {e}"),
                    }));
                }
                self.check_device()?;
                self.cached.take().map(|c| c.1).unwrap_or_default()
            } else if probe_bytes > 0 {
                let at = (probe_bytes * j as u64) as usize;
                let slot = &data[1][at..at + probe_bytes as usize];
                self.decode_samples(slot, self.probes.len())
            } else {
                Vec::new()
            };
            frames.push(ProbeFrame {
                time: self.core.time,
                values,
            });
        }
        if frames.len() > before {
            let values = frames[frames.len() - 1].values.clone();
            self.cached = Some((self.core.steps, values));
        }
        if clock.halt == halt::COLLAPSED {
            return Err(self.collapsed(clock.collapsed as f64));
        }
        Ok(())
    }

    /// The device's fault, as the step's error.
    pub(super) fn check_device(&self) -> Result<(), SimError> {
        match self.fault() {
            Some(f) => Err(SimError::Device(f)),
            None => Ok(()),
        }
    }
}
