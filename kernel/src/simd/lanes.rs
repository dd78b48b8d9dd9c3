//! The arithmetic of 8 lanes, as the kernel uses it: one trait pair that
//! every instruction set implements ([`portable`](super::portable) with
//! `wide`, which picks its instructions when the crate is compiled, and
//! [`avx2`](super::avx2) with AVX2 + FMA intrinsics, chosen when the
//! program starts). The kernel ([`super::march_packet`]) is written once,
//! generic over these traits, and compiled once per instruction set
//! inside one binary (#16). The method names and semantics are `wide`'s
//! (NaN handling of `max`/`min`, ordered compares, masks as all-ones
//! lanes), so every implementation computes the same values; they differ
//! only where `mul_add` is fused on one and not the other.
use core::ops::{Add, BitAnd, BitAndAssign, BitOr, Div, Mul, Not, Shl, Shr, Sub};

/// 8 f32 lanes. A mask is a lane of all ones (true) or zeros.
pub trait FloatLanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + BitAnd<Output = Self>
{
    /// The integer lanes of the same width.
    type I: IntLanes<F = Self>;
    fn splat(v: f32) -> Self;
    fn from_array(v: [f32; 8]) -> Self;
    fn to_array(self) -> [f32; 8];
    /// self · m + a (fused where the instruction set has FMA).
    fn mul_add(self, m: Self, a: Self) -> Self;
    /// `wide`'s max: `self` where `o` is NaN.
    fn max(self, o: Self) -> Self;
    /// `wide`'s min: `self` where `o` is NaN.
    fn min(self, o: Self) -> Self;
    fn floor(self) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn cmp_lt(self, o: Self) -> Self;
    fn cmp_gt(self, o: Self) -> Self;
    fn cmp_ge(self, o: Self) -> Self;
    fn cmp_eq(self, o: Self) -> Self;
    /// Per lane: `t` where the mask `self` is set, else `f`.
    fn blend(self, t: Self, f: Self) -> Self;
    /// Truncation toward zero (no range check: the kernel clamps first).
    fn fast_trunc_int(self) -> Self::I;
    /// The same bits as integer lanes.
    fn to_bits(self) -> Self::I;
    /// `table[i]` per lane's i, as four lanes (r, g, b, a): the classified
    /// table is stored as one 16-byte entry per value, so a lookup is one
    /// load per lane and a transpose, where four channel gathers would
    /// each load every lane again (#16, "fewer gathers per sample").
    ///
    /// # Safety
    /// Every lane must satisfy 0 ≤ i < table.len().
    unsafe fn rgba(table: &[[f32; 4]], idx: Self::I) -> [Self; 4];
}

/// 8 i32 lanes.
pub trait IntLanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<i32, Output = Self>
    + BitAnd<Output = Self>
    + BitOr<Output = Self>
    + BitAndAssign
    + Not<Output = Self>
    + Shr<i32, Output = Self>
    + Shl<i32, Output = Self>
{
    /// The float lanes of the same width.
    type F: FloatLanes<I = Self>;
    fn splat(v: i32) -> Self;
    fn from_array(v: [i32; 8]) -> Self;
    fn to_array(self) -> [i32; 8];
    fn max(self, o: Self) -> Self;
    fn min(self, o: Self) -> Self;
    fn cmp_lt(self, o: Self) -> Self;
    fn cmp_gt(self, o: Self) -> Self;
    fn cmp_eq(self, o: Self) -> Self;
    fn blend(self, t: Self, f: Self) -> Self;
    /// Bit l set when lane l's sign bit is.
    fn move_mask(self) -> i32;
    fn any(self) -> bool {
        self.move_mask() != 0
    }
    /// Exact conversion to f32 (round to nearest for |v| > 2^24).
    fn round_float(self) -> Self::F;
    /// The same bits as float lanes.
    fn to_bits(self) -> Self::F;
}
