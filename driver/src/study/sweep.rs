//! `ivr sweep`: the study's runner (issue #5). Every valid combination of
//! dataset × N × i × size (the paper's section 4 grid), plus one series
//! per method knob (interleaving filter, step, early-termination
//! threshold, compositing precision, opacity correction) and the "where
//! methods break" cases, each rendered through the real pipeline
//! (in-process, or under an MPI launcher), timed (median of R repeats),
//! and scored against a reference image: the single-rank, i = 0 render of
//! the same view at a quarter of the step with early termination off.
//!
//! Output: `DIR/results.csv` (one row per run; failed runs are rows with
//! their error), `DIR/images/*.png`, and the charts of [`super::charts`].
use super::results::{write_csv, Row};
use crate::frame::{self, raycast, FrameSpec, Precision, Strategy};
use crate::prepare::{self, BalanceMode, TempPrepared};
use crate::stats::{frame_stats, FrameStats};
use crate::{DriverError, Result};
use comm::partition::Layout;
use kernel::camera::{CameraSpec, Projection};
use kernel::interleave::Filter;
use kernel::paths::KernelOptions;
use kernel::reference::RenderParams;
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Step of every run unless a series varies it (voxels).
pub const BASE_STEP: f64 = 0.5;
/// Early-termination threshold unless a series varies it.
pub const BASE_ERT: f64 = 0.99;
/// The reference renders at this fraction of the run's step, ERT off.
pub const REFERENCE_STEP_FACTOR: f64 = 0.25;
/// Default view (azimuth, elevation), as `ivr render`.
pub const BASE_VIEW: [f64; 2] = [30.0, 20.0];

/// One run to do.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    pub series: &'static str,
    pub label: String,
    pub dataset: String,
    pub n: usize,
    pub i: u32,
    pub size: u32,
    pub filter: Filter,
    pub step: f64,
    pub ert: f64,
    pub precision: Precision,
    pub compositor: Strategy,
    /// How the Kd planes are placed (#14).
    pub balance: BalanceMode,
    pub opacity_correction: bool,
    pub tf: Option<String>,
    pub view: [f64; 2],
    pub projection: Projection,
    pub zoom: f64,
}

impl Job {
    fn base(dataset: &str, n: usize, i: u32, size: u32) -> Job {
        Job {
            series: "grid",
            label: format!("N={n} i={i}"),
            dataset: dataset.into(),
            n,
            i,
            size,
            filter: Filter::Tent,
            step: BASE_STEP,
            ert: BASE_ERT,
            precision: Precision::F32,
            compositor: Strategy::default(),
            balance: BalanceMode::Voxels,
            opacity_correction: true,
            tf: None,
            view: BASE_VIEW,
            projection: Projection::Ortho,
            zoom: 1.0,
        }
    }

    /// File-name-safe identity.
    pub fn id(&self) -> String {
        let mut s = format!(
            "{}_{}_n{}_i{}_{}_{}_s{}_e{}_{}",
            self.series,
            self.dataset,
            self.n,
            self.i,
            self.size,
            self.filter.name(),
            self.step,
            self.ert,
            self.precision.name()
        );
        if !self.opacity_correction {
            s += "_nocorr";
        }
        if self.compositor != Strategy::default() {
            s += &format!("_{}", self.compositor.name());
        }
        if self.balance != BalanceMode::Voxels {
            s += &format!("_{}", self.balance.name());
        }
        if self.series == "break" {
            s += &format!("_{}", self.label);
        }
        s.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                    c
                } else {
                    '-'
                }
            })
            .collect()
    }

    fn spec(&self) -> CameraSpec {
        CameraSpec {
            az_deg: self.view[0],
            el_deg: self.view[1],
            projection: self.projection,
            width: self.size,
            height: self.size,
            zoom: self.zoom,
            up: kernel::camera::DEFAULT_UP,
            roll_deg: 0.0,
            focal: None,
            position: None,
        }
    }

    /// The reference image this run is scored against.
    fn reference_key(&self) -> String {
        format!(
            "{}_{}_{:?}_{:?}_{}_{}_{}",
            self.dataset,
            self.size,
            self.view,
            self.projection,
            self.zoom,
            self.tf.as_deref().unwrap_or("default"),
            self.step.min(BASE_STEP)
        )
    }
}

/// The runs a sweep does, in an order that reuses prepared rank files.
pub fn plan(a: &SweepJob) -> Result<Vec<Job>> {
    let p = Preset::of(a)?;
    let mut jobs = Vec::new();
    let valid = |n: usize, i: u32| Layout::new(n, i).is_ok();
    let is = |n: usize| -> Vec<u32> {
        (0..=n.trailing_zeros())
            .filter(|i| p.interleave.as_ref().is_none_or(|l| l.contains(i)))
            .collect()
    };
    for d in &p.datasets {
        for &size in &p.sizes {
            for &n in &p.ranks {
                for i in is(n) {
                    if valid(n, i) {
                        jobs.push(Job::base(d, n, i, size));
                    }
                }
            }
        }
        if p.grid_only {
            continue;
        }
        // Knob series at the largest power-of-two N (the paper's rank
        // counts) and the knob size, every i where the knob acts.
        let n = p
            .ranks
            .iter()
            .copied()
            .filter(|n| n.is_power_of_two())
            .max()
            .unwrap_or_else(|| *p.ranks.iter().max().unwrap_or(&1));
        let size = p.knob_size;
        for i in is(n) {
            let b = Job::base(d, n, i, size);
            if i > 0 {
                for &f in &p.filters {
                    jobs.push(Job {
                        series: "filter",
                        label: format!("filter={}", f.name()),
                        filter: f,
                        ..b.clone()
                    });
                }
            }
            for &s in &p.steps {
                jobs.push(Job {
                    series: "step",
                    label: format!("step={s}"),
                    step: s,
                    ..b.clone()
                });
            }
            for &e in &p.erts {
                jobs.push(Job {
                    series: "ert",
                    label: format!("ert={e}"),
                    ert: e,
                    ..b.clone()
                });
            }
            if i < n.trailing_zeros() {
                // Every strategy at this N, and at the largest N if it is
                // not a power of two (where binary swap must fold).
                let nmax = *p.ranks.iter().max().unwrap_or(&n);
                let mut counts = vec![n];
                if nmax != n {
                    counts.push(nmax);
                }
                for nn in counts {
                    if Layout::new(nn, i).is_err() || nn >> i < 2 {
                        continue;
                    }
                    for c in Strategy::ALL {
                        jobs.push(Job {
                            series: "compositor",
                            label: format!("compositor={}", c.name()),
                            compositor: c,
                            ..Job::base(d, nn, i, size)
                        });
                    }
                }
                for &pr in &p.precisions {
                    jobs.push(Job {
                        series: "precision",
                        label: format!("precision={}", pr.name()),
                        precision: pr,
                        ..b.clone()
                    });
                }
            }
        }
        // The Kd split (#14): both balances at every N ≥ 2, the knob
        // size, i = 0 and the largest i that leaves two groups or more
        // (side by side in one series, so each pair ran the same way).
        for &nn in &p.ranks {
            let itop = (0..=nn.trailing_zeros()).rfind(|&i| nn >> i >= 2);
            let mut is_ = vec![0];
            is_.extend(itop.filter(|&i| i > 0));
            for i in is_ {
                if nn < 2 || !valid(nn, i) {
                    continue;
                }
                for bal in BalanceMode::ALL {
                    jobs.push(Job {
                        series: "balance",
                        label: format!("balance={}", bal.name()),
                        balance: bal,
                        ..Job::base(d, nn, i, p.knob_size)
                    });
                }
            }
        }
        // Opacity correction off at large steps (it is what keeps the
        // image's opacity independent of the step).
        if p.breaks {
            for &s in &[2.0, 4.0] {
                for oc in [true, false] {
                    jobs.push(Job {
                        series: "opacity",
                        label: format!("step={s} correction={}", if oc { "on" } else { "off" }),
                        step: s,
                        opacity_correction: oc,
                        ..Job::base(d, n, 0, size)
                    });
                }
            }
        }
    }
    if p.breaks && !p.grid_only {
        jobs.extend(break_jobs(*p.ranks.iter().max().unwrap_or(&1), p.knob_size));
    }
    // Group by prepared directory (dataset, N, i, filter) so each is
    // prepared once; keep the order stable otherwise.
    let mut seen = Vec::new();
    jobs.retain(|j| {
        let id = j.id();
        let fresh = !seen.contains(&id);
        seen.push(id);
        fresh
    });
    jobs.sort_by_key(|j| (j.dataset.clone(), j.n, j.i, j.filter.name()));
    Ok(jobs)
}

/// "Where methods break": thin features at high i, near-opaque and
/// all-transparent transfer functions, and the hard views.
fn break_jobs(n: usize, size: u32) -> Vec<Job> {
    let mut v = Vec::new();
    let lmax = n.trailing_zeros();
    for i in 0..=lmax {
        v.push(Job {
            series: "break",
            label: format!("thin shell i={i}"),
            ..Job::base("shell", n, i, size)
        });
    }
    for f in [Filter::None, Filter::Lanczos] {
        v.push(Job {
            series: "break",
            label: format!("thin shell i={lmax} filter={}", f.name()),
            filter: f,
            ..Job::base("shell", n, lmax, size)
        });
    }
    for i in [0, lmax] {
        for tf in ["opaque", "transparent"] {
            v.push(Job {
                series: "break",
                label: format!("tf {tf} i={i}"),
                tf: Some(tf.into()),
                ..Job::base("hipip", n, i, size)
            });
        }
    }
    let hard: [(&str, [f64; 2], Projection, f64); 6] = [
        ("axis-aligned", [0.0, 0.0], Projection::Ortho, 1.0),
        ("grazing", [45.0, 89.9], Projection::Ortho, 1.0),
        (
            "inside",
            [30.0, 20.0],
            Projection::Persp { fov_deg: 60.0 },
            8.0,
        ),
        ("one-pixel", [30.0, 20.0], Projection::Ortho, 0.004),
        ("far-exceeds-screen", [30.0, 20.0], Projection::Ortho, 40.0),
        (
            "invalid-zoom",
            [30.0, 20.0],
            Projection::Persp { fov_deg: 30.0 },
            -1.0,
        ),
    ];
    for (name, view, projection, zoom) in hard {
        v.push(Job {
            series: "break",
            label: format!("view {name}"),
            view,
            projection,
            zoom,
            ..Job::base("hipip", n, lmax.min(2), size)
        });
    }
    v
}

/// The two presets of `ivr sweep`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PresetName {
    /// ≤ 10 min on 2 cores: sizes 256, 512.
    Quick,
    /// Adds 1024, more steps and ERTs, knob series at 512, 3 repeats.
    Full,
}

impl PresetName {
    /// "quick" or "full".
    pub fn name(self) -> &'static str {
        match self {
            PresetName::Quick => "quick",
            PresetName::Full => "full",
        }
    }
}

/// `ivr sweep`: the lists a user gave (None: the preset's), and where
/// to write.
#[derive(Clone, Debug)]
pub struct SweepJob {
    pub preset: PresetName,
    pub datasets: Option<Vec<String>>,
    pub ranks: Option<Vec<usize>>,
    /// None: every valid i.
    pub interleave: Option<Vec<u32>>,
    pub sizes: Option<Vec<u32>>,
    pub knob_size: Option<u32>,
    pub filters: Option<Vec<Filter>>,
    pub steps: Option<Vec<f64>>,
    pub erts: Option<Vec<f64>>,
    pub precisions: Option<Vec<Precision>>,
    pub repeat: Option<usize>,
    pub threads: Option<usize>,
    /// Run every frame through MPI, e.g. "mpirun -np {n} --oversubscribe".
    pub mpi_launcher: Option<String>,
    pub no_breaks: bool,
    pub grid_only: bool,
    pub out: PathBuf,
}

/// Lists of a sweep, after the preset fills what the job leaves out.
struct Preset {
    datasets: Vec<String>,
    ranks: Vec<usize>,
    interleave: Option<Vec<u32>>,
    sizes: Vec<u32>,
    knob_size: u32,
    filters: Vec<Filter>,
    steps: Vec<f64>,
    erts: Vec<f64>,
    precisions: Vec<Precision>,
    breaks: bool,
    grid_only: bool,
}

impl Preset {
    fn of(a: &SweepJob) -> Result<Self> {
        let full = a.preset == PresetName::Full;
        fn pick<T: Clone>(v: &Option<Vec<T>>, quick: &[T], fullv: &[T], full: bool) -> Vec<T> {
            v.clone()
                .unwrap_or_else(|| if full { fullv } else { quick }.to_vec())
        }
        let names = ["hipip", "shockwave", "skull"].map(String::from);
        let datasets = pick(&a.datasets, &names, &names, full);
        for d in &datasets {
            if !kernel::datasets::NAMES.contains(&d.as_str()) {
                return Err(DriverError::Kernel(kernel::KernelError::UnknownDataset(
                    d.clone(),
                )));
            }
        }
        let ranks = pick(&a.ranks, &[1, 2, 4, 6, 8, 12], &[1, 2, 4, 6, 8, 12], full);
        for &n in &ranks {
            Layout::new(n, 0)?;
        }
        let sizes = pick(&a.sizes, &[256, 512], &[256, 512, 1024], full);
        if sizes.is_empty() || ranks.is_empty() || datasets.is_empty() {
            return Err(DriverError::Usage(
                "--datasets, --ranks and --sizes need at least one value each".into(),
            ));
        }
        for &s in &sizes {
            if !(16..=8192).contains(&s) {
                return Err(DriverError::Usage(format!(
                    "--sizes: {s} must be in 16..=8192"
                )));
            }
            crate::scene::check_image_memory(s, s)?;
        }
        let knob_size = a.knob_size.unwrap_or(if full { 512 } else { 256 });
        let filters = pick(
            &a.filters,
            &kernel::interleave::FILTERS,
            &kernel::interleave::FILTERS,
            full,
        );
        let steps = pick(
            &a.steps,
            &[0.25, 0.5, 1.0, 2.0],
            &[0.25, 0.5, 1.0, 2.0, 4.0],
            full,
        );
        let erts = pick(&a.erts, &[0.9, 0.99, 1.0], &[0.9, 0.95, 0.99, 1.0], full);
        for &s in &steps {
            RenderParams {
                step: s,
                ..Default::default()
            }
            .validate()?;
        }
        for &e in &erts {
            RenderParams {
                ert: e,
                ..Default::default()
            }
            .validate()?;
        }
        let precisions = pick(&a.precisions, &Precision::ALL, &Precision::ALL, full);
        Ok(Preset {
            datasets,
            ranks,
            interleave: a.interleave.clone(),
            sizes,
            knob_size,
            filters,
            steps,
            erts,
            precisions,
            breaks: !a.no_breaks,
            grid_only: a.grid_only,
        })
    }
}

/// Runs a sweep.
pub fn run(a: &SweepJob) -> Result<()> {
    let jobs = plan(a)?;
    let repeat = a
        .repeat
        .unwrap_or(if a.preset == PresetName::Full { 3 } else { 1 });
    if repeat == 0 {
        return Err(DriverError::Usage("--repeat must be at least 1".into()));
    }
    let a = &SweepJob {
        repeat: Some(repeat),
        ..a.clone()
    };
    let out = a.out.clone();
    let images = out.join("images");
    std::fs::create_dir_all(&images)
        .map_err(|e| DriverError::Usage(format!("{}: cannot create: {e}", images.display())))?;
    let pool = crate::pool(a.threads)?;
    eprintln!(
        "ivr sweep: {} runs ({} preset, repeat {}) -> {}",
        jobs.len(),
        a.preset.name(),
        repeat,
        out.display()
    );
    let bar = indicatif::ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut volumes: BTreeMap<String, Volume> = BTreeMap::new();
    let mut references: BTreeMap<String, Vec<u8>> = BTreeMap::new();
    let mut prepared: PreparedSlot = None;
    let mut rows = Vec::with_capacity(jobs.len());
    for job in &jobs {
        bar.set_message(job.id());
        let row = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run_job(
                a,
                job,
                &pool,
                &images,
                &mut volumes,
                &mut references,
                &mut prepared,
            )
        }))
        .unwrap_or_else(|_| Err(DriverError::Usage("the run panicked".into())));
        rows.push(match row {
            Ok(r) => r,
            Err(e) => failed_row(job, &e.to_string()),
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let csv = out.join("results.csv");
    write_csv(&csv, &rows)?;
    // The command that made the rows, for the report to quote (#12: it
    // used to claim `--preset full` whatever the sweep was).
    let cmd: Vec<String> = std::iter::once("ivr".to_string())
        .chain(std::env::args().skip(1))
        .collect();
    kernel::image::write_atomic(
        &out.join(SWEEP_COMMAND),
        format!("{}\n", cmd.join(" ")).as_bytes(),
    )?;
    let failed = rows.iter().filter(|r| r.status != "ok").count();
    eprintln!(
        "ivr sweep: {} rows ({} failed, each with its error) -> {}",
        rows.len(),
        failed,
        csv.display()
    );
    let charts = super::charts::all(&csv, &out)?;
    eprintln!("ivr sweep: {} charts -> {}", charts.len(), out.display());
    Ok(())
}

fn failed_row(job: &Job, err: &str) -> Row {
    Row {
        id: job.id(),
        series: job.series.into(),
        label: job.label.clone(),
        status: "failed".into(),
        error: err.into(),
        dataset: job.dataset.clone(),
        ranks: job.n,
        interleave: job.i,
        width: job.size,
        height: job.size,
        filter: job.filter.name().into(),
        step: job.step,
        ert: job.ert,
        precision: job.precision.name().into(),
        compositor: job.compositor.name().into(),
        balance: job.balance.name().into(),
        opacity_correction: job.opacity_correction,
        tf: job.tf.clone().unwrap_or_default(),
        view: format!("{},{}", job.view[0], job.view[1]),
        ..Default::default()
    }
}

/// Rank files of (dataset, N, i, filter, split): the split is "voxels",
/// or "cost" with the view, step and ERT it balanced.
type PreparedKey = (String, usize, u32, &'static str, String);
type PreparedSlot = Option<(PreparedKey, TempPrepared)>;

#[allow(clippy::too_many_arguments)] // the runner's caches, passed explicitly
fn run_job(
    a: &SweepJob,
    job: &Job,
    pool: &rayon::ThreadPool,
    images: &Path,
    volumes: &mut BTreeMap<String, Volume>,
    references: &mut BTreeMap<String, Vec<u8>>,
    prepared: &mut PreparedSlot,
) -> Result<Row> {
    if !volumes.contains_key(&job.dataset) {
        let v = kernel::datasets::load(&job.dataset, None)?;
        volumes.insert(job.dataset.clone(), v);
    }
    let vol = &volumes[&job.dataset];
    let tf_name = job
        .tf
        .clone()
        .unwrap_or_else(|| kernel::datasets::default_tf(&job.dataset).to_string());
    let tf = TransferFunction::preset(&tf_name)?;
    let spec = job.spec();
    let params = RenderParams {
        step: job.step,
        shading: true,
        ert: job.ert,
        ..RenderParams::default()
    };
    // -- the reference: one rank, i = 0, a quarter of the step, no ERT.
    let rkey = job.reference_key();
    let ref_name = format!("ref_{}.png", safe(&rkey));
    if !references.contains_key(&rkey) {
        let rp = RenderParams {
            step: job.step.min(BASE_STEP) * REFERENCE_STEP_FACTOR,
            shading: true,
            ert: 1.0,
            ..RenderParams::default()
        };
        let img = raycast::render_whole(vol, &tf, spec, rp, pool)?;
        kernel::image::write_png(&images.join(&ref_name), spec.width, spec.height, &img)?;
        references.insert(rkey.clone(), img);
    }
    // -- rank files, shared by every job with the same key.
    let split_key = match job.balance {
        BalanceMode::Voxels => "voxels".to_string(),
        b => format!(
            "{} {:?} {} {} {}",
            b.name(),
            job.view,
            job.step,
            job.ert,
            tf_name
        ),
    };
    let key = (
        job.dataset.clone(),
        job.n,
        job.i,
        job.filter.name(),
        split_key,
    );
    if prepared.as_ref().map(|p| &p.0) != Some(&key) {
        *prepared = None; // remove the previous directory first
        let layout = Layout::new(job.n, job.i)?;
        let view = prepare::balance::FrameView {
            camera: spec,
            step: job.step,
            ert: job.ert,
            skip: prepare::balance::skip_edge(&KernelOptions::default()),
            cells: KernelOptions::default().cell_mask(),
        };
        let split = prepare::balance::split(vol, layout, job.balance, &tf, &view, None)?;
        let t = prepare::prepare_temp_split(vol, layout, job.filter, 0, &split)?;
        *prepared = Some((key, t));
    }
    let prep = &prepared.as_ref().expect("just prepared").1;
    let frame = FrameSpec {
        camera: spec,
        params,
        tf: tf.clone(),
        kernel: KernelOptions::default(),
        precision: job.precision,
        compositor: job.compositor,
        opacity_correction: job.opacity_correction,
        background: comm::pixel::Background::BLACK,
    };
    let image = format!("{}.png", job.id());
    let repeat = a.repeat.unwrap_or(1);
    let (stats, rgb, spread) = match &a.mpi_launcher {
        None => run_local(prep, &frame, pool, repeat)?,
        Some(l) => run_mpi(l, prep, job, &images.join(&image), repeat)?,
    };
    kernel::image::write_png(&images.join(&image), spec.width, spec.height, &rgb)?;
    let m = kernel::image::compare(spec.width, spec.height, &references[&rkey], &rgb);
    let mut row = row_of(job, &stats, spread, repeat);
    row.image = format!("images/{image}");
    row.reference = format!("images/{ref_name}");
    row.max_abs = Some(m.max_abs);
    row.mean_abs = Some(m.mean_abs);
    row.psnr_db = m.psnr_db.is_finite().then_some(m.psnr_db);
    row.ssim = Some(m.ssim);
    Ok(row)
}

fn safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The file beside results.csv that holds the sweep's command line.
pub const SWEEP_COMMAND: &str = "sweep-command.txt";

/// R frames in process; the stats of the median one and the spread of
/// the emulated frame time.
fn run_local(
    prep: &TempPrepared,
    frame: &FrameSpec,
    pool: &rayon::ThreadPool,
    repeat: usize,
) -> Result<(FrameStats, Vec<u8>, (f64, f64))> {
    let mut runs = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let r = frame::render_local(prep.path(), &prep.manifest, frame, pool)?;
        let st = frame_stats(
            &prep.manifest,
            frame,
            &r,
            pool.current_num_threads(),
            "local",
        );
        runs.push((st, r.rgb));
    }
    runs.sort_by(|x, y| x.0.frame_s_emulated.total_cmp(&y.0.frame_s_emulated));
    let spread = (
        runs[0].0.frame_s_emulated,
        runs[runs.len() - 1].0.frame_s_emulated,
    );
    let mid = runs.swap_remove(runs.len() / 2);
    Ok((mid.0, mid.1, spread))
}

/// R frames through an MPI launcher ("mpirun -np {n} --oversubscribe"),
/// each a fresh `ivr render --prepared` job writing its stats JSON.
fn run_mpi(
    launcher: &str,
    prep: &TempPrepared,
    job: &Job,
    image: &Path,
    repeat: usize,
) -> Result<(FrameStats, Vec<u8>, (f64, f64))> {
    let exe = std::env::current_exe()
        .map_err(|e| DriverError::Usage(format!("cannot find the ivr executable: {e}")))?;
    let stats_path = image.with_extension("json");
    let mut words: Vec<String> = launcher
        .split_whitespace()
        // `{ranks}` is the spelling the help can show (clap reads `{n}` in
        // help text as a line break); `{n}` keeps working.
        .map(|w| {
            w.replace("{n}", &job.n.to_string())
                .replace("{ranks}", &job.n.to_string())
        })
        .collect();
    if words.is_empty() {
        return Err(DriverError::Usage("--mpi-launcher is empty".into()));
    }
    let prog = words.remove(0);
    let (az, el) = (job.view[0], job.view[1]);
    let mut args: Vec<String> = words;
    args.push(exe.display().to_string());
    args.extend(
        [
            "render",
            "--prepared",
            &prep.path().display().to_string(),
            "--size",
            &format!("{},{}", job.size, job.size),
            "--view",
            &format!("{az},{el}"),
            "--step",
            &job.step.to_string(),
            "--ert",
            &job.ert.to_string(),
            "--precision",
            job.precision.name(),
            "--compositor",
            job.compositor.name(),
            "--opacity-correction",
            if job.opacity_correction { "on" } else { "off" },
            "--threads",
            "1",
            "--repeat",
            &repeat.to_string(),
            "--out",
            &image.display().to_string(),
            "--stats",
            &stats_path.display().to_string(),
        ]
        .map(String::from),
    );
    if let Some(tf) = &job.tf {
        args.extend(["--tf".into(), tf.clone()]);
    }
    args.extend(["--zoom".into(), job.zoom.to_string()]);
    if let Projection::Persp { fov_deg } = job.projection {
        args.extend([
            "--projection".into(),
            "persp".into(),
            "--fov".into(),
            fov_deg.to_string(),
        ]);
    }
    let out = std::process::Command::new(&prog)
        .args(&args)
        .output()
        .map_err(|e| DriverError::Usage(format!("cannot run '{prog}': {e}")))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        return Err(DriverError::Usage(format!(
            "'{launcher}' failed ({}): {last}",
            out.status
        )));
    }
    let text = std::fs::read_to_string(&stats_path)
        .map_err(|e| DriverError::Usage(format!("{}: {e}", stats_path.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| DriverError::Usage(format!("{}: {e}", stats_path.display())))?;
    let (w, h, rgb) = kernel::image::read_png(image)?;
    if (w, h) != (job.size, job.size) {
        return Err(DriverError::Usage(format!(
            "{}: wrong size",
            image.display()
        )));
    }
    let st = FrameStats::from_json(&v)?;
    let e = st.frame_s_emulated;
    Ok((st, rgb, (e, e)))
}

fn row_of(job: &Job, s: &FrameStats, spread: (f64, f64), repeat: usize) -> Row {
    Row {
        id: job.id(),
        series: job.series.into(),
        label: job.label.clone(),
        status: "ok".into(),
        error: String::new(),
        dataset: s.dataset.clone(),
        dims: format!("{}x{}x{}", s.dims[0], s.dims[1], s.dims[2]),
        ranks: s.ranks,
        interleave: s.interleave,
        groups: s.groups,
        width: s.width,
        height: s.height,
        filter: s.filter.clone(),
        step: job.step,
        ert: job.ert,
        precision: job.precision.name().into(),
        opacity_correction: job.opacity_correction,
        skip: s.skip,
        tf: job
            .tf
            .clone()
            .unwrap_or_else(|| kernel::datasets::default_tf(&job.dataset).into()),
        view: format!("{},{}", job.view[0], job.view[1]),
        backend: s.backend.clone(),
        isa: s.isa.clone(),
        threads: s.threads,
        repeat,
        render_s_max: s.render_s_max,
        load_imbalance_pct: s.load_imbalance_pct,
        composite_s: s.composite_s_max,
        convert_s: s.convert_s_max,
        gather_s: s.gather_s_max,
        rearrange_s: s.rearrange_s,
        frame_s: s.frame_s,
        frame_s_emulated: s.frame_s_emulated,
        frame_s_emulated_min: spread.0,
        frame_s_emulated_max: spread.1,
        composite_stages: s.composite_stages,
        bytes_sent: s.bytes_sent.iter().sum(),
        resident_voxels_max: s.resident_voxels.iter().copied().max().unwrap_or(0),
        resident_bytes_max: s.resident_bytes.iter().copied().max().unwrap_or(0),
        samples_total: s.samples_total,
        samples_evaluated: s.samples_evaluated,
        msamples_per_s: s.msamples_per_s,
        cores: crate::cores(),
        cpu: crate::cpu_model(),
        compositor: job.compositor.name().into(),
        balance: s.balance.clone(),
        work_imbalance_pct: s.work_imbalance_pct,
        frames_per_s: s.frames_per_s_emulated,
        ..Default::default()
    }
}
