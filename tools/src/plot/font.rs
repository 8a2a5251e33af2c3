//! Text drawn with the public-domain 8×8 bitmap font embedded by the `font8x8` crate, so plots
//! look the same on every machine and never look for installed fonts. Glyphs are scaled by
//! whole pixels (×2 for titles) to stay crisp.

use font8x8::legacy::BASIC_LEGACY;
use image::Rgb;

use super::canvas::Canvas;

/// Width and height of an unscaled glyph cell in pixels.
pub(crate) const GLYPH: i64 = 8;

/// Bitmap of `c`: bit `i` of row `r` is the pixel in column `i`. Characters outside ASCII
/// have no glyph in the basic set and are shown as '?'.
fn glyph(c: char) -> [u8; 8] {
    BASIC_LEGACY
        .get(c as usize)
        .copied()
        .unwrap_or(BASIC_LEGACY[usize::from(b'?')])
}

/// Width in pixels of `text` at `scale`.
pub(crate) fn text_width(text: &str, scale: i64) -> i64 {
    text.chars().count() as i64 * GLYPH * scale
}

/// Draws `text` left to right with its top-left corner at `(x, y)`.
pub(crate) fn draw_text(
    canvas: &mut Canvas,
    x: i64,
    y: i64,
    text: &str,
    scale: i64,
    colour: Rgb<u8>,
) {
    for (index, c) in text.chars().enumerate() {
        let origin = x + index as i64 * GLYPH * scale;
        for_each_dot(c, scale, |gx, gy| {
            canvas.blend(origin + gx, y + gy, colour, 1.0)
        });
    }
}

/// Draws `text` rotated a quarter turn anticlockwise, reading bottom to top, with the start of
/// the text at the bottom-left corner `(x, y_bottom)`; it occupies `GLYPH * scale` columns from
/// `x` rightwards.
pub(crate) fn draw_text_up(
    canvas: &mut Canvas,
    x: i64,
    y_bottom: i64,
    text: &str,
    scale: i64,
    colour: Rgb<u8>,
) {
    for (index, c) in text.chars().enumerate() {
        let origin = y_bottom - index as i64 * GLYPH * scale;
        // The glyph's top faces left and its left edge faces down.
        for_each_dot(c, scale, |gx, gy| {
            canvas.blend(x + gy, origin - 1 - gx, colour, 1.0)
        });
    }
}

/// Calls `dot(column, row)` for every lit pixel of the scaled glyph of `c`.
fn for_each_dot(c: char, scale: i64, mut dot: impl FnMut(i64, i64)) {
    for (row, bits) in glyph(c).iter().enumerate() {
        for column in 0..8 {
            if bits & (1 << column) == 0 {
                continue;
            }
            for dy in 0..scale {
                for dx in 0..scale {
                    dot(column * scale + dx, row as i64 * scale + dy);
                }
            }
        }
    }
}
