//! Planned failures and re-parenting (`fail = R`, `robot = R, parent = P`): the same log bytes in
//! every mode of running, the failed robot's process really killed and nothing left behind, an
//! unplanned death still an error, and the recovery numbers against the log.

use formation_tests::log::{errors, header, poses};
use formation_tests::*;
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

fn summary(d: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_failure_gives_the_same_log_in_every_mode_and_kills_only_a_process_left_without_robots() {
    let tmp = temp_dir("fail-modes");
    let modes: [&[&str]; 3] = [
        &["--in-process"],
        &["--agents-per-process", "1"],
        &["--agents-per-process", "4"],
    ];
    let mut logs = Vec::new();
    for (i, mode) in modes.iter().enumerate() {
        let d = tmp.path().join(format!("r{i}"));
        let scen = scenario("chain-10-failure");
        let mut args = vec!["run", &scen, "--quiet", "--no-plots", "--duration", "36"];
        args.extend_from_slice(&["--log-every", "100", "--out", d.to_str().unwrap()]);
        args.extend_from_slice(mode);
        let (out, pid) = run_with_pid(&args, Duration::from_mins(4));
        assert_ok(&out);
        assert!(
            iox_files_of(pid).is_empty(),
            "{mode:?}: {:?}",
            iox_files_of(pid)
        );
        let killed = &summary(&d)["processes"]["killed"];
        match i {
            1 => {
                let k = &killed[0];
                assert_eq!(k["process"], "agent of robot 5", "{killed}");
                assert_eq!(k["step"], 60_000);
                assert!(k["exit"].as_str().unwrap().contains("SIGKILL"), "{k}");
                assert_eq!(killed.as_array().unwrap().len(), 1);
            }
            // In-process, and robot 5 sharing its process with 4, 6 and 7: nothing is killed.
            _ => assert!(killed.is_null(), "{mode:?}: {killed}"),
        }
        logs.push(log_bytes(&d));
    }
    assert!(logs[1] == logs[0], "one robot per process: another log");
    assert!(logs[2] == logs[0], "four robots per process: another log");
    // From step 60,000 robot 5 is stopped (mode 4, zero command) and does not move.
    let log = &logs[0];
    let h = header(log);
    let changes = h["tree_changes"]
        .as_array()
        .expect("the header lists the tree's changes");
    assert_eq!(changes[0]["change"], "fail");
    let records = poses(log, 10);
    let at = |step: u64| records.iter().find(|r| r.0 == step).expect("logged").1[5];
    assert_eq!(
        at(60_000),
        at(72_000),
        "the failed robot stopped where it was"
    );
    assert_ne!(at(59_900), at(60_000), "it moved until then");
}

#[test]
fn an_unplanned_death_still_ends_a_run_with_a_planned_failure() {
    let tmp = temp_dir("fail-unplanned");
    let out = tmp.path().join("run");
    let child = formation()
        .args([
            "run",
            &scenario("chain-10-failure"),
            "--quiet",
            "--no-plots",
        ])
        .args([
            "--agents-per-process",
            "1",
            "--step-deadline-ms",
            "500",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation");
    let orch = child.id();
    let agents = || {
        let mut v: Vec<u32> = children_of(orch)
            .into_iter()
            .filter(|&p| role_of(p) == Some(Role::Agent))
            .collect();
        v.sort_unstable();
        v
    };
    let t0 = Instant::now();
    while agents().len() < 10 && t0.elapsed() < Duration::from_mins(1) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let victim = agents()[2];
    let _ = std::process::Command::new("kill")
        .args(["-9", &victim.to_string()])
        .status();
    let got = wait_with_watchdog(child, Duration::from_mins(2));
    let err = String::from_utf8_lossy(&got.stderr);
    assert_eq!(got.status.code(), Some(1), "{err}");
    assert!(
        err.contains("agent of robot 2 was killed by signal 9 (SIGKILL) at step"),
        "{err}"
    );
    assert!(iox_files_of(orch).is_empty());
}

#[test]
fn events_that_change_the_tree_are_refused_where_the_run_cannot_do_them() {
    let scen = scenario("chain-10-failure");
    let tmp = temp_dir("fail-refused");
    let d = tmp.path().join("run");
    let out = short_run(&scen, &d, &["--external", "5"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--external 5: robot 5 fails at step 60000"),
        "{err}"
    );
    let out = short_run(&scen, &d, &["--event", "t=1s fail=0"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--event: \"t=1s fail=0\": fail: robot 0 is the leader"),
        "{err}"
    );
}

/// Follower `id`'s parent and slot at step `k` of chain-10-failure, written out from the
/// scenario: robot 6 follows robot 5 until the failure at step 60,000, then robot 4 from where
/// it is, then from step 70,000 the slot (60 px, 5 pi/6).
fn target(id: usize, k: usize, p: &[Vec<[f64; 3]>]) -> (usize, f64, f64) {
    let pi = std::f64::consts::PI;
    match (id, k) {
        (6, 60_000..70_000) => {
            let (l, phi) = errors(p[60_000][6], p[60_000][4], 0.0, 0.0);
            (4, l, phi)
        }
        (6, 70_000..) => (4, 60.0, 5.0 * pi / 6.0),
        _ => (id - 1, 60.0, pi),
    }
}

#[test]
fn the_failure_recovery_in_the_summary_is_what_the_log_says() {
    let tmp = temp_dir("fail-recovery");
    let d = tmp.path().join("run");
    let args = ["--duration", "45", "--log-every", "1", "--in-process"];
    assert_ok(&short_run(&scenario("chain-10-failure"), &d, &args));
    let log = log_bytes(&d);
    let dt = header(&log)["dt"].as_f64().unwrap();
    let p: Vec<Vec<[f64; 3]>> = poses(&log, 10).into_iter().map(|r| r.1).collect();
    let s = summary(&d);
    let events = s["events"].as_array().unwrap();
    assert_eq!(events[0]["what"], "fail=5 orphans=\"grandparent\"");
    let mut checked = 0;
    for ev in events {
        let start = ev["step"].as_u64().unwrap() as usize;
        let ids: Vec<u64> = ev["recovery"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["follower"].as_u64().unwrap())
            .collect();
        assert_eq!(
            ids,
            [1, 2, 3, 4, 6, 7, 8, 9],
            "the failed robot has no recovery"
        );
        for r in ev["recovery"].as_array().unwrap() {
            let id = r["follower"].as_u64().unwrap() as usize;
            let errs: Vec<(f64, f64)> = (start..p.len())
                .map(|k| {
                    let (parent, l_d, phi_d) = target(id, k, &p);
                    errors(p[k][id], p[k][parent], l_d, phi_d)
                })
                .collect();
            let inside = |e: &(f64, f64)| e.0.abs() < 0.01 * 60.0 && e.1.abs() < 0.01;
            let back = errs
                .iter()
                .rposition(|e| !inside(e))
                .map_or(Some(0), |last| (last + 1 < errs.len()).then_some(last + 1));
            let got = r["recovery_s"].as_f64();
            match (back, got) {
                (Some(b), Some(g)) => assert!((b as f64 * dt - g).abs() <= 1.001 * dt, "F{id}"),
                (None, None) => {}
                other => panic!("F{id} after step {start}: log and summary disagree: {other:?}"),
            }
            let until = back.map_or(errs.len(), |b| b + 1);
            let peak = errs[..until].iter().map(|e| e.0.abs()).fold(0.0, f64::max);
            let gl = r["peak_err_l"].as_f64().unwrap();
            assert!(
                (gl - peak).abs() <= 1e-6 * peak.max(1.0),
                "F{id}: {gl} vs {peak}"
            );
            checked += usize::from(peak > 1.0);
        }
    }
    // Not vacuous: robot 6 closing up at 35 s moved it and robots behind it well off their slots.
    assert!(checked >= 3, "{events:?}");
    let f5 = &s["followers"][4];
    assert_eq!(
        (f5["id"].as_u64(), f5["failed_s"].as_f64()),
        (Some(5), Some(30.0))
    );
    assert_eq!(
        s["followers"][5]["parent"], 4,
        "robot 6 ends behind robot 4"
    );
}
