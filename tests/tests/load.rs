//! `--placement auto` and `--spin-us auto` (the defaults) on a busy machine (issue 26, item 11):
//! beside other work or another formation run, a multi-process run neither pins nor polls; an
//! explicit placement is kept. The log is the same either way (bit_identity.rs runs both
//! placements); here only the choice is checked, never a time.

use formation_tests::*;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Busy loops, one per allowed CPU, killed when dropped (also when the test fails).
struct Hogs(Vec<Child>);

impl Hogs {
    fn start() -> Self {
        Hogs(
            allowed_cpus()
                .iter()
                .map(|_| {
                    Command::new("sh")
                        .args(["-c", "while :; do :; done"])
                        .spawn()
                        .expect("a busy loop")
                })
                .collect(),
        )
    }
}

impl Drop for Hogs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A run's `summary.json` `processes` and its standard error.
fn processes_and_stderr(out: &Path, extra: &[&str]) -> (serde_json::Value, String) {
    let mut args = vec![
        "run",
        "paper-line",
        "--duration",
        "0.2",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = run(&args, Duration::from_mins(4));
    assert_ok(&o);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    (
        s["processes"].clone(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn on_busy_cpus_the_default_run_neither_pins_nor_polls_and_says_why() {
    let tmp = temp_dir("busy");
    let hogs = Hogs::start();
    let (p, err) = processes_and_stderr(&tmp.path().join("run"), &[]);
    drop(hogs);
    assert_eq!(p["placement"], "os", "{p}\n{err}");
    assert_eq!(p["spin_us"], 0, "{p}");
    assert!(
        p["plant_cpu"].is_null() && p["agent_cpus"] == serde_json::json!([]),
        "{p}"
    );
    assert!(
        err.contains("of the CPUs busy: placement os, --spin-us 0")
            || err.contains("live: placement os"),
        "{err}"
    );
}

#[test]
fn an_explicit_placement_and_spin_are_kept_on_busy_cpus() {
    let tmp = temp_dir("busy-explicit");
    let hogs = Hogs::start();
    let (p, err) = processes_and_stderr(
        &tmp.path().join("run"),
        &["--placement", "spread", "--spin-us", "300"],
    );
    drop(hogs);
    assert_eq!(p["placement"], "spread", "{p}");
    assert_eq!(p["spin_us"], 300, "{p}");
    if allowed_cpus().len() >= 2 {
        assert_eq!(p["plant_cpu"], allowed_cpus()[0], "{p}");
    }
    assert!(!err.contains("placement os"), "{err}");
}

#[test]
fn a_run_beside_another_live_run_is_not_pinned() {
    let tmp = temp_dir("beside");
    let first_out = tmp.path().join("first");
    // A paced run: it leaves the CPUs nearly idle, so only its presence can say "busy".
    let first = formation()
        .args([
            "run",
            "paper-line",
            "--realtime",
            "1",
            "--duration",
            "600",
            "--quiet",
        ])
        .args(["--no-plots", "--placement", "spread", "--out"])
        .arg(&first_out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = first.id();
    let mut guard = KillOnDrop(Some(first));
    wait_until("the first run's start", Duration::from_mins(1), || {
        first_out
            .join("log.bin")
            .metadata()
            .is_ok_and(|m| m.len() > 1000)
    });
    let (p, err) = processes_and_stderr(&tmp.path().join("second"), &[]);
    assert_eq!(p["placement"], "os", "{p}\n{err}");
    assert!(err.contains("other formation run"), "{err}");
    let _ = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status();
    let o = wait_with_watchdog(guard.0.take().unwrap(), Duration::from_mins(1));
    assert_eq!(o.status.code(), Some(130));
}
