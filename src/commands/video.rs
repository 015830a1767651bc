//! `robocraft video`: a policy's get-up from a seeded fall, drawn by
//! MuJoCo's renderer from a fixed camera, as an animated GIF (or an MP4
//! where `ffmpeg` is installed), with a small overlay (time, head height
//! against the success line, return so far); `--filmstrip` also writes 8
//! frames in a row as a PNG.

use std::path::{Path, PathBuf};

use robocraft_agents::run::load_policy;
use robocraft_env::fall_recovery::{FallRecoveryConfig, FallRecoveryEnv, FallResetOptions};
use robocraft_render::encode::{filmstrip, write_gif, write_mp4};
use robocraft_render::video::{
    Recording, VideoOptions, fit_view_height, record_episode, render_frames, time_labels,
    trunk_range,
};
use robocraft_render::{Quality, View};

use super::design_args::{DesignArgs, SizeArgs};
use super::render::{Design, parse_fall};

/// Arguments of `robocraft video`.
#[derive(clap::Args)]
pub struct Args {
    /// The design the policy runs on.
    #[command(flatten)]
    pub design: DesignArgs,
    /// Checkpoint folder (default: the shipped pretrained policy).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// The fall, `SEED:N`: the one episode N of `robocraft eval --seed SEED` starts from.
    #[arg(long, default_value = "0:0")]
    pub fall: String,
    /// Episode length (s; default: the env's).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Frames per second (default: the control rate, one frame a control step).
    #[arg(long)]
    pub fps: Option<f64>,
    /// The camera: `side` or `three-quarter`.
    #[arg(long, default_value = "side")]
    pub view: String,
    /// Leave the overlay out.
    #[arg(long)]
    pub no_overlay: bool,
    /// Turn domain randomisation off (by default the episode is the one `eval` runs).
    #[arg(long)]
    pub no_randomization: bool,
    /// The frame size.
    #[command(flatten)]
    pub size: SizeArgs,
    /// Also write a filmstrip (8 frames in a row) to this PNG file.
    #[arg(long)]
    pub filmstrip: Option<PathBuf>,
    /// The video file: `.gif`, or `.mp4` (needs `ffmpeg`).
    #[arg(long)]
    pub out: PathBuf,
    /// The env's observation convention (default: the checkpoint's).
    #[command(flatten)]
    pub observation: super::observation::ObservationArgs,
}

/// What [`make_video`] wrote.
pub struct VideoReport {
    /// Frames in the video.
    pub frames: usize,
    /// Control steps simulated.
    pub steps: usize,
    /// The episode's return.
    pub total_return: f64,
    /// Whether the robot got up.
    pub success: bool,
    /// Seconds spent drawing (not simulating or encoding).
    pub render_seconds: f64,
}

/// What a video shows and how.
pub struct VideoJob<'a> {
    /// The design to run and draw.
    pub design: &'a Design,
    /// The policy's checkpoint folder.
    pub policy_dir: &'a Path,
    /// The fall, `SEED:N`.
    pub fall: &'a str,
    /// Episode length (s; `None`: the env's).
    pub seconds: Option<f64>,
    /// Domain randomisation on (as `eval`).
    pub randomize: bool,
    /// Frame size.
    pub size: (u32, u32),
    /// How frames are drawn.
    pub video: VideoOptions,
    /// The observation flags.
    pub observation: &'a super::observation::ObservationArgs,
}

/// Simulates the job's episode.
pub fn record(job: &VideoJob) -> anyhow::Result<Recording> {
    let (reset_seed, fall) = parse_fall("--fall", job.fall)?;
    let policy = load_policy(job.policy_dir)?;
    let mut config = FallRecoveryConfig::default();
    if let Some(s) = job.seconds {
        config.episode_seconds = s;
    }
    config.randomization.enabled = job.randomize;
    job.observation.apply(&mut config, job.policy_dir)?;
    let robot = job.design.robot.clone();
    let mut env = FallRecoveryEnv::new(vec![robot.clone()], config)?;
    let options = FallResetOptions {
        robot: Some(robot),
        fall: Some(fall),
        ..Default::default()
    };
    // The policy's widths were checked against the env's when the
    // convention was resolved, so acting cannot fail on shapes.
    let mut act = |obs: &[f32]| {
        policy
            .actions(obs, 1, true)
            .unwrap_or_else(|_| vec![f32::NAN; 5])
    };
    Ok(record_episode(
        &mut env, reset_seed, &options, None, &mut act,
    )?)
}

/// The view height (m) that keeps the robot of `rec` in the job's picture.
pub fn fitted_view_height(job: &VideoJob, rec: &Recording) -> anyhow::Result<f64> {
    let mut scene = job.design.scene(16, 16, Vec::new(), Quality::Video, None)?;
    let range = trunk_range(&mut scene, rec)?;
    Ok(fit_view_height(
        range,
        job.design.base.standing_head_height,
        job.size.0 as f64 / job.size.1 as f64,
    ))
}

fn check_outputs(out: &Path, strip: Option<&Path>) -> anyhow::Result<String> {
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ext != "gif" && ext != "mp4" {
        anyhow::bail!("--out {}: write a .gif or an .mp4", out.display());
    }
    // Before the episode is simulated and drawn (minutes), not after.
    if ext == "mp4" && !robocraft_render::encode::ffmpeg_available() {
        anyhow::bail!(
            "--out {}: an MP4 is encoded by ffmpeg, which is not on the PATH: install it \
             (`sudo apt-get install ffmpeg`, or `make setup` as root) or write a .gif",
            out.display()
        );
    }
    if let Some(s) = strip
        && !s
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        anyhow::bail!(
            "--filmstrip {}: a filmstrip is written as PNG (name it .png)",
            s.display()
        );
    }
    Ok(ext)
}

/// Draws a recorded get-up at `view_height` (m), writing the video
/// (`.gif`/`.mp4`) and optionally a filmstrip.
pub fn draw(
    job: &VideoJob,
    rec: &Recording,
    view_height: f64,
    out: &Path,
    strip: Option<&Path>,
) -> anyhow::Result<VideoReport> {
    let ext = check_outputs(out, strip)?;
    let mut scene = job.design.scene(
        job.size.0,
        job.size.1,
        Vec::new(),
        Quality::Video,
        Some(view_height),
    )?;
    let started = std::time::Instant::now();
    let frames = render_frames(&mut scene, rec, &job.video)?;
    let render_seconds = started.elapsed().as_secs_f64();
    let rate = job.video.rate(rec);
    if ext == "gif" {
        let delay = (100.0 / rate).round().clamp(1.0, 65535.0) as u16;
        write_gif(&frames, delay, out)?;
    } else {
        write_mp4(&frames, rate, out)?;
    }
    if let Some(s) = strip {
        filmstrip(&frames, &time_labels(rec, &job.video)?, 8, 2).save_png(s)?;
    }
    Ok(VideoReport {
        frames: frames.len(),
        steps: rec.qpos.len(),
        total_return: rec.total_return,
        success: rec.success,
        render_seconds,
    })
}

/// Simulates and draws a get-up (zoomed out only as far as its travel
/// needs), writing the video and optionally a filmstrip.
pub fn make_video(job: &VideoJob, out: &Path, strip: Option<&Path>) -> anyhow::Result<VideoReport> {
    check_outputs(out, strip)?;
    let rec = record(job)?;
    let view_height = fitted_view_height(job, &rec)?;
    draw(job, &rec, view_height, out, strip)
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let policy_dir = match args.policy.clone() {
        Some(p) => p,
        None => robocraft_codesign::shipped_policy().map_err(|e| anyhow::anyhow!("{e}"))?,
    };
    let view = View::parse(&args.view)
        .ok_or_else(|| anyhow::anyhow!("--view '{}': expected side or three-quarter", args.view))?;
    let design = Design::load(&args.design.robot, args.design.mjcf()?.as_deref())?;
    let job = VideoJob {
        design: &design,
        policy_dir: &policy_dir,
        fall: &args.fall,
        seconds: args.seconds,
        randomize: !args.no_randomization,
        size: (args.size.width, args.size.height),
        video: VideoOptions {
            view,
            fps: args.fps,
            overlay: !args.no_overlay,
        },
        observation: &args.observation,
    };
    let r = make_video(&job, &args.out, args.filmstrip.as_deref())?;
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {} ({} frames of {} control steps, {:.1} MB; drawing {:.1} ms a frame)",
        args.out.display(),
        r.frames,
        r.steps,
        size as f64 / 1e6,
        1e3 * r.render_seconds / r.frames.max(1) as f64
    );
    println!(
        "  return {:.2}, {}",
        r.total_return,
        if r.success {
            "got up"
        } else {
            "did not get up"
        }
    );
    if let Some(s) = &args.filmstrip {
        println!("wrote {}", s.display());
    }
    Ok(())
}
