//! `ivr render`: one frame of a volume on one rank, on N in-process
//! ranks, or as one rank of an MPI job. The job is plain data (the
//! command line builds it; the study and tests can too).
use crate::frame::pipeline::Frames as _;
use crate::frame::{self, raycast, FrameSpec};
use crate::prepare;
use crate::scene::{self, VolumeSource};
use crate::stats::{self, SingleStats};
use crate::{DriverError, Result};
use kernel::camera::CameraSpec;
use kernel::interleave::Filter;
use kernel::paths::KernelOptions;
use kernel::reference::RenderParams;
use std::path::{Path, PathBuf};

/// Where a render's samples come from.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// A volume, prepared on the fly when more than one rank renders it.
    Volume(VolumeSource),
    /// A directory written by `ivr prepare`.
    Prepared(PathBuf),
}

/// Everything `ivr render` needs.
#[derive(Clone, Debug)]
pub struct RenderJob {
    pub input: Input,
    /// Transfer-function preset or file (None: the dataset's default).
    pub tf: Option<String>,
    pub camera: CameraSpec,
    pub params: RenderParams,
    pub kernel: KernelOptions,
    pub threads: Option<usize>,
    /// The plan file whose entry for this CPU chose kernel options (#16).
    pub plan: Option<PathBuf>,
    /// The plan (not `--gradient`) chose precomputed gradients: they hold
    /// 8-bit samples only, so 16-bit data take on-the-fly ones instead
    /// ([`kernel_for`]); asked for explicitly with u16 data, an error.
    pub gradient_planned: bool,
    /// In-process ranks (under mpirun: must equal the world size).
    pub ranks: Option<usize>,
    pub interleave: u32,
    pub filter: Filter,
    /// How the Kd planes are placed (None: the default for a volume, the
    /// manifest's for prepared files).
    pub balance: Option<prepare::BalanceMode>,
    /// Move the planes between frames from what the frames cost
    /// (`frame::rebalance`; None: keep the first split).
    pub rebalance: Option<frame::rebalance::RebalanceMode>,
    /// A stored summary of the input that `--balance cost` reads instead
    /// of the volume (`prepare::summary`).
    pub summary: Option<PathBuf>,
    /// Wire precision; None: the backend's default.
    pub precision: Option<frame::Precision>,
    pub compositor: frame::Strategy,
    pub opacity_correction: bool,
    /// What shows behind the volume (`--background`).
    pub background: comm::pixel::Background,
    pub repeat: usize,
    /// Many frames with the data loaded once (#10): an orbit of K, or
    /// the views of a file.
    pub frames: Option<Frames>,
    /// Render frame k + 1 while frame k composites (None: `auto`, on for
    /// many frames when a core is spare, `frame::pipeline::core_to_spare`;
    /// a single frame and its repeats never overlap).
    pub overlap: Option<bool>,
    /// Chrome trace-event JSON of every rank's stages.
    pub trace: Option<PathBuf>,
    pub out: PathBuf,
    pub stats: Option<PathBuf>,
}

/// Most frames one run renders.
pub const MAX_FRAMES: usize = 1_000_000;

/// The frames of a many-frame run.
#[derive(Clone, Debug, PartialEq)]
pub enum Frames {
    /// K views around the volume: azimuth += 360/K, elevation kept.
    Orbit(usize),
    /// One view per line of a `--views` file.
    Views(Vec<View>),
    /// The time steps `first..=last` of a `--volume` pattern
    /// (`run/t%04d.raw`), one frame each, the camera fixed.
    Steps { first: usize, last: usize },
}

impl Frames {
    /// How many frames.
    pub fn len(&self) -> usize {
        match self {
            Frames::Orbit(k) => *k,
            Frames::Views(v) => v.len(),
            Frames::Steps { first, last } => last - first + 1,
        }
    }
    /// The number frame `f`'s file carries in the `--out` pattern: its
    /// index, or for a time series the step's own number.
    pub fn number(&self, f: usize) -> usize {
        match self {
            Frames::Steps { first, .. } => first + f,
            _ => f,
        }
    }
    /// Never empty (checked when built).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One line of a `--views` file: `azimuth,elevation[,zoom[,tf]]`.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    pub az: f64,
    pub el: f64,
    pub zoom: Option<f64>,
    /// A preset or a file, as `--tf`.
    pub tf: Option<String>,
}

/// Reads a `--views` file: one `azimuth,elevation[,zoom[,tf]]` per line
/// (degrees; `#` starts a comment; blank lines skipped). Every number
/// must be finite and a zoom positive; an error names the line.
pub fn read_views(path: &Path) -> Result<Vec<View>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| DriverError::Usage(format!("--views {}: {e}", path.display())))?;
    let mut views = Vec::new();
    for (no, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let bad = |what: &str| {
            DriverError::Usage(format!(
                "--views {} line {}: {what} (want azimuth,elevation[,zoom[,tf]])",
                path.display(),
                no + 1
            ))
        };
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if !(2..=4).contains(&f.len()) {
            return Err(bad(&format!("{} fields", f.len())));
        }
        let num = |s: &str| -> Result<f64> {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(&format!("'{s}' is not a finite number")))
        };
        let zoom = f
            .get(2)
            .filter(|z| !z.is_empty())
            .map(|z| num(z))
            .transpose()?;
        if zoom.is_some_and(|z| z <= 0.0) {
            return Err(bad("the zoom must be positive"));
        }
        views.push(View {
            az: num(f[0])?,
            el: num(f[1])?,
            zoom,
            tf: f.get(3).filter(|t| !t.is_empty()).map(|t| t.to_string()),
        });
        if views.len() > MAX_FRAMES {
            return Err(bad(&format!("more than {MAX_FRAMES} views")));
        }
    }
    if views.is_empty() {
        return Err(DriverError::Usage(format!(
            "--views {}: no views in it",
            path.display()
        )));
    }
    Ok(views)
}

/// The file of frame `f` of an `--out` pattern holding one `%d` or
/// `%0Nd` (N ≤ 9): the frame number, zero-padded to N digits.
pub fn frame_path(pattern: &Path, f: usize) -> Result<PathBuf> {
    numbered("--out", "frames/%04d.png", pattern, f)
}

/// The file `n` of a `flag`'s pattern holding one `%d` or `%0Nd`.
fn numbered(flag: &str, example: &str, pattern: &Path, f: usize) -> Result<PathBuf> {
    let text = pattern.to_string_lossy();
    let bad = || {
        DriverError::Usage(format!(
            "{flag} {text}: a run of many frames needs one frame-number pattern, %d or %04d (e.g. {example})"
        ))
    };
    let at = text.find('%').ok_or_else(bad)?;
    let rest = &text[at + 1..];
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    if !rest[digits.len()..].starts_with('d') || rest[digits.len() + 1..].contains('%') {
        return Err(bad());
    }
    let width = if digits.is_empty() {
        0
    } else if digits.starts_with('0') && digits.len() == 2 {
        digits[1..].parse::<usize>().map_err(|_| bad())?
    } else {
        return Err(bad());
    };
    let name = format!("{}{f:0width$}{}", &text[..at], &rest[digits.len() + 1..]);
    Ok(PathBuf::from(name))
}

/// Runs `ivr render`.
pub fn run(job: &RenderJob) -> Result<()> {
    if !(1..=MAX_FRAMES).contains(&job.repeat) {
        return Err(DriverError::Usage(format!(
            "--repeat {} must be between 1 and {MAX_FRAMES}",
            job.repeat
        )));
    }
    // Before any sample buffer is made (huge pages are asked for as a
    // buffer is allocated).
    job.kernel.apply();
    #[cfg(feature = "mpi")]
    if comm::mpi_backend::launched_by_mpirun() {
        return run_mpi(job);
    }
    if let (Some(p), None) = (&job.summary, job.ranks) {
        return Err(DriverError::Usage(format!(
            "--summary {}: a render on one rank places no planes; give --ranks N or run it under mpirun",
            p.display()
        )));
    }
    match &job.input {
        Input::Volume(src)
            if job.ranks.is_none()
                && job.interleave == 0
                && job.frames.is_none()
                && job.trace.is_none()
                && job.rebalance.is_none() =>
        {
            run_single(job, src)
        }
        _ => run_multi(job, None),
    }
}

/// Under mpirun: initialize MPI and run the frame; any error aborts the
/// whole job with exit code 2 so no rank waits for a dead peer.
#[cfg(feature = "mpi")]
fn run_mpi(job: &RenderJob) -> Result<()> {
    let (_universe, c) = comm::mpi_backend::init()?;
    match run_multi(job, Some(&c)) {
        Ok(()) => Ok(()),
        // Every rank agreed to stop (frame::pipeline): nobody waits for a
        // peer, so MPI finalizes normally and the exit code says why.
        Err(e @ DriverError::Interrupted(_)) => Err(e),
        Err(e) => {
            eprintln!("ivr: error: rank {}: {e}", comm::Communicator::rank(&c));
            c.abort(crate::EXIT_USAGE)
        }
    }
}

/// Multi-rank `ivr render`: in-process with `--ranks`, or under mpirun.
/// Every rank gets its share itself: from `--prepared` rank files, or
/// built straight from the volume (each MPI rank reads only its part of
/// the input; nothing is written, so nodes need share no folder but the
/// input's).
fn run_multi(job: &RenderJob, comm: Option<&dyn comm::Communicator>) -> Result<()> {
    let pool = crate::pool(job.threads)?;
    let backend = comm.map(|c| c.backend()).unwrap_or("local");
    let rank = comm.map(|c| c.rank()).unwrap_or(0);
    // The clock of the timeline: in process one for every rank; under MPI
    // each rank's, taken as it leaves one barrier (frame::trace).
    if let Some(c) = comm {
        c.barrier()?;
    }
    let epoch = std::time::Instant::now();
    // A share is loaded on the job's workers (`--threads`), as it is
    // rendered: interleaving and bricking run in parallel, and rayon's
    // global pool would take every core of a node that several MPI ranks
    // share.
    let timed = |f: &(dyn Fn() -> Result<kernel::rankfile::RankFile> + Sync)| -> Result<Loaded> {
        let t0 = epoch.elapsed().as_secs_f64();
        let file = pool.install(f)?;
        Ok(Loaded {
            file,
            t0,
            seconds: epoch.elapsed().as_secs_f64() - t0,
        })
    };
    // In process every rank holds its own partial image and scratch:
    // checked before any share is loaded.
    let frame_memory = |ranks: usize| -> Result<()> {
        if comm.is_some() {
            return Ok(());
        }
        if ranks > comm::local::MAX_RANKS {
            return Err(DriverError::Usage(format!(
                "{ranks} in-process ranks: at most {} run in one process (each is a thread); run more under mpirun",
                comm::local::MAX_RANKS
            )));
        }
        let px = job.camera.width as u64 * job.camera.height as u64;
        let per_rank = px.saturating_mul(scene::FRAME_BYTES_PER_PIXEL - 4);
        scene::check_memory(
            &format!("{ranks} in-process ranks' frame buffers"),
            per_rank.saturating_mul(ranks as u64).saturating_add(4 * px),
        )
    };
    // The ranks this process holds: all of them in process, its own
    // under MPI.
    // Seconds spent placing the Kd planes (the cost pass of
    // `--balance cost`; nothing for prepared files or voxel splits).
    let mut split_s = 0.0;
    let (m, loaded, source) = match &job.input {
        Input::Prepared(dir) => {
            if let Some(r) = job.rebalance {
                return Err(DriverError::Usage(format!(
                    "--rebalance {}: the rank files of {} hold fixed boxes; re-balancing needs --volume or --dataset (each rank then builds its moved share from the input)",
                    r.name(),
                    dir.display()
                )));
            }
            let m = prepare::read_manifest(dir)?;
            let n = comm.map(|c| c.size()).unwrap_or(m.ranks);
            if n != m.ranks {
                return Err(DriverError::Usage(format!(
                    "{} holds files for {} ranks but {n} ranks are running",
                    dir.display(),
                    m.ranks
                )));
            }
            if let Some(r) = job.ranks {
                if r != m.ranks {
                    return Err(DriverError::Usage(format!(
                        "--ranks {r} does not match the {} ranks of {}",
                        m.ranks,
                        dir.display()
                    )));
                }
            }
            if let Some(b) = job.balance {
                if b != m.balance()? {
                    return Err(DriverError::Usage(format!(
                        "--balance {} does not match the {} split of {}",
                        b.name(),
                        m.balance,
                        dir.display()
                    )));
                }
            }
            frame_memory(m.ranks)?;
            let mine: Vec<usize> = match comm {
                Some(_) => vec![rank],
                None => (0..m.ranks).collect(),
            };
            let files = mine
                .iter()
                .map(|&r| timed(&|| frame::open_rank(dir, &m, r)))
                .collect::<Result<Vec<_>>>()?;
            (m, files, None)
        }
        Input::Volume(src) => {
            let n = match (comm, job.ranks) {
                (Some(c), Some(r)) if r != c.size() => {
                    return Err(DriverError::Usage(format!(
                        "--ranks {r} does not match the MPI world size {}",
                        c.size()
                    )))
                }
                (Some(c), _) => c.size(),
                (None, Some(r)) => r,
                (None, None) => 1,
            };
            let layout = comm::partition::Layout::new(n, job.interleave)?;
            if let Some(r) = job.rebalance {
                let count = job
                    .frames
                    .as_ref()
                    .map_or(1, Frames::len)
                    .saturating_mul(job.repeat);
                if layout.g() < 2 {
                    return Err(DriverError::Usage(format!(
                        "--rebalance {}: {n} rank{} at i = {} make one group, so there is no plane to move",
                        r.name(),
                        if n == 1 { "" } else { "s" },
                        job.interleave
                    )));
                }
                if count <= frame::rebalance::LAG {
                    return Err(DriverError::Usage(format!(
                        "--rebalance {}: {count} frame{} in this run, but a move made from frame k's costs applies from frame k + {}; give --orbit, --views, --frames or --repeat for more",
                        r.name(),
                        if count == 1 { "" } else { "s" },
                        frame::rebalance::LAG
                    )));
                }
            }
            prepare::check_edge(job.kernel.brick)?;
            frame_memory(n)?;
            // A time series: every step's file must exist before the first
            // renders; the split and the transfer function come from the
            // first step.
            let series = match &job.frames {
                Some(Frames::Steps { first, last }) => {
                    let mut dims = None;
                    let mut width = None;
                    for t in *first..=*last {
                        let s = step_source(src, t)?;
                        let Some(p) = s.path() else { continue };
                        if !p.exists() {
                            return Err(DriverError::Usage(format!(
                                "--frames {first}..{last}: time step {t}: {} does not exist",
                                p.display()
                            )));
                        }
                        // Headers (and raw sizes) are cheap to check; a
                        // gzip step is decompressed only when rendered.
                        if !p.to_string_lossy().ends_with(".gz") {
                            let v = scene::open_source(&s)?;
                            // Each step picks its width from its own range
                            // (#12): every step must be stored alike.
                            let w = v.voxel();
                            if *width.get_or_insert(w) != w {
                                return Err(DriverError::Usage(format!(
                                    "--frames {first}..{last}: time step {t} ({}) would be stored as {}, the steps before it as {}: give --voxel (and --range) so every step is stored alike",
                                    p.display(),
                                    w.name(),
                                    width.unwrap_or(w).name()
                                )));
                            }
                            let d = (v.dims(), v.spacing());
                            if *dims.get_or_insert(d) != d {
                                return Err(DriverError::Usage(format!(
                                    "--frames {first}..{last}: time step {t} ({}) is {:?} voxels of {:?}, the steps before it {:?} of {:?}",
                                    p.display(),
                                    d.0,
                                    d.1,
                                    dims.unwrap_or(d).0,
                                    dims.unwrap_or(d).1
                                )));
                            }
                        }
                    }
                    Some(step_source(src, *first)?)
                }
                _ => None,
            };
            let given = src;
            let src = scene::open_source(series.as_ref().unwrap_or(src))?;
            // Each step of a series maps its own min and max onto 0..255
            // unless --range fixes one mapping: points in data units would
            // then mean another value in every step.
            if let (Some(_), Some(_), None, Some(tf)) =
                (&series, src.data_units(), given.range(), job.tf.as_deref())
            {
                if kernel::transfer::TransferFunction::in_data_units(tf) {
                    return Err(DriverError::Usage(format!(
                        "--tf {tf} is in data units, and the time steps of --frames each map their own value range onto 0..255: give --range lo,hi"
                    )));
                }
            }
            let tf = scene::load_tf(job.tf.as_deref(), src.name(), src.data_units())?;
            let t = std::time::Instant::now();
            let summary =
                prepare::summary::Summary::load_given(job.summary.as_deref(), src.as_ref())?;
            let split = prepare::balance::split_with(
                src.as_ref(),
                layout,
                job.balance.unwrap_or_default(),
                &tf,
                &prepare::balance::FrameView {
                    camera: job.camera,
                    step: job.params.step,
                    ert: job.params.ert,
                    skip: prepare::balance::skip_edge(&job.kernel),
                    cells: job.kernel.cell_mask(),
                },
                comm,
                summary.as_ref(),
            )?;
            split_s = t.elapsed().as_secs_f64();
            let m = prepare::plan_for(src.as_ref(), layout, job.filter, &split)?;
            // A series loads each step's shares as it renders it, and so
            // does a re-balancing run (its shares move).
            let mine: Vec<usize> = match (comm, &series) {
                (_, Some(_)) => vec![],
                _ if job.rebalance.is_some() => vec![],
                (Some(_), None) => vec![rank],
                (None, None) => (0..n).collect(),
            };
            let files = mine
                .iter()
                .map(|&r| timed(&|| frame::share(src.as_ref(), &m, r, job.kernel.brick)))
                .collect::<Result<Vec<_>>>()?;
            // Kept for the moved shares of a re-balancing run.
            let keep = (job.rebalance.is_some() && series.is_none()).then_some(src);
            (m, files, keep)
        }
    };
    let tf = scene::load_tf(job.tf.as_deref(), &m.volume, m.units())?;
    let base = FrameSpec {
        camera: job.camera,
        params: job.params,
        tf,
        kernel: kernel_for(job, m.voxel()),
        precision: job
            .precision
            .unwrap_or_else(|| frame::Precision::default_for(backend)),
        compositor: job.compositor,
        opacity_correction: job.opacity_correction,
        background: job.background,
    };
    let frames = job.frames.as_ref().map_or(1, Frames::len);
    // Every view's transfer function and camera, checked before the
    // first frame renders (a bad line must not stop a run half way).
    let mut tfs: std::collections::HashMap<String, kernel::transfer::TransferFunction> =
        Default::default();
    let world = glam::DVec3::from_array([0, 1, 2].map(|a| m.cells()[a] as f64 * m.spacing[a]));
    let specs: Vec<(CameraSpec, Option<String>)> = (0..frames)
        .map(|f| {
            let mut c = job.camera;
            let mut tf = None;
            match &job.frames {
                Some(Frames::Orbit(k)) => c.az_deg += 360.0 * f as f64 / *k as f64,
                Some(Frames::Views(v)) => {
                    let v = &v[f];
                    (c.az_deg, c.el_deg) = (v.az, v.el);
                    c.zoom = v.zoom.unwrap_or(c.zoom);
                    if let Some(t) = &v.tf {
                        if !tfs.contains_key(t) {
                            tfs.insert(t.clone(), scene::load_tf(Some(t), &m.volume, m.units())?);
                        }
                        tf = Some(t.clone());
                    }
                }
                Some(Frames::Steps { .. }) | None => {}
            }
            kernel::camera::Camera::new(c, glam::DVec3::ZERO, world)?;
            Ok((c, tf))
        })
        .collect::<Result<_>>()?;
    let run = RunFrames {
        m: &m,
        base,
        specs,
        tfs,
        repeat: job.repeat,
        first_rank: if comm.is_some() { rank } else { 0 },
        ready: loaded,
        series: match (&job.frames, &job.input) {
            (Some(Frames::Steps { first, .. }), Input::Volume(src)) => Some((src.clone(), *first)),
            _ => None,
        },
        brick: job.kernel.brick,
        tf: job.tf.clone(),
        source,
        one_rank: comm.is_some() || m.layout()?.n == 1,
    };
    let bar = (job.frames.is_some() && rank == 0).then(|| {
        let b = indicatif::ProgressBar::new(frames as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} frames, {per_sec}, {eta} left",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b
    });
    let threads = pool.current_num_threads();
    // Ctrl-C (and the SIGTERM mpirun sends every rank when it gets one)
    // stops the run between two frames: the ranks agree on it before
    // every frame (frame::pipeline), every frame written so far is whole
    // (PNGs are written atomically) and keeps its stats line.
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    if job.frames.is_some() {
        // A second handler in one process (the library called twice) is
        // refused by ctrlc; the first one already sets STOP.
        // The first request stops between frames; a second one (a run
        // stuck after its frames, say) ends the process at once.
        let _ = ctrlc::set_handler(|| {
            if STOP.swap(true, std::sync::atomic::Ordering::SeqCst) {
                eprintln!("ivr: interrupted twice: exiting now");
                std::process::exit(crate::EXIT_INTERRUPTED);
            }
        });
    }
    let opt = frame::pipeline::RunOptions {
        overlap: job.frames.is_some()
            && job
                .overlap
                .unwrap_or_else(|| frame::pipeline::core_to_spare(threads, comm.is_some())),
        trace: job.trace.is_some(),
        epoch,
        stop: &STOP,
        render_token: None,
        rebalance: job.rebalance,
    };
    let started = std::time::Instant::now();
    let (mut lines, mut frame_sum, mut done) = (String::new(), 0.0, 0);
    let (mut moves, mut reload_sum) = (0, 0.0);
    let (mut ends, mut render_max, mut comp_max) = (Vec::new(), Vec::new(), Vec::new());
    let mut runs: Vec<frame::FrameResult> = Vec::with_capacity(job.repeat);
    let mut sink = |g: usize, r: frame::FrameResult| -> Result<()> {
        let fmax =
            |v: &dyn Fn(&frame::RankFigures) -> f64| r.figures.iter().map(v).fold(0.0, f64::max);
        ends.push(r.end_s);
        // In process the ranks' renders take turns on the whole machine
        // (the render token), so a frame's render half costs their sum;
        // under MPI each rank renders on its own node: the slowest counts.
        render_max.push(match comm {
            None => r.figures.iter().map(|x| x.render_s).sum(),
            Some(_) => fmax(&|x| x.render_s),
        });
        // The compositing half as frame::pipeline::steady_period counts
        // it: rank 0's rearrange is on that thread too.
        comp_max.push(fmax(&|x| x.composite_s + x.convert_s + x.gather_s) + r.rearrange_s);
        // Every run's moves and reloads (repeats included).
        moves = moves.max(r.moves);
        reload_sum += fmax(&|x| x.reload_s);
        runs.push(r);
        if runs.len() < job.repeat {
            return Ok(());
        }
        let f = g / job.repeat;
        runs.sort_by(|x, y| x.frame_s.total_cmp(&y.frame_s));
        let r = &runs[runs.len() / 2];
        let frame = run.spec(g);
        let spec = frame.camera;
        let out = match &job.frames {
            Some(fr) => frame_path(&job.out, fr.number(f))?,
            None => job.out.clone(),
        };
        let mut st = stats::frame_stats(&r.manifest, &frame, r, threads, backend);
        st.split_s = split_s;
        st.summary = job
            .summary
            .as_ref()
            .map_or(String::new(), |p| p.display().to_string());
        st.rebalance = job.rebalance.map_or("off", |r| r.name()).into();
        st.rebalances = r.moves;
        st.scene.tf = run.tf_name(g);
        st.scene.input = input_flags(&job.input);
        st.scene.opacity_correction = job.opacity_correction;
        st.plan = plan_name(job);
        st.frame = f;
        st.overlap = opt.overlap;
        if let Some(Frames::Steps { .. }) = &job.frames {
            st.time_step = job.frames.as_ref().map(|fr| fr.number(f));
        }
        let text = stats::ImageParams::of_frame(&st).png_text();
        kernel::image::write_png_text(&out, spec.width, spec.height, &r.rgb, &text)?;
        frame_sum += st.frame_s;
        done = f + 1;
        match &bar {
            Some(b) => b.inc(1),
            None => eprintln!(
                "ivr: {} N={} i={} {}x{} [{}]: load max {:.3} s; frame {:.3} s (emulated {:.3} s), render max {:.3} s, imbalance {:.1}% ({} split), composite {:.4} s, gather {:.4} s -> {}",
                m.volume,
                m.ranks,
                m.interleave,
                spec.width,
                spec.height,
                backend,
                st.load_s.iter().cloned().fold(0.0, f64::max),
                st.frame_s,
                st.frame_s_emulated,
                st.render_s_max,
                st.load_imbalance_pct,
                if r.moves > 0 {
                    format!("{}, {} moves", m.balance, r.moves)
                } else {
                    m.balance.clone()
                },
                st.composite_s_max,
                st.gather_s_max,
                out.display()
            ),
        }
        runs.clear();
        if let Some(p) = &job.stats {
            match job.frames {
                // One JSON line per frame, written once all are done
                // (atomically, like every output).
                Some(_) => {
                    lines += &serde_json::to_string(&st)
                        .map_err(|e| DriverError::Usage(format!("{}: {e}", p.display())))?;
                    lines.push('\n');
                }
                None => crate::output::write_json(p, &st)?,
            }
        }
        Ok(())
    };
    let ran = match comm {
        None => frame::pipeline::run_local(&m, &run, &pool, opt, &mut sink).map(Some),
        Some(c) => frame::pipeline::run_frames(
            c,
            &m,
            &run,
            &pool,
            opt,
            (rank == 0).then_some(&mut sink as frame::pipeline::Sink<'_>),
        ),
    };
    let ran = match ran {
        Ok(r) => r,
        Err(e) => {
            // A run that fails part way keeps what it finished: the
            // frames already written are whole and keep their stats lines.
            if let (Some(p), Some(_)) = (&job.stats, &job.frames) {
                if !lines.is_empty() {
                    kernel::image::write_atomic(p, lines.as_bytes())?;
                }
            }
            if let Some(b) = &bar {
                b.abandon();
            }
            return Err(e);
        }
    };
    // Only rank 0 writes; the others are done.
    let Some(ran) = ran else { return Ok(()) };
    let through = frame::trace::Throughput::new(&ends, &render_max, &comp_max);
    if let Some(mode) = job.rebalance {
        eprintln!(
            "ivr: re-balancing by {}: {moves} plane moves reached the frames; reloading the moved shares took {reload_sum:.3} s (the slowest rank's, summed over the frames; not in the frame times)",
            mode.name()
        );
    }
    if let Some(b) = bar {
        b.finish_and_clear();
        let wall = started.elapsed().as_secs_f64();
        eprintln!(
            "ivr: {} N={} i={} [{}]: {done} frames in {wall:.3} s ({:.2} frames/s; their own frame times add up to {frame_sum:.3} s, {:.3} s of loading before them) -> {}",
            m.volume,
            m.ranks,
            m.interleave,
            backend,
            done as f64 / wall.max(1e-9),
            run.ready.iter().map(|l| l.seconds).fold(0.0, f64::max),
            job.out.display()
        );
        if let Some(t) = through {
            eprintln!(
                "ivr: steady state {:.4} s per frame ({:.2} frames/s), overlap {}: render {} {:.4} s, composite + convert + gather max + rearrange {:.4} s (their sum {:.4} s); {:.0}% of the shorter half hidden",
                t.period_s,
                t.frames_per_s,
                if opt.overlap { "on" } else { "off" },
                if comm.is_none() { "(ranks in turn, summed)" } else { "max" },
                t.render_s,
                t.composite_gather_s,
                t.render_s + t.composite_gather_s,
                100.0 * t.overlap
            );
        }
        if let Some(p) = &job.stats {
            kernel::image::write_atomic(p, lines.as_bytes())?;
        }
    }
    if let (Some(p), Some(spans)) = (&job.trace, &ran.spans) {
        let title = format!(
            "ivr render {} N={} i={} [{backend}]",
            m.volume, m.ranks, m.interleave
        );
        crate::output::write_json(p, &frame::trace::chrome_json(spans, &title))?;
    }
    if done < frames {
        return Err(DriverError::Interrupted(format!(
            "stopped after {done} of {frames} frames; those {done} are written whole"
        )));
    }
    Ok(())
}

/// A share loaded before the run, with when and how long.
struct Loaded {
    file: kernel::rankfile::RankFile,
    t0: f64,
    seconds: f64,
}

/// The frames of a render job as every rank sees them: views, repeats
/// and time steps.
struct RunFrames<'a> {
    m: &'a prepare::Manifest,
    base: FrameSpec,
    specs: Vec<(CameraSpec, Option<String>)>,
    tfs: std::collections::HashMap<String, kernel::transfer::TransferFunction>,
    repeat: usize,
    /// The rank of `ready[0]` (in process every rank's share is here).
    first_rank: usize,
    /// Shares loaded before the run (none for a time series: each step
    /// loads its own).
    ready: Vec<Loaded>,
    /// A time series: the volume pattern and the first step number.
    series: Option<(VolumeSource, usize)>,
    brick: usize,
    /// `--tf` (None: the volume's default).
    tf: Option<String>,
    /// The input, kept when re-balancing moves the shares.
    source: Option<Box<dyn kernel::source::VoxelSource>>,
    /// This process holds one rank (MPI, or one in-process rank): its
    /// shares keep large kernel builds between frames (`kernel::paths::Tables`).
    one_rank: bool,
}

impl RunFrames<'_> {
    /// What a new share keeps of the kernel's builds between frames.
    fn tables(&self) -> kernel::paths::Tables {
        if self.one_rank {
            kernel::paths::Tables::keeping_large()
        } else {
            kernel::paths::Tables::default()
        }
    }
    /// The transfer function of run index `g` as `--tf` or a views line
    /// named it (the volume's default when neither did).
    fn tf_name(&self, g: usize) -> String {
        let given = self.specs[g / self.repeat].1.as_ref().or(self.tf.as_ref());
        scene::tf_name(given.map(String::as_str), &self.m.volume).into()
    }
}

impl frame::pipeline::Frames for RunFrames<'_> {
    fn count(&self) -> usize {
        self.specs.len() * self.repeat
    }
    fn spec(&self, g: usize) -> FrameSpec {
        let (camera, tf) = &self.specs[g / self.repeat];
        let mut f = self.base.clone();
        f.camera = *camera;
        if let Some(t) = tf {
            f.tf = self.tfs[t].clone();
        }
        f
    }
    fn shown(&self, g: usize) -> usize {
        g / self.repeat
    }
    fn step(&self, g: usize) -> usize {
        if self.series.is_some() {
            g / self.repeat
        } else {
            0
        }
    }
    fn share(
        &self,
        rank: usize,
        step: usize,
        m: &prepare::Manifest,
        epoch: std::time::Instant,
    ) -> Result<frame::pipeline::LoadedShare<'_>> {
        use frame::pipeline::{LoadedShare, Share};
        let Some((src, first)) = &self.series else {
            if let Some(src) = &self.source {
                // Re-balancing (the planes move between frames): this rank
                // reads the box of `m` from the input (3.2), its first one
                // included, so it never holds more than one share.
                let t0 = epoch.elapsed().as_secs_f64();
                let file = frame::share(src.as_ref(), m, rank, self.brick)?;
                return Ok(LoadedShare {
                    share: Share::Loaded(Box::new(file)),
                    seconds: epoch.elapsed().as_secs_f64() - t0,
                    t0,
                    tables: self.tables(),
                });
            }
            let l = &self.ready[rank - self.first_rank];
            return Ok(LoadedShare {
                share: Share::Ready(&l.file),
                seconds: l.seconds,
                t0: l.t0,
                tables: self.tables(),
            });
        };
        // 3.2 per time step: this rank reads only its share of the step's
        // file, with the split of the first step.
        let t0 = epoch.elapsed().as_secs_f64();
        let s = step_source(src, first + step)?;
        let vs = scene::open_source(&s)?;
        if vs.spacing() != m.spacing {
            return Err(DriverError::Usage(format!(
                "--frames: time step {} ({}) has voxels of {:?}, the first step {:?}",
                first + step,
                vs.name(),
                vs.spacing(),
                m.spacing
            )));
        }
        if vs.dims() != self.m.dims {
            return Err(DriverError::Usage(format!(
                "--frames: time step {} ({}) is {:?} voxels, the first step is {:?}",
                first + step,
                vs.name(),
                vs.dims(),
                self.m.dims
            )));
        }
        let file = frame::share(vs.as_ref(), m, rank, self.brick)?;
        Ok(LoadedShare {
            share: Share::Loaded(Box::new(file)),
            seconds: epoch.elapsed().as_secs_f64() - t0,
            t0,
            tables: self.tables(),
        })
    }
}

/// The flags that name a job's input again (the stats' `input`).
fn input_flags(input: &Input) -> String {
    match input {
        Input::Volume(v) => v.flags(),
        Input::Prepared(d) => format!("--prepared {}", d.display()),
    }
}

/// The plan file a job follows, as the stats name it.
fn plan_name(job: &RenderJob) -> String {
    job.plan
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default()
}

/// The source of time step `n` of a `--volume` pattern.
pub fn step_source(src: &VolumeSource, n: usize) -> Result<VolumeSource> {
    let path = |p: &PathBuf| numbered("--volume", "run/t%04d.raw", p, n);
    Ok(match src {
        VolumeSource::Raw {
            path: p,
            dims,
            spacing,
        } => VolumeSource::Raw {
            path: path(p)?,
            dims: *dims,
            spacing: *spacing,
        },
        VolumeSource::Nhdr {
            path: p,
            range,
            voxel,
        } => VolumeSource::Nhdr {
            path: path(p)?,
            range: *range,
            voxel: *voxel,
        },
        VolumeSource::Nifti {
            path: p,
            range,
            voxel,
        } => VolumeSource::Nifti {
            path: path(p)?,
            range: *range,
            voxel: *voxel,
        },
        VolumeSource::Dataset { .. } => {
            return Err(DriverError::Usage(
                "--frames renders the time steps of --volume 'run/t%04d.raw', not a --dataset"
                    .into(),
            ))
        }
    })
}

/// `ivr render` of a whole volume on one rank, without any partitioning.
fn run_single(job: &RenderJob, src: &VolumeSource) -> Result<()> {
    let spec = job.camera;
    let t_load = std::time::Instant::now();
    let (vol, units) = scene::load_volume_in_units(src)?;
    let load_s = t_load.elapsed().as_secs_f64();
    let tf = scene::load_tf(job.tf.as_deref(), &vol.name, units)?;
    let pool = crate::pool(job.threads)?;
    let kopt = kernel_for(job, vol.voxel);
    let f = raycast::render_volume(
        &vol,
        &tf,
        spec,
        job.params,
        &kopt,
        job.opacity_correction,
        job.repeat,
        &pool,
    )?;
    let mut times = f.seconds.clone();
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    let mut cpu = f.cpu_seconds.clone();
    cpu.sort_by(f64::total_cmp);
    let cpu_med = cpu[cpu.len() / 2];
    let rgb = job.background.convert(&f.img);
    let threads = pool.current_num_threads();
    let counts = f.counts;
    let st = SingleStats {
        dataset: vol.name.clone(),
        dims: vol.dims,
        width: spec.width,
        height: spec.height,
        view: [spec.az_deg, spec.el_deg],
        projection: stats::projection_name(&spec.projection).into(),
        step: job.params.step,
        shading: job.params.shading,
        normals: job.params.normals.name(),
        ert: job.params.ert,
        threads,
        path: kopt.path.name(),
        isa: kernel::isa::name(),
        gathers: stats::gathers(&kopt),
        skip: kopt.skip,
        cells: kopt.cell_mask(),
        brick: kopt.brick,
        gradient: stats::gradient_name(&kopt),
        packet: kopt.packet.lanes(),
        huge_pages: kopt.huge_pages,
        resident_bytes: vec![f.resident_bytes as u64],
        ranks: 1,
        samples_total: counts.samples,
        samples_evaluated: counts.evaluated,
        render_s: vec![med],
        render_s_max: med,
        render_cpu_s: vec![cpu_med],
        render_cpu_s_max: cpu_med,
        setup_s: vec![f.setup_seconds],
        repeat_render_s_min: times[0],
        repeat_render_s_max: times[times.len() - 1],
        repeat: job.repeat,
        msamples_per_s: counts.samples as f64 / med / 1e6,
        msamples_per_s_per_thread: counts.samples as f64 / med / 1e6 / threads as f64,
        backend: "local",
        peak_rss_bytes: vec![crate::peak_rss_bytes().unwrap_or(0)],
        plan: plan_name(job),
        load_s: vec![load_s],
        scene: stats::Reproduce {
            input: input_flags(&job.input),
            opacity_correction: job.opacity_correction,
            voxel: vol.voxel.name().into(),
            ..stats::Reproduce::of(
                scene::tf_name(job.tf.as_deref(), &vol.name).into(),
                &spec,
                vol.spacing,
                job.background,
            )
        },
    };
    let text = stats::ImageParams::of_single(&st).png_text();
    kernel::image::write_png_text(&job.out, spec.width, spec.height, &rgb, &text)?;
    eprintln!(
        "ivr: {} loaded in {:.3} s; {}x{} rendered in {:.3} s ({:.1} Msamples/s, {} threads, {}) -> {}",
        vol.name,
        load_s,
        spec.width,
        spec.height,
        med,
        st.msamples_per_s,
        threads,
        stats::gathers(&kopt),
        job.out.display()
    );
    if let Some(p) = &job.stats {
        crate::output::write_json(p, &st)?;
    }
    Ok(())
}

/// The kernel options a job renders samples of `voxel` with: a plan's
/// precomputed gradients give way to on-the-fly ones for 16-bit samples
/// (`kernel::bricks::Gradients` packs 8-bit values).
fn kernel_for(job: &RenderJob, voxel: kernel::volume::Voxel) -> KernelOptions {
    let mut k = job.kernel;
    if job.gradient_planned && voxel != kernel::volume::Voxel::U8 {
        k.precomputed_gradients = false;
    }
    k
}
