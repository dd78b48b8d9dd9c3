//! Trilinear sampling throughput, one thread: unshaded rays through the
//! 256³ skull stand-in with an everywhere-transparent transfer function
//! and skipping off, so every sample is located, interpolated and
//! classified but none is shaded or composited:
//! `cargo bench --bench kernel_sample` (add
//! `RUSTFLAGS="-C target-cpu=x86-64-v3"` for AVX2 gathers).
mod common;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use kernel::paths::Samples;
use kernel::rankfile::Storage;
use kernel::simd::Isa;
use kernel::transfer::TransferFunction;

fn bench(c: &mut Criterion) {
    let vol = kernel::datasets::skull(256).unwrap();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("transparent").unwrap();
    let sc = common::scene(&vol, &lat, &tf, 256, false, 1.0);
    let mut out = vec![[0.0f32; 4]; 256 * 256];
    let pool = common::pool(1);
    let mut g = c.benchmark_group("kernel_sample");
    g.sample_size(10);
    // Every SIMD path this CPU runs, beside the scalar path.
    let mut cases = vec![("scalar", "scalar", Isa::Best)];
    for isa in &Isa::ALL[1..] {
        if kernel::simd::resolve(*isa).is_ok() {
            cases.push((isa.name(), "simd-noskip", *isa));
        }
    }
    for (label, path, isa) in cases {
        let mut o = common::options(path);
        o.isa = isa;
        let s = Samples::for_path(Storage::Linear(lat.view()), &o).unwrap();
        let samples = common::render(&o, &sc, &s, &mut out);
        g.throughput(Throughput::Elements(samples));
        g.bench_function(format!("trilinear/{label}/1t"), |b| {
            b.iter(|| pool.install(|| common::render(&o, &sc, &s, &mut out)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
