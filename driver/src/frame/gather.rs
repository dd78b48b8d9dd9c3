//! Convert, gather and rearrange (Garcia & Shen 2002, 3.7 and Figure 3):
//! each rank turns its composited tile into RGB, the tiles travel to rank
//! 0 along a binomial tree, and rank 0 puts every interleaved pixel at
//! its screen position.
use super::plan::FramePlan;
use crate::Result;
use comm::counting::{Counting, Traffic};
use comm::partition::Rect;
use comm::pixel::Rgba;
use comm::Communicator;
use std::time::Instant;

/// RGBA → RGB of the composited region; returns the tile and the seconds.
pub fn convert(img: &[Rgba], pw: u32, region: Rect) -> (Vec<u8>, f64) {
    let t = Instant::now();
    let mut buf = Vec::new();
    comm::gather::convert(img, pw, region, &mut buf);
    (buf, t.elapsed().as_secs_f64())
}

/// Gathers the tiles to rank 0 (in `buf` there, in gather order).
pub fn gather(
    comm: &dyn Communicator,
    plan: &FramePlan,
    buf: &mut Vec<u8>,
) -> Result<(f64, Traffic)> {
    let counted = Counting::new(comm);
    let t = Instant::now();
    comm::gather::gather(&counted, &plan.layout, plan, buf)?;
    Ok((t.elapsed().as_secs_f64(), counted.traffic()))
}

/// Rank 0: the final W×H RGB image from the gathered tiles.
pub fn rearrange(plan: &FramePlan, buf: &[u8]) -> (Vec<u8>, f64) {
    let t = Instant::now();
    let mut rgb = vec![0u8; plan.width as usize * plan.height as usize * 3];
    comm::gather::rearrange(
        &plan.layout,
        plan,
        plan.width,
        plan.height,
        buf,
        &mut rgb,
        None,
    );
    (rgb, t.elapsed().as_secs_f64())
}
