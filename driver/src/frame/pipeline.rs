//! Many frames on one rank with the data loaded once per time step, and
//! with overlap (#10): while this rank composites and gathers frame k on
//! the thread that talks to other ranks, a second thread already loads
//! (a new time step) and renders frame k + 1. The render half talks to no
//! rank, so MPI stays funneled (only the main thread calls it). A
//! rendezvous channel hands frames over: at most one frame is rendered
//! ahead, so a rank holds two partial images, never more.
//!
//! Throughput then approaches 1 / max(render, composite + gather) instead
//! of 1 / (render + composite + gather) where the two halves do not
//! compete for the same cores (on a cluster node the compositing thread
//! mostly waits on the network). Every frame's bytes are those of a frame
//! rendered alone (tests/cli.rs).
use super::rebalance::{RebalanceMode, Rebalancer, LAG};
use super::trace::{Span, Stage, TRACK_FRAME, TRACK_RENDER};
use super::{finish_half, render_half, FrameResult, FrameSpec, RenderedFrame};
use crate::prepare::Manifest;
use crate::{DriverError, Result};
use comm::Communicator;
use kernel::rankfile::RankFile;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

/// The steady-state frame time of the two halves when they overlap
/// (render; composite + convert + gather + rearrange): the slower sets
/// the pace. The model and the stats' emulated throughput use it; the
/// README's overlap table measures how close the real pipeline comes.
pub fn steady_period(render_s: f64, rest_s: f64) -> f64 {
    render_s.max(rest_s)
}

/// Whether overlap pays by default (`--overlap auto`): only when the
/// render pools leave a core for the compositing threads. Where every
/// core renders, the two halves take turns on them and overlap measured
/// no gain (README, "Many frames per run": 2 cores, 2 MPI ranks of one
/// render thread each, 0.40 s a frame without overlap, 0.43–0.59 s with
/// it). Under MPI the ranks of this node (`OMPI_COMM_WORLD_LOCAL_SIZE`,
/// `MPI_LOCALNRANKS`; 1 if unknown) share its cores; in process the
/// renders take turns, so one pool's threads are what matter.
pub fn core_to_spare(pool_threads: usize, mpi: bool) -> bool {
    let local = if mpi {
        crate::scene::node_local_processes() as usize
    } else {
        1
    };
    pool_threads.saturating_mul(local) < crate::cores()
}

/// A rank's share of one time step: mapped once before the run, or
/// loaded for the step.
pub enum Share<'a> {
    Ready(&'a RankFile),
    // Boxed: a share is built once per time step, and the enum travels
    // with every frame.
    Loaded(Box<RankFile>),
}

impl std::ops::Deref for Share<'_> {
    type Target = RankFile;
    fn deref(&self) -> &RankFile {
        match self {
            Share::Ready(f) => f,
            Share::Loaded(f) => f.as_ref(),
        }
    }
}

/// A share with what getting it cost.
pub struct LoadedShare<'a> {
    pub share: Share<'a>,
    pub seconds: f64,
    /// When the load started, seconds after the epoch.
    pub t0: f64,
    /// What the kernel path built from the share (block table, gradients),
    /// kept for the share's next frames.
    pub tables: kernel::paths::Tables,
}

/// The frames of a run, as every rank sees them.
pub trait Frames: Sync {
    /// How many frames.
    fn count(&self) -> usize;
    /// Frame `f`'s camera, transfer function and options.
    fn spec(&self, f: usize) -> FrameSpec;
    /// The time step frame `f` shows (0 for a fixed volume).
    fn step(&self, f: usize) -> usize;
    /// Rank `rank`'s share of time step `step` under the split of `m`
    /// (which moves between frames with `--rebalance`).
    fn share(
        &self,
        rank: usize,
        step: usize,
        m: &Manifest,
        epoch: Instant,
    ) -> Result<LoadedShare<'_>>;
    /// The frame number run index `f` shows in the timeline (repeats of
    /// one frame share it).
    fn shown(&self, f: usize) -> usize {
        f
    }
}

/// How a rank runs its frames.
#[derive(Clone, Copy)]
pub struct RunOptions<'a> {
    /// Render frame k + 1 while frame k composites.
    pub overlap: bool,
    /// Record every span and send them to rank 0 at the end.
    pub trace: bool,
    /// The rank's clock origin (see `trace`).
    pub epoch: Instant,
    /// Set (by a signal handler) to end the run after the current frame;
    /// the ranks agree on it before every frame so all stop together.
    pub stop: &'a AtomicBool,
    /// In process: serializes the ranks' renders (`raycast::render_rank`).
    pub render_token: Option<&'a Mutex<()>>,
    /// Move the Kd planes between frames from what the frames cost
    /// (`rebalance`).
    pub rebalance: Option<RebalanceMode>,
}

/// The splits of a run as the frames use them: the one the run started
/// with, then each one the re-balancing made, with the frame it applies
/// from. The compositing thread adds them; the render thread reads the
/// one of the frame it renders.
struct Splits {
    state: Mutex<SplitsState>,
    ready: Condvar,
}

struct SplitsState {
    /// (first frame, plane moves so far, split).
    list: Vec<(usize, usize, Arc<Manifest>)>,
    /// Frames whose costs were folded in (every split they decide is in
    /// `list`); usize::MAX once the compositing half has ended.
    decided: usize,
}

impl Splits {
    fn new(m: &Manifest) -> Self {
        Splits {
            state: Mutex::new(SplitsState {
                list: vec![(0, 0, Arc::new(m.clone()))],
                decided: 0,
            }),
            ready: Condvar::new(),
        }
    }
    /// The split frame `f` renders with: the newest made from frames up
    /// to f − LAG. Those are always decided by the time frame f starts to
    /// render (with overlap the render thread hands over frame f − 1 only
    /// once frame f − 2 is composited); the wait only makes it certain.
    fn of(&self, f: usize) -> (usize, Arc<Manifest>) {
        let need = (f + 1).saturating_sub(LAG);
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        while st.decided < need {
            st = self.ready.wait(st).unwrap_or_else(|e| e.into_inner());
        }
        let (_, moves, m) = st
            .list
            .iter()
            .rev()
            .find(|(from, _, _)| *from <= f)
            .expect("the first split applies from frame 0");
        (*moves, m.clone())
    }
    /// Frame `f`'s costs are folded in; `next` is the split they made.
    fn decided(&self, f: usize, next: Option<(usize, Manifest)>) {
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((moves, m)) = next {
            st.list.push((f + LAG, moves, Arc::new(m)));
        }
        st.decided = st.decided.max(f + 1);
        self.ready.notify_all();
    }
    /// No more decisions: nothing may wait for one.
    fn close(&self) {
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        st.decided = usize::MAX;
        self.ready.notify_all();
    }
}

/// What rank 0 has at the end of a run.
pub struct Ran {
    /// Every rank's spans, by rank (with `trace`).
    pub spans: Option<Vec<Vec<Span>>>,
}

/// What rank 0 does with each finished frame (writes it); timed as the
/// `write` span.
pub type Sink<'s> = &'s mut dyn FnMut(usize, FrameResult) -> Result<()>;

/// Runs every frame of `frames` on this rank. Rank 0 passes the sink and
/// gets [`Ran`]; the others pass None and get None.
pub fn run_frames(
    comm: &dyn Communicator,
    m: &Manifest,
    frames: &dyn Frames,
    pool: &rayon::ThreadPool,
    opt: RunOptions<'_>,
    mut sink: Option<Sink<'_>>,
) -> Result<Option<Ran>> {
    let rank = comm.rank();
    let count = frames.count();
    let mut spans: Vec<Span> = Vec::new();
    let splits = Splits::new(m);
    let mut rebalancer = opt.rebalance.map(|mode| Rebalancer::new(mode, m.cells()));
    let track = if opt.overlap && count > 1 {
        TRACK_RENDER
    } else {
        TRACK_FRAME
    };
    // The compositing half, on this thread; false when the ranks agreed
    // to stop.
    let mut finish = |r: RenderedFrame| -> Result<bool> {
        if count > 1 {
            // Any rank's stop request stops every rank before this frame:
            // a sum over ranks of 0/1 (one tiny allreduce per frame).
            let mut v = [opt.stop.load(Ordering::SeqCst) as u8 as f32];
            comm::gather::allreduce_sum(comm, &mut v)?;
            if v[0] > 0.0 {
                return Ok(false);
            }
        }
        let f = r.index;
        let (frame_m, frame_moves) = (r.manifest.clone(), r.moves);
        let cost = rebalancer.as_ref().map(|rb| rb.mode().cost(&r.rendered));
        let res = finish_half(comm, r, opt.epoch, opt.trace.then_some(&mut spans))?;
        // Every rank learns every rank's cost and makes the same move.
        let next = match (rebalancer.as_mut(), cost) {
            (Some(rb), Some(cost)) => {
                let all =
                    comm::gather::allgather(comm, &cost.to_le_bytes(), &vec![8; comm.size()])?;
                let per_rank: Vec<f64> = all
                    .chunks_exact(8)
                    .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
                    .collect();
                // In process every rank thread does this same work: with
                // overlap it takes its turn with the renders.
                let _turn = opt
                    .render_token
                    .map(|t| t.lock().unwrap_or_else(|e| e.into_inner()));
                rb.observe(&frame_m, frame_moves, &per_rank)?
                    .map(|m| (rb.moves, m))
            }
            _ => None,
        };
        splits.decided(f, next);
        if let (Some(res), Some(sink)) = (res, sink.as_mut()) {
            let t0 = opt.epoch.elapsed().as_secs_f64();
            sink(f, res)?;
            let t1 = opt.epoch.elapsed().as_secs_f64();
            if opt.trace {
                spans.push(Span::stage(Stage::Write, f, TRACK_FRAME, t0, t1 - t0));
            }
        }
        Ok(true)
    };
    if track == TRACK_RENDER {
        // This thread must not spin in MPI while the render thread
        // needs the core.
        comm.wait_politely(true);
        std::thread::scope(|s| -> Result<()> {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Result<RenderedFrame>>(0);
            let splits = &splits;
            s.spawn(move || {
                let mut cur = None;
                for f in 0..count {
                    // A panic here must reach the compositing thread as an
                    // error (a scoped thread's panic would otherwise end the
                    // whole process when the scope closes).
                    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        render_frame(splits, frames, rank, f, &mut cur, pool, opt, track)
                    }))
                    .unwrap_or_else(|_| {
                        Err(DriverError::Usage(format!(
                            "rank {rank}: the render of frame {f} panicked"
                        )))
                    });
                    let failed = r.is_err();
                    // The receiver is gone when the compositing half
                    // stopped (an error or the ranks' stop): end too.
                    if tx.send(r).is_err() || failed {
                        break;
                    }
                }
            });
            let composited = (|| -> Result<()> {
                for _ in 0..count {
                    let r = rx.recv().map_err(|_| {
                        DriverError::Usage(format!("rank {rank}: the render thread ended early"))
                    })??;
                    if !finish(r)? {
                        break;
                    }
                }
                Ok(())
            })();
            // Dropping the receiver here releases a render thread waiting
            // to hand over a frame nobody will composite; closing the
            // splits one waiting for a decision.
            drop(rx);
            splits.close();
            composited
        })?;
        comm.wait_politely(false);
    } else {
        let mut cur = None;
        for f in 0..count {
            let r = render_frame(&splits, frames, rank, f, &mut cur, pool, opt, track)?;
            if !finish(r)? {
                break;
            }
            // In process the ranks share one machine and render in turn
            // (the render token) so that each render is timed alone, as on
            // its own node; without this barrier the first render of the
            // next frame shared the cores with the other ranks' compositing
            // and rank 0's write, and came out 10–15 ms (20 %) slower than
            // the same rank's other frames (skull 1024², N = 8, seen on
            // the timeline). With overlap that sharing is the point.
            if opt.render_token.is_some() && count > 1 {
                comm.barrier()?;
            }
        }
    }
    // -- every rank's spans to rank 0, once, on rank 0's clock
    let spans = if opt.trace {
        let offset = clock_offset(comm, opt.epoch)?;
        for s in &mut spans {
            s.t0 += offset;
            s.frame = frames.shown(s.frame as usize) as u32;
        }
        let bytes = bytemuck::cast_slice::<Span, u8>(&spans).to_vec();
        let max = count
            .saturating_mul(super::trace::max_spans_per_frame(comm.size()))
            .saturating_mul(std::mem::size_of::<Span>());
        comm::gather::gather(comm, bytes, &|_| max)?.map(|all| {
            all.iter()
                .map(|b| bytemuck::pod_collect_to_vec::<u8, Span>(b))
                .collect()
        })
    } else {
        None
    };
    Ok((rank == 0).then_some(Ran { spans }))
}

/// Ping-pongs with rank 0 per clock estimate (the one with the shortest
/// round trip is kept).
const CLOCK_PINGS: usize = 8;

/// Seconds to add to this rank's epoch-relative times to put them on rank
/// 0's clock: each rank times `CLOCK_PINGS` round trips to rank 0, which
/// answers with its own clock, and keeps the estimate of the shortest
/// (NTP's rule: rank 0 read its clock within that round trip, so the error
/// is at most half of it). The epochs themselves are taken as the ranks
/// leave one barrier, but a rank that is not scheduled at once (more
/// ranks than cores) starts late by milliseconds; this removes that.
fn clock_offset(comm: &dyn Communicator, epoch: Instant) -> Result<f64> {
    let now = || epoch.elapsed().as_secs_f64();
    if comm.rank() == 0 {
        for r in 1..comm.size() {
            for _ in 0..CLOCK_PINGS {
                let mut ping = [0u8; 1];
                comm.recv(r, &mut ping)?;
                comm.send(r, &now().to_le_bytes())?;
            }
        }
        return Ok(0.0);
    }
    let mut best = (f64::INFINITY, 0.0);
    for _ in 0..CLOCK_PINGS {
        let t1 = now();
        comm.send(0, &[0u8])?;
        let mut b = [0u8; 8];
        comm.recv(0, &mut b)?;
        let t2 = now();
        let root = f64::from_le_bytes(b);
        if t2 - t1 < best.0 {
            best = (t2 - t1, root - (t1 + t2) / 2.0);
        }
    }
    Ok(best.1)
}

/// A rank's current share: of which time step, under which split (its
/// plane moves), and what of that split it holds ([`share_key`]).
type Current<'f> = Option<((usize, usize, ShareKey), LoadedShare<'f>)>;

/// What a rank's share depends on in a split: its box, its member
/// lattice and its file (the rest of the manifest is the volume's).
type ShareKey = ([i64; 3], [i64; 3], [i64; 3], [i64; 3], String);

fn share_key(m: &Manifest, rank: usize) -> ShareKey {
    let e = &m.entries[rank];
    (e.box_lo, e.box_hi, e.offset, e.stride, e.file.clone())
}

/// The render half of frame f, loading the step's share first when the
/// step changes or the split moved this rank's box (the previous share is
/// dropped before: one share in memory, besides the ones a run loaded
/// before its first frame, which stay).
#[allow(clippy::too_many_arguments)] // the rank, its share and the frame
fn render_frame<'f>(
    splits: &Splits,
    frames: &'f dyn Frames,
    rank: usize,
    f: usize,
    cur: &mut Current<'f>,
    pool: &rayon::ThreadPool,
    opt: RunOptions<'_>,
    track: u32,
) -> Result<RenderedFrame> {
    let step = frames.step(f);
    let (moves, m) = splits.of(f);
    let mut load = None;
    let mut reload_s = 0.0;
    let mine = share_key(&m, rank);
    match cur {
        // The same step under a split that left this rank's box, member
        // lattice and file as they were: the share stays.
        Some(((st, mv, key), _)) if *st == step && (*mv == moves || *key == mine) => {
            *mv = moves;
        }
        _ => {
            let was = cur.as_ref().map(|c| c.0 .0);
            *cur = None;
            // In process a load is this rank's own work too (on a cluster
            // it runs on the rank's node): it takes its turn with the
            // renders, or it would slow down whichever rank is rendering.
            let turn = opt
                .render_token
                .map(|t| t.lock().unwrap_or_else(|e| e.into_inner()));
            let s = frames.share(rank, step, &m, opt.epoch)?;
            drop(turn);
            load = Some(Span::stage(Stage::Load, f, track, s.t0, s.seconds));
            // Only a move of the planes within one step is moving data; a
            // new step loads its share anyway.
            if was == Some(step) {
                reload_s = s.seconds;
            }
            *cur = Some(((step, moves, mine), s));
        }
    }
    let (_, s) = cur.as_ref().expect("a share was loaded");
    let mut r = render_half(
        (&m, moves),
        (&s.share, Some(&s.tables)),
        rank,
        (s.seconds, reload_s),
        (f, frames.spec(f)),
        opt.render_token,
        pool,
        (opt.epoch, track),
    )?;
    if let Some(l) = load {
        r.spans.insert(0, l);
    }
    Ok(r)
}

/// Runs the frames with N threads as ranks (the in-process backend):
/// rank 0 on this thread (so the sink needs not be `Send`), the others
/// on their own; the world and the threads live for the whole run.
pub fn run_local(
    m: &Manifest,
    frames: &dyn Frames,
    pool: &rayon::ThreadPool,
    opt: RunOptions<'_>,
    sink: Sink<'_>,
) -> Result<Ran> {
    let layout = m.layout()?;
    let token = Mutex::new(());
    let opt = RunOptions {
        render_token: Some(&token),
        ..opt
    };
    let mut comms = comm::local::LocalComm::world(layout.n)?.into_iter();
    let c0 = comms.next().expect("a world has rank 0");
    std::thread::scope(|s| {
        let others: Vec<_> = comms
            .map(|c| s.spawn(move || run_frames(&c, m, frames, pool, opt, None)))
            .collect();
        // Rank 0's end drops its communicator, so peers waiting on it see
        // it gone instead of hanging.
        let first = run_frames(&c0, m, frames, pool, opt, Some(sink));
        drop(c0);
        let mut results = vec![first];
        for (r, h) in others.into_iter().enumerate() {
            results.push(
                h.join().unwrap_or_else(|_| {
                    Err(DriverError::Usage(format!("rank {} panicked", r + 1)))
                }),
            );
        }
        super::root_cause(results)
    })
}
