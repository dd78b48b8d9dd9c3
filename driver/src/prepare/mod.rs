//! The off-line stage (Garcia & Shen 2002, 3.1–3.4): split the volume
//! into G = N/2^i Kd boxes (3.3), prefilter it and take each member's
//! interleaved lattice (3.4), and write one rank file per rank plus a
//! [`manifest`]. `ivr prepare` runs it on its own; `ivr render` of a
//! volume runs it on the fly.
pub mod manifest;

use crate::scene::{self, VolumeSource};
use crate::{DriverError, Result};
use comm::partition::{self, Layout};
use kernel::domain::Domain;
use kernel::interleave::{self, Filter};
use kernel::rankfile;
use kernel::volume::Volume;
pub use manifest::{read_manifest, Manifest, RankEntry, MANIFEST};
use std::path::{Path, PathBuf};

/// `ivr prepare`: what to prepare and where.
#[derive(Clone, Debug)]
pub struct PrepareJob {
    pub source: VolumeSource,
    pub layout: Layout,
    pub filter: Filter,
    /// Rank-file layout: 0 linear, else the brick edge.
    pub brick: usize,
    pub out: PathBuf,
}

/// Runs `ivr prepare`: prepares the rank files and prints one CSV row per
/// rank.
pub fn run(job: &PrepareJob) -> Result<()> {
    let vol = scene::load_volume(&job.source)?;
    let m = prepare(&vol, job.layout, job.filter, job.brick, &job.out)?;
    let mut csv = String::from("rank,group,local,voxels,box_lo,box_hi,stride\n");
    for e in &m.entries {
        csv += &format!(
            "{},{},{},{},{:?},{:?},{:?}\n",
            e.rank, e.group, e.local, e.voxels, e.box_lo, e.box_hi, e.stride
        );
    }
    crate::emit(&csv)?;
    eprintln!(
        "ivr: prepared {} for N={} i={} ({} groups of {}), filter {}, whole volume {} voxels -> {}",
        vol.name,
        job.layout.n,
        job.layout.i,
        job.layout.g(),
        job.layout.m(),
        job.filter.name(),
        vol.len(),
        job.out.display()
    );
    Ok(())
}

/// Prepares rank files for N ranks and interleaving factor i.
pub fn prepare(
    vol: &Volume,
    layout: Layout,
    filter: Filter,
    edge: usize,
    dir: &Path,
) -> Result<Manifest> {
    if edge != 0 && !kernel::bricks::EDGES.contains(&edge) {
        return Err(DriverError::Usage(format!(
            "--brick {edge} must be 0 (linear) or one of {:?}",
            kernel::bricks::EDGES
        )));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| DriverError::Usage(format!("{}: cannot create: {e}", dir.display())))?;
    let cells = vol.cells();
    // 3.3: the Kd split of the volume among the groups.
    let boxes = partition::kd_split(cells, layout.g())?;
    // 3.4: every member of every group uses the same strides, so the
    // volume is filtered once.
    let order = interleave::axis_order(boxes[0].lo, boxes[0].hi);
    let (_, max_stride) = interleave::member_lattice(0, layout.i, order);
    let filtered = if layout.i > 0 {
        interleave::prefilter(vol, filter, max_stride)
    } else {
        vol.clone()
    };
    let mut entries = Vec::with_capacity(layout.n);
    for rank in 0..layout.n {
        let (g, l) = (layout.group(rank), layout.local(rank));
        let b = boxes[g];
        let (offset, stride) = interleave::member_lattice(l, layout.i, order);
        let lat = interleave::extract(&filtered, offset, stride, b.lo, b.hi);
        let file = format!("rank{rank:05}.ivrb");
        let dom = Domain::new(b.lo, b.hi, cells);
        rankfile::write(
            &dir.join(&file),
            &lat.desc,
            &lat.data,
            vol.dims,
            vol.spacing,
            &dom,
            interleave::lattice_step(stride),
            rank as u32,
            edge,
        )?;
        entries.push(RankEntry {
            rank,
            group: g,
            local: l,
            file,
            box_lo: b.lo,
            box_hi: b.hi,
            offset,
            stride,
            voxels: lat.data.len(),
        });
    }
    let m = Manifest {
        format: "ivr-prepared".into(),
        version: 1,
        ranks: layout.n,
        interleave: layout.i,
        filter: filter.name().into(),
        volume: vol.name.clone(),
        dims: vol.dims,
        spacing: vol.spacing,
        entries,
    };
    crate::output::write_json(&dir.join(MANIFEST), &m)?;
    Ok(m)
}

/// A temporary prepared directory (removed when dropped).
pub struct TempPrepared {
    pub dir: tempfile::TempDir,
    pub manifest: Manifest,
}

impl TempPrepared {
    /// Its path.
    pub fn path(&self) -> &Path {
        self.dir.path()
    }
}

/// Prepares into a fresh temporary directory.
pub fn prepare_temp(
    vol: &Volume,
    layout: Layout,
    filter: Filter,
    edge: usize,
) -> Result<TempPrepared> {
    let dir = tempfile::Builder::new()
        .prefix("ivr-prepared-")
        .tempdir()
        .map_err(|e| DriverError::Usage(format!("cannot create a temporary directory: {e}")))?;
    let manifest = prepare(vol, layout, filter, edge, dir.path())?;
    Ok(TempPrepared { dir, manifest })
}
