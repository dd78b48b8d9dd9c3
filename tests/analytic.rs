//! The reference renderer against analytic truth (CONTRIBUTING.md 2), and
//! the scene model's conventions (orientation, opacity correction, early
//! termination).
mod common;
use common::*;
use kernel::reference::{Field, LatticeField, RenderParams};
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;

/// f64 trilinear interpolation of a linear function is exact up to
/// rounding of a few additions.
const RAMP_TOL: f64 = 1e-9;

#[test]
fn linear_ramp_is_reproduced_exactly() {
    let dims = [20, 17, 23];
    let f = |i: usize, j: usize, k: usize| (2 * i + 3 * j + k) as u8;
    let mut data = Vec::new();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                data.push(f(i, j, k));
            }
        }
    }
    let vol = Volume::new("ramp", dims, [1.0; 3], data).unwrap();
    let lat = vol.whole_lattice();
    let field = LatticeField(lat.view());
    let mut r = Rng(7);
    for _ in 0..2000 {
        let g =
            [0, 1, 2].map(|a| (r.below(1 << 20) as f64 / (1 << 20) as f64) * (dims[a] - 1) as f64);
        let want = 2.0 * g[0] + 3.0 * g[1] + g[2];
        let got = field.value(g);
        assert!(
            (got - want).abs() < RAMP_TOL,
            "ramp at {g:?}: got {got}, want {want}"
        );
        // Central differences of a linear function are its slope, away
        // from the clamped edges.
        if (0..3).all(|a| g[a] > 1.0 && g[a] < (dims[a] - 2) as f64) {
            let gr = field.gradient(g, [1.0; 3]);
            for (a, want) in [2.0, 3.0, 1.0].iter().enumerate() {
                assert!(
                    (gr[a] - want).abs() < RAMP_TOL,
                    "gradient {a} at {g:?}: {}",
                    gr[a]
                );
            }
        }
    }
}

fn slab(alpha: f32) -> (Volume, TransferFunction) {
    let vol = Volume::new("slab", [41, 9, 9], [1.0; 3], vec![100; 41 * 81]).unwrap();
    let tf = TransferFunction::new(vec![[1.0, 1.0, 1.0, alpha]; 256]).unwrap();
    (vol, tf)
}

/// Reference: f64 powers and sums over 80 samples.
const SLAB_TOL_REF: f64 = 1e-9;
/// Fast path: f32 accumulation over 80 samples (~80 ulp of 1.0).
const SLAB_TOL_FAST: f32 = 2e-5;

#[test]
fn homogeneous_slab_gives_exponential_opacity() {
    for &alpha in &[0.01f32, 0.1, 0.5] {
        for &step in &[0.5, 0.25, 1.0] {
            let (vol, tf) = slab(alpha);
            let lat = vol.whole_lattice();
            let p = RenderParams {
                step,
                shading: false,
                ert: 1.0,
                ..RenderParams::default()
            };
            // Looking down −x: every central ray crosses L = 40 voxels.
            let sc = scene(&vol, &lat, &tf, spec(8, 8, 0.0, 0.0, false), p);
            let want = 1.0 - (1.0 - alpha as f64).powf(40.0);
            let r = render_ref(&sc);
            let f = render_fast(&sc);
            let centre = 4 * 8 + 4;
            assert!(
                (r[centre][3] as f64 - want).abs() < SLAB_TOL_REF.max(1e-7),
                "ref α={alpha} step={step}: {} vs {want}",
                r[centre][3]
            );
            assert!(
                (f[centre][3] - want as f32).abs() < SLAB_TOL_FAST,
                "fast α={alpha} step={step}: {} vs {want}",
                f[centre][3]
            );
            // White emission: premultiplied colour equals opacity.
            assert!((r[centre][0] - r[centre][3]).abs() < 1e-6);
        }
    }
}

/// Halving the step with opacity correction must leave the image nearly
/// unchanged. Measured on hipip at 128²: worst channel 0.0714 (18/255, on
/// a grazing silhouette where step 0.5 under-samples the thin orange
/// shell), mean 0.0020. The bounds leave headroom above those figures; a
/// broken opacity correction moves the mean by an order of magnitude.
const HALF_STEP_MAX: f32 = 24.0 / 255.0;
/// Bound on the mean channel difference for the same pair.
const HALF_STEP_MEAN: f32 = 1.0 / 255.0;

#[test]
fn halving_the_step_changes_little() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("hipip").unwrap();
    let s = spec(128, 128, 30.0, 20.0, false);
    let a = render_fast(&scene(
        &vol,
        &lat,
        &tf,
        s,
        RenderParams {
            step: 0.5,
            shading: true,
            ert: 1.0,
            ..RenderParams::default()
        },
    ));
    let b = render_fast(&scene(
        &vol,
        &lat,
        &tf,
        s,
        RenderParams {
            step: 0.25,
            shading: true,
            ert: 1.0,
            ..RenderParams::default()
        },
    ));
    let (d, i, c) = worst(&a, &b);
    let mean = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (0..4).map(|c| (p[c] - q[c]).abs()).sum::<f32>())
        .sum::<f32>()
        / (a.len() * 4) as f32;
    eprintln!("step 0.5 vs 0.25: worst {d} at pixel {i} channel {c}, mean {mean}");
    assert!(
        d <= HALF_STEP_MAX,
        "step 0.5 vs 0.25 differ by {d} at pixel {i} channel {c}"
    );
    assert!(
        mean <= HALF_STEP_MEAN,
        "step 0.5 vs 0.25 mean difference {mean}"
    );
    assert!(d > 0.0, "the two steps should not give identical images");
}

/// Stopping at accumulated opacity A ≥ 0.99 drops at most (1 − A) of the
/// remaining light; with specular highlights a sample's colour per unit
/// opacity is at most ambient + diffuse + specular = 1.1.
const ERT_BOUND: f32 = (1.0 - 0.99) * 1.1 + 1e-5;

#[test]
fn early_termination_changes_no_pixel_by_more_than_one_percent() {
    for name in ["hipip", "head"] {
        let vol = kernel::datasets::load(name, None).unwrap();
        let lat = vol.whole_lattice();
        let tf = TransferFunction::preset(kernel::datasets::default_tf(name)).unwrap();
        let s = spec(96, 96, 40.0, 10.0, false);
        let full = render_fast(&scene(
            &vol,
            &lat,
            &tf,
            s,
            RenderParams {
                step: 0.5,
                shading: true,
                ert: 1.0,
                ..RenderParams::default()
            },
        ));
        let ert = render_fast(&scene(
            &vol,
            &lat,
            &tf,
            s,
            RenderParams {
                step: 0.5,
                shading: true,
                ert: 0.99,
                ..RenderParams::default()
            },
        ));
        let (d, i, c) = worst(&full, &ert);
        assert!(
            d <= ERT_BOUND,
            "{name}: ERT changed pixel {i} channel {c} by {d}"
        );
    }
}

/// The analytic Marschner–Lobb function as a field in global voxel
/// coordinates of an n³ lattice over [−1,1]³.
struct MlField(usize);
impl Field for MlField {
    fn value(&self, g: [f64; 3]) -> f64 {
        let c = |v: f64| -1.0 + 2.0 * v / (self.0 - 1) as f64;
        255.0 * kernel::datasets::marschner_lobb(c(g[0]), c(g[1]), c(g[2]))
    }
    fn gradient(&self, g: [f64; 3], _s: [f64; 3]) -> [f64; 3] {
        // Same definition as the lattice: central differences, h = 1 voxel.
        [0, 1, 2].map(|a| {
            let (mut u, mut d) = (g, g);
            u[a] += 1.0;
            d[a] -= 1.0;
            (self.value(u) - self.value(d)) / 2.0
        })
    }
}

/// Measured: 41³ lattice vs the analytic field, reference renderer,
/// 128², view 0,30, step 0.25: PSNR 29.11 dB, SSIM 0.874, worst 85/255
/// (the classic Marschner–Lobb aliasing of trilinear reconstruction at
/// 41³; recorded so a change to interpolation or shading shows up here).
const ML_PSNR_41: (f64, f64) = (28.6, 29.6);

#[test]
fn marschner_lobb_lattice_error_is_known() {
    let n = kernel::datasets::ML_DEFAULT_N;
    let vol = kernel::datasets::ml(n).unwrap();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("ml").unwrap();
    let sc = scene(
        &vol,
        &lat,
        &tf,
        spec(128, 128, 0.0, 30.0, false),
        RenderParams {
            step: 0.25,
            shading: true,
            ert: 1.0,
            ..RenderParams::default()
        },
    );
    let px = kernel::reference::PixelSet::full(128, 128);
    let mut a = vec![[0.0; 4]; px.len()];
    let mut b = vec![[0.0; 4]; px.len()];
    kernel::reference::render(&sc, &MlField(n), &px, &mut a);
    kernel::reference::render(&sc, &LatticeField(sc.lattice), &px, &mut b);
    let (ia, ib) = (comm::pixel::rgba_to_rgb8(&a), comm::pixel::rgba_to_rgb8(&b));
    let m = kernel::image::compare(128, 128, &ia, &ib);
    eprintln!("Marschner-Lobb 41^3 vs analytic: {m:?}");
    assert!(
        m.psnr_db > ML_PSNR_41.0 && m.psnr_db < ML_PSNR_41.1,
        "ML PSNR {} outside {:?}",
        m.psnr_db,
        ML_PSNR_41
    );
}

/// One bright voxel in the (max,max,max) corner must land in the image
/// corner the camera model predicts, worked out by hand from
/// right = forward × up (see camera.rs) for the six axis views.
#[test]
fn corner_voxel_lands_where_the_camera_model_says() {
    let n = 16;
    let mut data = vec![0u8; n * n * n];
    data[n * n * n - 1] = 255;
    let vol = Volume::new("corner", [n; 3], [1.0; 3], data).unwrap();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("opaque").unwrap();
    // (az, el, expect right half?, expect top half?)
    let cases = [
        (0.0, 0.0, true, true),    // from +x: right=+y, up=+z
        (180.0, 0.0, false, true), // from −x: right=−y
        (90.0, 0.0, false, true),  // from +y: right=−x
        (270.0, 0.0, true, true),  // from −y: right=+x
        (0.0, 90.0, true, true),   // from +z: right=+x, up=+y
        (0.0, -90.0, false, true), // from −z: right=−x, up=+y
    ];
    for (az, el, right, top) in cases {
        let sc = scene(
            &vol,
            &lat,
            &tf,
            spec(64, 64, az, el, false),
            RenderParams {
                step: 0.25,
                shading: false,
                ert: 1.0,
                ..RenderParams::default()
            },
        );
        let img = render_fast(&sc);
        let (mut best, mut at) = (0.0, 0);
        for (i, p) in img.iter().enumerate() {
            if p[3] > best {
                best = p[3];
                at = i;
            }
        }
        assert!(best > 0.1, "view {az},{el}: corner voxel not visible");
        let (x, y) = (at % 64, at / 64);
        assert_eq!(x >= 32, right, "view {az},{el}: brightest pixel at x={x}");
        assert_eq!(y < 32, top, "view {az},{el}: brightest pixel at y={y}");
        // And exactly where project() puts the corner.
        let (px, py) = sc
            .camera
            .project(glam::DVec3::splat((n - 1) as f64))
            .unwrap();
        assert!(
            (px - x as f64 - 0.5).abs() <= 2.0 && (py - y as f64 - 0.5).abs() <= 2.0,
            "view {az},{el}: at {x},{y}, projected {px},{py}"
        );
    }
}
