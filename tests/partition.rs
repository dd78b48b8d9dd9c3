//! Partition maths as pure functions (IceT convention), including the
//! paper's Figure 2 and Figure 3 layouts and the compositing schedules.
use comm::partition::*;
use comm::strategy::{radix_k, Strategy};

#[test]
fn layout_checks_and_ids() {
    assert!(Layout::new(0, 0).is_err());
    // Any N = G·2^i: 12 ranks allow i = 0, 1, 2 and nothing else.
    for i in 0..=2 {
        let l = Layout::new(12, i).unwrap();
        assert_eq!((l.m(), l.g()), (1 << i, 12 >> i));
    }
    let e = Layout::new(12, 3).unwrap_err().to_string();
    assert!(e.contains("needs 2^3 to divide the rank count 12"), "{e}");
    assert!(e.contains("i can be 0 to 2"), "{e}");
    let e = Layout::new(7, 1).unwrap_err().to_string();
    assert!(e.contains("i must be 0"), "{e}");
    let e = Layout::new(8, 4).unwrap_err().to_string();
    assert!(e.contains("i can be 0 to 3"), "{e}");
    let l = Layout::new(8, 1).unwrap();
    assert_eq!((l.m(), l.g()), (2, 4));
    // localID = globalID mod M (3.2); rank g·M + l.
    assert_eq!(
        (0..8).map(|r| l.local(r)).collect::<Vec<_>>(),
        vec![0, 1, 0, 1, 0, 1, 0, 1]
    );
    assert_eq!(
        (0..8).map(|r| l.group(r)).collect::<Vec<_>>(),
        vec![0, 0, 1, 1, 2, 2, 3, 3]
    );
    for n in [1usize, 2, 3, 4, 6, 8, 12, 16, 24] {
        for i in 0..=n.trailing_zeros() {
            let l = Layout::new(n, i).unwrap();
            assert_eq!(l.g() * l.m(), n);
        }
    }
}

#[test]
fn kd_split_longest_first_lower_ids_low() {
    let b = kd_split([100, 60, 40], 4).unwrap();
    // First split x at 50 (longest), then y (60 > 50 > 40) at 30.
    assert_eq!(
        b[0],
        KdBox {
            lo: [0, 0, 0],
            hi: [50, 30, 40]
        }
    );
    assert_eq!(
        b[1],
        KdBox {
            lo: [0, 30, 0],
            hi: [50, 60, 40]
        }
    );
    assert_eq!(
        b[2],
        KdBox {
            lo: [50, 0, 0],
            hi: [100, 30, 40]
        }
    );
    assert_eq!(
        b[3],
        KdBox {
            lo: [50, 30, 0],
            hi: [100, 60, 40]
        }
    );
    // A cube alternates x, y, z.
    let (_, planes) = kd_tree([64, 64, 64], 8).unwrap();
    let plane = |g0: usize, c: usize| planes.iter().find(|p| p.0 == g0 && p.1 == c).unwrap().2;
    assert_eq!(plane(0, 8), Plane { axis: 0, pos: 32 });
    assert_eq!(plane(0, 4), Plane { axis: 1, pos: 32 });
    assert_eq!(plane(0, 2), Plane { axis: 2, pos: 32 });
    assert_eq!(plane(6, 2), Plane { axis: 2, pos: 32 });
    assert!(kd_split([2, 2, 2], 16).is_err());
    assert!(kd_split([2, 2, 2], 0).is_err());
    // 3 groups: one below a plane at a third, two above it.
    let b = kd_split([90, 30, 30], 3).unwrap();
    assert_eq!((b[0].lo[0], b[0].hi[0]), (0, 30));
    assert_eq!(
        (b[1].lo[0], b[1].hi[0], b[2].lo[0], b[2].hi[0]),
        (30, 60, 60, 90)
    );
    // Any G: boxes tile the volume exactly, each holds its share of cells
    // to within a plane of the largest box.
    for g in 1usize..=24 {
        let dims = [67i64, 13, 92];
        let b = kd_split(dims, g).unwrap();
        let size = |x: &KdBox| (0..3).map(|a| x.hi[a] - x.lo[a]).product::<i64>();
        let vol: i64 = b.iter().map(size).sum();
        assert_eq!(vol, 67 * 13 * 92, "{g} groups do not tile the volume");
        let share = vol as f64 / g as f64;
        for x in &b {
            let plane = (0..3).map(|a| size(x) / (x.hi[a] - x.lo[a])).max().unwrap() as f64;
            let d = (size(x) as f64 - share).abs();
            assert!(
                d <= 2.0 * plane,
                "G={g}: box {x:?} holds {} cells, share {share:.0}",
                size(x)
            );
        }
    }
}

#[test]
fn kd_order_is_front_to_back() {
    let (_, planes) = kd_tree([64, 64, 64], 8).unwrap();
    // Looking along +x, +y, +z (lower side first everywhere): 0..8 with
    // the x split outermost.
    assert_eq!(
        kd_order(&planes, 8, &|_| true),
        vec![0, 1, 2, 3, 4, 5, 6, 7]
    );
    assert_eq!(
        kd_order(&planes, 8, &|_| false),
        vec![7, 6, 5, 4, 3, 2, 1, 0]
    );
    // Only x reversed: the upper x half (groups 4..8) comes first.
    assert_eq!(
        kd_order(&planes, 8, &|p| p.axis != 0),
        vec![4, 5, 6, 7, 0, 1, 2, 3]
    );
    // An uneven tree (6 = 3 + 3, 3 = 1 + 2): every group once, the lower
    // third of each half first when looking up the axes.
    let (_, planes) = kd_tree([96, 64, 64], 6).unwrap();
    assert_eq!(kd_order(&planes, 6, &|_| true), vec![0, 1, 2, 3, 4, 5]);
    assert_eq!(kd_order(&planes, 6, &|_| false), vec![5, 4, 3, 2, 1, 0]);
}

#[test]
fn figure_2_pixel_interleaving_of_four_members() {
    // Horizontal first: even members take the left (even) columns, odd
    // the right (odd); then rows.
    let p: Vec<_> = (0..4).map(|l| pixel_pattern(l, 2, true)).collect();
    assert_eq!(
        p[0],
        PixelPattern {
            ox: 0,
            sx: 2,
            oy: 0,
            sy: 2
        }
    );
    assert_eq!(
        p[1],
        PixelPattern {
            ox: 1,
            sx: 2,
            oy: 0,
            sy: 2
        }
    );
    assert_eq!(
        p[2],
        PixelPattern {
            ox: 0,
            sx: 2,
            oy: 1,
            sy: 2
        }
    );
    assert_eq!(
        p[3],
        PixelPattern {
            ox: 1,
            sx: 2,
            oy: 1,
            sy: 2
        }
    );
    // Vertical first swaps the roles.
    assert_eq!(
        pixel_pattern(1, 1, false),
        PixelPattern {
            ox: 0,
            sx: 1,
            oy: 1,
            sy: 2
        }
    );
    // Every screen pixel belongs to exactly one member, for odd sizes too.
    for i in 0..=4u32 {
        let (w, h) = (13u32, 7u32);
        let mut owner = vec![0u32; (w * h) as usize];
        for l in 0..(1usize << i) {
            let pp = pixel_pattern(l, i, i % 2 == 0);
            let (pw, ph) = pp.partial_size(w, h);
            for b in 0..ph {
                for a in 0..pw {
                    owner[((pp.oy + b * pp.sy) * w + pp.ox + a * pp.sx) as usize] += 1;
                }
            }
        }
        assert!(owner.iter().all(|&c| c == 1), "i={i}: {owner:?}");
    }
}

#[test]
fn figure_3_four_ranks_interleave_one() {
    // 4 ranks, i = 1: groups {0,1} and {2,3}; 0 and 2 composite (same
    // local id 0), 1 and 3 composite; one round of two for every
    // strategy, the front rank keeping the upper band of rows.
    let l = Layout::new(4, 1).unwrap();
    assert_eq!((l.g(), l.rank(1, 0), l.rank(1, 1)), (2, 2, 3));
    let full = Rect::of_size(8, 4);
    for s in Strategy::ALL {
        let sc = s.compositor().schedule(l.g());
        assert_eq!(sc.rounds(), 1, "{}", s.name());
        assert_eq!(sc.final_band(0, full), Rect { y1: 2, ..full });
        assert_eq!(sc.final_band(1, full), Rect { y0: 2, ..full });
    }
}

#[test]
fn radix_k_factors_near_the_magic_k() {
    let f = |g| radix_k::factors(g, radix_k::MAGIC_K);
    assert_eq!(f(1), Vec::<usize>::new());
    assert_eq!(f(8), vec![8]);
    assert_eq!(f(64), vec![8, 8]);
    assert_eq!(f(12), vec![6, 2]);
    assert_eq!(f(24), vec![8, 3]);
    assert_eq!(f(7), vec![7]);
    assert_eq!(f(13), vec![13]);
    assert_eq!(f(34), vec![2, 17]);
    for g in 1..200 {
        assert_eq!(f(g).iter().product::<usize>(), g.max(1), "G={g}");
    }
}

#[test]
fn final_bands_tile_the_image_once_for_every_strategy_and_g() {
    for s in Strategy::ALL {
        for g in 1usize..=40 {
            let sc = s.compositor().schedule(g);
            assert_eq!(
                sc.factors.iter().product::<usize>() + sc.folded,
                g,
                "{} G={g}",
                s.name()
            );
            for (w, h) in [(37u32, 23u32), (5, 3), (64, 64)] {
                let full = Rect::of_size(w, h);
                let mut cover = vec![0u8; (w * h) as usize];
                for pos in 0..g {
                    let r = sc.final_band(pos, full);
                    for y in r.y0..r.y1 {
                        for x in r.x0..r.x1 {
                            cover[(y * w + x) as usize] += 1;
                        }
                    }
                }
                assert!(cover.iter().all(|&c| c == 1), "{} G={g} {w}x{h}", s.name());
            }
        }
    }
    // Binary swap folds G − 2^⌊log2 G⌋ pairs; direct send is one round.
    let bs = Strategy::BinarySwap.compositor().schedule(12);
    assert_eq!(
        (bs.folded, bs.factors.clone(), bs.rounds()),
        (4, vec![2, 2, 2], 4)
    );
    assert_eq!(
        Strategy::DirectSend.compositor().schedule(12).factors,
        vec![12]
    );
}

#[test]
fn row_bands_split_evenly() {
    let r = Rect {
        x0: 3,
        y0: 10,
        x1: 9,
        y1: 17,
    };
    let b = split_rows(r, 3);
    assert_eq!(
        b.iter().map(|x| (x.y0, x.y1)).collect::<Vec<_>>(),
        vec![(10, 12), (12, 14), (14, 17)]
    );
    assert!(b.iter().all(|x| x.x0 == 3 && x.x1 == 9));
    // More bands than rows: some are empty, the rows are still covered once.
    let b = split_rows(Rect::of_size(4, 2), 5);
    assert_eq!(
        b.iter()
            .filter(|x| !x.is_empty())
            .map(|x| x.area())
            .sum::<usize>(),
        8
    );
}

/// Cells of a box.
fn cells_of(b: &KdBox) -> i64 {
    (0..3).map(|a| b.hi[a] - b.lo[a]).product()
}

/// Cells of the part of `b` inside `c`.
fn overlap(b: &KdBox, c: &KdBox) -> i64 {
    (0..3)
        .map(|a| (b.hi[a].min(c.hi[a]) - b.lo[a].max(c.lo[a])).max(0))
        .product()
}

#[test]
fn uniform_work_splits_where_voxels_do() {
    let work = |b: &KdBox, _: usize| cells_of(b) as f64;
    for cells in [[100, 60, 40], [63, 63, 63], [255, 255, 92], [7, 300, 5]] {
        for groups in 1..=13 {
            let (vb, vp) = kd_tree(cells, groups).unwrap();
            let (cb, cp) = kd_tree_with(cells, groups, &Balance::Measure(&work)).unwrap();
            assert_eq!(vp.len(), cp.len());
            for (v, c) in vp.iter().zip(&cp) {
                // Same node, same axis; the voxel plane rounds down, the
                // balanced one to the better side.
                assert_eq!((v.0, v.1, v.2.axis), (c.0, c.1, c.2.axis));
                assert!(
                    (v.2.pos - c.2.pos).abs() <= 1,
                    "{cells:?} G={groups}: {v:?} vs {c:?}"
                );
            }
            assert_tiles(cells, &cb);
            assert_eq!(vb.len(), cb.len());
        }
    }
}

/// The boxes of any split tile the volume: the cells add up and no two
/// boxes overlap.
fn assert_tiles(cells: [i64; 3], boxes: &[KdBox]) {
    let total: i64 = boxes.iter().map(cells_of).sum();
    assert_eq!(total, cells.iter().product::<i64>());
    for (i, a) in boxes.iter().enumerate() {
        for b in &boxes[i + 1..] {
            let overlap = (0..3).all(|k| a.lo[k] < b.hi[k] && b.lo[k] < a.hi[k]);
            assert!(!overlap, "{a:?} overlaps {b:?}");
        }
    }
}

#[test]
fn measured_split_balances_concentrated_work() {
    // All the work in one corner eighth of a 256³ volume (a skull in a
    // big empty box) plus a little everywhere: the voxel split gives the
    // corner to few groups, the measured split shares it.
    let cells = [255, 255, 255];
    let corner = KdBox {
        lo: [0; 3],
        hi: [128; 3],
    };
    let w1 = |b: &KdBox| overlap(b, &corner) as f64 + 0.01 * cells_of(b) as f64;
    let work = |b: &KdBox, _: usize| w1(b);
    let whole = KdBox {
        lo: [0; 3],
        hi: cells,
    };
    let total = w1(&whole);
    for groups in [2usize, 3, 6, 8, 12, 64] {
        let (cb, _) = kd_tree_with(cells, groups, &Balance::Measure(&work)).unwrap();
        assert_tiles(cells, &cb);
        let max = cb.iter().map(w1).fold(0.0, f64::max);
        let mean = total / groups as f64;
        let (vb, _) = kd_tree(cells, groups).unwrap();
        let vmax = vb.iter().map(w1).fold(0.0, f64::max);
        // Imbalance (1 − mean/max) at most 5 % up to 12 groups, 15 % at
        // 64 (planes on whole cells); the voxel split is far worse.
        let tol = if groups <= 12 { 0.05 } else { 0.15 };
        assert!(1.0 - mean / max <= tol, "G={groups}: max {max} mean {mean}");
        assert!(
            vmax > 1.5 * max,
            "G={groups}: voxel max {vmax} vs balanced max {max}"
        );
    }
    // No work anywhere: the voxel split.
    let none = |_: &KdBox, _: usize| 0.0;
    for groups in [2usize, 5, 8] {
        assert_eq!(
            kd_tree_with(cells, groups, &Balance::Measure(&none)).unwrap(),
            kd_tree(cells, groups).unwrap()
        );
    }
}

#[test]
fn recorded_planes_replay_and_are_checked() {
    let cells = [100, 60, 40];
    let work = |b: &KdBox, c: usize| {
        (b.lo[0] * b.lo[1] + b.hi[2]) as f64 + (cells_of(b) * c as i64) as f64
    };
    for groups in [1usize, 2, 5, 8, 12] {
        let (b, p) = kd_tree_with(cells, groups, &Balance::Measure(&work)).unwrap();
        assert_tiles(cells, &b);
        assert_eq!(kd_tree_from_planes(cells, groups, &p).unwrap(), (b, p));
    }
    let (_, p) = kd_tree(cells, 4).unwrap();
    let err =
        |p: &[(usize, usize, Plane)]| kd_tree_from_planes(cells, 4, p).unwrap_err().to_string();
    assert!(
        err(&p[..2]).contains("no plane splits groups"),
        "{}",
        err(&p[..2])
    );
    let mut q = p.clone();
    q[0].2.axis = 2;
    assert!(err(&q).contains("longest axis"), "{}", err(&q));
    let mut q = p.clone();
    q[0].2.pos = 100;
    assert!(err(&q).contains("is not inside its node"), "{}", err(&q));
    let mut q = p.clone();
    q.push((7, 3, p[0].2));
    assert!(err(&q).contains("planes given"), "{}", err(&q));
}
