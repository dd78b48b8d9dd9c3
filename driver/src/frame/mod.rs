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
//! under MPI.
pub mod composite;
pub mod figures;
pub mod gather;
pub mod load;
pub mod plan;
pub mod raycast;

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
use std::sync::Mutex;
use std::time::Instant;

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
}

/// What rank 0 ends a frame with.
#[derive(Clone, Debug)]
pub struct FrameResult {
    pub rgb: Vec<u8>,
    pub figures: Vec<RankFigures>,
    pub rearrange_s: f64,
    pub frame_s: f64,
    /// Compositing rounds.
    pub rounds: u32,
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
    // -- plan (3.3, 3.5)
    let plan = FramePlan::new(m, frame.camera)?;
    let px = plan.pixel_set(rank, m.spacing);
    // -- render (3.6)
    let mut r = raycast::render_rank(
        file,
        plan.camera,
        m.spacing,
        m.cells(),
        frame,
        &px,
        render_token,
        pool,
    )?;
    // Stage times must not include waiting for slower ranks to finish
    // rendering (that is load imbalance, reported separately).
    comm.barrier()?;
    // -- composite (3.7)
    let partial_pixels = r.tile.px.len() as u64;
    let c = composite::composite(
        comm,
        &plan,
        m,
        frame.compositor,
        frame.precision,
        std::mem::take(&mut r.tile),
    )?;
    // -- convert RGBA → RGB
    let (msg, convert_s) = gather::convert(rank, &c.tile);
    drop(c.tile);
    // -- gather to rank 0
    let (tiles, gather_s, gathered) = gather::gather(comm, &plan, msg)?;
    let traffic = c.traffic + gathered;
    let mine = RankFigures {
        load_s,
        render_s: r.seconds,
        composite_s: c.seconds,
        convert_s,
        gather_s,
        bytes_sent: traffic.bytes_sent,
        messages_sent: traffic.messages_sent,
        resident_voxels: file.header.desc().len() as u64,
        samples: r.counts.samples,
        evaluated: r.counts.evaluated,
        partial_pixels,
        resident_bytes: r.resident_bytes as u64,
        peak_rss_bytes: crate::peak_rss_bytes().unwrap_or(0),
    };
    // -- figures to rank 0
    let Some(figures) = figures::to_root(comm, mine)? else {
        return Ok(None);
    };
    // -- rearrange (Figure 3)
    let tiles = tiles.expect("rank 0 holds every tile");
    let (rgb, rearrange_s) = gather::rearrange(&plan, &tiles)?;
    Ok(Some(FrameResult {
        rgb,
        figures,
        rearrange_s,
        frame_s: t_frame.elapsed().as_secs_f64(),
        rounds: c.rounds,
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
