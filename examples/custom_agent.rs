//! Writing a new agent against the `Env` trait: a keyframe get-up
//! controller whose poses are learnt by the cross-entropy method (CEM).
//!
//! ```text
//! cargo run --release --example custom_agent -- [robot] [--generations G] [--population P] [--falls F] [--eval E] [--threads T]
//! ```
//! Defaults: bez1, 12 generations of 16 candidates, each scored on 6
//! training falls, then 12 held-out falls, 2 threads. The controller
//! ([`Keyframes`]) reads the trunk pitch of the first observation to tell
//! a fall on the face from one on the back, then drives the five sagittal
//! servo targets through four poses of that side (1.25 s each) and on to
//! the standing pose (all zero), reading the current targets from the
//! observation. CEM ([`Cem`]) samples pose sets around a mean, keeps the
//! best quarter by mean return on the training falls and moves the mean
//! and spread to them. At the end the learnt controller and the
//! zero-action policy are scored on the same held-out falls (seeds the
//! learner never saw), and both are printed: the controller's return
//! beside the baseline's, and how often each got up.
//!
//! Anything that implements `robocraft_env::Policy` (observations in,
//! actions out; the trait the trained agents implement too) runs on any
//! `Env` this way; `robocraft train` trains the paper's agents.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use robocraft_env::fall_recovery::observation::{RPY, TARGETS};
use robocraft_env::fall_recovery::{EpisodeRecord, FallRecoveryConfig, FallRecoveryEnv};
use robocraft_env::{Env, Policy};

mod common;

/// Poses per side.
const POSES: usize = 4;
/// Control steps each pose is driven towards (1.25 s at 20 Hz).
const POSE_STEPS: usize = 25;
/// Servo targets per pose: elbow, shoulder pitch, hip pitch, knee, ankle pitch.
const JOINTS: usize = 5;
/// Parameters of a controller: the poses of both sides (rad).
const PARAMS: usize = 2 * POSES * JOINTS;
/// Held-out falls are reset with seeds from here on, far from the
/// training falls' `0..F`.
const HELD_OUT_SEED: u64 = 10_000;

/// A get-up as four poses per side (face down, on the back), each driven
/// towards for [`POSE_STEPS`] control steps by a proportional law on the
/// servo targets, then the standing pose.
#[derive(Clone)]
struct Keyframes {
    /// `[side][pose][joint]`, flattened (side 0: face down, pitch > 0).
    poses: [f32; PARAMS],
    /// Proportional gain (1/s) from target error to target velocity.
    gain: f32,
    /// The action space's bound (rad/s).
    max_speed: f32,
    /// The side of this episode's fall and its control steps so far.
    side: usize,
    step: usize,
}

impl Keyframes {
    /// Starts an episode whose first observation is `obs`.
    fn begin(&mut self, obs: &[f32]) {
        self.side = usize::from(obs[RPY.start + 1] <= 0.0);
        self.step = 0;
    }

    /// The pose driven towards now.
    fn goal(&self) -> [f32; JOINTS] {
        let pose = self.step / POSE_STEPS;
        if pose >= POSES {
            return [0.0; JOINTS];
        }
        let at = (self.side * POSES + pose) * JOINTS;
        self.poses[at..at + JOINTS].try_into().expect("five joints")
    }
}

impl Policy for Keyframes {
    fn act(&mut self, obs: &[f32], n: usize) -> robocraft_env::Result<Vec<f32>> {
        let width = obs.len() / n.max(1);
        let mut actions = Vec::with_capacity(n * JOINTS);
        for row in obs.chunks(width) {
            let goal = self.goal();
            actions.extend((0..JOINTS).map(|i| {
                (self.gain * (goal[i] - row[TARGETS.start + i]))
                    .clamp(-self.max_speed, self.max_speed)
            }));
        }
        self.step += 1;
        Ok(actions)
    }
}

/// The zero-action policy: the servos hold the targets the fall left.
struct ZeroAction;

impl Policy for ZeroAction {
    fn act(&mut self, obs: &[f32], n: usize) -> robocraft_env::Result<Vec<f32>> {
        let _ = obs;
        Ok(vec![0.0; n * JOINTS])
    }
}

/// Runs one episode of `policy` on any env from the fall `seed` picks;
/// `begin` sees the first observation.
fn run_episode<E: Env, P: Policy>(
    env: &mut E,
    policy: &mut P,
    begin: impl FnOnce(&mut P, &[f32]),
    seed: u64,
) -> robocraft_env::Result<EpisodeRecord> {
    let (mut obs, _) = env.reset(Some(seed), None)?;
    begin(policy, &obs);
    let mut record = EpisodeRecord::starting_at(&obs);
    loop {
        let step = env.step(&policy.act(&obs, 1)?)?;
        record.add(&step);
        if step.done() {
            return Ok(record);
        }
        obs = step.obs;
    }
}

/// The episodes of a controller with `poses` on the falls of `seeds`.
fn episodes(
    env: &mut FallRecoveryEnv,
    template: &Keyframes,
    poses: &[f32; PARAMS],
    seeds: impl Iterator<Item = u64>,
) -> robocraft_env::Result<Vec<EpisodeRecord>> {
    let mut agent = Keyframes {
        poses: *poses,
        ..template.clone()
    };
    seeds
        .map(|s| run_episode(env, &mut agent, Keyframes::begin, s))
        .collect()
}

fn mean_return(records: &[EpisodeRecord]) -> f64 {
    records.iter().map(|r| r.ret).sum::<f64>() / records.len().max(1) as f64
}

/// The cross-entropy method over the controller's poses: a diagonal
/// Gaussian whose mean and spread move to the best quarter of each
/// generation.
struct Cem {
    mean: [f32; PARAMS],
    std: [f32; PARAMS],
    rng: rand_chacha::ChaCha8Rng,
}

impl Cem {
    /// Poses start at the standing pose, spread by one radian.
    fn new(seed: u64) -> Self {
        Self {
            mean: [0.0; PARAMS],
            std: [1.0; PARAMS],
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// `n` candidates; the first is the mean itself (so the best found so
    /// far is always scored again).
    fn ask(&mut self, n: usize) -> Vec<[f32; PARAMS]> {
        let unit = Normal::new(0.0f32, 1.0).expect("a unit normal");
        let mut out = vec![self.mean];
        while out.len() < n {
            let mut x = self.mean;
            for (i, v) in x.iter_mut().enumerate() {
                *v = (*v + self.std[i] * unit.sample(&mut self.rng)).clamp(-3.0, 3.0);
            }
            out.push(x);
        }
        out
    }

    /// Moves the mean and spread to the best quarter of `scored`.
    fn tell(&mut self, mut scored: Vec<([f32; PARAMS], f64)>) {
        scored.sort_by(|a, b| b.1.total_cmp(&a.1));
        let elites = &scored[..(scored.len() / 4).max(2).min(scored.len())];
        let k = elites.len() as f32;
        for i in 0..PARAMS {
            let m = elites.iter().map(|(x, _)| x[i]).sum::<f32>() / k;
            let var = elites.iter().map(|(x, _)| (x[i] - m).powi(2)).sum::<f32>() / k;
            self.mean[i] = m;
            // A floor keeps the search alive; the noise term shrinks it slowly.
            self.std[i] = (0.7 * var.sqrt() + 0.3 * self.std[i]).max(0.05);
        }
    }
}

/// The command line.
struct Options {
    robot: String,
    generations: usize,
    population: usize,
    falls: u64,
    eval: u64,
    threads: usize,
}

fn options() -> Result<Options, Box<dyn std::error::Error>> {
    let mut o = Options {
        robot: "bez1".into(),
        generations: 12,
        population: 16,
        falls: 6,
        eval: 12,
        threads: 2,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--generations" => o.generations = value()?.parse()?,
            "--population" => o.population = value()?.parse()?,
            "--falls" => o.falls = value()?.parse()?,
            "--eval" => o.eval = value()?.parse()?,
            "--threads" => o.threads = value()?.parse()?,
            _ if a.starts_with("--") => return Err(format!("unknown option {a}").into()),
            _ => o.robot = a,
        }
    }
    if o.population < 4 || o.falls == 0 || o.eval == 0 || o.threads == 0 {
        return Err("--population must be at least 4; --falls, --eval and --threads at least 1".into());
    }
    o.robot = common::robot_name(o.robot);
    Ok(o)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let o = options()?;
    let config = FallRecoveryConfig::default();
    println!(
        "keyframe controller learnt by CEM on {}: {} generations × {} candidates × {} falls, then {} held-out falls",
        common::describe_robot(&o.robot)?,
        o.generations,
        o.population,
        o.falls,
        o.eval
    );
    let mut envs = (0..o.threads)
        .map(|_| FallRecoveryEnv::from_names(&[o.robot.as_str()], config.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    let template = Keyframes {
        poses: [0.0; PARAMS],
        gain: 8.0,
        max_speed: envs[0].action_space().high[0],
        side: 0,
        step: 0,
    };
    let mut cem = Cem::new(0);
    for generation in 0..o.generations {
        let candidates = cem.ask(o.population);
        // Candidates split over the threads, one env each.
        let chunk = candidates.len().div_ceil(o.threads);
        let scores: Vec<f64> = std::thread::scope(|s| {
            let handles: Vec<_> = candidates
                .chunks(chunk)
                .zip(envs.iter_mut())
                .map(|(part, env)| {
                    let template = &template;
                    s.spawn(move || {
                        part.iter()
                            .map(|p| episodes(env, template, p, 0..o.falls).map(|r| mean_return(&r)))
                            .collect::<robocraft_env::Result<Vec<f64>>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("a scoring thread panicked"))
                .collect::<robocraft_env::Result<Vec<Vec<f64>>>>()
        })?
        .into_iter()
        .flatten()
        .collect();
        let best = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        println!(
            "generation {:>2}: mean's return {:6.2}, best {:6.2} on the training falls",
            generation + 1,
            scores[0],
            best
        );
        cem.tell(candidates.into_iter().zip(scores).collect());
    }

    let env = &mut envs[0];
    let held_out = HELD_OUT_SEED..HELD_OUT_SEED + o.eval;
    let learnt = episodes(env, &template, &cem.mean, held_out.clone())?;
    let zero: Vec<EpisodeRecord> = held_out
        .clone()
        .map(|s| run_episode(env, &mut ZeroAction, |_, _| {}, s))
        .collect::<Result<_, _>>()?;
    for (seed, (r, z)) in held_out.zip(learnt.iter().zip(&zero)) {
        println!(
            "fall {seed}: {} (zero action: return {:.2})",
            common::outcome(r),
            z.ret
        );
    }
    let got_up = |r: &[EpisodeRecord]| r.iter().filter(|e| e.success).count();
    println!(
        "{}: learnt controller return {:.2} (got up from {} of {} falls), zero action {:.2} (got up from {}) on the same held-out falls",
        o.robot,
        mean_return(&learnt),
        got_up(&learnt),
        o.eval,
        mean_return(&zero),
        got_up(&zero)
    );
    Ok(())
}
