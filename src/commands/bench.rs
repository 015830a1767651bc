//! `robocraft bench`: benchmarks that print their figures. Every comparison
//! is a ratio of two figures measured in the same run.
//!
//! - `learner`: CrossQ / SAC gradient steps per second at the paper's sizes
//!   against the matmul limit, and the acting cost (see `crate::bench`);
//! - `env`: µs per control step against the raw cost of the same 25
//!   `mj_step`s on the same model and state, resets per second from the fall
//!   cache, vector-env throughput with 1 and 2 threads, and the same work
//!   without the vector env on one thread, two threads and two processes
//!   (what the in-process threads lose against what the machine loses).
//!   Episodes start from a pool of 32 falls settled before timing.
//!
//! Each prints its stated targets with PASS or FAIL and a count of the
//! targets met; `--strict` makes a missed target an error (exit status 1).

use std::sync::Arc;
use std::time::Instant;

use crate::bench::figures::{Target, fastest_fifth_mean, median, median_and_range, write_targets};
use anyhow::Context;
use rand::SeedableRng;
use robocraft_env::fall_recovery::{
    FallCache, FallId, FallRecoveryConfig, FallRecoveryEnv, FallResetOptions,
};
use robocraft_env::mujoco_rs::prelude::*;
use robocraft_env::vector::VectorEnv;
use robocraft_env::{CompiledRobot, Env, robots};

/// Arguments of `robocraft bench`.
#[derive(clap::Args)]
#[command(
    after_help = "The searchers' and the design space's benchmarks are not subcommands: \
    run them with `cargo bench -p robocraft-codesign --bench searchers` and \
    `cargo bench -p robocraft-env --bench design_space`."
)]
pub struct Args {
    /// What to measure.
    #[command(subcommand)]
    pub what: What,
}

/// The benchmarks.
#[derive(clap::Subcommand)]
pub enum What {
    /// The fall-recovery env.
    Env(EnvArgs),
    /// The learner: CrossQ and SAC gradient steps per second, acting cost.
    Learner(LearnerArgs),
    /// End-to-end training: env steps and updates per second of a short
    /// seeded CrossQ training, sequential and overlapped, against the
    /// learner alone.
    Train(TrainArgs),
    /// One process of `bench env`'s two-process reference (started by it).
    #[command(hide = true)]
    EnvWorker(EnvWorkerArgs),
}

/// Arguments of the hidden `robocraft bench env-worker`: after building
/// its envs it prints `ready`; then for each line on standard input it
/// steps for `seconds` and prints `rate <control steps/s>`, until the
/// input closes.
#[derive(clap::Args)]
pub struct EnvWorkerArgs {
    #[arg(long)]
    robot: String,
    #[arg(long)]
    envs: usize,
    #[arg(long)]
    seconds: f64,
    #[arg(long)]
    seed: u64,
}

/// Arguments of `robocraft bench train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// Robot to train on.
    #[arg(long, default_value = "bez1")]
    pub robot: String,
    /// Envs of the vector env.
    #[arg(long, default_value_t = 1)]
    pub envs: usize,
    /// Env steps per mode, after learning starts.
    #[arg(long, default_value_t = 400)]
    pub steps: u64,
    /// Learner threads (0: every core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Hidden layers of actor and critics, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "512,512,256")]
    pub hidden: Vec<usize>,
    /// Gradient updates per env step (the stated target is for 1; the
    /// reference project's 8 per step of 16 envs is `--envs 16 --utd 0.5`).
    #[arg(long, default_value_t = 1.0)]
    pub utd: f64,
    /// Exit with an error when a target is missed.
    #[arg(long)]
    pub strict: bool,
}

/// Arguments of `robocraft bench learner`.
#[derive(clap::Args)]
pub struct LearnerArgs {
    /// Learner threads (0: every core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Seconds per measurement.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Skip the candle backend (slower than the fused one on a CPU).
    #[arg(long)]
    pub no_candle: bool,
    /// Hidden layers of the actor and the critics, comma-separated (the
    /// paper's by default; the cost model passes its π0's).
    #[arg(long, value_delimiter = ',', default_values_t = [512, 512, 256])]
    pub hidden: Vec<usize>,
    /// Minibatch size.
    #[arg(long, default_value_t = 256)]
    pub batch_size: usize,
    /// The candle backend's device: cpu, cuda or metal (the last two need
    /// a build with `--features robocraft-agents/cuda` or `/metal`).
    #[arg(long, default_value = "cpu")]
    pub device: robocraft_agents::DeviceKind,
    /// Exit with an error when a target is missed.
    #[arg(long)]
    pub strict: bool,
}

/// Arguments of `robocraft bench env`.
#[derive(clap::Args)]
pub struct EnvArgs {
    /// Robot to measure.
    #[arg(long, default_value = "sigmaban")]
    pub robot: String,
    /// Control steps per measurement.
    #[arg(long, default_value_t = 400)]
    pub steps: usize,
    /// Envs in the vector-env measurement.
    #[arg(long, default_value_t = 8)]
    pub envs: usize,
    /// Seconds of one-thread stepping per vector-env measurement: twenty
    /// alternating rounds per thread count of the same work, each as many
    /// vector steps as one thread takes in a twentieth of this; the ratio
    /// of the two thread counts' fastest fifths of rounds counts.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Exit with an error when a target is missed.
    #[arg(long)]
    pub strict: bool,
}

/// Rounds of each thread count in `bench env`, alternating.
const ENV_ROUNDS: usize = 20;

/// 2-thread / 1-thread speed-up of the vector env the project aims for.
const VECTOR_SPEEDUP_TARGET: f64 = 1.8;

/// Under `strict`, an error naming every missed target.
fn fail_on_missed(targets: &[Target], strict: bool) -> anyhow::Result<()> {
    let missed: Vec<&str> = targets
        .iter()
        .filter(|t| !t.met())
        .map(|t| t.what.as_str())
        .collect();
    if strict && !missed.is_empty() {
        anyhow::bail!("missed targets: {}", missed.join(", "));
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.what {
        What::Env(a) => bench_env(a),
        What::EnvWorker(a) => env_worker(a),
        What::Train(a) => {
            let opts = crate::bench::train::TrainBenchOptions {
                robot: a.robot,
                envs: a.envs,
                steps: a.steps,
                hidden: a.hidden,
                threads: a.threads,
                updates_per_step: a.utd,
                ..Default::default()
            };
            let bench = crate::bench::train::train_bench(&opts)?;
            print!("{bench}");
            fail_on_missed(&bench.targets(), a.strict)
        }
        What::Learner(a) => {
            let opts = crate::bench::learner::BenchOptions {
                threads: a.threads,
                seconds: a.seconds,
                candle: !a.no_candle,
                candle_device: a.device,
                hidden: a.hidden,
                batch_size: a.batch_size,
                ..Default::default()
            };
            let bench = crate::bench::learner::learner_bench(&opts)?;
            print!("{bench}");
            fail_on_missed(&bench.targets(), a.strict)
        }
    }
}

/// Falls the env benchmark's episodes start from. Few enough that the
/// warm-up settles them all, so that the timed rounds measure stepping and
/// resets from the cache, not fall generation (about 90 ms a fall, which
/// would land on whichever thread count is measured first, and on one
/// worker while the other waits).
const BENCH_FALLS: u64 = 32;

/// The benchmark's robot: `robot` as named, else the reference model of
/// that name (`uhg:<robot>`).
fn bench_robot(robot: &str) -> anyhow::Result<Arc<CompiledRobot>> {
    let name = if robots::resolve(robot).is_ok() {
        robot.to_string()
    } else {
        format!("uhg:{robot}")
    };
    robots::compile(&name).with_context(|| format!("loading robot '{robot}'"))
}

/// The benchmark's env settings: the defaults on a pool of [`BENCH_FALLS`].
fn bench_config() -> FallRecoveryConfig {
    let mut config = FallRecoveryConfig::default();
    config.falls.pool_size = BENCH_FALLS;
    config
}

fn make(robot: &str) -> anyhow::Result<FallRecoveryEnv> {
    Ok(FallRecoveryEnv::new(
        vec![bench_robot(robot)?],
        bench_config(),
    )?)
}

/// A fall cache of `robot` with every fall of the bench pool settled.
fn settled_falls(robot: &str) -> anyhow::Result<Arc<FallCache>> {
    let mut env = make(robot)?;
    for index in 0..BENCH_FALLS {
        let fall = Some(FallId {
            seed: env.config().falls.seed,
            index,
        });
        env.reset(
            None,
            Some(&FallResetOptions {
                fall,
                ..Default::default()
            }),
        )?;
    }
    Ok(env.fall_cache().clone())
}

/// `n` envs of `robot` drawing their falls from `falls`.
fn make_envs(
    robot: &str,
    n: usize,
    falls: &Arc<FallCache>,
) -> anyhow::Result<Vec<FallRecoveryEnv>> {
    let pool = [bench_robot(robot)?];
    Ok(FallRecoveryEnv::sharing_falls(
        &pool,
        &bench_config(),
        n,
        falls,
    )?)
}

/// Steps `envs` in turn on this thread, random actions, resetting an env
/// whose episode ended, for `seconds`: control steps per second. The
/// vector env's work without its hand-offs.
fn free_run(envs: &mut [FallRecoveryEnv], seconds: f64, seed: u64) -> anyhow::Result<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let space = envs[0].action_space().clone();
    for (i, e) in envs.iter_mut().enumerate() {
        e.reset(Some(seed.wrapping_add(i as u64)), None)?;
    }
    let t = Instant::now();
    let mut steps = 0usize;
    while steps < 10 || t.elapsed().as_secs_f64() < seconds {
        for e in envs.iter_mut() {
            if e.step(&space.sample(&mut rng))?.done() {
                e.reset(None, None)?;
            }
            steps += 1;
        }
    }
    Ok(steps as f64 / t.elapsed().as_secs_f64())
}

fn env_worker(a: EnvWorkerArgs) -> anyhow::Result<()> {
    use std::io::{BufRead, Write};
    let mut envs = make_envs(&a.robot, a.envs, &settled_falls(&a.robot)?)?;
    free_run(&mut envs, 0.2, a.seed)?;
    println!("ready");
    std::io::stdout().flush()?;
    // One round per line read, until standard input closes.
    for line in std::io::stdin().lock().lines() {
        line?;
        let rate = free_run(&mut envs, a.seconds, a.seed)?;
        println!("rate {rate}");
        std::io::stdout().flush()?;
    }
    Ok(())
}

/// The two `bench env-worker` processes of the free-running reference.
struct WorkerProcesses {
    children: Vec<(
        std::process::Child,
        std::io::Lines<std::io::BufReader<std::process::ChildStdout>>,
    )>,
}

impl WorkerProcesses {
    fn start(robot: &str, envs: usize, seconds: f64) -> anyhow::Result<Self> {
        use std::io::BufRead;
        let exe = std::env::current_exe()
            .context("finding this program for the two-process reference")?;
        let mut children = Vec::new();
        for seed in [12u64, 13] {
            let mut child = std::process::Command::new(&exe)
                .args(["bench", "env-worker", "--robot", robot])
                .args([
                    "--envs",
                    &envs.to_string(),
                    "--seconds",
                    &seconds.to_string(),
                ])
                .args(["--seed", &seed.to_string()])
                .stdin(std::process::Stdio::piped())
                .stdout(std::process::Stdio::piped())
                .spawn()
                .with_context(|| format!("starting {} bench env-worker", exe.display()))?;
            let out = std::io::BufReader::new(child.stdout.take().expect("piped")).lines();
            children.push((child, out));
        }
        let mut me = Self { children };
        for line in me.read_lines()? {
            anyhow::ensure!(line == "ready", "bench env-worker said {line:?}, not ready");
        }
        Ok(me)
    }

    /// The next line of each child.
    fn read_lines(&mut self) -> anyhow::Result<Vec<String>> {
        self.children
            .iter_mut()
            .map(|(_, out)| {
                Ok(out
                    .next()
                    .transpose()?
                    .context("bench env-worker stopped early")?
                    .trim()
                    .to_string())
            })
            .collect()
    }

    /// One round on both at once: the sum of their rates.
    fn round(&mut self) -> anyhow::Result<f64> {
        use std::io::Write;
        for (child, _) in &mut self.children {
            writeln!(child.stdin.as_mut().expect("piped"), "go")?;
        }
        self.read_lines()?
            .iter()
            .map(|line| {
                line.strip_prefix("rate ")
                    .and_then(|v| v.parse::<f64>().ok())
                    .with_context(|| format!("bench env-worker printed {line:?}"))
            })
            .sum()
    }
}

impl Drop for WorkerProcesses {
    fn drop(&mut self) {
        for (child, _) in &mut self.children {
            drop(child.stdin.take());
            let _ = child.wait();
        }
    }
}

/// Control steps per second of the free-running reference (no vector env)
/// on all of `envs` envs: one thread; two threads of this process with
/// half the envs each; two processes with half each. Three alternating
/// rounds of `seconds`; the medians.
fn free_references(
    robot: &str,
    envs: usize,
    seconds: f64,
    falls: &Arc<FallCache>,
) -> anyhow::Result<[f64; 3]> {
    let half = (envs / 2).max(1);
    let mut all = make_envs(robot, envs, falls)?;
    let (mut left, mut right) = (
        make_envs(robot, half, falls)?,
        make_envs(robot, half, falls)?,
    );
    let mut processes = WorkerProcesses::start(robot, half, seconds)?;
    free_run(&mut all, 0.2, 11)?;
    let mut two_threads = |seconds: f64| -> anyhow::Result<f64> {
        let barrier = std::sync::Barrier::new(2);
        std::thread::scope(|s| {
            let barrier = &barrier;
            let run = move |envs: &mut Vec<FallRecoveryEnv>, seed: u64| -> anyhow::Result<f64> {
                barrier.wait();
                free_run(envs, seconds, seed)
            };
            let (l, r) = (&mut left, &mut right);
            let l = s.spawn(move || run(l, 12));
            let r = run(r, 13)?;
            let l = l
                .join()
                .map_err(|_| anyhow::anyhow!("a reference thread panicked"))??;
            Ok(l + r)
        })
    };
    two_threads(0.2)?;
    let mut rounds = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..3 {
        rounds[0].push(free_run(&mut all, seconds, 11)?);
        rounds[1].push(two_threads(seconds)?);
        rounds[2].push(processes.round()?);
    }
    Ok(rounds.map(median))
}

fn bench_env(a: EnvArgs) -> anyhow::Result<()> {
    // Checked before any measurement, so that a typo costs no waiting.
    for (flag, v) in [("--steps", a.steps), ("--envs", a.envs)] {
        anyhow::ensure!(v >= 1, "bench env {flag} {v}: must be at least 1");
    }
    anyhow::ensure!(
        a.seconds.is_finite() && a.seconds > 0.0,
        "bench env --seconds {}: must be a positive, finite number of seconds",
        a.seconds
    );
    let mut env = make(&a.robot)?;
    let name = env.pool()[0].profile.name.clone();
    println!(
        "robocraft bench env --robot {} ({} control steps per figure)",
        a.robot, a.steps
    );

    // 1. Control steps with zero action, against the raw 25 mj_steps from the
    //    same state with the same (constant) servo targets: the physics is
    //    identical, so the difference is the env's own overhead. Each chunk
    //    is timed several times, alternating env and raw, and the fastest
    //    repetition of each counts (the least disturbed by other processes).
    let zero = [0f32; 5];
    let (mut env_total, mut raw_total, mut done_steps, mut chunk) = (0.0, 0.0, 0usize, 0u64);
    while done_steps < a.steps {
        let n = (a.steps - done_steps)
            .min(env.config().max_steps())
            .min(100);
        let (mut best_env, mut best_raw) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..5 {
            let o = FallResetOptions {
                fall: Some(FallId {
                    seed: 0,
                    index: chunk,
                }),
                ..Default::default()
            };
            env.reset(Some(chunk), Some(&o))?;
            let data = env.data().expect("reset");
            let mut raw = MjData::new(Box::new(data.model().clone()));
            raw.qpos_mut().copy_from_slice(data.qpos());
            raw.qvel_mut().copy_from_slice(data.qvel());
            raw.ctrl_mut().copy_from_slice(data.ctrl());
            raw.qacc_warmstart_mut()
                .copy_from_slice(data.qacc_warmstart());
            let substeps = env.config().substeps(env.pool()[0].model.opt().timestep);
            let t = Instant::now();
            let mut taken = 0;
            for _ in 0..n {
                taken += 1;
                if env.step(&zero)?.done() {
                    break;
                }
            }
            best_env = best_env.min(t.elapsed().as_secs_f64());
            let t = Instant::now();
            for _ in 0..taken * substeps {
                raw.step();
            }
            best_raw = best_raw.min(t.elapsed().as_secs_f64());
        }
        env_total += best_env;
        raw_total += best_raw;
        done_steps += n;
        chunk += 1;
    }
    let env_step = env_total * 1e6 / done_steps as f64;
    let raw_step = raw_total * 1e6 / done_steps as f64;
    println!("  control step (env)           {env_step:>10.1} µs");
    println!("  25 raw mj_step, same state   {raw_step:>10.1} µs");
    println!(
        "  ratio env / raw              {:>10.3}",
        env_step / raw_step
    );

    // 2. Resets from the cache (the falls are generated once, then copied).
    let pool = 50u64;
    for i in 0..pool {
        env.reset(
            Some(i),
            Some(&FallResetOptions {
                fall: Some(FallId { seed: 0, index: i }),
                ..Default::default()
            }),
        )?;
    }
    let n = 2000;
    let t = Instant::now();
    for i in 0..n {
        let o = FallResetOptions {
            fall: Some(FallId {
                seed: 0,
                index: i % pool,
            }),
            ..Default::default()
        };
        env.reset(Some(i), Some(&o))?;
    }
    let reset_us = t.elapsed().as_secs_f64() * 1e6 / n as f64;
    println!(
        "  reset from the fall cache    {reset_us:>10.1} µs  ({:.0} resets/s)",
        1e6 / reset_us
    );

    // 3. Vector env throughput with 1 and 2 threads, random actions. Both
    //    vector envs live side by side and are timed in short alternating
    //    rounds (ABBA order). Every round is the same work: each starts from
    //    the same reset and draws its actions from a generator with the same
    //    seed, and a vector env's results do not depend on its thread count,
    //    so all rounds step through the same states (a step's cost varies
    //    several-fold with the contacts). That makes the rounds of one thread
    //    count comparable with each other, and the fastest fifth of each
    //    side is its rate with the rounds another tenant slowed left out;
    //    the median of the paired rounds' ratios is printed beside it.
    let falls = settled_falls(&a.robot)?;
    let mut venvs = Vec::new();
    for threads in [1usize, 2] {
        let mut venv = VectorEnv::new(make_envs(&a.robot, a.envs, &falls)?, threads)?;
        venv.reset(Some(7))?;
        venvs.push(venv);
    }
    let space = venvs[0].action_space().clone();
    // A round of `steps` vector steps from the round's reset: its rate, and
    // the workers' busy time per env step and share of the wall time, which
    // split a speed-up short of 2 into steps that cost more on two threads
    // (caches, memory, clock) and workers left idle.
    let step_n = |venv: &mut VectorEnv<FallRecoveryEnv>, steps: usize| -> anyhow::Result<Round> {
        venv.reset(Some(7))?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let sums = |v: &VectorEnv<FallRecoveryEnv>| -> [f64; 4] {
            v.worker_times().iter().fold([0.0; 4], |s, w| {
                let secs = [w.busy, w.cpu, w.wake, w.tail].map(|d| d.as_secs_f64());
                std::array::from_fn(|i| s[i] + secs[i])
            })
        };
        let before = sums(venv);
        let t = Instant::now();
        let mut last = Vec::new();
        for _ in 0..steps {
            let acts: Vec<f32> = (0..a.envs).flat_map(|_| space.sample(&mut rng)).collect();
            last = venv.step(&acts)?.obs;
        }
        let wall = t.elapsed().as_secs_f64();
        let [busy, cpu, wake, tail] = {
            let after = sums(venv);
            std::array::from_fn(|i| after[i] - before[i])
        };
        let env_steps = (steps * a.envs) as f64;
        let worker_wall = wall * venv.num_threads() as f64;
        Ok(Round {
            end: last.iter().map(|v| v.to_bits()).collect(),
            wall,
            rate: env_steps / wall,
            cost: busy / env_steps,
            cpu_cost: cpu / env_steps,
            busy_share: busy / worker_wall,
            wake_share: wake / worker_wall,
            tail_share: tail / worker_wall,
        })
    };
    // Warm-up (fills the fall cache), which also sizes the rounds: as many
    // vector steps as one thread takes in `seconds / ENV_ROUNDS`.
    let warm = 20;
    let w = step_n(&mut venvs[0], warm)?;
    step_n(&mut venvs[1], warm)?;
    let round_steps = ((a.seconds / ENV_ROUNDS as f64) * w.rate / a.envs as f64)
        .ceil()
        .max(10.0) as usize;
    let mut rounds: [Vec<Round>; 2] = [Vec::new(), Vec::new()];
    for r in 0..ENV_ROUNDS {
        let order = if r % 2 == 0 { [0, 1] } else { [1, 0] };
        for i in order {
            rounds[i].push(step_n(&mut venvs[i], round_steps)?);
        }
    }
    // Round r of one thread against round r of two, run side by side.
    let ratios: Vec<f64> = rounds[0]
        .iter()
        .zip(&rounds[1])
        .map(|(one, two)| two.rate / one.rate)
        .collect();
    // The same work in every round, so the fastest fifth of the round
    // times is a rate. Checked: a round that ended elsewhere would make the
    // figure compare different work.
    let ends_differ = rounds.iter().flatten().any(|r| r.end != rounds[0][0].end);
    anyhow::ensure!(
        !ends_differ,
        "bench env: the vector env's rounds did not end in the same state, so they are not the same work (is {}'s stepping deterministic?)",
        a.robot
    );
    let [fast_one, fast_two] =
        [0, 1].map(|i| fastest_fifth_mean(rounds[i].iter().map(|r| r.wall).collect()));
    let speedup = fast_one / fast_two;
    let medians: Vec<Round> = rounds
        .into_iter()
        .map(|mut r| {
            r.sort_by(|x, y| x.rate.total_cmp(&y.rate));
            r.swap_remove(r.len() / 2)
        })
        .collect();
    for (threads, r) in [1, 2].iter().zip(&medians) {
        println!(
            "  vector env, {} envs, {threads} thread(s) {:>8.0} control steps/s  (a step {:.2} ms of a worker, {:.2} ms on its CPU; workers busy {:.1} %, waking {:.1} %, waiting for the slowest env {:.1} %)",
            a.envs,
            r.rate,
            r.cost * 1e3,
            r.cpu_cost * 1e3,
            100.0 * r.busy_share,
            100.0 * r.wake_share,
            100.0 * r.tail_share
        );
    }
    let (paired, lo, hi) = median_and_range(&ratios);
    println!(
        "  speed-up 2 threads / 1       {speedup:>10.2}  (fastest fifth of {ENV_ROUNDS} rounds each of {round_steps} vector steps, the same states in every round; median of the paired rounds {paired:.2}, {lo:.2}-{hi:.2})"
    );
    println!(
        "    of the medians               2 × {:.2} (a step's cost, 1 thread / 2) × {:.2} (busy share, 2 threads / 1)",
        medians[0].cost / medians[1].cost,
        medians[1].busy_share / medians[0].busy_share
    );
    // 4. The same work without the vector env, to tell what the in-process
    //    threads lose from what the machine loses: one thread; two threads
    //    with half the envs each, never waiting for each other; two
    //    processes likewise.
    let [one, threads, processes] = free_references(&a.robot, a.envs, a.seconds / 3.0, &falls)?;
    println!(
        "  free-running reference       {one:>10.0} control steps/s on 1 thread; 2 threads {:.2}×, 2 processes {:.2}× (half the envs each)",
        threads / one,
        processes / one
    );
    println!(
        "  ({name}; machine: {} cores)",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    );
    let targets = [
        Target::at_most(
            "control step, env / raw mj_steps",
            env_step / raw_step,
            1.05,
        ),
        Target::at_most("reset from the fall cache (ms)", reset_us / 1e3, 1.0),
        Target::at_least(
            "vector env, 2 threads / 1 thread (fastest fifth)",
            speedup,
            VECTOR_SPEEDUP_TARGET,
        ),
    ];
    let mut text = String::new();
    write_targets(&mut text, &targets)?;
    print!("{text}");
    fail_on_missed(&targets, a.strict)
}

/// One timed round of a vector env (see `bench env`).
#[derive(Clone)]
struct Round {
    /// The observations after the round's last step, as bits: equal in
    /// every round when the rounds are the same work.
    end: Vec<u32>,
    /// Wall seconds of the round.
    wall: f64,
    /// Env steps per second.
    rate: f64,
    /// Worker seconds per env step.
    cost: f64,
    /// Worker CPU seconds per env step.
    cpu_cost: f64,
    /// Worker time over threads × wall time.
    busy_share: f64,
    /// Time from a step's hand-out to a worker taking it up, likewise.
    wake_share: f64,
    /// Time a worker waited for the step's slowest env, likewise.
    tail_share: f64,
}
