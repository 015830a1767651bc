//! Headless rendering tests (EGL with Mesa's llvmpipe: no GPU, no display).
//!
//! Set `ROBOCRAFT_RENDER_TEST_OUT=DIR` to keep the pictures they draw.

use std::path::PathBuf;
use std::sync::Arc;

use robocraft_env::fall_recovery::{FallId, FallRecoveryConfig, FallRecoveryEnv, FallResetOptions};
use robocraft_env::morphology::DesignSpace;
use robocraft_env::standing::standing_data;
use robocraft_env::{CompiledRobot, robots};
use robocraft_render::encode::{Palette, decode_gif, write_gif};
use robocraft_render::video::{VideoOptions, camera_for, record_episode, render_frames};
use robocraft_render::{RgbImage, Scene, SceneOptions, Style, View};

fn keep(img: &RgbImage, name: &str) {
    if let Some(dir) = std::env::var_os("ROBOCRAFT_RENDER_TEST_OUT") {
        let path = PathBuf::from(dir).join(name);
        img.save_png(&path).unwrap();
    }
}

/// Number of pixels in which two pictures of one size differ.
fn differing(a: &RgbImage, b: &RgbImage) -> usize {
    assert_eq!((a.width, a.height), (b.width, b.height));
    a.data
        .chunks_exact(3)
        .zip(b.data.chunks_exact(3))
        .filter(|(p, q)| p != q)
        .count()
}

fn robot_pixel(p: [u8; 3]) -> bool {
    p.iter().any(|&c| c > 8)
}

/// bez1's standing pose drawn by a scene of `style` from the side.
fn standing(
    robot: &CompiledRobot,
    path: &std::path::Path,
    style: Style,
    reference: f64,
) -> (Scene, RgbImage) {
    let mut options = SceneOptions::new(reference);
    options.style = style;
    let mut scene = Scene::from_file(path, options).unwrap();
    let data = standing_data(robot);
    scene.set_qpos(data.qpos()).unwrap();
    let camera = scene.camera(View::Side);
    let img = scene.render(&camera).unwrap();
    (scene, img)
}

#[test]
fn standing_robot_covers_a_plausible_area_and_its_height_matches_the_camera_scale() {
    for name in ["bez1", "sigmaban"] {
        let robot = robots::compile(name).unwrap();
        let profile = robot.profile.clone();
        let h_ref = profile.standing_head_height;
        let (scene, img) = standing(&robot, &profile.mjcf_path(), Style::Plain, h_ref);
        keep(&img, &format!("{name}_standing_plain.png"));
        let (w, h) = (img.width as f64, img.height as f64);
        let share = img.count(robot_pixel) as f64 / (w * h);
        assert!(
            (0.01..0.35).contains(&share),
            "{name}: the robot covers {:.1} % of the picture",
            100.0 * share
        );
        let (_, y0, _, y1) = img.bounding_box(robot_pixel).expect("robot pixels");
        let camera = scene.camera(View::Side);
        let measured = (y1 - y0 + 1) as f64 / camera.pixels_per_metre(img.height);
        // The side camera looks down: the robot's height in the picture is
        // its extent along the camera's up direction (heights × cos 18°,
        // plus depth × sin 18°), from the model's geom boxes.
        let (lo, hi) = scene.robot_extent_along(camera.up());
        let expected = hi - lo;
        let err = (measured - expected).abs() / expected;
        eprintln!(
            "{name}: the picture shows {measured:.3} m, the model {expected:.3} m ({:.1} %)",
            100.0 * err
        );
        assert!(
            err < 0.10,
            "{name}: the picture shows {measured:.3} m, the model is {expected:.3} m tall ({:.1} %)",
            100.0 * err
        );
        // The studio picture of the same state shows the floor grid around the robot.
        let (_, studio) = standing(&robot, &profile.mjcf_path(), Style::Studio, h_ref);
        keep(&studio, &format!("{name}_standing_studio.png"));
        let mut again = Scene::from_file(&profile.mjcf_path(), SceneOptions::new(h_ref)).unwrap();
        again.set_qpos(standing_data(&robot).qpos()).unwrap();
        keep(
            &robocraft_render::stills(&mut again, &View::ALL).unwrap(),
            &format!("{name}_stills.png"),
        );
        let bottom: Vec<[u8; 3]> = (0..img.width)
            .map(|x| studio.get(x, img.height - 3))
            .collect();
        let distinct: std::collections::HashSet<_> = bottom.iter().collect();
        assert!(
            distinct.len() > 2,
            "{name}: the floor shows no grid at the bottom of the picture"
        );
        assert!(differing(&studio, &img) > 1000);
    }
}

#[test]
fn thigh_scaled_by_1_2_renders_taller_than_by_0_8() {
    let profile = Arc::new(robots::resolve("bez1").unwrap());
    let space = DesignSpace::from_profile(profile.clone()).unwrap();
    let h_ref = profile.standing_head_height;
    let mut shots = Vec::new();
    for s in [0.8, 1.2] {
        // bez1's thigh is the link group `hip_pitch` (bodies left/right_hip_pitch).
        let point = space.point_from(&[("hip_pitch.scale_z", s)]).unwrap();
        let robot = space.compile(&point).unwrap();
        let mut spec = space.spec_for(&point).unwrap();
        let mut options = SceneOptions::new(h_ref);
        options.style = Style::Plain;
        let mut scene = Scene::from_spec(&mut spec, "bez1 morphology", options).unwrap();
        scene.set_qpos(standing_data(&robot).qpos()).unwrap();
        let img = scene.render(&scene.camera(View::Side)).unwrap();
        keep(&img, &format!("bez1_thigh_{s}.png"));
        let (_, y0, _, y1) = img.bounding_box(robot_pixel).unwrap();
        shots.push((img, y1 - y0 + 1));
    }
    assert!(
        differing(&shots[0].0, &shots[1].0) > 100,
        "the two morphologies render alike"
    );
    assert!(
        shots[1].1 > shots[0].1,
        "thigh 1.2 is {} px tall, thigh 0.8 {} px",
        shots[1].1,
        shots[0].1
    );
}

#[test]
fn video_has_a_frame_per_control_step_decodes_and_starts_with_the_still() {
    let robot = robots::compile("bez1").unwrap();
    let profile = robot.profile.clone();
    let mut config = FallRecoveryConfig::default();
    config.randomization.enabled = false;
    let mut env = FallRecoveryEnv::new(vec![robot.clone()], config.clone()).unwrap();
    let options = FallResetOptions {
        robot: Some(robot.clone()),
        fall: Some(FallId { seed: 7, index: 3 }),
        ..Default::default()
    };
    let n = 12;
    let mut zero = |_: &[f32]| vec![0.0f32; 5];
    let rec = record_episode(&mut env, 11, &options, Some(n), &mut zero).unwrap();
    assert_eq!(rec.qpos.len(), n);
    let mut scene_options = SceneOptions::new(profile.standing_head_height);
    scene_options.quality = robocraft_render::Quality::Video;
    let mut scene = Scene::from_file(&profile.mjcf_path(), scene_options).unwrap();
    let video = VideoOptions {
        overlay: false,
        ..Default::default()
    };
    let frames = render_frames(&mut scene, &rec, &video).unwrap();
    assert_eq!(frames.len(), n);
    let dir = tempfile::tempdir().unwrap();
    let gif = dir.path().join("getup.gif");
    write_gif(&frames, (100.0 * config.control_dt).round() as u16, &gif).unwrap();
    let decoded = decode_gif(&gif).unwrap();
    assert_eq!(decoded.frames.len(), n);
    assert!(
        decoded.delays.iter().all(|&d| d == 5),
        "{:?}",
        decoded.delays
    );
    // The still of the fall the episode starts from, by the video's camera.
    let fall = env.fall_cache().get(&robot, &config.falls, 7, 3).unwrap();
    let camera = camera_for(&mut scene, &rec, View::Side).unwrap();
    scene.set_qpos(&fall.qpos).unwrap();
    let still = scene.render(&camera).unwrap();
    keep(&still, "bez1_fall_still.png");
    keep(&decoded.frames[0], "bez1_video_frame0.png");
    let expected = Palette::from_images(&[&still]).apply(&still);
    assert!(
        decoded.frames[0] == expected,
        "the GIF's first frame differs from the still in {} pixels",
        differing(&decoded.frames[0], &expected)
    );
    let mean_err = decoded.frames[0]
        .data
        .iter()
        .zip(&still.data)
        .map(|(a, b)| (*a as f64 - *b as f64).abs())
        .sum::<f64>()
        / still.data.len() as f64;
    assert!(
        mean_err < 3.0,
        "the GIF's first frame is {mean_err:.2} levels off the still"
    );
    // The last frames differ from the first: the robot moved.
    assert!(
        differing(&decoded.frames[0], &decoded.frames[n - 1]) > 100,
        "the robot did not move"
    );
    // At a fixed rate: 12 steps of 50 ms are 0.6 s, 6 frames at 10 fps.
    let at10 = VideoOptions {
        fps: Some(10.0),
        overlay: true,
        ..Default::default()
    };
    assert_eq!(at10.frame_steps(&rec).unwrap(), vec![0, 2, 4, 6, 8, 10]);
}

/// Run by the next test in a child process whose EGL loader finds no vendor.
#[test]
fn child_render_without_egl() {
    if std::env::var_os("ROBOCRAFT_RENDER_NO_EGL_CHILD").is_none() {
        return;
    }
    let profile = robots::resolve("bez1").unwrap();
    let mut scene = Scene::from_file(
        &profile.mjcf_path(),
        SceneOptions::new(profile.standing_head_height),
    )
    .unwrap();
    let err = scene.render(&scene.camera(View::Side)).unwrap_err();
    println!("CHILD-ERROR: {err}");
}

#[test]
fn without_egl_rendering_fails_with_an_error_naming_the_packages() {
    let empty = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child_render_without_egl",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env("ROBOCRAFT_RENDER_NO_EGL_CHILD", "1")
        .env("__EGL_VENDOR_LIBRARY_DIRS", empty.path())
        .env("__EGL_VENDOR_LIBRARY_FILENAMES", "")
        .env("LD_LIBRARY_PATH", empty.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "the child failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout
        .lines()
        .find(|l| l.contains("CHILD-ERROR: "))
        .unwrap_or_else(|| panic!("no error line in: {stdout}"));
    assert!(line.contains("could not open an EGL context"), "{line}");
    assert!(line.contains("apt-get install libegl1"), "{line}");
    assert!(line.contains("scripts/setup-render.sh"), "{line}");
}
