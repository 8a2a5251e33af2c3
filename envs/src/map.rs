//! Reading map files: numbered lines, rows of cell characters, and errors that point at the
//! file, line and column of the problem.

use super::grid::{Cell, LevelError, MAX_LEVEL_CELLS, MAX_OBJECTS, MAX_ROOMS};
use std::fmt;

/// Where a map comes from: a name for messages (the file's path) and its text.
#[derive(Debug, Clone, Copy)]
pub struct MapSource<'a> {
    pub file: &'a str,
    pub text: &'a str,
}

/// What is wrong with a map.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MapProblem {
    UnknownCharacter {
        found: char,
        legend: String,
    },
    RaggedRow {
        found: usize,
        expected: usize,
    },
    NoStart {
        start: char,
    },
    TwoStarts {
        start: char,
        first_line: usize,
    },
    NoCells,
    RoomHeader {
        found: String,
    },
    RoomTooTall {
        height: usize,
    },
    GoalNotAfterHeader,
    TwoRoomsInOnePlace {
        x: u8,
        y: u8,
        first_room: usize,
    },
    TooManyObjects {
        max: usize,
    },
    TooManyRooms {
        max: usize,
    },
    TooLarge {
        max: usize,
    },
    LevelTooLarge {
        max_cells: usize,
    },
    MazeParams {
        found: String,
        example: &'static str,
    },
    OpenBorder,
}

impl fmt::Display for MapProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapProblem::UnknownCharacter { found, legend } => {
                write!(f, "unknown character {found:?}; use one of {legend}")
            }
            MapProblem::RaggedRow { found, expected } => write!(
                f,
                "row has {found} cells but the map is {expected} wide; make every row {expected} characters"
            ),
            MapProblem::NoStart { start } => {
                write!(f, "no start; put exactly one `{start}` on the map")
            }
            MapProblem::TwoStarts { start, first_line } => write!(
                f,
                "a second start `{start}` (the first is on line {first_line}); keep exactly one"
            ),
            MapProblem::NoCells => write!(f, "no map rows; add the rows of the grid"),
            MapProblem::RoomHeader { found } => write!(
                f,
                "room header {found:?} is not `X Y W H`; write four integers 0..=255 (place on the level grid, width and height 1..=255), e.g. `5 1 11 11`"
            ),
            MapProblem::RoomTooTall { height } => write!(
                f,
                "the room has more than its {height} rows; fix H in the header or end the room with a blank line"
            ),
            MapProblem::GoalNotAfterHeader => write!(
                f,
                "`G` marks the goal room only on the line right after the room header; move it there"
            ),
            MapProblem::TwoRoomsInOnePlace { x, y, first_room } => write!(
                f,
                "a second room at level place ({x}, {y}) (room {first_room} is there); give every room its own place"
            ),
            MapProblem::TooManyObjects { max } => write!(
                f,
                "more than {max} keys, doors, apples and treasures; use at most {max}"
            ),
            MapProblem::TooManyRooms { max } => {
                write!(f, "more than {max} rooms; use at most {max}")
            }
            MapProblem::LevelTooLarge { max_cells } => write!(
                f,
                "the rooms spread over more than {max_cells} cells of the level grid; place them closer together or make them smaller"
            ),
            MapProblem::MazeParams { found, example } => write!(
                f,
                "the maze's parameters: {found}; write them in the header as `{example}`"
            ),
            MapProblem::OpenBorder => write!(
                f,
                "the maze's border must be wall; put `#` all around the maze"
            ),
            MapProblem::TooLarge { max } => write!(
                f,
                "the grid is larger than {max} cells on a side; make it at most {max} × {max}"
            ),
        }
    }
}

impl From<LevelError> for MapProblem {
    fn from(e: LevelError) -> Self {
        match e {
            LevelError::TooManyObjects => MapProblem::TooManyObjects { max: MAX_OBJECTS },
            LevelError::TooManyRooms => MapProblem::TooManyRooms { max: MAX_ROOMS },
            LevelError::TooLarge => MapProblem::LevelTooLarge {
                max_cells: MAX_LEVEL_CELLS,
            },
        }
    }
}

/// A malformed map: the file, the 1-based line and column when the problem has a place, and
/// what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapError {
    pub file: String,
    pub at: Option<(usize, usize)>,
    pub problem: MapProblem,
}

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.at {
            Some((line, column)) => write!(f, "{}:{line}:{column}: {}", self.file, self.problem),
            None => write!(f, "{}: {}", self.file, self.problem),
        }
    }
}

impl std::error::Error for MapError {}

impl<'a> MapSource<'a> {
    pub fn error(&self, at: Option<(usize, usize)>, problem: MapProblem) -> MapError {
        MapError {
            file: self.file.to_owned(),
            at,
            problem,
        }
    }

    /// The lines with their 1-based numbers; a trailing `\r` is dropped so maps written on
    /// Windows read the same, and `;` lines are comments.
    pub fn lines(&self) -> impl Iterator<Item = (usize, &'a str)> + use<'a> {
        self.text
            .lines()
            .map(|l| l.strip_suffix('\r').unwrap_or(l))
            .enumerate()
            .map(|(i, l)| (i + 1, l))
            .filter(|(_, l)| !l.starts_with(';'))
    }
}

/// The characters of one map format.
pub struct Legend {
    pub cells: &'static [(char, Cell)],
    /// The start, a floor cell.
    pub start: char,
}

impl Legend {
    fn describe(&self) -> String {
        let mut chars: Vec<String> = self.cells.iter().map(|(c, _)| format!("`{c}`")).collect();
        chars.push(format!("`{}`", self.start));
        chars.join(" ")
    }
}

/// Where the map's single start is.
#[derive(Debug, Clone, Copy)]
pub struct Start {
    /// The room (block of rows) holding it.
    pub block: usize,
    pub x: usize,
    pub y: usize,
    line: usize,
}

/// Collects the single start over all rows of a map.
#[derive(Default)]
pub struct StartFinder {
    found: Option<Start>,
}

impl StartFinder {
    /// The start, or the error for a map without one.
    pub fn finish(self, source: &MapSource, legend: &Legend) -> Result<Start, MapError> {
        self.found.ok_or_else(|| {
            source.error(
                None,
                MapProblem::NoStart {
                    start: legend.start,
                },
            )
        })
    }
}

/// One line of grid rows: row `y` of room `block`.
pub struct Row<'a> {
    pub line_no: usize,
    pub text: &'a str,
    pub block: usize,
    pub y: usize,
}

/// Appends the cells of `row`, which must be exactly `width` characters of `legend`, to
/// `out`. The start is recorded in `starts` and stored as floor.
pub fn parse_row(
    source: &MapSource,
    legend: &Legend,
    row: Row,
    width: usize,
    starts: &mut StartFinder,
    out: &mut Vec<Cell>,
) -> Result<(), MapError> {
    let mut x = 0;
    for ch in row.text.chars() {
        let at = Some((row.line_no, x + 1));
        let cell = if ch == legend.start {
            if let Some(first) = starts.found {
                return Err(source.error(
                    at,
                    MapProblem::TwoStarts {
                        start: legend.start,
                        first_line: first.line,
                    },
                ));
            }
            starts.found = Some(Start {
                block: row.block,
                x,
                y: row.y,
                line: row.line_no,
            });
            Cell::Floor
        } else {
            match legend.cells.iter().find(|(c, _)| *c == ch) {
                Some((_, cell)) => *cell,
                None => {
                    return Err(source.error(
                        at,
                        MapProblem::UnknownCharacter {
                            found: ch,
                            legend: legend.describe(),
                        },
                    ));
                }
            }
        };
        if x < width {
            out.push(cell);
        }
        x += 1;
    }
    if x != width {
        return Err(source.error(
            Some((row.line_no, x.min(width) + 1)),
            MapProblem::RaggedRow {
                found: x,
                expected: width,
            },
        ));
    }
    Ok(())
}

/// The rows of a single-grid map: its non-blank lines (`;` comments left out) with their
/// line numbers, as many as there are and no more than `max_side` of at most `max_side`
/// characters; a blank line between rows is a row of no cells. Widths beyond the first row
/// are the callers' to check, cell by cell.
pub fn grid_rows<'a>(
    source: &MapSource<'a>,
    max_side: usize,
) -> Result<Vec<(usize, &'a str)>, MapError> {
    let mut rows: Vec<(usize, &'a str)> = Vec::new();
    let mut blank_after_rows = None;
    for (line_no, text) in source.lines() {
        let text = text.trim_end();
        if text.is_empty() {
            if !rows.is_empty() {
                blank_after_rows.get_or_insert(line_no);
            }
            continue;
        }
        let width = rows.first().map_or(text, |r| r.1).chars().count();
        if let Some(blank) = blank_after_rows {
            return Err(source.error(
                Some((blank, 1)),
                MapProblem::RaggedRow {
                    found: 0,
                    expected: width,
                },
            ));
        }
        if width > max_side || rows.len() == max_side {
            return Err(source.error(Some((line_no, 1)), MapProblem::TooLarge { max: max_side }));
        }
        rows.push((line_no, text));
    }
    if rows.is_empty() {
        return Err(source.error(None, MapProblem::NoCells));
    }
    Ok(rows)
}
