//! End-to-end checks of `formation sweep`: its CSV holds the numbers of the individual runs, the
//! in-process sweep gives the same CSV bit for bit, and bad input exits 2 before anything runs.
//!
//! Each test has its own temporary folder (removed also when it fails), each orchestrator its
//! own iceoryx2 prefix, and every command a watchdog.

use formation_tests::*;
use std::path::Path;
use std::time::Duration;

const GRID: [&str; 8] = [
    "--latency",
    "0,40ms",
    "--loss",
    "0,0.3",
    "--seeds",
    "2",
    "--duration",
    "1",
];

/// `formation sweep paper-triangle --out OUT ARGS`.
fn sweep(out: &Path, args: &[&str]) -> std::process::Output {
    let mut args = [&["sweep", "paper-triangle", "--quiet", "--out"][..], args].concat();
    args.insert(4, out.to_str().unwrap());
    run(&args, Duration::from_mins(5))
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Bits of a number cell of the CSV or of summary.json (both print shortest round trip).
fn bits(cell: &str) -> u64 {
    cell.parse::<f64>()
        .unwrap_or_else(|e| panic!("{cell:?}: {e}"))
        .to_bits()
}

fn json_bits(v: &serde_json::Value) -> u64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("not a number: {v}"))
        .to_bits()
}

#[test]
fn sweep_rows_are_the_summaries_of_the_same_runs_and_in_process_gives_them_bit_for_bit() {
    let tmp = temp_dir("sweepvalues");
    let (mp, ip) = (tmp.path().join("mp"), tmp.path().join("ip"));
    assert_ok(&sweep(&mp, &GRID));
    assert_ok(&sweep(&ip, &[&GRID[..], &["--in-process"]].concat()));
    let csv = std::fs::read_to_string(mp.join("sweep.csv")).unwrap();
    assert!(
        csv == std::fs::read_to_string(ip.join("sweep.csv")).unwrap(),
        "the in-process sweep gives other numbers"
    );
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2 * 2 * 2 * 2, "points x seeds x followers");
    // Each grid point run on its own with `formation run`: its summary.json is the CSV's rows.
    for (lat, loss, seed) in [
        ("0", "0", "0"),
        ("0", "0.3", "1"),
        ("40", "0", "1"),
        ("40", "0.3", "0"),
    ] {
        let d = tmp.path().join(format!("run-{lat}-{loss}-{seed}"));
        let latency = format!("{lat}ms");
        assert_ok(&short_run(
            &scenario("paper-triangle"),
            &d,
            &[
                "--latency",
                &latency,
                "--loss",
                loss,
                "--seed",
                seed,
                "--duration",
                "1",
            ],
        ));
        let s = summary(&d);
        let mine: Vec<&Vec<&str>> = rows
            .iter()
            .filter(|r| r[0] == lat && r[1] == loss && r[2] == seed)
            .collect();
        assert_eq!(mine.len(), 2, "rows of lat {lat} loss {loss} seed {seed}");
        for r in mine {
            let cell = |name: &str| r[header.iter().position(|h| *h == name).unwrap()];
            let id: u64 = cell("follower").parse().unwrap();
            let f = s["followers"]
                .as_array()
                .unwrap()
                .iter()
                .find(|f| f["id"] == id)
                .unwrap();
            let l = s["links"]
                .as_array()
                .unwrap()
                .iter()
                .find(|l| l["follower"] == id)
                .unwrap();
            let what = format!("lat {lat} loss {loss} seed {seed} follower {id}");
            assert_eq!(cell("depth"), "1", "{what}");
            for name in [
                "rms_err_l",
                "peak_err_l",
                "rms_err_phi",
                "max_err_phi",
                "final_err_l",
                "final_err_phi",
            ] {
                assert_eq!(bits(cell(name)), json_bits(&f[name]), "{what}: {name}");
            }
            match f["settling_time_s"].as_f64() {
                Some(t) => assert_eq!(bits(cell("settling_time_s")), t.to_bits(), "{what}"),
                None => assert_eq!(cell("settling_time_s"), "", "{what}"),
            }
            assert_eq!(
                cell("within_band"),
                f["within_band"].as_bool().unwrap().to_string(),
                "{what}"
            );
            assert_eq!(
                bits(cell("loss_seen")),
                json_bits(&l["loss_rate"]),
                "{what}"
            );
            for (col, field) in [
                ("mean_delay_ms", "mean_delay_s"),
                ("max_delay_ms", "max_delay_s"),
            ] {
                let ms = l[field].as_f64().unwrap() * 1e3;
                assert_eq!(bits(cell(col)), ms.to_bits(), "{what}: {col}");
            }
            assert_eq!(
                bits(cell("longest_outage_s")),
                json_bits(&l["longest_outage_s"]),
                "{what}"
            );
        }
        // Not vacuous: the impaired points lost and delayed messages.
        if loss != "0" {
            assert!(l_loss(&s) > 0.1, "lat {lat} loss {loss}: {s}");
        }
    }
}

fn l_loss(s: &serde_json::Value) -> f64 {
    s["links"][0]["loss_rate"].as_f64().unwrap()
}

#[test]
fn a_sweep_with_bad_input_or_an_unusable_folder_exits_2_before_any_run() {
    let tmp = temp_dir("sweepexit");
    let out = tmp.path().join("sweep");
    for (what, args) in [
        ("a loss above 1", vec!["--loss", "0,1.5"]),
        ("a negative latency", vec!["--latency", "0,-5ms"]),
        ("a latency without a number", vec!["--latency", "fast"]),
    ] {
        let o = sweep(&out, &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(!out.exists(), "{what}: the sweep folder was created");
    }
    let o = run(
        &[
            "sweep",
            "no-such-scenario",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_mins(1),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists(), "a sweep folder for an unknown scenario");
    // A file where the folder should go: bad input, as for `formation run` (checked with the
    // rest of the grid before any run starts).
    std::fs::write(&out, "a file").unwrap();
    let o = sweep(&out, &GRID);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(out.to_str().unwrap()), "{err}");
    assert!(err.contains("exists and is not a folder"), "{err}");
}

/// The cells of `csv` by column name, one map per row.
fn rows_of(csv: &str) -> Vec<std::collections::HashMap<String, String>> {
    let mut lines = csv.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_owned))
                .collect()
        })
        .collect()
}

#[test]
// One story told in order (run, check, run again); split, its steps would lose their thread.
#[allow(clippy::too_many_lines)]
fn any_field_is_an_axis_and_its_rows_are_the_runs_of_the_edited_scenario() {
    let tmp = temp_dir("sweepvary");
    let out = tmp.path().join("s");
    let o = run(
        &[
            "sweep",
            "paper-triangle",
            "--quiet",
            "--in-process",
            "--duration",
            "1",
            "--vary",
            "robot.mass=5,20",
            "--vary",
            "latency=0,40ms",
            "--vary",
            "gains.unified.c1=1,\"pi/2\"",
            "--zip",
            "latency,gains.unified.c1",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_mins(5),
    );
    assert_ok(&o);
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert!(
        csv.starts_with("robot.mass,latency_ms,gains.unified.c1,seed,follower,"),
        "{csv}"
    );
    let rows = rows_of(&csv);
    // 2 masses x 2 zipped (latency, c1) pairs x 1 seed x 2 followers.
    assert_eq!(rows.len(), 8, "{csv}");
    let pairs: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r["latency_ms"].as_str(), r["gains.unified.c1"].as_str()))
        .collect();
    assert!(
        pairs
            .iter()
            .all(|p| *p == ("0", "1") || *p == ("40", "pi/2")),
        "{pairs:?}"
    );
    // The point mass 20, latency 40 ms, c1 pi/2 is `formation run` of the edited file.
    let text = std::fs::read_to_string(scenario("paper-triangle"))
        .unwrap()
        .replace("mass = 10", "mass = 20");
    let file = tmp.path().join("heavy.toml");
    std::fs::write(&file, format!("{text}\n[gains.unified]\nc1 = \"pi/2\"\n")).unwrap();
    let d = tmp.path().join("one");
    assert_ok(&short_run(
        file.to_str().unwrap(),
        &d,
        &["--latency", "40ms", "--duration", "1", "--in-process"],
    ));
    let s = summary(&d);
    let mine: Vec<_> = rows
        .iter()
        .filter(|r| r["robot.mass"] == "20" && r["latency_ms"] == "40")
        .collect();
    assert_eq!(mine.len(), 2);
    for r in mine {
        let id: u64 = r["follower"].parse().unwrap();
        let f = s["followers"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["id"] == id)
            .unwrap();
        assert_eq!(
            bits(&r["rms_err_l"]),
            json_bits(&f["rms_err_l"]),
            "follower {id}"
        );
        assert_eq!(r["status"], "ok");
    }
    // Not vacuous: the mass changed the numbers.
    let light: Vec<_> = rows
        .iter()
        .filter(|r| r["robot.mass"] == "5" && r["latency_ms"] == "40" && r["follower"] == "1")
        .collect();
    let heavy: Vec<_> = rows
        .iter()
        .filter(|r| r["robot.mass"] == "20" && r["latency_ms"] == "40" && r["follower"] == "1")
        .collect();
    assert_ne!(light[0]["rms_err_l"], heavy[0]["rms_err_l"]);
    // The typed table, read back with pandas, is the CSV and every run's summary.json.
    let o = std::process::Command::new(python())
        .args([
            &python_file("tests/check_sweep.py"),
            out.to_str().unwrap(),
            r#"{"robot.mass": "int", "latency_ms": "float", "gains.unified.c1": "str"}"#,
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "check_sweep.py failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("8 rows of 4 runs match"));
    sweep_plot_redraws_from_the_table(&out, &tmp.path().join("figs"));
    // The resolved experiment runs the same sweep again, bit for bit.
    let again = tmp.path().join("again");
    let o = run(
        &[
            "sweep",
            out.join("experiment.toml").to_str().unwrap(),
            "--quiet",
            "--out",
            again.to_str().unwrap(),
        ],
        Duration::from_mins(5),
    );
    assert_ok(&o);
    assert!(
        std::fs::read(again.join("sweep.parquet")).unwrap()
            == std::fs::read(out.join("sweep.parquet")).unwrap(),
        "the resolved experiment gave another table"
    );
}

/// `formation sweep plot` draws the figures of `out` again over other axes and another metric
/// into `figs`, and refuses a metric the table does not have (exit 2, naming the metrics).
fn sweep_plot_redraws_from_the_table(out: &Path, figs: &Path) {
    let dir = out.to_str().unwrap();
    let o = run(
        &[
            "sweep",
            "plot",
            dir,
            "--x",
            "latency",
            "--y",
            "robot.mass",
            "--metric",
            "rms_err_phi",
            "--figure-size",
            "column",
            "--out",
            figs.to_str().unwrap(),
        ],
        Duration::from_mins(2),
    );
    assert_ok(&o);
    for f in ["sweep-heatmap", "sweep-lines"] {
        for ext in ["png", "svg"] {
            let path = figs.join(format!("{f}.{ext}"));
            assert!(
                path.metadata().is_ok_and(|m| m.len() > 1000),
                "{}",
                path.display()
            );
        }
    }
    let svg = std::fs::read_to_string(figs.join("sweep-lines.svg")).unwrap();
    assert!(
        svg.contains("latency [ms]") && svg.contains("robot.mass"),
        "axis labels"
    );
    let o = run(
        &["sweep", "plot", dir, "--metric", "nope"],
        Duration::from_mins(1),
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--metric nope") && err.contains("rms_err_l"),
        "{err}"
    );
}

#[test]
fn impossible_axes_and_options_exit_2_with_the_reason_before_any_run() {
    let tmp = temp_dir("sweeprefuse");
    let out = tmp.path().join("s");
    for (args, says) in [
        (
            vec!["--vary", "gains.unified.c11=1,2"],
            "did you mean gains.unified.c1?",
        ),
        (
            vec!["--vary", "formation.folowers=3"],
            "did you mean formation.followers?",
        ),
        (vec!["--vary", "robot.mass=heavy"], "robot.mass"),
        (
            vec!["--vary", "gains.unified.c1=1,-1"],
            "at gains.unified.c1=-1, seed=0: gains.unified.c1: must be zero or positive",
        ),
        (
            vec!["--vary", "followers[5].l_d=1"],
            "followers: has 2 entries",
        ),
        (
            vec![
                "--vary",
                "dt=0.001,0.0005",
                "--vary",
                "robot.mass=1,2,3",
                "--zip",
                "dt,robot.mass",
            ],
            "dt has 2 values, robot.mass has 3",
        ),
        (
            vec![
                "--vary",
                "seed=0..100",
                "--vary",
                "robot.mass=1,2",
                "--max-runs",
                "150",
            ],
            "more than --max-runs 150",
        ),
        (vec!["--seeds", "0"], "--seeds"),
        (vec!["--jobs", "0"], "--jobs"),
        (vec!["--log-every", "0"], "--log-every"),
        (
            vec!["--latency", "-5ms"],
            "--latency: -5 ms is not a duration >= 0",
        ),
        (
            vec!["--vary", "latency=-5ms"],
            "--vary latency: -5 ms is not a duration >= 0",
        ),
        (vec!["--seeds", "2", "--vary", "seed=0,1"], "give one"),
    ] {
        let o = sweep(&out, &[&args[..], &["--duration", "1"]].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?}: the sweep folder was created");
    }
}

/// Runs of `out` whose folder is complete (renamed into `runs/` with its record).
fn complete_runs(out: &Path) -> usize {
    std::fs::read_dir(out.join("runs")).map_or(0, |rd| {
        rd.flatten()
            .filter(|e| e.path().join("sweep-run.json").exists())
            .count()
    })
}

#[test]
// One story told in order (run, check, run again); split, its steps would lose their thread.
#[allow(clippy::too_many_lines)]
fn a_signalled_sweep_stops_cleanly_keeps_what_finished_and_the_same_command_resumes_it() {
    let tmp = temp_dir("sweepresume");
    let (out, whole) = (tmp.path().join("s"), tmp.path().join("whole"));
    let args = |o: &Path| {
        [
            "sweep",
            "paper-triangle",
            "--quiet",
            "--duration",
            "2",
            "--vary",
            "latency=0,20,40ms",
            "--seeds",
            "2",
            "--out",
        ]
        .iter()
        .map(|s| (*s).to_owned())
        .chain([o.to_str().unwrap().to_owned()])
        .collect::<Vec<String>>()
    };
    let child = formation()
        .args(args(&out))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let orch = child.id();
    wait_until(
        "a finished run and one in flight",
        Duration::from_mins(3),
        || {
            complete_runs(&out) >= 1
                && !children_of(orch).is_empty()
                && iox_files_of(orch)
                    .iter()
                    .any(|f| f.starts_with("/dev/shm/"))
                && iox_files_of(orch)
                    .iter()
                    .any(|f| f.starts_with("/tmp/iceoryx2/"))
        },
    );
    let seen = Seen::now(orch);
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &orch.to_string()])
        .status();
    let o = wait_with_watchdog(child, Duration::from_mins(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(143), "{err}");
    seen.assert_all_gone();
    let done = complete_runs(&out);
    assert!((1..6).contains(&done), "{done} runs done: {err}");
    assert!(
        err.contains(&format!("interrupted by SIGTERM: {done} of 6 runs done")),
        "{err}"
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(
        rows_of(&csv).len(),
        2 * done,
        "the rows of the finished runs: {csv}"
    );
    // The run in flight stayed aside, its log readable up to its last step.
    let partial: Vec<_> = std::fs::read_dir(out.join("runs/.partial"))
        .unwrap()
        .flatten()
        .collect();
    assert_eq!(partial.len(), 1, "{partial:?}");
    assert!(partial[0].path().join("log.bin").metadata().unwrap().len() > 100);
    assert!(!partial[0].path().join("sweep-run.json").exists());
    let first_done = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .flatten()
        .find(|e| e.path().join("sweep-run.json").exists())
        .unwrap()
        .path();
    let stamp = first_done
        .join("log.bin")
        .metadata()
        .unwrap()
        .modified()
        .unwrap();

    let o = run(
        &args(&out).iter().map(String::as_str).collect::<Vec<_>>(),
        Duration::from_mins(5),
    );
    assert_ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("resuming: {done} of 6 runs done")),
        "{err}"
    );
    assert_eq!(complete_runs(&out), 6);
    let again = first_done
        .join("log.bin")
        .metadata()
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(stamp, again, "a finished run is reused, not run again");
    assert_ok(&run(
        &args(&whole).iter().map(String::as_str).collect::<Vec<_>>(),
        Duration::from_mins(5),
    ));
    assert!(
        std::fs::read_to_string(out.join("sweep.csv")).unwrap()
            == std::fs::read_to_string(whole.join("sweep.csv")).unwrap(),
        "the resumed sweep's table differs from the uninterrupted one's"
    );
    // A folder holding a run is not a sweep's: refused before anything starts.
    let other = tmp.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("log.bin"), "x").unwrap();
    let o = run(
        &args(&other).iter().map(String::as_str).collect::<Vec<_>>(),
        Duration::from_mins(1),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("not a sweep's (log.bin)") && err.contains("--overwrite"),
        "{err}"
    );
}

/// An event's fields are axes like any other (issue 29, item 4): each run's event happens at its
/// own time and its summary measures the recovery from it.
#[test]
fn an_event_field_is_an_axis() {
    let tmp = temp_dir("sweep-events");
    let out = tmp.path().join("s");
    let o = run(
        &[
            "sweep",
            "chain-10-outage",
            "--quiet",
            "--in-process",
            "--vary",
            "events[0].t=15s,20s",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_mins(5),
    );
    assert_ok(&o);
    let rows = rows_of(&std::fs::read_to_string(out.join("sweep.csv")).unwrap());
    assert_eq!(rows.len(), 2 * 9, "2 runs x 9 followers");
    for (t, name) in [
        (15.0, "0000-events_0_.t=15s-seed=0"),
        (20.0, "0001-events_0_.t=20s-seed=0"),
    ] {
        assert!(rows.iter().any(|r| r["run"] == name), "{name}");
        let s = summary(&out.join("runs").join(name));
        let e = &s["events"][0];
        assert_eq!(e["t"].as_f64(), Some(t), "{e}");
        assert_eq!(e["what"], "link=3 outage=true");
        // Robot 3 lost its link for good at t: it is the one that needs longest to recover.
        let rec = e["recovery"].as_array().unwrap();
        let slowest = rec
            .iter()
            .max_by(|a, b| {
                a["recovery_s"]
                    .as_f64()
                    .partial_cmp(&b["recovery_s"].as_f64())
                    .unwrap()
            })
            .unwrap();
        assert_eq!(slowest["follower"], 3, "{e}");
    }
}
