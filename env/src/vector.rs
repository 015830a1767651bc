//! A vector env: N envs stepped on worker threads, so one batched policy
//! call serves all of them.
//!
//! Worker threads share the envs and take them one at a time from a shared
//! counter (crossbeam channels carry the jobs), so a thread that drew cheap
//! steps (few contacts) goes on with the next env instead of waiting: the
//! cost of a step varies a lot between a robot lying still and one in a
//! tangle. A synchronous call ([`VectorEnv::step`], resets) also puts the
//! calling thread to work as the last of the `threads`: it would only wait
//! otherwise, and one thread fewer to wake shortens the hand-off (with one
//! thread, nothing is handed off at all). [`VectorEnv::step_async`] hands
//! the step to all the worker threads, so that the caller is free.
//! [`VectorEnv::step_in_pool`] instead steps the envs as tasks of the
//! caller's rayon pool, so that a learner busy on that pool and the envs
//! share its threads by work stealing rather than compete for the cores.
//! Which thread steps an env does not change its results: every env has
//! its own state and generator. Observations and actions are flat
//! row-major buffers (`n_envs × dim`). With auto-reset on (the default), an
//! env whose episode ended is reset at once: its row holds the first
//! observation of the next episode, and its info keeps the final observation
//! and info of the finished one ([`AutoReset::SameStep`]). With
//! [`AutoReset::NextStep`] (Gymnasium 1.x's default, EnvPool's), the step
//! that ends an episode returns its last observation, and the env's next
//! step ignores its action and resets it instead: its row holds the first
//! observation of the next episode, with reward 0, both flags false and the
//! reset's info. With auto-reset off, a finished env sits out the following
//! steps (`active` is false) until [`VectorEnv::reset_envs`] restarts it.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam::channel::{Receiver, Sender, unbounded};

use crate::core::{Env, Info};
use crate::error::{EnvError, Result};
use crate::space::BoxSpace;

/// The number of worker threads to use: `requested`, or, when it is 0,
/// `RAYON_NUM_THREADS` if set to a positive number, else the available
/// cores.
pub fn resolve_threads(requested: usize) -> usize {
    if requested > 0 {
        return requested;
    }
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// What one vector step returns.
#[derive(Clone, Debug, Default)]
pub struct VectorStep {
    /// Observations, `n_envs × obs_dim`.
    pub obs: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f64>,
    /// Terminated flags.
    pub terminated: Vec<bool>,
    /// Truncated flags.
    pub truncated: Vec<bool>,
    /// Infos (with `final_observation` where auto-reset happened).
    pub infos: Vec<Info>,
    /// Whether each env took part in this step (always true with auto-reset).
    pub active: Vec<bool>,
}

/// What a vector env does with an env whose episode ended (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AutoReset {
    /// Reset it in the step that ended the episode; the info keeps the
    /// final observation and info.
    #[default]
    SameStep,
    /// Reset it in its next step, whose action is ignored.
    NextStep,
    /// Leave it finished (inactive) until it is reset explicitly.
    Off,
}

/// A reset request for one env: its index, seed and options.
pub type ResetRequest<O> = (usize, Option<u64>, Option<O>);

type EnvFn<E> = dyn Fn(usize, &mut E) -> Result<()> + Send + Sync;

/// One env and whether its episode has ended (auto-reset off).
struct Slot<E> {
    env: E,
    finished: bool,
}

/// What a job leaves for one env (or one reset request).
enum Output {
    Step {
        obs: Vec<f32>,
        reward: f64,
        terminated: bool,
        truncated: bool,
        info: Info,
        active: bool,
    },
    Reset {
        index: usize,
        obs: Vec<f32>,
        info: Info,
    },
    Done,
}

/// A unit of work shared by all workers: items `0..len` are taken from `next`.
struct Job<E: Env> {
    kind: JobKind<E>,
    len: usize,
    /// How many worker threads it was handed to.
    helpers: usize,
    next: AtomicUsize,
    out: Vec<Mutex<Option<Result<Output>>>>,
    /// When the job was handed out, and when each worker found nothing
    /// left to take (ns after `sent`): the hand-off and the step's tail.
    sent: Instant,
    ends: Vec<AtomicU64>,
}

enum JobKind<E: Env> {
    Step {
        actions: Vec<f32>,
        act_dim: usize,
        auto_reset: AutoReset,
    },
    Reset(Vec<Mutex<Option<ResetRequest<E::Options>>>>),
    Call(Arc<EnvFn<E>>),
}

struct Shared<E> {
    slots: Vec<Mutex<Slot<E>>>,
    /// Per worker, the nanoseconds of [`WorkerTimes`]'s fields.
    busy_ns: Vec<AtomicU64>,
    cpu_ns: Vec<AtomicU64>,
    wake_ns: Vec<AtomicU64>,
    tail_ns: Vec<AtomicU64>,
}

/// Where a worker thread's time went since its vector env was built
/// (see [`VectorEnv::worker_times`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WorkerTimes {
    /// On jobs: from taking a job to finding no env of it left to take.
    pub busy: Duration,
    /// The CPU time of the `busy` spans: less than them by the time the
    /// worker was runnable but another thread or process had its core.
    pub cpu: Duration,
    /// From a job's hand-out to the worker taking it up (waking a parked
    /// thread).
    pub wake: Duration,
    /// From the worker's end of a job to the last worker's end of it:
    /// waiting for the step's slowest env.
    pub tail: Duration,
}

/// This thread's CPU time (ns): what it ran, not counting the time it was
/// runnable but descheduled.
fn thread_cpu_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec; the clock id is a constant
    // every Linux has. On failure `t` stays zero, which only zeroes a statistic.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic inside an env poisons only that env's lock; the job reports it.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn run_item<E: Env>(shared: &Shared<E>, job: &Job<E>, k: usize) -> Result<Output> {
    match &job.kind {
        JobKind::Step {
            actions,
            act_dim,
            auto_reset,
        } => {
            let mut slot = lock(&shared.slots[k]);
            if slot.finished {
                match auto_reset {
                    AutoReset::Off => {
                        return Ok(Output::Step {
                            obs: Vec::new(),
                            reward: 0.0,
                            terminated: false,
                            truncated: false,
                            info: Info::default(),
                            active: false,
                        });
                    }
                    AutoReset::NextStep => {
                        let (obs, info) = slot.env.reset(None, None)?;
                        slot.finished = false;
                        return Ok(Output::Step {
                            obs,
                            reward: 0.0,
                            terminated: false,
                            truncated: false,
                            info,
                            active: true,
                        });
                    }
                    // Only before the first reset: the env's step says so.
                    AutoReset::SameStep => {}
                }
            }
            let step = slot.env.step(&actions[k * act_dim..(k + 1) * act_dim])?;
            let done = step.done();
            let (mut obs, mut info) = (step.obs, step.info);
            if done {
                if *auto_reset == AutoReset::SameStep {
                    let (next, next_info) = slot.env.reset(None, None)?;
                    let final_info = std::mem::replace(&mut info, next_info);
                    info.final_info = Some(Box::new(final_info));
                    info.final_observation = Some(std::mem::replace(&mut obs, next));
                } else {
                    slot.finished = true;
                }
            }
            Ok(Output::Step {
                obs,
                reward: step.reward,
                terminated: step.terminated,
                truncated: step.truncated,
                info,
                active: true,
            })
        }
        JobKind::Reset(requests) => {
            let (index, seed, options) = lock(&requests[k])
                .take()
                .expect("each request is taken once");
            let mut slot = lock(&shared.slots[index]);
            let (obs, info) = slot.env.reset(seed, options.as_ref())?;
            slot.finished = false;
            Ok(Output::Reset { index, obs, info })
        }
        JobKind::Call(f) => {
            let mut slot = lock(&shared.slots[k]);
            f(k, &mut slot.env)?;
            Ok(Output::Done)
        }
    }
}

/// Runs item `k` of `job` and leaves its result in the job's outputs; a
/// panic inside the env becomes that item's error.
fn run_guarded<E: Env>(shared: &Shared<E>, job: &Job<E>, k: usize) {
    let result =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_item(shared, job, k)))
            .unwrap_or_else(|p| {
                let message = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "a panic".into());
                Err(EnvError::Worker { index: k, message })
            });
    *lock(&job.out[k]) = Some(result);
}

/// A job's outputs in item order (the first error, if any item failed).
fn outputs<E: Env>(job: &Job<E>) -> Result<Vec<Output>> {
    job.out
        .iter()
        .map(|o| lock(o).take().unwrap_or_else(|| Err(dead())))
        .collect()
}

/// Takes `job`'s items until none is left, as worker `worker` (the caller
/// of a synchronous job counts as the last worker), and books the time.
fn work_on<E: Env>(shared: &Shared<E>, job: &Job<E>, worker: usize) {
    let (start, cpu_start) = (Instant::now(), thread_cpu_ns());
    let wake = start.saturating_duration_since(job.sent).as_nanos() as u64;
    shared.wake_ns[worker].fetch_add(wake, Ordering::Relaxed);
    loop {
        let k = job.next.fetch_add(1, Ordering::Relaxed);
        if k >= job.len {
            break;
        }
        run_guarded(shared, job, k);
    }
    let end = Instant::now();
    let busy = end.duration_since(start).as_nanos() as u64;
    shared.busy_ns[worker].fetch_add(busy, Ordering::Relaxed);
    let end = end.saturating_duration_since(job.sent).as_nanos() as u64;
    job.ends[worker].store(end, Ordering::Relaxed);
    let cpu = thread_cpu_ns().saturating_sub(cpu_start);
    shared.cpu_ns[worker].fetch_add(cpu, Ordering::Relaxed);
}

fn worker_loop<E: Env>(
    shared: Arc<Shared<E>>,
    jobs: Receiver<Arc<Job<E>>>,
    done: Sender<()>,
    worker: usize,
) {
    while let Ok(job) = jobs.recv() {
        work_on(&shared, &job, worker);
        if done.send(()).is_err() {
            break;
        }
    }
}

/// N envs on worker threads (see the module docs).
pub struct VectorEnv<E: Env + 'static> {
    jobs: Vec<Sender<Arc<Job<E>>>>,
    done: Receiver<()>,
    handles: Vec<JoinHandle<()>>,
    shared: Arc<Shared<E>>,
    n_envs: usize,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    auto_reset: AutoReset,
    /// A step sent by [`VectorEnv::step_async`] and not yet collected.
    pending: Option<Arc<Job<E>>>,
}

impl<E: Env + 'static> VectorEnv<E> {
    /// Steps `envs` on `threads` worker threads (at most one per env).
    pub fn new(envs: Vec<E>, threads: usize) -> Result<Self> {
        let n_envs = envs.len();
        let first_env = envs
            .first()
            .ok_or_else(|| EnvError::Other("a vector env needs at least one env".into()))?;
        let observation_space = first_env.observation_space().clone();
        let action_space = first_env.action_space().clone();
        if envs.iter().any(|e| {
            e.observation_space() != &observation_space || e.action_space() != &action_space
        }) {
            return Err(EnvError::Other(
                "all envs of a vector env must share their spaces".into(),
            ));
        }
        let threads = threads.clamp(1, n_envs);
        let counters = || (0..threads).map(|_| AtomicU64::new(0)).collect();
        let shared = Arc::new(Shared {
            busy_ns: counters(),
            cpu_ns: counters(),
            wake_ns: counters(),
            tail_ns: counters(),
            slots: envs
                .into_iter()
                .map(|env| {
                    Mutex::new(Slot {
                        env,
                        finished: true,
                    })
                })
                .collect(),
        });
        let (done_tx, done_rx) = unbounded();
        let mut jobs = Vec::with_capacity(threads);
        let mut handles = Vec::with_capacity(threads);
        for t in 0..threads {
            let (tx, rx) = unbounded();
            let (shared, done) = (shared.clone(), done_tx.clone());
            let handle = std::thread::Builder::new()
                .name(format!("robocraft-env-{t}"))
                .spawn(move || worker_loop(shared, rx, done, t))
                .map_err(|e| EnvError::Other(format!("spawning a vector env worker: {e}")))?;
            jobs.push(tx);
            handles.push(handle);
        }
        Ok(Self {
            jobs,
            done: done_rx,
            handles,
            shared,
            n_envs,
            observation_space,
            action_space,
            auto_reset: AutoReset::SameStep,
            pending: None,
        })
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.n_envs
    }

    /// Number of worker threads.
    pub fn num_threads(&self) -> usize {
        self.jobs.len()
    }

    /// Where each worker thread's time went since the vector env was
    /// built. Against the wall time of the same steps, `busy` shows how much
    /// of it the workers were idle, and `wake` and `tail` split that idle
    /// time into the hand-off and the wait for a step's slowest env; the
    /// rest is the caller's own work between steps. The last entry also
    /// counts the caller's share of synchronous calls, which it works as
    /// the last worker.
    pub fn worker_times(&self) -> Vec<WorkerTimes> {
        let s = &self.shared;
        let ns = |c: &AtomicU64| Duration::from_nanos(c.load(Ordering::Relaxed));
        (0..self.jobs.len())
            .map(|w| WorkerTimes {
                busy: ns(&s.busy_ns[w]),
                cpu: ns(&s.cpu_ns[w]),
                wake: ns(&s.wake_ns[w]),
                tail: ns(&s.tail_ns[w]),
            })
            .collect()
    }

    /// Observation space of each env.
    pub fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    /// Action space of each env.
    pub fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    /// Switches auto-reset on ([`AutoReset::SameStep`]) or off.
    pub fn set_auto_reset(&mut self, on: bool) {
        self.auto_reset = if on {
            AutoReset::SameStep
        } else {
            AutoReset::Off
        };
    }

    /// Sets what happens to an env whose episode ended (see [`AutoReset`]).
    pub fn set_auto_reset_mode(&mut self, mode: AutoReset) {
        self.auto_reset = mode;
    }

    /// What happens to an env whose episode ended.
    pub fn auto_reset_mode(&self) -> AutoReset {
        self.auto_reset
    }

    /// Runs a job on the caller and all workers but the last, and returns
    /// its outputs in item order (the first error, if any item failed).
    fn run(&self, kind: JobKind<E>, len: usize) -> Result<Vec<Output>> {
        self.check_no_pending()?;
        // The caller takes items too, as the last worker: one thread fewer
        // to wake, and none with one thread.
        let last = self.jobs.len() - 1;
        let job = self.send(kind, len, last)?;
        work_on(&self.shared, &job, last);
        self.collect(&job)
    }

    /// An error while a step sent by `step_async` waits to be collected.
    fn check_no_pending(&self) -> Result<()> {
        if self.pending.is_some() {
            return Err(EnvError::Other(
                "a step sent by step_async is in flight: collect it with step_wait first".into(),
            ));
        }
        Ok(())
    }

    /// A job of `len` items for `helpers` workers, not yet handed out.
    fn job(&self, kind: JobKind<E>, len: usize, helpers: usize) -> Arc<Job<E>> {
        Arc::new(Job {
            kind,
            len,
            helpers,
            next: AtomicUsize::new(0),
            out: (0..len).map(|_| Mutex::new(None)).collect(),
            sent: Instant::now(),
            ends: self.jobs.iter().map(|_| AtomicU64::new(0)).collect(),
        })
    }

    /// Hands a job to the first `helpers` workers without waiting for it.
    fn send(&self, kind: JobKind<E>, len: usize, helpers: usize) -> Result<Arc<Job<E>>> {
        let job = self.job(kind, len, helpers);
        for tx in &self.jobs[..helpers] {
            tx.send(job.clone()).map_err(|_| dead())?;
        }
        Ok(job)
    }

    /// Waits until every worker is done with `job`; its outputs in order.
    fn collect(&self, job: &Job<E>) -> Result<Vec<Output>> {
        for _ in 0..job.helpers {
            self.done.recv().map_err(|_| dead())?;
        }
        let ends: Vec<u64> = job.ends.iter().map(|e| e.load(Ordering::Relaxed)).collect();
        let last = ends.iter().copied().max().unwrap_or(0);
        for (tail, end) in self.shared.tail_ns.iter().zip(ends) {
            tail.fetch_add(last - end, Ordering::Relaxed);
        }
        outputs(job)
    }

    /// Resets every env: env `i` gets seed `seed + i` when `seed` is given.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(Vec<f32>, Vec<Info>)> {
        let requests = (0..self.n_envs)
            .map(|i| (i, seed.map(|s| s.wrapping_add(i as u64)), None))
            .collect();
        let results = self.reset_envs(requests)?;
        let dim = self.observation_space.dim();
        let mut obs = vec![0f32; self.n_envs * dim];
        let mut infos = vec![Info::default(); self.n_envs];
        for (i, o, info) in results {
            obs[i * dim..(i + 1) * dim].copy_from_slice(&o);
            infos[i] = info;
        }
        Ok((obs, infos))
    }

    /// Resets the listed envs with their own seeds and options; returns
    /// `(env index, observation, info)` for each, in request order.
    pub fn reset_envs(
        &mut self,
        requests: Vec<ResetRequest<E::Options>>,
    ) -> Result<Vec<(usize, Vec<f32>, Info)>> {
        if let Some(r) = requests.iter().find(|r| r.0 >= self.n_envs) {
            return Err(EnvError::Other(format!(
                "env index {} out of range (0..{})",
                r.0, self.n_envs
            )));
        }
        let len = requests.len();
        let outputs = self.run(
            JobKind::Reset(requests.into_iter().map(|r| Mutex::new(Some(r))).collect()),
            len,
        )?;
        Ok(outputs
            .into_iter()
            .filter_map(|o| match o {
                Output::Reset { index, obs, info } => Some((index, obs, info)),
                _ => None,
            })
            .collect())
    }

    /// Steps every env with its row of `actions` (`n_envs × act_dim`).
    pub fn step(&mut self, actions: &[f32]) -> Result<VectorStep> {
        let kind = self.step_job(actions)?;
        let outputs = self.run(kind, self.n_envs)?;
        Ok(self.gather_step(outputs))
    }

    /// The job of a step with `actions`, checked.
    fn step_job(&self, actions: &[f32]) -> Result<JobKind<E>> {
        let act_dim = self.action_space.dim();
        if actions.len() != self.n_envs * act_dim {
            return Err(EnvError::ActionLength {
                expected: self.n_envs * act_dim,
                got: actions.len(),
            });
        }
        Ok(JobKind::Step {
            actions: actions.to_vec(),
            act_dim,
            auto_reset: self.auto_reset,
        })
    }

    /// Starts a step of every env with `actions` and returns at once, so
    /// that the caller can work (e.g. learn) while the workers simulate;
    /// [`VectorEnv::step_wait`] collects it. Any other call in between is
    /// an error. The results are those of [`VectorEnv::step`].
    pub fn step_async(&mut self, actions: &[f32]) -> Result<()> {
        if self.pending.is_some() {
            return Err(EnvError::Other(
                "step_async called twice without step_wait in between".into(),
            ));
        }
        let kind = self.step_job(actions)?;
        // All workers, so that the caller is free to work meanwhile.
        self.pending = Some(self.send(kind, self.n_envs, self.jobs.len())?);
        Ok(())
    }

    /// Steps every env with its row of `actions` as tasks of the current
    /// rayon pool (one task per env), not on this vector env's workers.
    ///
    /// Meant for a pool that has other work at the same time, such as a
    /// learner's update run beside the step in `rayon::join`: the update's
    /// threads and the envs then share the pool's threads by work stealing
    /// (a thread done with its envs takes up the update's work, and one
    /// waiting in the update takes envs), instead of the vector env's
    /// workers competing with them for the cores. The results are those of
    /// [`VectorEnv::step`]. These steps are not counted in
    /// [`VectorEnv::worker_times`], which is about the workers.
    pub fn step_in_pool(&mut self, actions: &[f32]) -> Result<VectorStep> {
        use rayon::prelude::*;
        self.check_no_pending()?;
        let job = self.job(self.step_job(actions)?, self.n_envs, 0);
        let shared = &*self.shared;
        (0..job.len)
            .into_par_iter()
            .with_max_len(1)
            .for_each(|k| run_guarded(shared, &job, k));
        let outputs = outputs(&job)?;
        Ok(self.gather_step(outputs))
    }

    /// Waits for the step started by [`VectorEnv::step_async`].
    pub fn step_wait(&mut self) -> Result<VectorStep> {
        let job = self
            .pending
            .take()
            .ok_or_else(|| EnvError::Other("step_wait without a step_async before it".into()))?;
        let outputs = self.collect(&job)?;
        Ok(self.gather_step(outputs))
    }

    /// A step's outputs, in env order, as a [`VectorStep`].
    fn gather_step(&self, outputs: Vec<Output>) -> VectorStep {
        let dim = self.observation_space.dim();
        let mut out = VectorStep {
            obs: vec![0f32; self.n_envs * dim],
            rewards: vec![0.0; self.n_envs],
            terminated: vec![false; self.n_envs],
            truncated: vec![false; self.n_envs],
            infos: vec![Info::default(); self.n_envs],
            active: vec![false; self.n_envs],
        };
        for (i, o) in outputs.into_iter().enumerate() {
            if let Output::Step {
                obs,
                reward,
                terminated,
                truncated,
                info,
                active,
            } = o
            {
                if active {
                    out.obs[i * dim..(i + 1) * dim].copy_from_slice(&obs);
                }
                out.rewards[i] = reward;
                out.terminated[i] = terminated;
                out.truncated[i] = truncated;
                out.infos[i] = info;
                out.active[i] = active;
            }
        }
        out
    }

    /// Runs `f` on every env, in the worker threads (e.g. to swap the robot
    /// pool of each env). `f` gets the env's index.
    pub fn for_each_env<F>(&mut self, f: F) -> Result<()>
    where
        F: Fn(usize, &mut E) -> Result<()> + Send + Sync + 'static,
    {
        self.run(JobKind::Call(Arc::new(f)), self.n_envs)
            .map(|_| ())
    }
}

fn dead() -> EnvError {
    EnvError::Worker {
        index: 0,
        message: "a vector env worker thread stopped".into(),
    }
}

impl<E: Env + 'static> Drop for VectorEnv<E> {
    fn drop(&mut self) {
        // Closing the job channels ends the workers' loops.
        self.jobs.clear();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::Pendulum;

    fn pendulums(n: usize, threads: usize) -> VectorEnv<Pendulum> {
        let envs = (0..n).map(|_| Pendulum::new().unwrap()).collect();
        let mut v = VectorEnv::new(envs, threads).unwrap();
        v.reset(Some(11)).unwrap();
        v
    }

    #[test]
    fn steps_are_the_same_on_any_thread_count_sync_async_or_in_a_pool() {
        // The reference: one thread, synchronous (all on the caller).
        let mut reference = pendulums(4, 1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let mut others: Vec<_> = [1, 2, 3].map(|t| pendulums(4, t)).into();
        for k in 0..250 {
            let actions: Vec<f32> = (0..4).map(|i| ((k * 7 + i) % 5) as f32 - 2.0).collect();
            let want = reference.step(&actions).unwrap();
            for (j, v) in others.iter_mut().enumerate() {
                // Take turns: synchronous, asynchronous, and on a rayon pool.
                let got = match (k + j) % 3 {
                    0 => v.step(&actions).unwrap(),
                    1 => {
                        v.step_async(&actions).unwrap();
                        v.step_wait().unwrap()
                    }
                    _ => pool.install(|| v.step_in_pool(&actions)).unwrap(),
                };
                let threads = v.num_threads();
                assert_eq!(want.obs, got.obs, "step {k}, {threads} threads");
                assert_eq!(want.rewards, got.rewards, "step {k}, {threads} threads");
                assert_eq!(want.truncated, got.truncated, "step {k}, {threads} threads");
            }
        }
    }

    #[test]
    fn worker_times_fit_in_the_wall_time_of_the_steps() {
        let mut v = pendulums(6, 2);
        let before = v.worker_times();
        let t = Instant::now();
        for k in 0..300 {
            let actions = vec![(k % 3) as f32 - 1.0; 6];
            if k % 2 == 0 {
                v.step(&actions).unwrap();
            } else {
                v.step_async(&actions).unwrap();
                v.step_wait().unwrap();
            }
        }
        let wall = t.elapsed();
        for (w, (after, before)) in v.worker_times().iter().zip(&before).enumerate() {
            let busy = after.busy - before.busy;
            let spans = busy + (after.wake - before.wake) + (after.tail - before.tail);
            // A job's wake, busy and tail spans of one worker are disjoint
            // and lie inside the call that handed it out and collected it.
            assert!(spans <= wall, "worker {w}: {spans:?} booked in {wall:?}");
            assert!(busy > Duration::ZERO, "worker {w} booked no time");
            // CPU time is read inside each busy span, so it cannot exceed
            // it by more than the two clock reads of each of the 300 jobs.
            let cpu = after.cpu - before.cpu;
            let slack = Duration::from_micros(10) * 300;
            assert!(
                cpu <= busy + slack,
                "worker {w}: CPU {cpu:?} over busy {busy:?}"
            );
        }
    }

    #[test]
    fn next_step_auto_reset_resets_on_the_step_after_the_end() {
        // Same seeds, same actions: the two modes agree up to the end of
        // the first episodes (200 steps), then differ as documented.
        let mut same = pendulums(2, 2);
        let mut next = pendulums(2, 1);
        next.set_auto_reset_mode(AutoReset::NextStep);
        assert_eq!(next.auto_reset_mode(), AutoReset::NextStep);
        let actions = [0.5, -0.5];
        for k in 0..200 {
            let a = same.step(&actions).unwrap();
            let b = next.step(&actions).unwrap();
            assert_eq!(a.truncated, b.truncated, "step {k}");
            assert_eq!(a.rewards, b.rewards, "step {k}");
            if k < 199 {
                assert_eq!(a.obs, b.obs, "step {k}");
                assert!(!a.truncated[0]);
                continue;
            }
            // The last step: the same step keeps the final observation in
            // its info, the next-step mode returns it as the observation.
            assert!(a.truncated.iter().all(|&t| t) && b.truncated.iter().all(|&t| t));
            for i in 0..2 {
                let final_obs = a.infos[i].final_observation.as_ref().unwrap();
                assert_eq!(&b.obs[i * 3..(i + 1) * 3], &final_obs[..]);
                assert!(b.infos[i].final_observation.is_none());
            }
            // The next step ignores the actions and resets: the first
            // observation of the next episode, reward 0, no flags.
            let c = next.step(&[9.0, 9.0]).unwrap();
            assert_eq!(c.obs, a.obs);
            assert_eq!(c.rewards, vec![0.0, 0.0]);
            assert!(c.truncated.iter().chain(&c.terminated).all(|&f| !f));
            assert!(c.active.iter().all(|&x| x));
        }
    }

    /// A pendulum whose step panics on an action of exactly 9.
    struct Fragile(Pendulum);

    impl Env for Fragile {
        type Options = ();
        fn observation_space(&self) -> &BoxSpace {
            self.0.observation_space()
        }
        fn action_space(&self) -> &BoxSpace {
            self.0.action_space()
        }
        fn reset(&mut self, seed: Option<u64>, _: Option<&()>) -> Result<(Vec<f32>, Info)> {
            self.0.reset(seed, None)
        }
        fn step(&mut self, action: &[f32]) -> Result<crate::core::Step> {
            assert!(action[0] != 9.0, "fragile env {}", action[0]);
            self.0.step(action)
        }
    }

    #[test]
    fn a_panicking_env_is_an_error_naming_it_on_every_path() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        for threads in [1, 2] {
            let envs = (0..3).map(|_| Fragile(Pendulum::new().unwrap())).collect();
            let mut v = VectorEnv::new(envs, threads).unwrap();
            v.reset(Some(1)).unwrap();
            let bad = [0.0, 9.0, 0.0];
            let errors = [
                v.step(&bad).unwrap_err(),
                v.step_async(&bad).and_then(|_| v.step_wait()).unwrap_err(),
                pool.install(|| v.step_in_pool(&bad)).unwrap_err(),
            ];
            for e in errors {
                match e {
                    EnvError::Worker { index, message } => {
                        assert_eq!(index, 1, "{threads} thread(s)");
                        assert!(message.contains("fragile env 9"), "{message}");
                    }
                    other => panic!("{threads} thread(s): {other}"),
                }
            }
            // The vector env goes on working after the failed steps.
            v.step_in_pool(&[0.0; 3]).unwrap();
            v.step(&[0.0; 3]).unwrap();
        }
    }

    #[test]
    fn other_calls_while_a_step_is_in_flight_are_errors() {
        let mut v = pendulums(2, 1);
        v.step_async(&[0.0, 0.0]).unwrap();
        assert!(v.step_async(&[0.0, 0.0]).is_err());
        assert!(v.reset(Some(1)).is_err());
        assert!(v.step(&[0.0, 0.0]).is_err());
        assert!(v.step_in_pool(&[0.0, 0.0]).is_err());
        v.step_wait().unwrap();
        assert!(v.step_wait().is_err(), "nothing left to wait for");
        v.step(&[0.0, 0.0]).unwrap();
    }
}
