//! The network between this machine and a host (docs/remote.md, "Supervision"): an outage of
//! the link is reported by the bridge, naming the host, and a short one is survived; idle TCP
//! connections to a host's port do not keep runs out. Each test makes its own two network
//! namespaces joined by a veth pair and removes them when it ends, also when it fails. Needs
//! root (CI runs as root).

use formation_tests::remote::{OneHost, WATCHDOG, in_process, start_run, stderr};
use formation_tests::{KillOnDrop, assert_log_holds_what_stderr_says, assert_ok, log_bytes};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn a_link_outage_is_reported_as_the_host_s_and_a_short_one_is_survived() {
    let one = OneHost::new("remote-outage");
    let (net, dir) = (&one.net, &one.dir);
    let mut host = one.host();

    // 0.3 s without a packet either way, in the middle of a paced 3 s run: the same log as
    // in-process.
    let want = in_process("paper-line", &dir.path().join("ref"), &["--duration", "3"]);
    let mut args = one.args_for("3");
    args.extend_from_slice(&["--realtime", "1"]);
    let out = dir.path().join("short");
    let run = start_run(net, "paper-line", &out, "short", &args);
    let _seen = host.nth_run(1);
    std::thread::sleep(Duration::from_secs(1));
    net.outage(true);
    std::thread::sleep(Duration::from_millis(300));
    net.outage(false);
    let o = formation_tests::wait_with_watchdog(run, WATCHDOG);
    assert_ok(&o);
    assert!(log_bytes(&out) == want, "the log differs from --in-process");

    // 3 s: the bridge's deadline (3/4 of the run's) names the host and the link, and comes
    // before the run's own deadline, which would name only robots.
    let out = dir.path().join("long");
    let run = start_run(net, "paper-line", &out, "long", &one.args());
    let _seen = host.nth_run(2);
    std::thread::sleep(Duration::from_millis(500));
    net.outage(true);
    let o = formation_tests::wait_with_watchdog(run, WATCHDOG);
    net.outage(false);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("host host1 (")
            && err.contains("the host hangs or the link to it is down")
            && err.contains("error: bridge to host1 ("),
        "{err}"
    );
    assert!(!err.contains("sent no command for step"), "{err}");
    assert_log_holds_what_stderr_says(&out, &err);
    // Once the link is back, the host learns that the run is over, and stays up.
    formation_tests::wait_until("the host to drop the run", WATCHDOG, || {
        host.text().matches("stopped").count() >= 1
    });
    assert!(host.alive(), "the host ended:\n{}", host.text());
}

#[test]
fn idle_connections_to_a_host_do_not_keep_runs_out() {
    let one = OneHost::new("remote-idle");
    let (net, dir) = (&one.net, &one.dir);
    let host = one.host();
    // 1,000 TCP connections that never say a word, held open from the orchestrator's side
    // (zenoh's defaults let 100 of them hold every place for 10 s).
    let hold = format!(
        "import socket, time\n\
         s = [socket.create_connection(('{}', 7447)) for _ in range(1000)]\n\
         print('held', flush=True)\n\
         time.sleep(600)\n",
        net.host_ip
    );
    let mut holder = Command::new("ip")
        .args(["netns", "exec", &net.a, "python3", "-c", &hold])
        .stdout(Stdio::piped())
        .spawn()
        .expect("start the holder");
    let said = BufReader::new(holder.stdout.take().unwrap()).lines().next();
    let _holder = KillOnDrop(Some(holder));
    assert!(matches!(said, Some(Ok(ref l)) if l == "held"), "{said:?}");

    let args = one.args_for("1");
    let out = dir.path().join("run");
    let o = formation_tests::wait_with_watchdog(
        start_run(net, "paper-line", &out, "idle", &args),
        WATCHDOG,
    );
    assert_ok(&o);
    assert!(host.said("finished after"), "{}", host.text());
}
