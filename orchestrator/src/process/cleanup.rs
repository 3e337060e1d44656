//! The run's iceoryx2 prefix, the removal of what dead runs left behind, and the open-file limit.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

/// A unique iceoryx2 prefix for a run of this process: `fm_<pid>_<seq>_`.
pub(super) fn unique_prefix() -> String {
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
