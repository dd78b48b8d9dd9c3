//! Radix-k (Peterka et al. 2009): G factored into rounds of k ranks each,
//! k as near a "magic" value as G allows. A larger k means fewer rounds
//! (less latency) and more concurrent messages per round; IceT's default
//! magic k is 8, and so is ours.
use super::{Compositor, Schedule};

/// IceT's default magic k.
pub const MAGIC_K: usize = 8;

/// The radix-k strategy.
pub struct RadixK {
    pub magic_k: usize,
}

/// The factors of `g` chosen round by round: `magic` when it divides
/// what is left; otherwise the divisor in [2, 2·magic) nearest to
/// `magic` (the smaller on a tie); otherwise the smallest divisor (a
/// prime of at least 2·magic: that round is a direct send).
pub fn factors(g: usize, magic: usize) -> Vec<usize> {
    let magic = magic.max(2);
    let mut left = g;
    let mut out = Vec::new();
    while left > 1 {
        let k = if left.is_multiple_of(magic) {
            magic
        } else {
            (2..2 * magic)
                .filter(|k| left.is_multiple_of(*k))
                .min_by_key(|&k| (k.abs_diff(magic), k))
                .unwrap_or_else(|| (2..=left).find(|k| left.is_multiple_of(*k)).unwrap_or(left))
        };
        out.push(k);
        left /= k;
    }
    out
}

impl Compositor for RadixK {
    fn name(&self) -> &'static str {
        "radix-k"
    }
    fn schedule(&self, g: usize) -> Schedule {
        Schedule {
            folded: 0,
            factors: factors(g, self.magic_k),
        }
    }
}
