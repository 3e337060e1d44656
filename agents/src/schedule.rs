//! A robot's planned changes during a run, as plain data: each [`AgentEvent`] takes effect at
//! the start of its step, before that step's command is computed, and holds until a later one.
//!
//! The orchestrator compiles a scenario's `[[events]]` into one sorted schedule per robot and
//! hands it to the controller in its [`AgentConfig`](crate::AgentConfig), so the in-process run
//! and every agent process apply the same change at the same step without any message between
//! processes. Checking for a change costs one compare per step against the next event's step.

use crate::link::{LinkModel, LinkReceiver, Stale};
use serde::{Deserialize, Serialize};

/// What changes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Change {
    /// The link from the parent gets a new model (every field, already resolved). Messages in
    /// flight keep the delivery step they were given; in-order delivery still holds across the
    /// change.
    Link(LinkModel),
    /// `true`: every message sent from this step on is dropped, until an `Outage(false)`.
    Outage(bool),
    /// A new policy for a parent state that is not fresh.
    Stale(Stale),
    /// A new slot: separation l_d [px] and bearing phi_d [rad].
    Slot {
        /// Desired separation [px].
        l_d: f64,
        /// Desired bearing [rad].
        phi_d: f64,
    },
    /// A new parent (re-parenting): the follower reads robot `parent`'s state from this step
    /// on, over the same link, whose messages still in flight from the old parent are dropped.
    /// With `slot = None` the new slot is where the follower is at this step:
    /// `(l_d, phi_d) = `[`separation_bearing`](crate::follower::separation_bearing)`(own,
    /// parent)` from the states of this step.
    Parent {
        /// The new parent's robot index.
        parent: u32,
        /// The new slot `(l_d [px], phi_d [rad])`, or `None` for the current one.
        slot: Option<(f64, f64)>,
    },
    /// The controller stops for good (a planned failure): from this step on the robot's command
    /// is [`Command::stopped`](ipc_types::agents_to_plant::Command::stopped), zero velocities
    /// and torques, and a multi-process run sends nothing for it.
    Fail,
}

/// One change of one robot's controller at step `step`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AgentEvent {
    /// The step at whose start the change takes effect.
    pub step: u64,
    /// What changes.
    pub change: Change,
}

/// True when some event of `events` touches the link (its model or an outage): the follower
/// then needs a link receiver even if its link starts ideal.
pub fn touches_link(events: &[AgentEvent]) -> bool {
    events
        .iter()
        .any(|e| matches!(e.change, Change::Link(_) | Change::Outage(_)))
}

/// Slots of the receive ring for `initial` and every link model of `events`: the largest any
/// phase of the run needs.
pub fn ring_slots(initial: &LinkModel, events: &[AgentEvent]) -> u64 {
    events
        .iter()
        .filter_map(|e| match &e.change {
            Change::Link(m) => Some(LinkReceiver::ring_slots(m)),
            _ => None,
        })
        .fold(LinkReceiver::ring_slots(initial), u64::max)
}

/// The step at which `events` stop the controller (a [`Change::Fail`]), if any.
pub fn fail_step(events: &[AgentEvent]) -> Option<u64> {
    events
        .iter()
        .filter(|e| matches!(e.change, Change::Fail))
        .map(|e| e.step)
        .min()
}

/// Each controller's planned failure step ([`fail_step`]), `u64::MAX` for none, in order.
pub fn fail_steps<'a>(robots: impl IntoIterator<Item = &'a crate::AgentConfig>) -> Vec<u64> {
    robots
        .into_iter()
        .map(|a| fail_step(&a.events).unwrap_or(u64::MAX))
        .collect()
}

/// A schedule being played: the events of one robot in step order and the next one's step.
#[derive(Debug, Clone, Default)]
pub struct Cursor {
    events: Box<[AgentEvent]>,
    next: usize,
    /// Step of `events[next]`, `u64::MAX` when none is left.
    pub next_step: u64,
}

impl Cursor {
    /// A cursor at the start of `events` (sorted by step; a stable sort keeps their order
    /// within a step).
    pub fn new(events: &[AgentEvent]) -> Self {
        let mut events: Box<[AgentEvent]> = events.into();
        events.sort_by_key(|e| e.step);
        let next_step = events.first().map_or(u64::MAX, |e| e.step);
        Self {
            events,
            next: 0,
            next_step,
        }
    }

    /// The changes due at step `k` (every one at or before `k` not yet taken), advancing past
    /// them.
    pub fn take(&mut self, k: u64) -> &[AgentEvent] {
        let start = self.next;
        while self.next < self.events.len() && self.events[self.next].step <= k {
            self.next += 1;
        }
        self.next_step = self.events.get(self.next).map_or(u64::MAX, |e| e.step);
        &self.events[start..self.next]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cursor_yields_each_event_once_at_its_step_in_order() {
        let ev = |step, on| AgentEvent {
            step,
            change: Change::Outage(on),
        };
        let mut c = Cursor::new(&[ev(30, false), ev(10, true), ev(10, false)]);
        assert_eq!(c.next_step, 10);
        assert!(c.take(9).is_empty());
        assert_eq!(c.take(10), &[ev(10, true), ev(10, false)]);
        assert_eq!(c.next_step, 30);
        assert_eq!(c.take(30), &[ev(30, false)]);
        assert_eq!(c.next_step, u64::MAX);
        assert!(c.take(u64::MAX - 1).is_empty());
        assert_eq!(Cursor::new(&[]).next_step, u64::MAX);
    }

    #[test]
    fn the_ring_fits_the_longest_delay_of_any_phase() {
        let m = |delay| LinkModel {
            delay,
            max_delay: delay,
            ..LinkModel::default()
        };
        let events = [
            AgentEvent {
                step: 5,
                change: Change::Link(m(40)),
            },
            AgentEvent {
                step: 9,
                change: Change::Outage(true),
            },
        ];
        assert_eq!(ring_slots(&m(3), &events), 41);
        assert_eq!(ring_slots(&m(3), &events[1..]), 4);
        assert!(touches_link(&events[1..]));
        let slot = AgentEvent {
            step: 1,
            change: Change::Slot {
                l_d: 1.0,
                phi_d: 0.0,
            },
        };
        assert!(!touches_link(&[slot]));
    }
}
