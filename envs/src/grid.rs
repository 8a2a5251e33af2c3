//! The grid world under both grid domains of the paper: Key-Door-Treasure (§4.2, one room)
//! and Toy Montezuma's Revenge (§4.3, rooms on a level grid). The two differ only in their
//! map format, rewards, time limit, warm-up and embedding layout ([`Domain`]); the rules of
//! movement, keys, doors, traps and goals are one implementation here.
//!
//! The level is compiled once into flat arrays shared by every env of a process; the state
//! of an episode is a few integers (objects taken are a bitmask), so a step allocates nothing.

use super::{ActionSpace, Env, StepError, Transition};
use crate::render::{Canvas, ObjectKind, Tile};
use protocol::{Action, Embedding};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::sync::Arc;

/// The five actions of both grid domains (Table 3): 0 up, 1 down, 2 left, 3 right, 4 no-op.
pub const ACTION_COUNT: u32 = 5;
const UP: u32 = 0;
const DOWN: u32 = 1;
const LEFT: u32 = 2;
const RIGHT: u32 = 3;

/// The most objects (keys, doors, apples, treasures) a level may hold: one bit each.
pub const MAX_OBJECTS: usize = 64;
/// The most rooms a level may hold.
pub const MAX_ROOMS: usize = u16::MAX as usize;

/// What a cell of a room holds at the start of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Cell {
    Floor,
    Wall,
    /// Ends the episode, no reward (Toy Montezuma: one life).
    Trap,
    Apple,
    /// Picked up and held; opens one door.
    Key,
    /// A wall unless a key is held; entering uses the key up and leaves the cell open.
    Door,
    /// Ends the episode with its reward (Key-Door-Treasure).
    Treasure,
}

impl Cell {
    fn is_object(self) -> bool {
        matches!(self, Cell::Apple | Cell::Key | Cell::Door | Cell::Treasure)
    }
}

/// The reward of each object, and of entering a goal room.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rewards {
    pub apple: i32,
    pub key: i32,
    pub door: i32,
    pub treasure: i32,
    pub goal_room: i32,
}

impl Rewards {
    fn of(&self, cell: Cell) -> i32 {
        match cell {
            Cell::Apple => self.apple,
            Cell::Key => self.key,
            Cell::Door => self.door,
            Cell::Treasure => self.treasure,
            Cell::Floor | Cell::Wall | Cell::Trap => 0,
        }
    }
}

/// A room as a map file describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RoomSpec {
    /// (X, Y) on the level grid; rooms at X±1 or Y±1 are neighbours.
    pub place: (u8, u8),
    pub width: usize,
    pub height: usize,
    /// Row-major, `width * height` cells.
    pub cells: Vec<Cell>,
    /// Entering this room ends the episode with the goal reward.
    pub goal: bool,
}

/// A cell of the level: room index (file order) and position in the room.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Pos {
    pub room: u16,
    pub x: u16,
    pub y: u16,
}

const NO_ROOM: u16 = u16::MAX;
const NO_CELL: u32 = u32::MAX;

#[derive(Debug)]
struct Room {
    place: (u8, u8),
    width: u16,
    height: u16,
    /// Index of the room's first cell in [`Level::cells`].
    offset: u32,
    /// The rooms entered by moving up, down, left, right off an edge.
    neighbours: [u16; 4],
    goal: bool,
    /// Top-left cell of the room on the picture of the whole level.
    canvas_origin: (usize, usize),
}

/// A compiled level: all rooms' cells in one flat array.
#[derive(Debug)]
pub struct Level {
    rooms: Vec<Room>,
    cells: Vec<Cell>,
    /// For object cells, the object's bit in [`GridState::taken`].
    object_bit: Vec<u8>,
    /// For each cell, its room.
    cell_room: Vec<u16>,
    objects: Vec<(Cell, Pos)>,
    start: Pos,
    rewards: Rewards,
    max_return: i32,
    place_min: (u8, u8),
    place_span: (u8, u8),
    canvas_size: (usize, usize),
    /// For each cell of the picture, the level cell shown there.
    canvas_cells: Vec<u32>,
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

    fn index(&self, pos: Pos) -> usize {
        let room = &self.rooms[usize::from(pos.room)];
        room.offset as usize + usize::from(pos.y) * usize::from(room.width) + usize::from(pos.x)
    }

    /// Where `action` leads from `pos`, before the content of that cell is considered:
    /// inside the room, or off its edge into the neighbouring room at the opposite edge in
    /// the same row or column. `None` when the agent stays put (no-op, or no room there,
    /// or that row or column does not exist in a smaller neighbour).
    fn target(&self, pos: Pos, action: u32) -> Option<Pos> {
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

/// Everything that changes during an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GridState {
    pub pos: Pos,
    pub keys: u32,
    /// Bit i set: object i of [`Level::objects`] is taken (key picked up, door opened, …).
    pub taken: u64,
    /// The return so far, Σ r_t, as the embedding carries it.
    pub return_so_far: i32,
    pub steps: u32,
    pub done: bool,
}

impl GridState {
    fn start(level: &Level) -> GridState {
        GridState {
            pos: level.start,
            keys: 0,
            taken: 0,
            return_so_far: 0,
            steps: 0,
            done: false,
        }
    }
}

/// The parts of a grid domain that are not the map (Table 3).
#[derive(Debug)]
pub struct Domain {
    pub name: &'static str,
    pub time_limit: usize,
    /// Random actions before step 0 by default.
    pub warmup: usize,
    /// The embedding is (room, x, y, Σr) rather than (x, y, Σr).
    pub room_in_embedding: bool,
}

/// A grid-domain env: a shared level plus the state of one episode. Cloning copies the
/// episode and shares the level.
#[derive(Debug, Clone)]
pub struct GridEnv {
    level: Arc<Level>,
    domain: &'static Domain,
    warmup: usize,
    state: GridState,
}

impl GridEnv {
    pub fn new(level: Arc<Level>, domain: &'static Domain, warmup: Option<usize>) -> GridEnv {
        let state = GridState::start(&level);
        GridEnv {
            level,
            domain,
            warmup: warmup.unwrap_or(domain.warmup),
            state,
        }
    }

    pub fn level(&self) -> &Level {
        &self.level
    }

    pub fn state(&self) -> GridState {
        self.state
    }

    /// Starts an episode after the given warm-up actions (values outside 0..5 stay put).
    ///
    /// The warm-up moves the agent under the usual rules, so an object it touches is taken,
    /// but earns nothing; a warm-up action that would end the episode (trap, treasure, goal
    /// room) is not taken, so every episode starts alive with its full time limit.
    pub fn reset_with_warmup(&mut self, actions: impl IntoIterator<Item = u32>) -> Embedding {
        self.state = GridState::start(&self.level);
        for action in actions {
            let before = self.state;
            let (_, ends) = self.apply(action);
            if ends {
                self.state = before;
            }
        }
        self.state.return_so_far = 0;
        self.embedding()
    }

    /// The rules of one move; returns (reward, whether the episode ends).
    #[inline]
    fn apply(&mut self, action: u32) -> (i32, bool) {
        let level = &*self.level;
        let state = &mut self.state;
        let Some(target) = level.target(state.pos, action) else {
            return (0, false);
        };
        let index = level.index(target);
        let cell = level.cells[index];
        let mut reward = 0;
        let mut ends = false;
        match cell {
            Cell::Wall => return (0, false),
            Cell::Floor => {}
            Cell::Trap => ends = true,
            Cell::Apple | Cell::Key | Cell::Door | Cell::Treasure => {
                let bit = 1u64 << level.object_bit[index];
                if state.taken & bit == 0 {
                    match cell {
                        Cell::Door if state.keys == 0 => return (0, false),
                        Cell::Door => state.keys -= 1,
                        Cell::Key => state.keys += 1,
                        Cell::Treasure => ends = true,
                        _ => {}
                    }
                    state.taken |= bit;
                    reward = level.rewards.of(cell);
                }
            }
        }
        if target.room != state.pos.room && level.rooms[usize::from(target.room)].goal {
            reward += level.rewards.goal_room;
            ends = true;
        }
        state.pos = target;
        (reward, ends)
    }

    fn embedding_of(&self, state: &GridState) -> Embedding {
        let Pos { room, x, y } = state.pos;
        let (x, y, r) = (i32::from(x), i32::from(y), state.return_so_far);
        let made = if self.domain.room_in_embedding {
            Embedding::new(&[i32::from(room), x, y, r])
        } else {
            Embedding::new(&[x, y, r])
        };
        made.expect("grid embeddings hold at most 4 integers")
    }

    /// The position an embedding of this env names, if it names one of the level.
    pub fn position_of(&self, embedding: &Embedding) -> Option<Pos> {
        let v = embedding.values();
        let (room, x, y) = match (self.domain.room_in_embedding, v) {
            (true, &[room, x, y, _]) => (room, x, y),
            (false, &[x, y, _]) => (0, x, y),
            _ => return None,
        };
        let room = u16::try_from(room).ok()?;
        if usize::from(room) >= self.level.rooms.len() {
            return None;
        }
        let (w, h) = self.level.room_size(room);
        let x = u16::try_from(x).ok().filter(|&x| usize::from(x) < w)?;
        let y = u16::try_from(y).ok().filter(|&y| usize::from(y) < h)?;
        Some(Pos { room, x, y })
    }
}

impl Env for GridEnv {
    fn name(&self) -> &'static str {
        self.domain.name
    }

    fn action_space(&self) -> ActionSpace {
        ActionSpace::Discrete { n: ACTION_COUNT }
    }

    fn embedding_dim(&self) -> usize {
        if self.domain.room_in_embedding { 4 } else { 3 }
    }

    /// (x, y, Σr) scaled to 0..1 by the room size and the level's largest return, then x and
    /// y once more as one-hot rows (as wide as the widest room, as tall as the tallest); with
    /// rooms, the room's (X, Y) on the level grid first, scaled by the level's extent, because
    /// the room index alone says nothing about where a room lies. The one-hot part is there
    /// because neighbouring cells differ by only 1/16 in the scaled part: too little for the
    /// policy to tell where it stands, so it learns the demonstration's actions as an
    /// open-loop sequence that fails from every other start.
    fn feature_dim(&self) -> usize {
        let (w, h) = self.level.max_room_size();
        let places = if self.domain.room_in_embedding { 2 } else { 0 };
        places + 3 + w + h
    }

    fn features(&self, embedding: &Embedding, out: &mut [f32]) {
        assert_eq!(
            out.len(),
            self.feature_dim(),
            "features: wrong output length"
        );
        out.fill(0.0);
        let Some(pos) = self.position_of(embedding) else {
            return;
        };
        let scale = |v: u16, span: usize| f32::from(v) / span.max(1) as f32;
        let (w, h) = self.level.room_size(pos.room);
        let return_so_far = embedding.values().last().copied().unwrap_or(0);
        let tail = [
            scale(pos.x, w - 1),
            scale(pos.y, h - 1),
            return_so_far as f32 / self.level.max_return.max(1) as f32,
        ];
        let mut at = 0;
        if self.domain.room_in_embedding {
            let (px, py) = self.level.room_place(pos.room);
            let (min, span) = (self.level.place_min, self.level.place_span);
            out[0] = scale(u16::from(px - min.0), usize::from(span.0));
            out[1] = scale(u16::from(py - min.1), usize::from(span.1));
            at = 2;
        }
        out[at..at + 3].copy_from_slice(&tail);
        let (max_w, _) = self.level.max_room_size();
        let one_hot = at + 3;
        out[one_hot + usize::from(pos.x)] = 1.0;
        out[one_hot + max_w + usize::from(pos.y)] = 1.0;
    }

    fn time_limit(&self) -> usize {
        self.domain.time_limit
    }

    fn warmup(&self) -> usize {
        self.warmup
    }

    fn reset(&mut self, seed: u64) -> Embedding {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let warmup = self.warmup;
        self.reset_with_warmup((0..warmup).map(|_| rng.random_range(0..ACTION_COUNT)))
    }

    #[inline]
    fn step(&mut self, action: Action) -> Result<Transition, StepError> {
        if self.state.done {
            return Err(StepError::EpisodeOver {
                steps: self.state.steps as usize,
            });
        }
        let a = match action {
            Action::Discrete(a) if a < ACTION_COUNT => a,
            _ => {
                return Err(StepError::InvalidAction {
                    action,
                    space: self.action_space(),
                });
            }
        };
        let (reward, ends) = self.apply(a);
        let state = &mut self.state;
        state.steps += 1;
        state.return_so_far += reward;
        state.done = ends || state.steps as usize >= self.domain.time_limit;
        Ok(Transition {
            embedding: self.embedding_of(&self.state),
            reward: reward as f32,
            done: self.state.done,
        })
    }

    fn embedding(&self) -> Embedding {
        self.embedding_of(&self.state)
    }

    fn elapsed(&self) -> usize {
        self.state.steps as usize
    }

    fn is_done(&self) -> bool {
        self.state.done
    }

    fn canvas(&self) -> &dyn Canvas {
        self
    }
}

impl Canvas for GridEnv {
    fn size(&self) -> (usize, usize) {
        self.level.canvas_size
    }

    fn tile(&self, x: usize, y: usize) -> Tile {
        let level = &*self.level;
        let index = level.canvas_cells[y * level.canvas_size.0 + x];
        if index == NO_CELL {
            return Tile::Outside;
        }
        let index = index as usize;
        let taken = self.state.taken & (1u64 << level.object_bit[index]) != 0;
        let object = |kind| Tile::Object { kind, taken };
        match level.cells[index] {
            Cell::Wall => Tile::Wall,
            Cell::Trap => Tile::Trap,
            Cell::Apple => object(ObjectKind::Apple),
            Cell::Key => object(ObjectKind::Key),
            Cell::Door => object(ObjectKind::Door),
            Cell::Treasure => object(ObjectKind::Treasure),
            Cell::Floor if level.rooms[usize::from(level.cell_room[index])].goal => Tile::Goal,
            Cell::Floor => Tile::Floor,
        }
    }

    fn locate(&self, embedding: &Embedding) -> Option<(usize, usize)> {
        let pos = self.position_of(embedding)?;
        let origin = self.level.rooms[usize::from(pos.room)].canvas_origin;
        Some((origin.0 + usize::from(pos.x), origin.1 + usize::from(pos.y)))
    }
}
