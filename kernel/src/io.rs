//! Reading volumes: headerless raw u8 files and detached NRRD headers.
use crate::volume::{check_dims, check_spacing, Volume};
use crate::{KernelError, Result};
use std::path::{Path, PathBuf};

fn file_len(path: &Path) -> Result<u64> {
    Ok(std::fs::metadata(path)
        .map_err(|e| KernelError::io(path, e))?
        .len())
}

/// Reads a raw u8 volume, x fastest; the file must hold exactly X·Y·Z bytes.
pub fn read_raw(path: &Path, dims: [usize; 3], spacing: [f64; 3]) -> Result<Volume> {
    check_dims(dims).map_err(|e| KernelError::bad_file(path, e.to_string()))?;
    check_spacing(spacing).map_err(|e| KernelError::bad_file(path, e.to_string()))?;
    let want = (dims[0] * dims[1] * dims[2]) as u64;
    let have = file_len(path)?;
    if have != want {
        return Err(KernelError::bad_file(
            path,
            format!(
                "dims {}x{}x{} need {want} bytes of u8 voxels, but the file has {have} bytes ({})",
                dims[0],
                dims[1],
                dims[2],
                if have < want {
                    "truncated or wrong dims"
                } else {
                    "too long: wrong dims or not u8"
                }
            ),
        ));
    }
    let data = std::fs::read(path).map_err(|e| KernelError::io(path, e))?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Volume::new(name, dims, spacing, data).map_err(|e| KernelError::bad_file(path, e.to_string()))
}

/// What an NRRD read reports besides the volume: the value range that was
/// mapped linearly onto 0..255.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescale {
    pub min: f64,
    pub max: f64,
}

/// Reads a detached NRRD header (`.nhdr`) for raw u8/u16/i16/f32 data and
/// rescales the data linearly to u8 (min → 0, max → 255; u8 data is kept
/// as it is).
pub fn read_nhdr(path: &Path) -> Result<(Volume, Rescale)> {
    let bad = |m: String| KernelError::bad_file(path, m);
    let text = std::fs::read_to_string(path).map_err(|e| KernelError::io(path, e))?;
    let mut lines = text.lines();
    match lines.next() {
        Some(l) if l.starts_with("NRRD") => {}
        _ => {
            return Err(bad(
                "not an NRRD header (first line must start with NRRD)".into()
            ))
        }
    }
    let (mut ty, mut sizes, mut spacings, mut enc, mut endian, mut file, mut dim) =
        (None, None, None, None, String::from("little"), None, None);
    for line in lines {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((k, v)) = line.split_once(':') else {
            continue;
        };
        let v = v.trim_start_matches('=').trim();
        match k.trim() {
            "type" => ty = Some(v.to_string()),
            "dimension" => dim = v.parse::<usize>().ok(),
            "sizes" => {
                sizes = Some(
                    v.split_whitespace()
                        .map(|s| s.parse::<usize>())
                        .collect::<std::result::Result<Vec<_>, _>>()
                        .map_err(|_| bad(format!("bad sizes '{v}'")))?,
                )
            }
            "spacings" => {
                spacings = Some(
                    v.split_whitespace()
                        .map(|s| s.parse::<f64>())
                        .collect::<std::result::Result<Vec<_>, _>>()
                        .map_err(|_| bad(format!("bad spacings '{v}'")))?,
                )
            }
            "encoding" => enc = Some(v.to_string()),
            "endian" => endian = v.to_string(),
            "data file" | "datafile" => file = Some(v.to_string()),
            _ => {}
        }
    }
    if dim != Some(3) {
        return Err(bad(format!("dimension must be 3, header says {dim:?}")));
    }
    let sizes = sizes.ok_or_else(|| bad("no 'sizes' field".into()))?;
    if sizes.len() != 3 {
        return Err(bad(format!(
            "sizes must have 3 entries, got {}",
            sizes.len()
        )));
    }
    let dims = [sizes[0], sizes[1], sizes[2]];
    check_dims(dims).map_err(|e| bad(e.to_string()))?;
    let spacing = match spacings {
        Some(s) if s.len() == 3 => [s[0], s[1], s[2]],
        Some(s) => {
            return Err(bad(format!(
                "spacings must have 3 entries, got {}",
                s.len()
            )))
        }
        None => [1.0; 3],
    };
    check_spacing(spacing).map_err(|e| bad(e.to_string()))?;
    if enc.as_deref() != Some("raw") {
        return Err(bad(format!("encoding {enc:?} is not supported (only raw)")));
    }
    let ty = ty.ok_or_else(|| bad("no 'type' field".into()))?;
    let (bytes, kind) = match ty.as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => (1, 0),
        "ushort" | "unsigned short" | "uint16" | "uint16_t" | "unsigned short int" => (2, 1),
        "short" | "signed short" | "int16" | "int16_t" | "short int" | "signed short int" => (2, 2),
        "float" => (4, 3),
        t => {
            return Err(bad(format!(
                "type '{t}' is not supported (u8, u16, i16, f32)"
            )))
        }
    };
    let big = match endian.as_str() {
        "little" => false,
        "big" => true,
        e => return Err(bad(format!("endian '{e}' must be little or big"))),
    };
    let file = file.ok_or_else(|| bad("no 'data file' field".into()))?;
    let data_path: PathBuf = path.parent().unwrap_or(Path::new(".")).join(&file);
    let n = dims[0] * dims[1] * dims[2];
    let want = (n * bytes) as u64;
    let have = file_len(&data_path)?;
    if have != want {
        return Err(KernelError::bad_file(
            &data_path,
            format!(
                "header {} says {}x{}x{} {ty} = {want} bytes, file has {have}",
                path.display(),
                dims[0],
                dims[1],
                dims[2]
            ),
        ));
    }
    let raw = std::fs::read(&data_path).map_err(|e| KernelError::io(&data_path, e))?;
    let vals: Vec<f64> = match kind {
        0 => raw.iter().map(|&b| b as f64).collect(),
        _ => raw
            .chunks_exact(bytes)
            .map(|c| match (kind, big) {
                (1, false) => u16::from_le_bytes([c[0], c[1]]) as f64,
                (1, true) => u16::from_be_bytes([c[0], c[1]]) as f64,
                (2, false) => i16::from_le_bytes([c[0], c[1]]) as f64,
                (2, true) => i16::from_be_bytes([c[0], c[1]]) as f64,
                (_, false) => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
                (_, true) => f32::from_be_bytes([c[0], c[1], c[2], c[3]]) as f64,
            })
            .collect(),
    };
    if let Some(i) = vals.iter().position(|v| !v.is_finite()) {
        return Err(KernelError::bad_file(
            &data_path,
            format!("voxel {i} is not finite"),
        ));
    }
    let (min, max) = vals
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let data = if kind == 0 {
        raw
    } else {
        let scale = if max > min { 255.0 / (max - min) } else { 0.0 };
        vals.iter()
            .map(|&v| ((v - min) * scale).round().clamp(0.0, 255.0) as u8)
            .collect()
    };
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let vol = Volume::new(name, dims, spacing, data).map_err(|e| bad(e.to_string()))?;
    Ok((vol, Rescale { min, max }))
}
