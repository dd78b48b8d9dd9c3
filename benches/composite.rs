//! The compositing inner loops, one thread: encoding a partial image's
//! band into a sparse message (f32 and u8 wires) and blending a message
//! behind an accumulator, on a 1024×512 band that is 70 % active in runs
//! (a bounding rectangle with air around a solid middle), beside a memcpy
//! of the same f32 bytes as the yardstick: `cargo bench --bench composite`.
use comm::partition::Rect;
use comm::sparse::{self, Message, Tile};
use comm::strategy::Precision;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn tile(w: u32, h: u32) -> Tile {
    let rect = Rect::of_size(w, h);
    let mut t = Tile::transparent(rect);
    // Each row: transparent edges, active middle (70 % of the pixels).
    let (a, b) = ((w as f32 * 0.15) as usize, (w as f32 * 0.85) as usize);
    for y in 0..h as usize {
        for x in a..b {
            let v = ((x * 7 + y * 13) % 97) as f32 / 97.0;
            t.px[y * w as usize + x] = [0.4 * v, 0.3 * v, 0.2 * v, 0.5 * v + 0.1];
        }
    }
    t
}

fn bench(c: &mut Criterion) {
    let (w, h) = (1024u32, 512u32);
    let t = tile(w, h);
    let piece = t.rect;
    let mut g = c.benchmark_group("composite");
    g.sample_size(20);
    g.throughput(Throughput::Elements(piece.area() as u64));
    let mut dst = vec![[0.0f32; 4]; piece.area()];
    g.bench_function("memcpy-f32-band", |b| {
        b.iter(|| dst.copy_from_slice(std::hint::black_box(&t.px)))
    });
    for p in [Precision::F32, Precision::U8] {
        let mut msg = Vec::new();
        g.bench_function(format!("encode/{}", p.name()), |b| {
            b.iter(|| sparse::encode(std::hint::black_box(&t), piece, p, &mut msg))
        });
        sparse::encode(&t, piece, p, &mut msg);
        let mut acc = tile(w, h);
        // Blending into a half-opaque accumulator (the usual case: what
        // is in front lets half the light through).
        for px in &mut acc.px {
            *px = [0.1, 0.1, 0.1, 0.5];
        }
        g.bench_function(format!("blend-under/{}", p.name()), |b| {
            b.iter(|| {
                Message::parse(&msg, p, piece)
                    .unwrap()
                    .blend_under(&mut acc)
                    .unwrap()
            })
        });
    }
    let mut acc = Tile::transparent(piece);
    g.bench_function("blend-tile-under", |b| {
        b.iter(|| sparse::blend_tile_under(std::hint::black_box(&t), piece, &mut acc))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
