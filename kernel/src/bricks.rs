//! Bricked storage of a lattice: what the SIMD kernel samples.
//!
//! A lattice's stored samples (local indices n in [0, dims)) are cut into
//! cubes of E³ *cells* (E = 16, 32 or 64). Brick b serves the cells with
//! b·E ≤ n < (b+1)·E along each axis and stores the samples
//! b·E − [`APRON_LO`] ..< (b+1)·E + [`APRON_HI`]: the one sample below and
//! two above are the apron that trilinear interpolation (n, n+1) and the
//! central-difference gradient (n−1 … n+2) need, so a sample never reads
//! outside its own brick and the kernel addresses a brick with local
//! offsets only. Samples beyond the lattice's edge (in the last brick's
//! apron) replicate the edge; the kernel never reads them, because the
//! lattice is itself padded (see [`crate::volume::PAD_LO`]).
//!
//! Each brick also carries the min and max of the samples its cells'
//! values interpolate (b·E ..= (b+1)·E per axis, the corners n, n+1),
//! which is all empty-space skipping needs: a brick whose value range
//! maps to zero opacity cannot contribute to any pixel (see
//! [`Bricks::offsets`]). The rest of the apron is left out: only the
//! gradient reads it, and a sample is shaded only where its value is
//! visible. It was counted until #16 (rank-file format 2); the tighter
//! range skips 5–10 % more samples with the same bytes (README "Fewer
//! loads per sample"). The same rule as the cost model's
//! `ranges::block_ranges`.
//!
//! The cost of the apron is (E+3)³/E³: 1.31× at E = 32, 1.15× at E = 64.
//! It is reported as `resident_bytes` in the stats, next to the voxel
//! count, so the "no more than the scene needs" budget stays visible.
use crate::transfer::classified_alpha_zero;
use crate::volume::{Lattice, LatticeBuf, LatticeDesc, Voxel};
use crate::{KernelError, Result};

/// Samples of apron below a brick's cells.
pub const APRON_LO: usize = 1;
/// Samples of apron above a brick's cells.
pub const APRON_HI: usize = 2;
/// Block edges (in cells) of a linear lattice's skipping table
/// ([`Blocks`]): no apron to store, so smaller blocks cost only table
/// entries.
pub const BLOCK_EDGES: [usize; 4] = [8, 16, 32, 64];
/// Brick edges (in cells) the format accepts.
pub const EDGES: [usize; 3] = [16, 32, 64];
/// Brick edge when bricks are asked for without one: 35³ = 42 875 bytes
/// per brick fits a 48 KiB L1d with room for the transfer function, and
/// the apron costs 31 %. (The default layout is linear: on this machine
/// bricks measured no faster, README "Kernel speed".)
pub const DEFAULT_EDGE: usize = 32;
/// Largest bricked payload (in bytes) the SIMD kernel addresses: AVX2
/// gathers take signed 32-bit byte offsets.
pub const MAX_BYTES: usize = i32::MAX as usize - 4096;

/// The entry of a block (or brick) table for one that empty-space
/// skipping may pass over ([`Bricks::offsets`], [`Blocks::offsets`]):
/// below any offset, since a linear lattice's first block may start
/// before its first sample (a negative offset, [`BrickGeom::phase`]).
pub const SKIPPED: i32 = i32::MIN;

/// Where every brick of a lattice sits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BrickGeom {
    /// The lattice the bricks store.
    pub desc: LatticeDesc,
    /// Cells per brick edge (a power of two).
    pub edge: usize,
    /// Bricks per axis.
    pub nb: [usize; 3],
    /// Lattice cells by which the blocks are shifted down per axis: block
    /// b serves the cells n with b·E ≤ n + phase < (b+1)·E. Stored bricks
    /// start at the lattice (0); a linear lattice's blocks
    /// ([`BrickGeom::blocks`]) fall on multiples of E of its member grid
    /// (global voxels at i = 0), whatever box the rank holds, so every
    /// split skips the same samples and, at i = 0 (stride 1), the cost
    /// model's blocks (`kernel::ranges::block_ranges`, on the global grid)
    /// are the kernel's (#14; at stride s the kernel's span E·s voxels).
    pub phase: [usize; 3],
}

impl BrickGeom {
    /// Geometry for a lattice and a brick edge from [`EDGES`].
    pub fn new(desc: LatticeDesc, edge: usize) -> Result<Self> {
        if !EDGES.contains(&edge) {
            return Err(KernelError::BadParam(format!(
                "brick edge {edge} must be one of {EDGES:?}"
            )));
        }
        let nb = desc.dims.map(|d| d.div_ceil(edge));
        let g = BrickGeom {
            desc,
            edge,
            nb,
            phase: [0; 3],
        };
        if g.data_len() > MAX_BYTES {
            return Err(KernelError::BadVolume(format!(
                "bricked lattice {}x{}x{} needs {} bytes; one rank can hold at most {MAX_BYTES} \
                 (32-bit gather offsets): use more ranks",
                desc.dims[0],
                desc.dims[1],
                desc.dims[2],
                g.data_len()
            )));
        }
        Ok(g)
    }
    /// Block geometry over a linear lattice ([`Blocks`]): no bricked
    /// payload, so only the linear length is limited.
    pub fn blocks(desc: LatticeDesc, edge: usize) -> Result<Self> {
        // On the member grid: lattice index n is member index
        // origin/stride + n (the edge is checked below).
        let phase = [0, 1, 2].map(|a| {
            desc.origin[a]
                .div_euclid(desc.stride[a].max(1))
                .rem_euclid(edge.max(1) as i64) as usize
        });
        Self::blocks_with_phase(desc, edge, phase)
    }
    /// Block geometry shifted by `phase` cells instead (each below the
    /// edge; [`BrickGeom::phase`]): at [0; 3] the blocks start at the
    /// lattice as stored bricks do.
    pub fn blocks_with_phase(desc: LatticeDesc, edge: usize, phase: [usize; 3]) -> Result<Self> {
        if !BLOCK_EDGES.contains(&edge) {
            return Err(KernelError::BadParam(format!(
                "block edge {edge} must be one of {BLOCK_EDGES:?}"
            )));
        }
        if phase.iter().any(|&p| p >= edge) {
            return Err(KernelError::BadParam(format!(
                "block phase {phase:?} must be below the edge {edge}"
            )));
        }
        if desc.data_len() > MAX_BYTES {
            return Err(KernelError::BadVolume(format!(
                "lattice of {} bytes exceeds the {MAX_BYTES} one rank can hold \
                 (32-bit gather offsets): use more ranks",
                desc.data_len()
            )));
        }
        Ok(BrickGeom {
            desc,
            edge,
            nb: [0, 1, 2].map(|a| (desc.dims[a] + phase[a]).div_ceil(edge)),
            phase,
        })
    }
    /// The range (min, max in stored units; (u32::MAX, 0) if empty) of
    /// the samples in one stored brick that its cells' values
    /// interpolate: local APRON_LO ..= APRON_LO + E per axis (the module's
    /// doc: the min/max that empty-space skipping keeps per brick).
    pub fn cells_range(&self, voxel: Voxel, brick: &[u8]) -> (u32, u32) {
        let (s, w) = (self.side(), voxel.bytes());
        let mut r = (u32::MAX, 0);
        for k in APRON_LO..=APRON_LO + self.edge {
            for j in APRON_LO..=APRON_LO + self.edge {
                let row = s * (j + s * k);
                r = voxel.range(
                    r,
                    &brick[(row + APRON_LO) * w..(row + APRON_LO + self.edge + 1) * w],
                );
            }
        }
        r
    }
    /// Stored samples per brick edge, apron included.
    pub fn side(&self) -> usize {
        self.edge + APRON_LO + APRON_HI
    }
    /// Samples of one brick.
    pub fn brick_len(&self) -> usize {
        self.side().pow(3)
    }
    /// Bytes of one brick.
    pub fn brick_bytes(&self) -> usize {
        self.brick_len() * self.desc.voxel.bytes()
    }
    /// Number of bricks.
    pub fn count(&self) -> usize {
        self.nb[0] * self.nb[1] * self.nb[2]
    }
    /// Bytes of all bricks.
    pub fn data_len(&self) -> usize {
        self.count() * self.brick_bytes()
    }
    /// log2 of the edge.
    pub fn shift(&self) -> u32 {
        self.edge.trailing_zeros()
    }
    /// The stored samples along axis `a` that block `b`'s cells
    /// interpolate (its corners b·E − phase ..= (b+1)·E − phase), those
    /// the lattice holds: what a linear block's (min, max) covers.
    pub fn block_samples(&self, b: usize, a: usize) -> std::ops::Range<usize> {
        let (e, ph) = (self.edge, self.phase[a]);
        (b * e).saturating_sub(ph)..((b + 1) * e + 1 - ph).min(self.desc.dims[a])
    }
    /// Index of brick (bx, by, bz).
    pub fn index(&self, b: [usize; 3]) -> usize {
        b[0] + self.nb[0] * (b[1] + self.nb[1] * b[2])
    }
    /// Brick and sample offset inside it of stored sample n, as the kernel
    /// finds them for a cell whose lower corner is n.
    pub fn locate(&self, n: [usize; 3]) -> (usize, usize) {
        let s = self.side();
        let b = [0, 1, 2].map(|a| (n[a] / self.edge).min(self.nb[a] - 1));
        let l = [0, 1, 2].map(|a| n[a] - b[a] * self.edge + APRON_LO);
        (self.index(b), l[0] + s * (l[1] + s * l[2]))
    }
}

/// Bricks borrowed from a mapping or a buffer.
#[derive(Clone, Copy, Debug)]
pub struct Bricks<'a> {
    pub geom: BrickGeom,
    /// (min, max) per brick of the samples its cells interpolate (see the
    /// module's doc; stored values, u16 for either width).
    pub minmax: &'a [[u16; 2]],
    /// The bricks, brick after brick, each x fastest.
    pub data: &'a [u8],
}

/// Bricks with owned storage.
#[derive(Clone, Debug)]
pub struct BricksBuf {
    pub geom: BrickGeom,
    pub minmax: Vec<[u16; 2]>,
    pub data: Vec<u8>,
}

impl BricksBuf {
    /// Bricks a linear lattice: the bricks in parallel, each brick row
    /// copied as one run of the lattice's row with its ends clamped. (One
    /// sample at a time, on one thread, bricking a 1024³ volume's shares
    /// at N = 8 took 1.2 s a share, AMD EPYC; [`Self::from_lattice_per_sample`]
    /// is that way, the reference this one is tested against.)
    pub fn from_lattice(lat: &Lattice, edge: usize) -> Result<Self> {
        let geom = BrickGeom::new(lat.desc, edge)?;
        let mut data = crate::huge::zeroed(geom.data_len());
        let minmax = fill_bricks(lat, &geom, &mut data);
        Ok(BricksBuf { geom, minmax, data })
    }

    /// [`Self::from_lattice`] one sample at a time: the reference.
    pub fn from_lattice_per_sample(lat: &Lattice, edge: usize) -> Result<Self> {
        let geom = BrickGeom::new(lat.desc, edge)?;
        let (s, e) = (geom.side(), edge as i64);
        let d = lat.desc.dims.map(|v| v as i64);
        let voxel = lat.desc.voxel;
        let bb = geom.brick_bytes();
        let mut data = crate::huge::zeroed(geom.data_len());
        let mut minmax = vec![[u16::MAX, 0u16]; geom.count()];
        for bz in 0..geom.nb[2] {
            for by in 0..geom.nb[1] {
                for bx in 0..geom.nb[0] {
                    let b = geom.index([bx, by, bz]);
                    let out = &mut data[b * bb..(b + 1) * bb];
                    let lo = [bx, by, bz].map(|v| v as i64 * e - APRON_LO as i64);
                    let c = |v: i64, a: usize| v.clamp(0, d[a] - 1) as usize;
                    for k in 0..s {
                        let z = c(lo[2] + k as i64, 2);
                        for j in 0..s {
                            let y = c(lo[1] + j as i64, 1);
                            for i in 0..s {
                                let v = lat.at(c(lo[0] + i as i64, 0), y, z);
                                voxel.write(out, s * (j + s * k) + i, v);
                            }
                        }
                    }
                    let (lo, hi) = geom.cells_range(voxel, out);
                    minmax[b] = [lo.min(u16::MAX as u32) as u16, hi as u16];
                }
            }
        }
        Ok(BricksBuf { geom, minmax, data })
    }

    /// Borrowed view.
    pub fn view(&self) -> Bricks<'_> {
        Bricks {
            geom: self.geom,
            minmax: &self.minmax,
            data: &self.data,
        }
    }
}

/// Writes the bricks of `lat` laid out by `geom` (its lattice's) into
/// `data` (`geom.data_len()` bytes, e.g. in place in a rank file's
/// buffer) and returns each brick's range ([`BrickGeom::cells_range`]):
/// the bricks in parallel, each brick row one run of the lattice's row
/// with its ends clamped ([`BricksBuf::from_lattice`]).
pub fn fill_bricks(lat: &Lattice, geom: &BrickGeom, data: &mut [u8]) -> Vec<[u16; 2]> {
    use rayon::prelude::*;
    assert_eq!(data.len(), geom.data_len(), "bricks buffer");
    assert_eq!(lat.desc, geom.desc, "bricks of another lattice");
    assert!(
        geom.phase.iter().all(|&p| p == 0),
        "stored bricks start at the lattice"
    );
    let (s, e) = (geom.side(), geom.edge as i64);
    let d = lat.desc.dims.map(|v| v as i64);
    let voxel = lat.desc.voxel;
    let w = voxel.bytes();
    let nb = geom.nb;
    let mut minmax = vec![[u16::MAX, 0u16]; geom.count()];
    data.par_chunks_mut(geom.brick_bytes())
        .zip(minmax.par_iter_mut())
        .enumerate()
        .for_each(|(b, (out, mm))| {
            let (bx, by, bz) = (b % nb[0], b / nb[0] % nb[1], b / (nb[0] * nb[1]));
            let lo = [bx, by, bz].map(|v| v as i64 * e - APRON_LO as i64);
            let c = |v: i64, a: usize| v.clamp(0, d[a] - 1) as usize;
            // The brick's x samples lo[0] .. lo[0] + s: those before the
            // lattice repeat its first sample, those after its last, the
            // rest are one run of the row.
            let (x0, x1) = (c(lo[0], 0), c(lo[0] + s as i64 - 1, 0));
            let before = (x0 as i64 - lo[0]).max(0) as usize;
            let run = x1 + 1 - x0;
            for k in 0..s {
                let z = c(lo[2] + k as i64, 2);
                for j in 0..s {
                    let y = c(lo[1] + j as i64, 1);
                    let row = (y + d[1] as usize * z) * d[0] as usize;
                    let o = &mut out[s * (j + s * k) * w..s * (j + s * k + 1) * w];
                    o[before * w..(before + run) * w]
                        .copy_from_slice(&lat.data[(row + x0) * w..(row + x1 + 1) * w]);
                    for i in (0..before).chain(before + run..s) {
                        let v = if i < before { x0 } else { x1 };
                        voxel.write(o, i, lat.at(v, y, z));
                    }
                }
            }
            let (lo, hi) = geom.cells_range(voxel, out);
            *mm = [lo.min(u16::MAX as u32) as u16, hi as u16];
        });
    minmax
}

impl<'a> Bricks<'a> {
    /// Wraps bricks; checks every length against the geometry.
    pub fn new(geom: BrickGeom, minmax: &'a [[u16; 2]], data: &'a [u8]) -> Result<Self> {
        if minmax.len() != geom.count() || data.len() != geom.data_len() {
            return Err(KernelError::BadVolume(format!(
                "{} bricks of {} bytes need {} bytes and {} ranges, got {} and {}",
                geom.count(),
                geom.brick_bytes(),
                geom.data_len(),
                geom.count(),
                data.len(),
                minmax.len()
            )));
        }
        Ok(Bricks { geom, minmax, data })
    }

    /// Stored sample n (local lattice indices), read through its brick.
    pub fn at(&self, n: [usize; 3]) -> u32 {
        let (b, o) = self.geom.locate(n);
        self.geom
            .desc
            .voxel
            .read(self.data, b * self.geom.brick_len() + o)
    }

    /// The linear lattice (a copy: for the scalar and reference paths).
    pub fn to_linear(&self) -> LatticeBuf {
        let d = self.geom.desc.dims;
        let voxel = self.geom.desc.voxel;
        let mut data = Vec::with_capacity(self.geom.desc.data_len());
        for z in 0..d[2] {
            for y in 0..d[1] {
                for x in 0..d[0] {
                    voxel.push(&mut data, self.at([x, y, z]));
                }
            }
        }
        LatticeBuf {
            desc: self.geom.desc,
            data,
        }
    }

    /// Sample offset of every brick, or [`SKIPPED`] for a brick that empty-space
    /// skipping may pass over: one whose value range [min, max] maps to
    /// zero opacity everywhere in the classified table `alpha` (linear
    /// lookup, so the entries floor(min) … floor(max)+1 are the ones a
    /// sample can touch). Trilinear interpolation stays inside the range
    /// of the eight corners, and every corner of every cell a brick serves
    /// is stored in that brick, so a skipped sample would have had α = 0
    /// exactly and contributed nothing: skipping changes no pixel.
    pub fn offsets(&self, alpha: &[f32], skip: bool) -> Vec<i32> {
        let bl = self.geom.brick_len();
        let voxel = self.geom.desc.voxel;
        self.minmax
            .iter()
            .enumerate()
            .map(|(b, &[mn, mx])| {
                if skip && classified_alpha_zero(alpha, mn, mx, voxel) {
                    SKIPPED
                } else {
                    (b * bl) as i32
                }
            })
            .collect()
    }
}

/// A linear lattice seen as blocks of E³ cells, for the SIMD path: the
/// same block table as [`Bricks`] (offset per block, [`SKIPPED`] when
/// skipped) with offsets into the linear samples, and each block's (min,
/// max) over the samples its cells' values interpolate (b·E ..= (b+1)·E,
/// as a brick's `cells_range`, of those the lattice holds). The blocks
/// sit on the member grid ([`BrickGeom::phase`]). No copy of the
/// samples: this is how a rank holds exactly its share.
#[derive(Clone, Debug)]
pub struct Blocks<'a> {
    pub lat: Lattice<'a>,
    pub geom: BrickGeom,
    pub minmax: std::sync::Arc<Vec<[u16; 2]>>,
}

impl<'a> Blocks<'a> {
    /// Blocks of `edge` cells over a lattice, on its member grid (one
    /// pass over the samples).
    pub fn new(lat: Lattice<'a>, edge: usize) -> Result<Self> {
        Self::with_geom(lat, BrickGeom::blocks(lat.desc, edge)?)
    }

    /// Blocks shifted by `phase` cells instead (each below `edge`): at
    /// [0; 3] they start at the lattice as stored bricks do.
    pub fn with_phase(lat: Lattice<'a>, edge: usize, phase: [usize; 3]) -> Result<Self> {
        Self::with_geom(lat, BrickGeom::blocks_with_phase(lat.desc, edge, phase)?)
    }

    fn with_geom(lat: Lattice<'a>, geom: BrickGeom) -> Result<Self> {
        let minmax = block_minmax(&lat, &geom);
        Ok(Blocks {
            lat,
            geom,
            minmax: std::sync::Arc::new(minmax),
        })
    }

    /// Offset of each block's first sample in the linear data (negative
    /// for a first block its phase starts below the lattice), or
    /// [`SKIPPED`] for a block skipping may pass over (as
    /// [`Bricks::offsets`]).
    pub fn offsets(&self, alpha: &[f32], skip: bool) -> Vec<i32> {
        linear_offsets(&self.geom, &self.minmax, alpha, skip)
    }
}

fn linear_offsets(geom: &BrickGeom, minmax: &[[u16; 2]], alpha: &[f32], skip: bool) -> Vec<i32> {
    let voxel = geom.desc.voxel;
    let e = geom.edge as i64;
    let (dy, dz) = (
        geom.desc.dims[0] as i64,
        (geom.desc.dims[0] * geom.desc.dims[1]) as i64,
    );
    // Cell (0, 0, 0) of block b is lattice cell b·E − phase: below the
    // lattice for a first block the phase shifts (the kernel only adds
    // the cells at or above the lattice's first).
    let first = |b: usize, a: usize| b as i64 * e - geom.phase[a] as i64;
    let mut out = Vec::with_capacity(geom.count());
    for bz in 0..geom.nb[2] {
        for by in 0..geom.nb[1] {
            for bx in 0..geom.nb[0] {
                let [mn, mx] = minmax[geom.index([bx, by, bz])];
                out.push(if skip && classified_alpha_zero(alpha, mn, mx, voxel) {
                    SKIPPED
                } else {
                    (first(bx, 0) + first(by, 1) * dy + first(bz, 2) * dz) as i32
                });
            }
        }
    }
    out
}

/// A precomputed-gradient lattice for the SIMD path's measurement of
/// on-the-fly vs precomputed gradients (ARCHITECTURE.md, "Gradients"):
/// one u32 per stored sample, the value in byte 0 and the central
/// differences v[n+1] − v[n−1] along x, y, z, halved and rounded to i8,
/// in bytes 1–3. Four times the memory of the lattice; the differences
/// lose their lowest bit. 8-bit samples only (a 16-bit value and three
/// differences do not fit a word; the on-the-fly gradients serve u16).
#[derive(Clone, Debug)]
pub struct Gradients {
    pub geom: BrickGeom,
    pub minmax: Vec<[u16; 2]>,
    pub packed: Vec<i32>,
}

impl Gradients {
    /// Packs a lattice (blocks of `edge` cells for skipping).
    pub fn new(lat: &Lattice, edge: usize) -> Result<Self> {
        if lat.desc.voxel != Voxel::U8 {
            return Err(KernelError::BadParam(
                "precomputed gradients hold 8-bit samples only (use on-the-fly gradients for u16)"
                    .into(),
            ));
        }
        let b = Blocks::new(*lat, edge)?;
        let d = lat.desc.dims;
        let mut packed = crate::huge::with_capacity(lat.desc.len());
        let q = |a: u32, b: u32| (((a as i32 - b as i32) as f32 / 2.0).round() as i8) as u8;
        for z in 0..d[2] {
            for y in 0..d[1] {
                for x in 0..d[0] {
                    let at = |x: usize, y: usize, z: usize| lat.at(x, y, z);
                    let (xm, xp) = (x.saturating_sub(1), (x + 1).min(d[0] - 1));
                    let (ym, yp) = (y.saturating_sub(1), (y + 1).min(d[1] - 1));
                    let (zm, zp) = (z.saturating_sub(1), (z + 1).min(d[2] - 1));
                    let w = u32::from_le_bytes([
                        at(x, y, z) as u8,
                        q(at(xp, y, z), at(xm, y, z)),
                        q(at(x, yp, z), at(x, ym, z)),
                        q(at(x, y, zp), at(x, y, zm)),
                    ]);
                    packed.push(w as i32);
                }
            }
        }
        Ok(Gradients {
            geom: b.geom,
            minmax: std::sync::Arc::unwrap_or_clone(b.minmax),
            packed,
        })
    }

    /// Offsets as [`Blocks::offsets`].
    pub fn offsets(&self, alpha: &[f32], skip: bool) -> Vec<i32> {
        linear_offsets(&self.geom, &self.minmax, alpha, skip)
    }
}

/// Each block's (min, max) over the samples its cells' values
/// interpolate, those of them the lattice holds ([`Blocks`]): a row of
/// blocks at a time, its voxel rows folded column by column
/// (`ranges::fold_rows`), then each block's range over its columns.
/// Taking the range of each block's 9 samples of every row instead (a
/// call per 9 bytes at E = 8) took 12× as long for the skull's 256³
/// (`benches/tables.rs`, AMD EPYC: 64.7 against 5.3 ms), once per share
/// and, before `paths::Tables`, once per frame.
/// [`block_minmax_plain`] is that way, the reference.
pub fn block_minmax(lat: &Lattice, geom: &BrickGeom) -> Vec<[u16; 2]> {
    let d = lat.desc.dims;
    let (voxel, w) = (lat.desc.voxel, lat.desc.voxel.bytes());
    let r = |b: usize, a: usize| geom.block_samples(b, a);
    let mut minmax = vec![[u16::MAX, 0u16]; geom.count()];
    let (mut lo, mut hi) = (vec![u16::MAX; d[0]], vec![u16::MIN; d[0]]);
    for bz in 0..geom.nb[2] {
        for by in 0..geom.nb[1] {
            lo.fill(u16::MAX);
            hi.fill(u16::MIN);
            for z in r(bz, 2) {
                // The block row's voxel rows of plane z lie one after another.
                let ys = r(by, 1);
                let at = |y: usize| d[0] * (y + d[1] * z) * w;
                crate::ranges::fold_rows(
                    voxel,
                    &lat.data[at(ys.start)..at(ys.end)],
                    &mut lo,
                    &mut hi,
                );
            }
            for bx in 0..geom.nb[0] {
                minmax[geom.index([bx, by, bz])] = crate::ranges::columns_range(&lo, &hi, r(bx, 0));
            }
        }
    }
    minmax
}

/// [`block_minmax`] the plain way, one range per block per row: the
/// reference the tests and `benches/tables.rs` compare it with.
pub fn block_minmax_plain(lat: &Lattice, geom: &BrickGeom) -> Vec<[u16; 2]> {
    let d = lat.desc.dims;
    let (voxel, w) = (lat.desc.voxel, lat.desc.voxel.bytes());
    let r = |b: usize, a: usize| geom.block_samples(b, a);
    let mut minmax = vec![[u16::MAX, 0u16]; geom.count()];
    for bz in 0..geom.nb[2] {
        for by in 0..geom.nb[1] {
            for bx in 0..geom.nb[0] {
                let mut mm = (u16::MAX as u32, 0u32);
                for z in r(bz, 2) {
                    for y in r(by, 1) {
                        let row = d[0] * (y + d[1] * z);
                        let xs = r(bx, 0);
                        mm = voxel.range(mm, &lat.data[(row + xs.start) * w..(row + xs.end) * w]);
                    }
                }
                minmax[geom.index([bx, by, bz])] = [mm.0 as u16, mm.1 as u16];
            }
        }
    }
    minmax
}

#[cfg(test)]
mod tests {
    use super::{block_minmax, block_minmax_plain, Blocks, BrickGeom, BricksBuf, EDGES};
    use crate::volume::{Lattice, LatticeDesc, Voxel};

    /// The bricks built by row runs in parallel are the per-sample
    /// reference's, byte for byte, with the same ranges: lattices smaller
    /// than one brick, a brick and one sample, several bricks with a part
    /// one, axes of whole bricks (the last brick's upper apron all
    /// clamped); 8- and 16-bit samples; every edge.
    #[test]
    fn bricks_by_rows_equal_bricks_by_samples() {
        for dims in [
            [4, 4, 4],
            [5, 7, 9],
            [17, 33, 18],
            [37, 23, 41],
            [66, 5, 20],
            [33, 65, 16],
            [32, 64, 17],
        ] {
            for voxel in [Voxel::U8, Voxel::U16] {
                let n: usize = dims.iter().product();
                let data: Vec<u8> = (0..n * voxel.bytes())
                    .map(|k| (k.wrapping_mul(2654435761) >> 7) as u8)
                    .collect();
                let d = LatticeDesc {
                    dims,
                    origin: [-1, 3, 0],
                    stride: [1; 3],
                    voxel,
                };
                let lat = Lattice::new(d, &data).unwrap();
                for edge in EDGES {
                    let (a, b) = (
                        BricksBuf::from_lattice(&lat, edge).unwrap(),
                        BricksBuf::from_lattice_per_sample(&lat, edge).unwrap(),
                    );
                    let what = format!("{dims:?} {voxel:?} edge {edge}");
                    assert!(a.data == b.data, "{what}: samples differ");
                    assert_eq!(a.minmax, b.minmax, "{what}");
                    assert_eq!(a.geom.count(), b.geom.count(), "{what}");
                }
            }
        }
    }

    fn desc(origin: [i64; 3], stride: [i64; 3], dims: [usize; 3]) -> LatticeDesc {
        LatticeDesc {
            dims,
            origin,
            stride,
            voxel: Voxel::U8,
        }
    }

    /// Linear blocks fall on multiples of the edge of the member grid
    /// whatever the lattice's origin, and cover every stored sample.
    #[test]
    fn linear_blocks_sit_on_the_member_grid() {
        for (origin, stride) in [
            ([-1, -1, -1], [1, 1, 1]),
            ([20, 7, 0], [1, 1, 1]),
            ([5, -3, 16], [2, 1, 4]),
        ] {
            let dims = [37, 9, 20];
            let g = BrickGeom::blocks(desc(origin, stride, dims), 8).unwrap();
            for a in 0..3 {
                let ph = g.phase[a] as i64;
                assert!(ph < 8);
                // Member index of block 1's first cell: a multiple of 8.
                let member = origin[a].div_euclid(stride[a]) + 8 - ph;
                assert_eq!(member.rem_euclid(8), 0, "{origin:?} {stride:?} axis {a}");
                // The last block holds the last sample, no block is empty.
                let nb = g.nb[a] as i64;
                assert!((nb - 1) * 8 - ph < dims[a] as i64 && dims[a] as i64 <= nb * 8 - ph);
            }
        }
    }

    /// A block's value range is that of the same global cells whichever
    /// lattice holds them whole: two lattices of one volume at different
    /// origins agree on every block both hold entirely.
    #[test]
    fn blocks_of_two_lattices_agree_where_both_hold_them() {
        let n = 40usize;
        // Monotone along every axis: each block's range is its own.
        let value = |g: [i64; 3]| (g[0] + 2 * g[1] + 3 * g[2]).clamp(0, 255) as u8;
        let lattice = |origin: [i64; 3], dims: [usize; 3]| {
            let mut data = Vec::with_capacity(dims.iter().product());
            for z in 0..dims[2] as i64 {
                for y in 0..dims[1] as i64 {
                    for x in 0..dims[0] as i64 {
                        data.push(value([origin[0] + x, origin[1] + y, origin[2] + z]));
                    }
                }
            }
            (desc(origin, [1; 3], dims), data)
        };
        let (da, a) = lattice([-1; 3], [n; 3]);
        let (db, b) = lattice([11, 2, 5], [23, 30, 17]);
        let ba = Blocks::new(Lattice::new(da, &a).unwrap(), 8).unwrap();
        let bb = Blocks::new(Lattice::new(db, &b).unwrap(), 8).unwrap();
        let mut compared = 0;
        for z in 0..bb.geom.nb[2] {
            for y in 0..bb.geom.nb[1] {
                for x in 0..bb.geom.nb[0] {
                    // Global first cell of the block, and whether both
                    // lattices hold its 9 corner samples per axis.
                    let bi = [x, y, z];
                    let g0 = [0, 1, 2]
                        .map(|k| db.origin[k] + bi[k] as i64 * 8 - bb.geom.phase[k] as i64);
                    let held = |d: &LatticeDesc| {
                        (0..3).all(|k| {
                            g0[k] >= d.origin[k] && g0[k] + 8 < d.origin[k] + d.dims[k] as i64
                        })
                    };
                    if !(held(&da) && held(&db)) {
                        continue;
                    }
                    assert!(g0.iter().all(|v| v % 8 == 0), "block at global {g0:?}");
                    let ia = [0, 1, 2]
                        .map(|k| ((g0[k] - da.origin[k] + ba.geom.phase[k] as i64) / 8) as usize);
                    assert_eq!(
                        bb.minmax[bb.geom.index(bi)],
                        ba.minmax[ba.geom.index(ia)],
                        "block at global {g0:?}"
                    );
                    compared += 1;
                }
            }
        }
        assert!(compared >= 4, "{compared} blocks compared");
    }

    /// The column fold gives every block the range the plain per-row
    /// ranges give: 8- and 16-bit samples, edges 8 and 16, phases 0 and
    /// not, dims that are and are not multiples of the edge.
    #[test]
    fn column_fold_minmax_equals_the_plain_one() {
        for (dims, voxel) in [
            ([19, 9, 26], Voxel::U8),
            ([33, 17, 8], Voxel::U16),
            ([4, 40, 5], Voxel::U8),
        ] {
            let n = dims.iter().product::<usize>() * voxel.bytes();
            let data = crate::ranges::test_bytes(n, 0x9e37_79b9_7f4a_7c15);
            let d = LatticeDesc {
                voxel,
                ..desc([0; 3], [1; 3], dims)
            };
            let lat = Lattice::new(d, &data).unwrap();
            for edge in [8, 16] {
                for phase in [[0; 3], [3, 5, 1]] {
                    let geom = BrickGeom::blocks_with_phase(d, edge, phase).unwrap();
                    let (fast, plain) =
                        (block_minmax(&lat, &geom), block_minmax_plain(&lat, &geom));
                    assert_eq!(
                        fast, plain,
                        "{dims:?} {voxel:?} edge {edge} phase {phase:?}"
                    );
                    assert!(plain.iter().any(|m| m[0] != m[1]));
                }
            }
        }
    }
}
