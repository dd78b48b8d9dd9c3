//! Sparse partial images (Garcia & Shen 2002, 3.7, after Ma et al. 1994's
//! bounding rectangles and IceT's run-length encoded sparse images).
//!
//! A rank's partial image is a [`Tile`]: the pixels of one rectangle of
//! the partial image (the projection of the rank's box, clipped to its
//! pixel set), everything outside it transparent. A rank therefore holds
//! memory in proportion to the pixels it can touch, not to the frame.
//!
//! On the wire a piece of a tile is run-length encoded: runs of active
//! pixels (any channel non-zero) with the count of transparent pixels
//! before each, so transparent pixels cost 8 bytes a run and no blending.
//! Skipping them is exact: `over` with a transparent pixel (all channels
//! +0.0) returns the other pixel bit for bit.
//!
//! # Wire format (little-endian u32 unless said)
//! ```text
//! header  frame x0 y0 x1 y1   the rectangle the runs walk, row-major
//!         tight x0 y0 x1 y1   bounding rectangle of the active pixels
//!         runs, 0, active pixels (u64)
//! runs    (skip, count, count pixels at Precision::bytes_per_pixel)…
//! ```
//! A run never crosses a row of the frame; `skip` counts from the end of
//! the previous run in row-major order.
use crate::partition::Rect;
use crate::pixel::Rgba;
use crate::{CommError, Result};
use wide::f32x4;

/// Bytes of the header.
pub const HEADER: usize = 48;
/// Bytes of a run's (skip, count) pair.
pub const RUN: usize = 8;

/// A partial image: the pixels of `rect` (partial-image coordinates),
/// row-major, premultiplied RGBA; every pixel outside `rect` is
/// transparent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tile {
    pub rect: Rect,
    pub px: Vec<Rgba>,
}

impl Tile {
    /// A tile with no pixels.
    pub fn empty() -> Tile {
        Tile {
            rect: Rect::EMPTY,
            px: Vec::new(),
        }
    }
    /// A transparent tile over `rect`.
    pub fn transparent(rect: Rect) -> Tile {
        Tile {
            rect,
            px: vec![[0.0; 4]; rect.area()],
        }
    }
    /// The pixels of one row of `rect` between columns x0..x1 (inside).
    fn row(&self, y: u32, x0: u32, x1: u32) -> &[Rgba] {
        let w = self.rect.w() as usize;
        let at = (y - self.rect.y0) as usize * w + (x0 - self.rect.x0) as usize;
        &self.px[at..at + (x1 - x0) as usize]
    }
    fn row_mut(&mut self, y: u32, x0: u32, n: usize) -> &mut [Rgba] {
        let w = self.rect.w() as usize;
        let at = (y - self.rect.y0) as usize * w + (x0 - self.rect.x0) as usize;
        &mut self.px[at..at + n]
    }
    /// The pixel at partial coordinates (x, y): transparent outside.
    pub fn at(&self, x: u32, y: u32) -> Rgba {
        let r = self.rect;
        if x < r.x0 || x >= r.x1 || y < r.y0 || y >= r.y1 {
            return [0.0; 4];
        }
        self.px[((y - r.y0) * r.w() + (x - r.x0)) as usize]
    }
}

#[inline(always)]
fn is_clear(p: &Rgba) -> bool {
    bytemuck::cast::<Rgba, u128>(*p) == 0
}

/// Largest message a piece can need: every other pixel of every row
/// active (the most runs), plus the header. Receivers refuse longer
/// messages before receiving them (MPI probes the size first; in process
/// the message is checked before it is parsed).
pub fn max_bytes(piece: Rect, precision: Precision) -> usize {
    if piece.is_empty() {
        return HEADER;
    }
    let runs = piece.w().div_ceil(2) as usize * piece.h() as usize;
    HEADER + runs * RUN + piece.area() * precision.bytes_per_pixel()
}

fn put_rect(out: &mut [u8], r: Rect) {
    for (k, v) in [r.x0, r.y0, r.x1, r.y1].into_iter().enumerate() {
        out[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
}

fn get_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn get_rect(b: &[u8], at: usize) -> Rect {
    Rect {
        x0: get_u32(b, at),
        y0: get_u32(b, at + 4),
        x1: get_u32(b, at + 8),
        y1: get_u32(b, at + 12),
    }
}

/// Encodes the part of `tile` inside `piece` into `out` (cleared first):
/// the one pass over the pixels a send makes, writing only active ones.
pub fn encode(tile: &Tile, piece: Rect, precision: Precision, out: &mut Vec<u8>) {
    out.clear();
    let frame = tile.rect.intersect(&piece);
    // Room for the largest message the frame can need, so a message is
    // never reallocated while it is written.
    out.reserve(max_bytes(frame, precision));
    out.resize(HEADER, 0);
    let (mut skip, mut runs, mut active) = (0u32, 0u32, 0u64);
    let mut tight = Rect::EMPTY;
    for y in frame.y0..frame.y1 {
        let row = tile.row(y, frame.x0, frame.x1);
        let w = row.len();
        let mut x = 0;
        while x < w {
            let z = row[x..].iter().position(|p| !is_clear(p)).unwrap_or(w - x);
            skip += z as u32;
            x += z;
            if x == w {
                break;
            }
            let n = row[x..].iter().position(is_clear).unwrap_or(w - x);
            out.extend_from_slice(&skip.to_le_bytes());
            out.extend_from_slice(&(n as u32).to_le_bytes());
            put_run(&row[x..x + n], precision, out);
            let x0 = frame.x0 + x as u32;
            tight = tight.union(&Rect {
                x0,
                y0: y,
                x1: x0 + n as u32,
                y1: y + 1,
            });
            runs += 1;
            active += n as u64;
            skip = 0;
            x += n;
        }
    }
    put_rect(&mut out[0..16], frame);
    put_rect(&mut out[16..32], tight);
    out[32..36].copy_from_slice(&runs.to_le_bytes());
    out[40..48].copy_from_slice(&active.to_le_bytes());
}

/// Appends a run of pixels as they travel: f32 as one copy of their
/// bytes, quantized ones channel by channel into space reserved once.
fn put_run(run: &[Rgba], precision: Precision, out: &mut Vec<u8>) {
    if precision == Precision::F32 {
        out.extend_from_slice(bytemuck::cast_slice(run));
        return;
    }
    let at = out.len();
    out.resize(at + run.len() * precision.bytes_per_pixel(), 0);
    // One loop per precision, so each is compiled for its constant width.
    match precision {
        Precision::U8 => {
            for (o, p) in out[at..].chunks_exact_mut(4).zip(run) {
                Precision::U8.write(p, o);
            }
        }
        _ => {
            for (o, p) in out[at..].chunks_exact_mut(8).zip(run) {
                Precision::U16.write(p, o);
            }
        }
    }
}

/// A received message, its header checked against the piece it is for.
pub struct Message<'a> {
    bytes: &'a [u8],
    precision: Precision,
    /// The rectangle the runs walk.
    pub frame: Rect,
    /// Bounding rectangle of the active pixels (inside `frame`).
    pub tight: Rect,
    /// Runs and active pixels.
    pub runs: u32,
    pub active: u64,
}

fn malformed(what: String) -> CommError {
    CommError::Malformed(what)
}

impl<'a> Message<'a> {
    /// Reads and checks the header: the frame must lie inside `piece`,
    /// the tight rectangle inside the frame, and the length must be what
    /// the header's counts make it.
    pub fn parse(bytes: &'a [u8], precision: Precision, piece: Rect) -> Result<Message<'a>> {
        if bytes.len() < HEADER {
            return Err(malformed(format!(
                "sparse image of {} bytes is shorter than its {HEADER}-byte header",
                bytes.len()
            )));
        }
        let (frame, tight) = (get_rect(bytes, 0), get_rect(bytes, 16));
        let runs = get_u32(bytes, 32);
        let active = u64::from_le_bytes(bytes[40..48].try_into().expect("8 bytes"));
        let sane = |r: Rect| r.is_empty() || (r.x0 < r.x1 && r.y0 < r.y1);
        if !sane(frame) || !piece.contains(&frame) || !sane(tight) || !frame.contains(&tight) {
            return Err(malformed(format!(
                "sparse image frame {frame:?} / bounds {tight:?} outside its piece {piece:?}"
            )));
        }
        let want = (runs as u64 * RUN as u64)
            .checked_add(active.saturating_mul(precision.bytes_per_pixel() as u64))
            .and_then(|v| v.checked_add(HEADER as u64));
        // Every run holds at least one pixel, and no frame holds more
        // active pixels than it has.
        if want != Some(bytes.len() as u64)
            || (runs as u64) > active
            || (runs == 0) != (active == 0)
            || active > frame.area() as u64
        {
            return Err(malformed(format!(
                "sparse image of {} bytes declares {runs} runs and {active} pixels ({} bytes)",
                bytes.len(),
                want.map_or("too many".into(), |w| w.to_string())
            )));
        }
        Ok(Message {
            bytes,
            precision,
            frame,
            tight,
            runs,
            active,
        })
    }

    /// Blends the message *behind* `acc` (acc = acc over message), run by
    /// run; transparent pixels are skipped. `acc.rect` must hold `tight`.
    pub fn blend_under(&self, acc: &mut Tile) -> Result<()> {
        if self.runs == 0 {
            return Ok(());
        }
        if !acc.rect.contains(&self.tight) {
            return Err(malformed(format!(
                "sparse image bounds {:?} outside the accumulator {:?}",
                self.tight, acc.rect
            )));
        }
        let w = self.frame.w() as u64;
        let area = self.frame.area() as u64;
        let bpp = self.precision.bytes_per_pixel();
        let (mut at, mut idx, mut seen) = (HEADER, 0u64, 0u64);
        for _ in 0..self.runs {
            if at + RUN > self.bytes.len() {
                return Err(malformed(format!(
                    "sparse image ends inside a run header at byte {at}"
                )));
            }
            let skip = get_u32(self.bytes, at) as u64;
            let n = get_u32(self.bytes, at + 4) as u64;
            at += RUN;
            idx += skip;
            let (row, col) = (idx / w.max(1), idx % w.max(1));
            if n == 0 || idx + n > area || col + n > w {
                return Err(malformed(format!(
                    "sparse image run of {n} pixels at {idx} leaves its {}×{} frame or its row",
                    self.frame.w(),
                    self.frame.h()
                )));
            }
            let (x, y) = (self.frame.x0 + col as u32, self.frame.y0 + row as u32);
            if x < self.tight.x0
                || x + n as u32 > self.tight.x1
                || y < self.tight.y0
                || y >= self.tight.y1
            {
                return Err(malformed(format!(
                    "sparse image run at ({x}, {y}) outside its declared bounds {:?}",
                    self.tight
                )));
            }
            seen += n;
            let end = at + n as usize * bpp;
            if seen > self.active || end > self.bytes.len() {
                return Err(malformed(format!(
                    "sparse image runs hold more than its {} declared pixels",
                    self.active
                )));
            }
            under_wire(
                acc.row_mut(y, x, n as usize),
                &self.bytes[at..end],
                self.precision,
            );
            at = end;
            idx += n;
        }
        if seen != self.active || at != self.bytes.len() {
            return Err(malformed(format!(
                "sparse image runs hold {seen} of its {} declared pixels",
                self.active
            )));
        }
        Ok(())
    }
}

/// acc = acc over p, four channels at once: the premultiplied `over` of
/// [`crate::pixel::over`] with the same operations in the same order, so
/// the result is the same to the bit.
#[inline(always)]
fn under(acc: &mut Rgba, p: f32x4) {
    let a = f32x4::from(*acc);
    let t = f32x4::splat(1.0 - acc[3]);
    *acc = (a + t * p).to_array();
}

/// A run of wire pixels behind `acc`.
fn under_wire(acc: &mut [Rgba], src: &[u8], precision: Precision) {
    match precision {
        Precision::F32 => {
            for (a, c) in acc.iter_mut().zip(src.chunks_exact(16)) {
                under(a, f32x4::from(bytemuck::pod_read_unaligned::<Rgba>(c)));
            }
        }
        Precision::U16 => {
            let s = f32x4::from(WIRE_RANGE) / 65535.0;
            for (a, c) in acc.iter_mut().zip(src.chunks_exact(8)) {
                let q = [0, 1, 2, 3].map(|k| u16::from_le_bytes([c[2 * k], c[2 * k + 1]]) as f32);
                under(a, f32x4::from(q) * s);
            }
        }
        Precision::U8 => {
            let s = f32x4::from(WIRE_RANGE) / 255.0;
            for (a, c) in acc.iter_mut().zip(src.chunks_exact(4)) {
                under(
                    a,
                    f32x4::from([c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32]) * s,
                );
            }
        }
    }
}

/// Blends the part of `tile` inside `piece` behind `acc` (acc = acc over
/// tile), skipping transparent pixels. `acc.rect` must hold that part.
pub fn blend_tile_under(tile: &Tile, piece: Rect, acc: &mut Tile) {
    let r = tile.rect.intersect(&piece);
    debug_assert!(acc.rect.contains(&r));
    for y in r.y0..r.y1 {
        let src = tile.row(y, r.x0, r.x1);
        let dst = acc.row_mut(y, r.x0, src.len());
        for (a, p) in dst.iter_mut().zip(src) {
            if !is_clear(p) {
                under(a, f32x4::from(*p));
            }
        }
    }
}

/// The bounding rectangle of the active pixels of `tile` inside `piece`.
pub fn active_bounds(tile: &Tile, piece: Rect) -> Rect {
    let r = tile.rect.intersect(&piece);
    let mut b = Rect::EMPTY;
    for y in r.y0..r.y1 {
        let row = tile.row(y, r.x0, r.x1);
        if let Some(first) = row.iter().position(|p| !is_clear(p)) {
            let last = row.iter().rposition(|p| !is_clear(p)).unwrap_or(first);
            b = b.union(&Rect {
                x0: r.x0 + first as u32,
                y0: y,
                x1: r.x0 + last as u32 + 1,
                y1: y + 1,
            });
        }
    }
    b
}

/// The range a quantized wire covers, per channel: premultiplied colour
/// up to 1.25, opacity up to 1. Colour can exceed opacity, and 1: a
/// specular highlight adds light that opacity does not scale (the
/// kernel's Phong model, ambient 0.2 + diffuse 0.7 + specular 0.2,
/// reaches 1.1·α), and clamping it to 1 before it was blended behind a
/// translucent front changed a highlight pixel by 5 levels (hipip, N = 8,
/// 512², u16 and u8). A wider range costs u8 precision: with 2, u8 was off
/// by 3 levels where 1.25 gives 2 (hipip, shockwave, skull, N = 8).
pub const WIRE_RANGE: Rgba = [1.25, 1.25, 1.25, 1.0];

/// Precision of partial-image pixels on the wire. Compositing itself is
/// always f32; `U16` and `U8` quantize each premultiplied channel before
/// sending (round to nearest) and trade bytes moved for image error (the
/// paper sent 8-bit RGBA; the study measures all three).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Precision {
    #[default]
    F32,
    U16,
    U8,
}

impl Precision {
    /// Every precision, finest first.
    pub const ALL: [Precision; 3] = [Precision::F32, Precision::U16, Precision::U8];
    /// The default of a backend ("local" or "mpi"): in process no byte
    /// travels, so quantizing is pure cost and f32 is faster (and exact);
    /// under MPI u8 moves a quarter of the bytes and composites faster
    /// even over shared memory (`ivr bench composite`, README
    /// "Compositing"), for at most 2 levels of the final image (the study).
    pub fn default_for(backend: &str) -> Precision {
        if backend == "local" {
            Precision::F32
        } else {
            Precision::U8
        }
    }
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::U16 => "u16",
            Precision::U8 => "u8",
        }
    }
    /// Parses f32|u16|u8.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
    /// Bytes per RGBA pixel on the wire.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Precision::F32 => 16,
            Precision::U16 => 8,
            Precision::U8 => 4,
        }
    }
    /// Writes one pixel as it travels into `out` (exactly
    /// [`Precision::bytes_per_pixel`] bytes): F32 its bytes, unchanged;
    /// U16 and U8 each channel clamped to [0, `WIRE_RANGE`], scaled and
    /// rounded half up, four at once.
    #[inline(always)]
    pub fn write(self, p: &Rgba, out: &mut [u8]) {
        use wide::f32x4;
        let range = f32x4::from(WIRE_RANGE);
        let q = |scale: f32| {
            (f32x4::from(*p).fast_max(f32x4::ZERO).fast_min(range) * (f32x4::splat(scale) / range)
                + 0.5)
                .fast_trunc_int()
                .to_array()
        };
        match self {
            Precision::F32 => out.copy_from_slice(bytemuck::bytes_of(p)),
            Precision::U16 => {
                for (o, v) in out.chunks_exact_mut(2).zip(q(65535.0)) {
                    o.copy_from_slice(&(v as u16).to_le_bytes());
                }
            }
            Precision::U8 => {
                let v = q(255.0);
                out.copy_from_slice(&[v[0] as u8, v[1] as u8, v[2] as u8, v[3] as u8]);
            }
        }
    }
}
