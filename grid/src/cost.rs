//! The cost model: each cell's wall time and core-hours from rates measured
//! on the machine where the grid is prepared, times the preset's counts.
//!
//! **Rates** ([`Rates::measure`], kept in `DIR/rates.json`; `--rebench`
//! measures again): per robot of the grid, in this process, on one thread,
//! the seconds of one control step under random actions (25 physics
//! steps and the env's own work) and of one reset onto a fresh fall (generating it: the drop and
//! 2 s of settling); for the learner, `robocraft bench learner --no-candle`
//! at the networks and minibatch of the grid's π0 (its `agent.json`: the
//! shipped policy's [512, 512, 256] and 256 unless the grid names another
//! policy) on 1 thread and on every core, and the cost of acting for 16 envs.
//! A [256, 256] π0's update costs about a quarter of the paper networks'
//! (3.9 against 15.9 ms on one thread, docs/grid.md).
//!
//! **Counts** ([`Counts::of`]) of one co-design run with settings `c`:
//!
//! ```text
//! episodes = total_evaluations · eval_episodes                  (search and buffer re-scoring)
//!          + N_i · 2 (K + 1) · guard_episodes                    (accept = "if_better", finetuning on)
//!          + (K + 1) · select_episodes + 4 · final_episodes      (selection of ψN, the four finals)
//!          + N_i · checkpoints · keep_best_falls · (K + [base_share > 0])   (keep_best_every > 0)
//! env steps = episodes · max_steps + N_i · finetune.steps        (every episode taken at full length)
//! resets    = episodes + N_i · finetune.steps / max_steps
//! updates   = N_i · (finetune.steps − learning_starts) · updates_per_step   (finetuning on)
//! ```
//!
//! An `algorithm = "ars"` finetuning spends the env steps of its plan
//! (`FinetuneConfig::ars_plan`: whole iterations of 2 N · falls episodes)
//! and no updates, and is judged after the iterations its plan names.
//!
//! A `[final_finetune]` adds one more finetuning with its own settings,
//! counted the same way on one design (ψN, and ψ0 with a `base_share`)
//! and guarded on ψN alone (2 · guard_episodes).
//!
//! **Time** on `t` cores per cell (the cell's `threads` and the learner's share):
//!
//! ```text
//! wall = (env steps · (step + act) + resets · reset) / S_env(t) + updates · update(t)
//! S_env(t)  = 1 + 0.85 (min(t, envs) − 1)      (vector env; measured 1.4-2.0× at 2 threads)
//! update(t) = update(1) · ((1 − p) + p / min(t, 8))   (Amdahl; p fitted to update(1) and update(n),
//!             or 0.95 where they show no speed-up: see Rates::learner_parallel_fraction)
//! core-hours = wall · t / 3600
//! ```
//!
//! An upper bound on the env side (episodes that end early cost less) and
//! an estimate on the learner side (the learner's speed-up past the measured
//! core count is extrapolated and capped at 8 threads: batch-256 matmuls
//! stop scaling). A node of another kind is modelled with this machine's
//! per-core speed.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use anyhow::Context;
use robocraft_codesign::Accept;
use robocraft_codesign::CodesignConfig;
use robocraft_codesign::FinetuneAlgorithm;
use robocraft_codesign::FinetuneConfig;
use robocraft_codesign::shipped_policy;
use robocraft_env::Env;
use robocraft_env::fall_recovery::{FallId, FallRecoveryConfig, FallRecoveryEnv, FallResetOptions};
use robocraft_env::vector::VectorEnv;
use serde::{Deserialize, Serialize};

use crate::folder::GridFolder;

/// The largest `rates.json` read back (a real one is about 1 kB).
const RATES_FILE_LIMIT: u64 = 1 << 20;

/// Efficiency of each further vector-env thread.
pub const ENV_THREAD_EFFICIENCY: f64 = 0.85;
/// The learner's parallel fraction where the machine's own measurement
/// shows no speed-up: 0.95, from `bench learner` on this project's 2-core
/// machine when quiet (14.6 → 28.4 updates/s from 1 to 2 threads gives 0.97).
pub const QUIET_LEARNER_P: f64 = 0.95;
/// Threads past which the learner is taken not to speed up.
pub const LEARNER_MAX_THREADS: usize = 8;

/// The networks and minibatch whose update the learner rates time.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LearnerShape {
    /// Hidden layer widths (the critics', which cost most: two critics on
    /// a joint batch of 2 × `batch_size` rows).
    pub hidden: Vec<usize>,
    /// Minibatch size.
    pub batch_size: usize,
}

impl Default for LearnerShape {
    /// The paper's networks and the shipped π0's: [512, 512, 256], batch 256.
    fn default() -> Self {
        Self {
            hidden: vec![512, 512, 256],
            batch_size: 256,
        }
    }
}

impl LearnerShape {
    /// The shape of the agent checkpointed in `policy` (its `agent.json`).
    pub fn of_policy(policy: &Path) -> anyhow::Result<Self> {
        let meta = robocraft_agents::run::read_agent_meta(policy)
            .with_context(|| format!("cost model: reading the policy {}", policy.display()))?;
        Ok(Self {
            hidden: meta.config.critic_hidden,
            batch_size: meta.config.batch_size,
        })
    }

    /// The shape of the π0 a grid finetunes: `policy`, or the shipped
    /// policy where the grid names none.
    pub fn of_grid_policy(policy: Option<&Path>) -> anyhow::Result<Self> {
        match policy {
            Some(p) => Self::of_policy(p),
            None => Self::of_policy(&shipped_policy().map_err(|e| anyhow::anyhow!("{e}"))?),
        }
    }
}

/// One robot's env rates (one thread).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvRates {
    /// The robot (as `codesign --robot` gets it).
    pub robot: String,
    /// Seconds per control step.
    pub step_s: f64,
    /// Seconds per reset onto a fresh fall.
    pub reset_s: f64,
}

/// The measured rates of a machine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    /// Per robot.
    pub env: Vec<EnvRates>,
    /// Seconds per CrossQ update on one thread.
    pub update_1_s: f64,
    /// Seconds per CrossQ update on `update_n_threads` threads.
    pub update_n_s: f64,
    /// The threads of `update_n_s` (this machine's cores).
    pub update_n_threads: usize,
    /// Seconds of acting per env step (one forward for 16 envs, divided by 16).
    pub act_s: f64,
    /// Cores of the machine.
    pub cores: usize,
    /// The vector env's throughput on `cores` threads over one thread (the
    /// first robot, 4 envs, random actions): what this machine's load
    /// leaves of its parallelism; 0 where not measured.
    #[serde(default)]
    pub env_speedup: f64,
    /// When measured (s since the epoch).
    pub measured: u64,
    /// The networks and minibatch the learner rates are for (rates files
    /// written before this field were measured at the default).
    #[serde(default)]
    pub learner: LearnerShape,
}

/// The counts of one co-design run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    /// Evaluation episodes (search, re-scoring, guard, selection, finals).
    pub episodes: f64,
    /// Control steps (evaluation at full length and finetuning).
    pub env_steps: f64,
    /// Resets onto fresh falls.
    pub resets: f64,
    /// Gradient updates of finetuning.
    pub updates: f64,
}

impl Counts {
    /// The counts of a run with settings `c` (see the module docs).
    pub fn of(c: &CodesignConfig) -> Self {
        let k = c.buffer_size as f64;
        let n_i = c.iterations as f64;
        let max_steps = c.env.max_steps().max(1) as f64;
        let searched = (c.total_evaluations() * c.eval_episodes) as f64
            + (k + 1.0) * c.select_episodes as f64
            + 4.0 * c.final_episodes as f64;
        let mut total = Self {
            episodes: searched,
            env_steps: 0.0,
            resets: 0.0,
            updates: 0.0,
        };
        // Each iteration's finetuning trains on the buffer (and ψ0's share)
        // and is guarded on the buffer and ψ0; the final one on ψN.
        total.add_finetunings(&c.finetune, n_i, k, k + 1.0, max_steps);
        if let Some(last) = &c.final_finetune {
            total.add_finetunings(last, 1.0, 1.0, 1.0, max_steps);
        }
        total.env_steps += total.episodes * max_steps;
        total.resets += total.episodes;
        total
    }

    /// Adds `times` finetunings with settings `ft` on `designs` designs
    /// (ψ0's share aside), guarded on `guarded` designs: their env steps
    /// and updates, and their checkpoint-scoring and guard episodes
    /// (episodes of `max_steps` control steps).
    fn add_finetunings(
        &mut self,
        ft: &FinetuneConfig,
        times: f64,
        designs: f64,
        guarded: f64,
        max_steps: f64,
    ) {
        if !ft.enabled {
            return;
        }
        let judged = designs + if ft.base_share > 0.0 { 1.0 } else { 0.0 };
        if ft.accept == Accept::IfBetter {
            self.episodes += times * 2.0 * guarded * ft.guard_episodes as f64;
        }
        let (steps, checkpoints, updates) = match ft.algorithm {
            FinetuneAlgorithm::Learner => (
                ft.steps,
                ft.keep_best_checkpoints().len(),
                ft.steps.saturating_sub(ft.learning_starts) as f64 * ft.updates_per_step,
            ),
            // A search's episodes are all physics and acting: no updates.
            FinetuneAlgorithm::Ars => {
                let plan = ft.ars_plan(max_steps as u64);
                (plan.steps(), plan.judged.len(), 0.0)
            }
        };
        self.episodes += times * (checkpoints * ft.keep_best_falls) as f64 * judged;
        let steps = times * steps as f64;
        self.env_steps += steps;
        self.resets += steps / max_steps;
        self.updates += times * updates;
    }
}

/// The estimate of one cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellEstimate {
    /// Its counts.
    pub counts: Counts,
    /// Cores it runs on.
    pub cores: usize,
    /// Seconds in the env (steps, acting, resets).
    pub env_s: f64,
    /// Seconds in the learner.
    pub learner_s: f64,
}

impl CellEstimate {
    /// Wall time (s).
    pub fn wall_s(&self) -> f64 {
        self.env_s + self.learner_s
    }
    /// Core-hours.
    pub fn core_hours(&self) -> f64 {
        self.wall_s() * self.cores as f64 / 3600.0
    }
}

impl Rates {
    /// Measures the rates: `robots`' env on one thread (about 1.5 s each,
    /// in this process) and the learner at `learner`'s networks through
    /// `exe bench learner` (about 10 s).
    pub fn measure(
        exe: &Path,
        robots: &[String],
        env: &FallRecoveryConfig,
        learner: &LearnerShape,
    ) -> anyhow::Result<Self> {
        let cores = crate::local::cores();
        let config = env;
        let env = robots
            .iter()
            .map(|r| measure_env(r, config))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let (update_1_s, update_n_s, act_s) = measure_learner(exe, cores, learner)?;
        let env_speedup = match robots.first() {
            Some(r) if cores > 1 => {
                let one = measure_vector(r, config, 1)?;
                let n = measure_vector(r, config, cores)?;
                n / one
            }
            _ => 0.0,
        };
        Ok(Self {
            env,
            update_1_s,
            update_n_s,
            update_n_threads: cores,
            act_s,
            cores,
            env_speedup,
            measured: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            learner: learner.clone(),
        })
    }

    /// The grid folder's `rates.json` when it covers the grid's robots and
    /// its π0's networks (and `rebench` is false), else measured now and
    /// written there.
    pub fn for_grid(folder: &GridFolder, exe: &Path, rebench: bool) -> anyhow::Result<Self> {
        let path = folder.root.join("rates.json");
        let robots = &folder.record.spec.robot_args;
        let cell = folder.cells().first().context("the grid has no cells")?;
        let config = folder.config_of(cell)?;
        let learner = LearnerShape::of_grid_policy(folder.record.spec.policy.as_deref())?;
        if !rebench
            && let Some(r) = robocraft_fsutil::read_text_limited(&path, RATES_FILE_LIMIT)
                .ok()
                .and_then(|t| serde_json::from_str::<Rates>(&t).ok())
            && robots.iter().all(|x| r.env.iter().any(|e| &e.robot == x))
            && r.learner == learner
        {
            return Ok(r);
        }
        let rates = Self::measure(exe, robots, &config.env, &learner)?;
        robocraft_fsutil::write_atomic(&path, serde_json::to_string_pretty(&rates)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(rates)
    }

    /// Seconds per update on `t` threads (Amdahl fitted to the two measurements).
    pub fn update_s(&self, t: usize) -> f64 {
        let t = t.clamp(1, LEARNER_MAX_THREADS) as f64;
        let (p, _) = self.learner_parallel_fraction();
        self.update_1_s * ((1.0 - p) + p / t)
    }

    /// The learner's parallel fraction p (Amdahl) and where it came from:
    /// fitted to the two measurements where they show a speed-up of at
    /// least 1.3 (speedup = 1 / ((1 − p) + p / n)), else
    /// [`QUIET_LEARNER_P`] (a loaded machine's second core is busy, and its
    /// measurement says nothing about more cores).
    pub fn learner_parallel_fraction(&self) -> (f64, &'static str) {
        let n = self.update_n_threads.max(1) as f64;
        let speedup = self.update_1_s / self.update_n_s;
        if n > 1.0 && speedup >= 1.3 {
            let p = ((1.0 - 1.0 / speedup) / (1.0 - 1.0 / n)).clamp(0.0, 1.0);
            (p, "fitted to the measurements")
        } else {
            (
                QUIET_LEARNER_P,
                "assumed: the measured threads gave no speed-up (a loaded machine)",
            )
        }
    }

    /// The estimate of a run with settings `c` on `cores` cores of this
    /// machine: the vector env's and the learner's speed-ups as measured
    /// here (what the machine's load leaves), where `cores` is within the
    /// measurements; the model's otherwise.
    pub fn estimate(&self, c: &CodesignConfig, cores: usize) -> CellEstimate {
        self.estimate_on(c, cores, true)
    }

    /// The estimate of a run with settings `c` on `cores` cores of a quiet
    /// node with this machine's per-core speed: S_env with
    /// [`ENV_THREAD_EFFICIENCY`], the learner by [`Self::update_s`].
    pub fn estimate_on_node(&self, c: &CodesignConfig, cores: usize) -> CellEstimate {
        self.estimate_on(c, cores, false)
    }

    /// [`Self::estimate_on_node`] with a learner that gains nothing from
    /// threads (every update at its one-thread cost): the bound that holds
    /// whatever the learner's parallel fraction on a node turns out to be.
    pub fn estimate_on_node_serial_learner(
        &self,
        c: &CodesignConfig,
        cores: usize,
    ) -> CellEstimate {
        let mut e = self.estimate_on(c, cores, false);
        e.learner_s = e.counts.updates * self.update_1_s;
        e
    }

    fn estimate_on(&self, c: &CodesignConfig, cores: usize, here: bool) -> CellEstimate {
        let counts = Counts::of(c);
        let env = self
            .env
            .iter()
            .find(|e| e.robot == c.robot)
            .or_else(|| self.env.first());
        let (step, reset) = env.map_or((7e-4, 0.05), |e| (e.step_s, e.reset_s));
        let t = cores.max(1);
        let par = t.min(c.envs.max(1));
        let measured_here = here && self.env_speedup > 0.0 && self.cores > 1 && par <= self.cores;
        let s_env = if measured_here {
            1.0 + (self.env_speedup - 1.0) * (par as f64 - 1.0) / (self.cores as f64 - 1.0)
        } else {
            1.0 + ENV_THREAD_EFFICIENCY * (par as f64 - 1.0)
        };
        let update = if here && t == self.update_n_threads {
            self.update_n_s
        } else if here && t == 1 {
            self.update_1_s
        } else {
            self.update_s(t)
        };
        let env_s =
            (counts.env_steps * (step + self.act_s) + counts.resets * reset) / s_env.max(0.5);
        let learner_s = counts.updates * update;
        CellEstimate {
            counts,
            cores: t,
            env_s,
            learner_s,
        }
    }

    /// A few lines on what was measured.
    pub fn describe(&self) -> String {
        let mut s = String::from("measured rates (one thread unless said):\n");
        for e in &self.env {
            s.push_str(&format!(
                "  {}: control step {:.0} µs, reset onto a fresh fall {:.1} ms\n",
                e.robot,
                e.step_s * 1e6,
                e.reset_s * 1e3
            ));
        }
        s.push_str(&format!(
            "  learner: CrossQ update ({:?}, batch {}) {:.1} ms on 1 thread, {:.1} ms on {}; acting {:.0} µs per env step\n",
            self.learner.hidden,
            self.learner.batch_size,
            self.update_1_s * 1e3,
            self.update_n_s * 1e3,
            self.update_n_threads,
            self.act_s * 1e6
        ));
        if self.env_speedup > 0.0 {
            s.push_str(&format!(
                "  vector env: {:.2}× the one-thread throughput on {} threads (this machine's estimates use it; a node's use 1 + {ENV_THREAD_EFFICIENCY} (t − 1))\n",
                self.env_speedup, self.cores
            ));
        }
        let (p, source) = self.learner_parallel_fraction();
        s.push_str(&format!(
            "  learner parallel fraction p = {p:.2} ({source}); {:.1} ms per update on 2 threads, {:.1} ms on 8 or more\n",
            self.update_s(2) * 1e3,
            self.update_s(8) * 1e3
        ));
        s
    }
}

fn measure_env(robot: &str, config: &FallRecoveryConfig) -> anyhow::Result<EnvRates> {
    let mut env = FallRecoveryEnv::from_names(&[robot], config.clone())
        .with_context(|| format!("cost model: loading robot {robot}"))?;
    // Random actions in the action box: a policy's get-up moves the robot
    // (more contacts than lying still), which costs more per step than zeros.
    let mut rng: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut action = [0f32; 5];
    let limit = 2.0 * std::f32::consts::PI;
    let (mut reset_t, mut resets, mut step_t, mut steps) = (0.0, 0usize, 0.0, 0usize);
    let t0 = Instant::now();
    let mut index = 0u64;
    while t0.elapsed().as_secs_f64() < 1.5 || resets < 2 {
        let o = FallResetOptions {
            fall: Some(FallId {
                seed: 0xC057,
                index,
            }),
            ..Default::default()
        };
        index += 1;
        let t = Instant::now();
        env.reset(None, Some(&o))?;
        reset_t += t.elapsed().as_secs_f64();
        resets += 1;
        let t = Instant::now();
        for _ in 0..config.max_steps().min(100) {
            for a in action.iter_mut() {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                *a = ((rng >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * limit;
            }
            let s = env.step(&action)?;
            steps += 1;
            if s.terminated || s.truncated {
                break;
            }
        }
        step_t += t.elapsed().as_secs_f64();
        if resets > 50 {
            break;
        }
    }
    Ok(EnvRates {
        robot: robot.into(),
        step_s: step_t / steps.max(1) as f64,
        reset_s: reset_t / resets as f64,
    })
}

/// (update on 1 thread, update on `cores`, acting per env step), from
/// `robocraft bench learner --no-candle` at `shape`'s networks.
fn measure_learner(
    exe: &Path,
    cores: usize,
    shape: &LearnerShape,
) -> anyhow::Result<(f64, f64, f64)> {
    let hidden: Vec<String> = shape.hidden.iter().map(usize::to_string).collect();
    let out = Command::new(exe)
        .args([
            "bench",
            "learner",
            "--no-candle",
            "--seconds",
            "1",
            "--threads",
        ])
        .arg(cores.to_string())
        .arg("--hidden")
        .arg(hidden.join(","))
        .arg("--batch-size")
        .arg(shape.batch_size.to_string())
        .output()
        .with_context(|| format!("cost model: running {} bench learner", exe.display()))?;
    if !out.status.success() {
        anyhow::bail!(
            "cost model: {} bench learner failed: {}",
            exe.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    parse_learner_bench(&String::from_utf8_lossy(&out.stdout))
}

/// Parses `bench learner`'s lines `CrossQ (fused): X updates/s`,
/// `CrossQ (fused, 1 thread): Y updates/s` and `acting, 16 envs in one
/// forward: Z us`.
pub fn parse_learner_bench(text: &str) -> anyhow::Result<(f64, f64, f64)> {
    let number_after = |prefix: &str| -> Option<f64> {
        text.lines()
            .map(str::trim)
            .find(|l| l.starts_with(prefix))
            .and_then(|l| l[prefix.len()..].split_whitespace().next())
            .and_then(|v| v.parse().ok())
    };
    let n = number_after("CrossQ (fused):");
    let one = number_after("CrossQ (fused, 1 thread):").or(n);
    let act = number_after("acting, 16 envs in one forward:");
    match (one, n) {
        (Some(one), Some(n)) if one > 0.0 && n > 0.0 => {
            Ok((1.0 / one, 1.0 / n, act.unwrap_or(250.0) * 1e-6 / 16.0))
        }
        _ => anyhow::bail!("cost model: no CrossQ rate in `bench learner`'s output:\n{text}"),
    }
}

/// `s` seconds for people: `42 s`, `6 min 53 s`, `3 h 05 min`, `4.2 days`.
pub fn human(s: f64) -> String {
    if s < 120.0 {
        format!("{s:.0} s")
    } else if s < 3600.0 {
        let r = s.round() as u64;
        format!("{} min {:02} s", r / 60, r % 60)
    } else if s < 3600.0 * 48.0 {
        let m = (s / 60.0).round() as u64;
        format!("{} h {:02} min", m / 60, m % 60)
    } else {
        format!("{:.1} days", s / 86400.0)
    }
}

/// The estimate of a whole grid, as text: per cell on its `threads`, the
/// total, and the grid's wall time on this machine (`cores / threads` at
/// once) and on a 16-core node (16 / threads tasks at once).
pub fn grid_estimate(folder: &GridFolder, rates: &Rates) -> anyhow::Result<String> {
    let threads = folder.record.spec.threads;
    let mut s = rates.describe();
    s.push_str(&format!(
        "estimate per cell on {threads} core(s) (env side an upper bound: every episode at full length):\n"
    ));
    let (mut total_wall, mut total_ch, mut max_wall) = (0.0, 0.0, 0.0f64);
    let (mut node_wall, mut node_ch, mut node_max) = (0.0, 0.0, 0.0f64);
    // A Slurm array with a node per task gives each cell a whole node.
    let mut array_max = 0.0f64;
    for cell in folder.cells() {
        let c = folder.config_of(cell)?;
        let e = rates.estimate(&c, threads);
        let e16 = rates.estimate_on_node(&c, 16);
        let serial = rates.estimate_on_node_serial_learner(&c, 16);
        s.push_str(&format!(
            "  {:<32} {:>9.0} episodes {:>11.0} env steps {:>9.0} updates  {:>14}  {:>8.2} core-h  (on 16 cores: {}; {} with a one-thread learner)\n",
            cell.name,
            e.counts.episodes,
            e.counts.env_steps,
            e.counts.updates,
            human(e.wall_s()),
            e.core_hours(),
            human(e16.wall_s()),
            human(serial.wall_s())
        ));
        total_wall += e.wall_s();
        total_ch += e.core_hours();
        max_wall = max_wall.max(e.wall_s());
        array_max = array_max.max(e16.wall_s());
        let en = rates.estimate_on_node(&c, threads);
        node_wall += en.wall_s();
        node_ch += en.core_hours();
        node_max = node_max.max(en.wall_s());
    }
    // Calibration: finished cells' measured wall time against their estimate.
    let mut ratios = Vec::new();
    for cell in folder.cells() {
        let dir = folder.cell_dir(cell);
        if let (Ok(mut r), Ok(c)) = (
            robocraft_codesign::report::load_results(std::slice::from_ref(&dir)),
            folder.config_of(cell),
        ) && let Some(r) = r.pop()
        {
            let e = rates.estimate(&c, c.threads);
            if e.wall_s() > 0.0 {
                ratios.push((cell.name.clone(), r.wall_seconds, e.wall_s()));
            }
        }
    }
    if !ratios.is_empty() {
        let mut q: Vec<f64> = ratios.iter().map(|(_, m, e)| m / e).collect();
        q.sort_by(f64::total_cmp);
        let median = q[q.len() / 2];
        for (name, m, e) in &ratios {
            s.push_str(&format!(
                "measured: {name} took {} against an estimate of {} ({:+.0} %)
",
                human(*m),
                human(*e),
                100.0 * (e - m) / m
            ));
        }
        s.push_str(&format!(
            "calibration: finished cells took {median:.2}× their estimate (median of {}); \
             scaled by it, the grid's remaining cells would take {}\n",
            q.len(),
            human(
                median * total_wall * unfinished_share(folder)
                    / (rates.cores / threads).max(1) as f64
            )
        ));
    }
    let n = folder.cells().len();
    let here = (rates.cores / threads).max(1);
    let node = (16 / threads).max(1);
    s.push_str(&format!(
        "grid: {n} cells; on this machine: {:.1} core-hours, {} ({} cores, {here} at once); \
         on quiet nodes with this machine's per-core speed: {:.1} core-hours, {} on one 16-core node \
         ({node} tasks of {threads} cores at once), {} as a Slurm array with a 16-core node per task (the longest cell on 16 cores)\n",
        total_ch,
        human((total_wall / here as f64).max(max_wall)),
        rates.cores,
        node_ch,
        human((node_wall / node as f64).max(node_max)),
        human(array_max)
    ));
    Ok(s)
}

/// The share of the grid's cells not finished yet.
fn unfinished_share(folder: &GridFolder) -> f64 {
    let n = folder.cells().len().max(1);
    let left = folder
        .cells()
        .iter()
        .filter(|c| !folder.cell_dir(c).join("result.json").is_file())
        .count();
    left as f64 / n as f64
}

/// Control steps per second of a vector env of 4 envs of `robot` on `threads` threads (random actions, about 0.7 s).
fn measure_vector(robot: &str, config: &FallRecoveryConfig, threads: usize) -> anyhow::Result<f64> {
    let n = 4;
    let pool = robocraft_env::robots::compile_pool(&[robot])?;
    let mut venv = VectorEnv::fall_recovery(&pool, config, n, threads)?;
    venv.reset(Some(0))?;
    let mut rng: u64 = 0x2545_F491_4F6C_DD1D;
    let limit = 2.0 * std::f32::consts::PI;
    let mut actions = vec![0f32; 5 * n];
    let mut step = |venv: &mut VectorEnv<FallRecoveryEnv>| {
        for a in actions.iter_mut() {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            *a = ((rng >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * limit;
        }
        venv.step(&actions).map(|_| ())
    };
    for _ in 0..10 {
        step(&mut venv)?;
    }
    let t = Instant::now();
    let mut steps = 0usize;
    while t.elapsed().as_secs_f64() < 0.7 {
        step(&mut venv)?;
        steps += n;
    }
    Ok(steps as f64 / t.elapsed().as_secs_f64())
}
