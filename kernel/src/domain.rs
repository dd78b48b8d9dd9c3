//! Which part of the volume a renderer integrates.
//!
//! A [`Domain`] is a box in global voxel coordinates. Its faces that lie on
//! the volume's own faces are open (±∞): there the ray's own clip against
//! the whole volume decides. Its inner faces (Kd split planes, Garcia & Shen
//! 2002, 3.3) are half-open, lo ≤ g < hi, so a sample lying exactly on a
//! split plane belongs to exactly one rank. Because every rank computes the
//! same sample positions (see [`crate::camera::RaySamples`]) with the same
//! arithmetic, the samples of a ray are partitioned among the ranks, and a
//! ray's owned samples are contiguous (floating-point add and multiply are
//! monotone, so each coordinate is monotone in k).
use crate::camera::RaySamples;

/// Owned box in global voxel coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Domain {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

/// f32 ray samples for the fast paths.
#[derive(Clone, Copy, Debug)]
pub struct RaySamplesF32 {
    pub g0: [f32; 3],
    pub gd: [f32; 3],
    pub step: f32,
    pub count: u32,
}

impl From<&RaySamples> for RaySamplesF32 {
    fn from(r: &RaySamples) -> Self {
        RaySamplesF32 {
            g0: r.g0.to_array().map(|v| v as f32),
            gd: r.gd.to_array().map(|v| v as f32),
            step: r.step as f32,
            count: r.count,
        }
    }
}

impl RaySamplesF32 {
    /// Position of sample k (global voxel coordinates). The one expression
    /// every fast path uses, so ownership tests and marching agree bit for
    /// bit.
    #[inline(always)]
    pub fn pos(&self, k: u32) -> [f32; 3] {
        let s = (k as f32 + 0.5) * self.step;
        [
            self.g0[0] + s * self.gd[0],
            self.g0[1] + s * self.gd[1],
            self.g0[2] + s * self.gd[2],
        ]
    }
}

impl Domain {
    /// The whole volume: every face open.
    pub const WHOLE: Domain = Domain {
        lo: [f64::NEG_INFINITY; 3],
        hi: [f64::INFINITY; 3],
    };

    /// Box with the given inner faces; faces at the volume's faces open.
    pub fn new(lo: [i64; 3], hi: [i64; 3], cells: [i64; 3]) -> Self {
        let mut d = Domain::WHOLE;
        for a in 0..3 {
            if lo[a] > 0 {
                d.lo[a] = lo[a] as f64;
            }
            if hi[a] < cells[a] {
                d.hi[a] = hi[a] as f64;
            }
        }
        d
    }

    /// Does this domain own a sample at g (f64)?
    #[inline]
    pub fn owns_f64(&self, g: [f64; 3]) -> bool {
        (0..3).all(|a| self.lo[a] <= g[a] && g[a] < self.hi[a])
    }

    /// Does this domain own a sample at g (f32)? Bounds are integers (or
    /// infinite), so they convert to f32 exactly.
    #[inline(always)]
    pub fn owns_f32(&self, g: [f32; 3]) -> bool {
        (0..3).all(|a| self.lo[a] as f32 <= g[a] && g[a] < self.hi[a] as f32)
    }

    /// The contiguous range [k0, k1) of samples this domain owns, computed
    /// from the f32 positions the fast paths use.
    pub fn owned_range_f32(&self, r: &RaySamplesF32) -> (u32, u32) {
        if r.count == 0 {
            return (0, 0);
        }
        // The whole volume owns every finite position; positions are
        // monotone in k, so when the first and last are owned all are, and
        // the settling below would find 0 and count. Set up once per ray,
        // so this is most of a single rank's setup.
        if *self == Domain::WHOLE && self.owns_f32(r.pos(0)) && self.owns_f32(r.pos(r.count - 1)) {
            return (0, r.count);
        }
        // Estimate from the slab intersection in f64, then settle the ends
        // with the exact f32 test. The estimate only has to be within the
        // margins (−3, +4 samples) of the true ends, so it multiplies by
        // reciprocals and truncates instead of dividing and calling floor.
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for a in 0..3 {
            let (g0, gd) = (r.g0[a] as f64, r.gd[a] as f64);
            if gd == 0.0 {
                if !(self.lo[a] <= g0 && g0 < self.hi[a]) {
                    return (0, 0);
                }
                continue;
            }
            let inv = 1.0 / gd;
            let (ta, tb) = ((self.lo[a] - g0) * inv, (self.hi[a] - g0) * inv);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        let n = r.count;
        let inv_step = 1.0 / r.step as f64;
        let kf = |t: f64| (t * inv_step - 0.5).clamp(-4.0, n as f64 + 4.0);
        // In [−4, n + 4]: truncation toward zero is within one of the floor
        // and the ceiling, inside the margins.
        let k0e = (kf(t0) as i64 - 3).clamp(0, n as i64 - 1) as u32;
        let k1e = (kf(t1) as i64 + 4).clamp(1, n as i64) as u32;
        let owns = |k: u32| self.owns_f32(r.pos(k));
        let mut k0 = k0e;
        if owns(k0) {
            while k0 > 0 && owns(k0 - 1) {
                k0 -= 1;
            }
        } else {
            loop {
                k0 += 1;
                if k0 >= k1e.saturating_add(4).min(n) {
                    return (0, 0);
                }
                if owns(k0) {
                    break;
                }
            }
        }
        let mut k1 = k1e.max(k0 + 1).min(n);
        if owns(k1 - 1) {
            while k1 < n && owns(k1) {
                k1 += 1;
            }
        } else {
            while !owns(k1 - 1) {
                k1 -= 1;
            }
        }
        (k0, k1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The owned range against its definition: every k from 0 to count
    /// tested one by one. Random rays (some parallel to an axis) against
    /// the whole volume and
    /// boxes with open and inner faces; the estimate may be anything
    /// within its margins, the range must be exact.
    #[test]
    fn owned_range_is_exactly_the_owned_samples() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let cells = [64i64, 48, 80];
        for case in 0..4000 {
            let lo = [0, 1, 2].map(|a| (next() * cells[a] as f64) as i64);
            let hi = [0, 1, 2].map(|a| lo[a] + 1 + (next() * (cells[a] - lo[a]) as f64) as i64);
            let d = if case % 5 == 0 {
                Domain::WHOLE
            } else {
                Domain::new(lo, hi, cells)
            };
            let mut gd = [0, 1, 2].map(|_| (next() - 0.5) as f32);
            if case % 7 == 0 {
                gd[case % 3] = 0.0;
            }
            let g0 = [0, 1, 2].map(|a| (next() * cells[a] as f64) as f32);
            let r = RaySamplesF32 {
                g0,
                gd,
                step: [0.25f32, 0.5, 1.0, 2.0][case % 4],
                count: 1 + (next() * 300.0) as u32,
            };
            let owned: Vec<u32> = (0..r.count).filter(|&k| d.owns_f32(r.pos(k))).collect();
            let want = match (owned.first(), owned.last()) {
                (Some(&a), Some(&b)) => {
                    assert_eq!(
                        owned.len() as u32,
                        b - a + 1,
                        "owned samples are contiguous"
                    );
                    (a, b + 1)
                }
                _ => (0, 0),
            };
            assert_eq!(d.owned_range_f32(&r), want, "case {case}: {d:?} {r:?}");
        }
    }
}
