//! How busy this machine is when a multi-process run starts, for the defaults that depend on it
//! (`--placement auto`, `--spin-us auto`).
//!
//! Pinned processes that poll and yield lose a whole time slice to any other work on their CPU
//! at every hand-off: beside a `cargo build`, `formation run paper-line --duration 1` took 4.62 s
//! pinned and polling, 0.19 s unpinned and blocking at once; seven runs started together all
//! pinned their plants to CPU 0. So a run pins and polls only on CPUs that are otherwise idle.
//! Busy means: another formation run is live (its shared-memory files, named after a living
//! orchestrator, are in /dev/shm), or other tasks were runnable on more than [`BUSY_SHARE`] of
//! the allowed CPUs at each of a few readings of /proc/stat's `procs_running` over
//! [`WINDOW`] (a build, a busy loop, another program's computation). The choice changes timing
//! only, never the log; it costs the run [`WINDOW`] at start-up.

use std::time::Duration;

/// Above this many other runnable tasks per allowed CPU, the machine counts as busy.
pub const BUSY_SHARE: f64 = 0.25;

/// How long the CPUs are watched: [`READINGS`] readings this far apart in all.
pub const WINDOW: Duration = Duration::from_millis(8);

/// Readings of `procs_running`; the fewest runnable tasks seen counts, so a task that ran for a
/// moment does not make the machine busy.
pub const READINGS: u32 = 5;

/// What was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// Other formation runs live on this machine.
    pub other_runs: usize,
    /// Other tasks runnable at every reading, per allowed CPU.
    pub cpu_share: f64,
}

impl Load {
    /// Whether the CPUs are taken by other work.
    pub fn busy(&self) -> bool {
        self.other_runs > 0 || self.cpu_share > BUSY_SHARE
    }

    /// Why, in words: "2 other formation runs are live" or "other work keeps 100 % of the CPUs
    /// busy".
    pub fn why(&self) -> String {
        if self.other_runs > 0 {
            let s = if self.other_runs == 1 { " is" } else { "s are" };
            format!("{} other formation run{s} live", self.other_runs)
        } else {
            format!(
                "other work keeps {:.0} % of the CPUs busy",
                (self.cpu_share * 100.0).min(100.0)
            )
        }
    }
}

/// The number of runnable tasks in the text of /proc/stat (its `procs_running` line), this
/// process included.
pub fn procs_running(stat: &str) -> Option<u64> {
    stat.lines()
        .find_map(|l| l.strip_prefix("procs_running "))
        .and_then(|n| n.trim().parse().ok())
}

/// Other runnable tasks per CPU, from the fewest runnable seen over the readings (this
/// process is one of them).
pub fn share(fewest_running: u64, cpus: usize) -> f64 {
    fewest_running.saturating_sub(1) as f64 / cpus.max(1) as f64
}

/// The orchestrators other than `me` named by `fm_<pid>_<seq>_...` files among `names` that
/// `alive` says are running.
pub fn other_runs<'a>(
    names: impl IntoIterator<Item = &'a str>,
    me: u32,
    alive: impl Fn(u32) -> bool,
) -> usize {
    let mut pids: Vec<u32> = names
        .into_iter()
        .filter_map(|n| {
            let mut p = n.splitn(4, '_');
            match (p.next(), p.next(), p.next(), p.next()) {
                (Some("fm"), Some(pid), Some(seq), Some(_))
                    if !seq.is_empty() && seq.bytes().all(|b| b.is_ascii_digit()) =>
                {
                    pid.parse().ok()
                }
                _ => None,
            }
        })
        .filter(|&pid| pid != me)
        .collect();
    pids.sort_unstable();
    pids.dedup();
    pids.into_iter().filter(|&p| alive(p)).count()
}

/// Reads how many tasks are runnable [`READINGS`] times over [`WINDOW`] and looks for other
/// live runs (this machine's /proc/stat and /dev/shm).
pub fn sample(cpus: &[usize]) -> Load {
    let mut fewest = u64::MAX;
    for i in 0..READINGS {
        if i > 0 {
            std::thread::sleep(WINDOW / (READINGS - 1));
        }
        let running = std::fs::read_to_string("/proc/stat")
            .ok()
            .and_then(|s| procs_running(&s))
            .unwrap_or(1);
        fewest = fewest.min(running);
    }
    let names: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    Load {
        other_runs: other_runs(names.iter().map(String::as_str), std::process::id(), |p| {
            std::path::Path::new(&format!("/proc/{p}")).exists()
        }),
        cpu_share: share(fewest, cpus.len()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STAT: &str = "cpu  10 0 10 80 0 0 0 0 0 0\n\
                        cpu0 5 0 5 40 0 0 0 0 0 0\n\
                        intr 1 2 3\n\
                        procs_running 3\n\
                        procs_blocked 0\n";

    #[test]
    fn the_runnable_tasks_but_this_one_count_per_cpu() {
        assert_eq!(procs_running(STAT), Some(3));
        assert_eq!(procs_running("cpu 1 2 3\n"), None);
        assert_eq!(share(3, 2), 1.0, "two busy loops on two CPUs");
        assert_eq!(share(1, 2), 0.0, "only this process");
        assert_eq!(share(2, 8), 0.125);
    }

    #[test]
    fn other_runs_are_living_orchestrators_but_this_one() {
        let names = [
            "fm_100_0_states",
            "fm_100_0_commands",
            "fm_200_3_x",
            "fm_300_1_y",
            "fm_7_0_mine",
            "fm_abc_0_z",
            "fm_400_x_not_a_seq",
            "iox2_other",
        ];
        let alive = |p: u32| p != 300;
        assert_eq!(other_runs(names, 7, alive), 2, "100 and 200; 300 is dead");
        assert_eq!(other_runs(names, 100, alive), 2, "200 and 7");
    }

    #[test]
    fn another_run_or_a_busy_cpu_makes_the_machine_busy() {
        let idle = Load {
            other_runs: 0,
            cpu_share: 0.1,
        };
        assert!(!idle.busy());
        let run = Load {
            other_runs: 1,
            ..idle
        };
        assert!(run.busy() && run.why() == "1 other formation run is live");
        let cpu = Load {
            cpu_share: 0.97,
            ..idle
        };
        assert!(
            cpu.busy() && cpu.why() == "other work keeps 97 % of the CPUs busy",
            "{}",
            cpu.why()
        );
    }
}
