//! Where voxels come from when no one may hold the whole volume (Garcia &
//! Shen 2002, 3.2: "each node loads only its own subvolume").
//!
//! A [`VoxelSource`] hands out blocks of rows of one z-plane as 8-bit
//! voxels. A [`Volume`] in memory is one; a [`RawFile`] is another: it
//! reads with positioned reads (`pread`), so a rank touches only the bytes
//! of its share plus the prefilter's support, its resident memory holds
//! none of the rest (page cache is not resident set), and no rank needs a
//! folder shared with any other except the input's own.
//!
//! Non-8-bit data (u16, i16, f32) are rescaled linearly to 0..255 with a
//! range every rank agrees on: given (`--range lo,hi`), else the data's
//! min and max found by one streaming pass over the file (every rank makes
//! the same pass over the same bytes, so they agree without talking). A
//! NaN or infinite voxel is an error that names it: a volume with holes is
//! more often a broken export than an intent, and mapping it to
//! transparent would hide that.
use crate::volume::{check_dims, check_spacing, Volume, Voxel};
use crate::{KernelError, Result};
use std::fs::File;
use std::ops::Range;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// A raw file's block is read as whole rows (one read) when it spans at
/// least 1/`WHOLE_ROWS_BELOW` of a row: reading up to 4× the bytes costs
/// less than a system call per row.
const WHOLE_ROWS_BELOW: usize = 4;

/// Stored voxels (8- or 16-bit, [`VoxelSource::voxel`]) by blocks of
/// rows, x fastest.
pub trait VoxelSource: Sync {
    /// Name of the volume (file stem or dataset).
    fn name(&self) -> &str;
    /// Voxels per axis.
    fn dims(&self) -> [usize; 3];
    /// World size of a voxel.
    fn spacing(&self) -> [f64; 3];
    /// The width of the voxels [`VoxelSource::read_block`] hands out.
    fn voxel(&self) -> Voxel {
        Voxel::U8
    }
    /// Copies voxels `x` of rows `y` of plane `z`, row after row, into
    /// `out` (length `x.len() · y.len() · voxel().bytes()`; u16 little
    /// endian).
    fn read_block(&self, z: usize, y: Range<usize>, x: Range<usize>, out: &mut [u8]) -> Result<()>;
    /// What a voxel stands for in the data's units when the stored values
    /// were mapped onto 0..255 (None: they are the 8-bit values).
    fn data_units(&self) -> Option<crate::transfer::DataUnits> {
        None
    }
    /// What names this input's voxels, for a stored summary of them to be
    /// checked against (`driver::prepare::summary`): the file's length, a
    /// hash of runs of its bytes and how its samples become voxels. None for
    /// sources that are not files (built-in datasets, volumes in memory);
    /// an error when the file cannot be read.
    fn identity(&self) -> Result<Option<String>> {
        Ok(None)
    }
}

impl VoxelSource for Volume {
    fn name(&self) -> &str {
        &self.name
    }
    fn dims(&self) -> [usize; 3] {
        self.dims
    }
    fn spacing(&self) -> [f64; 3] {
        self.spacing
    }
    fn voxel(&self) -> Voxel {
        self.voxel
    }
    fn read_block(&self, z: usize, y: Range<usize>, x: Range<usize>, out: &mut [u8]) -> Result<()> {
        let d = self.dims;
        let b = self.voxel.bytes();
        let w = x.len() * b;
        for (r, yy) in y.enumerate() {
            let s = ((z * d[1] + yy) * d[0] + x.start) * b;
            out[r * w..(r + 1) * w].copy_from_slice(&self.data[s..s + w]);
        }
        Ok(())
    }
}

/// Sample type of a raw file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sample {
    U8,
    U16,
    I16,
    F32,
}

impl Sample {
    /// Bytes per voxel.
    pub fn bytes(self) -> usize {
        match self {
            Sample::U8 => 1,
            Sample::U16 | Sample::I16 => 2,
            Sample::F32 => 4,
        }
    }
    /// Name as NRRD spells it.
    pub fn name(self) -> &'static str {
        match self {
            Sample::U8 => "uint8",
            Sample::U16 => "uint16",
            Sample::I16 => "int16",
            Sample::F32 => "float",
        }
    }
    fn decode(self, c: &[u8], big: bool) -> f64 {
        match (self, big) {
            (Sample::U8, _) => c[0] as f64,
            (Sample::U16, false) => u16::from_le_bytes([c[0], c[1]]) as f64,
            (Sample::U16, true) => u16::from_be_bytes([c[0], c[1]]) as f64,
            (Sample::I16, false) => i16::from_le_bytes([c[0], c[1]]) as f64,
            (Sample::I16, true) => i16::from_be_bytes([c[0], c[1]]) as f64,
            (Sample::F32, false) => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            (Sample::F32, true) => f32::from_be_bytes([c[0], c[1], c[2], c[3]]) as f64,
        }
    }
}

/// The value range mapped linearly onto 0..255.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescale {
    pub min: f64,
    pub max: f64,
}

impl Rescale {
    /// v mapped linearly from [min, max] onto [0, top], rounded and
    /// clamped (a flat range → 0).
    #[inline]
    fn onto(&self, v: f64, top: f64) -> f64 {
        let scale = if self.max > self.min {
            top / (self.max - self.min)
        } else {
            0.0
        };
        ((v - self.min) * scale).round().clamp(0.0, top)
    }

    /// The 8-bit voxel of value v (min → 0, max → 255; a flat range → 0).
    #[inline]
    pub fn to_u8(&self, v: f64) -> u8 {
        self.onto(v, 255.0) as u8
    }

    /// The 16-bit voxel of value v (min → 0, max → 65535; a flat range
    /// → 0). The quantization error is at most (max − min)/131070 in data
    /// units.
    #[inline]
    pub fn to_u16(&self, v: f64) -> u16 {
        self.onto(v, 65535.0) as u16
    }

    /// Whether 8 bits would lose values of data of type `sample` in this
    /// range: more than 256 integer levels, or any real-valued data (f32,
    /// or integers under a non-integer slope) over a non-flat range.
    pub fn needs_16_bits(&self, sample: Sample, scale: (f64, f64)) -> bool {
        let integer = sample != Sample::F32 && scale.0.fract() == 0.0 && scale.1.fract() == 0.0;
        if integer {
            self.max - self.min > 255.0
        } else {
            self.max > self.min
        }
    }
}

/// Bytes a streaming pass or a block read asks for at once: large enough
/// to amortise the system call, small enough to keep resident memory flat.
const CHUNK_BYTES: usize = 8 << 20;

/// A raw voxel file read in place with positioned reads.
#[derive(Debug)]
pub struct RawFile {
    pub path: PathBuf,
    name: String,
    file: File,
    dims: [usize; 3],
    spacing: [f64; 3],
    pub sample: Sample,
    pub big_endian: bool,
    /// Byte offset of voxel (0,0,0) (a header before the data).
    pub offset: u64,
    /// Value = slope·stored + intercept (NIfTI's scl_slope/scl_inter;
    /// (1, 0) elsewhere), before the range is applied.
    pub scale: (f64, f64),
    /// For non-8-bit (or scaled) samples: the range mapped onto 0..255
    /// (or 0..65535).
    pub rescale: Option<Rescale>,
    /// The width voxels are stored at ([`RawFile::with_voxel`]).
    pub voxel: Voxel,
}

/// `a·b·…` in u64, or an error naming what overflowed.
pub fn checked_bytes(dims: [usize; 3], bytes_per: usize, what: &str) -> Result<u64> {
    dims.iter()
        .try_fold(bytes_per as u64, |a, &d| a.checked_mul(d as u64))
        .ok_or_else(|| {
            KernelError::BadVolume(format!(
                "{what}: {}x{}x{} voxels of {bytes_per} bytes overflow 64 bits",
                dims[0], dims[1], dims[2]
            ))
        })
}

impl RawFile {
    /// Opens a raw file of `dims` samples at `offset` and checks its
    /// length. The name is the file stem.
    pub fn open(
        path: &Path,
        dims: [usize; 3],
        spacing: [f64; 3],
        sample: Sample,
        big_endian: bool,
        offset: u64,
    ) -> Result<Self> {
        check_dims(dims).map_err(|e| KernelError::bad_file(path, e.to_string()))?;
        check_spacing(spacing).map_err(|e| KernelError::bad_file(path, e.to_string()))?;
        let want = checked_bytes(dims, sample.bytes(), &path.display().to_string())?;
        let file = File::open(path).map_err(|e| KernelError::io(path, e))?;
        let have = file
            .metadata()
            .map_err(|e| KernelError::io(path, e))?
            .len()
            .saturating_sub(offset);
        if have != want {
            return Err(KernelError::bad_file(
                path,
                format!(
                    "dims {}x{}x{} need {want} bytes of {} voxels, but the file has {have} bytes{} ({})",
                    dims[0],
                    dims[1],
                    dims[2],
                    sample.name(),
                    if offset > 0 {
                        format!(" after its {offset}-byte header")
                    } else {
                        String::new()
                    },
                    if have < want {
                        "truncated or wrong dims"
                    } else {
                        "too long: wrong dims or type"
                    }
                ),
            ));
        }
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(RawFile {
            path: path.to_path_buf(),
            name,
            file,
            dims,
            spacing,
            sample,
            big_endian,
            offset,
            scale: (1.0, 0.0),
            rescale: None,
            voxel: Voxel::U8,
        })
    }

    /// Applies a slope and intercept to the stored values (then they
    /// need a range, even if 8-bit).
    pub fn scaled(mut self, slope: f64, intercept: f64) -> Result<Self> {
        if !(slope.is_finite() && intercept.is_finite() && slope != 0.0) {
            return Err(KernelError::bad_file(
                &self.path,
                format!("scaling slope {slope} and intercept {intercept} must be finite, slope non-zero"),
            ));
        }
        self.scale = (slope, intercept);
        Ok(self)
    }

    /// True when the stored bytes are the 8-bit voxels themselves.
    fn plain_bytes(&self) -> bool {
        self.sample == Sample::U8 && self.scale == (1.0, 0.0)
    }

    fn value(&self, c: &[u8]) -> f64 {
        let v = self.sample.decode(c, self.big_endian);
        if self.scale == (1.0, 0.0) {
            v
        } else {
            self.scale.0 * v + self.scale.1
        }
    }

    /// Uses this name instead of the file stem (a header's name).
    pub fn named(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// Fixes the range of non-8-bit samples: the given one (checked), else
    /// the data's min and max from one streaming pass. 8-bit data keep
    /// their values; a range given for them is an error (it would change
    /// nothing).
    pub fn with_range(mut self, range: Option<(f64, f64)>) -> Result<Self> {
        if self.plain_bytes() {
            if let Some((lo, hi)) = range {
                return Err(KernelError::BadParam(format!(
                    "--range {lo},{hi}: {} holds 8-bit values, used as they are; --range maps u16, i16 and f32 data onto 0..255",
                    self.path.display()
                )));
            }
            return Ok(self);
        }
        self.rescale = Some(match range {
            Some((lo, hi)) => {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(KernelError::BadParam(format!(
                        "--range {lo},{hi} must be two finite values with lo < hi"
                    )));
                }
                Rescale { min: lo, max: hi }
            }
            None => self.scan_range()?,
        });
        Ok(self)
    }

    /// Chooses the stored width: `voxel` when given, else the automatic
    /// rule — 16 bits where 8 would lose values
    /// ([`Rescale::needs_16_bits`]: integer data spanning more than 256
    /// levels, real-valued data), 8 otherwise (8-bit data, narrow integer
    /// ranges). Call after [`RawFile::with_range`]. 8-bit data stored as
    /// u16 are v·257 (0 → 0, 255 → 65535: the same levels).
    pub fn with_voxel(mut self, voxel: Option<Voxel>) -> Self {
        self.voxel = voxel.unwrap_or(match self.rescale {
            Some(r) if r.needs_16_bits(self.sample, self.scale) => Voxel::U16,
            _ => Voxel::U8,
        });
        self
    }

    /// Min and max of every voxel, streaming (bounded memory); a voxel
    /// that is not finite is an error naming its index.
    pub fn scan_range(&self) -> Result<Rescale> {
        let b = self.sample.bytes();
        let total = checked_bytes(self.dims, b, "volume")?;
        let mut buf = vec![0u8; CHUNK_BYTES - CHUNK_BYTES % b];
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut at = 0u64;
        while at < total {
            let n = ((total - at) as usize).min(buf.len());
            self.file
                .read_exact_at(&mut buf[..n], self.offset + at)
                .map_err(|e| KernelError::io(&self.path, e))?;
            for (k, c) in buf[..n].chunks_exact(b).enumerate() {
                let v = self.value(c);
                if !v.is_finite() {
                    return Err(KernelError::bad_file(
                        &self.path,
                        format!("voxel {} is not finite", at / b as u64 + k as u64),
                    ));
                }
                min = min.min(v);
                max = max.max(v);
            }
            at += n as u64;
        }
        Ok(Rescale { min, max })
    }

    /// Reads the whole volume into memory (the single-machine path).
    pub fn read_all(&self) -> Result<Volume> {
        let d = self.dims;
        let bw = self.voxel.bytes();
        let mut data = vec![0u8; d[0] * d[1] * d[2] * bw];
        let plane = d[0] * d[1] * bw;
        for z in 0..d[2] {
            self.read_block(z, 0..d[1], 0..d[0], &mut data[z * plane..(z + 1) * plane])?;
        }
        Volume::from_bytes(self.name.clone(), d, self.spacing, self.voxel, data)
            .map_err(|e| KernelError::bad_file(&self.path, e.to_string()))
    }
}

/// Runs of bytes [`RawFile::identity`] hashes, evenly spaced from the
/// file's first byte to its last, and their length: 256 KiB, a
/// millisecond's read, of which a changed volume would have to keep every
/// byte to pass as the old one.
const IDENTITY_SAMPLES: u64 = 64;
const IDENTITY_RUN: u64 = 4096;

impl VoxelSource for RawFile {
    fn name(&self) -> &str {
        &self.name
    }
    fn identity(&self) -> Result<Option<String>> {
        // The file's length and a hash of IDENTITY_SAMPLES runs of its
        // bytes spread over it, not its modification time: a copy of the
        // volume on every node's own disk is the same input (a `cp`
        // without `-p` gives it a new time). A file rewritten in place
        // with the same length and the same bytes at every sampled run
        // passes; a summary that misses a change still only misplaces
        // planes (every split renders the same image).
        let io = |e| KernelError::io(&self.path, e);
        let len = self.file.metadata().map_err(io)?.len();
        let run = IDENTITY_RUN.min(len) as usize;
        let mut h = crc32fast::Hasher::new();
        let mut buf = vec![0u8; run];
        for k in 0..IDENTITY_SAMPLES {
            let at = (len - run as u64) * k / (IDENTITY_SAMPLES - 1);
            self.file.read_exact_at(&mut buf, at).map_err(io)?;
            h.update(&buf);
        }
        Ok(Some(format!(
            "{len} bytes, sampled CRC-32 {:08x}; {:?} samples{} from byte {}, scale {:?}, rescale {:?}, stored as {:?}",
            h.finalize(),
            self.sample,
            if self.big_endian { " big-endian" } else { "" },
            self.offset,
            self.scale,
            self.rescale.map(|r| (r.min, r.max)),
            self.voxel
        )))
    }
    fn data_units(&self) -> Option<crate::transfer::DataUnits> {
        self.rescale.map(|r| crate::transfer::DataUnits {
            min: r.min,
            max: r.max,
        })
    }
    fn dims(&self) -> [usize; 3] {
        self.dims
    }
    fn spacing(&self) -> [f64; 3] {
        self.spacing
    }
    fn voxel(&self) -> Voxel {
        self.voxel
    }
    fn read_block(&self, z: usize, y: Range<usize>, x: Range<usize>, out: &mut [u8]) -> Result<()> {
        let d = self.dims;
        let b = self.sample.bytes();
        let w = x.len();
        let at = |yy: usize, xx: usize| self.offset + (((z * d[1] + yy) * d[0] + xx) * b) as u64;
        let io = |e| KernelError::io(&self.path, e);
        if self.plain_bytes() && self.voxel == Voxel::U16 {
            // 8-bit values widened: v·257.
            let mut bytes = vec![0u8; w * y.len()];
            for (r, yy) in y.clone().enumerate() {
                self.file
                    .read_exact_at(&mut bytes[r * w..(r + 1) * w], at(yy, x.start))
                    .map_err(io)?;
            }
            for (o, &v) in out.chunks_exact_mut(2).zip(&bytes) {
                o.copy_from_slice(&(v as u16 * 257).to_le_bytes());
            }
            return Ok(());
        }
        if self.plain_bytes() {
            if w == d[0] {
                // Whole rows are contiguous: one read for the block.
                return self.file.read_exact_at(out, at(y.start, 0)).map_err(io);
            }
            if w * WHOLE_ROWS_BELOW >= d[0] {
                // Most of each row: whole rows in one read, then the part
                // kept, instead of one system call per row (a Kd box of
                // half the width read 512 bytes a call).
                let mut rows = vec![0u8; d[0] * y.len()];
                self.file
                    .read_exact_at(&mut rows, at(y.start, 0))
                    .map_err(io)?;
                for (o, r) in out.chunks_exact_mut(w).zip(rows.chunks_exact(d[0])) {
                    o.copy_from_slice(&r[x.clone()]);
                }
                return Ok(());
            }
            for (r, yy) in y.enumerate() {
                self.file
                    .read_exact_at(&mut out[r * w..(r + 1) * w], at(yy, x.start))
                    .map_err(io)?;
            }
            return Ok(());
        }
        let rs = self.rescale.ok_or_else(|| {
            KernelError::BadParam(format!(
                "{}: {} data need a value range before they are read",
                self.path.display(),
                self.sample.name()
            ))
        })?;
        let mut raw = vec![0u8; w * b];
        let ob = self.voxel.bytes();
        for (r, yy) in y.enumerate() {
            self.file
                .read_exact_at(&mut raw, at(yy, x.start))
                .map_err(io)?;
            let row = out[r * w * ob..(r + 1) * w * ob]
                .chunks_exact_mut(ob)
                .zip(raw.chunks_exact(b));
            for (k, (o, c)) in row.enumerate() {
                let v = self.value(c);
                if !v.is_finite() {
                    return Err(KernelError::bad_file(
                        &self.path,
                        format!("voxel ({}, {yy}, {z}) is not finite", x.start + k),
                    ));
                }
                match self.voxel {
                    Voxel::U8 => o[0] = rs.to_u8(v),
                    Voxel::U16 => o.copy_from_slice(&rs.to_u16(v).to_le_bytes()),
                }
            }
        }
        Ok(())
    }
}

/// The decompressed bytes of a gzip file (from byte `offset` of it), as a
/// raw file that can be read in place: compressed data cannot be seeked,
/// so they are decompressed once, streaming, into a cache and every later
/// read — by any rank, in any run — uses the cache. The cache sits in
/// `IVR_CACHE_DIR` if set, else beside the input (`<input>.ivr-cache`);
/// it is rebuilt when the input is newer. Ranks that start together agree
/// through a lock file: one decompresses, the others wait for the rename.
pub fn decompressed(path: &Path, offset: u64) -> Result<PathBuf> {
    use std::io::{Read, Seek, SeekFrom, Write};
    let io = |e| KernelError::io(path, e);
    let meta = std::fs::metadata(path).map_err(io)?;
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let cache = match std::env::var_os("IVR_CACHE_DIR") {
        Some(d) => PathBuf::from(d).join(format!("{name}.{}.ivr-cache", meta.len())),
        None => path.with_file_name(format!("{name}.ivr-cache")),
    };
    let fresh = |c: &Path| {
        std::fs::metadata(c)
            .and_then(|m| Ok(m.modified()? >= meta.modified()?))
            .unwrap_or(false)
    };
    if fresh(&cache) {
        return Ok(cache);
    }
    let lock = cache.with_extension("ivr-cache.lock");
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&lock)
    {
        Ok(_) => {
            let result = (|| -> Result<()> {
                let mut f = File::open(path).map_err(io)?;
                f.seek(SeekFrom::Start(offset)).map_err(io)?;
                let mut gz = flate2::read::MultiGzDecoder::new(std::io::BufReader::new(f));
                let tmp = crate::image::temp_beside(&cache);
                let out = File::create(&tmp).map_err(|e| KernelError::io(&tmp, e))?;
                let mut out = std::io::BufWriter::with_capacity(CHUNK_BYTES, out);
                let mut buf = vec![0u8; CHUNK_BYTES];
                loop {
                    let n = gz.read(&mut buf).map_err(|e| {
                        let _ = std::fs::remove_file(&tmp);
                        KernelError::bad_file(path, format!("not valid gzip data: {e}"))
                    })?;
                    if n == 0 {
                        break;
                    }
                    out.write_all(&buf[..n]).map_err(|e| {
                        let _ = std::fs::remove_file(&tmp);
                        KernelError::io(&tmp, e)
                    })?;
                }
                out.flush().map_err(|e| KernelError::io(&tmp, e))?;
                drop(out);
                std::fs::rename(&tmp, &cache).map_err(|e| KernelError::io(&cache, e))
            })();
            let _ = std::fs::remove_file(&lock);
            result?;
            Ok(cache)
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            // Another rank is decompressing: wait for it.
            let t = std::time::Instant::now();
            while lock.exists() {
                if t.elapsed() > CACHE_WAIT {
                    return Err(KernelError::bad_file(
                        &lock,
                        format!(
                            "waited {} s for another process to decompress {}; remove the lock if none is running",
                            CACHE_WAIT.as_secs(),
                            path.display()
                        ),
                    ));
                }
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            if fresh(&cache) {
                Ok(cache)
            } else {
                Err(KernelError::bad_file(
                    path,
                    "the process decompressing it failed (see its error)".to_string(),
                ))
            }
        }
        Err(e) => Err(KernelError::io(&lock, e)),
    }
}

/// How long a rank waits for another to decompress an input (a 8 GiB
/// gzip takes about a minute).
const CACHE_WAIT: std::time::Duration = std::time::Duration::from_secs(1800);
