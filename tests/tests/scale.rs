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

/// `formation bench --scaling` (item 4) at two small sizes: each way of running is measured as
/// its own command, the table has a row per size and way, the CSV the same rows, and the figure
/// is drawn; the memory of each point is that of a real process tree (more than a megabyte). The
/// baseline is left out (it would be built from source); its column is tested in bench.rs.
#[test]
fn the_scaling_bench_measures_every_way_at_every_size_and_draws_the_figure() {
    let tmp = temp_dir("scale-bench");
    let out = tmp.path().join("bench");
    let none = tmp.path().join("no-baseline");
    let o = run(
        &[
            "bench",
            "--scaling",
            "--robots",
            "3,70",
            "--reps",
            "1",
            "--seconds",
            "0.1",
            "--baseline",
            none.to_str().unwrap(),
            "--baseline-src",
            none.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_mins(5),
    );
    assert_ok(&o);
    let table = String::from_utf8_lossy(&o.stdout);
    for row in [
        "| 3 | multi-process, auto hosting | 4 | 200 |",
        "| 3 | one process per robot | 4 | 200 |",
        "| 3 | in-process | 0 | 200 |",
        "| 70 | multi-process, auto hosting |",
        "| 70 | one process per robot | 71 | 200 |",
        "| 70 | in-process | 0 | 200 |",
    ] {
        assert!(table.contains(row), "no row {row:?} in\n{table}");
    }
    assert!(!table.contains("iceoryx2 lockstep"), "no baseline: {table}");
    let csv = std::fs::read_to_string(out.join("scaling.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 6, "{csv}");
    for r in rows {
        let f: Vec<&str> = r.split(',').collect();
        let (rate, pss): (f64, u64) = (f[6].parse().unwrap(), f[8].parse().unwrap());
        assert!(rate.is_finite() && rate > 0.0, "{r}");
        assert!(pss > 1 << 20, "a run's processes take more than 1 MiB: {r}");
    }
    for f in ["scaling.png", "scaling.svg"] {
        assert!(
            std::fs::metadata(out.join(f)).unwrap().len() > 10_000,
            "{f}"
        );
    }
}
