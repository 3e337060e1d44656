//! The log and its exports as outside tools read them: numpy (the log itself), pandas (CSV,
//! Parquet) and the official `mcap` reader, from the pinned Python packages of
//! `python/requirements.txt`.

use formation_tests::{assert_ok, python, python_file, run, scenario, temp_dir};
use std::process::Command;
use std::time::Duration;

fn export_all(dir: &str) {
    let out = run(
        &["export", dir, "--format", "csv,parquet,mcap"],
        Duration::from_mins(4),
    );
    assert_ok(&out);
}

fn check_with_python(dir: &str) {
    let out = Command::new(python())
        .args([&python_file("tests/check_exports.py"), dir])
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "check_exports.py failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn numpy_pandas_and_mcap_read_the_log_and_its_exports_of_a_multi_process_run() {
    let tmp = temp_dir("open-data");
    let dir = tmp.path().join("lossy");
    let d = dir.to_str().unwrap();
    let s = scenario("triangle-lossy");
    assert_ok(&run(
        &[
            "run",
            &s,
            "--duration",
            "2",
            "--quiet",
            "--no-plots",
            "--out",
            d,
        ],
        Duration::from_mins(4),
    ));
    export_all(d);
    check_with_python(d);
}

#[test]
fn the_exports_of_a_run_with_a_failure_follow_its_tree_and_carry_its_events() {
    let tmp = temp_dir("open-data-fail");
    let dir = tmp.path().join("fail");
    let d = dir.to_str().unwrap();
    let s = scenario("chain-10-failure");
    let args = [
        "run",
        &s,
        "--duration",
        "36",
        "--log-every",
        "400",
        "--quiet",
    ];
    assert_ok(&run(
        &[&args[..], &["--no-plots", "--out", d]].concat(),
        Duration::from_mins(4),
    ));
    export_all(d);
    check_with_python(d);
}

#[test]
fn a_torn_log_is_read_up_to_its_last_complete_step_by_export_and_by_python() {
    let tmp = temp_dir("torn");
    let dir = tmp.path().join("r");
    let d = dir.to_str().unwrap();
    assert_ok(&run(
        &[
            "run",
            "paper-line",
            "--duration",
            "1",
            "--in-process",
            "--quiet",
            "--no-plots",
            "--out",
            d,
        ],
        Duration::from_mins(4),
    ));
    let log = dir.join("log.bin");
    let bytes = std::fs::read(&log).unwrap();
    let record = 8 + 3 * 152;
    std::fs::write(&log, &bytes[..bytes.len() - record - 100]).unwrap();
    let out = run(&["export", d, "--format", "csv"], Duration::from_mins(2));
    assert_ok(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("ends at step 1998 of 2000"), "{err}");
    assert!(err.contains("partial record of 364 bytes"), "{err}");
    let csv = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 1999 * 3);
    let code = "import sys; sys.path.insert(0, sys.argv[1]); import formation_log as fl; \
                l = fl.open_log(sys.argv[2]); print(len(l.records), l.end)";
    let out = Command::new(python())
        .args(["-c", code, &python_file(""), d])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.starts_with("1999 torn: ends at step 1998 of 2000"),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
