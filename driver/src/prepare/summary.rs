//! A stored summary of a volume file for `--balance cost` (issue #14,
//! build item 1: "from the per-block min/max ... cheap: milliseconds for
//! 1024³"): everything the cost probe ([`super::balance::Probe`]) reads
//! from the input, kept so that a later split reads tens of megabytes
//! instead of the whole volume.
//!
//! The probe needs two things of the voxels: the value range of every
//! block of [`COST_EDGE`]³ cells (which blocks the kernel skips under the
//! frame's transfer function) and the voxel under each probe sample (its
//! opacity). Neither depends on the view or the transfer function, so
//! `ivr summarize` takes both in one streaming pass and writes them: the
//! block ranges, and the voxels of the probe's lattice, every s-th voxel
//! along an axis ([`probe_lattice_step`]: s = 1 along an axis of up to
//! 256 voxels, so the lattice has at most 256 points an axis: 16 MB for a
//! 1024³ u8 volume, 1/64 of it, beside 8 MB of ranges; for a volume of
//! up to 256³ it is the whole volume, and a summary saves nothing). `ivr
//! render` and `ivr prepare` with `--summary FILE` then build the same
//! probe from those (the same planes and work of every box, bit for bit,
//! as a pass over the input: tests compare them) and coarsen the ranges for bricks of
//! 16, 32 or 64 ([`BlockRanges::coarsen`]). Opening a 16-bit or float
//! NRRD or NIfTI input without `--range` still scans it for its range.
//!
//! A summary only ever places planes: the image of any split is the same
//! (every sample still has one owner), so a summary of another state of
//! the file would cost balance, never pixels. It is still checked: the
//! file's length, a CRC-32 of 64 runs of its bytes and its sample mapping
//! ([`VoxelSource::identity`]; not its modification time, so a copy on
//! each node's disk is the same input), the dims and width, and a CRC-32
//! of the summary's bytes; under MPI every process must hold the same
//! summary (the checksums are compared), since processes that placed
//! different planes would not agree on who owns a sample.
//!
//! Layout (little-endian): the magic `IVRSUM1\n`, version, voxel bytes,
//! dims (3 × u64), edge, lattice steps (3 × u32), the identity's length
//! and UTF-8 bytes, the block ranges ([min, max] u16 per block, x
//! fastest), the lattice's voxels (x fastest, at the voxel width), and a
//! CRC-32 of all that precedes it.
use crate::{DriverError, Result};
use kernel::ranges::{block_counts, BlockRanges, PlaneFold};
use kernel::source::VoxelSource;
use kernel::volume::Voxel;
use std::path::Path;

/// The edge of the blocks whose ranges a summary keeps: the kernel's
/// linear blocks, which are the cost probe's (`balance::COST_EDGE`, the
/// same constant; named here so that this module does not import the
/// one that reads it).
pub const COST_EDGE: usize = kernel::paths::LINEAR_BLOCK;

const MAGIC: &[u8; 8] = b"IVRSUM1\n";
const VERSION: u32 = 1;

/// Voxels per axis the probe's lattice keeps at most: the probe's 64²
/// rays lie 2r/64 apart (28 voxels across a 1024³ volume's bounding
/// sphere) and its samples at least 2r/1024 (1.7 voxels there,
/// [`super::balance::PROBE_SAMPLES`]), so a lattice of 256 an axis still
/// gives a ray several distinct voxels between two of its neighbours.
/// Volumes up to 256 voxels an axis are probed at every voxel, as before
/// summaries existed.
pub const PROBE_LATTICE: usize = 256;

/// The steps s of the probe's lattice along each axis for a volume of
/// `dims` voxels: the probe reads the lattice voxel (s_x·i, s_y·j, s_z·k)
/// nearest its sample; along an axis of up to [`PROBE_LATTICE`] voxels
/// the step is 1 (every voxel), so volumes up to 256³ are probed as
/// before. Per axis, so that a flat volume (2048² × 64) keeps all of its
/// planes.
pub fn probe_lattice_step(dims: [usize; 3]) -> [usize; 3] {
    dims.map(|d| d.div_ceil(PROBE_LATTICE).max(1))
}

/// Lattice points per axis at steps `s`: voxels 0, s, 2s, … ≤ d − 1.
pub fn lattice_dims(dims: [usize; 3], s: [usize; 3]) -> [usize; 3] {
    [0, 1, 2].map(|a| dims[a].saturating_sub(1) / s[a] + 1)
}

/// What `ivr summarize` stores and `--summary` reads (fields private:
/// they must stay those of its bytes).
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    dims: [usize; 3],
    voxel: Voxel,
    /// The input's [`VoxelSource::identity`] when it was summarized.
    identity: String,
    /// Every block's range at [`COST_EDGE`].
    ranges: BlockRanges,
    /// The lattice steps ([`probe_lattice_step`]).
    step: [usize; 3],
    /// The lattice's voxels at the voxel width (x fastest), from byte
    /// `lattice_at` of `bytes` (the file's, kept as read: not copied
    /// again), and its points per axis ([`lattice_dims`]).
    bytes: Vec<u8>,
    lattice_at: usize,
    ld: [usize; 3],
    /// CRC-32 of the encoded bytes (what processes compare).
    crc: u32,
}

/// Whether the file at `path` begins as a summary does.
fn is_summary(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; MAGIC.len()];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head == MAGIC
}

/// A file's bytes in a buffer advised for huge pages (`kernel::huge`):
/// faulting in 4 KiB pages was most of reading a 25 MB summary (AMD EPYC).
/// A file that does not begin as a summary is not read further (a volume
/// given by mistake could be larger than memory).
fn read_advised(path: &Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    if !is_summary(path) {
        // Enough of it for `decode` to say what it is not.
        let mut head = Vec::new();
        f.take(MAGIC.len() as u64).read_to_end(&mut head)?;
        return Ok(head);
    }
    let n = f.metadata()?.len() as usize;
    let mut v = kernel::huge::with_capacity(n);
    f.read_to_end(&mut v)?;
    Ok(v)
}

impl Summary {
    /// One streaming pass over `src` (`kernel::ranges::read_slabs`, as the
    /// probe's):
    /// the block ranges folded plane by plane, and the lattice's voxels
    /// taken from every s-th plane.
    pub fn build(src: &dyn VoxelSource) -> Result<Summary> {
        let identity = src.identity()?.ok_or_else(|| {
            DriverError::Usage(format!(
                "{}: a summary is of a volume file (--volume), not of a built-in dataset",
                src.name()
            ))
        })?;
        let (dims, voxel) = (src.dims(), src.voxel());
        let nbz = block_counts(dims, COST_EDGE)[2];
        let mut fold = PlaneFold::new(dims, COST_EDGE, voxel, 0..nbz);
        let s = probe_lattice_step(dims);
        let ld = lattice_dims(dims, s);
        let bw = voxel.bytes();
        let plane_bytes = dims[0] * dims[1] * bw;
        let mut lattice = vec![0u8; ld.iter().product::<usize>() * bw];
        kernel::ranges::read_slabs(src, 0..dims[2], |z0, slab| {
            fold.fold(z0, slab);
            let z1 = z0 + slab.len() / plane_bytes;
            for z in (z0..z1).filter(|z| z % s[2] == 0) {
                let plane = &slab[(z - z0) * plane_bytes..(z - z0 + 1) * plane_bytes];
                let lz = z / s[2];
                for ly in 0..ld[1] {
                    for lx in 0..ld[0] {
                        let from = ((ly * s[1]) * dims[0] + lx * s[0]) * bw;
                        let to = ((lz * ld[1] + ly) * ld[0] + lx) * bw;
                        lattice[to..to + bw].copy_from_slice(&plane[from..from + bw]);
                    }
                }
            }
        })?;
        let ranges = fold.finish();
        let mut b = Vec::with_capacity(64 + ranges.minmax.len() * 4 + lattice.len() + 4);
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&VERSION.to_le_bytes());
        b.extend_from_slice(&(voxel.bytes() as u32).to_le_bytes());
        for d in dims {
            b.extend_from_slice(&(d as u64).to_le_bytes());
        }
        b.extend_from_slice(&(ranges.edge as u32).to_le_bytes());
        for sa in s {
            b.extend_from_slice(&(sa as u32).to_le_bytes());
        }
        b.extend_from_slice(&(identity.len() as u32).to_le_bytes());
        b.extend_from_slice(identity.as_bytes());
        for m in &ranges.minmax {
            b.extend_from_slice(&m[0].to_le_bytes());
            b.extend_from_slice(&m[1].to_le_bytes());
        }
        b.extend_from_slice(&lattice);
        let crc = crc32fast::hash(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        Summary::decode(b, "the summary just made")
    }

    /// The file's bytes.
    pub fn encode(&self) -> &[u8] {
        &self.bytes
    }

    /// Parses and checks a summary file's bytes (`what` names it in
    /// errors), keeping them.
    pub fn decode(bytes: Vec<u8>, what: &str) -> Result<Summary> {
        let bad = |m: String| DriverError::Usage(format!("{what}: {m}"));
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(bad("not an ivr summary (written by `ivr summarize`)".into()));
        }
        if bytes.len() < MAGIC.len() + 4 {
            return Err(bad("truncated".into()));
        }
        let (body, tail) = bytes[..].split_at(bytes.len() - 4);
        let crc = u32::from_le_bytes(tail.try_into().expect("4 bytes"));
        if crc32fast::hash(body) != crc {
            return Err(bad(format!(
                "checksum mismatch ({} bytes): the file is damaged or truncated",
                bytes.len()
            )));
        }
        let mut at = MAGIC.len();
        let mut take = |n: usize| -> Result<&[u8]> {
            let s = body
                .get(at..at + n)
                .ok_or_else(|| bad("truncated header".into()))?;
            at += n;
            Ok(s)
        };
        let u32_ = |b: &[u8]| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize;
        let version = u32_(take(4)?);
        if version != VERSION as usize {
            return Err(bad(format!(
                "summary version {version}; this ivr reads version {VERSION}: run `ivr summarize` again"
            )));
        }
        let voxel = match u32_(take(4)?) {
            1 => Voxel::U8,
            2 => Voxel::U16,
            w => return Err(bad(format!("voxels of {w} bytes: expected 1 or 2"))),
        };
        let mut dims = [0usize; 3];
        for d in &mut dims {
            let v = u64::from_le_bytes(take(8)?.try_into().expect("8 bytes"));
            *d = usize::try_from(v)
                .ok()
                .filter(|&v| (1..=kernel::volume::MAX_DIM).contains(&v))
                .ok_or_else(|| bad(format!("dimension {v} out of range")))?;
        }
        let edge = u32_(take(4)?);
        if edge != COST_EDGE {
            return Err(bad(format!("blocks of {edge}: expected {COST_EDGE}")));
        }
        let mut step = [0usize; 3];
        for sa in &mut step {
            *sa = u32_(take(4)?);
        }
        if step != probe_lattice_step(dims) {
            return Err(bad(format!(
                "lattice steps {step:?}; {dims:?} voxels are probed at steps {:?}",
                probe_lattice_step(dims)
            )));
        }
        let id_len = u32_(take(4)?);
        let identity = std::str::from_utf8(take(id_len)?)
            .map_err(|_| bad("identity is not UTF-8".into()))?
            .to_string();
        let blocks = block_counts(dims, COST_EDGE);
        let nb = blocks.iter().product::<usize>();
        let lattice_bytes = lattice_dims(dims, step).iter().product::<usize>() * voxel.bytes();
        if body.len() - at != nb * 4 + lattice_bytes {
            return Err(bad(format!(
                "{} bytes of tables where {dims:?} voxels need {}",
                body.len() - at,
                nb * 4 + lattice_bytes
            )));
        }
        let top = voxel.max() as u16;
        let minmax: Vec<[u16; 2]> = body[at..at + nb * 4]
            .chunks_exact(4)
            .map(|c| {
                [
                    u16::from_le_bytes([c[0], c[1]]),
                    u16::from_le_bytes([c[2], c[3]]),
                ]
            })
            .collect();
        if let Some(m) = minmax.iter().find(|m| m[0] > m[1] || m[1] > top) {
            return Err(bad(format!(
                "a block range {m:?} is not one of {voxel:?} values"
            )));
        }
        Ok(Summary {
            dims,
            voxel,
            identity,
            ranges: BlockRanges {
                edge,
                blocks,
                bz: 0..blocks[2],
                minmax,
            },
            step,
            lattice_at: at + nb * 4,
            ld: lattice_dims(dims, step),
            crc,
            bytes,
        })
    }

    /// [`Summary::load`] of the `--summary` given, if any.
    pub fn load_given(path: Option<&Path>, src: &dyn VoxelSource) -> Result<Option<Summary>> {
        path.map(|p| Summary::load(p, src)).transpose()
    }

    /// Reads the summary at `path` and checks that it is of `src` as it
    /// is now.
    pub fn load(path: &Path, src: &dyn VoxelSource) -> Result<Summary> {
        let what = format!("--summary {}", path.display());
        let bytes = read_advised(path)
            .map_err(|e| DriverError::Usage(format!("{what}: cannot read: {e}")))?;
        let s = Summary::decode(bytes, &what)?;
        let id = src.identity()?.ok_or_else(|| {
            DriverError::Usage(format!(
                "{what}: the input {} is a built-in dataset; a summary is of a volume file",
                src.name()
            ))
        })?;
        if s.dims != src.dims() || s.voxel != src.voxel() {
            return Err(DriverError::Usage(format!(
                "{what}: summarizes {:?} voxels of {:?}; the input {} is {:?} of {:?}",
                s.dims,
                s.voxel,
                src.name(),
                src.dims(),
                src.voxel()
            )));
        }
        if s.identity != id {
            return Err(DriverError::Usage(format!(
                "{what}: made from another state of {} (then: {}; now: {id}): run `ivr summarize` again",
                src.name(),
                s.identity
            )));
        }
        Ok(s)
    }

    /// The block ranges at edge `edge` (a multiple of [`COST_EDGE`]).
    pub fn ranges_at(&self, edge: usize) -> Result<BlockRanges> {
        if edge == COST_EDGE {
            return Ok(self.ranges.clone());
        }
        if edge == 0 || !edge.is_multiple_of(COST_EDGE) {
            return Err(DriverError::Usage(format!(
                "a summary's blocks of {COST_EDGE} cannot give blocks of {edge}"
            )));
        }
        Ok(self.ranges.coarsen(self.dims, edge / COST_EDGE))
    }

    /// Voxels per axis.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
    /// The stored width.
    pub fn voxel(&self) -> Voxel {
        self.voxel
    }
    /// The lattice steps ([`probe_lattice_step`]) and points per axis.
    pub fn lattice(&self) -> ([usize; 3], [usize; 3]) {
        (self.step, self.ld)
    }
    /// The CRC-32 of the file's bytes (what MPI processes compare).
    pub fn crc(&self) -> u32 {
        self.crc
    }

    /// The voxel at lattice point (lx, ly, lz).
    #[inline]
    pub fn lattice_value(&self, l: [usize; 3]) -> u32 {
        let ld = self.ld;
        let i = (l[2] * ld[1] + l[1]) * ld[0] + l[0];
        self.voxel.read(&self.bytes[self.lattice_at..], i)
    }
}

/// `ivr summarize`: one pass over the volume file, the summary written
/// whole or not at all, one line of figures printed.
pub fn run(source: &crate::scene::VolumeSource, out: &Path) -> Result<()> {
    let t = std::time::Instant::now();
    // Only a summary is written over: --out naming the volume (or its
    // detached data file, or anything else) would lose it.
    if out.exists() && !is_summary(out) {
        return Err(DriverError::Usage(format!(
            "--out {}: exists and is not an ivr summary; not written over",
            out.display()
        )));
    }
    let src = crate::scene::open_source(source)?;
    let sum = Summary::build(src.as_ref())?;
    let bytes = sum.encode();
    kernel::image::write_atomic(out, bytes)?;
    let d = sum.dims;
    crate::emit(&format!(
        "{} {}x{}x{} {}: {} block ranges of {}³ cells, lattice every {},{},{} voxels ({}x{}x{}), {} bytes in {:.3} s -> {}\n",
        src.name(),
        d[0],
        d[1],
        d[2],
        sum.voxel.name(),
        sum.ranges.minmax.len(),
        sum.ranges.edge,
        sum.step[0],
        sum.step[1],
        sum.step[2],
        sum.ld[0],
        sum.ld[1],
        sum.ld[2],
        bytes.len(),
        t.elapsed().as_secs_f64(),
        out.display()
    ))
}
