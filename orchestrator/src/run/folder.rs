//! The run folder: created with the resolved scenario and the log sink before the first step,
//! closed with `summary.json` and the summary table after the last (its figures are drawn by
//! the caller, from the traces it hands back).

use super::{RunError, RunOptions, RunReport, io_err};
use crate::record::diverge::Divergence;
use crate::record::log::LogHeader;
use crate::record::metrics::{Metrics, Summary};
use crate::record::sink::{Finished, LogSink};
use crate::record::summary::{Provenance, SCHEMA_VERSION, SummaryFile, write_summary};
use crate::record::table::summary_table;
use crate::record::traces::TraceTap;
use crate::scenario::Loaded;
use crate::spec::RunSpec;
use ipc_types::Level;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Files a run writes into its folder, and those `formation export`, `plot` and `summarize`
/// add to it.
const RUN_FILES: &[&str] = &[
    "scenario.toml",
    "log.bin",
    "summary.json",
    "ipc.json",
    ".ipc.json.tmp",
    ".pacing.json",
    "log.csv",
    "log.parquet",
    "log.mcap",
];

/// Extensions of the figures a run draws into its folder.
const FIGURE_EXTENSIONS: &[&str] = &["svg", "png"];

/// The files of an earlier run in `out`, sorted (none when `out` does not exist).
pub fn old_run_files(out: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(out) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = rd
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .map(|e| e.path())
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            RUN_FILES.contains(&name)
                || p.extension()
                    .and_then(|x| x.to_str())
                    .is_some_and(|x| FIGURE_EXTENSIONS.contains(&x))
        })
        .collect();
    files.sort();
    files
}

/// Makes `out` ready to hold one run: a folder with an earlier run's files is refused, naming
/// them, unless `replace`; then every one of those files is removed first, so the folder never
/// holds two runs' files side by side.
pub fn make_room(out: &Path, replace: bool) -> Result<(), String> {
    let old = old_run_files(out);
    if old.is_empty() {
        return Ok(());
    }
    let names: Vec<String> = old
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    if !replace {
        return Err(format!(
            "--out {} holds another run's files ({}); choose another folder, or add --overwrite \
             to remove them first",
            out.display(),
            names.join(", ")
        ));
    }
    for p in &old {
        std::fs::remove_file(p).map_err(|e| format!("cannot remove {}: {e}", p.display()))?;
    }
    Ok(())
}

/// The log header for a run.
pub fn log_header(spec: &RunSpec, log_every: u64) -> LogHeader {
    LogHeader {
        scenario: spec.name.clone(),
        dt: spec.dt,
        steps: spec.steps,
        log_every: log_every.max(1),
        parents: spec.parents(),
        slots: spec.slots(),
        level: match spec.plant.level {
            Level::Kinematic => "kinematic".into(),
            Level::Dynamic => "dynamic".into(),
        },
        events: spec.events.clone(),
        changes: crate::record::tree::changes_of(spec),
    }
}

/// The log sink of a run: its writer thread gathers the figures' traces when there are plots.
pub type RunSink = LogSink<Option<TraceTap>>;
/// What a run's finished [`RunSink`] hands back: the summary, the divergence, the traces.
pub type RunFinished = Finished<Option<TraceTap>>;

/// Creates the run folder, writes the resolved scenario, and starts the log sink.
pub fn open_run(loaded: &Loaded, opts: &RunOptions) -> Result<RunSink, RunError> {
    std::fs::create_dir_all(&opts.out).map_err(io_err(&opts.out))?;
    let scen = opts.out.join("scenario.toml");
    std::fs::write(&scen, &loaded.resolved_toml).map_err(io_err(&scen))?;
    let summary = opts.out.join("summary.json");
    // A summary left from an earlier run in the same folder would be taken for this one's.
    let _ = std::fs::remove_file(&summary);
    let header = log_header(&loaded.spec, opts.log_every);
    Ok(LogSink::start_with_view(
        &opts.out.join("log.bin"),
        &header,
        Metrics::new(&loaded.spec),
        opts.plots
            .then(|| TraceTap::new(header.clone(), &loaded.spec)),
        opts.view.clone(),
    )?)
}

/// Writes `summary.json` (with provenance and divergence), prints the table unless quiet, and
/// hands back the traces the sink's `tap` gathered for the figures, which the caller draws
/// (`crate::cli::run::draw`): a run does not draw.
pub fn close_run(
    loaded: &Loaded,
    opts: &RunOptions,
    summary: Summary,
    diverged: Option<Divergence>,
    tap: Option<TraceTap>,
    wall: Duration,
) -> Result<RunReport, RunError> {
    let spec = &loaded.spec;
    let mut files = vec![opts.out.join("scenario.toml"), opts.out.join("log.bin")];
    let path = opts.out.join("summary.json");
    let file = SummaryFile {
        schema_version: SCHEMA_VERSION,
        summary,
        diverged,
        provenance: Some(Provenance::of_this_process(
            &loaded.resolved_toml,
            spec.seed,
        )),
    };
    write_summary(&opts.out, &file)?;
    files.push(path);
    if !opts.quiet {
        eprintln!("{}", summary_table(&file.summary));
    }
    Ok(RunReport {
        summary: file.summary,
        diverged: file.diverged,
        out: opts.out.clone(),
        wall,
        figures: None,
        files,
        traces: tap,
    })
}
