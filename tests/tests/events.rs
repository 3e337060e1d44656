//! Events during a run (`[[events]]`, `--event`): the same log bytes in-process and
//! multi-process, and the recovery numbers of `summary.json` against an independent computation
//! from `log.bin`.

use formation_tests::log::{data_offset, errors, header, poses};
use formation_tests::*;
use std::path::Path;

/// Runs `scen` with `extra` in-process, multi-process with one robot per process and with four,
/// and checks that the three logs are the same bytes; returns the in-process log.
fn same_log_in_every_mode(tag: &str, scen: &str, extra: &[&str]) -> Vec<u8> {
    let tmp = temp_dir(tag);
    let modes: [(&str, &[&str]); 3] = [
        ("in-process", &["--in-process"]),
        ("one robot per process", &["--agents-per-process", "1"]),
        ("four robots per process", &["--agents-per-process", "4"]),
    ];
    let mut logs = Vec::new();
    for (i, (what, mode)) in modes.iter().enumerate() {
        let d = tmp.path().join(format!("r{i}"));
        let mut args = extra.to_vec();
        args.extend_from_slice(mode);
        assert_ok(&short_run(scen, &d, &args));
        logs.push((what, log_bytes(&d)));
    }
    for (what, log) in &logs[1..] {
        assert!(
            *log == logs[0].1,
            "{what}: the log differs from the in-process one"
        );
    }
    logs.swap_remove(0).1
}

#[test]
fn an_outage_gives_the_same_log_in_process_and_multi_process_and_changes_it() {
    let s = scenario("chain-10-outage");
    let with = same_log_in_every_mode("ev-outage", &s, &["--duration", "26"]);
    // The same run without the outage (20 s to 25 s): another log.
    let tmp = temp_dir("ev-outage-none");
    let d = tmp.path().join("plain");
    assert_ok(&short_run(
        &scenario("chain-10"),
        &d,
        &["--duration", "26", "--in-process"],
    ));
    let plain = log_bytes(&d);
    assert!(plain.len() < with.len(), "the header lists the events");
    let records = |log: &[u8]| log[data_offset(log)..].to_vec();
    assert!(
        records(&plain) != records(&with),
        "the outage changed nothing"
    );
}

#[test]
fn command_line_events_of_every_kind_give_the_same_log_in_every_mode() {
    let s = scenario("chain-10");
    let events = [
        "--event",
        "t=0.5s link=2 latency=30ms jitter={kind=\"normal\",std=\"5ms\"}",
        "--event",
        "t=1s link=4 loss={kind=\"gilbert-elliott\",p_gb=0.05,p_bg=0.3} reorder=true",
        "--event",
        "t=1.2s link=5 stale=predict outage=true",
        "--event",
        "t=1.7s link=5 outage=false",
        "--event",
        "t=1s robot=7 l_d=90 phi_d=3",
        "--event",
        "t=0.8s path={kind=\"circle\",w=0.2}",
        "--event",
        "t=1.1s robot=9 parent=7",
        "--event",
        "t=1.4s robot=8 parent=6 l_d=50 phi_d=2.5",
        "--duration",
        "2",
    ];
    let log = same_log_in_every_mode("ev-cli", &s, &events);
    let h = header(&log);
    let what: Vec<&str> = h["events"]
        .as_array()
        .expect("the header lists the events")
        .iter()
        .map(|e| e["what"].as_str().unwrap())
        .collect();
    assert_eq!(what.len(), 8, "{what:?}");
    assert_eq!(what[5], "link=5 stale=\"predict\" outage=true", "{what:?}");
    assert!(what[1].starts_with("path={ kind = \"circle\""), "{what:?}");
    // The leader turned at 0.8 s: the path event changed the run.
    let records = poses(&log, 10);
    let last = &records.last().unwrap().1[0];
    assert!(last[2] > std::f64::consts::FRAC_PI_2 + 0.1, "{last:?}");
}

#[test]
fn a_bad_event_exits_2_naming_the_option() {
    let tmp = temp_dir("ev-bad");
    let d = tmp.path().join("bad");
    let out = short_run(
        &scenario("chain-10"),
        &d,
        &["--event", "t=500s link=3 outage=true"],
    );
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--event: \"t=500s link=3 outage=true\": t: must be within the run"),
        "{err}"
    );
    assert!(!d.join("log.bin").exists(), "nothing ran");
}

#[test]
fn the_outage_recovery_in_the_summary_is_what_the_log_says() {
    let tmp = temp_dir("ev-recovery");
    let d = tmp.path().join("run");
    // Every step logged (the recovery is measured on every step), 30 s: the outage and 5 s after.
    let args = ["--duration", "30", "--log-every", "1", "--in-process"];
    assert_ok(&short_run(&scenario("chain-10-outage"), &d, &args));
    check_recovery(&d);
}

fn check_recovery(d: &Path) {
    let log = log_bytes(d);
    let h = header(&log);
    let dt = h["dt"].as_f64().unwrap();
    let robots = h["robots"].as_array().unwrap();
    let n = robots.len();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    let events = summary["events"].as_array().expect("summary.json events");
    assert_eq!(events.len(), 2);
    assert_eq!(events[0]["what"], "link=3 outage=true");
    assert_eq!(
        (events[0]["step"].as_u64(), events[1]["step"].as_u64()),
        (Some(40_000), Some(50_000))
    );
    let records = poses(&log, n);
    let fates = link_fates(&log, n);
    assert_eq!(
        records.len() as u64,
        h["steps"].as_u64().unwrap() + 1,
        "every step is logged"
    );
    // The settling band of the scenario: the defaults of [metrics], 1 % of l_d and 0.01 rad.
    let (frac, band_phi) = (0.01, 0.01);
    let mut recovered_late = 0;
    for ev in events {
        let start = ev["step"].as_u64().unwrap() as usize;
        for (k, r) in ev["recovery"].as_array().unwrap().iter().enumerate() {
            let id = r["follower"].as_u64().unwrap() as usize;
            assert_eq!(id, k + 1);
            let parent = robots[id]["parent"].as_u64().unwrap() as usize;
            let (l_d, phi_d) = (
                robots[id]["l_d"].as_f64().unwrap(),
                robots[id]["phi_d"].as_f64().unwrap(),
            );
            let errs: Vec<(f64, f64)> = records[start..]
                .iter()
                .map(|(_, p)| errors(p[id], p[parent], l_d, phi_d))
                .collect();
            let inside = |e: &(f64, f64)| e.0.abs() < frac * l_d && e.1.abs() < band_phi;
            // The first step from which every later one is inside the band.
            let back = errs
                .iter()
                .rposition(|e| !inside(e))
                .map_or(Some(0), |last_out| {
                    (last_out + 1 < errs.len()).then_some(last_out + 1)
                });
            let until = back.map_or(errs.len(), |b| b + 1);
            let peak_l = errs[..until].iter().map(|e| e.0.abs()).fold(0.0, f64::max);
            let peak_phi = errs[..until].iter().map(|e| e.1.abs()).fold(0.0, f64::max);
            let got = r["recovery_s"].as_f64();
            match (back, got) {
                (Some(b), Some(g)) => {
                    assert!(
                        (b as f64 * dt - g).abs() <= dt * 1.001,
                        "F{id}: {g} s vs {} s",
                        b as f64 * dt
                    );
                    if b > 0 {
                        recovered_late += 1;
                    }
                }
                (None, None) => {}
                other => panic!("F{id} after step {start}: log and summary disagree: {other:?}"),
            }
            let (gl, gp) = (
                r["peak_err_l"].as_f64().unwrap(),
                r["peak_err_phi"].as_f64().unwrap(),
            );
            assert!(
                (gl - peak_l).abs() <= 1e-9 * peak_l.max(1.0),
                "F{id}: peak e_l {gl} vs {peak_l}"
            );
            assert!(
                (gp - peak_phi).abs() <= 1e-9,
                "F{id}: peak e_phi {gp} vs {peak_phi}"
            );
            check_phase_link(r, start, phase_end(events, start, &h), &fates, id);
        }
    }
    // Robot 3 lost its parent for 5 s: it left the band and came back, and so did some behind it.
    let f3 = &events[0]["recovery"][2];
    assert!(f3["peak_err_l"].as_f64().unwrap() > 0.6, "{f3}");
    // Its link's phase of the outage lost everything, the phase after it nothing.
    assert_eq!(f3["link"]["loss_rate"].as_f64(), Some(1.0), "{f3}");
    assert_eq!(f3["link"]["longest_outage_s"].as_f64(), Some(5.0), "{f3}");
    assert_eq!(
        events[1]["recovery"][2]["link"]["dropped"].as_u64(),
        Some(0)
    );
    assert!(recovered_late >= 2, "{events:?}");
}

/// Every record's `link_fate` of every robot (docs/log-format.md: offset 144 of an entry).
fn link_fates(log: &[u8], robots: usize) -> Vec<Vec<u64>> {
    let rec = 8 + robots * 152;
    log[data_offset(log)..]
        .chunks_exact(rec)
        .map(|r| {
            (0..robots)
                .map(|i| {
                    let at = 8 + i * 152 + 144;
                    u64::from_le_bytes(r[at..at + 8].try_into().unwrap())
                })
                .collect()
        })
        .collect()
}

/// The first step after the phase of the event at `start`: the next later event's, or the
/// run's last step (which carries no command).
fn phase_end(events: &[serde_json::Value], start: usize, h: &serde_json::Value) -> usize {
    events
        .iter()
        .map(|e| e["step"].as_u64().unwrap() as usize)
        .find(|&s| s > start)
        .unwrap_or(h["steps"].as_u64().unwrap() as usize)
}

/// The recovery's `link` is what follower `id`'s commands of steps `start..end` say.
fn check_phase_link(
    r: &serde_json::Value,
    start: usize,
    end: usize,
    fates: &[Vec<u64>],
    id: usize,
) {
    let dropped = fates[start..end]
        .iter()
        .filter(|f| f[id] == u64::MAX)
        .count() as u64;
    let link = &r["link"];
    assert_eq!(
        link["sent"].as_u64(),
        Some((end - start) as u64),
        "F{id}: {link}"
    );
    assert_eq!(link["dropped"].as_u64(), Some(dropped), "F{id}: {link}");
}
