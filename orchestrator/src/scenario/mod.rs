//! Scenario files: the TOML format, its validation, and its resolution into a [`RunSpec`].
//!
//! A scenario goes through three stages, so that every later stage holds only valid values:
//! 1. **parse**: `toml` and serde into raw structs, every table `deny_unknown_fields` and every
//!    value [`Spanned`](toml::Spanned), so that an error can point at it;
//! 2. **validate and resolve**: defaults, command-line [`Overrides`], range checks, the parent
//!    graph (exactly one leader, no cycles) and the reference path
//!    ([`Path::sampler`](agents::reference::Path::sampler));
//! 3. **build**: the [`RunSpec`] and the *resolved* TOML, the same scenario with every default
//!    filled in and every expression evaluated, which loads back to a bit-identical [`RunSpec`].
//!
//! Every error names the file, line and column, the field path and what is allowed:
//! `scenarios/x.toml:12:5: followers[1].mass: must be positive and finite, got -3`
//! (`followers[k]` counts from 0 in file order, so `followers[1]` is robot 2).
//!
//! # Format
//! ```toml
//! name = "paper-line"            # default: the file stem
//! duration = 100                 # s; the run has round(duration / dt) steps
//! dt = 0.0005                    # s
//! level = "dynamic"              # "kinematic" | "dynamic"
//! scheme = "unified"             # "paper" | "corrected" | "unified"
//!
//! [leader]                       # robot 0
//! pose = [400, 300, "pi/2"]      # x [px], y [px], theta [rad]
//! path = { kind = "line", v = 5 }  # from the leader's pose unless x0, y0, theta0 are given
//!
//! [[followers]]                  # robot 1
//! parent = 0
//! l_d = "300*sqrt(2)"
//! phi_d = "3*pi/4"
//! pose = [100, 0, "pi/2"]
//! link = { latency = "80ms" }    # this follower's link, laid over [network] field by field
//!
//! [network]                      # every follower's link from its parent (the leader has none)
//! latency = "50ms"               # "20ms" | "0.02s" | "40 steps" | 20 (ms); whole steps
//! jitter = { kind = "normal", std = "10ms" }
//! loss = { kind = "bernoulli", p = 0.2 }
//! stale = "predict"              # "hold" | "predict" (dead reckoning)
//!
//! [saturation]
//! v_max = 30
//! ```
//! Instead of `[[followers]]`, a `[formation]` table describes a chain or a star of `followers`
//! robots in one go. `[robot]` holds the bodies, `[gains]` the control gains (defaults from
//! control-laws.md section 12), `[network]` the link impairments, `[metrics]` the settling band
//! and the formation band. The fields, their units and their defaults are documented on the raw
//! structs of `raw.rs`.
//!
//! **Numbers.** Wherever a number is expected, a string holding an expression may stand instead:
//! numbers, `pi`, `sqrt(..)`, `+ - * /` and parentheses, e.g. `"3*pi/4"` or `"300*sqrt(2)"`.
//! Evaluation follows Rust's order of operations, so `"pi/2"` is `PI / 2.0` bit for bit. Every
//! number must be finite.
//!
//! **Durations** (link latency, jitter, `max_delay`) are a bare number of milliseconds or a
//! string holding an expression and a unit: `ms`, `s` or `steps` (`"20ms"`, `"0.02 s"`,
//! `"40 steps"`, `"1/30 s"`); a string without a unit is in milliseconds too. A link runs in whole
//! steps of `dt`: the latency is `round(seconds / dt)` steps, jitter scales stay fractional.
//!
//! # Layout
//! One job per file, each using only the files listed before it:
//! - `names`: the names accepted for level, scheme, stale policy and jitter, one list each;
//! - `expr`: numbers and expressions; `duration`: the one duration parser (files and command line);
//! - `errors`: [`ScenarioError`] and the file being loaded, which turns a span into `line:col`;
//! - `raw`: the serde structs of the format; `resolve`: bodies, gains, the leader and its path;
//! - `link`: one link's tables in steps; `net`: every follower's link, overrides applied;
//! - `formation`: the followers and their parent graph (`[[followers]]` or `[formation]`);
//! - `events`: `[[events]]` and `--event`, compiled into one schedule per robot;
//! - `validate`: the scenario as a whole; `output`: the [`RunSpec`] and the resolved TOML;
//! - `reference`: every field's unit, default and bounds, rendered as docs/scenario.md;
//! - `builtin`: the shipped scenarios; `fuzz` (tests only): mutated shipped scenarios must load or
//!   fail with a located error.

mod builtin;
mod duration;
mod errors;
mod events;
mod expr;
mod formation;
#[cfg(test)]
mod fuzz;
mod link;
pub mod names;
mod net;
mod output;
pub mod overrides;
mod raw;
mod reference;
mod resolve;
#[cfg(test)]
mod test_util;
mod tree;
#[cfg(test)]
mod tree_events_tests;
mod validate;

use std::path::Path as FsPath;

use agents::Scheme;
use ipc_types::Level;

use crate::spec::RunSpec;
use builtin::BUILTIN;
use errors::Cx;
use raw::RawScenario;
use validate::validate;

pub use builtin::builtin;
pub use duration::{Dur, Unit};
pub use errors::ScenarioError;
pub use reference::markdown as reference_markdown;

/// Largest number of robots, the leader included, that a scenario may describe. What limits a
/// run below it is the machine, checked before anything starts (`run::limits`): about 8 kB of
/// memory per robot over all processes (8 GB at this bound) and `8 + 152 N` bytes per logged
/// step. The bound keeps a robot's id, its log offsets and the estimates far inside their
/// integer types, and one logged step (152 MB at a million robots) inside one write.
pub const MAX_ROBOTS: usize = 1_000_000;

/// Command-line overrides of common fields. Each replaces the file's value (or its default) and
/// is checked like it. The link overrides replace their field of every follower's link, after
/// `[network]` and the followers' own `link`s; when `latency` or `jitter` is given, every link's
/// `max_delay` is recomputed for the new link (the file's was sized for the old one).
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// `--duration`: simulated time in seconds, positive.
    pub duration: Option<f64>,
    /// `--dt`: integration and control step in seconds, positive.
    pub dt: Option<f64>,
    /// `--scheme`: the law of **every** follower, including those that choose their own.
    pub scheme: Option<Scheme>,
    /// `--level`: the motion model.
    pub level: Option<Level>,
    /// `--seed`: seed of the run's random draws, at most `i64::MAX` (TOML integers are signed).
    pub seed: Option<u64>,
    /// `--followers`: number of followers of a `[formation]` scenario (an error for a scenario
    /// that lists its followers).
    pub followers: Option<usize>,
    /// `--latency`: fixed delay of **every** follower's link, a duration (`"20ms"`, `"0.02s"`,
    /// `"40 steps"`, `"20"` = ms).
    pub latency: Option<String>,
    /// `--jitter`: scale of every link's jitter, a duration; its distribution is `jitter_dist`.
    pub jitter: Option<String>,
    /// `--jitter-dist`: `"uniform"` (on `[0, jitter]`), `"normal"` (std = jitter; the default) or
    /// `"pareto"` (scale = jitter, shape 2.5). Needs `jitter`.
    pub jitter_dist: Option<String>,
    /// `--loss`: Bernoulli loss probability of every link, in [0, 1].
    pub loss: Option<f64>,
    /// `--reorder`: let messages overtake earlier ones on every link (false: keep the file's).
    pub reorder: bool,
    /// `--stale`: what every follower does without fresh data, `"hold"` or `"predict"`.
    pub stale: Option<String>,
    /// `--event`: events after the file's `[[events]]`, each `key=value` words with the fields
    /// of an `[[events]]` table (`"t=20s link=3 outage=true"`).
    pub events: Vec<String>,
}

/// A scenario ready to run.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The validated run description.
    pub spec: RunSpec,
    /// The scenario with every default filled in and the overrides applied; [`load_str`] on it
    /// (without overrides) gives the same `spec`, bit for bit.
    pub resolved_toml: String,
}

/// Loads a scenario from its text. `file_label` names it in errors and gives the default name
/// (its file stem).
pub fn load_str(file_label: &str, text: &str, ov: &Overrides) -> Result<Loaded, ScenarioError> {
    let cx = Cx {
        file: file_label,
        text,
    };
    let raw: RawScenario = toml::from_str(text).map_err(|e| cx.toml_error(&e))?;
    build(&cx, &raw, ov)
}

/// Loads a scenario file.
pub fn load_file(path: &FsPath, ov: &Overrides) -> Result<Loaded, ScenarioError> {
    let bytes = std::fs::read(path).map_err(|source| ScenarioError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let label = path.display().to_string();
    let text = std::str::from_utf8(&bytes).map_err(|e| Cx::not_utf8(&label, &bytes, &e))?;
    load_str(&label, text, ov)
}

/// A builtin scenario by name (`"paper-line"`), otherwise the file at that path.
pub fn resolve(name_or_path: &str, ov: &Overrides) -> Result<Loaded, ScenarioError> {
    if let Some((name, _, text)) = BUILTIN.iter().find(|(n, ..)| *n == name_or_path) {
        return load_str(&format!("scenarios/{name}.toml"), text, ov);
    }
    let path = FsPath::new(name_or_path);
    if path.exists() {
        load_file(path, ov)
    } else {
        Err(ScenarioError::NotFound {
            name: name_or_path.to_owned(),
            builtins: BUILTIN.iter().map(|b| b.0).collect::<Vec<_>>().join(", "),
        })
    }
}

/// Validates the raw file with the overrides and builds the run and the resolved file.
fn build(cx: &Cx, raw: &RawScenario, ov: &Overrides) -> Result<Loaded, ScenarioError> {
    let scenario = validate(cx, raw, ov)?;
    Ok(Loaded {
        spec: scenario.spec(),
        resolved_toml: scenario.resolved_toml(cx.file),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolve_reads_a_file_and_names_what_it_cannot_find() {
        let dir =
            std::env::temp_dir().join(format!("formation-scenario-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("mine.toml");
        std::fs::write(&file, "followers = []\n").unwrap();
        let loaded = resolve(file.to_str().unwrap(), &Overrides::default()).unwrap();
        assert_eq!(loaded.spec.name, "mine");
        std::fs::remove_dir_all(&dir).unwrap();

        let e = resolve("no-such-scenario", &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no-such-scenario") && e.contains("paper-line, paper-triangle"),
            "{e}"
        );
        let e = load_file(FsPath::new("/nonexistent/x.toml"), &Overrides::default()).unwrap_err();
        assert!(matches!(e, ScenarioError::Io { .. }));
        assert!(
            e.to_string()
                .starts_with("cannot read scenario file /nonexistent/x.toml: "),
            "{e}"
        );
    }
    #[test]
    fn a_file_that_is_not_utf8_is_refused_at_its_first_bad_byte() {
        let dir = std::env::temp_dir().join(format!("formation-utf8-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("latin1.toml");
        std::fs::write(&file, b"followers = []\n# caf\xe9 au lait\n").unwrap();
        let e = load_file(&file, &Overrides::default()).unwrap_err();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(matches!(
            e,
            ScenarioError::NotUtf8 {
                line: 2,
                col: 6,
                offset: 20,
                byte: 0xe9,
                ..
            }
        ));
        assert_eq!(
            e.to_string(),
            format!(
                "{}:2:6: not UTF-8 text: byte 0xe9 at byte offset 20",
                file.display()
            )
        );
    }
}
