//! Mean / min / max of a group of runs on a common x grid.
//!
//! Runs of different seeds log at different environment steps, so their points cannot be
//! averaged directly. Each run is read as a step function ("the last value logged so far"),
//! which is what a metric like "average return of the last 40 episodes" means between two log
//! lines, and sampled on an evenly spaced grid over the union of the runs' x ranges. A run only
//! contributes inside its own range (from its first to its last point): carrying a finished or
//! not-yet-started run along would invent data. Grid points no run covers are left out.

use super::Series;

/// Grid size used when a panel draws a group.
pub const GRID_POINTS: usize = 200;

/// The statistics of a group at one grid x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupPoint {
    /// Grid position.
    pub x: f64,
    /// Mean over the runs covering `x`.
    pub mean: f64,
    /// Smallest value among those runs.
    pub min: f64,
    /// Largest value among those runs.
    pub max: f64,
    /// How many runs cover `x`.
    pub runs: usize,
}

/// Resamples `runs` onto `grid_points` evenly spaced x values from the smallest to the largest
/// x of any run (a single grid point when they coincide) and returns the statistics at each grid
/// x covered by at least one run. Non-finite points and empty runs are ignored; no points at all
/// gives an empty result.
pub fn resample_group(runs: &[Series], grid_points: usize) -> Vec<GroupPoint> {
    let sorted: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|run| {
            let mut points: Vec<(f64, f64)> = run
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            points
        })
        .filter(|points| !points.is_empty())
        .collect();
    let Some(lo) = sorted.iter().map(|p| p[0].0).min_by(f64::total_cmp) else {
        return Vec::new();
    };
    let hi = sorted
        .iter()
        .map(|p| p[p.len() - 1].0)
        .max_by(f64::total_cmp)
        .unwrap_or(lo);
    let grid_points = if hi > lo { grid_points.max(2) } else { 1 };

    (0..grid_points)
        .filter_map(|i| {
            let x = if i + 1 == grid_points {
                hi
            } else {
                lo + (hi - lo) * i as f64 / (grid_points - 1) as f64
            };
            let values: Vec<f64> = sorted.iter().filter_map(|p| value_at(p, x)).collect();
            if values.is_empty() {
                return None;
            }
            let n = values.len();
            Some(GroupPoint {
                x,
                mean: values.iter().sum::<f64>() / n as f64,
                min: values.iter().copied().fold(f64::INFINITY, f64::min),
                max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                runs: n,
            })
        })
        .collect()
}

/// The last value logged at or before `x`, if `x` lies within the run's range.
fn value_at(points: &[(f64, f64)], x: f64) -> Option<f64> {
    if x > points[points.len() - 1].0 {
        return None;
    }
    let logged = points.partition_point(|p| p.0 <= x);
    logged.checked_sub(1).map(|i| points[i].1)
}
