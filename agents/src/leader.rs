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

    proptest! {
        /// V' = dV/dx (x' ) along the closed loop error dynamics is never positive:
        /// x_Le' = w y_Le - v + v_R cos(theta_Le), y_Le' = -w x_Le + v_R sin(theta_Le),
        /// theta_Le' = w_R - w.
        #[test]
        fn kanayama_lyapunov_never_increases(
            xe in -300.0f64..300.0, ye in -300.0f64..300.0, the in -3.1f64..3.1,
            vr in 0.1f64..20.0, wr in -0.5f64..0.5,
        ) {
            let g = KanayamaGains::default();
            let r = RefPoint { x: xe, y: ye, theta: the, v: vr, w: wr };
            let (v, w) = g.command(&r, 0.0, 0.0, 0.0);
            let dx = w * ye - v + vr * the.cos();
            let dy = -w * xe + vr * the.sin();
            let dth = wr - w;
            let vdot = xe * dx + ye * dy + the.sin() * dth / g.k2;
            let expect = -g.k1 * xe * xe - g.k3 / g.k2 * vr * the.sin().powi(2);
            prop_assert!(vdot <= 1e-9 * (1.0 + expect.abs()));
            prop_assert!((vdot - expect).abs() <= 1e-7 * (1.0 + expect.abs()));
        }
    }
}
