//! The memory a command takes with every process it starts, sampled from `/proc` while it runs.
//!
//! A sample is the sum over the command's process tree of each process's proportional set size
//! (`Pss` of `/proc/PID/smaps_rollup`): a page shared by `k` processes counts `1/k` in each, so
//! the run's shared memory (states, commands, the log service) counts once, not once per process
//! as a sum of resident sets would. [`watch`] keeps the largest sample.

use std::process::Child;
use std::time::{Duration, Instant};

/// The parent pid in a `/proc/PID/stat` line: the fourth field, counted after the command name,
/// which is in parentheses and may itself hold spaces and `)`.
fn ppid_of(stat: &str) -> Option<u32> {
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(1)?.parse().ok()
}

/// `root` and every process descended from it, from the parent pids of `/proc/*/stat`.
pub fn tree(root: u32) -> Vec<u32> {
    let mut links = Vec::new();
    if let Ok(dir) = std::fs::read_dir("/proc") {
        for e in dir.flatten() {
            let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
                continue;
            };
            let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
            if let Some(ppid) = ppid_of(&stat) {
                links.push((ppid, pid));
            }
        }
    }
    let mut out = vec![root];
    let mut i = 0;
    while i < out.len() {
        let parent = out[i];
        out.extend(links.iter().filter(|l| l.0 == parent).map(|l| l.1));
        i += 1;
    }
    out
}

/// The proportional set size of process `pid` [bytes]; `None` when it is gone.
pub fn pss_bytes(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let line = text.lines().find(|l| l.starts_with("Pss:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// What [`watch`] saw of a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Watched {
    /// It exited before the deadline (otherwise it is still running; the caller kills it).
    pub finished: bool,
    /// From the call until its exit (or the deadline).
    pub wall: Duration,
    /// The largest sample of its process tree's summed `Pss` [bytes].
    pub peak_bytes: u64,
}

/// Waits for `child` until `deadline`, sampling its process tree's memory: every millisecond at
/// first, so that a command of a few ms is seen at work, then less often (a twentieth of the time
/// elapsed), up to every `every`; and, after the first 50 ms, never spending more than a tenth
/// of the time sampling, so that the command measured keeps its CPUs. The tree is looked up again at most every 20 ms
/// (reading `/proc/*/stat` takes about a millisecond here); each sample reads every known
/// process's `smaps_rollup`.
pub fn watch(child: &mut Child, deadline: Duration, every: Duration) -> Watched {
    let start = Instant::now();
    let (mut peak, mut next) = (0, start);
    let (mut pids, mut next_scan) = (Vec::new(), start);
    loop {
        let status = child.try_wait();
        if !matches!(status, Ok(None)) || start.elapsed() >= deadline {
            return Watched {
                finished: !matches!(status, Ok(None)),
                wall: start.elapsed(),
                peak_bytes: peak,
            };
        }
        let now = Instant::now();
        if now >= next {
            if now >= next_scan {
                pids = tree(child.id());
                next_scan = Instant::now() + (10 * now.elapsed()).max(Duration::from_millis(20));
            }
            let read = Instant::now();
            peak = peak.max(pids.iter().filter_map(|&p| pss_bytes(p)).sum());
            let cost = read.elapsed();
            let gap = (start.elapsed() / 20).clamp(
                Duration::from_millis(1),
                every.max(Duration::from_millis(1)),
            );
            // In the first 50 ms every millisecond whatever a read costs: a command of a few ms
            // whose one early read was slow (the CPUs busy with it) was otherwise seen only
            // before its exec, at a few hundred KiB.
            let gap = if start.elapsed() < Duration::from_millis(50) {
                gap
            } else {
                gap.max(10 * cost)
            };
            next = Instant::now() + gap;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_parent_pid_is_read_after_a_command_name_with_spaces_and_parentheses() {
        assert_eq!(ppid_of("4242 (my (odd) name) S 17 4242 4242 0"), Some(17));
        assert_eq!(ppid_of("1 (init) S 0 1 1"), Some(0));
        assert_eq!(ppid_of("garbage"), None);
    }

    #[test]
    fn a_child_is_in_the_tree_and_its_memory_is_counted_while_it_lives() {
        let mut child = std::process::Command::new("sleep")
            .arg("5")
            .spawn()
            .expect("sleep runs");
        let me = std::process::id();
        // The child has forked but may not have exec'd yet; it is in the tree either way.
        assert!(tree(me).contains(&child.id()));
        let mine = pss_bytes(me).expect("this process has a Pss");
        assert!(mine > 0);
        let w = watch(
            &mut child,
            Duration::from_millis(300),
            Duration::from_millis(50),
        );
        assert!(!w.finished, "sleep 5 is still running at 300 ms");
        assert!(w.peak_bytes > 0, "the sleeping child has a Pss");
        child.kill().expect("kill");
        let w = watch(
            &mut child,
            Duration::from_secs(5),
            Duration::from_millis(50),
        );
        assert!(w.finished);
        assert!(
            pss_bytes(child.id()).is_none(),
            "a reaped child has no /proc entry"
        );
    }
}
