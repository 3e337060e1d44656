//! The formation's tree as it changes during a run: each follower's parent, slot and whether its
//! controller has stopped, advanced step by step through the run's planned changes (slot,
//! re-parenting and failure events). The metrics, the figures, the exports and the Foxglove
//! scene all measure a follower against what this gives at the step, as its controller did.
//!
//! The changes come from a [`RunSpec`]'s schedules or from the log header, which lists them
//! ([`TreeChange`], docs/log-format.md). A re-parenting without a slot takes the follower's
//! separation and bearing to its new parent from the states of its step, exactly as the
//! controller does ([`separation_bearing`]); the log always records that step.

use crate::spec::RunSpec;
use agents::schedule::Change;
use agents::separation_bearing;
use ipc_types::plant_to_agents::RobotState;
use serde::{Deserialize, Serialize};

/// One planned change of a follower's parent, slot or controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TreeChange {
    /// The step at whose start it takes effect.
    pub step: u64,
    /// The follower it changes.
    pub robot: u32,
    /// What changes.
    #[serde(flatten)]
    pub what: TreeWhat,
}

/// What a [`TreeChange`] changes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "change", rename_all = "kebab-case")]
pub enum TreeWhat {
    /// A new slot: separation l_d [px] and bearing phi_d [rad].
    Slot {
        /// [px].
        l_d: f64,
        /// [rad].
        phi_d: f64,
    },
    /// A new parent, with its slot, or with `l_d`/`phi_d` absent for where the follower is at
    /// that step.
    Parent {
        /// The new parent's id.
        parent: u32,
        /// [px], absent: taken at the step.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        l_d: Option<f64>,
        /// [rad], absent: taken at the step.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        phi_d: Option<f64>,
    },
    /// The controller stops for good: from this step the robot's command is zero (mode 4).
    Fail,
}

/// The tree changes of `spec`'s schedules, in step order (within a step, in robot order and
/// then in each schedule's order, as the controllers apply them).
pub fn changes_of(spec: &RunSpec) -> Vec<TreeChange> {
    let mut out = Vec::new();
    for a in &spec.agents {
        for e in &a.events {
            let what = match e.change {
                Change::Slot { l_d, phi_d } => TreeWhat::Slot { l_d, phi_d },
                Change::Parent { parent, slot } => TreeWhat::Parent {
                    parent,
                    l_d: slot.map(|s| s.0),
                    phi_d: slot.map(|s| s.1),
                },
                Change::Fail => TreeWhat::Fail,
                _ => continue,
            };
            out.push(TreeChange {
                step: e.step,
                robot: a.robot,
                what,
            });
        }
    }
    out.sort_by_key(|c| c.step);
    out
}

/// Each robot's parent, slot and stop, at the step last advanced to.
#[derive(Debug, Clone)]
pub struct Tree {
    /// Robot i's parent (`None` for the leader).
    pub parent: Vec<Option<u32>>,
    /// Robot i's slot `(l_d [px], phi_d [rad])` (`None` for the leader).
    pub slot: Vec<Option<(f64, f64)>>,
    /// The step robot i's controller stopped at, if it has.
    pub stopped: Vec<Option<u64>>,
    changes: Vec<TreeChange>,
    next: usize,
    /// The step of the next change (`u64::MAX` when none is left).
    pub next_step: u64,
}

impl Tree {
    /// The tree at step 0, with `changes` (in step order) to come.
    pub fn new(
        parent: Vec<Option<u32>>,
        slot: Vec<Option<(f64, f64)>>,
        changes: Vec<TreeChange>,
    ) -> Self {
        let n = parent.len();
        let next_step = changes.first().map_or(u64::MAX, |c| c.step);
        Self {
            parent,
            slot,
            stopped: vec![None; n],
            changes,
            next: 0,
            next_step,
        }
    }

    /// The tree of `spec` at step 0.
    pub fn of_spec(spec: &RunSpec) -> Self {
        Self::new(spec.parents(), spec.slots(), changes_of(spec))
    }

    /// The tree of a log at step 0, from its header.
    pub fn of_header(h: &crate::record::log::LogHeader) -> Self {
        Self::new(h.parents.clone(), h.slots.clone(), h.changes.clone())
    }

    /// [`Tree::advance`] when a change is due at `rec`'s step, with its states.
    #[inline]
    pub fn at_record(&mut self, rec: &crate::record::log::StepRecord) {
        if rec.step >= self.next_step {
            self.advance(rec.step, |i| rec.entries[i].state);
        }
    }

    /// Applies the changes due at or before `step`, with `state(i)` robot i's state at `step`;
    /// returns the robots that changed (empty when none did). Call it with every step that has
    /// a change, in order (a log records them all).
    pub fn advance(&mut self, step: u64, state: impl Fn(usize) -> RobotState) -> Vec<u32> {
        let mut changed = Vec::new();
        while let Some(&c) = self.changes.get(self.next)
            && c.step <= step
        {
            let r = c.robot as usize;
            if r < self.parent.len() {
                self.apply(r, c, &state);
                changed.push(c.robot);
            }
            self.next += 1;
        }
        self.next_step = self.changes.get(self.next).map_or(u64::MAX, |c| c.step);
        changed
    }

    fn apply(&mut self, r: usize, c: TreeChange, state: &impl Fn(usize) -> RobotState) {
        match c.what {
            TreeWhat::Slot { l_d, phi_d } => self.slot[r] = Some((l_d, phi_d)),
            TreeWhat::Parent { parent, l_d, phi_d } => {
                let p = parent as usize;
                if p >= self.parent.len() {
                    return; // a corrupt header: the change is left out, nothing is indexed
                }
                self.parent[r] = Some(parent);
                self.slot[r] = Some(match l_d.zip(phi_d) {
                    Some(s) => s,
                    None => separation_bearing(&state(r), &state(p)),
                });
            }
            TreeWhat::Fail => self.stopped[r] = Some(c.step),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64) -> RobotState {
        RobotState {
            x,
            y,
            ..RobotState::default()
        }
    }

    #[test]
    fn changes_apply_at_their_step_and_a_new_parent_without_a_slot_takes_the_current_one() {
        let changes = vec![
            TreeChange {
                step: 5,
                robot: 2,
                what: TreeWhat::Fail,
            },
            TreeChange {
                step: 5,
                robot: 3,
                what: TreeWhat::Parent {
                    parent: 1,
                    l_d: None,
                    phi_d: None,
                },
            },
            TreeChange {
                step: 9,
                robot: 3,
                what: TreeWhat::Slot {
                    l_d: 7.0,
                    phi_d: 0.5,
                },
            },
        ];
        let slot = Some((60.0, std::f64::consts::PI));
        let mut t = Tree::new(
            vec![None, Some(0), Some(1), Some(2)],
            vec![None, slot, slot, slot],
            changes,
        );
        let states = [
            at(0.0, 0.0),
            at(-60.0, 0.0),
            at(-120.0, 0.0),
            at(-180.0, 0.0),
        ];
        assert!(t.advance(4, |i| states[i]).is_empty());
        assert_eq!(t.next_step, 5);
        assert_eq!(t.advance(5, |i| states[i]), [2, 3]);
        assert_eq!((t.stopped[2], t.parent[3]), (Some(5), Some(1)));
        let (l, phi) = t.slot[3].unwrap();
        assert!((l - 120.0).abs() < 1e-12 && (phi.abs() - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(t.advance(20, |i| states[i]), [3]);
        assert_eq!((t.slot[3], t.next_step), (Some((7.0, 0.5)), u64::MAX));
    }

    #[test]
    fn changes_read_back_from_json_as_the_header_writes_them() {
        let c = TreeChange {
            step: 3,
            robot: 4,
            what: TreeWhat::Parent {
                parent: 2,
                l_d: None,
                phi_d: None,
            },
        };
        let text = serde_json::to_string(&c).unwrap();
        assert_eq!(text, r#"{"step":3,"robot":4,"change":"parent","parent":2}"#);
        assert_eq!(serde_json::from_str::<TreeChange>(&text).unwrap(), c);
        let fail = r#"{"step":3,"robot":4,"change":"fail"}"#;
        assert_eq!(
            serde_json::from_str::<TreeChange>(fail).unwrap().what,
            TreeWhat::Fail
        );
    }
}
