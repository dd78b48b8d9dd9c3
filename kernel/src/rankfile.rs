//! Rank files: one lattice per file, a small versioned header followed by
//! the samples, memory-mapped at render time with no copy.
//!
//! Layout 0 is linear (x fastest, padding included). Layout 1 is bricked
//! ([`crate::bricks`]): `brick` holds the edge E, and the data is the
//! per-brick (min, max) table, zero padding to a multiple of 64 bytes, then
//! the bricks, each (E+3)³ samples. The SIMD kernel samples layout 1
//! straight from the mapping. The header carries
//! the lattice's origin and per-axis stride in the global voxel grid, the
//! whole volume's dims and spacing, the box the rank owns and the ray-step
//! factor of its lattice, so a file is a self-describing piece of a scene.
//! Everything in a file is checked before a byte of voxel data is
//! trusted: magic, version, header checksum, sizes against the file
//! length, a data checksum and the value ranges. A share a rank builds
//! in memory ([`RankFile::in_memory`]) is not hashed nor checked in
//! release builds: no disk, network or other program stands between it
//! and the code that made it.
use crate::bricks::{fill_bricks, BrickGeom, Bricks};
use crate::domain::Domain;
use crate::volume::{Lattice, LatticeDesc, Voxel};
use crate::{KernelError, Result};
use bytemuck::{Pod, Zeroable};
use std::path::Path;

/// File magic.
pub const MAGIC: [u8; 8] = *b"IVRBRICK";
/// Format version: 2 added 16-bit samples (`voxel_bytes`, 16-bit value
/// ranges and brick tables); 3 keeps each brick's min/max over the
/// samples its cells interpolate (`BrickGeom::cells_range`, #16) where 2
/// kept it over the whole stored brick. This ivr reads 2 and 3 (a 2's
/// wider ranges skip less, never wrongly) and writes 3, so an older ivr
/// refuses a new file by its version, not as damage; version 1 files are
/// refused, the message says to prepare them again.
pub const VERSION: u32 = 3;
/// The oldest version this ivr reads.
pub const OLDEST_VERSION: u32 = 2;
/// Linear layout.
pub const LAYOUT_LINEAR: u32 = 0;
/// Bricked layout.
pub const LAYOUT_BRICKED: u32 = 1;

/// Bytes of the (min, max) table of `count` bricks (two little-endian u16
/// per brick, whatever the sample width), padded so the bricks start
/// 64-byte aligned in the file.
pub fn minmax_len(count: usize) -> usize {
    (4 * count).div_ceil(64) * 64
}

/// What a rank file holds, borrowed from its mapping.
#[derive(Clone, Copy, Debug)]
pub enum Storage<'a> {
    Linear(Lattice<'a>),
    Bricked(Bricks<'a>),
}

impl Storage<'_> {
    /// A linear copy of the samples.
    pub fn to_linear(&self) -> crate::volume::LatticeBuf {
        match self {
            Storage::Linear(l) => crate::volume::LatticeBuf {
                desc: l.desc,
                data: l.data.to_vec(),
            },
            Storage::Bricked(b) => b.to_linear(),
        }
    }
}

/// The on-disk header (little-endian, 208 bytes, no implicit padding).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct RankHeader {
    pub magic: [u8; 8],
    pub version: u32,
    pub layout: u32,
    pub dims: [u32; 3],
    pub brick: u32,
    pub origin: [i64; 3],
    pub stride: [i64; 3],
    pub volume_dims: [u32; 3],
    pub rank: u32,
    pub spacing: [f64; 3],
    /// Owned box, global voxel indices; i64::MIN / i64::MAX for faces on
    /// the volume's faces.
    pub owned_lo: [i64; 3],
    pub owned_hi: [i64; 3],
    pub lattice_step: f64,
    /// The samples' range (stored values).
    pub value_min: u16,
    pub value_max: u16,
    /// 1 (u8 samples) or 2 (u16, little endian).
    pub voxel_bytes: u16,
    pub _pad: [u8; 2],
    pub data_len: u64,
    pub data_checksum: u64,
    pub header_checksum: u64,
}

/// Header size in bytes.
pub const HEADER_LEN: usize = std::mem::size_of::<RankHeader>();

/// FNV-1a, 64 bit: cheap and enough to catch truncation and corruption.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    fnv1a_update(FNV_OFFSET, bytes)
}

const FNV_OFFSET: u64 = 0xcbf29ce484222325;

/// FNV-1a continued over more bytes (so a file can be hashed as it is
/// written).
pub fn fnv1a_update(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(FNV_PRIME);
    }
    h
}

const FNV_PRIME: u64 = 0x100000001b3;

/// [`fnv1a_update`] of several byte strings at once: `hs[k]` continued
/// over `bufs[k]`, the same values as one call per string. One FNV-1a
/// chain is a serial xor and 64-bit multiply per byte (about 4 cycles);
/// four chains advanced in one loop keep the multiplier busy with the
/// others' work while each waits, so hashing takes about a quarter of the
/// time on one core.
pub fn fnv1a_update_many(hs: &mut [u64], bufs: &[&[u8]]) {
    assert_eq!(hs.len(), bufs.len(), "one hash per string");
    for (h4, b4) in hs.chunks_mut(4).zip(bufs.chunks(4)) {
        if let ([h0, h1, h2, h3], [b0, b1, b2, b3]) = (&mut *h4, b4) {
            let n = b0.len().min(b1.len()).min(b2.len()).min(b3.len());
            let (mut a, mut b, mut c, mut d) = (*h0, *h1, *h2, *h3);
            for k in 0..n {
                a = (a ^ b0[k] as u64).wrapping_mul(FNV_PRIME);
                b = (b ^ b1[k] as u64).wrapping_mul(FNV_PRIME);
                c = (c ^ b2[k] as u64).wrapping_mul(FNV_PRIME);
                d = (d ^ b3[k] as u64).wrapping_mul(FNV_PRIME);
            }
            *h0 = fnv1a_update(a, &b0[n..]);
            *h1 = fnv1a_update(b, &b1[n..]);
            *h2 = fnv1a_update(c, &b2[n..]);
            *h3 = fnv1a_update(d, &b3[n..]);
        } else {
            for (h, b) in h4.iter_mut().zip(b4) {
                *h = fnv1a_update(*h, b);
            }
        }
    }
}

impl RankHeader {
    /// The rank's domain.
    pub fn domain(&self) -> Domain {
        let mut d = Domain::WHOLE;
        for a in 0..3 {
            if self.owned_lo[a] != i64::MIN {
                d.lo[a] = self.owned_lo[a] as f64;
            }
            if self.owned_hi[a] != i64::MAX {
                d.hi[a] = self.owned_hi[a] as f64;
            }
        }
        d
    }
    /// The lattice description.
    pub fn desc(&self) -> LatticeDesc {
        LatticeDesc {
            dims: self.dims.map(|v| v as usize),
            origin: self.origin,
            stride: self.stride,
            voxel: self.voxel(),
        }
    }
    /// The sample width (validated to be 1 or 2 bytes when the file is
    /// opened).
    pub fn voxel(&self) -> Voxel {
        if self.voxel_bytes == 2 {
            Voxel::U16
        } else {
            Voxel::U8
        }
    }
    /// The header checksum (FNV-1a of every byte before it).
    pub fn checksum(&self) -> u64 {
        fnv1a(&bytemuck::bytes_of(self)[..HEADER_LEN - 8])
    }
}

/// What a rank file's header says besides its layout and checksums: the
/// lattice, the volume it is part of, the box the rank owns, its ray step
/// factor and its rank.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RankMeta {
    pub desc: LatticeDesc,
    pub volume_dims: [usize; 3],
    pub spacing: [f64; 3],
    pub domain: Domain,
    pub lattice_step: f64,
    pub rank: u32,
}

/// Writes a lattice file atomically.
pub fn write(path: &Path, meta: &RankMeta, data: &[u8], edge: usize) -> Result<()> {
    let mut buf = Vec::with_capacity(HEADER_LEN + data.len());
    buf.resize(HEADER_LEN, 0);
    buf.extend_from_slice(data);
    crate::image::write_atomic(path, &encode(buf, meta, edge)?)
}

/// The bytes of a rank file. `buf` holds [`HEADER_LEN`] placeholder bytes
/// followed by the lattice's samples, linear, so a linear file is built
/// in place without a second copy of the share (the bricked layout is a
/// new buffer).
pub fn encode(buf: Vec<u8>, meta: &RankMeta, edge: usize) -> Result<Vec<u8>> {
    encode_as(buf, meta, edge, Checksum::Fnv1a)
}

/// The `data_checksum` of a rank file built in memory
/// ([`RankFile::in_memory`]): its samples are not hashed, since they are
/// never written nor checked against a hash.
pub const UNHASHED: u64 = 0;

/// Whether [`encode_as`] hashes the samples.
#[derive(Clone, Copy, PartialEq)]
enum Checksum {
    /// FNV-1a of the body: a file's (`validate` checks it).
    Fnv1a,
    /// [`UNHASHED`]: a share held in memory.
    Unhashed,
}

fn encode_as(mut buf: Vec<u8>, meta: &RankMeta, edge: usize, sum: Checksum) -> Result<Vec<u8>> {
    let desc = &meta.desc;
    assert_eq!(desc.data_len() + HEADER_LEN, buf.len());
    let (mn, mx) = desc.voxel.range((u32::MAX, 0), &buf[HEADER_LEN..]);
    let layout = if edge == 0 {
        LAYOUT_LINEAR
    } else {
        // The bricks are written in place after the header and the table
        // (a BricksBuf and a copy of it cost one more buffer of pages).
        let geom = BrickGeom::new(*desc, edge)?;
        let mm = minmax_len(geom.count());
        let mut p = crate::huge::zeroed(HEADER_LEN + mm + geom.data_len());
        let ranges = fill_bricks(
            &Lattice::new(*desc, &buf[HEADER_LEN..])?,
            &geom,
            &mut p[HEADER_LEN + mm..],
        );
        for (o, v) in p[HEADER_LEN..]
            .chunks_exact_mut(2)
            .zip(ranges.iter().flatten())
        {
            o.copy_from_slice(&v.to_le_bytes());
        }
        buf = p;
        LAYOUT_BRICKED
    };
    let body = &buf[HEADER_LEN..];
    let h = header(
        meta,
        (layout, edge),
        (
            body.len() as u64,
            match sum {
                Checksum::Fnv1a => fnv1a(body),
                Checksum::Unhashed => UNHASHED,
            },
        ),
        (mn, mx),
    );
    buf[..HEADER_LEN].copy_from_slice(bytemuck::bytes_of(&h));
    Ok(buf)
}

/// A header over a body of `len` bytes with checksum `sum`.
fn header(
    meta: &RankMeta,
    (layout, edge): (u32, usize),
    (len, sum): (u64, u64),
    (mn, mx): (u32, u32),
) -> RankHeader {
    let (desc, domain) = (&meta.desc, &meta.domain);
    let enc = |v: f64, open: i64| if v.is_finite() { v as i64 } else { open };
    let mut h = RankHeader {
        magic: MAGIC,
        version: VERSION,
        layout,
        dims: desc.dims.map(|v| v as u32),
        brick: edge as u32,
        origin: desc.origin,
        stride: desc.stride,
        volume_dims: meta.volume_dims.map(|v| v as u32),
        rank: meta.rank,
        spacing: meta.spacing,
        owned_lo: domain.lo.map(|v| enc(v, i64::MIN)),
        owned_hi: domain.hi.map(|v| enc(v, i64::MAX)),
        lattice_step: meta.lattice_step,
        value_min: mn.min(u16::MAX as u32) as u16,
        value_max: mx as u16,
        voxel_bytes: desc.voxel.bytes() as u16,
        _pad: [0; 2],
        data_len: len,
        data_checksum: sum,
        header_checksum: 0,
    };
    h.header_checksum = h.checksum();
    h
}

/// Writes a linear rank file as its samples arrive (the streaming
/// prepare): the samples go to a temporary file beside the destination,
/// the header — whose checksum and value range are known only at the end
/// — is written last, then the file is renamed into place. Dropped
/// unfinished (an error), it removes the temporary file.
pub struct LinearWriter {
    path: std::path::PathBuf,
    tmp: std::path::PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
    meta: RankMeta,
    hash: u64,
    len: u64,
    range: (u32, u32),
}

impl LinearWriter {
    /// Starts the file of one rank.
    pub fn create(path: &Path, meta: RankMeta) -> Result<Self> {
        use std::io::Write;
        let tmp = crate::image::temp_beside(path);
        let f = std::fs::File::create(&tmp).map_err(|e| KernelError::io(&tmp, e))?;
        let mut w = LinearWriter {
            path: path.to_path_buf(),
            tmp,
            file: Some(std::io::BufWriter::with_capacity(1 << 20, f)),
            meta,
            hash: FNV_OFFSET,
            len: 0,
            range: (u32::MAX, 0),
        };
        let placeholder = [0u8; HEADER_LEN];
        w.file
            .as_mut()
            .expect("open")
            .write_all(&placeholder)
            .map_err(|e| KernelError::io(&w.tmp, e))?;
        Ok(w)
    }

    /// Appends samples in storage order.
    pub fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.hash = fnv1a_update(self.hash, bytes);
        self.append(bytes)
    }

    /// [`LinearWriter::write`] of `bufs[k]` to `writers[k]` for every k,
    /// the files hashed together ([`fnv1a_update_many`]): the same files.
    pub fn write_many(writers: &mut [LinearWriter], bufs: &[&[u8]]) -> Result<()> {
        let mut hs: Vec<u64> = writers.iter().map(|w| w.hash).collect();
        fnv1a_update_many(&mut hs, bufs);
        for ((w, h), b) in writers.iter_mut().zip(hs).zip(bufs) {
            w.hash = h;
            w.append(b)?;
        }
        Ok(())
    }

    /// Everything of a write but the hash.
    fn append(&mut self, bytes: &[u8]) -> Result<()> {
        use std::io::Write;
        self.len += bytes.len() as u64;
        self.range = self.meta.desc.voxel.range(self.range, bytes);
        let tmp = &self.tmp;
        self.file
            .as_mut()
            .expect("open until finish")
            .write_all(bytes)
            .map_err(|e| KernelError::io(tmp, e))
    }

    /// Writes the header and renames the file into place.
    pub fn finish(mut self) -> Result<()> {
        use std::io::{Seek, SeekFrom, Write};
        if self.len != self.meta.desc.data_len() as u64 {
            return Err(KernelError::BadVolume(format!(
                "rank {}: {} bytes of samples written for a lattice of {}",
                self.meta.rank,
                self.len,
                self.meta.desc.data_len()
            )));
        }
        let h = header(
            &self.meta,
            (LAYOUT_LINEAR, 0),
            (self.len, self.hash),
            self.range,
        );
        let tmp = self.tmp.clone();
        let io = |e| KernelError::io(&tmp, e);
        let mut f = self
            .file
            .take()
            .expect("open until finish")
            .into_inner()
            .map_err(|e| io(e.into_error()))?;
        f.seek(SeekFrom::Start(0)).map_err(io)?;
        f.write_all(bytemuck::bytes_of(&h)).map_err(io)?;
        drop(f);
        std::fs::rename(&self.tmp, &self.path).map_err(|e| KernelError::io(&self.path, e))
    }
}

impl Drop for LinearWriter {
    fn drop(&mut self) {
        // After a successful finish the temporary name is gone already.
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// What holds a rank file's bytes: its mapping, or memory when a rank
/// built its share itself (`ivr render --volume` on many ranks).
enum Backing {
    Mapped(memmap2::Mmap),
    Owned(Vec<u8>),
    /// The bytes copied into u16 words (their first `len`), for a buffer
    /// the allocator did not align to 2: the brick table is read as u16.
    Aligned(Vec<u16>, usize),
}

impl Backing {
    fn bytes(&self) -> &[u8] {
        match self {
            Backing::Mapped(m) => m,
            Backing::Owned(v) => v,
            Backing::Aligned(w, len) => &bytemuck::cast_slice(w)[..*len],
        }
    }
}

/// A lattice file, memory-mapped or in memory.
pub struct RankFile {
    pub header: RankHeader,
    backing: Backing,
}

impl RankFile {
    /// Maps and validates a file.
    pub fn open(path: &Path) -> Result<Self> {
        let f = std::fs::File::open(path).map_err(|e| KernelError::io(path, e))?;
        // Safety: the file is opened read-only and ivr never writes a rank
        // file in place (writes go to a temporary name and are renamed),
        // so the mapping does not change under us during a frame. What
        // ivr cannot rule out is another program truncating the file
        // while it is mapped: reads past the new end then raise SIGBUS
        // (the process dies; no wrong pixel is produced), as with any
        // memory-mapped reader.
        let map = unsafe { memmap2::Mmap::map(&f) }.map_err(|e| KernelError::io(path, e))?;
        crate::huge::advise_map(&map);
        let header = validate(&map, path, Checks::All)?;
        Ok(RankFile {
            header,
            backing: Backing::Mapped(map),
        })
    }

    /// Validates the bytes [`encode`] made; `what` names them in errors.
    pub fn from_bytes(bytes: Vec<u8>, what: &Path) -> Result<Self> {
        let header = validate(&bytes, what, Checks::All)?;
        Ok(RankFile::owned(header, bytes))
    }

    /// A rank's share built in this process's memory: `buf` as
    /// [`encode`] takes it (header placeholder, then the lattice's
    /// samples), laid out as [`encode`] lays it out, with the same header
    /// but for `data_checksum` ([`UNHASHED`]) and so `header_checksum`,
    /// which covers it. Not validated: what
    /// [`validate`] guards against — a file corrupted on disk or on the
    /// network, or written by another program — cannot reach bytes this
    /// process has just made, and its checks cost more than building the
    /// share (two serial FNV-1a passes of about 4 cycles a byte and two
    /// range passes: 26 % and 21 % of `perf`'s samples of an in-process
    /// 1024³ render at N = 8, AMD EPYC). Debug builds still check
    /// everything but the hash.
    pub fn in_memory(buf: Vec<u8>, meta: &RankMeta, edge: usize) -> Result<Self> {
        let bytes = encode_as(buf, meta, edge, Checksum::Unhashed)?;
        let header: RankHeader = bytemuck::pod_read_unaligned(&bytes[..HEADER_LEN]);
        debug_assert_eq!(
            validate(&bytes, Path::new("in memory"), Checks::ButHash).ok(),
            Some(header)
        );
        Ok(RankFile::owned(header, bytes))
    }

    fn owned(header: RankHeader, bytes: Vec<u8>) -> Self {
        // A Vec<u8> is only promised alignment 1 (every allocator ivr
        // runs on gives 16); the rare other case is copied once.
        let backing = if (bytes.as_ptr() as usize).is_multiple_of(2) {
            Backing::Owned(bytes)
        } else {
            let mut w = vec![0u16; bytes.len().div_ceil(2)];
            bytemuck::cast_slice_mut(&mut w)[..bytes.len()].copy_from_slice(&bytes);
            Backing::Aligned(w, bytes.len())
        };
        RankFile { header, backing }
    }

    /// The whole file: header and samples.
    pub fn bytes(&self) -> &[u8] {
        self.backing.bytes()
    }

    /// The samples, borrowed from the mapping or buffer (validated in
    /// `open` and `from_bytes`; built by `in_memory`).
    pub fn storage(&self) -> Storage<'_> {
        let body = &self.bytes()[HEADER_LEN..];
        let desc = self.header.desc();
        if self.header.layout == LAYOUT_LINEAR {
            return Storage::Linear(Lattice { desc, data: body });
        }
        let geom = BrickGeom::new(desc, self.header.brick as usize).expect("checked in open");
        let mm = minmax_len(geom.count());
        Storage::Bricked(Bricks {
            geom,
            // The table starts at HEADER_LEN (a multiple of 4) of a page-
            // aligned mapping or a 2-aligned buffer (`owned`).
            minmax: bytemuck::cast_slice(&body[..4 * geom.count()]),
            data: &body[mm..],
        })
    }
}

/// What [`validate`] checks.
#[derive(Clone, Copy, PartialEq)]
enum Checks {
    All,
    /// All but the data checksum ([`RankFile::in_memory`]'s debug check).
    ButHash,
}

/// Checks a rank file's header, sizes, checksums and value ranges.
fn validate(map: &[u8], path: &Path, checks: Checks) -> Result<RankHeader> {
    let bad = |m: String| KernelError::bad_file(path, m);
    if map.len() < HEADER_LEN {
        return Err(bad(format!(
            "{} bytes is too short for a rank file header ({HEADER_LEN} bytes)",
            map.len()
        )));
    }
    let h: RankHeader = bytemuck::pod_read_unaligned(&map[..HEADER_LEN]);
    if h.magic != MAGIC {
        return Err(bad("not an ivr rank file (bad magic)".into()));
    }
    if !(OLDEST_VERSION..=VERSION).contains(&h.version) {
        return Err(bad(format!(
            "rank file version {} is not supported (this ivr reads versions {OLDEST_VERSION} to {VERSION}: run ivr prepare again)",
            h.version
        )));
    }
    if h.voxel_bytes != 1 && h.voxel_bytes != 2 {
        return Err(bad(format!(
            "header voxel_bytes {} must be 1 (u8) or 2 (u16)",
            h.voxel_bytes
        )));
    }
    if h._pad != [0; 2] {
        return Err(bad(format!("header padding {:?} is not zero", h._pad)));
    }
    if h.header_checksum != h.checksum() {
        return Err(bad(
            "header checksum mismatch: the header is corrupted".into()
        ));
    }
    if h.stride.iter().any(|&s| !(1..=1 << 20).contains(&s))
        || h.dims.iter().any(|&d| !(4..=1 << 24).contains(&d))
    {
        return Err(bad(format!(
            "header has impossible strides {:?} or dims {:?}",
            h.stride, h.dims
        )));
    }
    // The step of a lattice is the cube root of its stride product (≥ 1);
    // a tiny step would make every ray take forever.
    let step = ((h.stride[0] * h.stride[1] * h.stride[2]) as f64).cbrt();
    if !(h.lattice_step.is_finite() && (h.lattice_step - step).abs() <= 1e-9 * step) {
        return Err(bad(format!(
            "header lattice_step {} does not match its strides {:?} (expected {step})",
            h.lattice_step, h.stride
        )));
    }
    crate::volume::check_spacing(h.spacing).map_err(|e| bad(format!("header {e}")))?;
    crate::volume::check_dims(h.volume_dims.map(|d| d as usize))
        .map_err(|e| bad(format!("header volume_dims: {e}")))?;
    // The stored lattice covers at most its padding beyond the volume:
    // an origin or extent farther out would index outside any real data.
    for a in 0..3 {
        let (o, s, n) = (h.origin[a], h.stride[a], h.dims[a] as i64);
        let (lo, hi) = (
            -(crate::volume::PAD_LO + 1) * s,
            h.volume_dims[a] as i64 - 1 + (crate::volume::PAD_HI + 1) * s,
        );
        let last = o.checked_add((n - 1).saturating_mul(s));
        if o < lo || last.is_none_or(|l| l > hi) {
            return Err(bad(format!(
                "header origin {:?} with dims {:?} and stride {:?} reaches outside the volume {:?} and its padding",
                h.origin, h.dims, h.stride, h.volume_dims
            )));
        }
    }
    let n = h
        .dims
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d as u64))
        .ok_or_else(|| bad(format!("dims {:?} overflow 64 bits", h.dims)))?;
    let expect = match h.layout {
        LAYOUT_LINEAR if h.brick == 0 => n * h.voxel_bytes as u64,
        LAYOUT_BRICKED => {
            let g = BrickGeom::new(h.desc(), h.brick as usize).map_err(|e| bad(e.to_string()))?;
            (minmax_len(g.count()) + g.data_len()) as u64
        }
        _ => {
            return Err(bad(format!(
                "unknown layout {} (brick {})",
                h.layout, h.brick
            )))
        }
    };
    if expect != h.data_len || h.data_len != (map.len() - HEADER_LEN) as u64 {
        return Err(bad(format!(
            "header says {} data bytes for {}x{}x{} samples (layout {}, expected {expect}) but the file holds {} bytes after the header (truncated?)",
            h.data_len,
            h.dims[0],
            h.dims[1],
            h.dims[2],
            h.layout,
            map.len() - HEADER_LEN
        )));
    }
    if checks == Checks::All && fnv1a(&map[HEADER_LEN..]) != h.data_checksum {
        return Err(bad(
            "data checksum mismatch: the voxel data is corrupted".into()
        ));
    }
    // The value ranges are derived data the renderer trusts: a brick's
    // min/max decides whether empty-space skipping passes over it, so one
    // too narrow would drop visible samples with no error (issue #15; a
    // header rewritten with its checksums recomputed passes every check
    // above). Recomputed from the samples and compared: the range of the
    // samples the brick's cells interpolate (`BrickGeom::cells_range`), or
    // in a version 2 file that of the whole stored brick (see `VERSION`).
    let body = &map[HEADER_LEN..];
    let voxel = h.voxel();
    let empty = (u32::MAX, 0);
    let range = if h.layout == LAYOUT_LINEAR {
        voxel.range(empty, body)
    } else {
        let g = BrickGeom::new(h.desc(), h.brick as usize).map_err(|e| bad(e.to_string()))?;
        let (mm, data) = body.split_at(minmax_len(g.count()));
        let u16_at = |i: usize| u16::from_le_bytes([mm[2 * i], mm[2 * i + 1]]) as u32;
        let mut all = empty;
        for (b, bytes) in data.chunks_exact(g.brick_bytes()).enumerate() {
            let r = voxel.range(empty, bytes);
            let want = if h.version >= 3 {
                let c = g.cells_range(voxel, bytes);
                (c.0.min(u16::MAX as u32), c.1)
            } else {
                r
            };
            let (lo, hi) = (u16_at(2 * b), u16_at(2 * b + 1));
            if want != (lo, hi) {
                return Err(bad(format!(
                    "brick {b}'s min/max {lo}..{hi} is not its samples' range {}..{}",
                    want.0, want.1
                )));
            }
            all = (all.0.min(r.0), all.1.max(r.1));
        }
        all
    };
    // An empty range would be stored as (65535, 0) in u16 fields.
    let range = (range.0.min(u16::MAX as u32), range.1);
    if (h.value_min as u32, h.value_max as u32) != range {
        return Err(bad(format!(
            "header value range {}..{} is not its samples' range {}..{}",
            h.value_min, h.value_max, range.0, range.1
        )));
    }
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four chains at a time give each string's own FNV-1a, for any
    /// count of strings (groups of four and the rest) and unequal or
    /// empty lengths.
    #[test]
    fn interleaved_fnv_chains_equal_one_chain_each() {
        let data: Vec<u8> = (0..5000u32).map(|k| (k * 131 % 251) as u8).collect();
        for n in 0..=9 {
            let bufs: Vec<&[u8]> = (0..n)
                .map(|k| &data[k * 7..k * 7 + (k * 613) % 4000])
                .collect();
            let start: Vec<u64> = (0..n).map(|k| FNV_OFFSET ^ k as u64).collect();
            let mut hs = start.clone();
            fnv1a_update_many(&mut hs, &bufs);
            for k in 0..n {
                assert_eq!(
                    hs[k],
                    fnv1a_update(start[k], bufs[k]),
                    "{n} strings, string {k}"
                );
            }
        }
    }

    /// The lane-wise range equals a plain fold, chunks and remainder, for
    /// either sample width.
    #[test]
    fn value_range_is_the_min_and_max() {
        let data: Vec<u8> = (0..600u32).map(|k| (k * 97 % 200 + 20) as u8).collect();
        for n in [0, 1, 31, 32, 33, 64, 299] {
            let b = &data[..n];
            let want = b
                .iter()
                .fold((250, 30), |(a, c), &v| (a.min(v as u32), c.max(v as u32)));
            assert_eq!(Voxel::U8.range((250, 30), b), want, "n = {n}");
        }
        for n in [0, 1, 15, 16, 17, 40, 299] {
            let b = &data[..2 * n];
            let want = b.chunks_exact(2).fold((60000, 30), |(a, c), w| {
                let v = u16::from_le_bytes([w[0], w[1]]) as u32;
                (a.min(v), c.max(v))
            });
            assert_eq!(Voxel::U16.range((60000, 30), b), want, "n = {n}");
        }
    }
}
