//! `formation sweep`: the grid of latency x loss x seed, run as multi-process runs `--jobs` at a
//! time, into `sweep.csv` and plots.
//!
//! Each grid point is an ordinary run (its own folder under `DIR/runs/`), with every
//! leader-to-follower link given the latency (fixed delay) and Bernoulli loss of the point, and
//! the seed of the repetition. The rows of `sweep.csv` are one per (run, follower).

use crate::process::{Hosting, Placement, ProcessOptions, run_multi_process};
use crate::record::sweep_point::Point;
use crate::run::{RunOptions, run_in_process};
use crate::scenario::{self, Dur, Overrides};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Duration;

/// Arguments of `formation sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// A shipped scenario name or a TOML file.
    pub scenario: String,
    /// Latencies of the grid, with a unit on the list or on each value: `0,10,50,100ms`.
    #[arg(long, default_value = "0,10,50,100ms")]
    pub latency: String,
    /// Bernoulli loss probabilities of the grid: `0,0.1,0.3`.
    #[arg(long, value_delimiter = ',', default_value = "0,0.1,0.3")]
    pub loss: Vec<f64>,
    /// Repetitions with seeds 0..N at every grid point.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Runs at a time [default: 1; each multi-process run already uses every core].
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Output folder: sweep.csv, plots, and one folder per run under runs/.
    #[arg(long, default_value = "runs/sweep")]
    pub out: PathBuf,
    /// Override the scenario's duration [s].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Override every follower's scheme.
    #[arg(long)]
    pub scheme: Option<agents::Scheme>,
    /// What followers do without fresh data: hold or predict.
    #[arg(long)]
    pub stale: Option<String>,
    /// Run each point in-process instead of multi-process (same numbers, faster on 2 cores).
    #[arg(long)]
    pub in_process: bool,
    /// Write every K-th step to each run's log (metrics always use every step).
    #[arg(long, default_value_t = 100)]
    pub log_every: u64,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the grid on stdout as JSON: one object per run (latency_ms, loss, seed, status,
    /// reason, summary).
    #[arg(long)]
    pub json: bool,
}

/// Parses `0,10,50,100ms` or `0,40 steps` (a unit at the end applies to every bare number) with
/// the scenario's one duration parser, [`Dur::parse_list`]; every latency must be >= 0.
pub fn parse_latencies(s: &str) -> Result<Vec<Dur>, String> {
    let lat = Dur::parse_list(s).map_err(|e| format!("--latency: {e}"))?;
    match lat.iter().find(|d| d.value() < 0.0) {
        Some(d) => Err(format!("--latency: {d} is not a duration >= 0")),
        None => Ok(lat),
    }
}

fn depths(parents: &[Option<u32>]) -> Vec<u32> {
    parents
        .iter()
        .enumerate()
        .skip(1)
        .map(|(mut i, _)| {
            let mut d = 0;
            while let Some(p) = parents[i] {
                d += 1;
                i = p as usize;
            }
            d
        })
        .collect()
}

/// The CSV of a sweep: one row per (grid point, seed, follower).
pub fn sweep_csv(points: &[Point]) -> String {
    let mut s = String::from(
        "latency_ms,loss,seed,follower,depth,rms_err_l,peak_err_l,rms_err_phi,max_err_phi,final_err_l,final_err_phi,settling_time_s,within_band,loss_seen,mean_delay_ms,max_delay_ms,longest_outage_s,status,reason\n",
    );
    for p in points {
        let reason = csv_text(&p.reason);
        let Some(sum) = &p.summary else {
            // A failed run keeps its row: no metrics, its status and why.
            let _ = writeln!(
                s,
                "{},{},{},,,,,,,,,,,,,,,{},{reason}",
                p.latency_ms, p.loss, p.seed, p.status
            );
            continue;
        };
        for (f, depth) in sum.followers.iter().zip(&p.depth) {
            let link = sum.links.iter().find(|l| l.follower == f.id);
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{reason}",
                p.latency_ms,
                p.loss,
                p.seed,
                f.id,
                depth,
                f.rms_err_l,
                f.peak_err_l,
                f.rms_err_phi,
                f.max_err_phi,
                f.final_err_l,
                f.final_err_phi,
                f.settling_time_s.map_or(String::new(), |t| t.to_string()),
                f.within_band,
                link.map_or(String::new(), |l| l.loss_rate.to_string()),
                link.map_or(String::new(), |l| (l.mean_delay_s * 1e3).to_string()),
                link.map_or(String::new(), |l| (l.max_delay_s * 1e3).to_string()),
                link.map_or(String::new(), |l| l.longest_outage_s.to_string()),
                p.status,
            );
        }
    }
    s
}

/// One grid point: latency, loss probability, seed.
type GridPoint = (Dur, f64, u64);

/// The grid of `a` and every point's scenario, all checked before any process starts; the
/// message of bad input otherwise.
fn load_grid(a: &SweepArgs) -> Result<(Vec<GridPoint>, Vec<scenario::Loaded>), String> {
    let lat = parse_latencies(&a.latency)?;
    if let Some(p) = a.loss.iter().find(|p| !(0.0..=1.0).contains(*p)) {
        return Err(format!("--loss: {p} is not a probability in [0, 1]"));
    }
    let mut grid = Vec::new();
    for &l in &lat {
        for &p in &a.loss {
            for seed in 0..a.seeds {
                grid.push((l, p, seed));
            }
        }
    }
    let mut loaded = Vec::with_capacity(grid.len());
    for &(l, p, seed) in &grid {
        let ov = Overrides {
            duration: a.duration,
            scheme: a.scheme,
            seed: Some(seed),
            latency: Some(
                l.millis()
                    .map_or_else(|| l.to_string(), |ms| format!("{ms}ms")),
            ),
            loss: Some(p),
            stale: a.stale.clone(),
            ..Overrides::default()
        };
        loaded.push(scenario::resolve(&a.scenario, &ov).map_err(|e| e.to_string())?);
    }
    let specs: Vec<&crate::spec::RunSpec> = loaded.iter().map(|l| &l.spec).collect();
    let n = specs.first().map_or(1, |s| s.robots());
    let agent_processes = (!a.in_process).then(|| n.div_ceil(Hosting::Auto.per_process(n)));
    crate::run::limits::check_sweep(&specs, &a.out, a.log_every, a.jobs, agent_processes)
        .map_err(|e| e.to_string())?;
    Ok((grid, loaded))
}

/// Runs one grid point into its folder under `a.out/runs`; says on `bar` when it diverged or
/// failed.
fn run_point(
    a: &SweepArgs,
    point: GridPoint,
    loaded: &scenario::Loaded,
    bar: &ProgressBar,
) -> Point {
    let (l, p, seed) = point;
    let l = l.millis().unwrap_or(l.value() * loaded.spec.dt * 1000.0);
    let opts = RunOptions {
        out: a
            .out
            .join("runs")
            .join(format!("lat{l}ms-loss{p}-seed{seed}")),
        log_every: a.log_every,
        quiet: true,
        plots: false,
        figure_size: crate::plot::FigureSize::default(),
        realtime: None,
        view: None,
    };
    let r = if a.in_process {
        run_in_process(loaded, &opts, &|| false)
    } else {
        let popts = ProcessOptions {
            step_deadline: Duration::from_secs(5),
            // Runs at once would pin their plants to the same CPU.
            placement: if a.jobs > 1 {
                Placement::Os
            } else {
                Placement::default()
            },
            ..ProcessOptions::default()
        };
        run_multi_process(loaded, &opts, &popts, &|| false)
    };
    let (summary, status, reason) = match r {
        Ok(r) => match &r.diverged {
            None => (Some(r.summary), "ok", String::new()),
            Some(d) => {
                let why = d.to_string();
                bar.println(format!("run lat {l} ms, loss {p}, seed {seed}: {why}"));
                (Some(r.summary), "diverged", why)
            }
        },
        Err(e) => {
            bar.println(format!("run lat {l} ms, loss {p}, seed {seed} failed: {e}"));
            (None, "failed", e.to_string())
        }
    };
    Point {
        latency_ms: l,
        loss: p,
        seed,
        summary,
        status,
        reason,
        depth: depths(&loaded.spec.parents()),
    }
}

/// Runs every point, `a.jobs` at a time; the points in grid order.
fn run_grid(a: &SweepArgs, grid: &[GridPoint], loaded: &[scenario::Loaded]) -> Vec<Point> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(grid.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{bar:40.cyan/blue} {pos}/{len} runs  ETA {eta}  {msg}")
                .expect("a valid template"),
        );
        b
    };
    let results: Mutex<Vec<Option<Point>>> = Mutex::new(vec![None; grid.len()]);
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..a.jobs.max(1) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= grid.len() {
                        break;
                    }
                    let point = run_point(a, grid[i], &loaded[i], &bar);
                    results.lock().expect("no panics while held")[i] = Some(point);
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    results
        .into_inner()
        .expect("no panics while held")
        .into_iter()
        .flatten()
        .collect()
}

/// Writes sweep.csv and the sweep figures, prints the table (and the JSON with `--json`).
fn write_outputs(a: &SweepArgs, points: &[Point]) -> Result<(), String> {
    let csv_path = a.out.join("sweep.csv");
    write_atomic(&csv_path, &sweep_csv(points))
        .map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let files = crate::plot::sweep::write_sweep_plots(&a.out, points)
        .map_err(|e| format!("sweep plots: {e}"))?;
    if !a.quiet {
        for f in files {
            eprintln!("wrote {}", f.display());
        }
        eprintln!("wrote {}", csv_path.display());
        eprint!("{}", sweep_table(points));
    }
    if a.json {
        println!("{}", sweep_json(points));
    }
    Ok(())
}

/// Runs the sweep: exit 0, 1 when a run or an output failed, 2 on bad input.
pub fn main(a: &SweepArgs) -> ExitCode {
    let (grid, loaded) = match load_grid(a) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = std::fs::create_dir_all(&a.out) {
        eprintln!("error: {}: {e}", a.out.display());
        return ExitCode::FAILURE;
    }
    let points = run_grid(a, &grid, &loaded);
    if let Err(e) = write_outputs(a, &points) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    if any_failed(&points) {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// Whether a run of the grid failed, which makes the sweep exit 1 (a diverged run is a result,
/// not a failure).
fn any_failed(points: &[Point]) -> bool {
    points.iter().any(|p| p.status == "failed")
}

/// The grid as a JSON array, one object per run.
fn sweep_json(points: &[Point]) -> String {
    let rows: Vec<serde_json::Value> = points
        .iter()
        .map(|p| {
            serde_json::json!({
                "latency_ms": p.latency_ms, "loss": p.loss, "seed": p.seed,
                "status": p.status, "reason": p.reason, "summary": p.summary,
            })
        })
        .collect();
    serde_json::to_string_pretty(&rows).expect("rows always serialise")
}

/// A CSV cell holding free text: quoted, with inner quotes doubled.
fn csv_text(t: &str) -> String {
    if t.is_empty() {
        String::new()
    } else {
        format!("\"{}\"", t.replace('"', "\"\""))
    }
}

fn write_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

/// A short table: mean over seeds and followers of the RMS separation error, latency x loss.
pub fn sweep_table(points: &[Point]) -> String {
    let mut lat: Vec<f64> = points.iter().map(|p| p.latency_ms).collect();
    lat.sort_by(f64::total_cmp);
    lat.dedup();
    let mut loss: Vec<f64> = points.iter().map(|p| p.loss).collect();
    loss.sort_by(f64::total_cmp);
    loss.dedup();
    let mut s = String::from("mean RMS |l - l_d| [px] (over seeds and followers)\nlatency \\ loss");
    for p in &loss {
        let _ = write!(s, " {p:>9}");
    }
    s.push('\n');
    for l in &lat {
        let _ = write!(s, "{l:>11} ms");
        for p in &loss {
            let v: Vec<f64> = points
                .iter()
                .filter(|x| x.latency_ms == *l && x.loss == *p)
                .filter_map(|x| x.summary.as_ref())
                .flat_map(|s| s.followers.iter().map(|f| f.rms_err_l))
                .collect();
            let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
            let _ = write!(s, " {m:>9.2}");
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_point_keeps_its_row_with_status_and_quoted_reason() {
        let p = Point {
            latency_ms: 20.0,
            loss: 0.1,
            seed: 3,
            summary: None,
            status: "failed",
            reason: "agent of robot 2 was killed by signal 9 (SIGKILL), \"x\"".into(),
            depth: vec![1, 2],
        };
        let csv = sweep_csv(&[p]);
        let mut lines = csv.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(head[head.len() - 2..], ["status", "reason"]);
        let row = lines.next().unwrap();
        assert!(row.starts_with("20,0.1,3,"), "{row}");
        assert!(
            row.ends_with(
                ",failed,\"agent of robot 2 was killed by signal 9 (SIGKILL), \"\"x\"\"\""
            ),
            "{row}"
        );
        // Everything before the quoted reason has one cell per column.
        let before = row.split(",\"").next().unwrap();
        assert_eq!(before.split(',').count(), head.len() - 1);
        assert!(lines.next().is_none());
    }

    /// A grid point with one follower summary per RMS separation error in `rms` (no summary
    /// when `status` is `failed`).
    fn point(latency_ms: f64, seed: u64, rms: &[f64], status: &'static str) -> Point {
        let followers: Vec<serde_json::Value> = rms
            .iter()
            .enumerate()
            .map(|(i, r)| {
                serde_json::json!({
                    "id": i + 1, "parent": i, "final_err_l": 0.0, "final_err_phi": 0.0,
                    "peak_err_l": 0.0, "rms_err_l": r, "rms_err_phi": 0.0, "max_err_phi": 0.0,
                    "settling_time_s": null, "within_band": false, "time_in_band": 0.0,
                })
            })
            .collect();
        let summary = serde_json::json!({
            "scenario": "t", "dt": 0.0005, "steps": 10, "robots": [], "followers": followers,
            "leader": {"final_tracking_err": 0.0, "max_tracking_err": 0.0}, "links": [],
        });
        Point {
            latency_ms,
            loss: 0.0,
            seed,
            summary: (status != "failed").then(|| serde_json::from_value(summary).unwrap()),
            status,
            reason: String::new(),
            depth: vec![1; rms.len()],
        }
    }

    #[test]
    fn the_table_averages_over_seeds_and_followers_and_leaves_failed_runs_out() {
        let points = [
            point(0.0, 1, &[1.0, 3.0], "ok"),
            point(0.0, 2, &[2.0], "ok"),
            point(50.0, 1, &[10.0], "diverged"),
            point(50.0, 2, &[], "failed"),
        ];
        let table = sweep_table(&points);
        let rows: Vec<&str> = table.lines().collect();
        assert_eq!(rows.len(), 4, "{table}");
        assert!(
            rows[2].trim_start().starts_with("0 ms") && rows[2].ends_with(" 2.00"),
            "{table}"
        );
        assert!(
            rows[3].trim_start().starts_with("50 ms") && rows[3].ends_with(" 10.00"),
            "{table}"
        );
        assert!(any_failed(&points), "a failed run makes the sweep exit 1");
        assert!(!any_failed(&points[..3]), "a diverged run is a result");
    }

    #[test]
    fn latencies_take_a_unit_on_the_list_or_on_each_value() {
        let ms = |s: &str| {
            parse_latencies(s)
                .unwrap()
                .into_iter()
                .map(Dur::millis)
                .collect::<Vec<_>>()
        };
        assert_eq!(
            ms("0,10,50,100ms"),
            [Some(0.0), Some(10.0), Some(50.0), Some(100.0)]
        );
        assert_eq!(ms("0.01s,20ms"), [Some(10.0), Some(20.0)]);
        assert!(parse_latencies("-5ms").is_err());
        // The units of `formation run --latency`, steps included (issue 10).
        let steps = parse_latencies("0,40 steps").unwrap();
        assert_eq!(
            steps,
            [
                Dur::parse("0 steps").unwrap(),
                Dur::parse("40 steps").unwrap()
            ]
        );
        assert_eq!(steps[1].steps(0.0005), 40.0);
    }

    #[test]
    fn depth_counts_the_parents_up_to_the_leader() {
        assert_eq!(
            depths(&[None, Some(0), Some(1), Some(2), Some(0)]),
            vec![1, 2, 3, 1]
        );
    }
}
