//! What an Atari episode's frames cost the buffer service: the bytes `protocol::FramePacker`
//! keeps (each carried frame LZ4-compressed on its own) against the raw stacks, for the
//! key-and-door route and for random play.
//!
//! `cargo run --release -p envs --features atari --example frame_packing` (the ROM from
//! deploy/fetch-atari.sh).

use envs::montezuma::{ACTIONS, Montezuma};
use envs::{Domain, Env};
use protocol::{Action, FramePacker};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ROUTE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/routes/montezuma_key_door.json"
);

/// Steps `actions` from a reset with no no-ops, packing o_t before each; prints the sizes.
fn measure(name: &str, actions: &[u32]) {
    let mut env = Montezuma::new(None, None).expect("the ROM from deploy/fetch-atari.sh");
    env.fix_noops(0);
    env.reset(0);
    let [c, h, w] = env.observation_shape().expect("Atari has frames");
    let mut packer = FramePacker::new(h * w, c);
    let mut observation = vec![0u8; c * h * w];
    let mut steps = 0;
    for &a in actions {
        if env.is_done() {
            break;
        }
        env.write_observation(&mut observation);
        packer.push(&observation);
        env.step(Action::Discrete(a)).expect("an ALE action");
        steps += 1;
    }
    let packed = packer.take();
    let raw = steps * h * w;
    println!(
        "{name}: {steps} steps, {} frames carried; one frame a step raw {raw} bytes, packed {} bytes ({:.1} per step, {:.1}× smaller)",
        packed.frames.len(),
        packed.bytes(),
        packed.bytes() as f64 / steps as f64,
        raw as f64 / packed.bytes() as f64
    );
}

fn main() {
    let route: Vec<u32> =
        serde_json::from_str(&std::fs::read_to_string(ROUTE).expect("the route file"))
            .expect("a JSON array of actions");
    measure("key-and-door route", &route);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let random: Vec<u32> = (0..4500).map(|_| rng.random_range(0..ACTIONS)).collect();
    measure("random play until game over", &random);
}
