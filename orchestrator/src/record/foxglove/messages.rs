//! The messages of one logged step: Foxglove's own schemas for what they describe (poses, frame
//! transforms) and three of this project's (command, formation error, links), all protobuf.
//!
//! Lengths are the simulator's pixels (one Foxglove metre = one px), angles radians, the heading
//! theta the rotation about +z: `(0, 0, sin(theta/2), cos(theta/2))`.

use crate::record::export::rows::Derived;
use foxglove::messages::{
    FrameTransform, FrameTransforms, Pose, PoseInFrame, Quaternion, Timestamp, Vector3,
};
use ipc_types::LogEntry;
use ipc_types::agents_to_plant::Command;

/// The world frame every robot frame hangs under.
pub const WORLD: &str = "world";

/// A robot's command of one step (`/robot_<i>/command`).
#[derive(Debug, Clone, PartialEq, foxglove::Encode)]
pub struct CommandMsg {
    /// 0 leader, 1 turning, 2 straight, 3 law U.
    pub mode: u32,
    /// Desired linear speed [px/s].
    pub v_d: f64,
    /// Desired angular speed [rad/s].
    pub w_d: f64,
    /// Reference-model linear acceleration [px/s^2].
    pub r_v: f64,
    /// Reference-model angular acceleration [rad/s^2].
    pub r_w: f64,
    /// Force torque sum [kg px/s^2].
    pub tau_l: f64,
    /// Turning torque difference [kg px^2/s^2].
    pub tau_a: f64,
    /// Mass estimate [kg].
    pub m_hat: f64,
    /// Inertia estimate [kg px^2].
    pub i_hat: f64,
    /// Age of the parent state the command used [steps].
    pub parent_age: u64,
}

/// A follower's separation and bearing against its slot (`/robot_<i>/error`).
#[derive(Debug, Clone, PartialEq, foxglove::Encode)]
pub struct FormationError {
    /// The parent robot.
    pub parent: u32,
    /// Separation l [px].
    pub l: f64,
    /// Bearing phi [rad].
    pub phi: f64,
    /// l - l_d [px].
    pub err_l: f64,
    /// wrap(phi - phi_d) [rad].
    pub err_phi: f64,
}

/// One link, parent to follower, at one step.
#[derive(Debug, Clone, PartialEq, foxglove::Encode)]
pub struct Link {
    /// The follower that receives.
    pub follower: u32,
    /// Its parent, which sends.
    pub parent: u32,
    /// True when the parent state sent at this step is lost.
    pub dropped: bool,
    /// Delivery step minus step [steps]; 0 when dropped.
    pub delay: u64,
    /// Age of the parent state the follower used at this step [steps].
    pub age: u64,
}

/// Every link of one step (`/links`).
#[derive(Debug, Clone, PartialEq, foxglove::Encode)]
pub struct Links {
    /// One per follower, in robot order.
    pub links: Vec<Link>,
}

/// A Foxglove timestamp of `ns` nanoseconds of simulated time.
/// A planned event as a line of Foxglove's log panel (`/events`): a warning for a failure, else
/// information; `t` [s] and what it set.
pub fn event_log(e: &crate::spec::EventInfo, ns: u64) -> foxglove::messages::Log {
    use foxglove::messages::log::Level;
    let level = if e.what.starts_with("fail=") {
        Level::Warning
    } else {
        Level::Info
    };
    foxglove::messages::Log {
        timestamp: Some(timestamp(ns)),
        level: level as i32,
        message: format!("t = {} s (step {}): {}", e.t, e.step, e.what),
        name: "formation".into(),
        file: String::new(),
        line: 0,
    }
}

/// The Foxglove timestamp of `ns` nanoseconds.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// The rotation by `theta` about +z.
pub fn yaw(theta: f64) -> Quaternion {
    let (s, c) = (theta / 2.0).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// A robot's pose in the plane.
pub fn pose(e: &LogEntry) -> Pose {
    Pose {
        position: Some(Vector3 {
            x: e.state.x,
            y: e.state.y,
            z: 0.0,
        }),
        orientation: Some(yaw(e.state.theta)),
    }
}

/// `/robot_<i>/pose`: the robot's pose in the world frame.
pub fn pose_in_frame(e: &LogEntry, ns: u64) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(timestamp(ns)),
        frame_id: WORLD.into(),
        pose: Some(pose(e)),
    }
}

/// `/tf`: `world` -> `robot_<i>` for every robot.
pub fn transforms(entries: &[LogEntry], ns: u64) -> FrameTransforms {
    FrameTransforms {
        transforms: entries
            .iter()
            .enumerate()
            .map(|(i, e)| FrameTransform {
                timestamp: Some(timestamp(ns)),
                parent_frame_id: WORLD.into(),
                child_frame_id: format!("robot_{i}"),
                translation: pose(e).position,
                rotation: Some(yaw(e.state.theta)),
            })
            .collect(),
    }
}

/// `/robot_<i>/command`.
pub fn command(c: &Command) -> CommandMsg {
    CommandMsg {
        mode: c.mode,
        v_d: c.v_d,
        w_d: c.w_d,
        r_v: c.r_v,
        r_w: c.r_w,
        tau_l: c.tau_l,
        tau_a: c.tau_a,
        m_hat: c.m_hat,
        i_hat: c.i_hat,
        parent_age: c.parent_age,
    }
}

/// `/robot_<i>/error` of a follower's derived columns.
pub fn error(d: &Derived) -> FormationError {
    FormationError {
        parent: d.parent,
        l: d.l,
        phi: d.phi,
        err_l: d.err_l,
        err_phi: d.err_phi,
    }
}

/// One entry of `/links` from a follower's derived columns and command.
pub fn link(follower: usize, d: &Derived, c: &Command) -> Link {
    Link {
        follower: follower as u32,
        parent: d.parent,
        dropped: d.link_dropped != 0,
        delay: d.link_delay.unwrap_or(0),
        age: c.parent_age,
    }
}
