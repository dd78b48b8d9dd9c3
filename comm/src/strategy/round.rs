//! The round every strategy is made of, and a schedule of rounds.
//!
//! In a round, k ranks that hold the same region (their images so far
//! cover neighbouring runs of the depth order) split it into k bands of
//! rows ([`split_rows`]); member e keeps band e. Each member sends every
//! other member the part of its tile inside that member's band, sparse
//! ([`crate::sparse::encode`]), in k − 1 steps (step t: send to e + t,
//! receive from e − t, so every step pairs up and nobody waits on a rank
//! that is itself waiting), then blends the k parts of its band front to
//! back.
use super::{full, CompositePlan};
use crate::partition::{split_rows, Rect};
use crate::sparse::{self, Message, Tile};
use crate::{Communicator, Result};

/// Rounds of a strategy for G ranks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Schedule {
    /// Folded pairs before the rounds: depth positions 2j and 2j + 1
    /// (j < folded) merge into 2j, which takes part in the rounds as
    /// position j; the others shift down by `folded`.
    pub folded: usize,
    /// k of each round; their product is G − folded.
    pub factors: Vec<usize>,
}

impl Schedule {
    /// Rounds, counting the fold as one.
    pub fn rounds(&self) -> usize {
        self.factors.len() + usize::from(self.folded > 0)
    }

    /// The position among the ranks that go through the rounds of depth
    /// position `pos`, or None for a rank folded away.
    pub fn virtual_position(&self, pos: usize) -> Option<usize> {
        if pos < 2 * self.folded {
            pos.is_multiple_of(2).then_some(pos / 2)
        } else {
            Some(pos - self.folded)
        }
    }

    /// The band of `full` that depth position `pos` ends with (empty for
    /// a rank folded away). Pure: the gather and the tests use it.
    pub fn final_band(&self, pos: usize, full: Rect) -> Rect {
        let Some(mut v) = self.virtual_position(pos) else {
            return Rect::EMPTY;
        };
        let mut region = full;
        for &k in &self.factors {
            region = split_rows(region, k)[v % k];
            v /= k;
        }
        region
    }

    /// Runs the schedule for this rank.
    pub fn run(&self, comm: &dyn Communicator, plan: &CompositePlan, tile: Tile) -> Result<Tile> {
        let g = plan.order.len();
        debug_assert_eq!(
            self.factors.iter().product::<usize>() + self.folded,
            g.max(1)
        );
        let whole = full(plan);
        let mut tile = tile;
        let pos = plan.me;
        if pos < 2 * self.folded {
            let pair = pos & !1;
            let members = [plan.order[pair], plan.order[pair + 1]];
            tile = round(comm, pos & 1, &members, &[whole, Rect::EMPTY], tile, plan)?;
            if pos & 1 == 1 {
                return Ok(tile);
            }
        }
        // The ranks that go on, in depth order.
        let world: Vec<usize> = (0..g)
            .filter(|&p| self.virtual_position(p).is_some())
            .map(|p| plan.order[p])
            .collect();
        let vpos = self
            .virtual_position(pos)
            .expect("folded ranks returned above");
        let mut stride = 1;
        let mut region = whole;
        for &k in &self.factors {
            // This round's digit of our position; the members are the
            // positions that differ from ours only in it.
            let d = (vpos / stride) % k;
            let members: Vec<usize> = (0..k)
                .map(|e| world[vpos - d * stride + e * stride])
                .collect();
            let bands = split_rows(region, k);
            tile = round(comm, d, &members, &bands, tile, plan)?;
            region = bands[d];
            stride *= k;
        }
        Ok(tile)
    }
}

/// One round: `members` (ranks, front to back) share a region split into
/// `bands`; this rank is member `me` and ends with `bands[me]`. Members
/// with an empty band send and receive nothing for it.
pub fn round(
    comm: &dyn Communicator,
    me: usize,
    members: &[usize],
    bands: &[Rect],
    tile: Tile,
    plan: &CompositePlan,
) -> Result<Tile> {
    let k = members.len();
    let mine = bands[me];
    let mut got: Vec<Option<Vec<u8>>> = (0..k).map(|_| None).collect();
    for t in 1..k {
        let to = (me + t) % k;
        let from = (me + k - t) % k;
        let send = (!bands[to].is_empty()).then(|| {
            let mut msg = Vec::new();
            sparse::encode(&tile, bands[to], plan.precision, &mut msg);
            (members[to], msg)
        });
        let recv =
            (!mine.is_empty()).then(|| (members[from], sparse::max_bytes(mine, plan.precision)));
        got[from] = comm.sendrecv(send, recv)?;
    }
    if mine.is_empty() {
        return Ok(Tile::empty());
    }
    let msgs: Vec<Option<Message>> = got
        .iter()
        .map(|m| {
            m.as_deref()
                .map(|b| Message::parse(b, plan.precision, mine))
                .transpose()
        })
        .collect::<Result<_>>()?;
    // The accumulator covers what any member can contribute to the band.
    let own = sparse::active_bounds(&tile, mine);
    let bounds = msgs.iter().flatten().fold(own, |b, m| b.union(&m.tight));
    let mut acc = Tile::transparent(bounds);
    for (e, m) in msgs.iter().enumerate() {
        if e == me {
            sparse::blend_tile_under(&tile, own, &mut acc);
        } else if let Some(m) = m {
            m.blend_under(&mut acc)?;
        }
    }
    Ok(acc)
}
