//! Per-rank figures of one frame: one plain-data struct that travels to
//! rank 0 as its bytes (bytemuck), so adding a figure is adding a field.
use crate::Result;
use bytemuck::{Pod, Zeroable};
use comm::Communicator;

/// What one rank measured in one frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RankFigures {
    /// Seconds to get the share: map the rank file, or read, prefilter and
    /// interleave it from the input (`load::share`).
    pub load_s: f64,
    /// Seconds this frame spent loading a new share because the Kd planes
    /// moved (`--rebalance`: what moving data between ranks costs).
    pub reload_s: f64,
    pub render_s: f64,
    /// Seconds before the render (`raycast::Rendered::setup_seconds`).
    pub setup_s: f64,
    /// The pool's workers' CPU seconds during the render, shared among
    /// them (`kernel::cpu_clock`): the render's time without the time its
    /// workers were not running.
    pub render_cpu_s: f64,
    pub composite_s: f64,
    pub convert_s: f64,
    pub gather_s: f64,
    /// Bytes and messages this rank sent while compositing and gathering
    /// (counted by `comm::counting`, not by the strategies).
    pub bytes_sent: u64,
    pub messages_sent: u64,
    pub resident_voxels: u64,
    /// Ray samples walked.
    pub samples: u64,
    /// Samples interpolated (the rest were in skipped blocks).
    pub evaluated: u64,
    pub partial_pixels: u64,
    /// Rays the kernel set up (`kernel::simd::Counts::rays`): the partial
    /// image's pixels inside the outline of the rank's box (every pixel
    /// of the clip with the reference path).
    pub rays: u64,
    /// Evaluated samples with opacity above zero (`Counts::shaded`).
    pub shaded: u64,
    /// Samples of kept blocks the transparent-cell mask passed over
    /// (`Counts::cell_skipped`).
    pub cell_skipped: u64,
    /// Bytes held for the samples in the layout the kernel read.
    pub resident_bytes: u64,
    /// Peak resident set of this rank's process so far (VmHWM; in process
    /// every rank reports the one shared process), 0 where unknown.
    pub peak_rss_bytes: u64,
}

/// Sends every rank's figures to rank 0; rank 0 gets them all, in rank
/// order, the others None.
pub fn to_root(comm: &dyn Communicator, mine: RankFigures) -> Result<Option<Vec<RankFigures>>> {
    Ok(comm::gather::gather_pod(comm, mine)?)
}
