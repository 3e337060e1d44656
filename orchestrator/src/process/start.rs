//! Setting a multi-process run up: who hosts which robot, the run's shared memory (services,
//! the orchestrator's ports, the doorbell), and the plant and agent processes with their jobs.

use super::launch::{Launcher, Running, spawn};
use super::{CpuPlan, ProcessOptions, Wake};
use crate::run::{ProcessError, RunError, RunOptions};
use crate::spec::RunSpec;
use agents::AgentConfig;
use agents::process::AgentJob;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::LogEntry;
use ipc_types::doorbell::Doorbell;
use ipc_types::iox::{self, Limits, Services};
use ipc_types::plant_to_orchestrator::{LogHeader, Stall};
use plant::process::PlantJob;
use std::io::Write;
use std::path::Path;

/// Which robots each agent process hosts, and who else publishes commands.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    /// The robots' controllers of each agent process, in process order.
    pub groups: Vec<Vec<AgentConfig>>,
    /// Robots per agent process (the last may host fewer).
    pub per_process: usize,
    /// Commands publishers the plant waits for: one per agent process, one per external robot
    /// and one per bridge to another machine.
    pub publishers: usize,
    /// How the processes wake each other.
    pub wake: Wake,
    /// The agent processes a planned failure ends, `(step, group)` in step order: every robot
    /// of group `group` has failed by `step`, and the orchestrator kills the process (SIGKILL)
    /// once step `step - 1` is complete. A `group` from `groups.len()` on is the bridge to host
    /// `group - groups.len()` (the bridges are started after the agent processes).
    pub departures: Vec<(u64, usize)>,
}

impl Layout {
    /// The layout of `spec` under `popts`.
    pub fn of(spec: &RunSpec, popts: &ProcessOptions) -> Result<Self, RunError> {
        let per_process = popts.agents_per_process.per_process(spec.robots());
        let remote = popts.remote.as_ref();
        let mut internal = super::live::internal_agents(spec, &popts.live)?;
        internal.retain(|a| !remote.is_some_and(|r| r.is_remote(a.robot)));
        let groups: Vec<Vec<AgentConfig>> =
            internal.chunks(per_process).map(<[_]>::to_vec).collect();
        // A host is sent every parent its robots have over the run and runs their failures
        // itself (`remote::job::needs`, `remote::stand_in`); the bridge of a host whose robots
        // have all failed departs like an agent process (the plant no longer waits for it).
        let hosted: Vec<Vec<AgentConfig>> = remote.map_or_else(Vec::new, |r| {
            r.hosts
                .iter()
                .map(|h| {
                    h.robots
                        .iter()
                        .map(|&i| spec.agents[i as usize].clone())
                        .collect()
                })
                .collect()
        });
        let bridges = hosted.len();
        let departures = departures(groups.iter().chain(&hosted));
        Ok(Self {
            // One per agent process, one per external robot and one per bridge to a host.
            publishers: groups.len() + popts.live.external.len() + bridges,
            groups,
            per_process,
            // A bridge, like an outside controller, wakes with iceoryx2 events; so does a run
            // whose processes do not all stay to the end (the doorbell counts processes).
            wake: if bridges > 0 || !departures.is_empty() {
                Wake::Events
            } else {
                popts.live.wake(popts.wake)
            },
            departures,
        })
    }
}

/// The processes (agent processes, then bridges) whose robots all fail during the run: `(step
/// of the last failure, index)`, in step order.
fn departures<'a>(groups: impl Iterator<Item = &'a Vec<AgentConfig>>) -> Vec<(u64, usize)> {
    let mut out: Vec<(u64, usize)> = groups
        .enumerate()
        .filter_map(|(i, g)| {
            g.iter()
                .map(|a| agents::schedule::fail_step(&a.events))
                .try_fold(0, |last, f| f.map(|s| s.max(last)))
                .map(|s| (s, i))
        })
        .collect();
    out.sort_unstable();
    out
}

/// The run's planned failures `(robot, step)`, for the plant.
fn failures(spec: &RunSpec) -> Vec<(u32, u64)> {
    spec.agents
        .iter()
        .filter_map(|a| agents::schedule::fail_step(&a.events).map(|s| (a.robot, s)))
        .collect()
}

/// Refuses a layout whose agent processes need more open files than the limit allows (about 7
/// descriptors per agent process in the orchestrator, measured 6.5, plus slack).
pub(super) fn check_open_files(processes: usize, limit: u64) -> Result<(), ProcessError> {
    let need = 7 * processes as u64 + 64;
    if limit < need {
        return Err(ProcessError::OpenFiles {
            processes,
            need,
            limit,
        });
    }
    Ok(())
}

/// The orchestrator's side of the run's shared memory. Fields drop in order: its ports first,
/// then the services, then the node.
pub(super) struct Ipc {
    /// Log records from the plant.
    pub log_sub: Subscriber<ipc::Service, [LogEntry], LogHeader>,
    /// Stall reports from the plant.
    pub stall_sub: Subscriber<ipc::Service, Stall, ()>,
    /// Every service of the run.
    pub sv: Services,
    _node: Node<ipc::Service>,
}

/// An iceoryx2 or doorbell error while setting up `what`.
pub(super) fn ipc_err(what: &str, e: impl std::fmt::Debug) -> ProcessError {
    ProcessError::Ipc {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

impl Ipc {
    /// Creates every service of a run of `n` robots under `prefix` with its limits, and the
    /// orchestrator's subscribers.
    pub fn create(
        prefix: &str,
        n: usize,
        layout: &Layout,
        popts: &ProcessOptions,
    ) -> Result<Self, ProcessError> {
        let ipc = |e: iox::IpcError| ipc_err("shared memory", e);
        let cfg = iox::config(prefix).map_err(ipc)?;
        let node = iox::node_without_signal_handling(&cfg, "orchestrator").map_err(ipc)?;
        let entry_bytes = std::mem::size_of::<LogEntry>() * n.max(1);
        let log_buffer = ((8usize << 20) / entry_bytes).clamp(16, 4096);
        let limits = Limits {
            agent_processes: layout.publishers,
            log_buffer,
            taps: popts.live.taps,
            outside_robots: popts.live.external.len(),
        };
        let sv = Services::create(&node, &limits).map_err(ipc)?;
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
        Ok(Self {
            log_sub,
            stall_sub,
            sv,
            _node: node,
        })
    }
}

/// The run's doorbell when it wakes by futex. Created before any child starts, so every child
/// inherits it; closed (and gone) when the last process of the run exits.
pub(super) fn doorbell(wake: Wake, prefix: &str) -> Result<Option<Doorbell>, ProcessError> {
    match wake {
        Wake::Futex => Ok(Some(
            Doorbell::create(prefix).map_err(|e| ipc_err("doorbell", e))?,
        )),
        Wake::Events => Ok(None),
    }
}

/// What the plant process is told on its standard input.
pub(super) fn plant_job(
    spec: &RunSpec,
    opts: &RunOptions,
    popts: &ProcessOptions,
    layout: &Layout,
    cpus: &CpuPlan,
    prefix: &str,
    doorbell_fd: Option<i32>,
    threads: super::PlantThreads,
) -> PlantJob {
    PlantJob {
        threads: threads.threads,
        worker_cpu: threads.worker_cpu,
        prefix: prefix.to_owned(),
        plant: spec.plant.clone(),
        steps: spec.steps,
        agent_processes: layout.publishers,
        stall_ms: (popts.step_deadline.as_millis() as u64 / 2).max(1),
        // Longer than the orchestrator waits for external controllers, so that its message, which
        // names the robots, is the one reported. An agent process of many robots takes longer to
        // read its job and set up (a million robots: tens of seconds in a loaded dev build).
        connect_timeout_ms: (30_000 + 20 * layout.groups.len() as u64 + spec.robots() as u64 / 10)
            .max(popts.live.external_timeout().as_millis() as u64 + 10_000),
        spin_us: popts.spin(),
        hot: hot(cpus, layout),
        doorbell_fd,
        timing_path: popts
            .timing_path
            .as_ref()
            .map(|p| p.to_string_lossy().into_owned()),
        external: popts.live.external.clone(),
        realtime: opts.realtime,
        pacing_path: opts
            .realtime
            .map(|_| pacing_path(&opts.out).to_string_lossy().into_owned()),
        failures: failures(spec),
    }
}

/// The plant's unyielding poll ([`PlantJob::hot`]): only when it is pinned and every commands
/// publisher is an agent process of this machine (an external controller or a bridge may need
/// the plant's CPU while it waits).
pub(super) fn hot(cpus: &CpuPlan, layout: &Layout) -> Option<(u32, u64)> {
    if cpus.plant.is_none() || layout.publishers != layout.groups.len() {
        return None;
    }
    let beside = (0..layout.groups.len())
        .filter(|&i| cpus.beside_plant(i))
        .count();
    Some((beside as u32, super::HOT_US))
}

/// Where the plant writes its pacing report (a hidden file of the run folder, read and removed
/// at the end).
pub(super) fn pacing_path(out: &Path) -> std::path::PathBuf {
    out.join(".pacing.json")
}

/// Starts the plant with `job`; its standard input stays open (closing it lets the plant end).
pub(super) fn start_plant(
    bin: &Launcher,
    job: &PlantJob,
    cpu: Option<usize>,
    running: &mut Running,
) -> Result<(), RunError> {
    let mut plant = spawn(bin, "plant".into(), cpu)?;
    let mut stdin = plant.child.stdin.take().expect("piped stdin");
    let job = serde_json::to_string(job).expect("a job always serialises");
    running.procs.push(plant);
    writeln!(stdin, "{job}").map_err(|source| ProcessError::Job {
        what: "plant",
        source,
    })?;
    running.plant_stdin = Some(stdin);
    Ok(())
}

/// Tells the plant who its own command publishers are (every agent process and bridge, with
/// their pids and robots), once they are all started: the second line of its standard input.
pub(super) fn tell_senders(
    running: &mut Running,
    layout: &Layout,
    remote: Option<&super::remote::RemotePlan>,
) -> Result<(), RunError> {
    use plant::senders::{Sender, Senders};
    let agents = layout
        .groups
        .iter()
        .map(|g| g.iter().map(|a| a.robot).collect());
    let bridges = remote
        .into_iter()
        .flat_map(|r| r.hosts.iter().map(|h| h.robots.clone()));
    let own = running.procs[1..]
        .iter()
        .zip(agents.chain(bridges))
        .map(|(p, robots)| Sender {
            pid: p.child.id(),
            robots,
            what: p.what.clone(),
        })
        .collect();
    let line = serde_json::to_string(&Senders { own }).expect("senders always serialise");
    let stdin = running
        .plant_stdin
        .as_mut()
        .expect("the plant's stdin is open");
    writeln!(stdin, "{line}").map_err(|source| {
        ProcessError::Job {
            what: "plant",
            source,
        }
        .into()
    })
}

/// What every agent process shares: the run's prefix, wake-up and polling budget.
pub(super) struct AgentCommon<'a> {
    /// The run's iceoryx2 prefix.
    pub prefix: &'a str,
    /// Robots of the run.
    pub robots: usize,
    /// Poll before blocking [us].
    pub spin_us: u64,
    /// The doorbell's descriptor, when the run wakes by futex.
    pub doorbell_fd: Option<i32>,
}

/// Starts one agent process per group of `layout`, each pinned as `cpus` says.
pub(super) fn start_agents(
    bin: &Launcher,
    layout: &Layout,
    common: &AgentCommon<'_>,
    cpus: &CpuPlan,
    running: &mut Running,
) -> Result<(), RunError> {
    for (i, g) in layout.groups.iter().enumerate() {
        let ids: Vec<u32> = g.iter().map(|a| a.robot).collect();
        let what = if ids.len() == 1 {
            format!("agent of robot {}", ids[0])
        } else {
            format!("agent of robots {}..={}", ids[0], ids[ids.len() - 1])
        };
        let mut p = spawn(bin, what, cpus.agent(i))?;
        let job = AgentJob {
            prefix: common.prefix.to_owned(),
            process: i,
            robots: g.clone(),
            n_robots: common.robots,
            spin_us: common.spin_us,
            doorbell_fd: common.doorbell_fd,
            agent_processes: layout.groups.len(),
            beside_plant: cpus.beside_plant(i),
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
    }
    Ok(())
}

/// Starts one bridge process per host of `r` (`formation __bridge`), each with its job on
/// standard input; supervised like an agent process.
pub(super) fn start_bridges(
    r: &super::remote::RemotePlan,
    spec: &RunSpec,
    prefix: &str,
    popts: &ProcessOptions,
    running: &mut Running,
) -> Result<(), RunError> {
    let bin = Launcher::this_binary(super::remote::BRIDGE_SUBCOMMAND)?;
    for h in &r.hosts {
        let robots: Vec<String> = h.robots.iter().map(ToString::to_string).collect();
        let what = format!(
            "bridge to {} ({}) of robot(s) {}",
            h.name,
            h.endpoint,
            robots.join(", ")
        );
        let mut p = spawn(&bin, what, None)?;
        let job = super::remote::bridge::job(
            h,
            spec,
            prefix,
            &r.secret,
            popts.step_deadline,
            popts.spin(),
        );
        let mut stdin = p.child.stdin.take().expect("piped stdin");
        running.procs.push(p);
        let job = serde_json::to_vec(&job).expect("a job always serialises");
        stdin.write_all(&job).map_err(|source| ProcessError::Job {
            what: "bridge",
            source,
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{CpuPlan, Layout, hot};
    use crate::process::{HOT_US, Wake};

    fn layout(groups: usize, publishers: usize) -> Layout {
        Layout {
            groups: vec![Vec::new(); groups],
            per_process: 1,
            publishers,
            wake: Wake::Futex,
            departures: Vec::new(),
        }
    }

    #[test]
    fn the_plant_polls_hot_after_the_agent_processes_on_its_cpu_and_only_when_all_are_local() {
        let pinned = CpuPlan {
            plant: Some(0),
            agents: vec![0, 0, 1, 1, 1],
        };
        assert_eq!(hot(&pinned, &layout(5, 5)), Some((2, HOT_US)));
        // Processes 5 and 6 wrap round to CPUs 0 and 0 (`agents[i % len]`).
        assert_eq!(hot(&pinned, &layout(7, 7)), Some((4, HOT_US)));
        // An external controller or a bridge to another host may need the plant's CPU.
        assert_eq!(hot(&pinned, &layout(5, 6)), None);
        // Unpinned (`--placement os`), nobody is known to be beside the plant.
        let os = CpuPlan {
            plant: None,
            agents: Vec::new(),
        };
        assert_eq!(hot(&os, &layout(5, 5)), None);
    }
}
