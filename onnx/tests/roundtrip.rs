//! ONNX in and out: our actor → ONNX → tract's inference and → our import
//! give our own actions to 1e-5; an sbx-style graph (batch renormalisation
//! folded into Sub/Mul/Add, Max as ReLU) imports to tract's actions; bad
//! graphs are errors naming the node.

use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robocraft_agents::{Agent, AgentConfig};
use robocraft_onnx::{ImportOptions, OnnxError, export_actor, import_policy, read_actor};
use tract_onnx::pb;
use tract_onnx::prelude::*;

const OBS: usize = 27;
const ACT: usize = 5;

/// A CrossQ agent whose actor has random weights and batch statistics.
fn random_agent(seed: u64, hidden: Vec<usize>) -> Agent {
    let mut c = AgentConfig::crossq();
    c.actor_hidden = hidden.clone();
    c.critic_hidden = hidden;
    c.threads = 1;
    c.seed = seed;
    let v = 2.0 * std::f32::consts::PI;
    let mut agent = Agent::new(c, OBS, vec![-v; ACT], vec![v; ACT]).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let actor = agent.actor_mut();
    for p in actor.params_mut() {
        *p += rng.random_range(-0.1..0.1);
    }
    let stats = actor.stat_slots().to_vec();
    for s in stats {
        let values = &mut actor.stats_mut()[s.range()];
        for x in values.iter_mut() {
            *x = if s.name.ends_with(".var") {
                rng.random_range(0.2..3.0)
            } else {
                rng.random_range(-1.0..1.0)
            };
        }
    }
    agent
}

fn random_obs(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * OBS).map(|_| rng.random_range(-3.0..3.0)).collect()
}

fn ours(agent: &Agent, obs: &[f32], n: usize) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    agent.act_normalized(obs, n, true, &mut rng).unwrap()
}

/// tract's inference of `bytes` on `n` rows (one at a time when the model
/// fixes its batch to 1).
fn tract(bytes: &[u8], obs: &[f32], n: usize, batch: usize) -> Vec<f32> {
    let model = tract_onnx::onnx()
        .model_for_read(&mut &bytes[..])
        .unwrap()
        .with_input_fact(0, f32::fact([batch, OBS]).into())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let mut out = Vec::new();
    for chunk in obs.chunks(batch * OBS) {
        let input: Tensor = tract_ndarray::Array2::from_shape_vec((batch, OBS), chunk.to_vec())
            .unwrap()
            .into();
        let result = model.run(tvec!(input.into())).unwrap();
        out.extend(
            result[0]
                .to_plain_array_view::<f32>()
                .unwrap()
                .iter()
                .copied(),
        );
    }
    assert_eq!(out.len(), n * ACT);
    out
}

fn assert_close(a: &[f32], b: &[f32], what: &str) {
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "{what}: largest difference {worst:.3e}");
}

#[test]
fn export_equals_our_actor_in_tract_and_imports_back() {
    let agent = random_agent(1, vec![64, 48]);
    let n = 64;
    let obs = random_obs(n, 2);
    let mine = ours(&agent, &obs, n);
    // The actions are not trivially saturated, so the test can fail.
    assert!(mine.iter().any(|a| a.abs() < 0.9));
    let bytes = export_actor(&agent).unwrap();
    assert_close(&tract(&bytes, &obs, n, n), &mine, "tract on the export");

    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("actor.onnx");
    std::fs::write(&file, &bytes).unwrap();
    let back = import_policy(&file, &tmp.path().join("ckpt"), &ImportOptions::default()).unwrap();
    assert_eq!(back.config().actor_hidden, vec![64, 48]);
    assert_close(&ours(&back, &obs, n), &mine, "import of the export");
    // The saved checkpoint loads and acts the same.
    let loaded = robocraft_agents::run::load_agent_weights(&tmp.path().join("ckpt")).unwrap();
    assert_close(&ours(&loaded, &obs, n), &mine, "the imported checkpoint");
}

/// An actor graph as sbx's CrossQ exports it through jax2tf and tf2onnx:
/// batch 1, each BRN as `(x − m) · s + b`, ReLU as `Max(x, 0)`, Gemm layers.
fn sbx_style(hidden: &[usize], seed: u64) -> pb::ModelProto {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut inits = Vec::new();
    let mut nodes = Vec::new();
    let mut t = |name: &str, dims: Vec<usize>, rng: &mut ChaCha8Rng, lo: f32, hi: f32| {
        let n: usize = dims.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(lo..hi)).collect();
        inits.push(pb::TensorProto {
            name: name.into(),
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type: 1,
            float_data: v,
            ..Default::default()
        });
        name.to_string()
    };
    let node = |op: &str, inputs: Vec<String>, out: &str| pb::NodeProto {
        op_type: op.into(),
        input: inputs,
        output: vec![out.into()],
        ..Default::default()
    };
    let zero = t("zero", vec![], &mut rng, 0.0, 1e-30);
    let mut cur = "observations".to_string();
    let mut width = OBS;
    let widths: Vec<usize> = hidden.iter().copied().chain([ACT]).collect();
    for (l, &w) in widths.iter().enumerate() {
        let m = t(&format!("m{l}"), vec![1, width], &mut rng, -1.0, 1.0);
        let s = t(&format!("s{l}"), vec![1, width], &mut rng, 0.5, 2.0);
        let b = t(&format!("b{l}"), vec![1, width], &mut rng, -0.5, 0.5);
        nodes.push(node("Sub", vec![cur.clone(), m], &format!("sub{l}")));
        nodes.push(node("Mul", vec![format!("sub{l}"), s], &format!("mul{l}")));
        nodes.push(node("Add", vec![format!("mul{l}"), b], &format!("add{l}")));
        let k = (1.0 / width as f32).sqrt();
        let wt = t(&format!("w{l}"), vec![width, w], &mut rng, -k, k);
        let bias = t(&format!("c{l}"), vec![1, w], &mut rng, -0.1, 0.1);
        nodes.push(node(
            "Gemm",
            vec![format!("add{l}"), wt, bias],
            &format!("gemm{l}"),
        ));
        cur = format!("gemm{l}");
        if l + 1 < widths.len() {
            nodes.push(node(
                "Max",
                vec![cur.clone(), zero.clone()],
                &format!("relu{l}"),
            ));
            cur = format!("relu{l}");
        }
        width = w;
    }
    nodes.push(node("Tanh", vec![cur], "actions"));
    let info = |name: &str, w: usize| pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: 1,
                shape: Some(pb::TensorShapeProto {
                    dim: [1, w]
                        .iter()
                        .map(|&d| pb::tensor_shape_proto::Dimension {
                            value: Some(pb::tensor_shape_proto::dimension::Value::DimValue(
                                d as i64,
                            )),
                            ..Default::default()
                        })
                        .collect(),
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    };
    // The ReLU's zero is a real 0.
    inits[0].float_data = vec![0.0];
    pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 17,
        }],
        graph: Some(pb::GraphProto {
            node: nodes,
            initializer: inits,
            input: vec![info("observations", OBS)],
            output: vec![info("actions", ACT)],
            ..Default::default()
        }),
        ..Default::default()
    }
}

#[test]
fn an_sbx_style_actor_imports_to_tracts_actions() {
    let model = sbx_style(&[32, 32, 16], 5);
    let bytes = model.encode_to_vec();
    let n = 20;
    let obs = random_obs(n, 6);
    let reference = tract(&bytes, &obs, n, 1);
    let actor = read_actor(&bytes, std::path::Path::new("sbx.onnx")).unwrap();
    assert_eq!(actor.hidden, vec![32, 32, 16]);
    // Every layer has its affine map (the last hidden one too).
    assert!(actor.affines.iter().all(Option::is_some));
    let agent = actor.to_agent(2.0 * std::f32::consts::PI).unwrap();
    assert_close(
        &ours(&agent, &obs, n),
        &reference,
        "import of an sbx-style actor",
    );
}

fn import_error(model: &pb::ModelProto) -> String {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("bad.onnx");
    std::fs::write(&file, model.encode_to_vec()).unwrap();
    match import_policy(&file, &tmp.path().join("out"), &ImportOptions::default()) {
        Ok(_) => panic!("a bad model was imported"),
        Err(e) => {
            assert!(
                !tmp.path().join("out").exists(),
                "nothing is written for a bad model"
            );
            e.to_string()
        }
    }
}

#[test]
fn bad_graphs_are_errors_naming_the_node() {
    // An unsupported operator.
    let mut m = sbx_style(&[16], 1);
    let g = m.graph.as_mut().unwrap();
    g.node[4].op_type = "Sigmoid".into();
    g.node[4].name = "act_fn".into();
    g.node[4].input.truncate(1);
    let e = import_error(&m);
    assert!(
        e.contains("'act_fn'") && e.contains("Sigmoid") && e.contains("not supported"),
        "{e}"
    );

    // A missing initializer.
    let mut m = sbx_style(&[16], 1);
    let g = m.graph.as_mut().unwrap();
    g.initializer.retain(|t| t.name != "w0");
    let e = import_error(&m);
    assert!(e.contains("gemm0") && e.contains("'w0'"), "{e}");

    // A model of another input width than the task's 27.
    let mut m = sbx_style(&[16], 1);
    let g = m.graph.as_mut().unwrap();
    g.initializer.iter_mut().for_each(|t| {
        if t.dims == [1, OBS as i64] {
            t.dims = vec![1, 26];
            t.float_data.truncate(26);
        }
        if t.name == "w0" {
            t.dims = vec![26, 16];
            t.float_data.truncate(26 * 16);
        }
    });
    if let Some(pb::type_proto::Value::TensorType(tt)) =
        g.input[0].r#type.as_mut().and_then(|t| t.value.as_mut())
    {
        tt.shape.as_mut().unwrap().dim[1].value =
            Some(pb::tensor_shape_proto::dimension::Value::DimValue(26));
    }
    let e = import_error(&m);
    assert!(e.contains("26-d observations") && e.contains("27-d"), "{e}");

    // Weights that do not fit the value before them.
    let mut m = sbx_style(&[16], 1);
    let g = m.graph.as_mut().unwrap();
    let w = g.initializer.iter_mut().find(|t| t.name == "w1").unwrap();
    w.dims = vec![15, 5];
    w.float_data.truncate(75);
    let e = import_error(&m);
    assert!(e.contains("gemm1") && e.contains("15 features"), "{e}");

    // Not ONNX at all.
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("junk.onnx");
    std::fs::write(&file, b"\xff\xff not a protobuf").unwrap();
    let Err(e) = import_policy(&file, &tmp.path().join("o"), &ImportOptions::default()) else {
        panic!("junk was imported");
    };
    assert!(matches!(e, OnnxError::Decode { .. }), "{e}");
}
