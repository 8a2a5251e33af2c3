//! Key-Door-Treasure (paper §4.2, Fig. 1, Table 3): a 17 × 13 grid with deceptive apples.
//! The best return within 35 steps is 8 (one apple, key, door, treasure); the three apples
//! alone give 3.
//!
//! Map format (the file's `;` header states the rules): `;` lines are comments, then rows of
//! `#` wall, `.` floor, `S` start, `A` apple, `K` key, `D` door, `T` treasure, all rows
//! equally wide. Embedding e_t = (x, y, Σr), x growing right and y down.

use super::grid::{Cell, GridEnv, GridRules, Level, Pos, Rewards, RoomSpec};
use super::map::{Legend, MapError, MapSource, Row, StartFinder, grid_rows, parse_row};
use std::sync::Arc;

pub const NAME: &str = "key-door-treasure";

/// The map of the paper (`envs/maps/key_door_treasure.txt`).
pub const MAP: &str = include_str!("../maps/key_door_treasure.txt");

pub static DOMAIN: GridRules = GridRules {
    name: NAME,
    time_limit: 35,
    warmup: 3,
    room_in_embedding: false,
};

/// Table 3: apple +1, key +1, door +1, treasure +5.
pub const REWARDS: Rewards = Rewards {
    apple: 1,
    key: 1,
    door: 1,
    treasure: 5,
    goal_room: 0,
};

const LEGEND: Legend = Legend {
    cells: &[
        ('#', Cell::Wall),
        ('.', Cell::Floor),
        ('A', Cell::Apple),
        ('K', Cell::Key),
        ('D', Cell::Door),
        ('T', Cell::Treasure),
    ],
    start: 'S',
};

/// The largest map side accepted.
const MAX_SIDE: usize = 255;

/// Parses a map in the Key-Door-Treasure format.
pub fn parse(source: &MapSource) -> Result<Level, MapError> {
    let rows = grid_rows(source, MAX_SIDE)?;
    let width = rows[0].1.chars().count();
    let height = rows.len();
    let mut cells = Vec::new();
    let mut starts = StartFinder::default();
    for (y, &(line_no, text)) in rows.iter().enumerate() {
        let row = Row {
            line_no,
            text,
            block: 0,
            y,
        };
        parse_row(source, &LEGEND, row, width, &mut starts, &mut cells)?;
    }
    let start = starts.finish(source, &LEGEND)?;
    let room = RoomSpec {
        place: (0, 0),
        width,
        height,
        cells,
        goal: false,
    };
    let start = Pos {
        room: 0,
        x: start.x as u16,
        y: start.y as u16,
    };
    Level::new(vec![room], start, REWARDS).map_err(|e| source.error(None, e.into()))
}

/// The env on the map `source` (default: the paper's map) with `warmup` random actions
/// before each episode (default 3).
pub fn new(source: Option<MapSource>, warmup: Option<usize>) -> Result<GridEnv, MapError> {
    let source = source.unwrap_or(MapSource {
        file: "built-in key_door_treasure.txt",
        text: MAP,
    });
    Ok(GridEnv::new(Arc::new(parse(&source)?), &DOMAIN, warmup))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error(text: &str) -> String {
        parse(&MapSource {
            file: "m.txt",
            text,
        })
        .unwrap_err()
        .to_string()
    }

    #[test]
    fn the_paper_map_parses() {
        let env = new(None, None).unwrap();
        let level = env.level();
        assert_eq!(level.room_size(0), (17, 13));
        assert_eq!(
            level.start(),
            Pos {
                room: 0,
                x: 1,
                y: 11
            }
        );
        assert_eq!(level.objects().len(), 6);
        assert_eq!(level.max_return(), 10);
    }

    #[test]
    fn malformed_maps_name_file_line_and_column() {
        assert_eq!(
            error("; rules\n#S#\n#X#\n"),
            "m.txt:3:2: unknown character 'X'; use one of `#` `.` `A` `K` `D` `T` `S`"
        );
        assert_eq!(
            error("#S#\n#.\n"),
            "m.txt:2:3: row has 2 cells but the map is 3 wide; make every row 3 characters"
        );
        assert_eq!(
            error("#S#\n#..#\n"),
            "m.txt:2:4: row has 4 cells but the map is 3 wide; make every row 3 characters"
        );
        assert_eq!(
            error("###\n#.#\n"),
            "m.txt: no start; put exactly one `S` on the map"
        );
        assert_eq!(
            error("#S#\n#S#\n"),
            "m.txt:2:2: a second start `S` (the first is on line 1); keep exactly one"
        );
        assert_eq!(
            error("#S#\n\n#.#\n"),
            "m.txt:2:1: row has 0 cells but the map is 3 wide; make every row 3 characters"
        );
        assert_eq!(
            error("; only comments\n"),
            "m.txt: no map rows; add the rows of the grid"
        );
    }

    #[test]
    fn windows_line_ends_and_trailing_blank_lines_are_accepted() {
        let level = parse(&MapSource {
            file: "m.txt",
            text: "#S#\r\n#A#\r\n\r\n",
        })
        .unwrap();
        assert_eq!(level.room_size(0), (3, 2));
    }
}
