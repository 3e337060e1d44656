//! The checked events merged per step and target, then played in step order against each
//! robot's link, slot and the formation's tree, into one schedule per robot.

use std::collections::BTreeMap;
use std::ops::Range;

use agents::link::LinkModel;
use agents::schedule::{AgentEvent, Change};

use super::{Events, Fields, Origin, Parsed, ResolvedEvent, Target, error_at};
use crate::scenario::errors::{Cx, ScenarioError};
use crate::scenario::link::Clock;
use crate::scenario::net::default_max_delay;
use crate::scenario::output::ResolvedJitter;
use crate::scenario::resolve::Robot;
use crate::scenario::tree::Tree;
use crate::spec::EventInfo;

/// The events of `parsed` merged per step and target ([`merge`]) and compiled ([`build`]).
pub(super) fn merged_and_built(
    cx: &Cx,
    parsed: Vec<Parsed<'_>>,
    robots: &[Robot],
    clock: Clock,
) -> Result<Events, ScenarioError> {
    build(cx, &merge(cx, parsed)?, robots, clock)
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
    follow: Vec<Option<crate::scenario::resolve::Follow>>,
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
