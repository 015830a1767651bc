//! Starting the PPO actor from a SAC/CrossQ actor checkpoint.
//!
//! Both actors output `μ` and `log σ` per action component, so the weights
//! carry over. A CrossQ actor's batch renormalisation layers are, at
//! inference, per-feature affine maps `y = a ⊙ x + c`
//! ([`crate::nn::brn::inference_affine`]), folded here into the linear
//! layer after each: `(a ⊙ h + c)·W + b = h·(diag(a) W) + (c·W + b)`. The
//! input layer's running mean and variance become the observation
//! normaliser's statistics (its scale and shift fold into the first
//! layer); a SAC actor, which sees raw observations, gets a normaliser
//! that divides by 100 (its first layer multiplied by 100), so that the
//! ±`clip_obs` clip bites only beyond ±100·`clip_obs`. Either way the
//! normaliser then stays fixed, and the PPO actor acts as the checkpoint's
//! did (up to that clip and f32 rounding).

use std::path::Path;

use crate::algorithm::agent::Agent;
use crate::algorithm::ppo::agent::PpoAgent;
use crate::algorithm::ppo::config::Activation;
use crate::algorithm::ppo::normalize::RunningMeanStd;
use crate::error::{AgentError, Result};
use crate::nn::brn::inference_affine;

/// The scale of the normaliser put in front of a SAC actor.
const RAW_SCALE: f64 = 100.0;

/// A linear layer's weights `[in, out]` and biases, or an affine map's `(a, c)`.
type Pair = (Vec<f32>, Vec<f32>);

/// Linear layers `(W [in, out], b)` of `agent`'s actor with its batch
/// renormalisation folded in, and the input affine map `(a, c)` it starts with.
fn folded_layers(agent: &Agent) -> Result<(Vec<Pair>, Option<Pair>)> {
    let actor = agent.actor();
    let spec = actor.spec();
    let eps = actor.brn_config().epsilon;
    let missing = |n: &str| AgentError::Other(format!("the checkpoint's actor has no tensor {n}"));
    let param = |n: &str| {
        actor
            .param(n)
            .map(<[f32]>::to_vec)
            .ok_or_else(|| missing(n))
    };
    let stat = |n: &str| actor.stat(n).map(<[f32]>::to_vec).ok_or_else(|| missing(n));
    let affine = |n: &str| -> Result<Pair> {
        Ok(inference_affine(
            &param(&format!("{n}.scale"))?,
            &param(&format!("{n}.bias"))?,
            &stat(&format!("{n}.mean"))?,
            &stat(&format!("{n}.var"))?,
            eps,
        ))
    };
    let mut layers = Vec::new();
    let mut pending: Option<Pair> = None;
    let names: Vec<String> = (0..spec.hidden.len())
        .map(|l| format!("fc{l}"))
        .chain(std::iter::once("head".to_string()))
        .collect();
    for (l, name) in names.iter().enumerate() {
        let mut w = param(&format!("{name}.weight"))?;
        let mut b = param(&format!("{name}.bias"))?;
        let out = b.len();
        // Fold the affine map of the hidden layer before this one (not the input's).
        if l > 0
            && let Some((a, c)) = pending.take()
        {
            for (i, (ai, ci)) in a.iter().zip(&c).enumerate() {
                for j in 0..out {
                    b[j] += ci * w[i * out + j];
                    w[i * out + j] *= ai;
                }
            }
        }
        layers.push((w, b));
        if spec.batch_norm && l < spec.hidden.len() {
            pending = Some(affine(&format!("bn{l}"))?);
        }
    }
    let input = if spec.batch_norm {
        Some(affine("bn_in")?)
    } else {
        None
    };
    Ok((layers, input))
}

impl PpoAgent {
    /// Replaces the actor by the one of the SAC/CrossQ checkpoint in `dir`
    /// and fixes the observation normaliser (see the module docs). The
    /// actor must have the checkpoint's hidden widths and ReLU activations.
    pub fn init_actor_from(&mut self, dir: &Path) -> Result<()> {
        let agent = crate::run::load_agent_weights(dir)?;
        let json = dir.join("agent.json");
        let spec = agent.actor().spec().clone();
        if spec.hidden != self.config.actor_hidden {
            return Err(AgentError::setting(
                "ppo.actor_hidden",
                format!("{:?}", self.config.actor_hidden),
                format!(
                    "must be the init_from actor's widths, {:?} ({})",
                    spec.hidden,
                    json.display()
                ),
            ));
        }
        if self.config.activation != Activation::Relu {
            return Err(AgentError::setting(
                "ppo.activation",
                "tanh",
                "must be \"relu\" to start from a SAC/CrossQ actor (init_from), whose layers are ReLU",
            ));
        }
        if agent.obs_dim() != self.obs_dim() || agent.act_dim() != self.act_dim() {
            return Err(AgentError::checkpoint(
                &json,
                format!(
                    "its actor maps {} observations to {} actions; this task has {} and {}",
                    agent.obs_dim(),
                    agent.act_dim(),
                    self.obs_dim(),
                    self.act_dim()
                ),
            ));
        }
        let (mut layers, input) = folded_layers(&agent)?;
        let dim = self.obs_dim();
        let mut stats = RunningMeanStd::new(dim);
        stats.count = 1.0;
        // z = (x − m) / s; the first layer sees a ⊙ x + c = (a s) ⊙ z + (a m + c).
        let (scale, shift): (Vec<f64>, Vec<f64>) = match &input {
            Some((a, c)) => {
                let mut sc = Vec::with_capacity(dim);
                let mut sh = Vec::with_capacity(dim);
                for j in 0..dim {
                    let (aj, cj) = (a[j] as f64, c[j] as f64);
                    // Pick m, s with a s = ±1 where possible: z = ±(a x + c).
                    let s = 1.0 / aj.abs().max(1e-12);
                    let m = -cj / if aj == 0.0 { 1.0 } else { aj };
                    stats.mean[j] = m;
                    stats.var[j] = s * s - 1e-8;
                    sc.push(aj * s);
                    sh.push(aj * m + cj);
                }
                (sc, sh)
            }
            None => {
                stats
                    .var
                    .iter_mut()
                    .for_each(|v| *v = RAW_SCALE * RAW_SCALE - 1e-8);
                (vec![RAW_SCALE; dim], vec![0.0; dim])
            }
        };
        let (w0, b0) = &mut layers[0];
        let out = b0.len();
        for j in 0..dim {
            for k in 0..out {
                b0[k] += (shift[j] * w0[j * out + k] as f64) as f32;
                w0[j * out + k] = (w0[j * out + k] as f64 * scale[j]) as f32;
            }
        }
        for (l, (w, b)) in layers.into_iter().enumerate() {
            self.actor.params[2 * l].set_values(w)?;
            self.actor.params[2 * l + 1].set_values(b)?;
        }
        self.obs_norm.stats = stats;
        self.obs_norm.enabled = true;
        self.obs_norm.learning = false;
        if self.task.is_none() {
            self.task = agent.task().cloned();
        }
        Ok(())
    }
}
