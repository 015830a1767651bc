//! `[finetune] algorithm = "ars"` as co-design runs it: augmented random
//! search on the actor's mean head, through the `Controller` the loop
//! drives. It must learn (a π0 whose action means were pushed off is
//! pulled back on held-out falls), be a pure function of its seed whatever
//! the threads, and refuse bad settings by their key.

use std::path::Path;

use robocraft_agents::run::{episode_returns, load_agent_weights, mean, save_agent};
use robocraft_codesign::{
    AgentLoader, ArsConfig, CodesignConfig, ControllerLoader, FinetuneAlgorithm, FinetuneConfig,
    Preset, search::SearcherKind, shipped_policy,
};
use robocraft_env::fall_recovery::FallRecoveryEnv;

mod common;

/// Held-out falls: reset seeds far from the search's own fall stream.
const HELD_OUT_SEED: u64 = 900_000;

/// The shipped π0 with every action mean's bias moved by `shift` (in the
/// pre-squash units of the actor's output), saved to `dir`.
fn shifted_policy(dir: &Path, shift: f32) {
    let mut agent = load_agent_weights(&shipped_policy().unwrap()).unwrap();
    let act = agent.act_dim();
    let bias = agent
        .actor()
        .param_slots()
        .iter()
        .find(|s| s.name == "head.bias")
        .cloned()
        .expect("the actor has a head.bias");
    for b in &mut agent.actor_mut().params_mut()[bias.offset..bias.offset + act] {
        *b += shift;
    }
    save_agent(&agent, dir).unwrap();
}

fn ars_finetune(steps: u64, ars: ArsConfig, keep_best_every: u64) -> FinetuneConfig {
    let config = CodesignConfig::preset(Preset::MEDIUM, "bez1", SearcherKind::EVO);
    FinetuneConfig {
        algorithm: FinetuneAlgorithm::Ars,
        steps,
        ars: Some(ars),
        keep_best_every,
        keep_best_falls: 16,
        ..config.finetune
    }
}

fn loader(threads: usize) -> AgentLoader {
    let config = CodesignConfig::preset(Preset::MEDIUM, "bez1", SearcherKind::EVO);
    AgentLoader {
        env: config.env,
        envs: 1,
        threads,
    }
}

#[test]
fn ars_pulls_a_shifted_policy_back_on_held_out_falls() {
    let Some(dir) = common::tempdir_for("bez1") else {
        return;
    };
    let shifted = dir.path().join("shifted");
    shifted_policy(&shifted, 0.6);
    let loader = loader(2);
    let mut controller = loader.load(&shifted).unwrap();
    let base = robocraft_env::robots::compile("bez1").unwrap();
    let mut env = FallRecoveryEnv::new(vec![base.clone()], loader.env.clone()).unwrap();
    let falls = 32;
    let before =
        mean(&episode_returns(&mut env, controller.as_mut(), falls, HELD_OUT_SEED).unwrap());
    let ars = ArsConfig {
        directions: 4,
        falls: 8,
        noise: 0.1,
        step: 0.1,
        ..ArsConfig::default()
    };
    // 6 iterations of 2 · 4 · 8 episodes of 100 steps.
    let settings = ars_finetune(6 * ars.steps_per_iteration(100), ars, 0);
    let stats = controller.finetune(vec![base], &settings, 7, None).unwrap();
    assert_eq!(stats.steps, 6 * 6400);
    let after =
        mean(&episode_returns(&mut env, controller.as_mut(), falls, HELD_OUT_SEED).unwrap());
    let mut unshifted = loader.load(&shipped_policy().unwrap()).unwrap();
    let start = mean(&episode_returns(&mut env, unshifted.as_mut(), falls, HELD_OUT_SEED).unwrap());
    eprintln!(
        "held-out J over {falls} falls: π0 {start:.2}, shifted {before:.2}, searched {after:.2}"
    );
    assert!(
        start > before + 5.0,
        "the shift did not hurt: {start:.2} -> {before:.2}"
    );
    assert!(
        after - before > (start - before) / 3.0,
        "ARS won back less than a third of what the shift cost on {falls} held-out falls: \
         π0 {start:.2}, shifted {before:.2}, searched {after:.2}"
    );
}

#[test]
fn ars_is_the_same_on_one_thread_and_on_two() {
    let Some(dir) = common::tempdir_for("bez1") else {
        return;
    };
    let shifted = dir.path().join("shifted");
    shifted_policy(&shifted, 0.3);
    let base = robocraft_env::robots::compile("bez1").unwrap();
    let ars = ArsConfig {
        directions: 2,
        falls: 2,
        ..ArsConfig::default()
    };
    // Two iterations, judged after each: the kept head is the judge's pick.
    let per = ars.steps_per_iteration(100);
    let settings = ars_finetune(2 * per, ars, per);
    let weights = |controller: &dyn robocraft_codesign::Controller, name: &str| {
        let out = dir.path().join(name);
        controller.save(&out).unwrap();
        std::fs::read(out.join("weights.safetensors")).unwrap()
    };
    let original = weights(loader(1).load(&shifted).unwrap().as_ref(), "untouched");
    let mut saved = Vec::new();
    for threads in [1, 2] {
        let mut controller = loader(threads).load(&shifted).unwrap();
        let stats = controller
            .finetune(vec![base.clone()], &settings, 11, None)
            .unwrap();
        assert_eq!(
            stats.checkpoint_gains.len(),
            2,
            "judged after each iteration"
        );
        let kept = weights(controller.as_ref(), &format!("after_{threads}"));
        // The judge gives the start back (kept at 0) unless a head beat it.
        assert_eq!(kept == original, stats.kept_at == Some(0), "{stats:?}");
        saved.push(kept);
    }
    assert!(
        saved[0] == saved[1],
        "the weights differ between 1 and 2 threads"
    );
    // Unjudged, the search's last head is what it gives back.
    let mut controller = loader(2).load(&shifted).unwrap();
    let unjudged = FinetuneConfig {
        keep_best_every: 0,
        ..settings
    };
    let stats = controller
        .finetune(vec![base], &unjudged, 11, None)
        .unwrap();
    assert_eq!((stats.kept_at, stats.steps), (None, 2 * per));
    assert!(
        weights(controller.as_ref(), "unjudged") != original,
        "the search left the weights as they were"
    );
}

#[test]
fn bad_ars_settings_are_refused_by_key() {
    let path = tempfile::tempdir().unwrap();
    let base = || CodesignConfig::preset(Preset::QUICK, "bez1", SearcherKind::EVO);
    for (toml, key) in [
        (
            "[finetune]\nalgorithm = \"ars\"\n[finetune.ars]\nnoise = 0.0\n",
            "finetune.ars.noise",
        ),
        (
            "[finetune.ars]\ndirections = 4\ntop = 5\n",
            "finetune.ars.top",
        ),
        (
            "[final_finetune]\nalgorithm = \"ars\"\n[final_finetune.ars]\nfalls = 0\n",
            "final_finetune.ars.falls",
        ),
        ("[finetune.ars]\nstep = inf\n", "finetune.ars.step"),
    ] {
        let file = path.path().join("c.toml");
        std::fs::write(&file, toml).unwrap();
        let err = base().with_overrides(&file).unwrap_err().to_string();
        assert!(err.contains(key), "{toml:?}: {err}");
    }
    let file = path.path().join("c.toml");
    std::fs::write(&file, "[finetune.ars]\nwidth = 3\n").unwrap();
    let err = base().with_overrides(&file).unwrap_err().to_string();
    assert!(err.contains("width"), "an unknown key: {err}");
    std::fs::write(&file, "[finetune]\nalgorithm = \"cma\"\n").unwrap();
    let err = base().with_overrides(&file).unwrap_err().to_string();
    assert!(err.contains("cma"), "an unknown algorithm: {err}");
}
