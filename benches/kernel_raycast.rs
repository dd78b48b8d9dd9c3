//! Shaded ray casting throughput of the SIMD path (skipping on and off)
//! and the scalar path, one thread and all threads:
//! `cargo bench --bench kernel_raycast` (portable build), and with
//! `RUSTFLAGS="-C target-cpu=x86-64-v3"` for the AVX2 build. Throughput is
//! in ray samples walked (criterion prints samples/s; the frame time is
//! the time per iteration).
mod common;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use kernel::paths::Samples;
use kernel::rankfile::Storage;
use kernel::transfer::TransferFunction;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("kernel_raycast");
    g.sample_size(10);
    for (name, size, px) in [("hipip", None, 512u32), ("skull", Some(256), 1024)] {
        let vol = kernel::datasets::load(name, size).unwrap();
        let lat = vol.whole_lattice();
        let tf = TransferFunction::preset(kernel::datasets::default_tf(name)).unwrap();
        for shading in [true, false] {
            let sc = common::scene(&vol, &lat, &tf, px, shading, 0.99);
            let mut out = vec![[0.0f32; 4]; (px * px) as usize];
            for path in ["simd", "simd-noskip", "scalar"] {
                let o = common::options(path);
                let s = Samples::for_path(Storage::Linear(lat.view()), &o).unwrap();
                let samples = common::render(&o, &sc, &s, &mut out);
                g.throughput(Throughput::Elements(samples));
                for threads in [1usize, 2] {
                    // The scalar path at 1024² takes seconds per frame:
                    // one thread count is enough to compare against.
                    if path == "scalar" && px > 512 && threads == 1 {
                        continue;
                    }
                    let pool = common::pool(threads);
                    let id = BenchmarkId::new(
                        format!("{name}{px}/shading={shading}/{path}"),
                        format!("{threads}t"),
                    );
                    g.bench_function(id, |b| {
                        b.iter(|| pool.install(|| common::render(&o, &sc, &s, &mut out)))
                    });
                }
            }
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
