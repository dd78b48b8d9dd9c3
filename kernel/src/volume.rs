//! Volumes and lattices.
//!
//! Scene model: voxel (i,j,k) of a volume with dims X,Y,Z sits at world point
//! (i,j,k)·spacing (vertex-centred, as VTK's image data); the volume box is
//! [0,X−1]×[0,Y−1]×[0,Z−1]·spacing. Outside the box the field is extended by
//! clamping indices to the edge (edge replication), so trilinear
//! interpolation and central differences are defined everywhere.
//!
//! A [`Lattice`] is what renderers sample: stored samples that sit at global
//! voxel indices `origin + n·stride` (per axis). The whole volume is the
//! lattice with stride 1; a rank's interleaved subvolume (Garcia & Shen 2002,
//! 3.4) has stride 2^b along the axes it interleaves and keeps its samples at
//! their original positions (3.6, "volume samples must be rendered at their
//! original positions"). Every lattice stores [`PAD_LO`] sample below and
//! [`PAD_HI`] samples above the cells it may be asked about, so the kernel
//! never clamps or bounds-checks in its hot loop.
use crate::{KernelError, Result};

/// Stored samples below the first cell a lattice serves: one for the
/// central-difference gradient at the cell's lower corner.
pub const PAD_LO: i64 = 1;
/// Stored samples above the last cell: one for the cell's upper corner and
/// one for the central difference there.
pub const PAD_HI: i64 = 2;

/// Largest accepted edge of a volume (a 65536³ u8 volume is 256 TiB:
/// anything bigger is a typo in `--dims`).
pub const MAX_DIM: usize = 65536;

/// Entries of the classified table for 16-bit voxels: 16 per 8-bit level
/// plus one (4081), so entry 16·k sits exactly at 8-bit level k (a u16
/// voxel 257·k) and a table resampled from an 8-bit one keeps its knots
/// (the u8 and u16 images of the same 8-bit data then differ only by the
/// opacity correction between knots, `tests/simd.rs`). Linear lookup
/// between entries sampled at their positions: a transfer-function
/// feature narrower than an entry, 1/4080 of the value range (about 1
/// unit of a 4000-unit CT range), can fall between two entries and
/// vanish; 65 536 entries would cost 1 MiB of table per frame for no
/// feature a CT transfer function has.
pub const TABLE_ENTRIES_U16: usize = 4081;

/// How many bits a stored sample has: 8 where they are enough, 16 where 8
/// would lose the scene (u16, i16 or f32 input spanning more than 256
/// levels; `source::RawFile::with_voxel`). A u16 sample is stored little
/// endian; the full range 0..65535 is the input's value range, as 0..255 is
/// for u8.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Voxel {
    #[default]
    U8,
    U16,
}

impl Voxel {
    /// Every width, for the tests.
    pub const ALL: [Voxel; 2] = [Voxel::U8, Voxel::U16];
    /// Bytes per stored sample.
    #[inline(always)]
    pub const fn bytes(self) -> usize {
        match self {
            Voxel::U8 => 1,
            Voxel::U16 => 2,
        }
    }
    /// The largest stored value (the top of the value range).
    #[inline(always)]
    pub const fn max(self) -> u32 {
        match self {
            Voxel::U8 => 255,
            Voxel::U16 => 65535,
        }
    }
    /// The command-line and stats name.
    pub fn name(self) -> &'static str {
        match self {
            Voxel::U8 => "u8",
            Voxel::U16 => "u16",
        }
    }
    /// Parses `u8` or `u16`.
    pub fn parse(s: &str) -> Option<Voxel> {
        Voxel::ALL.into_iter().find(|v| v.name() == s)
    }
    /// Entries of the classified table: one per 8-bit value, or
    /// [`TABLE_ENTRIES_U16`].
    pub const fn table_entries(self) -> usize {
        match self {
            Voxel::U8 => 256,
            Voxel::U16 => TABLE_ENTRIES_U16,
        }
    }
    /// Table position per stored unit: (entries − 1) / max, exactly 1 for
    /// u8 (so 8-bit renders keep their bits).
    pub fn table_scale(self) -> f64 {
        (self.table_entries() - 1) as f64 / self.max() as f64
    }
    /// Gradients are shaded in 8-bit units whatever the width (the
    /// flat-gradient threshold `shade::GRAD_EPS` keeps its meaning): a
    /// stored difference times 255 / max, exactly 1 for u8.
    pub fn gradient_unit(self) -> f64 {
        255.0 / self.max() as f64
    }
    /// Stored sample `i` (in samples, not bytes) of `data`.
    #[inline(always)]
    pub fn read(self, data: &[u8], i: usize) -> u32 {
        match self {
            Voxel::U8 => data[i] as u32,
            Voxel::U16 => u16::from_le_bytes([data[2 * i], data[2 * i + 1]]) as u32,
        }
    }
    /// Appends one sample (`v` ≤ [`Voxel::max`]).
    #[inline(always)]
    pub fn push(self, out: &mut Vec<u8>, v: u32) {
        match self {
            Voxel::U8 => out.push(v as u8),
            Voxel::U16 => out.extend_from_slice(&(v as u16).to_le_bytes()),
        }
    }
    /// Writes sample `i` of `out`.
    #[inline(always)]
    pub fn write(self, out: &mut [u8], i: usize, v: u32) {
        match self {
            Voxel::U8 => out[i] = v as u8,
            Voxel::U16 => out[2 * i..2 * i + 2].copy_from_slice(&(v as u16).to_le_bytes()),
        }
    }
    /// The (min, max) of `range` and every sample of `bytes`.
    pub fn range(self, range: (u32, u32), bytes: &[u8]) -> (u32, u32) {
        match self {
            Voxel::U8 => {
                let r = value_range_u8((range.0.min(255) as u8, range.1.min(255) as u8), bytes);
                (r.0 as u32, r.1 as u32)
            }
            Voxel::U16 => {
                let (mut lo, mut hi) = ([range.0.min(65535) as u16; 16], [range.1 as u16; 16]);
                let chunks = bytes.chunks_exact(32);
                let rest = chunks.remainder();
                for c in chunks {
                    for k in 0..16 {
                        let v = u16::from_le_bytes([c[2 * k], c[2 * k + 1]]);
                        lo[k] = lo[k].min(v);
                        hi[k] = hi[k].max(v);
                    }
                }
                let mut r = (range.0.min(65535), range.1);
                for k in 0..16 {
                    r = (r.0.min(lo[k] as u32), r.1.max(hi[k] as u32));
                }
                for c in rest.chunks_exact(2) {
                    let v = u16::from_le_bytes([c[0], c[1]]) as u32;
                    r = (r.0.min(v), r.1.max(v));
                }
                r
            }
        }
    }
}

/// The (min, max) of `range` and every byte: lane-wise over 32-byte
/// chunks, which the compiler turns into vector min/max (an iterator's
/// `min()` and a fold of the pair stay one byte at a time).
fn value_range_u8(range: (u8, u8), bytes: &[u8]) -> (u8, u8) {
    let (mut lo, mut hi) = ([range.0; 32], [range.1; 32]);
    let chunks = bytes.chunks_exact(32);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..32 {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
    }
    let fold = |r: (u8, u8), v: &u8| (r.0.min(*v), r.1.max(*v));
    let r = lo
        .iter()
        .zip(&hi)
        .fold(range, |r, (l, h)| (r.0.min(*l), r.1.max(*h)));
    rest.iter().fold(r, fold)
}

/// A whole volume in memory, x fastest: 8-bit voxels, or 16-bit ones
/// stored little endian ([`Voxel`]).
#[derive(Clone, Debug)]
pub struct Volume {
    pub name: String,
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub voxel: Voxel,
    /// The samples' bytes (`voxel.bytes()` per voxel).
    pub data: Vec<u8>,
}

impl Volume {
    /// Checks dims against the data length and spacing for sanity (8-bit
    /// voxels).
    pub fn new(
        name: impl Into<String>,
        dims: [usize; 3],
        spacing: [f64; 3],
        data: Vec<u8>,
    ) -> Result<Self> {
        Volume::from_bytes(name, dims, spacing, Voxel::U8, data)
    }

    /// A volume of 16-bit voxels.
    pub fn new_u16(
        name: impl Into<String>,
        dims: [usize; 3],
        spacing: [f64; 3],
        data: &[u16],
    ) -> Result<Self> {
        let bytes = data.iter().flat_map(|s| s.to_le_bytes()).collect();
        Volume::from_bytes(name, dims, spacing, Voxel::U16, bytes)
    }

    /// A volume of `voxel` samples from their bytes (u16 little endian),
    /// kept as they are: no second copy.
    pub fn from_bytes(
        name: impl Into<String>,
        dims: [usize; 3],
        spacing: [f64; 3],
        voxel: Voxel,
        data: Vec<u8>,
    ) -> Result<Self> {
        check_dims(dims)?;
        check_spacing(spacing)?;
        let n = dims[0] * dims[1] * dims[2];
        if data.len() != n * voxel.bytes() {
            return Err(KernelError::BadVolume(format!(
                "dims {}x{}x{} need {} bytes of {} voxels, got {}",
                dims[0],
                dims[1],
                dims[2],
                n * voxel.bytes(),
                voxel.name(),
                data.len()
            )));
        }
        Ok(Volume {
            name: name.into(),
            dims,
            spacing,
            voxel,
            data,
        })
    }

    /// Checks dims and spacing as [`Volume::new`] does, without data (a
    /// manifest or header describing a volume).
    pub fn check(dims: [usize; 3], spacing: [f64; 3]) -> Result<()> {
        check_dims(dims)?;
        check_spacing(spacing)
    }

    /// Voxel count.
    pub fn len(&self) -> usize {
        self.data.len() / self.voxel.bytes()
    }

    /// Never true for a validated volume; here for clippy's sake.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Voxel at a global index, clamped to the edge.
    #[inline]
    pub fn get_clamped(&self, i: i64, j: i64, k: i64) -> u32 {
        let c = |v: i64, n: usize| v.clamp(0, n as i64 - 1) as usize;
        let (x, y, z) = (c(i, self.dims[0]), c(j, self.dims[1]), c(k, self.dims[2]));
        self.voxel
            .read(&self.data, x + self.dims[0] * (y + self.dims[1] * z))
    }

    /// The whole volume as a padded stride-1 lattice (owned storage).
    pub fn whole_lattice(&self) -> LatticeBuf {
        let desc =
            LatticeDesc::covering([0; 3], [1; 3], [0; 3], self.cells()).with_voxel(self.voxel);
        let data = desc.extract(|i, j, k| self.get_clamped(i, j, k));
        LatticeBuf { desc, data }
    }

    /// Number of cells (X−1 etc., at least 1 so a one-voxel-thick volume
    /// still has a box to render).
    pub fn cells(&self) -> [i64; 3] {
        [0, 1, 2].map(|a| (self.dims[a] as i64 - 1).max(0))
    }
}

pub(crate) fn check_dims(dims: [usize; 3]) -> Result<()> {
    for (a, &d) in dims.iter().enumerate() {
        if !(2..=MAX_DIM).contains(&d) {
            return Err(KernelError::BadVolume(format!(
                "dimension {} is {d}; each must be between 2 and {MAX_DIM}",
                ["x", "y", "z"][a]
            )));
        }
    }
    let n = dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d));
    match n {
        Some(n) if n <= (1usize << 40) => Ok(()),
        _ => Err(KernelError::BadVolume(format!(
            "dims {}x{}x{} exceed 2^40 voxels",
            dims[0], dims[1], dims[2]
        ))),
    }
}

/// Largest ratio of the largest to the smallest voxel spacing. The ray
/// step is a fraction of the smallest spacing, so samples per ray grow
/// with this ratio: at 10^6 (spacing 1e-6,1,1) a 512² frame of a 68³
/// volume would take hours, not a clean error (issue #15). Real data stays
/// far below it (thick-slice CT: 0.5 mm in-plane by 5 mm slices, 10).
pub const MAX_ANISOTROPY: f64 = 1000.0;

pub(crate) fn check_spacing(s: [f64; 3]) -> Result<()> {
    if s.iter().any(|&v| !v.is_finite() || v <= 0.0 || v > 1e6) {
        return Err(KernelError::BadVolume(format!(
            "spacing {s:?} must be finite and positive"
        )));
    }
    let (lo, hi) = (
        s.iter().cloned().fold(f64::MAX, f64::min),
        s.iter().cloned().fold(0.0, f64::max),
    );
    if hi / lo > MAX_ANISOTROPY {
        return Err(KernelError::BadVolume(format!(
            "spacing {s:?}: largest / smallest is {:.3e}, more than the {MAX_ANISOTROPY} a ray can \
             step through in reasonable time (resample the volume)",
            hi / lo
        )));
    }
    Ok(())
}

/// Where a lattice's stored samples sit in the global voxel grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LatticeDesc {
    /// Stored samples per axis, padding included.
    pub dims: [usize; 3],
    /// Global voxel index of stored sample (0,0,0).
    pub origin: [i64; 3],
    /// Global voxel step between neighbouring stored samples (1, 2, 4, ...).
    pub stride: [i64; 3],
    /// Bits per stored sample.
    pub voxel: Voxel,
}

impl LatticeDesc {
    /// The lattice `offset + n·stride` that can serve every global cell
    /// position g with `lo ≤ g ≤ hi` (global voxel coordinates), with
    /// [`PAD_LO`]/[`PAD_HI`] padding.
    pub fn covering(offset: [i64; 3], stride: [i64; 3], lo: [i64; 3], hi: [i64; 3]) -> Self {
        let mut dims = [0; 3];
        let mut origin = [0; 3];
        for a in 0..3 {
            let n_lo = (lo[a] - offset[a]).div_euclid(stride[a]) - PAD_LO;
            let n_hi = (hi[a] - offset[a]).div_euclid(stride[a]) + PAD_HI;
            origin[a] = offset[a] + n_lo * stride[a];
            dims[a] = (n_hi - n_lo + 1) as usize;
        }
        LatticeDesc {
            dims,
            origin,
            stride,
            voxel: Voxel::U8,
        }
    }

    /// The same lattice with `voxel` samples.
    pub fn with_voxel(mut self, voxel: Voxel) -> Self {
        self.voxel = voxel;
        self
    }

    /// Bytes of the stored samples.
    pub fn data_len(&self) -> usize {
        self.len() * self.voxel.bytes()
    }

    /// Stored sample count.
    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Never true for a lattice built by [`LatticeDesc::covering`].
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Fills the stored samples from a global-index accessor.
    pub fn extract(&self, f: impl Fn(i64, i64, i64) -> u32) -> Vec<u8> {
        let mut out = crate::huge::with_capacity(self.data_len());
        for c in 0..self.dims[2] as i64 {
            let k = self.origin[2] + c * self.stride[2];
            for b in 0..self.dims[1] as i64 {
                let j = self.origin[1] + b * self.stride[1];
                for a in 0..self.dims[0] as i64 {
                    self.voxel
                        .push(&mut out, f(self.origin[0] + a * self.stride[0], j, k));
                }
            }
        }
        out
    }

    /// Global voxel index of stored sample (a,b,c).
    pub fn global_of(&self, n: [i64; 3]) -> [i64; 3] {
        [0, 1, 2].map(|a| self.origin[a] + n[a] * self.stride[a])
    }
}

/// Lattice with owned storage.
#[derive(Clone, Debug)]
pub struct LatticeBuf {
    pub desc: LatticeDesc,
    pub data: Vec<u8>,
}

impl LatticeBuf {
    /// Borrowed view.
    pub fn view(&self) -> Lattice<'_> {
        Lattice {
            desc: self.desc,
            data: &self.data,
        }
    }
}

/// A borrowed lattice: what every renderer samples.
#[derive(Clone, Copy, Debug)]
pub struct Lattice<'a> {
    pub desc: LatticeDesc,
    pub data: &'a [u8],
}

impl<'a> Lattice<'a> {
    /// Wraps stored samples; checks the length.
    pub fn new(desc: LatticeDesc, data: &'a [u8]) -> Result<Self> {
        if desc.data_len() != data.len()
            || desc.dims.iter().any(|&d| d < 4)
            || desc.stride.iter().any(|&s| s < 1)
        {
            return Err(KernelError::BadVolume(format!(
                "lattice {:?} does not match {} bytes of stored samples",
                desc,
                data.len()
            )));
        }
        Ok(Lattice { desc, data })
    }

    /// A description with no samples attached: the scene of a frame the
    /// SIMD path renders from bricks says where samples sit, and the
    /// bricks hold them ([`crate::paths::Samples::lattice`]).
    pub fn descriptor(desc: LatticeDesc) -> Lattice<'static> {
        Lattice { desc, data: &[] }
    }

    /// Stored sample (a,b,c), local indices.
    #[inline]
    pub fn at(&self, a: usize, b: usize, c: usize) -> u32 {
        self.desc.voxel.read(
            self.data,
            a + self.desc.dims[0] * (b + self.desc.dims[1] * c),
        )
    }
}

/// Splits a global voxel coordinate into a stored-cell index along one axis
/// and the fraction inside the cell, in f64.
///
/// The global cell is found first (`floor(g)`), and only integers are
/// shifted by the origin: two lattices that hold the same samples with
/// different origins (a whole volume and a Kd piece of it) get bit-identical
/// fractions, which is what makes split renders match whole renders.
#[inline]
pub fn locate_f64(g: f64, origin: i64, stride: i64) -> (i64, f64) {
    let gc = g.floor();
    let gf = g - gc;
    let d = gc as i64 - origin;
    let n = d.div_euclid(stride);
    let r = d.rem_euclid(stride);
    (n, (r as f64 + gf) / stride as f64)
}

/// f32 twin of [`locate_f64`], used by the fast paths.
#[inline(always)]
pub fn locate_f32(g: f32, origin: i32, stride: i32) -> (i32, f32) {
    let gc = g.floor();
    let gf = g - gc;
    let d = gc as i32 - origin;
    if stride == 1 {
        (d, gf)
    } else {
        let n = d.div_euclid(stride);
        let r = d.rem_euclid(stride);
        (n, (r as f32 + gf) / stride as f32)
    }
}
