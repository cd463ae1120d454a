//! The GPU layer's error type. Every Vulkan call that can fail returns one of
//! these, carrying what was being done (and the debug name of the object), so
//! the user sees one line such as
//! `vkAllocateMemory for buffer 'wos.accum': ERROR_OUT_OF_DEVICE_MEMORY`.

use ash::vk;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no Vulkan loader found ({0}); install it with `sudo bash ci/setup` (Debian package libvulkan1)")]
    NoLoader(String),
    #[error(
        "no Vulkan device found; install a driver (`sudo bash ci/setup` installs Mesa's lavapipe), or check VK_ICD_FILENAMES"
    )]
    NoDevice,
    #[error(
        "the Vulkan validation layer VK_LAYER_KHRONOS_validation is not installed; install it with `sudo bash ci/setup` (Debian package vulkan-validationlayers)"
    )]
    ValidationLayerMissing,
    /// A bad `--device` value: bad input, exit 2.
    #[error("--device {selector:?}: {problem}")]
    DeviceSelect { selector: String, problem: String },
    /// `--backend rq` on a device without ray queries: bad input, exit 2.
    #[error("--backend rq: device {index} '{device}' cannot use ray queries ({missing}); use --backend bvh or auto")]
    BackendUnsupported { index: usize, device: String, missing: String },
    #[error("{what}: {result}")]
    Vk { what: String, result: vk::Result },
    #[error("allocating memory for {what}: {source}")]
    Alloc { what: String, source: gpu_allocator::AllocationError },
    #[error("{what}: the GPU did not finish within {seconds:.0} s (see --timeout); the device may be hung")]
    Timeout { what: String, seconds: f64 },
    #[error("{0}")]
    Limit(String),
    #[error("internal error: {0}")]
    Internal(String),
}

impl GpuError {
    pub(crate) fn vk(what: impl Into<String>) -> impl FnOnce(vk::Result) -> GpuError {
        let what = what.into();
        move |result| GpuError::Vk { what, result }
    }

    /// True when the error comes from what the user asked for (exit 2), not
    /// from the device or from flowmc itself (exit 1).
    /// The device is gone or hung: later work needs a new context.
    pub fn is_device_lost(&self) -> bool {
        matches!(self, GpuError::Timeout { .. } | GpuError::Vk { result: vk::Result::ERROR_DEVICE_LOST, .. })
    }

    pub fn is_user_error(&self) -> bool {
        matches!(self, GpuError::DeviceSelect { .. } | GpuError::BackendUnsupported { .. } | GpuError::Limit(_))
    }
}

pub type GpuResult<T> = Result<T, GpuError>;
