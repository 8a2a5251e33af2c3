//! Montezuma's Revenge on the real ALE with the real ROM (feature `atari`; the ROM from
//! deploy/fetch-atari.sh): the start, determinism, no-op frames, the time limit, game over
//! and the observation, as MONTEZUMA.md sets them.
#![cfg(feature = "atari")]

use envs::montezuma::{self, Montezuma, ram};
use envs::{Domain, Env, EnvError, StepError, make_env};
use protocol::Action;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const NOOP: Action = Action::Discrete(0);
const LEFT: Action = Action::Discrete(4);

fn env() -> Montezuma {
    Montezuma::new(None, None).expect("the ROM from deploy/fetch-atari.sh")
}

fn random_actions(seed: u64, n: usize) -> Vec<Action> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| Action::Discrete(rng.random_range(0..montezuma::ACTIONS)))
        .collect()
}

#[test]
fn the_game_starts_in_room_1_at_the_top_with_six_lives() {
    let mut env = env();
    env.fix_noops(0);
    let e0 = env.reset(0);
    assert_eq!(e0.values(), &[0, 1, 4, 7, 0]);
    let r = env.ram();
    assert_eq!((r[ram::ROOM], r[ram::X], r[ram::Y]), (1, 77, 235));
    assert_eq!(env.lives(), 6);
    assert_eq!(env.elapsed(), 0);
    assert_eq!(env.action_space(), envs::ActionSpace::Discrete { n: 18 });
}

#[test]
fn the_same_actions_give_the_same_ram_and_frames_in_another_emulator() {
    let actions = random_actions(3, 400);
    let run = |env: &mut Montezuma| {
        env.reset(11);
        actions
            .iter()
            .map_while(|&a| {
                let step = env.step(a).ok()?;
                Some((*env.ram(), env.newest_frame().to_vec(), step.reward))
            })
            .collect::<Vec<_>>()
    };
    let (mut a, mut b) = (env(), env());
    let first = run(&mut a);
    assert!(first.len() > 50);
    assert_eq!(first, run(&mut b));
    // A saved state replays the same future.
    a.reset(11);
    for &action in &actions[..30] {
        a.step(action).unwrap();
    }
    let saved = a.snapshot();
    let ahead: Vec<_> = actions[30..60]
        .iter()
        .map(|&x| a.step(x).map(|s| s.embedding))
        .collect();
    a.restore(&saved);
    let again: Vec<_> = actions[30..60]
        .iter()
        .map(|&x| a.step(x).map(|s| s.embedding))
        .collect();
    assert_eq!(ahead, again);
}

#[test]
fn a_seed_draws_0_to_30_raw_noop_frames_that_are_not_steps() {
    let mut fixed = env();
    let ram_after = |env: &mut Montezuma, n: usize| {
        env.fix_noops(n);
        env.reset(0);
        *env.ram()
    };
    let by_count: Vec<_> = (0..=30).map(|n| ram_after(&mut fixed, n)).collect();
    assert_ne!(by_count[0], by_count[30], "no-op frames move the game on");
    let mut drawn = env();
    let mut counts = std::collections::BTreeSet::new();
    for seed in 0..12 {
        drawn.reset(seed);
        assert_eq!(drawn.elapsed(), 0);
        let n = ChaCha8Rng::seed_from_u64(seed).random_range(0..=montezuma::NOOP_MAX);
        assert_eq!(*drawn.ram(), by_count[n], "seed {seed} draws {n} no-ops");
        counts.insert(n);
    }
    assert!(counts.len() > 3, "the draws vary: {counts:?}");
}

#[test]
fn an_episode_ends_after_4500_steps_and_refuses_more() {
    let mut env = env();
    env.reset(0);
    for t in 1..=montezuma::TIME_LIMIT {
        let step = env.step(NOOP).unwrap();
        assert_eq!(step.done, t == montezuma::TIME_LIMIT, "step {t}");
    }
    assert_eq!(env.lives(), 6, "standing still at the start is safe");
    assert_eq!(env.step(NOOP), Err(StepError::EpisodeOver { steps: 4_500 }));
}

#[test]
fn walking_off_the_ledge_loses_every_life_and_ends_the_game() {
    let mut env = env();
    env.fix_noops(0);
    env.reset(0);
    let mut lives_seen = vec![env.lives()];
    while !env.is_done() {
        env.step(LEFT).unwrap();
        if *lives_seen.last().unwrap() != env.lives() {
            lives_seen.push(env.lives());
        }
    }
    assert!(env.elapsed() < montezuma::TIME_LIMIT, "ended by game over");
    assert!(lives_seen.len() >= 6, "lives seen: {lives_seen:?}");
    assert_eq!(&lives_seen[..6], &[6, 5, 4, 3, 2, 1]);
    // A lost life does not end the episode: six falls did.
    assert!(env.elapsed() > 6 * 20, "{} steps", env.elapsed());
}

#[test]
fn the_observation_is_four_84_by_84_grey_frames() {
    let mut env = env();
    env.fix_noops(0);
    env.reset(0);
    assert_eq!(env.observation_shape(), Some([4, 84, 84]));
    let mut o = vec![0u8; 4 * 84 * 84];
    env.write_observation(&mut o);
    let channel = |o: &[u8], c: usize| o[c * 84 * 84..(c + 1) * 84 * 84].to_vec();
    assert_eq!(
        channel(&o, 0),
        channel(&o, 3),
        "a reset stacks its frame four times"
    );
    assert!(o.iter().any(|&v| v != o[0]), "the screen shows something");
    for _ in 0..4 {
        env.step(Action::Discrete(5)).unwrap(); // DOWN the ladder
    }
    env.write_observation(&mut o);
    assert_ne!(
        channel(&o, 0),
        channel(&o, 3),
        "Joe moved between the oldest and newest"
    );
    assert_eq!(
        channel(&o, 3),
        env.newest_frame(),
        "the newest frame is last"
    );
}

#[test]
fn a_wrong_rom_is_one_line_naming_path_and_fix() {
    let dir = std::env::temp_dir().join(format!("dtsil-bad-rom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(montezuma::rom::FILE_NAME);
    std::fs::write(&path, vec![7u8; 8192]).unwrap();
    let Err(error) = Montezuma::new(Some(&path), None) else {
        panic!("a wrong ROM was loaded");
    };
    assert!(matches!(error, EnvError::Rom(_)));
    let line = error.to_string();
    assert!(
        line.contains(&path.display().to_string()) && line.contains("md5"),
        "{line}"
    );
    assert!(line.contains("deploy/fetch-atari.sh"), "{line}");
    // The default ROM makes the env by name.
    assert_eq!(
        make_env("montezuma", None, None).unwrap().name(),
        "montezuma"
    );
}
