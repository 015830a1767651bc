//! Where robots come from: the bundled ones in `assets/robots/<name>/`, the
//! public reference models in `../shared/robots/uhg/` (`uhg:<name>`), or a
//! user's own profile TOML (a path).
//!
//! [`resolve`] turns any of these into a [`RobotProfile`]; [`compile`]
//! (and [`compile_pool`] for several) resolves and compiles in one call,
//! the way every command, trainer and binding gets a robot by name.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::{EnvError, Result};
use crate::profile::RobotProfile;
use crate::robot::CompiledRobot;

/// The paper's seven robots, in its table order: the ones `import
/// --bundled` regenerates from the public models and the paper's
/// pretraining trains on. The robots a user can name are those in
/// `assets/robots/` ([`bundled`]).
pub const PAPER_ROBOTS: [&str; 7] = [
    "bez1", "bez2", "bez3", "op3_rot", "sigmaban", "wolfgang", "nugus",
];

/// Standing head heights above the feet (m) of the reference models, as the
/// reference env uses them (reference README).
pub const REFERENCE_HEAD_HEIGHTS: [(&str, f64); 7] = [
    ("sigmaban", 0.67),
    ("bez2", 0.54),
    ("bez3", 0.62),
    ("op3_rot", 0.49199),
    ("bez1", 0.48084),
    ("wolfgang", 0.76730),
    ("nugus", 0.80869),
];

/// The folder of bundled assets (robots, the shipped policy):
/// `$ROBOCRAFT_ASSETS`; else `assets/` beside the running binary when it
/// holds `robots/` (an installed binary: `scripts/install.sh` puts them
/// there); else the repository's `assets/` (as `<repository>/assets`,
/// without the `env/..` it is found by), compiled in.
pub fn assets_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("ROBOCRAFT_ASSETS") {
        return PathBuf::from(dir);
    }
    beside_the_binary().unwrap_or_else(|| beside_the_crate("../assets"))
}

/// `assets/` in the running binary's folder, if it holds `robots/`.
fn beside_the_binary() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?.join("assets");
    dir.join("robots").is_dir().then_some(dir)
}

/// `relative` to this crate's folder, with `..` resolved: the paths built
/// from it are printed (`robocraft robots`, the shipped policy, run
/// configs), where `/repo/env/../assets` reads as if the assets lived in
/// `env/`.
fn beside_the_crate(relative: &str) -> PathBuf {
    lexically_normal(&Path::new(env!("CARGO_MANIFEST_DIR")).join(relative))
}

/// `path` with `.` components dropped and each `..` taking out the
/// component before it, without touching the file system (a `..` at the
/// start of a relative path stays, one after the root is dropped). Lexical
/// resolution differs from the file system's only across a symbolic link
/// to a folder; `CARGO_MANIFEST_DIR` is the crate's real folder, so the
/// paths [`assets_dir`] and [`reference_dir`] build by default are the
/// same files either way.
pub fn lexically_normal(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component<'_>> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => match out.last() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                // `/..` is `/`.
                Some(Component::RootDir) => {}
                _ => out.push(c),
            },
            _ => out.push(c),
        }
    }
    if out.is_empty() {
        return PathBuf::from(".");
    }
    out.iter().collect()
}

/// The folder of the public reference models: `$ROBOCRAFT_REFERENCE_DIR`,
/// else `../shared/robots/uhg` beside the repository. `None` if absent.
pub fn reference_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("ROBOCRAFT_REFERENCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| beside_the_crate("../../shared/robots/uhg"));
    dir.is_dir().then_some(dir)
}

/// The profile of a reference model (`scene_<name>.xml`, which adds the floor).
pub fn reference_profile(name: &str) -> Result<RobotProfile> {
    let Some(&(_, height)) = REFERENCE_HEAD_HEIGHTS.iter().find(|(n, _)| *n == name) else {
        return Err(unknown(&format!("uhg:{name}")));
    };
    let dir = reference_dir().ok_or_else(|| {
        EnvError::Other(format!(
            "reference model 'uhg:{name}' asked for, but the reference folder ../shared/robots/uhg \
             (or $ROBOCRAFT_REFERENCE_DIR) is absent"
        ))
    })?;
    let mut p = RobotProfile::conventional(name, dir.join(format!("scene_{name}.xml")), height);
    p.source = format!(
        "public reference model {}",
        dir.join(format!("{name}.xml")).display()
    );
    Ok(p)
}

/// Resolves a robot name: a path to a profile TOML, `uhg:<name>` for a
/// reference model, or a bundled robot's name.
pub fn resolve(name: &str) -> Result<RobotProfile> {
    if let Some(r) = name.strip_prefix("uhg:") {
        return reference_profile(r);
    }
    let as_path = Path::new(name);
    if name.ends_with(".toml") || as_path.is_file() {
        return RobotProfile::load(as_path);
    }
    let bundled = assets_dir().join("robots").join(name).join("profile.toml");
    if bundled.is_file() {
        return RobotProfile::load(bundled);
    }
    Err(unknown(name))
}

/// The robot `name` resolves to ([`resolve`]), compiled.
pub fn compile(name: &str) -> Result<Arc<CompiledRobot>> {
    CompiledRobot::from_profile(Arc::new(resolve(name)?))
}

/// The robots `names` resolve to, compiled, in order: an env's pool.
pub fn compile_pool<S: AsRef<str>>(names: &[S]) -> Result<Vec<Arc<CompiledRobot>>> {
    names.iter().map(|n| compile(n.as_ref())).collect()
}

/// The bundled robots: every folder of `assets/robots/` (of
/// `$ROBOCRAFT_ASSETS`) that holds a `profile.toml`, the paper's seven
/// first in its order, then the others by name. A robot added there is
/// listed by `robocraft robots`, `--robot all` and the error for an unknown
/// name without further edits.
pub fn bundled() -> Vec<String> {
    bundled_in(&assets_dir().join("robots"))
}

/// [`bundled`] for the robot folders under `dir`; a name that is not a
/// plain folder name (a dot first, a control character) is left out, as
/// it could not be typed as a robot's name.
fn bundled_in(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("profile.toml").is_file())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| !n.starts_with('.') && !n.chars().any(char::is_control))
        .collect();
    let rank = |n: &String| {
        PAPER_ROBOTS
            .iter()
            .position(|p| p == n)
            .unwrap_or(usize::MAX)
    };
    names.sort_by(|a, b| rank(a).cmp(&rank(b)).then_with(|| a.cmp(b)));
    names
}

/// Names of the robots that resolve here (bundled ones first).
pub fn available() -> Vec<String> {
    let mut names = bundled();
    if reference_dir().is_some() {
        names.extend(
            REFERENCE_HEAD_HEIGHTS
                .iter()
                .map(|(n, _)| format!("uhg:{n}")),
        );
    }
    names
}

fn unknown(name: &str) -> EnvError {
    let known = available();
    EnvError::UnknownRobot {
        name: name.into(),
        known: if known.is_empty() {
            "none found (no bundled robots, no reference folder); a path to a profile TOML also works".into()
        } else {
            format!("{} (or a path to a profile TOML)", known.join(", "))
        },
    }
}

/// One row of `robocraft robots`: a robot's headline figures.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSummary {
    /// The name it resolves by.
    pub name: String,
    /// Standing head height above the feet (m), from its profile.
    pub standing_head_height: f64,
    /// Total mass (kg).
    pub mass: f64,
    /// Degrees of freedom of its joints, the floating base's six excluded.
    pub dof: usize,
    /// Number of actuators (servos).
    pub actuators: usize,
    /// Where it came from (the profile's `source`).
    pub source: String,
}

/// Compiles the robot `name` resolves to and reads its figures.
pub fn summary(name: &str) -> Result<RobotSummary> {
    let robot = compile(name)?;
    let profile = &robot.profile;
    let nv = robot.model.ffi().nv as usize;
    Ok(RobotSummary {
        name: name.to_string(),
        standing_head_height: profile.standing_head_height,
        mass: robot.mass(),
        dof: nv.saturating_sub(6),
        actuators: robot.model.ffi().nu as usize,
        source: profile.source.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bundled list is what `assets/robots/` holds: a new robot's folder
    /// is listed after the paper's robots, in their order; a folder without
    /// a profile, a file and a hidden folder are not robots.
    #[test]
    fn the_bundled_robots_are_the_folders_with_a_profile() {
        let dir = tempfile::tempdir().unwrap();
        for (name, profile) in [
            ("my_bot", true),
            ("sigmaban", true),
            ("bez1", true),
            ("a_bot", true),
            ("no_profile", false),
            (".hidden", true),
        ] {
            std::fs::create_dir(dir.path().join(name)).unwrap();
            if profile {
                std::fs::write(dir.path().join(name).join("profile.toml"), "").unwrap();
            }
        }
        std::fs::write(dir.path().join("README.md"), "").unwrap();
        assert_eq!(
            bundled_in(dir.path()),
            ["bez1", "sigmaban", "a_bot", "my_bot"]
        );
        assert!(bundled_in(&dir.path().join("absent")).is_empty());
        // The shipped folder holds the paper's seven, in its order.
        if std::env::var_os("ROBOCRAFT_ASSETS").is_none() {
            assert_eq!(bundled()[..7], PAPER_ROBOTS.map(String::from));
        }
    }
    use std::path::Component;

    #[test]
    fn lexically_normal_resolves_dots() {
        for (path, normal) in [
            ("/repo/env/../assets", "/repo/assets"),
            ("/repo/env/../../shared/robots/uhg", "/shared/robots/uhg"),
            ("/repo/./env/./x", "/repo/env/x"),
            ("/..", "/"),
            ("/a/../..", "/"),
            ("a/..", "."),
            ("../a/b/..", "../a"),
            ("../../a", "../../a"),
            ("a/b/../../../c", "../c"),
            ("", "."),
        ] {
            assert_eq!(
                lexically_normal(Path::new(path)),
                Path::new(normal),
                "{path}"
            );
        }
    }

    #[test]
    fn bundled_paths_have_no_dot_components() {
        let dots = |p: &Path| {
            p.components()
                .any(|c| matches!(c, Component::ParentDir | Component::CurDir))
        };
        // The defaults, whatever $ROBOCRAFT_ASSETS says in this process.
        for p in [
            beside_the_crate("../assets"),
            beside_the_crate("../../shared/robots/uhg"),
        ] {
            assert!(!dots(&p), "{}", p.display());
            assert!(p.is_absolute(), "{}", p.display());
        }
        assert_eq!(
            beside_the_crate("../assets"),
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .parent()
                .unwrap()
                .join("assets")
        );
        if std::env::var_os("ROBOCRAFT_ASSETS").is_none() {
            assert!(!dots(&assets_dir()), "{}", assets_dir().display());
            for name in PAPER_ROBOTS {
                let profile = resolve(name).unwrap();
                let mjcf = profile.mjcf_path();
                assert!(!dots(&mjcf), "{name}: {}", mjcf.display());
                let file = profile.file.clone().unwrap_or_default();
                assert!(!dots(&file), "{name}: {}", file.display());
            }
        }
    }
}
