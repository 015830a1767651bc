//! The searchers by name: one registry that everything reading a searcher's
//! name goes through.
//!
//! Each searcher's file declares one [`SearcherSpec`] (its name, the
//! paper's label, a line for `--help`, and how to build it, restore it and
//! fit it to a co-design budget, all over its own typed config), and
//! [`REGISTRY`] lists them. [`SearcherKind`] (a name checked against the
//! registry), [`SearcherConfig`] (one config section per registered
//! searcher), [`SearcherState`] (a snapshot tagged with its searcher's name)
//! and [`make_searcher`] are built on it, so the CLI's help, grid files,
//! collation and config validation all see a new searcher once it is
//! registered: a new searcher is its own file plus one line here.

use std::collections::BTreeMap;
use std::fmt;
use std::hash::{Hash, Hasher};
use std::str::FromStr;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value;

use super::{Result, SearchError, Searcher, bayesopt, cmaes, evolutionary, rl};

/// Every registered searcher, in the order of the paper's tables.
pub const REGISTRY: &[SearcherSpec] = &[evolutionary::SPEC, bayesopt::SPEC, cmaes::SPEC, rl::SPEC];

/// The budget a co-design gives its searcher: what [`SearcherSpec::fit_codesign`]
/// sizes populations and warm-ups by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CodesignBudget {
    /// Morphologies asked per iteration (N_r × N_s).
    pub per_iteration: usize,
    /// Morphologies asked per round (N_s).
    pub per_round: usize,
}

/// One searcher as the registry knows it.
///
/// The functions take and give its config as JSON, so the registry holds
/// searchers of any config type; [`config_of`], [`state_of`] and
/// [`edit_config`] turn it into the searcher's own types.
pub struct SearcherSpec {
    /// The name in configs, grid files and the CLI (`"evo"`).
    pub name: &'static str,
    /// The paper's name (the row label of Table II).
    pub label: &'static str,
    /// One line on the method, for `--help`.
    pub about: &'static str,
    /// Its config with every field at its default (the paper's values).
    pub default_config: fn() -> Result<Value>,
    /// Checks a config's fields and types (an unknown field is an error);
    /// checks that depend on the dimension wait for `build`.
    pub check_config: fn(config: &Value) -> Result<()>,
    /// A searcher over `[0, 1]^dim` seeded with `seed`, from its config.
    pub build: fn(dim: usize, seed: u64, config: &Value) -> Result<Box<dyn Searcher>>,
    /// The searcher back from a snapshot written by its [`Searcher::state`].
    pub restore: fn(state: Value) -> Result<Box<dyn Searcher>>,
    /// Its config fitted to a co-design's budget (population sizes,
    /// warm-ups, a local start around the initial design).
    pub fit_codesign: fn(config: &mut Value, budget: CodesignBudget) -> Result<()>,
}

impl SearcherSpec {
    fn find(name: &str) -> Option<&'static SearcherSpec> {
        let name = name.trim();
        REGISTRY.iter().find(|s| s.name.eq_ignore_ascii_case(name))
    }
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
        allowed: searcher_names("|"),
    }
}

/// A searcher's typed config from its JSON form; unknown fields are errors
/// (each config type denies them), named with the searcher.
pub fn config_of<C: DeserializeOwned>(name: &str, config: &Value) -> Result<C> {
    C::deserialize(config).map_err(|e| SearchError::Config(format!("[searchers.{name}]: {e}")))
}

/// A searcher's typed state from its JSON form.
pub fn state_of<S: DeserializeOwned>(name: &str, state: Value) -> Result<S> {
    serde_json::from_value(state).map_err(|e| SearchError::State(format!("{name}: {e}")))
}

/// The JSON form of a config or state, without its `None` fields: a config
/// also goes into TOML (the run's `config.toml`), which has no null, and a
/// missing field reads back as its default, as a typed struct's `None`
/// does when TOML skips it.
pub fn to_value<T: Serialize>(value: &T) -> Result<Value> {
    let mut v = serde_json::to_value(value).map_err(|e| SearchError::State(e.to_string()))?;
    strip_nulls(&mut v);
    Ok(v)
}

fn strip_nulls(v: &mut Value) {
    match v {
        Value::Object(map) => {
            map.retain(|_, x| !x.is_null());
            map.values_mut().for_each(strip_nulls);
        }
        Value::Array(items) => items.iter_mut().for_each(strip_nulls),
        _ => {}
    }
}

/// Edits a searcher's JSON config through its typed form.
pub fn edit_config<C: Serialize + DeserializeOwned>(
    name: &str,
    config: &mut Value,
    edit: impl FnOnce(&mut C),
) -> Result<()> {
    let mut typed: C = config_of(name, config)?;
    edit(&mut typed);
    *config = to_value(&typed)?;
    Ok(())
}

/// A registered searcher, by name: parses from any registered name
/// (case-insensitive) and serialises as it.
#[derive(Clone, Copy)]
pub struct SearcherKind(&'static SearcherSpec);

impl SearcherKind {
    /// Evolutionary search (`evo`).
    pub const EVO: SearcherKind = SearcherKind(&evolutionary::SPEC);
    /// CMA-ES (`cmaes`).
    pub const CMAES: SearcherKind = SearcherKind(&cmaes::SPEC);
    /// Bayesian optimisation (`bo`).
    pub const BO: SearcherKind = SearcherKind(&bayesopt::SPEC);
    /// The RL searcher (`rl`).
    pub const RL: SearcherKind = SearcherKind(&rl::SPEC);

    /// The kind of a registered spec (what a searcher's `state` tags its
    /// snapshot with).
    pub const fn of(spec: &'static SearcherSpec) -> SearcherKind {
        SearcherKind(spec)
    }

    /// Every registered searcher, in the order of the paper's tables.
    pub fn all() -> impl Iterator<Item = SearcherKind> {
        REGISTRY.iter().map(SearcherKind)
    }

    /// The name that [`FromStr`] accepts.
    pub fn as_str(self) -> &'static str {
        self.0.name
    }

    /// The paper's name for it.
    pub fn label(self) -> &'static str {
        self.0.label
    }

    /// Its registry entry.
    pub fn spec(self) -> &'static SearcherSpec {
        self.0
    }
}

impl PartialEq for SearcherKind {
    fn eq(&self, other: &Self) -> bool {
        self.0.name == other.0.name
    }
}

impl Eq for SearcherKind {}

impl Hash for SearcherKind {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.0.name.hash(state);
    }
}

impl fmt::Debug for SearcherKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "SearcherKind({})", self.0.name)
    }
}

impl fmt::Display for SearcherKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.0.name)
    }
}

impl FromStr for SearcherKind {
    type Err = SearchError;

    fn from_str(s: &str) -> Result<Self> {
        SearcherSpec::find(s)
            .map(SearcherKind)
            .ok_or_else(|| unknown(s))
    }
}

impl Serialize for SearcherKind {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.0.name)
    }
}

impl<'de> Deserialize<'de> for SearcherKind {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// Hyperparameters of every registered searcher, one section each under
/// its name (`[searchers.evo]`); every field defaults to the paper's
/// values, and a section or field no searcher knows is an error.
#[derive(Debug, Clone, PartialEq)]
pub struct SearcherConfig(BTreeMap<&'static str, Value>);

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
    /// The section of `kind`.
    pub fn section(&self, kind: SearcherKind) -> &Value {
        &self.0[kind.as_str()]
    }

    /// The section of `kind` as its typed config.
    pub fn typed<C: DeserializeOwned>(&self, kind: SearcherKind) -> Result<C> {
        config_of(kind.as_str(), self.section(kind))
    }

    /// The section of `kind` replaced by `config` (its typed config).
    pub fn with<C: Serialize>(mut self, kind: SearcherKind, config: &C) -> Result<Self> {
        self.0.insert(kind.as_str(), to_value(config)?);
        Ok(self)
    }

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

impl Serialize for SearcherConfig {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.serialize(s)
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
            let spec = SearcherSpec::find(&name).ok_or_else(|| {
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

/// The serialisable state of any registered searcher (see
/// [`Searcher::state`]): its name and its own state, written as
/// `{"<name>": {...}}`.
#[derive(Debug, Clone)]
pub struct SearcherState {
    kind: SearcherKind,
    state: Value,
}

impl SearcherState {
    /// The snapshot of a searcher of `kind` whose state is `state`.
    pub fn new<S: Serialize>(kind: SearcherKind, state: &S) -> Result<Self> {
        Ok(SearcherState {
            kind,
            state: to_value(state)?,
        })
    }

    /// The kind of searcher this state belongs to.
    pub fn kind(&self) -> SearcherKind {
        self.kind
    }

    /// Builds the searcher back, ready to continue exactly where the snapshot was taken.
    pub fn restore(self) -> Result<Box<dyn Searcher>> {
        (self.kind.0.restore)(self.state)
    }

    /// The state as a JSON value.
    pub fn to_json(&self) -> Result<Value> {
        to_value(self)
    }

    /// Parses a state from a JSON value written by [`SearcherState::to_json`].
    pub fn from_json(value: Value) -> Result<Self> {
        serde_json::from_value(value).map_err(|e| SearchError::State(e.to_string()))
    }
}

impl Serialize for SearcherState {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(1))?;
        map.serialize_entry(self.kind.as_str(), &self.state)?;
        map.end()
    }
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
