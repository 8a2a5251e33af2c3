//! `dtsil-plot`: PNG learning curves from the learner's metrics JSON-lines files.
//!
//! `curves` draws the four panels of the paper's Fig. 4 for one run; `compare` draws one figure
//! per metric with one mean-and-band curve per labelled set of runs; `table` prints their final
//! numbers as Markdown; `coverage` draws the buffer pictures of Fig. 5 for one run.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use serde_json::Value;
use tools::plot::{self, Curve, Panel, Series};

/// The x field of every plot.
const X_FIELD: &str = "env_steps";

/// The panels of Fig. 4: field, panel title, y-axis label.
const FIG4_PANELS: [(&str, &str, &str); 4] = [
    (
        "avg_return_last40",
        "Average reward (last 40 episodes)",
        "reward",
    ),
    ("best_return", "Best episode reward", "reward"),
    (
        "distinct_embeddings",
        "Distinct state embeddings",
        "embeddings",
    ),
    (
        "imitation_success_last40",
        "Imitation success ratio (last 40)",
        "success ratio",
    ),
];

#[derive(Parser)]
#[command(
    name = "dtsil-plot",
    about = "Plot DTSIL learning curves (as in Fig. 4 of the paper) from metrics JSON-lines files",
    long_about = None
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Draw the four Fig. 4 panels of one run.
    ///
    /// Average return of the last 40 episodes, best return, distinct embeddings and imitation
    /// success ratio of the last 40 episodes, against env_steps, in one PNG.
    Curves {
        /// PNG file to write.
        #[arg(long)]
        out: PathBuf,
        /// Figure title [default: the metrics file's path].
        #[arg(long)]
        title: Option<String>,
        /// The run's metrics file (JSON lines).
        metrics: PathBuf,
    },
    /// Compare sets of runs, one PNG per metric.
    ///
    /// Writes OUT_DIR/FIELD.png for each metric with, per LABEL, the mean over its runs as a
    /// dark line and their min-max range as a light band.
    Compare {
        /// Directory for the PNGs (created if missing).
        #[arg(long)]
        out_dir: PathBuf,
        /// Metric field(s) to plot, comma-separated or repeated.
        #[arg(long, value_delimiter = ',', required = true)]
        metric: Vec<String>,
        /// LABEL=FILES: a label and its runs' metrics files, comma-separated; `*` and `?` are
        /// expanded (quote them to leave it to dtsil-plot). A label may be given several times.
        #[arg(required = true, value_name = "LABEL=GLOB_OR_FILES")]
        runs: Vec<String>,
    },
    /// A Markdown table of final numbers per labelled set of runs, from their summary.json.
    ///
    /// One row per LABEL: runs, best return, average return of the last 40 episodes and
    /// distinct embeddings at the end (mean, min–max), runs that reached the optimum and the
    /// env steps they took to it (median, min–max).
    Table {
        /// The optimum return (e.g. 8 on Key-Door-Treasure, 11600 on Toy Montezuma).
        #[arg(long)]
        optimum: f64,
        /// LABEL=FILES: a label and its runs' summary.json files, as for `compare`.
        #[arg(required = true, value_name = "LABEL=GLOB_OR_FILES")]
        runs: Vec<String>,
    },
    /// The cells the buffer's trajectories visit at points of a run (Fig. 5), one PNG each.
    ///
    /// Rebuilds the buffer from the run's episode log and writes
    /// OUT_DIR/coverage-STEPS.png for every point.
    Coverage {
        /// Directory for the PNGs (created if missing) [default: the run folder].
        #[arg(long)]
        out_dir: Option<PathBuf>,
        /// Env steps to draw the buffer at, comma-separated, e.g. 50000,150000,300000.
        #[arg(long, value_delimiter = ',', required = true)]
        at: Vec<u64>,
        /// The run folder (with config.toml and buffer/episodes.log).
        run_dir: PathBuf,
    },
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Curves {
            out,
            title,
            metrics,
        } => curves(&out, title, &metrics),
        Command::Compare {
            out_dir,
            metric,
            runs,
        } => compare(&out_dir, &metric, &runs),
        Command::Table { optimum, runs } => table(optimum, &runs),
        Command::Coverage {
            out_dir,
            at,
            run_dir,
        } => coverage(out_dir.as_deref().unwrap_or(&run_dir), &at, &run_dir),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("dtsil-plot: {message}");
            ExitCode::FAILURE
        }
    }
}

/// A panel of a field missing from the run is drawn as "no data" (and reported on stderr),
/// since a run may not have logged every metric yet; only a run with none of them fails.
fn curves(out: &Path, title: Option<String>, metrics: &Path) -> Result<(), String> {
    let rows = plot::read_metrics(metrics)?;
    let label = metrics.display().to_string();
    let mut panels = Vec::new();
    let mut missing = Vec::new();
    for (field, title, y_label) in FIG4_PANELS {
        let series = plot::series(&rows, X_FIELD, field, &label);
        if series.points.is_empty() {
            missing.push(field);
        }
        panels.push(Panel {
            title: title.to_string(),
            y_label: y_label.to_string(),
            curves: vec![Curve::Single(series)],
        });
    }
    if missing.len() == FIG4_PANELS.len() {
        return Err(format!(
            "no data in {label}: no line has {X_FIELD} together with any of {}",
            missing.join(", ")
        ));
    }
    for field in missing {
        eprintln!("dtsil-plot: warning: no {field} data in {label}");
    }
    plot::save_png(&panels, 2, &title.unwrap_or(label), out)?;
    println!("{}", out.display());
    Ok(())
}

fn coverage(out_dir: &Path, points: &[u64], run_dir: &Path) -> Result<(), String> {
    let pictures = tools::coverage::coverage(run_dir, points)?;
    fs::create_dir_all(out_dir).map_err(|e| format!("cannot create {}: {e}", out_dir.display()))?;
    for picture in pictures {
        let path = out_dir.join(format!("coverage-{}.png", picture.env_steps));
        envs::render::save_png(&picture.image, &path).map_err(|e| e.to_string())?;
        println!("{} ({} entries)", path.display(), picture.entries);
    }
    Ok(())
}

/// A label without data for a metric is reported on stderr and shown as such in the legend; a
/// metric no label has data for fails.
fn compare(out_dir: &Path, metrics: &[String], runs: &[String]) -> Result<(), String> {
    let groups = labelled_files(runs)?;
    let mut cache: HashMap<PathBuf, Vec<Value>> = HashMap::new();
    for (_, files) in &groups {
        for file in files {
            if !cache.contains_key(file) {
                cache.insert(file.clone(), plot::read_metrics(file)?);
            }
        }
    }
    fs::create_dir_all(out_dir).map_err(|e| format!("cannot create {}: {e}", out_dir.display()))?;

    for field in metrics {
        let mut curves = Vec::new();
        let mut missing = Vec::new();
        for (label, files) in &groups {
            let runs: Vec<Series> = files
                .iter()
                .map(|file| plot::series(&cache[file], X_FIELD, field, &file.display().to_string()))
                .collect();
            if runs.iter().all(|run| run.points.is_empty()) {
                missing.push(label.as_str());
            }
            // Labels without data stay in (the legend says so) to keep each label's colour
            // the same in every figure.
            curves.push(Curve::Group {
                label: label.clone(),
                runs,
            });
        }
        if missing.len() == groups.len() {
            return Err(format!(
                "no {field} data (with {X_FIELD}) in any input file"
            ));
        }
        for label in missing {
            eprintln!("dtsil-plot: warning: no {field} data for {label}");
        }
        let (title, y_label) = FIG4_PANELS
            .iter()
            .find(|(known, _, _)| known == field)
            .map_or((field.as_str(), field.as_str()), |&(_, title, y_label)| {
                (title, y_label)
            });
        let panel = Panel {
            title: title.to_string(),
            y_label: y_label.to_string(),
            curves,
        };
        let out = out_dir.join(format!("{field}.png"));
        plot::save_png(&[panel], 1, "", &out)?;
        println!("{}", out.display());
    }
    Ok(())
}

/// Prints the Markdown table of `Command::Table`.
fn table(optimum: f64, runs: &[String]) -> Result<(), String> {
    println!(
        "| method | runs | best return | avg return (last 40) | distinct embeddings | reached {optimum} | env steps to it |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (label, files) in labelled_files(runs)? {
        let summaries = files
            .iter()
            .map(|file| {
                let text = fs::read_to_string(file)
                    .map_err(|e| format!("cannot read {}: {e}", file.display()))?;
                serde_json::from_str::<Value>(&text)
                    .map_err(|e| format!("{} is not a summary.json: {e}", file.display()))
            })
            .collect::<Result<Vec<Value>, String>>()?;
        let field = |name: &str| -> Vec<f64> {
            summaries.iter().filter_map(|s| s[name].as_f64()).collect()
        };
        let to_optimum: Vec<f64> = summaries
            .iter()
            .filter(|s| s["best_return"].as_f64().is_some_and(|b| b >= optimum))
            .filter_map(|s| s["steps_to_best"].as_f64())
            .collect();
        println!(
            "| {label} | {} | {} | {} | {} | {}/{} | {} |",
            summaries.len(),
            spread(&field("best_return"), mean),
            spread(&field("avg_return_last40"), mean),
            spread(&field("distinct_embeddings"), mean),
            to_optimum.len(),
            summaries.len(),
            spread(&to_optimum, median),
        );
    }
    Ok(())
}

fn mean(v: &mut [f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// "centre (min–max)" of the values, "-" without any.
fn spread(values: &[f64], centre: fn(&mut [f64]) -> f64) -> String {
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
    let show = |x: f64| {
        if x.abs() >= 1000.0 || x.fract() == 0.0 {
            format!("{:.0}", x)
        } else {
            format!("{:.2}", x)
        }
    };
    if v.len() == 1 {
        show(c)
    } else {
        format!("{} ({}–{})", show(c), show(lo), show(hi))
    }
}

/// Parses `LABEL=FILES` arguments into labels (in first-seen order) with their expanded files.
fn labelled_files(args: &[String]) -> Result<Vec<(String, Vec<PathBuf>)>, String> {
    let mut groups: Vec<(String, Vec<PathBuf>)> = Vec::new();
    for arg in args {
        let (label, patterns) = arg
            .split_once('=')
            .filter(|(label, patterns)| !label.is_empty() && !patterns.is_empty())
            .ok_or_else(|| format!("expected LABEL=FILES, got {arg:?}"))?;
        let mut files = Vec::new();
        for pattern in patterns.split(',').filter(|p| !p.is_empty()) {
            files.extend(plot::expand_glob(pattern)?);
        }
        match groups.iter_mut().find(|(l, _)| l == label) {
            Some((_, existing)) => existing.extend(files),
            None => groups.push((label.to_string(), files)),
        }
    }
    Ok(groups)
}
