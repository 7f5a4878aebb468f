//! Recording sph-gpu's stages into a compute pass: each stage of the scene's plan as its
//! kernels' dispatches (indirect where the sizes live on the device), and the timestamp
//! queries around them for `sphonic bench`.

use super::*;

impl GpuSph {
    /// Records one kernel over `items` invocations; `next` picks the parameters of the state
    /// after the leapfrog (else those of the state before it).
    pub(super) fn dispatch(
        &self,
        pass: &mut wgpu::ComputePass,
        kernel: usize,
        items: u32,
        next: bool,
    ) {
        let (x, y) = groups(items);
        pass.set_pipeline(&self.pipelines.kernels[kernel].pipeline);
        pass.set_bind_group(0, &self.bind[kernel][next as usize], &[]);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Records one kernel of a step, its workgroup counts read from the `args` buffer (zero
    /// once a batch has stopped).
    pub(super) fn launch(
        &self,
        pass: &mut wgpu::ComputePass,
        kernel: usize,
        size: usize,
        next: bool,
    ) {
        let state = if next { state::NEXT } else { state::NOW };
        self.launch_in(pass, kernel, size, state);
    }

    /// `launch` with the parameters of any `state` (the staggered pass reads `state::HALF`).
    pub(super) fn launch_in(
        &self,
        pass: &mut wgpu::ComputePass,
        kernel: usize,
        size: usize,
        state: u32,
    ) {
        pass.set_pipeline(&self.pipelines.kernels[kernel].pipeline);
        pass.set_bind_group(0, &self.bind[kernel][state as usize], &[]);
        pass.dispatch_workgroups_indirect(&self.buf.args, 12 * size as u64);
    }

    /// Records stage `control`'s `kernel` (one invocation), the only one that writes `args`.
    pub(super) fn control(&self, pass: &mut wgpu::ComputePass, kernel: usize) {
        pass.set_pipeline(&self.pipelines.kernels[kernel].pipeline);
        pass.set_bind_group(0, &self.bind[kernel][1], &[]);
        pass.set_bind_group(1, &self.control_bind, &[]);
        pass.dispatch_workgroups(1, 1, 1);
        pass.set_bind_group(1, None, &[]);
    }

    /// The workgroup counts of a running step, per `size`.
    pub(super) fn run_args(&self) -> [u32; 3 * size::COUNT] {
        let items = (self.n + self.p.image_capacity as usize) as u32;
        let counts = [
            groups(self.n_fluid as u32),
            groups(self.n as u32),
            groups(items),
            groups(self.cells),
            (1, 1),
            groups(self.probes.len() as u32),
        ];
        let mut args = [1u32; 3 * size::COUNT];
        for (k, (x, y)) in counts.into_iter().enumerate() {
            args[3 * k] = x;
            args[3 * k + 1] = y;
        }
        args
    }

    /// Records stage `neighbours` (images, cells, prefix sum, counting sort, each cell put in
    /// particle order) and the probe
    /// samples of the new state, all with the "next" parameters.
    pub(super) fn record_neighbours_and_probes(&self, pass: &mut wgpu::ComputePass) {
        self.record_neighbours(pass);
        self.record_probes(pass);
    }

    /// Records stage `neighbours` alone.
    pub(super) fn record_neighbours(&self, pass: &mut wgpu::ComputePass) {
        self.timed(pass, Stage::Neighbours, |pass| {
            self.launch(pass, 0, size::FLUID, true);
            self.launch(pass, 1, size::ITEMS, true);
            self.launch(pass, 2, size::CELLS, true);
            self.launch(pass, 3, size::ONE_GROUP, true);
            self.launch(pass, 4, size::CELLS, true);
            self.launch(pass, 5, size::ITEMS, true);
            self.launch(pass, entry::ORDER_CELLS, size::CELLS, true);
        });
    }

    /// Records the probe samples of the new state.
    pub(super) fn record_probes(&self, pass: &mut wgpu::ComputePass) {
        if !self.probes.is_empty() {
            self.timed(pass, Stage::Probes, |pass| {
                self.launch(pass, entry::SAMPLE, size::PROBES, true)
            });
        }
    }

    /// Records `stage` of the scene's plan. Stage `walls` runs only where there are Adami
    /// wall particles (images read their sources' values), `health` inside `leapfrog`, and
    /// `leapfrog` after stage `clock` has set the step's dt and kick.
    pub(super) fn record(&self, pass: &mut wgpu::ComputePass, stage: Stage) {
        if !self.records(stage) {
            return;
        }
        let kernel = match stage {
            Stage::Density => (entry::DENSITY, size::FLUID, false),
            Stage::Walls => (entry::WALLS, size::ALL, false),
            Stage::Interactions => (entry::INTERACTIONS, size::ALL, false),
            Stage::TimeStep => (entry::TIME_STEP, size::FLUID, false),
            Stage::Leapfrog => {
                self.control(pass, entry::CLOCK);
                (entry::LEAPFROG, size::ALL, true)
            }
            Stage::Neighbours => return self.record_neighbours(pass),
            Stage::Staggered => return self.record_staggered(pass),
            // After `staggered`: ρ and e are final for the step (the leapfrog's dt).
            Stage::Sponge => (entry::SPONGE, size::FLUID, true),
            Stage::Probes => return self.record_probes(pass),
            Stage::Health => return,
        };
        let (entry, size, next) = kernel;
        self.timed(pass, stage, |pass| self.launch(pass, entry, size, next));
    }

    /// Records the staggered integrator's second pass over the drifted state (after stage
    /// `neighbours`): Adami walls and interactions with the half-step velocity, then stage
    /// `staggered` advances ρ and e to t + dt (as `SphSolver::step` on the CPU).
    pub(super) fn record_staggered(&self, pass: &mut wgpu::ComputePass) {
        self.timed(pass, Stage::Staggered, |pass| {
            if self.adami {
                self.launch_in(pass, entry::WALLS, size::ALL, state::HALF);
            }
            self.launch_in(pass, entry::INTERACTIONS, size::ALL, state::HALF);
            self.launch_in(pass, entry::STAGGERED, size::ALL, state::HALF);
        });
    }

    /// Records `f` between the timestamps of `stage` (when timing is on).
    pub(super) fn timed(
        &self,
        pass: &mut wgpu::ComputePass,
        stage: Stage,
        f: impl FnOnce(&mut wgpu::ComputePass),
    ) {
        let Some(t) = &self.timing else {
            return f(pass);
        };
        let k = timed_index(stage);
        pass.write_timestamp(&t.set, 2 * k);
        f(pass);
        pass.write_timestamp(&t.set, 2 * k + 1);
    }

    /// Turns on timestamp queries around each stage (for `sphonic bench`: each step then
    /// waits for one more readback). False when the adapter has no timestamps inside
    /// compute passes.
    pub fn enable_stage_timing(&mut self) -> bool {
        if !self.gpu.has_stage_timestamps() {
            return false;
        }
        let count = 2 * TIMED_STAGES.len() as u32;
        let dev = &self.gpu.device;
        self.timing = Some(Timing {
            set: dev.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stages"),
                ty: wgpu::QueryType::Timestamp,
                count,
            }),
            resolve: dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("stage timestamps"),
                size: 8 * count as u64,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            period_ns: self.gpu.queue.get_timestamp_period() as f64,
            ns: [0.0; TIMED_STAGES.len()],
            steps: 0,
        });
        true
    }

    /// Milliseconds per step in each stage the steps since `enable_stage_timing` ran
    /// (stages a scene never runs are left out); empty when timing is off.
    pub fn stage_ms_per_step(&self) -> Vec<(&'static str, f64)> {
        let Some(t) = &self.timing else {
            return Vec::new();
        };
        let ran = self.stages_run();
        (0..TIMED_STAGES.len())
            .filter(|&k| ran[k] && t.steps > 0)
            .map(|k| (TIMED_STAGES[k].name(), t.ns[k] * 1e-6 / t.steps as f64))
            .collect()
    }

    /// Which of `TIMED_STAGES` a step of this scene records (`record`).
    pub(super) fn stages_run(&self) -> [bool; TIMED_STAGES.len()] {
        TIMED_STAGES.map(|stage| self.records(stage))
    }

    /// Whether a step records anything for `stage`: the plan has it, and here it has work
    /// (walls only with Adami wall particles, probes only with probes; health runs inside
    /// `leapfrog`).
    pub(super) fn records(&self, stage: Stage) -> bool {
        self.core.plan.has(stage)
            && match stage {
                Stage::Walls => self.adami,
                Stage::Probes => !self.probes.is_empty(),
                Stage::Health => false,
                _ => true,
            }
    }

    /// Adds the step's stage timestamps to the sums.
    pub(super) fn read_timestamps(&mut self) {
        let Some(t) = &self.timing else { return };
        let count = 2 * TIMED_STAGES.len() as u32;
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("timestamps"),
            });
        enc.resolve_query_set(&t.set, 0..count, &t.resolve, 0);
        let data = self.finish_and_read("timestamps", enc, &[(&t.resolve, 8 * count as u64)]);
        let ticks: &[u64] = bytemuck::cast_slice(&data[0]);
        let ran = self.stages_run();
        let Some(t) = &mut self.timing else { return };
        for k in 0..TIMED_STAGES.len() {
            if ran[k] {
                let (a, b) = (ticks[2 * k], ticks[2 * k + 1]);
                t.ns[k] += b.saturating_sub(a) as f64 * t.period_ns;
            }
        }
        t.steps += 1;
    }
}
