//! The on-line stage: one frame of one rank, stage by stage (Garcia &
//! Shen 2002, 3.5–3.7 and Figure 3):
//!
//! 1. [`load`]: map the rank's own file, checked against the manifest;
//! 2. [`plan`]: the view-dependent partition (pixel sets, swap order);
//! 3. [`raycast`]: render the rank's pixels through its lattice (3.5, 3.6);
//! 4. [`composite`]: the ranks of one local id composite their sparse
//!    partial images in depth order (3.7; binary swap, radix-k or direct
//!    send);
//! 5. [`gather`]: convert RGBA→RGB, send to rank 0, rearrange (Figure 3);
//! 6. the per-rank [`figures`] travel to rank 0, which writes the image.
//!
//! [`run_rank`] is the same function on threads ([`render_local`]) and
//! under MPI: [`render_half`] then [`finish_half`]. `ivr render` runs its
//! frames through [`pipeline`], which calls the same two halves, with or
//! without overlap.
pub mod composite;
pub mod figures;
pub mod gather;
pub mod load;
pub mod pipeline;
pub mod plan;
pub mod raycast;
pub mod rebalance;
pub mod trace;

use crate::prepare::Manifest;
use crate::{DriverError, Result};
pub use comm::strategy::{Precision, Strategy};
use comm::Communicator;
pub use figures::RankFigures;
use kernel::camera::CameraSpec;
use kernel::paths::KernelOptions;
use kernel::rankfile::RankFile;
use kernel::reference::RenderParams;
use kernel::transfer::TransferFunction;
pub use load::{open_rank, share};
pub use plan::FramePlan;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use trace::{Span, Stage, TRACK_FRAME};

/// Everything about a frame that every rank knows.
#[derive(Clone, Debug)]
pub struct FrameSpec {
    pub camera: CameraSpec,
    pub params: RenderParams,
    pub tf: TransferFunction,
    pub kernel: KernelOptions,
    /// Partial-image precision on the wire during compositing.
    pub precision: Precision,
    /// Compositing strategy.
    pub compositor: Strategy,
    /// Opacity correction for the step and the lattice (3.6); off only to
    /// measure what it buys.
    pub opacity_correction: bool,
    /// What shows behind the volume (black by default, where the image is
    /// the paper's; transparent: RGBA images).
    pub background: comm::pixel::Background,
}

/// What rank 0 ends a frame with.
#[derive(Clone, Debug)]
pub struct FrameResult {
    pub rgb: Vec<u8>,
    pub figures: Vec<RankFigures>,
    pub rearrange_s: f64,
    /// Rank 0's seconds from the start of its render to the end of the
    /// rearrange (with overlap the next frame's render runs inside it).
    pub frame_s: f64,
    /// When rank 0 finished the frame, seconds after its epoch.
    pub end_s: f64,
    /// Compositing rounds.
    pub rounds: u32,
    /// The split this frame was rendered with.
    pub manifest: Arc<Manifest>,
    /// Plane moves behind that split (`--rebalance`; 0: the first split).
    pub moves: usize,
}

/// What the render half of a frame hands the compositing half.
pub struct RenderedFrame {
    /// Index of the frame in the run.
    pub index: usize,
    pub spec: FrameSpec,
    /// The split it renders with (it moves between frames with
    /// `--rebalance`, `rebalance`).
    pub manifest: Arc<Manifest>,
    /// Plane moves behind that split.
    pub moves: usize,
    pub plan: FramePlan,
    pub rendered: raycast::Rendered,
    /// Seconds it took to get the share this frame renders.
    pub load_s: f64,
    /// Seconds this frame spent loading a new share because the planes
    /// moved (0 when it renders the share of the frame before).
    pub reload_s: f64,
    pub resident_voxels: u64,
    /// When the render started, seconds after the epoch.
    pub start_s: f64,
    /// The load (if this frame loaded its share) and render spans.
    pub spans: Vec<Span>,
}

/// The first half of a rank's frame: plan (3.3, 3.5) and render (3.6).
/// Talks to no other rank, so it may run on its own thread beside the
/// compositing of the previous frame (`pipeline`).
#[allow(clippy::too_many_arguments)] // the rank's share and frame
pub fn render_half(
    (m, moves): (&Arc<Manifest>, usize),
    (file, tables): (&RankFile, Option<&kernel::paths::Tables>),
    rank: usize,
    (load_s, reload_s): (f64, f64),
    (index, spec): (usize, FrameSpec),
    render_token: Option<&Mutex<()>>,
    pool: &rayon::ThreadPool,
    (epoch, track): (Instant, u32),
) -> Result<RenderedFrame> {
    // Test hook: the MPI tests make one rank fail on purpose to show the
    // job ends instead of hanging.
    if std::env::var("IVR_TEST_PANIC_RANK")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        == Some(rank)
    {
        panic!("rank {rank}: IVR_TEST_PANIC_RANK asked this rank to fail");
    }
    let start = epoch.elapsed().as_secs_f64();
    // -- plan (3.3, 3.5)
    let plan = FramePlan::new(m, spec.camera)?;
    let px = plan.pixel_set(rank, m.spacing);
    // -- render (3.6)
    let rendered = raycast::render_rank(
        (file, tables),
        plan.camera,
        m.spacing,
        m.cells(),
        &spec,
        &px,
        render_token,
        pool,
    )?;
    let end = epoch.elapsed().as_secs_f64();
    // The span is the timed render itself (not the wait for the
    // in-process render token).
    let span = Span::stage(
        Stage::Render,
        index,
        track,
        end - rendered.seconds,
        rendered.seconds,
    );
    Ok(RenderedFrame {
        index,
        spec,
        manifest: m.clone(),
        moves,
        plan,
        rendered,
        load_s,
        reload_s,
        resident_voxels: file.header.desc().len() as u64,
        start_s: start,
        spans: vec![span],
    })
}

/// The second half of a rank's frame: composite (3.7), convert, gather,
/// the figures to rank 0 and there the rearrange (Figure 3). With
/// `spans`, every stage (and every compositing exchange) is recorded.
pub fn finish_half(
    comm: &dyn Communicator,
    f: RenderedFrame,
    epoch: Instant,
    mut spans: Option<&mut Vec<Span>>,
) -> Result<Option<FrameResult>> {
    let rank = comm.rank();
    let RenderedFrame {
        index,
        spec: frame,
        manifest,
        moves,
        plan,
        rendered: mut r,
        load_s,
        reload_s,
        resident_voxels,
        start_s,
        spans: first,
    } = f;
    let m = manifest.as_ref();
    let now = || epoch.elapsed().as_secs_f64();
    let mut record = |s: Span| {
        if let Some(v) = spans.as_deref_mut() {
            v.push(s);
        }
    };
    first.into_iter().for_each(&mut record);
    let stage = |st: Stage, t0: f64, dur: f64| Span::stage(st, index, TRACK_FRAME, t0, dur);
    // Stage times must not include waiting for slower ranks to finish
    // rendering (that is load imbalance, reported separately).
    comm.barrier()?;
    // -- composite (3.7)
    let partial_pixels = r.tile.px.len() as u64;
    let t0 = now();
    let c = composite::composite(
        comm,
        &plan,
        m,
        frame.compositor,
        frame.precision,
        std::mem::take(&mut r.tile),
        Some(epoch),
    )?;
    record(Span {
        bytes_sent: c.traffic.bytes_sent,
        bytes_received: c.traffic.bytes_received,
        // The span is timed here, around everything the stage did.
        ..stage(Stage::Composite, t0, now() - t0)
    });
    for e in &c.exchanges {
        record(Span::exchange(index, TRACK_FRAME, e));
    }
    // -- convert RGBA → RGB
    let t0 = now();
    let (msg, convert_s) = gather::convert(rank, &c.tile, frame.background);
    record(stage(Stage::Convert, t0, now() - t0));
    drop(c.tile);
    // -- gather to rank 0
    let t0 = now();
    let (tiles, gather_s, gathered) = gather::gather(comm, &plan, msg, frame.background)?;
    record(Span {
        bytes_sent: gathered.bytes_sent,
        bytes_received: gathered.bytes_received,
        to: if rank == 0 { -1 } else { 0 },
        ..stage(Stage::Gather, t0, now() - t0)
    });
    let traffic = c.traffic + gathered;
    let mine = RankFigures {
        load_s,
        reload_s,
        render_s: r.seconds,
        setup_s: r.setup_seconds,
        render_cpu_s: r.cpu_seconds,
        composite_s: c.seconds,
        convert_s,
        gather_s,
        bytes_sent: traffic.bytes_sent,
        messages_sent: traffic.messages_sent,
        resident_voxels,
        samples: r.counts.samples,
        evaluated: r.counts.evaluated,
        partial_pixels,
        rays: r.counts.rays,
        shaded: r.counts.shaded,
        cell_skipped: r.counts.cell_skipped,
        resident_bytes: r.resident_bytes as u64,
        peak_rss_bytes: crate::peak_rss_bytes().unwrap_or(0),
    };
    // -- figures to rank 0
    let Some(figures) = figures::to_root(comm, mine)? else {
        return Ok(None);
    };
    // -- rearrange (Figure 3)
    let tiles = tiles.expect("rank 0 holds every tile");
    let t0 = now();
    let (rgb, rearrange_s) = gather::rearrange(&plan, &tiles, frame.background)?;
    record(stage(Stage::Rearrange, t0, now() - t0));
    let end_s = now();
    Ok(Some(FrameResult {
        rgb,
        figures,
        rearrange_s,
        frame_s: end_s - start_s,
        end_s,
        rounds: c.rounds,
        manifest,
        moves,
    }))
}

/// One rank's frame; rank 0 returns the image and every rank's figures.
/// `render_token` serializes the render stage of in-process ranks (see
/// [`raycast::render_rank`]); MPI ranks pass None.
#[allow(clippy::too_many_arguments)] // the rank's world, share and frame
pub fn run_rank(
    comm: &dyn Communicator,
    m: &Manifest,
    file: &RankFile,
    load_s: f64,
    frame: &FrameSpec,
    render_token: Option<&Mutex<()>>,
    pool: &rayon::ThreadPool,
) -> Result<Option<FrameResult>> {
    let epoch = Instant::now();
    let f = render_half(
        (&Arc::new(m.clone()), 0),
        (file, None),
        comm.rank(),
        (load_s, 0.0),
        (0, frame.clone()),
        render_token,
        pool,
        (epoch, TRACK_FRAME),
    )?;
    finish_half(comm, f, epoch, None)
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
    let mut load_s = Vec::with_capacity(layout.n);
    let files: Vec<RankFile> = (0..layout.n)
        .map(|r| {
            let t = Instant::now();
            let f = open_rank(dir, m, r);
            load_s.push(t.elapsed().as_secs_f64());
            f
        })
        .collect::<Result<_>>()?;
    render_local_files(m, &files, &load_s, frame, pool)
}

/// Runs a frame with N threads as ranks over rank files already open (or
/// built in memory), one per rank.
pub fn render_local_files(
    m: &Manifest,
    files: &[RankFile],
    load_s: &[f64],
    frame: &FrameSpec,
    pool: &rayon::ThreadPool,
) -> Result<FrameResult> {
    let layout = m.layout()?;
    if files.len() != layout.n || load_s.len() != layout.n {
        return Err(DriverError::Usage(format!(
            "{} rank files for {} ranks",
            files.len(),
            layout.n
        )));
    }
    let token = Mutex::new(());
    let comms = comm::local::LocalComm::world(layout.n)?;
    let results: Vec<Result<Option<FrameResult>>> = std::thread::scope(|s| {
        let handles: Vec<_> = comms
            .into_iter()
            .zip(files.iter().zip(load_s))
            .map(|(c, (f, &l))| {
                let token = &token;
                s.spawn(move || run_rank(&c, m, f, l, frame, Some(token), pool))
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
    root_cause(results)
}

/// What rank 0 of in-process ranks returned, or the error that started a
/// failure: a rank that fails makes its peers fail with PeerGone, and the
/// root cause is reported, not the echoes.
pub fn root_cause<T>(results: Vec<Result<Option<T>>>) -> Result<T> {
    let mut out = None;
    let mut first_err = None;
    for r in results {
        match r {
            Ok(Some(f)) => out = Some(f),
            Ok(None) => {}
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
