//! Trilinear sampling throughput of the fast scalar path (unshaded rays
//! with an everywhere-opaque-free transfer function, so every sample is
//! interpolated and classified but none is shaded or composited):
//! `cargo bench --bench kernel_sample`.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use kernel::camera::{Camera, CameraSpec, Projection};
use kernel::domain::Domain;
use kernel::reference::{PixelSet, RenderParams, Scene};
use kernel::transfer::TransferFunction;

fn bench(c: &mut Criterion) {
    let vol = kernel::datasets::skull(256).unwrap();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("transparent").unwrap();
    let cl = vol.cells();
    let hi = glam::DVec3::new(cl[0] as f64, cl[1] as f64, cl[2] as f64);
    let spec = CameraSpec {
        az_deg: 30.0,
        el_deg: 20.0,
        projection: Projection::Ortho,
        width: 256,
        height: 256,
        zoom: 1.0,
    };
    let cam = Camera::new(spec, glam::DVec3::ZERO, hi).unwrap();
    let sc = Scene::new(
        lat.view(),
        Domain::WHOLE,
        cam,
        vol.spacing,
        cl,
        &tf,
        RenderParams {
            step: 0.5,
            shading: false,
            ert: 1.0,
        },
        1.0,
    )
    .unwrap();
    let pixels = PixelSet::full(256, 256);
    let mut out = vec![[0.0f32; 4]; pixels.len()];
    let samples = kernel::march::render(&sc, &pixels, &mut out);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut g = c.benchmark_group("kernel_sample");
    g.sample_size(10);
    g.throughput(Throughput::Elements(samples));
    g.bench_function("trilinear/scalar/1t", |b| {
        b.iter(|| pool.install(|| kernel::march::render(&sc, &pixels, &mut out)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
