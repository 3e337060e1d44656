//! `[[events]]` and `--event`: changes at chosen times of a run, checked and compiled into one
//! schedule per robot ([`AgentEvent`]s by step), plus what reports show ([`EventInfo`]).
//!
//! An event names a time and one target, and sets fields of it that hold until a later event:
//! ```toml
//! [[events]]
//! t = 20              # s (a number), or "20s", "500ms", "40000 steps"; rounded to a whole step
//! link = 3            # robot 3's link from its parent: latency, jitter, loss, reorder, stale,
//! outage = true       #   max_delay, outage (true: every message dropped)
//!
//! [[events]]
//! t = "30s"
//! robot = 4           # robot 4's slot: l_d, phi_d; and its parent (re-parenting: with no
//! l_d = 80            #   l_d and phi_d, the slot is where robot 4 is at t)
//!
//! [[events]]
//! t = "40s"
//! fail = 5            # robot 5's controller stops for good (its process is killed)
//! orphans = "grandparent"   # its followers follow its parent from where they are ("stay":
//!                           #   they keep following the stopped robot)
//! ```
//! `--event "t=20s link=3 outage=true"` takes the same fields as `key=value` words. Events of one
//! step and target are merged (setting one field twice at a step is an error), and the resolved
//! scenario holds one event per step and target with its time in steps.

use std::ops::Range;

use agents::link::{Jitter, Loss, Stale};
use agents::schedule::AgentEvent;
use serde::{Deserialize, Serialize};
use toml::Spanned;

mod build;
mod parse;

use super::duration::Dur;
use super::errors::{Cx, ScenarioError, join};
use super::expr::Num;
use super::link::Clock;
use super::output::ResolvedJitter;
use super::raw::{RawJitter, RawLoss};
use super::resolve::Robot;
use super::tree::Orphans;
use crate::spec::EventInfo;

/// `[[events]]`: one change of a run at time `t`. Exactly one target: `link` or `robot`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "event")]
pub(super) struct RawEvent {
    /// When: a number of seconds, or a string with a unit (`"20s"`, `"500ms"`, `"40000
    /// steps"`), rounded to a whole step; `0 <= t` and before the run's last step. *Required*.
    pub(super) t: Option<Spanned<RawTime>>,
    /// Target: the follower whose link from its parent changes (the link fields below).
    pub(super) link: Option<Spanned<i64>>,
    /// Target: the follower whose slot changes (`l_d`, `phi_d`) or that takes a new `parent`.
    pub(super) robot: Option<Spanned<i64>>,
    /// Target: the follower whose controller stops for good at `t` (a failure).
    pub(super) fail: Option<Spanned<i64>>,
    /// With `fail`: `"grandparent"` (default) or `"stay"`, what its followers do.
    pub(super) orphans: Option<Spanned<String>>,
    /// With `robot`: its new parent. With neither `l_d` nor `phi_d`, the new slot is the
    /// robot's separation and bearing to it at `t`; else both are given.
    pub(super) parent: Option<Spanned<i64>>,
    /// Target: the leader's new path from `t` on, any kind, placed where the reference is then
    /// ([`agents::plan`]).
    pub(super) path: Option<Spanned<super::raw::RawPath>>,
    /// New fixed delay, as `[network] latency`.
    pub(super) latency: Option<Spanned<Dur>>,
    /// New jitter, as `[network] jitter`.
    pub(super) jitter: Option<Spanned<RawJitter>>,
    /// New loss model, as `[network] loss`.
    pub(super) loss: Option<Spanned<RawLoss>>,
    /// New in-order / reordering delivery.
    pub(super) reorder: Option<Spanned<bool>>,
    /// New stale policy, `"hold"` or `"predict"`.
    pub(super) stale: Option<Spanned<String>>,
    /// New cap on any delay. Default: recomputed as `[network] max_delay` when `latency` or
    /// `jitter` changes, else kept.
    pub(super) max_delay: Option<Spanned<Dur>>,
    /// `true`: every message sent from `t` on is dropped; `false`: the link model decides again.
    pub(super) outage: Option<Spanned<bool>>,
    /// New desired separation [px], positive.
    pub(super) l_d: Option<Spanned<Num>>,
    /// New desired bearing [rad].
    pub(super) phi_d: Option<Spanned<Num>>,
}

/// An event's time as written: seconds, or a string with a unit.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub(super) enum RawTime {
    /// Seconds.
    Secs(f64),
    /// `"20s"`, `"500ms"`, `"40000 steps"`.
    Text(String),
}

/// The command line's events, parsed as a file of `[[events]]` tables.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CliEvents {
    events: Vec<Spanned<RawEvent>>,
}

/// A scenario's events, compiled.
#[derive(Debug, Default)]
pub(super) struct Events {
    /// Robot i's changes, in step order.
    pub(super) schedules: Vec<Vec<AgentEvent>>,
    /// Every event (merged per step and target), in step order.
    pub(super) infos: Vec<EventInfo>,
    /// The same, as the resolved file writes them.
    pub(super) resolved: Vec<ResolvedEvent>,
    /// The leader's new paths `(step, path)`, in step order.
    pub(super) paths: Vec<(u64, agents::reference::Path)>,
}

/// One event of the resolved file: every value in steps, only the fields it sets.
#[derive(Debug, Clone, Default, Serialize)]
pub(super) struct ResolvedEvent {
    pub(super) t: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) link: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) robot: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) fail: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) orphans: Option<Orphans>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) parent: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) latency: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) reorder: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) stale: Option<Stale>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) max_delay: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) outage: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) l_d: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) phi_d: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) jitter: Option<ResolvedJitter>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) loss: Option<Loss>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) path: Option<agents::reference::Path>,
}

/// What an event targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Target {
    Link(usize),
    Slot(usize),
    Fail(usize),
    /// The leader's path (the leader's index).
    Path(usize),
}

impl Target {
    fn robot(self) -> usize {
        match self {
            Target::Link(r) | Target::Slot(r) | Target::Fail(r) | Target::Path(r) => r,
        }
    }
}

/// One event's fields, checked and in steps.
#[derive(Debug, Clone, Default)]
struct Fields {
    latency: Option<u64>,
    jitter: Option<Jitter>,
    loss: Option<Loss>,
    reorder: Option<bool>,
    stale: Option<Stale>,
    max_delay: Option<u64>,
    outage: Option<bool>,
    l_d: Option<f64>,
    phi_d: Option<f64>,
    parent: Option<i64>,
    orphans: Option<Orphans>,
    path: Option<agents::reference::Path>,
}

/// Where an event was written, for its errors.
#[derive(Debug, Clone, Copy)]
enum Origin<'a> {
    /// `events[i]` of the file.
    File(usize),
    /// One `--event` argument.
    Cli(&'a str),
}

/// One event, checked on its own.
struct Parsed<'a> {
    step: u64,
    /// The event's whole table.
    span: Range<usize>,
    target: Target,
    fields: Fields,
    /// Every field given, with its span.
    given: Vec<(&'static str, Range<usize>)>,
    origin: Origin<'a>,
}

/// The file's `[[events]]` and the command line's `--event`s, checked against the run's
/// robots and length and compiled.
pub(super) fn compile(
    cx: &Cx,
    file: Option<&Spanned<Vec<Spanned<RawEvent>>>>,
    cli: &[String],
    robots: &[Robot],
    clock: Clock,
    steps: u64,
) -> Result<Events, ScenarioError> {
    let mut parsed = Vec::new();
    for (i, ev) in file.map_or(&[][..], |f| f.get_ref()).iter().enumerate() {
        let at = format!("events[{i}]");
        parsed.push(parse::parse_one(
            cx,
            ev,
            &at,
            Origin::File(i),
            robots,
            clock,
            steps,
        )?);
    }
    for arg in cli {
        let text = parse::cli_toml(arg).map_err(|what| ScenarioError::Override {
            flag: "event",
            what: format!("{arg:?}: {what}"),
        })?;
        let cli_cx = Cx {
            file: "--event",
            text: &text,
        };
        let raw: CliEvents =
            toml::from_str(&text).map_err(|e| parse::cli_error(arg, cli_cx.toml_error(&e)))?;
        for ev in &raw.events {
            let p = parse::parse_one(&cli_cx, ev, "", Origin::Cli(arg), robots, clock, steps)
                .map_err(|e| parse::cli_error(arg, e))?;
            parsed.push(p);
        }
    }
    build::merged_and_built(cx, parsed, robots, clock)
}

/// The error at `span` of an event from `origin`.
fn error_at(
    cx: &Cx,
    origin: Origin,
    span: Range<usize>,
    field: &str,
    what: String,
) -> ScenarioError {
    match origin {
        Origin::File(i) => cx.at(span, join(&format!("events[{i}]"), field), what),
        Origin::Cli(arg) => ScenarioError::Override {
            flag: "event",
            what: format!("{arg:?}: {field}: {what}"),
        },
    }
}

#[cfg(test)]
mod tests;
