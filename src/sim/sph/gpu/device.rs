//! Getting a GPU: adapter choice and the device, in one place (STYLE.md "GPU code").
//!
//! `SPHONIC_ADAPTER=<part of a name>` picks an adapter by name. Otherwise the best hardware
//! adapter wins (discrete, integrated, virtual); a software adapter (Mesa's lavapipe) is
//! taken only when asked for by backend name (`sph-gpu`), never by `auto`.
//!
//! `shared` keeps one device for the whole process (the service's GPU worker, a study, the
//! command line), so the kernels compiled for it (`Gpu::pipelines`) serve every run on it;
//! `acquire` opens a device of its own.

use super::pipelines::Pipelines;
use std::sync::{Arc, Mutex, OnceLock};

/// What `sphonic bench` times stages with, requested where the adapter has it.
const STAGE_TIMESTAMPS: wgpu::Features =
    wgpu::Features::TIMESTAMP_QUERY.union(wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES);

/// A device to run kernels on. Clones are the same device, with the same fault and the
/// same compiled kernels.
#[derive(Clone)]
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// The first error the device reported outside an error scope (a validation error, out
    /// of memory, the device lost): from then on nothing it computes can be trusted.
    fault: Arc<Mutex<Option<String>>>,
    /// The SPH kernels compiled for this device, once.
    pipelines: Arc<OnceLock<Arc<Pipelines>>>,
}

impl Gpu {
    /// The SPH kernels for this device, and whether an earlier run had compiled them
    /// already (false: this call compiled them).
    pub fn pipelines(&self) -> (Arc<Pipelines>, bool) {
        let mut compiled = false;
        let p = self.pipelines.get_or_init(|| {
            compiled = true;
            Arc::new(Pipelines::build(&self.device))
        });
        (p.clone(), !compiled)
    }

    /// The device's first fault, if it had one.
    pub fn fault(&self) -> Option<String> {
        self.fault
            .lock()
            .map_or_else(|e| e.into_inner().clone(), |f| f.clone())
    }

    /// Whether kernels can be timed inside a compute pass (timestamp queries).
    pub fn has_stage_timestamps(&self) -> bool {
        self.device.features().contains(STAGE_TIMESTAMPS)
    }

    /// Records a fault found outside the device's callbacks (a readback that failed).
    pub fn report_fault(&self, what: String) {
        record_fault(&self.fault, what);
    }

    /// "NAME (Vulkan, driver DRIVER INFO)", for the run record.
    pub fn describe(&self) -> String {
        describe(&self.info)
    }

    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }
}

pub fn describe(info: &wgpu::AdapterInfo) -> String {
    let driver = [info.driver.as_str(), info.driver_info.as_str()]
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    if driver.is_empty() {
        format!("{} ({:?})", info.name, info.backend)
    } else {
        format!("{} ({:?}, driver {driver})", info.name, info.backend)
    }
}

/// Why no device could be had.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found{0} (on Linux, install a Vulkan driver: mesa-vulkan-drivers gives the software adapter lavapipe)"
    )]
    NoAdapter(String),
    #[error("no adapter named like SPHONIC_ADAPTER={wanted:?}; adapters here: {found}")]
    NoSuchAdapter { wanted: String, found: String },
    #[error("only a software adapter ({0}) is available; ask for it with --backend sph-gpu")]
    SoftwareOnly(String),
    #[error("the adapter refused a device: {0}")]
    Device(String),
}

fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// Every adapter wgpu finds here.
pub fn adapters() -> Vec<wgpu::Adapter> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
}

/// Picks an adapter and opens a device with everything the adapter allows (the default
/// limits' 8 storage buffers per stage are too few for the SPH kernels).
pub fn acquire(allow_software: bool) -> Result<Gpu, GpuError> {
    let mut all = adapters();
    if all.is_empty() {
        return Err(GpuError::NoAdapter(String::new()));
    }
    all.sort_by_key(|a| rank(a.get_info().device_type));
    let adapter = match std::env::var("SPHONIC_ADAPTER") {
        Ok(wanted) if !wanted.is_empty() => {
            let w = wanted.to_lowercase();
            let names: Vec<String> = all.iter().map(|a| describe(&a.get_info())).collect();
            let i = all
                .iter()
                .position(|a| a.get_info().name.to_lowercase().contains(&w))
                .ok_or(GpuError::NoSuchAdapter {
                    wanted,
                    found: names.join("; "),
                })?;
            all.swap_remove(i)
        }
        _ => {
            let best = all.remove(0);
            if best.get_info().device_type == wgpu::DeviceType::Cpu && !allow_software {
                return Err(GpuError::SoftwareOnly(describe(&best.get_info())));
            }
            best
        }
    };
    let limits = adapter.limits();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("sphonic"),
        required_features: adapter.features() & STAGE_TIMESTAMPS,
        required_limits: limits.clone(),
        ..Default::default()
    }))
    .map_err(|e| GpuError::Device(e.to_string()))?;
    // wgpu's default handler panics; a run instead ends as failed, keeping what it recorded.
    let fault: Arc<Mutex<Option<String>>> = Arc::default();
    let f = fault.clone();
    device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
        record_fault(&f, e.to_string())
    }));
    let f = fault.clone();
    device.set_device_lost_callback(move |reason, message| {
        record_fault(&f, format!("the device was lost ({reason:?}): {message}"))
    });
    Ok(Gpu {
        device,
        queue,
        info: adapter.get_info(),
        limits,
        fault,
        pipelines: Arc::default(),
    })
}

/// The process's device: the one an earlier call opened while it has no fault (and is a
/// hardware one, unless `allow_software`), else a new one from `acquire`, kept for later
/// calls. Runs on it share its compiled kernels; a fault (a lost device, an error it
/// reported) retires it, so a later run gets a fresh device.
pub fn shared(allow_software: bool) -> Result<Gpu, GpuError> {
    static SHARED: Mutex<Option<Gpu>> = Mutex::new(None);
    let mut held = SHARED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(g) = held.as_ref()
        && g.fault().is_none()
        && (allow_software || !g.is_software())
    {
        return Ok(g.clone());
    }
    let g = acquire(allow_software)?;
    *held = Some(g.clone());
    Ok(g)
}

/// Keeps the first fault.
fn record_fault(fault: &Mutex<Option<String>>, what: String) {
    let mut f = fault.lock().unwrap_or_else(|e| e.into_inner());
    f.get_or_insert(what);
}

/// Whether a hardware (not software) adapter is present, for `--backend auto`.
pub fn hardware_present() -> bool {
    adapters()
        .iter()
        .any(|a| a.get_info().device_type != wgpu::DeviceType::Cpu)
}
