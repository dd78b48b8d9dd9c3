//! Command-line definitions (clap) and dispatch.
use crate::{DriverError, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// ivr: the interleaved parallel volume renderer (Garcia & Shen 2002).
#[derive(Parser, Debug)]
#[command(name = "ivr", version = version_string(), about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Command,
}

fn version_string() -> &'static str {
    static V: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    V.get_or_init(|| {
        format!(
            "{} (kernel isa: {}, simd gathers: {})",
            env!("CARGO_PKG_VERSION"),
            kernel::isa::name(),
            kernel::simd::best()
        )
    })
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a volume to a PNG.
    Render(Box<RenderArgs>),
    /// Off-line stage: Kd split, filter and interleave a volume into one
    /// rank file per rank plus a manifest.
    Prepare(PrepareArgs),
    /// Compare two PNG images: max_abs, mean_abs, psnr_db, ssim.
    Compare {
        a: PathBuf,
        b: PathBuf,
        /// Print one JSON object instead of key=value lines.
        #[arg(long)]
        json: bool,
    },
    /// The study: run every valid configuration, score each image against
    /// a fine-step reference, write results.csv, images and charts.
    Sweep(Box<SweepArgs>),
    /// The cost model: predicted stage times as CSV.
    Model(ModelArgs),
    /// Regenerate the charts from a sweep's results.csv and write the
    /// study's Markdown report.
    Report(ReportArgs),
}

/// `ivr sweep`.
#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    /// quick (≤ 10 min on 2 cores: sizes 256,512) or full (adds 1024,
    /// more steps and ERTs, knob series at 512).
    #[arg(long, default_value = "quick")]
    pub preset: String,
    /// Datasets (default hipip,shockwave,skull).
    #[arg(long)]
    pub datasets: Option<String>,
    /// Rank counts (default 1,2,4,8).
    #[arg(long)]
    pub ranks: Option<String>,
    /// Interleaving factors: all, or a list.
    #[arg(long)]
    pub interleave: Option<String>,
    /// Image sizes (square).
    #[arg(long)]
    pub sizes: Option<String>,
    /// Image size of the knob series (default 256 quick, 512 full).
    #[arg(long)]
    pub knob_size: Option<u32>,
    /// Interleaving filters of the filter series.
    #[arg(long)]
    pub filters: Option<String>,
    /// Steps of the step series.
    #[arg(long)]
    pub steps: Option<String>,
    /// Early-termination thresholds of the ERT series.
    #[arg(long)]
    pub erts: Option<String>,
    /// Compositing precisions of the precision series.
    #[arg(long)]
    pub precisions: Option<String>,
    /// Frames per run (default 1 quick, 3 full); rows keep the median
    /// and the min/max.
    #[arg(long)]
    pub repeat: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run every frame through MPI, e.g. "mpirun -np {n} --oversubscribe"
    /// (needs a build with --features mpi).
    #[arg(long)]
    pub mpi_launcher: Option<String>,
    /// Leave out the "where methods break" rows.
    #[arg(long)]
    pub no_breaks: bool,
    /// Only the N × i × size grid: no knob series, no break rows.
    #[arg(long)]
    pub grid_only: bool,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// `ivr model`.
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Calibrate from this results.csv (default: built-in figures of the
    /// development machine).
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Networks: fast-ethernet, gige, 10gige, 100gige, infiniband, local.
    #[arg(long, default_value = "fast-ethernet,gige,10gige,100gige,infiniband")]
    pub networks: String,
    #[arg(long, default_value = "hipip,shockwave,skull")]
    pub datasets: String,
    #[arg(long, default_value = "1024,4096")]
    pub sizes: String,
    /// Largest N (a power of two).
    #[arg(long, default_value_t = 4096)]
    pub max_ranks: usize,
}

/// `ivr report`.
#[derive(Args, Debug, Clone)]
pub struct ReportArgs {
    /// A sweep's output directory (holds results.csv).
    #[arg(long)]
    pub dir: PathBuf,
    /// The Markdown file to write (default DIR/results.md).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A second sweep run through `--mpi-launcher` (its grid rows are
    /// compared with the in-process ones and the model).
    #[arg(long)]
    pub mpi_dir: Option<PathBuf>,
}

/// Where the volume comes from.
#[derive(Args, Debug, Clone)]
pub struct VolumeArgs {
    /// Built-in dataset: hipip, head, ml, shockwave, skull, chest, brain.
    #[arg(long, conflicts_with = "volume")]
    pub dataset: Option<String>,
    /// Raw u8 file (with --dims) or a .nhdr header.
    #[arg(long)]
    pub volume: Option<PathBuf>,
    /// Dimensions X,Y,Z of a raw file.
    #[arg(long)]
    pub dims: Option<String>,
    /// Voxel spacing sx,sy,sz (default 1,1,1).
    #[arg(long)]
    pub spacing: Option<String>,
    /// Edge of a synthetic dataset (ml default 41, shockwave 128, skull 256).
    #[arg(long)]
    pub synth_size: Option<usize>,
}

/// Kernel paths.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelPath {
    /// 8-ray SIMD packets over bricks (AVX2 gathers in x86-64-v3 builds).
    #[value(alias = "fast")]
    Simd,
    /// The fast scalar f32 path, one ray at a time.
    Scalar,
    /// The plain f64 reference renderer.
    Reference,
}

impl KernelPath {
    /// The kernel's name for it.
    pub fn kernel(self) -> kernel::paths::KernelPath {
        match self {
            KernelPath::Simd => kernel::paths::KernelPath::Simd,
            KernelPath::Scalar => kernel::paths::KernelPath::Scalar,
            KernelPath::Reference => kernel::paths::KernelPath::Reference,
        }
    }
}

/// Gradient source.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradientArg {
    OnTheFly,
    Precomputed,
}

/// On/off switch.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnOff {
    On,
    Off,
}

/// Projection.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Proj {
    Ortho,
    Persp,
}

/// `ivr render`.
#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    #[command(flatten)]
    pub vol: VolumeArgs,
    /// Transfer function: a preset name or a file of 256 rows r,g,b,a.
    #[arg(long)]
    pub tf: Option<String>,
    /// Image size W,H.
    #[arg(long, default_value = "512,512")]
    pub size: String,
    /// View direction AZ,EL in degrees.
    #[arg(long, default_value = "30,20", allow_hyphen_values = true)]
    pub view: String,
    #[arg(long, value_enum, default_value = "ortho")]
    pub projection: Proj,
    /// Vertical field of view (perspective), degrees.
    #[arg(long, allow_negative_numbers = true, default_value_t = 30.0)]
    pub fov: f64,
    /// Magnification.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
    pub zoom: f64,
    /// Sample distance along rays, in voxels.
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.5)]
    pub step: f64,
    #[arg(long, value_enum, default_value = "on")]
    pub shading: OnOff,
    /// Early ray termination threshold (1 disables it).
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.99)]
    pub ert: f64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Kernel path.
    #[arg(long, value_enum, default_value = "simd")]
    pub path: KernelPath,
    /// Empty-space skipping over transparent bricks (SIMD path; changes
    /// no pixel). `off` is the paper's setting.
    #[arg(long, value_enum, default_value = "on")]
    pub skip: OnOff,
    /// Gradients of the SIMD path: on the fly (central differences of the
    /// trilinear field) or precomputed per voxel (4× the memory).
    #[arg(long, value_enum, default_value = "on-the-fly")]
    pub gradient: GradientArg,
    /// Layout the SIMD path reads: 0 = the linear lattice (no copy; blocks
    /// of 16 cells for skipping), or a brick edge 16, 32, 64 (volumes
    /// bricked in memory, rank files prepared on the fly).
    #[arg(long, default_value_t = 0)]
    pub brick: usize,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// Write frame statistics as one JSON object.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Ranks N for the in-process backend (under mpirun: the world size).
    #[arg(long)]
    pub ranks: Option<usize>,
    /// Interleaving factor i, 0 ≤ i ≤ log2 N.
    #[arg(long, default_value_t = 0)]
    pub interleave: u32,
    /// Interleaving prefilter when preparing on the fly: none, box, tent,
    /// gauss, bspline, lanczos.
    #[arg(long, default_value = "tent")]
    pub filter: String,
    /// Opacity correction for the step length and the interleaved
    /// lattice (off only to measure what it buys).
    #[arg(long, value_enum, default_value = "on")]
    pub opacity_correction: OnOff,
    /// Partial-image precision on the wire while compositing: f32, u16, u8.
    #[arg(long, default_value = "f32")]
    pub precision: String,
    /// A directory written by `ivr prepare` (instead of a volume).
    #[arg(long)]
    pub prepared: Option<PathBuf>,
    /// Render the frame this many times and report the median time.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
}

/// `ivr prepare`.
#[derive(Args, Debug, Clone)]
pub struct PrepareArgs {
    #[command(flatten)]
    pub vol: VolumeArgs,
    /// Number of ranks N (a power of two).
    #[arg(long)]
    pub ranks: usize,
    /// Interleaving factor i, 0 ≤ i ≤ log2 N.
    #[arg(long, default_value_t = 0)]
    pub interleave: u32,
    /// Interleaving prefilter: none, box, tent, gauss, bspline, lanczos.
    #[arg(long, default_value = "tent")]
    pub filter: String,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Rank-file layout: 0 = linear (the default: exactly the rank's
    /// share), or bricked with edge 16, 32 or 64 (apron included).
    #[arg(long, default_value_t = 0)]
    pub brick: usize,
}

/// Parses "a,b" or "a,b,c" lists of numbers.
pub fn parse_list<T: std::str::FromStr>(what: &str, s: &str, n: usize) -> Result<Vec<T>> {
    let parts: Vec<&str> = s.split(',').map(|p| p.trim()).collect();
    if parts.len() != n {
        return Err(DriverError::Usage(format!(
            "{what} '{s}' must have {n} comma-separated values"
        )));
    }
    parts
        .iter()
        .map(|p| {
            p.parse::<T>().map_err(|_| {
                DriverError::Usage(format!("{what} '{s}': '{p}' is not a valid number"))
            })
        })
        .collect()
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Command::Render(a) => crate::render::run(&a),
        Command::Prepare(a) => crate::render::prepare(&a),
        Command::Sweep(a) => crate::sweep::run(&a),
        Command::Model(a) => crate::model::run(&a),
        Command::Report(a) => crate::report::run(&a),
        Command::Compare { a, b, json } => {
            let (wa, ha, ia) = kernel::image::read_png(&a)?;
            let (wb, hb, ib) = kernel::image::read_png(&b)?;
            if (wa, ha) != (wb, hb) {
                return Err(DriverError::Usage(format!(
                    "{} is {wa}x{ha} but {} is {wb}x{hb}",
                    a.display(),
                    b.display()
                )));
            }
            let m = kernel::image::compare(wa, ha, &ia, &ib);
            let psnr = if m.psnr_db.is_finite() {
                format!("{}", m.psnr_db)
            } else {
                "null".into()
            };
            let text = if json {
                format!(
                    "{{\"max_abs\":{},\"max_at\":[{},{}],\"mean_abs\":{},\"psnr_db\":{psnr},\"ssim\":{}}}\n",
                    m.max_abs, m.max_at.0, m.max_at.1, m.mean_abs, m.ssim
                )
            } else {
                format!(
                    "max_abs={} at {},{}\nmean_abs={:.6}\npsnr_db={}\nssim={:.6}\n",
                    m.max_abs,
                    m.max_at.0,
                    m.max_at.1,
                    m.mean_abs,
                    if m.psnr_db.is_finite() {
                        format!("{:.3}", m.psnr_db)
                    } else {
                        "inf".into()
                    },
                    m.ssim
                )
            };
            crate::emit(&text)?;
            Ok(())
        }
    }
}
