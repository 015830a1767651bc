//! Helpers shared by the command-line tests.

use std::path::{Path, PathBuf};

use robocraft_agents::run::save_agent;
use robocraft_agents::{Agent, AgentConfig};

/// The `robocraft` binary under test.
pub fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_robocraft")
}

/// A small CrossQ agent ([64, 64]) for the bundled robots' 27-d
/// observations and 5-d actions, saved untrained to `dir/name`; `seed`
/// picks its initial weights.
// Each test file compiles this module on its own, and not all of them use it.
#[allow(dead_code)]
pub fn small_policy(dir: &Path, name: &str, seed: u64) -> PathBuf {
    let mut config = AgentConfig::crossq();
    config.actor_hidden = vec![64, 64];
    config.critic_hidden = vec![64, 64];
    config.batch_size = 64;
    config.threads = 1;
    config.seed = seed;
    let v = 2.0 * std::f32::consts::PI;
    let agent = Agent::new(config, 27, vec![-v; 5], vec![v; 5]).unwrap();
    let p = dir.join(name);
    save_agent(&agent, &p).unwrap();
    p
}

/// True, with a message, when the bundled robot `robot` cannot be found
/// (the test then skips).
pub fn skip_without(robot: &str) -> bool {
    if robocraft_env::robots::resolve(robot).is_err() {
        eprintln!("skipping: bundled robot {robot} not found");
        return true;
    }
    false
}

/// `out`, after checking that its command succeeded (its stderr otherwise).
#[allow(dead_code)]
pub fn succeeded(out: std::process::Output) -> std::process::Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}
