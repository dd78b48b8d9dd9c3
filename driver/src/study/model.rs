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
//! - **composite** (3.7): log2 G binary-swap stages; a rank's partial
//!   image is P²/M pixels, stage s sends and receives half of its current
//!   region, P²/(M·2^(s+1)) pixels of b bytes (16 for f32 RGBA, 8, 4).
//!   Time = Σ_s (α + bytes_s/β) + pixels·t_over, t_over measured per
//!   composited pixel in process (it includes the in-process copy, so the
//!   model is slightly pessimistic on real networks).
//! - **convert**: P²/N pixels · t_convert.
//! - **gather**: a binomial tree into rank 0, log2 N rounds, 3·P²·(1 − 1/N)
//!   bytes into rank 0: log2 N·α + bytes/β + P²·t_gather (copies).
//! - **rearrange**: P²·t_rearrange at rank 0.
//!
//! `ivr model` prints predictions as CSV; the charts compare them with the
//! measured runs (N ≤ 8) and with the shape of the paper's Table 3.
use super::results::Row;
use crate::{DriverError, Result};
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
    fn send(&self, bytes: f64) -> f64 {
        self.latency_s + bytes / self.bytes_per_s
    }
}

/// Per-unit costs measured on this machine.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Seconds per ray sample of one rank (all its threads).
    pub t_sample: f64,
    /// Ray samples per pixel at i = 0, per dataset (measured at N = 1).
    pub samples_per_pixel: Vec<(String, f64)>,
    /// Load imbalance ρ (fraction) by dataset and G.
    pub imbalance: Vec<(String, usize, f64)>,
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
            samples_per_pixel: vec![
                ("hipip".into(), 40.0),
                ("shockwave".into(), 60.0),
                ("skull".into(), 110.0),
            ],
            imbalance: Vec::new(),
            t_over: 10e-9,
            t_convert: 3e-9,
            t_gather: 3e-9,
            t_rearrange: 3e-9,
        }
    }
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
        let mut spp: Vec<(String, f64)> = Vec::new();
        for r in &singles {
            let px = (r.width as f64) * (r.height as f64);
            let v = r.samples_total as f64 / px;
            match spp.iter_mut().find(|e| e.0 == r.dataset) {
                // Keep the largest size's figure (closest to what is
                // extrapolated).
                Some(e) if r.width as f64 * r.width as f64 >= px => e.1 = v,
                Some(_) => {}
                None => spp.push((r.dataset.clone(), v)),
            }
        }
        for e in d.samples_per_pixel {
            if !spp.iter().any(|s| s.0 == e.0) {
                spp.push(e);
            }
        }
        let mut imbalance = Vec::new();
        for r in g.iter().filter(|r| r.ranks > 1) {
            let gcount = r.ranks >> r.interleave;
            let rho = (r.load_imbalance_pct / 100.0).clamp(0.0, 0.95);
            imbalance.push((r.dataset.clone(), gcount, rho));
        }
        let per = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<f64> {
            g.iter().filter_map(|r| f(r)).collect()
        };
        let t_over = median(per(&|r| {
            let m = (1usize << r.interleave) as f64;
            let stages = r.composite_stages as i32;
            (stages > 0).then(|| {
                let px = r.width as f64 * r.height as f64 / m * (1.0 - 0.5f64.powi(stages));
                r.composite_s / px
            })
        }))
        .unwrap_or(d.t_over);
        let px = |r: &Row| r.width as f64 * r.height as f64;
        let t_convert =
            median(per(&|r| Some(r.convert_s / (px(r) / r.ranks as f64)))).unwrap_or(d.t_convert);
        let t_gather =
            median(per(&|r| (r.ranks > 1).then(|| r.gather_s / px(r)))).unwrap_or(d.t_gather);
        let t_rearrange = median(per(&|r| Some(r.rearrange_s / px(r)))).unwrap_or(d.t_rearrange);
        Calibration {
            t_sample,
            samples_per_pixel: spp,
            imbalance,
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
            // Unknown data: half the diagonal at step 0.5 voxels.
            .unwrap_or_else(|| {
                let diag = dims.iter().map(|&d| (d * d) as f64).sum::<f64>().sqrt();
                diag
            })
    }

    fn rho(&self, dataset: &str, g: usize) -> f64 {
        let same: Vec<&(String, usize, f64)> =
            self.imbalance.iter().filter(|e| e.0 == dataset).collect();
        if let Some(e) = same.iter().find(|e| e.1 == g) {
            return e.2;
        }
        same.iter()
            .filter(|e| e.1 <= g)
            .max_by_key(|e| e.1)
            .map(|e| e.2)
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
    pub composite_bytes_per_rank: f64,
}

impl Prediction {
    /// The whole frame (stages in sequence).
    pub fn frame_s(&self) -> f64 {
        self.render_s + self.composite_s + self.convert_s + self.gather_s + self.rearrange_s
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
    predict_with(c, net, dataset, dims, p, n, i, 16.0)
}

/// Predicts one frame with `bpp` bytes per partial-image pixel.
#[allow(clippy::too_many_arguments)] // the model's inputs, each a table column
pub fn predict_with(
    c: &Calibration,
    net: &Network,
    dataset: &str,
    dims: [usize; 3],
    p: u32,
    n: usize,
    i: u32,
    bpp: f64,
) -> Prediction {
    let px = p as f64 * p as f64;
    let m = (1usize << i) as f64;
    let g = (n >> i).max(1);
    let nf = n as f64;
    let samples = c.spp(dataset, dims) * px * 2f64.powf(-(i as f64) / 3.0);
    let rho = c.rho(dataset, g);
    let render_s = samples / nf / (1.0 - rho) * c.t_sample;
    let stages = g.trailing_zeros();
    let (mut composite_s, mut bytes) = (0.0, 0.0);
    for s in 0..stages {
        let pixels = px / m / 2f64.powi(s as i32 + 1);
        composite_s += net.send(pixels * bpp) + pixels * c.t_over;
        bytes += pixels * bpp;
    }
    let rounds = n.trailing_zeros() as f64;
    let gather_bytes = 3.0 * px * (1.0 - 1.0 / nf);
    let gather_s = if n > 1 {
        rounds * net.latency_s + gather_bytes / net.bytes_per_s + px * c.t_gather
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

/// `ivr model`: the calibration source and the grid to predict.
#[derive(Clone, Debug)]
pub struct ModelJob {
    /// Calibrate from this results.csv (None: built-in figures).
    pub results: Option<PathBuf>,
    pub networks: Vec<Network>,
    pub datasets: Vec<String>,
    pub sizes: Vec<u32>,
    /// Largest N (a power of two).
    pub max_ranks: usize,
}

/// `ivr model`: predictions as CSV.
pub fn run(a: &ModelJob) -> Result<()> {
    let cal = match &a.results {
        Some(p) => Calibration::from_rows(&super::results::read_csv(p)?),
        None => Calibration::default(),
    };
    if a.max_ranks == 0 || !a.max_ranks.is_power_of_two() || a.max_ranks > 1 << 20 {
        return Err(DriverError::Usage(format!(
            "--max-ranks {} must be a power of two up to 2^20",
            a.max_ranks
        )));
    }
    let (nets, datasets, sizes) = (&a.networks, &a.datasets, &a.sizes);
    let mut out = String::from(
        "network,dataset,size,ranks,interleave,render_s,composite_s,convert_s,gather_s,rearrange_s,frame_s,composite_bytes_per_rank\n",
    );
    for net in nets {
        for d in datasets {
            let dims = match d.as_str() {
                "hipip" => [68; 3],
                "shockwave" => [128; 3],
                _ => [256; 3],
            };
            for &p in sizes {
                let mut n = 1;
                while n <= a.max_ranks {
                    for i in 0..=n.trailing_zeros() {
                        let q = predict(&cal, net, d, dims, p, n, i);
                        out += &format!(
                            "{},{d},{p},{n},{i},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.0}\n",
                            net.name,
                            q.render_s,
                            q.composite_s,
                            q.convert_s,
                            q.gather_s,
                            q.rearrange_s,
                            q.frame_s(),
                            q.composite_bytes_per_rank
                        );
                    }
                    n *= 2;
                }
            }
        }
    }
    crate::emit(&out)
}
