//! Follower laws in l-phi coordinates (control-laws.md sections 2-8).
//!
//! Relative coordinates of the follower F in its parent L's body frame (eq 1-4, corrected):
//! ```text
//! [L_x; L_y] = R(theta_L)^T [X_F - X_L; Y_F - Y_L],  l = hypot(L_x, L_y),  phi = atan2(L_y, L_x)
//! L_xd = l_d cos(phi_d),  L_yd = l_d sin(phi_d)
//! x_e = L_xd - L_x,  y_e = L_yd - L_y,  theta_e = wrap(theta_F - theta_L)
//! f1 = v_L - w_L L_yd,  f2 = w_L L_xd,  f1' = a_vL - a_wL L_yd,  f2' = a_wL L_xd
//! ```
//! Three selectable schemes ([`Scheme`]): `paper` (eq 12 and eq 14-16 as printed, regularised as
//! section 6 says), `corrected` (corrected eq 12 + law C2 with hysteresis switching and bumpless
//! transfer, section 7) and `unified` (law U, section 8, the default).

use crate::wrap;
use ipc_types::agents_to_plant::Mode;
use ipc_types::plant_to_agents::RobotState;
use serde::{Deserialize, Serialize};

/// Which follower law a follower runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    /// Eq 12 and eq 14-16 exactly as printed (eq 14 regularised as section 6 says). Kept to show
    /// how they fail: the straight case never corrects a lateral offset.
    Paper,
    /// Corrected eq 12 (turning case) and law C2 (straight case), hysteresis switching and
    /// bumpless transfer.
    Corrected,
    /// Law U for any w_L, no switching.
    #[default]
    Unified,
}

impl Scheme {
    /// The names accepted in scenario files and on the command line.
    pub const NAMES: &'static str = "paper, corrected, unified";
}

impl std::str::FromStr for Scheme {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(Self::Paper),
            "corrected" => Ok(Self::Corrected),
            "unified" => Ok(Self::Unified),
            _ => Err(format!("unknown scheme {s:?}; allowed: {}", Self::NAMES)),
        }
    }
}

/// The formation slot: where the follower should sit relative to its parent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slot {
    /// Desired separation l_d [px].
    pub l_d: f64,
    /// Desired bearing phi_d [rad], from the parent's heading, counter-clockwise.
    pub phi_d: f64,
}

/// Error coordinates and slot velocity of one follower at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Errors {
    /// x_e = L_xd - L_x [px].
    pub xe: f64,
    /// y_e = L_yd - L_y [px].
    pub ye: f64,
    /// theta_e = wrap(theta_F - theta_L) [rad].
    pub the: f64,
    /// L_xd [px].
    pub lxd: f64,
    /// L_yd [px].
    pub lyd: f64,
    /// f1 = v_L - w_L L_yd [px/s].
    pub f1: f64,
    /// f2 = w_L L_xd [px/s].
    pub f2: f64,
    /// f1' = a_vL - a_wL L_yd [px/s^2].
    pub df1: f64,
    /// f2' = a_wL L_xd [px/s^2].
    pub df2: f64,
    /// Parent's w_L [rad/s].
    pub w_l: f64,
    /// Parent's a_wL [rad/s^2].
    pub a_wl: f64,
}

/// Relative position `(l, phi)` of `own` in `parent`'s body frame (eq 1).
#[inline]
pub fn separation_bearing(own: &RobotState, parent: &RobotState) -> (f64, f64) {
    let (s, c) = parent.theta.sin_cos();
    let (dx, dy) = (own.x - parent.x, own.y - parent.y);
    let (lx, ly) = (dx * c + dy * s, -dx * s + dy * c);
    (lx.hypot(ly), ly.atan2(lx))
}

impl Slot {
    /// The slot in the parent's frame, `(L_xd, L_yd) = l_d (cos phi_d, sin phi_d)` [px].
    #[inline]
    pub fn offset(&self) -> (f64, f64) {
        let (sd, cd) = self.phi_d.sin_cos();
        (self.l_d * cd, self.l_d * sd)
    }

    /// Error coordinates of `own` with respect to this slot of `parent`.
    #[inline]
    pub fn errors(&self, own: &RobotState, parent: &RobotState) -> Errors {
        Self::errors_at(self.offset(), own, parent)
    }

    /// [`Slot::errors`] with the slot offset `(L_xd, L_yd)` [px] already computed.
    #[inline]
    pub fn errors_at(offset: (f64, f64), own: &RobotState, parent: &RobotState) -> Errors {
        let (s, c) = parent.theta.sin_cos();
        let (dx, dy) = (own.x - parent.x, own.y - parent.y);
        let (lx, ly) = (dx * c + dy * s, -dx * s + dy * c);
        let (lxd, lyd) = offset;
        Errors {
            xe: lxd - lx,
            ye: lyd - ly,
            the: wrap(own.theta - parent.theta),
            lxd,
            lyd,
            f1: parent.v - parent.w * lyd,
            f2: parent.w * lxd,
            df1: parent.a_v - parent.a_w * lyd,
            df2: parent.a_w * lxd,
            w_l: parent.w,
            a_wl: parent.a_w,
        }
    }
}

/// Gains of the turning-case law (eq 12).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case1Gains {
    /// k1 [1/s].
    pub k1: f64,
    /// k2 [1/s].
    pub k2: f64,
    /// k3 [1/s].
    pub k3: f64,
}

impl Default for Case1Gains {
    /// k1 = 0.05, k2 = 0.5, k3 = 1.0 (/s).
    fn default() -> Self {
        Self {
            k1: 0.05,
            k2: 0.5,
            k3: 1.0,
        }
    }
}

/// Corrected eq 12 (Li, Xiao, Cai 2005), for |w_L| >= w_lo:
/// ```text
/// alpha = (k1 y_e + f2)/w_L,  z = x_e - alpha
/// v_F = f1 + (k1+k2) z + k1^2 y_e/w_L + (k1 y_e + f2) a_wL/w_L^2 - f2'/w_L
/// w_F = w_L - k3 theta_e
/// ```
#[inline]
pub fn case1_corrected(g: &Case1Gains, e: &Errors) -> (f64, f64) {
    let w = e.w_l;
    let z = e.xe - (g.k1 * e.ye + e.f2) / w;
    let v =
        e.f1 + (g.k1 + g.k2) * z + g.k1 * g.k1 * e.ye / w + (g.k1 * e.ye + e.f2) * e.a_wl / (w * w)
            - e.df2 / w;
    (v, w - g.k3 * e.the)
}

/// Eq 12 exactly as printed, with `(w_L^-1)' = -a_wL/w_L^2`:
/// ```text
/// v_F = k2 x_e + y_e [k1^2/w_L - k1 (1/w_L)'] - k1 k2/w_L + f1 - (1/w_L)' f2 - k2 f2/w_L - f2'/w_L
/// w_F = w_L - k3 theta_e
/// ```
#[inline]
pub fn case1_printed(g: &Case1Gains, e: &Errors) -> (f64, f64) {
    let w = e.w_l;
    let dinv = -e.a_wl / (w * w);
    let v = g.k2 * e.xe + e.ye * (g.k1 * g.k1 / w - g.k1 * dinv) - g.k1 * g.k2 / w + e.f1
        - dinv * e.f2
        - g.k2 * e.f2 / w
        - e.df2 / w;
    (v, w - g.k3 * e.the)
}

/// Gains of eq 14 as printed, regularised.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperTanhGains {
    /// c1 [px/s].
    pub c1: f64,
    /// c2 [1/s].
    pub c2: f64,
    /// c3 [1/s] (c3 >= c1 is needed for V' <= 0).
    pub c3: f64,
    /// tanh scale rho [px].
    pub rho: f64,
    /// Regularisation epsilon of zeta.
    pub eps: f64,
}

impl Default for PaperTanhGains {
    /// c1 = 5, c2 = 1, c3 = 5, rho = 1 px, eps = 0.05.
    fn default() -> Self {
        Self {
            c1: 5.0,
            c2: 1.0,
            c3: 5.0,
            rho: 1.0,
            eps: 0.05,
        }
    }
}

/// Eq 14-16 as printed, regularised as section 6 says:
/// ```text
/// a = tanh(x_e/rho), b = tanh(y_e/rho), S = a cos(theta_e) + b sin(theta_e), N = f1 a + f2 b
/// v_F = c1 (a cos(theta_e) - b sin(theta_e)) + N S/(S^2 + eps^2)
/// w_F = w_L - c2 theta_e - c3 theta_e b^2
/// ```
#[inline]
pub fn case2_printed(g: &PaperTanhGains, e: &Errors) -> (f64, f64) {
    let a = (e.xe / g.rho).tanh();
    let b = (e.ye / g.rho).tanh();
    let (s, c) = e.the.sin_cos();
    let big_s = a * c + b * s;
    let n = e.f1 * a + e.f2 * b;
    let v = g.c1 * (a * c - b * s) + n * big_s / (big_s * big_s + g.eps * g.eps);
    let w = e.w_l - g.c2 * e.the - g.c3 * e.the * b * b;
    (v, w)
}

/// Gains of the corrected straight-case law C2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct C2Gains {
    /// c1 [px/s].
    pub c1: f64,
    /// c2 [1/px].
    pub c2: f64,
    /// c3 [1/s].
    pub c3: f64,
    /// tanh scale rho [px].
    pub rho: f64,
}

impl Default for C2Gains {
    /// c1 = 20 px/s, c2 = 0.8 /px, c3 = 2 /s, rho = 20 px.
    fn default() -> Self {
        Self {
            c1: 20.0,
            c2: 0.8,
            c3: 2.0,
            rho: 20.0,
        }
    }
}

impl C2Gains {
    /// Law C2:
    /// ```text
    /// a = tanh(x_e/rho), b = tanh(y_e/rho), S = a cos(theta_e) + b sin(theta_e),
    /// Q = b cos(theta_e) - a sin(theta_e)
    /// v_F = f1 cos(theta_e) + c1 S,   w_F = w_L + c2 f1 Q - c3 sin(theta_e)
    /// ```
    #[inline]
    pub fn command(&self, e: &Errors) -> (f64, f64) {
        let a = (e.xe / self.rho).tanh();
        let b = (e.ye / self.rho).tanh();
        let (s, c) = e.the.sin_cos();
        let big_s = a * c + b * s;
        let q = b * c - a * s;
        (
            e.f1 * c + self.c1 * big_s,
            e.w_l + self.c2 * e.f1 * q - self.c3 * s,
        )
    }

    /// `V = rho ln cosh(x_e/rho) + rho ln cosh(y_e/rho) + (1 - cos(theta_e))/c2`.
    pub fn lyapunov(&self, xe: f64, ye: f64, the: f64) -> f64 {
        self.rho * (xe / self.rho).cosh().ln()
            + self.rho * (ye / self.rho).cosh().ln()
            + (1.0 - the.cos()) / self.c2
    }
}

/// Gains of the unified law U.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnifiedGains {
    /// c1 [1/s].
    pub c1: f64,
    /// c2 [1/px^2].
    pub c2: f64,
    /// c3 [1/s].
    pub c3: f64,
    /// Pseudo-Huber scale rho [px].
    pub rho: f64,
    /// Below this slot speed v_r [px/s], beta is held.
    pub v_rmin: f64,
    /// Add beta' to w_r (needs the parent's acceleration; off by default).
    pub use_dbeta: bool,
}

impl Default for UnifiedGains {
    /// c1 = 1 /s, c2 = 0.04 /px^2, c3 = 2 /s, rho = 20 px, v_rmin = 0.5, use_dbeta = false.
    fn default() -> Self {
        Self {
            c1: 1.0,
            c2: 0.04,
            c3: 2.0,
            rho: 20.0,
            v_rmin: 0.5,
            use_dbeta: false,
        }
    }
}

impl UnifiedGains {
    /// Law U:
    /// ```text
    /// v_r = hypot(f1, f2), beta = atan2(f2, f1), psi = wrap(theta_e - beta)
    /// p = x_e cos(theta_e) + y_e sin(theta_e),  q = -x_e sin(theta_e) + y_e cos(theta_e)
    /// g = 1/sqrt(1 + (x_e^2 + y_e^2)/rho^2)
    /// v_F = v_r cos(psi) + c1 g p,   w_F = w_r + c2 v_r g q - c3 sin(psi)
    /// w_r = w_L [+ beta', beta' = (f1 f2' - f2 f1')/max(v_r^2, v_rmin^2)]
    /// ```
    /// `beta_hold` is `(cos beta, sin beta)` of the last beta used; it is kept when
    /// `v_r < v_rmin` and updated otherwise. No trigonometry is needed for it:
    /// `(cos beta, sin beta) = (f1, f2)/v_r`, and `cos psi`, `sin psi` follow from the angle
    /// difference formulas (the same values as `wrap(theta_e - beta)` would give).
    #[inline]
    pub fn command(&self, e: &Errors, beta_hold: &mut (f64, f64)) -> (f64, f64) {
        let vr = e.f1.hypot(e.f2);
        if vr >= self.v_rmin {
            *beta_hold = (e.f1 / vr, e.f2 / vr);
        }
        let (cb, sb) = *beta_hold;
        let (s, c) = e.the.sin_cos();
        let (cos_psi, sin_psi) = (c * cb + s * sb, s * cb - c * sb);
        let p = e.xe * c + e.ye * s;
        let q = -e.xe * s + e.ye * c;
        let g = 1.0 / (1.0 + (e.xe * e.xe + e.ye * e.ye) / (self.rho * self.rho)).sqrt();
        let mut wr = e.w_l;
        if self.use_dbeta {
            wr += (e.f1 * e.df2 - e.f2 * e.df1) / (vr * vr).max(self.v_rmin * self.v_rmin);
        }
        (
            vr * cos_psi + self.c1 * g * p,
            wr + self.c2 * vr * g * q - self.c3 * sin_psi,
        )
    }

    /// `V = rho (sqrt(rho^2 + x_e^2 + y_e^2) - rho) + (1 - cos(psi))/c2`.
    pub fn lyapunov(&self, xe: f64, ye: f64, psi: f64) -> f64 {
        self.rho * ((self.rho * self.rho + xe * xe + ye * ye).sqrt() - self.rho)
            + (1.0 - psi.cos()) / self.c2
    }
}

/// Mode switching of section 7.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwitchParams {
    /// Enter case 1 above this |w_L| [rad/s].
    pub w_hi: f64,
    /// Leave case 1 below this |w_L| [rad/s].
    pub w_lo: f64,
    /// Steady-turn bound on |a_wL| [rad/s^2]; case 1 is left above twice this.
    pub dw_max: f64,
    /// How long the entry condition must hold [s].
    pub t_dwell: f64,
    /// Time constant of the bumpless transfer [s].
    pub t_b: f64,
}

impl Default for SwitchParams {
    /// w_hi = 0.02, w_lo = 0.01 rad/s, dw_max = 0.005 rad/s^2, T_dwell = 2 s, T_b = 1 s.
    fn default() -> Self {
        Self {
            w_hi: 0.02,
            w_lo: 0.01,
            dw_max: 0.005,
            t_dwell: 2.0,
            t_b: 1.0,
        }
    }
}

/// All follower gains; only those of the chosen scheme are used.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FollowerGains {
    /// Turning case, eq 12 (paper and corrected schemes).
    pub case1: Case1Gains,
    /// Eq 14 as printed (paper scheme).
    pub paper: PaperTanhGains,
    /// Law C2 (corrected scheme).
    pub c2: C2Gains,
    /// Law U (unified scheme).
    pub unified: UnifiedGains,
    /// Mode switching (paper and corrected schemes).
    pub switching: SwitchParams,
}

/// A follower's law with its state: mode, dwell timer, bumpless-transfer offset, held beta.
#[derive(Debug, Clone, PartialEq)]
pub struct Follower {
    /// `(L_xd, L_yd)` of the slot, computed once [px].
    offset: (f64, f64),
    /// The slot as given.
    slot: Slot,
    scheme: Scheme,
    gains: FollowerGains,
    dt: f64,
    mode: Mode,
    /// First step of the current uninterrupted run of the 2 -> 1 entry condition.
    dwell_since: Option<u64>,
    /// Bumpless transfer: offset (dv, dw) at the switch and the step it was taken.
    bump: Option<(f64, f64, u64)>,
    /// `(cos beta, sin beta)` of the held beta of law U.
    beta: (f64, f64),
    started: bool,
}

impl Follower {
    /// A follower holding `slot` with `scheme`; `dt` [s] is the control period.
    pub fn new(slot: Slot, scheme: Scheme, gains: FollowerGains, dt: f64) -> Self {
        Self {
            offset: slot.offset(),
            slot,
            scheme,
            gains,
            dt,
            mode: if scheme == Scheme::Unified {
                Mode::Unified
            } else {
                Mode::Straight
            },
            dwell_since: None,
            bump: None,
            beta: (1.0, 0.0),
            started: false,
        }
    }

    /// Holds `slot` from now on (a formation change); the mode and its timers carry on.
    pub fn set_slot(&mut self, slot: Slot) {
        self.offset = slot.offset();
        self.slot = slot;
    }

    /// The slot held now.
    pub fn slot(&self) -> Slot {
        self.slot
    }

    fn case1(&self, e: &Errors) -> (f64, f64) {
        match self.scheme {
            Scheme::Paper => case1_printed(&self.gains.case1, e),
            _ => case1_corrected(&self.gains.case1, e),
        }
    }

    fn case2(&self, e: &Errors) -> (f64, f64) {
        match self.scheme {
            Scheme::Paper => case2_printed(&self.gains.paper, e),
            _ => self.gains.c2.command(e),
        }
    }

    fn law(&self, m: Mode, e: &Errors) -> (f64, f64) {
        if m == Mode::Turning {
            self.case1(e)
        } else {
            self.case2(e)
        }
    }

    /// The commanded `(v_F, w_F)` and the mode, at step `k`, from the follower's own state and the
    /// parent state it holds. Mode logic (section 7) runs once per call.
    pub fn command(&mut self, k: u64, own: &RobotState, parent: &RobotState) -> (f64, f64, Mode) {
        let e = Slot::errors_at(self.offset, own, parent);
        if self.scheme == Scheme::Unified {
            if !self.started {
                self.started = true;
                let vr = e.f1.hypot(e.f2);
                if vr > 0.0 {
                    self.beta = (e.f1 / vr, e.f2 / vr);
                }
            }
            let (v, w) = self.gains.unified.command(&e, &mut self.beta);
            return (v, w, Mode::Unified);
        }
        let sw = self.gains.switching;
        let (w_abs, a_abs) = (e.w_l.abs(), e.a_wl.abs());
        if self.started {
            let next = if self.mode == Mode::Straight {
                if w_abs > sw.w_hi && a_abs < sw.dw_max {
                    let since = *self.dwell_since.get_or_insert(k);
                    if (k - since) as f64 * self.dt >= sw.t_dwell {
                        Mode::Turning
                    } else {
                        Mode::Straight
                    }
                } else {
                    self.dwell_since = None;
                    Mode::Straight
                }
            } else if w_abs < sw.w_lo || a_abs > 2.0 * sw.dw_max {
                Mode::Straight
            } else {
                Mode::Turning
            };
            if next != self.mode {
                let old = self.law(self.mode, &e);
                let (dv0, dw0) = self.bump_offset(k);
                let new = self.law(next, &e);
                // Bumpless transfer (corrected scheme only): the command stays continuous.
                if self.scheme == Scheme::Corrected {
                    self.bump = Some((old.0 + dv0 - new.0, old.1 + dw0 - new.1, k));
                }
                self.mode = next;
                self.dwell_since = None;
            }
        } else {
            self.started = true;
            self.mode = if w_abs >= sw.w_hi {
                Mode::Turning
            } else {
                Mode::Straight
            };
        }
        let (v, w) = self.law(self.mode, &e);
        let (dv, dw) = self.bump_offset(k);
        (v + dv, w + dw, self.mode)
    }

    /// `Delta exp(-(t - t_s)/T_b)` of the bumpless transfer at step `k`.
    fn bump_offset(&self, k: u64) -> (f64, f64) {
        match self.bump {
            Some((dv, dw, ks)) => {
                let decay = (-((k - ks) as f64 * self.dt) / self.gains.switching.t_b).exp();
                (dv * decay, dw * decay)
            }
            None => (0.0, 0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn state(x: f64, y: f64, theta: f64, v: f64, w: f64) -> RobotState {
        RobotState {
            x,
            y,
            theta,
            v,
            w,
            ..RobotState::default()
        }
    }

    fn errors_at(xe: f64, ye: f64, the: f64, vl: f64, wl: f64, slot: Slot) -> Errors {
        // Parent at the origin heading 0; follower placed so that the errors are (xe, ye, the).
        let parent = state(0.0, 0.0, 0.0, vl, wl);
        let (lxd, lyd) = (slot.l_d * slot.phi_d.cos(), slot.l_d * slot.phi_d.sin());
        let own = state(lxd - xe, lyd - ye, the, 0.0, 0.0);
        slot.errors(&own, &parent)
    }

    #[test]
    fn errors_follow_equation_one() {
        // Parent at (100, 100) heading +y; follower at (0, 100): it is 100 px to the parent's
        // left, so L_x = 0, L_y = 100, l = 100, phi = pi/2.
        let parent = state(100.0, 100.0, PI / 2.0, 5.0, 0.0);
        let own = state(0.0, 100.0, PI / 2.0, 0.0, 0.0);
        let e = Slot {
            l_d: 100.0,
            phi_d: PI / 2.0,
        }
        .errors(&own, &parent);
        let (l, phi) = separation_bearing(&own, &parent);
        assert_relative_eq!(l, 100.0, epsilon = 1e-12);
        assert_relative_eq!(phi, PI / 2.0, epsilon = 1e-12);
        assert_relative_eq!(e.xe, 0.0, epsilon = 1e-12);
        assert_relative_eq!(e.ye, 0.0, epsilon = 1e-12);
        assert_relative_eq!(e.f1, 5.0, epsilon = 1e-12);
    }

    #[test]
    fn c2_matches_hand_computed_values() {
        // x_e = 20, y_e = 0, theta_e = 0, f1 = 5: a = tanh 1, S = a, Q = 0.
        let slot = Slot {
            l_d: 100.0,
            phi_d: PI / 2.0,
        };
        let e = errors_at(20.0, 0.0, 0.0, 5.0, 0.0, slot);
        let (v, w) = C2Gains::default().command(&e);
        assert_relative_eq!(v, 5.0 + 20.0 * 1f64.tanh(), epsilon = 1e-12);
        assert_relative_eq!(w, 0.0, epsilon = 1e-12);
        // Lateral error only: y_e = 20 gives Q = tanh 1 and a left turn of c2 f1 tanh 1.
        let e = errors_at(0.0, 20.0, 0.0, 5.0, 0.0, slot);
        let (v, w) = C2Gains::default().command(&e);
        assert_relative_eq!(v, 5.0, epsilon = 1e-12);
        assert_relative_eq!(w, 0.8 * 5.0 * 1f64.tanh(), epsilon = 1e-12);
    }

    #[test]
    fn unified_matches_hand_computed_values() {
        // Straight parent at v = 5, slot behind (phi_d = pi): f1 = 5, f2 = 0, beta = 0.
        // x_e = 20, y_e = 0, theta_e = 0: p = 20, q = 0, g = 1/sqrt 2.
        let slot = Slot {
            l_d: 60.0,
            phi_d: PI,
        };
        let e = errors_at(20.0, 0.0, 0.0, 5.0, 0.0, slot);
        let mut beta = (1.0, 0.0);
        let (v, w) = UnifiedGains::default().command(&e, &mut beta);
        assert_relative_eq!(v, 5.0 + 20.0 / 2f64.sqrt(), epsilon = 1e-12);
        assert_relative_eq!(w, 0.0, epsilon = 1e-12);
    }

    #[test]
    fn beta_is_taken_from_a_moving_slot_and_held_while_the_slot_is_too_slow() {
        let g = UnifiedGains::default();
        // The slot moves at v_r = hypot(3, 4) = 5 >= v_rmin: beta is its direction.
        let moving = Errors {
            f1: 3.0,
            f2: 4.0,
            ..Errors::default()
        };
        let mut beta = (1.0, 0.0);
        g.command(&moving, &mut beta);
        assert_eq!(beta, (0.6, 0.8));
        // At v_r = 0.25 < v_rmin = 0.5 the last beta is kept (its direction would be noise).
        let slow = Errors {
            f1: -0.15,
            f2: 0.2,
            ..Errors::default()
        };
        g.command(&slow, &mut beta);
        assert_eq!(beta, (0.6, 0.8));
        // Exactly at v_rmin the slot counts as moving.
        let edge = Errors {
            f1: 0.0,
            f2: -g.v_rmin,
            ..Errors::default()
        };
        g.command(&edge, &mut beta);
        assert_eq!(beta, (0.0, -1.0));
    }

    #[test]
    fn each_lyapunov_function_is_zero_at_the_slot_and_grows_with_every_error() {
        let g = FollowerGains::default();
        let c2 = |x, y, t| g.c2.lyapunov(x, y, t);
        let u = |x, y, p| g.unified.lyapunov(x, y, p);
        for v in [&c2 as &dyn Fn(f64, f64, f64) -> f64, &u] {
            assert_eq!(v(0.0, 0.0, 0.0), 0.0);
            for (x, y, t) in [(10.0, 0.0, 0.0), (0.0, -5.0, 0.0), (0.0, 0.0, 0.3)] {
                assert!(v(x, y, t) > 0.0, "V({x}, {y}, {t}) = {}", v(x, y, t));
                assert!(v(2.0 * x, 2.0 * y, 2.0 * t) > v(x, y, t));
            }
        }
        // The documented formulas at one point.
        let (rho, c2g) = (g.c2.rho, g.c2.c2);
        let want = rho * (30.0 / rho).cosh().ln()
            + rho * (10.0 / rho).cosh().ln()
            + (1.0 - 0.5f64.cos()) / c2g;
        assert_relative_eq!(c2(30.0, -10.0, 0.5), want, epsilon = 1e-12);
        let rho = g.unified.rho;
        let want =
            rho * ((rho * rho + 900.0 + 100.0).sqrt() - rho) + (1.0 - 0.5f64.cos()) / g.unified.c2;
        assert_relative_eq!(u(30.0, -10.0, 0.5), want, epsilon = 1e-12);
    }

    #[test]
    fn use_dbeta_adds_the_turn_rate_of_the_slot_velocity_to_w_r() {
        // beta' = (f1 f2' - f2 f1') / max(v_r^2, v_rmin^2); at zero position error only w_r and
        // the heading term make w_F, so the difference between the two settings is beta'.
        let w_of = |use_dbeta, e: &Errors| {
            let g = UnifiedGains {
                use_dbeta,
                ..UnifiedGains::default()
            };
            g.command(e, &mut (1.0, 0.0)).1
        };
        let moving = Errors {
            f1: 3.0,
            f2: 4.0,
            df1: 1.0,
            df2: 2.0,
            w_l: 0.1,
            ..Errors::default()
        };
        // (3 * 2 - 4 * 1) / 25 = 0.08.
        assert_relative_eq!(
            w_of(true, &moving) - w_of(false, &moving),
            0.08,
            epsilon = 1e-12
        );
        // A slot slower than v_rmin = 0.5: the divisor is v_rmin^2 = 0.25, not v_r^2 = 0.09.
        let slow = Errors {
            f1: 0.3,
            df2: 1.0,
            ..Errors::default()
        };
        assert_relative_eq!(w_of(true, &slow) - w_of(false, &slow), 1.2, epsilon = 1e-12);
    }

    #[test]
    fn corrected_case1_matches_hand_computed_values() {
        // w_L = 0.1, a_wL = 0, f1 = v_L - w_L L_yd, f2 = w_L L_xd with slot (0, 100):
        // f1 = 5 - 10 = -5, f2 = 0. Errors x_e = 10, y_e = 4: alpha = 0.05*4/0.1 = 2, z = 8.
        // v = -5 + 0.55*8 + 0.0025*4/0.1 = -5 + 4.4 + 0.1 = -0.5; w = 0.1 - 1.0*theta_e.
        let slot = Slot {
            l_d: 100.0,
            phi_d: PI / 2.0,
        };
        let e = errors_at(10.0, 4.0, 0.2, 5.0, 0.1, slot);
        let (v, w) = case1_corrected(&Case1Gains::default(), &e);
        assert_relative_eq!(v, -0.5, epsilon = 1e-12);
        assert_relative_eq!(w, 0.1 - 0.2, epsilon = 1e-12);
        // The printed law: 0.5*10 + 4*(0.0025/0.1) - 0.025/0.1 - 5 = 5 + 0.1 - 0.25 - 5 = -0.15.
        let (v, _) = case1_printed(&Case1Gains::default(), &e);
        assert_relative_eq!(v, -0.15, epsilon = 1e-12);
    }

    #[test]
    fn paper_straight_law_never_turns_to_fix_a_lateral_offset() {
        // Paper Fig. 2 start: heading error 0 and 200 px lateral error: w_F stays w_L = 0.
        let slot = Slot {
            l_d: 100.0,
            phi_d: PI / 2.0,
        };
        let e = errors_at(0.0, 200.0, 0.0, 5.0, 0.0, slot);
        let (_, w) = case2_printed(&PaperTanhGains::default(), &e);
        assert_eq!(w, 0.0);
    }

    /// Errors with every field distinct and non-zero, so that a swapped or dropped term shows.
    fn turning_errors() -> Errors {
        Errors {
            xe: 3.0,
            ye: -2.0,
            the: 0.1,
            f1: 5.0,
            f2: 1.5,
            df2: 0.2,
            w_l: 0.5,
            a_wl: 0.05,
            ..Errors::default()
        }
    }

    #[test]
    fn the_turning_laws_give_their_equations_values_at_a_point() {
        // Worked by hand from the equations in the doc comments (default gains k1 = 0.05,
        // k2 = 0.5, k3 = 1): corrected z = 3 - 1.4/0.5 = 0.2, v = 5 + 0.11 - 0.01 + 0.28 - 0.4;
        // printed (1/w_L)' = -0.2, v = 1.5 - 0.03 - 0.05 + 5 + 0.3 - 1.5 - 0.4.
        let (g, e) = (Case1Gains::default(), turning_errors());
        let (v, w) = case1_corrected(&g, &e);
        assert_relative_eq!(v, 4.98, epsilon = 1e-12);
        assert_relative_eq!(w, 0.4, epsilon = 1e-12);
        let (v, w) = case1_printed(&g, &e);
        assert_relative_eq!(v, 4.82, epsilon = 1e-12);
        assert_relative_eq!(w, 0.4, epsilon = 1e-12);
    }

    #[test]
    fn the_straight_law_as_printed_gives_its_equations_value_at_a_point() {
        // Eq 14-16 of the doc comment evaluated in an independent script (Python's math) at
        // x_e = 1, y_e = -0.5, theta_e = 0.3, f1 = 5, f2 = 1.5, w_L = 0.5 with rho = 2 px (not 1,
        // so that a divide swapped for a multiply shows) and the other default gains.
        let g = PaperTanhGains {
            rho: 2.0,
            ..PaperTanhGains::default()
        };
        let e = Errors {
            xe: 1.0,
            ye: -0.5,
            the: 0.3,
            f1: 5.0,
            f2: 1.5,
            w_l: 0.5,
            ..Errors::default()
        };
        let (v, w) = case2_printed(&g, &e);
        assert_relative_eq!(v, 7.739_141_742_076_5, epsilon = 1e-12);
        assert_relative_eq!(w, 0.110_022_273_209_566_95, epsilon = 1e-12);
    }

    #[test]
    fn the_slot_velocity_terms_come_from_the_parents_motion_and_the_slot_offset() {
        let parent = RobotState {
            x: 1.0,
            y: 2.0,
            theta: 0.3,
            v: 5.0,
            w: 0.5,
            a_v: 0.3,
            a_w: 0.05,
        };
        let e = Slot::errors_at((-30.0, 40.0), &parent, &parent);
        // f1 = v - w L_yd, f2 = w L_xd, f1' = a_v - a_w L_yd, f2' = a_w L_xd.
        assert_relative_eq!(e.f1, -15.0, epsilon = 1e-12);
        assert_relative_eq!(e.f2, -15.0, epsilon = 1e-12);
        assert_relative_eq!(e.df1, -1.7, epsilon = 1e-12);
        assert_relative_eq!(e.df2, -1.5, epsilon = 1e-12);
        // Sitting on the parent, the errors are the slot offset itself.
        assert_relative_eq!(e.xe, -30.0, epsilon = 1e-12);
        assert_relative_eq!(e.ye, 40.0, epsilon = 1e-12);
        assert_eq!((e.w_l, e.a_wl), (0.5, 0.05));
    }

    #[test]
    fn mode_switches_to_turning_after_dwell_and_back_at_once() {
        let slot = Slot {
            l_d: 100.0,
            phi_d: PI / 2.0,
        };
        let dt = 0.01;
        let mut f = Follower::new(slot, Scheme::Corrected, FollowerGains::default(), dt);
        let own = state(-100.0, 0.0, 0.0, 0.0, 0.0);
        let straight = state(0.0, 0.0, 0.0, 5.0, 0.0);
        let turning = state(0.0, 0.0, 0.0, 5.0, 0.05);
        assert_eq!(f.command(0, &own, &straight).2, Mode::Straight);
        // 2 s of steady turning at dt = 0.01 is 200 steps: still straight at step 200.
        for k in 1..=200 {
            assert_eq!(f.command(k, &own, &turning).2, Mode::Straight, "step {k}");
        }
        let before = f.command(201, &own, &turning);
        assert_eq!(before.2, Mode::Turning);
        // Bumpless: the command right after the switch equals what the old law gave.
        let mut g = Follower::new(slot, Scheme::Corrected, FollowerGains::default(), dt);
        g.command(0, &own, &straight);
        let old = g.gains.c2.command(&slot.errors(&own, &turning));
        assert_relative_eq!(before.0, old.0, epsilon = 1e-9);
        assert_relative_eq!(before.1, old.1, epsilon = 1e-9);
        // Back to straight immediately when the parent stops turning.
        assert_eq!(f.command(202, &own, &straight).2, Mode::Straight);
    }

    #[test]
    fn each_scheme_commands_its_own_laws_in_each_mode() {
        let slot = Slot {
            l_d: 100.0,
            phi_d: PI / 2.0,
        };
        let gains = FollowerGains::default();
        let own = state(-90.0, 15.0, 0.2, 0.0, 0.0);
        let straight = state(0.0, 0.0, 0.0, 5.0, 0.0);
        // w_L = 0.3 >= w_hi: a fresh follower starts in the turning case (no bump to add).
        let turning = state(0.0, 0.0, 0.0, 5.0, 0.3);
        let first = |scheme, parent: &RobotState| {
            let (v, w, m) = Follower::new(slot, scheme, gains, 0.01).command(0, &own, parent);
            ((v, w), m)
        };
        let (es, et) = (slot.errors(&own, &straight), slot.errors(&own, &turning));
        let printed2 = case2_printed(&gains.paper, &es);
        let printed1 = case1_printed(&gains.case1, &et);
        assert_eq!(first(Scheme::Paper, &straight), (printed2, Mode::Straight));
        assert_eq!(first(Scheme::Paper, &turning), (printed1, Mode::Turning));
        let c2 = gains.c2.command(&es);
        let corrected1 = case1_corrected(&gains.case1, &et);
        assert_eq!(first(Scheme::Corrected, &straight), (c2, Mode::Straight));
        assert_eq!(
            first(Scheme::Corrected, &turning),
            (corrected1, Mode::Turning)
        );
        // The laws differ at these errors, so each comparison above can fail.
        assert_ne!(printed2, c2);
        assert_ne!(printed1, corrected1);
    }

    #[test]
    fn a_unified_follower_takes_its_first_beta_from_the_slot_velocity_however_slow() {
        // Slot ahead (phi_d = 0, L_xd = 100): f1 = v_L = 0.12, f2 = w_L L_xd = 0.16, so
        // v_r = 0.2 < v_rmin: law U alone would hold beta = (1, 0); the first call takes
        // (0.6, 0.8), the slot's direction.
        let slot = Slot {
            l_d: 100.0,
            phi_d: 0.0,
        };
        let gains = FollowerGains::default();
        let own = state(80.0, 10.0, 0.1, 0.0, 0.0);
        let parent = state(0.0, 0.0, 0.0, 0.12, 0.0016);
        let e = slot.errors(&own, &parent);
        let mut beta = (e.f1 / 0.2, e.f2 / 0.2);
        let want = gains.unified.command(&e, &mut beta);
        let mut f = Follower::new(slot, Scheme::Unified, gains, 0.01);
        let (v, w, m) = f.command(0, &own, &parent);
        assert_eq!(m, Mode::Unified);
        assert_relative_eq!(v, want.0, epsilon = 1e-12);
        assert_relative_eq!(w, want.1, epsilon = 1e-12);
        assert!((want.1 - gains.unified.command(&e, &mut (1.0, 0.0)).1).abs() > 1e-3);
        // Only the first call does: later ones keep the held beta while the slot is slow.
        let later = f.command(1, &own, &parent);
        assert_relative_eq!(later.1, want.1, epsilon = 1e-12);
        // A slot at rest gives no direction: beta stays (1, 0) and the command is finite.
        let rest = state(0.0, 0.0, 0.0, 0.0, 0.0);
        let mut f = Follower::new(slot, Scheme::Unified, gains, 0.01);
        let (v, w, _) = f.command(0, &own, &rest);
        let e = slot.errors(&own, &rest);
        assert_eq!((v, w), gains.unified.command(&e, &mut (1.0, 0.0)));
    }

    /// The modes of a fresh corrected follower fed `parents` (w_L, a_wL) one step each, at
    /// dt = 0.01 s with a dwell of 0.05 s (5 steps); it starts straight on a parent at rest.
    fn modes(parents: &[(f64, f64)]) -> Vec<Mode> {
        let slot = Slot {
            l_d: 100.0,
            phi_d: PI / 2.0,
        };
        let mut gains = FollowerGains::default();
        gains.switching.t_dwell = 0.05;
        let mut f = Follower::new(slot, Scheme::Corrected, gains, 0.01);
        let own = state(-100.0, 0.0, 0.0, 0.0, 0.0);
        let at = |w, a| RobotState {
            a_w: a,
            ..state(0.0, 0.0, 0.0, 5.0, w)
        };
        assert_eq!(f.command(0, &own, &at(0.0, 0.0)).2, Mode::Straight);
        (1..)
            .zip(parents)
            .map(|(k, &(w, a))| f.command(k, &own, &at(w, a)).2)
            .collect()
    }

    #[test]
    fn the_switching_thresholds_are_strict_as_section_7_says() {
        use Mode::{Straight, Turning};
        let hold = |p: (f64, f64), n: usize| vec![p; n];
        // w_hi = 0.02, w_lo = 0.01, dw_max = 0.005 (the defaults).
        // Entry after 5 steps of |w_L| > w_hi and |a_wL| < dw_max (the positive control).
        let enter = hold((0.05, 0.0), 6);
        assert_eq!(modes(&enter).last(), Some(&Turning));
        // |w_L| = w_hi, or |a_wL| = dw_max, never enters; nor does a high w_L with a high a_wL.
        for p in [(0.02, 0.0), (0.05, 0.005), (0.05, 0.02)] {
            assert!(modes(&hold(p, 20)).iter().all(|m| *m == Straight), "{p:?}");
        }
        // Once turning: |w_L| = w_lo or |a_wL| = 2 dw_max stays; below w_lo or above 2 dw_max
        // leaves at once.
        let after = |p: (f64, f64)| {
            let mut seq = enter.clone();
            seq.push(p);
            *modes(&seq).last().unwrap()
        };
        assert_eq!(after((0.01, 0.0)), Turning);
        assert_eq!(after((0.05, 0.01)), Turning);
        assert_eq!(after((-0.05, -0.01)), Turning);
        assert_eq!(after((0.009, 0.0)), Straight);
        assert_eq!(after((0.05, 0.011)), Straight);
    }

    #[test]
    fn the_bumpless_transfer_starts_at_the_jump_and_decays_with_t_b() {
        let slot = Slot {
            l_d: 100.0,
            phi_d: PI / 2.0,
        };
        let mut gains = FollowerGains::default();
        gains.switching.t_dwell = 0.05;
        // Not 1 s: dividing by T_b must differ from multiplying by it.
        gains.switching.t_b = 0.05;
        let (dt, t_b) = (0.01, gains.switching.t_b);
        let mut f = Follower::new(slot, Scheme::Corrected, gains, dt);
        let own = state(-90.0, 15.0, 0.2, 0.0, 0.0);
        let parent = |w| state(0.0, 0.0, 0.0, 5.0, w);
        f.command(0, &own, &parent(0.0));
        for k in 1..6 {
            assert_eq!(f.command(k, &own, &parent(0.05)).2, Mode::Straight);
        }
        // Step 6 enters the turning case; the command is still the straight law's.
        let e = slot.errors(&own, &parent(0.05));
        let (old, new) = (gains.c2.command(&e), case1_corrected(&gains.case1, &e));
        assert!((old.0 - new.0).abs() > 1.0 && (old.1 - new.1).abs() > 0.1);
        let (v, w, m) = f.command(6, &own, &parent(0.05));
        assert_eq!(m, Mode::Turning);
        assert_relative_eq!(v, old.0, epsilon = 1e-9);
        assert_relative_eq!(w, old.1, epsilon = 1e-9);
        // Then the jump decays as exp(-(t - t_s)/T_b) on top of the new law.
        let bump = |k: u64| (-((k - 6) as f64) * dt / t_b).exp();
        for k in 7..12 {
            let (v, w, _) = f.command(k, &own, &parent(0.05));
            assert_relative_eq!(v, new.0 + (old.0 - new.0) * bump(k), epsilon = 1e-9);
            assert_relative_eq!(w, new.1 + (old.1 - new.1) * bump(k), epsilon = 1e-9);
        }
        // Leaving at step 12 while the first jump still decays: the command stays continuous,
        // the turning law plus what is left of the first jump.
        let e = slot.errors(&own, &parent(0.005));
        let turning = case1_corrected(&gains.case1, &e);
        let (v, w, m) = f.command(12, &own, &parent(0.005));
        assert_eq!(m, Mode::Straight);
        assert_relative_eq!(v, turning.0 + (old.0 - new.0) * bump(12), epsilon = 1e-9);
        assert_relative_eq!(w, turning.1 + (old.1 - new.1) * bump(12), epsilon = 1e-9);
    }

    /// One RK4 step of `h` [s] of the unicycle `x' = v cos(theta)`, `y' = v sin(theta)`,
    /// `theta' = w` with `v`, `w` changing at the constant rates `a_v`, `a_w` of `s` (a robot under
    /// a held command has `a_v = a_w = 0`).
    fn advance(s: &RobotState, h: f64) -> RobotState {
        let rate = |th: f64, t: f64| {
            let v = s.v + s.a_v * t;
            (v * th.cos(), v * th.sin(), s.w + s.a_w * t)
        };
        let k1 = rate(s.theta, 0.0);
        let k2 = rate(s.theta + h / 2.0 * k1.2, h / 2.0);
        let k3 = rate(s.theta + h / 2.0 * k2.2, h / 2.0);
        let k4 = rate(s.theta + h * k3.2, h);
        let d = |i: fn(&(f64, f64, f64)) -> f64| {
            h / 6.0 * (i(&k1) + 2.0 * i(&k2) + 2.0 * i(&k3) + i(&k4))
        };
        RobotState {
            x: s.x + d(|k| k.0),
            y: s.y + d(|k| k.1),
            theta: wrap(s.theta + d(|k| k.2)),
            v: s.v + s.a_v * h,
            w: s.w + s.a_w * h,
            ..*s
        }
    }

    /// Substeps of one control step at which V is evaluated.
    const SUB: u32 = 8;

    /// One closed-loop step of `dt`: the follower moves under its held command `(v, w)` while the
    /// parent moves on (its `a_v`, `a_w` held). Returns both states at the end and
    /// `(V(end) - V(start), bound)`, `V` evaluated by `lyap` at [`SUB`] substeps.
    ///
    /// The bound: along the step `V' (t) = grad V . f(x(t), u_k)` with `u_k` held, and
    /// `V'(0) <= 0` is the continuous-time property of the law at the sampled state, so
    /// `V(dt) - V(0) = dt V'(0) + dt^2/2 V''(xi) <= dt^2/2 max |V''|`: a discretisation term
    /// of second order in dt, nothing of first order. `max |V''|` is taken from the central second
    /// differences of V at the substeps, doubled (the estimate of V'' is exact to O(h^2) and V''
    /// barely changes over one step), plus an allowance for rounding in V of 1e-12 (1 + |V|).
    fn closed_loop_step(
        own: &RobotState,
        parent: &RobotState,
        (v, w): (f64, f64),
        dt: f64,
        lyap: impl Fn(&RobotState, &RobotState) -> f64,
    ) -> (RobotState, RobotState, f64, f64) {
        let h = dt / f64::from(SUB);
        let mut own = RobotState {
            v,
            w,
            a_v: 0.0,
            a_w: 0.0,
            ..*own
        };
        let mut parent = *parent;
        let mut vs = vec![lyap(&own, &parent)];
        for _ in 0..SUB {
            own = advance(&own, h);
            parent = advance(&parent, h);
            vs.push(lyap(&own, &parent));
        }
        let second = vs
            .windows(3)
            .map(|t| (t[2] - 2.0 * t[1] + t[0]).abs())
            .fold(0.0, f64::max);
        let big = vs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let bound = 0.5 * dt * dt * 2.0 * second / (h * h) + 1e-12 * (1.0 + big);
        (own, parent, vs[vs.len() - 1] - vs[0], bound)
    }

    /// The follower whose errors to the slot of `parent` are `(xe, ye, the)`.
    fn placed(parent: &RobotState, slot: Slot, xe: f64, ye: f64, the: f64) -> RobotState {
        let (lxd, lyd) = slot.offset();
        let (lx, ly) = (lxd - xe, lyd - ye);
        let (s, c) = parent.theta.sin_cos();
        state(
            parent.x + c * lx - s * ly,
            parent.y + s * lx + c * ly,
            wrap(parent.theta + the),
            0.0,
            0.0,
        )
    }

    /// Closed-loop steps of the production follower of `scheme` from a random state, in a random
    /// frame, behind a parent moving as `parent` says; every step V (by `lyap`) may rise at most
    /// by the discretisation bound of [`closed_loop_step`]. Stops early if `stop` says the
    /// law's assumptions no longer hold.
    fn lyapunov_along_closed_loop(
        scheme: Scheme,
        gains: FollowerGains,
        slot: Slot,
        parent: RobotState,
        (xe, ye, the): (f64, f64, f64),
        dt: f64,
        want_mode: Mode,
        lyap: impl Fn(&Errors) -> f64,
        stop: impl Fn(&Errors) -> bool,
    ) -> Result<(), TestCaseError> {
        let mut f = Follower::new(slot, scheme, gains, dt);
        let mut own = placed(&parent, slot, xe, ye, the);
        let mut parent = parent;
        let v_of = |o: &RobotState, p: &RobotState| lyap(&slot.errors(o, p));
        for k in 0..25 {
            let e = slot.errors(&own, &parent);
            if stop(&e) {
                break;
            }
            let (v, w, m) = f.command(k, &own, &parent);
            prop_assert_eq!(m, want_mode);
            let (o, p, dv, bound) = closed_loop_step(&own, &parent, (v, w), dt, v_of);
            prop_assert!(
                dv <= bound,
                "step {}: V rose by {:e} > bound {:e} (errors {:?}, command ({}, {}))",
                k,
                dv,
                bound,
                e,
                v,
                w
            );
            (own, parent) = (o, p);
        }
        Ok(())
    }

    /// Law U's V as the production `lyapunov` takes it: `psi = wrap(theta_e - beta)`,
    /// `beta = atan2(f2, f1)` the direction of the slot's velocity.
    fn unified_v(g: &UnifiedGains, e: &Errors) -> f64 {
        g.lyapunov(e.xe, e.ye, wrap(e.the - e.f2.atan2(e.f1)))
    }

    proptest! {
        /// C2 (corrected scheme, straight case) behind a parent on a straight line at any speed
        /// and acceleration: V = rho ln cosh(x_e/rho) + rho ln cosh(y_e/rho)
        /// + (1 - cos theta_e)/c2 has V' = -c1 S^2 - (c3/c2) sin^2(theta_e) <= 0 for
        /// w_L = 0 (section 6), so along closed-loop steps it rises at most by O(dt^2).
        #[test]
        fn c2_lyapunov_never_increases_along_closed_loop_steps(
            xe in -400.0f64..400.0, ye in -400.0f64..400.0, the in -3.1f64..3.1,
            (px, py, pth) in (-1000.0f64..1000.0, -1000.0f64..1000.0, -PI..PI),
            vl in 0.5f64..20.0, avl in -2.0f64..2.0,
            l_d in 20.0f64..300.0, phi_d in -3.1f64..3.1, dt in 1e-4f64..5e-3,
        ) {
            let gains = FollowerGains::default();
            let parent = RobotState { a_v: avl, ..state(px, py, pth, vl, 0.0) };
            lyapunov_along_closed_loop(
                Scheme::Corrected, gains, Slot { l_d, phi_d }, parent, (xe, ye, the), dt,
                Mode::Straight, |e| gains.c2.lyapunov(e.xe, e.ye, e.the), |_| false,
            )?;
        }

        /// U (unified scheme, the default, use_dbeta = false) behind a parent at any constant
        /// (v_L, w_L): V = rho (sqrt(rho^2 + x_e^2 + y_e^2) - rho) + (1 - cos psi)/c2 has
        /// V' = -c1 g^2 p^2 - (c3/c2) sin^2(psi) <= 0 (section 8), so along closed-loop steps it
        /// rises at most by O(dt^2). The slot must move (v_r >= v_rmin), or beta is held.
        #[test]
        fn unified_lyapunov_never_increases_along_closed_loop_steps(
            xe in -400.0f64..400.0, ye in -400.0f64..400.0, the in -3.1f64..3.1,
            (px, py, pth) in (-1000.0f64..1000.0, -1000.0f64..1000.0, -PI..PI),
            vl in 0.5f64..20.0, wl in -0.2f64..0.2,
            l_d in 20.0f64..200.0, phi_d in -3.1f64..3.1, dt in 1e-4f64..5e-3,
        ) {
            let gains = FollowerGains::default();
            let g = gains.unified;
            prop_assert!(!g.use_dbeta);
            let parent = state(px, py, pth, vl, wl);
            lyapunov_along_closed_loop(
                Scheme::Unified, gains, Slot { l_d, phi_d }, parent, (xe, ye, the), dt,
                Mode::Unified, |e| unified_v(&g, e), |e| e.f1.hypot(e.f2) < 2.0 * g.v_rmin,
            )?;
        }

        /// U with use_dbeta = true behind an accelerating, turning parent: with beta' in w_r,
        /// V' = -c1 g^2 p^2 - (c3/c2) sin^2(psi) <= 0 holds for any w_L(t), f1(t), f2(t)
        /// (section 8), so along closed-loop steps V rises at most by O(dt^2).
        #[test]
        fn unified_with_dbeta_lyapunov_never_increases_behind_an_accelerating_parent(
            xe in -400.0f64..400.0, ye in -400.0f64..400.0, the in -3.1f64..3.1,
            (px, py, pth) in (-1000.0f64..1000.0, -1000.0f64..1000.0, -PI..PI),
            vl in 0.5f64..20.0, wl in -0.2f64..0.2, avl in -2.0f64..2.0, awl in -0.05f64..0.05,
            l_d in 20.0f64..200.0, phi_d in -3.1f64..3.1, dt in 1e-4f64..5e-3,
        ) {
            let mut gains = FollowerGains::default();
            gains.unified.use_dbeta = true;
            let g = gains.unified;
            let parent = RobotState { a_v: avl, a_w: awl, ..state(px, py, pth, vl, wl) };
            lyapunov_along_closed_loop(
                Scheme::Unified, gains, Slot { l_d, phi_d }, parent, (xe, ye, the), dt,
                Mode::Unified, |e| unified_v(&g, e), |e| e.f1.hypot(e.f2) < 2.0 * g.v_rmin,
            )?;
        }

        /// Corrected eq 12 (corrected scheme, turning case) behind a parent in a steady turn,
        /// started on the reduced system theta_e = 0, which the closed loop keeps
        /// (theta_e' = w_F - w_L = -k3 theta_e): V = (y_e^2 + z^2)/2 with
        /// z = x_e - (k1 y_e + f2)/w_L has V' = -k1 y_e^2 - k2 z^2 (section 5), so along
        /// closed-loop steps it rises at most by O(dt^2). Case 1 has no production
        /// `lyapunov()` (its V needs w_L), so V is written here.
        #[test]
        fn case1_lyapunov_never_increases_along_closed_loop_steps(
            xe in -200.0f64..200.0, ye in -200.0f64..200.0,
            (px, py, pth) in (-1000.0f64..1000.0, -1000.0f64..1000.0, -PI..PI),
            vl in 1.0f64..20.0, wl in 0.02f64..0.2, left: bool,
            l_d in 20.0f64..200.0, phi_d in -3.1f64..3.1, dt in 1e-4f64..5e-3,
        ) {
            let gains = FollowerGains::default();
            let g = gains.case1;
            let wl = if left { wl } else { -wl };
            let parent = state(px, py, pth, vl, wl);
            let v = |e: &Errors| {
                let z = e.xe - (g.k1 * e.ye + e.f2) / e.w_l;
                0.5 * (e.ye * e.ye + z * z)
            };
            lyapunov_along_closed_loop(
                Scheme::Corrected, gains, Slot { l_d, phi_d }, parent, (xe, ye, 0.0), dt,
                Mode::Turning, v, |_| false,
            )?;
        }
    }
}
