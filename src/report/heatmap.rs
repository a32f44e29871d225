//! Heatmaps of one metric over state × action representations (the paper's Fig. "results"):
//! rows are action representations (plus RM), columns state representations, every cell annotated
//! with its value and seed count, on a fixed colour scale with the colour-blind-safe viridis map.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::colors::colormaps::ViridisRGB;

use crate::repr::symbol;

/// The paper's figure order (states), and its action rows with RM last.
const STATE_ORDER: [&str; 6] = ["tangent", "matrix", "r6", "quat_plus", "quat", "euler"];
const ACTION_ORDER: [&str; 7] = ["tangent", "matrix", "r6", "quat_plus", "quat", "euler", "rm"];

#[derive(Debug, Clone, Copy)]
pub struct Metric {
    pub column: &'static str,
    pub title: &'static str,
    /// The fixed colour scale; the upper end is better.
    pub range: (f64, f64),
}

pub const METRICS: [Metric; 3] = [
    Metric { column: "avg_success_rate", title: "average success rate during training", range: (0.0, 1.0) },
    Metric { column: "final_success_rate", title: "final success rate", range: (0.0, 1.0) },
    Metric { column: "final_mean_reward", title: "average reward per step, final policy", range: (-1.0, 0.0) },
];

static FONT: Once = Once::new();
const FONT_BYTES: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

fn register_font() {
    FONT.call_once(|| {
        // The bundled font means no system font packages are needed to render text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_BYTES);
    });
}

pub struct Heatmap {
    sweep: String,
    task: String,
    metric: Metric,
    cells: BTreeMap<(String, String), (Option<f64>, u64)>,
}

impl Heatmap {
    pub fn new(sweep: &str, task: &str, metric: Metric) -> Heatmap {
        Heatmap { sweep: sweep.into(), task: task.into(), metric, cells: BTreeMap::new() }
    }

    pub fn set(&mut self, state: &str, action: &str, value: Option<f64>, seeds: u64) {
        self.cells.insert((state.into(), action.into()), (value, seeds));
    }

    /// Write the figure; the format follows the extension (png or svg).
    pub fn draw(&self, path: &Path) -> Result<()> {
        register_font();
        let size = (900, 720);
        match path.extension().and_then(|e| e.to_str()) {
            Some("svg") => self.render(SVGBackend::new(path, size).into_drawing_area()),
            _ => self.render(BitMapBackend::new(path, size).into_drawing_area()),
        }
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))
    }

    fn render<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> Result<(), Box<dyn std::error::Error + '_>>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let states: Vec<&str> = STATE_ORDER.iter().copied().filter(|s| self.cells.keys().any(|(st, _)| st == s)).collect();
        let actions: Vec<&str> = ACTION_ORDER.iter().copied().filter(|a| self.cells.keys().any(|(_, ac)| ac == a)).collect();
        let max_seeds = self.cells.values().map(|(_, n)| *n).max().unwrap_or(0);
        let (left, top, cell_w, cell_h) = (150i32, 70i32, 95i32, 80i32);
        let title = TextStyle::from(("sans-serif", 20).into_font()).color(&BLACK);
        root.draw(&Text::new(
            format!("{} — task {}: {}", self.sweep, self.task, self.metric.title),
            (20, 20),
            title,
        ))?;
        let label = TextStyle::from(("sans-serif", 15).into_font()).color(&BLACK).pos(Pos::new(HPos::Center, VPos::Center));
        let row_label = TextStyle::from(("sans-serif", 15).into_font()).color(&BLACK).pos(Pos::new(HPos::Right, VPos::Center));
        let (lo, hi) = self.metric.range;
        for (r, action) in actions.iter().enumerate() {
            let y = top + r as i32 * cell_h;
            root.draw(&Text::new(symbol(action).to_string(), (left - 10, y + cell_h / 2), row_label.clone()))?;
            for (c, state) in states.iter().enumerate() {
                let x = left + c as i32 * cell_w;
                let cell = self.cells.get(&(state.to_string(), action.to_string()));
                let (fill, text, sub) = match cell {
                    Some((Some(v), n)) => {
                        let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
                        let colour = ViridisRGB::get_color_normalized(t as f32, 0.0, 1.0);
                        let marker = if *n < max_seeds { "*" } else { "" };
                        (colour, format!("{v:.2}"), format!("n={n}{marker}"))
                    }
                    _ => (RGBColor(220, 220, 220), "–".to_string(), "missing".to_string()),
                };
                root.draw(&Rectangle::new([(x, y), (x + cell_w - 2, y + cell_h - 2)], fill.filled()))?;
                let luminance = 0.299 * fill.0 as f64 + 0.587 * fill.1 as f64 + 0.114 * fill.2 as f64;
                let ink = if luminance < 128.0 { WHITE } else { BLACK };
                let value_style = TextStyle::from(("sans-serif", 18).into_font()).color(&ink).pos(Pos::new(HPos::Center, VPos::Center));
                let sub_style = TextStyle::from(("sans-serif", 12).into_font()).color(&ink).pos(Pos::new(HPos::Center, VPos::Center));
                root.draw(&Text::new(text, (x + cell_w / 2, y + cell_h / 2 - 8), value_style))?;
                root.draw(&Text::new(sub, (x + cell_w / 2, y + cell_h / 2 + 16), sub_style))?;
            }
        }
        let bottom = top + actions.len() as i32 * cell_h;
        for (c, state) in states.iter().enumerate() {
            let x = left + c as i32 * cell_w + cell_w / 2;
            root.draw(&Text::new(symbol(state).to_string(), (x, bottom + 18), label.clone()))?;
        }
        root.draw(&Text::new("state representation".to_string(), (left + states.len() as i32 * cell_w / 2, bottom + 45), label.clone()))?;
        root.draw(&Text::new(
            "rows: action representation; n = seeds (* fewer than the fullest cell)".to_string(),
            (20, bottom + 75),
            TextStyle::from(("sans-serif", 13).into_font()).color(&BLACK),
        ))?;
        // Colour bar.
        let bar_x = left + states.len() as i32 * cell_w + 30;
        let bar_h = actions.len().max(1) as i32 * cell_h;
        for i in 0..bar_h {
            let t = 1.0 - i as f32 / bar_h as f32;
            let colour = ViridisRGB::get_color_normalized(t, 0.0, 1.0);
            root.draw(&Rectangle::new([(bar_x, top + i), (bar_x + 20, top + i + 1)], colour.filled()))?;
        }
        let tick = TextStyle::from(("sans-serif", 13).into_font()).color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center));
        for k in 0..=4 {
            let v = hi - (hi - lo) * k as f64 / 4.0;
            let y = top + bar_h * k / 4;
            root.draw(&Text::new(format!("{v:.2}"), (bar_x + 26, y), tick.clone()))?;
        }
        root.present()?;
        Ok(())
    }
}
