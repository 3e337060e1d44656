//! End-to-end tests: they start the real `formation`, `plant` and `agent` binaries.
//!
//! Every test runs in its own temporary folder; every orchestrator picks its own iceoryx2 prefix
//! (`fm_<pid>_<seq>_`), so tests can run in parallel. A watchdog kills a run that hangs, and
//! every test checks that no process and no shared-memory file of its runs is left behind.

use formation_tests::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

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

/// A long run of chain-10 (600 s) that is up and stepping, with what it had while it ran.
struct LongRun {
    child: Child,
    seen: Seen,
}

/// Starts a long run of chain-10 and waits until its plant and agents are up and stepping; checks
/// it runs one agent process per robot and that its own files exist (the positive control of
/// every later "nothing left behind").
fn start_long_run(out: &Path) -> LongRun {
    let child = spawn_run(
        &[
            "run",
            &scenario("chain-10"),
            "--quiet",
            "--no-plots",
            "--duration",
            "600",
            // Pinned as on idle CPUs, whatever else the tests run beside it.
            "--placement",
            "spread",
        ],
        out,
    );
    let orch = child.id();
    // Guard the child until the run is up: a failed wait must not leave it running.
    let mut guard = KillOnDrop(Some(child));
    wait_until("the start of the run", Duration::from_mins(1), || {
        processes_of(orch, Role::Agent).len() >= 10
            && processes_of(orch, Role::Plant).len() == 1
            && out.join("log.bin").metadata().is_ok_and(|m| m.len() > 1000)
    });
    // Ten robots, one agent process each (the default `auto` hosting up to 64 robots).
    assert_eq!(processes_of(orch, Role::Agent).len(), 10);
    let seen = Seen::now(orch);
    LongRun {
        child: guard.0.take().unwrap(),
        seen,
    }
}

/// Starts `formation <args> --out <out>` with its output piped.
fn spawn_run(args: &[&str], out: &Path) -> Child {
    formation()
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn agent_pid_of_robot(orch: u32, robot: usize) -> u32 {
    // Agents are started in robot order after the plant, so pids grow with the robot id.
    processes_of(orch, Role::Agent)[robot]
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
    let LongRun { child, seen } = start_long_run(&out);
    signal(agent_pid_of_robot(seen.orch, 4), "-9");
    let o = wait_with_watchdog(child, Duration::from_mins(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert!(err.contains("robot 4"), "stderr: {err}");
    assert!(
        err.contains("SIGKILL") && err.contains("at step"),
        "stderr: {err}"
    );
    seen.assert_all_gone();
    // The log holds every finished step and reads back.
    assert_log_holds_what_stderr_says(&out, &err);
}

#[test]
fn kill_9_of_the_plant_is_reported_with_the_plant_and_step_and_leaves_nothing() {
    let tmp = temp_dir("killplant");
    let out = tmp.path().join("run");
    let LongRun { child, seen } = start_long_run(&out);
    let plant = processes_of(seen.orch, Role::Plant);
    assert_eq!(plant.len(), 1, "one plant process");
    signal(plant[0], "-9");
    let o = wait_with_watchdog(child, Duration::from_mins(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    let line = err
        .lines()
        .find(|l| l.contains("plant"))
        .unwrap_or_else(|| panic!("no line names the plant; stderr: {err}"));
    assert!(
        line.contains("SIGKILL") && line.contains("at step"),
        "stderr: {err}"
    );
    seen.assert_all_gone();
    assert_log_holds_what_stderr_says(&out, &err);
}

#[test]
fn ctrl_c_stops_everything_keeps_the_log_and_leaves_nothing() {
    let tmp = temp_dir("sigint");
    let out = tmp.path().join("run");
    let LongRun { child, seen } = start_long_run(&out);
    signal(seen.orch, "-INT");
    // A bounded wait, not a speed check: the run has 600 s to go, so stopping at all is the point.
    let o = wait_with_watchdog(child, Duration::from_mins(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "stderr: {err}");
    assert!(
        err.contains("interrupted by SIGINT at step"),
        "stderr: {err}"
    );
    seen.assert_all_gone();
    assert_log_holds_what_stderr_says(&out, &err);
}

#[test]
fn kill_9_of_the_orchestrator_takes_its_processes_and_the_next_run_starts_clean() {
    let tmp = temp_dir("orphans");
    let out = tmp.path().join("run");
    let LongRun { mut child, seen } = start_long_run(&out);
    signal(seen.orch, "-9");
    let _ = child.wait();
    wait_until("the end of the orphans", Duration::from_secs(30), || {
        seen.procs.iter().all(|&p| is_gone(p))
    });
    // Its files stay (nobody was left to remove them) until the next run removes the resources
    // of dead runs.
    assert!(
        seen.files.iter().any(|f| Path::new(f).exists()),
        "the killed run's files vanished by themselves: {:?}",
        seen.files
    );
    let after = tmp.path().join("after");
    assert_ok(&short_run(
        &scenario("paper-line"),
        &after,
        &["--duration", "0.5"],
    ));
    seen.assert_all_gone();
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
            "--placement",
            "spread",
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
    // `spread`, the placement `auto` takes on idle CPUs: the plant on the first allowed CPU, the three agent
    // processes on CPUs of their own if there are enough, else in contiguous blocks over all,
    // the smaller ones first.
    let cpus = allowed_cpus();
    let p = &s["processes"];
    if cpus.len() >= 2 {
        assert_eq!(p["plant_cpu"], cpus[0]);
        assert_eq!(p["agent_cpus"], serde_json::json!(spread(3, &cpus)));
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
        // Above the 50 ms of the latency alone: a link that dropped its jitter fails here.
        assert!((0.055..0.08).contains(&delay), "mean delay {delay}");
    }
}

#[test]
fn a_chain_of_200_robots_runs_with_one_process_each() {
    let tmp = temp_dir("n200");
    let out = tmp.path().join("run");
    let child = spawn_run(
        &[
            "run",
            &scenario("chain-100"),
            "--quiet",
            "--no-plots",
            "--followers",
            "199",
            "--agents-per-process",
            "1",
            "--duration",
            "0.5",
        ],
        &out,
    );
    let orch = child.id();
    let mut child = KillOnDrop(Some(child));
    // Count the run's processes from outside while it runs: every agent is up before step 0
    // completes and stays until the last step, so the largest count seen is the number started.
    let (mut agents, mut plants) = (0, 0);
    wait_until("the end of the run", Duration::from_mins(4), || {
        agents = agents.max(processes_of(orch, Role::Agent).len());
        plants = plants.max(processes_of(orch, Role::Plant).len());
        child.0.as_mut().unwrap().try_wait().unwrap().is_some()
    });
    let o = wait_with_watchdog(child.0.take().unwrap(), Duration::from_mins(1));
    assert_ok(&o);
    assert_eq!((agents, plants), (200, 1), "agent and plant processes seen");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["robots"].as_array().unwrap().len(), 200);
    assert_eq!(s["steps"], 1000);
    assert_eq!(s["processes"]["agent_processes"], 200);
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
    let LongRun { child, seen } = start_long_run(&out);
    signal(agent_pid_of_robot(seen.orch, 3), "-STOP");
    // The run has 600 s to go: ending at all means the deadline (1 s) caught the hang.
    let o = wait_with_watchdog(child, Duration::from_mins(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert!(
        err.contains("robot(s) 3 sent no command for step"),
        "stderr: {err}"
    );
    seen.assert_all_gone();
}

#[test]
fn a_hung_plant_is_named_within_the_step_deadline_and_leaves_nothing() {
    let tmp = temp_dir("hangplant");
    let out = tmp.path().join("run");
    let LongRun { child, seen } = start_long_run(&out);
    let plant = processes_of(seen.orch, Role::Plant);
    assert_eq!(plant.len(), 1, "one plant process");
    signal(plant[0], "-STOP");
    let o = wait_with_watchdog(child, Duration::from_mins(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert!(
        err.contains("the plant made no progress on step") && err.contains("the log holds steps"),
        "stderr: {err}"
    );
    seen.assert_all_gone();
    assert_log_holds_what_stderr_says(&out, &err);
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
        ("--realtime", "\"-1\" is not a real-time factor"),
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

#[test]
fn a_too_low_open_file_limit_or_a_robot_that_does_not_exist_is_bad_input() {
    let tmp = temp_dir("nofile");
    let out = tmp.path().join("r");
    let bin = bin_dir().join("formation");
    // `ulimit -n` sets the hard limit too, so the run cannot raise it.
    let o = wait_with_watchdog(
        Command::new("bash")
            .arg("-c")
            .arg(format!(
                "ulimit -n 100 && exec {} run chain-10 --duration 0.5 --quiet --no-plots --out {}",
                bin.display(),
                out.display()
            ))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        Duration::from_mins(1),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("10 agent processes need about 134 open files but the limit is 100"),
        "{err}"
    );
    let o = run(
        &[
            "run",
            "paper-line",
            "--external",
            "7",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_mins(1),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--external 7: the scenario has robots 0 to 2"),
        "{err}"
    );
}

/// The CPU of each of `m` agent processes under the placement `spread`, written out from
/// its documented rule (not from the orchestrator's code): a CPU of its own after the plant's when
/// there are more CPUs than processes, else contiguous blocks over every CPU, the smaller first.
fn spread(m: usize, cpus: &[usize]) -> Vec<usize> {
    let n = cpus.len();
    if n > m {
        return cpus[1..=m].to_vec();
    }
    let (base, extra) = (m / n, m % n);
    (0..n)
        .flat_map(|c| std::iter::repeat_n(cpus[c], base + usize::from(c >= n - extra)))
        .collect()
}

#[test]
fn the_running_processes_are_pinned_where_the_spread_placement_says() {
    let cpus = allowed_cpus();
    let tmp = temp_dir("affinity");
    let out = tmp.path().join("run");
    let LongRun { child, seen } = start_long_run(&out);
    let of = |p: u32| cpus_allowed_of(&p.to_string()).expect("a process of the running run");
    let plant = of(processes_of(seen.orch, Role::Plant)[0]);
    // In start order, which is robot order: agent process i hosts robot i.
    let agents: Vec<Vec<usize>> = processes_of(seen.orch, Role::Agent)
        .into_iter()
        .map(of)
        .collect();
    signal(seen.orch, "-INT");
    let o = wait_with_watchdog(child, Duration::from_mins(1));
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    seen.assert_all_gone();
    if cpus.len() < 2 {
        // One CPU: nothing is pinned.
        assert_eq!(plant, cpus);
        assert!(agents.iter().all(|a| *a == cpus), "{agents:?}");
        return;
    }
    assert_eq!(plant, vec![cpus[0]], "the plant's CPUs");
    let want: Vec<Vec<usize>> = spread(10, &cpus).into_iter().map(|c| vec![c]).collect();
    assert_eq!(agents, want, "the agent processes' CPUs, robot by robot");
}

/// Every thread of the plant process of run `orch` (none before it runs): its name and CPUs.
fn plant_threads(orch: u32) -> Vec<(String, Vec<usize>)> {
    let Some(&plant) = processes_of(orch, Role::Plant).first() else {
        return Vec::new();
    };
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{plant}/task")) else {
        return Vec::new();
    };
    tasks
        .flatten()
        .filter_map(|t| {
            let comm = std::fs::read_to_string(t.path().join("comm")).ok()?;
            let tid = t.file_name().to_string_lossy().into_owned();
            Some((
                comm.trim().to_owned(),
                cpus_allowed_of(&format!("{plant}/task/{tid}"))?,
            ))
        })
        .collect()
}

/// A run of 300 robots (from 256 up) steps the plant on two threads: the live plant process has a
/// thread `plant-worker`, pinned to the second allowed CPU (the main thread to the first); with
/// one CPU it has none.
#[test]
fn the_plant_of_a_large_run_has_a_second_thread_on_the_second_cpu() {
    let cpus = allowed_cpus();
    let tmp = temp_dir("worker");
    let out = tmp.path().join("run");
    let child = spawn_run(
        &[
            "run",
            "chain-100",
            "--followers",
            "299",
            "--quiet",
            "--no-plots",
            "--log-every",
            "1000",
            "--duration",
            "600",
            "--placement",
            "spread",
        ],
        &out,
    );
    let orch = child.id();
    let mut guard = KillOnDrop(Some(child));
    // Until the worker is pinned (with one CPU: until steps are logged), however slowly a busy
    // machine runs the steps.
    let mut threads = Vec::new();
    wait_until("the plant's threads", Duration::from_mins(3), || {
        threads = plant_threads(orch);
        if cpus.len() < 2 {
            out.join("log.bin").metadata().is_ok_and(|m| m.len() > 1000)
        } else {
            threads
                .iter()
                .any(|(c, a)| c == "plant-worker" && a.len() == 1)
        }
    });
    let seen = Seen::now(orch);
    signal(orch, "-INT");
    let o = wait_with_watchdog(guard.0.take().unwrap(), Duration::from_mins(1));
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    seen.assert_all_gone();
    let worker: Vec<&Vec<usize>> = threads
        .iter()
        .filter(|(c, _)| c == "plant-worker")
        .map(|(_, a)| a)
        .collect();
    let main: Vec<&Vec<usize>> = threads
        .iter()
        .filter(|(c, _)| c == "plant")
        .map(|(_, a)| a)
        .collect();
    if cpus.len() < 2 {
        assert!(worker.is_empty(), "{threads:?}");
        return;
    }
    assert_eq!(
        worker,
        vec![&vec![cpus[1]]],
        "the plant's threads: {threads:?}"
    );
    assert_eq!(
        main,
        vec![&vec![cpus[0]]],
        "the plant's threads: {threads:?}"
    );
}
