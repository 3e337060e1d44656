//! Planned failures: robots whose controllers stop at a chosen step (a `fail` event). From that
//! step on the plant applies [`Command::stopped`] to the robot itself (zero velocities, rates and
//! torques) and waits for no command of it. At the kinematic level the robot stops at once; at
//! the dynamic level its wheels get no torque and, the model having no friction, it rolls on at
//! the velocities it had.

use ipc_types::agents_to_plant::Command;

/// The failures of a run, played step by step.
#[derive(Debug, Clone, Default)]
pub struct Failures {
    /// `(step, robot)` in step order.
    planned: Vec<(u64, u32)>,
    /// How many of `planned` have happened.
    happened: usize,
    /// The robots stopped so far.
    stopped: Vec<u32>,
}

impl Failures {
    /// The failures `(robot, step)` of a run, in any order.
    pub fn new(list: &[(u32, u64)]) -> Self {
        let mut planned: Vec<(u64, u32)> = list.iter().map(|&(r, k)| (k, r)).collect();
        planned.sort_unstable();
        Self {
            stopped: Vec::with_capacity(planned.len()),
            planned,
            happened: 0,
        }
    }

    /// The robots whose controllers have stopped by step `k` (`k` never goes back).
    #[inline]
    pub fn at(&mut self, k: u64) -> &[u32] {
        while let Some(&(step, robot)) = self.planned.get(self.happened)
            && step <= k
        {
            self.stopped.push(robot);
            self.happened += 1;
        }
        &self.stopped
    }

    /// Fills `cmds[r]` with step `k`'s stopped command and marks `got[r] = k` for every robot
    /// stopped by step `k`; returns how many there are.
    #[inline]
    pub fn fill(&mut self, k: u64, cmds: &mut [Command], got: &mut [u64]) -> usize {
        let stopped = self.at(k);
        for &r in stopped {
            cmds[r as usize] = Command::stopped(k, r);
            got[r as usize] = k;
        }
        stopped.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_robot_is_stopped_from_its_step_on() {
        let mut f = Failures::new(&[(2, 5), (1, 3)]);
        let mut cmds = vec![Command::default(); 3];
        let mut got = vec![u64::MAX; 3];
        assert_eq!(f.fill(2, &mut cmds, &mut got), 0);
        assert_eq!(got, [u64::MAX; 3]);
        assert_eq!(f.fill(3, &mut cmds, &mut got), 1);
        assert_eq!((cmds[1], got[1]), (Command::stopped(3, 1), 3));
        assert_eq!(f.at(4), &[1]);
        assert_eq!(f.fill(9, &mut cmds, &mut got), 2);
        assert_eq!(cmds[2], Command::stopped(9, 2));
        assert_eq!(got, [u64::MAX, 9, 9]);
    }
}
