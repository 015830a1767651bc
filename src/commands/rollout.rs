//! `robocraft rollout`: roll out a simple policy (zero action or uniform
//! random) on a robot over seeded falls and print a short report.

use std::sync::Arc;

use anyhow::Context;
use rand::SeedableRng;
use robocraft_env::BoxSpace;
use robocraft_env::fall_recovery::{
    EvalSummary, FallRecoveryConfig, FallRecoveryEnv, RewardTerms, evaluate, evaluate_batched,
};
use robocraft_env::vector::VectorEnv;
use robocraft_env::{CompiledRobot, Env, robots};

/// Arguments of `robocraft rollout`.
#[derive(clap::Args)]
pub struct Args {
    /// Robot: a bundled name, `uhg:<name>` for a reference model, or a profile TOML.
    #[arg(long, default_value = "sigmaban")]
    pub robot: String,
    /// Policy: `zero` (hold the fall's targets) or `random` (uniform actions).
    #[arg(long, default_value = "random")]
    pub policy: String,
    /// Number of seeded falls.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Seed of the set of falls.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episode length (s); the paper uses 10.
    #[arg(long)]
    pub episode_seconds: Option<f64>,
    /// Turn domain randomisation off.
    #[arg(long)]
    pub no_randomization: bool,
}

/// A simple built-in policy.
pub enum SimplePolicy {
    /// Zero joint velocity: the servos hold the fall's targets.
    Zero,
    /// Uniform random actions in the action space.
    Random(Box<rand_chacha::ChaCha8Rng>),
}

impl SimplePolicy {
    /// Parses `zero` or `random`.
    pub fn parse(name: &str, seed: u64) -> anyhow::Result<Self> {
        match name {
            "zero" => Ok(Self::Zero),
            "random" => Ok(Self::Random(Box::new(
                rand_chacha::ChaCha8Rng::seed_from_u64(seed),
            ))),
            other => anyhow::bail!(
                "unknown policy '{other}': use 'zero' or 'random' (or `robocraft eval` for a checkpoint)"
            ),
        }
    }

    /// Actions for `n` envs at once, env after env.
    pub fn act(&mut self, space: &BoxSpace, n: usize) -> Vec<f32> {
        match self {
            Self::Zero => vec![0.0; n * space.dim()],
            Self::Random(rng) => (0..n).flat_map(|_| space.sample(rng)).collect(),
        }
    }

    /// J of this policy on `robot` over `episodes` seeded falls, run on the
    /// envs of `envs` (`robocraft eval --baselines` and `robocraft select`).
    pub fn evaluate_batched(
        &mut self,
        envs: &mut VectorEnv<FallRecoveryEnv>,
        robot: Arc<CompiledRobot>,
        episodes: usize,
        seed: u64,
        episode_seconds: f64,
    ) -> anyhow::Result<EvalSummary> {
        let space = envs.action_space().clone();
        let mut act = |_: &[f32], n: usize| self.act(&space, n);
        Ok(evaluate_batched(
            envs,
            &mut act,
            robot,
            episodes,
            seed,
            episode_seconds,
        )?)
    }
}

/// Loads a robot by name and builds its env.
pub fn make_env(
    robot: &str,
    episode_seconds: Option<f64>,
    randomize: bool,
) -> anyhow::Result<(FallRecoveryEnv, Arc<CompiledRobot>)> {
    let compiled = robots::compile(robot).with_context(|| format!("loading robot '{robot}'"))?;
    let mut config = FallRecoveryConfig::default();
    if let Some(s) = episode_seconds {
        config.episode_seconds = s;
    }
    config.randomization.enabled = randomize;
    Ok((
        FallRecoveryEnv::new(vec![compiled.clone()], config)?,
        compiled,
    ))
}

/// Prints an evaluation summary as a small table.
pub fn print_summary(title: &str, s: &EvalSummary) {
    println!("{title}");
    println!("  episodes           {}", s.episodes);
    println!(
        "  mean return        {:.2} ± {:.2}  (episodes of {} s)",
        s.mean_return, s.std_return, s.episode_seconds
    );
    println!("  get-up success     {:.0} %", 100.0 * s.success_rate);
    println!(
        "  final head height  {:.2} × standing",
        s.mean_final_head_ratio
    );
    println!("  ended by a fall    {:.0} %", 100.0 * s.terminated_rate);
    println!("  mean length        {:.1} steps", s.mean_length);
    for (k, v) in RewardTerms::KEYS.iter().zip(s.term_means) {
        println!("  {k:<18} {v:.4} per step");
    }
    if s.unstable > 0 {
        println!("  unstable episodes  {}", s.unstable);
    }
}

/// The most episodes one `--episodes` may ask for (a day of work at 20 Hz).
pub const MAX_EPISODES: usize = 100_000;

/// `--episodes n` must ask for at least one episode (a summary of none
/// would report a mean of nothing) and at most [`MAX_EPISODES`].
pub fn check_episodes(n: usize) -> anyhow::Result<()> {
    if n == 0 || n > MAX_EPISODES {
        anyhow::bail!(
            "--episodes {n} is out of range: it must be in 1..={MAX_EPISODES} (a summary needs at least one episode)"
        );
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    check_episodes(args.episodes)?;
    let (mut env, robot) = make_env(&args.robot, args.episode_seconds, !args.no_randomization)?;
    let mut policy = SimplePolicy::parse(&args.policy, args.seed)?;
    let space = env.action_space().clone();
    let started = std::time::Instant::now();
    let summary = evaluate(
        &mut env,
        Some(robot.clone()),
        args.episodes,
        args.seed,
        |_obs| policy.act(&space, 1),
    )?;
    let secs = started.elapsed().as_secs_f64();
    print_summary(
        &format!(
            "{} policy on {} (mass {:.2} kg, model {}…)",
            args.policy,
            robot.profile.name,
            robot.mass(),
            &robot.hash[..12]
        ),
        &summary,
    );
    let steps = summary.mean_length * summary.episodes as f64;
    println!(
        "  wall time          {secs:.2} s ({:.0} control steps/s, fall generation included)",
        steps / secs
    );
    Ok(())
}
