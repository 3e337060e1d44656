//! The run's iceoryx2 prefix, the removal of what dead runs left behind, and the open-file limit.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// A node folder (`/tmp/iceoryx2/nodes/<node id>/`) that is empty and untouched for this long
/// belongs to no node: a live node keeps its details file in it from its creation on, and a new
/// one writes that file right after making the folder.
const EMPTY_NODE_AGE: Duration = Duration::from_mins(1);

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

/// Removes the folders below `root` that are empty and older than `age` (`remove_dir` fails on
/// any other); returns how many.
fn remove_empty_dirs(root: &Path, age: Duration) -> usize {
    let Ok(rd) = std::fs::read_dir(root) else {
        return 0;
    };
    let old = |e: &std::fs::DirEntry| {
        e.metadata()
            .and_then(|m| m.modified())
            .is_ok_and(|t| t.elapsed().is_ok_and(|a| a > age))
    };
    rd.flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()) && old(e))
        .filter(|e| std::fs::remove_dir(e.path()).is_ok())
        .count()
}

/// Removes the files of earlier runs whose orchestrator is dead (after a `kill -9`, say), so a new
/// run starts clean, and the empty node folders that dead nodes left ([`EMPTY_NODE_AGE`]).
/// Returns how many files were removed.
pub fn remove_stale_runs() -> usize {
    remove_empty_dirs(Path::new("/tmp/iceoryx2/nodes"), EMPTY_NODE_AGE);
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

#[cfg(test)]
mod tests {
    use super::remove_empty_dirs;
    use std::time::{Duration, SystemTime};

    #[test]
    fn only_old_empty_node_folders_are_swept() {
        let root = tempfile::tempdir().unwrap();
        let dir = |name: &str, age_s: u64, file: bool| {
            let d = root.path().join(name);
            std::fs::create_dir(&d).unwrap();
            if file {
                std::fs::write(d.join("fm_1_0_node.details"), "x").unwrap();
            }
            let when = SystemTime::now() - Duration::from_secs(age_s);
            std::fs::File::open(&d).unwrap().set_modified(when).unwrap();
            d
        };
        let old_empty = dir("1001", 120, false);
        let old_full = dir("1002", 120, true);
        let new_empty = dir("1003", 0, false);
        assert_eq!(remove_empty_dirs(root.path(), Duration::from_mins(1)), 1);
        assert!(!old_empty.exists());
        assert!(old_full.join("fm_1_0_node.details").exists());
        assert!(new_empty.exists());
    }
}
