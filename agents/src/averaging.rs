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

use std::path::{Path, PathBuf};

use crate::agent::Agent;
use crate::checkpoint::{load_agent, load_agent_weights};
use crate::error::{AgentError, Result};
use crate::mlp::Mlp;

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
    let state = mean.state_mut();
    let nets = std::iter::once(state.actor)
        .chain(state.critics.iter_mut())
        .chain(state.targets.into_iter().flat_map(|t| t.iter_mut()));
    for (net, (params, stats)) in nets.zip(&sums) {
        store(net.params_mut(), params, n);
        store(net.stats_mut(), stats, n);
    }
    Ok(mean)
}

/// The actor, the critics and (SAC) the target critics, in a fixed order.
fn networks(agent: &Agent) -> Vec<&Mlp> {
    let mut v = vec![agent.actor()];
    v.extend(agent.critics());
    v.extend(agent.targets().into_iter().flatten());
    v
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
