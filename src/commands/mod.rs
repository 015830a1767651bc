//! One module per subcommand: its arguments (clap) and its `run`; and
//! `overwrite`, the refusals they share before writing.

pub mod average;
pub mod bench;
pub mod codesign;
pub mod demo;
pub mod design_args;
pub mod distill;
pub mod eval;
pub mod export;
pub mod grid;
pub mod import;
pub mod import_policy;
pub mod morph;
pub mod observation;
pub(crate) mod overwrite;
pub mod refit_critics;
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

/// The `--preset` values: every preset in the registry, each with its
/// one-line description for `--help`, parsed into a [`Preset`](robocraft_codesign::Preset).
pub fn preset_parser() -> impl clap::builder::TypedValueParser<Value = robocraft_codesign::Preset> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(
        robocraft_codesign::PRESETS
            .iter()
            .map(|p| clap::builder::PossibleValue::new(p.name).help(p.about)),
    )
    .try_map(|name| name.parse::<robocraft_codesign::Preset>())
}

/// The `--algorithm` values: every training algorithm in the registry,
/// each with its one-line description for `--help`.
pub fn algorithm_parser()
-> impl clap::builder::TypedValueParser<Value = &'static robocraft_agents::AlgorithmSpec> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(
        robocraft_agents::ALGORITHMS
            .iter()
            .map(|a| clap::builder::PossibleValue::new(a.name).help(a.about)),
    )
    .try_map(|name| robocraft_agents::algorithm_spec(&name))
}

/// The `--searcher` values: every searcher in the registry, each with its
/// one-line description for `--help`.
pub fn searcher_names() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(
        robocraft_codesign::search::REGISTRY
            .iter()
            .map(|s| clap::builder::PossibleValue::new(s.name).help(s.about)),
    )
}
