//! The PPO training loop on a vector env: collect a rollout of `n_steps`
//! vector steps with the current policy, compute GAE, update, log.
//!
//! The vector env auto-resets; a step that was truncated (a time limit)
//! adds `γ V(final observation)` to its reward, so that the value of the
//! cut-off future is not lost (SB3's bootstrap). Observations are
//! normalised as they arrive (the statistics updated once per
//! observation, as `VecNormalize` does); the values of a rollout's
//! observations are computed in one batch after it, with the parameters
//! that collected it.
//!
//! [`PpoTrainer::save`] is an episode boundary, as the off-policy
//! trainer's: the running episodes are cut and the envs restart from a seed
//! drawn from the loop's generator, so that a run resumed from a
//! checkpoint takes exactly the steps and updates of one that never
//! stopped.

use std::collections::VecDeque;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use robocraft_env::Env;
use robocraft_env::vector::VectorEnv;

use crate::algorithm::ppo::{PpoAgent, PpoMetrics, RewardScaler, Rollout};
use crate::error::{AgentError, Result};
use crate::run::running_episodes::EpisodeStat;
use crate::run::running_episodes::RunningEpisodes;
use crate::run::tensorboard::ScalarSink;
use crate::run::trainer::Progress;

/// The loop's counters and generators (saved in `trainer.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoTrainerState {
    /// Env steps so far (all envs).
    pub env_steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Rollouts collected (and updates made).
    pub rollouts: u64,
    /// The env-seed generator.
    pub rng: ChaCha8Rng,
    /// Seed the envs were last reset with.
    pub reset_seed: u64,
    /// The reward scaler (its running returns restart with the envs).
    pub rewards: RewardScaler,
    /// Recent finished episodes (for the progress display).
    pub recent: VecDeque<EpisodeStat>,
}

/// PPO on a vector env (see the module docs).
pub struct PpoTrainer<E: Env + 'static> {
    agent: PpoAgent,
    envs: VectorEnv<E>,
    state: PpoTrainerState,
    obs: Vec<f32>,
    running: RunningEpisodes,
    logger: Option<Box<dyn ScalarSink>>,
    last_metrics: Option<PpoMetrics>,
}

impl<E: Env + 'static> PpoTrainer<E> {
    /// A loop for `agent` on `envs`; the envs are reset from a seed drawn
    /// from the agent's seed.
    pub fn new(agent: PpoAgent, envs: VectorEnv<E>) -> Result<Self> {
        let n = envs.num_envs();
        let mut rng = ChaCha8Rng::seed_from_u64(agent.config().seed ^ 0x7070_6f5f_656e_7673);
        let state = PpoTrainerState {
            env_steps: 0,
            episodes: 0,
            rollouts: 0,
            reset_seed: rng.random(),
            rng,
            rewards: RewardScaler::new(n, agent.config().normalize_reward),
            recent: VecDeque::new(),
        };
        Self::from_parts(agent, envs, state)
    }

    /// A loop resumed from saved parts (the envs are reset with the state's seed).
    pub fn from_parts(
        agent: PpoAgent,
        mut envs: VectorEnv<E>,
        state: PpoTrainerState,
    ) -> Result<Self> {
        if envs.observation_space().dim() != agent.obs_dim()
            || envs.action_space().dim() != agent.act_dim()
        {
            return Err(AgentError::Other(format!(
                "the agent maps {} observations to {} actions, the envs have {} and {}",
                agent.obs_dim(),
                agent.act_dim(),
                envs.observation_space().dim(),
                envs.action_space().dim()
            )));
        }
        envs.set_auto_reset(true);
        let (obs, _) = envs.reset(Some(state.reset_seed))?;
        let n = envs.num_envs();
        Ok(Self {
            agent,
            envs,
            state,
            obs,
            running: RunningEpisodes::new(n),
            logger: None,
            last_metrics: None,
        })
    }

    /// The agent.
    pub fn agent(&self) -> &PpoAgent {
        &self.agent
    }

    /// The agent, mutably.
    pub fn agent_mut(&mut self) -> &mut PpoAgent {
        &mut self.agent
    }

    /// The envs.
    pub fn envs_mut(&mut self) -> &mut VectorEnv<E> {
        &mut self.envs
    }

    /// Counters and generators.
    pub fn state(&self) -> &PpoTrainerState {
        &self.state
    }

    /// Env steps so far.
    pub fn env_steps(&self) -> u64 {
        self.state.env_steps
    }

    /// Env steps per rollout.
    pub fn rollout_size(&self) -> u64 {
        self.agent.config().rollout_size(self.envs.num_envs()) as u64
    }

    /// The metrics of the last update.
    pub fn last_metrics(&self) -> Option<PpoMetrics> {
        self.last_metrics
    }

    /// Where scalars go (TensorBoard).
    pub fn set_logger(&mut self, logger: Option<Box<dyn ScalarSink>>) {
        self.logger = logger;
    }

    /// Logs one scalar through the logger, if any.
    pub fn log_scalar(&mut self, tag: &str, step: u64, value: f64) {
        if let Some(l) = self.logger.as_mut() {
            l.scalar(tag, step, value);
        }
    }

    /// The episodes finished since the last call.
    pub fn take_episodes(&mut self) -> Vec<EpisodeStat> {
        self.running.take()
    }

    /// Takes the loop apart: the agent and the envs.
    pub fn into_parts(self) -> (PpoAgent, VectorEnv<E>) {
        (self.agent, self.envs)
    }

    /// Ends the running episodes (recorded as cut) and restarts every env
    /// from a fresh seed drawn from the loop's generator.
    pub fn restart_episodes(&mut self) -> Result<()> {
        self.running.cut_all();
        self.state.reset_seed = self.state.rng.random();
        self.state.rewards.restart();
        let (obs, _) = self.envs.reset(Some(self.state.reset_seed))?;
        self.obs = obs;
        Ok(())
    }

    /// Collects one rollout with the current policy (see the module docs).
    fn collect(&mut self) -> Result<Rollout> {
        let cfg = self.agent.config().clone();
        let (n, od, ad) = (
            self.envs.num_envs(),
            self.agent.obs_dim(),
            self.agent.act_dim(),
        );
        let mut r = Rollout {
            n_steps: cfg.n_steps,
            n_envs: n,
            ..Rollout::default()
        };
        let rows = cfg.n_steps * n;
        r.obs.reserve(rows * od);
        r.pre_tanh.reserve(rows * ad);
        // (row, normalised final observation) of every truncated step.
        let mut truncated: Vec<(usize, Vec<f32>)> = Vec::new();
        for t in 0..cfg.n_steps {
            let z = self.agent.obs_norm.observe(&self.obs, cfg.clip_obs);
            let sampled = self.agent.act(&z, n)?;
            let step = self.envs.step(&sampled.actions)?;
            let dones: Vec<bool> = (0..n)
                .map(|i| step.terminated[i] || step.truncated[i])
                .collect();
            let scaled = self
                .state
                .rewards
                .scale(&step.rewards, &dones, cfg.gamma as f64);
            self.state.env_steps += n as u64;
            for (i, &done) in dones.iter().enumerate() {
                self.running.step(i, step.rewards[i]);
                if step.truncated[i] && !step.terminated[i] {
                    let last = step.infos[i]
                        .final_observation
                        .as_deref()
                        .unwrap_or(&step.obs[i * od..(i + 1) * od]);
                    truncated.push((t * n + i, self.agent.obs_norm.normalize(last, cfg.clip_obs)));
                }
                if done {
                    let last = step.infos[i]
                        .final_info
                        .as_deref()
                        .unwrap_or(&step.infos[i])
                        .clone();
                    let state = &mut self.state;
                    self.running.finish(
                        i,
                        &last,
                        state.env_steps,
                        (&mut state.episodes, &mut state.recent),
                        self.logger.as_mut(),
                    );
                }
            }
            r.obs.extend_from_slice(&z);
            r.pre_tanh.extend_from_slice(&sampled.pre_tanh);
            r.log_prob.extend_from_slice(&sampled.log_prob);
            r.rewards.extend_from_slice(&scaled);
            r.dones.extend_from_slice(&dones);
            self.obs = step.obs;
        }
        r.values = self.agent.values(&r.obs, rows)?;
        if !truncated.is_empty() {
            let finals: Vec<f32> = truncated
                .iter()
                .flat_map(|(_, o)| o.iter().copied())
                .collect();
            let v = self.agent.values(&finals, truncated.len())?;
            for ((row, _), v) in truncated.iter().zip(v) {
                r.rewards[*row] += cfg.gamma * v;
            }
        }
        let last = self.agent.obs_norm.normalize(&self.obs, cfg.clip_obs);
        let last_values = self.agent.values(&last, n)?;
        r.compute_gae(&last_values, cfg.gamma, cfg.gae_lambda);
        Ok(r)
    }

    /// One rollout and the update on it; logs the update's scalars at the
    /// env step it ends on.
    pub fn run_rollout(&mut self) -> Result<PpoMetrics> {
        let started = Instant::now();
        let rollout = self.collect()?;
        let collected = started.elapsed().as_secs_f64();
        let warmup = (self.state.rollouts as usize) < self.agent.config().value_warmup_rollouts;
        let m = self.agent.update(&rollout, warmup)?;
        let updated = started.elapsed().as_secs_f64() - collected;
        self.state.rollouts += 1;
        self.last_metrics = Some(m);
        let at = self.state.env_steps;
        let scale = self.state.rewards.scale_of_rewards();
        let lr = self.agent.config().lr as f64;
        let n_updates = self.agent.n_updates() as f64;
        if let Some(l) = self.logger.as_mut() {
            for (tag, v) in [
                ("train/policy_gradient_loss", m.policy_loss),
                ("train/value_loss", m.value_loss),
                ("train/entropy_loss", m.entropy_loss),
                ("train/approx_kl", m.approx_kl),
                ("train/clip_fraction", m.clip_fraction),
                ("train/explained_variance", m.explained_variance),
                ("train/std", m.std),
                ("train/loss", m.loss),
                ("train/n_updates", n_updates),
                ("train/learning_rate", lr),
                ("train/reward_scale", scale),
                ("train/value_warmup", f64::from(u8::from(warmup))),
                ("time/rollout_seconds", collected),
                ("time/update_seconds", updated),
            ] {
                l.scalar(tag, at, v);
            }
        }
        Ok(m)
    }

    /// Runs whole rollouts until at least `target` env steps are done (a
    /// rollout is never split, as in SB3); `progress` sees each rollout's end.
    pub fn run_until(&mut self, target: u64, progress: &mut dyn FnMut(Progress)) -> Result<()> {
        let start = Instant::now();
        let first = self.state.env_steps;
        while self.state.env_steps < target {
            self.run_rollout()?;
            let secs = start.elapsed().as_secs_f64();
            let sps = (self.state.env_steps - first) as f64 / secs.max(1e-9);
            let recent = &self.state.recent;
            if let Some(l) = self.logger.as_mut() {
                l.scalar("time/fps", self.state.env_steps, sps);
            }
            progress(Progress {
                env_steps: self.state.env_steps,
                target,
                episodes: self.state.episodes,
                updates: self.agent.n_updates(),
                last_return: recent.back().map(|e| e.ret),
                mean_return: (!recent.is_empty())
                    .then(|| recent.iter().map(|e| e.ret).sum::<f64>() / recent.len() as f64),
                steps_per_second: sps,
            });
        }
        Ok(())
    }
}
