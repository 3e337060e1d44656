//! `formation bench`: steps/s of the multi-process lockstep, beside the in-process run of the same
//! scenario and the plain iceoryx2 event lockstep of `../shared/ipc-baseline`, in one invocation.
//!
//! Absolute figures on a shared 2-core VM swing about 3x from hour to hour, so the table states
//! the ratio to the baseline measured in the same run, interleaved repetition by repetition.

use crate::process::{Placement, ProcessOptions, run_multi_process};
use crate::run::{RunOptions, run_in_process};
use crate::scenario::{self, Overrides};
use clap::Args;
use plant::process::StepTiming;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod memory;
mod scaling;
use std::time::Duration;

/// Arguments of `formation bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Team sizes to measure (robots, leader included) [default: 3,50,1000,10000, which covers
    /// every speed target of docs/benchmarks.md: a small team and 50 robots with one process per
    /// robot (against the baseline), 1,000 and 10,000 robots hosted (against the in-process run);
    /// with --scaling, 3,10,30,100,300,1000,3000,10000,30000,100000].
    #[arg(long, value_delimiter = ',')]
    pub robots: Vec<usize>,
    /// Simulated seconds per measurement (at dt = 0.5 ms: 2000 steps per second).
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Repetitions per configuration; the table shows medians.
    #[arg(long, default_value_t = 3)]
    pub reps: usize,
    /// The baseline's `ioxbench` binary [default: $TMPDIR/ipc-baseline-target/release/ioxbench,
    /// built from --baseline-src when missing].
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Source of the baseline, built with cargo when its binary is missing.
    #[arg(long, default_value = "../shared/ipc-baseline")]
    pub baseline_src: PathBuf,
    /// Robots hosted per agent process: a count or `auto` (one process per robot up to 64
    /// robots, then one agent process per CPU, as `formation run` does).
    #[arg(long, default_value = "auto")]
    pub agents_per_process: crate::process::Hosting,
    /// Where the processes run.
    #[arg(long, value_enum, default_value_t = Placement::Spread)]
    pub placement: Placement,
    /// Poll before blocking this long [us], yielding between polls (0: block at once).
    #[arg(long, default_value_t = crate::process::DEFAULT_SPIN_US)]
    pub spin_us: u64,
    /// How processes wake each other every step.
    #[arg(long, value_enum, default_value_t = crate::process::Wake::Futex)]
    pub wake: crate::process::Wake,
    /// Write every K-th step to the log (1 = full-rate logging; metrics always see every step)
    /// [default: 1 up to 64 robots, 100 above: full-rate logging of 1,000 robots would write
    /// 152 kB per step, about 0.8 GB/s, to the disk].
    #[arg(long)]
    pub log_every: Option<u64>,
    /// Measure how the cost grows with the team size instead: robot-steps/s and the memory of
    /// every process of the run at N = 3, 10, 30, ... 100,000 (or --robots), each way of running
    /// as its own `formation run` command; prints the table and draws `scaling.png`/`.svg` with
    /// `scaling.csv` into --out. `--seconds` caps each measurement's simulated time.
    #[arg(long)]
    pub scaling: bool,
    /// Where `--scaling` writes its figure and table.
    #[arg(long, default_value = "runs/bench-scaling")]
    pub out: PathBuf,
}

/// The bench's `--log-every` for `n` robots when none is given.
fn default_log_every(n: usize) -> u64 {
    if n <= 64 { 1 } else { 100 }
}

fn chain_toml(n: usize, seconds: f64) -> String {
    format!(
        "name = \"bench-chain-{n}\"\nduration = {seconds}\ndt = 0.0005\n\
         [leader]\npose = [400, 300, \"pi/2\"]\n\
         path = {{ kind = \"line\", x0 = 400, y0 = 300, theta0 = \"pi/2\", v = 5 }}\n\
         [formation]\nkind = \"chain\"\nfollowers = {}\nl_d = 60\nphi_d = \"pi\"\noffset = [40, -20, 0.3]\n\
         [saturation]\nv_max = 30\nw_max = 1.5\n",
        n.saturating_sub(1)
    )
}

fn baseline_bin(a: &BenchArgs) -> Option<PathBuf> {
    let bin = a.baseline.clone().unwrap_or_else(|| {
        std::env::temp_dir()
            .join("ipc-baseline-target")
            .join("release")
            .join("ioxbench")
    });
    if bin.exists() {
        return Some(bin);
    }
    let manifest = a.baseline_src.join("Cargo.toml");
    if !manifest.exists() {
        return None;
    }
    eprintln!(
        "building the baseline from {} ...",
        a.baseline_src.display()
    );
    let target = bin.parent()?.parent()?.to_path_buf();
    let ok = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["build", "--release", "--manifest-path"])
        .arg(&manifest)
        .env("CARGO_TARGET_DIR", &target)
        .status()
        .is_ok_and(|s| s.success());
    (ok && bin.exists()).then_some(bin)
}

/// Steps/s of the baseline lockstep with `n` agent processes, or None when it cannot run.
fn run_baseline(bin: &Path, n: usize, steps: u64) -> Option<f64> {
    run_baseline_within(bin, n, steps, baseline_deadline(n, steps)).map(|b| b.steps_per_s)
}

/// A deadline generous for the baseline's speed: it has no timeouts, and its event lockstep can
/// lose a wake-up and hang for ever (seen here once in a few hundred runs).
fn baseline_deadline(n: usize, steps: u64) -> Duration {
    Duration::from_secs(30) + Duration::from_micros(20 * steps * n as u64)
}

/// What one run of the baseline measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BaselineRun {
    /// Its own figure [steps/s].
    pub(crate) steps_per_s: f64,
    /// The command from start to exit.
    pub(crate) wall: Duration,
    /// The largest summed `Pss` of its processes ([`memory::watch`]) [bytes].
    pub(crate) peak_bytes: u64,
}

/// [`run_baseline`] with its deadline given, and its memory sampled: after the deadline its whole
/// process group is killed and the repetition has no baseline figure.
pub(crate) fn run_baseline_within(
    bin: &Path,
    n: usize,
    steps: u64,
    deadline: Duration,
) -> Option<BaselineRun> {
    use std::os::unix::process::CommandExt;
    let prefix = format!("fmbase_{}_", std::process::id());
    let mut child = std::process::Command::new(bin)
        .args(["lockstep", &n.to_string(), &steps.to_string(), "event"])
        .env("IOX_STUDY_PREFIX", &prefix)
        .stdout(std::process::Stdio::piped())
        .process_group(0)
        .spawn()
        .ok()?;
    let mut stdout = child.stdout.take()?;
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut stdout, &mut text);
        text
    });
    let watched = memory::watch(&mut child, deadline, Duration::from_millis(200));
    if !watched.finished {
        // The group is the baseline's own (process_group(0) above), so its agents go too.
        if let Some(pid) = rustix::process::Pid::from_raw(child.id() as i32) {
            let _ = rustix::process::kill_process_group(pid, rustix::process::Signal::KILL);
        }
        let _ = child.wait();
        eprintln!(
            "warning: the baseline (N = {n}) made no end within {deadline:?} and was killed \
             (its event lockstep can lose a wake-up); this repetition has no baseline figure"
        );
    }
    let text = reader.join().unwrap_or_default();
    // The baseline leaves its global management segment behind; it is not ours to keep.
    crate::process::remove_files_with_prefix(&prefix);
    if !watched.finished {
        return None;
    }
    let steps_per_s = text
        .split_whitespace()
        .find_map(|w| w.strip_prefix("steps/s="))
        .and_then(|v| v.parse().ok())?;
    Some(BaselineRun {
        steps_per_s,
        wall: watched.wall,
        peak_bytes: watched.peak_bytes,
    })
}

/// The medians of one robot count's repetitions [steps/s, us].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Row {
    n: usize,
    /// Agent processes of the multi-process run.
    processes: usize,
    /// Its `--log-every`.
    log_every: u64,
    multi: f64,
    p50_us: f64,
    p99_us: f64,
    in_process: f64,
    /// NaN when the baseline did not run (it starts one process per robot).
    baseline: f64,
}

/// The Markdown table `formation bench` prints.
fn table(rows: &[Row]) -> String {
    use std::fmt::Write as _;
    let mut t = String::from(
        "| robots | agent processes | log every | multi-process steps/s | M robot-steps/s | \
         us/step p50 | us/step p99 | in-process steps/s | baseline steps/s | multi / baseline | \
         multi / in-process |\n\
         |---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        // The baseline cannot run every size (it starts one process per robot): say so.
        let (b, ratio) = if r.baseline.is_nan() {
            ("n/a".to_string(), "n/a".to_string())
        } else {
            (
                format!("{:.0}", r.baseline),
                format!("{:.2}", r.multi / r.baseline),
            )
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {:.0} | {:.2} | {:.1} | {:.1} | {:.0} | {b} | {ratio} | {:.4} |",
            r.n,
            r.processes,
            r.log_every,
            r.multi,
            r.multi * r.n as f64 / 1e6,
            r.p50_us,
            r.p99_us,
            r.in_process,
            r.multi / r.in_process
        );
    }
    t
}

/// The middle value (the upper of the two middle ones for an even count); NaN for none.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs the benchmark and prints its table.
pub fn main(a: &BenchArgs) -> ExitCode {
    let base = baseline_bin(a);
    if a.scaling {
        return scaling::main(a, base.as_deref());
    }
    if base.is_none() {
        eprintln!(
            "note: baseline not found (give --baseline or --baseline-src); its column stays empty"
        );
    }
    // Removed when it drops, also on the early error returns below.
    let tmp_guard = match tempfile::Builder::new()
        .prefix("formation-bench-")
        .tempdir()
    {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: cannot create a temporary folder: {e}");
            return ExitCode::FAILURE;
        }
    };
    let tmp = tmp_guard.path();
    let mut rows = Vec::new();
    let robots = if a.robots.is_empty() {
        &[3, 50, 1000, 10_000][..]
    } else {
        &a.robots
    };
    for &n in robots {
        match measure(a, n, base.as_deref(), tmp) {
            Ok(r) => rows.push(r),
            Err(code) => return code,
        }
    }
    drop(tmp_guard);
    print!("{}", table(&rows));
    ExitCode::SUCCESS
}

/// Measures one team size: `a.reps` repetitions of the multi-process run, the in-process run and
/// (with one process per robot) the baseline, interleaved; their medians.
fn measure(
    a: &BenchArgs,
    n: usize,
    base: Option<&Path>,
    tmp: &std::path::Path,
) -> Result<Row, ExitCode> {
    let text = chain_toml(n, a.seconds);
    let loaded = scenario::load_str("bench", &text, &Overrides::default()).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })?;
    let steps = loaded.spec.steps;
    let log_every = a.log_every.unwrap_or_else(|| default_log_every(n)).max(1);
    let opts = RunOptions {
        out: tmp.join(format!("n{n}")),
        log_every,
        quiet: true,
        plots: false,
        realtime: None,
        view: None,
        priority: "normal",
    };
    let per_process = a.agents_per_process.per_process(n);
    let (mut multi, mut p50, mut p99, mut inproc, mut baseline) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for rep in 0..a.reps {
        eprintln!("N = {n}: repetition {} of {}", rep + 1, a.reps);
        let t = multi_process(a, &loaded, &opts, &tmp.join(format!("timing-{n}.json")))?;
        multi.push(t.steps_per_s);
        p50.push(t.p50_us);
        p99.push(t.p99_us);
        match run_in_process(&loaded, &opts, &|| false) {
            Ok(r) => inproc.push(steps as f64 / r.wall.as_secs_f64()),
            Err(e) => {
                eprintln!("error: in-process run of N = {n}: {e}");
                return Err(ExitCode::FAILURE);
            }
        }
        // The baseline starts one process per robot and cannot host several: it is only
        // comparable (and only feasible) with one process per robot.
        if per_process == 1
            && let Some(b) = base
            && let Some(s) = run_baseline(b, n, steps)
        {
            baseline.push(s);
        }
    }
    Ok(Row {
        n,
        processes: n.div_ceil(per_process),
        log_every,
        multi: median(&mut multi),
        p50_us: median(&mut p50),
        p99_us: median(&mut p99),
        in_process: median(&mut inproc),
        baseline: median(&mut baseline),
    })
}

/// One multi-process run with the plant's step timing written to `timing`, and that timing.
fn multi_process(
    a: &BenchArgs,
    loaded: &scenario::Loaded,
    opts: &RunOptions,
    timing: &std::path::Path,
) -> Result<StepTiming, ExitCode> {
    let popts = ProcessOptions {
        agents_per_process: a.agents_per_process,
        timing_path: Some(timing.to_path_buf()),
        step_deadline: Duration::from_secs(5),
        placement: a.placement,
        spin_us: Some(a.spin_us),
        wake: a.wake,
        ..ProcessOptions::default()
    };
    if let Err(e) = run_multi_process(loaded, opts, &popts, &|| false) {
        eprintln!(
            "error: multi-process run of N = {}: {e}",
            loaded.spec.robots()
        );
        return Err(ExitCode::FAILURE);
    }
    std::fs::read_to_string(timing)
        .ok()
        .and_then(|s| serde_json::from_str::<StepTiming>(&s).ok())
        .ok_or_else(|| {
            eprintln!(
                "error: the plant wrote no step timing to {}",
                timing.display()
            );
            ExitCode::FAILURE
        })
}

#[cfg(test)]
mod tests {
    use super::{Row, median, run_baseline_within, table};

    #[test]
    fn the_median_is_the_middle_repetition_and_nan_for_none() {
        assert_eq!(median(&mut [5300.0, 4100.0, 5100.0]), 5100.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 3.0);
        assert!(median(&mut []).is_nan());
    }

    #[test]
    fn the_table_gives_the_ratios_and_says_n_a_without_a_baseline() {
        let row = |n, processes, baseline| Row {
            n,
            processes,
            log_every: if n > 64 { 100 } else { 1 },
            multi: 5200.0,
            p50_us: 180.04,
            p99_us: 420.0,
            in_process: 52000.0,
            baseline,
        };
        let t = table(&[row(50, 50, 1625.0), row(1000, 2, f64::NAN)]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 4, "{t}");
        assert!(
            lines[0]
                .starts_with("| robots | agent processes | log every | multi-process steps/s |"),
            "{t}"
        );
        assert_eq!(
            lines[2],
            "| 50 | 50 | 1 | 5200 | 0.26 | 180.0 | 420.0 | 52000 | 1625 | 3.20 | 0.1000 |"
        );
        assert_eq!(
            lines[3],
            "| 1000 | 2 | 100 | 5200 | 5.20 | 180.0 | 420.0 | 52000 | n/a | n/a | 0.1000 |"
        );
    }

    #[test]
    fn the_log_is_full_rate_up_to_64_robots_and_every_100th_step_above() {
        assert_eq!(super::default_log_every(3), 1);
        assert_eq!(super::default_log_every(64), 1);
        assert_eq!(super::default_log_every(65), 100);
        assert_eq!(super::default_log_every(10_000), 100);
    }
    use std::time::{Duration, Instant};

    /// A stand-in baseline: prints a figure, or hangs with a child of its own.
    fn script(dir: &std::path::Path, body: &str) -> std::path::PathBuf {
        use std::os::unix::fs::PermissionsExt;
        let p = dir.join("ioxbench");
        std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
        p
    }

    #[test]
    fn a_baseline_figure_is_read_from_its_output() {
        let dir = tempfile::tempdir().unwrap();
        let bin = script(dir.path(), "echo \"lockstep n=$2 steps/s=1234.5\"");
        let got = run_baseline_within(&bin, 3, 100, Duration::from_secs(20));
        assert_eq!(got.map(|b| b.steps_per_s), Some(1234.5));
    }

    #[test]
    fn a_hung_baseline_is_killed_with_its_children_at_the_deadline() {
        let dir = tempfile::tempdir().unwrap();
        let pid_file = dir.path().join("child.pid");
        let bin = script(
            dir.path(),
            &format!("sleep 1000 & echo $! > {}\nwait", pid_file.display()),
        );
        // On a loaded machine the script may not have written its child's pid by the deadline:
        // then try again with a longer one, so the test never depends on how fast a shell starts.
        let mut deadline = Duration::from_millis(500);
        let child: i32 = loop {
            let (tx, rx) = std::sync::mpsc::channel();
            let b = bin.clone();
            std::thread::spawn(move || {
                let _ = tx.send(run_baseline_within(&b, 3, 100, deadline));
            });
            // A watchdog, not a speed check: a hung baseline must not hang its caller.
            let got = rx
                .recv_timeout(deadline + Duration::from_mins(2))
                .expect("run_baseline_within did not return after its deadline");
            assert_eq!(got, None);
            if let Ok(s) = std::fs::read_to_string(&pid_file)
                && let Ok(pid) = s.trim().parse()
            {
                break pid;
            }
            assert!(
                deadline < Duration::from_mins(1),
                "the baseline never wrote its child's pid"
            );
            deadline *= 2;
        };
        // Gone, or a zombie waiting for init: either way no longer running.
        let start = Instant::now();
        loop {
            let stat = std::fs::read_to_string(format!("/proc/{child}/stat")).unwrap_or_default();
            let state = stat.rsplit(") ").next().and_then(|r| r.chars().next());
            if matches!(state, None | Some('Z' | 'X')) {
                break;
            }
            assert!(
                start.elapsed() < Duration::from_mins(1),
                "the baseline's child {child} survived: {stat}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}
