//! Pictures the panels share: reward curves with their running mean, heat maps of square
//! tables, and the colours they use (each plot's line colour is its own, so a screenshot
//! test can find it).

use bevy_egui::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints, Points};

use crate::analysis::stats::{RUNNING_MEAN, running_mean};

/// The training curve's running mean.
pub const TRAIN_LINE: egui::Color32 = egui::Color32::from_rgb(255, 140, 0);
/// The evaluation curves' running mean.
pub const EVAL_LINE: egui::Color32 = egui::Color32::from_rgb(0, 200, 255);
/// The threshold T in the novelty panel's strip plot.
pub const THRESHOLD_LINE: egui::Color32 = egui::Color32::from_rgb(160, 32, 240);
/// The raw values under a running mean.
pub const RAW: egui::Color32 = egui::Color32::from_rgb(150, 150, 160);

/// Colours of classes in scatter plots and bars.
pub const PALETTE: [egui::Color32; 8] = [
    egui::Color32::from_rgb(31, 119, 180),
    egui::Color32::from_rgb(44, 160, 44),
    egui::Color32::from_rgb(214, 39, 40),
    egui::Color32::from_rgb(148, 103, 189),
    egui::Color32::from_rgb(140, 86, 75),
    egui::Color32::from_rgb(227, 119, 194),
    egui::Color32::from_rgb(188, 189, 34),
    egui::Color32::from_rgb(23, 190, 207),
];

/// The colour of class `i`.
pub fn colour(i: usize) -> egui::Color32 {
    PALETTE[i % PALETTE.len()]
}

/// Points `(x, y)` with their running mean over [`RUNNING_MEAN`] points drawn as a line.
pub fn reward_plot(
    ui: &mut egui::Ui,
    id: &str,
    points: &[[f64; 2]],
    line: egui::Color32,
    x_label: &str,
    height: f32,
) {
    let ys: Vec<f64> = points.iter().map(|p| p[1]).collect();
    let mean: Vec<[f64; 2]> = points
        .iter()
        .zip(running_mean(&ys))
        .map(|(p, m)| [p[0], m])
        .collect();
    Plot::new(id)
        .height(height)
        .legend(Legend::default())
        .x_axis_label(x_label)
        .y_axis_label("episode reward")
        .show(ui, |p| {
            p.points(
                Points::new("episode reward", PlotPoints::from(points.to_vec()))
                    .color(RAW)
                    .radius(1.5),
            );
            p.line(
                Line::new(
                    format!("running mean of {RUNNING_MEAN}"),
                    PlotPoints::from(mean),
                )
                .color(line)
                .width(3.0),
            );
        });
}

/// An x axis of categories: `names[i]` at x = i, nothing between.
pub fn categories(
    names: Vec<String>,
) -> impl Fn(egui_plot::GridMark, &std::ops::RangeInclusive<f64>) -> String {
    move |m, _| {
        let i = m.value.round();
        if (m.value - i).abs() < 1e-6 && i >= 0.0 {
            names.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    }
}

/// White to blue by `v` in [0, 1].
fn shade(v: f64) -> egui::Color32 {
    let t = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mix = |w: f64, b: f64| (w + (b - w) * t).round() as u8;
    egui::Color32::from_rgb(mix(250.0, 8.0), mix(250.0, 69.0), mix(250.0, 148.0))
}

/// A heat map of a table with row and column names, each cell shaded by `value / max` and
/// labelled with `label(value)`.
pub fn heat_map(
    ui: &mut egui::Ui,
    rows: &[String],
    cols: &[String],
    values: &[Vec<f64>],
    max: f64,
    label: impl Fn(f64) -> String,
) {
    let cell = egui::vec2(62.0, 24.0);
    let name_w = 90.0;
    let size = egui::vec2(
        name_w + cell.x * cols.len() as f32,
        cell.y * (rows.len() + 1) as f32,
    );
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    let font = egui::FontId::proportional(12.0);
    let text = ui.visuals().text_color();
    for (j, c) in cols.iter().enumerate() {
        let at = rect.min + egui::vec2(name_w + cell.x * (j as f32 + 0.5), cell.y * 0.5);
        painter.text(at, egui::Align2::CENTER_CENTER, c, font.clone(), text);
    }
    for (i, (r, row)) in rows.iter().zip(values).enumerate() {
        let y = cell.y * (i + 1) as f32;
        painter.text(
            rect.min + egui::vec2(name_w - 6.0, y + cell.y * 0.5),
            egui::Align2::RIGHT_CENTER,
            r,
            font.clone(),
            text,
        );
        for (j, v) in row.iter().enumerate() {
            let min = rect.min + egui::vec2(name_w + cell.x * j as f32, y);
            let r = egui::Rect::from_min_size(min, cell).shrink(1.0);
            let t = if max > 0.0 { v / max } else { 0.0 };
            painter.rect_filled(r, 2.0, shade(t));
            let ink = if t > 0.55 {
                egui::Color32::WHITE
            } else {
                egui::Color32::BLACK
            };
            painter.text(
                r.center(),
                egui::Align2::CENTER_CENTER,
                label(*v),
                font.clone(),
                ink,
            );
        }
    }
}
