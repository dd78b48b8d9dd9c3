//! The study's machinery (issue #5): `ivr sweep`, `ivr report`, `ivr
//! model`, the filters, compositing precision and the Pareto front.
use comm::strategy::{Precision, Strategy};
use driver::study::charts::pareto;
use driver::study::model::{self, Calibration, Network};
use kernel::interleave::{Filter, FILTERS};
use std::path::Path;
use std::process::Command;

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

fn run(args: &[&str]) -> std::process::Output {
    ivr().args(args).output().unwrap()
}

#[test]
fn sweep_writes_rows_images_charts_and_a_report() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("s");
    let o = run(&[
        "sweep",
        "--datasets",
        "hipip",
        "--ranks",
        "1,2",
        "--sizes",
        "48",
        "--knob-size",
        "48",
        "--filters",
        "tent,lanczos",
        "--steps",
        "0.5,2",
        "--erts",
        "0.99",
        "--precisions",
        "f32,u8",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "sweep failed: {err}");
    let rows = driver::study::results::read_csv(&out.join("results.csv")).unwrap();
    // Grid: N=1 i=0, N=2 i=0,1.
    let grid: Vec<_> = rows.iter().filter(|r| r.series == "grid").collect();
    assert_eq!(grid.len(), 3, "{grid:?}");
    // Every row but the deliberately invalid camera succeeded.
    let failed: Vec<_> = rows.iter().filter(|r| r.status != "ok").collect();
    assert_eq!(failed.len(), 1, "{failed:?}");
    assert!(failed[0].error.contains("zoom"), "{:?}", failed[0]);
    for r in rows.iter().filter(|r| r.status == "ok") {
        assert!(out.join(&r.image).exists(), "{} has no image", r.id);
        assert!(out.join(&r.reference).exists(), "{} has no reference", r.id);
        assert!(r.frame_s_emulated > 0.0 && r.ssim.is_some(), "{r:?}");
    }
    // The single-rank, coarse-step run is close to its fine-step reference;
    // interleaving costs quality.
    let one = grid.iter().find(|r| r.ranks == 1).unwrap();
    let il = grid.iter().find(|r| r.interleave == 1).unwrap();
    assert!(one.psnr_db.unwrap() > 40.0, "{one:?}");
    assert!(il.psnr_db.unwrap() < one.psnr_db.unwrap(), "{il:?}");
    // Knob series exist.
    for s in ["filter", "step", "ert", "precision", "opacity", "break"] {
        assert!(rows.iter().any(|r| r.series == s), "no {s} rows");
    }
    for c in [
        "fig4_speedup_hipip",
        "fig5_imbalance",
        "fig7_breakdown",
        "table3_composite",
        "speed_accuracy_hipip",
        "model_frame_time",
        "model_validation",
    ] {
        for ext in ["svg", "png"] {
            let p = out.join(format!("{c}.{ext}"));
            assert!(
                std::fs::metadata(&p)
                    .map(|m| m.len() > 500)
                    .unwrap_or(false),
                "{p:?}"
            );
        }
    }
    assert!(out.join("fig8_images.png").exists());
    // The report regenerates the charts and has every section.
    let md = d.path().join("r.md");
    let o = run(&[
        "report",
        "--dir",
        out.to_str().unwrap(),
        "--out",
        md.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&md).unwrap();
    for h in 1..=10 {
        assert!(
            text.contains(&format!("## {h}.")),
            "report lacks section {h}"
        );
    }
    assert!(
        text.contains("](s/fig4_speedup_hipip.svg)"),
        "links are relative to the report"
    );
    // It quotes the sweep that made the rows, not a preset it did not use.
    assert!(
        text.contains("sweep --datasets hipip --ranks 1,2"),
        "the report names its sweep"
    );
    assert!(!text.contains("--preset full"));
}

#[test]
fn the_model_predicts_rank_counts_that_are_not_powers_of_two() {
    let r = run(&[
        "model",
        "--max-ranks",
        "12",
        "--networks",
        "gige",
        "--sizes",
        "1024",
    ]);
    assert!(r.status.success());
    let out = String::from_utf8_lossy(&r.stdout);
    // N = 12 at every valid i (0, 1, 2) after the powers of two.
    for i in 0..=2 {
        assert!(
            out.contains(&format!(",1024,12,{i},")),
            "no N=12 i={i} row: {out}"
        );
    }
    assert!(!out.contains(",1024,12,3,"));
}

#[test]
fn sweep_and_model_reject_bad_input() {
    let d = tempfile::tempdir().unwrap();
    let o = d.path().join("x");
    let o = o.to_str().unwrap();
    for (args, needle) in [
        (vec!["sweep", "--preset", "huge", "--out", o], "--preset"),
        (vec!["sweep", "--ranks", "0", "--out", o], "0 ranks"),
        (vec!["sweep", "--sizes", "0", "--out", o], "--sizes"),
        (
            vec!["sweep", "--datasets", "nope", "--out", o],
            "unknown dataset",
        ),
        (
            vec!["sweep", "--filters", "sinc", "--out", o],
            "filter 'sinc'",
        ),
        (vec!["sweep", "--steps", "nan", "--out", o], "step"),
        (
            vec!["model", "--networks", "carrier-pigeon"],
            "network 'carrier-pigeon'",
        ),
        (vec!["model", "--max-ranks", "0"], "between 1 and 2^20"),
        (vec!["report", "--dir", o], "results.csv"),
    ] {
        let r = run(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: '{err}' lacks '{needle}'");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(!d.path().join("x").join("results.csv").exists());
}

#[test]
fn model_has_the_papers_shape() {
    let c = Calibration::default();
    let fe = Network::preset("fast-ethernet").unwrap();
    let ib = Network::preset("infiniband").unwrap();
    for n in [2usize, 8, 64, 1024] {
        let l = n.trailing_zeros();
        let comp: Vec<f64> = (0..=l)
            .map(|i| model::predict(&c, &fe, "skull", [256; 3], 1024, n, i).composite_s)
            .collect();
        // Compositing falls with i and vanishes at i = log2 N (Table 3).
        assert!(comp.windows(2).all(|w| w[1] < w[0]), "N={n}: {comp:?}");
        assert_eq!(comp[l as usize], 0.0);
        let f = model::predict(&c, &fe, "skull", [256; 3], 1024, n, 0).frame_s();
        let g = model::predict(&c, &ib, "skull", [256; 3], 1024, n, 0).frame_s();
        assert!(f > g, "Fast Ethernet must be slower than InfiniBand");
    }
    // Rendering scales with N and shrinks with i (coarser lattices).
    let r = |n, i| model::predict(&c, &ib, "skull", [256; 3], 1024, n, i).render_s;
    assert!(r(8, 0) < r(4, 0) && r(8, 3) < r(8, 0));
    // The bytes the busiest rank sends, by N, wire bytes per pixel and
    // strategy.
    let busiest = |n: usize, bpp: f64, s: Strategy| {
        model::predict_for(&c, &fe, "skull", [256; 3], 1024, n, 0, bpp, s).composite_bytes_per_rank
    };
    // 8-bit partial images move a quarter of the f32 bytes.
    let b = |bpp| busiest(8, bpp, Strategy::default());
    assert!((b(16.0) / b(4.0) - 4.0).abs() < 1e-9);
    // `ivr model` prints one row per (network, dataset, size, N, i).
    let o = run(&[
        "model",
        "--networks",
        "gige,infiniband",
        "--datasets",
        "skull",
        "--sizes",
        "256,1024",
        "--max-ranks",
        "16",
    ]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    // Σ over N = 1..16 of (log2 N + 1) = 1+2+3+4+5 = 15 per size, for
    // each of the three strategies.
    assert_eq!(text.lines().count(), 1 + 2 * 2 * 15 * 3, "{text}");
    assert!(text.starts_with("network,dataset,size,ranks,interleave,"));
    // Throughput with overlap (#10): the slower half sets the pace, so
    // frames/s is 1 / max(render, the rest), never below 1 / frame time.
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (r, fs, fps) = (col("render_s"), col("frame_s"), col("frames_per_s"));
    for l in text.lines().skip(1) {
        let v: Vec<&str> = l.split(',').collect();
        let num = |k: usize| v[k].parse::<f64>().unwrap();
        let rest = num(fs) - num(r);
        let want = 1.0 / num(r).max(rest);
        assert!((num(fps) / want - 1.0).abs() < 2e-3, "{l}");
        assert!(num(fps) * num(fs) >= 0.999, "{l}");
    }
    // Binary swap of G = 16 takes 4 rounds of 2, direct send one of 16:
    // on Fast Ethernet (latency matters little at this size) their bytes
    // per busiest rank are the same dense fraction, (G − 1)/G of the image.
    let (bs, ds) = (
        busiest(16, 16.0, Strategy::BinarySwap),
        busiest(16, 16.0, Strategy::DirectSend),
    );
    assert!((bs / ds - 1.0).abs() < 1e-9);
    // Binary swap of 12 folds: its busiest rank blends a whole image more.
    assert!(busiest(12, 16.0, Strategy::BinarySwap) > busiest(12, 16.0, Strategy::RadixK));
}

#[test]
fn filter_taps_are_normalised_and_symmetric() {
    for f in FILTERS {
        for s in [1i64, 2, 4, 8] {
            let t = f.taps(s);
            let sum: f64 = t.iter().map(|x| x.1).sum();
            assert!((sum - 1.0).abs() < 1e-12, "{f:?} s={s}: sum {sum}");
            for &(o, w) in &t {
                let m = t.iter().find(|x| x.0 == -o).map(|x| x.1);
                assert_eq!(m, Some(w), "{f:?} s={s}: not symmetric at {o}");
            }
            if s == 1 {
                assert_eq!(t, vec![(0, 1.0)], "stride 1 must not filter");
            }
        }
    }
    // Lanczos has negative lobes (it sharpens); the B-spline never does.
    assert!(Filter::Lanczos.taps(4).iter().any(|x| x.1 < 0.0));
    assert!(Filter::BSpline.taps(4).iter().all(|x| x.1 >= 0.0));
    assert_eq!(Filter::parse("gauss").unwrap(), Filter::Gauss);
    assert!(Filter::parse("sinc").is_err());
}

#[test]
fn precision_round_trips_within_half_a_step() {
    // Premultiplied colour up to 1.2 (a specular highlight exceeds α and
    // 1) must travel within the quantized wire's range.
    let px: Vec<kernel::Rgba> = (0..1000)
        .map(|k| {
            let v = k as f32 / 999.0;
            [1.2 * v, 1.0 - v, (v * 7.3).fract(), v * 0.5]
        })
        .collect();
    let range = comm::strategy::WIRE_RANGE;
    for (p, levels) in [
        (Precision::F32, 0.0f32),
        (Precision::U16, 65535.0),
        (Precision::U8, 255.0),
    ] {
        // One 1000×1 tile through the wire format and back: blending a
        // message behind a transparent accumulator gives its pixels.
        let rect = comm::partition::Rect::of_size(1000, 1);
        let tile = comm::sparse::Tile {
            rect,
            px: px.clone(),
        };
        let mut bytes = Vec::new();
        comm::sparse::encode(&tile, rect, p, &mut bytes);
        let runs = 1; // no pixel is transparent
        assert_eq!(
            bytes.len(),
            comm::sparse::HEADER + runs * comm::sparse::RUN + px.len() * p.bytes_per_pixel()
        );
        let mut acc = comm::sparse::Tile::transparent(rect);
        comm::sparse::Message::parse(&bytes, p, rect)
            .unwrap()
            .blend_under(&mut acc)
            .unwrap();
        let back = acc.px;
        for (a, b) in px.iter().zip(&back) {
            for c in 0..4 {
                let step = if levels == 0.0 {
                    0.0
                } else {
                    range[c] / levels
                };
                assert!(
                    (a[c] - b[c]).abs() <= step / 2.0 + 1e-6,
                    "{p:?}: {} -> {}",
                    a[c],
                    b[c]
                );
            }
        }
    }
}

#[test]
fn pareto_front_keeps_only_undominated_points() {
    let pts = [
        (1.0, 30.0),
        (2.0, 29.0),
        (2.0, 35.0),
        (3.0, 34.0),
        (4.0, 40.0),
        (0.5, f64::NAN),
    ];
    assert_eq!(pareto(&pts), vec![(1.0, 30.0), (2.0, 35.0), (4.0, 40.0)]);
    assert!(pareto(&[]).is_empty());
}

/// The cost model, calibrated on part of a fixed sweep (the grid rows of
/// the full preset in docs/study, copied to tests/data/study_grid.csv so
/// the test does not move when the study is re-run) and asked to predict
/// the rest.
#[test]
fn cost_model_predicts_held_out_rows() {
    let rows = driver::study::results::read_csv(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/study_grid.csv"
    )))
    .unwrap();
    for h in [model::Holdout::LargestSize, model::Holdout::EachDataset] {
        let checks = model::validate(&rows, h);
        assert!(!checks.is_empty(), "{h:?}: nothing predicted");
        for (stage, err, low, n) in model::stage_errors(&checks) {
            eprintln!("{h:?} {stage}: median error {err:?}, {low} of {n} too low");
            let err = err.unwrap_or_else(|| panic!("{h:?} {stage}: no measurable row"));
            // Measured on this CSV (LargestSize/EachDataset): frame
            // 0.22/0.20, render 0.24/0.20, the worst stage (convert, a few
            // ms) 0.61/0.42. The bounds
            // leave room for a different but sane calibration and fail
            // if the model regresses to the in-sample fit it replaced
            // (26 % with 25 of 27 predictions too low) or worse.
            let bound = match stage {
                "frame" => MODEL_FRAME_ERROR,
                "render" => MODEL_RENDER_ERROR,
                _ => MODEL_STAGE_ERROR,
            };
            assert!(
                err < bound,
                "{h:?} {stage}: median error {err:.3} ≥ {bound}"
            );
            if stage == "frame" {
                // Not biased to one side: a calibration fitted on the
                // wrong rows predicts nearly every frame too fast.
                assert!(
                    (low as f64) < MODEL_MAX_LOW_SHARE * n as f64,
                    "{h:?}: {low} of {n} frames predicted too fast"
                );
            }
        }
    }
}

/// Out-of-sample median relative error allowed for the whole frame.
const MODEL_FRAME_ERROR: f64 = 0.30;
/// ... for the render stage (the term that dominates the frame).
const MODEL_RENDER_ERROR: f64 = 0.35;
/// ... for the small stages (milliseconds, so noise is a large share).
const MODEL_STAGE_ERROR: f64 = 0.75;
/// Largest share of frames the model may predict too fast.
const MODEL_MAX_LOW_SHARE: f64 = 0.75;

/// Verification by discretization error analysis (Etiene et al. 2014):
/// the observed convergence orders of the reference integrator on the
/// analytic Marschner–Lobb field (driver/src/study/verify.rs says what to
/// expect and why).
#[test]
fn renderer_converges_at_its_order() {
    use driver::study::verify;
    let v = verify::standard(verify::View::default()).unwrap();
    for c in &v {
        eprintln!(
            "{}: h {:?}\n  error {:?}\n  order {:?}",
            c.what, c.h, c.error, c.order
        );
    }
    let (step, f64_grid, u8_grid) = (&v[0], &v[1], &v[2]);
    // Step (measured: orders 1.22 1.39 1.61 1.41 1.37, fit over the
    // finest four levels 1.46): every halving must gain (a wrong opacity
    // correction stalls the error: order 0), and the order lies between
    // the end segment's 1 and the midpoint interior's 2.
    for &p in &step.order {
        assert!(
            p > STEP_ORDER_MIN,
            "step order {p} stalls: {:?}",
            step.order
        );
    }
    let fit = step.fitted_order(4);
    assert!(
        (STEP_FIT.0..STEP_FIT.1).contains(&fit),
        "step order {fit} outside {STEP_FIT:?}: {:?}",
        step.error
    );
    // Grid, f64 nodes (measured: 0.20 0.74 1.47 1.69 1.77): climbing
    // towards trilinear's 2 at the finest grids.
    let p = f64_grid.finest_order();
    assert!(
        (GRID_ORDER.0..GRID_ORDER.1).contains(&p),
        "f64 grid order {p} outside {GRID_ORDER:?}: {:?}",
        f64_grid.order
    );
    // u8 nodes (measured: 0.20 0.75 1.47 1.63 1.45): the quantization
    // floor shows at 513³ as a lower order and a larger error.
    assert!(
        u8_grid.finest_order() < p,
        "no 8-bit plateau: {:?}",
        u8_grid.order
    );
    assert!(u8_grid.error.last() > f64_grid.error.last());
}

/// Smallest order a step halving may show (0 is a stalled error).
const STEP_ORDER_MIN: f64 = 0.5;
/// Fitted step order over the finest levels: above first order, which
/// the end segment guarantees, below the interior's second order.
const STEP_FIT: (f64, f64) = (0.9, 1.8);
/// Finest-pair grid order with exact (f64) nodes: towards 2, not there.
const GRID_ORDER: (f64, f64) = (1.5, 2.3);

/// The model of a frame rendered with the cost split (#14): where the
/// study's balance series measured both splits, ρ is the cost split's
/// own; elsewhere the grid's ρ scaled by the dataset's cost/voxels ratio;
/// the voxel split is the grid's. `ivr model --balance cost` names it in
/// every row and refuses a split it does not know.
#[test]
fn the_model_uses_the_split_the_frames_use() {
    let c = Calibration {
        imbalance: vec![
            ("skull".into(), 8, 0, 0.3),
            ("skull".into(), 16, 0, 0.5),
            ("hipip".into(), 8, 0, 0.2),
        ],
        balance_pairs: vec![
            ("skull".into(), 8, 0, 0.3, 0.1),
            ("skull".into(), 4, 0, 0.2, 0.1),
        ],
        ..Calibration::default()
    };
    let cost = c.with_split(driver::prepare::BalanceMode::Cost);
    assert_eq!(c.with_split(driver::prepare::BalanceMode::Voxels), c);
    let rho = |c: &Calibration, d: &str, n: usize| {
        c.imbalance
            .iter()
            .find(|e| e.0 == d && e.1 == n)
            .map(|e| e.3)
            .unwrap()
    };
    assert!((rho(&cost, "skull", 8) - 0.1).abs() < 1e-12);
    // skull's ratios are 1/3 and 1/2: the median of two is the upper.
    assert!((rho(&cost, "skull", 16) - 0.5 * 0.5).abs() < 1e-12);
    // hipip has no pair: all datasets' median ratio.
    assert!((rho(&cost, "hipip", 8) - 0.2 * 0.5).abs() < 1e-12);
    assert!((rho(&cost, "skull", 4) - 0.1).abs() < 1e-12);
    let net = Network::preset("gige").unwrap();
    let r = |c: &Calibration| model::predict(c, &net, "skull", [256; 3], 1024, 8, 0).render_s;
    // render = mean / (1 − ρ): 0.9/0.7 of the voxel split's.
    assert!((r(&c) / r(&cost) - 0.9 / 0.7).abs() < 1e-9);
    // Without a balance series nothing says what the cost split's
    // imbalance is: refused rather than labelled.
    let o = run(&["model", "--balance", "cost"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no balance series"));
    // With one (the fixed grid plus a skull N = 8 pair measured 30 % and
    // 10 %), every row says cost and the cost split's render is lower.
    let d = tempfile::tempdir().unwrap();
    let mut rows =
        driver::study::results::read_csv(Path::new("tests/data/study_grid.csv")).unwrap();
    let pick = rows
        .iter()
        .find(|r| r.ranks == 8 && r.interleave == 0 && r.dataset == "skull" && r.status == "ok")
        .expect("a skull N=8 i=0 row")
        .clone();
    for (bal, pct) in [("voxels", 30.0), ("cost", 10.0)] {
        let mut r = pick.clone();
        r.series = "balance".into();
        r.balance = bal.into();
        r.load_imbalance_pct = pct;
        rows.push(r);
    }
    let path = d.path().join("results.csv");
    driver::study::results::write_csv(&path, &rows).unwrap();
    let path = path.to_str().unwrap();
    let model = |bal: &str| {
        let o = run(&[
            "model",
            "--results",
            path,
            "--networks",
            "gige",
            "--datasets",
            "skull",
            "--sizes",
            "1024",
            "--max-ranks",
            "8",
            "--balance",
            bal,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let (vox, cost) = (model("voxels"), model("cost"));
    assert!(cost
        .lines()
        .next()
        .unwrap()
        .ends_with(",compositor,balance"));
    assert!(cost.lines().skip(1).all(|l| l.ends_with(",cost")), "{cost}");
    let render = |t: &str| -> f64 {
        let l = t.lines().find(|l| l.contains(",1024,8,0,")).unwrap();
        l.split(',').nth(5).unwrap().parse().unwrap()
    };
    assert!(
        render(&cost) < render(&vox),
        "{} vs {}",
        render(&cost),
        render(&vox)
    );
    let bad = run(&["model", "--balance", "even"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("expected voxels or cost"));
}
