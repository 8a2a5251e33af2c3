//! Pictures show the map in the paper's colours and the trajectories over it.

use envs::render::{self, ObjectKind, Tile};
use envs::{Domain, Env, key_door_treasure, toy_montezuma};
use image::Rgb;
use protocol::{Action, Embedding};

fn e(values: &[i32]) -> Embedding {
    Embedding::new(values).unwrap()
}

/// The colour at the centre of cell (x, y) of a picture with `px`-pixel cells.
fn centre(image: &image::RgbImage, px: u32, x: u32, y: u32) -> Rgb<u8> {
    *image.get_pixel(x * px + px / 2, y * px + px / 2)
}

#[test]
fn a_kdt_state_shows_agent_objects_and_walls_in_the_papers_colours() {
    let env = key_door_treasure::new(None, Some(0)).unwrap();
    let image = env.render_image();
    assert_eq!(image.dimensions(), (17 * 32, 13 * 32));
    let at = |x, y| centre(&image, 32, x, y);
    assert_eq!(at(1, 11), Rgb([128, 128, 128]), "agent gray");
    assert_eq!(at(1, 7), Rgb([214, 39, 40]), "apple red");
    assert_eq!(at(6, 2), Rgb([31, 96, 220]), "key blue");
    assert_eq!(at(8, 5), Rgb([44, 160, 44]), "door green");
    assert_eq!(at(14, 2), Rgb([246, 196, 0]), "treasure yellow");
    assert_eq!(at(0, 0), Rgb([64, 66, 80]), "wall dark");
    assert_eq!(at(3, 3), Rgb([238, 235, 224]), "floor light");
}

#[test]
fn a_trajectory_is_drawn_along_its_cells() {
    let mut env = key_door_treasure::new(None, Some(0)).unwrap();
    let mut trajectory = vec![env.reset(0)];
    for _ in 0..4 {
        trajectory.push(env.step(Action::Discrete(0)).unwrap().embedding);
    }
    let image = render::trajectory_image(env.canvas(), &trajectory);
    let floor = Rgb([238, 235, 224]);
    // The path passes through (1, 9) and the taken apple at (1, 7) is hollow.
    assert_ne!(centre(&image, 32, 1, 9), floor);
    assert_eq!(centre(&image, 32, 3, 9), floor);
    assert_eq!(
        env.canvas().tile(1, 7),
        Tile::Object {
            kind: ObjectKind::Apple,
            taken: true
        }
    );
    let text = render::trajectory_text(env.canvas(), &trajectory);
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows[11], "#S.....A#.......#");
    assert_eq!(rows[7], "#@#.....#.......#");
    assert_eq!(rows[9], "#*#...A.#.......#");
}

#[test]
fn toy_montezuma_draws_all_24_rooms_on_the_level_grid() {
    let env = toy_montezuma::new(None, Some(0)).unwrap();
    // Level places X 1..=9, Y 1..=4; rooms of 11 cells with one cell between them.
    assert_eq!(env.canvas().size(), (9 * 12 - 1, 4 * 12 - 1));
    let text = env.render_text();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 47);
    // The start room (5, 1) is the fifth room of the first row: x from 48.
    assert_eq!(&rows[1][48..59], "D....@....D");
    assert_eq!(text.matches('K').count(), 4);
    assert_eq!(text.matches('D').count(), 4);
    // The goal room (1, 4) is all goal floor.
    assert_eq!(&rows[36][0..11], ":::::::::::");
    assert_eq!(env.canvas().locate(&e(&[15, 0, 0, 0])), Some((0, 36)));
    assert_eq!(env.canvas().locate(&e(&[24, 0, 0, 0])), None);
}

#[test]
fn visits_count_trajectories_per_cell() {
    let env = key_door_treasure::new(None, Some(0)).unwrap();
    let a = vec![e(&[1, 11, 0]), e(&[1, 10, 0]), e(&[1, 11, 0])];
    let b = vec![e(&[1, 11, 0]), e(&[2, 11, 0])];
    let text = render::visits_text(env.canvas(), &[a, b]);
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(&rows[11][..4], "#96.");
    assert_eq!(&rows[10][..3], "#6.");
    let image = render::visits_image(env.canvas(), &[vec![e(&[3, 3, 0])]]);
    assert_ne!(centre(&image, 32, 3, 3), Rgb([238, 235, 224]));
    assert_eq!(centre(&image, 32, 4, 3), Rgb([238, 235, 224]));
}
