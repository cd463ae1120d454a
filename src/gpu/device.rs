//! What flowmc knows about each Vulkan device (for `flowmc info` and for
//! choosing one), the `--device` selector, and the backend choice
//! (`--backend auto|rq|bvh`, docs/architecture.md "GPU backends").
//!
//! The choice logic works on plain [`DeviceInfo`] values so it is unit tested
//! without a GPU; [`query_device`] fills them from Vulkan.

use std::ffi::CStr;

use ash::vk;
use serde::Serialize;

use super::error::{GpuError, GpuResult};

/// Extensions the `rq` backend needs (docs/architecture.md "Lavapipe and shaderc").
pub const RQ_EXTENSIONS: [&CStr; 3] =
    [ash::khr::acceleration_structure::NAME, ash::khr::ray_query::NAME, ash::khr::deferred_host_operations::NAME];

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MemoryHeap {
    pub size_bytes: u64,
    pub device_local: bool,
}

/// Everything `flowmc info` reports about one device.
#[derive(Clone, Debug, Serialize)]
pub struct DeviceInfo {
    pub index: usize,
    pub name: String,
    /// "discrete", "integrated", "virtual", "cpu" or "other".
    pub device_type: String,
    pub vendor_id: u32,
    pub device_id: u32,
    pub driver_id: String,
    pub driver_name: String,
    pub driver_info: String,
    pub api_version: String,
    #[serde(skip)]
    pub api_version_raw: u32,
    pub uuid: String,
    pub ray_query: bool,
    pub acceleration_structure: bool,
    pub buffer_device_address: bool,
    /// Extensions of [`RQ_EXTENSIONS`] (or features) the device lacks.
    pub missing_for_rq: Vec<String>,
    pub subgroup_size: u32,
    pub max_compute_workgroup_size: [u32; 3],
    pub max_compute_workgroup_invocations: u32,
    pub max_compute_workgroup_count: [u32; 3],
    pub max_push_constants_size: u32,
    pub max_storage_buffer_range: u32,
    pub compute_queue_family: Option<u32>,
    /// Nanoseconds per timestamp tick; `None` if the compute queue has no timestamps.
    pub timestamp_period_ns: Option<f32>,
    pub memory_heaps: Vec<MemoryHeap>,
}

impl DeviceInfo {
    /// Lower is preferred: discrete > integrated > virtual > CPU > other.
    fn type_rank(&self) -> u32 {
        match self.device_type.as_str() {
            "discrete" => 0,
            "integrated" => 1,
            "virtual" => 2,
            "cpu" => 3,
            _ => 4,
        }
    }

    pub fn is_cpu(&self) -> bool {
        self.device_type == "cpu"
    }

    /// Whether flowmc can run on it at all (Vulkan 1.2 with bufferDeviceAddress,
    /// through which every geometry query reads its scene, and a compute queue).
    pub fn usable(&self) -> Result<(), String> {
        if vk::api_version_major(self.api_version_raw) == 1 && vk::api_version_minor(self.api_version_raw) < 2 {
            return Err(format!("Vulkan {} is older than the 1.2 flowmc needs", self.api_version));
        }
        if !self.buffer_device_address {
            return Err("no bufferDeviceAddress feature".into());
        }
        if self.compute_queue_family.is_none() {
            return Err("no compute queue".into());
        }
        Ok(())
    }
}

/// `--backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendRequest {
    /// rq on GPUs with ray queries, bvh on CPU devices or without ray queries.
    #[default]
    Auto,
    /// Ray queries (VK_KHR_ray_query); an error where the device lacks them.
    Rq,
    /// Compute-shader BVH traversal; works on every device.
    Bvh,
}

/// The geometry-query backend in use: selects the SPIR-V variant of every shader.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    Rq,
    Bvh,
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Backend::Rq => "rq",
            Backend::Bvh => "bvh",
        })
    }
}

/// The device and backend a render would use, and why.
#[derive(Clone, Debug, Serialize)]
pub struct Choice {
    pub device_index: usize,
    pub device_name: String,
    pub device_reason: String,
    pub backend: Backend,
    pub backend_reason: String,
}

/// Picks a device: `selector` is an index, a UUID (with or without dashes) or a
/// case-insensitive substring of the name; without one, the best usable device
/// by type (discrete > integrated > virtual > CPU), lowest index first.
pub fn select_device(devices: &[DeviceInfo], selector: Option<&str>) -> GpuResult<(usize, String)> {
    if devices.is_empty() {
        return Err(GpuError::NoDevice);
    }
    let Some(sel) = selector.map(str::trim) else {
        let best = devices.iter().filter(|d| d.usable().is_ok()).min_by_key(|d| (d.type_rank(), d.index)).ok_or_else(
            || GpuError::DeviceSelect {
                selector: String::new(),
                problem: format!(
                    "no usable device: {}",
                    devices
                        .iter()
                        .map(|d| format!("{} '{}': {}", d.index, d.name, d.usable().unwrap_err()))
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
            },
        )?;
        return Ok((best.index, format!("the best of {} device(s) by type ({})", devices.len(), best.device_type)));
    };
    let err = |problem: String| GpuError::DeviceSelect { selector: sel.to_owned(), problem };
    let list = || devices.iter().map(|d| format!("{}: {}", d.index, d.name)).collect::<Vec<_>>().join(", ");
    let found = if let Ok(i) = sel.parse::<usize>() {
        if i >= devices.len() {
            return Err(err(format!("no device with index {i} (devices: {})", list())));
        }
        (i, "selected by index with --device".to_owned())
    } else {
        let norm = |s: &str| s.to_ascii_lowercase().replace('-', "");
        if let Some(d) = devices.iter().find(|d| norm(&d.uuid) == norm(sel)) {
            (d.index, "selected by UUID with --device".to_owned())
        } else {
            let needle = sel.to_lowercase();
            let hits: Vec<_> = devices.iter().filter(|d| d.name.to_lowercase().contains(&needle)).collect();
            match hits.as_slice() {
                [] => return Err(err(format!("matches no device index, UUID or name (devices: {})", list()))),
                [d] => (d.index, "selected by name with --device".to_owned()),
                _ => {
                    return Err(err(format!(
                        "matches {} devices ({}); use an index or UUID",
                        hits.len(),
                        hits.iter().map(|d| format!("{}: {}", d.index, d.name)).collect::<Vec<_>>().join(", ")
                    )));
                }
            }
        }
    };
    devices[found.0].usable().map_err(err)?;
    Ok(found)
}

/// The backend for `device` under `request`, with the reason in words.
pub fn choose_backend(device: &DeviceInfo, request: BackendRequest) -> GpuResult<(Backend, String)> {
    let rq_ok = device.missing_for_rq.is_empty();
    match request {
        BackendRequest::Bvh => Ok((Backend::Bvh, "requested with --backend bvh".into())),
        BackendRequest::Rq if rq_ok => Ok((Backend::Rq, "requested with --backend rq".into())),
        BackendRequest::Rq => Err(GpuError::BackendUnsupported {
            index: device.index,
            device: device.name.clone(),
            missing: format!("missing {}", device.missing_for_rq.join(", ")),
        }),
        BackendRequest::Auto if !rq_ok => Ok((
            Backend::Bvh,
            format!("auto: the device has no ray queries (missing {})", device.missing_for_rq.join(", ")),
        )),
        BackendRequest::Auto if device.is_cpu() => Ok((
            Backend::Bvh,
            "auto: CPU device; on lavapipe the compute BVH answered distance queries 7x and shadow rays 1.8x \
             faster than its ray queries, closest-hit rays about as fast (flowmc bench queries); \
             --backend rq forces ray queries"
                .into(),
        )),
        BackendRequest::Auto => Ok((Backend::Rq, "auto: GPU with ray queries".into())),
    }
}

/// Reads one physical device's properties, features and limits.
///
/// # Safety
/// `physical` must come from `instance`, which must be a Vulkan 1.1+ instance.
pub(crate) unsafe fn query_device(instance: &ash::Instance, physical: vk::PhysicalDevice, index: usize) -> DeviceInfo {
    // SAFETY: the caller guarantees `physical` belongs to `instance`; every
    // pointer chained below lives until the call returns.
    unsafe {
        let base = instance.get_physical_device_properties(physical);
        let api = base.api_version;
        let is_12 = vk::api_version_major(api) > 1 || vk::api_version_minor(api) >= 2;

        let exts: Vec<String> = instance
            .enumerate_device_extension_properties(physical)
            .unwrap_or_default()
            .iter()
            .filter_map(|e| e.extension_name_as_c_str().ok().map(|s| s.to_string_lossy().into_owned()))
            .collect();
        let has = |n: &CStr| exts.iter().any(|e| e.as_str() == n.to_string_lossy());

        let mut v11 = vk::PhysicalDeviceVulkan11Properties::default();
        let mut v12 = vk::PhysicalDeviceVulkan12Properties::default();
        let mut id = vk::PhysicalDeviceIDProperties::default();
        let (subgroup_size, uuid, driver_id, driver_name, driver_info);
        if is_12 {
            let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut v11).push_next(&mut v12);
            instance.get_physical_device_properties2(physical, &mut props2);
            subgroup_size = v11.subgroup_size;
            uuid = v11.device_uuid;
            driver_id = format!("{:?}", v12.driver_id);
            driver_name = v12.driver_name_as_c_str().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            driver_info = v12.driver_info_as_c_str().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        } else {
            let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut id);
            instance.get_physical_device_properties2(physical, &mut props2);
            subgroup_size = 0;
            uuid = id.device_uuid;
            driver_id = String::new();
            driver_name = String::new();
            driver_info = String::new();
        }

        let mut missing = Vec::new();
        for n in RQ_EXTENSIONS {
            if !has(n) {
                missing.push(n.to_string_lossy().into_owned());
            }
        }
        let (mut bda, mut accel, mut rayq) = (false, false, false);
        if is_12 {
            let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
            let mut fas = vk::PhysicalDeviceAccelerationStructureFeaturesKHR::default();
            let mut frq = vk::PhysicalDeviceRayQueryFeaturesKHR::default();
            let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12);
            if missing.is_empty() {
                f2 = f2.push_next(&mut fas).push_next(&mut frq);
            }
            instance.get_physical_device_features2(physical, &mut f2);
            bda = f12.buffer_device_address == vk::TRUE;
            accel = fas.acceleration_structure == vk::TRUE;
            rayq = frq.ray_query == vk::TRUE;
        }
        if missing.is_empty() {
            if !accel {
                missing.push("accelerationStructure feature".into());
            }
            if !rayq {
                missing.push("rayQuery feature".into());
            }
        }
        if !bda {
            missing.push("bufferDeviceAddress feature".into());
        }

        let families = instance.get_physical_device_queue_family_properties(physical);
        // Prefer a compute-only family (async compute on discrete GPUs), else any with compute.
        let compute = families
            .iter()
            .position(|f| {
                f.queue_flags.contains(vk::QueueFlags::COMPUTE) && !f.queue_flags.contains(vk::QueueFlags::GRAPHICS)
            })
            .or_else(|| families.iter().position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE)))
            .map(|i| i as u32);
        let timestamps = compute.is_some_and(|i| families[i as usize].timestamp_valid_bits > 0);

        let mem = instance.get_physical_device_memory_properties(physical);
        let heaps = mem
            .memory_heaps_as_slice()
            .iter()
            .map(|h| MemoryHeap {
                size_bytes: h.size,
                device_local: h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL),
            })
            .collect();

        let l = &base.limits;
        DeviceInfo {
            index,
            name: base.device_name_as_c_str().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
            device_type: match base.device_type {
                vk::PhysicalDeviceType::DISCRETE_GPU => "discrete",
                vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated",
                vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual",
                vk::PhysicalDeviceType::CPU => "cpu",
                _ => "other",
            }
            .into(),
            vendor_id: base.vendor_id,
            device_id: base.device_id,
            driver_id,
            driver_name,
            driver_info,
            api_version: format!(
                "{}.{}.{}",
                vk::api_version_major(api),
                vk::api_version_minor(api),
                vk::api_version_patch(api)
            ),
            api_version_raw: api,
            uuid: format_uuid(&uuid),
            ray_query: rayq,
            acceleration_structure: accel,
            buffer_device_address: bda,
            missing_for_rq: missing,
            subgroup_size,
            max_compute_workgroup_size: l.max_compute_work_group_size,
            max_compute_workgroup_invocations: l.max_compute_work_group_invocations,
            max_compute_workgroup_count: l.max_compute_work_group_count,
            max_push_constants_size: l.max_push_constants_size,
            max_storage_buffer_range: l.max_storage_buffer_range,
            compute_queue_family: compute,
            timestamp_period_ns: timestamps.then_some(l.timestamp_period),
            memory_heaps: heaps,
        }
    }
}

fn format_uuid(u: &[u8; 16]) -> String {
    let h: String = u.iter().map(|b| format!("{b:02x}")).collect();
    format!("{}-{}-{}-{}-{}", &h[0..8], &h[8..12], &h[12..16], &h[16..20], &h[20..32])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev(index: usize, name: &str, ty: &str, rq: bool) -> DeviceInfo {
        DeviceInfo {
            index,
            name: name.into(),
            device_type: ty.into(),
            vendor_id: 0,
            device_id: 0,
            driver_id: String::new(),
            driver_name: String::new(),
            driver_info: String::new(),
            api_version: "1.3.0".into(),
            api_version_raw: vk::make_api_version(0, 1, 3, 0),
            uuid: format!("0000000{index}-0000-0000-0000-000000000000"),
            ray_query: rq,
            acceleration_structure: rq,
            buffer_device_address: true,
            missing_for_rq: if rq { vec![] } else { vec!["VK_KHR_ray_query".into()] },
            subgroup_size: 32,
            max_compute_workgroup_size: [1024, 1024, 64],
            max_compute_workgroup_invocations: 1024,
            max_compute_workgroup_count: [65535; 3],
            max_push_constants_size: 128,
            max_storage_buffer_range: u32::MAX,
            compute_queue_family: Some(0),
            timestamp_period_ns: Some(1.0),
            memory_heaps: vec![],
        }
    }

    #[test]
    fn default_prefers_discrete_then_integrated_then_cpu() {
        let devs = [
            dev(0, "llvmpipe", "cpu", true),
            dev(1, "Intel", "integrated", false),
            dev(2, "NVIDIA H100", "discrete", true),
        ];
        assert_eq!(select_device(&devs, None).unwrap().0, 2);
        assert_eq!(select_device(&devs[..2], None).unwrap().0, 1);
        assert_eq!(select_device(&devs[..1], None).unwrap().0, 0);
    }

    #[test]
    fn default_skips_unusable_devices() {
        let mut old = dev(0, "old", "discrete", false);
        old.api_version_raw = vk::make_api_version(0, 1, 1, 0);
        old.api_version = "1.1.0".into();
        let devs = [old, dev(1, "llvmpipe", "cpu", true)];
        assert_eq!(select_device(&devs, None).unwrap().0, 1);
        let e = select_device(&devs, Some("0")).unwrap_err().to_string();
        assert!(e.contains("older than the 1.2"), "{e}");
    }

    #[test]
    fn selector_by_index_uuid_and_name() {
        let devs = [dev(0, "llvmpipe (LLVM 15)", "cpu", true), dev(1, "NVIDIA H100", "discrete", true)];
        assert_eq!(select_device(&devs, Some("0")).unwrap().0, 0);
        assert_eq!(select_device(&devs, Some("00000001000000000000000000000000")).unwrap().0, 1);
        assert_eq!(select_device(&devs, Some("00000001-0000-0000-0000-000000000000")).unwrap().0, 1);
        assert_eq!(select_device(&devs, Some("h100")).unwrap().0, 1);
        assert_eq!(select_device(&devs, Some("LLVMPIPE")).unwrap().0, 0);
        for bad in ["7", "radeon"] {
            let e = select_device(&devs, Some(bad)).unwrap_err();
            assert!(e.is_user_error());
            assert!(e.to_string().starts_with(&format!("--device \"{bad}\"")), "{e}");
        }
        let twins = [dev(0, "GPU A", "discrete", true), dev(1, "GPU B", "discrete", true)];
        assert!(select_device(&twins, Some("gpu")).unwrap_err().to_string().contains("matches 2 devices"));
        assert!(matches!(select_device(&[], None), Err(GpuError::NoDevice)));
    }

    #[test]
    fn backend_auto_rq_bvh() {
        let gpu = dev(0, "NVIDIA", "discrete", true);
        let cpu = dev(1, "llvmpipe", "cpu", true);
        let old = dev(2, "old", "discrete", false);
        assert_eq!(choose_backend(&gpu, BackendRequest::Auto).unwrap().0, Backend::Rq);
        assert_eq!(choose_backend(&cpu, BackendRequest::Auto).unwrap().0, Backend::Bvh);
        assert!(choose_backend(&cpu, BackendRequest::Auto).unwrap().1.contains("CPU device"));
        assert_eq!(choose_backend(&old, BackendRequest::Auto).unwrap().0, Backend::Bvh);
        assert!(choose_backend(&old, BackendRequest::Auto).unwrap().1.contains("VK_KHR_ray_query"));
        assert_eq!(choose_backend(&cpu, BackendRequest::Rq).unwrap().0, Backend::Rq);
        assert_eq!(choose_backend(&gpu, BackendRequest::Bvh).unwrap().0, Backend::Bvh);
        let e = choose_backend(&old, BackendRequest::Rq).unwrap_err();
        assert!(e.is_user_error() && e.to_string().contains("VK_KHR_ray_query"), "{e}");
    }
}
