//! The work estimate behind `--balance cost` (#14): what the probe
//! counts, on volumes where the answer is known.
use comm::partition::KdBox;
use driver::prepare::balance::{FrameView, Probe, CELL_COST, EMPTY_COST};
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
        cells: false,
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
    let (w, a, b) = (p.samples(&whole), p.samples(&lo), p.samples(&hi));
    assert!(w > 0.0);
    assert!(near(a + b, w), "{a} + {b} vs {w}");
    assert!(near(a, b), "{a} vs {b}");
    // A transparent volume: every sample skipped, at EMPTY_COST each.
    let clear = TransferFunction::preset("transparent").unwrap();
    let q = Probe::new(&vol, &clear, &view(0.0, 1.0), None).unwrap();
    assert!(
        near(q.samples(&whole), EMPTY_COST * w),
        "{} vs {}",
        q.samples(&whole),
        w
    );
}

#[test]
fn with_the_cell_mask_transparent_voxels_of_kept_blocks_cost_cell_cost() {
    // Every other x-slab of 4 voxels visible (value 200), the others 0:
    // no block of 16 is transparent, so block skipping keeps them all, and
    // half the samples sit at transparent voxels. With the mask the probe
    // prices those at CELL_COST.
    let n = 65;
    let data: Vec<u8> = (0..n * n * n)
        .map(|k| if (k % n) / 4 % 2 == 0 { 200 } else { 0 })
        .collect();
    let vol = Volume::new("s", [n; 3], [1.0; 3], data).unwrap();
    let faint = TransferFunction::from_points(&[
        (0.0, [0.0; 4]),
        (40.0, [0.0; 4]),
        (255.0, [1.0, 1.0, 1.0, 0.01]),
    ]);
    let (whole, _, _) = halves(n as i64 - 1);
    let off = Probe::new(&vol, &faint, &view(30.0, 1.0), None).unwrap();
    let on = Probe::new(
        &vol,
        &faint,
        &FrameView {
            cells: true,
            ..view(30.0, 1.0)
        },
        None,
    )
    .unwrap();
    let (a, b) = (off.samples(&whole), on.samples(&whole));
    // Half the samples at 1, half at CELL_COST.
    let want = a * (1.0 + CELL_COST) / 2.0;
    assert!(
        (b - want).abs() <= 0.05 * want,
        "{b} vs {want} (without the mask {a})"
    );
    // 16-bit data has no mask: the flag changes nothing there.
    let w: Vec<u16> = vol.data.iter().map(|&v| v as u16 * 257).collect();
    let vol16 = Volume::new_u16("s16", vol.dims, vol.spacing, &w).unwrap();
    let (a16, b16) = (
        Probe::new(&vol16, &faint, &view(30.0, 1.0), None)
            .unwrap()
            .samples(&whole),
        Probe::new(
            &vol16,
            &faint,
            &FrameView {
                cells: true,
                ..view(30.0, 1.0)
            },
            None,
        )
        .unwrap()
        .samples(&whole),
    );
    assert_eq!(a16, b16);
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
    assert!(near(p.samples(&lo), p.samples(&hi)));
    assert!(near(p.samples(&lo), p.samples(&whole)));
    assert!(p.samples(&whole) < 0.1 * all.samples(&whole));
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
        p.samples(&lo) > 3.0 * p.samples(&hi),
        "{} vs {}",
        p.samples(&lo),
        p.samples(&hi)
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
            let (w, a, b) = (p.samples(&whole), p.samples(&lo), p.samples(&hi));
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
    let (a, b) = (fine.samples(&whole) * 0.5, coarse.samples(&whole) * 0.1);
    assert!(
        (a - b).abs() <= 0.05 * a,
        "voxels reached: {a} at step 0.5, {b} at 0.1"
    );
    // And it is the depth the medium allows: 44 voxels of the 128 (per
    // ray that crosses the volume), so well short of the box.
    let all = Probe::new(&vol, &tf, &view_at(0.0, 0.0, 0.5, 1.0), None).unwrap();
    let ratio = fine.samples(&whole) / all.samples(&whole);
    let want = (0.01f64).ln() / (0.9f64).ln() / 128.0;
    assert!((ratio - want).abs() <= 0.03, "ratio {ratio}, want {want}");
}

/// The frame's samples of a volume, or of those inside box `within`
/// (cells), counted per pixel's ray as the kernel computes them
/// (`kernel::camera::ray_samples`).
fn frame_samples(
    spec: CameraSpec,
    dims: [usize; 3],
    spacing: [f64; 3],
    step: f64,
    within: Option<&KdBox>,
) -> f64 {
    let cells = dims.map(|d| d as i64 - 1);
    let hi = glam::DVec3::new(
        cells[0] as f64 * spacing[0],
        cells[1] as f64 * spacing[1],
        cells[2] as f64 * spacing[2],
    );
    let cam = kernel::camera::Camera::new(spec, glam::DVec3::ZERO, hi).unwrap();
    let smin = spacing.iter().copied().fold(f64::INFINITY, f64::min);
    let mut total = 0.0;
    for j in 0..spec.height {
        for i in 0..spec.width {
            let Some(rs) = kernel::camera::ray_samples(&cam.ray(i, j), spacing, cells, step * smin)
            else {
                continue;
            };
            total += match within {
                None => rs.count as f64,
                Some(b) => (0..rs.count)
                    .filter(|&k| {
                        let p = rs.g0 + rs.gd * (rs.step * (k as f64 + 0.5));
                        (0..3).all(|a| p[a] >= b.lo[a] as f64 && p[a] < b.hi[a] as f64)
                    })
                    .count() as f64,
            };
        }
    }
    total
}

#[test]
fn probe_samples_count_the_frame_s_rays_and_steps() {
    // Without termination or skipping, the probe's samples of the whole
    // volume are the frame's own: its rays per probe ray (the pixel size)
    // and samples per probe sample (the step) both scaled in, whatever
    // the spacing, zoom, image size and projection.
    let tf = TransferFunction::preset("gray").unwrap();
    // dims, spacing, azimuth, elevation, image height, projection, tolerance.
    type Case = ([usize; 3], [f64; 3], f64, f64, u32, Projection, f64);
    let cases: [Case; 5] = [
        (
            [65, 65, 65],
            [1.0; 3],
            30.0,
            20.0,
            256,
            Projection::Ortho,
            0.03,
        ),
        (
            [65, 49, 33],
            [1.0, 1.5, 2.5],
            200.0,
            -35.0,
            192,
            Projection::Ortho,
            0.03,
        ),
        (
            [65, 65, 65],
            [1.0; 3],
            0.0,
            89.0,
            128,
            Projection::Ortho,
            0.03,
        ),
        (
            [65, 65, 65],
            [1.0; 3],
            250.0,
            10.0,
            320,
            Projection::Ortho,
            0.03,
        ),
        // Perspective rays fan out: the pixel is sized at the centre.
        (
            [65, 65, 65],
            [1.0; 3],
            30.0,
            20.0,
            256,
            Projection::Persp { fov_deg: 30.0 },
            0.08,
        ),
    ];
    for (dims, spacing, az, el, px, projection, tol) in cases {
        let data = vec![200u8; dims.iter().product()];
        let vol = Volume::new("u", dims, spacing, data).unwrap();
        let mut v = view_at(az, el, 0.5, 1.0);
        v.camera.width = px;
        v.camera.height = px * 3 / 4;
        v.camera.projection = projection;
        v.camera.zoom = 1.3;
        let p = Probe::new(&vol, &tf, &v, None).unwrap();
        let whole = KdBox {
            lo: [0; 3],
            hi: dims.map(|d| d as i64 - 1),
        };
        let (got, want) = (
            p.samples(&whole) * p.frame_scale(),
            frame_samples(v.camera, dims, spacing, 0.5, None),
        );
        assert!(
            (got - want).abs() <= tol * want,
            "{dims:?} {spacing:?} view {az},{el} {px}px {projection:?}: probe {got}, frame {want}"
        );
    }
}

#[test]
fn a_box_s_pixels_are_the_rays_the_kernel_sets_up() {
    // The pixels of each box of a split are the rays the kernel sets up
    // for its rank at i = 0 (its partial image's pixels inside the outline
    // of its box, Scene::span_rays, counted by the SIMD path itself), less
    // the spans' margin of a pixel and unrounded; the work adds RAY_COST
    // of each to the samples.
    use driver::frame::plan::FramePlan;
    use kernel::domain::Domain;
    use kernel::reference::{RenderParams, Scene};
    let dims = [65, 49, 33];
    let spacing = [1.0, 1.5, 2.5];
    let vol = Volume::new("u", dims, spacing, vec![200u8; dims.iter().product()]).unwrap();
    let tf = TransferFunction::preset("gray").unwrap();
    let cells = dims.map(|d| d as i64 - 1);
    let layout = comm::partition::Layout::new(8, 0).unwrap();
    let lat = vol.whole_lattice();
    let blocks = kernel::bricks::Blocks::new(lat.view(), kernel::paths::LINEAR_BLOCK).unwrap();
    for persp in [false, true] {
        let mut v = view_at(30.0, 20.0, 0.5, 1.0);
        if persp {
            v.camera.projection = Projection::Persp { fov_deg: 30.0 };
        }
        let p = Probe::new(&vol, &tf, &v, None).unwrap();
        let plan = FramePlan::of(layout, cells, spacing, v.camera).unwrap();
        let cam = kernel::camera::Camera::new(
            v.camera,
            glam::DVec3::ZERO,
            glam::DVec3::from_array([0, 1, 2].map(|a| cells[a] as f64 * spacing[a])),
        )
        .unwrap();
        let (mut rects, mut rays_all, mut probed, mut boxed) = (0.0, 0.0, 0.0, 0.0);
        for rank in 0..8 {
            let b = plan.boxes[rank];
            let set = plan.pixel_set(rank, spacing);
            let sc = Scene::new(
                lat.view(),
                Domain::new(b.lo, b.hi, cells),
                cam,
                spacing,
                cells,
                &tf,
                RenderParams::default(),
                1.0,
            )
            .unwrap();
            let rays = sc.span_rays(&set);
            // The SIMD path counts the same rays.
            let mut out = vec![[0.0; 4]; set.len()];
            let src = kernel::simd::Source::Linear(&blocks);
            let counts = kernel::simd::render(
                &sc,
                &src,
                true,
                kernel::simd::Isa::Best,
                kernel::simd::Packet::Rays8,
                &set,
                &mut out,
            )
            .unwrap();
            assert_eq!(counts.rays, rays, "persp={persp} rank {rank}");
            let got = p.pixels(&b) * p.frame_scale();
            // Each row's span has a pixel of margin either side and its
            // band a pixel above and below: at most 2 + 2 pixels a row and
            // the outline's width at the top and bottom.
            let spans = sc.row_spans(&set);
            let rows = spans.iter().filter(|s| s[1] > s[0]).count() as f64;
            let widest = spans.iter().map(|s| s[1] - s[0]).max().unwrap_or(0) as f64;
            let inner = rays as f64 - 4.0 * rows - 4.0 * widest;
            assert!(
                inner <= got && got <= rays as f64,
                "persp={persp} rank {rank}: {got} not in [{inner}, {rays}]"
            );
            assert!(rays > 0);
            let [a0, b0, a1, b1] = set.clip;
            rects += ((a1 - a0) * (b1 - b0)) as f64;
            rays_all += rays as f64;
            // What a rectangle model of the probe would count.
            let w3 =
                |v: [i64; 3]| glam::DVec3::from_array([0, 1, 2].map(|a| v[a] as f64 * spacing[a]));
            let [u0, v0, u1, v1] = cam.plane_box(w3(b.lo), w3(b.hi)).unwrap();
            let c = |x: f64, h: f64| x.clamp(-h, h);
            let per = v.camera.height as f64 / (2.0 * cam.half_h);
            boxed += (c(u1, cam.half_w) - c(u0, cam.half_w))
                * (c(v1, cam.half_h) - c(v0, cam.half_h))
                * per
                * per;
            probed += got;
            let w = p.work(&b);
            let ray = driver::prepare::balance::RAY_COST * p.pixels(&b);
            assert!((w - p.samples(&b) - ray).abs() <= 1e-9 * w);
        }
        // The outline is finer than the rectangle at an oblique view (when
        // written: 0.935 of the rectangles' pixels, orthographic; small
        // boxes at 256² are mostly margin).
        assert!(
            rays_all < 0.96 * rects,
            "persp={persp}: {rays_all} rays, {rects} in rectangles"
        );
        // And the probe counts the outline, not the rectangle (when written:
        // 0.93 of the rectangles, orthographic).
        assert!(
            probed < 0.95 * boxed,
            "persp={persp}: probe {probed}, rectangles {boxed}"
        );
    }
}

#[test]
fn the_planes_of_a_view_do_not_depend_on_the_image_size() {
    // `ivr prepare --balance cost` places planes without the frame's size
    // (tests/cli.rs renders its rank files at another): both terms of the
    // work scale with the pixel area, so the planes agree.
    use driver::prepare::balance::{split, BalanceMode};
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let tf = TransferFunction::preset("hipip").unwrap();
    for n in [3usize, 8] {
        let layout = comm::partition::Layout::new(n, 0).unwrap();
        // (The aspect may move a plane: a narrower screen clips boxes.)
        let planes: Vec<_> = [(1024, 1024), (56, 56), (48, 40), (1200, 1000)]
            .into_iter()
            .map(|(w, h)| {
                let mut v = view_at(30.0, 20.0, 0.5, 0.99);
                v.camera.width = w;
                v.camera.height = h;
                v.skip = Some(8);
                split(&vol, layout, BalanceMode::Cost, &tf, &v, None)
                    .unwrap()
                    .planes
            })
            .collect();
        // Same aspect, any size: the same planes, bit for bit.
        assert_eq!(planes[0], planes[1], "N = {n}");
        assert_eq!(planes[2], planes[3], "N = {n}");
    }
}

#[test]
fn a_probe_shared_among_processes_is_the_one_process_probe() {
    // Under MPI each process reads the planes of its block rows and the
    // tables are combined (`Probe::new`); W threads with in-process
    // communicators stand for the processes. Their planes and the work
    // of every box of a split are the one-process probe's, bit for bit:
    // W = 7 over hipip's 5 block rows at skip 16 leaves two processes
    // without a row, and 16-bit voxels, skipping off and a perspective
    // view take the other ways through it.
    use driver::prepare::balance::{split, BalanceMode};
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let w16: Vec<u16> = vol.data.iter().map(|&v| v as u16 * 257).collect();
    let vol16 = Volume::new_u16("h16", vol.dims, vol.spacing, &w16).unwrap();
    let tf = TransferFunction::preset("hipip").unwrap();
    let layout = comm::partition::Layout::new(8, 0).unwrap();
    let boxes = comm::partition::kd_tree(vol.cells(), 8).unwrap().0;
    let mut persp = view_at(30.0, 20.0, 0.5, 0.99);
    persp.camera.projection = Projection::Persp { fov_deg: 30.0 };
    let mut off = view_at(30.0, 20.0, 0.5, 0.99);
    off.skip = None;
    let cases = [
        (&vol, view_at(30.0, 20.0, 0.5, 0.99)),
        (&vol16, view_at(30.0, 20.0, 0.5, 0.99)),
        (&vol, off),
        (&vol, persp),
    ];
    for (k, (v, fv)) in cases.iter().enumerate() {
        let src: &dyn kernel::source::VoxelSource = *v;
        let one = Probe::new(src, &tf, fv, None).unwrap();
        let work: Vec<u64> = boxes.iter().map(|b| one.work(b).to_bits()).collect();
        let planes = split(src, layout, BalanceMode::Cost, &tf, fv, None)
            .unwrap()
            .planes;
        for w in [2usize, 3, 7] {
            let comms = comm::local::LocalComm::world(w).unwrap();
            let (tf, boxes) = (&tf, &boxes);
            let got: Vec<_> = std::thread::scope(|s| {
                let runs: Vec<_> = comms
                    .into_iter()
                    .map(|c| {
                        s.spawn(move || {
                            let c: &dyn comm::Communicator = &c;
                            let p = Probe::new(src, tf, fv, Some(c)).unwrap();
                            let work: Vec<u64> =
                                boxes.iter().map(|b| p.work(b).to_bits()).collect();
                            let sp = split(src, layout, BalanceMode::Cost, tf, fv, Some(c));
                            (work, sp.unwrap().planes)
                        })
                    })
                    .collect();
                runs.into_iter().map(|r| r.join().unwrap()).collect()
            });
            for (rank, (wk, pl)) in got.iter().enumerate() {
                assert_eq!(
                    wk, &work,
                    "case {k}, W = {w}, rank {rank}: the work of the boxes"
                );
                assert_eq!(pl, &planes, "case {k}, W = {w}, rank {rank}: the planes");
            }
        }
    }
}

#[test]
fn perspective_boxes_near_the_eye_get_their_denser_rays() {
    // A perspective frame samples a box near the eye with more rays than
    // one far from it; the probe weighs its samples by the rays' density
    // (1/z²), so each half along the view gets the frame's count.
    let n = 65;
    let vol = uniform(n, 200);
    let tf = TransferFunction::preset("gray").unwrap();
    let mut v = view_at(0.0, 0.0, 0.5, 1.0);
    v.camera.projection = Projection::Persp { fov_deg: 40.0 };
    v.camera.zoom = 1.5;
    v.camera.width = 160;
    v.camera.height = 160;
    let p = Probe::new(&vol, &tf, &v, None).unwrap();
    // Seen along x from +x: the upper half is the near one.
    let (whole, far, near_half) = halves(n as i64 - 1);
    let mut got = Vec::new();
    for b in [whole, far, near_half] {
        let (g, w) = (
            p.samples(&b) * p.frame_scale(),
            frame_samples(v.camera, [n; 3], [1.0; 3], 0.5, Some(&b)),
        );
        assert!((g - w).abs() <= 0.05 * w, "box {b:?}: probe {g}, frame {w}");
        got.push(w);
    }
    assert!(
        got[2] > 1.3 * got[1],
        "the near half is sampled more: {got:?}"
    );
}

#[test]
fn following_only_the_rays_over_a_box_changes_no_bit() {
    // `Probe::samples` follows only the probe rays over a box's shadow;
    // the plain sum over every ray is the reference. Boxes of every Kd
    // split up to 64 groups, slivers, boxes outside the volume and the
    // whole, at oblique, axis-parallel and top-down views, with and
    // without termination, on a volume whose work varies in space.
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let tf = TransferFunction::preset("hipip").unwrap();
    let cells = vol.cells();
    let mut boxes = Vec::new();
    for g in [1, 2, 3, 5, 8, 13, 64] {
        boxes.extend(comm::partition::kd_tree(cells, g).unwrap().0);
    }
    boxes.push(KdBox {
        lo: [10, 0, 0],
        hi: [11, cells[1], cells[2]],
    });
    boxes.push(KdBox {
        lo: [0, 30, 5],
        hi: [cells[0], 30, 40],
    });
    boxes.push(KdBox {
        lo: [cells[0] + 5; 3],
        hi: [cells[0] + 9; 3],
    });
    let mut nonzero = 0;
    for (az, el) in [
        (30.0, 20.0),
        (0.0, 0.0),
        (90.0, 0.0),
        (0.0, 90.0),
        (250.0, -10.0),
    ] {
        for ert in [1.0, 0.99] {
            let p = Probe::new(&vol, &tf, &view_at(az, el, 0.5, ert), None).unwrap();
            for b in &boxes {
                let (fast, plain) = (p.samples(b), p.samples_all_rays(b));
                assert_eq!(
                    fast.to_bits(),
                    plain.to_bits(),
                    "view {az},{el} ert {ert} box {b:?}: {fast} vs {plain}"
                );
                nonzero += (plain > 0.0) as usize;
            }
        }
    }
    // The comparison is not between zeros.
    assert!(nonzero > boxes.len() * 5, "{nonzero} boxes with work");
}
