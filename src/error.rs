//! The library's top-level error, and the exit code each kind maps to:
//! 2 for bad input (files, flags, scene keys, output paths), 1 for device or
//! internal failures (docs/architecture.md "House rules").

use crate::gpu::GpuError;
use crate::output::OutputError;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Output(#[from] OutputError),
    /// Bad input: the message names the file, key or flag.
    #[error("{0}")]
    Input(String),
    /// The validation layer reported errors (with --validate).
    #[error("{0}")]
    Validation(String),
    /// A failure of flowmc itself (a report that cannot be serialized, a
    /// method asked for a pass it does not have).
    #[error("internal error: {0}")]
    Internal(String),
}

impl Error {
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Gpu(e) if e.is_user_error() => 2,
            Error::Gpu(_) | Error::Validation(_) | Error::Internal(_) => 1,
            Error::Output(OutputError::Encode { .. }) => 1,
            Error::Output(_) | Error::Input(_) => 2,
        }
    }
}
