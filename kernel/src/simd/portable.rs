//! Portable gathers: one bounds-checked scalar load per lane. This is what
//! a baseline x86-64 (SSE2) build uses; `wide` still does the arithmetic in
//! SSE2 registers. Safe even if a caller broke the index contract (it
//! panics instead of reading out of bounds).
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
            i32::from_le_bytes([data[i], data[i + 1], data[i + 2], data[i + 3]])
        }))
    }

    #[inline(always)]
    unsafe fn f32s(table: &[f32], idx: i32x8) -> f32x8 {
        f32x8::new(idx.to_array().map(|i| table[i as usize]))
    }

    #[inline(always)]
    unsafe fn i32s(table: &[i32], idx: i32x8) -> i32x8 {
        i32x8::new(idx.to_array().map(|i| table[i as usize]))
    }
}
