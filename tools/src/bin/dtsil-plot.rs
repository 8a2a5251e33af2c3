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
use protocol::metrics::{Metrics, read_metrics};
use tools::Error;
use tools::plot::{self, Curve, Panel, Series};
use tools::table;

/// One panel of Fig. 4: the metric, its field name in metrics.jsonl, panel title, y-axis label.
struct Fig4Panel {
    metric: fn(&Metrics) -> Option<f64>,
    field: &'static str,
    title: &'static str,
    y_label: &'static str,
}

const FIG4_PANELS: [Fig4Panel; 4] = [
    Fig4Panel {
        metric: |m| m.avg_return_last40,
        field: "avg_return_last40",
        title: "Average reward (last 40 episodes)",
        y_label: "reward",
    },
    Fig4Panel {
        metric: |m| m.best_return,
        field: "best_return",
        title: "Best episode reward",
        y_label: "reward",
    },
    Fig4Panel {
        metric: |m| Some(m.distinct_embeddings as f64),
        field: "distinct_embeddings",
        title: "Distinct state embeddings",
        y_label: "embeddings",
    },
    Fig4Panel {
        metric: |m| m.imitation_success_last40,
        field: "imitation_success_last40",
        title: "Imitation success ratio (last 40)",
        y_label: "success ratio",
    },
];

impl Fig4Panel {
    /// The panel drawing one run's `series` of this metric.
    fn of(&self, series: Series) -> Panel {
        Panel {
            title: self.title.to_string(),
            y_label: self.y_label.to_string(),
            curves: vec![Curve::Single(series)],
        }
    }
}

/// Fig. 8's third panel, drawn after Fig. 4's four for runs on a domain made of rooms.
const ROOMS_PANEL: Fig4Panel = Fig4Panel {
    metric: |m| m.rooms_found.map(|r| r as f64),
    field: "rooms_found",
    title: "Rooms found",
    y_label: "rooms",
};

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
    /// success ratio of the last 40 episodes, against env_steps, in one PNG; on a domain
    /// made of rooms, Fig. 8's rooms found as a fifth.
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
    /// The README's results table: one row per domain of MANIFEST (docs/results/headline.toml),
    /// made from the summary.json files of the committed runs it names.
    ///
    /// Per row: the runs whose best return reached the row's goal, the env steps and wall
    /// time they took to it (median, min–max), the config and the runs' folder.
    Headline {
        /// The manifest (TOML: [[row]] with domain, results, paper, goal, config, runs, data).
        #[arg(default_value = "docs/results/headline.toml")]
        manifest: PathBuf,
        /// The folder the manifest's paths start from (the repository's root).
        #[arg(long, default_value = ".")]
        root: PathBuf,
    },
    /// The cells the buffer's trajectories visit at points of a run (Fig. 5), one PNG each.
    ///
    /// Rebuilds the buffer from the run's episode log and writes
    /// OUT_DIR/coverage-STEPS.png for every point; prints each with the buffer's entries,
    /// their distinct cells (and rooms, on Toy Montezuma) and the best return then.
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
    let command = Cli::parse().command;
    experiment::report::run_main(|| run(command).map_err(|e| e.to_string()))
}

fn run(command: Command) -> Result<(), Error> {
    match command {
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
        Command::Table { optimum, runs } => {
            print!("{}", table::methods(optimum, &labelled_files(&runs)?)?);
            Ok(())
        }
        Command::Headline { manifest, root } => {
            print!("{}", table::headline(&manifest, &root)?);
            Ok(())
        }
        Command::Coverage {
            out_dir,
            at,
            run_dir,
        } => coverage(out_dir.as_deref().unwrap_or(&run_dir), &at, &run_dir),
    }
}

fn create_dir(dir: &Path) -> Result<(), Error> {
    fs::create_dir_all(dir).map_err(|source| Error::CreateDir {
        path: dir.to_owned(),
        source,
    })
}

/// A panel of a field missing from the run is drawn as "no data" (and reported on stderr),
/// since a run may not have logged every metric yet; only a run with none of them fails.
fn curves(out: &Path, title: Option<String>, metrics: &Path) -> Result<(), Error> {
    let lines = read_metrics(metrics)?;
    let label = metrics.display().to_string();
    let mut panels = Vec::new();
    let mut missing = Vec::new();
    for panel in &FIG4_PANELS {
        let series = plot::series(&lines, &label, panel.metric);
        if series.points.is_empty() {
            missing.push(panel.field);
        }
        panels.push(panel.of(series));
    }
    if missing.len() == FIG4_PANELS.len() {
        return Err(Error::NoCurveData {
            file: label,
            fields: missing.join(", "),
        });
    }
    for field in missing {
        eprintln!("warning: no {field} data in {label}");
    }
    let rooms = plot::series(&lines, &label, ROOMS_PANEL.metric);
    if !rooms.points.is_empty() {
        panels.push(ROOMS_PANEL.of(rooms));
    }
    plot::save_png(&panels, 2, &title.unwrap_or(label), out)?;
    println!("{}", out.display());
    Ok(())
}

fn coverage(out_dir: &Path, points: &[u64], run_dir: &Path) -> Result<(), Error> {
    let pictures = tools::coverage::coverage(run_dir, points)?;
    create_dir(out_dir)?;
    for picture in pictures {
        let path = out_dir.join(format!("coverage-{}.png", picture.env_steps));
        envs::render::save_png(&picture.image, &path)?;
        let rooms = picture
            .rooms
            .map_or(String::new(), |r| format!(", {r} rooms"));
        println!(
            "{} ({} entries, {} cells{rooms}, best return {})",
            path.display(),
            picture.entries,
            picture.cells,
            picture.best_return
        );
    }
    Ok(())
}

/// A label without data for a metric is reported on stderr and shown as such in the legend; a
/// metric no label has data for fails.
fn compare(out_dir: &Path, fields: &[String], runs: &[String]) -> Result<(), Error> {
    let metrics = fields
        .iter()
        .map(|field| plot::named_metric(field))
        .collect::<Result<Vec<_>, _>>()?;
    let groups = labelled_files(runs)?;
    let mut cache: HashMap<PathBuf, Vec<Metrics>> = HashMap::new();
    for (_, files) in &groups {
        for file in files {
            if !cache.contains_key(file) {
                cache.insert(file.clone(), read_metrics(file)?);
            }
        }
    }
    create_dir(out_dir)?;

    for (field, metric) in fields.iter().zip(&metrics) {
        let mut curves = Vec::new();
        let mut missing = Vec::new();
        for (label, files) in &groups {
            let runs: Vec<Series> = files
                .iter()
                .map(|file| plot::series(&cache[file], &file.display().to_string(), metric))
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
            return Err(Error::NoMetricData {
                field: field.clone(),
            });
        }
        for label in missing {
            eprintln!("warning: no {field} data for {label}");
        }
        let (title, y_label) = FIG4_PANELS
            .iter()
            .chain([&ROOMS_PANEL])
            .find(|panel| panel.field == field)
            .map_or((field.as_str(), field.as_str()), |panel| {
                (panel.title, panel.y_label)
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

/// Parses `LABEL=FILES` arguments into labels (in first-seen order) with their expanded files.
fn labelled_files(args: &[String]) -> Result<Vec<(String, Vec<PathBuf>)>, Error> {
    let mut groups: Vec<(String, Vec<PathBuf>)> = Vec::new();
    for arg in args {
        let (label, patterns) = arg
            .split_once('=')
            .filter(|(label, patterns)| !label.is_empty() && !patterns.is_empty())
            .ok_or_else(|| Error::RunArgument(arg.clone()))?;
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
