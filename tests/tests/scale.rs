//! Past ten thousand (issue 31, item 1): the ceiling is the machine, not a constant. A run of up to
//! a million robots is accepted; one that does not fit the machine is refused before anything
//! starts, with the estimate in the message; a hundred thousand robots run multi-process, bit for
//! bit as in process. Nothing here is timed.

use formation_tests::*;
use std::time::Duration;

#[test]
fn a_million_robots_are_accepted_and_one_more_is_refused_naming_the_bound() {
    let tmp = temp_dir("scale-bound");
    let out = tmp.path().join("r");
    let out_s = out.to_str().unwrap();
    let o = run(
        &[
            "run",
            "chain-100",
            "--followers",
            "1000000",
            "--quiet",
            "--out",
            out_s,
        ],
        Duration::from_mins(1),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(
        err.contains("--followers: must be 1 ..= 999999, got 1000000"),
        "stderr: {err}"
    );
    // A million robots logged at every step for 100 s: 200,001 records of 152 MB, far more than
    // any disk here. Refused by the estimate (not by the bound), with its figures.
    let o = run(
        &[
            "run",
            "chain-100",
            "--followers",
            "999999",
            "--duration",
            "100",
            "--log-every",
            "1",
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
        err.contains("not enough disk space")
            && err.contains("log.bin would take 30.4 TB (200001 records of 152000008 B"),
        "stderr: {err}"
    );
    assert!(!out.exists(), "nothing is written for a refused run");
}

#[test]
fn a_hundred_thousand_robots_run_multi_process_bit_for_bit_as_in_process() {
    let tmp = temp_dir("scale-100k");
    let common = [
        "--followers",
        "99999",
        "--duration",
        "0.002",
        "--log-every",
        "2",
    ];
    let multi = tmp.path().join("multi");
    let o = short_run("chain-100", &multi, &common);
    assert_ok(&o);
    let inproc = tmp.path().join("in");
    let mut args = common.to_vec();
    args.push("--in-process");
    let o = short_run("chain-100", &inproc, &args);
    assert_ok(&o);
    let (a, b) = (log_bytes(&multi), log_bytes(&inproc));
    // Steps 0, 2 and 4 of 100,000 robots, after the header.
    assert!(a.len() > 3 * 152 * 100_000, "log.bin holds three records");
    assert!(
        a == b,
        "the multi-process log differs from the in-process one"
    );
}
