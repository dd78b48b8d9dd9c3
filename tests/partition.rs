//! Partition maths as pure functions (IceT convention), including the
//! paper's Figure 2 and Figure 3 layouts.
use comm::partition::*;

#[test]
fn layout_checks_and_ids() {
    assert!(Layout::new(6, 0).is_err());
    assert!(Layout::new(0, 0).is_err());
    let e = Layout::new(8, 4).unwrap_err().to_string();
    assert!(e.contains("between 0 and log2 N = 3"), "{e}");
    let l = Layout::new(8, 1).unwrap();
    assert_eq!((l.m(), l.g(), l.stages()), (2, 4, 2));
    // localID = globalID mod M (3.2); rank g·M + l.
    assert_eq!(
        (0..8).map(|r| l.local(r)).collect::<Vec<_>>(),
        vec![0, 1, 0, 1, 0, 1, 0, 1]
    );
    assert_eq!(
        (0..8).map(|r| l.group(r)).collect::<Vec<_>>(),
        vec![0, 0, 1, 1, 2, 2, 3, 3]
    );
    for n in [1usize, 2, 4, 8, 16] {
        for i in 0..=n.trailing_zeros() {
            let l = Layout::new(n, i).unwrap();
            assert_eq!(l.stages(), n.trailing_zeros() - i);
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
    assert_eq!(swap_plane(&planes, 0, 2), Plane { axis: 0, pos: 32 });
    assert_eq!(swap_plane(&planes, 0, 1), Plane { axis: 1, pos: 32 });
    assert_eq!(swap_plane(&planes, 0, 0), Plane { axis: 2, pos: 32 });
    assert_eq!(swap_plane(&planes, 7, 0), Plane { axis: 2, pos: 32 });
    assert!(kd_split([2, 2, 2], 16).is_err());
    // Odd sizes: boxes tile the volume exactly.
    for g in [2usize, 4, 8, 16] {
        let b = kd_split([67, 13, 92], g).unwrap();
        let vol: i64 = b
            .iter()
            .map(|x| (0..3).map(|a| x.hi[a] - x.lo[a]).product::<i64>())
            .sum();
        assert_eq!(vol, 67 * 13 * 92, "{g} groups do not tile the volume");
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
    // local id 0), 1 and 3 composite; one stage.
    let l = Layout::new(4, 1).unwrap();
    assert_eq!(l.stages(), 1);
    assert_eq!((l.rank(1, 0), l.rank(1, 1)), (2, 3));
    let full = Rect {
        x0: 0,
        y0: 0,
        x1: 8,
        y1: 4,
    };
    let r0 = swap_region(full, 0, 1, true);
    let r1 = swap_region(full, 1, 1, true);
    assert_eq!(
        (r0, r1),
        (
            Rect {
                x0: 0,
                y0: 0,
                x1: 4,
                y1: 4
            },
            Rect {
                x0: 4,
                y0: 0,
                x1: 8,
                y1: 4
            }
        )
    );
    // Gather: group bits first, then local bits; rank 0 ends with every
    // tile exactly once.
    let steps = gather_steps(&l);
    assert_eq!(steps, vec![1, 0]);
    let mut tiles = gather_tiles(&steps, 0, steps.len());
    assert_eq!(tiles, vec![0, 2, 1, 3]);
    tiles.sort();
    assert_eq!(tiles, vec![0, 1, 2, 3]);
}

#[test]
fn swap_regions_partition_and_gather_covers_all_ranks() {
    for n in [1usize, 2, 4, 8, 16, 32] {
        for i in 0..=n.trailing_zeros() {
            let l = Layout::new(n, i).unwrap();
            let full = Rect {
                x0: 0,
                y0: 0,
                x1: 37,
                y1: 23,
            };
            let mut cover = vec![0u8; 37 * 23];
            for g in 0..l.g() {
                let r = swap_region(full, g, l.stages(), n % 3 == 0);
                for y in r.y0..r.y1 {
                    for x in r.x0..r.x1 {
                        cover[(y * 37 + x) as usize] += 1;
                    }
                }
            }
            assert!(cover.iter().all(|&c| c == 1), "N={n} i={i}");
            let steps = gather_steps(&l);
            let mut t = gather_tiles(&steps, 0, steps.len());
            t.sort();
            assert_eq!(t, (0..n).collect::<Vec<_>>(), "N={n} i={i}");
            // Each non-zero rank sends exactly once.
            for r in 1..n {
                let sends = (0..steps.len())
                    .filter(|&k| matches!(gather_role(&steps, r, k), GatherRole::Send { .. }))
                    .count();
                assert_eq!(sends, 1, "N={n} i={i} rank {r}");
            }
        }
    }
}
