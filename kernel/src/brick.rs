//! Rank files: one lattice per file, a small versioned header followed by
//! the samples, memory-mapped at render time with no copy.
//!
//! Layout 0 is linear (x fastest, padding included). The header carries
//! the lattice's origin and per-axis stride in the global voxel grid, the
//! whole volume's dims and spacing, the box the rank owns and the ray-step
//! factor of its lattice, so a file is a self-describing piece of a scene.
//! Everything is checked before a byte of voxel data is trusted: magic,
//! version, header checksum, sizes against the file length, and a data
//! checksum.
use crate::domain::Domain;
use crate::volume::{Lattice, LatticeDesc};
use crate::{KernelError, Result};
use bytemuck::{Pod, Zeroable};
use std::path::Path;

/// File magic.
pub const MAGIC: [u8; 8] = *b"IVRBRICK";
/// Format version.
pub const VERSION: u32 = 1;
/// Linear layout.
pub const LAYOUT_LINEAR: u32 = 0;

/// The on-disk header (little-endian, 208 bytes, no implicit padding).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct BrickHeader {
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
    pub value_min: u8,
    pub value_max: u8,
    pub _pad: [u8; 6],
    pub data_len: u64,
    pub data_checksum: u64,
    pub header_checksum: u64,
}

/// Header size in bytes.
pub const HEADER_LEN: usize = std::mem::size_of::<BrickHeader>();

/// FNV-1a, 64 bit: cheap and enough to catch truncation and corruption.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

impl BrickHeader {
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
        }
    }
    fn checksum(&self) -> u64 {
        fnv1a(&bytemuck::bytes_of(self)[..HEADER_LEN - 8])
    }
}

/// Writes a lattice file atomically.
#[allow(clippy::too_many_arguments)] // each is one header field group
pub fn write(
    path: &Path,
    desc: &LatticeDesc,
    data: &[u8],
    volume_dims: [usize; 3],
    spacing: [f64; 3],
    domain: &Domain,
    lattice_step: f64,
    rank: u32,
) -> Result<()> {
    assert_eq!(desc.len(), data.len());
    let enc = |v: f64, open: i64| if v.is_finite() { v as i64 } else { open };
    let (mn, mx) = data
        .iter()
        .fold((255u8, 0u8), |(a, b), &v| (a.min(v), b.max(v)));
    let mut h = BrickHeader {
        magic: MAGIC,
        version: VERSION,
        layout: LAYOUT_LINEAR,
        dims: desc.dims.map(|v| v as u32),
        brick: 0,
        origin: desc.origin,
        stride: desc.stride,
        volume_dims: volume_dims.map(|v| v as u32),
        rank,
        spacing,
        owned_lo: domain.lo.map(|v| enc(v, i64::MIN)),
        owned_hi: domain.hi.map(|v| enc(v, i64::MAX)),
        lattice_step,
        value_min: mn,
        value_max: mx,
        _pad: [0; 6],
        data_len: data.len() as u64,
        data_checksum: fnv1a(data),
        header_checksum: 0,
    };
    h.header_checksum = h.checksum();
    let mut bytes = Vec::with_capacity(HEADER_LEN + data.len());
    bytes.extend_from_slice(bytemuck::bytes_of(&h));
    bytes.extend_from_slice(data);
    crate::image::write_atomic(path, &bytes)
}

/// A memory-mapped lattice file.
pub struct BrickFile {
    pub header: BrickHeader,
    map: memmap2::Mmap,
}

impl BrickFile {
    /// Maps and validates a file.
    pub fn open(path: &Path) -> Result<Self> {
        let bad = |m: String| KernelError::bad_file(path, m);
        let f = std::fs::File::open(path).map_err(|e| KernelError::io(path, e))?;
        // Safety: the file is opened read-only and ivr never writes a rank
        // file in place (writes go to a temporary name and are renamed),
        // so the mapping does not change under us during a frame.
        let map = unsafe { memmap2::Mmap::map(&f) }.map_err(|e| KernelError::io(path, e))?;
        if map.len() < HEADER_LEN {
            return Err(bad(format!(
                "{} bytes is too short for a rank file header ({HEADER_LEN} bytes)",
                map.len()
            )));
        }
        let h: BrickHeader = bytemuck::pod_read_unaligned(&map[..HEADER_LEN]);
        if h.magic != MAGIC {
            return Err(bad("not an ivr rank file (bad magic)".into()));
        }
        if h.version != VERSION {
            return Err(bad(format!(
                "rank file version {} is not supported (this ivr reads version {VERSION})",
                h.version
            )));
        }
        if h.header_checksum != h.checksum() {
            return Err(bad(
                "header checksum mismatch: the header is corrupted".into()
            ));
        }
        if h.layout != LAYOUT_LINEAR {
            return Err(bad(format!("unknown layout {}", h.layout)));
        }
        let n = h.dims.iter().map(|&d| d as u64).product::<u64>();
        if n != h.data_len || h.data_len != (map.len() - HEADER_LEN) as u64 {
            return Err(bad(format!(
                "header says {} samples ({}x{}x{}) but the file holds {} bytes after the header (truncated?)",
                h.data_len,
                h.dims[0],
                h.dims[1],
                h.dims[2],
                map.len() - HEADER_LEN
            )));
        }
        if h.stride.iter().any(|&s| !(1..=1 << 20).contains(&s))
            || h.dims.iter().any(|&d| d < 4)
            || !h.lattice_step.is_finite()
        {
            return Err(bad("header has impossible strides, dims or step".into()));
        }
        if fnv1a(&map[HEADER_LEN..]) != h.data_checksum {
            return Err(bad(
                "data checksum mismatch: the voxel data is corrupted".into()
            ));
        }
        Ok(BrickFile { header: h, map })
    }

    /// The samples as a lattice (borrowed from the mapping).
    pub fn lattice(&self) -> Lattice<'_> {
        Lattice {
            desc: self.header.desc(),
            data: &self.map[HEADER_LEN..],
        }
    }
}
