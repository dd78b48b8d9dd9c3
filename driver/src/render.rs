//! `ivr render`: one frame of a volume on one rank, on N in-process
//! ranks, or as one rank of an MPI job. The job is plain data (the
//! command line builds it; the study and tests can too).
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
    /// In-process ranks (under mpirun: must equal the world size).
    pub ranks: Option<usize>,
    pub interleave: u32,
    pub filter: Filter,
    /// How the Kd planes are placed (None: the default for a volume, the
    /// manifest's for prepared files).
    pub balance: Option<prepare::BalanceMode>,
    /// Wire precision; None: the backend's default.
    pub precision: Option<frame::Precision>,
    pub compositor: frame::Strategy,
    pub opacity_correction: bool,
    pub repeat: usize,
    /// Many frames with the data loaded once (#10): an orbit of K, or
    /// the views of a file.
    pub frames: Option<Frames>,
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
}

impl Frames {
    /// How many frames.
    pub fn len(&self) -> usize {
        match self {
            Frames::Orbit(k) => *k,
            Frames::Views(v) => v.len(),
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
    let text = pattern.to_string_lossy();
    let bad = || {
        DriverError::Usage(format!(
            "--out {text}: a run of many frames needs one frame-number pattern, %d or %04d (e.g. frames/%04d.png)"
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
    if job.repeat == 0 {
        return Err(DriverError::Usage("--repeat must be at least 1".into()));
    }
    #[cfg(feature = "mpi")]
    if comm::mpi_backend::launched_by_mpirun() {
        return run_mpi(job);
    }
    match &job.input {
        Input::Volume(src)
            if job.ranks.is_none() && job.interleave == 0 && job.frames.is_none() =>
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
        let per_rank = px.saturating_mul(scene::FRAME_BYTES_PER_PIXEL - 3);
        scene::check_memory(
            &format!("{ranks} in-process ranks' frame buffers"),
            per_rank.saturating_mul(ranks as u64).saturating_add(3 * px),
        )
    };
    // The ranks this process holds: all of them in process, its own
    // under MPI.
    // Seconds spent placing the Kd planes (the cost pass of
    // `--balance cost`; nothing for prepared files or voxel splits).
    let mut split_s = 0.0;
    let (m, loaded) = match &job.input {
        Input::Prepared(dir) => {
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
                .map(|&r| timed(|| frame::open_rank(dir, &m, r)))
                .collect::<Result<Vec<_>>>()?;
            (m, files)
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
            prepare::check_edge(job.kernel.brick)?;
            frame_memory(n)?;
            let src = scene::open_source(src)?;
            let tf = scene::load_tf(job.tf.as_deref(), src.name())?;
            let t = std::time::Instant::now();
            let split = prepare::balance::split(
                src.as_ref(),
                layout,
                job.balance.unwrap_or_default(),
                &tf,
                &prepare::balance::FrameView {
                    camera: job.camera,
                    step: job.params.step,
                    ert: job.params.ert,
                    skip: prepare::balance::skip_edge(&job.kernel),
                },
                comm,
            )?;
            split_s = t.elapsed().as_secs_f64();
            let m = prepare::plan(
                src.name(),
                src.dims(),
                src.spacing(),
                layout,
                job.filter,
                &split,
            )?;
            let mine: Vec<usize> = match comm {
                Some(_) => vec![rank],
                None => (0..n).collect(),
            };
            let files = mine
                .iter()
                .map(|&r| timed(|| frame::share(src.as_ref(), &m, r, job.kernel.brick)))
                .collect::<Result<Vec<_>>>()?;
            (m, files)
        }
    };
    let (files, load_s): (Vec<_>, Vec<f64>) = loaded.into_iter().unzip();
    let tf = scene::load_tf(job.tf.as_deref(), &m.volume)?;
    let frame = FrameSpec {
        camera: job.camera,
        params: job.params,
        tf,
        kernel: job.kernel,
        precision: job
            .precision
            .unwrap_or_else(|| frame::Precision::default_for(backend)),
        compositor: job.compositor,
        opacity_correction: job.opacity_correction,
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
                            tfs.insert(t.clone(), scene::load_tf(Some(t), &m.volume)?);
                        }
                        tf = Some(t.clone());
                    }
                }
                None => {}
            }
            kernel::camera::Camera::new(c, glam::DVec3::ZERO, world)?;
            Ok((c, tf))
        })
        .collect::<Result<_>>()?;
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
    // In process, Ctrl-C stops the run between two frames: every frame
    // written so far is whole (PNGs are written atomically) and keeps its
    // stats line. Under mpirun the launcher handles the signal (it ends
    // the job).
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    if job.frames.is_some() && comm.is_none() {
        // A second handler in one process (the library called twice) is
        // refused by ctrlc; the first one already sets STOP.
        let _ = ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::SeqCst));
    }
    let started = std::time::Instant::now();
    let (mut lines, mut frame_sum, mut done) = (String::new(), 0.0, 0);
    for (f, (camera, tf)) in specs.iter().enumerate() {
        if comm.is_none() && STOP.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
        let mut frame = frame.clone();
        // 3.5–3.7 per view; the shares stay loaded (3.2).
        frame.camera = *camera;
        if let Some(t) = tf {
            frame.tf = tfs[t].clone();
        }
        let mut runs = Vec::with_capacity(job.repeat);
        for _ in 0..job.repeat.max(1) {
            let res = match comm {
                None => Some(frame::render_local_files(
                    &m, &files, &load_s, &frame, &pool,
                )?),
                Some(c) => frame::run_rank(c, &m, &files[0], load_s[0], &frame, None, &pool)?,
            };
            if let Some(r) = res {
                runs.push(r);
            }
        }
        if rank != 0 {
            continue;
        }
        runs.sort_by(|x, y| x.frame_s.total_cmp(&y.frame_s));
        let r = &runs[runs.len() / 2];
        let spec = frame.camera;
        let out = match job.frames {
            Some(_) => frame_path(&job.out, f)?,
            None => job.out.clone(),
        };
        kernel::image::write_png(&out, spec.width, spec.height, &r.rgb)?;
        let mut st = stats::frame_stats(&m, &frame, r, pool.current_num_threads(), backend);
        st.split_s = split_s;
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
                m.balance,
                st.composite_s_max,
                st.gather_s_max,
                out.display()
            ),
        }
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
            load_s.iter().cloned().fold(0.0, f64::max),
            job.out.display()
        );
        if let Some(p) = &job.stats {
            kernel::image::write_atomic(p, lines.as_bytes())?;
        }
    }
    if rank == 0 && done < frames {
        return Err(DriverError::Interrupted(format!(
            "stopped after {done} of {frames} frames; those {done} are written whole"
        )));
    }
    Ok(())
}

/// Runs `f` and returns its value with the seconds it took.
fn timed<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let t = std::time::Instant::now();
    let v = f()?;
    Ok((v, t.elapsed().as_secs_f64()))
}

/// `ivr render` of a whole volume on one rank, without any partitioning.
fn run_single(job: &RenderJob, src: &VolumeSource) -> Result<()> {
    let spec = job.camera;
    let vol = scene::load_volume(src)?;
    let tf = scene::load_tf(job.tf.as_deref(), &vol.name)?;
    let pool = crate::pool(job.threads)?;
    let kopt = job.kernel;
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
    let rgb = comm::pixel::rgba_to_rgb8(&f.img);
    kernel::image::write_png(&job.out, spec.width, spec.height, &rgb)?;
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
        ert: job.params.ert,
        threads,
        path: kopt.path.name(),
        isa: kernel::isa::name(),
        gathers: stats::gathers(&kopt),
        skip: kopt.skip,
        brick: kopt.brick,
        gradient: if kopt.precomputed_gradients {
            "precomputed"
        } else {
            "on-the-fly"
        },
        resident_bytes: f.resident_bytes,
        ranks: 1,
        samples_total: counts.samples,
        samples_evaluated: counts.evaluated,
        render_s: med,
        render_s_min: times[0],
        render_s_max: times[times.len() - 1],
        repeat: job.repeat,
        msamples_per_s: counts.samples as f64 / med / 1e6,
        msamples_per_s_per_thread: counts.samples as f64 / med / 1e6 / threads as f64,
        backend: "local",
        peak_rss_bytes: crate::peak_rss_bytes().unwrap_or(0),
    };
    eprintln!(
        "ivr: {} {}x{} in {:.3} s ({:.1} Msamples/s, {} threads, {}) -> {}",
        vol.name,
        spec.width,
        spec.height,
        med,
        st.msamples_per_s,
        threads,
        kernel::isa::name(),
        job.out.display()
    );
    if let Some(p) = &job.stats {
        crate::output::write_json(p, &st)?;
    }
    Ok(())
}
