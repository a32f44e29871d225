//! The one font of every figure: DejaVu Sans, bundled, so that no system font packages are needed
//! to render text.

use std::sync::Once;

use plotters::style::FontStyle;

static FONT: Once = Once::new();
const FONT_BYTES: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

/// Register the bundled font as "sans-serif" (once per process).
pub(crate) fn font_ready() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_BYTES);
    });
}
