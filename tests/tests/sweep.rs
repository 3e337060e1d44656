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
