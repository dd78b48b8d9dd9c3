//! Conversion, gathering and rearranging (Garcia & Shen 2002, 3.7 and
//! Figure 3): each rank converts its composited tile from RGBA to RGB,
//! the tiles travel to rank 0 along a binomial tree, and rank 0 puts every
//! interleaved pixel at its screen position.
use crate::partition::{
    gather_role, gather_steps, gather_tiles, GatherRole, Layout, PixelPattern, Rect,
};
use crate::pixel::{to_rgb8, Rgba};
use crate::{Communicator, Result};

/// RGBA → RGB of a region of a partial image, into `out` (cleared).
pub fn convert(img: &[Rgba], pw: u32, r: Rect, out: &mut Vec<u8>) {
    out.clear();
    out.reserve(r.area() * 3);
    for y in r.y0..r.y1 {
        let row = (y * pw) as usize;
        for p in &img[row + r.x0 as usize..row + r.x1 as usize] {
            out.extend_from_slice(&to_rgb8(*p));
        }
    }
}

/// Everything rank 0 needs to place the tiles: each rank's local id
/// pattern and final region, computed by the caller from the partition.
pub trait TileMap {
    fn region(&self, rank: usize) -> Rect;
    fn pattern(&self, rank: usize) -> PixelPattern;
}

/// Gathers the RGB tiles to rank 0. `buf` holds this rank's tile on entry
/// and, on rank 0, every tile in [`gather_tiles`] order on return.
/// Traffic is counted by the caller ([`crate::counting::Counting`]).
pub fn gather(
    comm: &dyn Communicator,
    layout: &Layout,
    map: &dyn TileMap,
    buf: &mut Vec<u8>,
) -> Result<()> {
    let steps = gather_steps(layout);
    let rank = comm.rank();
    let bytes_of = |ranks: &[usize]| {
        ranks
            .iter()
            .map(|&r| map.region(r).area() * 3)
            .sum::<usize>()
    };
    let total = bytes_of(&gather_tiles(&steps, rank, steps.len()));
    buf.reserve(total.saturating_sub(buf.len()));
    for t in 0..steps.len() {
        match gather_role(&steps, rank, t) {
            GatherRole::Idle => {}
            GatherRole::Send { peer } => {
                comm.send(peer, buf)?;
            }
            GatherRole::Recv { peer } => {
                let n = bytes_of(&gather_tiles(&steps, peer, t));
                let at = buf.len();
                buf.resize(at + n, 0);
                comm.recv(peer, &mut buf[at..])?;
            }
        }
    }
    Ok(())
}

/// Rank 0: places the gathered tiles into a w×h RGB image. Returns the
/// image and, per pixel, how many times it was written (tests check that
/// every pixel is written exactly once).
pub fn rearrange(
    layout: &Layout,
    map: &dyn TileMap,
    w: u32,
    h: u32,
    buf: &[u8],
    image: &mut [u8],
    writes: Option<&mut [u8]>,
) {
    let steps = gather_steps(layout);
    let order = gather_tiles(&steps, 0, steps.len());
    let mut writes = writes;
    let mut at = 0usize;
    for r in order {
        let (reg, p) = (map.region(r), map.pattern(r));
        for b in reg.y0..reg.y1 {
            let y = p.oy + b * p.sy;
            for a in reg.x0..reg.x1 {
                let x = p.ox + a * p.sx;
                debug_assert!(x < w && y < h);
                let o = (y * w + x) as usize;
                image[o * 3..o * 3 + 3].copy_from_slice(&buf[at..at + 3]);
                if let Some(wr) = writes.as_deref_mut() {
                    wr[o] = wr[o].saturating_add(1);
                }
                at += 3;
            }
        }
    }
    debug_assert_eq!(at, buf.len());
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
