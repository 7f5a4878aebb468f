//! The SPH kernels compiled for one device: one compute pipeline per entry of `KERNELS`,
//! each with a bind group layout of its own that holds only the buffers that kernel uses,
//! read-only where nothing in its file writes them. They are built the first time a run on
//! that device asks for them and shared by every later run on it (`Gpu::pipelines`). On
//! Mesa's lavapipe compiling them was 99 % of a small run's set-up (0.26 s of the first
//! `sph-pulse-1d` run's in one `sphonic serve`, 0.002 s left for the second's); hardware
//! drivers are not measured yet.
//!
//! common.wgsl declares every buffer `read_write` once; `kernel_source` reads each kernel
//! with naga, finds the bindings its entry point uses and which of them its file writes,
//! and declares the others `read` in that kernel's text (a buffer with atomics stays
//! `read_write`: WGSL has no read-only atomics).

use super::{KERNELS, shader_source};
use std::time::Instant;

/// Storage bindings 1..=20 of group 0 (binding 0 is the uniform `Params`): the buffers
/// common.wgsl declares.
pub const STORAGE_BINDINGS: u32 = 20;

/// Bind groups a kernel file's pipelines have: group 0 (parameters and buffers) for all,
/// and group 1 (binding 0: the indirect dispatch sizes, storage) for stage `control`,
/// which writes them.
pub fn groups_of(stem: &str) -> u32 {
    if stem == "control" { 2 } else { 1 }
}

/// How a kernel binds one entry of group 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Binding 0, the parameters.
    Uniform,
    ReadOnly,
    ReadWrite,
}

/// One kernel's WGSL as compiled, and the entries of group 0 its entry point binds.
#[derive(Debug, Clone)]
pub struct KernelSource {
    pub text: String,
    /// (binding, access), by binding.
    pub bindings: Vec<(u32, Access)>,
}

/// The source of `KERNELS[k]`: the file's text with the storage buffers its entry point
/// only reads declared `read`, and the group 0 bindings that entry point uses.
///
/// # Panics
/// When the kernel does not parse or validate (the shader tests catch that first).
pub fn kernel_source(k: usize) -> KernelSource {
    let (stem, entry, src) = KERNELS[k];
    let mut text = shader_source(src);
    let module = naga::front::wgsl::parse_str(&text)
        .unwrap_or_else(|e| panic!("{stem}.wgsl: {}", e.emit_to_string(&text)));
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{stem}.wgsl: {}", e.emit_to_string(&text)));
    let index = module
        .entry_points
        .iter()
        .position(|e| e.name == entry)
        .unwrap_or_else(|| panic!("{stem}.wgsl has no entry point {entry}"));
    // What anything in the file writes: a global declared `read` must be written nowhere
    // in the module, not only in this entry point.
    let mut functions: Vec<&naga::valid::FunctionInfo> = (0..module.entry_points.len())
        .map(|i| info.get_entry_point(i))
        .collect();
    functions.extend(module.functions.iter().map(|(h, _)| &info[h]));
    let uses = info.get_entry_point(index);
    let mut bindings = Vec::new();
    for (handle, global) in module.global_variables.iter() {
        let Some(b) = &global.binding else { continue };
        if b.group != 0 || uses[handle].is_empty() {
            continue;
        }
        let access = match global.space {
            naga::AddressSpace::Uniform => Access::Uniform,
            _ => {
                let written = functions
                    .iter()
                    .any(|f| f[handle].contains(naga::valid::GlobalUse::WRITE));
                if written || has_atomics(&module, global.ty) {
                    Access::ReadWrite
                } else {
                    Access::ReadOnly
                }
            }
        };
        if access == Access::ReadOnly {
            let declared = format!("@binding({}) var<storage, read_write>", b.binding);
            assert!(
                text.contains(&declared),
                "{stem}.wgsl: binding {} is not declared as `{declared}`",
                b.binding
            );
            text = text.replace(
                &declared,
                &format!("@binding({}) var<storage, read>", b.binding),
            );
        }
        bindings.push((b.binding, access));
    }
    bindings.sort_by_key(|(b, _)| *b);
    KernelSource { text, bindings }
}

/// Whether type `ty` holds an atomic anywhere.
fn has_atomics(module: &naga::Module, ty: naga::Handle<naga::Type>) -> bool {
    match &module.types[ty].inner {
        naga::TypeInner::Atomic(_) => true,
        naga::TypeInner::Array { base, .. } | naga::TypeInner::BindingArray { base, .. } => {
            has_atomics(module, *base)
        }
        naga::TypeInner::Struct { members, .. } => {
            members.iter().any(|m| has_atomics(module, m.ty))
        }
        _ => false,
    }
}

/// One kernel compiled for a device, with the layout of its group 0.
pub struct Kernel {
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
    /// The entries of that layout: (binding, access).
    pub bindings: Vec<(u32, Access)>,
}

/// What every run on a device binds its buffers to and dispatches.
pub struct Pipelines {
    /// Group 1 of stage `control` alone: the indirect dispatch sizes.
    pub args_layout: wgpu::BindGroupLayout,
    /// One per entry of `KERNELS`, in its order.
    pub kernels: Vec<Kernel>,
    /// Wall time building them took, s.
    pub build_seconds: f64,
}

impl Pipelines {
    /// Compiles every kernel for `dev`.
    pub fn build(dev: &wgpu::Device) -> Pipelines {
        let started = Instant::now();
        let args_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sph-args"),
            entries: &[layout_entry(0, Access::ReadWrite)],
        });
        let kernels = (0..KERNELS.len())
            .map(|k| {
                let (stem, entry, _) = KERNELS[k];
                let source = kernel_source(k);
                let entries: Vec<_> = source
                    .bindings
                    .iter()
                    .map(|&(b, access)| layout_entry(b, access))
                    .collect();
                let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                    label: Some(entry),
                    entries: &entries,
                });
                let groups = match groups_of(stem) {
                    2 => vec![Some(&layout), Some(&args_layout)],
                    _ => vec![Some(&layout)],
                };
                let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some(entry),
                    bind_group_layouts: &groups,
                    immediate_size: 0,
                });
                let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(stem),
                    source: wgpu::ShaderSource::Wgsl(source.text.into()),
                });
                let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(&pipeline_layout),
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                });
                Kernel {
                    pipeline,
                    layout,
                    bindings: source.bindings,
                }
            })
            .collect();
        let build_seconds = started.elapsed().as_secs_f64();
        tracing::debug!(build_seconds, "sph-gpu: kernels compiled");
        Pipelines {
            args_layout,
            kernels,
            build_seconds,
        }
    }
}

/// A layout entry at `binding`, for compute.
fn layout_entry(binding: u32, access: Access) -> wgpu::BindGroupLayoutEntry {
    let ty = match access {
        Access::Uniform => wgpu::BufferBindingType::Uniform,
        Access::ReadOnly => wgpu::BufferBindingType::Storage { read_only: true },
        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
    };
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}
