//! What a SAC/CrossQ agent has learned, apart from the code that updates
//! it: the networks, optimisers, α and counters ([`AgentState`]), the
//! critics' targets ([`CriticTargets`]) and what an update reports
//! ([`UpdateMetrics`]). Both backends (the fused update in `fused/` and
//! candle's in `candle/`) update this one state, and checkpoints write and
//! read it, so neither backend imports the other's code.

use rand_chacha::ChaCha8Rng;

use crate::algorithm::config::AgentConfig;
use crate::nn::adam::Adam;
use crate::nn::mlp::Mlp;

/// What one update reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateMetrics {
    /// Critic loss (sum over the two critics of ½ mean squared TD error).
    pub critic_loss: f32,
    /// Actor loss, when the actor was updated.
    pub actor_loss: Option<f32>,
    /// Entropy-coefficient loss, when α was updated.
    pub ent_coef_loss: Option<f32>,
    /// α used by this update.
    pub ent_coef: f32,
    /// Mean Q of the batch's state-actions (both critics).
    pub mean_q: f32,
    /// Policy entropy estimate `−mean log π` when the actor was updated.
    pub entropy: Option<f32>,
}

/// What an update needs besides the state and the batch, on either backend.
pub(crate) struct UpdateInputs<'a> {
    pub config: &'a AgentConfig,
    pub act_dim: usize,
    /// Whether this update steps the actor (and α).
    pub actor_due: bool,
    /// Leave the actor's running statistics as they are.
    pub actor_stats_frozen: bool,
    /// Leave the critics' running statistics as they are.
    pub critic_stats_frozen: bool,
    /// The finetuning anchor's actor and penalty weight.
    pub anchor: Option<(&'a mut Mlp, f32)>,
    /// The learner's threads (candle's: those of the host's Adam steps).
    pub threads: usize,
}

/// What the twin critics bootstrap from.
#[derive(Clone, Debug)]
pub enum CriticTargets {
    /// CrossQ: no target networks; batch renormalisation over the joint
    /// batch of current and next state–actions takes their place.
    None,
    /// SAC: Polyak-averaged copies of both critics,
    /// `θ' ← (1 − τ) θ' + τ θ` after every update.
    Polyak(Box<[Mlp; 2]>),
}

impl CriticTargets {
    /// The target networks, where there are any.
    pub fn networks(&self) -> Option<&[Mlp; 2]> {
        match self {
            CriticTargets::None => None,
            CriticTargets::Polyak(t) => Some(t),
        }
    }

    fn networks_mut(&mut self) -> Option<&mut [Mlp; 2]> {
        match self {
            CriticTargets::None => None,
            CriticTargets::Polyak(t) => Some(t),
        }
    }
}

/// Everything an agent has learned and resumes from, apart from its
/// settings and the acting stream: networks, optimisers, α, the update
/// count and the noise stream of the updates. The one state that
/// checkpoints write and read (`crate::run::checkpoint`), field by field.
#[derive(Clone, Debug)]
pub(crate) struct AgentState {
    pub actor: Mlp,
    pub critics: [Mlp; 2],
    pub targets: CriticTargets,
    pub actor_opt: Adam,
    pub critic_opts: [Adam; 2],
    pub log_alpha: f32,
    pub alpha_opt: Adam,
    pub n_updates: u64,
    pub noise_rng: ChaCha8Rng,
}

impl AgentState {
    /// The networks in checkpoint order: actor, critics, then targets.
    pub fn networks_mut(&mut self) -> Vec<(String, &mut Mlp)> {
        let mut all: Vec<(String, &mut Mlp)> = vec![("actor".into(), &mut self.actor)];
        for (k, c) in self.critics.iter_mut().enumerate() {
            all.push((format!("critic{k}"), c));
        }
        if let Some(t) = self.targets.networks_mut() {
            for (k, c) in t.iter_mut().enumerate() {
                all.push((format!("target{k}"), c));
            }
        }
        all
    }
}
