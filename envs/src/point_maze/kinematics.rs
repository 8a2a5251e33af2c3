//! The spec's reference kinematics (POINT_MAZES.md, "Action and motion"): the centre moves
//! along x by speed·a_x, stopping where the disc first touches a wall or a closed door, then
//! along y the same way; no inertia, no bounce. MuJoCo's model must follow it; the tests
//! hold one against the other.

use super::{Maze, MazeCell, Motion};
use std::sync::Arc;

/// Gaps this small count as touching already (float rounding at a resting contact).
const TOUCHING: f64 = 1e-9;

pub struct Kinematics {
    maze: Arc<Maze>,
    centre: [f64; 2],
    open: Vec<bool>,
}

impl Kinematics {
    pub fn new(maze: Arc<Maze>) -> Self {
        let open = vec![false; maze.doors.len()];
        Kinematics {
            maze,
            centre: [0.0; 2],
            open,
        }
    }

    fn solid(&self, c: usize, r: usize) -> bool {
        match self.maze.cell(c, r) {
            MazeCell::Wall => true,
            MazeCell::Door(_) => self.maze.door_at(c, r).is_some_and(|i| !self.open[i]),
            _ => false,
        }
    }

    /// The centre's coordinate on `axis` after moving `distance` along it, stopped at the
    /// first solid square the disc would touch.
    fn slide(&self, axis: usize, distance: f64) -> f64 {
        let across = 1 - axis;
        let r = self.maze.params.radius;
        let p = self.centre[axis];
        let mut travel = distance.abs();
        for row in 0..self.maze.height {
            for col in 0..self.maze.width {
                if !self.solid(col, row) {
                    continue;
                }
                let sq = self.maze.square(col, row);
                let (lo, hi) = (sq[axis], sq[axis + 2]);
                let (olo, ohi) = (sq[across], sq[across + 2]);
                let o = self.centre[across];
                let offset = (olo - o).max(0.0).max(o - ohi);
                if offset >= r {
                    continue;
                }
                let reach = (r * r - offset * offset).sqrt();
                let gap = if distance > 0.0 {
                    lo - reach - p
                } else {
                    p - (hi + reach)
                };
                if gap >= -TOUCHING && gap < travel {
                    travel = gap.max(0.0);
                }
            }
        }
        p + travel.copysign(distance)
    }
}

impl Motion for Kinematics {
    fn place(&mut self, centre: [f64; 2]) {
        self.centre = centre;
        self.open.fill(false);
    }

    fn advance(&mut self, action: [f64; 2]) -> [f64; 2] {
        let speed = self.maze.params.speed;
        for (axis, a) in action.into_iter().enumerate() {
            let distance = speed * a;
            if distance != 0.0 {
                self.centre[axis] = self.slide(axis, distance);
            }
        }
        self.centre
    }

    fn open_door(&mut self, door: usize) {
        self.open[door] = true;
    }
}
