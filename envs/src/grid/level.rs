//! A compiled level: the rooms of a map laid out on the level grid, their cells in one flat
//! array with each cell's room and object bit, and the picture of the whole level.

use super::{Cell, DOWN, LEFT, MAX_OBJECTS, MAX_ROOMS, Pos, RIGHT, Rewards, RoomSpec, UP};
use std::collections::HashMap;

pub(super) const NO_ROOM: u16 = u16::MAX;
pub(super) const NO_CELL: u32 = u32::MAX;

#[derive(Debug)]
pub(super) struct Room {
    pub(super) place: (u8, u8),
    pub(super) width: u16,
    pub(super) height: u16,
    /// Index of the room's first cell in [`Level::cells`].
    pub(super) offset: u32,
    /// The rooms entered by moving up, down, left, right off an edge.
    pub(super) neighbours: [u16; 4],
    pub(super) goal: bool,
    /// Top-left cell of the room on the picture of the whole level.
    pub(super) canvas_origin: (usize, usize),
}

/// A compiled level: all rooms' cells in one flat array.
#[derive(Debug)]
pub struct Level {
    pub(super) rooms: Vec<Room>,
    pub(super) cells: Vec<Cell>,
    /// For object cells, the object's bit in [`GridState::taken`].
    pub(super) object_bit: Vec<u8>,
    /// For each cell, its room.
    pub(super) cell_room: Vec<u16>,
    pub(super) objects: Vec<(Cell, Pos)>,
    pub(super) start: Pos,
    pub(super) rewards: Rewards,
    pub(super) max_return: i32,
    pub(super) place_min: (u8, u8),
    pub(super) place_span: (u8, u8),
    pub(super) canvas_size: (usize, usize),
    /// For each cell of the picture, the level cell shown there.
    pub(super) canvas_cells: Vec<u32>,
}

/// Why rooms could not form a level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LevelError {
    TooManyObjects,
    TooManyRooms,
    /// The rooms spread over more than [`MAX_LEVEL_CELLS`] cells of the level grid.
    TooLarge,
}

/// The most cells the rectangle around all rooms may cover, so a map cannot ask for more
/// memory than a picture of it would reasonably need.
pub const MAX_LEVEL_CELLS: usize = 1 << 24;

impl Level {
    /// Compiles `rooms` (each at its own place) with the agent starting at `start`.
    pub fn new(rooms: Vec<RoomSpec>, start: Pos, rewards: Rewards) -> Result<Level, LevelError> {
        if rooms.len() > MAX_ROOMS {
            return Err(LevelError::TooManyRooms);
        }
        let by_place: HashMap<(u8, u8), u16> = rooms
            .iter()
            .enumerate()
            .map(|(i, r)| (r.place, i as u16))
            .collect();
        let neighbour = |x: Option<u8>, y: Option<u8>| match (x, y) {
            (Some(x), Some(y)) => by_place.get(&(x, y)).copied().unwrap_or(NO_ROOM),
            _ => NO_ROOM,
        };
        let place_min = (
            rooms.iter().map(|r| r.place.0).min().unwrap_or(0),
            rooms.iter().map(|r| r.place.1).min().unwrap_or(0),
        );
        let place_max = (
            rooms.iter().map(|r| r.place.0).max().unwrap_or(0),
            rooms.iter().map(|r| r.place.1).max().unwrap_or(0),
        );
        // One empty column and row between rooms on the picture, so rooms read as rooms.
        let gap = usize::from(rooms.len() > 1);
        let block = (
            rooms.iter().map(|r| r.width).max().unwrap_or(1) + gap,
            rooms.iter().map(|r| r.height).max().unwrap_or(1) + gap,
        );
        let canvas_size = (
            (usize::from(place_max.0 - place_min.0) + 1) * block.0 - gap,
            (usize::from(place_max.1 - place_min.1) + 1) * block.1 - gap,
        );
        if canvas_size.0 * canvas_size.1 > MAX_LEVEL_CELLS {
            return Err(LevelError::TooLarge);
        }
        let mut canvas_cells = vec![NO_CELL; canvas_size.0 * canvas_size.1];

        let mut compiled = Vec::with_capacity(rooms.len());
        let mut cells = Vec::new();
        let mut object_bit = Vec::new();
        let mut cell_room = Vec::new();
        let mut objects = Vec::new();
        let mut max_return = 0;
        for (index, spec) in rooms.iter().enumerate() {
            let (px, py) = spec.place;
            let canvas_origin = (
                usize::from(px - place_min.0) * block.0,
                usize::from(py - place_min.1) * block.1,
            );
            let offset = cells.len() as u32;
            for (i, &cell) in spec.cells.iter().enumerate() {
                let (x, y) = (i % spec.width, i / spec.width);
                let flat = offset as usize + i;
                canvas_cells[(canvas_origin.1 + y) * canvas_size.0 + canvas_origin.0 + x] =
                    flat as u32;
                let mut bit = 0;
                if cell.is_object() {
                    if objects.len() == MAX_OBJECTS {
                        return Err(LevelError::TooManyObjects);
                    }
                    bit = objects.len() as u8;
                    let pos = Pos {
                        room: index as u16,
                        x: x as u16,
                        y: y as u16,
                    };
                    objects.push((cell, pos));
                    max_return += rewards.of(cell);
                }
                cells.push(cell);
                object_bit.push(bit);
                cell_room.push(index as u16);
            }
            if spec.goal {
                max_return += rewards.goal_room;
            }
            compiled.push(Room {
                place: spec.place,
                width: spec.width as u16,
                height: spec.height as u16,
                offset,
                neighbours: [
                    neighbour(Some(px), py.checked_sub(1)),
                    neighbour(Some(px), py.checked_add(1)),
                    neighbour(px.checked_sub(1), Some(py)),
                    neighbour(px.checked_add(1), Some(py)),
                ],
                goal: spec.goal,
                canvas_origin,
            });
        }
        Ok(Level {
            rooms: compiled,
            cells,
            object_bit,
            cell_room,
            objects,
            start,
            rewards,
            max_return,
            place_min,
            place_span: (place_max.0 - place_min.0, place_max.1 - place_min.1),
            canvas_size,
            canvas_cells,
        })
    }

    pub fn room_count(&self) -> usize {
        self.rooms.len()
    }

    /// The room's (X, Y) on the level grid.
    pub fn room_place(&self, room: u16) -> (u8, u8) {
        self.rooms[usize::from(room)].place
    }

    pub fn room_size(&self, room: u16) -> (usize, usize) {
        let r = &self.rooms[usize::from(room)];
        (usize::from(r.width), usize::from(r.height))
    }

    /// The widest and the tallest room's sizes.
    pub fn max_room_size(&self) -> (usize, usize) {
        self.rooms.iter().fold((0, 0), |(w, h), r| {
            (w.max(usize::from(r.width)), h.max(usize::from(r.height)))
        })
    }

    pub fn start(&self) -> Pos {
        self.start
    }

    /// Every object with its position; the i-th is bit i of [`GridState::taken`].
    pub fn objects(&self) -> &[(Cell, Pos)] {
        &self.objects
    }

    /// The sum of every reward the level holds.
    pub fn max_return(&self) -> i32 {
        self.max_return
    }

    /// The cell at `pos` as the map file gives it.
    pub fn cell(&self, pos: Pos) -> Cell {
        self.cells[self.index(pos)]
    }

    pub(super) fn index(&self, pos: Pos) -> usize {
        let room = &self.rooms[usize::from(pos.room)];
        room.offset as usize + usize::from(pos.y) * usize::from(room.width) + usize::from(pos.x)
    }

    /// Where `action` leads from `pos`, before the content of that cell is considered:
    /// inside the room, or off its edge into the neighbouring room at the opposite edge in
    /// the same row or column. `None` when the agent stays put (no-op, or no room there,
    /// or that row or column does not exist in a smaller neighbour).
    pub(super) fn target(&self, pos: Pos, action: u32) -> Option<Pos> {
        let room = &self.rooms[usize::from(pos.room)];
        let Pos { x, y, .. } = pos;
        let inside = match action {
            UP => y.checked_sub(1).map(|y| (x, y)),
            DOWN => (y + 1 < room.height).then_some((x, y + 1)),
            LEFT => x.checked_sub(1).map(|x| (x, y)),
            RIGHT => (x + 1 < room.width).then_some((x + 1, y)),
            _ => return None,
        };
        if let Some((x, y)) = inside {
            return Some(Pos { x, y, ..pos });
        }
        let next = room.neighbours[action as usize];
        if next == NO_ROOM {
            return None;
        }
        let n = &self.rooms[usize::from(next)];
        let (x, y) = match action {
            UP => (x, n.height - 1),
            DOWN => (x, 0),
            LEFT => (n.width - 1, y),
            _ => (0, y),
        };
        (x < n.width && y < n.height).then_some(Pos { room: next, x, y })
    }
}
