//! `robocraft export`: a checkpoint's networks as a weights-only checkpoint,
//! the form a pretrained policy ships in (`assets/policy`), and/or its
//! actor as ONNX (`--onnx`, for robots' runtimes and other toolkits). Adam's
//! moments are two thirds of a CrossQ checkpoint's bytes and matter only
//! for exact resume; finetuning from the export starts fresh optimisers.

use std::path::PathBuf;
use std::time::Instant;

use robocraft_agents::run::checkpoint_observation;
use robocraft_agents::run::{load_agent, save_agent_weights};

use super::overwrite::{refuse_existing, refuse_own_input};

/// Arguments of `robocraft export`.
#[derive(clap::Args)]
pub struct Args {
    /// Checkpoint folder (a trainer's, an average, or an export).
    pub checkpoint: PathBuf,
    /// Folder to write the weights-only checkpoint to.
    #[arg(long, required_unless_present = "onnx")]
    pub out: Option<PathBuf>,
    /// Write the actor as ONNX (opset 17) to this file: `observations`
    /// (N × 27) in, `actions` (N × 5, in [−1, 1]; times 2π for the env) out.
    #[arg(long)]
    pub onnx: Option<PathBuf>,
    /// Replace an existing checkpoint at --out, or file at --onnx.
    #[arg(long)]
    pub force: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let ppo = robocraft_agents::run::is_ppo_checkpoint(&args.checkpoint);
    if ppo && args.out.is_some() {
        anyhow::bail!(
            "{} is a PPO checkpoint: only --onnx exports it (a weights-only copy is SAC/CrossQ's)",
            args.checkpoint.display()
        );
    }
    // Every output checked before anything is written.
    if let Some(out) = &args.out {
        refuse_own_input("--out", out, "the checkpoint", &args.checkpoint)?;
        refuse_existing("--out", out, "a checkpoint (or other files)", args.force)?;
    }
    if let Some(onnx) = &args.onnx {
        refuse_own_input("--onnx", onnx, "the checkpoint", &args.checkpoint)?;
        if let Some(out) = &args.out {
            refuse_own_input("--onnx", onnx, "--out", out)?;
        }
        refuse_existing("--onnx", onnx, "a file", args.force)?;
    }
    if let Some(out) = &args.out {
        let agent = load_agent(&args.checkpoint, None)?;
        save_agent_weights(&agent, out)?;
        println!(
            "exported {}'s networks ({} updates) into {}",
            args.checkpoint.display(),
            agent.n_updates(),
            out.display()
        );
    }
    if let Some(onnx) = &args.onnx {
        let started = Instant::now();
        robocraft_onnx::export_checkpoint(&args.checkpoint, onnx)?;
        println!(
            "exported {}'s actor as ONNX to {} in {:.2} s (observation convention: {})",
            args.checkpoint.display(),
            onnx.display(),
            started.elapsed().as_secs_f64(),
            if ppo {
                robocraft_agents::run::read_ppo_meta(&args.checkpoint)?
                    .task
                    .map_or("unrecorded".to_string(), |t| t.observation.to_string())
            } else {
                checkpoint_observation(&args.checkpoint)?.to_string()
            }
        );
    }
    Ok(())
}
