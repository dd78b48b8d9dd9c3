//! Compositing strategies against the plain reference (IceT convention:
//! every strategy, every rank count, the same answer), the sparse wire
//! format where it breaks, and the in-process exchange's zero copy.
use comm::counting::Counting;
use comm::local::LocalComm;
use comm::partition::Rect;
use comm::pixel::Rgba;
use comm::sparse::{self, Message, Tile};
use comm::strategy::{reference, CompositePlan, Precision, Strategy};
use comm::Communicator;

/// f32 compositing in rounds groups `over` differently from one running
/// sum (associative in exact arithmetic, not in f32): a few ulps of a
/// value ≤ 1 per round; 1e-5 leaves two orders of magnitude of room.
const F32_TOL: f32 = 1e-5;
/// Quantized wires round each channel to half a step per message. A
/// final pixel blends k − 1 received values in a round of k (one in a
/// fold), and `over` passes an input's error on at most doubled (once
/// through the colour, once through the opacity that scales what is
/// behind), so the error stays within step · Σ(k − 1) over the rounds.
fn quantized_tol(p: Precision, s: &comm::strategy::Schedule) -> f32 {
    // The coarsest channel's step (colour: its range is the widest).
    let range = comm::strategy::WIRE_RANGE[0];
    let step = match p {
        Precision::F32 => return F32_TOL,
        Precision::U16 => range / 65535.0,
        Precision::U8 => range / 255.0,
    };
    let received = s.folded + s.factors.iter().map(|k| k - 1).sum::<usize>();
    received.max(1) as f32 * step
}

/// A deterministic generator (xorshift) so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u32) -> u32 {
        (self.next() % n.max(1) as u64) as u32
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A partial image as a renderer leaves it: a random rectangle, with
/// transparent runs (air) and premultiplied colour inside.
fn random_tile(rng: &mut Rng, w: u32, h: u32) -> Tile {
    if rng.below(8) == 0 {
        return Tile::empty();
    }
    let (x0, y0) = (rng.below(w), rng.below(h));
    let (x1, y1) = (x0 + 1 + rng.below(w - x0), y0 + 1 + rng.below(h - y0));
    let rect = Rect { x0, y0, x1, y1 };
    let px = (0..rect.area())
        .map(|_| {
            if rng.below(3) == 0 {
                [0.0; 4]
            } else {
                let a = rng.unit();
                [a * rng.unit(), a * rng.unit(), a * rng.unit(), a]
            }
        })
        .collect();
    Tile { rect, px }
}

/// Runs a strategy on G in-process ranks; returns the composited image
/// assembled from every rank's final band, and the bands.
fn run(
    s: Strategy,
    tiles: &[Tile],
    order: &[usize],
    w: u32,
    h: u32,
    p: Precision,
) -> (Vec<Rgba>, Vec<Tile>) {
    let g = tiles.len();
    let comms = LocalComm::world(g).unwrap();
    let outs: Vec<Tile> = std::thread::scope(|sc| {
        let hs: Vec<_> = comms
            .into_iter()
            .enumerate()
            .map(|(rank, c)| {
                let plan = CompositePlan {
                    order: order.to_vec(),
                    me: order.iter().position(|&r| r == rank).unwrap(),
                    pw: w,
                    ph: h,
                    precision: p,
                };
                let tile = tiles[rank].clone();
                sc.spawn(move || s.compositor().composite(&c, &plan, tile).unwrap())
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let sched = s.compositor().schedule(g);
    let mut img = vec![[0.0f32; 4]; (w * h) as usize];
    for (rank, t) in outs.iter().enumerate() {
        let pos = order.iter().position(|&r| r == rank).unwrap();
        let band = sched.final_band(pos, Rect::of_size(w, h));
        assert!(
            band.contains(&t.rect),
            "{} G={g}: rank {rank} holds {:?} outside its band {band:?}",
            s.name(),
            t.rect
        );
        for y in t.rect.y0..t.rect.y1 {
            for x in t.rect.x0..t.rect.x1 {
                img[(y * w + x) as usize] = t.at(x, y);
            }
        }
    }
    (img, outs)
}

fn worst(a: &[Rgba], b: &[Rgba]) -> f32 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| (0..4).map(move |c| (x[c] - y[c]).abs()))
        .fold(0.0, f32::max)
}

#[test]
fn every_strategy_matches_the_reference_for_any_rank_count() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    let counts: Vec<usize> = (1..=13).chain([16, 24]).collect();
    for &g in &counts {
        for (w, h) in [(33u32, 21u32), (8, 40)] {
            let tiles: Vec<Tile> = (0..g).map(|_| random_tile(&mut rng, w, h)).collect();
            // A random depth order (a view), front first.
            let mut order: Vec<usize> = (0..g).collect();
            for k in (1..g).rev() {
                order.swap(k, rng.below(k as u32 + 1) as usize);
            }
            let in_order: Vec<Tile> = order.iter().map(|&r| tiles[r].clone()).collect();
            let want = reference::composite(&in_order, w, h);
            for s in Strategy::ALL {
                let sched = s.compositor().schedule(g);
                for p in Precision::ALL {
                    let (got, _) = run(s, &tiles, &order, w, h, p);
                    let d = worst(&got, &want);
                    let tol = quantized_tol(p, &sched);
                    assert!(
                        d <= tol,
                        "{} G={g} {w}x{h} {}: differs by {d} (tolerance {tol})",
                        s.name(),
                        p.name()
                    );
                }
            }
        }
    }
}

#[test]
fn a_single_rank_and_an_all_transparent_world_pass_through() {
    for s in Strategy::ALL {
        let mut rng = Rng(7);
        let t = random_tile(&mut rng, 16, 9);
        let (got, _) = run(s, std::slice::from_ref(&t), &[0], 16, 9, Precision::F32);
        assert_eq!(got, reference::composite(&[t], 16, 9), "{}", s.name());
        let empty = vec![Tile::empty(); 6];
        let (got, outs) = run(s, &empty, &[3, 1, 0, 2, 5, 4], 16, 9, Precision::U8);
        assert!(got.iter().all(|p| *p == [0.0; 4]), "{}", s.name());
        // Nothing active anywhere: every band comes back empty.
        assert!(outs.iter().all(|t| t.rect.is_empty()), "{}", s.name());
    }
}

#[test]
fn bytes_sent_follow_active_pixels_not_the_frame() {
    // 8 ranks, each with one opaque 4×4 square in a 64×64 frame: the
    // sparse wire sends about the squares, a dense one would send 7/8 of
    // the frame per rank per round.
    let (w, h, g) = (64u32, 64u32, 8usize);
    let tiles: Vec<Tile> = (0..g as u32)
        .map(|r| Tile {
            rect: Rect {
                x0: 8 * r,
                y0: 8 * r,
                x1: 8 * r + 4,
                y1: 8 * r + 4,
            },
            px: vec![[0.5, 0.25, 0.125, 1.0]; 16],
        })
        .collect();
    let order: Vec<usize> = (0..g).collect();
    let comms = LocalComm::world(g).unwrap();
    let sent: u64 = std::thread::scope(|sc| {
        let hs: Vec<_> = comms
            .into_iter()
            .enumerate()
            .map(|(rank, c)| {
                let (order, tile) = (order.clone(), tiles[rank].clone());
                sc.spawn(move || {
                    let counted = Counting::new(&c);
                    let plan = CompositePlan {
                        order,
                        me: rank,
                        pw: w,
                        ph: h,
                        precision: Precision::F32,
                    };
                    Strategy::RadixK
                        .compositor()
                        .composite(&counted, &plan, tile)
                        .unwrap();
                    counted.traffic().bytes_sent
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).sum()
    });
    // Every active pixel travels at most once (one round of 8), plus a
    // header per message and a run per row of a square.
    let active = 8 * 16 * 16;
    let bound = active + 8 * 7 * sparse::HEADER as u64 + 8 * 4 * sparse::RUN as u64;
    assert!(sent <= bound, "sent {sent} bytes, bound {bound}");
    let dense = (g as u64) * (w * h) as u64 * 16 * 7 / 8;
    assert!(
        sent * 50 < dense,
        "sent {sent} bytes, dense would be {dense}"
    );
}

#[test]
fn in_process_messages_move_without_copying() {
    // The receiver gets the very allocation the sender built: the
    // in-process exchange copies no byte.
    let comms = LocalComm::world(2).unwrap();
    let msg = vec![7u8; 1 << 20];
    let sent_at = msg.as_ptr() as usize;
    let got = std::thread::scope(|sc| {
        let mut it = comms.into_iter();
        let (a, b) = (it.next().unwrap(), it.next().unwrap());
        sc.spawn(move || a.sendrecv(Some((1, msg)), None).unwrap());
        sc.spawn(move || b.sendrecv(None, Some((0, 1 << 20))).unwrap())
            .join()
            .unwrap()
            .unwrap()
    });
    assert_eq!(got.as_ptr() as usize, sent_at);
    assert_eq!(got.len(), 1 << 20);
}

#[test]
fn a_message_longer_than_the_receiver_allows_is_an_error() {
    let comms = LocalComm::world(2).unwrap();
    let mut it = comms.into_iter();
    let (a, b) = (it.next().unwrap(), it.next().unwrap());
    a.sendrecv(Some((1, vec![0u8; 100])), None).unwrap();
    let e = b.sendrecv(None, Some((0, 99))).unwrap_err().to_string();
    assert!(e.contains("100 bytes, expected 99"), "{e}");
}

#[test]
fn sparse_encoding_round_trips_and_skips_transparent_pixels() {
    let mut rng = Rng(42);
    for _ in 0..200 {
        let t = random_tile(&mut rng, 29, 17);
        let piece = Rect {
            x0: 0,
            y0: rng.below(17),
            x1: 29,
            y1: 17,
        };
        let mut msg = Vec::new();
        sparse::encode(&t, piece, Precision::F32, &mut msg);
        let m = Message::parse(&msg, Precision::F32, piece).unwrap();
        let active = t.px.iter().enumerate().filter(|(k, p)| {
            let y = t.rect.y0 + *k as u32 / t.rect.w().max(1);
            **p != [0.0; 4] && y >= piece.y0
        });
        assert_eq!(m.active as usize, active.count());
        assert!(msg.len() <= sparse::max_bytes(piece, Precision::F32));
        let mut acc = Tile::transparent(piece);
        m.blend_under(&mut acc).unwrap();
        // Behind a transparent accumulator the message gives its pixels
        // back bit for bit, inside the piece, and nothing outside.
        for y in piece.y0..piece.y1 {
            for x in 0..29 {
                assert_eq!(acc.at(x, y), t.at(x, y), "({x}, {y})");
            }
        }
        assert!(m.tight.is_empty() || t.rect.contains(&m.tight));
    }
}

#[test]
fn malformed_messages_are_refused_not_trusted() {
    let piece = Rect::of_size(8, 4);
    let t = Tile {
        rect: Rect {
            x0: 1,
            y0: 1,
            x1: 5,
            y1: 3,
        },
        px: vec![[0.5; 4]; 8],
    };
    let mut good = Vec::new();
    sparse::encode(&t, piece, Precision::U8, &mut good);
    let put = |m: &mut Vec<u8>, at: usize, v: u32| m[at..at + 4].copy_from_slice(&v.to_le_bytes());
    let mut cases: Vec<(&str, Vec<u8>, &str)> = Vec::new();
    cases.push(("short", good[..20].to_vec(), "shorter than its"));
    let mut m = good.clone();
    m.pop();
    cases.push(("truncated", m, "declares"));
    let mut m = good.clone();
    put(&mut m, 8, 9); // frame x1 past the piece
    cases.push(("frame outside", m, "outside its piece"));
    let mut m = good.clone();
    put(&mut m, sparse::HEADER, 1000); // first skip runs off the frame
    cases.push(("skip too long", m, "leaves its"));
    let mut m = good.clone();
    put(&mut m, sparse::HEADER + 4, 0); // a run of no pixels
    cases.push(("empty run", m, "leaves its"));
    let mut m = good.clone();
    put(&mut m, 16, 2); // tight x0 after the first run's start
    cases.push(("run outside bounds", m, "outside its declared bounds"));
    // Fewer pixels declared than the runs hold, the length made to match
    // the header: the second run's pixels would lie past the end.
    let mut m = good.clone();
    m[40..48].copy_from_slice(&5u64.to_le_bytes());
    m.truncate(m.len() - 12);
    cases.push(("runs longer than declared", m, "more than its 5 declared"));
    // More declared than the runs hold (junk after the last run), in a
    // frame with room for them: one pixel of the tile is transparent.
    let mut t7 = t.clone();
    t7.px[7] = [0.0; 4];
    let mut m = Vec::new();
    sparse::encode(&t7, piece, Precision::U8, &mut m);
    m[40..48].copy_from_slice(&8u64.to_le_bytes());
    m.extend_from_slice(&[0; 4]);
    cases.push(("runs shorter than declared", m, "hold 7 of its 8"));
    // More declared than the frame has pixels.
    let mut m = good.clone();
    m[40..48].copy_from_slice(&9u64.to_le_bytes());
    m.extend_from_slice(&[0; 4]);
    cases.push((
        "more pixels than the frame",
        m,
        "declares 2 runs and 9 pixels",
    ));
    // Pixels declared with no run to hold them.
    let mut m = good[..sparse::HEADER].to_vec();
    m[32..36].copy_from_slice(&0u32.to_le_bytes());
    m[40..48].copy_from_slice(&1u64.to_le_bytes());
    m.extend_from_slice(&[0; 4]);
    cases.push(("pixels without runs", m, "declares 0 runs"));
    for (what, m, needle) in cases {
        let mut acc = Tile::transparent(piece);
        let e = Message::parse(&m, Precision::U8, piece).and_then(|msg| msg.blend_under(&mut acc));
        let e = e
            .err()
            .unwrap_or_else(|| panic!("{what}: accepted"))
            .to_string();
        assert!(e.contains(needle), "{what}: '{e}' lacks '{needle}'");
    }
    // The good one is fine.
    let mut acc = Tile::transparent(piece);
    Message::parse(&good, Precision::U8, piece)
        .unwrap()
        .blend_under(&mut acc)
        .unwrap();
}
