//! Which Kd split a prepare or a render uses (issue #14; Garcia & Shen
//! 2002, 3.3 and section 5): the paper's voxel medians, or planes that
//! share the estimated ray-casting work of the frame in proportion to the
//! groups on each side ([`comm::partition::Balance`]).
//!
//! The estimate ([`Probe`]) is a coarse ray march of the frame's view
//! over blocks of [`COST_EDGE`]³ cells: one streaming pass over the input
//! gives every block its value range and mean opacity
//! (`kernel::ranges`); a block the transfer function leaves transparent
//! over its whole range is skipped by the kernel and costs
//! [`EMPTY_COST`] of a sampled one; in a sampled block a ray's
//! transmittance falls with the block's mean opacity and the ray stops
//! at the frame's early-termination threshold, *counted from the entry
//! into the box*, as each rank terminates on its own segment (3.6). That
//! is why the work of a box is not the sum of its blocks' and why the
//! view matters: at the default view a box behind the skull's front
//! bone renders the whole brain that a front box never reaches.
//!
//! Under MPI each process reads 1/W of the block rows and the block
//! table is all-gathered, so every rank computes the same planes from
//! the same numbers (the march is deterministic: rays are summed in
//! order).
use crate::{DriverError, Result};

use comm::partition::{self, Balance, KdBox, Layout, Plane, Planes};
use comm::Communicator;
use glam::DVec3;
use kernel::camera::{Camera, CameraSpec};
use kernel::source::VoxelSource;
use kernel::transfer::{classified_alpha_zero, TransferFunction};

/// Edge of a cost block in cells. Measured on skull, hipip and
/// shockwave at N = 8 (scripts/balance_table.sh, the samples each rank
/// evaluates): 16 balanced all three better than 8 or 4 (finer blocks
/// average opacity over fewer voxels and the march sees noise); the
/// table of a 2048³ volume is then 2 M entries.
pub const COST_EDGE: usize = 16;

/// Work of a skipped sample relative to an evaluated one. A skipped
/// brick costs each ray that crosses it a block jump (a table lookup and
/// a ray–box exit, the work of about one sample) against about E/step
/// evaluated samples: 1/32 for the kernel's 16³ blocks at step 0.5.
pub const EMPTY_COST: f64 = 1.0 / 32.0;

/// Probe rays per side of the view's square over the volume (its
/// bounding sphere): 32² rays cross every 16³ block face of a 256³
/// volume seen along an axis about once, at a few million block steps
/// per split.
pub const PROBE_RAYS: usize = 32;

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
    pub step: f64,
    pub ert: f64,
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
    let cells = src.dims().map(|d| d as i64 - 1);
    match mode {
        BalanceMode::Voxels => Split::voxels(cells, layout),
        // One group: nothing to place.
        BalanceMode::Cost if layout.g() == 1 => Ok(Split {
            mode,
            planes: Vec::new(),
        }),
        BalanceMode::Cost => {
            let probe = Probe::new(src, tf, view, comm)?;
            let work = |b: &KdBox| probe.work(b);
            Ok(Split {
                mode,
                planes: partition::kd_tree_with(cells, layout.g(), &Balance::Measure(&work))?.1,
            })
        }
    }
}

/// The coarse model of a frame's ray-casting work (module comment).
pub struct Probe {
    edge: usize,
    blocks: [usize; 3],
    /// Per block: skipped by the kernel (transparent over its range).
    empty: Vec<bool>,
    /// Per block: −ln(1 − mean opacity) per cell of path.
    tau: Vec<f64>,
    /// Ray direction in cell units (spacing divided out), unit length.
    dir: DVec3,
    /// Ray origins, before the volume along `dir`.
    origins: Vec<DVec3>,
    /// Samples per cell of path.
    density: f64,
    /// Transmittance at which a ray stops (1 − ERT; 0: never).
    stop: f64,
}

impl Probe {
    /// Reads the block table of `src` (1/W of it per process of `comm`)
    /// and sets up the probe rays of `view`.
    pub fn new(
        src: &dyn VoxelSource,
        tf: &TransferFunction,
        view: &FrameView,
        comm: Option<&dyn Communicator>,
    ) -> Result<Self> {
        let dims = src.dims();
        let edge = COST_EDGE;
        let blocks = kernel::ranges::block_counts(dims, edge);
        let per_row = blocks[0] * blocks[1];
        let alpha: Vec<f32> = tf.table.iter().map(|e| e[3]).collect();
        // Process p of W reads block rows [p·B/W, (p+1)·B/W).
        let (p, w) = comm.map(|c| (c.rank(), c.size())).unwrap_or((0, 1));
        let share = |q: usize| blocks[2] * q / w..blocks[2] * (q + 1) / w;
        let mine = kernel::ranges::block_ranges(src, edge, share(p), &alpha)?;
        let (minmax, mean): (Vec<[u8; 2]>, Vec<f32>) = match comm {
            Some(c) if w > 1 => {
                let rows = |q: usize| share(q).len() * per_row;
                let mm_lens: Vec<usize> = (0..w).map(|q| rows(q) * 2).collect();
                let mean_lens: Vec<usize> = (0..w).map(|q| rows(q) * 4).collect();
                let mm = comm::gather::allgather(c, bytemuck::cast_slice(&mine.minmax), &mm_lens)?;
                let me = comm::gather::allgather(c, bytemuck::cast_slice(&mine.mean), &mean_lens)?;
                (
                    bytemuck::pod_collect_to_vec(&mm),
                    bytemuck::pod_collect_to_vec(&me),
                )
            }
            _ => (mine.minmax, mine.mean),
        };
        let empty = minmax
            .iter()
            .map(|&[mn, mx]| classified_alpha_zero(&alpha, mn, mx))
            .collect();
        let tau = mean
            .iter()
            .map(|&a| -(1.0 - (a as f64).min(1.0 - 1e-9)).ln())
            .collect();
        let spacing = src.spacing();
        let cells = dims.map(|d| d as i64 - 1);
        let hi = DVec3::new(
            cells[0] as f64 * spacing[0],
            cells[1] as f64 * spacing[1],
            cells[2] as f64 * spacing[2],
        );
        let cam = Camera::new(view.camera, DVec3::ZERO, hi)?;
        // Perspective rays fan out from the eye; the probe marches them
        // parallel to the view axis (the work of a box changes little).
        let s = DVec3::from_array(spacing);
        let dir = (cam.forward / s).normalize();
        let c = DVec3::new(cells[0] as f64, cells[1] as f64, cells[2] as f64);
        let (centre, r) = (c / 2.0, c.length() / 2.0 + 1.0);
        let u = dir.any_orthonormal_vector();
        let v = dir.cross(u);
        let n = PROBE_RAYS;
        let origins = (0..n * n)
            .map(|k| {
                let (a, b) = ((k % n) as f64, (k / n) as f64);
                let (x, y) = (
                    (a + 0.5) / n as f64 * 2.0 - 1.0,
                    (b + 0.5) / n as f64 * 2.0 - 1.0,
                );
                centre + u * (x * r) + v * (y * r) - dir * r
            })
            .collect();
        Ok(Probe {
            edge,
            blocks,
            empty,
            tau,
            dir,
            origins,
            density: 1.0 / view.step.max(1e-6),
            stop: (1.0 - view.ert).max(0.0),
        })
    }

    /// The estimated work of the ranks of a box: evaluated samples (and
    /// [`EMPTY_COST`] per skipped one) of every probe ray over its
    /// segment in the box, each ray starting transparent at the box.
    pub fn work(&self, b: &KdBox) -> f64 {
        use rayon::prelude::*;
        let per_ray: Vec<f64> = self.origins.par_iter().map(|&o| self.ray(o, b)).collect();
        per_ray.iter().sum()
    }

    fn ray(&self, o: DVec3, b: &KdBox) -> f64 {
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
        let edge = self.edge as f64;
        let h = edge / 2.0;
        let (mut t, mut trans, mut work) = (t0, 1.0f64, 0.0);
        while t < t1 {
            let len = h.min(t1 - t);
            let p = o + d * (t + len / 2.0);
            let k = [0, 1, 2].map(|a| ((p[a] / edge).max(0.0) as usize).min(self.blocks[a] - 1));
            let idx = (k[2] * self.blocks[1] + k[1]) * self.blocks[0] + k[0];
            let samples = len * self.density;
            if self.empty[idx] {
                work += samples * EMPTY_COST;
            } else {
                let tau = self.tau[idx] * len;
                let after = trans * (-tau).exp();
                if after <= self.stop {
                    // Stops inside this step: the samples up to the
                    // threshold count.
                    work += samples * (trans / self.stop.max(1e-300)).ln() / tau.max(1e-300);
                    return work;
                }
                work += samples;
                trans = after;
            }
            t += len;
        }
        work
    }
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
