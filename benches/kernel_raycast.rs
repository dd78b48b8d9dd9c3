//! Shaded ray casting throughput of the SIMD path (the instruction set
//! this CPU gets, chosen at run time; 8- and 16-ray packets; the portable
//! path; skipping on and off) and the scalar path, one thread and all
//! threads: `cargo bench --bench kernel_raycast`. Throughput is in
//! *evaluated* samples (not in a skipped block; for the scalar path every
//! sample walked), so criterion's elem/s converts to the figure
//! (#16): cycles per evaluated sample per core = clock (Hz) × threads /
//! (elem/s). Each benchmark's counts are printed on stderr first.
mod common;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use kernel::paths::Samples;
use kernel::rankfile::Storage;
use kernel::transfer::TransferFunction;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("kernel_raycast");
    g.sample_size(10);
    for (name, size, px) in [("hipip", None, 512u32), ("skull", Some(256), 1024)] {
        let vol8 = kernel::datasets::load(name, size).unwrap();
        // The same levels as 16-bit samples (v·257, #12): what the second
        // gathered word per row and the 4081-entry table cost.
        let w: Vec<u16> = vol8.data.iter().map(|&v| v as u16 * 257).collect();
        let vol16 = kernel::volume::Volume::new_u16(name, vol8.dims, vol8.spacing, &w).unwrap();
        let tf = TransferFunction::preset(kernel::datasets::default_tf(name)).unwrap();
        let mut runs = Vec::new();
        for shading in [true, false] {
            for path in ["simd", "simd16", "simd-portable", "simd-noskip", "scalar"] {
                runs.push((&vol8, path, shading));
            }
            runs.push((&vol16, "simd/u16", shading));
        }
        for (vol, path, shading) in runs {
            let lat = vol.whole_lattice();
            let sc = common::scene(vol, &lat, &tf, px, shading, 0.99);
            let mut out = vec![[0.0f32; 4]; (px * px) as usize];
            {
                let o = common::options(path.trim_end_matches("/u16"));
                let s = Samples::for_path(Storage::Linear(lat.view()), &o).unwrap();
                let n = common::render_counts(&o, &sc, &s, &mut out);
                eprintln!(
                    "{name}{px}/shading={shading}/{path}: {} samples walked, {} evaluated per frame",
                    n.samples, n.evaluated
                );
                g.throughput(Throughput::Elements(n.evaluated));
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
