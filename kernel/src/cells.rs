//! Transparent cells: one bit per stored sample of 8-bit data, set where
//! the cell whose lowest corner is that sample interpolates only values at
//! which the classified table is exactly zero (#16, "Fewer loads per
//! sample").
//!
//! Empty-space skipping passes over whole blocks whose value range is
//! transparent ([`crate::bricks`]). A block that holds any visible value
//! is evaluated sample by sample, and most of those samples are often
//! still transparent: the air around a surface that crosses the block
//! (hipip at 512²: 2.3 M of its 3.6 M evaluated samples). Each cost the
//! SIMD path four row gathers, the trilinear value and the table lookup,
//! only to find its opacity zero. With this mask a packet first reads one
//! bit per lane at its cell's index and evaluates nothing in a step where
//! every live lane's cell is transparent.
//!
//! It changes no pixel. A trilinear value lies between the least and the
//! greatest of its cell's 8 corners (each linear interpolation stays
//! between its two ends, fused or not: one rounding of a value between
//! two floats), and the bit is [`classified_alpha_zero`] over that range,
//! the test that skips whole blocks. A lane the mask passes over would
//! have looked up entries that are all zero: its opacity would have been
//! zero and it would have composited nothing.
//!
//! The mask depends on the transfer function, so it is made per frame,
//! and only where a lane can read it: in the groups of [`GROUP`] cells the
//! caller marks ([`Need`]: the cells of the blocks skipping keeps). Bits
//! outside them stay 0 (evaluate), which is always safe. It holds an
//! eighth of the samples' bytes, and [`Need`] a sixteenth while it is
//! made; both are freed with the frame's kernel context.
use crate::transfer::classified_alpha_zero;
use crate::volume::Voxel;
use rayon::prelude::*;
use wide::u8x16;

/// Cells per group: one 16-lane compare, two bytes of the mask.
pub const GROUP: usize = 16;

/// The runs of cell value ranges [mn, mx] that are transparent: for each
/// run, mn in [lo, hi] and mx ≤ reach. Built from
/// [`classified_alpha_zero`] for every minimum (8-bit values), grouping
/// minima of equal reach. The test is monotone in mx (a wider range
/// touches more entries), so one reach per minimum says it all; and a
/// range transparent from mn is transparent from mn + 1, so each reach
/// starts at the last one (one pass over the reaches, not one per
/// minimum: this runs every frame).
fn transparent_runs(alpha: &[f32]) -> Vec<(u8, u8, u8)> {
    let mut runs: Vec<(u8, u8, u8)> = Vec::new();
    let mut reach = 0u16;
    for mn in 0..=255u16 {
        if !classified_alpha_zero(alpha, mn, mn, Voxel::U8) {
            continue;
        }
        reach = reach.max(mn);
        while reach < 255 && classified_alpha_zero(alpha, mn, reach + 1, Voxel::U8) {
            reach += 1;
        }
        match runs.last_mut() {
            Some((_, hi, r)) if *hi as u16 + 1 == mn && *r as u16 == reach => *hi = mn as u8,
            _ => runs.push((mn as u8, mn as u8, reach as u8)),
        }
    }
    runs
}

/// Which groups of [`GROUP`] cells (by sample index) the mask must hold.
pub struct Need(Vec<bool>, usize);

impl Need {
    /// No group of a lattice of `len` samples.
    pub fn new(len: usize) -> Self {
        Need(vec![false; len.div_ceil(GROUP)], len)
    }
    /// The cells at sample indices [lo, hi). Indices past the lattice's
    /// samples (a geometry whose dims say more than the data holds) are
    /// left out: the mask covers the data.
    pub fn mark(&mut self, lo: usize, hi: usize) {
        let hi = hi.min(self.1);
        if hi > lo {
            self.0[lo / GROUP..(hi - 1) / GROUP + 1].fill(true);
        }
    }
}

/// The transparent-cell bits of 8-bit `data` whose samples step by `sy`
/// along y and `sz` along z (a lattice's rows and planes, or a brick's),
/// for the classified opacity `alpha`, in the groups `need` marks: bit i
/// (byte i / 8, bit i mod 8) is 1 where the cell at i (corners i, i + 1,
/// i + sy, …, i + sy + sz + 1) is transparent. Four bytes of zeros follow
/// the last, so a 4-byte load at any sample's byte is in bounds. An index
/// whose "cell" wraps across a row or plane end gets a bit too; no lane
/// reads those, as no sample lies in such a cell (a lane's cell has its
/// row x − 1 … x + 2 inside the lattice or brick). None when no value
/// range is transparent (the mask would be all zero).
pub fn transparent_cells(
    data: &[u8],
    sy: usize,
    sz: usize,
    alpha: &[f32],
    need: &Need,
) -> Option<Vec<u8>> {
    let runs = transparent_runs(alpha);
    let reach = sy + sz + 1;
    if runs.is_empty() || data.len() <= reach {
        return None;
    }
    // Cells with all 8 corners in the data.
    let n = data.len() - reach;
    let mut bits = vec![0u8; data.len().div_ceil(8) + 4];
    let splat = u8x16::splat;
    // 2 bytes per group; chunks of 4 KiB of mask (32 Ki cells) per job.
    const CHUNK: usize = 4096;
    bits.par_chunks_mut(CHUNK).enumerate().for_each(|(c, out)| {
        let g0 = c * CHUNK / 2;
        for (j, pair) in out.chunks_exact_mut(2).enumerate() {
            let g = g0 + j;
            let i0 = g * GROUP;
            if !need.0.get(g).copied().unwrap_or(false) || i0 >= n {
                continue;
            }
            let m: u16 = if i0 + GROUP <= n {
                let at = |k: usize| {
                    let v: [u8; GROUP] = data[i0 + k..i0 + k + GROUP].try_into().unwrap();
                    u8x16::new(v)
                };
                let (mut mn, mut mx) = (at(0), at(0));
                for k in [1, sy, sy + 1, sz, sz + 1, sz + sy, sz + sy + 1] {
                    let v = at(k);
                    mn = mn.min(v);
                    mx = mx.max(v);
                }
                let mut t = splat(0);
                for &(lo, hi, r) in &runs {
                    // Unsigned compares as min/max equalities.
                    t |= mn.max(splat(lo)).cmp_eq(mn)
                        & mn.min(splat(hi)).cmp_eq(mn)
                        & mx.min(splat(r)).cmp_eq(mx);
                }
                t.move_mask() as u16
            } else {
                // The last group: its cells one by one.
                let mut m = 0u16;
                for i in i0..n {
                    let c = [0, 1, sy, sy + 1, sz, sz + 1, sz + sy, reach].map(|k| data[i + k]);
                    let (mn, mx) = (c.iter().min().unwrap(), c.iter().max().unwrap());
                    let t = runs
                        .iter()
                        .any(|&(lo, hi, r)| (lo..=hi).contains(mn) && *mx <= r);
                    m |= (t as u16) << (i - i0);
                }
                m
            };
            pair.copy_from_slice(&m.to_le_bytes());
        }
    });
    Some(bits)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Is the cell at sample index `i` transparent in `bits`? (The bit
    /// the kernel reads, `simd::march_packet`.)
    fn is_transparent(bits: &[u8], i: usize) -> bool {
        bits[i / 8] >> (i % 8) & 1 != 0
    }

    /// The runs say what the range test says, for every (mn, mx).
    #[test]
    fn runs_agree_with_the_range_test() {
        let mut alpha = vec![0f32; 256];
        for (v, a) in alpha.iter_mut().enumerate() {
            if (40..90).contains(&v) || v >= 200 || v == 150 {
                *a = 0.5;
            }
        }
        let runs = transparent_runs(&alpha);
        assert!(runs.len() >= 3, "{runs:?}");
        for mn in 0..=255u16 {
            for mx in mn..=255u16 {
                let by_runs = runs
                    .iter()
                    .any(|&(lo, hi, r)| (lo as u16..=hi as u16).contains(&mn) && mx <= r as u16);
                assert_eq!(
                    by_runs,
                    classified_alpha_zero(&alpha, mn, mx, Voxel::U8),
                    "{mn}..{mx}"
                );
            }
        }
    }

    /// Each needed cell's bit is the range test over its 8 corners, with
    /// more than one run; cells of groups not needed, and past the last
    /// whole cell, are 0.
    #[test]
    fn a_cell_is_transparent_when_its_corners_range_is() {
        let (dx, dy, dz) = (37usize, 5usize, 4usize);
        let len = dx * dy * dz;
        // A smooth ramp (corners of a cell within 15 levels) with a noisy
        // streak, so cells of both kinds and of several runs occur.
        let data: Vec<u8> = (0..len)
            .map(|i| {
                let (x, y, z) = (i % dx, i / dx % dy, i / (dx * dy));
                let v = x * 6 + y * 4 + z * 5;
                (if x % 9 == 4 { v * 37 } else { v } % 256) as u8
            })
            .collect();
        let mut alpha = vec![0f32; 256];
        alpha[120..140].iter_mut().for_each(|a| *a = 1.0);
        alpha[200] = 0.25;
        let (sy, sz) = (dx, dx * dy);
        let mut need = Need::new(len);
        // Every group but the third.
        need.mark(0, 2 * GROUP);
        need.mark(3 * GROUP, len);
        let m = transparent_cells(&data, sy, sz, &alpha, &need).unwrap();
        assert_eq!(m.len(), len.div_ceil(8) + 4);
        let mut seen = [0; 2];
        for i in 0..len {
            let want = if i + sy + sz + 1 >= len || i / GROUP == 2 {
                false
            } else {
                let c = [0, 1, sy, sy + 1, sz, sz + 1, sz + sy, sz + sy + 1].map(|o| data[i + o]);
                let (mn, mx) = (*c.iter().min().unwrap(), *c.iter().max().unwrap());
                classified_alpha_zero(&alpha, mn as u16, mx as u16, Voxel::U8)
            };
            assert_eq!(is_transparent(&m, i), want, "cell {i}");
            seen[want as usize] += 1;
        }
        assert!(seen[0] > 0 && seen[1] > 0, "both kinds of cell: {seen:?}");
        // A group the mark ends inside is held whole; marks past the data
        // are left out.
        let mut one = Need::new(len);
        one.mark(GROUP + 3, GROUP + 4);
        one.mark(len + 5, len + 100);
        assert_eq!(one.0.iter().filter(|&&b| b).count(), 1);
        assert!(one.0[1]);
        // A table with nothing transparent needs no mask.
        assert!(transparent_cells(&data, sy, sz, &[1.0; 256], &need).is_none());
    }
}
