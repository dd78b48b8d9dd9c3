//! Direct send: one round in which every rank keeps a 1/G band of rows
//! and receives it from all G − 1 others (what radix-k becomes with
//! k = G; Peterka et al. 2009). The fewest rounds and the most messages.
use super::{Compositor, Schedule};

/// The direct-send strategy.
pub struct DirectSend;

impl Compositor for DirectSend {
    fn name(&self) -> &'static str {
        "direct-send"
    }
    fn schedule(&self, g: usize) -> Schedule {
        Schedule {
            folded: 0,
            factors: if g > 1 { vec![g] } else { Vec::new() },
        }
    }
}
