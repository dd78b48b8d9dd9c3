//! Compositing strategies (Garcia & Shen 2002, 3.7): siblings behind one
//! trait (the IceT convention), each in its own file, each talking only
//! to a [`Communicator`].
//!
//! Binary swap, radix-k and direct send are one family (Peterka et al.
//! 2009): rounds in which k ranks split the region they share into k
//! bands of rows and each keeps one, receiving that band from the other
//! k − 1 ([`round`]). A strategy is the list of k per round
//! ([`Schedule`]): all 2 for binary swap (with folding when G is not a
//! power of two, as IceT's bswap does), factors of G near a "magic k" for
//! radix-k, one round of G for direct send. Ranks take their places in
//! the rounds by their position in this view's front-to-back order, so
//! each band always holds a run of neighbours in depth order and `over`
//! is applied in order, for any G and any Kd tree.
//!
//! # References
//! K.-L. Ma, J. S. Painter, C. D. Hansen, M. F. Krogh. Parallel volume
//! rendering using binary-swap image composition. IEEE CG&A 14(4), 1994.
//! T. Peterka, D. Goodell, R. Ross, H.-W. Shen, R. Thakur. A configurable
//! algorithm for parallel image-compositing applications. SC 2009.
pub mod binary_swap;
pub mod direct_send;
pub mod radix_k;
pub mod reference;
pub mod round;

use crate::partition::Rect;
use crate::sparse::Tile;
use crate::{Communicator, Result};
pub use round::Schedule;

/// What a rank needs to know to composite its partial image with the
/// ranks of the other groups that share its local id (3.7).
#[derive(Clone, Debug)]
pub struct CompositePlan {
    /// The ranks that composite together (one per group, all with this
    /// rank's local id), front to back for this view.
    pub order: Vec<usize>,
    /// This rank's place in `order`.
    pub me: usize,
    /// Partial image size.
    pub pw: u32,
    pub ph: u32,
    /// How partial-image pixels travel between ranks.
    pub precision: Precision,
}

pub use crate::sparse::{Precision, WIRE_RANGE};

/// The strategies, as the command line names them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Strategy {
    BinarySwap,
    /// The default: the fastest where the strategies differ (N = 64 in
    /// process), the same schedule as direct send at N = 8 (README,
    /// "Compositing").
    #[default]
    RadixK,
    DirectSend,
}

impl Strategy {
    /// Every strategy.
    pub const ALL: [Strategy; 3] = [Strategy::BinarySwap, Strategy::RadixK, Strategy::DirectSend];
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        self.compositor().name()
    }
    /// Parses binary-swap|radix-k|direct-send.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
    /// The strategy itself.
    pub fn compositor(self) -> &'static dyn Compositor {
        match self {
            Strategy::BinarySwap => &binary_swap::BinarySwap,
            Strategy::RadixK => &radix_k::RadixK {
                magic_k: radix_k::MAGIC_K,
            },
            Strategy::DirectSend => &direct_send::DirectSend,
        }
    }
}

/// A compositing strategy.
pub trait Compositor: Sync {
    /// Name for stats and CLI.
    fn name(&self) -> &'static str;
    /// Its rounds for G ranks.
    fn schedule(&self, g: usize) -> Schedule;
    /// Composites `tile` (this rank's partial image, premultiplied RGBA)
    /// with the ranks of `plan.order`. Returns the final pixels of the
    /// band this rank ends with ([`Schedule::final_band`]), everything
    /// else of the band transparent. Traffic is counted by the caller
    /// ([`crate::counting::Counting`]), never here.
    fn composite(&self, comm: &dyn Communicator, plan: &CompositePlan, tile: Tile) -> Result<Tile> {
        self.schedule(plan.order.len()).run(comm, plan, tile)
    }
}

/// The whole partial image of a plan.
pub fn full(plan: &CompositePlan) -> Rect {
    Rect::of_size(plan.pw, plan.ph)
}
