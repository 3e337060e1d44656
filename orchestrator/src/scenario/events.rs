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

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::ops::Range;

use agents::link::{Jitter, LinkModel, Loss, Stale};
use agents::schedule::{AgentEvent, Change};
use serde::{Deserialize, Serialize};
use toml::Spanned;

use super::duration::Dur;
use super::errors::{Cx, Rule, ScenarioError, join};
use super::expr::Num;
use super::link::{Clock, check_dur, parse_stale};
use super::net::default_max_delay;
use super::output::ResolvedJitter;
use super::raw::{RawJitter, RawLoss};
use super::resolve::Robot;
use super::tree::{Orphans, Tree};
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

/// Turns an error located in a `--event` argument's generated TOML into the command line's.
fn cli_error(arg: &str, e: ScenarioError) -> ScenarioError {
    let what = match e {
        ScenarioError::Invalid { field, what, .. } | ScenarioError::Missing { field, what, .. } => {
            format!("{arg:?}: {field}: {what}")
        }
        ScenarioError::Syntax { what, .. } | ScenarioError::Toml { what, .. } => {
            format!("{arg:?}: {what}")
        }
        other => format!("{arg:?}: {other}"),
    };
    ScenarioError::Override {
        flag: "event",
        what,
    }
}

/// A `--event` argument as TOML: `t=20s link=3 outage=true` gives `t = "20s"`, `link = 3`,
/// `outage = true` (a value that is not TOML is taken as a string).
fn cli_toml(arg: &str) -> Result<String, String> {
    let mut text = String::from("[[events]]\n");
    for word in split_words(arg) {
        let Some((key, value)) = word.split_once('=') else {
            return Err(format!(
                "`{word}` is not `key=value`; an event is written like \"t=20s link=3 \
                 outage=true\""
            ));
        };
        let (key, value) = (key.trim(), value.trim());
        let is_toml = toml::from_str::<toml::Table>(&format!("v = {value}")).is_ok();
        let value = if is_toml {
            value.to_owned()
        } else {
            toml::Value::String(value.to_owned()).to_string()
        };
        let _ = writeln!(text, "{key} = {value}");
    }
    Ok(text)
}

/// `arg` split at whitespace outside quotes, braces and brackets.
fn split_words(arg: &str) -> Vec<&str> {
    let (mut words, mut depth, mut quoted, mut start) = (Vec::new(), 0i32, false, None);
    for (i, c) in arg.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '{' | '[' if !quoted => depth += 1,
            '}' | ']' if !quoted => depth -= 1,
            c if c.is_whitespace() && !quoted && depth <= 0 => {
                if let Some(s) = start.take() {
                    words.push(&arg[s..i]);
                }
                continue;
            }
            _ => {}
        }
        start.get_or_insert(i);
    }
    if let Some(s) = start {
        words.push(&arg[s..]);
    }
    words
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
        parsed.push(parse_one(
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
        let text = cli_toml(arg).map_err(|what| ScenarioError::Override {
            flag: "event",
            what: format!("{arg:?}: {what}"),
        })?;
        let cli_cx = Cx {
            file: "--event",
            text: &text,
        };
        let raw: CliEvents =
            toml::from_str(&text).map_err(|e| cli_error(arg, cli_cx.toml_error(&e)))?;
        for ev in &raw.events {
            let p = parse_one(&cli_cx, ev, "", Origin::Cli(arg), robots, clock, steps)
                .map_err(|e| cli_error(arg, e))?;
            parsed.push(p);
        }
    }
    let groups = merge(cx, parsed)?;
    build(cx, &groups, robots, clock)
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

/// One event checked on its own: its step, its target, its fields.
fn parse_one<'a>(
    cx: &Cx,
    ev: &Spanned<RawEvent>,
    at: &str,
    origin: Origin<'a>,
    robots: &[Robot],
    clock: Clock,
    steps: u64,
) -> Result<Parsed<'a>, ScenarioError> {
    let (span, raw) = (ev.span(), ev.get_ref());
    let t = raw.t.as_ref().ok_or_else(|| {
        cx.at(
            span.clone(),
            join(at, "t"),
            "missing; when the event happens",
        )
    })?;
    let step = event_step(cx, t, &join(at, "t"), clock.dt, steps)?;
    let target = target(cx, raw, &span, at, robots)?;
    let sp = |v: Option<Range<usize>>| v;
    let link_spans = [
        ("latency", sp(raw.latency.as_ref().map(Spanned::span))),
        ("jitter", sp(raw.jitter.as_ref().map(Spanned::span))),
        ("loss", sp(raw.loss.as_ref().map(Spanned::span))),
        ("reorder", sp(raw.reorder.as_ref().map(Spanned::span))),
        ("stale", sp(raw.stale.as_ref().map(Spanned::span))),
        ("max_delay", sp(raw.max_delay.as_ref().map(Spanned::span))),
        ("outage", sp(raw.outage.as_ref().map(Spanned::span))),
    ];
    let slot_spans = [
        ("l_d", sp(raw.l_d.as_ref().map(Spanned::span))),
        ("phi_d", sp(raw.phi_d.as_ref().map(Spanned::span))),
        ("parent", sp(raw.parent.as_ref().map(Spanned::span))),
    ];
    let fail_spans = [("orphans", sp(raw.orphans.as_ref().map(Spanned::span)))];
    let present =
        |list: &[(&'static str, Option<Range<usize>>)]| -> Vec<(&'static str, Range<usize>)> {
            list.iter()
                .filter_map(|(n, s)| s.clone().map(|s| (*n, s)))
                .collect()
        };
    let (link, slot, fail) = (
        present(&link_spans),
        present(&slot_spans),
        present(&fail_spans),
    );
    let wrong = match target {
        Target::Link(_) => slot.first().or(fail.first()),
        Target::Slot(_) => link.first().or(fail.first()),
        Target::Fail(_) => link.first().or(slot.first()),
        Target::Path(_) => link.first().or(slot.first()).or(fail.first()),
    };
    if let Some((name, s)) = wrong {
        let what = match *name {
            "orphans" => "a failure's field: give `fail = ID`",
            "l_d" | "phi_d" | "parent" => "a slot field: give `robot = ID`",
            _ => "a link field: give `link = ID`",
        };
        return Err(cx.at(s.clone(), join(at, name), format!("is {what} for it")));
    }
    let path = present(&[("path", sp(raw.path.as_ref().map(Spanned::span)))]);
    let given: Vec<_> = [link, slot, fail, path].concat();
    if given.is_empty() && !matches!(target, Target::Fail(_) | Target::Path(_)) {
        return Err(cx.at(
            span,
            at.to_owned(),
            "sets nothing; an event needs a field to set",
        ));
    }
    if let Some(p) = &raw.parent
        && raw.l_d.is_some() != raw.phi_d.is_some()
    {
        return Err(cx.at(
            p.span(),
            join(at, "parent"),
            "with a new parent, give both l_d and phi_d (the new slot) or neither (the slot is \
             where the robot is at t)",
        ));
    }
    let fields = fields(cx, raw, at, clock)?;
    Ok(Parsed {
        step,
        span,
        target,
        fields,
        given,
        origin,
    })
}

/// `t` as a step of the run: `round(seconds / dt)`, `0 <= step < steps`.
fn event_step(
    cx: &Cx,
    t: &Spanned<RawTime>,
    field: &str,
    dt: f64,
    steps: u64,
) -> Result<u64, ScenarioError> {
    let bad = |what: String| cx.at(t.span(), field, what);
    let exact = match t.get_ref() {
        RawTime::Secs(s) => s / dt,
        RawTime::Text(text) => {
            if !text.trim_end().ends_with(|c: char| c.is_ascii_alphabetic()) {
                return Err(bad(format!(
                    "a time written as a string needs a unit (\"20s\", \"500ms\", \"40000 \
                     steps\"); a bare number is seconds; got {text:?}"
                )));
            }
            Dur::parse(text).map_err(&bad)?.steps(dt)
        }
    };
    let step = exact.round();
    if !(step >= 0.0 && step < steps as f64) {
        return Err(bad(format!(
            "must be within the run, 0 <= t < {} s (steps 0 ..= {} of dt = {dt} s); got step \
             {step}",
            steps as f64 * dt,
            steps - 1
        )));
    }
    Ok(step as u64)
}

/// The event's one target, checked against the robots.
fn target(
    cx: &Cx,
    raw: &RawEvent,
    span: &Range<usize>,
    at: &str,
    robots: &[Robot],
) -> Result<Target, ScenarioError> {
    let named = [
        raw.link
            .as_ref()
            .map(|v| (v, "link", Target::Link as fn(usize) -> Target)),
        raw.robot
            .as_ref()
            .map(|v| (v, "robot", Target::Slot as fn(usize) -> Target)),
        raw.fail
            .as_ref()
            .map(|v| (v, "fail", Target::Fail as fn(usize) -> Target)),
    ];
    let mut named = named.into_iter().flatten();
    if raw.path.is_some() {
        if let Some((other, name, _)) = named.next() {
            return Err(cx.at(
                other.span(),
                join(at, name),
                "an event has one target, and `path` (the leader's) is one already",
            ));
        }
        let leader = robots.iter().position(|r| r.follow.is_none()).unwrap_or(0);
        return Ok(Target::Path(leader));
    }
    let Some((id, name, make)) = named.next() else {
        return Err(cx.at(
            span.clone(),
            at.to_owned(),
            "names no target; give `link = ID` (its link fields), `robot = ID` (its slot or \
             parent), `fail = ID` (a failure) or `path = {...}` (the leader's)",
        ));
    };
    if let Some((second, other, _)) = named.next() {
        return Err(cx.at(
            second.span(),
            join(at, other),
            format!(
                "an event has one target: `link = ID`, `robot = ID` or `fail = ID`; this one \
                 names `{name}` already"
            ),
        ));
    }
    let n = robots.len();
    let v = *id.get_ref();
    let field = join(at, name);
    match usize::try_from(v) {
        Ok(r) if r < n && robots[r].follow.is_some() => Ok(make(r)),
        Ok(r) if r < n => Err(cx.at(
            id.span(),
            field,
            match name {
                "fail" => format!(
                    "robot {r} is the leader, and a run has no rule for who would lead after it; \
                     a follower may fail (1 ..= {})",
                    n - 1
                ),
                _ => format!(
                    "robot {r} is the leader, which has no {name}; a follower is 1 ..= {}",
                    n - 1
                ),
            },
        )),
        _ => Err(cx.at(
            id.span(),
            field,
            format!("robot {v} does not exist; the robots are 0 ..= {}", n - 1),
        )),
    }
}

/// The event's fields, checked and in steps.
fn fields(cx: &Cx, raw: &RawEvent, at: &str, clock: Clock) -> Result<Fields, ScenarioError> {
    let latency = raw
        .latency
        .as_ref()
        .map(|v| check_dur(cx, v, &join(at, "latency")).map(|d| clock.round(d)))
        .transpose()?;
    let jitter = raw
        .jitter
        .as_ref()
        .map(|j| {
            j.get_ref()
                .resolve(cx, &j.span(), &join(at, "jitter"), clock)
        })
        .transpose()?;
    let loss = raw
        .loss
        .as_ref()
        .map(|l| l.get_ref().resolve(cx, &l.span(), &join(at, "loss")))
        .transpose()?;
    let stale = raw
        .stale
        .as_ref()
        .map(|s| parse_stale(s.get_ref()).map_err(|what| cx.at(s.span(), join(at, "stale"), what)))
        .transpose()?;
    let max_delay = raw
        .max_delay
        .as_ref()
        .map(|v| check_dur(cx, v, &join(at, "max_delay")).map(|d| clock.ceil(d)))
        .transpose()?;
    let l_d = raw
        .l_d
        .as_ref()
        .map(|v| cx.num(v, &join(at, "l_d"), Rule::Positive))
        .transpose()?;
    Ok(Fields {
        latency,
        jitter,
        loss,
        reorder: raw.reorder.as_ref().map(|v| *v.get_ref()),
        stale,
        max_delay,
        outage: raw.outage.as_ref().map(|v| *v.get_ref()),
        l_d,
        phi_d: raw.phi_d.as_ref().map(|v| v.get_ref().0),
        parent: raw.parent.as_ref().map(|v| *v.get_ref()),
        path: raw
            .path
            .as_ref()
            .map(|p| p.get_ref().resolve(cx, &p.span(), &join(at, "path"), None))
            .transpose()?,
        orphans: raw
            .orphans
            .as_ref()
            .map(|o| {
                Orphans::parse(o.get_ref())
                    .map_err(|what| cx.at(o.span(), join(at, "orphans"), what))
            })
            .transpose()?,
    })
}

/// The fields an event group sets, where each was given, and its first event (origin, span).
type Group<'a> = (
    Fields,
    Vec<(&'static str, Origin<'a>)>,
    Option<(Origin<'a>, Range<usize>)>,
);

/// The events of one step and target, merged.
struct Merged<'a> {
    step: u64,
    target: Target,
    fields: Fields,
    /// Where its first event was written, for the errors found in step order.
    origin: Origin<'a>,
    span: Range<usize>,
}

/// Events merged per step and target, in `(step, target)` order; a field set twice at one step
/// is an error at the second.
fn merge<'a>(cx: &Cx, mut parsed: Vec<Parsed<'a>>) -> Result<Vec<Merged<'a>>, ScenarioError> {
    parsed.sort_by_key(|p| p.step);
    let mut groups: BTreeMap<(u64, Target), Group<'a>> = BTreeMap::new();
    for p in parsed {
        let (into, seen, first) = groups.entry((p.step, p.target)).or_default();
        first.get_or_insert_with(|| (p.origin, p.span.clone()));
        for (name, span) in &p.given {
            if let Some((_, first)) = seen.iter().find(|(n, _)| n == name) {
                let first = match first {
                    Origin::File(i) => format!("events[{i}]"),
                    Origin::Cli(arg) => format!("--event {arg:?}"),
                };
                return Err(error_at(
                    cx,
                    p.origin,
                    span.clone(),
                    name,
                    format!(
                        "is set twice at step {}: {first} sets it at the same step already",
                        p.step
                    ),
                ));
            }
            seen.push((name, p.origin));
        }
        lay_over(into, &p.fields);
    }
    Ok(groups
        .into_iter()
        .map(|((step, target), (fields, _, first))| {
            let (origin, span) = first.expect("a group has an event");
            Merged {
                step,
                target,
                fields,
                origin,
                span,
            }
        })
        .collect())
}

/// `b`'s given fields laid over `a` (they never overlap after [`merge`]'s check).
fn lay_over(a: &mut Fields, b: &Fields) {
    macro_rules! or {
        ($($f:ident),*) => { $( a.$f = b.$f.or(a.$f); )* };
    }
    or!(
        latency, jitter, loss, reorder, stale, max_delay, outage, l_d, phi_d, parent, orphans
    );
    if b.path.is_some() {
        a.path.clone_from(&b.path);
    }
}

/// Every robot's link, stale policy, slot and parent as the events so far have left them.
struct Now {
    follow: Vec<Option<super::resolve::Follow>>,
    /// The slot was taken at run time (a re-parenting without l_d and phi_d): at that step.
    slot_at_run_time: Vec<Option<u64>>,
    tree: Tree,
}

/// Every robot's current link, stale policy, slot and parent, advanced event by event.
fn build(
    cx: &Cx,
    groups: &[Merged],
    robots: &[Robot],
    clock: Clock,
) -> Result<Events, ScenarioError> {
    let follow: Vec<_> = robots.iter().map(|r| r.follow).collect();
    let mut now = Now {
        tree: Tree::new(follow.iter().map(|f| f.map(|f| f.parent)).collect()),
        slot_at_run_time: vec![None; robots.len()],
        follow,
    };
    let mut out = Events {
        schedules: vec![Vec::new(); robots.len()],
        ..Events::default()
    };
    for g in groups {
        let (step, r) = (g.step, g.target.robot());
        let at = |field: &str, what: String| error_at(cx, g.origin, g.span.clone(), field, what);
        let name = match g.target {
            Target::Link(_) => "link",
            Target::Slot(_) => "robot",
            Target::Fail(_) => "fail",
            Target::Path(_) => "path",
        };
        now.tree.alive(r, step).map_err(|e| at(name, e))?;
        let mut res = ResolvedEvent {
            t: format!("{step} steps"),
            ..ResolvedEvent::default()
        };
        match g.target {
            Target::Link(_) => link_event(cx, g, &mut now, &mut out, &mut res, clock)?,
            Target::Slot(_) => {
                slot_event(g, &mut now, &mut out, &mut res).map_err(|(f, e)| at(f, e))?;
            }
            Target::Fail(_) => {
                fail_event(g, &mut now, &mut out, &mut res).map_err(|e| at(name, e))?;
            }
            Target::Path(_) => {
                let path = g.fields.path.clone().expect("a path target has its path");
                out.paths.push((step, path.clone()));
                res.path = Some(path);
            }
        }
        out.infos.push(EventInfo {
            step,
            t: step as f64 * clock.dt,
            robot: r as u32,
            what: what(&res),
        });
        out.resolved.push(res);
    }
    Ok(out)
}

/// A link event: the follower's link model, stale policy and outage.
fn link_event(
    cx: &Cx,
    g: &Merged,
    now: &mut Now,
    out: &mut Events,
    res: &mut ResolvedEvent,
    clock: Clock,
) -> Result<(), ScenarioError> {
    let (step, r, f) = (g.step, g.target.robot(), &g.fields);
    let cur = now.follow[r].as_mut().expect("targets are followers");
    let mut push = |change| out.schedules[r].push(AgentEvent { step, change });
    res.link = Some(r as u32);
    let sets_model = f.latency.is_some()
        || f.jitter.is_some()
        || f.loss.is_some()
        || f.reorder.is_some()
        || f.max_delay.is_some();
    if sets_model {
        let link = new_link(cx, &cur.link, f, r, step, clock)?;
        cur.link = link;
        push(Change::Link(link));
        res.latency = f.latency.map(|d| format!("{d} steps"));
        res.jitter = f.jitter.map(ResolvedJitter::new);
        res.loss = f.loss;
        res.reorder = f.reorder;
        res.max_delay = Some(format!("{} steps", link.max_delay));
    }
    if let Some(s) = f.stale {
        cur.stale = s;
        push(Change::Stale(s));
        res.stale = Some(s);
    }
    if let Some(o) = f.outage {
        push(Change::Outage(o));
        res.outage = Some(o);
    }
    Ok(())
}

/// A slot event: the follower's slot, and its parent (re-parenting). The error names its field.
fn slot_event(
    g: &Merged,
    now: &mut Now,
    out: &mut Events,
    res: &mut ResolvedEvent,
) -> Result<(), (&'static str, String)> {
    let (step, r, f) = (g.step, g.target.robot(), &g.fields);
    res.robot = Some(r as u32);
    res.l_d = f.l_d;
    res.phi_d = f.phi_d;
    let both = f.l_d.zip(f.phi_d);
    if let Some(p) = f.parent {
        let p = now.tree.reparent(r, p, step).map_err(|e| ("parent", e))?;
        res.parent = Some(p as u32);
        if let (Some(cur), Some((l_d, phi_d))) = (now.follow[r].as_mut(), both) {
            (cur.l_d, cur.phi_d) = (l_d, phi_d);
        }
        now.slot_at_run_time[r] = both.is_none().then_some(step);
        let change = Change::Parent {
            parent: p as u32,
            slot: both,
        };
        out.schedules[r].push(AgentEvent { step, change });
        return Ok(());
    }
    if let (Some(k), None) = (now.slot_at_run_time[r], both) {
        let field = if f.l_d.is_some() { "l_d" } else { "phi_d" };
        return Err((
            field,
            format!(
                "robot {r}'s slot is where it was at step {k} (a new parent without l_d and \
                 phi_d), known only when the run is there; give both l_d and phi_d"
            ),
        ));
    }
    let cur = now.follow[r].as_mut().expect("targets are followers");
    cur.l_d = f.l_d.unwrap_or(cur.l_d);
    cur.phi_d = f.phi_d.unwrap_or(cur.phi_d);
    now.slot_at_run_time[r] = None;
    let change = Change::Slot {
        l_d: cur.l_d,
        phi_d: cur.phi_d,
    };
    out.schedules[r].push(AgentEvent { step, change });
    Ok(())
}

/// A failure: the robot's controller stops, and its followers follow `orphans`.
fn fail_event(
    g: &Merged,
    now: &mut Now,
    out: &mut Events,
    res: &mut ResolvedEvent,
) -> Result<(), String> {
    let (step, r) = (g.step, g.target.robot());
    let orphans = g.fields.orphans.unwrap_or_default();
    let (children, gp) = now.tree.fail(r, step, orphans)?;
    res.fail = Some(r as u32);
    res.orphans = Some(orphans);
    out.schedules[r].push(AgentEvent {
        step,
        change: Change::Fail,
    });
    for c in children {
        now.slot_at_run_time[c] = Some(step);
        let change = Change::Parent {
            parent: gp as u32,
            slot: None,
        };
        out.schedules[c].push(AgentEvent { step, change });
    }
    Ok(())
}

/// The link after an event that sets some of its model's fields: `max_delay` as given (at least
/// the latency), recomputed when the latency or the jitter changes, else kept.
fn new_link(
    cx: &Cx,
    old: &LinkModel,
    f: &Fields,
    robot: usize,
    step: u64,
    clock: Clock,
) -> Result<LinkModel, ScenarioError> {
    let delay = f.latency.unwrap_or(old.delay);
    let jitter = f.jitter.unwrap_or(old.jitter);
    let max_delay = match f.max_delay {
        Some(m) if m >= delay => m,
        Some(m) => {
            return Err(cx.missing(
                "events",
                format!(
                    "robot {robot}'s link at step {step}: max_delay ({m} steps) must be at least \
                     the latency ({delay} steps)"
                ),
            ));
        }
        None if f.latency.is_some() || f.jitter.is_some() => {
            default_max_delay(delay, jitter, clock.limit)
        }
        None => old.max_delay,
    };
    Ok(LinkModel {
        delay,
        jitter,
        loss: f.loss.unwrap_or(old.loss),
        reorder: f.reorder.unwrap_or(old.reorder),
        max_delay,
    })
}

/// An event in the command line's syntax, target first: `link=3 outage=true`.
fn what(res: &ResolvedEvent) -> String {
    const ORDER: [&str; 15] = [
        "link",
        "robot",
        "fail",
        "orphans",
        "parent",
        "path",
        "latency",
        "jitter",
        "loss",
        "reorder",
        "stale",
        "max_delay",
        "outage",
        "l_d",
        "phi_d",
    ];
    let table = toml::Table::try_from(res).expect("a resolved event serialises");
    ORDER
        .iter()
        .filter_map(|k| table.get(*k).map(|v| format!("{k}={v}")))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use agents::link::{LinkModel, Loss};
    use agents::schedule::{AgentEvent, Change};

    use crate::scenario::test_util::*;
    use crate::scenario::{Overrides, load_str};

    /// A leader and two followers, 10 s of dt = 0.01 s, with `events` appended.
    fn with_events(events: &str) -> String {
        format!(
            "duration = 10\ndt = 0.01\n{}",
            two_followers("", "", events)
        )
    }

    fn cli(text: &str, events: &[&str]) -> Result<crate::scenario::Loaded, String> {
        let ov = Overrides {
            events: events.iter().map(|s| (*s).to_owned()).collect(),
            ..Overrides::default()
        };
        load_str(LABEL, text, &ov).map_err(|e| e.to_string())
    }

    #[test]
    fn events_compile_into_each_robots_schedule_at_whole_steps() {
        let text = with_events(
            "[[events]]\nt = 2\nlink = 1\noutage = true\n\
             [[events]]\nt = \"2.5s\"\nlink = 1\noutage = false\n\
             [[events]]\nt = \"30 steps\"\nlink = 2\nlatency = \"40ms\"\nloss = { kind = \"bernoulli\", p = 0.5 }\n\
             [[events]]\nt = \"5004ms\"\nrobot = 2\nl_d = 20\n",
        );
        let spec = load(&text).unwrap().spec;
        let out = |step, on| AgentEvent {
            step,
            change: Change::Outage(on),
        };
        assert_eq!(spec.agents[1].events, vec![out(200, true), out(250, false)]);
        let link = LinkModel {
            delay: 4,
            loss: Loss::Bernoulli { p: 0.5 },
            max_delay: 4,
            ..LinkModel::default()
        };
        assert_eq!(
            spec.agents[2].events,
            vec![
                AgentEvent {
                    step: 30,
                    change: Change::Link(link)
                },
                AgentEvent {
                    step: 500,
                    change: Change::Slot {
                        l_d: 20.0,
                        phi_d: 2.0
                    }
                },
            ]
        );
        assert!(spec.agents[0].events.is_empty());
        let steps: Vec<_> = spec.events.iter().map(|e| (e.step, e.robot)).collect();
        assert_eq!(steps, [(30, 2), (200, 1), (250, 1), (500, 2)]);
        assert_eq!(spec.events[1].what, "link=1 outage=true");
        assert_eq!(spec.events[3].what, "robot=2 l_d=20.0");
        assert_eq!(spec.events[3].t, 5.0);
        for a in &spec.agents {
            agents::Agent::new(a).unwrap();
        }
    }

    #[test]
    fn the_resolved_file_holds_the_events_in_steps_and_loads_back_bit_for_bit() {
        let text = with_events(
            "[[events]]\nt = \"1.234s\"\nlink = 2\njitter = { kind = \"normal\", std = \"10ms\" }\n\
             [[events]]\nt = \"1.234s\"\nlink = 2\nstale = \"predict\"\n\
             [[events]]\nt = 3\nrobot = 1\nphi_d = \"pi/3\"\n",
        );
        let ov = Overrides {
            events: vec!["t=4s link=1 outage=true latency=20ms".into()],
            ..Overrides::default()
        };
        let loaded = load_str(LABEL, &text, &ov).unwrap();
        let toml = &loaded.resolved_toml;
        assert!(
            toml.contains("[[events]]\nt = \"123 steps\"\nlink = 2\n"),
            "{toml}"
        );
        assert!(toml.contains("t = \"400 steps\"\nlink = 1\n"), "{toml}");
        // The two events of step 123 on link 2 are one in the resolved file.
        assert_eq!(toml.matches("[[events]]").count(), 3, "{toml}");
        let back = load(toml).unwrap_or_else(|e| panic!("{e}\n{toml}"));
        assert_same_bits(&loaded.spec, &back.spec);
        assert_eq!(back.resolved_toml, *toml);
        assert_eq!(loaded.spec.events.len(), 3);
    }

    #[test]
    fn a_bad_event_is_refused_at_its_field() {
        let ev = |body: &str| with_events(&format!("[[events]]\n{body}\n"));
        assert_error(
            &ev("t = 1\nlink = 7\noutage = true"),
            16,
            "events[0].link",
            "robot 7 does not exist; the robots are 0 ..= 2",
        );
        assert_error(
            &ev("t = 1\nlink = 0\noutage = true"),
            16,
            "events[0].link",
            "robot 0 is the leader",
        );
        assert_error(
            &ev("t = 10\nlink = 1\noutage = true"),
            15,
            "events[0].t",
            "must be within the run, 0 <= t < 10 s",
        );
        assert_error(
            &ev("t = -1\nlink = 1\noutage = true"),
            15,
            "events[0].t",
            "must be within the run",
        );
        assert_error(
            &ev("t = \"2\"\nlink = 1\noutage = true"),
            15,
            "events[0].t",
            "needs a unit",
        );
        assert_error(
            &ev("t = 1\nrobot = 1\noutage = true"),
            17,
            "events[0].outage",
            "is a link field",
        );
        assert_error(
            &ev("t = 1\nlink = 1\nl_d = 5"),
            17,
            "events[0].l_d",
            "is a slot field",
        );
        assert_error(
            &ev("t = 1\nrobot = 1\nl_d = -5"),
            17,
            "events[0].l_d",
            "must be positive",
        );
        assert_error(&ev("link = 1\noutage = true"), 14, "events[0].t", "missing");
        assert_error(
            &ev("t = 1\noutage = true"),
            14,
            "events[0]",
            "names no target",
        );
        assert_error(&ev("t = 1\nlink = 1"), 14, "events[0]", "sets nothing");
        assert_error(
            &ev("t = 1\nlink = 1\nlatency = -3"),
            17,
            "events[0].latency",
            "zero or positive",
        );
        // The same thing twice at one step (1 s and 1.004 s round to step 100).
        let twice =
            ev("t = 1\nlink = 2\noutage = true\n[[events]]\nt = 1.004\nlink = 2\noutage = false");
        assert_error(
            &twice,
            21,
            "events[1].outage",
            "is set twice at step 100: events[0] sets it",
        );
        // Two different things at one step are fine.
        load(&ev(
            "t = 1\nlink = 2\noutage = true\n[[events]]\nt = 1\nlink = 2\nstale = \"predict\"",
        ))
        .unwrap();
    }

    #[test]
    fn a_bad_command_line_event_names_the_option_and_the_argument() {
        let text = with_events("[[events]]\nt = 1\nlink = 2\noutage = true\n");
        let e = cli(&text, &["t=1s link=9 outage=true"]).unwrap_err();
        assert_eq!(
            e,
            "command line: --event: \"t=1s link=9 outage=true\": link: robot 9 does not exist; \
             the robots are 0 ..= 2"
        );
        let e = cli(&text, &["t=1s link=2 outage=false"]).unwrap_err();
        assert!(e.starts_with("command line: --event: \"t=1s link=2 outage=false\": outage: is set twice at step 100: events[0]"), "{e}");
        let e = cli(&text, &["t=1s link=2 speed=3"]).unwrap_err();
        assert!(
            e.starts_with("command line: --event: \"t=1s link=2 speed=3\": ")
                && e.contains("speed"),
            "{e}"
        );
        let e = cli(&text, &["t=1s link=2 outage"]).unwrap_err();
        assert!(e.contains("`outage` is not `key=value`"), "{e}");
        let ok = cli(
            &text,
            &["t=2s link=1 loss={ kind = \"bernoulli\", p = 0.25 }"],
        )
        .unwrap();
        assert_eq!(
            ok.spec.agents[1].events[0].change,
            Change::Link(LinkModel {
                loss: Loss::Bernoulli { p: 0.25 },
                ..LinkModel::default()
            })
        );
    }
}
