//! The interleaved pipeline end to end (in-process backend).
mod common;
use comm::partition::{self, Layout, Rect};
use comm::sparse::Tile;
use common::*;
use driver::frame::{self, FramePlan, FrameSpec};
use kernel::interleave::Filter;
use kernel::paths::KernelOptions;
use kernel::reference::{render_pixel, LatticeField, RenderParams, Scene};
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;

fn pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
}

fn frame(name: &str, w: u32, h: u32, az: f64, el: f64, persp: bool, ert: f64) -> FrameSpec {
    FrameSpec {
        camera: spec(w, h, az, el, persp),
        params: RenderParams {
            step: 0.5,
            shading: true,
            ert,
            ..RenderParams::default()
        },
        tf: TransferFunction::preset(kernel::datasets::default_tf(name)).unwrap(),
        kernel: KernelOptions::default(),
        precision: frame::Precision::F32,
        compositor: Default::default(),
        opacity_correction: true,
        background: comm::pixel::Background::BLACK,
    }
}

/// Rank files in the default bricked layout (what `ivr prepare` writes).
const EDGE: usize = kernel::bricks::DEFAULT_EDGE;

fn single(vol: &Volume, f: &FrameSpec) -> Vec<u8> {
    let lat = vol.whole_lattice();
    let sc = scene(vol, &lat, &f.tf, f.camera, f.params);
    // The same path as the ranks (SIMD over bricks), so i = 0 can be
    // compared byte for byte.
    comm::pixel::rgba_to_rgb8(&render_simd(&sc))
}

/// Rounds of the default compositor for G groups.
fn rounds(g: usize) -> usize {
    comm::strategy::Strategy::default()
        .compositor()
        .schedule(g)
        .rounds()
}

fn worst8(a: &[u8], b: &[u8], w: u32) -> (u8, (u32, u32)) {
    let m = kernel::image::compare(w, (a.len() / 3) as u32 / w, a, b);
    (m.max_abs, m.max_at)
}

/// With early termination off, a Kd split at i = 0 samples exactly the
/// points of the whole render with the same values (locate() keeps
/// fractions bit-identical) and composites the segments with `over`.
/// Float `over` of two partial sums is not the same sum as one running
/// sum, so equality holds after 8-bit rounding almost everywhere: one
/// level where a value sits on a rounding boundary.
const I0_MAX_ABS_NO_ERT: u8 = 1;
/// With ERT 0.99 each rank terminates on its own segment's opacity, so a
/// pixel may keep up to 1% (1.1% with specular) more light than the whole
/// render: 0.011·255 ≈ 3 levels.
const I0_MAX_ABS_ERT: u8 = 3;

#[test]
fn interleave_0_equals_the_single_rank_render() {
    let skull = kernel::datasets::skull(96).unwrap();
    let vols = [
        ("hipip", kernel::datasets::load("hipip", None).unwrap()),
        ("head", kernel::datasets::load("head", None).unwrap()),
        ("skull", skull),
    ];
    let views = [
        (30.0, 20.0, false),
        (0.0, 0.0, false),
        (90.0, 0.0, false),
        (0.0, 90.0, false),
        (45.0, 89.0, false),
        (10.0, 2.0, true),
        (200.0, -35.0, true),
    ];
    let p = pool();
    for (name, vol) in &vols {
        for n in [1usize, 2, 4, 8] {
            let prep =
                driver::prepare::prepare_temp(vol, Layout::new(n, 0).unwrap(), Filter::Tent, EDGE)
                    .unwrap();
            for &(az, el, persp) in &views {
                for (ert, tol) in [(1.0, I0_MAX_ABS_NO_ERT), (0.99, I0_MAX_ABS_ERT)] {
                    let f = frame(name, 64, 56, az, el, persp, ert);
                    let want = single(vol, &f);
                    let got = frame::render_local(prep.dir.path(), &prep.manifest, &f, &p).unwrap();
                    let (d, at) = worst8(&want, &got.rgb, 64);
                    assert!(d <= tol, "{name} N={n} view {az},{el} persp={persp} ert={ert}: differs by {d} at {at:?}");
                    assert_eq!(got.rounds as usize, rounds(n));
                }
            }
            // The cell estimator reads only the corners the value reads,
            // which every rank holds for the samples it owns: the same
            // equality.
            for &(az, el, persp) in &views[..2] {
                let mut f = frame(name, 64, 56, az, el, persp, 1.0);
                f.params.normals = kernel::shade::Normals::Cell;
                let want = single(vol, &f);
                let got = frame::render_local(prep.dir.path(), &prep.manifest, &f, &p).unwrap();
                let (d, at) = worst8(&want, &got.rgb, 64);
                assert!(
                    d <= I0_MAX_ABS_NO_ERT,
                    "{name} N={n} view {az},{el} cell normals: differs by {d} at {at:?}"
                );
            }
        }
    }
}

#[test]
fn stage_counts_voxels_and_pixels_written_once() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let s3 = vol.len() as f64;
    let p = pool();
    for n in [1usize, 2, 4, 8] {
        let mut max_by_i = Vec::new();
        for i in 0..=n.trailing_zeros() {
            let layout = Layout::new(n, i).unwrap();
            let prep = driver::prepare::prepare_temp(&vol, layout, Filter::Tent, EDGE).unwrap();
            let f = frame("hipip", 40, 30, 30.0, 20.0, false, 0.99);
            let res = frame::render_local(prep.dir.path(), &prep.manifest, &f, &p).unwrap();
            assert_eq!(res.rounds as usize, rounds(n >> i), "N={n} i={i}");
            // Resident voxels: S³/N plus ghosts, whatever i is.
            let vox: Vec<f64> = res
                .figures
                .iter()
                .map(|f| f.resident_voxels as f64)
                .collect();
            let mx = vox.iter().cloned().fold(0.0, f64::max);
            let mn = vox.iter().cloned().fold(f64::INFINITY, f64::min);
            assert!(mn >= s3 / n as f64, "N={n} i={i}: a rank holds {mn} < S³/N");
            assert!(
                mx <= 1.6 * s3 / n as f64 + 4000.0,
                "N={n} i={i}: a rank holds {mx} voxels (S³/N = {})",
                s3 / n as f64
            );
            max_by_i.push(mx);
            // Every pixel of the final image is written exactly once: the
            // final bands of the ranks of each local id tile their partial
            // image, and the partial images tile the screen.
            let plan = FramePlan::new(&prep.manifest, f.camera).unwrap();
            let tiles: Vec<Vec<u8>> = (0..n)
                .map(|r| {
                    let cp = plan.composite_plan(r, prep.manifest.spacing, f.precision);
                    let band = f
                        .compositor
                        .compositor()
                        .schedule(cp.order.len())
                        .final_band(cp.me, Rect::of_size(cp.pw, cp.ph));
                    comm::gather::convert(r, &Tile::transparent(band))
                })
                .collect();
            let mut img = vec![0u8; 40 * 30 * 3];
            let mut writes = vec![0u8; 40 * 30];
            comm::gather::rearrange(&plan, (40, 30, 3), &tiles, &mut img, Some(&mut writes))
                .unwrap();
            assert!(
                writes.iter().all(|&w| w == 1),
                "N={n} i={i}: some pixel not written exactly once"
            );
            // Partial images hold at most P²/2^i pixels.
            let part = |a: u32, b: u32| {
                (40f64 / (1u32 << a) as f64).ceil() * (30f64 / (1u32 << b) as f64).ceil()
            };
            let bound = part(i.div_ceil(2), i / 2).max(part(i / 2, i.div_ceil(2)));
            for fg in &res.figures {
                assert!(
                    fg.partial_pixels as f64 <= bound,
                    "N={n} i={i}: partial image of {} pixels > {bound}",
                    fg.partial_pixels
                );
            }
        }
        let (a, b) = (max_by_i[0], max_by_i[max_by_i.len() - 1]);
        assert!(
            b <= 1.25 * a && a <= 1.25 * b,
            "N={n}: rank memory changes with i: {max_by_i:?}"
        );
    }
}

/// Each partial of the oracle is the f64 reference; the pipeline uses the
/// fast f32 path (≤ 1/255 each, see equivalence.rs) and composites up to
/// 8 partials: two 8-bit levels.
const ORACLE_MAX_ABS: u8 = 2;

#[test]
fn interleaved_frames_match_a_communication_free_oracle() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let p = pool();
    let (w, h) = (48u32, 40u32);
    for n in [2usize, 4, 8] {
        for i in 1..=n.trailing_zeros() {
            for filter in [Filter::Tent, Filter::None] {
                let layout = Layout::new(n, i).unwrap();
                let prep = driver::prepare::prepare_temp(&vol, layout, filter, EDGE).unwrap();
                for (az, el, persp) in [(30.0, 20.0, false), (120.0, -40.0, true)] {
                    let f = frame("hipip", w, h, az, el, persp, 0.99);
                    let got = frame::render_local(prep.dir.path(), &prep.manifest, &f, &p).unwrap();
                    // The oracle: for each pixel, the reference renders of
                    // the owning ranks, composited front to back.
                    let plan = FramePlan::new(&prep.manifest, f.camera).unwrap();
                    let files: Vec<_> = (0..n)
                        .map(|r| frame::open_rank(prep.dir.path(), &prep.manifest, r).unwrap())
                        .collect();
                    let lins: Vec<_> = files.iter().map(|fl| fl.storage().to_linear()).collect();
                    let scenes: Vec<Scene> = files
                        .iter()
                        .zip(&lins)
                        .map(|(fl, lin)| {
                            Scene::new(
                                lin.view(),
                                fl.header.domain(),
                                plan.camera,
                                vol.spacing,
                                vol.cells(),
                                &f.tf,
                                f.params,
                                fl.header.lattice_step,
                            )
                            .unwrap()
                        })
                        .collect();
                    let order = partition::kd_order(&plan.planes, layout.g(), &|pl| {
                        plan.lower_first(pl, vol.spacing)
                    });
                    let mut want = vec![0u8; (w * h * 3) as usize];
                    for y in 0..h {
                        for x in 0..w {
                            let l = (0..layout.m()).find(|&l| {
                                let pp = plan.pattern(l);
                                x % pp.sx == pp.ox && y % pp.sy == pp.oy
                            });
                            let l = l.unwrap();
                            let mut acc = [0f32; 4];
                            for &g in &order {
                                let r = layout.rank(g, l);
                                let (c, _) = render_pixel(
                                    &scenes[r],
                                    &LatticeField(scenes[r].lattice),
                                    x,
                                    y,
                                );
                                acc = comm::pixel::over(acc, c.map(|v| v as f32));
                            }
                            let o = ((y * w + x) * 3) as usize;
                            want[o..o + 3].copy_from_slice(&comm::pixel::to_rgb8(acc));
                        }
                    }
                    let (d, at) = worst8(&want, &got.rgb, w);
                    assert!(d <= ORACLE_MAX_ABS, "N={n} i={i} {filter:?} view {az},{el}: pipeline differs from oracle by {d} at {at:?}");
                    assert!(got.rgb.iter().any(|&v| v > 50), "image is empty");
                }
            }
        }
    }
}

#[test]
fn uniform_slab_split_across_8_ranks_has_no_seam() {
    // A homogeneous slab: every ray through it sees the same opacity per
    // unit length, so any pixel-to-pixel jump at a Kd plane would be a
    // compositing-order or sample-ownership error.
    let vol = Volume::new("slab", [33, 33, 33], [1.0; 3], vec![120; 33 * 33 * 33]).unwrap();
    let tf = TransferFunction::new(vec![[1.0, 0.8, 0.6, 0.05]; 256]).unwrap();
    let prep = driver::prepare::prepare_temp(&vol, Layout::new(8, 0).unwrap(), Filter::Tent, EDGE)
        .unwrap();
    let p = pool();
    let f = FrameSpec {
        camera: spec(64, 64, 0.0, 0.0, false),
        params: RenderParams {
            step: 0.5,
            shading: false,
            ert: 1.0,
            ..RenderParams::default()
        },
        tf,
        kernel: KernelOptions::default(),
        precision: frame::Precision::F32,
        compositor: Default::default(),
        opacity_correction: true,
        background: comm::pixel::Background::BLACK,
    };
    let got = frame::render_local(prep.dir.path(), &prep.manifest, &f, &p).unwrap();
    let want = single(&vol, &f);
    let (d, at) = worst8(&want, &got.rgb, 64);
    assert!(
        d <= 1,
        "seam: split render differs from whole by {d} at {at:?}"
    );
    // And inside the slab's projection all pixels are equal.
    let c = 32 * 64 * 3 + 32 * 3;
    for y in 20..44 {
        for x in 20..44 {
            let o = (y * 64 + x) * 3;
            assert!(
                got.rgb[o].abs_diff(got.rgb[c]) <= 1,
                "pixel {x},{y} differs from the centre"
            );
        }
    }
}

/// Rank counts that are not powers of two (#13): every valid i renders,
/// and at i = 0 without early termination every strategy gives the
/// single-rank image within one level (as for powers of two above).
#[test]
fn any_rank_count_renders_and_i0_equals_the_single_rank_render() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let p = pool();
    for n in [3usize, 5, 6, 7, 12, 24] {
        for i in 0..=n.trailing_zeros() {
            let layout = Layout::new(n, i).unwrap();
            let prep = driver::prepare::prepare_temp(&vol, layout, Filter::Tent, EDGE).unwrap();
            for (az, el, persp) in [(30.0, 20.0, false), (200.0, -35.0, true)] {
                let mut f = frame("hipip", 48, 40, az, el, persp, 1.0);
                let want = single(&vol, &f);
                for s in comm::strategy::Strategy::ALL {
                    f.compositor = s;
                    let got = frame::render_local(prep.dir.path(), &prep.manifest, &f, &p).unwrap();
                    assert_eq!(got.rgb.len(), want.len());
                    assert_eq!(
                        got.rounds as usize,
                        s.compositor().schedule(n >> i).rounds()
                    );
                    if i == 0 {
                        let (d, at) = worst8(&want, &got.rgb, 48);
                        assert!(
                            d <= I0_MAX_ABS_NO_ERT,
                            "N={n} {} view {az},{el}: differs by {d} at {at:?}",
                            s.name()
                        );
                    } else {
                        // Interleaved: a coarser lattice, so not equal,
                        // but the same picture.
                        let m = kernel::image::compare(48, 40, &want, &got.rgb);
                        assert!(
                            m.psnr_db > 25.0,
                            "N={n} i={i} {}: PSNR {}",
                            s.name(),
                            m.psnr_db
                        );
                    }
                }
            }
        }
        // An i with 2^i not dividing N is one clear error.
        let i = n.trailing_zeros() + 1;
        let e = Layout::new(n, i).unwrap_err().to_string();
        assert!(
            e.contains(&format!("needs 2^{i} to divide the rank count {n}")),
            "{e}"
        );
    }
}

/// A cost-balanced split (#14) moves the planes but keeps them on the
/// global voxel grid: at i = 0 without early termination the image still
/// equals the single-rank image within one level, for any N, and the
/// planes really moved (the skull's empty corners cost little).
#[test]
fn cost_balanced_split_keeps_i0_equal_to_the_single_rank_render() {
    use driver::prepare::{balance, BalanceMode};
    let vols = [
        ("hipip", kernel::datasets::load("hipip", None).unwrap()),
        ("skull", kernel::datasets::skull(96).unwrap()),
    ];
    let p = pool();
    for (name, vol) in &vols {
        let f0 = frame(name, 64, 56, 30.0, 20.0, false, 1.0);
        let mut moved = false;
        for n in [2usize, 3, 8, 12] {
            let layout = Layout::new(n, 0).unwrap();
            let view = balance::FrameView {
                camera: f0.camera,
                step: f0.params.step,
                ert: 0.99,
                skip: balance::skip_edge(&f0.kernel),
                cells: f0.kernel.cell_mask(),
            };
            let split =
                balance::split(vol, layout, BalanceMode::Cost, &f0.tf, &view, None).unwrap();
            let voxels =
                balance::split(vol, layout, BalanceMode::Voxels, &f0.tf, &view, None).unwrap();
            moved |= split.planes != voxels.planes;
            let prep = driver::prepare::prepare_temp_split(vol, layout, Filter::Tent, EDGE, &split)
                .unwrap();
            assert_eq!(prep.manifest.balance, "cost");
            for (az, el, persp) in [(30.0, 20.0, false), (200.0, -35.0, true)] {
                let f = frame(name, 64, 56, az, el, persp, 1.0);
                let want = single(vol, &f);
                let got = frame::render_local(prep.dir.path(), &prep.manifest, &f, &p).unwrap();
                let (d, at) = worst8(&want, &got.rgb, 64);
                assert!(
                    d <= I0_MAX_ABS_NO_ERT,
                    "{name} N={n} cost split, view {az},{el}: differs by {d} at {at:?}"
                );
            }
        }
        assert!(moved, "{name}: the cost split never moved a plane");
    }
}
