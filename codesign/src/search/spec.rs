//! What every searcher's file declares and the types built on it: a
//! searcher's [`SearcherSpec`] (its name, the paper's label, a line for
//! `--help`, and how to build, restore and fit it over its own typed
//! config), [`SearcherKind`] (a registered searcher), [`SearcherConfig`]
//! (one config section per searcher), [`SearcherState`] (a snapshot tagged
//! with its searcher's name) and the helpers that turn a JSON config or
//! state into a searcher's own types. The list of searchers and the
//! look-ups by name are in `registry.rs`, so that a searcher's file
//! imports this file and nothing imports it back.

use std::collections::BTreeMap;
use std::fmt;
use std::hash::{Hash, Hasher};

use serde::de::DeserializeOwned;
use serde::{Serialize, Serializer};
use serde_json::Value;

use super::{Result, SearchError, Searcher};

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
pub struct SearcherKind(pub(crate) &'static SearcherSpec);

impl SearcherKind {
    /// The kind of a registered spec (what a searcher's `state` tags its
    /// snapshot with).
    pub const fn of(spec: &'static SearcherSpec) -> SearcherKind {
        SearcherKind(spec)
    }

    /// The name that [`FromStr`](std::str::FromStr) accepts.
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

impl Serialize for SearcherKind {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.0.name)
    }
}

/// Hyperparameters of every registered searcher, one section each under
/// its name (`[searchers.evo]`); every field defaults to the paper's
/// values, and a section or field no searcher knows is an error.
#[derive(Debug, Clone, PartialEq)]
pub struct SearcherConfig(pub(crate) BTreeMap<&'static str, Value>);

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
}

impl Serialize for SearcherConfig {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

/// The serialisable state of any registered searcher (see
/// [`Searcher::state`]): its name and its own state, written as
/// `{"<name>": {...}}`.
#[derive(Debug, Clone)]
pub struct SearcherState {
    pub(crate) kind: SearcherKind,
    pub(crate) state: Value,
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
