//! The legend row(s) of a panel: a colour swatch and a label per curve.

use image::Rgb;

use super::canvas::{Canvas, Rect};
use super::font::{GLYPH, draw_text, text_width};
use super::palette::TEXT;

/// One legend item.
pub(crate) struct Entry {
    pub text: String,
    /// Line colour.
    pub colour: Rgb<u8>,
    /// Band colour, for groups.
    pub band: Option<Rgb<u8>>,
}

const SWATCH_WIDTH: i64 = 24;
const SWATCH_HEIGHT: i64 = 10;
const SWATCH_GAP: i64 = 6;
const ENTRY_SPACING: i64 = 20;
const ROW_HEIGHT: i64 = 16;

fn entry_width(entry: &Entry) -> i64 {
    SWATCH_WIDTH + SWATCH_GAP + text_width(&entry.text, 1)
}

/// Draws `entries` in rows no wider than `width` (an entry wider than that gets a row of its
/// own), each row centred on `left + width / 2`, starting at `top`. Returns the height used.
pub(crate) fn draw_legend(
    canvas: &mut Canvas,
    entries: &[Entry],
    left: i64,
    top: i64,
    width: i64,
) -> i64 {
    let mut rows: Vec<Vec<&Entry>> = Vec::new();
    let mut row_width = 0;
    for entry in entries {
        let w = entry_width(entry);
        match rows.last_mut() {
            Some(row) if row_width + ENTRY_SPACING + w <= width => {
                row.push(entry);
                row_width += ENTRY_SPACING + w;
            }
            _ => {
                rows.push(vec![entry]);
                row_width = w;
            }
        }
    }
    for (index, row) in rows.iter().enumerate() {
        let total: i64 = row.iter().map(|e| entry_width(e)).sum::<i64>()
            + ENTRY_SPACING * (row.len() as i64 - 1);
        let mut x = left + (width - total).max(0) / 2;
        let y = top + index as i64 * ROW_HEIGHT;
        for entry in row {
            draw_swatch(canvas, entry, x, y);
            let text_top = y + (SWATCH_HEIGHT - GLYPH) / 2 + 1;
            draw_text(
                canvas,
                x + SWATCH_WIDTH + SWATCH_GAP,
                text_top,
                &entry.text,
                1,
                TEXT,
            );
            x += entry_width(entry) + ENTRY_SPACING;
        }
    }
    rows.len() as i64 * ROW_HEIGHT
}

/// A band-coloured box with the line across it for groups, a short thick line for single runs.
fn draw_swatch(canvas: &mut Canvas, entry: &Entry, x: i64, y: i64) {
    if let Some(band) = entry.band {
        canvas.fill_rect(
            Rect {
                x,
                y,
                w: SWATCH_WIDTH,
                h: SWATCH_HEIGHT,
            },
            band,
        );
    }
    let line = Rect {
        x,
        y: y + SWATCH_HEIGHT / 2 - 1,
        w: SWATCH_WIDTH,
        h: 3,
    };
    canvas.fill_rect(line, entry.colour);
}
