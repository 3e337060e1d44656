//! The plant: every robot's motion model, integrated with fixed-step classical RK4.
//!
//! Two levels (control-laws.md sections 1, 9, 11):
//! * **kinematic**: the unicycle `x' = v cos(theta)`, `y' = v sin(theta)`, `theta' = w`, driven
//!   directly by the commanded `(v_d, w_d)`;
//! * **dynamic**: the same kinematics plus `m v' = tau_l`, `I w' = tau_a`, driven by the wheel
//!   torques `tau_1` (right) and `tau_2` (left), `tau_l = (tau_1 + tau_2)/R`,
//!   `tau_a = L (tau_1 - tau_2)/R` with `L` the half track.
//!
//! Step semantics: [`Plant::step`] takes the commands computed from the states of step k, holds
//! them constant (zero-order hold) and integrates every robot from `k dt` to `(k+1) dt`.
//! Nothing here reads a clock, a file or a random number generator.

pub mod dynamics;
pub mod failures;
pub mod pacing;
#[cfg(feature = "process")]
pub mod process;
pub mod rk4;
pub mod senders;
#[cfg(feature = "process")]
pub mod split;

pub use dynamics::{BodyParams, WheelTorques, body_forces, wheel_torques};
use ipc_types::agents_to_plant::Command;
use ipc_types::plant_to_agents::RobotState;
use serde::{Deserialize, Serialize};

pub use ipc_types::Level;

/// A robot's pose: position [px] and heading [rad].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// x [px].
    pub x: f64,
    /// y [px].
    pub y: f64,
    /// Heading [rad], counter-clockwise from +x.
    pub theta: f64,
}

/// Everything the plant needs to know, fixed for the whole run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantConfig {
    /// Integration step [s].
    pub dt: f64,
    /// Motion model.
    pub level: Level,
    /// True physical parameters of each robot (index = robot id).
    pub bodies: Vec<BodyParams>,
    /// Initial pose of each robot; every robot starts at rest (`v = w = 0`).
    pub initial: Vec<Pose>,
}

/// Errors of [`Plant::new`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlantError {
    /// `bodies` and `initial` do not have one entry per robot.
    #[error("{bodies} body parameter sets for {poses} initial poses")]
    CountMismatch {
        /// Number of body parameter sets.
        bodies: usize,
        /// Number of initial poses.
        poses: usize,
    },
    /// The step is not a positive finite number.
    #[error("dt must be a positive finite number of seconds, got {0}")]
    BadDt(f64),
    /// A body parameter is not positive and finite.
    #[error("robot {robot}: {field} must be positive and finite, got {value}")]
    BadBody {
        /// Robot index.
        robot: usize,
        /// Name of the parameter.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The number of commands does not match the number of robots.
    #[error("{got} commands for {robots} robots")]
    CommandCount {
        /// Commands given.
        got: usize,
        /// Robots in the plant.
        robots: usize,
    },
}

pub use ipc_types::wrap;

/// All robots of a run and their integration.
#[derive(Debug, Clone)]
pub struct Plant {
    dt: f64,
    level: Level,
    bodies: Vec<BodyParams>,
    states: Vec<RobotState>,
}

impl Plant {
    /// Builds the plant at step 0: every robot at its initial pose and at rest.
    pub fn new(cfg: &PlantConfig) -> Result<Self, PlantError> {
        if cfg.bodies.len() != cfg.initial.len() {
            return Err(PlantError::CountMismatch {
                bodies: cfg.bodies.len(),
                poses: cfg.initial.len(),
            });
        }
        if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
            return Err(PlantError::BadDt(cfg.dt));
        }
        for (robot, b) in cfg.bodies.iter().enumerate() {
            b.validate().map_err(|(field, value)| PlantError::BadBody {
                robot,
                field,
                value,
            })?;
        }
        let states = cfg
            .initial
            .iter()
            .map(|p| RobotState {
                x: p.x,
                y: p.y,
                theta: wrap(p.theta),
                ..RobotState::default()
            })
            .collect();
        Ok(Self {
            dt: cfg.dt,
            level: cfg.level,
            bodies: cfg.bodies.clone(),
            states,
        })
    }

    /// The states of the current step, one per robot.
    pub fn states(&self) -> &[RobotState] {
        &self.states
    }

    /// Splits the plant in two, as `Vec::split_off` does: `self` keeps robots `0..at`, the
    /// returned plant holds robots `at..` (its robot 0 is robot `at` here). Every robot moves on
    /// its own, so stepping the two parts with their commands gives, bit for bit, the states that
    /// stepping the whole plant gives; the plant process steps them on two threads.
    ///
    /// # Panics
    /// When `at > self.len()`.
    #[must_use = "the robots split off are gone from this plant"]
    pub fn split_off(&mut self, at: usize) -> Plant {
        Plant {
            dt: self.dt,
            level: self.level,
            bodies: self.bodies.split_off(at),
            states: self.states.split_off(at),
        }
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// True when the plant has no robot.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Integrates every robot from step k to k+1 with its command held constant.
    ///
    /// `cmds[i]` is robot i's command. At the kinematic level `(v_d, w_d)` moves the robot and
    /// `(r_v, r_w)` is reported as its acceleration; at the dynamic level `(tau_l, tau_a)` is turned
    /// into wheel torques and back (the actuators are the wheels) and drives `m v' = tau_l`,
    /// `I w' = tau_a`.
    pub fn step(&mut self, cmds: &[Command]) -> Result<(), PlantError> {
        if cmds.len() != self.states.len() {
            return Err(PlantError::CommandCount {
                got: cmds.len(),
                robots: self.states.len(),
            });
        }
        for ((s, c), b) in self.states.iter_mut().zip(cmds).zip(&self.bodies) {
            *s = step_robot(self.level, b, s, c, self.dt);
        }
        Ok(())
    }
}

/// `sin` and `cos` of angles close to a base angle `theta0`, from one `sin_cos(theta0)` and the
/// angle-addition formulas:
/// `sin(theta0 + d) = sin(theta0) cos(d) + cos(theta0) sin(d)`, with `sin(d)` and `cos(d)` from
/// their Taylor series to the `d^7` and `d^6` terms when `|d| <= 0.02` rad (truncation below
/// `1e-18`, so within an ulp or two of `f64::sin_cos`); farther angles use `sin_cos` itself.
///
/// An RK4 step evaluates the heading at `theta`, `theta + h/2 w1`, `theta + h/2 w2` and
/// `theta + h w3`, all within `|h w|` (about `1e-3` rad at dt = 0.5 ms) of `theta`: three of the
/// four `sin_cos` calls per robot and step become a few multiplications.
#[derive(Debug, Clone, Copy)]
pub struct SinCosNear {
    theta0: f64,
    s0: f64,
    c0: f64,
}

impl SinCosNear {
    /// Largest `|theta - theta0|` [rad] served by the series.
    pub const REACH: f64 = 0.02;

    /// Prepares angles near `theta0` [rad].
    #[inline]
    pub fn new(theta0: f64) -> Self {
        let (s0, c0) = theta0.sin_cos();
        Self { theta0, s0, c0 }
    }

    /// `(sin theta, cos theta)`.
    #[inline]
    pub fn at(&self, theta: f64) -> (f64, f64) {
        let d = theta - self.theta0;
        if d == 0.0 {
            return (self.s0, self.c0);
        }
        if d.abs() > Self::REACH {
            return theta.sin_cos();
        }
        let d2 = d * d;
        let sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)));
        let cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0));
        (self.s0 * cd + self.c0 * sd, self.c0 * cd - self.s0 * sd)
    }
}

/// One robot from step k to k+1 under a held command (see [`Plant::step`]).
#[inline]
pub fn step_robot(
    level: Level,
    body: &BodyParams,
    s: &RobotState,
    c: &Command,
    dt: f64,
) -> RobotState {
    match level {
        Level::Kinematic => {
            let (v, w) = (c.v_d, c.w_d);
            let near = SinCosNear::new(s.theta);
            let q = rk4::step(
                nalgebra::Vector3::new(s.x, s.y, s.theta),
                dt,
                |q: &nalgebra::Vector3<f64>| {
                    let (sn, cs) = near.at(q.z);
                    nalgebra::Vector3::new(v * cs, v * sn, w)
                },
            );
            RobotState {
                x: q.x,
                y: q.y,
                theta: wrap(q.z),
                v,
                w,
                a_v: c.r_v,
                a_w: c.r_w,
            }
        }
        Level::Dynamic => {
            let wheels = wheel_torques(body, c.tau_l, c.tau_a);
            let (tau_l, tau_a) = body_forces(body, wheels);
            let (a_v, a_w) = (tau_l / body.mass, tau_a / body.inertia);
            let near = SinCosNear::new(s.theta);
            let q = rk4::step(
                nalgebra::Vector5::new(s.x, s.y, s.theta, s.v, s.w),
                dt,
                |q: &nalgebra::Vector5<f64>| {
                    let (sn, cs) = near.at(q[2]);
                    nalgebra::Vector5::new(q[3] * cs, q[3] * sn, q[4], a_v, a_w)
                },
            );
            RobotState {
                x: q[0],
                y: q[1],
                theta: wrap(q[2]),
                v: q[3],
                w: q[4],
                a_v,
                a_w,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    #[test]
    fn sin_cos_near_a_base_angle_matches_sin_cos_to_an_ulp_or_two() {
        let mut worst = 0.0f64;
        for i in 0..2000 {
            let theta0 = -PI + 2.0 * PI * f64::from(i) / 2000.0;
            let near = SinCosNear::new(theta0);
            for j in -50..=50 {
                let theta = theta0 + SinCosNear::REACH * f64::from(j) / 50.0;
                let (s, c) = near.at(theta);
                let (se, ce) = theta.sin_cos();
                worst = worst.max((s - se).abs()).max((c - ce).abs());
            }
            // Beyond the reach it is sin_cos itself.
            assert_eq!(near.at(theta0 + 0.5), (theta0 + 0.5).sin_cos());
        }
        assert!(worst <= 4.0 * f64::EPSILON, "worst error {worst:e}");
    }

    fn one_robot(level: Level) -> Plant {
        Plant::new(&PlantConfig {
            dt: 0.0005,
            level,
            bodies: vec![BodyParams::default()],
            initial: vec![Pose {
                x: 400.0,
                y: 300.0,
                theta: PI / 2.0,
            }],
        })
        .unwrap()
    }

    #[test]
    fn wrap_stays_in_half_open_interval() {
        for a in [-10.0, -PI, -3.0, 0.0, 3.0, PI, 10.0, 3.0 * PI] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert_relative_eq!(w.sin(), a.sin(), epsilon = 1e-12);
        }
        assert_eq!(wrap(-PI), PI);
    }

    #[test]
    fn kinematic_robot_drives_a_circle_of_radius_v_over_w() {
        let mut p = one_robot(Level::Kinematic);
        let cmd = Command {
            v_d: 5.0,
            w_d: 0.025,
            ..Command::default()
        };
        // Half a turn: pi / w seconds.
        let steps = (PI / 0.025 / 0.0005).round() as usize;
        for _ in 0..steps {
            p.step(&[cmd]).unwrap();
        }
        let s = p.states()[0];
        // Start (400, 300) heading +y, turning left about the centre (200, 300), radius 200 px.
        let th = PI / 2.0 + 0.025 * steps as f64 * 0.0005;
        assert_relative_eq!(s.x, 200.0 + 200.0 * th.sin(), epsilon = 1e-6);
        assert_relative_eq!(s.y, 300.0 - 200.0 * th.cos(), epsilon = 1e-6);
        assert_relative_eq!(s.theta, wrap(th), epsilon = 1e-9);
    }

    #[test]
    fn dynamic_robot_accelerates_at_force_over_mass() {
        let mut p = one_robot(Level::Dynamic);
        let cmd = Command {
            tau_l: 20.0,
            tau_a: 400.0,
            ..Command::default()
        };
        for _ in 0..2000 {
            p.step(&[cmd]).unwrap();
        }
        let s = p.states()[0];
        // One second at a_v = 20/10 = 2 px/s^2 and a_w = 400/2000 = 0.2 rad/s^2.
        assert_relative_eq!(s.v, 2.0, epsilon = 1e-9);
        assert_relative_eq!(s.w, 0.2, epsilon = 1e-9);
        assert_relative_eq!(s.a_v, 2.0, epsilon = 1e-12);
        assert_relative_eq!(s.theta, wrap(PI / 2.0 + 0.1), epsilon = 1e-9);
    }

    #[test]
    fn a_dynamic_robot_pushed_straight_moves_along_its_heading() {
        let mut p = Plant::new(&PlantConfig {
            dt: 0.0005,
            level: Level::Dynamic,
            bodies: vec![BodyParams::default()],
            initial: vec![Pose {
                x: 10.0,
                y: 20.0,
                theta: 0.5,
            }],
        })
        .unwrap();
        let cmd = Command {
            tau_l: 20.0,
            ..Command::default()
        };
        for _ in 0..2000 {
            p.step(&[cmd]).unwrap();
        }
        // One second from rest at a_v = 2 px/s^2: 1 px along the heading 0.5 rad.
        let s = p.states()[0];
        assert_relative_eq!(s.x, 10.0 + 0.5_f64.cos(), epsilon = 1e-9);
        assert_relative_eq!(s.y, 20.0 + 0.5_f64.sin(), epsilon = 1e-9);
        assert_eq!(s.theta, 0.5);
    }

    #[test]
    fn the_sine_series_near_zero_is_exact_to_an_ulp_relative_to_the_sine() {
        // About 0 the base angle contributes nothing, so `at` is the series itself, whose every
        // term up to d^7 / 5040 (1.3e-14 of sin d at the reach, 60 ulp) must be right.
        let near = SinCosNear::new(0.0);
        for j in 1..=100 {
            let d = SinCosNear::REACH * f64::from(j) / 100.0;
            for d in [d, -d] {
                let (s, c) = near.at(d);
                let (se, ce) = d.sin_cos();
                assert!(
                    (s - se).abs() <= 2.0 * f64::EPSILON * se.abs(),
                    "sin {d}: {s} against {se}"
                );
                assert!(
                    (c - ce).abs() <= 2.0 * f64::EPSILON,
                    "cos {d}: {c} against {ce}"
                );
            }
        }
    }

    #[test]
    fn the_two_parts_of_a_split_plant_step_bit_for_bit_like_the_whole() {
        let n = 7;
        let cfg = PlantConfig {
            dt: 0.0005,
            level: Level::Dynamic,
            bodies: (0..n)
                .map(|i| BodyParams {
                    mass: 5.0 + f64::from(i),
                    ..BodyParams::default()
                })
                .collect(),
            initial: (0..n)
                .map(|i| Pose {
                    x: 10.0 * f64::from(i),
                    y: -3.0 * f64::from(i),
                    theta: 0.4 * f64::from(i),
                })
                .collect(),
        };
        let mut whole = Plant::new(&cfg).unwrap();
        let mut head = Plant::new(&cfg).unwrap();
        let tail = head.split_off(3);
        let mut tail = tail;
        assert_eq!((head.len(), tail.len()), (3, 4));
        for k in 0..500 {
            let cmds: Vec<Command> = (0..n)
                .map(|i| Command {
                    tau_l: f64::from(i) - 2.0 + f64::from(k % 7),
                    tau_a: 100.0 * f64::from(i % 3) - 50.0,
                    ..Command::default()
                })
                .collect();
            whole.step(&cmds).unwrap();
            head.step(&cmds[..3]).unwrap();
            tail.step(&cmds[3..]).unwrap();
        }
        let parts: Vec<RobotState> = head.states().iter().chain(tail.states()).copied().collect();
        assert_eq!(parts, whole.states());
        // The parts differ from each other, so the comparison above is not vacuous.
        assert_ne!(parts[0], parts[5]);
    }

    #[test]
    fn bad_configuration_is_rejected() {
        let mut cfg = PlantConfig {
            dt: 0.0,
            level: Level::Dynamic,
            bodies: vec![BodyParams::default()],
            initial: vec![Pose::default()],
        };
        assert_eq!(Plant::new(&cfg).unwrap_err(), PlantError::BadDt(0.0));
        cfg.dt = 0.001;
        cfg.bodies[0].mass = 0.0;
        assert!(matches!(
            Plant::new(&cfg),
            Err(PlantError::BadBody { field: "mass", .. })
        ));
        cfg.bodies[0].mass = -1.0;
        assert!(matches!(
            Plant::new(&cfg),
            Err(PlantError::BadBody { field: "mass", .. })
        ));
        cfg.bodies.clear();
        assert!(matches!(
            Plant::new(&cfg),
            Err(PlantError::CountMismatch { .. })
        ));
        // A plant of no robots is allowed, and empty; one of a robot is not.
        cfg.initial.clear();
        let none = Plant::new(&cfg).unwrap();
        assert!(none.is_empty());
        assert_eq!(none.len(), 0);
        cfg.bodies.push(BodyParams::default());
        cfg.initial.push(Pose::default());
        let one = Plant::new(&cfg).unwrap();
        assert!(!one.is_empty() && one.len() == 1);
    }
}
