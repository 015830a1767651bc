//! What the examples print about the robot they run and each episode's
//! outcome (a module, not an example: cargo takes `examples/*.rs` and
//! `examples/*/main.rs` as examples).

use robocraft_env::fall_recovery::EpisodeRecord;
use robocraft_env::fall_recovery::{FallRecoveryConfig, FallRecoveryEnv};

/// An example's episodes: the robot and fall count of its command line
/// (`[ROBOT] [EPISODES]`, sigmaban and 3 by default) and the env on them.
// train_sac has a command line of its own.
#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
pub struct Episodes {
    pub robot: String,
    pub count: u64,
    pub env: FallRecoveryEnv,
}

/// Reads the command line, says what `agent` is about to run, and builds the env.
#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
pub fn episodes_from_args(agent: &str) -> Result<Episodes, Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let robot = robot_name(args.next().unwrap_or_else(|| "sigmaban".into()));
    let count: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(3);
    let config = FallRecoveryConfig::default();
    println!(
        "{agent} on {}: {count} falls, episodes of up to {} s",
        describe_robot(&robot)?,
        config.episode_seconds
    );
    let env = FallRecoveryEnv::from_names(&[robot.as_str()], config)?;
    Ok(Episodes { robot, count, env })
}

/// `name` as the env will resolve it: `name` itself if it resolves (a
/// bundled robot, `uhg:<name>` or a profile path), else `uhg:<name>` (the
/// public reference model of that name).
pub fn robot_name(name: String) -> String {
    if robocraft_env::robots::resolve(&name).is_ok() {
        name
    } else {
        format!("uhg:{name}")
    }
}

/// The robot `name` resolves to and the file it comes from, e.g.
/// `sigmaban (/repo/assets/robots/sigmaban/profile.toml)`; a robot given
/// as a profile path is named by its profile (`my_robot
/// (examples/robots/my_robot/profile.toml)`).
pub fn describe_robot(name: &str) -> Result<String, robocraft_env::EnvError> {
    let profile = robocraft_env::robots::resolve(name)?;
    let file = profile.file.clone().unwrap_or_else(|| profile.mjcf_path());
    let shown = if file == std::path::Path::new(name) {
        &profile.name
    } else {
        name
    };
    Ok(format!("{shown} ({})", file.display()))
}

/// Whether the robot got up, the return and the length of an episode.
// Each example compiles this module on its own; train_sac prints
// evaluation summaries, not single episodes.
#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
pub fn outcome(r: &EpisodeRecord) -> String {
    let end = if r.unstable {
        ", ended by unstable physics"
    } else if r.terminated {
        ", terminated (trunk pitch or pitch rate past its limit)"
    } else {
        ""
    };
    format!(
        "got up: {}, return {:7.2} over {} steps, head at {:.2} × its standing height{end}",
        if r.success { "yes" } else { "no" },
        r.ret,
        r.length,
        r.final_head_ratio
    )
}
