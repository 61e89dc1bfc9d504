//! Grouped bar charts with 95% interval whiskers, as the report's "beyond the paper"
//! figures draw them: one group per x label, one bar per series.

use plotters::prelude::*;

use super::svg::{Area, Drawn, colour, legend};

/// A value with its 95% interval.
pub(crate) type Bar = (f64, [f64; 2]);

/// What a grouped bar chart shows.
pub(crate) struct Bars<'a> {
    /// The caption above the chart.
    pub title: String,
    /// The groups along x, in order.
    pub groups: &'a [String],
    /// Each series' label and its bar per group (`None`: no bar there).
    pub series: Vec<(String, Vec<Option<Bar>>)>,
    /// The axes' names.
    pub x_desc: &'a str,
    pub y_desc: &'a str,
    /// The top of the y axis (room above 1 for the legend).
    pub y_max: f64,
}

/// Draws `b` on `a`: bars side by side within each group, whiskers at their intervals.
pub(crate) fn grouped_bars(a: &Area, b: &Bars) -> Drawn {
    let n = b.groups.len();
    let mut chart = ChartBuilder::on(a)
        .caption(&b.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..n.max(1) as f64, 0f64..b.y_max)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(2 * n + 1)
        .x_label_formatter(&|v| {
            let i = v.floor() as usize;
            if (v - v.floor() - 0.5).abs() < 1e-6 && i < n {
                b.groups[i].clone()
            } else {
                String::new()
            }
        })
        .x_desc(b.x_desc)
        .y_desc(b.y_desc)
        .draw()?;
    let width = 0.8 / b.series.len().max(1) as f64;
    for (k, (label, values)) in b.series.iter().enumerate() {
        let c = colour(k);
        let mut bars = Vec::new();
        let mut errs = Vec::new();
        for (g, (v, ci)) in values
            .iter()
            .enumerate()
            .filter_map(|(g, v)| v.map(|v| (g, v)))
        {
            let x0 = g as f64 + 0.1 + width * k as f64;
            bars.push(Rectangle::new(
                [(x0, 0.0), (x0 + 0.95 * width, v)],
                c.filled(),
            ));
            let xm = x0 + 0.475 * width;
            errs.push(ErrorBar::new_vertical(
                xm,
                ci[0],
                v,
                ci[1],
                BLACK.stroke_width(1),
                4,
            ));
        }
        chart
            .draw_series(bars)?
            .label(label.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled()));
        chart.draw_series(errs)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperMiddle)
}
