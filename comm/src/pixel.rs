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
//! bytes a pixel instead of 16 (4, RGBA8, for a transparent background).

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

/// Premultiplied RGBA over a background colour (RGB in 0..1) to 8-bit
/// RGB: C + (1 − α)·background. Over black it is [`to_rgb8`], bit for bit,
/// for every finite α (the added terms are exact zeros; a validated
/// transfer function gives no other).
#[inline]
pub fn to_rgb8_over(p: Rgba, background: [f32; 3]) -> [u8; 3] {
    let t = 1.0 - p[3];
    to_rgb8([
        p[0] + t * background[0],
        p[1] + t * background[1],
        p[2] + t * background[2],
        1.0,
    ])
}

/// Converts a whole image.
pub fn rgba_to_rgb8(img: &[Rgba]) -> Vec<u8> {
    img.iter().flat_map(|&p| to_rgb8(p)).collect()
}

/// Converts a whole image over a background colour.
pub fn rgba_to_rgb8_over(img: &[Rgba], background: [f32; 3]) -> Vec<u8> {
    img.iter()
        .flat_map(|&p| to_rgb8_over(p, background))
        .collect()
}

/// A background colour as 8-bit RGB (what a pixel no ray reached shows).
pub fn background_rgb8(background: [f32; 3]) -> [u8; 3] {
    to_rgb8_over([0.0; 4], background)
}

/// Premultiplied RGBA to 8-bit RGBA with straight alpha, as PNG stores it:
/// α rounded to 1/255, colour C/α (all 0 where α rounds to 0). A viewer's
/// C8·α8 + (1 − α8)·background then shows what [`to_rgb8_over`] would,
/// within the rounding of the two.
#[inline]
pub fn to_rgba8(p: Rgba) -> [u8; 4] {
    let a = p[3].clamp(0.0, 1.0);
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    // A pixel whose alpha rounds to 0 shows nothing: all zero (its colour
    // C/α would be noise).
    match q(a) {
        0 => [0; 4],
        a8 => [q(p[0] / a), q(p[1] / a), q(p[2] / a), a8],
    }
}

/// What shows behind the volume: an opaque colour (RGB images, 3 bytes a
/// pixel, the paper's conversion) or nothing (RGBA images, 4 bytes a
/// pixel, straight alpha: `--background transparent`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Background {
    /// RGB in 0..1.
    Colour([f32; 3]),
    Transparent,
}

impl Background {
    /// Black, the paper's.
    pub const BLACK: Background = Background::Colour([0.0; 3]);

    /// Bytes per converted pixel.
    pub fn channels(self) -> usize {
        match self {
            Background::Colour(_) => 3,
            Background::Transparent => 4,
        }
    }

    /// Appends one converted pixel.
    #[inline]
    pub fn push8(self, p: Rgba, out: &mut Vec<u8>) {
        match self {
            Background::Colour(c) => out.extend_from_slice(&to_rgb8_over(p, c)),
            Background::Transparent => out.extend_from_slice(&to_rgba8(p)),
        }
    }

    /// What a pixel no ray reached shows, in [`Background::channels`] bytes.
    pub fn empty8(self) -> Vec<u8> {
        match self {
            Background::Colour(c) => background_rgb8(c).to_vec(),
            Background::Transparent => vec![0; 4],
        }
    }

    /// The colour (black when transparent).
    pub fn rgb(self) -> [f32; 3] {
        match self {
            Background::Colour(c) => c,
            Background::Transparent => [0.0; 3],
        }
    }

    /// Converts a whole image.
    pub fn convert(self, img: &[Rgba]) -> Vec<u8> {
        let mut out = Vec::with_capacity(img.len() * self.channels());
        for &p in img {
            self.push8(p, &mut out);
        }
        out
    }
}
