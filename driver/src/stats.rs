//! Frame statistics: what `ivr render --stats` writes, computed from the
//! per-rank figures rank 0 gathered.
use crate::frame::{FrameResult, FrameSpec};
use crate::prepare::Manifest;
use crate::{DriverError, Result};
use kernel::camera::Projection;
use serde::{Deserialize, Serialize};

/// What reproduces an image besides the volume (#12), in the stats of one
/// rank and of N alike: the transfer function (preset or file), the zoom,
/// the perspective field of view (absent for orthographic views), the
/// camera's view-up and roll, the voxel spacing used, the background and
/// ivr's version. Fields absent in older stats take their defaults.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(default)]
pub struct Reproduce {
    pub tf: String,
    pub zoom: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fov_deg: Option<f64>,
    pub up: [f64; 3],
    pub roll_deg: f64,
    pub spacing: [f64; 3],
    /// RGB in 0..1 (black in older stats, and when transparent).
    pub background: [f32; 3],
    /// `--background transparent`: an RGBA image (false in older stats).
    pub transparent: bool,
    pub version: String,
    /// The CPU model of the machine that wrote the stats (rank 0's under
    /// MPI): every figure goes with the CPU it was measured on.
    pub cpu: String,
    /// The flags that name the input again (`scene::VolumeSource::flags`,
    /// or `--prepared DIR`; "" in older stats).
    pub input: String,
    /// Whether opacity was corrected for the step (`--opacity-correction`;
    /// on in older stats, the default).
    pub opacity_correction: bool,
    /// `--focal-point` and `--position` as given (absent when not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub focal_point: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    /// The stored sample width, "u8" or "u16" (#12; u8 in older stats).
    pub voxel: String,
}

impl Default for Reproduce {
    fn default() -> Self {
        Reproduce {
            tf: String::new(),
            zoom: 1.0,
            fov_deg: None,
            up: kernel::camera::DEFAULT_UP,
            roll_deg: 0.0,
            spacing: [1.0; 3],
            background: [0.0; 3],
            transparent: false,
            version: String::new(),
            cpu: String::new(),
            input: String::new(),
            opacity_correction: true,
            focal_point: None,
            position: None,
            voxel: kernel::volume::Voxel::U8.name().into(),
        }
    }
}

impl Reproduce {
    /// The figures of a frame of `camera` over voxels of `spacing`.
    pub fn of(
        tf: String,
        camera: &kernel::camera::CameraSpec,
        spacing: [f64; 3],
        background: comm::pixel::Background,
    ) -> Self {
        Reproduce {
            tf,
            zoom: camera.zoom,
            fov_deg: fov_deg(&camera.projection),
            up: camera.up,
            roll_deg: camera.roll_deg,
            spacing,
            background: background.rgb(),
            transparent: background == comm::pixel::Background::Transparent,
            version: version(),
            cpu: crate::cpu_model(),
            input: String::new(),
            opacity_correction: true,
            focal_point: camera.focal,
            position: camera.position,
            voxel: kernel::volume::Voxel::U8.name().into(),
        }
    }
}

/// Stats of a single-rank frame. Every field it shares with
/// [`FrameStats`] has the same type and meaning there: per-rank figures
/// are arrays (of one entry here), maxima are named `_max` and are over
/// ranks; the spread over `--repeat` is `repeat_render_s_min/max`.
#[derive(Serialize, Debug)]
pub struct SingleStats {
    pub dataset: String,
    pub dims: [usize; 3],
    pub width: u32,
    pub height: u32,
    pub view: [f64; 2],
    pub projection: String,
    pub step: f64,
    pub shading: bool,
    /// The gradient estimator ("central" or "cell", `--normals`).
    pub normals: &'static str,
    pub ert: f64,
    pub threads: usize,
    pub path: &'static str,
    pub isa: &'static str,
    /// The SIMD path this CPU ran (instruction set and gathers, as
    /// `kernel::simd::chosen` names it), "none" for the other paths.
    pub gathers: &'static str,
    pub skip: bool,
    /// Whether the transparent-cell mask was in force inside kept blocks
    /// (`--cells`, `KernelOptions::cell_mask`: SIMD path, skipping on,
    /// gradients on the fly; 16-bit data has none whatever this says).
    pub cells: bool,
    pub brick: usize,
    /// "on-the-fly" or "precomputed".
    pub gradient: &'static str,
    /// Rays per SIMD packet (8 or 16).
    pub packet: usize,
    /// Whether the sample buffers asked for transparent huge pages.
    pub huge_pages: bool,
    /// Bytes held for the samples in the layout the path read (per rank:
    /// one entry).
    pub resident_bytes: Vec<u64>,
    pub ranks: usize,
    pub samples_total: u64,
    /// Samples interpolated (the rest were in skipped bricks).
    pub samples_evaluated: u64,
    /// Per rank, as in [`FrameStats`] (one entry): the median over the
    /// repeats.
    pub render_s: Vec<f64>,
    /// The maximum over ranks of `render_s`, as in [`FrameStats`].
    pub render_s_max: f64,
    /// The render on the pool's CPU clocks, as in [`FrameStats`] (one
    /// entry: the median over the repeats), and its maximum.
    pub render_cpu_s: Vec<f64>,
    pub render_cpu_s_max: f64,
    /// Seconds before the first render, as in [`FrameStats`] (one entry:
    /// built once for every repeat).
    pub setup_s: Vec<f64>,
    /// The fastest and slowest of the `repeat` renders.
    pub repeat_render_s_min: f64,
    pub repeat_render_s_max: f64,
    pub repeat: usize,
    pub msamples_per_s: f64,
    pub msamples_per_s_per_thread: f64,
    pub backend: &'static str,
    /// Peak resident set of the process (VmHWM), bytes (per rank: one
    /// entry).
    pub peak_rss_bytes: Vec<u64>,
    /// The `ivr tune` plan that chose the kernel's options ("" if none).
    pub plan: String,
    /// Seconds to load (read or generate) the volume, before rendering
    /// (per rank: one entry).
    pub load_s: Vec<f64>,
    /// What reproduces the image (#12), the same fields in both stats.
    #[serde(flatten, default)]
    pub scene: Reproduce,
}

/// Stats of a multi-rank frame (from rank 0).
#[derive(Serialize, Deserialize, Debug, Clone)]
pub struct FrameStats {
    pub dataset: String,
    pub dims: [usize; 3],
    pub ranks: usize,
    pub interleave: u32,
    pub groups: usize,
    pub filter: String,
    /// How the Kd planes were placed: voxels or cost (#14). Absent in
    /// older stats (voxels).
    #[serde(default)]
    pub balance: String,
    /// Seconds the cost pass of a cost split took (0 when the planes
    /// came from a manifest or the voxel counts).
    #[serde(default)]
    pub split_s: f64,
    /// The stored summary the cost split read instead of the volume
    /// (`--summary`, `ivr summarize`; empty: none). Absent in older stats.
    #[serde(default)]
    pub summary: String,
    /// Whether the planes move between frames (`--rebalance`: off, time,
    /// cpu or work) and how many moves this frame's split is after the first
    /// (#14). Absent in older stats (off, 0).
    #[serde(default)]
    pub rebalance: String,
    #[serde(default)]
    pub rebalances: usize,
    /// Seconds the slowest rank spent loading a new share for this frame
    /// because the planes moved its box (what moving data costs; 0
    /// otherwise). Before the render: not in `frame_s` or the emulated
    /// frame time.
    #[serde(default)]
    pub reload_s_max: f64,
    pub width: u32,
    pub height: u32,
    pub view: [f64; 2],
    pub projection: String,
    pub step: f64,
    pub shading: bool,
    /// The gradient estimator (absent in older stats: central).
    #[serde(default = "central")]
    pub normals: String,
    pub ert: f64,
    pub threads: usize,
    pub isa: String,
    pub path: String,
    /// "on-the-fly" or "precomputed" (absent in older stats: on-the-fly).
    #[serde(default = "on_the_fly")]
    pub gradient: String,
    pub gathers: String,
    pub skip: bool,
    /// Whether the transparent-cell mask was in force inside kept blocks
    /// (as the one-rank stats' `cells`; absent in older stats, which had
    /// none).
    #[serde(default)]
    pub cells: bool,
    pub backend: String,
    pub compositor: String,
    pub precision: String,
    /// Seconds each rank took to get its share (map its rank file, or
    /// read and interleave it from the input). Absent in older stats.
    #[serde(default)]
    pub load_s: Vec<f64>,
    pub render_s: Vec<f64>,
    pub render_s_max: f64,
    /// Per rank, the seconds before its render: what the kernel path
    /// builds from the share (kept from frame to frame,
    /// `kernel::paths::Tables`), the scene and the partial image. Absent
    /// in older stats.
    #[serde(default)]
    pub setup_s: Vec<f64>,
    /// (max − mean)/max of the per-rank render times, in percent (the
    /// measure of the paper's Figure 5).
    pub load_imbalance_pct: f64,
    /// Each rank's render on the CPU clocks of its pool's workers: their
    /// CPU seconds shared among them (`kernel::cpu_clock`: the render
    /// without the time its workers were not running). Absent in older
    /// stats; all 0 where thread clocks are unavailable.
    #[serde(default)]
    pub render_cpu_s: Vec<f64>,
    #[serde(default)]
    pub render_cpu_s_max: f64,
    /// `load_imbalance_pct` of `render_cpu_s`.
    #[serde(default)]
    pub cpu_imbalance_pct: f64,
    /// Samples each rank walked (evaluated or skipped, before its rays
    /// ended).
    #[serde(default)]
    pub walked: Vec<u64>,
    /// Samples each rank evaluated (not skipped, before its rays ended).
    #[serde(default)]
    pub evaluated: Vec<u64>,
    /// (max − mean)/max over the ranks of their work, evaluated samples
    /// plus `CELL_COST` of each one the cell mask passed over
    /// (`cell_skipped`), `EMPTY_COST` of each skipped one and `RAY_COST` of each ray
    /// its kernel set up (`rays`; what `--balance cost`
    /// balances; the fit of `scripts/balance_fit.py`), in percent: the
    /// imbalance of the work itself, free of timing noise.
    #[serde(default)]
    pub work_imbalance_pct: f64,
    pub composite_s: Vec<f64>,
    pub composite_s_max: f64,
    pub convert_s: Vec<f64>,
    pub convert_s_max: f64,
    pub gather_s: Vec<f64>,
    pub gather_s_max: f64,
    pub rearrange_s: f64,
    /// Wall-clock time of the whole frame on rank 0.
    pub frame_s: f64,
    /// In-process only: render_s_max + the communication stages, i.e. the
    /// frame time N nodes would see (in-process ranks render one after the
    /// other on the shared cores).
    pub frame_s_emulated: f64,
    pub composite_stages: u32,
    pub bytes_sent: Vec<u64>,
    pub resident_voxels: Vec<u64>,
    pub partial_pixels: Vec<u64>,
    /// Rays each rank's kernel set up: its partial image's pixels inside
    /// the outline of its box (every pixel of its clip with `--path
    /// reference`); what the work's `RAY_COST` term counts. Absent in
    /// older stats.
    #[serde(default)]
    pub rays: Vec<u64>,
    /// Samples each rank evaluated with opacity above zero: composited,
    /// and shaded when shading is on (0 with `--path reference`). Not in
    /// the work model: `scripts/balance_fit.py` fits a price for them and
    /// it lowers the median error of a rank's predicted time by about a
    /// point. Absent in older stats.
    #[serde(default)]
    pub shaded: Vec<u64>,
    /// Samples of kept blocks each rank's transparent-cell mask passed over
    /// (walked, not evaluated; `--cells`). Absent in older stats.
    #[serde(default)]
    pub cell_skipped: Vec<u64>,
    /// Bytes each rank holds for its samples (bricks with apron, or the
    /// linear lattice).
    pub resident_bytes: Vec<u64>,
    pub samples_total: u64,
    pub samples_evaluated: u64,
    /// Samples per second of one rank's render, averaged over ranks: the
    /// kernel's speed as one node would see it.
    pub msamples_per_s: f64,
    pub msamples_per_s_per_thread: f64,
    /// Peak resident set per rank (VmHWM), bytes; in process all ranks
    /// are one process and report its peak. Absent in older stats.
    #[serde(default)]
    pub peak_rss_bytes: Vec<u64>,
    /// Frames per second at steady state with overlap, from this frame's
    /// stages as N nodes would run them: 1 / max(render max, composite +
    /// convert + gather max + rearrange) (`frame::pipeline::steady_period`;
    /// the README's overlap table measures the real pipelines).
    #[serde(default)]
    pub frames_per_s_emulated: f64,
    /// Index of the frame in a many-frame run (0 for a single frame).
    #[serde(default)]
    pub frame: usize,
    /// The time step it shows (`--frames`), absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_step: Option<usize>,
    /// Whether its render overlapped the previous frame's compositing.
    #[serde(default)]
    pub overlap: bool,
    /// The `ivr tune` plan whose entry for this CPU chose the kernel's
    /// options ("" when none did).
    #[serde(default)]
    pub plan: String,
    /// What reproduces the image (#12), the same fields in both stats.
    #[serde(flatten, default)]
    pub scene: Reproduce,
}

/// The render parameters a PNG carries (#12), as one JSON object in its
/// `ivr:parameters` text chunk: what in the stats decides the pixels —
/// the input, the image, the camera, the sampling, the transfer function,
/// the split — and not what leaves them as they are (timings, the CPU,
/// the instruction set, gathers, brick layout, packet, huge pages,
/// threads, backend: tests/simd.rs and tests/cli.rs show the same bytes
/// across those), so one image has one text wherever it was rendered.
#[derive(Serialize, Debug)]
pub struct ImageParams<'a> {
    pub input: &'a str,
    pub dataset: &'a str,
    pub dims: [usize; 3],
    pub width: u32,
    pub height: u32,
    pub view: [f64; 2],
    pub projection: &'a str,
    pub step: f64,
    pub shading: bool,
    pub normals: &'a str,
    pub ert: f64,
    pub ranks: usize,
    pub interleave: u32,
    /// The prefilter ("none" at i = 0, where it filters nothing).
    pub filter: &'a str,
    pub balance: &'a str,
    /// The kernel's path, gradients and the compositing precision: each
    /// changes pixels (within the tolerances tests/simd.rs and
    /// tests/composite.rs allow), so each is recorded.
    pub path: &'a str,
    pub gradient: &'a str,
    pub precision: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_step: Option<usize>,
    pub tf: &'a str,
    pub zoom: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fov_deg: Option<f64>,
    pub up: [f64; 3],
    pub roll_deg: f64,
    pub spacing: [f64; 3],
    pub background: [f32; 3],
    pub transparent: bool,
    pub opacity_correction: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub focal_point: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    pub voxel: &'a str,
    pub version: &'a str,
}

impl<'a> ImageParams<'a> {
    fn with_scene(self, r: &'a Reproduce) -> Self {
        ImageParams {
            input: &r.input,
            tf: &r.tf,
            zoom: r.zoom,
            fov_deg: r.fov_deg,
            up: r.up,
            roll_deg: r.roll_deg,
            spacing: r.spacing,
            background: r.background,
            transparent: r.transparent,
            opacity_correction: r.opacity_correction,
            focal_point: r.focal_point,
            position: r.position,
            voxel: &r.voxel,
            version: &r.version,
            ..self
        }
    }

    /// The parameters of a one-rank image.
    pub fn of_single(s: &'a SingleStats) -> Self {
        ImageParams {
            dataset: &s.dataset,
            dims: s.dims,
            width: s.width,
            height: s.height,
            view: s.view,
            projection: &s.projection,
            step: s.step,
            shading: s.shading,
            normals: s.normals,
            ert: s.ert,
            ranks: 1,
            interleave: 0,
            filter: "none",
            balance: "voxels",
            path: s.path,
            gradient: s.gradient,
            precision: "none",
            time_step: None,
            ..Self::blank()
        }
        .with_scene(&s.scene)
    }

    /// The parameters of an N-rank image.
    pub fn of_frame(s: &'a FrameStats) -> Self {
        ImageParams {
            dataset: &s.dataset,
            dims: s.dims,
            width: s.width,
            height: s.height,
            view: s.view,
            projection: &s.projection,
            step: s.step,
            shading: s.shading,
            normals: &s.normals,
            ert: s.ert,
            ranks: s.ranks,
            interleave: s.interleave,
            filter: if s.interleave == 0 { "none" } else { &s.filter },
            path: &s.path,
            gradient: &s.gradient,
            precision: &s.precision,
            balance: if s.balance.is_empty() {
                "voxels"
            } else {
                &s.balance
            },
            time_step: s.time_step,
            ..Self::blank()
        }
        .with_scene(&s.scene)
    }

    fn blank() -> Self {
        ImageParams {
            input: "",
            dataset: "",
            dims: [0; 3],
            width: 0,
            height: 0,
            view: [0.0; 2],
            projection: "",
            step: 0.0,
            shading: false,
            normals: "",
            ert: 0.0,
            ranks: 0,
            interleave: 0,
            filter: "",
            balance: "",
            path: "",
            gradient: "",
            precision: "",
            time_step: None,
            tf: "",
            zoom: 0.0,
            fov_deg: None,
            up: [0.0; 3],
            roll_deg: 0.0,
            spacing: [0.0; 3],
            background: [0.0; 3],
            transparent: false,
            opacity_correction: false,
            focal_point: None,
            position: None,
            voxel: "u8",
            version: "",
        }
    }

    /// The PNG text chunks: `Software` (the PNG keyword for the program)
    /// and `ivr:parameters` (this, as JSON).
    pub fn png_text(&self) -> Vec<(String, String)> {
        vec![
            ("Software".into(), self.version.to_string()),
            (
                PARAMETERS_KEY.into(),
                serde_json::to_string(self).expect("plain fields serialise"),
            ),
        ]
    }
}

/// The keyword of the PNG text chunk that holds [`ImageParams`].
pub const PARAMETERS_KEY: &str = "ivr:parameters";

fn on_the_fly() -> String {
    "on-the-fly".into()
}

fn central() -> String {
    "central".into()
}

/// How gradients are taken: "on-the-fly" or "precomputed".
pub fn gradient_name(k: &kernel::paths::KernelOptions) -> &'static str {
    if k.precomputed_gradients {
        "precomputed"
    } else {
        "on-the-fly"
    }
}

/// The SIMD path (instruction set and gathers) a frame runs on this CPU.
pub fn gathers(k: &kernel::paths::KernelOptions) -> &'static str {
    match k.path {
        kernel::paths::KernelPath::Simd => kernel::simd::chosen(k.isa),
        _ => "none",
    }
}

/// "ortho" or "persp".
pub fn projection_name(p: &Projection) -> &'static str {
    match p {
        Projection::Ortho => "ortho",
        Projection::Persp { .. } => "persp",
    }
}

impl FrameStats {
    /// Parses the stats JSON `ivr render --stats` wrote.
    pub fn from_json(v: &serde_json::Value) -> Result<Self> {
        serde_json::from_value(v.clone())
            .map_err(|e| DriverError::Usage(format!("not an ivr multi-rank stats object: {e}")))
    }
}

/// The stats of one multi-rank frame, from rank 0's figures.
pub fn frame_stats(
    m: &Manifest,
    frame: &FrameSpec,
    r: &FrameResult,
    threads: usize,
    backend: &'static str,
) -> FrameStats {
    let col = |f: &dyn Fn(&crate::frame::RankFigures) -> f64| {
        r.figures.iter().map(f).collect::<Vec<f64>>()
    };
    let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
    let render_s = col(&|f| f.render_s);
    let rmax = max(&render_s);
    let render_cpu_s = col(&|f| f.render_cpu_s);
    let setup_s = col(&|f| f.setup_s);
    let (composite_s, convert_s, gather_s) = (
        col(&|f| f.composite_s),
        col(&|f| f.convert_s),
        col(&|f| f.gather_s),
    );
    // The compositing half of an overlapped frame (#10).
    let rest = max(&composite_s) + max(&convert_s) + max(&gather_s) + r.rearrange_s;
    let samples: u64 = r.figures.iter().map(|f| f.samples).sum();
    let evaluated: u64 = r.figures.iter().map(|f| f.evaluated).sum();
    // Each rank's own rate, averaged: in-process ranks render one after
    // another on the whole machine, MPI ranks on their own cores.
    let rate = r
        .figures
        .iter()
        .map(|f| f.samples as f64 / f.render_s.max(1e-12) / 1e6)
        .sum::<f64>()
        / r.figures.len() as f64;
    let per_rank: Vec<u64> = r.figures.iter().map(|f| f.evaluated).collect();
    let work: Vec<f64> = r
        .figures
        .iter()
        .map(|f| {
            crate::prepare::balance::kernel_work(f.samples, f.evaluated, f.cell_skipped, f.rays)
        })
        .collect();
    let emulated = rmax + max(&composite_s) + max(&convert_s) + max(&gather_s) + r.rearrange_s;
    FrameStats {
        dataset: m.volume.clone(),
        dims: m.dims,
        ranks: m.ranks,
        interleave: m.interleave,
        groups: m.ranks >> m.interleave,
        filter: m.filter.clone(),
        balance: m.balance.clone(),
        split_s: 0.0,
        summary: String::new(),
        rebalance: "off".into(),
        rebalances: 0,
        reload_s_max: max(&col(&|f| f.reload_s)),
        width: frame.camera.width,
        height: frame.camera.height,
        view: [frame.camera.az_deg, frame.camera.el_deg],
        projection: projection_name(&frame.camera.projection).into(),
        step: frame.params.step,
        shading: frame.params.shading,
        normals: frame.params.normals.name().into(),
        ert: frame.params.ert,
        threads,
        isa: kernel::isa::name().into(),
        path: frame.kernel.path.name().into(),
        gradient: gradient_name(&frame.kernel).into(),
        gathers: gathers(&frame.kernel).into(),
        skip: frame.kernel.skip,
        cells: frame.kernel.cell_mask(),
        backend: backend.into(),
        compositor: frame.compositor.name().into(),
        precision: frame.precision.name().into(),
        load_s: col(&|f| f.load_s),
        render_s_max: rmax,
        load_imbalance_pct: 100.0 * crate::frame::rebalance::imbalance(&render_s),
        render_cpu_s_max: max(&render_cpu_s),
        cpu_imbalance_pct: 100.0 * crate::frame::rebalance::imbalance(&render_cpu_s),
        render_cpu_s,
        setup_s,
        work_imbalance_pct: 100.0 * crate::frame::rebalance::imbalance(&work),
        evaluated: per_rank,
        walked: r.figures.iter().map(|f| f.samples).collect(),
        composite_s_max: max(&composite_s),
        convert_s_max: max(&convert_s),
        gather_s_max: max(&gather_s),
        render_s,
        composite_s,
        convert_s,
        gather_s,
        rearrange_s: r.rearrange_s,
        frame_s: r.frame_s,
        frame_s_emulated: emulated,
        composite_stages: r.rounds,
        bytes_sent: r.figures.iter().map(|f| f.bytes_sent).collect(),
        resident_voxels: r.figures.iter().map(|f| f.resident_voxels).collect(),
        partial_pixels: r.figures.iter().map(|f| f.partial_pixels).collect(),
        rays: r.figures.iter().map(|f| f.rays).collect(),
        shaded: r.figures.iter().map(|f| f.shaded).collect(),
        cell_skipped: r.figures.iter().map(|f| f.cell_skipped).collect(),
        resident_bytes: r.figures.iter().map(|f| f.resident_bytes).collect(),
        samples_total: samples,
        samples_evaluated: evaluated,
        msamples_per_s: rate,
        msamples_per_s_per_thread: rate / threads as f64,
        peak_rss_bytes: r.figures.iter().map(|f| f.peak_rss_bytes).collect(),
        frames_per_s_emulated: 1.0 / crate::frame::pipeline::steady_period(rmax, rest).max(1e-12),
        frame: 0,
        time_step: None,
        overlap: false,
        plan: String::new(),
        scene: Reproduce {
            voxel: m.voxel.clone(),
            ..Reproduce::of(String::new(), &frame.camera, m.spacing, frame.background)
        },
    }
}

/// The field of view of a perspective projection (None: orthographic).
pub fn fov_deg(p: &Projection) -> Option<f64> {
    match p {
        Projection::Ortho => None,
        Projection::Persp { fov_deg } => Some(*fov_deg),
    }
}

/// ivr's version as the stats name it.
pub fn version() -> String {
    format!("ivr {}", env!("CARGO_PKG_VERSION"))
}
