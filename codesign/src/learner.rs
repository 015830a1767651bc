//! The agents crate's learner (SAC / CrossQ) as the co-design loop's
//! [`Controller`]: deterministic batched actions for evaluation, CrossQ
//! finetuning on the priority buffer's morphologies (with, for
//! `rehearsal_share` of its episodes, the seven pretraining robots),
//! safetensors checkpoints.
//!
//! Each finetuning starts a fresh replay buffer and trainer from the current
//! networks and optimiser state, seeded by the loop, so it is a pure function
//! of (checkpoint, morphologies, settings, seed): what makes a killed run's
//! finetuning redoable exactly. Every setting comes from the run's
//! `[finetune]` section ([`FinetuneConfig`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use std::borrow::BorrowMut;

use robocraft_agents::run::tensorboard::ScalarSink;
use robocraft_agents::run::{episode_returns, load_agent, mean, save_agent};
use robocraft_agents::{Agent, AgentSnapshot, PolicyHandle};
use robocraft_agents::{Trainer, TrainerConfig};
use robocraft_env::fall_recovery::{FallRecoveryConfig, FallRecoveryEnv};
use robocraft_env::robots::PAPER_ROBOTS;
use robocraft_env::vector::VectorEnv;
use robocraft_env::{CompiledRobot, Policy};

use crate::controller::{Controller, ControllerError, ControllerLoader, FinetuneStats};
use crate::finetune::{FinetuneAlgorithm, FinetuneConfig, mixed_pool};
use crate::paired::PairedGain;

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
        let stats = match settings.algorithm {
            FinetuneAlgorithm::Learner => self.finetune_by_learning(pool, settings, seed, logger),
            FinetuneAlgorithm::Ars => self.finetune_by_search(pool, settings, seed, logger),
        };
        // Finished or not, the policy has trained under this env's settings.
        self.agent
            .set_task(Some(robocraft_agents::TaskRecord::of(&self.env)));
        stats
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

impl AgentController {
    /// `algorithm = "learner"`: the checkpoint's own SAC or CrossQ on a
    /// fresh replay buffer, the critics first, then the actor.
    fn finetune_by_learning(
        &mut self,
        pool: Vec<Arc<CompiledRobot>>,
        settings: &FinetuneConfig,
        seed: u64,
        logger: Option<Box<dyn ScalarSink>>,
    ) -> Result<FinetuneStats, ControllerError> {
        let steps = settings.steps;
        let training_pool = if settings.rehearsal_share > 0.0 {
            let rehearsal = robocraft_env::robots::compile_pool(&PAPER_ROBOTS)?;
            mixed_pool(pool.clone(), &rehearsal, settings.rehearsal_share)
        } else {
            pool.clone()
        };
        let envs = (0..self.envs)
            .map(|_| FallRecoveryEnv::new(training_pool.clone(), self.env.clone()))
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
        // π_i as it came, before the finetuning's σ and α are set: what a
        // finetuning whose every checkpoint scores lower gives back.
        let mut judge = CheckpointJudge::asked_for(&pool, &self.env, settings, seed, &self.agent)?;
        // The critics learn alone for the warm-up; the trainer owns the
        // lent agent, and dropping it puts the agent's training modes back.
        let agent = self.agent.finetuning(&settings.agent_settings(warmup > 0));
        let mut trainer = Trainer::new(agent, venv, config)?;
        trainer.set_logger(logger);
        let mut outcome = trainer.run_steps(warmup, &mut |_| {});
        if outcome.is_ok() && steps > warmup {
            trainer.agent_mut().set_actor_frozen(false);
            outcome = if settings.actor_lr_ramp == 0 && judge.is_none() {
                // One segment, counted as earlier versions counted it, step for step.
                trainer.run_steps(steps - warmup, &mut |_| {})
            } else {
                run_actor_phase(&mut trainer, settings, judge.as_mut())
            };
        }
        let episodes = trainer.take_episodes();
        drop(trainer);
        outcome?;
        let (kept_at, checkpoint_gains) = CheckpointJudge::give_back(judge, &mut self.agent)?;
        let finished: Vec<f64> = episodes.iter().filter(|e| !e.cut).map(|e| e.ret).collect();
        Ok(FinetuneStats {
            steps,
            mean_return: (!finished.is_empty()).then(|| mean(&finished)),
            kept_at,
            checkpoint_gains,
        })
    }

    /// `algorithm = "ars"`: the search of [`crate::ars`] on the actor's mean
    /// head, judged like the learner's checkpoints with `keep_best_every`.
    fn finetune_by_search(
        &mut self,
        pool: Vec<Arc<CompiledRobot>>,
        settings: &FinetuneConfig,
        seed: u64,
        logger: Option<Box<dyn ScalarSink>>,
    ) -> Result<FinetuneStats, ControllerError> {
        let mut judge = CheckpointJudge::asked_for(&pool, &self.env, settings, seed, &self.agent)?;
        let search = crate::ars::Search {
            pool: &pool,
            env: &self.env,
            finetune: settings,
            seed,
            threads: self.threads,
        };
        let outcome = search.run(
            &mut self.agent,
            logger,
            &mut |agent, at| match judge.as_mut() {
                Some(j) => Ok(j.judge(agent, at)?),
                None => Ok(()),
            },
        )?;
        let (kept_at, checkpoint_gains) = CheckpointJudge::give_back(judge, &mut self.agent)?;
        Ok(FinetuneStats {
            steps: outcome.steps,
            mean_return: outcome.mean_return,
            kept_at,
            checkpoint_gains,
        })
    }
}

/// The finetuning's actor phase, after the critic warm-up: its learning
/// rate ramped up to `actor_lr` over `actor_lr_ramp` env steps, and, with
/// a `judge`, its checkpoints scored every `keep_best_every` env steps and
/// at the end. Segment ends are counted from the finetuning's start, so
/// the vector env's rounding does not add up over the segments.
fn run_actor_phase<A: BorrowMut<Agent>>(
    trainer: &mut Trainer<FallRecoveryEnv, A>,
    settings: &FinetuneConfig,
    mut judge: Option<&mut CheckpointJudge>,
) -> robocraft_agents::Result<()> {
    let ramp = settings.actor_lr_ramp_pieces();
    let lr_at = |t: u64| {
        ramp.iter()
            .find(|(end, _)| *end > t)
            .map_or(settings.actor_lr, |p| p.1)
    };
    let checkpoints = settings.keep_best_checkpoints();
    let mut ends: Vec<u64> = ramp
        .iter()
        .map(|p| p.0)
        .chain(checkpoints.iter().copied())
        .collect();
    ends.push(settings.steps);
    ends.sort_unstable();
    ends.dedup();
    for end in ends {
        let now = trainer.env_steps();
        if end > now {
            let lr = lr_at(now) as f32;
            trainer
                .agent_mut()
                .set_learning_rates(lr, settings.critic_lr as f32);
            trainer.run_steps(end - now, &mut |_| {})?;
        }
        if let Some(j) = judge.as_deref_mut()
            && checkpoints.binary_search(&end).is_ok()
        {
            let step = trainer.env_steps();
            j.judge(trainer.agent(), step)?;
        }
    }
    Ok(())
}

/// What a finetuning's judge gives back: the env step of the checkpoint
/// kept (0: the start) and every checkpoint's gain over the start.
type Kept = (Option<u64>, Vec<(u64, PairedGain)>);

/// Keeps the best of a finetuning's checkpoints (`keep_best_every`): each
/// is scored, deterministically, on `keep_best_falls` falls of every
/// distinct design of the pool, falls of its own that neither the
/// finetuning, the guard nor the held-out scores draw, the same falls at
/// every checkpoint so that they compare paired with the policy the
/// finetuning started from. The best mean wins, the start winning ties
/// (the selection's rule with z = 0, [`crate::paired::select`]): the
/// margin is the guard's, on falls of its own, after the finetuning. A
/// margin here as well asks for the evidence twice: at 1.5 standard
/// errors on 24 falls the judge turned down a checkpoint that gained
/// +11.6 on 100 held-out falls (`docs/learning_per_cpu_hour.md` § Round 8).
struct CheckpointJudge {
    envs: Vec<FallRecoveryEnv>,
    falls: usize,
    seed: u64,
    start: Vec<f64>,
    best: AgentSnapshot,
    best_gain: f64,
    best_at: u64,
    gains: Vec<(u64, PairedGain)>,
}

impl CheckpointJudge {
    /// The judge `settings` ask for (`keep_best_every > 0`; `None` when off).
    fn asked_for(
        pool: &[Arc<CompiledRobot>],
        env: &FallRecoveryConfig,
        settings: &FinetuneConfig,
        seed: u64,
        start: &Agent,
    ) -> Result<Option<Self>, ControllerError> {
        (settings.keep_best_every > 0)
            .then(|| Self::new(pool, env, settings, seed, start))
            .transpose()
    }

    /// Puts `judge`'s best (the start where none beat it) into `agent`;
    /// returns the env step it was kept at and every checkpoint's gain
    /// (`None` and none without a judge).
    fn give_back(judge: Option<Self>, agent: &mut Agent) -> Result<Kept, ControllerError> {
        let Some(j) = judge else {
            return Ok((None, Vec::new()));
        };
        agent.restore_snapshot(&j.best)?;
        Ok((Some(j.best_at), j.gains))
    }

    /// The judge of one finetuning, with `start` (π_i) scored as the reference.
    fn new(
        pool: &[Arc<CompiledRobot>],
        env: &FallRecoveryConfig,
        settings: &FinetuneConfig,
        seed: u64,
        start: &Agent,
    ) -> Result<Self, ControllerError> {
        let mut designs: Vec<Arc<CompiledRobot>> = Vec::new();
        for robot in pool {
            if !designs.iter().any(|d| d.hash == robot.hash) {
                designs.push(robot.clone());
            }
        }
        let envs = designs
            .into_iter()
            .map(|d| FallRecoveryEnv::new(vec![d], env.clone()))
            .collect::<robocraft_env::Result<Vec<_>>>()?;
        let mut judge = Self {
            envs,
            falls: settings.keep_best_falls,
            seed: seed ^ KEEP_BEST_FALLS_STREAM,
            start: Vec::new(),
            best: start.snapshot(),
            best_gain: 0.0,
            best_at: 0,
            gains: Vec::new(),
        };
        judge.start = judge.returns(start)?;
        Ok(judge)
    }

    /// The deterministic returns of `agent` on every design's falls, in order.
    fn returns(&mut self, agent: &Agent) -> robocraft_agents::Result<Vec<f64>> {
        let mut policy = PolicyHandle::from_agent(agent, self.seed);
        let mut all = Vec::with_capacity(self.falls * self.envs.len());
        for env in &mut self.envs {
            all.extend(episode_returns(env, &mut policy, self.falls, self.seed)?);
        }
        Ok(all)
    }

    /// Scores the checkpoint at env step `step`; keeps it if it is the best so far.
    fn judge(&mut self, agent: &Agent, step: u64) -> robocraft_agents::Result<()> {
        let returns = self.returns(agent)?;
        // z = 1: the margin recorded is one standard error, for the reader.
        let gain = PairedGain::of(&self.start, &returns, 1.0);
        self.gains.push((step, gain));
        // The start's own gain is 0: a checkpoint must beat it, then the best so far.
        if gain.mean > self.best_gain {
            self.best = agent.snapshot();
            self.best_gain = gain.mean;
            self.best_at = step;
        }
        Ok(())
    }
}

/// Mixed into the finetuning's seed for the falls its checkpoints are
/// scored on (`"keep_bes"`), so they are not the finetuning's own.
const KEEP_BEST_FALLS_STREAM: u64 = 0x6b65_6570_5f62_6573;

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
