//! The dynamic model of section 9 and the wheel-torque mapping.
//!
//! With `M = diag(m, m, I)`, `C = 0`, `G = 0`, the centre of mass on the axle and the no-slip
//! constraint eliminated, the model reduces to `m v' = tau_l`, `I w' = tau_a` with
//! `tau_l = (tau_1 + tau_2)/R` and `tau_a = L (tau_1 - tau_2)/R`, `L` the **half** track.

use serde::{Deserialize, Serialize};

/// Physical parameters of one robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyParams {
    /// Mass m [kg].
    pub mass: f64,
    /// Moment of inertia about the vertical axis I [kg px^2].
    pub inertia: f64,
    /// Wheel radius R [px].
    pub wheel_radius: f64,
    /// Half the track width L [px] (axle centre to wheel).
    pub half_track: f64,
}

impl Default for BodyParams {
    /// The reference robot: m = 10 kg, I = 2000 kg px^2, R = 5 px, L = 20 px.
    fn default() -> Self {
        Self {
            mass: 10.0,
            inertia: 2000.0,
            wheel_radius: 5.0,
            half_track: 20.0,
        }
    }
}

impl BodyParams {
    /// Checks that every parameter is positive and finite; on failure names the parameter.
    pub fn validate(&self) -> Result<(), (&'static str, f64)> {
        for (name, v) in [
            ("mass", self.mass),
            ("inertia", self.inertia),
            ("wheel_radius", self.wheel_radius),
            ("half_track", self.half_track),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((name, v));
            }
        }
        Ok(())
    }
}

/// Torques at the two wheels [kg px^2/s^2].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelTorques {
    /// Right wheel torque tau_1.
    pub right: f64,
    /// Left wheel torque tau_2.
    pub left: f64,
}

/// Wheel torques for a wanted force and torque:
/// `tau_1 = (R/2)(tau_l + tau_a/L)`, `tau_2 = (R/2)(tau_l - tau_a/L)`.
#[inline]
pub fn wheel_torques(b: &BodyParams, tau_l: f64, tau_a: f64) -> WheelTorques {
    let half_r = b.wheel_radius / 2.0;
    WheelTorques {
        right: half_r * (tau_l + tau_a / b.half_track),
        left: half_r * (tau_l - tau_a / b.half_track),
    }
}

/// Force and torque on the body from the wheel torques:
/// `tau_l = (tau_1 + tau_2)/R`, `tau_a = L (tau_1 - tau_2)/R`.
#[inline]
pub fn body_forces(b: &BodyParams, t: WheelTorques) -> (f64, f64) {
    (
        (t.right + t.left) / b.wheel_radius,
        b.half_track * (t.right - t.left) / b.wheel_radius,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn equal_wheel_torques_push_straight() {
        let b = BodyParams::default();
        let (l, a) = body_forces(
            &b,
            WheelTorques {
                right: 5.0,
                left: 5.0,
            },
        );
        assert_relative_eq!(l, 2.0, epsilon = 1e-12);
        assert_relative_eq!(a, 0.0, epsilon = 1e-12);
        // Right wheel harder turns left (counter-clockwise): L (1 - 0) / R = 4.
        let (_, a) = body_forces(
            &b,
            WheelTorques {
                right: 1.0,
                left: 0.0,
            },
        );
        assert_relative_eq!(a, 4.0, epsilon = 1e-12);
    }

    proptest! {
        #[test]
        fn wheel_mapping_round_trips(tl in -1e4f64..1e4, ta in -1e5f64..1e5) {
            let b = BodyParams::default();
            let (l, a) = body_forces(&b, wheel_torques(&b, tl, ta));
            prop_assert!((l - tl).abs() <= 1e-9 * (1.0 + tl.abs()));
            prop_assert!((a - ta).abs() <= 1e-9 * (1.0 + ta.abs()));
        }
    }
}
