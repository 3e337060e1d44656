//! The scenario file as written: serde structs, every table `deny_unknown_fields` and every
//! value [`Spanned`] so that an error can point at it. The fields, units and defaults of the
//! format are documented here.

use agents::follower::{C2Gains, Case1Gains, PaperTanhGains, SwitchParams, UnifiedGains};
use agents::leader::KanayamaGains;
use agents::torque::MracParams;
use serde::Deserialize;
use toml::Spanned;

use super::duration::Dur;
use super::errors::{Cx, Rule, ScenarioError, join};
use super::expr::{Num, NumList, Nums};

/// A scenario file. Every field is optional unless it says *required*.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "scenario")]
pub(super) struct RawScenario {
    /// Scenario name, used in reports and for the run folder: 1 to 200 bytes, not `.` or `..`,
    /// no `/`, `\` or control characters.
    /// Default: the file stem (`paper-line` for `scenarios/paper-line.toml`).
    pub(super) name: Option<Spanned<String>>,
    /// One line saying what the scenario shows. Default: none.
    pub(super) description: Option<String>,
    /// Simulated duration [s], positive; the run has `round(duration / dt)` steps. Default: 100.
    pub(super) duration: Option<Spanned<Num>>,
    /// Integration and control step [s], positive. Default: 0.0005.
    pub(super) dt: Option<Spanned<Num>>,
    /// Motion model: `"kinematic"` or `"dynamic"`. Default: `"dynamic"`.
    pub(super) level: Option<Spanned<String>>,
    /// Law of every follower that does not choose its own: `"paper"`, `"corrected"` or
    /// `"unified"`. Default: `"unified"`.
    pub(super) scheme: Option<Spanned<String>>,
    /// Seed of every random draw of the run (link models), an integer >= 0. Default: 0.
    pub(super) seed: Option<Spanned<i64>>,
    /// The leader, robot 0, and its reference path. Default: at the origin, heading +x, on a
    /// line at 5 px/s.
    pub(super) leader: Option<Spanned<RawLeader>>,
    /// The followers, robots 1, 2, ... in file order. Exactly one of `[[followers]]` and
    /// `[formation]` is required (`followers = []` for a leader alone).
    pub(super) followers: Option<Spanned<Vec<Spanned<RawFollower>>>>,
    /// Shorthand for a regular formation, instead of `[[followers]]`.
    pub(super) formation: Option<Spanned<RawFormation>>,
    /// The robots' bodies and the initial errors of their estimates.
    #[serde(default)]
    pub(super) robot: RawRobot,
    /// Control gains; every one defaults to control-laws.md section 12.
    #[serde(default)]
    pub(super) gains: RawGains,
    /// Bounds on every robot's commanded velocities. Default: unbounded.
    #[serde(default)]
    pub(super) saturation: RawSaturation,
    /// The impairments of every follower's link from its parent. Default: ideal links.
    #[serde(default)]
    pub(super) network: RawLink,
    /// The band within which a follower counts as settled, and the band the formation should
    /// stay within.
    #[serde(default)]
    pub(super) metrics: RawMetrics,
    /// Changes at chosen times of the run (links, slots); see `events.rs`. Default: none.
    pub(super) events: Option<Spanned<Vec<Spanned<super::events::RawEvent>>>>,
}

/// `[leader]`: robot 0.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "leader")]
pub(super) struct RawLeader {
    /// Initial pose `[x [px], y [px], theta [rad]]`. Default: the path's reference pose at t = 0.
    pub(super) pose: Option<Nums<3>>,
    /// Reference path, an inline table or `[leader.path]`. Default: `{ kind = "line" }`, a line
    /// from the leader's pose at 5 px/s.
    pub(super) path: Option<Spanned<RawPath>>,
    /// True mass m [kg], positive. Default: `robot.mass`.
    pub(super) mass: Option<Spanned<Num>>,
    /// True inertia I [kg px^2], positive. Default: `robot.inertia`.
    pub(super) inertia: Option<Spanned<Num>>,
    /// Initial mass estimate m^0 [kg], positive. Default: `f_0 * mass` (see
    /// `robot.estimate_factors`).
    pub(super) mass_estimate: Option<Spanned<Num>>,
    /// Initial inertia estimate I^0 [kg px^2], positive. Default: `f_0 * inertia`.
    pub(super) inertia_estimate: Option<Spanned<Num>>,
}

/// `leader.path`: the reference path. `kind` selects the shape, and each kind takes only its own
/// fields (see `agents::reference::Path`).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "path")]
pub(super) struct RawPath {
    /// `"line"`, `"circle"`, `"figure-eight"` or `"polyline"`. Default: `"line"`.
    pub(super) kind: Option<Spanned<String>>,
    /// line, circle: start x [px]. Default: the leader's pose (0 without a pose).
    pub(super) x0: Option<Spanned<Num>>,
    /// line, circle: start y [px]. Default: the leader's pose (0 without a pose).
    pub(super) y0: Option<Spanned<Num>>,
    /// line, circle: start heading [rad]. Default: the leader's pose (0 without a pose).
    pub(super) theta0: Option<Spanned<Num>>,
    /// line, circle, polyline: speed v_R [px/s], positive. Default: 5.
    pub(super) v: Option<Spanned<Num>>,
    /// circle: turn rate w_R [rad/s], non-zero; the radius is v/w, a left turn for w > 0.
    /// *Required* for a circle.
    pub(super) w: Option<Spanned<Num>>,
    /// figure-eight: centre x [px]; the path passes the centre at t = 0 heading pi/4.
    /// Default: the leader's pose (0 without a pose).
    pub(super) cx: Option<Spanned<Num>>,
    /// figure-eight: centre y [px]. Default: the leader's pose (0 without a pose).
    pub(super) cy: Option<Spanned<Num>>,
    /// figure-eight: half width a [px], positive (`x = cx + a sin(W t)`,
    /// `y = cy + (a/2) sin(2 W t)`). *Required* for a figure-eight.
    pub(super) a: Option<Spanned<Num>>,
    /// figure-eight: time for one figure [s], positive (`W = 2 pi / period`). *Required* for a
    /// figure-eight.
    pub(super) period: Option<Spanned<Num>>,
    /// polyline: waypoints `[[x, y], ...]` [px], at least two, each distinct from the one before;
    /// straight on after the last. *Required* for a polyline.
    pub(super) points: Option<Spanned<Vec<Nums<2>>>>,
    /// polyline: radius of the arcs that round the corners [px], zero or positive (shrunk where a
    /// segment is too short). Default: 0 (sharp corners).
    pub(super) corner_radius: Option<Spanned<Num>>,
}

/// `[[followers]]`: one follower; the k-th entry (from 1) is robot k.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "follower")]
pub(super) struct RawFollower {
    /// The robot it follows: 0 (the leader) or another follower's id. *Required*: a scenario has
    /// exactly one leader, the `[leader]` table, so a follower cannot go without a parent (and
    /// `"none"` is refused). Parents may come later in the file, as long as every chain of
    /// parents ends at the leader.
    pub(super) parent: Option<Spanned<toml::Value>>,
    /// Desired separation l_d [px], positive. Default: the distance to the parent at the start
    /// (needs `pose`).
    pub(super) l_d: Option<Spanned<Num>>,
    /// Desired bearing phi_d [rad], counter-clockwise from the parent's heading (pi/2: to its
    /// left, pi: behind it). Default: the bearing from the parent at the start (needs `pose`).
    pub(super) phi_d: Option<Spanned<Num>>,
    /// Initial pose `[x [px], y [px], theta [rad]]`. Default: exactly in the slot, with the
    /// parent's heading (needs `l_d` and `phi_d`).
    pub(super) pose: Option<Nums<3>>,
    /// Follower law: `"paper"`, `"corrected"` or `"unified"`. Default: the top-level `scheme`.
    pub(super) scheme: Option<Spanned<String>>,
    /// True mass m [kg], positive. Default: `robot.mass`.
    pub(super) mass: Option<Spanned<Num>>,
    /// True inertia I [kg px^2], positive. Default: `robot.inertia`.
    pub(super) inertia: Option<Spanned<Num>>,
    /// Initial mass estimate m^0 [kg], positive. Default: `f_i * mass`.
    pub(super) mass_estimate: Option<Spanned<Num>>,
    /// Initial inertia estimate I^0 [kg px^2], positive. Default: `f_i * inertia`.
    pub(super) inertia_estimate: Option<Spanned<Num>>,
    /// This follower's link from its parent, an inline table or `[followers.link]`; each field
    /// given replaces the one of `[network]`. Default: `[network]`.
    pub(super) link: Option<RawLink>,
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
pub(super) struct RawLink {
    /// Fixed delay, zero or positive, in whole steps: `round(latency / dt)`. Default: 0.
    pub(super) latency: Option<Spanned<Dur>>,
    /// Random extra delay of each message, added to the latency (the total truncated at zero).
    /// Default: `{ kind = "none" }`.
    pub(super) jitter: Option<Spanned<RawJitter>>,
    /// Which messages are lost. Default: `{ kind = "none" }`.
    pub(super) loss: Option<Spanned<RawLoss>>,
    /// Let a message overtake an earlier one (false: in-order delivery, a late message holds
    /// back those after it). Default: false.
    pub(super) reorder: Option<bool>,
    /// What the follower does without fresh data: `"hold"` (use the last state received as it
    /// is) or `"predict"` (dead-reckon it forward over its age along a unicycle arc at its
    /// `v`, `w`). Default: `"hold"`.
    pub(super) stale: Option<Spanned<String>>,
    /// Cap on any message's delay, at least `latency`, rounded up to whole steps; it sizes the
    /// follower's receive buffer. Default: `ceil(latency + J)`, J = 0 without jitter, `max` for
    /// uniform, `6 std` for normal, `scale (1000^(1/shape) - 1)` for pareto (its 99.9 %
    /// quantile): tight, since every follower holds a buffer of `max_delay + 1` states.
    pub(super) max_delay: Option<Spanned<Dur>>,
}

/// `link.jitter`: the random extra delay. `kind` selects the distribution, and each kind takes
/// only its own fields.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "jitter")]
pub(super) struct RawJitter {
    /// `"none"`, `"uniform"`, `"normal"` or `"pareto"`. *Required*.
    pub(super) kind: Option<Spanned<String>>,
    /// uniform: largest extra delay, a duration, zero or positive (uniform on `[0, max]`).
    /// *Required* for uniform.
    pub(super) max: Option<Spanned<Dur>>,
    /// normal: standard deviation, a duration, zero or positive (mean 0). *Required* for normal.
    pub(super) std: Option<Spanned<Dur>>,
    /// pareto: scale, a duration, zero or positive (Lomax: `scale ((1-u)^(-1/shape) - 1)`, mean
    /// `scale / (shape - 1)`). *Required* for pareto.
    pub(super) scale: Option<Spanned<Dur>>,
    /// pareto: tail index, positive (> 1 for a finite mean, > 2 for a finite variance).
    /// Default: 2.5.
    pub(super) shape: Option<Spanned<Num>>,
}

/// `link.loss`: which messages are lost. `kind` selects the model, and each kind takes only its
/// own fields. Every probability is in [0, 1].
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "loss")]
pub(super) struct RawLoss {
    /// `"none"`, `"bernoulli"` or `"gilbert-elliott"`. *Required*.
    pub(super) kind: Option<Spanned<String>>,
    /// bernoulli: probability that a message is lost, independently of the others. *Required*
    /// for bernoulli.
    pub(super) p: Option<Spanned<Num>>,
    /// gilbert-elliott: P(good -> bad) per message; stationary P(bad) = p_gb / (p_gb + p_bg).
    /// *Required* for gilbert-elliott.
    pub(super) p_gb: Option<Spanned<Num>>,
    /// gilbert-elliott: P(bad -> good) per message; mean bad sojourn 1 / p_bg messages.
    /// *Required* for gilbert-elliott.
    pub(super) p_bg: Option<Spanned<Num>>,
    /// gilbert-elliott: loss probability in the good state. Default: 0.
    pub(super) loss_good: Option<Spanned<Num>>,
    /// gilbert-elliott: loss probability in the bad state. Default: 1.
    pub(super) loss_bad: Option<Spanned<Num>>,
}

/// `[formation]`: a regular formation in one table, instead of `[[followers]]`.
///
/// Robot i (1 ..= `followers`) has the slot `(l_d, phi_d[(i - 1) % len])`. Its nominal start is
/// exactly in that slot with its parent's heading, computed outwards from the leader's pose; it
/// starts at the nominal pose plus `(s dx, dy, s dtheta)`, s = +1 for odd i and -1 for even i.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "formation")]
pub(super) struct RawFormation {
    /// `"chain"` (robot i follows robot i - 1), `"star"` (every follower follows the leader) or
    /// `"tree"` (robot i follows robot (i - 1) / branching: a complete tree in breadth-first
    /// order, child j of a robot taking bearing `phi_d[j % len]`). *Required*.
    pub(super) kind: Option<Spanned<String>>,
    /// `"tree"` only: children per robot, >= 1. Default: 2.
    pub(super) branching: Option<Spanned<i64>>,
    /// Number of followers, 1 ..= 999,999; `--followers` replaces it. *Required* unless
    /// `--followers` is given.
    pub(super) followers: Option<Spanned<i64>>,
    /// Desired separation l_d [px] of every follower, positive. *Required*.
    pub(super) l_d: Option<Spanned<Num>>,
    /// Desired bearing phi_d [rad]: one value for every follower, or a list cycled over
    /// followers 1, 2, .... *Required*.
    pub(super) phi_d: Option<Spanned<NumList>>,
    /// Start offset `[dx [px], dy [px], dtheta [rad]]` from the nominal pose, in the world frame,
    /// dx and dtheta with alternating sign. Default: `[0, 0, 0]`.
    pub(super) offset: Option<Nums<3>>,
}

/// `[robot]`: the body of every robot (the leader and followers may override mass and inertia).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "robot")]
pub(super) struct RawRobot {
    /// True mass m [kg], positive. Default: 10.
    pub(super) mass: Option<Spanned<Num>>,
    /// True inertia I about the vertical axis [kg px^2], positive. Default: 2000.
    pub(super) inertia: Option<Spanned<Num>>,
    /// Wheel radius R [px], positive. Default: 5.
    pub(super) wheel_radius: Option<Spanned<Num>>,
    /// Half the track width L [px] (axle centre to wheel), positive. Default: 20.
    pub(super) half_track: Option<Spanned<Num>>,
    /// Robot i starts its adaptive loop with `m^0 = f_i m` and `I^0 = f_i I`,
    /// `f_i = estimate_factors[i % len]`; each positive, at least one. Default: `[1.5, 0.5]`
    /// (+-50 % wrong, alternating, control-laws.md section 11).
    pub(super) estimate_factors: Option<Spanned<Vec<Spanned<Num>>>>,
}

/// `[saturation]`: `|v_d| <= v_max`, `|w_d| <= w_max` for every robot (section 11).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "saturation")]
pub(super) struct RawSaturation {
    /// Bound on the commanded linear velocity [px/s], positive. Default: none.
    pub(super) v_max: Option<Spanned<Num>>,
    /// Bound on the commanded angular velocity [rad/s], positive. Default: none.
    pub(super) w_max: Option<Spanned<Num>>,
}

/// `[metrics]`: a follower is settled while `|l - l_d| < settle_l_frac l_d` and
/// `|phi - phi_d| < settle_phi`; it is in the formation band while `|l - l_d| < band_l_frac l_d`
/// and `|phi - phi_d| < band_phi` (the wider band the formation should stay within, under link
/// impairments too).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "metrics")]
pub(super) struct RawMetrics {
    /// Settling separation band, a fraction of l_d, positive. Default: 0.01.
    pub(super) settle_l_frac: Option<Spanned<Num>>,
    /// Settling bearing band [rad], positive. Default: 0.01.
    pub(super) settle_phi: Option<Spanned<Num>>,
    /// Formation separation band, a fraction of l_d, positive. Default: 0.1.
    pub(super) band_l_frac: Option<Spanned<Num>>,
    /// Formation bearing band [rad], positive. Default: 0.1.
    pub(super) band_phi: Option<Spanned<Num>>,
}

/// `[gains]`: the gains of every law. Each table and field is optional; a missing one keeps the
/// default of control-laws.md section 12.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename = "gains")]
pub(super) struct RawGains {
    /// `[gains.leader]`: the leader's Kanayama law (eq 8).
    #[serde(default)]
    pub(super) leader: RawKanayama,
    /// `[gains.case1]`: the turning case, eq 12 (paper and corrected schemes).
    #[serde(default)]
    pub(super) case1: RawCase1,
    /// `[gains.paper]`: eq 14 as printed, regularised (paper scheme).
    #[serde(default)]
    pub(super) paper: RawPaperTanh,
    /// `[gains.c2]`: law C2 (corrected scheme).
    #[serde(default)]
    pub(super) c2: RawC2,
    /// `[gains.unified]`: law U (unified scheme).
    #[serde(default)]
    pub(super) unified: RawUnified,
    /// `[gains.switching]`: mode switching of section 7 (paper and corrected schemes).
    #[serde(default)]
    pub(super) switching: RawSwitching,
    /// `[gains.mrac]`: the adaptive torque loop of section 10 (`tau_f` also at the kinematic
    /// level).
    #[serde(default)]
    pub(super) mrac: RawMrac,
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
        pub(super) struct $raw {
            $( $(#[$fdoc])* pub(super) $field: Option<Spanned<Num>>, )*
        }

        impl $raw {
            /// The defaults with every given field checked and laid over them.
            pub(super) fn resolve(&self, cx: &Cx, at: &str) -> Result<$out, ScenarioError> {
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
pub(super) struct RawUnified {
    /// c1 [1/s], zero or positive. Default: 1.
    pub(super) c1: Option<Spanned<Num>>,
    /// c2 [1/px^2], zero or positive. Default: 0.04.
    pub(super) c2: Option<Spanned<Num>>,
    /// c3 [1/s], zero or positive. Default: 2.
    pub(super) c3: Option<Spanned<Num>>,
    /// Pseudo-Huber scale rho [px], positive. Default: 20.
    pub(super) rho: Option<Spanned<Num>>,
    /// Below this slot speed v_r [px/s] beta is held, positive. Default: 0.5.
    pub(super) v_rmin: Option<Spanned<Num>>,
    /// Add beta' to w_r; needs the parent's acceleration, which nests one numerical derivative
    /// per robot in a chain. Default: false.
    pub(super) use_dbeta: Option<bool>,
}

impl RawUnified {
    pub(super) fn resolve(&self, cx: &Cx, at: &str) -> Result<UnifiedGains, ScenarioError> {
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
