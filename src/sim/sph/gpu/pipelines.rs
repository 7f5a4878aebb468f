//! The SPH kernels compiled for one device: bind group layouts and one compute pipeline per
//! entry of `KERNELS`, built the first time a run on that device asks for them and shared by
//! every later run on it (`Gpu::pipelines`). On Mesa's lavapipe compiling them was 99 % of a
//! small run's set-up (0.26 s of the first `sph-pulse-1d` run's in one `sphonic serve`, 0.002 s
//! left for the second's); hardware drivers are not measured yet.

use super::{KERNELS, shader_source};
use std::time::Instant;

/// Storage bindings 1..=18 of group 0 (binding 0 is the uniform `Params`): the buffers
/// common.wgsl declares.
pub const STORAGE_BINDINGS: u32 = 18;

/// Bind groups a kernel file's pipelines have: group 0 (parameters and buffers) for all,
/// and group 1 (binding 0: the indirect dispatch sizes, storage) for stage `control`,
/// which writes them.
pub fn groups_of(stem: &str) -> u32 {
    if stem == "control" { 2 } else { 1 }
}

/// What every run on a device binds its buffers to and dispatches.
pub struct Pipelines {
    /// Group 0 of every kernel: the parameters (uniform) and the storage buffers.
    pub layout: wgpu::BindGroupLayout,
    /// Group 1 of stage `control` alone: the indirect dispatch sizes.
    pub args_layout: wgpu::BindGroupLayout,
    /// One per entry of `KERNELS`, in its order.
    pub kernels: Vec<wgpu::ComputePipeline>,
    /// Wall time building them took, s.
    pub build_seconds: f64,
}

impl Pipelines {
    /// Compiles every kernel for `dev`.
    pub fn build(dev: &wgpu::Device) -> Pipelines {
        let started = Instant::now();
        let mut entries = vec![wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }];
        entries.extend((1..=STORAGE_BINDINGS).map(storage_entry));
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sph"),
            entries: &entries,
        });
        let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sph"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let args_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sph-args"),
            entries: &[storage_entry(0)],
        });
        let control_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sph-control"),
            bind_group_layouts: &[Some(&layout), Some(&args_layout)],
            immediate_size: 0,
        });
        let kernels = KERNELS
            .iter()
            .map(|(stem, entry, src)| {
                let pipeline_layout = match groups_of(stem) {
                    2 => &control_layout,
                    _ => &pipeline_layout,
                };
                let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(stem),
                    source: wgpu::ShaderSource::Wgsl(shader_source(src).into()),
                });
                dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(pipeline_layout),
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                })
            })
            .collect();
        let build_seconds = started.elapsed().as_secs_f64();
        tracing::debug!(build_seconds, "sph-gpu: kernels compiled");
        Pipelines {
            layout,
            args_layout,
            kernels,
            build_seconds,
        }
    }
}

/// A read-write storage buffer at `binding`, for compute.
fn storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: false },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}
