//! A checkpoint's actor as an ONNX file: picks the exporter for the
//! checkpoint's algorithm (SAC/CrossQ in `export.rs`, PPO in
//! `export_ppo.rs`) and writes its bytes atomically.

use std::path::Path;

use robocraft_agents::run::load_agent_weights;

use crate::export::export_actor;
use crate::export_ppo::export_ppo_actor;
use crate::{OnnxError, Result};

/// Writes the actor of the checkpoint in `dir` (SAC/CrossQ or PPO) as ONNX to `out` (written
/// beside, then renamed).
pub fn export_checkpoint(dir: &Path, out: &Path) -> Result<()> {
    let bytes = if robocraft_agents::run::is_ppo_checkpoint(dir) {
        let agent = robocraft_agents::run::load_ppo_agent(dir, None)?;
        export_ppo_actor(&agent)?
    } else {
        export_actor(&load_agent_weights(dir)?)?
    };
    robocraft_fsutil::write_atomic(out, &bytes)
        .map_err(|e| OnnxError::Graph(format!("writing {}: {e}", out.display())))?;
    Ok(())
}
