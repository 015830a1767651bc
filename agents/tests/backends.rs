//! The two backends of the agent's update, `fused` and `candle` (on the
//! CPU), against each other: from the same initial weights on the same
//! batches they make the same updates (SAC and CrossQ; batch
//! renormalisation in its warm-up and after; both entropy-loss forms;
//! the policy delay; the finetuning anchor and frozen actor statistics);
//! a checkpoint written under one resumes exactly under the other; a
//! weights-only load runs on the fused path. (CrossQ on candle learning the
//! pendulum: `learning.rs`.)
//!
//! Tolerance: after 1 and after 10 updates every network tensor (weights,
//! running statistics) agrees within `REL` of the tensor's largest
//! magnitude, α within `REL` of α, the losses within `REL` of their size.
//! The two compute the same formulas in different orders (candle's
//! reductions and fused kernels round differently), and Adam's first steps
//! divide each gradient by its own magnitude, so a last-bit difference in
//! a near-zero gradient moves a weight by up to the learning rate: the
//! comparison is on tensors' scale, not element by element.

mod common;

use common::{random, random_batch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robocraft_agents::nn::Mlp;
use robocraft_agents::run::{Restore, load_into, save_agent};
use robocraft_agents::{Agent, AgentConfig, Algorithm, Backend, EntCoefLoss, UpdateMetrics};

/// Relative tolerance of the comparisons (see the module docs).
const REL: f32 = 1e-4;

const OBS: usize = 6;
const ACT: usize = 2;

fn config(algorithm: Algorithm) -> AgentConfig {
    let mut cfg = AgentConfig::for_algorithm(algorithm);
    cfg.actor_hidden = vec![32, 16];
    cfg.critic_hidden = vec![32, 16];
    cfg.threads = 1;
    // Warm-up (r = 1, d = 0) for the first 4 training passes, then the limits.
    cfg.brn.warmup_steps = 4;
    cfg.seed = 11;
    cfg
}

fn pair(cfg: &AgentConfig) -> (Agent, Agent) {
    let make = |backend| {
        let mut c = cfg.clone();
        c.backend = backend;
        Agent::new(c, OBS, vec![-1.0; ACT], vec![1.0; ACT]).unwrap()
    };
    (make(Backend::Fused), make(Backend::Candle))
}

fn nets(agent: &Agent) -> Vec<(String, &Mlp)> {
    let mut v = vec![("actor".to_string(), agent.actor())];
    for (k, c) in agent.critics().iter().enumerate() {
        v.push((format!("critic{k}"), c));
    }
    for (k, t) in agent.targets().into_iter().flatten().enumerate() {
        v.push((format!("target{k}"), t));
    }
    v
}

/// Largest `|got − want|` over the tensor's largest `|want|`.
fn relative_gap(got: &[f32], want: &[f32]) -> f32 {
    assert_eq!(got.len(), want.len());
    let scale = want.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
    let gap = got
        .iter()
        .zip(want)
        .fold(0f32, |m, (g, w)| m.max((g - w).abs()));
    gap / scale
}

/// Every tensor of every network of `candle` within `REL` of `fused`'s;
/// returns the largest gap seen.
fn assert_same_state(tag: &str, fused: &Agent, candle: &Agent) -> f32 {
    let mut worst = 0f32;
    for ((name, f), (_, c)) in nets(fused).into_iter().zip(nets(candle)) {
        assert_eq!(f.bn_steps(), c.bn_steps(), "{tag}: {name}'s BRN clock");
        for (what, fs, cs) in [
            ("weights", f.params(), c.params()),
            ("stats", f.stats(), c.stats()),
        ] {
            for slot in if what == "weights" {
                f.param_slots()
            } else {
                f.stat_slots()
            } {
                let gap = relative_gap(&cs[slot.range()], &fs[slot.range()]);
                worst = worst.max(gap);
                assert!(
                    gap <= REL,
                    "{tag}: {name}.{} differs by {gap:e} of its scale",
                    slot.name
                );
            }
        }
    }
    let (fa, ca) = (fused.ent_coef(), candle.ent_coef());
    assert!((fa - ca).abs() <= REL * fa, "{tag}: α {fa} vs {ca}");
    assert_eq!(fused.n_updates(), candle.n_updates(), "{tag}: update count");
    worst
}

fn assert_same_metrics(tag: &str, f: &UpdateMetrics, c: &UpdateMetrics) {
    let close = |a: f32, b: f32| (a - b).abs() <= REL * a.abs().max(1.0);
    assert!(
        close(f.critic_loss, c.critic_loss),
        "{tag}: critic loss {f:?} vs {c:?}"
    );
    assert!(close(f.mean_q, c.mean_q), "{tag}: mean Q {f:?} vs {c:?}");
    assert_eq!(
        f.actor_loss.is_some(),
        c.actor_loss.is_some(),
        "{tag}: policy delay"
    );
    for (a, b) in [
        (f.actor_loss, c.actor_loss),
        (f.entropy, c.entropy),
        (f.ent_coef_loss, c.ent_coef_loss),
    ] {
        if let (Some(a), Some(b)) = (a, b) {
            assert!(close(a, b), "{tag}: {f:?} vs {c:?}");
        }
    }
}

/// Ten updates of both backends on the same batches, compared after the
/// first and the tenth; returns the largest relative gap.
fn compare(tag: &str, cfg: &AgentConfig, prepare: impl Fn(&mut Agent)) -> f32 {
    let (mut fused, mut candle) = pair(cfg);
    assert_same_state(&format!("{tag}, initial"), &fused, &candle);
    prepare(&mut fused);
    prepare(&mut candle);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut worst = 0f32;
    for step in 1..=10 {
        let b = random_batch(&mut rng, 48, OBS, ACT);
        let mf = fused.update(&b).unwrap();
        let mc = candle.update(&b).unwrap();
        let tag = format!("{tag}, update {step}");
        assert_same_metrics(&tag, &mf, &mc);
        let (fg, [fc0, fc1]) = fused.last_gradients();
        let (cg, [cc0, cc1]) = candle.last_gradients();
        for (what, f, c) in [
            ("actor", fg, cg),
            ("critic0", fc0, cc0),
            ("critic1", fc1, cc1),
        ] {
            if !f.is_empty() {
                let gap = relative_gap(c, f);
                assert!(
                    gap <= 10.0 * REL,
                    "{tag}: {what} gradients differ by {gap:e}"
                );
            }
        }
        if step == 1 || step == 10 {
            worst = worst.max(assert_same_state(&tag, &fused, &candle));
        }
    }
    println!("{tag}: largest relative gap {worst:e}");
    worst
}

#[test]
fn crossq_updates_agree_through_the_brn_warm_up_and_after() {
    let cfg = config(Algorithm::CrossQ);
    let gap = compare("CrossQ", &cfg, |_| {});
    // The comparison can fail: another seed's agent is far off.
    let (other, _) = pair(&AgentConfig {
        seed: 12,
        ..cfg.clone()
    });
    let (_, candle) = pair(&cfg);
    assert!(relative_gap(other.actor().params(), candle.actor().params()) > 100.0 * REL);
    assert!(gap <= REL);
}

#[test]
fn sac_updates_agree_with_target_networks() {
    compare("SAC", &config(Algorithm::Sac), |_| {});
}

#[test]
fn updates_agree_with_the_log_entropy_loss_and_a_policy_delay_of_two() {
    for algorithm in [Algorithm::CrossQ, Algorithm::Sac] {
        let cfg = AgentConfig {
            ent_coef_loss: EntCoefLoss::Log,
            policy_delay: Some(2),
            ..config(algorithm)
        };
        compare(&format!("{algorithm}, log α loss, delay 2"), &cfg, |_| {});
    }
}

#[test]
fn finetuning_updates_agree_with_the_anchor_and_frozen_statistics() {
    let cfg = AgentConfig {
        policy_delay: Some(1),
        ..config(Algorithm::CrossQ)
    };
    compare("CrossQ finetuning", &cfg, |agent| {
        agent.set_learning_rates(3e-4, 1e-3);
        agent.set_anchor(Some(0.5));
        agent.set_actor_stats_frozen(true);
    });
    compare("CrossQ, frozen actor", &cfg, |agent| {
        agent.set_actor_frozen(true)
    });
    compare("CrossQ, frozen critic statistics", &cfg, |agent| {
        agent.set_critic_stats_frozen(true)
    });
}

/// Saves `from` after 5 updates, loads it into a fresh agent of the other
/// backend, and checks that both act alike and that 3 more updates of
/// each stay together.
fn cross_load(algorithm: Algorithm, writer: Backend) {
    let cfg = config(algorithm);
    let (fused, candle) = pair(&cfg);
    let (mut from, mut into) = match writer {
        Backend::Fused => (fused, candle),
        Backend::Candle => (candle, fused),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..5 {
        from.update(&random_batch(&mut rng, 32, OBS, ACT)).unwrap();
    }
    let dir = tempfile::tempdir().unwrap();
    save_agent(&from, dir.path()).unwrap();
    load_into(&mut into, dir.path(), Restore::All).unwrap();
    assert_ne!(from.backend(), into.backend());
    let tag = format!("{algorithm} written by {writer}");
    for ((name, a), (_, b)) in nets(&from).into_iter().zip(nets(&into)) {
        assert_eq!(a.params(), b.params(), "{tag}: {name} weights");
        assert_eq!(a.stats(), b.stats(), "{tag}: {name} statistics");
    }
    let obs = random(7 * OBS, &mut rng, 1.0);
    for deterministic in [true, false] {
        assert_eq!(
            from.act(&obs, 7, deterministic).unwrap(),
            into.act(&obs, 7, deterministic).unwrap(),
            "{tag}: actions (deterministic: {deterministic})"
        );
    }
    for step in 0..3 {
        let b = random_batch(&mut rng, 32, OBS, ACT);
        let (ma, mb) = (from.update(&b).unwrap(), into.update(&b).unwrap());
        assert_same_metrics(&format!("{tag}, resumed update {step}"), &ma, &mb);
    }
    assert_same_state(&format!("{tag}, resumed"), &from, &into);
}

#[test]
fn a_checkpoint_of_either_backend_resumes_exactly_under_the_other() {
    for algorithm in [Algorithm::CrossQ, Algorithm::Sac] {
        cross_load(algorithm, Backend::Fused);
        cross_load(algorithm, Backend::Candle);
    }
}

#[test]
fn asking_for_a_gpu_names_the_setting_and_the_build_feature() {
    for (device, feature) in [
        (robocraft_agents::DeviceKind::Cuda, "cuda"),
        (robocraft_agents::DeviceKind::Metal, "metal"),
    ] {
        let mut cfg = config(Algorithm::CrossQ);
        cfg.device = device;
        // The fused backend has no GPU path at all.
        let err = Agent::new(cfg.clone(), OBS, vec![-1.0; ACT], vec![1.0; ACT]).err();
        let msg = err.expect("fused on a GPU is refused").to_string();
        assert!(
            msg.contains("agent.device") && msg.contains("fused"),
            "{msg}"
        );
        cfg.backend = Backend::Candle;
        if cfg!(feature = "cuda") && device == robocraft_agents::DeviceKind::Cuda {
            continue; // A CUDA build may well open the GPU.
        }
        let err = Agent::new(cfg, OBS, vec![-1.0; ACT], vec![1.0; ACT]).err();
        let msg = err
            .expect("a build without the feature refuses")
            .to_string();
        assert!(
            msg.contains("agent.device") && msg.contains(feature),
            "{msg}"
        );
    }
}

/// candle on the first CUDA GPU against candle on the CPU: one update and
/// ten, from the same weights on the same batches (`scripts/gpu_check.sh`
/// runs it; only a build with `--features cuda` has it). cuBLAS sums in
/// another order than gemm, hence the looser 1e-3.
#[cfg(feature = "cuda")]
#[test]
fn candle_on_cuda_updates_as_candle_on_the_cpu() {
    for algorithm in [Algorithm::CrossQ, Algorithm::Sac] {
        let mut cfg = config(algorithm);
        cfg.backend = Backend::Candle;
        let mut cpu = Agent::new(cfg.clone(), OBS, vec![-1.0; ACT], vec![1.0; ACT]).unwrap();
        cfg.device = robocraft_agents::DeviceKind::Cuda;
        let mut gpu = Agent::new(cfg, OBS, vec![-1.0; ACT], vec![1.0; ACT]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut worst = 0f32;
        for step in 1..=10 {
            let b = random_batch(&mut rng, 48, OBS, ACT);
            cpu.update(&b).unwrap();
            gpu.update(&b).unwrap();
            if step == 1 || step == 10 {
                for ((name, c), (_, g)) in nets(&cpu).into_iter().zip(nets(&gpu)) {
                    let gap = relative_gap(g.params(), c.params())
                        .max(relative_gap(g.stats(), c.stats()));
                    worst = worst.max(gap);
                    assert!(
                        gap <= 1e-3,
                        "{algorithm} update {step}: {name} differs by {gap:e}"
                    );
                }
            }
        }
        println!("{algorithm}: CUDA against CPU, largest relative gap {worst:e}");
    }
}

#[test]
fn a_weights_only_load_runs_on_the_fused_cpu_path_whatever_trained_it() {
    let mut cfg = config(Algorithm::CrossQ);
    cfg.backend = Backend::Candle;
    let agent = Agent::new(cfg, OBS, vec![-1.0; ACT], vec![1.0; ACT]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    save_agent(&agent, dir.path()).unwrap();
    // A checkpoint whose settings name a GPU this build cannot open.
    let json = dir.path().join("agent.json");
    let text = std::fs::read_to_string(&json).unwrap();
    assert!(text.contains("\"device\": \"cpu\""), "{text}");
    // Edited and sealed again, as this program would have written it.
    let mut edited: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(&text.replace("\"device\": \"cpu\"", "\"device\": \"metal\""))
            .unwrap();
    edited.remove(robocraft_fsutil::SEAL_KEY);
    robocraft_fsutil::write_json_sealed(&json, &edited).unwrap();
    let loaded = robocraft_agents::run::load_agent_weights(dir.path()).unwrap();
    assert_eq!(loaded.backend(), Backend::Fused);
    assert_eq!(loaded.actor().params(), agent.actor().params());
    // A full load keeps the checkpoint's settings, so it names the device.
    let err = robocraft_agents::run::load_agent(dir.path(), None)
        .err()
        .unwrap();
    assert!(err.to_string().contains("metal"), "{err}");
}
