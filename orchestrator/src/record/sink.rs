//! The log sink: metrics from every step, and a writer thread that puts the logged steps on disk
//! off the stepping path.
//!
//! [`LogSink::record`] takes a step's entries by reference (in the multi-process run straight
//! from the shared-memory sample): it feeds them to [`Metrics`], so the summary always comes from
//! every step, and copies only the steps that are logged (every `log_every`-th, the last, and
//! every step where the tree changes) into a recycled buffer for the writer thread, over a
//! bounded crossbeam channel. After warm-up no step allocates, and the stepping side never waits on the disk unless the writer falls a whole queue
//! behind. A [`Tap`] sees every logged record on the writer thread once it is written (the
//! figures' traces), so that nothing has to read the log back when the run is over.

use crate::record::diverge::Divergence;
use crate::record::log::{LogError, LogHeader, LogReader, LogWriter, StepRecord};
use crate::record::metrics::{Metrics, Summary};
use crate::record::snapshot::Snapshot;
use crossbeam_channel::{Receiver, Sender, TryRecvError, bounded};
use ipc_types::LogEntry;
use std::path::Path;
use std::sync::Arc;
use std::thread::JoinHandle;

/// Bytes of step records that may wait for the writer; the queue holds at most this much (and
/// between 4 and [`QUEUE_MAX_STEPS`] steps).
const QUEUE_BYTES: usize = 8 << 20;
/// The most steps the queue holds: 16 ms of the fastest in-process run (N = 3, about a million
/// steps/s), so the writer's [`WRITER_NAP`] never fills it.
const QUEUE_MAX_STEPS: usize = 16_384;

/// How long the writer sleeps when it finds the queue empty.
///
/// A blocking receive would spin and yield before it parks, and each park needs a wake-up from
/// the stepping side. With many polling processes on few cores every yield is a context switch
/// for nothing: the writer of an N = 50 one-process-per-robot run yielded about 3,500 times a
/// second. The multi-process orchestrator takes the log in batches every millisecond anyway, and
/// a queue of small records holds far more than 1 ms of steps ([`QUEUE_MAX_STEPS`]), so a nap of
/// 1 ms makes nobody wait.
const WRITER_NAP: std::time::Duration = std::time::Duration::from_millis(1);

/// The writer's next record, napping [`WRITER_NAP`] whenever the queue is empty; `None` once the
/// stepping side has closed the queue and every record is taken.
fn next_record(rx: &Receiver<StepRecord>) -> Option<StepRecord> {
    loop {
        match rx.try_recv() {
            Ok(rec) => return Some(rec),
            Err(TryRecvError::Disconnected) => return None,
            Err(TryRecvError::Empty) => std::thread::sleep(WRITER_NAP),
        }
    }
}

/// What sees every logged record, on the writer thread, in the order of the log, after the
/// record is written: exactly the records a [`LogReader`] of the finished log returns.
pub trait Tap: Send + 'static {
    /// Takes `rec`, handing every buffer it is done with (this one or one it held) to `recycle`.
    fn logged(&mut self, rec: StepRecord, recycle: &mut dyn FnMut(StepRecord));
}

/// A tap that may be absent (a run without plots): then every record goes straight back to the
/// pool.
impl<T: Tap> Tap for Option<T> {
    #[inline]
    fn logged(&mut self, rec: StepRecord, recycle: &mut dyn FnMut(StepRecord)) {
        match self {
            Some(t) => t.logged(rec, recycle),
            None => recycle(rec),
        }
    }
}

/// Metrics and the handle of the writer thread, which feeds the tap `T`.
pub struct LogSink<T: Tap> {
    tx: Option<Sender<StepRecord>>,
    pool: Receiver<Vec<LogEntry>>,
    handle: Option<JoinHandle<Result<T, LogError>>>,
    metrics: Metrics,
    every: u64,
    last: u64,
    dt: f64,
    diverged: Option<Divergence>,
    path: std::path::PathBuf,
    /// Steps where the tree changes, logged whatever `log_every` says (a new parent's slot may
    /// be taken from that step's states), last first.
    forced: Vec<u64>,
}

impl<T: Tap> LogSink<T> {
    /// Creates the log at `path` and starts the writer thread, which hands each record it has
    /// written to `tap`.
    pub fn start(
        path: &Path,
        header: &LogHeader,
        metrics: Metrics,
        tap: T,
    ) -> Result<Self, LogError> {
        Self::start_with_view(path, header, metrics, tap, None)
    }

    /// [`LogSink::start`], and each written record is also offered to a live viewer's
    /// [`Snapshot`] (before the tap takes it).
    pub fn start_with_view(
        path: &Path,
        header: &LogHeader,
        metrics: Metrics,
        mut tap: T,
        view: Option<Arc<Snapshot>>,
    ) -> Result<Self, LogError> {
        let robots = header.parents.len();
        let last = header.steps;
        let mut writer = LogWriter::create(path, header)?;
        let queue = (QUEUE_BYTES / (robots.max(1) * std::mem::size_of::<LogEntry>()))
            .clamp(4, QUEUE_MAX_STEPS);
        let (tx, rx) = bounded::<StepRecord>(queue);
        let (pool_tx, pool) = bounded::<Vec<LogEntry>>(queue + 3);
        let handle = std::thread::Builder::new()
            .name("log-writer".into())
            .spawn(move || {
                // The pool is as large as the queue plus the one record a tap may hold: a failed
                // send only means the stepping side is gone.
                let mut recycle = |r: StepRecord| {
                    let _ = pool_tx.try_send(r.entries);
                };
                while let Some(rec) = next_record(&rx) {
                    writer.write(&rec)?;
                    if let Some(v) = &view {
                        v.offer(&rec, rec.step == last);
                    }
                    tap.logged(rec, &mut recycle);
                }
                writer.flush()?;
                Ok(tap)
            })
            .map_err(LogError::Io)?;
        Ok(Self {
            tx: Some(tx),
            pool,
            handle: Some(handle),
            metrics,
            every: header.log_every.max(1),
            last: header.steps,
            dt: header.dt,
            diverged: None,
            path: path.to_path_buf(),
            forced: {
                let mut v: Vec<u64> = header.changes.iter().map(|c| c.step).collect();
                v.sort_unstable_by(|a, b| b.cmp(a));
                v.dedup();
                v
            },
        })
    }

    /// Records step `step`: metrics always, the log when the step is logged. A step whose state
    /// or command diverged ([`crate::record::diverge::check`]) is logged whatever `log_every` says, is
    /// kept out of the metrics, and ends the run ([`Recorded::Diverged`]).
    #[inline]
    pub fn record(&mut self, step: u64, entries: &[LogEntry]) -> Recorded {
        let diverged = crate::record::diverge::check(step, self.dt, entries);
        if diverged.is_none() {
            self.metrics.push(step, entries);
            if !(step.is_multiple_of(self.every) || step == self.last || self.forced(step)) {
                return Recorded::Kept;
            }
        }
        if !self.send(step, entries) {
            return Recorded::WriterStopped;
        }
        match diverged {
            None => Recorded::Kept,
            Some(d) => {
                self.diverged = Some(d);
                Recorded::Diverged
            }
        }
    }

    /// True when `step` is a step where the tree changes (taking it off the list).
    #[inline]
    fn forced(&mut self, step: u64) -> bool {
        while self.forced.last().is_some_and(|&k| k < step) {
            self.forced.pop();
        }
        if self.forced.last() == Some(&step) {
            self.forced.pop();
            return true;
        }
        false
    }

    fn send(&mut self, step: u64, entries: &[LogEntry]) -> bool {
        let mut buf = match self.pool.try_recv() {
            Ok(mut v) => {
                v.clear();
                v
            }
            Err(_) => Vec::with_capacity(entries.len()),
        };
        buf.extend_from_slice(entries);
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send(StepRecord { step, entries: buf }).is_ok())
    }

    /// Where the run diverged, once a recorded step did.
    pub fn diverged(&self) -> Option<&Divergence> {
        self.diverged.as_ref()
    }

    /// The metrics of the steps recorded so far, as [`LogSink::finish`] would give them now.
    pub fn summary_so_far(&self) -> Summary {
        self.metrics.clone().finish()
    }

    /// Closes the channel, waits for the writer to flush, and returns the run's summary, where it
    /// diverged, if it did, and the tap.
    pub fn finish(mut self) -> Result<Finished<T>, LogError> {
        self.tx = None;
        let tap = match self.handle.take().map(JoinHandle::join) {
            Some(Ok(Err(LogError::Io(source)))) => {
                // Say which file failed and how far it is readable (disk full, I/O error).
                let last_step = LogReader::open(&self.path).ok().and_then(|mut r| {
                    let mut last = None;
                    while let Ok(Some(rec)) = r.next_record() {
                        last = Some(rec.step);
                    }
                    last
                });
                return Err(LogError::Write {
                    path: self.path.clone(),
                    last_step,
                    source,
                });
            }
            Some(Ok(r)) => r?,
            Some(Err(_)) => return Err(LogError::Writer("the log writer thread panicked".into())),
            None => return Err(LogError::Writer("log sink already finished".into())),
        };
        Ok(Finished {
            summary: self.metrics.finish(),
            diverged: self.diverged,
            tap,
        })
    }
}

/// What a finished [`LogSink`] hands back.
#[derive(Debug)]
pub struct Finished<T> {
    /// The metrics over every step.
    pub summary: Summary,
    /// Where the run diverged, if it did.
    pub diverged: Option<Divergence>,
    /// The tap, having seen every logged record.
    pub tap: T,
}

/// What [`LogSink::record`] did with a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[must_use]
pub enum Recorded {
    /// Taken; the run goes on.
    Kept,
    /// The writer has stopped (it failed; the error comes from [`LogSink::finish`]).
    WriterStopped,
    /// The step diverged: it is logged and the run must stop.
    Diverged,
}
