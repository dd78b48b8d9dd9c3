//! The SIMD path against the fast scalar path and the reference
//! (CONTRIBUTING.md 2, "three levels of truth"), empty-space skipping on vs
//! off, and the bricked storage it reads.
mod common;
use common::*;
use kernel::bricks::{BricksBuf, EDGES};
use kernel::domain::Domain;
use kernel::interleave;
use kernel::reference::{RenderParams, Scene};
use kernel::simd::{Isa, Packet};
use kernel::transfer::TransferFunction;
use kernel::volume::{LatticeBuf, Volume};

/// SIMD vs scalar: the same sample positions and cell fractions (same
/// operations), but interpolation, lookup, gradient and compositing use
/// fused multiply-adds and the gradient is the trilinear interpolation of
/// corner differences instead of a difference of two trilinear values.
/// Each sample's colour moves by ~1e-6; near a transfer-function edge or
/// the ERT threshold one lane may take one sample more than the scalar
/// path. One 8-bit level of the output.
const SIMD_VS_SCALAR_MAX_ABS: f32 = 1.0 / 255.0;
/// SIMD vs the f64 reference: the same budget (each fast path is within
/// one level of the reference; the sum is not needed in practice because
/// both round towards the same f64 value). With `Normals::Cell` a sample
/// on a cell face within rounding can take another cell's gradient in
/// f64 than in f32 (SIMD and scalar agree: same positions, same cells);
/// measured within the budget on these scenes, not bounded by it
/// (`tests/equivalence.rs`, `FAST_VS_REFERENCE_MAX_ABS`).
const SIMD_VS_REFERENCE_MAX_ABS: f32 = 1.0 / 255.0;
/// One instruction set against another (#16): the same operations but
/// fused or separate multiply-adds, ~1e-7 per sample; near a
/// transfer-function edge or the ERT threshold a lane may take one sample
/// more. One 8-bit level, as SIMD vs scalar.
const ISA_MAX_ABS: f32 = 1.0 / 255.0;

/// With early termination on, accumulated opacity can land within
/// rounding of the threshold: one path stops, the other takes one more
/// sample, which adds at most (1 − acc)·c ≤ 1 − ert per channel (seen:
/// 0.009 at ert 0.99 on hipip's stride-2 lattice). Added to the budgets
/// above when ert < 1; with ert = 1 the budgets hold alone.
fn ert_straddle(ert: f64) -> f32 {
    (1.0 - ert) as f32
}

fn assert_close(what: &str, a: &[kernel::Rgba], b: &[kernel::Rgba], w: u32, tol: f32) {
    let (d, i, c) = worst(a, b);
    assert!(
        d <= tol,
        "{what}: differs by {d} (> {tol}) at pixel ({}, {}) channel {c}",
        i as u32 % w,
        i as u32 / w
    );
}

fn bits(v: &[kernel::Rgba]) -> Vec<[u32; 4]> {
    v.iter().map(|p| p.map(f32::to_bits)).collect()
}

/// Every check on one scene: SIMD vs scalar vs reference, skip on vs off
/// (identical), portable vs best gathers (identical), all brick edges
/// (identical).
fn check_scene(what: &str, sc: &Scene) {
    let w = sc.camera.spec.width;
    let simd = render_simd(sc);
    assert_close(
        &format!("{what} simd vs scalar"),
        &simd,
        &render_fast(sc),
        w,
        SIMD_VS_SCALAR_MAX_ABS + ert_straddle(sc.params.ert),
    );
    assert_close(
        &format!("{what} simd vs reference"),
        &simd,
        &render_ref(sc),
        w,
        SIMD_VS_REFERENCE_MAX_ABS + ert_straddle(sc.params.ert),
    );
    let ref_bits = bits(&simd);
    // Within one instruction set, skipping and every layout change no
    // bit; the portable path is its own reference.
    let portable_bits = bits(&render_simd_with(sc, true, Isa::Portable, 0));
    for (skip, isa, edge) in [
        (false, Isa::Best, 0),
        (false, Isa::Portable, 0),
        (true, Isa::Best, 32),
        (false, Isa::Best, 32),
        (true, Isa::Portable, 32),
        (false, Isa::Portable, 16),
        (true, Isa::Best, 16),
        (true, Isa::Best, 64),
    ] {
        let want = if isa == Isa::Portable {
            &portable_bits
        } else {
            &ref_bits
        };
        assert!(
            bits(&render_simd_with(sc, skip, isa, edge)) == *want,
            "{what}: skip={skip} isa={isa:?} edge={edge} changed a pixel"
        );
    }
    // 16 rays per packet (a pair of registers, #16) compute each lane as
    // 8 do: the same bits on every instruction set and layout, including
    // packets cut by the image edge (the scenes' widths are not multiples
    // of 4).
    for (isa, edge) in [
        (Isa::Portable, 0),
        (Isa::Best, 0),
        (Isa::Best, 32),
        (Isa::Avx2Gathers, 0),
        (Isa::Avx2Loads, 16),
    ] {
        if kernel::simd::resolve(isa).is_err() {
            continue;
        }
        let want = bits(&render_simd_with(sc, true, isa, edge));
        assert!(
            bits(&render_simd_packet(sc, true, isa, edge, Packet::Rays16)) == want,
            "{what}: 16-ray packets isa={isa:?} edge={edge} changed a pixel"
        );
    }
    // Across instruction sets (#16): the AVX2 path (run-time dispatch)
    // fuses mul_add where a baseline build's `wide` does not.
    let portable: Vec<kernel::Rgba> = render_simd_with(sc, true, Isa::Portable, 0);
    assert_close(
        &format!(
            "{what} best ({}) vs portable",
            kernel::simd::chosen(Isa::Best)
        ),
        &simd,
        &portable,
        w,
        ISA_MAX_ABS + ert_straddle(sc.params.ert),
    );
    if kernel::simd::resolve(Isa::Avx2Loads).is_ok() {
        // Hardware gathers and scalar loads fetch the same bytes.
        let hw = bits(&render_simd_with(sc, true, Isa::Avx2Gathers, 0));
        assert!(
            hw == bits(&render_simd_with(sc, true, Isa::Avx2Loads, 0)),
            "{what}: avx2 gathers vs loads changed a pixel"
        );
        // Where the build's `wide` fuses mul_add too (x86-64-v3 builds),
        // the run-time AVX2 path computes exactly what `wide` does.
        if cfg!(all(target_feature = "avx2", target_feature = "fma")) {
            assert!(
                hw == portable_bits,
                "{what}: avx2 vs v3 portable changed a pixel"
            );
        }
        // AVX-512 (16 lanes in one register, or the AVX2 lanes compiled
        // for it) computes what AVX2 does, lane for lane, on both packet
        // widths, with either gathers and on bricks.
        if kernel::simd::resolve(Isa::Avx512Loads).is_ok() {
            for (isa, edge) in [
                (Isa::Avx512Gathers, 0),
                (Isa::Avx512Loads, 0),
                (Isa::Avx512Gathers, 16),
                (Isa::Avx512Loads, 32),
            ] {
                for packet in Packet::ALL {
                    for skip in [true, false] {
                        assert!(
                            bits(&render_simd_packet(sc, skip, isa, edge, packet)) == hw,
                            "{what}: {isa:?} {packet:?} edge={edge} skip={skip} vs avx2 changed a pixel"
                        );
                    }
                }
            }
        }
    }
}

fn sweep(name: &str, vol: &Volume, tf: &TransferFunction) {
    let lat = vol.whole_lattice();
    for persp in [false, true] {
        for (shading, normals) in SHADINGS {
            for (az, el, ert) in [
                (30.0, 20.0, 1.0),
                (0.0, 0.0, 0.99),
                (90.0, 89.95, 1.0),
                (200.0, -35.0, 0.99),
            ] {
                let p = RenderParams {
                    step: 0.5,
                    shading,
                    normals,
                    ert,
                };
                // 45×37: not a multiple of the 4×2 packet or 16×16 tile.
                let sc = scene(vol, &lat, tf, spec(45, 37, az, el, persp), p);
                check_scene(
                    &format!("{name} persp={persp} shading={shading} normals={normals:?} view {az},{el} ert {ert}"),
                    &sc,
                );
            }
        }
    }
}

#[test]
fn simd_matches_scalar_and_reference_on_builtins() {
    // 70³: bricks of 32 leave a partial last brick on every axis.
    for (name, vol, tf) in builtins(70) {
        sweep(&name, &vol, &tf);
    }
}

#[test]
fn simd_matches_on_odd_random_volumes() {
    for (name, vol, tf) in odd_random_volumes() {
        sweep(&name, &vol, &tf);
    }
}

/// A control-point transfer function over 8-bit levels whose features
/// fall between levels (a 16-bit table places them; an 8-bit one cannot).
fn fine_tf() -> TransferFunction {
    TransferFunction::from_units(
        &[
            (0.0, [0.0; 4]),
            (60.3, [0.0, 0.0, 0.0, 0.0]),
            (60.9, [1.0, 0.5, 0.2, 0.6]),
            (120.0, [0.2, 0.8, 0.4, 0.05]),
            (200.5, [0.9, 0.9, 1.0, 0.0]),
            (201.0, [0.9, 0.9, 1.0, 0.9]),
        ],
        None,
    )
}

/// 16-bit samples (#12) pass every check 8-bit ones do — SIMD vs scalar vs
/// reference within the same budgets, skipping, layouts, packets and
/// instruction sets bit for bit — on built-ins widened to u16, with their
/// presets (a 4081-entry table interpolated from 256) and with a table
/// evaluated from control points between 8-bit levels, and on a random
/// full-range 16-bit volume of odd dims.
#[test]
fn simd_matches_on_sixteen_bit_volumes() {
    let hipip = kernel::datasets::load("hipip", None).unwrap();
    sweep(
        "hipip u16",
        &widened(&hipip),
        &TransferFunction::preset("hipip").unwrap(),
    );
    sweep("hipip u16 fine tf", &widened(&hipip), &fine_tf());
    let head = kernel::datasets::load("head", None).unwrap();
    sweep(
        "head u16",
        &widened(&head),
        &TransferFunction::preset("ct-skin").unwrap(),
    );
    sweep("random16", &random_volume16([37, 23, 19], 11), &fine_tf());
}

/// The budget between an 8-bit volume and the same levels stored as u16
/// (v·257), both through the SIMD path: the values sit at the same table
/// positions (u16 entry 16k is u8 entry k), but the 16-bit table is
/// classified (opacity-corrected and premultiplied) at every 16th of a
/// level and interpolated from there, where the 8-bit one interpolates
/// the classified entries of whole levels: the curvature of 1 − (1 − α)^s
/// and of α·colour between two levels. Measured worst at 45×37: 0.28
/// levels (ml, perspective); one level of the output.
const U16_OF_U8_MAX_ABS: f32 = 1.0 / 255.0;

/// The same 8-bit data stored as u16 render the same image within
/// [`U16_OF_U8_MAX_ABS`]: the 16-bit path adds no error of its own.
#[test]
fn sixteen_bit_samples_of_8_bit_data_render_like_8_bit() {
    for (name, vol, tf) in builtins(40) {
        let wide = widened(&vol);
        let (l8, l16) = (vol.whole_lattice(), wide.whole_lattice());
        assert_eq!(l16.desc.voxel, kernel::volume::Voxel::U16);
        for (persp, shading) in [(false, true), (true, false)] {
            let p = RenderParams {
                shading,
                ert: 1.0,
                ..RenderParams::default()
            };
            let s8 = scene(&vol, &l8, &tf, spec(45, 37, 30.0, 20.0, persp), p);
            let s16 = scene(&wide, &l16, &tf, spec(45, 37, 30.0, 20.0, persp), p);
            let (a, b) = (render_simd(&s16), render_simd(&s8));
            eprintln!(
                "{name} persp={persp} shading={shading}: u16 vs u8 {:.2} levels",
                worst(&a, &b).0 * 255.0
            );
            assert_close(
                &format!("{name} u16 vs u8 persp={persp} shading={shading}"),
                &a,
                &b,
                45,
                U16_OF_U8_MAX_ABS,
            );
        }
    }
}

/// 16 bits keep what 8 lose: a smooth 16-bit field under a transfer
/// function narrower than one 8-bit level renders far closer to the f64
/// reference of the 16-bit data than the same field quantized to 8 bits
/// (the PSNR gain the closing note of #12 measures on the CT head).
#[test]
fn sixteen_bits_resolve_a_transfer_function_narrower_than_an_8_bit_level() {
    let d = [40usize, 40, 40];
    let mut w = Vec::with_capacity(d[0] * d[1] * d[2]);
    for z in 0..d[2] {
        for y in 0..d[1] {
            for x in 0..d[0] {
                let r = ((x as f64 - 19.5).powi(2)
                    + (y as f64 - 19.5).powi(2)
                    + (z as f64 - 19.5).powi(2))
                .sqrt();
                w.push((65535.0 * (1.0 - r / 40.0)).clamp(0.0, 65535.0).round() as u16);
            }
        }
    }
    let v16 = Volume::new_u16("ball", d, [1.0; 3], &w).unwrap();
    let v8 = Volume::new(
        "ball8",
        d,
        [1.0; 3],
        w.iter()
            .map(|&v| (v as f64 / 257.0).round() as u8)
            .collect(),
    )
    .unwrap();
    // A shell 0.4 of an 8-bit level wide, at level 180.3.
    let tf = TransferFunction::from_units(
        &[
            (180.1, [0.0; 4]),
            (180.3, [1.0, 0.9, 0.8, 0.8]),
            (180.5, [0.0; 4]),
        ],
        None,
    );
    let p = RenderParams {
        ert: 1.0,
        ..RenderParams::default()
    };
    let (l8, l16) = (v8.whole_lattice(), v16.whole_lattice());
    let s16 = scene(&v16, &l16, &tf, spec(64, 64, 30.0, 20.0, false), p);
    let s8 = scene(&v8, &l8, &tf, spec(64, 64, 30.0, 20.0, false), p);
    let truth = render_ref(&s16);
    let psnr = |img: &[kernel::Rgba]| {
        let mse: f64 = img
            .iter()
            .zip(&truth)
            .map(|(a, b)| (0..3).map(|c| ((a[c] - b[c]) as f64).powi(2)).sum::<f64>())
            .sum::<f64>()
            / (3 * img.len()) as f64;
        10.0 * (1.0 / mse.max(1e-30)).log10()
    };
    let (p16, p8) = (psnr(&render_simd(&s16)), psnr(&render_simd(&s8)));
    eprintln!("narrow shell: PSNR u16 {p16:.1} dB, u8 {p8:.1} dB");
    assert!(truth.iter().any(|px| px[3] > 0.1), "the shell shows");
    assert!(
        p16 > 60.0 && p16 > p8 + 20.0,
        "PSNR u16 {p16:.1} dB, u8 {p8:.1} dB"
    );
}

/// The interleaved lattices of the pipeline (stride 2 and 4 along some
/// axes, samples at their original positions, a Kd piece's domain), in
/// 8 and 16 bits.
#[test]
fn simd_matches_on_interleaved_lattices() {
    let hipip = kernel::datasets::load("hipip", None).unwrap();
    for vol in [hipip.clone(), widened(&hipip)] {
        interleaved_lattices(&vol);
    }
}

fn interleaved_lattices(vol: &Volume) {
    let vol = vol.clone();
    let tf = TransferFunction::preset("hipip").unwrap();
    let cells = vol.cells();
    let order = interleave::axis_order([0; 3], cells);
    for i in 1..=3u32 {
        let (_, max_stride) = interleave::member_lattice(0, i, order);
        let f = interleave::prefilter(&vol, interleave::Filter::Tent, max_stride);
        for local in [0usize, (1 << i) - 1] {
            let (offset, stride) = interleave::member_lattice(local, i, order);
            // The lower half along x, as a Kd split would give one group,
            // from cells that are not multiples of a block of the member
            // grid (the blocks' phase, #14).
            let (lo, hi) = ([0, 3, 5], [cells[0] / 2, cells[1], cells[2]]);
            let lat: LatticeBuf = interleave::extract(&f, offset, stride, lo, hi);
            // The cell estimator's one-sample difference is scaled by the
            // stride (`gscale`): a member lattice is where it matters.
            use kernel::shade::Normals::{Cell, Central};
            for (persp, ert, normals) in [
                (false, 1.0, Central),
                (true, 1.0, Central),
                (false, 0.99, Central),
                (true, 0.99, Central),
                (false, 1.0, Cell),
                (true, 0.99, Cell),
            ] {
                let sc = Scene::new(
                    lat.view(),
                    Domain::new(lo, hi, cells),
                    camera(&vol, spec(41, 33, 30.0, 20.0, persp)),
                    vol.spacing,
                    cells,
                    &tf,
                    RenderParams {
                        ert,
                        normals,
                        ..RenderParams::default()
                    },
                    interleave::lattice_step(stride),
                )
                .unwrap();
                check_scene(
                    &format!(
                        "{} i={i} member {local} stride {stride:?} persp={persp} ert={ert} normals={normals:?}",
                        vol.name
                    ),
                    &sc,
                );
            }
        }
    }
}

#[test]
fn skipping_skips_and_counts_the_same_samples() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("hipip").unwrap();
    let sc = scene(
        &vol,
        &lat,
        &tf,
        spec(96, 96, 30.0, 20.0, false),
        RenderParams::default(),
    );
    let b = BricksBuf::from_lattice(&lat.view(), 16).unwrap();
    let px = kernel::reference::PixelSet::full(96, 96);
    let mut o = vec![[0.0; 4]; px.len()];
    let src = kernel::simd::Source::Bricks(b.view());
    let on = kernel::simd::render(&sc, &src, true, Isa::Best, Packet::Rays8, &px, &mut o).unwrap();
    let off =
        kernel::simd::render(&sc, &src, false, Isa::Best, Packet::Rays8, &px, &mut o).unwrap();
    // Blocks that start at the lattice, as bricks do (the kernel's own
    // sit on the global grid, `BrickGeom::phase`).
    let blocks = kernel::bricks::Blocks::with_phase(lat.view(), 16, [0; 3]).unwrap();
    let lin = kernel::simd::render(
        &sc,
        &kernel::simd::Source::Linear(&blocks),
        true,
        Isa::Best,
        Packet::Rays8,
        &px,
        &mut o,
    )
    .unwrap();
    assert_eq!(
        lin, on,
        "linear blocks of 16 skip exactly what bricks of 16 skip"
    );
    assert_eq!(
        on.samples, off.samples,
        "skipping changed the samples walked"
    );
    assert_eq!(off.evaluated, off.samples);
    // Block skipping alone (what the cell mask passed over was in kept
    // blocks).
    assert!(
        on.evaluated + on.cell_skipped < off.evaluated * 9 / 10,
        "hipip's transparent background should be skipped: {on:?}"
    );
    // The scalar path walks the same samples.
    let scalar = kernel::march::render(&sc, &px, &mut o);
    assert_eq!(scalar.samples, on.samples);
    assert_eq!(scalar.rays, on.rays);
    // Skipping leaves every sample with opacity: both count the same
    // shaded samples, and the scalar path within the lanes that take one
    // sample more or less near the ERT threshold or a table edge.
    assert_eq!(
        on.shaded, off.shaded,
        "skipping dropped samples with opacity"
    );
    assert!(0 < on.shaded && on.shaded < on.evaluated, "{on:?}");
    assert!(
        scalar.shaded.abs_diff(on.shaded) * 1000 <= on.shaded,
        "scalar {scalar:?} vs simd {on:?}"
    );
    // 16-bit samples skip the same background (the same levels, v·257):
    // the table positions of a block's range are those of the 8-bit one.
    let vol16 = widened(&vol);
    let lat16 = vol16.whole_lattice();
    let sc16 = scene(
        &vol16,
        &lat16,
        &tf,
        spec(96, 96, 30.0, 20.0, false),
        RenderParams::default(),
    );
    let b16 = BricksBuf::from_lattice(&lat16.view(), 16).unwrap();
    let src16 = kernel::simd::Source::Bricks(b16.view());
    let on16 =
        kernel::simd::render(&sc16, &src16, true, Isa::Best, Packet::Rays8, &px, &mut o).unwrap();
    let off16 =
        kernel::simd::render(&sc16, &src16, false, Isa::Best, Packet::Rays8, &px, &mut o).unwrap();
    assert_eq!(on16.samples, off16.samples);
    assert!(
        on16.evaluated < off16.evaluated * 9 / 10,
        "u16 hipip's background should be skipped: {on16:?}"
    );
    // (16-bit data has no cell mask: its evaluated samples are the u8
    // render's evaluated and cell-skipped ones.)
    assert_eq!(on16.cell_skipped, 0);
    let kept8 = on.evaluated + on.cell_skipped;
    assert!(
        on16.evaluated.abs_diff(kept8) * 100 < kept8,
        "u16 skips what u8 skips, within 1 %: {on16:?} vs {on:?}"
    );
}

#[test]
fn all_transparent_is_black_and_all_skipped() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("transparent").unwrap();
    let sc = scene(
        &vol,
        &lat,
        &tf,
        spec(32, 32, 30.0, 20.0, true),
        RenderParams::default(),
    );
    let img = render_simd(&sc);
    assert!(img.iter().all(|p| *p == [0.0; 4]));
    let b = BricksBuf::from_lattice(&lat.view(), 32).unwrap();
    assert!(b
        .view()
        .offsets(&vec![0.0; 257], true)
        .iter()
        .all(|&o| o == kernel::bricks::SKIPPED));
}

#[test]
fn bricks_round_trip_every_sample() {
    for (seed, dims, w16) in [
        (5u64, [37usize, 23, 41], false),
        (6, [5, 70, 9], false),
        (7, [37, 23, 41], true),
    ] {
        let vol = if w16 {
            random_volume16(dims, seed)
        } else {
            random_volume(dims, seed)
        };
        let lat = vol.whole_lattice();
        for edge in EDGES {
            let b = BricksBuf::from_lattice(&lat.view(), edge).unwrap();
            let v = b.view();
            let d = lat.desc.dims;
            for z in 0..d[2] {
                for y in 0..d[1] {
                    for x in 0..d[0] {
                        assert_eq!(v.at([x, y, z]), lat.view().at(x, y, z), "{dims:?} e={edge}");
                    }
                }
            }
            assert_eq!(v.to_linear().data, lat.data);
            // Every brick's range is that of the samples its cells
            // interpolate: its cells' corners, local 1 ..= E + 1 per axis
            // (the apron's others only feed gradients).
            let bl = b.geom.brick_len();
            let side = b.geom.side();
            let voxel = lat.desc.voxel;
            for (i, mm) in b.minmax.iter().enumerate() {
                let mut s = Vec::new();
                for k in 1..=edge + 1 {
                    for j in 1..=edge + 1 {
                        for x in 1..=edge + 1 {
                            s.push(voxel.read(&b.data, i * bl + x + side * (j + side * k)));
                        }
                    }
                }
                let (lo, hi) = (*s.iter().min().unwrap(), *s.iter().max().unwrap());
                assert_eq!(*mm, [lo as u16, hi as u16]);
            }
        }
    }
    assert!(
        BricksBuf::from_lattice(&random_volume([9, 9, 9], 1).whole_lattice().view(), 24).is_err()
    );
}

#[test]
fn bricked_rank_file_round_trips_and_rejects_damage() {
    rank_file_round_trip(&random_volume([37, 23, 41], 9));
    rank_file_round_trip(&random_volume16([37, 23, 41], 9));
}

/// What a render walked and kept (evaluated, or passed over by the cell
/// mask), its rays and its samples with opacity: the counts that do not
/// depend on which steps asked the mask.
fn kept(c: kernel::simd::Counts) -> (u64, u64, u64, u64) {
    (c.samples, c.evaluated + c.cell_skipped, c.rays, c.shaded)
}

/// The transparent-cell mask (`kernel::cells`, `Skip::Cells`) changes no
/// pixel and keeps every sample with opacity, on every built-in volume,
/// both layouts, orthographic and perspective, 8 and 16 rays, whole,
/// interleaved (a stride-2 member lattice) and a Kd piece whose blocks
/// have a phase, and it does pass over
/// samples: on hipip's whole lattice at least a third of what block
/// skipping keeps (45 % here).
/// Mutation-checked: a mask that tests only the cells' minimum (not their
/// maximum) fails here on the first scene.
#[test]
fn the_cell_mask_changes_no_pixel_and_skips_only_transparent_samples() {
    use kernel::simd::Skip;
    let mut passed = std::collections::BTreeMap::new();
    for (name, vol, tf) in builtins(70) {
        let cells = vol.cells();
        let order = interleave::axis_order([0; 3], cells);
        // The whole lattice; member 1 of i = 1 (stride 2 along one axis),
        // prefiltered as the pipeline does; and a Kd piece whose blocks
        // have a phase on y and z (`BrickGeom::phase`, the mask's `Need`).
        let whole = ([0i64; 3], cells);
        let piece = ([0, 3, 5], [cells[0] / 2, cells[1], cells[2]]);
        let mut lattices = vec![("whole", [1; 3], vol.whole_lattice(), whole)];
        let (offset, stride) = interleave::member_lattice(1, 1, order);
        let f = interleave::prefilter(&vol, interleave::Filter::Tent, stride);
        lattices.push((
            "member",
            stride,
            interleave::extract(&f, offset, stride, [0; 3], cells),
            whole,
        ));
        lattices.push((
            "piece",
            [1; 3],
            interleave::extract(&vol, [0; 3], [1; 3], piece.0, piece.1),
            piece,
        ));
        for (which, stride, lat, (lo, hi)) in &lattices {
            let blocks =
                kernel::bricks::Blocks::new(lat.view(), kernel::paths::LINEAR_BLOCK).unwrap();
            if *which == "piece" {
                assert_ne!(blocks.geom.phase, [0; 3], "{name}: the piece has a phase");
            }
            let bricks = BricksBuf::from_lattice(&lat.view(), 16).unwrap();
            for (az, el, persp) in [(30.0, 20.0, false), (200.0, -35.0, true)] {
                let sc = Scene::new(
                    lat.view(),
                    Domain::new(*lo, *hi, cells),
                    camera(&vol, spec(53, 41, az, el, persp)),
                    vol.spacing,
                    cells,
                    &tf,
                    RenderParams::default(),
                    interleave::lattice_step(*stride),
                )
                .unwrap();
                let px = kernel::reference::PixelSet::full(53, 41);
                for (what, src) in [
                    ("linear", kernel::simd::Source::Linear(&blocks)),
                    ("bricks 16", kernel::simd::Source::Bricks(bricks.view())),
                ] {
                    for packet in Packet::ALL {
                        let run = |skip: Skip| {
                            // A buffer that held another frame.
                            let mut out = vec![[0.7; 4]; px.len()];
                            let n = kernel::simd::render(
                                &sc,
                                &src,
                                skip,
                                Isa::Best,
                                packet,
                                &px,
                                &mut out,
                            )
                            .unwrap();
                            (out, n)
                        };
                        let (a, ca) = run(Skip::Blocks);
                        let (b, cb) = run(Skip::Cells);
                        let at =
                            format!("{name} {which} {what} {az},{el} persp={persp} {packet:?}");
                        assert!(bits(&a) == bits(&b), "{at}: the mask changed a pixel");
                        assert_eq!(ca.cell_skipped, 0, "{at}");
                        assert_eq!(kept(ca), kept(cb), "{at}: {ca:?} vs {cb:?}");
                        assert_eq!(ca.evaluated, cb.evaluated + cb.cell_skipped, "{at}");
                        let e = passed.entry((name.clone(), *which)).or_insert((0, 0));
                        *e = (e.0 + cb.cell_skipped, e.1 + ca.evaluated);
                    }
                }
            }
        }
    }
    let (p, k) = passed[&("hipip".to_string(), "whole")];
    assert!(
        3 * p >= k,
        "hipip: the mask passed over {p} of {k} kept samples"
    );
    // Every volume and lattice, the piece's phased blocks among them.
    assert_eq!(passed.len(), 3 * builtins(70).len());
    assert!(passed.values().all(|&(p, _)| p > 0), "{passed:?}");
}

/// A whole `sc` image from `src` on this CPU's best path, 8-ray packets,
/// skipping on: the pixels and the samples counted.
fn render_src(sc: &Scene, src: &kernel::simd::Source) -> (Vec<kernel::Rgba>, kernel::simd::Counts) {
    let (w, h) = (sc.camera.spec.width, sc.camera.spec.height);
    render_px(sc, src, &kernel::reference::PixelSet::full(w, h))
}

/// [`render_src`] of the pixel set `px`.
fn render_px(
    sc: &Scene,
    src: &kernel::simd::Source,
    px: &kernel::reference::PixelSet,
) -> (Vec<kernel::Rgba>, kernel::simd::Counts) {
    let mut out = vec![[0.0; 4]; px.len()];
    let n = kernel::simd::render(sc, src, true, Isa::Best, Packet::Rays8, px, &mut out).unwrap();
    (out, n)
}

/// Writes the whole volume's lattice as one rank file of brick edge
/// `edge` (0: linear).
fn write_whole(vol: &Volume, lat: &LatticeBuf, p: &std::path::Path, edge: usize) {
    let meta = kernel::rankfile::RankMeta {
        desc: lat.desc,
        volume_dims: vol.dims,
        spacing: vol.spacing,
        domain: Domain::WHOLE,
        lattice_step: 1.0,
        rank: 0,
    };
    kernel::rankfile::write(p, &meta, &lat.data, edge).unwrap();
}

fn rank_file_round_trip(vol: &Volume) {
    use kernel::rankfile::{RankFile, RankHeader, Storage, HEADER_LEN};
    let lat = vol.whole_lattice();
    let d = tempfile::tempdir().unwrap();
    let write = |name: &str, edge: usize| {
        let p = d.path().join(name);
        write_whole(vol, &lat, &p, edge);
        p
    };
    for edge in [0, 16, 32, 64] {
        let p = write(&format!("r{edge}.ivrb"), edge);
        let f = RankFile::open(&p).unwrap();
        match (edge, f.storage()) {
            (0, Storage::Linear(l)) => assert_eq!(l.data, &lat.data[..]),
            (e, Storage::Bricked(b)) if e > 0 => {
                assert_eq!(b.geom.edge, e);
                assert_eq!(b.to_linear().data, lat.data);
                assert_eq!(b.minmax.len(), b.geom.count());
            }
            (e, _) => panic!("edge {e}: wrong layout read back"),
        }
        assert_eq!(
            f.header.desc(),
            lat.desc,
            "edge {edge}: the sample width is kept"
        );
        assert_eq!(f.header.voxel_bytes as usize, vol.voxel.bytes());
    }
    let good = std::fs::read(write("g.ivrb", 32)).unwrap();
    let fail = |name: &str, bytes: &[u8], needle: &str| {
        let p = d.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let e = RankFile::open(&p).err().expect(name).to_string();
        assert!(e.contains(needle), "{name}: '{e}' does not say '{needle}'");
    };
    fail("trunc.ivrb", &good[..good.len() - 1], "truncated");
    fail("short.ivrb", &good[..100], "too short");
    let mut b = good.clone();
    b[20] ^= 1;
    fail("hdr.ivrb", &b, "header checksum");
    let mut b = good.clone();
    let n = b.len();
    b[n - 7] ^= 0x40;
    fail("data.ivrb", &b, "data checksum");
    // A brick edge the format does not know, with a valid checksum.
    let mut h: RankHeader = bytemuck::pod_read_unaligned(&good[..HEADER_LEN]);
    h.brick = 24;
    h.header_checksum = kernel::rankfile::fnv1a(&bytemuck::bytes_of(&h)[..HEADER_LEN - 8]);
    let mut b = good.clone();
    b[..HEADER_LEN].copy_from_slice(bytemuck::bytes_of(&h));
    fail("edge.ivrb", &b, "brick edge 24");
    let mut b = good.clone();
    b[..8].copy_from_slice(b"NOTIVRBR");
    fail("magic.ivrb", &b, "bad magic");
    // A width the format does not know, or the other width (the lengths
    // then disagree), with valid checksums.
    for (bytes, needle) in [
        (3u16, "voxel_bytes 3"),
        (3 - vol.voxel.bytes() as u16, "data bytes"),
    ] {
        let mut h: RankHeader = bytemuck::pod_read_unaligned(&good[..HEADER_LEN]);
        h.voxel_bytes = bytes;
        h.header_checksum = kernel::rankfile::fnv1a(&bytemuck::bytes_of(&h)[..HEADER_LEN - 8]);
        let mut b = good.clone();
        b[..HEADER_LEN].copy_from_slice(bytemuck::bytes_of(&h));
        fail("width.ivrb", &b, needle);
    }
}

/// A rank file as ivr wrote them before #16 (format version 2): each
/// brick's min/max over the whole stored brick, apron included, where
/// version 3 keeps the range of the samples its cells interpolate
/// (`BrickGeom::cells_range`). Wider, so it skips less, never wrongly: it
/// still opens, with the same samples and the same image. Each version's
/// ranges are checked as that version defines them.
#[test]
fn rank_files_with_whole_brick_ranges_still_open() {
    use kernel::rankfile::{self, RankFile, RankHeader, Storage, HEADER_LEN};
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let lat = vol.whole_lattice();
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("new.ivrb");
    write_whole(&vol, &lat, &p, 16);
    let good = std::fs::read(&p).unwrap();
    let h: RankHeader = bytemuck::pod_read_unaligned(&good[..HEADER_LEN]);
    let g = kernel::bricks::BrickGeom::new(h.desc(), 16).unwrap();
    let mut b = good.clone();
    let (mm, data) = b[HEADER_LEN..].split_at_mut(rankfile::minmax_len(g.count()));
    let mut wider = 0;
    for (i, brick) in data.chunks_exact(g.brick_bytes()).enumerate() {
        let (lo, hi) = vol.voxel.range((u32::MAX, 0), brick);
        let old = [(lo as u16).to_le_bytes(), (hi as u16).to_le_bytes()].concat();
        wider += usize::from(mm[4 * i..4 * i + 4] != old[..]);
        mm[4 * i..4 * i + 4].copy_from_slice(&old);
    }
    assert!(wider > 0, "the whole bricks' ranges must differ somewhere");
    assert_eq!(h.version, rankfile::VERSION);
    let relabel = |b: &mut Vec<u8>, version: u32, name: &str| {
        let mut h = h;
        h.version = version;
        h.data_checksum = rankfile::fnv1a(&b[HEADER_LEN..]);
        h.header_checksum = rankfile::fnv1a(&bytemuck::bytes_of(&h)[..HEADER_LEN - 8]);
        b[..HEADER_LEN].copy_from_slice(bytemuck::bytes_of(&h));
        let p = d.path().join(name);
        std::fs::write(&p, &*b).unwrap();
        p
    };
    // Whole-brick ranges in a version 3 file, or cells' ranges in a
    // version 2 one: not what the version says, refused.
    for (mut bytes, version) in [(b.clone(), rankfile::VERSION), (good.clone(), 2)] {
        let q = relabel(&mut bytes, version, "mixed.ivrb");
        let e = RankFile::open(&q).err().expect("mixed ranges").to_string();
        assert!(e.contains("min/max"), "version {version}: {e}");
    }
    let po = relabel(&mut b, 2, "old.ivrb");
    let (new, old) = (
        RankFile::open(&p).unwrap(),
        RankFile::open(&po).expect("a pre-#16 rank file opens"),
    );
    let (Storage::Bricked(bn), Storage::Bricked(bo)) = (new.storage(), old.storage()) else {
        panic!("wrong layout read back");
    };
    assert_eq!(bo.to_linear().data, lat.data);
    let sc = scene(
        &vol,
        &lat,
        &TransferFunction::preset("hipip").unwrap(),
        spec(45, 37, 30.0, 20.0, false),
        RenderParams::default(),
    );
    let (a, ca) = render_src(&sc, &kernel::simd::Source::Bricks(bn));
    let (c, cc) = render_src(&sc, &kernel::simd::Source::Bricks(bo));
    assert!(bits(&a) == bits(&c), "the wider ranges changed a pixel");
    assert!(
        ca.evaluated + ca.cell_skipped < cc.evaluated + cc.cell_skipped,
        "the cells' ranges must skip more: {} vs {} kept",
        ca.evaluated,
        cc.evaluated
    );
}

/// Precomputed gradients halve and round each central difference to an
/// i8, so shading moves by a few levels where gradients are small (worst
/// seen at 45×37: hipip 1.4, ml 3.1, skull70 4.2, head 6.7 levels — head's
/// anisotropic spacing scales the z error up); values, opacity and
/// termination are those of the on-the-fly path exactly. Part of why
/// gradients are computed on the fly (ARCHITECTURE.md).
const PRECOMPUTED_GRADIENT_MAX_ABS: f32 = 8.0 / 255.0;

#[test]
fn precomputed_gradients_match_on_the_fly_but_for_quantization() {
    for (name, vol, tf) in builtins(70) {
        let lat = vol.whole_lattice();
        for persp in [false, true] {
            let sc = scene(
                &vol,
                &lat,
                &tf,
                spec(45, 37, 30.0, 20.0, persp),
                RenderParams::default(),
            );
            let px = kernel::reference::PixelSet::full(45, 37);
            let blocks = kernel::bricks::Blocks::new(lat.view(), 16).unwrap();
            let grads = kernel::bricks::Gradients::new(&lat.view(), 16).unwrap();
            assert_eq!(grads.packed.len(), lat.data.len(), "one word per sample");
            let (a, ca) = render_src(&sc, &kernel::simd::Source::Linear(&blocks));
            let (b, cb) = render_src(&sc, &kernel::simd::Source::Precomputed(&grads));
            // Precomputed gradients have no cell mask: the linear
            // source's cell-skipped samples are evaluated there.
            assert_eq!(cb.cell_skipped, 0);
            assert_eq!(
                kept(ca),
                kept(cb),
                "{name}: the same samples must be walked and kept"
            );
            // 16-ray packets on both sources: the same bits and counts.
            for (src, want, counts) in [
                (kernel::simd::Source::Linear(&blocks), &a, ca),
                (kernel::simd::Source::Precomputed(&grads), &b, cb),
            ] {
                let mut c = vec![[0.0; 4]; px.len()];
                let cc =
                    kernel::simd::render(&sc, &src, true, Isa::Best, Packet::Rays16, &px, &mut c)
                        .unwrap();
                // Which steps ask the mask depends on the packet's other
                // lanes (simd::march_packet's `in_matter`), what is kept
                // does not.
                assert_eq!(
                    kept(cc),
                    kept(counts),
                    "{name}: 16-ray packets walked other samples"
                );
                assert!(
                    bits(&c) == bits(want),
                    "{name}: 16-ray packets changed a pixel"
                );
                // AVX-512 (both packets, both gathers) as AVX2, on both
                // sources (`Best` is AVX2 where AVX-512 is present).
                if kernel::simd::resolve(Isa::Avx512Loads).is_ok() {
                    for isa in [Isa::Avx512Gathers, Isa::Avx512Loads] {
                        for packet in Packet::ALL {
                            let mut z = vec![[0.0; 4]; px.len()];
                            kernel::simd::render(&sc, &src, true, isa, packet, &px, &mut z)
                                .unwrap();
                            assert!(
                                bits(&z) == bits(want),
                                "{name}: {isa:?} {packet:?} changed a pixel"
                            );
                        }
                    }
                }
            }
            for (p, q) in a.iter().zip(&b) {
                assert_eq!(
                    p[3].to_bits(),
                    q[3].to_bits(),
                    "{name}: opacity must not change"
                );
            }
            assert_close(
                &format!("{name} persp={persp} precomputed"),
                &a,
                &b,
                45,
                PRECOMPUTED_GRADIENT_MAX_ABS,
            );
            // The cell's gradient comes from the value bytes of the packed
            // words, the same corners the rows give: the same bits.
            let cell = RenderParams {
                normals: kernel::shade::Normals::Cell,
                ..sc.params
            };
            let sc = Scene { params: cell, ..sc };
            let a = render_src(&sc, &kernel::simd::Source::Linear(&blocks)).0;
            let b = render_src(&sc, &kernel::simd::Source::Precomputed(&grads)).0;
            assert!(
                bits(&a) == bits(&b),
                "{name} persp={persp}: cell normals, precomputed vs on the fly changed a pixel"
            );
        }
    }
}

/// The SIMD path's loads are unchecked; its public inputs (a scene's
/// table, a brick set's min/max table) are checked before them, so a safe
/// call with wrong lengths is an error, never an out-of-bounds read.
#[test]
fn simd_render_refuses_inputs_its_unchecked_loads_cannot_take() {
    let vol = random_volume([20, 18, 16], 3);
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("hipip").unwrap();
    let mut sc = scene(
        &vol,
        &lat,
        &tf,
        spec(16, 16, 30.0, 20.0, false),
        RenderParams::default(),
    );
    let px = kernel::reference::PixelSet::full(16, 16);
    // The error a render of `src` under `sc` must end in.
    let refused = |sc: &kernel::reference::Scene, src: kernel::simd::Source| {
        let mut out = vec![[0.0; 4]; px.len()];
        kernel::simd::render(sc, &src, true, Isa::Best, Packet::Rays8, &px, &mut out)
            .unwrap_err()
            .to_string()
    };
    let b = BricksBuf::from_lattice(&sc.lattice, 16).unwrap();
    // A brick view whose min/max table is one brick short.
    let mut v = b.view();
    v.minmax = &v.minmax[..v.minmax.len() - 1];
    let e = refused(&sc, kernel::simd::Source::Bricks(v));
    assert!(e.contains("block table"), "{e}");
    // Block counts that do not come from the dims (with a table that
    // matches them): zero blocks on one axis, and a count that would wrap.
    for nb in [[2, 0, 1], [usize::MAX, 2, 1]] {
        let mut v = b.view();
        v.geom.nb = nb;
        v.minmax = &[];
        let e = refused(&sc, kernel::simd::Source::Bricks(v));
        assert!(e.contains("does not cover"), "{nb:?}: {e}");
    }
    // A lattice with an axis of fewer than 4 samples (a row offset then
    // exceeds a plane offset, which the index clamp relies on).
    let mut flat = sc.clone();
    flat.lattice.desc.dims[1] = 0;
    let mut bl = kernel::bricks::Blocks::new(sc.lattice, 16).unwrap();
    bl.lat.desc.dims[1] = 0;
    bl.geom.desc = flat.lattice.desc;
    bl.geom.nb = [2, 0, 1];
    bl.minmax = Default::default();
    let e = refused(&flat, kernel::simd::Source::Linear(&bl));
    assert!(e.contains("at least 4 samples"), "{e}");
    // 16-bit samples (#12) with an 8-bit table (257 entries, not 4081).
    let mut wide = sc.clone();
    wide.lattice.desc.voxel = kernel::volume::Voxel::U16;
    let mut v = b.view();
    v.geom.desc.voxel = kernel::volume::Voxel::U16;
    let e = refused(&wide, kernel::simd::Source::Bricks(v));
    assert!(e.contains("4081"), "{e}");
    // A 16-bit geometry over bricks of half the bytes it implies (public
    // fields): every load stays inside the data (the index clamp is
    // derived from the data's length in samples), so it renders.
    wide.tf32 = vec![[0.1, 0.1, 0.1, 0.1]; 4082];
    let out = render_px(&wide, &kernel::simd::Source::Bricks(v), &px).0;
    assert!(out.iter().any(|p| p[3] > 0.0));
    // A classified table that is not 256 entries long.
    sc.tf32.truncate(100);
    let e = refused(&sc, kernel::simd::Source::Bricks(b.view()));
    assert!(e.contains("256"), "{e}");
}

/// Skipping evaluates exactly the samples whose own block (or brick) is
/// kept: a jump out of the box of skipped blocks around a lane
/// (`simd::brick_jump`) never passes nor lands past a sample of a kept
/// block. Counted pixel by
/// pixel, not only compared in pixels, since a jump over transparent
/// samples of a kept block would change no pixel: for each ray, the
/// samples the kernel walked (`Counts::samples`, from its first owned
/// sample) are replayed with the fast paths' own position expression and
/// each one's block looked up in the table the kernel reads.
#[test]
fn skipping_evaluates_exactly_the_samples_of_kept_blocks() {
    use kernel::bricks::{Blocks, BricksBuf};
    use kernel::paths::LINEAR_BLOCK;
    let (w, h) = (24, 20);
    // Samples skipped per source kind, over every dataset and view.
    let mut skipped = std::collections::BTreeMap::new();
    for (name, vol, tf) in builtins(70) {
        let cells = vol.cells();
        // The whole lattice, and a Kd piece's (its own block phase on
        // every axis: linear blocks sit on the global grid, #14).
        let piece = (
            [cells[0] / 3, 3, cells[2] / 5],
            [cells[0], cells[1] * 2 / 3, cells[2]],
        );
        let lattices = [
            ("whole", vol.whole_lattice(), Domain::WHOLE),
            (
                "piece",
                interleave::extract(&vol, [0; 3], [1; 3], piece.0, piece.1),
                Domain::new(piece.0, piece.1, cells),
            ),
        ];
        for (which, lat, domain) in &lattices {
            let sc_at = |az: f64, el: f64, persp: bool, step: f64| {
                Scene::new(
                    lat.view(),
                    *domain,
                    camera(&vol, spec(w, h, az, el, persp)),
                    vol.spacing,
                    cells,
                    &tf,
                    RenderParams {
                        step,
                        ..RenderParams::default()
                    },
                    1.0,
                )
                .unwrap()
            };
            let alpha: Vec<f32> = sc_at(0.0, 0.0, false, 0.5)
                .tf32
                .iter()
                .map(|e| e[3])
                .collect();
            let blocks = Blocks::new(lat.view(), LINEAR_BLOCK).unwrap();
            if *which == "piece" {
                assert_ne!(blocks.geom.phase, [0; 3], "{name}: the piece has a phase");
            }
            let bricks: Vec<BricksBuf> = [16, 32]
                .map(|e| BricksBuf::from_lattice(&lat.view(), e).unwrap())
                .into();
            let mut sources = vec![(
                format!("linear {LINEAR_BLOCK}"),
                kernel::simd::Source::Linear(&blocks),
                blocks.geom,
                blocks.offsets(&alpha, true),
            )];
            for b in &bricks {
                sources.push((
                    format!("bricks {}", b.geom.edge),
                    kernel::simd::Source::Bricks(b.view()),
                    b.geom,
                    b.view().offsets(&alpha, true),
                ));
            }
            // Views along an axis and steps that divide a block's edge put
            // samples on block faces, where rounding decides which block a
            // sample is in (`simd::brick_jump` checks the sample before it
            // lands).
            for (az, el, persp, step) in [
                (30.0, 20.0, false, 0.5),
                (200.0, -35.0, true, 0.5),
                (90.0, 0.0, false, 0.5),
                (0.0, 0.0, false, 1.0),
                (0.0, 90.0, false, 0.25),
                (180.0, 0.0, false, 0.5),
                (270.0, 0.0, false, 2.0),
                (45.0, 0.0, false, 1.0),
            ] {
                let sc = sc_at(az, el, persp, step);
                let setup = kernel::march::SetupConsts::new(&sc);
                let d = sc.lattice.desc;
                let hi = sc.cells.map(|c| c as f32);
                for (what, src, geom, offsets) in &sources {
                    let mut kept_total = 0u64;
                    for b in 0..h {
                        for a in 0..w {
                            let px = kernel::reference::PixelSet {
                                clip: [a, b, a + 1, b + 1],
                                ..kernel::reference::PixelSet::full(w, h)
                            };
                            let n = render_px(&sc, src, &px).1;
                            let (i, j) = px.screen(a, b);
                            let Some(r) = setup.setup(&sc, i, j) else {
                                assert_eq!(
                                    n.evaluated, 0,
                                    "{name} {which} {what}: pixel {a},{b} has no ray"
                                );
                                continue;
                            };
                            let walked = n.samples as u32;
                            assert!(
                                r.k0 + walked <= r.k1,
                                "{name} {which} {what}: walked past the ray"
                            );
                            let kept = (r.k0..r.k0 + walked)
                                .filter(|&k| {
                                    let p = r.rs.pos(k);
                                    let bi = [0, 1, 2].map(|ax| {
                                        let g = p[ax].max(0.0).min(hi[ax]).floor() as i32
                                            - d.origin[ax] as i32;
                                        ((g + geom.phase[ax] as i32) >> geom.shift())
                                            .clamp(0, geom.nb[ax] as i32 - 1)
                                            as usize
                                    });
                                    offsets[geom.index(bi)] != kernel::bricks::SKIPPED
                                })
                                .count() as u64;
                            *skipped.entry((*which, what.clone())).or_insert(0u64) +=
                                walked as u64 - kept;
                            kept_total += kept;
                            assert_eq!(
                                n.evaluated + n.cell_skipped, kept,
                                "{name} {which} {what} view {az},{el} persp={persp} step {step}: pixel {a},{b} evaluated {} and cell-skipped {} of the {kept} samples of kept blocks ({walked} walked)",
                                n.evaluated, n.cell_skipped
                            );
                        }
                    }
                    // The whole image at once: lanes of other rays beside
                    // each one (their jumps and the block table's reuse
                    // between steps interleave), in both packets and on the
                    // portable path too.
                    for packet in Packet::ALL {
                        for isa in [Isa::Best, Isa::Portable] {
                            let px = kernel::reference::PixelSet::full(w, h);
                            let mut out = vec![[0.0; 4]; px.len()];
                            let n =
                                kernel::simd::render(&sc, src, true, isa, packet, &px, &mut out)
                                    .unwrap();
                            assert_eq!(
                                n.evaluated + n.cell_skipped,
                                kept_total,
                                "{name} {which} {what} view {az},{el} persp={persp} step {step}: \
                                 {packet:?} {isa:?} evaluated {} and cell-skipped {} of the kept samples",
                                n.evaluated,
                                n.cell_skipped
                            );
                        }
                    }
                }
            }
        }
    }
    assert_eq!(skipped.len(), 6);
    for (what, n) in &skipped {
        assert!(
            *n > 0,
            "{what:?}: nothing was skipped, the test shows nothing"
        );
    }
}
