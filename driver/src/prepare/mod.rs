//! The off-line stage (Garcia & Shen 2002, 3.1–3.4): split the volume
//! into G = N/2^i Kd boxes (3.3), prefilter it and take each member's
//! interleaved lattice (3.4), and write one rank file per rank plus a
//! [`manifest`]. `ivr prepare` runs it on its own; under `ivr render` of
//! a volume on many ranks, every rank runs [`plan`] and builds its own
//! share in memory instead ([`share_samples`], then
//! `RankFile::in_memory`; nothing is written).
pub mod balance;
pub mod manifest;
pub mod summary;

use crate::scene::{self, VolumeSource};
use crate::{DriverError, Result};
pub use balance::{BalanceMode, Split};
use comm::partition::Layout;
use kernel::interleave::{self, Filter};
use kernel::rankfile;
use kernel::source::VoxelSource;
use kernel::volume::LatticeDesc;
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
    /// How the Kd planes are placed, and the transfer function a cost
    /// split estimates the work under (default: the dataset's).
    pub balance: BalanceMode,
    /// A stored summary of the input the cost split reads instead of it.
    pub summary: Option<PathBuf>,
    pub tf: Option<String>,
    /// The view, step and ERT a cost split balances the work of.
    pub view: balance::FrameView,
    pub out: PathBuf,
    /// Where to write [`PrepareStats`].
    pub stats: Option<PathBuf>,
}

/// What `ivr prepare --stats` writes.
#[derive(serde::Serialize, Debug)]
pub struct PrepareStats {
    pub volume: String,
    pub dims: [usize; 3],
    pub ranks: usize,
    pub interleave: u32,
    pub filter: String,
    pub brick: usize,
    /// Voxels of the input (one byte each once converted).
    pub input_voxels: u64,
    pub seconds: f64,
    pub input_mb_per_s: f64,
    /// Peak resident set per process (one entry, or one per MPI process).
    pub peak_rss_bytes: Vec<u64>,
    pub processes: usize,
    /// Which copy of the prefilter's row loops ran (`kernel::rows`).
    pub row_loops: String,
}

impl PrepareStats {
    fn new(m: &Manifest, brick: usize, seconds: f64, peak_rss_bytes: Vec<u64>) -> Self {
        let input_voxels = m.dims.iter().map(|&d| d as u64).product::<u64>();
        PrepareStats {
            volume: m.volume.clone(),
            dims: m.dims,
            ranks: m.ranks,
            interleave: m.interleave,
            filter: m.filter.clone(),
            brick,
            input_voxels,
            seconds,
            input_mb_per_s: input_voxels as f64 / seconds.max(1e-9) / 1e6,
            processes: peak_rss_bytes.len(),
            peak_rss_bytes,
            row_loops: kernel::rows::name(),
        }
    }
}

/// The split a prepare job asks for, under its transfer function, from
/// its `--summary` where it gives one.
fn job_split(
    job: &PrepareJob,
    src: &dyn VoxelSource,
    comm: Option<&dyn comm::Communicator>,
) -> Result<Split> {
    let tf = scene::load_tf(job.tf.as_deref(), src.name(), src.data_units())?;
    let summary = summary::Summary::load_given(job.summary.as_deref(), src)?;
    balance::split_with(
        src,
        job.layout,
        job.balance,
        &tf,
        &job.view,
        comm,
        summary.as_ref(),
    )
}

/// Runs `ivr prepare`: prepares the rank files and prints one CSV row per
/// rank.
pub fn run(job: &PrepareJob) -> Result<()> {
    #[cfg(feature = "mpi")]
    if comm::mpi_backend::launched_by_mpirun() {
        return run_mpi(job);
    }
    let t = std::time::Instant::now();
    let src = scene::open_source(&job.source)?;
    let split = job_split(job, src.as_ref(), None)?;
    let m = prepare(
        src.as_ref(),
        job.layout,
        job.filter,
        job.brick,
        &split,
        &job.out,
    )?;
    let seconds = t.elapsed().as_secs_f64();
    if let Some(p) = &job.stats {
        let rss = crate::peak_rss_bytes().unwrap_or(0);
        crate::output::write_json(p, &PrepareStats::new(&m, job.brick, seconds, vec![rss]))?;
    }
    // One column per coordinate, so every row has the header's fields.
    let mut csv = String::from(
        "rank,group,local,voxels,box_lo_x,box_lo_y,box_lo_z,box_hi_x,box_hi_y,box_hi_z,stride_x,stride_y,stride_z\n",
    );
    let xyz = |v: [i64; 3]| format!("{},{},{}", v[0], v[1], v[2]);
    for e in &m.entries {
        csv += &format!(
            "{},{},{},{},{},{},{}\n",
            e.rank,
            e.group,
            e.local,
            e.voxels,
            xyz(e.box_lo),
            xyz(e.box_hi),
            xyz(e.stride)
        );
    }
    crate::emit(&csv)?;
    let d = src.dims();
    eprintln!(
        "ivr: prepared {} for N={} i={} ({} group{} of {}), filter {}, whole volume {} voxels, peak RSS {} -> {}",
        src.name(),
        job.layout.n,
        job.layout.i,
        job.layout.g(),
        if job.layout.g() == 1 { "" } else { "s" },
        job.layout.m(),
        job.filter.name(),
        d[0] as u64 * d[1] as u64 * d[2] as u64,
        crate::peak_rss_bytes()
            .map(|b| format!("{:.1} MB", b as f64 / 1e6))
            .unwrap_or_else(|| "unknown".into()),
        job.out.display()
    );
    Ok(())
}

/// `ivr prepare` under mpirun: process p of W writes the rank files of
/// ranks p, p + W, p + 2W, … from the shared input (each reading only
/// those shares), and process 0 writes the manifest once all are done.
/// Any W works: it need not equal N.
#[cfg(feature = "mpi")]
fn run_mpi(job: &PrepareJob) -> Result<()> {
    use comm::Communicator;
    let t = std::time::Instant::now();
    let (_universe, c) = comm::mpi_backend::init()?;
    let go = || -> Result<()> {
        check_edge(job.brick)?;
        let src = scene::open_source(&job.source)?;
        let split = job_split(job, src.as_ref(), Some(&c))?;
        let m = plan_for(src.as_ref(), job.layout, job.filter, &split)?;
        std::fs::create_dir_all(&job.out).map_err(|e| {
            DriverError::Usage(format!("{}: cannot create: {e}", job.out.display()))
        })?;
        for rank in (c.rank()..job.layout.n).step_by(c.size()) {
            let bytes = share_bytes(src.as_ref(), &m, rank, job.brick)?;
            kernel::image::write_atomic(&job.out.join(&m.entries[rank].file), &bytes)?;
        }
        c.barrier()?;
        // Every process's peak to process 0, for --stats.
        let rss = crate::peak_rss_bytes().unwrap_or(0);
        if let Some(all) = comm::gather::gather_pod(&c, rss)? {
            crate::output::write_json(&job.out.join(MANIFEST), &m)?;
            remove_stale(&job.out, &m)?;
            if let Some(p) = &job.stats {
                let s = PrepareStats::new(&m, job.brick, t.elapsed().as_secs_f64(), all);
                crate::output::write_json(p, &s)?;
            }
            eprintln!(
                "ivr: prepared {} for N={} i={} on {} MPI processes -> {}",
                src.name(),
                job.layout.n,
                job.layout.i,
                c.size(),
                job.out.display()
            );
        }
        Ok(())
    };
    match go() {
        Ok(()) => Ok(()),
        Err(e) => {
            eprintln!("ivr: error: rank {}: {e}", c.rank());
            c.abort(crate::EXIT_USAGE)
        }
    }
}

/// [`plan`] of a source, with what its voxels stand for in the data's
/// units (`Manifest::data_units`): every manifest written for a source.
pub fn plan_for(
    src: &dyn VoxelSource,
    layout: Layout,
    filter: Filter,
    split: &Split,
) -> Result<Manifest> {
    let mut m = plan(src.name(), src.dims(), src.spacing(), layout, filter, split)?;
    m.data_units = src.data_units().map(|u| [u.min, u.max]);
    m.voxel = src.voxel().name().into();
    Ok(m)
}

/// The partition of a volume among N ranks at factor i, as a manifest:
/// which Kd box (3.3), member offset and stride (3.4) each rank holds.
/// Pure: every rank computes the same one from the volume's dims and the
/// split's planes (which every rank computes alike), so
/// no rank waits for another to tell it its share.
pub fn plan(
    name: &str,
    dims: [usize; 3],
    spacing: [f64; 3],
    layout: Layout,
    filter: Filter,
    split: &Split,
) -> Result<Manifest> {
    let cells = dims.map(|d| d as i64 - 1);
    // 3.3: the Kd split of the volume among the groups (its planes come
    // from `split`: voxel medians, or the medians of the work).
    let boxes = split.boxes(cells, layout)?;
    // 3.4: every member of every group uses the same axis order and
    // strides (and so the same prefilter).
    let order = interleave::axis_order(boxes[0].lo, boxes[0].hi);
    let entries = (0..layout.n)
        .map(|rank| {
            let (g, l) = (layout.group(rank), layout.local(rank));
            let b = boxes[g];
            let (offset, stride) = interleave::member_lattice(l, layout.i, order);
            RankEntry {
                rank,
                group: g,
                local: l,
                file: format!("rank{rank:05}.ivrb"),
                box_lo: b.lo,
                box_hi: b.hi,
                offset,
                stride,
                voxels: LatticeDesc::covering(offset, stride, b.lo, b.hi).len(),
            }
        })
        .collect();
    Ok(Manifest {
        format: "ivr-prepared".into(),
        version: 1,
        ranks: layout.n,
        interleave: layout.i,
        filter: filter.name().into(),
        volume: name.into(),
        dims,
        spacing,
        balance: split.mode.name().into(),
        planes: balance::PlaneRecord::of(&split.planes),
        entries,
        data_units: None,
        voxel: kernel::volume::Voxel::U8.name().into(),
    })
}

/// One rank's share, read from the source, prefiltered and interleaved
/// (3.4), as the bytes of its rank file: what `prepare` writes. A rank of
/// `ivr render --volume` builds the same share for itself
/// ([`share_samples`], then `RankFile::in_memory`).
pub fn share_bytes(
    src: &dyn VoxelSource,
    m: &Manifest,
    rank: usize,
    edge: usize,
) -> Result<Vec<u8>> {
    let (buf, meta) = share_samples(src, m, rank)?;
    Ok(rankfile::encode(buf, &meta, edge)?)
}

/// One rank's share as `rankfile::encode` takes it: a header placeholder
/// followed by the lattice's samples, and what its header says.
pub fn share_samples(
    src: &dyn VoxelSource,
    m: &Manifest,
    rank: usize,
) -> Result<(Vec<u8>, rankfile::RankMeta)> {
    let e = &m.entries[rank];
    let filter = Filter::parse(&m.filter)?;
    if src.voxel() != m.voxel() {
        return Err(DriverError::Usage(format!(
            "{} holds {} samples, the manifest (of the first time step, or the prepared folder) {}: \
             give --voxel (and --range) so every step is stored alike",
            src.name(),
            src.voxel().name(),
            m.voxel
        )));
    }
    let bytes = e.voxels * src.voxel().bytes();
    scene::check_memory(&format!("rank {rank}'s share"), bytes as u64)?;
    let mut buf = Vec::with_capacity(rankfile::HEADER_LEN + bytes);
    buf.resize(rankfile::HEADER_LEN, 0);
    // All members share one stride, so it is the prefilter's too.
    let meta = m.meta(rank);
    interleave::member_from_source(
        src, filter, e.stride, e.offset, e.stride, e.box_lo, e.box_hi, &mut buf,
    )?;
    Ok((buf, meta))
}

/// Removes rank files a previous `ivr prepare` of more ranks left in the
/// folder (#12: they used to stay beside the new manifest). Only names of
/// the form ivr writes (`rankNNNNN.ivrb`) that the manifest does not list.
fn remove_stale(dir: &Path, m: &Manifest) -> Result<()> {
    let keep: std::collections::HashSet<&str> = m.entries.iter().map(|e| e.file.as_str()).collect();
    let entries = std::fs::read_dir(dir)
        .map_err(|e| DriverError::Usage(format!("{}: {e}", dir.display())))?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = name.len() == "rank00000.ivrb".len()
            && name.starts_with("rank")
            && name.ends_with(".ivrb")
            && name[4..9].bytes().all(|b| b.is_ascii_digit());
        if ours && !keep.contains(name.as_str()) {
            std::fs::remove_file(e.path())
                .map_err(|err| DriverError::Usage(format!("{}: {err}", e.path().display())))?;
        }
    }
    Ok(())
}

/// Checks a rank-file brick edge.
pub fn check_edge(edge: usize) -> Result<()> {
    if edge != 0 && !kernel::bricks::EDGES.contains(&edge) {
        return Err(DriverError::Usage(format!(
            "--brick {edge} must be 0 (linear) or one of {:?}",
            kernel::bricks::EDGES
        )));
    }
    Ok(())
}

/// Prepares rank files for N ranks and interleaving factor i straight
/// from the source, never holding the volume: filtered linear files are
/// written group by group in one streaming pass each (memory: a few
/// full-resolution planes of the group's box), the others one rank at a
/// time (memory: one share).
pub fn prepare(
    src: &dyn VoxelSource,
    layout: Layout,
    filter: Filter,
    edge: usize,
    split: &Split,
    dir: &Path,
) -> Result<Manifest> {
    check_edge(edge)?;
    let m = plan_for(src, layout, filter, split)?;
    std::fs::create_dir_all(dir)
        .map_err(|e| DriverError::Usage(format!("{}: cannot create: {e}", dir.display())))?;
    let stride = m.entries[0].stride;
    if edge == 0 && interleave::filters_anything(filter, stride) {
        // Filtered and linear: one pass per group writes all its members'
        // files as their samples stream out.
        for g in 0..layout.g() {
            let ranks: Vec<&RankEntry> = m.entries.iter().filter(|e| e.group == g).collect();
            let members: Vec<([i64; 3], [i64; 3])> =
                ranks.iter().map(|e| (e.offset, e.stride)).collect();
            let mut writers = ranks
                .iter()
                .map(|e| {
                    Ok(rankfile::LinearWriter::create(
                        &dir.join(&e.file),
                        m.meta(e.rank),
                    )?)
                })
                .collect::<Result<Vec<_>>>()?;
            let (lo, hi) = (ranks[0].box_lo, ranks[0].box_hi);
            interleave::group_from_source(src, filter, stride, &members, lo, hi, &mut |bytes| {
                use rayon::prelude::*;
                // Up to four files hashed together per task (their FNV
                // chains interleaved), as many tasks as threads.
                let per = writers
                    .len()
                    .div_ceil(rayon::current_num_threads())
                    .clamp(1, 4);
                let bufs: Vec<&[u8]> = bytes.iter().map(|b| b.as_slice()).collect();
                writers
                    .par_chunks_mut(per)
                    .zip(bufs.par_chunks(per))
                    .try_for_each(|(w, b)| rankfile::LinearWriter::write_many(w, b))
            })?;
            for w in writers {
                w.finish()?;
            }
        }
    } else {
        for rank in 0..layout.n {
            let bytes = share_bytes(src, &m, rank, edge)?;
            kernel::image::write_atomic(&dir.join(&m.entries[rank].file), &bytes)?;
        }
    }
    crate::output::write_json(&dir.join(MANIFEST), &m)?;
    remove_stale(dir, &m)?;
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

/// Prepares into a fresh temporary directory (the paper's voxel split).
pub fn prepare_temp(
    vol: &dyn VoxelSource,
    layout: Layout,
    filter: Filter,
    edge: usize,
) -> Result<TempPrepared> {
    let cells = vol.dims().map(|d| d as i64 - 1);
    prepare_temp_split(vol, layout, filter, edge, &Split::voxels(cells, layout)?)
}

/// Prepares into a fresh temporary directory with a given split.
pub fn prepare_temp_split(
    vol: &dyn VoxelSource,
    layout: Layout,
    filter: Filter,
    edge: usize,
    split: &Split,
) -> Result<TempPrepared> {
    let dir = tempfile::Builder::new()
        .prefix("ivr-prepared-")
        .tempdir()
        .map_err(|e| DriverError::Usage(format!("cannot create a temporary directory: {e}")))?;
    let manifest = prepare(vol, layout, filter, edge, split, dir.path())?;
    Ok(TempPrepared { dir, manifest })
}
