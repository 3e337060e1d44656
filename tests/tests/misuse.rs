//! Outside controllers that send what they should not (docs/protocol.md, "What an outside
//! controller may send"), and run folders that already hold a run. Every run has its own
//! iceoryx2 prefix and a watchdog; every controller is killed when its test ends.

use formation_tests::{
    assert_ok, formation, log_bytes, python, python_file, scenario, short_run, temp_dir,
    wait_with_watchdog,
};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const WATCHDOG: Duration = Duration::from_mins(2);

fn prefix(tag: &str) -> String {
    format!("misuse_{}_{tag}_", std::process::id())
}

/// A child killed on drop (a controller blocked on a run that has gone).
struct Killed(Option<Child>);

impl Drop for Killed {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `formation run paper-line --external 1` for `duration` s, robot 1 driven by
/// `external_follower.py` with `ctl` options; the run's output and how long it took.
fn external_run(dir: &Path, tag: &str, duration: &str, ctl: &[&str]) -> (Output, Duration) {
    let t0 = Instant::now();
    let run = formation()
        .args(["run", &scenario("paper-line"), "--quiet", "--no-plots"])
        .args(["--duration", duration, "--external", "1", "--out"])
        .arg(dir)
        .args(["--iox-prefix", &prefix(tag)])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation");
    let _ctl = Killed(Some(
        Command::new(python())
            .arg(python_file("external_follower.py"))
            .arg(dir)
            .args(["--robot", "1"])
            .args(ctl)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start python"),
    ));
    let out = wait_with_watchdog(run, WATCHDOG);
    (out, t0.elapsed())
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn an_outside_controller_that_commands_a_robot_it_was_not_given_stops_the_run_naming_it() {
    let tmp = temp_dir("misuse-robot");
    for other in ["2", "0"] {
        let dir = tmp.path().join(format!("r{other}"));
        let (out, _) = external_run(
            &dir,
            &format!("robot{other}"),
            "2",
            &["--also-robot", other],
        );
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "stderr:\n{err}");
        // Refused at step 0, or at step 1 when the plant had every command of step 0 (the
        // agent's and the controller's own) before it read the stray one: it is never applied
        // either way, and the plant names the step it was collecting.
        assert!(
            err.contains("the outside controller of robot(s) 1 (pid ")
                && (err.contains(&format!(") sent a command for robot {other} at step 0;"))
                    || err.contains(&format!(") sent a command for robot {other} at step 1;")))
                && err.contains("outside controllers may command only robot(s) 1 (--external)"),
            "stderr:\n{err}"
        );
        // The orchestrator names the step it was waiting on when it saw the exit: 0, or 1 when
        // step 0's record had already reached it. The plant's own line above names step 0.
        assert!(
            err.contains("plant exited with code 1 at step 0")
                || err.contains("plant exited with code 1 at step 1"),
            "stderr:\n{err}"
        );
    }
}

#[test]
fn commands_stamped_with_another_step_stop_the_run_and_a_valid_one_is_never_lost() {
    let tmp = temp_dir("misuse-step");
    // Steps 1..3 first, then step 0's own: refused at the first, at step 0, every time (the
    // issue saw step 0's command lost in 1 of 10 runs, and the others taken).
    for i in 0..3 {
        let dir = tmp.path().join(format!("first{i}"));
        let (out, _) = external_run(
            &dir,
            &format!("first{i}"),
            "2",
            &["--ahead", "3", "--ahead-first"],
        );
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "stderr:\n{err}");
        assert!(
            err.contains("sent a command for robot 1 stamped step 1 at step 0"),
            "stderr:\n{err}"
        );
        assert!(!err.contains("sent no command"), "stderr:\n{err}");
    }
    // Step k's own, then k+1..k+3: refused, never taken for a later step.
    let dir = tmp.path().join("after");
    let (out, _) = external_run(&dir, "after", "2", &["--ahead", "3"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "stderr:\n{err}");
    assert!(
        err.contains("stamped step") || err.contains("a second command for robot 1"),
        "stderr:\n{err}"
    );
}

#[test]
fn a_controller_with_random_timing_logs_the_same_bytes_as_a_prompt_one() {
    let tmp = temp_dir("misuse-jitter");
    let prompt = tmp.path().join("prompt");
    let (out, _) = external_run(&prompt, "prompt", "0.5", &[]);
    assert_ok(&out);
    let late = tmp.path().join("late");
    let (out, _) = external_run(&late, "late", "0.5", &["--jitter-ms", "1.5"]);
    assert_ok(&out);
    assert!(
        log_bytes(&prompt) == log_bytes(&late),
        "the controller's timing changed the log"
    );
}

#[test]
fn a_connected_controller_that_sends_nothing_for_step_0_fails_within_the_step_deadline() {
    let tmp = temp_dir("misuse-step0");
    let dir = tmp.path().join("r");
    let (out, took) = external_run(&dir, "step0", "2", &["--stop-at", "0"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "stderr:\n{err}");
    assert!(
        err.contains("robot(s) 1 sent no command for step 0 within 1s"),
        "stderr:\n{err}"
    );
    // Not --external-timeout (30 s) plus the deadline: the controller was there.
    assert!(took < Duration::from_secs(15), "took {took:?}");
}

fn run_into(scen: &str, out: &Path, extra: &[&str]) -> Output {
    short_run(
        &scenario(scen),
        out,
        &[&["--duration", "0.2", "--in-process"], extra].concat(),
    )
}

#[test]
fn a_run_folder_that_holds_another_run_is_refused_unless_overwrite_removes_it_first() {
    let tmp = temp_dir("misuse-folder");
    let x = tmp.path().join("x");
    assert_ok(&formation_tests::run(
        &[
            "run",
            &scenario("paper-line"),
            "--duration",
            "0.2",
            "--in-process",
            "--quiet",
            "--out",
            x.to_str().unwrap(),
        ],
        WATCHDOG,
    ));
    assert_ok(&formation_tests::run(
        &["export", x.to_str().unwrap()],
        WATCHDOG,
    ));
    let before: Vec<String> = names(&x);
    assert!(
        before.iter().any(|n| std::path::Path::new(n)
            .extension()
            .is_some_and(|e| e == "svg")),
        "{before:?}"
    );
    let out = run_into("chain-10", &x, &[]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "stderr:\n{err}");
    assert!(
        err.contains("holds another run's files (")
            && err.contains("log.bin")
            && err.contains("summary.json"),
        "{err}"
    );
    assert!(err.contains("--overwrite"), "{err}");
    assert_eq!(names(&x), before, "a refused run changed the folder");
    // --overwrite: only chain-10's files are left.
    assert_ok(&run_into("chain-10", &x, &["--overwrite"]));
    let after = names(&x);
    assert_eq!(
        after,
        ["log.bin", "scenario.toml", "summary.json"],
        "{after:?}"
    );
    let scen = std::fs::read_to_string(x.join("scenario.toml")).unwrap();
    assert!(scen.contains("chain-10"), "{scen}");
}

/// The file names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}
