//! `robocraft morph`: writes one morphology of a robot — its canonical MJCF,
//! whose SHA-256 names it — after checking the values against the design
//! space's bounds.

use std::path::PathBuf;
use std::sync::Arc;

use robocraft_env::morphology::{DesignSpace, MorphologyStore};
use robocraft_env::robots;
use robocraft_fsutil as fsutil;

use super::overwrite::{refuse_existing, refuse_own_input};

/// Arguments of `robocraft morph`.
#[derive(clap::Args)]
pub struct Args {
    /// The robot: a bundled name, `uhg:<name>` for a reference model, or a path to a profile TOML.
    #[arg(long)]
    pub robot: String,
    /// A parameter's scale factor, `name=value` (e.g. `knee.scale_z=1.1`);
    /// repeatable. Parameters not set stay at 1 (the initial design). See
    /// `robocraft space --robot R` for the names and bounds.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Write the morphology's MJCF to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also keep it in this morphology store, as `<sha256>.xml`.
    #[arg(long)]
    pub store: Option<PathBuf>,
    /// Replace an existing file at --out.
    #[arg(long)]
    pub force: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.out.is_none() && args.store.is_none() {
        anyhow::bail!("say where to write the morphology: --out file.xml and/or --store DIR");
    }
    let profile = Arc::new(robots::resolve(&args.robot)?);
    if let Some(out) = &args.out {
        // The robot's own files are its inputs: never written over.
        refuse_own_input("--out", out, "the robot's MJCF", &profile.mjcf_path())?;
        refuse_own_input("--out", out, "the robot's profile", &profile.file_path())?;
        refuse_existing("--out", out, "a file", args.force)?;
    }
    let space = DesignSpace::from_profile(profile.clone())?;
    let point = space.parse_assignments(&args.set)?;
    let morph = space.build(&point)?;
    let initial = space.compile(&space.initial())?;
    if let Some(out) = &args.out {
        fsutil::write_atomic(out, morph.xml.as_bytes())?;
        println!("wrote {}", out.display());
    }
    if let Some(dir) = &args.store {
        let path = MorphologyStore::open(dir)?.put(&morph)?;
        println!("stored {}", path.display());
    }
    println!("robot {}  morphology {}", profile.name, morph.robot.hash);
    for (name, value) in space.named(&point).iter().filter(|(_, v)| **v != 1.0) {
        println!("  {name} = {value}");
    }
    println!(
        "  mass {:.4} kg (initial {:.4} kg), standing head height {:.4} m (initial {:.4} m)",
        morph.robot.mass(),
        initial.mass(),
        morph.robot.profile.standing_head_height,
        initial.profile.standing_head_height
    );
    Ok(())
}
