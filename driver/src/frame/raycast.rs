//! The render stage (Garcia & Shen 2002, 3.5–3.6): ray casting of a
//! rank's pixel set through its lattice. Rays step `step · lattice_step`
//! voxels through a member's coarser lattice and opacity is corrected for
//! that length (3.6), which [`Scene::new`] does from the rank file's
//! lattice step. The same code renders a whole volume on one rank.
use crate::Result;
use comm::partition::Rect;
use comm::pixel::Rgba;
use comm::sparse::Tile;
use kernel::camera::{Camera, CameraSpec};
use kernel::cpu_clock::PoolClock;
use kernel::domain::Domain;
use kernel::paths::{self, KernelOptions, Samples};
use kernel::rankfile::{RankFile, Storage};
use kernel::reference::{PixelSet, RenderParams, Scene};
use kernel::simd::Counts;
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;
use std::sync::Mutex;
use std::time::Instant;

/// What the render stage hands on: the partial image (the clip rectangle
/// of the rank's pixel set only: memory in proportion to the pixels its
/// box can touch) and its figures.
pub struct Rendered {
    pub tile: Tile,
    /// Wall seconds of the render.
    pub seconds: f64,
    /// Wall seconds before it, after the rank's turn came: what the path
    /// builds from the share (the block table, gradients: next to nothing
    /// when kept, `kernel::paths::Tables`), the scene and the partial image.
    pub setup_seconds: f64,
    /// The pool's workers' CPU seconds during the render, shared among
    /// them ([`kernel::cpu_clock`]; 0 where thread clocks are unavailable).
    pub cpu_seconds: f64,
    pub counts: Counts,
    pub resident_bytes: usize,
}

/// Renders one rank's pixel set from its rank file. `render_token`
/// serializes the render stage of in-process ranks so each rank's render
/// time is measured on the whole machine, as on its own node; MPI ranks
/// pass None.
#[allow(clippy::too_many_arguments)] // one argument per part of the frame
pub fn render_rank(
    (file, tables): (&RankFile, Option<&kernel::paths::Tables>),
    camera: Camera,
    spacing: [f64; 3],
    cells: [i64; 3],
    frame: &super::FrameSpec,
    px: &PixelSet,
    render_token: Option<&Mutex<()>>,
    pool: &rayon::ThreadPool,
) -> Result<Rendered> {
    // In process the token covers this rank's preparation too (the
    // layout's block table, the scene, the partial image): done while
    // another rank renders, it slowed that render down.
    let _guard = render_token.map(|t| t.lock().unwrap_or_else(|e| e.into_inner()));
    let setup = Instant::now();
    let h = &file.header;
    // What the path builds from the share (the block table, gradients)
    // is kept for the share's next frames where the caller keeps `tables`.
    let samples = match tables {
        Some(t) => Samples::for_path_kept(file.storage(), &frame.kernel, t)?,
        None => Samples::for_path(file.storage(), &frame.kernel)?,
    };
    let scene = Scene::new(
        samples.lattice(),
        h.domain(),
        camera,
        spacing,
        cells,
        &frame.tf,
        frame.params,
        h.lattice_step,
    )?;
    let scene = if frame.opacity_correction {
        scene
    } else {
        scene.without_opacity_correction(&frame.tf)
    };
    let crop = px.cropped();
    let [a0, b0, a1, b1] = px.clip;
    let rect = Rect {
        x0: a0,
        y0: b0,
        x1: a1.max(a0),
        y1: b1.max(b0),
    };
    let mut img: Vec<Rgba> = vec![[0.0; 4]; crop.len()];
    // Reading the workers' CPU clocks runs a read on each, which also
    // wakes them before the wall clock starts (on every backend and on
    // one rank too, since a81d57c; before, in process only). In process the first rank
    // to render after the previous frame's compositing found them asleep
    // and paid their wake-up (1–4 ms at 1024² on a 2-core VM, the ranks
    // after it nothing; seen on the timeline, none with one thread): an
    // imbalance of the emulation, not of the split. (On its own node
    // every rank pays that wake-up every frame; it is in the frame's wall
    // time, not in `render_s`.)
    let clock = PoolClock::start(pool);
    let t = Instant::now();
    let setup_seconds = (t - setup).as_secs_f64();
    let counts =
        pool.install(|| paths::render(&frame.kernel, &scene, &samples, &crop, &mut img))?;
    let seconds = t.elapsed().as_secs_f64();
    let cpu_seconds = clock.shared(pool);
    let rect = if rect.is_empty() { Rect::EMPTY } else { rect };
    Ok(Rendered {
        tile: Tile { rect, px: img },
        seconds,
        setup_seconds,
        cpu_seconds,
        counts,
        resident_bytes: samples.resident_bytes(),
    })
}

/// The world box of a volume.
pub fn world_box(vol: &Volume) -> (glam::DVec3, glam::DVec3) {
    let c = vol.cells();
    let hi = glam::DVec3::new(
        c[0] as f64 * vol.spacing[0],
        c[1] as f64 * vol.spacing[1],
        c[2] as f64 * vol.spacing[2],
    );
    (glam::DVec3::ZERO, hi)
}

/// A whole volume rendered on one rank, `repeat` times.
pub struct WholeFrames {
    pub img: Vec<Rgba>,
    /// Seconds of each frame, in the order rendered.
    pub seconds: Vec<f64>,
    /// Seconds before the first frame (as [`Rendered::setup_seconds`]: the
    /// path's tables, built once for every repeat, and the scene).
    pub setup_seconds: f64,
    /// The workers' shared CPU seconds of each frame (as
    /// [`Rendered::cpu_seconds`]).
    pub cpu_seconds: Vec<f64>,
    pub counts: Counts,
    pub resident_bytes: usize,
}

/// Renders a whole volume on one rank (no partition), `repeat` times.
/// Bricking for the SIMD path happens once, outside the timed frames, as
/// the rank files of `ivr prepare` are bricked off line.
#[allow(clippy::too_many_arguments)] // one argument per part of the frame
pub fn render_volume(
    vol: &Volume,
    tf: &TransferFunction,
    spec: CameraSpec,
    params: RenderParams,
    kernel: &KernelOptions,
    opacity_correction: bool,
    repeat: usize,
    pool: &rayon::ThreadPool,
) -> Result<WholeFrames> {
    let lat = vol.whole_lattice();
    let setup = Instant::now();
    let samples = Samples::for_path(Storage::Linear(lat.view()), kernel)?;
    let (lo, hi) = world_box(vol);
    let cam = Camera::new(spec, lo, hi)?;
    let sc = Scene::new(
        samples.lattice(),
        Domain::WHOLE,
        cam,
        vol.spacing,
        vol.cells(),
        tf,
        params,
        1.0,
    )?;
    let sc = if opacity_correction {
        sc
    } else {
        sc.without_opacity_correction(tf)
    };
    let pixels = PixelSet::full(spec.width, spec.height);
    let mut img: Vec<Rgba> = vec![[0.0; 4]; pixels.len()];
    let setup_seconds = setup.elapsed().as_secs_f64();
    let mut seconds = Vec::with_capacity(repeat);
    let mut cpu_seconds = Vec::with_capacity(repeat);
    let mut counts = Counts::default();
    for _ in 0..repeat.max(1) {
        let clock = PoolClock::start(pool);
        let t = Instant::now();
        counts = pool.install(|| paths::render(kernel, &sc, &samples, &pixels, &mut img))?;
        seconds.push(t.elapsed().as_secs_f64());
        cpu_seconds.push(clock.shared(pool));
    }
    Ok(WholeFrames {
        img,
        seconds,
        setup_seconds,
        cpu_seconds,
        counts,
        resident_bytes: samples.resident_bytes(),
    })
}

/// Renders a whole volume once with the default kernel; returns RGB8.
/// The study's references and the tests' single-rank images use it.
pub fn render_whole(
    vol: &Volume,
    tf: &TransferFunction,
    spec: CameraSpec,
    params: RenderParams,
    pool: &rayon::ThreadPool,
) -> Result<Vec<u8>> {
    let f = render_volume(
        vol,
        tf,
        spec,
        params,
        &KernelOptions::default(),
        true,
        1,
        pool,
    )?;
    Ok(comm::pixel::rgba_to_rgb8(&f.img))
}
