//! Learning-curve plots in the style of the paper's Fig. 4, rendered straight to PNG.
//!
//! A figure is a grid of [`Panel`]s; each panel holds [`Curve`]s that are either one run's
//! [`Series`] or a group of runs (several seeds of one algorithm). A group is drawn as its mean
//! curve in a dark colour over a light min–max band of the same hue, so the spread between seeds
//! stays visible the way the paper shows it. Text comes from an embedded 8×8 bitmap font, so the
//! output does not depend on the fonts installed on the machine.
//!
//! Metrics come from JSON-lines files (one object per line) read with [`read_metrics`] and turned
//! into series with [`series`].

mod canvas;
mod font;
mod glob;
mod legend;
mod metrics;
mod palette;
mod panel;
mod render;
mod resample;
mod ticks;

pub use glob::expand_glob;
pub use metrics::{read_metrics, series};
pub use palette::{BAND_ALPHA, band_colour, curve_colour};
pub use panel::X_LABEL;
pub use render::{PANEL_HEIGHT, PANEL_WIDTH, TITLE_HEIGHT, render, save_png};
pub use resample::{GRID_POINTS, GroupPoint, resample_group};
pub use ticks::{format_tick, nice_step, nice_ticks};

/// One labelled sequence of `(x, y)` points, e.g. one run's metric against environment steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Name shown in the legend.
    pub label: String,
    /// Points in increasing x order ([`series`] sorts them; [`resample_group`] sorts its own copy).
    pub points: Vec<(f64, f64)>,
}

/// What a panel draws under one legend entry.
#[derive(Debug, Clone, PartialEq)]
pub enum Curve {
    /// A single run, drawn as a line through its points.
    Single(Series),
    /// Several runs of one configuration (e.g. seeds), drawn as the mean over the runs with a
    /// min–max band, both computed on a common x grid by [`resample_group`].
    Group {
        /// Name shown in the legend (the run count is appended).
        label: String,
        /// The member runs; their own labels are not shown.
        runs: Vec<Series>,
    },
}

impl Curve {
    /// The legend label.
    pub fn label(&self) -> &str {
        match self {
            Curve::Single(series) => &series.label,
            Curve::Group { label, .. } => label,
        }
    }
}

/// One plot of a figure: a title, a y-axis label and its curves. The x axis is always
/// [`X_LABEL`], since every learning curve here is plotted against environment steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Shown above the plot.
    pub title: String,
    /// Shown vertically along the y axis.
    pub y_label: String,
    /// Drawn in order, each in the next palette colour.
    pub curves: Vec<Curve>,
}
