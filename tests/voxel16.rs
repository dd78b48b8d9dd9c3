//! 16-bit voxels end to end through `ivr` (#12): the width the automatic
//! rule chooses and the one `--voxel` forces, recorded in the stats, the
//! PNG's parameters, the manifest and the rank files; one rank and N,
//! prepared and built on the fly, agree; bad `--voxel` is one error line.
mod common;
use common::{ivr, pixels};
use std::path::{Path, PathBuf};

/// An int16 NRRD of a smooth ball whose values span `lo..=hi`.
fn ball_nhdr(dir: &Path, name: &str, lo: i16, hi: i16) -> PathBuf {
    let d = [24usize, 20, 22];
    let mut bytes = Vec::new();
    for z in 0..d[2] {
        for y in 0..d[1] {
            for x in 0..d[0] {
                let r = ((x as f64 - 11.5).powi(2)
                    + (y as f64 - 9.5).powi(2)
                    + (z as f64 - 10.5).powi(2))
                .sqrt()
                    / 14.0;
                let v = lo as f64 + (hi as f64 - lo as f64) * (1.0 - r).clamp(0.0, 1.0);
                bytes.extend_from_slice(&(v.round() as i16).to_le_bytes());
            }
        }
    }
    std::fs::write(dir.join(format!("{name}.raw")), &bytes).unwrap();
    let h = dir.join(format!("{name}.nhdr"));
    std::fs::write(
        &h,
        format!(
            "NRRD0004\ntype: short\ndimension: 3\nsizes: {} {} {}\nspacings: 1 1 1.5\n\
             encoding: raw\nendian: little\ndata file: {name}.raw\n",
            d[0], d[1], d[2]
        ),
    )
    .unwrap();
    h
}

fn run(args: &[&str]) -> String {
    let (code, err) = ivr(args);
    assert_eq!(code, 0, "ivr {args:?}: {err}");
    err
}

fn stats(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

/// The PNG's `ivr:parameters` text.
fn png_params(p: &Path) -> String {
    let bytes = std::fs::read(p).unwrap();
    let at = bytes
        .windows(14)
        .position(|w| w == b"ivr:parameters")
        .expect("a parameters chunk");
    String::from_utf8_lossy(&bytes[at..]).into_owned()
}

/// A control-point transfer function in the data's units: a shell
/// narrower than one 8-bit level of the −1000..3000 range (15.7 units).
fn narrow_tf(dir: &Path) -> PathBuf {
    let p = dir.join("shell.tf");
    std::fs::write(&p, "1200,0,0,0,0\n1205,1,0.8,0.6,0.9\n1210,0,0,0,0\n").unwrap();
    p
}

#[test]
fn the_width_is_chosen_by_the_rule_or_forced_and_recorded() {
    let d = tempfile::tempdir().unwrap();
    let wide = ball_nhdr(d.path(), "wide", -1000, 3000);
    let narrow = ball_nhdr(d.path(), "narrow", 10, 200);
    let tf = narrow_tf(d.path());
    let p = |n: &str| d.path().join(n);
    let s = |n: &str| p(n).to_str().unwrap().to_string();
    for (input, voxel, want) in [
        (&wide, None, "u16"),
        (&narrow, None, "u8"),
        (&wide, Some("u8"), "u8"),
        (&narrow, Some("u16"), "u16"),
    ] {
        let tag = format!("{}-{}", input.file_stem().unwrap().to_string_lossy(), want);
        let (png, js) = (s(&format!("{tag}.png")), s(&format!("{tag}.json")));
        let mut a = vec![
            "render",
            "--volume",
            input.to_str().unwrap(),
            "--size",
            "40,36",
            "--tf",
            tf.to_str().unwrap(),
            "-o",
            &png,
            "--stats",
            &js,
        ];
        if let Some(v) = voxel {
            a.extend(["--voxel", v]);
        }
        let err = run(&a);
        let top = if want == "u16" { "0..65535" } else { "0..255" };
        assert!(err.contains(&format!("mapped to {top} ({want}")), "{err}");
        assert_eq!(stats(Path::new(&js))["voxel"], want, "{tag}");
        assert!(
            png_params(Path::new(&png)).contains(&format!("\"voxel\":\"{want}\"")),
            "{tag}"
        );
        if voxel.is_some() {
            assert!(
                stats(Path::new(&js))["input"]
                    .as_str()
                    .unwrap()
                    .ends_with(&format!("--voxel {want}")),
                "{tag}"
            );
        }
    }
    // The shell is narrower than an 8-bit level: 16 bits render it as
    // the f64 reference of the 16-bit data does, 8 bits of the same data
    // smear it over two levels (a thicker, brighter shell).
    let r = s("ref.png");
    run(&[
        "render",
        "--volume",
        wide.to_str().unwrap(),
        "--size",
        "40,36",
        "--tf",
        tf.to_str().unwrap(),
        "--path",
        "reference",
        "-o",
        &r,
    ]);
    let truth = pixels(&r).2;
    assert!(truth.iter().any(|&v| v > 50), "the shell shows");
    let off = |n: &str| {
        let img = pixels(p(n)).2;
        let d: Vec<u8> = img
            .iter()
            .zip(&truth)
            .map(|(a, b)| a.abs_diff(*b))
            .collect();
        (
            *d.iter().max().unwrap(),
            d.iter().filter(|&&x| x > 8).count(),
        )
    };
    let (w16, w8) = (off("wide-u16.png"), off("wide-u8.png"));
    assert!(w16.0 <= 1, "u16 vs reference: {w16:?}");
    assert!(w8.1 > 30, "u8 vs reference: {w8:?}");
}

#[test]
fn sixteen_bit_frames_agree_across_ranks_and_prepared_files() {
    let d = tempfile::tempdir().unwrap();
    let wide = ball_nhdr(d.path(), "wide", -1000, 3000);
    let tf = narrow_tf(d.path());
    let v = wide.to_str().unwrap();
    let t = tf.to_str().unwrap();
    let s = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let img = |args: &[&str], out: &str| {
        let mut a = vec!["render", "--size", "40,36", "--tf", t, "--ert", "1", "-o"];
        let o = s(out);
        a.push(&o);
        a.extend_from_slice(args);
        run(&a);
        pixels(d.path().join(out)).2
    };
    let one = img(&["--volume", v], "one.png");
    // i = 0 on 8 ranks: the single-rank image within one level
    // (tests/pipeline.rs's budget for compositing order).
    let eight = img(&["--volume", v, "--ranks", "8"], "eight.png");
    let worst = one
        .iter()
        .zip(&eight)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(worst <= 1, "1 vs 8 ranks differ by {worst} levels");
    // Prepared rank files (linear and bricked) give the bytes the shares
    // built on the fly give.
    for (i, brick) in [("0", "0"), ("2", "0"), ("1", "16")] {
        let dir = s(&format!("prep{i}-{brick}"));
        run(&[
            "prepare",
            "--volume",
            v,
            "--ranks",
            "4",
            "--interleave",
            i,
            "--brick",
            brick,
            "--out",
            &dir,
        ]);
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(Path::new(&dir).join("manifest.json")).unwrap())
                .unwrap();
        assert_eq!(m["voxel"], "u16");
        let h = kernel::rankfile::RankFile::open(&Path::new(&dir).join("rank00001.ivrb")).unwrap();
        assert_eq!(h.header.voxel_bytes, 2);
        let a = img(&["--prepared", &dir], &format!("p{i}-{brick}.png"));
        let mut args = vec!["--volume", v, "--ranks", "4", "--interleave", i];
        if brick != "0" {
            args.extend(["--brick", brick]);
        }
        let b = img(&args, &format!("v{i}-{brick}.png"));
        assert!(
            a == b,
            "i={i} brick={brick}: prepared and on-the-fly pixels differ"
        );
    }
}

#[test]
fn bad_voxel_flags_are_one_error_line() {
    let d = tempfile::tempdir().unwrap();
    let wide = ball_nhdr(d.path(), "wide", -1000, 3000);
    let out = d.path().join("x.png");
    for (args, needle) in [
        (
            vec![
                "render",
                "--volume",
                wide.to_str().unwrap(),
                "--voxel",
                "u32",
            ],
            "--voxel 'u32' must be u8 or u16",
        ),
        (
            vec!["render", "--dataset", "hipip", "--voxel", "u16"],
            "--voxel applies to an NRRD or NIfTI --volume",
        ),
        (
            vec![
                "render",
                "--prepared",
                d.path().to_str().unwrap(),
                "--voxel",
                "u16",
            ],
            "a --prepared folder keeps the width",
        ),
    ] {
        let mut a = args.clone();
        a.extend(["-o", out.to_str().unwrap()]);
        let (code, err) = ivr(&a);
        assert_eq!(code, 2, "{a:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{a:?}: {err}");
        assert!(
            err.starts_with("ivr: error: ") && err.contains(needle),
            "{a:?}: {err}"
        );
        assert!(!out.exists(), "{a:?} wrote an image");
    }
}

/// Presets in Hounsfield units (#12) are control points in the data's
/// units: on an HU volume they render what the same points in a file
/// render, whatever `--range` stores (bone stays bone), at either width;
/// on 8-bit data, which carry no units, they are an error.
#[test]
fn hounsfield_presets_are_points_in_data_units() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    // Air (−1000 HU) around soft tissue (40 HU) around bone (1200 HU).
    common::hu_ball_nhdr(d.path(), "hu", 24, (5.0, 1200, 40));
    // ct-bone-hu's points, as a file.
    std::fs::write(
        p("bone.tf"),
        "150,0,0,0,0\n300,0.9,0.6,0.5,0.15\n1000,1,0.95,0.85,0.9\n3000,1,1,1,0.95\n",
    )
    .unwrap();
    let vol = p("hu.nhdr");
    let img = |tf: &str, extra: &[&str], out: &str| {
        let o = p(out);
        let mut a = vec![
            "render", "--volume", &vol, "--size", "32,32", "--tf", tf, "-o", &o,
        ];
        a.extend_from_slice(extra);
        run(&a);
        pixels(&o).2
    };
    for (extra, tag) in [
        (vec![], "own range"),
        (vec!["--range", "-1024,3071"], "CT range"),
        (vec!["--voxel", "u8"], "8 bits"),
    ] {
        let a = img("ct-bone-hu", &extra, "a.png");
        let b = img(&p("bone.tf"), &extra, "b.png");
        assert!(a == b, "{tag}: preset and file differ");
        assert!(a.iter().any(|&v| v > 100), "{tag}: the bone shows");
    }
    // Soft tissue only: the 40 HU shell shows, the image differs from bone's.
    assert!(img("ct-soft-hu", &[], "s.png") != img("ct-bone-hu", &[], "a.png"));
    let (code, err) = ivr(&[
        "render",
        "--dataset",
        "head",
        "--tf",
        "ct-bone-hu",
        "-o",
        &p("h.png"),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("Hounsfield units"), "{err}");
    assert!(!Path::new(&p("h.png")).exists());
}

/// A time series whose steps would be stored at different widths (each
/// step's range decides) is refused before any frame is written, and
/// `--voxel` stores them alike.
#[test]
fn a_time_series_is_stored_at_one_width() {
    let d = tempfile::tempdir().unwrap();
    ball_nhdr(d.path(), "t1", 10, 200);
    ball_nhdr(d.path(), "t2", -1000, 3000);
    let series = d.path().join("t%d.nhdr");
    let frames = d.path().join("f%d.png");
    let a = [
        "render",
        "--volume",
        series.to_str().unwrap(),
        "--frames",
        "1..2",
        "--size",
        "16,16",
        "-o",
        frames.to_str().unwrap(),
    ];
    let (code, err) = ivr(&a);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("time step 2") && err.contains("give --voxel"),
        "{err}"
    );
    assert!(!d.path().join("f1.png").exists(), "a frame was written");
    let mut b = a.to_vec();
    b.extend(["--voxel", "u16"]);
    run(&b);
    assert!(d.path().join("f2.png").exists());
}
