//! Run tooling around the algorithm: the training loop, training runs on
//! disk, evaluation, checkpoints, distillation and logging (the
//! benchmarks are the `robocraft` CLI's, `src/bench/`).
//!
//! - [`Trainer`]: env steps and updates on a vector env (`trainer.rs`);
//!   [`PpoTrainer`], PPO's rollouts and updates (`ppo_trainer.rs`), and
//!   [`train_ppo`], its run folder (`ppo_run.rs`, checkpoints in
//!   `ppo_checkpoint.rs`);
//! - [`train`]: a resumable training run in a folder, from a [`TrainConfig`]
//!   (`run_folder.rs`), on robots compiled by
//!   [`robocraft_env::robots::compile_pool`] and envs made by
//!   [`VectorEnv::fall_recovery`](robocraft_env::vector::VectorEnv::fall_recovery);
//! - evaluation: [`evaluate_on_robot`] (J(π, ψ) over seeded falls),
//!   [`episode_returns`] on any env (`evaluation.rs`); choosing a
//!   checkpoint on held-out falls: [`rank`] (`selection.rs`);
//! - checkpoints with exact resume (`checkpoint.rs`) and the check of a
//!   checkpoint against the task it is run on ([`resolve_observation`],
//!   `task_check.rs`); weight averaging ([`average_checkpoints`]);
//! - DAgger distillation ([`distill`]); critics refitted to a frozen
//!   actor before a finetuning ([`refit_critics`], `critic_refit.rs`); `episodes.csv` (`episode_log.rs`);
//!   TensorBoard ([`tensorboard`]) with the critics' value range beside
//!   their mean Q ([`value_bound`]);
//! - [`limits`]: the largest counts a user may give, and a buffer's memory
//!   checked against the machine's;
//! - CPU-time budgets that stop a run and what it has spent ([`Spent`],
//!   [`CpuMeter`], `budget.rs`).

pub(crate) mod averaging;
pub(crate) mod budget;
pub(crate) mod checkpoint;
pub(crate) mod critic_refit;
pub(crate) mod distill;
pub(crate) mod episode_log;
pub(crate) mod evaluation;
pub mod limits;
pub(crate) mod policy_checkpoint;
pub(crate) mod ppo_checkpoint;
pub(crate) mod ppo_run;
pub(crate) mod ppo_trainer;
pub(crate) mod run_folder;
pub(crate) mod running_episodes;
pub(crate) mod selection;
pub(crate) mod task_check;
pub mod tensorboard;
pub(crate) mod trainer;
pub mod value_bound;

pub use averaging::{average_checkpoints, refresh_actor_statistics};
pub use budget::{CpuMeter, SPENT_FILE, Spent, process_cpu_seconds};
pub use checkpoint::{
    AGENT_FORMAT, AGENT_VERSION, AgentMeta, REPLAY_FILE, Restore, TRAINER_FORMAT, TrainerMeta,
    VERSION, list_tensors, load_agent, load_agent_weights, load_dataset, load_into, load_replay,
    read_agent_meta, save_agent, save_agent_weights, save_dataset, verify_trainer_checkpoint,
    verify_trainer_checkpoint_but_buffer,
};
pub use critic_refit::{CriticRefit, RefitPoint, RefitSummary, refit_critics};
pub use distill::{DistillConfig, DistillSummary, distill};
pub use episode_log::{DesignRollouts, EpisodeLog, HEADER as EPISODES_CSV_HEADER, by_design};
pub use evaluation::{
    episode_returns, episodes_on_robot, evaluate_checkpoint, evaluate_on_robot, mean,
    random_returns,
};
pub use policy_checkpoint::load_policy;
pub use ppo_checkpoint::{
    PPO_FORMAT, PPO_META, PPO_TRAINER_FORMAT, PpoMeta, is_ppo_checkpoint, load_ppo_agent,
    read_ppo_meta, save_ppo_agent, verify_ppo_checkpoint,
};
pub use ppo_run::{PpoTrainConfig, train_ppo};
pub use ppo_trainer::{PpoTrainer, PpoTrainerState};
pub use run_folder::{RobotEval, TrainConfig, TrainOptions, TrainSummary, train, train_with};
pub use running_episodes::EpisodeStat;
pub use selection::{CandidateScore, FallSet, RobotScore, rank};
pub use task_check::{checkpoint_observation, fall_recovery_observation, resolve_observation};
pub use trainer::{MetricSums, Progress, Trainer, TrainerConfig, TrainerState, WarningHook};
