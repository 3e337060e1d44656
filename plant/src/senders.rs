//! Who may command which robot, and when: the plant's check of every command it takes.
//!
//! Each robot has one controller for the whole run. A robot hosted by one of the run's own
//! processes (an agent process, or the bridge to another machine) may be commanded only by that
//! process; a robot driven from outside (`--external`) only by an outside process, and then by
//! the first outside publisher that commands it, for the rest of the run. A command must carry
//! the step it is taken for and come once per robot and step. Anything else is refused with a
//! message naming the sender, its robots, what it tried and the step; the plant then stops, so a
//! wrong command is never applied.
//!
//! Pure: the sender of a sample is given as its process id and publisher id (u128).

use ipc_types::agents_to_plant::Command;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// One of the run's own processes that publishes commands.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sender {
    /// Its process id.
    pub pid: u32,
    /// The robots it drives.
    pub robots: Vec<u32>,
    /// What it is, for messages (`agent of robot 4`, `bridge to host1 ...`).
    pub what: String,
}

/// The run's own command publishers: the second line the orchestrator writes on the plant's
/// standard input, once it has started them.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Senders {
    /// Every agent process and bridge of the run.
    pub own: Vec<Sender>,
}

/// Where a sample of commands came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    /// The process that sent it.
    pub pid: u32,
    /// Its publisher (iceoryx2's unique publisher id).
    pub publisher: u128,
}

/// Who drives a robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Owner {
    /// The own process of this index.
    Own(usize),
    /// An outside controller (`--external`), bound to the first publisher that commands it.
    Outside(Option<Origin>),
    /// Nobody: the run did not give this robot to anyone (never happens in a run the
    /// orchestrator set up).
    Nobody,
}

/// The plant's record of who may command which robot.
#[derive(Debug, Clone)]
pub struct Authority {
    owner: Vec<Owner>,
    own: Vec<Sender>,
    by_pid: HashMap<u32, usize>,
    external: Vec<u32>,
}

/// The sender as a message names it ([`Authority::sender`]).
#[derive(Debug, Clone, Copy)]
pub struct Who(WhoIs);

#[derive(Debug, Clone, Copy)]
enum WhoIs {
    Own(usize),
    Outside(Origin),
}

impl Authority {
    /// The authority of a run of `n` robots: `senders` drive their robots, `external` robots are
    /// driven from outside.
    pub fn new(n: usize, senders: &Senders, external: &[u32]) -> Self {
        let mut owner = vec![Owner::Nobody; n];
        for (i, s) in senders.own.iter().enumerate() {
            for &r in &s.robots {
                if let Some(o) = owner.get_mut(r as usize) {
                    *o = Owner::Own(i);
                }
            }
        }
        for &r in external {
            if let Some(o) = owner.get_mut(r as usize) {
                *o = Owner::Outside(None);
            }
        }
        Self {
            owner,
            by_pid: senders
                .own
                .iter()
                .enumerate()
                .map(|(i, s)| (s.pid, i))
                .collect(),
            own: senders.own.clone(),
            external: external.to_vec(),
        }
    }

    /// Who sent a message from `from`: looked up once per message, not per command in it.
    pub fn sender(&self, from: Origin) -> Who {
        Who(self
            .by_pid
            .get(&from.pid)
            .map_or(WhoIs::Outside(from), |&i| WhoIs::Own(i)))
    }

    /// Checks that `c`, sent by `who` ([`Authority::sender`]) while the plant collects step
    /// `k`, may be applied; `got[r] == k` marks a robot whose command of step k is already
    /// taken. On success, an outside robot is bound to its sender if it was not yet. The error
    /// is the whole message.
    pub fn check(&mut self, k: u64, who: Who, c: &Command, got: &[u64]) -> Result<(), String> {
        let r = c.robot as usize;
        let Who(who) = who;
        let allowed = match (self.owner.get(r), &who) {
            (Some(Owner::Own(i)), WhoIs::Own(j)) => i == j,
            (Some(Owner::Outside(None)), WhoIs::Outside(_)) => true,
            (Some(Owner::Outside(Some(b))), WhoIs::Outside(f)) => b.publisher == f.publisher,
            _ => false,
        };
        if !allowed {
            return Err(format!(
                "{} sent a command for robot {r} at step {k}; {}",
                self.describe(&who),
                self.robot_is(r)
            ));
        }
        if c.step != k {
            return Err(format!(
                "{} sent a command for robot {r} stamped step {} at step {k}; a command carries \
                 the step of the states it was computed from, and only step {k}'s are taken now",
                self.describe(&who),
                c.step
            ));
        }
        if got[r] == k {
            return Err(format!(
                "{} sent a second command for robot {r} at step {k}; one command per robot and \
                 step is taken",
                self.describe(&who)
            ));
        }
        if let (Owner::Outside(b @ None), WhoIs::Outside(f)) = (&mut self.owner[r], who) {
            *b = Some(f);
        }
        Ok(())
    }

    /// `the outside controller of robot(s) 1 (pid 4711)`, `agent of robot 2 (pid 4700)`.
    fn describe(&self, who: &WhoIs) -> String {
        match *who {
            WhoIs::Own(i) => format!("{} (pid {})", self.own[i].what, self.own[i].pid),
            WhoIs::Outside(f) => {
                let mine: Vec<String> = self
                    .owner
                    .iter()
                    .enumerate()
                    .filter(
                        |(_, o)| matches!(o, Owner::Outside(Some(b)) if b.publisher == f.publisher),
                    )
                    .map(|(r, _)| r.to_string())
                    .collect();
                if mine.is_empty() {
                    format!("an outside controller (pid {})", f.pid)
                } else {
                    format!(
                        "the outside controller of robot(s) {} (pid {})",
                        mine.join(", "),
                        f.pid
                    )
                }
            }
        }
    }

    /// Who robot `r` belongs to, for a message about a command that was not its controller's.
    fn robot_is(&self, r: usize) -> String {
        let outside = if self.external.is_empty() {
            "outside controllers may command no robot of this run".to_string()
        } else {
            let ids: Vec<String> = self.external.iter().map(ToString::to_string).collect();
            format!(
                "outside controllers may command only robot(s) {} (--external)",
                ids.join(", ")
            )
        };
        match self.owner.get(r) {
            None => format!(
                "the run has robots 0 to {}",
                self.owner.len().saturating_sub(1)
            ),
            Some(Owner::Own(i)) => format!(
                "robot {r} is driven by {} (pid {}); {outside}",
                self.own[*i].what, self.own[*i].pid
            ),
            Some(Owner::Outside(Some(b))) => format!(
                "robot {r} is driven by another outside controller (pid {})",
                b.pid
            ),
            Some(Owner::Outside(None)) => {
                format!("robot {r} is driven from outside, not by the run's own processes")
            }
            Some(Owner::Nobody) => format!("robot {r} has no controller in this run"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Authority, Origin, Sender, Senders};
    use ipc_types::agents_to_plant::Command;

    fn run() -> Authority {
        let senders = Senders {
            own: vec![Sender {
                pid: 100,
                robots: vec![0, 2],
                what: "agent of robots 0..=2".into(),
            }],
        };
        Authority::new(4, &senders, &[1, 3])
    }

    const AGENT: Origin = Origin {
        pid: 100,
        publisher: 1,
    };
    const OUT_A: Origin = Origin {
        pid: 200,
        publisher: 2,
    };
    const OUT_B: Origin = Origin {
        pid: 300,
        publisher: 3,
    };

    fn cmd(step: u64, robot: u32) -> Command {
        Command::idle(step, robot)
    }

    #[test]
    fn each_sender_may_command_only_its_own_robots_at_the_current_step_once() {
        let mut a = run();
        let got = vec![u64::MAX; 4];
        assert!(a.check(5, a.sender(AGENT), &cmd(5, 0), &got).is_ok());
        assert!(a.check(5, a.sender(AGENT), &cmd(5, 2), &got).is_ok());
        let e = a.check(5, a.sender(AGENT), &cmd(5, 1), &got).unwrap_err();
        assert!(
            e.contains("agent of robots 0..=2 (pid 100) sent a command for robot 1 at step 5"),
            "{e}"
        );
        // The outside controller of robot 1 binds it, then may not take the leader or 3's robot.
        assert!(a.check(5, a.sender(OUT_A), &cmd(5, 1), &got).is_ok());
        let e = a.check(5, a.sender(OUT_A), &cmd(5, 0), &got).unwrap_err();
        assert!(
            e.starts_with("the outside controller of robot(s) 1 (pid 200) sent a command for robot 0 at step 5; robot 0 is driven by agent of robots 0..=2 (pid 100); outside controllers may command only robot(s) 1, 3"),
            "{e}"
        );
        let e = a.check(5, a.sender(OUT_B), &cmd(5, 1), &got).unwrap_err();
        assert!(
            e.contains("robot 1 is driven by another outside controller (pid 200)"),
            "{e}"
        );
        let e = a.check(5, a.sender(OUT_A), &cmd(9, 4), &got).unwrap_err();
        assert!(e.contains("the run has robots 0 to 3"), "{e}");
        // Another step, early or late, and a second command of the same step.
        let e = a.check(5, a.sender(OUT_A), &cmd(6, 1), &got).unwrap_err();
        assert!(e.contains("robot 1 stamped step 6 at step 5"), "{e}");
        let e = a.check(5, a.sender(AGENT), &cmd(4, 0), &got).unwrap_err();
        assert!(e.contains("stamped step 4 at step 5"), "{e}");
        let mut got = got;
        got[1] = 5;
        let e = a.check(5, a.sender(OUT_A), &cmd(5, 1), &got).unwrap_err();
        assert!(e.contains("a second command for robot 1 at step 5"), "{e}");
        // Robot 3 is still free for a second outside controller.
        assert!(a.check(5, a.sender(OUT_B), &cmd(5, 3), &got).is_ok());
    }
}
