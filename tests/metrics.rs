//! Image metrics against hand-computed cases.
use kernel::image::{compare, ssim_channel};

#[test]
fn identical_images_are_perfect() {
    let img: Vec<u8> = (0..16 * 12 * 3).map(|i| (i * 37 % 256) as u8).collect();
    let m = compare(16, 12, &img, &img);
    assert_eq!(m.max_abs, 0);
    assert!(m.psnr_db.is_infinite());
    assert!((m.ssim - 1.0).abs() < 1e-12);
}

#[test]
fn psnr_of_a_uniform_offset() {
    // Every channel off by 5: MSE 25, PSNR = 10·log10(255²/25) = 34.1514 dB.
    let a = vec![100u8; 20 * 20 * 3];
    let b = vec![105u8; 20 * 20 * 3];
    let m = compare(20, 20, &a, &b);
    assert_eq!(m.max_abs, 5);
    assert!((m.mean_abs - 5.0).abs() < 1e-12);
    assert!(
        (m.psnr_db - 34.151_403_521_958_73).abs() < 1e-9,
        "{}",
        m.psnr_db
    );
}

#[test]
fn ssim_of_constant_images_is_the_luminance_term() {
    // Variances and covariance are 0, so SSIM = (2μxμy + C1)/(μx² + μy² + C1).
    let (x, y) = (100.0f64, 120.0f64);
    let c1 = (0.01f64 * 255.0).powi(2);
    let want = (2.0 * x * y + c1) / (x * x + y * y + c1);
    let a = vec![100u8; 11 * 11 * 3];
    let b = vec![120u8; 11 * 11 * 3];
    assert!((ssim_channel(11, 11, &a, &b, 0) - want).abs() < 1e-12);
}

#[test]
fn ssim_of_an_inverted_checkerboard_is_negative() {
    // One 11×11 window. x alternates 0/255, y = 255 − x: equal means
    // and variances, covariance −σ², so the structure term is
    // (−2σ² + C2)/(2σ² + C2), computed here by hand with the Gaussian
    // weights summed separately.
    let w = 11;
    let mut a = vec![0u8; w * w * 3];
    for yy in 0..w {
        for xx in 0..w {
            let v = if (xx + yy) % 2 == 0 { 255 } else { 0 };
            for c in 0..3 {
                a[(yy * w + xx) * 3 + c] = v;
            }
        }
    }
    let b: Vec<u8> = a.iter().map(|v| 255 - v).collect();
    let g: Vec<f64> = (0..w)
        .map(|i| (-((i as f64 - 5.0).powi(2)) / (2.0 * 1.5 * 1.5)).exp())
        .collect();
    let s: f64 = g.iter().sum();
    let mut p_even = 0.0; // total weight of the 255 squares of a
    for yy in 0..w {
        for xx in 0..w {
            if (xx + yy) % 2 == 0 {
                p_even += g[xx] * g[yy] / (s * s);
            }
        }
    }
    let mx = 255.0 * p_even;
    let my = 255.0 * (1.0 - p_even);
    let vx = 255.0f64 * 255.0 * p_even - mx * mx;
    let vy = 255.0f64 * 255.0 * (1.0 - p_even) - my * my;
    let cov = 0.0 - mx * my; // x·y is 0 everywhere
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let want =
        ((2.0 * mx * my + c1) * (2.0 * cov + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2));
    let got = ssim_channel(w, w, &a, &b, 1);
    assert!(want < 0.0);
    assert!((got - want).abs() < 1e-9, "ssim {got} vs hand {want}");
}
