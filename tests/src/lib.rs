//! Helpers of the end-to-end tests in `tests/`: build and start the real binaries, wait with a
//! watchdog, find a run's processes and shared-memory files.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The folder with the three binaries, built once for all tests in the profile of the tests.
pub fn bin_dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable");
        let dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("target/<profile>/deps")
            .to_path_buf();
        let release = dir.file_name().is_some_and(|n| n == "release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        // formation, plant and agent are all bins of the orchestrator package.
        cmd.args(["build", "--bins", "-p", "orchestrator"]);
        if release {
            cmd.arg("--release");
        }
        let st = cmd
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status()
            .expect("cargo build");
        assert!(st.success(), "building the binaries failed");
        dir
    })
}

/// A `formation` command run from the `tests/` folder.
pub fn formation() -> Command {
    let mut c = Command::new(bin_dir().join("formation"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// The path of a shipped scenario file.
pub fn scenario(name: &str) -> String {
    format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"))
}

/// A fresh folder for one test, removed when the guard drops (also when the test fails).
pub fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("formation-e2e-{tag}-"))
        .tempdir()
        .expect("a temporary folder")
}

/// Waits for `child` with a watchdog: past `limit` it is killed and the test fails.
pub fn wait_with_watchdog(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > limit {
            let pid = child.id();
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            kill_descendants_of(pid);
            panic!(
                "watchdog: run did not finish within {limit:?}; stderr:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs `formation ARGS` with a watchdog of `limit`; its output.
pub fn run(args: &[&str], limit: Duration) -> Output {
    let child = formation()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation");
    wait_with_watchdog(child, limit)
}

/// The CPUs this test may run on, ascending, read from `Cpus_allowed_list` in
/// `/proc/self/status` (e.g. `0-1,4`): a source independent of the orchestrator's own
/// `sched_getaffinity` call.
pub fn allowed_cpus() -> Vec<usize> {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let list = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .expect("Cpus_allowed_list")
        .trim();
    let mut cpus = Vec::new();
    for part in list.split(',') {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        cpus.extend(a.parse::<usize>().unwrap()..=b.parse::<usize>().unwrap());
    }
    cpus
}

/// Pids of live processes started by the orchestrator with pid `parent`.
pub fn children_of(parent: u32) -> Vec<u32> {
    let needle = format!("FORMATION_PARENT_PID={parent}");
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(env) = std::fs::read(e.path().join("environ")) else {
            continue;
        };
        let zombie =
            std::fs::read_to_string(e.path().join("stat")).map_or(true, |s| s.contains(") Z "));
        if !zombie && env.split(|b| *b == 0).any(|v| v == needle.as_bytes()) {
            out.push(pid);
        }
    }
    out
}

/// Kills every process the orchestrator with pid `parent` started.
pub fn kill_descendants_of(parent: u32) {
    for pid in children_of(parent) {
        let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
    }
}

/// Shared-memory and iceoryx2 files of the orchestrator with pid `pid`.
pub fn iox_files_of(pid: u32) -> Vec<String> {
    let prefix = format!("fm_{pid}_");
    let mut out = Vec::new();
    // iceoryx2 keeps node files two levels down (/tmp/iceoryx2/nodes/<node id>/): walk it all.
    let mut dirs = vec![PathBuf::from("/dev/shm")];
    let mut todo = vec![PathBuf::from("/tmp/iceoryx2")];
    while let Some(d) = todo.pop() {
        if let Ok(rd) = std::fs::read_dir(&d) {
            todo.extend(
                rd.flatten()
                    .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
                    .map(|e| e.path()),
            );
        }
        dirs.push(d);
    }
    for d in dirs {
        if let Ok(rd) = std::fs::read_dir(&d) {
            for e in rd.flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.starts_with(&prefix) {
                    out.push(format!("{}/{n}", d.display()));
                }
            }
        }
    }
    out
}

/// Fails the test with formation's stderr unless it exited 0.
pub fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "formation failed ({:?}); stderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The bytes of `dir/log.bin`.
pub fn log_bytes(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("log.bin")).expect("log.bin")
}

/// Runs a scenario quietly, without plots, into `out`.
pub fn short_run(scen: &str, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "run",
        scen,
        "--quiet",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run(&args, Duration::from_mins(4))
}

/// The Python of the repository's `.venv`, created with the pinned packages of
/// `python/requirements.txt` on first use (`python/setup-venv`, idempotent).
pub fn python() -> &'static PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        let script = format!("{}/../python/setup-venv", env!("CARGO_MANIFEST_DIR"));
        let out = Command::new(&script)
            .stderr(Stdio::inherit())
            .output()
            .expect("python/setup-venv");
        assert!(out.status.success(), "python/setup-venv failed");
        PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
    })
}

/// The path of a file of the repository's `python/` folder.
pub fn python_file(rel: &str) -> String {
    format!("{}/../python/{rel}", env!("CARGO_MANIFEST_DIR"))
}
