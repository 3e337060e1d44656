//! The binary step log of a run: a versioned header, then one framed record per logged step.
//!
//! File layout (`log.bin`):
//! ```text
//! b"FMLOG\0\0\x01"                         8-byte magic, last byte = format version
//! u32 LE length, bincode 2 (standard) LogHeader
//! repeated: u32 LE length, bincode 2 (standard) StepRecord
//! ```
//! Every record holds the states of its step and the commands computed from them (the final
//! step, which has no command, carries zeroed commands). The file holds no wall-clock time, so the
//! same scenario and seed give the same bytes.

use ipc_types::LogEntry;
use serde::{Deserialize, Serialize};
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::Path;

/// Magic bytes and format version at the start of every log.
pub const MAGIC: [u8; 8] = *b"FMLOG\0\0\x01";

/// Upper bound on one frame, to reject a corrupt length before allocating it [bytes].
const MAX_FRAME: usize = 1 << 30;

/// What the log is about, written once at its start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHeader {
    /// Scenario name.
    pub scenario: String,
    /// Step [s].
    pub dt: f64,
    /// Number of steps of the run (records go up to and including this step).
    pub steps: u64,
    /// Every `log_every`-th step is recorded (and always the last one).
    pub log_every: u64,
    /// Parent of each robot (`None` for the leader).
    pub parents: Vec<Option<u32>>,
    /// Slot `(l_d [px], phi_d [rad])` of each robot (`None` for the leader).
    pub slots: Vec<Option<(f64, f64)>>,
    /// `"kinematic"` or `"dynamic"`.
    pub level: String,
}

/// One logged step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// The step.
    pub step: u64,
    /// One entry per robot, index = robot id.
    pub entries: Vec<LogEntry>,
}

/// Errors of reading or writing a log.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file system failed.
    #[error("log I/O: {0}")]
    Io(#[from] io::Error),
    /// The file does not start with the log magic or has another version.
    #[error("not a formation log (bad magic or version {0:?})")]
    Magic([u8; 8]),
    /// A frame could not be encoded or decoded.
    #[error("log frame: {0}")]
    Codec(String),
}

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Writes a log frame by frame.
pub struct LogWriter<W: Write> {
    out: W,
    buf: Vec<u8>,
}

impl LogWriter<BufWriter<std::fs::File>> {
    /// Creates `path` and writes the magic and the header.
    pub fn create(path: &Path, header: &LogHeader) -> Result<Self, LogError> {
        let f = std::fs::File::create(path)?;
        Self::new(BufWriter::with_capacity(1 << 20, f), header)
    }
}

impl<W: Write> LogWriter<W> {
    /// Writes the magic and the header to `out`.
    pub fn new(mut out: W, header: &LogHeader) -> Result<Self, LogError> {
        out.write_all(&MAGIC)?;
        let mut w = Self {
            out,
            buf: Vec::with_capacity(4096),
        };
        w.frame(header)?;
        Ok(w)
    }

    fn frame<T: Serialize>(&mut self, v: &T) -> Result<(), LogError> {
        self.buf.clear();
        bincode::serde::encode_into_std_write(v, &mut self.buf, config())
            .map_err(|e| LogError::Codec(e.to_string()))?;
        self.out.write_all(&(self.buf.len() as u32).to_le_bytes())?;
        self.out.write_all(&self.buf)?;
        Ok(())
    }

    /// Appends one step.
    pub fn write(&mut self, rec: &StepRecord) -> Result<(), LogError> {
        self.frame(rec)
    }

    /// Flushes everything written so far.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.out.flush()?;
        Ok(())
    }
}

/// Reads a log frame by frame.
pub struct LogReader<R: Read> {
    inp: R,
    buf: Vec<u8>,
    /// The header read at open.
    pub header: LogHeader,
}

impl LogReader<BufReader<std::fs::File>> {
    /// Opens `path` and reads its header.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        Self::new(BufReader::with_capacity(
            1 << 20,
            std::fs::File::open(path)?,
        ))
    }
}

impl<R: Read> LogReader<R> {
    /// Reads the magic and the header from `inp`.
    pub fn new(mut inp: R) -> Result<Self, LogError> {
        let mut magic = [0u8; 8];
        inp.read_exact(&mut magic)?;
        if magic != MAGIC {
            return Err(LogError::Magic(magic));
        }
        let mut buf = Vec::new();
        let header =
            read_frame(&mut inp, &mut buf)?.ok_or_else(|| LogError::Codec("no header".into()))?;
        Ok(Self { inp, buf, header })
    }

    /// The next record, `None` at the end of the file.
    pub fn next_record(&mut self) -> Result<Option<StepRecord>, LogError> {
        read_frame(&mut self.inp, &mut self.buf)
    }

    /// Every remaining record.
    pub fn records(mut self) -> Result<Vec<StepRecord>, LogError> {
        let mut out = Vec::new();
        while let Some(r) = self.next_record()? {
            out.push(r);
        }
        Ok(out)
    }
}

fn read_frame<R: Read, T: for<'de> Deserialize<'de>>(
    inp: &mut R,
    buf: &mut Vec<u8>,
) -> Result<Option<T>, LogError> {
    let mut len = [0u8; 4];
    match inp.read_exact(&mut len) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(e.into()),
    }
    let len = u32::from_le_bytes(len) as usize;
    if len > MAX_FRAME {
        return Err(LogError::Codec(format!("frame of {len} bytes")));
    }
    buf.resize(len, 0);
    inp.read_exact(buf)?;
    let (v, _) = bincode::serde::decode_from_slice(buf, config())
        .map_err(|e| LogError::Codec(e.to_string()))?;
    Ok(Some(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_round_trips_header_and_records() {
        let header = LogHeader {
            scenario: "t".into(),
            dt: 0.0005,
            steps: 2,
            log_every: 1,
            parents: vec![None, Some(0)],
            slots: vec![None, Some((100.0, 1.5))],
            level: "dynamic".into(),
        };
        let mut bytes = Vec::new();
        let mut w = LogWriter::new(&mut bytes, &header).unwrap();
        let mut rec = StepRecord {
            step: 0,
            entries: vec![LogEntry::default(); 2],
        };
        rec.entries[1].state.x = 1.25;
        w.write(&rec).unwrap();
        rec.step = 1;
        w.write(&rec).unwrap();
        w.flush().unwrap();
        let r = LogReader::new(bytes.as_slice()).unwrap();
        assert_eq!(r.header, header);
        let recs = r.records().unwrap();
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[1].step, 1);
        assert_eq!(recs[1].entries[1].state.x, 1.25);
    }

    #[test]
    fn a_file_that_is_not_a_log_is_refused() {
        let bytes = b"NOTALOG!\0\0\0\0".to_vec();
        assert!(matches!(
            LogReader::new(bytes.as_slice()),
            Err(LogError::Magic(_))
        ));
    }
}
