//! The composite stage (Garcia & Shen 2002, 3.7): the ranks that share a
//! local id combine their partial images across groups, log2 G stages,
//! `over` ordered by the Kd plane between the two sides and the eye.
use super::plan::FramePlan;
use crate::prepare::Manifest;
use crate::Result;
use comm::counting::{Counting, Traffic};
use comm::partition::{self, Rect};
use comm::pixel::Rgba;
use comm::strategy::{binary_swap::BinarySwap, CompositePlan, Compositor, Precision};
use comm::Communicator;
use kernel::reference::PixelSet;
use std::time::Instant;

/// What the composite stage measured.
#[derive(Clone, Copy, Debug)]
pub struct Composited {
    pub region: Rect,
    pub seconds: f64,
    pub traffic: Traffic,
    pub stages: u32,
}

/// Composites this rank's partial image in place; on return `img` holds
/// the final pixels of `region`.
pub fn composite(
    comm: &dyn Communicator,
    plan: &FramePlan,
    m: &Manifest,
    px: &PixelSet,
    precision: Precision,
    img: &mut [Rgba],
) -> Result<Composited> {
    let rank = comm.rank();
    let layout = plan.layout;
    let g = layout.group(rank);
    // Per stage: is this rank's side of the stage's plane nearer the eye?
    let in_front = (0..layout.stages())
        .map(|s| {
            let p = partition::swap_plane(&plan.planes, g, s);
            let lower = (g >> s) & 1 == 0;
            lower == plan.lower_first(p, m.spacing)
        })
        .collect();
    let cplan = CompositePlan {
        layout,
        group: g,
        local: layout.local(rank),
        pw: px.pw,
        ph: px.ph,
        x_first: plan.x_first(),
        in_front,
        precision,
    };
    let counted = Counting::new(comm);
    let t = Instant::now();
    let region = BinarySwap.composite(&counted, &cplan, img)?;
    debug_assert_eq!(region, plan.region(rank));
    Ok(Composited {
        region,
        seconds: t.elapsed().as_secs_f64(),
        traffic: counted.traffic(),
        stages: layout.stages(),
    })
}
