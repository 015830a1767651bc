//! Get-up videos: an episode of the fall-recovery env is simulated first
//! (recording every control step's `qpos`, head height and return), then
//! drawn by a [`Scene`] from one fixed camera placed over the middle of the
//! trunk's path (so the whole get-up stays in the picture, at the scene's
//! one scale), with a small overlay: the time, the head height against the
//! success line (a gauge) and the return so far.
//!
//! Frame `k` shows the state at the start of control step `k` (frame 0 is
//! the fall the episode starts from), so a video of N control steps has N
//! frames at the control rate; at a fixed `fps` it has
//! `ceil(N · control_dt · fps)` frames, frame `j` showing the state at
//! `t = j / fps` (the latest control step not after it).

use robocraft_env::Env;
use robocraft_env::fall_recovery::{FallRecoveryEnv, FallResetOptions};

use crate::camera::{Camera, View};
use crate::error::{RenderError, Result};
use crate::font;
use crate::image::RgbImage;
use crate::scene::Scene;

/// What the overlay shows of one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameInfo {
    /// Time since the start of the episode (s).
    pub time: f64,
    /// Head height above the feet (m), as the env measures it.
    pub head_height: f64,
    /// Return so far (sum of the rewards of the steps before this frame).
    pub return_so_far: f64,
}

/// A simulated episode, ready to be drawn.
#[derive(Clone, Debug)]
pub struct Recording {
    /// `qpos` at the start of each control step.
    pub qpos: Vec<Vec<f64>>,
    /// The overlay's numbers, one per entry of `qpos`.
    pub info: Vec<FrameInfo>,
    /// Control period (s).
    pub control_dt: f64,
    /// The robot's standing head height (m).
    pub standing_head_height: f64,
    /// The success line: the head height (m) above which the robot counts as up.
    pub success_height: f64,
    /// The episode's return.
    pub total_return: f64,
    /// Whether the episode ended with the robot up (the env's test).
    pub success: bool,
}

/// Simulates one episode from `env.reset(seed, options)` with `policy`
/// (observation → action), for at most `max_steps` control steps (the
/// episode may end earlier, when the env ends it).
pub fn record_episode<P: FnMut(&[f32]) -> Vec<f32>>(
    env: &mut FallRecoveryEnv,
    seed: u64,
    options: &FallResetOptions,
    max_steps: Option<usize>,
    policy: &mut P,
) -> Result<Recording> {
    let (mut obs, info) = env.reset(Some(seed), Some(options))?;
    let robot = env
        .current_robot()
        .cloned()
        .ok_or_else(|| RenderError::Model("the env has no episode after its reset".into()))?;
    let config = env.config().clone();
    let standing = robot.profile.standing_head_height;
    let mut rec = Recording {
        qpos: Vec::new(),
        info: Vec::new(),
        control_dt: config.control_dt,
        standing_head_height: standing,
        success_height: (1.0 - config.success_tolerance) * standing,
        total_return: 0.0,
        success: false,
    };
    let mut head = info.get("head_height").unwrap_or(f64::NAN);
    let limit = max_steps.unwrap_or(usize::MAX);
    while rec.qpos.len() < limit {
        let data = env
            .data()
            .ok_or_else(|| RenderError::Model("the env has no episode".into()))?;
        rec.qpos.push(data.qpos().to_vec());
        rec.info.push(FrameInfo {
            time: rec.qpos.len().saturating_sub(1) as f64 * config.control_dt,
            head_height: head,
            return_so_far: rec.total_return,
        });
        let action = policy(&obs);
        let step = env.step(&action)?;
        rec.total_return += step.reward;
        head = step.info.get("head_height").unwrap_or(head);
        if step.done() {
            rec.success = step.info.get("success") == Some(1.0);
            break;
        }
        obs = step.obs;
    }
    if rec.qpos.len() == limit && !rec.success {
        // Cut short by `max_steps`: judge the last state as the env would.
        let tol = config.success_tolerance * standing;
        rec.success = (head - standing).abs() <= tol;
    }
    Ok(rec)
}

/// How a video is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VideoOptions {
    /// The camera direction.
    pub view: View,
    /// Frames per second; `None` is the control rate (one frame a step).
    pub fps: Option<f64>,
    /// Whether to draw the overlay.
    pub overlay: bool,
}

impl Default for VideoOptions {
    fn default() -> Self {
        Self {
            view: View::Side,
            fps: None,
            overlay: true,
        }
    }
}

impl VideoOptions {
    /// The frame rate the video plays at (the control rate when `fps` is unset).
    pub fn rate(&self, recording: &Recording) -> f64 {
        self.fps.unwrap_or(1.0 / recording.control_dt)
    }

    /// The recording's entry each frame shows (see the module docs).
    pub fn frame_steps(&self, recording: &Recording) -> Result<Vec<usize>> {
        let n = recording.qpos.len();
        match self.fps {
            None => Ok((0..n).collect()),
            Some(fps) => {
                if !(fps.is_finite() && (1.0..=120.0).contains(&fps)) {
                    return Err(RenderError::invalid(
                        "--fps",
                        fps,
                        "expected 1 to 120 frames per second",
                    ));
                }
                let duration = n as f64 * recording.control_dt;
                let frames = (duration * fps - 1e-9).ceil().max(1.0) as usize;
                Ok((0..frames)
                    .map(|j| {
                        (((j as f64 / fps) / recording.control_dt + 1e-9).floor() as usize)
                            .min(n - 1)
                    })
                    .collect())
            }
        }
    }
}

/// The camera of a recording: the scene's scale, over the middle of the
/// range the trunk travelled.
pub fn camera_for(scene: &mut Scene, recording: &Recording, view: View) -> Result<Camera> {
    let (lo, hi) = trunk_range(scene, recording)?;
    let mid = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    Ok(
        Camera::for_robot(view, scene.options().reference_height, mid[0], mid[1])
            .with_view_height(scene.options().view_height()),
    )
}

/// The smallest and largest (x, y) of the trunk over the recording.
pub fn trunk_range(scene: &mut Scene, recording: &Recording) -> Result<([f64; 2], [f64; 2])> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for q in &recording.qpos {
        scene.set_qpos(q)?;
        let p = scene.trunk_position();
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    Ok((lo, hi))
}

/// The view height (m) a video needs so that the robot stays in a picture
/// of aspect `width / height` while its trunk travels over `range`: the
/// documented `VIEW_HEIGHT_FACTOR × reference_height`, or more when the
/// travel (the range's diagonal) plus 1.2 reference heights of body around
/// the trunk is wider than the picture. The camera never moves, and every
/// frame shows the 0.1 m scale bar.
pub fn fit_view_height(range: ([f64; 2], [f64; 2]), reference_height: f64, aspect: f64) -> f64 {
    let (lo, hi) = range;
    let travel = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2)).sqrt();
    let travel = if travel.is_finite() { travel } else { 0.0 };
    let needed_width = travel + 1.2 * reference_height;
    let standard = crate::camera::VIEW_HEIGHT_FACTOR * reference_height;
    standard
        .max(needed_width / aspect.max(0.1))
        .min(20.0 * reference_height)
}

/// Draws the frames of `recording` (see the module docs for which state
/// each shows).
pub fn render_frames(
    scene: &mut Scene,
    recording: &Recording,
    options: &VideoOptions,
) -> Result<Vec<RgbImage>> {
    if recording.qpos.is_empty() {
        return Err(RenderError::invalid(
            "steps",
            0,
            "the recording holds no state to draw",
        ));
    }
    let steps = options.frame_steps(recording)?;
    let camera = camera_for(scene, recording, options.view)?;
    let mut frames = Vec::with_capacity(steps.len());
    for (j, &k) in steps.iter().enumerate() {
        scene.set_qpos(&recording.qpos[k])?;
        let mut img = scene.render(&camera)?;
        if options.overlay {
            let mut info = recording.info[k];
            if options.fps.is_some() {
                info.time = j as f64 / options.rate(recording);
            }
            draw_overlay(&mut img, &info, recording);
            crate::scale_bar(&mut img, &camera);
        }
        frames.push(img);
    }
    Ok(frames)
}

/// The overlay: top left, the time, head height against the success line
/// and the return so far; on the right edge, a gauge of the head height
/// (0 to 1.2 × standing) with the success line marked, green once above it.
pub fn draw_overlay(img: &mut RgbImage, info: &FrameInfo, recording: &Recording) {
    let scale = if img.height >= 400 { 2 } else { 1 };
    let lines = vec![
        format!("T {:5.2} S", info.time),
        format!(
            "HEAD {:.2} M  LINE {:.2} M",
            info.head_height, recording.success_height
        ),
        format!("RETURN {:.1}", info.return_so_far),
    ];
    font::draw_panel(img, 6, 6, &lines, scale);
    // The gauge.
    let gh = (img.height as f64 * 0.5) as i64;
    let gw = 10 * scale as i64;
    let gx = img.width as i64 - gw - 10;
    let gy = 10i64;
    let top = 1.2 * recording.standing_head_height.max(1e-6);
    let y_of = |h: f64| gy + gh - ((h / top).clamp(0.0, 1.0) * gh as f64).round() as i64;
    img.fill_rect(gx - 2, gy - 2, gw + 4, gh + 4, [20, 24, 30], 1.0);
    let up = info.head_height >= recording.success_height;
    let fill = if up { [60, 200, 90] } else { [240, 140, 40] };
    let yh = y_of(info.head_height.max(0.0));
    img.fill_rect(gx, yh, gw, gy + gh - yh, fill, 1.0);
    let yl = y_of(recording.success_height);
    img.fill_rect(
        gx - 6,
        yl - 1,
        gw + 12,
        2 + scale as i64 / 2,
        [255, 255, 255],
        1.0,
    );
}

/// `count` frames spread evenly over the recording, first and last
/// included (all of them when it is shorter), drawn with the overlay, and
/// each one's time as a label: a filmstrip's frames, without drawing the
/// frames in between.
pub fn strip_frames(
    scene: &mut Scene,
    recording: &Recording,
    view: View,
    count: usize,
) -> Result<(Vec<RgbImage>, Vec<String>)> {
    let n = recording.qpos.len();
    if n == 0 || count == 0 {
        return Err(RenderError::invalid(
            "frames",
            count,
            "a filmstrip needs a state and a frame",
        ));
    }
    let k = count.min(n);
    let picks: Vec<usize> = (0..k)
        .map(|i| ((i as f64) * (n - 1) as f64 / (k - 1).max(1) as f64).round() as usize)
        .collect();
    let camera = camera_for(scene, recording, view)?;
    let mut frames = Vec::with_capacity(k);
    let mut labels = Vec::with_capacity(k);
    for &i in &picks {
        scene.set_qpos(&recording.qpos[i])?;
        let mut img = scene.render(&camera)?;
        draw_overlay(&mut img, &recording.info[i], recording);
        crate::scale_bar(&mut img, &camera);
        frames.push(img);
        labels.push(format!("{:.1} S", recording.info[i].time));
    }
    Ok((frames, labels))
}

/// Labels for a filmstrip: each frame's time.
pub fn time_labels(recording: &Recording, options: &VideoOptions) -> Result<Vec<String>> {
    let steps = options.frame_steps(recording)?;
    Ok(steps
        .iter()
        .enumerate()
        .map(|(j, &k)| {
            let t = if options.fps.is_some() {
                j as f64 / options.rate(recording)
            } else {
                recording.info[k].time
            };
            format!("{t:.1} S")
        })
        .collect())
}
