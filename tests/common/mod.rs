//! Helpers shared by the command-line tests: the binary, its runs and
//! their output, small policies and training configs, and reading what a
//! run wrote.

// Each test file compiles this module on its own, and none uses all of it.
#![allow(
    dead_code,
    reason = "each test file compiles this module on its own, and not every one uses every item"
)]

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

/// A temporary folder for a test on the bundled robot `robot`; `None`,
/// with a message, when the robot cannot be found (the test then skips).
pub fn tempdir_for(robot: &str) -> Option<tempfile::TempDir> {
    (!skip_without(robot)).then(|| tempfile::tempdir().unwrap())
}

/// `out`, after checking that its command succeeded (its stderr otherwise).
pub fn succeeded(out: std::process::Output) -> std::process::Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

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

/// Runs the binary with `args` in `cwd` to its end (at most `secs`) as
/// [`spawn`] does, checks that it succeeded (its stderr otherwise) and
/// gives its stderr.
pub fn run_to_end(cwd: &Path, args: &[&str], tag: &str, secs: u64) -> String {
    let (code, err) = run_to_exit(cwd, args, tag, secs);
    assert_eq!(code, Some(0), "{err}");
    err
}

/// Runs the binary with `args` in `cwd` to its end (at most `secs`) as
/// [`spawn`] does, whatever its outcome: its exit code and its stderr.
pub fn run_to_exit(cwd: &Path, args: &[&str], tag: &str, secs: u64) -> (Option<i32>, String) {
    let mut child = spawn(cwd, args, tag);
    let code = wait(&mut child, secs);
    (code, stderr(cwd, tag))
}

/// The arguments of `robocraft train --algorithm ppo` with the config
/// file `config`, into `out`.
pub fn ppo_train_args<'a>(config: &'a str, out: &'a str) -> [&'a str; 7] {
    [
        "train",
        "--algorithm",
        "ppo",
        "--config",
        config,
        "--out",
        out,
    ]
}

/// The stderr that [`spawn`] saved under `tag`.
pub fn stderr(cwd: &Path, tag: &str) -> String {
    std::fs::read_to_string(cwd.join(format!("{tag}.stderr"))).unwrap_or_default()
}

/// Every scalar of a run folder but the wall-clock ones, as (tag, step,
/// value bits), sorted: what TensorBoard plots.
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

/// A command's stdout followed by its stderr.
pub fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A co-design run's (or grid cell's) `result.json` without its wall time,
/// read through its seal (checked, then dropped: it covers the wall time).
pub fn result_of(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        robocraft_fsutil::read_json_sealed(dir.join("result.json")).unwrap();
    v.as_object_mut().unwrap().remove("wall_seconds");
    v
}

/// The cell folders of a grid folder, sorted.
pub fn cells(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("cells"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// A SAC/CrossQ training config of a few seconds on bez1 (2 envs, [16, 16]
/// networks, 0.5 s episodes); the counts a test varies are its fields.
pub struct TinyTrain {
    /// Env steps in total.
    pub total_steps: u64,
    /// Env steps between checkpoints.
    pub checkpoint_every: u64,
    /// Replay buffer size.
    pub buffer_size: u64,
    /// Env steps between TensorBoard logs.
    pub log_every: u64,
    /// Falls in the pool.
    pub pool_size: u64,
}

impl TinyTrain {
    /// The config as TOML.
    pub fn toml(&self) -> String {
        let TinyTrain {
            total_steps,
            checkpoint_every,
            buffer_size,
            log_every,
            pool_size,
        } = self;
        format!(
            "robots = [\"bez1\"]
total_steps = {total_steps}
num_envs = 2
env_threads = 1
checkpoint_every = {checkpoint_every}
eval_episodes = 0
[agent]
actor_hidden = [16, 16]
critic_hidden = [16, 16]
batch_size = 16
threads = 1
[trainer]
learning_starts = 40
buffer_size = {buffer_size}
log_every = {log_every}
[env]
episode_seconds = 0.5
[env.falls]
pool_size = {pool_size}
settle_seconds = 0.5
"
        )
    }
}

/// A grid file of `head` (its robots, searchers, seeds) with cells of a few
/// seconds each: 1 iteration of 2 morphologies, 1 fall per evaluation, 1 s
/// episodes, 40 finetuning steps.
pub fn tiny_grid(head: &str) -> String {
    format!(
        r#"{head}
[override]
iterations = 1
rounds = 1
samples = 2
buffer_size = 1
eval_episodes = 1
final_episodes = 2
select_episodes = 0
include_initial = false
envs = 1
[override.env]
episode_seconds = 1.0
[override.finetune]
steps = 40
critic_warmup = 10
learning_starts = 20
replay_size = 64
guard_episodes = 1
"#
    )
}

/// `robocraft eval`'s figures for `policy` on four seeded bez1 falls of
/// 1 s (the first line, which names the folder, left out): equal for two
/// policies exactly when their deterministic actions are.
pub fn eval_figures(policy: &Path) -> String {
    let out = succeeded(
        Command::new(exe())
            .args(["eval", "--robot", "bez1", "--episodes", "4", "--seed", "5"])
            .args(["--episode-seconds", "1", "--policy"])
            .arg(policy)
            .output()
            .unwrap(),
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .skip(1)
        .collect::<Vec<_>>()
        .join("\n")
}
