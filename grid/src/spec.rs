//! `GRID.toml`: which co-design runs make up a grid, and how each is run.
//!
//! ```toml
//! preset = "quick"                  # any registered preset: quick | medium | paper
//! robots = ["bez1", "sigmaban", "examples/robots/my_robot/profile.toml"]
//! searchers = ["evo", "cmaes", "bo", "rl"]      # any registered searcher
//! finetune = [true, false]          # false: the RQ3 runs (`codesign --no-finetune`)
//! seeds = [0]
//! threads = 2                       # cores per cell (default: [slurm] cpus, else 1)
//! # policy = "runs/my_policy"       # π0 (default: the shipped one)
//!
//! [override]                        # laid over the preset like `codesign --config`
//! iterations = 20
//! [override.finetune]
//! steps = 20000
//!
//! [slurm]                           # resources of each array task
//! cpus = 2
//! mem = "4G"
//! time = "24:00:00"
//! partition = "debug"
//! # account = "my-project"
//! requeue = true
//! # extra = ["--qos=normal"]        # any further sbatch options
//! ```
//!
//! The grid is the product robots × searchers × finetune × seeds, one
//! [`Cell`] each, in that order. Paths (robot profiles, the policy) are
//! taken relative to the grid file's folder when they exist there, else
//! to the working folder, and stored absolute, so a Slurm task started
//! anywhere finds them.
//!
//! serde reads the file into `GridFile` (unknown keys, wrong types and
//! names the preset and searcher registries do not hold are its errors,
//! with toml's line and column); [`GridSpec::parse`] then checks what
//! serde cannot (robots that resolve, no duplicates, ranges, Slurm syntax,
//! `[override]` keys the grid sets itself) and names the key and value.

use std::path::{Path, PathBuf};

use robocraft_codesign::Preset;
use robocraft_codesign::search::{self, SearcherKind};
use serde::{Deserialize, Serialize};

/// The most cells a grid may have (robots × searchers × finetune × seeds):
/// far above the paper's 56, far below a typo in a list of seeds.
pub const MAX_CELLS: usize = 10_000;

/// A grid file that is wrong, named with the file.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// Not TOML, or a key, type or name serde refuses: toml's message
    /// (line, column, the line itself and what is expected there) with
    /// what to do about it.
    #[error("{}: {message}{hint}", file.display())]
    Parse {
        /// The grid file.
        file: PathBuf,
        /// toml's and serde's message.
        message: String,
        /// What to do about it (may be empty).
        hint: String,
    },
    /// A value that parses but is not allowed: the key, its value and what is allowed.
    #[error("{}: {key} = {value}: {allowed}", file.display())]
    Invalid {
        /// The grid file.
        file: PathBuf,
        /// The key (`robots[2]`, `slurm.cpus`, ...).
        key: String,
        /// Its value as written (or `(missing)`).
        value: String,
        /// What is allowed there.
        allowed: String,
    },
}

/// Resources of each Slurm array task (`[slurm]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlurmResources {
    /// `--cpus-per-task`.
    pub cpus: usize,
    /// `--mem` (Slurm's syntax: `4G`, `8000M`).
    pub mem: String,
    /// `--time` (Slurm's syntax: `HH:MM:SS`, `D-HH:MM:SS`, minutes).
    pub time: String,
    /// `--partition`, if any.
    pub partition: Option<String>,
    /// `--account`, if any.
    pub account: Option<String>,
    /// `--requeue`: a preempted or failed node's task is requeued (and resumes).
    pub requeue: bool,
    /// Further `sbatch` options, written as `#SBATCH <option>` lines.
    pub extra: Vec<String>,
}

/// A parsed and checked grid file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// The grid file it was read from.
    pub file: PathBuf,
    /// The preset every cell starts from.
    pub preset: Preset,
    /// Robots as written in the file.
    pub robots: Vec<String>,
    /// Robots as each cell's `codesign --robot` gets them (paths made absolute).
    pub robot_args: Vec<String>,
    /// Searchers.
    pub searchers: Vec<SearcherKind>,
    /// Finetuning on (true) or off (false, the RQ3 ablation).
    pub finetune: Vec<bool>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Cores per cell: the run's `threads` (vector env) and `RAYON_NUM_THREADS` (learner).
    pub threads: usize,
    /// π0, absolute (`None`: the shipped policy).
    pub policy: Option<PathBuf>,
    /// Values laid over the preset (any `codesign --config` key).
    pub overrides: toml::Table,
    /// Slurm resources per task.
    pub slurm: SlurmResources,
}

/// One co-design run of the grid.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Cell {
    /// Folder name under `cells/`: deterministic and file-system safe
    /// (`bez1-evo-ft-s0`; a robot given by a path gets its folder's or
    /// file's name and a hash of the path, `my_robot.3f2a9c1b-evo-ft-s0`).
    pub name: String,
    /// The robot as written in the grid file (the tables' column).
    pub robot: String,
    /// The robot as `codesign --robot` gets it.
    pub robot_arg: String,
    /// The searcher.
    pub searcher: String,
    /// Whether the policy is finetuned.
    pub finetune: bool,
    /// The run's seed.
    pub seed: u64,
}

/// The grid file as written, before its checks: serde refuses an unknown
/// key ([`deny_unknown_fields`](serde)), a wrong type, and a preset or
/// searcher name that is not registered (their registries parse them).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    #[serde(default)]
    preset: Preset,
    robots: Option<Vec<String>>,
    searchers: Option<Vec<SearcherKind>>,
    #[serde(default = "finetune_default", deserialize_with = "bool_or_list")]
    finetune: Vec<bool>,
    #[serde(default = "seeds_default")]
    seeds: Vec<u64>,
    threads: Option<i64>,
    policy: Option<String>,
    #[serde(default, rename = "override")]
    overrides: toml::Table,
    #[serde(default)]
    slurm: SlurmFile,
}

/// `[slurm]` as written.
#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SlurmFile {
    cpus: Option<i64>,
    mem: Option<String>,
    time: Option<String>,
    partition: Option<String>,
    account: Option<String>,
    requeue: Option<bool>,
    extra: Option<Vec<String>>,
}

fn finetune_default() -> Vec<bool> {
    vec![true]
}

fn seeds_default() -> Vec<u64> {
    vec![0]
}

/// `finetune = true` as `[true]`, or a list of booleans as it is.
fn bool_or_list<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<bool>, D::Error> {
    struct BoolOrList;
    impl<'de> serde::de::Visitor<'de> for BoolOrList {
        type Value = Vec<bool>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("true, false or a list of them: [true], [false] or [true, false]")
        }
        fn visit_bool<E>(self, b: bool) -> Result<Vec<bool>, E> {
            Ok(vec![b])
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(
            self,
            mut seq: A,
        ) -> Result<Vec<bool>, A::Error> {
            let mut list = Vec::new();
            while let Some(b) = seq.next_element()? {
                list.push(b);
            }
            Ok(list)
        }
    }
    d.deserialize_any(BoolOrList)
}

/// The hint added to serde's message: where a key it does not know may belong.
fn parse_hint(message: &str) -> &'static str {
    if !message.contains("unknown field") {
        ""
    } else if message.contains("`cpus`") {
        " ([slurm] holds the sbatch resources; any other option goes in its `extra` list)"
    } else {
        " (a grid file lists what varies over its cells; settings of the runs go in [override])"
    }
}

/// Cores per cell and per Slurm task: at least one, at most 4096.
const CORES: std::ops::RangeInclusive<i64> = 1..=4096;

impl GridSpec {
    /// Reads and checks a grid file.
    pub fn load(path: &Path) -> Result<Self, GridError> {
        let text = robocraft_fsutil::read_settings(path).map_err(|e| GridError::Invalid {
            file: path.to_owned(),
            key: "(file)".into(),
            value: path.display().to_string(),
            allowed: format!("cannot be read: {e}"),
        })?;
        Self::parse(&text, path)
    }

    /// Parses and checks the text of a grid file; `path` names it in errors
    /// and is the folder relative paths start from.
    pub fn parse(text: &str, path: &Path) -> Result<Self, GridError> {
        let file: GridFile = toml::from_str(text).map_err(|e| {
            let message = e.to_string();
            GridError::Parse {
                file: path.to_owned(),
                hint: parse_hint(&message).into(),
                message: message.trim_end().to_string(),
            }
        })?;
        let err = |key: &str, value: String, allowed: String| GridError::Invalid {
            file: path.to_owned(),
            key: key.into(),
            value,
            allowed,
        };
        let base = path.parent().unwrap_or(Path::new(""));

        let robots = non_empty(file.robots, "robots", "robots", &err)?;
        let mut robot_args = Vec::new();
        for (i, r) in robots.iter().enumerate() {
            let arg = resolve_robot(r, base);
            if let Err(e) = robocraft_env::robots::resolve(&arg) {
                return Err(err(
                    &format!("robots[{i}]"),
                    format!("{r:?}"),
                    e.to_string(),
                ));
            }
            robot_args.push(arg);
        }
        check_unique(&robots, "robots", &err)?;

        let searchers = non_empty(
            file.searchers,
            "searchers",
            &format!("registered searchers ({})", search::searcher_names(", ")),
            &err,
        )?;
        let names: Vec<String> = searchers.iter().map(|s| s.as_str().to_string()).collect();
        check_unique(&names, "searchers", &err)?;

        let finetune = file.finetune;
        check_defaulted_list(
            &finetune,
            "finetune",
            "use [true], [false] or [true, false]",
            &err,
        )?;
        let seeds = file.seeds;
        check_defaulted_list(&seeds, "seeds", "name at least one seed", &err)?;

        let cores = |key: &str, v: Option<i64>| -> Result<Option<usize>, GridError> {
            match v {
                None => Ok(None),
                Some(n) if CORES.contains(&n) => Ok(Some(n as usize)),
                Some(n) => Err(err(
                    key,
                    n.to_string(),
                    format!("an integer from {} to {}", CORES.start(), CORES.end()),
                )),
            }
        };
        let slurm = file.slurm;
        let threads = cores("threads", file.threads)?;
        let cpus = cores("slurm.cpus", slurm.cpus)?;
        let threads = threads.or(cpus).unwrap_or(1);
        let cpus = cpus.unwrap_or(threads);
        if cpus < threads {
            return Err(err(
                "slurm.cpus",
                cpus.to_string(),
                format!("at least the cores per cell, threads = {threads}"),
            ));
        }
        let text_key =
            |key: &str, v: Option<String>, check: fn(&str) -> bool, allowed: &str| match v {
                Some(s) if !check(&s) => Err(err(
                    &format!("slurm.{key}"),
                    format!("{s:?}"),
                    allowed.into(),
                )),
                v => Ok(v),
            };
        let mem = text_key(
            "mem",
            slurm.mem,
            valid_mem,
            "a string like \"4G\", \"8000M\" (sbatch --mem)",
        )?
        .unwrap_or_else(|| "4G".into());
        let time = text_key(
            "time",
            slurm.time,
            valid_time,
            "a string like \"24:00:00\", \"2-00:00:00\" or \"90\" (sbatch --time)",
        )?
        .unwrap_or_else(|| "24:00:00".into());
        let partition = text_key(
            "partition",
            slurm.partition,
            valid_word,
            "a partition name (no spaces)",
        )?;
        let account = text_key(
            "account",
            slurm.account,
            valid_word,
            "an account name (no spaces)",
        )?;
        let extra = slurm.extra.unwrap_or_default();
        for (i, s) in extra.iter().enumerate() {
            if !s.starts_with('-') || s.contains('\n') {
                return Err(err(
                    &format!("slurm.extra[{i}]"),
                    format!("{s:?}"),
                    "an sbatch option on one line, starting with '-'".into(),
                ));
            }
        }

        let policy = match file.policy {
            None => None,
            Some(s) => {
                let p = resolve_path(&s, base);
                if !p.exists() {
                    return Err(err(
                        "policy",
                        format!("{s:?}"),
                        "a checkpoint folder that exists".into(),
                    ));
                }
                Some(absolute(&p))
            }
        };
        let overrides = file.overrides;
        for (k, allowed) in [
            ("robot", "set by the grid's robots"),
            ("searcher", "set by the grid's searchers"),
            ("preset", "set by the grid's preset"),
            ("seed", "set by the grid's seeds"),
            ("policy", "set by the grid's policy key"),
        ] {
            if let Some(v) = overrides.get(k) {
                return Err(err(&format!("override.{k}"), v.to_string(), allowed.into()));
            }
        }
        if let Some(toml::Value::Table(f)) = overrides.get("finetune")
            && let Some(v) = f.get("enabled")
        {
            return Err(err(
                "override.finetune.enabled",
                v.to_string(),
                "set by the grid's finetune list".into(),
            ));
        }

        // Counted before any cell is made: a grid file with lists of
        // thousands would otherwise write a huge grid.json and start them.
        let cells = [robots.len(), searchers.len(), finetune.len(), seeds.len()]
            .iter()
            .try_fold(1usize, |n, &k| n.checked_mul(k))
            .unwrap_or(usize::MAX);
        if cells > MAX_CELLS {
            return Err(err(
                "seeds",
                format!(
                    "{} robots × {} searchers × {} finetune × {} seeds = {cells} cells",
                    robots.len(),
                    searchers.len(),
                    finetune.len(),
                    seeds.len()
                ),
                format!("a grid of at most {MAX_CELLS} cells (split it into several grids)"),
            ));
        }

        Ok(Self {
            file: path.to_owned(),
            preset: file.preset,
            robots,
            robot_args,
            searchers,
            finetune,
            seeds,
            threads,
            policy,
            overrides,
            slurm: SlurmResources {
                cpus,
                mem,
                time,
                partition,
                account,
                requeue: slurm.requeue.unwrap_or(true),
                extra,
            },
        })
    }

    /// The cells, in the order robots × searchers × finetune × seeds.
    pub fn cells(&self) -> Vec<Cell> {
        let mut cells = Vec::new();
        for (robot, arg) in self.robots.iter().zip(&self.robot_args) {
            for s in &self.searchers {
                for &ft in &self.finetune {
                    for &seed in &self.seeds {
                        cells.push(Cell {
                            name: cell_name(robot, s.as_str(), ft, seed),
                            robot: robot.clone(),
                            robot_arg: arg.clone(),
                            searcher: s.as_str().to_string(),
                            finetune: ft,
                            seed,
                        });
                    }
                }
            }
        }
        cells
    }

    /// The override file every cell's `codesign --config` gets: the grid's
    /// `[override]` with `threads` set to the cores per cell (unless the
    /// override sets it).
    pub fn override_toml(&self) -> String {
        let mut t = self.overrides.clone();
        t.entry("threads")
            .or_insert(toml::Value::Integer(self.threads as i64));
        toml::to_string_pretty(&t).unwrap_or_default()
    }

    /// The name of the preset.
    pub fn preset_name(&self) -> &'static str {
        self.preset.as_str()
    }
}

/// The deterministic, file-system-safe folder name of a cell.
pub fn cell_name(robot: &str, searcher: &str, finetune: bool, seed: u64) -> String {
    let slug = robocraft_codesign::report::robot_slug(robot);
    let plain = slug == robot && !robot.starts_with('.');
    let robot_part = if plain {
        slug
    } else {
        format!(
            "{}.{:08x}",
            slug.trim_start_matches('.'),
            fnv1a(robot) as u32
        )
    };
    format!(
        "{robot_part}-{searcher}-{}-s{seed}",
        if finetune { "ft" } else { "noft" }
    )
}

/// FNV-1a, 64 bits: a stable hash (std's `Hasher`s are not stable across versions).
fn fnv1a(s: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A required list that names at least one value: missing or empty, it
/// would make an empty grid.
fn non_empty<T>(
    list: Option<Vec<T>>,
    key: &str,
    what: &str,
    err: &dyn Fn(&str, String, String) -> GridError,
) -> Result<Vec<T>, GridError> {
    match list {
        None => Err(err(
            key,
            "(missing)".into(),
            format!("a non-empty list of {what} is required"),
        )),
        Some(l) if l.is_empty() => Err(err(
            key,
            "[]".into(),
            format!("an empty list makes an empty grid; name at least one of the {what}"),
        )),
        Some(l) => Ok(l),
    }
}

/// Checks a list that has a default when left out (`finetune`, `seeds`):
/// written empty it makes an empty grid (`instead` says what to write),
/// and no value may stand twice.
fn check_defaulted_list<T: ToString>(
    list: &[T],
    key: &str,
    instead: &str,
    err: &dyn Fn(&str, String, String) -> GridError,
) -> Result<(), GridError> {
    if list.is_empty() {
        return Err(err(
            key,
            "[]".into(),
            format!("an empty list makes an empty grid; {instead}"),
        ));
    }
    let names: Vec<String> = list.iter().map(T::to_string).collect();
    check_unique(&names, key, err)
}

fn check_unique(
    names: &[String],
    key: &str,
    err: &dyn Fn(&str, String, String) -> GridError,
) -> Result<(), GridError> {
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(err(
                &format!("{key}[{i}]"),
                format!("{n:?}"),
                "listed twice; each value once".into(),
            ));
        }
    }
    Ok(())
}

fn resolve_path(s: &str, base: &Path) -> PathBuf {
    let p = Path::new(s);
    if p.is_absolute() {
        return p.to_owned();
    }
    let beside = base.join(p);
    if !base.as_os_str().is_empty() && beside.exists() {
        beside
    } else {
        p.to_owned()
    }
}

fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_owned())
}

/// A robot as `codesign --robot` should get it: a profile path made
/// absolute (relative to the grid file's folder where it exists there), a
/// bundled or `uhg:` name as it is.
fn resolve_robot(r: &str, base: &Path) -> String {
    if r.starts_with("uhg:") {
        return r.into();
    }
    let p = resolve_path(r, base);
    if r.ends_with(".toml") || p.is_file() {
        absolute(&p).display().to_string()
    } else {
        r.into()
    }
}

fn valid_word(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | ','))
}

fn valid_mem(s: &str) -> bool {
    let digits = s.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
    !digits.is_empty() && digits.len() + 1 >= s.len() && digits.chars().all(|c| c.is_ascii_digit())
}

fn valid_time(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_digit() || matches!(c, ':' | '-'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_safe_and_distinct() {
        assert_eq!(cell_name("bez1", "evo", true, 0), "bez1-evo-ft-s0");
        let a = cell_name("a/my_robot/profile.toml", "bo", false, 3);
        let b = cell_name("b/my_robot/profile.toml", "bo", false, 3);
        assert!(
            a.starts_with("my_robot.") && a.ends_with("-bo-noft-s3"),
            "{a}"
        );
        assert_ne!(a, b);
        assert!(
            a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        );
        assert!(cell_name("uhg:bez1", "rl", true, 1).starts_with("uhg_bez1."));
    }

    #[test]
    fn slurm_syntax() {
        assert!(valid_mem("4G") && valid_mem("8000") && !valid_mem("4 G") && !valid_mem("G"));
        assert!(valid_time("24:00:00") && valid_time("2-00:00:00") && !valid_time("1h"));
    }
}
