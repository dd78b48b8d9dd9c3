//! The prefilter's row loops ([`crate::interleave`]: the tap sums, the
//! u8 → f32 widening, the rounding back to u8 and the strided picks),
//! compiled twice into one binary: for the build's baseline (SSE2 on
//! x86-64) and with AVX2 enabled, the second chosen at run time where the
//! CPU has it — the default build then prepares with the vector width of
//! the machine it runs on, as the ray caster does (issue #16).
//!
//! Both copies are the same plain Rust, vectorised by the compiler, so they
//! do the same IEEE operations in the same order (Rust never fuses a
//! multiply and an add into an FMA), and give the same bits:
//! `tests/share.rs` runs the group pass of `ivr prepare` and each rank's
//! streamed share (i = 0..4, every filter) with each copy against the
//! per-voxel `interleave::prefilter`, and the unit tests below each loop. One file holds both because
//! there is no hand-written instruction in either; the ray caster's
//! hand-written paths keep one file per instruction set (`simd/`).
use crate::volume::Voxel;
use std::sync::atomic::{AtomicBool, Ordering};

static BASELINE_ONLY: AtomicBool = AtomicBool::new(false);

/// Makes every later call take the baseline copies even where the CPU has
/// AVX2 (for tests that compare the two; process-wide).
pub fn force_baseline(on: bool) {
    BASELINE_ONLY.store(on, Ordering::Relaxed);
}

/// Whether the AVX2 copies run here.
pub fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        !BASELINE_ONLY.load(Ordering::Relaxed) && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The copy the row loops take here (`--version`, `ivr prepare --stats`).
pub fn name() -> String {
    if avx2() {
        "avx2".into()
    } else {
        format!("baseline ({})", crate::isa::name())
    }
}

/// Defines `pub fn NAME(args)` whose body is compiled twice: inline for
/// the baseline and inside a `#[target_feature(enable = "avx2")]` copy,
/// the copy taken when [`avx2`] says so.
macro_rules! twice {
    ($(#[$m:meta])* pub fn $name:ident $(<$lt:lifetime>)? ($($a:ident : $t:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        #[inline]
        pub fn $name $(<$lt>)? ($($a: $t),*) {
            #[inline(always)]
            fn body $(<$lt>)? ($($a: $t),*) $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            fn wide $(<$lt>)? ($($a: $t),*) {
                body($($a),*)
            }
            #[cfg(target_arch = "x86_64")]
            if avx2() {
                // SAFETY: `wide` needs AVX2, which `avx2()` has just found
                // on this CPU.
                return unsafe { wide($($a),*) };
            }
            body($($a),*)
        }
    };
}

twice! {
    /// out[x] = Σ_t w[t]·row(t)[x], summed in tap order from the first
    /// product: `interleave::prefilter`'s per-voxel iterator sum, whose
    /// −0.0 start adds nothing (−0.0 + x = x), so the bits match.
    pub fn combine<'a>(out: &mut [f32], row: impl Fn(usize) -> &'a [f32], w: &[f32]) {
        for (o, &r) in out.iter_mut().zip(row(0)) {
            *o = w[0] * r;
        }
        for (t, &wt) in w.iter().enumerate().skip(1) {
            for (o, &r) in out.iter_mut().zip(row(t)) {
                *o += wt * r;
            }
        }
    }
}

twice! {
    /// out[x] = src[x] as f32.
    pub fn widen(out: &mut [f32], src: &[u8]) {
        for (o, &v) in out.iter_mut().zip(src) {
            *o = v as f32;
        }
    }
}

twice! {
    /// out[x] = [`to_u8`]`(vals[x])`.
    pub fn round(vals: &[f32], out: &mut [u8]) {
        for (o, &v) in out.iter_mut().zip(vals) {
            *o = to_u8(v);
        }
    }
}

twice! {
    /// out[n] = src[n·step] (src ends on the last sample taken).
    pub fn pick(out: &mut [u8], src: &[u8], step: usize) {
        match step {
            1 => out.copy_from_slice(&src[..out.len()]),
            2 => {
                // Pairs, then the last sample.
                if let Some((last, head)) = out.split_last_mut() {
                    for (o, pair) in head.iter_mut().zip(src.chunks_exact(2)) {
                        *o = pair[0];
                    }
                    *last = src[2 * head.len()];
                }
            }
            s => {
                for (o, &v) in out.iter_mut().zip(src.iter().step_by(s)) {
                    *o = v;
                }
            }
        }
    }
}

twice! {
    /// out[x] = the little-endian u16 at src[2x..2x+2], as f32.
    pub fn widen16(out: &mut [f32], src: &[u8]) {
        for (o, v) in out.iter_mut().zip(src.chunks_exact(2)) {
            *o = u16::from_le_bytes([v[0], v[1]]) as f32;
        }
    }
}

twice! {
    /// out[2x..2x+2] = [`to_u16`]`(vals[x])`, little endian.
    pub fn round16(vals: &[f32], out: &mut [u8]) {
        for (o, &v) in out.chunks_exact_mut(2).zip(vals) {
            o.copy_from_slice(&to_u16(v).to_le_bytes());
        }
    }
}

/// [`widen`] or [`widen16`]: samples of width `voxel` to f32.
#[inline]
pub fn widen_w(voxel: Voxel, out: &mut [f32], src: &[u8]) {
    match voxel {
        Voxel::U8 => widen(out, src),
        Voxel::U16 => widen16(out, src),
    }
}

/// [`round`] or [`round16`]: f32 to samples of width `voxel`.
#[inline]
pub fn round_w(voxel: Voxel, vals: &[f32], out: &mut [u8]) {
    match voxel {
        Voxel::U8 => round(vals, out),
        Voxel::U16 => round16(vals, out),
    }
}

/// [`pick`] of samples of width `voxel`: out's samples n = src's
/// samples n·step.
#[inline]
pub fn pick_w(voxel: Voxel, out: &mut [u8], src: &[u8], step: usize) {
    match voxel {
        Voxel::U8 => pick(out, src, step),
        Voxel::U16 => {
            for (n, o) in out.chunks_exact_mut(2).enumerate() {
                o.copy_from_slice(&src[2 * n * step..2 * n * step + 2]);
            }
        }
    }
}

/// The 16-bit rounding of `interleave::prefilter`
/// (`v.round().clamp(0, 65535) as u16`), as [`to_u8`].
#[inline(always)]
pub fn to_u16(v: f32) -> u16 {
    let c = if v > 0.0 { v } else { 0.0 };
    let c = if c < 65535.0 { c } else { 65535.0 };
    // SAFETY: c is in [0, 65535], so its truncation fits an i32.
    let t = unsafe { c.to_int_unchecked::<i32>() };
    (t + (c - t as f32 >= 0.5) as i32) as u16
}

/// The one rounding of `interleave::prefilter`
/// (`v.round().clamp(0, 255) as u8`: half away from zero, NaN → 0),
/// without a branch or a libm call so it vectorises: clamp to [0, 255]
/// first (NaN fails `v > 0` and becomes 0), then the truncation plus one
/// where the (exact, by Sterbenz) fraction is at least one half. Adding
/// 0.5 and truncating would not do: (0.5 − 2⁻²⁵) + 0.5 rounds to 1 in f32.
#[inline(always)]
pub fn to_u8(v: f32) -> u8 {
    let c = if v > 0.0 { v } else { 0.0 };
    let c = if c < 255.0 { c } else { 255.0 };
    // SAFETY: c is in [0, 255], so its truncation fits an i32.
    let t = unsafe { c.to_int_unchecked::<i32>() };
    (t + (c - t as f32 >= 0.5) as i32) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorisable rounding equals `round().clamp()` on every value
    /// that matters: halves, their f32 neighbours, the ends, NaN and
    /// infinities.
    #[test]
    fn to_u8_rounds_like_round_clamp() {
        let mut vs = vec![
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -0.0,
            0.0,
            1e9,
            -1e9,
        ];
        for k in -4..=1040 {
            let h = k as f32 * 0.25;
            vs.extend([
                h,
                f32::from_bits(h.to_bits() + 1),
                f32::from_bits(h.to_bits().max(1) - 1),
            ]);
        }
        for &v in &vs {
            assert_eq!(
                to_u8(v),
                v.round().clamp(0.0, 255.0) as u8,
                "v = {v:e} ({:#x})",
                v.to_bits()
            );
        }
        // The same values through both copies of the vector loop.
        for baseline in [true, false] {
            force_baseline(baseline);
            let mut out = vec![0u8; vs.len()];
            round(&vs, &mut out);
            for (&o, &v) in out.iter().zip(&vs) {
                assert_eq!(
                    o,
                    v.round().clamp(0.0, 255.0) as u8,
                    "v = {v:e}, baseline {baseline}"
                );
            }
        }
        force_baseline(false);
        for &v in &vs {
            let want = v.round().clamp(0.0, 65535.0) as u16;
            assert_eq!(to_u16(v), want, "v = {v:e}");
            assert_eq!(
                to_u16(v * 64.0),
                (v * 64.0).round().clamp(0.0, 65535.0) as u16
            );
        }
    }

    /// Both copies of every loop give the same values as a plain loop, on
    /// lengths around the vector widths.
    #[test]
    fn both_copies_agree_with_plain_loops() {
        let src: Vec<u8> = (0..203u32).map(|k| (k * 37 % 256) as u8).collect();
        let f: Vec<f32> = src.iter().map(|&v| v as f32 * 0.731 - 3.0).collect();
        let w = [0.25f32, 0.5, 0.25];
        for baseline in [true, false] {
            force_baseline(baseline);
            for n in [0, 1, 7, 8, 31, 33, 64, 65, 100] {
                let mut o = vec![0f32; n];
                combine(&mut o, |t| &f[t..t + n], &w);
                for x in 0..n {
                    let e = w[0] * f[x] + w[1] * f[x + 1] + w[2] * f[x + 2];
                    assert_eq!(o[x].to_bits(), e.to_bits(), "combine n={n} x={x}");
                }
                widen(&mut o, &src[..n]);
                assert!(o.iter().zip(&src).all(|(&a, &b)| a == b as f32));
                let mut u = vec![0u8; n];
                round(&f[..n], &mut u);
                assert!(u.iter().zip(&f).all(|(&a, &b)| a == to_u8(b)));
                for step in 1..=3 {
                    if n > 0 && (n - 1) * step < src.len() {
                        pick(&mut u, &src[..(n - 1) * step + 1], step);
                        assert!((0..n).all(|k| u[k] == src[k * step]), "pick {step} n={n}");
                    }
                }
                // 16 bits: n samples of src's bytes taken two by two.
                if 2 * n <= src.len() {
                    widen16(&mut o, &src[..2 * n]);
                    let at = |k: usize| u16::from_le_bytes([src[2 * k], src[2 * k + 1]]);
                    assert!((0..n).all(|k| o[k] == at(k) as f32), "widen16 n={n}");
                    let g: Vec<f32> = f[..n].iter().map(|v| v * 300.0).collect();
                    let mut u2 = vec![0u8; 2 * n];
                    round16(&g, &mut u2);
                    assert!((0..n)
                        .all(|k| u16::from_le_bytes([u2[2 * k], u2[2 * k + 1]]) == to_u16(g[k])));
                }
            }
        }
        force_baseline(false);
    }
}
