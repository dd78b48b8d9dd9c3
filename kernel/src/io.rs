//! Reading volumes: headerless raw u8 files and detached NRRD headers.
//! Both become a [`RawFile`] (positioned reads, see `source.rs`), so a
//! rank can read its share in place and the whole-volume readers here are
//! the same code reading everything.
pub use crate::source::Rescale;
use crate::source::{RawFile, Sample};
use crate::volume::{check_dims, check_spacing, Volume};
use crate::{KernelError, Result};
use std::path::Path;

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
    // The header ends at the first empty line; an attached `.nrrd` has its
    // data right after it. Read only that much (the data may be huge).
    let (text, data_at) = read_header(path)?;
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
    let mut directions = None;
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
            "space directions" => directions = Some(v.to_string()),
            "encoding" => enc = Some(v.to_string()),
            "endian" => endian = v.to_string(),
            "data file" | "datafile" => file = Some(v.to_string()),
            _ => {}
        }
    }
    if dim != Some(3) {
        let said = dim.map_or("nothing".to_string(), |d| d.to_string());
        return Err(bad(format!("dimension must be 3, header says {said}")));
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
    let spacing = match (spacings, directions) {
        (Some(_), Some(_)) => {
            return Err(bad(
                "both 'spacings' and 'space directions' are given (NRRD allows one of them)".into(),
            ))
        }
        (Some(s), None) if s.len() == 3 => [s[0], s[1], s[2]],
        (Some(s), None) => {
            return Err(bad(format!(
                "spacings must have 3 entries, got {}",
                s.len()
            )))
        }
        (None, Some(d)) => space_directions(&d).map_err(bad)?,
        (None, None) => [1.0; 3],
    };
    check_spacing(spacing).map_err(|e| bad(e.to_string()))?;
    let gzip = match enc.as_deref() {
        Some("raw") => false,
        Some("gzip") | Some("gz") => true,
        Some(e) => {
            return Err(bad(format!(
                "encoding '{e}' is not supported (raw or gzip)"
            )))
        }
        None => return Err(bad("no 'encoding' field (raw or gzip)".into())),
    };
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
    // Detached data (`data file:`), else attached after the header.
    let (data_path, offset) = match file {
        Some(f) => (path.parent().unwrap_or(Path::new(".")).join(f), 0),
        None => (
            path.to_path_buf(),
            data_at
                .ok_or_else(|| bad("no 'data file' field and no data after the header".into()))?,
        ),
    };
    let (data_path, offset) = if gzip {
        (crate::source::decompressed(&data_path, offset)?, 0)
    } else {
        (data_path, offset)
    };
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    RawFile::open(&data_path, dims, spacing, sample, big, offset)?
        .named(name)
        .with_range(range)
}

/// The text of a header up to its first empty line, and the byte offset
/// after that line (where attached data begin), reading at most 64 KiB.
fn read_header(path: &Path) -> Result<(String, Option<u64>)> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| KernelError::io(path, e))?;
    let mut buf = Vec::new();
    f.by_ref()
        .take(64 << 10)
        .read_to_end(&mut buf)
        .map_err(|e| KernelError::io(path, e))?;
    let end = buf
        .windows(2)
        .position(|w| w == b"\n\n")
        .map(|p| (p + 1, p + 2))
        .or_else(|| {
            buf.windows(4)
                .position(|w| w == b"\r\n\r\n")
                .map(|p| (p + 2, p + 4))
        });
    let (text_end, data) = match end {
        Some((t, d)) => (t, Some(d as u64)),
        None => (buf.len(), None),
    };
    let text = String::from_utf8_lossy(&buf[..text_end]).into_owned();
    Ok((text, data))
}

/// NIfTI-1 (`.nii`, `.nii.gz`): the 348-byte header (either byte order),
/// datatype u8/i16/u16/f32, voxel size from the sform, the qform or
/// pixdim ([`nifti_spacing`]), scl_slope/scl_inter
/// applied before the range. A `.nii.gz` is decompressed once into a
/// cache (`source::decompressed`).
pub fn open_nifti(path: &Path, range: Option<(f64, f64)>) -> Result<RawFile> {
    use std::io::Read;
    let bad = |m: String| KernelError::bad_file(path, m);
    let gz = path.to_string_lossy().ends_with(".gz");
    let data_path = if gz {
        crate::source::decompressed(path, 0)?
    } else {
        path.to_path_buf()
    };
    let mut h = [0u8; 348];
    std::fs::File::open(&data_path)
        .and_then(|mut f| f.read_exact(&mut h))
        .map_err(|e| bad(format!("too short for a NIfTI-1 header (348 bytes): {e}")))?;
    let big = match (
        i32::from_le_bytes([h[0], h[1], h[2], h[3]]),
        i32::from_be_bytes([h[0], h[1], h[2], h[3]]),
    ) {
        (348, _) => false,
        (_, 348) => true,
        _ => return Err(bad("not a NIfTI-1 file (sizeof_hdr is not 348)".into())),
    };
    if &h[344..347] != b"n+1" {
        return Err(bad(format!(
            "magic {:?} is not a single-file NIfTI-1 (n+1); .hdr/.img pairs are not read",
            String::from_utf8_lossy(&h[344..348])
        )));
    }
    let i16_at = |o: usize| {
        let b = [h[o], h[o + 1]];
        if big {
            i16::from_be_bytes(b)
        } else {
            i16::from_le_bytes(b)
        }
    };
    let f32_at = |o: usize| {
        let b = [h[o], h[o + 1], h[o + 2], h[o + 3]];
        (if big {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }) as f64
    };
    let dim: Vec<i16> = (0..8).map(|k| i16_at(40 + 2 * k)).collect();
    let extra_ok = (4..=dim[0].clamp(3, 7) as usize).all(|k| dim[k] <= 1);
    if !(3..=7).contains(&dim[0]) || !extra_ok || dim[1..4].iter().any(|&v| v < 1) {
        return Err(bad(format!(
            "dim {:?} is not a 3D volume (a 4D series must have one time point)",
            &dim[..=dim[0].clamp(0, 7) as usize]
        )));
    }
    let dims = [dim[1] as usize, dim[2] as usize, dim[3] as usize];
    let sample = match i16_at(70) {
        2 => Sample::U8,
        4 => Sample::I16,
        512 => Sample::U16,
        16 => Sample::F32,
        t => {
            return Err(bad(format!(
                "NIfTI datatype {t} is not supported (2 uint8, 4 int16, 512 uint16, 16 float32)"
            )))
        }
    };
    let sp = [f32_at(80), f32_at(84), f32_at(88)];
    let spacing = nifti_spacing(
        sp,
        (i16_at(252), i16_at(254)),
        [f32_at(256), f32_at(260), f32_at(264)],
        [0, 1, 2].map(|r| [0, 1, 2].map(|c| f32_at(280 + 16 * r + 4 * c))),
    )
    .map_err(bad)?;
    let vox_offset = f32_at(108);
    if !(vox_offset.is_finite() && vox_offset >= 348.0) {
        return Err(bad(format!("vox_offset {vox_offset} must be at least 348")));
    }
    let (slope, inter) = (f32_at(112), f32_at(116));
    let name = path
        .file_name()
        .map(|s| {
            s.to_string_lossy()
                .trim_end_matches(".gz")
                .trim_end_matches(".nii")
                .to_string()
        })
        .unwrap_or_default();
    let f = RawFile::open(&data_path, dims, spacing, sample, big, vox_offset as u64)?.named(name);
    // scl_slope 0 means "no scaling" (NIfTI-1).
    let f = if slope != 0.0 && slope.is_finite() && (slope, inter) != (1.0, 0.0) {
        f.scaled(slope, if inter.is_finite() { inter } else { 0.0 })?
    } else {
        f
    };
    f.with_range(range)
}

/// The voxel spacing of an NRRD `space directions` field (#12; how 3D
/// Slicer and ITK write it): one vector per axis, `(0.5,0,0) (0,0.5,0)
/// (0,0,2)`. Only an axis-aligned frame can be rendered as it is: axis k's
/// vector must lie along world axis k, and its length is the spacing. A
/// negative direction (RAS/LPS flips, common in medical data) keeps the
/// length: the image is then a mirror of the patient's view on that axis,
/// as in every renderer that ignores orientation; a rotated or permuted
/// frame is an error (resampling it is not done here).
pub fn space_directions(v: &str) -> std::result::Result<[f64; 3], String> {
    let mut vecs = Vec::new();
    let mut rest = v.trim();
    while !rest.is_empty() {
        if rest.starts_with("none") {
            return Err(format!(
                "space directions '{v}': 'none' marks a non-spatial axis, but all 3 axes of a volume are spatial"
            ));
        }
        let open = rest
            .strip_prefix('(')
            .ok_or_else(|| format!("space directions '{v}': want (x,y,z) (x,y,z) (x,y,z)"))?;
        let close = open
            .find(')')
            .ok_or_else(|| format!("space directions '{v}': a '(' without ')'"))?;
        let comps = open[..close]
            .split(',')
            .map(|c| c.trim().parse::<f64>())
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|_| {
                format!(
                    "space directions '{v}': '{}' is not 3 numbers",
                    &open[..close]
                )
            })?;
        vecs.push(comps);
        rest = open[close + 1..].trim_start();
    }
    if vecs.len() != 3 || vecs.iter().any(|c| c.len() != 3) {
        return Err(format!(
            "space directions '{v}': want 3 vectors of 3 components (a 3D volume in 3D space)"
        ));
    }
    let axes = [0, 1, 2].map(|k| [vecs[k][0], vecs[k][1], vecs[k][2]]);
    aligned_spacing(&axes, &format!("space directions '{v}'"))
}

/// Off-axis parts of an axis (relative to its length) below which it
/// counts as axis-aligned: NIfTI stores f32, and a matrix computed from
/// angles of 0 or 90° in single precision is off by about 1e-7; NRRD
/// writers print such floats too. A real rotation of 0.01° is 1.7e-4.
const AXIS_TOLERANCE: f64 = 1e-4;

/// The voxel spacing of three axis vectors in world units (NRRD space
/// directions, NIfTI sform or qform axes): each must lie along its own
/// world axis (a flip keeps its length) and have a positive finite
/// length; `what` names the field in the error.
fn aligned_spacing(axes: &[[f64; 3]; 3], what: &str) -> std::result::Result<[f64; 3], String> {
    let mut spacing = [0.0; 3];
    for (k, v) in axes.iter().enumerate() {
        let len = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(v.iter().all(|x| x.is_finite()) && len > 0.0) {
            return Err(format!(
                "{what} gives axis {k} a voxel size of {len} ({v:?}): it must be positive and finite"
            ));
        }
        let off: f64 = (0..3).filter(|&a| a != k).map(|a| v[a].abs()).sum();
        if off > AXIS_TOLERANCE * len {
            return Err(format!(
                "{what} turns axis {k} to ({:.4}, {:.4}, {:.4}), not along world axis {k}; rotated or permuted frames are not supported (resample the volume to an axis-aligned grid first)",
                v[0], v[1], v[2]
            ));
        }
        spacing[k] = v[k].abs();
    }
    Ok(spacing)
}

/// The voxel size of a NIfTI-1 header (#12: geometry never silently
/// wrong). With an sform (sform_code > 0, which NIfTI readers prefer) its
/// columns are the axes; else with a qform (qform_code > 0) the quaternion
/// (b, c, d) rotates axes of the pixdim lengths; with neither, pixdim as
/// it is (Analyze). The axes must be aligned with the world's, each along
/// its own (a negative one, a flip, keeps its length: not mirrored, as an
/// NRRD's); a rotated or permuted frame, and a voxel size that is zero,
/// negative in an sform's length or not finite, are errors (not resampled,
/// not guessed: pixdim 0 used to become 1).
pub fn nifti_spacing(
    pixdim: [f64; 3],
    (qform, sform): (i16, i16),
    quatern: [f64; 3],
    srow: [[f64; 3]; 3],
) -> std::result::Result<[f64; 3], String> {
    let axes: [[f64; 3]; 3] = if sform > 0 {
        // Column k of the 3×3 part is axis k in world units.
        [0, 1, 2].map(|k| [srow[0][k], srow[1][k], srow[2][k]])
    } else if qform > 0 {
        let [b, c, d] = quatern;
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let r = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - c * c - b * b,
            ],
        ];
        [0, 1, 2].map(|k| [0, 1, 2].map(|i| r[i][k] * pixdim[k].abs()))
    } else {
        [0, 1, 2].map(|k| {
            let mut v = [0.0; 3];
            v[k] = pixdim[k];
            v
        })
    };
    let what = if sform > 0 {
        "sform"
    } else if qform > 0 {
        "qform"
    } else {
        "pixdim"
    };
    aligned_spacing(&axes, &format!("the {what}"))
}
