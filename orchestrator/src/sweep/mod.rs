//! `formation sweep`: a grid of runs of one scenario, any field or run option an axis, run
//! `--jobs` at a time into `sweep.csv` and figures.
//!
//! Each grid point is an ordinary run (its own folder under `DIR/runs/`). The rows of
//! `sweep.csv` are one per (run, follower). Every point's scenario is resolved and validated
//! before the first run starts.
//!
//! Layout: `experiment` (the experiment file), `plan` (what a sweep runs, from the command line
//! or an experiment, and its resolved experiment), `axes` (the axes and their grid), `jobs`
//! (each point's scenario, run options and hash), `folder` (the sweep folder, complete-or-absent
//! run folders, resuming), `execute` (running the jobs, stopping on a signal), `tidy` (the typed
//! table and its CSV), `parquet` (`sweep.parquet`), `table` (the JSON and the printed table),
//! `replot` (`formation sweep plot`: the figures again from `sweep.parquet`).

mod axes;
mod execute;
mod experiment;
mod fanout;
mod folder;
mod jobs;
mod parquet;
mod plan;
mod replot;
mod table;
pub(crate) mod tidy;

use crate::record::sweep_point::Point;
use axes::{Axis, Grid};
use clap::{Args, Subcommand};
use jobs::{Base, Job};
use plan::{Plan, Settings};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

pub use replot::PlotArgs;
pub use table::{sweep_csv, sweep_json, sweep_table};
pub use tidy::{Table, Ty, Val};

/// `--jobs`: a count >= 1.
fn positive(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("{s:?} is not a count >= 1")),
    }
}

/// What `formation sweep` does besides running a grid.
#[derive(Debug, Subcommand)]
pub enum SweepCmd {
    /// Draw a sweep's figures again from its table (DIR/sweep.parquet), over any of its axes
    /// and for any metric: `formation sweep plot DIR --x AXIS [--y AXIS] [--metric NAME]`.
    Plot(PlotArgs),
}

/// Arguments of `formation sweep`.
#[derive(Debug, Args)]
#[command(
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    disable_help_subcommand = true
)]
#[command(after_help = "AXES:
  --vary FIELD=V1,V2,...   any field of the scenario in the dotted form of its TOML, or a run
                           option; repeatable. Values read like the TOML: 0.5, 3, \"pi/2\", 10ms.
    fields:       gains.unified.c1  network.jitter.std  network.loss.p_gb  formation.followers
                  formation.l_d  saturation.v_max  followers[2].l_d  robot.mass  scheme  level
                  dt  duration  ...
    run options:  latency  loss  jitter  stale  seed  agents-per-process
                  (seed takes ranges: seed=0..30)
  The grid is the product of the axes, the last one fastest; --zip A,B pairs two axes (or more)
  of equal length. --latency, --loss and --seeds are shorthands of --vary latency=, loss=, seed=0..N.
  Without --vary the grid is --latency x --loss x --seeds with their defaults.

EXAMPLES:
  formation sweep chain-100 --vary formation.followers=10,30,100 --vary latency=0,20,50ms
  formation sweep paper-triangle --vary gains.unified.c1=0.25,0.5,1,2 --seeds 5
  formation sweep triangle-lossy --vary stale=hold,predict --vary network.loss.p=0.1,0.3 --seeds 10
  formation sweep paper-line --vary dt=0.001,0.0005 --vary duration=50,100 --zip dt,duration

FIGURES:
  OUT/sweep-heatmap, sweep-lines and sweep-chain (.png, .svg) show rms_err_l against the first
  axis with more than one value (x; numbers on a numeric axis, text as categories), one line
  per value of the second (y): per seed the mean over followers, the median line and min-max
  shade over seeds; the heat map x by y; the chain figure by depth, for a tree of depth >= 3.
  formation sweep plot OUT                                 draw them again from OUT/sweep.parquet
  formation sweep plot OUT --x formation.followers --y stale --metric rms_err_phi
  formation sweep plot OUT --x latency --metric settling_time_s --figure-size column
  (formation sweep plot --help lists the options)

EXPERIMENTS:
  formation sweep experiments/chain-scale.toml   a sweep in a file: a [sweep] table (scenario,
  seeds, duration, jobs, in_process, log_every, out, zip) and [[sweep.axis]] tables (name,
  values). Every sweep writes its resolved experiment to OUT/experiment.toml, which runs it again.

RESUMING:
  Each run's folder appears in OUT/runs/ once complete. Stopped (Ctrl-C, SIGTERM, SIGHUP), the
  sweep lets the runs in flight stop cleanly, writes the table of what finished and exits
  128 + n; the same command again reuses every finished run of the same resolved scenario and
  runs the rest. --fresh starts over.

MANY MACHINES:
  python -m formation.distributed EXPERIMENT --scheduler tcp://HOST:8786 --out DIR   on Dask
  formation sweep EXPERIMENT --out DIR --plan        the runs, as JSON lines
  formation sweep EXPERIMENT --out DIR --only 3,7    one task: those runs, into DIR/runs/
  formation sweep EXPERIMENT --out DIR --collect     sweep.csv of the finished runs
  DIR is a folder every machine sees (a shared file system).")]
pub struct SweepArgs {
    /// `plot`: the figures of a finished sweep again (see FIGURES below).
    #[command(subcommand)]
    pub command: Option<SweepCmd>,
    /// A shipped scenario name, a TOML scenario file, or an experiment file (a TOML file with a
    /// [sweep] table; see EXPERIMENTS below).
    #[arg(required = true)]
    pub scenario: Option<String>,
    /// An axis: FIELD=V1,V2,... (see AXES below). Repeatable.
    #[arg(long, value_name = "FIELD=V1,V2,...")]
    pub vary: Vec<String>,
    /// Axes whose values pair one to one instead of multiplying: A,B. Repeatable.
    #[arg(long, value_name = "A,B")]
    pub zip: Vec<String>,
    /// Latencies, with a unit on the list or on each value: `0,10,50,100ms` [default without
    /// --vary: 0,10,50,100ms].
    #[arg(long, allow_hyphen_values = true)]
    pub latency: Option<String>,
    /// Bernoulli loss probabilities: `0,0.1,0.3` [default without --vary: 0,0.1,0.3].
    #[arg(long, allow_hyphen_values = true)]
    pub loss: Option<String>,
    /// Repetitions with seeds 0..N at every grid point [default: 3 without --vary, else 1].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: Option<u64>,
    /// Runs at a time [default: 1; each multi-process run already uses every core].
    #[arg(long, value_parser = positive)]
    pub jobs: Option<usize>,
    /// Output folder: sweep.csv, experiment.toml, plots, and one folder per run under runs/
    /// [default: runs/sweep].
    #[arg(long)]
    pub out: Option<PathBuf>,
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
    /// Write every K-th step to each run's log (metrics always use every step) [default: 100].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub log_every: Option<u64>,
    /// Refuse a grid of more runs than this.
    #[arg(long, default_value_t = 10_000)]
    pub max_runs: usize,
    /// Start over: remove the folder's earlier runs and tables instead of resuming.
    #[arg(long)]
    pub fresh: bool,
    /// Use an --out folder that holds another run's or sweep's files, removing them first.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the grid on stdout as JSON: one object per run (every axis, seed, run, status,
    /// reason, summary).
    #[arg(long)]
    pub json: bool,
    /// Run nothing: list the grid's runs on stdout, one JSON object per line (index, name,
    /// hash, done), for a driver that hands them out (see MANY MACHINES).
    #[arg(long, conflicts_with_all = ["only", "collect", "fresh"])]
    pub plan: bool,
    /// Run only these grid points (indices of --plan: 3 or 0,5,7), unless finished, and write
    /// no table: one task of a sweep spread over many machines.
    #[arg(long, value_delimiter = ',', value_name = "I,J,...", conflicts_with_all = ["collect", "fresh"])]
    pub only: Vec<usize>,
    /// Run nothing: write the tables and figures of the runs finished in --out (exit 1 while
    /// some are missing).
    #[arg(long, conflicts_with = "fresh")]
    pub collect: bool,
}

/// Parses `0,10,50,100ms` or `0,40 steps` (a unit at the end applies to every bare number);
/// every latency must be >= 0.
pub fn parse_latencies(s: &str) -> Result<Vec<crate::scenario::Dur>, String> {
    match Axis::parse("latency", s)
        .map_err(|e| format!("--latency: {e}"))?
        .values
    {
        axes::Values::Latency(v) => Ok(v),
        _ => unreachable!("the latency axis holds durations"),
    }
}

/// The grid of `plan` and every point's job, all checked before any process starts; the
/// message of bad input otherwise.
fn load_jobs(plan: &Plan, max_runs: usize) -> Result<(Vec<String>, Vec<Job>), String> {
    let grid = Grid::new(plan.axes.clone(), &plan.zips)?;
    let n = grid.size().filter(|n| *n <= max_runs).ok_or_else(|| {
        let sizes: Vec<String> = grid.axes.iter().map(|x| format!("{} {}", x.len(), x.name)).collect();
        format!(
            "the grid has more than --max-runs {max_runs} runs ({}); raise --max-runs if you mean it",
            sizes.join(" x ")
        )
    })?;
    let (src, s) = (&plan.src, &plan.settings);
    // The file itself first, so that its own errors keep their line and column.
    crate::scenario::load_str(&src.label, &src.text, &plan.ov).map_err(|e| e.to_string())?;
    let base = Base {
        src,
        ov: &plan.ov,
        log_every: s.log_every,
        in_process: s.in_process,
    };
    let jobs = (0..n)
        .map(|k| jobs::job(&base, &grid, k))
        .collect::<Result<Vec<_>, _>>()?;
    let specs: Vec<&crate::spec::RunSpec> = jobs.iter().map(|j| &j.loaded.spec).collect();
    let agent_processes = (!s.in_process).then(|| {
        jobs.iter()
            .map(|j| {
                let n = j.loaded.spec.robots();
                n.div_ceil(j.hosting.per_process(n))
            })
            .max()
            .unwrap_or(1)
    });
    crate::run::limits::check_sweep(&specs, &s.out, s.log_every, s.jobs, agent_processes)
        .map_err(|e| e.to_string())?;
    let columns = grid
        .axes
        .iter()
        .filter(|x| !matches!(x.values, axes::Values::Seed(_)))
        .map(Axis::column)
        .collect();
    Ok((columns, jobs))
}

/// Writes `sweep.csv` and `sweep.parquet` of `points` into `out`, each through a temporary
/// file, so that a reader sees the last complete table; returns the table.
fn write_tables(out: &Path, columns: &[String], points: &[Point]) -> Result<Table, String> {
    let t = tidy::table(columns, points);
    let csv = out.join("sweep.csv");
    write_atomic(&csv, t.csv().as_bytes()).map_err(|e| format!("{}: {e}", csv.display()))?;
    let pq = out.join("sweep.parquet");
    let bytes = parquet::to_parquet(&t).map_err(|e| format!("{}: {e}", pq.display()))?;
    write_atomic(&pq, &bytes).map_err(|e| format!("{}: {e}", pq.display()))?;
    Ok(t)
}

/// Writes the tables and the sweep figures, prints the table (and the JSON with `--json`).
fn write_outputs(
    a: &SweepArgs,
    s: &Settings,
    columns: &[String],
    points: &[Point],
) -> Result<(), String> {
    let table = write_tables(&s.out, columns, points)?;
    let scenario = points
        .iter()
        .find_map(|p| p.summary.as_ref().map(|s| s.scenario.as_str()))
        .unwrap_or("sweep");
    let choice = crate::plot::sweep::Choice::default();
    let files = crate::plot::sweep::write_sweep_plots(&s.out, &table, scenario, &choice)
        .map_err(|e| format!("sweep plots: {e}"))?;
    if !a.quiet {
        for f in files {
            eprintln!("wrote {}", f.display());
        }
        eprintln!("wrote {}", s.out.join("sweep.csv").display());
        eprint!("{}", sweep_table(columns, points));
    }
    if a.json {
        println!("{}", sweep_json(columns, points));
    }
    Ok(())
}

/// Runs the sweep: exit 0, 1 when a run or an output failed, 2 on bad input, 128 + n when
/// signal n stopped it (after every run in flight stopped cleanly and the table of the finished
/// runs was written).
pub fn main(a: &SweepArgs) -> ExitCode {
    if let Some(SweepCmd::Plot(p)) = &a.command {
        return replot::main(p);
    }
    let checked = plan::plan(a).and_then(|p| {
        let (columns, jobs) = load_jobs(&p, a.max_runs)?;
        let resumed = folder::prepare(&p.settings.out, a.fresh, a.overwrite)?;
        Ok((p, columns, jobs, resumed))
    });
    let (plan, columns, jobs, resumed) = match checked {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let s = &plan.settings;
    if a.plan || !a.only.is_empty() || a.collect {
        return fanned_out(a, &plan, &columns, &jobs);
    }
    match plan::resolved(&plan) {
        Ok(text) => {
            let path = s.out.join("experiment.toml");
            if let Err(e) = write_atomic(&path, text.as_bytes()) {
                eprintln!("warning: {}: {e}", path.display());
            }
        }
        Err(why) => eprintln!("warning: no experiment.toml: {why}"),
    }
    if let Err(e) = crate::run::signals::install() {
        eprintln!("warning: signal handlers not installed: {e}");
    }
    let done: Vec<Option<Point>> = if resumed {
        jobs.iter().map(|j| folder::finished(&s.out, j)).collect()
    } else {
        vec![None; jobs.len()]
    };
    let before = done.iter().flatten().count();
    if resumed {
        eprintln!("resuming: {before} of {} runs done", jobs.len());
    }
    let last = std::sync::Mutex::new(std::time::Instant::now());
    // The tables of what finished, rewritten at most every second while the sweep runs.
    let on_finish = |pts: &[Option<Point>]| {
        let mut t = last.lock().expect("not poisoned");
        if t.elapsed().as_secs_f64() >= 1.0 {
            let finished: Vec<Point> = pts.iter().flatten().cloned().collect();
            let _ = write_tables(&s.out, &columns, &finished);
            *t = std::time::Instant::now();
        }
    };
    let points = execute::run_all(s, &jobs, done, &on_finish);
    if let Err(e) = write_outputs(a, s, &columns, &points) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    if let Some(sig) = crate::run::signals::stop_signal() {
        eprintln!(
            "interrupted by {}: {} of {} runs done, {} of them now; sweep.csv holds them; the same command resumes",
            crate::run::signals::name(sig),
            points.len(),
            jobs.len(),
            points.len() - before
        );
        return ExitCode::from(128 + sig as u8);
    }
    if points.iter().any(|p| p.status == "failed") {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// `--plan`, `--only`, `--collect` ([`fanout`]).
fn fanned_out(a: &SweepArgs, plan: &Plan, columns: &[String], jobs: &[Job]) -> ExitCode {
    let s = &plan.settings;
    if a.plan {
        if let Ok(text) = plan::resolved(plan) {
            let _ = write_atomic(&s.out.join("experiment.toml"), text.as_bytes());
        }
        return fanout::print_plan(s, jobs);
    }
    if a.collect {
        return fanout::collect(a, s, columns, jobs);
    }
    if let Err(e) = crate::run::signals::install() {
        eprintln!("warning: signal handlers not installed: {e}");
    }
    fanout::run_only(s, jobs, &a.only)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}
