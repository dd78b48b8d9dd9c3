//! The study's charts, always generated from results.csv (never by hand),
//! each as SVG and PNG (plotters; the PNG text uses the DejaVu Sans font
//! shipped in `assets/fonts`, so no system font is needed).
//!
//! 1. `fig4_speedup_<dataset>`: speedup vs i, bars per N (paper Figure 4);
//! 2. `fig5_imbalance`: load imbalance vs i per dataset at N max (Figure 5);
//!    `balance_imbalance` beside it: the imbalance of the ranks' work
//!    (`prepare::balance::kernel_work` as measured), voxel and cost Kd
//!    split, i = 0, per N (#14);
//! 3. `fig7_breakdown`: compositing, conversion, gathering, rearranging vs
//!    i, a stacked bar per N (Figure 7);
//! 4. `table3_composite`: compositing time vs i and N (Table 3);
//! 5. `fig8_images.png`: the reference next to i = 1, 2, 3 with PSNR/SSIM,
//!    and their difference images (Figure 8);
//! 6. `speed_accuracy_<dataset>`: frame time vs PSNR for every run, one
//!    series per method knob, Pareto front marked;
//! 7. `model_frame_time`, `model_validation`: the cost model (model.rs).
use super::results::{read_csv, Row};
use crate::{DriverError, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

fn init_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font compiled into the binary.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

const W: u32 = 900;
const H: u32 = 560;

fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

fn err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> DriverError + '_ {
    move |e| DriverError::Usage(format!("{}: cannot draw: {e:?}", path.display()))
}

/// Something drawable on any plotters backend.
trait Chart {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// Draws a chart to `stem.svg` and `stem.png`.
fn save<C: Chart>(c: &C, stem: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    init_font();
    let svg = stem.with_extension("svg");
    {
        let root = SVGBackend::new(&svg, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(err(&svg))?;
        c.draw(&root)?;
        root.present().map_err(err(&svg))?;
    }
    let png = stem.with_extension("png");
    {
        let root = BitMapBackend::new(&png, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(err(&png))?;
        c.draw(&root)?;
        root.present().map_err(err(&png))?;
    }
    out.push(svg);
    out.push(png);
    Ok(())
}

/// (x min, x max, y min, y max) of points; infinite when there are none.
fn extent(p: &[(f64, f64)]) -> (f64, f64, f64, f64) {
    p.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |a, p| (a.0.min(p.0), a.1.max(p.0), a.2.min(p.1), a.3.max(p.1)),
    )
}

/// A drawing error as a driver error.
fn chart_err<DB: DrawingBackend>(x: DrawingAreaErrorKind<DB::ErrorType>) -> DriverError {
    DriverError::Usage(format!("chart: {x:?}"))
}

/// The legend box every chart draws.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    ch: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
    size: u32,
) -> Result<()> {
    ch.configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", size))
        .draw()
        .map_err(|x| DriverError::Usage(format!("chart legend: {x:?}")))
}

/// Grouped (and optionally stacked) bars: values[group][bar][segment].
struct Bars {
    title: String,
    x_desc: String,
    y_desc: String,
    groups: Vec<String>,
    bars: Vec<String>,
    segments: Vec<String>,
    values: Vec<Vec<Vec<f64>>>,
}

impl Chart for Bars {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let e = chart_err::<DB>;
        let ymax = self
            .values
            .iter()
            .flatten()
            .map(|s| s.iter().filter(|v| v.is_finite()).sum::<f64>())
            .fold(0.0, f64::max)
            .max(1e-9)
            * 1.15;
        let ng = self.groups.len().max(1) as f64;
        let mut ch = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..ng, 0.0..ymax)
            .map_err(e)?;
        let groups = self.groups.clone();
        ch.configure_mesh()
            .disable_x_mesh()
            .x_desc(&self.x_desc)
            .y_desc(&self.y_desc)
            .x_labels(groups.len() * 2 + 1)
            .x_label_formatter(&|x| {
                let g = x.floor() as usize;
                if (x - g as f64 - 0.5).abs() < 0.01 && g < groups.len() {
                    groups[g].clone()
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(e)?;
        let nb = self.bars.len().max(1) as f64;
        let width = 0.8 / nb;
        let stacked = self.segments.len() > 1;
        for (b, bar) in self.bars.iter().enumerate() {
            for (s, seg) in self.segments.iter().enumerate() {
                let c = colour(if stacked { s } else { b });
                let mut rects = Vec::new();
                for (g, gv) in self.values.iter().enumerate() {
                    let v = &gv[b];
                    if !v[s].is_finite() {
                        continue;
                    }
                    let y0: f64 = v[..s].iter().filter(|x| x.is_finite()).sum();
                    let x0 = g as f64 + 0.1 + b as f64 * width;
                    rects.push(Rectangle::new(
                        [(x0, y0), (x0 + width * 0.92, y0 + v[s])],
                        c.filled(),
                    ));
                }
                let label = if stacked { seg.clone() } else { bar.clone() };
                let first_bar = b == 0;
                let ann = ch.draw_series(rects).map_err(e)?;
                if !stacked || first_bar {
                    ann.label(label).legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled())
                    });
                }
            }
            // Name each bar under a stack (the legend names the segments).
            if stacked {
                let labels: Vec<_> = (0..self.values.len())
                    .filter(|&g| self.values[g][b].iter().any(|v| v.is_finite()))
                    .map(|g| {
                        let x0 = g as f64 + 0.1 + b as f64 * width;
                        let top: f64 = self.values[g][b].iter().filter(|v| v.is_finite()).sum();
                        Text::new(bar.clone(), (x0, top + ymax * 0.01), ("sans-serif", 12))
                    })
                    .collect();
                ch.draw_series(labels).map_err(e)?;
            }
        }
        legend(&mut ch, SeriesLabelPosition::UpperRight, 14)?;
        Ok(())
    }
}

/// Scatter series with an optional front line, linear axes.
struct Scatter {
    title: String,
    x_desc: String,
    y_desc: String,
    series: Vec<(String, Vec<(f64, f64)>)>,
    front: Vec<(f64, f64)>,
    diagonal: bool,
}

impl Chart for Scatter {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let e = chart_err::<DB>;
        let pts: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| s.1.iter().copied())
            .collect();
        let (mut x0, mut x1, mut y0, mut y1) = extent(&pts);
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if self.diagonal {
            x0 = x0.min(y0);
            y0 = x0;
            x1 = x1.max(y1);
            y1 = x1;
        }
        let (dx, dy) = ((x1 - x0).max(1e-9) * 0.08, (y1 - y0).max(1e-9) * 0.08);
        let mut ch = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((x0 - dx).max(0.0)..x1 + dx, (y0 - dy)..y1 + dy)
            .map_err(e)?;
        ch.configure_mesh()
            .x_desc(&self.x_desc)
            .y_desc(&self.y_desc)
            .draw()
            .map_err(e)?;
        if self.diagonal {
            ch.draw_series(LineSeries::new([(x0, x0), (x1, x1)], BLACK.mix(0.5)))
                .map_err(e)?
                .label("predicted = measured")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], BLACK.mix(0.5)));
        }
        for (i, (name, p)) in self.series.iter().enumerate() {
            let c = colour(i);
            ch.draw_series(p.iter().map(|&q| Circle::new(q, 4, c.filled())))
                .map_err(e)?
                .label(name.clone())
                .legend(move |(x, y)| Circle::new((x + 6, y), 4, c.filled()));
        }
        if !self.front.is_empty() {
            ch.draw_series(LineSeries::new(self.front.clone(), BLACK.stroke_width(2)))
                .map_err(e)?
                .label("Pareto front")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], BLACK.stroke_width(2)));
        }
        legend(&mut ch, SeriesLabelPosition::LowerRight, 14)?;
        Ok(())
    }
}

/// Lines on log–log axes, with optional measured markers.
struct LogLines {
    title: String,
    x_desc: String,
    y_desc: String,
    series: Vec<(String, Vec<(f64, f64)>)>,
    markers: Vec<(String, Vec<(f64, f64)>)>,
}

impl Chart for LogLines {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let e = chart_err::<DB>;
        let all: Vec<(f64, f64)> = self
            .series
            .iter()
            .chain(&self.markers)
            .flat_map(|s| s.1.iter().copied())
            .filter(|p| p.0 > 0.0 && p.1 > 0.0)
            .collect();
        let (x0, x1, y0, y1) = extent(&all);
        let (x0, x1, y0, y1) = if x0.is_finite() {
            (x0, x1 * 1.2, y0 / 1.5, y1 * 1.5)
        } else {
            (1.0, 10.0, 1e-3, 1.0)
        };
        let mut ch = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
            .map_err(e)?;
        ch.configure_mesh()
            .x_desc(&self.x_desc)
            .y_desc(&self.y_desc)
            .draw()
            .map_err(e)?;
        for (i, (name, p)) in self.series.iter().enumerate() {
            let c = colour(i);
            ch.draw_series(LineSeries::new(p.clone(), c.stroke_width(2)))
                .map_err(e)?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 14, y)], c.stroke_width(2)));
        }
        for (i, (name, p)) in self.markers.iter().enumerate() {
            let c = colour(i);
            ch.draw_series(p.iter().map(|&q| Cross::new(q, 6, c.stroke_width(2))))
                .map_err(e)?
                .label(name.clone())
                .legend(move |(x, y)| Cross::new((x + 6, y), 5, c.stroke_width(2)));
        }
        legend(&mut ch, SeriesLabelPosition::UpperLeft, 13)?;
        Ok(())
    }
}

/// Bars grouped by interleaving factor 0..=imax, one bar per key, each
/// bar the segments `value(i, key)` (NaN where there is no run).
fn by_i<K>(
    title: String,
    y_desc: &str,
    imax: u32,
    keys: &[K],
    label: impl Fn(&K) -> String,
    segments: &[&str],
    value: impl Fn(u32, &K) -> Vec<f64>,
) -> Bars {
    Bars {
        title,
        x_desc: "interleaving factor i".into(),
        y_desc: y_desc.into(),
        groups: (0..=imax).map(|i| format!("i = {i}")).collect(),
        bars: keys.iter().map(label).collect(),
        segments: segments.iter().map(|s| s.to_string()).collect(),
        values: (0..=imax)
            .map(|i| keys.iter().map(|k| value(i, k)).collect())
            .collect(),
    }
}

/// Successful rows of the N × i grid.
pub fn grid(rows: &[Row]) -> Vec<&Row> {
    rows.iter()
        .filter(|r| r.status == "ok" && r.series == "grid")
        .collect()
}

/// The largest image size a dataset's grid rows have.
pub fn largest_size(rows: &[&Row], dataset: &str) -> Option<u32> {
    rows.iter()
        .filter(|r| r.dataset == dataset)
        .map(|r| r.width)
        .max()
}

/// Datasets in the grid, in first-seen order.
pub fn datasets(rows: &[&Row]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for r in rows {
        if !v.contains(&r.dataset) {
            v.push(r.dataset.clone());
        }
    }
    v
}

/// The grid row for (dataset, size, N, i).
pub fn find<'a>(rows: &[&'a Row], d: &str, size: u32, n: usize, i: u32) -> Option<&'a Row> {
    rows.iter()
        .copied()
        .find(|r| r.dataset == d && r.width == size && r.ranks == n && r.interleave == i)
}

/// Ranks > 1 in the grid, ascending.
pub fn rank_counts(rows: &[&Row]) -> Vec<usize> {
    let mut v: Vec<usize> = rows.iter().map(|r| r.ranks).collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// The speed-vs-accuracy series of a dataset: every knob's rows, plus the
/// grid's interleaving factors at the knob size and the largest N.
pub fn knob_points(rows: &[Row], d: &str) -> Vec<(String, Vec<(f64, f64)>)> {
    let ok: Vec<&Row> = rows
        .iter()
        .filter(|r| r.status == "ok" && r.dataset == d && r.psnr_db.is_some())
        .collect();
    let knob_size = ok
        .iter()
        .filter(|r| r.series != "grid" && r.series != "break")
        .map(|r| r.width)
        .next();
    let nmax = ok.iter().map(|r| r.ranks).max().unwrap_or(1);
    let mut out: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for (series, name) in [
        ("grid", "interleaving factor"),
        ("filter", "interleaving filter"),
        ("step", "step size"),
        ("ert", "early termination"),
        ("precision", "compositing precision"),
        ("opacity", "opacity correction"),
    ] {
        let p: Vec<(f64, f64)> = ok
            .iter()
            .filter(|r| r.series == series && Some(r.width) == knob_size)
            .filter(|r| series != "grid" || r.ranks == nmax)
            .map(|r| (r.frame_s_emulated, r.psnr_db.unwrap_or(f64::NAN)))
            .collect();
        if !p.is_empty() {
            out.push((name.into(), p));
        }
    }
    out
}

/// Points no other point beats in both time (lower) and PSNR (higher).
pub fn pareto(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points.iter().copied().filter(|q| q.1.is_finite()).collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for q in p {
        if front.last().is_none_or(|l| q.1 > l.1) {
            front.push(q);
        }
    }
    front
}

/// Regenerates every chart from a results.csv into `out`.
pub fn all(csv: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let rows = read_csv(csv)?;
    let mut made = Vec::new();
    let g = grid(&rows);
    let ds = datasets(&g);
    let ns = rank_counts(&g);
    let nmax = *ns.last().unwrap_or(&1);
    let imax = nmax.trailing_zeros();
    let seg = |r: Option<&Row>, f: fn(&Row) -> f64| vec![r.map(f).unwrap_or(f64::NAN)];
    // 1. speedup per dataset
    for d in &ds {
        let Some(size) = largest_size(&g, d) else {
            continue;
        };
        let Some(t1) = find(&g, d, size, 1, 0).map(|r| r.frame_s_emulated) else {
            continue;
        };
        let bars: Vec<usize> = ns.iter().copied().filter(|&n| n > 1).collect();
        let c = by_i(
            format!("Speedup vs interleaving factor: {d} at {size}²"),
            "speedup (T1 / emulated frame time)",
            imax,
            &bars,
            |n| format!("N = {n}"),
            &["speedup"],
            |i, &n| {
                vec![find(&g, d, size, n, i)
                    .map(|r| t1 / r.frame_s_emulated)
                    .unwrap_or(f64::NAN)]
            },
        );
        save(&c, &out.join(format!("fig4_speedup_{d}")), &mut made)?;
    }
    // 2. load imbalance at N max
    if nmax > 1 {
        let c = by_i(
            format!("Load imbalance at N = {nmax} (largest size per dataset)"),
            "load imbalance % (max − mean)/max",
            imax,
            &ds,
            |d| d.clone(),
            &["imbalance"],
            |i, d| {
                seg(
                    find(&g, d, largest_size(&g, d).unwrap_or(0), nmax, i),
                    |r| r.load_imbalance_pct,
                )
            },
        );
        save(&c, &out.join("fig5_imbalance"), &mut made)?;
    }
    // 2b. beside it: the imbalance of the voxel and the cost split at
    //     i = 0 for every N of the balance series (#14).
    let bal: Vec<&Row> = rows
        .iter()
        .filter(|r| r.status == "ok" && r.series == "balance" && r.interleave == 0)
        .collect();
    if !bal.is_empty() {
        let mut bn: Vec<usize> = bal.iter().map(|r| r.ranks).collect();
        bn.sort();
        bn.dedup();
        let keys: Vec<(String, &str)> = datasets(&bal)
            .into_iter()
            .flat_map(|d| [(d.clone(), "voxels"), (d, "cost")])
            .collect();
        let c = Bars {
            title: "Work imbalance by Kd split, i = 0 (beside Figure 5)".into(),
            x_desc: "ranks N".into(),
            y_desc: "work imbalance % (max − mean)/max".into(),
            groups: bn.iter().map(|n| format!("N = {n}")).collect(),
            bars: keys.iter().map(|(d, b)| format!("{d} {b}")).collect(),
            segments: vec!["imbalance".into()],
            values: bn
                .iter()
                .map(|&n| {
                    keys.iter()
                        .map(|(d, b)| {
                            vec![bal
                                .iter()
                                .find(|r| r.dataset == *d && r.ranks == n && r.balance == *b)
                                .map(|r| r.work_imbalance_pct)
                                .unwrap_or(f64::NAN)]
                        })
                        .collect()
                })
                .collect(),
        };
        save(&c, &out.join("balance_imbalance"), &mut made)?;
    }
    // 3. and 4. compositing-stage breakdown and Table 3, for hipip (the
    //    paper's Figure 7 dataset) or the first dataset.
    let d7 = if ds.iter().any(|d| d == "hipip") {
        "hipip".to_string()
    } else {
        ds.first().cloned().unwrap_or_default()
    };
    if let Some(size) = largest_size(&g, &d7) {
        let c = by_i(
            format!("Time breakdown after rendering, one stack per N: {d7} at {size}²"),
            "seconds (slowest rank)",
            imax,
            &ns,
            |n| format!("N={n}"),
            &["compositing", "conversion", "gathering", "rearranging"],
            |i, &n| match find(&g, &d7, size, n, i) {
                Some(r) => vec![r.composite_s, r.convert_s, r.gather_s, r.rearrange_s],
                None => vec![f64::NAN; 4],
            },
        );
        save(&c, &out.join("fig7_breakdown"), &mut made)?;
        let c = by_i(
            format!("Compositing time (Table 3): {d7} at {size}²"),
            "compositing seconds (slowest rank)",
            imax,
            &ns,
            |n| format!("N = {n}"),
            &["compositing"],
            |i, &n| seg(find(&g, &d7, size, n, i), |r| r.composite_s),
        );
        save(&c, &out.join("table3_composite"), &mut made)?;
    }
    // 5. image grid
    if let Some(p) = image_grid(&g, &ds, nmax, out)? {
        made.push(p);
    }
    // 6. speed vs accuracy per dataset
    for d in &ds {
        let series = knob_points(&rows, d);
        if series.is_empty() {
            continue;
        }
        let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.1.iter().copied()).collect();
        save(
            &Scatter {
                title: format!("Speed against accuracy: {d}"),
                x_desc: "emulated frame time (s)".into(),
                y_desc: "PSNR vs reference (dB)".into(),
                front: pareto(&all),
                series,
                diagonal: false,
            },
            &out.join(format!("speed_accuracy_{d}")),
            &mut made,
        )?;
    }
    // 7. the cost model
    let cal = super::model::Calibration::from_rows(&rows);
    let net = super::model::Network::preset("gige").expect("preset exists");
    let mut series = Vec::new();
    for i in [0u32, 2, 4, 6] {
        let pts: Vec<(f64, f64)> = (0..=12)
            .map(|k| 1usize << k)
            .filter(|&n| n.trailing_zeros() >= i)
            .map(|n| {
                let p = super::model::predict(&cal, &net, "skull", [256; 3], 4096, n, i);
                (n as f64, p.frame_s())
            })
            .collect();
        series.push((format!("i = {i} (skull, 4096², GigE)"), pts));
    }
    save(
        &LogLines {
            title: "Cost model: predicted frame time vs N".into(),
            x_desc: "ranks N".into(),
            y_desc: "predicted frame time (s)".into(),
            series,
            markers: Vec::new(),
        },
        &out.join("model_frame_time"),
        &mut made,
    )?;
    // Out of sample: each dataset predicted from a calibration on the
    // others (the reading of report section 9).
    let checks = super::model::validate(&rows, super::model::Holdout::EachDataset);
    let frame = super::model::STAGES.len() - 1;
    let pts: Vec<(String, Vec<(f64, f64)>)> = ds
        .iter()
        .map(|d| {
            let p = checks
                .iter()
                .filter(|c| &c.dataset == d)
                .map(|c| (c.measured[frame], c.predicted[frame]))
                .collect();
            (d.clone(), p)
        })
        .collect();
    save(
        &Scatter {
            title: "Cost model, out of sample: each dataset from the others, N ≥ 2".into(),
            x_desc: "measured emulated frame time (s)".into(),
            y_desc: "predicted (s)".into(),
            series: pts,
            front: Vec::new(),
            diagonal: true,
        },
        &out.join("model_validation"),
        &mut made,
    )?;
    Ok(made)
}

/// Figure 8: per dataset, the reference and i = 1, 2, 3 at N max, with
/// PSNR/SSIM, then the difference images (×4).
fn image_grid(g: &[&Row], ds: &[String], nmax: usize, out: &Path) -> Result<Option<PathBuf>> {
    init_font();
    const CELL: u32 = 220;
    const TEXT: u32 = 34;
    let imax = nmax.trailing_zeros().min(3);
    if imax == 0 || ds.is_empty() {
        return Ok(None);
    }
    let cols = 1 + 2 * imax;
    let (w, h) = (cols * CELL, ds.len() as u32 * (CELL + TEXT));
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let mut labels: Vec<(u32, u32, String)> = Vec::new();
    let base = out.to_path_buf();
    for (row, d) in ds.iter().enumerate() {
        let Some(size) = largest_size(g, d) else {
            continue;
        };
        let Some(r0) = find(g, d, size, nmax, 0) else {
            continue;
        };
        // The reference image sits next to the runs (sweep.rs names it).
        let ref_img = kernel::image::read_png(&base.join(&r0.reference)).ok();
        let Some((rw, rh, rpx)) = ref_img else {
            continue;
        };
        let y0 = row as u32 * (CELL + TEXT);
        blit(&mut buf, w, 0, y0, CELL, &rpx, rw, rh);
        labels.push((4, y0 + CELL + 4, format!("{d}: reference")));
        for i in 1..=imax {
            let Some(r) = find(g, d, size, nmax, i) else {
                continue;
            };
            let Ok((iw, ih, px)) = kernel::image::read_png(&base.join(&r.image)) else {
                continue;
            };
            if (iw, ih) != (rw, rh) {
                continue;
            }
            let x = i * CELL;
            blit(&mut buf, w, x, y0, CELL, &px, iw, ih);
            labels.push((
                x + 4,
                y0 + CELL + 4,
                format!(
                    "i={i} {:.1} dB SSIM {:.3}",
                    r.psnr_db.unwrap_or(f64::INFINITY),
                    r.ssim.unwrap_or(1.0)
                ),
            ));
            let diff: Vec<u8> = px
                .iter()
                .zip(&rpx)
                .map(|(&a, &b)| ((a as i32 - b as i32).unsigned_abs() * 4).min(255) as u8)
                .collect();
            let xd = (imax + i) * CELL;
            blit(&mut buf, w, xd, y0, CELL, &diff, iw, ih);
            labels.push((xd + 4, y0 + CELL + 4, format!("|i={i} − ref| × 4")));
        }
    }
    let path = out.join("fig8_images.png");
    if labels.is_empty() {
        // The run images are not there (a results.csv copied without
        // them): keep whatever figure exists rather than draw a blank one.
        return Ok(path.exists().then_some(path));
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        for (x, y, t) in &labels {
            root.draw(&Text::new(
                t.clone(),
                (*x as i32, *y as i32),
                ("sans-serif", 14),
            ))
            .map_err(err(&path))?;
        }
        root.present().map_err(err(&path))?;
    }
    kernel::image::write_png(&path, w, h, &buf)?;
    Ok(Some(path))
}

/// Box-downsamples an RGB image into a CELL×CELL square of `dst`.
#[allow(clippy::too_many_arguments)] // destination and source geometry
fn blit(dst: &mut [u8], dw: u32, x0: u32, y0: u32, cell: u32, src: &[u8], sw: u32, sh: u32) {
    for y in 0..cell {
        for x in 0..cell {
            let (sx, sy) = ((x * sw / cell) as usize, (y * sh / cell) as usize);
            let s = (sy * sw as usize + sx) * 3;
            let d = (((y0 + y) * dw + x0 + x) * 3) as usize;
            dst[d..d + 3].copy_from_slice(&src[s..s + 3]);
        }
    }
}
