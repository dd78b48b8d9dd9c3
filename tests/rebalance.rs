//! Re-balancing between frames (#14, `driver::frame::rebalance`): the
//! damped planner, the cost field, and the loop of measure → move →
//! measure on a cost that is known exactly, where it must converge; the
//! renders themselves are checked in tests/cli.rs and tests/mpi.rs.
use comm::partition::{self, Balance, KdBox};
use driver::frame::rebalance::{imbalance, RebalanceMode, Rebalancer, DAMPING, TRIGGER};
use driver::prepare::{self, Manifest, Split};
use kernel::interleave::Filter;

/// A manifest of the paper's split (voxel medians).
fn voxel_manifest(dims: [usize; 3], ranks: usize, i: u32) -> Manifest {
    let layout = partition::Layout::new(ranks, i).unwrap();
    let cells = dims.map(|d| d as i64 - 1);
    let split = Split::voxels(cells, layout).unwrap();
    prepare::plan("test", dims, [1.0; 3], layout, Filter::Tent, &split).unwrap()
}

/// A cost concentrated off centre: a blob at (0.7, 0.3, 0.6) of the
/// volume on a floor of 5 % (like a skull's dense front on empty air),
/// summed over every cell of a box (the truth the frames would measure).
fn true_cost(b: &KdBox, cells: [i64; 3]) -> f64 {
    let c = [0.7, 0.3, 0.6];
    let mut s = 0.0;
    for z in b.lo[2]..b.hi[2] {
        for y in b.lo[1]..b.hi[1] {
            for x in b.lo[0]..b.hi[0] {
                let p = [x, y, z];
                let r2: f64 = (0..3)
                    .map(|a| {
                        let u = (p[a] as f64 + 0.5) / cells[a] as f64 - c[a];
                        u * u
                    })
                    .sum();
                s += 0.05 + (-r2 / 0.02).exp();
            }
        }
    }
    s
}

/// Every rank's cost under manifest `m` (a group's members share its box).
fn costs(m: &Manifest) -> Vec<f64> {
    let (boxes, _) = m.tree().unwrap();
    let cells = m.cells();
    let layout = m.layout().unwrap();
    (0..m.ranks)
        .map(|r| true_cost(&boxes[layout.group(r)], cells) / layout.m() as f64)
        .collect()
}

fn group_imbalance(m: &Manifest) -> f64 {
    let c = costs(m);
    imbalance(&Rebalancer::group_costs(m, &c).unwrap())
}

/// Measure, move, measure: from the voxel split of a cost that is far
/// from even, the planes reach a split whose imbalance is below the
/// trigger within 30 moves and then stop moving, for N not a power of two
/// and i > 0 too; every split still tiles the volume.
#[test]
fn moves_converge_on_a_known_cost() {
    for (ranks, i) in [(8, 0), (6, 1), (12, 0)] {
        let dims = [49, 41, 37];
        let mut m = voxel_manifest(dims, ranks, i);
        let start = group_imbalance(&m);
        assert!(
            start > 0.3,
            "N={ranks}: the test cost must start uneven ({start})"
        );
        let mut rb = Rebalancer::new(RebalanceMode::Work, m.cells());
        let mut moves = 0;
        for _ in 0..30 {
            let c = costs(&m);
            match rb.observe(&m, rb.moves, &c).unwrap() {
                Some(next) => {
                    moves += 1;
                    m = next;
                }
                None => break,
            }
            // The boxes still tile the volume: their cells add up.
            let (boxes, _) = m.tree().unwrap();
            let cells: i64 = boxes
                .iter()
                .map(|b| (0..3).map(|a| b.hi[a] - b.lo[a]).product::<i64>())
                .sum();
            assert_eq!(cells, m.cells().iter().product::<i64>());
        }
        let end = group_imbalance(&m);
        assert!(moves >= 2, "N={ranks}: {moves} moves");
        assert!(
            end < TRIGGER,
            "N={ranks} i={i}: imbalance {start:.3} -> {end:.3} after {moves} moves"
        );
        // Balanced: more frames of the same costs move nothing.
        for _ in 0..3 {
            assert!(rb.observe(&m, rb.moves, &costs(&m)).unwrap().is_none());
        }
        assert_eq!(rb.moves, moves);
        // The manifest names the split it started from and lists one
        // plane per node.
        assert_eq!(m.balance, "voxels");
        assert_eq!(m.planes.len(), ranks / (1 << i) - 1);
    }
}

/// A decision by time waits for a window of frames of the newest split
/// and takes each rank's median: one slow frame of one rank moves
/// nothing; frames of a split older than the newest are ignored.
#[test]
fn time_decisions_use_the_median_of_a_window() {
    let m = voxel_manifest([33, 33, 33], 4, 0);
    let even = vec![1.0; 4];
    let mut spike = even.clone();
    spike[2] = 3.0;
    let window = RebalanceMode::Time.window();
    assert!(window >= 3);
    let mut rb = Rebalancer::new(RebalanceMode::Time, m.cells());
    // One spike among even frames: never a move.
    for f in 0..3 * window {
        let c = if f % window == 0 { &spike } else { &even };
        assert!(rb.observe(&m, 0, c).unwrap().is_none(), "frame {f}");
    }
    // A rank that is slow every frame: a move once the window is full.
    let mut rb = Rebalancer::new(RebalanceMode::Time, m.cells());
    for f in 0..window - 1 {
        assert!(rb.observe(&m, 0, &spike).unwrap().is_none(), "frame {f}");
    }
    let moved = rb.observe(&m, 0, &spike).unwrap().expect("a move");
    assert_ne!(moved.planes, m.planes.clone());
    assert_eq!(rb.moves, 1);
    // Frames still rendered with the old split change nothing.
    for _ in 0..2 * window {
        assert!(rb.observe(&m, 0, &spike).unwrap().is_none());
    }
    // The slow rank's box shrank.
    let (old, _) = m.tree().unwrap();
    let (new, _) = moved.tree().unwrap();
    let vol = |b: &KdBox| (0..3).map(|a| b.hi[a] - b.lo[a]).product::<i64>();
    assert!(vol(&new[2]) < vol(&old[2]), "{:?} -> {:?}", old[2], new[2]);
    // Costs for the wrong number of ranks are an error, not a panic.
    assert!(rb.observe(&moved, 1, &[1.0; 3]).is_err());
}

/// The damped planner moves a plane part of the way: with damping 1 it
/// is `kd_tree_with`, with DAMPING the plane lands between the old plane
/// and the target; a damping outside (0, 1] is refused.
#[test]
fn damped_planes_move_part_of_the_way() {
    let cells = [100, 20, 20];
    let (_, old) = partition::kd_tree(cells, 2).unwrap();
    assert_eq!(old[0].2.pos, 50);
    // All the work in x < 20: the target plane is near 10.
    let est = |b: &KdBox, _: usize| (b.hi[0].min(20) - b.lo[0].min(20)).max(0) as f64;
    let bal = Balance::Measure(&est);
    let (_, full) = partition::kd_tree_with(cells, 2, &bal).unwrap();
    let (_, same) = partition::kd_tree_toward(cells, 2, &bal, &old, 1.0).unwrap();
    assert_eq!(full, same);
    let target = full[0].2.pos;
    assert!(target < 15, "{target}");
    let (_, half) = partition::kd_tree_toward(cells, 2, &bal, &old, DAMPING).unwrap();
    let want = 50 + ((target - 50) as f64 * DAMPING).round() as i64;
    assert_eq!(half[0].2.pos, want);
    for bad in [0.0, -0.5, 1.5, f64::NAN] {
        assert!(partition::kd_tree_toward(cells, 2, &bal, &old, bad).is_err());
    }
}
