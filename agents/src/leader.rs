//! The leader's path-tracking law: Kanayama et al., control-laws.md section 4 (eq 8-11).
//!
//! ```text
//! [x_Le; y_Le] = R(theta_L)^T [x_R - x_L; y_R - y_L],   theta_Le = wrap(theta_R - theta_L)
//! v_L = v_R cos(theta_Le) + k1 x_Le
//! w_L = w_R + k2 v_R y_Le + k3 v_R sin(theta_Le)
//! V = (x_Le^2 + y_Le^2)/2 + (1 - cos(theta_Le))/k2,   V' = -k1 x_Le^2 - (k3/k2) v_R sin^2(theta_Le)
//! ```

use crate::reference::RefPoint;
use crate::wrap;
use serde::{Deserialize, Serialize};

/// Gains of the Kanayama law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KanayamaGains {
    /// Along-track gain k1 [1/s].
    pub k1: f64,
    /// Cross-track gain k2 [1/px^2].
    pub k2: f64,
    /// Heading gain k3 [1/px].
    pub k3: f64,
}

impl Default for KanayamaGains {
    /// k1 = 0.5 /s, k2 = 0.0025 /px^2, k3 = 0.1 /px.
    fn default() -> Self {
        Self {
            k1: 0.5,
            k2: 0.0025,
            k3: 0.1,
        }
    }
}

/// The tracking error in the robot frame `(x_Le, y_Le, theta_Le)`.
#[inline]
pub fn tracking_error(r: &RefPoint, x: f64, y: f64, theta: f64) -> (f64, f64, f64) {
    let (s, c) = theta.sin_cos();
    let (dx, dy) = (r.x - x, r.y - y);
    (c * dx + s * dy, -s * dx + c * dy, wrap(r.theta - theta))
}

impl KanayamaGains {
    /// The commanded `(v_L, w_L)` for a robot at `(x, y, theta)` tracking `r`.
    #[inline]
    pub fn command(&self, r: &RefPoint, x: f64, y: f64, theta: f64) -> (f64, f64) {
        let (xe, ye, the) = tracking_error(r, x, y, theta);
        (
            r.v * the.cos() + self.k1 * xe,
            r.w + self.k2 * r.v * ye + self.k3 * r.v * the.sin(),
        )
    }

    /// The Lyapunov function `V = (x_Le^2 + y_Le^2)/2 + (1 - cos(theta_Le))/k2`.
    pub fn lyapunov(&self, xe: f64, ye: f64, the: f64) -> f64 {
        0.5 * (xe * xe + ye * ye) + (1.0 - the.cos()) / self.k2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn the_lyapunov_function_is_zero_on_the_reference_and_grows_with_every_error() {
        let g = KanayamaGains::default();
        assert_eq!(g.lyapunov(0.0, 0.0, 0.0), 0.0);
        for (x, y, t) in [(10.0, 0.0, 0.0), (0.0, -5.0, 0.0), (0.0, 0.0, 0.3)] {
            assert!(g.lyapunov(x, y, t) > 0.0);
            assert!(g.lyapunov(2.0 * x, 2.0 * y, 2.0 * t) > g.lyapunov(x, y, t));
        }
        let want = 0.5 * (9.0 + 16.0) + (1.0 - 0.5f64.cos()) / g.k2;
        assert_relative_eq!(g.lyapunov(3.0, -4.0, 0.5), want, epsilon = 1e-12);
    }

    #[test]
    fn kanayama_matches_hand_computed_values() {
        // Reference at (10, 0) heading 0 with v = 5, w = 0.1; robot at the origin heading 0.
        // x_Le = 10, y_Le = 0, theta_Le = 0: v = 5 + 0.5*10 = 10, w = 0.1.
        let g = KanayamaGains::default();
        let r = RefPoint {
            x: 10.0,
            y: 0.0,
            theta: 0.0,
            v: 5.0,
            w: 0.1,
        };
        let (v, w) = g.command(&r, 0.0, 0.0, 0.0);
        assert_relative_eq!(v, 10.0, epsilon = 1e-12);
        assert_relative_eq!(w, 0.1, epsilon = 1e-12);
        // Reference 10 px to the left and rotated by 0.5 rad:
        // v = 5 cos 0.5, w = 0.1 + 0.0025*5*10 + 0.1*5*sin 0.5.
        let r = RefPoint {
            x: 0.0,
            y: 10.0,
            theta: 0.5,
            ..r
        };
        let (v, w) = g.command(&r, 0.0, 0.0, 0.0);
        assert_relative_eq!(v, 5.0 * 0.5f64.cos(), epsilon = 1e-12);
        assert_relative_eq!(w, 0.1 + 0.125 + 0.5 * 0.5f64.sin(), epsilon = 1e-12);
    }

    /// A robot or the reference point: pose, speeds.
    #[derive(Debug, Clone, Copy)]
    struct Unicycle {
        x: f64,
        y: f64,
        theta: f64,
        v: f64,
        w: f64,
    }

    /// One RK4 step of `h` [s] of `x' = v cos(theta)`, `y' = v sin(theta)`, `theta' = w` at
    /// constant `(v, w)`.
    fn advance(s: Unicycle, h: f64) -> Unicycle {
        let rate = |th: f64| (s.v * th.cos(), s.v * th.sin());
        let k1 = rate(s.theta);
        let k2 = rate(s.theta + h / 2.0 * s.w);
        let k4 = rate(s.theta + h * s.w);
        Unicycle {
            x: s.x + h / 6.0 * (k1.0 + 4.0 * k2.0 + k4.0),
            y: s.y + h / 6.0 * (k1.1 + 4.0 * k2.1 + k4.1),
            theta: wrap(s.theta + h * s.w),
            ..s
        }
    }

    /// Substeps of one control step at which V is evaluated.
    const SUB: u32 = 8;

    proptest! {
        /// Closed-loop steps of the production law from random errors, in a random frame, on a
        /// random reference line or circle: V = (x_Le^2 + y_Le^2)/2 + (1 - cos theta_Le)/k2
        /// (the production `lyapunov`) has V' = -k1 x_Le^2 - (k3/k2) v_R sin^2(theta_Le) <= 0
        /// at the sampled state. With the command held over the step,
        /// V(dt) - V(0) = dt V'(0) + dt^2/2 V''(xi) <= dt^2/2 max |V''|: V may rise only by
        /// that second-order term. max |V''| is the largest central second difference of V at
        /// 8 substeps, doubled as a margin for the estimate, plus 1e-12 (1 + |V|) for rounding.
        #[test]
        fn kanayama_lyapunov_never_increases_along_closed_loop_steps(
            xe in -300.0f64..300.0, ye in -300.0f64..300.0, the in -3.1f64..3.1,
            (x, y, th) in (-1000.0f64..1000.0, -1000.0f64..1000.0, -PI..PI),
            vr in 0.1f64..20.0, wr in -0.5f64..0.5, dt in 1e-4f64..5e-3,
        ) {
            let g = KanayamaGains::default();
            let (s, c) = th.sin_cos();
            let mut robot = Unicycle { x, y, theta: th, v: 0.0, w: 0.0 };
            let mut reference = Unicycle {
                x: x + c * xe - s * ye,
                y: y + s * xe + c * ye,
                theta: wrap(th + the),
                v: vr,
                w: wr,
            };
            let point = |r: Unicycle| RefPoint { x: r.x, y: r.y, theta: r.theta, v: r.v, w: r.w };
            let v_of = |r: Unicycle, robot: Unicycle| {
                let (xe, ye, the) = tracking_error(&point(r), robot.x, robot.y, robot.theta);
                g.lyapunov(xe, ye, the)
            };
            let h = dt / f64::from(SUB);
            for k in 0..25 {
                (robot.v, robot.w) = g.command(&point(reference), robot.x, robot.y, robot.theta);
                let mut vs = vec![v_of(reference, robot)];
                for _ in 0..SUB {
                    robot = advance(robot, h);
                    reference = advance(reference, h);
                    vs.push(v_of(reference, robot));
                }
                let second = vs
                    .windows(3)
                    .map(|t| (t[2] - 2.0 * t[1] + t[0]).abs())
                    .fold(0.0, f64::max);
                let big = vs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let bound = 0.5 * dt * dt * 2.0 * second / (h * h) + 1e-12 * (1.0 + big);
                let dv = vs[vs.len() - 1] - vs[0];
                prop_assert!(dv <= bound, "step {}: V rose by {:e} > bound {:e}", k, dv, bound);
            }
        }
    }
}
