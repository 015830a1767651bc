//! Augmented random search (ARS, Mania, Guy and Recht 2018, Algorithm 2
//! without state normalisation: the actor normalises its own inputs) as a
//! finetuning of π_i (`[finetune] algorithm = "ars"`).
//!
//! The learner's finetuning optimises a soft Q-value of the stochastic
//! policy on a fresh replay buffer; co-design scores the deterministic
//! policy's return on falls. On designs π0 already does well on, the first
//! never gained beyond its noise in 16k-40k env steps and often lost
//! (`docs/learning_per_cpu_hour.md` § Rounds 7-9). ARS climbs the score
//! itself: it perturbs only the actor's mean head (the last layer's
//! weights and biases of the action means, a few thousand numbers; the
//! features underneath stay π_i's), and compares each pair θ ± νδ on the
//! same falls, so that the difference of a pair is the policies' and not
//! the falls'.
//!
//! One iteration: draw N directions δ_k ~ N(0, I) in the head's
//! coordinates (a weight's coordinate is scaled by 1/√fan-in, so a unit
//! step moves each mean by about one unit whatever the width), score
//! θ + νδ_k and θ − νδ_k on the iteration's `falls` falls (fresh each
//! iteration, drawn over the pool by the env), keep the b directions
//! whose better side scored highest, and step
//! θ ← θ + α / (b σ_R) Σ_k (r⁺_k − r⁻_k) δ_k, σ_R the standard deviation
//! of the 2b mean returns used. The iterations that fit in `steps` env
//! steps run (at least one); every episode counts its full length.
//!
//! The policies of an iteration are scored on `threads` threads, each
//! with envs of its own over one shared fall cache; every score is a
//! pure function of the policy, the falls and the env settings, so the
//! result does not depend on the threads, and a killed run redoes it
//! exactly. With `keep_best_every`, the head is judged like a learner's
//! checkpoint ([`crate::learner`]'s judge) at the first iteration end
//! past each multiple of it, and at the end.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use robocraft_agents::nn::Mlp;
use robocraft_agents::run::tensorboard::ScalarSink;
use robocraft_agents::run::{episode_returns, mean};
use robocraft_agents::{Agent, PolicyHandle};
use robocraft_env::CompiledRobot;
use robocraft_env::fall_recovery::{FallCache, FallRecoveryConfig, FallRecoveryEnv};

use crate::controller::ControllerError;
use crate::finetune::FinetuneConfig;

/// Mixed into the finetuning's seed for its directions (`"ars_dirs"`).
const DIRECTIONS_STREAM: u64 = 0x6172_735f_6469_7273;
/// Mixed into the finetuning's seed for its falls (`"ars_fall"`), so they
/// are neither the judge's, the guard's nor the held-out ones.
const FALLS_STREAM: u64 = 0x6172_735f_6661_6c6c;

/// The coordinates ARS moves: indices into the actor's parameters and
/// each one's scale (1/√fan-in for a weight, 1 for a bias).
pub(crate) struct MeanHead {
    index: Vec<usize>,
    scale: Vec<f32>,
}

impl MeanHead {
    /// The mean outputs' weights and biases of `actor`'s head (its output
    /// is A means, then A log σ).
    pub(crate) fn of(actor: &Mlp, act_dim: usize) -> Result<Self, ControllerError> {
        let slot = |name: &str| {
            actor
                .param_slots()
                .iter()
                .find(|s| s.name == name)
                .cloned()
                .ok_or_else(|| format!("ars: the actor has no `{name}`"))
        };
        let (w, b) = (slot("head.weight")?, slot("head.bias")?);
        let (fan_in, out) = (w.shape[0], w.shape[1]);
        if out != 2 * act_dim || b.shape != [out] {
            return Err(format!(
                "ars: the actor's head is {fan_in} × {out}, not a head of {act_dim} means and {act_dim} log σ"
            )
            .into());
        }
        let w_scale = 1.0 / (fan_in as f32).sqrt();
        let mut index = Vec::with_capacity((fan_in + 1) * act_dim);
        let mut scale = Vec::with_capacity(index.capacity());
        for i in 0..fan_in {
            for j in 0..act_dim {
                index.push(w.offset + i * out + j);
                scale.push(w_scale);
            }
        }
        for j in 0..act_dim {
            index.push(b.offset + j);
            scale.push(1.0);
        }
        Ok(Self { index, scale })
    }

    /// Coordinates moved.
    pub(crate) fn len(&self) -> usize {
        self.index.len()
    }

    /// Adds `by · delta` (in the head's coordinates) to `actor`'s parameters.
    pub(crate) fn add(&self, actor: &mut Mlp, delta: &[f32], by: f32) {
        let params = actor.params_mut();
        for ((&i, &s), &d) in self.index.iter().zip(&self.scale).zip(delta) {
            params[i] += by * s * d;
        }
    }
}

/// What a search did.
pub(crate) struct ArsOutcome {
    /// Env steps spent (iterations × N × 2 × falls × episode length).
    pub steps: u64,
    /// Mean return of the last iteration's perturbed policies.
    pub mean_return: Option<f64>,
}

/// One finetuning's search: what it runs on and how.
pub(crate) struct Search<'a> {
    /// The designs whose falls score the policies.
    pub pool: &'a [Arc<CompiledRobot>],
    /// Their env settings.
    pub env: &'a FallRecoveryConfig,
    /// `steps`, `keep_best_every` and `[finetune.ars]`.
    pub finetune: &'a FinetuneConfig,
    /// Seeds the directions and the falls.
    pub seed: u64,
    /// Threads that score an iteration's policies.
    pub threads: usize,
}

impl Search<'_> {
    /// Runs the search ([`FinetuneConfig::ars_plan`]) on `agent`'s actor in
    /// place; `judge(agent, env steps so far)` is called after each
    /// iteration the plan judges. The `logger` gets each iteration's mean
    /// score of its candidates (`finetune/ars_mean_return`) and its step's
    /// size in head coordinates (`finetune/ars_step_norm`), at its env steps.
    pub(crate) fn run(
        &self,
        agent: &mut Agent,
        mut logger: Option<Box<dyn ScalarSink>>,
        judge: &mut dyn FnMut(&Agent, u64) -> Result<(), ControllerError>,
    ) -> Result<ArsOutcome, ControllerError> {
        let Self {
            pool,
            env,
            finetune,
            seed,
            threads,
        } = *self;
        let settings = &finetune.ars_settings();
        let plan = finetune.ars_plan(env.max_steps() as u64);
        let head = MeanHead::of(agent.actor(), agent.act_dim())?;
        let n = settings.directions;
        let b = settings.top_directions();
        let cache = FallCache::new();
        let workers = threads.clamp(1, 2 * n);
        let mut envs = (0..workers)
            .map(|_| {
                FallRecoveryEnv::new(pool.to_vec(), env.clone())
                    .map(|e| e.with_fall_cache(cache.clone()))
            })
            .collect::<robocraft_env::Result<Vec<_>>>()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ DIRECTIONS_STREAM);
        let falls_seed = seed ^ FALLS_STREAM;
        let mut last_mean = None;
        for t in 0..plan.iterations {
            let deltas: Vec<Vec<f32>> = (0..n)
                .map(|_| {
                    (0..head.len())
                        .map(|_| StandardNormal.sample(&mut rng))
                        .collect()
                })
                .collect();
            let base = PolicyHandle::from_agent(agent, seed);
            // Candidate 2k is θ + νδ_k, 2k + 1 is θ − νδ_k.
            let policies = (0..2 * n)
                .map(|c| {
                    let sign = if c % 2 == 0 { 1.0 } else { -1.0 };
                    base.with_edited_actor(|a| {
                        head.add(a, &deltas[c / 2], sign * settings.noise as f32)
                    })
                })
                .collect::<robocraft_agents::Result<Vec<_>>>()?;
            let fall0 = falls_seed.wrapping_add(t * settings.falls as u64);
            let scores = score_all(&policies, &mut envs, settings.falls, fall0)?;
            last_mean = Some(mean(&scores));
            let mut order: Vec<usize> = (0..n).collect();
            let best_side = |k: usize| scores[2 * k].max(scores[2 * k + 1]);
            order.sort_by(|&x, &y| best_side(y).total_cmp(&best_side(x)).then(x.cmp(&y)));
            let used = &order[..b];
            let returns: Vec<f64> = used
                .iter()
                .flat_map(|&k| [scores[2 * k], scores[2 * k + 1]])
                .collect();
            let m = mean(&returns);
            let mut step_norm = 0.0;
            let sd = (returns.iter().map(|r| (r - m).powi(2)).sum::<f64>() / returns.len() as f64)
                .sqrt();
            if sd > 1e-9 {
                let mut step = vec![0f32; head.len()];
                for &k in used {
                    let w = ((scores[2 * k] - scores[2 * k + 1]) * settings.step / (b as f64 * sd))
                        as f32;
                    for (s, d) in step.iter_mut().zip(&deltas[k]) {
                        *s += w * d;
                    }
                }
                head.add(agent.actor_mut(), &step, 1.0);
                step_norm = step
                    .iter()
                    .map(|s| f64::from(*s).powi(2))
                    .sum::<f64>()
                    .sqrt();
            }
            if let Some(l) = logger.as_mut() {
                let at = (t + 1) * plan.per_iteration;
                l.scalar("finetune/ars_mean_return", at, mean(&scores));
                l.scalar("finetune/ars_step_norm", at, step_norm);
            }
            if plan.judged.contains(&(t + 1)) {
                judge(agent, (t + 1) * plan.per_iteration)?;
            }
        }
        if let Some(l) = logger.as_mut() {
            l.flush();
        }
        Ok(ArsOutcome {
            steps: plan.steps(),
            mean_return: last_mean,
        })
    }
}

/// Mean returns of each policy on the same `falls` falls from reset seed
/// `fall0` on, the policies shared out over the envs' threads.
fn score_all(
    policies: &[PolicyHandle],
    envs: &mut [FallRecoveryEnv],
    falls: usize,
    fall0: u64,
) -> Result<Vec<f64>, ControllerError> {
    let next = AtomicUsize::new(0);
    let mut scores = vec![0.0; policies.len()];
    let results = std::thread::scope(|s| {
        let handles: Vec<_> = envs
            .iter_mut()
            .map(|env| {
                let next = &next;
                s.spawn(move || -> robocraft_agents::Result<Vec<(usize, f64)>> {
                    let mut mine = Vec::new();
                    loop {
                        let c = next.fetch_add(1, Ordering::Relaxed);
                        let Some(policy) = policies.get(c) else {
                            return Ok(mine);
                        };
                        let mut p = policy.clone();
                        mine.push((c, mean(&episode_returns(env, &mut p, falls, fall0)?)));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .map_err(|_| "ars: a scoring thread panicked".to_string())
            })
            .collect::<Vec<_>>()
    });
    for r in results {
        for (c, v) in r?? {
            scores[c] = v;
        }
    }
    Ok(scores)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use robocraft_agents::nn::brn::BrnConfig;
    use robocraft_agents::nn::{Mlp, MlpCache, MlpSpec};

    use super::MeanHead;

    #[test]
    fn the_mean_head_moves_the_means_and_no_log_sigma() {
        let act = 3;
        let spec = MlpSpec {
            input: 5,
            hidden: vec![7, 6],
            output: 2 * act,
            batch_norm: true,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let actor = Mlp::new(spec, BrnConfig::default(), &mut rng);
        let head = MeanHead::of(&actor, act).unwrap();
        assert_eq!(head.len(), (6 + 1) * act);
        let obs: Vec<f32> = (0..4 * 5).map(|i| (i as f32 * 0.37).sin()).collect();
        let out = |m: &Mlp| {
            let mut cache = MlpCache::default();
            m.forward_eval(&obs, 4, &mut cache, 1);
            cache.output().to_vec()
        };
        let before = out(&actor);
        let mut moved = actor.clone();
        let delta: Vec<f32> = (0..head.len()).map(|i| 1.0 + i as f32 * 0.01).collect();
        head.add(&mut moved, &delta, 0.5);
        let after = out(&moved);
        for r in 0..4 {
            for j in 0..2 * act {
                let (b, a) = (before[r * 2 * act + j], after[r * 2 * act + j]);
                if j < act {
                    assert!((a - b).abs() > 1e-3, "mean {j} of row {r} did not move");
                } else {
                    assert_eq!(a, b, "log σ {} of row {r} moved", j - act);
                }
            }
        }
        // Back by the same step: where it started.
        head.add(&mut moved, &delta, -0.5);
        for (a, b) in out(&moved).iter().zip(&before) {
            assert!((a - b).abs() < 1e-5);
        }
        let wrong = MeanHead::of(&actor, act + 1);
        assert!(wrong.is_err());
    }
}
