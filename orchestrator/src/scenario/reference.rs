//! The scenario reference: one row per field of the format (its unit, default and what is
//! allowed), rendered as `docs/scenario.md` by [`markdown`]. The numeric bounds are the
//! validation's own [`Rule`]s and the names its own lists (`names`, `link`); the tests below load
//! a scenario for every row and check that validation refuses what the row says it refuses, and
//! that every default the row states is the one the resolved scenario holds, so the page cannot
//! drift from the code. A field the resolved scenario holds but no row lists fails them too.

use super::errors::Rule;
use super::link::LOSS_KINDS;
use super::names::{JITTER_KINDS, LEVELS, SCHEMES, STALE, allowed};
use std::fmt::Write as _;

/// What a field accepts.
#[derive(Clone, Copy)]
pub(super) enum Allowed {
    /// A number checked with this rule, and (text) any further condition.
    Num(Rule, &'static str),
    /// One of the names of a list the parser reads.
    Names(fn() -> String),
    /// Anything else, said in words.
    Text(&'static str),
}

/// One field of the format.
pub(super) struct Field {
    /// The table: `""` (top level), `"leader.path"`, `"followers"` (each `[[followers]]`).
    pub(super) table: &'static str,
    /// The key within it.
    pub(super) name: &'static str,
    /// The `kind`s of a tagged table that take the field (`""`: every kind, or not tagged).
    pub(super) kinds: &'static str,
    /// Unit, `""` for none.
    pub(super) unit: &'static str,
    /// The default, as TOML where it is a value, or in words (`*required*`).
    pub(super) default: &'static str,
    pub(super) allowed: Allowed,
    /// What it means.
    pub(super) doc: &'static str,
}

const POS: Allowed = Allowed::Num(Rule::Positive, "");
const NONNEG: Allowed = Allowed::Num(Rule::NonNegative, "");
const PROB: Allowed = Allowed::Num(Rule::Probability, "");
const ANY: Allowed = Allowed::Text("any finite number");
const DUR: Allowed = Allowed::Text("a duration, zero or positive");

/// Shorthand for a row.
const fn f(
    table: &'static str,
    name: &'static str,
    kinds: &'static str,
    unit: &'static str,
    default: &'static str,
    allowed: Allowed,
    doc: &'static str,
) -> Field {
    Field {
        table,
        name,
        kinds,
        unit,
        default,
        allowed,
        doc,
    }
}

/// Every field, table by table, in the order of the page.
#[rustfmt::skip]
pub(super) const FIELDS: &[Field] = &[
    f("", "name", "", "", "the file stem", Allowed::Text("1 to 200 bytes; not `.` or `..`; no `/`, `\\` or control characters"), "Names the scenario in reports and the default run folder `runs/<name>`."),
    f("", "description", "", "", "none", Allowed::Text("any string"), "One line saying what the scenario shows."),
    f("", "duration", "", "s", "100", Allowed::Num(Rule::Positive, "; 1 to 2^53 steps"), "Simulated time; the run has `round(duration / dt)` steps. `--duration` overrides it."),
    f("", "dt", "", "s", "0.0005", POS, "Integration and control step. `--dt` overrides it."),
    f("", "level", "", "", "\"dynamic\"", Allowed::Names(|| allowed(LEVELS)), "Motion model: unicycle kinematics, or the dynamic model with wheel torques. `--level` overrides it."),
    f("", "scheme", "", "", "\"unified\"", Allowed::Names(|| allowed(SCHEMES)), "Law of every follower that does not choose its own. `--scheme` overrides every follower's."),
    f("", "seed", "", "", "0", Allowed::Text("an integer >= 0"), "Seed of every random draw (the link models), keyed by (seed, link, step). `--seed` overrides it."),

    f("leader", "pose", "", "[px, px, rad]", "the path at t = 0", Allowed::Text("three numbers"), "Initial pose `[x, y, theta]` of robot 0."),
    f("leader", "mass", "", "kg", "`robot.mass`", POS, "True mass m."),
    f("leader", "inertia", "", "kg px^2", "`robot.inertia`", POS, "True inertia I."),
    f("leader", "mass_estimate", "", "kg", "`f_0 * mass`", POS, "Initial mass estimate m^0 of the adaptive loop (`f_i`: `robot.estimate_factors`)."),
    f("leader", "inertia_estimate", "", "kg px^2", "`f_0 * inertia`", POS, "Initial inertia estimate I^0."),

    f("leader.path", "kind", "", "", "\"line\"", Allowed::Text("line, circle, figure-eight, polyline"), "Shape of the reference path; each kind takes only its own fields."),
    f("leader.path", "x0", "line, circle", "px", "the leader's pose (0)", ANY, "Start x."),
    f("leader.path", "y0", "line, circle", "px", "the leader's pose (0)", ANY, "Start y."),
    f("leader.path", "theta0", "line, circle", "rad", "the leader's pose (0)", ANY, "Start heading."),
    f("leader.path", "v", "line, circle, polyline", "px/s", "5", POS, "Reference speed v_R."),
    f("leader.path", "w", "circle", "rad/s", "*required*", Allowed::Text("non-zero"), "Turn rate w_R; the radius is v/w, a left turn for w > 0."),
    f("leader.path", "cx", "figure-eight", "px", "the leader's pose (0)", ANY, "Centre x; the path passes the centre at t = 0 heading pi/4."),
    f("leader.path", "cy", "figure-eight", "px", "the leader's pose (0)", ANY, "Centre y."),
    f("leader.path", "a", "figure-eight", "px", "*required*", POS, "Half width: `x = cx + a sin(W t)`, `y = cy + (a/2) sin(2 W t)`."),
    f("leader.path", "period", "figure-eight", "s", "*required*", POS, "Time for one figure, `W = 2 pi / period`."),
    f("leader.path", "points", "polyline", "[[px, px], ...]", "*required*", Allowed::Text("at least two, each distinct from the one before"), "Waypoints; straight on after the last."),
    f("leader.path", "corner_radius", "polyline", "px", "0", NONNEG, "Radius of the arcs that round the corners (shrunk where a segment is too short)."),

    f("followers", "parent", "", "", "*required*", Allowed::Text("0 (the leader) or another follower's id; no cycles"), "The robot it follows. The k-th `[[followers]]` entry (from 1) is robot k; parents may come later in the file."),
    f("followers", "l_d", "", "px", "the distance at the start (needs `pose`)", POS, "Desired separation l_d."),
    f("followers", "phi_d", "", "rad", "the bearing at the start (needs `pose`)", ANY, "Desired bearing, counter-clockwise from the parent's heading (pi/2: to its left, pi: behind)."),
    f("followers", "pose", "", "[px, px, rad]", "in the slot, with the parent's heading", Allowed::Text("three numbers"), "Initial pose `[x, y, theta]`."),
    f("followers", "scheme", "", "", "the top-level `scheme`", Allowed::Names(|| allowed(SCHEMES)), "This follower's law."),
    f("followers", "mass", "", "kg", "`robot.mass`", POS, "True mass m."),
    f("followers", "inertia", "", "kg px^2", "`robot.inertia`", POS, "True inertia I."),
    f("followers", "mass_estimate", "", "kg", "`f_i * mass`", POS, "Initial mass estimate m^0."),
    f("followers", "inertia_estimate", "", "kg px^2", "`f_i * inertia`", POS, "Initial inertia estimate I^0."),
    f("followers", "link", "", "", "`[network]`", Allowed::Text("the fields of `[network]`"), "This follower's link from its parent; each field given replaces the one of `[network]`."),

    f("formation", "kind", "", "", "*required*", Allowed::Text("chain, star, tree"), "`chain`: robot i follows i - 1; `star`: every follower follows the leader; `tree`: i follows (i - 1) / branching."),
    f("formation", "branching", "tree", "", "2", Allowed::Text("an integer >= 1"), "Children per robot; child j takes `phi_d[j % len]`."),
    f("formation", "followers", "", "", "*required* unless `--followers`", Allowed::Text("1 ..= 999999"), "Number of followers; `--followers` replaces it. What bounds a run in practice is the machine: its memory and disk are estimated before anything starts."),
    f("formation", "l_d", "", "px", "*required*", POS, "Desired separation of every follower."),
    f("formation", "phi_d", "", "rad", "*required*", Allowed::Text("a number or a list, cycled over the followers"), "Desired bearing."),
    f("formation", "offset", "", "[px, px, rad]", "[0, 0, 0]", Allowed::Text("three numbers"), "Start offset `(s dx, dy, s dtheta)` from the slot, s = +1 for odd and -1 for even robots."),

    f("robot", "mass", "", "kg", "10", POS, "True mass m of every robot."),
    f("robot", "inertia", "", "kg px^2", "2000", POS, "True inertia I about the vertical axis."),
    f("robot", "wheel_radius", "", "px", "5", POS, "Wheel radius R."),
    f("robot", "half_track", "", "px", "20", POS, "Half the track width L (axle centre to wheel)."),
    f("robot", "estimate_factors", "", "", "[1.5, 0.5]", Allowed::Text("a list of at least one positive number"), "Robot i starts its adaptive loop with `m^0 = f_i m`, `I^0 = f_i I`, `f_i = estimate_factors[i % len]`."),

    f("saturation", "v_max", "", "px/s", "none (unbounded)", POS, "Bound on every commanded linear velocity, `abs(v_d) <= v_max`."),
    f("saturation", "w_max", "", "rad/s", "none (unbounded)", POS, "Bound on every commanded angular velocity."),

    f("network", "latency", "", "duration", "0", DUR, "Fixed delay of every follower's link, in whole steps: `round(latency / dt)`. `--latency` overrides it."),
    f("network", "reorder", "", "", "false", Allowed::Text("true, false"), "Let a message overtake an earlier one (false: a late message holds back those after it). `--reorder` sets it."),
    f("network", "stale", "", "", "\"hold\"", Allowed::Names(|| allowed(STALE)), "Without fresh data: use the last state as it is (`hold`) or dead-reckon it over its age (`predict`). `--stale` overrides it."),
    f("network", "max_delay", "", "duration", "`ceil(latency + J)`: J = 0, `max`, `6 std` or the pareto 99.9 % quantile", Allowed::Text("a duration >= latency"), "Cap on any message's delay, rounded up to whole steps; sizes each follower's receive buffer."),
    f("network.jitter", "kind", "", "", "*required* (no `jitter` table: none)", Allowed::Names(|| allowed(JITTER_KINDS)), "Distribution of the random extra delay added to the latency (the total truncated at zero). `--jitter`, `--jitter-dist` override it."),
    f("network.jitter", "max", "uniform", "duration", "*required*", DUR, "Uniform on `[0, max]`."),
    f("network.jitter", "std", "normal", "duration", "*required*", DUR, "Standard deviation (mean 0)."),
    f("network.jitter", "scale", "pareto", "duration", "*required*", DUR, "Lomax scale: `scale ((1-u)^(-1/shape) - 1)`, mean `scale / (shape - 1)`."),
    f("network.jitter", "shape", "pareto", "", "2.5", POS, "Tail index (> 1 for a finite mean, > 2 for a finite variance)."),
    f("network.loss", "kind", "", "", "*required* (no `loss` table: none)", Allowed::Names(|| allowed(LOSS_KINDS)), "Which messages are lost. `--loss` overrides it with Bernoulli loss."),
    f("network.loss", "p", "bernoulli", "", "*required*", PROB, "Probability that a message is lost, independently of the others."),
    f("network.loss", "p_gb", "gilbert-elliott", "", "*required*", PROB, "P(good -> bad) per message; stationary P(bad) = p_gb / (p_gb + p_bg)."),
    f("network.loss", "p_bg", "gilbert-elliott", "", "*required*", PROB, "P(bad -> good) per message; mean bad sojourn 1 / p_bg messages."),
    f("network.loss", "loss_good", "gilbert-elliott", "", "0", PROB, "Loss probability in the good state."),
    f("network.loss", "loss_bad", "gilbert-elliott", "", "1", PROB, "Loss probability in the bad state."),

    f("metrics", "settle_l_frac", "", "fraction of l_d", "0.01", POS, "Settled while `abs(l - l_d) < settle_l_frac l_d` ..."),
    f("metrics", "settle_phi", "", "rad", "0.01", POS, "... and `abs(phi - phi_d) < settle_phi`, from then to the end."),
    f("metrics", "band_l_frac", "", "fraction of l_d", "0.1", POS, "The formation band (`within_band`, `time_in_band`): separation ..."),
    f("metrics", "band_phi", "", "rad", "0.1", POS, "... and bearing."),

    f("gains.leader", "k1", "", "1/s", "0.5", NONNEG, "Kanayama along-track gain: `v_L = v_R cos(theta_Le) + k1 x_Le`."),
    f("gains.leader", "k2", "", "1/px^2", "0.0025", NONNEG, "Cross-track gain: `w_L = w_R + k2 v_R y_Le + k3 v_R sin(theta_Le)`."),
    f("gains.leader", "k3", "", "1/px", "0.1", NONNEG, "Heading gain."),
    f("gains.case1", "k1", "", "1/s", "0.05", NONNEG, "Turning case, eq 12 (paper and corrected schemes)."),
    f("gains.case1", "k2", "", "1/s", "0.5", NONNEG, "Turning case, eq 12."),
    f("gains.case1", "k3", "", "1/s", "1", NONNEG, "Turning case, eq 12."),
    f("gains.paper", "c1", "", "px/s", "5", NONNEG, "Eq 14 as printed, regularised (paper scheme)."),
    f("gains.paper", "c2", "", "1/s", "1", NONNEG, "Eq 14."),
    f("gains.paper", "c3", "", "1/s", "5", NONNEG, "Eq 14 (c3 >= c1 is needed for V' <= 0)."),
    f("gains.paper", "rho", "", "px", "1", POS, "tanh scale."),
    f("gains.paper", "eps", "", "", "0.05", POS, "Regularisation of zeta."),
    f("gains.c2", "c1", "", "px/s", "20", NONNEG, "Law C2 (corrected scheme, straight case)."),
    f("gains.c2", "c2", "", "1/px", "0.8", NONNEG, "Law C2."),
    f("gains.c2", "c3", "", "1/s", "2", NONNEG, "Law C2."),
    f("gains.c2", "rho", "", "px", "20", POS, "tanh scale."),
    f("gains.unified", "c1", "", "1/s", "1", NONNEG, "Law U (unified scheme)."),
    f("gains.unified", "c2", "", "1/px^2", "0.04", NONNEG, "Law U."),
    f("gains.unified", "c3", "", "1/s", "2", NONNEG, "Law U."),
    f("gains.unified", "rho", "", "px", "20", POS, "Pseudo-Huber scale."),
    f("gains.unified", "v_rmin", "", "px/s", "0.5", POS, "Below this slot speed beta is held."),
    f("gains.unified", "use_dbeta", "", "", "false", Allowed::Text("true, false"), "Add beta' to w_r (needs the parent's acceleration: one numerical derivative per robot down a chain)."),
    f("gains.switching", "w_hi", "", "rad/s", "0.02", Allowed::Num(Rule::Positive, "; >= w_lo"), "Enter the turning case above this abs(w_L)."),
    f("gains.switching", "w_lo", "", "rad/s", "0.01", POS, "Leave it below this abs(w_L)."),
    f("gains.switching", "dw_max", "", "rad/s^2", "0.005", POS, "Steady-turn bound on abs(a_wL)."),
    f("gains.switching", "t_dwell", "", "s", "2", NONNEG, "How long the entry condition must hold."),
    f("gains.switching", "t_b", "", "s", "1", POS, "Time constant of the bumpless transfer."),
    f("gains.mrac", "t_v", "", "1/s", "10", POS, "Reference model bandwidth T_v of the adaptive torque loop."),
    f("gains.mrac", "t_w", "", "1/s", "10", POS, "Reference model bandwidth T_w."),
    f("gains.mrac", "tau_f", "", "s", "0.05", POS, "Derivative filter time constant (also at the kinematic level)."),
    f("gains.mrac", "gamma1", "", "", "0.5", NONNEG, "Adaptation gain of m^."),
    f("gains.mrac", "gamma2", "", "", "5", NONNEG, "Adaptation gain of k_l."),
    f("gains.mrac", "gamma3", "", "", "2000", NONNEG, "Adaptation gain of I^."),
    f("gains.mrac", "gamma4", "", "", "20000", NONNEG, "Adaptation gain of k_a."),
    f("gains.mrac", "proj_lo", "", "", "0.1", Allowed::Num(Rule::Positive, "; <= 1"), "Projection floor, a fraction of each parameter's initial value."),
    f("gains.mrac", "proj_hi", "", "", "10", Allowed::Num(Rule::Positive, "; >= 1"), "Projection ceiling, a multiple of each parameter's initial value."),
];

impl Rule {
    /// The condition in words, as the page shows it.
    fn words(self) -> &'static str {
        match self {
            Rule::Positive => "positive",
            Rule::NonNegative => "zero or positive",
            Rule::Probability => "in [0, 1]",
        }
    }
}

impl Allowed {
    fn words(self) -> String {
        match self {
            Allowed::Num(rule, more) => format!("{}{more}", rule.words()),
            Allowed::Names(names) => names(),
            Allowed::Text(t) => t.to_owned(),
        }
    }
}

const INTRO: &str = "\
# Scenario reference

<!-- Generated by `cargo run -- __gen-docs docs` from orchestrator/src/scenario/reference.rs;
     do not edit by hand. -->

A scenario is a TOML file (or a shipped name: `formation scenarios`). Every table rejects
unknown fields; every field but those marked *required* has a default. `formation run` writes
the scenario with every default filled in to the run folder's `scenario.toml`, which repeats the
run bit for bit. Bad input is refused before anything starts, with `file:line:col: field: what is
allowed` and exit code 2 (`followers[k]` counts from 0, so `followers[1]` is robot 2).

**Numbers.** Any number may be a string holding an expression: numbers, `pi`, `sqrt(..)`,
`+ - * /` and parentheses (`\"3*pi/4\"`, `\"300*sqrt(2)\"`). Every number must be finite.

**Durations** (latency, jitter, `max_delay`) are a bare number of milliseconds or a string with a
unit: `\"20ms\"`, `\"0.02 s\"`, `\"40 steps\"`. A link runs in whole steps of `dt`.

Exactly one of `[[followers]]` and `[formation]` is required (`followers = []` for a leader
alone). A tagged table (`leader.path`, `network.jitter`, `network.loss`) takes only the fields of
its `kind`. Gains default to control-laws.md section 12.
";

/// The heading of a table's section.
fn heading(table: &str) -> String {
    match table {
        "" => "Top level".to_owned(),
        "followers" => "`[[followers]]` (robot 1, 2, ... in file order)".to_owned(),
        t => format!("`[{t}]`"),
    }
}

/// The fields of an `[[events]]` table: `(name, unit, what is allowed, meaning)`.
#[rustfmt::skip]
pub(super) const EVENT_FIELDS: &[(&str, &str, &str, &str)] = &[
    ("t", "s", "a number of seconds, or `\"20s\"`, `\"500ms\"`, `\"40000 steps\"`; `0 <= t <` the run's end", "*Required.* When: rounded to a whole step (the resolved `scenario.toml` gives the step)."),
    ("link", "", "a follower's id", "Target: the follower whose link from its parent changes (the link fields below)."),
    ("robot", "", "a follower's id", "Target: the follower whose slot (`l_d`, `phi_d`) or parent changes."),
    ("path", "", "a table as `[leader.path]`; `x0`, `y0`, `theta0` (or `cx`, `cy`) may be left out", "Target: the leader's new path from `t` on. It is moved rigidly so that its start lands where the leader's reference is at `t`, heading included (continuous in pose), and runs from its own time 0."),
    ("fail", "", "a follower's id (not the leader)", "Target: the robot whose controller stops for good. A multi-process run kills its agent process (SIGKILL) when it hosts no other robot; the plant gives it zero commands (mode 4): it stops at the kinematic level and, with no torque and no friction, rolls on at the dynamic level."),
    ("latency", "ms", "a duration, zero or positive", "With `link`: the new fixed delay, as `[network] latency`."),
    ("jitter", "", "a table as `[network.jitter]`", "With `link`: the new jitter."),
    ("loss", "", "a table as `[network.loss]`", "With `link`: the new loss model."),
    ("reorder", "", "`true` or `false`", "With `link`: out-of-order delivery."),
    ("stale", "", "`\"hold\"`, `\"predict\"`", "With `link`: the new stale policy."),
    ("max_delay", "ms", "a duration, at least the latency", "With `link`: the new cap on any delay; recomputed when `latency` or `jitter` change and it is not given."),
    ("outage", "", "`true` or `false`", "With `link`: `true` drops every message sent from `t` on, `false` lets the link model decide again."),
    ("l_d", "px", "> 0", "With `robot`: the new desired separation."),
    ("phi_d", "rad", "any finite number", "With `robot`: the new desired bearing."),
    ("parent", "", "a robot's id: not the robot, not one that failed, no cycle", "With `robot`: its new parent (re-parenting). With `l_d` and `phi_d` it holds that slot; with neither, the slot is where it is at `t` (its separation and bearing then)."),
    ("orphans", "", "`\"grandparent\"`, `\"stay\"`", "With `fail`: what the failed robot's followers do. `\"grandparent\"` (the default): they follow its parent, holding the separation and bearing they have at `t`; `\"stay\"`: they keep following the stopped robot."),
];

const EVENTS_INTRO: &str = "
## `[[events]]` (changes at chosen times; also `--event \"t=20s link=3 outage=true\"`)

Each event names one target (`link`, `robot`, `fail` or `path`) and sets fields of it that hold until a
later event changes them. Events of one step and target are merged; setting one field twice at
a step, naming a robot after it failed, a cycle of parents and a failure of the leader are
refused with the event's location.

| field | unit | allowed | meaning |
|---|---|---|---|
";

/// `docs/scenario.md`.
pub fn markdown() -> String {
    let mut out = INTRO.to_owned();
    let mut table = None;
    for fd in FIELDS {
        if table != Some(fd.table) {
            table = Some(fd.table);
            let _ = write!(
                out,
                "\n## {}\n\n| field | kinds | unit | default | allowed | meaning |\n|---|---|---|---|---|---|\n",
                heading(fd.table)
            );
        }
        let _ = writeln!(
            out,
            "| `{}` | {} | {} | {} | {} | {} |",
            fd.name,
            fd.kinds,
            fd.unit,
            fd.default,
            fd.allowed.words(),
            fd.doc
        );
    }
    out.push_str(EVENTS_INTRO);
    for (name, unit, allowed, doc) in EVENT_FIELDS {
        let _ = writeln!(out, "| `{name}` | {unit} | {allowed} | {doc} |");
    }
    out
}

#[cfg(test)]
#[path = "reference_tests.rs"]
mod tests;
