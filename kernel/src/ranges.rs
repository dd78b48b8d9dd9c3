//! Value ranges of the blocks of a volume, read straight from its source
//! in one streaming pass: which blocks a cost-balanced Kd split must
//! expect the kernel to skip, before any rank holds its share (the same min/max per
//! block that empty-space skipping keeps per brick, `bricks.rs`, but for
//! the whole volume, on the global grid).
use crate::source::VoxelSource;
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
pub fn block_ranges(src: &dyn VoxelSource, edge: usize, bz: Range<usize>) -> Result<BlockRanges> {
    use rayon::prelude::*;
    assert!(edge > 0, "block edge must be positive");
    let d = src.dims();
    let blocks = block_counts(d, edge);
    let voxels = |b: usize, a: usize| b * edge..((b + 1) * edge).min(d[a] - 1) + 1;
    let per_row = blocks[0] * blocks[1];
    let (voxel, bw) = (src.voxel(), src.voxel().bytes());
    let rows: Vec<Result<Vec<[u16; 2]>>> = bz
        .clone()
        .into_par_iter()
        .map(|z_block| {
            let mut mm = vec![[u16::MAX, u16::MIN]; per_row];
            let mut band = Vec::new();
            for z in voxels(z_block, 2) {
                for by in 0..blocks[1] {
                    let ys = voxels(by, 1);
                    band.resize(ys.len() * d[0] * bw, 0);
                    src.read_block(z, ys, 0..d[0], &mut band)?;
                    for row in band.chunks_exact(d[0] * bw) {
                        for bx in 0..blocks[0] {
                            let xs = voxels(bx, 0);
                            let (lo, hi) =
                                voxel.range((u32::MAX, 0), &row[xs.start * bw..xs.end * bw]);
                            let m = &mut mm[by * blocks[0] + bx];
                            m[0] = m[0].min(lo.min(u16::MAX as u32) as u16);
                            m[1] = m[1].max(hi as u16);
                        }
                    }
                }
            }
            Ok(mm)
        })
        .collect();
    let mut minmax = Vec::with_capacity(per_row * bz.len());
    for r in rows {
        minmax.extend(r?);
    }
    Ok(BlockRanges {
        edge,
        blocks,
        bz,
        minmax,
    })
}
