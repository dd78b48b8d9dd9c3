//! Value ranges of the blocks of a volume, read straight from its source
//! in one streaming pass: which blocks a cost-balanced Kd split must
//! expect the kernel to skip, before any rank holds its share (the same min/max per
//! block that empty-space skipping keeps per brick, `bricks.rs`, but for
//! the whole volume, on the global grid).
use crate::source::VoxelSource;
use crate::volume::Voxel;
use crate::Result;
use std::ops::Range;

/// The value range of every block of E³ cells of a volume, for the block
/// z-rows `bz` (x fastest). Block (bx, by, bz) covers cells
/// [b·E, min((b+1)·E, d − 1)) and so voxels b·E ..= min((b+1)·E, d − 1):
/// every voxel a trilinear sample inside its cells can touch.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BlockRanges {
    pub edge: usize,
    pub blocks: [usize; 3],
    pub bz: Range<usize>,
    /// [min, max] per block (stored values, 8- or 16-bit).
    pub minmax: Vec<[u16; 2]>,
}

/// Blocks per axis of a volume of `dims` voxels at edge `edge` (a volume
/// of one voxel along an axis has one block of no cells).
pub fn block_counts(dims: [usize; 3], edge: usize) -> [usize; 3] {
    dims.map(|d| d.saturating_sub(1).div_ceil(edge).max(1))
}

/// Reads the block rows `bz` of `src` (rayon over block rows; memory: one
/// band of E + 1 rows of a plane per worker) and returns their ranges.
///
/// For each row of blocks, the E + 1 bands of E + 1 voxel rows it spans
/// are folded column by column into one row of minima and maxima (an
/// element-wise loop the compiler vectorizes), and each block's range is
/// then that row's over its E + 1 columns. Taking the range of each
/// block's E + 1 voxels of every voxel row instead, a call per 9 bytes at
/// E = 8, took 8.5× as long for the skull's 256³ (`benches/tables.rs`,
/// AMD EPYC, both over the threads: 34.3 against 4.0 ms) and most of a
/// 1024³ volume's cost split. [`block_ranges_plain`] is that way, the
/// reference.
pub fn block_ranges(src: &dyn VoxelSource, edge: usize, bz: Range<usize>) -> Result<BlockRanges> {
    by_block_rows(src, edge, bz, |g, z_block| {
        let (d, blocks) = (g.d, g.blocks);
        let mut mm = vec![[u16::MAX, u16::MIN]; blocks[0] * blocks[1]];
        let mut band = Vec::new();
        let (mut lo, mut hi) = (vec![u16::MAX; d[0]], vec![u16::MIN; d[0]]);
        for by in 0..blocks[1] {
            let ys = g.voxels(by, 1);
            lo.fill(u16::MAX);
            hi.fill(u16::MIN);
            for z in g.voxels(z_block, 2) {
                band.resize(ys.len() * d[0] * g.bw, 0);
                g.src.read_block(z, ys.clone(), 0..d[0], &mut band)?;
                fold_rows(g.voxel, &band, &mut lo, &mut hi);
            }
            for bx in 0..blocks[0] {
                mm[by * blocks[0] + bx] = columns_range(&lo, &hi, g.voxels(bx, 0));
            }
        }
        Ok(mm)
    })
}

impl BlockRanges {
    /// The ranges of every block at edge `factor`·E, from these (all of
    /// a volume's block rows, `dims` its voxels): block B at the coarser
    /// edge covers voxels B·F·E ..= min((B+1)·F·E, d − 1), exactly the
    /// union of the fine blocks B·F … B·F + F − 1 that exist, so the
    /// result equals [`block_ranges`] at that edge (a test compares
    /// them). A stored summary keeps the ranges at one edge and serves
    /// the bricks of 16, 32 and 64 from them (`driver::prepare::summary`).
    pub fn coarsen(&self, dims: [usize; 3], factor: usize) -> BlockRanges {
        assert!(factor > 0, "coarsening factor must be positive");
        assert_eq!(
            self.bz,
            0..self.blocks[2],
            "coarsening needs every block row"
        );
        let fine = self.blocks;
        let blocks = block_counts(dims, self.edge * factor);
        let mut minmax = vec![[u16::MAX, u16::MIN]; blocks.iter().product()];
        for z in 0..fine[2] {
            for y in 0..fine[1] {
                for x in 0..fine[0] {
                    let m = self.minmax[(z * fine[1] + y) * fine[0] + x];
                    let c = &mut minmax
                        [((z / factor) * blocks[1] + y / factor) * blocks[0] + x / factor];
                    c[0] = c[0].min(m[0]);
                    c[1] = c[1].max(m[1]);
                }
            }
        }
        BlockRanges {
            edge: self.edge * factor,
            blocks,
            bz: 0..blocks[2],
            minmax,
        }
    }
}

/// Bytes of voxel planes [`read_slabs`] reads at a time (the planes in
/// parallel; at least one plane): 8 planes of a 1024² 8-bit volume, half
/// the 256³ skull. At 512 KiB a 1024² plane was a slab of its own, read
/// by one thread: the reads of a 1024³ volume took 0.34 and 0.40 s of its
/// cost split in two runs, against 0.15–0.30 s in 12 runs in slabs of 8
/// (AMD EPYC, 2 threads). The buffer stays small beside a node's memory.
pub const SLAB_BYTES: usize = 8 << 20;

/// Reads the whole planes `planes` of `src` in order, in slabs of
/// [`SLAB_BYTES`] (the planes of a slab in parallel), and hands each slab
/// to `each(first plane, its bytes)`: the one streaming pass of the cost
/// split's probe and of a stored summary (`driver::prepare`).
pub fn read_slabs(
    src: &dyn VoxelSource,
    planes: Range<usize>,
    mut each: impl FnMut(usize, &[u8]),
) -> Result<()> {
    use rayon::prelude::*;
    let d = src.dims();
    let plane_bytes = d[0] * d[1] * src.voxel().bytes();
    let slab = (SLAB_BYTES / plane_bytes.max(1)).max(1);
    let mut buf = vec![0u8; slab.min(planes.len()) * plane_bytes];
    let mut z0 = planes.start;
    while z0 < planes.end {
        let z1 = (z0 + slab).min(planes.end);
        let read = &mut buf[..(z1 - z0) * plane_bytes];
        read.par_chunks_mut(plane_bytes)
            .enumerate()
            .try_for_each(|(i, out)| src.read_block(z0 + i, 0..d[1], 0..d[0], out))?;
        each(z0, read);
        z0 = z1;
    }
    Ok(())
}

/// The voxels of block `b` along an axis of `d` voxels at edge `edge`:
/// b·E ..= min((b+1)·E, d − 1), every voxel a sample inside its cells can
/// touch.
fn block_voxels(b: usize, edge: usize, d: usize) -> Range<usize> {
    b * edge..((b + 1) * edge).min(d - 1) + 1
}

/// The planes that the block rows `bz` of a volume `d` planes deep at edge
/// `edge` span: bz.start·E ..= min(bz.end·E, d − 1) (none for no rows).
pub fn row_planes(bz: &Range<usize>, edge: usize, d: usize) -> Range<usize> {
    if bz.is_empty() {
        return 0..0;
    }
    block_voxels(bz.start, edge, d).start..block_voxels(bz.end - 1, edge, d).end
}

/// [`block_ranges`] from planes a caller reads anyway, handed over in z
/// order: the cost split reads every plane for its probe samples
/// (`driver::prepare::balance::Probe`) and folds each into the ranges as
/// it goes, so that the volume is read once, not once for the ranges and
/// again for the probe. The result is [`block_ranges`]'s (a test compares
/// them). Memory: 4 bytes per voxel of a row of the volume per band of
/// blocks (half a megabyte for a 1024³ volume at E = 8) for each block
/// row open during a call: the one carried over from the last call and
/// those the call's planes begin.
pub struct PlaneFold {
    voxel: Voxel,
    d: [usize; 3],
    edge: usize,
    blocks: [usize; 3],
    bz: Range<usize>,
    /// The next plane to fold.
    next: usize,
    /// The block rows begun and not finished: (row, its column minima
    /// and maxima per band of blocks, `blocks[1]` runs of d[0]).
    open: Vec<(usize, Vec<u16>, Vec<u16>)>,
    minmax: Vec<[u16; 2]>,
}

impl PlaneFold {
    /// The ranges of the block rows `bz` of a volume of `dims` voxels at
    /// edge `edge`, `voxel` wide, to be folded from [`PlaneFold::planes`].
    pub fn new(dims: [usize; 3], edge: usize, voxel: Voxel, bz: Range<usize>) -> Self {
        assert!(edge > 0, "block edge must be positive");
        let blocks = block_counts(dims, edge);
        assert!(bz.end <= blocks[2], "block rows {bz:?} of {}", blocks[2]);
        let mut fold = PlaneFold {
            voxel,
            d: dims,
            edge,
            blocks,
            bz,
            next: 0,
            open: Vec::new(),
            minmax: Vec::new(),
        };
        fold.next = fold.planes().start;
        fold
    }

    /// The planes the block rows span, each to be folded once in order
    /// ([`row_planes`]).
    pub fn planes(&self) -> Range<usize> {
        row_planes(&self.bz, self.edge, self.d[2])
    }

    /// Folds the planes from `z0` on (`planes`: one or more whole planes
    /// of d[0]·d[1] voxels, x fastest), the next of [`PlaneFold::planes`].
    /// Each open block row's bands of E + 1 voxel rows are folded column by
    /// column (rayon over the bands, a band taking its rows of every plane
    /// in turn, so its minima and maxima stay in the L1 cache); a row's
    /// block ranges are taken from those once its last plane is in. Folding
    /// one plane per call, each call a parallel job, took 0.24–0.27 s of a
    /// 1024³ volume's split; slabs of 8 planes a call, 0.16–0.20 s (AMD
    /// EPYC, 2 threads, 3 runs each, both with an 8-bit fold since
    /// dropped, [`fold_rows`]).
    pub fn fold(&mut self, z0: usize, planes: &[u8]) {
        use rayon::prelude::*;
        assert_eq!(z0, self.next, "planes are folded in order");
        let (d, edge, blocks, bw) = (self.d, self.edge, self.blocks, self.voxel.bytes());
        let (row_bytes, plane_bytes) = (d[0] * bw, d[0] * d[1] * bw);
        assert!(
            planes.len().is_multiple_of(plane_bytes),
            "planes from {z0}: whole planes"
        );
        let zs = z0..z0 + planes.len() / plane_bytes;
        assert!(
            zs.end <= self.planes().end,
            "planes {zs:?} past the block rows'"
        );
        self.next = zs.end;
        // Block row b spans the planes block_voxels(b, E, d[2]).
        let last = |b: usize| block_voxels(b, edge, d[2]).end - 1;
        for z in zs.clone() {
            let b = z / edge;
            if z.is_multiple_of(edge) && b < blocks[2] && self.bz.contains(&b) {
                let n = blocks[1] * d[0];
                self.open.push((b, vec![u16::MAX; n], vec![u16::MIN; n]));
            }
        }
        let voxel = self.voxel;
        for (b, lo, hi) in &mut self.open {
            let rows = block_voxels(*b, edge, d[2]);
            let span = rows.start.max(zs.start)..rows.end.min(zs.end);
            if span.is_empty() {
                continue;
            }
            lo.par_chunks_mut(d[0])
                .zip(hi.par_chunks_mut(d[0]))
                .enumerate()
                .for_each(|(by, (lo, hi))| {
                    let ys = block_voxels(by, edge, d[1]);
                    for z in span.clone() {
                        let at = (z - zs.start) * plane_bytes;
                        let rows = &planes[at + ys.start * row_bytes..at + ys.end * row_bytes];
                        fold_rows(voxel, rows, lo, hi);
                    }
                });
        }
        // Rows end in order: the oldest open one first.
        while self
            .open
            .first()
            .is_some_and(|(b, _, _)| last(*b) < self.next)
        {
            let (_, lo, hi) = self.open.remove(0);
            for by in 0..blocks[1] {
                let (lo, hi) = (
                    &lo[by * d[0]..(by + 1) * d[0]],
                    &hi[by * d[0]..(by + 1) * d[0]],
                );
                for bx in 0..blocks[0] {
                    let xs = block_voxels(bx, edge, d[0]);
                    self.minmax.push(columns_range(lo, hi, xs));
                }
            }
        }
    }

    /// The ranges, once every plane is folded.
    pub fn finish(self) -> BlockRanges {
        assert!(
            self.next == self.planes().end && self.open.is_empty(),
            "planes left unfolded"
        );
        BlockRanges {
            edge: self.edge,
            blocks: self.blocks,
            bz: self.bz,
            minmax: self.minmax,
        }
    }
}

/// A source's blocks of E³ cells, as [`block_ranges`] walks them.
struct Grid<'s> {
    src: &'s dyn VoxelSource,
    edge: usize,
    d: [usize; 3],
    blocks: [usize; 3],
    voxel: Voxel,
    bw: usize,
}

impl Grid<'_> {
    /// The voxels of block `b` along axis `a` ([`block_voxels`]).
    fn voxels(&self, b: usize, a: usize) -> Range<usize> {
        block_voxels(b, self.edge, self.d[a])
    }
}

/// The ranges of the block rows `bz` of `src`, each row's (x fastest) from
/// `row(grid, z_block)`, the rows over rayon.
fn by_block_rows(
    src: &dyn VoxelSource,
    edge: usize,
    bz: Range<usize>,
    row: impl Fn(&Grid, usize) -> Result<Vec<[u16; 2]>> + Sync,
) -> Result<BlockRanges> {
    use rayon::prelude::*;
    assert!(edge > 0, "block edge must be positive");
    let d = src.dims();
    let g = Grid {
        src,
        edge,
        d,
        blocks: block_counts(d, edge),
        voxel: src.voxel(),
        bw: src.voxel().bytes(),
    };
    let rows: Vec<Result<Vec<[u16; 2]>>> = bz
        .clone()
        .into_par_iter()
        .map(|z_block| row(&g, z_block))
        .collect();
    let mut minmax = Vec::with_capacity(g.blocks[0] * g.blocks[1] * bz.len());
    for r in rows {
        minmax.extend(r?);
    }
    Ok(BlockRanges {
        edge,
        blocks: g.blocks,
        bz,
        minmax,
    })
}

/// Folds voxel rows (`rows`: whole rows of `lo.len()` voxels, one after
/// another) into per-column minima and maxima: an element-wise loop the
/// compiler vectorizes. (Folding 8-bit rows in bytes first, which SSE2
/// has minima and maxima for, and widening once per run of rows, made no
/// measurable difference: `benches/tables.rs`, AMD EPYC.)
pub(crate) fn fold_rows(voxel: Voxel, rows: &[u8], lo: &mut [u16], hi: &mut [u16]) {
    let n = lo.len();
    match voxel {
        Voxel::U8 => {
            for row in rows.chunks_exact(n) {
                for ((l, h), &v) in lo.iter_mut().zip(hi.iter_mut()).zip(row) {
                    *l = (*l).min(v as u16);
                    *h = (*h).max(v as u16);
                }
            }
        }
        Voxel::U16 => {
            for row in rows.chunks_exact(2 * n) {
                for ((l, h), c) in lo.iter_mut().zip(hi.iter_mut()).zip(row.chunks_exact(2)) {
                    let v = u16::from_le_bytes([c[0], c[1]]);
                    *l = (*l).min(v);
                    *h = (*h).max(v);
                }
            }
        }
    }
}

/// The range of the columns `xs` of folded rows ([`fold_rows`]).
pub(crate) fn columns_range(lo: &[u16], hi: &[u16], xs: Range<usize>) -> [u16; 2] {
    [
        lo[xs.clone()].iter().copied().fold(u16::MAX, u16::min),
        hi[xs].iter().copied().fold(u16::MIN, u16::max),
    ]
}

/// [`block_ranges`] the plain way, one range per block per voxel row (as
/// it was before the column fold, rayon over block rows too): the
/// reference the tests and `benches/tables.rs` compare it with.
pub fn block_ranges_plain(
    src: &dyn VoxelSource,
    edge: usize,
    bz: Range<usize>,
) -> Result<BlockRanges> {
    by_block_rows(src, edge, bz, |g, z_block| {
        let (d, blocks, bw) = (g.d, g.blocks, g.bw);
        let mut mm = vec![[u16::MAX, u16::MIN]; blocks[0] * blocks[1]];
        let mut band = Vec::new();
        for z in g.voxels(z_block, 2) {
            for by in 0..blocks[1] {
                let ys = g.voxels(by, 1);
                band.resize(ys.len() * d[0] * bw, 0);
                g.src.read_block(z, ys, 0..d[0], &mut band)?;
                for row in band.chunks_exact(d[0] * bw) {
                    for bx in 0..blocks[0] {
                        let xs = g.voxels(bx, 0);
                        let (lo, hi) = g
                            .voxel
                            .range((u32::MAX, 0), &row[xs.start * bw..xs.end * bw]);
                        let m = &mut mm[by * blocks[0] + bx];
                        m[0] = m[0].min(lo.min(u16::MAX as u32) as u16);
                        m[1] = m[1].max(hi as u16);
                    }
                }
            }
        }
        Ok(mm)
    })
}

/// Bytes in runs of a few values (so neighbouring blocks differ), from a
/// xorshift seeded with `seed`: test data for the block ranges here and
/// in `bricks.rs`.
#[cfg(test)]
pub(crate) fn test_bytes(n: usize, mut seed: u64) -> Vec<u8> {
    (0..n)
        .map(|i| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            ((seed % 7) as u8).wrapping_mul(i as u8 / 40)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::Volume;

    /// The column fold gives every block's range exactly as the plain
    /// per-row ranges do: 8- and 16-bit voxels, dims that are and are not
    /// multiples of the edge (and of two voxels along an axis), every edge
    /// the kernel uses, all block rows and a part of them.
    #[test]
    fn column_fold_equals_the_plain_ranges() {
        for dims in [[17, 9, 33], [64, 65, 16], [2, 40, 9], [31, 2, 2]] {
            for voxel in [Voxel::U8, Voxel::U16] {
                let n = dims.iter().product::<usize>() * voxel.bytes();
                // Values in runs, so blocks differ from one another.
                let data = test_bytes(n, 0x2545_f491_4f6c_dd1d);
                let vol = Volume::from_bytes("t", dims, [1.0; 3], voxel, data).unwrap();
                for edge in [8, 16, 32, 64] {
                    let nz = block_counts(dims, edge)[2];
                    for bz in [0..nz, nz / 2..nz] {
                        let fast = block_ranges(&vol, edge, bz.clone()).unwrap();
                        let plain = block_ranges_plain(&vol, edge, bz.clone()).unwrap();
                        assert_eq!(fast, plain, "{dims:?} {voxel:?} edge {edge} rows {bz:?}");
                        assert!(fast.minmax.iter().any(|m| m[0] != m[1]) || n < 64);
                    }
                }
            }
        }
    }

    /// Coarsened ranges equal the ranges taken at the coarser edge: dims
    /// that are and are not multiples of either edge, two and three voxels thick,
    /// 8- and 16-bit voxels, factors 1, 2, 4 and 8.
    #[test]
    fn coarsened_ranges_equal_the_ranges_at_the_coarser_edge() {
        for dims in [
            [17, 9, 33],
            [64, 65, 16],
            [2, 40, 9],
            [31, 2, 2],
            [70, 33, 3],
        ] {
            for voxel in [Voxel::U8, Voxel::U16] {
                let n = dims.iter().product::<usize>() * voxel.bytes();
                let data = test_bytes(n, 0x5851_f42d_4c95_7f2d);
                let vol = Volume::from_bytes("t", dims, [1.0; 3], voxel, data).unwrap();
                let fine = block_ranges(&vol, 8, 0..block_counts(dims, 8)[2]).unwrap();
                for factor in [1, 2, 4, 8] {
                    let e = 8 * factor;
                    let want = block_ranges(&vol, e, 0..block_counts(dims, e)[2]).unwrap();
                    assert_eq!(
                        fine.coarsen(dims, factor),
                        want,
                        "{dims:?} {voxel:?} x{factor}"
                    );
                }
            }
        }
    }

    /// Planes folded in order, in calls of one plane to all of them, give
    /// `block_ranges`'s ranges, for block row spans from the first row,
    /// to the last, in the middle, the last alone and none.
    #[test]
    fn planes_folded_in_order_give_the_block_ranges() {
        for dims in [
            [17, 9, 33],
            [64, 65, 16],
            [2, 40, 9],
            [31, 2, 2],
            [9, 17, 17],
        ] {
            for voxel in [Voxel::U8, Voxel::U16] {
                let n = dims.iter().product::<usize>() * voxel.bytes();
                let data = test_bytes(n, 0x9e37_79b9_7f4a_7c15);
                let vol = Volume::from_bytes("t", dims, [1.0; 3], voxel, data).unwrap();
                let plane = dims[0] * dims[1] * voxel.bytes();
                for edge in [8, 16, 32] {
                    let nz = block_counts(dims, edge)[2];
                    let middle = 1.min(nz)..nz.saturating_sub(1).max(1.min(nz));
                    for bz in [0..nz, nz / 2..nz, 0..nz / 2, nz - 1..nz, 0..0, middle] {
                        let want = block_ranges(&vol, edge, bz.clone()).unwrap();
                        // One plane a call, slabs of 3 (the last one short),
                        // slabs that begin and end several block rows, and
                        // every plane in one call.
                        for slab in [1, 3, edge + 1, 2 * edge + 1, usize::MAX] {
                            let mut fold = PlaneFold::new(dims, edge, voxel, bz.clone());
                            let all = fold.planes();
                            let mut z0 = all.start;
                            while z0 < all.end {
                                let z1 = z0.saturating_add(slab).min(all.end);
                                let mut buf = vec![0u8; (z1 - z0) * plane];
                                for z in z0..z1 {
                                    let out = &mut buf[(z - z0) * plane..(z - z0 + 1) * plane];
                                    vol.read_block(z, 0..dims[1], 0..dims[0], out).unwrap();
                                }
                                fold.fold(z0, &buf);
                                z0 = z1;
                            }
                            let got = fold.finish();
                            assert_eq!(
                                got, want,
                                "{dims:?} {voxel:?} edge {edge} rows {bz:?} slab {slab}"
                            );
                        }
                    }
                }
            }
        }
    }
}
