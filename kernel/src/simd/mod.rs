//! The SIMD path: packets of 8 rays in f32x8 lanes over bricked storage,
//! with per-lane early termination and empty-space skipping.
//!
//! Same scene model and sample positions as [`crate::march`] (the fast
//! scalar path it is tested against): every lane walks its own ray's
//! global sample lattice with its own counter k, from the first to the
//! last sample its [`crate::domain::Domain`] owns, so a packet never
//! wastes a lane on samples another rank owns; the packet ends when every
//! lane has left its range or terminated. Positions and cell fractions use
//! exactly the scalar path's operations (no fused multiply-add), so both
//! paths — and the ranks of a Kd split — agree on which sample is where.
//! Interpolation, the transfer-function lookup, gradients and compositing
//! use FMA where the build has it, which is why SIMD and scalar differ by
//! rounding ([`crate::simd`] tests, `SIMD_TOL`).
//!
//! Per sample a packet does: position → cell → brick (one gather in the
//! brick-offset table; −1 marks a brick empty-space skipping passes over)
//! → four row gathers (x−1 … x+2 at y, y+1 and z, z+1) → trilinear value →
//! opacity (two table gathers) → if any lane is visible: colour (six
//! gathers), eight more row gathers for the y and z central differences
//! (the x difference comes from the value rows), Phong, front-to-back
//! compositing. Gradients are on the fly: the differences of the trilinear
//! field, interpolated from corner differences, which is the reference's
//! central difference of the trilinear field in fewer operations (see
//! ARCHITECTURE.md for why not a precomputed gradient volume).
//!
//! The gathers live in one file per instruction set: [`avx2`] (hardware
//! gathers, built with `-C target-cpu=x86-64-v3`) and [`portable`]
//! (scalar loads, any x86-64). [`render`] picks the best one compiled in.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
pub mod avx2;
pub mod portable;

use crate::bricks::{Blocks, BrickGeom, Bricks, Gradients, APRON_LO};
use crate::march::{setup_ray, RaySetup};
use crate::reference::{PixelSet, Scene};
use crate::shade::{AMBIENT, DIFFUSE, GRAD_EPS, SPECULAR};
use crate::{KernelError, Result, Rgba};
use wide::{f32x8, i32x8, CmpEq, CmpGe, CmpGt, CmpLt};

/// Lanes per packet.
pub const LANES: usize = 8;
/// Packet footprint on screen: 4 columns × 2 rows, so the 8 rays stay
/// close in the volume and share cache lines.
pub const PACKET_W: u32 = 4;
/// See [`PACKET_W`].
pub const PACKET_H: u32 = 2;

/// Lane gathers, one implementation per instruction set.
pub trait Gather: Copy + Send + Sync {
    /// Name reported in stats.
    const NAME: &'static str;
    /// Little-endian u32 of `data[i..i+4]` for each lane's i.
    ///
    /// # Safety
    /// Every lane must satisfy 0 ≤ i and i + 4 ≤ data.len().
    unsafe fn bytes4(data: &[u8], idx: i32x8) -> i32x8;
    /// `table[i]` per lane.
    ///
    /// # Safety
    /// Every lane must satisfy 0 ≤ i < table.len().
    unsafe fn f32s(table: &[f32], idx: i32x8) -> f32x8;
    /// `table[i]` per lane.
    ///
    /// # Safety
    /// Every lane must satisfy 0 ≤ i < table.len().
    unsafe fn i32s(table: &[i32], idx: i32x8) -> i32x8;
}

/// The gather implementation this build uses by default.
pub fn best() -> &'static str {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    return avx2::Avx2::NAME;
    #[allow(unreachable_code)]
    portable::Portable::NAME
}

/// Which gathers to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// The best this build has.
    Best,
    /// Scalar loads (for testing the AVX2 build against itself).
    Portable,
}

/// Samples counted by a render.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Ray samples walked (what every path counts; skipping does not
    /// change it).
    pub samples: u64,
    /// Samples that were interpolated (not in a skipped brick).
    pub evaluated: u64,
}

impl std::ops::Add for Counts {
    type Output = Counts;
    fn add(self, o: Counts) -> Counts {
        Counts {
            samples: self.samples + o.samples,
            evaluated: self.evaluated + o.evaluated,
        }
    }
}

/// What the SIMD path samples: bricks (layout 1 rank files, or a volume
/// bricked in memory) or a linear lattice seen as blocks. The kernel is
/// the same; only the block table, the row and plane strides and the
/// offset of a cell inside its block differ.
#[derive(Clone, Copy, Debug)]
pub enum Source<'a> {
    Bricks(Bricks<'a>),
    Linear(&'a Blocks<'a>),
    /// Value and precomputed gradient packed per sample (4× the memory):
    /// the measured alternative to on-the-fly gradients.
    Precomputed(&'a Gradients),
}

impl Source<'_> {
    fn geom(&self) -> BrickGeom {
        match self {
            Source::Bricks(b) => b.geom,
            Source::Linear(b) => b.geom,
            Source::Precomputed(b) => b.geom,
        }
    }
}

/// Frame constants of the SIMD path.
struct Ctx<'a> {
    data: &'a [u8],
    /// Packed value + gradient words ([`Source::Precomputed`] only).
    packed: &'a [i32],
    offsets: Vec<i32>,
    /// Planar classified table: r, g, b, a, 257 entries each.
    tf: [Vec<f32>; 4],
    origin: [i32; 3],
    shift: [i32; 3],
    rmask: [i32; 3],
    inv_stride: [f32; 3],
    hi: [f32; 3],
    gscale: [f32; 3],
    bshift: i32,
    emask: i32,
    nbm1: [i32; 3],
    nb: [i32; 3],
    sy: i32,
    sz: i32,
    /// Offset of cell (0,0,0) of a block from the block's offset.
    c0: i32,
    /// Bounds that keep every gather inside `data` whatever the lanes
    /// compute (memory safety does not rest on the geometry being right).
    base_lo: i32,
    base_hi: i32,
    ert: f32,
    shading: bool,
}

impl<'a> Ctx<'a> {
    fn new(scene: &Scene, src: &Source<'a>, skip: bool) -> Result<Self> {
        let d = &scene.lattice.desc;
        let g = src.geom();
        if g.desc != *d {
            return Err(KernelError::BadParam(format!(
                "samples {:?} are not the scene's lattice {:?}",
                g.desc, d
            )));
        }
        if d.stride.iter().any(|&s| s.count_ones() != 1 || s > 1 << 20) {
            return Err(KernelError::BadParam(format!(
                "the SIMD path needs power-of-two strides, got {:?} (use --path scalar)",
                d.stride
            )));
        }
        // The loads below are unchecked; these are the lengths they rely on
        // (issue #15: no safe call may reach them with a bad index).
        if scene.tf32.len() < 256 {
            return Err(KernelError::BadParam(format!(
                "classified table has {} entries, the SIMD path reads 256 (0..=255)",
                scene.tf32.len()
            )));
        }
        let tf: [Vec<f32>; 4] = [0, 1, 2, 3].map(|c| scene.tf32.iter().map(|e| e[c]).collect());
        let (dy, dz) = (d.dims[0] as i32, (d.dims[0] * d.dims[1]) as i32);
        let (data, packed, offsets, sy, sz, c0): (&[u8], &[i32], _, _, _, _) = match src {
            Source::Bricks(b) => {
                let s = g.side() as i32;
                (
                    b.data,
                    &[],
                    b.offsets(&tf[3], skip),
                    s,
                    s * s,
                    1 + s + s * s,
                )
            }
            Source::Linear(b) => (b.lat.data, &[], b.offsets(&tf[3], skip), dy, dz, 0),
            Source::Precomputed(b) => (&[], &b.packed, b.offsets(&tf[3], skip), dy, dz, 0),
        };
        // Block indices are clamped to [0, nb) per axis, so the table must
        // hold one entry per block (its min/max are public fields).
        if offsets.len() != g.count() {
            return Err(KernelError::BadParam(format!(
                "block table has {} entries for {} blocks",
                offsets.len(),
                g.count()
            )));
        }
        // Sample indices are clamped to [base_lo, base_hi], derived from
        // this length, so any data length is safe; i32 must hold it.
        if data.len().max(packed.len()) > i32::MAX as usize {
            return Err(KernelError::BadParam(format!(
                "{} samples are more than the SIMD path's i32 indices address",
                data.len().max(packed.len())
            )));
        }
        let len = data.len().max(packed.len()) as i32;
        let base_lo = 1 + sz;
        let base_hi = len - 3 - sy - 2 * sz;
        if base_hi < base_lo {
            return Err(KernelError::BadParam(format!(
                "lattice {:?} is too small for the SIMD path",
                d.dims
            )));
        }
        Ok(Ctx {
            data,
            packed,
            offsets,
            tf,
            c0,
            base_lo,
            base_hi,
            origin: d.origin.map(|v| v as i32),
            shift: d.stride.map(|v| v.trailing_zeros() as i32),
            rmask: d.stride.map(|v| v as i32 - 1),
            inv_stride: d.stride.map(|v| 1.0 / v as f32),
            hi: scene.cells.map(|c| c as f32),
            gscale: [0, 1, 2].map(|a| (1.0 / (2.0 * d.stride[a] as f64 * scene.spacing[a])) as f32),
            bshift: g.shift() as i32,
            emask: g.edge as i32 - 1,
            nbm1: g.nb.map(|v| v as i32 - 1),
            nb: g.nb.map(|v| v as i32),
            sy,
            sz,
            ert: scene.params.ert as f32,
            shading: scene.params.shading,
        })
    }
}

#[inline(always)]
fn lerp(a: f32x8, b: f32x8, t: f32x8) -> f32x8 {
    (b - a).mul_add(t, a)
}

/// Byte `i` of each lane's gathered word, as f32.
#[inline(always)]
fn byte<const I: i32>(w: i32x8) -> f32x8 {
    ((w >> (8 * I)) & i32x8::splat(0xff)).round_float()
}

/// Row value at x + fx from a word holding samples x−1 … x+2.
#[inline(always)]
fn row(w: i32x8, fx: f32x8) -> f32x8 {
    lerp(byte::<1>(w), byte::<2>(w), fx)
}

/// x + fx interpolation of the difference of two rows.
#[inline(always)]
fn row_diff(a: i32x8, b: i32x8, fx: f32x8) -> f32x8 {
    lerp(byte::<1>(a) - byte::<1>(b), byte::<2>(a) - byte::<2>(b), fx)
}

#[inline(always)]
fn fmask(m: i32x8) -> f32x8 {
    bytemuck::cast(m)
}

/// Samples a lane may advance from a skipped brick without missing a
/// sample of the next one: the distance to the brick's exit face in
/// samples, minus a margin of one sample for rounding (positions are
/// within a few ulp of exact, far below a sample), at least 1. The last
/// samples before the exit are then checked one by one, so skipping never
/// jumps over a sample a visible brick owns (the skip on/off tests check
/// identical bytes).
#[inline(always)]
fn brick_jump(
    c: &Ctx,
    b: &[i32x8; 3],
    pos: &[f32x8; 3],
    gd: &[f32x8; 3],
    inv_dk: &[f32x8; 3],
) -> i32x8 {
    let mut m = f32x8::splat(16_777_216.0);
    for a in 0..3 {
        // Brick b spans global [origin + b·E·stride, origin + (b+1)·E·stride);
        // the first and last bricks extend to ∓∞ (clamped positions).
        let span = (c.emask + 1) << c.shift[a];
        let lo = (b[a] * span + i32x8::splat(c.origin[a])).round_float();
        let hi = lo + f32x8::splat(span as f32);
        let lo = fmask(b[a].cmp_eq(i32x8::ZERO)).blend(f32x8::splat(f32::NEG_INFINITY), lo);
        let hi = fmask(b[a].cmp_eq(i32x8::splat(c.nbm1[a]))).blend(f32x8::splat(f32::INFINITY), hi);
        let bound = gd[a].cmp_gt(f32x8::ZERO).blend(hi, lo);
        let d = (bound - pos[a]) * inv_dk[a];
        // Parallel rays never leave through this axis.
        let d = gd[a]
            .cmp_eq(f32x8::ZERO)
            .blend(f32x8::splat(f32::INFINITY), d);
        m = m.min(d);
    }
    let m = m.max(f32x8::ZERO).floor().fast_trunc_int() - i32x8::splat(1);
    m.max(i32x8::splat(1))
}

/// Trilinear interpolation of 8 corner values (x fastest), the same
/// operation order as the row-based path.
#[inline(always)]
fn tri8(v: [f32x8; 8], f: &[f32x8; 3]) -> f32x8 {
    lerp(
        lerp(lerp(v[0], v[1], f[0]), lerp(v[2], v[3], f[0]), f[1]),
        lerp(lerp(v[4], v[5], f[0]), lerp(v[6], v[7], f[0]), f[1]),
        f[2],
    )
}

/// Marches one packet. `UNIT` is true when every stride is 1 (whole
/// volumes, i = 0), which drops the lattice arithmetic.
#[inline(always)]
fn march_packet<G: Gather, const UNIT: bool, const PRE: bool>(
    c: &Ctx,
    rays: &[Option<RaySetup>; LANES],
) -> ([Rgba; LANES], Counts) {
    // -- lane setup: inactive lanes sit at the origin with k = k1 = 0.
    let mut g0 = [[0f32; LANES]; 3];
    let mut gd = [[0f32; LANES]; 3];
    let mut eye = [[0f32; LANES]; 3];
    let (mut step, mut k, mut k1, mut k0) = ([0f32; LANES], [0i32; LANES], [0i32; LANES], 0i64);
    for (l, r) in rays.iter().enumerate() {
        if let Some(r) = r {
            for a in 0..3 {
                g0[a][l] = r.rs.g0[a];
                gd[a][l] = r.rs.gd[a];
                eye[a][l] = r.to_eye[a];
            }
            step[l] = r.rs.step;
            k[l] = r.k0 as i32;
            k1[l] = r.k1 as i32;
            k0 += r.k0 as i64;
        }
    }
    let g0 = g0.map(f32x8::new);
    let gd = gd.map(f32x8::new);
    let eye = eye.map(f32x8::new);
    let step = f32x8::new(step);
    // Samples per unit of global coordinate along each axis (±inf when
    // the ray is parallel to the axis).
    let inv_dk = [0, 1, 2].map(|a| f32x8::ONE / (step * gd[a]));
    let k1 = i32x8::new(k1);
    let mut k = i32x8::new(k);
    let mut active = k.cmp_lt(k1);
    let mut acc = [f32x8::ZERO; 4];
    let mut evaluated = 0u64;
    let (zero, one, half) = (f32x8::ZERO, f32x8::ONE, f32x8::splat(0.5));
    let ert = f32x8::splat(c.ert);
    let c0 = c.c0;
    let (sy, sz) = (c.sy, c.sz);
    let eps2 = f32x8::splat((GRAD_EPS * GRAD_EPS) as f32);
    let (amb, dif, spc) = (
        f32x8::splat(AMBIENT as f32),
        f32x8::splat(DIFFUSE as f32),
        f32x8::splat(SPECULAR as f32),
    );
    debug_assert_eq!(APRON_LO, 1);
    let (mut prev_bidx, mut prev_off) = (i32x8::splat(-1), i32x8::ZERO);
    while active.any() {
        // -- position: the scalar path's expression, operation for
        //    operation (RaySamplesF32::pos), so ownership agrees.
        let s = (k.round_float() + half) * step;
        let mut n = [i32x8::ZERO; 3];
        let mut f = [f32x8::ZERO; 3];
        let mut pos = [f32x8::ZERO; 3];
        for a in 0..3 {
            pos[a] = g0[a] + s * gd[a];
            let p = pos[a].max(zero).min(f32x8::splat(c.hi[a]));
            let fl = p.floor();
            let gf = p - fl;
            let d = fl.fast_trunc_int() - i32x8::splat(c.origin[a]);
            if UNIT {
                n[a] = d;
                f[a] = gf;
            } else {
                // locate_f32: n = d div stride, f = (d mod stride + gf)/stride.
                n[a] = d >> c.shift[a];
                let r = d & i32x8::splat(c.rmask[a]);
                f[a] = (r.round_float() + gf) * f32x8::splat(c.inv_stride[a]);
            }
        }
        // -- brick: offset table, −1 = skipped.
        let b = [0, 1, 2].map(|a| {
            (n[a] >> c.bshift)
                .max(i32x8::ZERO)
                .min(i32x8::splat(c.nbm1[a]))
        });
        let bidx = b[0] + (b[1] + b[2] * c.nb[1]) * c.nb[0];
        // Consecutive samples mostly stay in their block (16-64 cells):
        // gather the table only when some lane moved to another block.
        if bidx.cmp_eq(prev_bidx).move_mask() != 0xff {
            // Safety: each b[a] is clamped to [0, nb[a]), so bidx < count,
            // and Ctx::new checked the table has count entries.
            prev_off = unsafe { G::i32s(&c.offsets, bidx) };
            prev_bidx = bidx;
        }
        let off = prev_off;
        let live = active & off.cmp_gt(i32x8::splat(-1));
        let live_bits = live.move_mask();
        // Lanes in skipped bricks jump to just before the brick's exit.
        let mut adv = active & i32x8::splat(1);
        let empty = active & !live;
        if empty.any() {
            adv = empty.blend(brick_jump(c, &b, &pos, &gd, &inv_dk), adv);
        }
        if live_bits != 0 {
            evaluated += live_bits.count_ones() as u64;
            let em = i32x8::splat(c.emask);
            let local = (n[0] & em) + (n[1] & em) * sy + (n[2] & em) * sz;
            // Dead lanes read a valid cell; the clamp is a no-op for live
            // lanes (their cell is inside the padded lattice or brick).
            let base = live
                .blend(off + local + i32x8::splat(c0), i32x8::splat(c.base_lo))
                .max(i32x8::splat(c.base_lo))
                .min(i32x8::splat(c.base_hi));
            // Safety (all gathers below): the lowest byte read is
            // base − 1 − sz ≥ 0 and the highest base + 2 + sy + 2·sz
            // < data.len(), by the clamp above.
            let r0 = base - i32x8::splat(1);
            // PRE: the 8 corners' packed words (value + gradient); else
            // the 4 rows x−1 … x+2 at (y, y+1) × (z, z+1).
            let mut corners = [i32x8::ZERO; 8];
            let (mut w00, mut w10, mut w01, mut w11) =
                (i32x8::ZERO, i32x8::ZERO, i32x8::ZERO, i32x8::ZERO);
            let v = if PRE {
                let offs = [0, 1, sy, sy + 1, sz, sz + 1, sy + sz, sy + sz + 1];
                // Safety: base + sy + sz + 1 < packed.len() by the clamp.
                corners = offs.map(|o| unsafe { G::i32s(c.packed, base + i32x8::splat(o)) });
                tri8(corners.map(|w| (w & i32x8::splat(0xff)).round_float()), &f)
            } else {
                // Safety: r0 is clamped to [base_lo, base_hi] (above), and
                // Ctx::new sets base_lo = 1 + sz, base_hi = len − 3 − sy − 2sz
                // from this data's length, so r0 + sy + sz + 3 < len.
                unsafe {
                    w00 = G::bytes4(c.data, r0);
                    w10 = G::bytes4(c.data, r0 + i32x8::splat(sy));
                    w01 = G::bytes4(c.data, r0 + i32x8::splat(sz));
                    w11 = G::bytes4(c.data, r0 + i32x8::splat(sy + sz));
                }
                lerp(
                    lerp(row(w00, f[0]), row(w10, f[0]), f[1]),
                    lerp(row(w01, f[0]), row(w11, f[0]), f[1]),
                    f[2],
                )
            };
            // -- classify: linear lookup, as the scalar path.
            let i0 = v.fast_trunc_int().max(i32x8::ZERO).min(i32x8::splat(254));
            let t = v - i0.round_float();
            let i1 = i0 + i32x8::splat(1);
            // Safety: 0 ≤ i0 < i1 ≤ 255, and Ctx::new checked the table
            // holds at least 256 entries.
            let alpha = unsafe { lerp(G::f32s(&c.tf[3], i0), G::f32s(&c.tf[3], i1), t) };
            let take = live & bytemuck::cast::<f32x8, i32x8>(alpha.cmp_gt(zero));
            if take.any() {
                // Safety: the same i0, i1 ≤ 255, and Ctx::new checked the
                // classified table holds at least 256 entries per channel.
                let mut col = unsafe {
                    [0, 1, 2].map(|ch| lerp(G::f32s(&c.tf[ch], i0), G::f32s(&c.tf[ch], i1), t))
                };
                if c.shading {
                    let (gx, gy, gz) = if PRE {
                        // Signed bytes 1..3, stored halved.
                        let ch = |k: i32| {
                            tri8(
                                corners.map(|w: i32x8| {
                                    ((w << (24 - 8 * k)) >> 24_i32).round_float()
                                        * f32x8::splat(2.0)
                                }),
                                &f,
                            )
                        };
                        (ch(1), ch(2), ch(3))
                    } else {
                        // Safety: the gradient rows reach r0 − sz − sy at
                        // least and r0 + 2sz + sy + 3 at most, inside
                        // [base_lo − 1 − sz, base_hi + 3 + sy + 2sz] ⊂ [0, len)
                        // by the bounds Ctx::new derives from the length.
                        let (wm0, wm1, wp0, wp1, zm0, zm1, zp0, zp1) = unsafe {
                            (
                                G::bytes4(c.data, r0 - i32x8::splat(sy)),
                                G::bytes4(c.data, r0 + i32x8::splat(sz - sy)),
                                G::bytes4(c.data, r0 + i32x8::splat(2 * sy)),
                                G::bytes4(c.data, r0 + i32x8::splat(2 * sy + sz)),
                                G::bytes4(c.data, r0 - i32x8::splat(sz)),
                                G::bytes4(c.data, r0 + i32x8::splat(sy - sz)),
                                G::bytes4(c.data, r0 + i32x8::splat(2 * sz)),
                                G::bytes4(c.data, r0 + i32x8::splat(sy + 2 * sz)),
                            )
                        };
                        // x: samples x+1 − x−1 and x+2 − x from the value rows.
                        let dx = |w: i32x8| {
                            lerp(
                                byte::<2>(w) - byte::<0>(w),
                                byte::<3>(w) - byte::<1>(w),
                                f[0],
                            )
                        };
                        let gx = lerp(
                            lerp(dx(w00), dx(w10), f[1]),
                            lerp(dx(w01), dx(w11), f[1]),
                            f[2],
                        );
                        let gy = lerp(
                            lerp(row_diff(w10, wm0, f[0]), row_diff(wp0, w00, f[0]), f[1]),
                            lerp(row_diff(w11, wm1, f[0]), row_diff(wp1, w01, f[0]), f[1]),
                            f[2],
                        );
                        let gz = lerp(
                            lerp(row_diff(w01, zm0, f[0]), row_diff(w11, zm1, f[0]), f[1]),
                            lerp(row_diff(zp0, w00, f[0]), row_diff(zp1, w10, f[0]), f[1]),
                            f[2],
                        );
                        (gx, gy, gz)
                    };
                    let g = [
                        gx * f32x8::splat(c.gscale[0]),
                        gy * f32x8::splat(c.gscale[1]),
                        gz * f32x8::splat(c.gscale[2]),
                    ];
                    // -- Phong, as shade::phong_f32.
                    let len2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
                    let flat = len2.cmp_lt(eps2);
                    let ndl = ((g[0] * eye[0] + g[1] * eye[1] + g[2] * eye[2]) / len2.sqrt()).abs();
                    let n2 = ndl * ndl;
                    let n4 = n2 * n2;
                    let n8 = n4 * n4;
                    let factor = flat.blend(amb + dif, dif.mul_add(ndl, amb));
                    let spec = flat.blend(zero, spc * (n8 * n2));
                    col = col.map(|cc| cc.mul_add(factor, alpha * spec));
                }
                // -- composite front to back; terminate per lane.
                let w = one - acc[3];
                let tm = fmask(take);
                for ch in 0..3 {
                    acc[ch] = tm.blend(w.mul_add(col[ch], acc[ch]), acc[ch]);
                }
                acc[3] = tm.blend(w.mul_add(alpha, acc[3]), acc[3]);
                let done = take & bytemuck::cast::<f32x8, i32x8>(acc[3].cmp_ge(ert));
                k = (k + adv).min(k1);
                active = active & !done & k.cmp_lt(k1);
                continue;
            }
        }
        k = (k + adv).min(k1);
        active &= k.cmp_lt(k1);
    }
    let kk = k.to_array();
    let samples = rays
        .iter()
        .zip(kk)
        .filter(|(r, _)| r.is_some())
        .map(|(_, kf)| kf as i64)
        .sum::<i64>()
        - k0;
    let accs = acc.map(|v| v.to_array());
    let out = std::array::from_fn(|l| [accs[0][l], accs[1][l], accs[2][l], accs[3][l]]);
    (
        out,
        Counts {
            samples: samples as u64,
            evaluated,
        },
    )
}

/// Renders a pixel set with the SIMD path. `skip` turns empty-space
/// skipping on (it changes no pixel, see [`Bricks::offsets`]). The tile loop is
/// [`crate::march::for_each_tile`]; inside a tile,
/// rays go in 4×2 packets. Deterministic for any
/// thread count.
pub fn render(
    scene: &Scene,
    src: &Source,
    skip: bool,
    isa: Isa,
    pixels: &PixelSet,
    out: &mut [Rgba],
) -> Result<Counts> {
    assert_eq!(out.len(), pixels.len());
    if pixels.pw == 0 || pixels.ph == 0 {
        return Ok(Counts::default());
    }
    let ctx = Ctx::new(scene, src, skip)?;
    let unit = scene.lattice.desc.stride == [1; 3];
    let pre = matches!(src, Source::Precomputed(_));
    Ok(match (isa, unit, pre) {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        (Isa::Best, true, false) => tiles::<avx2::Avx2, true, false>(scene, &ctx, pixels, out),
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        (Isa::Best, false, false) => tiles::<avx2::Avx2, false, false>(scene, &ctx, pixels, out),
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        (Isa::Best, true, true) => tiles::<avx2::Avx2, true, true>(scene, &ctx, pixels, out),
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        (Isa::Best, false, true) => tiles::<avx2::Avx2, false, true>(scene, &ctx, pixels, out),
        (_, true, false) => tiles::<portable::Portable, true, false>(scene, &ctx, pixels, out),
        (_, false, false) => tiles::<portable::Portable, false, false>(scene, &ctx, pixels, out),
        (_, true, true) => tiles::<portable::Portable, true, true>(scene, &ctx, pixels, out),
        (_, false, true) => tiles::<portable::Portable, false, true>(scene, &ctx, pixels, out),
    })
}

fn tiles<G: Gather, const UNIT: bool, const PRE: bool>(
    scene: &Scene,
    ctx: &Ctx,
    pixels: &PixelSet,
    out: &mut [Rgba],
) -> Counts {
    let pw = pixels.pw as usize;
    crate::march::for_each_tile(pixels, out, |rows, by0, [x0, y0, x1, y1]| {
        let mut n = Counts::default();
        for b in (y0..y1).step_by(PACKET_H as usize) {
            for a in (x0..x1).step_by(PACKET_W as usize) {
                let mut rays = [None; LANES];
                let mut at = [usize::MAX; LANES];
                for l in 0..LANES as u32 {
                    let (pa, pb) = (a + l % PACKET_W, b + l / PACKET_W);
                    if pa < x1 && pb < y1 {
                        let (i, j) = pixels.screen(pa, pb);
                        rays[l as usize] = setup_ray(scene, i, j);
                        at[l as usize] = (pb - by0) as usize * pw + pa as usize;
                    }
                }
                if rays.iter().any(|r| r.is_some()) {
                    let (c, k) = march_packet::<G, UNIT, PRE>(ctx, &rays);
                    for l in 0..LANES {
                        if rays[l].is_some() {
                            rows[at[l]] = c[l];
                        }
                    }
                    n = n + k;
                }
            }
        }
        n
    })
}
