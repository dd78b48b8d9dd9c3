//! The work estimate behind `--balance cost` (#14): what the probe
//! counts, on volumes where the answer is known.
use comm::partition::KdBox;
use driver::prepare::balance::{FrameView, Probe, EMPTY_COST};
use kernel::camera::{CameraSpec, Projection};
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;

fn view(az: f64, ert: f64) -> FrameView {
    view_at(az, 0.0, 0.5, ert)
}

fn view_at(az: f64, el: f64, step: f64, ert: f64) -> FrameView {
    FrameView {
        camera: CameraSpec {
            az_deg: az,
            el_deg: el,
            projection: Projection::Ortho,
            width: 256,
            height: 256,
            zoom: 1.0,
            up: kernel::camera::DEFAULT_UP,
            roll_deg: 0.0,
            focal: None,
            position: None,
        },
        step,
        ert,
        skip: Some(16),
    }
}

fn halves(c: i64) -> (KdBox, KdBox, KdBox) {
    let whole = KdBox {
        lo: [0; 3],
        hi: [c; 3],
    };
    let (mut lo, mut hi) = (whole, whole);
    lo.hi[0] = c / 2;
    hi.lo[0] = c / 2;
    (whole, lo, hi)
}

/// A cube of n³ voxels of value v.
fn uniform(n: usize, v: u8) -> Volume {
    Volume::new("u", [n; 3], [1.0; 3], vec![v; n * n * n]).unwrap()
}

/// Within 3 %: the probe's rays sample a box on a grid of 64² rays.
fn near(a: f64, b: f64) -> bool {
    (a - b).abs() <= 0.03 * b.abs().max(1e-9)
}

#[test]
fn without_termination_work_follows_the_samples_in_the_box() {
    let n = 65;
    let vol = uniform(n, 200);
    let tf = TransferFunction::preset("gray").unwrap();
    let p = Probe::new(&vol, &tf, &view(0.0, 1.0), None).unwrap();
    let (whole, lo, hi) = halves(n as i64 - 1);
    let (w, a, b) = (p.work(&whole), p.work(&lo), p.work(&hi));
    assert!(w > 0.0);
    assert!(near(a + b, w), "{a} + {b} vs {w}");
    assert!(near(a, b), "{a} vs {b}");
    // A transparent volume: every sample skipped, at EMPTY_COST each.
    let clear = TransferFunction::preset("transparent").unwrap();
    let q = Probe::new(&vol, &clear, &view(0.0, 1.0), None).unwrap();
    assert!(
        near(q.work(&whole), EMPTY_COST * w),
        "{} vs {}",
        q.work(&whole),
        w
    );
}

#[test]
fn rays_stop_counting_at_each_box_s_own_threshold() {
    // Opaque everywhere, seen along x: a ray stops a few samples after
    // entering any box, so each half costs about what the whole does, far
    // less than its samples.
    let n = 65;
    let vol = uniform(n, 200);
    let tf = TransferFunction::preset("opaque").unwrap();
    let all = Probe::new(&vol, &tf, &view(0.0, 1.0), None).unwrap();
    let p = Probe::new(&vol, &tf, &view(0.0, 0.99), None).unwrap();
    let (whole, lo, hi) = halves(n as i64 - 1);
    assert!(near(p.work(&lo), p.work(&hi)));
    assert!(near(p.work(&lo), p.work(&whole)));
    assert!(p.work(&whole) < 0.1 * all.work(&whole));
    // Opaque only in the far half (x < 32, the eye on +x): the near half
    // is empty and cheap, the far half stops early too; with a
    // translucent far half the far box costs its samples.
    let mut data = vec![0u8; n * n * n];
    for (k, v) in data.iter_mut().enumerate() {
        if k % n < 32 {
            *v = 200;
        }
    }
    let vol = Volume::new("f", [n; 3], [1.0; 3], data).unwrap();
    // Transparent up to 40 (so the empty half is skipped), faint above.
    let faint = TransferFunction::from_points(&[
        (0.0, [0.0; 4]),
        (40.0, [0.0; 4]),
        (255.0, [1.0, 1.0, 1.0, 0.1]),
    ]);
    let p = Probe::new(&vol, &faint, &view(0.0, 0.99), None).unwrap();
    assert!(
        p.work(&lo) > 3.0 * p.work(&hi),
        "{} vs {}",
        p.work(&lo),
        p.work(&hi)
    );
}

#[test]
fn oblique_rays_split_their_samples_exactly_between_boxes() {
    // Without termination a ray's samples in two halves add up to its
    // samples in the whole, at any view (the general plane and slab
    // branches, not only axis-parallel rays).
    let n = 65;
    let vol = uniform(n, 200);
    let tf = TransferFunction::preset("gray").unwrap();
    for (az, el) in [(30.0, 20.0), (200.0, -35.0), (0.0, 89.0)] {
        let p = Probe::new(&vol, &tf, &view_at(az, el, 0.5, 1.0), None).unwrap();
        for axis in 0..3 {
            let whole = KdBox {
                lo: [0; 3],
                hi: [n as i64 - 1; 3],
            };
            let (mut lo, mut hi) = (whole, whole);
            lo.hi[axis] = 23;
            hi.lo[axis] = 23;
            let (w, a, b) = (p.work(&whole), p.work(&lo), p.work(&hi));
            // Each sample lies in exactly one half (up to the one sample
            // per ray that a face can shift).
            assert!(
                (a + b - w).abs() <= 0.01 * w,
                "view {az},{el} axis {axis}: {a} + {b} vs {w}"
            );
        }
    }
}

#[test]
fn the_depth_a_ray_reaches_does_not_depend_on_the_probe_spacing() {
    // A uniform medium of opacity α per voxel ends a ray after
    // ln(1 − ERT)/ln(1 − α) voxels whatever the step: at step 0.5 the
    // probe samples each frame step; at step 0.1 on a larger volume it
    // samples more coarsely than the frame (its spacing is longer than
    // the step), and the work in voxels (work × step) must agree.
    let n = 129;
    let vol = uniform(n, 255);
    let tf = TransferFunction::from_points(&[(0.0, [0.0; 4]), (255.0, [1.0, 1.0, 1.0, 0.1])]);
    let whole = KdBox {
        lo: [0; 3],
        hi: [n as i64 - 1; 3],
    };
    let fine = Probe::new(&vol, &tf, &view_at(0.0, 0.0, 0.5, 0.99), None).unwrap();
    let coarse = Probe::new(&vol, &tf, &view_at(0.0, 0.0, 0.1, 0.99), None).unwrap();
    let (a, b) = (fine.work(&whole) * 0.5, coarse.work(&whole) * 0.1);
    assert!(
        (a - b).abs() <= 0.05 * a,
        "voxels reached: {a} at step 0.5, {b} at 0.1"
    );
    // And it is the depth the medium allows: 44 voxels of the 128 (per
    // ray that crosses the volume), so well short of the box.
    let all = Probe::new(&vol, &tf, &view_at(0.0, 0.0, 0.5, 1.0), None).unwrap();
    let ratio = fine.work(&whole) / all.work(&whole);
    let want = (0.01f64).ln() / (0.9f64).ln() / 128.0;
    assert!((ratio - want).abs() <= 0.03, "ratio {ratio}, want {want}");
}
