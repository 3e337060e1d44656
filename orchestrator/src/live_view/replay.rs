//! `formation replay DIR --foxglove`: a finished run served live, paced to the wall clock.

use super::{DEFAULT_ADDRESS, FoxgloveArgs, LiveView, parse_address};
use crate::record::foxglove::SceneInfo;
use crate::record::log::LogReader;
use crate::run::signals;
use anyhow::Context as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The reader of a log file.
type FileReader = LogReader<std::io::BufReader<std::fs::File>>;

/// Arguments of `formation replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The run folder (log.bin, and scenario.toml for the bodies and the reference path).
    pub dir: PathBuf,
    /// The live view: address and display rate (`--foxglove` is implied).
    #[command(flatten)]
    pub view: FoxgloveArgs,
    /// Simulated seconds per second of wall time.
    #[arg(long, value_name = "FACTOR", default_value_t = 1.0, value_parser = crate::cli::positive_factor)]
    pub realtime: f64,
    /// Start at once instead of waiting for the first client to connect.
    #[arg(long)]
    pub no_wait: bool,
}

/// What a replay did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Replayed {
    /// Every logged step was served.
    Done,
    /// Ctrl-C (or SIGTERM, SIGHUP) stopped it.
    Interrupted,
}

/// Binds the server for a replay of the log in `a.dir`; any error here is bad input.
pub fn open(a: &ReplayArgs) -> anyhow::Result<(FileReader, LiveView)> {
    let log = a.dir.join("log.bin");
    let reader = LogReader::open(&log).with_context(|| format!("reading {}", log.display()))?;
    let addr = a
        .view
        .foxglove
        .clone()
        .unwrap_or_else(|| parse_address(DEFAULT_ADDRESS).expect("the default address parses"));
    let info = SceneInfo::of_run_dir(&a.dir, &reader.header);
    let view = LiveView::bind(&addr, &reader.header, info)?;
    Ok((reader, view))
}

/// Serves the log at `a.realtime`, at most `a.view.foxglove_rate` frames a second (the last
/// step always), until its end or a stop signal.
pub fn replay(a: &ReplayArgs, mut reader: FileReader, view: &LiveView) -> anyhow::Result<Replayed> {
    let stopped = || {
        signals::suspend_if_asked();
        signals::stop_signal().is_some()
    };
    if !a.no_wait {
        while view.clients() == 0 {
            if stopped() {
                return Ok(Replayed::Interrupted);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let channels = view.channels();
    let frame = Duration::from_secs_f64(1.0 / a.view.foxglove_rate);
    let last = reader.header.steps;
    let start = Instant::now();
    let mut next_frame = Duration::ZERO;
    // The latest record not served yet: a torn log's last one is served at the end too.
    let mut skipped = None;
    let due = |step| Duration::from_nanos(channels.nanos(step)).div_f64(a.realtime);
    while let Some(rec) = reader.next_record().context("reading log.bin")? {
        let at = due(rec.step);
        if at < next_frame && rec.step != last {
            skipped = Some(rec);
            continue;
        }
        skipped = None;
        crate::run::sleep_unless_stopped(at.saturating_sub(start.elapsed()), &stopped);
        if stopped() {
            return Ok(Replayed::Interrupted);
        }
        channels.log(&rec, true);
        next_frame = at + frame;
    }
    if let Some(rec) = skipped {
        crate::run::sleep_unless_stopped(due(rec.step).saturating_sub(start.elapsed()), &stopped);
        channels.log(&rec, true);
    }
    Ok(Replayed::Done)
}

/// `formation replay`: exit 0 at the end, 2 on bad input (no log, address in use), 130 (or
/// 128 + the signal) when stopped.
pub fn main(a: &ReplayArgs) -> std::process::ExitCode {
    use std::process::ExitCode;
    let (reader, view) = match open(a) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e:#}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = signals::install() {
        eprintln!("warning: signal handlers not installed: {e}");
    }
    let steps = reader.header.steps;
    eprintln!(
        "foxglove: serving {} ({steps} steps at {}x real time) on {}{}",
        a.dir.display(),
        a.realtime,
        view.url(),
        if a.no_wait {
            ""
        } else {
            "; waiting for a client"
        }
    );
    let result = replay(a, reader, &view);
    view.finish();
    match result {
        Ok(Replayed::Done) => ExitCode::SUCCESS,
        Ok(Replayed::Interrupted) => {
            let sig = signals::stop_signal();
            eprintln!(
                "replay interrupted by {}",
                sig.map_or("a stop request", signals::name)
            );
            ExitCode::from(sig.map_or(crate::cli::EXIT_INTERRUPTED, |s| 128 + s as u8))
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
