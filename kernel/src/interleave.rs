//! Volume interleaving (Garcia & Shen 2002, 3.4): the prefilter and the
//! member lattices.
//!
//! Member l of a group with 2^i members takes every other sample along
//! alternating axes, one axis per bit of l: bit b halves the samples along
//! axis `order[b % 3]` and bit value 1 starts one (current) stride later
//! (Figure 1). Strides are powers of two; samples stay at their original
//! global positions (3.6). The axis order starts at the longest axis of
//! group 0's box and is shared by every group, and lattices are aligned to
//! the global grid (offset ≡ l's bits mod stride): the members with the
//! same local id in different groups then form one coarse lattice, so Kd
//! planes show no seam from misaligned lattices.
//!
//! Before subsampling, the volume is filtered along each interleaved axis
//! with a kernel matched to that axis's stride s (separable; edges
//! clamped):
//! - `none`: plain subsampling;
//! - `box`: mean of the s+1 samples within ±s/2 (the paper's box);
//! - `tent`: triangle of half-width s, weights (s − |t|)/s² for
//!   |t| < s (the paper's default, Turkowski 1990).
//!
//! Section 5 leaves "better approximations" open; the study (issue #5,
//! docs/results.md) compares these against the paper's three:
//! - `gauss`: Gaussian with σ = s/2, truncated at 3σ — the classic
//!   decimation prefilter, smoother than the tent;
//! - `bspline`: the cubic B-spline scaled to the stride, B₃(t/s)/s,
//!   support |t| < 2s (the approximating spline of Unser et al.);
//! - `lanczos`: Lanczos-2 scaled to the stride,
//!   sinc(t/s)·sinc(t/2s) for |t| < 2s — closest to the ideal low-pass,
//!   so it keeps edges sharper than the tent at the cost of ringing.
//!
//! Every kernel is symmetric about the sample it produces, so each member
//! gets a filter centred on its own sample positions; weights are
//! normalised to sum to 1.
use crate::source::VoxelSource;
use crate::volume::{LatticeBuf, LatticeDesc, Volume, Voxel};
use crate::{KernelError, Result};
use std::ops::Range;

/// Interleaving prefilters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Filter {
    None,
    Box,
    Tent,
    Gauss,
    BSpline,
    Lanczos,
}

/// Every filter, in the order the study reports them.
pub const FILTERS: [Filter; 6] = [
    Filter::None,
    Filter::Box,
    Filter::Tent,
    Filter::Gauss,
    Filter::BSpline,
    Filter::Lanczos,
];

impl Filter {
    /// Parses a filter name (see [`FILTERS`]).
    pub fn parse(s: &str) -> Result<Self> {
        FILTERS
            .iter()
            .copied()
            .find(|f| f.name() == s)
            .ok_or_else(|| {
                KernelError::BadParam(format!(
                    "filter '{s}' must be one of {}",
                    FILTERS.map(|f| f.name()).join(", ")
                ))
            })
    }
    /// Name as parsed.
    pub fn name(&self) -> &'static str {
        match self {
            Filter::None => "none",
            Filter::Box => "box",
            Filter::Tent => "tent",
            Filter::Gauss => "gauss",
            Filter::BSpline => "bspline",
            Filter::Lanczos => "lanczos",
        }
    }
    /// Taps (offset, weight) for stride s; weights sum to 1.
    pub fn taps(&self, s: i64) -> Vec<(i64, f64)> {
        if s <= 1 {
            return vec![(0, 1.0)];
        }
        match self {
            Filter::None => vec![(0, 1.0)],
            Filter::Box => {
                let h = s / 2;
                (-h..=h).map(|t| (t, 1.0 / (2 * h + 1) as f64)).collect()
            }
            Filter::Tent => (-(s - 1)..s)
                .map(|t| (t, (s - t.abs()) as f64 / (s * s) as f64))
                .collect(),
            Filter::Gauss => {
                let sigma = s as f64 / 2.0;
                let r = (3.0 * sigma).ceil() as i64;
                normalised((-r..=r).map(|t| (t, (-(t * t) as f64 / (2.0 * sigma * sigma)).exp())))
            }
            Filter::BSpline => normalised((-(2 * s - 1)..2 * s).map(|t| {
                let x = (t as f64 / s as f64).abs();
                let w = if x < 1.0 {
                    2.0 / 3.0 - x * x + x * x * x / 2.0
                } else {
                    (2.0 - x).powi(3) / 6.0
                };
                (t, w)
            })),
            Filter::Lanczos => {
                let sinc = |x: f64| {
                    if x == 0.0 {
                        1.0
                    } else {
                        let p = std::f64::consts::PI * x;
                        p.sin() / p
                    }
                };
                normalised((-(2 * s - 1)..2 * s).map(|t| {
                    let x = t as f64 / s as f64;
                    (t, sinc(x) * sinc(x / 2.0))
                }))
            }
        }
    }
}

/// Scales tap weights to sum to 1.
fn normalised(taps: impl Iterator<Item = (i64, f64)>) -> Vec<(i64, f64)> {
    let v: Vec<(i64, f64)> = taps.collect();
    let sum: f64 = v.iter().map(|t| t.1).sum();
    v.into_iter().map(|(t, w)| (t, w / sum)).collect()
}

/// Stride and offset of member `local` (of 2^i) per axis.
pub fn member_lattice(local: usize, i: u32, order: [usize; 3]) -> ([i64; 3], [i64; 3]) {
    let mut stride = [1i64; 3];
    let mut offset = [0i64; 3];
    for b in 0..i {
        let a = order[(b % 3) as usize];
        offset[a] += ((local >> b) & 1) as i64 * stride[a];
        stride[a] *= 2;
    }
    (offset, stride)
}

/// Axis order starting from the longest axis of a box (ties: x, y, z).
pub fn axis_order(lo: [i64; 3], hi: [i64; 3]) -> [usize; 3] {
    let ext = [0, 1, 2].map(|a| hi[a] - lo[a]);
    let a0 = (0..3).fold(0, |m, a| if ext[a] > ext[m] { a } else { m });
    [a0, (a0 + 1) % 3, (a0 + 2) % 3]
}

/// The ray step factor of a lattice: the cube root of its stride product
/// (a member holds 1/2^i of the samples; its mean sample distance grows by
/// 2^(i/3)). Rays step this much farther and opacity is corrected for it
/// (3.6; LaMar et al. 1999).
pub fn lattice_step(stride: [i64; 3]) -> f64 {
    ((stride[0] * stride[1] * stride[2]) as f64).cbrt()
}

/// Filters a volume along each axis whose stride is > 1.
pub fn prefilter(vol: &Volume, filter: Filter, stride: [i64; 3]) -> Volume {
    let voxel = vol.voxel;
    let mut cur: Vec<f32> = (0..vol.len())
        .map(|i| voxel.read(&vol.data, i) as f32)
        .collect();
    let d = vol.dims;
    let st = [1usize, d[0], d[0] * d[1]];
    for a in 0..3 {
        let taps = filter.taps(stride[a]);
        if taps.len() == 1 {
            continue;
        }
        let src = cur.clone();
        let n = d[a] as i64;
        use rayon::prelude::*;
        cur.par_iter_mut().enumerate().for_each(|(idx, out)| {
            let c = ((idx / st[a]) % d[a]) as i64;
            let base = idx - c as usize * st[a];
            *out = taps
                .iter()
                .map(|&(t, w)| w as f32 * src[base + (c + t).clamp(0, n - 1) as usize * st[a]])
                .sum();
        });
    }
    let top = voxel.max() as f32;
    let mut data = Vec::with_capacity(vol.data.len());
    for &v in &cur {
        voxel.push(&mut data, v.round().clamp(0.0, top) as u32);
    }
    Volume {
        name: vol.name.clone(),
        dims: vol.dims,
        spacing: vol.spacing,
        voxel,
        data,
    }
}

/// The stored lattice of a member: samples `offset + n·stride` of the
/// (filtered) volume covering the box [lo, hi], with padding.
pub fn extract(
    filtered: &Volume,
    offset: [i64; 3],
    stride: [i64; 3],
    lo: [i64; 3],
    hi: [i64; 3],
) -> LatticeBuf {
    let desc = LatticeDesc::covering(offset, stride, lo, hi).with_voxel(filtered.voxel);
    let data = desc.extract(|i, j, k| filtered.get_clamped(i, j, k));
    LatticeBuf { desc, data }
}

/// The stored lattice of a member read straight from a [`VoxelSource`]:
/// the same bytes as [`extract`] of [`prefilter`] (with `stride_max` the
/// group's strides; all ones at i = 0, which filters nothing), appended
/// to `out`, without ever holding the filtered volume.
///
/// It streams plane by plane along z ([`stream_planes`]): memory is a few
/// planes of the member's lattice plus one block of source rows; reads
/// touch the member's box plus the filter's support.
#[allow(clippy::too_many_arguments)] // one member of one group: each is distinct
pub fn member_from_source(
    src: &dyn VoxelSource,
    filter: Filter,
    stride_max: [i64; 3],
    offset: [i64; 3],
    stride: [i64; 3],
    lo: [i64; 3],
    hi: [i64; 3],
    out: &mut Vec<u8>,
) -> Result<LatticeDesc> {
    let voxel = src.voxel();
    let bw = voxel.bytes();
    let desc = LatticeDesc::covering(offset, stride, lo, hi).with_voxel(voxel);
    let pos = positions(&desc, src.dims());
    out.reserve(desc.data_len());
    crate::huge::advise_capacity(out);
    if !filters_anything(filter, stride_max) {
        // Unfiltered (i = 0, or `none`): `prefilter` leaves every value as
        // it is (an integer in f32 rounds back to itself), so copy bytes.
        let span = |a: usize| pos[a][0]..pos[a][pos[a].len() - 1] + 1;
        let (xr, yr) = (span(0), span(1));
        let w = xr.len() * bw;
        let mut block = vec![0u8; w * yr.len()];
        let picks = Picks::new(&desc, &pos[0], xr.start, src.dims()[0]);
        let nx = pos[0].len() * bw;
        let mut last = None;
        for &z in &pos[2] {
            if last != Some(z) {
                src.read_block(z, yr.clone(), xr.clone(), &mut block)?;
                last = Some(z);
            }
            let start = out.len();
            out.resize(start + pos[1].len() * nx, 0);
            for (&y, o) in pos[1].iter().zip(out[start..].chunks_mut(nx)) {
                picks.take(&block[(y - yr.start) * w..][..w], o);
            }
        }
        return Ok(desc);
    }
    stream_planes(src, filter, stride_max, &pos, &mut |_, zp| {
        use rayon::prelude::*;
        // Each row is z-filtered and rounded while it is in cache.
        let start = out.len();
        out.resize(start + zp.nx * zp.ny * bw, 0);
        out[start..]
            .par_chunks_mut(zp.nx * bw)
            .enumerate()
            .for_each_init(
                || vec![0f32; zp.nx],
                |vals, (iy, o)| {
                    zp.row(iy, vals);
                    crate::rows::round_w(voxel, vals, o);
                },
            );
        Ok(())
    })?;
    Ok(desc)
}

/// Whether a filter at these strides changes any value (false at i = 0
/// and for `none`: the members are plain subsamples).
pub fn filters_anything(filter: Filter, stride_max: [i64; 3]) -> bool {
    (0..3).any(|a| filter.taps(stride_max[a]).len() > 1)
}

/// Every member of one group (one Kd box) in a single pass over the
/// source, for `ivr prepare`: the prefiltered volume is computed once,
/// full resolution, plane by plane over the union of the members'
/// samples, and each plane's samples go to `sink(bytes)`, one buffer per
/// member in the member's storage order (empty where a member does not
/// store that plane) — the same bytes as
/// [`member_from_source`] member by member, with the x and y passes and
/// the reads done once instead of 2^i times.
#[allow(clippy::too_many_arguments)] // one group: each is distinct
pub fn group_from_source(
    src: &dyn VoxelSource,
    filter: Filter,
    stride_max: [i64; 3],
    members: &[([i64; 3], [i64; 3])],
    lo: [i64; 3],
    hi: [i64; 3],
    sink: &mut (dyn FnMut(&[Vec<u8>]) -> Result<()> + Send),
) -> Result<Vec<LatticeDesc>> {
    let d = src.dims();
    let voxel = src.voxel();
    let descs: Vec<LatticeDesc> = members
        .iter()
        .map(|&(o, s)| LatticeDesc::covering(o, s, lo, hi).with_voxel(voxel))
        .collect();
    let mpos: Vec<[Vec<usize>; 3]> = descs.iter().map(|de| positions(de, d)).collect();
    // The union: every x and y between the lowest and highest member
    // position, every z any member stores.
    let range = |a: usize| -> Vec<usize> {
        let lo = mpos.iter().map(|p| p[a][0]).min().unwrap_or(0);
        let hi = mpos
            .iter()
            .map(|p| *p[a].last().unwrap_or(&0))
            .max()
            .unwrap_or(0);
        (lo..=hi).collect()
    };
    let mut zs: Vec<usize> = mpos.iter().flat_map(|p| p[2].iter().copied()).collect();
    zs.sort_unstable();
    zs.dedup();
    let upos = [range(0), range(1), zs];
    let (ux0, uy0) = (upos[0][0], upos[1][0]);
    let picks: Vec<Picks> = descs
        .iter()
        .zip(&mpos)
        .map(|(de, p)| Picks::new(de, &p[0], ux0, d[0]))
        .collect();
    // This plane's bytes are made while the previous plane's are hashed
    // and written.
    let mut cur: Vec<Vec<u8>> = vec![Vec::new(); members.len()];
    let mut prev: Vec<Vec<u8>> = vec![Vec::new(); members.len()];
    let mut pending = false;
    stream_planes(src, filter, stride_max, &upos, &mut |c, zp| {
        let (sunk, ()) = rayon::join(
            || if pending { sink(&prev) } else { Ok(()) },
            || members_plane(voxel, &mut cur, &mpos, &picks, upos[2][c], uy0, zp),
        );
        sunk?;
        std::mem::swap(&mut cur, &mut prev);
        pending = true;
        Ok(())
    })?;
    if pending {
        sink(&prev)?;
    }
    Ok(descs)
}

/// Each member's bytes of plane `z` (empty where a member does not store
/// it), from the output plane `zp` of the members' union (rows from
/// `uy0`).
fn members_plane(
    voxel: Voxel,
    bytes: &mut [Vec<u8>],
    mpos: &[[Vec<usize>; 3]],
    picks: &[Picks],
    z: usize,
    uy0: usize,
    zp: &ZPlane,
) {
    use rayon::prelude::*;
    // Every row a member stores from this plane, by the union row it
    // comes from (a member may store one plane twice, and one row twice:
    // its clamped padding).
    let mut targets: Vec<(usize, usize, &mut [u8])> = Vec::new();
    for (m, (b, p)) in bytes.iter_mut().zip(mpos).enumerate() {
        let copies = p[2].iter().filter(|&&q| q == z).count();
        let nx = p[0].len() * voxel.bytes();
        // Every byte is overwritten below.
        b.resize(copies * p[1].len() * nx, 0);
        let ys = (0..copies).flat_map(|_| p[1].iter());
        targets.extend(ys.zip(b.chunks_mut(nx)).map(|(&y, row)| (y - uy0, m, row)));
    }
    targets.sort_by_key(|t| t.0);
    // One z pass and one rounding per union row, then each member takes
    // its samples of it.
    targets.par_chunk_by_mut(|a, b| a.0 == b.0).for_each_init(
        || (vec![0f32; zp.nx], vec![0u8; zp.nx * voxel.bytes()]),
        |(vals, row), group| {
            zp.row(group[0].0, vals);
            crate::rows::round_w(voxel, vals, row);
            for (_, m, out) in group.iter_mut() {
                picks[*m].take(row, out);
            }
        },
    );
}

/// Which bytes of a union row a member keeps: positions `origin + n·stride`
/// clamped to the volume, relative to the union's first x. The clamped
/// ends are read one by one, the middle (consecutive multiples of the
/// stride) as a strided run that the compiler vectorises.
struct Picks {
    idx: Vec<usize>,
    mid: Range<usize>,
    step: usize,
    voxel: Voxel,
}

impl Picks {
    fn new(desc: &LatticeDesc, pos: &[usize], ux0: usize, d: usize) -> Self {
        let (o, s) = (desc.origin[0], desc.stride[0]);
        let inside = |n: usize| (0..d as i64).contains(&(o + n as i64 * s));
        let a = (0..pos.len()).find(|&n| inside(n)).unwrap_or(pos.len());
        let b = (a..pos.len()).find(|&n| !inside(n)).unwrap_or(pos.len());
        Picks {
            idx: pos.iter().map(|&x| x - ux0).collect(),
            mid: a..b,
            step: s as usize,
            voxel: desc.voxel,
        }
    }

    /// Sample n of out = sample idx[n] of row (samples of `voxel`'s
    /// width).
    #[inline]
    fn take(&self, row: &[u8], out: &mut [u8]) {
        let (a, b) = (self.mid.start, self.mid.end);
        let w = self.voxel.bytes();
        for n in (0..a).chain(b..out.len() / w) {
            let i = self.idx[n];
            out[n * w..(n + 1) * w].copy_from_slice(&row[i * w..(i + 1) * w]);
        }
        if a == b {
            return;
        }
        crate::rows::pick_w(
            self.voxel,
            &mut out[a * w..b * w],
            &row[self.idx[a] * w..(self.idx[b - 1] + 1) * w],
            self.step,
        );
    }
}

/// Global (clamped) positions of a lattice's stored samples, per axis:
/// what [`Volume::get_clamped`] reads for [`extract`].
fn positions(desc: &LatticeDesc, d: [usize; 3]) -> [Vec<usize>; 3] {
    [0, 1, 2].map(|a| {
        (0..desc.dims[a] as i64)
            .map(|n| (desc.origin[a] + n * desc.stride[a]).clamp(0, d[a] as i64 - 1) as usize)
            .collect()
    })
}

/// The streaming core: the [`prefilter`]ed volume at the positions
/// `pos[0] × pos[1]` (ascending) of every plane `pos[2][c]` (ascending),
/// handed to `emit(c, plane)` as a [`ZPlane`] of `pos[0].len()` × `pos[1].len()`
/// values whose z pass runs row by row as the caller asks for them.
///
/// For each source plane needed, the x pass runs on the rows the y pass
/// reads (as whole shifted rows over an edge-replicated pad, which is
/// `prefilter`'s clamping), then the y pass at `pos[1]`; a window of those
/// planes, as deep as the z taps, feeds the z pass. Every value is
/// computed with exactly `prefilter`'s operations: the same f32 products,
/// summed in the same tap order from the first product (its iterator sum
/// starts at −0.0, and −0.0 + x = x), so the bytes match.
fn stream_planes(
    src: &dyn VoxelSource,
    filter: Filter,
    stride_max: [i64; 3],
    pos: &[Vec<usize>; 3],
    emit: &mut dyn FnMut(usize, &ZPlane) -> Result<()>,
) -> Result<()> {
    use rayon::prelude::*;
    let d = src.dims();
    let cl = |a: usize, v: i64| v.clamp(0, d[a] as i64 - 1) as usize;
    // An axis whose taps are one (0, 1) is skipped, as in `prefilter`.
    let taps: [Option<Vec<(i64, f64)>>; 3] = [0, 1, 2].map(|a| {
        let t = filter.taps(stride_max[a]);
        (t.len() > 1).then_some(t)
    });
    let reach = |a: usize, p: usize| -> Vec<usize> {
        match &taps[a] {
            Some(t) => t.iter().map(|&(o, _)| cl(a, p as i64 + o)).collect(),
            None => vec![p],
        }
    };
    let span = |a: usize| -> Range<usize> {
        let r: Vec<usize> = pos[a].iter().flat_map(|&p| reach(a, p)).collect();
        let (mn, mx) = (r.iter().min(), r.iter().max());
        *mn.unwrap_or(&0)..mx.map(|m| m + 1).unwrap_or(0)
    };
    let (xr, yr) = (span(0), span(1));
    let (nx, ny) = (pos[0].len(), pos[1].len());
    let voxel = src.voxel();
    let bw = voxel.bytes();
    let w = xr.len() * bw;
    let mut block = vec![0u8; w * yr.len()];
    // Source rows the y pass reads (others in the span are not decoded).
    let mut need_y = vec![false; yr.len()];
    for &p in &pos[1] {
        for q in reach(1, p) {
            need_y[q - yr.start] = true;
        }
    }
    let weights = |a: usize| -> Option<Vec<f32>> {
        taps[a]
            .as_ref()
            .map(|t| t.iter().map(|&(_, w)| w as f32).collect())
    };
    let (xw, yw, zw) = (weights(0), weights(1), weights(2));
    // The x pass's pad: source index (in the block) of every x from the
    // first position plus the lowest tap to the last plus the highest,
    // clamped; tap t reads it shifted by xshift[t].
    let (x0, x1) = (pos[0][0] as i64, pos[0][nx - 1] as i64);
    let offs: Vec<i64> = taps[0]
        .as_ref()
        .map_or(vec![0], |t| t.iter().map(|e| e.0).collect());
    let (omin, omax) = (
        *offs.iter().min().unwrap_or(&0),
        *offs.iter().max().unwrap_or(&0),
    );
    let xpad: Vec<usize> = (x0 + omin..=x1 + omax)
        .map(|x| cl(0, x) - xr.start)
        .collect();
    let xshift: Vec<usize> = offs.iter().map(|&o| (o - omin) as usize).collect();
    // The pad entries that are not clamped (consecutive source indices).
    let xmid = {
        let inside = |x: i64| (0..d[0] as i64).contains(&x);
        let xs: Vec<i64> = (x0 + omin..=x1 + omax).collect();
        let a = xs.iter().position(|&x| inside(x)).unwrap_or(0);
        let b = xs.iter().rposition(|&x| inside(x)).map_or(a, |b| b + 1);
        a..b
    };
    let xfull = (x1 - x0 + 1) as usize;
    let yi: Vec<usize> = pos[1]
        .iter()
        .flat_map(|&p| reach(1, p))
        .map(|q| q - yr.start)
        .collect();
    // Source planes in ascending order, and for each output plane the
    // planes its z taps read.
    let zreach: Vec<Vec<usize>> = pos[2].iter().map(|&p| reach(2, p)).collect();
    let mut planes: Vec<usize> = zreach.iter().flatten().copied().collect();
    planes.sort_unstable();
    planes.dedup();
    let mut row0 = vec![0f32; nx * yr.len()];
    let mut window: std::collections::VecDeque<(usize, Vec<f32>)> = Default::default();
    let mut spare: Vec<Vec<f32>> = Vec::new();
    let mut next = 0; // next output plane
                      // The x positions as one run (the union of a group's members): the x
                      // pass then writes its rows in place.
    let contiguous = pos[0].windows(2).all(|p| p[1] == p[0] + 1);
    // The next plane is read while this one is filtered.
    let mut ahead = vec![0u8; block.len()];
    if let Some(&z0) = planes.first() {
        src.read_block(z0, yr.clone(), xr.clone(), &mut block)?;
    }
    for (j, &z) in planes.iter().enumerate() {
        // Every row is overwritten, so a plane that left the window can
        // be reused as it is.
        let mut p1 = spare.pop().unwrap_or_else(|| vec![0f32; nx * ny]);
        let (read, ()) = rayon::join(
            || match planes.get(j + 1) {
                Some(&zn) => src.read_block(zn, yr.clone(), xr.clone(), &mut ahead),
                None => Ok(()),
            },
            || {
                // x pass on the rows the y pass reads: filtered, at every
                // x between the first and last position as whole shifted
                // rows (vectorisable), then the positions are kept.
                row0.par_chunks_mut(nx)
                    .zip(block.par_chunks(w))
                    .zip(need_y.par_iter())
                    .filter(|(_, &need)| need)
                    .for_each_init(
                        || (Vec::new(), Vec::new()),
                        |(pad, full): &mut (Vec<f32>, Vec<f32>), ((r0, row), _)| match &xw {
                            None => {
                                for (o, &p) in r0.iter_mut().zip(&pos[0]) {
                                    *o = voxel.read(row, p - xr.start) as f32;
                                }
                            }
                            Some(wt) => {
                                // Edge-replicated left, the contiguous
                                // middle converted as one run,
                                // edge-replicated right.
                                pad.resize(xpad.len(), 0.0);
                                let m0 = xpad[xmid.start];
                                crate::rows::widen_w(
                                    voxel,
                                    &mut pad[xmid.clone()],
                                    &row[m0 * bw..(m0 + xmid.len()) * bw],
                                );
                                for k in (0..xmid.start).chain(xmid.end..xpad.len()) {
                                    pad[k] = voxel.read(row, xpad[k]) as f32;
                                }
                                let pad = &*pad;
                                let shifted = |t: usize| &pad[xshift[t]..xshift[t] + xfull];
                                if contiguous {
                                    combine_rows(r0, shifted, Some(wt));
                                } else {
                                    full.resize(xfull, 0.0);
                                    combine_rows(full, shifted, Some(wt));
                                    for (o, &p) in r0.iter_mut().zip(&pos[0]) {
                                        *o = full[p - pos[0][0]];
                                    }
                                }
                            }
                        },
                    );
                // y pass at the y positions: whole rows at a time.
                p1.par_chunks_mut(nx)
                    .zip(yi.par_chunks(yw.as_ref().map_or(1, |w| w.len())))
                    .for_each(|(o, idx)| {
                        combine_rows(o, |t| &row0[idx[t] * nx..][..nx], yw.as_deref())
                    });
            },
        );
        read?;
        std::mem::swap(&mut block, &mut ahead);
        window.push_back((z, p1));
        // z pass for every output plane whose taps are all in the window.
        while next < zreach.len() && zreach[next].iter().all(|&q| q <= z) {
            let get = |q: usize| -> &[f32] {
                &window.iter().find(|e| e.0 == q).expect("plane in window").1
            };
            let zp = ZPlane {
                planes: zreach[next].iter().map(|&q| get(q)).collect(),
                w: zw.as_deref(),
                nx,
                ny,
            };
            emit(next, &zp)?;
            next += 1;
            // Planes no later output plane reads leave the window.
            if let Some(keep) = zreach.get(next).and_then(|r| r.iter().min().copied()) {
                while window.front().is_some_and(|e| e.0 < keep) {
                    spare.extend(window.pop_front().map(|e| e.1));
                }
            }
        }
    }
    debug_assert_eq!(next, zreach.len());
    Ok(())
}

/// One output plane of [`stream_planes`] before its z pass: the
/// y-filtered planes its z taps read. [`ZPlane::row`] finishes one row,
/// so a caller rounds and stores it while it is still in cache instead of
/// writing and reading back a whole f32 plane.
struct ZPlane<'a> {
    planes: Vec<&'a [f32]>,
    w: Option<&'a [f32]>,
    nx: usize,
    ny: usize,
}

impl ZPlane<'_> {
    /// Row `iy` of the plane, filtered along z.
    #[inline]
    fn row(&self, iy: usize, out: &mut [f32]) {
        let nx = self.nx;
        combine_rows(out, |t| &self.planes[t][iy * nx..][..nx], self.w);
    }
}

/// out[x] = Σ_t w[t]·row(t)[x], the sum taken in tap order starting from
/// the first product — the same float operations, in the same order, as
/// `prefilter`'s per-voxel iterator sum (so the bytes match); without
/// weights, a copy of row 0. Rows come from `row` so the hot loops build
/// no list of them.
#[inline]
fn combine_rows<'a>(out: &mut [f32], row: impl Fn(usize) -> &'a [f32], w: Option<&[f32]>) {
    match w {
        None => out.copy_from_slice(row(0)),
        Some(w) => crate::rows::combine(out, row, w),
    }
}
