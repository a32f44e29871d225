//! The small-multiples panel of a quantity against env steps, shared by the figures that draw one panel
//! per cell or per diagnostic (compare's curves, the training diagnostics): its margins, wide enough that
//! the last tick's label (200k) is not clipped at the right edge, and its x axis in thousands of steps.

use std::ops::Range;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The look of one panel: caption and tick-label sizes, tick counts, the label areas' widths.
pub(crate) struct PanelStyle {
    pub caption_size: u32,
    pub label_size: u32,
    pub ticks: (usize, usize),
    /// Heights/widths of the x and y label areas, in pixels.
    pub label_areas: (u32, u32),
}

pub(crate) type StepsChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A panel on `area` from 0 to `x_max` env steps and over `y`, its mesh drawn with "env steps" under the
/// x axis, `y_desc` beside the y axis (none where empty) and the y ticks written by `y_label` (plotters'
/// own numbers where none).
pub(crate) fn steps_panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x_max: f64,
    y: Range<f64>,
    y_desc: &str,
    y_label: Option<&dyn Fn(&f64) -> String>,
    style: &PanelStyle,
) -> Result<StepsChart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", style.caption_size))
        .margin(6)
        .margin_right(18)
        .x_label_area_size(style.label_areas.0)
        .y_label_area_size(style.label_areas.1)
        .build_cartesian_2d(0.0..x_max, y)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(style.ticks.0)
        .y_labels(style.ticks.1)
        .x_desc("env steps")
        .x_label_formatter(&|x| format!("{:.0}k", x / 1e3))
        .label_style(("sans-serif", style.label_size))
        .axis_desc_style(("sans-serif", style.label_size));
    if let Some(format) = y_label {
        mesh.y_label_formatter(format);
    }
    if !y_desc.is_empty() {
        mesh.y_desc(y_desc);
    }
    mesh.draw()?;
    Ok(chart)
}
