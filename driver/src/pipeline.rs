//! The interleaved parallel pipeline (Garcia & Shen 2002, 3.1–3.7).
//!
//! Off-line: [`prepare`] splits the volume (Kd, 3.3), filters and
//! interleaves each group's subvolume (3.4) and writes one rank file per
//! rank plus a manifest. On-line: [`run_rank`] is the whole frame of one
//! rank — render its pixel set through its lattice (3.5, 3.6), binary-swap
//! composite with the ranks of the same local id (3.7), convert RGBA→RGB,
//! gather to rank 0, rearrange. The same function runs on threads
//! ([`render_local`]) and under MPI.
use crate::{DriverError, Result};
use comm::gather::{self, TileMap};
use comm::partition::{self, KdBox, Layout, PixelPattern, Plane, Rect};
pub use comm::strategy::Precision;
use comm::strategy::{binary_swap::BinarySwap, CompositePlan, Compositor};
use comm::Communicator;
use kernel::brick::{self, BrickFile};
use kernel::camera::{Camera, CameraSpec, Projection};
use kernel::domain::Domain;
use kernel::interleave::{self, Filter};
use kernel::paths::{self, KernelOptions, Samples};
use kernel::reference::{PixelSet, RenderParams, Scene};
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;
use kernel::Rgba;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Manifest file name inside a prepared directory.
pub const MANIFEST: &str = "manifest.json";

/// One rank's entry in the manifest.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct RankEntry {
    pub rank: usize,
    pub group: usize,
    pub local: usize,
    pub file: String,
    pub box_lo: [i64; 3],
    pub box_hi: [i64; 3],
    pub offset: [i64; 3],
    pub stride: [i64; 3],
    pub voxels: usize,
}

/// What `ivr prepare` writes next to the rank files.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    pub ranks: usize,
    pub interleave: u32,
    pub filter: String,
    pub volume: String,
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub entries: Vec<RankEntry>,
}

impl Manifest {
    /// The layout it describes.
    pub fn layout(&self) -> Result<Layout> {
        Ok(Layout::new(self.ranks, self.interleave)?)
    }
    /// Cells of the whole volume.
    pub fn cells(&self) -> [i64; 3] {
        self.dims.map(|d| d as i64 - 1)
    }
}

/// Prepares rank files for N ranks and interleaving factor i.
pub fn prepare(
    vol: &Volume,
    layout: Layout,
    filter: Filter,
    edge: usize,
    dir: &Path,
) -> Result<Manifest> {
    if edge != 0 && !kernel::bricks::EDGES.contains(&edge) {
        return Err(DriverError::Usage(format!(
            "--brick {edge} must be 0 (linear) or one of {:?}",
            kernel::bricks::EDGES
        )));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| DriverError::Usage(format!("{}: cannot create: {e}", dir.display())))?;
    let cells = vol.cells();
    let boxes = partition::kd_split(cells, layout.g())?;
    let order = interleave::axis_order(boxes[0].lo, boxes[0].hi);
    let (_, max_stride) = interleave::member_lattice(0, layout.i, order);
    // Every member of every group uses the same strides: filter once.
    let filtered = if layout.i > 0 {
        interleave::prefilter(vol, filter, max_stride)
    } else {
        vol.clone()
    };
    let mut entries = Vec::with_capacity(layout.n);
    for rank in 0..layout.n {
        let (g, l) = (layout.group(rank), layout.local(rank));
        let b = boxes[g];
        let (offset, stride) = interleave::member_lattice(l, layout.i, order);
        let lat = interleave::extract(&filtered, offset, stride, b.lo, b.hi);
        let file = format!("rank{rank:05}.ivrb");
        let dom = Domain::new(b.lo, b.hi, cells);
        brick::write(
            &dir.join(&file),
            &lat.desc,
            &lat.data,
            vol.dims,
            vol.spacing,
            &dom,
            interleave::lattice_step(stride),
            rank as u32,
            edge,
        )?;
        entries.push(RankEntry {
            rank,
            group: g,
            local: l,
            file,
            box_lo: b.lo,
            box_hi: b.hi,
            offset,
            stride,
            voxels: lat.data.len(),
        });
    }
    let m = Manifest {
        format: "ivr-prepared".into(),
        version: 1,
        ranks: layout.n,
        interleave: layout.i,
        filter: filter.name().into(),
        volume: vol.name.clone(),
        dims: vol.dims,
        spacing: vol.spacing,
        entries,
    };
    crate::render::write_json(&dir.join(MANIFEST), &m)?;
    Ok(m)
}

/// Reads and checks a manifest.
pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let p = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&p)
        .map_err(|e| DriverError::Usage(format!("{}: {e}", p.display())))?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| DriverError::Usage(format!("{}: not a valid manifest: {e}", p.display())))?;
    if m.format != "ivr-prepared" || m.version != 1 {
        return Err(DriverError::Usage(format!(
            "{}: not an ivr manifest of version 1",
            p.display()
        )));
    }
    let l = m
        .layout()
        .map_err(|e| DriverError::Usage(format!("{}: {e}", p.display())))?;
    if m.entries.len() != l.n || m.entries.iter().enumerate().any(|(r, e)| e.rank != r) {
        return Err(DriverError::Usage(format!(
            "{}: manifest lists {} rank files for {} ranks (or out of order)",
            p.display(),
            m.entries.len(),
            l.n
        )));
    }
    Ok(m)
}

/// Opens one rank's file and checks it against the manifest.
pub fn open_rank(dir: &Path, m: &Manifest, rank: usize) -> Result<BrickFile> {
    let e = &m.entries[rank];
    let path = dir.join(&e.file);
    if !path.exists() {
        return Err(DriverError::Usage(format!(
            "rank {rank}: rank file {} is missing",
            path.display()
        )));
    }
    let f = BrickFile::open(&path)?;
    let h = &f.header;
    if h.rank as usize != rank
        || h.volume_dims.map(|v| v as usize) != m.dims
        || h.stride != e.stride
    {
        return Err(DriverError::Usage(format!(
            "rank {rank}: {} does not match the manifest",
            path.display()
        )));
    }
    Ok(f)
}

/// Everything about a frame that every rank knows.
#[derive(Clone, Debug)]
pub struct FrameSpec {
    pub camera: CameraSpec,
    pub params: RenderParams,
    pub tf: TransferFunction,
    pub kernel: KernelOptions,
    /// Partial-image precision on the wire during compositing.
    pub precision: Precision,
    /// Opacity correction for the step and the lattice (3.6); off only to
    /// measure what it buys.
    pub opacity_correction: bool,
}

/// Number of f64 figures a rank sends to rank 0.
const FIGURES: usize = 10;

/// Per-rank figures, gathered to rank 0.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RankFigures {
    pub render_s: f64,
    pub composite_s: f64,
    pub convert_s: f64,
    pub gather_s: f64,
    pub bytes_sent: f64,
    pub resident_voxels: f64,
    pub samples: f64,
    pub partial_pixels: f64,
    pub evaluated: f64,
    pub resident_bytes: f64,
}

impl RankFigures {
    fn to_array(self) -> [f64; FIGURES] {
        [
            self.render_s,
            self.composite_s,
            self.convert_s,
            self.gather_s,
            self.bytes_sent,
            self.resident_voxels,
            self.samples,
            self.partial_pixels,
            self.evaluated,
            self.resident_bytes,
        ]
    }
    fn from_array(a: [f64; FIGURES]) -> Self {
        RankFigures {
            render_s: a[0],
            composite_s: a[1],
            convert_s: a[2],
            gather_s: a[3],
            bytes_sent: a[4],
            resident_voxels: a[5],
            samples: a[6],
            partial_pixels: a[7],
            evaluated: a[8],
            resident_bytes: a[9],
        }
    }
}

/// What rank 0 ends a frame with.
#[derive(Clone, Debug)]
pub struct FrameResult {
    pub rgb: Vec<u8>,
    pub figures: Vec<RankFigures>,
    pub rearrange_s: f64,
    pub frame_s: f64,
    pub stages: u32,
}

/// View-dependent partition of one frame: pure functions of the manifest
/// and the camera, identical on every rank.
pub struct FramePlan {
    pub layout: Layout,
    pub camera: Camera,
    pub boxes: Vec<KdBox>,
    pub planes: partition::Planes,
    pub columns_first: bool,
    pub width: u32,
    pub height: u32,
}

impl FramePlan {
    /// Builds the plan.
    pub fn new(m: &Manifest, spec: CameraSpec) -> Result<Self> {
        let layout = m.layout()?;
        let cells = m.cells();
        let (boxes, planes) = partition::kd_tree(cells, layout.g())?;
        let hi = glam::DVec3::new(
            cells[0] as f64 * m.spacing[0],
            cells[1] as f64 * m.spacing[1],
            cells[2] as f64 * m.spacing[2],
        );
        let camera = Camera::new(spec, glam::DVec3::ZERO, hi)?;
        let r = camera.project_box(glam::DVec3::ZERO, hi);
        // 3.5: the longer side of the projected box is interleaved first.
        let columns_first = (r[2] - r[0]) >= (r[3] - r[1]);
        Ok(FramePlan {
            layout,
            camera,
            boxes,
            planes,
            columns_first,
            width: spec.width,
            height: spec.height,
        })
    }

    /// Pixel pattern of a rank.
    pub fn pattern(&self, rank: usize) -> PixelPattern {
        partition::pixel_pattern(self.layout.local(rank), self.layout.i, self.columns_first)
    }

    /// Is the lower side of a Kd plane nearer the eye?
    pub fn lower_first(&self, p: Plane, spacing: [f64; 3]) -> bool {
        match self.camera.spec.projection {
            // Parallel rays travel along `forward`: they meet the lower
            // side first when forward points up the axis.
            Projection::Ortho => self.camera.forward[p.axis] > 0.0,
            Projection::Persp { .. } => self.camera.eye[p.axis] / spacing[p.axis] < p.pos as f64,
        }
    }

    /// The pixel set of a rank: its pattern, clipped to the projection of
    /// its group's box (3.5: P²/2^i pixels is an upper bound).
    pub fn pixel_set(&self, rank: usize, spacing: [f64; 3]) -> PixelSet {
        let p = self.pattern(rank);
        let (pw, ph) = p.partial_size(self.width, self.height);
        let b = self.boxes[self.layout.group(rank)];
        let w = |v: [i64; 3]| {
            glam::DVec3::new(
                v[0] as f64 * spacing[0],
                v[1] as f64 * spacing[1],
                v[2] as f64 * spacing[2],
            )
        };
        let [x0, y0, x1, y1] = self.camera.project_box(w(b.lo), w(b.hi));
        let lo = |v: u32, o: u32, s: u32| if v <= o { 0 } else { (v - o).div_ceil(s) };
        let clip = [
            lo(x0, p.ox, p.sx).min(pw),
            lo(y0, p.oy, p.sy).min(ph),
            lo(x1, p.ox, p.sx).min(pw),
            lo(y1, p.oy, p.sy).min(ph),
        ];
        PixelSet {
            ox: p.ox,
            oy: p.oy,
            sx: p.sx,
            sy: p.sy,
            pw,
            ph,
            clip,
        }
    }

    /// Final binary-swap region of a rank.
    pub fn region(&self, rank: usize) -> Rect {
        let p = self.pattern(rank);
        let (pw, ph) = p.partial_size(self.width, self.height);
        partition::swap_region(
            Rect {
                x0: 0,
                y0: 0,
                x1: pw,
                y1: ph,
            },
            self.layout.group(rank),
            self.layout.stages(),
            self.x_first(),
        )
    }

    /// 3.7: binary swap starts with the longer side of the full volume's
    /// projected box, like pixel interleaving.
    pub fn x_first(&self) -> bool {
        self.columns_first
    }
}

impl TileMap for FramePlan {
    fn region(&self, rank: usize) -> Rect {
        FramePlan::region(self, rank)
    }
    fn pattern(&self, rank: usize) -> PixelPattern {
        FramePlan::pattern(self, rank)
    }
}

/// One rank's frame. `render_token` serializes the render stage of
/// in-process ranks so each rank's render time is measured on the whole
/// machine, as on its own node; MPI ranks pass None.
pub fn run_rank(
    comm: &dyn Communicator,
    m: &Manifest,
    file: &BrickFile,
    frame: &FrameSpec,
    render_token: Option<&Mutex<()>>,
    pool: &rayon::ThreadPool,
) -> Result<Option<FrameResult>> {
    let t_frame = Instant::now();
    let rank = comm.rank();
    // Test hook: the MPI tests make one rank fail on purpose to show the
    // job ends instead of hanging.
    if std::env::var("IVR_TEST_PANIC_RANK")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        == Some(rank)
    {
        panic!("rank {rank}: IVR_TEST_PANIC_RANK asked this rank to fail");
    }
    let plan = FramePlan::new(m, frame.camera)?;
    let layout = plan.layout;
    let h = &file.header;
    let samples = Samples::for_path(file.storage(), &frame.kernel)?;
    let scene = Scene::new(
        samples.lattice(),
        h.domain(),
        plan.camera,
        m.spacing,
        m.cells(),
        &frame.tf,
        frame.params,
        h.lattice_step,
    )?;
    let scene = if frame.opacity_correction {
        scene
    } else {
        scene.without_opacity_correction(&frame.tf)
    };
    let px = plan.pixel_set(rank, m.spacing);
    let mut img: Vec<Rgba> = vec![[0.0; 4]; px.len()];
    // -- render (3.6)
    let (render_s, counts) = {
        let _guard = render_token.map(|t| t.lock().unwrap_or_else(|e| e.into_inner()));
        let t = Instant::now();
        let n = pool.install(|| paths::render(&frame.kernel, &scene, &samples, &px, &mut img))?;
        (t.elapsed().as_secs_f64(), n)
    };
    // Stage times must not include waiting for slower ranks to finish
    // rendering (that is load imbalance, reported separately).
    comm.barrier()?;
    // -- composite (3.7)
    let g = layout.group(rank);
    let in_front = (0..layout.stages())
        .map(|s| {
            let p = partition::swap_plane(&plan.planes, g, s);
            let lower = (g >> s) & 1 == 0;
            lower == plan.lower_first(p, m.spacing)
        })
        .collect();
    let cplan = CompositePlan {
        layout,
        group: g,
        local: layout.local(rank),
        pw: px.pw,
        ph: px.ph,
        x_first: plan.x_first(),
        in_front,
        precision: frame.precision,
    };
    let (region, cs) = BinarySwap.composite(comm, &cplan, &mut img)?;
    debug_assert_eq!(region, plan.region(rank));
    // -- convert RGBA → RGB
    let t = Instant::now();
    let mut buf = Vec::new();
    gather::convert(&img, px.pw, region, &mut buf);
    let convert_s = t.elapsed().as_secs_f64();
    drop(img);
    // -- gather to rank 0
    let t = Instant::now();
    let gathered = gather::gather(comm, &layout, &plan, &mut buf)?;
    let gather_s = t.elapsed().as_secs_f64();
    let fig = RankFigures {
        render_s,
        composite_s: cs.seconds,
        convert_s,
        gather_s,
        bytes_sent: (cs.bytes_sent + gathered) as f64,
        resident_voxels: file.header.desc().len() as f64,
        samples: counts.samples as f64,
        partial_pixels: px.len() as f64,
        evaluated: counts.evaluated as f64,
        resident_bytes: samples.resident_bytes() as f64,
    };
    // -- figures to rank 0
    if rank != 0 {
        comm.send(0, bytemuck::cast_slice(&fig.to_array()))?;
        return Ok(None);
    }
    let mut figures = vec![fig];
    for r in 1..layout.n {
        let mut a = [0f64; FIGURES];
        comm.recv(r, bytemuck::cast_slice_mut(&mut a))?;
        figures.push(RankFigures::from_array(a));
    }
    // -- rearrange (Figure 3)
    let t = Instant::now();
    let mut rgb = vec![0u8; plan.width as usize * plan.height as usize * 3];
    gather::rearrange(
        &layout,
        &plan,
        plan.width,
        plan.height,
        &buf,
        &mut rgb,
        None,
    );
    let rearrange_s = t.elapsed().as_secs_f64();
    Ok(Some(FrameResult {
        rgb,
        figures,
        rearrange_s,
        frame_s: t_frame.elapsed().as_secs_f64(),
        stages: layout.stages(),
    }))
}

/// Runs a frame with N threads as ranks (the default backend).
pub fn render_local(
    dir: &Path,
    m: &Manifest,
    frame: &FrameSpec,
    pool: &rayon::ThreadPool,
) -> Result<FrameResult> {
    let layout = m.layout()?;
    // Open every file first: a missing or bad rank file is reported before
    // any thread starts.
    let files: Vec<BrickFile> = (0..layout.n)
        .map(|r| open_rank(dir, m, r))
        .collect::<Result<_>>()?;
    let token = Mutex::new(());
    let comms = comm::local::LocalComm::world(layout.n);
    let results: Vec<Result<Option<FrameResult>>> = std::thread::scope(|s| {
        let handles: Vec<_> = comms
            .into_iter()
            .zip(&files)
            .map(|(c, f)| {
                let token = &token;
                s.spawn(move || run_rank(&c, m, f, frame, Some(token), pool))
            })
            .collect();
        handles
            .into_iter()
            .enumerate()
            .map(|(r, h)| {
                h.join()
                    .unwrap_or_else(|_| Err(DriverError::Usage(format!("rank {r} panicked"))))
            })
            .collect()
    });
    let mut out = None;
    let mut first_err = None;
    for r in results {
        match r {
            Ok(Some(f)) => out = Some(f),
            Ok(None) => {}
            // A rank that fails makes its peers fail with PeerGone: report
            // the root cause, not the echoes.
            Err(DriverError::Comm(comm::CommError::PeerGone { .. })) if first_err.is_some() => {}
            Err(e) => {
                if first_err.is_none()
                    || matches!(
                        first_err,
                        Some(DriverError::Comm(comm::CommError::PeerGone { .. }))
                    )
                {
                    first_err = Some(e);
                }
            }
        }
    }
    if let Some(e) = first_err {
        return Err(e);
    }
    out.ok_or_else(|| DriverError::Usage("rank 0 produced no image".into()))
}

/// A temporary prepared directory (removed when dropped).
pub struct TempPrepared {
    pub dir: tempfile::TempDir,
    pub manifest: Manifest,
}

/// Prepares into a fresh temporary directory.
pub fn prepare_temp(
    vol: &Volume,
    layout: Layout,
    filter: Filter,
    edge: usize,
) -> Result<TempPrepared> {
    let dir = tempfile::Builder::new()
        .prefix("ivr-prepared-")
        .tempdir()
        .map_err(|e| DriverError::Usage(format!("cannot create a temporary directory: {e}")))?;
    let manifest = prepare(vol, layout, filter, edge, dir.path())?;
    Ok(TempPrepared { dir, manifest })
}

/// Path helper for messages.
pub fn dir_of(p: &TempPrepared) -> PathBuf {
    p.dir.path().to_path_buf()
}
