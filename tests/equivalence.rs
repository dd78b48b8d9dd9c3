//! Fast scalar path against the reference renderer (CONTRIBUTING.md 2).
mod common;
use common::*;
use kernel::reference::RenderParams;
use kernel::transfer::TransferFunction;

/// f32 vs f64 arithmetic, the same operation order otherwise: trilinear
/// weights and lookups differ in the last bits, which can move a sample's
/// colour by ~1e-6 and, near a transfer-function edge or the ERT
/// threshold, let one path take one more sample than the other. One
/// 8-bit level of the output. With `Normals::Cell` a sample within
/// rounding of a cell face can fall in different cells in f32 and f64,
/// and its gradient then differs by a whole secant step, not by ~1e-6:
/// that is not bounded by this argument; the budget holds on every
/// scene of these tests (`SHADINGS`), where such a sample is one of many
/// along its ray and weighted by its own small opacity.
const FAST_VS_REFERENCE_MAX_ABS: f32 = 1.0 / 255.0;

fn check(name: &str, vol: &kernel::volume::Volume, tf: &TransferFunction) {
    let lat = vol.whole_lattice();
    for persp in [false, true] {
        for (shading, normals) in SHADINGS {
            for (az, el) in [(30.0, 20.0), (0.0, 0.0), (90.0, 89.95)] {
                let p = RenderParams {
                    step: 0.5,
                    shading,
                    normals,
                    ert: 0.99,
                };
                let sc = scene(vol, &lat, tf, spec(48, 40, az, el, persp), p);
                let r = render_ref(&sc);
                let f = render_fast(&sc);
                let (d, i, c) = worst(&r, &f);
                assert!(
                    d <= FAST_VS_REFERENCE_MAX_ABS,
                    "{name} persp={persp} shading={shading} normals={normals:?} view {az},{el}: fast path differs by {d} at pixel ({}, {}) channel {c}",
                    i % 48,
                    i / 48
                );
            }
        }
    }
}

#[test]
fn fast_matches_reference_on_builtins() {
    for (name, vol, tf) in builtins(61) {
        check(&name, &vol, &tf);
    }
}

#[test]
fn fast_matches_reference_on_odd_random_volumes() {
    for (name, vol, tf) in odd_random_volumes() {
        check(&name, &vol, &tf);
    }
}

#[test]
fn thread_count_does_not_change_a_byte() {
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let lat = vol.whole_lattice();
    let tf = TransferFunction::preset("hipip").unwrap();
    let sc = scene(
        &vol,
        &lat,
        &tf,
        spec(100, 70, 10.0, 30.0, true),
        RenderParams::default(),
    );
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| render_fast(&sc));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(|| render_fast(&sc));
    assert!(one
        .iter()
        .zip(&two)
        .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits)));
    assert!(one.iter().any(|p| p[3] > 0.5), "image is empty");
}
