//! The wgpu context: adapter discovery and choice, device creation, and the adapter summary
//! the CLI and metadata show.

use crate::error::{Error, Result};

/// What an adapter is, in words.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AdapterSummary {
    /// Adapter name as the driver reports it.
    pub name: String,
    /// Backend (Vulkan, Metal, Dx12, Gl).
    pub backend: String,
    /// Device type (DiscreteGpu, IntegratedGpu, Cpu, ...).
    pub device_type: String,
    /// Driver and its version as it reports them (lavapipe: "llvmpipe, Mesa 25.0.7 ..."):
    /// the same adapter name hides drivers of different speed.
    pub driver: String,
    /// A software rasteriser (llvmpipe/lavapipe, SwiftShader, WARP): buffers live in host memory.
    pub is_software: bool,
    /// The limits that matter here: max storage binding, workgroups per dimension, max buffer.
    pub limits: String,
}

impl AdapterSummary {
    /// A line for the user where the driver is known to run this integrator slowly: llvmpipe of
    /// Mesa 22 or older runs every branch of the shader masked (README: Which lavapipe).
    pub fn driver_hint(&self) -> Option<String> {
        let rest = self.driver.split("Mesa ").nth(1)?;
        let major: u32 = rest.split('.').next()?.parse().ok()?;
        (self.driver.contains("llvmpipe") && major <= 22).then(|| {
            format!(
                "lavapipe of Mesa {major} runs every branch of the shader for every SIMD group; \
                 Mesa 25's (Debian: bookworm-backports) skips those no lane takes and runs \
                 sweeps/bench.toml 1.8x faster, rows bit-identical (README: Which lavapipe)"
            )
        })
    }
}

/// The instance, configured from the environment (`WGPU_BACKEND` and friends).
///
/// The flags are a release build's in every build: with wgpu's debug-build default (`DEBUG`),
/// naga writes the source line of every statement into the SPIR-V, looking each up by a scan of
/// the shader's text, which made pipeline creation in the test profile several times slower.
/// `WGPU_DEBUG=1` and `WGPU_VALIDATION=1` still turn debugging on.
pub(crate) fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.flags = wgpu::InstanceFlags::VALIDATION_INDIRECT_CALL;
    wgpu::Instance::new(desc.with_env())
}

/// Every adapter the instance can see, best first (hardware before software).
pub(crate) fn adapters(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    let mut v = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    v.sort_by_key(|a| rank(&a.get_info()));
    v
}

fn rank(info: &wgpu::AdapterInfo) -> u8 {
    if is_software(info) {
        return 9;
    }
    match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 9,
    }
}

fn is_software(info: &wgpu::AdapterInfo) -> bool {
    let n = info.name.to_lowercase();
    info.device_type == wgpu::DeviceType::Cpu
        || ["llvmpipe", "lavapipe", "swiftshader", "warp", "softpipe"]
            .iter()
            .any(|s| n.contains(s))
}

/// Summary of one adapter.
pub(crate) fn summarize(a: &wgpu::Adapter) -> AdapterSummary {
    let info = a.get_info();
    let l = a.limits();
    AdapterSummary {
        name: info.name.clone(),
        backend: format!("{:?}", info.backend),
        device_type: format!("{:?}", info.device_type),
        driver: [info.driver.as_str(), info.driver_info.as_str()]
            .iter()
            .filter(|s| !s.is_empty())
            .copied()
            .collect::<Vec<_>>()
            .join(", "),
        is_software: is_software(&info),
        limits: format!(
            "max_storage_buffer_binding_size={} max_compute_workgroups_per_dimension={} max_buffer_size={}",
            l.max_storage_buffer_binding_size, l.max_compute_workgroups_per_dimension, l.max_buffer_size
        ),
    }
}

/// Every adapter, best first.
pub fn list_adapters() -> Vec<AdapterSummary> {
    adapters(&instance()).iter().map(summarize).collect()
}

/// Pick an adapter: a case-insensitive substring of its name, or the best one.
pub(crate) fn choose(instance: &wgpu::Instance, want: Option<&str>) -> Result<wgpu::Adapter> {
    let all = adapters(instance);
    if all.is_empty() {
        return Err(Error::Run(
            "no GPU adapter found (on Linux without a GPU install mesa-vulkan-drivers for lavapipe)".into(),
        ));
    }
    let found = || {
        all.iter()
            .map(|a| format!("{:?}", a.get_info().name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match want {
        None => Ok(all[0].clone()),
        Some(w) => {
            let w_l = w.to_lowercase();
            all.iter()
                .find(|a| a.get_info().name.to_lowercase().contains(&w_l))
                .cloned()
                .ok_or_else(|| {
                    Error::Run(format!("no GPU adapter matches {w:?}; found {}", found()))
                })
        }
    }
}

/// A device with the adapter's own limits (the largest storage bindings it allows).
pub(crate) fn device(adapter: &wgpu::Adapter) -> Result<(wgpu::Device, wgpu::Queue)> {
    let desc = wgpu::DeviceDescriptor {
        label: Some("vibrosweep.device"),
        required_features: wgpu::Features::empty(),
        required_limits: adapter.limits(),
        experimental_features: wgpu::ExperimentalFeatures::disabled(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: wgpu::Trace::Off,
    };
    pollster::block_on(adapter.request_device(&desc))
        .map_err(|e| Error::Run(format!("GPU device on {:?}: {e}", adapter.get_info().name)))
}

/// The adapter a name picks (`choose`), its summary, and a device on it: what the backend runs
/// on, and what benches/naive_kernel.rs runs its yardstick kernel on.
pub fn open(want: Option<&str>) -> Result<(AdapterSummary, wgpu::Device, wgpu::Queue)> {
    let a = choose(&instance(), want)?;
    let (device, queue) = device(&a)?;
    Ok((summarize(&a), device, queue))
}

#[cfg(test)]
mod tests {
    use super::AdapterSummary;

    fn summary(driver: &str) -> AdapterSummary {
        AdapterSummary {
            name: "llvmpipe (LLVM 15.0.6, 256 bits)".into(),
            backend: "Vulkan".into(),
            device_type: "Cpu".into(),
            driver: driver.into(),
            is_software: true,
            limits: String::new(),
        }
    }

    #[test]
    fn slow_lavapipe_is_named() {
        let old = summary("llvmpipe, Mesa 22.3.6 (LLVM 15.0.6)");
        let hint = old.driver_hint().expect("Mesa 22.3 is the slow one");
        assert!(hint.contains("Mesa 22") && hint.contains("bookworm-backports"));
        for driver in [
            "llvmpipe, Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)",
            "4.5 (Core Profile) Mesa 25.0.7",
            "NVIDIA, 550.54.14",
            "",
        ] {
            assert_eq!(summary(driver).driver_hint(), None, "{driver}");
        }
    }
}
