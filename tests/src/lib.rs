//! Helpers of the end-to-end tests in `tests/`: build and start the real binaries, wait with a
//! watchdog, find a run's processes and shared-memory files.

pub mod log;
pub mod remote;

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

/// Kills a child still held when a test fails, and the processes it started.
pub struct KillOnDrop(pub Option<Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let pid = c.id();
            let _ = c.kill();
            let _ = c.wait();
            kill_descendants_of(pid);
        }
    }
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
    run_with_pid(args, limit).0
}

/// [`run`], and the orchestrator's pid (to look for its shared-memory files afterwards).
pub fn run_with_pid(args: &[&str], limit: Duration) -> (Output, u32) {
    let child = formation()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation");
    let pid = child.id();
    (wait_with_watchdog(child, limit), pid)
}

/// The CPUs this test may run on, ascending, read from `Cpus_allowed_list` in
/// `/proc/self/status` (e.g. `0-1,4`): a source independent of the orchestrator's own
/// `sched_getaffinity` call.
pub fn allowed_cpus() -> Vec<usize> {
    cpus_allowed_of("self").expect("/proc/self/status")
}

/// The CPUs process `pid` (or `"self"`) may run on, from its `Cpus_allowed_list`; `None` when it
/// is gone.
pub fn cpus_allowed_of(pid: &str) -> Option<Vec<usize>> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let list = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))?
        .trim();
    let mut cpus = Vec::new();
    for part in list.split(',') {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        cpus.extend(a.parse::<usize>().ok()?..=b.parse::<usize>().ok()?);
    }
    Some(cpus)
}

/// Polls `done` every 20 ms until it holds; past `limit` the test fails with `what`. This bounds
/// a wait (a watchdog); it does not assert how fast anything is.
pub fn wait_until(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(
            start.elapsed() < limit,
            "watchdog: {what} not seen within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What a process started by the orchestrator is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The plant process (`plant`, or `formation __plant`).
    Plant,
    /// An agent process (`agent`, or `formation __agent`).
    Agent,
}

/// The role of process `pid` from its command line; `None` if it is neither or gone.
pub fn role_of(pid: u32) -> Option<Role> {
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let args: Vec<&[u8]> = cmdline
        .split(|b| *b == 0)
        .filter(|a| !a.is_empty())
        .collect();
    let prog = Path::new(std::str::from_utf8(args.first()?).ok()?).file_name()?;
    match (prog.to_str()?, args.get(1).copied()) {
        ("plant", _) | (_, Some(b"__plant")) => Some(Role::Plant),
        ("agent", _) | (_, Some(b"__agent")) => Some(Role::Agent),
        _ => None,
    }
}

/// The live processes with `role` started by the orchestrator with pid `parent`, ascending.
pub fn processes_of(parent: u32, role: Role) -> Vec<u32> {
    let mut pids: Vec<u32> = children_of(parent)
        .into_iter()
        .filter(|&p| role_of(p) == Some(role))
        .collect();
    pids.sort_unstable();
    pids
}

/// Whether process `pid` is gone or a zombie (no longer running).
pub fn is_gone(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).map_or(true, |s| {
        matches!(
            s.rsplit(") ").next().and_then(|r| r.chars().next()),
            None | Some('Z' | 'X')
        )
    })
}

/// What a run had while it ran: its processes and its files, seen from outside.
#[derive(Debug, Clone)]
pub struct Seen {
    /// The orchestrator's pid.
    pub orch: u32,
    /// Every process it had started.
    pub procs: Vec<u32>,
    /// Every file with its prefix in `/dev/shm` and `/tmp/iceoryx2`.
    pub files: Vec<String>,
}

impl Seen {
    /// Takes the snapshot of a running run and checks it is not empty, so that a later "nothing
    /// left" is not vacuous: the run has processes, files in `/dev/shm` and files under
    /// `/tmp/iceoryx2`, all named with its prefix `fm_<orch>_`.
    pub fn now(orch: u32) -> Self {
        let procs = children_of(orch);
        let files = iox_files_of(orch);
        assert!(!procs.is_empty(), "no process of run {orch} seen");
        for place in ["/dev/shm/", "/tmp/iceoryx2/"] {
            assert!(
                files.iter().any(|f| f.starts_with(place)),
                "no file of run {orch} seen in {place} while it ran: {files:?}"
            );
        }
        Self { orch, procs, files }
    }

    /// Checks that everything seen is gone: every process (waiting up to 30 s for the kernel to
    /// reap it), every file, and that no new process or file with the run's prefix appeared.
    /// The files get the same bounded wait: whoever removes them (the orchestrator, or a
    /// `formation host` that outlives the run it served) may still be at it when the last
    /// process is gone (seen once in CI: a host's run files 50 ms after its run ended).
    pub fn assert_all_gone(&self) {
        wait_until(
            "the end of the run's processes",
            Duration::from_secs(30),
            || self.procs.iter().all(|&p| is_gone(p)) && children_of(self.orch).is_empty(),
        );
        let start = Instant::now();
        loop {
            let left: Vec<&String> = self
                .files
                .iter()
                .filter(|f| Path::new(f).exists())
                .collect();
            let now = iox_files_of(self.orch);
            if (left.is_empty() && now.is_empty()) || start.elapsed() > Duration::from_secs(30) {
                assert!(left.is_empty(), "files left: {left:?}");
                assert!(now.is_empty(), "files left: {now:?}");
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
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

/// Exports the log to CSV; the last step it holds.
pub fn exported_last_step(out: &Path, what: &str) -> u64 {
    let o = run(
        &["export", out.to_str().unwrap(), "--format", "csv"],
        Duration::from_mins(1),
    );
    assert!(
        o.status.success(),
        "{what}: export failed ({:?}): {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let csv = std::fs::read_to_string(out.join("log.csv")).expect("log.csv");
    let last = csv.lines().last().expect("a row");
    last.split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("{what}: last row {last:?}"))
}

/// Checks that the log in `out` reads back up to the step the error message `err` says it holds
/// ("the log holds steps 0 to K"): exported to CSV, its last row is step K.
pub fn assert_log_holds_what_stderr_says(out: &Path, err: &str) {
    let k: u64 = err
        .split("the log holds steps 0 to ")
        .nth(1)
        .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no 'the log holds steps 0 to K' in: {err}"));
    assert!(k > 0, "the run had finished steps: {err}");
    assert_eq!(
        exported_last_step(out, "the stopped run"),
        k,
        "stderr: {err}"
    );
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
