//! A random agent on the fall-recovery env, written against the `Env` trait.
//!
//! ```text
//! cargo run --release --example random_agent -- [robot] [episodes]
//! ```
//! `robot` is a bundled robot name, `uhg:<name>` for a public reference model,
//! or a path to a profile TOML (default: sigmaban, falling back to `uhg:sigmaban`).

use rand::SeedableRng;
use robocraft_env::Env;
use robocraft_env::fall_recovery::{FallRecoveryConfig, FallRecoveryEnv};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let robot = args.next().unwrap_or_else(|| "sigmaban".into());
    let episodes: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(3);
    let robot = if robocraft_env::robots::resolve(&robot).is_ok() {
        robot
    } else {
        format!("uhg:{robot}")
    };
    let mut env = FallRecoveryEnv::from_names(&[robot.as_str()], FallRecoveryConfig::default())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for episode in 0..episodes {
        let (_obs, _info) = env.reset(Some(episode), None)?;
        let (mut ret, mut steps) = (0.0, 0);
        loop {
            let action = env.action_space().sample(&mut rng);
            let step = env.step(&action)?;
            ret += step.reward;
            steps += 1;
            if step.terminated || step.truncated {
                let h = step.info.get("head_height").unwrap_or(f64::NAN);
                println!(
                    "episode {episode}: return {ret:7.2} over {steps} steps, final head height {h:.3} m"
                );
                break;
            }
        }
    }
    Ok(())
}
