//! The leader, its reference path, the robots' bodies and the gains, resolved from their raw
//! tables with their defaults.

use std::ops::Range;

use agents::Scheme;
use agents::follower::FollowerGains;
use agents::leader::KanayamaGains;
use agents::link::{LinkModel, Stale};
use agents::reference::{Path, PathError};
use agents::torque::MracParams;
use ipc_types::Level;
use ipc_types::plant_to_agents::RobotState;
use plant::{BodyParams, Pose};
use toml::Spanned;

use super::errors::{Cx, Rule, ScenarioError, join};
use super::expr::{Num, Nums};
use super::names::{LEVELS, SCHEMES, allowed, lookup};
use super::raw::{RawGains, RawLeader, RawPath, RawRobot};

const DEFAULT_SPEED: f64 = 5.0;
const DEFAULT_FACTORS: [f64; 2] = [1.5, 0.5];

pub(super) fn pose_of(p: &Nums<3>) -> Pose {
    let [x, y, theta] = p.0;
    Pose {
        x: x.0,
        y: y.0,
        theta: theta.0,
    }
}

pub(super) fn pose_array(p: Pose) -> [f64; 3] {
    [p.x, p.y, p.theta]
}

/// The pose exactly in the slot `(l_d, phi_d)` of `parent`, with the parent's heading:
/// `p = p_L + R(theta_L) [l_d cos(phi_d); l_d sin(phi_d)]`.
pub(super) fn slot_pose(parent: Pose, l_d: f64, phi_d: f64) -> Pose {
    let (s, c) = parent.theta.sin_cos();
    let (lx, ly) = (l_d * phi_d.cos(), l_d * phi_d.sin());
    Pose {
        x: parent.x + c * lx - s * ly,
        y: parent.y + s * lx + c * ly,
        theta: parent.theta,
    }
}

/// The separation and bearing `(l, phi)` of `own` from `parent` (eq 1).
pub(super) fn measure(own: Pose, parent: Pose) -> (f64, f64) {
    let state = |p: Pose| RobotState {
        x: p.x,
        y: p.y,
        theta: p.theta,
        ..RobotState::default()
    };
    agents::separation_bearing(&state(own), &state(parent))
}

pub(super) fn parse_level(cx: &Cx, s: &Spanned<String>) -> Result<Level, ScenarioError> {
    lookup(LEVELS, s.get_ref()).ok_or_else(|| {
        cx.at(
            s.span(),
            "level",
            format!("must be one of {}; got {:?}", allowed(LEVELS), s.get_ref()),
        )
    })
}

pub(super) fn parse_scheme(
    cx: &Cx,
    s: &Spanned<String>,
    field: &str,
) -> Result<Scheme, ScenarioError> {
    lookup(SCHEMES, s.get_ref()).ok_or_else(|| {
        cx.at(
            s.span(),
            field,
            format!("must be one of {}; got {:?}", allowed(SCHEMES), s.get_ref()),
        )
    })
}

/// One robot, resolved.
#[derive(Debug, Clone)]
pub(super) struct Robot {
    pub(super) pose: Pose,
    pub(super) body: BodyParams,
    pub(super) m_hat0: f64,
    pub(super) i_hat0: f64,
    /// `None` for the leader.
    pub(super) follow: Option<Follow>,
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Follow {
    pub(super) parent: usize,
    pub(super) l_d: f64,
    pub(super) phi_d: f64,
    pub(super) scheme: Scheme,
    /// The link from the parent [steps].
    pub(super) link: LinkModel,
    pub(super) stale: Stale,
}

/// A robot's own body fields, each overriding `[robot]`.
#[derive(Clone, Copy)]
pub(super) struct BodyFields<'a> {
    pub(super) mass: Option<&'a Spanned<Num>>,
    pub(super) inertia: Option<&'a Spanned<Num>>,
    pub(super) mass_estimate: Option<&'a Spanned<Num>>,
    pub(super) inertia_estimate: Option<&'a Spanned<Num>>,
}

impl BodyFields<'_> {
    pub(super) const NONE: BodyFields<'static> = BodyFields {
        mass: None,
        inertia: None,
        mass_estimate: None,
        inertia_estimate: None,
    };
}

/// `[robot]`, resolved.
pub(super) struct RobotDefaults {
    pub(super) body: BodyParams,
    pub(super) factors: Vec<f64>,
    /// Where `[robot]` gives `estimate_factors`, `mass` and `inertia` (for an estimate that
    /// overflows, `f * mass` or `f * inertia`).
    spans: DefaultSpans,
}

#[derive(Default)]
struct DefaultSpans {
    factors: Vec<Range<usize>>,
    mass: Option<Range<usize>>,
    inertia: Option<Range<usize>>,
}

impl RobotDefaults {
    pub(super) fn resolve(cx: &Cx, r: &RawRobot) -> Result<Self, ScenarioError> {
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
        let spans = DefaultSpans {
            factors: r
                .estimate_factors
                .as_ref()
                .map(|l| l.get_ref().iter().map(Spanned::span).collect())
                .unwrap_or_default(),
            mass: r.mass.as_ref().map(Spanned::span),
            inertia: r.inertia.as_ref().map(Spanned::span),
        };
        Ok(Self {
            body,
            factors,
            spans,
        })
    }

    /// Robot `i`'s body and initial estimates `(m^0, I^0)`.
    pub(super) fn robot(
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
        // An estimate given by its factor must be finite too (1e308 * 1.5 is not).
        let product = |own_span: Option<&Spanned<Num>>,
                       default_span: &Option<Range<usize>>,
                       name: &str,
                       v: f64| {
            if (f * v).is_finite() {
                return Ok(());
            }
            let span = own_span
                .map(Spanned::span)
                .or_else(|| self.spans.factors.get(i % self.factors.len()).cloned())
                .or_else(|| default_span.clone())
                .unwrap_or(0..0);
            Err(cx.at(
                span,
                join(at, name),
                format!(
                    "times the estimate factor {f} gives an initial estimate of {}: must be \
                     finite, got {v}",
                    f * v
                ),
            ))
        };
        if own.mass_estimate.is_none() {
            product(own.mass, &self.spans.mass, "mass", mass)?;
        }
        if own.inertia_estimate.is_none() {
            product(own.inertia, &self.spans.inertia, "inertia", inertia)?;
        }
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
pub(super) struct Gains {
    pub(super) leader: KanayamaGains,
    pub(super) follower: FollowerGains,
    pub(super) mrac: MracParams,
}

impl Gains {
    pub(super) fn resolve(cx: &Cx, g: &RawGains) -> Result<Self, ScenarioError> {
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
    pub(super) fn present(&self) -> Vec<(&'static str, Range<usize>)> {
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
    pub(super) fn resolve(
        &self,
        cx: &Cx,
        span: &Range<usize>,
        at: &str,
        start: Option<Pose>,
    ) -> Result<Path, ScenarioError> {
        let kind = self.checked_kind(cx, span, at)?;
        let path = self.path(cx, span, at, kind, start.unwrap_or_default())?;
        path.sampler()
            .map_err(|e| self.sampler_error(cx, span, at, &e))?;
        Ok(path)
    }

    /// The `kind`, one of the four, with only fields that this kind takes.
    fn checked_kind(&self, cx: &Cx, span: &Range<usize>, at: &str) -> Result<&str, ScenarioError> {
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
        Ok(kind)
    }

    /// The path of a checked `kind`, its defaults from `s`, the leader's pose.
    fn path(
        &self,
        cx: &Cx,
        span: &Range<usize>,
        at: &str,
        kind: &str,
        s: Pose,
    ) -> Result<Path, ScenarioError> {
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
        Ok(match kind {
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
                    .map(|Nums([x, y])| [x.0, y.0])
                    .collect(),
                v: get(&self.v, DEFAULT_SPEED),
                corner_radius: get(&self.corner_radius, 0.0),
            },
        })
    }

    /// [`Path::sampler`]'s refusal, at the field it names.
    fn sampler_error(
        &self,
        cx: &Cx,
        span: &Range<usize>,
        at: &str,
        e: &PathError,
    ) -> ScenarioError {
        match e {
            PathError::Bad { field, what, value } => {
                let field_span = self
                    .present()
                    .into_iter()
                    .find(|(n, _)| n == field)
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
        }
    }
}

/// The leader's reference path and the leader itself, robot 0.
pub(super) fn resolve_leader(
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

#[cfg(test)]
mod tests {
    use agents::Role;
    use agents::follower::C2Gains;

    use super::*;
    use crate::scenario::test_util::*;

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
}
