//! Partition maths of Garcia & Shen 2002, as pure functions.
//!
//! - [`Layout`]: N ranks, interleaving factor i, M = 2^i members per group,
//!   G = N/M groups, localID = globalID mod M (3.2, eqs. 1–2). Rank
//!   g·M + l is member l of group g.
//! - [`kd_split`]: the Kd split of the volume into G boxes, longest
//!   dimension first, lower global ids in the lower half (3.3; Ma et al.
//!   1994).
//! - [`pixel_pattern`]: the pixel set of a member: alternating columns and
//!   rows by the bits of its local id, longest side first (3.5, Figure 2).
//! - [`swap_region`]: the image region a rank keeps after each
//!   binary-swap stage (3.7).
//! - [`gather_steps`] / [`gather_tiles`]: the binomial gather to rank 0
//!   and the order in which tiles arrive there (3.7, Figure 3).
use crate::{CommError, Result};

/// Ranks, groups and members.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Ranks N (a power of two).
    pub n: usize,
    /// Interleaving factor i, 0 ≤ i ≤ log2 N.
    pub i: u32,
}

/// Largest rank count: 2^20 ranks already gives a 256³ volume boxes of
/// one voxel per axis; more can only be a typo (and would allocate a box
/// per group before anything else is checked).
pub const MAX_RANKS: usize = 1 << 20;

impl Layout {
    /// Checks that N is a power of two and 0 ≤ i ≤ log2 N.
    pub fn new(n: usize, i: u32) -> Result<Self> {
        if n == 0 || !n.is_power_of_two() {
            return Err(CommError::Partition(format!(
                "{n} ranks: the rank count must be a power of two (1, 2, 4, 8, ...)"
            )));
        }
        if n > MAX_RANKS {
            return Err(CommError::Partition(format!(
                "{n} ranks: at most {MAX_RANKS} are supported"
            )));
        }
        let max = n.trailing_zeros();
        if i > max {
            return Err(CommError::Partition(format!(
                "interleaving factor {i} is out of range for {n} ranks: it must be between 0 and log2 N = {max}"
            )));
        }
        Ok(Layout { n, i })
    }
    /// Members per group, M = 2^i.
    pub fn m(&self) -> usize {
        1 << self.i
    }
    /// Groups, G = N/M.
    pub fn g(&self) -> usize {
        self.n >> self.i
    }
    /// Binary-swap stages, log2 N − i.
    pub fn stages(&self) -> u32 {
        self.g().trailing_zeros()
    }
    /// Group of a rank.
    pub fn group(&self, rank: usize) -> usize {
        rank / self.m()
    }
    /// Local id of a rank (globalID mod M).
    pub fn local(&self, rank: usize) -> usize {
        rank % self.m()
    }
    /// Rank of member l of group g.
    pub fn rank(&self, g: usize, l: usize) -> usize {
        g * self.m() + l
    }
}

/// A box of the volume in global voxel indices: positions lo ≤ p ≤ hi.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KdBox {
    pub lo: [i64; 3],
    pub hi: [i64; 3],
}

/// Split planes keyed by (first group, group count) of the node they split.
pub type Planes = Vec<(usize, usize, Plane)>;

/// A split plane of the Kd tree: `axis` = `pos`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plane {
    pub axis: usize,
    pub pos: i64,
}

fn split_rec(
    b: KdBox,
    g0: usize,
    count: usize,
    boxes: &mut [KdBox],
    planes: &mut Planes,
) -> Result<()> {
    if count == 1 {
        boxes[g0] = b;
        return Ok(());
    }
    // Longest dimension first (ties: x before y before z).
    let ext = [0, 1, 2].map(|a| b.hi[a] - b.lo[a]);
    let axis = (0..3).fold(0, |m, a| if ext[a] > ext[m] { a } else { m });
    if ext[axis] < 2 {
        return Err(CommError::Partition(format!(
            "the volume is too small to split into this many groups (box {:?}..{:?})",
            b.lo, b.hi
        )));
    }
    let pos = b.lo[axis] + ext[axis] / 2;
    planes.push((g0, count, Plane { axis, pos }));
    let (mut lo, mut hi) = (b, b);
    lo.hi[axis] = pos;
    hi.lo[axis] = pos;
    // Lower global ids take the lower half (3.3).
    split_rec(lo, g0, count / 2, boxes, planes)?;
    split_rec(hi, g0 + count / 2, count / 2, boxes, planes)
}

/// The Kd split of a volume with `cells` (dims − 1) into `groups` boxes,
/// plus the split planes keyed by (first group, group count) of the node
/// they split.
pub fn kd_tree(cells: [i64; 3], groups: usize) -> Result<(Vec<KdBox>, Planes)> {
    if groups == 0 || !groups.is_power_of_two() {
        return Err(CommError::Partition(format!(
            "{groups} groups: must be a power of two"
        )));
    }
    let mut boxes = vec![
        KdBox {
            lo: [0; 3],
            hi: cells
        };
        groups
    ];
    let mut planes = Vec::new();
    split_rec(
        KdBox {
            lo: [0; 3],
            hi: cells,
        },
        0,
        groups,
        &mut boxes,
        &mut planes,
    )?;
    Ok((boxes, planes))
}

/// The Kd boxes of the groups.
pub fn kd_split(cells: [i64; 3], groups: usize) -> Result<Vec<KdBox>> {
    Ok(kd_tree(cells, groups)?.0)
}

/// The plane that separates group g from its binary-swap partner at stage
/// s (partner = g XOR 2^s): the split of the tree node holding both.
pub fn swap_plane(planes: &[(usize, usize, Plane)], g: usize, s: u32) -> Plane {
    let size = 2usize << s;
    let first = g & !(size - 1);
    planes
        .iter()
        .find(|(g0, c, _)| *g0 == first && *c == size)
        .map(|p| p.2)
        .expect("every swap stage has a split plane")
}

/// Front-to-back order of all groups for a view: `lower_first(plane)`
/// says whether the lower side of a plane is nearer the eye.
pub fn kd_order(
    planes: &[(usize, usize, Plane)],
    groups: usize,
    lower_first: &dyn Fn(Plane) -> bool,
) -> Vec<usize> {
    fn rec(
        planes: &[(usize, usize, Plane)],
        g0: usize,
        count: usize,
        lf: &dyn Fn(Plane) -> bool,
        out: &mut Vec<usize>,
    ) {
        if count == 1 {
            out.push(g0);
            return;
        }
        let p = planes
            .iter()
            .find(|(a, c, _)| *a == g0 && *c == count)
            .expect("node has a plane")
            .2;
        let (a, b) = (g0, g0 + count / 2);
        let (first, second) = if lf(p) { (a, b) } else { (b, a) };
        rec(planes, first, count / 2, lf, out);
        rec(planes, second, count / 2, lf, out);
    }
    let mut out = Vec::with_capacity(groups);
    rec(planes, 0, groups, lower_first, &mut out);
    out
}

/// A member's pixels: screen pixels (ox + a·sx, oy + b·sy).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelPattern {
    pub ox: u32,
    pub sx: u32,
    pub oy: u32,
    pub sy: u32,
}

impl PixelPattern {
    /// Partial image size on a w×h screen.
    pub fn partial_size(&self, w: u32, h: u32) -> (u32, u32) {
        (
            w.saturating_sub(self.ox).div_ceil(self.sx),
            h.saturating_sub(self.oy).div_ceil(self.sy),
        )
    }
}

/// Pixel interleaving (3.5, Figure 2): bit b of the local id picks the
/// even (0) or odd (1) half of the pixels along the b-th split dimension;
/// dimensions alternate, starting with columns when `columns_first` (the
/// projected box is wider than tall) and rows otherwise.
pub fn pixel_pattern(local: usize, i: u32, columns_first: bool) -> PixelPattern {
    let mut p = PixelPattern {
        ox: 0,
        sx: 1,
        oy: 0,
        sy: 1,
    };
    for b in 0..i {
        let bit = ((local >> b) & 1) as u32;
        if b.is_multiple_of(2) == columns_first {
            p.ox += bit * p.sx;
            p.sx *= 2;
        } else {
            p.oy += bit * p.sy;
            p.sy *= 2;
        }
    }
    p
}

/// A rectangle [x0,x1)×[y0,y1) of a partial image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Rect {
    /// Pixel count.
    pub fn area(&self) -> usize {
        (self.x1 - self.x0) as usize * (self.y1 - self.y0) as usize
    }
    /// Width.
    pub fn w(&self) -> u32 {
        self.x1 - self.x0
    }
}

/// Splits a region for binary-swap stage s: dimensions alternate, starting
/// with x when `x_first` (3.7: "according to the bounding box of the full
/// volume, we start splitting either horizontally or vertically and
/// alternate"). Returns (lower half, upper half).
pub fn swap_halves(r: Rect, s: u32, x_first: bool) -> (Rect, Rect) {
    if s.is_multiple_of(2) == x_first {
        let mid = r.x0 + (r.x1 - r.x0) / 2;
        (Rect { x1: mid, ..r }, Rect { x0: mid, ..r })
    } else {
        let mid = r.y0 + (r.y1 - r.y0) / 2;
        (Rect { y1: mid, ..r }, Rect { y0: mid, ..r })
    }
}

/// The region group g keeps after `stages` binary-swap stages of a
/// `full` region: at stage s the group with bit s clear keeps the lower
/// half.
pub fn swap_region(full: Rect, g: usize, stages: u32, x_first: bool) -> Rect {
    let mut r = full;
    for s in 0..stages {
        let (lo, hi) = swap_halves(r, s, x_first);
        r = if (g >> s) & 1 == 0 { lo } else { hi };
    }
    r
}

/// The bits of the global rank, in the order the gather to rank 0 folds
/// them: first the group bits (joining the binary-swap tiles of one local
/// id, last stage first), then the local-id bits (joining the interleaved
/// partial images).
pub fn gather_steps(l: &Layout) -> Vec<u32> {
    let mut v: Vec<u32> = (0..l.stages()).rev().map(|s| l.i + s).collect();
    v.extend((0..l.i).rev());
    v
}

/// One gather step for a rank: send everything to `peer`, receive from
/// `peer`, or nothing (already sent).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GatherRole {
    Send { peer: usize },
    Recv { peer: usize },
    Idle,
}

/// Role of `rank` at gather step t (binomial tree over [`gather_steps`]).
pub fn gather_role(steps: &[u32], rank: usize, t: usize) -> GatherRole {
    if steps[..t].iter().any(|&b| (rank >> b) & 1 == 1) {
        return GatherRole::Idle;
    }
    let bit = 1usize << steps[t];
    if rank & bit != 0 {
        GatherRole::Send { peer: rank ^ bit }
    } else {
        GatherRole::Recv { peer: rank ^ bit }
    }
}

/// The ranks whose tiles `rank` holds after the first `t` gather steps,
/// in buffer order (own tiles first, then each received batch in turn).
pub fn gather_tiles(steps: &[u32], rank: usize, t: usize) -> Vec<usize> {
    if t == 0 {
        return vec![rank];
    }
    let mut v = gather_tiles(steps, rank, t - 1);
    if let GatherRole::Recv { peer } = gather_role(steps, rank, t - 1) {
        v.extend(gather_tiles(steps, peer, t - 1));
    }
    v
}
