//! The co-design configs shipped in `assets/codesign/` load: each is laid
//! over the `quick` preset as `robocraft codesign --preset quick --config
//! FILE` lays it, passes validation and changes something, so a typo in a
//! key (refused as unknown) or a value out of range fails here and not in
//! a user's run.

use std::path::Path;

use robocraft_codesign::{CodesignConfig, Preset, search::SearcherKind};

#[test]
fn every_shipped_codesign_config_lays_over_the_quick_preset() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/codesign");
    let quick = || CodesignConfig::preset(Preset::QUICK, "bez1", SearcherKind::EVO);
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let config = quick()
            .with_overrides(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_ne!(config, quick(), "{} changes nothing", path.display());
        checked += 1;
    }
    assert!(checked >= 1, "no config in {}", dir.display());

    // The one the learning-per-CPU-hour study names: longer finetunings at
    // a larger actor step, every other finetuning setting the preset's.
    let path = dir.join("quick_finetune_3e-5.toml");
    let (over, base) = (quick().with_overrides(&path).unwrap(), quick());
    assert_eq!(over.finetune.steps, 2000);
    assert_eq!(over.finetune.actor_lr, 3e-5);
    assert_eq!(over.finetune.replay_size, 2000);
    assert_eq!(over.finetune.guard_z, base.finetune.guard_z);
    assert_eq!(over.finetune.anchor, base.finetune.anchor);
    assert_eq!(over.final_episodes, base.final_episodes);

    // The final finetuning: its own keys, and `[finetune]`'s for the rest.
    let medium = CodesignConfig::preset(Preset::MEDIUM, "bez1", SearcherKind::EVO);
    let path = dir.join("medium_final_finetune.toml");
    let over = medium.clone().with_overrides(&path).unwrap();
    assert_eq!(over.finetune, medium.finetune);
    let last = over.final_finetune.expect("a [final_finetune]");
    assert_eq!(
        (last.steps, last.actor_lr, last.anchor),
        (16000, 3e-4, Some(0.0))
    );
    assert_eq!(
        (
            last.actor_lr_ramp,
            last.keep_best_every,
            last.keep_best_falls
        ),
        (4000, 2000, 96)
    );
    assert_eq!(last.guard_episodes, 96);
    for (a, b) in [
        (last.explore_log_std, medium.finetune.explore_log_std),
        (last.ent_coef, medium.finetune.ent_coef),
    ] {
        assert_eq!(a, b);
    }
    assert_eq!(last.guard_z, medium.finetune.guard_z);
    assert_eq!(last.accept, medium.finetune.accept);
    assert_eq!(last.critic_warmup, medium.finetune.critic_warmup);
}
