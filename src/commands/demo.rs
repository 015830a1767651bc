//! `robocraft demo`: the README's main job — a quick co-design (Algorithm 1,
//! `quick` preset) on a bundled robot, starting from the shipped pretrained
//! policy, ending with the report's path and the headline numbers.

use std::path::PathBuf;

use robocraft_codesign::Preset;

/// Arguments of `robocraft demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Robot to co-design.
    #[arg(long, default_value = "bez1")]
    pub robot: String,
    /// Morphology searcher (any registered searcher).
    #[arg(long, default_value = "evo", value_parser = super::searcher_names())]
    pub searcher: String,
    /// Pretrained policy (default: the shipped one in assets/policy).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Parent folder of the demo's run folder.
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    // A fresh folder each time: earlier demo runs are kept.
    let out = (1..)
        .map(|k| args.runs.join(format!("demo-{}-{k}", args.robot)))
        .find(|p| !p.exists())
        .expect("an unused folder name");
    println!(
        "robocraft demo: quick co-design of {} with the {} searcher into {}",
        args.robot,
        args.searcher,
        out.display()
    );
    let started = std::time::Instant::now();
    super::codesign::run(super::codesign::Args {
        robot: args.robot,
        searcher: args.searcher,
        preset: Preset::QUICK,
        policy: args.policy,
        config: None,
        seed: None,
        no_finetune: false,
        out: Some(out),
        resume: None,
        observation: Default::default(),
    })?;
    println!("  demo wall time: {:.0} s", started.elapsed().as_secs_f64());
    Ok(())
}
