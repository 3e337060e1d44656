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
    let mut dirs = vec![PathBuf::from(SHM_DIR)];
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
/// leaves empty or that are empty and stale ([`EMPTY_NODE_AGE`]).
pub fn remove_files_with_prefix(prefix: &str) -> usize {
    remove_matching(|_, name| name.starts_with(prefix))
}

/// [`remove_files_with_prefix`] but for the files of the live nodes `keep` (decimal node ids):
/// their folders `nodes/<id>/` and monitor tokens `nodes/<prefix><id>.node_monitor`.
pub fn remove_files_with_prefix_but(prefix: &str, keep: &[String]) -> usize {
    let tokens: Vec<String> = keep
        .iter()
        .map(|id| format!("{prefix}{id}.node_monitor"))
        .collect();
    remove_matching(|dir, name| {
        let kept_folder = dir.parent().is_some_and(|p| p.ends_with("nodes"))
            && dir
                .file_name()
                .is_some_and(|f| keep.iter().any(|id| f == id.as_str()));
        name.starts_with(prefix) && !kept_folder && !tokens.iter().any(|t| t == name)
    })
}

/// Removes every iceoryx2 file whose name `matches` (given its folder), in one walk, and the node
/// folders that this leaves empty or that are empty and stale ([`remove_node_folder`]).
fn remove_matching(mut matches: impl FnMut(&Path, &str) -> bool) -> usize {
    let mut removed = 0;
    for d in iox_dirs() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        let mut any = false;
        for e in rd.flatten() {
            if matches(&d, &e.file_name().to_string_lossy())
                && e.file_type().is_ok_and(|t| !t.is_dir())
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
                any = true;
            }
        }
        remove_node_folder(&d, any, EMPTY_NODE_AGE);
    }
    removed
}

fn pid_alive(pid: i32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}

/// Removes `d` if it is a node folder (`.../nodes/<node id>/`) with nothing left in it
/// (`remove_dir` fails on any other) that this walk `emptied` or that nobody has touched for
/// `age` (a dead node's, emptied by some other cleanup); returns whether it did.
fn remove_node_folder(d: &Path, emptied: bool, age: Duration) -> bool {
    let stale = || {
        std::fs::metadata(d)
            .and_then(|m| m.modified())
            .is_ok_and(|t| t.elapsed().is_ok_and(|a| a > age))
    };
    d.parent().is_some_and(|p| p.ends_with("nodes"))
        && (emptied || stale())
        && std::fs::remove_dir(d).is_ok()
}

/// Removes the files of earlier runs whose orchestrator is dead (after a `kill -9`, say), so a new
/// run starts clean, and the empty node folders that dead nodes left ([`EMPTY_NODE_AGE`]).
/// Returns how many files were removed.
pub fn remove_stale_runs() -> usize {
    let mut alive = std::collections::HashMap::<i32, bool>::new();
    remove_matching(|_, name| {
        automatic_prefix(name)
            .is_some_and(|(pid, _)| !*alive.entry(pid).or_insert_with(|| pid_alive(pid)))
    })
}

/// The orchestrator's pid and the prefix of a name that begins with an automatic prefix
/// `fm_<pid>_<seq>_` ([`unique_prefix`]).
pub(super) fn automatic_prefix(name: &str) -> Option<(i32, &str)> {
    let digits = |t: &str| !t.is_empty() && t.chars().all(|c| c.is_ascii_digit());
    let (pid, rest) = name.strip_prefix("fm_")?.split_once('_')?;
    let (seq, _) = rest.split_once('_')?;
    let len = "fm_".len() + pid.len() + 1 + seq.len() + 1;
    (digits(pid) && digits(seq)).then_some(())?;
    Some((pid.parse().ok()?, &name[..len]))
}

/// Where iceoryx2 keeps shared memory, among it each prefix's management segment.
pub(super) const SHM_DIR: &str = "/dev/shm";
/// Where iceoryx2 keeps the nodes' monitor tokens, `<prefix><node id>.node_monitor`.
pub(super) const NODE_DIR: &str = "/tmp/iceoryx2/nodes";

/// Removes the management segments of `prefix` in [`SHM_DIR`] (exactly those: a longer prefix
/// that begins with this one is another run's) that are older than a second: a process creating
/// the first node of the prefix just now may have made its segment before its node is listed.
pub(super) fn remove_management_segments(prefix: &str) -> usize {
    let old = |path: PathBuf| {
        std::fs::metadata(path)
            .and_then(|m| m.modified())
            .is_ok_and(|t| t.elapsed().is_ok_and(|a| a > Duration::from_secs(1)))
    };
    remove_matching(|dir, name| {
        dir == Path::new(SHM_DIR)
            && management_segment_prefix(name) == Some(prefix)
            && old(dir.join(name))
    })
}

/// The prefix of a management segment's name, `<prefix><40 hex>_node.<version>.global_mgmt`:
/// iceoryx2 keeps one per prefix in [`SHM_DIR`], and leaves it even after a clean exit.
pub(super) fn management_segment_prefix(name: &str) -> Option<&str> {
    let stem = name.strip_suffix(".global_mgmt")?;
    let before = &stem[..stem.rfind("_node.")?];
    let cut = before.len().checked_sub(40)?;
    let (prefix, hash) = before.split_at_checked(cut)?;
    hash.chars()
        .all(|c| c.is_ascii_hexdigit())
        .then_some(prefix)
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
    use super::remove_node_folder;
    use std::time::{Duration, SystemTime};

    #[test]
    fn a_node_folder_goes_when_emptied_or_empty_and_stale_and_no_other_does() {
        let root = tempfile::tempdir().unwrap();
        let dir = |parent: &str, name: &str, age_s: u64, file: bool| {
            let d = root.path().join(parent).join(name);
            std::fs::create_dir_all(&d).unwrap();
            if file {
                std::fs::write(d.join("fm_1_0_node.details"), "x").unwrap();
            }
            let when = SystemTime::now() - Duration::from_secs(age_s);
            std::fs::File::open(&d).unwrap().set_modified(when).unwrap();
            d
        };
        let age = Duration::from_mins(1);
        let stale_empty = dir("nodes", "1001", 120, false);
        assert!(remove_node_folder(&stale_empty, false, age));
        assert!(!stale_empty.exists());
        let stale_full = dir("nodes", "1002", 120, true);
        assert!(!remove_node_folder(&stale_full, false, age));
        assert!(!remove_node_folder(&stale_full, true, age), "not empty");
        assert!(stale_full.join("fm_1_0_node.details").exists());
        let fresh_empty = dir("nodes", "1003", 0, false);
        assert!(!remove_node_folder(&fresh_empty, false, age));
        assert!(fresh_empty.exists());
        assert!(
            remove_node_folder(&fresh_empty, true, age),
            "emptied by this walk"
        );
        let not_a_node = dir("services", "1004", 120, false);
        assert!(!remove_node_folder(&not_a_node, false, age));
        assert!(not_a_node.exists());
    }
}
