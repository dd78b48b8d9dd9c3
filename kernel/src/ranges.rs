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
                for row in band.chunks_exact(d[0] * g.bw) {
                    fold_columns(g.voxel, row, &mut lo, &mut hi);
                }
            }
            for bx in 0..blocks[0] {
                mm[by * blocks[0] + bx] = columns_range(&lo, &hi, g.voxels(bx, 0));
            }
        }
        Ok(mm)
    })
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
    /// The voxels of block `b` along axis `a`: b·E ..= min((b+1)·E, d − 1).
    fn voxels(&self, b: usize, a: usize) -> Range<usize> {
        b * self.edge..((b + 1) * self.edge).min(self.d[a] - 1) + 1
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

/// Folds one row of voxels into per-column minima and maxima.
pub(crate) fn fold_columns(voxel: Voxel, row: &[u8], lo: &mut [u16], hi: &mut [u16]) {
    match voxel {
        Voxel::U8 => {
            for ((l, h), &v) in lo.iter_mut().zip(hi.iter_mut()).zip(row) {
                *l = (*l).min(v as u16);
                *h = (*h).max(v as u16);
            }
        }
        Voxel::U16 => {
            for ((l, h), c) in lo.iter_mut().zip(hi.iter_mut()).zip(row.chunks_exact(2)) {
                let v = u16::from_le_bytes([c[0], c[1]]);
                *l = (*l).min(v);
                *h = (*h).max(v);
            }
        }
    }
}

/// The range of the columns `xs` of folded rows ([`fold_columns`]).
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
}
