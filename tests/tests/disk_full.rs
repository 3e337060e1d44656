//! A run whose log fills its file system stops at once with the file, the error and how far the
//! log is readable (issue 11, item 7). The log fits the 64 MiB tmpfs when the run starts (the
//! up-front check lets it through); the test then fills the file system while the run writes.
//! A run folder on a read-only file system is bad input: exit 2 naming it, nothing started.
//! Needs root to mount the tmpfs (CI runs as root).

use formation_tests::{formation, run, temp_dir, wait_with_watchdog};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A tmpfs (64 MiB unless told) mounted on a fresh folder, unmounted when dropped (also when the test fails).
struct SmallFs(PathBuf);

impl SmallFs {
    fn mount(at: &Path) -> Self {
        Self::mount_with(at, "size=64M")
    }

    fn mount_with(at: &Path, options: &str) -> Self {
        std::fs::create_dir_all(at).unwrap();
        let st = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs"])
            .arg(at)
            .status()
            .expect("mount");
        assert!(st.success(), "mounting a tmpfs needs root");
        Self(at.to_path_buf())
    }
}

impl Drop for SmallFs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Writes zeros into `path` until the file system is full.
fn fill(path: &Path) {
    let mut f = std::fs::File::create(path).unwrap();
    let chunk = vec![0u8; 1 << 16];
    while f.write_all(&chunk).is_ok() {}
    let _ = f.flush();
}

#[test]
fn a_full_disk_stops_the_run_naming_the_log_and_its_last_readable_step() {
    let tmp = temp_dir("full");
    let fs = SmallFs::mount(&tmp.path().join("small"));
    let out = fs.0.join("r");
    let child = formation()
        .args([
            "run",
            "chain-10",
            "--duration",
            "20",
            "--quiet",
            "--no-plots",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once the run writes its log, take the rest of the file system.
    let log = out.join("log.bin");
    let start = Instant::now();
    while !log.metadata().is_ok_and(|m| m.len() > 0) && start.elapsed() < Duration::from_mins(1) {
        std::thread::sleep(Duration::from_millis(5));
    }
    fill(&fs.0.join("filler"));
    let o = wait_with_watchdog(child, Duration::from_mins(3));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("log.bin") && err.contains("No space left"),
        "{err}"
    );
    let k: u64 = err
        .split("readable up to step ")
        .nth(1)
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or_else(|| panic!("no last step in: {err}"));
    // The log is readable to that step: copy it out of the full file system and export it.
    let copy = tmp.path().join("copy");
    std::fs::create_dir_all(&copy).unwrap();
    std::fs::copy(&log, copy.join("log.bin")).unwrap();
    let o = run(
        &["export", copy.to_str().unwrap(), "--format", "csv"],
        Duration::from_mins(2),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = std::fs::read_to_string(copy.join("log.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows as u64, 1 + (k + 1) * 10);
}

#[test]
fn a_run_folder_on_a_read_only_file_system_exits_2_naming_it_and_starts_nothing() {
    let tmp = temp_dir("ro");
    let fs = SmallFs::mount_with(&tmp.path().join("ro"), "ro,size=1M");
    let out = fs.0.join("r");
    for mode in [&["--in-process"][..], &[]] {
        let mut args = vec!["run", "paper-line", "--duration", "0.5", "--quiet", "--out"];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(mode);
        let o = run(&args, Duration::from_mins(1));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{mode:?}: {err}");
        assert!(err.contains(out.to_str().unwrap()), "{mode:?}: {err}");
        assert!(err.contains("read-only"), "{mode:?}: {err}");
        assert!(!out.exists(), "{mode:?}");
    }
}
