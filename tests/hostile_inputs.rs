//! The hostile-input corpus (issue 22): a table of bad inputs, each run
//! through the `robocraft` binary with a per-case timeout, each with the
//! error text it must produce. A case fails on exit 0 (silent acceptance),
//! on a panic (exit 101 or "panicked" in its output), on a hang (killed at
//! its timeout), on any other exit than 1, or when its stderr lacks a
//! needle. The fixtures (robots with edited MJCF and profiles, configs,
//! checkpoints of other widths, a corrupted checkpoint, a small finished
//! training run and damaged copies of it) are written into a temp folder.
//!
//! Classes: MJCF physics, robot profiles, training configs, CLI budgets and
//! flags, checkpoints, resume folders, `morph --set` values; the co-design
//! CLI with bad robots, MJCF files and policies (its own config is covered
//! by `tests/codesign_run.rs`). The corpus size is checked (at least 60).

mod common;

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use robocraft_agents::run::save_agent;
use robocraft_agents::{Agent, AgentConfig};

/// One bad input.
struct Case {
    name: String,
    args: Vec<String>,
    /// Texts stderr must contain, all of them.
    needles: Vec<String>,
    /// Seconds before the case counts as a hang.
    timeout: u64,
}

/// What a case did.
struct Outcome {
    code: Option<i32>,
    stderr: String,
    stdout: String,
    seconds: f64,
    hung: bool,
}

/// Runs the binary with `args` in `cwd`, output to files (no pipe can fill
/// up), killing it after `timeout` seconds.
fn run_binary(cwd: &Path, args: &[String], timeout: u64, tag: &str) -> Outcome {
    let out_path = cwd.join(format!("{tag}.stdout"));
    let err_path = cwd.join(format!("{tag}.stderr"));
    let started = Instant::now();
    let mut child = Command::new(common::exe())
        .args(args)
        .current_dir(cwd)
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .expect("the robocraft binary starts");
    let mut hung = false;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if started.elapsed() > Duration::from_secs(timeout) {
            let _ = child.kill();
            let _ = child.wait();
            hung = true;
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let read = |p: &Path| {
        let mut s = String::new();
        if let Ok(mut f) = std::fs::File::open(p) {
            let _ = f.read_to_string(&mut s);
        }
        s
    };
    Outcome {
        code: status.and_then(|s| s.code()),
        stderr: read(&err_path),
        stdout: read(&out_path),
        seconds: started.elapsed().as_secs_f64(),
        hung,
    }
}

/// Why a case's outcome is not the clear error it must be, if it is not.
fn judge(c: &Case, o: &Outcome) -> Option<String> {
    let all = format!("{}{}", o.stdout, o.stderr);
    if o.hung {
        return Some(format!("hung: killed after {} s", c.timeout));
    }
    if o.code == Some(101) || all.contains("panicked") {
        return Some(format!("panicked (exit {:?})", o.code));
    }
    if o.code == Some(0) {
        return Some("accepted silently (exit 0)".into());
    }
    if o.code != Some(1) {
        return Some(format!("exit {:?}, not 1", o.code));
    }
    if o.stderr.matches("(os error").count() > 1 {
        return Some("an OS error printed twice".into());
    }
    let missing: Vec<&String> = c
        .needles
        .iter()
        .filter(|n| !o.stderr.contains(*n))
        .collect();
    if !missing.is_empty() {
        return Some(format!("stderr lacks {missing:?}"));
    }
    None
}

/// Runs every case in `root` (its output files tagged `<tag><k>`), printing
/// a line a case (its time, its name padded to `name_width`, and its
/// verdict or its last stderr line) and then the total time; what failed,
/// a text a failing case that names it.
fn run_cases(root: &Path, cases: &[Case], tag: &str, name_width: usize) -> Vec<String> {
    let mut failures = Vec::new();
    let started = Instant::now();
    for (k, c) in cases.iter().enumerate() {
        let o = run_binary(root, &c.args, c.timeout, &format!("{tag}{k}"));
        let verdict = judge(c, &o);
        let last = o.stderr.lines().last().unwrap_or("");
        println!(
            "{:>5.1} s  {:<name_width$} {}",
            o.seconds,
            c.name,
            verdict.as_deref().unwrap_or(last)
        );
        if let Some(v) = verdict {
            failures.push(format!(
                "{}: {v}\n    args: {:?}\n    stderr: {}",
                c.name,
                c.args,
                o.stderr.trim()
            ));
        }
    }
    println!(
        "{} cases in {:.0} s",
        cases.len(),
        started.elapsed().as_secs_f64()
    );
    failures
}

/// Fails with every failure of [`run_cases`] where there is one.
fn assert_none_failed(failures: &[String], cases: usize) {
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases,
        failures.join("\n")
    );
}

// ---------------------------------------------------------------- fixtures

fn bez1() -> (String, String) {
    let dir = robocraft_env::robots::assets_dir().join("robots/bez1");
    (
        std::fs::read_to_string(dir.join("bez1.xml")).unwrap(),
        std::fs::read_to_string(dir.join("profile.toml")).unwrap(),
    )
}

/// Writes a copy of bez1 named `name` under `root`, its MJCF and profile
/// edited by `(from, to)` replacements (each must match), and returns the
/// profile's path as a string.
fn robot(
    root: &Path,
    name: &str,
    xml_edits: &[(&str, &str)],
    profile_edits: &[(&str, &str)],
) -> String {
    let (mut xml, mut profile) = bez1();
    for (from, to) in xml_edits {
        assert!(xml.contains(from), "{name}: the MJCF has no '{from}'");
        xml = xml.replace(from, to);
    }
    profile = profile.replacen("name = \"bez1\"", &format!("name = \"{name}\""), 1);
    for (from, to) in profile_edits {
        assert!(
            profile.contains(from),
            "{name}: the profile has no '{from}'"
        );
        profile = profile.replace(from, to);
    }
    let dir = root.join("robots").join(name);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("bez1.xml"), xml).unwrap();
    let p = dir.join("profile.toml");
    std::fs::write(&p, profile).unwrap();
    p.display().to_string()
}

/// An untrained CrossQ agent of [16, 16] networks for `obs_dim`-d
/// observations and actions within `low..high`.
fn agent_16(obs_dim: usize, low: Vec<f32>, high: Vec<f32>) -> Agent {
    let mut config = AgentConfig::crossq();
    config.actor_hidden = vec![16, 16];
    config.critic_hidden = vec![16, 16];
    config.threads = 1;
    Agent::new(config, obs_dim, low, high).unwrap()
}

/// An untrained agent of other widths (a pendulum's 3-d observation, 1-d action).
fn pendulum_policy(dir: &Path) -> String {
    let agent = agent_16(3, vec![-2.0], vec![2.0]);
    let p = dir.join("pendulum");
    save_agent(&agent, &p).unwrap();
    p.display().to_string()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap();
        }
    }
}

fn write(path: &Path, text: &str) -> String {
    std::fs::write(path, text).unwrap();
    path.display().to_string()
}

#[test]
fn hostile_inputs_give_clear_errors() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    let s = |p: &Path| p.display().to_string();

    // Policies: the right widths, other widths, a corrupted one.
    let small = s(&common::small_policy(root, "small", 0));
    let pendulum = pendulum_policy(root);
    let corrupt = root.join("corrupt");
    copy_dir(Path::new(&small), &corrupt);
    let weights = corrupt.join("weights.safetensors");
    let mut bytes = std::fs::read(&weights).unwrap();
    let n = bytes.len();
    bytes[n - 3] ^= 0x55;
    std::fs::write(&weights, bytes).unwrap();
    let corrupt = s(&corrupt);

    // A checkpoint whose actor holds a NaN weight (its hashes are right).
    let nan_policy = {
        let v = 2.0 * std::f32::consts::PI;
        let mut agent = agent_16(27, vec![-v; 5], vec![v; 5]);
        agent.actor_mut().params_mut()[3] = f32::NAN;
        let p = root.join("nan_policy");
        save_agent(&agent, &p).unwrap();
        s(&p)
    };

    // A small finished training run, and the config it was made with.
    let tiny_text = common::TinyTrain {
        total_steps: 120,
        checkpoint_every: 60,
        buffer_size: 1000,
        log_every: 30,
        pool_size: 2,
    }
    .toml();
    let tiny = write(&root.join("tiny.toml"), &tiny_text);
    let run = root.join("run");
    let o = run_ok(root, &["train", "--config", &tiny, "--out", &s(&run)]);
    assert!(
        run.join("checkpoints/step_0000000120/trainer.json")
            .is_file(),
        "{o}"
    );
    let damaged = |name: &str, damage: &dyn Fn(&Path)| {
        let d = root.join(name);
        copy_dir(&run, &d);
        damage(&d);
        s(&d)
    };
    let no_config = damaged("no_config", &|d| {
        std::fs::remove_file(d.join("config.toml")).unwrap()
    });
    let edited = damaged("edited", &|d| {
        let t = std::fs::read_to_string(d.join("config.toml")).unwrap();
        let t = t.replace("seed = 0", "seed = 7");
        std::fs::write(d.join("config.toml"), t).unwrap();
    });
    let edited_config = root.join("edited_config.toml");
    std::fs::copy(Path::new(&edited).join("config.toml"), &edited_config).unwrap();
    let edited_config = s(&edited_config);
    let no_trainer = damaged("no_trainer", &|d| {
        std::fs::remove_file(d.join("checkpoints/step_0000000120/trainer.json")).unwrap()
    });
    let bad_replay = damaged("bad_replay", &|d| {
        let p = d.join("checkpoints/step_0000000120/replay.safetensors");
        let mut b = std::fs::read(&p).unwrap();
        let n = b.len();
        b[n / 2] ^= 0xff;
        std::fs::write(&p, b).unwrap();
    });
    let no_checkpoints = damaged("no_checkpoint_state", &|d| {
        for step in ["step_0000000060", "step_0000000120"] {
            let c = d.join("checkpoints").join(step);
            let _ = std::fs::remove_file(c.join("trainer.json"));
            let _ = std::fs::remove_file(c.join("replay.safetensors"));
        }
        std::fs::remove_file(d.join("checkpoints/latest")).unwrap();
    });

    // Robots with bad MJCF physics or profiles, most of them one edit away from bez1.
    let mjcf_edit = |name: &str, from: &str, to: &str| robot(root, name, &[(from, to)], &[]);
    let profile_edit = |name: &str, from: &str, to: &str| robot(root, name, &[], &[(from, to)]);
    let opt = "<option noslip_iterations=\"1\"/>";
    let with_opt = |name: &str, attrs: &str| {
        mjcf_edit(
            name,
            opt,
            &format!("<option {attrs} noslip_iterations=\"1\"/>"),
        )
    };
    let ts0 = with_opt("ts0", "timestep=\"0\"");
    let ts_neg = with_opt("ts_neg", "timestep=\"-0.002\"");
    let ts_tiny = with_opt("ts_tiny", "timestep=\"1e-9\"");
    let ts_big = with_opt("ts_big", "timestep=\"0.2\"");
    let ts_over_control = with_opt("ts_over_control", "timestep=\"0.08\"");
    let gravity_nan = with_opt("gravity_nan", "gravity=\"0 0 nan\"");
    let bicep = "<body name=\"left_bicep\" pos=\"-0.0157 0.0725 0\">";
    let pos_nan = mjcf_edit(
        "pos_nan",
        bicep,
        "<body name=\"left_bicep\" pos=\"-0.0157 nan 0\">",
    );
    let pos_inf = mjcf_edit(
        "pos_inf",
        bicep,
        "<body name=\"left_bicep\" pos=\"inf 0.0725 0\">",
    );
    let gain = "gainprm=\"12.5\" biasprm=\"0 -12.5\"";
    let gain_nan = mjcf_edit("gain_nan", gain, "gainprm=\"nan\" biasprm=\"0 -12.5\"");
    let bias_inf = mjcf_edit("bias_inf", gain, "gainprm=\"12.5\" biasprm=\"0 -inf\"");
    // Finite values, but a joint spring far too stiff for a 2 ms step: every fall diverges.
    let stiff = mjcf_edit(
        "stiff",
        "damping=\"0.3\"",
        "damping=\"0.3\" stiffness=\"1e12\"",
    );
    let mass_nan = mjcf_edit("mass_nan", "mass=\"1.529\"", "mass=\"nan\"");
    let damping_nan = mjcf_edit("damping_nan", "damping=\"0.3\"", "damping=\"nan\"");
    let damping_neg = mjcf_edit("damping_neg", "damping=\"0.3\"", "damping=\"-0.3\"");
    let range_inv = mjcf_edit(
        "range_inv",
        "range=\"-1.309 0.524\" axis=\"0 0 -1\"",
        "range=\"0.524 -1.309\" axis=\"0 0 -1\"",
    );
    let ctrl_inv = mjcf_edit(
        "ctrl_inv",
        "joint=\"left_knee\" ctrlrange=\"0 2.793\"",
        "joint=\"left_knee\" ctrlrange=\"2.793 0\"",
    );
    let force_inv = mjcf_edit(
        "force_inv",
        "forcerange=\"-2.5 2.5\"",
        "forcerange=\"2.5 -2.5\"",
    );
    let no_free = mjcf_edit("no_free", "<joint name=\"root\" type=\"free\"/>", "");
    let truncated = mjcf_edit("truncated", "</mujoco>", "");
    let missing_mjcf = profile_edit("missing_mjcf", "mjcf = \"bez1.xml\"", "mjcf = \"nope.xml\"");

    // Robots with bad profiles.
    let gyro1 = robot(
        root,
        "gyro1",
        &[(
            "<gyro site=\"torso\" name=\"gyro\"/>",
            "<gyro site=\"torso\" name=\"gyro\"/>\n    <jointpos name=\"knee_angle\" joint=\"left_knee\"/>",
        )],
        &[("gyro = \"gyro\"", "gyro = \"knee_angle\"")],
    );
    let gyro_accel = profile_edit("gyro_accel", "gyro = \"gyro\"", "gyro = \"accelerometer\"");
    let gyro_missing = profile_edit("gyro_missing", "gyro = \"gyro\"", "gyro = \"imu\"");
    let dup = profile_edit("dup", "    \"right_knee\",", "    \"left_knee\",");
    let dup_left = profile_edit("dup_left", "    \"left_elbow\",", "    \"left_knee\",");
    let right_is_left = profile_edit(
        "right_is_left",
        "right = [\n    \"right_elbow\",\n    \"right_shoulder_pitch\",\n    \"right_hip_pitch\",\n    \"right_knee\",\n    \"right_ankle_pitch\",\n]",
        "right = [\n    \"left_elbow\",\n    \"left_shoulder_pitch\",\n    \"left_hip_pitch\",\n    \"left_knee\",\n    \"left_ankle_pitch\",\n]",
    );
    let misspelt_roll = profile_edit(
        "misspelt_roll",
        "\"left_shoulder_roll\",",
        "\"left_sholder_roll\",",
    );
    let target_nan = profile_edit("target_nan", "    -0.08726646259971647,", "    nan,");
    let target_huge = profile_edit("target_huge", "    -0.08726646259971647,", "    1e9,");
    let target_extra = profile_edit(
        "target_extra",
        "    0.08726646259971647,\n]",
        "    0.08726646259971647,\n    0.1,\n]",
    );
    let roll_extra = robot(
        root,
        "roll_extra",
        &[],
        &[
            (
                "    \"right_shoulder_roll\",\n]",
                "    \"right_shoulder_roll\",\n    \"head_yaw\",\n]",
            ),
            (
                "    0.08726646259971647,\n]",
                "    0.08726646259971647,\n    0.0,\n]",
            ),
        ],
    );
    let left_extra = profile_edit(
        "left_extra",
        "    \"left_ankle_pitch\",\n]",
        "    \"left_ankle_pitch\",\n    \"left_hip_yaw\",\n]",
    );
    let left_short = profile_edit("left_short", "    \"left_ankle_pitch\",\n]", "]");
    let empty_name = profile_edit("empty_name", "name = \"empty_name\"", "name = \"\"");
    let empty_actuator = profile_edit("empty_actuator", "    \"left_knee\",", "    \"\",");
    let missing_actuator = profile_edit(
        "missing_actuator",
        "    \"left_knee\",",
        "    \"left_kneee\",",
    );
    let not_joint_actuator =
        profile_edit("missing_site", "camera = \"camera\"", "camera = \"eye\"");
    let unknown_field = profile_edit(
        "unknown_field",
        "free_joint = \"root\"",
        "free_joint = \"root\"\ncolour = \"red\"",
    );
    let misspelt_field = profile_edit(
        "misspelt_field",
        "standing_head_height = 0.48084",
        "standing_head_heigth = 0.48084",
    );
    let wrong_type = profile_edit(
        "wrong_type",
        "standing_head_height = 0.48084",
        "standing_head_height = \"tall\"",
    );
    let height_nan = profile_edit(
        "height_nan",
        "standing_head_height = 0.48084",
        "standing_head_height = nan",
    );
    let toml_syntax = profile_edit(
        "toml_syntax",
        "free_joint = \"root\"",
        "free_joint = = \"root\"",
    );
    let bounds_inv = profile_edit(
        "bounds_inv",
        "size = [\n    0.8,\n    1.2,\n]",
        "size = [\n    1.2,\n    0.8,\n]",
    );
    let bounds_long = profile_edit(
        "bounds_long",
        "mass = [\n    0.8,\n    1.2,\n]",
        "mass = [\n    0.8,\n    1.2,\n    1.5,\n]",
    );
    let free_not_free = profile_edit(
        "free_not_free",
        "free_joint = \"root\"",
        "free_joint = \"left_knee\"",
    );

    // Training configs.
    let cfg = |name: &str, text: &str| write(&root.join(format!("{name}.toml")), text);
    let cfg_unknown = cfg("cfg_unknown", "totl_steps = 5\n");
    let cfg_env_unknown = cfg("cfg_env_unknown", "[env]\nepisode_secs = 5\n");
    let cfg_trainer_unknown = cfg("cfg_trainer_unknown", "[trainer]\nlearnng_starts = 5\n");
    let cfg_section_unknown = cfg("cfg_section_unknown", "[searchers.evo]\npopulaton = 5\n");
    let cfg_dt = cfg("cfg_dt", "[env]\ncontrol_dt = 1e-9\n");
    let cfg_long = cfg("cfg_long", "[env]\nepisode_seconds = 1e9\n");
    let cfg_short = cfg("cfg_short", "[env]\nepisode_seconds = 1e-9\n");
    let cfg_settle = cfg("cfg_settle", "[env.falls]\nsettle_seconds = 1e9\n");
    let cfg_drop = cfg("cfg_drop", "[env.falls]\ndrop_height = 100.0\n");
    let cfg_envs = cfg("cfg_envs", "num_envs = 0\n");
    let cfg_lr = cfg("cfg_lr", "[agent]\nlr = nan\n");
    let cfg_syntax = cfg("cfg_syntax", "total_steps = = 3\n");
    let cfg_type = cfg("cfg_type", "total_steps = \"many\"\n");
    let cfg_steps = cfg("cfg_steps", "total_steps = 0\n");
    let cfg_pool = cfg("cfg_pool", "[env.falls]\npool_size = 0\n");
    let cfg_range_long = cfg(
        "cfg_range_long",
        "[env.randomization]\nfloor_friction = [0.5, 1.0, 2.0]\n",
    );
    let cfg_range_short = cfg("cfg_range_short", "[env.falls]\nstanding_crouch = [0.1]\n");
    let cfg_range_inv = cfg(
        "cfg_range_inv",
        "[env.randomization]\ntrunk_mass = [1.2, 0.8]\n",
    );

    let out = |name: &str| s(&root.join("out").join(name));
    let roll = |p: &str| {
        vec![
            "rollout",
            "--robot",
            p,
            "--episodes",
            "1",
            "--episode-seconds",
            "0.1",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>()
    };
    let mut cases: Vec<Case> = Vec::new();
    let mut add = |name: &str, args: Vec<String>, needles: &[&str]| {
        cases.push(Case {
            name: name.into(),
            args,
            needles: needles.iter().map(|s| s.to_string()).collect(),
            timeout: 90,
        })
    };
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    // The invocations many cases share.
    let rollout_bez1 = |extra: &[&str]| v(&[&["rollout", "--robot", "bez1"], extra].concat());
    let eval_bez1 = |policy: &str, extra: &[&str]| {
        v(&[&["eval", "--policy", policy, "--robot", "bez1"], extra].concat())
    };
    let codesign_with = |robot: &str, policy: &str, o: &str| {
        v(&[
            "codesign",
            "--robot",
            robot,
            "--policy",
            policy,
            "--out",
            &out(o),
        ])
    };

    // MJCF physics.
    add(
        "mjcf timestep 0",
        roll(&ts0),
        &["<option timestep> = 0 s", "[0.00001, 0.1]"],
    );
    add(
        "mjcf negative timestep",
        roll(&ts_neg),
        &["<option timestep> = -0.002 s"],
    );
    add(
        "mjcf timestep 1e-9",
        roll(&ts_tiny),
        &["<option timestep> = 0.000000001 s"],
    );
    add(
        "mjcf timestep 0.2",
        roll(&ts_big),
        &["<option timestep> = 0.2 s"],
    );
    add(
        "mjcf timestep over the control period",
        roll(&ts_over_control),
        &["longer than the control period", "control_dt = 0.05"],
    );
    add("mjcf NaN gravity", roll(&gravity_nan), &["gravity"]);
    add(
        "mjcf NaN body pos",
        roll(&pos_nan),
        &["body 'left_bicep' has pos", "NaN"],
    );
    add(
        "mjcf inf body pos",
        roll(&pos_inf),
        &["body 'left_bicep' has pos", "inf"],
    );
    add("mjcf NaN servo gain", roll(&gain_nan), &["gainprm", "NaN"]);
    add("mjcf inf servo bias", roll(&bias_inf), &["biasprm", "inf"]);
    add(
        "mjcf a spring too stiff diverges",
        roll(&stiff),
        &["diverged at physics step", "robot stiff (model "],
    );
    add("mjcf NaN mass", roll(&mass_nan), &["mass"]);
    add("mjcf NaN damping", roll(&damping_nan), &["damping NaN"]);
    add("mjcf negative damping", roll(&damping_neg), &["damping"]);
    add(
        "mjcf inverted joint range",
        roll(&range_inv),
        &["joint 'left_hip_yaw' has range [0.524, -1.309]"],
    );
    add(
        "mjcf inverted ctrlrange",
        roll(&ctrl_inv),
        &["actuator 'left_knee' has ctrlrange [2.793, 0]"],
    );
    add(
        "mjcf inverted forcerange",
        roll(&force_inv),
        &["forcerange [2.5, -2.5]"],
    );
    add("mjcf no free joint", roll(&no_free), &["no free joint"]);
    add(
        "mjcf truncated xml",
        roll(&truncated),
        &["MuJoCo could not load"],
    );
    add(
        "mjcf missing file",
        roll(&missing_mjcf),
        &["nope.xml", "file not found"],
    );
    add(
        "space of a NaN model",
        v(&["space", "--robot", &pos_nan]),
        &["body 'left_bicep' has pos"],
    );
    add(
        "morph of a timestep-0 model",
        v(&["morph", "--robot", &ts0, "--out", &out("m.xml")]),
        &["<option timestep> = 0 s"],
    );
    add(
        "eval on an inverted range",
        v(&[
            "eval",
            "--policy",
            &small,
            "--robot",
            &range_inv,
            "--episodes",
            "1",
        ]),
        &["has range [0.524, -1.309]"],
    );
    add(
        "train on a NaN model",
        v(&[
            "train",
            "--config",
            &tiny,
            "--robots",
            &gain_nan,
            "--out",
            &out("t_nan"),
        ]),
        &["gainprm"],
    );
    add(
        "codesign on a timestep-0 model",
        codesign_with(&ts0, &small, "c_ts0"),
        &["<option timestep> = 0 s"],
    );
    add(
        "codesign on a NaN model",
        codesign_with(&pos_nan, &small, "c_nan"),
        &["body 'left_bicep' has pos"],
    );

    // Profiles.
    add(
        "profile gyro of 1 value",
        roll(&gyro1),
        &["sensor 'knee_angle'", "sensors.gyro", "of 1 values"],
    );
    add(
        "profile gyro is an accelerometer",
        roll(&gyro_accel),
        &["sensors.gyro", "mjSENS_ACCELEROMETER"],
    );
    add(
        "profile gyro missing",
        roll(&gyro_missing),
        &["sensor 'imu'", "sensors.gyro"],
    );
    add(
        "profile duplicated actuator",
        roll(&dup),
        &["actuators.right[3]", "'left_knee'", "actuators.left[3]"],
    );
    add(
        "profile duplicated left actuator",
        roll(&dup_left),
        &["actuators.left[3]", "actuators.left[0]"],
    );
    add(
        "profile right equals left",
        roll(&right_is_left),
        &["'actuators.left' and 'actuators.right' are equal"],
    );
    add(
        "profile misspelt shoulder roll",
        roll(&misspelt_roll),
        &["left_sholder_roll", "actuators.shoulder_roll[0]"],
    );
    add(
        "profile NaN shoulder target",
        roll(&target_nan),
        &["shoulder_roll_targets[0]", "NaN"],
    );
    add(
        "profile huge shoulder target",
        roll(&target_huge),
        &["shoulder_roll_targets[0]", "1000000000"],
    );
    add(
        "profile extra shoulder target",
        roll(&target_extra),
        &["shoulder_roll_targets", "3 values"],
    );
    add(
        "profile three shoulder rolls",
        roll(&roll_extra),
        &["lists 3 actuators"],
    );
    add(
        "profile six left actuators",
        roll(&left_extra),
        &["left_extra", "expected a list of 5 values, found 6"],
    );
    add(
        "profile four left actuators",
        roll(&left_short),
        &["left_short", "expected a list of 5 values, found 4"],
    );
    add(
        "profile empty name",
        roll(&empty_name),
        &["field 'name'", "non-empty"],
    );
    add(
        "profile empty actuator name",
        roll(&empty_actuator),
        &["actuators.left[3]", "is empty"],
    );
    add(
        "profile missing actuator",
        roll(&missing_actuator),
        &["actuator 'left_kneee'", "actuators.left[3]"],
    );
    add(
        "profile missing site",
        roll(&not_joint_actuator),
        &["site 'eye'", "sites.camera"],
    );
    add(
        "profile unknown field",
        roll(&unknown_field),
        &["unknown field `colour`", "(line "],
    );
    add(
        "profile misspelt field",
        roll(&misspelt_field),
        &["standing_head_heigth"],
    );
    add(
        "profile wrong type",
        roll(&wrong_type),
        &["standing_head_height", "(line "],
    );
    add(
        "profile NaN head height",
        roll(&height_nan),
        &["standing_head_height", "NaN"],
    );
    add("profile TOML syntax", roll(&toml_syntax), &["(line "]);
    add(
        "profile inverted design bounds",
        v(&["space", "--robot", &bounds_inv]),
        &["design bound 'size' = [1.2, 0.8]"],
    );
    add(
        "profile free joint not free",
        roll(&free_not_free),
        &["'left_knee'", "free_joint"],
    );
    add(
        "profile design bound of three values",
        v(&["space", "--robot", &bounds_long]),
        &["expected a list of 2 values, found 3"],
    );
    add(
        "unknown robot",
        v(&["rollout", "--robot", "no_such_robot", "--episodes", "1"]),
        &["unknown robot 'no_such_robot'"],
    );
    add(
        "codesign with a bad profile",
        codesign_with(&dup, &small, "c_dup"),
        &["actuators.right[3]"],
    );
    add(
        "codesign with a 1-d gyro",
        codesign_with(&gyro1, &small, "c_gyro"),
        &["sensors.gyro"],
    );

    // Training configs.
    let train_cfg = |c: &str, o: &str| v(&["train", "--config", c, "--out", &out(o)]);
    add(
        "config unknown key",
        train_cfg(&cfg_unknown, "c1"),
        &[
            "unknown field `totl_steps`",
            "(line 1, column 1: `totl_steps = 5`)",
        ],
    );
    add(
        "config unknown env key",
        train_cfg(&cfg_env_unknown, "c2"),
        &["unknown field `episode_secs`"],
    );
    add(
        "config unknown trainer key",
        train_cfg(&cfg_trainer_unknown, "c3"),
        &["unknown field `learnng_starts`"],
    );
    add(
        "config unknown section",
        train_cfg(&cfg_section_unknown, "c4"),
        &["unknown field `searchers`"],
    );
    add(
        "config control_dt 1e-9",
        train_cfg(&cfg_dt, "c5"),
        &["control_dt", "[0.001, 1]"],
    );
    add(
        "config episode 1e9 s",
        train_cfg(&cfg_long, "c6"),
        &["episode_seconds", "at most 3600"],
    );
    add(
        "config episode 1e-9 s",
        train_cfg(&cfg_short, "c7"),
        &["episode_seconds", "at least one control period"],
    );
    add(
        "config settle 1e9 s",
        train_cfg(&cfg_settle, "c8"),
        &["falls.settle_seconds", "at most 60"],
    );
    add(
        "config drop 100 m",
        train_cfg(&cfg_drop, "c9"),
        &["falls.drop_height"],
    );
    add("config no envs", train_cfg(&cfg_envs, "c10"), &["num_envs"]);
    add(
        "config NaN learning rate",
        train_cfg(&cfg_lr, "c11"),
        &["lr"],
    );
    add(
        "config TOML syntax leads with the reason",
        train_cfg(&cfg_syntax, "c12"),
        &["(line 1, column"],
    );
    add(
        "config wrong type",
        train_cfg(&cfg_type, "c13"),
        &["total_steps", "(line 1"],
    );
    add(
        "config zero steps",
        train_cfg(&cfg_steps, "c14"),
        &["total_steps", "at least 1"],
    );
    add(
        "config zero fall pool",
        train_cfg(&cfg_pool, "c15"),
        &["falls.pool_size"],
    );
    add(
        "config file missing",
        train_cfg(&s(&root.join("absent.toml")), "c16"),
        &["absent.toml", "cannot read the file"],
    );

    add(
        "config range of three values",
        train_cfg(&cfg_range_long, "c17"),
        &["expected a list of 2 values, found 3", "floor_friction"],
    );
    add(
        "config range of one value",
        train_cfg(&cfg_range_short, "c18"),
        &["expected a list of 2 values, found 1", "standing_crouch"],
    );
    add(
        "config inverted range",
        train_cfg(&cfg_range_inv, "c19"),
        &["randomization.trunk_mass", "[1.2, 0.8]"],
    );

    // CLI budgets and flags.
    add(
        "eval zero episodes",
        eval_bez1(&small, &["--episodes", "0"]),
        &["--episodes 0"],
    );
    add(
        "rollout zero episodes",
        rollout_bez1(&["--episodes", "0"]),
        &["--episodes 0"],
    );
    add(
        "rollout a billion episodes",
        rollout_bez1(&["--episodes", "1000000000"]),
        &["1..=100000"],
    );
    add(
        "train zero steps",
        v(&[
            "train",
            "--config",
            &tiny,
            "--steps",
            "0",
            "--out",
            &out("z"),
        ]),
        &["total_steps", "at least 1"],
    );
    add(
        "rollout episode 1e300 s",
        rollout_bez1(&["--episodes", "1", "--episode-seconds", "1e300"]),
        &["episode_seconds"],
    );
    add(
        "rollout episode 0 s",
        rollout_bez1(&["--episodes", "1", "--episode-seconds", "0"]),
        &["episode_seconds"],
    );
    add(
        "bench env zero steps",
        v(&["bench", "env", "--robot", "bez1", "--steps", "0"]),
        &["--steps 0", "at least 1"],
    );
    add(
        "bench env zero envs",
        v(&["bench", "env", "--robot", "bez1", "--envs", "0"]),
        &["--envs 0", "at least 1"],
    );
    add(
        "bench env negative seconds",
        v(&["bench", "env", "--robot", "bez1", "--seconds=-1"]),
        &["--seconds -1", "positive"],
    );
    add(
        "bench learner NaN seconds",
        v(&["bench", "learner", "--seconds", "NaN"]),
        &["bench.seconds", "positive"],
    );
    add(
        "bench train zero steps",
        v(&["bench", "train", "--steps", "0"]),
        &["bench.steps", "at least 1"],
    );
    add(
        "bench train zero updates per step",
        v(&["bench", "train", "--utd", "0"]),
        &["bench.updates_per_step", "positive"],
    );
    add(
        "rollout episode NaN s",
        rollout_bez1(&["--episodes", "1", "--episode-seconds", "NaN"]),
        &["episode_seconds"],
    );
    add(
        "eval episode 1e9 s",
        eval_bez1(&small, &["--episodes", "1", "--episode-seconds", "1e9"]),
        &["episode_seconds"],
    );
    let starts_unknown = write(
        &root.join("starts_unknown.json"),
        "[{\"qpos\": [0.0], \"qvel\": [0.0], \"ctrl\": [0.0], \"seed\": 3}]",
    );
    add(
        "eval --starts with an unknown key",
        eval_bez1(&small, &["--starts", &starts_unknown]),
        &["starts_unknown.json", "unknown field `seed`"],
    );
    // `--algorithm a2c` is clap's usage error (exit 2, tests/cli_edges.rs);
    // a config file's is the registry's.
    let alg = write(
        &root.join("alg.toml"),
        &tiny_text.replace("[agent]\n", "[agent]\nalgorithm = \"a2c\"\n"),
    );
    add(
        "train unknown algorithm",
        v(&["train", "--config", &alg, "--out", &out("alg")]),
        &["alg.toml", "algorithm", "a2c", "crossq, sac, ppo"],
    );
    add(
        "rollout unknown policy",
        rollout_bez1(&["--policy", "clever", "--episodes", "1"]),
        &["clever"],
    );

    // Checkpoints.
    add(
        "eval a pendulum checkpoint",
        eval_bez1(&pendulum, &["--episodes", "1"]),
        &["27"],
    );
    add(
        "eval a missing checkpoint",
        eval_bez1(&s(&root.join("absent")), &["--episodes", "1"]),
        &["absent"],
    );
    add(
        "eval a corrupted checkpoint",
        eval_bez1(&corrupt, &["--episodes", "1"]),
        &["corrupt"],
    );
    add(
        "export a corrupted checkpoint",
        v(&["export", &corrupt, "--out", &out("exp")]),
        &["corrupt"],
    );
    add(
        "average of other networks",
        v(&["average", &small, &pendulum, "--out", &out("avg")]),
        &["pendulum"],
    );
    add(
        "select a pendulum checkpoint",
        v(&["select", &pendulum, "--robot", "bez1", "--sets", "99:1"]),
        &["27"],
    );
    add(
        "train from a pendulum checkpoint",
        v(&[
            "train",
            "--config",
            &tiny,
            "--init-from",
            &pendulum,
            "--out",
            &out("init"),
        ]),
        &["27"],
    );
    add(
        "codesign with a pendulum policy",
        codesign_with("bez1", &pendulum, "c_pend"),
        &["27"],
    );
    add(
        "codesign with a corrupted policy",
        codesign_with("bez1", &corrupt, "c_corrupt"),
        &["corrupt"],
    );

    add(
        "eval a checkpoint with a NaN weight",
        eval_bez1(&nan_policy, &["--episodes", "1"]),
        &["nan_policy", "holds NaN at index 3"],
    );
    add(
        "export a checkpoint with a NaN weight",
        v(&["export", &nan_policy, "--out", &out("exp_nan")]),
        &["nan_policy", "holds NaN"],
    );
    add(
        "average a checkpoint with a NaN weight",
        v(&[
            "average",
            &nan_policy,
            &nan_policy,
            "--out",
            &out("avg_nan"),
        ]),
        &["nan_policy", "holds NaN"],
    );
    add(
        "codesign with a NaN policy",
        codesign_with("bez1", &nan_policy, "c_nanp"),
        &["nan_policy", "holds NaN"],
    );

    // Resume folders.
    let resume = |d: &str| v(&["train", "--config", &tiny, "--out", d]);
    add(
        "resume without config.toml",
        resume(&no_config),
        &["config.toml was deleted"],
    );
    add(
        "resume with an edited config.toml",
        v(&["train", "--config", &edited_config, "--out", &edited]),
        &["edited after checkpoint", "seed: 0 in the run, 7 now"],
    );
    add(
        "resume with other flags",
        v(&["train", "--config", &tiny, "--seed", "3", "--out", &s(&run)]),
        &["seed: 0 in the run, 3 now"],
    );
    add(
        "resume with another config",
        v(&["train", "--config", &cfg_long, "--out", &s(&run)]),
        &["episode_seconds"],
    );
    add(
        "resume with fewer steps",
        v(&[
            "train",
            "--config",
            &tiny,
            "--steps",
            "60",
            "--out",
            &s(&run),
        ]),
        &["already at step 120"],
    );
    add(
        "resume without the newest trainer.json",
        resume(&no_trainer),
        &["none with a complete resume state", "refusing to start"],
    );
    add(
        "resume with a corrupted replay buffer",
        resume(&bad_replay),
        &["none with a complete resume state", "corrupt"],
    );
    add(
        "resume with no resume state at all",
        resume(&no_checkpoints),
        &["none with a complete resume state"],
    );

    // morph --set.
    let morph = |set: &str| {
        v(&[
            "morph",
            "--robot",
            "bez1",
            "--set",
            set,
            "--out",
            &out("m2.xml"),
        ])
    };
    add(
        "morph unknown parameter",
        morph("elbow.scale_q=1.1"),
        &["elbow.scale_q"],
    );
    add(
        "morph NaN value",
        morph("knee.stiffness=NaN"),
        &["knee.stiffness", "NaN"],
    );
    add(
        "morph out of bounds",
        morph("knee.stiffness=9"),
        &["knee.stiffness", "[0.5, 1.5]"],
    );
    add(
        "morph without a value",
        morph("knee.stiffness"),
        &["knee.stiffness"],
    );

    assert!(cases.len() >= 60, "the corpus has {} cases", cases.len());
    let failures = run_cases(root, &cases, "case", 48);
    assert_none_failed(&failures, cases.len());
}

/// Runs a command that must succeed; its stderr.
fn run_ok(cwd: &Path, args: &[&str]) -> String {
    let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    let o = run_binary(cwd, &args, 300, "setup");
    assert_eq!(o.code, Some(0), "{args:?} failed: {}", o.stderr);
    o.stderr
}

/// The file-safety classes of issue 45, as one table (case, arguments, the
/// texts stderr must hold) run by one loop, each judged as the corpus above
/// is (exit 1, no panic, no hang, the OS error once): symbolic links, named
/// pipes, device nodes, a parent that is not a folder, an output that is its
/// own input or an existing checkpoint/robot/model, injection characters,
/// peeled and borrowed seals, huge sizes, and the silent cases made errors.
/// The file the links point to is checked untouched at the end.
#[test]
fn file_safety_classes_give_clear_errors() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    let s = |p: &Path| p.display().to_string();
    let at = |name: &str| s(&root.join(name));

    // Fixtures: a checkpoint and its ONNX, a victim file and a link to it,
    // a named pipe, a plain file (as a parent), an exported morphology.
    let small = s(&common::small_policy(root, "small", 0));
    run_ok(root, &["export", &small, "--onnx", &at("small.onnx")]);
    let existing = s(&common::small_policy(root, "existing", 1));
    let victim = root.join("victim.txt");
    std::fs::write(&victim, "keep me").unwrap();
    std::os::unix::fs::symlink(&victim, root.join("link")).unwrap();
    let fifo = at("pipe");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success(), "mkfifo");
    write(&root.join("plain"), "a file, not a folder");
    write(&root.join("m_existing.xml"), "<mujoco/>");
    run_ok(
        root,
        &["morph", "--robot", "bez2", "--out", &at("bez2.xml")],
    );
    let locked = root.join("locked");
    std::fs::create_dir_all(&locked).unwrap();
    std::os::unix::fs::symlink(&victim, locked.join("run.lock")).unwrap();
    let bez1_xml = s(&robocraft_env::robots::assets_dir().join("robots/bez1/bez1.xml"));
    let robot_folder = root.join("robot_folder");
    std::fs::create_dir_all(&robot_folder).unwrap();
    write(&robot_folder.join("profile.toml"), "name = \"x\"");

    // An ONNX actor with a NaN weight (our exporter writes what it is given).
    let nan_onnx = {
        let mut agent = robocraft_agents::run::load_agent(Path::new(&small), None).unwrap();
        agent.actor_mut().params_mut()[3] = f32::NAN;
        let p = root.join("nan.onnx");
        std::fs::write(&p, robocraft_onnx::export_actor(&agent).unwrap()).unwrap();
        s(&p)
    };
    // Seals: a checkpoint whose agent.json lost its seal, one edited under
    // it, a run's result.json and a grid's grid.json without one.
    let edit_json = |dir: &str, file: &str, edit: &dyn Fn(&mut serde_json::Value)| {
        let d = root.join(dir);
        copy_dir(Path::new(&small), &d);
        let p = d.join(file);
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        edit(&mut v);
        std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        s(&d)
    };
    let peeled = edit_json("peeled", "agent.json", &|v| {
        v.as_object_mut().unwrap().remove("sha256_of_the_rest");
    });
    let edited = edit_json("edited", "agent.json", &|v| v["n_updates"] = 99.into());
    let unsealed_run = root.join("unsealed_run");
    std::fs::create_dir_all(&unsealed_run).unwrap();
    write(&unsealed_run.join("result.json"), "{\"robot\": \"bez1\"}");
    let grid_toml = write(
        &root.join("g.toml"),
        "robots = [\"bez1\"]\nsearchers = [\"evo\"]\n",
    );
    run_ok(
        root,
        &["grid", &grid_toml, "--out", &at("grid"), "--dry-run"],
    );
    let grid_json = root.join("grid/grid.json");
    let mut g: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&grid_json).unwrap()).unwrap();
    g.as_object_mut().unwrap().remove("sha256_of_the_rest");
    std::fs::write(&grid_json, g.to_string()).unwrap();
    // Sizes and silent settings.
    let distill_cfg = |name: &str, line: &str| {
        write(
            &root.join(format!("{name}.toml")),
            &format!("robots = [\"bez1\"]\n{line}\n"),
        )
    };
    let seeds: Vec<String> = (0..20_000).map(|i| i.to_string()).collect();
    let huge_grid = write(
        &root.join("huge_grid.toml"),
        &format!(
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\nseeds = [{}]\n",
            seeds.join(", ")
        ),
    );
    let no_latest = root.join("no_latest");
    std::fs::create_dir_all(no_latest.join("checkpoints/round_0000")).unwrap();
    let searcher_typo = write(
        &root.join("searcher_typo.toml"),
        "[searchers.cmaes]\nsigma_typo = 0.3\n",
    );
    let huge_buffer = write(
        &root.join("huge_buffer.toml"),
        "robots = [\"bez1\"]\n[trainer]\nbuffer_size = 1000000000000\n",
    );

    let v = |a: &[&str]| a.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    // The invocations many cases share.
    let eval_bez1 = |policy: &str, extra: &[&str]| {
        v(&[&["eval", "--robot", "bez1", "--policy", policy], extra].concat())
    };
    let distill_into = |out: &str| {
        v(&[
            "distill",
            "--teacher",
            &small,
            "--robots",
            "bez1",
            "--out",
            out,
        ])
    };
    // A distillation whose config `<name>.toml` holds bez1 and `line`, into `name`.
    let distill_with = |name: &str, line: &str| {
        v(&[
            "distill",
            "--teacher",
            &small,
            "--config",
            &distill_cfg(name, line),
            "--out",
            &at(name),
        ])
    };
    let link = at("link");
    let table: Vec<(&str, Vec<String>, Vec<&str>)> = vec![
        // Symbolic links.
        (
            "symlink: export --onnx a link",
            v(&["export", &small, "--onnx", &link, "--force"]),
            vec!["link", "symbolic link"],
        ),
        (
            "symlink: distill into a folder whose run.lock links elsewhere",
            distill_into(&s(&locked)),
            vec!["run.lock", "symbolic link"],
        ),
        // Named pipes.
        (
            "fifo: export --onnx a named pipe",
            v(&["export", &small, "--onnx", &fifo, "--force"]),
            vec!["pipe", "named pipe"],
        ),
        (
            "fifo: eval --starts a named pipe without a writer",
            eval_bez1(&small, &["--starts", &fifo]),
            vec!["pipe", "JSON list"],
        ),
        // Device nodes.
        (
            "device: morph --out /dev/null",
            v(&["morph", "--robot", "bez1", "--out", "/dev/null", "--force"]),
            vec!["/dev/null", "a device"],
        ),
        (
            "device: export --onnx /dev/null",
            v(&["export", &small, "--onnx", "/dev/null"]),
            vec!["/dev/null", "a device"],
        ),
        // A parent that cannot hold the output.
        (
            "parent: morph --out under a plain file",
            v(&["morph", "--robot", "bez1", "--out", &at("plain/m.xml")]),
            vec!["plain", "is a file, not a folder"],
        ),
        (
            "parent: import-policy --out under a plain file",
            v(&[
                "import-policy",
                &at("small.onnx"),
                "--out",
                &at("plain/ckpt"),
            ]),
            vec!["plain"],
        ),
        // An output that is the command's own input.
        (
            "same path: export --onnx into the checkpoint's weights",
            v(&[
                "export",
                &small,
                "--onnx",
                &format!("{small}/weights.safetensors"),
                "--force",
            ]),
            vec!["weights.safetensors", "inside the checkpoint"],
        ),
        (
            "same path: export --out the checkpoint itself (through ..)",
            v(&[
                "export",
                &small,
                "--out",
                &format!("{small}/../small"),
                "--force",
            ]),
            vec!["the same path as the checkpoint"],
        ),
        (
            "same path: morph --out the robot's own MJCF",
            v(&["morph", "--robot", "bez1", "--out", &bez1_xml, "--force"]),
            vec!["bez1.xml", "the robot's MJCF"],
        ),
        (
            "same path: import-policy --out the ONNX file",
            v(&[
                "import-policy",
                &at("small.onnx"),
                "--out",
                &at("small.onnx"),
                "--force",
            ]),
            vec!["small.onnx", "the ONNX file"],
        ),
        // An existing checkpoint, robot or model, without --force.
        (
            "overwrite: export --out an existing checkpoint",
            v(&["export", &small, "--out", &existing]),
            vec!["existing", "--force"],
        ),
        (
            "overwrite: import-policy --out an existing checkpoint",
            v(&["import-policy", &at("small.onnx"), "--out", &existing]),
            vec!["existing", "--force"],
        ),
        (
            "overwrite: morph --out an existing file",
            v(&["morph", "--robot", "bez1", "--out", &at("m_existing.xml")]),
            vec!["m_existing.xml", "--force"],
        ),
        (
            "overwrite: import --out an existing robot folder",
            v(&[
                "import",
                &bez1_xml,
                "--name",
                "copy",
                "--out",
                &s(&robot_folder),
            ]),
            vec!["robot_folder", "--force"],
        ),
        // Injection characters.
        (
            "injection: grid --out a name with a newline and $()",
            v(&[
                "grid",
                &grid_toml,
                "--out",
                &at("g\n$(touch injected)"),
                "--backend",
                "slurm",
                "--dry-run",
            ]),
            vec!["cannot go into a Slurm script"],
        ),
        (
            "injection: import --name with a newline and $()",
            v(&[
                "import",
                &bez1_xml,
                "--name",
                "x\n$(touch injected)",
                "--out",
                &at("new_robot"),
            ]),
            vec!["a non-empty name of letters"],
        ),
        // Seals.
        (
            "seal: eval a checkpoint whose agent.json lost its seal",
            eval_bez1(&peeled, &["--episodes", "1"]),
            vec!["agent.json", "has no sha256_of_the_rest"],
        ),
        (
            "seal: eval a checkpoint whose agent.json was edited",
            eval_bez1(&edited, &["--episodes", "1"]),
            vec!["agent.json", "was changed after this program wrote it"],
        ),
        (
            "seal: report a result.json without a seal",
            v(&["report", &s(&unsealed_run), "--out", &at("report")]),
            vec!["result.json", "has no sha256_of_the_rest"],
        ),
        (
            "seal: grid status of a grid.json without a seal",
            v(&["grid", "status", &at("grid")]),
            vec!["grid.json", "has no sha256_of_the_rest"],
        ),
        // Huge sizes.
        (
            "size: distill dataset_size 1e12",
            distill_with("d1", "dataset_size = 1000000000000"),
            vec!["dataset_size", "1000000000000", "1..=100000000"],
        ),
        (
            "size: distill critic_warmup_steps 1e12",
            distill_with("d2", "critic_warmup_steps = 1000000000000"),
            vec!["critic_warmup_steps", "1..=100000000"],
        ),
        (
            "size: distill num_envs 100000",
            distill_with("d3", "num_envs = 100000"),
            vec!["num_envs", "1..=1024"],
        ),
        (
            "size: distill eval_episodes 1e9",
            distill_with("d4", "eval_episodes = 1000000000"),
            vec!["eval_episodes", "1..=100000"],
        ),
        (
            "size: train buffer_size 1e12",
            v(&["train", "--config", &huge_buffer, "--out", &at("t_huge")]),
            vec!["trainer.buffer_size", "1..=100000000"],
        ),
        (
            "size: a grid of 20000 cells",
            v(&["grid", &huge_grid, "--out", &at("huge_grid"), "--dry-run"]),
            vec!["20000 cells", "at most 10000"],
        ),
        (
            "size: eval --envs 100000",
            eval_bez1(&small, &["--envs", "100000"]),
            vec!["--envs", "1..=1024"],
        ),
        (
            "size: eval --starts an endless stream",
            eval_bez1(&small, &["--starts", "/dev/zero"]),
            vec!["/dev/zero", "larger than 512 MiB"],
        ),
        // Silent before.
        (
            "silent: distill over rounds without checkpoints/latest",
            distill_into(&s(&no_latest)),
            vec!["checkpoints/latest", "is missing", "round_0000"],
        ),
        (
            "silent: morph --set one parameter twice",
            v(&[
                "morph",
                "--robot",
                "bez1",
                "--set",
                "knee.scale_z=1.1",
                "--set",
                "knee.scale_z=1.2",
                "--out",
                &at("twice.xml"),
            ]),
            vec!["knee.scale_z", "set twice"],
        ),
        (
            "silent: an unknown [searchers.cmaes] key",
            v(&[
                "codesign",
                "--robot",
                "bez1",
                "--config",
                &searcher_typo,
                "--out",
                &at("c_typo"),
            ]),
            vec!["sigma_typo", "searchers.cmaes"],
        ),
        (
            "silent: import-policy an ONNX actor with a NaN weight",
            v(&["import-policy", &nan_onnx, "--out", &at("nan_ckpt")]),
            vec!["NaN", "must be finite numbers"],
        ),
        (
            "silent: render bez2's model as a morphology of bez1",
            v(&[
                "render",
                "--robot",
                "bez1",
                "--morphology",
                &at("bez2.xml"),
                "--out",
                &at("r.png"),
            ]),
            vec!["bez2.xml", "another robot's model"],
        ),
    ];
    let cases: Vec<Case> = table
        .into_iter()
        .map(|(name, args, needles)| Case {
            name: name.to_string(),
            args,
            needles: needles.iter().map(|n| n.to_string()).collect(),
            timeout: 60,
        })
        .collect();
    let failures = run_cases(root, &cases, "safety", 62);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me");
    assert!(!root.join("injected").exists(), "an injected command ran");
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink(),
        "the link is still a link"
    );
    assert_none_failed(&failures, cases.len());
}
