//! `robocraft render` and `robocraft video` from the command line: the
//! files they write, and a clear error (naming the flag and value) for bad
//! input. Headless: MuJoCo's renderer on EGL with Mesa's llvmpipe.

mod common;

use std::process::Command;

use common::exe;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(exe()).args(args).output().unwrap()
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `robocraft` with `args` and checks that it succeeded (its stderr otherwise).
fn run_ok(args: &[&str]) {
    common::succeeded(run(args));
}

/// The arguments of a 320 × 240 video of bez1 getting up from fall 0:0 for
/// 0.5 s into `out`.
fn getup_video(out: &str) -> Vec<&str> {
    vec![
        "video",
        "--robot",
        "bez1",
        "--fall",
        "0:0",
        "--seconds",
        "0.5",
        "--width",
        "320",
        "--height",
        "240",
        "--out",
        out,
    ]
}

#[test]
fn render_writes_both_views_and_a_comparison() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let still = tmp.path().join("bez1.png");
    run_ok(&[
        "render",
        "--robot",
        "bez1",
        "--pose",
        "fall:0:1",
        "--out",
        still.to_str().unwrap(),
    ]);
    let img = robocraft_render::RgbImage::load_png(&still).unwrap();
    // Two 640 x 480 views side by side, 4 pixels apart.
    assert_eq!((img.width, img.height), (1284, 480));

    let morph = tmp.path().join("tall.xml");
    run_ok(&[
        "morph",
        "--robot",
        "bez1",
        "--set",
        "knee.scale_z=1.2",
        "--out",
        morph.to_str().unwrap(),
    ]);
    let cmp = tmp.path().join("cmp.png");
    run_ok(&[
        "render",
        "--robot",
        "bez1",
        "--morphology",
        morph.to_str().unwrap(),
        "--compare",
        "--view",
        "side",
        "--width",
        "320",
        "--height",
        "240",
        "--out",
        cmp.to_str().unwrap(),
    ]);
    let img = robocraft_render::RgbImage::load_png(&cmp).unwrap();
    // Initial, optimised, and the initial's outline over the optimised.
    assert_eq!(img.width, 3 * 320 + 2 * 4);
    assert!(img.height > 240, "no caption under the pictures");
    let outline = img.count(|p| p == robocraft_render::OUTLINE_INK);
    assert!(
        outline > 100,
        "no outline of the initial design: {outline} pixels"
    );
}

#[test]
fn video_writes_a_gif_of_one_frame_per_control_step_and_a_filmstrip() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let gif = tmp.path().join("getup.gif");
    let strip = tmp.path().join("strip.png");
    let mut args = getup_video(gif.to_str().unwrap());
    args.extend(["--filmstrip", strip.to_str().unwrap()]);
    run_ok(&args);
    let decoded = robocraft_render::encode::decode_gif(&gif).unwrap();
    // 0.5 s at 20 Hz: 10 control steps, 10 frames of 5/100 s.
    assert_eq!(decoded.frames.len(), 10);
    assert!(decoded.delays.iter().all(|&d| d == 5));
    let img = robocraft_render::RgbImage::load_png(&strip).unwrap();
    assert_eq!(img.width, 8 * 160 + 7 * 4);
}

#[test]
fn bad_render_and_video_input_is_a_clear_error() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let png = tmp.path().join("x.png");
    let png = png.to_str().unwrap();
    let gif = tmp.path().join("x.gif");
    let gif = gif.to_str().unwrap();
    // `render` and `video` of bez1 with `extra` arguments, into x.png and x.gif.
    let render =
        |extra: &[&'static str]| [&["render", "--robot", "bez1"], extra, &["--out", png]].concat();
    let video =
        |extra: &[&'static str]| [&["video", "--robot", "bez1"], extra, &["--out", gif]].concat();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (render(&["--pose", "lying"]), "--pose 'lying'"),
        (render(&["--pose", "fall:x:1"]), "expected SEED:N"),
        (render(&["--view", "top"]), "--view 'top'"),
        (vec!["render", "--robot", "bez1", "--out", gif], "PNG"),
        (render(&["--compare"]), "--compare"),
        (render(&["--morphology", "/no/such.xml"]), "/no/such.xml"),
        (render(&["--run", "/no/such/run"]), "best.xml"),
        (render(&["--width", "5"]), "width = 5"),
        (
            vec!["render", "--robot", "no_such_robot", "--out", png],
            "no_such_robot",
        ),
        (video(&["--fall", "3"]), "--fall '3'"),
        (
            vec!["video", "--robot", "bez1", "--out", png],
            ".gif or an .mp4",
        ),
        (video(&["--fps", "0", "--seconds", "0.2"]), "--fps = 0"),
        (video(&["--view", "top"]), "--view 'top'"),
        (video(&["--policy", "/no/such/policy"]), "/no/such/policy"),
    ];
    for (args, needle) in cases {
        let out = run(&args);
        let err = stderr(&out);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            err.contains("robocraft: error:"),
            "{args:?}: not a clear error: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        assert!(err.contains(needle), "{args:?}: '{needle}' not in: {err}");
    }
}

#[test]
fn video_writes_an_mp4_where_ffmpeg_is_installed() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let mp4 = tmp.path().join("getup.mp4");
    let out = run(&getup_video(mp4.to_str().unwrap()));
    if !robocraft_render::encode::ffmpeg_available() {
        // Without ffmpeg: a clear error that says what to do.
        assert!(!out.status.success());
        assert!(stderr(&out).contains("ffmpeg"), "{}", stderr(&out));
        eprintln!("skipping the MP4 check: ffmpeg is not installed");
        return;
    }
    assert!(out.status.success(), "{}", stderr(&out));
    let bytes = std::fs::read(&mp4).unwrap();
    assert!(bytes.len() > 1000 && &bytes[4..8] == b"ftyp", "not an MP4");
}
