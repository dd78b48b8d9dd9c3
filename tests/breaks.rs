//! Where methods break (issue #5): each case either renders a correct
//! image or fails with a clear error. The study's rows for the same cases
//! are in docs/results.md, section 10; the Kd-seam case is
//! `uniform_slab_split_across_8_ranks_has_no_seam` in tests/pipeline.rs.
mod common;
use comm::partition::Layout;
use common::*;
use driver::frame::{self, FrameSpec, Precision};
use kernel::camera::{CameraSpec, Projection};
use kernel::interleave::Filter;
use kernel::paths::KernelOptions;
use kernel::reference::RenderParams;
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;

fn pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
}

fn frame(spec: CameraSpec, tf: &str, step: f64, ert: f64, correct: bool) -> FrameSpec {
    FrameSpec {
        camera: spec,
        params: RenderParams {
            step,
            shading: true,
            ert,
            ..RenderParams::default()
        },
        tf: TransferFunction::preset(tf).unwrap(),
        kernel: KernelOptions::default(),
        precision: Precision::F32,
        compositor: Default::default(),
        opacity_correction: correct,
        background: comm::pixel::Background::BLACK,
    }
}

/// Renders through the pipeline (in process); RGB8 and total samples.
fn pipe(vol: &Volume, n: usize, i: u32, filter: Filter, f: &FrameSpec) -> (Vec<u8>, f64) {
    let prep = driver::prepare::prepare_temp(vol, Layout::new(n, i).unwrap(), filter, 0).unwrap();
    let r = frame::render_local(prep.dir.path(), &prep.manifest, f, &pool()).unwrap();
    (r.rgb, r.figures.iter().map(|x| x.samples as f64).sum())
}

fn reference(vol: &Volume, f: &FrameSpec) -> Vec<u8> {
    let p = RenderParams {
        step: f.params.step.min(0.5) / 4.0,
        shading: true,
        ert: 1.0,
        ..RenderParams::default()
    };
    driver::frame::raycast::render_whole(vol, &f.tf, f.camera, p, &pool()).unwrap()
}

fn psnr(spec: &CameraSpec, a: &[u8], b: &[u8]) -> f64 {
    kernel::image::compare(spec.width, spec.height, a, b).psnr_db
}

#[test]
fn thin_features_fade_as_interleaving_grows() {
    let vol = kernel::datasets::shell(64).unwrap();
    let s = spec(96, 96, 30.0, 20.0, false);
    let f = frame(s, "shell", 0.5, 0.99, true);
    let want = reference(&vol, &f);
    let p: Vec<f64> = (0..=3)
        .map(|i| psnr(&s, &want, &pipe(&vol, 8, i, Filter::Tent, &f).0))
        .collect();
    // Measured (64³, 96²): about 40, 29, 24, 20 dB.
    assert!(
        p.windows(2).all(|w| w[1] < w[0]),
        "PSNR must fall with i: {p:?}"
    );
    assert!(
        p[3] < p[0] - 10.0,
        "i = 3 should lose > 10 dB on 1-voxel features: {p:?}"
    );
    assert!(p[3] > 10.0, "the shell must not vanish entirely: {p:?}");
}

#[test]
fn all_transparent_is_black_without_nan_on_every_path() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let s = spec(40, 40, 30.0, 20.0, true);
    let f = frame(s, "transparent", 0.5, 0.99, true);
    for (n, i) in [(1, 0), (4, 0), (4, 2)] {
        let (rgb, _) = pipe(&vol, n, i, Filter::Tent, &f);
        assert!(rgb.iter().all(|&v| v == 0), "N={n} i={i}: not black");
    }
    let lat = vol.whole_lattice();
    let sc = scene(&vol, &lat, &f.tf, s, f.params);
    for img in [render_ref(&sc), render_fast(&sc), render_simd(&sc)] {
        assert!(
            img.iter().all(|p| p.iter().all(|v| *v == 0.0)),
            "NaN or colour"
        );
    }
}

#[test]
fn near_opaque_and_early_termination_thresholds() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let s = spec(48, 48, 30.0, 20.0, false);
    // Near-opaque: rays stop within a few samples of the surface, and the
    // image is not empty.
    let (opaque, n_opaque) = pipe(
        &vol,
        4,
        0,
        Filter::Tent,
        &frame(s, "opaque", 0.5, 0.99, true),
    );
    let (_, n_normal) = pipe(
        &vol,
        4,
        0,
        Filter::Tent,
        &frame(s, "hipip", 0.5, 0.99, true),
    );
    assert!(opaque.iter().any(|&v| v > 100));
    assert!(
        n_opaque < n_normal,
        "opaque {n_opaque} vs {n_normal} samples"
    );
    // ERT 0.9 / 0.99 / 1.0: fewer samples the lower the threshold, and
    // the image moves by at most (1 − ert) per channel (+1 level rounding).
    let runs: Vec<(Vec<u8>, f64)> = [0.9, 0.99, 1.0]
        .iter()
        .map(|&e| pipe(&vol, 4, 1, Filter::Tent, &frame(s, "hipip", 0.5, e, true)))
        .collect();
    assert!(
        runs[0].1 < runs[1].1 && runs[1].1 < runs[2].1,
        "{:?}",
        runs.iter().map(|r| r.1).collect::<Vec<_>>()
    );
    for (k, e) in [(0usize, 0.9f64), (1, 0.99)] {
        let m = kernel::image::compare(48, 48, &runs[k].0, &runs[2].0);
        let bound = ((1.0 - e) * 255.0).ceil() as u8 + 1;
        assert!(m.max_abs <= bound, "ert {e}: {} > {bound}", m.max_abs);
    }
}

#[test]
fn opacity_correction_is_what_keeps_large_steps_right() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let s = spec(64, 64, 30.0, 20.0, false);
    let want = reference(&vol, &frame(s, "hipip", 0.5, 0.99, true));
    for step in [2.0, 4.0] {
        let on = pipe(
            &vol,
            2,
            0,
            Filter::Tent,
            &frame(s, "hipip", step, 0.99, true),
        )
        .0;
        let off = pipe(
            &vol,
            2,
            0,
            Filter::Tent,
            &frame(s, "hipip", step, 0.99, false),
        )
        .0;
        let (pon, poff) = (psnr(&s, &want, &on), psnr(&s, &want, &off));
        assert!(
            pon > poff + 2.0,
            "step {step}: corrected {pon:.1} dB vs uncorrected {poff:.1} dB"
        );
        // Uncorrected long samples are too transparent: less total light.
        let sum = |v: &[u8]| v.iter().map(|&x| x as u64).sum::<u64>();
        assert!(sum(&off) < sum(&on), "step {step}");
    }
}

#[test]
fn hard_views_render_or_fail_clearly() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let base = spec(48, 48, 30.0, 20.0, false);
    let f0 = frame(base, "hipip", 0.5, 0.99, true);
    let cases: [(&str, CameraSpec); 5] = [
        (
            "axis-aligned",
            CameraSpec {
                az_deg: 0.0,
                el_deg: 0.0,
                ..base
            },
        ),
        (
            "grazing",
            CameraSpec {
                az_deg: 45.0,
                el_deg: 89.9,
                ..base
            },
        ),
        (
            "inside",
            CameraSpec {
                projection: Projection::Persp { fov_deg: 60.0 },
                zoom: 8.0,
                ..base
            },
        ),
        ("far-exceeds-screen", CameraSpec { zoom: 40.0, ..base }),
        (
            "one-pixel",
            CameraSpec {
                zoom: 0.004,
                ..base
            },
        ),
    ];
    for (name, s) in cases {
        let f = FrameSpec {
            camera: s,
            ..f0.clone()
        };
        for (n, i) in [(1usize, 0u32), (8, 0), (8, 2)] {
            let (rgb, _) = pipe(&vol, n, i, Filter::Tent, &f);
            let lit = rgb.iter().filter(|&&v| v > 0).count();
            match name {
                // A volume smaller than a pixel is missed by every
                // pixel-centre ray.
                "one-pixel" => assert_eq!(lit, 0, "{name} N={n} i={i}"),
                _ => assert!(lit > 0, "{name} N={n} i={i}: empty image"),
            }
        }
        // At i = 0 every case equals the single-rank image (ERT off).
        let f1 = FrameSpec {
            params: RenderParams {
                ert: 1.0,
                ..f.params
            },
            ..f.clone()
        };
        let a = pipe(&vol, 1, 0, Filter::Tent, &f1).0;
        let b = pipe(&vol, 8, 0, Filter::Tent, &f1).0;
        let m = kernel::image::compare(48, 48, &a, &b);
        assert!(
            m.max_abs <= 1,
            "{name}: N=8 i=0 differs from N=1 by {}",
            m.max_abs
        );
    }
    // An invalid camera is an error naming the problem, not a panic.
    let bad = FrameSpec {
        camera: CameraSpec { zoom: -1.0, ..base },
        ..f0.clone()
    };
    let prep =
        driver::prepare::prepare_temp(&vol, Layout::new(2, 1).unwrap(), Filter::Tent, 0).unwrap();
    let e = match frame::render_local(prep.dir.path(), &prep.manifest, &bad, &pool()) {
        Ok(_) => panic!("zoom -1 must fail"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("zoom"), "{e}");
}
