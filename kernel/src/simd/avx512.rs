//! AVX-512, chosen when the program starts (#16, "AVX-512 where it pays;
//! measure"): 16 lanes in one `__m512` / `__m512i` register, where the
//! AVX2 path drives a [`super::lanes::Pair`] of two 8-lane registers, and
//! the AVX2 path's 8 lanes compiled with the AVX-512 features on, which
//! gives the compiler 32 vector registers instead of 16 (fewer spills of
//! a packet's state; the same instructions otherwise).
//!
//! Soundness as in `avx2`: the lanes and gathers are private to this
//! module, and the only way in is an [`Avx512`] token, which only
//! [`Avx512::detect`] makes, after checking the CPU for AVX-512 F, DQ, BW
//! and VL besides AVX2 and FMA (so the AVX2 lanes it also runs are sound
//! under it). Every method is `#[inline(always)]`, inlined into
//! [`march_avx512`], which is compiled with those features.
//!
//! The methods compute what the AVX2 lanes compute, lane for lane:
//! compares give all-ones or zero lanes (`vpmovm2d` of the compare's
//! mask), a blend selects by each lane's sign bit as `blendv` does
//! (`vpmovd2m`), `max`/`min` keep `wide`'s NaN rule, `floor` rounds
//! toward −∞ and truncation gives the same integer indefinite; FMA fuses
//! as the AVX2 path's. So the two paths give the same bits (tests: every
//! lane operation against the AVX2 lanes half by half below; whole frames
//! in `tests/simd.rs`).
use super::avx2::{F as F8, I as I8};
use super::lanes::{FloatLanes, IntLanes, MAX_LANES};
use super::{Counts, Ctx, Gather};
use crate::march::RaySetup;
use crate::Rgba;
use core::arch::x86_64::*;
use core::ops::{Add, BitAnd, BitAndAssign, BitOr, Div, Mul, Not, Shl, Shr, Sub};

/// Proof that this CPU has AVX-512 F, DQ, BW, VL, AVX2 and FMA: made only
/// by [`Avx512::detect`].
#[derive(Clone, Copy, Debug)]
pub struct Avx512(());

impl Avx512 {
    /// The token, when this CPU has what the path uses.
    pub fn detect() -> Option<Avx512> {
        (is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512dq")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512vl")
            && is_x86_feature_detected!("avx2")
            && is_x86_feature_detected!("fma"))
        .then_some(Avx512(()))
    }
}

impl super::Token for Avx512 {
    /// Marches one packet with lanes `FL`, `IL` (this module's 16-lane
    /// registers, or the AVX2 module's 8-lane ones) and gathers `G`, in
    /// code compiled for AVX-512.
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
        // Safety: an Avx512 exists only where detect() found every
        // feature march_avx512 is compiled with.
        unsafe { march_avx512::<FL, IL, G, UNIT, PRE, W16>(c, rays) }
    }
}

/// The kernel compiled for AVX-512 (and AVX2 + FMA, which the 8-lane
/// packets use).
#[target_feature(enable = "avx2,fma,avx512f,avx512dq,avx512bw,avx512vl")]
fn march_avx512<FL, IL, G, const UNIT: bool, const PRE: bool, const W16: bool>(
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

/// Hardware gathers of 16 lanes (`vpgatherdd zmm`). The 8-lane packets
/// of this path use the AVX2 module's.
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
        // Safety: the caller guarantees every lane's 4 bytes are in `data`.
        I(unsafe { _mm512_i32gather_epi32::<1>(idx.0, data.as_ptr() as *const i32) })
    }

    #[inline(always)]
    unsafe fn i32s(table: &[i32], idx: I) -> I {
        debug_assert!(idx
            .to_array()
            .iter()
            .all(|&i| i >= 0 && (i as usize) < table.len()));
        // Safety: the caller guarantees every lane indexes `table`.
        I(unsafe { _mm512_i32gather_epi32::<4>(idx.0, table.as_ptr()) })
    }
}

/// 16 f32 lanes in one AVX-512 register (private: see the module's safety).
#[derive(Clone, Copy, Debug)]
pub struct F(__m512);
/// 16 i32 lanes in one AVX-512 register.
#[derive(Clone, Copy, Debug)]
pub struct I(__m512i);

// Safety of every `unsafe` block below: F and I are made only inside the
// kernel that an Avx512 token runs (the token comes only from
// `Avx512::detect`, which checked the CPU), so the CPU has every feature
// used. The intrinsics are register operations, except the unaligned
// loads and stores of `from_array`, `to_array`, `from_slice` and `write`,
// which touch exactly 16 lanes of an array of 16 (or a slice checked to
// hold 16), and the 32-byte table loads of `rgba2` (its contract).
binop!(F, Add, add, _mm512_add_ps);
binop!(F, Sub, sub, _mm512_sub_ps);
binop!(F, Mul, mul, _mm512_mul_ps);
binop!(F, Div, div, _mm512_div_ps);
binop!(F, BitAnd, bitand, _mm512_and_ps);
binop!(I, Add, add, _mm512_add_epi32);
binop!(I, Sub, sub, _mm512_sub_epi32);
binop!(I, BitAnd, bitand, _mm512_and_si512);
binop!(I, BitOr, bitor, _mm512_or_si512);

impl Mul<i32> for I {
    type Output = I;
    #[inline(always)]
    fn mul(self, o: i32) -> I {
        I(unsafe { _mm512_mullo_epi32(self.0, _mm512_set1_epi32(o)) })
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
        I(unsafe { _mm512_xor_si512(self.0, _mm512_set1_epi32(-1)) })
    }
}
impl Shr<i32> for I {
    type Output = I;
    /// Arithmetic shift of every lane by the same count, as `wide`.
    #[inline(always)]
    fn shr(self, n: i32) -> I {
        I(unsafe { _mm512_sra_epi32(self.0, _mm_set_epi64x(0, n as i64)) })
    }
}
impl Shl<i32> for I {
    type Output = I;
    #[inline(always)]
    fn shl(self, n: i32) -> I {
        I(unsafe { _mm512_sll_epi32(self.0, _mm_set_epi64x(0, n as i64)) })
    }
}

/// A compare's mask as lanes of all ones or zero.
#[inline(always)]
fn lanes_of(k: __mmask16) -> __m512i {
    unsafe { _mm512_movm_epi32(k) }
}

/// The lanes whose sign bit is set (what `blendv` and `movemask` read).
#[inline(always)]
fn sign_mask(v: __m512i) -> __mmask16 {
    unsafe { _mm512_movepi32_mask(v) }
}

impl F {
    #[cfg(test)]
    #[inline(always)]
    fn from_array(v: [f32; 16]) -> F {
        F(unsafe { _mm512_loadu_ps(v.as_ptr()) })
    }
    #[cfg(test)]
    #[inline(always)]
    fn to_array(self) -> [f32; 16] {
        let mut v = [0f32; 16];
        unsafe { _mm512_storeu_ps(v.as_mut_ptr(), self.0) };
        v
    }
    /// The low and high 8 lanes as AVX2 lanes.
    #[cfg(test)]
    #[inline(always)]
    fn halves(self) -> (F8, F8) {
        unsafe {
            (
                F8(_mm512_castps512_ps256(self.0)),
                F8(_mm512_extractf32x8_ps::<1>(self.0)),
            )
        }
    }
    /// 16 lanes from two sets of 8.
    #[inline(always)]
    fn join(lo: F8, hi: F8) -> F {
        F(unsafe { _mm512_insertf32x8::<1>(_mm512_castps256_ps512(lo.0), hi.0) })
    }
}

impl I {
    #[cfg(test)]
    #[inline(always)]
    fn from_array(v: [i32; 16]) -> I {
        I(unsafe { _mm512_loadu_si512(v.as_ptr() as *const __m512i) })
    }
    #[inline(always)]
    fn to_array(self) -> [i32; 16] {
        let mut v = [0i32; 16];
        unsafe { _mm512_storeu_si512(v.as_mut_ptr() as *mut __m512i, self.0) };
        v
    }
    /// The low and high 8 lanes as AVX2 lanes.
    #[inline(always)]
    fn halves(self) -> (I8, I8) {
        unsafe {
            (
                I8(_mm512_castsi512_si256(self.0)),
                I8(_mm512_extracti64x4_epi64::<1>(self.0)),
            )
        }
    }
}

impl FloatLanes for F {
    type I = I;
    const N: usize = 16;
    #[inline(always)]
    fn splat(v: f32) -> F {
        F(unsafe { _mm512_set1_ps(v) })
    }
    #[inline(always)]
    fn from_slice(v: &[f32]) -> F {
        assert!(v.len() >= 16);
        // Safety: 16 floats are readable (checked above).
        F(unsafe { _mm512_loadu_ps(v.as_ptr()) })
    }
    #[inline(always)]
    fn write(self, out: &mut [f32]) {
        assert!(out.len() >= 16);
        // Safety: 16 floats are writable (checked above).
        unsafe { _mm512_storeu_ps(out.as_mut_ptr(), self.0) };
    }
    #[inline(always)]
    fn mul_add(self, m: F, a: F) -> F {
        F(unsafe { _mm512_fmadd_ps(self.0, m.0, a.0) })
    }
    #[inline(always)]
    fn max(self, o: F) -> F {
        // As wide (and the AVX2 lanes): maxps returns its second operand
        // when either is NaN, so a NaN `o` is replaced by self.
        unsafe {
            let nan = _mm512_cmp_ps_mask::<_CMP_UNORD_Q>(o.0, o.0);
            F(_mm512_mask_blend_ps(
                nan,
                _mm512_max_ps(self.0, o.0),
                self.0,
            ))
        }
    }
    #[inline(always)]
    fn min(self, o: F) -> F {
        unsafe {
            let nan = _mm512_cmp_ps_mask::<_CMP_UNORD_Q>(o.0, o.0);
            F(_mm512_mask_blend_ps(
                nan,
                _mm512_min_ps(self.0, o.0),
                self.0,
            ))
        }
    }
    #[inline(always)]
    fn floor(self) -> F {
        F(
            unsafe {
                _mm512_roundscale_ps::<{ _MM_FROUND_NO_EXC | _MM_FROUND_TO_NEG_INF }>(self.0)
            },
        )
    }
    #[inline(always)]
    fn sqrt(self) -> F {
        F(unsafe { _mm512_sqrt_ps(self.0) })
    }
    #[inline(always)]
    fn abs(self) -> F {
        self & <I as IntLanes>::splat(i32::MAX).to_bits()
    }
    #[inline(always)]
    fn cmp_lt(self, o: F) -> F {
        F(unsafe { _mm512_castsi512_ps(lanes_of(_mm512_cmp_ps_mask::<_CMP_LT_OQ>(self.0, o.0))) })
    }
    #[inline(always)]
    fn cmp_gt(self, o: F) -> F {
        F(unsafe { _mm512_castsi512_ps(lanes_of(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(self.0, o.0))) })
    }
    #[inline(always)]
    fn cmp_ge(self, o: F) -> F {
        F(unsafe { _mm512_castsi512_ps(lanes_of(_mm512_cmp_ps_mask::<_CMP_GE_OQ>(self.0, o.0))) })
    }
    #[inline(always)]
    fn cmp_eq(self, o: F) -> F {
        F(unsafe { _mm512_castsi512_ps(lanes_of(_mm512_cmp_ps_mask::<_CMP_EQ_OQ>(self.0, o.0))) })
    }
    #[inline(always)]
    fn blend(self, t: F, f: F) -> F {
        // By each lane's sign bit, as blendv.
        F(unsafe { _mm512_mask_blend_ps(sign_mask(_mm512_castps_si512(self.0)), f.0, t.0) })
    }
    #[inline(always)]
    fn fast_trunc_int(self) -> I {
        I(unsafe { _mm512_cvttps_epi32(self.0) })
    }
    #[inline(always)]
    fn to_bits(self) -> I {
        I(unsafe { _mm512_castps_si512(self.0) })
    }
    #[inline(always)]
    unsafe fn rgba2(table: &[[f32; 4]], idx: I) -> [[F; 4]; 2] {
        // Each half by the AVX2 lookup (a 32-byte load per lane and a
        // transpose), the halves joined.
        let (lo, hi) = idx.halves();
        // Safety: the caller's contract, half by half; the CPU has AVX2.
        let (a, b) = unsafe { (F8::rgba2(table, lo), F8::rgba2(table, hi)) };
        // Written out: a closure would be a function of its own, compiled
        // without this path's target features (`super::each3`).
        [
            [
                F::join(a[0][0], b[0][0]),
                F::join(a[0][1], b[0][1]),
                F::join(a[0][2], b[0][2]),
                F::join(a[0][3], b[0][3]),
            ],
            [
                F::join(a[1][0], b[1][0]),
                F::join(a[1][1], b[1][1]),
                F::join(a[1][2], b[1][2]),
                F::join(a[1][3], b[1][3]),
            ],
        ]
    }
}

impl IntLanes for I {
    type F = F;
    #[inline(always)]
    fn splat(v: i32) -> I {
        I(unsafe { _mm512_set1_epi32(v) })
    }
    #[inline(always)]
    fn from_slice(v: &[i32]) -> I {
        assert!(v.len() >= 16);
        // Safety: 16 integers are readable (checked above).
        I(unsafe { _mm512_loadu_si512(v.as_ptr() as *const __m512i) })
    }
    #[inline(always)]
    fn write(self, out: &mut [i32]) {
        assert!(out.len() >= 16);
        // Safety: 16 integers are writable (checked above).
        unsafe { _mm512_storeu_si512(out.as_mut_ptr() as *mut __m512i, self.0) };
    }
    #[inline(always)]
    fn max(self, o: I) -> I {
        I(unsafe { _mm512_max_epi32(self.0, o.0) })
    }
    #[inline(always)]
    fn min(self, o: I) -> I {
        I(unsafe { _mm512_min_epi32(self.0, o.0) })
    }
    #[inline(always)]
    fn cmp_lt(self, o: I) -> I {
        I(lanes_of(unsafe { _mm512_cmplt_epi32_mask(self.0, o.0) }))
    }
    #[inline(always)]
    fn cmp_gt(self, o: I) -> I {
        I(lanes_of(unsafe { _mm512_cmpgt_epi32_mask(self.0, o.0) }))
    }
    #[inline(always)]
    fn cmp_eq(self, o: I) -> I {
        I(lanes_of(unsafe { _mm512_cmpeq_epi32_mask(self.0, o.0) }))
    }
    #[inline(always)]
    fn blend(self, t: I, f: I) -> I {
        // By each lane's sign bit: the AVX2 lanes' byte blend sees only
        // all-ones or zero lanes in the kernel, where the two agree.
        I(unsafe { _mm512_mask_blend_epi32(sign_mask(self.0), f.0, t.0) })
    }
    #[inline(always)]
    fn shr_each(self, n: I) -> I {
        // Counts mod 32, as `wide`.
        I(unsafe { _mm512_srav_epi32(self.0, _mm512_and_si512(n.0, _mm512_set1_epi32(31))) })
    }
    #[inline(always)]
    fn move_mask(self) -> u32 {
        sign_mask(self.0) as u32
    }
    #[inline(always)]
    fn round_float(self) -> F {
        F(unsafe { _mm512_cvtepi32_ps(self.0) })
    }
    #[inline(always)]
    fn to_bits(self) -> F {
        F(unsafe { _mm512_castsi512_ps(self.0) })
    }
}

#[cfg(test)]
mod tests {
    //! Every lane operation against the AVX2 lanes on each half, bit for
    //! bit (those are tested against `wide` in `avx2`), on values that
    //! include NaN, ±∞, ±0 and halves.
    use super::*;

    fn floats() -> Vec<[f32; 16]> {
        super::super::lanes::test_floats::<16>()
    }

    fn f8_array(v: F8) -> [f32; 8] {
        let mut a = [0f32; 8];
        v.write(&mut a);
        a
    }

    fn i8_array(v: I8) -> [i32; 8] {
        let mut a = [0i32; 8];
        v.write(&mut a);
        a
    }

    /// `a` (16 lanes) equals `lo` then `hi` (8 each), NaNs as NaNs.
    fn same_f(what: &str, a: F, lo: F8, hi: F8) {
        let a = a.to_array();
        let b: Vec<f32> = f8_array(lo).into_iter().chain(f8_array(hi)).collect();
        for l in 0..16 {
            assert!(
                a[l].to_bits() == b[l].to_bits() || (a[l].is_nan() && b[l].is_nan()),
                "{what}: lane {l}: avx512 {} avx2 {}",
                a[l],
                b[l]
            );
        }
    }

    fn same_i(what: &str, a: I, lo: I8, hi: I8) {
        let b: Vec<i32> = i8_array(lo).into_iter().chain(i8_array(hi)).collect();
        assert_eq!(a.to_array().to_vec(), b, "{what}");
    }

    #[test]
    fn lanes_match_avx2_half_by_half() {
        if Avx512::detect().is_none() {
            eprintln!("no AVX-512 on this CPU: nothing to compare");
            return;
        }
        // The AVX2 lanes are sound here: detect() checked AVX2 and FMA.
        let fs = floats();
        for (x, y) in fs.iter().zip(fs.iter().skip(1)) {
            let (a, b) = (F::from_array(*x), F::from_array(*y));
            let ((a0, a1), (b0, b1)) = (a.halves(), b.halves());
            same_f("add", a + b, a0 + b0, a1 + b1);
            same_f("sub", a - b, a0 - b0, a1 - b1);
            same_f("mul", a * b, a0 * b0, a1 * b1);
            same_f("div", a / b, a0 / b0, a1 / b1);
            same_f(
                "mul_add",
                a.mul_add(b, a),
                a0.mul_add(b0, a0),
                a1.mul_add(b1, a1),
            );
            same_f("max", a.max(b), a0.max(b0), a1.max(b1));
            same_f("min", a.min(b), a0.min(b0), a1.min(b1));
            same_f("floor", a.floor(), a0.floor(), a1.floor());
            same_f("sqrt", a.sqrt(), a0.sqrt(), a1.sqrt());
            same_f("abs", a.abs(), a0.abs(), a1.abs());
            for (name, m, m0, m1) in [
                ("lt", a.cmp_lt(b), a0.cmp_lt(b0), a1.cmp_lt(b1)),
                ("gt", a.cmp_gt(b), a0.cmp_gt(b0), a1.cmp_gt(b1)),
                ("ge", a.cmp_ge(b), a0.cmp_ge(b0), a1.cmp_ge(b1)),
                ("eq", a.cmp_eq(b), a0.cmp_eq(b0), a1.cmp_eq(b1)),
            ] {
                same_f(name, m, m0, m1);
                same_f("blend", m.blend(a, b), m0.blend(a0, b0), m1.blend(a1, b1));
                let k = m.to_bits().move_mask();
                let k8 = m0.to_bits().move_mask() | m1.to_bits().move_mask() << 8;
                assert_eq!(k, k8, "{name} mask");
            }
            // Integer lanes from finite, in-range floats.
            let clamp = |v: [f32; 16]| {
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
            let ((i0, i1), (j0, j1)) = (i.halves(), j.halves());
            // The truncation of out-of-range values too (integer indefinite).
            let (t, (t0, t1)) = (a.fast_trunc_int(), a.halves());
            same_i("trunc", t, t0.fast_trunc_int(), t1.fast_trunc_int());
            same_i("iadd", i + j, i0 + j0, i1 + j1);
            same_i("isub", i - j, i0 - j0, i1 - j1);
            same_i("imul", i * 7, i0 * 7, i1 * 7);
            same_i("and", i & j, i0 & j0, i1 & j1);
            same_i("or", i | j, i0 | j0, i1 | j1);
            same_i("not", !i, !i0, !i1);
            same_i("shr", i >> 3, i0 >> 3, i1 >> 3);
            same_i("shl", i << 2, i0 << 2, i1 << 2);
            same_i("shr_each", i.shr_each(j), i0.shr_each(j0), i1.shr_each(j1));
            same_i("imax", i.max(j), i0.max(j0), i1.max(j1));
            same_i("imin", i.min(j), i0.min(j0), i1.min(j1));
            for (name, m, m0, m1) in [
                ("ilt", i.cmp_lt(j), i0.cmp_lt(j0), i1.cmp_lt(j1)),
                ("igt", i.cmp_gt(j), i0.cmp_gt(j0), i1.cmp_gt(j1)),
                (
                    "ieq",
                    i.cmp_eq(i.max(j)),
                    i0.cmp_eq(i0.max(j0)),
                    i1.cmp_eq(i1.max(j1)),
                ),
            ] {
                same_i(name, m, m0, m1);
                same_i("iblend", m.blend(i, j), m0.blend(i0, j0), m1.blend(i1, j1));
                assert_eq!(
                    m.move_mask(),
                    m0.move_mask() | m1.move_mask() << 8,
                    "{name} mask"
                );
            }
            same_f(
                "round_float",
                i.round_float(),
                i0.round_float(),
                i1.round_float(),
            );
            // Loads, stores, splats and the all-lanes test.
            let mut back = [0f32; 16];
            F::from_slice(x).write(&mut back);
            assert_eq!(back.map(f32::to_bits), x.map(f32::to_bits));
            let iv = i.to_array();
            let mut ib = [0i32; 16];
            I::from_slice(&iv).write(&mut ib);
            assert_eq!(ib, iv);
            let sp = <F as FloatLanes>::splat(x[3]).to_array();
            assert_eq!(sp.map(f32::to_bits), [x[3].to_bits(); 16]);
            assert_eq!(<I as IntLanes>::splat(iv[5]).to_array(), [iv[5]; 16]);
            let ones = <I as IntLanes>::splat(-1);
            assert!(ones.all() && ones.any());
            let mut one_off = [-1i32; 16];
            one_off[(iv[0].unsigned_abs() % 16) as usize] = 0;
            assert!(!I::from_array(one_off).all() && I::from_array(one_off).any());
            assert!(!<I as IntLanes>::splat(0).any());
        }
    }

    /// The r,g,b,a lookup puts channel c of lane l where the AVX2 lookup
    /// of its half does; the hardware gathers fetch what scalar reads do.
    #[test]
    fn rgba_lookup_and_gathers_match() {
        if Avx512::detect().is_none() {
            eprintln!("no AVX-512 on this CPU: nothing to compare");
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
        let ix = [
            3, 250, 0, 17, 254, 128, 64, 9, 1, 2, 200, 77, 33, 254, 5, 100,
        ];
        let idx = I::from_array(ix);
        let a = unsafe { F::rgba2(&table, idx) };
        for e in 0..2 {
            for c in 0..4 {
                let v = a[e][c].to_array();
                for l in 0..16 {
                    assert_eq!(
                        v[l],
                        table[ix[l] as usize + e][c],
                        "entry {e} channel {c} lane {l}"
                    );
                }
            }
        }
        let data: Vec<u8> = (0..600u32).map(|i| (i * 7 % 251) as u8).collect();
        let at = [
            0, 1, 2, 3, 596, 100, 37, 255, 256, 511, 7, 8, 9, 400, 300, 12,
        ];
        let w = unsafe { Gathers::bytes4(&data, I::from_array(at)) }.to_array();
        let words: Vec<i32> = (0..600).map(|i| i * 3 - 50).collect();
        let t = unsafe { Gathers::i32s(&words, I::from_array(at)) }.to_array();
        for l in 0..16 {
            let i = at[l] as usize;
            assert_eq!(
                w[l],
                i32::from_le_bytes(data[i..i + 4].try_into().unwrap()),
                "lane {l}"
            );
            assert_eq!(t[l], words[i], "lane {l}");
        }
    }
}
