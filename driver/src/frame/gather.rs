//! Convert, gather and rearrange (Garcia & Shen 2002, 3.7 and Figure 3):
//! each rank turns its composited band into RGB, sends it to rank 0, and
//! rank 0 puts every interleaved pixel at its screen position.
use super::plan::FramePlan;
use crate::Result;
use comm::counting::{Counting, Traffic};
use comm::pixel::Background;
use comm::sparse::Tile;
use comm::Communicator;
use std::time::Instant;

/// RGBA → RGB (RGBA8 over a transparent background) of the composited
/// tile (the message to rank 0); returns it and the seconds.
pub fn convert(rank: usize, tile: &Tile, background: Background) -> (Vec<u8>, f64) {
    let t = Instant::now();
    let msg = comm::gather::convert_over(rank, tile, background);
    (msg, t.elapsed().as_secs_f64())
}

/// Every rank's tile message, by rank (rank 0 only).
pub type Tiles = Option<Vec<Vec<u8>>>;

/// Gathers the tiles to rank 0 (all of them, by rank, there).
pub fn gather(
    comm: &dyn Communicator,
    plan: &FramePlan,
    mine: Vec<u8>,
    background: Background,
) -> Result<(Tiles, f64, Traffic)> {
    let counted = Counting::new(comm);
    let t = Instant::now();
    let max = |r: usize| {
        let (pw, ph) = plan.pattern(r).partial_size(plan.width, plan.height);
        comm::gather::max_tile_bytes(pw, ph, background.channels())
    };
    let all = comm::gather::gather(&counted, mine, &max)?;
    Ok((all, t.elapsed().as_secs_f64(), counted.traffic()))
}

/// Rank 0: the final W×H image (RGB, or RGBA over a transparent
/// background) from the gathered tiles; pixels no tile covers show the
/// background.
pub fn rearrange(
    plan: &FramePlan,
    tiles: &[Vec<u8>],
    background: Background,
) -> Result<(Vec<u8>, f64)> {
    let t = Instant::now();
    let bg = background.empty8();
    let mut rgb = bg.repeat(plan.width as usize * plan.height as usize);
    let shape = (plan.width, plan.height, background.channels());
    comm::gather::rearrange(plan, shape, tiles, &mut rgb, None)?;
    Ok((rgb, t.elapsed().as_secs_f64()))
}
