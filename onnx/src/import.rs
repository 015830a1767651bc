//! An MLP actor from ONNX into our agent's architecture.
//!
//! The graph is read as a chain from its one input to its one output. Each
//! node is folded into one of four stages:
//! - an *affine* map per feature, `y = a ⊙ x + c`: `Sub`, `Mul`, `Add`,
//!   `Div` with a constant, and `BatchNormalization` (inference form), which
//!   is how batch normalisation and renormalisation appear at inference;
//! - a *linear* layer, `y = x W + b`: `Gemm` (any `transB`, `alpha`,
//!   `beta`), or `MatMul` followed by `Add` of a constant;
//! - `Relu`, or `Max` with a constant 0;
//! - `Tanh`, which must end the chain (the deterministic action, in [−1, 1]).
//!
//! `Identity` is skipped, and constants come from initializers or
//! `Constant` nodes. The stages must read `[affine] (linear relu
//! [affine])* linear tanh`: our layout, `input → [BRN] → (Linear → ReLU →
//! [BRN]) × hidden → Linear`, with each affine written as a BRN layer at
//! inference (running mean 0, variance `1 − ε`, scale `a`, shift `c`; see
//! [`ImportedActor::to_agent`]). Anything else is an error naming the
//! node and what is supported.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use prost::Message;
use tract_onnx::pb;

use crate::{OnnxError, Result};
use robocraft_agents::TaskRecord;
use robocraft_agents::run::save_agent_weights;
use robocraft_agents::{Agent, AgentConfig, Algorithm};
use robocraft_env::fall_recovery::ObservationConvention;

/// One stage of the chain.
#[derive(Clone, Debug, PartialEq)]
enum Stage {
    Affine {
        a: Vec<f32>,
        c: Vec<f32>,
    },
    Linear {
        w: Vec<f32>,
        b: Vec<f32>,
        output: usize,
    },
    Relu,
    Tanh,
}

/// An actor read from ONNX: per layer, the optional affine map in front of
/// it and its weights.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportedActor {
    /// Observation width.
    pub input: usize,
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Action width.
    pub output: usize,
    /// Affine maps `(a, c)` before layer 0 (on the input) and after each
    /// hidden ReLU; `None` where the graph has none.
    pub affines: Vec<Option<(Vec<f32>, Vec<f32>)>>,
    /// Linear layers `(W [in, out] row-major, b)`, hidden ones then the output.
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
}

/// Settings of [`import_policy`].
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// The env's action is this times the model's output (2π for the
    /// fall-recovery task's ±2π rad/s).
    pub action_scale: f32,
    /// The observation convention the policy was trained with.
    pub observation: ObservationConvention,
    /// Episode length it was trained with (s), for the checkpoint's record.
    pub episode_seconds: f64,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            action_scale: 2.0 * std::f32::consts::PI,
            observation: ObservationConvention::Reference,
            episode_seconds: 5.0,
        }
    }
}

fn node_name(n: &pb::NodeProto) -> String {
    if !n.name.is_empty() {
        n.name.clone()
    } else {
        n.output.first().cloned().unwrap_or_default()
    }
}

fn node_err(n: &pb::NodeProto, message: impl Into<String>) -> OnnxError {
    OnnxError::Node {
        node: node_name(n),
        op: n.op_type.clone(),
        message: message.into(),
    }
}

/// A constant tensor's values (f32, f64 or integer types) and shape.
fn tensor_values(t: &pb::TensorProto) -> std::result::Result<(Vec<f32>, Vec<usize>), String> {
    use pb::tensor_proto::DataType;
    let shape: Vec<usize> = t.dims.iter().map(|&d| d.max(0) as usize).collect();
    let n: usize = shape.iter().product();
    let values: Vec<f32> = match DataType::try_from(t.data_type) {
        Ok(DataType::Float) if !t.raw_data.is_empty() => t
            .raw_data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        Ok(DataType::Float) => t.float_data.clone(),
        Ok(DataType::Double) if !t.raw_data.is_empty() => t
            .raw_data
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f32)
            .collect(),
        Ok(DataType::Double) => t.double_data.iter().map(|&v| v as f32).collect(),
        Ok(DataType::Int64) if !t.raw_data.is_empty() => t
            .raw_data
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f32)
            .collect(),
        Ok(DataType::Int64) => t.int64_data.iter().map(|&v| v as f32).collect(),
        Ok(DataType::Int32) => t.int32_data.iter().map(|&v| v as f32).collect(),
        other => {
            return Err(format!(
                "constant '{}' has an unsupported type ({other:?})",
                t.name
            ));
        }
    };
    if values.len() != n {
        return Err(format!(
            "constant '{}' holds {} values for shape {shape:?}",
            t.name,
            values.len()
        ));
    }
    Ok((values, shape))
}

fn attr<'a>(n: &'a pb::NodeProto, name: &str) -> Option<&'a pb::AttributeProto> {
    n.attribute.iter().find(|a| a.name == name)
}

/// A per-feature vector of width `width` from a constant broadcast over
/// rows (shape `[]`, `[1]`, `[width]`, `[1, width]`).
fn per_feature(
    n: &pb::NodeProto,
    values: &[f32],
    shape: &[usize],
    width: usize,
) -> Result<Vec<f32>> {
    let rows_ok = shape.len() <= 1 || shape[..shape.len() - 1].iter().all(|&d| d == 1);
    match values.len() {
        1 => Ok(vec![values[0]; width]),
        k if k == width && rows_ok => Ok(values.to_vec()),
        _ => Err(node_err(
            n,
            format!("a constant of shape {shape:?} does not broadcast over {width} features"),
        )),
    }
}

/// Reads the actor in `bytes` (an ONNX `ModelProto`).
pub fn read_actor(bytes: &[u8], path: &Path) -> Result<ImportedActor> {
    let model = pb::ModelProto::decode(bytes).map_err(|e| OnnxError::Decode {
        path: path.into(),
        message: e.to_string(),
    })?;
    let graph = model
        .graph
        .ok_or_else(|| OnnxError::Graph("the model has no graph".into()))?;
    let mut constants: HashMap<String, (Vec<f32>, Vec<usize>)> = HashMap::new();
    for t in &graph.initializer {
        let v = tensor_values(t).map_err(OnnxError::Graph)?;
        constants.insert(t.name.clone(), v);
    }
    for n in graph.node.iter().filter(|n| n.op_type == "Constant") {
        let t = attr(n, "value")
            .and_then(|a| a.t.as_ref())
            .ok_or_else(|| node_err(n, "a Constant without a tensor 'value'"))?;
        let v = tensor_values(t).map_err(|m| node_err(n, m))?;
        for o in &n.output {
            constants.insert(o.clone(), v.clone());
        }
    }
    let inputs: Vec<&pb::ValueInfoProto> = graph
        .input
        .iter()
        .filter(|i| !constants.contains_key(&i.name))
        .collect();
    let [input] = inputs[..] else {
        return Err(OnnxError::Graph(format!(
            "expected one input (the observations), found {}",
            inputs.len()
        )));
    };
    let width = input
        .r#type
        .as_ref()
        .and_then(|t| match &t.value {
            Some(pb::type_proto::Value::TensorType(tt)) => tt.shape.as_ref(),
            None => None,
        })
        .and_then(|s| s.dim.last())
        .and_then(|d| match d.value {
            Some(pb::tensor_shape_proto::dimension::Value::DimValue(v)) if v > 0 => {
                Some(v as usize)
            }
            _ => None,
        })
        .ok_or_else(|| {
            OnnxError::Graph(format!(
                "input '{}' has no fixed width (its last dimension)",
                input.name
            ))
        })?;
    let [output] = &graph.output[..] else {
        return Err(OnnxError::Graph(format!(
            "expected one output (the actions), found {}",
            graph.output.len()
        )));
    };

    // Follow the chain from the input.
    let mut current = input.name.clone();
    let mut cur_width = width;
    let mut stages: Vec<Stage> = Vec::new();
    let compute: Vec<&pb::NodeProto> = graph
        .node
        .iter()
        .filter(|n| n.op_type != "Constant")
        .collect();
    let mut used = 0;
    while current != output.name {
        let consumers: Vec<&&pb::NodeProto> = compute
            .iter()
            .filter(|n| n.input.contains(&current))
            .collect();
        let [n] = consumers[..] else {
            return Err(OnnxError::Graph(format!(
                "value '{current}' feeds {} nodes; an MLP actor is a chain (one consumer each)",
                consumers.len()
            )));
        };
        used += 1;
        // The operand that is not the running value.
        let other = |k: usize| -> Result<(Vec<f32>, Vec<usize>)> {
            let name = n
                .input
                .get(k)
                .ok_or_else(|| node_err(n, format!("input {k} is missing")))?;
            constants.get(name).cloned().ok_or_else(|| {
                node_err(
                    n,
                    format!(
                        "input '{name}' is neither the running value nor an initializer or Constant"
                    ),
                )
            })
        };
        let operand = || -> Result<(Vec<f32>, Vec<usize>, bool)> {
            // (constant, its shape, whether the running value is the first input)
            if n.input.len() != 2 {
                return Err(node_err(
                    n,
                    format!("expected 2 inputs, found {}", n.input.len()),
                ));
            }
            if n.input[0] == current {
                let (v, s) = other(1)?;
                Ok((v, s, true))
            } else {
                let (v, s) = other(0)?;
                Ok((v, s, false))
            }
        };
        let push_affine = |stages: &mut Vec<Stage>, a: Vec<f32>, c: Vec<f32>| {
            // Compose with an affine just before it: a2 (a1 x + c1) + c2.
            if let Some(Stage::Affine { a: a1, c: c1 }) = stages.last_mut() {
                for j in 0..a.len() {
                    a1[j] *= a[j];
                    c1[j] = c1[j] * a[j] + c[j];
                }
            } else {
                stages.push(Stage::Affine { a, c });
            }
        };
        match n.op_type.as_str() {
            "Identity" => {}
            "Sub" | "Add" | "Mul" | "Div" => {
                let (v, shape, first) = operand()?;
                // Add of a constant right after a MatMul/Gemm is its bias.
                if n.op_type == "Add"
                    && let Some(Stage::Linear { b, output, .. }) = stages.last_mut()
                {
                    let add = per_feature(n, &v, &shape, *output)?;
                    for (bj, aj) in b.iter_mut().zip(add) {
                        *bj += aj;
                    }
                } else {
                    let k = per_feature(n, &v, &shape, cur_width)?;
                    let (a, c) = match (n.op_type.as_str(), first) {
                        ("Sub", true) => (vec![1.0; cur_width], k.iter().map(|x| -x).collect()),
                        ("Sub", false) => (vec![-1.0; cur_width], k),
                        ("Add", _) => (vec![1.0; cur_width], k),
                        ("Mul", _) => (k, vec![0.0; cur_width]),
                        ("Div", true) => {
                            (k.iter().map(|x| 1.0 / x).collect(), vec![0.0; cur_width])
                        }
                        _ => {
                            return Err(node_err(
                                n,
                                "a constant divided by the running value is not affine",
                            ));
                        }
                    };
                    push_affine(&mut stages, a, c);
                }
            }
            "BatchNormalization" => {
                if n.input.first() != Some(&current) || n.input.len() < 5 {
                    return Err(node_err(n, "expected inputs (X, scale, B, mean, var)"));
                }
                let eps = attr(n, "epsilon").map_or(1e-5, |a| a.f);
                let [scale, bias, mean, var] = [1, 2, 3, 4]
                    .map(|k| other(k).and_then(|(v, s)| per_feature(n, &v, &s, cur_width)));
                let (scale, bias, mean, var) = (scale?, bias?, mean?, var?);
                let (a, c) =
                    robocraft_agents::nn::brn::inference_affine(&scale, &bias, &mean, &var, eps);
                push_affine(&mut stages, a, c);
            }
            "Gemm" | "MatMul" => {
                if n.input.first() != Some(&current) {
                    return Err(node_err(
                        n,
                        "the running value must be the first input (x · W)",
                    ));
                }
                let gemm = n.op_type == "Gemm";
                if gemm && attr(n, "transA").is_some_and(|a| a.i != 0) {
                    return Err(node_err(n, "transA = 1 is not supported"));
                }
                let trans_b = gemm && attr(n, "transB").is_some_and(|a| a.i != 0);
                let alpha = if gemm {
                    attr(n, "alpha").map_or(1.0, |a| a.f)
                } else {
                    1.0
                };
                let beta = if gemm {
                    attr(n, "beta").map_or(1.0, |a| a.f)
                } else {
                    1.0
                };
                let (wv, ws) = other(1)?;
                if ws.len() != 2 {
                    return Err(node_err(
                        n,
                        format!("the weight must be a matrix, it has shape {ws:?}"),
                    ));
                }
                let (rows, cols) = if trans_b {
                    (ws[1], ws[0])
                } else {
                    (ws[0], ws[1])
                };
                if rows != cur_width {
                    return Err(node_err(
                        n,
                        format!(
                            "its weight takes {rows} features, the value before it has {cur_width}"
                        ),
                    ));
                }
                let mut w = vec![0f32; rows * cols];
                for i in 0..rows {
                    for j in 0..cols {
                        let v = if trans_b {
                            wv[j * rows + i]
                        } else {
                            wv[i * cols + j]
                        };
                        w[i * cols + j] = alpha * v;
                    }
                }
                let b = if gemm && n.input.len() > 2 && !n.input[2].is_empty() {
                    let (bv, bs) = other(2)?;
                    per_feature(n, &bv, &bs, cols)?
                        .into_iter()
                        .map(|x| beta * x)
                        .collect()
                } else {
                    vec![0.0; cols]
                };
                stages.push(Stage::Linear { w, b, output: cols });
                cur_width = cols;
            }
            "Relu" => stages.push(Stage::Relu),
            "Max" => {
                let (v, _, _) = operand()?;
                if v.iter().any(|&x| x != 0.0) {
                    return Err(node_err(
                        n,
                        "Max is supported with a constant 0 only (a ReLU)",
                    ));
                }
                stages.push(Stage::Relu);
            }
            "Tanh" => stages.push(Stage::Tanh),
            other => {
                return Err(node_err(
                    n,
                    format!(
                        "operator {other} is not supported; an MLP actor may use MatMul, Gemm, Add, Sub, Mul, Div, \
                         BatchNormalization, Relu, Max(x, 0), Tanh, Identity and Constant"
                    ),
                ));
            }
        }
        current = n
            .output
            .first()
            .cloned()
            .ok_or_else(|| node_err(n, "the node has no output"))?;
        if used > compute.len() {
            return Err(OnnxError::Graph("the graph has a cycle".into()));
        }
    }
    actor_from_stages(width, stages)
}

fn actor_from_stages(input: usize, stages: Vec<Stage>) -> Result<ImportedActor> {
    let order = || {
        stages
            .iter()
            .map(|s| match s {
                Stage::Affine { .. } => "affine",
                Stage::Linear { .. } => "linear",
                Stage::Relu => "relu",
                Stage::Tanh => "tanh",
            })
            .collect::<Vec<_>>()
            .join(" → ")
    };
    let bad = || {
        OnnxError::Graph(format!(
            "the layers read {}; an MLP actor reads [affine] (linear relu [affine])* linear tanh",
            order()
        ))
    };
    let mut it = stages.iter().peekable();
    let mut affines = Vec::new();
    let mut layers = Vec::new();
    let mut hidden = Vec::new();
    let take_affine = |it: &mut std::iter::Peekable<std::slice::Iter<'_, Stage>>| match it.peek() {
        Some(Stage::Affine { a, c }) => {
            let v = Some((a.clone(), c.clone()));
            it.next();
            v
        }
        _ => None,
    };
    // A NaN or an infinity in a weight makes every action NaN: refused
    // here, naming where, rather than when the checkpoint is loaded.
    for (k, stage) in stages.iter().enumerate() {
        let arrays: Vec<(&str, &[f32])> = match stage {
            Stage::Affine { a, c } => vec![("scale", a), ("shift", c)],
            Stage::Linear { w, b, .. } => vec![("weight", w), ("bias", b)],
            Stage::Relu | Stage::Tanh => Vec::new(),
        };
        for (what, values) in arrays {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(OnnxError::Graph(format!(
                    "layer {k} ({}): its {what} holds {} at index {i}; a policy's weights must be \
                     finite numbers",
                    order().split(" → ").nth(k).unwrap_or("?"),
                    values[i]
                )));
            }
        }
    }
    affines.push(take_affine(&mut it));
    loop {
        let Some(Stage::Linear { w, b, output, .. }) = it.next() else {
            return Err(bad());
        };
        layers.push((w.clone(), b.clone()));
        match it.next() {
            Some(Stage::Relu) => {
                hidden.push(*output);
                affines.push(take_affine(&mut it));
            }
            Some(Stage::Tanh) if it.peek().is_none() => {
                return Ok(ImportedActor {
                    input,
                    hidden,
                    output: *output,
                    affines,
                    layers,
                });
            }
            _ => return Err(bad()),
        }
    }
}

impl ImportedActor {
    /// Our agent with this actor: CrossQ (batch renormalisation layers
    /// holding the affine maps, identity where the graph had none) when the
    /// graph has any affine map, SAC otherwise; critics of the actor's
    /// widths, fresh. Actions are bounded by ±`action_scale`. The log σ
    /// half of the output layer keeps a fresh initialisation (an ONNX actor
    /// carries its mean only).
    pub fn to_agent(&self, action_scale: f32) -> Result<Agent> {
        let algorithm = if self.affines.iter().any(Option::is_some) {
            Algorithm::CrossQ
        } else {
            Algorithm::Sac
        };
        let mut config = AgentConfig::for_algorithm(algorithm);
        config.actor_hidden = self.hidden.clone();
        config.critic_hidden = self.hidden.clone();
        config.threads = 1;
        let scale = action_scale.abs();
        if !(scale.is_finite() && scale > 0.0) {
            return Err(OnnxError::Graph(format!(
                "the action scale must be a positive number, got {action_scale}"
            )));
        }
        let mut agent = Agent::new(
            config.clone(),
            self.input,
            vec![-scale; self.output],
            vec![scale; self.output],
        )?;
        let eps = config.brn.epsilon;
        let actor = agent.actor_mut();
        let missing = |name: &str| OnnxError::Graph(format!("the actor has no tensor {name}"));
        let n_layers = self.layers.len();
        for (l, (w, b)) in self.layers.iter().enumerate() {
            // Our hidden layers are `fc<l>`, the output layer `head`.
            let name = if l + 1 < n_layers {
                format!("fc{l}")
            } else {
                "head".to_string()
            };
            let weight = format!("{name}.weight");
            let dst = actor.param_mut(&weight).ok_or_else(|| missing(&weight))?;
            if l + 1 < n_layers {
                dst.copy_from_slice(w);
            } else {
                // Our output layer is [μ | log σ]: the graph gives μ.
                for (row, mean) in dst.chunks_mut(2 * self.output).zip(w.chunks(self.output)) {
                    row[..self.output].copy_from_slice(mean);
                }
            }
            let bias = format!("{name}.bias");
            let dst = actor.param_mut(&bias).ok_or_else(|| missing(&bias))?;
            dst[..b.len()].copy_from_slice(b);
        }
        if algorithm == Algorithm::CrossQ {
            for (k, affine) in self.affines.iter().enumerate() {
                let name = if k == 0 {
                    "bn_in".to_string()
                } else {
                    format!("bn{}", k - 1)
                };
                let width = if k == 0 {
                    self.input
                } else {
                    self.hidden[k - 1]
                };
                let (a, c) = affine
                    .clone()
                    .unwrap_or_else(|| (vec![1.0; width], vec![0.0; width]));
                // y = γ (x − μ) / sqrt(σ² + ε) + β with σ² + ε = 1: γ = a, β = c, μ = 0.
                for (tensor, values) in [("scale", &a), ("bias", &c)] {
                    let t = format!("{name}.{tensor}");
                    actor
                        .param_mut(&t)
                        .ok_or_else(|| missing(&t))?
                        .copy_from_slice(values);
                }
                for (tensor, value) in [("mean", 0.0), ("var", 1.0 - eps)] {
                    let t = format!("{name}.{tensor}");
                    actor.stat_mut(&t).ok_or_else(|| missing(&t))?.fill(value);
                }
            }
            // Past plain batch normalisation's warm-up: the running
            // statistics are the model's.
            actor.set_bn_steps(config.brn.warmup_steps + config.brn.ramp_steps);
        }
        Ok(agent)
    }
}

/// Reads `onnx` and writes it as a weights-only checkpoint into `out`
/// (critics fresh), recording the convention it expects; returns the agent.
pub fn import_policy(onnx: &Path, out: &Path, options: &ImportOptions) -> Result<Agent> {
    let agent = load_onnx_agent(onnx, options)?;
    save_agent_weights(&agent, out)?;
    Ok(agent)
}

/// Reads `onnx` into an agent (critics fresh) that records the convention
/// it expects, without writing a checkpoint: a fall-recovery actor (27-d
/// observations, 5-d actions) or an error naming its widths.
pub fn load_onnx_agent(onnx: &Path, options: &ImportOptions) -> Result<Agent> {
    let bytes = robocraft_fsutil::read_limited(onnx, robocraft_fsutil::MAX_DATA_BYTES).map_err(
        |error| OnnxError::Io {
            path: PathBuf::from(onnx),
            error,
        },
    )?;
    // The graph's errors name what is wrong in it; the file is named here.
    let actor = read_actor(&bytes, onnx).map_err(|e| match e {
        OnnxError::Graph(m) => OnnxError::Graph(format!("{}: {m}", onnx.display())),
        e => e,
    })?;
    let (obs, act) = (robocraft_env::fall_recovery::observation::OBS_DIM, 5);
    if actor.input != obs || actor.output != act {
        return Err(OnnxError::Graph(format!(
            "{}: the model maps {}-d observations to {}-d actions; the fall-recovery task has {obs}-d \
             observations and {act}-d actions",
            onnx.display(),
            actor.input,
            actor.output
        )));
    }
    let mut agent = actor.to_agent(options.action_scale)?;
    agent.set_task(Some(TaskRecord {
        observation: options.observation,
        episode_seconds: options.episode_seconds,
        control_dt: 0.05,
    }));
    Ok(agent)
}
