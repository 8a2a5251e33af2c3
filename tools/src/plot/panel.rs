//! Drawing one panel with plotters: title, grid and ticks, axis labels, the groups' bands under
//! every curve, and the legend in the corner of the plot the curves leave most free.

use std::ops::Range;

use image::Rgb;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::render::SCALE;
use super::resample::{GRID_POINTS, resample_group};
use super::{Curve, Panel};
use crate::Error;

/// Label of the x axis of every panel.
pub const X_LABEL: &str = "environment steps";

/// Distinct, colour-blind-friendly hues (the "tab10" set of matplotlib), used in curve order.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Opacity of a group's min–max band; low enough that overlapping bands of different groups
/// both stay visible and every line stands out from its own band.
pub const BAND_ALPHA: f64 = 0.25;

/// Colour of the `index`-th curve of a panel (the palette repeats after ten), as it appears in
/// the picture.
pub fn curve_colour(index: usize) -> Rgb<u8> {
    let RGBColor(r, g, b) = colour(index);
    Rgb([r, g, b])
}

fn colour(index: usize) -> RGBColor {
    PALETTE[index % PALETTE.len()]
}

/// Figure and plot background.
pub(crate) const BACKGROUND: RGBColor = WHITE;
/// Titles and axis labels.
pub(crate) const TEXT: RGBColor = RGBColor(25, 25, 25);
/// Tick labels and notes, a step lighter than titles so the data keeps the attention.
const MUTED: RGBColor = RGBColor(85, 85, 85);
/// Axis lines.
const FRAME: RGBColor = RGBColor(110, 110, 110);
/// Grid lines at the ticks.
const GRID: RGBColor = RGBColor(228, 228, 228);

// Sizes are in pixels of the picture as drawn, SCALE times those of the PNG.
const LINE_WIDTH: u32 = 2 * SCALE;
const TITLE_SIZE: u32 = 18 * SCALE;
const LABEL_SIZE: u32 = 13 * SCALE;
const AXIS_NAME_SIZE: u32 = 14 * SCALE;
/// At most this many tick labels per axis.
const X_TICKS: usize = 7;
const Y_TICKS: usize = 6;
/// Share of the data range left free at each end, so a curve lying on a limit (a return of 0
/// at the start, a success ratio of 1) is not hidden under an axis.
const X_PAD: f64 = 0.02;
const Y_PAD: f64 = 0.05;

/// The legend box: room for the swatch before the text, and the space around both.
const SWATCH_ROOM: u32 = 30 * SCALE;
const SWATCH_WIDTH: i32 = 22 * SCALE as i32;
const SWATCH_HALF_HEIGHT: i32 = 6 * SCALE as i32;
const LEGEND_MARGIN: u32 = 6 * SCALE;
/// Where plotters puts a legend box, in pixels from the plot's edges.
const LEGEND_OFFSET: i32 = 5;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn font(size: u32) -> FontDesc<'static> {
    (FontFamily::SansSerif, size).into_font()
}

/// A curve reduced to what is drawn, in data coordinates.
struct Prepared {
    line: Vec<(f64, f64)>,
    /// `(x, min, max)` for groups, empty for single runs.
    band: Vec<(f64, f64, f64)>,
}

/// Non-finite points of hand-built series are dropped: they have no place on the axes.
fn prepare(curve: &Curve) -> Prepared {
    match curve {
        Curve::Single(series) => Prepared {
            line: series
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect(),
            band: Vec::new(),
        },
        Curve::Group { runs, .. } => {
            let stats = resample_group(runs, GRID_POINTS);
            Prepared {
                line: stats.iter().map(|p| (p.x, p.mean)).collect(),
                band: stats.iter().map(|p| (p.x, p.min, p.max)).collect(),
            }
        }
    }
}

/// Smallest and largest x and y over all drawn points, or `None` when there are none.
fn bounds(prepared: &[Prepared]) -> Option<((f64, f64), (f64, f64))> {
    let xs = prepared
        .iter()
        .flat_map(|p| p.line.iter().map(|q| q.0).chain(p.band.iter().map(|q| q.0)));
    let ys = prepared.iter().flat_map(|p| {
        p.line
            .iter()
            .map(|q| q.1)
            .chain(p.band.iter().flat_map(|q| [q.1, q.2]))
    });
    Some((extent(xs)?, extent(ys)?))
}

fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |acc, v| {
        Some(acc.map_or((v, v), |(lo, hi): (f64, f64)| (lo.min(v), hi.max(v))))
    })
}

/// The x axis starts at 0 when the data starts close to it: the first log line comes some
/// steps into training, and panels of one run then share the origin.
fn x_range(lo: f64, hi: f64) -> Range<f64> {
    let lo = if lo > 0.0 && lo <= 0.1 * hi { 0.0 } else { lo };
    padded(lo, hi, X_PAD)
}

/// `lo..hi` widened by `pad` of its length at each end; a single value gets some extent so it
/// can be mapped onto pixels.
fn padded(lo: f64, hi: f64, pad: f64) -> Range<f64> {
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        let extent = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - extent, hi + extent)
    };
    let margin = (hi - lo) * pad;
    lo - margin..hi + margin
}

/// Formats the ticks of an axis spanning `range` with about `ticks` labels: with a k / M / G
/// suffix from a thousand up (so 1 500 000 is "1.5M"), with the decimals the tick spacing needs
/// and no trailing zeros, so floating-point noise (0.30000000000000004) never shows.
fn tick_labels(range: &Range<f64>, ticks: usize) -> impl Fn(&f64) -> String + use<> {
    let spacing = (range.end - range.start) / ticks as f64;
    let resolution = 10f64.powf(spacing.log10().floor());
    move |&value| {
        let (unit, suffix) = match value.abs() {
            v if v >= 1e9 => (1e9, "G"),
            v if v >= 1e6 => (1e6, "M"),
            v if v >= 1e3 => (1e3, "k"),
            _ => (1.0, ""),
        };
        let decimals = (-(resolution / unit).log10().floor()).clamp(0.0, 12.0) as usize;
        let mut text = format!("{:.*}", decimals, value / unit);
        if text.contains('.') {
            text.truncate(text.trim_end_matches('0').trim_end_matches('.').len());
        }
        if text == "-0" {
            text = "0".to_string();
        }
        text + suffix
    }
}

/// Draws `panel` over the whole of `area`.
pub(crate) fn draw_panel(area: &Area, panel: &Panel) -> Result<(), Error> {
    let prepared: Vec<Prepared> = panel.curves.iter().map(prepare).collect();
    let data_bounds = bounds(&prepared);
    let ((x_lo, x_hi), (y_lo, y_hi)) = data_bounds.unwrap_or(((0.0, 1.0), (0.0, 1.0)));
    let (x, y) = (x_range(x_lo, x_hi), padded(y_lo, y_hi, Y_PAD));
    let (x_labels, y_labels) = (tick_labels(&x, X_TICKS), tick_labels(&y, Y_TICKS));

    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, font(TITLE_SIZE).color(&TEXT))
        .margin(10 * SCALE)
        .margin_right(24 * SCALE)
        .x_label_area_size(44 * SCALE)
        .y_label_area_size(60 * SCALE)
        .build_cartesian_2d(x.clone(), y.clone())?;
    chart
        .configure_mesh()
        .x_labels(X_TICKS)
        .y_labels(Y_TICKS)
        .x_label_formatter(&x_labels)
        .y_label_formatter(&y_labels)
        .max_light_lines(0)
        .bold_line_style(GRID)
        .axis_style(FRAME)
        .label_style(font(LABEL_SIZE).color(&MUTED))
        .axis_desc_style(font(AXIS_NAME_SIZE).color(&TEXT))
        .x_desc(X_LABEL)
        .y_desc(&panel.y_label)
        .draw()?;

    // Every band goes under every line, so no group's spread hides another group's mean.
    for (index, drawn) in prepared.iter().enumerate() {
        if drawn.band.len() < 2 {
            continue;
        }
        let outline: Vec<(f64, f64)> = drawn
            .band
            .iter()
            .map(|&(x, _, hi)| (x, hi))
            .chain(drawn.band.iter().rev().map(|&(x, lo, _)| (x, lo)))
            .collect();
        let fill = colour(index).mix(BAND_ALPHA).filled();
        chart.draw_series(std::iter::once(Polygon::new(outline, fill)))?;
    }
    for (index, (curve, drawn)) in panel.curves.iter().zip(&prepared).enumerate() {
        let colour = colour(index);
        let annotation = if drawn.line.len() == 1 {
            // A single point has no line through it: a dot shows where it is.
            chart.draw_series(
                drawn
                    .line
                    .iter()
                    .map(|&p| Circle::new(p, 3 * SCALE, colour.filled())),
            )?
        } else {
            chart.draw_series(LineSeries::new(
                drawn.line.iter().copied(),
                colour.stroke_width(LINE_WIDTH),
            ))?
        };
        let band = if matches!(curve, Curve::Group { .. }) {
            colour.mix(BAND_ALPHA)
        } else {
            TRANSPARENT
        };
        annotation
            .label(legend_text(curve, drawn))
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + Rectangle::new(
                        [(0, -SWATCH_HALF_HEIGHT), (SWATCH_WIDTH, SWATCH_HALF_HEIGHT)],
                        band.filled(),
                    )
                    + PathElement::new(
                        [(0, 0), (SWATCH_WIDTH, 0)],
                        colour.stroke_width(LINE_WIDTH + SCALE),
                    )
            });
    }

    if !panel.curves.is_empty() {
        let position = legend_corner(&chart, &panel.curves, &prepared);
        chart
            .configure_series_labels()
            .position(position)
            .legend_area_size(SWATCH_ROOM)
            .margin(LEGEND_MARGIN)
            .label_font(font(LABEL_SIZE).color(&TEXT))
            .background_style(BACKGROUND.mix(0.85))
            .border_style(GRID)
            .draw()?;
    }
    if data_bounds.is_none() {
        let centre = ((x.start + x.end) / 2.0, (y.start + y.end) / 2.0);
        let style = font(2 * LABEL_SIZE)
            .color(&MUTED)
            .pos(Pos::new(HPos::Center, VPos::Center));
        chart
            .plotting_area()
            .draw(&Text::new("no data", centre, style))?;
    }
    Ok(())
}

/// The legend text counts only the runs that have data, since only those make up the band.
fn legend_text(curve: &Curve, drawn: &Prepared) -> String {
    match curve {
        _ if drawn.line.is_empty() => format!("{} - no data", curve.label()),
        Curve::Single(series) => series.label.clone(),
        Curve::Group { label, runs } => {
            let with_data = runs
                .iter()
                .filter(|run| {
                    run.points
                        .iter()
                        .any(|(x, y)| x.is_finite() && y.is_finite())
                })
                .count();
            let plural = if with_data == 1 { "" } else { "s" };
            format!("{label} ({with_data} run{plural})")
        }
    }
}

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The corner of the plot where the legend box covers the fewest points of the drawn lines and
/// band edges (sampled every few pixels), so it hides as little data as it can; on a tie the
/// upper left, where rising learning curves leave room.
fn legend_corner(chart: &Chart, curves: &[Curve], prepared: &[Prepared]) -> SeriesLabelPosition {
    let area = chart.plotting_area();
    let (columns, rows) = area.get_pixel_range();
    let label_font = font(LABEL_SIZE);
    let text_width = curves
        .iter()
        .zip(prepared)
        .filter_map(|(curve, drawn)| {
            area.estimate_text_size(&legend_text(curve, drawn), &label_font.clone().into())
                .ok()
        })
        .map(|(w, _)| w as i32)
        .max()
        .unwrap_or(0);
    let margin = LEGEND_MARGIN as i32;
    let width = text_width + SWATCH_ROOM as i32 + 2 * margin;
    let height = (curves.len() as f64 * f64::from(LABEL_SIZE) * 1.25).ceil() as i32 + 2 * margin;
    let (left, top) = (columns.start + LEGEND_OFFSET, rows.start + LEGEND_OFFSET);
    let (right, bottom) = (
        columns.end - LEGEND_OFFSET - width,
        rows.end - LEGEND_OFFSET - height,
    );

    let mut samples = Vec::new();
    let polylines = prepared.iter().flat_map(|drawn| {
        [
            drawn.line.clone(),
            drawn.band.iter().map(|&(x, lo, _)| (x, lo)).collect(),
            drawn.band.iter().map(|&(x, _, hi)| (x, hi)).collect(),
        ]
    });
    for polyline in polylines {
        let pixels: Vec<(i32, i32)> = polyline.iter().map(|p| chart.backend_coord(p)).collect();
        samples.extend(pixels.first().copied());
        for pair in pixels.windows(2) {
            let ((x0, y0), (x1, y1)) = (pair[0], pair[1]);
            let steps = ((x1 - x0).abs().max((y1 - y0).abs()) / 3).max(1);
            samples.extend(
                (1..=steps).map(|i| (x0 + (x1 - x0) * i / steps, y0 + (y1 - y0) * i / steps)),
            );
        }
    }
    let covered = |(x, y): (i32, i32)| {
        samples
            .iter()
            .filter(|&&(sx, sy)| sx >= x && sx <= x + width && sy >= y && sy <= y + height)
            .count()
    };
    [
        (SeriesLabelPosition::UpperLeft, (left, top)),
        (SeriesLabelPosition::UpperRight, (right, top)),
        (SeriesLabelPosition::LowerRight, (right, bottom)),
        (SeriesLabelPosition::LowerLeft, (left, bottom)),
    ]
    .into_iter()
    .min_by_key(|&(_, corner)| covered(corner))
    .map(|(position, _)| position)
    .expect("four corners")
}
