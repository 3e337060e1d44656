//! How the processes of a multi-process run can fail: before they start (binaries, limits,
//! shared memory, outside controllers) and while they run (exits, hangs, a broken lockstep).
//! Every message names the process or robot and, once the run has begun, the step.

use std::path::PathBuf;
use std::time::Duration;

mod before;
pub use before::{BinaryError, HostError, HostProblem, LiveError};

/// `the log holds steps 0 to K` for a run whose step `next` did not finish.
fn held(next: u64) -> String {
    match next {
        0 => "the log holds no step".into(),
        n => format!("the log holds steps 0 to {}", n - 1),
    }
}

/// A failure of a process of the multi-process run, or of setting them up.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// The plant or agent binary (or `formation` itself, standing in) cannot be found.
    #[error(transparent)]
    Binary(#[from] BinaryError),
    /// A process could not be started.
    #[error("cannot start {program} ({what}): {source}; build it with `cargo build --release`")]
    Spawn {
        /// The program.
        program: String,
        /// Which process of the run.
        what: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The open-file limit is too low for the agent processes.
    #[error(
        "{processes} agent processes need about {need} open files but the limit is {limit}; \
         raise it (`ulimit -n {need}` or /etc/security/limits.conf) or host several robots \
         per process with --agents-per-process"
    )]
    OpenFiles {
        /// Agent processes of the run.
        processes: usize,
        /// Descriptors needed.
        need: u64,
        /// The soft limit after raising it as far as allowed.
        limit: u64,
    },
    /// A shared-memory resource (node, service, port, doorbell) could not be set up or used.
    #[error("{what}: {detail}")]
    Ipc {
        /// What was being done.
        what: String,
        /// iceoryx2's or the system's account of it.
        detail: String,
    },
    /// A job could not be handed to a process on its standard input.
    #[error("{what} job: {source}")]
    Job {
        /// `plant`, `agent` or `bridge`.
        what: &'static str,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A host of `--hosts` cannot be reached, speaks another protocol, refuses the secret or is
    /// busy: found by the pre-flight check, before anything started.
    #[error(transparent)]
    Host(#[from] HostError),
    /// Bad `--iox-prefix` or `--external` use, found before anything started.
    #[error(transparent)]
    Live(#[from] LiveError),
    /// A process exited or was killed while the run went on.
    #[error("{what} {how} at step {step}; {}", held(*step))]
    Exited {
        /// Which process (`plant`, `agent of robot 4`).
        what: String,
        /// Its exit code or signal, in words.
        how: String,
        /// The step the run had reached.
        step: u64,
    },
    /// A process failed after the last step.
    #[error("{what} {how} after the run")]
    ExitedAfter {
        /// Which process.
        what: String,
        /// Its exit code or signal, in words.
        how: String,
    },
    /// Robots sent no command for a step within the deadline.
    #[error(
        "robot(s) {} sent no command for step {step} within {limit:?} ({missing} missing); {}",
        robots.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "),
        held(*step)
    )]
    NoCommand {
        /// The robots whose command is missing (the first 16).
        robots: Vec<u32>,
        /// Commands missing in all.
        missing: u64,
        /// The step.
        step: u64,
        /// The deadline.
        limit: Duration,
    },
    /// The plant published no step within the deadline (it hung, or everything did).
    #[error("the plant made no progress on step {step} within {limit:?}; {}", held(*step))]
    NoProgress {
        /// The step.
        step: u64,
        /// The deadline.
        limit: Duration,
    },
    /// Outside controllers did not connect in time.
    #[error(
        "no outside controller took robot(s) {} within {within:?} ({publishers} of {expected} \
         commands publishers connected; see ipc.json in the run folder and docs/protocol.md, \
         e.g. `python python/external_follower.py <run folder> --robot {}`)",
        robots.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "),
        robots.first().copied().unwrap_or_default()
    )]
    NotConnected {
        /// The robots of `--external`.
        robots: Vec<u32>,
        /// How long the run waits for them (`--external-timeout`).
        within: Duration,
        /// Commands publishers connected: one per agent process and per outside controller.
        publishers: usize,
        /// Commands publishers expected.
        expected: usize,
    },
    /// The log records broke the lockstep (a step came out of order, or could not be read).
    #[error(transparent)]
    Lockstep(#[from] LockstepError),
}

/// How the lockstep's records broke it.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// The log subscriber failed: iceoryx2's account.
    #[error("log receive: {0}")]
    Receive(String),
    /// A log record came out of order.
    #[error("log record of step {got} arrived when step {due} was due")]
    OutOfOrder {
        /// The step the record is of.
        got: u64,
        /// The step due.
        due: u64,
    },
    /// The plant's pacing report could not be read.
    #[error("the plant's pacing report {}: {source}", path.display())]
    Pacing {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_process_or_robot_and_what_the_log_holds() {
        let e = ProcessError::Exited {
            what: "agent of robot 4".into(),
            how: "was killed by SIGKILL".into(),
            step: 120,
        };
        assert_eq!(
            e.to_string(),
            "agent of robot 4 was killed by SIGKILL at step 120; the log holds steps 0 to 119"
        );
        let e = ProcessError::NoCommand {
            robots: vec![1, 3],
            missing: 2,
            step: 0,
            limit: Duration::from_secs(1),
        };
        assert_eq!(
            e.to_string(),
            "robot(s) 1, 3 sent no command for step 0 within 1s (2 missing); the log holds no step"
        );
    }
}
