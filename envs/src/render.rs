//! Pictures of states, trajectories and sets of trajectories, as PNG images and as text.
//!
//! The colours are the paper's (Fig. 1, 5, 6): agent gray, apple red, key blue, door green,
//! treasure yellow; walls are dark, floor light, traps purple, the goal room pale gold. A
//! trajectory is a path from orange (start) to crimson (end); a set of trajectories (like the
//! buffer in Fig. 5) is a heat map of how many of them visit each cell.
//!
//! Everything draws on a [`Canvas`]: the env as a grid of cells. Toy Montezuma's canvas is
//! the whole level, every room at its place on the level grid.
//!
//! Text legend: [`TEXT_LEGEND`].

use image::{Rgb, RgbImage};
use protocol::Embedding;
use std::fmt;
use std::path::{Path, PathBuf};

/// An object the agent can take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectKind {
    Apple,
    Key,
    Door,
    Treasure,
}

/// What a cell of a canvas shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tile {
    /// Not part of any room (the space between rooms of a level).
    Outside,
    Wall,
    Floor,
    /// Floor of a goal room.
    Goal,
    Trap,
    /// `taken`: already picked up or opened in this episode.
    Object {
        kind: ObjectKind,
        taken: bool,
    },
}

/// An env seen as a grid of cells.
pub trait Canvas {
    /// (width, height) in cells.
    fn size(&self) -> (usize, usize);
    /// The cell at (x, y), `x < width`, `y < height`, in the current state.
    fn tile(&self, x: usize, y: usize) -> Tile;
    /// The cell where an embedding puts the agent, or `None` for an embedding that names no
    /// cell of this canvas.
    fn locate(&self, embedding: &Embedding) -> Option<(usize, usize)>;
}

/// What the characters of the text pictures mean.
pub const TEXT_LEGEND: &str = "@ agent  S start  * path  1-9 visits  # wall  . floor  : goal room  ^ trap  A apple  K key  D door  T treasure  (lower case: taken)";

fn tile_char(tile: Tile) -> char {
    match tile {
        Tile::Outside => ' ',
        Tile::Wall => '#',
        Tile::Floor => '.',
        Tile::Goal => ':',
        Tile::Trap => '^',
        Tile::Object { kind, taken } => {
            let c = match kind {
                ObjectKind::Apple => 'A',
                ObjectKind::Key => 'K',
                ObjectKind::Door => 'D',
                ObjectKind::Treasure => 'T',
            };
            if taken { c.to_ascii_lowercase() } else { c }
        }
    }
}

/// The canvas as characters, with `mark` choosing a character over a cell's own.
fn text(canvas: &dyn Canvas, mark: impl Fn(usize, usize, Tile) -> Option<char>) -> String {
    let (w, h) = canvas.size();
    let mut out = String::with_capacity((w + 1) * h);
    for y in 0..h {
        for x in 0..w {
            let tile = canvas.tile(x, y);
            out.push(mark(x, y, tile).unwrap_or_else(|| tile_char(tile)));
        }
        out.push('\n');
    }
    out
}

/// The state with the agent where `agent` puts it.
pub fn state_text(canvas: &dyn Canvas, agent: &Embedding) -> String {
    let at = canvas.locate(agent);
    text(canvas, |x, y, _| (at == Some((x, y))).then_some('@'))
}

/// The cells a trajectory e_0, e_1, … visits (`*`, objects keep their letter), its start
/// `S` and its end `@`.
pub fn trajectory_text(canvas: &dyn Canvas, trajectory: &[Embedding]) -> String {
    let (w, _) = canvas.size();
    let cells: Vec<(usize, usize)> = trajectory.iter().filter_map(|e| canvas.locate(e)).collect();
    let mut visited = vec![false; w * canvas.size().1];
    for &(x, y) in &cells {
        visited[y * w + x] = true;
    }
    let (start, end) = (cells.first().copied(), cells.last().copied());
    text(canvas, |x, y, tile| {
        if end == Some((x, y)) {
            Some('@')
        } else if start == Some((x, y)) {
            Some('S')
        } else if visited[y * w + x] && !matches!(tile, Tile::Object { .. }) {
            Some('*')
        } else {
            None
        }
    })
}

/// How many of the trajectories visit each cell (row-major), and the largest count.
fn visit_counts<T: AsRef<[Embedding]>>(canvas: &dyn Canvas, trajectories: &[T]) -> (Vec<u32>, u32) {
    let (w, h) = canvas.size();
    let mut counts = vec![0u32; w * h];
    let mut last_seen = vec![usize::MAX; w * h];
    for (i, trajectory) in trajectories.iter().enumerate() {
        for e in trajectory.as_ref() {
            if let Some((x, y)) = canvas.locate(e) {
                let cell = y * w + x;
                if last_seen[cell] != i {
                    last_seen[cell] = i;
                    counts[cell] += 1;
                }
            }
        }
    }
    let max = counts.iter().copied().max().unwrap_or(0);
    (counts, max)
}

/// Fraction 0..=1 of the heat scale for a count; logarithmic so rarely visited cells show.
fn heat(count: u32, max: u32) -> f32 {
    if count == 0 || max == 0 {
        0.0
    } else {
        ((1.0 + count as f32).ln() / (1.0 + max as f32).ln()).clamp(0.0, 1.0)
    }
}

/// Which cells a set of trajectories visits, as digits 1–9 growing with the number of
/// trajectories through the cell (objects keep their letter).
pub fn visits_text<T: AsRef<[Embedding]>>(canvas: &dyn Canvas, trajectories: &[T]) -> String {
    let (w, _) = canvas.size();
    let (counts, max) = visit_counts(canvas, trajectories);
    text(canvas, |x, y, tile| {
        let count = counts[y * w + x];
        (count > 0 && !matches!(tile, Tile::Object { .. })).then(|| {
            let digit = 1 + (heat(count, max) * 8.0).round() as u32;
            char::from_digit(digit.min(9), 10).unwrap_or('9')
        })
    })
}

const OUTSIDE: Rgb<u8> = Rgb([28, 30, 38]);
const WALL: Rgb<u8> = Rgb([64, 66, 80]);
const FLOOR: Rgb<u8> = Rgb([238, 235, 224]);
const FLOOR_LINE: Rgb<u8> = Rgb([220, 215, 200]);
const GOAL: Rgb<u8> = Rgb([250, 232, 150]);
const TRAP: Rgb<u8> = Rgb([142, 78, 186]);
const AGENT: Rgb<u8> = Rgb([128, 128, 128]);
const APPLE: Rgb<u8> = Rgb([214, 39, 40]);
const KEY: Rgb<u8> = Rgb([31, 96, 220]);
const DOOR: Rgb<u8> = Rgb([44, 160, 44]);
const TREASURE: Rgb<u8> = Rgb([246, 196, 0]);
const INK: Rgb<u8> = Rgb([30, 30, 30]);
const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const PATH_START: Rgb<u8> = Rgb([255, 150, 20]);
const PATH_END: Rgb<u8> = Rgb([190, 20, 70]);
/// Heat scale from few to many visits (yellow, orange, brown).
const HEAT: [Rgb<u8>; 4] = [
    Rgb([255, 240, 170]),
    Rgb([254, 190, 80]),
    Rgb([226, 110, 20]),
    Rgb([140, 45, 4]),
];

fn object_colour(kind: ObjectKind) -> Rgb<u8> {
    match kind {
        ObjectKind::Apple => APPLE,
        ObjectKind::Key => KEY,
        ObjectKind::Door => DOOR,
        ObjectKind::Treasure => TREASURE,
    }
}

fn mix(a: Rgb<u8>, b: Rgb<u8>, t: f32) -> Rgb<u8> {
    let t = t.clamp(0.0, 1.0);
    Rgb(std::array::from_fn(|i| {
        (f32::from(a.0[i]) * (1.0 - t) + f32::from(b.0[i]) * t).round() as u8
    }))
}

fn heat_colour(t: f32) -> Rgb<u8> {
    let scaled = t.clamp(0.0, 1.0) * (HEAT.len() - 1) as f32;
    let i = (scaled.floor() as usize).min(HEAT.len() - 2);
    mix(HEAT[i], HEAT[i + 1], scaled - i as f32)
}

/// An image of a canvas, `px` pixels per cell.
struct Painter {
    image: RgbImage,
    px: u32,
}

impl Painter {
    /// Cells as large as fit in about 1400 × 1000 pixels, 6 to 32 pixels each.
    fn new(canvas: &dyn Canvas) -> Painter {
        let (w, h) = canvas.size();
        let (w, h) = (w.max(1) as u32, h.max(1) as u32);
        let px = (1400 / w).min(1000 / h).clamp(6, 32);
        Painter {
            image: RgbImage::from_pixel(w * px, h * px, OUTSIDE),
            px,
        }
    }

    fn rect(&mut self, x0: u32, y0: u32, w: u32, h: u32, colour: Rgb<u8>) {
        let (iw, ih) = self.image.dimensions();
        for y in y0..(y0 + h).min(ih) {
            for x in x0..(x0 + w).min(iw) {
                self.image.put_pixel(x, y, colour);
            }
        }
    }

    fn cell(&mut self, x: usize, y: usize, colour: Rgb<u8>) {
        let px = self.px;
        self.rect(x as u32 * px, y as u32 * px, px, px, colour);
    }

    /// A square inside the cell, `margin` pixels from its edges.
    fn square(&mut self, x: usize, y: usize, margin: u32, colour: Rgb<u8>) {
        let px = self.px;
        let side = px.saturating_sub(2 * margin).max(1);
        self.rect(
            x as u32 * px + margin,
            y as u32 * px + margin,
            side,
            side,
            colour,
        );
    }

    /// A framed square: `ink` border of `frame` pixels around `colour`.
    fn framed_square(&mut self, x: usize, y: usize, colour: Rgb<u8>, ink: Rgb<u8>) {
        let margin = self.px / 7;
        let frame = (self.px / 14).max(1);
        self.square(x, y, margin, ink);
        self.square(x, y, margin + frame, colour);
    }

    /// A hollow square: what is left of an object once taken.
    fn hollow_square(&mut self, x: usize, y: usize, colour: Rgb<u8>, inside: Rgb<u8>) {
        let margin = self.px / 7;
        let frame = (self.px / 8).max(1);
        self.square(x, y, margin, colour);
        self.square(x, y, margin + frame, inside);
    }

    fn centre(&self, (x, y): (usize, usize)) -> (f32, f32) {
        let px = self.px as f32;
        ((x as f32 + 0.5) * px, (y as f32 + 0.5) * px)
    }

    fn disc(&mut self, (cx, cy): (f32, f32), r: f32, colour: Rgb<u8>) {
        let (iw, ih) = self.image.dimensions();
        let x0 = (cx - r).floor().max(0.0) as u32;
        let y0 = (cy - r).floor().max(0.0) as u32;
        let x1 = ((cx + r).ceil() as u32).min(iw.saturating_sub(1));
        let y1 = ((cy + r).ceil() as u32).min(ih.saturating_sub(1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.image.put_pixel(x, y, colour);
                }
            }
        }
    }

    fn segment(&mut self, a: (f32, f32), b: (f32, f32), r: f32, colour: Rgb<u8>) {
        let length = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let stamps = (length * 2.0).ceil().max(1.0) as usize;
        for i in 0..=stamps {
            let t = i as f32 / stamps as f32;
            self.disc((a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t), r, colour);
        }
    }

    /// Walls, floor, traps, the goal room; `floor` may recolour floor-like cells (heat).
    fn background(&mut self, canvas: &dyn Canvas, floor: impl Fn(usize, usize) -> Option<Rgb<u8>>) {
        let (w, h) = canvas.size();
        let lines = self.px >= 12;
        for y in 0..h {
            for x in 0..w {
                let tile = canvas.tile(x, y);
                let base = match tile {
                    Tile::Outside => continue,
                    Tile::Wall => WALL,
                    Tile::Trap => TRAP,
                    Tile::Goal => GOAL,
                    Tile::Floor | Tile::Object { .. } => FLOOR,
                };
                let colour = match tile {
                    Tile::Wall | Tile::Trap => base,
                    _ => floor(x, y).unwrap_or(base),
                };
                self.cell(x, y, colour);
                if lines && !matches!(tile, Tile::Wall | Tile::Trap) {
                    let (px, x0, y0) = (self.px, x as u32 * self.px, y as u32 * self.px);
                    let line = mix(colour, FLOOR_LINE, 0.6);
                    self.rect(x0 + px - 1, y0, 1, px, line);
                    self.rect(x0, y0 + px - 1, px, 1, line);
                }
            }
        }
    }

    /// Objects as squares in their colours; taken ones hollow.
    fn objects(&mut self, canvas: &dyn Canvas) {
        let (w, h) = canvas.size();
        for y in 0..h {
            for x in 0..w {
                if let Tile::Object { kind, taken } = canvas.tile(x, y) {
                    if taken {
                        let inside = *self.image.get_pixel(
                            x as u32 * self.px + self.px / 2,
                            y as u32 * self.px + self.px / 2,
                        );
                        self.hollow_square(x, y, object_colour(kind), inside);
                    } else {
                        self.framed_square(x, y, object_colour(kind), INK);
                    }
                }
            }
        }
    }

    fn agent(&mut self, at: (usize, usize)) {
        self.framed_square(at.0, at.1, AGENT, INK);
    }
}

/// The state with the agent where `agent` puts it.
pub fn state_image(canvas: &dyn Canvas, agent: &Embedding) -> RgbImage {
    let mut p = Painter::new(canvas);
    p.background(canvas, |_, _| None);
    p.objects(canvas);
    if let Some(at) = canvas.locate(agent) {
        p.agent(at);
    }
    p.image
}

/// A trajectory e_0, e_1, … as a path from orange to crimson over the map, its start ringed
/// and the agent at its end.
pub fn trajectory_image(canvas: &dyn Canvas, trajectory: &[Embedding]) -> RgbImage {
    let mut p = Painter::new(canvas);
    p.background(canvas, |_, _| None);
    p.objects(canvas);
    let cells: Vec<(usize, usize)> = trajectory.iter().filter_map(|e| canvas.locate(e)).collect();
    let radius = (p.px as f32 / 7.0).max(1.0);
    let last = cells.len().saturating_sub(1).max(1) as f32;
    for (i, pair) in cells.windows(2).enumerate() {
        let colour = mix(PATH_START, PATH_END, i as f32 / last);
        let (a, b) = (p.centre(pair[0]), p.centre(pair[1]));
        p.segment(a, b, radius, colour);
    }
    if let Some(&start) = cells.first() {
        let centre = p.centre(start);
        p.disc(centre, p.px as f32 * 0.32, INK);
        p.disc(centre, p.px as f32 * 0.22, WHITE);
    }
    if let Some(&end) = cells.last() {
        p.agent(end);
    }
    p.image
}

/// Which cells a set of trajectories visits (the buffer pictures of Fig. 5): the more
/// trajectories through a cell, the darker its heat colour.
pub fn visits_image<T: AsRef<[Embedding]>>(canvas: &dyn Canvas, trajectories: &[T]) -> RgbImage {
    let (w, _) = canvas.size();
    let (counts, max) = visit_counts(canvas, trajectories);
    let mut p = Painter::new(canvas);
    p.background(canvas, |x, y| {
        let count = counts[y * w + x];
        (count > 0).then(|| heat_colour(heat(count, max)))
    });
    p.objects(canvas);
    p.image
}

/// A picture could not be written.
#[derive(Debug)]
pub struct RenderError {
    pub path: PathBuf,
    pub error: image::ImageError,
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cannot write picture {}: {}; check that its directory exists and is writable",
            self.path.display(),
            self.error
        )
    }
}

impl std::error::Error for RenderError {}

/// Writes `image` as a PNG file.
pub fn save_png(image: &RgbImage, path: &Path) -> Result<(), RenderError> {
    image
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|error| RenderError {
            path: path.to_owned(),
            error,
        })
}
