//! A finetuning's settings as one value: [`FinetuneSettings`] says how an
//! agent learns during one finetuning (learning rates, the exploration it
//! starts from, frozen actor statistics, an anchor to its present policy,
//! a frozen actor for a critic warm-up), [`Agent::finetuning`] applies it
//! in one call, and the [`Finetuning`] it returns puts the agent's
//! training modes back as they were when it is dropped.
//!
//! Two kinds of setting, and why only one is put back: the learning
//! rates, log σ and α are where training starts from, and training then
//! changes the actor, the optimisers and α, so what the finetuned agent
//! holds is the result to keep (and save); the frozen actor, the frozen
//! statistics and the anchor are modes of the updates during the
//! finetuning only, and an agent used afterwards (evaluated, saved,
//! finetuned again) must not carry them.

use std::borrow::{Borrow, BorrowMut};
use std::ops::{Deref, DerefMut};

use super::{Agent, Anchor};

/// How an agent learns during one finetuning, applied by [`Agent::finetuning`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FinetuneSettings {
    /// Adam learning rate of the actor (see [`Agent::set_learning_rates`]).
    pub actor_lr: f32,
    /// Adam learning rate of the critics and of the entropy coefficient.
    pub critic_lr: f32,
    /// The actor's log σ made this constant for every observation, its
    /// means untouched ([`Agent::set_log_std`]); `None` keeps it.
    pub log_std: Option<f32>,
    /// The entropy coefficient α to start from ([`Agent::set_ent_coef`]); `None` keeps it.
    pub ent_coef: Option<f32>,
    /// Keep the actor's running statistics as they are
    /// ([`Agent::set_actor_stats_frozen`]).
    pub freeze_actor_stats: bool,
    /// Keep the critics' running statistics as they are
    /// ([`Agent::set_critic_stats_frozen`]).
    pub freeze_critic_stats: bool,
    /// Weight of the penalty that holds the actor near its means at the
    /// start ([`Agent::set_anchor`]); `None` or 0: none.
    pub anchor: Option<f32>,
    /// Start with the actor frozen, the critics learning alone (a critic
    /// warm-up): thaw it with [`Agent::set_actor_frozen`] when it ends.
    pub actor_frozen: bool,
}

/// The training modes a [`Finetuning`] puts back.
struct Modes {
    actor_frozen: bool,
    actor_stats_frozen: bool,
    critic_stats_frozen: bool,
    anchor: Option<Anchor>,
}

/// An agent lent to a finetuning ([`Agent::finetuning`]): it dereferences to
/// the agent and lends it to a [`Trainer`](crate::Trainer) (it is a
/// `BorrowMut<Agent>`); dropped, it puts back the frozen actor, frozen
/// statistics and anchor the agent had before.
pub struct Finetuning<'a> {
    agent: &'a mut Agent,
    before: Modes,
}

impl Agent {
    /// Applies `settings` in the order their effects need (the anchor is
    /// taken of the actor after its log σ is set) and returns the agent
    /// lent to the finetuning; see the module docs for what is put back
    /// when it is dropped.
    pub fn finetuning(&mut self, settings: &FinetuneSettings) -> Finetuning<'_> {
        let before = Modes {
            actor_frozen: self.actor_frozen,
            actor_stats_frozen: self.actor_stats_frozen,
            critic_stats_frozen: self.critic_stats_frozen,
            anchor: self.anchor.take(),
        };
        self.set_learning_rates(settings.actor_lr, settings.critic_lr);
        self.set_actor_stats_frozen(settings.freeze_actor_stats);
        self.set_critic_stats_frozen(settings.freeze_critic_stats);
        if let Some(log_std) = settings.log_std {
            self.set_log_std(log_std);
        }
        if let Some(alpha) = settings.ent_coef {
            self.set_ent_coef(alpha);
        }
        self.set_anchor(settings.anchor);
        self.set_actor_frozen(settings.actor_frozen);
        Finetuning {
            agent: self,
            before,
        }
    }
}

impl Drop for Finetuning<'_> {
    fn drop(&mut self) {
        self.agent.actor_frozen = self.before.actor_frozen;
        self.agent.actor_stats_frozen = self.before.actor_stats_frozen;
        self.agent.critic_stats_frozen = self.before.critic_stats_frozen;
        self.agent.anchor = self.before.anchor.take();
    }
}

impl Deref for Finetuning<'_> {
    type Target = Agent;
    fn deref(&self) -> &Agent {
        self.agent
    }
}

impl DerefMut for Finetuning<'_> {
    fn deref_mut(&mut self) -> &mut Agent {
        self.agent
    }
}

impl Borrow<Agent> for Finetuning<'_> {
    fn borrow(&self) -> &Agent {
        self.agent
    }
}

impl BorrowMut<Agent> for Finetuning<'_> {
    fn borrow_mut(&mut self) -> &mut Agent {
        self.agent
    }
}
