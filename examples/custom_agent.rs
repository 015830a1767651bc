//! Writing a new agent against the `Env` trait: a model-predictive
//! controller that plans with a second copy of the env, using a trained
//! policy as its prior.
//!
//! ```text
//! cargo run --release --example custom_agent -- [robot] [--falls N] [--plans P] [--horizon H] [--policy CKPT] [--no-randomization] [--expect-gain G]
//! ```
//! Defaults: bez1, 8 held-out falls, 8 plans, a 1.5 s horizon, the shipped
//! policy. Every 0.5 s the agent ([`Planner`]) copies the episode's state
//! (positions, velocities, servo targets) into its model env (the same
//! robot without domain randomisation: the model is not exactly the
//! world), tries each plan there for the horizon, and carries out the
//! best one's first half-second. A plan is the prior policy's action plus
//! a constant offset per servo: none, the last best plan's, and offsets
//! drawn from a normal. A plan scores the env's reward plus a bonus for
//! head height along the way, and loses heavily for ending the episode
//! early (a trunk past the pitch or pitch-rate limit: how the policy's
//! failed get-ups end).
//!
//! On the same held-out falls it prints the planner's return beside the
//! prior policy's alone and the zero-action policy's (the servos hold the
//! fall's targets), and how often each got up. `--expect-gain G` makes a
//! planner that does not beat the zero-action policy by G per episode an
//! error (exit status 1): the smoke test of `make examples`.
//!
//! Anything that implements `robocraft_env::Policy` (observations in,
//! actions out; the trait the trained agents implement too) runs on any
//! `Env` the same way; this one also reads the simulator's state, which a
//! learnt policy never sees.

use std::path::PathBuf;
use std::sync::Arc;

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use robocraft_agents::PolicyHandle;
use robocraft_env::Env;
use robocraft_env::fall_recovery::{
    EpisodeRecord, FallRecoveryConfig, FallRecoveryEnv, FallResetOptions, SettledState,
};

mod common;

/// Servos the actions drive: elbow, shoulder pitch, hip pitch, knee, ankle pitch.
const JOINTS: usize = 5;
/// Control steps carried out between two plannings (0.5 s at 20 Hz).
const REPLAN_STEPS: usize = 10;
/// A plan's bonus per metre of head height per control step: the reward
/// alone says little until the head is near standing height.
const HEIGHT_BONUS: f64 = 4.0;
/// What a plan loses for ending the episode early.
const TERMINATION_COST: f64 = 50.0;
/// How much better (in score) than the prior's own plan an offset plan
/// must be predicted to do to be carried out.
const SWITCH_MARGIN: f64 = 20.0;
/// Standard deviation of the drawn offsets (rad/s; the actions' bound is 2π).
const OFFSET_STD: f32 = 0.5;
/// Held-out falls are reset with seeds from here on.
const HELD_OUT_SEED: u64 = 10_000;

/// The trained policy's deterministic action for one observation.
fn prior_action(prior: &PolicyHandle, obs: &[f32]) -> robocraft_env::Result<Vec<f32>> {
    prior
        .actions(obs, 1, true)
        .map_err(|e| robocraft_env::EnvError::Policy(e.to_string()))
}

/// `action + offset`, within the bound.
fn offset(mut action: Vec<f32>, by: &[f32; JOINTS], bound: f32) -> Vec<f32> {
    for (a, o) in action.iter_mut().zip(by) {
        *a = (*a + o).clamp(-bound, bound);
    }
    action
}

/// The model-predictive controller (see the module docs).
struct Planner {
    /// The world's env settings and robot, reset to the episode's seed
    /// from copies of the world's state.
    model: FallRecoveryEnv,
    /// The episode's seed: resetting the model with it draws the world's
    /// domain randomisation again.
    seed: u64,
    /// The randomisation's servo-target offsets, per actuator (learnt at
    /// the first planning): the model adds them to a start state's
    /// targets, which the world's state already holds.
    offsets: Option<Vec<f64>>,
    prior: PolicyHandle,
    plans: usize,
    horizon: usize,
    bound: f32,
    rng: rand_chacha::ChaCha8Rng,
    /// The offset being carried out and the control steps so far.
    current: [f32; JOINTS],
    step: usize,
}

impl Planner {
    fn new(
        robot: &str,
        config: &FallRecoveryConfig,
        prior: PolicyHandle,
        plans: usize,
        horizon: usize,
        seed: u64,
    ) -> robocraft_env::Result<Self> {
        let model = FallRecoveryEnv::from_names(&[robot], config.clone())?;
        let bound = model.action_space().high[0];
        Ok(Self {
            model,
            seed,
            offsets: None,
            prior,
            plans,
            horizon,
            bound,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
            current: [0.0; JOINTS],
            step: 0,
        })
    }

    /// The offsets of one planning: none, the last best one, drawn ones.
    fn candidates(&mut self) -> Vec<[f32; JOINTS]> {
        let normal = Normal::new(0.0, OFFSET_STD).expect("a positive deviation");
        let mut out = vec![[0.0; JOINTS], self.current];
        while out.len() < self.plans {
            out.push(std::array::from_fn(|_| normal.sample(&mut self.rng)));
        }
        out
    }

    /// A plan's score from `start` in the model env.
    fn score(
        &mut self,
        start: &Arc<SettledState>,
        by: &[f32; JOINTS],
    ) -> robocraft_env::Result<f64> {
        let options = FallResetOptions {
            start: Some(start.clone()),
            ..Default::default()
        };
        let (mut obs, _) = self.model.reset(Some(self.seed), Some(&options))?;
        let mut score = 0.0;
        for _ in 0..self.horizon {
            let action = offset(prior_action(&self.prior, &obs)?, by, self.bound);
            let step = self.model.step(&action)?;
            let height = step.info.scalars.get("head_height").copied().unwrap_or(0.0);
            score += step.reward + HEIGHT_BONUS * height.max(0.0);
            if step.terminated {
                return Ok(score - TERMINATION_COST);
            }
            if step.done() {
                break;
            }
            obs = step.obs;
        }
        Ok(score)
    }

    /// Plans from the world's state and keeps the best offset.
    fn replan(&mut self, start: SettledState) -> robocraft_env::Result<()> {
        let start = Arc::new(start);
        let candidates = self.candidates();
        // The prior's own plan first: the model is not the world, so an
        // offset replaces it only when predicted to be clearly better.
        let prior = self.score(&start, &candidates[0])?;
        let mut best = (prior + SWITCH_MARGIN, [0.0; JOINTS]);
        for by in &candidates[1..] {
            let s = self.score(&start, by)?;
            if s > best.0 {
                best = (s, *by);
            }
        }
        self.current = best.1;
        Ok(())
    }

    /// The randomisation's target offsets: the world's targets at the
    /// episode's start (`ctrl`) less those of the same fall without
    /// randomisation.
    fn learn_offsets(&self, ctrl: &[f64]) -> robocraft_env::Result<Vec<f64>> {
        let mut config = self.model.config().clone();
        config.randomization.enabled = false;
        let robot = self.model.pool()[0].clone();
        let mut plain = FallRecoveryEnv::new(vec![robot], config)?;
        plain.reset(Some(self.seed), None)?;
        let data = plain
            .data()
            .ok_or_else(|| robocraft_env::EnvError::Other("no episode after a reset".into()))?;
        Ok(ctrl.iter().zip(data.ctrl()).map(|(c, p)| c - p).collect())
    }

    /// One action in `world`, planning every [`REPLAN_STEPS`] control steps.
    fn act_in(&mut self, world: &FallRecoveryEnv, obs: &[f32]) -> robocraft_env::Result<Vec<f32>> {
        if self.step.is_multiple_of(REPLAN_STEPS) {
            let data = world
                .data()
                .ok_or_else(|| robocraft_env::EnvError::Other("no episode to plan in".into()))?;
            let ctrl = data.ctrl().to_vec();
            let (qpos, qvel) = (data.qpos().to_vec(), data.qvel().to_vec());
            if self.offsets.is_none() {
                self.offsets = Some(self.learn_offsets(&ctrl)?);
            }
            let offsets = self.offsets.as_deref().unwrap_or_default();
            let ctrl = ctrl.iter().zip(offsets).map(|(c, o)| c - o).collect();
            self.replan(SettledState { qpos, qvel, ctrl })?;
        }
        self.step += 1;
        Ok(offset(
            prior_action(&self.prior, obs)?,
            &self.current,
            self.bound,
        ))
    }
}

/// One episode of `act` from the fall `seed` picks.
fn run_episode(
    env: &mut FallRecoveryEnv,
    seed: u64,
    mut act: impl FnMut(&FallRecoveryEnv, &[f32]) -> robocraft_env::Result<Vec<f32>>,
) -> robocraft_env::Result<EpisodeRecord> {
    let (mut obs, _) = env.reset(Some(seed), None)?;
    let mut record = EpisodeRecord::starting_at(&obs);
    loop {
        let action = act(env, &obs)?;
        let step = env.step(&action)?;
        record.add(&step);
        if step.done() {
            return Ok(record);
        }
        obs = step.obs;
    }
}

fn mean_return(records: &[EpisodeRecord]) -> f64 {
    records.iter().map(|r| r.ret).sum::<f64>() / records.len().max(1) as f64
}

/// The command line.
struct Options {
    robot: String,
    falls: u64,
    plans: usize,
    horizon: usize,
    policy: Option<PathBuf>,
    randomize: bool,
    expect_gain: Option<f64>,
}

fn options() -> Result<Options, Box<dyn std::error::Error + Send + Sync>> {
    let mut o = Options {
        robot: "bez1".into(),
        falls: 8,
        plans: 8,
        horizon: 30,
        policy: None,
        randomize: true,
        expect_gain: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--falls" => o.falls = value()?.parse()?,
            "--plans" => o.plans = value()?.parse()?,
            "--horizon" => o.horizon = value()?.parse()?,
            "--policy" => o.policy = Some(value()?.into()),
            "--no-randomization" => o.randomize = false,
            "--expect-gain" => o.expect_gain = Some(value()?.parse()?),
            _ if a.starts_with("--") => return Err(format!("unknown option {a}").into()),
            _ => o.robot = a,
        }
    }
    if o.falls == 0 || o.plans < 2 || o.horizon < REPLAN_STEPS {
        return Err(format!(
            "--falls must be at least 1, --plans at least 2, --horizon at least {REPLAN_STEPS} steps"
        )
        .into());
    }
    o.robot = common::robot_name(o.robot);
    Ok(o)
}

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let o = options()?;
    let policy = match &o.policy {
        Some(p) => p.clone(),
        None => robocraft_codesign::shipped_policy()?,
    };
    let prior = robocraft_agents::run::load_policy(&policy)?;
    let mut config = FallRecoveryConfig::default();
    config.randomization.enabled = o.randomize;
    println!(
        "planner with prior {} on {}: {} plans over {:.1} s every {:.1} s, {} held-out falls",
        policy.display(),
        common::describe_robot(&o.robot)?,
        o.plans,
        o.horizon as f64 * config.control_dt,
        REPLAN_STEPS as f64 * config.control_dt,
        o.falls
    );
    let mut world = FallRecoveryEnv::from_names(&[o.robot.as_str()], config)?;
    let started = std::time::Instant::now();
    let (mut planned, mut alone, mut zero) = (Vec::new(), Vec::new(), Vec::new());
    for seed in HELD_OUT_SEED..HELD_OUT_SEED + o.falls {
        let mut planner = Planner::new(
            &o.robot,
            world.config(),
            prior.clone(),
            o.plans,
            o.horizon,
            seed,
        )?;
        let r = run_episode(&mut world, seed, |w, obs| planner.act_in(w, obs))?;
        let p = run_episode(&mut world, seed, |_, obs| prior_action(&prior, obs))?;
        let z = run_episode(&mut world, seed, |_, _| Ok(vec![0.0; JOINTS]))?;
        println!(
            "fall {seed}: {} (policy alone {:.2}{}, zero action {:.2})",
            common::outcome(&r),
            p.ret,
            if p.success { ", got up" } else { "" },
            z.ret
        );
        planned.push(r);
        alone.push(p);
        zero.push(z);
    }
    let got_up = |r: &[EpisodeRecord]| r.iter().filter(|e| e.success).count();
    let (mine, base) = (mean_return(&planned), mean_return(&zero));
    println!(
        "{}: planner return {mine:.2} (got up from {} of {} falls), policy alone {:.2} ({}), zero action {base:.2} ({}) on the same falls, in {:.0} s",
        o.robot,
        got_up(&planned),
        o.falls,
        mean_return(&alone),
        got_up(&alone),
        got_up(&zero),
        started.elapsed().as_secs_f64()
    );
    if let Some(g) = o.expect_gain
        && mine < base + g
    {
        return Err(format!(
            "--expect-gain {g}: the planner's return {mine:.2} is not {g} above the zero-action policy's {base:.2}"
        )
        .into());
    }
    Ok(())
}
