//! Grid files: the TOML a researcher writes, its validation, and its expansion into jobs.
//!
//! A grid names a sweep, its results directory, one or more tasks with budgets, the state and action
//! representations, the seeds and overrides of the algorithm, environment and evaluation settings
//! (globally and per task), and the settings it sweeps beyond those: its variants (`[axes]`, every
//! combination of their values, or a `[[variants]]` list), each run over the grid into its own folder,
//! and the command line's `--set` overrides over everything. Defaults are the paper's (SPEC §3–5);
//! everything is resolved here, so a job file alone says exactly what produced its result.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::job::task_defaults;
use crate::job::{ActionRepresentation, Algorithm, Checkpoint, Env, Eval, Job, Task};
use lierl_orientation::{ACTION_REPRESENTATION_NAMES as ACTION_REPRS, REPRESENTATION_NAMES as STATE_REPRS};

/// The tasks' names (SPEC §3; the type is `job::Task`).
pub const TASKS: &[&str] = Task::NAMES;

#[derive(Debug, thiserror::Error)]
pub enum GridError {
    // `error`, not `source`: the message holds it already (a chained source would print it twice).
    #[error("cannot read grid file {path}: {error}")]
    Read { path: PathBuf, error: std::io::Error },
    #[error("grid file {path} is not valid: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("grid file {path}: {message}")]
    Invalid { path: PathBuf, message: String },
    /// `--seeds` selected none of the grid's jobs.
    #[error("{path}: no job has seed {seeds} (its seeds: {had}); pick from those, or leave --seeds out for all")]
    NoSeed { path: PathBuf, seeds: String, had: String },
}

/// A list of names, or the string "all".
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(untagged, expecting = "a list of representation names (e.g. [\"tangent\", \"quat\"]) or \"all\"")]
pub enum Names {
    All(String),
    List(Vec<String>),
}

/// A seed count (seeds 0..n) or an explicit list.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(untagged, expecting = "a seed count (e.g. 5, for seeds 0 to 4) or a list of seeds (e.g. [0, 3, 7]), whole numbers from 0")]
pub enum Seeds {
    Count(u64),
    List(Vec<u64>),
}

/// How state and action lists combine: every pair, or only equal names (the time table's diagonal).
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Pairs {
    #[default]
    Product,
    Same,
}

/// An `[[exclude]]` rule: a job matching every key given here is not run.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Exclude {
    pub task: Option<String>,
    pub state_repr: Option<String>,
    pub action_repr: Option<String>,
    pub seed: Option<u64>,
}

impl Exclude {
    fn matches(&self, job: &Job) -> bool {
        self.task.as_ref().is_none_or(|t| t == job.task.name())
            && self.state_repr.as_ref().is_none_or(|s| s == job.state_repr.name())
            && self.action_repr.as_ref().is_none_or(|a| a == job.action_repr.name())
            && self.seed.is_none_or(|s| s == job.seed)
    }
}

/// An `[[include]]` rule: one more (state, action) combination for a task, with the task's seeds.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Include {
    pub task: String,
    pub state_repr: String,
    pub action_repr: String,
}

/// A table of settings in a grid file (`[algorithm]`, `[env]`, `[eval]`, `[checkpoint]`, at the top
/// level or in a `[[tasks]]` entry): keys of the job file's table of the same name. A job's table is
/// the paper's defaults for its task with the grid's top-level table over them, then the task's
/// (`layered`); the job's own types say what a key may hold, so no field is declared twice.
pub type Settings = toml::Table;
/// The tangent action's scale: a number, or one of the names of `TANGENT_SCALES`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(untagged, expecting = "a number, or \"rel\" (π/√3), \"rel_scale\" (0.1π) or \"box_bound\" (0.1π/√3)")]
pub enum TangentScale {
    Value(f64),
    Named(String),
}

/// The tangent action's named scales in the `rel` mode (SPEC §2): "rel" = π/√3, the authors' (a
/// saturated action, every component ±1, turns by π); "rel_scale" = 0.1π, each component at most the
/// 0.1π step limit (the authors' rel_scale for tangent: an `env.action_mode = "rel_scale"` grid writes
/// its tangent jobs so); "box_bound" = 0.1π/√3, the cube whose corner reaches the limit, so that a
/// saturated action turns by less than the limit along an axis (0.058π) and by it along a diagonal:
/// the geometry the paper's discussion of tangent's final reward describes.
pub const TANGENT_SCALES: [(&str, f64); 3] = [
    ("rel", lierl_orientation::DEFAULT_TANGENT_SCALE),
    ("rel_scale", 0.1 * PI),
    ("box_bound", 0.1 * PI / 1.732_050_807_568_877_2),
];

impl TangentScale {
    fn value(&self) -> Result<f64, String> {
        match self {
            TangentScale::Value(v) => Ok(*v),
            TangentScale::Named(name) => TANGENT_SCALES.iter().find(|(n, _)| n == name).map(|(_, v)| *v).ok_or_else(|| {
                format!(
                    "env.tangent_scale: unknown name \"{name}\" (a number, or one of: {})",
                    TANGENT_SCALES.iter().map(|(n, _)| format!("\"{n}\"")).collect::<Vec<_>>().join(", ")
                )
            }),
        }
    }
}

/// A job's settings in their one form where two spellings give the same run: a tangent action in
/// the `rel_scale` mode is `rel` with tangent_scale = max_angle (the same dynamics, bit for bit, so the
/// box-bound study's tangent jobs are the fair study's); `quat_plus_head` is quat_plus's alone. An
/// explicit tangent_scale in `rel_scale` mode, which the mode would ignore, is refused.
fn canonical_settings(env: &mut Env, algorithm: &mut Algorithm, action: ActionRepresentation, tangent_scale_given: bool) -> Result<(), String> {
    if env.action_mode != lierl_orientation::ActionMode::Rel && tangent_scale_given {
        return Err(format!(
            "env.tangent_scale: the {} mode ignores tangent_scale (it scales tangent actions by {}); leave \
             tangent_scale out, or use action_mode = \"rel\" with it",
            env.action_mode.name(),
            if env.action_mode == lierl_orientation::ActionMode::Abs { "π" } else { "max_angle" }
        ));
    }
    if env.action_mode == lierl_orientation::ActionMode::RelScale && action == ActionRepresentation::Tangent {
        env.action_mode = lierl_orientation::ActionMode::Rel;
        env.tangent_scale = env.max_angle;
    }
    if action != ActionRepresentation::QuatPlus {
        algorithm.quat_plus_head = crate::job::QuatPlusHead::default();
    }
    Ok(())
}

/// Env steps between checkpoints: at the paper's settings a killed run loses a few minutes.
pub const DEFAULT_CHECKPOINT_EVERY: u64 = 32_000;

/// The keys a grid's top level and each `[[tasks]]` entry share — a task's value over the top
/// level's, the top level's over the paper's defaults — declared once, here, and put into both
/// structs (serde's `flatten` cannot be combined with `deny_unknown_fields`, which names a typo).
macro_rules! with_layer_keys {
    ($(#[$meta:meta])* pub struct $name:ident { $($body:tt)* }) => {
        $(#[$meta])*
        pub struct $name {
            $($body)*
            /// The state representations ("all" or a list).
            pub state_reprs: Option<Names>,
            /// The action representations ("all" or a list).
            pub action_reprs: Option<Names>,
            pub seeds: Option<Seeds>,
            pub pairs: Option<Pairs>,
            #[serde(default)]
            pub algorithm: Settings,
            #[serde(default)]
            pub env: Settings,
            #[serde(default)]
            pub eval: Settings,
            #[serde(default)]
            pub checkpoint: Settings,
        }
    };
}

with_layer_keys! {
    #[derive(Debug, Clone, Deserialize, Serialize)]
    #[serde(deny_unknown_fields)]
    pub struct TaskSpec {
        pub name: String,
        pub total_steps: Option<u64>,
    }
}

/// How jobs are launched; not part of any job's identity.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WorkerSpec {
    /// The worker's argv prefix; `--job PATH` is appended. Default: PYTHON -m lierl_worker run.
    pub command: Option<Vec<String>>,
}

/// Where the jobs run: `name = "local"` (this machine, the default) or `"slurm"` (job arrays via
/// sbatch; see `slurm`). `lierl run --backend` overrides `name`. Not part of any job's identity.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BackendSpec {
    pub name: Option<crate::backend::kind::Kind>,
    /// Slurm partition (`--partition`); default: the cluster's default partition.
    pub partition: Option<String>,
    /// Slurm account (`--account`).
    pub account: Option<String>,
    /// Time limit per array task in Slurm's format ("30", "4:00:00", "1-12:00:00").
    pub time_limit: Option<String>,
    /// Memory per array task in Slurm's format ("8G").
    pub memory: Option<String>,
    /// Cores per array task (`--cpus-per-task`, default 2); the worker uses as many torch threads.
    pub cpus_per_task: Option<u32>,
    /// At most this many array tasks running at once (the array's `%N` throttle).
    pub max_running: Option<u32>,
    /// Seconds before the time limit at which the worker is told to checkpoint and stop; the
    /// array task is then requeued and continues from the checkpoint (default 300).
    pub checkpoint_signal_seconds: Option<u32>,
    /// Further sbatch options, one argument each (e.g. ["--qos=long", "--constraint=avx512"]).
    pub sbatch_options: Option<Vec<String>>,
}

with_layer_keys! {
    #[derive(Debug, Clone, Deserialize, Serialize)]
    #[serde(deny_unknown_fields)]
    pub struct GridFile {
        pub name: String,
        pub results: Option<PathBuf>,
        #[serde(default)]
        pub worker: WorkerSpec,
        #[serde(default)]
        pub backend: BackendSpec,
        #[serde(default)]
        pub include: Vec<Include>,
        #[serde(default)]
        pub exclude: Vec<Exclude>,
        #[serde(rename = "tasks")]
        pub tasks: Vec<TaskSpec>,
        /// Settings swept as a product, each a list of values (`"algorithm.learning_rate" = [1e-3,
        /// 3e-4]`): every combination is a variant, run over the whole grid.
        #[serde(default)]
        pub axes: toml::Table,
        /// Variants listed one by one where a product is not wanted: each a table of settings (and
        /// an optional `name`, its folder).
        #[serde(default)]
        pub variants: Vec<toml::Table>,
        /// The variant the report compares the others with (its name); default: the first.
        pub baseline: Option<String>,
    }
}

/// A setting of a job by its path and value: ("algorithm.learning_rate", 0.001).
pub type Assignment = (String, toml::Value);

/// One variant of a grid with axes: the folder its jobs live in and the settings it puts over the
/// grid's (an axis value each, or a `[[variants]]` entry's).
#[derive(Debug, Clone, Default)]
pub struct Variant {
    pub name: String,
    pub settings: Vec<Assignment>,
    /// A `[[variants]]` entry may run on fewer cells or seeds than the grid: its own lists, over the
    /// tasks' and the grid's (the box-bound tangent scale on tangent actions only, say).
    pub state_reprs: Option<Names>,
    pub action_reprs: Option<Names>,
    pub seeds: Option<Seeds>,
}

/// What a variant or a `--set` may change: a key of the job's `[algorithm]`, `[env]` or `[eval]`
/// tables (`checkpoint.every` for `--set` only: it never changes a result), or `total_steps`.
fn check_setting_path(path: &str, what: &str) -> Result<(), String> {
    let dimension = ["seeds", "state_reprs", "action_reprs", "pairs", "tasks"];
    if dimension.contains(&path) {
        return Err(format!("{path}: every grid sweeps it already; list its values in the grid's `{path}` instead of {what}"));
    }
    match path.split_once('.') {
        _ if path == "total_steps" => Ok(()),
        Some(("algorithm" | "env" | "eval", key)) if !key.is_empty() && !key.contains('.') => Ok(()),
        Some(("checkpoint", "every")) if what == "--set" => Ok(()),
        Some(("checkpoint", _)) => Err(format!("{path}: the checkpoint interval never changes a result, so it is no axis (set it in [checkpoint])")),
        _ => Err(format!(
            "{path}: not a job setting {what} can change (a key of [algorithm], [env] or [eval], as \"algorithm.learning_rate\", \
             or total_steps)"
        )),
    }
}

/// A table's values by their dotted paths (`algorithm = { tau = 0.1 }` and `"algorithm.tau" = 0.1`
/// alike), in the order the source writes them where it can tell.
fn flatten(prefix: &str, table: &toml::Table, out: &mut Vec<Assignment>) {
    for (key, value) in table {
        let path = if prefix.is_empty() { key.clone() } else { format!("{prefix}.{key}") };
        match value {
            toml::Value::Table(inner) => flatten(&path, inner, out),
            _ => out.push((path, value.clone())),
        }
    }
}

/// A value as a folder name writes it: strings bare, lists joined by '-'.
fn value_text(value: &toml::Value) -> String {
    match value {
        toml::Value::String(s) => s.clone(),
        toml::Value::Array(items) => items.iter().map(value_text).collect::<Vec<_>>().join("-"),
        other => other.to_string(),
    }
}

/// "learning_rate=0.001,action_mode=rel_scale": each setting by its last key (its whole path where
/// two settings share one).
fn variant_name(settings: &[Assignment]) -> String {
    let last = |p: &str| p.rsplit('.').next().unwrap_or(p).to_string();
    let short = |p: &str| if settings.iter().filter(|(q, _)| last(q) == last(p)).count() > 1 { p.to_string() } else { last(p) };
    settings.iter().map(|(p, v)| format!("{}={}", short(p), value_text(v))).collect::<Vec<_>>().join(",")
}

/// A variant's name names a folder: refused where it cannot (a '/', a control character, a leading '.').
fn check_variant_name(name: &str) -> Result<(), String> {
    if name.is_empty() || name.len() > 200 || name.starts_with('.') || name.chars().any(|c| c == '/' || c == '\\' || c.is_control()) {
        return Err(format!(
            "variant {name:?} cannot name a folder (empty, over 200 bytes, a leading '.', a '/' or a control character); \
             give the [[variants]] entry a `name`"
        ));
    }
    if TASKS.contains(&name) || crate::store::NOT_JOBS.contains(&name) {
        return Err(format!("variant {name:?}: the name of a folder lierl uses itself; give the variant another `name`"));
    }
    Ok(())
}

/// The grid's variants: the product of `[axes]`, or the `[[variants]]` list; none for a grid with
/// neither (its jobs live where they always have). `overrides` (`--set`) may not name an axis.
fn expand_variants(file: &GridFile, source: &str, overrides: &[Assignment]) -> Result<Vec<Variant>, String> {
    if !file.axes.is_empty() && !file.variants.is_empty() {
        return Err("give [axes] (every combination of their values) or [[variants]] (a list of them), not both".into());
    }
    let mut variants = Vec::new();
    if !file.axes.is_empty() {
        let mut axes = Vec::new();
        flatten("", &file.axes, &mut axes);
        // The source's order (toml's tables are sorted): the first axis varies slowest.
        let at = |path: &str| span_of(source, &["axes", path]).or_else(|| span_of(source, &["axes".to_string()].iter().map(String::as_str).chain(path.split('.')).collect::<Vec<_>>())).map(|s| s.start);
        axes.sort_by_key(|(path, _)| at(path).unwrap_or(usize::MAX));
        let mut lists = Vec::new();
        for (path, values) in &axes {
            check_setting_path(path, "an axis").map_err(|e| format!("axes.{e}"))?;
            let toml::Value::Array(values) = values else {
                return Err(format!("axes.{path}: an axis is a list of values (\"{path}\" = [{values}, ...]); a single value goes in the grid's [{}]", path.split('.').next().unwrap_or(path)));
            };
            if values.is_empty() {
                return Err(format!("axes.{path}: the list is empty"));
            }
            if let Some(twice) = values.iter().enumerate().find(|(i, v)| values[..*i].contains(v)) {
                return Err(format!("axes.{path}: {} is listed twice", twice.1));
            }
            if let Some((p, _)) = overrides.iter().find(|(p, _)| p == path) {
                return Err(format!("--set {p}: an axis of this grid; sweep it there, or set the axis to one value"));
            }
            lists.push((path.clone(), values.clone()));
        }
        let count = lists.iter().map(|(_, v)| v.len()).try_fold(1usize, |n, k| n.checked_mul(k)).filter(|n| *n <= MAX_JOBS);
        let Some(count) = count else { return Err(format!("axes: more than {MAX_JOBS} combinations; split the sweep")) };
        for mut index in 0..count {
            let mut settings = vec![(String::new(), toml::Value::Boolean(false)); lists.len()];
            for (k, (path, values)) in lists.iter().enumerate().rev() {
                settings[k] = (path.clone(), values[index % values.len()].clone());
                index /= values.len();
            }
            variants.push(Variant { name: variant_name(&settings), settings, ..Variant::default() });
        }
    }
    for (k, entry) in file.variants.iter().enumerate() {
        let mut entry = entry.clone();
        let name = match entry.remove("name") {
            Some(toml::Value::String(name)) => Some(name),
            Some(other) => return Err(format!("variants[{k}].name: expected a folder name (text), got {other}")),
            None => None,
        };
        let list = |key: &str, entry: &mut toml::Table| -> Result<Option<toml::Value>, String> { Ok(entry.remove(key)) };
        let (states, actions, seeds) = (list("state_reprs", &mut entry)?, list("action_reprs", &mut entry)?, list("seeds", &mut entry)?);
        let read = |key: &str, value: Option<toml::Value>| -> Result<Option<Names>, String> {
            value.map(|v| v.try_into::<Names>().map_err(|e| format!("variants[{k}].{key}: {}", e.message().trim()))).transpose()
        };
        let (state_reprs, action_reprs) = (read("state_reprs", states)?, read("action_reprs", actions)?);
        let seeds = seeds
            .map(|v| v.try_into::<Seeds>().map_err(|e| format!("variants[{k}].seeds: {}", plain_numbers(e.message().trim()))))
            .transpose()?;
        let narrowed = state_reprs.is_some() || action_reprs.is_some() || seeds.is_some();
        let mut settings = Vec::new();
        flatten("", &entry, &mut settings);
        for (path, _) in &settings {
            check_setting_path(path, "a variant").map_err(|e| format!("variants[{k}].{e}"))?;
        }
        let name = match name {
            Some(name) => name,
            None if settings.is_empty() => {
                return Err(format!(
                    "variants[{k}]: no settings and no `name`; give it a name (it is the grid's settings as they are{})",
                    if narrowed { ", on its own cells or seeds" } else { "" }
                ))
            }
            None => variant_name(&settings),
        };
        variants.push(Variant { name, settings, state_reprs, action_reprs, seeds });
    }
    for (k, v) in variants.iter().enumerate() {
        check_variant_name(&v.name)?;
        if variants[..k].iter().any(|w| w.name == v.name) {
            return Err(format!("variant {:?} is listed twice; give each variant its own settings or `name`", v.name));
        }
    }
    if let Some(base) = &file.baseline {
        if !variants.iter().any(|v| &v.name == base) {
            let names: Vec<String> = variants.iter().map(|v| format!("{:?}", v.name)).collect();
            return Err(if variants.is_empty() {
                format!("baseline = {base:?}: the grid has no [axes] or [[variants]] to compare; leave it out")
            } else {
                format!("baseline = {base:?}: not a variant of this grid (its variants: {})", names.join(", "))
            });
        }
    }
    Ok(variants)
}

/// A variant's (or `--set`'s) settings as the layers `layered` puts over the grid's tables.
#[derive(Debug, Clone, Default)]
struct Layer {
    algorithm: Settings,
    env: Settings,
    eval: Settings,
    checkpoint: Settings,
    total_steps: Option<u64>,
}

impl Layer {
    fn of(settings: &[Assignment]) -> Result<Layer, String> {
        let mut layer = Layer::default();
        for (path, value) in settings {
            let table = match path.split_once('.') {
                Some(("algorithm", key)) => Some((&mut layer.algorithm, key)),
                Some(("env", key)) => Some((&mut layer.env, key)),
                Some(("eval", key)) => Some((&mut layer.eval, key)),
                Some(("checkpoint", key)) => Some((&mut layer.checkpoint, key)),
                _ => None,
            };
            match table {
                Some((table, key)) => {
                    table.insert(key.to_string(), value.clone());
                }
                None => match value {
                    toml::Value::Integer(n) if *n >= 0 => layer.total_steps = Some(*n as u64),
                    other => return Err(format!("total_steps = {other}: expected a whole number, 0 or more")),
                },
            }
        }
        Ok(layer)
    }
}

/// A `--set` that is not PATH=VALUE of a job setting; the message names the fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct OverrideError(pub String);

/// A `--seeds` selection that is not one: the message shows the forms it takes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SeedsError(pub String);

/// A `--set PATH=VALUE` override: the value read as TOML ("1e-3", "[64, 64]", "true", "\"rel\""), or
/// as text where it is none (`--set env.action_mode=rel_scale`).
pub fn parse_override(text: &str) -> Result<Assignment, OverrideError> {
    override_of(text).map_err(OverrideError)
}

fn override_of(text: &str) -> Result<Assignment, String> {
    let Some((path, value)) = text.split_once('=') else {
        return Err(format!("--set {text:?}: expected PATH=VALUE, as algorithm.batch_size=1024"));
    };
    let path = path.trim().to_string();
    check_setting_path(&path, "--set").map_err(|e| format!("--set {e}"))?;
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}")).ok().and_then(|mut t| t.remove("v"));
    let value = match parsed {
        Some(v) => v,
        None if value.is_empty() => return Err(format!("--set {path}=: no value")),
        None => toml::Value::String(value.to_string()),
    };
    Ok((path, value))
}

/// A parsed, validated grid with its jobs expanded.
#[derive(Debug, Clone)]
pub struct Grid {
    pub path: PathBuf,
    pub name: String,
    pub results: PathBuf,
    pub worker: WorkerSpec,
    pub backend: BackendSpec,
    pub jobs: Vec<Job>,
    /// The jobs `--seeds` left out ([`Grid::select_seeds`]): not run, but those of them finished
    /// still measure the rates the estimates hold the selected ones to.
    pub other_seeds: Vec<Job>,
    /// The grid file's text, copied into the results directory for traceability.
    pub source: String,
    /// The variants of a grid with axes (each job's `variant` names one); empty without axes.
    pub variants: Vec<Variant>,
    /// The variant the report compares the others with: the grid's `baseline`, else the first.
    pub baseline: Option<String>,
    /// Jobs of a later variant identical to an earlier variant's: run once, there.
    pub shared: Vec<SharedJob>,
    /// The `--set` overrides the jobs were expanded with.
    pub overrides: Vec<Assignment>,
}

/// A job of one variant with the settings of an earlier variant's job: it runs once, in the first.
#[derive(Debug, Clone, PartialEq)]
pub struct SharedJob {
    /// The later variant, the one that does not run it.
    pub variant: String,
    /// The job's label in that variant.
    pub label: String,
    /// The label of the job that runs, in the earlier variant.
    pub first: String,
}

impl std::fmt::Display for SharedJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} is {}: the same settings, run once there", self.label, self.first)
    }
}


/// The byte span of the value at `path` (keys; a number indexes an array of tables) in the grid's
/// source, if it is written there.
fn span_of(source: &str, path: &[&str]) -> Option<std::ops::Range<usize>> {
    let doc = toml::de::DeTable::parse(source).ok()?;
    let mut table = doc.get_ref();
    let mut value: Option<&toml::Spanned<toml::de::DeValue>> = None;
    for (n, segment) in path.iter().enumerate() {
        if let Some(v) = value {
            match v.get_ref() {
                toml::de::DeValue::Table(t) => table = t,
                toml::de::DeValue::Array(items) => {
                    let item = items.get(segment.parse::<usize>().ok()?)?;
                    match item.get_ref() {
                        toml::de::DeValue::Table(t) => {
                            table = t;
                            value = None;
                            if n + 1 == path.len() {
                                return Some(item.span());
                            }
                            continue;
                        }
                        _ => return Some(item.span()),
                    }
                }
                _ => return None,
            }
        }
        value = Some(table.iter().find(|(k, _)| k.get_ref().as_ref() == *segment).map(|(_, v)| v)?);
    }
    value.map(|v| v.span())
}

/// "line L, column C" of a byte offset (both from 1; columns in characters).
fn line_column(source: &str, offset: usize) -> String {
    let before = &source[..offset.min(source.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    format!("line {line}, column {column}")
}

/// The field a check's message is about: its leading `a.b.c` (before " =", ":" or " ").
fn field_of(message: &str) -> &str {
    let end = message.find([' ', ':', '=']).unwrap_or(message.len());
    &message[..end]
}

/// A semantic error of `[[tasks]]` entry `i`, located at the value it is about: in the entry itself
/// when it sets that field, else in the grid's top level (or its `[algorithm]`, `[env]`, ...
/// table); a value that is a default or derived is named without a line.
fn locate_task_error(source: &str, i: usize, task: &str, message: String) -> String {
    let field = field_of(&message);
    let keys: Vec<&str> = field.split('.').filter(|k| !k.is_empty()).collect();
    let index = i.to_string();
    let in_task: Vec<&str> = ["tasks", index.as_str()].into_iter().chain(keys.iter().copied()).collect();
    let table = |keys: &[&str]| match keys {
        [table, _, ..] => format!("[{table}]"),
        _ => "the top level".to_string(),
    };
    if let Some(span) = (!keys.is_empty()).then(|| span_of(source, &in_task)).flatten() {
        let where_ = match keys.len() {
            1 => String::new(),
            _ => format!(", [tasks.{}]", keys[0]),
        };
        return format!("{} (in [[tasks]] entry {} \"{task}\"{where_}): {message}", line_column(source, span.start), i + 1);
    }
    if let Some(span) = (!keys.is_empty()).then(|| span_of(source, &keys)).flatten() {
        return format!(
            "{} (in {}, for [[tasks]] entry {} \"{task}\"): {message}",
            line_column(source, span.start),
            table(&keys),
            i + 1
        );
    }
    format!("[[tasks]] entry {} \"{task}\" (tasks[{i}]): {message}", i + 1)
}

/// A semantic error of the `k`-th `[[include]]` or `[[exclude]]` rule, located at its value.
fn locate_in_array(source: &str, array: &str, k: usize, message: String) -> String {
    let field = field_of(&message).to_string();
    let index = k.to_string();
    let span = span_of(source, &[array, index.as_str(), field.as_str()]).or_else(|| span_of(source, &[array, index.as_str()]));
    match span {
        Some(span) => format!("{} (in [[{array}]] rule {}): {message}", line_column(source, span.start), k + 1),
        None => format!("{array}[{k}]: {message}"),
    }
}

/// serde's words for a count given a negative or fractional number ("invalid value: integer `-3200`,
/// expected u64") in the grid's words: what the value must be.
/// A parse error quotes the offending line: one of megabytes (a pasted blob) is cut to its start.
fn short_lines(message: &str) -> String {
    const KEEP: usize = 200;
    message
        .lines()
        .map(|line| match line.char_indices().nth(KEEP) {
            Some((at, _)) => format!("{}… ({} characters; cut)", &line[..at], line.chars().count()),
            None => line.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn plain_numbers(message: &str) -> String {
    let mut out = message.to_string();
    for unsigned in ["u64", "u32", "u16", "u8", "usize"] {
        for (kind, why) in [("integer", "is negative"), ("floating point", "is not a whole number")] {
            let start = format!("invalid value: {kind} `");
            let start_type = format!("invalid type: {kind} `");
            for prefix in [start, start_type] {
                while let Some(at) = out.find(&prefix) {
                    let rest = &out[at + prefix.len()..];
                    let Some(close) = rest.find('`') else { break };
                    let tail = format!(", expected {unsigned}");
                    if !rest[close + 1..].starts_with(&tail) {
                        break;
                    }
                    let value = rest[..close].to_string();
                    let end = at + prefix.len() + close + 1 + tail.len();
                    out.replace_range(at..end, &format!("{value} {why}: expected a whole number, 0 or more"));
                }
            }
        }
    }
    out
}

/// `defaults` with each layer's keys put over it in turn: the job's table `table` (algorithm, env,
/// eval, checkpoint). A key the job's table has not, or a value of the wrong type, is named
/// (`table.key: …`), so that the grid's error can point at it.
fn layered<T: Serialize + serde::de::DeserializeOwned>(table: &str, defaults: &T, layers: &[&Settings]) -> Result<T, String> {
    let mut merged = toml::Table::try_from(defaults).map_err(|e| format!("{table}: {e}"))?;
    for layer in layers {
        for (key, value) in layer.iter() {
            if !merged.contains_key(key) {
                let known: Vec<&str> = merged.keys().map(String::as_str).collect();
                return Err(format!("{table}.{key}: unknown setting (known: {})", known.join(", ")));
            }
            let value = normalise(table, key, value)?;
            let mut one = merged.clone();
            one.insert(key.clone(), value.clone());
            if let Err(e) = toml::Value::Table(one).try_into::<T>() {
                return Err(format!("{table}.{key}: {}", plain_numbers(e.message().trim())));
            }
            merged.insert(key.clone(), value);
        }
    }
    toml::Value::Table(merged).try_into::<T>().map_err(|e| format!("{table}: {}", plain_numbers(e.message().trim())))
}

/// The grid's spelling of a value as the job file's: the tangent scale's names as their numbers,
/// −0.0 as 0.0, and a whole number where a real one is meant.
fn normalise(table: &str, key: &str, value: &toml::Value) -> Result<toml::Value, String> {
    Ok(match (table, key, value) {
        ("env", "tangent_scale", toml::Value::String(name)) => toml::Value::Float(TangentScale::Named(name.clone()).value()?),
        // −0.0 is 0.0 to every setting: one job, one id.
        (_, _, toml::Value::Float(x)) if *x == 0.0 => toml::Value::Float(0.0),
        _ => value.clone(),
    })
}

/// Other names people give the representations — the paper's words, other libraries' — normalised
/// (lower case, `_` for spaces and dashes), with lierl's name for each: a grid that uses one is told it.
const OTHER_NAMES: &[(&str, &str)] = &[
    ("lie", "tangent"), ("lie_algebra", "tangent"), ("so3_tangent", "tangent"), ("axis_angle", "tangent"),
    ("rotvec", "tangent"), ("rotation_vector", "tangent"), ("m", "tangent"),
    ("so3", "matrix"), ("rotation_matrix", "matrix"), ("rotmat", "matrix"), ("mat", "matrix"),
    ("6d", "r6"), ("rot6", "r6"), ("rot6d", "r6"), ("r6d", "r6"), ("two_column", "r6"), ("two_column_matrix", "r6"), ("so3_1_2", "r6"),
    ("quaternion", "quat"), ("quaternions", "quat"), ("s3", "quat"), ("unit_quaternion", "quat"),
    ("quat+", "quat_plus"), ("s3+", "quat_plus"), ("positive_quaternion", "quat_plus"), ("positive_real_quaternion", "quat_plus"),
    ("quaternion_plus", "quat_plus"), ("quatplus", "quat_plus"),
    ("euler_angles", "euler"), ("eul", "euler"), ("rpy", "euler"),
    ("riemannian", "rm"), ("riemannian_manifold", "rm"), ("manifold", "rm"),
];

/// Edits (insert, delete, substitute) between two names.
fn edits(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let next = (row[j + 1] + 1).min(row[j] + 1).min(diagonal + usize::from(ca != *cb));
            diagonal = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// The hint after "unknown representation": that an action-only name is no state, the name lierl
/// uses for another name of a representation, else the known name a typo is nearest (two edits at
/// most), else nothing.
fn hint(name: &str, known: &[&str]) -> String {
    if ACTION_REPRS.contains(&name) {
        return format!("; \"{name}\" is an action representation only (a state is one of the others)");
    }
    let normal = name.trim().to_lowercase().replace([' ', '-'], "_");
    if let Some((_, ours)) = OTHER_NAMES.iter().find(|(other, ours)| *other == normal && known.contains(ours)) {
        return format!("; lierl calls it \"{ours}\"");
    }
    if known.contains(&normal.as_str()) {
        return format!("; names are lower case: \"{normal}\"");
    }
    let nearest = known.iter().map(|k| (edits(&normal, k), *k)).min();
    match nearest {
        Some((d, k)) if d <= 2 && d < k.len() => format!("; did you mean \"{k}\"?"),
        _ => String::new(),
    }
}

fn expand_names(field: &str, names: &Names, known: &[&str]) -> Result<Vec<String>, String> {
    let list = match names {
        Names::All(s) if s == "all" => return Ok(known.iter().map(|s| s.to_string()).collect()),
        Names::All(s) => return Err(format!("{field}: expected a list of names or \"all\", got \"{s}\"")),
        Names::List(list) => list,
    };
    if list.is_empty() {
        return Err(format!("{field}: the list is empty"));
    }
    for name in list {
        if !known.contains(&name.as_str()) {
            return Err(format!("{field}: unknown representation \"{name}\" (known: {}){}", known.join(", "), hint(name, known)));
        }
    }
    Ok(list.clone())
}

/// Seeds are numpy's (SB3 seeds numpy with them): below 2³².
pub use crate::schema::MAX_SEED;
/// At most this many seeds per task entry, and jobs per grid: a sweep beyond that is a typo.
pub const MAX_SEEDS: u64 = 100_000;
pub const MAX_JOBS: usize = 1_000_000;

fn expand_seeds(seeds: &Seeds) -> Result<Vec<u64>, String> {
    match seeds {
        Seeds::Count(0) => Err("seeds: the count must be at least 1".into()),
        Seeds::Count(n) if *n > MAX_SEEDS => Err(format!("seeds = {n}: at most {MAX_SEEDS} seeds per task")),
        Seeds::Count(n) => Ok((0..*n).collect()),
        Seeds::List(list) if list.is_empty() => Err("seeds: the list is empty".into()),
        Seeds::List(list) if list.len() as u64 > MAX_SEEDS => Err(format!("seeds: {} seeds, at most {MAX_SEEDS} per task", list.len())),
        Seeds::List(list) => match list.iter().find(|&&s| s > MAX_SEED) {
            Some(s) => Err(format!("seeds: seed {s} is out of range (0 to {MAX_SEED}: numpy's seeds)")),
            None => Ok(list.clone()),
        },
    }
}

/// SB3's HER samples goals from finished episodes only, so the first training call must come after
/// every env has ended one: with train_freq / n_envs ≥ episode_steps (task A: 1,600 / 32 = 50) from
/// the start, else (tasks B and C: 100-step episodes) at the first training call at or after
/// n_envs × episode_steps env steps (3,200: learning_starts 1,600, as SB3 trains once num_timesteps >
/// learning_starts). The authors train from the first call (their buffer samples unfinished episodes).
fn default_learning_starts(a: &Algorithm, env: &Env) -> u64 {
    let episode_end = a.n_envs.saturating_mul(env.episode_steps);
    if a.n_envs > 0 && a.train_freq / a.n_envs >= env.episode_steps {
        0
    } else {
        episode_end.div_ceil(a.train_freq.max(1)).saturating_sub(1).saturating_mul(a.train_freq)
    }
}

/// The job's fields against the job schema (`schema`, the one statement of their types and ranges),
/// then the rules between fields.
fn check_job(job: &Job) -> Result<(), String> {
    crate::schema::check(job).map_err(|v| v.to_string())?;
    let a = &job.algorithm;
    for (field, value) in [("total_steps", job.total_steps), ("algorithm.train_freq", a.train_freq), ("eval.every", job.eval.every)] {
        if value % a.n_envs != 0 {
            return Err(format!(
                "{field} = {value} is not a multiple of algorithm.n_envs = {} (env steps are counted over all parallel envs)",
                a.n_envs
            ));
        }
    }
    // SB3 trains once num_timesteps > learning_starts, at the end of a train_freq interval.
    let first_training = (a.learning_starts / a.train_freq + 1).saturating_mul(a.train_freq);
    let episode_end = a.n_envs.saturating_mul(job.env.episode_steps);
    if first_training < episode_end {
        return Err(format!(
            "algorithm.learning_starts = {}: the first training call (after {first_training} env steps) comes before the \
             parallel envs have finished an episode ({} × {} = {episode_end} env steps), and HER has no goals to sample; \
             set learning_starts to at least {} (or leave it out for that default)",
            a.learning_starts, a.n_envs, job.env.episode_steps, episode_end - a.train_freq.min(episode_end)
        ));
    }
    // (A job that ends before its first training call never samples: `Grid::untrained` warns of it.)
    if a.buffer_size < episode_end && first_training <= job.total_steps {
        return Err(format!(
            "algorithm.buffer_size = {}: fewer transitions than one episode of every parallel env ({} × {} = {episode_end}), \
             so HER could never sample; set at least {episode_end} (or leave it out: the buffer then holds the whole run)",
            a.buffer_size, a.n_envs, job.env.episode_steps
        ));
    }
    let cuda = |d: &str| d == "cuda" || d.strip_prefix("cuda:").is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
    if !(a.device == "cpu" || a.device == "auto" || cuda(&a.device)) {
        return Err(format!("algorithm.device = {:?}: not a torch device lierl knows (cpu, cuda, cuda:N, auto)", a.device));
    }
    if a.matmul_library == crate::job::MatmulLibrary::Openblas && (a.update_precision != crate::job::Precision::Float32 || a.device != "cpu") {
        return Err(format!(
            "algorithm.matmul_library = \"openblas\": OpenBLAS multiplies float32 matrices on the CPU only, and this job \
             has update_precision = \"{}\" on device {:?}; set update_precision = \"float32\" and device = \"cpu\", or \
             leave matmul_library out (torch's products)",
            a.update_precision.name(), a.device
        ));
    }
    if job.env.quat_sign != lierl_orientation::QuatSign::Continuous && job.task != Task::Direct {
        return Err(format!(
            "env.quat_sign = \"{}\": task {} reads its orientation from MuJoCo, whose quaternion sign lierl does not \
             choose; the sign convention is task direct's only (leave it out)",
            job.env.quat_sign.name(), job.task
        ));
    }
    let names = |expert: bool| Task::ALL.iter().filter(|t| t.has_expert() == expert).map(|t| t.name()).collect::<Vec<_>>().join(" and ");
    if job.env.action_mode != lierl_orientation::ActionMode::Rel && job.task.has_expert() {
        return Err(format!(
            "env.action_mode = \"{}\": task {}'s scripted expert acts in the rel mode only; use it on tasks \
             {} (leave it out here)",
            job.env.action_mode.name(),
            job.task,
            names(false)
        ));
    }
    if a.expert_fraction > 0.0 && !job.task.has_expert() {
        return Err(format!(
            "algorithm.expert_fraction = {}: task {} has no scripted expert (only {} has one); set it to 0",
            a.expert_fraction,
            job.task,
            names(true)
        ));
    }
    Ok(())
}

impl Grid {
    pub fn load(path: &Path) -> Result<Grid, GridError> {
        Self::load_with(path, &[])
    }

    /// [`Grid::load`] with `--set` overrides ([`Grid::parse_with`]).
    pub fn load_with(path: &Path, overrides: &[Assignment]) -> Result<Grid, GridError> {
        // A grid is a small text file: a device (/dev/zero), a directory or a huge file is refused
        // before reading, not read forever.
        const MAX_BYTES: u64 = 10 << 20;
        let read_err = |error| GridError::Read { path: path.to_owned(), error };
        let meta = std::fs::metadata(path).map_err(read_err)?;
        if !meta.is_file() || meta.len() > MAX_BYTES {
            return Err(GridError::Invalid {
                path: path.to_owned(),
                message: format!("not a grid file: {}", if meta.is_file() { "larger than 10 MiB" } else { "not a regular file" }),
            });
        }
        let source = std::fs::read_to_string(path).map_err(read_err)?;
        Self::parse_with(path, source, overrides)
    }

    pub fn parse(path: &Path, source: String) -> Result<Grid, GridError> {
        Self::parse_with(path, source, &[])
    }

    /// [`Grid::parse`] with `--set` overrides put over every task's and variant's settings.
    pub fn parse_with(path: &Path, source: String, overrides: &[Assignment]) -> Result<Grid, GridError> {
        let file: GridFile = toml::from_str(&source)
            .map_err(|e| GridError::Parse { path: path.to_owned(), message: short_lines(&plain_numbers(&e.to_string())) })?;
        let invalid = |message: String| GridError::Invalid { path: path.to_owned(), message };
        crate::store::check_sweep_name(&file.name).map_err(|e| invalid(e.to_string()))?;
        if file.tasks.is_empty() {
            return Err(invalid("no [[tasks]]: add at least one, e.g. [[tasks]] name = \"direct\"".into()));
        }
        for (k, rule) in file.include.iter().enumerate() {
            let at = |m: String| invalid(locate_in_array(&source, "include", k, m));
            if !file.tasks.iter().any(|t| t.name == rule.task) {
                return Err(at(format!("task \"{}\" has no [[tasks]] entry", rule.task)));
            }
            expand_names("state_repr", &Names::List(vec![rule.state_repr.clone()]), STATE_REPRS).map_err(at)?;
            expand_names("action_repr", &Names::List(vec![rule.action_repr.clone()]), ACTION_REPRS).map_err(at)?;
        }
        for (k, rule) in file.exclude.iter().enumerate() {
            let at = |m: String| invalid(locate_in_array(&source, "exclude", k, m));
            if rule.task.is_none() && rule.state_repr.is_none() && rule.action_repr.is_none() && rule.seed.is_none() {
                return Err(at("an empty rule would exclude every job; give task, state_repr, action_repr or seed".into()));
            }
            if let Some(t) = &rule.task {
                if !TASKS.contains(&t.as_str()) {
                    return Err(at(format!("unknown task \"{t}\" (known: {})", TASKS.join(", "))));
                }
            }
            if let Some(r) = &rule.state_repr {
                expand_names("state_repr", &Names::List(vec![r.clone()]), STATE_REPRS).map_err(at)?;
            }
            if let Some(r) = &rule.action_repr {
                expand_names("action_repr", &Names::List(vec![r.clone()]), ACTION_REPRS).map_err(at)?;
            }
        }
        let variants = expand_variants(&file, &source, overrides).map_err(invalid)?;
        let set_layer = Layer::of(overrides).map_err(|e| invalid(format!("--set {e}")))?;
        let plain = [Variant::default()];
        let variant_list: &[Variant] = if variants.is_empty() { &plain } else { &variants };
        let mut jobs = Vec::new();
        let mut seen: BTreeMap<String, (usize, String)> = BTreeMap::new();
        // A job two variants share (a setting only some actions read: quat_plus_head) runs once, in
        // the first variant that has it.
        let mut first_of_id: BTreeMap<String, String> = BTreeMap::new();
        let mut shared = Vec::new();
        for (i, task) in file.tasks.iter().enumerate() {
            let Ok(task_kind) = task.name.parse::<Task>() else {
                return Err(invalid(locate_task_error(&source, i, &task.name, format!("unknown task (known: {})", TASKS.join(", ")))));
            };
            for variant in variant_list {
                let layer = Layer::of(&variant.settings).map_err(|e| invalid(format!("variant {:?}: {e}", variant.name)))?;
                let at = |m: String| {
                    let field = field_of(&m);
                    if overrides.iter().any(|(p, _)| p == field) {
                        invalid(format!("--set {m}"))
                    } else if variant.settings.iter().any(|(p, _)| p == field) {
                        let span = span_of(&source, &["axes", field])
                            .or_else(|| span_of(&source, &std::iter::once("axes").chain(field.split('.')).collect::<Vec<_>>()));
                        let where_ = span.map(|s| format!("{} (in [axes]), ", line_column(&source, s.start))).unwrap_or_default();
                        invalid(format!("{where_}variant {:?} of [[tasks]] entry {} \"{}\": {m}", variant.name, i + 1, task.name))
                    } else if variant.name.is_empty() {
                        invalid(locate_task_error(&source, i, &task.name, m))
                    } else {
                        invalid(format!("{} (variant {:?})", locate_task_error(&source, i, &task.name, m), variant.name))
                    }
                };
                let given = |table: &str, key: &str| {
                    let pick = |l: &Layer| match table { "algorithm" => l.algorithm.contains_key(key), _ => l.env.contains_key(key) };
                    let grid = match table { "algorithm" => file.algorithm.contains_key(key) || task.algorithm.contains_key(key), _ => file.env.contains_key(key) || task.env.contains_key(key) };
                    grid || pick(&layer) || pick(&set_layer)
                };
                let (default_steps, mut algorithm, env, eval) = task_defaults(task_kind);
                let total_steps = set_layer.total_steps.or(layer.total_steps).or(task.total_steps).unwrap_or(default_steps);
                // Checked before it sizes the replay buffer below.
                crate::schema::check_one("total_steps", &crate::schema::Value::Integer(total_steps)).map_err(|v| at(v.to_string()))?;
                algorithm.buffer_size = total_steps;
                let mut algorithm: Algorithm =
                    layered("algorithm", &algorithm, &[&file.algorithm, &task.algorithm, &layer.algorithm, &set_layer.algorithm]).map_err(at)?;
                let env: Env = layered("env", &env, &[&file.env, &task.env, &layer.env, &set_layer.env]).map_err(at)?;
                let eval: Eval = layered("eval", &eval, &[&file.eval, &task.eval, &layer.eval, &set_layer.eval]).map_err(at)?;
                let buffer_given = given("algorithm", "buffer_size");
                if !buffer_given && crate::schema::check_one("algorithm.buffer_size", &crate::schema::Value::Integer(total_steps)).is_err() {
                    return Err(at(format!(
                        "total_steps = {total_steps}: the replay buffer holds the whole run unless algorithm.buffer_size is set, \
                         and that many transitions is above the buffer's limit; lower total_steps or set algorithm.buffer_size"
                    )));
                }
                if !given("algorithm", "learning_starts") {
                    algorithm.learning_starts = default_learning_starts(&algorithm, &env);
                }
                let checkpoint: Checkpoint = layered(
                    "checkpoint",
                    &Checkpoint { every: DEFAULT_CHECKPOINT_EVERY },
                    &[&file.checkpoint, &task.checkpoint, &set_layer.checkpoint],
                )
                .map_err(at)?;
                // A variant's own lists are its [[variants]] entry's: named with it where wrong.
                let of_variant = |m: String| if variant.name.is_empty() { at(m) } else { invalid(format!("variant {:?}: {m}", variant.name)) };
                let states = variant.state_reprs.as_ref().or(task.state_reprs.as_ref()).or(file.state_reprs.as_ref())
                    .ok_or_else(|| at("state_reprs: missing (a list of names, or \"all\")".into()))?;
                let actions = variant.action_reprs.as_ref().or(task.action_reprs.as_ref()).or(file.action_reprs.as_ref())
                    .ok_or_else(|| at("action_reprs: missing (a list of names, or \"all\")".into()))?;
                let from_variant = (variant.state_reprs.is_some(), variant.action_reprs.is_some(), variant.seeds.is_some());
                let states = expand_names("state_reprs", states, STATE_REPRS).map_err(|m| if from_variant.0 { of_variant(m) } else { at(m) })?;
                let actions = expand_names("action_reprs", actions, ACTION_REPRS).map_err(|m| if from_variant.1 { of_variant(m) } else { at(m) })?;
                let seeds = expand_seeds(variant.seeds.as_ref().or(task.seeds.as_ref()).or(file.seeds.as_ref()).unwrap_or(&Seeds::Count(1)))
                    .map_err(|m| if from_variant.2 { of_variant(m) } else { at(m) })?;
                let mut combos: Vec<(String, String)> = match task.pairs.or(file.pairs).unwrap_or_default() {
                    Pairs::Product => states.iter().flat_map(|s| actions.iter().map(move |a| (s.clone(), a.clone()))).collect(),
                    Pairs::Same => states.iter().filter(|s| actions.contains(s)).map(|s| (s.clone(), s.clone())).collect(),
                };
                if combos.is_empty() {
                    return Err(at("pairs = \"same\" but no representation is in both state_reprs and action_reprs".into()));
                }
                for rule in file.include.iter().filter(|r| r.task == task.name) {
                    let combo = (rule.state_repr.clone(), rule.action_repr.clone());
                    if !combos.contains(&combo) {
                        combos.push(combo);
                    }
                }
                if combos.len().saturating_mul(seeds.len()).saturating_add(jobs.len()) > MAX_JOBS {
                    return Err(at(format!(
                        "{} combinations × {} seeds would make more than {MAX_JOBS} jobs in one grid; split the sweep",
                        combos.len(),
                        seeds.len()
                    )));
                }
                for (state, action) in &combos {
                    let action_repr: ActionRepresentation = action.parse().expect("a checked name");
                    let (mut algorithm, mut env) = (algorithm.clone(), env.clone());
                    let tangent_scale_given = given("env", "tangent_scale");
                    canonical_settings(&mut env, &mut algorithm, action_repr, tangent_scale_given).map_err(at)?;
                    for &seed in &seeds {
                        let job = Job::new(
                            &file.name, task_kind, state.parse().expect("a checked name"), action_repr, seed, total_steps,
                            algorithm.clone(), env.clone(), eval.clone(), checkpoint.clone(),
                        );
                        let mut job = job;
                        job.variant = variant.name.clone();
                        if file.exclude.iter().any(|rule| rule.matches(&job)) {
                            continue;
                        }
                        check_job(&job).map_err(at)?;
                        // The same job from two [[tasks]] entries (e.g. a first block of the diagonal pairs,
                        // then all pairs) runs once, where it first appears: entries order a sweep.
                        if let Some(&(previous, ref id)) = seen.get(&job.key()) {
                            if *id == job.job_id {
                                continue;
                            }
                            return Err(at(format!(
                                "{} appears twice with different settings (also in tasks[{previous}]); give the second a \
                                 different seed list",
                                job.key()
                            )));
                        }
                        seen.insert(job.key(), (i, job.job_id.clone()));
                        if let Some(first) = first_of_id.get(&job.job_id) {
                            shared.push(SharedJob { variant: job.variant.clone(), label: job.label(), first: first.clone() });
                            continue;
                        }
                        first_of_id.insert(job.job_id.clone(), job.label());
                        jobs.push(job);
                    }
                }
            }
        }
        if jobs.is_empty() {
            return Err(invalid("the [[exclude]] rules leave no job to run".into()));
        }
        let results = file.results.clone().unwrap_or_else(|| PathBuf::from("results").join(&file.name));
        // Every option goes into a batch script (a comment line shows the sbatch command): a
        // control character (a newline) would end that line and run the rest as shell code.
        let b = &file.backend;
        let texts = [("backend.partition", &b.partition), ("backend.account", &b.account), ("backend.time_limit", &b.time_limit), ("backend.memory", &b.memory)];
        let options = b.sbatch_options.iter().flatten().map(|o| ("backend.sbatch_options", o));
        let worker = file.worker.command.iter().flatten().map(|o| ("worker.command", o));
        let results_text = results.to_string_lossy().into_owned();
        for (field, value) in texts
            .iter()
            .filter_map(|(f, v)| v.as_ref().map(|v| (*f, v)))
            .chain(options)
            .chain(worker)
            .chain(std::iter::once(("results", &results_text)))
        {
            if let Some(c) = value.chars().find(|c| c.is_control()) {
                return Err(invalid(format!("{field}: {value:?} holds the control character {c:?}; remove it")));
            }
        }
        if file.worker.command.as_ref().is_some_and(|c| c.is_empty()) {
            return Err(invalid("worker.command: an empty list; leave it out for the default worker (PYTHON -m lierl_worker run)".into()));
        }
        if file.results.as_ref().is_some_and(|r| r.as_os_str().is_empty()) {
            return Err(invalid("results: an empty path; leave it out for results/<name>, or give a directory".into()));
        }
        if file.backend.cpus_per_task == Some(0) {
            return Err(invalid("backend.cpus_per_task: must be at least 1".into()));
        }
        let baseline = file.baseline.clone().or_else(|| variants.first().map(|v| v.name.clone()));
        Ok(Grid {
            path: path.to_owned(),
            name: file.name,
            results,
            worker: file.worker,
            backend: file.backend,
            jobs,
            other_seeds: Vec::new(),
            source,
            variants,
            baseline,
            shared,
            overrides: overrides.to_vec(),
        })
    }

    /// What the sweep's record keeps of the grid's shape (`store::SweepRecord`).
    pub fn layout(&self) -> crate::store::SweepLayout {
        crate::store::SweepLayout {
            variants: self.variants.iter().map(|v| v.name.clone()).collect(),
            baseline: self.baseline.clone(),
            overrides: self.overrides.iter().map(|(p, v)| format!("{p}={v}")).collect(),
        }
    }

    /// Tasks whose jobs end before their first training call (the agent is never trained: a
    /// `total_steps` typo, or an evaluation-only run on purpose), one line each, for a warning.
    pub fn untrained(&self) -> Vec<String> {
        let mut lines = std::collections::BTreeSet::new();
        for job in &self.jobs {
            let a = &job.algorithm;
            // SB3 trains once num_timesteps > learning_starts, at the end of a train_freq interval.
            let first_training = (a.learning_starts / a.train_freq.max(1) + 1).saturating_mul(a.train_freq);
            if job.total_steps < first_training || a.gradient_steps == 0 {
                lines.insert(if a.gradient_steps == 0 {
                    format!("task {}: algorithm.gradient_steps = 0, so its agents are never trained", job.task)
                } else {
                    format!(
                        "task {}: total_steps = {} ends before the first training call (after {first_training} env steps: \
                         algorithm.train_freq = {}, learning_starts = {}), so its agents are never trained",
                        job.task, job.total_steps, a.train_freq, a.learning_starts
                    )
                });
            }
        }
        lines.into_iter().collect()
    }

    /// Keep only the jobs of the selected seeds (`--seeds`); the others stay as they are on disk. An
    /// error names the grid's seeds when the selection matches none of its jobs. Returns how many jobs
    /// are kept.
    pub fn select_seeds(&mut self, seeds: &SeedSelection) -> Result<usize, GridError> {
        let had: std::collections::BTreeSet<u64> = self.jobs.iter().map(|j| j.seed).collect();
        let (kept, left_out): (Vec<Job>, Vec<Job>) = std::mem::take(&mut self.jobs).into_iter().partition(|j| seeds.0.contains(&j.seed));
        self.jobs = kept;
        self.other_seeds.extend(left_out);
        if self.jobs.is_empty() {
            let had = had.iter().map(u64::to_string).collect::<Vec<_>>().join(", ");
            return Err(GridError::NoSeed { path: self.path.clone(), seeds: seeds.to_string(), had });
        }
        Ok(self.jobs.len())
    }
}

/// The seeds `--seeds` selects: "3", "0-2", "0,2,4" or a mix ("0-2,4").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeedSelection(pub std::collections::BTreeSet<u64>);

impl std::str::FromStr for SeedSelection {
    type Err = SeedsError;

    fn from_str(text: &str) -> Result<Self, SeedsError> {
        seeds_of(text).map(SeedSelection).map_err(SeedsError)
    }
}

fn seeds_of(text: &str) -> Result<std::collections::BTreeSet<u64>, String> {
    let hint = "seeds as whole numbers from 0: one (3), a range (0-2) or a list (0,2,4)";
    // Digits only: u64's parser would take "+3" too.
    let number = |t: &str| {
        let t = t.trim();
        if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!("{t:?} is not a seed: give {hint}"));
        }
        t.parse::<u64>().map_err(|_| format!("{t:?} is not a seed: give {hint}"))
    };
    let mut seeds = std::collections::BTreeSet::new();
    for part in text.split(',') {
        if part.trim_start().starts_with('-') {
            return Err(format!("{part:?}: seeds are whole numbers from 0 (a range is written 0-2): give {hint}"));
        }
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if a > b {
                    return Err(format!("{part:?} runs backwards: write {b}-{a}"));
                }
                if b - a >= 1_000_000 {
                    return Err(format!("{part:?} selects more than a million seeds: give {hint}"));
                }
                seeds.extend(a..=b);
            }
            None => {
                seeds.insert(number(part)?);
            }
        }
        // The total too, not each range alone: thirty ranges of a million would hold 30 million.
        if seeds.len() > 1_000_000 {
            return Err(format!("{text:?} selects more than a million seeds: give {hint}"));
        }
    }
    Ok(seeds)
}

impl std::fmt::Display for SeedSelection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let seeds: Vec<u64> = self.0.iter().copied().collect();
        let mut parts = Vec::new();
        let mut k = 0;
        while k < seeds.len() {
            let mut end = k;
            while end + 1 < seeds.len() && seeds[end + 1] == seeds[end] + 1 {
                end += 1;
            }
            parts.push(if end > k { format!("{}-{}", seeds[k], seeds[end]) } else { seeds[k].to_string() });
            k = end + 1;
        }
        write!(f, "{}", parts.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_parse_error_quotes_a_long_line_cut() {
        let long = format!("name = \"t\"\nstate_reprs = [\"{}\" oops\n", "x".repeat(9 << 20));
        let err = Grid::parse(Path::new("g.toml"), long).unwrap_err().to_string();
        assert!(err.len() < 2_000, "{} bytes", err.len());
        assert!(err.contains("characters; cut"), "{err}");
    }

    #[test]
    fn seed_selections_parse_ranges_and_lists_and_refuse_the_rest() {
        let parse = |t: &str| t.parse::<SeedSelection>();
        assert_eq!(parse("0-2,4").unwrap().0.into_iter().collect::<Vec<_>>(), vec![0, 1, 2, 4]);
        assert_eq!(parse(" 3 ").unwrap().0.into_iter().collect::<Vec<_>>(), vec![3]);
        assert_eq!(parse("4,0-2,1").unwrap().to_string(), "0-2,4");
        assert!(parse("2-0").unwrap_err().0.contains("write 0-2"));
        for bad in ["", "a", "-1", "1,", "0-", "1.5", "0-99999999", "+3", "0-+2"] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
        let many = (0..30).map(|k| format!("{}-{}", k * 1_000_000, k * 1_000_000 + 999_999)).collect::<Vec<_>>().join(",");
        let start = std::time::Instant::now();
        assert!(parse(&many).unwrap_err().0.contains("more than a million seeds"));
        assert!(start.elapsed() < std::time::Duration::from_secs(5), "{:?}", start.elapsed());
    }

    fn parse(text: &str) -> Result<Grid, GridError> {
        Grid::parse(Path::new("test.toml"), format!("name = \"t\"\n{text}"))
    }

    fn keys(grid: &Grid) -> Vec<String> {
        grid.jobs.iter().map(|j| j.key()).collect()
    }

    const AXES_TOP: &str = "state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\", \"quat_plus\"]\nseeds = 2\n";
    const AXES_BASE: &str = "[[tasks]]\nname = \"direct\"\ntotal_steps = 3200\n";

    /// The plain grid's jobs with `settings` put over them: what an axes grid's variant must hold.
    fn plain_with(settings: &[(&str, &str)]) -> Vec<Job> {
        let overrides: Vec<Assignment> = settings.iter().map(|(p, v)| parse_override(&format!("{p}={v}")).unwrap()).collect();
        Grid::parse_with(Path::new("test.toml"), format!("name = \"t\"\n{AXES_TOP}{AXES_BASE}"), &overrides).unwrap().jobs
    }

    #[test]
    fn axes_make_every_combination_in_the_files_order_with_the_ids_of_the_same_settings_written_out() {
        let grid = parse(&format!(
            "{AXES_TOP}[axes]\n\"env.action_mode\" = [\"rel\", \"rel_scale\"]\n\"algorithm.learning_rate\" = [1e-3, 3e-4]\n{AXES_BASE}"
        ))
        .unwrap();
        let names: Vec<&str> = grid.variants.iter().map(|v| v.name.as_str()).collect();
        // The file's order (toml sorts its tables): the first axis varies slowest.
        assert_eq!(names, [
            "action_mode=rel,learning_rate=0.001",
            "action_mode=rel,learning_rate=0.0003",
            "action_mode=rel_scale,learning_rate=0.001",
            "action_mode=rel_scale,learning_rate=0.0003",
        ]);
        assert_eq!(grid.baseline.as_deref(), Some("action_mode=rel,learning_rate=0.001"));
        assert_eq!(grid.jobs.len(), 4 * 2 * 2);
        for (k, (mode, lr)) in [("rel", "1e-3"), ("rel", "3e-4"), ("rel_scale", "1e-3"), ("rel_scale", "3e-4")].into_iter().enumerate() {
            let ours: Vec<&Job> = grid.jobs.iter().filter(|j| j.variant == names[k]).collect();
            let plain = plain_with(&[("env.action_mode", mode), ("algorithm.learning_rate", lr)]);
            assert_eq!(ours.iter().map(|j| &j.job_id).collect::<Vec<_>>(), plain.iter().map(|j| &j.job_id).collect::<Vec<_>>());
            for (a, b) in ours.iter().zip(&plain) {
                assert_eq!(a.key(), format!("{}/{}", names[k], b.key()));
                assert_eq!(a.dir(Path::new("r")), Path::new("r").join(names[k]).join(b.key()));
            }
        }
        // The grid's layout goes into the sweep's record.
        assert_eq!(grid.layout().variants.len(), 4);
        // No axes: no variant folder, the job ids of today.
        let plain = parse(&format!("{AXES_TOP}{AXES_BASE}")).unwrap();
        assert!(plain.variants.is_empty() && plain.jobs.iter().all(|j| j.variant.is_empty() && !j.key().contains('=')));
    }

    #[test]
    fn a_job_two_variants_share_runs_once_and_variants_lists_name_their_settings() {
        let grid = parse(&format!("{AXES_TOP}[axes]\nalgorithm.quat_plus_head = [\"sigmoid_2z\", \"sigmoid\"]\n{AXES_BASE}")).unwrap();
        // tangent actions ignore quat_plus's head: 2 seeds of tangent run once, in the first variant.
        assert_eq!(grid.jobs.len(), 2 * 2 + 2);
        assert_eq!(grid.shared.len(), 2, "{:?}", grid.shared);
        assert_eq!(grid.shared[0].variant, "quat_plus_head=sigmoid");
        assert!(grid.shared[0].to_string().contains("[quat_plus_head=sigmoid] is direct tangent→tangent s0 [quat_plus_head=sigmoid_2z]"), "{:?}", grid.shared);
        let listed = parse(&format!(
            "{AXES_TOP}baseline = \"paper\"\n[[variants]]\nname = \"paper\"\n[[variants]]\nalgorithm = {{ tau = 0.1 }}\ntotal_steps = 6400\n{AXES_BASE}"
        ))
        .unwrap();
        let names: Vec<&str> = listed.variants.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["paper", "tau=0.1,total_steps=6400"]);
        let second: Vec<&Job> = listed.jobs.iter().filter(|j| j.variant == names[1]).collect();
        assert!(second.iter().all(|j| j.algorithm.tau == 0.1 && j.total_steps == 6400 && j.algorithm.buffer_size == 6400), "{second:?}");
        assert!(listed.jobs.iter().filter(|j| j.variant == "paper").all(|j| j.algorithm.tau == 0.05 && j.total_steps == 3200));
    }

    /// The fair-comparison study as one grid of [[variants]] holds, id for id and under its variant's
    /// folder, the jobs of the four sweeps that ran it: the committed sweeps keep their own folders,
    /// and nothing about a job changes with the grid that names it.
    #[test]
    fn the_fair_comparison_study_as_one_grid_is_the_four_sweeps_jobs() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("experiments");
        let fair = Grid::load(&root.join("study_direct_fair.toml")).unwrap();
        let mut total = 0;
        for (variant, sweep) in [
            ("rel", "study_direct"),
            ("action_mode=rel_scale", "study_direct_rel_scale"),
            ("tangent_scale=box_bound", "study_direct_box_bound"),
            ("quat_sign=sign_preserving", "study_direct_quat_sign"),
        ] {
            let ours: Vec<(String, String)> =
                fair.jobs.iter().filter(|j| j.variant == variant).map(|j| (j.key().replacen(&format!("{variant}/"), "", 1), j.job_id.clone())).collect();
            let theirs: Vec<(String, String)> =
                Grid::load(&root.join(format!("{sweep}.toml"))).unwrap().jobs.iter().map(|j| (j.key(), j.job_id.clone())).collect();
            let (mut a, mut b) = (ours.clone(), theirs.clone());
            a.sort();
            b.sort();
            assert_eq!(a, b, "variant {variant} against {sweep}");
            total += ours.len();
        }
        assert_eq!((total, fair.jobs.len(), fair.baseline.as_deref()), (375, 375, Some("rel")));
    }

    #[test]
    fn axes_and_overrides_refuse_what_they_cannot_mean_naming_the_fix() {
        let err = |text: &str| parse(&format!("{AXES_TOP}{text}\n{AXES_BASE}")).unwrap_err().to_string();
        assert!(err("[axes]\n\"algorithm.learning_rate\" = 1e-3").contains("an axis is a list of values"));
        assert!(err("[axes]\n\"algorithm.learning_rate\" = []").contains("the list is empty"));
        assert!(err("[axes]\n\"algorithm.learning_rate\" = [1e-3, 1e-3]").contains("listed twice"));
        assert!(err("[axes]\nseeds = [1, 2]").contains("every grid sweeps it already"));
        assert!(err("[axes]\n\"checkpoint.every\" = [1, 2]").contains("never changes a result"));
        assert!(err("[axes]\n\"algorithm.lr\" = [1, 2]").contains("algorithm.lr: unknown setting"));
        let typed = err("[axes]\n\"algorithm.learning_rate\" = [1e-3, \"fast\"]");
        assert!(typed.contains("line 6") && typed.contains("variant \"learning_rate=fast\"") && typed.contains("algorithm.learning_rate"), "{typed}");
        assert!(err("[axes]\n\"env.action_mode\" = [\"rel\"]\n[[variants]]\nname = \"x\"").contains("not both"));
        assert!(err("baseline = \"nope\"\n[axes]\n\"env.action_mode\" = [\"rel\"]").contains("not a variant of this grid (its variants: \"action_mode=rel\")"));
        assert!(err("baseline = \"nope\"").contains("has no [axes] or [[variants]]"));
        assert!(err("[[variants]]\n[[variants]]\nname = \"b\"").contains("no settings and no `name`"));
        assert!(err("[[variants]]\nname = \"a/b\"").contains("cannot name a folder"));
        let narrowed = err("[[variants]]\nname = \"few\"\naction_reprs = [\"quaternion\"]");
        assert!(narrowed.contains("variant \"few\": action_reprs: unknown representation \"quaternion\"") && narrowed.contains("lierl calls it \"quat\""), "{narrowed}");
        assert!(err("[[variants]]\nname = \"few\"\nseeds = -1").contains("variants[0].seeds"));
        // --set
        assert!(parse_override("algorithm.batch_size").unwrap_err().0.contains("expected PATH=VALUE"));
        assert!(parse_override("batch_size=3").unwrap_err().0.contains("not a job setting --set can change"));
        assert_eq!(parse_override("env.action_mode=rel_scale").unwrap().1, toml::Value::String("rel_scale".into()));
        assert_eq!(parse_override("algorithm.net_arch=[64, 64]").unwrap().1, toml::Value::Array(vec![64.into(), 64.into()]));
        assert_eq!(parse_override("algorithm.learning_rate=3e-4").unwrap().1, toml::Value::Float(3e-4));
        let set = |o: &str, text: &str| {
            Grid::parse_with(Path::new("test.toml"), format!("name = \"t\"\n{AXES_TOP}{text}\n{AXES_BASE}"), &[parse_override(o).unwrap()]).map_err(|e| e.to_string())
        };
        assert!(set("algorithm.batch_size=-1", "").unwrap_err().starts_with("grid file test.toml: --set algorithm.batch_size"));
        assert!(set("env.action_mode=rel", "[axes]\n\"env.action_mode\" = [\"rel\", \"abs\"]").unwrap_err().contains("an axis of this grid"));
        // An override wins over a task's own value.
        let grid = set("algorithm.tau=0.5", "[algorithm]\ntau = 0.2").unwrap();
        assert!(grid.jobs.iter().all(|j| j.algorithm.tau == 0.5));
        assert_eq!(grid.layout().overrides, ["algorithm.tau=0.5"]);
    }

    #[test]
    fn learning_starts_waits_for_a_finished_episode() {
        let direct = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"").unwrap();
        assert_eq!(direct.jobs[0].algorithm.learning_starts, 0, "1,600 / 32 = 50 steps per env = one episode");
        let arm = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"arm\"").unwrap();
        // 32 envs × 100 steps: SB3 trains once num_timesteps > learning_starts, so 1,600 puts the
        // first training call at 3,200, the first one after every env has finished an episode.
        assert_eq!(arm.jobs[0].algorithm.learning_starts, 1600);
        let err = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[algorithm]\nlearning_starts = 0\n[[tasks]]\nname = \"arm\"")
            .unwrap_err()
            .to_string();
        assert!(err.contains("algorithm.learning_starts = 0") && err.contains("at least 1600"), "{err}");
    }

    #[test]
    fn backend_table_is_checked() {
        let base = "state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"\n";
        let grid = parse(&format!("{base}[backend]\nname = \"slurm\"\npartition = \"cpu\"\ncpus_per_task = 4\nsbatch_options = [\"--qos=long\"]")).unwrap();
        assert_eq!(grid.backend.name, Some(crate::backend::Kind::Slurm));
        assert_eq!(grid.backend.cpus_per_task, Some(4));
        let err = |t: &str| parse(&format!("{base}[backend]\n{t}")).unwrap_err().to_string();
        assert!(err("name = \"pbs\"").contains("unknown backend \"pbs\" (known: local, slurm)"));
        assert!(err("cpus_per_task = 0").contains("cpus_per_task"));
        assert!(err("queue = \"x\"").contains("queue"));
    }

    #[test]
    fn defaults_are_the_papers() {
        let grid = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"").unwrap();
        let job = &grid.jobs[0];
        assert_eq!(job.total_steps, 200_000);
        assert_eq!(job.algorithm.batch_size, 4096);
        assert_eq!(job.algorithm.buffer_size, 200_000);
        assert_eq!(job.algorithm.gamma, 0.98);
        assert!((job.env.max_angle - 0.1 * PI).abs() < 1e-12);
        assert_eq!(grid.results, PathBuf::from("results/t"));
        let arm = parse("state_reprs = \"all\"\naction_reprs = \"all\"\n[[tasks]]\nname = \"pickplace\"").unwrap();
        assert_eq!(arm.jobs.len(), 42);
        assert!((arm.jobs[0].env.max_angle - 0.2 * PI).abs() < 1e-12);
        assert_eq!(arm.jobs[0].algorithm.gamma, 0.99);
    }

    #[test]
    fn task_overrides_win_over_grid_overrides() {
        let grid = parse(
            "state_reprs = [\"quat\"]\naction_reprs = [\"quat\"]\n[algorithm]\nbatch_size = 64\ntau = 0.1\n\
             [[tasks]]\nname = \"direct\"\ntotal_steps = 6400\n[tasks.algorithm]\nbatch_size = 32",
        )
        .unwrap();
        let a = &grid.jobs[0].algorithm;
        assert_eq!((a.batch_size, a.tau, a.buffer_size), (32, 0.1, 6400));
    }

    #[test]
    fn same_pairs_include_and_exclude_shape_the_job_list() {
        let grid = parse(
            "state_reprs = [\"tangent\", \"matrix\", \"quat_plus\"]\naction_reprs = [\"tangent\", \"matrix\", \"quat_plus\"]\n\
             seeds = [0, 1]\npairs = \"same\"\n\
             [[include]]\ntask = \"direct\"\nstate_repr = \"tangent\"\naction_repr = \"rm\"\n\
             [[exclude]]\nstate_repr = \"matrix\"\nseed = 1\n\
             [[tasks]]\nname = \"direct\"",
        )
        .unwrap();
        assert_eq!(
            keys(&grid),
            [
                "direct/tangent/tangent/seed-0", "direct/tangent/tangent/seed-1", "direct/matrix/matrix/seed-0",
                "direct/quat_plus/quat_plus/seed-0", "direct/quat_plus/quat_plus/seed-1",
                "direct/tangent/rm/seed-0", "direct/tangent/rm/seed-1",
            ]
        );
    }

    #[test]
    fn bad_rules_and_values_are_named() {
        let base = "state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[[tasks]]\nname = \"direct\"\n";
        let err = |extra: &str| parse(&format!("{base}{extra}")).unwrap_err().to_string();
        assert!(err("[[exclude]]\n").contains("empty rule"));
        assert!(err("[[exclude]]\nstate_repr = \"rot6\"").contains("unknown representation \"rot6\""));
        // The hint: lierl's name for another name of a representation, the nearest name to a typo, …
        let hint = |field: &str, name: &str| {
            let text = if field == "state_reprs" { format!("state_reprs = [\"{name}\"]\naction_reprs = [\"tangent\"]") } else { format!("state_reprs = [\"tangent\"]\naction_reprs = [\"{name}\"]") };
            let err = parse(&format!("{text}\n[[tasks]]\nname = \"direct\"\n")).unwrap_err().to_string();
            err[err.find(")").map_or(0, |i| i + 1)..].to_string()
        };
        assert!(hint("state_reprs", "quaternion").ends_with("; lierl calls it \"quat\""), "{}", hint("state_reprs", "quaternion"));
        assert!(hint("action_reprs", "Lie algebra").ends_with("; lierl calls it \"tangent\""));
        assert!(hint("action_reprs", "6D").ends_with("; lierl calls it \"r6\""));
        assert!(hint("action_reprs", "Riemannian").ends_with("; lierl calls it \"rm\""));
        assert!(hint("state_reprs", "tangnet").ends_with("; did you mean \"tangent\"?"));
        assert!(hint("state_reprs", "Quat_Plus").ends_with("; names are lower case: \"quat_plus\""));
        // … that rm is no state (not "did you mean r6?"), and nothing where nothing is near.
        assert!(hint("state_reprs", "rm").ends_with("; \"rm\" is an action representation only (a state is one of the others)"), "{}", hint("state_reprs", "rm"));
        assert!(hint("state_reprs", "riemannian").ends_with("(known: tangent, matrix, r6, quat, quat_plus, euler)"), "no rm among states: {}", hint("state_reprs", "riemannian"));
        assert!(hint("state_reprs", "banana").ends_with("euler)"), "{}", hint("state_reprs", "banana"));
        assert_eq!(edits("tangnet", "tangent"), 2);
        assert_eq!(edits("", "r6"), 2);
        assert!(err("[[include]]\ntask = \"arm\"\nstate_repr = \"tangent\"\naction_repr = \"rm\"").contains("no [[tasks]] entry"));
        assert!(err("[[exclude]]\nseed = 0").contains("leave no job"));
        assert!(err("[tasks.algorithm]\ntarget_update = \"sometimes\"").contains("target_update"));
        let odd = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[[tasks]]\nname = \"direct\"\ntotal_steps = 1000")
            .unwrap_err()
            .to_string();
        assert!(odd.contains("total_steps = 1000 is not a multiple of algorithm.n_envs = 32"), "{odd}");
    }

    #[test]
    fn identity_changes_with_results_relevant_settings_only() {
        let a = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"").unwrap();
        let renamed = Grid::parse(
            Path::new("x.toml"),
            "name = \"other\"\nstate_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"".into(),
        )
        .unwrap();
        let longer = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"\ntotal_steps = 6400").unwrap();
        assert_eq!(a.jobs[0].job_id, renamed.jobs[0].job_id, "the sweep's name is cosmetic");
        let checkpointed = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[checkpoint]\nevery = 6400\n[[tasks]]\nname = \"direct\"").unwrap();
        assert_eq!(checkpointed.jobs[0].checkpoint.every, 6400);
        assert_eq!(a.jobs[0].job_id, checkpointed.jobs[0].job_id, "checkpointing never changes a result");
        assert_ne!(a.jobs[0].job_id, longer.jobs[0].job_id);
        assert_eq!(a.jobs[0].job_id.len(), 16);
        let guided = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[algorithm]\nexpert_fraction = 0.5\n[[tasks]]\nname = \"pickplace\"").unwrap();
        let default = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"pickplace\"").unwrap();
        assert_eq!(default.jobs[0].algorithm.expert_fraction, 0.2);
        assert_ne!(guided.jobs[0].job_id, default.jobs[0].job_id);
        let err = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[algorithm]\nexpert_fraction = 0.5\n[[tasks]]\nname = \"direct\"").unwrap_err();
        assert!(err.to_string().contains("task direct has no scripted expert"), "{err}");
    }

    /// The committed reduced reproduction (experiments/results/quick_direct) ran under job schema 1:
    /// the same grid today gives schema-2 jobs with other ids, so its results never count as these.
    #[test]
    fn schema_1_results_never_match_todays_jobs() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let grid = Grid::load(&root.join("experiments/quick_direct.toml")).unwrap();
        let first = &grid.jobs[0];
        assert_eq!((first.state_repr.name(), first.action_repr.name(), first.seed), ("tangent", "tangent", 0));
        let committed: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join("experiments/results/quick_direct/direct/tangent/tangent/seed-0/job.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(committed["job_id"], "fd1822f5720f9a66");
        assert_eq!(committed["schema_version"], 1);
        assert_eq!(first.schema_version, 2);
        assert_ne!(first.job_id, "fd1822f5720f9a66");
    }

    #[test]
    fn defaults_follow_the_authors_where_sb3_differs() {
        let grid = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"").unwrap();
        let (a, e) = (&grid.jobs[0].algorithm, &grid.jobs[0].eval);
        assert_eq!(
            [a.network_inputs.name(), a.minibatches.name(), a.noise_space.name(), a.warmup_actions.name(), a.her_future_start.name()],
            ["observation_goal", "independent", "env", "policy", "current"]
        );
        assert!(e.at_start && e.after_training);
        let sb3 = parse(
            "state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[algorithm]\nminibatches = \"shared\"\n\
             [eval]\nat_start = false\n[[tasks]]\nname = \"direct\"",
        )
        .unwrap();
        assert_eq!(sb3.jobs[0].algorithm.minibatches, crate::job::Minibatches::Shared);
        assert!(!sb3.jobs[0].eval.at_start);
        assert_ne!(sb3.jobs[0].job_id, grid.jobs[0].job_id);
        let err = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[algorithm]\nnoise_space = \"raw\"\n[[tasks]]\nname = \"direct\"")
            .unwrap_err()
            .to_string();
        assert!(err.contains("algorithm.noise_space: unknown value \"raw\" (known: env, scaled)"), "{err}");
    }

    #[test]
    fn a_job_listed_twice_runs_once_in_first_listed_order_and_a_clash_is_named() {
        let grid = parse(
            "seeds = 1\n[[tasks]]\nname = \"direct\"\nstate_reprs = [\"quat\"]\naction_reprs = [\"quat\"]\n\
             [[tasks]]\nname = \"direct\"\nstate_reprs = [\"tangent\", \"quat\"]\naction_reprs = [\"quat\"]",
        )
        .unwrap();
        assert_eq!(keys(&grid), ["direct/quat/quat/seed-0", "direct/tangent/quat/seed-0"]);
        let err = parse(
            "seeds = 1\n[[tasks]]\nname = \"direct\"\nstate_reprs = [\"quat\"]\naction_reprs = [\"quat\"]\n\
             [[tasks]]\nname = \"direct\"\ntotal_steps = 6400\nstate_reprs = [\"quat\"]\naction_reprs = [\"quat\"]",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("direct/quat/quat/seed-0 appears twice with different settings (also in tasks[0])"), "{err}");
    }

    #[test]
    fn negative_zero_is_zero_to_every_setting() {
        let id = |v: &str| parse(&format!("state_reprs = [\"quat\"]\naction_reprs = [\"quat\"]\n[algorithm]\nnoise_sigma = {v}\n[[tasks]]\nname = \"direct\"")).unwrap().jobs[0].job_id.clone();
        assert_eq!(id("-0.0"), id("0.0"));
        assert_ne!(id("0.1"), id("0.0"));
    }

    #[test]
    fn the_tangent_scale_takes_a_number_or_the_authors_names() {
        let scale = |v: &str| {
            parse(&format!("state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[env]\ntangent_scale = {v}\n[[tasks]]\nname = \"direct\""))
                .map(|g| g.jobs[0].env.tangent_scale)
        };
        assert!((scale("\"rel_scale\"").unwrap() - 0.1 * PI).abs() < 1e-15);
        assert!((scale("\"rel\"").unwrap() - PI / 3f64.sqrt()).abs() < 1e-15);
        assert_eq!(scale("0.5").unwrap(), 0.5);
        let default = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[[tasks]]\nname = \"direct\"").unwrap();
        assert!((default.jobs[0].env.tangent_scale - PI / 3f64.sqrt()).abs() < 1e-15);
        let err = scale("\"box\"").unwrap_err().to_string();
        assert!(err.contains("env.tangent_scale: unknown name \"box\" (a number, or one of: \"rel\", \"rel_scale\", \"box_bound\")"), "{err}");
        assert!(scale("-1.0").unwrap_err().to_string().contains("env.tangent_scale = -1 must be in (0, 1e12]"));
    }

    #[test]
    fn the_authors_action_modes_are_one_setting_for_every_action() {
        use lierl_orientation::{ActionMode, QuatSign};
        let base = "state_reprs = [\"quat\"]\naction_reprs = \"all\"\n";
        let fair = parse(&format!("{base}[env]\naction_mode = \"rel_scale\"\n[[tasks]]\nname = \"direct\"\nseeds = 3")).unwrap();
        for job in &fair.jobs {
            let expected = if job.action_repr == ActionRepresentation::Tangent { ActionMode::Rel } else { ActionMode::RelScale };
            assert_eq!(job.env.action_mode, expected, "{}", job.label());
        }
        // Tangent in rel_scale is rel at the 0.1π per-component scale: the box-bound study's own jobs,
        // whose committed job files hold their ids.
        let committed = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/results/study_direct_rel_scale/direct/quat/tangent");
        for job in fair.jobs.iter().filter(|j| j.action_repr == ActionRepresentation::Tangent) {
            let file = committed.join(format!("seed-{}", job.seed)).join("job.json");
            let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            let header: crate::job::JobHeader = serde_json::from_str(&text).unwrap();
            assert_eq!(job.job_id, header.job_id, "{}", job.label());
        }
        // The other actions are new jobs, and a mode's default writes the job as before (its id too).
        let rel = parse(&format!("{base}[env]\naction_mode = \"rel\"\n[[tasks]]\nname = \"direct\"")).unwrap();
        let plain = parse(&format!("{base}[[tasks]]\nname = \"direct\"")).unwrap();
        for (a, b) in rel.jobs.iter().zip(&plain.jobs) {
            assert_eq!(a.job_id, b.job_id);
        }
        let quat = |g: &Grid| g.jobs.iter().find(|j| j.action_repr == ActionRepresentation::Quat).unwrap().job_id.clone();
        assert_ne!(quat(&fair), quat(&plain));
        let abs = parse(&format!("{base}[env]\naction_mode = \"abs\"\n[[tasks]]\nname = \"direct\"")).unwrap();
        assert!(abs.jobs.iter().all(|j| j.env.action_mode == ActionMode::Abs));
        // What rel_scale would ignore is refused, as are settings a task cannot honour.
        let err = |t: &str| parse(&format!("{base}{t}")).unwrap_err().to_string();
        assert!(err("[env]\naction_mode = \"rel_scale\"\ntangent_scale = 0.2\n[[tasks]]\nname = \"direct\"")
            .contains("the rel_scale mode ignores tangent_scale (it scales tangent actions by max_angle)"));
        assert!(err("[env]\naction_mode = \"abs\"\ntangent_scale = 0.2\n[[tasks]]\nname = \"direct\"")
            .contains("the abs mode ignores tangent_scale (it scales tangent actions by π)"));
        assert!(err("[env]\naction_mode = \"relative\"\n[[tasks]]\nname = \"direct\"")
            .contains("unknown action mode 'relative'; valid names are 'rel', 'rel_scale', 'abs'"));
        assert!(err("[env]\nquat_sign = \"sign_preserving\"\n[[tasks]]\nname = \"arm\"").contains("the sign convention is task direct's only"));
        assert!(err("[env]\naction_mode = \"abs\"\n[[tasks]]\nname = \"pickplace\"").contains("task pickplace's scripted expert acts in the rel mode only"));
        let signed = parse(&format!("{base}[env]\nquat_sign = \"sign_preserving\"\n[[tasks]]\nname = \"direct\"")).unwrap();
        assert!(signed.jobs.iter().all(|j| j.env.quat_sign == QuatSign::SignPreserving));
        assert!(signed.jobs.iter().zip(&plain.jobs).all(|(a, b)| a.job_id != b.job_id));
    }

    #[test]
    fn the_box_bound_scale_and_the_quat_plus_head_are_named_settings() {
        let grid = |t: &str| parse(&format!("state_reprs = [\"quat\"]\naction_reprs = \"all\"\n{t}[[tasks]]\nname = \"direct\"")).unwrap();
        let boxed = grid("[env]\ntangent_scale = \"box_bound\"\n");
        assert!((boxed.jobs[0].env.tangent_scale - 0.1 * PI / 3f64.sqrt()).abs() < 1e-16);
        let sigmoid = grid("[algorithm]\nquat_plus_head = \"sigmoid\"\n");
        let plain = grid("");
        for (a, b) in sigmoid.jobs.iter().zip(&plain.jobs) {
            // The head is quat_plus's alone: every other action keeps its job.
            assert_eq!(a.job_id == b.job_id, a.action_repr != ActionRepresentation::QuatPlus, "{}", a.label());
        }
        let qp = sigmoid.jobs.iter().find(|j| j.action_repr == ActionRepresentation::QuatPlus).unwrap();
        assert_eq!(qp.algorithm.quat_plus_head, crate::job::QuatPlusHead::Sigmoid);
        // The job file holds every setting; its id hashes an added one only where it is not the default.
        let file = serde_json::to_value(&plain.jobs[0]).unwrap();
        assert_eq!(file["env"]["action_mode"], "rel");
        assert_eq!(file["env"]["quat_sign"], "continuous");
        assert_eq!(file["algorithm"]["quat_plus_head"], "sigmoid_2z");
        let mut old = file.clone();
        old["env"].as_object_mut().unwrap().remove("action_mode");
        old["env"].as_object_mut().unwrap().remove("quat_sign");
        old["algorithm"].as_object_mut().unwrap().remove("quat_plus_head");
        old["algorithm"].as_object_mut().unwrap().remove("matmul_library");
        let read: Job = serde_json::from_value(old).unwrap();
        assert_eq!(read, plain.jobs[0]);
        assert_eq!(read.identity(), plain.jobs[0].job_id);
    }

    #[test]
    fn openblas_products_are_a_float32_cpu_setting_with_their_own_job_ids() {
        let grid = |t: &str| parse(&format!("state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n{t}[[tasks]]\nname = \"direct\""));
        let plain = grid("").unwrap();
        assert_eq!(serde_json::to_value(&plain.jobs[0]).unwrap()["algorithm"]["matmul_library"], "torch");
        let openblas = grid("[algorithm]\nmatmul_library = \"openblas\"\n").unwrap();
        assert_eq!(openblas.jobs[0].algorithm.matmul_library, crate::job::MatmulLibrary::Openblas);
        assert_ne!(openblas.jobs[0].job_id, plain.jobs[0].job_id, "other products, other bits: another job");
        for (settings, named) in [("update_precision = \"bfloat16\"", "update_precision = \"bfloat16\""), ("device = \"cuda\"", "device \"cuda\"")] {
            let err = grid(&format!("[algorithm]\nmatmul_library = \"openblas\"\n{settings}\n")).unwrap_err().to_string();
            assert!(err.contains("matmul_library = \"openblas\"") && err.contains(named) && err.contains("float32"), "{err}");
        }
        let err = grid("[algorithm]\nmatmul_library = \"blis\"\n").unwrap_err().to_string();
        assert!(err.contains("blis") && err.contains("openblas") && err.contains("torch"), "{err}");
    }

    #[test]
    fn names_are_one_safe_path_component_and_script_options_hold_no_control_characters() {
        let base = "state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"\n";
        let named = |name: &str| Grid::parse(Path::new("g.toml"), format!("name = {name:?}\n{base}")).map(|_| ()).unwrap_err().to_string();
        for bad in ["..", ".", "", "a/b", "../x", ".hidden", "sp ace", "tab\tname"] {
            assert!(named(bad).contains("is not a sweep name"), "{bad:?}: {}", named(bad));
        }
        assert!(Grid::parse(Path::new("g.toml"), format!("name = \"paper_direct-2.v1\"\n{base}")).is_ok());
        let err = |t: &str| parse(&format!("{base}{t}")).unwrap_err().to_string();
        assert!(err("[backend]\nsbatch_options = [\"--qos=x\\nrm -rf ~\"]").contains("backend.sbatch_options: \"--qos=x\\nrm -rf ~\" holds the control character '\\n'"));
        assert!(err("[backend]\npartition = \"cpu\\r\"").contains("backend.partition"));
        assert!(err("[worker]\ncommand = []").contains("worker.command: an empty list"));
        let empty = parse("results = \"\"\nstate_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"").unwrap_err().to_string();
        assert!(empty.contains("results: an empty path"), "{empty}");
    }

    #[test]
    fn semantic_errors_name_the_line_column_and_table_of_the_value() {
        let err = |text: &str| Grid::parse(Path::new("g.toml"), text.into()).unwrap_err().to_string();
        let top = err("name = \"loc\"\nstate_reprs = [\"tangent\", \"tangnet\"]\naction_reprs = [\"tangent\"]\n[[tasks]]\nname = \"direct\"\n");
        assert!(top.contains("g.toml: line 2, column 15 (in the top level, for [[tasks]] entry 1 \"direct\"): state_reprs: unknown representation \"tangnet\""), "{top}");
        let table = err("name = \"loc\"\nstate_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[[tasks]]\nname = \"direct\"\n[[tasks]]\nname = \"arm\"\n[tasks.algorithm]\ngamma = 1.5\n");
        assert!(table.contains("line 9, column 9 (in [[tasks]] entry 2 \"arm\", [tasks.algorithm]): algorithm.gamma = 1.5 must be in (0, 1)"), "{table}");
        let shared = err("name = \"loc\"\nstate_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[algorithm]\ntau = 7.0\n[[tasks]]\nname = \"direct\"\n");
        assert!(shared.contains("line 5, column 7 (in [algorithm], for [[tasks]] entry 1 \"direct\"): algorithm.tau = 7"), "{shared}");
        let rule = err("name = \"loc\"\nstate_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[[exclude]]\nstate_repr = \"rot6\"\n[[tasks]]\nname = \"direct\"\n");
        assert!(rule.contains("line 5, column 14 (in [[exclude]] rule 1): state_repr: unknown representation \"rot6\""), "{rule}");
    }

    #[test]
    fn type_errors_say_what_is_expected_and_devices_are_not_read() {
        let seeds = parse("state_reprs = [\"tangent\"]\naction_reprs = [\"rm\"]\nseeds = \"many\"\n[[tasks]]\nname = \"direct\"").unwrap_err().to_string();
        assert!(seeds.contains("a seed count (e.g. 5, for seeds 0 to 4) or a list of seeds") && !seeds.contains("untagged"), "{seeds}");
        let names = parse("state_reprs = 3\naction_reprs = [\"rm\"]\n[[tasks]]\nname = \"direct\"").unwrap_err().to_string();
        assert!(names.contains("a list of representation names") && !names.contains("untagged"), "{names}");
        let err = Grid::load(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(err.contains("/dev/zero: not a grid file: not a regular file"), "{err}");
    }

    #[test]
    fn settings_that_would_crash_the_worker_are_refused_before_a_job_runs() {
        let err = |kv: &str| {
            parse(&format!("state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[algorithm]\n{kv}\n[[tasks]]\nname = \"direct\""))
                .map(|_| String::new())
                .unwrap_or_else(|e| e.to_string())
        };
        assert!(err("buffer_size = 1").contains("fewer transitions than one episode of every parallel env (32 × 50 = 1600)"));
        assert_eq!(err("buffer_size = 1600"), "");
        assert!(err("device = \"banana\"").contains("algorithm.device = \"banana\": not a torch device"));
        for ok in ["cpu", "cuda", "cuda:1", "auto"] {
            assert_eq!(err(&format!("device = \"{ok}\"")), "", "{ok}");
        }
        assert!(err("device = \"cuda:\"").contains("not a torch device"));
    }

    #[test]
    fn integer_settings_are_range_checked_without_overflow() {
        let err = |table: &str, kv: &str| {
            let t = if table.is_empty() { String::new() } else { format!("[{table}]\n") };
            parse(&format!("state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n{t}{kv}\n[[tasks]]\nname = \"direct\""))
                .unwrap_err()
                .to_string()
        };
        assert!(err("env", "episode_steps = 1000000000000000000").contains("env.episode_steps = 1000000000000000000 is out of range (1 to 100000000)"));
        assert!(err("algorithm", "n_envs = 1048576").contains("algorithm.n_envs = 1048576 is out of range"));
        let huge = err("algorithm", "batch_size = 18446744073709551615");
        assert!(huge.contains("line 5, column 14") && huge.contains("batch_size = 18446744073709551615") && huge.contains("too large"), "{huge}");
        assert!(err("algorithm", "learning_starts = 10000000000000").contains("algorithm.learning_starts = 10000000000000 is out of range (0 to 1000000000000)"));
        assert!(err("", "seeds = 9223372036854775807").contains("at most 100000 seeds per task"));
        assert!(err("", "seeds = [4294967296]").contains("seed 4294967296 is out of range (0 to 4294967295"));
        assert!(err("algorithm", "net_arch = [0]").contains("algorithm.net_arch: an entry of 0 is out of range (1 to 1048576)"));
        // A negative or fractional count: said in the grid's words, where it is.
        let negative = err("algorithm", "learning_starts = -3200");
        assert!(negative.contains("algorithm.learning_starts: -3200 is negative: expected a whole number, 0 or more"), "{negative}");
        assert!(!negative.contains("u64"), "{negative}");
        let fraction = err("env", "episode_steps = 2.5");
        assert!(fraction.contains("2.5 is not a whole number") && !fraction.contains("u64"), "{fraction}");
        let many = parse("state_reprs = \"all\"\naction_reprs = \"all\"\nseeds = 100000\n[[tasks]]\nname = \"direct\"").unwrap_err().to_string();
        assert!(many.contains("would make more than 1000000 jobs"), "{many}");
    }

    #[test]
    fn real_valued_settings_are_range_checked() {
        let err = |table: &str, kv: &str| {
            parse(&format!("state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[{table}]\n{kv}\n[[tasks]]\nname = \"direct\""))
                .unwrap_err()
                .to_string()
        };
        assert!(err("algorithm", "learning_rate = nan").contains("algorithm.learning_rate = NaN must be in (0, ∞)"));
        assert!(err("algorithm", "learning_rate = -1.0").contains("algorithm.learning_rate"));
        assert!(err("algorithm", "tau = -3.0").contains("algorithm.tau = -3 must be in (0, 1]"));
        assert!(err("algorithm", "gamma = 5.0").contains("algorithm.gamma = 5 must be in (0, 1)"));
        assert!(err("env", "success_threshold = -1.0").contains("env.success_threshold = -1 must be in (0, π]"));
        assert!(err("algorithm", "noise_sigma = inf").contains("algorithm.noise_sigma"));
    }
}
