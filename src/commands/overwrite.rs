//! The refusals a command makes before it writes: an output that is one of
//! its own inputs (always), and an existing checkpoint, robot or model in
//! the output's place (unless `--force`). The atomic writes of
//! `robocraft_fsutil` keep a file whole; these keep the right file.

use std::path::Path;

use robocraft_fsutil as fsutil;

/// Refuses `output` (given as `flag`) when it is, or lies inside, the input
/// `input` (given as `input_flag`): writing it would destroy what the
/// command reads.
pub(crate) fn refuse_own_input(
    flag: &str,
    output: &Path,
    input_flag: &str,
    input: &Path,
) -> anyhow::Result<()> {
    if fsutil::writes_over(output, input) {
        anyhow::bail!(
            "{flag} {}: is {} {input_flag} {}, which this command reads; write the output elsewhere",
            output.display(),
            if fsutil::writes_over(input, output) {
                "the same path as"
            } else {
                "inside"
            },
            input.display()
        );
    }
    Ok(())
}

/// Refuses `output` (given as `flag`) when something is already there, a
/// `what` (a checkpoint, a robot folder, a model) this command would
/// replace, unless `force`.
pub(crate) fn refuse_existing(
    flag: &str,
    output: &Path,
    what: &str,
    force: bool,
) -> anyhow::Result<()> {
    let there = match std::fs::symlink_metadata(output) {
        Ok(meta) if meta.is_dir() => std::fs::read_dir(output)
            .map(|mut entries| entries.next().is_some())
            .unwrap_or(true),
        Ok(meta) if meta.is_file() => true,
        // A link, a named pipe or a device: refused as what it is, --force or not.
        Ok(_) => {
            fsutil::check_replaceable(output)?;
            true
        }
        Err(_) => false,
    };
    if there && !force {
        anyhow::bail!(
            "{flag} {}: holds {what} already; this command would replace it: give --force to \
             replace it, or choose another {flag}",
            output.display()
        );
    }
    Ok(())
}

/// Both refusals for a command that writes a checkpoint to `--out` from
/// `input` (what `input_what` names): not over its own input, and not
/// over files already there unless `force`.
pub(crate) fn refuse_checkpoint_out(
    out: &Path,
    input_what: &str,
    input: &Path,
    force: bool,
) -> anyhow::Result<()> {
    refuse_own_input("--out", out, input_what, input)?;
    refuse_existing("--out", out, "a checkpoint (or other files)", force)
}
