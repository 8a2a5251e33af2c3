//! Metrics as JSON lines: one object per update, appended to `metrics.jsonl` in the run
//! folder (flushed per line, so a crash loses at most the line being written).

use serde_json::Value;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::Path;

pub struct MetricsLog {
    out: BufWriter<File>,
}

impl MetricsLog {
    /// Opens `path` for appending (a resumed run continues its file). A last line that a
    /// killed learner left half-written is cut, so every line stays one JSON object.
    pub fn open(path: &Path) -> Result<Self, String> {
        let error = |e: std::io::Error| format!("cannot open metrics file {}: {e}", path.display());
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(error)?;
        let text = std::fs::read(path).map_err(error)?;
        let whole = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        if whole < text.len() {
            tracing::warn!(
                "{}: cut a half-written last line ({} bytes)",
                path.display(),
                text.len() - whole
            );
            file.set_len(whole as u64).map_err(error)?;
        }
        Ok(Self {
            out: BufWriter::new(file),
        })
    }

    pub fn write(&mut self, line: &Value) -> Result<(), String> {
        writeln!(self.out, "{line}")
            .and_then(|_| self.out.flush())
            .map_err(|e| format!("cannot write metrics: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_half_written_last_line_is_cut_before_appending() {
        let dir = std::env::temp_dir().join(format!("dtsil-metrics-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.jsonl");
        std::fs::write(&path, "{\"updates\":1}\n{\"upda").unwrap();
        let mut log = MetricsLog::open(&path).unwrap();
        log.write(&json!({"updates": 2})).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "{\"updates\":1}\n{\"updates\":2}\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
