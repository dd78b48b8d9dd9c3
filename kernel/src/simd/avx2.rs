//! AVX2 + FMA, chosen when the program starts (#16): lanes over `__m256`
//! / `__m256i` with `core::arch` intrinsics, and hardware gathers
//! (`vpgatherdd`: sample rows and the block table). `wide` picks its instructions when the
//! crate is compiled, so a baseline build's `wide` never uses AVX2; these
//! lanes let the one kernel ([`super::march_packet`]) be compiled a second
//! time, for AVX2 + FMA, inside the same binary.
//!
//! Soundness follows RustFFT: the lanes and gathers are private to this
//! module (and to `avx512`, which runs them under its own token, whose
//! check includes AVX2 and FMA), and the only way in is an [`Avx2`] token, which only
//! [`Avx2::detect`] makes, after checking the CPU. Every method of the
//! lanes is `#[inline(always)]`: they are inlined into [`march_avx2`],
//! which is compiled with `avx2,fma`, and so are the intrinsics.
//!
//! The methods reproduce `wide`'s semantics instruction for instruction
//! (NaN-aware `max`/`min`, ordered compares, `blendv`), so this path
//! computes exactly what an x86-64-v3 build's `wide` computes (tests:
//! every lane operation against `wide` below; whole frames against the
//! portable path in `tests/simd.rs`). A baseline build's `wide` does not
//! fuse `mul_add`, so there the two paths differ by that rounding.
use super::lanes::{FloatLanes, IntLanes, Pair, MAX_LANES};
use super::{Counts, Ctx, Gather};
use crate::march::RaySetup;
use crate::Rgba;
use core::arch::x86_64::*;
use core::ops::{Add, BitAnd, BitAndAssign, BitOr, Div, Mul, Not, Shl, Shr, Sub};

/// Proof that this CPU has AVX2 and FMA: made only by [`Avx2::detect`].
#[derive(Clone, Copy, Debug)]
pub struct Avx2(());

impl Avx2 {
    /// The token, when this CPU has AVX2 and FMA.
    pub fn detect() -> Option<Avx2> {
        (is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")).then_some(Avx2(()))
    }
}

impl super::Token for Avx2 {
    /// Marches one packet with AVX2 + FMA lanes `FL`, `IL` (this
    /// module's registers, one or a [`Pair`]) and gathers `G`.
    #[inline]
    fn march<FL, IL, G, const UNIT: bool, const PRE: bool, const W16: bool>(
        self,
        c: &Ctx,
        rays: &[Option<RaySetup>],
    ) -> ([Rgba; MAX_LANES], Counts)
    where
        FL: FloatLanes<I = IL>,
        IL: IntLanes<F = FL>,
        G: Gather<IL>,
    {
        // Safety: an Avx2 exists only where detect() found AVX2 and FMA.
        unsafe { march_avx2::<FL, IL, G, UNIT, PRE, W16>(c, rays) }
    }
}

/// The kernel compiled for AVX2 + FMA, on 8 or 16 lanes made of this
/// module's registers.
#[target_feature(enable = "avx2,fma")]
fn march_avx2<FL, IL, G, const UNIT: bool, const PRE: bool, const W16: bool>(
    c: &Ctx,
    rays: &[Option<RaySetup>],
) -> ([Rgba; MAX_LANES], Counts)
where
    FL: FloatLanes<I = IL>,
    IL: IntLanes<F = FL>,
    G: Gather<IL>,
{
    super::march_packet::<FL, IL, G, UNIT, PRE, W16>(c, rays)
}

/// Hardware gathers. `wide` has none; a dword gather at a byte address
/// fetches the four samples x−1 … x+2 of a row at once, which is exactly
/// what a trilinear value and its x central difference need. Whether they
/// beat scalar loads depends on the CPU (README, "Kernel speed").
#[derive(Clone, Copy, Debug)]
pub struct Gathers;

impl Gather<I> for Gathers {
    const NAME: &'static str = "hardware gathers";

    #[inline(always)]
    unsafe fn bytes4(data: &[u8], idx: I) -> I {
        debug_assert!(idx
            .to_array()
            .iter()
            .all(|&i| i >= 0 && i as usize + 4 <= data.len()));
        // Safety: the caller guarantees every lane's 4 bytes are in
        // `data`; the lanes exist only on a CPU with AVX2.
        I(unsafe { _mm256_i32gather_epi32::<1>(data.as_ptr() as *const i32, idx.0) })
    }

    #[inline(always)]
    unsafe fn i32s(table: &[i32], idx: I) -> I {
        debug_assert!(idx
            .to_array()
            .iter()
            .all(|&i| i >= 0 && (i as usize) < table.len()));
        // Safety: the caller guarantees every lane indexes `table`.
        I(unsafe { _mm256_i32gather_epi32::<4>(table.as_ptr(), idx.0) })
    }
}

/// Hardware gathers on 16 lanes: one gather per register.
impl Gather<Pair<I>> for Gathers {
    const NAME: &'static str = "hardware gathers";

    #[inline(always)]
    unsafe fn bytes4(data: &[u8], idx: Pair<I>) -> Pair<I> {
        // Safety: the caller's contract, half by half.
        unsafe { Pair(Gathers::bytes4(data, idx.0), Gathers::bytes4(data, idx.1)) }
    }

    #[inline(always)]
    unsafe fn i32s(table: &[i32], idx: Pair<I>) -> Pair<I> {
        // Safety: the caller's contract, half by half.
        unsafe { Pair(Gathers::i32s(table, idx.0), Gathers::i32s(table, idx.1)) }
    }
}

/// 8 f32 lanes in one AVX register (private: see the module's safety).
#[derive(Clone, Copy, Debug)]
pub struct F(pub(super) __m256);
/// 8 i32 lanes in one AVX2 register.
#[derive(Clone, Copy, Debug)]
pub struct I(pub(super) __m256i);

// Safety of every `unsafe` block below: F and I are made only inside the
// kernel that an Avx2 token runs, or an Avx512 token (`avx512`, the one
// other module that sees their fields: its token checks AVX2 and FMA too;
// nothing outside `simd` reaches them; the tokens come only from their
// `detect`, which checked the CPU), so the CPU has AVX2 and FMA. The intrinsics are register
// operations, except the unaligned loads and stores of `from_array`,
// `to_array` and `from_slice`, which touch exactly 8 lanes of an array of
// 8 (or a slice checked to hold 8) that they borrow.
binop!(F, Add, add, _mm256_add_ps);
binop!(F, Sub, sub, _mm256_sub_ps);
binop!(F, Mul, mul, _mm256_mul_ps);
binop!(F, Div, div, _mm256_div_ps);
binop!(F, BitAnd, bitand, _mm256_and_ps);
binop!(I, Add, add, _mm256_add_epi32);
binop!(I, Sub, sub, _mm256_sub_epi32);
binop!(I, BitAnd, bitand, _mm256_and_si256);
binop!(I, BitOr, bitor, _mm256_or_si256);

impl Mul<i32> for I {
    type Output = I;
    #[inline(always)]
    fn mul(self, o: i32) -> I {
        I(unsafe { _mm256_mullo_epi32(self.0, _mm256_set1_epi32(o)) })
    }
}
impl BitAndAssign for I {
    #[inline(always)]
    fn bitand_assign(&mut self, o: I) {
        *self = *self & o;
    }
}
impl Not for I {
    type Output = I;
    #[inline(always)]
    fn not(self) -> I {
        I(unsafe { _mm256_xor_si256(self.0, _mm256_set1_epi32(-1)) })
    }
}
impl Shr<i32> for I {
    type Output = I;
    /// Arithmetic shift of every lane by the same count, as `wide`.
    #[inline(always)]
    fn shr(self, n: i32) -> I {
        I(unsafe { _mm256_sra_epi32(self.0, _mm_set_epi64x(0, n as i64)) })
    }
}
impl Shl<i32> for I {
    type Output = I;
    #[inline(always)]
    fn shl(self, n: i32) -> I {
        I(unsafe { _mm256_sll_epi32(self.0, _mm_set_epi64x(0, n as i64)) })
    }
}

#[cfg(test)]
impl F {
    #[inline(always)]
    fn from_array(v: [f32; 8]) -> F {
        F(unsafe { _mm256_loadu_ps(v.as_ptr()) })
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        let mut v = [0f32; 8];
        unsafe { _mm256_storeu_ps(v.as_mut_ptr(), self.0) };
        v
    }
}

impl I {
    #[cfg(test)]
    #[inline(always)]
    fn from_array(v: [i32; 8]) -> I {
        I(unsafe { _mm256_loadu_si256(v.as_ptr() as *const __m256i) })
    }
    #[inline(always)]
    fn to_array(self) -> [i32; 8] {
        let mut v = [0i32; 8];
        unsafe { _mm256_storeu_si256(v.as_mut_ptr() as *mut __m256i, self.0) };
        v
    }
}

impl FloatLanes for F {
    type I = I;
    const N: usize = 8;
    #[inline(always)]
    fn splat(v: f32) -> F {
        F(unsafe { _mm256_set1_ps(v) })
    }
    #[inline(always)]
    fn from_slice(v: &[f32]) -> F {
        assert!(v.len() >= 8);
        // Safety: 8 floats are readable (checked above).
        F(unsafe { _mm256_loadu_ps(v.as_ptr()) })
    }
    #[inline(always)]
    fn write(self, out: &mut [f32]) {
        assert!(out.len() >= 8);
        // Safety: 8 floats are writable (checked above).
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), self.0) };
    }
    #[inline(always)]
    fn mul_add(self, m: F, a: F) -> F {
        F(unsafe { _mm256_fmadd_ps(self.0, m.0, a.0) })
    }
    #[inline(always)]
    fn max(self, o: F) -> F {
        // As wide: maxps returns its second operand when either is NaN,
        // so a NaN `o` is replaced by self.
        let nan = F(unsafe { _mm256_cmp_ps::<_CMP_UNORD_Q>(o.0, o.0) });
        nan.blend(self, F(unsafe { _mm256_max_ps(self.0, o.0) }))
    }
    #[inline(always)]
    fn min(self, o: F) -> F {
        let nan = F(unsafe { _mm256_cmp_ps::<_CMP_UNORD_Q>(o.0, o.0) });
        nan.blend(self, F(unsafe { _mm256_min_ps(self.0, o.0) }))
    }
    #[inline(always)]
    fn floor(self) -> F {
        F(unsafe { _mm256_round_ps::<{ _MM_FROUND_NO_EXC | _MM_FROUND_TO_NEG_INF }>(self.0) })
    }
    #[inline(always)]
    fn sqrt(self) -> F {
        F(unsafe { _mm256_sqrt_ps(self.0) })
    }
    #[inline(always)]
    fn abs(self) -> F {
        self & <I as IntLanes>::splat(i32::MAX).to_bits()
    }
    #[inline(always)]
    fn cmp_lt(self, o: F) -> F {
        F(unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, o.0) })
    }
    #[inline(always)]
    fn cmp_gt(self, o: F) -> F {
        F(unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, o.0) })
    }
    #[inline(always)]
    fn cmp_ge(self, o: F) -> F {
        F(unsafe { _mm256_cmp_ps::<_CMP_GE_OQ>(self.0, o.0) })
    }
    #[inline(always)]
    fn cmp_eq(self, o: F) -> F {
        F(unsafe { _mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, o.0) })
    }
    #[inline(always)]
    fn blend(self, t: F, f: F) -> F {
        F(unsafe { _mm256_blendv_ps(f.0, t.0, self.0) })
    }
    #[inline(always)]
    fn fast_trunc_int(self) -> I {
        I(unsafe { _mm256_cvttps_epi32(self.0) })
    }
    #[inline(always)]
    fn to_bits(self) -> I {
        I(unsafe { _mm256_castps_si256(self.0) })
    }
    #[inline(always)]
    unsafe fn rgba2(table: &[[f32; 4]], idx: I) -> [[F; 4]; 2] {
        let ix = idx.to_array();
        debug_assert!(ix.iter().all(|&i| i >= 0 && (i as usize) + 1 < table.len()));
        let p = table.as_ptr() as *const f32;
        // Safety: the caller guarantees every lane's i and i + 1 index
        // `table`, whose entries are 4 f32 each, so the 32 bytes from
        // entry i are inside it; the CPU has AVX (module doc).
        unsafe {
            // q[l] = [entry i | entry i + 1] of lane l; pairing lanes j and
            // j + 4 by 128-bit halves gives [e0(j) | e0(j + 4)] and
            // [e1(j) | e1(j + 4)], and a 4×4 transpose of each half gives
            // channel c of lanes 0..3 | 4..7, in lane order.
            let q0 = _mm256_loadu_ps(p.add(4 * ix[0] as usize));
            let q1 = _mm256_loadu_ps(p.add(4 * ix[1] as usize));
            let q2 = _mm256_loadu_ps(p.add(4 * ix[2] as usize));
            let q3 = _mm256_loadu_ps(p.add(4 * ix[3] as usize));
            let q4 = _mm256_loadu_ps(p.add(4 * ix[4] as usize));
            let q5 = _mm256_loadu_ps(p.add(4 * ix[5] as usize));
            let q6 = _mm256_loadu_ps(p.add(4 * ix[6] as usize));
            let q7 = _mm256_loadu_ps(p.add(4 * ix[7] as usize));
            [
                transpose4(
                    _mm256_permute2f128_ps::<0x20>(q0, q4),
                    _mm256_permute2f128_ps::<0x20>(q1, q5),
                    _mm256_permute2f128_ps::<0x20>(q2, q6),
                    _mm256_permute2f128_ps::<0x20>(q3, q7),
                ),
                transpose4(
                    _mm256_permute2f128_ps::<0x31>(q0, q4),
                    _mm256_permute2f128_ps::<0x31>(q1, q5),
                    _mm256_permute2f128_ps::<0x31>(q2, q6),
                    _mm256_permute2f128_ps::<0x31>(q3, q7),
                ),
            ]
        }
    }
}

/// The 4×4 transpose of each 128-bit half: rows r0..r3 of [r, g, b, a]
/// (lane j in the low half, lane j + 4 in the high) become the r, g, b and
/// a lanes.
#[inline(always)]
fn transpose4(r0: __m256, r1: __m256, r2: __m256, r3: __m256) -> [F; 4] {
    // Safety: register operations; the CPU has AVX (module doc).
    unsafe {
        let t0 = _mm256_unpacklo_ps(r0, r1); // r0 r1 g0 g1
        let t1 = _mm256_unpacklo_ps(r2, r3); // r2 r3 g2 g3
        let t2 = _mm256_unpackhi_ps(r0, r1); // b0 b1 a0 a1
        let t3 = _mm256_unpackhi_ps(r2, r3); // b2 b3 a2 a3
        [
            F(_mm256_shuffle_ps::<0x44>(t0, t1)),
            F(_mm256_shuffle_ps::<0xee>(t0, t1)),
            F(_mm256_shuffle_ps::<0x44>(t2, t3)),
            F(_mm256_shuffle_ps::<0xee>(t2, t3)),
        ]
    }
}

impl IntLanes for I {
    type F = F;
    #[inline(always)]
    fn splat(v: i32) -> I {
        I(unsafe { _mm256_set1_epi32(v) })
    }
    #[inline(always)]
    fn from_slice(v: &[i32]) -> I {
        assert!(v.len() >= 8);
        // Safety: 8 integers are readable (checked above).
        I(unsafe { _mm256_loadu_si256(v.as_ptr() as *const __m256i) })
    }
    #[inline(always)]
    fn write(self, out: &mut [i32]) {
        assert!(out.len() >= 8);
        // Safety: 8 integers are writable (checked above).
        unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, self.0) };
    }
    #[inline(always)]
    fn max(self, o: I) -> I {
        I(unsafe { _mm256_max_epi32(self.0, o.0) })
    }
    #[inline(always)]
    fn min(self, o: I) -> I {
        I(unsafe { _mm256_min_epi32(self.0, o.0) })
    }
    #[inline(always)]
    fn cmp_lt(self, o: I) -> I {
        I(unsafe { _mm256_cmpgt_epi32(o.0, self.0) })
    }
    #[inline(always)]
    fn cmp_gt(self, o: I) -> I {
        I(unsafe { _mm256_cmpgt_epi32(self.0, o.0) })
    }
    #[inline(always)]
    fn cmp_eq(self, o: I) -> I {
        I(unsafe { _mm256_cmpeq_epi32(self.0, o.0) })
    }
    #[inline(always)]
    fn blend(self, t: I, f: I) -> I {
        I(unsafe { _mm256_blendv_epi8(f.0, t.0, self.0) })
    }
    #[inline(always)]
    fn shr_each(self, n: I) -> I {
        // Counts mod 32, as `wide` (vpsravd would fill counts ≥ 32).
        I(unsafe { _mm256_srav_epi32(self.0, _mm256_and_si256(n.0, _mm256_set1_epi32(31))) })
    }
    #[inline(always)]
    fn move_mask(self) -> u32 {
        unsafe { _mm256_movemask_ps(_mm256_castsi256_ps(self.0)) as u32 }
    }
    #[inline(always)]
    fn round_float(self) -> F {
        F(unsafe { _mm256_cvtepi32_ps(self.0) })
    }
    #[inline(always)]
    fn to_bits(self) -> F {
        F(unsafe { _mm256_castsi256_ps(self.0) })
    }
}

#[cfg(test)]
mod tests {
    //! Every lane operation against `wide` (the portable lanes), bit for
    //! bit, on values that include NaN, ±∞, ±0 and halves; `mul_add`
    //! against the exactly rounded fused result.
    use super::*;
    use wide::{f32x8, i32x8};

    fn floats() -> Vec<[f32; 8]> {
        super::super::lanes::test_floats::<8>()
    }

    fn same_f(what: &str, a: F, b: f32x8) {
        let (a, b) = (a.to_array(), f32x8::to_array(b));
        for l in 0..8 {
            assert!(
                a[l].to_bits() == b[l].to_bits() || (a[l].is_nan() && b[l].is_nan()),
                "{what}: lane {l}: avx2 {} wide {}",
                a[l],
                b[l]
            );
        }
    }

    /// The r,g,b,a lookup's transpose puts channel c of lane l where the
    /// portable lookup does, for 8 lanes and for a Pair of them (whose
    /// masks take the second register's lanes as bits 8..16).
    #[test]
    fn rgba_lookup_and_pair_masks_match_portable() {
        if Avx2::detect().is_none() {
            eprintln!("no AVX2 + FMA on this CPU: nothing to compare");
            return;
        }
        let table: Vec<[f32; 4]> = (0..256)
            .map(|i| {
                [
                    i as f32,
                    1000.0 + i as f32,
                    2000.0 + i as f32,
                    3000.0 + i as f32,
                ]
            })
            .collect();
        let ix = [3, 250, 0, 17, 255, 128, 64, 9];
        let ix = ix.map(|i: i32| i.min(254));
        let (a, w) = unsafe {
            (
                F::rgba2(&table, I::from_array(ix)),
                <f32x8 as FloatLanes>::rgba2(&table, i32x8::new(ix)),
            )
        };
        for e in 0..2 {
            for c in 0..4 {
                same_f("rgba2", a[e][c], w[e][c]);
                assert_eq!(a[e][c].to_array()[1], table[250 + e][c]);
                assert_eq!(w[e][c].to_array()[4], table[254 + e][c]);
            }
        }
        let lo = I::from_array([0, 0, 0, 0, 0, 0, 0, 0]);
        let hi = I::from_array([0, -1, 0, 0, 0, 0, 0, -1]);
        let p = Pair(lo, hi);
        assert_eq!(p.move_mask(), 0b1000_0010 << 8);
        assert!(p.any() && !p.all());
        let full = Pair(!lo, !lo);
        assert!(full.all());
        assert!(!Pair(!lo, hi).all());
    }

    #[test]
    fn lanes_match_wide() {
        if Avx2::detect().is_none() {
            eprintln!("no AVX2 + FMA on this CPU: nothing to compare");
            return;
        }
        let fs = floats();
        for (x, y) in fs.iter().zip(fs.iter().skip(1)) {
            let (a, b) = (F::from_array(*x), F::from_array(*y));
            let (p, q) = (f32x8::new(*x), f32x8::new(*y));
            same_f("add", a + b, p + q);
            same_f("sub", a - b, p - q);
            same_f("mul", a * b, p * q);
            same_f("div", a / b, p / q);
            same_f("max", a.max(b), FloatLanes::max(p, q));
            same_f("min", a.min(b), FloatLanes::min(p, q));
            same_f("floor", a.floor(), FloatLanes::floor(p));
            same_f("sqrt", a.sqrt(), FloatLanes::sqrt(p));
            same_f("abs", a.abs(), FloatLanes::abs(p));
            for (name, m, n) in [
                ("lt", a.cmp_lt(b), FloatLanes::cmp_lt(p, q)),
                ("gt", a.cmp_gt(b), FloatLanes::cmp_gt(p, q)),
                ("ge", a.cmp_ge(b), FloatLanes::cmp_ge(p, q)),
                ("eq", a.cmp_eq(b), FloatLanes::cmp_eq(p, q)),
            ] {
                same_f(name, m, n);
                same_f("blend", m.blend(a, b), FloatLanes::blend(n, p, q));
            }
            let fused = a.mul_add(b, a).to_array();
            for l in 0..8 {
                let want = x[l].mul_add(y[l], x[l]);
                assert!(
                    fused[l].to_bits() == want.to_bits() || (fused[l].is_nan() && want.is_nan()),
                    "mul_add lane {l}"
                );
            }
            // Integer lanes from finite, in-range floats.
            let clamp = |v: [f32; 8]| {
                v.map(|f| {
                    if f.is_finite() {
                        f.clamp(-1e6, 1e6)
                    } else {
                        1.0
                    }
                })
            };
            let (i, j) = (
                F::from_array(clamp(*x)).fast_trunc_int(),
                F::from_array(clamp(*y)).fast_trunc_int(),
            );
            let (u, w) = (
                FloatLanes::fast_trunc_int(f32x8::new(clamp(*x))),
                FloatLanes::fast_trunc_int(f32x8::new(clamp(*y))),
            );
            let same_i = |what: &str, a: I, b: i32x8| {
                assert_eq!(a.to_array(), i32x8::to_array(b), "{what}");
            };
            same_i("trunc", i, u);
            same_i("iadd", i + j, u + w);
            same_i("isub", i - j, u - w);
            same_i("imul", i * 7, u * 7);
            same_i("and", i & j, u & w);
            same_i("or", i | j, u | w);
            same_i("not", !i, !u);
            same_i("shr", i >> 3, u >> 3);
            same_i("shl", i << 2, u << 2);
            same_i("shr_each", i.shr_each(j), IntLanes::shr_each(u, w));
            same_i("imax", i.max(j), IntLanes::max(u, w));
            same_i("imin", i.min(j), IntLanes::min(u, w));
            for (name, m, n) in [
                ("ilt", i.cmp_lt(j), IntLanes::cmp_lt(u, w)),
                ("igt", i.cmp_gt(j), IntLanes::cmp_gt(u, w)),
                (
                    "ieq",
                    i.cmp_eq(i.max(j)),
                    IntLanes::cmp_eq(u, IntLanes::max(u, w)),
                ),
            ] {
                same_i(name, m, n);
                same_i("iblend", m.blend(i, j), IntLanes::blend(n, u, w));
                assert_eq!(m.move_mask(), IntLanes::move_mask(n), "{name} mask");
                assert_eq!(m.any(), IntLanes::any(n));
            }
            same_f("round_float", i.round_float(), IntLanes::round_float(u));
        }
    }
}
