//! The multi-process run: the orchestrator's side of the lockstep and the supervision.
//!
//! The orchestrator creates every service with limits for the run, starts the plant and the agent
//! processes (found next to the `formation` binary), hands each its job on standard input, and
//! then only reads: the log records the plant publishes (into the [`LogSink`]), the stall reports,
//! and the exit status of its children. See `ARCHITECTURE.md` for the protocol.

use crate::run::{Progress, RunError, RunOptions, RunReport, close_run, open_run};
use crate::scenario::Loaded;
use crate::sink::Recorded;
use agents::process::AgentJob;
use ipc_types::iox::{self, Limits, Services};
use ipc_types::{LogEntry, plant_to_orchestrator::Stall};
use plant::process::PlantJob;
use std::io::Write;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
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
    /// Taps, prefix and external controllers (`crate::live`).
    pub live: crate::live::LiveArgs,
    /// Robots whose controllers run on other machines, one bridge process per host
    /// (`crate::remote`).
    pub remote: Option<crate::remote::RemotePlan>,
}

/// How the plant and the agent processes wake each other at every step (the data always travels
/// through iceoryx2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Wake {
    /// Futex words in a shared page (`ipc_types::doorbell`): one system call wakes every agent
    /// process, and only the last agent of a step wakes the plant.
    #[default]
    Futex,
    /// iceoryx2 events (Unix datagram sockets): one notification per agent process and step each
    /// way, waited on in a WaitSet.
    Events,
}

/// Default polling budget before a process blocks on its doorbell or event [us]. Measured with
/// `formation bench --reps 3` on 2 cores, doorbell, `spread` placement: 300 us gives 4.4x / 4.5x
/// / 3.2x the plain event lockstep at N = 3 / 10 / 50, against 2.5x / 2.2x / 2.1x when blocking
/// at once; the spin yields between polls, so it never keeps a runnable peer off its core.
pub const DEFAULT_SPIN_US: u64 = 300;

/// How many robots' controllers one agent process hosts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hosting {
    /// Exactly this many (the last process may host fewer).
    Fixed(usize),
    /// One per robot up to 64 robots; above, one agent process per CPU (N = 1,000 on 2 CPUs,
    /// pinned by the default placement: 3,600-4,200 steps/s, against 3,300-3,500 with two
    /// processes per CPU).
    Auto,
}

impl Hosting {
    /// Robots per agent process for `n` robots.
    pub fn per_process(self, n: usize) -> usize {
        match self {
            Hosting::Fixed(k) => k.clamp(1, n.max(1)),
            Hosting::Auto => {
                if n <= 64 {
                    1
                } else {
                    // The CPUs the processes are pinned to (affinity), as in [`Placement::plan`].
                    n.div_ceil(allowed_cpus().len().max(1))
                }
            }
        }
    }
}

impl std::str::FromStr for Hosting {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "auto" {
            return Ok(Hosting::Auto);
        }
        match s.parse::<usize>() {
            Ok(k) if k >= 1 => Ok(Hosting::Fixed(k)),
            _ => Err(format!("{s:?} is neither a count >= 1 nor `auto`")),
        }
    }
}

/// Where the plant and agent processes run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Placement {
    /// Let the OS place them. What `formation sweep --jobs 2` and more uses, and what to use for
    /// runs started side by side by hand: pinned runs at once would pile onto the same CPUs.
    Os,
    /// The plant and every agent on the last allowed CPU (the orchestrator stays unpinned): a
    /// wake-up on the same core costs about 3 us, across cores about 60 us here.
    OneCore,
    /// The plant on the first allowed CPU (the orchestrator may run there too), the agents spread
    /// over the others: the plant never queues behind agents that poll for the next step, and the
    /// agents take turns on their own cores.
    Split,
    /// The plant on the first allowed CPU, the agent processes dealt out over every allowed CPU
    /// (the plant's included) in contiguous blocks whose sizes differ by at most one, the
    /// smaller ones first, beside the plant; with more CPUs than agent processes, each process
    /// on a CPU of its own. Each core then runs the same share of agents every step, in a fixed
    /// order, and no process migrates: a migrated process starts with cold caches and TLB. The
    /// default: measured fastest here from N = 10 to N = 200 and on par at N = 3 (README,
    /// "Lockstep speed").
    #[default]
    Spread,
}

/// The CPUs this process may run on, in increasing order.
pub fn allowed_cpus() -> Vec<usize> {
    use rustix::thread::{CpuSet, sched_getaffinity};
    sched_getaffinity(None).map_or_else(
        |_| Vec::new(),
        |set| (0..CpuSet::MAX_CPU).filter(|&c| set.is_set(c)).collect(),
    )
}

/// The CPU of each process of a run under a placement.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CpuPlan {
    /// The plant's CPU, if pinned.
    pub plant: Option<usize>,
    /// The CPU of agent process i is `agents[i % agents.len()]`; empty: not pinned.
    pub agents: Vec<usize>,
}

impl CpuPlan {
    /// The CPU of agent process `i`, if pinned.
    pub fn agent(&self, i: usize) -> Option<usize> {
        (!self.agents.is_empty()).then(|| self.agents[i % self.agents.len()])
    }
}

impl Placement {
    /// Where each process goes, given the CPUs allowed (ascending) and the number of agent
    /// processes. Fewer than two CPUs: nothing is pinned.
    pub fn plan(self, cpus: &[usize], agent_processes: usize) -> CpuPlan {
        match (self, cpus) {
            (Placement::Os, _) | (_, [] | [_]) => CpuPlan {
                plant: None,
                agents: Vec::new(),
            },
            (Placement::OneCore, [.., last]) => CpuPlan {
                plant: Some(*last),
                agents: vec![*last],
            },
            (Placement::Split, [first, rest @ ..]) => CpuPlan {
                plant: Some(*first),
                agents: rest.to_vec(),
            },
            // A core of its own for every process when there are enough.
            (Placement::Spread, [first, rest @ ..]) if agent_processes <= rest.len() => CpuPlan {
                plant: Some(*first),
                agents: rest[..agent_processes].to_vec(),
            },
            (Placement::Spread, [first, ..]) => CpuPlan {
                plant: Some(*first),
                agents: (0..agent_processes)
                    .map(|i| cpus[(i * cpus.len() + cpus.len() - 1) / agent_processes])
                    .collect(),
            },
        }
    }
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
            live: crate::live::LiveArgs::default(),
            remote: None,
        }
    }
}

/// A process of the run and what it is.
struct Proc {
    child: Child,
    what: String,
    /// It has exited with success: an agent does so after the last step's states, which may be
    /// seen before the last log record is read.
    done: bool,
}

/// A unique iceoryx2 prefix for a run of this process: `fm_<pid>_<seq>_`.
fn unique_prefix() -> String {
    static SEQ: AtomicU64 = AtomicU64::new(0);
    format!(
        "fm_{}_{}_",
        std::process::id(),
        SEQ.fetch_add(1, Ordering::Relaxed)
    )
}

/// Folders where iceoryx2 keeps the files of a run: `/dev/shm`, and `/tmp/iceoryx2` with every
/// folder below it (node files sit in `/tmp/iceoryx2/nodes/<node id>/`).
fn iox_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![PathBuf::from("/dev/shm")];
    let mut todo = vec![(PathBuf::from("/tmp/iceoryx2"), 0)];
    while let Some((d, depth)) = todo.pop() {
        if depth < 4
            && let Ok(rd) = std::fs::read_dir(&d)
        {
            todo.extend(
                rd.flatten()
                    .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
                    .map(|e| (e.path(), depth + 1)),
            );
        }
        dirs.push(d);
    }
    dirs
}

/// Removes every iceoryx2 file whose name starts with `prefix`, and the node folders that this
/// leaves empty.
pub fn remove_files_with_prefix(prefix: &str) -> usize {
    remove_matching(|name| name.starts_with(prefix))
}

/// Removes every iceoryx2 file whose name `matches`, in one walk, and the node folders that this
/// leaves empty.
fn remove_matching(mut matches: impl FnMut(&str) -> bool) -> usize {
    let mut removed = 0;
    for d in iox_dirs() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        let mut any = false;
        for e in rd.flatten() {
            if matches(&e.file_name().to_string_lossy())
                && e.file_type().is_ok_and(|t| !t.is_dir())
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
                any = true;
            }
        }
        // Only a node folder that held our files, and only when nothing else is left in it
        // (remove_dir fails on a folder that is not empty).
        if any && d.parent().is_some_and(|p| p.ends_with("nodes")) {
            let _ = std::fs::remove_dir(&d);
        }
    }
    removed
}

fn pid_alive(pid: i32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}

/// Removes the files of earlier runs whose orchestrator is dead (after a `kill -9`, say), so a new
/// run starts clean. Returns how many files were removed.
pub fn remove_stale_runs() -> usize {
    let mut alive = std::collections::HashMap::<i32, bool>::new();
    remove_matching(|name| {
        let mut parts = name.splitn(4, '_');
        if let (Some("fm"), Some(pid), Some(seq), Some(_)) =
            (parts.next(), parts.next(), parts.next(), parts.next())
            && let Ok(pid) = pid.parse::<i32>()
            && !seq.is_empty()
            && seq.chars().all(|c| c.is_ascii_digit())
        {
            !*alive.entry(pid).or_insert_with(|| pid_alive(pid))
        } else {
            false
        }
    })
}

/// Raises the soft open-file limit to the hard limit; returns the new soft limit.
pub fn raise_nofile_limit() -> u64 {
    use rustix::process::{Resource, Rlimit, getrlimit, setrlimit};
    let lim = getrlimit(Resource::Nofile);
    let cur = lim.current.unwrap_or(u64::MAX);
    match lim.maximum {
        Some(max) if cur < max => {
            let want = Rlimit {
                current: Some(max),
                maximum: Some(max),
            };
            if setrlimit(Resource::Nofile, want).is_ok() {
                max
            } else {
                cur
            }
        }
        // No hard limit: as many as the soft one (or unlimited).
        _ => cur,
    }
}

fn describe_exit(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s} ({})", signal_name(s)),
        _ => "ended".into(),
    }
}

fn signal_name(s: i32) -> &'static str {
    use signal_hook::consts::signal;
    match s {
        signal::SIGKILL => "SIGKILL",
        signal::SIGTERM => "SIGTERM",
        signal::SIGSEGV => "SIGSEGV",
        signal::SIGABRT => "SIGABRT",
        signal::SIGINT => "SIGINT",
        signal::SIGBUS => "SIGBUS",
        signal::SIGFPE => "SIGFPE",
        _ => "signal",
    }
}

fn bin_dir(opts: &ProcessOptions) -> Result<PathBuf, RunError> {
    if let Some(d) = &opts.bin_dir {
        return Ok(d.clone());
    }
    let exe = std::env::current_exe()
        .map_err(|e| RunError::Process(format!("cannot locate the formation binary: {e}")))?;
    Ok(exe
        .parent()
        .map(std::path::Path::to_path_buf)
        .unwrap_or_default())
}

/// How to start one kind of process: its own binary, or (when that binary is missing, as after a
/// bare `cargo run`) the `formation` binary itself with a hidden subcommand.
#[derive(Debug, Clone)]
struct Launcher {
    program: PathBuf,
    arg: Option<&'static str>,
}

impl Launcher {
    fn find(dir: &std::path::Path, name: &'static str, fallback: bool) -> Result<Self, RunError> {
        let own = dir.join(name);
        if own.exists() {
            return Ok(Self {
                program: own,
                arg: None,
            });
        }
        let exe = std::env::current_exe().ok().filter(|_| fallback);
        match exe {
            Some(program) => Ok(Self {
                program,
                arg: Some(if name == "plant" {
                    crate::cli::PLANT_SUBCOMMAND
                } else {
                    crate::cli::AGENT_SUBCOMMAND
                }),
            }),
            None => Err(RunError::Process(format!(
                "{} not found; build the workspace (`cargo build --release`) so plant and agent \
                 sit next to formation",
                own.display()
            ))),
        }
    }
}

fn spawn(bin: &Launcher, prefix: &str, what: String, cpu: Option<usize>) -> Result<Proc, RunError> {
    let mut cmd = Command::new(&bin.program);
    cmd.args(bin.arg);
    if let Some(c) = cpu {
        cmd.env(iox::CPU_ENV, c.to_string());
    }
    let child = cmd
        .env(iox::PARENT_PID_ENV, std::process::id().to_string())
        .env(iox::PREFIX_ENV, prefix)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        // Its own process group: a Ctrl-C in the terminal reaches only the orchestrator, which
        // then stops the run in order and keeps the log.
        .process_group(0)
        .spawn()
        .map_err(|e| {
            RunError::Process(format!(
                "cannot start {} ({what}): {e}; build it with `cargo build --release`",
                bin.program.display()
            ))
        })?;
    Ok(Proc {
        child,
        what,
        done: false,
    })
}

/// Everything the orchestrator holds while a multi-process run is on; dropping it kills and reaps
/// every child and removes the run's iceoryx2 files, whatever happened.
struct Running {
    procs: Vec<Proc>,
    plant_stdin: Option<ChildStdin>,
    prefix: String,
}

impl Running {
    fn kill_all(&mut self) {
        for p in &mut self.procs {
            let _ = p.child.kill();
        }
        for p in &mut self.procs {
            let _ = p.child.wait();
        }
        self.procs.clear();
    }

    /// The first child that has exited, without waiting.
    /// The first child that has failed (exited without success), without waiting. A child that
    /// exited with success is marked done and not reported.
    fn failed(&mut self) -> Option<(usize, std::process::ExitStatus)> {
        for (i, p) in self.procs.iter_mut().enumerate().filter(|(_, p)| !p.done) {
            if let Ok(Some(s)) = p.child.try_wait() {
                if !s.success() {
                    return Some((i, s));
                }
                p.done = true;
            }
        }
        None
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.plant_stdin = None;
        self.kill_all();
        remove_files_with_prefix(&self.prefix);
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
    let remote = popts.remote.as_ref();
    let mut internal = crate::live::internal_agents(spec, &popts.live)?;
    internal.retain(|a| !remote.is_some_and(|r| r.is_remote(a.robot)));
    let groups: Vec<Vec<agents::AgentConfig>> = internal.chunks(k).map(<[_]>::to_vec).collect();
    let bridges = remote.map_or(0, |r| r.hosts.len());
    // Commands publishers the plant waits for: one per agent process, one per external robot and
    // one per bridge to another machine.
    let publishers = groups.len() + popts.live.external.len() + bridges;
    // A bridge, like an outside controller, wakes with iceoryx2 events.
    let wake = if bridges > 0 {
        Wake::Events
    } else {
        popts.live.wake(popts.wake)
    };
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
        return Err(RunError::Process(format!(
            "{} agent processes need about {need} open files but the limit is {nofile}; \
             raise it (`ulimit -n {need}` or /etc/security/limits.conf) or host several robots \
             per process with --agents-per-process",
            groups.len()
        )));
    }
    let prefix = match &popts.live.iox_prefix {
        Some(p) => {
            crate::live::claim_prefix(p)?;
            p.clone()
        }
        None => unique_prefix(),
    };
    let mut running = Running {
        procs: Vec::new(),
        plant_stdin: None,
        prefix: prefix.clone(),
    };
    let ipc = |e: iox::IpcError| RunError::Process(e.to_string());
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
        .map_err(|e| RunError::Process(format!("log subscriber: {e:?}")))?;
    let stall_sub = sv
        .stall
        .subscriber_builder()
        .create()
        .map_err(|e| RunError::Process(format!("stall subscriber: {e:?}")))?;

    // Created before any child starts, so every child inherits it; closed (and gone) when the
    // last process of the run exits.
    let bell = match wake {
        Wake::Futex => Some(
            ipc_types::doorbell::Doorbell::create(&prefix)
                .map_err(|e| RunError::Process(e.to_string()))?,
        ),
        Wake::Events => None,
    };
    let doorbell_fd = bell.as_ref().map(ipc_types::doorbell::Doorbell::fd);

    let mut sink = open_run(loaded, opts)?;
    let info = crate::live::IpcInfo {
        prefix: &prefix,
        wake,
        step_deadline: popts.step_deadline,
        agent_processes: groups.len(),
        live: &popts.live,
        realtime: opts.realtime,
    };
    crate::live::write_ipc_json(&opts.out, spec, &info)?;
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
    let mut plant = spawn(&plant_bin, &prefix, "plant".into(), cpus.plant)?;
    let mut stdin = plant.child.stdin.take().expect("piped stdin");
    let job = serde_json::to_string(&plant_job).expect("a job always serialises");
    running.procs.push(plant);
    writeln!(stdin, "{job}").map_err(|e| RunError::Process(format!("plant job: {e}")))?;
    running.plant_stdin = Some(stdin);
    for (i, g) in groups.iter().enumerate() {
        let ids: Vec<u32> = g.iter().map(|a| a.robot).collect();
        let what = if ids.len() == 1 {
            format!("agent of robot {}", ids[0])
        } else {
            format!("agent of robots {}..={}", ids[0], ids[ids.len() - 1])
        };
        let mut p = spawn(&agent_bin, &prefix, what, cpus.agent(i))?;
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
        stdin
            .write_all(&job)
            .map_err(|e| RunError::Process(format!("agent job: {e}")))?;
        drop(stdin);
    }

    if let Some(r) = remote {
        spawn_bridges(r, spec, &prefix, popts, &mut running)?;
    }
    crate::signals::set_children(running.procs.iter().map(|p| p.child.id() as i32).collect());
    let mut resumed = crate::signals::resumed_count();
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
                    failure = Some(RunError::Process(format!("log receive: {e:?}")));
                    break 'outer;
                }
            };
            let step = sample.user_header().step;
            if step != next {
                failure = Some(RunError::Process(format!(
                    "log record of step {step} arrived when step {next} was due"
                )));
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
            failure = Some(RunError::Process(format!(
                "{what} {} at step {next}; the log holds steps 0..{next}",
                describe_exit(status)
            )));
            break;
        }
        let limit = if next == 0 { startup_grace } else { step_limit };
        if next == 0
            && last_progress.elapsed() > popts.live.external_timeout()
            && let Some(m) = crate::live::not_connected(
                &popts.live,
                crate::live::commands_publishers(&sv),
                publishers,
            )
        {
            failure = Some(RunError::Process(m));
            break;
        }
        if last_progress.elapsed() > limit {
            let who = match last_stall {
                Some(s) if s.step == next => {
                    let ids: Vec<String> = s
                        .robots
                        .iter()
                        .filter(|&&r| r != u32::MAX)
                        .map(ToString::to_string)
                        .collect();
                    format!(
                        "robot(s) {} sent no command for step {next} within {:?} ({} missing)",
                        ids.join(", "),
                        limit,
                        s.missing
                    )
                }
                _ => format!("the plant made no progress on step {next} within {limit:?}"),
            };
            failure = Some(RunError::Process(format!(
                "{who}; the log holds steps 0..{next}"
            )));
            break;
        }
        if stop() {
            failure = Some(RunError::Interrupted {
                step: next,
                signal: crate::signals::stop_signal(),
            });
            break;
        }
        if crate::signals::resumed_count() != resumed {
            // The run was suspended (Ctrl-Z): the pause is not a hang.
            resumed = crate::signals::resumed_count();
            last_progress = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    progress.finish();
    crate::signals::set_children(Vec::new());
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
                            RunError::Process(format!(
                                "{} {} after the run",
                                p.what,
                                describe_exit(s)
                            ))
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
    summary.processes = Some(crate::metrics::ProcessLayout {
        agent_processes: groups.len(),
        robots_per_process: k,
        hosting: match popts.agents_per_process {
            Hosting::Auto => "auto".into(),
            Hosting::Fixed(_) => "fixed".into(),
        },
        plant_cpu: cpus.plant,
        agent_cpus: cpus.agents.clone(),
        hosts: remote.map_or_else(Vec::new, crate::remote::layout),
    });
    close_run(loaded, opts, summary, divergence, wall)
}

/// Starts one bridge process per host (`formation __bridge`), each with its job on stdin.
fn spawn_bridges(
    r: &crate::remote::RemotePlan,
    spec: &crate::spec::RunSpec,
    prefix: &str,
    popts: &ProcessOptions,
    running: &mut Running,
) -> Result<(), RunError> {
    let bin = Launcher {
        program: std::env::current_exe()
            .map_err(|e| RunError::Process(format!("cannot locate the formation binary: {e}")))?,
        arg: Some(crate::remote::BRIDGE_SUBCOMMAND),
    };
    for h in &r.hosts {
        let what = format!(
            "bridge to {} ({}) of robot(s) {}",
            h.name,
            h.endpoint,
            h.robots
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        );
        let mut p = spawn(&bin, prefix, what, None)?;
        let job = crate::remote::bridge::job(
            h,
            spec,
            prefix,
            &r.secret,
            popts.step_deadline,
            popts.spin_us,
        );
        let mut stdin = p.child.stdin.take().expect("piped stdin");
        running.procs.push(p);
        stdin
            .write_all(&serde_json::to_vec(&job).expect("a job always serialises"))
            .map_err(|e| RunError::Process(format!("bridge job: {e}")))?;
    }
    Ok(())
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
    serde_json::from_str(&text).map_err(|e| RunError::Process(format!("pacing report: {e}")))
}

#[cfg(test)]
mod tests {
    use super::{CpuPlan, Hosting, Placement};

    #[test]
    fn auto_hosting_is_one_process_per_robot_up_to_64_then_one_per_cpu() {
        let cpus = super::allowed_cpus().len().max(1);
        assert_eq!(Hosting::Auto.per_process(3), 1);
        assert_eq!(Hosting::Auto.per_process(64), 1);
        assert_eq!(Hosting::Auto.per_process(1000), 1000_usize.div_ceil(cpus));
        assert_eq!(Hosting::Fixed(4).per_process(10), 4);
        assert_eq!(Hosting::Fixed(40).per_process(10), 10);
        assert_eq!("auto".parse::<Hosting>(), Ok(Hosting::Auto));
        assert!("0".parse::<Hosting>().is_err());
    }

    #[test]
    fn placements_pin_as_documented() {
        let none = CpuPlan {
            plant: None,
            agents: vec![],
        };
        assert_eq!(Placement::Os.plan(&[0, 1], 5), none);
        assert_eq!(Placement::Split.plan(&[3], 5), none);
        assert_eq!(Placement::Spread.plan(&[3], 5), none);
        let one = Placement::OneCore.plan(&[0, 1], 5);
        assert_eq!(
            (one.plant, one.agent(0), one.agent(7)),
            (Some(1), Some(1), Some(1))
        );
        let spread = Placement::Spread.plan(&[0, 1], 5);
        assert_eq!(spread.plant, Some(0));
        assert_eq!(
            (0..5).map(|i| spread.agent(i)).collect::<Vec<_>>(),
            [Some(0), Some(0), Some(1), Some(1), Some(1)]
        );
        let own = Placement::Spread.plan(&[0, 1, 2, 3, 4, 5, 6, 7], 3);
        assert_eq!((own.plant, own.agents), (Some(0), vec![1, 2, 3]));
        let spread = Placement::Spread.plan(&[0, 1], 1);
        assert_eq!((spread.plant, spread.agents), (Some(0), vec![1]));
        let spread = Placement::Spread.plan(&[2, 4, 6], 50);
        let on = |c| (0..50).filter(|&i| spread.agent(i) == Some(c)).count();
        assert_eq!((on(2), on(4), on(6)), (16, 17, 17));
        let split = Placement::Split.plan(&[2, 4, 6], 4);
        assert_eq!(split.plant, Some(2));
        assert_eq!(
            (0..4).map(|i| split.agent(i)).collect::<Vec<_>>(),
            [Some(4), Some(6), Some(4), Some(6)]
        );
    }
}
