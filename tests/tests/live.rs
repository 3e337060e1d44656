//! Outside processes joining live multi-process runs (docs/protocol.md): a Python tap that
//! watches one, a Python controller that drives one follower, and one that never comes. Every
//! test has its own iceoryx2 prefix (`--iox-prefix`) and a watchdog on every process.

use formation_tests::{
    assert_ok, formation, log_bytes, python, python_file, scenario, temp_dir, wait_with_watchdog,
};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

const WATCHDOG: Duration = Duration::from_mins(4);

/// A prefix of this test process and `tag`, never the automatic `fm_<pid>_<seq>_`.
fn prefix(tag: &str) -> String {
    format!("live_{}_{tag}_", std::process::id())
}

/// Starts `formation run SCEN --quiet --no-plots --out OUT --iox-prefix P EXTRA...`.
fn start_run(scen: &str, out: &Path, prefix: &str, extra: &[&str]) -> Child {
    formation()
        .args(["run", scen, "--quiet", "--no-plots", "--out"])
        .arg(out)
        .args(["--iox-prefix", prefix])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation")
}

/// Starts a script of `python/` with the pinned venv.
fn start_python(script: &str, args: &[&str]) -> Child {
    Command::new(python())
        .arg(python_file(script))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start python")
}

fn assert_py_ok(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what} failed ({:?}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every iceoryx2 file left under `prefix` in /dev/shm and /tmp/iceoryx2 (all levels).
fn files_with_prefix(prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(d) = todo.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                todo.push(e.path());
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(e.path());
            }
        }
    }
    out
}

/// `(step, [x, y, theta] bits of every robot)` of every record of a format-2 log written with
/// `log_every = 1`.
fn log_poses(bytes: &[u8]) -> Vec<(u64, Vec<[u64; 3]>)> {
    let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
    let data = usize::try_from(u64_at(8)).unwrap();
    let header: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&bytes[16..data]).trim()).unwrap();
    let n = header["robots"].as_array().unwrap().len();
    let rec = 8 + n * 152;
    (data..=bytes.len() - rec)
        .step_by(rec)
        .map(|o| {
            let robots = (0..n)
                .map(|i| {
                    let e = o + 8 + i * 152;
                    [u64_at(e), u64_at(e + 8), u64_at(e + 16)]
                })
                .collect();
            (u64_at(o), robots)
        })
        .collect()
}

/// Starts `formation_tap.py DIR ARGS` already attached to prefix `p`: a 0.5 s run first leaves
/// DIR/ipc.json naming `p`, and this returns once the tap's node exists, so the run started next
/// cannot end before the tap has joined however slowly Python starts.
fn start_attached_tap(s: &str, dir: &Path, p: &str, args: &[&str]) -> formation_tests::KillOnDrop {
    assert_ok(&wait_with_watchdog(
        start_run(s, dir, p, &["--duration", "0.5"]),
        WATCHDOG,
    ));
    let mut all = vec![dir.to_str().unwrap()];
    all.extend_from_slice(args);
    let tap = formation_tests::KillOnDrop(Some(start_python("formation_tap.py", &all)));
    formation_tests::wait_until("the tap's node", Duration::from_mins(1), || {
        !files_with_prefix(p).is_empty()
    });
    tap
}

#[test]
fn a_python_tap_sees_increasing_steps_equal_to_the_log_and_changes_no_byte_of_it() {
    let tmp = temp_dir("live-tap");
    let tapped = tmp.path().join("tapped");
    let jsonl = tmp.path().join("tap.jsonl");
    let s = scenario("paper-line");
    let p = prefix("tap");
    let j = jsonl.to_str().unwrap();
    let args = ["--jsonl", j, "--every", "1000", "--idle", "20"];
    let mut tap = start_attached_tap(&s, &tapped, &p, &args);
    let run = start_run(&s, &tapped, &p, &["--duration", "8", "--overwrite"]);
    let out = wait_with_watchdog(run, WATCHDOG);
    assert_ok(&out);
    let tap_out = wait_with_watchdog(tap.0.take().unwrap(), WATCHDOG);
    assert_py_ok(&tap_out, "formation_tap.py");

    let log = log_poses(&log_bytes(&tapped));
    assert_eq!(log.len(), 16_001);
    let lines = std::fs::read_to_string(&jsonl).unwrap();
    let mut prev: Option<u64> = None;
    let mut seen = 0;
    for line in lines.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let step = v["step"].as_u64().unwrap();
        assert!(prev.is_none_or(|q| step > q), "step {step} after {prev:?}");
        prev = Some(step);
        let (log_step, poses) = &log[usize::try_from(step).unwrap()];
        assert_eq!(*log_step, step);
        let bits: Vec<[u64; 3]> = v["bits"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                let r = r.as_array().unwrap();
                [0, 1, 2].map(|j| r[j].as_u64().unwrap())
            })
            .collect();
        assert_eq!(&bits, poses, "poses of step {step} differ from the log's");
        seen += 1;
    }
    assert!(seen >= 2, "the tap received {seen} steps:\n{lines}");

    let plain = tmp.path().join("plain");
    let out = wait_with_watchdog(
        start_run(&s, &plain, &prefix("tap-plain"), &["--duration", "8"]),
        WATCHDOG,
    );
    assert_ok(&out);
    assert!(
        log_bytes(&tapped) == log_bytes(&plain),
        "a tap changed the log"
    );
    assert!(files_with_prefix(&p).is_empty());
}

#[test]
fn a_tap_waiting_on_a_chosen_prefix_is_no_run_and_sees_the_run_it_waited_for() {
    let tmp = temp_dir("live-wait");
    let dir = tmp.path().join("r");
    let (s, p) = (scenario("paper-line"), prefix("wait"));
    // An earlier run leaves ipc.json naming the prefix; a tap started on it now joins the prefix
    // and waits for its services.
    let jsonl = tmp.path().join("tap.jsonl");
    let mut tap = start_attached_tap(
        &s,
        &dir,
        &p,
        &["--jsonl", jsonl.to_str().unwrap(), "--idle", "5"],
    );
    let run = start_run(&s, &dir, &p, &["--duration", "4", "--overwrite"]);
    let out = wait_with_watchdog(run, WATCHDOG);
    assert_ok(&out);
    let tap_out = wait_with_watchdog(tap.0.take().unwrap(), WATCHDOG);
    assert_py_ok(&tap_out, "formation_tap.py");
    let steps = std::fs::read_to_string(&jsonl).unwrap().lines().count();
    assert!(steps >= 2, "the tap received {steps} steps");
    assert!(
        files_with_prefix(&p).is_empty(),
        "{:?}",
        files_with_prefix(&p)
    );
}

#[test]
fn a_dead_outsiders_node_under_a_chosen_prefix_is_removed_by_the_next_run_of_any_prefix() {
    let q = prefix("late");
    // An outside controller that came after its run had ended: a node under the run's prefix,
    // killed with SIGKILL so it removes nothing itself.
    let code = format!(
        "import sys, time; sys.path.insert(0, {:?}); import formation_ipc as f\n\
         n = f.join({{'prefix': {q:?}}}, 'external-1'); print('joined', flush=True); time.sleep(120)",
        python_file("")
    );
    let mut late = formation_tests::KillOnDrop(Some(
        Command::new(python())
            .args(["-c", &code])
            .stdout(Stdio::piped())
            .spawn()
            .expect("start python"),
    ));
    let stdout = late.0.as_mut().and_then(|c| c.stdout.take()).unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line).unwrap();
    assert_eq!(line.trim(), "joined");
    drop(late);
    assert!(!files_with_prefix(&q).is_empty(), "the node left no files");
    // A prefix's management segment is left alone in its first second (a node may be on its way).
    std::thread::sleep(Duration::from_millis(1100));
    let tmp = temp_dir("live-late");
    let out = wait_with_watchdog(
        start_run(
            &scenario("paper-line"),
            &tmp.path().join("r"),
            &prefix("late-next"),
            &["--duration", "0.1"],
        ),
        WATCHDOG,
    );
    assert_ok(&out);
    assert!(
        files_with_prefix(&q).is_empty(),
        "{:?}",
        files_with_prefix(&q)
    );
}

/// Runs paper-line for 20 s with robot 1 driven by `python/external_follower.py`.
fn external_run(dir: &Path, p: &str) -> Output {
    external_run_with(dir, p, &[], &[])
}

/// [`external_run`] with more run options and more controller options.
fn external_run_with(dir: &Path, p: &str, run_extra: &[&str], ctl_extra: &[&str]) -> Output {
    let s = scenario("paper-line");
    let mut args = vec!["--duration", "20", "--external", "1"];
    args.extend_from_slice(run_extra);
    let run = start_run(&s, dir, p, &args);
    let mut ctl_args = vec![dir.to_str().unwrap(), "--robot", "1"];
    ctl_args.extend_from_slice(ctl_extra);
    let ctl = start_python("external_follower.py", &ctl_args);
    let out = wait_with_watchdog(run, WATCHDOG);
    let ctl_out = wait_with_watchdog(ctl, WATCHDOG);
    assert_ok(&out);
    assert_py_ok(&ctl_out, "external_follower.py");
    out
}

#[test]
fn events_beside_an_outside_controller_log_the_same_bytes_whatever_its_timing() {
    // Robot 2 (an agent process) loses its link for 3 s and then moves to a new slot, while an
    // outside controller drives robot 1: once on time, once with random sleeps before each
    // command.
    let events = [
        "--event",
        "t=5s link=2 outage=true",
        "--event",
        "t=8s link=2 outage=false",
        "--event",
        "t=10s robot=2 l_d=140",
    ];
    let tmp = temp_dir("live-ext-events");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    external_run_with(&a, &prefix("exev-a"), &events, &[]);
    external_run_with(&b, &prefix("exev-b"), &events, &["--jitter-ms", "0.3"]);
    assert!(
        log_bytes(&a) == log_bytes(&b),
        "the controller's timing changed the log"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    let events = summary["events"]
        .as_array()
        .expect("events in summary.json");
    assert_eq!(events.len(), 3, "{events:?}");
}

#[test]
fn a_python_controller_drives_a_follower_into_its_slot_and_two_runs_log_the_same_bytes() {
    let tmp = temp_dir("live-external");
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    external_run(&a, &prefix("ext-a"));
    let ipc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("ipc.json")).unwrap()).unwrap();
    assert_eq!(ipc["wake"], "events");
    assert_eq!(ipc["robots"][1]["external"], true);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    let f1 = summary["followers"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["id"] == 1)
        .unwrap();
    assert_eq!(
        f1["within_band"], true,
        "robot 1 did not reach its slot: {f1}"
    );
    assert!(f1["final_err_l"].as_f64().unwrap().abs() < 5.0, "{f1}");
    assert!(f1["final_err_phi"].as_f64().unwrap().abs() < 0.05, "{f1}");
    external_run(&b, &prefix("ext-b"));
    assert!(
        log_bytes(&a) == log_bytes(&b),
        "two runs with the same external controller logged different bytes"
    );
}

#[test]
fn a_controller_that_never_connects_fails_the_run_naming_its_robot_and_leaves_no_shared_memory() {
    let tmp = temp_dir("live-absent");
    let dir = tmp.path().join("r");
    let p = prefix("absent");
    let run = start_run(
        &scenario("paper-line"),
        &dir,
        &p,
        &[
            "--duration",
            "2",
            "--external",
            "2",
            "--external-timeout",
            "2",
        ],
    );
    let out = wait_with_watchdog(run, Duration::from_mins(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr:\n{err}");
    assert!(
        err.contains("no outside controller took robot(s) 2 within 2s"),
        "stderr:\n{err}"
    );
    assert!(
        files_with_prefix(&p).is_empty(),
        "{:?}",
        files_with_prefix(&p)
    );
}

#[test]
fn a_controller_that_stops_sending_fails_the_run_naming_its_robot_and_step() {
    let tmp = temp_dir("live-stops");
    let dir = tmp.path().join("r");
    let p = prefix("stops");
    let run = start_run(
        &scenario("paper-line"),
        &dir,
        &p,
        &[
            "--duration",
            "5",
            "--external",
            "1",
            "--step-deadline-ms",
            "500",
        ],
    );
    let ctl = start_python(
        "external_follower.py",
        &[dir.to_str().unwrap(), "--robot", "1", "--stop-at", "1500"],
    );
    let out = wait_with_watchdog(run, WATCHDOG);
    let ctl_out = wait_with_watchdog(ctl, WATCHDOG);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr:\n{err}");
    assert!(
        err.contains("robot(s) 1 sent no command for step 1500"),
        "stderr:\n{err}"
    );
    assert!(
        files_with_prefix(&p).is_empty(),
        "{:?}",
        files_with_prefix(&p)
    );
    drop(ctl_out);
}

/// `formation run paper-line --duration 2 --realtime FACTOR` with `extra`, its wall time and
/// summary.json.
fn paced_run(dir: &Path, factor: &str, extra: &[&str]) -> (Duration, serde_json::Value) {
    let t0 = std::time::Instant::now();
    let child = formation()
        .args(["run", &scenario("paper-line"), "--quiet", "--no-plots"])
        .args(["--duration", "2", "--realtime", factor, "--out"])
        .arg(dir)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation");
    let out = wait_with_watchdog(child, WATCHDOG);
    let wall = t0.elapsed();
    assert_ok(&out);
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    (
        wall,
        serde_json::from_str(&text).expect("summary.json is JSON"),
    )
}

/// The paced loop took `simulated / factor`, never less and at most 1 s more, and summary.json
/// says so.
fn assert_paced(summary: &serde_json::Value, factor: f64, simulated: f64) {
    let rt = &summary["realtime"];
    let num = |k: &str| {
        rt[k]
            .as_f64()
            .unwrap_or_else(|| panic!("realtime.{k} in {rt}"))
    };
    assert_eq!(num("factor"), factor);
    assert_eq!(num("steps"), 4000.0, "{rt}");
    // The schedule is absolute, so the loop is never early; how late it ends is the machine's
    // (wake-ups 100 ms late were measured here under load): bounded generously, not timed.
    let want = simulated / factor;
    assert!(
        num("wall_s") >= 0.99 * want && num("wall_s") < want + 1.0,
        "the paced loop took {} s, not {want} s (at most 1 s late): {rt}",
        num("wall_s")
    );
    assert!(
        num("achieved_factor") <= 1.01 * factor
            && num("achieved_factor") > simulated / (want + 1.0),
        "{rt}"
    );
    for k in [
        "missed",
        "lateness_p50_ms",
        "lateness_p99_ms",
        "lateness_max_ms",
    ] {
        assert!(num(k) >= 0.0, "{rt}");
    }
    assert!(num("lateness_p50_ms") <= num("lateness_p99_ms"), "{rt}");
    assert!(num("lateness_p99_ms") <= num("lateness_max_ms"), "{rt}");
}

#[test]
fn realtime_paces_two_simulated_seconds_to_two_wall_seconds_and_changes_no_byte_of_the_log() {
    let tmp = temp_dir("realtime");
    let (paced, fast) = (tmp.path().join("paced"), tmp.path().join("fast"));
    let p = prefix("rt");
    let (wall, summary) = paced_run(&paced, "1", &["--iox-prefix", &p]);
    assert_paced(&summary, 1.0, 2.0);
    // Start-up and the end of the run come on top of the paced loop, never off it.
    assert!(wall >= Duration::from_secs(2), "{wall:?}");
    assert!(wall < Duration::from_secs(30), "watchdog: {wall:?}");
    let out = wait_with_watchdog(
        start_run(
            &scenario("paper-line"),
            &fast,
            &prefix("fast"),
            &["--duration", "2"],
        ),
        WATCHDOG,
    );
    assert_ok(&out);
    assert!(
        log_bytes(&paced) == log_bytes(&fast),
        "pacing changed the log"
    );
    let fast: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fast.join("summary.json")).unwrap()).unwrap();
    assert!(
        fast.get("realtime").is_none(),
        "an unpaced run reports pacing"
    );
    assert!(
        files_with_prefix(&p).is_empty(),
        "{:?}",
        files_with_prefix(&p)
    );
}

#[test]
fn realtime_with_a_factor_paces_the_in_process_run_too() {
    let tmp = temp_dir("realtime-fast");
    let (wall, summary) = paced_run(tmp.path(), "4", &["--in-process"]);
    assert_paced(&summary, 4.0, 2.0);
    assert!(wall >= Duration::from_millis(500), "{wall:?}");
}

/// True when this test runs as root (CI does), which may raise a priority.
fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("Uid:"))
        .is_some_and(|u| u.split_whitespace().nth(1) == Some("0"))
}

/// The scheduling policy of process `pid` (field 41 of /proc/PID/stat: 0 normal, 1 FIFO).
fn policy_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command name, which is in parentheses: field 3 is the first.
    let rest = &stat[stat.rfind(')')? + 2..];
    rest.split_whitespace().nth(41 - 3)?.parse().ok()
}

#[test]
fn a_paced_run_gets_a_higher_priority_and_fifo_only_when_paced() {
    let tmp = temp_dir("priority");
    let root = is_root();
    let (_, auto) = paced_run(&tmp.path().join("auto"), "4", &[]);
    let want = if root { "nice -10" } else { "normal" };
    assert_eq!(auto["realtime"]["priority"], want, "{}", auto["realtime"]);
    // Under SCHED_FIFO every process of the run is FIFO, and the log is the same bytes.
    let fifo = tmp.path().join("fifo");
    let child = formation()
        .args(["run", &scenario("paper-line"), "--quiet", "--no-plots"])
        .args([
            "--duration",
            "2",
            "--realtime",
            "2",
            "--priority",
            "fifo",
            "--out",
        ])
        .arg(&fifo)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation");
    let orch = child.id();
    let mut policies = Vec::new();
    formation_tests::wait_until("the plant", Duration::from_mins(1), || {
        policies = formation_tests::processes_of(orch, formation_tests::Role::Plant)
            .into_iter()
            .chain(formation_tests::processes_of(
                orch,
                formation_tests::Role::Agent,
            ))
            .filter_map(policy_of)
            .collect();
        policies.len() == 4 || !root
    });
    let out = wait_with_watchdog(child, WATCHDOG);
    if !root {
        assert_eq!(out.status.code(), Some(2), "{out:?}");
        return;
    }
    assert_ok(&out);
    assert_eq!(policies, vec![1; 4], "the plant's and agents' policies");
    assert!(log_bytes(&fifo) == log_bytes(&tmp.path().join("auto")));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fifo.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["realtime"]["priority"], "fifo 10");
    // Not without --realtime: exit 2, nothing started.
    let none = tmp.path().join("none");
    let out = formation_tests::run(
        &[
            "run",
            &scenario("paper-line"),
            "--priority",
            "fifo",
            "--out",
            none.to_str().unwrap(),
        ],
        WATCHDOG,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("only for a paced run"));
    assert!(!none.exists(), "a refused run wrote its folder");
}
