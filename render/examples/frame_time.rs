//! Time per 640 × 480 frame of MuJoCo's offscreen renderer on this machine:
//! a bundled robot in a fall pose, drawn N times at video and at still
//! quality (`cargo run --release -p robocraft-render --example frame_time -- [robot] [N]`).

use std::time::Instant;

use robocraft_env::fall_recovery::{FallCache, FallRecoveryConfig};
use robocraft_env::robots;
use robocraft_render::{Quality, Scene, SceneOptions, View};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "bez1".into());
    let n: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(50);
    let robot = robots::compile(&name)?;
    let profile = robot.profile.clone();
    let fall = FallCache::new().get(&robot, &FallRecoveryConfig::default().falls, 0, 0)?;
    for quality in [Quality::Video, Quality::Still] {
        let mut options = SceneOptions::new(profile.standing_head_height);
        options.quality = quality;
        let mut scene = Scene::from_file(&profile.mjcf_path(), options)?;
        scene.set_qpos(&fall.qpos)?;
        let camera = scene.camera(View::Side);
        let started = Instant::now();
        scene.render(&camera)?; // opens the EGL context
        let open = started.elapsed().as_secs_f64();
        let started = Instant::now();
        for _ in 0..n {
            scene.render(&camera)?;
        }
        let per = started.elapsed().as_secs_f64() / n as f64;
        println!(
            "{name} {quality:?}: {:.1} ms a 640x480 frame ({n} frames; first frame with the context {:.0} ms)",
            1e3 * per,
            1e3 * open
        );
    }
    Ok(())
}
