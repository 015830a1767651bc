//! The searchers by name: the one list ([`REGISTRY`]) that everything
//! reading a searcher's name goes through.
//!
//! Each searcher's file declares a [`SearcherSpec`] (`spec.rs`) and
//! [`REGISTRY`] lists them. Parsing a [`SearcherKind`], the default and
//! the check of a [`SearcherConfig`], reading a [`SearcherState`] and
//! [`make_searcher`] look the name up here, so the CLI's help, grid files,
//! collation and config validation all see a new searcher once it is
//! registered: a new searcher is its own file plus one line here.

use std::collections::BTreeMap;
use std::str::FromStr;

use serde::{Deserialize, Deserializer};
use serde_json::Value;

use super::spec::{CodesignBudget, SearcherConfig, SearcherKind, SearcherSpec, SearcherState};
use super::{Result, SearchError, Searcher, bayesopt, cmaes, evolutionary, rl};

/// Every registered searcher, in the order of the paper's tables.
pub const REGISTRY: &[SearcherSpec] = &[evolutionary::SPEC, bayesopt::SPEC, cmaes::SPEC, rl::SPEC];

/// The registered spec named `name` (case-insensitive).
fn find(name: &str) -> Option<&'static SearcherSpec> {
    let name = name.trim();
    REGISTRY.iter().find(|s| s.name.eq_ignore_ascii_case(name))
}

/// The registered names, joined by `sep` (for messages and help).
pub fn searcher_names(sep: &str) -> String {
    REGISTRY
        .iter()
        .map(|s| s.name)
        .collect::<Vec<_>>()
        .join(sep)
}

fn unknown(name: &str) -> SearchError {
    SearchError::UnknownKind {
        name: name.to_string(),
        allowed: searcher_names(", "),
    }
}

impl SearcherKind {
    /// Evolutionary search (`evo`).
    pub const EVO: SearcherKind = SearcherKind(&evolutionary::SPEC);
    /// CMA-ES (`cmaes`).
    pub const CMAES: SearcherKind = SearcherKind(&cmaes::SPEC);
    /// Bayesian optimisation (`bo`).
    pub const BO: SearcherKind = SearcherKind(&bayesopt::SPEC);
    /// The RL searcher (`rl`).
    pub const RL: SearcherKind = SearcherKind(&rl::SPEC);

    /// Every registered searcher, in the order of the paper's tables.
    pub fn all() -> impl Iterator<Item = SearcherKind> {
        REGISTRY.iter().map(SearcherKind)
    }
}

impl FromStr for SearcherKind {
    type Err = SearchError;

    fn from_str(s: &str) -> Result<Self> {
        find(s).map(SearcherKind).ok_or_else(|| unknown(s))
    }
}

impl<'de> Deserialize<'de> for SearcherKind {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

impl Default for SearcherConfig {
    fn default() -> Self {
        let sections = REGISTRY
            .iter()
            .map(|s| {
                let value = (s.default_config)().expect("a searcher's default config serialises");
                (s.name, value)
            })
            .collect();
        SearcherConfig(sections)
    }
}

impl SearcherConfig {
    /// Every section fitted to a co-design's budget.
    pub fn fit_codesign(&mut self, budget: CodesignBudget) -> Result<()> {
        for spec in REGISTRY {
            let section = self.0.get_mut(spec.name).expect("one section per searcher");
            (spec.fit_codesign)(section, budget)?;
        }
        Ok(())
    }

    /// Checks every section against its searcher's config type (unknown
    /// fields, wrong types).
    pub fn validate(&self) -> Result<()> {
        REGISTRY
            .iter()
            .try_for_each(|spec| (spec.check_config)(&self.0[spec.name]))
    }
}

impl<'de> Deserialize<'de> for SearcherConfig {
    /// Missing sections and fields take their defaults; a section that names
    /// no registered searcher, or a field its searcher does not know, is an
    /// error naming it.
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error;
        let given = BTreeMap::<String, Value>::deserialize(d)?;
        let mut config = SearcherConfig::default();
        for (name, section) in given {
            let spec = find(&name).ok_or_else(|| {
                D::Error::custom(format!(
                    "unknown searcher section [searchers.{name}]: the searchers are {}",
                    searcher_names(", ")
                ))
            })?;
            let mut merged = config.0[spec.name].clone();
            merge_json(&mut merged, section);
            (spec.check_config)(&merged).map_err(D::Error::custom)?;
            config.0.insert(spec.name, merged);
        }
        Ok(config)
    }
}

/// Lays `over`'s fields over `base`'s (objects merge key by key).
fn merge_json(base: &mut Value, over: Value) {
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                merge_json(b.entry(k).or_insert(Value::Null), v);
            }
        }
        (b, o) => *b = o,
    }
}

/// Builds a searcher of `kind` over `[0, 1]^dim`, seeded with `seed`.
///
/// Errors when `dim` is zero or the configuration of that kind is invalid.
pub fn make_searcher(
    kind: SearcherKind,
    dim: usize,
    seed: u64,
    config: &SearcherConfig,
) -> Result<Box<dyn Searcher>> {
    (kind.0.build)(dim, seed, config.section(kind))
}

impl<'de> Deserialize<'de> for SearcherState {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error;
        let map = BTreeMap::<String, Value>::deserialize(d)?;
        let mut entries = map.into_iter();
        match (entries.next(), entries.next()) {
            (Some((name, state)), None) => {
                let kind = SearcherKind::from_str(&name).map_err(D::Error::custom)?;
                Ok(SearcherState { kind, state })
            }
            _ => Err(D::Error::custom(
                "a searcher state is one entry, {\"<searcher name>\": {...}}",
            )),
        }
    }
}
