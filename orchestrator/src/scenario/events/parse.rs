//! One event checked on its own: its time as a step, its one target, its fields; and a
//! `--event` argument turned into the TOML of one `[[events]]` table.

use std::fmt::Write as _;
use std::ops::Range;

use toml::Spanned;

use super::{Fields, Origin, Parsed, RawEvent, RawTime, Target};
use crate::scenario::duration::Dur;
use crate::scenario::errors::{Cx, Rule, ScenarioError, join};
use crate::scenario::link::{Clock, check_dur, parse_stale};
use crate::scenario::resolve::Robot;
use crate::scenario::tree::Orphans;

/// Turns an error located in a `--event` argument's generated TOML into the command line's.
pub(super) fn cli_error(arg: &str, e: ScenarioError) -> ScenarioError {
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
pub(super) fn cli_toml(arg: &str) -> Result<String, String> {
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

/// One event checked on its own: its step, its target, its fields.
pub(super) fn parse_one<'a>(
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
