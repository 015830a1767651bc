//! `robocraft select`: ranks candidate checkpoints on held-out fall sets
//! by the shipped policy's rule (see `robocraft_agents::run::rank`) and
//! prints, or writes as Markdown, the ranking with each robot's figures.
//!
//! Every candidate sees the same falls, and the random policy's baseline is
//! evaluated once per robot and set, as `robocraft eval --baselines` does
//! on that seed.

use std::path::PathBuf;

use robocraft_agents::run::evaluate_on_robot;
use robocraft_agents::run::load_policy;
use robocraft_agents::run::{CandidateScore, FallSet, RobotScore, rank};
use robocraft_env::fall_recovery::{EvalSummary, FallRecoveryConfig};
use robocraft_env::vector::VectorEnv;

use super::rollout::SimplePolicy;

/// Arguments of `robocraft select`.
#[derive(clap::Args)]
pub struct Args {
    /// Candidate checkpoint folders (single checkpoints or `robocraft average` outputs).
    #[arg(required = true)]
    pub candidates: Vec<PathBuf>,
    /// Fall sets as SEED:EPISODES, comma separated. Keep the seed of the
    /// reported evaluation (0) out of them.
    #[arg(long, value_delimiter = ',', default_value = "99:20,98:40")]
    pub sets: Vec<FallSet>,
    /// Robots, comma separated, or `all` for the seven bundled ones.
    #[arg(long, value_delimiter = ',', default_value = "all")]
    pub robot: Vec<String>,
    /// The return / random ratio a robot must reach to count (the 3×).
    #[arg(long, default_value_t = 3.0)]
    pub target: f64,
    /// Episode length (s).
    #[arg(long)]
    pub episode_seconds: Option<f64>,
    /// Parallel envs.
    #[arg(long, default_value_t = 8)]
    pub envs: usize,
    /// Write the ranking as a Markdown table to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// The env's observation convention (default: the candidates', which
    /// must then agree).
    #[command(flatten)]
    pub observation: super::observation::ObservationArgs,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    use robocraft_agents::run::limits::{MAX_ENVS, require_in_range};
    require_in_range(&[("--envs", args.envs as u64, MAX_ENVS)])?;
    if !(args.target.is_finite() && args.target > 0.0) {
        anyhow::bail!("--target {}: must be a positive number", args.target);
    }
    let mut config = FallRecoveryConfig::default();
    if let Some(s) = args.episode_seconds {
        config.episode_seconds = s;
    }
    config.validate()?;
    if args.sets.iter().any(|s| s.seed == 0) {
        eprintln!(
            "note: seed 0 is the seed of the model card's evaluation; a checkpoint chosen on it is \
             reported on the falls it was chosen on"
        );
    }
    let robots = super::eval::robot_list(&args.robot);
    // Load every candidate first: a bad folder fails before any evaluation.
    let policies = args
        .candidates
        .iter()
        .map(|dir| load_policy(dir).map_err(anyhow::Error::from))
        .collect::<anyhow::Result<Vec<_>>>()?;
    // One env serves every candidate: the first fixes the convention, the
    // others must match it.
    for dir in &args.candidates {
        args.observation.apply(&mut config, dir)?;
    }
    let compiled = robocraft_env::robots::compile_pool(&robots)?;
    let most = args.sets.iter().map(|s| s.episodes).max().unwrap_or(1);
    // results[candidate][robot] = one (policy, random) pair per set.
    let mut results: Vec<Vec<Vec<(EvalSummary, EvalSummary)>>> = vec![Vec::new(); policies.len()];
    for (name, robot) in robots.iter().zip(&compiled) {
        let mut envs = VectorEnv::fall_recovery(
            std::slice::from_ref(robot),
            &config,
            args.envs.clamp(1, most),
            0,
        )?;
        for (dir, policy) in args.candidates.iter().zip(&policies) {
            let (obs, act) = (envs.observation_space().dim(), envs.action_space().dim());
            if (policy.obs_dim(), policy.act_dim()) != (obs, act) {
                anyhow::bail!(
                    "{}: the policy takes {}-d observations and gives {}-d actions, {name}'s env has {obs} and {act}",
                    dir.display(),
                    policy.obs_dim(),
                    policy.act_dim()
                );
            }
        }
        let mut randoms = Vec::new();
        for set in &args.sets {
            randoms.push(SimplePolicy::parse("random", set.seed)?.evaluate_batched(
                &mut envs,
                robot.clone(),
                set.episodes,
                set.seed,
                config.episode_seconds,
            )?);
        }
        for (c, policy) in policies.iter().enumerate() {
            let mut per_set = Vec::new();
            for (set, random) in args.sets.iter().zip(&randoms) {
                let p = evaluate_on_robot(
                    policy,
                    robot.clone(),
                    set.episodes,
                    set.seed,
                    &mut envs,
                    &config,
                )?;
                per_set.push((p, random.clone()));
            }
            let score = RobotScore::pool(name, &per_set);
            println!(
                "{} on {name}: return {:.2} ({:.2}× random {:.2}), get-ups {} of {}",
                args.candidates[c].display(),
                score.mean_return,
                score.ratio(),
                score.random_return,
                score.get_ups,
                score.episodes
            );
            results[c].push(per_set);
        }
    }
    let mut ranked: Vec<CandidateScore> = args
        .candidates
        .iter()
        .zip(&results)
        .map(|(dir, per_robot)| CandidateScore {
            name: dir.display().to_string(),
            robots: robots
                .iter()
                .zip(per_robot)
                .map(|(name, per_set)| RobotScore::pool(name, per_set))
                .collect(),
        })
        .collect();
    rank(&mut ranked, args.target);
    let table = ranking_table(&ranked, &robots, &args);
    println!("\n{table}");
    if let Some(path) = &args.markdown {
        robocraft_fsutil::write_atomic(path, table.as_bytes())?;
        println!("table: {}", path.display());
    }
    Ok(())
}

fn ranking_table(ranked: &[CandidateScore], robots: &[String], args: &Args) -> String {
    let sets: Vec<String> = args
        .sets
        .iter()
        .map(|s| format!("seed {} × {}", s.seed, s.episodes))
        .collect();
    let mut md = format!(
        "Ranking of {} candidates on the fall sets {} per robot. Rule: robots with return ≥ {}× the random \
         policy's, then get-ups, then the worst return / random. Cells: pooled mean return / get-ups.\n\
         Command: `robocraft {}`\n\n",
        ranked.len(),
        sets.join(" and "),
        args.target,
        // As typed: the candidates' paths are the user's.
        std::env::args().skip(1).collect::<Vec<_>>().join(" ")
    );
    md.push_str(&format!(
        "| rank | candidate | robots ≥ {}× | get-ups | worst ratio |",
        args.target
    ));
    for r in robots {
        md.push_str(&format!(" {r} |"));
    }
    md.push_str(&format!("\n|{}\n", "---|".repeat(5 + robots.len())));
    if let Some(first) = ranked.first() {
        md.push_str("| | random policy | | | |");
        for r in &first.robots {
            md.push_str(&format!(" {:.2} |", r.random_return));
        }
        md.push('\n');
    }
    for (i, c) in ranked.iter().enumerate() {
        md.push_str(&format!(
            "| {} | `{}` | {} | {} | {:.2}× |",
            i + 1,
            c.name,
            c.robots_at_target(args.target),
            c.get_ups(),
            c.worst_ratio()
        ));
        for r in &c.robots {
            md.push_str(&format!(" {:.2} / {} |", r.mean_return, r.get_ups));
        }
        md.push('\n');
    }
    md
}
