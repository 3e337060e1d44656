//! Scenario files: the TOML format, its validation, and its resolution into a [`RunSpec`].
//!
//! A scenario goes through three stages, so that every later stage holds only valid values:
//! 1. **parse**: `toml` and serde into raw structs, every table `deny_unknown_fields` and every
//!    value [`Spanned`], so that an error can point at it;
//! 2. **validate and resolve**: defaults, command-line [`Overrides`], range checks, the parent
//!    graph (exactly one leader, no cycles) and the reference path ([`Path::sampler`]);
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
//! structs of this module.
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

use std::f64::consts::PI;
use std::fmt;
use std::ops::Range;
use std::path::{Path as FsPath, PathBuf};

use agents::follower::{
    C2Gains, Case1Gains, FollowerGains, PaperTanhGains, SwitchParams, UnifiedGains,
};
use agents::leader::KanayamaGains;
use agents::link::{Jitter, LinkModel, Loss, Stale};
use agents::reference::{Path, PathError};
use agents::torque::MracParams;
use agents::{AgentConfig, Role, Saturation, Scheme};
use ipc_types::Level;
use ipc_types::plant_to_agents::RobotState;
use plant::{BodyParams, PlantConfig, Pose};
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::spec::RunSpec;

/// Largest number of robots, the leader included, that a scenario may describe.
pub const MAX_ROBOTS: usize = 10_000;

const DEFAULT_DURATION: f64 = 100.0;
const DEFAULT_DT: f64 = 0.0005;
const DEFAULT_SPEED: f64 = 5.0;
const DEFAULT_FACTORS: [f64; 2] = [1.5, 0.5];
const DEFAULT_SETTLE: f64 = 0.01;
const DEFAULT_BAND: f64 = 0.1;
const DEFAULT_PARETO_SHAPE: f64 = 2.5;

// ---------------------------------------------------------------------------------------------
// Public API
// ---------------------------------------------------------------------------------------------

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

/// Why a scenario cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The scenario file cannot be read.
    #[error("cannot read scenario file {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// Neither a builtin scenario nor an existing file has this name.
    #[error("no scenario `{name}`: it is neither a builtin ({builtins}) nor an existing file")]
    NotFound {
        /// The name or path given.
        name: String,
        /// The names of the builtin scenarios, comma separated.
        builtins: String,
    },
    /// The text is not valid TOML.
    #[error("{file}:{line}:{col}: {what}")]
    Syntax {
        /// File label.
        file: String,
        /// Line, from 1.
        line: usize,
        /// Column in characters, from 1.
        col: usize,
        /// What is wrong.
        what: String,
    },
    /// A value or a table of the file is not allowed.
    #[error("{file}:{line}:{col}: {field}: {what}")]
    Invalid {
        /// File label.
        file: String,
        /// Line, from 1.
        line: usize,
        /// Column in characters, from 1.
        col: usize,
        /// Field path, e.g. `followers[1].mass`.
        field: String,
        /// What is allowed and what was found.
        what: String,
    },
    /// Something the file must say is absent, or a default does not fit the rest of the file.
    #[error("{file}: {field}: {what}")]
    Missing {
        /// File label.
        file: String,
        /// Field path.
        field: String,
        /// What is needed.
        what: String,
    },
    /// The TOML parser reported an error without a position.
    #[error("{file}: {what}")]
    Toml {
        /// File label.
        file: String,
        /// The parser's message.
        what: String,
    },
    /// A command-line override is not allowed.
    #[error("command line: --{flag}: {what}")]
    Override {
        /// The option, without its dashes.
        flag: &'static str,
        /// What is allowed and what was found.
        what: String,
    },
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
    let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    load_str(&path.display().to_string(), &text, ov)
}

/// The shipped scenarios, embedded in the binary: `(name, one-line description, TOML text)`.
pub fn builtin() -> &'static [(&'static str, &'static str, &'static str)] {
    BUILTIN
}

const BUILTIN: &[(&str, &str, &str)] = &[
    (
        "paper-line",
        "Paper Fig. 2: leader on a straight line, two followers abeam it at 100 px.",
        include_str!("../../scenarios/paper-line.toml"),
    ),
    (
        "paper-triangle",
        "Paper Fig. 3: straight line, followers 300*sqrt(2) px behind left and right.",
        include_str!("../../scenarios/paper-triangle.toml"),
    ),
    (
        "triangle-h0",
        "paper-triangle with both followers starting at heading 0 instead of pi/2.",
        include_str!("../../scenarios/triangle-h0.toml"),
    ),
    (
        "triangle-lossy",
        "paper-triangle with 50 ms latency, 10 ms jitter, 20 % loss; followers predict.",
        include_str!("../../scenarios/triangle-lossy.toml"),
    ),
    (
        "circle-line",
        "Leader on a circle of radius 200 px, followers abeam it at 100 px, all off their slots.",
        include_str!("../../scenarios/circle-line.toml"),
    ),
    (
        "circle-triangle",
        "Leader on a circle of radius 200 px, followers 100*sqrt(2) px behind left and right.",
        include_str!("../../scenarios/circle-triangle.toml"),
    ),
    (
        "chain-10",
        "A chain of 10 robots, each 60 px behind the one before, starting 40 px aside; saturated.",
        include_str!("../../scenarios/chain-10.toml"),
    ),
    (
        "chain-100",
        "The chain-10 start pattern for 100 robots, written with the [formation] shorthand.",
        include_str!("../../scenarios/chain-100.toml"),
    ),
    (
        "figure-eight",
        "Leader on a figure-eight, two followers in a triangle behind it (unified law).",
        include_str!("../../scenarios/figure-eight.toml"),
    ),
    (
        "polyline",
        "Leader on a polyline with rounded corners, two followers in a triangle behind it.",
        include_str!("../../scenarios/polyline.toml"),
    ),
];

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

// ---------------------------------------------------------------------------------------------
// Numbers and expressions
// ---------------------------------------------------------------------------------------------

/// A finite number, written as a TOML integer, a TOML float or a string holding an expression.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Num(f64);

const NUM_EXPECTED: &str = "a number or a string expression such as \"pi/2\" or \"300*sqrt(2)\"";

fn finite<E: de::Error>(v: f64, written: impl fmt::Display) -> Result<Num, E> {
    if v.is_finite() {
        Ok(Num(v))
    } else {
        Err(E::custom(format!("must be a finite number, got {written}")))
    }
}

struct NumVisitor;

impl Visitor<'_> for NumVisitor {
    type Value = Num;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(NUM_EXPECTED)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Num, E> {
        Ok(Num(v as f64))
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Num, E> {
        Ok(Num(v as f64))
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Num, E> {
        finite(v, v)
    }

    fn visit_str<E: de::Error>(self, s: &str) -> Result<Num, E> {
        let v = eval(s).map_err(E::custom)?;
        finite(v, format_args!("{v} (from {s:?})"))
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NumVisitor)
    }
}

/// One [`Num`] or a list of them (a bare number reads as a list of one).
#[derive(Debug, Clone, PartialEq)]
struct NumList(Vec<f64>);

impl<'de> Deserialize<'de> for NumList {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = NumList;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "{NUM_EXPECTED}, or a list of them")
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<NumList, E> {
                NumVisitor.visit_i64(v).map(|n| NumList(vec![n.0]))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<NumList, E> {
                NumVisitor.visit_u64(v).map(|n| NumList(vec![n.0]))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<NumList, E> {
                NumVisitor.visit_f64(v).map(|n| NumList(vec![n.0]))
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<NumList, E> {
                NumVisitor.visit_str(s).map(|n| NumList(vec![n.0]))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<NumList, A::Error> {
                let mut out = Vec::new();
                while let Some(n) = seq.next_element::<Num>()? {
                    out.push(n.0);
                }
                Ok(NumList(out))
            }
        }
        d.deserialize_any(V)
    }
}

/// The unit a [`Dur`] was written in.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Unit {
    Ms,
    S,
    Steps,
}

/// A duration as written: a bare number of milliseconds, or a string `"<expression> <unit>"`
/// with the unit `ms`, `s` or `steps` (milliseconds without a unit).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Dur {
    value: f64,
    unit: Unit,
}

const DUR_EXPECTED: &str = "a duration: a number of milliseconds, or a string with a unit such as \
                            \"20ms\", \"0.02 s\" or \"40 steps\"";

impl Dur {
    /// Parses `"20ms"`, `"0.02 s"`, `"40 steps"`, `"1/30 s"`, `"20"` (ms).
    fn parse(text: &str) -> Result<Dur, String> {
        let t = text.trim_end();
        let (expr, unit) = t.split_at(t.trim_end_matches(|c: char| c.is_ascii_alphabetic()).len());
        let unit = match unit {
            "" | "ms" => Unit::Ms,
            "s" => Unit::S,
            "step" | "steps" => Unit::Steps,
            other => {
                return Err(format!(
                    "unknown unit `{other}` in {text:?}; a duration's unit is `ms`, `s` or `steps` \
                     (a bare number is ms)"
                ));
            }
        };
        let value = eval(expr)?;
        if !value.is_finite() {
            return Err(format!(
                "must be a finite duration, got {value} (from {text:?})"
            ));
        }
        Ok(Dur { value, unit })
    }

    /// The duration in steps of `dt` [s], not rounded.
    fn steps(self, dt: f64) -> f64 {
        match self.unit {
            Unit::Ms => self.value / 1000.0 / dt,
            Unit::S => self.value / dt,
            Unit::Steps => self.value,
        }
    }
}

impl fmt::Display for Dur {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let unit = match self.unit {
            Unit::Ms => "ms",
            Unit::S => "s",
            Unit::Steps => "steps",
        };
        write!(f, "{} {unit}", self.value)
    }
}

impl<'de> Deserialize<'de> for Dur {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Dur;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(DUR_EXPECTED)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Dur, E> {
                self.visit_f64(v as f64)
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Dur, E> {
                self.visit_f64(v as f64)
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Dur, E> {
                if v.is_finite() {
                    Ok(Dur {
                        value: v,
                        unit: Unit::Ms,
                    })
                } else {
                    Err(E::custom(format!("must be a finite duration, got {v}")))
                }
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<Dur, E> {
                Dur::parse(s).map_err(E::custom)
            }
        }
        d.deserialize_any(V)
    }
}

/// Evaluates a tiny arithmetic expression:
/// ```text
/// sum     := product (("+" | "-") product)*
/// product := unary (("*" | "/") unary)*
/// unary   := ("+" | "-") unary | atom
/// atom    := number | "pi" | "sqrt" "(" sum ")" | "(" sum ")"
/// ```
/// Operators associate to the left, as in Rust, so `"3*pi/4"` is `3.0 * PI / 4.0` exactly.
fn eval(text: &str) -> Result<f64, String> {
    let mut p = Expr {
        text,
        bytes: text.as_bytes(),
        pos: 0,
        depth: 0,
    };
    let v = p.sum()?;
    if p.peek().is_some() {
        return Err(p.expected("an operator (+ - * /) or the end"));
    }
    Ok(v)
}

/// Recursive-descent state of [`eval`]. `pos` only ever steps over ASCII, so it always lies on a
/// character boundary.
struct Expr<'a> {
    text: &'a str,
    bytes: &'a [u8],
    pos: usize,
    depth: usize,
}

impl Expr<'_> {
    /// Bounds the recursion, so that `"(((((..."` cannot overflow the stack.
    const MAX_DEPTH: usize = 64;

    fn peek(&mut self) -> Option<u8> {
        while self
            .bytes
            .get(self.pos)
            .is_some_and(u8::is_ascii_whitespace)
        {
            self.pos += 1;
        }
        self.bytes.get(self.pos).copied()
    }

    fn expected(&self, what: &str) -> String {
        let at = self.text[..self.pos].chars().count() + 1;
        format!(
            "cannot evaluate {:?}: expected {what} at character {at}",
            self.text
        )
    }

    fn nested(&mut self, f: impl FnOnce(&mut Self) -> Result<f64, String>) -> Result<f64, String> {
        if self.depth == Self::MAX_DEPTH {
            return Err(format!(
                "cannot evaluate {:?}: nested too deeply",
                self.text
            ));
        }
        self.depth += 1;
        let v = f(self);
        self.depth -= 1;
        v
    }

    fn sum(&mut self) -> Result<f64, String> {
        let mut v = self.product()?;
        loop {
            match self.peek() {
                Some(b'+') => {
                    self.pos += 1;
                    v += self.product()?;
                }
                Some(b'-') => {
                    self.pos += 1;
                    v -= self.product()?;
                }
                _ => return Ok(v),
            }
        }
    }

    fn product(&mut self) -> Result<f64, String> {
        let mut v = self.unary()?;
        loop {
            match self.peek() {
                Some(b'*') => {
                    self.pos += 1;
                    v *= self.unary()?;
                }
                Some(b'/') => {
                    self.pos += 1;
                    v /= self.unary()?;
                }
                _ => return Ok(v),
            }
        }
    }

    fn unary(&mut self) -> Result<f64, String> {
        match self.peek() {
            Some(b'-') => {
                self.pos += 1;
                self.nested(Self::unary).map(|v| -v)
            }
            Some(b'+') => {
                self.pos += 1;
                self.nested(Self::unary)
            }
            _ => self.atom(),
        }
    }

    fn atom(&mut self) -> Result<f64, String> {
        match self.peek() {
            Some(b'(') => {
                self.pos += 1;
                let v = self.nested(Self::sum)?;
                self.close()?;
                Ok(v)
            }
            Some(c) if c.is_ascii_digit() || c == b'.' => self.number(),
            Some(c) if c.is_ascii_alphabetic() => {
                let start = self.pos;
                while self
                    .bytes
                    .get(self.pos)
                    .is_some_and(|c| c.is_ascii_alphanumeric() || *c == b'_')
                {
                    self.pos += 1;
                }
                match &self.text[start..self.pos] {
                    "pi" => Ok(PI),
                    "sqrt" => {
                        if self.peek() != Some(b'(') {
                            return Err(self.expected("`(` after `sqrt`"));
                        }
                        self.pos += 1;
                        let v = self.nested(Self::sum)?;
                        self.close()?;
                        Ok(v.sqrt())
                    }
                    name => {
                        let name = name.to_owned();
                        self.pos = start;
                        Err(self.expected(&format!(
                            "a number, `pi`, `sqrt(..)` or `(`, not the unknown name `{name}`,"
                        )))
                    }
                }
            }
            _ => Err(self.expected("a number, `pi`, `sqrt(..)` or `(`")),
        }
    }

    fn close(&mut self) -> Result<(), String> {
        if self.peek() == Some(b')') {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.expected("`)`"))
        }
    }

    fn skip_digits(&mut self) {
        while self.bytes.get(self.pos).is_some_and(u8::is_ascii_digit) {
            self.pos += 1;
        }
    }

    fn number(&mut self) -> Result<f64, String> {
        let start = self.pos;
        self.skip_digits();
        if self.bytes.get(self.pos) == Some(&b'.') {
            self.pos += 1;
            self.skip_digits();
        }
        if matches!(self.bytes.get(self.pos), Some(b'e' | b'E')) {
            let mark = self.pos;
            self.pos += 1;
            if matches!(self.bytes.get(self.pos), Some(b'+' | b'-')) {
                self.pos += 1;
            }
            if self.bytes.get(self.pos).is_some_and(u8::is_ascii_digit) {
                self.skip_digits();
            } else {
                self.pos = mark;
            }
        }
        self.text[start..self.pos].parse::<f64>().map_err(|_| {
            self.pos = start;
            self.expected("a number")
        })
    }
}

// ---------------------------------------------------------------------------------------------
// The raw file, as written
// ---------------------------------------------------------------------------------------------

/// A scenario file. Every field is optional unless it says *required*.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "scenario")]
struct RawScenario {
    /// Scenario name, used in reports and for the run folder; no `/` or `\`.
    /// Default: the file stem (`paper-line` for `scenarios/paper-line.toml`).
    name: Option<Spanned<String>>,
    /// One line saying what the scenario shows. Default: none.
    description: Option<String>,
    /// Simulated duration [s], positive; the run has `round(duration / dt)` steps. Default: 100.
    duration: Option<Spanned<Num>>,
    /// Integration and control step [s], positive. Default: 0.0005.
    dt: Option<Spanned<Num>>,
    /// Motion model: `"kinematic"` or `"dynamic"`. Default: `"dynamic"`.
    level: Option<Spanned<String>>,
    /// Law of every follower that does not choose its own: `"paper"`, `"corrected"` or
    /// `"unified"`. Default: `"unified"`.
    scheme: Option<Spanned<String>>,
    /// Seed of every random draw of the run (link models), an integer >= 0. Default: 0.
    seed: Option<Spanned<i64>>,
    /// The leader, robot 0, and its reference path. Default: at the origin, heading +x, on a
    /// line at 5 px/s.
    leader: Option<Spanned<RawLeader>>,
    /// The followers, robots 1, 2, ... in file order. Exactly one of `[[followers]]` and
    /// `[formation]` is required (`followers = []` for a leader alone).
    followers: Option<Spanned<Vec<Spanned<RawFollower>>>>,
    /// Shorthand for a regular formation, instead of `[[followers]]`.
    formation: Option<Spanned<RawFormation>>,
    /// The robots' bodies and the initial errors of their estimates.
    #[serde(default)]
    robot: RawRobot,
    /// Control gains; every one defaults to control-laws.md section 12.
    #[serde(default)]
    gains: RawGains,
    /// Bounds on every robot's commanded velocities. Default: unbounded.
    #[serde(default)]
    saturation: RawSaturation,
    /// The impairments of every follower's link from its parent. Default: ideal links.
    #[serde(default)]
    network: RawLink,
    /// The band within which a follower counts as settled, and the band the formation should
    /// stay within.
    #[serde(default)]
    metrics: RawMetrics,
}

/// `[leader]`: robot 0.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "leader")]
struct RawLeader {
    /// Initial pose `[x [px], y [px], theta [rad]]`. Default: the path's reference pose at t = 0.
    pose: Option<[Num; 3]>,
    /// Reference path, an inline table or `[leader.path]`. Default: `{ kind = "line" }`, a line
    /// from the leader's pose at 5 px/s.
    path: Option<Spanned<RawPath>>,
    /// True mass m [kg], positive. Default: `robot.mass`.
    mass: Option<Spanned<Num>>,
    /// True inertia I [kg px^2], positive. Default: `robot.inertia`.
    inertia: Option<Spanned<Num>>,
    /// Initial mass estimate m^0 [kg], positive. Default: `f_0 * mass` (see
    /// `robot.estimate_factors`).
    mass_estimate: Option<Spanned<Num>>,
    /// Initial inertia estimate I^0 [kg px^2], positive. Default: `f_0 * inertia`.
    inertia_estimate: Option<Spanned<Num>>,
}

/// `leader.path`: the reference path. `kind` selects the shape, and each kind takes only its own
/// fields (see `agents::reference::Path`).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "path")]
struct RawPath {
    /// `"line"`, `"circle"`, `"figure-eight"` or `"polyline"`. Default: `"line"`.
    kind: Option<Spanned<String>>,
    /// line, circle: start x [px]. Default: the leader's pose (0 without a pose).
    x0: Option<Spanned<Num>>,
    /// line, circle: start y [px]. Default: the leader's pose (0 without a pose).
    y0: Option<Spanned<Num>>,
    /// line, circle: start heading [rad]. Default: the leader's pose (0 without a pose).
    theta0: Option<Spanned<Num>>,
    /// line, circle, polyline: speed v_R [px/s], positive. Default: 5.
    v: Option<Spanned<Num>>,
    /// circle: turn rate w_R [rad/s], non-zero; the radius is v/w, a left turn for w > 0.
    /// *Required* for a circle.
    w: Option<Spanned<Num>>,
    /// figure-eight: centre x [px]; the path passes the centre at t = 0 heading pi/4.
    /// Default: the leader's pose (0 without a pose).
    cx: Option<Spanned<Num>>,
    /// figure-eight: centre y [px]. Default: the leader's pose (0 without a pose).
    cy: Option<Spanned<Num>>,
    /// figure-eight: half width a [px], positive (`x = cx + a sin(W t)`,
    /// `y = cy + (a/2) sin(2 W t)`). *Required* for a figure-eight.
    a: Option<Spanned<Num>>,
    /// figure-eight: time for one figure [s], positive (`W = 2 pi / period`). *Required* for a
    /// figure-eight.
    period: Option<Spanned<Num>>,
    /// polyline: waypoints `[[x, y], ...]` [px], at least two, each distinct from the one before;
    /// straight on after the last. *Required* for a polyline.
    points: Option<Spanned<Vec<[Num; 2]>>>,
    /// polyline: radius of the arcs that round the corners [px], zero or positive (shrunk where a
    /// segment is too short). Default: 0 (sharp corners).
    corner_radius: Option<Spanned<Num>>,
}

/// `[[followers]]`: one follower; the k-th entry (from 1) is robot k.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "follower")]
struct RawFollower {
    /// The robot it follows: 0 (the leader) or another follower's id. *Required*: a scenario has
    /// exactly one leader, the `[leader]` table, so a follower cannot go without a parent (and
    /// `"none"` is refused). Parents may come later in the file, as long as every chain of
    /// parents ends at the leader.
    parent: Option<Spanned<toml::Value>>,
    /// Desired separation l_d [px], positive. Default: the distance to the parent at the start
    /// (needs `pose`).
    l_d: Option<Spanned<Num>>,
    /// Desired bearing phi_d [rad], counter-clockwise from the parent's heading (pi/2: to its
    /// left, pi: behind it). Default: the bearing from the parent at the start (needs `pose`).
    phi_d: Option<Spanned<Num>>,
    /// Initial pose `[x [px], y [px], theta [rad]]`. Default: exactly in the slot, with the
    /// parent's heading (needs `l_d` and `phi_d`).
    pose: Option<[Num; 3]>,
    /// Follower law: `"paper"`, `"corrected"` or `"unified"`. Default: the top-level `scheme`.
    scheme: Option<Spanned<String>>,
    /// True mass m [kg], positive. Default: `robot.mass`.
    mass: Option<Spanned<Num>>,
    /// True inertia I [kg px^2], positive. Default: `robot.inertia`.
    inertia: Option<Spanned<Num>>,
    /// Initial mass estimate m^0 [kg], positive. Default: `f_i * mass`.
    mass_estimate: Option<Spanned<Num>>,
    /// Initial inertia estimate I^0 [kg px^2], positive. Default: `f_i * inertia`.
    inertia_estimate: Option<Spanned<Num>>,
    /// This follower's link from its parent, an inline table or `[followers.link]`; each field
    /// given replaces the one of `[network]`. Default: `[network]`.
    link: Option<RawLink>,
}

/// `[network]` (every follower's link) and `followers[k].link` (one follower's, laid over
/// `[network]` field by field): the impairments of the link on which a follower receives its
/// parent's state (see `agents::link`). The leader has no link: its reference is never impaired.
///
/// Durations are a number [ms] or a string with a unit, `"20ms"`, `"0.02s"`, `"40 steps"`.
/// Links run in steps of `dt`; a delay longer than the run is cut to the run's length plus one
/// step (such a message never arrives either way).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "link")]
struct RawLink {
    /// Fixed delay, zero or positive, in whole steps: `round(latency / dt)`. Default: 0.
    latency: Option<Spanned<Dur>>,
    /// Random extra delay of each message, added to the latency (the total truncated at zero).
    /// Default: `{ kind = "none" }`.
    jitter: Option<Spanned<RawJitter>>,
    /// Which messages are lost. Default: `{ kind = "none" }`.
    loss: Option<Spanned<RawLoss>>,
    /// Let a message overtake an earlier one (false: in-order delivery, a late message holds
    /// back those after it). Default: false.
    reorder: Option<bool>,
    /// What the follower does without fresh data: `"hold"` (use the last state received as it
    /// is) or `"predict"` (dead-reckon it forward over its age along a unicycle arc at its
    /// `v`, `w`). Default: `"hold"`.
    stale: Option<Spanned<String>>,
    /// Cap on any message's delay, at least `latency`, rounded up to whole steps; it sizes the
    /// follower's receive buffer. Default: `ceil(latency + J)`, J = 0 without jitter, `max` for
    /// uniform, `6 std` for normal, `scale (1000^(1/shape) - 1)` for pareto (its 99.9 %
    /// quantile): tight, since every follower holds a buffer of `max_delay + 1` states.
    max_delay: Option<Spanned<Dur>>,
}

/// `link.jitter`: the random extra delay. `kind` selects the distribution, and each kind takes
/// only its own fields.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "jitter")]
struct RawJitter {
    /// `"none"`, `"uniform"`, `"normal"` or `"pareto"`. *Required*.
    kind: Option<Spanned<String>>,
    /// uniform: largest extra delay, a duration, zero or positive (uniform on `[0, max]`).
    /// *Required* for uniform.
    max: Option<Spanned<Dur>>,
    /// normal: standard deviation, a duration, zero or positive (mean 0). *Required* for normal.
    std: Option<Spanned<Dur>>,
    /// pareto: scale, a duration, zero or positive (Lomax: `scale ((1-u)^(-1/shape) - 1)`, mean
    /// `scale / (shape - 1)`). *Required* for pareto.
    scale: Option<Spanned<Dur>>,
    /// pareto: tail index, positive (> 1 for a finite mean, > 2 for a finite variance).
    /// Default: 2.5.
    shape: Option<Spanned<Num>>,
}

/// `link.loss`: which messages are lost. `kind` selects the model, and each kind takes only its
/// own fields. Every probability is in [0, 1].
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "loss")]
struct RawLoss {
    /// `"none"`, `"bernoulli"` or `"gilbert-elliott"`. *Required*.
    kind: Option<Spanned<String>>,
    /// bernoulli: probability that a message is lost, independently of the others. *Required*
    /// for bernoulli.
    p: Option<Spanned<Num>>,
    /// gilbert-elliott: P(good -> bad) per message; stationary P(bad) = p_gb / (p_gb + p_bg).
    /// *Required* for gilbert-elliott.
    p_gb: Option<Spanned<Num>>,
    /// gilbert-elliott: P(bad -> good) per message; mean bad sojourn 1 / p_bg messages.
    /// *Required* for gilbert-elliott.
    p_bg: Option<Spanned<Num>>,
    /// gilbert-elliott: loss probability in the good state. Default: 0.
    loss_good: Option<Spanned<Num>>,
    /// gilbert-elliott: loss probability in the bad state. Default: 1.
    loss_bad: Option<Spanned<Num>>,
}

/// `[formation]`: a regular formation in one table, instead of `[[followers]]`.
///
/// Robot i (1 ..= `followers`) has the slot `(l_d, phi_d[(i - 1) % len])`. Its nominal start is
/// exactly in that slot with its parent's heading, computed outwards from the leader's pose; it
/// starts at the nominal pose plus `(s dx, dy, s dtheta)`, s = +1 for odd i and -1 for even i.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "formation")]
struct RawFormation {
    /// `"chain"` (robot i follows robot i - 1), `"star"` (every follower follows the leader) or
    /// `"tree"` (robot i follows robot (i - 1) / branching: a complete tree in breadth-first
    /// order, child j of a robot taking bearing `phi_d[j % len]`). *Required*.
    kind: Option<Spanned<String>>,
    /// `"tree"` only: children per robot, >= 1. Default: 2.
    branching: Option<Spanned<i64>>,
    /// Number of followers, 1 ..= 9999; `--followers` replaces it. *Required* unless
    /// `--followers` is given.
    followers: Option<Spanned<i64>>,
    /// Desired separation l_d [px] of every follower, positive. *Required*.
    l_d: Option<Spanned<Num>>,
    /// Desired bearing phi_d [rad]: one value for every follower, or a list cycled over
    /// followers 1, 2, .... *Required*.
    phi_d: Option<Spanned<NumList>>,
    /// Start offset `[dx [px], dy [px], dtheta [rad]]` from the nominal pose, in the world frame,
    /// dx and dtheta with alternating sign. Default: `[0, 0, 0]`.
    offset: Option<[Num; 3]>,
}

/// `[robot]`: the body of every robot (the leader and followers may override mass and inertia).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "robot")]
struct RawRobot {
    /// True mass m [kg], positive. Default: 10.
    mass: Option<Spanned<Num>>,
    /// True inertia I about the vertical axis [kg px^2], positive. Default: 2000.
    inertia: Option<Spanned<Num>>,
    /// Wheel radius R [px], positive. Default: 5.
    wheel_radius: Option<Spanned<Num>>,
    /// Half the track width L [px] (axle centre to wheel), positive. Default: 20.
    half_track: Option<Spanned<Num>>,
    /// Robot i starts its adaptive loop with `m^0 = f_i m` and `I^0 = f_i I`,
    /// `f_i = estimate_factors[i % len]`; each positive, at least one. Default: `[1.5, 0.5]`
    /// (+-50 % wrong, alternating, control-laws.md section 11).
    estimate_factors: Option<Spanned<Vec<Spanned<Num>>>>,
}

/// `[saturation]`: `|v_d| <= v_max`, `|w_d| <= w_max` for every robot (section 11).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "saturation")]
struct RawSaturation {
    /// Bound on the commanded linear velocity [px/s], positive. Default: none.
    v_max: Option<Spanned<Num>>,
    /// Bound on the commanded angular velocity [rad/s], positive. Default: none.
    w_max: Option<Spanned<Num>>,
}

/// `[metrics]`: a follower is settled while `|l - l_d| < settle_l_frac l_d` and
/// `|phi - phi_d| < settle_phi`; it is in the formation band while `|l - l_d| < band_l_frac l_d`
/// and `|phi - phi_d| < band_phi` (the wider band the formation should stay within, under link
/// impairments too).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "metrics")]
struct RawMetrics {
    /// Settling separation band, a fraction of l_d, positive. Default: 0.01.
    settle_l_frac: Option<Spanned<Num>>,
    /// Settling bearing band [rad], positive. Default: 0.01.
    settle_phi: Option<Spanned<Num>>,
    /// Formation separation band, a fraction of l_d, positive. Default: 0.1.
    band_l_frac: Option<Spanned<Num>>,
    /// Formation bearing band [rad], positive. Default: 0.1.
    band_phi: Option<Spanned<Num>>,
}

/// `[gains]`: the gains of every law. Each table and field is optional; a missing one keeps the
/// default of control-laws.md section 12.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "gains")]
struct RawGains {
    /// `[gains.leader]`: the leader's Kanayama law (eq 8).
    #[serde(default)]
    leader: RawKanayama,
    /// `[gains.case1]`: the turning case, eq 12 (paper and corrected schemes).
    #[serde(default)]
    case1: RawCase1,
    /// `[gains.paper]`: eq 14 as printed, regularised (paper scheme).
    #[serde(default)]
    paper: RawPaperTanh,
    /// `[gains.c2]`: law C2 (corrected scheme).
    #[serde(default)]
    c2: RawC2,
    /// `[gains.unified]`: law U (unified scheme).
    #[serde(default)]
    unified: RawUnified,
    /// `[gains.switching]`: mode switching of section 7 (paper and corrected schemes).
    #[serde(default)]
    switching: RawSwitching,
    /// `[gains.mrac]`: the adaptive torque loop of section 10 (`tau_f` also at the kinematic
    /// level).
    #[serde(default)]
    mrac: RawMrac,
}

/// A raw table of optional numbers laid over the `Default` of a gain struct of the agents crate.
macro_rules! gain_table {
    (
        $(#[$doc:meta])*
        $raw:ident => $out:ty {
            $( $(#[$fdoc:meta])* $field:ident: $rule:ident ),* $(,)?
        }
    ) => {
        $(#[$doc])*
        #[derive(Debug, Default, Deserialize)]
        #[serde(deny_unknown_fields)]
        struct $raw {
            $( $(#[$fdoc])* $field: Option<Spanned<Num>>, )*
        }

        impl $raw {
            /// The defaults with every given field checked and laid over them.
            fn resolve(&self, cx: &Cx, at: &str) -> Result<$out, ScenarioError> {
                #[allow(unused_mut)]
                let mut out = <$out>::default();
                $(
                    if let Some(v) = &self.$field {
                        out.$field = cx.num(v, &join(at, stringify!($field)), Rule::$rule)?;
                    }
                )*
                Ok(out)
            }
        }
    };
}

gain_table! {
    /// `[gains.leader]`: `v_L = v_R cos(theta_Le) + k1 x_Le`,
    /// `w_L = w_R + k2 v_R y_Le + k3 v_R sin(theta_Le)`.
    RawKanayama => KanayamaGains {
        /// Along-track gain k1 [1/s], zero or positive. Default: 0.5.
        k1: NonNegative,
        /// Cross-track gain k2 [1/px^2], zero or positive. Default: 0.0025.
        k2: NonNegative,
        /// Heading gain k3 [1/px], zero or positive. Default: 0.1.
        k3: NonNegative,
    }
}

gain_table! {
    /// `[gains.case1]`: the corrected (or printed) eq 12.
    RawCase1 => Case1Gains {
        /// k1 [1/s], zero or positive. Default: 0.05.
        k1: NonNegative,
        /// k2 [1/s], zero or positive. Default: 0.5.
        k2: NonNegative,
        /// k3 [1/s], zero or positive. Default: 1.
        k3: NonNegative,
    }
}

gain_table! {
    /// `[gains.paper]`: eq 14 as printed, regularised.
    RawPaperTanh => PaperTanhGains {
        /// c1 [px/s], zero or positive. Default: 5.
        c1: NonNegative,
        /// c2 [1/s], zero or positive. Default: 1.
        c2: NonNegative,
        /// c3 [1/s], zero or positive (c3 >= c1 is needed for V' <= 0). Default: 5.
        c3: NonNegative,
        /// tanh scale rho [px], positive. Default: 1.
        rho: Positive,
        /// Regularisation epsilon of zeta, positive. Default: 0.05.
        eps: Positive,
    }
}

gain_table! {
    /// `[gains.c2]`: law C2.
    RawC2 => C2Gains {
        /// c1 [px/s], zero or positive. Default: 20.
        c1: NonNegative,
        /// c2 [1/px], zero or positive. Default: 0.8.
        c2: NonNegative,
        /// c3 [1/s], zero or positive. Default: 2.
        c3: NonNegative,
        /// tanh scale rho [px], positive. Default: 20.
        rho: Positive,
    }
}

gain_table! {
    /// `[gains.switching]`: hysteresis between the turning and the straight case.
    RawSwitching => SwitchParams {
        /// Enter case 1 above this |w_L| [rad/s], positive, >= w_lo. Default: 0.02.
        w_hi: Positive,
        /// Leave case 1 below this |w_L| [rad/s], positive. Default: 0.01.
        w_lo: Positive,
        /// Steady-turn bound on |a_wL| [rad/s^2], positive. Default: 0.005.
        dw_max: Positive,
        /// How long the entry condition must hold [s], zero or positive. Default: 2.
        t_dwell: NonNegative,
        /// Time constant of the bumpless transfer [s], positive. Default: 1.
        t_b: Positive,
    }
}

gain_table! {
    /// `[gains.mrac]`: reference models, derivative filter, adaptation gains and projection.
    RawMrac => MracParams {
        /// Reference model bandwidth T_v [1/s], positive. Default: 10.
        t_v: Positive,
        /// Reference model bandwidth T_w [1/s], positive. Default: 10.
        t_w: Positive,
        /// Derivative filter time constant tau_f [s], positive. Default: 0.05.
        tau_f: Positive,
        /// Adaptation gain of m^ (gamma1), zero or positive. Default: 0.5.
        gamma1: NonNegative,
        /// Adaptation gain of k_l (gamma2), zero or positive. Default: 5.
        gamma2: NonNegative,
        /// Adaptation gain of I^ (gamma3), zero or positive. Default: 2000.
        gamma3: NonNegative,
        /// Adaptation gain of k_a (gamma4), zero or positive. Default: 20000.
        gamma4: NonNegative,
        /// Projection floor, a fraction of each parameter's initial value, in (0, 1]. Default: 0.1.
        proj_lo: Positive,
        /// Projection ceiling, a multiple of each parameter's initial value, >= 1. Default: 10.
        proj_hi: Positive,
    }
}

/// `[gains.unified]`: law U.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "unified")]
struct RawUnified {
    /// c1 [1/s], zero or positive. Default: 1.
    c1: Option<Spanned<Num>>,
    /// c2 [1/px^2], zero or positive. Default: 0.04.
    c2: Option<Spanned<Num>>,
    /// c3 [1/s], zero or positive. Default: 2.
    c3: Option<Spanned<Num>>,
    /// Pseudo-Huber scale rho [px], positive. Default: 20.
    rho: Option<Spanned<Num>>,
    /// Below this slot speed v_r [px/s] beta is held, positive. Default: 0.5.
    v_rmin: Option<Spanned<Num>>,
    /// Add beta' to w_r; needs the parent's acceleration, which nests one numerical derivative
    /// per robot in a chain. Default: false.
    use_dbeta: Option<bool>,
}

impl RawUnified {
    fn resolve(&self, cx: &Cx, at: &str) -> Result<UnifiedGains, ScenarioError> {
        let d = UnifiedGains::default();
        let f = |v: Option<&Spanned<Num>>, name: &str, rule: Rule, default: f64| {
            cx.opt(v, &join(at, name), rule, default)
        };
        Ok(UnifiedGains {
            c1: f(self.c1.as_ref(), "c1", Rule::NonNegative, d.c1)?,
            c2: f(self.c2.as_ref(), "c2", Rule::NonNegative, d.c2)?,
            c3: f(self.c3.as_ref(), "c3", Rule::NonNegative, d.c3)?,
            rho: f(self.rho.as_ref(), "rho", Rule::Positive, d.rho)?,
            v_rmin: f(self.v_rmin.as_ref(), "v_rmin", Rule::Positive, d.v_rmin)?,
            use_dbeta: self.use_dbeta.unwrap_or(d.use_dbeta),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// The resolved file, as written back
// ---------------------------------------------------------------------------------------------

/// The scenario with every default filled in; the same field names as the raw file.
#[derive(Debug, Serialize)]
struct Resolved {
    name: String,
    #[serde(skip_serializing_if = "String::is_empty")]
    description: String,
    duration: f64,
    dt: f64,
    level: Level,
    scheme: Scheme,
    seed: u64,
    leader: ResolvedLeader,
    followers: Vec<ResolvedFollower>,
    robot: ResolvedRobot,
    gains: ResolvedGains,
    saturation: Saturation,
    metrics: ResolvedMetrics,
}

#[derive(Debug, Serialize)]
struct ResolvedLeader {
    pose: [f64; 3],
    mass: f64,
    inertia: f64,
    mass_estimate: f64,
    inertia_estimate: f64,
    path: Path,
}

#[derive(Debug, Serialize)]
struct ResolvedFollower {
    parent: u32,
    l_d: f64,
    phi_d: f64,
    pose: [f64; 3],
    scheme: Scheme,
    mass: f64,
    inertia: f64,
    mass_estimate: f64,
    inertia_estimate: f64,
    link: ResolvedLink,
}

/// A follower's link in steps, every field written: `"40 steps"`, `"10.5 steps"` (each f64
/// printed shortest-round-trip, so it reads back bit for bit at any `dt`).
#[derive(Debug, Serialize)]
struct ResolvedLink {
    latency: String,
    reorder: bool,
    stale: Stale,
    max_delay: String,
    jitter: ResolvedJitter,
    loss: Loss,
}

#[derive(Debug, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
enum ResolvedJitter {
    None,
    Uniform { max: String },
    Normal { std: String },
    Pareto { scale: String, shape: f64 },
}

impl ResolvedLink {
    fn new(link: &LinkModel, stale: Stale) -> Self {
        let steps = |v: f64| format!("{v} steps");
        Self {
            latency: format!("{} steps", link.delay),
            reorder: link.reorder,
            stale,
            max_delay: format!("{} steps", link.max_delay),
            jitter: match link.jitter {
                Jitter::None => ResolvedJitter::None,
                Jitter::Uniform { max } => ResolvedJitter::Uniform { max: steps(max) },
                Jitter::Normal { std } => ResolvedJitter::Normal { std: steps(std) },
                Jitter::Pareto { scale, shape } => ResolvedJitter::Pareto {
                    scale: steps(scale),
                    shape,
                },
            },
            loss: link.loss,
        }
    }
}

#[derive(Debug, Serialize)]
struct ResolvedRobot {
    mass: f64,
    inertia: f64,
    wheel_radius: f64,
    half_track: f64,
    estimate_factors: Vec<f64>,
}

#[derive(Debug, Serialize)]
struct ResolvedGains {
    leader: KanayamaGains,
    case1: Case1Gains,
    paper: PaperTanhGains,
    c2: C2Gains,
    unified: UnifiedGains,
    switching: SwitchParams,
    mrac: MracParams,
}

#[derive(Debug, Serialize)]
struct ResolvedMetrics {
    settle_l_frac: f64,
    settle_phi: f64,
    band_l_frac: f64,
    band_phi: f64,
}

// ---------------------------------------------------------------------------------------------
// Validation helpers
// ---------------------------------------------------------------------------------------------

/// What a number must satisfy.
#[derive(Debug, Clone, Copy)]
enum Rule {
    /// Strictly greater than zero.
    Positive,
    /// Zero or greater.
    NonNegative,
    /// In [0, 1].
    Probability,
}

impl Rule {
    fn check(self, v: f64) -> Result<f64, String> {
        let (ok, what) = match self {
            Rule::Positive => (v > 0.0, "must be positive and finite"),
            Rule::NonNegative => (v >= 0.0, "must be zero or positive"),
            Rule::Probability => ((0.0..=1.0).contains(&v), "must be a probability in [0, 1]"),
        };
        if ok && v.is_finite() {
            Ok(v)
        } else {
            Err(format!("{what}, got {v}"))
        }
    }
}

/// `a.b`, or `b` at the top level.
fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_owned()
    } else {
        format!("{prefix}.{name}")
    }
}

/// The file being loaded: its label for messages and its text for line and column numbers.
struct Cx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Cx<'_> {
    /// Line and column (in characters), both from 1, of a byte offset.
    fn line_col(&self, offset: usize) -> (usize, usize) {
        let mut offset = offset.min(self.text.len());
        while !self.text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        (line, before[line_start..].chars().count() + 1)
    }

    fn at(
        &self,
        span: Range<usize>,
        field: impl Into<String>,
        what: impl Into<String>,
    ) -> ScenarioError {
        let (line, col) = self.line_col(span.start);
        ScenarioError::Invalid {
            file: self.file.to_owned(),
            line,
            col,
            field: field.into(),
            what: what.into(),
        }
    }

    fn missing(&self, field: impl Into<String>, what: impl Into<String>) -> ScenarioError {
        ScenarioError::Missing {
            file: self.file.to_owned(),
            field: field.into(),
            what: what.into(),
        }
    }

    fn num(&self, v: &Spanned<Num>, field: &str, rule: Rule) -> Result<f64, ScenarioError> {
        rule.check(v.get_ref().0)
            .map_err(|what| self.at(v.span(), field, what))
    }

    fn opt(
        &self,
        v: Option<&Spanned<Num>>,
        field: &str,
        rule: Rule,
        default: f64,
    ) -> Result<f64, ScenarioError> {
        v.map_or(Ok(default), |v| self.num(v, field, rule))
    }

    /// A parser error with its position and, when it can be found, the field path at it.
    fn toml_error(&self, e: &toml::de::Error) -> ScenarioError {
        let what = e.message().trim_end().to_owned();
        let Some(span) = e.span() else {
            return ScenarioError::Toml {
                file: self.file.to_owned(),
                what,
            };
        };
        let (line, col) = self.line_col(span.start);
        match field_at(self.text, &span) {
            Some(field) => ScenarioError::Invalid {
                file: self.file.to_owned(),
                line,
                col,
                field,
                what,
            },
            None => ScenarioError::Syntax {
                file: self.file.to_owned(),
                line,
                col,
                what,
            },
        }
    }
}

/// The path (`followers[1].mass`) of the innermost key or value whose span holds `target`;
/// `None` if the text is not valid TOML.
fn field_at(text: &str, target: &Range<usize>) -> Option<String> {
    use toml::de::{DeTable, DeValue};

    fn table(t: &DeTable, prefix: &str, target: &Range<usize>, best: &mut Option<(usize, String)>) {
        for (k, v) in t {
            let path = join(prefix, k.get_ref());
            consider(&k.span(), &path, target, best);
            value(v, &path, target, best);
        }
    }
    fn value(
        v: &Spanned<DeValue>,
        path: &str,
        target: &Range<usize>,
        best: &mut Option<(usize, String)>,
    ) {
        consider(&v.span(), path, target, best);
        match v.get_ref() {
            DeValue::Table(t) => table(t, path, target, best),
            DeValue::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    value(e, &format!("{path}[{i}]"), target, best);
                }
            }
            _ => {}
        }
    }
    // Children are visited after their parent, so on equal spans (an array of tables and its
    // first element share the header) the deeper path wins.
    fn consider(
        span: &Range<usize>,
        path: &str,
        target: &Range<usize>,
        best: &mut Option<(usize, String)>,
    ) {
        if span.start <= target.start
            && target.end <= span.end
            && best.as_ref().is_none_or(|b| span.len() <= b.0)
        {
            *best = Some((span.len(), path.to_owned()));
        }
    }

    let doc = DeTable::parse(text).ok()?;
    let mut best = None;
    table(doc.get_ref(), "", target, &mut best);
    best.map(|b| b.1)
}

fn pose_of(p: &[Num; 3]) -> Pose {
    Pose {
        x: p[0].0,
        y: p[1].0,
        theta: p[2].0,
    }
}

fn pose_array(p: Pose) -> [f64; 3] {
    [p.x, p.y, p.theta]
}

/// The pose exactly in the slot `(l_d, phi_d)` of `parent`, with the parent's heading:
/// `p = p_L + R(theta_L) [l_d cos(phi_d); l_d sin(phi_d)]`.
fn slot_pose(parent: Pose, l_d: f64, phi_d: f64) -> Pose {
    let (s, c) = parent.theta.sin_cos();
    let (lx, ly) = (l_d * phi_d.cos(), l_d * phi_d.sin());
    Pose {
        x: parent.x + c * lx - s * ly,
        y: parent.y + s * lx + c * ly,
        theta: parent.theta,
    }
}

/// The separation and bearing `(l, phi)` of `own` from `parent` (eq 1).
fn measure(own: Pose, parent: Pose) -> (f64, f64) {
    let state = |p: Pose| RobotState {
        x: p.x,
        y: p.y,
        theta: p.theta,
        ..RobotState::default()
    };
    agents::separation_bearing(&state(own), &state(parent))
}

fn parse_level(cx: &Cx, s: &Spanned<String>) -> Result<Level, ScenarioError> {
    match s.get_ref().as_str() {
        "kinematic" => Ok(Level::Kinematic),
        "dynamic" => Ok(Level::Dynamic),
        other => Err(cx.at(
            s.span(),
            "level",
            format!("must be one of kinematic, dynamic; got {other:?}"),
        )),
    }
}

fn parse_scheme(cx: &Cx, s: &Spanned<String>, field: &str) -> Result<Scheme, ScenarioError> {
    match s.get_ref().as_str() {
        "paper" => Ok(Scheme::Paper),
        "corrected" => Ok(Scheme::Corrected),
        "unified" => Ok(Scheme::Unified),
        other => Err(cx.at(
            s.span(),
            field,
            format!("must be one of {}; got {other:?}", Scheme::NAMES),
        )),
    }
}

/// A robot's parents form a cycle: the robots on it, starting from the smallest id, each
/// followed by its parent.
fn find_cycle(parents: &[usize]) -> Option<Vec<usize>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Walking,
        ReachesLeader,
    }
    let mut mark = vec![Mark::New; parents.len()];
    mark[0] = Mark::ReachesLeader;
    for start in 1..parents.len() {
        let mut walk = Vec::new();
        let mut cur = start;
        while mark[cur] == Mark::New {
            mark[cur] = Mark::Walking;
            walk.push(cur);
            cur = parents[cur];
        }
        if mark[cur] == Mark::Walking {
            let at = walk
                .iter()
                .position(|&r| r == cur)
                .expect("cur is on the walk");
            let mut cycle = walk.split_off(at);
            let min = cycle
                .iter()
                .enumerate()
                .min_by_key(|(_, r)| **r)
                .map_or(0, |m| m.0);
            cycle.rotate_left(min);
            return Some(cycle);
        }
        for r in walk {
            mark[r] = Mark::ReachesLeader;
        }
    }
    None
}

/// Robot ids in an order where every parent comes before its followers (breadth first from the
/// leader). `parents` must be free of cycles.
fn parents_first(parents: &[usize]) -> Vec<usize> {
    let mut children = vec![Vec::new(); parents.len()];
    for (id, &p) in parents.iter().enumerate().skip(1) {
        children[p].push(id);
    }
    let mut order = vec![0];
    let mut i = 0;
    while i < order.len() {
        let r = order[i];
        order.extend_from_slice(&children[r]);
        i += 1;
    }
    order
}

// ---------------------------------------------------------------------------------------------
// Resolution
// ---------------------------------------------------------------------------------------------

/// One robot, resolved.
#[derive(Debug, Clone)]
struct Robot {
    pose: Pose,
    body: BodyParams,
    m_hat0: f64,
    i_hat0: f64,
    /// `None` for the leader.
    follow: Option<Follow>,
}

#[derive(Debug, Clone, Copy)]
struct Follow {
    parent: usize,
    l_d: f64,
    phi_d: f64,
    scheme: Scheme,
    /// The link from the parent [steps].
    link: LinkModel,
    stale: Stale,
}

/// A robot's own body fields, each overriding `[robot]`.
#[derive(Clone, Copy)]
struct BodyFields<'a> {
    mass: Option<&'a Spanned<Num>>,
    inertia: Option<&'a Spanned<Num>>,
    mass_estimate: Option<&'a Spanned<Num>>,
    inertia_estimate: Option<&'a Spanned<Num>>,
}

impl BodyFields<'_> {
    const NONE: BodyFields<'static> = BodyFields {
        mass: None,
        inertia: None,
        mass_estimate: None,
        inertia_estimate: None,
    };
}

/// `[robot]`, resolved.
struct RobotDefaults {
    body: BodyParams,
    factors: Vec<f64>,
}

impl RobotDefaults {
    fn resolve(cx: &Cx, r: &RawRobot) -> Result<Self, ScenarioError> {
        let d = BodyParams::default();
        let body = BodyParams {
            mass: cx.opt(r.mass.as_ref(), "robot.mass", Rule::Positive, d.mass)?,
            inertia: cx.opt(
                r.inertia.as_ref(),
                "robot.inertia",
                Rule::Positive,
                d.inertia,
            )?,
            wheel_radius: cx.opt(
                r.wheel_radius.as_ref(),
                "robot.wheel_radius",
                Rule::Positive,
                d.wheel_radius,
            )?,
            half_track: cx.opt(
                r.half_track.as_ref(),
                "robot.half_track",
                Rule::Positive,
                d.half_track,
            )?,
        };
        let factors = match &r.estimate_factors {
            None => DEFAULT_FACTORS.to_vec(),
            Some(list) if list.get_ref().is_empty() => {
                return Err(cx.at(
                    list.span(),
                    "robot.estimate_factors",
                    "must hold at least one factor, got an empty list",
                ));
            }
            Some(list) => list
                .get_ref()
                .iter()
                .enumerate()
                .map(|(i, f)| cx.num(f, &format!("robot.estimate_factors[{i}]"), Rule::Positive))
                .collect::<Result<_, _>>()?,
        };
        Ok(Self { body, factors })
    }

    /// Robot `i`'s body and initial estimates `(m^0, I^0)`.
    fn robot(
        &self,
        cx: &Cx,
        i: usize,
        at: &str,
        own: BodyFields,
    ) -> Result<(BodyParams, f64, f64), ScenarioError> {
        let mass = cx.opt(own.mass, &join(at, "mass"), Rule::Positive, self.body.mass)?;
        let inertia = cx.opt(
            own.inertia,
            &join(at, "inertia"),
            Rule::Positive,
            self.body.inertia,
        )?;
        let f = self.factors[i % self.factors.len()];
        let m_hat0 = cx.opt(
            own.mass_estimate,
            &join(at, "mass_estimate"),
            Rule::Positive,
            f * mass,
        )?;
        let i_hat0 = cx.opt(
            own.inertia_estimate,
            &join(at, "inertia_estimate"),
            Rule::Positive,
            f * inertia,
        )?;
        let body = BodyParams {
            mass,
            inertia,
            ..self.body
        };
        Ok((body, m_hat0, i_hat0))
    }
}

/// `[gains]`, resolved.
struct Gains {
    leader: KanayamaGains,
    follower: FollowerGains,
    mrac: MracParams,
}

impl Gains {
    fn resolve(cx: &Cx, g: &RawGains) -> Result<Self, ScenarioError> {
        let switching = g.switching.resolve(cx, "gains.switching")?;
        if switching.w_lo > switching.w_hi {
            let span = g
                .switching
                .w_lo
                .as_ref()
                .or(g.switching.w_hi.as_ref())
                .map(Spanned::span);
            return Err(cx.at(
                span.unwrap_or_default(),
                "gains.switching.w_lo",
                format!(
                    "must not exceed w_hi = {} (the hysteresis band is w_lo ..= w_hi), got {}",
                    switching.w_hi, switching.w_lo
                ),
            ));
        }
        let mrac = g.mrac.resolve(cx, "gains.mrac")?;
        if mrac.proj_lo > 1.0 {
            let span = g.mrac.proj_lo.as_ref().map(Spanned::span);
            return Err(cx.at(
                span.unwrap_or_default(),
                "gains.mrac.proj_lo",
                format!(
                    "must be at most 1 (a fraction of the initial value), got {}",
                    mrac.proj_lo
                ),
            ));
        }
        if mrac.proj_hi < 1.0 {
            let span = g.mrac.proj_hi.as_ref().map(Spanned::span);
            return Err(cx.at(
                span.unwrap_or_default(),
                "gains.mrac.proj_hi",
                format!(
                    "must be at least 1 (a multiple of the initial value), got {}",
                    mrac.proj_hi
                ),
            ));
        }
        Ok(Self {
            leader: g.leader.resolve(cx, "gains.leader")?,
            follower: FollowerGains {
                case1: g.case1.resolve(cx, "gains.case1")?,
                paper: g.paper.resolve(cx, "gains.paper")?,
                c2: g.c2.resolve(cx, "gains.c2")?,
                unified: g.unified.resolve(cx, "gains.unified")?,
                switching,
            },
            mrac,
        })
    }
}

impl RawPath {
    /// `(name, span)` of every field present in the file, `kind` aside.
    fn present(&self) -> Vec<(&'static str, Range<usize>)> {
        let nums = [
            ("x0", &self.x0),
            ("y0", &self.y0),
            ("theta0", &self.theta0),
            ("v", &self.v),
            ("w", &self.w),
            ("cx", &self.cx),
            ("cy", &self.cy),
            ("a", &self.a),
            ("period", &self.period),
            ("corner_radius", &self.corner_radius),
        ];
        let mut out: Vec<_> = nums
            .into_iter()
            .filter_map(|(name, v)| v.as_ref().map(|v| (name, v.span())))
            .collect();
        if let Some(p) = &self.points {
            out.push(("points", p.span()));
        }
        out
    }

    /// The path, its fields checked against its kind and by [`Path::sampler`]. `start` is the
    /// leader's pose, the default start of a line or a circle and centre of a figure-eight.
    fn resolve(
        &self,
        cx: &Cx,
        span: &Range<usize>,
        at: &str,
        start: Option<Pose>,
    ) -> Result<Path, ScenarioError> {
        let kind = self.kind.as_ref().map_or("line", |k| k.get_ref().as_str());
        let takes: &[&str] = match kind {
            "line" => &["x0", "y0", "theta0", "v"],
            "circle" => &["x0", "y0", "theta0", "v", "w"],
            "figure-eight" => &["cx", "cy", "a", "period"],
            "polyline" => &["points", "v", "corner_radius"],
            other => {
                let span = self
                    .kind
                    .as_ref()
                    .map_or_else(|| span.clone(), Spanned::span);
                return Err(cx.at(
                    span,
                    join(at, "kind"),
                    format!("must be one of line, circle, figure-eight, polyline; got {other:?}"),
                ));
            }
        };
        if let Some((name, field_span)) =
            self.present().into_iter().find(|(n, _)| !takes.contains(n))
        {
            return Err(cx.at(
                field_span,
                join(at, name),
                format!(
                    "is not a parameter of a {kind} path, which takes {}",
                    takes.join(", ")
                ),
            ));
        }
        let s = start.unwrap_or_default();
        let get =
            |v: &Option<Spanned<Num>>, default: f64| v.as_ref().map_or(default, |v| v.get_ref().0);
        let need = |v: &Option<Spanned<Num>>, name: &str| {
            v.as_ref().map(|v| v.get_ref().0).ok_or_else(|| {
                cx.at(
                    span.clone(),
                    join(at, name),
                    format!("missing; a {kind} path needs it"),
                )
            })
        };
        let path = match kind {
            "line" => Path::Line {
                x0: get(&self.x0, s.x),
                y0: get(&self.y0, s.y),
                theta0: get(&self.theta0, s.theta),
                v: get(&self.v, DEFAULT_SPEED),
            },
            "circle" => Path::Circle {
                x0: get(&self.x0, s.x),
                y0: get(&self.y0, s.y),
                theta0: get(&self.theta0, s.theta),
                v: get(&self.v, DEFAULT_SPEED),
                w: need(&self.w, "w")?,
            },
            "figure-eight" => Path::FigureEight {
                cx: get(&self.cx, s.x),
                cy: get(&self.cy, s.y),
                a: need(&self.a, "a")?,
                period: need(&self.period, "period")?,
            },
            _ => Path::Polyline {
                points: self
                    .points
                    .as_ref()
                    .ok_or_else(|| {
                        cx.at(
                            span.clone(),
                            join(at, "points"),
                            "missing; a polyline path needs it",
                        )
                    })?
                    .get_ref()
                    .iter()
                    .map(|p| [p[0].0, p[1].0])
                    .collect(),
                v: get(&self.v, DEFAULT_SPEED),
                corner_radius: get(&self.corner_radius, 0.0),
            },
        };
        path.sampler().map_err(|e| match e {
            PathError::Bad { field, what, value } => {
                let field_span = self
                    .present()
                    .into_iter()
                    .find(|(n, _)| *n == field)
                    .map(|p| p.1);
                cx.at(
                    field_span.unwrap_or_else(|| span.clone()),
                    join(at, field),
                    format!("{what}, got {value}"),
                )
            }
            PathError::Polyline => {
                let field_span = self
                    .points
                    .as_ref()
                    .map_or_else(|| span.clone(), Spanned::span);
                cx.at(field_span, join(at, "points"), e.to_string())
            }
        })?;
        Ok(path)
    }
}

// ---------------------------------------------------------------------------------------------
// Links
// ---------------------------------------------------------------------------------------------

/// The step a run's links count in, and the longest delay worth keeping.
#[derive(Debug, Clone, Copy)]
struct Clock {
    /// Step [s].
    dt: f64,
    /// Longest delay kept [steps]: the run's length plus one, since a message delayed more
    /// never arrives within the run either.
    limit: u64,
}

impl Clock {
    /// `d` in whole steps: `round(d / dt)`, cut at `limit`. `d` must not be negative.
    fn round(self, d: Dur) -> u64 {
        self.cut(d.steps(self.dt).round())
    }

    /// `d` in whole steps, rounded up, cut at `limit`. `d` must not be negative.
    fn ceil(self, d: Dur) -> u64 {
        self.cut(d.steps(self.dt).ceil())
    }

    fn cut(self, steps: f64) -> u64 {
        if steps >= self.limit as f64 {
            self.limit
        } else {
            steps as u64
        }
    }
}

/// `ceil(latency + J)` steps, J the jitter's bound (see [`RawLink::max_delay`]), at least the
/// latency and cut at `limit`.
fn default_max_delay(latency: u64, jitter: Jitter, limit: u64) -> u64 {
    let tail = match jitter {
        Jitter::None => 0.0,
        Jitter::Uniform { max } => max,
        Jitter::Normal { std } => 6.0 * std,
        Jitter::Pareto { scale, shape } => scale * (1000f64.powf(1.0 / shape) - 1.0),
    };
    let m = (latency as f64 + tail).ceil();
    if m >= limit as f64 {
        limit.max(latency)
    } else {
        // NaN (a zero scale with an infinite quantile) casts to 0: no tail.
        (m as u64).max(latency)
    }
}

fn check_dur(cx: &Cx, v: &Spanned<Dur>, field: &str) -> Result<Dur, ScenarioError> {
    let d = *v.get_ref();
    if d.value >= 0.0 {
        Ok(d)
    } else {
        Err(cx.at(
            v.span(),
            field,
            format!("must be zero or positive, got {d}"),
        ))
    }
}

fn parse_stale(s: &str) -> Result<Stale, String> {
    match s {
        "hold" => Ok(Stale::Hold),
        "predict" => Ok(Stale::Predict),
        other => Err(format!("must be one of hold, predict; got {other:?}")),
    }
}

/// The `kind` of a tagged table (jitter, loss), checked: given, one of `kinds` (each with the
/// fields it takes), and every `present` field taken by it.
fn check_kind<'a>(
    cx: &Cx,
    span: &Range<usize>,
    at: &str,
    what: &str,
    kind: Option<&'a Spanned<String>>,
    kinds: &[(&str, &[&str])],
    present: &[(&str, Range<usize>)],
) -> Result<&'a str, ScenarioError> {
    let names: Vec<&str> = kinds.iter().map(|k| k.0).collect();
    let Some(kind) = kind else {
        return Err(cx.at(
            span.clone(),
            join(at, "kind"),
            format!("missing; one of {}", names.join(", ")),
        ));
    };
    let Some((_, takes)) = kinds.iter().find(|k| k.0 == kind.get_ref()) else {
        return Err(cx.at(
            kind.span(),
            join(at, "kind"),
            format!(
                "must be one of {}; got {:?}",
                names.join(", "),
                kind.get_ref()
            ),
        ));
    };
    if let Some((name, field_span)) = present.iter().find(|(n, _)| !takes.contains(n)) {
        let takes = if takes.is_empty() {
            "no parameters".to_owned()
        } else {
            takes.join(", ")
        };
        return Err(cx.at(
            field_span.clone(),
            join(at, name),
            format!(
                "is not a parameter of a {} {what}, which takes {takes}",
                kind.get_ref()
            ),
        ));
    }
    Ok(kind.get_ref().as_str())
}

impl RawJitter {
    fn resolve(
        &self,
        cx: &Cx,
        span: &Range<usize>,
        at: &str,
        clock: Clock,
    ) -> Result<Jitter, ScenarioError> {
        let durs = [
            ("max", &self.max),
            ("std", &self.std),
            ("scale", &self.scale),
        ];
        let mut present: Vec<_> = durs
            .iter()
            .filter_map(|(n, v)| v.as_ref().map(|v| (*n, v.span())))
            .collect();
        if let Some(v) = &self.shape {
            present.push(("shape", v.span()));
        }
        let kinds: &[(&str, &[&str])] = &[
            ("none", &[]),
            ("uniform", &["max"]),
            ("normal", &["std"]),
            ("pareto", &["scale", "shape"]),
        ];
        let kind = check_kind(cx, span, at, "jitter", self.kind.as_ref(), kinds, &present)?;
        let need = |v: &Option<Spanned<Dur>>, name: &str| {
            let field = join(at, name);
            let v = v.as_ref().ok_or_else(|| {
                cx.at(
                    span.clone(),
                    &field,
                    format!("missing; a {kind} jitter needs it"),
                )
            })?;
            Ok::<_, ScenarioError>(check_dur(cx, v, &field)?.steps(clock.dt))
        };
        Ok(match kind {
            "none" => Jitter::None,
            "uniform" => Jitter::Uniform {
                max: need(&self.max, "max")?,
            },
            "normal" => Jitter::Normal {
                std: need(&self.std, "std")?,
            },
            _ => Jitter::Pareto {
                scale: need(&self.scale, "scale")?,
                shape: cx.opt(
                    self.shape.as_ref(),
                    &join(at, "shape"),
                    Rule::Positive,
                    DEFAULT_PARETO_SHAPE,
                )?,
            },
        })
    }
}

impl RawLoss {
    fn resolve(&self, cx: &Cx, span: &Range<usize>, at: &str) -> Result<Loss, ScenarioError> {
        let nums = [
            ("p", &self.p),
            ("p_gb", &self.p_gb),
            ("p_bg", &self.p_bg),
            ("loss_good", &self.loss_good),
            ("loss_bad", &self.loss_bad),
        ];
        let present: Vec<_> = nums
            .iter()
            .filter_map(|(n, v)| v.as_ref().map(|v| (*n, v.span())))
            .collect();
        let kinds: &[(&str, &[&str])] = &[
            ("none", &[]),
            ("bernoulli", &["p"]),
            (
                "gilbert-elliott",
                &["p_gb", "p_bg", "loss_good", "loss_bad"],
            ),
        ];
        let kind = check_kind(cx, span, at, "loss", self.kind.as_ref(), kinds, &present)?;
        let need = |v: &Option<Spanned<Num>>, name: &str| {
            let field = join(at, name);
            let v = v.as_ref().ok_or_else(|| {
                cx.at(
                    span.clone(),
                    &field,
                    format!("missing; a {kind} loss needs it"),
                )
            })?;
            cx.num(v, &field, Rule::Probability)
        };
        let opt = |v: &Option<Spanned<Num>>, name: &str, default: f64| {
            cx.opt(v.as_ref(), &join(at, name), Rule::Probability, default)
        };
        Ok(match kind {
            "none" => Loss::None,
            "bernoulli" => Loss::Bernoulli {
                p: need(&self.p, "p")?,
            },
            _ => Loss::GilbertElliott {
                p_gb: need(&self.p_gb, "p_gb")?,
                p_bg: need(&self.p_bg, "p_bg")?,
                loss_good: opt(&self.loss_good, "loss_good", 0.0)?,
                loss_bad: opt(&self.loss_bad, "loss_bad", 1.0)?,
            },
        })
    }
}

/// One link's fields as written, checked and in steps, before defaults; a follower's own are
/// laid over `[network]` field by field.
#[derive(Debug, Clone, Default)]
struct LinkFields {
    latency: Option<u64>,
    jitter: Option<Jitter>,
    loss: Option<Loss>,
    reorder: Option<bool>,
    stale: Option<Stale>,
    /// With its span and field path, for the error when it is below the latency.
    max_delay: Option<(u64, Range<usize>, String)>,
}

impl RawLink {
    fn resolve(&self, cx: &Cx, at: &str, clock: Clock) -> Result<LinkFields, ScenarioError> {
        let latency = self
            .latency
            .as_ref()
            .map(|v| check_dur(cx, v, &join(at, "latency")).map(|d| clock.round(d)))
            .transpose()?;
        let jitter = self
            .jitter
            .as_ref()
            .map(|j| {
                j.get_ref()
                    .resolve(cx, &j.span(), &join(at, "jitter"), clock)
            })
            .transpose()?;
        let loss = self
            .loss
            .as_ref()
            .map(|l| l.get_ref().resolve(cx, &l.span(), &join(at, "loss")))
            .transpose()?;
        let stale = self
            .stale
            .as_ref()
            .map(|s| {
                parse_stale(s.get_ref()).map_err(|what| cx.at(s.span(), join(at, "stale"), what))
            })
            .transpose()?;
        let max_delay = self
            .max_delay
            .as_ref()
            .map(|v| {
                let field = join(at, "max_delay");
                check_dur(cx, v, &field).map(|d| (clock.ceil(d), v.span(), field))
            })
            .transpose()?;
        Ok(LinkFields {
            latency,
            jitter,
            loss,
            reorder: self.reorder,
            stale,
            max_delay,
        })
    }
}

/// The command line's link overrides, checked and in steps.
#[derive(Debug, Clone, Default)]
struct LinkOverrides {
    latency: Option<u64>,
    jitter: Option<Jitter>,
    loss: Option<Loss>,
    reorder: bool,
    stale: Option<Stale>,
}

impl LinkOverrides {
    fn new(ov: &Overrides, clock: Clock) -> Result<Self, ScenarioError> {
        let bad = |flag, what| ScenarioError::Override { flag, what };
        let dur = |flag: &'static str, text: &str| {
            let d = Dur::parse(text).map_err(|what| bad(flag, what))?;
            if d.value >= 0.0 {
                Ok(d)
            } else {
                Err(bad(flag, format!("must be zero or positive, got {d}")))
            }
        };
        let latency = ov
            .latency
            .as_deref()
            .map(|t| dur("latency", t).map(|d| clock.round(d)))
            .transpose()?;
        let jitter = match (&ov.jitter, &ov.jitter_dist) {
            (None, None) => None,
            (None, Some(_)) => {
                return Err(bad(
                    "jitter-dist",
                    "needs --jitter, the scale of the distribution".to_owned(),
                ));
            }
            (Some(t), dist) => {
                let scale = dur("jitter", t)?.steps(clock.dt);
                Some(match dist.as_deref().unwrap_or("normal") {
                    "uniform" => Jitter::Uniform { max: scale },
                    "normal" => Jitter::Normal { std: scale },
                    "pareto" => Jitter::Pareto {
                        scale,
                        shape: DEFAULT_PARETO_SHAPE,
                    },
                    other => {
                        return Err(bad(
                            "jitter-dist",
                            format!("must be one of uniform, normal, pareto; got {other:?}"),
                        ));
                    }
                })
            }
        };
        let loss = ov
            .loss
            .map(|p| {
                Rule::Probability
                    .check(p)
                    .map(|p| Loss::Bernoulli { p })
                    .map_err(|what| bad("loss", what))
            })
            .transpose()?;
        let stale = ov
            .stale
            .as_deref()
            .map(|s| parse_stale(s).map_err(|what| bad("stale", what)))
            .transpose()?;
        Ok(Self {
            latency,
            jitter,
            loss,
            reorder: ov.reorder,
            stale,
        })
    }
}

/// How a run's links resolve: its clock, `[network]` and the command line's overrides.
struct Net {
    clock: Clock,
    default: LinkFields,
    ov: LinkOverrides,
}

impl Net {
    /// Robot `id`'s link and stale policy: its own fields laid over `[network]`, the command
    /// line over both, then the defaults.
    fn link(
        &self,
        cx: &Cx,
        id: usize,
        own: &LinkFields,
    ) -> Result<(LinkModel, Stale), ScenarioError> {
        let (d, ov) = (&self.default, &self.ov);
        let delay = ov.latency.or(own.latency).or(d.latency).unwrap_or(0);
        let jitter = ov.jitter.or(own.jitter).or(d.jitter).unwrap_or_default();
        let loss = ov.loss.or(own.loss).or(d.loss).unwrap_or_default();
        let reorder = ov.reorder || own.reorder.or(d.reorder).unwrap_or(false);
        let stale = ov.stale.or(own.stale).or(d.stale).unwrap_or_default();
        let written = own
            .max_delay
            .as_ref()
            .or(d.max_delay.as_ref())
            .filter(|_| ov.latency.is_none() && ov.jitter.is_none());
        let max_delay = match written {
            Some((m, _, _)) if *m >= delay => *m,
            Some((m, span, field)) => {
                return Err(cx.at(
                    span.clone(),
                    field,
                    format!(
                        "must be at least the latency; robot {id} has {delay} steps of latency \
                         and {m} steps of max_delay"
                    ),
                ));
            }
            None => default_max_delay(delay, jitter, self.clock.limit),
        };
        let link = LinkModel {
            delay,
            jitter,
            loss,
            reorder,
            max_delay,
        };
        Ok((link, stale))
    }
}

/// Checks the overrides on their own, so that a bad one is reported as the command line's.
fn check_overrides(ov: &Overrides) -> Result<(), ScenarioError> {
    let bad = |flag, what| ScenarioError::Override { flag, what };
    if let Some(d) = ov.duration {
        Rule::Positive
            .check(d)
            .map_err(|what| bad("duration", what))?;
    }
    if let Some(dt) = ov.dt {
        Rule::Positive.check(dt).map_err(|what| bad("dt", what))?;
    }
    if let Some(seed) = ov.seed
        && i64::try_from(seed).is_err()
    {
        return Err(bad(
            "seed",
            format!(
                "must be at most {} (TOML integers are signed), got {seed}",
                i64::MAX
            ),
        ));
    }
    if let Some(n) = ov.followers
        && !(1..MAX_ROBOTS).contains(&n)
    {
        return Err(bad(
            "followers",
            format!("must be 1 ..= {}, got {n}", MAX_ROBOTS - 1),
        ));
    }
    Ok(())
}

/// Validates the raw file with the overrides and builds the run and the resolved file.
fn build(cx: &Cx, raw: &RawScenario, ov: &Overrides) -> Result<Loaded, ScenarioError> {
    let scenario = validate(cx, raw, ov)?;
    Ok(Loaded {
        spec: scenario.spec(),
        resolved_toml: scenario.resolved_toml(cx.file),
    })
}

/// A scenario after validation: every value present and allowed, the overrides applied.
struct Scenario {
    name: String,
    description: String,
    duration: f64,
    dt: f64,
    steps: u64,
    level: Level,
    /// The top-level scheme (each follower holds its own in [`Follow`]).
    scheme: Scheme,
    seed: u64,
    path: Path,
    /// The leader first, then robots 1 ..= n.
    robots: Vec<Robot>,
    defaults: RobotDefaults,
    gains: Gains,
    saturation: Saturation,
    settle_l_frac: f64,
    settle_phi: f64,
    band_l_frac: f64,
    band_phi: f64,
}

/// Checks the raw file and the overrides, filling in every default.
fn validate(cx: &Cx, raw: &RawScenario, ov: &Overrides) -> Result<Scenario, ScenarioError> {
    check_overrides(ov)?;

    let name = match &raw.name {
        Some(n) => {
            let s = n.get_ref();
            if s.is_empty() || s.contains(['/', '\\']) || s.chars().any(char::is_control) {
                return Err(cx.at(
                    n.span(),
                    "name",
                    format!(
                        "must be non-empty, without `/`, `\\` or control characters; got {s:?}"
                    ),
                ));
            }
            s.clone()
        }
        None => FsPath::new(cx.file)
            .file_stem()
            .and_then(|s| s.to_str())
            .filter(|s| !s.is_empty())
            .unwrap_or("scenario")
            .to_owned(),
    };
    let description = raw.description.clone().unwrap_or_default();

    let duration = cx.opt(
        raw.duration.as_ref(),
        "duration",
        Rule::Positive,
        DEFAULT_DURATION,
    )?;
    let dt = cx.opt(raw.dt.as_ref(), "dt", Rule::Positive, DEFAULT_DT)?;
    let (duration, dt) = (ov.duration.unwrap_or(duration), ov.dt.unwrap_or(dt));
    let steps = (duration / dt).round();
    if steps < 1.0 {
        let what = format!("must be at least half a step (dt = {dt} s), got {duration}");
        return Err(match (ov.duration, &raw.duration) {
            (Some(_), _) => ScenarioError::Override {
                flag: "duration",
                what,
            },
            (None, Some(d)) => cx.at(d.span(), "duration", what),
            (None, None) => cx.missing(
                "duration",
                format!("the default, {DEFAULT_DURATION} s, {what}"),
            ),
        });
    }
    let steps = steps as u64;

    let level = raw
        .level
        .as_ref()
        .map_or(Ok(Level::Dynamic), |s| parse_level(cx, s))?;
    let level = ov.level.unwrap_or(level);
    let file_scheme = raw
        .scheme
        .as_ref()
        .map_or(Ok(Scheme::Unified), |s| parse_scheme(cx, s, "scheme"))?;
    let scheme = ov.scheme.unwrap_or(file_scheme);
    let seed = match &raw.seed {
        Some(s) => u64::try_from(*s.get_ref()).map_err(|_| {
            cx.at(
                s.span(),
                "seed",
                format!("must be an integer >= 0, got {}", s.get_ref()),
            )
        })?,
        None => 0,
    };
    let seed = ov.seed.unwrap_or(seed);

    let defaults = RobotDefaults::resolve(cx, &raw.robot)?;
    let gains = Gains::resolve(cx, &raw.gains)?;
    let saturation = Saturation {
        v_max: raw
            .saturation
            .v_max
            .as_ref()
            .map(|v| cx.num(v, "saturation.v_max", Rule::Positive))
            .transpose()?,
        w_max: raw
            .saturation
            .w_max
            .as_ref()
            .map(|v| cx.num(v, "saturation.w_max", Rule::Positive))
            .transpose()?,
    };
    let m = &raw.metrics;
    let settle_l_frac = cx.opt(
        m.settle_l_frac.as_ref(),
        "metrics.settle_l_frac",
        Rule::Positive,
        DEFAULT_SETTLE,
    )?;
    let settle_phi = cx.opt(
        m.settle_phi.as_ref(),
        "metrics.settle_phi",
        Rule::Positive,
        DEFAULT_SETTLE,
    )?;
    let band_l_frac = cx.opt(
        m.band_l_frac.as_ref(),
        "metrics.band_l_frac",
        Rule::Positive,
        DEFAULT_BAND,
    )?;
    let band_phi = cx.opt(
        m.band_phi.as_ref(),
        "metrics.band_phi",
        Rule::Positive,
        DEFAULT_BAND,
    )?;

    let clock = Clock {
        dt,
        limit: steps + 1,
    };
    let net = Net {
        clock,
        default: raw.network.resolve(cx, "network", clock)?,
        ov: LinkOverrides::new(ov, clock)?,
    };

    let (path, leader) = resolve_leader(cx, raw.leader.as_ref(), &defaults)?;
    let mut robots = vec![leader];

    // The followers.
    match (&raw.followers, &raw.formation) {
        (Some(_), Some(f)) => {
            return Err(cx.at(
                f.span(),
                "formation",
                "give either [[followers]] or [formation], not both",
            ));
        }
        (None, None) => {
            return Err(cx.missing(
                "followers",
                "a scenario needs its followers: [[followers]] tables, a [formation] table, or \
                 `followers = []` for a leader alone",
            ));
        }
        (Some(list), None) => {
            if ov.followers.is_some() {
                return Err(ScenarioError::Override {
                    flag: "followers",
                    what: format!(
                        "only applies to a scenario with a [formation] table; {} lists its \
                         followers in [[followers]]",
                        cx.file
                    ),
                });
            }
            listed_followers(cx, list, &defaults, scheme, ov.scheme, &net, &mut robots)?;
        }
        (None, Some(f)) => {
            formation_followers(cx, f, ov.followers, &defaults, scheme, &net, &mut robots)?;
        }
    }

    Ok(Scenario {
        name,
        description,
        duration,
        dt,
        steps,
        level,
        scheme,
        seed,
        path,
        robots,
        defaults,
        gains,
        saturation,
        settle_l_frac,
        settle_phi,
        band_l_frac,
        band_phi,
    })
}

/// The leader's reference path and the leader itself, robot 0.
fn resolve_leader(
    cx: &Cx,
    raw: Option<&Spanned<RawLeader>>,
    defaults: &RobotDefaults,
) -> Result<(Path, Robot), ScenarioError> {
    let empty = RawLeader::default();
    let (leader, leader_span) = raw.map_or((&empty, 0..0), |l| (l.get_ref(), l.span()));
    let given_pose = leader.pose.as_ref().map(pose_of);
    let path = match &leader.path {
        Some(p) => p
            .get_ref()
            .resolve(cx, &p.span(), "leader.path", given_pose)?,
        None => RawPath::default().resolve(cx, &leader_span, "leader.path", given_pose)?,
    };
    let pose = given_pose.unwrap_or_else(|| {
        let r = path.sampler().expect("the path was checked").at(0.0);
        Pose {
            x: r.x,
            y: r.y,
            theta: r.theta,
        }
    });
    let own = BodyFields {
        mass: leader.mass.as_ref(),
        inertia: leader.inertia.as_ref(),
        mass_estimate: leader.mass_estimate.as_ref(),
        inertia_estimate: leader.inertia_estimate.as_ref(),
    };
    let (body, m_hat0, i_hat0) = defaults.robot(cx, 0, "leader", own)?;
    let robot = Robot {
        pose,
        body,
        m_hat0,
        i_hat0,
        follow: None,
    };
    Ok((path, robot))
}

impl Scenario {
    /// The run description every later stage uses.
    fn spec(&self) -> RunSpec {
        let agents = self
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| AgentConfig {
                robot: i as u32,
                dt: self.dt,
                level: self.level,
                role: match r.follow {
                    None => Role::Leader {
                        path: self.path.clone(),
                        gains: self.gains.leader,
                    },
                    Some(f) => Role::Follower {
                        parent: f.parent as u32,
                        l_d: f.l_d,
                        phi_d: f.phi_d,
                        scheme: f.scheme,
                        gains: self.gains.follower,
                    },
                },
                saturation: self.saturation,
                mrac: self.gains.mrac,
                m_hat0: r.m_hat0,
                i_hat0: r.i_hat0,
                link: r.follow.map_or_else(LinkModel::default, |f| f.link),
                stale: r.follow.map_or_else(Stale::default, |f| f.stale),
                seed: self.seed,
            })
            .collect();
        RunSpec {
            name: self.name.clone(),
            dt: self.dt,
            steps: self.steps,
            seed: self.seed,
            plant: PlantConfig {
                dt: self.dt,
                level: self.level,
                bodies: self.robots.iter().map(|r| r.body).collect(),
                initial: self.robots.iter().map(|r| r.pose).collect(),
            },
            agents,
            settle_l_frac: self.settle_l_frac,
            settle_phi: self.settle_phi,
            band_l_frac: self.band_l_frac,
            band_phi: self.band_phi,
        }
    }

    /// The scenario as a TOML file with every value written out.
    fn resolved_toml(&self, file: &str) -> String {
        let leader = &self.robots[0];
        let (gains, body) = (&self.gains, &self.defaults.body);
        let resolved = Resolved {
            name: self.name.clone(),
            description: self.description.clone(),
            duration: self.duration,
            dt: self.dt,
            level: self.level,
            scheme: self.scheme,
            seed: self.seed,
            leader: ResolvedLeader {
                pose: pose_array(leader.pose),
                mass: leader.body.mass,
                inertia: leader.body.inertia,
                mass_estimate: leader.m_hat0,
                inertia_estimate: leader.i_hat0,
                path: self.path.clone(),
            },
            followers: self
                .robots
                .iter()
                .filter_map(|r| {
                    r.follow.map(|f| ResolvedFollower {
                        parent: f.parent as u32,
                        l_d: f.l_d,
                        phi_d: f.phi_d,
                        pose: pose_array(r.pose),
                        scheme: f.scheme,
                        mass: r.body.mass,
                        inertia: r.body.inertia,
                        mass_estimate: r.m_hat0,
                        inertia_estimate: r.i_hat0,
                        link: ResolvedLink::new(&f.link, f.stale),
                    })
                })
                .collect(),
            robot: ResolvedRobot {
                mass: body.mass,
                inertia: body.inertia,
                wheel_radius: body.wheel_radius,
                half_track: body.half_track,
                estimate_factors: self.defaults.factors.clone(),
            },
            gains: ResolvedGains {
                leader: gains.leader,
                case1: gains.follower.case1,
                paper: gains.follower.paper,
                c2: gains.follower.c2,
                unified: gains.follower.unified,
                switching: gains.follower.switching,
                mrac: gains.mrac,
            },
            saturation: self.saturation,
            metrics: ResolvedMetrics {
                settle_l_frac: self.settle_l_frac,
                settle_phi: self.settle_phi,
                band_l_frac: self.band_l_frac,
                band_phi: self.band_phi,
            },
        };
        // Seeds are checked to fit an i64 and every number is finite, so this cannot fail.
        let body = toml::to_string(&resolved).expect("a resolved scenario serialises");
        format!(
            "# Scenario `{}`, resolved from {file}: every default filled in, every expression\n\
             # evaluated, the command-line overrides applied. Loading this file gives the same\n\
             # run.\n\n{body}",
            self.name
        )
    }
}

/// Robots 1 ..= n from `[[followers]]`, appended to `robots` (which holds the leader).
fn listed_followers(
    cx: &Cx,
    list: &Spanned<Vec<Spanned<RawFollower>>>,
    defaults: &RobotDefaults,
    scheme: Scheme,
    scheme_override: Option<Scheme>,
    net: &Net,
    robots: &mut Vec<Robot>,
) -> Result<(), ScenarioError> {
    let list = list.get_ref();
    let n = list.len();
    let at = |k: usize| format!("followers[{k}]");
    if n >= MAX_ROBOTS {
        return Err(cx.at(
            list[0].span(),
            "followers",
            format!("at most {} followers, got {n}", MAX_ROBOTS - 1),
        ));
    }

    // The parent graph: every id exists, one leader, no cycle.
    let mut parents = vec![0; n + 1];
    for (k, f) in list.iter().enumerate() {
        let id = k + 1;
        let field = join(&at(k), "parent");
        let range = if n == 0 {
            "0".to_owned()
        } else {
            format!("0 ..= {n}")
        };
        let allowed = format!(
            "a robot id {range} (0 is the leader, k the k-th [[followers]] entry; a scenario has \
             exactly one leader, the [leader] table)"
        );
        let Some(p) = &f.get_ref().parent else {
            return Err(cx.at(
                f.span(),
                field,
                format!("missing; every follower needs a parent: {allowed}"),
            ));
        };
        parents[id] = match p.get_ref() {
            toml::Value::Integer(i) if *i == id as i64 => {
                return Err(cx.at(
                    p.span(),
                    field,
                    format!("is robot {id} itself; a robot cannot follow itself"),
                ));
            }
            toml::Value::Integer(i) => match usize::try_from(*i) {
                Ok(i) if i <= n => i,
                _ => return Err(cx.at(p.span(), field, format!("must be {allowed}, got {i}"))),
            },
            toml::Value::String(s) => {
                return Err(cx.at(
                    p.span(),
                    field,
                    format!("must be {allowed}, got {s:?}; a follower cannot be a second leader"),
                ));
            }
            other => {
                return Err(cx.at(
                    p.span(),
                    field,
                    format!("must be {allowed}, got a {}", other.type_str()),
                ));
            }
        };
    }
    if let Some(cycle) = find_cycle(&parents) {
        let first = cycle[0];
        let chain: Vec<String> = cycle
            .iter()
            .chain([&first])
            .map(ToString::to_string)
            .collect();
        let span = list[first - 1]
            .get_ref()
            .parent
            .as_ref()
            .map_or_else(|| list[first - 1].span(), Spanned::span);
        return Err(cx.at(
            span,
            join(&at(first - 1), "parent"),
            format!(
                "robots {} follow each other in a cycle (each robot -> its parent); every chain of \
                 parents must end at the leader, robot 0",
                chain.join(" -> ")
            ),
        ));
    }

    // Poses and slots, every parent before its followers (a default pose needs the parent's).
    let mut poses: Vec<Option<Pose>> = vec![None; n + 1];
    poses[0] = Some(robots[0].pose);
    let mut slots = vec![(0.0, 0.0); n + 1];
    for id in parents_first(&parents).into_iter().skip(1) {
        let f = &list[id - 1];
        let raw = f.get_ref();
        let field = at(id - 1);
        let parent = poses[parents[id]].expect("parents come first");
        let l_d = raw
            .l_d
            .as_ref()
            .map(|v| cx.num(v, &join(&field, "l_d"), Rule::Positive))
            .transpose()?;
        let phi_d = raw.phi_d.as_ref().map(|v| v.get_ref().0);
        let (pose, l_d, phi_d) = match (raw.pose.as_ref().map(pose_of), l_d, phi_d) {
            (Some(pose), l_d, phi_d) => {
                let (l, phi) = measure(pose, parent);
                let l_d = match l_d {
                    Some(l_d) => l_d,
                    None if l > 0.0 => l,
                    None => {
                        return Err(cx.at(
                            f.span(),
                            join(&field, "l_d"),
                            "missing, and it cannot be taken from the poses: the robot starts on \
                             its parent",
                        ));
                    }
                };
                (pose, l_d, phi_d.unwrap_or(phi))
            }
            (None, Some(l_d), Some(phi_d)) => (slot_pose(parent, l_d, phi_d), l_d, phi_d),
            (None, ..) => {
                return Err(cx.at(
                    f.span(),
                    field,
                    "needs `pose`, or both `l_d` and `phi_d` (it then starts exactly in its slot)",
                ));
            }
        };
        poses[id] = Some(pose);
        slots[id] = (l_d, phi_d);
    }

    for (k, f) in list.iter().enumerate() {
        let id = k + 1;
        let raw = f.get_ref();
        let field = at(k);
        let own_scheme = raw
            .scheme
            .as_ref()
            .map(|s| parse_scheme(cx, s, &join(&field, "scheme")))
            .transpose()?;
        let own = BodyFields {
            mass: raw.mass.as_ref(),
            inertia: raw.inertia.as_ref(),
            mass_estimate: raw.mass_estimate.as_ref(),
            inertia_estimate: raw.inertia_estimate.as_ref(),
        };
        let (body, m_hat0, i_hat0) = defaults.robot(cx, id, &field, own)?;
        let own_link = raw
            .link
            .as_ref()
            .map(|l| l.resolve(cx, &join(&field, "link"), net.clock))
            .transpose()?
            .unwrap_or_default();
        let (link, stale) = net.link(cx, id, &own_link)?;
        robots.push(Robot {
            pose: poses[id].expect("every robot reaches the leader"),
            body,
            m_hat0,
            i_hat0,
            follow: Some(Follow {
                parent: parents[id],
                l_d: slots[id].0,
                phi_d: slots[id].1,
                scheme: scheme_override.or(own_scheme).unwrap_or(scheme),
                link,
                stale,
            }),
        });
    }
    Ok(())
}

/// Robots 1 ..= n from `[formation]`, appended to `robots` (which holds the leader).
fn formation_followers(
    cx: &Cx,
    f: &Spanned<RawFormation>,
    count_override: Option<usize>,
    defaults: &RobotDefaults,
    scheme: Scheme,
    net: &Net,
    robots: &mut Vec<Robot>,
) -> Result<(), ScenarioError> {
    let span = f.span();
    let f = f.get_ref();
    let missing = |name: &str, what: &str| {
        cx.at(
            span.clone(),
            join("formation", name),
            format!("missing; {what}"),
        )
    };
    let kind = f
        .kind
        .as_ref()
        .ok_or_else(|| missing("kind", "one of chain, star, tree"))?;
    let branching = match &f.branching {
        Some(b) if kind.get_ref() != "tree" => {
            return Err(cx.at(
                b.span(),
                "formation.branching",
                "only applies to kind = \"tree\"",
            ));
        }
        Some(b) => match usize::try_from(*b.get_ref()) {
            Ok(v) if v >= 1 => v,
            _ => {
                return Err(cx.at(
                    b.span(),
                    "formation.branching",
                    format!("must be an integer >= 1, got {}", b.get_ref()),
                ));
            }
        },
        None => 2,
    };
    // Parent of robot `id` (>= 1) and the index that picks its bearing.
    let shape: fn(usize, usize) -> (usize, usize) = match kind.get_ref().as_str() {
        "chain" => |id, _| (id - 1, id - 1),
        "star" => |id, _| (0, id - 1),
        "tree" => |id, b| ((id - 1) / b, (id - 1) % b),
        other => {
            return Err(cx.at(
                kind.span(),
                "formation.kind",
                format!("must be one of chain, star, tree; got {other:?}"),
            ));
        }
    };
    let file_count = f
        .followers
        .as_ref()
        .map(|count| match usize::try_from(*count.get_ref()) {
            Ok(c) if (1..MAX_ROBOTS).contains(&c) => Ok(c),
            _ => Err(cx.at(
                count.span(),
                "formation.followers",
                format!("must be 1 ..= {}, got {}", MAX_ROBOTS - 1, count.get_ref()),
            )),
        })
        .transpose()?;
    let n = count_override.or(file_count).ok_or_else(|| {
        let what = format!("the number of followers, 1 ..= {}", MAX_ROBOTS - 1);
        missing("followers", &what)
    })?;
    let l_d = f
        .l_d
        .as_ref()
        .ok_or_else(|| missing("l_d", "the separation [px] of every follower"))?;
    let l_d = cx.num(l_d, "formation.l_d", Rule::Positive)?;
    let phis = f.phi_d.as_ref().ok_or_else(|| {
        missing(
            "phi_d",
            "the bearing [rad] of every follower, or a list of bearings",
        )
    })?;
    if phis.get_ref().0.is_empty() {
        return Err(cx.at(
            phis.span(),
            "formation.phi_d",
            "must hold at least one bearing, got an empty list",
        ));
    }
    let phis = &phis.get_ref().0;
    let offset = f.offset.as_ref().map_or(Pose::default(), pose_of);
    // Every follower of a formation has the [network] link.
    let (link, stale) = net.link(cx, 1, &LinkFields::default())?;

    let mut nominal = vec![robots[0].pose];
    for id in 1..=n {
        let (parent, which) = shape(id, branching);
        let phi_d = phis[which % phis.len()];
        let slot = slot_pose(nominal[parent], l_d, phi_d);
        nominal.push(slot);
        let s = if id % 2 == 1 { 1.0 } else { -1.0 };
        let (body, m_hat0, i_hat0) = defaults.robot(cx, id, "formation", BodyFields::NONE)?;
        robots.push(Robot {
            pose: Pose {
                x: slot.x + s * offset.x,
                y: slot.y + offset.y,
                theta: slot.theta + s * offset.theta,
            },
            body,
            m_hat0,
            i_hat0,
            follow: Some(Follow {
                parent,
                l_d,
                phi_d,
                scheme,
                link,
                stale,
            }),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use agents::Agent;
    use approx::assert_relative_eq;
    use plant::Plant;

    const LABEL: &str = "t.toml";

    fn load(text: &str) -> Result<Loaded, ScenarioError> {
        load_str(LABEL, text, &Overrides::default())
    }

    fn builtin_text(name: &str) -> &'static str {
        BUILTIN.iter().find(|b| b.0 == name).expect("a builtin").2
    }

    /// Asserts that `text` fails at `line` naming `field` and saying `says`.
    #[track_caller]
    fn assert_error(text: &str, line: usize, field: &str, says: &str) {
        let e = load(text).expect_err("the scenario is invalid").to_string();
        let at = format!("{LABEL}:{line}:");
        assert!(e.starts_with(&at), "{e:?} is not at {at:?}");
        assert!(
            e.contains(&format!(" {field}: ")),
            "{e:?} does not name {field}"
        );
        assert!(e.contains(says), "{e:?} does not say {says:?}");
    }

    /// Bit-for-bit equality of two specs: `Debug` prints every f64 exactly, -0.0 included.
    #[track_caller]
    fn assert_same_bits(a: &RunSpec, b: &RunSpec) {
        assert_eq!(a, b);
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }

    fn pose(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }

    // --- builtins --------------------------------------------------------------------------

    #[test]
    fn every_builtin_loads_and_builds_a_plant_and_its_agents() {
        for (name, description, text) in builtin() {
            let loaded = resolve(name, &Overrides::default()).unwrap_or_else(|e| panic!("{e}"));
            let spec = &loaded.spec;
            assert_eq!(spec.name, *name);
            assert!(
                text.starts_with("# "),
                "{name} starts with a comment saying what it shows"
            );
            let raw: RawScenario = toml::from_str(text).unwrap();
            assert_eq!(raw.description.as_deref(), Some(*description), "{name}");
            assert_eq!(spec.plant.initial.len(), spec.robots());
            Plant::new(&spec.plant).unwrap();
            for a in &spec.agents {
                Agent::new(a).unwrap();
            }
            assert_eq!(spec.dt, 0.0005);
            assert_eq!(spec.plant.level, Level::Dynamic);
        }
    }

    #[test]
    fn paper_line_resolves_to_the_poses_of_section_13a() {
        let spec = resolve("paper-line", &Overrides::default()).unwrap().spec;
        let half_pi = (PI / 2.0).to_bits();
        let p = &spec.plant.initial;
        assert_eq!(p.len(), 3);
        assert_eq!(
            (p[0].x, p[0].y, p[0].theta.to_bits()),
            (400.0, 300.0, half_pi)
        );
        assert_eq!(
            (p[1].x, p[1].y, p[1].theta.to_bits()),
            (100.0, 0.0, half_pi)
        );
        assert_eq!(
            (p[2].x, p[2].y, p[2].theta.to_bits()),
            (700.0, 0.0, half_pi)
        );
        assert_eq!(spec.parents(), vec![None, Some(0), Some(0)]);
        let slots = spec.slots();
        assert_eq!(slots[1].unwrap().0, 100.0);
        assert_eq!(slots[1].unwrap().1.to_bits(), half_pi);
        assert_eq!(slots[2].unwrap().1.to_bits(), (3.0 * PI / 2.0).to_bits());
        assert_eq!(spec.steps, 200_000);
        assert_eq!(spec.dt.to_bits(), 0.0005f64.to_bits());
        let estimates: Vec<_> = spec.agents.iter().map(|a| (a.m_hat0, a.i_hat0)).collect();
        assert_eq!(
            estimates,
            vec![(15.0, 3000.0), (5.0, 1000.0), (15.0, 3000.0)]
        );
        assert!(
            spec.plant
                .bodies
                .iter()
                .all(|b| *b == BodyParams::default())
        );
        match &spec.agents[0].role {
            Role::Leader { path, .. } => assert_eq!(
                *path,
                Path::Line {
                    x0: 400.0,
                    y0: 300.0,
                    theta0: PI / 2.0,
                    v: 5.0
                }
            ),
            Role::Follower { .. } => panic!("robot 0 leads"),
        }
        assert!(
            spec.agents
                .iter()
                .all(|a| a.saturation == Saturation::default())
        );
        assert!(spec.agents.iter().skip(1).all(|a| matches!(
            a.role,
            Role::Follower {
                scheme: Scheme::Unified,
                ..
            }
        )));
    }

    /// One row of a section 13a table: parent, l_d, phi_d, initial pose.
    type Row = (Option<u32>, f64, f64, Pose);

    #[test]
    fn shipped_scenarios_match_the_tables_of_section_13a() {
        let h = PI / 2.0;
        let line = Path::Line {
            x0: 400.0,
            y0: 300.0,
            theta0: h,
            v: 5.0,
        };
        let circle = Path::Circle {
            x0: 400.0,
            y0: 300.0,
            theta0: h,
            v: 5.0,
            w: 0.025,
        };
        let lead = |p: Pose| (None, 0.0, 0.0, p);
        let tri = 300.0 * 2f64.sqrt();
        let small = 100.0 * 2f64.sqrt();
        let mut chain: Vec<Row> = vec![lead(pose(400.0, 300.0, h))];
        for i in 1..10_u32 {
            let (x, th) = if i % 2 == 1 {
                (440.0, h + 0.3)
            } else {
                (360.0, h - 0.3)
            };
            let y = 300.0 - 60.0 * f64::from(i) - 20.0;
            chain.push((Some(i - 1), 60.0, PI, pose(x, y, th)));
        }
        let sat = Saturation {
            v_max: Some(30.0),
            w_max: Some(1.5),
        };
        let cases: Vec<(&str, u64, &Path, Saturation, Vec<Row>)> = vec![
            (
                "paper-line",
                200_000,
                &line,
                Saturation::default(),
                vec![
                    lead(pose(400.0, 300.0, h)),
                    (Some(0), 100.0, h, pose(100.0, 0.0, h)),
                    (Some(0), 100.0, 3.0 * PI / 2.0, pose(700.0, 0.0, h)),
                ],
            ),
            (
                "paper-triangle",
                200_000,
                &line,
                Saturation::default(),
                vec![
                    lead(pose(400.0, 300.0, h)),
                    (Some(0), tri, 3.0 * PI / 4.0, pose(100.0, 0.0, h)),
                    (Some(0), tri, -3.0 * PI / 4.0, pose(700.0, 0.0, h)),
                ],
            ),
            (
                "triangle-h0",
                200_000,
                &line,
                Saturation::default(),
                vec![
                    lead(pose(400.0, 300.0, h)),
                    (Some(0), tri, 3.0 * PI / 4.0, pose(100.0, 0.0, 0.0)),
                    (Some(0), tri, -3.0 * PI / 4.0, pose(700.0, 0.0, 0.0)),
                ],
            ),
            (
                "circle-line",
                400_000,
                &circle,
                Saturation::default(),
                vec![
                    lead(pose(390.0, 290.0, h - 0.1)),
                    (Some(0), 100.0, h, pose(280.0, 270.0, h - 0.2)),
                    (Some(0), 100.0, -h, pose(530.0, 280.0, h + 0.2)),
                ],
            ),
            (
                "circle-triangle",
                400_000,
                &circle,
                Saturation::default(),
                vec![
                    lead(pose(390.0, 290.0, h - 0.1)),
                    (Some(0), small, 3.0 * PI / 4.0, pose(290.0, 180.0, h - 0.2)),
                    (Some(0), small, -3.0 * PI / 4.0, pose(520.0, 190.0, h + 0.2)),
                ],
            ),
            ("chain-10", 300_000, &line, sat, chain),
        ];
        for (name, steps, path, saturation, rows) in cases {
            let spec = resolve(name, &Overrides::default()).unwrap().spec;
            assert_eq!(spec.steps, steps, "{name}");
            assert_eq!(spec.robots(), rows.len(), "{name}");
            let got: Vec<Row> = (0..spec.robots())
                .map(|i| {
                    let (l, phi) = spec.slots()[i].unwrap_or((0.0, 0.0));
                    (spec.parents()[i], l, phi, spec.plant.initial[i])
                })
                .collect();
            // Exact: the file's expressions evaluate as Rust evaluates the same formulas.
            assert_eq!(format!("{got:?}"), format!("{rows:?}"), "{name}");
            for (i, a) in spec.agents.iter().enumerate() {
                assert_eq!(a.saturation, saturation, "{name}");
                let f = if i % 2 == 0 { 1.5 } else { 0.5 };
                assert_eq!((a.m_hat0, a.i_hat0), (f * 10.0, f * 2000.0), "{name}");
                if let Role::Leader { path: p, .. } = &a.role {
                    assert_eq!(p, path, "{name}");
                }
            }
        }
    }

    #[test]
    fn the_chain_shorthand_with_an_offset_reproduces_chain_10_to_1e_9() {
        let ov = Overrides {
            followers: Some(9),
            ..Overrides::default()
        };
        let short = resolve("chain-100", &ov).unwrap().spec;
        let long = resolve("chain-10", &Overrides::default()).unwrap().spec;
        assert_eq!(short.robots(), 10);
        assert_eq!(short.parents(), long.parents());
        assert_eq!(short.slots(), long.slots());
        for (a, b) in short.plant.initial.iter().zip(&long.plant.initial) {
            assert_relative_eq!(a.x, b.x, epsilon = 1e-9);
            assert_relative_eq!(a.y, b.y, epsilon = 1e-9);
            assert_relative_eq!(a.theta, b.theta, epsilon = 1e-9);
        }
        assert_eq!(short.agents[3].saturation, long.agents[3].saturation);
        assert_eq!(short.steps, long.steps);
    }

    #[test]
    fn the_chain_shorthand_makes_each_robot_follow_the_one_before() {
        let spec = resolve("chain-100", &Overrides::default()).unwrap().spec;
        assert_eq!(spec.robots(), 100);
        for (i, p) in spec.parents().into_iter().enumerate().skip(1) {
            assert_eq!(p, Some(i as u32 - 1));
        }
    }

    #[test]
    fn the_star_shorthand_cycles_its_bearings_and_starts_in_the_slots() {
        let text = r#"
[leader]
pose = [0, 0, 0]
[formation]
kind = "star"
followers = 3
l_d = 50
phi_d = ["pi/2", "-pi/2"]
"#;
        let spec = load(text).unwrap().spec;
        assert_eq!(spec.parents(), vec![None, Some(0), Some(0), Some(0)]);
        let phis: Vec<f64> = spec.slots().iter().skip(1).map(|s| s.unwrap().1).collect();
        assert_eq!(phis, vec![PI / 2.0, -PI / 2.0, PI / 2.0]);
        let p = spec.plant.initial[2];
        assert_relative_eq!(p.x, 0.0, epsilon = 1e-12);
        assert_relative_eq!(p.y, -50.0, epsilon = 1e-12);
    }

    // --- defaults --------------------------------------------------------------------------

    #[test]
    fn a_leader_alone_gets_every_default() {
        let spec = load("followers = []\n").unwrap().spec;
        assert_eq!(spec.name, "t");
        assert_eq!(spec.robots(), 1);
        assert_eq!((spec.steps, spec.dt, spec.seed), (200_000, 0.0005, 0));
        assert_eq!(spec.plant.level, Level::Dynamic);
        assert_eq!(spec.plant.initial[0], Pose::default());
        assert_eq!((spec.settle_l_frac, spec.settle_phi), (0.01, 0.01));
        assert_eq!((spec.band_l_frac, spec.band_phi), (0.1, 0.1));
        let a = &spec.agents[0];
        assert_eq!(a.mrac, MracParams::default());
        assert_eq!(
            a.role,
            Role::Leader {
                path: Path::Line {
                    x0: 0.0,
                    y0: 0.0,
                    theta0: 0.0,
                    v: 5.0
                },
                gains: KanayamaGains::default(),
            }
        );
    }

    #[test]
    fn a_follower_without_a_pose_starts_in_its_slot_and_one_without_a_slot_keeps_its_start() {
        let text = r#"
[leader]
pose = [400, 300, "pi/2"]

[[followers]]
parent = 2          # a parent later in the file is fine
l_d = 60
phi_d = "pi"

[[followers]]
parent = 0
pose = [300, 300, 1]
"#;
        let spec = load(text).unwrap().spec;
        let (l, phi) = spec.slots()[2].unwrap();
        assert_relative_eq!(l, 100.0, epsilon = 1e-12);
        assert_relative_eq!(phi, PI / 2.0, epsilon = 1e-12);
        // Robot 1 sits 60 px behind robot 2, which starts at (300, 300) heading 1 rad.
        let p = spec.plant.initial[1];
        assert_relative_eq!(p.x, 300.0 - 60.0 * 1f64.cos(), epsilon = 1e-9);
        assert_relative_eq!(p.y, 300.0 - 60.0 * 1f64.sin(), epsilon = 1e-9);
        assert_eq!(p.theta, 1.0);
    }

    #[test]
    fn a_leader_without_a_pose_starts_on_its_path() {
        let text = r#"
followers = []
[leader]
path = { kind = "circle", x0 = 10, y0 = 20, theta0 = 1, w = 0.1 }
"#;
        let spec = load(text).unwrap().spec;
        assert_eq!(spec.plant.initial[0], pose(10.0, 20.0, 1.0));
    }

    #[test]
    fn per_robot_bodies_and_estimate_factors_apply() {
        let text = r"
[leader]
mass = 20
[[followers]]
parent = 0
l_d = 10
phi_d = 0
inertia_estimate = 7
[robot]
inertia = 100
estimate_factors = [2]
";
        let spec = load(text).unwrap().spec;
        assert_eq!(spec.plant.bodies[0].mass, 20.0);
        assert_eq!(spec.plant.bodies[1].mass, 10.0);
        assert_eq!(spec.plant.bodies[1].inertia, 100.0);
        assert_eq!(
            (spec.agents[0].m_hat0, spec.agents[0].i_hat0),
            (40.0, 200.0)
        );
        assert_eq!((spec.agents[1].m_hat0, spec.agents[1].i_hat0), (20.0, 7.0));
    }

    #[test]
    fn gains_lay_over_the_defaults_of_section_12() {
        let text = r"
followers = []
[gains.unified]
c1 = 3
use_dbeta = true
[gains.mrac]
tau_f = 0.1
";
        let spec = load(text).unwrap().spec;
        assert_eq!(spec.agents[0].mrac.tau_f, 0.1);
        assert_eq!(spec.agents[0].mrac.t_v, 10.0);
        let text =
            "[leader]\n[[followers]]\nparent = 0\nl_d = 1\nphi_d = 0\n[gains.unified]\nc1 = 3\n";
        match load(text).unwrap().spec.agents[1].role {
            Role::Follower { gains, .. } => {
                assert_eq!(gains.unified.c1, 3.0);
                assert_eq!(gains.unified.c2, 0.04);
                assert_eq!(gains.c2, C2Gains::default());
            }
            Role::Leader { .. } => panic!("robot 1 follows"),
        }
    }

    // --- numbers ---------------------------------------------------------------------------

    #[test]
    fn expressions_evaluate_as_rust_does_bit_for_bit() {
        let cases = [
            ("pi/2", PI / 2.0),
            ("3*pi/4", 3.0 * PI / 4.0),
            ("-3*pi/4", -3.0 * PI / 4.0),
            ("300*sqrt(2)", 300.0 * 2f64.sqrt()),
            ("pi/2 + 0.3", PI / 2.0 + 0.3),
            (" pi / 2 - 0.1 ", PI / 2.0 - 0.1),
            ("1 + 2 * 3", 7.0),
            ("(1 + 2) * 3", 9.0),
            ("8 / 4 / 2", 1.0),
            ("2 - -1", 3.0),
            ("2.5e-3", 0.0025),
            ("1E2", 100.0),
            ("sqrt(sqrt(16))", 2.0),
            ("42", 42.0),
        ];
        for (text, want) in cases {
            assert_eq!(eval(text).unwrap().to_bits(), want.to_bits(), "{text}");
        }
    }

    #[test]
    fn bad_expressions_say_what_was_expected_and_where() {
        for (text, says) in [
            (
                "pi/",
                "expected a number, `pi`, `sqrt(..)` or `(` at character 4",
            ),
            (
                "2pi",
                "expected an operator (+ - * /) or the end at character 2",
            ),
            ("(1 + 2", "expected `)` at character 7"),
            ("tau", "unknown name `tau`"),
            ("sqrt 2", "expected `(` after `sqrt`"),
            ("", "at character 1"),
        ] {
            let e = eval(text).unwrap_err();
            assert!(e.contains(says), "{text:?}: {e:?}");
        }
        let deep = "(".repeat(1000) + "1" + &")".repeat(1000);
        assert!(eval(&deep).unwrap_err().contains("nested too deeply"));
    }

    // --- errors ----------------------------------------------------------------------------

    #[test]
    fn an_error_reads_file_line_column_field_and_what_is_allowed() {
        let text = r#"[leader]
pose = [400, 300, "pi/2"]

[[followers]]
parent = 0
l_d = 100
phi_d = "pi/2"
pose = [100, 0, "pi/2"]

[[followers]]
parent = 0
mass = -3
l_d = 100
phi_d = "-pi/2"
"#;
        let e = load(text).unwrap_err().to_string();
        assert_eq!(
            e,
            "t.toml:12:8: followers[1].mass: must be positive and finite, got -3"
        );
    }

    #[test]
    fn an_unknown_field_is_named_with_its_table() {
        assert_error(
            "followers = []\n[leader]\nspeed = 3\n",
            3,
            "leader.speed",
            "unknown field `speed`",
        );
        assert_error(
            "followers = []\n[leader]\npath = { kind = \"line\", speed = 3 }\n",
            3,
            "leader.path.speed",
            "unknown field `speed`",
        );
        assert_error(
            "followers = []\n[gains.c2]\nc4 = 1\n",
            3,
            "gains.c2.c4",
            "expected one of",
        );
        assert_error("followers = []\nlenght = 3\n", 2, "lenght", "unknown field");
    }

    #[test]
    fn a_wrong_type_is_named_with_what_is_expected() {
        assert_error(
            "followers = []\ndt = true\n",
            2,
            "dt",
            "a number or a string expression",
        );
        assert_error(
            "[leader]\n[[followers]]\nparent = 0\nl_d = 10\nphi_d = 0\npose = [1, 2]\n",
            6,
            "followers[0].pose",
            "invalid length 2",
        );
        assert_error(
            "followers = []\n[leader]\npose = [0, \"x\", 0]\n",
            3,
            "leader.pose[1]",
            "unknown name `x`",
        );
    }

    #[test]
    fn bodies_must_be_positive() {
        for field in ["mass", "inertia", "wheel_radius", "half_track"] {
            let text = format!("followers = []\n[robot]\n{field} = 0\n");
            assert_error(
                &text,
                3,
                &format!("robot.{field}"),
                "must be positive and finite, got 0",
            );
        }
        assert_error(
            "followers = []\n[leader]\ninertia = -1\n",
            3,
            "leader.inertia",
            "got -1",
        );
        assert_error(
            "followers = []\n[robot]\nestimate_factors = []\n",
            3,
            "robot.estimate_factors",
            "at least one",
        );
    }

    #[test]
    fn duration_and_step_must_be_positive() {
        assert_error(
            "followers = []\ndt = 0\n",
            2,
            "dt",
            "must be positive and finite, got 0",
        );
        assert_error(
            "followers = []\nduration = -5\n",
            2,
            "duration",
            "must be positive and finite, got -5",
        );
        assert_error(
            "followers = []\nduration = 0.0001\n",
            2,
            "duration",
            "at least half a step",
        );
    }

    #[test]
    fn nan_and_infinity_are_rejected_wherever_they_come_from() {
        assert_error(
            "[leader]\n[[followers]]\nparent = 0\nl_d = \"sqrt(-1)\"\n",
            4,
            "followers[0].l_d",
            "must be a finite number, got NaN",
        );
        assert_error("followers = []\ndt = nan\n", 2, "dt", "finite");
        assert_error(
            "followers = []\n[saturation]\nv_max = inf\n",
            3,
            "saturation.v_max",
            "finite",
        );
        assert_error(
            "followers = []\n[gains.leader]\nk1 = \"1/0\"\n",
            3,
            "gains.leader.k1",
            "got inf",
        );
    }

    #[test]
    fn a_parent_must_exist() {
        let text = "[leader]\n[[followers]]\nparent = 5\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "must be a robot id 0 ..= 1");
        let text = "[leader]\n[[followers]]\nparent = -1\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "got -1");
        let text = "[leader]\n[[followers]]\nparent = 1.0\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "got a float");
        let text = "[leader]\n[[followers]]\nparent = 1\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "cannot follow itself");
    }

    #[test]
    fn a_second_leader_is_rejected() {
        let text = "[leader]\n[[followers]]\nl_d = 1\nphi_d = 0\n";
        assert_error(
            text,
            2,
            "followers[0].parent",
            "missing; every follower needs a parent",
        );
        let text = "[leader]\n[[followers]]\nparent = \"none\"\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "cannot be a second leader");
    }

    #[test]
    fn a_cycle_of_parents_is_detected() {
        let text = r"[leader]
[[followers]]
parent = 0
l_d = 1
phi_d = 0
[[followers]]
parent = 3
l_d = 1
phi_d = 0
[[followers]]
parent = 2
l_d = 1
phi_d = 0
";
        assert_error(
            text,
            7,
            "followers[1].parent",
            "robots 2 -> 3 -> 2 follow each other in a cycle",
        );
        assert_eq!(find_cycle(&[0, 0, 1, 2]), None);
        assert_eq!(find_cycle(&[0, 3, 1, 2]), Some(vec![1, 3, 2]));
        assert_eq!(find_cycle(&[0, 0, 3, 4, 2]), Some(vec![2, 3, 4]));
    }

    #[test]
    fn a_slot_needs_a_positive_separation() {
        let text = "[leader]\n[[followers]]\nparent = 0\nl_d = 0\nphi_d = 0\n";
        assert_error(
            text,
            4,
            "followers[0].l_d",
            "must be positive and finite, got 0",
        );
        let text = "[leader]\n[[followers]]\nparent = 0\n";
        assert_error(
            text,
            2,
            "followers[0]",
            "needs `pose`, or both `l_d` and `phi_d`",
        );
        let text = "[leader]\npose = [1, 1, 0]\n[[followers]]\nparent = 0\npose = [1, 1, 0]\n";
        assert_error(
            text,
            3,
            "followers[0].l_d",
            "the robot starts on its parent",
        );
        let text = "[leader]\n[formation]\nkind = \"chain\"\nfollowers = 2\nl_d = -60\nphi_d = 0\n";
        assert_error(text, 5, "formation.l_d", "must be positive");
    }

    #[test]
    fn bad_path_parameters_are_reported_at_the_parameter() {
        let cases = [
            (
                "{ kind = \"circle\", v = 5, w = 0 }",
                "leader.path.w",
                "non-zero",
            ),
            (
                "{ kind = \"circle\", v = 5 }",
                "leader.path.w",
                "missing; a circle path needs it",
            ),
            (
                "{ kind = \"line\", v = -5 }",
                "leader.path.v",
                "must be positive and finite, got -5",
            ),
            (
                "{ kind = \"figure-eight\", a = -1, period = 10 }",
                "leader.path.a",
                "got -1",
            ),
            (
                "{ kind = \"polyline\", points = [[0, 0]], v = 1 }",
                "leader.path.points",
                "at least two points",
            ),
            (
                "{ kind = \"line\", w = 1 }",
                "leader.path.w",
                "is not a parameter of a line path",
            ),
            (
                "{ kind = \"spiral\" }",
                "leader.path.kind",
                "must be one of line, circle, figure-eight, polyline",
            ),
        ];
        for (path, field, says) in cases {
            let text = format!("followers = []\n[leader]\npath = {path}\n");
            assert_error(&text, 3, field, says);
        }
    }

    #[test]
    fn an_unknown_scheme_or_level_lists_the_allowed_names() {
        assert_error(
            "followers = []\nlevel = \"fast\"\n",
            2,
            "level",
            "must be one of kinematic, dynamic",
        );
        assert_error(
            "followers = []\nscheme = \"mine\"\n",
            2,
            "scheme",
            "paper, corrected, unified",
        );
        let text = "[leader]\n[[followers]]\nparent = 0\nl_d = 1\nphi_d = 0\nscheme = \"U\"\n";
        assert_error(
            text,
            6,
            "followers[0].scheme",
            "must be one of paper, corrected, unified",
        );
    }

    #[test]
    fn followers_and_formation_exclude_each_other() {
        let text = "followers = []\n[formation]\nkind = \"chain\"\n";
        assert_error(text, 2, "formation", "not both");
        let e = load("[leader]\n").unwrap_err().to_string();
        assert!(
            e.starts_with("t.toml: followers: a scenario needs its followers"),
            "{e}"
        );
        let text = "[formation]\nkind = \"ring\"\n";
        assert_error(text, 2, "formation.kind", "must be one of chain, star");
        let text = "[formation]\nkind = \"chain\"\nfollowers = 3\nl_d = 3\n";
        assert_error(text, 1, "formation.phi_d", "missing");
    }

    #[test]
    fn a_toml_syntax_error_has_a_position() {
        let e = load("followers = []\ndt = \n").unwrap_err().to_string();
        assert!(e.starts_with("t.toml:2:"), "{e}");
        let e = load("followers = []\nfollowers = []\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.toml:2:1: "), "{e}");
    }

    #[test]
    fn invalid_overrides_are_the_command_lines_fault() {
        let text = builtin_text("paper-line");
        let try_ov = |ov: Overrides| load_str(LABEL, text, &ov).unwrap_err().to_string();
        assert_eq!(
            try_ov(Overrides {
                dt: Some(-1.0),
                ..Overrides::default()
            }),
            "command line: --dt: must be positive and finite, got -1"
        );
        assert_eq!(
            try_ov(Overrides {
                duration: Some(f64::NAN),
                ..Overrides::default()
            }),
            "command line: --duration: must be positive and finite, got NaN"
        );
        assert!(
            try_ov(Overrides {
                followers: Some(4),
                ..Overrides::default()
            })
            .starts_with(
                "command line: --followers: only applies to a scenario with a [formation] table"
            )
        );
        assert!(
            try_ov(Overrides {
                seed: Some(u64::MAX),
                ..Overrides::default()
            })
            .starts_with("command line: --seed: must be at most")
        );
        let chain = builtin_text("chain-100");
        let e = load_str(
            LABEL,
            chain,
            &Overrides {
                followers: Some(0),
                ..Overrides::default()
            },
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "command line: --followers: must be 1 ..= 9999, got 0"
        );
    }

    // --- links -----------------------------------------------------------------------------

    /// A leader at the origin and two followers, then `extra` (tables such as `[network]`).
    fn two_followers(f1: &str, f2: &str, extra: &str) -> String {
        format!(
            "[leader]\n[[followers]]\nparent = 0\nl_d = 10\nphi_d = 1\n{f1}\n\
             [[followers]]\nparent = 0\nl_d = 10\nphi_d = 2\n{f2}\n{extra}"
        )
    }

    fn links(spec: &RunSpec) -> Vec<(LinkModel, Stale)> {
        spec.agents.iter().map(|a| (a.link, a.stale)).collect()
    }

    #[test]
    fn a_network_table_gives_every_follower_its_link_in_exact_steps() {
        let net = r#"[network]
latency = "20ms"
jitter = { kind = "normal", std = "5ms" }
loss = { kind = "bernoulli", p = 0.1 }
stale = "predict"
"#;
        let text = format!("seed = 5\n{}", two_followers("", "", net));
        let spec = load(&text).unwrap().spec;
        let want = LinkModel {
            delay: 40,
            jitter: Jitter::Normal { std: 10.0 },
            loss: Loss::Bernoulli { p: 0.1 },
            reorder: false,
            max_delay: 100,
        };
        assert_eq!(
            links(&spec),
            vec![
                (LinkModel::default(), Stale::Hold),
                (want, Stale::Predict),
                (want, Stale::Predict),
            ],
            "the leader has no link"
        );
        assert!(spec.agents.iter().all(|a| a.seed == 5));
        for a in &spec.agents {
            Agent::new(a).unwrap();
        }
        // A formation's followers all get the [network] link.
        let text = "[formation]\nkind = \"star\"\nfollowers = 3\nl_d = 9\nphi_d = 1\n\
                    [network]\nlatency = \"40 steps\"\nreorder = true\n";
        let spec = load(text).unwrap().spec;
        assert!(spec.agents[1..].iter().all(|a| a.link
            == LinkModel {
                delay: 40,
                reorder: true,
                max_delay: 40,
                ..LinkModel::default()
            }));
        assert!(spec.agents[0].link.is_ideal());
    }

    #[test]
    fn durations_are_read_in_ms_s_or_steps_and_latency_is_rounded_to_whole_steps() {
        for latency in [
            "20",
            "20.0",
            "\"20ms\"",
            "\"20 ms\"",
            "\"20\"",
            "\"0.02s\"",
            "\"0.02 s\"",
            "\"1/50 s\"",
            "\"40 steps\"",
            "\"40steps\"",
            "\"39.6 steps\"",
            "\"19.9ms\"",
        ] {
            let text = two_followers("", "", &format!("[network]\nlatency = {latency}\n"));
            let spec = load(&text)
                .unwrap_or_else(|e| panic!("{latency}: {e}"))
                .spec;
            assert_eq!(spec.agents[1].link.delay, 40, "{latency}");
        }
        // Jitter scales stay fractional.
        let text = two_followers(
            "",
            "",
            "[network]\njitter = { kind = \"uniform\", max = \"10.5 steps\" }\n",
        );
        let link = load(&text).unwrap().spec.agents[2].link;
        assert_eq!(link.jitter, Jitter::Uniform { max: 10.5 });
        assert_eq!(link.max_delay, 11);
    }

    #[test]
    fn max_delay_defaults_to_a_tight_bound_and_may_be_given() {
        let max_delay = |net: &str| {
            let text = two_followers("", "", &format!("[network]\n{net}\n"));
            load(&text)
                .unwrap_or_else(|e| panic!("{net}: {e}"))
                .spec
                .agents[1]
                .link
                .max_delay
        };
        assert_eq!(max_delay("latency = \"10 steps\""), 10);
        assert_eq!(
            max_delay(
                "latency = \"10 steps\"\njitter = { kind = \"uniform\", max = \"2.5 steps\" }"
            ),
            13
        );
        assert_eq!(
            max_delay(
                "latency = \"10 steps\"\njitter = { kind = \"normal\", std = \"1.5 steps\" }"
            ),
            19
        );
        // Pareto: the 99.9 % quantile, scale (1000^(1/shape) - 1).
        let q = 4.0 * (1000f64.powf(1.0 / 2.5) - 1.0);
        assert_eq!(
            max_delay("jitter = { kind = \"pareto\", scale = \"4 steps\" }"),
            q.ceil() as u64
        );
        assert_eq!(
            max_delay(
                "latency = \"10 steps\"\njitter = { kind = \"normal\", std = 5 }\nmax_delay = \"12.2 steps\""
            ),
            13
        );
        // A delay longer than the run is cut to the run's length plus one step.
        let net = "[network]\nlatency = \"1 s\"\n\
                   jitter = { kind = \"pareto\", scale = 1, shape = 0.01 }\n";
        let text = format!("duration = 0.01\n{}", two_followers("", "", net));
        let spec = load(&text).unwrap().spec;
        assert_eq!(spec.steps, 20);
        assert_eq!(
            (spec.agents[1].link.delay, spec.agents[1].link.max_delay),
            (21, 21)
        );
    }

    #[test]
    fn a_followers_link_overrides_the_network_field_by_field() {
        let text = two_followers(
            r#"link = { latency = "5ms", loss = { kind = "none" } }"#,
            r#"[followers.link]
jitter = { kind = "uniform", max = "2ms" }
reorder = true
stale = "hold"
"#,
            r#"[network]
latency = "20ms"
loss = { kind = "gilbert-elliott", p_gb = 0.01, p_bg = 0.3 }
stale = "predict"
"#,
        );
        let spec = load(&text).unwrap().spec;
        let ge = Loss::GilbertElliott {
            p_gb: 0.01,
            p_bg: 0.3,
            loss_good: 0.0,
            loss_bad: 1.0,
        };
        assert_eq!(
            links(&spec)[1..],
            [
                (
                    LinkModel {
                        delay: 10,
                        max_delay: 10,
                        ..LinkModel::default()
                    },
                    Stale::Predict
                ),
                (
                    LinkModel {
                        delay: 40,
                        jitter: Jitter::Uniform { max: 4.0 },
                        loss: ge,
                        reorder: true,
                        max_delay: 44,
                    },
                    Stale::Hold
                ),
            ]
        );
    }

    #[test]
    fn command_line_link_overrides_win_over_the_file() {
        let text = two_followers(
            r#"link = { latency = "5ms", max_delay = "100ms", stale = "predict" }"#,
            "",
            "[network]\nlatency = \"20ms\"\nloss = { kind = \"bernoulli\", p = 0.5 }\n",
        );
        let ov = Overrides {
            latency: Some("10ms".into()),
            jitter: Some("1ms".into()),
            jitter_dist: Some("uniform".into()),
            loss: Some(0.3),
            reorder: true,
            stale: Some("hold".into()),
            ..Overrides::default()
        };
        let spec = load_str(LABEL, &text, &ov).unwrap().spec;
        let want = LinkModel {
            delay: 20,
            jitter: Jitter::Uniform { max: 2.0 },
            loss: Loss::Bernoulli { p: 0.3 },
            reorder: true,
            // Recomputed for the new link: the file's 100 ms cap was sized for the old one.
            max_delay: 22,
        };
        assert_eq!(
            links(&spec)[1..],
            [(want, Stale::Hold), (want, Stale::Hold)]
        );
        assert!(spec.agents[0].link.is_ideal());
        // Without --jitter-dist the jitter is normal; pareto has shape 2.5.
        for (dist, want) in [
            (None, Jitter::Normal { std: 6.0 }),
            (
                Some("pareto"),
                Jitter::Pareto {
                    scale: 6.0,
                    shape: 2.5,
                },
            ),
        ] {
            let ov = Overrides {
                jitter: Some("3ms".into()),
                jitter_dist: dist.map(Into::into),
                ..Overrides::default()
            };
            let spec = load_str(LABEL, &text, &ov).unwrap().spec;
            assert_eq!(spec.agents[1].link.jitter, want);
            assert_eq!(spec.agents[1].link.delay, 10, "the file's latency stays");
            assert_eq!(spec.agents[2].link.loss, Loss::Bernoulli { p: 0.5 });
        }
    }

    #[test]
    fn every_builtin_but_triangle_lossy_has_ideal_links() {
        for (name, ..) in builtin() {
            let spec = resolve(name, &Overrides::default()).unwrap().spec;
            if *name == "triangle-lossy" {
                let want = LinkModel {
                    delay: 100,
                    jitter: Jitter::Normal { std: 20.0 },
                    loss: Loss::Bernoulli { p: 0.2 },
                    reorder: false,
                    max_delay: 220,
                };
                assert_eq!(
                    links(&spec)[1..],
                    [(want, Stale::Predict), (want, Stale::Predict)]
                );
            } else {
                assert!(spec.agents.iter().all(|a| a.link.is_ideal()), "{name}");
            }
        }
    }

    #[test]
    fn invalid_links_are_reported_at_the_field() {
        let net = |body: &str| two_followers("", "", &format!("[network]\n{body}\n"));
        // Each body starts on line 13, below `[network]`.
        let cases = [
            (
                "latency = -5",
                "network.latency",
                "must be zero or positive, got -5 ms",
            ),
            (
                "latency = \"-0.1 s\"",
                "network.latency",
                "must be zero or positive, got -0.1 s",
            ),
            (
                "latency = \"5 sec\"",
                "network.latency",
                "unknown unit `sec`",
            ),
            (
                "latency = \"5 min\"",
                "network.latency",
                "`ms`, `s` or `steps`",
            ),
            ("latency = nan", "network.latency", "finite"),
            (
                "latency = \"sqrt(-1) ms\"",
                "network.latency",
                "finite duration, got NaN",
            ),
            ("latency = true", "network.latency", "a duration"),
            (
                "max_delay = \"-1ms\"",
                "network.max_delay",
                "must be zero or positive",
            ),
            (
                "max_delay = 5\nlatency = 10",
                "network.max_delay",
                "must be at least the latency; robot 1 has 20 steps",
            ),
            (
                "loss = { kind = \"bernoulli\", p = 1.5 }",
                "network.loss.p",
                "must be a probability in [0, 1], got 1.5",
            ),
            (
                "loss = { kind = \"bernoulli\", p = -0.1 }",
                "network.loss.p",
                "got -0.1",
            ),
            (
                "loss = { kind = \"bernoulli\", p = nan }",
                "network.loss.p",
                "finite",
            ),
            (
                "loss = { kind = \"bernoulli\" }",
                "network.loss.p",
                "missing; a bernoulli loss needs it",
            ),
            (
                "loss = { kind = \"burst\" }",
                "network.loss.kind",
                "must be one of none, bernoulli, gilbert-elliott; got \"burst\"",
            ),
            (
                "loss = { p = 0.1 }",
                "network.loss.kind",
                "missing; one of none, bernoulli",
            ),
            (
                "loss = { kind = \"gilbert-elliott\", p_gb = 0.1 }",
                "network.loss.p_bg",
                "missing",
            ),
            (
                "loss = { kind = \"gilbert-elliott\", p_gb = 0.1, p_bg = 0.1, loss_bad = 2 }",
                "network.loss.loss_bad",
                "must be a probability in [0, 1], got 2",
            ),
            (
                "loss = { kind = \"none\", p = 0.1 }",
                "network.loss.p",
                "is not a parameter of a none loss, which takes no parameters",
            ),
            (
                "jitter = { kind = \"gauss\", std = 1 }",
                "network.jitter.kind",
                "must be one of none, uniform, normal, pareto",
            ),
            (
                "jitter = { kind = \"normal\", max = 1 }",
                "network.jitter.max",
                "is not a parameter of a normal jitter, which takes std",
            ),
            (
                "jitter = { kind = \"normal\" }",
                "network.jitter.std",
                "missing; a normal jitter needs it",
            ),
            (
                "jitter = { kind = \"uniform\", max = \"-2ms\" }",
                "network.jitter.max",
                "got -2 ms",
            ),
            (
                "jitter = { kind = \"pareto\", scale = 1, shape = 0 }",
                "network.jitter.shape",
                "must be positive and finite, got 0",
            ),
            (
                "jitter = { kind = \"pareto\", scale = 1, shape = -2 }",
                "network.jitter.shape",
                "got -2",
            ),
            (
                "jitter = { kind = \"normal\", std = \"3 parsecs\" }",
                "network.jitter.std",
                "unknown unit",
            ),
            (
                "stale = \"guess\"",
                "network.stale",
                "must be one of hold, predict; got \"guess\"",
            ),
            ("delay = 3", "network.delay", "unknown field `delay`"),
        ];
        for (body, field, says) in cases {
            assert_error(&net(body), 13, field, says);
        }
        // In a follower's own link, at its own line.
        let text = two_followers(
            "",
            "link = { loss = { kind = \"gilbert-elliott\", p_gb = 2, p_bg = 0.1 } }",
            "",
        );
        assert_error(&text, 11, "followers[1].link.loss.p_gb", "got 2");
        let text = two_followers("[followers.link]\nlatency = \"1 fortnight\"", "", "");
        assert_error(
            &text,
            7,
            "followers[0].link.latency",
            "unknown unit `fortnight`",
        );
        let text = two_followers("link = { lag = 1 }", "", "");
        assert_error(&text, 6, "followers[0].link.lag", "unknown field `lag`");
        // A [network] cap below a follower's own latency names the follower.
        let text = two_followers("", "link = { latency = 30 }", "[network]\nmax_delay = 20\n");
        assert_error(
            &text,
            13,
            "network.max_delay",
            "robot 2 has 60 steps of latency",
        );
        let text = two_followers("", "", "[metrics]\nband_phi = 0\n");
        assert_error(&text, 13, "metrics.band_phi", "must be positive");
    }

    #[test]
    fn invalid_link_overrides_are_the_command_lines_fault() {
        let text = builtin_text("paper-line");
        let try_ov = |ov: Overrides| load_str(LABEL, text, &ov).unwrap_err().to_string();
        let cases = [
            (
                Overrides {
                    latency: Some("5 parsecs".into()),
                    ..Overrides::default()
                },
                "command line: --latency: unknown unit `parsecs`",
            ),
            (
                Overrides {
                    latency: Some("-1ms".into()),
                    ..Overrides::default()
                },
                "command line: --latency: must be zero or positive, got -1 ms",
            ),
            (
                Overrides {
                    jitter: Some("1/0 ms".into()),
                    ..Overrides::default()
                },
                "command line: --jitter: must be a finite duration, got inf",
            ),
            (
                Overrides {
                    jitter_dist: Some("uniform".into()),
                    ..Overrides::default()
                },
                "command line: --jitter-dist: needs --jitter",
            ),
            (
                Overrides {
                    jitter: Some("1ms".into()),
                    jitter_dist: Some("cauchy".into()),
                    ..Overrides::default()
                },
                "command line: --jitter-dist: must be one of uniform, normal, pareto",
            ),
            (
                Overrides {
                    loss: Some(1.5),
                    ..Overrides::default()
                },
                "command line: --loss: must be a probability in [0, 1], got 1.5",
            ),
            (
                Overrides {
                    loss: Some(f64::NAN),
                    ..Overrides::default()
                },
                "command line: --loss: must be a probability in [0, 1], got NaN",
            ),
            (
                Overrides {
                    stale: Some("guess".into()),
                    ..Overrides::default()
                },
                "command line: --stale: must be one of hold, predict",
            ),
        ];
        for (ov, says) in cases {
            let e = try_ov(ov);
            assert!(e.starts_with(says), "{e:?} does not start with {says:?}");
        }
    }

    #[test]
    fn durations_parse_with_their_unit() {
        let d = |t: &str| Dur::parse(t).unwrap();
        assert_eq!(
            d("20ms"),
            Dur {
                value: 20.0,
                unit: Unit::Ms
            }
        );
        assert_eq!(
            d(" 2 * 10 ms "),
            Dur {
                value: 20.0,
                unit: Unit::Ms
            }
        );
        assert_eq!(
            d("1e-3s"),
            Dur {
                value: 0.001,
                unit: Unit::S
            }
        );
        assert_eq!(
            d("1 step"),
            Dur {
                value: 1.0,
                unit: Unit::Steps
            }
        );
        assert_eq!(
            d("sqrt(4)"),
            Dur {
                value: 2.0,
                unit: Unit::Ms
            }
        );
        assert!(Dur::parse("ms").unwrap_err().contains("at character 1"));
        assert!(
            Dur::parse("2*pi")
                .unwrap_err()
                .contains("unknown unit `pi`")
        );
        // Written back as "<shortest round-trip f64> steps", a duration reads back bit for bit.
        for v in [
            0.1f64 + 0.2,
            1.0 / 3.0,
            20.000000000000004,
            1e-300,
            1e300,
            -0.0,
        ] {
            let back = d(&format!("{v} steps"));
            assert_eq!(back.value.to_bits(), v.to_bits(), "{v}");
        }
    }

    // --- overrides and the resolved file ---------------------------------------------------

    #[test]
    fn overrides_replace_the_file_values() {
        let ov = Overrides {
            duration: Some(10.0),
            dt: Some(0.001),
            scheme: Some(Scheme::Paper),
            level: Some(Level::Kinematic),
            seed: Some(7),
            ..Overrides::default()
        };
        let spec = resolve("paper-line", &ov).unwrap().spec;
        assert_eq!((spec.steps, spec.dt, spec.seed), (10_000, 0.001, 7));
        assert_eq!(spec.plant.level, Level::Kinematic);
        assert_eq!(spec.plant.dt, 0.001);
        for a in &spec.agents {
            assert_eq!((a.dt, a.level), (0.001, Level::Kinematic));
        }
        assert!(spec.agents.iter().skip(1).all(|a| matches!(
            a.role,
            Role::Follower {
                scheme: Scheme::Paper,
                ..
            }
        )));
        let ov = Overrides {
            followers: Some(3),
            ..Overrides::default()
        };
        assert_eq!(resolve("chain-100", &ov).unwrap().spec.robots(), 4);
        let uncounted = "[formation]\nkind = \"chain\"\nl_d = 60\nphi_d = \"pi\"\n";
        assert_eq!(load_str(LABEL, uncounted, &ov).unwrap().spec.robots(), 4);
        assert_error(
            uncounted,
            1,
            "formation.followers",
            "missing; the number of followers",
        );
    }

    #[test]
    fn the_resolved_toml_loads_back_to_the_same_run_bit_for_bit() {
        let overridden = Overrides {
            duration: Some(12.5),
            dt: Some(0.001),
            scheme: Some(Scheme::Corrected),
            level: Some(Level::Kinematic),
            seed: Some(99),
            latency: Some("7.3ms".into()),
            jitter: Some("0.3 ms".into()),
            jitter_dist: Some("pareto".into()),
            loss: Some(0.05),
            reorder: true,
            stale: Some("predict".into()),
            ..Overrides::default()
        };
        let star = r#"
[leader]
pose = [1, 2, 3]
[formation]
kind = "star"
followers = 5
l_d = 7
phi_d = ["pi/3", "-pi/3", 0.1]
offset = [1, -2, 0.3]
"#;
        let sparse = r#"
[leader]
path = { kind = "figure-eight", a = 30, period = 9 }
[[followers]]
parent = 2
l_d = 5
phi_d = 1
[[followers]]
parent = 0
pose = [-3, 4, -0.0]
mass_estimate = 1
[saturation]
w_max = 0.5
[gains.unified]
use_dbeta = true
"#;
        // Durations that are no whole number of steps, and every kind of jitter and loss.
        let lossy = r#"
dt = 0.0007
[leader]
[[followers]]
parent = 0
l_d = 5
phi_d = 1
link = { jitter = { kind = "pareto", scale = "1/3 ms", shape = 1.7 }, reorder = true }
[[followers]]
parent = 1
l_d = 5
phi_d = 2
[followers.link]
latency = "0.0123 s"
loss = { kind = "gilbert-elliott", p_gb = 0.01, p_bg = 0.3, loss_good = 0.001 }
jitter = { kind = "uniform", max = "2.2 steps" }
max_delay = 90
[[followers]]
parent = 2
l_d = 5
phi_d = 3
[network]
latency = 13.3
jitter = { kind = "normal", std = "0.1ms" }
loss = { kind = "bernoulli", p = "1/3" }
stale = "predict"
[metrics]
band_l_frac = "1/7"
band_phi = 0.2
"#;
        let net_star = format!("{star}[network]\nlatency = \"1ms\"\nstale = \"predict\"\n");
        let texts: Vec<(&str, &str)> = builtin()
            .iter()
            .map(|b| (b.0, b.2))
            .chain([
                ("alone", "followers = []\n"),
                ("star", star),
                ("sparse", sparse),
                ("lossy", lossy),
                ("net-star", net_star.as_str()),
            ])
            .collect();
        for (name, text) in texts {
            for ov in [&Overrides::default(), &overridden] {
                let first = load_str(&format!("{name}.toml"), text, ov).unwrap();
                let again = load_str("again.toml", &first.resolved_toml, &Overrides::default())
                    .unwrap_or_else(|e| panic!("{name}: {e}\n{}", first.resolved_toml));
                assert_same_bits(&first.spec, &again.spec);
                let third =
                    load_str("again.toml", &again.resolved_toml, &Overrides::default()).unwrap();
                assert_eq!(
                    again.resolved_toml, third.resolved_toml,
                    "{name}: resolving is idempotent"
                );
            }
        }
    }

    #[test]
    fn the_resolved_toml_states_every_default() {
        let text = load("followers = []\n").unwrap().resolved_toml;
        for needle in [
            "name = \"t\"",
            "dt = 0.0005",
            "duration = 100.0",
            "level = \"dynamic\"",
            "scheme = \"unified\"",
            "[leader.path]",
            "kind = \"line\"",
            "[gains.mrac]",
            "gamma4 = 20000.0",
            "estimate_factors = [1.5, 0.5]",
            "settle_phi = 0.01",
            "band_phi = 0.1",
        ] {
            assert!(text.contains(needle), "{needle:?} missing from\n{text}");
        }
    }

    #[test]
    fn the_resolved_toml_writes_each_followers_link_in_steps() {
        let text = resolve("triangle-lossy", &Overrides::default())
            .unwrap()
            .resolved_toml;
        for needle in [
            "[followers.link]",
            "latency = \"100 steps\"",
            "max_delay = \"220 steps\"",
            "stale = \"predict\"",
            "reorder = false",
            "[followers.link.jitter]\nkind = \"normal\"\nstd = \"20 steps\"",
            "[followers.link.loss]\nkind = \"bernoulli\"\np = 0.2",
        ] {
            let n = text.matches(needle).count();
            assert_eq!(n, 2, "{needle:?} once per follower in\n{text}");
        }
        assert!(!text.contains("[network]"), "{text}");
    }

    // --- files -----------------------------------------------------------------------------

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
    fn a_tree_formation_gives_each_robot_its_breadth_first_parent() {
        let text = "[leader]\npose = [0, 0, 0]\n[formation]\nkind = \"tree\"\nbranching = 2\n\
                    followers = 6\nl_d = 50\nphi_d = [\"3*pi/4\", \"-3*pi/4\"]\n";
        let l = load_str("tree.toml", text, &Overrides::default()).unwrap();
        assert_eq!(
            l.spec.parents(),
            vec![None, Some(0), Some(0), Some(1), Some(1), Some(2), Some(2)]
        );
        let slots = l.spec.slots();
        assert_eq!(slots[3].unwrap().1, 3.0 * std::f64::consts::PI / 4.0);
        assert_eq!(slots[4].unwrap().1, -3.0 * std::f64::consts::PI / 4.0);
        let bad = text.replace("kind = \"tree\"", "kind = \"chain\"");
        let e = load_str("tree.toml", &bad, &Overrides::default()).unwrap_err();
        assert!(e.to_string().contains("formation.branching"), "{e}");
    }
}
