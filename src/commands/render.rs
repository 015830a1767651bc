//! `robocraft render`: stills of a robot (a bundled design, a morphology
//! file or a co-design run's best design) from the fixed cameras of
//! `robocraft-render` (side and three-quarter, orthographic, one scale per
//! robot), standing or in a seeded fall; `--compare` draws the initial and
//! the optimised design side by side, then the initial's outline over the
//! optimised one, and paints and names the link groups that changed beyond
//! [`CHANGE_THRESHOLD`] of their range (counted as the CLI counts them).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use robocraft_codesign::report::{CHANGE_THRESHOLD, DesignChanges, load_results};
use robocraft_env::fall_recovery::evaluation_episode;
use robocraft_env::fall_recovery::{FallCache, FallId, FallRecoveryConfig};
use robocraft_env::morphology::DesignSpace;
use robocraft_env::standing::standing_data;
use robocraft_env::{CompiledRobot, RobotProfile, robots};
use robocraft_render::{Quality, Scene, SceneOptions, View};

use super::design_args::{DesignArgs, SizeArgs};

/// Arguments of `robocraft render`.
#[derive(clap::Args)]
pub struct Args {
    /// The design to draw.
    #[command(flatten)]
    pub design: DesignArgs,
    /// The pose: `standing`, or `fall:SEED:N` (the fall episode N of
    /// `robocraft eval --seed SEED` starts from).
    #[arg(long, default_value = "standing")]
    pub pose: String,
    /// Views: `side`, `three-quarter` or `both` (side by side).
    #[arg(long, default_value = "both")]
    pub view: String,
    /// Draw the initial design and the morphology (or the run's best) side
    /// by side and overlaid, the link groups changed by more than 5 % of a
    /// range highlighted and named under the picture.
    #[arg(long)]
    pub compare: bool,
    /// The size of each view.
    #[command(flatten)]
    pub size: SizeArgs,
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
        let Some(path) = mjcf else {
            let robot = robots::compile(name).with_context(|| format!("loading robot '{name}'"))?;
            return Ok(Self {
                mjcf: robot.profile.mjcf_path(),
                base: robot.profile.clone(),
                robot,
            });
        };
        let base = Arc::new(robots::resolve(name)?);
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

    /// The design alone on black ([`robocraft_render::Style::Plain`]) at
    /// the bundled design's scale: the mask its outline is traced from.
    pub fn plain_scene(&self, width: u32, height: u32) -> anyhow::Result<Scene> {
        let mut options = SceneOptions::new(self.base.standing_head_height);
        options.style = robocraft_render::Style::Plain;
        options.quality = Quality::Still;
        options.width = width;
        options.height = height;
        Ok(Scene::from_file(&self.mjcf, options)?)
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

/// The link groups whose bodies changed beyond the report's threshold
/// between the initial design and `other`, for a morphology whose parameter
/// values are not known (a file from `robocraft morph`): a body changed when
/// its mass, or a size or placement of one of its geoms, differs by more
/// than [`CHANGE_THRESHOLD`] of the design space's size or mass range, the
/// same share of the range that counts a parameter as moved (the
/// parameters are scale factors of these quantities).
pub fn changed_link_groups_by_model(
    space: &DesignSpace,
    initial: &CompiledRobot,
    other: &CompiledRobot,
) -> anyhow::Result<Vec<String>> {
    let (a, b) = (&initial.model, &other.model);
    if a.ffi().nbody != b.ffi().nbody || a.ffi().ngeom != b.ffi().ngeom {
        anyhow::bail!("the two designs have different bodies: is the morphology of another robot?");
    }
    let bounds = &space.profile().design_bounds;
    let span = |r: [f64; 2]| (r[1] - r[0]).abs().max(1e-9);
    let (size_tol, mass_tol) = (
        CHANGE_THRESHOLD * span(bounds.size),
        CHANGE_THRESHOLD * span(bounds.mass),
    );
    // Relative changes; a placement near the body's origin is measured
    // against a millimetre, so that rounding of a zero offset is no change.
    let moved = |x: f64, y: f64, tol: f64| (x - y).abs() > tol * x.abs().max(y.abs()).max(1e-3);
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
        if moved(a.body_mass()[i], b.body_mass()[j], mass_tol) {
            return true;
        }
        (0..a.ffi().ngeom as usize)
            .filter(|&g| a.geom_bodyid()[g] as usize == i)
            .any(|g| {
                (0..3).any(|k| {
                    moved(a.geom_size()[g][k], b.geom_size()[g][k], size_tol)
                        || moved(a.geom_pos()[g][k], b.geom_pos()[g][k], size_tol)
                })
            })
    };
    Ok(space
        .link_groups()
        .iter()
        .filter(|g| g.bodies.iter().any(|b| body_changed(b)))
        .map(|g| g.name.clone())
        .collect())
}

/// The bodies of the link groups named `groups` (those painted orange).
fn bodies_of(space: &DesignSpace, groups: &[String]) -> Vec<String> {
    space
        .link_groups()
        .iter()
        .filter(|g| groups.contains(&g.name))
        .flat_map(|g| g.bodies.clone())
        .collect()
}

/// The caption of a comparison: the changed link groups (painted), the
/// changed servo groups, the count and largest moves of the parameters
/// (when `changes` is known: a run's), head height and mass.
fn compare_caption(
    initial: &Design,
    other: &Design,
    groups: &[String],
    changes: Option<&DesignChanges>,
    space: &DesignSpace,
) -> Vec<String> {
    let share = format!("{:.0} %", 100.0 * CHANGE_THRESHOLD);
    let mut caption = Vec::new();
    if groups.is_empty() {
        caption.push(format!(
            "No link group changed by more than {share} of a size or mass range."
        ));
    } else {
        caption.push(format!(
            "Changed link groups (orange: a size or mass moved more than {share} of its range): {}",
            groups.join(", ")
        ));
    }
    if let Some(c) = changes {
        let servos = c.joint_groups(Some(space));
        if !servos.is_empty() {
            caption.push(format!(
                "Changed servo groups (stiffness or damping, not drawn): {}",
                servos.join(", ")
            ));
        }
        const SHOWN: usize = 8;
        let largest = c.largest(SHOWN);
        caption.push(if largest.is_empty() {
            format!("{}.", c.count_phrase())
        } else {
            format!(
                "{}. Largest: {}{}",
                c.count_phrase(),
                largest.join(", "),
                if c.moved.len() > SHOWN { ", ..." } else { "" }
            )
        });
    }
    caption.push(format!(
        "Standing head height {:.3} m -> {:.3} m; mass {:.3} kg -> {:.3} kg; 0.1 m bars at one scale.",
        initial.robot.profile.standing_head_height,
        other.robot.profile.standing_head_height,
        initial.robot.mass(),
        other.robot.mass()
    ));
    caption.push(
        "Right: the optimised design with the initial design's outline in magenta (a gap shows a change)."
            .to_string(),
    );
    caption
}

/// The comparison picture of `initial` and `other` in `pose`: views in
/// rows; the initial design, the other, and the initial's outline over the
/// other in columns; the link groups that moved beyond [`CHANGE_THRESHOLD`]
/// highlighted and named. `changes` are the other design's parameter moves
/// when known (a run's `result.json`), else the groups come from comparing
/// the two models. Returns the picture and its caption lines.
pub fn compare_picture(
    initial: &Design,
    other: &Design,
    pose: &str,
    views: &[View],
    size: (u32, u32),
    changes: Option<&DesignChanges>,
) -> anyhow::Result<(robocraft_render::RgbImage, Vec<String>)> {
    let space = DesignSpace::from_profile(initial.base.clone())?;
    let groups = match changes {
        Some(c) => c.link_groups(Some(&space)),
        None => changed_link_groups_by_model(&space, &initial.robot, &other.robot)?,
    };
    let bodies = bodies_of(&space, &groups);
    let mut left = initial.scene(size.0, size.1, bodies.clone(), Quality::Still, None)?;
    let mut right = other.scene(size.0, size.1, bodies, Quality::Still, None)?;
    let mut outline = initial.plain_scene(size.0, size.1)?;
    let initial_qpos = pose_qpos(&initial.robot, pose)?;
    left.set_qpos(&initial_qpos)?;
    outline.set_qpos(&initial_qpos)?;
    right.set_qpos(&pose_qpos(&other.robot, pose)?)?;
    let caption = compare_caption(initial, other, &groups, changes, &space);
    let img = robocraft_render::compare(
        &mut left,
        &mut right,
        Some(&mut outline),
        ["initial", "optimised"],
        views,
        &caption,
    )?;
    Ok((img, caption))
}

/// The parameter changes of a run's best design, from its `result.json`.
pub fn run_changes(run: &Path) -> anyhow::Result<DesignChanges> {
    let results = load_results(&[run.to_owned()])?;
    let result = results
        .first()
        .ok_or_else(|| anyhow::anyhow!("{}: no result", run.display()))?;
    let base = robots::resolve(&result.robot)?;
    let space = DesignSpace::from_profile(Arc::new(base))?;
    Ok(DesignChanges::of(&result.parameters, Some(&space)))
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
    let mjcf = args.design.mjcf()?;
    let started = std::time::Instant::now();
    let img = if args.compare {
        let Some(mjcf) = &mjcf else {
            anyhow::bail!(
                "--compare draws the initial design next to another: give --morphology FILE or --run DIR"
            );
        };
        let initial = Design::load(&args.design.robot, None)?;
        let other = Design::load(&args.design.robot, Some(mjcf))?;
        let changes = args.design.run.as_deref().map(run_changes).transpose()?;
        compare_picture(
            &initial,
            &other,
            &args.pose,
            &views,
            (args.size.width, args.size.height),
            changes.as_ref(),
        )?
        .0
    } else {
        let design = Design::load(&args.design.robot, mjcf.as_deref())?;
        let mut scene = design.scene(
            args.size.width,
            args.size.height,
            Vec::new(),
            Quality::Still,
            None,
        )?;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// bez1 with every parameter nudged by `noise` (as an evolutionary
    /// search leaves them) and `knee.scale_z` set to `knee`.
    fn nudged(space: &DesignSpace, noise: f64, knee: f64) -> Arc<CompiledRobot> {
        let mut point: Vec<f64> = vec![1.0 + noise; space.dim()];
        point[space
            .index_of("knee.scale_z")
            .expect("bez1 has a knee group")] = knee;
        space
            .compile(&point)
            .expect("a point inside the bounds compiles")
    }

    #[test]
    fn a_morphology_with_one_changed_group_is_reported_as_that_group() {
        let Ok(base) = robots::resolve("bez1") else {
            eprintln!("skipping: bundled robot bez1 not found");
            return;
        };
        let base = Arc::new(base);
        let space = DesignSpace::from_profile(base.clone()).unwrap();
        let initial = CompiledRobot::from_profile(base).unwrap();
        // Noise of 0.4 % (1 % of the ±20 % range) is below the threshold;
        // the knee's height by 12 % (30 % of the range) is above it.
        let one = nudged(&space, 0.004, 1.12);
        assert_eq!(
            changed_link_groups_by_model(&space, &initial, &one).unwrap(),
            vec!["knee".to_string()]
        );
        let none = nudged(&space, 0.004, 1.004);
        assert!(
            changed_link_groups_by_model(&space, &initial, &none)
                .unwrap()
                .is_empty()
        );
        // Every group moved by 4 % (10 % of the range): all of them.
        let all = nudged(&space, 0.04, 1.04);
        assert_eq!(
            changed_link_groups_by_model(&space, &initial, &all)
                .unwrap()
                .len(),
            space.link_groups().len()
        );
    }
}
