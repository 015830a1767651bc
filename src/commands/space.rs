//! `robocraft space`: a robot's design space — every parameter, its bounds
//! and what it edits in the model (paper Table I).

use std::sync::Arc;

use robocraft_env::morphology::DesignSpace;
use robocraft_env::robots;

/// Arguments of `robocraft space`.
#[derive(clap::Args)]
pub struct Args {
    /// The robot: a bundled name, `uhg:<name>` for a reference model, or a path to a profile TOML.
    #[arg(long)]
    pub robot: String,
    /// Print the parameters and groups as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let profile = Arc::new(robots::resolve(&args.robot)?);
    let space = DesignSpace::from_profile(profile)?;
    if args.json {
        let value = serde_json::json!({
            "robot": space.profile().name,
            "mjcf": space.profile().mjcf_path(),
            "parameters": space.parameters(),
            "link_groups": space.link_groups(),
            "joint_groups": space.joint_groups(),
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    print!("{}", space.describe());
    println!("\nlink groups (a left body and its right twin share parameters):");
    for g in space.link_groups() {
        let folded = if g.folded.is_empty() {
            String::new()
        } else {
            format!("  (+ welded: {})", g.folded.join(", "))
        };
        println!("  {:<16} {}{folded}", g.name, g.bodies.join(", "));
    }
    println!("joint groups:");
    for g in space.joint_groups() {
        println!("  {:<16} {}", g.name, g.joints.join(", "));
    }
    println!(
        "\nwrite one morphology with: robocraft morph --robot {} --set <parameter>=<value> ... --out file.xml",
        args.robot
    );
    Ok(())
}
