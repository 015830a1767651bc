//! `robocraft eval`: a policy checkpoint on robots over seeded falls —
//! mean return, get-up success rate and per-term reward means — optionally
//! next to a random and a zero-action policy on the same falls, as a
//! Markdown table (the shipped policy's model card is made this way), and
//! optionally the policy's episodes one per row as CSV (which falls it gets
//! up from, by the side the robot lay on).

use std::path::PathBuf;

use robocraft_agents::run::episodes_on_robot;
use robocraft_agents::run::load_policy;
use robocraft_env::fall_recovery::EpisodeRecord;
use robocraft_env::fall_recovery::{EvalSummary, FallRecoveryConfig};
use robocraft_env::robots::compile_pool;
use robocraft_env::vector::VectorEnv;

use super::rollout::SimplePolicy;

/// Arguments of `robocraft eval`.
#[derive(clap::Args)]
pub struct Args {
    /// Checkpoint folder (default: the shipped pretrained policy).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Robots, comma separated, or `all` for the seven bundled ones.
    #[arg(long, value_delimiter = ',', default_value = "sigmaban")]
    pub robot: Vec<String>,
    /// Number of seeded falls per robot.
    #[arg(long, default_value_t = 50)]
    pub episodes: usize,
    /// Seed of the set of falls.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episode length (s).
    #[arg(long)]
    pub episode_seconds: Option<f64>,
    /// Parallel envs.
    #[arg(long, default_value_t = 8)]
    pub envs: usize,
    /// Turn domain randomisation off.
    #[arg(long)]
    pub no_randomization: bool,
    /// Also evaluate a uniform random and a zero-action policy on the same falls.
    #[arg(long)]
    pub baselines: bool,
    /// Write the results as a Markdown table to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Write the policy's episodes to this CSV file, one row per fall:
    /// robot, episode, start_pitch_deg (trunk pitch at the start), return,
    /// length, success, final_head_ratio, terminated.
    #[arg(long)]
    pub episodes_csv: Option<PathBuf>,
    /// Start the episodes from these states instead of seeded falls: a JSON
    /// list of `{"qpos": [..], "qvel": [..], "ctrl": [..]}` (whole MuJoCo
    /// vectors of the robot's model, e.g. recorded in another simulator);
    /// one episode per state, on the one robot given. `--episodes` is ignored.
    #[arg(long, conflicts_with = "baselines")]
    pub starts: Option<PathBuf>,
    /// The env's observation convention (default: the checkpoint's).
    #[command(flatten)]
    pub observation: super::observation::ObservationArgs,
}

/// The first line of `--episodes-csv`.
const EPISODES_CSV_HEADER: &str =
    "robot,episode,start_pitch_deg,return,length,success,final_head_ratio,terminated\n";

fn episode_rows(robot: &str, records: &[EpisodeRecord]) -> String {
    records
        .iter()
        .enumerate()
        .map(|(i, r)| {
            format!(
                "{robot},{i},{:.2},{:.4},{},{},{:.4},{}\n",
                r.start_pitch.to_degrees(),
                r.ret,
                r.length,
                u8::from(r.success),
                r.final_head_ratio,
                u8::from(r.terminated)
            )
        })
        .collect()
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    use robocraft_agents::run::limits::{MAX_ENVS, require_in_range};
    require_in_range(&[("--envs", args.envs as u64, MAX_ENVS)])?;
    if args.starts.is_none() {
        super::rollout::check_episodes(args.episodes)?;
    }
    let policy_dir = match args.policy.clone() {
        Some(p) => p,
        None => robocraft_codesign::shipped_policy().map_err(|e| anyhow::anyhow!("{e}"))?,
    };
    let policy = load_policy(&policy_dir)?;
    let mut config = FallRecoveryConfig::default();
    if let Some(s) = args.episode_seconds {
        config.episode_seconds = s;
    }
    if args.no_randomization {
        config.randomization.enabled = false;
    }
    args.observation.apply(&mut config, &policy_dir)?;
    let robots = robot_list(&args.robot);
    if let Some(starts) = &args.starts {
        return eval_from_starts(&args, &policy_dir, &policy, &config, &robots, starts);
    }
    let mut rows = Vec::new();
    let mut csv = String::from(EPISODES_CSV_HEADER);
    for name in &robots {
        let compiled = compile_pool(std::slice::from_ref(name))?;
        let robot = compiled[0].clone();
        let mut envs = VectorEnv::fall_recovery(
            &compiled,
            &config,
            args.envs.clamp(1, args.episodes.max(1)),
            0,
        )?;
        let records =
            episodes_on_robot(&policy, robot.clone(), args.episodes, args.seed, &mut envs)?;
        let trained = EvalSummary::from_episodes(&records, config.episode_seconds);
        if let Some(path) = &args.episodes_csv {
            // Rewritten after each robot, so a long run keeps its finished robots.
            csv.push_str(&episode_rows(name, &records));
            robocraft_fsutil::write_atomic(path, csv.as_bytes())?;
        }
        super::rollout::print_summary(
            &format!("policy {} on {name}", policy_dir.display()),
            &trained,
        );
        let mut row = vec![(name.clone(), trained)];
        if args.baselines {
            let r = SimplePolicy::parse("random", args.seed)?.evaluate_batched(
                &mut envs,
                robot.clone(),
                args.episodes,
                args.seed,
                config.episode_seconds,
            )?;
            super::rollout::print_summary(&format!("random policy on {name}"), &r);
            let z = SimplePolicy::Zero.evaluate_batched(
                &mut envs,
                robot,
                args.episodes,
                args.seed,
                config.episode_seconds,
            )?;
            super::rollout::print_summary(&format!("zero-action policy on {name}"), &z);
            row.push(("random".into(), r));
            row.push(("zero".into(), z));
        }
        rows.push(row);
    }
    if let Some(path) = &args.markdown {
        // Name the policy as the user gave it: the shipped one's absolute path is machine-specific.
        let shown = args
            .policy
            .clone()
            .unwrap_or_else(|| PathBuf::from("assets/policy"));
        let md = markdown_table(&rows, &args, &shown, &config);
        robocraft_fsutil::write_atomic(path, md.as_bytes())?;
        println!("table: {}", path.display());
    }
    if let Some(path) = &args.episodes_csv {
        println!("episodes: {}", path.display());
    }
    Ok(())
}

/// `eval --starts`: one episode from each recorded state, in one env.
fn eval_from_starts(
    args: &Args,
    policy_dir: &std::path::Path,
    policy: &robocraft_agents::PolicyHandle,
    config: &FallRecoveryConfig,
    robots: &[String],
    starts: &std::path::Path,
) -> anyhow::Result<()> {
    use anyhow::Context;
    use robocraft_env::fall_recovery::run_episode;
    use robocraft_env::fall_recovery::{FallRecoveryEnv, FallResetOptions, SettledState};
    let [name] = robots else {
        anyhow::bail!("--starts runs on one robot; {} were given", robots.len());
    };
    let text = robocraft_fsutil::read_text_limited(starts, robocraft_fsutil::MAX_DATA_BYTES)
        .with_context(|| format!("reading {}", starts.display()))?;
    let states: Vec<SettledState> = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: expected a JSON list of {{\"qpos\", \"qvel\", \"ctrl\"}} states",
            starts.display()
        )
    })?;
    if states.is_empty() {
        anyhow::bail!("{}: the list of start states is empty", starts.display());
    }
    let mut env = FallRecoveryEnv::from_names(std::slice::from_ref(name), config.clone())?;
    let mut records = Vec::with_capacity(states.len());
    for (i, state) in states.into_iter().enumerate() {
        let options = FallResetOptions {
            start: Some(std::sync::Arc::new(state)),
            ..Default::default()
        };
        // The policy's widths were checked against the env's when the
        // convention was resolved, so acting cannot fail on shapes.
        let mut act = |obs: &[f32]| {
            policy
                .actions(obs, 1, true)
                .unwrap_or_else(|_| vec![f32::NAN; 5])
        };
        let rec = run_episode(
            &mut env,
            args.seed.wrapping_add(i as u64),
            &options,
            &mut act,
        )
        .with_context(|| format!("{}: start state {i}", starts.display()))?;
        records.push(rec);
    }
    let summary = EvalSummary::from_episodes(&records, config.episode_seconds);
    super::rollout::print_summary(
        &format!(
            "policy {} on {name} from the {} states of {}",
            policy_dir.display(),
            records.len(),
            starts.display()
        ),
        &summary,
    );
    if let Some(path) = &args.episodes_csv {
        let mut csv = String::from(EPISODES_CSV_HEADER);
        csv.push_str(&episode_rows(name, &records));
        robocraft_fsutil::write_atomic(path, csv.as_bytes())?;
        println!("episodes: {}", path.display());
    }
    Ok(())
}

/// The robots named on the command line, `all` standing for every bundled one.
pub fn robot_list(names: &[String]) -> Vec<String> {
    if names.iter().any(|r| r == "all") {
        robocraft_env::robots::bundled()
    } else {
        names.to_vec()
    }
}

fn markdown_table(
    rows: &[Vec<(String, EvalSummary)>],
    args: &Args,
    policy: &std::path::Path,
    config: &FallRecoveryConfig,
) -> String {
    let mut md = format!(
        "Evaluation of `{}` over {} seeded falls per robot (seed {}), episodes of {} s, domain randomisation {}, \
         observation convention `{}`.\n\
         Command: `robocraft eval --policy {} --robot {} --episodes {} --seed {}{}{}{} --markdown {}`\n\n",
        policy.display(),
        args.episodes,
        args.seed,
        config.episode_seconds,
        if config.randomization.enabled {
            "on"
        } else {
            "off"
        },
        config.observation_convention(),
        policy.display(),
        args.robot.join(","),
        args.episodes,
        args.seed,
        args.episode_seconds
            .map(|s| format!(" --episode-seconds {s}"))
            .unwrap_or_default(),
        if args.baselines { " --baselines" } else { "" },
        if args.no_randomization {
            " --no-randomization"
        } else {
            ""
        },
        args.markdown
            .as_deref()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
    );
    md.push_str(&format!(
        "Success: the head ends within {:.0} % of the standing height. Final head / standing: the mean final head height \
         over the robot's standing head height. Ended by a fall: episodes stopped before the time limit by the \
         termination rule (trunk pitch beyond {}° or pitch rate above {} rad/s). Policy / random: the ratio of mean returns, \
         truncated to two decimals.\n\n",
        100.0 * config.success_tolerance,
        config.max_trunk_pitch_deg,
        config.max_pitch_rate
    ));
    md.push_str(if args.baselines {
        "| robot | policy return | policy success | final head / standing | ended by a fall | random return | zero-action return | zero-action success | policy / random |\n|---|---|---|---|---|---|---|---|---|\n"
    } else {
        "| robot | return | success | final head / standing | ended by a fall |\n|---|---|---|---|---|\n"
    });
    for row in rows {
        let (name, p) = &row[0];
        md.push_str(&format!(
            "| {name} | {:.2} ± {:.2} | {:.0} % | {:.2} | {:.0} % |",
            p.mean_return,
            p.std_return,
            100.0 * p.success_rate,
            p.mean_final_head_ratio,
            100.0 * p.terminated_rate
        ));
        if let [_, (_, r), (_, z)] = &row[..] {
            md.push_str(&format!(
                " {:.2} | {:.2} | {:.0} % | {:.2}× |",
                r.mean_return,
                z.mean_return,
                100.0 * z.success_rate,
                // Truncated, not rounded: a ratio of 2.999 must not read as 3.00.
                (100.0 * p.mean_return / r.mean_return.max(1e-9)).floor() / 100.0
            ));
        }
        md.push('\n');
    }
    md
}
