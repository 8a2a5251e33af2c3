//! Why `dtsil-plot` could not read its input or draw its pictures, one variant per cause, each
//! message naming the file or argument at fault.

use std::path::PathBuf;

use buffer_service::persist::StoreError;
use envs::EnvError;
use envs::render::RenderError;
use experiment::config::ConfigError;
use protocol::metrics::MetricsError;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A metrics file that cannot be opened, or a line of it that is not a [`Metrics`] line
    /// (the message names file and line).
    ///
    /// [`Metrics`]: protocol::metrics::Metrics
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    #[error("bad file pattern {pattern:?}: {source}")]
    Pattern {
        pattern: String,
        source: glob::PatternError,
    },
    #[error("no files match {pattern}")]
    NoMatch { pattern: String },
    #[error("cannot list the files of {pattern}: {source}")]
    Glob {
        pattern: String,
        source: glob::GlobError,
    },
    #[error("expected LABEL=FILES, got {0:?}")]
    RunArgument(String),
    #[error("unknown metric {name:?}: a metrics line has {known}")]
    UnknownMetric { name: String, known: String },
    #[error("no data in {file}: no line has any of {fields}")]
    NoCurveData { file: String, fields: String },
    #[error("no {field} data in any input file")]
    NoMetricData { field: String },
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{} is not a summary.json: {source}", path.display())]
    Summary {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{}: {message}", path.display())]
    Manifest { path: PathBuf, message: String },
    #[error("cannot create {}: {source}", path.display())]
    CreateDir {
        path: PathBuf,
        source: std::io::Error,
    },
    /// plotters failed, e.g. on the embedded font.
    #[error("cannot draw the figure: {0}")]
    Draw(String),
    #[error("cannot write {}: {source}", path.display())]
    WritePng {
        path: PathBuf,
        source: image::ImageError,
    },
    /// The run's config.toml (the message names the file).
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("{source} (is {} a run folder?)", run_dir.display())]
    EpisodeLog {
        run_dir: PathBuf,
        source: StoreError,
    },
    #[error(
        "the run in {} has {steps} env steps in its episode log: ask for points up to {steps}",
        run_dir.display()
    )]
    PointNotReached { run_dir: PathBuf, steps: u64 },
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// plotters' errors are generic over the backend; only their message is kept.
impl<E: std::error::Error + Send + Sync> From<plotters::drawing::DrawingAreaErrorKind<E>>
    for Error
{
    fn from(error: plotters::drawing::DrawingAreaErrorKind<E>) -> Self {
        Error::Draw(error.to_string())
    }
}
