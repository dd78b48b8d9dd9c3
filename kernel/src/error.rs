//! The kernel's one error type. Hot loops never return it: everything is
//! validated when a volume, transfer function or camera is built.
use std::path::PathBuf;

/// Errors from building scenes and reading or writing files.
#[derive(Debug, thiserror::Error)]
pub enum KernelError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {msg}")]
    BadFile { path: PathBuf, msg: String },
    #[error("bad volume: {0}")]
    BadVolume(String),
    #[error("bad transfer function: {0}")]
    BadTransfer(String),
    #[error("bad camera: {0}")]
    BadCamera(String),
    #[error("bad render parameter: {0}")]
    BadParam(String),
    #[error("unknown dataset '{0}' (built-ins: {list})", list = crate::datasets::NAMES.join(", "))]
    UnknownDataset(String),
}

/// Result with [`KernelError`].
pub type Result<T> = std::result::Result<T, KernelError>;

impl KernelError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        KernelError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn bad_file(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        KernelError::BadFile {
            path: path.into(),
            msg: msg.into(),
        }
    }
}
