//! Our actor as ONNX (opset 17).
//!
//! The graph computes the deterministic action the way
//! `Agent::act_normalized(.., deterministic = true)` does: each batch
//! renormalisation layer at inference as `Mul` and `Add` by per-feature
//! constants (`a = γ / sqrt(σ² + ε)`, `c = β − μ a`), each linear layer as
//! `Gemm`, `Relu` after the hidden ones, and `Tanh` of the output layer's
//! mean half. Input `observations` is N × obs_dim (N free), output
//! `actions` is N × act_dim in [−1, 1]; the env's action is
//! `low + (a + 1)(high − low)/2` (±2π times it for the fall-recovery task),
//! which is what `import-policy --action-scale` undoes.

use prost::Message;
use tract_onnx::pb;

use crate::{OnnxError, Result};
use robocraft_agents::Agent;

pub(crate) const FLOAT: i32 = pb::tensor_proto::DataType::Float as i32;

pub(crate) fn tensor(name: &str, dims: &[usize], values: &[f32]) -> pb::TensorProto {
    pb::TensorProto {
        name: name.into(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: FLOAT,
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

pub(crate) fn value_info(name: &str, width: usize) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{Dimension, dimension::Value};
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: FLOAT,
                shape: Some(pb::TensorShapeProto {
                    dim: vec![
                        Dimension {
                            value: Some(Value::DimParam("batch".into())),
                            ..Default::default()
                        },
                        Dimension {
                            value: Some(Value::DimValue(width as i64)),
                            ..Default::default()
                        },
                    ],
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

pub(crate) fn node(op: &str, name: &str, inputs: &[&str], output: &str) -> pb::NodeProto {
    pb::NodeProto {
        op_type: op.into(),
        name: name.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        ..Default::default()
    }
}

/// The ONNX model of `agent`'s actor (see the module docs).
pub fn export_actor(agent: &Agent) -> Result<Vec<u8>> {
    let actor = agent.actor();
    let spec = actor.spec();
    let act = agent.act_dim();
    let eps = actor.brn_config().epsilon;
    let missing =
        |what: &str, name: &str| OnnxError::Graph(format!("the actor has no {what} {name}"));
    let slot = |name: &str| actor.param(name).ok_or_else(|| missing("tensor", name));
    let stat = |name: &str| actor.stat(name).ok_or_else(|| missing("statistic", name));
    let mut nodes = Vec::new();
    let mut inits = Vec::new();
    let mut current = "observations".to_string();
    let brn = |name: &str,
               current: &mut String,
               nodes: &mut Vec<pb::NodeProto>,
               inits: &mut Vec<pb::TensorProto>|
     -> Result<()> {
        let (scale, bias) = (
            slot(&format!("{name}.scale"))?,
            slot(&format!("{name}.bias"))?,
        );
        let (mean, var) = (
            stat(&format!("{name}.mean"))?,
            stat(&format!("{name}.var"))?,
        );
        let (a, c) = robocraft_agents::nn::brn::inference_affine(scale, bias, mean, var, eps);
        let n = a.len();
        inits.push(tensor(&format!("{name}.a"), &[1, n], &a));
        inits.push(tensor(&format!("{name}.c"), &[1, n], &c));
        nodes.push(node(
            "Mul",
            &format!("{name}/mul"),
            &[current, &format!("{name}.a")],
            &format!("{name}/scaled"),
        ));
        nodes.push(node(
            "Add",
            &format!("{name}/add"),
            &[&format!("{name}/scaled"), &format!("{name}.c")],
            &format!("{name}/out"),
        ));
        *current = format!("{name}/out");
        Ok(())
    };
    if spec.batch_norm {
        brn("bn_in", &mut current, &mut nodes, &mut inits)?;
    }
    let mut width = spec.input;
    for (l, &h) in spec.hidden.iter().enumerate() {
        inits.push(tensor(
            &format!("fc{l}.weight"),
            &[width, h],
            slot(&format!("fc{l}.weight"))?,
        ));
        inits.push(tensor(
            &format!("fc{l}.bias"),
            &[h],
            slot(&format!("fc{l}.bias"))?,
        ));
        nodes.push(node(
            "Gemm",
            &format!("fc{l}"),
            &[&current, &format!("fc{l}.weight"), &format!("fc{l}.bias")],
            &format!("fc{l}/out"),
        ));
        nodes.push(node(
            "Relu",
            &format!("relu{l}"),
            &[&format!("fc{l}/out")],
            &format!("relu{l}/out"),
        ));
        current = format!("relu{l}/out");
        if spec.batch_norm {
            brn(&format!("bn{l}"), &mut current, &mut nodes, &mut inits)?;
        }
        width = h;
    }
    // The output layer's mean half: columns 0..act of [width, 2·act].
    let (w, b) = (slot("head.weight")?, slot("head.bias")?);
    let mean_w: Vec<f32> = (0..width)
        .flat_map(|i| w[i * 2 * act..i * 2 * act + act].to_vec())
        .collect();
    inits.push(tensor("mean.weight", &[width, act], &mean_w));
    inits.push(tensor("mean.bias", &[act], &b[..act]));
    nodes.push(node(
        "Gemm",
        "mean",
        &[&current, "mean.weight", "mean.bias"],
        "mean/out",
    ));
    nodes.push(node("Tanh", "tanh", &["mean/out"], "actions"));

    Ok(actor_model(
        "actor",
        "RoboCraft actor: deterministic action tanh(mu) in [-1, 1]; env action = low + (a + 1)(high - low)/2",
        nodes,
        inits,
        (spec.input, act),
    ))
}

/// The encoded opset-17 model of an actor graph from `observations`
/// (N × dims.0) to `actions` (N × dims.1).
pub(crate) fn actor_model(
    name: &str,
    doc: &str,
    nodes: Vec<pb::NodeProto>,
    inits: Vec<pb::TensorProto>,
    dims: (usize, usize),
) -> Vec<u8> {
    let model = pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 17,
        }],
        producer_name: "robocraft".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: doc.into(),
        graph: Some(pb::GraphProto {
            name: name.into(),
            node: nodes,
            initializer: inits,
            input: vec![value_info("observations", dims.0)],
            output: vec![value_info("actions", dims.1)],
            ..Default::default()
        }),
        ..Default::default()
    };
    model.encode_to_vec()
}
