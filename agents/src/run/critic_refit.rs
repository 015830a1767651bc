//! Critics refitted to a policy whose actor stays exactly as it is.
//!
//! A policy's critics are only worth finetuning from when they value the
//! policy the finetuning runs: its actor, its exploration noise σ and its
//! entropy coefficient α, on the task's episodes. Three kinds of policy
//! lack such critics: a distilled student (its critics were warmed up
//! under α = 1 and a σ that was never trained, so their mean Q is far
//! below any soft value the finetuning's α allows), an actor imported from
//! ONNX (no critics at all), and a checkpoint trained on another episode
//! length. [`refit_critics`] runs the policy's own episodes with the actor
//! frozen (no actor update, no change to its batch-renormalisation
//! statistics, so its deterministic actions are bit for bit the same) and
//! trains only the critics on them, after setting the log σ and α the
//! finetuning will start from. The distillation's critic warm-up is the
//! same loop with the checkpoint's own σ and α
//! ([`crate::run::distill`]).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use robocraft_env::CompiledRobot;
use robocraft_env::fall_recovery::FallRecoveryConfig;
use robocraft_env::vector::VectorEnv;
use serde::{Deserialize, Serialize};

use crate::algorithm::Agent;
use crate::error::{AgentError, Result};
use crate::run::tensorboard::ScalarSink;
use crate::run::trainer::{Trainer, TrainerConfig};

/// How [`refit_critics`] refits.
#[derive(Clone, Debug, PartialEq)]
pub struct CriticRefit {
    /// Env steps of the policy's own episodes (the replay holds them all).
    pub steps: u64,
    /// Envs stepped together.
    pub envs: usize,
    /// The actor's log σ made this constant first (its means untouched);
    /// `None` keeps the checkpoint's.
    pub log_std: Option<f32>,
    /// The entropy coefficient α made this first; `None` keeps the
    /// checkpoint's.
    pub ent_coef: Option<f32>,
    /// The critics' (and α's) Adam learning rate; `None` keeps the
    /// optimisers' own.
    pub critic_lr: Option<f32>,
    /// Seeds the falls, the replay's sampling and the exploration noise.
    pub seed: u64,
    /// Reports of the critics' loss and mean Q: one per this many env steps.
    pub report_every: u64,
}

impl CriticRefit {
    /// `steps` env steps with the checkpoint's own σ, α and learning
    /// rates, four envs, a report every 1000 env steps.
    pub fn new(steps: u64) -> Self {
        Self {
            steps,
            envs: 4,
            log_std: None,
            ent_coef: None,
            critic_lr: None,
            seed: 0,
            report_every: 1000,
        }
    }
}

/// The critics' loss and mean Q over one report's updates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RefitPoint {
    /// Env steps done when the report was taken.
    pub env_steps: u64,
    /// The twin critics' TD loss, the mean over the window's updates.
    pub critic_loss: f64,
    /// The critics' mean Q over the window's batches.
    pub mean_q: f64,
}

/// What [`refit_critics`] did: the curve of its reports, first to last.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RefitSummary {
    /// Env steps run.
    pub env_steps: u64,
    /// One point per report window in which the critics were updated.
    pub curve: Vec<RefitPoint>,
    /// The mean return of the finished episodes (the frozen policy's, with
    /// its exploration noise).
    pub mean_return: Option<f64>,
}

/// Refits `agent`'s critics on its own episodes on `pool` (one robot drawn
/// per episode) under `env`, its actor frozen throughout; see the module
/// docs. The agent's actor, its running statistics and (unless `log_std`
/// is set) its σ are unchanged on return; its critics, their optimisers,
/// α (when `ent_coef` is set) and the update counter are the refit's.
pub fn refit_critics(
    agent: &mut Agent,
    pool: &[Arc<CompiledRobot>],
    env: &FallRecoveryConfig,
    refit: &CriticRefit,
) -> Result<RefitSummary> {
    if refit.steps == 0 || refit.envs == 0 || refit.report_every == 0 {
        return Err(AgentError::Other(format!(
            "a critic refit needs at least one env step, one env and one env step per report \
             (got steps {}, envs {}, report every {})",
            refit.steps, refit.envs, refit.report_every
        )));
    }
    if pool.is_empty() {
        return Err(AgentError::Other(
            "a critic refit needs at least one robot".into(),
        ));
    }
    let venv = VectorEnv::fall_recovery(pool, env, refit.envs, 0)?;
    let config = TrainerConfig {
        buffer_size: (refit.steps as usize).max(1024),
        // A quarter of the steps fill the replay before the first update,
        // so the critics' first batches are not a few episodes' starts.
        learning_starts: (refit.steps / 4).max(1),
        random_warmup: false,
        seed: refit.seed,
        ..TrainerConfig::default()
    };
    // Not `Agent::finetuning`: that one also sets the actor's learning
    // rate, and a refit without `critic_lr` keeps the optimisers' own.
    if let Some(log_std) = refit.log_std {
        agent.set_log_std(log_std);
    }
    if let Some(alpha) = refit.ent_coef {
        agent.set_ent_coef(alpha);
    }
    if let Some(lr) = refit.critic_lr {
        let actor_lr = agent.actor_lr();
        agent.set_learning_rates(actor_lr, lr);
    }
    // A frozen actor gets no update and no training-mode pass, so its
    // weights and running statistics stay as they are.
    let was_frozen = agent.actor_frozen();
    agent.set_actor_frozen(true);
    let summary = refit_frozen(agent, venv, config, refit);
    agent.set_actor_frozen(was_frozen);
    summary
}

fn refit_frozen(
    agent: &mut Agent,
    venv: VectorEnv<robocraft_env::fall_recovery::FallRecoveryEnv>,
    config: TrainerConfig,
    refit: &CriticRefit,
) -> Result<RefitSummary> {
    let config = TrainerConfig {
        log_every: refit.report_every,
        ..config
    };
    let mut trainer = Trainer::new(agent, venv, config)?;
    // The trainer's own window means over every update, as it logs them to
    // TensorBoard, are the curve.
    let curve = CurveSink::default();
    trainer.set_logger(Some(Box::new(curve.clone())));
    // Its value-range warning would point back to this command.
    trainer.set_warning_hook(Some(Box::new(|_: &str| {})));
    trainer.run_steps(refit.steps, &mut |_| {})?;
    let finished: Vec<f64> = trainer
        .take_episodes()
        .iter()
        .filter(|e| !e.cut)
        .map(|e| e.ret)
        .collect();
    Ok(RefitSummary {
        env_steps: trainer.env_steps(),
        curve: curve.points(),
        mean_return: (!finished.is_empty()).then(|| crate::run::mean(&finished)),
    })
}

/// Collects the trainer's logged `train/critic_loss` and `train/mean_q`,
/// one pair per log window.
#[derive(Clone, Default)]
struct CurveSink(Arc<Mutex<BTreeMap<u64, (f64, f64)>>>);

impl CurveSink {
    fn points(&self) -> Vec<RefitPoint> {
        let windows = self.0.lock().unwrap_or_else(|e| e.into_inner());
        windows
            .iter()
            .map(|(&env_steps, &(critic_loss, mean_q))| RefitPoint {
                env_steps,
                critic_loss,
                mean_q,
            })
            .collect()
    }
}

impl ScalarSink for CurveSink {
    fn scalar(&mut self, tag: &str, step: u64, value: f64) {
        let mut windows = self.0.lock().unwrap_or_else(|e| e.into_inner());
        match tag {
            "train/critic_loss" => windows.entry(step).or_default().0 = value,
            "train/mean_q" => windows.entry(step).or_default().1 = value,
            _ => {}
        }
    }

    fn flush(&mut self) {}
}
