//! The command line: clap definitions, their conversion into the plain
//! jobs the rest of the driver runs ([`RenderJob`], [`PrepareJob`],
//! [`SweepJob`], [`ModelJob`], [`ReportJob`]), and dispatch. Nothing
//! below this module sees a clap type.
use crate::prepare::{BalanceMode, PrepareJob};
use crate::render::{Frames, Input, RenderJob};
use crate::scene::VolumeSource;
use crate::study::model::{ModelJob, Network};
use crate::study::report::ReportJob;
use crate::study::sweep::{PresetName, SweepJob};
use crate::{DriverError, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use comm::partition::Layout;
use comm::pixel::Background;
use comm::strategy::{Precision, Strategy};
use kernel::camera::{CameraSpec, Projection};
use kernel::interleave::Filter;
use kernel::reference::RenderParams;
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
        // The build's target, every SIMD path compiled in (what this
        // CPU can run of them), and the one --isa best gives here.
        let paths: Vec<String> = kernel::simd::Isa::ALL[1..]
            .iter()
            .map(|&i| format!("{} ({})", i.name(), kernel::simd::chosen(i)))
            .collect();
        format!(
            "{} (build target: {}; simd paths: {}; this CPU ({}) runs: {}; prepare row loops: {}; mpi: {})",
            env!("CARGO_PKG_VERSION"),
            kernel::isa::name(),
            paths.join(", "),
            kernel::isa::vendor(),
            kernel::simd::chosen(kernel::simd::Isa::Best),
            kernel::rows::name(),
            comm::mpi_library().unwrap_or_else(|| "not built (--features mpi)".into())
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
    Prepare(Box<PrepareArgs>),
    /// Print a transfer function (preset or file) as the 256 rows of
    /// r,g,b,a that `--tf FILE` reads: a start for one's own.
    Tf {
        /// A preset (hipip, ct-bone, ct-skin, ml, shockwave, skull, mri,
        /// shell, gray, opaque, transparent) or a file.
        name: String,
    },
    /// Summarize a volume file for `--balance cost`: the value range of
    /// every block of 8³ cells and the voxels the cost probe reads (every
    /// s-th along an axis, at most 256 an axis: 25 MB for a 1024³ u8
    /// volume); `ivr render` and `ivr prepare` with --summary FILE then
    /// place the same planes without reading the volume.
    Summarize(Box<SummarizeArgs>),
    /// Write a built-in dataset as a headerless raw u8 file (x fastest),
    /// for other tools (scripts/compare_vtk.py); prints its dims.
    Export {
        /// hipip, head, chest, brain, ml, shockwave, skull, shell.
        #[arg(long)]
        dataset: String,
        /// Edge of a synthetic dataset (default: its own).
        #[arg(long)]
        synth_size: Option<usize>,
        /// The raw file to write.
        #[arg(long)]
        out: PathBuf,
    },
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
    /// Time the kernel's variants (instruction set and gathers, layout,
    /// gradients, packet, huge pages, cell mask, threads) on a standard
    /// scene, or on your own, and write the fastest (unless it beats the
    /// built-in choice by less than 5 %) to a plan file under this CPU's
    /// name; `ivr render` follows it.
    Tune(TuneArgs),
    /// Microbenchmarks (compositing on its own: `ivr bench composite`).
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

/// `ivr bench ...`.
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Composite synthetic partial images without rendering, in process
    /// or under mpirun; one CSV row per frame, IceT SimpleTiming's
    /// columns first.
    Composite(CompositeBenchArgs),
}

/// `ivr bench composite`.
#[derive(Args, Debug, Clone)]
pub struct CompositeBenchArgs {
    /// Ranks (in process; under mpirun the world size, default 8 in
    /// process).
    #[arg(long)]
    pub ranks: Option<usize>,
    /// Image size W,H.
    #[arg(long, default_value = "1024,1024")]
    pub size: String,
    /// Fraction of each rank's bounding rectangle that is non-empty.
    #[arg(long, default_value_t = 0.7)]
    pub coverage: f64,
    /// binary-swap, radix-k or direct-send.
    #[arg(long, default_value = "radix-k")]
    pub compositor: String,
    /// Wire precision: f32, u16, u8, or auto (f32 in process, u8 under
    /// MPI).
    #[arg(long, default_value = "auto")]
    pub precision: String,
    /// Frames (a new view each).
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
}

impl CompositeBenchArgs {
    /// The benchmark job (validated where it can be without the world).
    pub fn job(&self) -> Result<crate::bench::CompositeBenchJob> {
        let size: Vec<u32> = parse_list("--size", &self.size, 2)?;
        crate::scene::check_image_memory(size[0], size[1])?;
        Ok(crate::bench::CompositeBenchJob {
            ranks: self.ranks,
            width: size[0],
            height: size[1],
            coverage: self.coverage,
            compositor: parse_compositor(&self.compositor)?,
            precision: parse_precision(&self.precision)?,
            frames: self.frames,
        })
    }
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
    /// Run every frame through MPI: a launcher command in which {ranks}
    /// stands for the rank count, e.g. "mpirun -np {ranks}
    /// --oversubscribe" (needs a build with --features mpi).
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
    /// The Kd split of the predicted frames: voxels (the grid's), or cost
    /// (the imbalance the study's balance series measured for
    /// `--balance cost`).
    #[arg(long, default_value = "voxels")]
    pub balance: String,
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
    /// Built-in dataset (its default transfer function): hipip (hipip),
    /// head (ct-bone), chest (ct-bone), brain (mri), ml (ml), shockwave
    /// (shockwave), skull (skull), shell (shell).
    #[arg(long, conflicts_with = "volume")]
    pub dataset: Option<String>,
    /// Raw u8 file (with --dims), NRRD (.nhdr/.nrrd, raw or gzip) or
    /// NIfTI-1 (.nii/.nii.gz).
    #[arg(long)]
    pub volume: Option<PathBuf>,
    /// Dimensions X,Y,Z of a raw file.
    #[arg(long)]
    pub dims: Option<String>,
    /// Voxel spacing sx,sy,sz of a raw file (default 1,1,1; built-in
    /// datasets, NRRD and NIfTI files carry their own, and --spacing with
    /// them is an error rather than silently ignored).
    #[arg(long)]
    pub spacing: Option<String>,
    /// Edge of a synthetic dataset (ml default 41, shockwave 128, skull 256).
    #[arg(long)]
    pub synth_size: Option<usize>,
    /// Value range lo,hi of u16/i16/f32 data mapped onto the stored range,
    /// 0..255 or 0..65535 (--voxel) (default: the data's min and max, found
    /// in one streaming pass). A negative low end is taken as written:
    /// --range -1000,2000.
    #[arg(long, allow_hyphen_values = true)]
    pub range: Option<String>,
    /// Stored sample width of an NRRD or NIfTI input: u8 or u16. Default:
    /// u16 where 8 bits would lose values (u16/i16 data spanning more than
    /// 256 levels, f32 data), else u8. 16-bit samples take twice the
    /// memory; their transfer-function table has 4081 entries.
    #[arg(long)]
    pub voxel: Option<String>,
}

/// Kernel paths.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelPath {
    /// SIMD packets of 8 or 16 rays (--packet), AVX2 + FMA chosen at run
    /// time where the CPU has it.
    #[value(alias = "fast")]
    Simd,
    /// The fast scalar f32 path, one ray at a time.
    Scalar,
    /// The plain f64 reference renderer.
    Reference,
}

impl KernelPath {
    fn kernel(self) -> kernel::paths::KernelPath {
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

/// Gradient estimator of shading ([`kernel::shade::Normals`]).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum NormalsArg {
    Central,
    Cell,
}

impl From<NormalsArg> for kernel::shade::Normals {
    fn from(n: NormalsArg) -> Self {
        match n {
            NormalsArg::Central => kernel::shade::Normals::Central,
            NormalsArg::Cell => kernel::shade::Normals::Cell,
        }
    }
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
    /// Transfer function: a preset name over the value range (colour maps
    /// viridis, inferno, cool-to-warm, grayscale among them), a preset in
    /// Hounsfield units for HU-calibrated u16/i16/f32 CT (ct-bone-hu,
    /// ct-skin-hu, ct-soft-hu), a ParaView colour-map .json, or a file of
    /// 256 rows r,g,b,a (one per 8-bit voxel value) or of control points
    /// value,r,g,b,a in the data's own units (for u16/i16/f32 input, the
    /// units --range maps onto the stored range).
    #[arg(long)]
    pub tf: Option<String>,
    /// Image size W,H.
    #[arg(long, default_value = "512,512")]
    pub size: String,
    /// View direction AZ,EL in degrees: the eye looks at the volume's
    /// centre from azimuth AZ around +Z (0 puts the eye on +X, 90 on +Y)
    /// and elevation EL above the XY plane (90: from +Z).
    #[arg(long, default_value = "30,20", allow_hyphen_values = true)]
    pub view: String,
    /// The world direction shown up on the screen, X,Y,Z (default +Z;
    /// looking along Z, +Y; the built-in CT head, stored feet up, −Z).
    /// E.g. 0,0,-1 for other data stored feet up.
    #[arg(long, allow_hyphen_values = true)]
    pub up: Option<String>,
    /// Turn the camera about its view axis by DEG degrees, as VTK's Roll
    /// (positive: the image turns counter-clockwise; 180 shows it upside
    /// down).
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.0)]
    pub roll: f64,
    /// The world point the camera looks at, X,Y,Z (VTK's focal point;
    /// world coordinates are voxel index × spacing, so the volume spans
    /// 0..(dims − 1) × spacing). Default: the volume's centre.
    #[arg(long, allow_hyphen_values = true)]
    pub focal_point: Option<String>,
    /// The eye's world position X,Y,Z (VTK's position) instead of --view:
    /// the camera looks from it to the focal point. In perspective the eye
    /// is exactly there and --zoom narrows the field of view; orthographic
    /// views take only the direction.
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["view", "orbit", "views"])]
    pub position: Option<String>,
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
    /// The gradient shading uses: central (central differences of the
    /// trilinear field, the reference's) or cell (the derivative of the
    /// trilinear interpolant inside the sample's cell: no reads beyond
    /// the value's, a faceted look on smooth surfaces; README "Normals").
    #[arg(long, value_enum, default_value = "central")]
    pub normals: NormalsArg,
    /// Early ray termination threshold (1 disables it).
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.99)]
    pub ert: f64,
    /// Worker threads of the render and of building each share (default:
    /// all cores; the cost pass of --balance cost runs on all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Kernel path.
    #[arg(long, value_enum, default_value = "simd")]
    pub path: KernelPath,
    /// Empty-space skipping over transparent bricks (SIMD path; changes
    /// no pixel). `off` is the paper's setting.
    #[arg(long, value_enum, default_value = "on")]
    pub skip: OnOff,
    /// With skipping on: also pass over the steps in which every ray of a
    /// packet is in a transparent cell (a bit per cell, made per frame
    /// for the kept blocks of 8-bit data; changes no pixel). Default: the
    /// plan's, else on.
    #[arg(long, value_enum)]
    pub cells: Option<OnOff>,
    /// Gradients of the SIMD path: on the fly (central differences of the
    /// trilinear field) or precomputed per voxel (4× the memory).
    /// (Default: the plan's, else on-the-fly.)
    #[arg(long, value_enum)]
    pub gradient: Option<GradientArg>,
    /// Instruction set and gathers of the SIMD path: best (chosen for
    /// this CPU at run time), portable, avx2-gathers, avx2-loads,
    /// avx512-gathers, avx512-loads (default: the plan's, else best).
    #[arg(long)]
    pub isa: Option<String>,
    /// Layout the SIMD path reads: 0 = the linear lattice (no copy; blocks
    /// of 8 cells for skipping), or a brick edge 16, 32, 64 (volumes
    /// bricked in memory, rank files prepared on the fly); default: the
    /// plan's, else 0.
    #[arg(long)]
    pub brick: Option<usize>,
    /// Rays per packet of the SIMD path: 8 or 16 (two sets of 8 lanes
    /// driven together, or one AVX-512 register with --isa avx512-*); the
    /// pixels are the same (default: the plan's, else 16 with AVX2 scalar
    /// loads on AMD CPUs and with AVX-512, 8 elsewhere).
    #[arg(long)]
    pub packet: Option<usize>,
    /// Ask for transparent huge pages for the sample buffers (madvise);
    /// the pixels are the same (default: the plan's, else on).
    #[arg(long, value_enum)]
    pub huge_pages: Option<OnOff>,
    /// A plan written by `ivr tune` (default: the one at $IVR_PLAN or
    /// ~/.config/ivr/plan.json, if it exists): its entry for this CPU sets
    /// --isa, --brick, --gradient, --packet, --huge-pages, --cells and --threads
    /// where they are not given.
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// Output PNG.
    #[arg(short = 'o', long)]
    pub out: PathBuf,
    /// Write frame statistics as one JSON object.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Ranks N for the in-process backend (under mpirun: the world size).
    #[arg(long)]
    pub ranks: Option<usize>,
    /// Interleaving factor i: 2^i must divide N.
    #[arg(long, default_value_t = 0)]
    pub interleave: u32,
    /// Interleaving prefilter when preparing on the fly: none, box, tent,
    /// gauss, bspline, lanczos (default tent; prepared files carry the
    /// filter they were made with, so with --prepared it is an error).
    #[arg(long)]
    pub filter: Option<String>,
    /// Opacity correction for the step length and the interleaved
    /// lattice (off only to measure what it buys).
    #[arg(long, value_enum, default_value = "on")]
    pub opacity_correction: OnOff,
    /// The colour behind the volume: black (the default), white, R,G,B
    /// with each in 0..1 (e.g. 0.1,0.1,0.15), or transparent (an RGBA PNG
    /// with straight alpha; the gather then moves 4 bytes a pixel).
    #[arg(long, default_value = "black")]
    pub background: String,
    /// Partial-image precision on the wire while compositing: f32, u16,
    /// u8, or auto (f32 in process, where no byte travels; u8 under MPI,
    /// where it composites faster: README, "Compositing").
    #[arg(long, default_value = "auto")]
    pub precision: String,
    /// Compositing strategy: binary-swap, radix-k (IceT's magic k = 8) or
    /// direct-send.
    #[arg(long, default_value = "radix-k")]
    pub compositor: String,
    /// Kd planes at the voxel medians (`voxels`, the paper) or at the
    /// medians of the work estimated under the transfer function
    /// (`cost`); default voxels. With --prepared, the manifest's.
    #[arg(long)]
    pub balance: Option<String>,
    /// A summary of the volume file (`ivr summarize`): --balance cost
    /// reads it instead of the volume to place the planes (the same
    /// planes).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Move the Kd planes between frames (--orbit, --views, --frames,
    /// --repeat) from what the frames cost: `time` (each rank's render
    /// seconds), `cpu` (the same renders on the CPU clocks of the rank's
    /// workers: without the time they were not running), `work` (the
    /// kernel's sample and ray counts: the same on every run), or `off`. A move
    /// made from frame k applies from frame k + 2; a rank whose box moved
    /// reads its new share from the input, so it needs --volume or
    /// --dataset.
    #[arg(long, default_value = "off")]
    pub rebalance: String,
    /// A directory written by `ivr prepare` (instead of a volume).
    #[arg(long)]
    pub prepared: Option<PathBuf>,
    /// Render the frame this many times and report the median time.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Render K views around the volume at the current elevation
    /// (azimuth += 360/K per frame) with the data loaded once; --out
    /// must then hold a frame-number pattern (%d or %04d), and --stats
    /// gets one JSON line per frame.
    #[arg(long, conflicts_with = "views")]
    pub orbit: Option<usize>,
    /// Render one frame per line of FILE, `azimuth,elevation[,zoom[,tf]]`
    /// (`#` comments), the data loaded once; --out and --stats as with
    /// --orbit.
    #[arg(long, conflicts_with = "frames")]
    pub views: Option<PathBuf>,
    /// Render the time steps A to B (both included) of a --volume
    /// pattern such as 'run/t%04d.raw', one frame each; each rank loads
    /// its share of each step; --out's frame number is the step's.
    #[arg(long, conflicts_with_all = ["orbit", "prepared", "dataset"])]
    pub frames: Option<String>,
    /// Render frame k + 1 while frame k composites and gathers (--orbit,
    /// --views, --frames): on, off, or auto (the default: on when the
    /// render threads leave a core spare on this node).
    #[arg(long, default_value = "auto")]
    pub overlap: String,
    /// Write a Chrome trace-event JSON timeline (Perfetto,
    /// chrome://tracing): a track per rank, every stage of every frame.
    #[arg(long)]
    pub trace: Option<PathBuf>,
}

/// `ivr summarize`.
#[derive(Args, Debug, Clone)]
pub struct SummarizeArgs {
    #[command(flatten)]
    pub vol: VolumeArgs,
    /// The summary file to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// `ivr prepare`.
#[derive(Args, Debug, Clone)]
pub struct PrepareArgs {
    #[command(flatten)]
    pub vol: VolumeArgs,
    /// Number of ranks N = G·2^i.
    #[arg(long)]
    pub ranks: usize,
    /// Kd planes at the voxel medians (`voxels`, the paper) or at the
    /// medians of the work estimated under the transfer function (`cost`).
    #[arg(long, default_value = "voxels")]
    pub balance: String,
    /// Transfer function a cost split estimates the work under (preset
    /// or file; default: the dataset's).
    #[arg(long)]
    pub tf: Option<String>,
    /// A summary of the volume file (`ivr summarize`): the cost split
    /// reads it instead of the volume (--balance cost only).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// View (azimuth, elevation in degrees), step and early-termination
    /// threshold a cost split balances (a render's defaults).
    #[arg(long, default_value = "30,20", allow_hyphen_values = true)]
    pub view: String,
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.5)]
    pub step: f64,
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.99)]
    pub ert: f64,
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
    /// Write the prepare's figures (time, bytes, peak RSS per process) as
    /// JSON.
    #[arg(long)]
    pub stats: Option<PathBuf>,
}

/// The folder an output file goes into must exist.
fn check_folder(flag: &str, path: &std::path::Path) -> Result<()> {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() && !d.is_dir() => Err(DriverError::Usage(format!(
            "{flag} {}: folder {} does not exist",
            path.display(),
            d.display()
        ))),
        _ => Ok(()),
    }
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

fn list<T: std::str::FromStr>(what: &str, s: &str) -> Result<Vec<T>> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            p.trim()
                .parse::<T>()
                .map_err(|_| DriverError::Usage(format!("{what} '{s}': '{p}' is not valid")))
        })
        .collect()
}

/// `ivr tune`: the plan file, and the scene to time (the standard one
/// unless a volume is given).
#[derive(Args, Debug)]
pub struct TuneArgs {
    /// The plan file (default: $IVR_PLAN, else
    /// $XDG_CONFIG_HOME/ivr/plan.json or ~/.config/ivr/plan.json);
    /// other CPUs' entries in it are kept.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Frames per variant (median kept).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Image edge of the scene (square).
    #[arg(long, default_value_t = 512)]
    pub size: u32,
    /// Your own scene instead of the standard one (the skull 256³):
    /// a built-in dataset or a volume file, as `ivr render` takes them.
    #[command(flatten)]
    pub vol: VolumeArgs,
    /// Transfer function (default: the volume's own, as `ivr render`).
    #[arg(long)]
    pub tf: Option<String>,
    /// View azimuth,elevation in degrees.
    #[arg(long, allow_hyphen_values = true, default_value = "30,20")]
    pub view: String,
}

impl TuneArgs {
    /// The tune job these arguments describe.
    pub fn job(&self) -> Result<crate::tune::TuneJob> {
        let v: Vec<f64> = parse_list("--view", &self.view, 2)?;
        if v.iter().any(|a| !a.is_finite()) {
            return Err(DriverError::Usage(format!(
                "--view {}: want two finite angles",
                self.view
            )));
        }
        // Any volume flag names the user's own scene (so one given alone,
        // --synth-size without --dataset, is an error, not ignored).
        let w = &self.vol;
        let own = w.dataset.is_some()
            || w.volume.is_some()
            || w.dims.is_some()
            || w.spacing.is_some()
            || w.synth_size.is_some()
            || w.range.is_some()
            || w.voxel.is_some();
        Ok(crate::tune::TuneJob {
            out: self
                .out
                .clone()
                .or_else(crate::tune::default_path)
                .ok_or_else(|| {
                    DriverError::Usage("ivr tune: no --out and no HOME to put the plan in".into())
                })?,
            repeat: self.repeat,
            size: self.size,
            source: if own { Some(self.vol.source()?) } else { None },
            tf: self.tf.clone(),
            view: [v[0], v[1]],
        })
    }
}

impl VolumeArgs {
    fn source(&self) -> Result<VolumeSource> {
        let range = match &self.range {
            Some(r) => {
                let v: Vec<f64> = parse_list("--range", r, 2)?;
                if !(v[0].is_finite() && v[1].is_finite() && v[0] < v[1]) {
                    return Err(DriverError::Usage(format!(
                        "--range '{r}' must be two finite values lo,hi with lo < hi"
                    )));
                }
                Some((v[0], v[1]))
            }
            None => None,
        };
        let kind = self.volume.as_ref().map(|p| {
            let n = p.to_string_lossy().to_lowercase();
            if n.ends_with(".nhdr") || n.ends_with(".nrrd") {
                "nrrd"
            } else if n.ends_with(".nii") || n.ends_with(".nii.gz") {
                "nifti"
            } else {
                "raw"
            }
        });
        if range.is_some() && !matches!(kind, Some("nrrd") | Some("nifti")) {
            return Err(DriverError::Usage(
                "--range applies to u16/i16/f32 data of an NRRD or NIfTI file".into(),
            ));
        }
        // --spacing applies where nothing else says the spacing (#12: it
        // used to be accepted and ignored).
        if self.spacing.is_some() && kind != Some("raw") {
            return Err(DriverError::Usage(
                "--spacing applies to a raw --volume; built-in datasets, NRRD and NIfTI files carry their own spacing"
                    .into(),
            ));
        }
        // --dims and --synth-size likewise apply to one kind of input each.
        if self.dims.is_some() && kind != Some("raw") {
            return Err(DriverError::Usage(
                "--dims applies to a raw --volume; built-in datasets, NRRD and NIfTI files carry their own dims"
                    .into(),
            ));
        }
        if self.synth_size.is_some() && self.dataset.is_none() {
            return Err(DriverError::Usage(format!(
                "--synth-size applies to a synthetic --dataset ({})",
                kernel::datasets::SYNTHETIC.join(", ")
            )));
        }
        let voxel =
            match &self.voxel {
                None => None,
                Some(v) => Some(kernel::volume::Voxel::parse(v).ok_or_else(|| {
                    DriverError::Usage(format!("--voxel '{v}' must be u8 or u16"))
                })?),
            };
        if voxel.is_some() && !matches!(kind, Some("nrrd") | Some("nifti")) {
            return Err(DriverError::Usage(
                "--voxel applies to an NRRD or NIfTI --volume (built-in datasets and raw files are 8-bit)"
                    .into(),
            ));
        }
        match (&self.dataset, &self.volume) {
            (Some(name), None) => Ok(VolumeSource::Dataset {
                name: name.clone(),
                size: self.synth_size,
            }),
            (None, Some(path)) if kind == Some("nrrd") => Ok(VolumeSource::Nhdr {
                path: path.clone(),
                range,
                voxel,
            }),
            (None, Some(path)) if kind == Some("nifti") => Ok(VolumeSource::Nifti {
                path: path.clone(),
                range,
                voxel,
            }),
            (None, Some(path)) => {
                let dims = self.dims.as_ref().ok_or_else(|| {
                    DriverError::Usage(format!(
                        "{}: a raw volume needs --dims X,Y,Z",
                        path.display()
                    ))
                })?;
                let d: Vec<usize> = parse_list("--dims", dims, 3)?;
                let s: Vec<f64> = match &self.spacing {
                    Some(s) => parse_list("--spacing", s, 3)?,
                    None => vec![1.0; 3],
                };
                if s.iter().any(|v| !(v.is_finite() && *v > 0.0 && *v < 1e6)) {
                    return Err(DriverError::Usage(format!(
                        "--spacing {}: every spacing must be a positive finite number below 1e6",
                        self.spacing.as_deref().unwrap_or("")
                    )));
                }
                Ok(VolumeSource::Raw {
                    path: path.clone(),
                    dims: [d[0], d[1], d[2]],
                    spacing: [s[0], s[1], s[2]],
                })
            }
            (None, None) => Err(DriverError::Usage(
                "give --dataset NAME or --volume FILE".into(),
            )),
            (Some(_), Some(_)) => Err(DriverError::Usage(
                "give either --dataset or --volume, not both".into(),
            )),
        }
    }
}

impl RenderArgs {
    /// The render job these arguments describe (validated).
    pub fn job(&self) -> Result<RenderJob> {
        // Where the outputs go, before anything renders (a render must
        // not end in a write error).
        let steps = self.frames.as_deref().map(parse_steps).transpose()?;
        let first = match (self.orbit, &self.views, steps) {
            (None, None, None) => self.out.clone(),
            _ => crate::render::frame_path(&self.out, steps.map_or(0, |s| s.0))?,
        };
        let ext = first.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !ext.eq_ignore_ascii_case("png") {
            return Err(DriverError::Usage(format!(
                "--out {}: ivr writes PNG images; name the file .png",
                self.out.display()
            )));
        }
        check_folder("--out", &first)?;
        if let Some(s) = &self.stats {
            check_folder("--stats", s)?;
        }
        if let Some(t) = &self.trace {
            if !t
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.eq_ignore_ascii_case("json"))
            {
                return Err(DriverError::Usage(format!(
                    "--trace {}: the timeline is Chrome trace-event JSON; name the file .json",
                    t.display()
                )));
            }
            check_folder("--trace", t)?;
        }
        let size: Vec<u32> = parse_list("--size", &self.size, 2)?;
        let view: Vec<f64> = parse_list("--view", &self.view, 2)?;
        let point = |flag: &str, v: &Option<String>| -> Result<Option<[f64; 3]>> {
            v.as_ref()
                .map(|s| parse_list(flag, s, 3).map(|p: Vec<f64>| [p[0], p[1], p[2]]))
                .transpose()
        };
        crate::scene::check_image_memory(size[0], size[1])?;
        let camera = CameraSpec {
            az_deg: view[0],
            el_deg: view[1],
            projection: match self.projection {
                Proj::Ortho => Projection::Ortho,
                Proj::Persp => Projection::Persp { fov_deg: self.fov },
            },
            width: size[0],
            height: size[1],
            zoom: self.zoom,
            up: match &self.up {
                Some(u) => {
                    let v: Vec<f64> = parse_list("--up", u, 3)?;
                    [v[0], v[1], v[2]]
                }
                // A built-in dataset shown the way its modality usually is.
                None => match &self.vol.dataset {
                    Some(name) => kernel::datasets::default_up(name),
                    None => kernel::camera::DEFAULT_UP,
                },
            },
            roll_deg: self.roll,
            focal: point("--focal-point", &self.focal_point)?,
            position: point("--position", &self.position)?,
        };
        let params = RenderParams {
            step: self.step,
            shading: self.shading == OnOff::On,
            ert: self.ert,
            normals: self.normals.into(),
        };
        params.validate()?;
        // The plan fills what the flags leave open (#16).
        let plan = crate::tune::for_this_cpu(self.plan.as_deref())?;
        let planned = plan.as_ref().map(|p| &p.1);
        let brick = self.brick.or(planned.map(|v| v.brick)).unwrap_or(0);
        let isa_name = self
            .isa
            .clone()
            .or(planned.map(|v| v.isa.clone()))
            .unwrap_or_else(|| "best".into());
        let precomputed = match self.gradient {
            Some(g) => g == GradientArg::Precomputed,
            None => planned.is_some_and(|v| v.gradient == "precomputed"),
        };
        let threads = self.threads.or(planned.map(|v| v.threads));
        let isa = kernel::simd::Isa::parse(&isa_name).ok_or_else(|| {
            DriverError::Usage(format!(
                "--isa {isa_name}: want best, portable, avx2-gathers, avx2-loads, avx512-gathers or avx512-loads"
            ))
        })?;
        kernel::simd::resolve(isa)?;
        // Without the flag or a plan, the CPU's built-in width (#16).
        let packet_lanes = self
            .packet
            .or(planned.map(|v| v.packet))
            .unwrap_or_else(|| kernel::simd::Packet::builtin(isa).lanes());
        let packet = kernel::simd::Packet::parse(&packet_lanes.to_string()).ok_or_else(|| {
            let from = if self.packet.is_some() {
                "--packet"
            } else {
                "the plan's packet"
            };
            DriverError::Usage(format!("{from} {packet_lanes}: want 8 or 16"))
        })?;
        let huge_pages = match self.huge_pages {
            Some(h) => h == OnOff::On,
            None => planned.is_none_or(|v| v.huge_pages),
        };
        if brick != 0 && !kernel::bricks::EDGES.contains(&brick) {
            return Err(DriverError::Usage(format!(
                "--brick {} must be 0 (linear) or one of {:?}",
                brick,
                kernel::bricks::EDGES
            )));
        }
        let kernel = kernel::paths::KernelOptions {
            path: self.path.kernel(),
            skip: self.skip == OnOff::On,
            cells: match self.cells {
                Some(c) => c == OnOff::On,
                None => planned.is_none_or(|v| v.cells),
            },
            brick,
            isa,
            precomputed_gradients: precomputed,
            packet,
            huge_pages,
        };
        let input = match &self.prepared {
            // A prepared folder stores its samples' width and range (#12:
            // a flag that cannot apply is an error, not ignored).
            Some(_) if self.vol.voxel.is_some() || self.vol.range.is_some() => {
                return Err(DriverError::Usage(
                    "--voxel and --range apply to an input volume; a --prepared folder keeps the width and range it was prepared with"
                        .into(),
                ))
            }
            Some(d) => Input::Prepared(d.clone()),
            None => Input::Volume(self.vol.source()?),
        };
        Ok(RenderJob {
            input,
            tf: self.tf.clone(),
            camera,
            params,
            kernel,
            threads,
            ranks: self.ranks,
            plan: plan.map(|p| p.0),
            gradient_planned: self.gradient.is_none() && precomputed,
            interleave: self.interleave,
            filter: {
                if let (Some(f), Some(d)) = (&self.filter, &self.prepared) {
                    return Err(DriverError::Usage(format!(
                        "--filter {f}: {} was prepared with its own filter (its manifest says which); prepare again to change it",
                        d.display()
                    )));
                }
                Filter::parse(self.filter.as_deref().unwrap_or("tent"))?
            },
            balance: self
                .balance
                .as_deref()
                .map(BalanceMode::parse)
                .transpose()?,
            rebalance: crate::frame::rebalance::RebalanceMode::parse(&self.rebalance)?,
            summary: {
                let cost = self.balance.as_deref() == Some(BalanceMode::Cost.name());
                match (&self.summary, cost) {
                    (Some(p), false) => {
                        return Err(DriverError::Usage(format!(
                            "--summary {}: only --balance cost reads a summary",
                            p.display()
                        )))
                    }
                    (Some(p), _) if self.prepared.is_some() => {
                        return Err(DriverError::Usage(format!(
                            "--summary {}: --prepared renders the planes its manifest records",
                            p.display()
                        )))
                    }
                    (Some(p), _) if steps.is_some() => {
                        return Err(DriverError::Usage(format!(
                            "--summary {}: a summary is of one file, and --frames reads a file per time step",
                            p.display()
                        )))
                    }
                    _ => self.summary.clone(),
                }
            },
            precision: parse_precision(&self.precision)?,
            compositor: parse_compositor(&self.compositor)?,
            opacity_correction: self.opacity_correction == OnOff::On,
            background: parse_background(&self.background)?,
            repeat: self.repeat,
            frames: {
                let frames = match (self.orbit, &self.views) {
                    _ if steps.is_some() => {
                        steps.map(|(first, last)| Frames::Steps { first, last })
                    }
                    (None, None) => None,
                    (Some(k), _) if (1..=crate::render::MAX_FRAMES).contains(&k) => {
                        Some(Frames::Orbit(k))
                    }
                    (Some(k), _) => {
                        return Err(DriverError::Usage(format!(
                            "--orbit {k} must be between 1 and {}",
                            crate::render::MAX_FRAMES
                        )))
                    }
                    (None, Some(p)) => Some(Frames::Views(crate::render::read_views(p)?)),
                };
                frames
            },
            overlap: match self.overlap.as_str() {
                "auto" => None,
                "on" => Some(true),
                "off" => Some(false),
                o => {
                    return Err(DriverError::Usage(format!(
                        "--overlap {o}: want on, off or auto"
                    )))
                }
            },
            trace: self.trace.clone(),
            out: self.out.clone(),
            stats: self.stats.clone(),
        })
    }
}

/// `--background`: black, white, transparent or R,G,B in 0..1.
fn parse_background(s: &str) -> Result<Background> {
    match s {
        "black" => return Ok(Background::BLACK),
        "white" => return Ok(Background::Colour([1.0; 3])),
        "transparent" => return Ok(Background::Transparent),
        _ => {}
    }
    let bad = || {
        DriverError::Usage(format!(
            "--background {s}: want black, white, transparent or R,G,B with each in 0..1 (e.g. 0.1,0.1,0.15)"
        ))
    };
    let v: Vec<f32> = s
        .split(',')
        .map(|c| c.trim().parse::<f32>().map_err(|_| bad()))
        .collect::<Result<_>>()?;
    match v[..] {
        [r, g, b] if [r, g, b].iter().all(|c| (0.0..=1.0).contains(c)) => {
            Ok(Background::Colour([r, g, b]))
        }
        _ => Err(bad()),
    }
}

/// `--frames A..B`: the time steps A to B, both included.
fn parse_steps(s: &str) -> Result<(usize, usize)> {
    let bad = |why: &str| {
        DriverError::Usage(format!(
            "--frames {s}: {why} (want A..B, the time steps A to B, both included, e.g. 0..99)"
        ))
    };
    let (a, b) = s.split_once("..").ok_or_else(|| bad("no '..'"))?;
    let num = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| bad(&format!("'{t}' is not a step number")))
    };
    let (a, b) = (num(a)?, num(b.trim_start_matches('='))?);
    if b < a {
        return Err(bad("the last step is before the first"));
    }
    if b - a >= crate::render::MAX_FRAMES {
        return Err(bad(&format!(
            "more than {} steps",
            crate::render::MAX_FRAMES
        )));
    }
    Ok((a, b))
}

impl PrepareArgs {
    /// The prepare job these arguments describe (validated).
    pub fn job(&self) -> Result<PrepareJob> {
        let layout = Layout::new(self.ranks, self.interleave)?;
        let filter = Filter::parse(&self.filter)?;
        // The step and ERT a cost split balances, checked as a render's.
        RenderParams {
            step: self.step,
            shading: true,
            ert: self.ert,
            ..RenderParams::default()
        }
        .validate()?;
        Ok(PrepareJob {
            source: self.vol.source()?,
            layout,
            filter,
            brick: self.brick,
            balance: BalanceMode::parse(&self.balance)?,
            summary: match (&self.summary, BalanceMode::parse(&self.balance)?) {
                (Some(p), BalanceMode::Voxels) => {
                    return Err(DriverError::Usage(format!(
                        "--summary {}: only --balance cost reads a summary",
                        p.display()
                    )))
                }
                _ => self.summary.clone(),
            },
            tf: self.tf.clone(),
            view: {
                let v: Vec<f64> = parse_list("--view", &self.view, 2)?;
                crate::prepare::balance::FrameView {
                    camera: CameraSpec {
                        az_deg: v[0],
                        el_deg: v[1],
                        projection: Projection::Ortho,
                        width: 1024,
                        height: 1024,
                        zoom: 1.0,
                        up: kernel::camera::DEFAULT_UP,
                        roll_deg: 0.0,
                        focal: None,
                        position: None,
                    },
                    step: self.step,
                    ert: self.ert,
                    // What a render of these files skips: the rank files'
                    // bricks, or the kernel's linear blocks.
                    skip: Some(if self.brick == 0 {
                        kernel::paths::LINEAR_BLOCK
                    } else {
                        self.brick
                    }),
                    // and, by default, transparent cells in kept blocks.
                    cells: kernel::paths::KernelOptions::default().cell_mask(),
                }
            },
            out: self.out.clone(),
            stats: self.stats.clone(),
        })
    }
}

impl SweepArgs {
    /// The sweep job these arguments describe (lists parsed; the preset
    /// fills the rest when the sweep is planned).
    pub fn job(&self) -> Result<SweepJob> {
        let preset = match self.preset.as_str() {
            "quick" => PresetName::Quick,
            "full" => PresetName::Full,
            p => {
                return Err(DriverError::Usage(format!(
                    "--preset '{p}' must be quick or full"
                )))
            }
        };
        let strings = |v: &Option<String>| {
            v.as_ref()
                .map(|s| s.split(',').map(|p| p.trim().to_string()).collect())
        };
        let opt = |what: &str, v: &Option<String>| -> Result<Option<Vec<f64>>> {
            v.as_deref().map(|s| list(what, s)).transpose()
        };
        Ok(SweepJob {
            preset,
            datasets: strings(&self.datasets),
            ranks: self
                .ranks
                .as_deref()
                .map(|s| list("--ranks", s))
                .transpose()?,
            interleave: match self.interleave.as_deref() {
                None | Some("all") => None,
                Some(s) => Some(list("--interleave", s)?),
            },
            sizes: self
                .sizes
                .as_deref()
                .map(|s| list("--sizes", s))
                .transpose()?,
            knob_size: self.knob_size,
            filters: self
                .filters
                .as_deref()
                .map(|s| {
                    s.split(',')
                        .map(|f| Filter::parse(f.trim()).map_err(DriverError::from))
                        .collect::<Result<Vec<_>>>()
                })
                .transpose()?,
            steps: opt("--steps", &self.steps)?,
            erts: opt("--erts", &self.erts)?,
            precisions: self
                .precisions
                .as_deref()
                .map(|s| {
                    s.split(',')
                        .map(|p| {
                            Precision::parse(p.trim()).ok_or_else(|| {
                                DriverError::Usage(format!(
                                    "--precisions: '{p}' must be f32, u16 or u8"
                                ))
                            })
                        })
                        .collect::<Result<Vec<_>>>()
                })
                .transpose()?,
            repeat: self.repeat,
            threads: self.threads,
            mpi_launcher: self.mpi_launcher.clone(),
            no_breaks: self.no_breaks,
            grid_only: self.grid_only,
            out: self.out.clone(),
        })
    }
}

impl ModelArgs {
    /// The model job these arguments describe.
    pub fn job(&self) -> Result<ModelJob> {
        Ok(ModelJob {
            results: self.results.clone(),
            networks: self
                .networks
                .split(',')
                .map(|s| Network::preset(s.trim()))
                .collect::<Result<_>>()?,
            datasets: self.datasets.split(',').map(|s| s.trim().into()).collect(),
            sizes: self
                .sizes
                .split(',')
                .map(|s| {
                    s.trim()
                        .parse()
                        .map_err(|_| DriverError::Usage(format!("--sizes: '{s}' is not a number")))
                })
                .collect::<Result<_>>()?,
            max_ranks: self.max_ranks,
            balance: BalanceMode::parse(&self.balance)?,
        })
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Command::Render(a) => crate::render::run(&a.job()?),
        Command::Prepare(a) => crate::prepare::run(&a.job()?),
        Command::Summarize(a) => {
            check_folder("--out", &a.out)?;
            crate::prepare::summary::run(&a.vol.source()?, &a.out)
        }
        Command::Sweep(a) => crate::study::sweep::run(&a.job()?),
        Command::Model(a) => crate::study::model::run(&a.job()?),
        Command::Tune(a) => crate::tune::run(&a.job()?),
        Command::Report(a) => crate::study::report::run(&ReportJob {
            dir: a.dir,
            out: a.out,
            mpi_dir: a.mpi_dir,
        }),
        Command::Compare { a, b, json } => crate::compare::run(&a, &b, json),
        Command::Export {
            dataset,
            synth_size,
            out,
        } => {
            let v = crate::scene::load_volume(&crate::scene::VolumeSource::Dataset {
                name: dataset,
                size: synth_size,
            })?;
            kernel::image::write_atomic(&out, &v.data)?;
            crate::emit(&format!(
                "{} {}x{}x{} u8 spacing {},{},{} -> {}\n",
                v.name,
                v.dims[0],
                v.dims[1],
                v.dims[2],
                v.spacing[0],
                v.spacing[1],
                v.spacing[2],
                out.display()
            ))
        }
        Command::Tf { name } => {
            let tf = kernel::transfer::TransferFunction::from_arg(&name)?;
            let mut s = format!("# ivr transfer function {name}: 256 rows r,g,b,a (straight colour, opacity per voxel)\n");
            for e in &tf.table {
                s += &format!("{},{},{},{}\n", e[0], e[1], e[2], e[3]);
            }
            crate::emit(&s)
        }
        Command::Bench {
            what: BenchCommand::Composite(a),
        } => crate::bench::run_composite(&a.job()?),
    }
}

/// A `--precision` value: None for auto (the backend's default,
/// [`comm::strategy::Precision::default_for`]).
pub fn parse_precision(s: &str) -> Result<Option<Precision>> {
    if s == "auto" {
        return Ok(None);
    }
    Precision::parse(s).map(Some).ok_or_else(|| {
        DriverError::Usage(format!("--precision '{s}' must be auto, f32, u16 or u8"))
    })
}

/// A `--compositor` value.
pub fn parse_compositor(s: &str) -> Result<Strategy> {
    Strategy::parse(s).ok_or_else(|| {
        DriverError::Usage(format!(
            "--compositor '{s}' must be one of {}",
            comm::strategy::Strategy::ALL.map(|c| c.name()).join(", ")
        ))
    })
}
