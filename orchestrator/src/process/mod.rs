//! The multi-process run: the orchestrator's side of the lockstep and the supervision.
//!
//! The orchestrator creates every service with limits for the run, starts the plant and the agent
//! processes (found next to the `formation` binary), hands each its job on standard input, and
//! then only reads: the log records the plant publishes (into the [`LogSink`]), the stall reports,
//! and the exit status of its children. See `ARCHITECTURE.md` for the protocol.
//!
//! `hosting` decides how many processes and where (hosting, placement, wake mode), `launch`
//! finds the binaries, starts the processes and kills them, `cleanup` owns the run's prefix and
//! removes what dead runs left, `live` lets outside processes join (taps, `ipc.json`, external
//! controllers). May import `run`, `record`, `scenario` and `spec`; never `cli`, `sweep` or
//! `bench`.

mod cleanup;
mod hosting;
mod launch;
pub mod live;

pub use cleanup::{raise_nofile_limit, remove_files_with_prefix, remove_stale_runs};
pub use hosting::{CpuPlan, DEFAULT_SPIN_US, Hosting, Placement, Wake, allowed_cpus};
pub use launch::{AGENT_SUBCOMMAND, PLANT_SUBCOMMAND};

use cleanup::unique_prefix;
use launch::{Launcher, Running, bin_dir, describe_exit, spawn};

use crate::record::sink::Recorded;
use crate::run::{ProcessError, Progress, RunError, RunOptions, RunReport, close_run, open_run};
use crate::scenario::Loaded;
use agents::process::AgentJob;
use ipc_types::iox::{self, Limits, Services};
use ipc_types::{LogEntry, plant_to_orchestrator::Stall};
use plant::process::PlantJob;
use std::io::Write;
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
    /// Poll before blocking this long [us], yielding between polls (0: block at once).
    pub spin_us: u64,
    /// How the processes wake each other at every step.
    pub wake: Wake,
    /// Taps, prefix and external controllers (`crate::process::live`).
    pub live: crate::process::live::LiveArgs,
}

impl Default for ProcessOptions {
    fn default() -> Self {
        Self {
            bin_dir: None,
            step_deadline: Duration::from_secs(1),
            agents_per_process: Hosting::Auto,
            timing_path: None,
            placement: Placement::default(),
            spin_us: DEFAULT_SPIN_US,
            wake: Wake::default(),
            live: crate::process::live::LiveArgs::default(),
        }
    }
}

/// Runs the scenario with one plant process and agent processes, in lockstep over iceoryx2.
pub fn run_multi_process(
    loaded: &Loaded,
    opts: &RunOptions,
    popts: &ProcessOptions,
    stop: &dyn Fn() -> bool,
) -> Result<RunReport, RunError> {
    let spec = &loaded.spec;
    let n = spec.robots();
    let k = popts.agents_per_process.per_process(n);
    let internal = crate::process::live::internal_agents(spec, &popts.live)?;
    let groups: Vec<Vec<agents::AgentConfig>> = internal.chunks(k).map(<[_]>::to_vec).collect();
    // Commands publishers the plant waits for: one per agent process and one per external robot.
    let publishers = groups.len() + popts.live.external.len();
    let wake = popts.live.wake(popts.wake);
    let dir = bin_dir(popts)?;
    // Only the `formation` binary can stand in for the others (a library test's executable
    // cannot), so the fallback is used only when no folder was given.
    let fallback = popts.bin_dir.is_none();
    let plant_bin = Launcher::find(&dir, "plant", fallback)?;
    let agent_bin = Launcher::find(&dir, "agent", fallback)?;
    remove_stale_runs();
    let nofile = raise_nofile_limit();
    // About 7 descriptors per agent process in the orchestrator (measured: 6.5), plus slack.
    let need = 7 * groups.len() as u64 + 64;
    if nofile < need {
        return Err(ProcessError::OpenFiles {
            processes: groups.len(),
            need,
            limit: nofile,
        }
        .into());
    }
    let prefix = match &popts.live.iox_prefix {
        Some(p) => {
            crate::process::live::claim_prefix(p)?;
            p.clone()
        }
        None => unique_prefix(),
    };
    let mut running = Running {
        procs: Vec::new(),
        plant_stdin: None,
        prefix: prefix.clone(),
    };
    let ipc = |e: iox::IpcError| ProcessError::Ipc {
        what: "shared memory".into(),
        detail: e.to_string(),
    };
    let cfg = iox::config(&prefix).map_err(ipc)?;
    let node = iox::node_without_signal_handling(&cfg, "orchestrator").map_err(ipc)?;
    let entry_bytes = std::mem::size_of::<LogEntry>() * n.max(1);
    let log_buffer = ((8usize << 20) / entry_bytes).clamp(16, 4096);
    let sv = Services::create(
        &node,
        &Limits {
            agent_processes: publishers,
            log_buffer,
            taps: popts.live.taps,
        },
    )
    .map_err(ipc)?;
    let log_sub = sv
        .log
        .subscriber_builder()
        .buffer_size(log_buffer)
        .create()
        .map_err(|e| ipc_err("log subscriber", e))?;
    let stall_sub = sv
        .stall
        .subscriber_builder()
        .create()
        .map_err(|e| ipc_err("stall subscriber", e))?;

    // Created before any child starts, so every child inherits it; closed (and gone) when the
    // last process of the run exits.
    let bell = match wake {
        Wake::Futex => Some(
            ipc_types::doorbell::Doorbell::create(&prefix).map_err(|e| ipc_err("doorbell", e))?,
        ),
        Wake::Events => None,
    };
    let doorbell_fd = bell.as_ref().map(ipc_types::doorbell::Doorbell::fd);

    let mut sink = open_run(loaded, opts)?;
    let info = crate::process::live::IpcInfo {
        prefix: &prefix,
        wake,
        step_deadline: popts.step_deadline,
        agent_processes: groups.len(),
        live: &popts.live,
        realtime: opts.realtime,
    };
    crate::process::live::write_ipc_json(&opts.out, spec, &info)?;
    let stall_ms = (popts.step_deadline.as_millis() as u64 / 2).max(1);
    let plant_job = PlantJob {
        prefix: prefix.clone(),
        plant: spec.plant.clone(),
        steps: spec.steps,
        agent_processes: publishers,
        stall_ms,
        // Longer than the orchestrator waits for external controllers, so that its message, which
        // names the robots, is the one reported.
        connect_timeout_ms: (30_000 + 20 * groups.len() as u64)
            .max(popts.live.external_timeout().as_millis() as u64 + 10_000),
        spin_us: popts.spin_us,
        doorbell_fd,
        timing_path: popts
            .timing_path
            .as_ref()
            .map(|p| p.to_string_lossy().into_owned()),
        realtime: opts.realtime,
        pacing_path: opts
            .realtime
            .map(|_| pacing_path(&opts.out).to_string_lossy().into_owned()),
    };
    let cpus = popts.placement.plan(&allowed_cpus(), groups.len());
    let mut plant = spawn(&plant_bin, "plant".into(), cpus.plant)?;
    let mut stdin = plant.child.stdin.take().expect("piped stdin");
    let job = serde_json::to_string(&plant_job).expect("a job always serialises");
    running.procs.push(plant);
    writeln!(stdin, "{job}").map_err(|source| ProcessError::Job {
        what: "plant",
        source,
    })?;
    running.plant_stdin = Some(stdin);
    for (i, g) in groups.iter().enumerate() {
        let ids: Vec<u32> = g.iter().map(|a| a.robot).collect();
        let what = if ids.len() == 1 {
            format!("agent of robot {}", ids[0])
        } else {
            format!("agent of robots {}..={}", ids[0], ids[ids.len() - 1])
        };
        let mut p = spawn(&agent_bin, what, cpus.agent(i))?;
        let job = AgentJob {
            prefix: prefix.clone(),
            process: i,
            robots: g.clone(),
            n_robots: n,
            spin_us: popts.spin_us,
            doorbell_fd,
            agent_processes: groups.len(),
        };
        let mut stdin = p.child.stdin.take().expect("piped stdin");
        running.procs.push(p);
        // One write: serde_json straight into the pipe makes a system call per token, and the
        // agent a read per call (N = 10,000 in 2 agent processes: 5.9 s of start-up).
        let job = serde_json::to_vec(&job).expect("a job always serialises");
        stdin.write_all(&job).map_err(|source| ProcessError::Job {
            what: "agent",
            source,
        })?;
        drop(stdin);
    }

    crate::run::signals::set_children(running.procs.iter().map(|p| p.child.id() as i32).collect());
    let mut resumed = crate::run::signals::resumed_count();
    let mut progress = Progress::new(spec.steps, spec.dt, opts.quiet);
    let start = Instant::now();
    let mut next = 0u64; // the next step whose record we expect
    let mut last_progress = Instant::now();
    let mut last_stall: Option<Stall> = None;
    let mut failure: Option<RunError> = None;
    // The run stops here without waiting for the processes to end by themselves (divergence,
    // or the log writer failed).
    let mut stop_now = false;
    let mut startup_grace =
        Duration::from_secs(30) + Duration::from_millis(20 * groups.len() as u64);
    if !popts.live.external.is_empty() {
        startup_grace = popts.live.external_timeout() + popts.step_deadline;
    }
    // A paced step also waits for its time to come: that wait is not a hang.
    let step_limit = popts.step_deadline
        + opts
            .realtime
            .map_or(Duration::ZERO, |f| Duration::from_secs_f64(spec.dt / f));
    let mut polls = 0u64;
    'outer: loop {
        let mut got_any = false;
        loop {
            let sample = match log_sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    failure = Some(ProcessError::Lockstep(format!("log receive: {e:?}")).into());
                    break 'outer;
                }
            };
            let step = sample.user_header().step;
            if step != next {
                failure = Some(
                    ProcessError::Lockstep(format!(
                        "log record of step {step} arrived when step {next} was due"
                    ))
                    .into(),
                );
                break 'outer;
            }
            let recorded = sink.record(step, sample.payload());
            drop(sample);
            match recorded {
                Recorded::Kept => {}
                Recorded::WriterStopped => {
                    // The writer failed (its error comes from sink.finish): stop at once.
                    stop_now = true;
                    break 'outer;
                }
                Recorded::Diverged => {
                    stop_now = true;
                    break 'outer;
                }
            }
            got_any = true;
            next += 1;
            if step == spec.steps {
                break 'outer;
            }
        }
        if got_any {
            last_progress = Instant::now();
            progress.update(next);
        }
        while let Ok(Some(s)) = stall_sub.receive() {
            last_stall = Some(*s.payload());
        }
        polls += 1;
        if polls.is_multiple_of(8)
            && let Some((i, status)) = running.failed()
        {
            let what = running.procs[i].what.clone();
            failure = Some(
                ProcessError::Exited {
                    what,
                    how: describe_exit(status),
                    step: next,
                }
                .into(),
            );
            break;
        }
        let limit = if next == 0 { startup_grace } else { step_limit };
        if next == 0
            && last_progress.elapsed() > popts.live.external_timeout()
            && let Some(m) = crate::process::live::not_connected(
                &popts.live,
                crate::process::live::commands_publishers(&sv),
                publishers,
            )
        {
            failure = Some(ProcessError::NotConnected(m).into());
            break;
        }
        if last_progress.elapsed() > limit {
            let e = match last_stall {
                Some(s) if s.step == next => ProcessError::NoCommand {
                    robots: s
                        .robots
                        .iter()
                        .copied()
                        .filter(|&r| r != u32::MAX)
                        .collect(),
                    missing: s.missing,
                    step: next,
                    limit,
                },
                _ => ProcessError::NoProgress { step: next, limit },
            };
            failure = Some(e.into());
            break;
        }
        if stop() {
            failure = Some(RunError::Interrupted {
                step: next,
                signal: crate::run::signals::stop_signal(),
            });
            break;
        }
        if crate::run::signals::resumed_count() != resumed {
            // The run was suspended (Ctrl-Z): the pause is not a hang.
            resumed = crate::run::signals::resumed_count();
            last_progress = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    progress.finish();
    crate::run::signals::set_children(Vec::new());
    let wall = start.elapsed();
    if failure.is_none() && !stop_now {
        // Let the plant go (it waits for its stdin to close), then every agent ends by itself.
        running.plant_stdin = None;
        let deadline = Instant::now() + Duration::from_secs(5);
        for p in &mut running.procs {
            loop {
                match p.child.try_wait() {
                    Ok(Some(s)) if !s.success() => {
                        failure.get_or_insert_with(|| {
                            ProcessError::ExitedAfter {
                                what: p.what.clone(),
                                how: describe_exit(s),
                            }
                            .into()
                        });
                        break;
                    }
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) if Instant::now() > deadline => break,
                    Ok(None) => std::thread::sleep(Duration::from_millis(1)),
                }
            }
        }
    }
    drop(log_sub);
    drop(stall_sub);
    drop(sv);
    drop(node);
    drop(running);
    drop(bell);
    let (summary, divergence) = sink.finish()?;
    if let Some(f) = failure {
        return Err(f);
    }
    let mut summary = summary;
    if opts.realtime.is_some() {
        summary.realtime = Some(read_pacing(&opts.out)?);
    }
    summary.processes = Some(crate::record::metrics::ProcessLayout {
        agent_processes: groups.len(),
        robots_per_process: k,
        hosting: match popts.agents_per_process {
            Hosting::Auto => "auto".into(),
            Hosting::Fixed(_) => "fixed".into(),
        },
        plant_cpu: cpus.plant,
        agent_cpus: cpus.agents.clone(),
    });
    close_run(loaded, opts, summary, divergence, wall)
}

/// Where the plant writes its pacing report (a hidden file of the run folder, read and removed
/// at the end).
fn pacing_path(out: &std::path::Path) -> PathBuf {
    out.join(".pacing.json")
}

/// The plant's pacing report, taken out of the run folder.
fn read_pacing(out: &std::path::Path) -> Result<plant::pacing::Pacing, RunError> {
    let path = pacing_path(out);
    let text = std::fs::read_to_string(&path).map_err(|source| RunError::Io {
        path: path.clone(),
        source,
    })?;
    let _ = std::fs::remove_file(&path);
    serde_json::from_str(&text).map_err(|e| {
        ProcessError::Lockstep(format!("the plant's pacing report {}: {e}", path.display())).into()
    })
}

/// An iceoryx2 or doorbell error while setting up `what`.
fn ipc_err(what: &str, e: impl std::fmt::Debug) -> ProcessError {
    ProcessError::Ipc {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}
