//! The work estimate behind `--balance cost` (#14): what the probe
//! counts, on volumes where the answer is known.
use comm::partition::KdBox;
use driver::prepare::balance::{FrameView, Probe, EMPTY_COST};
use kernel::camera::{CameraSpec, Projection};
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;

fn view(az: f64, ert: f64) -> FrameView {
    FrameView {
        camera: CameraSpec {
            az_deg: az,
            el_deg: 0.0,
            projection: Projection::Ortho,
            width: 256,
            height: 256,
            zoom: 1.0,
        },
        step: 0.5,
        ert,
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

/// Within 3 %: the probe's rays sample a box on a grid of 64² rays.
fn near(a: f64, b: f64) -> bool {
    (a - b).abs() <= 0.03 * b.abs().max(1e-9)
}

#[test]
fn without_termination_work_follows_the_samples_in_the_box() {
    let n = 65;
    let vol = Volume::new("u", [n; 3], [1.0; 3], vec![200; n * n * n]).unwrap();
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
    let vol = Volume::new("o", [n; 3], [1.0; 3], vec![200; n * n * n]).unwrap();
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
