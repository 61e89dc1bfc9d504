//! What the study's and the sweep's SVG figures share: the figure record, the drawing
//! area, the palette, the legend box and drawing one figure to SVG text.

use std::error::Error;

use plotters::coord::Shift;
use plotters::prelude::*;

/// One figure of the report.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Its path relative to the report.
    pub file: String,
    /// What it shows.
    pub caption: String,
}

/// What drawing a figure returns.
pub(crate) type Drawn = Result<(), Box<dyn Error>>;
/// The area a figure is drawn on.
pub(crate) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// The palette of lines and bars, in order (matplotlib's first eight).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// The `i`-th colour of the palette, cycling.
pub(crate) fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// A figure of `size` drawn by `draw` on a white page, as SVG text.
pub(crate) fn render_svg(
    size: (u32, u32),
    draw: &dyn Fn(&Area) -> Drawn,
) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| e.to_string())
            .and_then(|()| draw(&root).map_err(|e| e.to_string()))
            .and_then(|()| root.present().map_err(|e| e.to_string()))?;
    }
    Ok(svg)
}

/// The chart's legend in a framed box at `at`.
pub(crate) fn legend<'a, 'b: 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, SVGBackend<'b>, CT>,
    at: SeriesLabelPosition,
) -> Drawn {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
