//! Writing outputs: every file ivr writes goes to a temporary name beside
//! its destination and is renamed, so a failed run never leaves a
//! half-written file (`kernel::image::write_atomic`).
use crate::{DriverError, Result};
use serde::Serialize;

/// Writes a serializable value as pretty JSON, atomically.
pub fn write_json<T: Serialize>(path: &std::path::Path, v: &T) -> Result<()> {
    let s = serde_json::to_string_pretty(v).map_err(|e| DriverError::Usage(e.to_string()))?;
    kernel::image::write_atomic(path, s.as_bytes())?;
    Ok(())
}
