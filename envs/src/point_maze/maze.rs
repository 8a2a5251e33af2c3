//! The point-maze map format (`maps/point_maze_a.txt`, `maps/point_maze_b.txt`): a `;`
//! header whose `; params:` line gives the geometry, then rows of `#` wall, `.` floor, `S`
//! start, `k`/`g` blue/green key, `D`/`G` blue/green door, `T` treasure, with wall all around.

use crate::map::{MapError, MapProblem, MapSource, grid_rows};

/// Which doors a key opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Colour {
    Blue,
    Green,
}

impl Colour {
    pub const ALL: [Colour; 2] = [Colour::Blue, Colour::Green];

    pub fn index(self) -> usize {
        self as usize
    }
}

/// What a map cell holds at the start of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MazeCell {
    Wall,
    Floor,
    Key(Colour),
    Door(Colour),
    Treasure,
}

const LEGEND: [(char, MazeCell); 7] = [
    ('#', MazeCell::Wall),
    ('.', MazeCell::Floor),
    ('k', MazeCell::Key(Colour::Blue)),
    ('g', MazeCell::Key(Colour::Green)),
    ('D', MazeCell::Door(Colour::Blue)),
    ('G', MazeCell::Door(Colour::Green)),
    ('T', MazeCell::Treasure),
];
const START: char = 'S';

/// The numbers of the `; params:` line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Side of a map cell in units.
    pub cell: f64,
    /// Distance per agent step at full action along an axis.
    pub speed: f64,
    /// The agent disc's radius.
    pub radius: f64,
    /// How close (beyond the radius) the disc must come to a door to touch it.
    pub touch: f64,
    /// Agent steps per episode.
    pub limit: usize,
    /// Standard deviation of the start noise per axis.
    pub sigma: f64,
}

const PARAM_KEYS: [&str; 6] = ["cell", "speed", "radius", "touch", "limit", "sigma"];
const PARAMS_EXAMPLE: &str =
    "; params: cell=2 speed=0.25 radius=0.4 touch=0.1 limit=1000 sigma=0.2";

/// The most keys, and the most doors, a maze may have (an episode keeps them as bits).
const MAX_OBJECTS: usize = 64;

/// The largest maze side accepted, in cells.
const MAX_SIDE: usize = 64;

/// A parsed maze: cells in reading order, objects in reading order.
#[derive(Debug, Clone, PartialEq)]
pub struct Maze {
    pub width: usize,
    pub height: usize,
    cells: Vec<MazeCell>,
    /// The `S` cell (floor).
    pub start: (usize, usize),
    pub params: Params,
    /// (column, row, colour) of every key, in reading order.
    pub keys: Vec<(usize, usize, Colour)>,
    /// (column, row, colour) of every door, in reading order (the order doors open in when
    /// one step touches several).
    pub doors: Vec<(usize, usize, Colour)>,
    pub treasure: Option<(usize, usize)>,
    /// The best total the map allows: every key, every door it can open, the treasure.
    max_return: i32,
}

impl Maze {
    /// The cell at column `c`, row `r` as the map gives it.
    pub fn cell(&self, c: usize, r: usize) -> MazeCell {
        self.cells[r * self.width + c]
    }

    /// The maze's extent in units: (width, height).
    pub fn extent(&self) -> (f64, f64) {
        (
            self.width as f64 * self.params.cell,
            self.height as f64 * self.params.cell,
        )
    }

    /// The square a cell covers: (x0, y0, x1, y1).
    pub fn square(&self, c: usize, r: usize) -> [f64; 4] {
        let s = self.params.cell;
        let (x0, y0) = (c as f64 * s, r as f64 * s);
        [x0, y0, x0 + s, y0 + s]
    }

    /// The cell holding the point (x, y); a point on a boundary belongs to the cell right of
    /// or below it. `None` outside the maze.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let s = self.params.cell;
        let (c, r) = ((x / s).floor(), (y / s).floor());
        if c < 0.0 || r < 0.0 || c >= self.width as f64 || r >= self.height as f64 {
            return None;
        }
        Some((c as usize, r as usize))
    }

    /// The best total the map allows: every key, every door it can open, the treasure.
    pub fn max_return(&self) -> i32 {
        self.max_return
    }

    /// The index (reading order) of the key at column `c`, row `r`, if one is there.
    pub fn key_at(&self, c: usize, r: usize) -> Option<usize> {
        self.keys.iter().position(|k| (k.0, k.1) == (c, r))
    }

    /// The index (reading order) of the door at column `c`, row `r`, if one is there.
    pub fn door_at(&self, c: usize, r: usize) -> Option<usize> {
        self.doors.iter().position(|d| (d.0, d.1) == (c, r))
    }
}

/// Every key, as many doors of each colour as there are keys of it, the treasure.
fn best_total(maze: &Maze) -> i32 {
    let doors_opened: i32 = Colour::ALL
        .iter()
        .map(|&colour| {
            let keys = maze.keys.iter().filter(|k| k.2 == colour).count();
            let doors = maze.doors.iter().filter(|d| d.2 == colour).count();
            keys.min(doors) as i32
        })
        .sum();
    maze.keys.len() as i32 * super::KEY_REWARD
        + doors_opened * super::DOOR_REWARD
        + i32::from(maze.treasure.is_some()) * super::TREASURE_REWARD
}

/// Reads a maze; errors name the file, line and column.
pub fn parse(source: &MapSource) -> Result<Maze, MapError> {
    let params = parse_params(source)?;
    let rows = grid_rows(source, MAX_SIDE)?;
    let width = rows[0].1.chars().count();
    let height = rows.len();
    let mut cells = Vec::new();
    let mut start: Option<(usize, usize, usize)> = None;
    for (y, &(line_no, text)) in rows.iter().enumerate() {
        let mut x = 0;
        for ch in text.chars() {
            let at = Some((line_no, x + 1));
            let cell = if ch == START {
                if let Some((_, _, first_line)) = start {
                    return Err(source.error(
                        at,
                        MapProblem::TwoStarts {
                            start: START,
                            first_line,
                        },
                    ));
                }
                start = Some((x, y, line_no));
                MazeCell::Floor
            } else {
                match LEGEND.iter().find(|(c, _)| *c == ch) {
                    Some((_, cell)) => *cell,
                    None => {
                        let mut legend: Vec<String> =
                            LEGEND.iter().map(|(c, _)| format!("`{c}`")).collect();
                        legend.push(format!("`{START}`"));
                        return Err(source.error(
                            at,
                            MapProblem::UnknownCharacter {
                                found: ch,
                                legend: legend.join(" "),
                            },
                        ));
                    }
                }
            };
            let border = y == 0 || y + 1 == height || x == 0 || x + 1 == width;
            if border && cell != MazeCell::Wall && x < width {
                return Err(source.error(at, MapProblem::OpenBorder));
            }
            if x < width {
                cells.push(cell);
            }
            x += 1;
        }
        if x != width {
            return Err(source.error(
                Some((line_no, x.min(width) + 1)),
                MapProblem::RaggedRow {
                    found: x,
                    expected: width,
                },
            ));
        }
    }
    let Some((sx, sy, _)) = start else {
        return Err(source.error(None, MapProblem::NoStart { start: START }));
    };
    let mut maze = Maze {
        width,
        height,
        cells,
        start: (sx, sy),
        params,
        keys: Vec::new(),
        doors: Vec::new(),
        treasure: None,
        max_return: 0,
    };
    for r in 0..height {
        for c in 0..width {
            match maze.cell(c, r) {
                MazeCell::Key(colour) => maze.keys.push((c, r, colour)),
                MazeCell::Door(colour) => maze.doors.push((c, r, colour)),
                MazeCell::Treasure => maze.treasure = Some((c, r)),
                MazeCell::Wall | MazeCell::Floor => {}
            }
        }
    }
    if maze.keys.len() > MAX_OBJECTS || maze.doors.len() > MAX_OBJECTS {
        return Err(source.error(None, MapProblem::TooManyObjects { max: MAX_OBJECTS }));
    }
    maze.max_return = best_total(&maze);
    Ok(maze)
}

/// The `; params: cell=… speed=… radius=… touch=… limit=… sigma=…` header line.
fn parse_params(source: &MapSource) -> Result<Params, MapError> {
    let found = source
        .text
        .lines()
        .enumerate()
        .find_map(|(i, l)| l.strip_prefix("; params:").map(|rest| (i + 1, rest.trim())));
    let Some((line, rest)) = found else {
        return Err(source.error(
            None,
            MapProblem::MazeParams {
                found: "no `; params:` line".into(),
                example: PARAMS_EXAMPLE,
            },
        ));
    };
    let bad = |what: String| {
        source.error(
            Some((line, 1)),
            MapProblem::MazeParams {
                found: what,
                example: PARAMS_EXAMPLE,
            },
        )
    };
    let mut values = [None; PARAM_KEYS.len()];
    for item in rest.split_whitespace() {
        let (key, value) = item
            .split_once('=')
            .ok_or_else(|| bad(format!("`{item}` is not key=value")))?;
        let slot = PARAM_KEYS
            .iter()
            .position(|k| *k == key)
            .ok_or_else(|| bad(format!("unknown parameter `{key}`")))?;
        let v: f64 = value
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| bad(format!("`{item}` is not a number ≥ 0")))?;
        values[slot] = Some(v);
    }
    if let Some(missing) = values.iter().position(Option::is_none) {
        return Err(bad(format!("`{}` is missing", PARAM_KEYS[missing])));
    }
    let [cell, speed, radius, touch, limit, sigma] = values.map(|v| v.unwrap_or_default());
    if cell <= 0.0 || radius <= 0.0 || 2.0 * radius >= cell || limit < 1.0 || limit.fract() != 0.0 {
        return Err(bad(format!(
            "cell={cell} radius={radius} limit={limit}: the disc must fit a cell (2·radius < cell) and limit be a whole number ≥ 1"
        )));
    }
    Ok(Params {
        cell,
        speed,
        radius,
        touch,
        limit: limit as usize,
        sigma,
    })
}
