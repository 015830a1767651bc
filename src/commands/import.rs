//! `robocraft import`: converts a humanoid MJCF into a mesh-free model and a
//! profile (see `robocraft_env::import` for the method), or regenerates the
//! seven bundled robots from the public reference models.

use std::path::PathBuf;

use anyhow::Context;
use robocraft_env::RobotProfile;
use robocraft_env::import::{self, ImportOptions, Imported};
use robocraft_env::robots;

use super::overwrite::{refuse_existing, refuse_own_input};

/// Arguments of `robocraft import`.
#[derive(clap::Args)]
pub struct Args {
    /// The MJCF to import (the robot alone, or a scene including it).
    #[arg(required_unless_present = "bundled")]
    pub mjcf: Option<PathBuf>,
    /// The robot's name: the profile's `name` and the MJCF file's stem.
    #[arg(long, required_unless_present = "bundled")]
    pub name: Option<String>,
    /// Output folder. Default: `assets/robots/<name>` (with `--bundled`: `assets/robots`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Standing head height above the feet (m). Default: measured in the zero pose.
    #[arg(long)]
    pub standing_head_height: Option<f64>,
    /// A profile TOML whose names (sites, sensors, actuators, free joint) the
    /// model uses, for models that do not follow the shared conventions.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Rebuild a geom whose mesh file is missing from its body's inertial and
    /// the attachment points of its children, instead of failing.
    #[arg(long)]
    pub missing_mesh_from_inertia: bool,
    /// Where the model came from (stored in the profile). Default: the input path.
    #[arg(long)]
    pub source: Option<String>,
    /// Regenerate the seven bundled robots from the public reference models
    /// (`../shared/robots/uhg`, or `--reference-dir`).
    #[arg(long, conflicts_with_all = ["mjcf", "name", "profile", "standing_head_height", "source", "missing_mesh_from_inertia"])]
    pub bundled: bool,
    /// Folder of the reference models, for `--bundled`.
    #[arg(long, requires = "bundled")]
    pub reference_dir: Option<PathBuf>,
    /// Replace an existing robot folder at --out (`--bundled` replaces the
    /// bundled robots without it: that is what it is for).
    #[arg(long)]
    pub force: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.bundled {
        let reference = match args.reference_dir.clone().or_else(robots::reference_dir) {
            Some(dir) => dir,
            None => anyhow::bail!(
                "--bundled needs the public reference models: ../shared/robots/uhg is absent \
                 (pass --reference-dir or set ROBOCRAFT_REFERENCE_DIR)"
            ),
        };
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| robots::assets_dir().join("robots"));
        for name in robots::PAPER_ROBOTS {
            let imported = import::import_reference(&reference, name)
                .with_context(|| format!("importing {name}"))?;
            let profile = imported.write(&out.join(name))?;
            summarise(&imported, &profile);
        }
        return Ok(());
    }
    let (Some(mjcf), Some(name)) = (args.mjcf, args.name) else {
        anyhow::bail!("give the MJCF to import and --name (or --bundled)");
    };
    let out = args
        .out
        .unwrap_or_else(|| robots::assets_dir().join("robots").join(&name));
    refuse_existing("--out", &out, "a robot folder (or other files)", args.force)?;
    let names = match &args.profile {
        Some(p) => Some(
            RobotProfile::load(p)
                .with_context(|| format!("reading the names profile {}", p.display()))?,
        ),
        None => None,
    };
    let options = ImportOptions {
        name: name.clone(),
        standing_head_height: args.standing_head_height,
        names,
        missing_mesh_from_inertia: args.missing_mesh_from_inertia,
        source: args.source,
        notes: Vec::new(),
    };
    let conventional = options.names.is_none();
    let imported = import::import_mjcf(&mjcf, &options).map_err(|e| {
        let hint = matches!(e, robocraft_env::EnvError::MissingElement { .. }) && conventional;
        let e = anyhow::Error::from(e);
        if hint {
            e.context(
                "the model does not use the shared conventions' names: map its own names with \
                 --profile <names.toml> (see docs/profiles.md)",
            )
        } else {
            e
        }
    })?;
    let written = [out.join(&imported.profile.mjcf), out.join("profile.toml")];
    for file in &written {
        refuse_own_input("--out", file, "the MJCF", &mjcf)?;
        if let Some(names) = &args.profile {
            refuse_own_input("--out", file, "--profile", names)?;
        }
    }
    let profile = imported.write(&out)?;
    summarise(&imported, &profile);
    Ok(())
}

fn summarise(imported: &Imported, profile: &std::path::Path) {
    let p = &imported.profile;
    println!(
        "{}: wrote {} and {} ({} mesh geoms fitted, {} exclusions added, standing head height {:.4} m)",
        p.name,
        profile.with_file_name(&p.mjcf).display(),
        profile.display(),
        imported.fits.len(),
        imported.exclusions_added.len(),
        p.standing_head_height
    );
    for line in &imported.rebuilt {
        println!("  {line}");
    }
}
