//! The flags that name the design to draw and the picture size, shared by
//! `render` (stills) and `video` (a policy's get-up).

use std::path::{Path, PathBuf};

/// `--robot`, and the morphology of it to use: `--morphology` or `--run`.
#[derive(clap::Args)]
pub struct DesignArgs {
    /// The robot: a bundled name, `uhg:<name>` for a reference model, or a profile TOML.
    #[arg(long)]
    pub robot: String,
    /// This morphology of the robot (an MJCF written by `robocraft morph`
    /// or a run) instead of its initial design.
    #[arg(long, conflicts_with = "run")]
    pub morphology: Option<PathBuf>,
    /// The best design of this co-design run folder (its `best.xml`).
    #[arg(long)]
    pub run: Option<PathBuf>,
}

impl DesignArgs {
    /// The MJCF of the design asked for (`None`: the robot's initial design).
    pub fn mjcf(&self) -> anyhow::Result<Option<PathBuf>> {
        Ok(match (&self.morphology, &self.run) {
            (Some(m), _) => Some(m.clone()),
            (None, Some(r)) => Some(run_best(r)?),
            (None, None) => None,
        })
    }
}

/// `--width` and `--height` of a picture: a view of a still, a frame of a video.
#[derive(clap::Args)]
pub struct SizeArgs {
    /// Width of a view or frame (pixels).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Height of a view or frame (pixels).
    #[arg(long, default_value_t = 480)]
    pub height: u32,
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
