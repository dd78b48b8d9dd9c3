//! The timeline of a run (`ivr render --trace FILE.json`): every stage of
//! every frame on every rank as a span, written as Chrome trace-event
//! JSON (opens in Perfetto and chrome://tracing).
//!
//! A rank records its own spans in seconds after its epoch. In process
//! every rank shares one epoch (one clock). Under MPI each rank takes its
//! epoch when it leaves one barrier, and at the end of the run measures
//! its offset to rank 0's clock by ping-pong (`pipeline::clock_offset`:
//! the shortest of 8 round trips, error at most half of it), so a rank
//! that left the barrier late (more ranks than cores) is still placed
//! right. The spans travel to rank 0 once, at the end of the run, as
//! plain records (bytemuck), on rank 0's clock, and rank 0 writes the one
//! file.
//!
//! Tracks: `pid` is the rank; `tid` 0 is the thread that composites,
//! gathers and writes (the only one that talks to other ranks), `tid` 1
//! the thread that loads and renders. Without overlap both halves run on
//! tid 0 one after the other; with overlap (`frame::pipeline`) the render
//! of frame k + 1 on tid 1 runs beside the compositing of frame k on tid
//! 0, which is what the timeline shows.
use bytemuck::{Pod, Zeroable};
use comm::counting::Exchange;
use serde_json::{json, Value};

/// The stages a span can be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Stage {
    Load = 0,
    Render = 1,
    Composite = 2,
    /// One exchange of compositing (nested in `composite`): its peers
    /// and bytes.
    Exchange = 3,
    Convert = 4,
    Gather = 5,
    Rearrange = 6,
    Write = 7,
}

impl Stage {
    const ALL: [Stage; 8] = [
        Stage::Load,
        Stage::Render,
        Stage::Composite,
        Stage::Exchange,
        Stage::Convert,
        Stage::Gather,
        Stage::Rearrange,
        Stage::Write,
    ];
    /// The event name in the trace.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Load => "load",
            Stage::Render => "render",
            Stage::Composite => "composite",
            Stage::Exchange => "exchange",
            Stage::Convert => "convert",
            Stage::Gather => "gather",
            Stage::Rearrange => "rearrange",
            Stage::Write => "write",
        }
    }
}

/// The thread that composites, gathers and writes.
pub const TRACK_FRAME: u32 = 0;
/// The thread that loads and renders (with overlap).
pub const TRACK_RENDER: u32 = 1;

/// One span of one rank: plain data so that a rank's spans travel to rank
/// 0 as bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Span {
    /// Start, seconds after the rank's epoch.
    pub t0: f64,
    /// Duration, seconds.
    pub dur: f64,
    /// Bytes sent (compositing stages and the gather).
    pub bytes_sent: u64,
    /// Bytes received.
    pub bytes_received: u64,
    pub frame: u32,
    /// [`Stage`] as u32.
    pub stage: u32,
    /// [`TRACK_FRAME`] or [`TRACK_RENDER`].
    pub track: u32,
    /// Peer sent to, −1 for none.
    pub to: i32,
    /// Peer received from, −1 for none.
    pub from: i32,
    pub _pad: u32,
}

impl Span {
    /// A span of a stage without peers.
    pub fn stage(stage: Stage, frame: usize, track: u32, t0: f64, dur: f64) -> Span {
        Span {
            t0,
            dur,
            frame: frame as u32,
            stage: stage as u32,
            track,
            to: -1,
            from: -1,
            ..Span::default()
        }
    }
    /// The span of one compositing exchange.
    pub fn exchange(frame: usize, track: u32, e: &Exchange) -> Span {
        Span {
            bytes_sent: e.bytes_sent,
            bytes_received: e.bytes_received,
            to: e.to.map_or(-1, |p| p as i32),
            from: e.from.map_or(-1, |p| p as i32),
            ..Span::stage(Stage::Exchange, frame, track, e.t0, e.t1 - e.t0)
        }
    }
    /// Its stage (None for a record that names none, e.g. from a bad peer).
    pub fn stage_of(&self) -> Option<Stage> {
        Stage::ALL.get(self.stage as usize).copied()
    }
    /// Its end, seconds after the epoch.
    pub fn end(&self) -> f64 {
        self.t0 + self.dur
    }
}

/// Most spans one rank records per frame: load, render, composite,
/// convert, gather, rearrange, write and one per exchange (a strategy
/// exchanges at most once per peer per round; direct send with G groups
/// sends G − 1 messages), bounded generously for the gather's size check.
pub fn max_spans_per_frame(ranks: usize) -> usize {
    16 + 4 * ranks
}

/// The Chrome trace-event document of every rank's spans (index = rank).
pub fn chrome_json(ranks: &[Vec<Span>], title: &str) -> Value {
    // The timeline starts at rank 0's epoch, or at the earliest span when
    // one began before it: under MPI a rank that left the epoch barrier
    // before rank 0 (or the offset's error of half a round trip) places
    // its first span slightly before rank 0's zero, and trace times are
    // never negative (found by tests/mpi.rs on an oversubscribed node).
    let origin = ranks.iter().flatten().map(|s| s.t0).fold(0.0, f64::min);
    let mut ev = Vec::new();
    for (r, spans) in ranks.iter().enumerate() {
        ev.push(
            json!({"name": "process_name", "ph": "M", "pid": r, "tid": 0,
            "args": {"name": format!("rank {r}")}}),
        );
        ev.push(
            json!({"name": "process_sort_index", "ph": "M", "pid": r, "tid": 0,
            "args": {"sort_index": r}}),
        );
        for (tid, name) in [
            (TRACK_FRAME, "composite+gather"),
            (TRACK_RENDER, "load+render"),
        ] {
            if spans.iter().any(|s| s.track == tid) {
                ev.push(
                    json!({"name": "thread_name", "ph": "M", "pid": r, "tid": tid,
                    "args": {"name": name}}),
                );
            }
        }
        for s in spans {
            let Some(stage) = s.stage_of() else { continue };
            let mut args = json!({"frame": s.frame});
            if matches!(stage, Stage::Exchange | Stage::Composite | Stage::Gather) {
                args["bytes_sent"] = json!(s.bytes_sent);
                args["bytes_received"] = json!(s.bytes_received);
            }
            if s.to >= 0 {
                args["to"] = json!(s.to);
            }
            if s.from >= 0 {
                args["from"] = json!(s.from);
            }
            ev.push(json!({
                "name": stage.name(),
                "cat": if stage == Stage::Exchange { "comm" } else { "stage" },
                "ph": "X",
                // Microseconds, as the format wants; fractions keep
                // sub-microsecond exchanges visible.
                "ts": (s.t0 - origin) * 1e6,
                "dur": s.dur * 1e6,
                "pid": r,
                "tid": s.track,
                "args": args,
            }));
        }
    }
    json!({
        "traceEvents": ev,
        "displayTimeUnit": "ms",
        "otherData": {"title": title, "version": env!("CARGO_PKG_VERSION")},
    })
}

/// Steady-state figures of a many-frame run, from rank 0's spans and
/// every rank's stage times: what overlap achieved.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Throughput {
    /// Median seconds between the ends of two consecutive frames on rank
    /// 0 (the steady-state frame time; the first frame is left out, it
    /// starts the pipeline).
    pub period_s: f64,
    /// Median over frames of the slowest rank's render.
    pub render_s: f64,
    /// Median over frames of the slowest rank's composite + convert +
    /// gather.
    pub composite_gather_s: f64,
    /// 1 / period.
    pub frames_per_s: f64,
    /// How much of the shorter half was hidden behind the longer one:
    /// (render + composite_gather − period) / min(render,
    /// composite_gather), clamped to 0..1.
    pub overlap: f64,
}

impl Throughput {
    /// From the seconds at which rank 0 finished each frame and the
    /// per-frame maxima of the two halves; None for fewer than 3 frames.
    pub fn new(frame_ends: &[f64], render: &[f64], comp: &[f64]) -> Option<Throughput> {
        if frame_ends.len() < 3 {
            return None;
        }
        let gaps: Vec<f64> = frame_ends.windows(2).skip(1).map(|w| w[1] - w[0]).collect();
        let (period_s, render_s, composite_gather_s) =
            (median(&gaps), median(&render[1..]), median(&comp[1..]));
        let shorter = render_s.min(composite_gather_s);
        let overlap = if shorter > 0.0 {
            ((render_s + composite_gather_s - period_s) / shorter).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Some(Throughput {
            period_s,
            render_s,
            composite_gather_s,
            frames_per_s: 1.0 / period_s.max(1e-12),
            overlap,
        })
    }
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The period is the median gap after the first frame, and the overlap
    /// how much of the shorter half the pipeline hid.
    #[test]
    fn throughput_from_frame_ends() {
        // Frames end every 0.1 s after a slow first one; render 0.1 s,
        // compositing 0.05 s: the shorter half is hidden entirely.
        let ends = [0.5, 0.6, 0.7, 0.8, 0.9];
        let t = Throughput::new(&ends, &[0.1; 5], &[0.05; 5]).unwrap();
        assert!((t.period_s - 0.1).abs() < 1e-12);
        assert!((t.frames_per_s - 10.0).abs() < 1e-9);
        assert!((t.overlap - 1.0).abs() < 1e-9);
        // Without overlap the period is the sum: nothing hidden.
        let ends = [0.5, 0.65, 0.8, 0.95];
        let t = Throughput::new(&ends, &[0.1; 4], &[0.05; 4]).unwrap();
        assert!(t.overlap.abs() < 1e-9, "{t:?}");
        assert!(Throughput::new(&[0.1, 0.2], &[0.1; 2], &[0.1; 2]).is_none());
    }

    /// A span survives the trip through bytes, and the document names
    /// every stage and track.
    #[test]
    fn spans_travel_as_bytes_and_become_events() {
        let s = vec![
            Span::stage(Stage::Render, 2, TRACK_RENDER, 0.5, 0.25),
            Span::exchange(
                2,
                TRACK_FRAME,
                &Exchange {
                    to: Some(1),
                    from: None,
                    bytes_sent: 64,
                    bytes_received: 0,
                    t0: 1.0,
                    t1: 1.5,
                },
            ),
        ];
        let bytes = bytemuck::cast_slice::<Span, u8>(&s).to_vec();
        let back: Vec<Span> = bytemuck::pod_collect_to_vec(&bytes);
        assert_eq!(back, s);
        let doc = chrome_json(&[back], "t");
        let ev = doc["traceEvents"].as_array().unwrap();
        let x: Vec<_> = ev.iter().filter(|e| e["ph"] == "X").collect();
        assert_eq!(x[0]["name"], "render");
        assert_eq!(x[0]["tid"], TRACK_RENDER);
        assert!((x[0]["ts"].as_f64().unwrap() - 5e5).abs() < 1e-6);
        assert_eq!(x[1]["name"], "exchange");
        assert_eq!(x[1]["args"]["to"], 1);
        assert_eq!(x[1]["args"]["bytes_sent"], 64);
        assert!(x[1]["args"].get("from").is_none());
        assert_eq!(x[1]["args"]["frame"], 2);
        // A span before rank 0's epoch moves the origin: every time stays
        // non-negative, and the gaps between spans are kept.
        let mut early = s.clone();
        early[0].t0 = -0.25;
        let doc = chrome_json(&[early], "t");
        let ts: Vec<f64> = doc["traceEvents"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["ph"] == "X")
            .map(|e| e["ts"].as_f64().unwrap())
            .collect();
        assert_eq!(ts[0], 0.0);
        assert!((ts[1] - 1.25e6).abs() < 1e-6, "{ts:?}");
    }
}
