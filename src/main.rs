//! The `robocraft` command line: co-design, training, evaluation, robots and
//! benchmarks. Each subcommand lives in its own file under `commands/`.

mod bench;
mod commands;
mod machine;
mod progress;

use clap::{Parser, Subcommand};

/// Humanoid brain-body co-design for fall recovery.
#[derive(Parser)]
#[command(name = "robocraft", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The README's main job: a short demo on a bundled robot.
    Demo(commands::demo::Args),
    /// List the bundled robots.
    Robots(commands::robots::Args),
    /// Import a humanoid MJCF as a mesh-free bundled-style robot with a profile.
    Import(commands::import::Args),
    /// Import an MLP actor from ONNX as a checkpoint.
    ImportPolicy(commands::import_policy::Args),
    /// Roll out a policy on a robot and report.
    Rollout(commands::rollout::Args),
    /// Train a policy (CrossQ, SAC or PPO).
    Train(commands::train::Args),
    /// Evaluate a policy checkpoint on a robot.
    Eval(commands::eval::Args),
    /// Distil any actor into our agent's architecture (DAgger).
    Distill(commands::distill::Args),
    /// Refit a policy's critics to its own episodes, its actor frozen (before finetuning it).
    RefitCritics(commands::refit_critics::Args),
    /// Rank candidate checkpoints on held-out fall sets (choosing the one to ship).
    Select(commands::select::Args),
    /// Average several checkpoints' networks into one (weight averaging).
    Average(commands::average::Args),
    /// Write a checkpoint's networks without the optimiser state (for shipping), or its actor as ONNX.
    Export(commands::export::Args),
    /// Show a robot's design space.
    Space(commands::space::Args),
    /// Write one morphology of a robot.
    Morph(commands::morph::Args),
    /// Run co-design (Algorithm 1).
    Codesign(commands::codesign::Args),
    /// Run the paper's experiment grid (robots × searchers × finetuning × seeds), locally or on Slurm.
    Grid(commands::grid::Args),
    /// Build reports from co-design runs.
    Report(commands::report::Args),
    /// Benchmarks: the env, the learner, end-to-end training (`cargo bench` runs the others).
    Bench(commands::bench::Args),
    /// Draw a robot or a morphology with MuJoCo's renderer (PNG).
    Render(commands::render::Args),
    /// Draw a policy's get-up from a seeded fall (GIF or MP4).
    Video(commands::video::Args),
}

/// mimalloc rather than glibc's allocator: a vector step's observations and
/// infos are allocated on one thread and freed on another, and with
/// mimalloc the 2-thread vector env measured faster (median speed-up 1.79
/// against 1.53 over five alternating pairs; `docs/notebook/performance.md`
/// § The caller as a worker).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc's `purge_delay` option (`mimalloc.h`, `mi_option_e`: the same
/// index in mimalloc v2 and v3; `libmimalloc-sys` 0.1.49 names no constant
/// for it).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Keeps the pages mimalloc frees mapped, for the process to reuse, instead
/// of returning them to the OS 10 ms after they fall free (mimalloc's
/// default; the environment's `MIMALLOC_PURGE_DELAY` still wins, as
/// mimalloc reads it before `main`).
///
/// Why: the candle backend allocates a fresh buffer for every op's output
/// and gradient, megabytes per update at the paper's sizes, and frees them
/// at the update's end; with purging, every update page-faulted them back
/// in, which halved candle-CPU's CrossQ rate in `robocraft bench learner`
/// (`docs/candle_backend.md` § Speed). The cost: the process keeps its
/// peak heap until it ends, as glibc's allocator mostly does too.
fn keep_freed_pages() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: mi_option_set only stores the option's value; mimalloc
        // reads it on its next purge decision. -1: never purge.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
    }
}

fn main() {
    // Output into a closed pipe (`robocraft space --robot bez1 | head -1`)
    // ends the process quietly, as it does other Unix tools, instead of
    // panicking in `println!` (Rust ignores SIGPIPE by default).
    // SAFETY: called first in main, before any thread starts; it only
    // restores the default disposition of one signal.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    keep_freed_pages();
    // candle's CPU threads, where the environment leaves them unset (see
    // the function's docs for the measurements).
    // SAFETY: no thread has started yet.
    unsafe { robocraft_agents::algorithm::default_candle_threads() };
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => commands::demo::run(a),
        Command::Robots(a) => commands::robots::run(a),
        Command::Import(a) => commands::import::run(a),
        Command::ImportPolicy(a) => commands::import_policy::run(a),
        Command::Rollout(a) => commands::rollout::run(a),
        // PPO has its own trainer and config; the flags are shared.
        Command::Train(a) => match commands::train_ppo::wanted(&a) {
            Ok(true) => commands::train_ppo::run(a),
            Ok(false) => commands::train::run(a),
            Err(e) => Err(e),
        },
        Command::Eval(a) => commands::eval::run(a),
        Command::Distill(a) => commands::distill::run(a),
        Command::RefitCritics(a) => commands::refit_critics::run(a),
        Command::Select(a) => commands::select::run(a),
        Command::Average(a) => commands::average::run(a),
        Command::Export(a) => commands::export::run(a),
        Command::Space(a) => commands::space::run(a),
        Command::Morph(a) => commands::morph::run(a),
        Command::Codesign(a) => commands::codesign::run(a),
        Command::Grid(a) => commands::grid::run(a),
        Command::Report(a) => commands::report::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Render(a) => commands::render::run(a),
        Command::Video(a) => commands::video::run(a),
    };
    if let Err(e) = result {
        eprintln!("robocraft: error: {e:#}");
        std::process::exit(1);
    }
}
