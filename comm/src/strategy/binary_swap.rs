//! Binary swap (Ma et al. 1994; Garcia & Shen 2002, 3.7): log2 G rounds
//! of two. When G is not a power of two, folding (as IceT's bswap): with
//! p the largest power of two below G, the first 2(G − p) ranks in depth
//! order pair up, the back one of each pair hands its whole image to the
//! front one and drops out, and p ranks swap.
use super::{Compositor, Schedule};

/// The binary-swap strategy.
pub struct BinarySwap;

impl Compositor for BinarySwap {
    fn name(&self) -> &'static str {
        "binary-swap"
    }
    fn schedule(&self, g: usize) -> Schedule {
        let p = if g == 0 { 1 } else { 1usize << g.ilog2() };
        Schedule {
            folded: g.saturating_sub(p),
            factors: vec![2; p.trailing_zeros() as usize],
        }
    }
}
