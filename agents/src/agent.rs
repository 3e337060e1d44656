//! One robot's whole controller: the outer law (leader or follower) giving `(v_d, w_d)`, the
//! saturation of section 11, and the inner loop for the level (a rate filter at the kinematic
//! level, the adaptive torque law at the dynamic level).

use crate::follower::{Follower, FollowerGains, Scheme, Slot, separation_bearing};
use crate::leader::KanayamaGains;
use crate::link::{BufferError, LinkModel, LinkReceiver, Stale, predict};
use crate::plan::Plan;
use crate::reference::{Path, PathError};
use crate::schedule::{self, AgentEvent, Change, Cursor};
use crate::torque::{Mrac, MracParams, RateFilter};
use ipc_types::agents_to_plant::{Command, Mode};
use ipc_types::plant_to_agents::RobotState;
use ipc_types::{Level, Step};
use serde::{Deserialize, Serialize};

/// Bounds on the commanded velocities (section 11); `None` means unbounded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Saturation {
    /// |v_d| <= v_max [px/s].
    pub v_max: Option<f64>,
    /// |w_d| <= w_max [rad/s].
    pub w_max: Option<f64>,
}

impl Saturation {
    /// `(v, w)` clamped to the bounds.
    #[inline]
    pub fn apply(&self, v: f64, w: f64) -> (f64, f64) {
        let v = self.v_max.map_or(v, |m| v.clamp(-m, m));
        let w = self.w_max.map_or(w, |m| w.clamp(-m, m));
        (v, w)
    }
}

/// What a robot's controller does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Role {
    /// Track a reference path with the Kanayama law.
    Leader {
        /// The reference path.
        path: Path,
        /// Kanayama gains.
        gains: KanayamaGains,
    },
    /// Hold a slot relative to a parent robot.
    Follower {
        /// The parent robot's index.
        parent: u32,
        /// Desired separation l_d [px].
        l_d: f64,
        /// Desired bearing phi_d [rad].
        phi_d: f64,
        /// Follower scheme.
        scheme: Scheme,
        /// Gains of every follower law.
        gains: FollowerGains,
    },
}

/// Everything one robot's controller needs, fixed for the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentConfig {
    /// Robot index (0 is the leader).
    pub robot: u32,
    /// Control period = integration step [s].
    pub dt: f64,
    /// Motion model the controller is built for.
    pub level: Level,
    /// Leader or follower.
    pub role: Role,
    /// Velocity bounds.
    pub saturation: Saturation,
    /// Adaptive torque loop parameters (and tau_f, also used at the kinematic level).
    pub mrac: MracParams,
    /// Initial mass estimate m^0 [kg].
    pub m_hat0: f64,
    /// Initial inertia estimate I^0 [kg px^2].
    pub i_hat0: f64,
    /// Impairments of the link from the parent (followers only; ideal by default).
    #[serde(default)]
    pub link: LinkModel,
    /// What the follower does with a parent state that is not fresh.
    #[serde(default)]
    pub stale: Stale,
    /// Seed of the link's random draws (the run seed).
    #[serde(default)]
    pub seed: u64,
    /// Planned changes during the run (link, slot, parent, failure), in any order; empty for
    /// most runs.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<AgentEvent>,
    /// The leader's new paths `(step, path)`, in step order ([`crate::plan`]); empty for most
    /// runs and for every follower.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub paths: Vec<(u64, Path)>,
}

impl AgentConfig {
    /// The leader's reference over the run: its path and its path events; `None` for a
    /// follower.
    pub fn plan(&self) -> Option<Result<Plan, PathError>> {
        let Role::Leader { path, .. } = &self.role else {
            return None;
        };
        let changes: Vec<(f64, Path)> = self
            .paths
            .iter()
            .map(|(k, p)| (*k as f64 * self.dt, p.clone()))
            .collect();
        Some(Plan::new(path, &changes))
    }
}

/// Errors of [`Agent::new`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AgentError {
    /// The reference path is invalid.
    #[error("robot {robot}: reference path: {source}")]
    Path {
        /// Robot index.
        robot: u32,
        /// What is wrong.
        source: PathError,
    },
    /// The receive buffer of the link from the parent cannot be allocated.
    #[error("robot {robot}: {source}")]
    LinkBuffer {
        /// Robot index.
        robot: u32,
        /// Its size.
        source: BufferError,
    },
}

#[derive(Debug, Clone)]
enum Outer {
    Leader {
        path: Box<Plan>,
        gains: KanayamaGains,
    },
    Follower {
        parent: u32,
        law: Box<Follower>,
        /// `None` for an ideal link (every state delivered at once).
        link: Option<Box<LinkReceiver>>,
        stale: Stale,
    },
}

#[derive(Debug, Clone)]
enum Inner {
    Kinematic(RateFilter),
    Dynamic(Mrac),
}

/// One robot's controller. `command` is the whole per-step computation; it allocates nothing.
#[derive(Debug, Clone)]
pub struct Agent {
    robot: u32,
    dt: f64,
    outer: Outer,
    saturation: Saturation,
    inner: Inner,
    tau_f: f64,
    /// The planned changes still to come.
    schedule: Cursor,
    /// The parent state this controller used at its last step, and its age [steps].
    seen: Option<(RobotState, u64)>,
    /// A planned failure has stopped the controller ([`Change::Fail`]).
    stopped: bool,
}

impl Agent {
    /// Builds the controller in its initial state.
    pub fn new(cfg: &AgentConfig) -> Result<Self, AgentError> {
        let outer = match &cfg.role {
            Role::Leader { gains, .. } => Outer::Leader {
                path: Box::new(cfg.plan().expect("a leader has a plan").map_err(|source| {
                    AgentError::Path {
                        robot: cfg.robot,
                        source,
                    }
                })?),
                gains: *gains,
            },
            Role::Follower {
                parent,
                l_d,
                phi_d,
                scheme,
                gains,
            } => Outer::Follower {
                parent: *parent,
                link: (!cfg.link.is_ideal() || schedule::touches_link(&cfg.events))
                    .then(|| {
                        let slots = schedule::ring_slots(&cfg.link, &cfg.events);
                        LinkReceiver::try_with_slots(cfg.link, slots, cfg.seed, cfg.robot.into())
                    })
                    .transpose()
                    .map_err(|source| AgentError::LinkBuffer {
                        robot: cfg.robot,
                        source,
                    })?
                    .map(Box::new),
                stale: cfg.stale,
                law: Box::new(Follower::new(
                    Slot {
                        l_d: *l_d,
                        phi_d: *phi_d,
                    },
                    *scheme,
                    *gains,
                    cfg.dt,
                )),
            },
        };
        let inner = match cfg.level {
            Level::Kinematic => Inner::Kinematic(RateFilter::default()),
            Level::Dynamic => Inner::Dynamic(Mrac::new(cfg.mrac, cfg.m_hat0, cfg.i_hat0)),
        };
        Ok(Self {
            robot: cfg.robot,
            dt: cfg.dt,
            outer,
            saturation: cfg.saturation,
            inner,
            tau_f: cfg.mrac.tau_f,
            schedule: Cursor::new(&cfg.events),
            seen: None,
            stopped: false,
        })
    }

    /// Applies the planned changes due at step `k`; `states` are the states of step `k` (a
    /// re-parenting without a slot takes the follower's place among them).
    #[cold]
    fn apply_events(&mut self, k: Step, states: &[RobotState]) {
        let robot = self.robot as usize;
        for e in self.schedule.take(k) {
            if e.change == Change::Fail {
                self.stopped = true;
                continue;
            }
            let Outer::Follower {
                parent,
                law,
                link,
                stale,
            } = &mut self.outer
            else {
                continue;
            };
            match e.change {
                Change::Link(m) => {
                    if let Some(l) = link {
                        l.set_model(m);
                    }
                }
                Change::Outage(on) => {
                    if let Some(l) = link {
                        l.set_outage(on);
                    }
                }
                Change::Stale(s) => *stale = s,
                Change::Slot { l_d, phi_d } => law.set_slot(Slot { l_d, phi_d }),
                Change::Parent { parent: p, slot } => {
                    *parent = p;
                    if let Some(l) = link {
                        l.restart(k);
                    }
                    let (l_d, phi_d) = slot
                        .unwrap_or_else(|| separation_bearing(&states[robot], &states[p as usize]));
                    law.set_slot(Slot { l_d, phi_d });
                }
                Change::Fail => unreachable!("taken above"),
            }
        }
    }

    /// True once a planned failure has stopped this controller.
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// The command of step `k` from the states of step `k` as the plant published them.
    ///
    /// This is the whole per-step path of a controller in both the in-process and the
    /// multi-process run: it reads only the robot's own entry and its parent's.
    #[inline]
    pub fn step(&mut self, k: Step, states: &[RobotState]) -> Command {
        if k >= self.schedule.next_step {
            self.apply_events(k, states);
        }
        if self.stopped {
            return Command::stopped(k, self.robot);
        }
        let own = states[self.robot as usize];
        match &mut self.outer {
            Outer::Leader { .. } => self.command(k, &own, None),
            Outer::Follower {
                parent, link: None, ..
            } => {
                let p = states[*parent as usize];
                self.seen = Some((p, 0));
                let mut c = self.command(k, &own, Some((&p, 0)));
                c.link_fate = k;
                c
            }
            Outer::Follower {
                parent,
                link: Some(link),
                stale,
                ..
            } => {
                let (held, age, fate) = link.step(k, &states[*parent as usize]);
                let view = match stale {
                    Stale::Hold => held,
                    Stale::Predict => predict(&held, age, self.dt),
                };
                self.seen = Some((view, age));
                let mut c = self.command(k, &own, Some((&view, age)));
                c.link_fate = fate;
                c
            }
        }
    }

    /// What a follower's controller saw of its parent at its last [`Agent::step`]: the state it
    /// used (received over its link, held or predicted by its stale policy) and that message's age
    /// [steps]; `None` for the leader and before the first step.
    pub fn seen(&self) -> Option<(RobotState, u64)> {
        self.seen
    }

    /// The slot `(l_d [px], phi_d [rad])` a follower holds now; `None` for the leader.
    pub fn slot(&self) -> Option<(f64, f64)> {
        match &self.outer {
            Outer::Leader { .. } => None,
            Outer::Follower { law, .. } => {
                let s = law.slot();
                Some((s.l_d, s.phi_d))
            }
        }
    }

    /// The command of step `k` from the robot's own state at step `k` and, for a follower, the
    /// parent state it holds (with its age in steps, 0 when fresh).
    ///
    /// # Panics
    /// If a follower is given no parent state: the caller always has one (the last received, or
    /// the parent's state at step 0).
    #[inline]
    pub fn command(
        &mut self,
        k: Step,
        own: &RobotState,
        parent: Option<(&RobotState, u64)>,
    ) -> Command {
        let t = k as f64 * self.dt;
        let (v, w, mode, age) = match &mut self.outer {
            Outer::Leader { path, gains } => {
                let r = path.at(t);
                let (v, w) = gains.command(&r, own.x, own.y, own.theta);
                (v, w, Mode::Leader, 0)
            }
            Outer::Follower { law, .. } => {
                let (p, age) = parent.expect("a follower needs its parent's state");
                let (v, w, m) = law.command(k, own, p);
                (v, w, m, age)
            }
        };
        let (v_d, w_d) = self.saturation.apply(v, w);
        let mut cmd = Command {
            step: k,
            robot: self.robot,
            mode: mode.code(),
            v_d,
            w_d,
            parent_age: age,
            ..Command::default()
        };
        match &mut self.inner {
            Inner::Kinematic(f) => {
                (cmd.r_v, cmd.r_w) = f.step(v_d, w_d, self.tau_f, self.dt);
            }
            Inner::Dynamic(c) => {
                // The estimates this step's torques are computed with (before their update).
                cmd.m_hat = c.lin.theta1;
                cmd.i_hat = c.ang.theta1;
                (cmd.tau_l, cmd.tau_a, cmd.r_v, cmd.r_w) = c.step(v_d, w_d, own.v, own.w, self.dt);
            }
        }
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::follower::separation_bearing;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, SQRT_2};

    fn config(robot: u32, role: Role, level: Level) -> AgentConfig {
        AgentConfig {
            robot,
            dt: 0.0005,
            level,
            role,
            saturation: Saturation::default(),
            mrac: MracParams::default(),
            m_hat0: 15.0,
            i_hat0: 3000.0,
            link: LinkModel::default(),
            stale: Stale::Hold,
            seed: 0,
            events: Vec::new(),
            paths: Vec::new(),
        }
    }

    fn state(x: f64, y: f64, theta: f64) -> RobotState {
        RobotState {
            x,
            y,
            theta,
            ..RobotState::default()
        }
    }

    #[test]
    fn the_leader_commands_the_kanayama_law_at_the_reference_of_step_k() {
        let path = Path::Line {
            x0: 0.0,
            y0: 0.0,
            theta0: 0.0,
            v: 5.0,
        };
        let gains = KanayamaGains::default();
        let role = Role::Leader {
            path: path.clone(),
            gains,
        };
        let mut a = Agent::new(&config(0, role, Level::Kinematic)).unwrap();
        let own = state(1.0, 2.0, 0.1);
        let k = 400; // t = 0.2 s: the reference is at x = 1 px
        let c = a.step(k, &[own]);
        let r = path.sampler().unwrap().at(k as f64 * 0.0005);
        let (v, w) = gains.command(&r, own.x, own.y, own.theta);
        assert_eq!((c.step, c.robot, c.mode), (k, 0, Mode::Leader.code()));
        assert_eq!((c.v_d, c.w_d), (v, w));
        assert!(
            v != 0.0 && w != 0.0,
            "a pose off the reference asks for a correction"
        );
        assert_eq!((c.parent_age, c.link_fate), (0, 0));
    }

    #[test]
    fn a_follower_reads_its_parent_and_reports_its_mode_age_and_estimates() {
        let mut a = Agent::new(&config(1, a_role(), Level::Dynamic)).unwrap();
        let mut parent = state(0.0, 0.0, 0.0);
        parent.v = 5.0;
        let own = state(-20.0, 80.0, 0.0);
        let c = a.step(7, &[parent, own]);
        assert_eq!((c.step, c.robot, c.mode), (7, 1, Mode::Unified.code()));
        assert_eq!(
            (c.parent_age, c.link_fate),
            (0, 7),
            "ideal link: fresh, delivered at once"
        );
        assert!(c.v_d > 0.0, "behind its slot, it speeds up: {c:?}");
        assert_eq!(
            (c.m_hat, c.i_hat),
            (15.0, 3000.0),
            "the estimates it computed with"
        );
        assert!(c.tau_l != 0.0, "the torque loop acts: {c:?}");
        // The same follower in its slot, moving with its parent: the command is the parent's.
        let mut b = Agent::new(&config(1, a_role(), Level::Kinematic)).unwrap();
        let mut slot = state(0.0, 100.0, 0.0);
        slot.v = 5.0;
        let c = b.step(0, &[parent, slot]);
        assert!((c.v_d - 5.0).abs() < 1e-9 && c.w_d.abs() < 1e-9, "{c:?}");
    }

    #[test]
    fn a_follower_behind_a_delayed_link_reports_the_age_and_fate_of_its_parent_state() {
        let mut cfg = config(1, a_role(), Level::Kinematic);
        cfg.link.delay = 10; // steps
        cfg.link.max_delay = 10;
        let mut a = Agent::new(&cfg).unwrap();
        let (parent, own) = (state(0.0, 0.0, 0.0), state(0.0, 100.0, 0.0));
        let mut c = Command::default();
        for k in 0..=5 {
            c = a.step(k, &[parent, own]);
        }
        assert_eq!(c.parent_age, 5, "still the state of step 0: {c:?}");
        assert_eq!(c.link_fate, 15, "step 5's state arrives at step 15: {c:?}");
    }

    #[test]
    fn an_outage_event_drops_every_message_from_its_step_until_it_ends() {
        use crate::link::DROPPED;
        use crate::schedule::{AgentEvent, Change};
        let mut cfg = config(1, a_role(), Level::Kinematic);
        cfg.events = vec![
            AgentEvent {
                step: 10,
                change: Change::Outage(true),
            },
            AgentEvent {
                step: 15,
                change: Change::Outage(false),
            },
        ];
        let mut with = Agent::new(&cfg).unwrap();
        let mut without = Agent::new(&config(1, a_role(), Level::Kinematic)).unwrap();
        for k in 0..30u64 {
            let parent = state(k as f64, 0.0, 0.0);
            let own = state(0.0, 100.0, 0.0);
            let c = with.step(k, &[parent, own]);
            let ideal = without.step(k, &[parent, own]);
            if (10..15).contains(&k) {
                assert_eq!((c.link_fate, c.parent_age), (DROPPED, k - 9), "step {k}");
            } else if k < 10 {
                // An ideal link through a receiver is the ideal link, bit for bit.
                assert_eq!(c, ideal, "step {k}");
            } else {
                // Fresh again (the controller's filters remember the outage).
                assert_eq!((c.link_fate, c.parent_age), (k, 0), "step {k}");
            }
        }
    }

    #[test]
    fn a_slot_event_moves_the_slot_the_follower_steers_to() {
        use crate::schedule::{AgentEvent, Change};
        let mut cfg = config(1, a_role(), Level::Kinematic);
        cfg.events = vec![AgentEvent {
            step: 5,
            change: Change::Slot {
                l_d: 50.0,
                phi_d: FRAC_PI_2,
            },
        }];
        let mut a = Agent::new(&cfg).unwrap();
        let mut parent = state(0.0, 0.0, 0.0);
        parent.v = 5.0;
        let mut slot = state(0.0, 100.0, 0.0);
        slot.v = 5.0;
        let before = a.step(4, &[parent, slot]);
        assert!(
            (before.v_d - 5.0).abs() < 1e-9 && before.w_d.abs() < 1e-9,
            "{before:?}"
        );
        // From step 5 the slot is 50 px to the left: 100 px is too far out, it corrects.
        let after = a.step(5, &[parent, slot]);
        assert!(
            (after.v_d - 5.0).abs() > 1e-3 || after.w_d.abs() > 1e-3,
            "{after:?}"
        );
        let mut near = state(0.0, 50.0, 0.0);
        near.v = 5.0;
        let at = a.step(6, &[parent, near]);
        assert!((at.v_d - 5.0).abs() < 1e-9 && at.w_d.abs() < 1e-9, "{at:?}");
    }

    #[test]
    fn a_new_parent_without_a_slot_keeps_the_follower_where_it_is_and_drops_what_was_in_flight() {
        use crate::schedule::{AgentEvent, Change};
        let mut cfg = config(2, a_role(), Level::Kinematic);
        cfg.link = LinkModel {
            delay: 3,
            max_delay: 3,
            ..LinkModel::default()
        };
        cfg.events = vec![AgentEvent {
            step: 10,
            change: Change::Parent {
                parent: 1,
                slot: None,
            },
        }];
        let mut a = Agent::new(&cfg).unwrap();
        let mut moving = state(0.0, 0.0, 0.0);
        moving.v = 5.0;
        let new_parent = state(0.0, 40.0, 0.0);
        let own = state(-30.0, 40.0, 0.0);
        for k in 0..10 {
            a.step(k, &[moving, new_parent, own]);
            assert_eq!(a.slot(), Some((100.0, FRAC_PI_2)), "step {k}");
        }
        let c = a.step(10, &[moving, new_parent, own]);
        let (l, phi) = a.slot().unwrap();
        assert!(
            (l - 30.0).abs() < 1e-12 && (phi.abs() - PI).abs() < 1e-12,
            "{l} {phi}"
        );
        // The new parent's state of step 10 is what it holds (age 0): nothing of robot 0's.
        assert_eq!(a.seen(), Some((new_parent, 0)));
        assert_eq!(c.parent_age, 0);
        // In its slot, behind a parent at rest: it stays at rest.
        assert!(c.v_d.abs() < 1e-9 && c.w_d.abs() < 1e-9, "{c:?}");
        let later = a.step(11, &[moving, new_parent, own]);
        assert_eq!(
            later.parent_age, 1,
            "the link's delay holds for the new parent too"
        );
    }

    #[test]
    fn a_failed_controller_sends_the_stopped_command_from_its_step_on() {
        use crate::schedule::{AgentEvent, Change};
        let mut cfg = config(1, a_role(), Level::Dynamic);
        cfg.events = vec![AgentEvent {
            step: 3,
            change: Change::Fail,
        }];
        let mut a = Agent::new(&cfg).unwrap();
        let mut parent = state(0.0, 0.0, 0.0);
        parent.v = 5.0;
        let own = state(-20.0, 80.0, 0.0);
        for k in 0..3 {
            assert_ne!(a.step(k, &[parent, own]).tau_l, 0.0, "step {k}");
            assert!(!a.stopped());
        }
        for k in 3..6 {
            assert_eq!(
                a.step(k, &[parent, own]),
                Command::stopped(k, 1),
                "step {k}"
            );
        }
        assert!(a.stopped());
        assert_eq!(
            Mode::from_code(Command::stopped(3, 1).mode),
            Some(Mode::Stopped)
        );
    }

    /// A unified-law follower of robot 0 holding a slot 100 px to its left.
    fn a_role() -> Role {
        Role::Follower {
            parent: 0,
            l_d: 100.0,
            phi_d: FRAC_PI_2,
            scheme: Scheme::Unified,
            gains: FollowerGains::default(),
        }
    }

    #[test]
    fn separation_and_bearing_are_in_the_parents_body_frame() {
        // Parent at (10, 20) heading pi/2 (up the y axis); own at (0, 20): 10 px to its left.
        let (l, phi) = separation_bearing(&state(0.0, 20.0, 0.0), &state(10.0, 20.0, FRAC_PI_2));
        assert!(
            (l - 10.0).abs() < 1e-12 && (phi - FRAC_PI_2).abs() < 1e-12,
            "{l} {phi}"
        );
        // A parent heading pi/4: (1, 1) from it lies dead ahead, (-1, 1) on its left, (1, -1) on
        // its right (both components of the offset and of the heading count).
        let p = state(2.0, 3.0, FRAC_PI_4);
        for ((dx, dy), want) in [
            ((1.0, 1.0), 0.0),
            ((-1.0, 1.0), FRAC_PI_2),
            ((1.0, -1.0), -FRAC_PI_2),
        ] {
            let (l, phi) = separation_bearing(&state(2.0 + dx, 3.0 + dy, 0.0), &p);
            assert!(
                (l - SQRT_2).abs() < 1e-12 && (phi - want).abs() < 1e-12,
                "{dx} {dy}: {l} {phi}"
            );
        }
        // 3-4-5 behind and to the right of a parent heading 0.
        let (l, phi) = separation_bearing(&state(-4.0, -3.0, 1.0), &state(0.0, 0.0, 0.0));
        assert!((l - 5.0).abs() < 1e-12, "{l}");
        assert!((phi - (-3.0_f64).atan2(-4.0)).abs() < 1e-12, "{phi}");
    }

    #[test]
    fn schemes_parse_by_name_and_an_unknown_name_lists_the_allowed_ones() {
        for (name, want) in [
            ("paper", Scheme::Paper),
            ("corrected", Scheme::Corrected),
            ("unified", Scheme::Unified),
        ] {
            assert_eq!(name.parse::<Scheme>(), Ok(want));
        }
        let e = "tanh".parse::<Scheme>().unwrap_err();
        assert!(e.contains("paper, corrected, unified"), "{e}");
    }

    #[test]
    fn saturation_clamps_both_signs() {
        let s = Saturation {
            v_max: Some(30.0),
            w_max: Some(1.5),
        };
        assert_eq!(s.apply(50.0, -3.0), (30.0, -1.5));
        assert_eq!(s.apply(-50.0, 0.5), (-30.0, 0.5));
        assert_eq!(Saturation::default().apply(1e9, -1e9), (1e9, -1e9));
    }
}
