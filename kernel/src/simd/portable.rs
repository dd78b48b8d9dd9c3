//! The portable instruction set: `wide`'s lanes (SSE2 in a baseline
//! x86-64 build, AVX2 + FMA in an x86-64-v3 build, NEON on aarch64: `wide`
//! decides when the crate is compiled) and gathers by one scalar load per
//! lane. It is the path every build has and the one the others are
//! tested against. The loads are unchecked, under the same index
//! contract as the AVX2 gathers (the kernel clamps every index,
//! `simd::Ctx::base_lo` and `base_hi`); debug builds check it.
use super::lanes::{FloatLanes, IntLanes, MAX_LANES};
use super::Gather;
use wide::{f32x8, i32x8, CmpEq, CmpGe, CmpGt, CmpLt};

/// Scalar-load gathers for any lanes.
#[derive(Clone, Copy, Debug)]
pub struct Loads;

impl<I: IntLanes> Gather<I> for Loads {
    const NAME: &'static str = "scalar loads";

    #[inline(always)]
    unsafe fn bytes4(data: &[u8], idx: I) -> I {
        // Safety: the caller's contract is rows' with one offset 0.
        let [w] = unsafe { Self::rows(data, idx, [0]) };
        w
    }

    #[inline(always)]
    unsafe fn rows<const N: usize>(data: &[u8], idx: I, off: [i32; N]) -> [I; N] {
        let n = <I::F as FloatLanes>::N;
        let mut ix = [0i32; MAX_LANES];
        idx.write(&mut ix);
        let p = data.as_ptr();
        let mut out = [idx; N];
        for j in 0..N {
            let mut w = [0i32; MAX_LANES];
            for l in 0..n {
                let i = (ix[l] + off[j]) as usize;
                debug_assert!(i + 4 <= data.len());
                // Safety: the caller guarantees i + 4 ≤ data.len().
                w[l] = unsafe { (p.add(i) as *const i32).read_unaligned() };
            }
            out[j] = I::from_slice(&w);
        }
        out
    }

    #[inline(always)]
    unsafe fn i32s(table: &[i32], idx: I) -> I {
        let mut ix = [0i32; MAX_LANES];
        idx.write(&mut ix);
        let mut v = [0i32; MAX_LANES];
        for l in 0..<I::F as FloatLanes>::N {
            debug_assert!((ix[l] as usize) < table.len());
            // Safety: the caller guarantees 0 ≤ i < table.len().
            v[l] = unsafe { *table.get_unchecked(ix[l] as usize) };
        }
        I::from_slice(&v)
    }
}

impl FloatLanes for f32x8 {
    type I = i32x8;
    const N: usize = 8;
    #[inline(always)]
    fn splat(v: f32) -> Self {
        f32x8::splat(v)
    }
    #[inline(always)]
    fn from_slice(v: &[f32]) -> Self {
        let mut a = [0f32; 8];
        a.copy_from_slice(&v[..8]);
        f32x8::new(a)
    }
    #[inline(always)]
    fn write(self, out: &mut [f32]) {
        out[..8].copy_from_slice(&f32x8::to_array(self));
    }
    #[inline(always)]
    fn mul_add(self, m: Self, a: Self) -> Self {
        f32x8::mul_add(self, m, a)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        f32x8::max(self, o)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        f32x8::min(self, o)
    }
    #[inline(always)]
    fn floor(self) -> Self {
        f32x8::floor(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32x8::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f32x8::abs(self)
    }
    #[inline(always)]
    fn cmp_lt(self, o: Self) -> Self {
        CmpLt::cmp_lt(self, o)
    }
    #[inline(always)]
    fn cmp_gt(self, o: Self) -> Self {
        CmpGt::cmp_gt(self, o)
    }
    #[inline(always)]
    fn cmp_ge(self, o: Self) -> Self {
        CmpGe::cmp_ge(self, o)
    }
    #[inline(always)]
    fn cmp_eq(self, o: Self) -> Self {
        CmpEq::cmp_eq(self, o)
    }
    #[inline(always)]
    fn blend(self, t: Self, f: Self) -> Self {
        f32x8::blend(self, t, f)
    }
    #[inline(always)]
    fn fast_trunc_int(self) -> i32x8 {
        f32x8::fast_trunc_int(self)
    }
    #[inline(always)]
    fn to_bits(self) -> i32x8 {
        bytemuck::cast(self)
    }
    #[inline(always)]
    unsafe fn rgba2(table: &[[f32; 4]], idx: i32x8) -> [[f32x8; 4]; 2] {
        // Safety: the caller guarantees 0 ≤ i and i + 1 < table.len().
        unsafe { [entry(table, idx, 0), entry(table, idx, 1)] }
    }
}

/// `table[i + d]` per lane as channel lanes (scalar loads).
///
/// # Safety
/// Every lane must satisfy 0 ≤ i and i + d < table.len().
#[inline(always)]
unsafe fn entry(table: &[[f32; 4]], idx: i32x8, d: usize) -> [f32x8; 4] {
    let ix = i32x8::to_array(idx);
    let mut ch = [[0f32; 8]; 4];
    for l in 0..8 {
        let i = ix[l] as usize + d;
        debug_assert!(i < table.len());
        // Safety: the caller guarantees i < table.len().
        let e = unsafe { *table.get_unchecked(i) };
        for c in 0..4 {
            ch[c][l] = e[c];
        }
    }
    [
        f32x8::new(ch[0]),
        f32x8::new(ch[1]),
        f32x8::new(ch[2]),
        f32x8::new(ch[3]),
    ]
}

impl IntLanes for i32x8 {
    type F = f32x8;
    #[inline(always)]
    fn splat(v: i32) -> Self {
        i32x8::splat(v)
    }
    #[inline(always)]
    fn from_slice(v: &[i32]) -> Self {
        let mut a = [0i32; 8];
        a.copy_from_slice(&v[..8]);
        i32x8::new(a)
    }
    #[inline(always)]
    fn write(self, out: &mut [i32]) {
        out[..8].copy_from_slice(&i32x8::to_array(self));
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        i32x8::max(self, o)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        i32x8::min(self, o)
    }
    #[inline(always)]
    fn cmp_lt(self, o: Self) -> Self {
        CmpLt::cmp_lt(self, o)
    }
    #[inline(always)]
    fn cmp_gt(self, o: Self) -> Self {
        CmpGt::cmp_gt(self, o)
    }
    #[inline(always)]
    fn cmp_eq(self, o: Self) -> Self {
        CmpEq::cmp_eq(self, o)
    }
    #[inline(always)]
    fn blend(self, t: Self, f: Self) -> Self {
        i32x8::blend(self, t, f)
    }
    #[inline(always)]
    fn shr_each(self, n: Self) -> Self {
        self >> n
    }
    #[inline(always)]
    fn move_mask(self) -> u32 {
        i32x8::move_mask(self) as u32
    }
    #[inline(always)]
    fn any(self) -> bool {
        i32x8::any(self)
    }
    #[inline(always)]
    fn round_float(self) -> f32x8 {
        i32x8::round_float(self)
    }
    #[inline(always)]
    fn to_bits(self) -> f32x8 {
        bytemuck::cast(self)
    }
}
