//! Images: PNG files written atomically, and image metrics. (RGBA→RGB
//! conversion belongs to compositing: `comm::pixel`.)
use crate::{KernelError, Result};
use std::path::Path;

/// Writes an 8-bit RGB PNG: encoded in memory, then written to a
/// temporary file beside `path` and renamed ([`write_atomic`]), so a failed
/// run never leaves a half-written image.
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    write_png_text(path, w, h, rgb, &[])
}

/// [`write_png`] with text chunks (keyword, text): `tEXt` where the text
/// is ASCII, else `iTXt` (UTF-8; `tEXt` is Latin-1 only), before the image
/// data, so a reader finds them without decoding the pixels. `rgb` holds
/// 3 bytes a pixel (RGB) or 4 (RGBA, straight alpha).
pub fn write_png_text(
    path: &Path,
    w: u32,
    h: u32,
    rgb: &[u8],
    text: &[(String, String)],
) -> Result<()> {
    let px = w as usize * h as usize;
    let color = if rgb.len() == px * 4 {
        png::ColorType::Rgba
    } else {
        assert_eq!(rgb.len(), px * 3, "RGB or RGBA, 8 bits a channel");
        png::ColorType::Rgb
    };
    let mut bytes = Vec::with_capacity(rgb.len() / 2 + 1024);
    let enc = (|| -> std::result::Result<(), png::EncodingError> {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        for (k, t) in text {
            if t.is_ascii() {
                enc.add_text_chunk(k.clone(), t.clone())?;
            } else {
                enc.add_itxt_chunk(k.clone(), t.clone())?;
            }
        }
        let mut wr = enc.write_header()?;
        wr.write_image_data(rgb)?;
        wr.finish()
    })();
    enc.map_err(|e| KernelError::bad_file(path, format!("cannot encode PNG: {e}")))?;
    write_atomic(path, &bytes)
        .map_err(|e| KernelError::bad_file(path, format!("cannot write PNG: {e}")))
}

/// Writes any bytes atomically (temp file + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_beside(path);
    std::fs::write(&tmp, bytes)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            KernelError::io(path, e)
        })
}

/// The temporary name a file is written under before it is renamed to
/// `path`: hidden, beside it (same filesystem, so the rename is atomic),
/// unique to this process.
pub fn temp_beside(path: &Path) -> std::path::PathBuf {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    dir.join(format!(
        ".{}.{}.tmp",
        path.file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        std::process::id()
    ))
}

/// The text chunks of a PNG (`tEXt`, `zTXt`, `iTXt`), keyword and text.
pub fn read_png_text(path: &Path) -> Result<Vec<(String, String)>> {
    let f = std::fs::File::open(path).map_err(|e| KernelError::io(path, e))?;
    let rd = png::Decoder::new(std::io::BufReader::new(f))
        .read_info()
        .map_err(|e| KernelError::bad_file(path, format!("not a PNG: {e}")))?;
    let info = rd.info();
    let mut out: Vec<(String, String)> = info
        .uncompressed_latin1_text
        .iter()
        .map(|c| (c.keyword.clone(), c.text.clone()))
        .collect();
    for c in &info.compressed_latin1_text {
        if let Ok(t) = c.get_text() {
            out.push((c.keyword.clone(), t));
        }
    }
    for c in &info.utf8_text {
        if let Ok(t) = c.get_text() {
            out.push((c.keyword.clone(), t));
        }
    }
    Ok(out)
}

/// Reads an 8-bit PNG as RGB (grey and alpha are converted).
pub fn read_png(path: &Path) -> Result<(u32, u32, Vec<u8>)> {
    let f = std::fs::File::open(path).map_err(|e| KernelError::io(path, e))?;
    let mut dec = png::Decoder::new(std::io::BufReader::new(f));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut rd = dec
        .read_info()
        .map_err(|e| KernelError::bad_file(path, format!("not a PNG: {e}")))?;
    let mut buf = vec![0; rd.output_buffer_size()];
    let info = rd
        .next_frame(&mut buf)
        .map_err(|e| KernelError::bad_file(path, format!("bad PNG: {e}")))?;
    let (w, h) = (info.width, info.height);
    let n = (w * h) as usize;
    let rgb = match info.color_type {
        png::ColorType::Rgb => buf[..n * 3].to_vec(),
        png::ColorType::Rgba => buf[..n * 4]
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        png::ColorType::Grayscale => buf[..n].iter().flat_map(|&g| [g, g, g]).collect(),
        png::ColorType::GrayscaleAlpha => buf[..n * 2]
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0]])
            .collect(),
        png::ColorType::Indexed => {
            return Err(KernelError::bad_file(path, "indexed PNG after expansion"))
        }
    };
    Ok((w, h, rgb))
}

/// Differences between two 8-bit RGB images of the same size.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Metrics {
    /// Largest channel difference (0..255).
    pub max_abs: u8,
    /// Pixel (x, y) where it occurs (the first such pixel).
    pub max_at: (u32, u32),
    /// Mean channel difference.
    pub mean_abs: f64,
    /// PSNR in dB over all channels, peak 255; infinite for equal images.
    pub psnr_db: f64,
    /// Mean SSIM over the three channels.
    pub ssim: f64,
}

/// SSIM window: Gaussian, σ = 1.5, 11×11 (Wang et al. 2004).
pub const SSIM_WINDOW: usize = 11;
/// SSIM window σ.
pub const SSIM_SIGMA: f64 = 1.5;
/// SSIM stabilisers K1, K2 with L = 255.
pub const SSIM_K: (f64, f64) = (0.01, 0.03);

/// Compares two images. Panics if their sizes differ (callers check).
pub fn compare(w: u32, h: u32, a: &[u8], b: &[u8]) -> Metrics {
    assert_eq!(a.len(), b.len());
    let (mut max_abs, mut max_i, mut sum, mut sq) = (0u8, 0usize, 0f64, 0f64);
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        let d = x.abs_diff(y);
        if d > max_abs {
            max_abs = d;
            max_i = i;
        }
        sum += d as f64;
        sq += (d as f64).powi(2);
    }
    let n = a.len().max(1) as f64;
    let mse = sq / n;
    let psnr_db = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    let px = max_i / 3;
    let ssim = (0..3)
        .map(|c| ssim_channel(w as usize, h as usize, a, b, c))
        .sum::<f64>()
        / 3.0;
    Metrics {
        max_abs,
        max_at: ((px % w as usize) as u32, (px / w as usize) as u32),
        mean_abs: sum / n,
        psnr_db,
        ssim,
    }
}

/// Mean SSIM of one channel over every window position that fits (the
/// window shrinks to the image for images smaller than 11 pixels).
pub fn ssim_channel(w: usize, h: usize, a: &[u8], b: &[u8], c: usize) -> f64 {
    let (ww, wh) = (SSIM_WINDOW.min(w), SSIM_WINDOW.min(h));
    let gauss = |n: usize| -> Vec<f64> {
        let m = (n as f64 - 1.0) / 2.0;
        let g: Vec<f64> = (0..n)
            .map(|i| (-((i as f64 - m).powi(2)) / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp())
            .collect();
        let s: f64 = g.iter().sum();
        g.into_iter().map(|v| v / s).collect()
    };
    let (gx, gy) = (gauss(ww), gauss(wh));
    let c1 = (SSIM_K.0 * 255.0f64).powi(2);
    let c2 = (SSIM_K.1 * 255.0f64).powi(2);
    let px = |img: &[u8], x: usize, y: usize| img[(y * w + x) * 3 + c] as f64;
    let mut total = 0.0;
    let mut count = 0usize;
    for y0 in 0..=h - wh {
        for x0 in 0..=w - ww {
            let (mut ma, mut mb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for (dy, &wy) in gy.iter().enumerate() {
                for (dx, &wx) in gx.iter().enumerate() {
                    let wt = wx * wy;
                    let (va, vb) = (px(a, x0 + dx, y0 + dy), px(b, x0 + dx, y0 + dy));
                    ma += wt * va;
                    mb += wt * vb;
                    saa += wt * va * va;
                    sbb += wt * vb * vb;
                    sab += wt * va * vb;
                }
            }
            let (va, vb, cov) = (saa - ma * ma, sbb - mb * mb, sab - ma * mb);
            total += ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
                / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            count += 1;
        }
    }
    total / count as f64
}
