//! Transfer functions.
//!
//! Scene model: 256 RGBA entries in [0,1] indexed by the (interpolated)
//! voxel value; alpha is the opacity of a segment one voxel long. A step of
//! length `s` voxels uses α_s = 1 − (1 − α)^s (opacity correction). The
//! correction is applied to the 256 entries, which are then premultiplied
//! (colour·α_s) and looked up linearly between entries: this
//! "classified" table is what every renderer, reference included, uses, so
//! the fast paths and the reference agree on the model and differ only in
//! arithmetic. Interpolating premultiplied colour also avoids the colour
//! bleeding of interpolating r,g,b and α separately.
//!
//! The same correction, with `s` = the ratio of a coarser lattice's step to
//! the fine one, is the transfer-function correction of Garcia & Shen 2002,
//! 3.6 (LaMar et al. 1999).
use crate::{KernelError, Result};
use std::path::Path;

/// The piecewise-linear function through (x, value) points (x
/// increasing) at x, constant beyond the ends.
fn piecewise<const N: usize>(pts: &[(f64, [f32; N])], x: f64) -> [f32; N] {
    let j = pts.partition_point(|p| p.0 <= x);
    if j == 0 {
        pts[0].1
    } else if j == pts.len() {
        pts[j - 1].1
    } else {
        let ((a, ca), (b, cb)) = (pts[j - 1], pts[j]);
        let t = if b > a {
            ((x - a) / (b - a)) as f32
        } else {
            1.0
        };
        std::array::from_fn(|c| ca[c] + t * (cb[c] - ca[c]))
    }
}

/// The rows of a transfer-function file: (line index, its values split at
/// commas and blanks), '#' comments and empty lines skipped.
fn rows(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines().enumerate().filter_map(|(ln, line)| {
        let line = line.split('#').next().unwrap_or("").trim();
        (!line.is_empty()).then(|| {
            let vals = line
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|s| !s.is_empty())
                .collect();
            (ln, vals)
        })
    })
}

/// What an 8-bit voxel stands for in the data's own units: inputs of
/// u16, i16 or f32 are mapped onto 0..255 linearly from `min` (→ 0) to
/// `max` (→ 255) (`source::Rescale`), so voxel k is the value
/// min + k·(max − min)/255. Data stored as u8 need none: voxel k is k.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DataUnits {
    pub min: f64,
    pub max: f64,
}

impl DataUnits {
    /// The data value of voxel `k`.
    pub fn value(&self, k: u8) -> f64 {
        self.min + k as f64 * (self.max - self.min) / 255.0
    }
}

/// 256 RGBA entries, straight (not premultiplied) colour, alpha per voxel.
/// A function given by control points in data units also keeps them, so
/// a 16-bit table is evaluated at every one of its entries
/// ([`TransferFunction::table_for`]) rather than interpolated from 256.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    pub table: Vec<[f32; 4]>,
    /// The control points and the units they were read in, when the
    /// function came from them.
    pub points: Option<(ControlPoints, Option<DataUnits>)>,
}

/// Control points (value, r, g, b, a), values increasing.
pub type ControlPoints = Vec<(f64, [f32; 4])>;

/// Names of the built-in presets.
pub const PRESETS: &[&str] = &[
    "hipip",
    "ct-bone",
    "ct-skin",
    "ml",
    "shockwave",
    "skull",
    "mri",
    "shell",
    "gray",
    "opaque",
    "transparent",
    "viridis",
    "inferno",
    "cool-to-warm",
    "grayscale",
];

/// Presets in Hounsfield units (#12): control points in the data's own
/// units, for CT data calibrated in HU (u16, i16 or f32 input, whose
/// values ivr keeps as data units; `--range` does not move them). The
/// presets of [`PRESETS`] are over the value range instead (0..255 is
/// its low to high end, whatever the data's units), so they fit any
/// volume, and these fit any HU CT whatever its range. Values from the
/// standard HU scale: air −1000, fat about −100, water 0, soft tissue
/// 20–80, cancellous bone from about 300, cortical bone above 1000.
pub const HU_PRESETS: &[&str] = &["ct-bone-hu", "ct-skin-hu", "ct-soft-hu"];

/// The control points of a preset of [`HU_PRESETS`].
fn hu_points(name: &str) -> Option<ControlPoints> {
    let p = |v: f64, r: f32, g: f32, b: f32, a: f32| (v, [r, g, b, a]);
    Some(match name {
        // Bone: clear below 150 HU, a faint ramp through cancellous bone,
        // opaque ivory from cortical bone up.
        "ct-bone-hu" => vec![
            p(150.0, 0.0, 0.0, 0.0, 0.0),
            p(300.0, 0.9, 0.6, 0.5, 0.15),
            p(1000.0, 1.0, 0.95, 0.85, 0.9),
            p(3000.0, 1.0, 1.0, 1.0, 0.95),
        ],
        // Skin: the air–tissue boundary (−500 HU, halfway between air and
        // water) as an opaque surface, bone brighter beneath.
        "ct-skin-hu" => vec![
            p(-600.0, 0.0, 0.0, 0.0, 0.0),
            p(-400.0, 0.95, 0.7, 0.6, 0.6),
            p(300.0, 0.95, 0.75, 0.65, 0.6),
            p(1000.0, 1.0, 1.0, 0.95, 0.95),
        ],
        // Soft tissue: fat faint yellow, muscle and organs (20–80 HU)
        // translucent red, bone clear so it does not hide them.
        "ct-soft-hu" => vec![
            p(-200.0, 0.0, 0.0, 0.0, 0.0),
            p(-100.0, 0.9, 0.8, 0.4, 0.02),
            p(0.0, 0.9, 0.8, 0.4, 0.0),
            p(20.0, 0.8, 0.3, 0.25, 0.05),
            p(80.0, 0.9, 0.4, 0.3, 0.1),
            p(150.0, 0.0, 0.0, 0.0, 0.0),
        ],
        _ => return None,
    })
}

/// The opacity a named colour map ramps up to at voxel value 255, from 0 at
/// 0 (linear): thin enough that inner structure shows through a 256-voxel
/// path, as the `gray` preset's 0.1; a colour map says nothing of opacity
/// (ParaView keeps a separate opacity function too).
pub const COLORMAP_ALPHA_MAX: f32 = 0.2;

impl TransferFunction {
    /// Validates 256 finite entries in [0,1].
    pub fn new(table: Vec<[f32; 4]>) -> Result<Self> {
        if table.len() != 256 {
            return Err(KernelError::BadTransfer(format!(
                "needs 256 entries, got {}",
                table.len()
            )));
        }
        for (i, e) in table.iter().enumerate() {
            for (c, &v) in e.iter().enumerate() {
                if !v.is_finite() || !(0.0..=1.0).contains(&v) {
                    return Err(KernelError::BadTransfer(format!(
                        "entry {i} channel {} is {v}; every value must be a finite number in [0,1]",
                        ["r", "g", "b", "a"][c]
                    )));
                }
            }
        }
        Ok(TransferFunction {
            table,
            points: None,
        })
    }

    /// Piecewise-linear table from control points (value, r, g, b, a),
    /// sorted by value; constant beyond the ends.
    pub fn from_points(points: &[(f32, [f32; 4])]) -> Self {
        let mut table = vec![[0.0; 4]; 256];
        for (i, e) in table.iter_mut().enumerate() {
            let x = i as f32;
            *e = if x <= points[0].0 {
                points[0].1
            } else if x >= points[points.len() - 1].0 {
                points[points.len() - 1].1
            } else {
                let j = points
                    .iter()
                    .position(|p| p.0 > x)
                    .unwrap_or(points.len() - 1);
                let (x0, c0) = points[j - 1];
                let (x1, c1) = points[j];
                let t = (x - x0) / (x1 - x0);
                [0, 1, 2, 3].map(|c| c0[c] + t * (c1[c] - c0[c]))
            };
        }
        TransferFunction {
            table,
            points: None,
        }
    }

    /// A named preset.
    pub fn preset(name: &str) -> Result<Self> {
        use crate::colormaps::{COOL_TO_WARM, INFERNO, VIRIDIS};
        let map: Option<&dyn Fn(usize) -> [f32; 3]> = match name {
            "viridis" => Some(&|k| VIRIDIS[k]),
            "inferno" => Some(&|k| INFERNO[k]),
            "cool-to-warm" => Some(&|k| COOL_TO_WARM[k]),
            "grayscale" => Some(&|k| [k as f32 / 255.0; 3]),
            _ => None,
        };
        if let Some(colour) = map {
            let table = (0..256)
                .map(|k| {
                    let [r, g, b] = colour(k);
                    [r, g, b, COLORMAP_ALPHA_MAX * k as f32 / 255.0]
                })
                .collect();
            return Ok(TransferFunction {
                table,
                points: None,
            });
        }
        let p = |v: f32, r: f32, g: f32, b: f32, a: f32| (v, [r, g, b, a]);
        let pts: Vec<(f32, [f32; 4])> = match name {
            // Electron density: a soft orange shell around the lobes, a
            // dense white core.
            "hipip" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(40.0, 0.9, 0.4, 0.1, 0.0),
                p(60.0, 0.9, 0.5, 0.1, 0.08),
                p(110.0, 0.3, 0.6, 1.0, 0.25),
                p(180.0, 1.0, 1.0, 1.0, 0.6),
                p(255.0, 1.0, 1.0, 1.0, 0.9),
            ],
            // CT rescaled to 0..255 (headsq, chest): faint skin, opaque bone.
            "ct-bone" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(55.0, 0.0, 0.0, 0.0, 0.0),
                p(70.0, 0.9, 0.6, 0.5, 0.03),
                p(95.0, 0.9, 0.6, 0.5, 0.03),
                p(120.0, 1.0, 0.95, 0.85, 0.5),
                p(255.0, 1.0, 1.0, 1.0, 0.95),
            ],
            "ct-skin" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(50.0, 0.0, 0.0, 0.0, 0.0),
                p(65.0, 0.95, 0.7, 0.6, 0.4),
                p(255.0, 1.0, 1.0, 1.0, 0.9),
            ],
            // Marschner–Lobb: a sharp band around the 0.5 isovalue.
            "ml" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(110.0, 0.2, 0.5, 1.0, 0.0),
                p(128.0, 0.9, 0.9, 0.9, 0.6),
                p(146.0, 1.0, 0.5, 0.2, 0.0),
                p(255.0, 0.0, 0.0, 0.0, 0.0),
            ],
            "shockwave" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(30.0, 0.1, 0.2, 0.8, 0.0),
                p(80.0, 0.1, 0.6, 0.9, 0.05),
                p(160.0, 0.9, 0.8, 0.2, 0.2),
                p(255.0, 1.0, 0.2, 0.1, 0.6),
            ],
            // Synthetic skull: soft tissue nearly clear, bone opaque.
            "skull" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(40.0, 0.0, 0.0, 0.0, 0.0),
                p(60.0, 0.8, 0.4, 0.3, 0.01),
                p(110.0, 0.8, 0.5, 0.4, 0.02),
                p(150.0, 1.0, 0.95, 0.85, 0.35),
                p(255.0, 1.0, 1.0, 1.0, 0.9),
            ],
            // Thin shell and wires: anything above the faint antialiasing
            // ramp is a bright, fairly opaque surface.
            "shell" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(60.0, 0.0, 0.0, 0.0, 0.0),
                p(120.0, 0.3, 0.9, 0.5, 0.5),
                p(255.0, 0.9, 1.0, 0.6, 0.9),
            ],
            "mri" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(40.0, 0.0, 0.0, 0.0, 0.0),
                p(90.0, 0.8, 0.6, 0.5, 0.03),
                p(160.0, 1.0, 0.9, 0.8, 0.2),
                p(255.0, 1.0, 1.0, 1.0, 0.5),
            ],
            "gray" => vec![p(0.0, 0.0, 0.0, 0.0, 0.0), p(255.0, 1.0, 1.0, 1.0, 0.1)],
            "opaque" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(20.0, 1.0, 1.0, 1.0, 1.0),
                p(255.0, 1.0, 1.0, 1.0, 1.0),
            ],
            "transparent" => vec![p(0.0, 1.0, 1.0, 1.0, 0.0), p(255.0, 1.0, 1.0, 1.0, 0.0)],
            _ => {
                return Err(KernelError::BadTransfer(format!(
                    "unknown preset '{name}' (presets: {})",
                    PRESETS.join(", ")
                )))
            }
        };
        Ok(Self::from_points(&pts))
    }

    /// Reads a transfer-function file (commas or blanks; '#' starts a
    /// comment): 256 rows `r,g,b,a`, one per 8-bit voxel value, or control
    /// points `value,r,g,b,a` in the data's own units ([`Self::from_units`]:
    /// `units` maps them onto the 8-bit voxels).
    pub fn load(path: &Path, units: Option<DataUnits>) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| KernelError::io(path, e))?;
        let text = String::from_utf8(bytes).map_err(|e| {
            KernelError::bad_file(
                path,
                format!(
                    "not a text file (byte {} is not UTF-8): a transfer function is rows of numbers",
                    e.utf8_error().valid_up_to()
                ),
            )
        })?;
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        {
            return Self::load_paraview(path, &text);
        }
        let five = rows(&text).next().is_some_and(|(_, v)| v.len() == 5);
        if five {
            return Self::load_points(path, &text, units);
        }
        let mut table = Vec::with_capacity(256);
        for (ln, vals) in rows(&text) {
            if vals.len() != 4 {
                return Err(KernelError::bad_file(
                    path,
                    format!(
                        "line {}: expected 4 values r,g,b,a, got {}",
                        ln + 1,
                        vals.len()
                    ),
                ));
            }
            let mut e = [0.0f32; 4];
            for (c, v) in vals.iter().enumerate() {
                e[c] = v.parse::<f32>().map_err(|_| {
                    KernelError::bad_file(path, format!("line {}: '{v}' is not a number", ln + 1))
                })?;
            }
            table.push(e);
        }
        TransferFunction::new(table).map_err(|e| KernelError::bad_file(path, e.to_string()))
    }

    /// A ParaView colour-map file (the JSON its preset manager exports: a
    /// list of maps, the first one read): `RGBPoints` (x, r, g, b, ...)
    /// and, if present, the opacity `Points` (x, opacity, midpoint,
    /// sharpness, ...). As ParaView applies a preset to the data range,
    /// the points' x from the first to the last RGB point are spread over
    /// the 8-bit values 0..255, and colour is interpolated linearly in RGB
    /// (ParaView interpolates some maps in other colour spaces: between
    /// points the two may differ). Without `Points` the opacity is the
    /// colour maps' ramp to [`COLORMAP_ALPHA_MAX`]; opacity points with a
    /// midpoint other than 0.5 or a sharpness other than 0 are refused.
    fn load_paraview(path: &Path, text: &str) -> Result<Self> {
        let bad = |m: String| KernelError::bad_file(path, m);
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| bad(format!("not JSON: {e}")))?;
        let map = match &v {
            serde_json::Value::Array(a) => a
                .first()
                .ok_or_else(|| bad("an empty list of colour maps".into()))?,
            o => o,
        };
        let nums = |key: &str, per: usize| -> Result<Option<Vec<f64>>> {
            let Some(a) = map.get(key) else {
                return Ok(None);
            };
            let a = a
                .as_array()
                .ok_or_else(|| bad(format!("{key} is not a list of numbers")))?;
            let n: Vec<f64> = a
                .iter()
                .map(|x| x.as_f64().filter(|x| x.is_finite()))
                .collect::<Option<_>>()
                .ok_or_else(|| bad(format!("{key} holds something other than finite numbers")))?;
            if n.is_empty() || !n.len().is_multiple_of(per) {
                return Err(bad(format!(
                    "{key} has {} numbers, not a multiple of {per}",
                    n.len()
                )));
            }
            Ok(Some(n))
        };
        let rgb = nums("RGBPoints", 4)?
            .ok_or_else(|| bad("no RGBPoints: not a ParaView colour map".into()))?;
        let (x0, x1) = (rgb[0], rgb[rgb.len() - 4]);
        let spread = |x: f64| {
            if x1 > x0 {
                255.0 * (x - x0) / (x1 - x0)
            } else {
                0.0
            }
        };
        let increasing = |xs: &[f64]| xs.windows(2).all(|w| w[1] >= w[0]);
        let xs: Vec<f64> = rgb.chunks(4).map(|c| c[0]).collect();
        if !increasing(&xs) {
            return Err(bad("RGBPoints' x values decrease".into()));
        }
        let unit = |v: f64, what: &str| {
            if (0.0..=1.0).contains(&v) {
                Ok(v as f32)
            } else {
                Err(bad(format!("{what} {v} is outside [0,1]")))
            }
        };
        let colours: Vec<(f64, [f32; 3])> = rgb
            .chunks(4)
            .map(|c| {
                Ok((
                    spread(c[0]),
                    [
                        unit(c[1], "colour")?,
                        unit(c[2], "colour")?,
                        unit(c[3], "colour")?,
                    ],
                ))
            })
            .collect::<Result<_>>()?;
        let alphas: Option<Vec<(f64, f32)>> = match nums("Points", 4)? {
            None => None,
            Some(p) => {
                if !increasing(&p.chunks(4).map(|c| c[0]).collect::<Vec<_>>()) {
                    return Err(bad("Points' x values decrease".into()));
                }
                Some(
                    p.chunks(4)
                        .map(|c| {
                            if c[2] != 0.5 || c[3] != 0.0 {
                                return Err(bad(format!(
                                    "opacity point at {} has midpoint {} and sharpness {}: only linear segments (0.5, 0) are read",
                                    c[0], c[2], c[3]
                                )));
                            }
                            Ok((spread(c[0]), unit(c[1], "opacity")?))
                        })
                        .collect::<Result<_>>()?,
                )
            }
        };
        let alphas: Option<Vec<(f64, [f32; 1])>> =
            alphas.map(|v| v.into_iter().map(|(x, a)| (x, [a])).collect());
        let table = (0..256)
            .map(|k| {
                let [r, g, b] = piecewise(&colours, k as f64);
                let a = match &alphas {
                    Some(p) => piecewise(p, k as f64)[0],
                    None => COLORMAP_ALPHA_MAX * k as f32 / 255.0,
                };
                [r, g, b, a]
            })
            .collect();
        TransferFunction::new(table).map_err(|e| bad(e.to_string()))
    }

    /// Control points `value,r,g,b,a`, values strictly increasing.
    fn load_points(path: &Path, text: &str, units: Option<DataUnits>) -> Result<Self> {
        let bad =
            |ln: usize, m: String| KernelError::bad_file(path, format!("line {}: {m}", ln + 1));
        let mut pts: Vec<(f64, [f32; 4])> = Vec::new();
        for (ln, vals) in rows(text) {
            if vals.len() != 5 {
                return Err(bad(
                    ln,
                    format!("expected 5 values value,r,g,b,a, got {}", vals.len()),
                ));
            }
            let num = |v: &str| {
                v.parse::<f64>()
                    .map_err(|_| bad(ln, format!("'{v}' is not a number")))
            };
            let x = num(vals[0])?;
            let mut c = [0.0f32; 4];
            for k in 0..4 {
                let v = num(vals[k + 1])?;
                if !(0.0..=1.0).contains(&v) {
                    return Err(bad(
                        ln,
                        format!(
                            "{} is {v}; colour and opacity must be in [0,1]",
                            ["r", "g", "b", "a"][k]
                        ),
                    ));
                }
                c[k] = v as f32;
            }
            if !x.is_finite() || pts.last().is_some_and(|p| p.0 >= x) {
                return Err(bad(
                    ln,
                    format!("value {x} must be finite and above the previous point's"),
                ));
            }
            pts.push((x, c));
        }
        if pts.is_empty() {
            return Err(KernelError::bad_file(path, "no control points"));
        }
        Ok(Self::from_units(&pts, units))
    }

    /// The 256-entry table of control points in data units, piecewise
    /// linear between them and constant beyond the ends: entry k holds the
    /// function at the data value voxel k stands for ([`DataUnits`]; with
    /// none, the 8-bit value k itself). The table's resolution stays one
    /// entry per 8-bit voxel value, linearly interpolated.
    pub fn from_units(points: &[(f64, [f32; 4])], units: Option<DataUnits>) -> Self {
        let value = |k: usize| units.map_or(k as f64, |u| u.value(k as u8));
        let table = (0..256).map(|k| piecewise(points, value(k))).collect();
        TransferFunction {
            table,
            points: Some((points.to_vec(), units)),
        }
    }

    /// The straight-colour table for samples of width `voxel`: the 256
    /// entries for u8; for u16 [`crate::volume::TABLE_ENTRIES_U16`] entries,
    /// entry j standing for 8-bit level j·255/(entries − 1): the control
    /// points evaluated there (in data units, the value that level stands
    /// for), or the 256 entries interpolated linearly (presets and 256-row
    /// files, whose resolution is 8 bits).
    pub fn table_for(&self, voxel: crate::volume::Voxel) -> Vec<[f32; 4]> {
        let n = voxel.table_entries();
        if n == self.table.len() {
            return self.table.clone();
        }
        let level = |j: usize| j as f64 * 255.0 / (n - 1) as f64;
        match &self.points {
            Some((pts, units)) => (0..n)
                .map(|j| {
                    let x = level(j);
                    let v = units.map_or(x, |u| u.min + x * (u.max - u.min) / 255.0);
                    piecewise(pts, v)
                })
                .collect(),
            None => (0..n)
                .map(|j| {
                    let x = level(j);
                    let i0 = (x.floor() as usize).min(254);
                    let t = (x - i0 as f64) as f32;
                    let (a, b) = (self.table[i0], self.table[i0 + 1]);
                    std::array::from_fn(|c| a[c] + t * (b[c] - a[c]))
                })
                .collect(),
        }
    }

    /// Whether `arg` names a file of control points in data units (rather
    /// than a preset or a 256-row table), or a preset in Hounsfield units.
    pub fn in_data_units(arg: &str) -> bool {
        HU_PRESETS.contains(&arg)
            || (!PRESETS.contains(&arg)
                && std::fs::read_to_string(arg)
                    .is_ok_and(|t| rows(&t).next().is_some_and(|(_, v)| v.len() == 5)))
    }

    /// Preset name or file path.
    pub fn from_arg(arg: &str) -> Result<Self> {
        Self::from_arg_in(arg, None)
    }

    /// Preset name or file path, a control-point file's values in `units`.
    pub fn from_arg_in(arg: &str, units: Option<DataUnits>) -> Result<Self> {
        if let Some(points) = hu_points(arg) {
            match units {
                Some(u) => Ok(Self::from_units(&points, Some(u))),
                None => Err(KernelError::BadTransfer(format!(
                    "preset '{arg}' is in Hounsfield units: it needs CT data stored as u16, i16 \
                     or f32 (8-bit data carry no units; use ct-bone or ct-skin)"
                ))),
            }
        } else if PRESETS.contains(&arg) {
            Self::preset(arg)
        } else if Path::new(arg).exists() {
            Self::load(Path::new(arg), units)
        } else {
            Err(KernelError::BadTransfer(format!(
                "'{arg}' is neither a preset ({}, {}) nor an existing file",
                PRESETS.join(", "),
                HU_PRESETS.join(", ")
            )))
        }
    }

    /// The step-corrected, premultiplied table for a step of `s` voxels,
    /// in f64 (reference) precision.
    pub fn classify_f64(&self, s: f64) -> Vec<[f64; 4]> {
        Self::classify_table_f64(&self.table, s)
    }

    /// [`Self::classify_f64`] of any straight-colour table (the one
    /// [`Self::table_for`] gives a sample width).
    pub fn classify_table_f64(table: &[[f32; 4]], s: f64) -> Vec<[f64; 4]> {
        table
            .iter()
            .map(|e| {
                let a = 1.0 - (1.0 - e[3] as f64).powf(s);
                [e[0] as f64 * a, e[1] as f64 * a, e[2] as f64 * a, a]
            })
            .collect()
    }

    /// f32 copy of [`Self::classify_f64`] with one extra entry (a copy of
    /// the last) so the fast paths can read entry i+1 for i = 255 without a
    /// branch.
    pub fn classify_f32(&self, s: f64) -> Vec<[f32; 4]> {
        Self::classify_table_f32(&self.table, s)
    }

    /// [`Self::classify_f32`] of any straight-colour table.
    pub fn classify_table_f32(table: &[[f32; 4]], s: f64) -> Vec<[f32; 4]> {
        let mut t: Vec<[f32; 4]> = Self::classify_table_f64(table, s)
            .iter()
            .map(|e| e.map(|v| v as f32))
            .collect();
        t.push(t[t.len() - 1]);
        t
    }
}

/// Table positions a sample's position is computed within, either side of
/// the range [mn·scale, mx·scale] of the block it lies in. Each lerp of the
/// trilinear value, fused or not, lands within its ends up to the rounding
/// of their difference, |b − a|·2⁻²⁴ ≤ max·2⁻²⁴ beyond them, three lerps
/// deep; the f32 scale and its product add 2·2⁻²⁴ of the position. For u16
/// that is ≤ 3·65535·2⁻²⁴·(4080/65535) + 4080·2⁻²³ ≈ 1.2·10⁻³ entries, for
/// u8 ≤ 3·255·2⁻²⁴ ≈ 4.6·10⁻⁵: 0.01 of an entry covers both eight times
/// over, and is far below an entry, so [`classified_alpha_zero`] never
/// misses an entry a sample can touch.
pub const TABLE_POSITION_SLACK: f64 = 0.01;

/// Is every entry of a classified opacity table that a sample with stored
/// value in [mn, mx] can touch exactly zero? A value v sits at table
/// position v·scale ([`crate::volume::Voxel::table_scale`]: 1 for u8);
/// the fast paths look up linearly between entries i0 = min(floor(p),
/// len − 2) and i0 + 1, so the entries from floor(mn·scale) to
/// floor(mx·scale) + 1 (clamped the same way, widened by
/// [`TABLE_POSITION_SLACK`]) are the ones in play. Used by empty-space
/// skipping ([`crate::bricks::Bricks::offsets`]).
pub fn classified_alpha_zero(alpha: &[f32], mn: u16, mx: u16, voxel: crate::volume::Voxel) -> bool {
    // An empty range (min > max) comes from no real samples: never skip;
    // nor with a table shorter than the width's.
    if mn > mx || alpha.len() < voxel.table_entries() {
        return false;
    }
    let (scale, last) = (voxel.table_scale(), voxel.table_entries() - 2);
    let pos = |v: u16, d: f64| ((v as f64 * scale + d).floor().max(0.0) as usize).min(last);
    let lo = pos(mn, -TABLE_POSITION_SLACK);
    let hi = pos(mx, TABLE_POSITION_SLACK) + 1;
    alpha[lo..=hi].iter().all(|&a| a <= 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::Voxel::{U16, U8};
    use crate::volume::TABLE_ENTRIES_U16;

    /// Control points in data units land where `source::Rescale::to_u8`
    /// puts their values: a ramp from min to max is k/255 at entry k
    /// (255ths, not 256ths), a ramp over part of the range is linear
    /// inside and constant beyond, and without units the values are the
    /// 8-bit voxels.
    #[test]
    fn points_in_data_units_follow_the_rescale() {
        let u = DataUnits {
            min: -1000.0,
            max: 2000.0,
        };
        let ramp = [(-1000.0, [0.0; 4]), (2000.0, [1.0; 4])];
        let t = TransferFunction::from_units(&ramp, Some(u));
        for k in 0..256 {
            assert!((t.table[k][3] - k as f32 / 255.0).abs() < 1e-6, "entry {k}");
        }
        // 0 → 100 HU: voxel k stands for −1000 + k·3000/255.
        let part = [(0.0, [0.0; 4]), (100.0, [1.0; 4])];
        let t = TransferFunction::from_units(&part, Some(u));
        for k in 0..256 {
            let v = -1000.0 + k as f64 * 3000.0 / 255.0;
            let want = (v / 100.0).clamp(0.0, 1.0) as f32;
            assert!((t.table[k][3] - want).abs() < 1e-6, "entry {k} ({v} HU)");
            let r = crate::source::Rescale {
                min: -1000.0,
                max: 2000.0,
            };
            assert_eq!(r.to_u8(v), k as u8, "the voxel of {v} HU");
        }
        let t = TransferFunction::from_units(&[(10.0, [0.0; 4]), (20.0, [1.0; 4])], None);
        assert_eq!(t.table[15][3], 0.5);
        assert_eq!((t.table[5][3], t.table[30][3]), (0.0, 1.0));
    }

    /// Every preset is a valid table; the named colour maps hold their
    /// published end colours (matplotlib's viridis and inferno tables,
    /// scripts/colormaps.py) and the stated opacity ramp.
    /// An empty range (min > max, from a block table no sample made) and
    /// a short table are never skippable and never panic.
    #[test]
    fn alpha_zero_of_an_empty_range_or_short_table_is_false() {
        let zero = vec![0.0f32; 256];
        assert!(classified_alpha_zero(&zero, 10, 20, U8));
        assert!(!classified_alpha_zero(&zero, 200, 10, U8));
        assert!(!classified_alpha_zero(&zero[..100], 10, 20, U8));
        let mut one = zero.clone();
        one[21] = 0.5;
        assert!(!classified_alpha_zero(&one, 10, 20, U8));
        // u16: value 2570 (8-bit level 10) sits at entry 160 exactly, so
        // a sample up to it reads entry 161; 2552 sits at 158.9.
        let mut t16 = vec![0.0f32; TABLE_ENTRIES_U16 + 1];
        t16[161] = 0.5;
        assert!(!classified_alpha_zero(&t16, 0, 2570, U16));
        assert!(classified_alpha_zero(&t16, 0, 2552, U16));
        assert!(classified_alpha_zero(&t16, 2620, 65535, U16));
        assert!(!classified_alpha_zero(&t16, 2560, 65535, U16));
        assert!(!classified_alpha_zero(&t16[..4000], 0, 10, U16));
    }

    /// A 16-bit table keeps an 8-bit table's knots at every 16th entry and
    /// is linear between them; control points are evaluated at each entry
    /// (a step at 8-bit level 10.5 lands between entries 168 and 169,
    /// which the 8-bit table cannot place).
    #[test]
    fn sixteen_bit_tables() {
        let t = TransferFunction::preset("ct-skin").unwrap();
        let w = t.table_for(U16);
        assert_eq!(w.len(), TABLE_ENTRIES_U16);
        let close = |a: [f32; 4], b: [f32; 4]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        for (k, e) in t.table.iter().enumerate() {
            assert!(close(w[16 * k], *e), "level {k}");
        }
        let mid: [f32; 4] = std::array::from_fn(|c| (t.table[100][c] + t.table[101][c]) / 2.0);
        assert!(close(w[1608], mid));
        assert_eq!(t.table_for(U8), t.table);
        let p = TransferFunction::from_units(&[(10.5, [0.0; 4]), (10.5001, [1.0; 4])], None);
        let w = p.table_for(U16);
        assert_eq!((w[168][3], w[169][3]), (0.0, 1.0));
    }

    #[test]
    fn presets_and_colour_maps() {
        for name in PRESETS {
            let t = TransferFunction::preset(name).unwrap();
            TransferFunction::new(t.table.clone()).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        let v = TransferFunction::preset("viridis").unwrap();
        assert_eq!(v.table[0], [0.267004, 0.004874, 0.329415, 0.0]);
        assert_eq!(&v.table[255][..3], &[0.993248, 0.906157, 0.143936]);
        assert_eq!(v.table[255][3], COLORMAP_ALPHA_MAX);
        let i = TransferFunction::preset("inferno").unwrap();
        assert_eq!(&i.table[0][..3], &[0.001462, 0.000466, 0.013866]);
        let g = TransferFunction::preset("grayscale").unwrap();
        for k in 0..256 {
            assert_eq!(g.table[k][0], k as f32 / 255.0);
            assert!((g.table[k][3] - COLORMAP_ALPHA_MAX * k as f32 / 255.0).abs() < 1e-7);
        }
        // Cool to warm: blue at the low end, red at the high end.
        let c = TransferFunction::preset("cool-to-warm").unwrap();
        assert!(c.table[0][2] > c.table[0][0] && c.table[255][0] > c.table[255][2]);
    }

    /// A ParaView colour-map file: RGB points spread over 0..255, linear in
    /// between; its opacity points, else the ramp; what it cannot say
    /// exactly is refused.
    #[test]
    fn paraview_colour_maps() {
        let dir = std::env::temp_dir().join(format!("ivr-pv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let load = |name: &str, json: &str| {
            let p = dir.join(name);
            std::fs::write(&p, json).unwrap();
            TransferFunction::load(&p, None)
        };
        let cw = r#"[{"ColorSpace": "Diverging", "Name": "Cool to Warm",
            "RGBPoints": [-1, 0.23, 0.299, 0.754, 0, 0.865, 0.865, 0.865, 1, 0.706, 0.016, 0.15]}]"#;
        let t = load("cw.json", cw).unwrap();
        assert_eq!(t.table[0], [0.23, 0.299, 0.754, 0.0]);
        assert_eq!(&t.table[255][..3], &[0.706, 0.016, 0.15]);
        assert_eq!(t.table[255][3], COLORMAP_ALPHA_MAX);
        // x = 0 lands on voxel 127.5: entries 127 and 128 straddle the
        // middle colour.
        for k in [127, 128] {
            assert!(
                (t.table[k][0] - 0.865).abs() < 0.01,
                "entry {k}: {:?}",
                t.table[k]
            );
        }
        let with_opacity = r#"{"RGBPoints": [0, 1, 1, 1, 10, 1, 1, 1],
            "Points": [0, 0, 0.5, 0, 10, 1, 0.5, 0]}"#;
        let t = load("op.json", with_opacity).unwrap();
        for k in 0..256 {
            assert!((t.table[k][3] - k as f32 / 255.0).abs() < 1e-6, "entry {k}");
        }
        for (json, needle) in [
            (r#"{"Points": [0, 0, 0.5, 0]}"#, "no RGBPoints"),
            (r#"{"RGBPoints": [0, 1, 1]}"#, "multiple of 4"),
            (
                r#"{"RGBPoints": [0, 2, 1, 1, 1, 1, 1, 1]}"#,
                "outside [0,1]",
            ),
            (r#"{"RGBPoints": [1, 0, 0, 0, 0, 1, 1, 1]}"#, "decrease"),
            (
                r#"{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.3, 0, 1, 1, 0.5, 0]}"#,
                "midpoint",
            ),
            ("[]", "empty list"),
            ("{", "not JSON"),
        ] {
            let e = load("bad.json", json).unwrap_err().to_string();
            assert!(e.contains(needle), "{json}: {e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn points_without_units_are_the_voxels() {
        let t = TransferFunction::from_units(&[(10.0, [0.0; 4]), (20.0, [1.0; 4])], None);
        assert_eq!(t.table[15][3], 0.5);
        assert_eq!((t.table[5][3], t.table[30][3]), (0.0, 1.0));
    }
}
