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
/// The curriculum's held-out accuracy on every class, stage by stage.
pub const HELD_OUT_LINE: egui::Color32 = egui::Color32::from_rgb(230, 160, 0);
/// The curriculum's held-out accuracy on the start classes, stage by stage.
pub const START_LINE: egui::Color32 = egui::Color32::from_rgb(0, 150, 130);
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
/// Both are thinned to what the plot's last frame could show apart (see [`thin_points`] and
/// [`thin_line`]): a long run's thousands of episodes then cost a software renderer what a
/// screenful of dots costs, and look the same.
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
    let (dots, mean) = match last_cell(ui, id) {
        Some(cell) => (thin_points(points, cell), thin_line(&mean, cell[0])),
        None => (points.to_vec(), mean),
    };
    let shown = Plot::new(id)
        .height(height)
        .legend(Legend::default())
        .x_axis_label(x_label)
        .y_axis_label("episode reward")
        .show(ui, |p| {
            p.points(
                Points::new("episode reward", PlotPoints::from(dots))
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
    keep_cell(ui, id, &shown.transform);
}

/// The display cell (of `cell` data units a side) a point falls in, if both are finite.
fn cell_of(p: [f64; 2], cell: [f64; 2]) -> Option<(i64, i64)> {
    let at = |v: f64, c: f64| (v.is_finite() && c.is_finite() && c > 0.0).then(|| (v / c).floor());
    Some((at(p[0], cell[0])? as i64, at(p[1], cell[1])? as i64))
}

/// The first point of each display cell `cell` (data units per point on each axis), in
/// order: dots less than a point apart draw the same picture. Points whose cell cannot be
/// told (non-finite) are kept.
pub fn thin_points(points: &[[f64; 2]], cell: [f64; 2]) -> Vec<[f64; 2]> {
    thin_indices(points, cell)
        .into_iter()
        .map(|i| points[i])
        .collect()
}

/// The indices of the points [`thin_points`] keeps, for plots that name their points.
pub fn thin_indices(points: &[[f64; 2]], cell: [f64; 2]) -> Vec<usize> {
    let mut seen = std::collections::HashSet::new();
    (0..points.len())
        .filter(|&i| cell_of(points[i], cell).is_none_or(|c| seen.insert(c)))
        .collect()
}

/// Where the data units per screen point of the plot `id` are kept between frames.
fn cell_key(id: &str) -> egui::Id {
    egui::Id::new((id, "value per point"))
}

/// The data units per screen point of the plot `id` in its last frame, where it was drawn.
pub fn last_cell(ui: &egui::Ui, id: &str) -> Option<[f64; 2]> {
    ui.ctx().data(|d| d.get_temp::<[f64; 2]>(cell_key(id)))
}

/// Keeps the data units per screen point of the plot `id` for its next frame.
pub fn keep_cell(ui: &egui::Ui, id: &str, transform: &egui_plot::PlotTransform) {
    let cell = transform.dvalue_dpos().map(f64::abs);
    ui.ctx().data_mut(|d| d.insert_temp(cell_key(id), cell));
}

/// A line in x order thinned to `dx` data units per column: per column its first, lowest,
/// highest and last point in their order (the M4 rule), which draw the same pixels as all of
/// them.
pub fn thin_line(points: &[[f64; 2]], dx: f64) -> Vec<[f64; 2]> {
    if !(dx.is_finite() && dx > 0.0) {
        return points.to_vec();
    }
    let column = |p: &[f64; 2]| (p[0] / dx).floor();
    let same =
        |a: &[f64; 2], b: &[f64; 2]| a[1].is_finite() && b[1].is_finite() && column(a) == column(b);
    let mut out = Vec::new();
    for run in points.chunk_by(same) {
        let lowest = (0..run.len()).min_by(|&a, &b| run[a][1].total_cmp(&run[b][1]));
        let highest = (0..run.len()).max_by(|&a, &b| run[a][1].total_cmp(&run[b][1]));
        let mut keep: Vec<usize> = [Some(0), lowest, highest, Some(run.len() - 1)]
            .into_iter()
            .flatten()
            .collect();
        keep.sort_unstable();
        keep.dedup();
        out.extend(keep.into_iter().map(|k| run[k]));
    }
    out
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::{BTreeMap, HashSet};

    /// 10,000 episodes at one per timestep, their rewards on 11 levels as in training.
    fn episodes() -> Vec<[f64; 2]> {
        (0..10_000u64)
            .map(|i| [i as f64, ((i * 7919 + i / 3) % 11) as f64 * 100.0])
            .collect()
    }

    fn cells(points: &[[f64; 2]], cell: [f64; 2]) -> Vec<(i64, i64)> {
        points.iter().filter_map(|p| cell_of(*p, cell)).collect()
    }

    #[test]
    fn thinned_dots_cover_every_cell_the_episodes_cover_once() {
        let all = episodes();
        let cell = [10.0, 5.0];
        let kept = thin_points(&all, cell);
        let want: HashSet<_> = cells(&all, cell).into_iter().collect();
        let got = cells(&kept, cell);
        assert_eq!(got.len(), want.len(), "one dot per cell");
        assert_eq!(got.into_iter().collect::<HashSet<_>>(), want);
        // Counted on the integers the episodes come from: columns of 10 timesteps, 11 levels.
        let distinct: HashSet<(u64, u64)> = (0..10_000u64)
            .map(|i| (i / 10, (i * 7919 + i / 3) % 11))
            .collect();
        assert_eq!(kept.len(), distinct.len());
        assert!(kept.len() < all.len(), "{} of {}", kept.len(), all.len());
        assert!(kept.windows(2).all(|w| w[0][0] <= w[1][0]), "order kept");
    }

    #[test]
    fn dots_further_apart_than_a_cell_are_all_kept_and_unknown_ones_too() {
        let mut all = episodes();
        all[3][1] = f64::NAN;
        let kept = thin_points(&all, [0.5, 0.5]);
        assert_eq!(kept.len(), all.len());
        assert!(kept[3][1].is_nan());
    }

    #[test]
    fn thinned_indices_name_the_first_episode_of_each_cell() {
        // a scatter's class: most episodes on one spot, as a uniform class's embeddings are
        let mut pts = vec![[2.0, -1.0]; 500];
        pts[0] = [2.4, -1.2];
        pts.push([7.0, 3.0]);
        pts.push([7.1, 3.05]);
        pts.push([f64::INFINITY, 0.0]);
        assert_eq!(thin_indices(&pts, [0.5, 0.5]), vec![0, 1, 500, 502]);
        assert_eq!(thin_indices(&pts, [0.01, 0.01]), vec![0, 1, 500, 501, 502]);
    }

    #[test]
    fn a_thinned_line_keeps_each_columns_ends_and_extremes() {
        let line: Vec<[f64; 2]> = (0..10_000)
            .map(|i| [f64::from(i) * 0.5, (f64::from(i) * 0.37).sin() * 500.0])
            .collect();
        let dx = 7.0;
        let kept = thin_line(&line, dx);
        let by_col = |pts: &[[f64; 2]]| {
            let mut m: BTreeMap<i64, (f64, f64, [f64; 2], [f64; 2])> = BTreeMap::new();
            for p in pts {
                let c = (p[0] / dx).floor() as i64;
                let e = m.entry(c).or_insert((p[1], p[1], *p, *p));
                e.0 = e.0.min(p[1]);
                e.1 = e.1.max(p[1]);
                e.3 = *p;
            }
            m
        };
        assert_eq!(by_col(&kept), by_col(&line));
        let columns = by_col(&line).len();
        assert!(
            kept.len() <= 4 * columns,
            "{} points for {columns} columns",
            kept.len()
        );
        assert!(kept.len() < line.len() / 3);
        assert!(kept.windows(2).all(|w| w[0][0] <= w[1][0]), "order kept");
        assert_eq!(thin_line(&line, 0.0), line);
    }
}
