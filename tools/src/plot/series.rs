//! One metric of a run's metrics lines against its env steps, as a [`Series`].

use protocol::metrics::Metrics;
use serde_json::Value;

use super::Series;
use crate::Error;

/// `(env_steps, metric(line))` of every line where the metric has a finite value, sorted by
/// env steps (stably, keeping file order among equal steps). A metric that is logged only now
/// and then (`None` in the other lines) gives the points it has.
pub fn series(lines: &[Metrics], label: &str, metric: impl Fn(&Metrics) -> Option<f64>) -> Series {
    let mut points: Vec<(f64, f64)> = lines
        .iter()
        .filter_map(|line| Some((line.env_steps as f64, metric(line)?)))
        .filter(|(_, y)| y.is_finite())
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    Series {
        label: label.to_string(),
        points,
    }
}

/// The metric a user names on the command line (a field of [`Metrics`] as it is written to
/// metrics.jsonl), as a function for [`series`]. Numbers are taken as they are, `null` and
/// non-numbers give no point. A name that is not a field is an error listing the fields.
pub fn named_metric(name: &str) -> Result<impl Fn(&Metrics) -> Option<f64>, Error> {
    let Value::Object(fields) = to_value(&Metrics::default()) else {
        unreachable!("Metrics is a struct and serialises to a JSON object")
    };
    if !fields.contains_key(name) {
        let known: Vec<&str> = fields.keys().map(String::as_str).collect();
        return Err(Error::UnknownMetric {
            name: name.to_string(),
            known: known.join(", "),
        });
    }
    let name = name.to_string();
    Ok(move |line: &Metrics| to_value(line).get(&name)?.as_f64())
}

fn to_value(line: &Metrics) -> Value {
    serde_json::to_value(line).expect("Metrics serialises to JSON")
}
