//! The pixels compositing works on, whoever rendered them.
//!
//! A partial image is a row-major slice of [`Rgba`]: premultiplied colour
//! (colour already multiplied by opacity) and opacity, f32. The kernel
//! renders into exactly this layout (`kernel::Rgba` is the same
//! `[f32; 4]`), but nothing here depends on the kernel: any renderer that
//! writes premultiplied RGBA can be composited.
//!
//! Garcia & Shen 2002, 3.7: after compositing each rank converts its tile
//! from RGBA to RGB ([`to_rgb8`]) before gathering, so the gather moves 3
//! bytes a pixel instead of 16.

/// One premultiplied RGBA pixel.
pub type Rgba = [f32; 4];

/// Front-to-back `over` of premultiplied colours: front + (1 − α_front)·back.
#[inline(always)]
pub fn over(front: Rgba, back: Rgba) -> Rgba {
    let t = 1.0 - front[3];
    [
        front[0] + t * back[0],
        front[1] + t * back[1],
        front[2] + t * back[2],
        front[3] + t * back[3],
    ]
}

/// Premultiplied RGBA over a black background to 8-bit RGB (alpha
/// dropped; Garcia & Shen 2002, 4.2 "conversion"). Rounds to nearest.
#[inline]
pub fn to_rgb8(p: Rgba) -> [u8; 3] {
    [0, 1, 2].map(|c| (p[c].clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
}

/// Converts a whole image.
pub fn rgba_to_rgb8(img: &[Rgba]) -> Vec<u8> {
    img.iter().flat_map(|&p| to_rgb8(p)).collect()
}
