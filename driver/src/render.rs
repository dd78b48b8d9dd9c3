//! `ivr render` on one rank.
use crate::cli::{KernelPath, RenderArgs};
use crate::scene;
use crate::{DriverError, Result};
use kernel::camera::Camera;
use kernel::domain::Domain;
use kernel::reference::{LatticeField, PixelSet, Scene};
use kernel::Rgba;
use serde::Serialize;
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
    pub path: String,
    pub isa: &'static str,
    pub ranks: usize,
    pub samples_total: u64,
    pub render_s: f64,
    pub render_s_min: f64,
    pub render_s_max: f64,
    pub repeat: usize,
    pub msamples_per_s: f64,
    pub msamples_per_s_per_thread: f64,
    pub backend: &'static str,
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

/// Runs `ivr render` for one rank.
pub fn run(a: &RenderArgs) -> Result<()> {
    if a.repeat == 0 {
        return Err(DriverError::Usage("--repeat must be at least 1".into()));
    }
    let spec = scene::camera_spec(a)?;
    let params = scene::params(a)?;
    let vol = scene::load_volume(&a.vol)?;
    let tf = scene::load_tf(a.tf.as_deref(), &vol.name)?;
    let pool = pool(a.threads)?;
    let lat = vol.whole_lattice();
    let (lo, hi) = world_box(&vol);
    let cam = Camera::new(spec, lo, hi)?;
    let sc = Scene::new(
        lat.view(),
        Domain::WHOLE,
        cam,
        vol.spacing,
        vol.cells(),
        &tf,
        params,
        1.0,
    )?;
    let pixels = PixelSet::full(spec.width, spec.height);
    let mut img: Vec<Rgba> = vec![[0.0; 4]; pixels.len()];
    let mut times = Vec::with_capacity(a.repeat);
    let mut samples = 0;
    for _ in 0..a.repeat {
        let t = Instant::now();
        samples = pool.install(|| match a.path {
            KernelPath::Fast => kernel::march::render(&sc, &pixels, &mut img),
            KernelPath::Reference => {
                kernel::reference::render(&sc, &LatticeField(sc.lattice), &pixels, &mut img)
            }
        });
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
        path: format!("{:?}", a.path).to_lowercase(),
        isa: kernel::isa::name(),
        ranks: 1,
        samples_total: samples,
        render_s: med,
        render_s_min: times[0],
        render_s_max: times[times.len() - 1],
        repeat: a.repeat,
        msamples_per_s: samples as f64 / med / 1e6,
        msamples_per_s_per_thread: samples as f64 / med / 1e6 / threads as f64,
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
