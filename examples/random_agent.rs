//! A random agent on the fall-recovery env, written against the `Env` trait.
//!
//! ```text
//! cargo run --release --example random_agent -- [robot] [episodes]
//! ```
//! `robot` is a bundled robot name, `uhg:<name>` for a public reference model,
//! or a path to a profile TOML (default: sigmaban, falling back to `uhg:sigmaban`).
//! It prints the robot and its profile, then per fall whether the robot got
//! up, the return and the episode's length.

use rand::SeedableRng;
use robocraft_env::Env;
use robocraft_env::fall_recovery::EpisodeRecord;

mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let common::Episodes {
        robot,
        count: episodes,
        mut env,
    } = common::episodes_from_args("random agent")?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut got_up = 0;
    for episode in 0..episodes {
        let (obs, _info) = env.reset(Some(episode), None)?;
        let mut record = EpisodeRecord::starting_at(&obs);
        loop {
            let action = env.action_space().sample(&mut rng);
            let step = env.step(&action)?;
            record.add(&step);
            if step.done() {
                break;
            }
        }
        got_up += u64::from(record.success);
        println!("episode {episode}: {}", common::outcome(&record));
    }
    println!("{robot}: got up from {got_up} of {episodes} falls");
    Ok(())
}
