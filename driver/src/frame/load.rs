//! The load stage: a rank maps its own rank file (Garcia & Shen 2002,
//! 3.2: "each node loads only its own subvolume") and checks it against
//! the manifest before a byte of it is trusted.
use crate::prepare::Manifest;
use crate::{DriverError, Result};
use kernel::rankfile::RankFile;
use std::path::Path;

/// Opens one rank's file and checks it against the manifest.
pub fn open_rank(dir: &Path, m: &Manifest, rank: usize) -> Result<RankFile> {
    let e = &m.entries[rank];
    let path = dir.join(&e.file);
    if !path.exists() {
        return Err(DriverError::Usage(format!(
            "rank {rank}: rank file {} is missing",
            path.display()
        )));
    }
    let f = RankFile::open(&path)?;
    let h = &f.header;
    if h.rank as usize != rank
        || h.volume_dims.map(|v| v as usize) != m.dims
        || h.stride != e.stride
    {
        return Err(DriverError::Usage(format!(
            "rank {rank}: {} does not match the manifest",
            path.display()
        )));
    }
    Ok(f)
}
