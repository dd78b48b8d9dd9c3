//! Which Kd split a prepare or a render uses (issue #14; Garcia & Shen
//! 2002, 3.3 and section 5): the paper's voxel medians, or planes that
//! share the estimated ray-casting work of the frame in proportion to the
//! groups on each side ([`comm::partition::Balance`]).
//!
//! The estimate ([`Probe`]) follows PROBE_RAYS² rays of the frame's view
//! through the volume once, sampling the voxel nearest each probe sample
//! (at the frame's step, or coarser for large volumes; along an axis of
//! more than 256 voxels, the nearest voxel of the probe's lattice, every
//! s-th one, `summary::probe_lattice_step`): per ray, prefix
//! sums of optical depth and of samples the kernel skips (blocks of
//! [`COST_EDGE`]³ cells whose value range, from one streaming pass,
//! `kernel::ranges`, the transfer function leaves transparent). The work
//! of any box is then, per ray, its samples inside the box until the
//! optical depth gathered *since the box's face* reaches the frame's
//! early-termination threshold (each rank terminates on its own segment,
//! 3.6), skipped samples at [`EMPTY_COST`], scaled to the frame's rays,
//! plus [`RAY_COST`] per ray the kernel sets up for the box (the pixels of
//! its projected outline on the screen, [`Probe::pixels`]): one slab test and one
//! binary search per probe ray. The work of a box is not the sum of its
//! parts, and the view matters: at the default view a box behind the skull's front bone
//! renders the whole brain that a front box never reaches.
//!
//! The block ranges and the voxels under the probe samples come from one
//! read of the input (`kernel::ranges::PlaneFold`). Under MPI each
//! process reads the planes of 1/W of the block rows, and the tables are
//! combined (every entry is written by one process, so the sum is exact):
//! every rank computes the same planes as the in-process backend from the
//! same numbers. With a stored summary of the input (`--summary`,
//! [`super::summary`]) the same ranges and voxels come from it instead,
//! and every process computes all the tables from its own copy.
use super::summary::{lattice_dims, probe_lattice_step, Summary};
use crate::{DriverError, Result};
use comm::partition::{self, Balance, KdBox, Layout, Plane, Planes};
use comm::Communicator;
use glam::DVec3;
use kernel::camera::{Camera, CameraSpec};
use kernel::source::VoxelSource;
use kernel::transfer::{classified_alpha_zero, TransferFunction};
use rayon::prelude::*;

/// Edge of the blocks whose skipping the probe expects when the frame's
/// options do not say (`FrameView::skip`): the kernel's own for linear
/// lattices. Both sit on the global grid (`BrickGeom::phase`), so the
/// probe's block is the kernel's; a rank's range of a block its box cuts
/// covers only the samples it holds, so the kernel may skip a little more
/// there. Bricks (`--brick`, rank files) start at each rank's box.
pub const COST_EDGE: usize = kernel::paths::LINEAR_BLOCK;
// A summary keeps its block ranges at the probe's edge.
const _: () = assert!(COST_EDGE == super::summary::COST_EDGE);

/// Work of a skipped sample relative to an evaluated one, and of a ray
/// the kernel sets up (its slab test and owned range, its pixel written)
/// in evaluated samples. First a least-squares fit of per-rank render
/// time to the three counts, in relative error (`scripts/balance_fit.py`:
/// skull, hipip, shockwave; N = 8 and 64; both splits; two views; AMD
/// EPYC, after the kernel's two-level skipping, when every pixel of the
/// partial image's rectangle was a ray): per dataset, on the workers' CPU
/// clocks, a skipped sample came out at −0.04 to 0.14 and a pixel at 7.5
/// to 19 samples, and the median error of a rank's predicted time fell
/// from 11–32 % with the samples alone to 6–10 %. Then, since the kernel
/// sets up only the rays inside the box's outline (5d39d3b),
/// `scripts/balance_check.py` ranked candidate pairs on fresh renders (12
/// scenes: the three datasets, N = 8 and 64, both splits; the median
/// deviation of a rank's CPU time from its predicted share, averaged over
/// the scenes), two runs: (0.05, 12) 3.6 and 4.5 %, (0.05, 10) 4.4 and
/// 4.9 %, (0.1, 10) 3.8 %, (0.1, 12) 4.8 %, (0.05, 15) 3.9 %, (0.1, 15)
/// 5.5 %, (0.05, 8) 5.8 %, (0, 10) 7.1 %, the samples-only model with a
/// quarter per skipped sample 7.3 %. A skipped sample is nearly free
/// since the kernel jumps empty blocks whole
/// (`kernel::simd::reach_level`); what the samples alone missed is the
/// cost of each ray, which is why a box behind the skull's bone (few
/// samples, a full face of rays) was the slowest of a split that balanced
/// samples (15 % imbalance at N = 8). Refitted when the kernel's jumps
/// over skipped blocks became one step per box of skipped blocks (#16,
/// `kernel::simd::brick_jump`, d576305 and 27033df: walking empty space
/// and so a ray cost less): `scripts/balance_check.py`, two runs, (E, R,
/// C) = (0.05, 12, 0.25) 5.68 and 5.70 %, (0.02, 8, 0.25) 3.43 and
/// 3.51 %, (0.05, 8, 0.25) 3.70 %, (0.03, 8, 0.25) 3.41 %, (0.02, 9, 0.25)
/// 3.08 %, (0.02, 7, 0.25) 4.00 %, (0.05, 6, 0.25) 3.86 %, (0.02, 8, 0.15)
/// 3.39 %, (0.02, 8, 0.35) 3.66 %, (0.05, 10, 0.25) 4.60 %, (0.03, 7,
/// 0.25) 3.88 %, (0.02, 6, 0.2) 4.83 %, (0.1, 8, 0.25) 5.94 % (one run
/// each but the first two; AMD EPYC Zen 3). (0.02, 9) was measured once
/// and (0.02, 8) twice; their difference is within what two runs of one
/// candidate differed by before (3.6 and 4.5 % for (0.05, 12)).
pub const EMPTY_COST: f64 = 0.02;
/// See [`EMPTY_COST`].
pub const RAY_COST: f64 = 9.0;
/// Work of a sample the transparent-cell mask passes over
/// (`kernel::cells`, `--cells`), relative to an evaluated one: its lane
/// steps once, with a position, a block lookup and one bit, where a
/// skipped block is left in one jump. `CLOCK=cpu scripts/balance_fit.py`
/// (AMD EPYC, the 48 renders it makes, with the mask on) put it at 0.20
/// over all three datasets (0.24 to 0.46 per dataset), and the median
/// error of a rank's predicted time fell from 6.9 to 6.6 % against
/// counting those samples as skipped; `scripts/balance_check.py` on fresh
/// renders: (E, R, C) = (0.05, 12, 0.25) 3.7 %, (0.05, 12, 0.05) 4.1 %,
/// (0.05, 12, 0.4) 3.6 %, (0.05, 10, 0.25) 3.4 %: within 0.7 points of
/// each other, less than two runs of one candidate differed before the
/// mask (3.6 and 4.5 % for (0.05, 12)).
pub const CELL_COST: f64 = 0.25;

/// The kernel's work for `walked` samples of which `evaluated` were
/// interpolated and `cell_skipped` passed over by the cell mask, over
/// `rays` set up (`kernel::simd::Counts`): what `--balance cost`
/// estimates, what the stats' `work_imbalance_pct` measures and what
/// `--rebalance work` balances.
pub fn kernel_work(walked: u64, evaluated: u64, cell_skipped: u64, rays: u64) -> f64 {
    let skipped = walked.saturating_sub(evaluated + cell_skipped);
    evaluated as f64
        + CELL_COST * cell_skipped as f64
        + EMPTY_COST * skipped as f64
        + RAY_COST * rays as f64
}

/// The probe counts a frame's work as if its image were this many pixels
/// high (at the frame's aspect): pixels and samples both scale with the
/// pixel area, so the work of every box changes by one factor with the
/// image size, and computed at one size the planes of a view do not
/// depend on the frame's size to the last bit (`ivr prepare --balance
/// cost` places them without it; `tests/balance.rs`).
pub const PROBE_HEIGHT: f64 = 1024.0;

/// Probe rays per side of the view's square over the volume (its
/// bounding sphere): 64² rays put about 4 rays through every 16³ block
/// face of a 256³ volume seen along an axis (and about 85 through each
/// box of N = 64), at 4096 slab tests per box estimate.
pub const PROBE_RAYS: usize = 64;

/// How the Kd planes are placed (`--balance`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BalanceMode {
    /// Voxel medians (the paper).
    #[default]
    Voxels,
    /// Medians of the estimated work under the transfer function.
    Cost,
}

impl BalanceMode {
    /// Every mode.
    pub const ALL: [BalanceMode; 2] = [BalanceMode::Voxels, BalanceMode::Cost];
    /// Its name in flags, manifests and stats.
    pub fn name(self) -> &'static str {
        match self {
            BalanceMode::Voxels => "voxels",
            BalanceMode::Cost => "cost",
        }
    }
    /// Parses a name.
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| DriverError::Usage(format!("balance {s:?}: expected voxels or cost")))
    }
}

/// A Kd split: how it was placed and its planes (the boxes follow from
/// them, [`partition::kd_tree_from_planes`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Split {
    pub mode: BalanceMode,
    pub planes: Planes,
}

impl Split {
    /// The paper's split of a volume with `cells`.
    pub fn voxels(cells: [i64; 3], layout: Layout) -> Result<Self> {
        Ok(Split {
            mode: BalanceMode::Voxels,
            planes: partition::kd_tree(cells, layout.g())?.1,
        })
    }
    /// Its boxes, checked against the volume.
    pub fn boxes(&self, cells: [i64; 3], layout: Layout) -> Result<Vec<KdBox>> {
        Ok(partition::kd_tree_from_planes(cells, layout.g(), &self.planes)?.0)
    }
}

/// What the work is estimated for: the frame's camera, step and
/// early-termination threshold.
#[derive(Clone, Copy, Debug)]
pub struct FrameView {
    pub camera: CameraSpec,
    /// Step in voxels (of the smallest spacing), as `RenderParams::step`.
    pub step: f64,
    pub ert: f64,
    /// Edge of the blocks the kernel skips (`skip_edge`), or None when
    /// it skips nothing (`--skip off`, the scalar and reference paths).
    pub skip: Option<usize>,
    /// Whether it passes over transparent cells inside kept blocks too
    /// (`KernelOptions::cell_mask`; 8-bit data only, which the probe checks).
    pub cells: bool,
}

/// The blocks a frame's kernel options skip: the brick edge of bricked
/// rank files, the kernel's linear blocks otherwise; none without
/// skipping or off the SIMD path.
pub fn skip_edge(k: &kernel::paths::KernelOptions) -> Option<usize> {
    let simd = k.path == kernel::paths::KernelPath::Simd;
    (k.skip && simd).then_some(if k.brick == 0 {
        kernel::paths::LINEAR_BLOCK
    } else {
        k.brick
    })
}

/// The split of `src` among the groups of `layout`: for
/// [`BalanceMode::Cost`], one pass over the input (shared among the
/// processes of `comm`, if any) builds the [`Probe`] of `view` under `tf`.
pub fn split(
    src: &dyn VoxelSource,
    layout: Layout,
    mode: BalanceMode,
    tf: &TransferFunction,
    view: &FrameView,
    comm: Option<&dyn Communicator>,
) -> Result<Split> {
    split_with(src, layout, mode, tf, view, comm, None)
}

/// [`split`], the probe built from a stored [`Summary`] of `src` where
/// one is given (the same planes, without reading the volume).
pub fn split_with(
    src: &dyn VoxelSource,
    layout: Layout,
    mode: BalanceMode,
    tf: &TransferFunction,
    view: &FrameView,
    comm: Option<&dyn Communicator>,
    summary: Option<&Summary>,
) -> Result<Split> {
    let cells = src.dims().map(|d| d as i64 - 1);
    match mode {
        BalanceMode::Voxels => Split::voxels(cells, layout),
        // One group: nothing to place.
        BalanceMode::Cost if layout.g() == 1 => Ok(Split {
            mode,
            planes: Vec::new(),
        }),
        BalanceMode::Cost => {
            let probe = Probe::with_summary(src, tf, view, comm, summary)?;
            let work = |b: &KdBox, c: usize| probe.work_split(b, c);
            Ok(Split {
                mode,
                planes: partition::kd_tree_with(cells, layout.g(), &Balance::Measure(&work))?.1,
            })
        }
    }
}

/// The model of a frame's ray-casting work (module comment): probe rays
/// of the frame's view, sampled through the actual voxels once, so the
/// work of any box is a lookup per ray.
pub struct Probe {
    /// Ray direction in cell units (spacing divided out), unit length.
    dir: DVec3,
    /// The rays' square: its centre, the unit axes `u` and `v` across
    /// the rays (with `dir`, orthonormal) and its half side.
    centre: DVec3,
    u: DVec3,
    v: DVec3,
    radius: f64,
    /// Ray origins, before the volume along `dir`.
    origins: Vec<DVec3>,
    /// Probe samples per ray, spaced `h` cells, sample k at t = h(k + ½).
    k: usize,
    h: f64,
    /// Per ray, K + 1 prefix sums: optical depth −Σ ln(1 − α_s) of the
    /// samples before k, and skipped samples before k (weighted as
    /// `count`), as one entry [depth, skipped]: a box's face reads both,
    /// which kept apart were two cache misses per ray in the plane search
    /// (30–60 MB of tables for a 256³ volume; `perf` put 33 % of
    /// `Probe::ray` on the load of the face's depth and 8 % on a skipped
    /// sum, AMD EPYC).
    sums: Vec<[f64; 2]>,
    /// Per ray, K + 1 prefix sums of the samples before k weighted by the
    /// frame's rays each stands for (perspective: 1/z²); empty for an
    /// orthographic camera, where every weight is 1 and the sum is k.
    count: Vec<f64>,
    /// Optical depth at which a ray stops (−ln(1 − ERT); ∞: never).
    stop: f64,
    /// Frame samples a probe sample stands for: the frame's samples per
    /// probe sample along a ray, times the frame's rays per probe ray (at
    /// [`PROBE_HEIGHT`]).
    weight: f64,
    /// The frame's camera over the volume's world box, and the spacing:
    /// a box's partial image is the pixel rectangle of its projection.
    camera: Camera,
    spacing: [f64; 3],
}

/// How far outside the bounding rectangle of a box's shadow, in half
/// sides of the rays' square, a probe ray is still followed: rays that far
/// out miss the box by much more than the rounding of the slab test (about
/// 1e-14 of the square here), while the rays are 2/PROBE_RAYS apart.
const SHADOW_MARGIN: f64 = 1e-7;

/// Probe rays a thread takes at a time when the probe is built: 16 per
/// job made rayon's per-job cost (4096 rays, a job per 16, every plane
/// of a 1024³ volume) a third of the probe's ray time.
const RAYS_PER_JOB: usize = 256;

/// Samples a probe ray takes at most: its spacing is the frame's step or
/// the volume's diagonal over this, whichever is longer (a 1024³ volume
/// at step 0.5 is probed at step 1.7).
pub const PROBE_SAMPLES: usize = 1024;

impl Probe {
    /// Reads the block ranges of `src` and the voxel under every probe
    /// sample in one pass (each process of `comm` the planes of 1/W of
    /// the block rows, the tables combined over the processes), and sets
    /// up the prefix sums.
    pub fn new(
        src: &dyn VoxelSource,
        tf: &TransferFunction,
        view: &FrameView,
        comm: Option<&dyn Communicator>,
    ) -> Result<Self> {
        Self::with_summary(src, tf, view, comm, None)
    }

    /// [`Probe::new`], the block ranges and the voxels under the probe
    /// samples taken from `summary` (of `src`, `Summary::load`) instead of
    /// a pass over `src`: the same planes and work of every box, bit for
    /// bit (tests compare them), each process of
    /// `comm` computing all of them (the processes' summaries must be the
    /// same file: their checksums are compared).
    pub fn with_summary(
        src: &dyn VoxelSource,
        tf: &TransferFunction,
        view: &FrameView,
        comm: Option<&dyn Communicator>,
        summary: Option<&Summary>,
    ) -> Result<Self> {
        let dims = src.dims();
        // The table at the source's sample width; a stored value v is
        // entry v·scale (v itself for u8).
        let voxel = src.voxel();
        let alpha: Vec<f32> = tf.table_for(voxel).iter().map(|e| e[3]).collect();
        // Process p of W reads block rows [p·B/W, (p+1)·B/W); from a
        // summary, each process computes every table itself (W = 1 here).
        let (p, w) = match comm {
            Some(c) if summary.is_none() => (c.rank(), c.size()),
            _ => (0, 1),
        };
        let share = |q: usize, n: usize| n * q / w..n * (q + 1) / w;
        let edge = view.skip.unwrap_or(COST_EDGE);
        let blocks = kernel::ranges::block_counts(dims, edge);
        // The rays: a square of PROBE_RAYS² over the volume's bounding
        // sphere, parallel to the view axis (perspective rays fan out from
        // the eye: their density is the weight of each sample, below; the
        // direction of a perspective ray differs from the axis by at most
        // half the field of view, which the samples of a box follow
        // closely enough, tests/balance.rs).
        let spacing = src.spacing();
        let cells = dims.map(|d| d as i64 - 1);
        let hi = DVec3::new(
            cells[0] as f64 * spacing[0],
            cells[1] as f64 * spacing[1],
            cells[2] as f64 * spacing[2],
        );
        let cam = Camera::new(view.camera, DVec3::ZERO, hi)?;
        let dir = (cam.forward / DVec3::from_array(spacing)).normalize();
        let c = DVec3::new(cells[0] as f64, cells[1] as f64, cells[2] as f64);
        let (centre, r) = (c / 2.0, c.length() / 2.0 + 1.0);
        let u = dir.any_orthonormal_vector();
        let v = dir.cross(u);
        let n = PROBE_RAYS;
        let origins: Vec<DVec3> = (0..n * n)
            .map(|k| {
                let (a, b) = ((k % n) as f64, (k / n) as f64);
                let (x, y) = (
                    (a + 0.5) / n as f64 * 2.0 - 1.0,
                    (b + 0.5) / n as f64 * 2.0 - 1.0,
                );
                centre + u * (x * r) + v * (y * r) - dir * r
            })
            .collect();
        // Lengths along a probe ray are in cells (t); the frame's step and
        // opacity correction are in voxels of the smallest spacing: one t
        // is `vox` of those.
        let smin = spacing.iter().copied().fold(f64::INFINITY, f64::min);
        let vox = 1.0 / ((cam.forward / DVec3::from_array(spacing)).length() * smin);
        // A probe sample spans one frame step, or more for big volumes.
        let h = (view.step / vox).max(2.0 * r / PROBE_SAMPLES as f64);
        let k = (2.0 * r / h).ceil() as usize;
        // Per sample: its optical depth over its h·vox voxels and whether
        // the kernel skips it, from the voxel nearest to it (its cell's
        // block for the skip).
        let depth_of: Vec<f64> = alpha
            .iter()
            .map(|&a| -h * vox * (1.0 - (a as f64).min(1.0 - 1e-12)).ln())
            .collect();
        let (scale, last) = (voxel.table_scale(), depth_of.len() - 1);
        // A sample of a kept block whose nearest voxel is transparent
        // stands for one the cell mask passes over (8-bit data only): its
        // skip weight makes the discount below (1 − EMPTY_COST)·weight
        // come to 1 − CELL_COST. (Its cell may reach a visible voxel and
        // be evaluated after all; the nearest voxel is what the probe has.)
        let cell_weight = if view.cells && voxel == kernel::volume::Voxel::U8 {
            ((1.0 - CELL_COST) / (1.0 - EMPTY_COST)) as f32
        } else {
            0.0
        };
        // One read of the input gives the block ranges and the voxel under
        // every probe sample. Process p's block rows span the planes
        // `planes`, the boundary plane with the next process's rows
        // included; it takes the samples of the planes `takes`, those
        // below the next process's first plane, so each plane's are
        // taken by one process. Slabs of planes are read in turn (the
        // planes of a slab in parallel), folded into the ranges, and the
        // rays cross each slab in parallel, every ray writing only its own
        // samples: the voxel value + 1 (0: outside the volume, or
        // another process's plane).
        // The voxel nearest a sample is taken on the probe's lattice, every
        // s-th voxel along an axis (`summary::probe_lattice_step`: every
        // voxel along an axis of up to 256), so that a stored summary holds
        // all the probe reads.
        let s = probe_lattice_step(dims);
        let ld = lattice_dims(dims, s);
        if let Some(sum) = summary.filter(|m| m.dims() != dims || m.voxel() != voxel) {
            return Err(DriverError::Usage(format!(
                "a summary of {:?} voxels of {:?} does not describe {} ({dims:?} of {voxel:?})",
                sum.dims(),
                sum.voxel(),
                src.name()
            )));
        }
        let lattice = Lattice {
            o: &origins,
            dir,
            h,
            k,
            cells,
            s,
            ld,
        };
        if let (Some(sum), Some(c)) = (summary, comm.filter(|c| c.size() > 1)) {
            // Every process computes every table from its own copy: they
            // must be one file's bytes, or they would place different planes.
            let crc = sum.crc().to_le_bytes();
            let all = comm::gather::allgather(c, &crc, &vec![4; c.size()])?;
            if all.chunks_exact(4).any(|x| x != crc) {
                return Err(DriverError::Usage(format!(
                    "--summary: the processes read different summaries (CRC-32 per process: {:08x?}); every node needs the same file",
                    all.chunks_exact(4)
                        .map(|x| u32::from_le_bytes(x.try_into().expect("4 bytes")))
                        .collect::<Vec<_>>()
                )));
            }
        }
        let bz = share(p, blocks[2]);
        let mut fold = view
            .skip
            .filter(|_| summary.is_none())
            .map(|_| kernel::ranges::PlaneFold::new(dims, edge, voxel, bz.clone()));
        let planes = kernel::ranges::row_planes(&bz, edge, dims[2]);
        let takes = if bz.is_empty() || bz.end == blocks[2] {
            planes.clone()
        } else {
            planes.start..bz.end * edge
        };
        let plane_bytes = dims[0] * dims[1] * voxel.bytes();
        let mut picks = kernel::huge::zeroed::<u32>(origins.len() * k);
        if let Some(sum) = summary {
            picks
                .par_chunks_mut(k)
                .enumerate()
                .with_min_len(RAYS_PER_JOB)
                .for_each(|(ri, out)| {
                    for lz in 0..ld[2] {
                        lattice.pick(ri, lz, out, |lx, ly| sum.lattice_value([lx, ly, lz]));
                    }
                });
        }
        // Slabs of planes (8 MiB, `kernel::ranges::SLAB_BYTES`) are folded
        // into the ranges, then the rays cross them in parallel.
        let planes = if summary.is_some() { 0..0 } else { planes };
        kernel::ranges::read_slabs(src, planes, |z0, slab| {
            if let Some(f) = fold.as_mut() {
                f.fold(z0, slab);
            }
            let z1 = z0 + slab.len() / plane_bytes;
            let zs = z0.max(takes.start)..z1.min(takes.end);
            picks
                .par_chunks_mut(k)
                .enumerate()
                .with_min_len(RAYS_PER_JOB)
                .for_each(|(ri, out)| {
                    for z in zs.clone().filter(|z| z % s[2] == 0) {
                        let plane = &slab[(z - z0) * plane_bytes..(z - z0 + 1) * plane_bytes];
                        lattice.pick(ri, z / s[2], out, |lx, ly| {
                            voxel.read(plane, ly * s[1] * dims[0] + lx * s[0])
                        });
                    }
                });
        })?;
        // Every sample was filled by the one process holding its plane
        // (values up to 65536: exact in f32, and so is their sum with 0s).
        if let Some(c) = comm.filter(|_| w > 1) {
            let mut all: Vec<f32> = picks.iter().map(|&v| v as f32).collect();
            comm::gather::allreduce_sum(c, &mut all)?;
            picks = all.into_iter().map(|v| v as u32).collect();
        }
        let empty: Vec<bool> = match (fold, summary) {
            (None, Some(sum)) if view.skip.is_some() => sum
                .ranges_at(edge)?
                .minmax
                .par_iter()
                .map(|&[mn, mx]| classified_alpha_zero(&alpha, mn, mx, voxel))
                .collect(),
            (None, _) => vec![false; blocks.iter().product()],
            (Some(f), _) => {
                let mine = f.finish();
                let per_row = blocks[0] * blocks[1];
                let minmax: Vec<[u16; 2]> = match comm {
                    Some(c) if w > 1 => {
                        let lens: Vec<usize> = (0..w)
                            .map(|q| share(q, blocks[2]).len() * per_row * 4)
                            .collect();
                        let all =
                            comm::gather::allgather(c, bytemuck::cast_slice(&mine.minmax), &lens)?;
                        bytemuck::pod_collect_to_vec(&all)
                    }
                    _ => mine.minmax,
                };
                minmax
                    .par_iter()
                    .map(|&[mn, mx]| classified_alpha_zero(&alpha, mn, mx, voxel))
                    .collect()
            }
        };
        // A sample's optical depth and skip weight, from its voxel.
        let sample = |ri: usize, ks: usize| -> (f32, f32) {
            let pick = picks[ri * k + ks];
            if pick == 0 {
                return (0.0, 0.0);
            }
            let entry = (((pick - 1) as f64 * scale).round() as usize).min(last);
            let q = origins[ri] + dir * (h * (ks as f64 + 0.5));
            let cell = [q.x, q.y, q.z].map(|v| v.floor().max(0.0) as usize / edge);
            let bk = [0, 1, 2].map(|a| cell[a].min(blocks[a] - 1));
            if empty[(bk[2] * blocks[1] + bk[1]) * blocks[0] + bk[0]] {
                (0.0, 1.0)
            } else if alpha[entry] <= 0.0 {
                (depth_of[entry] as f32, cell_weight)
            } else {
                (depth_of[entry] as f32, 0.0)
            }
        };
        // A perspective camera's rays are denser near the eye: the rays a
        // probe sample stands for grow as 1/z² with its depth z along the
        // view (rays_per_probe_ray is at unit depth). Samples behind the
        // eye are never taken; very near it the weight is capped.
        let persp = matches!(
            cam.spec.projection,
            kernel::camera::Projection::Persp { .. }
        );
        let s = DVec3::from_array(spacing);
        let z_min = 1e-2 * (hi.length() * 0.5).max(1e-9);
        let weight_at = |ri: usize, ks: usize| -> f64 {
            let q = origins[ri] + dir * (h * (ks as f64 + 0.5));
            let z = (q * s - cam.eye).dot(cam.forward);
            if z <= 0.0 {
                0.0
            } else {
                1.0 / z.max(z_min).powi(2)
            }
        };
        // Each ray's prefix sums, the rays in parallel (a perspective
        // probe's sample weights too: each computed once).
        let cap = origins.len() * (k + 1);
        // Advised for huge pages (`kernel::huge`): tens of megabytes
        // written once (67 MB for a 1024³ volume), and faulting them in
        // 4 KiB at a time was most of their cost (AMD EPYC).
        let mut sums = kernel::huge::zeroed::<[f64; 2]>(cap);
        let mut count = kernel::huge::zeroed::<f64>(if persp { cap } else { 0 });
        let prefix = |ri: usize, sums: &mut [[f64; 2]], mut count: Option<&mut [f64]>| {
            let (mut d, mut sk, mut n) = (0.0f64, 0.0f64, 0.0f64);
            for ks in 0..k {
                let wk = if persp { weight_at(ri, ks) } else { 1.0 };
                let (dl, sl) = sample(ri, ks);
                d += dl as f64;
                sk += wk * sl as f64;
                sums[ks + 1] = [d, sk];
                if let Some(c) = count.as_deref_mut() {
                    n += wk;
                    c[ks + 1] = n;
                }
            }
        };
        let rows = sums.par_chunks_mut(k + 1);
        if persp {
            rows.zip(count.par_chunks_mut(k + 1))
                .enumerate()
                .with_min_len(RAYS_PER_JOB)
                .for_each(|(ri, (s, c))| prefix(ri, s, Some(c)));
        } else {
            rows.enumerate()
                .with_min_len(RAYS_PER_JOB)
                .for_each(|(ri, s)| prefix(ri, s, None));
        }
        Ok(Probe {
            dir,
            centre,
            u,
            v,
            radius: r,
            origins,
            k,
            h,
            sums,
            count,
            stop: if view.ert >= 1.0 {
                f64::INFINITY
            } else {
                -(1.0 - view.ert).ln()
            },
            weight: h * vox / view.step
                * rays_per_probe_ray(&cam, (u, v, 2.0 * r / n as f64), spacing),
            camera: cam,
            spacing,
        })
    }

    /// The estimated work of the ranks of a box, in evaluated samples (at
    /// [`PROBE_HEIGHT`]): [`Probe::samples`] plus [`RAY_COST`] per ray the
    /// kernel sets up for it ([`Probe::pixels`]).
    pub fn work(&self, b: &KdBox) -> f64 {
        self.samples(b) + RAY_COST * self.pixels(b)
    }

    /// The frame's samples in a box, in evaluated samples: of every probe
    /// ray, its samples inside the box until the optical depth gathered
    /// since the box's face reaches the ERT threshold, skipped ones at
    /// [`EMPTY_COST`], scaled to the frame's step and rays (at
    /// [`PROBE_HEIGHT`]: times [`Probe::frame_scale`], the frame's).
    ///
    /// Only the probe rays over the box's shadow on the rays' square are
    /// followed ([`Probe::rays_over`]): the plane search costs every side
    /// of every candidate as the pieces it will become, and at N = 64 a
    /// search that followed all PROBE_RAYS² rays through every piece was
    /// 1.1–1.3 s of a 256³ render's split (`split_s`). The rays left out
    /// miss the box, so each adds exactly 0 and the sum is the one
    /// [`Probe::samples_all_rays`] gives, bit for bit (a test compares them).
    pub fn samples(&self, b: &KdBox) -> f64 {
        let n = PROBE_RAYS;
        let mut total = 0.0;
        if let Some(([c0, c1], [r0, r1])) = self.rays_over(b) {
            for row in r0..=r1 {
                for ri in row * n + c0..=row * n + c1 {
                    total += self.ray(ri, self.origins[ri], b, Search::Gallop);
                }
            }
        }
        total * self.weight
    }

    /// [`Probe::samples`] the plain way, every probe ray through the box
    /// and each ray's end found by a plain binary search: the reference
    /// the fast one is tested against.
    pub fn samples_all_rays(&self, b: &KdBox) -> f64 {
        let mut total = 0.0;
        for (ri, &o) in self.origins.iter().enumerate() {
            total += self.ray(ri, o, b, Search::Binary);
        }
        total * self.weight
    }

    /// The columns and rows of the probe rays that can meet a box: those
    /// whose position on the rays' square lies in the bounding rectangle
    /// of the box's eight corners seen along the rays, widened by
    /// [`SHADOW_MARGIN`]; None when no ray's does.
    fn rays_over(&self, b: &KdBox) -> Option<([usize; 2], [usize; 2])> {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for k in 0..8 {
            let p = DVec3::new(
                [b.lo[0], b.hi[0]][k & 1] as f64,
                [b.lo[1], b.hi[1]][(k >> 1) & 1] as f64,
                [b.lo[2], b.hi[2]][k >> 2] as f64,
            ) - self.centre;
            for (a, axis) in [self.u, self.v].into_iter().enumerate() {
                let x = p.dot(axis) / self.radius;
                lo[a] = lo[a].min(x);
                hi[a] = hi[a].max(x);
            }
        }
        // Ray (column c, row r) sits at x = (c + ½)/n·2 − 1 (`Probe::new`).
        let n = PROBE_RAYS as f64;
        let span = |a: usize| -> Option<[usize; 2]> {
            let first = ((lo[a] - SHADOW_MARGIN + 1.0) * n / 2.0 - 0.5)
                .ceil()
                .max(0.0);
            let last = ((hi[a] + SHADOW_MARGIN + 1.0) * n / 2.0 - 0.5)
                .floor()
                .min(n - 1.0);
            (first <= last).then_some([first as usize, last as usize])
        };
        Some((span(0)?, span(1)?))
    }

    /// Rays the kernel sets up for a box at i = 0: the area of its
    /// projected outline on the screen (`Camera::plane_outline`, clipped to
    /// the screen; the kernel's rows' spans, `Scene::row_spans`, less
    /// their margin of a pixel and unrounded), at [`PROBE_HEIGHT`]. A
    /// corner behind a perspective eye: the whole screen.
    pub fn pixels(&self, b: &KdBox) -> f64 {
        let s = self.spacing;
        let w =
            |v: [i64; 3]| DVec3::new(v[0] as f64 * s[0], v[1] as f64 * s[1], v[2] as f64 * s[2]);
        let cam = &self.camera;
        let (hw, hh) = (cam.half_w, cam.half_h);
        let outline = cam
            .plane_outline(w(b.lo), w(b.hi))
            .unwrap_or_else(|| vec![(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]);
        let per = PROBE_HEIGHT / (2.0 * hh);
        clipped_area(outline, hw, hh) * per * per
    }

    /// The frame's own figures per figure of the probe ([`PROBE_HEIGHT`]):
    /// (height / PROBE_HEIGHT)², its pixels and samples scale alike.
    pub fn frame_scale(&self) -> f64 {
        (self.camera.spec.height as f64 / PROBE_HEIGHT).powi(2)
    }

    /// The work of a box once split among `c` groups: the sum over its
    /// pieces, placed as the paper places them (a later level moves them,
    /// but a face behind which rays restart is there either way).
    pub fn work_split(&self, b: &KdBox, c: usize) -> f64 {
        use rayon::prelude::*;
        match partition::kd_split_box(b, c) {
            // Summed in piece order, whatever the threads did: every rank
            // of an MPI job must place the same planes.
            Ok(pieces) if c > 1 => pieces
                .par_iter()
                .map(|p| self.work(p))
                .collect::<Vec<f64>>()
                .iter()
                .sum(),
            _ => self.work(b),
        }
    }

    fn ray(&self, ri: usize, o: DVec3, b: &KdBox, search: Search) -> f64 {
        let d = self.dir;
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            let (lo, hi) = (b.lo[a] as f64, b.hi[a] as f64);
            if d[a].abs() < 1e-12 {
                if o[a] < lo || o[a] >= hi {
                    return 0.0;
                }
                continue;
            }
            let (ta, tb) = ((lo - o[a]) / d[a], (hi - o[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        if t1 <= t0 {
            return 0.0;
        }
        // Samples k with h(k + ½) in [t0, t1).
        let first = |t: f64| ((t / self.h - 0.5).ceil().max(0.0) as usize).min(self.k);
        let (k0, k1) = (first(t0), first(t1));
        if k1 <= k0 {
            return 0.0;
        }
        let base = ri * (self.k + 1);
        let sums = &self.sums[base..base + self.k + 1];
        // The sample whose opacity takes the ray past the threshold is
        // the last one taken.
        let end = if self.stop.is_finite() {
            let limit = sums[k0][0] + self.stop;
            (k0 + search.first_at_least(&sums[k0 + 1..=k1], limit) + 1).min(k1)
        } else {
            k1
        };
        let skip = sums[end][1] - sums[k0][1];
        let taken = if self.count.is_empty() {
            (end - k0) as f64
        } else {
            self.count[base + end] - self.count[base + k0]
        };
        taken - (1.0 - EMPTY_COST) * skip
    }
}

/// How [`Probe::ray`] finds where a ray's optical depth reaches the stop.
#[derive(Clone, Copy)]
enum Search {
    /// `partition_point` over the ray's samples in the box: the reference.
    Binary,
    /// The box's last sample first (a ray that does not stop in the box
    /// is one read), then a galloping search from the box's face: the
    /// samples near the face share cache lines, where a binary search of
    /// the ~900 samples of a 256³ ray misses the cache at most steps.
    Gallop,
}

impl Search {
    /// The first index of `s` (not empty; its depths, the entries'
    /// first, non-decreasing) whose depth is at least `limit` (`s.len()`:
    /// none): the same index either way.
    fn first_at_least(self, s: &[[f64; 2]], limit: f64) -> usize {
        match self {
            Search::Binary => s.partition_point(|x| x[0] < limit),
            Search::Gallop => {
                if s[s.len() - 1][0] < limit {
                    return s.len();
                }
                // s[hi/2 - 1] < limit (or hi = 1) and s[hi - 1] ≥ limit,
                // or hi past the end (where s's last is ≥ limit).
                let mut hi = 1;
                while hi < s.len() && s[hi - 1][0] < limit {
                    hi *= 2;
                }
                let lo = hi / 2;
                lo + s[lo..hi.min(s.len())].partition_point(|x| x[0] < limit)
            }
        }
    }
}

/// Area of a convex polygon (counter-clockwise) inside the rectangle
/// [−hw, hw] × [−hh, hh]: Sutherland–Hodgman against its four sides, then
/// the shoelace formula.
fn clipped_area(mut poly: Vec<(f64, f64)>, hw: f64, hh: f64) -> f64 {
    // Each side as (axis, sign, bound): inside where sign · coordinate ≤ bound.
    for (axis, sign, bound) in [(0, 1.0, hw), (0, -1.0, hw), (1, 1.0, hh), (1, -1.0, hh)] {
        let at = |p: (f64, f64)| sign * if axis == 0 { p.0 } else { p.1 } - bound;
        let mut out = Vec::with_capacity(poly.len() + 1);
        for (k, &p) in poly.iter().enumerate() {
            let q = poly[(k + 1) % poly.len()];
            let (dp, dq) = (at(p), at(q));
            if dp <= 0.0 {
                out.push(p);
            }
            if (dp < 0.0) != (dq < 0.0) && dp != dq {
                let t = dp / (dp - dq);
                out.push((p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1)));
            }
        }
        poly = out;
        if poly.is_empty() {
            return 0.0;
        }
    }
    let n = poly.len();
    0.5 * (0..n)
        .map(|k| {
            let (p, q) = (poly[k], poly[(k + 1) % n]);
            p.0 * q.1 - q.0 * p.1
        })
        .sum::<f64>()
        .abs()
}

/// The frame's rays that a probe ray stands for (at [`PROBE_HEIGHT`]): the
/// world area of a probe ray's cell (spacing `delta` along the cell-space
/// axes `u` and `v`, seen along the view) over the area of a pixel (for a
/// perspective camera at unit depth: each probe sample then weighs 1/z²).
fn rays_per_probe_ray(cam: &Camera, (u, v, delta): (DVec3, DVec3, f64), spacing: [f64; 3]) -> f64 {
    let s = DVec3::from_array(spacing);
    let cell = ((u * s).cross(v * s)).dot(cam.forward).abs() * delta * delta;
    // Pixels are square (half_w / width = half_h / height); a perspective
    // camera's at unit depth (each probe sample weighs 1/z², `Probe::new`).
    let pixel = (2.0 * cam.half_h / PROBE_HEIGHT).powi(2);
    cell / pixel
}

/// The probe rays' samples over the probe's lattice (every s[a]-th voxel
/// along axis a, `ld` points an axis, of a volume of `cells`).
struct Lattice<'a> {
    o: &'a [DVec3],
    dir: DVec3,
    h: f64,
    k: usize,
    cells: [i64; 3],
    s: [usize; 3],
    ld: [usize; 3],
}

impl Lattice<'_> {
    /// Writes 1 + the voxel nearest each sample of ray `ri` whose nearest
    /// lattice plane is `lz` (`value(lx, ly)`: the voxel at lattice point
    /// (lx, ly) of that plane) into `out`; samples outside the volume
    /// (their nearest voxel is not in it) are left alone. Along an axis
    /// of step 1 the lattice point is the nearest voxel.
    fn pick(&self, ri: usize, lz: usize, out: &mut [u32], value: impl Fn(usize, usize) -> u32) {
        let (o, d, h) = (self.o[ri], self.dir, self.h);
        let s = self.s.map(|v| v as f64);
        // Samples whose z rounds to a voxel of the volume and, divided by
        // s, to lz (the last plane also takes the voxels past it that are
        // not a multiple of s).
        let lo = ((lz as f64 - 0.5) * s[2]).max(-0.5);
        let hi = if lz + 1 == self.ld[2] {
            self.cells[2] as f64 + 0.5
        } else {
            (lz as f64 + 0.5) * s[2]
        };
        // The nearest lattice point along an axis of step > 1 (v ≥ 0).
        let on = |v: f64, a: usize| ((v / s[a]).round() as usize).min(self.ld[a] - 1);
        for ks in samples_in_slab(o, d, h, self.k, lo, hi) {
            let q = o + d * (h * (ks as f64 + 0.5));
            let (x, y) = (q.x.round(), q.y.round());
            if x < 0.0 || y < 0.0 || x > self.cells[0] as f64 || y > self.cells[1] as f64 {
                continue;
            }
            let lx = if self.s[0] == 1 {
                x as usize
            } else {
                on(q.x.max(0.0), 0)
            };
            let ly = if self.s[1] == 1 {
                y as usize
            } else {
                on(q.y.max(0.0), 1)
            };
            out[ks] = value(lx, ly) + 1;
        }
    }
}

/// The samples k < `k` of a ray o + t·d, t = h(k + ½), whose z lies in
/// [lo, hi) (a run, z being monotone along the ray).
fn samples_in_slab(
    o: DVec3,
    d: DVec3,
    h: f64,
    k: usize,
    lo: f64,
    hi: f64,
) -> std::ops::Range<usize> {
    if d.z.abs() < 1e-12 {
        return if o.z >= lo && o.z < hi { 0..k } else { 0..0 };
    }
    // t in [ta, tb): the samples with h(k + ½) there.
    let (ta, tb) = {
        let (a, b) = ((lo - o.z) / d.z, (hi - o.z) / d.z);
        (a.min(b), a.max(b))
    };
    let first = |t: f64| ((t / h - 0.5).ceil().max(0.0) as usize).min(k);
    first(ta)..first(tb)
}

/// A plane as a manifest records it.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlaneRecord {
    /// First group of the node it splits.
    pub first: usize,
    /// Groups of that node.
    pub count: usize,
    pub axis: usize,
    pub pos: i64,
}

impl std::fmt::Display for PlaneRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let axis = ["x", "y", "z"].get(self.axis).copied().unwrap_or("?");
        write!(
            f,
            "{axis} = {} for groups {}..{}",
            self.pos,
            self.first,
            self.first + self.count
        )
    }
}

/// Planes as an error message lists them: "x = 33 for groups 0..2; ...".
pub fn planes_text(planes: &[PlaneRecord]) -> String {
    let v: Vec<String> = planes.iter().map(|p| p.to_string()).collect();
    v.join("; ")
}

impl PlaneRecord {
    /// The records of a tree's planes.
    pub fn of(planes: &Planes) -> Vec<PlaneRecord> {
        planes
            .iter()
            .map(|&(first, count, p)| PlaneRecord {
                first,
                count,
                axis: p.axis,
                pos: p.pos,
            })
            .collect()
    }
    /// Back to planes.
    pub fn planes(recs: &[PlaneRecord]) -> Planes {
        recs.iter()
            .map(|r| {
                (
                    r.first,
                    r.count,
                    Plane {
                        axis: r.axis,
                        pos: r.pos,
                    },
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::{clipped_area, Search};

    /// Both searches find the same index: at every limit below, on and
    /// above each value of runs with flat stretches (depth that does not
    /// grow through transparent samples), at every length.
    #[test]
    fn galloping_finds_what_the_binary_search_finds() {
        for n in 1..40usize {
            let mut d: Vec<f64> = (0..n).map(|i| ((i * 7 % 5) / 2 + i / 3) as f64).collect();
            d.sort_by(f64::total_cmp);
            let s: Vec<[f64; 2]> = d.iter().map(|&v| [v, -v]).collect();
            for &v in &d {
                for limit in [v - 0.5, v, v + 0.5, f64::INFINITY, -1.0] {
                    let (a, b) = (
                        Search::Binary.first_at_least(&s, limit),
                        Search::Gallop.first_at_least(&s, limit),
                    );
                    assert_eq!(a, b, "{s:?} at {limit}");
                }
            }
        }
    }

    /// The probe's pixels clip a box's outline to the screen: partly off
    /// it, wholly off it, around it, and degenerate.
    #[test]
    fn clipped_area_keeps_the_part_on_the_screen() {
        let sq = |x0: f64, y0: f64, x1: f64, y1: f64| vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)];
        let (hw, hh) = (2.0, 1.0);
        // Inside: its own area.
        assert!((clipped_area(sq(-1.0, -0.5, 1.0, 0.5), hw, hh) - 2.0).abs() < 1e-12);
        // Half off the right side: [1, 2] × [0, 1] of [1, 3] × [0, 1].
        assert!((clipped_area(sq(1.0, 0.0, 3.0, 1.0), hw, hh) - 1.0).abs() < 1e-12);
        // Off a corner: [1.5, 2] × [0.5, 1].
        assert!((clipped_area(sq(1.5, 0.5, 4.0, 3.0), hw, hh) - 0.25).abs() < 1e-12);
        // Wholly off, and around the screen (its area, 4 × 2).
        assert_eq!(clipped_area(sq(2.5, -1.0, 3.0, 1.0), hw, hh), 0.0);
        assert!((clipped_area(sq(-9.0, -9.0, 9.0, 9.0), hw, hh) - 8.0).abs() < 1e-12);
        // A triangle across the top edge: (0, 0), (2, 2), (-2, 2) has area
        // 4; below v = 1 it keeps the triangle of height 1, area 1.
        let tri = vec![(0.0, 0.0), (2.0, 2.0), (-2.0, 2.0)];
        assert!((clipped_area(tri, hw, hh) - 1.0).abs() < 1e-12);
        // Degenerate outlines (a flat box seen edge-on): no area.
        assert_eq!(clipped_area(vec![(0.0, 0.0), (1.0, 0.5)], hw, hh), 0.0);
        assert_eq!(clipped_area(vec![(0.3, 0.2)], hw, hh), 0.0);
        assert_eq!(clipped_area(Vec::new(), hw, hh), 0.0);
    }
}
