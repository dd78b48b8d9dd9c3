//! Reading volumes: headerless raw u8 files and detached NRRD headers.
//! Both become a [`RawFile`] (positioned reads, see `source.rs`), so a
//! rank can read its share in place and the whole-volume readers here are
//! the same code reading everything.
pub use crate::source::Rescale;
use crate::source::{RawFile, Sample};
use crate::volume::{check_dims, check_spacing, Volume};
use crate::{KernelError, Result};
use std::path::{Path, PathBuf};

/// Reads a raw u8 volume, x fastest; the file must hold exactly X·Y·Z bytes.
pub fn read_raw(path: &Path, dims: [usize; 3], spacing: [f64; 3]) -> Result<Volume> {
    RawFile::open(path, dims, spacing, Sample::U8, false, 0)?.read_all()
}

/// Reads a detached NRRD header (`.nhdr`) for raw u8/u16/i16/f32 data and
/// rescales the data linearly to u8 (min → 0, max → 255; u8 data is kept
/// as it is).
pub fn read_nhdr(path: &Path) -> Result<(Volume, Rescale)> {
    let f = open_nhdr(path, None)?;
    let r = f.rescale.unwrap_or(Rescale {
        min: 0.0,
        max: 255.0,
    });
    Ok((f.read_all()?, r))
}

/// Opens the data a detached NRRD header describes for reading in place;
/// non-8-bit data get `range`, else the range of one streaming pass.
pub fn open_nhdr(path: &Path, range: Option<(f64, f64)>) -> Result<RawFile> {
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
    let sample = match ty.as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => Sample::U8,
        "ushort" | "unsigned short" | "uint16" | "uint16_t" | "unsigned short int" => Sample::U16,
        "short" | "signed short" | "int16" | "int16_t" | "short int" | "signed short int" => {
            Sample::I16
        }
        "float" => Sample::F32,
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
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    RawFile::open(&data_path, dims, spacing, sample, big, 0)?
        .named(name)
        .with_range(range)
}
