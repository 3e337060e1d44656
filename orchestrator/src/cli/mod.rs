//! The `formation` command line.

pub mod run;

pub use run::{EXIT_DIVERGED, EXIT_INTERRUPTED};

use crate::scenario;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Leader-follower formation control of differential-drive robots, as a real multi-process system.
///
/// A plant process integrates every robot's dynamics (mass, inertia, wheel torques); each robot's
/// controller runs in its own agent process (Kanayama leader; l-phi followers with the `paper`,
/// `corrected` or `unified` scheme over an adaptive torque loop); the orchestrator drives lockstep
/// time over iceoryx2 shared memory, logs every step and reports metrics and plots.
///
/// Start with `formation run` (the paper's line formation, Fig. 2), then look at the run folder.
#[derive(Debug, Parser)]
#[command(name = "formation", version, after_help = EXAMPLES)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Cmd,
}

const EXAMPLES: &str = "\
Examples:
  formation run                                  paper Fig. 2 (line), multi-process, into runs/paper-line
  formation run paper-line --scheme paper        the printed laws, to see them fail
  formation run chain-10 --in-process --quiet    the 10-robot chain in one process
  formation run my.toml --duration 20 --out /tmp/r
  formation scenarios                            list the shipped scenarios
  formation run triangle-lossy                   50 ms latency, jitter, 20 % loss, dead reckoning
  formation run paper-line --latency 100ms --loss 0.3 --stale predict
  formation sweep paper-triangle --latency 0,20,50,100ms --loss 0,0.1,0.3 --seeds 3
  formation export runs/paper-line --format csv,parquet,mcap
  formation run paper-line --realtime 0.5        paced to the wall clock, at half speed
  formation bench                                steps/s multi-process vs in-process vs plain iceoryx2";

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// Run a scenario (multi-process by default) and write its run folder: scenario.toml,
    /// log.bin, summary.json and plots.
    Run(Box<RunArgs>),
    /// List the shipped scenarios.
    Scenarios,
    /// Export a run's log to CSV, Parquet (pandas) or MCAP (Foxglove).
    Export(ExportArgs),
    /// Rebuild a run folder's summary.json from its scenario.toml and log.bin (after a run was
    /// killed before it wrote one).
    Summarize {
        /// The run folder.
        dir: PathBuf,
    },
    /// Draw a run folder's figures again from its scenario.toml and log.bin (after `--no-plots`,
    /// or at another `--figure-size`).
    Plot {
        /// The run folder.
        dir: PathBuf,
        /// Printed size of the figures: screen (7 in wide) or column (3.5 in).
        #[arg(long, value_enum, default_value_t)]
        figure_size: crate::plot::FigureSize,
    },
    /// Print a shell completion script: `formation completions bash > ~/.local/share/bash-completion/completions/formation`.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Run a grid over any scenario field or run option (latency, loss, seeds, gains, team
    /// size, ...), resumably, and plot how the formation error grows.
    Sweep(Box<crate::sweep::SweepArgs>),
    /// Measure steps/s of the multi-process lockstep beside the in-process run and the plain
    /// iceoryx2 baseline; `--scaling`: robot-steps/s and memory against team size.
    Bench(crate::bench::BenchArgs),
    /// Serve runs of orchestrators on other machines: start the agent processes of the robots
    /// they place here, one run at a time (`formation run --hosts`; docs/remote.md).
    Host(crate::process::remote::HostArgs),
    /// Serve a finished run live to Foxglove at a real-time factor (docs/foxglove.md).
    Replay(crate::live_view::ReplayArgs),
}

/// Arguments of `formation run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// A shipped scenario name (see `formation scenarios`) or a TOML file.
    #[arg(default_value = "paper-line")]
    pub scenario: String,
    /// Run the whole closed loop in this one process (the reference the multi-process run
    /// reproduces bit for bit).
    #[arg(long)]
    pub in_process: bool,
    /// Run folder [default: runs/<scenario name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Remove the files of an earlier run in --out first (without it such a folder is refused).
    #[arg(long)]
    pub overwrite: bool,
    /// Override the scenario's duration [s].
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Override the step [s] (the paper's scenarios use 0.0005).
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Override every follower's scheme: paper, corrected or unified.
    #[arg(long)]
    pub scheme: Option<agents::Scheme>,
    /// Override the level: kinematic or dynamic.
    #[arg(long)]
    pub level: Option<ipc_types::Level>,
    /// Override the seed of every random draw.
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<u64>(0))]
    pub seed: Option<u64>,
    /// Override the number of followers of a `[formation]` (chain or star) scenario.
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<usize>(0))]
    pub followers: Option<usize>,
    /// Fixed delay of every follower's link from its parent, e.g. 20ms, 0.02s, "40 steps" (a
    /// bare number is ms); applied in whole steps, round(latency / dt).
    #[arg(long, value_name = "DURATION", allow_hyphen_values = true)]
    pub latency: Option<String>,
    /// Random extra delay of every link, e.g. 5ms: the scale of the --jitter-dist distribution.
    #[arg(long, value_name = "DURATION", allow_hyphen_values = true)]
    pub jitter: Option<String>,
    /// Distribution of --jitter: uniform (on [0, jitter]), normal (std = jitter; the default) or
    /// pareto (heavy tail, scale = jitter, shape 2.5).
    #[arg(long, value_name = "DIST", value_parser = ["uniform", "normal", "pareto"])]
    pub jitter_dist: Option<String>,
    /// Probability that a message on any link is lost (Bernoulli), in [0, 1].
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    pub loss: Option<f64>,
    /// Let messages on every link overtake earlier ones (default: in-order delivery).
    #[arg(long)]
    pub reorder: bool,
    /// What every follower does without fresh data from its parent: hold (use the last state
    /// received) or predict (dead-reckon it forward over its age).
    #[arg(long, value_name = "POLICY", value_parser = ["hold", "predict"])]
    pub stale: Option<String>,
    /// An event after the scenario's [[events]], as key=value words with the same fields, e.g.
    /// "t=20s link=3 outage=true" or "t=30s robot=4 l_d=80" (repeatable).
    #[arg(long = "event", value_name = "EVENT")]
    pub events: Vec<String>,
    /// Write every K-th step to the log (metrics always use every step).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub log_every: u64,
    /// No progress bar and no summary table.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print summary.json on stdout at the end (for scripts: `formation run -q --json | jq`).
    #[arg(long)]
    pub json: bool,
    /// Printed size of the figures: screen (7 in wide) or column (3.5 in, a one-column paper
    /// figure with 8-10 pt text).
    #[arg(long, value_enum, default_value_t)]
    pub figure_size: crate::plot::FigureSize,
    /// Skip the plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Pace the steps to the wall clock: FACTOR simulated seconds per second (1 when given
    /// without a value; 0.5 is half speed). summary.json `realtime` reports the steps that missed
    /// their time and by how much. Without it a run goes as fast as it can.
    #[arg(long, value_name = "FACTOR", num_args = 0..=1, default_missing_value = "1",
          allow_negative_numbers = true, value_parser = positive_factor)]
    pub realtime: Option<f64>,
    /// CPU priority of the run's processes: `auto` (a paced run at nice -10 where allowed, root
    /// or CAP_SYS_NICE; an unpaced run unchanged), `normal`, or `fifo` (a paced run under
    /// SCHED_FIFO, ahead of all other work: its steps are late least when the CPUs are shared).
    /// summary.json `realtime.priority` says what was set.
    #[arg(long, value_enum, default_value_t)]
    pub priority: crate::run::priority::Priority,
    /// A step that takes longer than this is a hang [ms].
    #[arg(long, default_value_t = 1000, allow_negative_numbers = true, value_parser = whole::<u64>(1))]
    pub step_deadline_ms: u64,
    /// Robots hosted per agent process: `auto` (the default: one process per robot up to 64
    /// robots, above that one agent process per CPU, so 1,000 followers on 2 cores run in 2
    /// agent processes) or a count (1 = one process per robot at any N). The choice is printed
    /// and reported in summary.json `processes`.
    #[arg(long, default_value = "auto")]
    pub agents_per_process: crate::process::Hosting,
    /// Where the plant and agents run (pinned with sched_setaffinity; the summary reports it).
    /// `auto`: `spread` when the CPUs are otherwise idle, `os` when another formation run is
    /// live or they are busy with other work.
    #[arg(long, value_enum, default_value_t = crate::process::Placement::Auto)]
    pub placement: crate::process::Placement,
    /// Before blocking on its doorbell (or event), a process polls for its input this long,
    /// yielding the CPU between polls [us]; 0 blocks at once (purely event-driven, slower on
    /// idle CPUs: see docs/benchmarks.md) [default: 300 on idle CPUs, 0 on busy ones].
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<u64>(0))]
    pub spin_us: Option<u64>,
    /// How processes wake each other every step: `futex` (a shared futex page: one system call
    /// wakes every agent) or `events` (iceoryx2 events, one per agent process each way).
    #[arg(long, value_enum, default_value_t = crate::process::Wake::Futex)]
    pub wake: crate::process::Wake,
    /// Taps, `--iox-prefix` and external controllers (`crate::process::live`).
    #[command(flatten)]
    pub live: crate::process::live::LiveArgs,
    /// Robots on other machines: `--hosts`, `--place`, `--secret-file` (`crate::process::remote`).
    #[command(flatten)]
    pub remote: crate::process::remote::RemoteArgs,
    /// The live view in Foxglove: `--foxglove`, `--foxglove-rate` (`crate::live_view`).
    #[command(flatten)]
    pub foxglove: crate::live_view::FoxgloveArgs,
}

/// Arguments of `formation export`.
#[derive(Debug, Args)]
#[command(after_help = "\
Examples:
  formation export runs/paper-line                         log.csv
  formation export runs/paper-line --format parquet,mcap   log.parquet (pandas) and log.mcap (Foxglove)
  formation export runs/chain-10 --format csv --every 100  every 100th logged step

The columns and channels are listed in docs/log-format.md. A log of a killed run exports every
complete step and says where it ends.")]
pub struct ExportArgs {
    /// The run folder (holding log.bin).
    pub dir: PathBuf,
    /// Formats to write, comma-separated: csv (log.csv), parquet (log.parquet), mcap (log.mcap,
    /// for Foxglove).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "csv")]
    pub format: Vec<crate::record::export::Format>,
    /// Same as --format csv (kept for scripts written before --format).
    #[arg(long, hide = true)]
    pub csv: bool,
    /// Export every K-th logged step.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub every: u64,
}

/// A real-time factor: a finite number above 0.
pub(crate) fn positive_factor(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 => Ok(f),
        _ => Err(format!(
            "{s:?} is not a real-time factor: a number above 0 (1 = real time, 2 = twice as \
             fast, 0.5 = half speed)"
        )),
    }
}

/// A whole number from `min` to `i64::MAX`: a negative one is reported with the range, not as
/// an unknown argument (`--seed -1`: "-1 is not in 0..=9223372036854775807").
fn whole<T: TryFrom<i64> + Clone + Send + Sync + 'static>(
    min: i64,
) -> clap::builder::RangedI64ValueParser<T> {
    clap::builder::RangedI64ValueParser::new().range(min..=i64::MAX)
}

fn redraw(dir: &std::path::Path, size: crate::plot::FigureSize) -> ExitCode {
    use crate::plot::run::PlotError;
    match crate::plot::run::redraw(dir, size) {
        Ok(files) => {
            for f in files {
                println!("{}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            let bad_input = matches!(
                e,
                PlotError::Scenario(_)
                    | PlotError::Log { .. }
                    | PlotError::RobotCount { .. }
                    | PlotError::Empty
            );
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}

fn summarize(dir: &std::path::Path) -> ExitCode {
    use crate::record::summarize::SummarizeError;
    match crate::record::summarize::summarize(dir) {
        Ok(r) => {
            if let Some(why) = r.end.describe(r.run_steps) {
                eprintln!("note: {why}");
            }
            if r.log_every > 1 {
                eprintln!(
                    "note: the log holds every {}th step only; the metrics come from those",
                    r.log_every
                );
            }
            if let Some(d) = &r.file.diverged {
                eprintln!("note: {d}");
            }
            println!("{}", dir.join("summary.json").display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            let bad_input = !matches!(e, SummarizeError::Write(_));
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}

fn export(a: &ExportArgs) -> ExitCode {
    let mut formats = a.format.clone();
    formats.dedup();
    for f in formats {
        match crate::record::export::export(&a.dir, f, a.every) {
            Ok(x) => {
                if let Some(why) = x.end.describe(x.header.steps) {
                    eprintln!("warning: {}: {why}", a.dir.join("log.bin").display());
                }
                println!("{}", x.path.display());
            }
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(if e.is_bad_input() { 2 } else { 1 });
            }
        }
    }
    ExitCode::SUCCESS
}

/// Runs the command line; the whole of `formation`'s `main`.
pub fn main() -> ExitCode {
    main_with(std::env::args_os().collect())
}

/// The command line with these arguments (the first is the program's name): what Python's
/// `formation` command calls with its own.
pub fn main_with(args: Vec<std::ffi::OsString>) -> ExitCode {
    match args.get(1).and_then(|a| a.to_str()) {
        Some(crate::process::PLANT_SUBCOMMAND) => return plant::process::main(),
        Some(crate::process::AGENT_SUBCOMMAND) => return agents::process::main(),
        Some(crate::process::remote::BRIDGE_SUBCOMMAND) => {
            return crate::process::remote::bridge::main();
        }
        Some(crate::manual::SUBCOMMAND) => {
            use clap::CommandFactory;
            return crate::manual::main(&Cli::command());
        }
        _ => {}
    }
    let cli = Cli::parse_from(args);
    match cli.command {
        Cmd::Run(a) => run::run(&a),
        Cmd::Scenarios => {
            for (name, desc, _) in scenario::builtin() {
                println!("{name:<18} {desc}");
            }
            ExitCode::SUCCESS
        }
        Cmd::Export(a) => export(&a),
        Cmd::Summarize { dir } => summarize(&dir),
        Cmd::Plot { dir, figure_size } => redraw(&dir, figure_size),
        Cmd::Completions { shell } => {
            use clap::CommandFactory;
            clap_complete::generate(
                shell,
                &mut Cli::command(),
                "formation",
                &mut std::io::stdout(),
            );
            ExitCode::SUCCESS
        }
        Cmd::Bench(a) => crate::bench::main(&a),
        Cmd::Sweep(a) => crate::sweep::main(&a),
        Cmd::Host(a) => crate::process::remote::host::main(&a),
        Cmd::Replay(a) => crate::live_view::main(&a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("formation").chain(args.iter().copied()))
    }

    fn run_args(args: &[&str]) -> RunArgs {
        match parse(args).expect("valid").command {
            Cmd::Run(a) => *a,
            other => panic!("not a run: {other:?}"),
        }
    }

    #[test]
    fn realtime_defaults_to_1_alone_and_takes_a_positive_factor() {
        assert_eq!(run_args(&["run", "paper-line"]).realtime, None);
        assert_eq!(
            run_args(&["run", "paper-line", "--realtime"]).realtime,
            Some(1.0)
        );
        assert_eq!(
            run_args(&["run", "paper-line", "--realtime", "0.5"]).realtime,
            Some(0.5)
        );
        for bad in ["0", "-2", "inf", "nan", "fast"] {
            let e = parse(&["run", "--realtime", bad]).unwrap_err().to_string();
            assert!(e.contains("is not a real-time factor"), "{bad}: {e}");
        }
    }

    #[test]
    fn options_of_a_multi_process_run_are_refused_with_in_process() {
        for opt in [&["--iox-prefix", "mine"][..], &["--external", "1"]] {
            let mut args = vec!["run", "paper-line", "--in-process"];
            args.extend_from_slice(opt);
            let e = parse(&args).unwrap_err();
            assert_eq!(
                e.kind(),
                clap::error::ErrorKind::ArgumentConflict,
                "{opt:?}"
            );
        }
    }
}
