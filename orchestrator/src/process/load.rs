//! How busy this machine is when a multi-process run starts, for the defaults that depend on it
//! (`--placement auto`, `--spin-us auto`).
//!
//! Pinned processes that poll and yield lose a whole time slice to any other work on their CPU
//! at every hand-off: beside a `cargo build`, `formation run paper-line --duration 1` took 4.62 s
//! pinned and polling, 0.19 s unpinned and blocking at once; seven runs started together all
//! pinned their plants to CPU 0. So a run pins and polls only on CPUs that are otherwise idle.
//! Busy means: another formation run is live (its shared-memory files, named after a living
//! orchestrator, are in /dev/shm), or the allowed CPUs spent more than [`BUSY_SHARE`] of a short
//! window on other work. The choice changes timing only, never the log.

use std::time::Duration;

/// Above this share of the allowed CPUs' time spent on other work, the machine counts as busy.
pub const BUSY_SHARE: f64 = 0.25;

/// How long the CPUs are watched.
pub const WINDOW: Duration = Duration::from_millis(100);

/// What was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// Other formation runs live on this machine.
    pub other_runs: usize,
    /// Share of the allowed CPUs' time spent busy during the window, in [0, 1].
    pub cpu_share: f64,
}

impl Load {
    /// Whether the CPUs are taken by other work.
    pub fn busy(&self) -> bool {
        self.other_runs > 0 || self.cpu_share > BUSY_SHARE
    }

    /// Why, in words: "2 other formation runs are live" or "the CPUs were 97 % busy".
    pub fn why(&self) -> String {
        if self.other_runs > 0 {
            let s = if self.other_runs == 1 { " is" } else { "s are" };
            format!("{} other formation run{s} live", self.other_runs)
        } else {
            format!("the CPUs were {:.0} % busy", self.cpu_share * 100.0)
        }
    }
}

/// (busy, total) jiffies of `cpus` in the text of /proc/stat (`cpuN user nice system idle
/// iowait irq softirq steal ...`; idle and iowait are not busy).
pub fn cpu_jiffies(stat: &str, cpus: &[usize]) -> (u64, u64) {
    let (mut busy, mut total) = (0, 0);
    for line in stat.lines() {
        let mut f = line.split_whitespace();
        let Some(cpu) = f
            .next()
            .and_then(|n| n.strip_prefix("cpu"))
            .and_then(|n| n.parse::<usize>().ok())
        else {
            continue;
        };
        if !cpus.contains(&cpu) {
            continue;
        }
        let v: Vec<u64> = f.take(8).filter_map(|x| x.parse().ok()).collect();
        let idle = v.get(3).copied().unwrap_or(0) + v.get(4).copied().unwrap_or(0);
        let sum: u64 = v.iter().sum();
        busy += sum - idle;
        total += sum;
    }
    (busy, total)
}

/// The share busy between two readings of [`cpu_jiffies`].
pub fn share(before: (u64, u64), after: (u64, u64)) -> f64 {
    let total = after.1.saturating_sub(before.1);
    if total == 0 {
        return 0.0;
    }
    after.0.saturating_sub(before.0) as f64 / total as f64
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

/// Watches the allowed `cpus` for [`WINDOW`] and looks for other live runs (this machine's
/// /proc/stat and /dev/shm).
pub fn sample(cpus: &[usize]) -> Load {
    let read = || std::fs::read_to_string("/proc/stat").map_or((0, 0), |s| cpu_jiffies(&s, cpus));
    let before = read();
    std::thread::sleep(WINDOW);
    let after = read();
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
        cpu_share: share(before, after),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STAT: &str = "cpu  10 0 10 80 0 0 0 0 0 0\n\
                        cpu0 5 0 5 40 0 0 0 0 0 0\n\
                        cpu1 5 0 5 30 10 0 0 0 0 0\n\
                        intr 1 2 3\n";

    #[test]
    fn busy_jiffies_leave_out_idle_and_iowait_and_other_cpus() {
        assert_eq!(cpu_jiffies(STAT, &[0, 1]), (20, 100));
        assert_eq!(cpu_jiffies(STAT, &[1]), (10, 50));
        assert_eq!(share((20, 100), (70, 200)), 0.5);
        assert_eq!(share((5, 5), (5, 5)), 0.0);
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
        assert!(cpu.busy() && cpu.why() == "the CPUs were 97 % busy");
    }
}
