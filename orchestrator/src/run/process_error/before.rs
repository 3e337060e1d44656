//! Failures found before anything of a multi-process run starts: the binaries, the hosts of
//! `--hosts`, and the live options (`--iox-prefix`, `--external`).

use std::path::PathBuf;

/// The plant or agent binary (or `formation` itself, standing in) cannot be found.
#[derive(Debug, thiserror::Error)]
pub enum BinaryError {
    /// The running program's own path is unknown.
    #[error("cannot locate the formation binary: {0}")]
    SelfPath(#[source] std::io::Error),
    /// `plant` or `agent` is not beside `formation`, and nothing may stand in for it.
    #[error(
        "{} not found; build the workspace (`cargo build --release`) so plant and agent sit \
         next to formation",
        path.display()
    )]
    Missing {
        /// Where it was looked for.
        path: PathBuf,
    },
}

/// A host of `--hosts` that the pre-flight check found unusable.
#[derive(Debug, thiserror::Error)]
#[error("{}; nothing was started", match problem {
    HostProblem::Unreachable(r) => format!("cannot reach {host} ({endpoint}): {r}"),
    HostProblem::Handshake(r) => format!("host {host} ({endpoint}): {r}"),
    HostProblem::Close(r) => format!("close the session with {host} ({endpoint}): {r}"),
})]
pub struct HostError {
    /// The host's name in `--hosts`.
    pub host: String,
    /// Its zenoh endpoint (`tcp/10.0.0.2:7447`).
    pub endpoint: String,
    /// What went wrong.
    pub problem: HostProblem,
}

/// What went wrong with a host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HostProblem {
    /// No zenoh session could be opened: zenoh's reason.
    Unreachable(String),
    /// The host answered but speaks another protocol, refused the secret or is busy: the
    /// handshake's account, its causes joined by `: `.
    Handshake(String),
    /// The session could not be closed: zenoh's reason.
    Close(String),
}

/// Bad `--iox-prefix` or `--external` use, found before
/// anything started.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The iceoryx2 configuration for the prefix could not be built.
    #[error(transparent)]
    Config(#[from] ipc_types::iox::IpcError),
    /// The nodes under the prefix could not be listed: iceoryx2's account.
    #[error("list the nodes of prefix {prefix:?}: {detail}")]
    ListNodes {
        /// The prefix.
        prefix: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A run with this prefix is live.
    #[error(
        "a run with iceoryx2 prefix {prefix:?} is live (nodes: {}); stop it or choose another \
         --iox-prefix",
        nodes.join(", ")
    )]
    PrefixLive {
        /// The prefix.
        prefix: String,
        /// Its live nodes, `name (id)`.
        nodes: Vec<String>,
    },
    /// `--external` names a robot the scenario does not have.
    #[error("--external {robot}: the scenario has robots 0 to {last}")]
    NoSuchRobot {
        /// The robot named.
        robot: u32,
        /// The scenario's last robot.
        last: usize,
    },
    /// `--external` names a robot twice.
    #[error("--external names robot {robot} twice")]
    Twice {
        /// The robot.
        robot: u32,
    },
    /// `--external` names a robot with a planned failure.
    #[error(
        "--external {robot}: robot {robot} fails at step {step} (a `fail` event), and an outside \
         controller cannot be stopped by the run; drive another robot from outside"
    )]
    ExternalFails {
        /// The robot.
        robot: u32,
        /// The step of its `fail` event.
        step: u64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_messages_name_the_host_and_say_nothing_started() {
        let e = HostError {
            host: "b".into(),
            endpoint: "tcp/10.9.0.2:7447".into(),
            problem: HostProblem::Unreachable("timeout".into()),
        };
        assert_eq!(
            e.to_string(),
            "cannot reach b (tcp/10.9.0.2:7447): timeout; nothing was started"
        );
        let e = HostError {
            problem: HostProblem::Handshake("the host refused the run: busy".into()),
            ..e
        };
        assert_eq!(
            e.to_string(),
            "host b (tcp/10.9.0.2:7447): the host refused the run: busy; nothing was started"
        );
    }

    #[test]
    fn live_messages_carry_their_facts() {
        let e = LiveError::PrefixLive {
            prefix: "mine".into(),
            nodes: vec!["plant (1)".into(), "agent (2)".into()],
        };
        assert_eq!(
            e.to_string(),
            "a run with iceoryx2 prefix \"mine\" is live (nodes: plant (1), agent (2)); stop it or \
             choose another --iox-prefix"
        );
        let e = LiveError::NoSuchRobot { robot: 7, last: 2 };
        assert_eq!(
            e.to_string(),
            "--external 7: the scenario has robots 0 to 2"
        );
    }
}
