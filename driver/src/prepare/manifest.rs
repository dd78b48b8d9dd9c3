//! The manifest of a prepared directory: which rank file holds which
//! rank's share (Garcia & Shen 2002, 3.2–3.4), written by
//! [`crate::prepare::prepare`] beside the rank files and read by every
//! rank before it loads its own.
use crate::{DriverError, Result};
use comm::partition::Layout;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Manifest file name inside a prepared directory.
pub const MANIFEST: &str = "manifest.json";

/// One rank's entry in the manifest.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct RankEntry {
    pub rank: usize,
    pub group: usize,
    pub local: usize,
    pub file: String,
    pub box_lo: [i64; 3],
    pub box_hi: [i64; 3],
    pub offset: [i64; 3],
    pub stride: [i64; 3],
    pub voxels: usize,
}

/// What `ivr prepare` writes next to the rank files.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    pub ranks: usize,
    pub interleave: u32,
    pub filter: String,
    pub volume: String,
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub entries: Vec<RankEntry>,
}

impl Manifest {
    /// The layout it describes.
    pub fn layout(&self) -> Result<Layout> {
        Ok(Layout::new(self.ranks, self.interleave)?)
    }
    /// Cells of the whole volume.
    pub fn cells(&self) -> [i64; 3] {
        self.dims.map(|d| d as i64 - 1)
    }
}

/// Reads and checks a manifest.
pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let p = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&p)
        .map_err(|e| DriverError::Usage(format!("{}: {e}", p.display())))?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| DriverError::Usage(format!("{}: not a valid manifest: {e}", p.display())))?;
    if m.format != "ivr-prepared" || m.version != 1 {
        return Err(DriverError::Usage(format!(
            "{}: not an ivr manifest of version 1",
            p.display()
        )));
    }
    let l = m
        .layout()
        .map_err(|e| DriverError::Usage(format!("{}: {e}", p.display())))?;
    if m.entries.len() != l.n || m.entries.iter().enumerate().any(|(r, e)| e.rank != r) {
        return Err(DriverError::Usage(format!(
            "{}: manifest lists {} rank files for {} ranks (or out of order)",
            p.display(),
            m.entries.len(),
            l.n
        )));
    }
    Ok(m)
}
