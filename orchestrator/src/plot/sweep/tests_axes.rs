//! The figures over any axes: an integer axis on a numeric x, a text axis as categories, the
//! statistics over seeds of a hand-made table, and the choices a table refuses.

use super::tests::{assert_figures, summary, temp_dir};
use super::*;
use crate::plot::svg_check::{Rect, Svg};
use crate::record::sweep_point::{Cell, Point};
use crate::sweep::{Ty, Val};
use approx::assert_relative_eq;
use std::collections::BTreeMap;

/// `formation.followers` (5, 10, 20: chains as deep) x `stale` (hold, predict) x 2 seeds.
fn followers_by_stale() -> Table {
    let mut points = Vec::new();
    for n in [5u32, 10, 20] {
        for (k, stale) in ["hold", "predict"].into_iter().enumerate() {
            for seed in 0..2 {
                points.push(Point {
                    name: format!("{}-n={n}-stale={stale}-seed={seed}", points.len()),
                    axes: vec![Cell::Int(i64::from(n)), Cell::Text(stale.into())],
                    seed,
                    summary: Some(summary(f64::from(n), 0.1 * k as f64, seed, n)),
                    status: "ok",
                    reason: String::new(),
                    depth: (1..=n).collect(),
                });
            }
        }
    }
    let axes = ["formation.followers".to_owned(), "stale".to_owned()];
    crate::sweep::tidy::table(&axes, &points)
}

fn choose(x: Option<&str>, y: Option<&str>, metric: Option<&str>) -> Choice {
    Choice {
        x: x.map(str::to_owned),
        y: y.map(str::to_owned),
        metric: metric.map(str::to_owned),
        size: FigureSize::Screen,
    }
}

/// The x anchors of the tick labels `labels` just below `frame`.
fn ticks_below(svg: &Svg, frame: &Rect, labels: &[&str]) -> Vec<f64> {
    labels
        .iter()
        .map(|l| {
            let at = svg.text_at(l);
            let below = at.iter().find(|(x, y)| {
                *y > frame.y + frame.h - 1.0
                    && *y < frame.y + frame.h + 60.0
                    && frame.contains((*x, frame.y))
            });
            below
                .unwrap_or_else(|| panic!("no tick {l:?} below {frame:?}: {at:?}"))
                .0
        })
        .collect()
}

#[test]
fn an_integer_and_a_text_axis_get_all_three_figures_with_their_labels() {
    let dir = temp_dir("followers-stale");
    let t = followers_by_stale();
    let files = write_sweep_plots(&dir, &t, "chain", &Choice::default()).unwrap();
    assert_figures(&files, &["sweep-heatmap", "sweep-lines", "sweep-chain"]);
    let heat = Svg::read(&dir.join("sweep-heatmap.svg"));
    for text in [
        "formation.followers",
        "stale",
        "5",
        "10",
        "20",
        "hold",
        "predict",
    ] {
        assert!(!heat.text_at(text).is_empty(), "heatmap: no {text:?}");
    }
    assert!(
        heat.text.contains("formation.followers × stale"),
        "heatmap title"
    );
    let lines = Svg::read(&dir.join("sweep-lines.svg"));
    for text in [
        "formation.followers",
        "stale hold",
        "stale predict",
        "RMS |φ − φ_d| [rad]",
    ] {
        assert!(!lines.text_at(text).is_empty(), "lines: no {text:?}");
    }
    // A numeric x axis: on the page, 10 to 20 is twice 5 to 10.
    let frames = lines.frames();
    let x = ticks_below(&lines, &frames[0], &["5", "10", "20"]);
    assert_relative_eq!(x[2] - x[1], 2.0 * (x[1] - x[0]), epsilon = 3.0);
    let chain = Svg::read(&dir.join("sweep-chain.svg"));
    for text in [
        "formation.followers 5",
        "formation.followers 20",
        "stale hold, one line per formation.followers",
        "formation.followers 20, one line per stale",
        "depth (1 = follows the leader)",
    ] {
        assert!(!chain.text_at(text).is_empty(), "chain: no {text:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_text_axis_on_x_is_categorical_and_its_values_keep_their_order() {
    let dir = temp_dir("stale-x");
    let t = followers_by_stale();
    let choice = choose(Some("stale"), None, Some("settling_time_s"));
    let files = write_sweep_plots(&dir, &t, "chain", &choice).unwrap();
    assert_figures(&files, &["sweep-heatmap", "sweep-lines", "sweep-chain"]);
    let lines = Svg::read(&dir.join("sweep-lines.svg"));
    let frames = lines.frames();
    // settling time has no companion: one panel, one line per number of followers.
    assert_eq!(frames.len(), 1);
    let x = ticks_below(&lines, &frames[0], &["hold", "predict"]);
    let f = &frames[0];
    assert_relative_eq!(x[0], f.x + 0.25 * f.w, epsilon = 3.0);
    assert_relative_eq!(x[1], f.x + 0.75 * f.w, epsilon = 3.0);
    for text in [
        "settling time [s]",
        "formation.followers 5",
        "formation.followers 20",
        "stale",
    ] {
        assert!(!lines.text_at(text).is_empty(), "lines: no {text:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A row of the hand-made table: gain, seed, follower, depth, rms_err_l, status, run.
fn row(gain: f64, seed: i64, id: i64, v: Val, status: &str) -> Vec<Val> {
    let run = format!("gain={gain}-seed={seed}");
    let follower = if status == "failed" {
        Val::Null
    } else {
        Val::I(id)
    };
    vec![
        Val::F(gain),
        Val::I(seed),
        follower.clone(),
        follower,
        v,
        Val::S(status.into()),
        Val::S(run),
    ]
}

/// One axis `gain` (1, 2), seeds 0..4, two followers a run; see the test for the values.
fn hand_made() -> Table {
    let f = Val::F;
    let rows = vec![
        row(1.0, 0, 1, f(1.0), "ok"),
        row(1.0, 0, 2, f(3.0), "ok"),
        row(1.0, 1, 1, f(4.0), "ok"),
        row(1.0, 1, 2, f(6.0), "ok"),
        row(1.0, 2, 1, f(0.5), "ok"),
        row(1.0, 2, 2, f(f64::NAN), "ok"),
        row(2.0, 0, 1, f(2.0), "ok"),
        row(2.0, 0, 2, Val::Null, "ok"),
        row(2.0, 1, 0, Val::Null, "failed"),
        row(2.0, 2, 1, f(10.0), "ok"),
        row(2.0, 2, 2, f(20.0), "ok"),
        row(2.0, 3, 1, f(100.0), "diverged"),
        row(2.0, 3, 2, f(100.0), "diverged"),
    ];
    let names = [
        "gain",
        "seed",
        "follower",
        "depth",
        "rms_err_l",
        "status",
        "run",
    ];
    Table {
        names: names.iter().map(|n| (*n).to_owned()).collect(),
        types: vec![
            Ty::F64,
            Ty::I64,
            Ty::I64,
            Ty::I64,
            Ty::F64,
            Ty::Text,
            Ty::Text,
        ],
        rows,
    }
}

#[test]
fn the_line_is_the_median_over_seeds_of_the_mean_over_followers_and_the_band_its_range() {
    let t = hand_made();
    let g = Grid::new(&t, &Choice::default()).unwrap().unwrap();
    assert_eq!((g.x.column.as_str(), g.y.is_none()), ("gain", true));
    assert_eq!(g.x.values, Some(vec![1.0, 2.0]));
    let metric = |s: &grid::Seed| s.metric.get();
    // gain 1: per seed 2, 5 and 0.5 (the NaN follower left out).
    let s = g.cell(0, 0).over_seeds(metric).unwrap();
    assert_eq!((s.median, s.min, s.max), (2.0, 0.5, 5.0));
    assert_relative_eq!(
        g.cell(0, 0).total.get().unwrap(),
        14.5 / 5.0,
        epsilon = 1e-12
    );
    // gain 2: seeds 0 (2, the other follower without a value) and 2 (15); the failed and the
    // diverged run left out.
    let s = g.cell(1, 0).over_seeds(metric).unwrap();
    assert_eq!((s.median, s.min, s.max), (8.5, 2.0, 15.0));
    let left: BTreeMap<String, usize> = [("diverged".into(), 1), ("failed".into(), 1)].into();
    assert_eq!(g.left, left);
    assert_eq!((g.runs, g.seeds, g.diverged, g.missing), (7, 4, 1, 1));
    assert_eq!(g.followers, (2, 2));
    let dir = temp_dir("hand-made");
    let files = write_sweep_plots(&dir, &t, "hand", &Choice::default()).unwrap();
    assert_figures(&files, &["sweep-lines"]);
    let svg = std::fs::read_to_string(dir.join("sweep-lines.svg")).unwrap();
    assert!(
        svg.contains("1 of 7 runs diverged, 1 of 7 runs failed, 1 diverged follower left out"),
        "title"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_unknown_or_non_numeric_metric_and_an_unknown_axis_are_refused_with_the_allowed_names() {
    let t = followers_by_stale();
    let dir = temp_dir("refused");
    let refuse = |c: Choice| {
        let e = write_sweep_plots(&dir, &t, "chain", &c).unwrap_err();
        assert!(e.is_bad_input(), "{e}");
        e
    };
    for bad in ["rms_err", "status", "within_band", "follower", "seed"] {
        match refuse(choose(None, None, Some(bad))) {
            SweepPlotError::UnknownMetric { name, metrics } => {
                assert_eq!(name, bad);
                for m in [
                    "rms_err_l",
                    "rms_err_phi",
                    "settling_time_s",
                    "mean_delay_ms",
                ] {
                    assert!(metrics.iter().any(|n| n == m), "{m} in {metrics:?}");
                }
                assert!(
                    !metrics
                        .iter()
                        .any(|n| ["follower", "depth", "status"].contains(&n.as_str()))
                );
            }
            other => panic!("{bad}: {other}"),
        }
    }
    let e = refuse(choose(Some("followers"), None, None));
    assert_eq!(
        e.to_string(),
        "--x followers: not an axis of the table; its axes: formation.followers, stale"
    );
    assert!(matches!(
        refuse(choose(None, Some("seed"), None)),
        SweepPlotError::UnknownAxis { flag: "--y", .. }
    ));
    assert!(matches!(
        refuse(choose(Some("stale"), Some("stale"), None)),
        SweepPlotError::SameAxis(_)
    ));
    let mut no_seed = t.clone();
    no_seed.names[2] = "run_seed".into();
    assert!(matches!(
        write_sweep_plots(&dir, &no_seed, "x", &Choice::default()),
        Err(SweepPlotError::NotASweep("seed"))
    ));
    assert!(!dir.exists(), "a refused choice wrote a folder");
}
