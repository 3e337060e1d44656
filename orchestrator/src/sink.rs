//! The log sink: a writer thread that records every step off the stepping path.
//!
//! The stepping loop hands each step's entries over a bounded crossbeam channel and takes its
//! buffers back from a second channel, so after warm-up no step allocates. The writer thread feeds
//! every step to [`Metrics`] (so the summary always comes from every step) and writes every
//! `log_every`-th step, and the last, to the binary log.

use crate::log::{LogError, LogHeader, LogWriter, StepRecord};
use crate::metrics::{Metrics, Summary};
use crossbeam_channel::{Receiver, Sender, bounded};
use ipc_types::LogEntry;
use std::path::Path;
use std::thread::JoinHandle;

/// Steps the stepping loop may run ahead of the writer before it waits.
const QUEUE: usize = 1024;

/// Handle of the writer thread.
pub struct LogSink {
    tx: Option<Sender<StepRecord>>,
    pool: Receiver<Vec<LogEntry>>,
    handle: Option<JoinHandle<Result<Summary, LogError>>>,
    robots: usize,
}

impl LogSink {
    /// Creates the log at `path` and starts the writer thread.
    pub fn start(path: &Path, header: &LogHeader, metrics: Metrics) -> Result<Self, LogError> {
        let robots = header.parents.len();
        let last = header.steps;
        let every = header.log_every.max(1);
        let mut writer = LogWriter::create(path, header)?;
        let (tx, rx) = bounded::<StepRecord>(QUEUE);
        let (pool_tx, pool) = bounded::<Vec<LogEntry>>(QUEUE + 2);
        let handle = std::thread::Builder::new()
            .name("log-writer".into())
            .spawn(move || {
                let mut metrics = metrics;
                for rec in rx {
                    metrics.push(rec.step, &rec.entries);
                    if rec.step % every == 0 || rec.step == last {
                        writer.write(&rec)?;
                    }
                    // The pool is as large as the queue: a failed send only means the stepping
                    // side is gone.
                    let _ = pool_tx.try_send(rec.entries);
                }
                writer.flush()?;
                Ok(metrics.finish())
            })
            .map_err(LogError::Io)?;
        Ok(Self {
            tx: Some(tx),
            pool,
            handle: Some(handle),
            robots,
        })
    }

    /// An empty buffer for one step's entries (recycled when available).
    #[inline]
    pub fn buffer(&self) -> Vec<LogEntry> {
        match self.pool.try_recv() {
            Ok(mut v) => {
                v.clear();
                v
            }
            Err(_) => Vec::with_capacity(self.robots),
        }
    }

    /// Hands one step to the writer. Returns false when the writer has stopped (it failed; the
    /// error comes from [`LogSink::finish`]).
    #[inline]
    pub fn send(&self, rec: StepRecord) -> bool {
        self.tx.as_ref().is_some_and(|tx| tx.send(rec).is_ok())
    }

    /// Closes the channel, waits for the writer to flush, and returns the run's summary.
    pub fn finish(mut self) -> Result<Summary, LogError> {
        self.tx = None;
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(LogError::Codec("the log writer thread panicked".into())),
            None => Err(LogError::Codec("log sink already finished".into())),
        }
    }
}
