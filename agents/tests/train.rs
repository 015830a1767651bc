//! A small training run on a bundled robot through `train`: the run folder
//! (config, TensorBoard events that read back to the episode log,
//! checkpoints, final evaluation), resuming it to a larger budget, a
//! changed config refused, finetuning from its checkpoint, continuing its
//! whole state in a new folder (a curriculum stage), and evaluating the
//! checkpoint.

use robocraft_agents::run::tensorboard::read_dir_scalars;
use robocraft_agents::{TrainConfig, train};

fn tiny() -> TrainConfig {
    let mut c = TrainConfig::quick();
    c.robots = vec!["sigmaban".into(), "bez1".into()];
    c.total_steps = 240;
    c.num_envs = 2;
    c.checkpoint_every = 120;
    c.eval_episodes = 2;
    c.agent.actor_hidden = vec![32, 32];
    c.agent.critic_hidden = vec![32, 32];
    c.agent.batch_size = 32;
    c.agent.threads = 1;
    c.trainer.learning_starts = 60;
    c.trainer.buffer_size = 10_000;
    c.trainer.log_every = 40;
    c.env.episode_seconds = 1.0;
    c.env.falls.pool_size = 4;
    c.env.falls.settle_seconds = 0.5;
    c
}

#[test]
fn train_resume_finetune_and_evaluate() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let cfg = tiny();
    let s = train(&cfg, &run, false).unwrap();
    assert_eq!(s.env_steps, 240);
    assert_eq!(s.resumed_from, None);
    assert!(s.updates > 0 && s.episodes >= 10, "{s:?}");
    for f in [
        "config.toml",
        "episodes.csv",
        "eval.json",
        "final/agent.json",
        "final/weights.safetensors",
        "checkpoints/latest",
    ] {
        assert!(run.join(f).exists(), "{f} is missing");
    }
    // The older checkpoint keeps only its networks, the newest the full state.
    assert!(
        !run.join("checkpoints/step_0000000120/replay.safetensors")
            .exists()
    );
    assert!(
        run.join("checkpoints/step_0000000240/replay.safetensors")
            .exists()
    );
    assert_eq!(s.eval.len(), 2);
    assert_eq!(s.eval[0].summary.episodes, 2);
    assert_eq!(s.eval[1].robot, "bez1");

    // TensorBoard holds one ep_return per finished episode, equal to episodes.csv.
    let csv = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    let rows: Vec<(u64, f64)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].parse().unwrap())
        })
        .collect();
    let tb = read_dir_scalars(&run).unwrap();
    let returns: Vec<_> = tb.iter().filter(|r| r.tag == "rollout/ep_return").collect();
    assert_eq!(returns.len(), rows.len());
    for (r, (step, ret)) in returns.iter().zip(&rows) {
        assert_eq!(r.step, *step);
        assert_eq!(r.value, *ret as f32);
    }
    // Each row names its design and start; per design and checkpoint
    // interval, TensorBoard holds the fall starts' share of get-ups.
    assert!(csv.starts_with("env_step,return,length,robot,start,success,head_ratio\n"));
    let fields: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    for f in &fields {
        assert!(["sigmaban", "bez1"].contains(&f[3]), "{f:?}");
        assert_eq!(f[4], "fall", "standing starts are off: {f:?}");
        assert!(["0", "1"].contains(&f[5]), "{f:?}");
        let ratio: f64 = f[6].parse().unwrap();
        // Head height is over the feet: slightly negative with the feet up.
        assert!(ratio.abs() < 1.5, "{f:?}");
    }
    for (lo, hi) in [(0u64, 120u64), (120, 240)] {
        for robot in ["sigmaban", "bez1"] {
            let rows: Vec<_> = fields
                .iter()
                .filter(|f| f[3] == robot)
                .filter(|f| (lo + 1..=hi).contains(&f[0].parse::<u64>().unwrap()))
                .collect();
            let tag = format!("rollout/{robot}/success");
            let logged: Vec<_> = tb.iter().filter(|r| r.tag == tag && r.step == hi).collect();
            if rows.is_empty() {
                assert!(logged.is_empty(), "{tag} at {hi} without episodes");
                continue;
            }
            let rate = rows.iter().filter(|f| f[5] == "1").count() as f64 / rows.len() as f64;
            assert_eq!(logged.len(), 1, "{tag} at {hi}");
            assert_eq!(logged[0].value, rate as f32, "{tag} at {hi}");
        }
    }
    for tag in [
        "train/critic_loss",
        "train/actor_loss",
        "train/ent_coef",
        "train/mean_q",
        "rollout/ep_length",
        "time/steps_per_second",
    ] {
        assert!(tb.iter().any(|r| r.tag == tag), "no '{tag}' scalar");
    }

    // A curriculum stage continues the newest checkpoint's whole state in a
    // new folder: with the task unchanged it is the same as resuming in place.
    let mut more = cfg.clone();
    more.total_steps = 360;
    let mut stage = more.clone();
    stage.continue_from = Some(run.join("checkpoints/step_0000000240"));
    let continued = train(&stage, &dir.path().join("stage"), false).unwrap();
    assert_eq!(continued.resumed_from, None);
    assert_eq!(continued.env_steps, 360);
    // ... and with another task (bez1 drawn twice as often) it carries on from 240,
    // evaluating each robot once.
    let mut weighted = stage.clone();
    weighted.robots = vec!["bez1".into(), "bez1".into(), "sigmaban".into()];
    let w = train(&weighted, &dir.path().join("weighted"), false).unwrap();
    assert_eq!(w.env_steps, 360);
    assert_eq!(w.eval.len(), 2, "{:?}", w.eval);
    let csv = std::fs::read_to_string(dir.path().join("weighted/episodes.csv")).unwrap();
    let first: u64 = csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        first > 240,
        "the stage's episode log starts after the checkpoint: {first}"
    );
    // Settings the checkpoint overrides are refused, as is combining it with init_from.
    let mut bad = stage.clone();
    bad.agent.tau = 0.01;
    let e = train(&bad, &dir.path().join("bad-stage"), false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("[agent]") && e.contains("agent.json"), "{e}");
    // A stage may lower the learning rate: it trains on, and its checkpoints say so.
    let mut slower = stage.clone();
    slower.agent.lr = 3e-4;
    slower.total_steps = 300;
    let sl = train(&slower, &dir.path().join("slower"), false).unwrap();
    assert_eq!(sl.env_steps, 300);
    let meta = std::fs::read_to_string(dir.path().join("slower/final/agent.json")).unwrap();
    assert!(meta.contains("\"lr\": 0.0003"), "{meta}");
    let mut both = stage.clone();
    both.init_from = Some(run.join("final"));
    let e = both.validate().unwrap_err().to_string();
    assert!(
        e.contains("continue_from") && e.contains("init_from"),
        "{e}"
    );

    // Resume to a larger budget.
    let s2 = train(&more, &run, false).unwrap();
    assert_eq!(continued.updates, s2.updates);
    assert_eq!(continued.eval, s2.eval, "continuing differs from resuming");
    assert_eq!(s2.resumed_from, Some(240));
    assert_eq!(s2.env_steps, 360);
    assert!(s2.updates > s.updates);
    // The episode log continues without gaps or repeats: one row per episode.
    let csv = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    let steps: Vec<u64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(steps.len() as u64, s2.episodes);
    assert!(steps.windows(2).all(|w| w[0] <= w[1]));

    // Other settings in the same folder are refused, naming what differs.
    let mut other = more.clone();
    other.agent.lr = 3e-4;
    let e = train(&other, &run, false).unwrap_err().to_string();
    assert!(e.contains("agent") && e.contains("config.toml"), "{e}");

    // Finetune on one robot from the final checkpoint.
    let mut ft = tiny();
    ft.robots = vec!["bez1".into()];
    ft.init_from = Some(run.join("final"));
    ft.total_steps = 120;
    ft.eval_episodes = 0;
    let s3 = train(&ft, &dir.path().join("finetune"), false).unwrap();
    assert_eq!(s3.env_steps, 120);
    assert!(s3.eval.is_empty());

    // A checkpoint of other networks cannot seed a finetuning run.
    let mut bad = ft.clone();
    bad.agent.actor_hidden = vec![16];
    let e = train(&bad, &dir.path().join("bad"), false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("actor_hidden"), "{e}");

    // Evaluating the checkpoint gives the same figures as the run's own evaluation.
    let ev = robocraft_agents::run::evaluate_checkpoint(
        &run.join("checkpoints/step_0000000240"),
        "sigmaban",
        2,
        cfg.eval_seed,
        &cfg.env,
        2,
    )
    .unwrap();
    assert_eq!(ev.episodes, 2);
    let ev_final = robocraft_agents::run::evaluate_checkpoint(
        &run.join("final"),
        "sigmaban",
        2,
        more.eval_seed,
        &more.env,
        1,
    )
    .unwrap();
    assert_eq!(
        ev_final, s2.eval[0].summary,
        "batched evaluation with 1 and 2 envs differ"
    );
}

#[test]
fn config_files_are_checked() {
    let c = TrainConfig::from_toml(
        "total_steps = 1000\n[agent]\nalgorithm = \"sac\"\nactor_hidden = [64, 64]\n",
    )
    .unwrap();
    assert_eq!(c.total_steps, 1000);
    assert_eq!(c.agent.actor_hidden, vec![64, 64]);
    assert_eq!(c.agent.critic_hidden, vec![512, 512, 256]);
    assert_eq!(c.agent.policy_delay(), 1);
    let e = TrainConfig::from_toml("[agent]\nlearning_rate = 1.0\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("learning_rate"), "{e}");
    let mut c = TrainConfig::paper();
    c.agent.gamma = 1.5;
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("agent.gamma") && e.contains("1.5"), "{e}");
    let c = TrainConfig::paper();
    assert_eq!(c.agent.actor_hidden, vec![512, 512, 256]);
    assert_eq!(c.agent.lr, 1e-3);
    assert_eq!(c.agent.gamma, 0.99);
    assert_eq!(c.agent.policy_delay(), 3);
    assert_eq!(c.agent.adam().beta1, 0.5);
    assert_eq!(c.robots.len(), 7);
    // The TOML round trip keeps every setting.
    assert_eq!(TrainConfig::from_toml(&c.to_toml().unwrap()).unwrap(), c);
}

/// Every training config in the repository loads and validates: the ones
/// the README points users to (`assets/*.toml`: the shipped policy's
/// distillation and the two training stages of its delayed-convention teacher) and the records of earlier policies and experiments
/// (`docs/notebook/experiments/*.toml`). A misspelt field or a bad value fails here,
/// not hours into a user's run.
#[test]
fn shipped_training_configs_load() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    // (folder, at least this many configs in it)
    for (folder, at_least) in [("assets", 3), ("docs/notebook/experiments", 5)] {
        let dir = root.join(folder);
        let mut checked = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let is_distill = path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("distill"));
            if path.extension().is_some_and(|e| e == "toml") && is_distill {
                // The shipped policy's distillation.
                let c = robocraft_agents::run::DistillConfig::load(&path)
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                c.validate()
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                let designs: std::collections::BTreeSet<_> = c.robots.iter().collect();
                assert_eq!(designs.len(), 7, "{}", path.display());
                checked += 1;
            } else if path.extension().is_some_and(|e| e == "toml") {
                let c =
                    TrainConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                c.validate()
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                // All seven designs (stage 3 repeats some to draw them more often).
                let designs: std::collections::BTreeSet<_> = c.robots.iter().collect();
                assert_eq!(designs.len(), 7, "{}", path.display());
                checked += 1;
            }
        }
        assert!(
            checked >= at_least,
            "found only {checked} configs in {}",
            dir.display()
        );
    }
}
