//! End-to-end tests: they start the real `formation`, `plant` and `agent` binaries.
//!
//! Every test runs in its own temporary folder; every orchestrator picks its own iceoryx2 prefix
//! (`fm_<pid>_<seq>_`), so tests can run in parallel. A watchdog kills a run that hangs, and
//! every test checks that no process and no shared-memory file of its runs is left behind.

use formation_tests::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn every_shipped_scenario_gives_the_in_process_log_bit_for_bit() {
    let tmp = temp_dir("same");
    for name in [
        "paper-line",
        "paper-triangle",
        "triangle-h0",
        "circle-line",
        "circle-triangle",
        "chain-10",
    ] {
        let (a, b) = (
            tmp.path().join(format!("{name}-mp")),
            tmp.path().join(format!("{name}-ip")),
        );
        let s = scenario(name);
        assert_ok(&short_run(&s, &a, &["--duration", "3"]));
        assert_ok(&short_run(&s, &b, &["--duration", "3", "--in-process"]));
        let (la, lb) = (log_bytes(&a), log_bytes(&b));
        assert!(la.len() > 1000, "{name}: log too short");
        assert!(
            la == lb,
            "{name}: multi-process log differs from the in-process log"
        );
    }
}

#[test]
fn a_repeated_run_gives_the_same_log_and_hosting_or_waking_does_not_change_it() {
    let tmp = temp_dir("repeat");
    let s = scenario("chain-10");
    let variants: [(&str, &[&str]); 7] = [
        ("a repeated run", &[]),
        ("placement by the OS", &["--placement", "os"]),
        ("everything on one core", &["--placement", "one-core"]),
        (
            "hosting 4 robots per process",
            &["--agents-per-process", "4"],
        ),
        ("iceoryx2 events", &["--wake", "events"]),
        (
            "purely blocking futex waits",
            &["--wake", "futex", "--spin-us", "0"],
        ),
        (
            "purely blocking event waits",
            &["--wake", "events", "--spin-us", "0"],
        ),
    ];
    let first_dir = tmp.path().join("first");
    assert_ok(&short_run(&s, &first_dir, &["--duration", "2"]));
    let first = log_bytes(&first_dir);
    for (i, (what, extra)) in variants.iter().enumerate() {
        let d = tmp.path().join(format!("r{i}"));
        let mut args = vec!["--duration", "2"];
        args.extend_from_slice(extra);
        assert_ok(&short_run(&s, &d, &args));
        assert!(first == log_bytes(&d), "{what} changed the log");
    }
}

#[test]
fn two_runs_at_once_both_succeed_with_the_log_of_a_run_alone() {
    let tmp = temp_dir("concurrent");
    let s = scenario("paper-triangle");
    let alone = tmp.path().join("alone");
    assert_ok(&short_run(&s, &alone, &["--duration", "3"]));
    let spawn = |d: &Path| {
        formation()
            .args([
                "run",
                &s,
                "--quiet",
                "--no-plots",
                "--duration",
                "3",
                "--out",
            ])
            .arg(d)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (d1, d2) = (tmp.path().join("one"), tmp.path().join("two"));
    let (c1, c2) = (spawn(&d1), spawn(&d2));
    let (o1, o2) = (
        wait_with_watchdog(c1, Duration::from_mins(4)),
        wait_with_watchdog(c2, Duration::from_mins(4)),
    );
    assert_ok(&o1);
    assert_ok(&o2);
    let want = log_bytes(&alone);
    assert!(log_bytes(&d1) == want && log_bytes(&d2) == want);
}

/// Starts a long run and waits until its agents are up and stepping.
fn start_long_run(out: &Path) -> Child {
    let child = formation()
        .args([
            "run",
            &scenario("chain-10"),
            "--quiet",
            "--no-plots",
            "--duration",
            "600",
            "--out",
        ])
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while children_of(child.id()).len() < 11 || !out.join("log.bin").exists() {
        assert!(
            start.elapsed() < Duration::from_mins(1),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(700));
    child
}

fn agent_pid_of_robot(orch: u32, robot: usize) -> u32 {
    // Agents are started in robot order after the plant, so pids grow with the robot id.
    let mut pids: Vec<u32> = children_of(orch)
        .into_iter()
        .filter(|p| {
            std::fs::read_to_string(format!("/proc/{p}/cmdline"))
                .is_ok_and(|c| c.trim_end_matches('\0').ends_with("agent"))
        })
        .collect();
    pids.sort_unstable();
    pids[robot]
}

fn assert_nothing_left(pid: u32) {
    let start = Instant::now();
    while !children_of(pid).is_empty() && start.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        children_of(pid).is_empty(),
        "processes left: {:?}",
        children_of(pid)
    );
    assert!(
        iox_files_of(pid).is_empty(),
        "files left: {:?}",
        iox_files_of(pid)
    );
}

fn signal(pid: u32, sig: &str) {
    assert!(
        Command::new("kill")
            .args([sig, &pid.to_string()])
            .status()
            .unwrap()
            .success()
    );
}

#[test]
fn kill_9_of_an_agent_is_reported_with_its_robot_and_step_and_leaves_nothing() {
    let tmp = temp_dir("kill");
    let out = tmp.path().join("run");
    let child = start_long_run(&out);
    let orch = child.id();
    signal(agent_pid_of_robot(orch, 4), "-9");
    let o = wait_with_watchdog(child, Duration::from_secs(30));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert!(err.contains("robot 4"), "stderr: {err}");
    assert!(
        err.contains("SIGKILL") && err.contains("at step"),
        "stderr: {err}"
    );
    assert_nothing_left(orch);
    // The log holds every finished step and reads back.
    assert!(log_bytes(&out).len() > 1000);
}

#[test]
fn ctrl_c_stops_everything_keeps_the_log_and_leaves_nothing() {
    let tmp = temp_dir("sigint");
    let out = tmp.path().join("run");
    let child = start_long_run(&out);
    let orch = child.id();
    let t = Instant::now();
    signal(orch, "-INT");
    let o = wait_with_watchdog(child, Duration::from_secs(30));
    let stopped = t.elapsed();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "stderr: {err}");
    assert!(err.contains("interrupted at step"), "stderr: {err}");
    assert!(stopped < Duration::from_secs(3), "took {stopped:?}");
    assert_nothing_left(orch);
    assert!(log_bytes(&out).len() > 1000);
}

#[test]
fn kill_9_of_the_orchestrator_takes_its_processes_and_the_next_run_starts_clean() {
    let tmp = temp_dir("orphans");
    let out = tmp.path().join("run");
    let mut child = start_long_run(&out);
    let orch = child.id();
    signal(orch, "-9");
    let _ = child.wait();
    let start = Instant::now();
    while !children_of(orch).is_empty() && start.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        children_of(orch).is_empty(),
        "orphans: {:?}",
        children_of(orch)
    );
    // Its files stay until the next run removes the resources of dead runs.
    let after = tmp.path().join("after");
    assert_ok(&short_run(
        &scenario("paper-line"),
        &after,
        &["--duration", "0.5"],
    ));
    assert!(
        iox_files_of(orch).is_empty(),
        "stale files: {:?}",
        iox_files_of(orch)
    );
}

#[test]
fn a_bad_scenario_exits_2_before_any_process_starts() {
    let tmp = temp_dir("bad");
    let bad = tmp.path().join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(scenario("paper-line")).unwrap() + "\nbogus_field = 1\n",
    )
    .unwrap();
    let out = tmp.path().join("run");
    let o = short_run(bad.to_str().unwrap(), &out, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(
        err.contains("bad.toml") && err.contains("bogus_field"),
        "stderr: {err}"
    );
    assert!(!out.exists(), "a run folder was created for a bad scenario");
    let o = short_run(&scenario("paper-line"), &out, &["--dt", "-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
}

#[test]
fn the_default_run_writes_the_whole_run_folder() {
    let tmp = temp_dir("default");
    let out = tmp.path().join("run");
    let o = run(
        &[
            "run",
            "--quiet",
            "--duration",
            "2",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_mins(4),
    );
    assert_ok(&o);
    for f in [
        "scenario.toml",
        "log.bin",
        "summary.json",
        "trajectories.png",
        "trajectories.svg",
        "errors.png",
        "errors.svg",
        "estimates.png",
    ] {
        let p = out.join(f);
        assert!(
            p.metadata().is_ok_and(|m| m.len() > 100),
            "{f} missing or empty"
        );
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["scenario"], "paper-line");
    assert_eq!(s["steps"], 4000);
    assert_eq!(s["followers"].as_array().unwrap().len(), 2);
    // The default placement, `spread`: the plant on the first allowed CPU, the three agent
    // processes on CPUs of their own if there are enough, else in contiguous blocks over all,
    // the smaller ones first.
    let cpus = allowed_cpus();
    let p = &s["processes"];
    if cpus.len() >= 2 {
        assert_eq!(p["plant_cpu"], cpus[0]);
        let agents: Vec<usize> = if cpus.len() > 3 {
            cpus[1..4].to_vec()
        } else {
            (0..3)
                .map(|i| cpus[(i * cpus.len() + cpus.len() - 1) / 3])
                .collect()
        };
        assert_eq!(p["agent_cpus"], serde_json::json!(agents));
    } else {
        assert!(p["plant_cpu"].is_null(), "{p}");
    }
    let o = run(
        &[
            "export",
            out.to_str().unwrap(),
            "--format",
            "csv",
            "--every",
            "100",
        ],
        Duration::from_mins(1),
    );
    assert_ok(&o);
    let csv = std::fs::read_to_string(out.join("log.csv")).unwrap();
    // 41 logged steps (0, 100, ..., 4000) of 3 robots, plus the header row.
    assert_eq!(csv.lines().count(), 41 * 3 + 1);
}

#[test]
fn impaired_links_are_deterministic_across_runs_and_processes_and_seeds_differ() {
    let tmp = temp_dir("lossy");
    let s = scenario("triangle-lossy");
    let d: Vec<PathBuf> = (0..4).map(|i| tmp.path().join(format!("r{i}"))).collect();
    assert_ok(&short_run(&s, &d[0], &["--duration", "3"]));
    assert_ok(&short_run(&s, &d[1], &["--duration", "3"]));
    assert_ok(&short_run(&s, &d[2], &["--duration", "3", "--in-process"]));
    assert_ok(&short_run(&s, &d[3], &["--duration", "3", "--seed", "7"]));
    let first = log_bytes(&d[0]);
    assert!(first == log_bytes(&d[1]), "a repeated lossy run differs");
    assert!(
        first == log_bytes(&d[2]),
        "the lossy multi-process log differs from in-process"
    );
    assert!(
        first != log_bytes(&d[3]),
        "another seed gave the same realisation"
    );
    // The summary reports what the links did: about 20 % loss; 50 ms latency plus 10 ms normal
    // jitter, delivered in order, so a message waits for every earlier one: the mean delay is
    // above 50 ms (64 ms measured for 3 s).
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d[0].join("summary.json")).unwrap()).unwrap();
    for link in s["links"].as_array().unwrap() {
        let loss = link["loss_rate"].as_f64().unwrap();
        assert!((0.17..0.23).contains(&loss), "loss rate {loss}");
        let delay = link["mean_delay_s"].as_f64().unwrap();
        assert!((0.05..0.08).contains(&delay), "mean delay {delay}");
    }
}

#[test]
fn a_chain_of_200_robots_runs_with_one_process_each() {
    let tmp = temp_dir("n200");
    let out = tmp.path().join("run");
    let o = short_run(
        &scenario("chain-100"),
        &out,
        &["--followers", "199", "--duration", "0.25"],
    );
    assert_ok(&o);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["robots"].as_array().unwrap().len(), 200);
    assert_eq!(s["steps"], 500);
}

#[test]
fn a_sweep_runs_its_grid_multi_process_and_writes_csv_and_plots() {
    let tmp = temp_dir("sweep");
    let out = tmp.path().join("sweep");
    let o = run(
        &[
            "sweep",
            &scenario("paper-triangle"),
            "--latency",
            "0,50ms",
            "--loss",
            "0,0.5",
            "--seeds",
            "2",
            "--duration",
            "1",
            "--jobs",
            "2",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_mins(4),
    );
    assert_ok(&o);
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    // 2 latencies x 2 losses x 2 seeds x 2 followers, plus the header.
    assert_eq!(csv.lines().count(), 2 * 2 * 2 * 2 + 1);
    let delays: Vec<&str> = csv
        .lines()
        .skip(1)
        .filter(|l| l.starts_with("50,"))
        .map(|l| l.split(',').nth(14).unwrap())
        .collect();
    assert!(delays.iter().all(|d| *d == "50"), "mean delays {delays:?}");
    for f in ["sweep-heatmap.png", "sweep-heatmap.svg", "sweep-lines.png"] {
        assert!(out.join(f).metadata().is_ok_and(|m| m.len() > 100), "{f}");
    }
}

#[test]
fn a_hung_agent_is_named_within_the_step_deadline_and_leaves_nothing() {
    let tmp = temp_dir("hang");
    let out = tmp.path().join("run");
    let child = start_long_run(&out);
    let orch = child.id();
    let t = Instant::now();
    signal(agent_pid_of_robot(orch, 3), "-STOP");
    let o = wait_with_watchdog(child, Duration::from_secs(30));
    let took = t.elapsed();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert!(
        err.contains("robot(s) 3 sent no command for step"),
        "stderr: {err}"
    );
    // The default deadline is 1 s; allow for start-up of the check and the teardown.
    assert!(took < Duration::from_secs(5), "took {took:?}");
    assert_nothing_left(orch);
}

#[test]
fn a_run_too_large_for_the_machine_is_refused_up_front_with_the_figure_and_the_limit() {
    let tmp = temp_dir("limits");
    let out = tmp.path().join("b");
    let out_s = out.to_str().unwrap();
    // Issue 11 item 4: 288 GB of link receive buffers (it aborted allocating 144 GB).
    let o = run(
        &[
            "run",
            "paper-line",
            "--duration",
            "1e6",
            "--latency",
            "1e6s",
            "--in-process",
            "--quiet",
            "--out",
            out_s,
        ],
        Duration::from_mins(1),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(
        err.contains("not enough memory: the run needs 288 GB") && err.contains("is available"),
        "stderr: {err}"
    );
    // The same in multi-process mode, where the agent aborted.
    let o = run(
        &[
            "run",
            "paper-line",
            "--duration",
            "1e6",
            "--latency",
            "1e6s",
            "--quiet",
            "--out",
            out_s,
        ],
        Duration::from_mins(1),
    );
    assert_eq!(o.status.code(), Some(2));
    // A log larger than the filesystem: 1e12 steps of 464 B.
    let o = run(
        &[
            "run",
            "paper-line",
            "--duration",
            "5e8",
            "--in-process",
            "--quiet",
            "--out",
            out_s,
        ],
        Duration::from_mins(1),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(
        err.contains("not enough disk space") && err.contains("log.bin would take 464 TB"),
        "stderr: {err}"
    );
    assert!(!out.exists(), "nothing is written for a refused run");
}

#[test]
fn negative_numbers_reach_validation_and_an_unusable_out_exits_2_naming_it() {
    let tmp = temp_dir("cli");
    let out = tmp.path().join("r");
    let out_s = out.to_str().unwrap();
    for (opt, says) in [
        ("--dt", "--dt: must be positive"),
        ("--duration", "--duration: must be positive"),
        (
            "--followers",
            "'--followers <FOLLOWERS>': -1 is not in 0..=",
        ),
        ("--latency", "--latency: must be zero or positive"),
        ("--jitter", "--jitter: must be zero or positive"),
        ("--loss", "--loss: must be a probability"),
        ("--seed", "'--seed <SEED>': -1 is not in 0..="),
        (
            "--step-deadline-ms",
            "'--step-deadline-ms <STEP_DEADLINE_MS>': -1 is not in 1..=",
        ),
        ("--spin-us", "'--spin-us <SPIN_US>': -1 is not in 0..="),
    ] {
        let o = run(
            &["run", "paper-line", opt, "-1", "--quiet", "--out", out_s],
            Duration::from_mins(1),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{opt}: {err}");
        assert!(err.contains(says), "{opt}: {err}");
    }
    let o = run(
        &[
            "run",
            "paper-line",
            "--step-deadline-ms",
            "0",
            "--quiet",
            "--out",
            out_s,
        ],
        Duration::from_mins(1),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
    let file = tmp.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let under = file.join("run");
    for (bad, says) in [
        (file.clone(), "exists and is not a folder".to_string()),
        (under.clone(), format!("{} is not a folder", file.display())),
        (
            PathBuf::from("/dev/null"),
            "exists and is not a folder".to_string(),
        ),
    ] {
        let o = run(
            &[
                "run",
                "paper-line",
                "--duration",
                "0.1",
                "--quiet",
                "--out",
                bad.to_str().unwrap(),
            ],
            Duration::from_mins(1),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", bad.display());
        assert!(
            err.contains(&format!("--out {}: {says}", bad.display())),
            "{}: {err}",
            bad.display()
        );
    }
}
