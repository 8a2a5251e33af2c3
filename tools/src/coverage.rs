//! The buffer pictures of Fig. 5: which cells the buffer's trajectories visit at points of a
//! run, rebuilt from the run's episode log by applying Alg. 2 (UpdateBuffer) to its episodes
//! in the order the buffer service stored them.

use buffer_service::buffer::TrajectoryBuffer;
use buffer_service::persist;
use buffer_service::rooms::RoomTally;
use envs::render;
use envs::{EnvFiles, make_domain_from};
use experiment::config::ExperimentConfig;
use image::RgbImage;
use protocol::run_folder::{BUFFER_DIR, CONFIG_FILE};
use std::collections::BTreeSet;
use std::path::Path;

use crate::Error;

/// One picture: the buffer after the first episodes that add up to `env_steps` steps.
pub struct Coverage {
    pub env_steps: u64,
    /// Entries of the buffer then (distinct embeddings).
    pub entries: usize,
    /// Distinct places of the entries on the env's canvas (embeddings without the return).
    pub cells: usize,
    /// Distinct rooms of the entries, for domains made of rooms.
    pub rooms: Option<u64>,
    /// The best return of an entry's trajectory.
    pub best_return: f64,
    pub image: RgbImage,
}

/// The buffer's coverage of the run in `run_dir` at each of `points` (env steps, ascending
/// or not); an error names a point the run never reached.
pub fn coverage(run_dir: &Path, points: &[u64]) -> Result<Vec<Coverage>, Error> {
    let config = ExperimentConfig::load(&run_dir.join(CONFIG_FILE))?;
    // A new domain stands at its map's start: the objects drawn are those of an episode's.
    let mut rooms = RoomTally::new(make_domain_from(
        &config.env.name,
        EnvFiles::from(config.env.files()),
    )?);
    let episodes = persist::read_log(&run_dir.join(BUFFER_DIR), usize::MAX).map_err(|source| {
        Error::EpisodeLog {
            run_dir: run_dir.to_owned(),
            source,
        }
    })?;
    let mut points = points.to_vec();
    points.sort_unstable();
    let mut buffer = TrajectoryBuffer::new();
    let (mut steps, mut out) = (0u64, Vec::new());
    let mut episodes = episodes.iter();
    for point in points {
        while steps < point {
            let Some(episode) = episodes.next() else {
                return Err(Error::PointNotReached {
                    run_dir: run_dir.to_owned(),
                    steps,
                });
            };
            buffer.update(episode);
            steps += episode.steps.len() as u64;
        }
        let trajectories: Vec<_> = (0..buffer.len())
            .map(|i| buffer.trajectory_embeddings(i))
            .collect();
        let entries = buffer.entries();
        let canvas = rooms.domain().canvas();
        let cells: BTreeSet<_> = entries
            .iter()
            .filter_map(|e| canvas.locate(&e.embedding))
            .collect();
        let image = render::visits_image(canvas, &trajectories);
        out.push(Coverage {
            env_steps: point,
            entries: buffer.len(),
            cells: cells.len(),
            rooms: rooms.count(entries),
            best_return: entries.iter().map(|e| e.ret).fold(0.0, f64::max),
            image,
        });
    }
    Ok(out)
}
