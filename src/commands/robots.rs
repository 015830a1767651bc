//! `robocraft robots`: the bundled robots, with their headline figures and
//! where each came from.

use robocraft_env::robots;

/// Arguments of `robocraft robots`.
#[derive(clap::Args)]
pub struct Args {
    /// Also list the public reference models (`uhg:<name>`) where their folder is present.
    #[arg(long)]
    pub reference: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut names = robots::bundled();
    if args.reference && robots::reference_dir().is_some() {
        // Bez2's public copy lacks its torso mesh and does not load.
        names.extend(robots::PAPER_ROBOTS.iter().map(|n| format!("uhg:{n}")));
    }
    println!(
        "{:<14} {:>10} {:>9} {:>4} {:>9}  source",
        "robot", "head h (m)", "mass (kg)", "DoF", "actuators"
    );
    let mut failures = 0;
    for name in &names {
        match robots::summary(name) {
            Ok(s) => println!(
                "{:<14} {:>10.3} {:>9.3} {:>4} {:>9}  {}",
                s.name, s.standing_head_height, s.mass, s.dof, s.actuators, s.source
            ),
            Err(e) => {
                failures += 1;
                println!("{name:<14} does not load: {e}");
            }
        }
    }
    println!(
        "head h: standing head height above the feet (the env's success threshold); \
         DoF excludes the floating base. Bundled robots live in {}; \
         regenerate them with `robocraft import --bundled`.",
        robots::assets_dir().join("robots").display()
    );
    if failures == names.len() {
        anyhow::bail!("no robot loads");
    }
    Ok(())
}
