//! Shaded ray casting throughput of the fast path, one thread and all
//! threads: `cargo bench --bench kernel_raycast`. Throughput is in
//! samples (criterion prints samples/s).
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use kernel::camera::{Camera, CameraSpec, Projection};
use kernel::domain::Domain;
use kernel::reference::{PixelSet, RenderParams, Scene};
use kernel::transfer::TransferFunction;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("kernel_raycast");
    g.sample_size(10);
    for (name, size, px) in [("hipip", None, 512u32), ("skull", Some(256), 1024)] {
        let vol = kernel::datasets::load(name, size).unwrap();
        let lat = vol.whole_lattice();
        let tf = TransferFunction::preset(kernel::datasets::default_tf(name)).unwrap();
        let cl = vol.cells();
        let hi = glam::DVec3::new(cl[0] as f64, cl[1] as f64, cl[2] as f64);
        for shading in [true, false] {
            let spec = CameraSpec {
                az_deg: 30.0,
                el_deg: 20.0,
                projection: Projection::Ortho,
                width: px,
                height: px,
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
                    shading,
                    ert: 0.99,
                },
                1.0,
            )
            .unwrap();
            let pixels = PixelSet::full(px, px);
            let mut out = vec![[0.0f32; 4]; pixels.len()];
            let samples = kernel::march::render(&sc, &pixels, &mut out);
            g.throughput(Throughput::Elements(samples));
            for threads in [1usize, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let id = BenchmarkId::new(
                    format!("{name}{px}/shading={shading}"),
                    format!("{threads}t"),
                );
                g.bench_function(id, |b| {
                    b.iter(|| pool.install(|| kernel::march::render(&sc, &pixels, &mut out)))
                });
            }
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
