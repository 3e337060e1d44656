//! What crosses a process boundary in the formation simulator.
//!
//! Every payload is `#[repr(C)]`, plain `f64`/`u64`/`u32` and carries a stable
//! `#[type_name(..)]`, so that processes built from different crates agree on its type id.
//! Every sample carries the step number it belongs to, so a late or stale sample is recognised.
//!
//! Modules are named by direction, as dora does: [`plant_to_agents`], [`agents_to_plant`],
//! [`plant_to_orchestrator`].
//!
//! The same types are the vocabulary of the pure core (`plant` and `agents` libraries): the
//! in-process run passes exactly these values between the same functions, which is what makes the
//! multi-process run bit-identical to it.

#[cfg(feature = "iox")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Wrap an angle to (-pi, pi], the heading convention of every payload:
/// `wrap(a) = atan2(sin a, cos a)` (to rounding).
///
/// Angles already in range (nearly every call) are returned unchanged; one whole turn off brings
/// back any sum or difference of two wrapped angles (`|a| < 3 pi`) without trigonometry; others go
/// through `atan2(sin a, cos a)`, with -pi mapped to +pi.
#[inline]
pub fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > -PI && a <= PI {
        return a;
    }
    let b = if a > PI { a - TAU } else { a + TAU };
    if b > -PI && b <= PI {
        return b;
    }
    let w = a.sin().atan2(a.cos());
    if w <= -PI { PI } else { w }
}

/// The integer step counter. Simulated time is `t = step * dt`.
pub type Step = u64;

/// Which motion model a run uses; the plant integrates it and every controller is built for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    /// Commanded velocities are applied directly (state `[x, y, theta]`).
    Kinematic,
    /// Wheel torques drive mass and inertia (state `[x, y, theta, v, w]`).
    #[default]
    Dynamic,
}

/// Messages the plant publishes for the agents.
pub mod plant_to_agents {
    #[cfg(feature = "iox")]
    use super::ZeroCopySend;
    use super::{Deserialize, Serialize, Step};

    /// The measured state of one robot at a step, as the plant publishes it.
    ///
    /// The acceleration fields are what an on-board IMU would report over the last step: at the
    /// dynamic level `a_v = tau_l / m`, `a_w = tau_a / I` with the true m and I and the torques held
    /// over the step that ended here; at the kinematic level they are the velocity filter rates
    /// `r_v`, `r_w` the robot's own controller reported with its last command.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(
        feature = "iox",
        derive(ZeroCopySend),
        type_name("formation::RobotState")
    )]
    #[repr(C)]
    pub struct RobotState {
        /// Position x [px].
        pub x: f64,
        /// Position y [px].
        pub y: f64,
        /// Heading theta [rad], counter-clockwise from +x, wrapped to (-pi, pi].
        pub theta: f64,
        /// Linear velocity v [px/s].
        pub v: f64,
        /// Angular velocity w [rad/s].
        pub w: f64,
        /// Linear acceleration dv/dt over the last step [px/s^2].
        pub a_v: f64,
        /// Angular acceleration dw/dt over the last step [rad/s^2].
        pub a_w: f64,
    }

    /// User header of the `[RobotState]` slice published once per step.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    #[cfg_attr(
        feature = "iox",
        derive(ZeroCopySend),
        type_name("formation::StatesHeader")
    )]
    #[repr(C)]
    pub struct StatesHeader {
        /// The step these states belong to.
        pub step: Step,
        /// Number of robots in the slice.
        pub robots: u64,
        /// 1 when this is the last step of the run (agents exit after reading it), else 0.
        pub last: u64,
    }
}

/// Messages each agent publishes for the plant.
pub mod agents_to_plant {
    #[cfg(feature = "iox")]
    use super::ZeroCopySend;
    use super::{Deserialize, Serialize, Step};

    /// One robot's command for one step, held by the plant from step `step` to `step + 1`.
    ///
    /// Besides what the plant applies (`tau_*` at the dynamic level, `v_d`, `w_d` and the filter
    /// rates at the kinematic level), it carries the controller's internals that the log records.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "iox", derive(ZeroCopySend), type_name("formation::Command"))]
    #[repr(C)]
    pub struct Command {
        /// The step this command was computed for (from the states of this step).
        pub step: Step,
        /// Robot index (0 is the leader).
        pub robot: u32,
        /// The controller's [`Mode`] as its code: 0 leader, 1 turning case (eq 12), 2 straight
        /// case (eq 14 / C2), 3 law U, 4 stopped (a planned failure). A plain `u32` on the wire, since outside programs write
        /// commands too; [`Mode::from_code`] reads it.
        pub mode: u32,
        /// Commanded linear velocity v_d [px/s], after saturation.
        pub v_d: f64,
        /// Commanded angular velocity w_d [rad/s], after saturation.
        pub w_d: f64,
        /// Filtered derivative of v_d, r_v = (v_d - v~)/tau_f [px/s^2].
        pub r_v: f64,
        /// Filtered derivative of w_d, r_w = (w_d - w~)/tau_f [rad/s^2].
        pub r_w: f64,
        /// Linear force tau_l = m dv/dt [kg px/s^2] (dynamic level; 0 at the kinematic level).
        pub tau_l: f64,
        /// Torque tau_a = I dw/dt [kg px^2/s^2] (dynamic level; 0 at the kinematic level).
        pub tau_a: f64,
        /// Mass estimate m^ [kg] (dynamic level).
        pub m_hat: f64,
        /// Inertia estimate I^ [kg px^2] (dynamic level).
        pub i_hat: f64,
        /// Age in steps of the parent state this command was computed from (0 = fresh).
        pub parent_age: u64,
        /// Fate of the parent state sent on this follower's link at this step: the step it is
        /// delivered at, or `u64::MAX` when it is dropped (0 for the leader).
        pub link_fate: u64,
    }

    /// What a controller is doing at a step: the leader's law, or one of the follower's laws.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    #[repr(u32)]
    pub enum Mode {
        /// The robot is the leader (Kanayama law).
        Leader = 0,
        /// Follower, turning case (eq 12).
        Turning = 1,
        /// Follower, straight case (eq 14 or law C2).
        Straight = 2,
        /// Follower, law U (unified scheme, no switching).
        Unified = 3,
        /// The controller has stopped (a planned failure, `fail` event): zero command.
        Stopped = 4,
    }

    impl Mode {
        /// Every mode, in code order.
        pub const ALL: [Self; 5] = [
            Self::Leader,
            Self::Turning,
            Self::Straight,
            Self::Unified,
            Self::Stopped,
        ];

        /// The code [`Command::mode`] carries.
        pub const fn code(self) -> u32 {
            self as u32
        }

        /// The mode of a code, `None` for a code no controller sends.
        pub const fn from_code(code: u32) -> Option<Self> {
            match code {
                0 => Some(Self::Leader),
                1 => Some(Self::Turning),
                2 => Some(Self::Straight),
                3 => Some(Self::Unified),
                4 => Some(Self::Stopped),
                _ => None,
            }
        }
    }

    impl Command {
        /// The all-zero command logged with the final step, which has no command.
        pub fn idle(step: Step, robot: u32) -> Self {
            Self {
                step,
                robot,
                ..Self::default()
            }
        }

        /// The command of a robot whose controller has stopped (a planned failure): zero
        /// velocities, rates and torques, mode [`Mode::Stopped`]. The plant applies it itself in
        /// a multi-process run, so it is the same in every mode of running.
        pub fn stopped(step: Step, robot: u32) -> Self {
            Self {
                mode: Mode::Stopped.code(),
                ..Self::idle(step, robot)
            }
        }
    }
}

/// Messages the plant publishes for the orchestrator.
pub mod plant_to_orchestrator {
    use super::Step;
    #[cfg(feature = "iox")]
    use super::ZeroCopySend;

    /// User header of the `[LogEntry]` slice the plant publishes once per step for the log.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    #[cfg_attr(
        feature = "iox",
        derive(ZeroCopySend),
        type_name("formation::LogHeader")
    )]
    #[repr(C)]
    pub struct LogHeader {
        /// The step of the states in this record; the commands are those of this same step.
        pub step: Step,
        /// Number of robots.
        pub robots: u64,
    }

    /// Report the plant publishes when it waits on commands for longer than its stall period.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    #[cfg_attr(feature = "iox", derive(ZeroCopySend), type_name("formation::Stall"))]
    #[repr(C)]
    pub struct Stall {
        /// The step whose commands are awaited.
        pub step: Step,
        /// How many commands are still missing.
        pub missing: u64,
        /// The first (up to 16) robots whose command is missing.
        pub robots: [u32; 16],
    }
}

/// One robot's record of one step in the log: its state and the command computed from it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(
    feature = "iox",
    derive(ZeroCopySend),
    type_name("formation::LogEntry")
)]
#[repr(C)]
pub struct LogEntry {
    /// The state at the step.
    pub state: plant_to_agents::RobotState,
    /// The command computed from that state (zero on the final step, which has no command).
    pub cmd: agents_to_plant::Command,
}

#[cfg(feature = "iox")]
pub mod doorbell;
#[cfg(feature = "iox")]
pub mod iox;

/// Names of the iceoryx2 services of one run. All live under the run's own prefix, so two runs
/// at once never see each other.
pub mod services {
    /// States of every robot, one slice per step: plant to agents.
    pub const STATES: &str = "formation/states";
    /// Commands, one sample per robot per step: agents to plant.
    pub const COMMANDS: &str = "formation/commands";
    /// Log records, one slice per step: plant to orchestrator.
    pub const LOG: &str = "formation/log";
    /// Stall reports: plant to orchestrator.
    pub const STALL: &str = "formation/stall";
}

impl std::str::FromStr for Level {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "kinematic" => Ok(Self::Kinematic),
            "dynamic" => Ok(Self::Dynamic),
            _ => Err(format!("unknown level {s:?}; allowed: kinematic, dynamic")),
        }
    }
}

#[cfg(test)]
mod wrap_tests {
    use super::wrap;
    use std::f64::consts::PI;

    #[test]
    fn wrap_lands_in_range_and_agrees_with_atan2_of_sin_and_cos() {
        for i in -20_000..=20_000 {
            let a = f64::from(i) * 0.0007 * PI; // about -44 .. 44 rad
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "wrap({a}) = {w}");
            let r = a.sin().atan2(a.cos());
            let d = (w - r).abs();
            // Equal to rounding, except where atan2 gives -pi and wrap +pi.
            assert!(
                d < 1e-12 || (d - 2.0 * PI).abs() < 1e-12,
                "wrap({a}) = {w}, atan2 {r}"
            );
        }
        assert_eq!(wrap(-PI), PI);
        assert_eq!(wrap(0.25), 0.25);
    }
}

#[cfg(test)]
mod mode_tests {
    use super::agents_to_plant::Mode;

    #[test]
    fn mode_codes_round_trip_and_match_the_documented_numbers() {
        let codes: Vec<u32> = Mode::ALL.iter().map(|m| m.code()).collect();
        assert_eq!(codes, [0, 1, 2, 3, 4]);
        for m in Mode::ALL {
            assert_eq!(Mode::from_code(m.code()), Some(m));
        }
        assert_eq!(Mode::from_code(5), None);
        assert_eq!(Mode::from_code(u32::MAX), None);
    }
}
