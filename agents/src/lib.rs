//! The controllers of a leader-follower formation, as plain library code.
//!
//! * [`reference`]: reference paths (line, circle, figure-eight, polyline);
//! * [`leader`]: the Kanayama tracking law (control-laws.md section 4);
//! * [`follower`]: the l-phi follower laws: `paper`, `corrected` and `unified` (sections 5-8);
//! * [`torque`]: the adaptive velocity-tracking torque law, MRAC with projection (section 10);
//! * [`agent`]: one robot's whole controller, [`Agent::command`] per step;
//! * [`schedule`]: the changes planned during a run (link, slot, parent, failure), applied at
//!   their step; [`plan`]: the leader's reference with its path changes.
//!
//! Nothing here reads a clock, a file or a global random number generator; the agent process
//! (`src/main.rs`) only moves data between iceoryx2 and [`Agent`].

pub mod agent;
pub mod follower;
pub mod leader;
pub mod link;
pub mod plan;
#[cfg(feature = "process")]
pub mod process;
pub mod reference;
pub mod schedule;
pub mod torque;

pub use agent::{Agent, AgentConfig, AgentError, Role, Saturation};
pub use follower::{Scheme, Slot, separation_bearing};

pub use ipc_types::wrap;
