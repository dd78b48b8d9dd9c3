//! AVX2 hardware gathers (`vpgatherdd`, `vgatherdps`). `wide` has no
//! gather; fetching the 8 lanes' voxels with one instruction per row is
//! what makes trilinear sampling about 2× faster than `wide` alone on this
//! machine (README, "Kernel speed"). A dword gather at a byte address
//! fetches the four samples x−1 … x+2 of a row at once, which is exactly
//! what a trilinear value and its x central difference need.
//!
//! Compiled only when the build enables AVX2 (`-C target-cpu=x86-64-v3`);
//! the portable path covers every other build.
use super::Gather;
use core::arch::x86_64::{__m256, __m256i, _mm256_i32gather_epi32, _mm256_i32gather_ps};
use wide::{f32x8, i32x8};

/// Hardware gathers.
#[derive(Clone, Copy, Debug)]
pub struct Avx2;

#[inline(always)]
fn m(v: i32x8) -> __m256i {
    // Safety: both are 32 plain bytes.
    unsafe { core::mem::transmute::<i32x8, __m256i>(v) }
}

impl Gather for Avx2 {
    const NAME: &'static str = "avx2";

    #[inline(always)]
    unsafe fn bytes4(data: &[u8], idx: i32x8) -> i32x8 {
        debug_assert!(idx
            .to_array()
            .iter()
            .all(|&i| i >= 0 && i as usize + 4 <= data.len()));
        // Safety: the caller guarantees every lane's 4 bytes are in `data`.
        let r = unsafe { _mm256_i32gather_epi32::<1>(data.as_ptr() as *const i32, m(idx)) };
        // Safety: both are 32 plain bytes.
        unsafe { core::mem::transmute::<__m256i, i32x8>(r) }
    }

    #[inline(always)]
    unsafe fn f32s(table: &[f32], idx: i32x8) -> f32x8 {
        debug_assert!(idx
            .to_array()
            .iter()
            .all(|&i| i >= 0 && (i as usize) < table.len()));
        // Safety: the caller guarantees every lane indexes `table`.
        let r = unsafe { _mm256_i32gather_ps::<4>(table.as_ptr(), m(idx)) };
        // Safety: both are 32 plain bytes.
        unsafe { core::mem::transmute::<__m256, f32x8>(r) }
    }

    #[inline(always)]
    unsafe fn i32s(table: &[i32], idx: i32x8) -> i32x8 {
        debug_assert!(idx
            .to_array()
            .iter()
            .all(|&i| i >= 0 && (i as usize) < table.len()));
        // Safety: the caller guarantees every lane indexes `table`.
        let r = unsafe { _mm256_i32gather_epi32::<4>(table.as_ptr(), m(idx)) };
        // Safety: both are 32 plain bytes.
        unsafe { core::mem::transmute::<__m256i, i32x8>(r) }
    }
}
