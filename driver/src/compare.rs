//! `ivr compare`: the image metrics of two PNGs.
use crate::{DriverError, Result};
use std::path::Path;

/// Compares two PNGs and prints max_abs (and where), mean_abs, PSNR and
/// SSIM, as key=value lines or one JSON object.
pub fn run(a: &Path, b: &Path, json: bool) -> Result<()> {
    let (wa, ha, ia) = kernel::image::read_png(a)?;
    let (wb, hb, ib) = kernel::image::read_png(b)?;
    if (wa, ha) != (wb, hb) {
        return Err(DriverError::Usage(format!(
            "{} is {wa}x{ha} but {} is {wb}x{hb}",
            a.display(),
            b.display()
        )));
    }
    let m = kernel::image::compare(wa, ha, &ia, &ib);
    let text = if json {
        let psnr = if m.psnr_db.is_finite() {
            format!("{}", m.psnr_db)
        } else {
            "null".into()
        };
        format!(
            "{{\"max_abs\":{},\"max_at\":[{},{}],\"mean_abs\":{},\"psnr_db\":{psnr},\"ssim\":{}}}\n",
            m.max_abs, m.max_at.0, m.max_at.1, m.mean_abs, m.ssim
        )
    } else {
        format!(
            "max_abs={} at {},{}\nmean_abs={:.6}\npsnr_db={}\nssim={:.6}\n",
            m.max_abs,
            m.max_at.0,
            m.max_at.1,
            m.mean_abs,
            if m.psnr_db.is_finite() {
                format!("{:.3}", m.psnr_db)
            } else {
                "inf".into()
            },
            m.ssim
        )
    };
    crate::emit(&text)
}
