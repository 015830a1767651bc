//! `robocraft render`: stills of a robot (a bundled design, a morphology
//! file or a co-design run's best design) from the fixed cameras of
//! `robocraft-render` (side and three-quarter, orthographic, one scale per
//! robot), standing or in a seeded fall; `--compare` draws the initial and
//! the optimised design side by side and names the changed link groups.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use robocraft_env::fall_recovery::evaluation_episode;
use robocraft_env::fall_recovery::{FallCache, FallId, FallRecoveryConfig};
use robocraft_env::import::standing::standing_data;
use robocraft_env::morphology::DesignSpace;
use robocraft_env::{CompiledRobot, RobotProfile, robots};
use robocraft_render::{Quality, Scene, SceneOptions, View};

/// Arguments of `robocraft render`.
#[derive(clap::Args)]
pub struct Args {
    /// The robot: a bundled name, `uhg:<name>` for a reference model, or a profile TOML.
    #[arg(long)]
    pub robot: String,
    /// Draw this morphology of the robot (an MJCF written by `robocraft morph` or a run).
    #[arg(long, conflicts_with = "run")]
    pub morphology: Option<PathBuf>,
    /// Draw the best design of this co-design run folder (its `best.xml`).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// The pose: `standing`, or `fall:SEED:N` (the fall episode N of
    /// `robocraft eval --seed SEED` starts from).
    #[arg(long, default_value = "standing")]
    pub pose: String,
    /// Views: `side`, `three-quarter` or `both` (side by side).
    #[arg(long, default_value = "both")]
    pub view: String,
    /// Draw the initial design and the morphology (or the run's best) side
    /// by side, the changed link groups highlighted and named under the picture.
    #[arg(long)]
    pub compare: bool,
    /// Width of each view (pixels).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Height of each view (pixels).
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// The PNG file to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// A design to draw: the robot to simulate and the MJCF its twin is drawn from.
pub struct Design {
    /// The compiled robot (with its own profile: a morphology's standing
    /// head height is scaled as its legs are).
    pub robot: Arc<CompiledRobot>,
    /// Its MJCF file.
    pub mjcf: PathBuf,
    /// The bundled (initial) design's profile: its standing head height sets the scale.
    pub base: Arc<RobotProfile>,
}

impl Design {
    /// The robot `name` as bundled, or its morphology in `mjcf`.
    pub fn load(name: &str, mjcf: Option<&Path>) -> anyhow::Result<Self> {
        let base = Arc::new(robots::resolve(name)?);
        let Some(path) = mjcf else {
            let robot = CompiledRobot::from_profile(base.clone())
                .with_context(|| format!("loading robot '{name}'"))?;
            return Ok(Self {
                robot,
                mjcf: base.mjcf_path(),
                base,
            });
        };
        if !path.is_file() {
            anyhow::bail!("--morphology {}: no such file", path.display());
        }
        // With the morphology's own success line, as co-design scores it.
        let space = DesignSpace::from_profile(base.clone())?;
        let robot = space
            .load_mjcf(path)
            .with_context(|| format!("{}: not a morphology of robot '{name}'", path.display()))?;
        Ok(Self {
            robot,
            mjcf: path.to_owned(),
            base,
        })
    }

    /// The render twin of this design at the bundled design's scale.
    pub fn scene(
        &self,
        width: u32,
        height: u32,
        highlight: Vec<String>,
        quality: Quality,
        view_height: Option<f64>,
    ) -> anyhow::Result<Scene> {
        let mut options = SceneOptions::new(self.base.standing_head_height);
        options.quality = quality;
        options.view_height = view_height;
        options.width = width;
        options.height = height;
        options.highlight_bodies = highlight;
        Ok(Scene::from_file(&self.mjcf, options)?)
    }
}

/// Parses `SEED:N`: the fall that episode N of an evaluation seeded SEED
/// starts from (`robocraft eval --seed SEED`, the episodes CSV's row N).
pub fn parse_fall(flag: &str, text: &str) -> anyhow::Result<(u64, FallId)> {
    let parsed = text
        .split_once(':')
        .and_then(|(s, n)| Some((s.trim().parse::<u64>().ok()?, n.trim().parse::<u64>().ok()?)));
    let Some((seed, n)) = parsed else {
        anyhow::bail!(
            "{flag} '{text}': expected SEED:N (two whole numbers, e.g. 0:3 = episode 3 of `robocraft eval --seed 0`)"
        );
    };
    Ok(evaluation_episode(seed, n))
}

/// The `qpos` of `pose` (`standing` or `fall:SEED:N`) for `robot`.
pub fn pose_qpos(robot: &CompiledRobot, pose: &str) -> anyhow::Result<Vec<f64>> {
    if pose == "standing" {
        return Ok(standing_data(robot).qpos().to_vec());
    }
    let Some(rest) = pose.strip_prefix("fall:") else {
        anyhow::bail!("--pose '{pose}': expected `standing` or `fall:SEED:N`");
    };
    let (_, fall) = parse_fall("--pose", rest)?;
    let state = FallCache::new().get(
        robot,
        &FallRecoveryConfig::default().falls,
        fall.seed,
        fall.index,
    )?;
    Ok(state.qpos.clone())
}

/// Parses `--view`.
pub fn parse_views(text: &str) -> anyhow::Result<Vec<View>> {
    if text == "both" {
        return Ok(View::ALL.to_vec());
    }
    View::parse(text)
        .map(|v| vec![v])
        .ok_or_else(|| anyhow::anyhow!("--view '{text}': expected side, three-quarter or both"))
}

/// The link groups whose bodies differ (masses, geom sizes or geom
/// placements) between the initial design and `other`, with their bodies.
pub fn changed_link_groups(
    base: &Arc<RobotProfile>,
    initial: &CompiledRobot,
    other: &CompiledRobot,
) -> anyhow::Result<Vec<(String, Vec<String>)>> {
    let space = DesignSpace::from_profile(base.clone())?;
    let (a, b) = (&initial.model, &other.model);
    if a.ffi().nbody != b.ffi().nbody || a.ffi().ngeom != b.ffi().ngeom {
        anyhow::bail!("the two designs have different bodies: is the morphology of another robot?");
    }
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-6 * (1.0 + x.abs().max(y.abs()));
    let body_changed = |name: &str| -> bool {
        let id = |m: &robocraft_env::mujoco_rs::prelude::MjModel| {
            m.name_to_id(
                robocraft_env::mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY,
                name,
            )
        };
        let (Some(i), Some(j)) = (id(a), id(b)) else {
            return true;
        };
        // Its own mass and geoms (sizes, placement in the body); not where
        // it hangs from its parent, which the parent's scaling moves.
        if !close(a.body_mass()[i], b.body_mass()[j]) {
            return true;
        }
        (0..a.ffi().ngeom as usize)
            .filter(|&g| a.geom_bodyid()[g] as usize == i)
            .any(|g| {
                (0..3).any(|k| {
                    !close(a.geom_size()[g][k], b.geom_size()[g][k])
                        || !close(a.geom_pos()[g][k], b.geom_pos()[g][k])
                })
            })
    };
    Ok(space
        .link_groups()
        .iter()
        .filter(|g| g.bodies.iter().any(|b| body_changed(b)))
        .map(|g| (g.name.clone(), g.bodies.clone()))
        .collect())
}

/// The comparison picture of `initial` and `other` in `pose`: views in
/// rows, the designs in columns, changed link groups highlighted and named
/// (with `values`, a parameter → value list, when known).
pub fn compare_picture(
    initial: &Design,
    other: &Design,
    pose: &str,
    views: &[View],
    size: (u32, u32),
    values: &[(String, f64)],
) -> anyhow::Result<robocraft_render::RgbImage> {
    let changed = changed_link_groups(&initial.base, &initial.robot, &other.robot)?;
    let bodies: Vec<String> = changed.iter().flat_map(|(_, b)| b.clone()).collect();
    let mut left = initial.scene(size.0, size.1, bodies.clone(), Quality::Still, None)?;
    let mut right = other.scene(size.0, size.1, bodies, Quality::Still, None)?;
    left.set_qpos(&pose_qpos(&initial.robot, pose)?)?;
    right.set_qpos(&pose_qpos(&other.robot, pose)?)?;
    let mut caption = Vec::new();
    if changed.is_empty() {
        caption.push("No link group changed (same sizes and masses).".to_string());
    } else {
        caption.push(format!(
            "Changed link groups (orange): {}",
            changed
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    // The parameters that moved most (all of them when few did).
    let mut moved: Vec<&(String, f64)> = values
        .iter()
        .filter(|(_, v)| (v - 1.0).abs() > 5e-4)
        .collect();
    moved.sort_by(|a, b| (b.1 - 1.0).abs().total_cmp(&(a.1 - 1.0).abs()));
    const SHOWN: usize = 10;
    if !moved.is_empty() {
        let list: Vec<String> = moved
            .iter()
            .take(SHOWN)
            .map(|(n, v)| format!("{n} {v:.3}"))
            .collect();
        caption.push(format!(
            "{} (x initial): {}{}",
            if moved.len() > SHOWN {
                format!(
                    "The {SHOWN} parameters of {} moved that moved most",
                    moved.len()
                )
            } else {
                "Parameters moved".to_string()
            },
            list.join(", "),
            if moved.len() > SHOWN { ", ..." } else { "" }
        ));
    }
    caption.push(format!(
        "Standing head height {:.3} m -> {:.3} m; mass {:.3} kg -> {:.3} kg; 0.1 m bars at one scale.",
        initial.robot.profile.standing_head_height,
        other.robot.profile.standing_head_height,
        initial.robot.mass(),
        other.robot.mass()
    ));
    Ok(robocraft_render::compare(
        &mut left,
        &mut right,
        ["initial", "optimised"],
        views,
        &caption,
    )?)
}

/// The parameter values of a run's best design, from its `result.json`.
pub fn run_parameters(run: &Path) -> Vec<(String, f64)> {
    // Sealed: a result edited by hand labels nothing.
    let Ok(value) =
        robocraft_env::fsutil::read_json_sealed::<serde_json::Value>(run.join("result.json"))
    else {
        return Vec::new();
    };
    value["parameters"]
        .as_array()
        .map(|ps| {
            ps.iter()
                .filter_map(|p| Some((p["name"].as_str()?.to_string(), p["optimised"].as_f64()?)))
                .collect()
        })
        .unwrap_or_default()
}

/// The best design's MJCF of a co-design run folder.
pub fn run_best(run: &Path) -> anyhow::Result<PathBuf> {
    let best = run.join("best.xml");
    if !best.is_file() {
        anyhow::bail!(
            "--run {}: no best.xml (not a co-design run folder, or the run has not finished: `robocraft codesign --resume {}`)",
            run.display(),
            run.display()
        );
    }
    Ok(best)
}

fn check_out(out: &Path) -> anyhow::Result<()> {
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("");
    if !ext.eq_ignore_ascii_case("png") {
        anyhow::bail!(
            "--out {}: a still is written as PNG (name it .png)",
            out.display()
        );
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    check_out(&args.out)?;
    let views = parse_views(&args.view)?;
    let mjcf = match (&args.morphology, &args.run) {
        (Some(m), _) => Some(m.clone()),
        (None, Some(r)) => Some(run_best(r)?),
        (None, None) => None,
    };
    let started = std::time::Instant::now();
    let img = if args.compare {
        let Some(mjcf) = &mjcf else {
            anyhow::bail!(
                "--compare draws the initial design next to another: give --morphology FILE or --run DIR"
            );
        };
        let initial = Design::load(&args.robot, None)?;
        let other = Design::load(&args.robot, Some(mjcf))?;
        let values = args.run.as_deref().map(run_parameters).unwrap_or_default();
        compare_picture(
            &initial,
            &other,
            &args.pose,
            &views,
            (args.width, args.height),
            &values,
        )?
    } else {
        let design = Design::load(&args.robot, mjcf.as_deref())?;
        let mut scene = design.scene(args.width, args.height, Vec::new(), Quality::Still, None)?;
        scene.set_qpos(&pose_qpos(&design.robot, &args.pose)?)?;
        robocraft_render::stills(&mut scene, &views)?
    };
    img.save_png(&args.out)?;
    println!(
        "wrote {} ({}x{}, {:.2} s)",
        args.out.display(),
        img.width,
        img.height,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
