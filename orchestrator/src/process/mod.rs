//! The multi-process run: the orchestrator's side of the lockstep and the supervision.
//!
//! The orchestrator creates every service with limits for the run, starts the plant and the agent
//! processes (found next to the `formation` binary), hands each its job on standard input, and
//! then only reads: the log records the plant publishes (into the
//! [`crate::record::sink::LogSink`]), the stall reports,
//! and the exit status of its children. See `ARCHITECTURE.md` for the protocol.
//!
//! `hosting` decides how many processes and where (hosting, placement, wake mode), `launch`
//! finds the binaries, starts the processes and kills them, `cleanup` owns the run's prefix and
//! removes what dead runs left, `claim` takes a prefix chosen in advance, `start` sets up the
//! shared memory and the processes with their jobs, `supervise` watches the run to its end,
//! `live` lets outside processes join (taps, `ipc.json`, external controllers). May import `run`,
//! `record`, `scenario` and `spec`; never `cli`, `sweep` or `bench`.

mod claim;
mod cleanup;
mod hosting;
mod launch;
pub mod live;
pub mod load;
pub mod remote;
mod start;
mod supervise;

pub use cleanup::{raise_nofile_limit, remove_files_with_prefix, remove_stale_runs};
pub use hosting::{
    CpuPlan, DEFAULT_SPIN_US, HOT_US, Hosting, PLANT_SPLIT_MIN, Placement, PlantThreads, Wake,
    allowed_cpus,
};
pub use launch::{AGENT_SUBCOMMAND, PLANT_SUBCOMMAND};

use cleanup::unique_prefix;
use launch::{Launcher, Running, bin_dir};
use start::{Ipc, Layout};
use supervise::{Deadlines, Outcome, Watch};

use crate::record::metrics::ProcessLayout;
use crate::run::{
    LockstepError, ProcessError, Progress, RunError, RunFinished, RunOptions, RunReport, close_run,
    open_run,
};
use crate::scenario::Loaded;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How the processes of a multi-process run are laid out and supervised.
#[derive(Debug, Clone)]
pub struct ProcessOptions {
    /// Folder holding the `plant` and `agent` binaries (default: next to the running executable).
    pub bin_dir: Option<PathBuf>,
    /// A step that takes longer than this is a hang: the run stops and names the culprit.
    pub step_deadline: Duration,
    /// Robots per agent process (1 = one process per robot controller).
    pub agents_per_process: Hosting,
    /// Have the plant time its steps into this file (benchmarks).
    pub timing_path: Option<PathBuf>,
    /// Where the processes run.
    pub placement: Placement,
    /// Poll before blocking this long [us], yielding between polls (0: block at once); `None`:
    /// [`DEFAULT_SPIN_US`] on idle CPUs, 0 when they are busy ([`load`]).
    pub spin_us: Option<u64>,
    /// How the processes wake each other at every step.
    pub wake: Wake,
    /// Taps, prefix and external controllers (`crate::process::live`).
    pub live: crate::process::live::LiveArgs,
    /// Robots whose controllers run on other machines, one bridge process per host
    /// (`crate::process::remote`).
    pub remote: Option<remote::RemotePlan>,
}

impl Default for ProcessOptions {
    fn default() -> Self {
        Self {
            bin_dir: None,
            step_deadline: Duration::from_secs(1),
            agents_per_process: Hosting::Auto,
            timing_path: None,
            placement: Placement::default(),
            spin_us: None,
            wake: Wake::default(),
            live: crate::process::live::LiveArgs::default(),
            remote: None,
        }
    }
}

impl ProcessOptions {
    /// How long processes poll before blocking [us] (settled: see [`settle`]).
    pub fn spin(&self) -> u64 {
        self.spin_us.unwrap_or(DEFAULT_SPIN_US)
    }
}

/// The options with `--placement auto` and `--spin-us auto` decided for this machine now
/// ([`load`]): pinned and polling on idle CPUs, neither on busy ones (said on the terminal).
fn settle(popts: &ProcessOptions, quiet: bool) -> ProcessOptions {
    let auto = popts.placement == Placement::Auto || popts.spin_us.is_none();
    let load = auto.then(|| load::sample(&allowed_cpus()));
    let busy = load.is_some_and(|l| l.busy());
    let settled = ProcessOptions {
        placement: popts.placement.resolve(busy),
        spin_us: Some(
            popts
                .spin_us
                .unwrap_or(if busy { 0 } else { DEFAULT_SPIN_US }),
        ),
        ..popts.clone()
    };
    if let Some(l) = load.filter(|l| l.busy() && !quiet) {
        eprintln!(
            "{}: placement {}, --spin-us {} (pinned, polling processes would lose a time slice \
             at every hand-off; give --placement spread to pin anyway)",
            l.why(),
            settled.placement.name(),
            settled.spin()
        );
    }
    settled
}

/// Runs the scenario with one plant process and agent processes, in lockstep over iceoryx2.
pub fn run_multi_process(
    loaded: &Loaded,
    opts: &RunOptions,
    popts: &ProcessOptions,
    stop: &dyn Fn() -> bool,
) -> Result<RunReport, RunError> {
    let spec = &loaded.spec;
    let layout = Layout::of(spec, popts)?;
    let dir = bin_dir(popts)?;
    // Only the `formation` binary can stand in for the others (a library test's executable
    // cannot), so the fallback is used only when no folder was given.
    let fallback = popts.bin_dir.is_none();
    let plant_bin = Launcher::find(&dir, "plant", fallback)?;
    let agent_bin = Launcher::find(&dir, "agent", fallback)?;
    if let Some(r) = &popts.remote {
        remote::handshake::preflight(r).map_err(ProcessError::from)?;
    }
    remove_stale_runs();
    claim::remove_dead_nodes_of_chosen_prefixes();
    start::check_open_files(layout.groups.len(), raise_nofile_limit())?;
    let prefix = match &popts.live.iox_prefix {
        Some(p) => {
            claim::claim_prefix(p)?;
            p.clone()
        }
        None => unique_prefix(),
    };
    let mut running = Running {
        procs: Vec::new(),
        plant_stdin: None,
        prefix: prefix.clone(),
    };
    let ipc = Ipc::create(&prefix, spec.robots(), &layout, popts)?;
    // After this run's own files exist, so that runs starting together see each other.
    let settled = settle(popts, opts.quiet);
    let popts = &settled;
    let bell = start::doorbell(layout.wake, &prefix)?;
    let doorbell_fd = bell.as_ref().map(ipc_types::doorbell::Doorbell::fd);
    let mut sink = open_run(loaded, opts)?;
    ipc_json(spec, opts, popts, &layout, &prefix)?;
    let cpus = popts.placement.plan(&allowed_cpus(), layout.groups.len());
    let threads = popts
        .placement
        .plant_threads(&allowed_cpus(), spec.robots());
    let job = start::plant_job(
        spec,
        opts,
        popts,
        &layout,
        &cpus,
        &prefix,
        doorbell_fd,
        threads,
    );
    start::start_plant(&plant_bin, &job, cpus.plant, &mut running)?;
    let common = start::AgentCommon {
        prefix: &prefix,
        robots: spec.robots(),
        spin_us: popts.spin(),
        doorbell_fd,
    };
    start::start_agents(&agent_bin, &layout, &common, &cpus, &mut running)?;
    if let Some(r) = &popts.remote {
        start::start_bridges(r, spec, &prefix, popts, &mut running)?;
    }
    start::tell_senders(&mut running, &layout, popts.remote.as_ref())?;

    crate::run::signals::set_children(running.procs.iter().map(|p| p.child.id() as i32).collect());
    let mut progress = Progress::new(spec.steps, spec.dt, opts.quiet);
    let start = Instant::now();
    let outcome = Watch {
        ipc: &ipc,
        sink: &mut sink,
        running: &mut running,
        layout: &layout,
        popts,
        deadlines: Deadlines::of(&layout, popts, opts.realtime, spec.dt),
        steps: spec.steps,
        all_connected: false,
        killed: Vec::new(),
    }
    .run(&mut progress, stop);
    progress.finish();
    crate::run::signals::set_children(Vec::new());
    let wall = start.elapsed();
    let Outcome {
        failure,
        stop_now,
        killed,
    } = outcome;
    let failure = match failure {
        None if !stop_now => supervise::let_go(&mut running),
        f => f,
    };
    // The ports and services go first, then the processes, then the doorbell.
    drop(ipc);
    drop(running);
    drop(bell);
    let done = sink.finish()?;
    if let Some(f) = failure {
        return Err(f);
    }
    let ran = Ran {
        layout: &layout,
        cpus: &cpus,
        threads,
        killed,
    };
    finish(loaded, opts, popts, ran, done, wall)
}

/// Writes the run folder's `ipc.json`: what an outside program needs to join the run.
fn ipc_json(
    spec: &crate::spec::RunSpec,
    opts: &RunOptions,
    popts: &ProcessOptions,
    layout: &Layout,
    prefix: &str,
) -> Result<(), RunError> {
    let info = live::IpcInfo {
        prefix,
        wake: layout.wake,
        step_deadline: popts.step_deadline,
        agent_processes: layout.groups.len(),
        live: &popts.live,
        realtime: opts.realtime,
        foxglove: opts
            .view
            .as_deref()
            .map(crate::record::snapshot::Snapshot::url),
    };
    live::write_ipc_json(&opts.out, spec, &info)
}

/// How the processes of a finished run were laid out, and which were killed as planned.
struct Ran<'a> {
    layout: &'a Layout,
    cpus: &'a CpuPlan,
    threads: PlantThreads,
    killed: Vec<crate::record::metrics::KilledProcess>,
}

/// Completes the summary of a finished run (pacing, process layout) and closes the run folder.
fn finish(
    loaded: &Loaded,
    opts: &RunOptions,
    popts: &ProcessOptions,
    ran: Ran<'_>,
    done: RunFinished,
    wall: Duration,
) -> Result<RunReport, RunError> {
    let Ran {
        layout,
        cpus,
        threads,
        killed,
    } = ran;
    let mut summary = done.summary;
    if opts.realtime.is_some() {
        summary.realtime = Some(plant::pacing::Pacing {
            priority: opts.priority.into(),
            ..read_pacing(&opts.out)?
        });
    }
    summary.processes = Some(ProcessLayout {
        agent_processes: layout.groups.len(),
        robots_per_process: layout.per_process,
        hosting: match popts.agents_per_process {
            Hosting::Auto => "auto".into(),
            Hosting::Fixed(_) => "fixed".into(),
        },
        placement: popts.placement.name().into(),
        spin_us: Some(popts.spin()),
        plant_cpu: cpus.plant,
        plant_threads: threads.threads,
        plant_worker_cpu: threads.worker_cpu,
        agent_cpus: cpus.agents.clone(),
        hosts: popts.remote.as_ref().map_or_else(Vec::new, remote::layout),
        killed,
    });
    close_run(loaded, opts, summary, done.diverged, done.tap, wall)
}

/// The plant's pacing report, taken out of the run folder.
fn read_pacing(out: &std::path::Path) -> Result<plant::pacing::Pacing, RunError> {
    let path = start::pacing_path(out);
    let text = std::fs::read_to_string(&path).map_err(|source| RunError::Io {
        path: path.clone(),
        source,
    })?;
    let _ = std::fs::remove_file(&path);
    serde_json::from_str(&text)
        .map_err(|source| ProcessError::from(LockstepError::Pacing { path, source }).into())
}
