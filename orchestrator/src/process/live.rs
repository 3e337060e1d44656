//! Outside processes in a live multi-process run: taps that watch it and controllers that drive
//! some of its robots (`docs/protocol.md` is the protocol they follow).
//!
//! * **Taps.** `formation/states` is created with `--taps` extra subscriber, listener and node
//!   slots. Its publisher never waits for a subscriber (safe overflow, buffer 2), so a reader that
//!   falls behind only misses steps; it never slows the lockstep. The log service is never tapped:
//!   its publisher waits for delivery. With the doorbell the plant also notifies the states event,
//!   but only while more listeners are attached than agent processes (a tap is there).
//! * **External controllers.** `--external 1,2`: no agent process for those robots; the plant
//!   counts one more commands publisher for each, so step 0 waits until outsiders have connected.
//!   Outsiders cannot map the doorbell (it is an inherited descriptor), so such a run wakes with
//!   iceoryx2 events.
//! * **`ipc.json`** in the run folder says all an outsider needs: prefix, services, type names and
//!   layouts, wake mode, robots and parents, step deadline.

use crate::process::Wake;
use crate::run::{LiveError, ProcessError, RunError};
use crate::spec::RunSpec;
use agents::AgentConfig;
use ipc_types::agents_to_plant::Command;
use ipc_types::iox;
use ipc_types::plant_to_agents::{RobotState, StatesHeader};
use ipc_types::plant_to_orchestrator::{LogHeader, Stall};
use ipc_types::{LogEntry, services};
use serde_json::{Value, json};
use std::mem::{align_of, offset_of, size_of};
use std::path::Path;
use std::time::Duration;

/// Default number of tap slots on `formation/states`.
pub const DEFAULT_TAPS: usize = 2;

/// Default time the orchestrator waits for external controllers to connect [s].
pub const DEFAULT_EXTERNAL_TIMEOUT_S: f64 = 30.0;

/// Longest prefix `--iox-prefix` accepts (iceoryx2 file names hold the prefix and a service hash
/// within 255 bytes; node names and ids add more).
pub const MAX_PREFIX: usize = 48;

/// Options of a run that outside processes join (`formation run`).
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct LiveArgs {
    /// Reserve this many extra subscriber, listener and node slots on `formation/states` for
    /// outside readers (taps, e.g. `python/formation_tap.py`); they can attach at any time and
    /// never slow or stall the run.
    #[arg(long, default_value_t = DEFAULT_TAPS)]
    pub taps: usize,
    /// The run's iceoryx2 prefix, chosen in advance so that outside processes can find the run
    /// (letters, digits, `_` and `-`, at most 48 bytes; a trailing `_` is added if missing).
    /// Refused while a run with that prefix is live. Default: `fm_<pid>_<seq>_`, written to
    /// ipc.json in the run folder either way.
    #[arg(long, value_name = "NAME", value_parser = parse_prefix, conflicts_with = "in_process")]
    pub iox_prefix: Option<String>,
    /// Robots whose controller runs outside (`python/external_follower.py`, docs/protocol.md):
    /// no agent process is started for them and step 0 waits until an outside process has
    /// connected for each. Implies `--wake events`.
    #[arg(
        long,
        value_name = "ROBOT",
        value_delimiter = ',',
        conflicts_with = "in_process"
    )]
    pub external: Vec<u32>,
    /// How long to wait for the external controllers to connect [s].
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_EXTERNAL_TIMEOUT_S)]
    pub external_timeout: f64,
}

impl Default for LiveArgs {
    fn default() -> Self {
        Self {
            taps: DEFAULT_TAPS,
            iox_prefix: None,
            external: Vec::new(),
            external_timeout: DEFAULT_EXTERNAL_TIMEOUT_S,
        }
    }
}

impl LiveArgs {
    /// The connect timeout of external controllers.
    pub fn external_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.external_timeout.max(0.0))
    }

    /// How the run wakes its processes: events whenever a controller runs outside.
    pub fn wake(&self, asked: Wake) -> Wake {
        if self.external.is_empty() {
            asked
        } else {
            Wake::Events
        }
    }
}

/// Checks a prefix given with `--iox-prefix`: its characters, its length, and that it cannot be
/// taken for the automatic `fm_<pid>_<seq>_` of another run (whose files are removed once that
/// pid is dead). Adds a trailing `_` when missing, so that one prefix is never the start of
/// another run's (`a` of `ab`).
pub fn parse_prefix(s: &str) -> Result<String, String> {
    let mut p = s.to_string();
    if !p.ends_with('_') {
        p.push('_');
    }
    if s.is_empty() || p.len() > MAX_PREFIX {
        return Err(format!(
            "an iceoryx2 prefix has 1 to {} bytes, got {}",
            MAX_PREFIX - 1,
            s.len()
        ));
    }
    if let Some(c) = s
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(format!(
            "{c:?} is not allowed in an iceoryx2 prefix (letters, digits, `_` and `-` only)"
        ));
    }
    let mut parts = p.splitn(4, '_');
    if let (Some("fm"), Some(pid), Some(seq)) = (parts.next(), parts.next(), parts.next())
        && !pid.is_empty()
        && pid.chars().all(|c| c.is_ascii_digit())
        && !seq.is_empty()
        && seq.chars().all(|c| c.is_ascii_digit())
    {
        return Err(format!(
            "{s:?} has the form of an automatic prefix (fm_<pid>_<seq>_); choose another name"
        ));
    }
    Ok(p)
}

/// The controllers the orchestrator starts: every robot's but the external ones, which must be
/// robots of the scenario, each named once.
pub fn internal_agents(spec: &RunSpec, live: &LiveArgs) -> Result<Vec<AgentConfig>, RunError> {
    let n = spec.robots();
    for (i, r) in live.external.iter().enumerate() {
        if *r as usize >= n {
            let last = n.saturating_sub(1);
            return Err(ProcessError::from(LiveError::NoSuchRobot { robot: *r, last }).into());
        }
        if live.external[..i].contains(r) {
            return Err(ProcessError::from(LiveError::Twice { robot: *r }).into());
        }
        if let Some(step) = agents::schedule::fail_step(&spec.agents[*r as usize].events) {
            let e = LiveError::ExternalFails { robot: *r, step };
            return Err(ProcessError::from(e).into());
        }
    }
    Ok(spec
        .agents
        .iter()
        .filter(|a| !live.external.contains(&a.robot))
        .cloned()
        .collect())
}

/// Why step 0 has not begun, when external controllers are missing: `publishers` commands
/// publishers are connected out of `expected` (one per agent process and one per external
/// robot).
pub fn not_connected(live: &LiveArgs, publishers: usize, expected: usize) -> Option<ProcessError> {
    if live.external.is_empty() || publishers >= expected {
        return None;
    }
    Some(ProcessError::NotConnected {
        robots: live.external.clone(),
        within: live.external_timeout(),
        publishers,
        expected,
    })
}

/// Commands publishers connected: one per agent process and one per external controller.
pub fn commands_publishers(sv: &iox::Services) -> usize {
    use iceoryx2::prelude::PortFactory;
    sv.commands.dynamic_config().number_of_publishers()
}

fn field(name: &str, dtype: &str, offset: usize) -> Value {
    json!({ "name": name, "dtype": dtype, "offset": offset })
}

fn f8(name: &str, offset: usize) -> Value {
    field(name, "<f8", offset)
}

fn u8_(name: &str, offset: usize) -> Value {
    field(name, "<u8", offset)
}

fn u4(name: &str, offset: usize) -> Value {
    field(name, "<u4", offset)
}

fn layout<T>(type_name: &str, fields: &[Value]) -> Value {
    json!({
        "type_name": type_name,
        "size": size_of::<T>(),
        "align": align_of::<T>(),
        "fields": fields,
    })
}

/// The `#[repr(C)]` layouts of every payload, as iceoryx2 sees them (offsets measured on the
/// types themselves).
pub fn layouts() -> Value {
    let state = layout::<RobotState>(
        "formation::RobotState",
        &[
            f8("x", offset_of!(RobotState, x)),
            f8("y", offset_of!(RobotState, y)),
            f8("theta", offset_of!(RobotState, theta)),
            f8("v", offset_of!(RobotState, v)),
            f8("w", offset_of!(RobotState, w)),
            f8("a_v", offset_of!(RobotState, a_v)),
            f8("a_w", offset_of!(RobotState, a_w)),
        ],
    );
    let states_header = layout::<StatesHeader>(
        "formation::StatesHeader",
        &[
            u8_("step", offset_of!(StatesHeader, step)),
            u8_("robots", offset_of!(StatesHeader, robots)),
            u8_("last", offset_of!(StatesHeader, last)),
        ],
    );
    let command = layout::<Command>(
        "formation::Command",
        &[
            u8_("step", offset_of!(Command, step)),
            u4("robot", offset_of!(Command, robot)),
            u4("mode", offset_of!(Command, mode)),
            f8("v_d", offset_of!(Command, v_d)),
            f8("w_d", offset_of!(Command, w_d)),
            f8("r_v", offset_of!(Command, r_v)),
            f8("r_w", offset_of!(Command, r_w)),
            f8("tau_l", offset_of!(Command, tau_l)),
            f8("tau_a", offset_of!(Command, tau_a)),
            f8("m_hat", offset_of!(Command, m_hat)),
            f8("i_hat", offset_of!(Command, i_hat)),
            u8_("parent_age", offset_of!(Command, parent_age)),
            u8_("link_fate", offset_of!(Command, link_fate)),
        ],
    );
    let log_header = layout::<LogHeader>(
        "formation::LogHeader",
        &[
            u8_("step", offset_of!(LogHeader, step)),
            u8_("robots", offset_of!(LogHeader, robots)),
        ],
    );
    let log_entry = layout::<LogEntry>(
        "formation::LogEntry",
        &[
            json!({ "name": "state", "type_name": "formation::RobotState",
                    "offset": offset_of!(LogEntry, state) }),
            json!({ "name": "cmd", "type_name": "formation::Command",
                    "offset": offset_of!(LogEntry, cmd) }),
        ],
    );
    let stall = layout::<Stall>(
        "formation::Stall",
        &[
            u8_("step", offset_of!(Stall, step)),
            u8_("missing", offset_of!(Stall, missing)),
            json!({ "name": "robots", "dtype": "<u4", "count": 16,
                    "offset": offset_of!(Stall, robots) }),
        ],
    );
    json!({
        "RobotState": state,
        "StatesHeader": states_header,
        "Command": command,
        "LogHeader": log_header,
        "LogEntry": log_entry,
        "Stall": stall,
    })
}

/// What `ipc.json` describes besides the scenario.
#[derive(Debug, Clone)]
pub struct IpcInfo<'a> {
    /// The run's iceoryx2 prefix.
    pub prefix: &'a str,
    /// How the processes wake each other.
    pub wake: Wake,
    /// A step that takes longer is a hang.
    pub step_deadline: Duration,
    /// Agent processes the orchestrator starts.
    pub agent_processes: usize,
    /// The live options.
    pub live: &'a LiveArgs,
    /// The real-time factor the steps are paced at (`--realtime`), if any.
    pub realtime: Option<f64>,
    /// Where the live view is served (`--foxglove`: `ws://HOST:PORT`), if it is.
    pub foxglove: Option<&'a str>,
}

/// The content of `ipc.json`.
pub fn ipc_json(spec: &RunSpec, info: &IpcInfo<'_>) -> Value {
    let parents = spec.parents();
    let slots = spec.slots();
    let robots: Vec<Value> = (0..spec.robots())
        .map(|i| {
            let body = spec.plant.bodies.get(i);
            json!({
                "id": i,
                "parent": parents[i],
                "l_d": slots[i].map(|s| s.0),
                "phi_d": slots[i].map(|s| s.1),
                "mass": body.map(|b| b.mass),
                "inertia": body.map(|b| b.inertia),
                "external": info.live.external.contains(&(i as u32)),
            })
        })
        .collect();
    let wake = match info.wake {
        Wake::Futex => "futex",
        Wake::Events => "events",
    };
    json!({
        "format": "formation-ipc",
        "version": 1,
        "iceoryx2": "0.10.0",
        "prefix": info.prefix,
        "wake": wake,
        "scenario": spec.name,
        "level": match spec.plant.level { ipc_types::Level::Kinematic => "kinematic",
                                          ipc_types::Level::Dynamic => "dynamic" },
        "dt": spec.dt,
        "steps": spec.steps,
        "seed": spec.seed,
        "step_deadline_ms": info.step_deadline.as_millis() as u64,
        "realtime": info.realtime,
        "foxglove": info.foxglove,
        "taps": info.live.taps,
        "agent_processes": info.agent_processes,
        "external": info.live.external,
        "external_timeout_ms": info.live.external_timeout().as_millis() as u64,
        "robots": robots,
        "services": {
            "states": {
                "name": services::STATES,
                "pattern": "publish_subscribe",
                "payload": "[RobotState]",
                "user_header": "StatesHeader",
                "event": services::STATES,
                "writer": "plant",
                "subscriber_max_buffer_size": 2,
                "safe_overflow": true,
                "tap": true,
                "note": "one slice of all robots per step, index = robot id; the event is \
                         notified after every step (with the futex doorbell only while a tap \
                         listener is attached)"
            },
            "commands": {
                "name": services::COMMANDS,
                "pattern": "publish_subscribe",
                "payload": "[Command]",
                "user_header": null,
                "event": services::COMMANDS,
                "writers": "every agent process and every external controller",
                "reader": "plant",
                "tap": false,
                "note": "external controllers publish here; one publisher per external robot"
            },
            "log": {
                "name": services::LOG,
                "pattern": "publish_subscribe",
                "payload": "[LogEntry]",
                "user_header": "LogHeader",
                "writer": "plant",
                "reader": "orchestrator",
                "tap": false,
                "note": "never tap: its publisher waits for delivery (RetryUntilDelivered)"
            },
            "stall": {
                "name": services::STALL,
                "pattern": "publish_subscribe",
                "payload": "Stall",
                "user_header": null,
                "writer": "plant",
                "reader": "orchestrator",
                "tap": false
            }
        },
        "types": layouts(),
        "protocol": "docs/protocol.md"
    })
}

/// Writes `ipc.json` into the run folder (atomically: a reader never sees half of it).
pub fn write_ipc_json(out: &Path, spec: &RunSpec, info: &IpcInfo<'_>) -> Result<(), RunError> {
    let path = out.join("ipc.json");
    let tmp = out.join(".ipc.json.tmp");
    let text = serde_json::to_string_pretty(&ipc_json(spec, info)).expect("JSON always prints");
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| RunError::Io { path: p, source }
    };
    std::fs::write(&tmp, text).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))
}

#[cfg(test)]
mod tests {
    use super::{LiveArgs, layouts, parse_prefix};
    use crate::process::Wake;

    #[test]
    fn prefixes_are_checked_and_end_with_an_underscore() {
        assert_eq!(parse_prefix("mytap").as_deref(), Ok("mytap_"));
        assert_eq!(parse_prefix("my-run_7_").as_deref(), Ok("my-run_7_"));
        assert!(parse_prefix("").is_err());
        assert!(parse_prefix("a/b").is_err());
        assert!(parse_prefix("a b").is_err());
        assert!(parse_prefix(&"x".repeat(48)).is_err());
        assert!(parse_prefix(&"x".repeat(47)).is_ok());
        assert!(parse_prefix("fm_123_4_").is_err());
        assert!(parse_prefix("fm_123_4").is_err());
        assert!(parse_prefix("fm_live_4_").is_ok());
    }

    #[test]
    fn layouts_match_the_log_entry_fields() {
        let l = layouts();
        assert_eq!(l["RobotState"]["size"], 56);
        assert_eq!(l["StatesHeader"]["size"], 24);
        assert_eq!(l["Command"]["size"], 96);
        assert_eq!(l["LogEntry"]["size"], crate::record::log::ENTRY_BYTES);
        // The command's fields sit in the log entry at the state's size plus their offset.
        for f in l["Command"]["fields"].as_array().unwrap() {
            let name = f["name"].as_str().unwrap();
            let name = if name == "step" { "cmd_step" } else { name };
            let log = crate::record::log::ENTRY_FIELDS
                .iter()
                .find(|g| g.name == name)
                .unwrap();
            assert_eq!(f["offset"].as_u64().unwrap() as usize + 56, log.offset);
            assert_eq!(f["dtype"], log.dtype);
        }
    }

    #[test]
    fn an_external_controller_implies_events() {
        let mut l = LiveArgs::default();
        assert_eq!(l.wake(Wake::Futex), Wake::Futex);
        l.external = vec![1];
        assert_eq!(l.wake(Wake::Futex), Wake::Events);
    }
}
