//! Everything that touches Vulkan (with `render/`): the context, device choice,
//! buffers, compute pipelines, command submission. `unsafe` lives here only,
//! each block with a `// SAFETY:` line.

pub mod accel;
pub mod buffer;
pub mod command;
pub mod context;
pub mod device;
pub mod error;
pub mod pipeline;
pub mod queries;
pub mod shaders;
/// The host copies of the shader structs (plain data, no Vulkan; see
/// `crate::shared`), here too, where the passes look for them.
pub use crate::shared;

pub use buffer::{Buffer, MemoryKind};
pub use command::{Bind, Recorder, SubmitReport, Timing, groups_1d};
pub use context::{Context, ContextOptions, Instance, ValidationLog};
pub use device::{Backend, BackendRequest, Choice, DeviceInfo};
pub use error::{GpuError, GpuResult};
pub use pipeline::{BindingKind, ComputePipeline};
