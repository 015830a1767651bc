//! One module per subcommand: its arguments (clap) and its `run`; and
//! `overwrite`, the refusals they share before writing.

pub mod average;
pub mod bench;
pub mod codesign;
pub mod demo;
pub mod distill;
pub mod eval;
pub mod export;
pub mod grid;
pub mod import;
pub mod import_policy;
pub mod morph;
pub mod observation;
pub(crate) mod overwrite;
pub mod render;
pub mod report;
pub mod report_media;
pub mod robots;
pub mod rollout;
pub mod select;
pub mod space;
pub mod train;
pub mod train_ppo;
pub mod video;

/// The `--searcher` values: every searcher in the registry, each with its
/// one-line description for `--help`.
pub fn searcher_names() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(
        robocraft_codesign::search::REGISTRY
            .iter()
            .map(|s| clap::builder::PossibleValue::new(s.name).help(s.about)),
    )
}
