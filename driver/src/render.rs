//! `ivr render` on one rank.
use crate::cli::{OnOff, RenderArgs};
use crate::{pipeline, scene};
use crate::{DriverError, Result};
use kernel::camera::Camera;
use kernel::domain::Domain;
use kernel::paths::Samples;
use kernel::reference::{PixelSet, Scene};
use kernel::Rgba;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// Stats of a single-rank frame.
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
    pub ert: f64,
    pub threads: usize,
    pub path: &'static str,
    pub isa: &'static str,
    /// Gathers of the SIMD path ("avx2" or "portable"), "none" otherwise.
    pub gathers: &'static str,
    pub skip: bool,
    pub brick: usize,
    /// "on-the-fly" or "precomputed".
    pub gradient: &'static str,
    /// Bytes held for the samples in the layout the path read.
    pub resident_bytes: usize,
    pub ranks: usize,
    pub samples_total: u64,
    /// Samples interpolated (the rest were in skipped bricks).
    pub samples_evaluated: u64,
    pub render_s: f64,
    pub render_s_min: f64,
    pub render_s_max: f64,
    pub repeat: usize,
    pub msamples_per_s: f64,
    pub msamples_per_s_per_thread: f64,
    pub backend: &'static str,
}

/// The gathers a frame uses.
pub fn gathers(k: &kernel::paths::KernelOptions) -> &'static str {
    match (k.path, k.isa) {
        (kernel::paths::KernelPath::Simd, kernel::simd::Isa::Best) => kernel::simd::best(),
        (kernel::paths::KernelPath::Simd, kernel::simd::Isa::Portable) => "portable",
        _ => "none",
    }
}

/// Builds a rayon pool with the requested thread count.
pub fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let n = threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if n == 0 || n > 1024 {
        return Err(DriverError::Usage(format!(
            "--threads {n} must be between 1 and 1024"
        )));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| DriverError::Usage(format!("cannot start {n} threads: {e}")))
}

/// `ivr prepare`.
pub fn prepare(a: &crate::cli::PrepareArgs) -> Result<()> {
    let layout = comm::partition::Layout::new(a.ranks, a.interleave)?;
    let filter = kernel::interleave::Filter::parse(&a.filter)?;
    let vol = scene::load_volume(&a.vol)?;
    let m = pipeline::prepare(&vol, layout, filter, a.brick, &a.out)?;
    let mut csv = String::from("rank,group,local,voxels,box_lo,box_hi,stride\n");
    for e in &m.entries {
        csv += &format!(
            "{},{},{},{},{:?},{:?},{:?}\n",
            e.rank, e.group, e.local, e.voxels, e.box_lo, e.box_hi, e.stride
        );
    }
    crate::emit(&csv)?;
    eprintln!(
        "ivr: prepared {} for N={} i={} ({} groups of {}), filter {}, whole volume {} voxels -> {}",
        vol.name,
        layout.n,
        layout.i,
        layout.g(),
        layout.m(),
        filter.name(),
        vol.len(),
        a.out.display()
    );
    Ok(())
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
    pub width: u32,
    pub height: u32,
    pub view: [f64; 2],
    pub projection: String,
    pub step: f64,
    pub shading: bool,
    pub ert: f64,
    pub threads: usize,
    pub isa: String,
    pub path: String,
    pub gathers: String,
    pub skip: bool,
    pub backend: String,
    pub compositor: String,
    pub precision: String,
    pub render_s: Vec<f64>,
    pub render_s_max: f64,
    /// (max − mean)/max of the per-rank render times, in percent (the
    /// measure of the paper's Figure 5).
    pub load_imbalance_pct: f64,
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
    /// Bytes each rank holds for its samples (bricks with apron, or the
    /// linear lattice).
    pub resident_bytes: Vec<u64>,
    pub samples_total: u64,
    pub samples_evaluated: u64,
    /// Samples per second of one rank's render, averaged over ranks: the
    /// kernel's speed as one node would see it.
    pub msamples_per_s: f64,
    pub msamples_per_s_per_thread: f64,
}

/// Multi-rank `ivr render`: in-process with `--ranks`, or under mpirun.
fn run_multi(a: &RenderArgs, comm: Option<&dyn comm::Communicator>) -> Result<()> {
    let spec = scene::camera_spec(a)?;
    let params = scene::params(a)?;
    let pool = pool(a.threads)?;
    let backend = comm.map(|c| c.backend()).unwrap_or("local");
    let rank = comm.map(|c| c.rank()).unwrap_or(0);
    // Where the rank files are: --prepared, or prepared now (rank 0 only).
    let mut _temp = None;
    let dir = match &a.prepared {
        Some(d) => d.clone(),
        None => {
            let n = match (comm, a.ranks) {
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
            let layout = comm::partition::Layout::new(n, a.interleave)?;
            let filter = kernel::interleave::Filter::parse(&a.filter)?;
            if rank == 0 {
                let vol = scene::load_volume(&a.vol)?;
                let t = pipeline::prepare_temp(&vol, layout, filter, a.brick)?;
                let d = pipeline::dir_of(&t);
                _temp = Some(t);
                d
            } else {
                PathBuf::new()
            }
        }
    };
    let dir = share_dir(comm, dir)?;
    let m = pipeline::read_manifest(&dir)?;
    let n = comm.map(|c| c.size()).unwrap_or(m.ranks);
    if n != m.ranks {
        return Err(DriverError::Usage(format!(
            "{} holds files for {} ranks but {n} ranks are running",
            dir.display(),
            m.ranks
        )));
    }
    if let Some(r) = a.ranks {
        if r != m.ranks {
            return Err(DriverError::Usage(format!(
                "--ranks {r} does not match the {} ranks of {}",
                m.ranks,
                dir.display()
            )));
        }
    }
    let tf = scene::load_tf(a.tf.as_deref(), &m.volume)?;
    let frame = pipeline::FrameSpec {
        camera: spec,
        params,
        tf,
        kernel: scene::kernel_options(a)?,
        precision: pipeline::Precision::parse(&a.precision).ok_or_else(|| {
            DriverError::Usage(format!(
                "--precision '{}' must be f32, u16 or u8",
                a.precision
            ))
        })?,
        opacity_correction: a.opacity_correction == OnOff::On,
    };
    let mut runs = Vec::with_capacity(a.repeat);
    for _ in 0..a.repeat.max(1) {
        let res = match comm {
            None => Some(pipeline::render_local(&dir, &m, &frame, &pool)?),
            Some(c) => {
                let f = pipeline::open_rank(&dir, &m, c.rank())?;
                pipeline::run_rank(c, &m, &f, &frame, None, &pool)?
            }
        };
        if let Some(r) = res {
            runs.push(r);
        }
    }
    if rank != 0 {
        return Ok(());
    }
    runs.sort_by(|x, y| x.frame_s.total_cmp(&y.frame_s));
    let r = &runs[runs.len() / 2];
    kernel::image::write_png(&a.out, spec.width, spec.height, &r.rgb)?;
    let stats = frame_stats(
        &m,
        &frame,
        r,
        pool.current_num_threads(),
        backend,
        &format!("{:?}", a.projection).to_lowercase(),
    );
    eprintln!(
        "ivr: {} N={} i={} {}x{} [{}]: frame {:.3} s (emulated {:.3} s), render max {:.3} s, imbalance {:.1}%, composite {:.4} s, gather {:.4} s -> {}",
        m.volume,
        m.ranks,
        m.interleave,
        spec.width,
        spec.height,
        backend,
        stats.frame_s,
        stats.frame_s_emulated,
        stats.render_s_max,
        stats.load_imbalance_pct,
        stats.composite_s_max,
        stats.gather_s_max,
        a.out.display()
    );
    if let Some(p) = &a.stats {
        write_json(p, &stats)?;
    }
    Ok(())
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
    m: &pipeline::Manifest,
    frame: &pipeline::FrameSpec,
    r: &pipeline::FrameResult,
    threads: usize,
    backend: &'static str,
    projection: &str,
) -> FrameStats {
    let col =
        |f: &dyn Fn(&pipeline::RankFigures) -> f64| r.figures.iter().map(f).collect::<Vec<f64>>();
    let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
    let render_s = col(&|f| f.render_s);
    let rmax = max(&render_s);
    let rmean = render_s.iter().sum::<f64>() / render_s.len() as f64;
    let (composite_s, convert_s, gather_s) = (
        col(&|f| f.composite_s),
        col(&|f| f.convert_s),
        col(&|f| f.gather_s),
    );
    let samples: u64 = r.figures.iter().map(|f| f.samples as u64).sum();
    let evaluated: u64 = r.figures.iter().map(|f| f.evaluated as u64).sum();
    // Each rank's own rate, averaged: in-process ranks render one after
    // another on the whole machine, MPI ranks on their own cores.
    let rate = r
        .figures
        .iter()
        .map(|f| f.samples / f.render_s.max(1e-12) / 1e6)
        .sum::<f64>()
        / r.figures.len() as f64;
    let emulated = rmax + max(&composite_s) + max(&convert_s) + max(&gather_s) + r.rearrange_s;
    FrameStats {
        dataset: m.volume.clone(),
        dims: m.dims,
        ranks: m.ranks,
        interleave: m.interleave,
        groups: m.ranks >> m.interleave,
        filter: m.filter.clone(),
        width: frame.camera.width,
        height: frame.camera.height,
        view: [frame.camera.az_deg, frame.camera.el_deg],
        projection: projection.to_string(),
        step: frame.params.step,
        shading: frame.params.shading,
        ert: frame.params.ert,
        threads,
        isa: kernel::isa::name().into(),
        path: frame.kernel.path.name().into(),
        gathers: gathers(&frame.kernel).into(),
        skip: frame.kernel.skip,
        backend: backend.into(),
        compositor: "binary-swap".into(),
        precision: frame.precision.name().into(),
        render_s_max: rmax,
        load_imbalance_pct: if rmax > 0.0 {
            100.0 * (rmax - rmean) / rmax
        } else {
            0.0
        },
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
        composite_stages: r.stages,
        bytes_sent: r.figures.iter().map(|f| f.bytes_sent as u64).collect(),
        resident_voxels: r.figures.iter().map(|f| f.resident_voxels as u64).collect(),
        partial_pixels: r.figures.iter().map(|f| f.partial_pixels as u64).collect(),
        resident_bytes: r.figures.iter().map(|f| f.resident_bytes as u64).collect(),
        samples_total: samples,
        samples_evaluated: evaluated,
        msamples_per_s: rate,
        msamples_per_s_per_thread: rate / threads as f64,
    }
}

/// Rank 0 tells every rank where the rank files are (an empty path means
/// rank 0 failed, and the others stop too).
fn share_dir(comm: Option<&dyn comm::Communicator>, dir: PathBuf) -> Result<PathBuf> {
    let Some(c) = comm else { return Ok(dir) };
    if c.size() == 1 {
        return Ok(dir);
    }
    if c.rank() == 0 {
        let bytes = dir.to_string_lossy().into_owned().into_bytes();
        for r in 1..c.size() {
            c.send(r, &(bytes.len() as u64).to_le_bytes())?;
            c.send(r, &bytes)?;
        }
        Ok(dir)
    } else {
        let mut len = [0u8; 8];
        c.recv(0, &mut len)?;
        let mut b = vec![0u8; u64::from_le_bytes(len) as usize];
        c.recv(0, &mut b)?;
        Ok(PathBuf::from(String::from_utf8_lossy(&b).into_owned()))
    }
}

/// Runs `ivr render`.
pub fn run(a: &RenderArgs) -> Result<()> {
    if a.repeat == 0 {
        return Err(DriverError::Usage("--repeat must be at least 1".into()));
    }
    #[cfg(feature = "mpi")]
    if comm::mpi_backend::launched_by_mpirun() {
        return run_mpi(a);
    }
    if a.ranks.is_some() || a.prepared.is_some() || a.interleave > 0 {
        return run_multi(a, None);
    }
    run_single(a)
}

/// Under mpirun: initialize MPI and run the frame; any error aborts the
/// whole job with exit code 2 so no rank waits for a dead peer.
#[cfg(feature = "mpi")]
fn run_mpi(a: &RenderArgs) -> Result<()> {
    let (_universe, c) = comm::mpi_backend::init()?;
    match run_multi(a, Some(&c)) {
        Ok(()) => Ok(()),
        Err(e) => {
            eprintln!("ivr: error: rank {}: {e}", comm::Communicator::rank(&c));
            c.abort(crate::EXIT_USAGE)
        }
    }
}

/// Runs `ivr render` for one rank without any partitioning.
fn run_single(a: &RenderArgs) -> Result<()> {
    if a.repeat == 0 {
        return Err(DriverError::Usage("--repeat must be at least 1".into()));
    }
    let spec = scene::camera_spec(a)?;
    let params = scene::params(a)?;
    let vol = scene::load_volume(&a.vol)?;
    let tf = scene::load_tf(a.tf.as_deref(), &vol.name)?;
    let pool = pool(a.threads)?;
    let kopt = scene::kernel_options(a)?;
    let lat = vol.whole_lattice();
    // Bricking (SIMD path) happens once, outside the timed frames, as the
    // rank files of `ivr prepare` are bricked off line.
    let samples = Samples::for_path(kernel::brick::Storage::Linear(lat.view()), &kopt)?;
    let (lo, hi) = world_box(&vol);
    let cam = Camera::new(spec, lo, hi)?;
    let sc = Scene::new(
        samples.lattice(),
        Domain::WHOLE,
        cam,
        vol.spacing,
        vol.cells(),
        &tf,
        params,
        1.0,
    )?;
    let sc = if a.opacity_correction == OnOff::On {
        sc
    } else {
        sc.without_opacity_correction(&tf)
    };
    let pixels = PixelSet::full(spec.width, spec.height);
    let mut img: Vec<Rgba> = vec![[0.0; 4]; pixels.len()];
    let mut times = Vec::with_capacity(a.repeat);
    let mut counts = kernel::simd::Counts::default();
    for _ in 0..a.repeat {
        let t = Instant::now();
        counts = pool.install(|| kernel::paths::render(&kopt, &sc, &samples, &pixels, &mut img))?;
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    let rgb = kernel::image::rgba_to_rgb8(&img);
    kernel::image::write_png(&a.out, spec.width, spec.height, &rgb)?;
    let threads = pool.current_num_threads();
    let stats = SingleStats {
        dataset: vol.name.clone(),
        dims: vol.dims,
        width: spec.width,
        height: spec.height,
        view: [spec.az_deg, spec.el_deg],
        projection: format!("{:?}", a.projection).to_lowercase(),
        step: params.step,
        shading: params.shading,
        ert: params.ert,
        threads,
        path: kopt.path.name(),
        isa: kernel::isa::name(),
        gathers: gathers(&kopt),
        skip: kopt.skip,
        brick: kopt.brick,
        gradient: if kopt.precomputed_gradients {
            "precomputed"
        } else {
            "on-the-fly"
        },
        resident_bytes: samples.resident_bytes(),
        ranks: 1,
        samples_total: counts.samples,
        samples_evaluated: counts.evaluated,
        render_s: med,
        render_s_min: times[0],
        render_s_max: times[times.len() - 1],
        repeat: a.repeat,
        msamples_per_s: counts.samples as f64 / med / 1e6,
        msamples_per_s_per_thread: counts.samples as f64 / med / 1e6 / threads as f64,
        backend: "local",
    };
    eprintln!(
        "ivr: {} {}x{} in {:.3} s ({:.1} Msamples/s, {} threads, {}) -> {}",
        vol.name,
        spec.width,
        spec.height,
        med,
        stats.msamples_per_s,
        threads,
        kernel::isa::name(),
        a.out.display()
    );
    if let Some(p) = &a.stats {
        write_json(p, &stats)?;
    }
    Ok(())
}

/// The world box of a volume.
pub fn world_box(vol: &kernel::volume::Volume) -> (glam::DVec3, glam::DVec3) {
    let c = vol.cells();
    let hi = glam::DVec3::new(
        c[0] as f64 * vol.spacing[0],
        c[1] as f64 * vol.spacing[1],
        c[2] as f64 * vol.spacing[2],
    );
    (glam::DVec3::ZERO, hi)
}

/// Writes a serializable value as pretty JSON, atomically.
pub fn write_json<T: Serialize>(path: &std::path::Path, v: &T) -> Result<()> {
    let s = serde_json::to_string_pretty(v).map_err(|e| DriverError::Usage(e.to_string()))?;
    kernel::image::write_atomic(path, s.as_bytes())?;
    Ok(())
}
