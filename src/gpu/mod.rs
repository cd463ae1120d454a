//! Everything that touches Vulkan (with `render/`): the context, device choice,
//! buffers, compute pipelines, command submission. `unsafe` lives here only,
//! each block with a `// SAFETY:` line.

pub mod accel;
pub mod buffer;
pub mod bvh;
pub mod command;
pub mod context;
pub mod device;
pub mod error;
pub mod pipeline;
pub mod queries;
pub mod shaders;
pub mod shared;

pub use buffer::{Buffer, MemoryKind};
pub use command::{Bind, Recorder, SubmitReport, Timing, groups_1d};
pub use context::{Context, ContextOptions, Instance, ValidationLog};
pub use device::{Backend, BackendRequest, Choice, DeviceInfo};
pub use error::{GpuError, GpuResult};
pub use pipeline::{BindingKind, ComputePipeline};
