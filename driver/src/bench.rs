//! `ivr bench composite`: compositing on its own, without rendering
//! (Garcia & Shen 2002, 3.7 and Figure 3's gather), in process or under
//! `mpirun`, with rows that line up with IceT's SimpleTiming `LOG` lines.
//!
//! Each rank gets a synthetic partial image: its Kd box of a cube (the
//! same split and pixel sets as a frame, [`FramePlan::of`]), projected
//! for a new view each frame, of which a centred rectangle covering
//! `coverage` of the box's bounding rectangle is active (a translucent
//! colour), the rest transparent, as IceT's SimpleTiming renders one box
//! per process. Then the frame's composite and gather run as in
//! [`crate::frame::run_rank`].
//!
//! Columns (IceT's first): `num processes`, `single-image strategy`,
//! `width`, `height`, `composite time` and `collect time` (the slowest
//! rank's; collect = convert + gather + rank 0's rearrange), `bytes sent`
//! (all ranks), `frame time` (slowest rank, composite + collect); then
//! ours: frame, coverage, the stages, rounds, messages, peak RSS,
//! backend, precision, and `memcpy time`: one thread copying the bytes a
//! dense f32 binary swap moves (N·W·H·16·(1 − 1/N)) between warm
//! buffers, measured in the same run before the frames, the yardstick of
//! the compositing targets.
use crate::frame::{gather, FramePlan};
use crate::{DriverError, Result};
use comm::counting::Counting;
use comm::partition::{Layout, Rect, MAX_RANKS};
use comm::pixel::Background;
use comm::sparse::Tile;
use comm::strategy::{Precision, Strategy};
use comm::Communicator;
use kernel::camera::{CameraSpec, Projection};
use std::time::Instant;

/// What `ivr bench composite` runs.
#[derive(Clone, Debug)]
pub struct CompositeBenchJob {
    /// In-process ranks (under mpirun: must equal the world size, or None).
    pub ranks: Option<usize>,
    pub width: u32,
    pub height: u32,
    /// Fraction of each rank's bounding rectangle that is active, 0..=1.
    pub coverage: f64,
    pub compositor: Strategy,
    /// Wire precision; None: the backend's default.
    pub precision: Option<Precision>,
    pub frames: usize,
}

/// The cube the synthetic boxes split (cells per edge).
const CUBE: i64 = 256;
/// Opacity of the synthetic images: translucent, as IceT's -transparent.
const ALPHA: f32 = 0.5;

/// One rank's figures of one frame, sent to rank 0 as bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Figures {
    composite_s: f64,
    convert_s: f64,
    gather_s: f64,
    rearrange_s: f64,
    bytes_sent: u64,
    messages_sent: u64,
    peak_rss_bytes: u64,
}

/// CSV header of the rows.
pub const HEADER: &str = "num processes,single-image strategy,width,height,composite time,collect time,bytes sent,frame time,frame,coverage,convert time,gather time,rearrange time,rounds,messages,peak rss bytes,backend,precision,memcpy time,cpu";

impl CompositeBenchJob {
    /// Checks the parameters (sizes, coverage, frames, memory).
    pub fn check(&self, ranks: usize) -> Result<()> {
        if ranks == 0 || ranks > MAX_RANKS {
            return Err(DriverError::Usage(format!(
                "--ranks {ranks} must be between 1 and {MAX_RANKS}"
            )));
        }
        if !(0.0..=1.0).contains(&self.coverage) {
            return Err(DriverError::Usage(format!(
                "--coverage {} must be between 0 and 1",
                self.coverage
            )));
        }
        if self.frames == 0 || self.frames > 100_000 {
            return Err(DriverError::Usage(format!(
                "--frames {} must be between 1 and 100000",
                self.frames
            )));
        }
        FramePlan::of(Layout::new(ranks, 0)?, [CUBE; 3], [1.0; 3], self.spec(0))?;
        Ok(())
    }

    fn spec(&self, frame: usize) -> CameraSpec {
        // A new view each frame (IceT rotates its boxes at random each
        // frame); deterministic, so runs compare.
        CameraSpec {
            az_deg: 30.0 + 47.0 * frame as f64,
            el_deg: 20.0 + ((13 * frame) % 50) as f64,
            projection: Projection::Ortho,
            width: self.width,
            height: self.height,
            zoom: 1.0,
            up: kernel::camera::DEFAULT_UP,
            roll_deg: 0.0,
            focal: None,
            position: None,
        }
    }

    /// The synthetic partial image of a rank for a frame.
    fn tile(&self, plan: &FramePlan, rank: usize) -> Tile {
        let px = plan.pixel_set(rank, [1.0; 3]);
        let [a0, b0, a1, b1] = px.clip;
        let (w, h) = (a1.saturating_sub(a0), b1.saturating_sub(b0));
        if w == 0 || h == 0 {
            return Tile::empty();
        }
        let rect = Rect {
            x0: a0,
            y0: b0,
            x1: a1,
            y1: b1,
        };
        let s = self.coverage.sqrt();
        let (aw, ah) = ((w as f64 * s).round() as u32, (h as f64 * s).round() as u32);
        let (ox, oy) = ((w - aw) / 2, (h - ah) / 2);
        // A colour per rank so a wrong order would show.
        let c = [
            0.2 + 0.1 * (rank % 7) as f32,
            0.5,
            0.9 - 0.1 * (rank % 5) as f32,
        ];
        let on = [c[0] * ALPHA, c[1] * ALPHA, c[2] * ALPHA, ALPHA];
        let mut t = Tile::transparent(rect);
        for y in oy..oy + ah {
            let row = (y * w) as usize;
            t.px[row + ox as usize..row + (ox + aw) as usize].fill(on);
        }
        t
    }
}

/// One thread copying `bytes` between two warm 16 MiB buffers: seconds.
fn memcpy_seconds(bytes: u64) -> f64 {
    const CHUNK: usize = 16 << 20;
    let src = vec![1u8; CHUNK];
    let mut dst = vec![0u8; CHUNK];
    dst.copy_from_slice(&src); // warm both
    let t = Instant::now();
    let mut left = bytes;
    while left > 0 {
        let n = left.min(CHUNK as u64) as usize;
        dst[..n].copy_from_slice(&src[..n]);
        std::hint::black_box(&mut dst);
        left -= n as u64;
    }
    t.elapsed().as_secs_f64()
}

/// Every frame of one rank; rank 0 returns the CSV rows.
fn bench_rank(comm: &dyn Communicator, job: &CompositeBenchJob) -> Result<Option<String>> {
    let n = comm.size();
    let precision = job
        .precision
        .unwrap_or_else(|| Precision::default_for(comm.backend()));
    let layout = Layout::new(n, 0)?;
    let rank = comm.rank();
    let cells = [CUBE; 3];
    let dense = n as u64 * job.width as u64 * job.height as u64 * 16 * (n as u64 - 1) / n as u64;
    comm.barrier()?;
    let memcpy_s = if rank == 0 {
        memcpy_seconds(dense)
    } else {
        0.0
    };
    let mut rows = String::new();
    let cpu = crate::cpu_model().replace(',', " ");
    for f in 0..job.frames {
        let plan = FramePlan::of(layout, cells, [1.0; 3], job.spec(f))?;
        let tile = job.tile(&plan, rank);
        let cplan = plan.composite_plan(rank, [1.0; 3], precision);
        let c = job.compositor.compositor();
        let rounds = c.schedule(n).rounds();
        comm.barrier()?;
        let counted = Counting::new(comm);
        let t = Instant::now();
        let done = c.composite(&counted, &cplan, tile)?;
        let composite_s = t.elapsed().as_secs_f64();
        let (msg, convert_s) = gather::convert(rank, &done, Background::BLACK);
        drop(done);
        let (tiles, gather_s, gathered) = gather::gather(comm, &plan, msg, Background::BLACK)?;
        let rearrange_s = match tiles {
            Some(t) => gather::rearrange(&plan, &t, Background::BLACK)?.1,
            None => 0.0,
        };
        let traffic = counted.traffic() + gathered;
        let mine = Figures {
            composite_s,
            convert_s,
            gather_s,
            rearrange_s,
            bytes_sent: traffic.bytes_sent,
            messages_sent: traffic.messages_sent,
            peak_rss_bytes: crate::peak_rss_bytes().unwrap_or(0),
        };
        let Some(all) = comm::gather::gather_pod(comm, mine)? else {
            continue;
        };
        let max = |g: &dyn Fn(&Figures) -> f64| all.iter().map(g).fold(0.0, f64::max);
        let collect = |x: &Figures| x.convert_s + x.gather_s + x.rearrange_s;
        rows += &format!(
            "{n},{},{},{},{:.6},{:.6},{},{:.6},{f},{},{:.6},{:.6},{:.6},{rounds},{},{},{},{},{:.6},{cpu}\n",
            c.name(),
            job.width,
            job.height,
            max(&|x| x.composite_s),
            max(&collect),
            all.iter().map(|x| x.bytes_sent).sum::<u64>(),
            max(&|x| x.composite_s + collect(x)),
            job.coverage,
            max(&|x| x.convert_s),
            max(&|x| x.gather_s),
            all[0].rearrange_s,
            all.iter().map(|x| x.messages_sent).sum::<u64>(),
            all.iter().map(|x| x.peak_rss_bytes).max().unwrap_or(0),
            comm.backend(),
            precision.name(),
            memcpy_s,
        );
    }
    Ok((rank == 0).then_some(rows))
}

/// Runs `ivr bench composite`: prints the header and one row per frame.
pub fn run_composite(job: &CompositeBenchJob) -> Result<()> {
    #[cfg(feature = "mpi")]
    if comm::mpi_backend::launched_by_mpirun() {
        let (_universe, c) = comm::mpi_backend::init()?;
        let n = c.size();
        let res = (|| {
            if job.ranks.is_some_and(|r| r != n) {
                return Err(DriverError::Usage(format!(
                    "--ranks {} does not match the {n} MPI ranks",
                    job.ranks.unwrap_or(0)
                )));
            }
            job.check(n)?;
            bench_rank(&c, job)
        })();
        return match res {
            Ok(Some(rows)) => crate::emit(&format!("{HEADER}\n{rows}")),
            Ok(None) => Ok(()),
            Err(e) => {
                eprintln!("ivr: error: rank {}: {e}", c.rank());
                c.abort(crate::EXIT_USAGE)
            }
        };
    }
    let n = job.ranks.unwrap_or(8);
    job.check(n)?;
    if n > comm::local::MAX_RANKS {
        return Err(DriverError::Usage(format!(
            "--ranks {n}: at most {} ranks run in one process (each is a thread); run more under mpirun",
            comm::local::MAX_RANKS
        )));
    }
    // Every in-process rank holds at most its whole partial image, one
    // accumulator and its messages: 3 full frames of f32 each, an upper
    // bound.
    let px = job.width as u64 * job.height as u64;
    crate::scene::check_memory(
        &format!("{n} in-process ranks' partial images"),
        px.saturating_mul(48).saturating_mul(n as u64),
    )?;
    let comms = comm::local::LocalComm::world(n)?;
    let results: Vec<Result<Option<String>>> = std::thread::scope(|s| {
        let hs: Vec<_> = comms
            .into_iter()
            .map(|c| s.spawn(move || bench_rank(&c, job)))
            .collect();
        hs.into_iter()
            .enumerate()
            .map(|(r, h)| {
                h.join()
                    .unwrap_or_else(|_| Err(DriverError::Usage(format!("rank {r} panicked"))))
            })
            .collect()
    });
    let rows = crate::frame::root_cause(results)?;
    crate::emit(&format!("{HEADER}\n{rows}"))
}
