//! Scene setup shared by the benches.
#![allow(dead_code)]
use kernel::camera::{Camera, CameraSpec, Projection};
use kernel::domain::Domain;
use kernel::paths::{KernelOptions, KernelPath, Samples};
use kernel::reference::{PixelSet, RenderParams, Scene};
use kernel::transfer::TransferFunction;
use kernel::volume::{LatticeBuf, Volume};

/// A whole-volume scene at the default view (30, 20), ortho, step 0.5.
pub fn scene<'a>(
    vol: &Volume,
    lat: &'a LatticeBuf,
    tf: &TransferFunction,
    px: u32,
    shading: bool,
    ert: f64,
) -> Scene<'a> {
    let cl = vol.cells();
    let hi = glam::DVec3::new(cl[0] as f64, cl[1] as f64, cl[2] as f64);
    let cam = Camera::new(spec(px), glam::DVec3::ZERO, hi).unwrap();
    Scene::new(
        lat.view(),
        Domain::WHOLE,
        cam,
        vol.spacing,
        cl,
        tf,
        RenderParams {
            step: 0.5,
            shading,
            ert,
            ..RenderParams::default()
        },
        1.0,
    )
    .unwrap()
}

/// The default view (30, 20), orthographic, on a square of `px` pixels.
pub fn spec(px: u32) -> CameraSpec {
    CameraSpec {
        az_deg: 30.0,
        el_deg: 20.0,
        projection: Projection::Ortho,
        width: px,
        height: px,
        zoom: 1.0,
        up: kernel::camera::DEFAULT_UP,
        roll_deg: 0.0,
        focal: None,
        position: None,
    }
}

/// Kernel options for a path name: "simd" (skipping on, the best
/// instruction set of this CPU, 8-ray packets), "simd16" (16-ray packets),
/// "simd-portable" (`wide` as the build targets it, 8-ray packets),
/// "simd-noskip" (the paper's setting, the CPU's built-in packet width),
/// "scalar". The packet widths are set, not the CPU's built-in choice
/// (`Packet::builtin`), so that "simd" and "simd16" differ everywhere.
pub fn options(name: &str) -> KernelOptions {
    let mut o = KernelOptions::default();
    match name {
        "simd" => o.packet = kernel::simd::Packet::Rays8,
        "simd16" => o.packet = kernel::simd::Packet::Rays16,
        "simd-portable" => {
            o.isa = kernel::simd::Isa::Portable;
            o.packet = kernel::simd::Packet::Rays8;
        }
        "simd-noskip" => o.skip = false,
        "scalar" => o.path = KernelPath::Scalar,
        _ => panic!("unknown path {name}"),
    }
    o
}

/// Renders once; returns the samples walked.
pub fn render(o: &KernelOptions, sc: &Scene, s: &Samples, out: &mut [kernel::Rgba]) -> u64 {
    render_counts(o, sc, s, out).samples
}

/// Renders once; returns the samples walked and evaluated.
pub fn render_counts(
    o: &KernelOptions,
    sc: &Scene,
    s: &Samples,
    out: &mut [kernel::Rgba],
) -> kernel::simd::Counts {
    let px = PixelSet::full(sc.camera.spec.width, sc.camera.spec.height);
    kernel::paths::render(o, sc, s, &px, out).unwrap()
}

/// A rayon pool of n threads.
pub fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
}
