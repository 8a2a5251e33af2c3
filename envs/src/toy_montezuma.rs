//! Toy Montezuma's Revenge (paper §4.3, Fig. 6, Table 3; the map of Roderick et al., "Deep
//! Abstract Q-Networks"): 24 rooms of 11 × 11 cells laid out like the first level of the
//! Atari game. Keys +100, doors +300, entering the treasure room +10000; the best return is
//! 11,600.
//!
//! Map format: blocks separated by blank lines. A block starts with `X Y W H` (the room's
//! place on the level grid and its size), optionally a line `G` marking the goal room, then
//! up to H rows of W characters: `1` wall, `0` floor, `K` key, `D` door, `T` trap, `S` start
//! (floor); rows not given are floor. `;` lines are comments.
//!
//! Embedding e_t = (room, x, y, Σr) where room is the room's index in file order (0..23 on
//! the paper's map, whose start room at level place (5, 1) is room 0).

use super::grid::{Cell, GridEnv, GridRules, Level, Pos, Rewards, RoomSpec};
use super::map::{Legend, MapError, MapProblem, MapSource, Row, StartFinder, parse_row};
use std::collections::HashMap;
use std::sync::Arc;

pub const NAME: &str = "toy-montezuma";

/// The map of the paper (`envs/maps/toy_montezuma_map.txt`).
pub const MAP: &str = include_str!("../maps/toy_montezuma_map.txt");

pub static DOMAIN: GridRules = GridRules {
    name: NAME,
    time_limit: 1000,
    warmup: 5,
    room_in_embedding: true,
};

/// Table 3: key +100, door +300, treasure (the goal room) +10000.
pub const REWARDS: Rewards = Rewards {
    apple: 0,
    key: 100,
    door: 300,
    treasure: 0,
    goal_room: 10_000,
};

const LEGEND: Legend = Legend {
    cells: &[
        ('1', Cell::Wall),
        ('0', Cell::Floor),
        ('K', Cell::Key),
        ('D', Cell::Door),
        ('T', Cell::Trap),
    ],
    start: 'S',
};

/// A room being read: its header, and how many rows it has had.
struct Block {
    spec: RoomSpec,
    rows: usize,
}

impl Block {
    /// Rows not given are floor.
    fn finish(mut self) -> RoomSpec {
        self.spec
            .cells
            .resize(self.spec.width * self.spec.height, Cell::Floor);
        self.spec
    }
}

fn parse_header(source: &MapSource, line_no: usize, text: &str) -> Result<RoomSpec, MapError> {
    let bad = || {
        source.error(
            Some((line_no, 1)),
            MapProblem::RoomHeader {
                found: text.to_owned(),
            },
        )
    };
    let numbers: Vec<u8> = text
        .split_whitespace()
        .map(|n| n.parse::<u8>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    let &[x, y, width, height] = numbers.as_slice() else {
        return Err(bad());
    };
    if width == 0 || height == 0 {
        return Err(bad());
    }
    let (width, height) = (usize::from(width), usize::from(height));
    Ok(RoomSpec {
        place: (x, y),
        width,
        height,
        cells: Vec::with_capacity(width * height),
        goal: false,
    })
}

/// Parses a map in the Toy Montezuma format.
pub fn parse(source: &MapSource) -> Result<Level, MapError> {
    let mut rooms: Vec<RoomSpec> = Vec::new();
    let mut places: HashMap<(u8, u8), usize> = HashMap::new();
    let mut block: Option<Block> = None;
    let mut starts = StartFinder::default();
    for (line_no, text) in source.lines() {
        let text = text.trim_end();
        if text.is_empty() {
            rooms.extend(block.take().map(Block::finish));
            continue;
        }
        let Some(current) = block.as_mut() else {
            let spec = parse_header(source, line_no, text)?;
            let (x, y) = spec.place;
            if let Some(&first_room) = places.get(&spec.place) {
                return Err(source.error(
                    Some((line_no, 1)),
                    MapProblem::TwoRoomsInOnePlace { x, y, first_room },
                ));
            }
            places.insert(spec.place, rooms.len());
            block = Some(Block { spec, rows: 0 });
            continue;
        };
        if text == "G" {
            if current.rows > 0 || current.spec.goal {
                return Err(source.error(Some((line_no, 1)), MapProblem::GoalNotAfterHeader));
            }
            current.spec.goal = true;
            continue;
        }
        if current.rows == current.spec.height {
            return Err(source.error(
                Some((line_no, 1)),
                MapProblem::RoomTooTall {
                    height: current.spec.height,
                },
            ));
        }
        let row = Row {
            line_no,
            text,
            block: rooms.len(),
            y: current.rows,
        };
        parse_row(
            source,
            &LEGEND,
            row,
            current.spec.width,
            &mut starts,
            &mut current.spec.cells,
        )?;
        current.rows += 1;
    }
    rooms.extend(block.take().map(Block::finish));
    if rooms.is_empty() {
        return Err(source.error(None, MapProblem::NoCells));
    }
    let start = starts.finish(source, &LEGEND)?;
    let start = Pos {
        room: u16::try_from(start.block).unwrap_or(u16::MAX),
        x: start.x as u16,
        y: start.y as u16,
    };
    Level::new(rooms, start, REWARDS).map_err(|e| source.error(None, e.into()))
}

/// The env on the map `source` (default: the paper's map) with `warmup` random actions
/// before each episode (default 5).
pub fn new(source: Option<MapSource>, warmup: Option<usize>) -> Result<GridEnv, MapError> {
    let source = source.unwrap_or(MapSource {
        file: "built-in toy_montezuma_map.txt",
        text: MAP,
    });
    Ok(GridEnv::new(Arc::new(parse(&source)?), &DOMAIN, warmup))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error(text: &str) -> String {
        parse(&MapSource {
            file: "r.txt",
            text,
        })
        .unwrap_err()
        .to_string()
    }

    #[test]
    fn the_paper_map_has_24_rooms_and_starts_in_room_5_1() {
        let env = new(None, None).unwrap();
        let level = env.level();
        assert_eq!(level.room_count(), 24);
        assert_eq!(level.room_place(0), (5, 1));
        assert_eq!(
            level.start(),
            Pos {
                room: 0,
                x: 5,
                y: 1
            }
        );
        assert_eq!(level.max_return(), 11_600);
        assert!((0..24).all(|r| level.room_size(r) == (11, 11)));
    }

    #[test]
    fn rows_not_given_are_floor() {
        let level = parse(&MapSource {
            file: "r.txt",
            text: "0 0 3 3\n1S1\n",
        })
        .unwrap();
        assert_eq!(
            level.cell(Pos {
                room: 0,
                x: 0,
                y: 0
            }),
            Cell::Wall
        );
        assert_eq!(
            level.cell(Pos {
                room: 0,
                x: 0,
                y: 2
            }),
            Cell::Floor
        );
    }

    #[test]
    fn malformed_maps_name_file_line_and_column() {
        let header = "is not `X Y W H`; write four integers 0..=255 (place on the level grid, width and height 1..=255), e.g. `5 1 11 11`";
        assert_eq!(
            error("0 0 3\n0S0\n"),
            format!("r.txt:1:1: room header \"0 0 3\" {header}")
        );
        assert_eq!(
            error("0 0 3 0\n"),
            format!("r.txt:1:1: room header \"0 0 3 0\" {header}")
        );
        assert_eq!(
            error("0 0 3 3\n0S0\n\n0 0 3 3\n"),
            "r.txt:4:1: a second room at level place (0, 0) (room 0 is there); give every room its own place"
        );
        assert_eq!(
            error("0 0 3 1\n0S0\n000\n"),
            "r.txt:3:1: the room has more than its 1 rows; fix H in the header or end the room with a blank line"
        );
        assert_eq!(
            error("0 0 3 3\n0S0\nG\n"),
            "r.txt:3:1: `G` marks the goal room only on the line right after the room header; move it there"
        );
        assert_eq!(
            error("0 0 3 3\n0S0\n0#0\n"),
            "r.txt:3:2: unknown character '#'; use one of `1` `0` `K` `D` `T` `S`"
        );
        assert_eq!(
            error("0 0 3 3\n0S\n"),
            "r.txt:2:3: row has 2 cells but the map is 3 wide; make every row 3 characters"
        );
        assert_eq!(
            error("0 0 3 3\n000\n\n1 0 3 3\nG\n"),
            "r.txt: no start; put exactly one `S` on the map"
        );
        assert_eq!(
            error("0 0 1 1\nS\n\n255 255 255 255\n"),
            "r.txt: the rooms spread over more than 16777216 cells of the level grid; place them closer together or make them smaller"
        );
        assert_eq!(
            error("0 0 3 3\n0S0\n\n1 0 3 3\nS00\n"),
            "r.txt:5:1: a second start `S` (the first is on line 2); keep exactly one"
        );
    }
}
