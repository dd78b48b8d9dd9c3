//! The `ivr` binary end to end: determinism, bad input, atomic outputs.
use std::path::Path;
use std::process::Command;
mod common;

/// Where the tests' ivr looks for an `ivr tune` plan: nowhere, so a plan a
/// developer tuned on this machine cannot change what the tests compare.
const NO_PLAN: &str = "/nonexistent/ivr-tests-use-no-plan.json";

/// The ivr binary, with no plan.
fn common_cmd() -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_ivr"));
    c.env("IVR_PLAN", NO_PLAN);
    c
}

fn ivr() -> Command {
    common_cmd()
}

fn run_ok(args: &[&str]) {
    let o = ivr().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "ivr {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Runs ivr expecting exit code 2 and a message containing `needle`.
fn run_err(args: &[&str], needle: &str) {
    let o = ivr().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "ivr {args:?}: want exit 2, got {:?}; stderr: {err}",
        o.status
    );
    assert!(
        err.contains(needle),
        "ivr {args:?}: stderr lacks '{needle}': {err}"
    );
    assert!(!err.contains("panicked"), "ivr {args:?} panicked: {err}");
}

#[test]
fn same_command_gives_same_bytes_for_one_and_two_threads() {
    let d = tempfile::tempdir().unwrap();
    let mut imgs = Vec::new();
    for (t, name) in [
        ("1", "a.png"),
        ("1", "b.png"),
        ("2", "c.png"),
        ("2", "d.png"),
    ] {
        let out = d.path().join(name);
        run_ok(&[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "96,80",
            "--threads",
            t,
            "--out",
            out.to_str().unwrap(),
        ]);
        imgs.push(std::fs::read(&out).unwrap());
    }
    assert!(
        imgs.windows(2).all(|w| w[0] == w[1]),
        "PNG bytes differ between runs or thread counts"
    );
}

#[test]
fn stats_json_has_the_documented_fields() {
    let d = tempfile::tempdir().unwrap();
    let (out, st) = (d.path().join("h.png"), d.path().join("h.json"));
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "64,64",
        "--out",
        out.to_str().unwrap(),
        "--stats",
        st.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&st).unwrap()).unwrap();
    for k in [
        "dataset",
        "dims",
        "width",
        "height",
        "step",
        "shading",
        "normals",
        "threads",
        "samples_total",
        "render_s",
        "msamples_per_s",
        "msamples_per_s_per_thread",
        "samples_evaluated",
        "isa",
        "gathers",
        "path",
        "skip",
    ] {
        assert!(v.get(k).is_some(), "stats lack {k}: {v}");
    }
    assert!(v["samples_total"].as_u64().unwrap() > 1000);
    assert_eq!(v["path"].as_str(), Some("simd"));
    assert!(v["samples_evaluated"].as_u64() < v["samples_total"].as_u64());
    assert_eq!(v["width"].as_u64(), Some(64));
    // What reproduces the image (#12), one rank and many alike: the
    // dataset's default transfer function or the one given, the zoom,
    // the field of view of a perspective view, the spacing, the version.
    let want_version = format!("ivr {}", env!("CARGO_PKG_VERSION"));
    let check = |v: &serde_json::Value, tf: &str, fov: Option<f64>| {
        assert_eq!(v["tf"], tf, "{v}");
        assert_eq!(v["zoom"].as_f64(), Some(1.5), "{v}");
        assert_eq!(v["fov_deg"].as_f64(), fov, "{v}");
        assert_eq!(v["spacing"], serde_json::json!([3.2, 3.2, 1.5]), "{v}");
        assert_eq!(v["version"], want_version.as_str(), "{v}");
        assert!(!v["cpu"].as_str().unwrap().is_empty(), "{v}");
        // The input as the flags that name it again, and the opacity
        // correction (on by default).
        assert_eq!(v["input"], "--dataset head", "{v}");
        assert_eq!(v["opacity_correction"], true, "{v}");
        // The stored sample width (#12: 8 bits for the built-in head).
        assert_eq!(v["voxel"], "u8", "{v}");
        // One schema for one rank and N: per-rank figures are arrays of
        // one entry per rank, and the maximum is over them.
        let ranks = v["ranks"].as_u64().unwrap() as usize;
        for k in [
            "load_s",
            "render_s",
            "render_cpu_s",
            "resident_bytes",
            "peak_rss_bytes",
        ] {
            let a = v[k]
                .as_array()
                .unwrap_or_else(|| panic!("{k} is not an array: {v}"));
            assert_eq!(a.len(), ranks, "{k}: {v}");
        }
        for k in ["render_s", "render_cpu_s"] {
            let times: Vec<f64> = serde_json::from_value(v[k].clone()).unwrap();
            assert_eq!(
                v[format!("{k}_max")].as_f64().unwrap(),
                times.iter().cloned().fold(0.0, f64::max),
                "{k}: {v}"
            );
            // Every rank rendered something, on either clock (where the
            // CPU clocks can be read).
            if k == "render_s" || kernel::cpu_clock::available() {
                assert!(times.iter().all(|&t| t > 0.0), "{k}: {v}");
            }
        }
    };
    let (one, many) = (d.path().join("one.json"), d.path().join("many.json"));
    let common = [
        "render",
        "--dataset",
        "head",
        "--size",
        "32,32",
        "--zoom",
        "1.5",
    ];
    let mut a = common.to_vec();
    a.extend([
        "--out",
        out.to_str().unwrap(),
        "--stats",
        one.to_str().unwrap(),
    ]);
    run_ok(&a);
    check(
        &serde_json::from_slice(&std::fs::read(&one).unwrap()).unwrap(),
        "ct-bone",
        None,
    );
    let one_text = kernel::image::read_png_text(&out).unwrap();
    let mut b = common.to_vec();
    b.extend([
        "--ranks",
        "2",
        "--tf",
        "gray",
        "--projection",
        "persp",
        "--fov",
        "20",
        "--out",
        out.to_str().unwrap(),
        "--stats",
        many.to_str().unwrap(),
    ]);
    run_ok(&b);
    check(
        &serde_json::from_slice(&std::fs::read(&many).unwrap()).unwrap(),
        "gray",
        Some(20.0),
    );
    // The PNG carries the parameters that decide its pixels (#12), the
    // same fields as the stats.
    let text = kernel::image::read_png_text(&out).unwrap();
    let get = |k: &str| {
        text.iter()
            .find(|(key, _)| key == k)
            .map(|(_, t)| t.clone())
            .unwrap_or_else(|| panic!("no {k} chunk in {text:?}"))
    };
    assert_eq!(get("Software"), want_version);
    let p: serde_json::Value = serde_json::from_str(&get("ivr:parameters")).unwrap();
    let st: serde_json::Value = serde_json::from_slice(&std::fs::read(&many).unwrap()).unwrap();
    for k in [
        "input",
        "dataset",
        "dims",
        "width",
        "height",
        "view",
        "projection",
        "step",
        "shading",
        "normals",
        "ert",
        "ranks",
        "interleave",
        "tf",
        "zoom",
        "fov_deg",
        "up",
        "roll_deg",
        "spacing",
        "background",
        "opacity_correction",
        "version",
    ] {
        assert_eq!(p[k], st[k], "{k}: png {p} stats {st}");
    }
    assert_eq!(p["fov_deg"].as_f64(), Some(20.0));
    // At i = 0 nothing is filtered, whatever --filter says.
    assert_eq!(p["filter"], "none");
    // Nothing that leaves the pixels as they are (timings, the CPU).
    for k in ["render_s", "cpu", "threads", "frame_s"] {
        assert!(p.get(k).is_none(), "{k} in {p}");
    }
    // The one-rank PNG too, against its own stats.
    let st1: serde_json::Value = serde_json::from_slice(&std::fs::read(&one).unwrap()).unwrap();
    let p1 = &one_text.iter().find(|t| t.0 == "ivr:parameters").unwrap().1;
    let p1: serde_json::Value = serde_json::from_str(p1).unwrap();
    for k in [
        "input", "width", "view", "tf", "zoom", "spacing", "path", "gradient",
    ] {
        assert_eq!(p1[k], st1[k], "{k}: png {p1} stats {st1}");
    }
    assert_eq!(p1["ranks"], 1);
    assert_eq!(p["precision"], st["precision"]);
}

#[test]
fn compare_prints_metrics() {
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a.png"), d.path().join("b.png"));
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "64,64",
        "--out",
        a.to_str().unwrap(),
    ]);
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "64,64",
        "--step",
        "1",
        "--out",
        b.to_str().unwrap(),
    ]);
    let o = ivr()
        .args(["compare", a.to_str().unwrap(), b.to_str().unwrap()])
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    for k in ["max_abs=", "mean_abs=", "psnr_db=", "ssim="] {
        assert!(s.contains(k), "compare output lacks {k}: {s}");
    }
    assert!(
        !s.contains("psnr_db=inf"),
        "different steps should differ: {s}"
    );
}

/// `--normals cell` is a scene parameter: recorded in the stats and the
/// image's parameters, a change of the shaded pixels only (with shading
/// off the estimator is never used: the same pixels), and an unknown
/// estimator is one error line.
#[test]
fn normals_change_shading_only_and_are_recorded() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    for (normals, shading) in [
        ("central", "on"),
        ("cell", "on"),
        ("central", "off"),
        ("cell", "off"),
    ] {
        run_ok(&[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "64,64",
            "--shading",
            shading,
            "--normals",
            normals,
            "--out",
            &p(&format!("{normals}-{shading}.png")),
            "--stats",
            &p(&format!("{normals}-{shading}.json")),
        ]);
        let st: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(p(&format!("{normals}-{shading}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(st["normals"], normals, "stats: {st}");
        let text = kernel::image::read_png_text(Path::new(&p(&format!("{normals}-{shading}.png"))))
            .unwrap();
        let params = text
            .iter()
            .find(|(k, _)| k == "ivr:parameters")
            .map(|(_, t)| serde_json::from_str::<serde_json::Value>(t).unwrap())
            .expect("the PNG carries its parameters");
        assert_eq!(params["normals"], normals, "image parameters: {params}");
    }
    let px = |n: &str| common::pixels(p(n)).2;
    assert_ne!(
        px("central-on.png"),
        px("cell-on.png"),
        "the cell estimator must change shaded pixels"
    );
    assert_eq!(
        px("central-off.png"),
        px("cell-off.png"),
        "without shading the estimator is unused"
    );
    run_err(
        &[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "64,64",
            "--normals",
            "sobel",
            "--out",
            &p("bad.png"),
        ],
        "normals",
    );
    assert!(!Path::new(&p("bad.png")).exists());
}

#[test]
fn bad_inputs_fail_cleanly_and_leave_no_output() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    std::fs::write(p("v.raw"), vec![7u8; 1000]).unwrap();
    std::fs::write(p("nan.tf"), "0,0,0,nan\n".repeat(256)).unwrap();
    std::fs::write(p("short.tf"), "0,0,0,0.5\n".repeat(10)).unwrap();
    std::fs::write(
        p("bad.nhdr"),
        "NRRD0004\ntype: double\ndimension: 3\nsizes: 10 10 10\nencoding: raw\ndata file: v.raw\n",
    )
    .unwrap();
    std::fs::write(
        p("trunc.nhdr"),
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 10 10\nencoding: raw\ndata file: v.raw\n",
    )
    .unwrap();
    let out = p("out.png");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "--volume".into(),
                p("v.raw"),
                "--dims".into(),
                "10,10,11".into(),
            ],
            "1100 bytes",
        ),
        (
            vec![
                "--volume".into(),
                p("v.raw"),
                "--dims".into(),
                "10,10,9".into(),
            ],
            "too long",
        ),
        (
            vec![
                "--volume".into(),
                p("v.raw"),
                "--dims".into(),
                "0,10,10".into(),
            ],
            "dimension x is 0",
        ),
        (
            vec![
                "--volume".into(),
                p("v.raw"),
                "--dims".into(),
                "100000,10,10".into(),
            ],
            "between 2 and",
        ),
        (vec!["--volume".into(), p("v.raw")], "needs --dims"),
        (
            vec![
                "--volume".into(),
                p("missing.raw"),
                "--dims".into(),
                "10,10,10".into(),
            ],
            "missing.raw",
        ),
        (vec!["--volume".into(), p("bad.nhdr")], "type 'double'"),
        (vec!["--volume".into(), p("trunc.nhdr")], "2000 bytes"),
        (vec!["--dataset".into(), "nope".into()], "unknown dataset"),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--tf".into(),
                p("nan.tf"),
            ],
            "finite",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--tf".into(),
                p("short.tf"),
            ],
            "256 entries",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--tf".into(),
                "nosuch".into(),
            ],
            "neither a preset",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--view".into(),
                "nan,0".into(),
            ],
            "not finite",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--size".into(),
                "0,10".into(),
            ],
            "image size",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--size".into(),
                "60000,60000".into(),
            ],
            "GiB",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--projection".into(),
                "persp".into(),
                "--fov".into(),
                "0".into(),
            ],
            "field of view",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--step".into(),
                "0".into(),
            ],
            "step",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--ert".into(),
                "1.5".into(),
            ],
            "early-termination",
        ),
        (
            vec![
                "--dataset".into(),
                "hipip".into(),
                "--zoom".into(),
                "-1".into(),
            ],
            "zoom",
        ),
    ];
    for (args, needle) in cases {
        let mut all: Vec<&str> = vec!["render"];
        all.extend(args.iter().map(|s| s.as_str()));
        all.extend(["--size", "32,32", "--out", &out]);
        // A later --size overrides the earlier one; keep the case's own.
        if args.iter().any(|a| a == "--size") {
            all.truncate(all.len() - 4);
            all.extend(["--out", &out]);
        }
        run_err(&all, needle);
        assert!(!Path::new(&out).exists(), "{args:?} left {out}");
    }
    // Nothing but our inputs in the folder: no stray temp files.
    let n = std::fs::read_dir(d.path()).unwrap().count();
    assert_eq!(n, 5, "temporary files left behind");
}

#[test]
fn unwritable_output_is_an_error() {
    run_err(
        &[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "16,16",
            "--out",
            "/nonexistent-dir/x.png",
        ],
        "folder /nonexistent-dir does not exist",
    );
    // Checked before anything renders (#12): a bad --stats folder leaves
    // no PNG behind, and a name that is not .png is refused.
    let d = tempfile::tempdir().unwrap();
    let png = d.path().join("a.png");
    let png = png.to_str().unwrap();
    let base = ["render", "--dataset", "hipip", "--size", "16,16"];
    let mut a = base.to_vec();
    a.extend(["--out", png, "--stats", "/nonexistent-dir/s.json"]);
    run_err(
        &a,
        "--stats /nonexistent-dir/s.json: folder /nonexistent-dir does not exist",
    );
    assert!(!d.path().join("a.png").exists());
    let jpg = d.path().join("a.jpg");
    let mut b = base.to_vec();
    b.extend(["--out", jpg.to_str().unwrap()]);
    run_err(&b, "ivr writes PNG images; name the file .png");
    assert!(!jpg.exists());
}

/// `ivr prepare` prints a CSV whose rows have the header's fields (#12).
#[test]
fn prepare_prints_a_well_formed_csv() {
    let d = tempfile::tempdir().unwrap();
    let out = ivr()
        .args([
            "prepare",
            "--dataset",
            "hipip",
            "--ranks",
            "4",
            "--interleave",
            "1",
            "--stats",
        ])
        .arg(d.path().join("s.json"))
        .arg("--out")
        .arg(d.path().join("p"))
        .output()
        .unwrap();
    assert!(out.status.success());
    // The stats name the copy of the row loops that ran, as --version does.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("s.json")).unwrap()).unwrap();
    let loops = v["row_loops"].as_str().unwrap();
    assert!(loops == "avx2" || loops.starts_with("baseline ("), "{v}");
    let version = ivr().arg("--version").output().unwrap();
    let version = String::from_utf8(version.stdout).unwrap();
    assert!(
        version.contains(&format!("prepare row loops: {loops};")),
        "{version}"
    );
    assert!(v["input_mb_per_s"].as_f64().unwrap() > 0.0, "{v}");
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 13);
    let rows: Vec<Vec<i64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 4);
    for (r, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), header.len(), "row {r}");
        assert_eq!(row[0], r as i64);
    }
}

#[test]
fn pipeline_bad_inputs_fail_cleanly() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("o.png");
    let o = out.to_str().unwrap();
    for (extra, needle) in [
        (
            ["--interleave", "2"],
            "needs 2^2 to divide the rank count 6",
        ),
        (
            ["--compositor", "tree"],
            "--compositor 'tree' must be one of binary-swap, radix-k, direct-send",
        ),
        (
            ["--balance", "work"],
            "balance \"work\": expected voxels or cost",
        ),
    ] {
        let mut a = vec!["render", "--dataset", "hipip", "--ranks", "6", "--out", o];
        a.extend(extra);
        run_err(&a, needle);
    }
    run_err(
        &[
            "render",
            "--dataset",
            "hipip",
            "--ranks",
            "4",
            "--interleave",
            "3",
            "--out",
            o,
        ],
        "i can be 0 to 2",
    );
    run_err(
        &[
            "prepare",
            "--dataset",
            "hipip",
            "--ranks",
            "4",
            "--filter",
            "cubic",
            "--out",
            d.path().join("x").to_str().unwrap(),
        ],
        "filter 'cubic'",
    );
    let prep = d.path().join("prep");
    let ps = prep.to_str().unwrap();
    run_ok(&[
        "prepare",
        "--dataset",
        "hipip",
        "--ranks",
        "4",
        "--interleave",
        "1",
        "--out",
        ps,
    ]);
    run_ok(&["render", "--prepared", ps, "--size", "32,32", "--out", o]);
    assert!(out.exists());
    std::fs::remove_file(&out).unwrap();
    run_err(
        &[
            "render",
            "--prepared",
            ps,
            "--ranks",
            "8",
            "--size",
            "32,32",
            "--out",
            o,
        ],
        "does not match",
    );
    // Corrupt, truncate, remove rank files.
    let f1 = prep.join("rank00001.ivrb");
    let mut bytes = std::fs::read(&f1).unwrap();
    bytes[40] ^= 0xff;
    std::fs::write(&f1, &bytes).unwrap();
    run_err(
        &["render", "--prepared", ps, "--size", "32,32", "--out", o],
        "header checksum",
    );
    bytes[40] ^= 0xff;
    let n = bytes.len();
    bytes[n - 7] ^= 0x5a;
    std::fs::write(&f1, &bytes).unwrap();
    run_err(
        &["render", "--prepared", ps, "--size", "32,32", "--out", o],
        "data checksum",
    );
    std::fs::write(&f1, &bytes[..n - 100]).unwrap();
    run_err(
        &["render", "--prepared", ps, "--size", "32,32", "--out", o],
        "truncated",
    );
    std::fs::write(&f1, &bytes[..100]).unwrap();
    run_err(
        &["render", "--prepared", ps, "--size", "32,32", "--out", o],
        "too short",
    );
    std::fs::remove_file(&f1).unwrap();
    run_err(
        &["render", "--prepared", ps, "--size", "32,32", "--out", o],
        "rank 1: rank file",
    );
    std::fs::write(prep.join("manifest.json"), "{}").unwrap();
    run_err(
        &["render", "--prepared", ps, "--size", "32,32", "--out", o],
        "not a valid manifest",
    );
    assert!(!out.exists(), "a failed render left {o}");
}

/// `ivr bench composite`: IceT SimpleTiming's columns first, one row per
/// frame, figures that add up; bad input is one clear error.
#[test]
fn bench_composite_prints_icet_columns_and_refuses_bad_input() {
    for c in ["binary-swap", "radix-k", "direct-send"] {
        let o = ivr()
            .args([
                "bench",
                "composite",
                "--ranks",
                "6",
                "--size",
                "64,48",
                "--frames",
                "3",
            ])
            .args(["--compositor", c, "--coverage", "0.5"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8(o.stdout).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert!(lines[0].starts_with(
            "num processes,single-image strategy,width,height,composite time,collect time,bytes sent,frame time,"
        ));
        let cols: Vec<&str> = lines[0].split(',').collect();
        for (f, row) in lines[1..].iter().enumerate() {
            let v: Vec<&str> = row.split(',').collect();
            assert_eq!(v.len(), cols.len(), "{row}");
            assert_eq!(&v[..4], &["6", c, "64", "48"]);
            let num = |k: usize| v[k].parse::<f64>().unwrap();
            // frame time = composite + collect of one rank: at most the sum
            // of the slowest of each (each printed to 1 µs, so three
            // roundings of half a µs apart).
            assert!(num(7) <= num(4) + num(5) + 1.5e-6 + 1e-9, "{row}");
            assert!(num(6) > 0.0, "no bytes sent: {row}");
            assert_eq!(v[8], f.to_string());
            let at = |name: &str| cols.iter().position(|c| *c == name).unwrap();
            assert_eq!(v[at("backend")], "local");
            assert_eq!(v[at("precision")], "f32", "auto is f32 in process");
        }
    }
    // Nothing active: nothing but headers travels.
    let o = ivr()
        .args([
            "bench",
            "composite",
            "--ranks",
            "4",
            "--size",
            "32,32",
            "--frames",
            "1",
            "--coverage",
            "0",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8(o.stdout).unwrap();
    let row: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
    let bytes: u64 = row[6].parse().unwrap();
    assert!(bytes < 4 * 4 * 64, "{bytes} bytes for empty images");
    for (args, needle) in [
        (
            vec!["--coverage", "1.5"],
            "--coverage 1.5 must be between 0 and 1",
        ),
        (
            vec!["--coverage", "NaN"],
            "--coverage NaN must be between 0 and 1",
        ),
        (vec!["--frames", "0"], "--frames 0"),
        (vec!["--ranks", "0"], "--ranks 0"),
        (
            vec!["--ranks", "5000"],
            "at most 1024 ranks run in one process",
        ),
        (vec!["--size", "0,10"], "image size"),
        (vec!["--compositor", "tree"], "--compositor 'tree'"),
        (
            vec!["--precision", "f64"],
            "--precision 'f64' must be auto, f32, u16 or u8",
        ),
    ] {
        let mut a = vec!["bench", "composite"];
        a.extend(args);
        run_err(&a, needle);
    }
}

/// `--balance cost` (#14): prepare records it and its planes, render of
/// the prepared files follows them (the same image as building the shares
/// on the fly with the same flag), and a conflicting `--balance` is
/// refused.
#[test]
fn cost_balance_is_recorded_and_followed() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    // The same scene and split for prepare and render (a view at which
    // the work's medians are off the voxels' ones: at 30,20 this small
    // skull's transparent cells, priced at CELL_COST, leave them on it).
    let scene = [
        "--dataset",
        "skull",
        "--synth-size",
        "64",
        "--ranks",
        "4",
        "--view",
        "250,10",
        "--balance",
        "cost",
    ];
    let prep = p("prep");
    let mut pr = vec!["prepare"];
    pr.extend(scene);
    pr.extend(["--out", &prep]);
    run_ok(&pr);
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("prep/manifest.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(m["balance"], "cost");
    assert_eq!(m["planes"].as_array().unwrap().len(), 3);
    // The planes moved off the voxel medians (or following them would
    // prove nothing).
    let vprep = p("vprep");
    let mut vp = vec!["prepare"];
    vp.extend(&scene[..8]);
    vp.extend(["--out", &vprep]);
    run_ok(&vp);
    let vm: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("vprep/manifest.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(vm["balance"], "voxels");
    assert_ne!(m["planes"], vm["planes"]);
    let view = ["--size", "48,40"];
    let (pa, sa) = (p("a.png"), p("a.json"));
    let mut a = vec!["render", "--prepared", &prep, "--view", "250,10"];
    a.extend(view);
    a.extend(["--out", &pa, "--stats", &sa]);
    run_ok(&a);
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("a.json")).unwrap()).unwrap();
    assert_eq!(st["balance"], "cost");
    let mut b = vec!["render"];
    b.extend(scene);
    b.extend(view);
    let pb = p("b.png");
    b.extend(["--out", &pb]);
    run_ok(&b);
    assert_eq!(common::pixels(&pa), common::pixels(&pb));
    run_err(
        &[
            "render",
            "--prepared",
            &p("prep"),
            "--balance",
            "voxels",
            "--out",
            &p("c.png"),
        ],
        "--balance voxels does not match the cost split",
    );
}

/// `--orbit K` (#10): K frames with the data loaded once, written to the
/// `--out` pattern, one stats line each; the first frame is byte for
/// byte a single render of its view, the others turn by 360/K.
#[test]
fn an_orbit_writes_every_frame_and_its_stats() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let base = [
        "render",
        "--dataset",
        "hipip",
        "--ranks",
        "4",
        "--size",
        "40,32",
    ];
    let (pat, st) = (p("f%03d.png"), p("s.jsonl"));
    let mut a = base.to_vec();
    a.extend(["--orbit", "3", "--out", &pat, "--stats", &st]);
    run_ok(&a);
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&st)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for (f, l) in lines.iter().enumerate() {
        assert_eq!(l["view"][0], 30.0 + 120.0 * f as f64, "frame {f}");
        assert!(d.path().join(format!("f{f:03}.png")).exists());
    }
    assert!(!d.path().join("f003.png").exists());
    for (f, az) in [(0, "30,20"), (2, "270,20")] {
        let one = p(&format!("one{f}.png"));
        let mut b = base.to_vec();
        b.extend(["--view", az, "--out", &one]);
        run_ok(&b);
        assert_eq!(
            std::fs::read(&one).unwrap(),
            std::fs::read(d.path().join(format!("f{f:03}.png"))).unwrap(),
            "frame {f}"
        );
    }
    // One rank renders an orbit too; a pattern-less --out is refused
    // before anything is rendered.
    let mut c = vec![
        "render",
        "--dataset",
        "hipip",
        "--size",
        "24,24",
        "--orbit",
        "2",
    ];
    let one_pat = p("single%d.png");
    c.extend(["--out", &one_pat]);
    run_ok(&c);
    assert!(d.path().join("single1.png").exists());
    for (out, needle) in [
        (p("x.png"), "needs one frame-number pattern"),
        (p("x%3d.png"), "needs one frame-number pattern"),
        (p("x%d%d.png"), "needs one frame-number pattern"),
    ] {
        let mut e = base.to_vec();
        e.extend(["--orbit", "2", "--out", &out]);
        run_err(&e, needle);
    }
    let mut e = base.to_vec();
    e.extend(["--orbit", "0", "--out", &pat]);
    run_err(&e, "--orbit 0 must be between 1 and");
}

/// What the kernel path builds from a share is kept for the share's next
/// frames (`kernel::paths::Tables`; large builds only where the process
/// holds one rank): frames 1 and 2 of an orbit, rendered from what frame
/// 0 built, are byte for byte single renders of their views, on one rank
/// and on four. The flag sets
/// build the linear block table (default), gradients from a linear and
/// from a bricked share, a linear copy of a bricked share (the scalar
/// path), and nothing (bricked shares on the SIMD path).
#[test]
fn orbit_frames_from_kept_tables_equal_single_renders() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    for ranks in ["1", "4"] {
        for extra in [
            &[][..],
            &["--gradient", "precomputed"][..],
            &["--gradient", "precomputed", "--brick", "16"][..],
            &["--path", "scalar", "--brick", "16"][..],
            &["--brick", "16"][..],
        ] {
            let mut base = vec![
                "render",
                "--dataset",
                "hipip",
                "--ranks",
                ranks,
                "--size",
                "40,32",
            ];
            base.extend(extra);
            let (pat, st) = (p("k%d.png"), p("k.jsonl"));
            let mut a = base.clone();
            a.extend(["--orbit", "3", "--out", &pat, "--stats", &st]);
            run_ok(&a);
            // Every frame's stats give each rank's setup before its render.
            for l in std::fs::read_to_string(&st).unwrap().lines() {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                let setup = v["setup_s"].as_array().unwrap();
                assert_eq!(setup.len(), ranks.parse::<usize>().unwrap(), "{l}");
                assert!(
                    setup.iter().all(|x| x.as_f64().is_some_and(|s| s >= 0.0)),
                    "{l}"
                );
            }
            for (f, az) in [(1, "150,20"), (2, "270,20")] {
                let one = p("one.png");
                let mut b = base.clone();
                b.extend(["--view", az, "--out", &one]);
                run_ok(&b);
                assert_eq!(
                    std::fs::read(&one).unwrap(),
                    std::fs::read(d.path().join(format!("k{f}.png"))).unwrap(),
                    "ranks {ranks} {extra:?} frame {f}"
                );
            }
        }
    }
}

/// `--views FILE` (#10): one frame per line, each its own azimuth,
/// elevation, zoom and transfer function, equal byte for byte to a
/// single render with those flags; a bad line is refused before any
/// frame renders.
#[test]
fn a_views_file_renders_one_frame_per_line() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    std::fs::write(
        p("v.csv"),
        "# az, el, zoom, tf\n10,5\n\n200,-30,1.5\n90,60,,gray   # zoom kept\n",
    )
    .unwrap();
    let base = [
        "render",
        "--dataset",
        "hipip",
        "--ranks",
        "2",
        "--size",
        "36,30",
    ];
    let (pat, vf) = (p("v%02d.png"), p("v.csv"));
    let mut a = base.to_vec();
    a.extend(["--views", &vf, "--out", &pat]);
    run_ok(&a);
    assert!(!d.path().join("v03.png").exists());
    for (f, extra) in [
        (0, vec!["--view", "10,5"]),
        (1, vec!["--view", "200,-30", "--zoom", "1.5"]),
        (2, vec!["--view", "90,60", "--tf", "gray"]),
    ] {
        let one = p(&format!("one{f}.png"));
        let mut b = base.to_vec();
        b.extend(extra);
        b.extend(["--out", &one]);
        run_ok(&b);
        assert_eq!(
            std::fs::read(&one).unwrap(),
            std::fs::read(d.path().join(format!("v{f:02}.png"))).unwrap(),
            "frame {f}"
        );
    }
    for (body, needle) in [
        ("10\n", "line 1: 1 fields"),
        ("10,5\n1,2,-1\n", "line 2: the zoom must be positive"),
        ("10,nan\n", "'nan' is not a finite number"),
        ("# nothing\n", "no views in it"),
        ("10,5,1,nosuchtf\n", "nosuchtf"),
    ] {
        std::fs::write(p("bad.csv"), body).unwrap();
        let (bad, out) = (p("bad.csv"), p("b%d.png"));
        let mut e = base.to_vec();
        e.extend(["--views", &bad, "--out", &out]);
        run_err(&e, needle);
        assert!(!d.path().join("b0.png").exists(), "{body}");
    }
}

/// Ctrl-C during an orbit (#10): the run stops between two frames with
/// exit code 130; every frame written is a whole PNG with its stats line.
#[test]
fn ctrl_c_stops_an_orbit_between_frames() {
    for overlap in ["off", "on"] {
        ctrl_c_stops(overlap);
    }
}

fn ctrl_c_stops(overlap: &str) {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let (pat, st) = (p("f%04d.png"), p("s.jsonl"));
    let child = ivr()
        .args([
            "render",
            "--dataset",
            "skull",
            "--synth-size",
            "96",
            "--ranks",
            "2",
            "--size",
            "96,96",
            "--orbit",
            "5000",
            "--out",
            &pat,
            "--stats",
            &st,
            "--overlap",
            overlap,
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    while !d.path().join("f0002.png").exists() {
        assert!(t.elapsed().as_secs() < 60, "no frame after 60 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("ivr: interrupted: stopped after"), "{err}");
    let frames: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('f') && n.ends_with(".png"))
        .collect();
    assert!(
        frames.len() >= 3 && frames.len() < 5000,
        "{} frames",
        frames.len()
    );
    for f in &frames {
        let (w, h, _) = kernel::image::read_png(&d.path().join(f)).unwrap();
        assert_eq!((w, h), (96, 96), "{f}");
    }
    let lines = std::fs::read_to_string(&st).unwrap();
    assert_eq!(lines.lines().count(), frames.len());
}

/// `--trace` (#10): a Chrome trace-event timeline with a track per rank,
/// every stage of every frame nested per thread, exchanges inside their
/// composite; with overlap the renders run on their own thread (tid 1),
/// without it on the compositing thread; overlap changes no byte of any
/// frame.
#[test]
fn a_trace_shows_every_stage_of_every_rank_and_overlap_changes_no_byte() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let base = [
        "render",
        "--dataset",
        "hipip",
        "--ranks",
        "4",
        "--interleave",
        "1",
        "--size",
        "48,40",
        "--orbit",
        "3",
    ];
    for ov in ["on", "off"] {
        let (pat, tr) = (p(&format!("{ov}%d.png")), p(&format!("{ov}.json")));
        let mut a = base.to_vec();
        a.extend(["--overlap", ov, "--out", &pat, "--trace", &tr]);
        run_ok(&a);
        let spans = common::check_trace(Path::new(&tr), 4, 3);
        let want = if ov == "on" { 1 } else { 0 };
        assert!(
            spans
                .iter()
                .filter(|e| e["name"] == "render")
                .all(|e| e["tid"] == want),
            "overlap {ov}"
        );
        assert!(
            spans.iter().any(|e| e["name"] == "exchange"),
            "G = 2 exchanges"
        );
    }
    for f in 0..3 {
        assert_eq!(
            std::fs::read(d.path().join(format!("on{f}.png"))).unwrap(),
            std::fs::read(d.path().join(format!("off{f}.png"))).unwrap(),
            "frame {f}"
        );
    }
    // One rank without --ranks traces too (one track).
    let (one, tr1) = (p("one.png"), p("one.json"));
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "48,40",
        "--out",
        &one,
        "--trace",
        &tr1,
    ]);
    common::check_trace(Path::new(&tr1), 1, 1);
    // A trace must be named .json and go to an existing folder, checked
    // before anything renders; --overlap is on, off or auto.
    let out = p("x%d.png");
    let mut a = base.to_vec();
    a.extend(["--out", &out, "--overlap", "maybe"]);
    run_err(&a, "--overlap maybe: want on, off or auto");
    for (t, needle) in [
        (p("t.txt"), "name the file .json"),
        (p("nodir/t.json"), "--trace"),
    ] {
        let mut a = base.to_vec();
        a.extend(["--out", &out, "--trace", &t]);
        run_err(&a, needle);
        assert!(!d.path().join("x0.png").exists());
    }
}

/// `--frames A..B` (#10): the time steps of a `--volume` pattern, each
/// rank loading its share of each step; frame file numbers are the
/// steps'; every frame equals a render of its step alone; a missing step
/// is one error before anything renders.
#[test]
fn a_time_series_renders_each_step_as_its_own_render_would() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let n = 24usize;
    for t in 1..=3usize {
        // A ball whose radius and brightness change with the step.
        let mut v = vec![0u8; n * n * n];
        for (i, x) in v.iter_mut().enumerate() {
            let (a, b, c) = (i % n, (i / n) % n, i / (n * n));
            let r2 = [a, b, c]
                .iter()
                .map(|&q| (q as f64 - n as f64 / 2.0).powi(2))
                .sum::<f64>();
            if r2.sqrt() < 4.0 + 2.5 * t as f64 {
                *x = (60 * t + a * 3) as u8;
            }
        }
        std::fs::write(d.path().join(format!("t{t:02}.raw")), v).unwrap();
    }
    let dims = format!("{n},{n},{n}");
    let vol = p("t%02d.raw");
    let common = [
        "render", "--dims", &dims, "--tf", "hipip", "--ranks", "2", "--size", "32,32",
    ];
    let (pat, st, tr) = (p("f%03d.png"), p("s.jsonl"), p("tr.json"));
    let mut a = common.to_vec();
    a.extend([
        "--volume", &vol, "--frames", "1..3", "--out", &pat, "--stats", &st,
    ]);
    a.extend(["--trace", &tr]);
    run_ok(&a);
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&st)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    let spans = common::check_trace(Path::new(&tr), 2, 3);
    let mut frames = Vec::new();
    for t in 1..=3usize {
        assert_eq!(lines[t - 1]["time_step"], t as u64);
        // Each step's shares are loaded for it, on every rank.
        for r in 0..2u64 {
            assert!(spans.iter().any(|e| e["name"] == "load"
                && e["pid"] == r
                && e["args"]["frame"] == t as u64 - 1));
        }
        let one = p(&format!("one{t}.png"));
        let step = p(&format!("t{t:02}.raw"));
        let mut b = common.to_vec();
        b.extend(["--volume", &step, "--out", &one]);
        run_ok(&b);
        let got = common::pixels(d.path().join(format!("f{t:03}.png")));
        assert_eq!(common::pixels(&one), got, "step {t}");
        frames.push(got);
    }
    assert!(frames[0] != frames[2], "the steps differ");
    let mut e = common.to_vec();
    let out = p("m%03d.png");
    e.extend(["--volume", &vol, "--frames", "2..5", "--out", &out]);
    run_err(&e, "time step 4");
    assert!(!d.path().join("m002.png").exists());
    // A step of the wrong size is refused before the first frame.
    std::fs::write(d.path().join("t04.raw"), vec![0u8; 10]).unwrap();
    let mut e = common.to_vec();
    e.extend(["--volume", &vol, "--frames", "2..4", "--out", &out]);
    run_err(&e, "t04.raw");
    assert!(!d.path().join("m002.png").exists());
    // A --volume without a step pattern is an error naming --volume.
    let mut e = common.to_vec();
    let plain = p("t01.raw");
    e.extend(["--volume", &plain, "--frames", "1..2", "--out", &out]);
    run_err(&e, "--volume");
    for (f, needle) in [
        ("3..1", "before the first"),
        ("1-3", "no '..'"),
        ("a..3", "not a step"),
    ] {
        let mut e = common.to_vec();
        e.extend(["--volume", &vol, "--frames", f, "--out", &out]);
        run_err(&e, needle);
    }
}

/// `ivr tf NAME` prints the table `--tf FILE` reads: rendering with the
/// printed file gives the preset's bytes. `--isa` names a SIMD path
/// (#16): every path this CPU runs gives an image within one level of the
/// portable one, and an unknown name is one error.
#[test]
fn tf_prints_a_readable_table_and_isa_picks_a_path() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let o = ivr().args(["tf", "hipip"]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text.lines().filter(|l| !l.starts_with('#')).count(), 256);
    std::fs::write(p("tf.txt"), &text).unwrap();
    let base = ["render", "--dataset", "hipip", "--size", "48,40"];
    let mut a = base.to_vec();
    let (pre, file) = (p("pre.png"), p("file.png"));
    a.extend(["--out", &pre]);
    run_ok(&a);
    let tf = p("tf.txt");
    let mut b = base.to_vec();
    b.extend(["--tf", &tf, "--out", &file]);
    run_ok(&b);
    assert_eq!(common::pixels(&pre), common::pixels(&file));
    run_err(&["tf", "nope"], "neither a preset");
    let portable = p("portable.png");
    let mut c = base.to_vec();
    c.extend(["--isa", "portable", "--out", &portable]);
    run_ok(&c);
    let (_, _, want) = kernel::image::read_png(Path::new(&portable)).unwrap();
    for isa in [
        "best",
        "avx2-gathers",
        "avx2-loads",
        "avx512-gathers",
        "avx512-loads",
    ] {
        let out = p(&format!("{isa}.png"));
        let mut e = base.to_vec();
        e.extend(["--isa", isa, "--out", &out]);
        let o = ivr().args(&e).output().unwrap();
        if isa != "best" && !o.status.success() {
            // A CPU without AVX2 + FMA (or AVX-512): one error naming it.
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{err}");
            let lacks = if isa.starts_with("avx512") {
                "no AVX-512"
            } else {
                "no AVX2 + FMA"
            };
            assert!(err.contains(lacks), "{err}");
            assert!(!Path::new(&out).exists(), "{isa}: an image after the error");
            continue;
        }
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (_, _, got) = kernel::image::read_png(Path::new(&out)).unwrap();
        let worst = got
            .iter()
            .zip(&want)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst <= 1, "--isa {isa}: {worst} levels from portable");
    }
    let mut e = base.to_vec();
    let out = p("x.png");
    e.extend(["--isa", "sse9", "--out", &out]);
    run_err(
        &e,
        "--isa sse9: want best, portable, avx2-gathers, avx2-loads, avx512-gathers or avx512-loads",
    );
}

/// `ivr tune` (#16) writes a plan with this CPU's entry; `ivr render
/// --plan` follows it where its flags leave the choice open, and flags
/// given win; a file that is not a plan is one error.
#[test]
fn tune_writes_a_plan_that_render_follows() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let plan = p("plan.json");
    let o = ivr()
        .args(["tune", "--out", &plan, "--size", "64", "--repeat", "1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    // Every variant measured is a row: 8 per instruction set, then threads.
    assert!(table.lines().count() > 8, "{table}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    assert_eq!(v["format"], "ivr-plan-1");
    let e = &v["entries"][0];
    let best = &e["best"];
    // The playoff: the 4 fastest distinct variants of the first pass and
    // the built-in choice (what a render without a plan runs), timed
    // again; the plan keeps the fastest of those unless the built-in
    // choice is within TIE_MARGIN of it.
    let playoff = e["playoff"].as_array().unwrap();
    assert!((4..=5).contains(&playoff.len()), "{playoff:?}");
    let (bimg, bst) = (p("b.png"), p("b.json"));
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "48,40",
        "--out",
        &bimg,
        "--stats",
        &bst,
    ]);
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&bst).unwrap()).unwrap();
    let is_builtin = |x: &serde_json::Value| {
        x["path"] == b["gathers"]
            && x["brick"] == b["brick"]
            && x["gradient"] == "on-the-fly"
            && x["packet"] == b["packet"]
            && x["huge_pages"] == b["huge_pages"]
            && x["cells"] == b["cells"]
            && x["threads"] == b["threads"]
    };
    let builtin: Vec<&serde_json::Value> = playoff.iter().filter(|x| is_builtin(x)).collect();
    assert_eq!(builtin.len(), 1, "the built-in choice in {playoff:?}");
    let choice = |x: &serde_json::Value| {
        [
            "isa",
            "brick",
            "gradient",
            "packet",
            "huge_pages",
            "cells",
            "threads",
        ]
        .map(|k| x[k].to_string())
    };
    let mut first_pass: Vec<&serde_json::Value> =
        e["variants"].as_array().unwrap().iter().collect();
    first_pass.sort_by(|a, b| {
        a["frame_s"]
            .as_f64()
            .unwrap()
            .total_cmp(&b["frame_s"].as_f64().unwrap())
    });
    let mut want: Vec<[String; 7]> = Vec::new();
    for v in first_pass {
        if want.len() < 4 && !want.contains(&choice(v)) {
            want.push(choice(v));
        }
    }
    if !want.contains(&choice(builtin[0])) {
        want.push(choice(builtin[0]));
    }
    assert_eq!(playoff.iter().map(choice).collect::<Vec<_>>(), want);
    let fastest = playoff
        .iter()
        .map(|x| x["frame_s"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    let b_s = builtin[0]["frame_s"].as_f64().unwrap();
    if !driver::tune::keeps_builtin(fastest, b_s) {
        assert_eq!(
            best["frame_s"].as_f64().unwrap(),
            fastest,
            "the plan keeps the playoff's fastest"
        );
    } else {
        assert_eq!(
            choice(best),
            choice(builtin[0]),
            "the fastest ({fastest} s) is within the margin of the built-in choice ({b_s} s)"
        );
    }
    assert!(playoff.iter().any(|x| choice(x) == choice(best)));
    let (img, st) = (p("a.png"), p("a.json"));
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "48,40",
        "--plan",
        &plan,
        "--out",
        &img,
        "--stats",
        &st,
    ]);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
    assert_eq!(s["brick"], best["brick"]);
    assert_eq!(s["gathers"], best["path"]);
    assert_eq!(s["threads"], best["threads"]);
    assert_eq!(s["packet"], best["packet"]);
    assert_eq!(s["huge_pages"], best["huge_pages"]);
    assert_eq!(s["plan"], plan.as_str());
    // Both packets and both huge-page settings were measured.
    let vs = e["variants"].as_array().unwrap();
    // The cell mask's worth is the scene's: the standard scene, whose plan
    // every scene follows, never tries it off.
    assert!(
        vs.iter().all(|x| x["cells"] == true),
        "a standard-scene variant with the mask off"
    );
    for (key, val) in [
        ("packet", serde_json::json!(8)),
        ("packet", serde_json::json!(16)),
        ("huge_pages", serde_json::json!(true)),
        ("huge_pages", serde_json::json!(false)),
    ] {
        assert!(
            vs.iter().any(|x| x[key] == val),
            "no variant with {key} {val}"
        );
    }
    // A plan written before packets and huge pages were tuned reads as
    // 8 rays and huge pages on; one written before the playoff (no
    // `playoff`) reads too.
    let mut old = v.clone();
    old["entries"][0]
        .as_object_mut()
        .unwrap()
        .remove("playoff")
        .expect("the entry has a playoff");
    let o = old["entries"][0]["best"].as_object_mut().unwrap();
    o.remove("packet");
    o.remove("huge_pages");
    let old_plan = p("old.json");
    std::fs::write(&old_plan, serde_json::to_string(&old).unwrap()).unwrap();
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "48,40",
        "--plan",
        &old_plan,
        "--out",
        &img,
        "--stats",
        &st,
    ]);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
    assert_eq!(s["packet"], 8);
    assert_eq!(s["huge_pages"], true);
    // A flag given wins over the plan.
    let want = if best["brick"] == 0 { "32" } else { "0" };
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "48,40",
        "--plan",
        &plan,
        "--brick",
        want,
        "--out",
        &img,
        "--stats",
        &st,
    ]);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
    assert_eq!(s["brick"].to_string(), want);
    // A plan's precomputed gradients (8-bit words) give way to on-the-fly
    // ones for 16-bit data; asked for with --gradient, they are an error.
    let mut pre = v.clone();
    pre["entries"][0]["best"]["gradient"] = "precomputed".into();
    let pre_plan = p("pre.json");
    std::fs::write(&pre_plan, serde_json::to_string(&pre).unwrap()).unwrap();
    let raw: Vec<u8> = (0..16 * 16 * 16)
        .flat_map(|k: i32| ((k * 7 % 1000) as i16).to_le_bytes())
        .collect();
    std::fs::write(p("w.raw"), raw).unwrap();
    std::fs::write(
        p("w.nhdr"),
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 16 16 16\nencoding: raw\nendian: little\ndata file: w.raw\n",
    )
    .unwrap();
    let wide = p("w.nhdr");
    for (input, gradient) in [(&wide, "on-the-fly"), (&"hipip".to_string(), "precomputed")] {
        let src = if input.ends_with(".nhdr") {
            "--volume"
        } else {
            "--dataset"
        };
        run_ok(&[
            "render", src, input, "--size", "24,24", "--plan", &pre_plan, "--out", &img, "--stats",
            &st,
        ]);
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
        assert_eq!(s["gradient"], gradient, "{input}");
    }
    run_err(
        &[
            "render",
            "--volume",
            &wide,
            "--gradient",
            "precomputed",
            "--out",
            &img,
        ],
        "precomputed gradients hold 8-bit samples only",
    );
    // Re-tuning keeps other CPUs' entries.
    let mut other = v.clone();
    other["entries"][0]["cpu"] = "Some Other CPU".into();
    let mut both = v.clone();
    both["entries"]
        .as_array_mut()
        .unwrap()
        .push(other["entries"][0].clone());
    std::fs::write(&plan, serde_json::to_string(&both).unwrap()).unwrap();
    run_ok(&["tune", "--out", &plan, "--size", "64", "--repeat", "1"]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    assert_eq!(v["entries"].as_array().unwrap().len(), 2);
    let bad = p("bad.json");
    std::fs::write(&bad, "{}").unwrap();
    run_err(
        &[
            "render",
            "--dataset",
            "hipip",
            "--plan",
            &bad,
            "--out",
            &img,
        ],
        "not an ivr plan",
    );
    run_err(&["tune", "--out", &bad, "--size", "64"], "not an ivr plan");
    // On the user's own scene: the entry says which, and a bad view or
    // volume is one error.
    let own = p("own.json");
    run_ok(&[
        "tune",
        "--out",
        &own,
        "--size",
        "64",
        "--repeat",
        "1",
        "--dataset",
        "hipip",
        "--tf",
        "gray",
        "--view",
        "90,-10",
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&own).unwrap()).unwrap();
    let scene = v["entries"][0]["scene"].as_str().unwrap();
    assert!(
        scene.starts_with("hipip 68x68x68 at 64²")
            && scene.contains("tf gray")
            && scene.contains("view 90,-10"),
        "{scene}"
    );
    // A 16-bit volume: no precomputed gradients (8-bit only) and no
    // cell mask to try, and the tune completes.
    let head = format!(
        "{}/data/headsq_64x64x93_int16.nhdr",
        env!("CARGO_MANIFEST_DIR")
    );
    run_ok(&[
        "tune", "--out", &own, "--size", "64", "--repeat", "1", "--volume", &head, "--voxel", "u16",
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&own).unwrap()).unwrap();
    let vs = v["entries"][0]["variants"].as_array().unwrap();
    assert!(vs.len() > 4, "{vs:?}");
    assert!(vs
        .iter()
        .all(|x| x["gradient"] == "on-the-fly" && x["cells"] == true));
    run_err(&["tune", "--out", &own, "--view", "90"], "--view");
    run_err(&["tune", "--out", &own, "--view", "nan,0"], "--view");
    run_err(&["tune", "--out", &own, "--synth-size", "64"], "--dataset");
    run_err(&["tune", "--out", &own, "--dataset", "nosuch"], "nosuch");
    run_err(
        &[
            "tune",
            "--out",
            &own,
            "--volume",
            &p("missing.raw"),
            "--dims",
            "4,4,4",
        ],
        "missing.raw",
    );
}

/// Small honest-output fixes of #12: `--spacing` where it cannot apply,
/// or with a zero, is one error (it used to be accepted and ignored);
/// `-o` is `--out`; the summary line shows the load time; singular
/// counts read as English.
#[test]
fn spacing_that_cannot_apply_is_an_error_and_o_is_out() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let out = p("a.png");
    run_err(
        &[
            "render",
            "--dataset",
            "hipip",
            "--spacing",
            "1,1,2",
            "--out",
            &out,
        ],
        "--spacing applies to a raw --volume",
    );
    let raw = p("v.raw");
    std::fs::write(&raw, vec![7u8; 8 * 8 * 8]).unwrap();
    run_err(
        &[
            "render",
            "--volume",
            &raw,
            "--dims",
            "8,8,8",
            "--spacing",
            "1,1,0",
            "--out",
            &out,
        ],
        "positive finite",
    );
    assert!(!Path::new(&out).exists());
    let o = ivr()
        .args([
            "render",
            "--dataset",
            "hipip",
            "--size",
            "32,32",
            "-o",
            &out,
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(Path::new(&out).exists());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("loaded in") && err.contains("rendered in"),
        "{err}"
    );
    run_err(
        &[
            "render",
            "--dataset",
            "hipip",
            "--interleave",
            "1",
            "--ranks",
            "1",
            "--out",
            &out,
        ],
        "for 1 rank i must be 0",
    );
    // Re-preparing a folder for fewer ranks leaves no stale rank file;
    // --filter with prepared files is an error, not ignored.
    let dir = p("prep");
    run_ok(&[
        "prepare",
        "--dataset",
        "hipip",
        "--ranks",
        "4",
        "--out",
        &dir,
    ]);
    run_ok(&[
        "prepare",
        "--dataset",
        "hipip",
        "--ranks",
        "2",
        "--out",
        &dir,
    ]);
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".ivrb"))
        .collect();
    files.sort();
    assert_eq!(files, ["rank00000.ivrb", "rank00001.ivrb"]);
    run_ok(&[
        "render",
        "--prepared",
        &dir,
        "--size",
        "32,32",
        "--out",
        &out,
    ]);
    run_err(
        &[
            "render",
            "--prepared",
            &dir,
            "--filter",
            "box",
            "--out",
            &out,
        ],
        "--filter box",
    );
}

/// The help names every built-in dataset with its default transfer
/// function, and shows the launcher placeholder literally (#12: clap reads
/// `{n}` in help text as a line break).
#[test]
fn help_lists_every_dataset_and_the_launcher_placeholder() {
    let o = ivr().args(["render", "--help"]).output().unwrap();
    let help = String::from_utf8(o.stdout)
        .unwrap()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    for name in kernel::datasets::NAMES {
        let tf = kernel::datasets::default_tf(name);
        assert!(
            help.contains(&format!("{name} ({tf})")),
            "{name} ({tf}) missing: {help}"
        );
    }
    let o = ivr().args(["sweep", "--help"]).output().unwrap();
    let help = String::from_utf8(o.stdout).unwrap();
    assert!(help.contains("mpirun -np {ranks}"), "{help}");
    // `ivr` alone: the command list on stderr, a usage error (exit 2).
    let o = ivr().output().unwrap();
    let err = String::from_utf8(o.stderr).unwrap();
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("Usage: ivr <COMMAND>") && err.contains("render"),
        "{err}"
    );
}

/// `--rebalance` (#14): the planes move between frames from what the
/// frames cost, every frame still equals the single-rank render within
/// 1/255 at i = 0 without early termination (every sample still has one
/// owner), `work` moves are the same with overlap on and off (they
/// depend on frame numbers, not on timing), the stats say what moved and
/// what the reload cost; what cannot re-balance is refused.
#[test]
fn rebalancing_moves_the_planes_and_keeps_every_image() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let views = p("views.txt");
    // A view whose voxel split leaves the work 13 % uneven at N = 8
    // (above the trigger, or nothing would move).
    std::fs::write(&views, "0,0\n".repeat(7)).unwrap();
    let single = p("single.png");
    run_ok(&[
        "render",
        "--dataset",
        "shockwave",
        "--synth-size",
        "64",
        "--size",
        "48,40",
        "--view",
        "0,0",
        "--ert",
        "1",
        "--out",
        &single,
    ]);
    let (_, _, want) = kernel::image::read_png(Path::new(&single)).unwrap();
    let base = [
        "render",
        "--dataset",
        "shockwave",
        "--synth-size",
        "64",
        "--ranks",
        "8",
        "--size",
        "48,40",
        "--ert",
        "1",
        "--views",
        &views,
    ];
    let mut all_moves = Vec::new();
    for ov in ["off", "on"] {
        let (pat, st) = (p(&format!("{ov}%d.png")), p(&format!("{ov}.jsonl")));
        let mut a = base.to_vec();
        a.extend([
            "--rebalance",
            "work",
            "--overlap",
            ov,
            "--out",
            &pat,
            "--stats",
            &st,
        ]);
        run_ok(&a);
        let lines: Vec<serde_json::Value> = std::fs::read_to_string(&st)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 7);
        let moves: Vec<u64> = lines
            .iter()
            .map(|l| l["rebalances"].as_u64().unwrap())
            .collect();
        // A move made from frame k's costs applies from frame k + 2 (by
        // work, frame 0 decides at once).
        assert_eq!(&moves[..3], &[0, 0, 1], "{moves:?}");
        all_moves.push(moves.clone());
        assert!(moves[6] >= 1, "the planes never moved: {moves:?}");
        assert!(lines.iter().all(|l| l["rebalance"] == "work"));
        for (f, l) in lines.iter().enumerate() {
            let reload = l["reload_s_max"].as_f64().unwrap();
            let moved = f > 0 && moves[f] != moves[f - 1];
            assert_eq!(
                reload > 0.0,
                moved,
                "frame {f}: reload {reload}, moves {moves:?}"
            );
        }
        // The work the planes balance got more even.
        let w = |l: &serde_json::Value| l["work_imbalance_pct"].as_f64().unwrap();
        assert!(
            w(&lines[6]) < w(&lines[0]),
            "{} -> {}",
            w(&lines[0]),
            w(&lines[6])
        );
        for f in 0..7 {
            let (_, _, got) =
                kernel::image::read_png(&d.path().join(format!("{ov}{f}.png"))).unwrap();
            let worst = got
                .iter()
                .zip(&want)
                .map(|(a, b)| a.abs_diff(*b))
                .max()
                .unwrap();
            assert!(
                worst <= 1,
                "overlap {ov} frame {f}: {worst}/255 off the single-rank image"
            );
        }
    }
    assert_eq!(
        all_moves[0], all_moves[1],
        "the same moves with overlap off and on"
    );
    for f in 0..7 {
        assert_eq!(
            std::fs::read(d.path().join(format!("on{f}.png"))).unwrap(),
            std::fs::read(d.path().join(format!("off{f}.png"))).unwrap(),
            "frame {f}"
        );
    }
    // By time and by the CPU clocks at i = 1 (groups of two members): it
    // runs, every frame is written and says how it was balanced, and the
    // CPU clocks' imbalance is that of the ranks' CPU seconds.
    for mode in ["time", "cpu"] {
        let (pat, st) = (p(&format!("{mode}%d.png")), p(&format!("{mode}.jsonl")));
        let mut a = base.to_vec();
        a.extend([
            "--interleave",
            "1",
            "--rebalance",
            mode,
            "--out",
            &pat,
            "--stats",
            &st,
        ]);
        run_ok(&a);
        let text = std::fs::read_to_string(&st).unwrap();
        assert_eq!(text.lines().count(), 7);
        for l in text.lines() {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            assert_eq!(v["rebalance"], mode, "{v}");
            let cpu: Vec<f64> = serde_json::from_value(v["render_cpu_s"].clone()).unwrap();
            let max = cpu.iter().cloned().fold(0.0, f64::max);
            let mean = cpu.iter().sum::<f64>() / cpu.len() as f64;
            let want = if max > 0.0 {
                100.0 * (max - mean) / max
            } else {
                0.0
            };
            let got = v["cpu_imbalance_pct"].as_f64().unwrap();
            assert!((got - want).abs() < 1e-9, "{got} vs {want}: {v}");
        }
        assert!(d.path().join(format!("{mode}6.png")).exists());
    }
    // What cannot re-balance.
    let out = p("x%d.png");
    let mut a = base.to_vec();
    a.extend(["--rebalance", "maybe", "--out", &out]);
    run_err(&a, "--rebalance maybe: want off, time, cpu or work");
    // One group, one rank without --ranks (refused, not silently one
    // render), too few frames for a move to apply.
    for (extra, needle) in [
        (&["--ranks", "1", "--orbit", "4"][..], "no plane to move"),
        (&["--repeat", "4"][..], "no plane to move"),
        (
            &["--ranks", "4", "--orbit", "2"][..],
            "applies from frame k + 2",
        ),
    ] {
        let mut a = vec!["render", "--dataset", "hipip", "--rebalance", "time"];
        a.extend(extra);
        a.extend(["--out", &out]);
        run_err(&a, needle);
    }
    let prep = p("prep");
    run_ok(&[
        "prepare",
        "--dataset",
        "hipip",
        "--ranks",
        "2",
        "--out",
        &prep,
    ]);
    run_err(
        &[
            "render",
            "--prepared",
            &prep,
            "--orbit",
            "4",
            "--rebalance",
            "time",
            "--out",
            &out,
        ],
        "hold fixed boxes",
    );
    assert!(!d.path().join("x0.png").exists());
}

/// Geometry that is never silently wrong (#12): an object sampled with
/// anisotropic voxels, its spacing given by an NRRD `space directions`
/// field (as 3D Slicer writes it), renders as the same object sampled
/// isotropically; the same volume with its spacing dropped does not;
/// `spacings:` and `space directions:` give the same bytes; a rotated
/// frame or both fields at once are one clear error.
#[test]
fn anisotropic_voxels_render_the_same_object_as_isotropic_ones() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    // A smooth ball (radius 0.3 of the box, 0.1 of soft edge) and a
    // slab, over a world box of 63³, sampled with `nz` planes along z.
    let sample = |nz: usize| -> Vec<u8> {
        let dz = 63.0 / (nz - 1) as f64;
        let mut v = Vec::with_capacity(64 * 64 * nz);
        for z in 0..nz {
            for y in 0..64 {
                for x in 0..64 {
                    let (px, py, pz) = (x as f64, y as f64, z as f64 * dz);
                    let r = ((px - 31.5).powi(2) + (py - 31.5).powi(2) + (pz - 40.0).powi(2))
                        .sqrt()
                        / 63.0;
                    let ball = ((0.3 - r) / 0.1 + 0.5).clamp(0.0, 1.0);
                    let slab = ((8.0 - (pz - 14.0).abs()) / 4.0).clamp(0.0, 1.0) * 0.6;
                    v.push((255.0 * ball.max(slab)).round() as u8);
                }
            }
        }
        v
    };
    std::fs::write(p("iso.raw"), sample(64)).unwrap();
    std::fs::write(p("aniso.raw"), sample(22)).unwrap();
    let dz = 63.0 / 21.0;
    // An empty line would end the header: a field only when given.
    let header = |spacing: &str| {
        let line = if spacing.is_empty() {
            String::new()
        } else {
            format!("{spacing}\n")
        };
        format!(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 64 64 22\n{line}encoding: raw\ndata file: aniso.raw\n"
        )
    };
    std::fs::write(
        p("dirs.nhdr"),
        header(&format!("space directions: (1,0,0) (0,1,0) (0,0,{dz})")),
    )
    .unwrap();
    std::fs::write(
        p("flip.nhdr"),
        header(&format!("space directions: (-1,0,0) (0,-1,0) (0,0,{dz})")),
    )
    .unwrap();
    std::fs::write(p("spacings.nhdr"), header(&format!("spacings: 1 1 {dz}"))).unwrap();
    std::fs::write(p("plain.nhdr"), header("")).unwrap();
    // Unshaded: what is compared is where the object is. (Shaded, the
    // coarser z sampling also changes the gradients: 22.6 dB there.)
    let view = [
        "--size",
        "64,64",
        "--view",
        "0,0",
        "--tf",
        "gray",
        "--shading",
        "off",
    ];
    let render = |input: &[&str], out: &str| {
        let mut a = vec!["render"];
        a.extend(input);
        a.extend(view);
        a.extend(["--out", out]);
        run_ok(&a);
        kernel::image::read_png(Path::new(out)).unwrap().2
    };
    let iso = render(
        &["--volume", &p("iso.raw"), "--dims", "64,64,64"],
        &p("iso.png"),
    );
    let aniso = render(&["--volume", &p("dirs.nhdr")], &p("dirs.png"));
    let flat = render(&["--volume", &p("plain.nhdr")], &p("plain.png"));
    let same = |a: &[u8], b: &[u8]| kernel::image::compare(64, 64, a, b);
    let good = same(&iso, &aniso);
    let bad = same(&iso, &flat);
    // Seen from the side (view 0,0: the eye on +X, z up), the slab and
    // the ball are where they are in the world only with the spacing.
    // Measured: 39.3 dB, SSIM 0.996; with the spacing dropped 13.2 dB,
    // SSIM 0.55.
    assert!(
        good.ssim > 0.98 && good.psnr_db > 33.0,
        "anisotropic vs isotropic: {good:?}"
    );
    assert!(bad.ssim < 0.8, "the spacing dropped must show: {bad:?}");
    // Four ranks build their shares with the same spacing.
    let four = render(
        &["--volume", &p("dirs.nhdr"), "--ranks", "4", "--ert", "1"],
        &p("four.png"),
    );
    let one = render(&["--volume", &p("dirs.nhdr"), "--ert", "1"], &p("one.png"));
    let worst = one
        .iter()
        .zip(&four)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(worst <= 1, "{worst}/255 between 1 and 4 ranks");
    assert_eq!(
        aniso,
        render(&["--volume", &p("spacings.nhdr")], &p("spacings.png")),
        "spacings: and space directions: differ"
    );
    // A flipped axis keeps its length and is not mirrored (said in
    // kernel::io::space_directions).
    assert_eq!(
        aniso,
        render(&["--volume", &p("flip.nhdr")], &p("flip.png"))
    );
    std::fs::write(
        p("rot.nhdr"),
        header("space directions: (0.7071,0.7071,0) (-0.7071,0.7071,0) (0,0,3)"),
    )
    .unwrap();
    run_err(
        &["render", "--volume", &p("rot.nhdr"), "--out", &p("rot.png")],
        "not along world axis 0",
    );
    std::fs::write(
        p("both.nhdr"),
        header("spacings: 1 1 3\nspace directions: (1,0,0) (0,1,0) (0,0,3)"),
    )
    .unwrap();
    run_err(
        &[
            "render",
            "--volume",
            &p("both.nhdr"),
            "--out",
            &p("both.png"),
        ],
        "both 'spacings' and 'space directions'",
    );
    assert!(!Path::new(&p("rot.png")).exists() && !Path::new(&p("both.png")).exists());
}

/// `--background` (#12): the colour behind the volume, composited under
/// it in every path: pixels no ray reached show it, every pixel is at
/// least as bright as over black, N ranks at i = 0 without early
/// termination equal one rank within 1/255; bad colours are refused.
#[test]
fn a_background_colour_shows_behind_the_volume() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let base = [
        "render",
        "--dataset",
        "hipip",
        "--size",
        "40,32",
        "--ert",
        "1",
    ];
    let img = |extra: &[&str], name: &str| {
        let mut a = base.to_vec();
        a.extend(extra);
        let out = p(name);
        a.extend(["--out", &out]);
        run_ok(&a);
        kernel::image::read_png(Path::new(&out)).unwrap().2
    };
    let black = img(&[], "black.png");
    let white = img(&["--background", "white"], "white.png");
    let many = img(&["--background", "white", "--ranks", "4"], "many.png");
    let tint = img(&["--background", "0.2,0.4,0.6", "--ranks", "4"], "tint.png");
    // The corner sees no volume.
    assert_eq!(&white[..3], &[255, 255, 255]);
    assert_eq!(&tint[..3], &[51, 102, 153]);
    assert_eq!(&black[..3], &[0, 0, 0]);
    assert!(white.iter().zip(&black).all(|(w, b)| w >= b));
    assert!(white != black);
    let worst = white
        .iter()
        .zip(&many)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(worst <= 1, "{worst}/255 between 1 and 4 ranks");
    // Per pixel, C + (1 − α)·bg: the tint adds bg_c of what white adds.
    let tint1 = img(&["--background", "0.2,0.4,0.6"], "tint1.png");
    for (k, ((t, w), b)) in tint1.iter().zip(&white).zip(&black).enumerate() {
        let want = (*w as f64 - *b as f64) * [0.2, 0.4, 0.6][k % 3] + *b as f64;
        assert!(
            (*t as f64 - want).abs() <= 2.0,
            "pixel {}: {t} for {want}",
            k / 3
        );
    }
    let st = p("bg.json");
    let mut a = base.to_vec();
    let bgp = p("bg.png");
    a.extend(["--background", "0.2,0.4,0.6", "--out", &bgp, "--stats", &st]);
    run_ok(&a);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
    let bg: Vec<f64> = v["background"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        bg.iter()
            .zip([0.2, 0.4, 0.6])
            .all(|(a, b)| (a - b).abs() < 1e-6),
        "{v}"
    );
    for bad in ["grey", "1,1", "0,0,2", "0,nan,0"] {
        let mut a = base.to_vec();
        let out = p("bad.png");
        a.extend(["--background", bad, "--out", &out]);
        run_err(&a, "--background");
    }
    assert!(!Path::new(&p("bad.png")).exists());
}

/// The camera's view-up and roll (#12): `--roll 180` and `--up 0,0,-1`
/// show the side view upside down (each pixel where the other's point
/// reflection is), `--roll 90` turns it clockwise; an up along the view
/// direction or of zero length is refused; the stats say both.
#[test]
fn up_and_roll_turn_the_image() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let (w, h) = (32usize, 32usize);
    let img = |extra: &[&str], name: &str| {
        let mut a = vec![
            "render",
            "--dataset",
            "head",
            "--size",
            "32,32",
            "--view",
            "30,20",
        ];
        a.extend(extra);
        let out = p(name);
        a.extend(["--out", &out]);
        run_ok(&a);
        kernel::image::read_png(Path::new(&out)).unwrap().2
    };
    let px = |v: &[u8], x: usize, y: usize| [0, 1, 2].map(|c| v[(y * w + x) * 3 + c]);
    let near = |a: [u8; 3], b: [u8; 3]| a.iter().zip(&b).all(|(x, y)| x.abs_diff(*y) <= 1);
    let plain = img(&[], "plain.png");
    let flipped = img(&["--roll", "180"], "roll180.png");
    // The head's default view-up is −Z (it is stored feet up), so +Z
    // turns it over.
    let down = img(&["--up", "0,0,1"], "down.png");
    let turned = img(&["--roll", "90"], "roll90.png");
    // A huge up is only a direction.
    let huge = img(&["--up", "0,0,1e300"], "huge.png");
    assert!(plain != flipped, "the roll changed nothing");
    // The head is shown right side up by default: VTK's view-up for it.
    assert_eq!(plain, img(&["--up", "0,0,-1"], "vtk.png"));
    // Looking along Z its −Z up becomes −Y (+Z's becomes +Y): the view
    // from above is the one from +Z up turned half a turn.
    let above = |extra: &[&str], name: &str| {
        let mut a = vec![
            "render",
            "--dataset",
            "head",
            "--size",
            "32,32",
            "--view",
            "0,90",
        ];
        a.extend(extra);
        let out = p(name);
        a.extend(["--out", &out]);
        run_ok(&a);
        kernel::image::read_png(Path::new(&out)).unwrap().2
    };
    let (top, top_plus) = (above(&[], "top.png"), above(&["--up", "0,0,1"], "topz.png"));
    for y in 0..h {
        for x in 0..w {
            assert!(
                near(px(&top, x, y), px(&top_plus, w - 1 - x, h - 1 - y)),
                "top at {x},{y}"
            );
        }
    }
    assert_eq!(down, huge);
    for y in 0..h {
        for x in 0..w {
            let want = px(&plain, w - 1 - x, h - 1 - y);
            assert!(near(px(&flipped, x, y), want), "roll 180 at {x},{y}");
            assert!(near(px(&down, x, y), want), "up 0,0,1 at {x},{y}");
            // Counter-clockwise (VTK's Roll): the top row goes to the
            // left column.
            assert!(
                near(px(&turned, x, y), px(&plain, w - 1 - y, x)),
                "roll 90 at {x},{y}"
            );
        }
    }
    // Four ranks turn alike (their tile rectangles follow the camera).
    let one = img(&["--roll", "90", "--ert", "1"], "one.png");
    let four = img(&["--roll", "90", "--ert", "1", "--ranks", "4"], "four.png");
    let worst = one
        .iter()
        .zip(&four)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(worst <= 1, "roll 90: {worst}/255 between 1 and 4 ranks");
    for ranks in ["1", "2"] {
        let st = p(&format!("s{ranks}.json"));
        run_ok(&[
            "render",
            "--dataset",
            "head",
            "--size",
            "16,16",
            "--up",
            "0,1,0",
            "--roll",
            "-30",
            "--ranks",
            ranks,
            "--out",
            &p("s.png"),
            "--stats",
            &st,
        ]);
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
        assert_eq!(v["up"], serde_json::json!([0.0, 1.0, 0.0]), "{ranks} ranks");
        assert_eq!(v["roll_deg"].as_f64(), Some(-30.0), "{ranks} ranks");
    }
    for (up, needle) in [
        ("0,0,0", "non-zero"),
        ("1,0,0", "parallel"),
        ("0,1", "--up"),
    ] {
        // View 0,0 looks along -X: an up of +X is along it.
        run_err(
            &[
                "render",
                "--dataset",
                "head",
                "--view",
                "0,0",
                "--up",
                up,
                "--out",
                &p("bad.png"),
            ],
            needle,
        );
    }
    assert!(!Path::new(&p("bad.png")).exists());
}

/// Whether this CPU runs the AVX-512 paths.
fn has_avx512() -> bool {
    kernel::simd::resolve(kernel::simd::Isa::Avx512Loads).is_ok()
}

/// Whether this CPU runs the AVX2 + FMA paths.
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `--packet 16` (two registers per packet) and `--huge-pages off` are
/// speed choices (#16): the same PNG bytes as the defaults, on every
/// instruction set this CPU has, in process with ranks too; the stats say
/// which ran; a packet that does not exist is one error line.
#[test]
fn packet_and_huge_pages_change_no_byte() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let base = [
        "render",
        "--dataset",
        "skull",
        "--synth-size",
        "48",
        "--size",
        "70,53",
        "--view",
        "30,20",
    ];
    for isa in [
        "portable",
        "avx2-loads",
        "avx2-gathers",
        "avx512-loads",
        "avx512-gathers",
    ] {
        if isa.starts_with("avx2") && !has_avx2() || isa.starts_with("avx512") && !has_avx512() {
            continue;
        }
        for ranks in [None, Some("4")] {
            let mut shots = Vec::new();
            for (packet, huge) in [("8", "on"), ("16", "on"), ("8", "off"), ("16", "off")] {
                let (img, st) = (p(&format!("{isa}{packet}{huge}.png")), p("s.json"));
                let mut a: Vec<&str> = base.to_vec();
                a.extend(["--isa", isa, "--packet", packet, "--huge-pages", huge]);
                if let Some(n) = ranks {
                    a.extend(["--ranks", n]);
                }
                a.extend(["--out", &img, "--stats", &st]);
                run_ok(&a);
                if ranks.is_none() {
                    let s: serde_json::Value =
                        serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
                    assert_eq!(s["packet"].to_string(), packet);
                    assert_eq!(s["huge_pages"], huge == "on");
                }
                shots.push((packet, huge, std::fs::read(&img).unwrap()));
            }
            for (packet, huge, bytes) in &shots[1..] {
                assert!(
                    *bytes == shots[0].2,
                    "--isa {isa} --ranks {ranks:?}: --packet {packet} --huge-pages {huge} changed the image"
                );
            }
        }
    }
    let img = p("bad.png");
    let mut a: Vec<&str> = base.to_vec();
    a.extend(["--packet", "12", "--out", &img]);
    run_err(&a, "--packet 12: want 8 or 16");
    assert!(!Path::new(&img).exists());
}

/// `--position` and `--focal-point` (#12, VTK's camera): a position along
/// the `--view` direction gives that view's image (orthographic: any
/// distance; perspective: at the default eye distance), a focal point
/// moved by three pixel widths to the right moves the image three pixels
/// left; the stats and the PNG's parameters record both; a position at
/// the focal point, a position with --view or --orbit, and a bad point
/// are refused.
#[test]
fn position_and_focal_point_place_the_camera() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let (w, h) = (32usize, 32usize);
    let img = |extra: &[&str], name: &str| {
        let mut a = vec![
            "render",
            "--dataset",
            "hipip",
            "--size",
            "32,32",
            "--ert",
            "1",
        ];
        a.extend(extra);
        let out = p(name);
        a.extend(["--out", &out]);
        run_ok(&a);
        kernel::image::read_png(Path::new(&out)).unwrap().2
    };
    let worst = |a: &[u8], b: &[u8]| a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
    // hipip: 68³ voxels of spacing 1, so the world box is [0, 67]³.
    let c = [33.5f64; 3];
    let r = 0.5 * 67.0 * 3f64.sqrt();
    let (az, el) = (30f64.to_radians(), 20f64.to_radians());
    let dir = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
    let at = |dist: f64| {
        let q: Vec<String> = (0..3)
            .map(|k| format!("{}", c[k] + dist * dir[k]))
            .collect();
        q.join(",")
    };
    let plain = img(&["--view", "30,20"], "plain.png");
    // Along another view than the default (30,20), so an ignored
    // --position would show.
    let (az2, el2) = (75f64.to_radians(), -35f64.to_radians());
    let dir2 = [el2.cos() * az2.cos(), el2.cos() * az2.sin(), el2.sin()];
    let far: Vec<String> = (0..3)
        .map(|k| format!("{}", c[k] + 500.0 * dir2[k]))
        .collect();
    let placed = img(&["--position", &far.join(",")], "placed.png");
    let other = img(&["--view", "75,-35"], "other.png");
    assert!(worst(&other, &placed) <= 1, "ortho position");
    assert!(worst(&plain, &placed) > 10, "the position changed nothing");
    let persp = ["--projection", "persp", "--fov", "30"];
    let mut a = persp.to_vec();
    a.extend(["--view", "30,20"]);
    let pplain = img(&a, "pplain.png");
    let eye = at(r / 15f64.to_radians().sin());
    let mut b = persp.to_vec();
    b.extend(["--position", &eye]);
    let pplaced = img(&b, "pplaced.png");
    assert!(worst(&pplain, &pplaced) <= 1, "persp position");
    // Nearer in perspective is a bigger image, not the same one.
    let near = at(0.6 * r / 15f64.to_radians().sin());
    let mut b = persp.to_vec();
    b.extend(["--position", &near]);
    assert!(
        worst(&pplain, &img(&b, "pnear.png")) > 10,
        "a nearer eye changed nothing"
    );
    // Screen right = forward × up: forward = −dir, up +Z.
    let right = {
        let f = [-dir[0], -dir[1], -dir[2]];
        let v = [f[1], -f[0], 0.0];
        let n = (v[0] * v[0] + v[1] * v[1]).sqrt();
        [v[0] / n, v[1] / n, 0.0]
    };
    let px = 2.0 * r / h as f64;
    let f: Vec<String> = (0..3)
        .map(|k| format!("{}", c[k] + 3.0 * px * right[k]))
        .collect();
    let focal = f.join(",");
    let moved = img(&["--view", "30,20", "--focal-point", &focal], "moved.png");
    let at_px = |v: &[u8], x: usize, y: usize, k: usize| v[(y * w + x) * 3 + k];
    let mut diff = 0;
    for y in 0..h {
        for x in 0..w - 3 {
            for k in 0..3 {
                diff = diff.max(at_px(&moved, x, y, k).abs_diff(at_px(&plain, x + 3, y, k)));
            }
        }
    }
    assert!(diff <= 1, "focal point 3 px right: {diff}/255");
    assert!(plain != moved);
    // Recorded in the stats and the PNG, one rank and two.
    for ranks in ["1", "2"] {
        let (png, st) = (p(&format!("r{ranks}.png")), p(&format!("r{ranks}.json")));
        run_ok(&[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "16,16",
            "--position",
            "100,0,40",
            "--focal-point",
            "30,30,30",
            "--ranks",
            ranks,
            "--out",
            &png,
            "--stats",
            &st,
        ]);
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
        assert_eq!(v["position"], serde_json::json!([100.0, 0.0, 40.0]), "{v}");
        assert_eq!(
            v["focal_point"],
            serde_json::json!([30.0, 30.0, 30.0]),
            "{v}"
        );
        let text = kernel::image::read_png_text(Path::new(&png)).unwrap();
        let params = &text.iter().find(|t| t.0 == "ivr:parameters").unwrap().1;
        assert!(params.contains("\"position\":[100.0,0.0,40.0]"), "{params}");
    }
    let base = ["render", "--dataset", "hipip", "--size", "16,16", "--out"];
    for (extra, needle) in [
        (vec!["--position", "33.5,33.5,33.5"], "is the focal point"),
        (
            vec!["--position", "1,2,3", "--focal-point", "1,2,3"],
            "is the focal point",
        ),
        (vec!["--position", "1,2"], "--position"),
        (
            vec!["--position", "nan,0,0"],
            "position (NaN, 0, 0) must be finite",
        ),
        (vec!["--focal-point", "1e300,0,0"], "focal point"),
        (vec!["--position", "100,0,0", "--view", "10,10"], "--view"),
        (vec!["--position", "100,0,0", "--orbit", "3"], "--orbit"),
    ] {
        let mut a = base.to_vec();
        let out = p("bad.png");
        a.push(&out);
        a.extend(extra);
        run_err(&a, needle);
        assert!(!Path::new(&out).exists(), "{needle}");
    }
}

/// `--background transparent` (#12): an RGBA PNG with straight alpha whose
/// alpha is what the black and white renders say it is (1 − (white −
/// black)/255) and whose colour composites over black and over white to
/// those renders; no volume, no alpha; four ranks (the gather carries 4
/// bytes a pixel) agree with one; the stats and parameters say so.
#[test]
fn a_transparent_background_writes_rgba() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let decode = |path: &str| {
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let mut rd = dec.read_info().unwrap();
        let mut buf = vec![0; rd.output_buffer_size()];
        let info = rd.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        (info.color_type, buf)
    };
    let img = |extra: &[&str], name: &str| {
        let mut a = vec![
            "render",
            "--dataset",
            "hipip",
            "--size",
            "40,32",
            "--ert",
            "1",
        ];
        a.extend(extra);
        let out = p(name);
        a.extend(["--out", &out]);
        run_ok(&a);
        decode(&out)
    };
    let (_, black) = img(&[], "black.png");
    let (_, white) = img(&["--background", "white"], "white.png");
    let (kind, clear) = img(&["--background", "transparent"], "clear.png");
    assert_eq!(kind, png::ColorType::Rgba);
    assert_eq!(clear.len(), 40 * 32 * 4);
    let (mut seen, mut partial) = (0, 0);
    for k in 0..40 * 32 {
        let a = clear[4 * k + 3] as i32;
        let want_a = 255
            - (0..3)
                .map(|c| white[3 * k + c] as i32 - black[3 * k + c] as i32)
                .sum::<i32>()
                / 3;
        assert!(
            (a - want_a).abs() <= 2,
            "pixel {k}: alpha {a}, black/white say {want_a}"
        );
        for c in 0..3 {
            // Straight colour times alpha is the render over black; plus
            // (1 − alpha)·255 it is the render over white.
            let over_black = (clear[4 * k + c] as i32 * a + 127) / 255;
            assert!(
                (over_black - black[3 * k + c] as i32).abs() <= 2,
                "pixel {k} channel {c}"
            );
            let over_white = over_black + 255 - a;
            assert!(
                (over_white - white[3 * k + c] as i32).abs() <= 3,
                "pixel {k} channel {c}"
            );
        }
        if a == 0 {
            assert_eq!(
                &clear[4 * k..4 * k + 3],
                &[0, 0, 0],
                "pixel {k}: no alpha, colour"
            );
        } else {
            seen += 1;
            partial += (a < 255) as usize;
        }
    }
    assert!(
        seen > 100 && partial > 50,
        "too few translucent pixels to tell: {seen}, {partial}"
    );
    assert_eq!(&clear[..4], &[0, 0, 0, 0], "the corner shows the volume?");
    // Four ranks: the same alpha and premultiplied colour within a level.
    let (_, four) = img(&["--background", "transparent", "--ranks", "4"], "four.png");
    for k in 0..40 * 32 {
        let (a1, a4) = (clear[4 * k + 3] as i32, four[4 * k + 3] as i32);
        assert!(
            (a1 - a4).abs() <= 1,
            "pixel {k}: alpha {a1} vs {a4} on 4 ranks"
        );
        for c in 0..3 {
            let pm = |v: &[u8], a: i32| (v[4 * k + c] as i32 * a + 127) / 255;
            assert!(
                (pm(&clear, a1) - pm(&four, a4)).abs() <= 2,
                "pixel {k} channel {c}"
            );
        }
    }
    let st = p("t.json");
    for ranks in ["1", "2"] {
        run_ok(&[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "16,16",
            "--background",
            "transparent",
            "--ranks",
            ranks,
            "--out",
            &p("t.png"),
            "--stats",
            &st,
        ]);
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
        assert_eq!(v["transparent"], true, "{v}");
        let text = kernel::image::read_png_text(Path::new(&p("t.png"))).unwrap();
        assert!(
            text.iter().any(|t| t.1.contains("\"transparent\":true")),
            "{text:?}"
        );
    }
}

/// A transfer function in the data's own units (#12): control points
/// `value,r,g,b,a` on an i16 CT-like volume mapped from [−1000, 2000] onto
/// 8 bits (`--voxel u8`) give the pixels of the 256-row table those values
/// land on ("bone above 300" is voxel 111 and up), on one rank, on two and
/// from prepared files (16-bit storage, the default for these data,
/// places the step at 300 itself: tests/voxel16.rs); on
/// u8 data the points are the 8-bit values (a file of the `gray` preset's
/// points renders as `--tf gray`); bad point files are refused.
#[test]
fn a_transfer_function_in_data_units() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    // A ball of 1200 "HU" in −1000 air, with a soft 200 "HU" shell.
    common::hu_ball_nhdr(d.path(), "v", 24, (6.0, 1200, 200));
    std::fs::write(
        p("bone.tf"),
        "# value r g b a, in HU\n-1000,0,0,0,0\n299,0,0,0,0\n300,1,0.9,0.8,0.8\n2000,1,0.9,0.8,0.8\n",
    )
    .unwrap();
    // The same function as 256 rows: voxel k is −1000 + k·3000/255, so 110
    // (294 HU) is clear and 111 (306 HU) is bone.
    let rows: String = (0..256)
        .map(|k| {
            if k <= 110 {
                "0,0,0,0\n".to_string()
            } else {
                "1,0.9,0.8,0.8\n".to_string()
            }
        })
        .collect();
    std::fs::write(p("rows.tf"), rows).unwrap();
    let vol = p("v.nhdr");
    let render = |tf: &str, extra: &[&str], out: &str| {
        let mut a = vec![
            "render",
            "--volume",
            &vol,
            "--range",
            "-1000,2000",
            "--voxel",
            "u8",
            "--size",
            "32,32",
        ];
        a.extend(["--tf", tf]);
        a.extend(extra);
        let o = p(out);
        a.extend(["--out", &o]);
        run_ok(&a);
        common::pixels(&o)
    };
    let want = render(&p("rows.tf"), &[], "rows.png");
    assert!(want.2.iter().any(|&v| v > 100), "the bone is not visible");
    assert_eq!(render(&p("bone.tf"), &[], "bone.png"), want);
    assert_eq!(
        render(&p("bone.tf"), &["--ranks", "2"], "bone2.png"),
        render(&p("rows.tf"), &["--ranks", "2"], "rows2.png")
    );
    // Prepared files remember what the voxels stand for.
    run_ok(&[
        "prepare",
        "--volume",
        &p("v.nhdr"),
        "--range",
        "-1000,2000",
        "--voxel",
        "u8",
        "--ranks",
        "2",
        "--out",
        &p("prep"),
    ]);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("prep/manifest.json")).unwrap()).unwrap();
    assert_eq!(m["data_units"], serde_json::json!([-1000.0, 2000.0]), "{m}");
    for (tf, out) in [(p("bone.tf"), "pb.png"), (p("rows.tf"), "pr.png")] {
        run_ok(&[
            "render",
            "--prepared",
            &p("prep"),
            "--size",
            "32,32",
            "--tf",
            &tf,
            "--out",
            &p(out),
        ]);
    }
    assert_eq!(common::pixels(p("pb.png")), common::pixels(p("pr.png")));
    // A time series maps each step's own range unless --range fixes one:
    // points in data units then need --range.
    let header = std::fs::read_to_string(p("v.nhdr")).unwrap();
    for t in 1..=2 {
        std::fs::write(p(&format!("t{t}.nhdr")), &header).unwrap();
    }
    let series = p("t%d.nhdr");
    let frames = p("f%d.png");
    let run = [
        "render", "--volume", &series, "--frames", "1..2", "--size", "16,16",
    ];
    let bone = p("bone.tf");
    let mut a = run.to_vec();
    a.extend(["--tf", &bone, "--out", &frames]);
    run_err(&a, "give --range");
    assert!(!Path::new(&p("f1.png")).exists());
    a.extend(["--range", "-1000,2000"]);
    run_ok(&a);
    assert!(Path::new(&p("f2.png")).exists());
    // u8 data: the values are the voxels themselves.
    std::fs::write(p("gray.tf"), "0 0 0 0 0\n255 1 1 1 0.1\n").unwrap();
    let a = p("g1.png");
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "32,32",
        "--tf",
        &p("gray.tf"),
        "--out",
        &a,
    ]);
    let b = p("g2.png");
    run_ok(&[
        "render",
        "--dataset",
        "hipip",
        "--size",
        "32,32",
        "--tf",
        "gray",
        "--out",
        &b,
    ]);
    let (ga, gb) = (common::pixels(&a).2, common::pixels(&b).2);
    assert!(ga.iter().zip(&gb).all(|(x, y)| x.abs_diff(*y) <= 1));
    for (text, needle) in [
        (
            "0,0,0,0,0\n10,1,1,1,1\n5,1,1,1,1\n",
            "above the previous point",
        ),
        ("0,0,0,0,0\n10,1,1,1,2\n", "a is 2"),
        ("0,0,0,0,0\n10,1,1,1\n", "expected 5 values"),
        ("0,0,0,0,0\nnan,1,1,1,1\n", "must be finite"),
    ] {
        std::fs::write(p("bad.tf"), text).unwrap();
        run_err(
            &[
                "render",
                "--dataset",
                "hipip",
                "--size",
                "8,8",
                "--tf",
                &p("bad.tf"),
                "--out",
                &p("bad.png"),
            ],
            needle,
        );
        assert!(!Path::new(&p("bad.png")).exists());
    }
}

/// `ivr summarize` (#14): a render or prepare that reads the summary
/// places the planes a pass over the volume places (the same image, the
/// same work per rank, the same manifest), and a summary that is not of
/// the input as it is now, or that is damaged, is refused with one line.
#[test]
fn a_summary_places_the_same_planes_and_is_refused_when_stale() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    // 260 voxels an axis: the probe's lattice takes every second one.
    let (raw, sum) = (p("v.raw"), p("v.sum"));
    let (x, xp) = (p("x.png"), p("xp"));
    run_ok(&[
        "export",
        "--dataset",
        "shockwave",
        "--synth-size",
        "260",
        "--out",
        &raw,
    ]);
    let o = ivr()
        .args([
            "summarize",
            "--volume",
            &raw,
            "--dims",
            "260,260,260",
            "--out",
            &sum,
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = String::from_utf8_lossy(&o.stdout);
    assert!(
        line.contains("lattice every 2,2,2 voxels (130x130x130)"),
        "{line}"
    );
    let scene = [
        "--volume",
        &raw,
        "--dims",
        "260,260,260",
        "--tf",
        "shockwave",
        "--ranks",
        "5",
        "--balance",
        "cost",
    ];
    let render = |extra: &[&str], out: &str| {
        let mut a = vec!["render"];
        a.extend(&scene[..8]);
        let (png, json) = (p(&format!("{out}.png")), p(&format!("{out}.json")));
        a.extend(["--size", "64,48", "--out", &png, "--stats", &json]);
        a.extend(extra);
        run_ok(&a);
        serde_json::from_str::<serde_json::Value>(
            &std::fs::read_to_string(p(&format!("{out}.json"))).unwrap(),
        )
        .unwrap()
    };
    let cost = ["--balance", "cost"];
    let (a, b) = (
        render(&cost, "a"),
        render(&["--balance", "cost", "--summary", &sum], "b"),
    );
    assert_eq!(
        (a["summary"].as_str(), b["summary"].as_str()),
        (Some(""), Some(sum.as_str()))
    );
    assert_eq!(common::pixels(p("a.png")), common::pixels(p("b.png")));
    for k in ["evaluated", "walked", "rays", "resident_voxels"] {
        assert_eq!(a[k], b[k], "{k}");
    }
    // The planes are not the voxel medians (or equal planes prove little).
    let v = render(&["--balance", "voxels"], "v");
    assert_ne!(a["resident_voxels"], v["resident_voxels"]);
    // prepare: the same manifest planes with and without.
    let mut manifests = Vec::new();
    for (dir, extra) in [("p1", vec![]), ("p2", vec!["--summary", sum.as_str()])] {
        let mut a = vec!["prepare"];
        a.extend(scene);
        let out = p(dir);
        a.extend(["--out", &out]);
        a.extend(extra);
        run_ok(&a);
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.path().join(dir).join("manifest.json")).unwrap(),
        )
        .unwrap();
        manifests.push(m["planes"].clone());
    }
    assert_eq!(manifests[0], manifests[1]);
    // Refused: a summary without a cost split, of a built-in dataset, of
    // another volume, damaged, or of the input before it changed.
    let mut a = vec!["render"];
    a.extend(&scene[..8]);
    a.extend(["--summary", &sum, "--out", &x]);
    run_err(&a, "only --balance cost reads a summary");
    let mut a = vec!["prepare"];
    a.extend(&scene[..8]);
    a.extend(["--balance", "voxels", "--summary", &sum, "--out", &xp]);
    run_err(&a, "only --balance cost reads a summary");
    run_err(
        &[
            "render",
            "--dataset",
            "hipip",
            "--ranks",
            "4",
            "--balance",
            "cost",
            "--summary",
            &sum,
            "--out",
            &x,
        ],
        "is a built-in dataset",
    );
    run_err(
        &["summarize", "--dataset", "hipip", "--out", &p("h.sum")],
        "a summary is of a volume file",
    );
    assert!(!Path::new(&p("h.sum")).exists());
    run_err(
        &[
            "summarize",
            "--volume",
            &raw,
            "--dims",
            "260,260,260",
            "--out",
            &raw,
        ],
        "exists and is not an ivr summary",
    );
    assert!(std::fs::metadata(&raw).unwrap().len() == 260 * 260 * 260);
    let mut a = vec!["render"];
    a.extend(&scene[..6]);
    a.extend(["--balance", "cost", "--summary", &sum, "--out", &x]);
    run_err(&a, "a render on one rank places no planes");
    // A volume given as the summary is refused without being read whole.
    let mut a = vec!["render"];
    a.extend(scene);
    a.extend(["--summary", &raw, "--out", &x]);
    run_err(&a, "not an ivr summary");
    run_err(
        &[
            "summarize",
            "--volume",
            &raw,
            "--dims",
            "260,260,260",
            "--out",
            &p("no/x.sum"),
        ],
        "does not exist",
    );
    let small = p("s.raw");
    run_ok(&["export", "--dataset", "hipip", "--out", &small]);
    let mut a = vec!["render", "--volume", &small, "--dims", "68,68,68"];
    a.extend(&scene[4..]);
    a.extend(["--summary", &sum, "--out", &x]);
    run_err(&a, "summarizes [260, 260, 260]");
    let mut bad = std::fs::read(&sum).unwrap();
    let mid = bad.len() / 2;
    bad[mid] ^= 0x40;
    std::fs::write(p("bad.sum"), &bad).unwrap();
    let mut a = vec!["render"];
    a.extend(scene);
    let bad_sum = p("bad.sum");
    a.extend(["--summary", &bad_sum, "--out", &x]);
    run_err(&a, "checksum mismatch");
    // One voxel changed in a run the identity hashes (the first 4 KiB).
    let mut v = std::fs::read(&raw).unwrap();
    v[100] ^= 1;
    std::fs::write(&raw, v).unwrap();
    let mut a = vec!["render"];
    a.extend(scene);
    a.extend(["--summary", &sum, "--out", &x]);
    run_err(&a, "made from another state of");
    assert!(!Path::new(&p("x.png")).exists());
}
