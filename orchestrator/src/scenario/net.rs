//! Every follower's link: its own fields laid over `[network]`, the command line's overrides over
//! both, then the defaults.

use agents::link::{Jitter, LinkModel, Loss, Stale};

use super::Overrides;
use super::duration::Dur;
use super::errors::{Cx, Rule, ScenarioError};
use super::link::{Clock, DEFAULT_PARETO_SHAPE, LinkFields, parse_stale};
use super::names::{JITTER_DISTS, JitterKind, allowed, lookup};

/// `ceil(latency + J)` steps, J the jitter's bound (see [`RawLink::max_delay`]), at least the
/// latency and cut at `limit`.
pub(super) fn default_max_delay(latency: u64, jitter: Jitter, limit: u64) -> u64 {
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

/// The command line's link overrides, checked and in steps.
#[derive(Debug, Clone, Default)]
pub(super) struct LinkOverrides {
    pub(super) latency: Option<u64>,
    pub(super) jitter: Option<Jitter>,
    pub(super) loss: Option<Loss>,
    pub(super) reorder: bool,
    pub(super) stale: Option<Stale>,
}

impl LinkOverrides {
    pub(super) fn new(ov: &Overrides, clock: Clock) -> Result<Self, ScenarioError> {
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
                let d = dur("jitter", t)?;
                let scale = d.steps(clock.dt);
                if !scale.is_finite() {
                    return Err(bad(
                        "jitter",
                        format!(
                            "must be a finite number of steps of dt = {} s, got {d}",
                            clock.dt
                        ),
                    ));
                }
                let dist = dist.as_deref().unwrap_or("normal");
                Some(match lookup(JITTER_DISTS, dist) {
                    Some(JitterKind::Uniform) => Jitter::Uniform { max: scale },
                    Some(JitterKind::Normal) => Jitter::Normal { std: scale },
                    Some(JitterKind::Pareto) => Jitter::Pareto {
                        scale,
                        shape: DEFAULT_PARETO_SHAPE,
                    },
                    Some(JitterKind::None) | None => {
                        return Err(bad(
                            "jitter-dist",
                            format!("must be one of {}; got {dist:?}", allowed(JITTER_DISTS)),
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
pub(super) struct Net {
    pub(super) clock: Clock,
    pub(super) default: LinkFields,
    pub(super) ov: LinkOverrides,
}

impl Net {
    /// Robot `id`'s link and stale policy: its own fields laid over `[network]`, the command
    /// line over both, then the defaults.
    pub(super) fn link(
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::test_util::*;
    use crate::scenario::{Overrides, load_str};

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
}
