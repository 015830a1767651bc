//! `robocraft import-policy`: an MLP actor from ONNX (e.g. the reference
//! project's published CrossQ actor) as one of our checkpoints, which
//! `eval`, `codesign --policy` and `distill --teacher` then use. Critics are
//! fresh; the checkpoint records the observation convention the policy
//! expects (see `robocraft_onnx::import_policy`).

use std::path::PathBuf;
use std::time::Instant;

use robocraft_env::fall_recovery::ObservationConvention;
use robocraft_onnx::{ImportOptions, import_policy};

use super::overwrite::refuse_checkpoint_out;

/// Arguments of `robocraft import-policy`.
#[derive(clap::Args)]
pub struct Args {
    /// The ONNX file.
    pub onnx: PathBuf,
    /// Checkpoint folder to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The env's action is this times the model's output (default 2π: the
    /// task's ±2π rad/s from a tanh output).
    #[arg(long, default_value_t = 2.0 * std::f32::consts::PI)]
    pub action_scale: f32,
    /// The observation convention the policy was trained with (default:
    /// reference, the convention of policies trained in the reference env).
    #[arg(long, default_value = "reference")]
    pub observation: ObservationConvention,
    /// Episode length it was trained with (s), for the record (the
    /// reference env's is 5).
    #[arg(long, default_value_t = 5.0)]
    pub episode_seconds: f64,
    /// Replace an existing checkpoint at --out.
    #[arg(long)]
    pub force: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    refuse_checkpoint_out(&args.out, "the ONNX file", &args.onnx, args.force)?;
    let started = Instant::now();
    let options = ImportOptions {
        action_scale: args.action_scale,
        observation: args.observation,
        episode_seconds: args.episode_seconds,
    };
    let agent = import_policy(&args.onnx, &args.out, &options)?;
    println!(
        "imported {} ({} → {:?} → {}, {}) into {} in {:.2} s; observation convention {}",
        args.onnx.display(),
        agent.obs_dim(),
        agent.config().actor_hidden,
        agent.act_dim(),
        agent.config().algorithm,
        args.out.display(),
        started.elapsed().as_secs_f64(),
        args.observation
    );
    Ok(())
}
