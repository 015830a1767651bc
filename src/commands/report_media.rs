//! The pictures `robocraft report` adds to its Markdown (kept apart from
//! the tables and plots): per co-design run, the initial design next to the
//! best one and overlaid on it (the groups changed beyond the threshold
//! painted and named, the caption repeated in the Markdown), and get-ups of
//! π0 on ψ0 and πN on ψN from two held-out falls of the run's final
//! evaluations, the one with the largest paired gain and a median one, both
//! returns in the caption (GIF at 10 frames a second, plus filmstrips); per
//! robot of a training run, a
//! filmstrip of the trained policy's get-up. Pictures that cannot be drawn
//! (no EGL on the machine, a file missing) are reported and skipped: the
//! tables and plots never depend on them.

use std::path::{Path, PathBuf};

use robocraft_env::fall_recovery::FallRecoveryConfig;
use robocraft_render::encode::filmstrip;
use robocraft_render::video::{VideoOptions, strip_frames};
use robocraft_render::{Quality, View};

use super::observation::ObservationArgs;
use robocraft_codesign::RunResult;
use robocraft_codesign::report::{load_results, showcase_falls};

use super::render::{Design, compare_picture, run_changes};
use super::video::{VideoJob, draw, fitted_view_height, record};

/// Frame rate of the reports' GIFs.
const REPORT_FPS: f64 = 10.0;

fn file_name(p: &Path) -> String {
    p.file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default()
        .to_string()
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect()
}

/// A run's sealed `state.json` or `result.json`, its seal checked.
fn read_json(path: &Path) -> anyhow::Result<serde_json::Value> {
    robocraft_fsutil::read_json_sealed(path).map_err(|e| anyhow::anyhow!("{e}"))
}

/// π0 and πN of a co-design run folder: the run's `policy` setting, and
/// the policy its `state.json` ends on (π0 when no finetuned policy was kept).
fn run_policies(run: &Path) -> anyhow::Result<(PathBuf, PathBuf)> {
    let config_path = run.join("config.toml");
    let text = std::fs::read_to_string(&config_path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", config_path.display()))?;
    let config: toml::Value =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", config_path.display()))?;
    // The run's own π0: never silently replaced by the shipped policy.
    let pi0 = match config.get("policy").and_then(|p| p.as_str()) {
        Some(p) if Path::new(p).join("agent.json").is_file() => PathBuf::from(p),
        Some(p) => anyhow::bail!(
            "{}: the run's policy {p} is no longer a checkpoint folder (no agent.json); restore \
             it to draw the run's get-ups",
            config_path.display()
        ),
        None => robocraft_codesign::shipped_policy().map_err(|e| anyhow::anyhow!("{e}"))?,
    };
    let state = read_json(&run.join("state.json"))?;
    let pin = match state["policy"].as_str() {
        Some(p) => run.join(p),
        None => pi0.clone(),
    };
    Ok((pi0, pin))
}

/// The held-out falls the get-ups are drawn from, each with its caption:
/// the largest paired gain and the median one when the run records its
/// per-fall returns ([`showcase_falls`]), else the first held-out fall.
fn media_falls(result: &RunResult) -> Vec<(usize, String)> {
    if let Some(r) = &result.held_out_returns {
        let chosen = showcase_falls(&r.pi0_psi0, &r.pin_psin);
        if !chosen.is_empty() {
            return chosen
                .iter()
                .enumerate()
                .map(|(k, f)| {
                    let why = if k == 0 {
                        "the held-out fall with the largest paired gain"
                    } else {
                        "the held-out fall with the median paired gain"
                    };
                    (f.index, format!("{why}, {}", f.caption()))
                })
                .collect();
        }
    }
    vec![(
        0,
        "the first held-out fall (this run records no per-fall returns)".to_string(),
    )]
}

/// Draws the pictures of one co-design run into `out`; returns its Markdown.
fn one_run(index: usize, run: &Path, out: &Path) -> anyhow::Result<String> {
    let result = load_results(&[run.to_owned()])?
        .pop()
        .ok_or_else(|| anyhow::anyhow!("{}: no result", run.display()))?;
    let robot = result.robot.clone();
    let searcher = result.searcher.clone();
    let name = format!("run{}_{}_{}", index + 1, slug(&robot), slug(&searcher));
    let initial = Design::load(&robot, None)?;
    let best = Design::load(&robot, Some(&super::design_args::run_best(run)?))?;
    let changes = run_changes(run)?;
    let (compare, caption) = compare_picture(
        &initial,
        &best,
        "standing",
        &View::ALL,
        (480, 360),
        Some(&changes),
    )?;
    let compare_png = out.join(format!("robots_{name}.png"));
    compare.save_png(&compare_png)?;
    let mut md = format!(
        "### {robot} / {searcher} (`{}`)\n\n![initial and best design of {robot}]({})\n\n{}\n\n",
        run.display(),
        file_name(&compare_png),
        caption.join("  \n")
    );

    let held_out = result.falls.as_ref().map(|f| f.held_out.seed);
    let (pi0, pin) = run_policies(run)?;
    for (shown, (fall_index, why)) in media_falls(&result).into_iter().enumerate() {
        let fall = format!("{}:{fall_index}", held_out.unwrap_or(0));
        let tag = format!("{name}_fall{fall_index}");
        let cells = getups(
            &initial,
            &best,
            (&pi0, &pin),
            &fall,
            result.episode_seconds,
            &tag,
            out,
        )?;
        md.push_str(&format!(
            "{}Get-ups from {why} (`robocraft video --fall {fall}`{}), {REPORT_FPS} frames a second:\n\n",
            if shown == 0 { "" } else { "\n" },
            if held_out.is_none() { "; this run records no held-out seed" } else { "" }
        ));
        md.push_str(&getup_table(&cells));
    }
    Ok(md)
}

/// One get-up: its title, GIF, filmstrip and outcome.
type Cell = (&'static str, PathBuf, PathBuf, String);

/// Records and draws π0 on ψ0 and πN on ψN from `fall` (both at one scale).
fn getups(
    initial: &Design,
    best: &Design,
    (pi0, pin): (&Path, &Path),
    fall: &str,
    seconds: f64,
    tag: &str,
    out: &Path,
) -> anyhow::Result<Vec<Cell>> {
    let observation = ObservationArgs::default();
    let jobs: Vec<(VideoJob, &str, &'static str)> = [
        (initial, pi0, "initial", "π0 on ψ0"),
        (best, pin, "final", "πN on ψN"),
    ]
    .into_iter()
    .map(|(design, policy, which, title)| {
        let job = VideoJob {
            design,
            policy_dir: policy,
            fall,
            seconds: Some(seconds),
            randomize: true,
            size: (480, 360),
            video: VideoOptions {
                view: View::Side,
                fps: Some(REPORT_FPS),
                overlay: true,
            },
            observation: &observation,
        };
        (job, which, title)
    })
    .collect();
    // Both get-ups at one scale: the one that travels farther sets it.
    let mut recordings = Vec::new();
    let mut view_height = 0.0f64;
    for (job, _, _) in &jobs {
        let rec = record(job)?;
        view_height = view_height.max(fitted_view_height(job, &rec)?);
        recordings.push(rec);
    }
    let mut cells = Vec::new();
    for ((job, which, title), rec) in jobs.iter().zip(&recordings) {
        let gif = out.join(format!("getup_{tag}_{which}.gif"));
        let strip = out.join(format!("getup_{tag}_{which}_strip.png"));
        let r = draw(job, rec, view_height, &gif, Some(&strip))?;
        cells.push((
            *title,
            gif,
            strip,
            format!(
                "return {:.2}, {}",
                r.total_return,
                if r.success {
                    "got up"
                } else {
                    "did not get up"
                }
            ),
        ));
    }
    Ok(cells)
}

/// The Markdown of one fall's get-ups: one column per design (title,
/// animation, outcome), then links to the filmstrips.
fn getup_table(cells: &[Cell]) -> String {
    let row = |cell: &dyn Fn(&Cell) -> String| {
        format!(
            "| {} |\n",
            cells.iter().map(cell).collect::<Vec<_>>().join(" | ")
        )
    };
    let mut md = String::new();
    md.push_str(&row(&|c| c.0.to_string()));
    md.push_str(&row(&|_| "---".into()));
    md.push_str(&row(&|c| format!("![{}]({})", c.0, file_name(&c.1))));
    md.push_str(&row(&|c| c.3.clone()));
    let strips: Vec<String> = cells
        .iter()
        .map(|c| format!("[{}]({})", c.0, file_name(&c.2)))
        .collect();
    md.push_str(&format!("\nFilmstrips: {}.\n\n", strips.join(", ")));
    md
}

/// Adds the co-design runs' pictures to the report in `out` (appending a
/// section to `markdown`). A run whose pictures cannot be drawn gets a
/// line saying why; the rest of the report is untouched.
pub fn add_codesign_media(runs: &[PathBuf], out: &Path, markdown: &Path) -> anyhow::Result<()> {
    let mut md = String::from(
        "\n## The robots (MuJoCo renders)\n\nInitial design (left), best design (middle) and the initial's outline over the best (right), at one scale, standing; link groups changed beyond the threshold in orange.\n\n",
    );
    for (i, run) in runs.iter().enumerate() {
        match one_run(i, run, out) {
            Ok(section) => md.push_str(&section),
            Err(e) => {
                eprintln!("robocraft: report: no pictures of {}: {e:#}", run.display());
                md.push_str(&format!("- {}: no pictures ({e:#})\n\n", run.display()));
            }
        }
    }
    let mut text = std::fs::read_to_string(markdown)
        .map_err(|e| anyhow::anyhow!("{}: {e}", markdown.display()))?;
    text.push_str(&md);
    robocraft_fsutil::write_atomic(markdown, text.as_bytes())?;
    Ok(())
}

/// The policy a training run ends on (`final/`, else the latest checkpoint)
/// and the robots it trained on (deduplicated, in order).
fn training_run(run: &Path) -> anyhow::Result<(PathBuf, Vec<String>)> {
    let final_dir = run.join("final");
    let policy = if final_dir.join("agent.json").is_file() {
        final_dir
    } else {
        let latest =
            std::fs::read_to_string(run.join("checkpoints").join("latest")).map_err(|_| {
                anyhow::anyhow!(
                    "{}: no final/ policy and no checkpoints/latest",
                    run.display()
                )
            })?;
        run.join("checkpoints").join(latest.trim())
    };
    let config_path = run.join("config.toml");
    let text = std::fs::read_to_string(&config_path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", config_path.display()))?;
    let config: toml::Value =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", config_path.display()))?;
    let list = config
        .get("robots")
        .or_else(|| config.as_table()?.values().find_map(|t| t.get("robots")))
        .and_then(|r| r.as_array())
        .ok_or_else(|| anyhow::anyhow!("{}: names no robots", config_path.display()))?;
    let mut robots: Vec<String> = Vec::new();
    for r in list.iter().filter_map(|r| r.as_str()) {
        if !robots.iter().any(|x| x == r) {
            robots.push(r.to_string());
        }
    }
    Ok((policy, robots))
}

/// Writes a filmstrip per robot of a training run into `out` (the trained
/// policy from fall `0:0`, the fall `robocraft eval --seed 0` starts with)
/// and `training.md` embedding them and the curves; returns that file.
pub fn add_training_media(run: &Path, out: &Path) -> anyhow::Result<PathBuf> {
    let (policy_dir, robots) = training_run(run)?;
    let mut md = format!("# Training run `{}`\n\n", run.display());
    for png in ["learning_curve.png", "success_curve.png"] {
        if out.join(png).is_file() {
            md.push_str(&format!("![{png}]({png})\n\n"));
        }
    }
    md.push_str(&format!(
        "## Get-ups of `{}` from fall 0:0 (`robocraft video --fall 0:0`)\n\n",
        policy_dir.display()
    ));
    let observation = ObservationArgs::default();
    for name in &robots {
        let drawn = (|| -> anyhow::Result<(PathBuf, String)> {
            let design = Design::load(name, None)?;
            let job = VideoJob {
                design: &design,
                policy_dir: &policy_dir,
                fall: "0:0",
                seconds: None,
                randomize: FallRecoveryConfig::default().randomization.enabled,
                size: (480, 360),
                video: VideoOptions::default(),
                observation: &observation,
            };
            let rec = record(&job)?;
            let view_height = fitted_view_height(&job, &rec)?;
            let mut scene =
                design.scene(480, 360, Vec::new(), Quality::Video, Some(view_height))?;
            let (frames, labels) = strip_frames(&mut scene, &rec, View::Side, 8)?;
            let png = out.join(format!("filmstrip_{}.png", slug(name)));
            filmstrip(&frames, &labels, 8, 2).save_png(&png)?;
            let verdict = format!(
                "return {:.2}, {}",
                rec.total_return,
                if rec.success {
                    "got up"
                } else {
                    "did not get up"
                }
            );
            Ok((png, verdict))
        })();
        match drawn {
            Ok((png, verdict)) => {
                println!("filmstrip: {}", png.display());
                md.push_str(&format!(
                    "### {name} ({verdict})\n\n![{name}]({})\n\n",
                    file_name(&png)
                ));
            }
            Err(e) => {
                eprintln!("robocraft: report: no filmstrip of {name}: {e:#}");
                md.push_str(&format!("### {name}\n\nno filmstrip ({e:#})\n\n"));
            }
        }
    }
    let path = out.join("training.md");
    robocraft_fsutil::write_atomic(&path, md.as_bytes())?;
    Ok(path)
}
