//! Portable gathers: one scalar load per lane. This is what a baseline
//! x86-64 (SSE2) build uses; `wide` still does the arithmetic in SSE2
//! registers. The loads are unchecked, under the same index contract as
//! the AVX2 gathers (the kernel clamps every index, `simd::Ctx::base_lo`
//! and `base_hi`); debug builds check it.
use super::Gather;
use wide::{f32x8, i32x8};

/// Scalar-load gathers for any target.
#[derive(Clone, Copy, Debug)]
pub struct Portable;

impl Gather for Portable {
    const NAME: &'static str = "portable";

    #[inline(always)]
    unsafe fn bytes4(data: &[u8], idx: i32x8) -> i32x8 {
        i32x8::new(idx.to_array().map(|i| {
            let i = i as usize;
            debug_assert!(i + 4 <= data.len());
            // Safety: the caller guarantees i + 4 ≤ data.len().
            unsafe { (data.as_ptr().add(i) as *const i32).read_unaligned() }
        }))
    }

    #[inline(always)]
    unsafe fn f32s(table: &[f32], idx: i32x8) -> f32x8 {
        f32x8::new(idx.to_array().map(|i| {
            debug_assert!((i as usize) < table.len());
            // Safety: the caller guarantees 0 ≤ i < table.len().
            unsafe { *table.get_unchecked(i as usize) }
        }))
    }

    #[inline(always)]
    unsafe fn i32s(table: &[i32], idx: i32x8) -> i32x8 {
        i32x8::new(idx.to_array().map(|i| {
            debug_assert!((i as usize) < table.len());
            // Safety: the caller guarantees 0 ≤ i < table.len().
            unsafe { *table.get_unchecked(i as usize) }
        }))
    }
}
