//! The validated description of one run, as every later stage uses it.
//!
//! A [`RunSpec`] is what a scenario file resolves to after parsing, defaults, command-line
//! overrides and validation: the plant's configuration and one controller configuration per robot.
//! It is sent to the plant and agent processes as JSON on their standard input (floats printed
//! shortest-round-trip and parsed exactly, so every process holds bit-identical values).

use agents::{AgentConfig, Role};
use plant::PlantConfig;
use serde::{Deserialize, Serialize};

/// Everything needed to run a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Scenario name (the file stem for files).
    pub name: String,
    /// Integration and control step [s].
    pub dt: f64,
    /// Number of steps; the run covers `[0, steps * dt]`.
    pub steps: u64,
    /// Seed of every random draw of the run (link models).
    pub seed: u64,
    /// The plant's configuration.
    pub plant: PlantConfig,
    /// One controller per robot, index = robot id; robot 0 is the leader.
    pub agents: Vec<AgentConfig>,
    /// Metrics band: a follower is settled while |l - l_d| < `settle_l_frac` l_d ...
    pub settle_l_frac: f64,
    /// ... and |phi - phi_d| < `settle_phi` [rad].
    pub settle_phi: f64,
    /// Formation band, the one the formation should stay within (under link impairments too):
    /// |l - l_d| < `band_l_frac` l_d ...
    pub band_l_frac: f64,
    /// ... and |phi - phi_d| < `band_phi` [rad].
    pub band_phi: f64,
    /// The planned events of the run in step order (`[[events]]`, `--event`): what the log
    /// header, `summary.json` and the figures show. Each robot's own changes are in its
    /// [`AgentConfig::events`](agents::AgentConfig).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<EventInfo>,
}

/// One planned event of a run, as reports show it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventInfo {
    /// The step at whose start it takes effect.
    pub step: u64,
    /// Its time, `step * dt` [s].
    pub t: f64,
    /// The robot it changes (the follower whose link or slot it sets).
    pub robot: u32,
    /// What it sets, in the command line's syntax: `link=3 outage=true`.
    pub what: String,
}

impl RunSpec {
    /// Number of robots.
    pub fn robots(&self) -> usize {
        self.agents.len()
    }

    /// The parent of each robot (`None` for the leader).
    pub fn parents(&self) -> Vec<Option<u32>> {
        self.agents
            .iter()
            .map(|a| match a.role {
                Role::Leader { .. } => None,
                Role::Follower { parent, .. } => Some(parent),
            })
            .collect()
    }

    /// The slot `(l_d, phi_d)` of each robot (`None` for the leader).
    pub fn slots(&self) -> Vec<Option<(f64, f64)>> {
        self.agents
            .iter()
            .map(|a| match a.role {
                Role::Leader { .. } => None,
                Role::Follower { l_d, phi_d, .. } => Some((l_d, phi_d)),
            })
            .collect()
    }

    /// Simulated duration [s].
    pub fn duration(&self) -> f64 {
        self.steps as f64 * self.dt
    }
}
