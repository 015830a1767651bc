//! A PPO actor → ONNX → tract's inference gives the agent's own
//! deterministic actions to 1e-5, with its observation normaliser (and
//! its clip) in front, for tanh and ReLU actors; `export_checkpoint` on a
//! PPO checkpoint writes the same model.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robocraft_agents::algorithm::ppo::{Activation, PpoAgent, PpoConfig};
use robocraft_env::Policy;
use tract_onnx::prelude::*;

const OBS: usize = 7;
const ACT: usize = 3;

fn tract(bytes: &[u8], obs: &[f32], n: usize) -> Vec<f32> {
    let model = tract_onnx::onnx()
        .model_for_read(&mut &bytes[..])
        .unwrap()
        .with_input_fact(0, f32::fact([n, OBS]).into())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let input: Tensor = tract_ndarray::Array2::from_shape_vec((n, OBS), obs.to_vec())
        .unwrap()
        .into();
    let result = model.run(tvec!(input.into())).unwrap();
    result[0]
        .to_plain_array_view::<f32>()
        .unwrap()
        .iter()
        .copied()
        .collect()
}

#[test]
fn the_exported_ppo_actor_acts_as_the_agent() {
    let tmp = tempfile::tempdir().unwrap();
    for (k, activation) in [Activation::Tanh, Activation::Relu].into_iter().enumerate() {
        let cfg = PpoConfig {
            actor_hidden: vec![16, 8],
            activation,
            seed: k as u64,
            ..PpoConfig::default()
        };
        let mut agent = PpoAgent::new(cfg, OBS, vec![-1.0; ACT], vec![1.0; ACT]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for p in &agent.actor().params {
            let v: Vec<f32> = p
                .values()
                .unwrap()
                .iter()
                .map(|x| x + rng.random_range(-0.3..0.3))
                .collect();
            p.set_values(v).unwrap();
        }
        for j in 0..OBS {
            agent.obs_norm.stats.mean[j] = rng.random_range(-1.0..1.0);
            agent.obs_norm.stats.var[j] = rng.random_range(0.01..4.0);
        }
        let n = 40;
        // Wide observations: some normalise beyond the ±10 clip.
        let obs: Vec<f32> = (0..n * OBS).map(|_| rng.random_range(-5.0..5.0)).collect();
        let ours = agent.policy(true).act(&obs, n).unwrap();
        let bytes = robocraft_onnx::export_ppo_actor(&agent).unwrap();
        let theirs = tract(&bytes, &obs, n);
        let worst = ours
            .iter()
            .zip(&theirs)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(
            worst <= 1e-5,
            "{activation:?}: largest difference {worst:.3e}"
        );
        assert!(
            ours.iter().any(|a| a.abs() > 0.1),
            "actions are not all near zero"
        );

        let dir = tmp.path().join(format!("ckpt{k}"));
        robocraft_agents::run::save_ppo_agent(&agent, &dir).unwrap();
        let file = tmp.path().join(format!("actor{k}.onnx"));
        robocraft_onnx::export_checkpoint(&dir, &file).unwrap();
        assert_eq!(std::fs::read(&file).unwrap(), bytes);
    }
}
