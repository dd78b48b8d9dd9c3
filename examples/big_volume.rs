//! Writes a procedural u8 (or, with `u16`, little-endian u16) raw volume
//! of any size, slab by slab (bounded memory), for the big-data
//! measurements of issue #9 and the 8- vs 16-bit ones of #12. Never commit
//! its output. Run through `scripts/big_volume.sh EDGE OUT.raw [u8|u16]`.
//!
//! The field: a sphere of radius 0.45 filled with concentric shells whose
//! density varies along x, with a sparse grid of small dense blobs, so
//! early termination, skipping and the Kd split all have work to do.
use rayon::prelude::*;
use std::io::Write;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (edge, out, wide) = match (
        args.get(1).and_then(|s| s.parse::<usize>().ok()),
        args.get(2),
        args.get(3).map(|s| s.as_str()),
    ) {
        (Some(e), Some(o), None | Some("u8")) if e >= 4 => (e, o.clone(), false),
        (Some(e), Some(o), Some("u16")) if e >= 4 => (e, o.clone(), true),
        _ => {
            eprintln!("usage: big_volume EDGE OUT.raw [u8|u16]   (EDGE ≥ 4 voxels per axis)");
            std::process::exit(2);
        }
    };
    // The same field either way: u16 keeps the fraction 8 bits round off
    // (v·257, so level k of the u8 file is 257·k here).
    let bytes = if wide { 2 } else { 1 };
    let tmp = format!("{out}.partial");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp).unwrap_or_else(|e| {
        eprintln!("big_volume: {tmp}: {e}");
        std::process::exit(2)
    }));
    let n = edge as f64;
    let mut slab = vec![0u8; edge * edge * bytes];
    for k in 0..edge {
        let z = (k as f64 + 0.5) / n - 0.5;
        slab.par_chunks_mut(edge * bytes)
            .enumerate()
            .for_each(|(j, row)| {
                let y = (j as f64 + 0.5) / n - 0.5;
                for (i, v) in row.chunks_exact_mut(bytes).enumerate() {
                    let x = (i as f64 + 0.5) / n - 0.5;
                    let r = (x * x + y * y + z * z).sqrt();
                    let blob = ((x * 16.0).fract().abs() - 0.5).abs() < 0.08
                        && ((y * 16.0).fract().abs() - 0.5).abs() < 0.08
                        && ((z * 16.0).fract().abs() - 0.5).abs() < 0.08;
                    let f = if r >= 0.45 {
                        0.0
                    } else if blob {
                        240.0
                    } else {
                        110.0 + 90.0 * (40.0 * r).sin() * (1.0 + 0.5 * (6.0 * x).cos()) / 1.5
                    };
                    if wide {
                        v.copy_from_slice(&((f * 257.0).round() as u16).to_le_bytes());
                    } else {
                        v[0] = f as u8;
                    }
                }
            });
        f.write_all(&slab).expect("write");
    }
    f.flush().expect("flush");
    drop(f);
    std::fs::rename(&tmp, &out).expect("rename");
    eprintln!(
        "big_volume: {edge}³ = {} bytes -> {out}",
        edge * edge * edge * bytes
    );
}
