//! Robots on another machine (`formation host`, `formation run --hosts`; docs/remote.md). Each
//! test makes its own two network namespaces joined by a veth pair, with addresses that exist
//! only inside them (10.77.x.1 for the orchestrator's side, 10.77.x.2 for the hosts'), and removes
//! them when it ends, also when it fails. Every process has a watchdog and every run its own
//! iceoryx2 prefix. Needs root (CI runs as root).

use formation_tests::remote::{
    Host, Net, OneHost, WATCHDOG, files_with_prefix, in_process, prefix, secret_file, start_run,
    stderr,
};
use formation_tests::{
    Role, assert_log_holds_what_stderr_says, assert_ok, iox_files_of, is_gone, log_bytes,
    processes_of, temp_dir, wait_until, wait_with_watchdog,
};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

#[test]
fn followers_on_other_hosts_log_the_same_bytes_as_the_in_process_run() {
    let net = Net::new();
    let dir = temp_dir("remote-bits");
    let secret = secret_file(dir.path(), "secret", "a-shared-secret-of-the-test\n");
    let sec = secret.to_str().unwrap();
    let mut host1 = Host::start(&net, 7447, &secret, dir.path());
    let host2 = Host::start(&net, 7448, &secret, dir.path());
    let e1 = net.endpoint(7447);
    let both = format!("{e1},{}", net.endpoint(7448));
    let cases: [(&str, &str, Vec<&str>); 3] = [
        // Both followers on host1.
        (
            "paper-line",
            "2",
            vec!["--hosts", &e1, "--place", "host1=1-2"],
        ),
        // Automatic split over this machine and two hosts: 0-2 here, 3-5 on host1, 6-9 on host2.
        ("chain-10", "1", vec!["--hosts", &both]),
        // Link latency, jitter and loss stay simulated and seeded.
        (
            "triangle-lossy",
            "2",
            vec!["--hosts", &both, "--place", "host2=1-2"],
        ),
    ];
    for (i, (scen, secs, extra)) in cases.iter().enumerate() {
        let reference = dir.path().join(format!("{scen}-in"));
        let want = in_process(scen, &reference, &["--duration", secs]);
        let out = dir.path().join(format!("{scen}-remote"));
        let mut args = vec!["--duration", secs, "--secret-file", sec];
        args.extend_from_slice(extra);
        let run = start_run(&net, scen, &out, &format!("bits{i}"), &args);
        let o = wait_with_watchdog(run, WATCHDOG);
        assert_ok(&o);
        assert!(
            log_bytes(&out) == want,
            "{scen}: the log differs from --in-process"
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let hosts = summary["processes"]["hosts"]
            .as_array()
            .expect("hosts in summary.json");
        assert!(!hosts.is_empty(), "{scen}: {hosts:?}");
        assert!(files_with_prefix(&prefix(&format!("bits{i}"))).is_empty());
    }
    let summary = std::fs::read_to_string(dir.path().join("chain-10-remote/summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(
        s["processes"]["hosts"][0]["robots"],
        serde_json::json!([3, 4, 5])
    );
    assert_eq!(
        s["processes"]["hosts"][1]["robots"],
        serde_json::json!([6, 7, 8, 9])
    );
    assert_eq!(s["processes"]["agent_processes"], 3);
    // One host served two runs and is still up.
    assert!(host1.alive(), "host1 ended:\n{}", host1.text());
    assert!(
        host1.text().matches("finished after").count() == 2,
        "{}",
        host1.text()
    );
    drop(host2);
}

/// Planned failures and re-parenting with robots on a host: the host is sent every parent its
/// robots have over the run and runs their failures itself, so the log is the in-process one.
#[test]
fn failures_and_re_parenting_on_a_host_log_the_same_bytes_as_the_in_process_run() {
    let one = OneHost::new("remote-fail");
    let host = one.host();
    let dir = one.dir.path();
    // Robot 5 fails (6 then follows 4); robot 8 takes robot 2 as its parent where it is.
    let events = [
        "--event",
        "t=0.5s fail=5",
        "--event",
        "t=1s robot=8 parent=2",
        "--duration",
        "2",
    ];
    let want = in_process("chain-10", &dir.join("in"), &events);
    // Robot 5 alone on the host (the bridge departs at the failure, as an agent process would);
    // 5 and 9 (the host's agent process of robot 5 runs on with none); 5-9 (the new parents 4
    // and 2 are on this machine).
    let cases = [
        ("host1=5", vec![5]),
        ("host1=5,9", vec![5, 9]),
        ("host1=5-9", vec![5, 6, 7, 8, 9]),
    ];
    for (i, (place, robots)) in cases.into_iter().enumerate() {
        let out = dir.join(format!("remote{i}"));
        let sec = one.secret.to_str().unwrap();
        let mut args = vec![
            "--secret-file",
            sec,
            "--hosts",
            &one.endpoint,
            "--place",
            place,
        ];
        args.extend_from_slice(&events);
        let tag = format!("fail{i}");
        let o = wait_with_watchdog(start_run(&one.net, "chain-10", &out, &tag, &args), WATCHDOG);
        assert_ok(&o);
        assert!(
            log_bytes(&out) == want,
            "{place}: the log differs from --in-process"
        );
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(
            s["processes"]["hosts"][0]["robots"],
            serde_json::json!(robots)
        );
        assert_eq!(s["followers"][4]["failed_s"].as_f64(), Some(0.5), "{place}");
        assert_eq!(s["followers"][7]["parent"], 2, "{place}");
        let killed = s["processes"]["killed"].as_array().map_or(0, Vec::len);
        assert_eq!(killed, usize::from(i == 0), "{place}: {}", s["processes"]);
        assert!(files_with_prefix(&prefix(&tag)).is_empty());
    }
    drop(host);
}

#[test]
fn a_killed_orchestrator_a_hung_host_and_a_killed_host_are_handled() {
    let one = OneHost::new("remote-sup");
    let (net, dir, secret) = (&one.net, &one.dir, &one.secret);
    let mut host = one.host();
    let args = one.args();

    // The orchestrator is killed with -9: the host drops the run and stays up.
    let mut run = start_run(net, "paper-line", &dir.path().join("k"), "orch", &args);
    let seen = host.nth_run(1);
    // The two followers placed there run in agent processes of the host's own: one per CPU of
    // the host, here one per robot.
    assert_eq!(
        processes_of(host.pid(), Role::Agent).len(),
        host_processes(2),
        "{}",
        host.text()
    );
    // A second orchestrator meanwhile is told the host is busy.
    let other = start_run(net, "paper-line", &dir.path().join("b"), "busy", &args);
    let o = wait_with_watchdog(other, WATCHDOG);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("busy with run"), "{}", stderr(&o));
    run.kill().unwrap();
    let _ = run.wait();
    wait_until("the host to drop the run", WATCHDOG, || {
        host.said("bridge went away")
    });
    // Nothing of the run is left on the host: no agent process, no shared memory.
    seen.assert_all_gone();
    assert!(host.alive(), "the host ended:\n{}", host.text());
    // A kill -9 leaves the run's shared-memory files (nothing removes them as it dies; the next
    // run with that prefix does): the test removes its own.
    for f in files_with_prefix(&prefix("orch")) {
        let _ = std::fs::remove_file(f);
    }
    assert!(files_with_prefix(&prefix("orch")).is_empty());

    // The host hangs (SIGSTOP): the bridge's deadline names host, robots and step.
    let run = start_run(net, "paper-line", &dir.path().join("s"), "hang", &args);
    let _ = host.nth_run(2);
    std::thread::sleep(Duration::from_millis(300));
    let pid = host.child.id().to_string();
    signal("-STOP", &pid);
    let o = wait_with_watchdog(run, WATCHDOG);
    signal("-CONT", &pid);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("host host1 (") && err.contains("sent no commands for step"),
        "{err}"
    );
    assert!(files_with_prefix(&prefix("hang")).is_empty());
    wait_until("the host to drop the hung run", WATCHDOG, || {
        host.text().matches("bridge went away").count() == 2
    });

    // The host is killed with -9 mid-run: exit 1 naming host, robots and step.
    let run = start_run(net, "paper-line", &dir.path().join("h"), "host", &args);
    let seen = host.nth_run(3);
    std::thread::sleep(Duration::from_millis(500));
    host.child.kill().unwrap();
    let _ = host.child.wait();
    let o = wait_with_watchdog(run, WATCHDOG);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("host host1 (") && err.contains("went away at step"),
        "{err}"
    );
    assert!(err.contains("robot(s) 1, 2"), "{err}");
    assert!(files_with_prefix(&prefix("host")).is_empty());
    // Its agent processes died with it (parent death signal); its files stay until the next
    // `formation host` (or `formation run`) on the machine starts and removes them. Whether they
    // are still there at this point is not asserted: the other tests' runs in parallel remove
    // the files of dead pids too (seen in CI).
    wait_until("the dead host's agent processes to end", WATCHDOG, || {
        seen.procs.iter().all(|&p| is_gone(p))
    });
    let dead = host.pid();
    let _next = Host::start(net, 7449, secret, dir.path());
    assert_eq!(iox_files_of(dead), Vec::<String>::new());
}

#[test]
fn a_remote_agent_killed_or_hung_mid_run_is_reported_with_robot_host_and_step() {
    let one = OneHost::new("remote-agent");
    let (net, dir) = (&one.net, &one.dir);
    let mut host = one.host();
    let args = one.args();
    let out = dir.path().join("a");
    let run = start_run(net, "paper-line", &out, "agent", &args);
    let seen = host.nth_run(1);
    std::thread::sleep(Duration::from_millis(500));
    let agents = processes_of(host.pid(), Role::Agent);
    assert_eq!(agents.len(), host_processes(2), "{}", host.text());
    // The host starts its agent processes in robot order: the last one has robot 2.
    signal("-9", &agents[agents.len() - 1].to_string());
    let o = wait_with_watchdog(run, WATCHDOG);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("host host1 (")
            && (err.contains("the agent of robot 2 was killed by signal 9 (SIGKILL) at step")
                || err.contains(
                    "the agent of robots 1..=2 was killed by signal 9 (SIGKILL) at step"
                )),
        "{err}"
    );
    assert_log_holds_what_stderr_says(&out, &err);
    assert!(files_with_prefix(&prefix("agent")).is_empty());
    // The host dropped the run, left nothing of it and waits for the next.
    seen.assert_all_gone();
    assert!(host.said("was killed by signal 9"), "{}", host.text());
    assert!(host.alive(), "the host ended:\n{}", host.text());

    // A remote agent process that hangs (SIGSTOP): the host's deadline, half the run's, names
    // the robot; then the host kills it (a stopped process dies of SIGKILL too).
    let out = dir.path().join("s");
    let run = start_run(net, "paper-line", &out, "stopped", &args);
    let seen = host.nth_run(2);
    std::thread::sleep(Duration::from_millis(500));
    let agents = processes_of(host.pid(), Role::Agent);
    signal("-STOP", &agents[0].to_string());
    let o = wait_with_watchdog(run, WATCHDOG);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("host host1 (")
            && err.contains("the agent process(es) of robot(s) 1")
            && err.contains("sent no command for step")
            && err.contains("within 500ms"),
        "{err}"
    );
    assert_log_holds_what_stderr_says(&out, &err);
    seen.assert_all_gone();
    assert!(host.alive(), "the host ended:\n{}", host.text());
}

#[test]
fn a_wrong_secret_or_an_unreachable_host_is_refused_before_anything_starts() {
    let net = Net::new();
    let dir = temp_dir("remote-refused");
    let secret = secret_file(dir.path(), "secret", "the-right-secret-0123456789\n");
    let wrong = secret_file(dir.path(), "wrong", "not-the-right-secret-987654\n");
    let host = Host::start(&net, 7447, &secret, dir.path());
    let ep = net.endpoint(7447);
    let place = ["--hosts", ep.as_str(), "--place", "host1=1-2"];

    // A wrong secret: refused on both sides, nothing started on the host.
    let mut args = vec!["--secret-file", wrong.to_str().unwrap()];
    args.extend_from_slice(&place);
    let o = wait_with_watchdog(
        start_run(&net, "paper-line", &dir.path().join("w"), "wrong", &args),
        WATCHDOG,
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("wrong secret"), "{}", stderr(&o));
    assert!(host.said("refused a run: wrong secret"), "{}", host.text());
    assert!(!host.said("started run"), "{}", host.text());
    assert!(files_with_prefix(&prefix("wrong")).is_empty());
    // Found by the pre-flight check, before any process or file of the run.
    assert!(stderr(&o).contains("nothing was started"), "{}", stderr(&o));
    assert!(
        !dir.path().join("w").exists(),
        "the refused run made its folder"
    );

    // An endpoint where nothing listens: exit 1 naming it, nothing started.
    let mut args = vec!["--secret-file", secret.to_str().unwrap()];
    let nobody = net.endpoint(7999);
    args.extend_from_slice(&["--hosts", &nobody, "--place", "host1=1-2"]);
    let o = wait_with_watchdog(
        start_run(&net, "paper-line", &dir.path().join("u"), "unreach", &args),
        WATCHDOG,
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("cannot reach host1 ({nobody})"))
            && err.contains("nothing was started"),
        "{err}"
    );
    assert!(
        !dir.path().join("u").exists(),
        "the unreachable run made its folder"
    );
}

#[test]
fn bad_remote_options_are_refused_with_exit_2() {
    let dir = temp_dir("remote-bad");
    let secret = secret_file(dir.path(), "secret", "a-shared-secret-of-the-test\n");
    let short = secret_file(dir.path(), "short", "short\n");
    let out = dir.path().join("r");
    let (sec, out) = (secret.to_str().unwrap(), out.to_str().unwrap());
    let base = ["run", "paper-line", "--quiet", "--no-plots", "--out", out];
    let cases: [(&[&str], &str); 5] = [
        (&["--hosts", "tcp/10.77.0.2:7447"], "--secret-file"),
        (
            &[
                "--hosts",
                "tcp/10.77.0.2:7447",
                "--secret-file",
                short.to_str().unwrap(),
            ],
            "at least 16",
        ),
        (
            &["--hosts", "10.77.0.2:7447", "--secret-file", sec],
            "tcp/ADDRESS:PORT",
        ),
        (
            &[
                "--hosts",
                "tcp/10.77.0.2:7447",
                "--place",
                "host2=1",
                "--secret-file",
                sec,
            ],
            "host2",
        ),
        (
            &[
                "--hosts",
                "tcp/10.77.0.2:7447",
                "--place",
                "host1=7",
                "--secret-file",
                sec,
            ],
            "robot 7",
        ),
    ];
    for (extra, says) in cases {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        let o = formation_tests::run(&args, WATCHDOG);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{extra:?}: {}", stderr(&o));
        assert!(
            !Path::new(out).join("log.bin").exists(),
            "{extra:?} started a run"
        );
    }
}

/// Agent processes a host starts for `robots` robots: one per CPU, at most one per robot.
fn host_processes(robots: usize) -> usize {
    robots.min(formation_tests::allowed_cpus().len().max(1))
}

fn signal(sig: &str, pid: &str) {
    assert!(
        Command::new("kill")
            .args([sig, pid])
            .status()
            .unwrap()
            .success()
    );
}
