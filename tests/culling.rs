//! Rays the fast paths never set up (#16): outside the screen rectangle
//! of the box a scene owns, and outside each row's span of that box's
//! projected outline (`Scene::screen_rect`, `Scene::row_spans`). A ray cut
//! wrongly would leave a pixel empty that the reference fills; the
//! whole-image comparisons of tests/simd.rs and tests/equivalence.rs see
//! that only where a scene's content reaches the outline, so here every
//! ray of many cameras, boxes and pixel sets is set up and checked.
mod common;
use common::*;
use kernel::domain::Domain;
use kernel::march::{in_span, SetupConsts};
use kernel::reference::{PixelSet, RenderParams};
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;

/// The cameras: axis-aligned and oblique orthographic views, a view from
/// straight above, zoom, roll, perspective from near and far (counted in
/// the tightness figures: true), and from inside the volume (false).
fn specs(w: u32, h: u32) -> Vec<(kernel::camera::CameraSpec, bool)> {
    let mut v = Vec::new();
    for (az, el) in [
        (0.0, 0.0),
        (90.0, 0.0),
        (30.0, 20.0),
        (250.0, 10.0),
        (45.0, 89.0),
    ] {
        for persp in [false, true] {
            v.push((spec(w, h, az, el, persp), true));
        }
    }
    let mut zoomed = spec(w, h, 30.0, 20.0, false);
    zoomed.zoom = 2.5;
    zoomed.roll_deg = 17.0;
    v.push((zoomed, true));
    let mut near = spec(w, h, 200.0, -35.0, true);
    near.zoom = 1.7;
    v.push((near, true));
    // Fly-through: the eye inside the volume, behind the inner box and
    // the Kd half (wide outlines, corners near the eye's plane), and
    // looking away from them.
    for focal in [[60.0, 60.0, 30.0], [2.0, 2.0, 30.0]] {
        let mut fly = spec(w, h, 0.0, 0.0, true);
        fly.position = Some([45.0, 45.0, 30.0]);
        fly.focal = Some(focal);
        v.push((fly, false));
    }
    v
}

/// Pixel sets: the whole screen, an interleaved pattern (3.5: every
/// second column from the first, every second row from the second), and
/// a clipped one.
fn pixel_sets(w: u32, h: u32) -> Vec<PixelSet> {
    let full = PixelSet::full(w, h);
    let pattern = PixelSet {
        ox: 1,
        oy: 0,
        sx: 2,
        sy: 2,
        pw: w / 2,
        ph: h / 2,
        clip: [0, 0, w / 2, h / 2],
    };
    let clipped = PixelSet {
        clip: [3, 5, w - 7, h - 2],
        ..full
    };
    vec![full, pattern, clipped]
}

#[test]
fn no_ray_outside_a_row_span_owns_a_sample() {
    let base = kernel::datasets::load("hipip", None).unwrap();
    // Anisotropic spacing: the outline is of the world box.
    let vol = Volume {
        spacing: [1.0, 1.3, 0.7],
        ..base
    };
    let cells = vol.cells();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("hipip").unwrap();
    // The whole volume, a Kd half, an inner box and a thin slab at a face.
    let boxes = [
        Domain::WHOLE,
        Domain::new([0, 0, 0], [cells[0] / 2, cells[1], cells[2]], cells),
        Domain::new([9, 20, 4], [40, 51, 33], cells),
        Domain::new([0, 0, cells[2] - 3], cells, cells),
    ];
    let (w, h) = (61, 47);
    let (mut hits, mut spanned, mut rect) = (0u64, 0u64, 0u64);
    for (s, tight) in specs(w, h) {
        for (bi, domain) in boxes.iter().enumerate() {
            let sc = scene_owning(&vol, &lat, &tf, *domain, s, RenderParams::default());
            let setup = SetupConsts::new(&sc);
            for (pi, px) in pixel_sets(w, h).iter().enumerate() {
                let spans = sc.row_spans(px);
                assert_eq!(spans.len(), px.ph as usize);
                let narrowed = px.restricted(sc.screen_rect());
                let [a0, b0, a1, b1] = px.clip;
                for b in b0..b1 {
                    for a in a0..a1 {
                        let (i, j) = px.screen(a, b);
                        let owned = setup.setup(&sc, i, j).is_some();
                        let [c0, d0, c1, d1] = narrowed.clip;
                        let in_rect = (c0..c1).contains(&a) && (d0..d1).contains(&b);
                        let in_row = in_span(&spans, a, b);
                        let at = || {
                            format!(
                                "view {},{} persp={:?} zoom {} box {bi} pixel set {pi}: \
                                 pixel ({i}, {j})",
                                s.az_deg, s.el_deg, s.projection, s.zoom
                            )
                        };
                        assert!(
                            !owned || in_rect,
                            "{} owns samples outside the rectangle",
                            at()
                        );
                        assert!(
                            !owned || in_row,
                            "{} owns samples outside its row's span",
                            at()
                        );
                        assert!(!in_row || in_rect, "{}: a span leaves the rectangle", at());
                        if tight {
                            hits += owned as u64;
                            spanned += in_row as u64;
                            rect += in_rect as u64;
                        }
                    }
                }
            }
        }
    }
    // Tight too: an oblique box's outline is a hexagon, and the spans keep
    // only their pixel of margin around it (the rectangle keeps the empty
    // corners). When written: 70 249 rays own samples, the spans hold
    // 86 042 pixels (1.22×: the margins of small boxes at this small
    // size), the rectangles 105 685.
    assert!(hits > 0);
    assert!(
        (spanned as f64) < 1.3 * hits as f64,
        "spans {spanned} for {hits} rays that own samples"
    );
    assert!(
        (spanned as f64) < 0.9 * rect as f64,
        "spans {spanned} vs rectangle {rect}: the outline cut nothing"
    );
}

/// A perspective eye inside the box sees it all around: no outline, so
/// every pixel of the clip is a candidate, and rays still own samples.
#[test]
fn an_eye_inside_the_box_keeps_every_pixel() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let cells = vol.cells();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("hipip").unwrap();
    let mut s = spec(32, 24, 30.0, 20.0, true);
    let c = cells.map(|v| v as f64 / 2.0);
    s.position = Some(c);
    s.focal = Some([c[0] + 1.0, c[1] + 0.5, c[2]]);
    let sc = scene_owning(&vol, &lat, &tf, Domain::WHOLE, s, RenderParams::default());
    let px = PixelSet::full(32, 24);
    assert_eq!(sc.screen_rect(), [0, 0, 32, 24]);
    assert!(sc.row_spans(&px).iter().all(|&s| s == [0, 32]));
    let setup = SetupConsts::new(&sc);
    assert!((0..24).all(|j| (0..32).all(|i| setup.setup(&sc, i, j).is_some())));
}

/// Pixels outside the spans come out empty even when the output buffer
/// held another frame: the renderers clear it (`march::for_each_tile`).
#[test]
fn pixels_outside_the_spans_are_cleared() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let cells = vol.cells();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("hipip").unwrap();
    let sc = scene_owning(
        &vol,
        &lat,
        &tf,
        Domain::new([9, 20, 4], [40, 51, 33], cells),
        spec(40, 30, 30.0, 20.0, false),
        RenderParams::default(),
    );
    let px = PixelSet::full(40, 30);
    let spans = sc.row_spans(&px);
    let blocks = kernel::bricks::Blocks::new(lat.view(), kernel::paths::LINEAR_BLOCK).unwrap();
    let src = kernel::simd::Source::Linear(&blocks);
    for simd in [false, true] {
        let mut out = vec![[1.0f32; 4]; px.len()];
        if simd {
            kernel::simd::render(
                &sc,
                &src,
                true,
                kernel::simd::Isa::Best,
                kernel::simd::Packet::Rays8,
                &px,
                &mut out,
            )
            .unwrap();
        } else {
            kernel::march::render(&sc, &px, &mut out);
        }
        let outside = (0..30u32)
            .flat_map(|b| (0..40u32).map(move |a| (a, b)))
            .filter(|&(a, b)| !in_span(&spans, a, b))
            .collect::<Vec<_>>();
        assert!(outside.len() > 300, "the box leaves most of the screen");
        for (a, b) in outside {
            assert_eq!(
                out[(b * 40 + a) as usize],
                [0.0; 4],
                "simd={simd} pixel ({a}, {b})"
            );
        }
    }
}
