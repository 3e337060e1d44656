use super::*;
use crate::record::log::{LogWriter, StepRecord};
use crate::record::metrics::tests::{entries, two_robot_spec};
use agents::Role;
use ipc_types::agents_to_plant::Command;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-plots-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The log header of a run of `spec` logging every `log_every`-th step.
fn header(spec: &RunSpec, log_every: u64) -> LogHeader {
    LogHeader {
        scenario: spec.name.clone(),
        dt: spec.dt,
        steps: spec.steps,
        log_every,
        parents: spec.parents(),
        slots: spec.slots(),
        level: if spec.plant.level == Level::Dynamic {
            "dynamic"
        } else {
            "kinematic"
        }
        .into(),
        events: spec.events.clone(),
        changes: crate::record::tree::changes_of(spec),
    }
}

/// Writes a log of `spec` where F1 starts 40 px off its slot and closes in; the leader
/// drifts off its line and back.
fn write_log(path: &Path, spec: &RunSpec, log_every: u64) {
    let mut w = LogWriter::create(path, &header(spec, log_every)).unwrap();
    for k in (0..=spec.steps).filter(|k| k % log_every == 0 || *k == spec.steps) {
        let t = k as f64 * spec.dt;
        let mut e = entries(k, spec.dt, 40.0 * (-t / 10.0).exp());
        e[0].state.x += 10.0 * (t / 5.0).sin();
        e[1].state.theta += 0.3 * (-t / 8.0).exp();
        e[0].cmd.m_hat = 15.0 - 5.0 * (1.0 - (-t / 20.0).exp());
        e[0].cmd.i_hat = 3000.0 - 1000.0 * (1.0 - (-t / 20.0).exp());
        if k == spec.steps {
            for e in &mut e {
                e.cmd = Command::default();
            }
        }
        w.write(&StepRecord {
            step: k,
            entries: e,
        })
        .unwrap();
    }
    w.flush().unwrap();
}

fn assert_figures(files: &[PathBuf], stems: &[&str]) {
    assert_eq!(files.len(), 2 * stems.len(), "{files:?}");
    for stem in stems {
        let png = std::fs::read(
            files
                .iter()
                .find(|f| f.ends_with(format!("{stem}.png")))
                .unwrap(),
        )
        .unwrap();
        assert!(png.len() > 1000, "{stem}.png is {} bytes", png.len());
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(
            files
                .iter()
                .find(|f| f.ends_with(format!("{stem}.svg")))
                .unwrap(),
        )
        .unwrap();
        assert!(svg.contains("<svg"), "{stem}.svg");
    }
}

#[test]
fn plots_of_a_dynamic_run_are_written_as_png_and_svg() {
    let dir = temp_dir("dynamic");
    let spec = two_robot_spec(600, Level::Dynamic);
    write_log(&dir.join("log.bin"), &spec, 1);
    let files = write_plots(&dir.join("plots"), &dir.join("log.bin"), &spec).unwrap();
    assert_figures(&files, &["trajectories", "errors", "estimates"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_kinematic_run_has_no_estimates_figure() {
    let dir = temp_dir("kinematic");
    let spec = two_robot_spec(300, Level::Kinematic);
    write_log(&dir.join("log.bin"), &spec, 7);
    let files = write_plots(&dir, &dir.join("log.bin"), &spec).unwrap();
    assert_figures(&files, &["trajectories", "errors"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_log_of_another_scenario_is_refused() {
    let dir = temp_dir("mismatch");
    let spec = two_robot_spec(10, Level::Kinematic);
    write_log(&dir.join("log.bin"), &spec, 1);
    let mut other = spec.clone();
    other.agents.push(other.agents[1].clone());
    let err = write_plots(&dir, &dir.join("log.bin"), &other).unwrap_err();
    assert!(
        matches!(err, PlotError::RobotCount { log: 2, spec: 3 }),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn long_logs_are_thinned_to_at_most_max_points_and_keep_the_last_step() {
    let spec = two_robot_spec(25_003, Level::Dynamic);
    let header = LogHeader {
        scenario: "long".into(),
        dt: spec.dt,
        // Understated, so that the halving path runs too.
        steps: 5_000,
        log_every: 1,
        parents: spec.parents(),
        slots: spec.slots(),
        level: "dynamic".into(),
        events: Vec::new(),
        changes: Vec::new(),
    };
    let mut tr = Traces::new(&header, true, (0.05, 0.05));
    let mut pending = None;
    for k in 0..=spec.steps {
        // A spike at one unkept step must still show in the envelope.
        let off = if k == 12_345 { 50.0 } else { 0.0 };
        let rec = StepRecord {
            step: k,
            entries: entries(k, spec.dt, off),
        };
        pending = if tr.add(&rec, spec.dt) {
            None
        } else {
            Some(rec)
        };
    }
    if let Some(rec) = pending {
        tr.push_sample(&rec, spec.dt);
    }
    assert!(tr.samples() <= MAX_POINTS + 1, "{} samples", tr.samples());
    assert!(tr.samples() >= MAX_POINTS / 4, "{} samples", tr.samples());
    assert_eq!(tr.pose.len(), tr.samples() * 2);
    assert_eq!(tr.err.len(), tr.samples());
    assert_eq!(tr.env.len(), tr.samples());
    assert_eq!(tr.est.len(), tr.samples() * 2);
    assert_eq!(*tr.t.last().unwrap(), spec.steps as f64 * spec.dt);
    assert!(tr.t.windows(2).all(|w| w[0] < w[1]));
    let peak = tr.env.iter().map(|e| e[0]).fold(0.0, f64::max);
    assert!((peak - 50.0).abs() < 1e-9, "envelope peak {peak}");
}

#[test]
fn many_followers_get_lines_for_the_first_ten_and_an_envelope() {
    let dir = temp_dir("many");
    let mut spec = two_robot_spec(200, Level::Kinematic);
    let n = 15;
    for i in 2..n {
        let mut a = spec.agents[1].clone();
        a.robot = i as u32;
        if let Role::Follower { parent, phi_d, .. } = &mut a.role {
            *parent = i as u32 - 1;
            *phi_d = std::f64::consts::PI;
        }
        spec.agents.push(a);
        spec.plant.bodies.push(plant::BodyParams::default());
        spec.plant.initial.push(plant::Pose::default());
    }
    let header = LogHeader {
        scenario: "many".into(),
        dt: spec.dt,
        steps: spec.steps,
        log_every: 1,
        parents: spec.parents(),
        slots: spec.slots(),
        level: "kinematic".into(),
        events: Vec::new(),
        changes: Vec::new(),
    };
    let mut w = LogWriter::create(&dir.join("log.bin"), &header).unwrap();
    for k in 0..=spec.steps {
        let mut e = entries(k, spec.dt, 20.0 * (-(k as f64) / 50.0).exp());
        for i in 2..n {
            let mut r = e[i - 1];
            r.state.y -= 100.0 + i as f64 * (-(k as f64) / 80.0).exp();
            r.state.x += 3.0 * ((k + i as u64) as f64 / 20.0).sin();
            e.push(r);
        }
        w.write(&StepRecord {
            step: k,
            entries: e,
        })
        .unwrap();
    }
    w.flush().unwrap();
    let files = write_plots(&dir, &dir.join("log.bin"), &spec).unwrap();
    assert_figures(&files, &["trajectories", "errors"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

use crate::plot::style::{DARK, MID, PALETTE};
use crate::plot::svg_check::{Svg, hex};
use agents::wrap;
use ipc_types::LogEntry;
use std::f64::consts::{FRAC_PI_2, PI};

/// A spec of `n` robots: F_i follows F_{i-1} (as two_robot_spec's F1 follows the leader).
fn chain_spec(steps: u64, n: usize) -> RunSpec {
    let mut spec = two_robot_spec(steps, Level::Kinematic);
    for i in 2..n {
        let mut a = spec.agents[1].clone();
        a.robot = i as u32;
        if let Role::Follower { parent, .. } = &mut a.role {
            *parent = i as u32 - 1;
        }
        spec.agents.push(a);
        spec.plant.bodies.push(plant::BodyParams::default());
        spec.plant.initial.push(plant::Pose::default());
    }
    spec
}

/// Writes a log of `spec` in which follower `i`'s bearing error is `bearing(i, t)` and its
/// separation error `sep(i, t)` [px]; the leader climbs the y axis at 5 px/s, heading pi/2.
fn write_errors_log(
    path: &Path,
    spec: &RunSpec,
    bearing: impl Fn(usize, f64) -> f64,
    sep: impl Fn(usize, f64) -> f64,
) {
    let header = LogHeader {
        scenario: spec.name.clone(),
        dt: spec.dt,
        steps: spec.steps,
        log_every: 1,
        parents: spec.parents(),
        slots: spec.slots(),
        level: if spec.plant.level == Level::Dynamic {
            "dynamic"
        } else {
            "kinematic"
        }
        .into(),
        events: spec.events.clone(),
        changes: crate::record::tree::changes_of(spec),
    };
    let slots = spec.slots();
    let mut w = LogWriter::create(path, &header).unwrap();
    for k in 0..=spec.steps {
        let t = k as f64 * spec.dt;
        let mut e = vec![LogEntry::default(); spec.robots()];
        e[0].state.x = 400.0;
        e[0].state.y = 300.0 + 5.0 * t;
        e[0].state.theta = FRAC_PI_2;
        for i in 1..spec.robots() {
            let (l_d, phi_d) = slots[i].unwrap();
            let p = e[i - 1].state;
            let a = p.theta + phi_d + bearing(i, t);
            let l = l_d + sep(i, t);
            e[i].state.x = p.x + l * a.cos();
            e[i].state.y = p.y + l * a.sin();
            e[i].state.theta = FRAC_PI_2;
        }
        // Estimates spread by robot, so that a band over the fleet has a height.
        for (i, e) in e.iter_mut().enumerate() {
            e.cmd.m_hat = 10.0 + i as f64 * (-t).exp();
            e.cmd.i_hat = 2000.0 + 50.0 * i as f64 * (-t).exp();
        }
        w.write(&StepRecord {
            step: k,
            entries: e,
        })
        .unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn the_wrapped_bearing_error_is_broken_at_each_jump_and_no_stroke_spans_pi() {
    let dir = temp_dir("wraps");
    // 60 s of a bearing error turning at 0.3 rad/s: it crosses +pi at 10.5 s, 31.4 s and 52.4 s.
    let spec = chain_spec(600, 3);
    let log = dir.join("log.bin");
    write_errors_log(
        &log,
        &spec,
        |i, t| wrap(0.3 * t + 0.1 * i as f64),
        |_, t| 20.0 * (-t).exp(),
    );
    write_plots(&dir, &log, &spec).unwrap();
    let svg = Svg::read(&dir.join("errors.svg"));
    let frames = svg.frames();
    assert_eq!(
        frames.len(),
        4,
        "four panels: linear and log, separation and bearing"
    );
    let bearing = frames[2];
    for (i, colour) in [(1, PALETTE[1]), (2, PALETTE[2])] {
        let lines = svg.lines_in(&bearing, colour);
        let trace: Vec<_> = lines.iter().filter(|l| l.width > 1).collect();
        assert_eq!(trace.len(), 4, "F{i}: three wraps, four pieces");
        // The bearing axis runs over [-pi, pi]: pi is half the frame's height.
        for l in &trace {
            for w in l.points.windows(2) {
                assert!(
                    (w[1].1 - w[0].1).abs() < 0.5 * bearing.h,
                    "F{i}: a stroke spans pi"
                );
            }
        }
    }
    // Followers differ by dash: F1 solid, F2 dashed.
    assert!(
        svg.lines_in(&bearing, PALETTE[1])
            .iter()
            .all(|l| l.dash.is_none())
    );
    assert!(
        svg.lines_in(&bearing, PALETTE[2])
            .iter()
            .any(|l| l.dash.is_some())
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_legend_lies_outside_every_plotting_area() {
    let dir = temp_dir("legends");
    let spec = two_robot_spec(600, Level::Dynamic);
    write_log(&dir.join("log.bin"), &spec, 1);
    for size in [FigureSize::Screen, FigureSize::Column] {
        write_plots_sized(&dir, &dir.join("log.bin"), &spec, size).unwrap();
        for stem in ["trajectories", "errors", "estimates"] {
            let svg = Svg::read(&dir.join(format!("{stem}.svg")));
            let (frames, legends) = (svg.frames(), svg.legends());
            assert!(
                !frames.is_empty() && legends.len() == 1,
                "{stem}: {frames:?} {legends:?}"
            );
            for f in &frames {
                assert!(
                    !f.overlaps(&legends[0]),
                    "{stem} {size:?}: legend {legends:?} on {f:?}"
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn settling_times_are_marked_on_both_log_panels_where_the_follower_enters_its_band() {
    let dir = temp_dir("settling");
    // F1's separation error 40 exp(-t / 2) px leaves the 5 px band (5 % of l_d = 100 px) for
    // good at 2 ln 8 = 4.16 s; F2 never settles.
    let spec = chain_spec(200, 3);
    let log = dir.join("log.bin");
    let sep = |i: usize, t: f64| {
        if i == 1 {
            40.0 * (-t / 2.0).exp()
        } else {
            30.0
        }
    };
    write_errors_log(&log, &spec, |_, _| 0.0, sep);
    write_plots(&dir, &log, &spec).unwrap();
    let svg = Svg::read(&dir.join("errors.svg"));
    let frames = svg.frames();
    let dots = svg.dots(PALETTE[1]);
    assert_eq!(dots.len(), 2, "one dot per log panel: {dots:?}");
    assert!(svg.dots(PALETTE[2]).is_empty(), "F2 never settles");
    let ts = 2.0 * 8f64.ln();
    let settled_at = (ts / 0.1).ceil() * 0.1; // the first step inside the band
    for (dot, frame) in dots.iter().zip([frames[1], frames[3]]) {
        assert!(frame.contains(*dot), "{dot:?} in {frame:?}");
        let x = frame.x + settled_at / 20.0 * frame.w;
        assert!((dot.0 - x).abs() <= 2.0, "dot at x = {}, t_s at {x}", dot.0);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn above_ten_followers_ten_lines_and_a_grey_envelope_stand_for_all() {
    let dir = temp_dir("envelope");
    let spec = chain_spec(200, 15);
    let log = dir.join("log.bin");
    write_errors_log(
        &log,
        &spec,
        |i, t| 0.02 * i as f64 * (-t).exp(),
        |i, t| i as f64 * (-t / 3.0).exp(),
    );
    write_plots(&dir, &log, &spec).unwrap();
    let svg = Svg::read(&dir.join("errors.svg"));
    let frames = svg.frames();
    let traces: std::collections::BTreeSet<String> = svg
        .lines()
        .into_iter()
        .filter(|l| l.width > 1 && frames[0].contains(l.points[0]) && l.stroke != hex(DARK))
        .map(|l| l.stroke)
        .collect();
    assert_eq!(traces.len(), 10, "{traces:?}");
    let envelopes = svg.count("<polygon", &format!("fill=\"{}\"", hex(MID)));
    assert!(
        envelopes >= 4,
        "an envelope in each of the four panels: {envelopes}"
    );
    assert!(svg.text.contains("max |error|, all 14 followers"));
    // A fleet drawn by colour map gets hairlines (wide strokes were most of the plotting time
    // at N = 1,000): every follower's path is a 1 px line; only the leader and its reference are wider.
    let svg = Svg::read(&dir.join("trajectories.svg"));
    let frame = svg.frames()[0];
    let paths: Vec<_> = svg
        .lines()
        .into_iter()
        .filter(|l| frame.contains(l.points[0]) && l.stroke != hex(DARK) && l.stroke != hex(MID))
        .collect();
    let hair = paths.iter().filter(|l| l.width == 1).count();
    assert!(
        hair >= 14,
        "a hairline per follower: {hair} of {}",
        paths.len()
    );
    let wide: std::collections::BTreeSet<_> = paths
        .iter()
        .filter(|l| l.width > 1)
        .map(|l| &l.stroke)
        .collect();
    assert!(
        wide.len() <= 2,
        "only the leader and the reference are wider: {wide:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_svg_names_the_bundled_font_and_prints_its_text_at_8_to_10_pt() {
    let dir = temp_dir("font");
    let spec = two_robot_spec(300, Level::Kinematic);
    write_log(&dir.join("log.bin"), &spec, 1);
    for size in [FigureSize::Screen, FigureSize::Column] {
        write_plots_sized(&dir, &dir.join("log.bin"), &spec, size).unwrap();
        let svg = Svg::read(&dir.join("errors.svg"));
        assert!(svg.text.contains("font-family=\"DejaVu Sans\""));
        assert!(!svg.text.contains("sans-serif"));
        let width = format!("width=\"{:.3}in\"", size.width_in());
        assert!(
            svg.text.lines().next().unwrap().contains(&width),
            "{size:?}"
        );
        let pt: Vec<f64> = svg
            .font_sizes()
            .iter()
            .map(|s| s * 72.0 / size.dpi())
            .collect();
        assert!(
            !pt.is_empty() && pt.iter().all(|p| (7.9..=10.1).contains(p)),
            "{size:?}: {pt:?}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The pose triangles inside the plotting area (the legend's swatch is one too), by colour.
fn triangles(svg: &Svg) -> std::collections::BTreeMap<String, Vec<Vec<(f64, f64)>>> {
    let frame = svg.frames()[0];
    let mut out = std::collections::BTreeMap::<String, Vec<Vec<(f64, f64)>>>::new();
    for l in svg.text.lines().filter(|l| l.starts_with("<polygon")) {
        let attr = |n| crate::plot::render::attribute(l, n).unwrap_or_default();
        let pts: Vec<(f64, f64)> = attr("points")
            .split_whitespace()
            .filter_map(|q| q.split_once(','))
            .map(|(x, y)| (x.parse().unwrap(), y.parse().unwrap()))
            .collect();
        if pts.len() == 3 && pts.iter().all(|q| frame.contains(*q)) {
            out.entry(attr("fill").to_owned()).or_default().push(pts);
        }
    }
    out
}

#[test]
fn pose_triangles_of_one_robot_never_overlap_in_a_short_run_or_a_long_one() {
    let dir = temp_dir("poses");
    let bbox = |t: &[(f64, f64)]| {
        let (xs, ys): (Vec<f64>, Vec<f64>) = t.iter().copied().unzip();
        let (x0, y0) = (
            xs.iter().copied().fold(f64::MAX, f64::min),
            ys.iter().copied().fold(f64::MAX, f64::min),
        );
        let (x1, y1) = (
            xs.iter().copied().fold(f64::MIN, f64::max),
            ys.iter().copied().fold(f64::MIN, f64::max),
        );
        crate::plot::svg_check::Rect {
            x: x0,
            y: y0,
            w: x1 - x0,
            h: y1 - y0,
        }
    };
    // 5 s (the leader moves some 25 px) and 120 s.
    for (steps, at_least) in [(50, 1), (1200, 4)] {
        let spec = two_robot_spec(steps, Level::Kinematic);
        write_log(&dir.join("log.bin"), &spec, 1);
        write_plots(&dir, &dir.join("log.bin"), &spec).unwrap();
        let by_robot = triangles(&Svg::read(&dir.join("trajectories.svg")));
        assert_eq!(by_robot.len(), 2, "{by_robot:?}");
        for (colour, tris) in &by_robot {
            assert!(
                tris.len() >= at_least,
                "{steps} steps, {colour}: {} poses",
                tris.len()
            );
            for (a, b) in tris
                .iter()
                .enumerate()
                .flat_map(|(i, a)| tris[i + 1..].iter().map(move |b| (a, b)))
            {
                assert!(
                    !bbox(a).overlaps(&bbox(b)),
                    "{steps} steps, {colour}: {a:?} on {b:?}"
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_wrapped_angle_at_pi_gets_the_angle_axis() {
    let a = Axis::angle();
    assert_eq!((a.scale.lo, a.scale.hi), (-PI, PI));
    assert_eq!(a.label(PI), "π");
}

#[test]
fn above_twelve_robots_the_estimates_show_the_followers_range_and_the_first_ten_lines() {
    let dir = temp_dir("estimate-band");
    let mut spec = chain_spec(200, 15);
    spec.plant.level = Level::Dynamic;
    let log = dir.join("log.bin");
    write_errors_log(&log, &spec, |_, _| 0.0, |_, _| 0.0);
    write_plots(&dir, &log, &spec).unwrap();
    let svg = Svg::read(&dir.join("estimates.svg"));
    assert!(svg.text.contains("range of all 14 followers"));
    let bands = svg.count("<polygon", &format!("fill=\"{}\"", hex(MID)));
    assert_eq!(bands, 2, "a band in each panel");
    let frames = svg.frames();
    let drawn: std::collections::BTreeSet<String> = svg
        .lines()
        .into_iter()
        .filter(|l| frames[0].contains(l.points[0]) && l.stroke != hex(DARK))
        .map(|l| l.stroke)
        .collect();
    assert!(
        (2..=11).contains(&drawn.len()),
        "the leader and at most ten followers as lines: {drawn:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every value of a trace series, bit for bit (NaN included).
fn bits<const N: usize>(v: &[[f64; N]]) -> Vec<[u64; N]> {
    v.iter().map(|p| p.map(f64::to_bits)).collect()
}

#[test]
fn the_traces_a_run_gathers_equal_those_read_back_from_its_log() {
    use crate::record::metrics::Metrics;
    use crate::record::sink::LogSink;
    let dir = temp_dir("tap");
    // 9,002 records of two robots: thinned (stride 3), so that the last one is a pending one.
    let spec = two_robot_spec(9001, Level::Dynamic);
    let header = header(&spec, 1);
    let tap = TraceTap::new(header.clone(), &spec);
    let log = dir.join("log.bin");
    let mut sink = LogSink::start(&log, &header, Metrics::new(&spec), tap).unwrap();
    for k in 0..=spec.steps {
        let mut e = entries(k, spec.dt, 40.0 * (-(k as f64) * spec.dt / 10.0).exp());
        e[1].cmd.m_hat = 12.0 + k as f64 * 1e-4;
        assert_eq!(sink.record(k, &e), crate::record::sink::Recorded::Kept);
    }
    let (_, live) = sink.finish().unwrap().tap.finish().unwrap();
    let (_, read) = read_traces(&log, &spec).unwrap().finish().unwrap();
    assert!(
        live.t.len() < 4001,
        "the series are thinned: {}",
        live.t.len()
    );
    assert_eq!(live.t.last(), Some(&(spec.steps as f64 * spec.dt)));
    assert_eq!(live.t, read.t);
    assert_eq!(bits(&live.pose), bits(&read.pose));
    assert_eq!(bits(&live.err), bits(&read.err));
    assert_eq!(bits(&live.env), bits(&read.env));
    assert_eq!(bits(&live.est), bits(&read.est));
    for j in 0..live.followers.len() {
        assert_eq!(
            live.settling_time(j, spec.dt),
            read.settling_time(j, spec.dt)
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
