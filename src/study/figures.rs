//! The report's SVG figures, drawn with plotters: training curves (the paper's Figure 3),
//! evaluation rewards (Figure 4), CCA heat maps (Table 1), novelty accuracy with and
//! without the VoxML features (Figure 6), dev-test confusion matrices (Figure 7), the
//! embedding scatter and accuracy against the threshold.

use std::path::Path;

use plotters::prelude::*;

use super::StudyError;
use super::outputs::Outputs;
use super::plan::PairTable;
pub use super::svg::Figure;
use super::svg::{Area, Drawn, colour, legend, render_svg};
use crate::analysis::stats::{RUNNING_MEAN, running_mean};
use crate::dataset::Dataset;
use crate::dataset::encode::FeatureSet;
use crate::novelty::experiment::ExperimentResult;
use crate::sim::behaviour::episode_rewards;

/// The figures drawn so far, and the folder they go to.
struct Sheet<'a> {
    dir: &'a Path,
    figs: Vec<Figure>,
}

impl Sheet<'_> {
    /// Draws one figure of `size` into `name` (an SVG written whole) and lists it.
    fn put(
        &mut self,
        name: &str,
        caption: String,
        size: (u32, u32),
        draw: &dyn Fn(&Area) -> Drawn,
    ) -> Result<(), StudyError> {
        let svg = render_svg(size, draw).map_err(|msg| StudyError::Figure {
            name: name.to_owned(),
            msg,
        })?;
        let path = self.dir.join(name);
        crate::fsutil::write_file_atomic(&path, svg.as_bytes())
            .map_err(|e| StudyError::io(&path, e))?;
        self.figs.push(Figure {
            file: format!("figures/{name}"),
            caption,
        });
        Ok(())
    }
}

/// Draws every figure into `dir` and returns them in report order.
pub fn draw_all(o: &Outputs, dir: &Path) -> Result<Vec<Figure>, StudyError> {
    std::fs::create_dir_all(dir).map_err(|e| StudyError::io(dir, e))?;
    let mut sheet = Sheet {
        dir,
        figs: Vec::new(),
    };
    sheet.put(
        "training.svg",
        "Training: reward of each episode and its running mean, per policy (the paper's Figure 3)"
            .into(),
        (900, 500),
        &|a| training(a, &o.training),
    )?;
    for (name, ds) in &o.datasets {
        sheet.put(
            &format!("evaluation-{name}.svg"),
            format!(
                "Evaluation of `{name}`: reward of each episode and its running mean, per object (Figure 4)"
            ),
            (1200, 700),
            &|a| evaluation(a, ds),
        )?;
    }
    cca_figures(&mut sheet, o)?;
    for (name, rs) in &o.results {
        novelty_figures(&mut sheet, o, name, rs)?;
    }
    for name in o.summary.beyond.keys() {
        sheet.put(
            &format!("beyond-{name}.svg"),
            format!(
                "Share of repetitions judged novel per object with 95% intervals: the paper's experiment beside the experiments beyond it, `{name}`"
            ),
            (1000, 500),
            &|a| super::beyond_suite::bars(a, o, name),
        )?;
    }
    for name in super::beyond_encoders::datasets(o) {
        sheet.put(
            &format!("encoders-{name}.svg"),
            format!(
                "Mean accuracy per experiment with 95% intervals, the paper's CNN beside the recurrent encoder, `{name}`"
            ),
            (900, 500),
            &|a| super::beyond_encoders::bars(a, o, name),
        )?;
    }
    Ok(sheet.figs)
}

/// Each dataset's CCA table, their average, and the paper's Table 1, as heat maps.
fn cca_figures(sheet: &mut Sheet, o: &Outputs) -> Result<(), StudyError> {
    for (name, s) in &o.summary.datasets {
        sheet.put(
            &format!("cca-{name}.svg"),
            format!("First canonical correlation between objects, `{name}`"),
            (640, 560),
            &|a| heat_map(a, &s.cca, &format!("CCA, {name}"), ("object", "object")),
        )?;
    }
    sheet.put(
        "cca-average.svg",
        "First canonical correlation averaged over our datasets (Table 1)".into(),
        (640, 560),
        &|a| {
            heat_map(
                a,
                &o.summary.cca_average,
                "CCA, our average",
                ("object", "object"),
            )
        },
    )?;
    sheet.put(
        "cca-paper.svg",
        "The paper's Table 1 (average of two VoxSim datasets)".into(),
        (640, 560),
        &|a| {
            heat_map(
                a,
                &o.summary.cca_paper,
                "CCA, the paper's Table 1",
                ("object", "object"),
            )
        },
    )
}

/// One dataset's novelty figures: accuracy bars, confusions, embeddings, threshold sweep.
fn novelty_figures(
    sheet: &mut Sheet,
    o: &Outputs,
    name: &str,
    rs: &[ExperimentResult],
) -> Result<(), StudyError> {
    sheet.put(
        &format!("novelty-{name}.svg"),
        format!(
            "Novelty accuracy per experiment with 95% intervals, with and without the VoxML features, `{name}` (Figure 6)"
        ),
        (900, 500),
        &|a| accuracy_bars(a, rs, &o.summary.datasets[name].experiments, name),
    )?;
    sheet.put(
        &format!("confusion-{name}.svg"),
        format!("Dev-test confusion matrices summed over repetitions, `{name}` (Figure 7)"),
        (1400, 720),
        &|a| confusions(a, rs),
    )?;
    if let Some(first) = rs.first() {
        sheet.put(
            &format!("embeddings-{name}.svg"),
            format!(
                "Embeddings of experiment {} (first repetition), first two principal components, `{name}`: known classes filled, candidates hollow",
                first.name
            ),
            (800, 600),
            &|a| embeddings(a, first),
        )?;
    }
    sheet.put(
        &format!("rules-{name}.svg"),
        format!(
            "Mean accuracy per experiment with 95% intervals: D at T = {}, and each decision rule at its threshold calibrated on the known classes, `{name}`",
            o.summary.threshold
        ),
        (1100, 500),
        &|a| super::beyond::rule_bars(a, &o.summary.datasets[name], o.summary.threshold, name),
    )?;
    sheet.put(
        &format!("threshold-{name}.svg"),
        format!(
            "Mean accuracy against the threshold T per experiment, `{name}` (the paper's T = {} marked)",
            o.summary.threshold
        ),
        (900, 500),
        &|a| {
            threshold(
                a,
                &o.summary.threshold_sweep[name],
                o.summary.threshold,
                name,
            )
        },
    )
}

fn bounds(series: &[&[f64]]) -> (f64, f64) {
    let lo = series
        .iter()
        .flat_map(|s| s.iter())
        .copied()
        .fold(f64::INFINITY, f64::min);
    let hi = series
        .iter()
        .flat_map(|s| s.iter())
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (lo.min(0.0), lo.max(0.0) + 1.0)
    }
}

fn curves(a: &Area, title: &str, named: &[(String, Vec<f64>)], xdesc: &str) -> Drawn {
    let all: Vec<&[f64]> = named.iter().map(|(_, v)| v.as_slice()).collect();
    let (lo, hi) = bounds(&all);
    let n = named.iter().map(|(_, v)| v.len()).max().unwrap_or(1).max(2);
    let pad = 0.05 * (hi - lo);
    let mut chart = ChartBuilder::on(a)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..n as f64, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| format!("{v:.0}"))
        .x_desc(xdesc)
        .y_desc("episode reward")
        .draw()?;
    for (i, (name, v)) in named.iter().enumerate() {
        let c = colour(i);
        let raw = v.iter().enumerate().map(|(k, y)| (k as f64, *y));
        chart.draw_series(LineSeries::new(raw, c.mix(0.25).stroke_width(1)))?;
        let mean = running_mean(v)
            .into_iter()
            .enumerate()
            .map(|(k, y)| (k as f64, y));
        chart
            .draw_series(LineSeries::new(mean, c.stroke_width(2)))?
            .label(format!("{name} (running mean of {RUNNING_MEAN})"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)
}

fn training(a: &Area, t: &[(String, Vec<f64>)]) -> Drawn {
    curves(a, "training reward per episode", t, "training episode")
}

fn evaluation(a: &Area, ds: &Dataset) -> Drawn {
    let n = ds.objects.len().max(1);
    let cols = n.min(3);
    let rows = n.div_ceil(cols);
    let panels = a.split_evenly((rows, cols));
    for (i, (o, p)) in ds.objects.iter().zip(panels.iter()).enumerate() {
        let r = episode_rewards(&o.records);
        let c = colour(i);
        let (lo, hi) = bounds(&[&r]);
        let mut chart = ChartBuilder::on(p)
            .caption(&o.name, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(52)
            .build_cartesian_2d(0f64..r.len().max(2) as f64, (lo - 20.0)..(hi + 20.0))?;
        chart
            .configure_mesh()
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .x_desc("episode")
            .y_desc("episode reward")
            .draw()?;
        let raw = r.iter().enumerate().map(|(k, y)| (k as f64, *y));
        chart.draw_series(raw.map(|p| Circle::new(p, 2, c.mix(0.35).filled())))?;
        let mean = running_mean(&r)
            .into_iter()
            .enumerate()
            .map(|(k, y)| (k as f64, y));
        chart.draw_series(LineSeries::new(mean, BLACK.stroke_width(2)))?;
    }
    Ok(())
}

/// White to blue by value in [0, 1].
fn shade(v: f64) -> RGBColor {
    let t = v.clamp(0.0, 1.0);
    let mix = |w: f64, b: f64| (w + (b - w) * t).round() as u8;
    RGBColor(mix(255.0, 33.0), mix(255.0, 102.0), mix(255.0, 172.0))
}

fn cells(
    a: &Area,
    title: &str,
    (cols, rows): (&[String], &[String]),
    value: &dyn Fn(usize, usize) -> (f64, String),
    (xdesc, ydesc): (&str, &str),
) -> Drawn {
    let (nx, ny) = (cols.len().max(1), rows.len().max(1));
    let mut chart = ChartBuilder::on(a)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d(0f64..nx as f64, 0f64..ny as f64)?;
    let col_names = cols.to_vec();
    let row_names = rows.to_vec();
    let label = |names: &[String], v: f64, flip: bool| -> String {
        let k = names.len();
        let i = v.floor() as usize;
        if (v - v.floor() - 0.5).abs() > 1e-6 || i >= k {
            return String::new();
        }
        names[if flip { k - 1 - i } else { i }].clone()
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(2 * nx + 1)
        .y_labels(2 * ny + 1)
        .x_label_formatter(&|v| label(&col_names, *v, false))
        .y_label_formatter(&|v| label(&row_names, *v, true))
        .x_desc(xdesc)
        .y_desc(ydesc)
        .draw()?;
    for i in 0..rows.len() {
        for j in 0..cols.len() {
            let (v, text) = value(i, j);
            let y = (rows.len() - 1 - i) as f64;
            let x = j as f64;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x, y), (x + 1.0, y + 1.0)],
                shade(v).filled(),
            )))?;
            let ink = if v > 0.6 { WHITE } else { BLACK };
            chart.draw_series(std::iter::once(Text::new(
                text,
                (x + 0.3, y + 0.55),
                ("sans-serif", 13).into_font().color(&ink),
            )))?;
        }
    }
    Ok(())
}

fn heat_map(a: &Area, t: &PairTable, title: &str, axes: (&str, &str)) -> Drawn {
    let v = |i: usize, j: usize| {
        let x = t.first[i][j];
        (x, format!("{x:.2}"))
    };
    cells(a, title, (&t.objects, &t.objects), &v, axes)
}

/// Results grouped by known classes, the one with all features first in each group: the
/// pairs with and without the VoxML features (experiments with size features are left
/// out of the pairs; their tables show them).
pub(crate) fn pairs(rs: &[ExperimentResult]) -> Vec<Vec<&ExperimentResult>> {
    let mut groups: Vec<Vec<&ExperimentResult>> = Vec::new();
    for r in rs.iter().filter(|r| r.features != FeatureSet::AllSize) {
        match groups.iter_mut().find(|g| g[0].known == r.known) {
            Some(g) => g.push(r),
            None => groups.push(vec![r]),
        }
    }
    for g in &mut groups {
        g.sort_by_key(|r| r.features != FeatureSet::All);
    }
    groups
}

/// Each group's experiment names, `A | E`.
pub(crate) fn pair_labels(groups: &[Vec<&ExperimentResult>]) -> Vec<String> {
    groups
        .iter()
        .map(|g| {
            g.iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(" | ")
        })
        .collect()
}

fn accuracy_bars(
    a: &Area,
    rs: &[ExperimentResult],
    summaries: &std::collections::BTreeMap<String, super::summary::ExperimentSummary>,
    name: &str,
) -> Drawn {
    let groups = pairs(rs);
    let labels = pair_labels(&groups);
    let mut chart = ChartBuilder::on(a)
        .caption(format!("novelty accuracy, {name}"), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..groups.len().max(1) as f64, 0f64..1.1f64)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(2 * groups.len() + 1)
        .x_label_formatter(&|v| {
            let i = v.floor() as usize;
            if (v - v.floor() - 0.5).abs() < 1e-6 && i < labels.len() {
                labels[i].clone()
            } else {
                String::new()
            }
        })
        .x_desc("experiment (with VoxML features | without)")
        .y_desc("mean accuracy")
        .draw()?;
    for (f, features) in [FeatureSet::All, FeatureSet::NoVoxml].iter().enumerate() {
        let c = colour(f);
        let mut bars = Vec::new();
        let mut errs = Vec::new();
        for (g, group) in groups.iter().enumerate() {
            let Some(r) = group.iter().find(|r| r.features == *features) else {
                continue;
            };
            let Some(s) = summaries.get(&r.name) else {
                continue;
            };
            let x0 = g as f64 + 0.1 + 0.4 * f as f64;
            bars.push(Rectangle::new(
                [(x0, 0.0), (x0 + 0.38, s.mean_accuracy)],
                c.filled(),
            ));
            let xm = x0 + 0.19;
            errs.push(ErrorBar::new_vertical(
                xm,
                s.ci95[0],
                s.mean_accuracy,
                s.ci95[1],
                BLACK.stroke_width(1),
                8,
            ));
        }
        chart
            .draw_series(bars)?
            .label(format!("features: {}", features.name()))
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled()));
        chart.draw_series(errs)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

fn confusions(a: &Area, rs: &[ExperimentResult]) -> Drawn {
    let n = rs.len().max(1);
    let cols = n.min(4);
    let panels = a.split_evenly((n.div_ceil(cols), cols));
    for (r, p) in rs.iter().zip(panels.iter()) {
        let c = &r.confusion;
        let v = |i: usize, j: usize| {
            let row: usize = c.counts[i].iter().sum();
            let x = c.counts[i][j] as f64 / row.max(1) as f64;
            (x, c.counts[i][j].to_string())
        };
        let title = format!("{} ({})", r.name, r.features.name());
        cells(
            p,
            &title,
            (&c.classes, &c.classes),
            &v,
            ("predicted class", "true class"),
        )?;
    }
    Ok(())
}

fn embeddings(a: &Area, r: &ExperimentResult) -> Drawn {
    let rows: Vec<_> = r.embeddings.iter().filter(|e| e.repetition == 0).collect();
    let dim = rows.first().map_or(1, |e| e.values.len());
    let data: Vec<f32> = rows.iter().flat_map(|e| e.values.iter().copied()).collect();
    let xy = crate::analysis::pca::project(&data, dim, 2);
    let pts: Vec<(f64, f64)> = xy
        .chunks(2)
        .map(|p| (f64::from(p[0]), f64::from(p[1])))
        .collect();
    let xs: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let ys: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let ((x0, x1), (y0, y1)) = (bounds(&[&xs]), bounds(&[&ys]));
    let (px, py) = (0.05 * (x1 - x0), 0.05 * (y1 - y0));
    let mut chart = ChartBuilder::on(a)
        .caption(
            format!("embeddings, experiment {}", r.name),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))?;
    chart
        .configure_mesh()
        .x_desc("principal component 1")
        .y_desc("principal component 2")
        .draw()?;
    for (o, name) in r.objects.iter().enumerate() {
        let c = colour(o);
        let known = r.known.contains(name);
        let style = if known {
            c.mix(0.6).filled()
        } else {
            c.stroke_width(1)
        };
        let mine = rows
            .iter()
            .zip(&pts)
            .filter(|(e, _)| e.object == o)
            .map(|(_, p)| *p);
        let role = if known { "known" } else { "candidate" };
        chart
            .draw_series(mine.map(|p| Circle::new(p, 3, style)))?
            .label(format!("{name} ({role})"))
            .legend(move |(x, y)| Circle::new((x + 6, y), 4, style));
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

fn threshold(
    a: &Area,
    sweep: &std::collections::BTreeMap<String, Vec<[f64; 2]>>,
    t: f64,
    name: &str,
) -> Drawn {
    let ts: Vec<f64> = sweep
        .values()
        .flat_map(|v| v.iter().map(|p| p[0]))
        .collect();
    let lo = ts.iter().copied().fold(f64::INFINITY, f64::min).min(t);
    let hi = ts.iter().copied().fold(f64::NEG_INFINITY, f64::max).max(t);
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (1.0, 100.0)
    };
    let mut chart = ChartBuilder::on(a)
        .caption(
            format!("accuracy against the threshold, {name}"),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d((lo..hi).log_scale(), 0f64..1.05f64)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| format!("{v}"))
        .x_desc("threshold T (log scale)")
        .y_desc("mean accuracy")
        .draw()?;
    chart
        .draw_series(DashedLineSeries::new(
            vec![(t, 0.0), (t, 1.05)],
            6,
            4,
            BLACK.stroke_width(1),
        ))?
        .label(format!("T = {t}"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK));
    for (i, (exp, pts)) in sweep.iter().enumerate() {
        let c = colour(i);
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p[0], p[1])),
                c.stroke_width(2),
            ))?
            .label(exp.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    legend(&mut chart, SeriesLabelPosition::LowerLeft)
}
