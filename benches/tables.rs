//! The tables a frame builds before it renders, each beside its plain
//! reference in one run (#14): a rank's linear block table
//! (`kernel::bricks::block_minmax`, built every frame), the cost split's
//! block ranges (`kernel::ranges::block_ranges`) and the probe's work of
//! the 64 boxes of a Kd split (`Probe::samples`, the rays over each box's
//! shadow only, against `Probe::samples_all_rays`). The 256³ skull:
//! `cargo bench --bench tables`.
mod common;
use comm::partition::kd_tree;
use criterion::{criterion_group, criterion_main, Criterion};
use driver::prepare::balance::{FrameView, Probe};
use kernel::bricks::{block_minmax, block_minmax_plain, BrickGeom};
use kernel::ranges::{block_counts, block_ranges, block_ranges_plain};
use kernel::transfer::TransferFunction;

fn bench(c: &mut Criterion) {
    let vol = kernel::datasets::skull(256).unwrap();
    let lat = vol.whole_lattice();
    let lat = lat.view();
    let geom = BrickGeom::blocks(lat.desc, kernel::paths::LINEAR_BLOCK).unwrap();
    assert_eq!(block_minmax(&lat, &geom), block_minmax_plain(&lat, &geom));
    let mut g = c.benchmark_group("tables");
    g.sample_size(10);
    g.bench_function("block table/column fold", |b| {
        b.iter(|| block_minmax(&lat, &geom))
    });
    g.bench_function("block table/plain", |b| {
        b.iter(|| block_minmax_plain(&lat, &geom))
    });
    let edge = kernel::paths::LINEAR_BLOCK;
    let rows = 0..block_counts(vol.dims, edge)[2];
    g.bench_function("split block ranges/column fold", |b| {
        b.iter(|| block_ranges(&vol, edge, rows.clone()).unwrap())
    });
    g.bench_function("split block ranges/plain", |b| {
        b.iter(|| block_ranges_plain(&vol, edge, rows.clone()).unwrap())
    });
    let tf = TransferFunction::preset("skull").unwrap();
    let view = FrameView {
        camera: common::spec(1024),
        step: 0.5,
        ert: 0.99,
        skip: Some(edge),
        cells: true,
    };
    let probe = Probe::new(&vol, &tf, &view, None).unwrap();
    let boxes = kd_tree(vol.cells(), 64).unwrap().0;
    g.bench_function("probe work of 64 boxes/rays over each box", |b| {
        b.iter(|| boxes.iter().map(|x| probe.samples(x)).sum::<f64>())
    });
    g.bench_function("probe work of 64 boxes/every ray", |b| {
        b.iter(|| boxes.iter().map(|x| probe.samples_all_rays(x)).sum::<f64>())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
