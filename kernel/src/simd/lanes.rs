//! The arithmetic of a packet's lanes (8 per register, 16 as a [`Pair`] or in one AVX-512 register), as the kernel uses it: one trait pair that
//! every instruction set implements ([`portable`](super::portable) with
//! `wide`, which picks its instructions when the crate is compiled, and
//! [`avx2`](super::avx2) with AVX2 + FMA intrinsics and `avx512` with
//! AVX-512 ones, chosen when the program starts). The kernel ([`super::march_packet`]) is written once,
//! generic over these traits, and compiled once per instruction set
//! inside one binary (#16). The method names and semantics are `wide`'s
//! (NaN handling of `max`/`min`, ordered compares, masks as all-ones
//! lanes), so every implementation computes the same values; they differ
//! only where `mul_add` is fused on one and not the other.
use core::ops::{Add, BitAnd, BitAndAssign, BitOr, Div, Mul, Not, Shl, Shr, Sub};

/// The most lanes any implementation has (a [`Pair`] of 8, or one
/// AVX-512 register).
pub const MAX_LANES: usize = 16;

/// [`FloatLanes::N`] f32 lanes. A mask is a lane of all ones (true) or zeros.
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
    /// Lanes: 8 (one 256-bit register) or 16 ([`Pair`], or one 512-bit
    /// register).
    const N: usize;
    fn splat(v: f32) -> Self;
    /// Lanes from `v[..N]`.
    fn from_slice(v: &[f32]) -> Self;
    /// The lanes into `out[..N]`.
    fn write(self, out: &mut [f32]);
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
    /// `table[i]` and `table[i + 1]` per lane's i, each as four lanes (r,
    /// g, b, a): the two entries a linear lookup interpolates. The
    /// classified table is stored as one 16-byte entry per value, so on
    /// AVX2 both are one 32-byte load per lane and a transpose, where eight
    /// channel gathers would each load every lane again (#16, "fewer
    /// gathers per sample"); the portable lanes load per lane and entry.
    ///
    /// # Safety
    /// Every lane must satisfy 0 ≤ i and i + 1 < table.len().
    unsafe fn rgba2(table: &[[f32; 4]], idx: Self::I) -> [[Self; 4]; 2];
}

/// i32 lanes, as many as their float lanes.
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
    /// Lanes from `v[..N]`.
    fn from_slice(v: &[i32]) -> Self;
    /// The lanes into `out[..N]`.
    fn write(self, out: &mut [i32]);
    fn max(self, o: Self) -> Self;
    fn min(self, o: Self) -> Self;
    fn cmp_lt(self, o: Self) -> Self;
    fn cmp_gt(self, o: Self) -> Self;
    fn cmp_eq(self, o: Self) -> Self;
    fn blend(self, t: Self, f: Self) -> Self;
    /// Each lane shifted right (arithmetic) by its own count in `n`,
    /// taken mod 32 (`wide`'s `i32x8 >> i32x8`).
    fn shr_each(self, n: Self) -> Self;
    /// Bit l set when lane l's sign bit is.
    fn move_mask(self) -> u32;
    fn any(self) -> bool {
        self.move_mask() != 0
    }
    /// Every lane's sign bit set.
    fn all(self) -> bool {
        self.move_mask() == u32::MAX >> (32 - <Self::F as FloatLanes>::N)
    }
    /// Exact conversion to f32 (round to nearest for |v| > 2^24).
    fn round_float(self) -> Self::F;
    /// The same bits as float lanes.
    fn to_bits(self) -> Self::F;
}

/// Two sets of lanes driven as one: 16 rays per packet from two 8-lane
/// registers. Every operation is issued once per half, back to back, so a
/// packet step has two independent dependency chains where one register
/// has one: the step's chain (position → cell → brick → rows → value →
/// table → compositing) is long and serial, and a second chain keeps the
/// core busy while the first waits (#16, "packet shape"). Each lane still
/// computes exactly what it computes in an 8-lane packet: the halves never
/// mix, so the pixels do not depend on the packet width.
#[derive(Clone, Copy, Debug)]
pub struct Pair<L>(pub L, pub L);

macro_rules! pair_binop {
    ($tr:ident, $m:ident) => {
        impl<L: $tr<Output = L>> $tr for Pair<L> {
            type Output = Pair<L>;
            #[inline(always)]
            fn $m(self, o: Pair<L>) -> Pair<L> {
                Pair(self.0.$m(o.0), self.1.$m(o.1))
            }
        }
    };
}
pair_binop!(Add, add);
pair_binop!(Sub, sub);
pair_binop!(Mul, mul);
pair_binop!(Div, div);
pair_binop!(BitAnd, bitand);
pair_binop!(BitOr, bitor);

macro_rules! pair_shift {
    ($tr:ident, $m:ident) => {
        impl<L: $tr<i32, Output = L>> $tr<i32> for Pair<L> {
            type Output = Pair<L>;
            #[inline(always)]
            fn $m(self, n: i32) -> Pair<L> {
                Pair(self.0.$m(n), self.1.$m(n))
            }
        }
    };
}
pair_shift!(Shr, shr);
pair_shift!(Shl, shl);

impl<L: IntLanes> Mul<i32> for Pair<L> {
    type Output = Pair<L>;
    #[inline(always)]
    fn mul(self, n: i32) -> Pair<L> {
        Pair(self.0 * n, self.1 * n)
    }
}
impl<L: BitAndAssign> BitAndAssign for Pair<L> {
    #[inline(always)]
    fn bitand_assign(&mut self, o: Pair<L>) {
        self.0 &= o.0;
        self.1 &= o.1;
    }
}
impl<L: Not<Output = L>> Not for Pair<L> {
    type Output = Pair<L>;
    #[inline(always)]
    fn not(self) -> Pair<L> {
        Pair(!self.0, !self.1)
    }
}

macro_rules! pair_un {
    ($($m:ident),*) => {
        $(
            #[inline(always)]
            fn $m(self) -> Self {
                Pair(self.0.$m(), self.1.$m())
            }
        )*
    };
}
macro_rules! pair_bin {
    ($($m:ident),*) => {
        $(
            #[inline(always)]
            fn $m(self, o: Self) -> Self {
                Pair(self.0.$m(o.0), self.1.$m(o.1))
            }
        )*
    };
}

impl<F: FloatLanes> FloatLanes for Pair<F> {
    type I = Pair<F::I>;
    const N: usize = 2 * F::N;
    #[inline(always)]
    fn splat(v: f32) -> Self {
        Pair(F::splat(v), F::splat(v))
    }
    #[inline(always)]
    fn from_slice(v: &[f32]) -> Self {
        Pair(F::from_slice(v), F::from_slice(&v[F::N..]))
    }
    #[inline(always)]
    fn write(self, out: &mut [f32]) {
        self.0.write(out);
        self.1.write(&mut out[F::N..]);
    }
    #[inline(always)]
    fn mul_add(self, m: Self, a: Self) -> Self {
        Pair(self.0.mul_add(m.0, a.0), self.1.mul_add(m.1, a.1))
    }
    pair_bin!(max, min, cmp_lt, cmp_gt, cmp_ge, cmp_eq);
    pair_un!(floor, sqrt, abs);
    #[inline(always)]
    fn blend(self, t: Self, f: Self) -> Self {
        Pair(self.0.blend(t.0, f.0), self.1.blend(t.1, f.1))
    }
    #[inline(always)]
    fn fast_trunc_int(self) -> Pair<F::I> {
        Pair(self.0.fast_trunc_int(), self.1.fast_trunc_int())
    }
    #[inline(always)]
    fn to_bits(self) -> Pair<F::I> {
        Pair(self.0.to_bits(), self.1.to_bits())
    }
    #[inline(always)]
    unsafe fn rgba2(table: &[[f32; 4]], idx: Pair<F::I>) -> [[Self; 4]; 2] {
        // Safety: the caller's contract, half by half.
        let (a, b) = unsafe { (F::rgba2(table, idx.0), F::rgba2(table, idx.1)) };
        [
            [
                Pair(a[0][0], b[0][0]),
                Pair(a[0][1], b[0][1]),
                Pair(a[0][2], b[0][2]),
                Pair(a[0][3], b[0][3]),
            ],
            [
                Pair(a[1][0], b[1][0]),
                Pair(a[1][1], b[1][1]),
                Pair(a[1][2], b[1][2]),
                Pair(a[1][3], b[1][3]),
            ],
        ]
    }
}

impl<I: IntLanes> IntLanes for Pair<I> {
    type F = Pair<I::F>;
    #[inline(always)]
    fn splat(v: i32) -> Self {
        Pair(I::splat(v), I::splat(v))
    }
    #[inline(always)]
    fn from_slice(v: &[i32]) -> Self {
        Pair(
            I::from_slice(v),
            I::from_slice(&v[<I::F as FloatLanes>::N..]),
        )
    }
    #[inline(always)]
    fn write(self, out: &mut [i32]) {
        self.0.write(out);
        self.1.write(&mut out[<I::F as FloatLanes>::N..]);
    }
    pair_bin!(max, min, cmp_lt, cmp_gt, cmp_eq, shr_each);
    #[inline(always)]
    fn blend(self, t: Self, f: Self) -> Self {
        Pair(self.0.blend(t.0, f.0), self.1.blend(t.1, f.1))
    }
    #[inline(always)]
    fn move_mask(self) -> u32 {
        self.0.move_mask() | self.1.move_mask() << <I::F as FloatLanes>::N
    }
    #[inline(always)]
    fn round_float(self) -> Pair<I::F> {
        Pair(self.0.round_float(), self.1.round_float())
    }
    #[inline(always)]
    fn to_bits(self) -> Pair<I::F> {
        Pair(self.0.to_bits(), self.1.to_bits())
    }
}

/// Test values for the lane tests of every instruction set: 64 vectors of
/// `N` lanes, a third of them NaN, ±∞, ±0, halves and extremes, the rest
/// spread over ±300 (a fixed xorshift sequence).
#[cfg(test)]
pub(super) fn test_floats<const N: usize>() -> Vec<[f32; N]> {
    let special = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.0,
        -0.0,
        0.5,
        -2.5,
        1e30,
        -1e-30,
        3.75,
        255.49,
        -7.0,
    ];
    let mut out = Vec::new();
    let mut s = 0x9e37_79b9u32;
    for r in 0..64 {
        let mut v = [0f32; N];
        for (l, x) in v.iter_mut().enumerate() {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            *x = if (r + l) % 3 == 0 {
                special[(s as usize) % special.len()]
            } else {
                (s as f32 / u32::MAX as f32 - 0.5) * 600.0
            };
        }
        out.push(v);
    }
    out
}
