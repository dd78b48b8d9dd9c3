//! Partition maths of Garcia & Shen 2002, as pure functions.
//!
//! - [`Layout`]: N ranks, interleaving factor i, M = 2^i members per group,
//!   G = N/M groups, localID = globalID mod M (3.2, eqs. 1–2). Rank
//!   g·M + l is member l of group g. The paper takes N a power of two;
//!   here N is any G·2^i (12 ranks allow i = 0, 1, 2).
//! - [`kd_split`]: the Kd split of the volume into G boxes, longest
//!   dimension first, lower global ids in the lower part (3.3; Ma et al.
//!   1994). For G not a power of two a node of c groups splits into
//!   ⌊c/2⌋ and ⌈c/2⌉ groups with the plane in proportion, so every group
//!   gets the same share of cells to within two planes of its box
//!   (`tests/partition.rs`). [`kd_tree_with`] places the planes where
//!   estimated work is shared in proportion instead ([`Balance`]: the
//!   paper's closing remark, section 5), and [`kd_tree_toward`] moves
//!   recorded planes part of the way there (re-balancing between frames).
//! - [`pixel_pattern`]: the pixel set of a member: alternating columns and
//!   rows by the bits of its local id, longest side first (3.5, Figure 2).
//! - [`Rect`] and [`split_rows`]: the regions compositing hands out (3.7;
//!   the schedules themselves are in [`crate::strategy`]).
use crate::{CommError, Result};

/// Ranks, groups and members.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Ranks N = G·2^i.
    pub n: usize,
    /// Interleaving factor i: 2^i divides N.
    pub i: u32,
}

/// Largest rank count: 2^20 ranks already gives a 256³ volume boxes of
/// one voxel per axis; more can only be a typo (and would allocate a box
/// per group before anything else is checked).
pub const MAX_RANKS: usize = 1 << 20;

impl Layout {
    /// Checks 1 ≤ N ≤ [`MAX_RANKS`] and that 2^i divides N (a group's
    /// 2^i members split its pixels by halves, 3.5).
    pub fn new(n: usize, i: u32) -> Result<Self> {
        if n == 0 {
            return Err(CommError::Partition(
                "0 ranks: at least one is needed".into(),
            ));
        }
        if n > MAX_RANKS {
            return Err(CommError::Partition(format!(
                "{n} ranks: at most {MAX_RANKS} are supported"
            )));
        }
        let max = n.trailing_zeros();
        if i > max {
            let valid = if max == 0 {
                "i must be 0".to_string()
            } else {
                format!("i can be 0 to {max}")
            };
            return Err(CommError::Partition(format!(
                "interleaving factor {i} needs 2^{i} to divide the rank count {n}: for {n} rank{} {valid}",
                if n == 1 { "" } else { "s" }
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

// Where a Kd plane goes (#14; Garcia & Shen 2002, 3.3 and their closing
// remark). The paper's split halves the voxels of every node; with
// empty-space skipping and early termination a rank's time follows the
// voxels it actually samples, not the voxels it holds, and "interleaving
// in conjunction with heuristics to better partition the data can
// present better load balancing" (section 5). [`Balance::Measure`] puts
// each plane where an estimate of the work of the two sides is shared in
// proportion to their groups.
//
// Either way the planes lie on the global voxel grid and the split axis
// is the node's longest (the same rule as the paper's), so every sample
// still belongs to exactly one box and the i = 0 image still equals the
// single-rank image; only the positions move.

/// How the Kd split places its planes.
#[derive(Clone, Copy)]
pub enum Balance<'a> {
    /// At the proportional voxel count (the paper; pure function of the
    /// dims).
    Voxels,
    /// Where an estimate of the work is shared in proportion to the
    /// groups on each side: `f(b, c)` is the work of box `b` once split
    /// among `c` groups, summed over the pieces (any non-negative unit,
    /// any model: the driver's probes the frame's view). Work need not be
    /// additive (each rank's rays start transparent at its own box, so
    /// splitting a box adds work behind every new face), which is why
    /// each side is costed as the pieces it will become.
    Measure(&'a dyn Fn(&KdBox, usize) -> f64),
}

/// Coarse candidate planes per node, then as many again between the two
/// neighbours of the best: a plane within ext/256 of the best found by
/// 32 evaluations of each side, whatever the extent.
const CANDIDATES: i64 = 16;

impl Balance<'_> {
    /// The plane of a node `b` of `count` groups split along `axis` with
    /// `left` groups below: the cell boundary lo + t, 1 ≤ t < ext, that
    /// best shares the node's work in proportion left : count − left
    /// (least max(work below / left, work above / (count − left))). Keeps
    /// at least one cell per group on each side where the extent allows
    /// (so the children can still be split).
    pub fn plane(&self, b: &KdBox, axis: usize, left: usize, count: usize) -> i64 {
        let ext = b.hi[axis] - b.lo[axis];
        let voxels = b.lo[axis] + ext * left as i64 / count as i64;
        let work = match self {
            Balance::Voxels => return voxels,
            Balance::Measure(f) => f,
        };
        let (mut tmin, mut tmax) = (left as i64, ext - (count - left) as i64);
        if tmin > tmax {
            (tmin, tmax) = (1, ext - 1);
        }
        let score = |t: i64| {
            let (mut lo, mut hi) = (*b, *b);
            lo.hi[axis] = b.lo[axis] + t;
            hi.lo[axis] = b.lo[axis] + t;
            let right = count - left;
            (work(&lo, left) / left as f64).max(work(&hi, right) / right as f64)
        };
        // Best of evenly spaced candidates in [a, z].
        let best_of = |a: i64, z: i64, start: (f64, i64)| {
            let n = (z - a).min(CANDIDATES);
            let mut best = start;
            for k in 0..=n {
                let t = if n == 0 { a } else { a + (z - a) * k / n };
                let s = score(t);
                // Ties go to the voxel median's side (the paper's plane
                // where the work cannot tell).
                let tie = s == best.0
                    && (t - (voxels - b.lo[axis])).abs() < (best.1 - (voxels - b.lo[axis])).abs();
                if s < best.0 || tie {
                    best = (s, t);
                }
            }
            best
        };
        let coarse = best_of(tmin, tmax, (f64::INFINITY, voxels - b.lo[axis]));
        if coarse.0.is_nan() || coarse.0 <= 0.0 {
            // No work anywhere: halve the voxels.
            return voxels;
        }
        let gap = ((tmax - tmin) / CANDIDATES).max(1);
        let fine = best_of(
            (coarse.1 - gap).max(tmin),
            (coarse.1 + gap).min(tmax),
            coarse,
        );
        b.lo[axis] + fine.1
    }
    /// Its name in manifests and flags.
    pub fn name(&self) -> &'static str {
        match self {
            Balance::Voxels => "voxels",
            Balance::Measure(_) => "cost",
        }
    }
}

/// The axis a node of the Kd tree splits: its longest (ties: x before y
/// before z).
pub fn split_axis(b: &KdBox) -> usize {
    let ext = [0, 1, 2].map(|a| b.hi[a] - b.lo[a]);
    (0..3).fold(0, |m, a| if ext[a] > ext[m] { a } else { m })
}

/// Where a node's plane comes from: chosen by a [`Balance`] while the
/// tree is built, or replayed from recorded planes (a manifest's).
enum Planner<'a> {
    Choose(&'a Balance<'a>),
    Replay(&'a std::collections::HashMap<(usize, usize), Plane>),
    /// Chosen by the balance, then moved from the recorded plane of the
    /// node only this fraction of the way (a damped update, [`kd_tree_toward`]).
    Toward(
        &'a Balance<'a>,
        &'a std::collections::HashMap<(usize, usize), Plane>,
        f64,
    ),
}

fn split_rec(
    b: KdBox,
    g0: usize,
    count: usize,
    how: &Planner,
    boxes: &mut [KdBox],
    planes: &mut Planes,
) -> Result<()> {
    if count == 1 {
        boxes[g0] = b;
        return Ok(());
    }
    // Longest dimension first (ties: x before y before z).
    let ext = [0, 1, 2].map(|a| b.hi[a] - b.lo[a]);
    let axis = split_axis(&b);
    if ext[axis] < 2 {
        return Err(CommError::Partition(format!(
            "the volume is too small to split into this many groups (box {:?}..{:?})",
            b.lo, b.hi
        )));
    }
    // ⌊c/2⌋ groups below the plane, ⌈c/2⌉ above, the plane in proportion
    // to the voxels (for a power of two: the middle, as in the paper) or
    // to the work (`Balance::Measure`).
    let left = count / 2;
    let pos = match how {
        Planner::Choose(bal) => bal.plane(&b, axis, left, count),
        Planner::Toward(bal, from, damping) => {
            let target = bal.plane(&b, axis, left, count);
            match from.get(&(g0, count)) {
                // The node kept its axis and its old plane is still inside
                // it: move part of the way, keeping a cell per group on
                // each side where the extent allows (as `Balance::plane`).
                Some(p) if p.axis == axis && p.pos > b.lo[axis] && p.pos < b.hi[axis] => {
                    let moved = p.pos + ((target - p.pos) as f64 * damping).round() as i64;
                    let (tmin, tmax) = (b.lo[axis] + left as i64, b.hi[axis] - (count - left) as i64);
                    if tmin <= tmax {
                        moved.clamp(tmin, tmax)
                    } else {
                        // Fewer cells than groups: the balance's own
                        // choice, which already handles that.
                        target
                    }
                }
                _ => target,
            }
        }
        Planner::Replay(rec) => match rec.get(&(g0, count)) {
            Some(p) if p.axis == axis => p.pos,
            Some(p) => {
                return Err(CommError::Partition(format!(
                    "the plane of groups {g0}..{} is on axis {}, but that node's longest axis is {axis}",
                    g0 + count,
                    p.axis
                )))
            }
            None => {
                return Err(CommError::Partition(format!(
                    "no plane splits groups {g0}..{}",
                    g0 + count
                )))
            }
        },
    };
    if pos <= b.lo[axis] || pos >= b.hi[axis] {
        return Err(CommError::Partition(match how {
            Planner::Choose(_) | Planner::Toward(..) => format!(
                "the volume is too small to split into this many groups (box {:?}..{:?})",
                b.lo, b.hi
            ),
            Planner::Replay(_) => format!(
                "the plane of groups {g0}..{} at {pos} on axis {axis} is not inside its node {:?}..{:?}",
                g0 + count,
                b.lo,
                b.hi
            ),
        }));
    }
    planes.push((g0, count, Plane { axis, pos }));
    let (mut lo, mut hi) = (b, b);
    lo.hi[axis] = pos;
    hi.lo[axis] = pos;
    // Lower global ids take the lower part (3.3).
    split_rec(lo, g0, left, how, boxes, planes)?;
    split_rec(hi, g0 + left, count - left, how, boxes, planes)
}

/// The Kd split of a volume with `cells` (dims − 1) into `groups` boxes,
/// plus the split planes keyed by (first group, group count) of the node
/// they split; planes at the voxel medians (the paper's split).
pub fn kd_tree(cells: [i64; 3], groups: usize) -> Result<(Vec<KdBox>, Planes)> {
    kd_tree_with(cells, groups, &Balance::Voxels)
}

/// [`kd_tree`] with planes placed by `balance`.
pub fn kd_tree_with(
    cells: [i64; 3],
    groups: usize,
    balance: &Balance,
) -> Result<(Vec<KdBox>, Planes)> {
    build(cells, groups, &Planner::Choose(balance))
}

/// [`kd_tree_with`] between two frames (#14, re-balancing): each node's
/// plane goes where `balance` puts it, but from the node's plane in
/// `from` only `damping` (0 < damping ≤ 1) of the way there, rounded to
/// the voxel grid; a node that has no plane in `from` on the axis it now
/// splits takes the balance's plane. Damped steps keep a cost estimate
/// built from the last split's boxes from overshooting (the estimate is
/// only right where it was measured).
pub fn kd_tree_toward(
    cells: [i64; 3],
    groups: usize,
    balance: &Balance,
    from: &[(usize, usize, Plane)],
    damping: f64,
) -> Result<(Vec<KdBox>, Planes)> {
    if !(damping > 0.0 && damping <= 1.0) {
        return Err(CommError::Partition(format!(
            "damping {damping}: must be in (0, 1]"
        )));
    }
    build(
        cells,
        groups,
        &Planner::Toward(balance, &by_node(from), damping),
    )
}

/// Planes by the node they split, (first group, group count).
fn by_node(planes: &[(usize, usize, Plane)]) -> std::collections::HashMap<(usize, usize), Plane> {
    planes.iter().map(|&(a, c, p)| ((a, c), p)).collect()
}

/// The tree of recorded planes (a manifest's), checked: one plane per
/// node on the node's longest axis, strictly inside it, and nothing else.
pub fn kd_tree_from_planes(
    cells: [i64; 3],
    groups: usize,
    planes: &[(usize, usize, Plane)],
) -> Result<(Vec<KdBox>, Planes)> {
    let t = build(cells, groups, &Planner::Replay(&by_node(planes)))?;
    if t.1.len() != planes.len() {
        return Err(CommError::Partition(format!(
            "{} planes given where a tree of {groups} groups has {}",
            planes.len(),
            t.1.len()
        )));
    }
    Ok(t)
}

fn build(cells: [i64; 3], groups: usize, how: &Planner) -> Result<(Vec<KdBox>, Planes)> {
    if groups == 0 || groups > MAX_RANKS {
        return Err(CommError::Partition(format!(
            "{groups} groups: must be between 1 and {MAX_RANKS}"
        )));
    }
    let whole = KdBox {
        lo: [0; 3],
        hi: cells,
    };
    let mut boxes = vec![whole; groups];
    let mut planes = Vec::with_capacity(groups - 1);
    split_rec(whole, 0, groups, how, &mut boxes, &mut planes)?;
    Ok((boxes, planes))
}

/// The paper's split of any box (not only a whole volume) into `groups`
/// boxes.
pub fn kd_split_box(b: &KdBox, groups: usize) -> Result<Vec<KdBox>> {
    let ext = [0, 1, 2].map(|a| b.hi[a] - b.lo[a]);
    Ok(kd_split(ext, groups)?
        .into_iter()
        .map(|k| KdBox {
            lo: [0, 1, 2].map(|a| k.lo[a] + b.lo[a]),
            hi: [0, 1, 2].map(|a| k.hi[a] + b.lo[a]),
        })
        .collect())
}

/// The Kd boxes of the groups.
pub fn kd_split(cells: [i64; 3], groups: usize) -> Result<Vec<KdBox>> {
    Ok(kd_tree(cells, groups)?.0)
}

/// Front-to-back order of all groups for a view: `lower_first(plane)`
/// says whether the lower side of a plane is nearer the eye.
pub fn kd_order(
    planes: &[(usize, usize, Plane)],
    groups: usize,
    lower_first: &dyn Fn(Plane) -> bool,
) -> Vec<usize> {
    // Planes by the node they split: O(G) for the whole walk, however
    // many groups (the walk runs on every rank every frame).
    let by_node = by_node(planes);
    fn rec(
        planes: &std::collections::HashMap<(usize, usize), Plane>,
        g0: usize,
        count: usize,
        lf: &dyn Fn(Plane) -> bool,
        out: &mut Vec<usize>,
    ) {
        if count <= 1 {
            out.push(g0);
            return;
        }
        let p = planes[&(g0, count)];
        let left = count / 2;
        let (a, b) = ((g0, left), (g0 + left, count - left));
        let (first, second) = if lf(p) { (a, b) } else { (b, a) };
        rec(planes, first.0, first.1, lf, out);
        rec(planes, second.0, second.1, lf, out);
    }
    let mut out = Vec::with_capacity(groups);
    rec(&by_node, 0, groups, lower_first, &mut out);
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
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
    /// Height.
    pub fn h(&self) -> u32 {
        self.y1 - self.y0
    }
    /// The empty rectangle.
    pub const EMPTY: Rect = Rect {
        x0: 0,
        y0: 0,
        x1: 0,
        y1: 0,
    };
    /// [0, w)×[0, h).
    pub fn of_size(w: u32, h: u32) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        }
    }
    /// True when no pixel is inside.
    pub fn is_empty(&self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }
    /// The common part ([`Rect::EMPTY`] when there is none).
    pub fn intersect(&self, o: &Rect) -> Rect {
        let r = Rect {
            x0: self.x0.max(o.x0),
            y0: self.y0.max(o.y0),
            x1: self.x1.min(o.x1),
            y1: self.y1.min(o.y1),
        };
        if r.is_empty() {
            Rect::EMPTY
        } else {
            r
        }
    }
    /// The smallest rectangle holding both (an empty side adds nothing).
    pub fn union(&self, o: &Rect) -> Rect {
        if self.is_empty() {
            return *o;
        }
        if o.is_empty() {
            return *self;
        }
        Rect {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
    /// True when `o` lies inside (an empty `o` always does).
    pub fn contains(&self, o: &Rect) -> bool {
        o.is_empty() || (o.x0 >= self.x0 && o.y0 >= self.y0 && o.x1 <= self.x1 && o.y1 <= self.y1)
    }
}

/// Splits a region into `k` bands of whole rows, as even as rows allow
/// (band d gets rows ⌊h·d/k⌋..⌊h·(d+1)/k⌋; with fewer rows than k some
/// bands are empty). Compositing hands out bands of rows rather than the
/// paper's alternating halves (3.7) because a band of a row-major image
/// is one contiguous piece of memory, whatever k is, and a band of a
/// bounding rectangle is still a rectangle.
pub fn split_rows(r: Rect, k: usize) -> Vec<Rect> {
    let h = r.h() as u64;
    (0..k as u64)
        .map(|d| {
            let y0 = r.y0 + (h * d / k as u64) as u32;
            let y1 = r.y0 + (h * (d + 1) / k as u64) as u32;
            if y1 > y0 && r.w() > 0 {
                Rect { y0, y1, ..r }
            } else {
                Rect::EMPTY
            }
        })
        .collect()
}
