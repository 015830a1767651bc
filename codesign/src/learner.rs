//! The agents crate's learner (SAC / CrossQ) as the co-design loop's
//! [`Controller`]: deterministic batched actions for evaluation, CrossQ
//! finetuning on the priority buffer's morphologies, safetensors checkpoints.
//!
//! Each finetuning starts a fresh replay buffer and trainer from the current
//! networks and optimiser state, seeded by the loop, so it is a pure function
//! of (checkpoint, morphologies, settings, seed): what makes a killed run's
//! finetuning redoable exactly. Every setting comes from the run's
//! `[finetune]` section ([`FinetuneConfig`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use robocraft_agents::Agent;
use robocraft_agents::run::tensorboard::ScalarSink;
use robocraft_agents::run::{load_agent, mean, save_agent};
use robocraft_agents::{Trainer, TrainerConfig};
use robocraft_env::fall_recovery::{FallRecoveryConfig, FallRecoveryEnv};
use robocraft_env::vector::VectorEnv;
use robocraft_env::{CompiledRobot, Policy};

use crate::controller::{Controller, ControllerError, ControllerLoader, FinetuneStats};
use crate::finetune::FinetuneConfig;

/// The shipped pretrained multi-design policy (`assets/policy/`), if present.
pub fn shipped_policy() -> Result<PathBuf, ControllerError> {
    let dir = robocraft_env::robots::assets_dir().join("policy");
    if dir.join("agent.json").is_file() {
        Ok(dir)
    } else {
        Err(format!(
            "no pretrained policy at {}: pass --policy <checkpoint folder>, or train one with `robocraft train`",
            dir.display()
        )
        .into())
    }
}

/// A trained agent driving the co-design loop.
pub struct AgentController {
    agent: Agent,
    env: FallRecoveryConfig,
    envs: usize,
    threads: usize,
}

impl AgentController {
    /// Wraps an agent; finetuning runs `envs` envs with `env` settings on `threads` threads.
    pub fn new(agent: Agent, env: FallRecoveryConfig, envs: usize, threads: usize) -> Self {
        Self {
            agent,
            env,
            envs,
            threads,
        }
    }
}

impl Policy for AgentController {
    fn act(&mut self, obs: &[f32], n: usize) -> robocraft_env::Result<Vec<f32>> {
        self.agent
            .act(obs, n, true)
            .map_err(|e| robocraft_env::EnvError::Policy(e.to_string()))
    }
}

impl Controller for AgentController {
    fn finetune(
        &mut self,
        pool: Vec<Arc<CompiledRobot>>,
        settings: &FinetuneConfig,
        seed: u64,
        logger: Option<Box<dyn ScalarSink>>,
    ) -> Result<FinetuneStats, ControllerError> {
        let steps = settings.steps;
        let envs = (0..self.envs)
            .map(|_| FallRecoveryEnv::new(pool.clone(), self.env.clone()))
            .collect::<robocraft_env::Result<Vec<_>>>()?;
        let cache = envs[0].fall_cache().clone();
        let envs = envs
            .into_iter()
            .map(|e| e.with_fall_cache(cache.clone()))
            .collect();
        let venv = VectorEnv::new(envs, self.threads)?;
        let config = TrainerConfig {
            buffer_size: settings.replay_size,
            // The policy's own actions fill the fresh buffer first: updates
            // on a handful of transitions would wreck the pretrained critic.
            learning_starts: settings.learning_starts,
            random_warmup: false,
            updates_per_step: settings.updates_per_step,
            seed,
            log_every: settings
                .log_every
                .unwrap_or(TrainerConfig::default().log_every),
            ..TrainerConfig::default()
        };
        let warmup = settings.critic_warmup.min(steps);
        // The critics learn alone for the warm-up; the trainer owns the
        // lent agent, and dropping it puts the agent's training modes back.
        let agent = self.agent.finetuning(&settings.agent_settings(warmup > 0));
        let mut trainer = Trainer::new(agent, venv, config)?;
        trainer.set_logger(logger);
        let mut outcome = trainer.run_steps(warmup, &mut |_| {});
        if outcome.is_ok() && steps > warmup {
            trainer.agent_mut().set_actor_frozen(false);
            outcome = trainer.run_steps(steps - warmup, &mut |_| {});
        }
        let episodes = trainer.take_episodes();
        drop(trainer);
        self.agent
            .set_task(Some(robocraft_agents::TaskRecord::of(&self.env)));
        outcome?;
        let finished: Vec<f64> = episodes.iter().filter(|e| !e.cut).map(|e| e.ret).collect();
        Ok(FinetuneStats {
            steps,
            mean_return: (!finished.is_empty()).then(|| mean(&finished)),
        })
    }

    fn save(&self, dir: &Path) -> Result<(), ControllerError> {
        // Written beside, then renamed: a kill never leaves a half checkpoint under `dir`.
        let tmp = dir.with_extension("partial");
        let _ = std::fs::remove_dir_all(&tmp);
        save_agent(&self.agent, &tmp)?;
        if dir.exists() {
            std::fs::remove_dir_all(dir)?;
        }
        std::fs::rename(&tmp, dir)?;
        Ok(())
    }
}

/// Loads [`AgentController`]s from agent checkpoints.
#[derive(Clone, Debug)]
pub struct AgentLoader {
    /// Env settings for finetuning.
    pub env: FallRecoveryConfig,
    /// Envs for finetuning.
    pub envs: usize,
    /// Threads for finetuning and acting.
    pub threads: usize,
}

impl AgentLoader {
    /// The loader of a co-design run: finetuning on the run's env settings.
    pub fn for_run(config: &crate::config::CodesignConfig) -> Box<dyn ControllerLoader> {
        Box::new(Self {
            env: config.env.clone(),
            envs: config.envs,
            threads: config.threads,
        })
    }
}

impl Default for AgentLoader {
    fn default() -> Self {
        Self {
            env: FallRecoveryConfig::default(),
            envs: 4,
            threads: 2,
        }
    }
}

impl ControllerLoader for AgentLoader {
    fn load(&self, dir: &Path) -> Result<Box<dyn Controller>, ControllerError> {
        let agent = load_agent(dir, Some(self.threads))?;
        Ok(Box::new(AgentController::new(
            agent,
            self.env.clone(),
            self.envs,
            self.threads,
        )))
    }
}
