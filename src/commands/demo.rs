//! `robocraft demo`: the README's main job.

/// Arguments of `robocraft demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Robot to run on.
    #[arg(long, default_value = "sigmaban")]
    pub robot: String,
}

/// Runs the command: for now, roll out the zero and random policies on a robot.
pub fn run(args: Args) -> anyhow::Result<()> {
    let robot = if robocraft_env::robots::resolve(&args.robot).is_ok() {
        args.robot
    } else {
        format!("uhg:{}", args.robot)
    };
    for policy in ["zero", "random"] {
        super::rollout::run(super::rollout::Args {
            robot: robot.clone(),
            policy: policy.into(),
            episodes: 5,
            seed: 0,
            episode_seconds: None,
            no_randomization: false,
        })?;
    }
    Ok(())
}
