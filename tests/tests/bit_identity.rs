//! Every shipped scenario, run multi-process, gives the in-process log and metrics bit for bit.
//!
//! In release mode (what CI runs) each scenario runs its whole duration: chain-100 too, 150 s or
//! 300,000 steps, about 8 s multi-process (two agent processes by default) and 8 s in process on
//! 2 cores. In a dev build every scenario runs only its first 3 s, so that iterating stays quick.
//! The logs hold every `LOG_EVERY`-th step (a full log of chain-100 over 150 s would be 6 GB);
//! the metrics in summary.json come from every step, and a difference in any bit of any state
//! would carry on into the later logged steps, so the comparison of both covers every step.
//!
//! Each run has its own folder and its own iceoryx2 prefix, the runs go one after another (two at
//! once would share the 2 CPUs and only take longer), and every run has a watchdog.

use formation_tests::*;
use std::path::Path;
use std::time::Duration;

/// One logged step in this many.
const LOG_EVERY: &str = "50";

/// The shipped scenario files, by name.
fn shipped() -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .expect("scenarios/")
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_str()?
                .strip_suffix(".toml")
                .map(String::from)
        })
        .collect();
    names.sort();
    names
}

/// summary.json without what legitimately differs between the two runs: the process layout
/// (absent in process) and the provenance (its command line).
fn metrics_of(dir: &Path) -> serde_json::Value {
    let mut s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let o = s.as_object_mut().unwrap();
    o.remove("processes");
    o.remove("provenance");
    s
}

#[test]
fn every_shipped_scenario_gives_the_in_process_log_bit_for_bit_over_its_whole_duration() {
    let names = shipped();
    assert_eq!(names.len(), 12, "the shipped scenarios: {names:?}");
    let release = !cfg!(debug_assertions);
    let tmp = temp_dir("same");
    for name in &names {
        let (a, b) = (
            tmp.path().join(format!("{name}-mp")),
            tmp.path().join(format!("{name}-ip")),
        );
        let s = scenario(name);
        let toml = std::fs::read_to_string(&s).unwrap();
        let whole: f64 = toml
            .lines()
            .find_map(|l| l.strip_prefix("duration = "))
            .expect("a duration line")
            .trim()
            .parse()
            .unwrap();
        // A scenario with events runs whole in a dev build too: 3 s would leave its events
        // outside the run (refused).
        let duration = if release || toml.contains("[[events]]") {
            whole
        } else {
            3.0
        };
        let d = duration.to_string();
        let common = [
            "run",
            &s,
            "--quiet",
            "--no-plots",
            "--log-every",
            LOG_EVERY,
            "--duration",
            &d,
        ];
        let limit = Duration::from_mins(20);
        let (out_a, out_b) = (a.to_str().unwrap(), b.to_str().unwrap());
        assert_ok(&run(&[&common[..], &["--out", out_a]].concat(), limit));
        assert_ok(&run(
            &[&common[..], &["--in-process", "--out", out_b]].concat(),
            limit,
        ));
        let (ma, mb) = (metrics_of(&a), metrics_of(&b));
        assert_eq!(ma["diverged"], serde_json::Value::Null, "{name} diverged");
        let dt = ma["dt"].as_f64().unwrap();
        assert_eq!(
            ma["steps"].as_u64(),
            Some((duration / dt).round() as u64),
            "{name}: not {duration} s"
        );
        // serde_json prints the shortest text that parses back to the same f64: equal values
        // are equal bits.
        assert!(
            ma == mb,
            "{name}: multi-process metrics differ from in-process:\n{ma}\n{mb}"
        );
        let (la, lb) = (log_bytes(&a), log_bytes(&b));
        assert!(la.len() > 1000, "{name}: log too short");
        assert!(
            la == lb,
            "{name}: multi-process log differs from the in-process log"
        );
        // Both folders are large (up to 100 MB): free them before the next scenario.
        std::fs::remove_dir_all(&a).unwrap();
        std::fs::remove_dir_all(&b).unwrap();
    }
}

/// From 256 robots up, on two or more CPUs, the plant steps its robots on two threads: 1,000
/// robots give the in-process log and metrics bit for bit, and summary.json says so.
#[test]
fn a_thousand_robots_with_the_plant_on_two_threads_give_the_in_process_log_bit_for_bit() {
    let tmp = temp_dir("split");
    let (a, b) = (tmp.path().join("mp"), tmp.path().join("ip"));
    let duration = if cfg!(debug_assertions) { "0.5" } else { "5" };
    let common = [
        "run",
        "chain-100",
        "--followers",
        "999",
        "--quiet",
        "--no-plots",
        "--log-every",
        LOG_EVERY,
        "--duration",
        duration,
    ];
    let limit = Duration::from_mins(10);
    let (out_a, out_b) = (a.to_str().unwrap(), b.to_str().unwrap());
    // Pinned as on idle CPUs (the other test of this file may run beside it).
    assert_ok(&run(
        &[&common[..], &["--placement", "spread", "--out", out_a]].concat(),
        limit,
    ));
    assert_ok(&run(
        &[&common[..], &["--in-process", "--out", out_b]].concat(),
        limit,
    ));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    let cpus = allowed_cpus();
    let p = &summary["processes"];
    if cpus.len() >= 2 {
        assert_eq!(p["plant_threads"], 2, "{p}");
        assert_eq!(p["plant_worker_cpu"], cpus[1], "{p}");
    } else {
        assert_eq!(p["plant_threads"], 1, "{p}");
    }
    assert!(
        metrics_of(&a) == metrics_of(&b),
        "multi-process metrics differ from in-process"
    );
    let (la, lb) = (log_bytes(&a), log_bytes(&b));
    assert!(la.len() > 1_000_000, "log too short: {} bytes", la.len());
    assert!(
        la == lb,
        "the multi-process log differs from the in-process log"
    );
}
