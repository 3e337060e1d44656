//! Export of a run's log (`log.bin`) to the formats analysts and robotics tools read:
//! CSV (`log.csv`), Parquet (`log.parquet`, pandas / polars / arrow) and MCAP (`log.mcap`,
//! Foxglove). CSV and Parquet hold the same table ([`rows::COLUMNS`]); MCAP holds the channels
//! of the live view (`crate::record::foxglove`), protobuf encoded.
//!
//! Every export is written to a temporary file in the run folder and renamed into place at the
//! end, so an error never leaves a half-written file (an earlier export stays as it was). A torn
//! log (a run that was killed) exports every complete record; [`Exported::end`] says where the
//! log stops.

pub mod csv;
pub mod mcap;
pub mod parquet;
pub mod rows;

use crate::record::log::{LogEnd, LogError, LogHeader, LogReader, StepRecord};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The export formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// `log.csv`: one row per (step, robot), shortest round-trip floats.
    Csv,
    /// `log.parquet`: the same table, typed columns, nullable derived columns.
    Parquet,
    /// `log.mcap`: Foxglove channels (transforms, scene, poses, commands, errors, links), protobuf.
    Mcap,
}

impl Format {
    /// The file the export writes in the run folder.
    pub fn file_name(self) -> &'static str {
        match self {
            Self::Csv => "log.csv",
            Self::Parquet => "log.parquet",
            Self::Mcap => "log.mcap",
        }
    }
}

/// Errors of [`export`].
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// `every` was 0.
    #[error("the export stride must be at least 1 step")]
    ZeroStride,
    /// The log could not be read.
    #[error("reading {path}: {source}")]
    Log {
        /// The log file.
        path: PathBuf,
        /// What went wrong.
        source: LogError,
    },
    /// The export could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The file being written.
        path: PathBuf,
        /// What went wrong.
        source: io::Error,
    },
    /// The format's encoder failed.
    #[error("writing {path}: {source}")]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// What went wrong.
        source: EncodeError,
    },
}

/// Why a format's writer failed.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// Writing the file failed.
    #[error(transparent)]
    Io(#[from] io::Error),
    /// The Parquet encoder failed.
    #[error(transparent)]
    Parquet(#[from] ::parquet::errors::ParquetError),
    /// The MCAP writer failed.
    #[error(transparent)]
    Mcap(#[from] foxglove::FoxgloveError),
}

impl ExportError {
    /// True when the input (the run folder or its log) is at fault, not the file system.
    pub fn is_bad_input(&self) -> bool {
        match self {
            Self::ZeroStride => true,
            Self::Log { source, .. } => {
                !matches!(source, LogError::Io(e) if e.kind() != io::ErrorKind::NotFound)
            }
            Self::Io { .. } | Self::Encode { .. } => false,
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone)]
pub struct Exported {
    /// The file written.
    pub path: PathBuf,
    /// Rows (CSV, Parquet) or messages (MCAP) written.
    pub count: u64,
    /// How the log ends.
    pub end: LogEnd,
    /// The log's header.
    pub header: LogHeader,
}

/// A writer of one format, fed the kept records in order.
pub(crate) trait Sink {
    /// Takes one logged step.
    fn record(&mut self, rec: &StepRecord) -> Result<(), EncodeError>;
    /// Finishes the file; returns the rows or messages written.
    fn finish(self: Box<Self>) -> Result<u64, EncodeError>;
}

/// Writes `run_dir/<format file>` from `run_dir/log.bin`, keeping the logged steps divisible by
/// `every`.
pub fn export(run_dir: &Path, format: Format, every: u64) -> Result<Exported, ExportError> {
    if every == 0 {
        return Err(ExportError::ZeroStride);
    }
    let log_path = run_dir.join("log.bin");
    let out_path = run_dir.join(format.file_name());
    let log_err = |source| ExportError::Log {
        path: log_path.clone(),
        source,
    };
    let mut reader = LogReader::open(&log_path).map_err(log_err)?;
    let header = reader.header.clone();
    let io_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ExportError::Io { path, source }
    };
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{}.", format.file_name()))
        .suffix(".tmp")
        .tempfile_in(run_dir)
        .map_err(io_err(run_dir))?;
    let enc_err = |source| ExportError::Encode {
        path: out_path.clone(),
        source,
    };
    let file = tmp.as_file().try_clone().map_err(io_err(tmp.path()))?;
    let out = BufWriter::with_capacity(1 << 20, file);
    let mut sink: Box<dyn Sink> = match format {
        Format::Csv => Box::new(csv::CsvSink::new(out, &header).map_err(io_err(tmp.path()))?),
        Format::Parquet => Box::new(parquet::ParquetSink::new(out, &header).map_err(enc_err)?),
        Format::Mcap => {
            let info = crate::record::foxglove::SceneInfo::of_run_dir(run_dir, &header);
            Box::new(mcap::McapSink::new(out, &header, info).map_err(enc_err)?)
        }
    };
    while let Some(rec) = reader.next_record().map_err(log_err)? {
        if rec.step % every == 0 {
            sink.record(&rec).map_err(enc_err)?;
        }
    }
    let count = sink.finish().map_err(enc_err)?;
    tmp.as_file().sync_all().map_err(io_err(tmp.path()))?;
    // A temporary file is private (0600); the export is as readable as the run's other files.
    std::fs::set_permissions(
        tmp.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o644),
    )
    .map_err(io_err(tmp.path()))?;
    tmp.persist(&out_path)
        .map_err(|e| io_err(&out_path)(e.error))?;
    let end = reader.end().expect("the reader reached the end");
    Ok(Exported {
        path: out_path,
        count,
        end,
        header,
    })
}

/// Flushes a buffered writer.
pub(crate) fn flush<W: Write>(mut w: W) -> Result<(), EncodeError> {
    Ok(w.flush()?)
}

#[cfg(test)]
pub(crate) mod fixture;
#[cfg(test)]
mod tests;
