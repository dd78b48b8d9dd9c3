//! Re-balancing between frames (#14; Garcia & Shen 2002, section 5: "
//! interleaving in conjunction with heuristics to better partition the
//! data can present better load balancing"). A split placed before the
//! first frame — the voxel medians, or `--balance cost`'s probe — is an
//! estimate; the frames themselves measure what each group cost. Every
//! rank keeps the same [`Rebalancer`]: after frame k it learns every
//! rank's cost (render seconds on the wall clock or on its workers' CPU
//! clocks, or the kernel's work counts, which are the same on every
//! run), spreads each group's cost evenly over its box into a coarse
//! [`CostField`] (smoothed over frames), and, when that
//! field says the current boxes are uneven, moves every Kd plane part of
//! the way toward where the field shares the cost in proportion
//! ([`comm::partition::kd_tree_toward`]). Planes stay on the global voxel
//! grid and on each node's longest axis, so every sample still belongs to
//! exactly one box and the i = 0 image still equals the single-rank one.
//!
//! The new split is used from frame k + [`LAG`] on, on every rank and
//! with or without overlap: with overlap, frame k + 1 is already
//! rendering while frame k composites, so k + 2 is the first frame every
//! rank can switch at without waiting (`pipeline`). A rank whose box
//! moved builds its new share from the input (each rank reads only its
//! box, `load::share`); that reload is what moving data costs, reported
//! per frame as `reload_s` (a rank whose box did not move keeps its
//! share). Nothing weighs a move against the frames left: the window and
//! [`TRIGGER`] keep noise from moving planes, not the cost of a reload.
use crate::prepare::balance::{kernel_work, Split};
use crate::prepare::{self, Manifest};
use crate::{DriverError, Result};
use comm::partition::{self, Balance, KdBox};
use kernel::interleave::Filter;

/// Frames between the one whose costs move the planes and the first one
/// rendered with them (see the module doc).
pub const LAG: usize = 2;

/// Fraction of the way each plane moves toward the field's balance point
/// per update. The field spreads a group's cost evenly over its box, so it
/// is right about the boxes it measured and only a guess inside them; a
/// full step would trust that guess wholly. Half steps converge on the
/// synthetic cost of `tests/rebalance.rs` and on the renders of the
/// README's table.
pub const DAMPING: f64 = 0.5;

/// Weight of the newest decision's costs in the cost field (an
/// exponential moving average): the field remembers what earlier splits
/// measured in places the current boxes average over.
pub const SMOOTHING: f64 = 0.5;

/// Rounds of fitting the averaged field to the costs just measured
/// (`CostField::observe`): three bring every box within 0.5 % in the
/// unit test (0.03 % measured). A box thinner than a field cell cannot be fitted exactly
/// (the cell it shares with a neighbour has one density): 22 % off for a
/// box of one cell there.
pub const FIT_ROUNDS: usize = 3;

/// Frames of one split whose per-rank median time a `time` decision uses.
/// Measured in process on 2 cores (AMD EPYC, 1024², README table): one
/// frame's render times are 5–12 % uneven at N = 8 where each rank's
/// median over the frames is within 1–4 %, a spike on some rank in most
/// frames; planes moved from one frame's times would chase those, the
/// median of three ignores one. Work counts are exact: one frame.
pub const TIME_WINDOW: usize = 3;

/// Planes move only when the groups' measured costs (the window's
/// medians) are more uneven than this ((max − mean) / max): below it a
/// move costs a reload of every share it touches and buys less than the
/// timing noise. Measured as above (skull, N = 8, 48 frames): with 0.05
/// the planes kept moving every few frames at a split already within
/// 2 % (9 moves); with 0.08 the README table has 5–8 moves at N = 8 for
/// splits within 1.2–4.4 %.
pub const TRIGGER: f64 = 0.08;

/// Cells of the cost field per axis (at most; fewer for small volumes):
/// at N = 64 a 256³ volume's boxes are 4 per axis, 8 field cells each.
/// Every rank updates its own copy every frame, so it must stay small
/// (32³ cells: a fraction of a millisecond).
pub const FIELD_CELLS: usize = 32;

/// What the planes balance (`--rebalance`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RebalanceMode {
    /// Each rank's measured render seconds (what a frame waits for).
    Time,
    /// Each rank's render on its pool's CPU clocks: the workers' CPU
    /// seconds shared among them (`kernel::cpu_clock`), the render's time
    /// without the time its workers were not running (another guest of
    /// the hypervisor, another process). In process on a virtual machine
    /// that time is part of the frame-to-frame noise of short renders
    /// (README, "Re-balancing between frames").
    Cpu,
    /// The kernel's work ([`kernel_work`]): evaluated samples plus
    /// [`crate::prepare::balance::CELL_COST`] of each one the cell mask
    /// passed over, [`crate::prepare::balance::EMPTY_COST`] of each skipped one and
    /// [`crate::prepare::balance::RAY_COST`] of each ray set up. Free
    /// of timing noise and the same on every run, so
    /// MPI and in-process runs move their planes alike (tests/mpi.rs).
    Work,
}

impl RebalanceMode {
    /// Its name in flags and stats.
    pub fn name(self) -> &'static str {
        match self {
            RebalanceMode::Time => "time",
            RebalanceMode::Cpu => "cpu",
            RebalanceMode::Work => "work",
        }
    }
    /// `--rebalance`: off, time, cpu or work.
    pub fn parse(s: &str) -> Result<Option<Self>> {
        match s {
            "off" => Ok(None),
            "time" => Ok(Some(RebalanceMode::Time)),
            "cpu" if kernel::cpu_clock::available() => Ok(Some(RebalanceMode::Cpu)),
            "cpu" => Err(DriverError::Usage(
                "--rebalance cpu: this platform has no thread CPU clocks; use time".into(),
            )),
            "work" => Ok(Some(RebalanceMode::Work)),
            _ => Err(DriverError::Usage(format!(
                "--rebalance {s}: want off, time, cpu or work"
            ))),
        }
    }
    /// Frames of one split a decision looks at.
    pub fn window(self) -> usize {
        match self {
            RebalanceMode::Time | RebalanceMode::Cpu => TIME_WINDOW,
            RebalanceMode::Work => 1,
        }
    }
    /// What one rank's render cost under this mode: its wall or CPU
    /// seconds, or the kernel's work for its sample counts.
    pub fn cost(self, r: &super::raycast::Rendered) -> f64 {
        match self {
            RebalanceMode::Time => r.seconds,
            RebalanceMode::Cpu => r.cpu_seconds,
            RebalanceMode::Work => kernel_work(
                r.counts.samples,
                r.counts.evaluated,
                r.counts.cell_skipped,
                r.counts.rays,
            ),
        }
    }
}

/// A coarse, piecewise-constant density of cost over the volume's cells,
/// with a summed table so the cost of any box (fractional edges
/// included) is eight look-ups: the integral of a piecewise-constant
/// density is multilinear inside each field cell, so interpolating the
/// summed table there is exact.
#[derive(Clone, Debug)]
pub struct CostField {
    cells: [i64; 3],
    n: [usize; 3],
    /// Cost per volume cell, per field cell (x fastest).
    density: Vec<f64>,
    /// Integral from the origin to every field-grid node, (n + 1)³.
    summed: Vec<f64>,
    observed: bool,
}

impl CostField {
    /// An empty (uniform) field over a volume of `cells`.
    pub fn new(cells: [i64; 3]) -> Self {
        let cells = cells.map(|c| c.max(1));
        let n = cells.map(|c| (c.max(1) as usize).min(FIELD_CELLS));
        let mut f = CostField {
            cells,
            n,
            density: vec![1.0; n[0] * n[1] * n[2]],
            summed: Vec::new(),
            observed: false,
        };
        f.sum();
        f
    }
    /// Position of field-grid node `k` on `axis`, in volume cells.
    fn edge(&self, axis: usize, k: usize) -> f64 {
        self.cells[axis] as f64 * k as f64 / self.n[axis] as f64
    }
    /// Field cells [k0, k1) on `axis` that meet [lo, hi), each with the
    /// fraction of it inside.
    fn overlaps(&self, axis: usize, lo: i64, hi: i64) -> Vec<(usize, f64)> {
        let n = self.n[axis];
        let scale = n as f64 / self.cells[axis] as f64;
        let k0 = ((lo as f64 * scale).floor().max(0.0) as usize).min(n);
        let k1 = ((hi as f64 * scale).ceil().max(0.0) as usize).min(n);
        (k0..k1)
            .filter_map(|k| {
                let (a, b) = (self.edge(axis, k), self.edge(axis, k + 1));
                let o = (b.min(hi as f64) - a.max(lo as f64)).max(0.0) / (b - a);
                (o > 0.0).then_some((k, o))
            })
            .collect()
    }
    /// Folds in one frame: group g's box `boxes[g]` cost `costs[g]`,
    /// spread evenly over it. The boxes tile the volume, so every field
    /// cell gets the cost density of the boxes that cover it, weighted by
    /// how much of it each covers; the result is averaged with the field
    /// so far ([`SMOOTHING`]) and fitted back to this frame's costs.
    pub fn observe(&mut self, boxes: &[KdBox], costs: &[f64]) {
        let mut fresh = vec![0.0; self.density.len()];
        for (b, &c) in boxes.iter().zip(costs) {
            let vol: f64 = (0..3).map(|a| (b.hi[a] - b.lo[a]) as f64).product();
            if !(vol > 0.0 && c.is_finite() && c >= 0.0) {
                continue;
            }
            let d = c / vol;
            self.each_cell(b, |i, w| fresh[i] += d * w);
        }
        if fresh.iter().sum::<f64>() <= 0.0 {
            return;
        }
        if self.observed {
            for (d, f) in self.density.iter_mut().zip(&fresh) {
                *d = SMOOTHING * f + (1.0 - SMOOTHING) * *d;
            }
            // The average keeps where inside a box the earlier splits
            // found the cost, but it must give every box of this frame
            // the cost just measured, or the planes would be placed for
            // costs nobody measured (and could stay put while the frame
            // is uneven): scale each box's cells to its measured cost,
            // a cell that two boxes share by the mean of their factors
            // (iterative proportional fitting, a few rounds).
            let floor = 1e-9 * self.density.iter().sum::<f64>() / self.density.len() as f64;
            for d in &mut self.density {
                *d = d.max(floor);
            }
            for _ in 0..FIT_ROUNDS {
                self.sum();
                let mut factor = vec![0.0; self.density.len()];
                let mut weight = vec![0.0; self.density.len()];
                for (b, &c) in boxes.iter().zip(costs) {
                    let have = self.cost(b);
                    if !(have > 0.0 && c.is_finite() && c >= 0.0) {
                        continue;
                    }
                    let s = c / have;
                    self.each_cell(b, |i, w| {
                        factor[i] += s * w;
                        weight[i] += w;
                    });
                }
                for ((d, f), w) in self.density.iter_mut().zip(&factor).zip(&weight) {
                    if *w > 0.0 {
                        *d *= f / w;
                    }
                }
            }
        } else {
            self.density = fresh;
            self.observed = true;
        }
        self.sum();
    }
    /// Calls `f(cell index, fraction of the cell inside b)` for every
    /// field cell that meets box `b`.
    fn each_cell(&self, b: &KdBox, mut f: impl FnMut(usize, f64)) {
        let [nx, ny, _] = self.n;
        let (ox, oy, oz) = (
            self.overlaps(0, b.lo[0], b.hi[0]),
            self.overlaps(1, b.lo[1], b.hi[1]),
            self.overlaps(2, b.lo[2], b.hi[2]),
        );
        for &(z, wz) in &oz {
            for &(y, wy) in &oy {
                for &(x, wx) in &ox {
                    f((z * ny + y) * nx + x, wx * wy * wz);
                }
            }
        }
    }
    /// Rebuilds the summed table from the density.
    fn sum(&mut self) {
        let [nx, ny, nz] = self.n;
        let (sx, sy) = (nx + 1, ny + 1);
        let mut s = vec![0.0; sx * sy * (nz + 1)];
        let cellvol: f64 = (0..3)
            .map(|a| self.cells[a] as f64 / self.n[a] as f64)
            .product();
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let m = self.density[(z * ny + y) * nx + x] * cellvol;
                    let at = |x: usize, y: usize, z: usize| (z * sy + y) * sx + x;
                    s[at(x + 1, y + 1, z + 1)] = m
                        + s[at(x, y + 1, z + 1)]
                        + s[at(x + 1, y, z + 1)]
                        + s[at(x + 1, y + 1, z)]
                        - s[at(x, y, z + 1)]
                        - s[at(x, y + 1, z)]
                        - s[at(x + 1, y, z)]
                        + s[at(x, y, z)];
                }
            }
        }
        self.summed = s;
    }
    /// The integral from the origin to the point `p` (volume cells).
    fn integral(&self, p: [f64; 3]) -> f64 {
        let [nx, ny, _] = self.n;
        let (sx, sy) = (nx + 1, ny + 1);
        let mut k = [0usize; 3];
        let mut t = [0.0; 3];
        for a in 0..3 {
            let u = (p[a] / self.cells[a] as f64 * self.n[a] as f64).clamp(0.0, self.n[a] as f64);
            k[a] = (u.floor() as usize).min(self.n[a] - 1);
            t[a] = u - k[a] as f64;
        }
        let mut v = 0.0;
        for c in 0..8 {
            let (dx, dy, dz) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
            let w = [dx, dy, dz]
                .iter()
                .zip(t)
                .map(|(&d, t)| if d == 1 { t } else { 1.0 - t })
                .product::<f64>();
            v += w * self.summed[((k[2] + dz) * sy + k[1] + dy) * sx + k[0] + dx];
        }
        v
    }
    /// The field's cost of box `b`.
    pub fn cost(&self, b: &KdBox) -> f64 {
        let (lo, hi) = (b.lo.map(|v| v as f64), b.hi.map(|v| v as f64));
        let mut v = 0.0;
        for c in 0..8 {
            let p = [0, 1, 2].map(|a| if (c >> a) & 1 == 1 { hi[a] } else { lo[a] });
            // Inclusion-exclusion: + where an even number of the
            // coordinates are the box's low ones.
            let lows = 3 - (c as u32).count_ones();
            let sign = if lows.is_multiple_of(2) { 1.0 } else { -1.0 };
            v += sign * self.integral(p);
        }
        v
    }
}

/// (max − mean) / max of `v` (0 for no cost at all).
pub fn imbalance(v: &[f64]) -> f64 {
    let max = v.iter().cloned().fold(0.0, f64::max);
    if max <= 0.0 {
        return 0.0;
    }
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    (max - mean) / max
}

/// Every rank's copy of the re-balancing state: the same inputs give the
/// same planes on every rank (no float sum depends on timing or order).
pub struct Rebalancer {
    mode: RebalanceMode,
    field: CostField,
    /// Plane moves so far.
    pub moves: usize,
    /// Per-rank costs of the last frames rendered with the newest split.
    window: Vec<Vec<f64>>,
}

impl Rebalancer {
    /// For a volume of `cells`.
    pub fn new(mode: RebalanceMode, cells: [i64; 3]) -> Self {
        Rebalancer {
            mode,
            field: CostField::new(cells),
            moves: 0,
            window: Vec::new(),
        }
    }
    /// What each group of `m` cost: the mean of its members' costs (they
    /// render disjoint pixels of one box, 3.5).
    pub fn group_costs(m: &Manifest, per_rank: &[f64]) -> Result<Vec<f64>> {
        let layout = m.layout()?;
        let mm = layout.m();
        Ok((0..layout.g())
            .map(|g| (0..mm).map(|l| per_rank[layout.rank(g, l)]).sum::<f64>() / mm as f64)
            .collect())
    }
    /// Folds in a frame rendered with `m`, the split after `moves` plane
    /// moves, whose ranks cost `per_rank` (this mode's
    /// [`RebalanceMode::cost`] of every rank's figures, in rank order);
    /// returns the manifest of the moved split when the planes should
    /// move. Frames of an older split than the newest are ignored (with
    /// the lag they still arrive after a move), and a decision waits for
    /// [`RebalanceMode::window`] frames of the newest split: their
    /// per-rank medians are the costs.
    pub fn observe(
        &mut self,
        m: &Manifest,
        moves: usize,
        per_rank: &[f64],
    ) -> Result<Option<Manifest>> {
        if per_rank.len() != m.ranks {
            return Err(DriverError::Usage(format!(
                "re-balancing: {} costs for {} ranks",
                per_rank.len(),
                m.ranks
            )));
        }
        if moves != self.moves {
            return Ok(None);
        }
        self.window.push(per_rank.to_vec());
        if self.window.len() < self.mode.window() {
            return Ok(None);
        }
        let median: Vec<f64> = (0..m.ranks)
            .map(|r| {
                let mut v: Vec<f64> = self.window.iter().map(|w| w[r]).collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            })
            .collect();
        // A rolling window while the split stays.
        self.window.remove(0);
        let (boxes, planes) = m.tree()?;
        let costs = Self::group_costs(m, &median)?;
        self.field.observe(&boxes, &costs);
        // The trigger looks at what was measured, not at the smoothed
        // field (which still averages in splits that were balanced).
        if imbalance(&costs) < TRIGGER {
            return Ok(None);
        }
        let field = &self.field;
        let est = |b: &KdBox, _groups: usize| field.cost(b);
        // A move that cannot be made (a node too small for its groups
        // once its parent moved) is no move: the run goes on with the
        // split it has.
        let Ok((_, moved)) = partition::kd_tree_toward(
            m.cells(),
            boxes.len(),
            &Balance::Measure(&est),
            &planes,
            DAMPING,
        ) else {
            return Ok(None);
        };
        if moved == planes {
            return Ok(None);
        }
        self.moves += 1;
        self.window.clear();
        let split = Split {
            mode: m.balance()?,
            planes: moved,
        };
        let mut moved = prepare::plan(
            &m.volume,
            m.dims,
            m.spacing,
            m.layout()?,
            Filter::parse(&m.filter)?,
            &split,
        )?;
        moved.data_units = m.data_units;
        Ok(Some(moved))
    }
    /// Its mode.
    pub fn mode(&self) -> RebalanceMode {
        self.mode
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bx(lo: [i64; 3], hi: [i64; 3]) -> KdBox {
        KdBox { lo, hi }
    }

    /// Each mode reads its own figure of a render: the wall seconds, the
    /// CPU seconds, or the work of its counts.
    #[test]
    fn each_mode_costs_its_own_figure() {
        let r = super::super::raycast::Rendered {
            tile: comm::sparse::Tile {
                rect: comm::partition::Rect::EMPTY,
                px: Vec::new(),
            },
            seconds: 0.5,
            setup_seconds: 0.125,
            cpu_seconds: 0.25,
            counts: kernel::simd::Counts {
                samples: 1000,
                evaluated: 600,
                cell_skipped: 100,
                rays: 7,
                shaded: 0,
            },
            resident_bytes: 0,
        };
        assert_eq!(RebalanceMode::Time.cost(&r), 0.5);
        assert_eq!(RebalanceMode::Cpu.cost(&r), 0.25);
        assert_eq!(RebalanceMode::Work.cost(&r), kernel_work(1000, 600, 100, 7));
        use crate::prepare::balance::{CELL_COST, EMPTY_COST, RAY_COST};
        assert_eq!(kernel_work(1000, 600, 0, 0), 600.0 + EMPTY_COST * 400.0);
        assert_eq!(
            kernel_work(1000, 600, 100, 7),
            600.0 + CELL_COST * 100.0 + EMPTY_COST * 300.0 + RAY_COST * 7.0
        );
        for m in [RebalanceMode::Time, RebalanceMode::Cpu, RebalanceMode::Work] {
            assert_eq!(RebalanceMode::parse(m.name()).unwrap(), Some(m));
        }
    }

    #[test]
    fn uniform_field_costs_are_volumes() {
        let f = CostField::new([100, 50, 7]);
        let c = f.cost(&bx([10, 5, 1], [33, 50, 6]));
        assert!((c - 23.0 * 45.0 * 5.0).abs() < 1e-6, "{c}");
    }

    #[test]
    fn observed_cost_of_each_box_comes_back() {
        let cells = [64, 64, 64];
        let (boxes, _) = partition::kd_tree(cells, 8).unwrap();
        let costs: Vec<f64> = (0..8).map(|g| 1.0 + g as f64 * 3.0).collect();
        let mut f = CostField::new(cells);
        f.observe(&boxes, &costs);
        for (b, c) in boxes.iter().zip(&costs) {
            assert!((f.cost(b) - c).abs() < 1e-9 * c, "{} vs {c}", f.cost(b));
        }
        // Half of box 0 along x holds half its cost (the density is even
        // inside a box).
        let mut half = boxes[0];
        half.hi[0] = (half.lo[0] + half.hi[0]) / 2;
        assert!((f.cost(&half) - 0.5).abs() < 1e-9, "{}", f.cost(&half));
    }

    #[test]
    fn the_averaged_field_gives_each_box_its_measured_cost() {
        let cells = [60, 50, 40];
        let (a, planes) = partition::kd_tree(cells, 6).unwrap();
        let mut f = CostField::new(cells);
        f.observe(&a, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // A second split with planes off the first's and off the field's
        // grid.
        let est = |b: &KdBox, _: usize| {
            (0..3).map(|x| (b.hi[x] - b.lo[x]) as f64).product::<f64>()
                * (1.0 + 0.05 * b.lo[0] as f64)
        };
        let (b, _) =
            partition::kd_tree_toward(cells, 6, &Balance::Measure(&est), &planes, 0.5).unwrap();
        assert_ne!(a, b);
        let costs = [6.0, 1.0, 5.0, 2.0, 4.0, 3.0];
        f.observe(&b, &costs);
        for (bx, c) in b.iter().zip(costs) {
            let have = f.cost(bx);
            assert!((have - c).abs() < 0.005 * c, "{bx:?}: {have} for {c}");
        }
    }
}
