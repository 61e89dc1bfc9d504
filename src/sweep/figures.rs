//! The merged report's SVG figures: per dataset, each experiment's mean accuracy against
//! the factors' values (one line per experiment, its 95% interval across seeds as a band),
//! or against the seed where the sweep varies the seed alone.

use std::path::Path;

use plotters::prelude::*;

use super::SweepError;
use super::summary::SweepSummary;
use crate::study::svg::{Area, Drawn, Figure, colour, legend, render_svg};

/// One line of a figure: its label and `(x, mean, lo, hi)` points.
type Line = (String, Vec<(f64, f64, f64, f64)>);

/// Draws every figure into `dir` and returns them in report order.
pub fn draw(s: &SweepSummary, dir: &Path) -> Result<Vec<Figure>, SweepError> {
    let mut figs = Vec::new();
    let datasets: Vec<String> = s
        .groups
        .first()
        .map(|g| g.datasets.keys().cloned().collect())
        .unwrap_or_default();
    for name in datasets {
        let (labels, lines, x_desc) = if s.groups.len() > 1 {
            by_group(s, &name)
        } else {
            by_seed(s, &name)
        };
        let file = format!("accuracy-{name}.svg");
        let caption = format!(
            "Mean novelty accuracy of each experiment on `{name}` against {x_desc}{}",
            if s.groups.len() > 1 {
                ", with its 95% interval across training seeds"
            } else {
                ""
            }
        );
        put(dir, &file, &|a| chart(a, &name, &labels, &lines, &x_desc))?;
        figs.push(Figure {
            file: format!("figures/{file}"),
            caption,
        });
    }
    Ok(figs)
}

fn group_label(f: &std::collections::BTreeMap<String, String>) -> String {
    f.values().cloned().collect::<Vec<_>>().join(", ")
}

fn by_group(s: &SweepSummary, name: &str) -> (Vec<String>, Vec<Line>, String) {
    let labels = s.groups.iter().map(|g| group_label(&g.factors)).collect();
    let exps: Vec<String> = s.groups[0]
        .datasets
        .get(name)
        .map(|d| d.keys().cloned().collect())
        .unwrap_or_default();
    let lines = exps
        .into_iter()
        .map(|e| {
            let pts = s
                .groups
                .iter()
                .enumerate()
                .filter_map(|(i, g)| {
                    let m = &g.datasets.get(name)?.get(&e)?.mean_accuracy;
                    Some((i as f64, m.mean, m.ci95[0], m.ci95[1]))
                })
                .collect();
            (e, pts)
        })
        .collect();
    let desc = s.factors.keys().cloned().collect::<Vec<_>>().join(", ");
    (labels, lines, desc)
}

fn by_seed(s: &SweepSummary, name: &str) -> (Vec<String>, Vec<Line>, String) {
    let labels = s.points.iter().map(|p| p.seed.to_string()).collect();
    let exps: Vec<String> = s
        .points
        .first()
        .and_then(|p| p.datasets.get(name))
        .map(|d| d.experiments.keys().cloned().collect())
        .unwrap_or_default();
    let lines = exps
        .into_iter()
        .map(|e| {
            let pts = s
                .points
                .iter()
                .enumerate()
                .filter_map(|(i, p)| {
                    let m = p.datasets.get(name)?.experiments.get(&e)?.mean_accuracy;
                    Some((i as f64, m, m, m))
                })
                .collect();
            (e, pts)
        })
        .collect();
    (labels, lines, "the training seed".to_owned())
}

fn put(dir: &Path, file: &str, draw: &dyn Fn(&Area) -> Drawn) -> Result<(), SweepError> {
    let svg = render_svg((900, 520), draw).map_err(|msg| SweepError::Figure {
        name: file.to_owned(),
        msg,
    })?;
    let path = dir.join(file);
    crate::fsutil::write_file_atomic(&path, svg.as_bytes()).map_err(|e| SweepError::io(&path, e))
}

fn chart(a: &Area, name: &str, labels: &[String], lines: &[Line], x_desc: &str) -> Drawn {
    let n = labels.len().max(1) as f64;
    let mut chart = ChartBuilder::on(a)
        .caption(
            format!("novelty accuracy across the sweep, {name}"),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5f64..(n - 0.5), 0f64..1.05f64)?;
    chart
        .configure_mesh()
        .x_labels(labels.len().max(2))
        .x_label_formatter(&|v| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_desc(x_desc)
        .y_desc("mean accuracy")
        .draw()?;
    for (i, (label, pts)) in lines.iter().enumerate() {
        let c = colour(i);
        if pts.iter().any(|p| p.3 > p.2) {
            let band: Vec<(f64, f64)> = pts
                .iter()
                .map(|p| (p.0, p.3))
                .chain(pts.iter().rev().map(|p| (p.0, p.2)))
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.15).filled())))?;
        }
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.1)),
                c.stroke_width(2),
            ))?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        chart.draw_series(pts.iter().map(|p| Circle::new((p.0, p.1), 3, c.filled())))?;
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)
}
