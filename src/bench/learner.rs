//! `robocraft bench learner`: gradient updates per second of the learners
//! at the paper's sizes, against the matrix-multiply rate of the same
//! machine, and the cost of acting, all measured in one run.
//!
//! Figures: CrossQ (fused learner) with the requested threads and with one;
//! SAC (fused); CrossQ on the candle backend (`algorithm/candle/`,
//! on `candle_device`), the same update from the same weights; the
//! `gemm` rate on a 512³ product; the floating-point work of one CrossQ
//! update and hence the rate the matrix products alone would allow; the
//! time of one batched deterministic forward for 16 envs. Each learner
//! figure is the median of five rounds, the rounds of the different
//! learners interleaved so that a noisy machine hits them alike.
//!
//! The target compares CrossQ with the probe round by round, each side by
//! its fastest fifth: of the probe's twenty 20 ms rounds, and of the
//! update round's policy-delay cycles. On a shared machine other tenants
//! only ever add time, so both figures then estimate the quiet machine.
//! The whole-round ratio is printed beside it.
//!
//! Then a profile of the CrossQ update ([`robocraft_agents::nn::profile`]), from the fastest
//! fifth of twenty policy-delay cycles of updates: each product shape's
//! calls, wall time and rate inside the update against the same product
//! timed alone, the share of the cores' time spent in products, the limit
//! the products would set at their own shapes' rates (the 512³ limit
//! flatters thin and 256-row products); and each step of the update (next
//! actions, critics forward, critics backward and Adam, the actor's steps)
//! with its share of the update's time and the rate at which it turns its
//! products' work over, element-wise passes and idle threads included,
//! against the probe's.
//!
//! candle 0.11 runs its element-wise kernels on a thread pool that
//! spin-waits for its workers; on a busy two-core machine that costs it a
//! factor of about eight, so `robocraft` sets `CANDLE_NUM_THREADS=1` where
//! the environment leaves it unset
//! ([`robocraft_agents::algorithm::default_candle_threads`]; the figure prints it).

use std::fmt;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robocraft_agents::nn::profile::{self, Shape};
use robocraft_agents::nn::resolve_threads;
use robocraft_agents::{
    Agent, AgentConfig, AgentError, Algorithm, Backend, Batch, DeviceKind, PolicyHandle,
    ReplayBuffer, Result,
};
use serde::{Deserialize, Serialize};

use super::figures::{
    Target, fastest_fifth_mean, median, median_and_range, time_updates, write_targets,
};

/// What to measure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchOptions {
    /// Threads of the learner (0: every core).
    pub threads: usize,
    /// Seconds per learner per round.
    pub seconds: f64,
    /// Also time the candle backend (slower on a CPU).
    pub candle: bool,
    /// The candle backend's device.
    pub candle_device: DeviceKind,
    /// Hidden layers of actor and critics.
    pub hidden: Vec<usize>,
    /// Minibatch size.
    pub batch_size: usize,
    /// Observation width (the fall-recovery task's 27).
    pub obs_dim: usize,
    /// Action width (5).
    pub act_dim: usize,
    /// Envs of the acting measurement.
    pub act_rows: usize,
}

impl Default for BenchOptions {
    /// The paper's networks and the measurement: [512, 512, 256], batch 256, 16 envs.
    fn default() -> Self {
        Self {
            threads: 0,
            seconds: 3.0,
            candle: true,
            candle_device: DeviceKind::Cpu,
            hidden: vec![512, 512, 256],
            batch_size: 256,
            obs_dim: 27,
            act_dim: 5,
            act_rows: 16,
        }
    }
}

/// The figures (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnerBench {
    /// The options measured.
    pub options: BenchOptions,
    /// Threads used.
    pub threads: usize,
    /// `gemm` rate on 512×512×512 with `threads` threads (GFLOP/s).
    pub matmul_gflops: f64,
    /// The same on one thread.
    pub matmul_gflops_1t: f64,
    /// Floating-point operations of one CrossQ update (policy delay included).
    pub crossq_gflop_per_update: f64,
    /// Updates per second the matrix products alone would allow at `matmul_gflops`.
    pub crossq_matmul_limit: f64,
    /// CrossQ updates per second over the matmul limit measured in the same
    /// round (the probe runs right after each round's updates), one per
    /// round: on a shared machine the cores' speed moves from minute to
    /// minute, so only figures a moment apart compare.
    pub crossq_limit_shares: Vec<f64>,
    /// The same with each round's rate over its fastest fifth of
    /// policy-delay cycles, against the probe's fastest fifth of its rounds:
    /// both sides of the ratio leave out the moments other tenants slowed
    /// them. The target is judged on these.
    pub crossq_fast_limit_shares: Vec<f64>,
    /// CrossQ updates per second (fused learner, `threads` threads).
    pub crossq_updates_per_s: f64,
    /// CrossQ updates per second on one thread.
    pub crossq_updates_per_s_1t: f64,
    /// SAC updates per second (fused learner).
    pub sac_updates_per_s: f64,
    /// CrossQ updates per second in candle ops (when measured).
    pub candle_crossq_updates_per_s: Option<f64>,
    /// `CANDLE_NUM_THREADS` in effect (candle's element-wise thread pool
    /// spin-waits, which costs dearly on a busy two-core machine; `1` avoids it).
    pub candle_num_threads: Option<String>,
    /// One deterministic batched forward for `act_rows` envs (µs).
    pub act_us: f64,
    /// One stochastic batched forward for `act_rows` envs (µs).
    pub act_stochastic_us: f64,
    /// The matrix products of CrossQ updates on `threads` threads, timed
    /// inside the updates, slowest first.
    pub products: Vec<ProductFigure>,
    /// Wall time of one profiled update (s).
    pub profiled_update_s: f64,
    /// The steps of the profiled updates, in the order they run.
    #[serde(default)]
    pub phases: Vec<PhaseFigure>,
}

/// One step of a CrossQ update (`nn::profile::Phase`), timed inside the
/// profiled updates, with the work of the matrix products made in it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseFigure {
    /// What the step is, e.g. `critics backward + Adam`.
    pub phase: String,
    /// Its wall time per update (ms), policy-delay steps averaged over the
    /// updates.
    pub ms_per_update: f64,
    /// The floating-point work of its products per update (GFLOP).
    pub gflop_per_update: f64,
}

impl PhaseFigure {
    /// The step's rate over its wall time, element-wise work and idle
    /// threads included (GFLOP/s).
    pub fn gflops(&self) -> f64 {
        self.gflop_per_update / (self.ms_per_update / 1e3)
    }
}

/// One kind of matrix product of a CrossQ update, timed inside the update
/// and alone (same shape, layout and threads, nothing else running).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProductFigure {
    /// `m×n×k, op(a)·op(b)`, e.g. `512x512x256 N·T` (`+=` when it accumulates).
    pub shape: String,
    /// The threads `gemm` was given (1 for products run side by side).
    pub threads: usize,
    /// Floating-point operations of one product.
    pub flop: f64,
    /// Products of this shape per update.
    pub calls_per_update: f64,
    /// Their wall time per update (ms).
    pub ms_per_update: f64,
    /// Their rate inside the update (GFLOP/s).
    pub gflops_in_update: f64,
    /// The same product's rate alone (GFLOP/s).
    pub gflops_alone: f64,
    /// Its rate, per product, with a copy of it running on each of two
    /// threads at once, as the two critics' products run (one-thread
    /// products only).
    pub gflops_pair: Option<f64>,
}

impl LearnerBench {
    /// Floating-point work of one update as the profiled products add it up.
    pub fn profiled_gflop_per_update(&self) -> f64 {
        self.products
            .iter()
            .map(|p| p.calls_per_update * p.flop)
            .sum::<f64>()
            / 1e9
    }

    /// Core-seconds of the products per update (each product's wall time
    /// times the threads it was given).
    fn product_core_s(&self) -> f64 {
        self.products
            .iter()
            .map(|p| p.ms_per_update / 1e3 * p.threads as f64)
            .sum()
    }

    /// Share of the cores' time in an update spent inside matrix products.
    pub fn product_core_share(&self) -> f64 {
        self.product_core_s() / (self.profiled_update_s * self.threads as f64)
    }

    /// Updates per second the products would allow if each ran at its rate
    /// alone and the cores were never idle: the roof at the update's own
    /// shapes, where the printed matmul limit assumes the 512³ rate.
    pub fn shape_limit(&self) -> f64 {
        let core_s: f64 = self
            .products
            .iter()
            .map(|p| p.calls_per_update * p.flop / (p.gflops_alone * 1e9) * p.threads as f64)
            .sum();
        self.threads as f64 / core_s
    }
}

fn gemm_rate(threads: usize) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    let square = Shape::square(512, threads);
    pool.install(|| product_rate(&square, 20e-3, PROBE_ROUNDS))
}

fn agent(algorithm: Algorithm, opts: &BenchOptions, threads: usize) -> Result<Agent> {
    let mut cfg = AgentConfig::for_algorithm(algorithm);
    cfg.actor_hidden = opts.hidden.clone();
    cfg.critic_hidden = opts.hidden.clone();
    cfg.batch_size = opts.batch_size;
    cfg.threads = threads;
    Agent::new(
        cfg,
        opts.obs_dim,
        vec![-1.0; opts.act_dim],
        vec![1.0; opts.act_dim],
    )
}

impl BenchOptions {
    /// Checks every option's range; the error names the first one outside.
    pub fn validate(&self) -> Result<()> {
        if !(self.seconds.is_finite() && self.seconds > 0.0) {
            return Err(AgentError::setting(
                "bench.seconds",
                self.seconds,
                "must be a positive, finite number of seconds",
            ));
        }
        AgentError::require_layer_widths(&[("bench.hidden".into(), &self.hidden)])?;
        AgentError::require_counts(&[
            ("bench.batch_size", self.batch_size as u64),
            ("bench.obs_dim", self.obs_dim as u64),
            ("bench.act_dim", self.act_dim as u64),
            ("bench.act_rows", self.act_rows as u64),
        ])
    }
}

/// Measures the figures of `robocraft bench learner`.
pub fn learner_bench(opts: &BenchOptions) -> Result<LearnerBench> {
    opts.validate()?;
    let threads = resolve_threads(opts.threads);
    let (o, a, bsz) = (opts.obs_dim, opts.act_dim, opts.batch_size);
    let buf = ReplayBuffer::uniform_noise(20_000, (o, a), 0.01, 0)?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut crossq = agent(Algorithm::CrossQ, opts, threads)?;
    let mut crossq_1t = agent(Algorithm::CrossQ, opts, 1)?;
    let mut sac = agent(Algorithm::Sac, opts, threads)?;
    let mut candle = if opts.candle {
        let mut cfg = crossq.config().clone();
        cfg.backend = Backend::Candle;
        cfg.device = opts.candle_device;
        Some(Agent::new(
            cfg,
            opts.obs_dim,
            vec![-1.0; opts.act_dim],
            vec![1.0; opts.act_dim],
        )?)
    } else {
        None
    };
    // Warm-up: buffers allocated, caches and branch predictors primed.
    let mut b = Batch::default();
    for _ in 0..3 {
        buf.sample(bsz, &mut rng, &mut b);
        crossq.update(&b)?;
        crossq_1t.update(&b)?;
        sac.update(&b)?;
        if let Some(c) = candle.as_mut() {
            c.update(&b)?;
        }
    }
    // Work of one CrossQ update: the critics' joint pass (2B rows, forward and
    // two backward products per layer), the next actions (B rows forward),
    // and every `policy_delay` updates the actor step (actor forward and
    // backward, critics' eval forward and input backward, B rows).
    let macs_c = crossq.critics()[0].macs_per_row() as f64;
    let macs_a = crossq.actor().macs_per_row() as f64;
    let b = bsz as f64;
    let delay = crossq.config().policy_delay() as f64;
    let macs = 2.0 * 3.0 * 2.0 * b * macs_c
        + b * macs_a
        + (3.0 * b * macs_a + 2.0 * 2.0 * b * macs_c) / delay;
    let gflop = 2.0 * macs / 1e9;
    let (mut cq, mut cq1, mut sc, mut cd) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut probes, mut shares, mut fast_shares) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..LEARNER_ROUNDS {
        let rate = time_updates(
            &mut |b| crossq.update(b).map(|_| ()),
            &buf,
            bsz,
            opts.seconds,
            &mut rng,
        )?;
        let probe = gemm_rate(threads);
        cq.push(rate.mean);
        probes.push(probe);
        shares.push(rate.mean * gflop / probe);
        fast_shares.push(rate.fast * gflop / probe);
        cq1.push(
            time_updates(
                &mut |b| crossq_1t.update(b).map(|_| ()),
                &buf,
                bsz,
                opts.seconds,
                &mut rng,
            )?
            .mean,
        );
        sc.push(
            time_updates(
                &mut |b| sac.update(b).map(|_| ()),
                &buf,
                bsz,
                opts.seconds,
                &mut rng,
            )?
            .mean,
        );
        if let Some(c) = candle.as_mut() {
            cd.push(
                time_updates(
                    &mut |b| c.update(b).map(|_| ()),
                    &buf,
                    bsz,
                    opts.seconds,
                    &mut rng,
                )?
                .mean,
            );
        }
    }

    let matmul_gflops = median(probes);
    let matmul_gflops_1t = gemm_rate(1);

    let (products, phases, profiled_update_s) =
        profile_products(&mut crossq, &buf, bsz, threads, &mut rng)?;

    let policy = PolicyHandle::from_agent(&crossq, 0);
    let obs: Vec<f32> = (0..opts.act_rows * o)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let time_act = |deterministic: bool| -> Result<f64> {
        for _ in 0..20 {
            policy.actions(&obs, opts.act_rows, deterministic)?;
        }
        let mut samples = Vec::new();
        for _ in 0..7 {
            let t = Instant::now();
            for _ in 0..200 {
                policy.actions(&obs, opts.act_rows, deterministic)?;
            }
            samples.push(t.elapsed().as_secs_f64() / 200.0 * 1e6);
        }
        Ok(median(samples))
    };
    Ok(LearnerBench {
        options: opts.clone(),
        threads,
        matmul_gflops,
        matmul_gflops_1t,
        crossq_gflop_per_update: gflop,
        crossq_matmul_limit: matmul_gflops / gflop,
        crossq_limit_shares: shares,
        crossq_fast_limit_shares: fast_shares,
        crossq_updates_per_s: median(cq),
        crossq_updates_per_s_1t: median(cq1),
        sac_updates_per_s: median(sc),
        candle_crossq_updates_per_s: (!cd.is_empty()).then(|| median(cd)),
        candle_num_threads: std::env::var("CANDLE_NUM_THREADS").ok(),
        act_us: time_act(true)?,
        act_stochastic_us: time_act(false)?,
        products,
        profiled_update_s,
        phases,
    })
}

/// Policy-delay cycles of updates profiled; the fastest fifth of them count.
const PROFILED_CYCLES: usize = 20;

/// Times every matrix product and every step of [`PROFILED_CYCLES`]
/// policy-delay cycles of updates, then each product's shape alone. The
/// figures are those of the fastest fifth of the cycles, the estimator of
/// the target, so that the table explains the figure the target judges:
/// the products slowest first, the steps in the order they run, and one
/// update's wall time.
fn profile_products(
    agent: &mut Agent,
    buf: &ReplayBuffer,
    batch: usize,
    threads: usize,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<ProductFigure>, Vec<PhaseFigure>, f64)> {
    let delay = agent.config().policy_delay() as usize;
    let mut b = Batch::default();
    let mut cycles = Vec::with_capacity(PROFILED_CYCLES);
    for _ in 0..PROFILED_CYCLES {
        let (wall, recording) = profile::recording(|| -> Result<f64> {
            let t = Instant::now();
            for _ in 0..delay {
                buf.sample(batch, rng, &mut b);
                agent.update(&b)?;
            }
            Ok(t.elapsed().as_secs_f64())
        });
        cycles.push((wall?, recording));
    }
    cycles.sort_by(|x, y| x.0.total_cmp(&y.0));
    let kept = (cycles.len() / 5).max(1);
    let mut recording = profile::Recording::default();
    let mut wall = 0.0;
    for (w, r) in cycles.into_iter().take(kept) {
        wall += w;
        recording.add(&r);
    }
    let updates = kept * delay;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    let u = updates as f64;
    let phases = recording
        .phases
        .iter()
        .map(|(phase, tally)| PhaseFigure {
            phase: phase.label().into(),
            ms_per_update: tally.seconds / u * 1e3,
            gflop_per_update: tally.flop / u / 1e9,
        })
        .collect();
    let mut figures: Vec<ProductFigure> = recording
        .products
        .iter()
        .map(|(shape, tally)| ProductFigure {
            shape: format!(
                "{}x{}x{} {:?}·{:?}{}",
                shape.m,
                shape.n,
                shape.k,
                shape.a_op,
                shape.b_op,
                if shape.accumulate { " +=" } else { "" }
            ),
            threads: shape.threads,
            flop: shape.flop(),
            calls_per_update: tally.calls as f64 / u,
            ms_per_update: tally.seconds / u * 1e3,
            gflops_in_update: tally.calls as f64 * shape.flop() / tally.seconds / 1e9,
            gflops_alone: pool.install(|| product_rate(shape, 5e-3, 5)),
            gflops_pair: (shape.threads == 1 && threads > 1).then(|| {
                let (a, b) = pool.install(|| {
                    rayon::join(
                        || product_rate(shape, 5e-3, 5),
                        || product_rate(shape, 5e-3, 5),
                    )
                });
                0.5 * (a + b)
            }),
        })
        .collect();
    figures.sort_by(|a, b| b.ms_per_update.total_cmp(&a.ms_per_update));
    Ok((figures, phases, wall / u))
}

/// Timed rounds of the 512³ probe; its rate is that of their fastest fifth.
const PROBE_ROUNDS: usize = 20;

/// `gemm`'s rate (GFLOP/s) on one product of `shape` in the current rayon
/// pool: three products to warm up, then `rounds` timed rounds of about
/// `round_s` seconds each, of which the fastest fifth count (the fastest
/// one of five).
fn product_rate(shape: &Shape, round_s: f64, rounds: usize) -> f64 {
    let (m, n, k) = (shape.m, shape.n, shape.k);
    let a = vec![0.5f32; m * k];
    let b = vec![0.25f32; k * n];
    let mut c = vec![0f32; m * n];
    let mut run = || shape.multiply(&a, &b, &mut c);
    for _ in 0..3 {
        run();
    }
    let t = Instant::now();
    run();
    let reps = (round_s / t.elapsed().as_secs_f64().max(1e-7)).clamp(1.0, 2000.0) as usize;
    let per_product: Vec<f64> = (0..rounds.max(1))
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                run();
            }
            t.elapsed().as_secs_f64() / reps as f64
        })
        .collect();
    shape.flop() / fastest_fifth_mean(per_product) / 1e9
}

/// Rounds of each learner measurement; medians count.
const LEARNER_ROUNDS: usize = 5;

/// CrossQ's updates must reach this share of the matrix-multiply limit (2 threads, quiet machine).
pub const MATMUL_SHARE_TARGET: f64 = 0.85;

impl LearnerBench {
    /// The stated targets and the figures measured for them.
    pub fn targets(&self) -> Vec<Target> {
        vec![Target::at_least(
            "CrossQ updates / matmul limit (fastest fifth)",
            median(self.crossq_fast_limit_shares.clone()),
            MATMUL_SHARE_TARGET,
        )]
    }

    /// The table of an update's steps: where its time goes, and how fast
    /// each step turns its products' work over against the 512³ probe.
    fn write_phases(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let total_ms = self.profiled_update_s * 1e3;
        writeln!(
            f,
            "  steps of one CrossQ update (the same cycles; a step's rate is its products' work over its wall time, against the probe's {:.1} GFLOP/s):",
            self.matmul_gflops
        )?;
        writeln!(
            f,
            "    {:<30} {:>8} {:>7} {:>7} {:>9} {:>9}",
            "step", "ms", "share", "GFLOP", "GFLOP/s", "of probe"
        )?;
        for p in &self.phases {
            writeln!(
                f,
                "    {:<30} {:>8.2} {:>6.1}% {:>7.3} {:>9.1} {:>8.0}%",
                p.phase,
                p.ms_per_update,
                100.0 * p.ms_per_update / total_ms,
                p.gflop_per_update,
                p.gflops(),
                100.0 * p.gflops() / self.matmul_gflops
            )?;
        }
        let rest = total_ms - self.phases.iter().map(|p| p.ms_per_update).sum::<f64>();
        writeln!(
            f,
            "    {:<30} {:>8.2} {:>6.1}%",
            "the rest (targets, losses)",
            rest,
            100.0 * rest / total_ms
        )
    }
}

impl fmt::Display for LearnerBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = &self.options;
        writeln!(
            f,
            "learner benchmark: actor and critics {:?}, batch {}, obs {}, actions {}, {} thread(s)",
            o.hidden, o.batch_size, o.obs_dim, o.act_dim, self.threads
        )?;
        writeln!(
            f,
            "  matmul (gemm, 512x512x512):    {:7.1} GFLOP/s ({} threads), {:.1} GFLOP/s (1 thread)",
            self.matmul_gflops, self.threads, self.matmul_gflops_1t
        )?;
        writeln!(
            f,
            "  CrossQ update work:            {:7.2} GFLOP -> matmul limit {:.1} updates/s",
            self.crossq_gflop_per_update, self.crossq_matmul_limit
        )?;
        writeln!(
            f,
            "  CrossQ (fused):                {:7.1} updates/s ({:.1} ms; {:.0} % of the matmul limit)",
            self.crossq_updates_per_s,
            1e3 / self.crossq_updates_per_s,
            100.0 * self.crossq_updates_per_s / self.crossq_matmul_limit
        )?;
        for (shares, what) in [
            (&self.crossq_limit_shares, "whole rounds"),
            (
                &self.crossq_fast_limit_shares,
                "fastest fifth of each round",
            ),
        ] {
            if !shares.is_empty() {
                let (mid, lo, hi) = median_and_range(shares);
                writeln!(
                    f,
                    "    of the limit measured in the same round, {what}: median {:.0} % ({:.0}-{:.0} % over {} rounds)",
                    100.0 * mid,
                    100.0 * lo,
                    100.0 * hi,
                    shares.len()
                )?;
            }
        }
        writeln!(
            f,
            "  CrossQ (fused, 1 thread):      {:7.1} updates/s",
            self.crossq_updates_per_s_1t
        )?;
        writeln!(
            f,
            "  SAC (fused):                   {:7.1} updates/s",
            self.sac_updates_per_s
        )?;
        if let Some(c) = self.candle_crossq_updates_per_s {
            writeln!(
                f,
                "  CrossQ (candle backend, {}):   {:7.1} updates/s (fused/candle = {:.2}; CANDLE_NUM_THREADS={})",
                self.options.candle_device,
                c,
                self.crossq_updates_per_s / c,
                self.candle_num_threads.as_deref().unwrap_or("unset")
            )?;
        }
        writeln!(
            f,
            "  acting, {} envs in one forward: {:.1} us deterministic, {:.1} us sampled",
            o.act_rows, self.act_us, self.act_stochastic_us
        )?;
        if !self.products.is_empty() {
            writeln!(
                f,
                "  products of one CrossQ update (the fastest fifth of {PROFILED_CYCLES} policy-delay cycles: {:.1} ms; {:.2} GFLOP, the formula {:.2}):",
                self.profiled_update_s * 1e3,
                self.profiled_gflop_per_update(),
                self.crossq_gflop_per_update
            )?;
            writeln!(
                f,
                "    {:<24} {:>3} {:>6} {:>8} {:>10} {:>10} {:>10}",
                "m x n x k, ops", "thr", "calls", "ms", "GFLOP/s", "alone", "2 at once"
            )?;
            for p in &self.products {
                let pair = p.gflops_pair.map_or("-".into(), |g| format!("{g:.1}"));
                writeln!(
                    f,
                    "    {:<24} {:>3} {:>6.2} {:>8.2} {:>10.1} {:>10.1} {:>10}",
                    p.shape,
                    p.threads,
                    p.calls_per_update,
                    p.ms_per_update,
                    p.gflops_in_update,
                    p.gflops_alone,
                    pair
                )?;
            }
            writeln!(
                f,
                "  cores' time in products: {:.0} %; products at their own shapes' rate: limit {:.1} updates/s ({:.0} % reached)",
                100.0 * self.product_core_share(),
                self.shape_limit(),
                100.0 * self.crossq_updates_per_s / self.shape_limit()
            )?;
        }
        if !self.phases.is_empty() {
            self.write_phases(f)?;
        }
        write_targets(f, &self.targets())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_options_are_refused_by_name() {
        for (opts, name) in [
            (
                BenchOptions {
                    seconds: 0.0,
                    ..Default::default()
                },
                "bench.seconds",
            ),
            (
                BenchOptions {
                    seconds: f64::NAN,
                    ..Default::default()
                },
                "bench.seconds",
            ),
            (
                BenchOptions {
                    batch_size: 0,
                    ..Default::default()
                },
                "bench.batch_size",
            ),
        ] {
            let Err(err) = learner_bench(&opts) else {
                panic!("{name} out of range was accepted")
            };
            let err = err.to_string();
            assert!(err.contains(name), "{err}");
        }
        assert!(BenchOptions::default().validate().is_ok());
    }

    // The profile of an update, on small networks: the steps it times must
    // account for every matrix product the update makes, and for nearly all
    // of its wall time.
    #[test]
    fn the_update_steps_account_for_its_products_and_its_time() {
        let opts = BenchOptions {
            threads: 2,
            seconds: 0.05,
            candle: false,
            candle_device: DeviceKind::Cpu,
            hidden: vec![64, 64],
            batch_size: 32,
            obs_dim: 7,
            act_dim: 2,
            act_rows: 4,
        };
        let bench = learner_bench(&opts).unwrap();
        let steps: Vec<&str> = bench.phases.iter().map(|p| p.phase.as_str()).collect();
        assert_eq!(
            steps,
            [
                "next actions (actor, eval)",
                "critics forward (train)",
                "critics backward + Adam",
                "actor forward (train)",
                "critics forward (eval)",
                "critics backward to actions",
                "actor backward + Adam",
            ],
            "every step of a CrossQ update, in the order it runs"
        );
        // Every product runs inside a step: the steps' work is the products'.
        let in_steps: f64 = bench.phases.iter().map(|p| p.gflop_per_update).sum();
        let products = bench.profiled_gflop_per_update();
        assert!(
            (in_steps - products).abs() <= 1e-9 * products.max(1e-12) + 1e-15,
            "steps {in_steps} GFLOP, products {products} GFLOP per update"
        );
        assert!(products > 0.0);
        // The steps run one after another inside the update.
        let steps_ms: f64 = bench.phases.iter().map(|p| p.ms_per_update).sum();
        let update_ms = bench.profiled_update_s * 1e3;
        assert!(
            steps_ms <= update_ms && steps_ms >= 0.5 * update_ms,
            "steps {steps_ms} ms of a {update_ms} ms update"
        );
        assert!(bench.phases.iter().all(|p| p.ms_per_update > 0.0));
        assert!(bench.to_string().contains("critics backward + Adam"));
    }
}
