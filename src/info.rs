//! `flowmc info`: every Vulkan device with what flowmc needs to know about it,
//! then the device and backend `render` would use, and why.

use serde::Serialize;

use crate::gpu::{Choice, ContextOptions, DeviceInfo, GpuResult, Instance};

#[derive(Debug, Serialize)]
pub struct InfoReport {
    pub flowmc_version: &'static str,
    /// The loader's instance version.
    pub vulkan_instance_version: String,
    pub validation: bool,
    pub devices: Vec<DeviceInfo>,
    pub chosen: Choice,
    /// Entry points compiled into this binary (each in rq and bvh variants).
    pub shaders: Vec<&'static str>,
}

/// Gathers the report; fails like `render` would for the same options.
pub fn gather(options: &ContextOptions) -> GpuResult<(InfoReport, Instance)> {
    let instance = Instance::new(options.validation)?;
    let version = instance.version();
    let devices: Vec<DeviceInfo> = instance.devices()?.into_iter().map(|(_, d)| d).collect();
    let chosen = instance.choose(&devices, options)?;
    let mut shaders: Vec<_> = crate::gpu::shaders::SHADERS.iter().map(|s| s.name).collect();
    shaders.dedup();
    let report = InfoReport {
        flowmc_version: env!("CARGO_PKG_VERSION"),
        vulkan_instance_version: version,
        validation: options.validation,
        devices,
        chosen,
        shaders,
    };
    Ok((report, instance))
}

fn mib(bytes: u64) -> String {
    format!("{:.0} MiB", bytes as f64 / (1024.0 * 1024.0))
}

impl InfoReport {
    /// The human-readable form.
    pub fn to_text(&self) -> String {
        let yes = |b: bool| if b { "yes" } else { "no" };
        let mut s = format!(
            "flowmc {}  (Vulkan instance {}, validation {})\n",
            self.flowmc_version,
            self.vulkan_instance_version,
            if self.validation { "on" } else { "off" }
        );
        for d in &self.devices {
            s += &format!("\ndevice {}: {}\n", d.index, d.name);
            s += &format!("  type             {}\n", d.device_type);
            s += &format!("  driver           {} ({}), {}\n", d.driver_name, d.driver_id, d.driver_info);
            s += &format!("  Vulkan           {}\n", d.api_version);
            s += &format!("  UUID             {}\n", d.uuid);
            s += &format!(
                "  ray query        {}   acceleration structure {}   buffer device address {}\n",
                yes(d.ray_query),
                yes(d.acceleration_structure),
                yes(d.buffer_device_address)
            );
            if !d.missing_for_rq.is_empty() {
                s += &format!("  rq backend needs {}\n", d.missing_for_rq.join(", "));
            }
            s += &format!("  subgroup size    {}\n", d.subgroup_size);
            s += &format!(
                "  workgroup        size {:?}, {} invocations, count {:?}\n",
                d.max_compute_workgroup_size, d.max_compute_workgroup_invocations, d.max_compute_workgroup_count
            );
            s += &format!(
                "  push constants   {} bytes; storage buffer range {}\n",
                d.max_push_constants_size,
                mib(d.max_storage_buffer_range as u64)
            );
            match d.timestamp_period_ns {
                Some(p) => s += &format!("  timestamps       {p} ns per tick\n"),
                None => s += "  timestamps       none on the compute queue\n",
            }
            let heaps: Vec<String> = d
                .memory_heaps
                .iter()
                .map(|h| format!("{}{}", mib(h.size_bytes), if h.device_local { " (device-local)" } else { "" }))
                .collect();
            s += &format!("  memory heaps     {}\n", heaps.join(", "));
        }
        let c = &self.chosen;
        s += &format!("\nrender would use: device {} '{}' ({})\n", c.device_index, c.device_name, c.device_reason);
        s += &format!("backend: {} ({})\n", c.backend, c.backend_reason);
        s
    }
}
