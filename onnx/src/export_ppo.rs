//! A PPO actor as ONNX (opset 17), in the same convention as
//! `export.rs`: `observations` (N × obs_dim) in, `actions` (N × act_dim,
//! the deterministic `tanh(μ)` in [−1, 1]) out. In front of the layers sits
//! the actor's observation normaliser, `Clip((x − mean) · 1/std, ±clip_obs)`
//! (only the clip when normalisation is off); each hidden layer is `Gemm`
//! then `Tanh` or `Relu`, as the actor's activation.

use crate::Result;
use crate::export::{actor_model, node, tensor};
use robocraft_agents::algorithm::ppo::{Activation, PpoAgent};

/// The ONNX model of `agent`'s actor (see the module docs).
pub fn export_ppo_actor(agent: &PpoAgent) -> Result<Vec<u8>> {
    let cfg = agent.config();
    let (obs_dim, act) = (agent.obs_dim(), agent.act_dim());
    let mut nodes = Vec::new();
    let mut inits = Vec::new();
    let mut current = "observations".to_string();
    let norm = &agent.obs_norm;
    if norm.enabled {
        let mean: Vec<f32> = norm.stats.mean.iter().map(|&m| m as f32).collect();
        let inv: Vec<f32> = norm
            .stats
            .var
            .iter()
            .map(|&v| (1.0 / (v + 1e-8).sqrt()) as f32)
            .collect();
        inits.push(tensor("obs_norm.mean", &[1, obs_dim], &mean));
        inits.push(tensor("obs_norm.inv_std", &[1, obs_dim], &inv));
        nodes.push(node(
            "Sub",
            "obs_norm/sub",
            &[&current, "obs_norm.mean"],
            "obs_norm/centred",
        ));
        nodes.push(node(
            "Mul",
            "obs_norm/mul",
            &["obs_norm/centred", "obs_norm.inv_std"],
            "obs_norm/scaled",
        ));
        current = "obs_norm/scaled".into();
    }
    inits.push(tensor("obs_norm.min", &[], &[-cfg.clip_obs]));
    inits.push(tensor("obs_norm.max", &[], &[cfg.clip_obs]));
    nodes.push(node(
        "Clip",
        "obs_norm/clip",
        &[&current, "obs_norm.min", "obs_norm.max"],
        "obs_norm/out",
    ));
    current = "obs_norm/out".into();
    let layers = agent.actor().params.len() / 2;
    let act_op = match cfg.activation {
        Activation::Tanh => "Tanh",
        Activation::Relu => "Relu",
    };
    for l in 0..layers {
        let (w, b) = (
            &agent.actor().params[2 * l],
            &agent.actor().params[2 * l + 1],
        );
        let (mut wv, mut bv) = (w.values()?, b.values()?);
        let (input, mut out) = (w.shape[0], w.shape[1]);
        let name = if l + 1 == layers {
            "mean".to_string()
        } else {
            format!("fc{l}")
        };
        if l + 1 == layers {
            // The head's mean half: columns 0..act of [input, 2·act].
            wv = (0..input)
                .flat_map(|i| wv[i * out..i * out + act].to_vec())
                .collect();
            bv.truncate(act);
            out = act;
        }
        inits.push(tensor(&format!("{name}.weight"), &[input, out], &wv));
        inits.push(tensor(&format!("{name}.bias"), &[out], &bv));
        let w_name = format!("{name}.weight");
        let b_name = format!("{name}.bias");
        nodes.push(node(
            "Gemm",
            &name,
            &[&current, &w_name, &b_name],
            &format!("{name}/out"),
        ));
        let (op, next) = if l + 1 == layers {
            ("Tanh", "actions".to_string())
        } else {
            (act_op, format!("act{l}/out"))
        };
        nodes.push(node(
            op,
            &format!("{name}/act"),
            &[&format!("{name}/out")],
            &next,
        ));
        current = next;
    }
    Ok(actor_model(
        "ppo_actor",
        "RoboCraft PPO actor: deterministic action tanh(mu) in [-1, 1] of clipped normalised observations; env action = low + (a + 1)(high - low)/2",
        nodes,
        inits,
        (obs_dim, act),
    ))
}
