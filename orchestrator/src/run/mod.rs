//! Running a scenario: the run folder, the in-process closed loop, and what a run leaves behind.
//!
//! Step semantics, shared with the multi-process run: at step k every controller reads the states
//! of step k; all commands of step k are held while the plant integrates from k to k+1. Step k's
//! log record holds the states of step k and the commands computed from them.
//!
//! `folder` makes and closes the run folder, `in_process` is the reference loop, `progress` the
//! bar; `limits` checks a run against the machine before it starts, `signals` turns signals into
//! stop requests. May import `record`, `scenario` and `spec`; never `plot`, `process` or `cli`.

mod folder;
mod in_process;
pub mod limits;
pub mod priority;
mod process_error;
mod progress;
pub mod signals;
mod stepper;

pub use folder::{RunFinished, RunSink, close_run, log_header, make_room, open_run};
pub use in_process::{run_in_process, sleep_unless_stopped};
pub use process_error::{
    BinaryError, HostError, HostProblem, LiveError, LockstepError, ProcessError,
};
pub use progress::Progress;
pub use stepper::Stepper;

use crate::record::diverge::Divergence;
use crate::record::log::LogError;
use crate::record::metrics::Summary;
use crate::record::summary::WriteError;
use agents::AgentError;
use plant::PlantError;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// How a run is carried out and what it leaves behind.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The run folder (created; its previous log, summary and plots are replaced).
    pub out: PathBuf,
    /// Log every K-th step to disk (metrics always use every step).
    pub log_every: u64,
    /// No progress bar and no summary table.
    pub quiet: bool,
    /// Gather the traces of the figures (the caller draws them from [`RunReport::traces`]).
    pub plots: bool,
    /// Pace the steps to the wall clock at this real-time factor ([`plant::pacing::Pacer`]);
    /// `None` runs as fast as it can.
    pub realtime: Option<f64>,
    /// A live viewer's mailbox (`--foxglove`): the log writer offers it the records it writes.
    pub view: Option<std::sync::Arc<crate::record::snapshot::Snapshot>>,
    /// The CPU priority the run's processes were given ([`priority::apply`]), reported in a paced
    /// run's summary.json `realtime`.
    pub priority: &'static str,
}

/// What a finished run reports.
#[derive(Debug)]
pub struct RunReport {
    /// The metrics of the run.
    pub summary: Summary,
    /// Where the run diverged, if it did (it then stopped at that step).
    pub diverged: Option<Divergence>,
    /// The run folder.
    pub out: PathBuf,
    /// Wall-clock time of the stepping loop.
    pub wall: Duration,
    /// Wall-clock time of drawing the figures, if they were drawn.
    pub figures: Option<Duration>,
    /// Files written into the run folder.
    pub files: Vec<PathBuf>,
    /// The thinned series of the figures, when they were asked for ([`RunOptions::plots`]).
    pub traces: Option<crate::record::traces::TraceTap>,
}

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The run folder or a file in it could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The log failed.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The plant rejected its configuration.
    #[error("plant: {0}")]
    Plant(#[from] PlantError),
    /// A controller rejected its configuration.
    #[error("agent: {0}")]
    Agent(#[from] AgentError),
    /// The run was stopped before its end (Ctrl-C, SIGTERM, SIGHUP); the log holds every
    /// finished step.
    #[error("interrupted by {} at step {step}; the log holds steps 0 to {}", signal.map_or("a stop request", crate::run::signals::name), step.saturating_sub(1))]
    Interrupted {
        /// The first step that did not finish.
        step: u64,
        /// The signal that stopped it, if a signal did.
        signal: Option<i32>,
    },
    /// A process of the multi-process run failed, or could not be set up.
    #[error(transparent)]
    Process(#[from] ProcessError),
}

impl From<WriteError> for RunError {
    fn from(e: WriteError) -> Self {
        RunError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.to_path_buf(),
        source,
    }
}
