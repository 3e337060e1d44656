//! `formation bench --scaling`: how a run's speed and memory grow with the team size, each way of
//! running measured as its own command, so that its memory is that of its own processes.
//!
//! For each team size `N` and way of running, one `formation run` of the bench's chain (dynamic
//! level) runs `S = clamp(BUDGET / N, MIN_STEPS, seconds / dt)` steps with its figures off. Its
//! stepping rate is `N S / t_step` [robot-steps/s], where `t_step` is the run's own "steps in"
//! figure (step 0 to the last step); its whole-command rate is `N S / t_cmd`, `t_cmd` from start
//! to exit; their difference `t_cmd - t_step` is its fixed cost (start-up and shutdown). Memory
//! is the largest summed `Pss` of its processes ([`super::memory::watch`]).
//!
//! The compute limit is the fastest in-process rate seen (one CPU doing everything, fixed costs
//! amortised), and that times the CPUs: no way of running can beat the second.

use super::memory::{Watched, watch};
use super::{BenchArgs, median, run_baseline_within};
use crate::plot::scaling::{Figure, Line};
use std::path::Path;
use std::process::{Command, ExitCode, Stdio};
use std::time::Duration;

/// The team sizes of the figure when `--robots` gives none.
pub const SIZES: [usize; 10] = [3, 10, 30, 100, 300, 1000, 3000, 10_000, 30_000, 100_000];

/// Robot-steps each measurement aims at: about 2 s of stepping at 5 M robot-steps/s.
pub const BUDGET: u64 = 10_000_000;

/// The fewest steps a measurement takes, however large the team.
pub const MIN_STEPS: u64 = 200;

/// Largest team run with one process per robot (and by the baseline, which can do no other).
pub const PER_ROBOT_MAX: usize = 200;

/// The bench chain's step [s].
const DT: f64 = 0.0005;

/// A way of running a team.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Way {
    /// Multi-process with `--agents-per-process auto`, as `formation run` does by default.
    Hosted,
    /// Multi-process with one agent process per robot.
    PerRobot,
    /// The whole loop in one process.
    InProcess,
    /// The plain iceoryx2 event lockstep of `../shared/ipc-baseline` (no dynamics, no control).
    Baseline,
}

impl Way {
    /// Every way, in the order of the table and the legend.
    pub const ALL: [Way; 4] = [Way::Hosted, Way::PerRobot, Way::InProcess, Way::Baseline];

    /// Its name in the table and the figure.
    pub fn label(self) -> &'static str {
        match self {
            Way::Hosted => "multi-process, auto hosting",
            Way::PerRobot => "one process per robot",
            Way::InProcess => "in-process",
            Way::Baseline => "plain iceoryx2 lockstep",
        }
    }

    /// Its key in `scaling.csv`.
    pub fn key(self) -> &'static str {
        match self {
            Way::Hosted => "hosted",
            Way::PerRobot => "per-robot",
            Way::InProcess => "in-process",
            Way::Baseline => "baseline",
        }
    }

    /// Whether it runs a team of `n`.
    pub fn runs(self, n: usize) -> bool {
        match self {
            Way::Hosted | Way::InProcess => true,
            Way::PerRobot | Way::Baseline => n <= PER_ROBOT_MAX,
        }
    }
}

/// One measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// How it ran.
    pub way: Way,
    /// Robots, leader included.
    pub n: usize,
    /// Processes besides the orchestrator (0 in-process; the baseline's agents and its own).
    pub processes: usize,
    /// Steps run.
    pub steps: u64,
    /// Stepping time, step 0 to the last [s].
    pub stepping_s: f64,
    /// The whole command, start to exit [s].
    pub whole_s: f64,
    /// The largest summed `Pss` of its processes [bytes].
    pub peak_bytes: u64,
}

impl Point {
    /// Robot-steps per second of stepping.
    pub fn rate(&self) -> f64 {
        self.n as f64 * self.steps as f64 / self.stepping_s
    }

    /// Robot-steps per second of the whole command.
    pub fn whole_rate(&self) -> f64 {
        self.n as f64 * self.steps as f64 / self.whole_s
    }
}

/// Steps of a measurement of `n` robots when none may exceed `max_steps`.
pub fn steps_for(n: usize, max_steps: u64) -> u64 {
    let max_steps = max_steps.max(1);
    (BUDGET / n.max(1) as u64).clamp(MIN_STEPS.min(max_steps), max_steps)
}

/// `--log-every` of a measurement of `n` robots when the bench is given none: every step up to
/// 64 robots, every 100th up to 10,000, every 1,000th above (what a run of that size would use).
pub fn log_every_for(n: usize) -> u64 {
    match n {
        0..=64 => 1,
        65..=10_000 => 100,
        _ => 1000,
    }
}

/// The stepping time of a run from its last line, "`S` steps in `T` s (`R` steps/s)" [s]:
/// `S / R` when `R` (a whole number) has at least three digits, else `T` (two decimals, and then
/// at least 2 s, since a measurement takes at least [`MIN_STEPS`] steps), whichever is precise
/// to 0.5 % or better.
pub fn stepping_seconds(stderr: &str) -> Option<f64> {
    let line = stderr.lines().rev().find(|l| l.contains(" steps in "))?;
    let mut words = line.split_whitespace();
    let steps: f64 = words.next()?.parse().ok()?;
    let t: f64 = words.nth(2)?.parse().ok()?;
    let rate: Option<f64> = words
        .nth(1)
        .and_then(|w| w.trim_start_matches('(').parse().ok());
    match rate {
        Some(r) if r >= 100.0 => Some(steps / r),
        _ => (t > 0.0).then_some(t),
    }
}

/// Runs `cmd` to its end with its memory sampled; its stderr and what [`watch`] saw.
fn sampled(mut cmd: Command, deadline: Duration) -> Option<(String, Watched)> {
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .ok()?;
    let mut stderr = child.stderr.take()?;
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut text);
        text
    });
    let watched = watch(&mut child, deadline, Duration::from_millis(200));
    if !watched.finished {
        // SIGINT: the run stops cleanly and removes its shared memory and processes.
        if let Some(pid) = rustix::process::Pid::from_raw(child.id() as i32) {
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::INT);
        }
    }
    let status = child.wait().ok()?;
    let text = reader.join().unwrap_or_default();
    if !watched.finished || !status.success() {
        eprintln!("warning: a measurement failed ({status}); its point is left out:\n{text}");
        return None;
    }
    Some((text, watched))
}

/// One `formation run` of `n` robots over `steps` steps, run as `way`.
fn measure_run(way: Way, n: usize, steps: u64, log_every: u64, tmp: &Path) -> Option<Point> {
    let file = tmp.join(format!("chain-{n}.toml"));
    std::fs::write(&file, super::chain_toml(n, steps as f64 * DT)).ok()?;
    let mut cmd = Command::new(std::env::current_exe().ok()?);
    cmd.arg("run")
        .arg(&file)
        .arg("--out")
        .arg(tmp.join(format!("run-{n}")))
        .args(["--overwrite", "--no-plots", "--log-every"])
        .arg(log_every.to_string());
    let processes = match way {
        Way::InProcess => {
            cmd.arg("--in-process");
            0
        }
        Way::PerRobot => {
            cmd.args(["--agents-per-process", "1"]);
            n + 1
        }
        _ => n.div_ceil(crate::process::Hosting::Auto.per_process(n)) + 1,
    };
    let deadline = Duration::from_mins(2) + Duration::from_micros(steps * n as u64);
    let (stderr, w) = sampled(cmd, deadline)?;
    let stepping_s = stepping_seconds(&stderr)?;
    Some(Point {
        way,
        n,
        processes,
        steps,
        stepping_s,
        whole_s: w.wall.as_secs_f64(),
        peak_bytes: w.peak_bytes,
    })
}

/// One measurement of `way` at `n` robots, or `None` when it does not run that size or failed.
fn measure(
    way: Way,
    n: usize,
    steps: u64,
    log_every: u64,
    base: Option<&Path>,
    tmp: &Path,
) -> Option<Point> {
    if !way.runs(n) {
        return None;
    }
    if way != Way::Baseline {
        return measure_run(way, n, steps, log_every, tmp);
    }
    let b = run_baseline_within(base?, n, steps, super::baseline_deadline(n, steps))?;
    let stepping_s = steps as f64 / b.steps_per_s;
    Some(Point {
        way,
        n,
        processes: n + 1,
        steps,
        stepping_s,
        whole_s: b.wall.as_secs_f64(),
        peak_bytes: b.peak_bytes,
    })
}

/// The median of `reps` measurements (by stepping rate; its memory the largest seen).
fn median_point(mut reps: Vec<Point>) -> Option<Point> {
    if reps.is_empty() {
        return None;
    }
    let peak = reps.iter().map(|p| p.peak_bytes).max().unwrap_or(0);
    let mut rates: Vec<f64> = reps.iter().map(Point::rate).collect();
    let mid = median(&mut rates);
    reps.sort_by(|a, b| (a.rate() - mid).abs().total_cmp(&(b.rate() - mid).abs()));
    let mut p = reps[0];
    p.peak_bytes = peak;
    Some(p)
}

/// The Markdown table of the points.
pub fn table(points: &[Point]) -> String {
    use std::fmt::Write as _;
    let mut t = String::from(
        "| robots | way | processes | steps | M robot-steps/s | whole command M robot-steps/s | \
         fixed cost [s] | memory [MiB] | per robot [kB] |\n\
         |---:|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for p in points {
        let mib = p.peak_bytes as f64 / f64::from(1 << 20);
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.2} | {mib:.1} | {:.1} |",
            p.n,
            p.way.label(),
            p.processes,
            p.steps,
            p.rate() / 1e6,
            p.whole_rate() / 1e6,
            p.whole_s - p.stepping_s,
            p.peak_bytes as f64 / 1e3 / p.n as f64,
        );
    }
    t
}

/// The points as CSV, one row per measurement, the way by its [`Way::key`].
pub fn csv(points: &[Point]) -> String {
    use std::fmt::Write as _;
    let mut t = String::from(
        "robots,way,processes,steps,stepping_s,whole_s,robot_steps_per_s,whole_robot_steps_per_s,peak_pss_bytes\n",
    );
    for p in points {
        let _ = writeln!(
            t,
            "{},{},{},{},{},{},{},{},{}",
            p.n,
            p.way.key(),
            p.processes,
            p.steps,
            p.stepping_s,
            p.whole_s,
            p.rate(),
            p.whole_rate(),
            p.peak_bytes
        );
    }
    t
}

/// The figure of the points: one line per way, and the compute limit on one and on `cpus` CPUs
/// (rates in millions of robot-steps/s, memory in MiB).
pub fn figure(points: &[Point], cpus: usize) -> Figure {
    let line = |way: Way, value: fn(&Point) -> f64| Line {
        label: way.label().to_owned(),
        points: points
            .iter()
            .filter(|p| p.way == way)
            .map(|p| (p.n as f64, value(p)))
            .collect(),
    };
    let lines = |value: fn(&Point) -> f64| -> Vec<Line> {
        Way::ALL
            .iter()
            .map(|&w| line(w, value))
            .filter(|l| !l.points.is_empty())
            .collect()
    };
    let best = points
        .iter()
        .filter(|p| p.way == Way::InProcess)
        .map(Point::rate)
        .fold(f64::NAN, f64::max);
    let limits = if best.is_finite() {
        vec![
            (
                "compute limit, 1 CPU (best in-process)".to_owned(),
                best / 1e6,
            ),
            (
                format!("compute limit, {cpus} CPUs"),
                best / 1e6 * cpus.max(1) as f64,
            ),
        ]
    } else {
        Vec::new()
    };
    Figure {
        rate: lines(|p| p.rate() / 1e6),
        memory: lines(|p| p.peak_bytes as f64 / f64::from(1 << 20)),
        limits,
    }
}

/// Runs the scaling benchmark: prints its table, writes `scaling.csv` and draws the figure.
pub fn main(a: &BenchArgs, base: Option<&Path>) -> ExitCode {
    let Ok(tmp) = tempfile::Builder::new()
        .prefix("formation-scaling-")
        .tempdir()
    else {
        eprintln!("error: cannot create a temporary folder");
        return ExitCode::FAILURE;
    };
    let sizes = if a.robots.is_empty() {
        &SIZES[..]
    } else {
        &a.robots
    };
    let max_steps = (a.seconds / DT).round().max(1.0) as u64;
    let mut points = Vec::new();
    for &n in sizes {
        let steps = steps_for(n, max_steps);
        let log_every = a.log_every.unwrap_or_else(|| log_every_for(n)).max(1);
        for way in Way::ALL {
            if !way.runs(n) || (way == Way::Baseline && base.is_none()) {
                continue;
            }
            let reps: Vec<Point> = (0..a.reps.max(1))
                .filter_map(|rep| {
                    eprintln!(
                        "N = {n}, {}: {steps} steps, repetition {} of {}",
                        way.label(),
                        rep + 1,
                        a.reps.max(1)
                    );
                    measure(way, n, steps, log_every, base, tmp.path())
                })
                .collect();
            points.extend(median_point(reps));
        }
    }
    print!("{}", table(&points));
    write_outputs(&a.out, &points)
}

/// `scaling.csv`, `scaling.png` and `scaling.svg` into `out`.
fn write_outputs(out: &Path, points: &[Point]) -> ExitCode {
    let cpus = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let written = std::fs::create_dir_all(out)
        .map_err(|e| (out.to_path_buf(), e.to_string()))
        .and_then(|()| {
            let path = out.join("scaling.csv");
            std::fs::write(&path, csv(points)).map_err(|e| (path, e.to_string()))
        })
        .and_then(|()| crate::plot::scaling::draw(out, &figure(points, cpus)));
    match written {
        Ok(()) => {
            eprintln!(
                "wrote scaling.csv, scaling.png and scaling.svg into {}",
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err((path, message)) => {
            eprintln!("error: {}: {message}", path.display());
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(way: Way, n: usize, stepping_s: f64) -> Point {
        Point {
            way,
            n,
            processes: 3,
            steps: 1000,
            stepping_s,
            whole_s: stepping_s + 0.5,
            peak_bytes: 10 << 20,
        }
    }

    #[test]
    fn measurements_take_the_budget_within_their_bounds() {
        assert_eq!(steps_for(3, 10_000), 10_000);
        assert_eq!(steps_for(1000, 20_000), 10_000);
        assert_eq!(steps_for(100_000, 20_000), MIN_STEPS);
        assert_eq!(steps_for(100_000, 50), 50, "the cap wins over the minimum");
        assert_eq!(log_every_for(64), 1);
        assert_eq!(log_every_for(10_000), 100);
        assert_eq!(log_every_for(100_000), 1000);
    }

    #[test]
    fn the_stepping_time_is_read_from_the_runs_last_line() {
        let err = "progress...\n2000 steps in 53.84 s (37 steps/s), figures in 1.10 s; wrote x\n";
        assert_eq!(stepping_seconds(err), Some(53.84));
        let fast = "10000 steps in 0.12 s (80000 steps/s); wrote x";
        assert_eq!(
            stepping_seconds(fast),
            Some(0.125),
            "the rate is the precise figure"
        );
        assert_eq!(stepping_seconds("10 steps in 0.00 s (1 steps/s)"), None);
        assert_eq!(stepping_seconds("no such line"), None);
    }

    #[test]
    fn the_rates_and_the_compute_limit_follow_from_the_points() {
        let pts = [
            point(Way::InProcess, 1000, 1.0),
            point(Way::InProcess, 10_000, 4.0),
            point(Way::Hosted, 1000, 0.5),
        ];
        assert_eq!(pts[0].rate(), 1e6);
        assert_eq!(pts[2].whole_rate(), 1e6);
        let f = figure(&pts, 2);
        assert_eq!(
            f.limits[0].1, 2.5,
            "the best in-process rate [M robot-steps/s]"
        );
        assert_eq!(f.limits[1].1, 5.0, "times the CPUs");
        assert_eq!(f.rate.len(), 2, "a line per way that ran");
        assert_eq!(f.rate[0].label, Way::Hosted.label());
        assert_eq!(f.memory[1].points, vec![(1000.0, 10.0), (10_000.0, 10.0)]);
        let t = table(&pts);
        assert!(
            t.contains("| 10000 | in-process | 3 | 1000 | 2.500 | 2.222 | 0.50 | 10.0 | 1.0 |"),
            "{t}"
        );
    }

    #[test]
    fn the_median_point_keeps_the_largest_memory() {
        let mut a = point(Way::Hosted, 10, 1.0);
        let mut b = point(Way::Hosted, 10, 2.0);
        let c = point(Way::Hosted, 10, 4.0);
        a.peak_bytes = 5;
        b.peak_bytes = 7;
        let m = median_point(vec![a, b, c]).expect("three points");
        assert_eq!(m.stepping_s, 2.0);
        assert_eq!(m.peak_bytes, 10 << 20);
        assert!(median_point(Vec::new()).is_none());
    }

    #[test]
    fn per_robot_ways_stop_at_their_bound() {
        assert!(Way::PerRobot.runs(PER_ROBOT_MAX));
        assert!(!Way::Baseline.runs(PER_ROBOT_MAX + 1));
        assert!(Way::Hosted.runs(1_000_000));
    }
}
