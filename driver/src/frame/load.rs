//! The load stage (Garcia & Shen 2002, 3.2: "each node loads only its
//! own subvolume"): a rank maps its own rank file and checks it against
//! the manifest before a byte of it is trusted, or builds its share
//! straight from the input volume ([`share`]): only its Kd box plus the
//! prefilter's support is read, and nothing is written anywhere, so no
//! folder but the input's needs to be shared between nodes.
use crate::prepare::{self, Manifest};
use crate::{DriverError, Result};
use kernel::rankfile::RankFile;
use kernel::source::VoxelSource;
use std::path::Path;

/// Builds one rank's share from the source in memory: the same bytes
/// `ivr prepare` would have written to its rank file (`tests/share.rs`).
pub fn share(src: &dyn VoxelSource, m: &Manifest, rank: usize, edge: usize) -> Result<RankFile> {
    let bytes = prepare::share_bytes(src, m, rank, edge)?;
    let what = Path::new(src.name()).join(&m.entries[rank].file);
    Ok(RankFile::from_bytes(bytes, &what)?)
}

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
