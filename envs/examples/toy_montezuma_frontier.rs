//! How far a Toy Montezuma buffer's trajectories are from the best each of their states allows:
//! for each buffer entry, the fewest steps that reach its state from the map's start, and the
//! best return still reachable from where its trajectory ends within the 1,000-step time limit
//! (exhaustive search, `envs::search`); and how many steps an agent that walks the trajectory
//! needs to complete it as a demonstration when Eq. 1's u takes the farthest match within Δt
//! (`dtsil.demo_match`), which cuts the trajectory's loops of up to Δt steps. It tells whether
//! the frontier can still reach 11,600 or must first wait for shorter trajectories.
//!
//! Input: JSON lines, each the answer of `dtsil-probe --run RUN entry E --json` (the entry's
//! start e_0 after the warm-up and its steps), e.g. every entry at 1,000 or more:
//!
//! ```text
//! dtsil-probe --run RUN top 8000 --json | grep -o '"embedding":\[[^]]*\]' | grep -o '[0-9,-]*' \
//!   | awk -F, '$4 >= 1000' | while read e; do dtsil-probe --run RUN entry "$e" --json; done > E.jsonl
//! cargo run --release -p envs --example toy_montezuma_frontier -- E.jsonl [DELTA_T]
//! ```
//!
//! Output: one line per group of entries with the same return level, room and objects
//! taken, in the order the trajectory took them. Δt defaults to Table 2's 4.

use envs::grid::{GridEnv, GridState};
use envs::search::search;
use envs::{Domain, Env, toy_montezuma};
use protocol::{Action, Embedding};
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::io::BufRead;

/// The 11,600 of Fig. 6: every key, every door, the treasure room.
const BEST_RETURN: i32 = 11_600;

/// One buffer entry replayed: its state where the trajectory ends and its length.
struct Replayed {
    env: GridEnv,
    embedding: Embedding,
    length: usize,
    /// Steps to complete the trajectory as a demonstration, walking to e^g_{u+1} at each
    /// step with u at the farthest match within Δt.
    followed: usize,
    /// The objects taken, as "K<room>" and "D<room>" in the order taken.
    taken: String,
}

/// Warm-up actions that put the agent on `start` (the entry keeps e_0, not its warm-up).
fn warmup_to(env: &mut GridEnv, start: &Embedding) -> Option<Vec<u32>> {
    let count = env.warmup();
    (0..5u32.pow(count as u32)).find_map(|code| {
        let actions: Vec<u32> = (0..count).map(|i| code / 5u32.pow(i as u32) % 5).collect();
        (env.reset_with_warmup(actions.iter().copied()) == *start).then_some(actions)
    })
}

fn embedding_of(value: &Value) -> Result<Embedding, String> {
    let values: Vec<i32> = value
        .as_array()
        .ok_or("an embedding is not an array")?
        .iter()
        .map(|v| {
            v.as_i64()
                .map(|v| v as i32)
                .ok_or("an embedding value is not an integer")
        })
        .collect::<Result<_, _>>()?;
    Embedding::new(&values).map_err(|e| e.to_string())
}

/// Steps an agent needs to complete `demo` if at each step it moves to e^g_{u+1} and u
/// advances to the farthest j ≤ Δt with e^g_{u+j} = e^g_{u+1} (Eq. 1, `DemoMatch::Farthest`).
fn followed_by_farthest_match(demo: &[Embedding], delta_t: usize) -> usize {
    let (mut u, mut steps) = (0, 0);
    while u + 1 < demo.len() {
        let next = demo[u + 1];
        u = (u + 1..=(u + delta_t).min(demo.len() - 1))
            .rev()
            .find(|&j| demo[j] == next)
            .unwrap_or(u + 1);
        steps += 1;
    }
    steps
}

fn replay(entry: &Value, delta_t: usize) -> Result<Replayed, String> {
    let mut env = toy_montezuma::new(None, None).map_err(|e| e.to_string())?;
    let start = embedding_of(&entry["start"])?;
    let warmup = warmup_to(&mut env, &start).ok_or("no warm-up reaches the entry's start")?;
    env.reset_with_warmup(warmup);
    let steps = entry["steps"].as_array().ok_or("the entry has no steps")?;
    let mut taken = Vec::new();
    let mut demo = vec![start];
    for step in steps {
        let action = step["action"].as_u64().ok_or("a step has no action")? as u32;
        let transition = env
            .step(Action::Discrete(action))
            .map_err(|e| e.to_string())?;
        demo.push(transition.embedding);
        let room = transition.embedding.values()[0];
        match transition.reward as i32 {
            100 => taken.push(format!("K{room}")),
            300 => taken.push(format!("D{room}")),
            _ => {}
        }
    }
    let embedding = embedding_of(&entry["embedding"])?;
    if env.embedding() != embedding {
        return Err(format!(
            "the replay ends at {:?}, the entry is {:?}",
            env.embedding().values(),
            embedding.values()
        ));
    }
    Ok(Replayed {
        env,
        embedding,
        length: steps.len(),
        followed: followed_by_farthest_match(&demo, delta_t),
        taken: taken.join(" "),
    })
}

/// The fewest steps from the map's start (no warm-up) to each state: embedding and objects
/// taken, since one embedding stands for states that took different doors.
fn fewest_steps_from_start() -> Result<HashMap<(Embedding, u64), u32>, String> {
    let mut env = toy_montezuma::new(None, Some(0)).map_err(|e| e.to_string())?;
    env.reset_with_warmup([]);
    let tree = search(&env, env.time_limit());
    let mut fewest = HashMap::new();
    for reached in tree.reached() {
        let GridState {
            pos,
            return_so_far,
            steps,
            taken,
            ..
        } = reached.state;
        let e = Embedding::new(&[
            i32::from(pos.room),
            i32::from(pos.x),
            i32::from(pos.y),
            return_so_far,
        ])
        .expect("4 integers");
        let best = fewest.entry((e, taken)).or_insert(steps);
        *best = (*best).min(steps);
    }
    Ok(fewest)
}

#[derive(Default)]
struct Group {
    entries: usize,
    lengths: (usize, usize),
    followed: (usize, usize),
    fewest_from_start: Option<u32>,
    best_reachable: i32,
    can_reach_best: usize,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let usage =
        "usage: toy_montezuma_frontier ENTRIES.jsonl [DELTA_T] (dtsil-probe entry --json lines)";
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or(usage)?;
    let delta_t: usize = args
        .next()
        .map_or(Ok(4), |d| d.parse())
        .map_err(|_| usage)?;
    let fewest = fewest_steps_from_start()?;
    let mut groups: BTreeMap<(i32, i32, String), Group> = BTreeMap::new();
    let file = std::io::BufReader::new(std::fs::File::open(&path)?);
    for line in file.lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let entry: Value = serde_json::from_str(&line)?;
        let replayed = replay(&entry, delta_t)?;
        let remaining = replayed.env.time_limit() - replayed.env.elapsed();
        let best = search(&replayed.env, remaining).best().state.return_so_far;
        let v = replayed.embedding.values();
        let group = groups.entry((v[3], v[0], replayed.taken)).or_insert(Group {
            lengths: (usize::MAX, 0),
            followed: (usize::MAX, 0),
            best_reachable: i32::MIN,
            ..Group::default()
        });
        group.entries += 1;
        group.lengths = (
            group.lengths.0.min(replayed.length),
            group.lengths.1.max(replayed.length),
        );
        group.followed = (
            group.followed.0.min(replayed.followed),
            group.followed.1.max(replayed.followed),
        );
        if let Some(&f) = fewest.get(&(replayed.embedding, replayed.env.state().taken)) {
            group.fewest_from_start = Some(group.fewest_from_start.map_or(f, |g| g.min(f)));
        }
        group.best_reachable = group.best_reachable.max(best);
        group.can_reach_best += usize::from(best >= BEST_RETURN);
    }
    println!(
        "return\troom\ttaken\tentries\tlengths\tfollowed (farthest match, Δt {delta_t})\tfewest from start\tbest reachable\tentries that can reach {BEST_RETURN}"
    );
    for ((level, room, taken), g) in &groups {
        println!(
            "{level}\t{room}\t{taken}\t{}\t{}-{}\t{}-{}\t{}\t{}\t{}",
            g.entries,
            g.lengths.0,
            g.lengths.1,
            g.followed.0,
            g.followed.1,
            g.fewest_from_start
                .map_or("-".to_string(), |f| f.to_string()),
            g.best_reachable,
            g.can_reach_best
        );
    }
    Ok(())
}
