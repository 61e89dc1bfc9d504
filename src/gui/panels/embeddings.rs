//! Embeddings on their first two principal components, as the novelty panel and the
//! curriculum tab draw them: one colour per object (its dataset order), the classes a
//! network was trained on filled, the others hollow; hovering a point names its object and
//! episode.

use bevy_egui::egui;
use egui_plot::{Legend, MarkerShape, Plot, PlotPoints, Points};

use super::plots;
use crate::gui::jobs::novelty::ScatterPoint;

/// Draws `points` (indexing `objects`) in the plot `id`, filling the objects `filled` names.
/// Each object is thinned to one point per screen point of the last frame (see
/// [`plots::thin_indices`]): thousands of episodes often lie on a few spots, and a software
/// renderer would otherwise draw every marker each frame.
pub fn scatter(
    ui: &mut egui::Ui,
    id: &str,
    objects: &[String],
    points: &[ScatterPoint],
    filled: impl Fn(&str) -> bool,
) {
    let cell = plots::last_cell(ui, id);
    let series: Vec<(String, Vec<[f64; 2]>, Vec<u32>)> = objects
        .iter()
        .enumerate()
        .map(|(o, name)| {
            let (pts, eps): (Vec<[f64; 2]>, Vec<u32>) = points
                .iter()
                .filter(|p| p.object == o)
                .map(|p| (p.xy, p.episode))
                .unzip();
            let keep = match cell {
                Some(c) => plots::thin_indices(&pts, c),
                None => (0..pts.len()).collect(),
            };
            let (pts, eps) = keep.iter().map(|&i| (pts[i], eps[i])).unzip();
            (name.clone(), pts, eps)
        })
        .collect();
    let lookup: Vec<(String, Vec<u32>)> = series
        .iter()
        .map(|(n, _, e)| (n.clone(), e.clone()))
        .collect();
    let shown = Plot::new(id)
        .height(260.0)
        .legend(Legend::default())
        .x_axis_label("PC 1")
        .y_axis_label("PC 2")
        .label_formatter(move |pos| match pos {
            egui_plot::HoverPosition::NearDataPoint {
                plot_name, index, ..
            } => {
                let ep = lookup
                    .iter()
                    .find(|(n, _)| n == plot_name)
                    .and_then(|(_, e)| e.get(*index))?;
                Some(format!("{plot_name}, episode {ep}"))
            }
            egui_plot::HoverPosition::Elsewhere { .. } => None,
        })
        .show(ui, |p| {
            for (o, (name, pts, _)) in series.into_iter().enumerate() {
                if pts.is_empty() {
                    continue;
                }
                let fill = filled(&name);
                p.points(
                    Points::new(name, PlotPoints::from(pts))
                        .color(plots::colour(o))
                        .filled(fill)
                        .shape(MarkerShape::Circle)
                        .radius(3.0),
                );
            }
        });
    plots::keep_cell(ui, id, &shown.transform);
}
