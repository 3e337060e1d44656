//! One link's tables (`[network]`, `followers[k].link`): latency, jitter, loss, stale policy and
//! `max_delay`, checked and counted in steps of the run's [`Clock`].

use std::ops::Range;

use agents::link::{Jitter, Loss, Stale};
use toml::Spanned;

use super::duration::Dur;
use super::errors::{Cx, Rule, ScenarioError, join};
use super::expr::Num;
use super::names::{JITTER_KINDS, JitterKind, STALE, allowed, lookup};
use super::raw::{RawJitter, RawLink, RawLoss};

pub(super) const DEFAULT_PARETO_SHAPE: f64 = 2.5;

/// The step a run's links count in, and the longest delay worth keeping.
#[derive(Debug, Clone, Copy)]
pub(super) struct Clock {
    /// Step [s].
    pub(super) dt: f64,
    /// Longest delay kept [steps]: the run's length plus one, since a message delayed more
    /// never arrives within the run either.
    pub(super) limit: u64,
}

impl Clock {
    /// `d` in whole steps: `round(d / dt)`, cut at `limit`. `d` must not be negative.
    pub(super) fn round(self, d: Dur) -> u64 {
        self.cut(d.steps(self.dt).round())
    }

    /// `d` in whole steps, rounded up, cut at `limit`. `d` must not be negative.
    pub(super) fn ceil(self, d: Dur) -> u64 {
        self.cut(d.steps(self.dt).ceil())
    }

    pub(super) fn cut(self, steps: f64) -> u64 {
        if steps >= self.limit as f64 {
            self.limit
        } else {
            steps as u64
        }
    }
}

pub(super) fn check_dur(cx: &Cx, v: &Spanned<Dur>, field: &str) -> Result<Dur, ScenarioError> {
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

pub(super) fn parse_stale(s: &str) -> Result<Stale, String> {
    lookup(STALE, s).ok_or_else(|| format!("must be one of {}; got {s:?}", allowed(STALE)))
}

/// The kind of a tagged table (jitter, loss) and the fields it takes.
pub(super) trait TableKind: Copy {
    /// The fields of a table of this kind, `kind` aside.
    fn fields(self) -> &'static [&'static str];
}

impl TableKind for JitterKind {
    fn fields(self) -> &'static [&'static str] {
        JitterKind::fields(self)
    }
}

/// A loss model, `link.loss.kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum LossKind {
    None,
    Bernoulli,
    GilbertElliott,
}

impl TableKind for LossKind {
    fn fields(self) -> &'static [&'static str] {
        match self {
            LossKind::None => &[],
            LossKind::Bernoulli => &["p"],
            LossKind::GilbertElliott => &["p_gb", "p_bg", "loss_good", "loss_bad"],
        }
    }
}

/// `link.loss.kind`.
pub(super) const LOSS_KINDS: &[(&str, LossKind)] = &[
    ("none", LossKind::None),
    ("bernoulli", LossKind::Bernoulli),
    ("gilbert-elliott", LossKind::GilbertElliott),
];

/// The `kind` of a tagged table (jitter, loss), checked: given, one of `kinds`, and every
/// `present` field one that it takes.
pub(super) fn check_kind<'a, T: TableKind>(
    cx: &Cx,
    span: &Range<usize>,
    at: &str,
    what: &str,
    kind: Option<&'a Spanned<String>>,
    kinds: &[(&str, T)],
    present: &[(&str, Range<usize>)],
) -> Result<(&'a str, T), ScenarioError> {
    let Some(kind) = kind else {
        return Err(cx.at(
            span.clone(),
            join(at, "kind"),
            format!("missing; one of {}", allowed(kinds)),
        ));
    };
    let Some(found) = lookup(kinds, kind.get_ref()) else {
        return Err(cx.at(
            kind.span(),
            join(at, "kind"),
            format!(
                "must be one of {}; got {:?}",
                allowed(kinds),
                kind.get_ref()
            ),
        ));
    };
    let takes = found.fields();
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
    Ok((kind.get_ref().as_str(), found))
}

impl RawJitter {
    pub(super) fn resolve(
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
        let (kind, found) = check_kind(
            cx,
            span,
            at,
            "jitter",
            self.kind.as_ref(),
            JITTER_KINDS,
            &present,
        )?;
        let need = |v: &Option<Spanned<Dur>>, name: &str| {
            let field = join(at, name);
            let v = v.as_ref().ok_or_else(|| {
                cx.at(
                    span.clone(),
                    &field,
                    format!("missing; a {kind} jitter needs it"),
                )
            })?;
            let d = check_dur(cx, v, &field)?;
            let steps = d.steps(clock.dt);
            if steps.is_finite() {
                Ok(steps)
            } else {
                // The resolved file would hold `inf steps`, which no parser reads back.
                Err(cx.at(
                    v.span(),
                    &field,
                    format!(
                        "must be a finite number of steps of dt = {} s, got {d}",
                        clock.dt
                    ),
                ))
            }
        };
        Ok(match found {
            JitterKind::None => Jitter::None,
            JitterKind::Uniform => Jitter::Uniform {
                max: need(&self.max, "max")?,
            },
            JitterKind::Normal => Jitter::Normal {
                std: need(&self.std, "std")?,
            },
            JitterKind::Pareto => Jitter::Pareto {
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
    pub(super) fn resolve(
        &self,
        cx: &Cx,
        span: &Range<usize>,
        at: &str,
    ) -> Result<Loss, ScenarioError> {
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
        let (kind, found) = check_kind(
            cx,
            span,
            at,
            "loss",
            self.kind.as_ref(),
            LOSS_KINDS,
            &present,
        )?;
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
        Ok(match found {
            LossKind::None => Loss::None,
            LossKind::Bernoulli => Loss::Bernoulli {
                p: need(&self.p, "p")?,
            },
            LossKind::GilbertElliott => Loss::GilbertElliott {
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
pub(super) struct LinkFields {
    pub(super) latency: Option<u64>,
    pub(super) jitter: Option<Jitter>,
    pub(super) loss: Option<Loss>,
    pub(super) reorder: Option<bool>,
    pub(super) stale: Option<Stale>,
    /// With its span and field path, for the error when it is below the latency.
    pub(super) max_delay: Option<(u64, Range<usize>, String)>,
}

impl RawLink {
    pub(super) fn resolve(
        &self,
        cx: &Cx,
        at: &str,
        clock: Clock,
    ) -> Result<LinkFields, ScenarioError> {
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

#[cfg(test)]
mod tests {
    use agents::Agent;
    use agents::link::LinkModel;

    use super::*;
    use crate::scenario::test_util::*;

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
    #[allow(clippy::too_many_lines)] // one table of cases, read top to bottom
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
}
