//! Binary-swap compositing (Ma et al. 1994), restricted to the ranks that
//! share a local id, log2 N − i stages (Garcia & Shen 2002, 3.7).
//!
//! # References
//! K.-L. Ma, J. S. Painter, C. D. Hansen, M. F. Krogh. Parallel volume
//! rendering using binary-swap image composition. IEEE CG&A 14(4), 1994.
use super::{CompositePlan, Compositor, Precision};
use crate::partition::{swap_halves, Rect};
use crate::pixel::{over, Rgba};
use crate::{Communicator, Result};

/// The binary-swap strategy.
pub struct BinarySwap;

fn pack(img: &[Rgba], pw: u32, r: Rect, out: &mut Vec<Rgba>) {
    out.clear();
    for y in r.y0..r.y1 {
        let row = (y * pw) as usize;
        out.extend_from_slice(&img[row + r.x0 as usize..row + r.x1 as usize]);
    }
}

impl Compositor for BinarySwap {
    fn name(&self) -> &'static str {
        "binary-swap"
    }

    fn composite(
        &self,
        comm: &dyn Communicator,
        plan: &CompositePlan,
        img: &mut [Rgba],
    ) -> Result<Rect> {
        let l = &plan.layout;
        let mut region = Rect {
            x0: 0,
            y0: 0,
            x1: plan.pw,
            y1: plan.ph,
        };
        let stages = l.stages();
        // Two scratch buffers for the whole frame, sized for the first
        // (largest) exchange: no allocation inside the stage loop.
        let cap = region.area() / 2 + plan.pw.max(plan.ph) as usize;
        let mut send: Vec<Rgba> = Vec::with_capacity(cap);
        let mut recv: Vec<Rgba> = Vec::with_capacity(cap);
        let bpp = plan.precision.bytes_per_pixel();
        let quantized = plan.precision != Precision::F32;
        let (mut wire_out, mut wire_in) = if quantized {
            (Vec::with_capacity(cap * bpp), Vec::with_capacity(cap * bpp))
        } else {
            (Vec::new(), Vec::new())
        };
        for s in 0..stages {
            let bit = (plan.group >> s) & 1;
            let peer = l.rank(plan.group ^ (1 << s), plan.local);
            let (lo, hi) = swap_halves(region, s, plan.x_first);
            let (keep, give) = if bit == 0 { (lo, hi) } else { (hi, lo) };
            pack(img, plan.pw, give, &mut send);
            recv.clear();
            recv.resize(keep.area(), [0.0; 4]);
            if quantized {
                plan.precision.encode(&send, &mut wire_out);
                wire_in.clear();
                wire_in.resize(keep.area() * bpp, 0);
                comm.exchange(peer, &wire_out, &mut wire_in)?;
                plan.precision.decode(&wire_in, &mut recv);
            } else {
                // Zero copy on the wire: the f32 pixels go out as their bytes.
                comm.exchange(
                    peer,
                    bytemuck::cast_slice(&send),
                    bytemuck::cast_slice_mut(&mut recv),
                )?;
            }
            let front = plan.in_front[s as usize];
            let w = keep.w() as usize;
            for (k, y) in (keep.y0..keep.y1).enumerate() {
                let row = (y * plan.pw + keep.x0) as usize;
                let theirs = &recv[k * w..(k + 1) * w];
                for (mine, &other) in img[row..row + w].iter_mut().zip(theirs) {
                    *mine = if front {
                        over(*mine, other)
                    } else {
                        over(other, *mine)
                    };
                }
            }
            region = keep;
        }
        Ok(region)
    }
}
