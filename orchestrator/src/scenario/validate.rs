//! The scenario as a whole: the overrides, the top-level fields, the metrics bands, and the order
//! in which every table is resolved into a [`Scenario`].

use std::path::Path as FsPath;

use agents::reference::Path;
use agents::{Saturation, Scheme};
use ipc_types::Level;
use toml::Spanned;

use super::errors::{Cx, Rule, ScenarioError};
use super::events::{Events, compile};
use super::expr::Num;
use super::formation::{formation_followers, listed_followers};
use super::link::Clock;
use super::net::{LinkOverrides, Net};
use super::raw::RawScenario;
use super::resolve::{Gains, Robot, RobotDefaults, parse_level, parse_scheme, resolve_leader};
use super::{MAX_ROBOTS, Overrides};

const DEFAULT_DURATION: f64 = 100.0;
/// Most steps a run may have, 2^53: every step time `k dt` is then exact in `k`.
pub(super) const MAX_STEPS: u64 = 1 << 53;
const DEFAULT_DT: f64 = 0.0005;
const DEFAULT_SETTLE: f64 = 0.01;
const DEFAULT_BAND: f64 = 0.1;

/// Checks the overrides on their own, so that a bad one is reported as the command line's.
pub(super) fn check_overrides(ov: &Overrides) -> Result<(), ScenarioError> {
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

/// A scenario after validation: every value present and allowed, the overrides applied.
pub(super) struct Scenario {
    pub(super) name: String,
    pub(super) description: String,
    pub(super) duration: f64,
    pub(super) dt: f64,
    pub(super) steps: u64,
    pub(super) level: Level,
    /// The top-level scheme (each follower holds its own in [`Follow`]).
    pub(super) scheme: Scheme,
    pub(super) seed: u64,
    pub(super) path: Path,
    /// The leader first, then robots 1 ..= n.
    pub(super) robots: Vec<Robot>,
    pub(super) defaults: RobotDefaults,
    pub(super) gains: Gains,
    pub(super) saturation: Saturation,
    pub(super) settle_l_frac: f64,
    pub(super) settle_phi: f64,
    pub(super) band_l_frac: f64,
    pub(super) band_phi: f64,
    pub(super) events: Events,
}

/// Checks the raw file and the overrides, filling in every default.
pub(super) fn validate(
    cx: &Cx,
    raw: &RawScenario,
    ov: &Overrides,
) -> Result<Scenario, ScenarioError> {
    check_overrides(ov)?;
    let name = scenario_name(cx, raw)?;
    let description = raw.description.clone().unwrap_or_default();
    let (duration, dt, steps) = run_length(cx, raw, ov)?;
    let (level, scheme, seed) = models_and_seed(cx, raw, ov)?;

    let defaults = RobotDefaults::resolve(cx, &raw.robot)?;
    let gains = Gains::resolve(cx, &raw.gains)?;
    let saturation = saturation(cx, raw)?;
    let [settle_l_frac, settle_phi, band_l_frac, band_phi] = metric_bands(cx, raw)?;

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
    followers(cx, raw, ov, &defaults, scheme, &net, &mut robots)?;
    let events = compile(cx, raw.events.as_ref(), &ov.events, &robots, clock, steps)?;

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
        events,
    })
}

/// Longest scenario name [bytes]: it names the default run folder, `runs/<name>`.
const MAX_NAME_BYTES: usize = 200;

/// `name`, checked, or the file stem (`"scenario"` when the stem would not be a valid name).
fn scenario_name(cx: &Cx, raw: &RawScenario) -> Result<String, ScenarioError> {
    if let Some(n) = &raw.name {
        return name_problem(n.get_ref()).map_or_else(
            || Ok(n.get_ref().clone()),
            |what| Err(cx.at(n.span(), "name", what)),
        );
    }
    Ok(FsPath::new(cx.file)
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|s| name_problem(s).is_none())
        .unwrap_or("scenario")
        .to_owned())
}

/// Why `s` cannot name a scenario (and with it the default run folder), if it cannot.
fn name_problem(s: &str) -> Option<String> {
    if s.len() > MAX_NAME_BYTES {
        let start: String = s.chars().take(40).collect();
        return Some(format!(
            "must be at most {MAX_NAME_BYTES} bytes (it names the run folder), got {} bytes \
             starting {start:?}",
            s.len()
        ));
    }
    if s.is_empty()
        || s == "."
        || s == ".."
        || s.contains(['/', '\\'])
        || s.chars().any(char::is_control)
    {
        return Some(format!(
            "must be non-empty, not `.` or `..`, without `/`, `\\` or control characters (it \
             names the run folder); got {s:?}"
        ));
    }
    None
}

/// `(duration [s], dt [s], steps)` with the overrides applied: at least one step.
fn run_length(
    cx: &Cx,
    raw: &RawScenario,
    ov: &Overrides,
) -> Result<(f64, f64, u64), ScenarioError> {
    let duration = cx.opt(
        raw.duration.as_ref(),
        "duration",
        Rule::Positive,
        DEFAULT_DURATION,
    )?;
    let dt = cx.opt(raw.dt.as_ref(), "dt", Rule::Positive, DEFAULT_DT)?;
    let (duration, dt) = (ov.duration.unwrap_or(duration), ov.dt.unwrap_or(dt));
    let steps = (duration / dt).round();
    // Past 2^53 steps a step's time k dt is no longer exact (and k + 1 would overflow at u64).
    if !(1.0..=MAX_STEPS as f64).contains(&steps) {
        let what = if steps < 1.0 {
            format!("must be at least half a step (dt = {dt} s), got {duration}")
        } else {
            format!(
                "must be at most {MAX_STEPS} steps of dt = {dt} s, got {duration:e} ({steps:e} steps)"
            )
        };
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
    Ok((duration, dt, steps as u64))
}

/// `(level, scheme, seed)` with the overrides applied.
fn models_and_seed(
    cx: &Cx,
    raw: &RawScenario,
    ov: &Overrides,
) -> Result<(Level, Scheme, u64), ScenarioError> {
    let level = raw
        .level
        .as_ref()
        .map_or(Ok(Level::Dynamic), |s| parse_level(cx, s))?;
    let file_scheme = raw
        .scheme
        .as_ref()
        .map_or(Ok(Scheme::Unified), |s| parse_scheme(cx, s, "scheme"))?;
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
    Ok((
        ov.level.unwrap_or(level),
        ov.scheme.unwrap_or(file_scheme),
        ov.seed.unwrap_or(seed),
    ))
}

/// `[saturation]`, checked.
fn saturation(cx: &Cx, raw: &RawScenario) -> Result<Saturation, ScenarioError> {
    let bound = |v: Option<&Spanned<Num>>, field: &str| {
        v.map(|v| cx.num(v, field, Rule::Positive)).transpose()
    };
    Ok(Saturation {
        v_max: bound(raw.saturation.v_max.as_ref(), "saturation.v_max")?,
        w_max: bound(raw.saturation.w_max.as_ref(), "saturation.w_max")?,
    })
}

/// `[metrics]`: `[settle_l_frac, settle_phi, band_l_frac, band_phi]`.
fn metric_bands(cx: &Cx, raw: &RawScenario) -> Result<[f64; 4], ScenarioError> {
    let m = &raw.metrics;
    let band = |v: Option<&Spanned<Num>>, name: &str, default: f64| {
        cx.opt(v, &format!("metrics.{name}"), Rule::Positive, default)
    };
    Ok([
        band(m.settle_l_frac.as_ref(), "settle_l_frac", DEFAULT_SETTLE)?,
        band(m.settle_phi.as_ref(), "settle_phi", DEFAULT_SETTLE)?,
        band(m.band_l_frac.as_ref(), "band_l_frac", DEFAULT_BAND)?,
        band(m.band_phi.as_ref(), "band_phi", DEFAULT_BAND)?,
    ])
}

/// Robots 1 ..= n, from exactly one of `[[followers]]` and `[formation]`, appended to `robots`.
fn followers(
    cx: &Cx,
    raw: &RawScenario,
    ov: &Overrides,
    defaults: &RobotDefaults,
    scheme: Scheme,
    net: &Net,
    robots: &mut Vec<Robot>,
) -> Result<(), ScenarioError> {
    match (&raw.followers, &raw.formation) {
        (Some(_), Some(f)) => Err(cx.at(
            f.span(),
            "formation",
            "give either [[followers]] or [formation], not both",
        )),
        (None, None) => Err(cx.missing(
            "followers",
            "a scenario needs its followers: [[followers]] tables, a [formation] table, or \
             `followers = []` for a leader alone",
        )),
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
            listed_followers(cx, list, defaults, scheme, ov.scheme, net, robots)
        }
        (None, Some(f)) => formation_followers(cx, f, ov.followers, defaults, scheme, net, robots),
    }
}

#[cfg(test)]
mod tests {
    use agents::Role;

    use super::*;
    use crate::scenario::test_util::*;
    use crate::scenario::{Overrides, load_str, resolve};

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
            "command line: --followers: must be 1 ..= 999999, got 0"
        );
    }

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
    fn a_name_that_cannot_name_a_run_folder_is_refused() {
        for name in [".", "..", "", "a/b", "a\\\\b", "tab\\there"] {
            assert_error(
                &format!("name = \"{name}\"\nfollowers = []\n"),
                1,
                "name",
                "must be non-empty, not `.` or `..`, without `/`",
            );
        }
        let long = "x".repeat(MAX_NAME_BYTES + 1);
        assert_error(
            &format!("name = \"{long}\"\nfollowers = []\n"),
            1,
            "name",
            "must be at most 200 bytes (it names the run folder), got 201 bytes",
        );
        let e = load(&format!(
            "name = \"{}\"\nfollowers = []\n",
            "y".repeat(1 << 20)
        ))
        .unwrap_err()
        .to_string();
        assert!(e.len() < 300, "the message does not repeat a 1 MB name");
        // Allowed: dots inside, 200 bytes, any other character.
        for name in [
            "a..b",
            ".hidden",
            "x".repeat(MAX_NAME_BYTES).as_str(),
            "chaîne-10",
        ] {
            let text = format!("name = \"{name}\"\nfollowers = []\n");
            assert_eq!(load(&text).unwrap().spec.name, name);
        }
        // A file stem that could not name a folder falls back to "scenario".
        let spec = load_str("..toml", "followers = []\n", &Overrides::default())
            .unwrap()
            .spec;
        assert_eq!(spec.name, "scenario");
    }
}
