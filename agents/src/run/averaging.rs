//! Checkpoint averaging: one agent whose networks are the element-wise
//! mean of several checkpoints' (stochastic weight averaging, Izmailov et
//! al., UAI 2018; in deep RL, Nikishin et al., 2018).
//!
//! Why: a CrossQ run's deterministic policy swings between neighbouring
//! checkpoints (a get-up rate of 35 % at one and 5 % 20k steps later), and
//! picking the best one on a few selection falls partly picks noise. The
//! mean of a run's recent checkpoints lies in the middle of the region the
//! weights wander through and is usually at least as good as its better
//! members, with less variance.
//!
//! Every network is averaged: the actor, the critics (and SAC's target
//! critics), parameters and batch-renormalisation running statistics alike.
//! The optimiser state, α, counters and generators are the newest
//! (last-named) checkpoint's, so `init_from` finetunes from the average as
//! from any checkpoint. The checkpoints must have the same networks
//! (algorithm, sizes) and action bounds.
//!
//! [`refresh_actor_statistics`] is SWA's batch-norm update for the actor:
//! it re-estimates the running statistics on replayed observations. On the
//! shipped policy's checkpoints it traded bez2's get-ups for sigmaban's
//! (see `docs/notebook/experiments.md`), so the shipped mean keeps the averaged
//! statistics.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::algorithm::agent::Agent;
use crate::algorithm::replay::{Batch, ReplayBuffer};
use crate::error::{AgentError, Result};
use crate::nn::mlp::{Mlp, MlpCache, Mode};
use crate::run::checkpoint::{load_agent, load_agent_weights, nets};

/// The mean of the checkpoints in `dirs` (at least two), as an agent with
/// the last one's settings and optimiser state.
pub fn average_checkpoints(dirs: &[PathBuf]) -> Result<Agent> {
    let Some((newest, others)) = dirs.split_last() else {
        return Err(AgentError::Other(
            "averaging needs at least two checkpoints (none given)".into(),
        ));
    };
    if others.is_empty() {
        return Err(AgentError::Other(format!(
            "averaging needs at least two checkpoints (only {} given)",
            newest.display()
        )));
    }
    let mut mean = load_agent(newest, Some(1))?;
    let mut sums: Vec<(Vec<f64>, Vec<f64>)> = networks(&mean)
        .iter()
        .map(|n| (widen(n.params()), widen(n.stats())))
        .collect();
    for dir in others {
        let agent = load_agent_weights(dir)?;
        check_same_networks(&mean, &agent, newest, dir)?;
        for ((params, stats), net) in sums.iter_mut().zip(networks(&agent)) {
            add(params, net.params());
            add(stats, net.stats());
        }
    }
    let n = dirs.len() as f64;
    for ((_, net), (params, stats)) in mean.state_mut().networks_mut().into_iter().zip(&sums) {
        store(net.params_mut(), params, n);
        store(net.stats_mut(), stats, n);
    }
    Ok(mean)
}

/// Re-estimates the actor's batch-renormalisation running statistics on
/// `batches` minibatches of observations drawn from `buffer` (SWA's
/// batch-norm update: the mean of several networks' statistics need not be
/// the statistics of their mean's activations). Only acting reads them.
/// The parameters and the BRN clock stay as they were; without batch
/// renormalisation (SAC) nothing changes.
pub fn refresh_actor_statistics(
    agent: &mut Agent,
    buffer: &ReplayBuffer,
    batches: usize,
    seed: u64,
) -> Result<()> {
    if buffer.is_empty() {
        return Err(AgentError::Other(
            "refreshing statistics needs a non-empty replay buffer".into(),
        ));
    }
    if buffer.obs_dim() != agent.obs_dim() {
        return Err(AgentError::Other(format!(
            "the replay buffer holds {} observations per row, the agent takes {}",
            buffer.obs_dim(),
            agent.obs_dim()
        )));
    }
    let (rows, threads) = (agent.config().batch_size, agent.threads());
    let actor = &mut agent.state_mut().actor;
    if !actor.spec().batch_norm {
        return Ok(());
    }
    let clock = actor.bn_steps();
    let (mut rng, mut batch, mut cache) = (
        ChaCha8Rng::seed_from_u64(seed),
        Batch::default(),
        MlpCache::default(),
    );
    for _ in 0..batches {
        buffer.sample(rows, &mut rng, &mut batch);
        actor.forward(&batch.obs, rows, Mode::Train, &mut cache, threads);
    }
    actor.set_bn_steps(clock);
    Ok(())
}

/// The networks in the checkpoint's order, which the mutable walk in
/// [`average_checkpoints`] follows.
fn networks(agent: &Agent) -> Vec<&Mlp> {
    nets(agent).into_iter().map(|(_, net)| net).collect()
}

fn check_same_networks(a: &Agent, b: &Agent, a_dir: &Path, b_dir: &Path) -> Result<()> {
    let (na, nb) = (networks(a), networks(b));
    // The specs fix the observation and action sizes; the bounds scale the
    // actions, so a mean over policies with other bounds would act wrongly.
    let same = a.config().algorithm == b.config().algorithm
        && na.len() == nb.len()
        && na.iter().zip(&nb).all(|(x, y)| x.spec() == y.spec())
        && a.action_low() == b.action_low()
        && a.action_high() == b.action_high();
    if same {
        return Ok(());
    }
    let describe = |x: &Agent| {
        format!(
            "{} with actor {:?}, critics {:?}, {} observations, actions in {:?}..{:?}",
            x.config().algorithm,
            x.config().actor_hidden,
            x.config().critic_hidden,
            x.obs_dim(),
            x.action_low(),
            x.action_high()
        )
    };
    Err(AgentError::checkpoint(
        b_dir.join("agent.json"),
        format!(
            "is {}, but {} is {}: only checkpoints with the same networks and action bounds can be averaged",
            describe(b),
            a_dir.display(),
            describe(a)
        ),
    ))
}

// Sums in f64: the mean of many f32 checkpoints then rounds once.
fn widen(x: &[f32]) -> Vec<f64> {
    x.iter().map(|&v| f64::from(v)).collect()
}

fn add(sum: &mut [f64], x: &[f32]) {
    for (s, &v) in sum.iter_mut().zip(x) {
        *s += f64::from(v);
    }
}

fn store(out: &mut [f32], sum: &[f64], n: f64) {
    for (o, &s) in out.iter_mut().zip(sum) {
        *o = (s / n) as f32;
    }
}
