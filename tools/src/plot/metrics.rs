//! Reading metrics JSON-lines files and extracting one field against another as a [`Series`].

use std::fs;
use std::path::Path;

use serde_json::Value;

use super::Series;

/// Reads a JSON-lines metrics file: one JSON value per line, blank lines ignored.
///
/// A line that is not valid JSON is an error naming the file and the 1-based line number —
/// except an unterminated last line, which is skipped: the learner appends to the file while it
/// trains, so a plot of a live run may catch a line half-written.
pub fn read_metrics(path: impl AsRef<Path>) -> Result<Vec<Value>, String> {
    let path = path.as_ref();
    let text =
        fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let unterminated_last = !text.is_empty() && !text.ends_with('\n');
    let line_count = text.lines().count();
    let mut rows = Vec::new();
    for (index, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        match serde_json::from_str(line) {
            Ok(value) => rows.push(value),
            Err(_) if unterminated_last && index + 1 == line_count => {}
            Err(e) => {
                return Err(format!(
                    "{}:{}: invalid JSON: {e}",
                    path.display(),
                    index + 1
                ));
            }
        }
    }
    Ok(rows)
}

/// Collects `(row[x_field], row[y_field])` from every row where both are finite numbers.
///
/// Rows without the x field, and rows whose y is missing, null or not a number, are skipped, so
/// files mixing several kinds of records (or metrics that are logged only now and then) work
/// as-is. The points are sorted by x (stably, keeping file order among equal x).
pub fn series(rows: &[Value], x_field: &str, y_field: &str, label: &str) -> Series {
    let number = |row: &Value, field: &str| {
        row.get(field)
            .and_then(Value::as_f64)
            .filter(|v| v.is_finite())
    };
    let mut points: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|row| Some((number(row, x_field)?, number(row, y_field)?)))
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    Series {
        label: label.to_string(),
        points,
    }
}
