//! Run metrics, accumulated online from every step (not only the logged ones).
//!
//! For a follower with slot `(l_d, phi_d)` and parent P, at every step (control-laws.md eq 1):
//! ```text
//! (l, phi) = separation_bearing(follower, P)
//! err_l    = l - l_d                [px]
//! err_phi  = wrap(phi - phi_d)      [rad]
//! settled  <=> |err_l| < settle_l_frac l_d  and  |err_phi| < settle_phi
//! ```
//! The leader's tracking error is the distance from its position to the reference point
//! `Plan::at(step dt)` of its path, with its path events [px].
//!
//! [`Metrics::push`] allocates nothing; [`Metrics::finish`] gives the [`Summary`] that is written
//! as `summary.json` and printed by [`crate::record::table::summary_table`].

use super::contacts::{ContactSummary, Contacts};
use super::link_stats::LinkAcc;
use super::recovery::Recoveries;
use agents::plan::Plan;
use agents::{Role, wrap};
use ipc_types::LogEntry;
use plant::Pose;
use serde::{Deserialize, Serialize};

/// The metrics of a finished (or stopped) run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Step [s].
    pub dt: f64,
    /// The last step pushed: the run's number of steps when it completed [steps].
    pub steps: u64,
    /// Every robot, index = robot id.
    pub robots: Vec<RobotSummary>,
    /// Every follower, in robot id order.
    pub followers: Vec<FollowerSummary>,
    /// The leader's tracking of its reference path.
    pub leader: LeaderSummary,
    /// Every leader-to-follower link, in follower order: what the network did.
    pub links: Vec<LinkSummary>,
    /// The run's planned events in step order, each with every follower's recovery (absent for
    /// a run without events).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<EventSummary>,
    /// How close the robots came to one another and which of them touched (absent from the
    /// summaries of older builds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contacts: Option<ContactSummary>,
    /// How the multi-process run laid out its processes (absent for an in-process run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub processes: Option<ProcessLayout>,
    /// How a run paced to the wall clock (`--realtime`) kept its schedule (absent otherwise: the
    /// only wall-clock figures a summary can hold).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub realtime: Option<plant::pacing::Pacing>,
}

/// The process layout of a multi-process run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ProcessLayout {
    /// Agent processes started.
    pub agent_processes: usize,
    /// Robots' controllers per agent process (the last may host fewer).
    pub robots_per_process: usize,
    /// How that was chosen: `auto` (the default) or `fixed` (`--agents-per-process K`).
    #[serde(default)]
    pub hosting: String,
    /// The placement the run used (`auto` decided: `spread` on idle CPUs, `os` on busy ones).
    #[serde(default)]
    pub placement: String,
    /// How long processes polled before blocking [us] (`auto` decided: 300 idle, 0 busy).
    #[serde(default)]
    pub spin_us: Option<u64>,
    /// The CPU the plant was pinned to, if any (`--placement`).
    pub plant_cpu: Option<usize>,
    /// Threads the plant stepped its robots on: 2 from 256 robots up on two or more CPUs (the
    /// second pinned to `plant_worker_cpu`), else 1.
    #[serde(default = "one")]
    pub plant_threads: usize,
    /// The CPU of the plant's second thread, if pinned.
    #[serde(default)]
    pub plant_worker_cpu: Option<usize>,
    /// Agent process i was pinned to `agent_cpus[i % len]` (empty: not pinned).
    pub agent_cpus: Vec<usize>,
    /// Robots whose controllers ran on other machines (`--hosts`); absent when none did.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hosts: Vec<HostLayout>,
    /// Agent processes killed as planned, when a `fail` event stopped every robot they hosted;
    /// absent when none was.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub killed: Vec<KilledProcess>,
}

/// An agent process the orchestrator killed (SIGKILL) because every robot it hosted failed.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct KilledProcess {
    /// The process, as errors name it: `agent of robot 5`.
    pub process: String,
    /// The first step it had no command for (the last failure of its robots).
    pub step: u64,
    /// How it ended, as observed: `killed by signal 9 (SIGKILL)`.
    pub exit: String,
}

fn one() -> usize {
    1
}

/// One other machine of a run (`formation host`) and the robots it ran.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct HostLayout {
    /// `host1`, `host2`, ... in `--hosts` order.
    pub name: String,
    /// Its zenoh endpoint.
    pub endpoint: String,
    /// Robots whose controllers ran there.
    pub robots: Vec<u32>,
}

/// What one link (parent state to follower) delivered over the run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct LinkSummary {
    /// The follower at the receiving end.
    pub follower: u32,
    /// The parent at the sending end.
    pub parent: u32,
    /// Messages sent (one per step) [messages].
    pub sent: u64,
    /// Messages dropped [messages].
    pub dropped: u64,
    /// Fraction of messages dropped.
    pub loss_rate: f64,
    /// Mean delay of the delivered messages [s].
    pub mean_delay_s: f64,
    /// Largest delay of a delivered message [s].
    pub max_delay_s: f64,
    /// Longest time between two deliveries of a newer parent state [s].
    pub longest_outage_s: f64,
}

/// One robot at the end of the run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RobotSummary {
    /// Robot id (0 is the leader).
    pub id: u32,
    /// Parent robot id, `None` for the leader.
    pub parent: Option<u32>,
    /// Pose at the last step: x, y [px], theta [rad].
    pub final_pose: Pose,
}

/// How well one follower held its slot.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FollowerSummary {
    /// Robot id.
    pub id: u32,
    /// Parent robot id (at the end of the run: a re-parenting changes it).
    pub parent: u32,
    /// When its controller stopped (a `fail` event) [s]; the errors below are those until then.
    /// Absent for a follower that ran to the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed_s: Option<f64>,
    /// Separation error l - l_d at the last step [px].
    pub final_err_l: f64,
    /// Bearing error wrap(phi - phi_d) at the last step [rad].
    pub final_err_phi: f64,
    /// Largest |l - l_d| over the run [px].
    pub peak_err_l: f64,
    /// Root mean square of l - l_d over every step [px].
    pub rms_err_l: f64,
    /// Root mean square of wrap(phi - phi_d) over every step [rad].
    pub rms_err_phi: f64,
    /// Largest |wrap(phi - phi_d)| over the run [rad].
    pub max_err_phi: f64,
    /// Time from which the follower stays inside the settling band to the end [s]: 0 if it never
    /// left it, `None` (JSON `null`) if it was outside at the last step.
    pub settling_time_s: Option<f64>,
    /// Once inside the formation band (`[metrics] band_l_frac`, `band_phi`), the follower never
    /// left it again (false if it never got inside).
    pub within_band: bool,
    /// Fraction of the steps spent inside the formation band.
    pub time_in_band: f64,
}

/// One planned event of the run and how every follower recovered from it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EventSummary {
    /// The step at whose start it took effect.
    pub step: u64,
    /// Its time [s].
    pub t: f64,
    /// The robot it changed.
    pub robot: u32,
    /// What it set (`link=3 outage=true`).
    pub what: String,
    /// Every follower, in robot id order.
    pub recovery: Vec<Recovery>,
}

/// How one follower came back after one event.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Recovery {
    /// Robot id.
    pub follower: u32,
    /// Time from the event until the follower is inside the settling band for good [s]: 0 if it
    /// never left it, `None` (JSON `null`) if it was outside at the last step.
    pub recovery_s: Option<f64>,
    /// Largest |l - l_d| from the event until then (until the end if it never recovered) [px].
    pub peak_err_l: f64,
    /// Largest |wrap(phi - phi_d)| over the same steps [rad].
    pub peak_err_phi: f64,
    /// What its link delivered from the event until the next event at a later step (or the end
    /// of the run, or the follower's failure): the link's statistics of that phase (absent from
    /// the summaries of older builds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkSummary>,
}

/// How well the leader tracked its reference path.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct LeaderSummary {
    /// Distance to the reference point at the last step [px].
    pub final_tracking_err: f64,
    /// Largest distance to the reference point over the run [px].
    pub max_tracking_err: f64,
}

/// Running sums of one follower.
#[derive(Debug, Clone)]
struct FollowerAcc {
    id: u32,
    parent: usize,
    l_d: f64,
    phi_d: f64,
    /// Settling band on |err_l| [px].
    band_l: f64,
    /// Settling band on |err_phi| [rad].
    band_phi: f64,
    final_err_l: f64,
    final_err_phi: f64,
    peak_err_l: f64,
    max_err_phi: f64,
    sum_sq_l: f64,
    sum_sq_phi: f64,
    violated: bool,
    /// First step of the current uninterrupted stretch inside the band.
    in_band_since: Option<u64>,
    /// Formation band on |err_l| [px] and |err_phi| [rad].
    fband: (f64, f64),
    /// Entered the formation band at least once / left it after entering.
    fband_entered: bool,
    fband_left: bool,
    fband_steps: u64,
    link: LinkAcc,
    /// The link from each event step on, until the next (absent for a run without events): the
    /// parent then and the statistics.
    phases: Vec<(u32, LinkAcc)>,
    /// The step of the next event's recovery to start (`u64::MAX` when none is left).
    next_event_step: u64,
    /// `(settle_l_frac, band_l_frac)`: the bands as fractions of l_d, for a new slot.
    fracs: (f64, f64),
    /// Its recovery from each event of the run.
    rec: Recoveries,
    /// The step its controller stopped at (a planned failure): nothing is counted from then.
    stopped: Option<u64>,
}

/// The largest of `m` and `x`, where a NaN `x` sticks: a run that blew up must not report a
/// finite peak.
#[inline]
fn max_nan(m: f64, x: f64) -> f64 {
    if x.is_nan() || x > m { x } else { m }
}

impl FollowerAcc {
    /// Measures against a new parent and slot from now on (a slot or re-parenting event).
    #[cold]
    fn retarget(&mut self, parent: usize, (l_d, phi_d): (f64, f64)) {
        self.parent = parent;
        self.l_d = l_d;
        self.phi_d = phi_d;
        self.band_l = self.fracs.0 * l_d;
        self.fband.0 = self.fracs.1 * l_d;
    }

    /// Starts the recoveries of the events due at `step`.
    #[cold]
    fn events_at(&mut self, step: u64) {
        let before = self.rec.started();
        self.rec.start_due(step);
        self.next_event_step = self.rec.next_start();
        if self.rec.started() > before {
            self.phases
                .push((self.parent as u32, self.link.next_phase()));
        }
    }

    #[inline]
    fn push(&mut self, step: u64, own: &LogEntry, parent: &LogEntry) {
        // (l, phi) of eq 1 without rotating into the parent's frame: the rotation keeps the
        // length, and the bearing is the world bearing less the parent's heading (one atan2 and
        // one sqrt per follower and step, no sin_cos; equal to `separation_bearing` to rounding).
        let (dx, dy) = (own.state.x - parent.state.x, own.state.y - parent.state.y);
        let l = (dx * dx + dy * dy).sqrt();
        let e_l = l - self.l_d;
        let e_phi = wrap(wrap(dy.atan2(dx) - parent.state.theta) - self.phi_d);
        self.final_err_l = e_l;
        self.final_err_phi = e_phi;
        self.peak_err_l = max_nan(self.peak_err_l, e_l.abs());
        self.max_err_phi = max_nan(self.max_err_phi, e_phi.abs());
        self.sum_sq_l += e_l * e_l;
        self.sum_sq_phi += e_phi * e_phi;
        // Written so that a NaN error counts as outside the band.
        let settled = e_l.abs() < self.band_l && e_phi.abs() < self.band_phi;
        let entered = settled && self.in_band_since.is_none();
        self.rec.push(step, (e_l, e_phi), entered);
        if settled {
            self.in_band_since.get_or_insert(step);
        } else {
            self.violated = true;
            self.in_band_since = None;
        }
        if e_l.abs() < self.fband.0 && e_phi.abs() < self.fband.1 {
            self.fband_entered = true;
            self.fband_steps += 1;
        } else if self.fband_entered {
            self.fband_left = true;
        }
    }

    fn finish(&self, n: u64, dt: f64) -> FollowerSummary {
        // A follower that failed at step k was counted on steps 0 .. k.
        let n = self.stopped.map_or(n, |k| n.min(k));
        let rms = |s: f64| if n == 0 { 0.0 } else { (s / n as f64).sqrt() };
        FollowerSummary {
            id: self.id,
            parent: self.parent as u32,
            failed_s: self.stopped.map(|k| k as f64 * dt),
            final_err_l: self.final_err_l,
            final_err_phi: self.final_err_phi,
            peak_err_l: self.peak_err_l,
            rms_err_l: rms(self.sum_sq_l),
            rms_err_phi: rms(self.sum_sq_phi),
            max_err_phi: self.max_err_phi,
            settling_time_s: if n == 0 {
                None
            } else if self.violated {
                self.in_band_since.map(|k| k as f64 * dt)
            } else {
                Some(0.0)
            },
            within_band: self.fband_entered && !self.fband_left,
            time_in_band: if n == 0 {
                0.0
            } else {
                self.fband_steps as f64 / n as f64
            },
        }
    }
}

/// Online accumulator of a run's metrics: feed it every step with [`Metrics::push`].
#[derive(Debug, Clone)]
pub struct Metrics {
    scenario: String,
    dt: f64,
    events: Vec<crate::spec::EventInfo>,
    parents: Vec<Option<u32>>,
    /// The tree as the run's slot, re-parenting and failure events change it.
    tree: crate::record::tree::Tree,
    followers: Vec<FollowerAcc>,
    /// The leader's robot index and its reference path.
    leader: Option<(usize, Plan)>,
    final_track: f64,
    max_track: f64,
    final_poses: Vec<Pose>,
    /// The robots without a parent (their final poses are not kept by a follower's push).
    roots: Vec<usize>,
    last_step: u64,
    pushed: u64,
    /// The run's last step, which carries no command.
    steps: u64,
    /// Closest approaches and contacts.
    contacts: Contacts,
}

/// The pose of a log entry's state.
#[inline]
fn pose_of(e: &LogEntry) -> Pose {
    Pose {
        x: e.state.x,
        y: e.state.y,
        theta: e.state.theta,
    }
}

impl Metrics {
    /// An accumulator for a run of `spec`, before its first step.
    ///
    /// # Panics
    /// If the leader's reference path is invalid; a validated [`RunSpec`](crate::spec::RunSpec)
    /// never holds one.
    pub fn new(spec: &crate::spec::RunSpec) -> Self {
        let mut followers = Vec::new();
        let mut leader = None;
        for (i, a) in spec.agents.iter().enumerate() {
            match &a.role {
                Role::Leader { .. } => {
                    if leader.is_none() {
                        let plan = a
                            .plan()
                            .expect("a leader has a plan")
                            .expect("a validated RunSpec has a valid leader path");
                        leader = Some((i, plan));
                    }
                }
                Role::Follower {
                    parent, l_d, phi_d, ..
                } => followers.push(FollowerAcc {
                    id: i as u32,
                    parent: *parent as usize,
                    l_d: *l_d,
                    phi_d: *phi_d,
                    band_l: spec.settle_l_frac * l_d,
                    band_phi: spec.settle_phi,
                    final_err_l: 0.0,
                    final_err_phi: 0.0,
                    peak_err_l: 0.0,
                    max_err_phi: 0.0,
                    sum_sq_l: 0.0,
                    sum_sq_phi: 0.0,
                    violated: false,
                    in_band_since: None,
                    fband: (spec.band_l_frac * l_d, spec.band_phi),
                    fband_entered: false,
                    fband_left: false,
                    fband_steps: 0,
                    link: LinkAcc::default(),
                    phases: Vec::new(),
                    next_event_step: 0,
                    fracs: (spec.settle_l_frac, spec.band_l_frac),
                    rec: Recoveries::new(spec.events.iter().map(|e| e.step).collect()),
                    stopped: None,
                }),
            }
        }
        Self {
            scenario: spec.name.clone(),
            dt: spec.dt,
            events: spec.events.clone(),
            parents: spec.parents(),
            tree: crate::record::tree::Tree::of_spec(spec),
            followers,
            leader,
            final_track: 0.0,
            max_track: 0.0,
            final_poses: spec.plant.initial.clone(),
            roots: (0..spec.agents.len())
                .filter(|&i| matches!(spec.agents[i].role, Role::Leader { .. }))
                .collect(),
            last_step: 0,
            pushed: 0,
            steps: spec.steps,
            contacts: Contacts::new(
                spec.plant.bodies.iter().map(|b| b.half_track).collect(),
                spec.dt,
            ),
        }
    }

    /// Adds step `step`; `entries[i]` is robot i at that step. Allocates nothing.
    ///
    /// # Panics
    /// If `entries` does not hold one entry per robot of the spec.
    #[inline]
    pub fn push(&mut self, step: u64, entries: &[LogEntry]) {
        assert_eq!(entries.len(), self.parents.len(), "one log entry per robot");
        if step >= self.tree.next_step {
            self.tree_changes(step, entries);
        }
        for f in &mut self.followers {
            // Here, where its entry is in cache anyway: a second pass over every entry costs
            // a tenth of this loop at N = 100,000.
            self.final_poses[f.id as usize] = pose_of(&entries[f.id as usize]);
            if step >= f.next_event_step {
                f.events_at(step);
            }
            if f.stopped.is_some() {
                continue;
            }
            f.push(step, &entries[f.id as usize], &entries[f.parent]);
            if step < self.steps {
                let cmd = &entries[f.id as usize].cmd;
                f.link.push(step, cmd);
                if let Some((_, phase)) = f.phases.last_mut() {
                    phase.push(step, cmd);
                }
            }
        }
        if let Some((i, path)) = &self.leader {
            let r = path.at(step as f64 * self.dt);
            let s = &entries[*i].state;
            let d = (s.x - r.x).hypot(s.y - r.y);
            self.final_track = d;
            self.max_track = max_nan(self.max_track, d);
        }
        for &r in &self.roots {
            self.final_poses[r] = pose_of(&entries[r]);
        }
        self.contacts
            .push(step, |i| (entries[i].state.x, entries[i].state.y));
        self.last_step = step;
        self.pushed += 1;
    }

    /// Takes the tree changes due at `step` into the followers' accumulators.
    #[cold]
    fn tree_changes(&mut self, step: u64, entries: &[LogEntry]) {
        for r in self.tree.advance(step, |i| entries[i].state) {
            let Some(f) = self.followers.iter_mut().find(|f| f.id == r) else {
                continue;
            };
            let r = r as usize;
            if let Some(k) = self.tree.stopped[r] {
                f.stopped.get_or_insert(k);
            }
            if let (Some(p), Some(slot)) = (self.tree.parent[r], self.tree.slot[r]) {
                f.retarget(p as usize, slot);
            }
        }
    }

    /// Each robot's parent at the last step pushed (a re-parenting changes it).
    fn final_parents(&self) -> Vec<Option<u32>> {
        let mut parents = self.parents.clone();
        for f in &self.followers {
            parents[f.id as usize] = Some(f.parent as u32);
        }
        parents
    }

    /// The summary of everything pushed so far.
    pub fn finish(self) -> Summary {
        let n = self.pushed;
        // Event i's link phase: one phase for every distinct event step, in step order.
        let phase_of: Vec<usize> = self
            .events
            .iter()
            .scan((0usize, None), |(k, last), e| {
                if last.is_some_and(|l| l != e.step) {
                    *k += 1;
                }
                *last = Some(e.step);
                Some(*k)
            })
            .collect();
        let parents = self.final_parents();
        Summary {
            scenario: self.scenario,
            dt: self.dt,
            steps: self.last_step,
            robots: parents
                .into_iter()
                .zip(&self.final_poses)
                .enumerate()
                .map(|(i, (parent, &final_pose))| RobotSummary {
                    id: i as u32,
                    parent,
                    final_pose,
                })
                .collect(),
            followers: self
                .followers
                .iter()
                .map(|f| f.finish(n, self.dt))
                .collect(),
            leader: LeaderSummary {
                final_tracking_err: self.final_track,
                max_tracking_err: self.max_track,
            },
            links: self
                .followers
                .iter()
                .map(|f| f.link.finish(f.id, f.parent as u32, self.dt))
                .collect(),
            events: self
                .events
                .iter()
                .enumerate()
                .map(|(i, e)| EventSummary {
                    step: e.step,
                    t: e.t,
                    robot: e.robot,
                    what: e.what.clone(),
                    // A follower whose controller has stopped by the event has no recovery.
                    recovery: self
                        .followers
                        .iter()
                        .filter(|f| f.stopped.is_none_or(|k| k > e.step))
                        .filter(|f| i < f.rec.started())
                        .map(|f| {
                            let mut r = f.rec.finish(i, f.id, f.in_band_since, self.dt);
                            r.link = f
                                .phases
                                .get(phase_of[i])
                                .map(|(parent, acc)| acc.finish(f.id, *parent, self.dt));
                            r
                        })
                        .collect(),
                })
                .collect(),
            contacts: Some(self.contacts.finish()),
            processes: None,
            realtime: None,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::spec::RunSpec;
    use agents::AgentConfig;
    use agents::follower::FollowerGains;
    use agents::leader::KanayamaGains;
    use agents::reference::Path;
    use agents::torque::MracParams;
    use approx::assert_relative_eq;
    use ipc_types::Level;
    use plant::{BodyParams, PlantConfig};
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn the_follower_errors_of_a_step_are_those_of_equation_one_in_the_parents_frame() {
        // FollowerAcc::push computes (l, phi) without rotating into the parent's frame; here it
        // must give the errors of eq 1 in that frame (separation_bearing), for poses all around
        // and slots on every side.
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let spec = two_robot_spec(20_000, Level::Kinematic);
        let mut m = Metrics::new(&spec);
        for k in 0..20_000 {
            let entry = |r: f64, s: f64, t: f64| LogEntry {
                state: ipc_types::plant_to_agents::RobotState {
                    x: 1000.0 * r - 500.0,
                    y: 1000.0 * s - 500.0,
                    theta: wrap(7.0 * t - 3.5),
                    ..Default::default()
                },
                ..LogEntry::default()
            };
            let own = entry(next(), next(), next());
            let parent = entry(next(), next(), next());
            let f = &mut m.followers[0];
            f.phi_d = 6.0 * next() - 3.0;
            f.l_d = 400.0 * next();
            f.push(k, &own, &parent);
            let (l, phi) = agents::separation_bearing(&own.state, &parent.state);
            let want = wrap(phi - f.phi_d);
            let got = f.final_err_phi;
            assert!(got > -std::f64::consts::PI && got <= std::f64::consts::PI);
            assert!(
                wrap(got - want).abs() < 1e-9,
                "bearing error {got} vs {want}"
            );
            assert_relative_eq!(f.final_err_l, l - f.l_d, epsilon = 1e-9);
        }
    }

    /// A two-robot spec: the leader on the straight line x = 400 upwards at 5 px/s from y = 300,
    /// F1 at l_d = 100 px, phi_d = pi/2 (to its left), band 5 % of l_d and 0.05 rad.
    pub(crate) fn two_robot_spec(steps: u64, level: Level) -> RunSpec {
        let dt = 0.1;
        let path = Path::Line {
            x0: 400.0,
            y0: 300.0,
            theta0: FRAC_PI_2,
            v: 5.0,
        };
        // Through serde, so that the fields with defaults (link model, ...) take them.
        let agent = |robot: u32, role: Role| -> AgentConfig {
            serde_json::from_value(serde_json::json!({
                "robot": robot,
                "dt": dt,
                "level": level,
                "role": role,
                "saturation": agents::Saturation::default(),
                "mrac": MracParams::default(),
                "m_hat0": 15.0,
                "i_hat0": 1000.0,
            }))
            .expect("an agent config")
        };
        RunSpec {
            name: "unit".into(),
            dt,
            steps,
            seed: 1,
            events: Vec::new(),
            plant: PlantConfig {
                dt,
                level,
                bodies: vec![BodyParams::default(); 2],
                initial: vec![
                    Pose {
                        x: 400.0,
                        y: 300.0,
                        theta: FRAC_PI_2,
                    },
                    Pose {
                        x: 300.0,
                        y: 300.0,
                        theta: FRAC_PI_2,
                    },
                ],
            },
            agents: vec![
                agent(
                    0,
                    Role::Leader {
                        path,
                        gains: KanayamaGains::default(),
                    },
                ),
                agent(
                    1,
                    Role::Follower {
                        parent: 0,
                        l_d: 100.0,
                        phi_d: FRAC_PI_2,
                        scheme: agents::Scheme::Unified,
                        gains: FollowerGains::default(),
                    },
                ),
            ],
            settle_l_frac: 0.05,
            settle_phi: 0.05,
            band_l_frac: 0.05,
            band_phi: 0.05,
        }
    }

    /// The leader exactly on its reference at step k, F1 `offset_x` px right of its slot.
    pub(crate) fn entries(k: u64, dt: f64, offset_x: f64) -> Vec<LogEntry> {
        let y = 300.0 + 5.0 * k as f64 * dt;
        let mut e = vec![LogEntry::default(); 2];
        e[0].state.x = 400.0;
        e[0].state.y = y;
        e[0].state.theta = FRAC_PI_2;
        e[1].state.x = 300.0 + offset_x;
        e[1].state.y = y;
        e[1].state.theta = FRAC_PI_2;
        e[1].cmd.m_hat = 15.0 - k as f64 * 0.01;
        e[1].cmd.i_hat = 1000.0 + k as f64;
        e
    }

    #[test]
    fn a_follower_sitting_in_its_slot_has_no_error_and_is_settled_at_zero() {
        let spec = two_robot_spec(10, Level::Kinematic);
        let mut m = Metrics::new(&spec);
        for k in 0..=10 {
            m.push(k, &entries(k, spec.dt, 0.0));
        }
        let s = m.finish();
        assert_eq!(s.steps, 10);
        assert_eq!(s.robots.len(), 2);
        assert_eq!(s.robots[1].parent, Some(0));
        assert_relative_eq!(s.robots[0].final_pose.y, 305.0, epsilon = 1e-12);
        let f = &s.followers[0];
        assert_eq!((f.id, f.parent), (1, 0));
        for v in [
            f.final_err_l,
            f.final_err_phi,
            f.peak_err_l,
            f.rms_err_l,
            f.rms_err_phi,
            f.max_err_phi,
        ] {
            assert_relative_eq!(v, 0.0, epsilon = 1e-12);
        }
        assert_eq!(f.settling_time_s, Some(0.0));
        assert_relative_eq!(s.leader.max_tracking_err, 0.0, epsilon = 1e-9);
    }

    #[test]
    fn a_follower_that_leaves_the_band_and_comes_back_settles_when_it_re_enters() {
        let spec = two_robot_spec(10, Level::Kinematic);
        let mut m = Metrics::new(&spec);
        for k in 0..=10 {
            // 10 px closer to the leader at steps 5 and 6: err_l = -10 px, outside 5 px.
            let off = if (5..7).contains(&k) { 10.0 } else { 0.0 };
            m.push(k, &entries(k, spec.dt, off));
        }
        let f = &m.finish().followers[0];
        assert_eq!(f.settling_time_s, Some(7.0 * spec.dt));
        assert_relative_eq!(f.peak_err_l, 10.0, epsilon = 1e-9);
        assert_relative_eq!(f.rms_err_l, (200.0_f64 / 11.0).sqrt(), epsilon = 1e-9);
        assert_relative_eq!(f.final_err_l, 0.0, epsilon = 1e-9);
    }

    #[test]
    fn robots_closer_than_their_two_half_tracks_make_a_contact_in_the_summary() {
        let spec = two_robot_spec(10, Level::Kinematic);
        let mut m = Metrics::new(&spec);
        for k in 0..=10 {
            // 100 px apart, 30 px at steps 5 and 6: below 2 x 20 px half tracks.
            let off = if (5..7).contains(&k) { 70.0 } else { 0.0 };
            m.push(k, &entries(k, spec.dt, off));
        }
        let c = m.finish().contacts.expect("contacts measured");
        assert_eq!(c.contacts.len(), 1);
        let first = &c.contacts[0];
        assert_eq!((first.a, first.b, first.first_step), (0, 1, 5));
        assert_relative_eq!(first.duration_s, 2.0 * spec.dt, epsilon = 1e-12);
        assert_relative_eq!(first.min_distance_px, 30.0, epsilon = 1e-9);
        let closest = c.closest.expect("a closest approach");
        assert_relative_eq!(closest.distance_px, 30.0, epsilon = 1e-9);
        assert_eq!(c.robots[1].contacts, 1);
        assert_eq!(c.robots[0].nearest, Some(1));
    }

    #[test]
    fn a_follower_outside_the_band_at_the_last_step_never_settles() {
        let spec = two_robot_spec(10, Level::Kinematic);
        let mut m = Metrics::new(&spec);
        for k in 0..=10 {
            m.push(k, &entries(k, spec.dt, if k == 10 { 10.0 } else { 0.0 }));
        }
        let s = m.finish();
        assert_eq!(s.followers[0].settling_time_s, None);
        assert_relative_eq!(s.followers[0].final_err_l, -10.0, epsilon = 1e-9);
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"settling_time_s\":null"), "{json}");
        assert_eq!(serde_json::from_str::<Summary>(&json).unwrap(), s);
    }

    #[test]
    fn a_bearing_error_is_wrapped_and_counts_against_settling() {
        let spec = two_robot_spec(4, Level::Kinematic);
        let mut m = Metrics::new(&spec);
        for k in 0..=4 {
            let mut e = entries(k, spec.dt, 0.0);
            // F1 directly behind the leader at 100 px: phi = pi (or -pi), phi_d = pi/2.
            e[1].state.x = 400.0;
            e[1].state.y = e[0].state.y - 100.0;
            m.push(k, &e);
        }
        let f = &m.finish().followers[0];
        assert_relative_eq!(f.final_err_l, 0.0, epsilon = 1e-9);
        assert_relative_eq!(f.max_err_phi, FRAC_PI_2, epsilon = 1e-9);
        assert_eq!(f.settling_time_s, None);
    }

    #[test]
    fn leader_tracking_error_is_the_distance_to_the_reference() {
        let spec = two_robot_spec(3, Level::Kinematic);
        let mut m = Metrics::new(&spec);
        for k in 0..=3 {
            let mut e = entries(k, spec.dt, 0.0);
            e[0].state.x += 3.0;
            e[0].state.y += if k == 1 { 4.0 } else { 0.0 };
            m.push(k, &e);
        }
        let s = m.finish();
        assert_relative_eq!(s.leader.max_tracking_err, 5.0, epsilon = 1e-9);
        assert_relative_eq!(s.leader.final_tracking_err, 3.0, epsilon = 1e-9);
    }

    #[test]
    fn a_run_that_blew_up_reports_nan_not_a_finite_peak() {
        let spec = two_robot_spec(3, Level::Kinematic);
        let mut m = Metrics::new(&spec);
        for k in 0..=3 {
            let mut e = entries(k, spec.dt, 0.0);
            if k == 1 {
                e[1].state.x = f64::NAN;
            }
            m.push(k, &e);
        }
        let f = &m.finish().followers[0];
        assert!(f.peak_err_l.is_nan());
        assert_eq!(f.settling_time_s, Some(2.0 * spec.dt));
    }
}
