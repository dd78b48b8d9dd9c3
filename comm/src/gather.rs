//! Conversion, gathering and rearranging (Garcia & Shen 2002, 3.7 and
//! Figure 3): each rank converts its composited band from RGBA to RGB,
//! sends it to rank 0, and rank 0 puts every interleaved pixel at its
//! screen position.
//!
//! The paper gathers along a binomial tree; here every rank sends its
//! tile straight to rank 0, so each byte crosses the network once (a tree
//! forwards the tiles of a subtree log2 N times) and no tile is copied
//! into another's buffer: rank 0 keeps the N messages as received and
//! places them all afterwards. A tile carries its rank and rectangle, so
//! rank 0 needs no schedule to place it, and only the bounding rectangle
//! of a band's active pixels travels: the rest of the band shows the
//! background (black unless the frame says otherwise).
use crate::partition::{PixelPattern, Rect};
use crate::pixel::Background;
use crate::sparse::Tile;
use crate::{CommError, Communicator, Result};

/// Bytes before a tile's RGB pixels: rank, then x0 y0 x1 y1 (u32 LE).
pub const TILE_HEADER: usize = 20;

/// RGBA → RGB of a tile over black, behind its header: the message a
/// rank sends.
pub fn convert(rank: usize, tile: &Tile) -> Vec<u8> {
    convert_over(rank, tile, Background::BLACK)
}

/// RGBA → RGB of a tile over a background colour (or RGBA8 for a
/// transparent one), behind its header (the pixels outside every tile get
/// the same background in [`rearrange`]'s image, which starts filled with
/// it).
pub fn convert_over(rank: usize, tile: &Tile, background: Background) -> Vec<u8> {
    let r = tile.rect;
    let mut out = Vec::with_capacity(TILE_HEADER + r.area() * background.channels());
    for v in [rank as u32, r.x0, r.y0, r.x1, r.y1] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for p in &tile.px {
        background.push8(*p, &mut out);
    }
    out
}

/// Largest tile message of a partial image of `pw`×`ph` pixels of
/// `channels` bytes.
pub fn max_tile_bytes(pw: u32, ph: u32, channels: usize) -> usize {
    TILE_HEADER + pw as usize * ph as usize * channels
}

/// Gathers one message per rank to rank 0, which gets them indexed by
/// rank (its own included); the others get None. `max` bounds the
/// message of each rank. Traffic is counted by the caller
/// ([`crate::counting::Counting`]).
pub fn gather(
    comm: &dyn Communicator,
    mine: Vec<u8>,
    max: &dyn Fn(usize) -> usize,
) -> Result<Option<Vec<Vec<u8>>>> {
    if comm.rank() != 0 {
        comm.sendrecv(Some((0, mine)), None)?;
        return Ok(None);
    }
    let mut all = Vec::with_capacity(comm.size());
    all.push(mine);
    for r in 1..comm.size() {
        let m = comm.sendrecv(None, Some((r, max(r))))?;
        all.push(m.expect("a receive returns a message"));
    }
    Ok(Some(all))
}

/// Where a rank's partial image lies on the screen.
pub trait TileMap {
    fn pattern(&self, rank: usize) -> PixelPattern;
}

fn bad(msg: String) -> CommError {
    CommError::Malformed(msg)
}

/// Rank 0: places the gathered tiles (one per rank, in rank order) into
/// a w×h image of `channels` bytes a pixel (filled with the background by
/// the caller). With `writes`, counts per pixel how many tiles wrote it
/// (tests check no pixel is written twice).
pub fn rearrange(
    map: &dyn TileMap,
    (w, h, channels): (u32, u32, usize),
    tiles: &[Vec<u8>],
    image: &mut [u8],
    writes: Option<&mut [u8]>,
) -> Result<()> {
    let mut writes = writes;
    let c = channels;
    for (rank, t) in tiles.iter().enumerate() {
        if t.len() < TILE_HEADER {
            return Err(bad(format!("tile of rank {rank} has {} bytes", t.len())));
        }
        let u = |k: usize| u32::from_le_bytes([t[4 * k], t[4 * k + 1], t[4 * k + 2], t[4 * k + 3]]);
        let r = Rect {
            x0: u(1),
            y0: u(2),
            x1: u(3),
            y1: u(4),
        };
        let p = map.pattern(rank);
        let (pw, ph) = p.partial_size(w, h);
        let ok = u(0) as usize == rank
            && (r.is_empty() || (r.x0 < r.x1 && r.y0 < r.y1))
            && Rect::of_size(pw, ph).contains(&r)
            && t.len() == TILE_HEADER + if r.is_empty() { 0 } else { r.area() * c };
        if !ok {
            return Err(bad(format!(
                "tile of rank {rank} (rank field {}, rectangle {r:?}, {} bytes) does not fit its {pw}×{ph} partial image",
                u(0),
                t.len()
            )));
        }
        if r.is_empty() {
            continue;
        }
        let mut at = TILE_HEADER;
        for b in r.y0..r.y1 {
            let y = p.oy + b * p.sy;
            for a in r.x0..r.x1 {
                let o = (y * w + p.ox + a * p.sx) as usize;
                image[o * c..o * c + c].copy_from_slice(&t[at..at + c]);
                if let Some(wr) = writes.as_deref_mut() {
                    wr[o] = wr[o].saturating_add(1);
                }
                at += c;
            }
        }
    }
    Ok(())
}

/// Any plain-data value of every rank to rank 0, as its bytes: rank 0 gets
/// them in rank order, the others None (per-rank figures, peak memory).
pub fn gather_pod<T: bytemuck::Pod>(comm: &dyn Communicator, mine: T) -> Result<Option<Vec<T>>> {
    if comm.rank() != 0 {
        comm.send(0, bytemuck::bytes_of(&mine))?;
        return Ok(None);
    }
    let mut all = vec![mine];
    for r in 1..comm.size() {
        let mut f = T::zeroed();
        comm.recv(r, bytemuck::bytes_of_mut(&mut f))?;
        all.push(f);
    }
    Ok(Some(all))
}

/// Every rank's bytes to every rank, concatenated in rank order: rank r
/// contributes `mine`, of length `lens[r]` (every rank knows every
/// length, so each receive is exact). Gathered at rank 0, then sent on
/// whole; for small tables (a cost grid's block ranges), not images.
pub fn allgather(comm: &dyn Communicator, mine: &[u8], lens: &[usize]) -> Result<Vec<u8>> {
    let (me, n) = (comm.rank(), comm.size());
    if lens.len() != n || lens[me] != mine.len() {
        return Err(CommError::Rank {
            rank: me,
            msg: format!(
                "allgather: {} bytes here, the lengths of {n} ranks say {:?}",
                mine.len(),
                lens.get(me)
            ),
        });
    }
    let total: usize = lens.iter().sum();
    let mut all = vec![0u8; total];
    if me == 0 {
        let mut at = 0;
        for (r, &l) in lens.iter().enumerate() {
            if r == 0 {
                all[..l].copy_from_slice(mine);
            } else {
                comm.recv(r, &mut all[at..at + l])?;
            }
            at += l;
        }
        for r in 1..n {
            comm.send(r, &all)?;
        }
    } else {
        comm.send(0, mine)?;
        comm.recv(0, &mut all)?;
    }
    Ok(all)
}

/// Element-wise sum of every rank's `values` (the same length on every
/// rank), left in `values` on every rank: added at rank 0 in rank order,
/// then sent on whole. For tables each rank fills a disjoint part of
/// (the rest zeros), where the sum is exact.
pub fn allreduce_sum(comm: &dyn Communicator, values: &mut [f32]) -> Result<()> {
    let n = comm.size();
    if comm.rank() == 0 {
        let mut other = vec![0f32; values.len()];
        for r in 1..n {
            comm.recv(r, bytemuck::cast_slice_mut(&mut other))?;
            for (v, o) in values.iter_mut().zip(&other) {
                *v += o;
            }
        }
        for r in 1..n {
            comm.send(r, bytemuck::cast_slice(values))?;
        }
    } else {
        comm.send(0, bytemuck::cast_slice(values))?;
        comm.recv(0, bytemuck::cast_slice_mut(values))?;
    }
    Ok(())
}
