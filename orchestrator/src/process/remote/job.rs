//! The jobs of a run on other machines: the one an orchestrator hands its bridge process
//! ([`BridgeJob`]), and the one that bridge sends a `formation host` ([`HostJob`]), with the
//! host's check of it.
//!
//! A job names only data: the robots' controller configurations (the project's own
//! [`agents::AgentConfig`], exactly as the local agent processes get them) and the run's shape.
//! There is no command, path or file name in it, so a host can only ever run the project's own
//! controller code on it.

use agents::{Agent, AgentConfig, Role};
use serde::{Deserialize, Serialize};

/// Version of the bridge-host protocol; a host refuses any other. 3: hosts run planned failures
/// and re-parenting (a host of version 2 would wait for a failed robot's command).
pub const PROTOCOL: u32 = 3;

/// Most robots a run may have, and a host may run.
pub const MAX_ROBOTS: usize = 1_000_000;

/// Longest run id (it is part of zenoh key expressions).
pub const MAX_RUN_ID: usize = 96;

/// What a host runs for one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostJob {
    /// [`PROTOCOL`].
    pub protocol: u32,
    /// The run's id: letters, digits, `_` and `-` (the run's iceoryx2 prefix and the host name).
    pub run: String,
    /// The host's name in the run (`host1`, ...), for its messages.
    pub host: String,
    /// Robots in the whole run.
    pub n_robots: usize,
    /// The controllers of the robots placed on the host, ascending by robot id.
    pub robots: Vec<AgentConfig>,
    /// The robots whose states the host receives every step: its own and every parent they have
    /// over the run ([`needs`]).
    pub needs: Vec<u32>,
    /// A step that takes longer is a hang [ms]; the host gives up after much longer silence.
    pub step_deadline_ms: u64,
}

/// Why a host refuses a job.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum JobError {
    /// Another protocol version.
    #[error(
        "protocol {got}, this host speaks {PROTOCOL}: run the same formation version on both machines"
    )]
    Protocol {
        /// What the job says.
        got: u32,
    },
    /// A run id that cannot be part of a key expression.
    #[error("run id {0:?}: 1 to {MAX_RUN_ID} letters, digits, `_` or `-`")]
    RunId(String),
    /// No robot, too many, or ids out of range, repeated or unsorted.
    #[error("robots: {0}")]
    Robots(String),
    /// A controller configuration the agents code refuses.
    #[error(transparent)]
    Agent(#[from] agents::AgentError),
}

/// The parent of a robot's controller, if it is a follower.
pub fn parent_of(a: &AgentConfig) -> Option<u32> {
    match a.role {
        Role::Leader { .. } => None,
        Role::Follower { parent, .. } => Some(parent),
    }
}

/// Every parent a robot's controller reads over the run: its first and those its events give it
/// (re-parenting, and the orphans' new parents after a failure).
pub fn parents_of(a: &AgentConfig) -> impl Iterator<Item = u32> + '_ {
    parent_of(a)
        .into_iter()
        .chain(a.events.iter().filter_map(|e| match e.change {
            agents::schedule::Change::Parent { parent, .. } => Some(parent),
            _ => None,
        }))
}

/// The robots whose states `robots` read at some step: themselves and every parent they have
/// over the run ([`parents_of`]), ascending. The tree's changes are planned, so the set is
/// known before step 0 and the host is sent the same robots' states every step.
pub fn needs(robots: &[AgentConfig]) -> Vec<u32> {
    let mut v: Vec<u32> = robots
        .iter()
        .flat_map(|a| std::iter::once(a.robot).chain(parents_of(a)))
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

impl HostJob {
    /// Checks the job and builds its controllers.
    pub fn validate(&self) -> Result<Vec<Agent>, JobError> {
        if self.protocol != PROTOCOL {
            return Err(JobError::Protocol { got: self.protocol });
        }
        let id_ok = |s: &str| {
            !s.is_empty()
                && s.len() <= MAX_RUN_ID
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        };
        if !id_ok(&self.run) || !id_ok(&self.host) {
            return Err(JobError::RunId(format!("{}/{}", self.run, self.host)));
        }
        let bad = |m: String| Err(JobError::Robots(m));
        if self.robots.is_empty() || self.n_robots > MAX_ROBOTS {
            return bad(format!(
                "{} placed of {} (1 or more placed, at most {MAX_ROBOTS} in a run)",
                self.robots.len(),
                self.n_robots
            ));
        }
        for (i, a) in self.robots.iter().enumerate() {
            if a.robot as usize >= self.n_robots
                || parents_of(a).any(|p| p as usize >= self.n_robots || p == a.robot)
            {
                return bad(format!(
                    "robot {} or its parent is not in 0..{}",
                    a.robot, self.n_robots
                ));
            }
            if i > 0 && self.robots[i - 1].robot >= a.robot {
                return bad("robot ids must ascend without repeats".into());
            }
        }
        if self.needs != needs(&self.robots) {
            return bad("the states asked for are not the robots' own and their parents'".into());
        }
        Ok(self
            .robots
            .iter()
            .map(Agent::new)
            .collect::<Result<Vec<_>, _>>()?)
    }
}

/// What the orchestrator hands a bridge on its standard input.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BridgeJob {
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// The host's zenoh endpoint.
    pub endpoint: String,
    /// What the host is to run.
    pub host: HostJob,
    /// The shared secret, hex (a pipe from the orchestrator is private to the two processes).
    pub secret: String,
    /// Poll for the next states this long before blocking [us].
    pub spin_us: u64,
}

#[cfg(test)]
mod tests {
    use super::{HostJob, JobError, PROTOCOL, needs};
    use crate::scenario::{Overrides, resolve};

    fn job() -> HostJob {
        let spec = resolve("paper-line", &Overrides::default()).unwrap().spec;
        let robots = spec.agents[1..].to_vec();
        HostJob {
            protocol: PROTOCOL,
            run: "fm_1_0_".into(),
            host: "host1".into(),
            n_robots: 3,
            needs: needs(&robots),
            robots,
            step_deadline_ms: 1000,
        }
    }

    #[test]
    fn a_job_of_the_scenario_s_followers_is_accepted() {
        let j = job();
        assert_eq!(j.needs, vec![0, 1, 2]);
        assert_eq!(j.validate().unwrap().len(), 2);
    }

    #[test]
    fn a_host_is_sent_every_parent_its_robots_have_over_the_run() {
        use agents::schedule::{AgentEvent, Change};
        let mut j = job();
        // Robot 2 (of parent 0 in paper-line), placed alone, re-parents to robot 1 at step 10:
        // the host needs its own state, its first parent's and its second's.
        j.robots = vec![j.robots[1].clone()];
        j.robots[0].events = vec![AgentEvent {
            step: 10,
            change: Change::Parent {
                parent: 1,
                slot: None,
            },
        }];
        assert_eq!(needs(&j.robots), vec![0, 1, 2]);
        j.needs = needs(&j.robots);
        assert!(j.validate().is_ok());
        j.robots[0].events[0].change = Change::Parent {
            parent: 7,
            slot: None,
        };
        j.needs = needs(&j.robots);
        assert!(matches!(j.validate(), Err(JobError::Robots(_))));
    }

    #[test]
    fn jobs_with_bad_robots_or_ids_are_refused() {
        let mut j = job();
        j.protocol = 9;
        assert!(matches!(j.validate(), Err(JobError::Protocol { got: 9 })));
        let mut j = job();
        j.run = "a/b".into();
        assert!(matches!(j.validate(), Err(JobError::RunId(_))));
        let mut j = job();
        j.n_robots = 2;
        assert!(matches!(j.validate(), Err(JobError::Robots(_))));
        let mut j = job();
        j.robots.reverse();
        j.needs = needs(&j.robots);
        assert!(matches!(j.validate(), Err(JobError::Robots(_))));
        let mut j = job();
        j.needs = vec![1, 2];
        assert!(matches!(j.validate(), Err(JobError::Robots(_))));
        let mut j = job();
        j.robots.clear();
        assert!(matches!(j.validate(), Err(JobError::Robots(_))));
    }

    #[test]
    fn unknown_fields_are_refused() {
        let mut v = serde_json::to_value(job()).unwrap();
        v["command"] = "rm -rf /".into();
        assert!(serde_json::from_value::<HostJob>(v).is_err());
    }
}
