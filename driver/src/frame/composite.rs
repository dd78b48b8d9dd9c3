//! The composite stage (Garcia & Shen 2002, 3.7): the ranks that share a
//! local id combine their partial images across groups, in this view's
//! depth order, with the chosen strategy ([`comm::strategy`]).
use super::plan::FramePlan;
use crate::prepare::Manifest;
use crate::Result;
use comm::counting::{Counting, Exchange, Traffic};
use comm::sparse::Tile;
use comm::strategy::{Precision, Strategy};
use comm::Communicator;
use std::time::Instant;

/// What the composite stage measured.
#[derive(Clone, Debug)]
pub struct Composited {
    /// The final pixels of this rank's band (the rest is transparent).
    pub tile: Tile,
    pub seconds: f64,
    pub traffic: Traffic,
    /// Rounds of the strategy (binary swap's folding counts as one).
    pub rounds: u32,
    /// Every exchange, timed (only when traced).
    pub exchanges: Vec<Exchange>,
}

/// Composites this rank's partial image; with `trace` (the epoch of the
/// timeline) every exchange is logged.
pub fn composite(
    comm: &dyn Communicator,
    plan: &FramePlan,
    m: &Manifest,
    strategy: Strategy,
    precision: Precision,
    tile: Tile,
    trace: Option<Instant>,
) -> Result<Composited> {
    let cplan = plan.composite_plan(comm.rank(), m.spacing, precision);
    let c = strategy.compositor();
    let rounds = c.schedule(cplan.order.len()).rounds() as u32;
    let counted = match trace {
        Some(epoch) => Counting::logged(comm, epoch),
        None => Counting::new(comm),
    };
    let t = Instant::now();
    let tile = c.composite(&counted, &cplan, tile)?;
    Ok(Composited {
        tile,
        seconds: t.elapsed().as_secs_f64(),
        traffic: counted.traffic(),
        rounds,
        exchanges: counted.exchanges(),
    })
}
