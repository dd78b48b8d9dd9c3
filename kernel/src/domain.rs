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
        // Estimate from the slab intersection in f64, then settle the ends
        // with the exact f32 test.
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for a in 0..3 {
            let (g0, gd) = (r.g0[a] as f64, r.gd[a] as f64);
            if gd == 0.0 {
                if !(self.lo[a] <= g0 && g0 < self.hi[a]) {
                    return (0, 0);
                }
                continue;
            }
            let (ta, tb) = ((self.lo[a] - g0) / gd, (self.hi[a] - g0) / gd);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        let n = r.count;
        let kf = |t: f64| (t / r.step as f64 - 0.5).clamp(-4.0, n as f64 + 4.0);
        let k0e = (kf(t0).floor() as i64 - 2).clamp(0, n as i64 - 1) as u32;
        let k1e = (kf(t1).ceil() as i64 + 3).clamp(1, n as i64) as u32;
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
