//! The plain reference every strategy is tested against: all partial
//! images in one place, blended front to back pixel by pixel with
//! [`crate::pixel::over`], no communication, no sparsity.
use crate::partition::Rect;
use crate::pixel::{over, Rgba};
use crate::sparse::Tile;

/// Composites `tiles` (front to back) into a dense w×h image.
pub fn composite(tiles: &[Tile], w: u32, h: u32) -> Vec<Rgba> {
    let mut out = vec![[0.0f32; 4]; w as usize * h as usize];
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0f32; 4];
            for t in tiles {
                acc = over(acc, t.at(x, y));
            }
            out[(y * w + x) as usize] = acc;
        }
    }
    out
}

/// The pixels of `band` of a dense w-wide image, as a tile.
pub fn band(img: &[Rgba], w: u32, band: Rect) -> Tile {
    let mut px = Vec::with_capacity(band.area());
    for y in band.y0..band.y1 {
        let row = (y * w) as usize;
        px.extend_from_slice(&img[row + band.x0 as usize..row + band.x1 as usize]);
    }
    Tile { rect: band, px }
}
