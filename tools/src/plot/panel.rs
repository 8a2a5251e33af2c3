//! Drawing one panel: title, legend, grid, curves, frame, ticks and axis labels.

use super::canvas::{Canvas, Rect};
use super::font::{GLYPH, draw_text, draw_text_up, text_width};
use super::legend::{Entry, draw_legend};
use super::palette::{BAND_ALPHA, FRAME, GRID, MUTED, TEXT, band_colour, curve_colour};
use super::resample::{GRID_POINTS, resample_group};
use super::ticks::{format_tick, nice_step, nice_ticks};
use super::{Curve, Panel};

/// Label of the x axis of every panel.
pub const X_LABEL: &str = "environment steps";

const LINE_WIDTH: f64 = 2.0;
/// Gap between the frame and the data range, so a curve lying on an axis limit (a return of 0
/// at the start, a success ratio of 1) is not hidden under the frame.
const INSET: f64 = 6.0;
const TICK_LENGTH: i64 = 5;
const X_TICK_TARGET: usize = 6;
const Y_TICK_TARGET: usize = 5;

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

/// Ticks of one axis and the value range the axis spans.
struct Axis {
    lo: f64,
    hi: f64,
    step: f64,
    ticks: Vec<f64>,
}

impl Axis {
    /// The x axis spans the data, as learning curves run from the first to the last logged
    /// step, except that it starts at 0 when the data starts close to it: the first log line
    /// comes some steps into training, and panels of one run then share the origin.
    fn x(lo: f64, hi: f64) -> Axis {
        let lo = if lo > 0.0 && lo <= 0.1 * hi { 0.0 } else { lo };
        let (lo, hi) = widen(lo, hi);
        let step = nice_step(hi - lo, X_TICK_TARGET);
        Axis {
            lo,
            hi,
            step,
            ticks: nice_ticks(lo, hi, step),
        }
    }

    /// The y axis is extended to the enclosing ticks, so its ends are labelled.
    fn y(lo: f64, hi: f64) -> Axis {
        let (lo, hi) = widen(lo, hi);
        let step = nice_step(hi - lo, Y_TICK_TARGET);
        let (lo, hi) = ((lo / step).floor() * step, (hi / step).ceil() * step);
        Axis {
            lo,
            hi,
            step,
            ticks: nice_ticks(lo, hi, step),
        }
    }

    fn fraction(&self, value: f64) -> f64 {
        (value - self.lo) / (self.hi - self.lo)
    }

    fn labels(&self) -> Vec<String> {
        self.ticks
            .iter()
            .map(|&t| format_tick(t, self.step))
            .collect()
    }
}

/// Gives a zero-width range some extent so it can be mapped onto pixels.
fn widen(lo: f64, hi: f64) -> (f64, f64) {
    if hi > lo {
        return (lo, hi);
    }
    let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
    (lo - pad, hi + pad)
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

/// Draws `panel` inside `area`.
pub(crate) fn draw_panel(canvas: &mut Canvas, panel: &Panel, area: Rect) {
    let prepared: Vec<Prepared> = panel.curves.iter().map(prepare).collect();
    let data_bounds = bounds(&prepared);
    let ((x_lo, x_hi), (y_lo, y_hi)) = data_bounds.unwrap_or(((0.0, 1.0), (0.0, 1.0)));
    let x_axis = Axis::x(x_lo, x_hi);
    let y_axis = Axis::y(y_lo, y_hi);
    let y_labels = y_axis.labels();

    let title_scale = if text_width(&panel.title, 2) <= area.w - 24 {
        2
    } else {
        1
    };
    let title_x = area.x + (area.w - text_width(&panel.title, title_scale)) / 2;
    draw_text(
        canvas,
        title_x,
        area.y + 12,
        &panel.title,
        title_scale,
        TEXT,
    );

    let label_width = y_labels.iter().map(|l| text_width(l, 1)).max().unwrap_or(0);
    let y_label_x = area.x + 14;
    let left = y_label_x + GLYPH + 12 + label_width + TICK_LENGTH + 4;
    let right = area.right() - 26;

    let entries: Vec<Entry> = panel
        .curves
        .iter()
        .zip(&prepared)
        .enumerate()
        .map(|(index, (curve, drawn))| legend_entry(index, curve, drawn))
        .collect();
    let legend_top = area.y + 40;
    let legend_height = draw_legend(canvas, &entries, left, legend_top, right - left);
    let top = legend_top + legend_height + 6;
    let bottom = area.bottom() - 48;
    let plot = Rect {
        x: left,
        y: top,
        w: right - left,
        h: bottom - top,
    };

    let map_x = |v: f64| plot.x as f64 + INSET + x_axis.fraction(v) * (plot.w as f64 - 2.0 * INSET);
    let map_y =
        |v: f64| plot.bottom() as f64 - INSET - y_axis.fraction(v) * (plot.h as f64 - 2.0 * INSET);

    for &t in &x_axis.ticks {
        let column = map_x(t).floor() as i64;
        canvas.fill_rect(vertical(column, plot.y, plot.h), GRID);
    }
    for &t in &y_axis.ticks {
        let row = map_y(t).floor() as i64;
        canvas.fill_rect(horizontal(plot.x, row, plot.w), GRID);
    }

    canvas.set_clip(Some(Rect {
        x: plot.x + 1,
        y: plot.y + 1,
        w: plot.w - 2,
        h: plot.h - 2,
    }));
    // Every band goes under every line, so no group's spread hides another group's mean.
    for (index, drawn) in prepared.iter().enumerate() {
        let edges: Vec<(f64, f64, f64)> = drawn
            .band
            .iter()
            .map(|&(x, lo, hi)| (map_x(x), map_y(lo), map_y(hi)))
            .collect();
        canvas.fill_between(&edges, curve_colour(index), BAND_ALPHA);
    }
    for (index, drawn) in prepared.iter().enumerate() {
        let line: Vec<(f64, f64)> = drawn
            .line
            .iter()
            .map(|&(x, y)| (map_x(x), map_y(y)))
            .collect();
        canvas.stroke(&line, LINE_WIDTH, curve_colour(index));
    }
    canvas.set_clip(None);

    draw_frame(canvas, plot);
    for (&t, label) in x_axis.ticks.iter().zip(x_axis.labels()) {
        let column = map_x(t).floor() as i64;
        canvas.fill_rect(vertical(column, plot.bottom(), TICK_LENGTH), FRAME);
        let x = (column - text_width(&label, 1) / 2)
            .clamp(area.x, area.right() - text_width(&label, 1));
        draw_text(canvas, x, plot.bottom() + TICK_LENGTH + 4, &label, 1, MUTED);
    }
    for (&t, label) in y_axis.ticks.iter().zip(&y_labels) {
        let row = map_y(t).floor() as i64;
        canvas.fill_rect(horizontal(plot.x - TICK_LENGTH, row, TICK_LENGTH), FRAME);
        let x = plot.x - TICK_LENGTH - 4 - text_width(label, 1);
        draw_text(canvas, x, row - GLYPH / 2 + 1, label, 1, MUTED);
    }

    let x_label_x = plot.x + (plot.w - text_width(X_LABEL, 1)) / 2;
    draw_text(
        canvas,
        x_label_x,
        plot.bottom() + TICK_LENGTH + 22,
        X_LABEL,
        1,
        TEXT,
    );
    let y_label_bottom = plot.y + (plot.h + text_width(&panel.y_label, 1)) / 2;
    draw_text_up(canvas, y_label_x, y_label_bottom, &panel.y_label, 1, TEXT);

    if data_bounds.is_none() {
        let note = "no data";
        let x = plot.x + (plot.w - text_width(note, 2)) / 2;
        draw_text(canvas, x, plot.y + (plot.h - 2 * GLYPH) / 2, note, 2, MUTED);
    }
}

/// The legend text counts only the runs that have data, since only those make up the band.
fn legend_entry(index: usize, curve: &Curve, drawn: &Prepared) -> Entry {
    let text = match curve {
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
    };
    Entry {
        text,
        colour: curve_colour(index),
        band: matches!(curve, Curve::Group { .. }).then(|| band_colour(index)),
    }
}

fn draw_frame(canvas: &mut Canvas, plot: Rect) {
    canvas.fill_rect(horizontal(plot.x, plot.y, plot.w), FRAME);
    canvas.fill_rect(horizontal(plot.x, plot.bottom() - 1, plot.w), FRAME);
    canvas.fill_rect(vertical(plot.x, plot.y, plot.h), FRAME);
    canvas.fill_rect(vertical(plot.right() - 1, plot.y, plot.h), FRAME);
}

fn vertical(x: i64, y: i64, h: i64) -> Rect {
    Rect { x, y, w: 1, h }
}

fn horizontal(x: i64, y: i64, w: i64) -> Rect {
    Rect { x, y, w, h: 1 }
}
