//! The SIMD path: packets of 8 rays in f32x8 lanes (or 16, [`Packet`]: a
//! [`Pair`] of 8-lane registers, or one AVX-512 register) over bricked
//! storage, with per-lane early termination and empty-space skipping.
//!
//! Same scene model and sample positions as [`crate::march`] (the fast
//! scalar path it is tested against): every lane walks its own ray's
//! global sample lattice with its own counter k, from the first to the
//! last sample its [`crate::domain::Domain`] owns, so a packet never
//! wastes a lane on samples another rank owns; the packet ends when every
//! lane has left its range or terminated. Positions and cell fractions use
//! exactly the scalar path's operations (no fused multiply-add), so both
//! paths — and the ranks of a Kd split — agree on which sample is where.
//! Interpolation, the transfer-function lookup, gradients and compositing
//! use FMA where the instruction set has it (the AVX2 and AVX-512 paths
//! always; the portable path where `wide` is compiled for FMA), which is why SIMD and
//! scalar, and the instruction sets among themselves, differ by rounding
//! (`tests/simd.rs`, `SIMD_VS_SCALAR_MAX_ABS`, `ISA_MAX_ABS`).
//!
//! Per sample a packet does: position → cell → brick (one gather in the
//! brick-offset table; `bricks::SKIPPED` marks a brick empty-space
//! skipping passes over)
//! → four row gathers (x−1 … x+2 at y, y+1 and z, z+1; [`Gather::rows`],
//! one index per lane for all four) → trilinear value → the classified
//! table's two entries around it (adjacent r,g,b,a entries: one 32-byte
//! load per lane on AVX2, [`FloatLanes::rgba2`]) → opacity → if any lane is visible: colour, eight
//! more row gathers for the y and z central differences (the x difference
//! comes from the value rows), Phong, front-to-back compositing. Gradients are on the fly: the differences of the trilinear
//! field, interpolated from corner differences, which is the reference's
//! central difference of the trilinear field in fewer operations (see
//! ARCHITECTURE.md for why not a precomputed gradient volume).
//!
//! One file per instruction set, behind the traits of [`lanes`]: the
//! kernel below is written once, generic over its lanes and gathers, and
//! compiled once per instruction set inside one binary (#16):
//! [`portable`] (`wide`'s lanes, whatever the build targets, and scalar
//! loads; the reference the others are tested against), `avx2` (AVX2 +
//! FMA lanes, with hardware gathers or scalar loads), which [`render`]
//! enters only through an [`Avx2`] token made after checking the CPU, and
//! `avx512` (16 lanes in one AVX-512 register, and the AVX2 lanes
//! compiled with AVX-512's 32 registers), entered through an [`Avx512`]
//! token. `Isa::Best` does not pick AVX-512: on the one AVX-512 CPU
//! measured (AMD EPYC, Zen 4, whose 512-bit units are two 256-bit halves)
//! its 16-ray packets ran at 0.88–1.01 of AVX2's 8-ray frame over two
//! runs, its 8-ray packets at 0.96–1.19 (README, "Builds"): what it gains
//! comes with 16-ray packets, a plan's choice. `ivr tune` measures it on
//! every machine that has it.
/// `impl $tr for $t` as the intrinsic `$f` of the two registers: the
/// binary operators of the `core::arch` lanes (`avx2`, `avx512`), whose
/// modules state the safety of the `unsafe` block.
#[cfg(target_arch = "x86_64")]
macro_rules! binop {
    ($t:ident, $tr:ident, $m:ident, $f:ident) => {
        impl $tr for $t {
            type Output = $t;
            #[inline(always)]
            fn $m(self, o: $t) -> $t {
                $t(unsafe { $f(self.0, o.0) })
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
pub mod lanes;
pub mod portable;
#[cfg(target_arch = "x86_64")]
pub use avx2::Avx2;
#[cfg(target_arch = "x86_64")]
pub use avx512::Avx512;

use crate::bricks::{Blocks, BrickGeom, Bricks, Gradients, APRON_LO, SKIPPED};
use crate::march::{in_span, RaySetup, SetupConsts};
use crate::reference::{PixelSet, Scene};
use crate::shade::{Normals, AMBIENT, DIFFUSE, GRAD_EPS, SPECULAR};
use crate::{KernelError, Result, Rgba};
use lanes::{FloatLanes, IntLanes, Pair, MAX_LANES};
use wide::{f32x8, i32x8};

/// Rays per packet: one register of 8 lanes, or a [`Pair`] of registers
/// driven as 16 lanes (two dependency chains per step). Which is faster
/// depends on the CPU (`ivr tune` measures it); the pixels do not.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Packet {
    /// 8 rays, 4 columns × 2 rows on screen.
    #[default]
    Rays8,
    /// 16 rays, 4 × 4 on screen.
    Rays16,
}

impl Packet {
    /// Every variant, for the tuner and the tests.
    pub const ALL: [Packet; 2] = [Packet::Rays8, Packet::Rays16];
    /// Rays per packet.
    pub fn lanes(self) -> usize {
        match self {
            Packet::Rays8 => 8,
            Packet::Rays16 => 16,
        }
    }
    /// Footprint on screen (columns, rows): square-ish, so the rays stay
    /// close in the volume and share cache lines.
    pub fn shape(self) -> (u32, u32) {
        match self {
            Packet::Rays8 => (4, 2),
            Packet::Rays16 => (4, 4),
        }
    }
    /// Parses the command-line form: `8` or `16`.
    pub fn parse(s: &str) -> Option<Packet> {
        Packet::ALL.into_iter().find(|p| p.lanes().to_string() == s)
    }

    /// The built-in choice for `isa` on this CPU (what runs without
    /// `--packet` or a plan): 16 rays where `isa` resolves to AVX2 with
    /// scalar loads on an AMD CPU (what `Isa::Best` gives every AMD CPU
    /// with AVX2), and with AVX-512 (its register's width, as `ivr tune`
    /// times it; `Isa::Best` never picks it); else 8. On the AMD EPYC of
    /// family 25 model 1 (Zen 3), AVX2 scalar loads with 16-ray packets ran
    /// at 0.933, 0.939 and 0.926 of the 8-ray frame on the skull, hipip and
    /// the shockwave (7 rounds in turn, `scripts/compare_variants.py`,
    /// linear layout), and at 0.976, 0.939 and 0.958 in a session before;
    /// on one of model 17 (Zen 4), before the jumps over boxes of skipped
    /// blocks, at 1.024 / 0.989 / 0.913 (bricks of 16) and 1.017 / 0.908 /
    /// 0.915 (linear), and its AVX-512 registers at 16 rays 0.95–0.99 of
    /// 8 rays in AVX2 registers compiled for AVX-512 (README, "Builds").
    /// The two halves' chains (`lanes::Pair`) keep the core busy where one
    /// waits. The hardware gathers Intel CPUs get were not measured at 16
    /// rays against 8, and the portable path's pair of `f32x8` is four
    /// SSE2 registers a value (a loss measured), so both keep 8. `ivr tune`
    /// measures both widths on each machine.
    pub fn builtin(isa: Isa) -> Packet {
        match resolve(isa) {
            Ok(Isa::Avx2Loads) if crate::isa::vendor() == "AuthenticAMD" => Packet::Rays16,
            Ok(Isa::Avx512Gathers | Isa::Avx512Loads) => Packet::Rays16,
            _ => Packet::Rays8,
        }
    }
}

/// Empty-space skipping of the SIMD path. Neither kind changes a pixel
/// (the skip on/off tests compare bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Skip {
    /// Every sample of a ray's owned range is evaluated (the paper's
    /// setting).
    Off,
    /// Blocks whose value range is transparent are passed over
    /// ([`crate::bricks::Bricks::offsets`]), a lane leaving the whole box
    /// of skipped blocks around it in one jump (`brick_jump`).
    Blocks,
    /// Blocks, and inside kept blocks of 8-bit data the steps in which
    /// every live lane's cell is transparent ([`crate::cells`]).
    #[default]
    Cells,
}

impl From<bool> for Skip {
    /// `true`: all the skipping there is; `false`: none.
    fn from(on: bool) -> Skip {
        if on {
            Skip::Cells
        } else {
            Skip::Off
        }
    }
}

/// Lane gathers over integer lanes `I`, one implementation per
/// instruction set.
pub trait Gather<I: IntLanes>: Copy + Send + Sync {
    /// Name reported in stats.
    const NAME: &'static str;
    /// Little-endian u32 of `data[i..i+4]` for each lane's i.
    ///
    /// # Safety
    /// Every lane must satisfy 0 ≤ i and i + 4 ≤ data.len().
    unsafe fn bytes4(data: &[u8], idx: I) -> I;
    /// `bytes4(data, idx + off[j])` for every j: the rows of one
    /// neighbourhood, at constant offsets from one index per lane. Scalar
    /// loads take each lane's index out of its register once for all N
    /// rows instead of once per row.
    ///
    /// # Safety
    /// Every lane and every j must satisfy 0 ≤ i + off[j] and
    /// i + off[j] + 4 ≤ data.len().
    #[inline(always)]
    unsafe fn rows<const N: usize>(data: &[u8], idx: I, off: [i32; N]) -> [I; N] {
        let mut out = [idx; N];
        for j in 0..N {
            // Safety: the caller's contract, row by row.
            out[j] = unsafe { Self::bytes4(data, idx + I::splat(off[j])) };
        }
        out
    }
    /// `table[i]` per lane.
    ///
    /// # Safety
    /// Every lane must satisfy 0 ≤ i < table.len().
    unsafe fn i32s(table: &[i32], idx: I) -> I;
}

/// Which instruction set and gathers the SIMD path uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// The best this CPU has ([`chosen`]): AVX2 + FMA where present
    /// (hardware gathers on Intel, scalar loads elsewhere: measured on
    /// Zen 2, where hardware gathers were slower), else portable.
    Best,
    /// `wide`'s lanes as the build targets them, scalar loads: the
    /// reference path every build has.
    Portable,
    /// AVX2 + FMA lanes with hardware gathers (an error without AVX2).
    Avx2Gathers,
    /// AVX2 + FMA lanes with scalar loads (an error without AVX2).
    Avx2Loads,
    /// AVX-512: 16-ray packets in one register, 8-ray packets in AVX2
    /// lanes compiled with AVX-512's 32 registers; hardware gathers (an
    /// error without AVX-512 F, DQ, BW and VL).
    Avx512Gathers,
    /// AVX-512 with scalar loads.
    Avx512Loads,
}

impl Isa {
    /// Every variant, for `--version` and the tests.
    pub const ALL: [Isa; 6] = [
        Isa::Best,
        Isa::Portable,
        Isa::Avx2Gathers,
        Isa::Avx2Loads,
        Isa::Avx512Gathers,
        Isa::Avx512Loads,
    ];
    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Best => "best",
            Isa::Portable => "portable",
            Isa::Avx2Gathers => "avx2-gathers",
            Isa::Avx2Loads => "avx2-loads",
            Isa::Avx512Gathers => "avx512-gathers",
            Isa::Avx512Loads => "avx512-loads",
        }
    }
    /// Parses a command-line name.
    pub fn parse(s: &str) -> Option<Isa> {
        Isa::ALL.into_iter().find(|i| i.name() == s)
    }
}

/// What `isa` runs on this CPU: `Best` resolved, or an error naming what
/// the CPU lacks.
pub fn resolve(isa: Isa) -> Result<Isa> {
    #[cfg(target_arch = "x86_64")]
    let avx2 = Avx2::detect().is_some();
    #[cfg(not(target_arch = "x86_64"))]
    let avx2 = false;
    #[cfg(target_arch = "x86_64")]
    let avx512 = Avx512::detect().is_some();
    #[cfg(not(target_arch = "x86_64"))]
    let avx512 = false;
    match isa {
        Isa::Best if avx2 => Ok(if crate::isa::vendor() == "GenuineIntel" {
            Isa::Avx2Gathers
        } else {
            Isa::Avx2Loads
        }),
        Isa::Best => Ok(Isa::Portable),
        Isa::Avx2Gathers | Isa::Avx2Loads if !avx2 => Err(KernelError::BadParam(format!(
            "--isa {}: this CPU has no AVX2 + FMA (use portable or best)",
            isa.name()
        ))),
        Isa::Avx512Gathers | Isa::Avx512Loads if !avx512 => Err(KernelError::BadParam(format!(
            "--isa {}: this CPU has no AVX-512 F, DQ, BW and VL (use avx2-gathers, avx2-loads, portable or best)",
            isa.name()
        ))),
        other => Ok(other),
    }
}

/// The name of what `isa` runs on this CPU (stats, `--version`).
pub fn chosen(isa: Isa) -> &'static str {
    match resolve(isa) {
        Ok(Isa::Avx2Gathers) => "avx2+fma, hardware gathers",
        Ok(Isa::Avx2Loads) => "avx2+fma, scalar loads",
        Ok(Isa::Avx512Gathers) => "avx-512, hardware gathers",
        Ok(Isa::Avx512Loads) => "avx-512, scalar loads",
        Ok(_) => portable_name(),
        Err(_) => "unavailable",
    }
}

/// The portable path's name: what `wide` was compiled for (the short
/// form of `crate::isa::name`, as the README's tables print it).
fn portable_name() -> &'static str {
    match crate::isa::name() {
        "x86-64-avx512" | "x86-64-v3 (avx2+fma)" => "portable (wide: avx2+fma), scalar loads",
        "x86-64 (sse2)" => "portable (wide: sse2), scalar loads",
        _ => "portable (wide), scalar loads",
    }
}

/// Samples counted by a render.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Ray samples walked (what every path counts; skipping does not
    /// change it).
    pub samples: u64,
    /// Samples that were interpolated (not in a skipped brick, nor passed
    /// over by the transparent-cell mask).
    pub evaluated: u64,
    /// Samples of kept blocks walked without being interpolated because
    /// the mask showed every live lane's cell transparent ([`Skip::Cells`],
    /// [`crate::cells`]): each cost a position, a block lookup and a bit.
    pub cell_skipped: u64,
    /// Rays set up: the pixels of the rows' spans ([`Scene::row_spans`],
    /// [`Scene::span_rays`]; every pixel of the clip for the reference),
    /// each one slab test and owned-range search whether or not it owns a
    /// sample (#14 prices them, `RAY_COST`).
    pub rays: u64,
    /// Evaluated samples with opacity above zero: composited, and shaded
    /// when shading is on. The fast paths count them (the stats' `shaded`,
    /// which `scripts/balance_fit.py` fits); the reference, whose cost
    /// nothing models, does not.
    pub shaded: u64,
}

impl std::ops::Add for Counts {
    type Output = Counts;
    fn add(self, o: Counts) -> Counts {
        Counts {
            samples: self.samples + o.samples,
            evaluated: self.evaluated + o.evaluated,
            cell_skipped: self.cell_skipped + o.cell_skipped,
            rays: self.rays + o.rays,
            shaded: self.shaded + o.shaded,
        }
    }
}

/// What the SIMD path samples: bricks (layout 1 rank files, or a volume
/// bricked in memory) or a linear lattice seen as blocks. The kernel is
/// the same; only the block table, the row and plane strides and the
/// offset of a cell inside its block differ.
#[derive(Clone, Copy, Debug)]
pub enum Source<'a> {
    Bricks(Bricks<'a>),
    Linear(&'a Blocks<'a>),
    /// Value and precomputed gradient packed per sample (4× the memory):
    /// the measured alternative to on-the-fly gradients.
    Precomputed(&'a Gradients),
}

impl Source<'_> {
    fn geom(&self) -> BrickGeom {
        match self {
            Source::Bricks(b) => b.geom,
            Source::Linear(b) => b.geom,
            Source::Precomputed(b) => b.geom,
        }
    }
}

/// Frame constants of the SIMD path.
struct Ctx<'a> {
    data: &'a [u8],
    /// Packed value + gradient words ([`Source::Precomputed`] only).
    packed: &'a [i32],
    offsets: Vec<i32>,
    /// Per block (or brick), how far the skipped blocks around it reach
    /// ([`reach_level`]): a lane in a skipped block looks here to jump out
    /// of the whole box of skipped blocks around it at once
    /// ([`brick_jump`]).
    reach: Vec<i32>,
    /// The classified table, one r, g, b, a entry per table position
    /// ([`FloatLanes::rgba2`]); ≥ the sample width's entries.
    rgba: &'a [[f32; 4]],
    /// Table position per stored unit (16-bit samples; 8-bit values are
    /// their positions) and the last entry a lookup starts at.
    scale: f32,
    imax: i32,
    shift: [i32; 3],
    rmask: [i32; 3],
    inv_stride: [f32; 3],
    hi: [f32; 3],
    gscale: [f32; 3],
    bshift: i32,
    emask: i32,
    /// Global coordinate of block 0's lower face: origin − phase·stride
    /// ([`BrickGeom::phase`]; the origin for stored bricks). Cells are
    /// indexed from it, so a cell's index splits into block and cell in
    /// block with no further add.
    block_origin: [i32; 3],
    nbm1: [i32; 3],
    nb: [i32; 3],
    sy: i32,
    sz: i32,
    /// Offset of cell (0,0,0) of a block from the block's offset.
    c0: i32,
    /// Bounds that keep every gather inside `data` whatever the lanes
    /// compute (memory safety does not rest on the geometry being right).
    base_lo: i32,
    base_hi: i32,
    ert: f32,
    /// [`crate::cells`]: bit i set where the cell at sample index i is
    /// transparent; empty when there is no mask.
    cells: Vec<u8>,
    shading: bool,
    /// [`Normals::Cell`]: the gradient from the value's own corners.
    cell: bool,
}

impl<'a> Ctx<'a> {
    fn new(scene: &'a Scene, src: &Source<'a>, skip: Skip) -> Result<Self> {
        let skip_blocks = skip != Skip::Off;
        let d = &scene.lattice.desc;
        let g = src.geom();
        if g.desc != *d {
            return Err(KernelError::BadParam(format!(
                "samples {:?} are not the scene's lattice {:?}",
                g.desc, d
            )));
        }
        if d.stride.iter().any(|&s| s.count_ones() != 1 || s > 1 << 20) {
            return Err(KernelError::BadParam(format!(
                "the SIMD path needs power-of-two strides, got {:?} (use --path scalar)",
                d.stride
            )));
        }
        // The loads below are unchecked; these are the lengths they rely on
        // (issue #15: no safe call may reach them with a bad index). The
        // geometry's fields are public, so it is checked against the rule
        // of its constructors (`BrickGeom::new`/`blocks`, `Lattice::new`):
        // every axis at least 4 samples (so a row offset sy never exceeds a
        // plane offset sz, which the clamp to `base_hi` relies on) and the
        // brick counts the dims give.
        if d.dims.iter().any(|&n| n < 4) {
            return Err(KernelError::BadParam(format!(
                "lattice dims {:?}: the SIMD path needs at least 4 samples per axis",
                d.dims
            )));
        }
        let edges: &[usize] = match src {
            Source::Bricks(_) => &crate::bricks::EDGES,
            _ => &crate::bricks::BLOCK_EDGES,
        };
        // Stored bricks start at the lattice; blocks are shifted by less
        // than a block.
        let phase_ok = match src {
            Source::Bricks(_) => g.phase == [0; 3],
            _ => g.phase.iter().all(|&p| p < g.edge),
        };
        let nb_want = [0, 1, 2].map(|a| (d.dims[a] + g.phase[a].min(g.edge)).div_ceil(g.edge));
        if !edges.contains(&g.edge) || !phase_ok || g.nb != nb_want {
            return Err(KernelError::BadParam(format!(
                "block geometry {:?} of edge {} (phase {:?}) does not cover lattice dims {:?}",
                g.nb, g.edge, g.phase, d.dims
            )));
        }
        let voxel = d.voxel;
        let entries = voxel.table_entries();
        if scene.tf32.len() < entries {
            return Err(KernelError::BadParam(format!(
                "classified table has {} entries, the SIMD path reads {entries} for {} samples",
                scene.tf32.len(),
                voxel.name()
            )));
        }
        if voxel != crate::volume::Voxel::U8 && matches!(src, Source::Precomputed(_)) {
            return Err(KernelError::BadParam(
                "precomputed gradients hold 8-bit samples only".into(),
            ));
        }
        let alpha: Vec<f32> = scene.tf32.iter().map(|e| e[3]).collect();
        let (dy, dz) = (d.dims[0] as i32, (d.dims[0] * d.dims[1]) as i32);
        let (data, packed, offsets, sy, sz, c0): (&[u8], &[i32], _, _, _, _) = match src {
            Source::Bricks(b) => {
                let s = g.side() as i32;
                (
                    b.data,
                    &[],
                    b.offsets(&alpha, skip_blocks),
                    s,
                    s * s,
                    1 + s + s * s,
                )
            }
            Source::Linear(b) => (b.lat.data, &[], b.offsets(&alpha, skip_blocks), dy, dz, 0),
            Source::Precomputed(b) => (&[], &b.packed, b.offsets(&alpha, skip_blocks), dy, dz, 0),
        };
        // Block indices are clamped to [0, nb) per axis, so the table must
        // hold one entry per block (its min/max are public fields).
        if offsets.len() != g.count() {
            return Err(KernelError::BadParam(format!(
                "block table has {} entries for {} blocks",
                offsets.len(),
                g.count()
            )));
        }
        let reach = reach_level(&offsets, g.nb);
        // Sample indices are clamped to [base_lo, base_hi], derived from
        // this length, so any data length is safe; i32 must hold it.
        if data.len().max(packed.len()) > i32::MAX as usize {
            return Err(KernelError::BadParam(format!(
                "{} samples are more than the SIMD path's i32 indices address",
                data.len().max(packed.len())
            )));
        }
        // In samples: a u16 sample's bytes are at 2i, 2i + 1.
        let len = (data.len() / voxel.bytes()).max(packed.len()) as i32;
        let base_lo = 1 + sz;
        let base_hi = len - 3 - sy - 2 * sz;
        if base_hi < base_lo {
            return Err(KernelError::BadParam(format!(
                "lattice {:?} is too small for the SIMD path",
                d.dims
            )));
        }
        let cells = if skip == Skip::Cells && voxel == crate::volume::Voxel::U8 {
            transparent_cells(src, &g, data, sy as usize, sz as usize, &alpha, &offsets)
        } else {
            Vec::new()
        };
        Ok(Ctx {
            cells,
            data,
            packed,
            offsets,
            reach,
            rgba: &scene.tf32,
            scale: voxel.table_scale() as f32,
            imax: entries as i32 - 2,
            c0,
            base_lo,
            base_hi,
            shift: d.stride.map(|v| v.trailing_zeros() as i32),
            rmask: d.stride.map(|v| v as i32 - 1),
            inv_stride: d.stride.map(|v| 1.0 / v as f32),
            hi: scene.cells.map(|c| c as f32),
            gscale: [0, 1, 2].map(|a| {
                (1.0 / (2.0 * d.stride[a] as f64 * scene.spacing[a]) * voxel.gradient_unit()) as f32
            }),
            bshift: g.shift() as i32,
            emask: g.edge as i32 - 1,
            block_origin: [0, 1, 2].map(|a| (d.origin[a] - g.phase[a] as i64 * d.stride[a]) as i32),
            nbm1: g.nb.map(|v| v as i32 - 1),
            nb: g.nb.map(|v| v as i32),
            sy,
            sz,
            ert: scene.params.ert as f32,
            shading: scene.params.shading,
            cell: scene.params.normals == Normals::Cell,
        })
    }
}

/// `[e(0), e(1), e(2)]` with `$a` the index, written out: the kernel has
/// no closures, because a closure is a function of its own that is not
/// compiled with the AVX2 kernel's target features, and the intrinsics in
/// it would then stay calls (`avx2`).
macro_rules! each3 {
    ($a:ident => $e:expr) => {
        [
            {
                let $a = 0usize;
                $e
            },
            {
                let $a = 1usize;
                $e
            },
            {
                let $a = 2usize;
                $e
            },
        ]
    };
}

/// `[e(0), …, e(7)]`, as [`each3`].
macro_rules! each8 {
    ($a:ident => $e:expr) => {{
        let $a = 0usize;
        let mut v = [$e; 8];
        for $a in 1..8usize {
            v[$a] = $e;
        }
        v
    }};
}

#[inline(always)]
fn lerp<F: FloatLanes>(a: F, b: F, t: F) -> F {
    (b - a).mul_add(t, a)
}

/// The samples x−1 … x+2 of one row, per lane: one gathered word of four
/// bytes (8-bit samples; `hi` is unused), or two words of two
/// little-endian u16 each (`lo`: x−1, x; `hi`: x+1, x+2).
#[derive(Clone, Copy)]
struct Row<I> {
    lo: I,
    hi: I,
}

/// Sample `B` (0 … 3 for x−1 … x+2) of each lane's row, as f32.
#[inline(always)]
fn byte<const B: i32, const W16: bool, I: IntLanes>(w: Row<I>) -> I::F {
    if W16 {
        let word = if B < 2 { w.lo } else { w.hi };
        ((word >> (16 * (B & 1))) & I::splat(0xffff)).round_float()
    } else {
        ((w.lo >> (8 * B)) & I::splat(0xff)).round_float()
    }
}

/// The rows x−1 … x+2 at offsets `off` (in samples) from the sample index
/// `r0` of each lane: one gather per row for 8-bit samples, two (at byte
/// 2i and 2i + 4) for 16-bit ones.
///
/// # Safety
/// As [`Gather::rows`] for every row's samples r0 + off[j] … + 3.
#[inline(always)]
unsafe fn rows<I: IntLanes, G: Gather<I>, const W16: bool, const N: usize>(
    data: &[u8],
    r0: I,
    off: [i32; N],
) -> [Row<I>; N] {
    if W16 {
        let mut off2 = off;
        for j in 0..N {
            off2[j] = 2 * off[j];
        }
        let b = r0 + r0;
        // Safety: sample i + 3 < len samples ⇔ byte 2i + 8 ≤ 2·len.
        let (lo, hi) = unsafe { (G::rows(data, b, off2), G::rows(data, b + I::splat(4), off2)) };
        let mut out = [Row {
            lo: lo[0],
            hi: hi[0],
        }; N];
        for j in 0..N {
            out[j] = Row {
                lo: lo[j],
                hi: hi[j],
            };
        }
        out
    } else {
        // Safety: the caller's contract.
        let w = unsafe { G::rows(data, r0, off) };
        let mut out = [Row { lo: w[0], hi: w[0] }; N];
        for j in 0..N {
            out[j] = Row { lo: w[j], hi: w[j] };
        }
        out
    }
}

/// Row value at x + fx from the samples x−1 … x+2.
#[inline(always)]
fn row<const W: bool, I: IntLanes>(w: Row<I>, fx: I::F) -> I::F {
    lerp(byte::<1, W, I>(w), byte::<2, W, I>(w), fx)
}

/// The x central difference at x + fx from the samples x−1 … x+2:
/// samples x+1 − x−1 and x+2 − x, interpolated.
#[inline(always)]
fn dx<const W: bool, I: IntLanes>(w: Row<I>, fx: I::F) -> I::F {
    lerp(
        byte::<2, W, I>(w) - byte::<0, W, I>(w),
        byte::<3, W, I>(w) - byte::<1, W, I>(w),
        fx,
    )
}

/// x + fx interpolation of the difference of two rows.
#[inline(always)]
fn row_diff<const W: bool, I: IntLanes>(a: Row<I>, b: Row<I>, fx: I::F) -> I::F {
    lerp(
        byte::<1, W, I>(a) - byte::<1, W, I>(b),
        byte::<2, W, I>(a) - byte::<2, W, I>(b),
        fx,
    )
}

#[inline(always)]
fn fmask<I: IntLanes>(m: I) -> I::F {
    m.to_bits()
}

/// The transparent-cell mask of a frame ([`crate::cells`]) over the
/// cells of the blocks (or bricks) skipping keeps, or empty where there is
/// none: 16-bit samples, precomputed gradients, or a table with no
/// transparent range.
#[allow(clippy::too_many_arguments)]
fn transparent_cells(
    src: &Source,
    g: &BrickGeom,
    data: &[u8],
    sy: usize,
    sz: usize,
    alpha: &[f32],
    offsets: &[i32],
) -> Vec<u8> {
    let mut need = crate::cells::Need::new(data.len());
    match src {
        Source::Precomputed(_) => return Vec::new(),
        // A brick's cells are in its own storage, bricks one after another.
        Source::Bricks(_) => {
            let bl = g.brick_len();
            for (b, &o) in offsets.iter().enumerate() {
                if o != SKIPPED {
                    need.mark(b * bl, (b + 1) * bl);
                }
            }
        }
        // A block's cells, row by row: lattice cell x is block cell
        // x + phase (Ctx::block_origin).
        Source::Linear(_) => {
            let d = g.desc.dims;
            let e = g.edge;
            let range = |b: usize, a: usize| {
                (b * e).saturating_sub(g.phase[a]).min(d[a])..((b + 1) * e - g.phase[a]).min(d[a])
            };
            // Per row of blocks, the x ranges of its runs of kept blocks,
            // marked in each row of cells the blocks span.
            let mut runs: Vec<std::ops::Range<usize>> = Vec::new();
            for bz in 0..g.nb[2] {
                for by in 0..g.nb[1] {
                    runs.clear();
                    for bx in 0..g.nb[0] {
                        if offsets[g.index([bx, by, bz])] == SKIPPED {
                            continue;
                        }
                        let xs = range(bx, 0);
                        match runs.last_mut() {
                            Some(r) if r.end == xs.start => r.end = xs.end,
                            _ => runs.push(xs),
                        }
                    }
                    if runs.is_empty() {
                        continue;
                    }
                    for z in range(bz, 2) {
                        for y in range(by, 1) {
                            let r = y * sy + z * sz;
                            for xs in &runs {
                                need.mark(r + xs.start, r + xs.end);
                            }
                        }
                    }
                }
            }
        }
    }
    crate::cells::transparent_cells(data, sy, sz, alpha, &need).unwrap_or_default()
}

/// The largest cube radius a skipped block's jump takes, in blocks
/// ([`reach_level`]): 4 blocks on each side (a cube of 72 cells at blocks
/// of 8). Measured on the skull 1024², hipip and shockwave 512² (AMD
/// EPYC Zen 3, CPU clocks, median of 5 in turn): 4 against 8 0.988, 0.994
/// and 0.998 of the frame, 2 against 4 1.003, 1.036 and 0.951: within
/// this VM's noise, and the table's erosion costs one pass per unit of
/// radius every frame.
pub const REACH_MAX: i32 = 4;
/// [`Ctx::reach`]: the radius in the low bits …
const REACH_MASK: i32 = 0xff;
/// … and this bit where the block's aligned 2×2×2 coarse block is all
/// skipped: a lane whose cube is only its own block (radius 0) takes the
/// coarse block's faces then.
const REACH_PAIR: i32 = 0x100;

/// For every block of a table of `nb` blocks ([`Ctx::reach`]): for a
/// skipped block, the radius r ≤ [`REACH_MAX`] of the cube of blocks
/// around it, within distance r along every axis (clipped to the grid),
/// that are all skipped (the Chebyshev distance to the nearest kept block
/// less one), and [`REACH_PAIR`] where its aligned coarse block is all
/// skipped; 0 for a kept block (never read: only lanes in skipped blocks
/// jump). The radius by repeated erosion: a block reaches r + 1 where
/// each of its (up to) 26 neighbours reaches r. This generalises the
/// coarse level of 2×2×2 blocks the kernel had before (the pair bit):
/// against it, skull 1024² 0.930, hipip 0.985, shockwave 0.993 of the
/// frame (AMD EPYC Zen 3, CPU clocks, median of 7 in turn), the cube
/// alone without the pair bit 0.936, 1.068 and 1.015 (at a radius of up
/// to 8, wall clock, median of 5).
fn reach_level(offsets: &[i32], nb: [usize; 3]) -> Vec<i32> {
    let mut r: Vec<i32> = offsets
        .iter()
        .map(|&o| if o == SKIPPED { REACH_MAX } else { -1 })
        .collect();
    let (mut cur, mut tmp) = (vec![0; r.len()], vec![0; r.len()]);
    for _ in 0..REACH_MAX {
        // The minimum over the 3×3×3 neighbours, one axis at a time
        // (clipped to the grid), then + 1 where the block is skipped.
        cur.copy_from_slice(&r);
        for a in 0..3 {
            let st = [1, nb[0], nb[0] * nb[1]][a];
            let mut i = 0;
            for z in 0..nb[2] {
                for y in 0..nb[1] {
                    for x in 0..nb[0] {
                        let c = [x, y, z][a];
                        let mut m = cur[i];
                        if c > 0 {
                            m = m.min(cur[i - st]);
                        }
                        if c + 1 < nb[a] {
                            m = m.min(cur[i + st]);
                        }
                        tmp[i] = m;
                        i += 1;
                    }
                }
            }
            std::mem::swap(&mut cur, &mut tmp);
        }
        let mut moved = false;
        for (ri, &m) in r.iter_mut().zip(&cur) {
            let v = if *ri < 0 { -1 } else { (m + 1).min(*ri) };
            moved |= v != *ri;
            *ri = v;
        }
        if !moved {
            break;
        }
    }
    // The pair bit: the block's coarse block (blocks 2c, 2c + 1 along each
    // axis, one at an odd count's end) is all skipped.
    let cnb = nb.map(|n| n.div_ceil(2));
    let mut pair = vec![true; cnb[0] * cnb[1] * cnb[2]];
    for pass in 0..2 {
        let mut i = 0;
        for z in 0..nb[2] {
            for y in 0..nb[1] {
                for x in 0..nb[0] {
                    let ci = x / 2 + cnb[0] * (y / 2 + cnb[1] * (z / 2));
                    if pass == 0 {
                        pair[ci] &= r[i] >= 0;
                    } else {
                        r[i] = if r[i] < 0 {
                            0
                        } else if pair[ci] {
                            r[i] | REACH_PAIR
                        } else {
                            r[i]
                        };
                    }
                    i += 1;
                }
            }
        }
    }
    r
}

/// Samples a lane may advance from sample `k` in a skipped brick `b`
/// without missing a sample of a kept one. The lane leaves a box of
/// skipped blocks around `b` ([`reach_level`], its entry `e`): the cube
/// of radius r where r ≥ 1, else the aligned coarse block where that is
/// all skipped, else the brick itself. From the distance d to the box's
/// exit face in samples, the first sample past the exit is k + ⌈d⌉ in
/// exact arithmetic; positions are rounded, so that jump is taken only
/// where sample k + ⌈d⌉ − 1, located by the step's own arithmetic
/// ([`locate`]), is still in the box: positions are monotone along each
/// axis and the box is one, so every sample between is in it too, and the
/// lane lands on the first sample past the box in one step (#16: one step
/// per box instead of two). Where that check fails (rounding put the
/// distance off by a sample or more; instrumented runs of the README's
/// benchmark scenes never saw it) the lane steps one sample, which skips
/// nothing. So skipping never passes over a sample a kept brick owns
/// without the check having located the last sample it passes in the box
/// (the skip on/off tests check identical bytes, and `tests/simd.rs`
/// counts the evaluated samples against each sample's own block). The
/// jump it replaced, d less a margin of one sample, trusted the rounding
/// to stay below a sample, which rays nearly parallel to a face far from
/// the origin need not.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn brick_jump<F: FloatLanes<I = I>, I: IntLanes<F = F>, const UNIT: bool>(
    c: &Ctx,
    b: &[I; 3],
    e: I,
    k: I,
    ray: &Ray<F>,
    pos: &[F; 3],
    inv_dk: &[F; 3],
) -> I {
    let gd = &ray.gd;
    let r = e & I::splat(REACH_MASK);
    let pair = (e & I::splat(REACH_PAIR)).cmp_eq(I::splat(REACH_PAIR)) & r.cmp_eq(I::splat(0));
    // The box in blocks along each axis, [blo, bhi).
    let blo = each3!(a => pair.blend(b[a] & I::splat(!1), b[a] - r));
    let bhi = each3!(a => pair.blend((b[a] & I::splat(!1)) + I::splat(2), b[a] + r + I::splat(1)));
    let mut m = F::splat(16_777_216.0);
    for a in 0..3 {
        // Block j spans global [o + j·E·stride, o + (j+1)·E·stride), o the
        // block origin (the lattice's, less the phase); a box that takes
        // the first or last block extends to ∓∞ (clamped positions).
        let span = (c.emask + 1) << c.shift[a];
        let lo = (blo[a] * span + I::splat(c.block_origin[a])).round_float();
        let hi = (bhi[a] * span + I::splat(c.block_origin[a])).round_float();
        let first = blo[a].cmp_lt(I::splat(1));
        let last = bhi[a].cmp_gt(I::splat(c.nbm1[a]));
        let lo = fmask(first).blend(F::splat(f32::NEG_INFINITY), lo);
        let hi = fmask(last).blend(F::splat(f32::INFINITY), hi);
        let bound = gd[a].cmp_gt(F::splat(0.0)).blend(hi, lo);
        let d = (bound - pos[a]) * inv_dk[a];
        // Parallel rays never leave through this axis.
        let d = gd[a]
            .cmp_eq(F::splat(0.0))
            .blend(F::splat(f32::INFINITY), d);
        m = m.min(d);
    }
    let m = m.max(F::splat(0.0));
    // ⌈m⌉ = −⌊−m⌋, at least 1.
    let exact = (F::splat(0.0) - (F::splat(0.0) - m).floor())
        .fast_trunc_int()
        .max(I::splat(1));
    let (_, n, _) = locate::<F, I, UNIT>(c, k + exact - I::splat(1), ray);
    let last = block_of(c, &n);
    let mut outside = I::splat(0);
    for a in 0..3 {
        outside = outside | last[a].cmp_lt(blo[a]) | last[a].cmp_gt(bhi[a] - I::splat(1));
    }
    outside.blend(I::splat(1), exact)
}

/// A packet's rays: sample k of a lane is at g0 + (k + ½)·step·gd.
struct Ray<F> {
    g0: [F; 3],
    gd: [F; 3],
    step: F,
}

/// Where sample `k` of each lane is: its global position, its cell (in
/// the blocks' frame, [`Ctx::block_origin`]) and the fractions in the
/// cell. The scalar path's expression, operation for operation
/// (`RaySamplesF32::pos`), so ownership agrees; the step and the jump
/// over a skipped brick ([`brick_jump`]) both locate samples with it.
#[inline(always)]
fn locate<F: FloatLanes<I = I>, I: IntLanes<F = F>, const UNIT: bool>(
    c: &Ctx,
    k: I,
    ray: &Ray<F>,
) -> ([F; 3], [I; 3], [F; 3]) {
    let s = (k.round_float() + F::splat(0.5)) * ray.step;
    let mut n = [I::splat(0); 3];
    let mut f = [F::splat(0.0); 3];
    let mut pos = [F::splat(0.0); 3];
    for a in 0..3 {
        pos[a] = ray.g0[a] + s * ray.gd[a];
        let p = pos[a].max(F::splat(0.0)).min(F::splat(c.hi[a]));
        let fl = p.floor();
        let gf = p - fl;
        // Relative to block 0's lower face (the lattice's origin less
        // the phase, a multiple of the stride), so n is the cell's
        // index in the blocks' frame and the remainder below is the
        // lattice's.
        let d = fl.fast_trunc_int() - I::splat(c.block_origin[a]);
        if UNIT {
            n[a] = d;
            f[a] = gf;
        } else {
            // locate_f32: n = d div stride, f = (d mod stride + gf)/stride.
            n[a] = d >> c.shift[a];
            let r = d & I::splat(c.rmask[a]);
            f[a] = (r.round_float() + gf) * F::splat(c.inv_stride[a]);
        }
    }
    (pos, n, f)
}

/// The block (or brick) of each lane's cell `n`, clamped to the table.
#[inline(always)]
fn block_of<I: IntLanes>(c: &Ctx, n: &[I; 3]) -> [I; 3] {
    each3!(a => (n[a] >> c.bshift)
        .max(I::splat(0))
        .min(I::splat(c.nbm1[a])))
}

/// Trilinear interpolation of 8 corner values (x fastest), the same
/// operation order as the row-based path.
#[inline(always)]
fn tri8<F: FloatLanes>(v: [F; 8], f: &[F; 3]) -> F {
    lerp(
        lerp(lerp(v[0], v[1], f[0]), lerp(v[2], v[3], f[0]), f[1]),
        lerp(lerp(v[4], v[5], f[0]), lerp(v[6], v[7], f[0]), f[1]),
        f[2],
    )
}

/// The derivative of the trilinear interpolant of 8 corner values (x
/// fastest) in their cell, in one-sample differences ([`Normals::Cell`];
/// the operations of `march::cell_gradient`, with FMA lerps): x from
/// the four x edges, y and z from the x-interpolated rows.
#[inline(always)]
fn cell_grad<F: FloatLanes>(v: [F; 8], f: &[F; 3]) -> [F; 3] {
    let (x00, x10) = (lerp(v[0], v[1], f[0]), lerp(v[2], v[3], f[0]));
    let (x01, x11) = (lerp(v[4], v[5], f[0]), lerp(v[6], v[7], f[0]));
    [
        lerp(
            lerp(v[1] - v[0], v[3] - v[2], f[1]),
            lerp(v[5] - v[4], v[7] - v[6], f[1]),
            f[2],
        ),
        lerp(x10 - x00, x11 - x01, f[2]),
        lerp(x01 - x00, x11 - x10, f[1]),
    ]
}

/// Marches one packet. `UNIT` is true when every stride is 1 (whole
/// volumes, i = 0), which drops the lattice arithmetic; `PRE` reads
/// precomputed gradients; `W16` 16-bit samples.
#[inline(always)]
fn march_packet<F, I, G, const UNIT: bool, const PRE: bool, const W16: bool>(
    c: &Ctx,
    rays: &[Option<RaySetup>],
) -> ([Rgba; MAX_LANES], Counts)
where
    F: FloatLanes<I = I>,
    I: IntLanes<F = F>,
    G: Gather<I>,
{
    // -- lane setup: inactive lanes sit at the origin with k = k1 = 0.
    debug_assert_eq!(rays.len(), F::N);
    let mut g0 = [[0f32; MAX_LANES]; 3];
    let mut gd = [[0f32; MAX_LANES]; 3];
    let mut eye = [[0f32; MAX_LANES]; 3];
    let (mut step, mut k, mut k1, mut k0) = (
        [0f32; MAX_LANES],
        [0i32; MAX_LANES],
        [0i32; MAX_LANES],
        0i64,
    );
    for (l, r) in rays.iter().take(F::N).enumerate() {
        if let Some(r) = r {
            for a in 0..3 {
                g0[a][l] = r.rs.g0[a];
                gd[a][l] = r.rs.gd[a];
                eye[a][l] = r.to_eye[a];
            }
            step[l] = r.rs.step;
            k[l] = r.k0 as i32;
            k1[l] = r.k1 as i32;
            k0 += r.k0 as i64;
        }
    }
    let g0 = each3!(a => F::from_slice(&g0[a]));
    let gd = each3!(a => F::from_slice(&gd[a]));
    let eye = each3!(a => F::from_slice(&eye[a]));
    let step = F::from_slice(&step);
    // Samples per unit of global coordinate along each axis (±inf when
    // the ray is parallel to the axis).
    let inv_dk = each3!(a => F::splat(1.0) / (step * gd[a]));
    let ray = Ray { g0, gd, step };
    let k1 = I::from_slice(&k1);
    let mut k = I::from_slice(&k);
    let mut active = k.cmp_lt(k1);
    let mut acc = [F::splat(0.0); 4];
    let (mut evaluated, mut cell_skipped, mut shaded) = (0u64, 0u64, 0u64);
    let (zero, one) = (F::splat(0.0), F::splat(1.0));
    let ert = F::splat(c.ert);
    let c0 = c.c0;
    let (sy, sz) = (c.sy, c.sz);
    let eps2 = F::splat((GRAD_EPS * GRAD_EPS) as f32);
    let (amb, dif, spc) = (
        F::splat(AMBIENT as f32),
        F::splat(DIFFUSE as f32),
        F::splat(SPECULAR as f32),
    );
    debug_assert_eq!(APRON_LO, 1);
    let (mut prev_bidx, mut prev_off) = (I::splat(-1), I::splat(0));
    // Whether the last step that evaluated found a visible lane: then the
    // packet is in matter, and the next step is evaluated without asking
    // the mask first (its answer changes no pixel, only what a step costs).
    let mut in_matter = false;
    while active.any() {
        // -- position, cell, brick (offset table, SKIPPED = skipped).
        let (pos, n, f) = locate::<F, I, UNIT>(c, k, &ray);
        let b = block_of(c, &n);
        let bidx = b[0] + (b[1] + b[2] * c.nb[1]) * c.nb[0];
        // Consecutive samples mostly stay in their block (16-64 cells):
        // gather the table only when some lane moved to another block.
        if !bidx.cmp_eq(prev_bidx).all() {
            // Safety: each b[a] is clamped to [0, nb[a]), so bidx < count,
            // and Ctx::new checked the table has count entries.
            prev_off = unsafe { G::i32s(&c.offsets, bidx) };
            prev_bidx = bidx;
        }
        let off = prev_off;
        let live = active & off.cmp_gt(I::splat(SKIPPED));
        let live_bits = live.move_mask();
        // Lanes in skipped bricks jump out of the box of skipped blocks
        // around them.
        let mut adv = active & I::splat(1);
        let empty = active & !live;
        if empty.any() {
            // Safety: bidx < count = reach.len() (as for the offsets).
            let e = unsafe { G::i32s(&c.reach, bidx) };
            adv = empty.blend(
                brick_jump::<F, I, UNIT>(c, &b, e, k, &ray, &pos, &inv_dk),
                adv,
            );
        }
        if live_bits != 0 {
            let em = I::splat(c.emask);
            let local = (n[0] & em) + (n[1] & em) * sy + (n[2] & em) * sz;
            // Dead lanes read a valid cell; the clamp is a no-op for live
            // lanes (their cell is inside the padded lattice or brick).
            let base = live
                .blend(off + local + I::splat(c0), I::splat(c.base_lo))
                .max(I::splat(c.base_lo))
                .min(I::splat(c.base_hi));
            if !in_matter && !c.cells.is_empty() {
                // Bit `base` of the mask: byte base/8, bit base mod 8.
                // Safety: 0 ≤ base ≤ base_hi < len samples, and the mask
                // holds len/8 bytes and 4 more.
                let w = unsafe { G::bytes4(&c.cells, base >> 3) };
                let clear = (w.shr_each(base & I::splat(7)) & I::splat(1)).cmp_eq(I::splat(0));
                if !(live & clear).any() {
                    cell_skipped += live_bits.count_ones() as u64;
                    k = (k + adv).min(k1);
                    active &= k.cmp_lt(k1);
                    continue;
                }
            }
            evaluated += live_bits.count_ones() as u64;
            // Safety (all gathers below): the lowest sample read is
            // base − 1 − sz ≥ 0 and the highest base + 2 + sy + 2·sz
            // < the data's length in samples, by the clamp above (for
            // 16-bit samples the bytes are 2i and 2i + 1 of those).
            let r0 = base - I::splat(1);
            // PRE: the 8 corners' packed words (value + gradient); else
            // the 4 rows x−1 … x+2 at (y, y+1) × (z, z+1).
            let mut corners = [I::splat(0); 8];
            let z4 = Row {
                lo: I::splat(0),
                hi: I::splat(0),
            };
            let (mut w00, mut w10, mut w01, mut w11) = (z4, z4, z4, z4);
            let v = if PRE {
                let offs = [0, 1, sy, sy + 1, sz, sz + 1, sy + sz, sy + sz + 1];
                // Safety: base + sy + sz + 1 < packed.len() by the clamp.
                corners = each8!(o => unsafe { G::i32s(c.packed, base + I::splat(offs[o])) });
                tri8(each8!(o => (corners[o] & I::splat(0xff)).round_float()), &f)
            } else {
                // Safety: base is clamped to [base_lo, base_hi] (above) and
                // r0 = base − 1; Ctx::new sets base_lo = 1 + sz and base_hi =
                // len − 3 − sy − 2sz from this data's length, so every row
                // read here, r0 … r0 + sy + sz + 3, lies in [0, len).
                [w00, w10, w01, w11] =
                    unsafe { rows::<I, G, W16, 4>(c.data, r0, [0, sy, sz, sy + sz]) };
                let v = lerp(
                    lerp(row::<W16, I>(w00, f[0]), row::<W16, I>(w10, f[0]), f[1]),
                    lerp(row::<W16, I>(w01, f[0]), row::<W16, I>(w11, f[0]), f[1]),
                    f[2],
                );
                // Table position (8-bit values are theirs).
                if W16 {
                    v * F::splat(c.scale)
                } else {
                    v
                }
            };
            // -- classify: linear lookup, as the scalar path.
            let i0 = v.fast_trunc_int().max(I::splat(0)).min(I::splat(c.imax));
            let t = v - i0.round_float();
            // Safety: 0 ≤ i0 ≤ imax = entries − 2, so i0 + 1 < entries,
            // and Ctx::new checked the table holds that many.
            let [e0, e1] = unsafe { F::rgba2(c.rgba, i0) };
            let alpha = lerp(e0[3], e1[3], t);
            let take = live & alpha.cmp_gt(zero).to_bits();
            in_matter = take.any();
            if in_matter {
                shaded += take.move_mask().count_ones() as u64;
                let mut col = each3!(ch => lerp(e0[ch], e1[ch], t));
                if c.shading {
                    let (gx, gy, gz) = if c.cell {
                        // The cell's 8 corners: the value bytes of the
                        // packed words, or samples x, x+1 of the 4 rows.
                        let v8 = if PRE {
                            each8!(o => (corners[o] & I::splat(0xff)).round_float())
                        } else {
                            let r = [w00, w10, w01, w11];
                            each8!(o => if o & 1 == 0 {
                                byte::<1, W16, I>(r[o / 2])
                            } else {
                                byte::<2, W16, I>(r[o / 2])
                            })
                        };
                        let two = F::splat(2.0);
                        let [gx, gy, gz] = cell_grad(v8, &f);
                        (gx * two, gy * two, gz * two)
                    } else if PRE {
                        // Signed bytes 1..3, stored halved.
                        let [gx, gy, gz] = each3!(a => {
                            let k = a as i32 + 1;
                            tri8(
                                each8!(o => ((corners[o] << (24 - 8 * k)) >> 24_i32)
                                    .round_float()
                                    * F::splat(2.0)),
                                &f,
                            )
                        });
                        (gx, gy, gz)
                    } else {
                        // Safety: the gradient rows reach r0 − sz at least
                        // (sy ≤ sz) and r0 + 2sz + sy + 3 at most, inside
                        // [base_lo − 1 − sz, base_hi + 2 + sy + 2sz] ⊂ [0, len)
                        // by the bounds Ctx::new derives from the length.
                        let [wm0, wm1, wp0, wp1, zm0, zm1, zp0, zp1] = unsafe {
                            rows::<I, G, W16, 8>(
                                c.data,
                                r0,
                                [
                                    -sy,
                                    sz - sy,
                                    2 * sy,
                                    2 * sy + sz,
                                    -sz,
                                    sy - sz,
                                    2 * sz,
                                    sy + 2 * sz,
                                ],
                            )
                        };
                        // x: samples x+1 − x−1 and x+2 − x from the value rows.
                        let gx = lerp(
                            lerp(dx::<W16, I>(w00, f[0]), dx::<W16, I>(w10, f[0]), f[1]),
                            lerp(dx::<W16, I>(w01, f[0]), dx::<W16, I>(w11, f[0]), f[1]),
                            f[2],
                        );
                        let rd = row_diff::<W16, I>;
                        let gy = lerp(
                            lerp(rd(w10, wm0, f[0]), rd(wp0, w00, f[0]), f[1]),
                            lerp(rd(w11, wm1, f[0]), rd(wp1, w01, f[0]), f[1]),
                            f[2],
                        );
                        let gz = lerp(
                            lerp(rd(w01, zm0, f[0]), rd(w11, zm1, f[0]), f[1]),
                            lerp(rd(zp0, w00, f[0]), rd(zp1, w10, f[0]), f[1]),
                            f[2],
                        );
                        (gx, gy, gz)
                    };
                    let g = [
                        gx * F::splat(c.gscale[0]),
                        gy * F::splat(c.gscale[1]),
                        gz * F::splat(c.gscale[2]),
                    ];
                    // -- Phong, as shade::phong_f32.
                    let len2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
                    let flat = len2.cmp_lt(eps2);
                    let ndl = ((g[0] * eye[0] + g[1] * eye[1] + g[2] * eye[2]) / len2.sqrt()).abs();
                    let n2 = ndl * ndl;
                    let n4 = n2 * n2;
                    let n8 = n4 * n4;
                    let factor = flat.blend(amb + dif, dif.mul_add(ndl, amb));
                    let spec = flat.blend(zero, spc * (n8 * n2));
                    for cc in &mut col {
                        *cc = cc.mul_add(factor, alpha * spec);
                    }
                }
                // -- composite front to back; terminate per lane.
                let w = one - acc[3];
                let tm = fmask(take);
                for ch in 0..3 {
                    acc[ch] = tm.blend(w.mul_add(col[ch], acc[ch]), acc[ch]);
                }
                acc[3] = tm.blend(w.mul_add(alpha, acc[3]), acc[3]);
                let done = take & acc[3].cmp_ge(ert).to_bits();
                k = (k + adv).min(k1);
                active = active & !done & k.cmp_lt(k1);
                continue;
            }
        }
        k = (k + adv).min(k1);
        active &= k.cmp_lt(k1);
    }
    let mut kk = [0i32; MAX_LANES];
    k.write(&mut kk);
    let samples = rays
        .iter()
        .take(F::N)
        .zip(kk)
        .filter(|(r, _)| r.is_some())
        .map(|(_, kf)| kf as i64)
        .sum::<i64>()
        - k0;
    let mut accs = [[0f32; MAX_LANES]; 4];
    for ch in 0..4 {
        acc[ch].write(&mut accs[ch]);
    }
    let mut out = [[0f32; 4]; MAX_LANES];
    for (l, o) in out.iter_mut().enumerate().take(F::N) {
        *o = [accs[0][l], accs[1][l], accs[2][l], accs[3][l]];
    }
    (
        out,
        Counts {
            samples: samples as u64,
            evaluated,
            cell_skipped,
            rays: 0,
            shaded,
        },
    )
}

/// Renders a pixel set with the SIMD path on the instruction set `isa`
/// resolves to on this CPU ([`resolve`]), in packets of `packet` rays.
/// `skip` says which empty-space skipping runs ([`Skip`]; `true` is
/// all of it; it changes no pixel, see [`Bricks::offsets`] and
/// [`crate::cells`]). The tile loop is [`crate::march::for_each_tile`];
/// inside a tile, rays go in packets of [`Packet::shape`]. Deterministic
/// for any thread count, and the same pixels for either packet.
pub fn render(
    scene: &Scene,
    src: &Source,
    skip: impl Into<Skip>,
    isa: Isa,
    packet: Packet,
    pixels: &PixelSet,
    out: &mut [Rgba],
) -> Result<Counts> {
    assert_eq!(out.len(), pixels.len());
    let isa = resolve(isa)?;
    if pixels.pw == 0 || pixels.ph == 0 {
        return Ok(Counts::default());
    }
    let (culled, spans) = scene.cull(pixels);
    let ctx = Ctx::new(scene, src, skip.into())?;
    let unit = scene.lattice.desc.stride == [1; 3];
    let pre = matches!(src, Source::Precomputed(_));
    let w16 = scene.lattice.desc.voxel == crate::volume::Voxel::U16;
    let job = Job {
        scene,
        ctx: &ctx,
        lattice: (unit, pre, w16),
        pixels: (&culled, &spans),
    };
    let shape = packet.shape();
    let wide = packet == Packet::Rays16;
    #[cfg(target_arch = "x86_64")]
    if let Some(t) = Avx2::detect() {
        use avx2::{Gathers, F as AF, I as AI};
        use portable::Loads;
        match (isa, wide) {
            (Isa::Avx2Gathers, false) => {
                return Ok(job.run(TokenKernel::<Avx2, Gathers, AF, AI>::new(t), shape, out))
            }
            (Isa::Avx2Gathers, true) => {
                return Ok(job.run(
                    TokenKernel::<Avx2, Gathers, Pair<AF>, Pair<AI>>::new(t),
                    shape,
                    out,
                ))
            }
            (Isa::Avx2Loads, false) => {
                return Ok(job.run(TokenKernel::<Avx2, Loads, AF, AI>::new(t), shape, out))
            }
            (Isa::Avx2Loads, true) => {
                return Ok(job.run(
                    TokenKernel::<Avx2, Loads, Pair<AF>, Pair<AI>>::new(t),
                    shape,
                    out,
                ))
            }
            _ => {}
        }
    }
    #[cfg(target_arch = "x86_64")]
    if let Some(t) = Avx512::detect() {
        use avx2::{Gathers as G8, F as AF, I as AI};
        use avx512::{Gathers as G16, F as ZF, I as ZI};
        use portable::Loads;
        match (isa, wide) {
            (Isa::Avx512Gathers, false) => {
                return Ok(job.run(TokenKernel::<Avx512, G8, AF, AI>::new(t), shape, out))
            }
            (Isa::Avx512Gathers, true) => {
                return Ok(job.run(TokenKernel::<Avx512, G16, ZF, ZI>::new(t), shape, out))
            }
            (Isa::Avx512Loads, false) => {
                return Ok(job.run(TokenKernel::<Avx512, Loads, AF, AI>::new(t), shape, out))
            }
            (Isa::Avx512Loads, true) => {
                return Ok(job.run(TokenKernel::<Avx512, Loads, ZF, ZI>::new(t), shape, out))
            }
            _ => {}
        }
    }
    // Only the portable path is left: an instruction set `resolve` let
    // through but whose token is missing must not run it silently.
    if isa != Isa::Portable {
        return Err(KernelError::BadParam(format!(
            "--isa {}: not available on this CPU",
            isa.name()
        )));
    }
    Ok(if wide {
        job.run(
            PortableKernel::<Pair<f32x8>, Pair<i32x8>>::new(),
            shape,
            out,
        )
    } else {
        job.run(PortableKernel::<f32x8, i32x8>::new(), shape, out)
    })
}

/// One instantiation of the kernel: lanes, gathers and the target
/// features it was compiled with.
trait Kernel: Copy + Send + Sync {
    /// Rays per packet (its lanes).
    const N: usize;
    fn march<const UNIT: bool, const PRE: bool, const W16: bool>(
        self,
        c: &Ctx,
        rays: &[Option<RaySetup>],
    ) -> ([Rgba; MAX_LANES], Counts);
}

/// `wide`'s lanes (`F`, `I`: one register of 8, or a [`Pair`]) as the
/// build targets them, scalar loads.
struct PortableKernel<F, I>(std::marker::PhantomData<(F, I)>);

impl<F, I> PortableKernel<F, I> {
    fn new() -> Self {
        PortableKernel(std::marker::PhantomData)
    }
}

// Copy without bounds on the lane types (a derive would ask for them).
impl<F, I> Clone for PortableKernel<F, I> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<F, I> Copy for PortableKernel<F, I> {}

impl<F, I> Kernel for PortableKernel<F, I>
where
    F: FloatLanes<I = I> + Send + Sync,
    I: IntLanes<F = F> + Send + Sync,
    portable::Loads: Gather<I>,
{
    const N: usize = F::N;
    #[inline]
    fn march<const UNIT: bool, const PRE: bool, const W16: bool>(
        self,
        c: &Ctx,
        rays: &[Option<RaySetup>],
    ) -> ([Rgba; MAX_LANES], Counts) {
        march_packet::<F, I, portable::Loads, UNIT, PRE, W16>(c, rays)
    }
}

/// A CPU token that runs the kernel compiled for its instruction set
/// ([`Avx2`], [`Avx512`], each implementing it in its own file): made
/// only after checking the CPU.
#[cfg(target_arch = "x86_64")]
trait Token: Copy + Send + Sync {
    fn march<F, I, G, const UNIT: bool, const PRE: bool, const W16: bool>(
        self,
        c: &Ctx,
        rays: &[Option<RaySetup>],
    ) -> ([Rgba; MAX_LANES], Counts)
    where
        F: FloatLanes<I = I>,
        I: IntLanes<F = F>,
        G: Gather<I>;
}

/// The lanes `F`, `I` (one register, or a [`Pair`]) with gathers `G` of
/// the instruction set whose token `T` is, entered through the token.
#[cfg(target_arch = "x86_64")]
struct TokenKernel<T, G, F, I>(T, std::marker::PhantomData<(G, F, I)>);

#[cfg(target_arch = "x86_64")]
impl<T, G, F, I> TokenKernel<T, G, F, I> {
    fn new(t: T) -> Self {
        TokenKernel(t, std::marker::PhantomData)
    }
}

#[cfg(target_arch = "x86_64")]
impl<T: Copy, G, F, I> Clone for TokenKernel<T, G, F, I> {
    fn clone(&self) -> Self {
        *self
    }
}
#[cfg(target_arch = "x86_64")]
impl<T: Copy, G, F, I> Copy for TokenKernel<T, G, F, I> {}

#[cfg(target_arch = "x86_64")]
impl<T, G, F, I> Kernel for TokenKernel<T, G, F, I>
where
    T: Token,
    F: FloatLanes<I = I> + Send + Sync,
    I: IntLanes<F = F> + Send + Sync,
    G: Gather<I>,
{
    const N: usize = F::N;
    #[inline]
    fn march<const UNIT: bool, const PRE: bool, const W16: bool>(
        self,
        c: &Ctx,
        rays: &[Option<RaySetup>],
    ) -> ([Rgba; MAX_LANES], Counts) {
        self.0.march::<F, I, G, UNIT, PRE, W16>(c, rays)
    }
}

/// What one call of [`render`] renders.
struct Job<'a> {
    scene: &'a Scene<'a>,
    ctx: &'a Ctx<'a>,
    /// Unit strides, precomputed gradients, 16-bit samples.
    lattice: (bool, bool, bool),
    /// The culled pixel set and its rows' spans ([`Scene::cull`]).
    pixels: (&'a PixelSet, &'a [[u32; 2]]),
}

impl Job<'_> {
    /// The tile loop for the lattice kind of this frame, in packets of
    /// `shape` (as many rays as `k`'s lanes).
    fn run<K: Kernel>(&self, k: K, shape: (u32, u32), out: &mut [Rgba]) -> Counts {
        // A packet of another size would drop rays or leave lanes unset.
        assert_eq!((shape.0 * shape.1) as usize, K::N, "packet shape and lanes");
        let (scene, ctx, pixels) = (self.scene, self.ctx, self.pixels);
        // Precomputed gradients are 8-bit only (Ctx::new).
        match self.lattice {
            (true, false, false) => tiles(scene, ctx, pixels, out, shape, |c, r| {
                k.march::<true, false, false>(c, r)
            }),
            (false, false, false) => tiles(scene, ctx, pixels, out, shape, |c, r| {
                k.march::<false, false, false>(c, r)
            }),
            (true, false, true) => tiles(scene, ctx, pixels, out, shape, |c, r| {
                k.march::<true, false, true>(c, r)
            }),
            (false, false, true) => tiles(scene, ctx, pixels, out, shape, |c, r| {
                k.march::<false, false, true>(c, r)
            }),
            (true, true, _) => tiles(scene, ctx, pixels, out, shape, |c, r| {
                k.march::<true, true, false>(c, r)
            }),
            (false, true, _) => tiles(scene, ctx, pixels, out, shape, |c, r| {
                k.march::<false, true, false>(c, r)
            }),
        }
    }
}

fn tiles(
    scene: &Scene,
    ctx: &Ctx,
    (pixels, spans): (&PixelSet, &[[u32; 2]]),
    out: &mut [Rgba],
    (pw_, ph_): (u32, u32),
    march: impl Fn(&Ctx, &[Option<RaySetup>]) -> ([Rgba; MAX_LANES], Counts) + Sync,
) -> Counts {
    let pw = pixels.pw as usize;
    let n = (pw_ * ph_) as usize;
    let setup = SetupConsts::new(scene);
    crate::march::for_each_tile(pixels, out, |rows, by0, [x0, y0, x1, y1]| {
        let mut counts = Counts::default();
        for b in (y0..y1).step_by(ph_ as usize) {
            for a in (x0..x1).step_by(pw_ as usize) {
                let mut rays = [None; MAX_LANES];
                let mut at = [usize::MAX; MAX_LANES];
                for l in 0..n as u32 {
                    let (pa, pb) = (a + l % pw_, b + l / pw_);
                    // A ray outside its row's span meets nothing owned.
                    if pa < x1 && pb < y1 && in_span(spans, pa, pb) {
                        let (i, j) = pixels.screen(pa, pb);
                        rays[l as usize] = setup.setup(scene, i, j);
                        counts.rays += 1;
                        at[l as usize] = (pb - by0) as usize * pw + pa as usize;
                    }
                }
                if rays[..n].iter().any(|r| r.is_some()) {
                    let (c, k) = march(ctx, &rays[..n]);
                    for l in 0..n {
                        if rays[l].is_some() {
                            rows[at[l]] = c[l];
                        }
                    }
                    counts = counts + k;
                }
            }
        }
        counts
    })
}

#[cfg(test)]
mod tests {
    use super::{reach_level, REACH_MASK, REACH_MAX, REACH_PAIR};
    use crate::bricks::SKIPPED;

    /// The reach of every skipped block equals the brute-force Chebyshev
    /// distance to the nearest kept block less one (capped), and its pair
    /// bit is set exactly where every block of its aligned coarse block
    /// (2 along each axis, 1 at an odd count's end) is skipped; on a grid
    /// of odd and even counts with kept blocks at the corners, the faces
    /// and inside, a negative offset among them (a first block shifted
    /// below the lattice by its phase is kept).
    #[test]
    fn reach_is_the_distance_to_the_nearest_kept_block() {
        // The reaches seen, after checking every block of the grid.
        fn check(
            nb: [usize; 3],
            kept: &[(usize, usize, usize)],
        ) -> std::collections::BTreeSet<i32> {
            let at = |x: usize, y: usize, z: usize| x + nb[0] * (y + nb[1] * z);
            let mut off = vec![SKIPPED; nb[0] * nb[1] * nb[2]];
            for (n, &(x, y, z)) in kept.iter().enumerate() {
                off[at(x, y, z)] = if n == 1 { -3 } else { 7 * n as i32 };
            }
            let r = reach_level(&off, nb);
            let mut seen = std::collections::BTreeSet::new();
            for z in 0..nb[2] {
                for y in 0..nb[1] {
                    for x in 0..nb[0] {
                        let e = r[at(x, y, z)];
                        let d = kept
                            .iter()
                            .map(|&(a, b, c)| {
                                (x as i32 - a as i32)
                                    .abs()
                                    .max((y as i32 - b as i32).abs())
                                    .max((z as i32 - c as i32).abs())
                            })
                            .min()
                            .unwrap_or(i32::MAX);
                        if d == 0 {
                            assert_eq!(e, 0, "{nb:?}: kept block {x},{y},{z}");
                            continue;
                        }
                        assert_eq!(
                            e & REACH_MASK,
                            (d - 1).min(REACH_MAX),
                            "{nb:?}: block {x},{y},{z}"
                        );
                        let pair_kept = kept
                            .iter()
                            .any(|&(a, b, c)| (a / 2, b / 2, c / 2) == (x / 2, y / 2, z / 2));
                        assert_eq!(
                            e & REACH_PAIR != 0,
                            !pair_kept,
                            "{nb:?}: pair bit of {x},{y},{z}"
                        );
                        seen.insert(e & REACH_MASK);
                    }
                }
            }
            seen
        }
        assert_eq!(check([13, 4, 40], &[]), [REACH_MAX].into());
        let kept = [(0, 0, 0), (12, 3, 21), (6, 2, 10), (3, 0, 20), (12, 1, 1)];
        // Next to a kept block, and every radius up to the cap.
        let seen = check([13, 4, 40], &kept);
        assert_eq!(seen.len(), REACH_MAX as usize + 1, "{seen:?}");
        // Axes of one and two blocks, an odd count of 7.
        check([2, 1, 7], &[(1, 0, 3), (0, 0, 6)]);
        check([1, 2, 7], &[(0, 1, 0)]);
    }
}
