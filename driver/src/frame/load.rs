//! The load stage (Garcia & Shen 2002, 3.2: "each node loads only its
//! own subvolume"): a rank maps its own rank file and checks it against
//! the manifest before a byte of it is trusted, or builds its share
//! straight from the input volume ([`share`]): only its Kd box plus the
//! prefilter's support is read, and nothing is written anywhere, so no
//! folder but the input's needs to be shared between nodes.
use crate::prepare::manifest::{field, first_difference};
use crate::prepare::{self, Manifest};
use crate::{DriverError, Result};
use kernel::rankfile::{RankFile, RankHeader};
use kernel::source::VoxelSource;
use std::path::Path;

/// Builds one rank's share from the source in memory: the bytes `ivr
/// prepare` would have written to its rank file, but for the header's
/// data checksum, which a share never written is not hashed for (and the
/// header checksum over it; `RankFile::in_memory`, `tests/share.rs`).
pub fn share(src: &dyn VoxelSource, m: &Manifest, rank: usize, edge: usize) -> Result<RankFile> {
    let (buf, meta) = prepare::share_samples(src, m, rank)?;
    Ok(RankFile::in_memory(buf, &meta, edge)?)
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
    check_header(&f.header, m, rank)
        .map_err(|msg| DriverError::Usage(format!("rank {rank}: {}: {msg}", path.display())))?;
    Ok(f)
}

/// Every header field is determined by the manifest entry (the lattice
/// covering the rank's box, its domain, the lattice step, the volume's
/// dims and spacing): compare them all and name the first that differs.
pub fn check_header(h: &RankHeader, m: &Manifest, rank: usize) -> std::result::Result<(), String> {
    let w = m.meta(rank);
    let enc = |v: f64, open: i64| if v.is_finite() { v as i64 } else { open };
    let (lo, hi) = (
        w.domain.lo.map(|v| enc(v, i64::MIN)),
        w.domain.hi.map(|v| enc(v, i64::MAX)),
    );
    let fields = [
        field("rank", &(h.rank as usize), &rank),
        field("volume_dims", &h.volume_dims.map(|v| v as usize), &m.dims),
        field("dims", &h.dims.map(|v| v as usize), &w.desc.dims),
        field("origin", &h.origin, &w.desc.origin),
        field("stride", &h.stride, &w.desc.stride),
        field("spacing", &h.spacing, &m.spacing),
        field("owned_lo", &h.owned_lo, &lo),
        field("owned_hi", &h.owned_hi, &hi),
        field("lattice_step", &h.lattice_step, &w.lattice_step),
        field(
            "voxel_bytes",
            &(h.voxel_bytes as usize),
            &w.desc.voxel.bytes(),
        ),
    ];
    if let Some((f, have, want)) = first_difference(&fields) {
        return Err(format!("header {f} is {have}, the manifest gives {want}"));
    }
    if h.value_min > h.value_max {
        return Err(format!(
            "header value range {}..{} is empty",
            h.value_min, h.value_max
        ));
    }
    Ok(())
}
