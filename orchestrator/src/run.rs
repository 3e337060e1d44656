//! Running a scenario: the run folder, the in-process closed loop, and what a run leaves behind.
//!
//! Step semantics, shared with the multi-process run: at step k every controller reads the states
//! of step k; all commands of step k are held while the plant integrates from k to k+1. Step k's
//! log record holds the states of step k and the commands computed from them.

use crate::record::diverge::Divergence;
use crate::record::log::{LogError, LogHeader};
use crate::record::metrics::{Metrics, Summary, summary_table};
use crate::record::sink::{LogSink, Recorded};
use crate::record::summary::{Provenance, SCHEMA_VERSION, SummaryFile, WriteError, write_summary};
use crate::scenario::Loaded;
use crate::spec::RunSpec;
use agents::{Agent, AgentError};
use indicatif::{ProgressBar, ProgressStyle};
use ipc_types::agents_to_plant::Command;
use ipc_types::{Level, LogEntry};
use plant::{Plant, PlantError};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How a run is carried out and what it leaves behind.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The run folder (created; its previous log, summary and plots are replaced).
    pub out: PathBuf,
    /// Log every K-th step to disk (metrics always use every step).
    pub log_every: u64,
    /// No progress bar and no summary table.
    pub quiet: bool,
    /// Draw the plots.
    pub plots: bool,
    /// The printed size of the figures.
    pub figure_size: crate::plot::FigureSize,
    /// Pace the steps to the wall clock at this real-time factor ([`plant::pacing::Pacer`]);
    /// `None` runs as fast as it can.
    pub realtime: Option<f64>,
}

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The metrics of the run.
    pub summary: Summary,
    /// Where the run diverged, if it did (it then stopped at that step).
    pub diverged: Option<Divergence>,
    /// The run folder.
    pub out: PathBuf,
    /// Wall-clock time of the stepping loop.
    pub wall: Duration,
    /// Files written into the run folder.
    pub files: Vec<PathBuf>,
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
    /// The plots failed.
    #[error("plots: {0}")]
    Plot(String),
    /// The run was stopped before its end (Ctrl-C, SIGTERM, SIGHUP); the log holds every
    /// finished step.
    #[error("interrupted by {} at step {step}; the log holds steps 0 to {}", signal.map_or("a stop request", crate::signals::name), step.saturating_sub(1))]
    Interrupted {
        /// The first step that did not finish.
        step: u64,
        /// The signal that stopped it, if a signal did.
        signal: Option<i32>,
    },
    /// A process of the multi-process run failed.
    #[error("{0}")]
    Process(String),
}

impl From<WriteError> for RunError {
    fn from(e: WriteError) -> Self {
        RunError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The log header for a run.
pub fn log_header(spec: &RunSpec, log_every: u64) -> LogHeader {
    LogHeader {
        scenario: spec.name.clone(),
        dt: spec.dt,
        steps: spec.steps,
        log_every: log_every.max(1),
        parents: spec.parents(),
        slots: spec.slots(),
        level: match spec.plant.level {
            Level::Kinematic => "kinematic".into(),
            Level::Dynamic => "dynamic".into(),
        },
    }
}

/// Creates the run folder, writes the resolved scenario, and starts the log sink.
pub fn open_run(loaded: &Loaded, opts: &RunOptions) -> Result<LogSink, RunError> {
    std::fs::create_dir_all(&opts.out).map_err(io_err(&opts.out))?;
    let scen = opts.out.join("scenario.toml");
    std::fs::write(&scen, &loaded.resolved_toml).map_err(io_err(&scen))?;
    let summary = opts.out.join("summary.json");
    // A summary left from an earlier run in the same folder would be taken for this one's.
    let _ = std::fs::remove_file(&summary);
    let header = log_header(&loaded.spec, opts.log_every);
    Ok(LogSink::start(
        &opts.out.join("log.bin"),
        &header,
        Metrics::new(&loaded.spec),
    )?)
}

/// Writes `summary.json` (with provenance and divergence) and the plots, prints the table
/// unless quiet. A diverged run's plots show it up to the step it diverged.
pub fn close_run(
    loaded: &Loaded,
    opts: &RunOptions,
    summary: Summary,
    diverged: Option<Divergence>,
    wall: Duration,
) -> Result<RunReport, RunError> {
    let spec = &loaded.spec;
    let mut files = vec![opts.out.join("scenario.toml"), opts.out.join("log.bin")];
    let path = opts.out.join("summary.json");
    let file = SummaryFile {
        schema_version: SCHEMA_VERSION,
        summary,
        diverged,
        provenance: Some(Provenance::of_this_process(
            &loaded.resolved_toml,
            spec.seed,
        )),
    };
    write_summary(&opts.out, &file)?;
    files.push(path);
    if opts.plots {
        let plots = crate::plot::run::write_plots_sized(
            &opts.out,
            &opts.out.join("log.bin"),
            spec,
            opts.figure_size,
        )
        .map_err(|e| RunError::Plot(e.to_string()))?;
        files.extend(plots);
    }
    if !opts.quiet {
        eprintln!("{}", summary_table(&file.summary));
    }
    Ok(RunReport {
        summary: file.summary,
        diverged: file.diverged,
        out: opts.out.clone(),
        wall,
        files,
    })
}

/// A progress bar that appears once a run has taken longer than a second; it shows the
/// real-time factor achieved so far (simulated time over wall-clock time).
pub struct Progress {
    bar: Option<ProgressBar>,
    quiet: bool,
    total: u64,
    dt: f64,
    start: Instant,
}

impl Progress {
    /// A progress display for `total` steps of `dt` [s].
    pub fn new(total: u64, dt: f64, quiet: bool) -> Self {
        Self {
            bar: None,
            quiet,
            total,
            dt,
            start: Instant::now(),
        }
    }

    /// Reports that `step` steps are done; cheap enough to call every few hundred steps.
    pub fn update(&mut self, step: u64) {
        if self.quiet {
            return;
        }
        if self.bar.is_none() && self.start.elapsed() > Duration::from_secs(1) {
            let bar = ProgressBar::new(self.total);
            bar.set_style(
                ProgressStyle::with_template(
                    "{bar:40.cyan/blue} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}",
                )
                .expect("a valid template"),
            );
            self.bar = Some(bar);
        }
        if let Some(b) = &self.bar {
            b.set_position(step);
            let wall = self.start.elapsed().as_secs_f64();
            b.set_message(format!("{:.2}x real time", step as f64 * self.dt / wall));
        }
    }

    /// Removes the bar.
    pub fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

/// Runs the whole closed loop in this process (the reference for the multi-process run).
///
/// `stop` is polled every few hundred steps; when it returns true the run ends with
/// [`RunError::Interrupted`] after the log has been flushed.
pub fn run_in_process(
    loaded: &Loaded,
    opts: &RunOptions,
    stop: &dyn Fn() -> bool,
) -> Result<RunReport, RunError> {
    let spec = &loaded.spec;
    let mut plant = Plant::new(&spec.plant)?;
    let mut agents = spec
        .agents
        .iter()
        .map(Agent::new)
        .collect::<Result<Vec<_>, _>>()?;
    let mut sink = open_run(loaded, opts)?;
    let n = spec.robots();
    let mut cmds = vec![Command::default(); n];
    let mut entries: Vec<LogEntry> = Vec::with_capacity(n);
    let mut progress = Progress::new(spec.steps, spec.dt, opts.quiet);
    let mut pacer = opts
        .realtime
        .map(|f| plant::pacing::Pacer::new(spec.dt, f, spec.steps));
    // A paced run may spend seconds on a step: it then looks for a stop request every step.
    let poll_every = if pacer.is_some() { 1 } else { 512 };
    let start = Instant::now();
    let mut interrupted = None;
    for k in 0..=spec.steps {
        if let Some(p) = &mut pacer {
            sleep_unless_stopped(p.ready(k, start.elapsed()), stop);
        }
        let states = plant.states();
        if k < spec.steps {
            for (c, a) in cmds.iter_mut().zip(agents.iter_mut()) {
                *c = a.step(k, states);
            }
        } else {
            for (i, c) in cmds.iter_mut().enumerate() {
                *c = Command::idle(k, i as u32);
            }
        }
        entries.clear();
        entries.extend(
            states
                .iter()
                .zip(&cmds)
                .map(|(s, c)| LogEntry { state: *s, cmd: *c }),
        );
        match sink.record(k, &entries) {
            Recorded::Kept => {}
            Recorded::WriterStopped | Recorded::Diverged => break,
        }
        if k < spec.steps {
            plant.step(&cmds)?;
        }
        if k % poll_every == 0 {
            progress.update(k);
            if stop() {
                interrupted = Some(k + 1);
                break;
            }
        }
    }
    progress.finish();
    let wall = start.elapsed();
    let (mut summary, diverged) = sink.finish()?;
    summary.realtime = pacer.map(|p| p.report(wall));
    if let Some(step) = interrupted {
        return Err(RunError::Interrupted {
            step,
            signal: crate::signals::stop_signal(),
        });
    }
    close_run(loaded, opts, summary, diverged, wall)
}

/// Sleeps for `d` in slices of at most 50 ms, returning early once `stop` says so (a slow paced
/// run still ends promptly on Ctrl-C).
pub fn sleep_unless_stopped(d: Duration, stop: &dyn Fn() -> bool) {
    let slice = Duration::from_millis(50);
    let end = Instant::now() + d;
    loop {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() || (left > slice && stop()) {
            return;
        }
        std::thread::sleep(left.min(slice));
    }
}
