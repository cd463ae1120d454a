//! The Vulkan instance and the one `Context` (device, compute queue, memory
//! allocator) every GPU object holds by `Arc`. Follows ash's examples: one
//! owner, destroyed in reverse order of creation, waiting for idle first.
//!
//! Validation (`--validate`, `FLOWMC_VALIDATION=1`, always on in tests) loads
//! VK_LAYER_KHRONOS_validation with synchronization validation and installs a
//! debug messenger that logs every message and counts errors and warnings in a
//! [`ValidationLog`] shared by `Arc`, so a test can assert on it even after the
//! device is gone (leaked objects are reported when the device is destroyed).

use std::ffi::{CStr, CString, c_void};
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use super::device::{self, Backend, BackendRequest, Choice, DeviceInfo, RQ_EXTENSIONS};
use super::error::{GpuError, GpuResult};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";
/// Messages kept verbatim in a [`ValidationLog`]; the rest are only counted.
const KEPT_MESSAGES: usize = 64;

/// Counts and keeps what the debug messenger reported.
#[derive(Debug, Default)]
pub struct ValidationLog {
    errors: AtomicU64,
    warnings: AtomicU64,
    messages: Mutex<Vec<String>>,
}

impl ValidationLog {
    pub fn errors(&self) -> u64 {
        self.errors.load(Ordering::SeqCst)
    }
    /// The first messages (errors and warnings), verbatim.
    pub fn messages(&self) -> Vec<String> {
        self.messages.lock().map(|m| m.clone()).unwrap_or_default()
    }
    /// One line for the user: how many errors, and the first one.
    pub fn summary(&self) -> Option<String> {
        let n = self.errors();
        (n > 0).then(|| {
            let first = self.messages().into_iter().find(|m| m.starts_with("error")).unwrap_or_default();
            format!("{n} Vulkan validation error(s); first: {first}")
        })
    }
    fn record(
        &self,
        severity: vk::DebugUtilsMessageSeverityFlagsEXT,
        types: vk::DebugUtilsMessageTypeFlagsEXT,
        text: String,
    ) {
        // The loader's own (GENERAL) messages, e.g. about other drivers' broken
        // manifests, are not validation results: logged for -vv only.
        if !types
            .intersects(vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE)
        {
            log::debug!("vulkan: {text}");
            return;
        }
        let kind = if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
            self.errors.fetch_add(1, Ordering::SeqCst);
            log::error!("vulkan: {text}");
            "error"
        } else if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::WARNING) {
            self.warnings.fetch_add(1, Ordering::SeqCst);
            log::warn!("vulkan: {text}");
            "warning"
        } else {
            log::debug!("vulkan: {text}");
            return;
        };
        if let Ok(mut m) = self.messages.lock()
            && m.len() < KEPT_MESSAGES
        {
            m.push(format!("{kind}: {text}"));
        }
    }
}

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: `user` is the `ValidationLog` that `Instance` keeps alive until the
    // messenger is destroyed; `data` and its strings are valid for this call.
    unsafe {
        if user.is_null() || data.is_null() {
            return vk::FALSE;
        }
        let log = &*(user as *const ValidationLog);
        let msg = if (*data).p_message.is_null() {
            String::new()
        } else {
            CStr::from_ptr((*data).p_message).to_string_lossy().into_owned()
        };
        log.record(severity, types, msg);
    }
    vk::FALSE
}

/// Options for creating a [`Context`]; the CLI fills them from flags.
#[derive(Clone, Debug)]
pub struct ContextOptions {
    pub validation: bool,
    /// `--device`: index, UUID or name substring.
    pub device: Option<String>,
    pub backend: BackendRequest,
    /// The longest the host waits for one submission.
    pub submit_timeout: Duration,
}

impl Default for ContextOptions {
    fn default() -> Self {
        ContextOptions {
            validation: std::env::var("FLOWMC_VALIDATION").is_ok_and(|v| v == "1"),
            device: None,
            backend: BackendRequest::Auto,
            submit_timeout: Duration::from_secs(300),
        }
    }
}

/// The Vulkan loader, instance and (with validation) debug messenger.
pub struct Instance {
    pub(crate) entry: ash::Entry,
    pub(crate) raw: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    has_debug_utils: bool,
    validation: Arc<ValidationLog>,
    validation_enabled: bool,
}

impl Instance {
    /// Loads the Vulkan loader (`FLOWMC_VULKAN_LIBRARY` overrides its path) and
    /// creates a Vulkan 1.3 instance.
    pub fn new(validation: bool) -> GpuResult<Instance> {
        // SAFETY: loading the system's Vulkan loader; its initialisation has no
        // preconditions beyond being a real loader library.
        let entry = unsafe {
            match std::env::var_os("FLOWMC_VULKAN_LIBRARY") {
                Some(path) => ash::Entry::load_from(&path),
                None => ash::Entry::load(),
            }
        }
        .map_err(|e| GpuError::NoLoader(e.to_string()))?;

        // SAFETY: plain queries on a loaded entry.
        let (layers, exts) = unsafe {
            (
                entry.enumerate_instance_layer_properties().unwrap_or_default(),
                entry.enumerate_instance_extension_properties(None).unwrap_or_default(),
            )
        };
        let has_layer = layers.iter().any(|l| l.layer_name_as_c_str() == Ok(VALIDATION_LAYER));
        let has_debug_utils = exts.iter().any(|e| e.extension_name_as_c_str() == Ok(ash::ext::debug_utils::NAME));
        if validation && !has_layer {
            return Err(GpuError::ValidationLayerMissing);
        }
        if validation && !has_debug_utils {
            return Err(GpuError::Internal("VK_EXT_debug_utils is missing, needed to report validation errors".into()));
        }

        let app_name = c"flowmc";
        let app = vk::ApplicationInfo::default()
            .application_name(app_name)
            .application_version(vk::make_api_version(0, 0, 1, 0))
            .engine_name(app_name)
            .api_version(vk::API_VERSION_1_3);
        let layer_ptrs = if validation { vec![VALIDATION_LAYER.as_ptr()] } else { vec![] };
        let ext_ptrs = if has_debug_utils { vec![ash::ext::debug_utils::NAME.as_ptr()] } else { vec![] };
        let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
        let log = Arc::new(ValidationLog::default());
        let messenger_info = || {
            vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(
                    vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                        | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                        | vk::DebugUtilsMessageSeverityFlagsEXT::INFO,
                )
                .message_type(
                    vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                        | vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                )
                .pfn_user_callback(Some(debug_callback))
                .user_data(Arc::as_ptr(&log) as *mut c_void)
        };
        // One copy is chained into instance creation (so creation and
        // destruction are covered), a fresh one makes the real messenger.
        let mut chained_messenger = messenger_info();
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layer_ptrs)
            .enabled_extension_names(&ext_ptrs);
        if validation {
            // Chained here too, so instance creation and destruction are covered.
            info = info.push_next(&mut features).push_next(&mut chained_messenger);
        }
        // SAFETY: every pointer in `info` outlives the call.
        let raw = unsafe { entry.create_instance(&info, None) }.map_err(|result| match result {
            vk::Result::ERROR_INCOMPATIBLE_DRIVER => GpuError::NoDevice,
            result => GpuError::Vk { what: "vkCreateInstance".into(), result },
        })?;

        let debug = if validation {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &raw);
            // SAFETY: `log` is kept in `Self` and outlives the messenger (destroyed in Drop).
            let messenger = unsafe { loader.create_debug_utils_messenger(&messenger_info(), None) };
            match messenger {
                Ok(m) => Some((loader, m)),
                Err(result) => {
                    // SAFETY: nothing was created from the instance yet.
                    unsafe { raw.destroy_instance(None) };
                    return Err(GpuError::Vk { what: "vkCreateDebugUtilsMessengerEXT".into(), result });
                }
            }
        } else {
            None
        };
        Ok(Instance { entry, raw, debug, has_debug_utils, validation: log, validation_enabled: validation })
    }

    /// Every physical device, in the loader's order.
    pub fn devices(&self) -> GpuResult<Vec<(vk::PhysicalDevice, DeviceInfo)>> {
        // SAFETY: plain queries on a live instance.
        let physical =
            unsafe { self.raw.enumerate_physical_devices() }.map_err(GpuError::vk("vkEnumeratePhysicalDevices"))?;
        Ok(physical
            .into_iter()
            .enumerate()
            // SAFETY: each handle comes from this instance (Vulkan 1.3).
            .map(|(i, p)| (p, unsafe { device::query_device(&self.raw, p, i) }))
            .collect())
    }

    /// The device and backend that a render with these options would use.
    pub fn choose(&self, devices: &[DeviceInfo], options: &ContextOptions) -> GpuResult<Choice> {
        let (index, device_reason) = device::select_device(devices, options.device.as_deref())?;
        let (backend, backend_reason) = device::choose_backend(&devices[index], options.backend)?;
        Ok(Choice {
            device_index: index,
            device_name: devices[index].name.clone(),
            device_reason,
            backend,
            backend_reason,
        })
    }

    pub fn validation(&self) -> &Arc<ValidationLog> {
        &self.validation
    }

    pub fn validation_enabled(&self) -> bool {
        self.validation_enabled
    }

    /// The loader's instance-level Vulkan version, as "major.minor.patch".
    pub fn version(&self) -> String {
        // SAFETY: a plain query on a loaded entry.
        match unsafe { self.entry.try_enumerate_instance_version() } {
            Ok(Some(v)) => {
                format!("{}.{}.{}", vk::api_version_major(v), vk::api_version_minor(v), vk::api_version_patch(v))
            }
            _ => "1.0.0".into(),
        }
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: every child object (device, messenger) is destroyed before the
        // instance; Context destroys its device before its Instance field drops.
        unsafe {
            if let Some((loader, messenger)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(messenger, None);
            }
            self.raw.destroy_instance(None);
        }
    }
}

/// The device, its compute queue and memory allocator. Shared by `Arc`; every
/// GPU object holds one, so the context outlives them all.
pub struct Context {
    pub(crate) device: ash::Device,
    pub(crate) queue: Mutex<vk::Queue>,
    pub(crate) queue_family: u32,
    pub(crate) allocator: ManuallyDrop<Mutex<Allocator>>,
    pub(crate) debug_device: Option<ash::ext::debug_utils::Device>,
    pub(crate) accel: Option<ash::khr::acceleration_structure::Device>,
    /// minAccelerationStructureScratchOffsetAlignment (rq backend).
    pub(crate) scratch_alignment: u64,
    pub(crate) submit_timeout: Duration,
    /// Set when a submission timed out: the device may still be busy, so Drop
    /// must not wait for it (or free what it may still use).
    pub(crate) lost: AtomicBool,
    info: DeviceInfo,
    choice: Choice,
    // Dropped by hand in `Drop::drop`, after the device is destroyed.
    instance: ManuallyDrop<Instance>,
}

impl Context {
    /// Creates the instance, picks the device and backend, and creates the device.
    pub fn new(options: &ContextOptions) -> GpuResult<Arc<Context>> {
        let instance = Instance::new(options.validation)?;
        let devices = instance.devices()?;
        let infos: Vec<DeviceInfo> = devices.iter().map(|(_, d)| d.clone()).collect();
        let choice = instance.choose(&infos, options)?;
        let (physical, info) = devices[choice.device_index].clone();
        let queue_family =
            info.compute_queue_family.ok_or_else(|| GpuError::Internal("chosen device has no compute queue".into()))?;
        let rq = choice.backend == Backend::Rq;

        let mut ext_ptrs: Vec<*const std::ffi::c_char> = Vec::new();
        if rq {
            ext_ptrs.extend(RQ_EXTENSIONS.iter().map(|e| e.as_ptr()));
        }
        let priorities = [1.0f32];
        let queue_info =
            [vk::DeviceQueueCreateInfo::default().queue_family_index(queue_family).queue_priorities(&priorities)];
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default()
            .buffer_device_address(info.buffer_device_address)
            .scalar_block_layout(true)
            .host_query_reset(true);
        let mut fas = vk::PhysicalDeviceAccelerationStructureFeaturesKHR::default().acceleration_structure(true);
        let mut frq = vk::PhysicalDeviceRayQueryFeaturesKHR::default().ray_query(true);
        let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12);
        if rq {
            f2 = f2.push_next(&mut fas).push_next(&mut frq);
        }
        let create = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queue_info)
            .enabled_extension_names(&ext_ptrs)
            .push_next(&mut f2);
        // SAFETY: `physical` belongs to `instance`; all pointers outlive the call.
        let device = unsafe { instance.raw.create_device(physical, &create, None) }
            .map_err(GpuError::vk(format!("vkCreateDevice on '{}'", info.name)))?;
        // SAFETY: the family was created with one queue.
        let queue = unsafe { device.get_device_queue(queue_family, 0) };

        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.raw.clone(),
            device: device.clone(),
            physical_device: physical,
            debug_settings: Default::default(),
            buffer_device_address: info.buffer_device_address,
            allocation_sizes: Default::default(),
        });
        let allocator = match allocator {
            Ok(a) => a,
            Err(source) => {
                // SAFETY: nothing was created from the device yet.
                unsafe { device.destroy_device(None) };
                return Err(GpuError::Alloc { what: "the allocator".into(), source });
            }
        };
        let debug_device = instance.has_debug_utils.then(|| ash::ext::debug_utils::Device::new(&instance.raw, &device));
        let accel = rq.then(|| ash::khr::acceleration_structure::Device::new(&instance.raw, &device));
        let mut scratch_alignment = 256;
        if rq {
            let mut asp = vk::PhysicalDeviceAccelerationStructurePropertiesKHR::default();
            let mut p2 = vk::PhysicalDeviceProperties2::default().push_next(&mut asp);
            // SAFETY: `physical` belongs to `instance`; the chain outlives the call.
            unsafe { instance.raw.get_physical_device_properties2(physical, &mut p2) };
            scratch_alignment = u64::from(asp.min_acceleration_structure_scratch_offset_alignment.max(1));
        }
        log::info!(
            "device {} '{}' ({}), backend {} ({})",
            info.index,
            info.name,
            choice.device_reason,
            choice.backend,
            choice.backend_reason
        );
        let ctx = Context {
            device,
            queue: Mutex::new(queue),
            queue_family,
            allocator: ManuallyDrop::new(Mutex::new(allocator)),
            debug_device,
            accel,
            scratch_alignment,
            submit_timeout: options.submit_timeout,
            lost: AtomicBool::new(false),
            info,
            choice,
            instance: ManuallyDrop::new(instance),
        };
        ctx.set_name(ctx.queue_raw(), "compute queue");
        Ok(Arc::new(ctx))
    }

    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }
    pub fn choice(&self) -> &Choice {
        &self.choice
    }
    pub fn backend(&self) -> Backend {
        self.choice.backend
    }
    pub fn validation(&self) -> &Arc<ValidationLog> {
        self.instance.validation()
    }
    pub fn validation_enabled(&self) -> bool {
        self.instance.validation_enabled()
    }
    pub fn submit_timeout(&self) -> Duration {
        self.submit_timeout
    }

    /// Device memory flowmc holds now: bytes in live allocations, and the
    /// capacity of the memory blocks they come from.
    pub fn memory_in_use(&self) -> [u64; 2] {
        let a = self.allocator.lock().unwrap_or_else(|p| p.into_inner());
        let r = a.generate_report();
        [r.total_allocated_bytes, r.total_capacity_bytes]
    }

    fn queue_raw(&self) -> vk::Queue {
        *self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Gives a Vulkan object a debug name (shown in validation messages).
    pub(crate) fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        let Some(d) = &self.debug_device else { return };
        let Ok(name) = CString::new(name.replace('\0', " ")) else { return };
        let info = vk::DebugUtilsObjectNameInfoEXT::default().object_handle(handle).object_name(&name);
        // SAFETY: `handle` is a live object of this device.
        let _ = unsafe { d.set_debug_utils_object_name(&info) };
    }

    /// Makes one deliberate, harmless validation error (a buffer with no usage
    /// flags), so a test can show that the layer really is active.
    #[cfg(feature = "test-hooks")]
    pub fn provoke_validation_error(&self) {
        let info = vk::BufferCreateInfo::default().size(16).usage(vk::BufferUsageFlags::empty());
        // SAFETY: an invalid-usage buffer is reported by the layer; lavapipe and
        // other drivers create it anyway, and it is destroyed straight away.
        unsafe {
            if let Ok(b) = self.device.create_buffer(&info, None) {
                self.device.destroy_buffer(b, None);
            }
        }
    }
}

impl Context {
    /// Creates a buffer and never destroys it, so a test can show that the
    /// validation layer reports leaked objects when the device is destroyed.
    #[cfg(feature = "test-hooks")]
    pub fn leak_buffer_for_test(&self) {
        let info = vk::BufferCreateInfo::default().size(16).usage(vk::BufferUsageFlags::STORAGE_BUFFER);
        // SAFETY: a valid create info; the handle is dropped on purpose.
        let _ = unsafe { self.device.create_buffer(&info, None) };
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        if self.lost.load(Ordering::SeqCst) {
            // The GPU may still use what it was given; leaking beats a hang or a fault.
            log::error!("the device timed out earlier: skipping its orderly destruction");
            return;
        }
        // SAFETY: all objects created from the device hold an `Arc<Context>`, so
        // they are gone by now; wait for idle, then destroy in reverse order.
        unsafe {
            let _ = self.device.device_wait_idle();
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            ManuallyDrop::drop(&mut self.instance);
        }
    }
}
