//! Helpers shared by the command-line tests.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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
#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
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
#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
pub fn succeeded(out: std::process::Output) -> std::process::Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
/// Starts the binary with `args` in `cwd`, its output to `<tag>.stdout` and `<tag>.stderr`.
pub fn spawn(cwd: &Path, args: &[&str], tag: &str) -> Child {
    Command::new(exe())
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(cwd.join(format!("{tag}.stdout"))).unwrap())
        .stderr(std::fs::File::create(cwd.join(format!("{tag}.stderr"))).unwrap())
        .spawn()
        .unwrap()
}

#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
/// Waits for `child` (at most `secs`, then kills it and fails); its exit code.
pub fn wait(child: &mut Child, secs: u64) -> Option<i32> {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s.code();
        }
        if t.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("a train run hung for {secs} s");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
/// The stderr that [`spawn`] saved under `tag`.
pub fn stderr(cwd: &Path, tag: &str) -> String {
    std::fs::read_to_string(cwd.join(format!("{tag}.stderr"))).unwrap_or_default()
}

/// Every scalar of a run folder but the wall-clock ones, as (tag, step,
/// value bits), sorted: what TensorBoard plots.
#[allow(
    dead_code,
    reason = "each example (test file) compiles this module on its own, and not every one uses every item"
)]
pub fn scalars(dir: &Path) -> Vec<(String, u64, u32)> {
    let mut v: Vec<_> = robocraft_agents::run::tensorboard::read_dir_scalars(dir)
        .unwrap()
        .into_iter()
        .filter(|r| !r.tag.starts_with("time/"))
        .map(|r| (r.tag, r.step, r.value.to_bits()))
        .collect();
    v.sort();
    v
}
