//! The fixed colours of curves and bands.

use image::Rgb;

use super::canvas::mix;

/// Distinct, colour-blind-friendly hues (the "tab10" set of matplotlib), used in curve order.
const PALETTE: [Rgb<u8>; 10] = [
    Rgb([31, 119, 180]),
    Rgb([255, 127, 14]),
    Rgb([44, 160, 44]),
    Rgb([214, 39, 40]),
    Rgb([148, 103, 189]),
    Rgb([140, 86, 75]),
    Rgb([227, 119, 194]),
    Rgb([127, 127, 127]),
    Rgb([188, 189, 34]),
    Rgb([23, 190, 207]),
];

/// Opacity of a group's min–max band over the plot background; low enough that overlapping
/// bands of different groups both stay visible.
pub const BAND_ALPHA: f64 = 0.25;

/// Colour of the `index`-th curve of a panel (the palette repeats after ten).
pub fn curve_colour(index: usize) -> Rgb<u8> {
    PALETTE[index % PALETTE.len()]
}

/// Colour of the `index`-th curve's band where it lies over the white plot background.
pub fn band_colour(index: usize) -> Rgb<u8> {
    mix(BACKGROUND, curve_colour(index), BAND_ALPHA)
}

/// Figure and plot background.
pub(crate) const BACKGROUND: Rgb<u8> = Rgb([255, 255, 255]);
/// Titles and axis labels.
pub(crate) const TEXT: Rgb<u8> = Rgb([25, 25, 25]);
/// Tick labels and notes, a step lighter than titles so the data keeps the attention.
pub(crate) const MUTED: Rgb<u8> = Rgb([85, 85, 85]);
/// Plot frame and tick marks.
pub(crate) const FRAME: Rgb<u8> = Rgb([110, 110, 110]);
/// Grid lines at the ticks.
pub(crate) const GRID: Rgb<u8> = Rgb([228, 228, 228]);
