//! The formation's tree during a run, for the events that change it: re-parenting
//! (`robot = R, parent = P`) and failures (`fail = R`, with `orphans`). The events are checked
//! in step order against the tree as the earlier ones left it: no cycle, no parent that has
//! failed, no event for a robot after its failure, no failure of the leader.

use serde::{Deserialize, Serialize};

/// What the followers of a failed robot do (`orphans`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Orphans {
    /// They take the failed robot's parent as theirs, holding the separation and bearing they
    /// have at the failure's step.
    #[default]
    Grandparent,
    /// They keep following the stopped robot.
    Stay,
}

impl Orphans {
    /// `"grandparent"` or `"stay"`.
    pub(super) fn parse(s: &str) -> Result<Self, String> {
        match s {
            "grandparent" => Ok(Self::Grandparent),
            "stay" => Ok(Self::Stay),
            other => Err(format!(
                "{other:?} is not a policy for the failed robot's followers; allowed: \
                 \"grandparent\" (the default: they follow its parent from where they are), \
                 \"stay\" (they keep following the stopped robot)"
            )),
        }
    }
}

/// Each robot's parent and failure step as the events so far have left them.
#[derive(Debug, Clone)]
pub(super) struct Tree {
    parent: Vec<Option<usize>>,
    failed: Vec<Option<u64>>,
}

impl Tree {
    /// The tree at step 0: `parents[i]` is robot i's parent (`None` for the leader).
    pub(super) fn new(parents: Vec<Option<usize>>) -> Self {
        let failed = vec![None; parents.len()];
        Self {
            parent: parents,
            failed,
        }
    }

    /// An error when robot `r` has failed at or before `step`.
    pub(super) fn alive(&self, r: usize, step: u64) -> Result<(), String> {
        match self.failed[r] {
            Some(f) if f <= step => Err(format!(
                "robot {r} has failed at step {f} (a `fail` event), so no later event can \
                 change it"
            )),
            _ => Ok(()),
        }
    }

    /// Robot `r` follows `p` from `step` on.
    pub(super) fn reparent(&mut self, r: usize, p: i64, step: u64) -> Result<usize, String> {
        let n = self.parent.len();
        let p = usize::try_from(p)
            .ok()
            .filter(|&p| p < n)
            .ok_or_else(|| format!("robot {p} does not exist; the robots are 0 ..= {}", n - 1))?;
        if p == r {
            return Err(format!("robot {r} cannot follow itself"));
        }
        self.alive(p, step)
            .map_err(|e| format!("the new parent: {e}"))?;
        let mut up = Some(p);
        while let Some(a) = up {
            if a == r {
                return Err(format!(
                    "robot {p} follows robot {r} (through the tree at step {step}), so robot {r} \
                     following robot {p} would make a cycle"
                ));
            }
            up = self.parent[a];
        }
        self.parent[r] = Some(p);
        Ok(p)
    }

    /// Robot `r` fails at `step`; returns the followers it leaves and their new parent (with
    /// [`Orphans::Grandparent`]; none with [`Orphans::Stay`]).
    pub(super) fn fail(
        &mut self,
        r: usize,
        step: u64,
        orphans: Orphans,
    ) -> Result<(Vec<usize>, usize), String> {
        let Some(gp) = self.parent[r] else {
            return Err(format!(
                "robot {r} is the leader, and a run has no rule for who would lead after it; a \
                 follower may fail (1 ..= {})",
                self.parent.len() - 1
            ));
        };
        self.failed[r] = Some(step);
        if orphans == Orphans::Stay {
            return Ok((Vec::new(), gp));
        }
        let children: Vec<usize> = (0..self.parent.len())
            .filter(|&c| self.parent[c] == Some(r) && self.alive(c, step).is_ok())
            .collect();
        for &c in &children {
            self.parent[c] = Some(gp);
        }
        Ok((children, gp))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 0 <- 1 <- 2 <- 3, and 4 following 1.
    fn tree() -> Tree {
        Tree::new(vec![None, Some(0), Some(1), Some(2), Some(1)])
    }

    #[test]
    fn a_failure_hands_its_followers_to_its_parent_or_leaves_them() {
        let mut t = tree();
        assert_eq!(t.fail(1, 10, Orphans::Grandparent), Ok((vec![2, 4], 0)));
        assert_eq!(t.parent[2], Some(0));
        assert!(t.alive(1, 9).is_ok());
        assert!(t.alive(1, 10).unwrap_err().contains("failed at step 10"));
        let mut t = tree();
        assert_eq!(t.fail(2, 5, Orphans::Stay), Ok((vec![], 1)));
        assert_eq!(t.parent[3], Some(2));
        assert!(t.fail(0, 5, Orphans::Stay).unwrap_err().contains("leader"));
    }

    #[test]
    fn a_new_parent_must_exist_be_alive_and_make_no_cycle() {
        let mut t = tree();
        assert!(t.reparent(1, 3, 0).unwrap_err().contains("cycle"));
        assert!(t.reparent(2, 2, 0).unwrap_err().contains("itself"));
        assert!(t.reparent(2, 9, 0).unwrap_err().contains("does not exist"));
        assert!(t.reparent(2, -1, 0).unwrap_err().contains("does not exist"));
        t.fail(4, 3, Orphans::Stay).unwrap();
        assert!(t.reparent(3, 4, 3).unwrap_err().contains("new parent"));
        assert_eq!(t.reparent(3, 1, 3), Ok(1));
        assert_eq!(t.parent[3], Some(1));
    }
}
