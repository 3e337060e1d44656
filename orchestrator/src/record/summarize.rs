//! `formation summarize DIR`: rebuilds `summary.json` from a run folder's `scenario.toml` and
//! `log.bin`, for a run whose orchestrator was killed before it wrote one.
//!
//! The metrics are replayed from the logged steps through the same [`Metrics`] the run uses, so
//! for a log of every step (`--log-every 1`, the default) the summary is the one the run would
//! have written had it stopped at the log's last complete step. With `--log-every K > 1` the
//! sums see only every K-th step (the caller is told).

use crate::record::diverge::Divergence;
use crate::record::log::{LogEnd, LogError, LogReader};
use crate::record::metrics::Metrics;
use crate::record::summary::{SCHEMA_VERSION, SummaryFile, WriteError, write_summary};
use crate::scenario::{self, Overrides, ScenarioError};
use std::path::{Path, PathBuf};

/// Errors of [`summarize`].
#[derive(Debug, thiserror::Error)]
pub enum SummarizeError {
    /// The run folder's scenario cannot be loaded.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The log cannot be read.
    #[error("reading {path}: {source}")]
    Log {
        /// The log.
        path: PathBuf,
        /// What went wrong.
        source: LogError,
    },
    /// The log belongs to another scenario than `scenario.toml`.
    #[error("{0}: the log's robots or steps differ from scenario.toml's")]
    Mismatch(PathBuf),
    /// summary.json cannot be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// What [`summarize`] rebuilt.
#[derive(Debug, Clone)]
pub struct Rebuilt {
    /// The summary written.
    pub file: SummaryFile,
    /// How the log ends.
    pub end: LogEnd,
    /// The log's stride: metrics from every step only when 1.
    pub log_every: u64,
    /// The run's number of steps (the log's header).
    pub run_steps: u64,
}

/// Rebuilds `dir/summary.json` from `dir/scenario.toml` and `dir/log.bin`.
pub fn summarize(dir: &Path) -> Result<Rebuilt, SummarizeError> {
    let loaded = scenario::load_file(&dir.join("scenario.toml"), &Overrides::default())?;
    let path = dir.join("log.bin");
    let log_err = |source| SummarizeError::Log {
        path: path.clone(),
        source,
    };
    let mut reader = LogReader::open(&path).map_err(log_err)?;
    let h = reader.header.clone();
    if h.parents != loaded.spec.parents() || h.steps != loaded.spec.steps {
        return Err(SummarizeError::Mismatch(path));
    }
    let mut metrics = Metrics::new(&loaded.spec);
    let mut diverged: Option<Divergence> = None;
    while let Some(rec) = reader.next_record().map_err(log_err)? {
        if let Some(d) = crate::record::diverge::check(rec.step, h.dt, &rec.entries) {
            diverged = Some(d);
            break;
        }
        metrics.push(rec.step, &rec.entries);
    }
    let end = reader.end().unwrap_or(LogEnd::Complete);
    let file = SummaryFile {
        schema_version: SCHEMA_VERSION,
        summary: metrics.finish(),
        diverged,
        provenance: None,
    };
    write_summary(dir, &file)?;
    Ok(Rebuilt {
        file,
        end,
        log_every: h.log_every,
        run_steps: h.steps,
    })
}
