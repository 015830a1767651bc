//! A vector env: N envs stepped on worker threads, so one batched policy
//! call serves all of them.
//!
//! The envs are split into contiguous chunks, one per worker thread (crossbeam
//! channels carry the commands). Observations and actions are flat row-major
//! buffers (`n_envs × dim`). With auto-reset on (the default), an env whose
//! episode ended is reset at once: its row holds the first observation of the
//! next episode, and its info keeps the final observation and info of the
//! finished one. With auto-reset off, a finished env sits out the following
//! steps (`active` is false) until [`VectorEnv::reset_envs`] restarts it.

use std::thread::JoinHandle;

use crossbeam::channel::{Receiver, Sender, bounded};

use crate::core::{Env, Info};
use crate::error::{EnvError, Result};
use crate::space::BoxSpace;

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

/// A reset request for one env.
pub type ResetRequest<O> = (usize, Option<u64>, Option<O>);

type EnvCall<E> = Box<dyn FnOnce(&mut [E]) -> Result<()> + Send>;

enum Command<E: Env> {
    Reset(Vec<ResetRequest<E::Options>>),
    Step(Vec<f32>, bool),
    Call(EnvCall<E>),
}

enum Reply {
    Reset(Vec<(usize, Vec<f32>, Info)>),
    Step(Vec<(Vec<f32>, f64, bool, bool, Info, bool)>),
    Done,
}

struct Worker<E: Env> {
    first: usize,
    count: usize,
    tx: Sender<Command<E>>,
    rx: Receiver<Result<Reply>>,
    handle: Option<JoinHandle<()>>,
}

/// N envs on worker threads (see the module docs).
pub struct VectorEnv<E: Env + 'static> {
    workers: Vec<Worker<E>>,
    n_envs: usize,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    auto_reset: bool,
}

fn worker_loop<E: Env>(
    first: usize,
    mut envs: Vec<E>,
    rx: Receiver<Command<E>>,
    tx: Sender<Result<Reply>>,
) {
    let mut finished = vec![true; envs.len()];
    let act_dim = envs.first().map(|e| e.action_space().dim()).unwrap_or(0);
    while let Ok(cmd) = rx.recv() {
        let reply = match cmd {
            Command::Reset(requests) => requests
                .into_iter()
                .map(|(i, seed, options)| {
                    let local = i - first;
                    let (obs, info) = envs[local].reset(seed, options.as_ref())?;
                    finished[local] = false;
                    Ok((i, obs, info))
                })
                .collect::<Result<Vec<_>>>()
                .map(Reply::Reset),
            Command::Step(actions, auto_reset) => (|| {
                let mut out = Vec::with_capacity(envs.len());
                for (k, env) in envs.iter_mut().enumerate() {
                    if finished[k] && !auto_reset {
                        out.push((Vec::new(), 0.0, false, false, Info::default(), false));
                        continue;
                    }
                    let step = env.step(&actions[k * act_dim..(k + 1) * act_dim])?;
                    let done = step.done();
                    let mut info = step.info;
                    let mut obs = step.obs;
                    if done {
                        if auto_reset {
                            let (next, next_info) = env.reset(None, None)?;
                            let final_info = std::mem::replace(&mut info, next_info);
                            info.final_info = Some(Box::new(final_info));
                            info.final_observation = Some(std::mem::replace(&mut obs, next));
                        } else {
                            finished[k] = true;
                        }
                    }
                    out.push((
                        obs,
                        step.reward,
                        step.terminated,
                        step.truncated,
                        info,
                        true,
                    ));
                }
                Ok(Reply::Step(out))
            })(),
            Command::Call(f) => f(&mut envs).map(|_| Reply::Done),
        };
        if tx.send(reply).is_err() {
            break;
        }
    }
}

impl<E: Env + 'static> VectorEnv<E> {
    /// Spreads `envs` over `threads` worker threads (at most one per env).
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
        let mut workers = Vec::with_capacity(threads);
        let mut rest = envs.into_iter();
        let mut first = 0;
        for t in 0..threads {
            let count = n_envs / threads + usize::from(t < n_envs % threads);
            let chunk: Vec<E> = rest.by_ref().take(count).collect();
            let (cmd_tx, cmd_rx) = bounded::<Command<E>>(1);
            let (rep_tx, rep_rx) = bounded::<Result<Reply>>(1);
            let handle = std::thread::Builder::new()
                .name(format!("robocraft-env-{t}"))
                .spawn(move || worker_loop(first, chunk, cmd_rx, rep_tx))
                .map_err(|e| EnvError::Other(format!("spawning a vector env worker: {e}")))?;
            workers.push(Worker {
                first,
                count,
                tx: cmd_tx,
                rx: rep_rx,
                handle: Some(handle),
            });
            first += count;
        }
        Ok(Self {
            workers,
            n_envs,
            observation_space,
            action_space,
            auto_reset: true,
        })
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.n_envs
    }

    /// Number of worker threads.
    pub fn num_threads(&self) -> usize {
        self.workers.len()
    }

    /// Observation space of each env.
    pub fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    /// Action space of each env.
    pub fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    /// Switches auto-reset on or off.
    pub fn set_auto_reset(&mut self, on: bool) {
        self.auto_reset = on;
    }

    fn exchange(&self, w: usize, cmd: Command<E>) -> Result<()> {
        self.workers[w].tx.send(cmd).map_err(|_| self.dead(w))
    }

    fn receive(&self, w: usize) -> Result<Reply> {
        self.workers[w].rx.recv().map_err(|_| self.dead(w))?
    }

    fn dead(&self, w: usize) -> EnvError {
        EnvError::Worker {
            index: self.workers[w].first,
            message: "the worker thread stopped (a panic in an env)".into(),
        }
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
    /// `(env index, observation, info)` for each.
    pub fn reset_envs(
        &mut self,
        requests: Vec<ResetRequest<E::Options>>,
    ) -> Result<Vec<(usize, Vec<f32>, Info)>> {
        let mut per_worker: Vec<Vec<ResetRequest<E::Options>>> =
            (0..self.workers.len()).map(|_| Vec::new()).collect();
        for r in requests {
            if r.0 >= self.n_envs {
                return Err(EnvError::Other(format!(
                    "env index {} out of range (0..{})",
                    r.0, self.n_envs
                )));
            }
            let w = self
                .workers
                .iter()
                .position(|w| r.0 < w.first + w.count)
                .expect("index checked");
            per_worker[w].push(r);
        }
        let mut sent = Vec::new();
        for (w, reqs) in per_worker.into_iter().enumerate() {
            if !reqs.is_empty() {
                self.exchange(w, Command::Reset(reqs))?;
                sent.push(w);
            }
        }
        let mut out = Vec::new();
        let mut first_err = None;
        for w in sent {
            match self.receive(w) {
                Ok(Reply::Reset(r)) => out.extend(r),
                Ok(_) => unreachable!("a worker answers a reset with a reset"),
                Err(e) => first_err = first_err.or(Some(e)),
            }
        }
        first_err.map_or(Ok(out), Err)
    }

    /// Steps every env with its row of `actions` (`n_envs × act_dim`).
    pub fn step(&mut self, actions: &[f32]) -> Result<VectorStep> {
        let act_dim = self.action_space.dim();
        if actions.len() != self.n_envs * act_dim {
            return Err(EnvError::ActionLength {
                expected: self.n_envs * act_dim,
                got: actions.len(),
            });
        }
        for w in 0..self.workers.len() {
            let (a, b) = (
                self.workers[w].first,
                self.workers[w].first + self.workers[w].count,
            );
            self.exchange(
                w,
                Command::Step(actions[a * act_dim..b * act_dim].to_vec(), self.auto_reset),
            )?;
        }
        let dim = self.observation_space.dim();
        let mut out = VectorStep {
            obs: vec![0f32; self.n_envs * dim],
            rewards: vec![0.0; self.n_envs],
            terminated: vec![false; self.n_envs],
            truncated: vec![false; self.n_envs],
            infos: vec![Info::default(); self.n_envs],
            active: vec![false; self.n_envs],
        };
        let mut first_err = None;
        for w in 0..self.workers.len() {
            let first = self.workers[w].first;
            match self.receive(w) {
                Ok(Reply::Step(rows)) => {
                    for (k, (obs, r, term, trunc, info, active)) in rows.into_iter().enumerate() {
                        let i = first + k;
                        if active {
                            out.obs[i * dim..(i + 1) * dim].copy_from_slice(&obs);
                        }
                        out.rewards[i] = r;
                        out.terminated[i] = term;
                        out.truncated[i] = trunc;
                        out.infos[i] = info;
                        out.active[i] = active;
                    }
                }
                Ok(_) => unreachable!("a worker answers a step with a step"),
                Err(e) => first_err = first_err.or(Some(e)),
            }
        }
        first_err.map_or(Ok(out), Err)
    }

    /// Runs `f` on every env, in its worker thread (e.g. to swap the robot
    /// pool of each env). `f` gets the env's global index.
    pub fn for_each_env<F>(&mut self, f: F) -> Result<()>
    where
        F: Fn(usize, &mut E) -> Result<()> + Send + Sync + Clone + 'static,
    {
        for w in 0..self.workers.len() {
            let first = self.workers[w].first;
            let f = f.clone();
            self.exchange(
                w,
                Command::Call(Box::new(move |envs: &mut [E]| {
                    envs.iter_mut()
                        .enumerate()
                        .try_for_each(|(k, e)| f(first + k, e))
                })),
            )?;
        }
        let mut first_err = None;
        for w in 0..self.workers.len() {
            if let Err(e) = self.receive(w) {
                first_err = first_err.or(Some(e));
            }
        }
        first_err.map_or(Ok(()), Err)
    }
}

impl<E: Env + 'static> Drop for VectorEnv<E> {
    fn drop(&mut self) {
        for w in &mut self.workers {
            // Closing the command channel ends the worker's loop.
            let (dead_tx, _) = bounded(1);
            drop(std::mem::replace(&mut w.tx, dead_tx));
            if let Some(h) = w.handle.take() {
                let _ = h.join();
            }
        }
    }
}
