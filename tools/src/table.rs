//! The Markdown tables `dtsil-plot` prints from runs' `summary.json` files: [`methods`], one
//! row per labelled set of runs (a comparison of methods), and [`headline`], the README's
//! results, one row per domain as a manifest of committed runs names them, so the README's
//! figures are made from the data beside them rather than typed.

use crate::Error;
use crate::plot::expand_glob;
use serde::Deserialize;
use serde_json::Value;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The summaries of `files`, each parsed as JSON.
pub fn read_summaries(files: &[PathBuf]) -> Result<Vec<Value>, Error> {
    files
        .iter()
        .map(|file| {
            let text = std::fs::read_to_string(file).map_err(|source| Error::Read {
                path: file.clone(),
                source,
            })?;
            serde_json::from_str(&text).map_err(|source| Error::Summary {
                path: file.clone(),
                source,
            })
        })
        .collect()
}

pub fn mean(v: &mut [f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// "centre (min–max)" of the values shown by `show`, "-" without any.
fn spread_with(values: &[f64], centre: fn(&mut [f64]) -> f64, show: fn(f64) -> String) -> String {
    if values.is_empty() {
        return "-".into();
    }
    let mut v = values.to_vec();
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
    let c = centre(&mut v);
    if v.len() == 1 {
        show(c)
    } else {
        format!("{} ({}–{})", show(c), show(lo), show(hi))
    }
}

/// A number as the tables show it: whole from 1,000 on or when it has no fraction, else with
/// two decimals.
fn number(x: f64) -> String {
    if x.abs() >= 1000.0 || x.fract() == 0.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.2}")
    }
}

/// "centre (min–max)" of the values, "-" without any.
pub fn spread(values: &[f64], centre: fn(&mut [f64]) -> f64) -> String {
    spread_with(values, centre, number)
}

/// A whole number with thousands separated: 11,600.
fn thousands(x: f64) -> String {
    let digits = format!("{:.0}", x.abs());
    let mut out = String::new();
    for (i, d) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(d);
    }
    if x < 0.0 { format!("-{out}") } else { out }
}

/// A goal return: 11,600, or 0.1.
fn goal(x: f64) -> String {
    if x.fract() == 0.0 {
        thousands(x)
    } else {
        number(x)
    }
}

/// Env steps as a reader takes them in: 188k, 37.6M.
fn env_steps(x: f64) -> String {
    if x >= 1e6 {
        format!("{:.1}M", x / 1e6)
    } else if x >= 1e3 {
        format!("{:.0}k", x / 1e3)
    } else {
        format!("{x:.0}")
    }
}

/// Seconds as a reader takes them in: 45 s, 12 min, 1 h 05 min.
fn duration(s: f64) -> String {
    let s = s.round() as u64;
    match s {
        0..120 => format!("{s} s"),
        120..3600 => format!("{} min", (s + 30) / 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600 + 30) / 60),
    }
}

/// Each summary's `field`, where it has one.
fn field(summaries: &[Value], name: &str) -> Vec<f64> {
    summaries.iter().filter_map(|s| s[name].as_f64()).collect()
}

/// When a run's best return first reached a goal: env steps and wall seconds.
struct Reached {
    steps: Option<f64>,
    wall_s: Option<f64>,
}

/// The runs whose best return reached `goal`, with when it first did. A run whose final
/// best is the goal has it in its summary (`steps_to_best`, `wall_s_to_best`); one that went
/// past the goal (a first success, then better ones) has it in its metrics.jsonl beside its
/// summary: the first update whose `best_return` is at least the goal.
fn reaching(files: &[PathBuf], summaries: &[Value], goal: f64) -> Vec<Reached> {
    files
        .iter()
        .zip(summaries)
        .filter_map(|(file, s)| {
            let best = s["best_return"].as_f64().filter(|&b| b >= goal)?;
            let from_summary = Reached {
                steps: s["steps_to_best"].as_f64(),
                wall_s: s["wall_s_to_best"].as_f64(),
            };
            if best == goal {
                return Some(from_summary);
            }
            let metrics = file.with_file_name(protocol::run_folder::METRICS_FILE);
            let first = protocol::metrics::read_metrics(&metrics)
                .ok()
                .and_then(|lines| {
                    lines
                        .into_iter()
                        .find(|m| m.best_return.is_some_and(|b| b >= goal))
                })
                .map(|m| Reached {
                    steps: Some(m.env_steps as f64),
                    wall_s: Some(m.wall_s),
                });
            Some(first.unwrap_or(from_summary))
        })
        .collect()
}

/// `dtsil-plot table`: per labelled set of runs, its runs, best return, average return of the
/// last 40 episodes and distinct embeddings at the end (mean, min–max), and the runs that
/// reached `optimum` with the env steps they took to it (median, min–max).
pub fn methods(optimum: f64, groups: &[(String, Vec<PathBuf>)]) -> Result<String, Error> {
    let mut out = format!(
        "| method | runs | best return | avg return (last 40) | distinct embeddings | reached {optimum} | env steps to it |\n|---|---|---|---|---|---|---|\n"
    );
    for (label, files) in groups {
        let summaries = read_summaries(files)?;
        let reached = reaching(files, &summaries, optimum);
        let steps: Vec<f64> = reached.iter().filter_map(|r| r.steps).collect();
        writeln!(
            out,
            "| {label} | {} | {} | {} | {} | {}/{} | {} |",
            summaries.len(),
            spread(&field(&summaries, "best_return"), mean),
            spread(&field(&summaries, "avg_return_last40"), mean),
            spread(&field(&summaries, "distinct_embeddings"), mean),
            reached.len(),
            summaries.len(),
            spread(&steps, median),
        )
        .expect("a String takes writes");
    }
    Ok(out)
}

/// The README's results: `docs/results/headline.toml`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    row: Vec<HeadlineRow>,
}

/// One domain's row; paths are relative to the repository's root.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HeadlineRow {
    /// The domain's name, linked to `results` (a link into docs/results.md).
    domain: String,
    results: String,
    /// What the paper reports for DTSIL on it.
    paper: String,
    /// A run reaches the row's goal when its best return is at least `goal`.
    goal: f64,
    /// The experiment's config.
    config: String,
    /// The committed runs' summary.json files (a glob).
    runs: String,
    /// The folder that holds them, each run's metrics.jsonl beside its summary.
    data: String,
}

/// `dtsil-plot headline`: the README's results table from the manifest at `manifest`, with
/// every path in it taken from `root`. A row's runs must exist: a row without data is an
/// error, not an empty cell.
pub fn headline(manifest: &Path, root: &Path) -> Result<String, Error> {
    let text = std::fs::read_to_string(manifest).map_err(|source| Error::Read {
        path: manifest.to_owned(),
        source,
    })?;
    let manifest_error = |message: String| Error::Manifest {
        path: manifest.to_owned(),
        message,
    };
    let rows: Manifest = toml::from_str(&text).map_err(|e| manifest_error(e.message().into()))?;
    let mut out = String::from(
        "| domain | the paper (DTSIL) | dtsil-rs: runs reaching the goal | env steps to it, median (min–max) | wall time to it, median | config | data |\n|---|---|---|---|---|---|---|\n",
    );
    for row in &rows.row {
        for (what, path) in [("config", &row.config), ("data", &row.data)] {
            if !root.join(path).exists() {
                return Err(manifest_error(format!(
                    "{}: its {what} {path} does not exist",
                    row.domain
                )));
            }
        }
        let pattern = root.join(&row.runs).to_string_lossy().into_owned();
        let files = expand_glob(&pattern)?;
        let summaries = read_summaries(&files)?;
        let reached = reaching(&files, &summaries, row.goal);
        let steps: Vec<f64> = reached.iter().filter_map(|r| r.steps).collect();
        let wall: Vec<f64> = reached.iter().filter_map(|r| r.wall_s).collect();
        writeln!(
            out,
            "| [{}]({}) | {} | {} of {} reach {} | {} | {} | [{}]({}) | [{} run{}]({}) |",
            row.domain,
            row.results,
            row.paper,
            reached.len(),
            summaries.len(),
            goal(row.goal),
            spread_with(&steps, median, env_steps),
            spread_with(&wall, median, duration),
            Path::new(&row.config)
                .file_name()
                .map_or(row.config.clone(), |n| n.to_string_lossy().into_owned()),
            row.config,
            summaries.len(),
            if summaries.len() == 1 { "" } else { "s" },
            row.data,
        )
        .expect("a String takes writes");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dtsil-table-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn summary(dir: &Path, name: &str, best: f64, steps: u64, wall: f64) {
        let run = dir.join("runs").join(name);
        std::fs::create_dir_all(&run).unwrap();
        let value = serde_json::json!({
            "best_return": best, "steps_to_best": steps, "wall_s_to_best": wall,
            "avg_return_last40": 1.5, "distinct_embeddings": 10,
        });
        std::fs::write(run.join("summary.json"), value.to_string()).unwrap();
    }

    const MANIFEST: &str = r#"
[[row]]
domain = "Key-Door-Treasure"
results = "docs/results.md#key-door-treasure"
paper = "8 at about 3M env steps"
goal = 8
config = "c.toml"
runs = "runs/s*/summary.json"
data = "runs"
"#;

    #[test]
    fn a_run_past_its_goal_reached_it_at_its_first_metrics_line_there() {
        let dir = scratch("first");
        summary(&dir, "s0", 0.9, 5_000, 50.0);
        summary(&dir, "s1", 0.1, 7_000, 70.0);
        let lines: String = [(1_000, 0.0, 10.0), (2_000, 0.4, 20.0), (5_000, 0.9, 50.0)]
            .iter()
            .map(|&(steps, best, wall)| {
                let m = protocol::metrics::Metrics {
                    env_steps: steps,
                    best_return: Some(best),
                    wall_s: wall,
                    ..Default::default()
                };
                serde_json::to_string(&m).unwrap() + "\n"
            })
            .collect();
        std::fs::write(dir.join("runs/s0/metrics.jsonl"), lines).unwrap();
        let files: Vec<PathBuf> = ["s0", "s1"]
            .iter()
            .map(|r| dir.join("runs").join(r).join("summary.json"))
            .collect();
        let table = methods(0.1, &[("DTSIL".into(), files)]).unwrap();
        // s0 went past 0.1 at 2,000 env steps; s1's best is 0.1, at its steps_to_best.
        let row = table.lines().nth(2).unwrap();
        assert!(row.ends_with("| 2/2 | 4500 (2000–7000) |"), "{row}");
        assert_eq!(goal(0.1), "0.10");
        assert_eq!(goal(11_600.0), "11,600");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_headline_row_counts_the_runs_at_the_goal_and_their_median() {
        let dir = scratch("headline");
        std::fs::write(dir.join("c.toml"), "").unwrap();
        summary(&dir, "s0", 8.0, 100_000, 30.0);
        summary(&dir, "s1", 8.0, 300_000, 90.0);
        summary(&dir, "s2", 7.0, 50_000, 10.0);
        std::fs::write(dir.join("headline.toml"), MANIFEST).unwrap();
        let table = headline(&dir.join("headline.toml"), &dir).unwrap();
        let row = table.lines().nth(2).unwrap();
        assert_eq!(
            row,
            "| [Key-Door-Treasure](docs/results.md#key-door-treasure) | 8 at about 3M env steps | 2 of 3 reach 8 | 200k (100k–300k) | 60 s (30 s–90 s) | [c.toml](c.toml) | [3 runs](runs) |"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_row_without_its_runs_or_config_is_an_error_naming_it() {
        let dir = scratch("missing");
        std::fs::write(dir.join("headline.toml"), MANIFEST).unwrap();
        let error = headline(&dir.join("headline.toml"), &dir)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("Key-Door-Treasure: its config c.toml does not exist"),
            "{error}"
        );
        std::fs::write(dir.join("c.toml"), "").unwrap();
        std::fs::create_dir_all(dir.join("runs")).unwrap();
        let error = headline(&dir.join("headline.toml"), &dir)
            .unwrap_err()
            .to_string();
        assert!(error.starts_with("no files match"), "{error}");
        std::fs::write(dir.join("headline.toml"), "[[row]]\ndomain = 3\n").unwrap();
        let error = headline(&dir.join("headline.toml"), &dir)
            .unwrap_err()
            .to_string();
        assert!(error.contains("headline.toml"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn durations_and_env_steps_read_as_people_write_them() {
        assert_eq!(duration(45.2), "45 s");
        assert_eq!(duration(725.0), "12 min");
        assert_eq!(duration(3_657.0), "1 h 01 min");
        assert_eq!(env_steps(187_933.0), "188k");
        assert_eq!(env_steps(37_630_000.0), "37.6M");
        assert_eq!(thousands(11_600.0), "11,600");
        assert_eq!(thousands(8.0), "8");
        assert_eq!(thousands(1_234_567.0), "1,234,567");
    }
}
