//! Experiment files: a sweep described in TOML, `formation sweep experiment.toml`.
//!
//! ```toml
//! [sweep]
//! scenario = "chain-100"        # a shipped name or a path (relative to this file); or a
//!                               # [scenario] table holding the scenario itself
//! seeds = 1                     # repetitions with seeds 0..seeds (unless an axis is `seed`)
//! duration = 20                 # s, overrides the scenario's
//! jobs = 1
//! in_process = true
//! log_every = 100
//! out = "runs/chain-scale"      # relative to the working directory
//! zip = [["latency", "gains.unified.c1"]]
//!
//! [[sweep.axis]]                # the axes in order, the last one fastest
//! name = "formation.followers"
//! values = [10, 30, 100]
//!
//! [[sweep.axis]]
//! name = "latency"
//! values = ["0ms", "20ms", "50ms"]
//! ```
//! The sweep writes the *resolved* experiment into its folder (`experiment.toml`: every default
//! filled in, the scenario inlined as a `[scenario]` table), which runs the same sweep again.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The `[sweep]` table.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepTable {
    /// A shipped scenario name or a path relative to the experiment file (absent: the file's
    /// `[scenario]` table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    /// Repetitions with seeds 0..seeds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<u64>,
    /// Simulated duration of every run [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Runs at a time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jobs: Option<usize>,
    /// Run each point in-process.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub in_process: Option<bool>,
    /// Log every K-th step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_every: Option<u64>,
    /// The sweep folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub out: Option<PathBuf>,
    /// Groups of axes that pair one to one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub zip: Vec<Vec<String>>,
    /// The axes, in order.
    #[serde(default)]
    pub axis: Vec<AxisTable>,
}

/// One `[[sweep.axis]]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisTable {
    /// A scenario field (`gains.unified.c1`) or a run option (`latency`).
    pub name: String,
    /// Its values, as TOML values.
    pub values: Vec<toml::Value>,
}

/// An experiment file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// The sweep.
    pub sweep: SweepTable,
    /// The scenario itself, when `sweep.scenario` does not name one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<toml::Table>,
}

/// Whether `arg` is an experiment file: a `.toml` file with a `[sweep]` table.
pub fn is_experiment(arg: &str) -> bool {
    let p = Path::new(arg);
    p.extension().is_some_and(|e| e == "toml")
        && std::fs::read_to_string(p)
            .ok()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .is_some_and(|t| t.contains_key("sweep"))
}

/// Reads an experiment file; errors name the file, line and column.
pub fn load(path: &Path) -> Result<Experiment, String> {
    let label = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{label}: {e}"))?;
    toml::from_str(&text).map_err(|e| {
        let at = e.span().map_or(String::new(), |s| {
            let before = &text[..s.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!(":{line}:{col}")
        });
        format!("{label}{at}: {}", e.message().trim_end())
    })
}

/// An axis value as `--vary` takes it: run options as their text, fields as TOML.
pub fn value_text(name: &str, v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) if super::axes::RUN_OPTIONS.contains(&name) => s.clone(),
        other => other.to_string(),
    }
}
