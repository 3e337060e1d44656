//! The live view in Foxglove (docs/foxglove.md) seen by a real client of the protocol: the
//! Python `websockets` client of `python/tests/foxglove_client.py` (subprotocol
//! `foxglove.sdk.v1`, messages decoded with `foxglove-schemas-protobuf`) watches runs in process
//! and multi-process and a replay, and checks what it saw against the log; clients that send
//! junk or vanish mid-run change nothing; a port in use is refused before the run starts.

use formation_tests::{
    assert_ok, formation, log_bytes, python, python_file, run, temp_dir, wait_with_watchdog,
};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

const WATCHDOG: Duration = Duration::from_mins(4);

/// A started `formation` whose stderr is read as it comes: the URL it serves on, and the rest.
struct Served {
    child: Child,
    url: String,
    stderr: JoinHandle<String>,
}

/// Starts `formation ARGS` and waits until it says where it serves (`ws://...`).
fn serve(args: &[&str]) -> Served {
    let mut child = formation()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation");
    let err = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    let stderr = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            if let Some(i) = line.find("ws://") {
                let url: String = line[i..]
                    .chars()
                    .take_while(|c| !c.is_whitespace() && *c != ';')
                    .collect();
                let _ = tx.send(url);
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let Ok(url) = rx.recv_timeout(Duration::from_mins(1)) else {
        let _ = child.kill();
        let _ = child.wait();
        panic!("no ws:// URL on stderr:\n{}", stderr.join().unwrap());
    };
    Served { child, url, stderr }
}

impl Served {
    /// Waits for the run (with a watchdog); its exit status and whole stderr.
    fn wait(self) -> (Output, String) {
        let out = wait_with_watchdog(self.child, WATCHDOG);
        (out, self.stderr.join().unwrap())
    }
}

fn client(url: &str, run_dir: &Path, extra: &[&str]) -> Child {
    Command::new(python())
        .arg(python_file("tests/foxglove_client.py"))
        .arg(url)
        .arg(run_dir)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the python client")
}

fn assert_client_ok(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "foxglove_client.py failed ({:?}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or("")).expect("the client's JSON line")
}

fn assert_run_ok(out: &Output, stderr: &str) {
    assert!(
        out.status.success(),
        "formation failed ({:?}):\n{stderr}",
        out.status
    );
}

/// `formation run paper-line` for 15 s paced at real time, quiet, no plots, into `dir`: long
/// enough for a Python client to start and connect on a loaded machine.
fn run_args<'a>(dir: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "run",
        "paper-line",
        "--duration",
        "15",
        "--realtime",
        "1",
        "--quiet",
        "--no-plots",
        "--out",
        dir,
    ];
    a.extend_from_slice(extra);
    a
}

fn plain_log(tmp: &Path, tag: &str, extra: &[&str]) -> Vec<u8> {
    let dir = tmp.join(tag);
    let d = dir.to_str().unwrap();
    let mut a = vec![
        "run",
        "paper-line",
        "--duration",
        "15",
        "--quiet",
        "--no-plots",
        "--out",
        d,
    ];
    a.extend_from_slice(extra);
    assert_ok(&run(&a, WATCHDOG));
    log_bytes(&dir)
}

/// A prefix of this test process and `tag`, never the automatic `fm_<pid>_<seq>_`.
fn prefix(tag: &str) -> String {
    format!("fox_{}_{tag}_", std::process::id())
}

#[test]
fn a_websocket_client_sees_runs_move_as_logged_and_changes_no_byte_of_the_log() {
    let tmp = temp_dir("foxglove-live");
    let p = prefix("live");
    for (tag, mode) in [
        ("in", vec!["--in-process"]),
        ("multi", vec!["--iox-prefix", &p]),
    ] {
        let dir = tmp.path().join(tag);
        let d = dir.to_str().unwrap();
        let mut extra = mode.clone();
        extra.extend_from_slice(&["--foxglove", "127.0.0.1:0"]);
        let served = serve(&run_args(d, &extra));
        assert!(served.url.starts_with("ws://127.0.0.1:"), "{}", served.url);
        assert!(
            !served.url.ends_with(":0"),
            "port 0 is replaced by the one picked"
        );
        let url = served.url.clone();
        let watcher = client(&url, &dir, &["--min-poses", "10"]);
        let (out, stderr) = served.wait();
        assert_run_ok(&out, &stderr);
        let seen = assert_client_ok(&wait_with_watchdog(watcher, WATCHDOG));
        assert!(seen["last_step"].as_u64().unwrap() > seen["first_step"].as_u64().unwrap());
        assert_layout_reads_what_is_served(&seen["topics"]);
        if tag == "multi" {
            let ipc: serde_json::Value =
                serde_json::from_slice(&std::fs::read(dir.join("ipc.json")).unwrap()).unwrap();
            assert_eq!(ipc["foxglove"], url.as_str());
        }
        let plain = plain_log(tmp.path(), &format!("{tag}-plain"), &mode);
        assert!(
            log_bytes(&dir) == plain,
            "{tag}: a watched run logged other bytes"
        );
    }
}

/// Every topic that docs/foxglove-layout.json reads (its 3D panel's `topics`, its plots' and
/// table's message paths) is one the server advertised; `/robot_<i>/...` is taken as robot 1's,
/// since the layout shows more robots than paper-line has.
fn assert_layout_reads_what_is_served(advertised: &serde_json::Value) {
    let advertised: Vec<&str> = advertised
        .as_array()
        .expect("the client lists the advertised topics")
        .iter()
        .filter_map(serde_json::Value::as_str)
        .collect();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/foxglove-layout.json");
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut read = Vec::new();
    layout_topics(&layout, "", &mut read);
    assert!(read.len() >= 5, "{read:?}");
    for topic in read {
        let as_robot_1 = match topic.strip_prefix("/robot_") {
            Some(rest) => format!("/robot_1/{}", rest.split_once('/').map_or("", |r| r.1)),
            None => topic.clone(),
        };
        assert!(
            advertised.contains(&as_robot_1.as_str()),
            "the layout reads {topic}, not among {advertised:?}"
        );
    }
}

/// The topics a Foxglove layout reads, below the object key `key`.
fn layout_topics(v: &serde_json::Value, key: &str, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                if k == "topics"
                    && let Some(t) = x.as_object()
                {
                    out.extend(t.keys().cloned());
                }
                layout_topics(x, k, out);
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| layout_topics(x, key, out)),
        serde_json::Value::String(s)
            if matches!(key, "value" | "topicPath") && s.starts_with('/') =>
        {
            out.push(s.split('.').next().unwrap_or(s).to_owned());
        }
        _ => {}
    }
}

#[test]
fn clients_that_send_junk_or_vanish_mid_run_never_stop_it_or_change_its_log() {
    let tmp = temp_dir("foxglove-junk");
    let dir = tmp.path().join("junk");
    let d = dir.to_str().unwrap();
    let p = prefix("junk");
    let served = serve(&run_args(
        d,
        &["--iox-prefix", &p, "--foxglove", "127.0.0.1:0"],
    ));
    let url = served.url.clone();
    let junk = client(&url, &dir, &["--garbage", "--min-poses", "10"]);
    let gone = client(&url, &dir, &["--drop-after", "3"]);
    let (out, stderr) = served.wait();
    assert_run_ok(&out, &stderr);
    assert_client_ok(&wait_with_watchdog(junk, WATCHDOG));
    let dropped = assert_client_ok(&wait_with_watchdog(gone, WATCHDOG));
    assert_eq!(dropped["dropped_after"], 3);
    let plain = plain_log(
        tmp.path(),
        "plain",
        &["--iox-prefix", &prefix("junk-plain")],
    );
    assert!(log_bytes(&dir) == plain, "junk clients changed the log");
}

#[test]
fn a_port_in_use_or_a_bad_address_is_exit_2_before_the_run_starts() {
    let tmp = temp_dir("foxglove-bad");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    for (i, addr) in [format!("127.0.0.1:{port}"), "192.0.2.1:8765".into()]
        .iter()
        .enumerate()
    {
        let dir = tmp.path().join(format!("r{i}"));
        let out = run(
            &[
                "run",
                "paper-line",
                "--quiet",
                "--out",
                dir.to_str().unwrap(),
                "--foxglove",
                addr,
            ],
            WATCHDOG,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{addr}: {err}");
        assert!(err.contains("cannot listen there"), "{addr}: {err}");
        assert!(!dir.join("log.bin").exists(), "{addr}: the run started");
    }
    for bad in ["nonsense", "127.0.0.1:99999", ":8765"] {
        let out = run(&["run", "paper-line", "--foxglove", bad], WATCHDOG);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("is not HOST:PORT"), "{bad}: {err}");
    }
    let out = run(
        &["replay", tmp.path().join("none").to_str().unwrap()],
        WATCHDOG,
    );
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_replay_serves_the_finished_run_to_a_client_and_exits_at_its_end() {
    let tmp = temp_dir("foxglove-replay");
    let dir = tmp.path().join("r");
    let d = dir.to_str().unwrap();
    assert_ok(&run(
        &[
            "run",
            "paper-line",
            "--duration",
            "6",
            "--in-process",
            "--quiet",
            "--no-plots",
            "--out",
            d,
        ],
        WATCHDOG,
    ));
    let served = serve(&["replay", d, "--foxglove", "127.0.0.1:0", "--realtime", "3"]);
    let watcher = client(&served.url, &dir, &["--min-poses", "10"]);
    let (out, stderr) = served.wait();
    assert_run_ok(&out, &stderr);
    let seen = assert_client_ok(&wait_with_watchdog(watcher, WATCHDOG));
    assert_eq!(
        seen["last_step"], 12_000,
        "the replay ends with the last step"
    );
}
