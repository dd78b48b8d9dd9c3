//! A cost model of every stage of a frame (issue #5), calibrated on this
//! machine from a sweep's results.csv and extrapolated to N up to 4096,
//! 4096² images and real networks.
//!
//! Stage by stage, for N ranks, interleaving factor i (G = N/2^i groups,
//! M = 2^i members), a P×P image, a network of latency α and bandwidth β:
//!
//! - **render** (3.6): the samples of the whole frame, S = s_px·P² at
//!   i = 0, shrink by 2^(−i/3) (rays step 2^(i/3) farther through a
//!   member's coarser lattice) and split over N ranks; the slowest rank
//!   takes 1/(1 − ρ) of the mean, with ρ the load imbalance measured at the
//!   same G (or the largest measured G). Time = S_rank · t_sample, with
//!   t_sample and s_px measured at N = 1.
//! - **composite** (3.7): the strategy's rounds ([`Schedule`]); a rank's
//!   partial image is P²/M pixels, a round of k sends k − 1 messages
//!   holding (k − 1)/k of its current region and keeps 1/k (binary swap's
//!   fold: one message of the whole region). Only active pixels travel:
//!   a fraction φ of the dense figure, measured per dataset from the
//!   bytes the runs sent (φ ≈ 1 for the dense binary swap of old CSVs).
//!   Time = Σ_rounds ((k − 1)·α + φ·pixels·b/β + φ·pixels·t_over), b the
//!   wire bytes per pixel (16 for f32 RGBA, 8, 4), t_over measured per
//!   composited active pixel in process.
//! - **convert**: P²/N pixels · t_convert.
//! - **gather**: every rank sends its band to rank 0, φ·3·P²·(1 − 1/N)
//!   bytes into rank 0: (N − 1)·α + bytes/β + P²·t_gather.
//! - **rearrange**: P²·t_rearrange at rank 0.
//!
//! `ivr model` prints predictions as CSV; the charts compare them with the
//! measured runs (N ≤ 8) and with the shape of the paper's Table 3.
use super::results::Row;
use crate::{DriverError, Result};
use comm::strategy::{Schedule, Strategy};
use std::path::PathBuf;

/// A network: per-message latency and sustained bandwidth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Network {
    pub name: &'static str,
    pub latency_s: f64,
    pub bytes_per_s: f64,
}

/// Network presets. Bandwidths are payload rates (about 90 % of line
/// rate); latencies are typical MPI small-message latencies.
pub const NETWORKS: [Network; 6] = [
    // The paper's cluster: Fast Ethernet, MPI over TCP.
    Network {
        name: "fast-ethernet",
        latency_s: 100e-6,
        bytes_per_s: 11.2e6,
    },
    Network {
        name: "gige",
        latency_s: 40e-6,
        bytes_per_s: 112e6,
    },
    Network {
        name: "10gige",
        latency_s: 10e-6,
        bytes_per_s: 1.12e9,
    },
    Network {
        name: "100gige",
        latency_s: 3e-6,
        bytes_per_s: 11.2e9,
    },
    // InfiniBand HDR (200 Gb/s).
    Network {
        name: "infiniband",
        latency_s: 1.5e-6,
        bytes_per_s: 22e9,
    },
    // In-process ranks: no wire; copies are in the calibrated costs.
    Network {
        name: "local",
        latency_s: 0.0,
        bytes_per_s: f64::INFINITY,
    },
];

impl Network {
    /// A preset by name.
    pub fn preset(name: &str) -> Result<Network> {
        NETWORKS
            .iter()
            .copied()
            .find(|n| n.name == name)
            .ok_or_else(|| {
                DriverError::Usage(format!(
                    "network '{name}' must be one of {}",
                    NETWORKS.map(|n| n.name).join(", ")
                ))
            })
    }
}

/// Per-unit costs measured on this machine.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Seconds per ray sample of one rank (all its threads), at N = 1.
    pub t_sample: f64,
    /// Seconds per ray sample of the mean rank by group count G: smaller
    /// pieces cost more per sample (more rays per sample, less reuse).
    pub t_sample_by_groups: Vec<(usize, f64)>,
    /// Ray samples per pixel at i = 0, per dataset (measured at N = 1).
    pub samples_per_pixel: Vec<(String, f64)>,
    /// Samples walked at (N, i) over spp·P²·2^(−i/3), by dataset and G:
    /// each rank terminates its own rays early, so a split walks more
    /// samples than the whole (per-rank early termination).
    pub sample_growth: Vec<(String, usize, f64)>,
    /// Load imbalance ρ (fraction) by dataset, N and i (the voxel
    /// split of the grid).
    pub imbalance: Vec<(String, usize, u32, f64)>,
    /// The study's `balance` series (#14): ρ of the voxel split and of
    /// the cost split measured side by side, by dataset, N and i.
    pub balance_pairs: Vec<(String, usize, u32, f64, f64)>,
    /// Fraction φ of the dense compositing and gather bytes that runs
    /// sent, by dataset (sparse images send only active pixels).
    pub active: Vec<(String, f64)>,
    pub t_over: f64,
    pub t_convert: f64,
    pub t_gather: f64,
    pub t_rearrange: f64,
}

impl Default for Calibration {
    /// Figures measured on the 2-core development machine (README,
    /// portable build) for use without a results.csv.
    fn default() -> Self {
        Calibration {
            t_sample: 1.0 / 200e6,
            t_sample_by_groups: Vec::new(),
            samples_per_pixel: vec![
                ("hipip".into(), 40.0),
                ("shockwave".into(), 60.0),
                ("skull".into(), 110.0),
            ],
            sample_growth: Vec::new(),
            imbalance: Vec::new(),
            balance_pairs: Vec::new(),
            active: Vec::new(),
            t_over: 10e-9,
            t_convert: 3e-9,
            t_gather: 3e-9,
            t_rearrange: 3e-9,
        }
    }
}

/// A row's load imbalance ρ as a fraction, kept below 0.95 (the model
/// divides by 1 − ρ).
fn row_rho(r: &Row) -> f64 {
    (r.load_imbalance_pct / 100.0).clamp(0.0, 0.95)
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite() && *x > 0.0);
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// "68x68x68" → dims.
pub fn parse_dims(s: &str) -> [usize; 3] {
    let v: Vec<usize> = s.split('x').filter_map(|p| p.parse().ok()).collect();
    if v.len() == 3 {
        [v[0], v[1], v[2]]
    } else {
        [256; 3]
    }
}

/// The value of the entry whose key is nearest below `g` (else the
/// smallest key): how a table measured at G ≤ 8 extrapolates to G = 1024.
fn nearest_below<T: Copy>(entries: impl Iterator<Item = (usize, T)>, g: usize) -> Option<T> {
    let v: Vec<(usize, T)> = entries.collect();
    v.iter()
        .filter(|e| e.0 <= g)
        .max_by_key(|e| e.0)
        .or_else(|| v.iter().min_by_key(|e| e.0))
        .map(|e| e.1)
}

impl Calibration {
    /// Calibrates from the grid rows of a sweep (defaults where a figure
    /// is missing).
    pub fn from_rows(rows: &[Row]) -> Calibration {
        let d = Calibration::default();
        let g: Vec<&Row> = rows
            .iter()
            .filter(|r| r.status == "ok" && r.series == "grid")
            .collect();
        let singles: Vec<&&Row> = g.iter().filter(|r| r.ranks == 1).collect();
        let t_sample = median(
            singles
                .iter()
                .map(|r| r.render_s_max / r.samples_total as f64)
                .collect(),
        )
        .unwrap_or(d.t_sample);
        let px = |r: &Row| r.width as f64 * r.height as f64;
        // Samples per pixel from each dataset's largest single-rank image
        // (closest to what is extrapolated).
        let mut spp: Vec<(String, f64, f64)> = Vec::new();
        for r in &singles {
            let v = r.samples_total as f64 / px(r);
            match spp.iter_mut().find(|e| e.0 == r.dataset) {
                Some(e) if px(r) >= e.2 => (e.1, e.2) = (v, px(r)),
                Some(_) => {}
                None => spp.push((r.dataset.clone(), v, px(r))),
            }
        }
        let mut samples_per_pixel: Vec<(String, f64)> =
            spp.into_iter().map(|(d, v, _)| (d, v)).collect();
        for e in d.samples_per_pixel {
            if !samples_per_pixel.iter().any(|s| s.0 == e.0) {
                samples_per_pixel.push(e);
            }
        }
        let multi: Vec<&&Row> = g.iter().filter(|r| r.ranks > 1).collect();
        let groups = |r: &Row| r.ranks >> r.interleave;
        let imbalance = multi
            .iter()
            .map(|r| (r.dataset.clone(), r.ranks, r.interleave, row_rho(r)))
            .collect();
        // The balance series: each (dataset, N, i) rendered with both
        // splits in one sweep.
        let bal: Vec<&Row> = rows
            .iter()
            .filter(|r| r.status == "ok" && r.series == "balance")
            .collect();
        let mut balance_pairs = Vec::new();
        for c in bal.iter().filter(|r| r.balance == "cost") {
            let v = bal.iter().find(|r| {
                r.balance == "voxels"
                    && r.dataset == c.dataset
                    && r.ranks == c.ranks
                    && r.interleave == c.interleave
            });
            if let Some(v) = v {
                balance_pairs.push((
                    c.dataset.clone(),
                    c.ranks,
                    c.interleave,
                    row_rho(v),
                    row_rho(c),
                ));
            }
        }
        let mut gs: Vec<usize> = multi.iter().map(|r| groups(r)).collect();
        gs.sort_unstable();
        gs.dedup();
        // Mean rank's seconds per sample: (1 − ρ)·max is the mean render.
        let t_sample_by_groups = gs
            .iter()
            .filter_map(|&gc| {
                median(
                    multi
                        .iter()
                        .filter(|r| groups(r) == gc)
                        .map(|r| {
                            r.render_s_max * (1.0 - row_rho(r))
                                / (r.samples_total as f64 / r.ranks as f64)
                        })
                        .collect(),
                )
                .map(|t| (gc, t))
            })
            .collect();
        let base = |r: &Row| -> Option<f64> {
            let s = samples_per_pixel.iter().find(|e| e.0 == r.dataset)?.1;
            Some(s * px(r) * 2f64.powf(-(r.interleave as f64) / 3.0))
        };
        let mut sample_growth = Vec::new();
        for dname in samples_per_pixel.iter().map(|e| e.0.clone()) {
            for &gc in &gs {
                let v = median(
                    multi
                        .iter()
                        .filter(|r| r.dataset == dname && groups(r) == gc)
                        .filter_map(|r| Some(r.samples_total as f64 / base(r)?))
                        .collect(),
                );
                if let Some(v) = v {
                    sample_growth.push((dname.clone(), gc, v));
                }
            }
        }
        let per = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<f64> {
            g.iter().filter_map(|r| f(r)).collect()
        };
        // φ of a row: the bytes it sent over what a dense run of its
        // strategy would have sent.
        let phi = |r: &Row| -> Option<f64> {
            if r.ranks < 2 {
                return None;
            }
            let m = 1usize << r.interleave;
            let sched = r.strategy().compositor().schedule(groups(r));
            let dense =
                m as f64 * dense_total_pixels(&sched, groups(r), px(r) / m as f64) * row_bpp(r)
                    + 3.0 * px(r) * (1.0 - 1.0 / r.ranks as f64);
            Some(r.bytes_sent as f64 / dense)
        };
        let mut active = Vec::new();
        for dname in samples_per_pixel.iter().map(|e| e.0.clone()) {
            if let Some(v) = median(
                multi
                    .iter()
                    .filter(|r| r.dataset == dname)
                    .filter_map(|r| phi(r))
                    .collect(),
            ) {
                active.push((dname, v));
            }
        }
        let t_over = median(per(&|r| {
            let m = (1usize << r.interleave) as f64;
            let sched = r.strategy().compositor().schedule(groups(r));
            let pixels = dense_pixels(&sched, px(r) / m) * phi(r)?;
            (pixels > 0.0).then(|| r.composite_s / pixels)
        }))
        .unwrap_or(d.t_over);
        let t_convert =
            median(per(&|r| Some(r.convert_s / (px(r) / r.ranks as f64)))).unwrap_or(d.t_convert);
        let t_gather =
            median(per(&|r| (r.ranks > 1).then(|| r.gather_s / px(r)))).unwrap_or(d.t_gather);
        let t_rearrange = median(per(&|r| Some(r.rearrange_s / px(r)))).unwrap_or(d.t_rearrange);
        Calibration {
            t_sample,
            t_sample_by_groups,
            samples_per_pixel,
            sample_growth,
            imbalance,
            balance_pairs,
            active,
            t_over,
            t_convert,
            t_gather,
            t_rearrange,
        }
    }

    fn spp(&self, dataset: &str, dims: [usize; 3]) -> f64 {
        self.samples_per_pixel
            .iter()
            .find(|e| e.0 == dataset)
            .map(|e| e.1)
            // Unknown data: the diagonal in voxels at step 0.5 is twice
            // the longest ray; half of it is a mean ray through a box.
            .unwrap_or_else(|| dims.iter().map(|&d| (d * d) as f64).sum::<f64>().sqrt())
    }

    fn growth(&self, dataset: &str, g: usize) -> f64 {
        if g <= 1 {
            return 1.0;
        }
        // This dataset's growth at the nearest G below, else the median
        // of the other datasets' (data never measured split).
        nearest_below(
            self.sample_growth
                .iter()
                .filter(|e| e.0 == dataset)
                .map(|e| (e.1, e.2)),
            g,
        )
        .or_else(|| {
            let gg = nearest_below(self.sample_growth.iter().map(|e| (e.1, e.1)), g)?;
            median(
                self.sample_growth
                    .iter()
                    .filter(|e| e.1 == gg)
                    .map(|e| e.2)
                    .collect(),
            )
        })
        .unwrap_or(1.0)
    }

    /// φ of a dataset; data never measured: the median of the others,
    /// else dense.
    fn phi(&self, dataset: &str) -> f64 {
        self.active
            .iter()
            .find(|e| e.0 == dataset)
            .map(|e| e.1)
            .or_else(|| median(self.active.iter().map(|e| e.1).collect()))
            .unwrap_or(1.0)
    }

    /// The calibration of a frame rendered with `split` (#14: "the cost
    /// model of the renderer uses the balanced split"). The voxel split
    /// is the grid's own. For the cost split ρ at (dataset, N, i) is the
    /// cost split's measured there by the balance series, else the
    /// grid's ρ scaled by the median ratio cost/voxels of that dataset's
    /// balance pairs (of all datasets' where it has none); with no
    /// balance series at all it stays the grid's (nothing says
    /// otherwise).
    pub fn with_split(&self, split: crate::prepare::BalanceMode) -> Calibration {
        if split == crate::prepare::BalanceMode::Voxels || self.balance_pairs.is_empty() {
            return self.clone();
        }
        // A perfectly balanced cost split (ratio 0) counts too, which
        // `median` (of positive figures) would drop.
        let ratio = |d: Option<&str>| {
            let mut v: Vec<f64> = self
                .balance_pairs
                .iter()
                .filter(|p| d.is_none_or(|d| p.0 == d) && p.3 > 0.0)
                .map(|p| p.4 / p.3)
                .filter(|r| r.is_finite() && *r >= 0.0)
                .collect();
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied()
        };
        let all = ratio(None).unwrap_or(1.0);
        let mut c = self.clone();
        for e in &mut c.imbalance {
            e.3 = match self
                .balance_pairs
                .iter()
                .find(|p| p.0 == e.0 && p.1 == e.1 && p.2 == e.2)
            {
                Some(p) => p.4,
                None => (e.3 * ratio(Some(&e.0)).unwrap_or(all)).clamp(0.0, 0.95),
            };
        }
        for p in &self.balance_pairs {
            if !c
                .imbalance
                .iter()
                .any(|e| e.0 == p.0 && e.1 == p.1 && e.2 == p.2)
            {
                c.imbalance.push((p.0.clone(), p.1, p.2, p.4));
            }
        }
        c
    }

    fn t_sample_at(&self, g: usize) -> f64 {
        if g <= 1 {
            return self.t_sample;
        }
        nearest_below(self.t_sample_by_groups.iter().copied(), g).unwrap_or(self.t_sample)
    }

    fn rho(&self, dataset: &str, n: usize, i: u32) -> f64 {
        let same: Vec<&(String, usize, u32, f64)> =
            self.imbalance.iter().filter(|e| e.0 == dataset).collect();
        if let Some(e) = same.iter().find(|e| e.1 == n && e.2 == i) {
            return e.3;
        }
        // The same group count G = N/2^i at the nearest N below.
        let g = n >> i;
        nearest_below(
            same.iter().filter(|e| e.1 >> e.2 == g).map(|e| (e.1, e.3)),
            n,
        )
        .or_else(|| nearest_below(same.iter().map(|e| (e.1 >> e.2, e.3)), g))
        // Data never measured split: the other datasets' median at this
        // (N, i), else at this G.
        .or_else(|| {
            median(
                self.imbalance
                    .iter()
                    .filter(|e| e.1 == n && e.2 == i)
                    .map(|e| e.3)
                    .collect(),
            )
        })
        .or_else(|| {
            median(
                self.imbalance
                    .iter()
                    .filter(|e| e.1 >> e.2 == g)
                    .map(|e| e.3)
                    .collect(),
            )
        })
        .unwrap_or(0.0)
    }
}

/// Predicted stage times of one frame (seconds).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Prediction {
    pub render_s: f64,
    pub composite_s: f64,
    pub convert_s: f64,
    pub gather_s: f64,
    pub rearrange_s: f64,
    /// Compositing bytes the busiest rank sends.
    pub composite_bytes_per_rank: f64,
}

impl Prediction {
    /// The whole frame (stages in sequence).
    pub fn frame_s(&self) -> f64 {
        self.render_s + self.composite_s + self.convert_s + self.gather_s + self.rearrange_s
    }
    /// Seconds per frame at steady state with overlap (#10): the render
    /// of frame k + 1 runs beside frame k's compositing, conversion,
    /// gather and rearrange, so the slower half sets the pace.
    pub fn period_s(&self) -> f64 {
        crate::frame::pipeline::steady_period(
            self.render_s,
            self.composite_s + self.convert_s + self.gather_s + self.rearrange_s,
        )
    }
}

/// Predicts one frame (f32 partial images on the wire).
pub fn predict(
    c: &Calibration,
    net: &Network,
    dataset: &str,
    dims: [usize; 3],
    p: u32,
    n: usize,
    i: u32,
) -> Prediction {
    predict_for(c, net, dataset, dims, p, n, i, 16.0, Strategy::default())
}

/// Wire bytes per pixel of a row's precision (f32 for old rows).
fn row_bpp(r: &Row) -> f64 {
    comm::strategy::Precision::parse(&r.precision)
        .map(|p| p.bytes_per_pixel() as f64)
        .unwrap_or(16.0)
}

/// Pixels the busiest rank sends (and blends) in the rounds of `s`
/// starting from a region of `region` pixels, each round's (k, pixels):
/// the fold first (the front rank of a folded pair blends its partner's
/// whole region), then (k − 1)/k of the region per round.
fn rounds_of(s: &Schedule, region: f64) -> Vec<(usize, f64)> {
    let mut v = Vec::new();
    if s.folded > 0 {
        v.push((2, region));
    }
    let mut r = region;
    for &k in &s.factors {
        v.push((k, r * (k - 1) as f64 / k as f64));
        r /= k as f64;
    }
    v
}

/// Dense pixels the busiest rank sends (and blends) in all rounds of `s`.
fn dense_pixels(s: &Schedule, region: f64) -> f64 {
    rounds_of(s, region).iter().map(|e| e.1).sum()
}

/// Dense pixels all G ranks of one local id send: the folded ranks one
/// whole region each, the others their rounds.
fn dense_total_pixels(s: &Schedule, g: usize, region: f64) -> f64 {
    let rounds: f64 = rounds_of(
        &Schedule {
            folded: 0,
            ..s.clone()
        },
        region,
    )
    .iter()
    .map(|e| e.1)
    .sum();
    s.folded as f64 * region + (g - s.folded) as f64 * rounds
}

/// Predicts one frame with `bpp` bytes per partial-image pixel and a
/// compositing strategy.
#[allow(clippy::too_many_arguments)] // the model's inputs, each a table column
pub fn predict_for(
    c: &Calibration,
    net: &Network,
    dataset: &str,
    dims: [usize; 3],
    p: u32,
    n: usize,
    i: u32,
    bpp: f64,
    strategy: Strategy,
) -> Prediction {
    let px = p as f64 * p as f64;
    let m = (1usize << i) as f64;
    let g = (n >> i).max(1);
    let nf = n as f64;
    let samples = c.spp(dataset, dims) * px * 2f64.powf(-(i as f64) / 3.0) * c.growth(dataset, g);
    let rho = c.rho(dataset, n, i);
    let render_s = samples / nf / (1.0 - rho) * c.t_sample_at(g);
    let phi = c.phi(dataset);
    let sched = strategy.compositor().schedule(g);
    let (mut composite_s, mut bytes) = (0.0, 0.0);
    for (k, dense) in rounds_of(&sched, px / m) {
        let pixels = dense * phi;
        composite_s +=
            (k - 1) as f64 * net.latency_s + pixels * bpp / net.bytes_per_s + pixels * c.t_over;
        bytes += pixels * bpp;
    }
    let gather_bytes = phi * 3.0 * px * (1.0 - 1.0 / nf);
    let gather_s = if n > 1 {
        (nf - 1.0) * net.latency_s + gather_bytes / net.bytes_per_s + px * c.t_gather
    } else {
        0.0
    };
    Prediction {
        render_s,
        composite_s,
        convert_s: px / nf * c.t_convert,
        gather_s,
        rearrange_s: px * c.t_rearrange,
        composite_bytes_per_rank: bytes,
    }
}

/// Dims of a built-in dataset (for predictions without a row to read
/// them from).
pub fn dataset_dims(d: &str) -> [usize; 3] {
    match d {
        "hipip" => [68; 3],
        "shockwave" => [128; 3],
        _ => [256; 3],
    }
}

/// How the model is validated out of sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Holdout {
    /// Calibrate on every size but the largest, predict the largest.
    LargestSize,
    /// For each dataset, calibrate on the others (plus its own N = 1
    /// frames, which a user always has) and predict its N > 1 rows.
    EachDataset,
}

/// One out-of-sample prediction of a measured row.
#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    pub dataset: String,
    pub size: u32,
    pub ranks: usize,
    pub interleave: u32,
    pub measured: [f64; 6],
    pub predicted: [f64; 6],
}

/// Stage names of [`Check`]'s arrays.
pub const STAGES: [&str; 6] = [
    "render",
    "composite",
    "convert",
    "gather",
    "rearrange",
    "frame",
];

fn stages_of_row(r: &Row) -> [f64; 6] {
    [
        r.render_s_max,
        r.composite_s,
        r.convert_s,
        r.gather_s,
        r.rearrange_s,
        r.frame_s_emulated,
    ]
}

fn stages_of(p: &Prediction) -> [f64; 6] {
    [
        p.render_s,
        p.composite_s,
        p.convert_s,
        p.gather_s,
        p.rearrange_s,
        p.frame_s(),
    ]
}

/// Predicts held-out grid rows (N > 1, in process) from a calibration on
/// the others.
pub fn validate(rows: &[Row], holdout: Holdout) -> Vec<Check> {
    let g: Vec<&Row> = rows
        .iter()
        .filter(|r| r.status == "ok" && r.series == "grid")
        .collect();
    let local = Network::preset("local").expect("preset exists");
    let check = |cal: &Calibration, r: &Row| Check {
        dataset: r.dataset.clone(),
        size: r.width,
        ranks: r.ranks,
        interleave: r.interleave,
        measured: stages_of_row(r),
        // The row's own strategy and wire precision.
        predicted: stages_of(&predict_for(
            cal,
            &local,
            &r.dataset,
            parse_dims(&r.dims),
            r.width,
            r.ranks,
            r.interleave,
            row_bpp(r),
            r.strategy(),
        )),
    };
    let mut out = Vec::new();
    match holdout {
        Holdout::LargestSize => {
            let Some(big) = g.iter().map(|r| r.width).max() else {
                return out;
            };
            let train: Vec<Row> = g
                .iter()
                .filter(|r| r.width < big)
                .map(|r| (*r).clone())
                .collect();
            if train.is_empty() {
                return out;
            }
            let cal = Calibration::from_rows(&train);
            for r in g.iter().filter(|r| r.width == big && r.ranks > 1) {
                out.push(check(&cal, r));
            }
        }
        Holdout::EachDataset => {
            let mut ds: Vec<&str> = g.iter().map(|r| r.dataset.as_str()).collect();
            ds.sort_unstable();
            ds.dedup();
            if ds.len() < 2 {
                return out;
            }
            for d in ds {
                let train: Vec<Row> = g
                    .iter()
                    .filter(|r| r.dataset != d || r.ranks == 1)
                    .map(|r| (*r).clone())
                    .collect();
                let cal = Calibration::from_rows(&train);
                for r in g.iter().filter(|r| r.dataset == d && r.ranks > 1) {
                    out.push(check(&cal, r));
                }
            }
        }
    }
    out
}

/// Per stage: the median relative error |predicted − measured| /
/// measured over the checks where the stage took measurable time
/// (≥ 0.5 ms), and how many predictions were too low.
pub fn stage_errors(checks: &[Check]) -> Vec<(&'static str, Option<f64>, usize, usize)> {
    (0..STAGES.len())
        .map(|k| {
            let pairs: Vec<(f64, f64)> = checks
                .iter()
                .map(|c| (c.measured[k], c.predicted[k]))
                .filter(|p| p.0 >= 5e-4)
                .collect();
            let errs: Vec<f64> = pairs.iter().map(|p| (p.1 - p.0).abs() / p.0).collect();
            let low = pairs.iter().filter(|p| p.1 < p.0).count();
            let mut e = errs.clone();
            e.sort_by(f64::total_cmp);
            (STAGES[k], e.get(e.len() / 2).copied(), low, pairs.len())
        })
        .collect()
}

/// `ivr model`: the calibration source and the grid to predict.
#[derive(Clone, Debug)]
pub struct ModelJob {
    /// Calibrate from this results.csv (None: built-in figures).
    pub results: Option<PathBuf>,
    pub networks: Vec<Network>,
    pub datasets: Vec<String>,
    pub sizes: Vec<u32>,
    /// Largest N (predictions at the powers of two below it and at it).
    pub max_ranks: usize,
    /// The Kd split the predicted frames use (`Calibration::with_split`).
    pub balance: crate::prepare::BalanceMode,
}

/// `ivr model`: predictions as CSV.
pub fn run(a: &ModelJob) -> Result<()> {
    let cal = match &a.results {
        Some(p) => Calibration::from_rows(&super::results::read_csv(p)?),
        None => Calibration::default(),
    };
    if a.balance != crate::prepare::BalanceMode::Voxels && cal.balance_pairs.is_empty() {
        return Err(DriverError::Usage(format!(
            "--balance {}: the calibration has no balance series to say what that split's imbalance is; give --results with a sweep's results.csv that has one (every full sweep does)",
            a.balance.name()
        )));
    }
    let cal = cal.with_split(a.balance);
    if a.max_ranks == 0 || a.max_ranks > 1 << 20 {
        return Err(DriverError::Usage(format!(
            "--max-ranks {} must be between 1 and 2^20",
            a.max_ranks
        )));
    }
    let (nets, datasets, sizes) = (&a.networks, &a.datasets, &a.sizes);
    let mut out = String::from(
        "network,dataset,size,ranks,interleave,render_s,composite_s,convert_s,gather_s,rearrange_s,frame_s,frames_per_s,composite_bytes_per_rank,compositor,balance\n",
    );
    for net in nets {
        for d in datasets {
            let dims = dataset_dims(d);
            for &p in sizes {
                // Powers of two up to the largest N, and it.
                let mut ns: Vec<usize> = (0..=20)
                    .map(|e| 1usize << e)
                    .filter(|&n| n <= a.max_ranks)
                    .collect();
                if !ns.contains(&a.max_ranks) {
                    ns.push(a.max_ranks);
                }
                for n in ns {
                    for i in 0..=n.trailing_zeros() {
                        for c in Strategy::ALL {
                            let q = predict_for(&cal, net, d, dims, p, n, i, 16.0, c);
                            out += &format!(
                                "{},{d},{p},{n},{i},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.3},{:.0},{},{}\n",
                                net.name,
                                q.render_s,
                                q.composite_s,
                                q.convert_s,
                                q.gather_s,
                                q.rearrange_s,
                                q.frame_s(),
                                1.0 / q.period_s().max(1e-12),
                                q.composite_bytes_per_rank,
                                c.name(),
                                a.balance.name()
                            );
                        }
                    }
                }
            }
        }
    }
    crate::emit(&out)
}
