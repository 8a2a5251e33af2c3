//! Learning-curve plots in the style of the paper's Fig. 4, drawn with `plotters` to PNG.
//!
//! A figure is a grid of [`Panel`]s; each panel holds [`Curve`]s that are either one run's
//! [`Series`] or a group of runs (several seeds of one algorithm). A group is drawn as its mean
//! curve over a light min–max band of the same hue, so the spread between seeds stays visible
//! the way the paper shows it. Text is set in DejaVu Sans, embedded in the binary, so the output
//! does not depend on the fonts (or fontconfig) of the machine.
//!
//! Series come from the learner's metrics files, read with
//! [`protocol::metrics::read_metrics`] and turned into points with [`series`] (a metric known
//! at compile time) or [`named_metric`] (a metric the user names).

mod panel;
mod patterns;
mod render;
mod resample;
mod series;

pub use panel::{BAND_ALPHA, X_LABEL, curve_colour};
pub use patterns::expand_glob;
pub use render::{PANEL_HEIGHT, PANEL_WIDTH, TITLE_HEIGHT, render, save_png};
pub use resample::{GRID_POINTS, GroupPoint, resample_group};
pub use series::{named_metric, series};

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
