//! What a run will take of the machine, estimated before anything starts, against what the
//! machine has: a run that cannot fit is refused up front (exit 2) with the figure and the limit,
//! instead of aborting in an allocation, filling the disk or failing to fork half-way.
//!
//! The estimate ([`Needs::of`]) is pure; [`Machine::probe`] reads the machine's figures and
//! [`check`] does both. For a run of `N` robots over `S` steps written every `K`-th step:
//! ```text
//! memory    = sum over followers f with an impaired link of (max(delay_f, max_delay_f) + 1) * 72 B
//!             (the receive ring, agents::link::LinkReceiver::buffer_bytes)
//!           + P * PROCESS_BYTES                 (P processes besides the orchestrator)
//!           + N * ROBOT_BYTES                   (every process's per-robot state and the
//!                                                run's shared memory, per robot)
//! log.bin   = HEADER_BYTES + ROBOT_HEADER_BYTES * N      (JSON header, an upper bound)
//!           + R * (8 + 152 N)                   (R records of a step number and N entries)
//!   R       = floor(S / K) + 1 + [S mod K != 0]  (steps 0, K, 2K, .. and always the last, S)
//! processes = 1 plant + ceil(N / robots per agent process)    (0 for --in-process)
//! ```
//! Memory is compared with `MemAvailable` of `/proc/meminfo` (and the cgroup's `memory.max`
//! minus `memory.current` when lower), the log with the space free to unprivileged users on the
//! filesystem of `--out` (`statvfs`: `f_bavail * f_frsize`, plus a `log.bin` already there, which
//! the run replaces), the processes with the room left under the kernel's `pid_max` and
//! `threads-max` and, for a user other than root, `RLIMIT_NPROC`.
//!
//! [`check_out`] also refuses an `--out` the run could not write in (an existing file, a path
//! under a file, `/dev/null`, a read-only or forbidden folder), naming the path; it writes
//! nothing.

use std::fmt;
use std::path::{Path, PathBuf};

use agents::Role;
use agents::link::LinkReceiver;

use crate::record::log::ENTRY_BYTES;
use crate::spec::RunSpec;

/// Memory of a plant or agent process besides its link buffers [bytes]: an allowance for its
/// resident set with iceoryx2's mappings (an estimate, not yet measured against `VmRSS`).
pub const PROCESS_BYTES: u64 = 4 << 20;

/// Memory a run takes per robot, over all its processes together [bytes]: the plant's and the
/// agents' state, the shared-memory slices of states, commands and the log service, and the
/// orchestrator's metrics. Measured: the proportional set size (`Pss`) of every process of a
/// multi-process run summed, sampled every 0.5 s, was 73 MiB at N = 10,000 and 540 MiB at
/// N = 100,000 (`chain-100 --followers 99999 --log-every 1000 --no-plots`), 5.4 kB per robot
/// between the two; this allowance rounds that up.
pub const ROBOT_BYTES: u64 = 8 << 10;

/// Bytes of the log's JSON header without its robots (an upper bound).
pub const HEADER_BYTES: u64 = 4096;

/// Bytes the log's JSON header takes per robot (parent and slot; an upper bound).
pub const ROBOT_HEADER_BYTES: u64 = 128;

/// What a run takes, from its spec alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Needs {
    /// Bytes of every follower's link receive ring together.
    pub link_bytes: u128,
    /// Followers whose link has a receive ring (an impaired link).
    pub rings: usize,
    /// The largest ring, in slots.
    pub largest_ring: u64,
    /// Bytes of the processes besides their rings (`processes * PROCESS_BYTES`).
    pub process_bytes: u128,
    /// Bytes per robot over the whole run (`N * ROBOT_BYTES`).
    pub robot_bytes: u128,
    /// Records of the log.
    pub records: u128,
    /// Bytes of one record, `8 + 152 N`.
    pub record_bytes: u64,
    /// Bytes of the whole log (header bound included).
    pub log_bytes: u128,
    /// Processes the run starts: the plant and the agent processes (0 in-process).
    pub processes: u64,
}

impl Needs {
    /// The needs of `spec` written every `log_every`-th step by a run that starts
    /// `agent_processes` agent processes and a plant (`None`: in-process, no process).
    pub fn of(spec: &RunSpec, log_every: u64, agent_processes: Option<usize>) -> Self {
        let (mut link_bytes, mut rings, mut largest_ring) = (0u128, 0usize, 0u64);
        for a in &spec.agents {
            if matches!(a.role, Role::Follower { .. }) && !a.link.is_ideal() {
                link_bytes += LinkReceiver::buffer_bytes(&a.link);
                rings += 1;
                largest_ring = largest_ring.max(LinkReceiver::ring_slots(&a.link));
            }
        }
        let processes = agent_processes.map_or(0, |m| m as u64 + 1);
        let n = spec.robots() as u64;
        let k = log_every.max(1);
        let records = u128::from(spec.steps / k) + 1 + u128::from(!spec.steps.is_multiple_of(k));
        let record_bytes = 8 + ENTRY_BYTES as u64 * n;
        Self {
            link_bytes,
            rings,
            largest_ring,
            process_bytes: u128::from(processes) * u128::from(PROCESS_BYTES),
            robot_bytes: u128::from(n) * u128::from(ROBOT_BYTES),
            records,
            record_bytes,
            log_bytes: u128::from(HEADER_BYTES + ROBOT_HEADER_BYTES * n)
                + records * u128::from(record_bytes),
            processes,
        }
    }

    /// The needs of a sweep of `points` run `jobs` at a time, every log kept: the memory and
    /// processes of the `jobs` largest runs at once, the disk of all logs together. The points
    /// share one scenario, so their records have one size.
    pub fn of_sweep(points: &[Needs], jobs: usize) -> Self {
        let jobs = jobs.clamp(1, points.len().max(1));
        let widest = points
            .iter()
            .max_by_key(|n| n.memory_bytes())
            .copied()
            .unwrap_or_default();
        let at_once = jobs as u128;
        Self {
            link_bytes: widest.link_bytes * at_once,
            process_bytes: widest.process_bytes * at_once,
            robot_bytes: widest.robot_bytes * at_once,
            processes: widest.processes * jobs as u64,
            records: points.iter().map(|n| n.records).sum(),
            log_bytes: points.iter().map(|n| n.log_bytes).sum(),
            ..widest
        }
    }

    /// Memory of the run besides the orchestrator's own [bytes].
    pub fn memory_bytes(&self) -> u128 {
        self.link_bytes + self.process_bytes + self.robot_bytes
    }
}

/// What the machine has; `None` where it could not be read (that limit is then not checked).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Machine {
    /// Memory available to the run [bytes].
    pub memory: Option<u64>,
    /// Free space for the log on the filesystem of `--out` [bytes].
    pub disk: Option<u64>,
    /// Processes that may still be started.
    pub processes: Option<u64>,
}

/// A run that does not fit, or an `--out` it cannot write in.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    /// Link buffers and processes need more memory than is available.
    #[error(
        "not enough memory: the run needs {} ({} for the receive buffers of {rings} links, the \
         largest {largest_ring} slots of 72 B = one per step of delay, {} for its \
         processes and {} for its {robots} robots), only {} is available; use fewer robots, \
         shorten the latency or the duration, or raise dt",
        bytes(*.need), bytes(*.links), bytes(*.procs), bytes(*.per_robot),
        bytes(u128::from(*.have))
    )]
    Memory {
        /// Bytes needed.
        need: u128,
        /// Bytes of the link buffers.
        links: u128,
        /// Bytes of the processes.
        procs: u128,
        /// Bytes of the robots' state and shared memory (`N * ROBOT_BYTES`).
        per_robot: u128,
        /// Robots of the run.
        robots: u64,
        /// Links with a buffer.
        rings: usize,
        /// The largest buffer [slots].
        largest_ring: u64,
        /// Bytes available.
        have: u64,
    },
    /// The log does not fit on the filesystem of `--out`.
    #[error(
        "not enough disk space: {} would take {} ({records} records of {record_bytes} B at \
         --log-every {log_every}), only {} is free on its filesystem; raise --log-every, shorten \
         the duration or write elsewhere with --out",
        .log.display(), bytes(*.need), bytes(u128::from(*.have))
    )]
    Disk {
        /// The log file.
        log: PathBuf,
        /// Bytes needed.
        need: u128,
        /// Records.
        records: u128,
        /// Bytes of one record.
        record_bytes: u64,
        /// `--log-every`.
        log_every: u64,
        /// Bytes free.
        have: u64,
    },
    /// More processes than the system lets this user start.
    #[error(
        "too many processes: the run starts {need} (a plant and {} agent processes), the system \
         has room for {have} more; host more robots per process with --agents-per-process, or \
         run --in-process",
        .need - 1
    )]
    Processes {
        /// Processes needed.
        need: u64,
        /// Processes that may still be started.
        have: u64,
    },
    /// `--out` is not a folder the run can create or write in.
    #[error("--out {}: {why}", .out.display())]
    Out {
        /// The `--out` path as given.
        out: PathBuf,
        /// What is wrong.
        why: String,
    },
}

/// `x` bytes in decimal units with three significant figures: `144 GB`, `3.10 MB`, `512 B`.
pub fn bytes(x: u128) -> String {
    const UNITS: [&str; 7] = ["kB", "MB", "GB", "TB", "PB", "EB", "ZB"];
    if x < 1000 {
        return format!("{x} B");
    }
    let mut v = x as f64 / 1000.0;
    let mut u = 0;
    while v >= 999.5 && u + 1 < UNITS.len() {
        v /= 1000.0;
        u += 1;
    }
    let decimals = if v >= 99.95 {
        0
    } else if v >= 9.995 {
        1
    } else {
        2
    };
    format!("{v:.decimals$} {}", UNITS[u])
}

/// Compares `needs` with `machine`; the first limit exceeded. `log` is the log file's path.
pub fn compare(
    needs: &Needs,
    machine: &Machine,
    log: &Path,
    log_every: u64,
) -> Result<(), LimitError> {
    if let Some(have) = machine.memory
        && needs.memory_bytes() > u128::from(have)
    {
        return Err(LimitError::Memory {
            need: needs.memory_bytes(),
            links: needs.link_bytes,
            procs: needs.process_bytes,
            per_robot: needs.robot_bytes,
            robots: (needs.robot_bytes / u128::from(ROBOT_BYTES)) as u64,
            rings: needs.rings,
            largest_ring: needs.largest_ring,
            have,
        });
    }
    if let Some(have) = machine.disk
        && needs.log_bytes > u128::from(have)
    {
        return Err(LimitError::Disk {
            log: log.to_path_buf(),
            need: needs.log_bytes,
            records: needs.records,
            record_bytes: needs.record_bytes,
            log_every,
            have,
        });
    }
    if let Some(have) = machine.processes
        && needs.processes > have
    {
        return Err(LimitError::Processes {
            need: needs.processes,
            have,
        });
    }
    Ok(())
}

/// Checks that the run of `spec` into `out` fits the machine, before anything is started or
/// written: `--out` first ([`check_out`]), then memory, disk and processes ([`compare`]).
/// `agent_processes` is `None` for an in-process run.
pub fn check(
    spec: &RunSpec,
    out: &Path,
    log_every: u64,
    agent_processes: Option<usize>,
) -> Result<(), LimitError> {
    let existing = check_out(out)?;
    let needs = Needs::of(spec, log_every, agent_processes);
    let log = out.join("log.bin");
    let machine = Machine::probe(&existing, &log, needs.processes > 0);
    compare(&needs, &machine, &log, log_every)
}

/// Checks, like [`check`], that a sweep of `specs` into `out`, run `jobs` at a time with
/// `agent_processes` each (`None`: in-process), fits the machine.
pub fn check_sweep(
    specs: &[&RunSpec],
    out: &Path,
    log_every: u64,
    jobs: usize,
    agent_processes: Option<usize>,
) -> Result<(), LimitError> {
    let existing = check_out(out)?;
    let points: Vec<Needs> = specs
        .iter()
        .map(|s| Needs::of(s, log_every, agent_processes))
        .collect();
    let needs = Needs::of_sweep(&points, jobs);
    let logs = out.join("runs");
    let machine = Machine::probe(&existing, &logs, needs.processes > 0);
    compare(&needs, &machine, &logs, log_every)
}

/// Checks that the run can create `out` (or write in it, when it is a folder already) without
/// writing anything; the nearest folder of `out` that exists.
pub fn check_out(out: &Path) -> Result<PathBuf, LimitError> {
    let bad = |why: String| LimitError::Out {
        out: out.to_path_buf(),
        why,
    };
    let mut p = out.to_path_buf();
    loop {
        match std::fs::metadata(&p) {
            Ok(m) if m.is_dir() => break,
            Ok(_) if p == out => return Err(bad("exists and is not a folder".into())),
            Ok(_) => {
                return Err(bad(format!(
                    "{} is not a folder, so nothing can be created under it",
                    p.display()
                )));
            }
            // ENOTDIR: a component is a file, found as such one level up.
            Err(e)
                if e.kind() == std::io::ErrorKind::NotFound
                    || e.raw_os_error() == Some(rustix::io::Errno::NOTDIR.raw_os_error()) =>
            {
                p = match p.parent() {
                    Some(q) if !q.as_os_str().is_empty() => q.to_path_buf(),
                    _ => PathBuf::from("."),
                };
            }
            Err(e) => return Err(bad(format!("cannot look at {}: {e}", p.display()))),
        }
    }
    let read_only = rustix::fs::statvfs(&p)
        .is_ok_and(|s| s.f_flag.contains(rustix::fs::StatVfsMountFlags::RDONLY));
    if read_only {
        return Err(bad(format!("{} is on a read-only filesystem", p.display())));
    }
    if let Err(e) = rustix::fs::access(
        &p,
        rustix::fs::Access::WRITE_OK | rustix::fs::Access::EXEC_OK,
    ) {
        let e = std::io::Error::from(e);
        return Err(bad(format!("cannot write in {}: {e}", p.display())));
    }
    Ok(p)
}

impl Machine {
    /// The machine's figures: memory, free space for `log` on the filesystem of the folder
    /// `existing`, and (when `processes`) the room for more processes.
    pub fn probe(existing: &Path, log: &Path, processes: bool) -> Self {
        let disk = rustix::fs::statvfs(existing).ok().map(|s| {
            let replaced = std::fs::metadata(log).map_or(0, |m| m.len());
            s.f_bavail
                .saturating_mul(s.f_frsize)
                .saturating_add(replaced)
        });
        Self {
            memory: available_memory(),
            disk,
            processes: if processes { process_room() } else { None },
        }
    }
}

/// `MemAvailable` [bytes], lowered to the room left in this process's cgroup (v2) if less.
fn available_memory() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb: u64 = meminfo
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    let mut have = kb.saturating_mul(1024);
    let cgroup = std::fs::read_to_string("/proc/self/cgroup").ok();
    if let Some(rel) = cgroup
        .as_deref()
        .and_then(|c| c.lines().find_map(|l| l.strip_prefix("0::")))
    {
        let dir = Path::new("/sys/fs/cgroup").join(rel.trim_start_matches('/'));
        let read = |f: &str| -> Option<u64> {
            std::fs::read_to_string(dir.join(f))
                .ok()?
                .trim()
                .parse()
                .ok()
        };
        if let (Some(max), Some(cur)) = (read("memory.max"), read("memory.current")) {
            have = have.min(max.saturating_sub(cur));
        }
    }
    Some(have)
}

/// Processes that may still be started: the room under `pid_max` and `threads-max` (the tasks
/// running now from `/proc/loadavg`) and, unless root, under `RLIMIT_NPROC` (this user's
/// tasks counted in `/proc`).
fn process_room() -> Option<u64> {
    let read = |p: &str| -> Option<u64> { std::fs::read_to_string(p).ok()?.trim().parse().ok() };
    let loadavg = std::fs::read_to_string("/proc/loadavg").ok()?;
    let tasks: u64 = loadavg
        .split_whitespace()
        .nth(3)?
        .split_once('/')?
        .1
        .parse()
        .ok()?;
    let kernel = read("/proc/sys/kernel/pid_max")?.min(read("/proc/sys/kernel/threads-max")?);
    let mut room = kernel.saturating_sub(tasks);
    let uid = rustix::process::getuid();
    if !uid.is_root()
        && let Some(limit) = rustix::process::getrlimit(rustix::process::Resource::Nproc).current
    {
        room = room.min(limit.saturating_sub(user_tasks(uid.as_raw())));
    }
    Some(room)
}

/// Tasks (threads) of the user `uid`, as `RLIMIT_NPROC` counts them.
fn user_tasks(uid: u32) -> u64 {
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return 0;
    };
    let mut n = 0;
    for e in rd.flatten() {
        let Ok(status) = std::fs::read_to_string(e.path().join("status")) else {
            continue;
        };
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
        };
        if field("Uid:") == Some(u64::from(uid)) {
            n += field("Threads:").unwrap_or(1);
        }
    }
    n
}

impl fmt::Display for Needs {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "memory {}, log {}, {} processes",
            bytes(self.memory_bytes()),
            bytes(self.log_bytes),
            self.processes
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Overrides, resolve};

    fn spec(name: &str, ov: &Overrides) -> RunSpec {
        resolve(name, ov).unwrap().spec
    }

    #[test]
    fn bytes_are_printed_with_three_significant_figures() {
        assert_eq!(bytes(512), "512 B");
        assert_eq!(bytes(1000), "1.00 kB");
        assert_eq!(bytes(3_104_000), "3.10 MB");
        assert_eq!(bytes(144_000_000_072), "144 GB");
        assert_eq!(bytes(999_600), "1.00 MB");
        let max = bytes(u128::MAX);
        assert!(
            max.starts_with("3402823669") && max.ends_with(" ZB"),
            "{max}"
        );
    }

    #[test]
    fn the_log_holds_every_kth_step_and_the_last() {
        let ov = Overrides {
            duration: Some(1.0),
            dt: Some(0.1),
            ..Overrides::default()
        };
        let s = spec("paper-line", &ov);
        assert_eq!((s.steps, s.robots()), (10, 3));
        // Steps 0..=10: 11 records; every 3rd: 0, 3, 6, 9 and the last, 10.
        for (k, records) in [(1, 11), (3, 5), (5, 3), (10, 2), (11, 2), (1000, 2)] {
            let n = Needs::of(&s, k, None);
            assert_eq!(n.records, records, "log_every {k}");
            assert_eq!(n.record_bytes, 8 + 3 * 152);
            assert_eq!(n.log_bytes, 4096 + 3 * 128 + records * 464);
        }
    }

    #[test]
    fn a_million_robots_need_8_gb_and_are_refused_where_less_is_available() {
        let ov = Overrides {
            followers: Some(999_999),
            duration: Some(0.01),
            ..Overrides::default()
        };
        let s = spec("chain-100", &ov);
        assert_eq!(s.robots(), 1_000_000);
        let n = Needs::of(&s, 1000, Some(2));
        assert_eq!(n.robot_bytes, 1_000_000 * u128::from(ROBOT_BYTES));
        let small = Machine {
            memory: Some(4_000_000_000),
            disk: Some(u64::MAX),
            processes: Some(100),
        };
        let e = compare(&n, &small, Path::new("log.bin"), 1000).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with("not enough memory: the run needs 8.20 GB")
                && msg.contains("8.19 GB for its 1000000 robots), only 4.00 GB is available"),
            "{msg}"
        );
        let big = Machine {
            memory: Some(24_000_000_000),
            ..small
        };
        assert!(compare(&n, &big, Path::new("log.bin"), 1000).is_ok());
    }

    #[test]
    fn a_link_buffer_holds_one_slot_per_step_of_delay() {
        let ov = Overrides {
            duration: Some(10.0),
            latency: Some("100 steps".into()),
            ..Overrides::default()
        };
        let s = spec("paper-triangle", &ov);
        let n = Needs::of(&s, 1, Some(3));
        assert_eq!((n.rings, n.largest_ring), (2, 101));
        assert_eq!(n.link_bytes, 2 * 101 * 72);
        assert_eq!(n.processes, 4);
        assert_eq!(n.process_bytes, 4 * u128::from(PROCESS_BYTES));
        let ideal = Needs::of(&spec("paper-triangle", &Overrides::default()), 1, None);
        assert_eq!((ideal.link_bytes, ideal.rings, ideal.processes), (0, 0, 0));
    }

    #[test]
    fn the_issue_s_run_needs_288_gb_and_is_refused_with_the_figure_and_the_limit() {
        let ov = Overrides {
            duration: Some(1e6),
            latency: Some("1e6s".into()),
            ..Overrides::default()
        };
        let s = spec("paper-line", &ov);
        let n = Needs::of(&s, 1, None);
        assert_eq!(n.largest_ring, 2_000_000_001);
        let machine = Machine {
            memory: Some(16_000_000_000),
            disk: Some(u64::MAX),
            processes: Some(100),
        };
        let e = compare(&n, &machine, Path::new("runs/b/log.bin"), 1).unwrap_err();
        assert_eq!(
            e.to_string(),
            "not enough memory: the run needs 288 GB (288 GB for the receive buffers of 2 links, \
             the largest 2000000001 slots of 72 B = one per step of delay, 0 B for its \
             processes and 24.6 kB for its 3 robots), only 16.0 GB is available; use fewer \
             robots, shorten the latency or the duration, or raise dt"
        );
        let no_link = spec(
            "paper-line",
            &Overrides {
                duration: Some(1e6),
                ..Overrides::default()
            },
        );
        let n = Needs::of(&no_link, 1, None);
        assert_eq!(n.link_bytes, 0);
        assert!(compare(&n, &machine, Path::new("runs/b/log.bin"), 1).is_ok());
        let machine = Machine {
            disk: Some(50_000_000_000),
            ..machine
        };
        let n10 = Needs::of(&no_link, 10, None);
        let e = compare(&n10, &machine, Path::new("runs/b/log.bin"), 10).unwrap_err();
        assert!(
            e.to_string().starts_with(
                "not enough disk space: runs/b/log.bin would take 92.8 GB (200000001 records of \
                 464 B at --log-every 10), only 50.0 GB is free"
            ),
            "{e}"
        );
        assert!(
            compare(
                &Needs::of(&no_link, 100, None),
                &machine,
                Path::new("x"),
                100
            )
            .is_ok()
        );
    }

    #[test]
    fn a_run_with_more_processes_than_room_is_refused() {
        let s = spec("chain-10", &Overrides::default());
        let n = Needs::of(&s, 1, Some(11));
        let machine = Machine {
            processes: Some(5),
            ..Machine::default()
        };
        let e = compare(&n, &machine, Path::new("x"), 1).unwrap_err();
        assert_eq!(e, LimitError::Processes { need: 12, have: 5 });
        assert!(
            e.to_string()
                .contains("the run starts 12 (a plant and 11 agent processes)")
        );
        assert!(compare(&Needs::of(&s, 1, None), &machine, Path::new("x"), 1).is_ok());
    }

    #[test]
    fn a_sweep_needs_the_disk_of_all_its_logs_and_the_memory_of_its_jobs_at_once() {
        let lossy = |seed| Overrides {
            latency: Some(format!("{}ms", 10 * (seed + 1))),
            seed: Some(seed),
            ..Overrides::default()
        };
        let points: Vec<Needs> = (0..6)
            .map(|k| Needs::of(&spec("chain-10", &lossy(k)), 1, Some(10)))
            .collect();
        let sweep = Needs::of_sweep(&points, 2);
        let one = points[0];
        assert_eq!(sweep.log_bytes, 6 * one.log_bytes);
        assert_eq!(sweep.records, 6 * one.records);
        let widest = points[5];
        assert!(widest.memory_bytes() > one.memory_bytes());
        assert_eq!(sweep.memory_bytes(), 2 * widest.memory_bytes());
        assert_eq!(sweep.processes, 2 * 11);
        // Room for one log but not six: the sweep is refused, a single point is not.
        let machine = Machine {
            disk: Some(u64::try_from(2 * one.log_bytes).unwrap()),
            ..Machine::default()
        };
        assert!(compare(&one, &machine, Path::new("x"), 1).is_ok());
        let e = compare(&sweep, &machine, Path::new("x"), 1).unwrap_err();
        assert!(matches!(e, LimitError::Disk { .. }), "{e}");
    }

    #[test]
    fn an_out_that_is_a_file_or_under_one_is_refused_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("f");
        std::fs::write(&file, "x").unwrap();
        let e = check_out(&file).unwrap_err().to_string();
        assert_eq!(
            e,
            format!("--out {}: exists and is not a folder", file.display())
        );
        let under = file.join("a/b");
        let e = check_out(&under).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "--out {}: {} is not a folder, so nothing can be created under it",
                under.display(),
                file.display()
            )
        );
        assert!(check_out(Path::new("/dev/null")).is_err());
        let fresh = dir.path().join("new/run");
        assert_eq!(check_out(&fresh).unwrap(), dir.path());
        assert!(!fresh.exists(), "checking writes nothing");
        assert_eq!(check_out(Path::new("relative")).unwrap(), Path::new("."));
    }
}
