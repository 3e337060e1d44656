use super::*;
use crate::record::metrics::{FollowerSummary, LeaderSummary, LinkSummary, Summary};
use crate::record::sweep_point::{Cell, Point};
use approx::assert_relative_eq;
use grid::spread;

pub(super) fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "formation-sweep-plots-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A summary of `n` followers in a chain whose RMS errors grow with latency (over more
/// than two decades at 100 ms), loss and depth, and a little with the seed.
pub(super) fn summary(lat: f64, loss: f64, seed: u64, n: u32) -> Summary {
    let followers = (1..=n)
        .map(|id| {
            let e = (1.0 + lat) * (1.0 + 3.0 * loss) * f64::from(id) + 0.1 * seed as f64;
            FollowerSummary {
                id,
                parent: id - 1,
                failed_s: None,
                final_err_l: 0.1 * e,
                final_err_phi: 0.01 * e,
                peak_err_l: 4.0 * e,
                rms_err_l: e,
                rms_err_phi: 0.02 * e,
                max_err_phi: 0.1 * e,
                settling_time_s: Some(e),
                within_band: e < 5.0,
                time_in_band: 0.5,
            }
        })
        .collect();
    let links = (1..=n)
        .map(|id| LinkSummary {
            follower: id,
            parent: id - 1,
            sent: 100,
            dropped: (100.0 * loss) as u64,
            loss_rate: loss,
            mean_delay_s: lat * 1e-3,
            max_delay_s: lat * 1e-3,
            longest_outage_s: 0.0,
        })
        .collect();
    Summary {
        scenario: "synthetic".into(),
        dt: 0.01,
        steps: 100,
        robots: Vec::new(),
        followers,
        leader: LeaderSummary {
            final_tracking_err: 0.0,
            max_tracking_err: 0.0,
        },
        links,
        events: Vec::new(),
        contacts: None,
        processes: None,
        realtime: None,
    }
}

/// The points of a latency x loss x seed grid of `n`-follower chains.
fn points(lat: &[f64], loss: &[f64], seeds: u64, n: u32) -> Vec<Point> {
    let mut v = Vec::new();
    for &l in lat {
        for &p in loss {
            for seed in 0..seeds {
                v.push(Point {
                    name: format!("{}-latency_ms={l}-loss={p}-seed={seed}", v.len()),
                    axes: vec![Cell::Float(l), Cell::Float(p)],
                    seed,
                    summary: Some(summary(l, p, seed, n)),
                    status: "ok",
                    reason: String::new(),
                    depth: (1..=n).collect(),
                });
            }
        }
    }
    v
}

/// The table of `points`, as `formation sweep` writes it.
fn table_of(points: &[Point]) -> Table {
    crate::sweep::tidy::table(&["latency_ms".into(), "loss".into()], points)
}

/// The table of a latency x loss x seed grid of `n`-follower chains.
fn grid(lat: &[f64], loss: &[f64], seeds: u64, n: u32) -> Table {
    table_of(&points(lat, loss, seeds, n))
}

/// The figures of `t` into `dir` at the defaults.
fn draw(dir: &Path, t: &Table) -> Vec<PathBuf> {
    write_sweep_plots(dir, t, "synthetic", &Choice::default()).unwrap()
}

/// Marks every point's run as failed, as a run without a summary is.
fn fail(p: &mut Point) {
    p.summary = None;
    p.status = "failed";
}

pub(super) fn assert_figures(files: &[PathBuf], stems: &[&str]) {
    assert_eq!(files.len(), 2 * stems.len(), "{files:?}");
    for stem in stems {
        let find = |ext: &str| {
            files
                .iter()
                .find(|f| f.ends_with(format!("{stem}.{ext}")))
                .unwrap_or_else(|| panic!("no {stem}.{ext} in {files:?}"))
        };
        let png = std::fs::read(find("png")).unwrap();
        assert!(png.len() > 1000, "{stem}.png is {} bytes", png.len());
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(find("svg")).unwrap();
        assert!(svg.contains("<svg") && svg.len() > 1000, "{stem}.svg");
    }
}

#[test]
fn a_three_by_three_grid_of_a_chain_gets_all_three_figures() {
    let dir = temp_dir("3x3");
    let files = draw(&dir, &grid(&[0.0, 20.0, 100.0], &[0.0, 0.1, 0.3], 2, 4));
    assert_figures(&files, &["sweep-heatmap", "sweep-lines", "sweep-chain"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_single_point_draws_nothing_unless_an_axis_is_named() {
    let dir = temp_dir("1x1");
    let t = grid(&[50.0], &[0.2], 3, 2);
    assert!(draw(&dir, &t).is_empty());
    assert!(!dir.exists(), "a folder for no figure");
    let choice = Choice {
        x: Some("latency".into()),
        ..Choice::default()
    };
    let files = write_sweep_plots(&dir, &t, "synthetic", &choice).unwrap();
    assert_figures(&files, &["sweep-lines"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn failed_and_diverged_runs_are_left_out_and_counted() {
    let dir = temp_dir("failed");
    let mut points = points(&[0.0, 10.0], &[0.0, 0.5], 2, 3);
    // Every run of one cell fails, one run of another blows up.
    for p in &mut points {
        if p.axes == [Cell::Float(10.0), Cell::Float(0.5)] {
            fail(p);
        }
    }
    points[0].summary.as_mut().unwrap().followers[2].rms_err_l = f64::NAN;
    let t = table_of(&points);
    let g = Grid::new(&t, &Choice::default()).unwrap().unwrap();
    assert_eq!((g.left["failed"], g.diverged, g.runs), (2, 1, 8));
    assert!(g.cell(1, 1).total.get().is_none());
    assert_eq!(g.cell(1, 1).left_note(), "2/2 runs failed");
    // Cell (0 ms, loss 0): seeds 0 and 1, followers 1..3 (one of seed 0 NaN).
    let c = g.cell(0, 0);
    assert_relative_eq!(
        c.total.get().unwrap(),
        (1.0 + 2.0 + 1.1 + 2.1 + 3.1) / 5.0,
        epsilon = 1e-12
    );
    let files = draw(&dir, &t);
    assert_figures(&files, &["sweep-heatmap", "sweep-lines", "sweep-chain"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_sweep_whose_every_run_failed_still_draws_its_grid() {
    let dir = temp_dir("all-failed");
    let mut points = points(&[0.0, 10.0], &[0.1, 0.2], 1, 1);
    points.iter_mut().for_each(fail);
    let files = draw(&dir, &table_of(&points));
    assert_figures(&files, &["sweep-heatmap", "sweep-lines"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn no_point_no_figure() {
    assert!(draw(&temp_dir("empty"), &table_of(&[])).is_empty());
}

#[test]
fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
    let s = spread(vec![4.0, 1.0, 3.0, 2.0]).unwrap();
    assert_relative_eq!(s.median, 2.5, epsilon = 1e-12);
    assert_eq!((s.min, s.max), (1.0, 4.0));
    assert!(spread(Vec::new()).is_none());
}

#[test]
fn values_spanning_more_than_two_decades_get_a_log_scale() {
    assert!(Scale::fit([0.5, 80.0].into_iter(), true, 0.5).log);
    assert!(!Scale::fit([1.0, 80.0].into_iter(), true, 0.5).log);
    let s = Scale::fit([0.01, 30.0].into_iter(), true, 0.5);
    let (ticks, _) = s.ticks(6);
    let labels: Vec<&str> = ticks.iter().map(|t| t.1.as_str()).collect();
    assert!(
        labels.contains(&"0.01") && labels.contains(&"10"),
        "{labels:?}"
    );
}

#[test]
fn sweep_lines_keep_their_legends_off_the_axes_and_differ_by_dash() {
    use crate::plot::svg_check::Svg;
    let dir = temp_dir("svg");
    let t = grid(&[0.0, 20.0, 100.0], &[0.0, 0.1, 0.3], 2, 4);
    for size in [FigureSize::Screen, FigureSize::Column] {
        let choice = Choice {
            size,
            ..Choice::default()
        };
        write_sweep_plots(&dir, &t, "synthetic", &choice).unwrap();
        for stem in ["sweep-lines", "sweep-chain"] {
            let svg = Svg::read(&dir.join(format!("{stem}.svg")));
            let (frames, legends) = (svg.frames(), svg.legends());
            assert_eq!((frames.len(), legends.len()), (2, 2), "{stem} {size:?}");
            for (f, l) in frames
                .iter()
                .flat_map(|f| legends.iter().map(move |l| (f, l)))
            {
                assert!(!f.overlaps(l), "{stem} {size:?}: legend {l:?} on {f:?}");
            }
            // Three series per panel: one solid, two dashed.
            let inside: Vec<_> = svg
                .lines()
                .into_iter()
                .filter(|l| l.width > 1 && frames[0].contains(l.points[0]))
                .collect();
            let dashed = inside.iter().filter(|l| l.dash.is_some()).count();
            assert!(dashed >= 2 && inside.len() > dashed, "{stem}: {inside:?}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
