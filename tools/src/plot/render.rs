//! Laying panels out in a grid under a figure title, and writing the PNG.

use std::path::Path;
use std::sync::OnceLock;

use image::RgbImage;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::Panel;
use super::panel::{BACKGROUND, TEXT, draw_panel};
use crate::Error;

/// Width of one panel in pixels.
pub const PANEL_WIDTH: u32 = 600;
/// Height of one panel in pixels.
pub const PANEL_HEIGHT: u32 = 400;
/// Height of the figure title bar above the panels (absent when the title is empty).
pub const TITLE_HEIGHT: u32 = 48;

/// The figure is drawn this many times larger than the PNG and then scaled down, which smooths
/// the edges of lines (plotters draws wide lines without anti-aliasing) and halves the
/// whole-pixel rounding of glyph positions in plotters' text layout.
pub(crate) const SCALE: u32 = 2;

/// DejaVu Sans (see assets/DejaVuSans-LICENSE.txt), so text never depends on installed fonts.
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Largest and smallest size of the figure title; a long title (a run's path) is set smaller
/// until it fits the width.
const TITLE_SIZES: [u32; 4] = [24 * SCALE, 20 * SCALE, 16 * SCALE, 13 * SCALE];

/// plotters with `ab_glyph` knows only the fonts registered with it; every text of a figure
/// asks for the sans-serif family, which is this font.
fn register_font() -> Result<(), Error> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let registered = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if registered {
        Ok(())
    } else {
        Err(Error::Draw("the embedded font cannot be read".into()))
    }
}

/// Renders `panels` row by row, `columns` per row, under `title`.
///
/// The image is `columns' * PANEL_WIDTH` wide and `TITLE_HEIGHT` (if `title` is not empty)
/// `+ rows * PANEL_HEIGHT` high, where `columns'` is `columns` limited to `1..=panels.len()` so a
/// short last row does not widen the figure, and `rows` is at least 1, giving one blank panel
/// cell for no panels.
pub fn render(panels: &[Panel], columns: usize, title: &str) -> Result<RgbImage, Error> {
    register_font()?;
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let title_height = if title.is_empty() { 0 } else { TITLE_HEIGHT };
    let (width, height) = (
        columns as u32 * PANEL_WIDTH,
        title_height + rows as u32 * PANEL_HEIGHT,
    );
    let (drawn_width, drawn_height) = (width * SCALE, height * SCALE);
    let mut pixels = vec![0u8; drawn_width as usize * drawn_height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (drawn_width, drawn_height))
            .into_drawing_area();
        root.fill(&BACKGROUND)?;
        let (title_bar, grid) = root.split_vertically(title_height * SCALE);
        if !title.is_empty() {
            draw_title(&title_bar, title)?;
        }
        for (panel, area) in panels.iter().zip(grid.split_evenly((rows, columns))) {
            draw_panel(&area, panel)?;
        }
        root.present()?;
    }
    let drawn = RgbImage::from_raw(drawn_width, drawn_height, pixels)
        .expect("the buffer holds width × height RGB pixels");
    Ok(image::imageops::resize(
        &drawn,
        width,
        height,
        image::imageops::FilterType::Triangle,
    ))
}

fn draw_title(area: &DrawingArea<BitMapBackend, Shift>, title: &str) -> Result<(), Error> {
    let (width, height) = area.dim_in_pixel();
    let fits = |size: u32| {
        area.estimate_text_size(title, &(FontFamily::SansSerif, size).into_font().into())
            .is_ok_and(|(w, _)| w + 24 * SCALE <= width)
    };
    let size = TITLE_SIZES
        .into_iter()
        .find(|&size| fits(size))
        .unwrap_or(TITLE_SIZES[TITLE_SIZES.len() - 1]);
    let style = (FontFamily::SansSerif, size)
        .into_font()
        .color(&TEXT)
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw_text(title, &style, (width as i32 / 2, height as i32 / 2))?;
    Ok(())
}

/// Renders like [`render`] and writes the result to `path` as PNG.
pub fn save_png(
    panels: &[Panel],
    columns: usize,
    title: &str,
    path: impl AsRef<Path>,
) -> Result<(), Error> {
    let path = path.as_ref();
    render(panels, columns, title)?
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|source| Error::WritePng {
            path: path.to_owned(),
            source,
        })
}
