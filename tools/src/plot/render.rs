//! Laying panels out in a grid under a figure title, and writing the PNG.

use std::path::Path;

use image::RgbImage;

use super::Panel;
use super::canvas::{Canvas, Rect};
use super::font::{GLYPH, draw_text, text_width};
use super::palette::{BACKGROUND, TEXT};
use super::panel::draw_panel;

/// Width of one panel in pixels.
pub const PANEL_WIDTH: u32 = 600;
/// Height of one panel in pixels.
pub const PANEL_HEIGHT: u32 = 400;
/// Height of the figure title bar above the panels (absent when the title is empty).
pub const TITLE_HEIGHT: u32 = 48;

/// Renders `panels` row by row, `columns` per row, under `title`.
///
/// The image is `columns' * PANEL_WIDTH` wide and `TITLE_HEIGHT` (if `title` is not empty)
/// `+ rows * PANEL_HEIGHT` high, where `columns'` is `columns` limited to `1..=panels.len()` so a
/// short last row does not widen the figure, and `rows` is at least 1, giving one blank panel
/// cell for no panels.
pub fn render(panels: &[Panel], columns: usize, title: &str) -> RgbImage {
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let title_height = if title.is_empty() { 0 } else { TITLE_HEIGHT };
    let width = columns as u32 * PANEL_WIDTH;
    let mut canvas = Canvas::new(width, title_height + rows as u32 * PANEL_HEIGHT, BACKGROUND);

    if !title.is_empty() {
        let width = i64::from(width);
        let scale = (1..=3)
            .rev()
            .find(|&s| text_width(title, s) <= width - 24)
            .unwrap_or(1);
        let x = ((width - text_width(title, scale)) / 2).max(4);
        let y = (i64::from(TITLE_HEIGHT) - GLYPH * scale) / 2 + 4;
        draw_text(&mut canvas, x, y, title, scale, TEXT);
    }
    for (index, panel) in panels.iter().enumerate() {
        let area = Rect {
            x: (index % columns) as i64 * i64::from(PANEL_WIDTH),
            y: i64::from(title_height) + (index / columns) as i64 * i64::from(PANEL_HEIGHT),
            w: i64::from(PANEL_WIDTH),
            h: i64::from(PANEL_HEIGHT),
        };
        draw_panel(&mut canvas, panel, area);
    }
    canvas.into_image()
}

/// Renders like [`render`] and writes the result to `path` as PNG.
pub fn save_png(
    panels: &[Panel],
    columns: usize,
    title: &str,
    path: impl AsRef<Path>,
) -> Result<(), String> {
    let path = path.as_ref();
    render(panels, columns, title)
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}
