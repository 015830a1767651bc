//! A hand-written policy against the `Env` trait: a proportional controller
//! that drives the five sagittal servo targets towards a crouch and then a
//! standing pose, reading only the observation (no morphology information).
//!
//! ```text
//! cargo run --release --example custom_agent -- [robot] [episodes]
//! ```
//! It shows the shape of an agent: anything that implements
//! `robocraft_env::Policy` (a batch of observations in, a batch of actions
//! out; the trait the trained agents and the co-design's controllers
//! implement too) can run on any `Env`; compare its return with
//! `random_agent`. It
//! prints the robot and its profile, then per fall whether the robot got up,
//! the return and the episode's length.

use robocraft_env::fall_recovery::EpisodeRecord;
use robocraft_env::fall_recovery::observation::{RPY, TARGETS};
use robocraft_env::{Env, Policy};

mod common;

/// Tucks the legs (knees bent, hips flexed) while the trunk is far from
/// upright, then extends towards the zero pose; gains in 1/s.
struct PoseController {
    gain: f32,
    max_speed: f32,
}

impl Policy for PoseController {
    fn act(&mut self, obs: &[f32], n: usize) -> robocraft_env::Result<Vec<f32>> {
        let width = obs.len() / n.max(1);
        let mut actions = Vec::with_capacity(n * 5);
        for row in obs.chunks(width) {
            let pitch = row[RPY.start + 1];
            // elbow, shoulder_pitch, hip_pitch, knee, ankle_pitch
            let crouch = [0.0, 0.0, -1.2, 2.0, -0.9];
            let stand = [0.0; 5];
            let goal = if pitch.abs() > 0.6 { crouch } else { stand };
            actions.extend((0..5).map(|i| {
                (self.gain * (goal[i] - row[TARGETS.start + i]))
                    .clamp(-self.max_speed, self.max_speed)
            }));
        }
        Ok(actions)
    }
}

/// Runs one episode of any policy on any env from the fall `seed` picks.
fn run_episode<E: Env>(
    env: &mut E,
    policy: &mut impl Policy,
    seed: u64,
) -> robocraft_env::Result<EpisodeRecord> {
    let (mut obs, _) = env.reset(Some(seed), None)?;
    let mut record = EpisodeRecord::starting_at(&obs);
    loop {
        let step = env.step(&policy.act(&obs, 1)?)?;
        record.add(&step);
        if step.done() {
            return Ok(record);
        }
        obs = step.obs;
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let common::Episodes {
        robot,
        count: episodes,
        mut env,
    } = common::episodes_from_args("pose controller")?;
    let mut agent = PoseController {
        gain: 4.0,
        max_speed: 6.0,
    };
    let mut got_up = 0;
    for episode in 0..episodes {
        let record = run_episode(&mut env, &mut agent, episode)?;
        got_up += u64::from(record.success);
        println!("episode {episode}: {}", common::outcome(&record));
    }
    println!("{robot}: got up from {got_up} of {episodes} falls");
    Ok(())
}
