//! End-to-end checks of what a run folder promises: its scenario.toml reproduces it, its
//! summary.json agrees with its own exported log, `formation` alone (without the `plant` and
//! `agent` binaries beside it) gives the same run, and `use_dbeta = true` reaches the agents.
//!
//! Each test has its own temporary folder (removed also when it fails), each orchestrator its
//! own iceoryx2 prefix, and every run a watchdog.

use formation_tests::*;
use std::collections::HashMap;
use std::f64::consts::SQRT_2;
use std::path::Path;
use std::time::Duration;

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn rerunning_a_runs_scenario_toml_reproduces_its_log_bit_for_bit() {
    let tmp = temp_dir("rerun");
    let (first, again) = (tmp.path().join("first"), tmp.path().join("again"));
    // Every override a run can take from the command line must land in its scenario.toml.
    let overrides = [
        "--duration",
        "2",
        "--seed",
        "11",
        "--latency",
        "20ms",
        "--jitter",
        "4ms",
        "--jitter-dist",
        "uniform",
        "--loss",
        "0.15",
        "--stale",
        "hold",
        "--scheme",
        "corrected",
    ];
    assert_ok(&short_run(&scenario("paper-triangle"), &first, &overrides));
    let toml = first.join("scenario.toml");
    assert_ok(&short_run(toml.to_str().unwrap(), &again, &[]));
    assert!(
        log_bytes(&first) == log_bytes(&again),
        "the run of {} differs from the run it was written by",
        toml.display()
    );
    let (a, b) = (summary(&first), summary(&again));
    assert_eq!(a["followers"], b["followers"]);
    assert_eq!(a["links"], b["links"]);
    // The same scenario, so the same provenance hash (it leaves out the comment that names
    // where the file was resolved from).
    assert_eq!(
        a["provenance"]["scenario_sha256"],
        b["provenance"]["scenario_sha256"]
    );
    // Resolving the written file again gives the same file, but for the line that names where
    // it was resolved from.
    let body = |d: &Path| {
        std::fs::read_to_string(d.join("scenario.toml"))
            .unwrap()
            .lines()
            .filter(|l| !l.contains("resolved from"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(body(&first), body(&again));
}

/// One follower's rows of an exported log.csv, in step order.
#[derive(Default)]
struct FollowerRows {
    step: Vec<u64>,
    parent_age: Vec<u64>,
    dropped: Vec<bool>,
    delay: Vec<Option<u64>>,
    err_l: Vec<f64>,
    err_phi: Vec<f64>,
}

fn read_csv(path: &Path) -> HashMap<u64, FollowerRows> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (step, robot, parent, age, dropped, delay, err_l, err_phi) = (
        col("step"),
        col("robot"),
        col("parent"),
        col("parent_age"),
        col("link_dropped"),
        col("link_delay"),
        col("err_l"),
        col("err_phi"),
    );
    let mut out: HashMap<u64, FollowerRows> = HashMap::new();
    for l in lines {
        let c: Vec<&str> = l.split(',').collect();
        if c[parent].is_empty() {
            continue; // the leader
        }
        let f = out.entry(c[robot].parse().unwrap()).or_default();
        f.step.push(c[step].parse().unwrap());
        f.parent_age.push(c[age].parse().unwrap());
        f.dropped.push(c[dropped] == "1");
        f.delay
            .push((!c[delay].is_empty()).then(|| c[delay].parse().unwrap()));
        f.err_l.push(c[err_l].parse().unwrap());
        f.err_phi.push(c[err_phi].parse().unwrap());
    }
    out
}

#[test]
fn the_link_and_band_fields_of_summary_json_agree_with_the_runs_exported_log() {
    let tmp = temp_dir("fields");
    let out = tmp.path().join("run");
    // Followers that start near their slots, over impaired links: delays vary, messages are lost
    // in runs, and the followers enter and leave the formation band.
    assert_ok(&short_run(
        &scenario("circle-triangle"),
        &out,
        &[
            "--duration",
            "10",
            "--latency",
            "30ms",
            "--jitter",
            "10ms",
            "--loss",
            "0.3",
            "--stale",
            "hold",
        ],
    ));
    assert_ok(&run(
        &["export", out.to_str().unwrap(), "--format", "csv"],
        Duration::from_mins(2),
    ));
    let rows = read_csv(&out.join("log.csv"));
    let s = summary(&out);
    let dt = s["dt"].as_f64().unwrap();
    let steps = s["steps"].as_u64().unwrap();
    // The defaults of [metrics]: |l - l_d| < 0.1 l_d and |phi - phi_d| < 0.1 rad.
    let (band_l, band_phi) = (0.1 * 100.0 * SQRT_2, 0.1);
    assert_eq!(rows.len(), 2, "two followers");
    let mut some_outage = false;
    let mut some_partial_band = false;
    for (id, f) in &rows {
        assert_eq!(f.step.len() as u64, steps + 1, "every step exported");
        let link = s["links"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["follower"] == *id)
            .unwrap();
        let fol = s["followers"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["id"] == *id)
            .unwrap();
        // The last step carries no command: the link statistics stop before it.
        let sent = (0..f.step.len()).filter(|&i| f.step[i] < steps);
        let max_delay = sent.clone().filter_map(|i| f.delay[i]).max().unwrap();
        let dropped = sent.clone().filter(|&i| f.dropped[i]).count();
        // The parent state a follower holds at step k was sent at k - parent_age; an outage is
        // a run of steps holding the same one.
        let (mut longest, mut run, mut last) = (0_u64, 0_u64, None);
        for i in sent {
            let held = f.step[i] - f.parent_age[i].min(f.step[i]);
            if last == Some(held) {
                run += 1;
                longest = longest.max(run);
            } else {
                last = Some(held);
                run = 0;
            }
        }
        let inside: Vec<bool> = (0..f.step.len())
            .map(|i| f.err_l[i].abs() < band_l && f.err_phi[i].abs() < band_phi)
            .collect();
        let first_in = inside.iter().position(|&b| b);
        let within = first_in.is_some_and(|k| inside[k..].iter().all(|&b| b));
        let time_in = inside.iter().filter(|&&b| b).count() as f64 / inside.len() as f64;
        assert_eq!(link["dropped"].as_u64(), Some(dropped as u64), "robot {id}");
        assert_eq!(
            link["max_delay_s"].as_f64().map(f64::to_bits),
            Some((max_delay as f64 * dt).to_bits()),
            "robot {id}: max_delay_s, {max_delay} steps in the log"
        );
        assert_eq!(
            link["longest_outage_s"].as_f64().map(f64::to_bits),
            Some((longest as f64 * dt).to_bits()),
            "robot {id}: longest_outage_s, {longest} steps in the log"
        );
        assert_eq!(fol["within_band"].as_bool(), Some(within), "robot {id}");
        assert_eq!(
            fol["time_in_band"].as_f64().map(f64::to_bits),
            Some(time_in.to_bits()),
            "robot {id}: time_in_band"
        );
        some_outage |= longest > 0 && max_delay > 0;
        some_partial_band |= time_in > 0.0 && time_in < 1.0;
    }
    // Not vacuous: the links had delays and outages, and a follower spent part of the run in the
    // band.
    assert!(some_outage && some_partial_band);
}

#[test]
fn formation_alone_starts_itself_as_plant_and_agents_and_gives_the_same_log() {
    let tmp = temp_dir("alone");
    let bin = tmp.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::fs::copy(bin_dir().join("formation"), bin.join("formation")).unwrap();
    let (normal, alone) = (tmp.path().join("normal"), tmp.path().join("alone"));
    let s = scenario("paper-triangle");
    assert_ok(&short_run(&s, &normal, &["--duration", "1"]));
    let child = std::process::Command::new(bin.join("formation"))
        .args([
            "run",
            &s,
            "--quiet",
            "--no-plots",
            "--duration",
            "60",
            "--out",
        ])
        .arg(&alone)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let orch = child.id();
    // Look at its processes while it runs: they are `formation __plant` and `formation __agent`.
    wait_until("the start of the run", Duration::from_mins(1), || {
        processes_of(orch, Role::Agent).len() == 3 && processes_of(orch, Role::Plant).len() == 1
    });
    for p in children_of(orch) {
        let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
        assert!(
            cmd.starts_with(bin.join("formation").to_str().unwrap().as_bytes()),
            "process {p} is not the lone formation: {}",
            String::from_utf8_lossy(&cmd)
        );
    }
    let seen = Seen::now(orch);
    wait_until(
        "1 s of the lone run in its log",
        Duration::from_mins(2),
        || {
            std::fs::read(alone.join("log.bin"))
                .is_ok_and(|l| l.len() > 16 && records(&l).len() > 2001 * (8 + 3 * 152))
        },
    );
    assert!(
        std::process::Command::new("kill")
            .args(["-INT", &orch.to_string()])
            .status()
            .unwrap()
            .success()
    );
    let o = wait_with_watchdog(child, Duration::from_mins(1));
    assert_eq!(o.status.code(), Some(130));
    seen.assert_all_gone();
    // The same code runs: the first second of the long run is the short run (its steps 0 to
    // 1999; step 2000 is the short run's last, which carries no command).
    let (short, long) = (log_bytes(&normal), log_bytes(&alone));
    let record = 8 + 3 * 152;
    let (a, b) = (records(&short), records(&long));
    assert!(b.len() >= 2000 * record, "the lone run stopped before 1 s");
    assert!(
        a[..2000 * record] == b[..2000 * record],
        "the lone formation's log differs"
    );
}

/// The records of a format 2 log: everything from its data offset (the u64 at byte 8) on.
fn records(log: &[u8]) -> &[u8] {
    let d = u64::from_le_bytes(log[8..16].try_into().unwrap());
    &log[usize::try_from(d).unwrap()..]
}

#[test]
fn use_dbeta_true_reaches_the_agent_processes_and_changes_the_run() {
    let tmp = temp_dir("dbeta");
    let base = std::fs::read_to_string(scenario("figure-eight")).unwrap();
    assert!(
        !base.contains("[gains"),
        "figure-eight sets gains of its own"
    );
    let with = tmp.path().join("dbeta.toml");
    std::fs::write(&with, base + "\n[gains.unified]\nuse_dbeta = true\n").unwrap();
    let d: Vec<_> = ["off", "on-mp", "on-ip"]
        .iter()
        .map(|n| tmp.path().join(n))
        .collect();
    let args = ["--duration", "5"];
    assert_ok(&short_run(&scenario("figure-eight"), &d[0], &args));
    assert_ok(&short_run(with.to_str().unwrap(), &d[1], &args));
    assert_ok(&short_run(
        with.to_str().unwrap(),
        &d[2],
        &["--duration", "5", "--in-process"],
    ));
    let (off, on_mp, on_ip) = (log_bytes(&d[0]), log_bytes(&d[1]), log_bytes(&d[2]));
    assert!(
        records(&on_mp) != records(&off),
        "use_dbeta = true changed nothing"
    );
    assert!(
        on_mp == on_ip,
        "with use_dbeta = true the agent processes compute another run than in-process"
    );
    // The run folder's scenario.toml keeps it.
    let written = std::fs::read_to_string(d[1].join("scenario.toml")).unwrap();
    assert!(written.contains("use_dbeta = true"), "{written}");
}

/// Width of a PNG file [px], from its IHDR chunk.
fn png_width(path: &Path) -> u32 {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&b[1..4], b"PNG", "{} is not a PNG", path.display());
    u32::from_be_bytes(b[16..20].try_into().unwrap())
}

#[test]
fn formation_plot_redraws_a_run_folders_figures_at_another_size() {
    let tmp = temp_dir("redraw");
    let dir = tmp.path().join("r");
    assert_ok(&short_run(
        &scenario("paper-line"),
        &dir,
        &["--duration", "2"],
    ));
    assert!(!dir.join("errors.png").exists(), "--no-plots drew figures");
    let d = dir.to_str().unwrap();
    assert_ok(&run(&["plot", d], Duration::from_mins(2)));
    let screen = png_width(&dir.join("errors.png"));
    for stem in ["trajectories", "errors", "estimates"] {
        for ext in ["png", "svg"] {
            assert!(dir.join(format!("{stem}.{ext}")).exists(), "{stem}.{ext}");
        }
    }
    assert_ok(&run(
        &["plot", d, "--figure-size", "column"],
        Duration::from_mins(2),
    ));
    let column = png_width(&dir.join("errors.png"));
    assert!(column < screen, "column {column} px, screen {screen} px");
    // A folder without a run is bad input.
    let o = run(
        &["plot", tmp.path().to_str().unwrap()],
        Duration::from_mins(1),
    );
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
