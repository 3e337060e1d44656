//! The step log of a run, format 2: a JSON header, then fixed-width little-endian records that
//! numpy can memory-map.
//!
//! File layout (`log.bin`, every integer little-endian):
//! ```text
//! offset 0   8 bytes  b"FMLOG\0\0\x02"          magic, last byte = format version
//! offset 8   u64      D = data offset           multiple of 8
//! offset 16  D - 16   JSON header (UTF-8), padded with spaces
//! offset D   records, each R = 8 + N * 152 bytes:
//!            u64 step, then N entries (index = robot id), each laid out as [`ENTRY_FIELDS`]
//! ```
//! The JSON header names the scenario, `dt` [s], `steps`, `log_every`, `level`, every robot with
//! its parent and slot, and the record layout (`record_bytes`, `entry_bytes`, and every field
//! with its name, numpy dtype and byte offset), so a reader needs nothing but this file. The
//! entry layout is the `#[repr(C)]` layout of [`LogEntry`] (a test holds them equal).
//!
//! Every record holds the states of its step and the commands computed from them (the final
//! step, which has no command, carries zeroed commands). The file holds no wall-clock time, so the
//! same scenario and seed give the same bytes. A run that is killed leaves at most one partial
//! record at the end; [`LogReader`] returns every complete record and says how the log ends
//! ([`LogEnd`]).
//!
//! Format 1 (bincode frames, written before December 2026) is recognised and refused with a
//! message that says which version reads it; the bincode crate is no longer a dependency.

use ipc_types::LogEntry;
use ipc_types::agents_to_plant::Command;
use ipc_types::plant_to_agents::RobotState;
use serde::{Deserialize, Serialize};
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::Path;

/// Magic bytes and format version at the start of every log.
pub const MAGIC: [u8; 8] = *b"FMLOG\0\0\x02";

/// The format version this build writes and reads.
pub const VERSION: u8 = 2;

/// Bytes of one robot's entry in a record.
pub const ENTRY_BYTES: usize = 152;

/// Upper bound on the header, to reject a corrupt offset before allocating it [bytes].
const MAX_HEADER: u64 = 1 << 28;

/// One field of an entry: its name, numpy dtype and byte offset in the entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Field {
    /// Column name (the CSV export uses the same names).
    pub name: &'static str,
    /// numpy dtype string: `<f8` (f64), `<u8` (u64) or `<u4` (u32).
    pub dtype: &'static str,
    /// Byte offset in the entry.
    pub offset: usize,
}

const fn f(name: &'static str, dtype: &'static str, offset: usize) -> Field {
    Field {
        name,
        dtype,
        offset,
    }
}

/// The fields of an entry, in file order. Units: x, y [px], theta [rad], v [px/s], w [rad/s],
/// a_v [px/s^2], a_w [rad/s^2] (the state); cmd_step, robot, mode (0 leader, 1 turning,
/// 2 straight, 3 law U), v_d [px/s], w_d [rad/s], r_v [px/s^2], r_w [rad/s^2],
/// tau_l [kg px/s^2], tau_a [kg px^2/s^2], m_hat [kg], i_hat [kg px^2], parent_age [steps],
/// link_fate (delivery step of the state sent on the follower's link at this step, `u64::MAX` if
/// dropped) (the command).
pub const ENTRY_FIELDS: [Field; 20] = [
    f("x", "<f8", 0),
    f("y", "<f8", 8),
    f("theta", "<f8", 16),
    f("v", "<f8", 24),
    f("w", "<f8", 32),
    f("a_v", "<f8", 40),
    f("a_w", "<f8", 48),
    f("cmd_step", "<u8", 56),
    f("robot", "<u4", 64),
    f("mode", "<u4", 68),
    f("v_d", "<f8", 72),
    f("w_d", "<f8", 80),
    f("r_v", "<f8", 88),
    f("r_w", "<f8", 96),
    f("tau_l", "<f8", 104),
    f("tau_a", "<f8", 112),
    f("m_hat", "<f8", 120),
    f("i_hat", "<f8", 128),
    f("parent_age", "<u8", 136),
    f("link_fate", "<u8", 144),
];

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
    /// The run's planned events in step order (`[[events]]`, `--event`).
    pub events: Vec<crate::spec::EventInfo>,
    /// The changes of the tree those events make (slots, parents, failures), per robot, in step
    /// order ([`crate::record::tree`]); every step with one is recorded.
    pub changes: Vec<crate::record::tree::TreeChange>,
}

impl LogHeader {
    /// Bytes of one record: the step and one entry per robot.
    pub fn record_bytes(&self) -> usize {
        8 + self.parents.len() * ENTRY_BYTES
    }
}

/// One robot as the JSON header describes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct RobotJson {
    id: u32,
    parent: Option<u32>,
    /// Separation l_d [px] (`null` for the leader).
    l_d: Option<f64>,
    /// Bearing phi_d [rad] (`null` for the leader).
    phi_d: Option<f64>,
}

/// The JSON header as written in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct HeaderJson {
    format: String,
    version: u8,
    scenario: String,
    dt: f64,
    steps: u64,
    log_every: u64,
    level: String,
    robots: Vec<RobotJson>,
    record_bytes: usize,
    entry_bytes: usize,
    record: Vec<FieldJson>,
    entry: Vec<FieldJson>,
    /// Absent for a run without events.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    events: Vec<crate::spec::EventInfo>,
    /// Absent for a run whose tree never changes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    tree_changes: Vec<crate::record::tree::TreeChange>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct FieldJson {
    name: String,
    dtype: String,
    offset: usize,
}

impl From<&Field> for FieldJson {
    fn from(f: &Field) -> Self {
        Self {
            name: f.name.into(),
            dtype: f.dtype.into(),
            offset: f.offset,
        }
    }
}

impl From<&LogHeader> for HeaderJson {
    fn from(h: &LogHeader) -> Self {
        let robots = h
            .parents
            .iter()
            .zip(&h.slots)
            .enumerate()
            .map(|(i, (p, s))| RobotJson {
                id: i as u32,
                parent: *p,
                l_d: s.map(|s| s.0),
                phi_d: s.map(|s| s.1),
            })
            .collect();
        Self {
            format: "formation-log".into(),
            version: VERSION,
            scenario: h.scenario.clone(),
            dt: h.dt,
            steps: h.steps,
            log_every: h.log_every,
            level: h.level.clone(),
            robots,
            record_bytes: h.record_bytes(),
            entry_bytes: ENTRY_BYTES,
            record: vec![FieldJson::from(&f("step", "<u8", 0))],
            entry: ENTRY_FIELDS.iter().map(FieldJson::from).collect(),
            events: h.events.clone(),
            tree_changes: h.changes.clone(),
        }
    }
}

/// `field {name}: {what}`, the error of one header field.
fn bad(name: &str, what: impl std::fmt::Display) -> LogError {
    LogError::Header(format!("field `{name}`: {what}"))
}

impl HeaderJson {
    /// Checks every field against format 2 and against the others: the format and version, a
    /// positive finite `dt`, `log_every` >= 1, a known `level`, robots numbered 0..N with
    /// parents in range and no cycle, finite slots, and the record layout of N robots.
    fn check(&self) -> Result<(), LogError> {
        if self.format != "formation-log" {
            return Err(bad(
                "format",
                format!("{:?}, not \"formation-log\"", self.format),
            ));
        }
        if self.version != VERSION {
            return Err(bad(
                "version",
                format!("{}; this formation reads version {VERSION}", self.version),
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(bad(
                "dt",
                format!("{}; the step must be positive and finite [s]", self.dt),
            ));
        }
        if self.log_every == 0 {
            return Err(bad(
                "log_every",
                "0; every log_every-th step is logged, so it is at least 1",
            ));
        }
        if self.level != "kinematic" && self.level != "dynamic" {
            return Err(bad(
                "level",
                format!("{:?}; allowed: \"kinematic\", \"dynamic\"", self.level),
            ));
        }
        self.check_robots()?;
        let want: Vec<FieldJson> = ENTRY_FIELDS.iter().map(FieldJson::from).collect();
        if self.entry != want {
            return Err(bad("entry", "the entry layout differs from format 2's"));
        }
        if self.entry_bytes != ENTRY_BYTES {
            return Err(bad(
                "entry_bytes",
                format!("{}; format 2 has {ENTRY_BYTES}", self.entry_bytes),
            ));
        }
        if self.record != [FieldJson::from(&f("step", "<u8", 0))] {
            return Err(bad(
                "record",
                "a record starts with the step (`<u8` at offset 0)",
            ));
        }
        let n = self.robots.len();
        if self.record_bytes != 8 + n * ENTRY_BYTES {
            return Err(bad(
                "record_bytes",
                format!(
                    "{} does not fit {n} robots ({} expected)",
                    self.record_bytes,
                    8 + n * ENTRY_BYTES
                ),
            ));
        }
        Ok(())
    }

    /// Robots numbered 0..N in order, each parent another robot, no cycle, finite slots.
    fn check_robots(&self) -> Result<(), LogError> {
        let n = self.robots.len();
        if n == 0 {
            return Err(bad("robots", "no robot"));
        }
        for (i, r) in self.robots.iter().enumerate() {
            let at = format!("robots[{i}]");
            if r.id as usize != i {
                return Err(bad(
                    &format!("{at}.id"),
                    format!("{}; robots are listed by id, from 0", r.id),
                ));
            }
            match r.parent {
                Some(p) if p as usize >= n => {
                    return Err(bad(
                        &format!("{at}.parent"),
                        format!("{p}; the log has robots 0 to {}", n - 1),
                    ));
                }
                Some(p) if p as usize == i => {
                    return Err(bad(
                        &format!("{at}.parent"),
                        format!("{p}; a robot is not its own parent"),
                    ));
                }
                _ => {}
            }
            for (name, v) in [("l_d", r.l_d), ("phi_d", r.phi_d)] {
                if v.is_some_and(|v| !v.is_finite()) {
                    return Err(bad(&format!("{at}.{name}"), "not a finite number"));
                }
            }
            if r.l_d.is_some() != r.phi_d.is_some() {
                return Err(bad(
                    &format!("{at}.l_d"),
                    "a slot has both l_d and phi_d, or neither",
                ));
            }
        }
        for i in 0..n {
            let mut at = i;
            for _ in 0..=n {
                match self.robots[at].parent {
                    Some(p) => at = p as usize,
                    None => break,
                }
                if at == i {
                    return Err(bad(
                        &format!("robots[{i}].parent"),
                        format!("robot {i} is its own ancestor (a cycle)"),
                    ));
                }
            }
        }
        Ok(())
    }

    fn into_header(self) -> Result<LogHeader, LogError> {
        self.check()?;
        let h = LogHeader {
            scenario: self.scenario,
            dt: self.dt,
            steps: self.steps,
            log_every: self.log_every,
            parents: self.robots.iter().map(|r| r.parent).collect(),
            slots: self.robots.iter().map(|r| r.l_d.zip(r.phi_d)).collect(),
            level: self.level,
            events: self.events,
            changes: self.tree_changes,
        };
        Ok(h)
    }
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
    /// The file is empty (a run that was killed before it wrote the header, or no log at all).
    #[error("the log is empty (0 bytes): the run wrote nothing into it")]
    Empty,
    /// The file does not start with the log magic (holds its first bytes, up to 8).
    #[error("not a formation log (its first bytes are {0:?}, a log starts with \"FMLOG\")")]
    Magic(Vec<u8>),
    /// A format-1 (bincode) log of an earlier version.
    #[error(
        "a format-1 log (bincode frames, written before December 2026); this formation reads format 2. \
         Export it with an earlier formation: `git checkout 6c0e0a5 && cargo run --release -- export DIR --csv`"
    )]
    Legacy,
    /// A format version this build does not know.
    #[error("log format version {0}; this formation reads version 2")]
    Version(u8),
    /// The header is unreadable.
    #[error("log header: {0}")]
    Header(String),
    /// Writing the log failed (disk full, I/O error); what was written stays readable.
    #[error(
        "writing {}: {source}; the log is readable up to {}",
        path.display(),
        last_step.map_or("no step".to_string(), |k| format!("step {k}"))
    )]
    Write {
        /// The log file.
        path: std::path::PathBuf,
        /// The last complete step in the file.
        last_step: Option<u64>,
        /// What went wrong.
        source: io::Error,
    },
    /// The log writer thread stopped without a result.
    #[error("log writer: {0}")]
    Writer(String),
    /// A record does not fit the header (corrupt file).
    #[error("log record {index}: {what}")]
    Record {
        /// Index of the record in the file (0 = first).
        index: u64,
        /// What is wrong.
        what: String,
    },
}

/// Writes a log record by record.
pub struct LogWriter<W: Write> {
    out: W,
    buf: Vec<u8>,
    robots: usize,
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
        let mut json = serde_json::to_vec(&HeaderJson::from(header))
            .map_err(|e| LogError::Header(e.to_string()))?;
        json.push(b'\n');
        let data = (16 + json.len()).next_multiple_of(8);
        json.resize(data - 16, b' ');
        out.write_all(&MAGIC)?;
        out.write_all(&(data as u64).to_le_bytes())?;
        out.write_all(&json)?;
        Ok(Self {
            out,
            buf: Vec::with_capacity(header.record_bytes()),
            robots: header.parents.len(),
        })
    }

    /// Appends one step.
    pub fn write(&mut self, rec: &StepRecord) -> Result<(), LogError> {
        if rec.entries.len() != self.robots {
            return Err(LogError::Record {
                index: rec.step,
                what: format!("{} entries for {} robots", rec.entries.len(), self.robots),
            });
        }
        self.buf.clear();
        self.buf.extend_from_slice(&rec.step.to_le_bytes());
        for e in &rec.entries {
            encode(e, &mut self.buf);
        }
        self.out.write_all(&self.buf)?;
        Ok(())
    }

    /// What has been written so far (the bytes of an in-memory log).
    pub fn get_ref(&self) -> &W {
        &self.out
    }

    /// Flushes everything written so far.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.out.flush()?;
        Ok(())
    }
}

fn encode(e: &LogEntry, out: &mut Vec<u8>) {
    let (s, c) = (&e.state, &e.cmd);
    for v in [s.x, s.y, s.theta, s.v, s.w, s.a_v, s.a_w] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&c.step.to_le_bytes());
    out.extend_from_slice(&c.robot.to_le_bytes());
    out.extend_from_slice(&c.mode.to_le_bytes());
    for v in [
        c.v_d, c.w_d, c.r_v, c.r_w, c.tau_l, c.tau_a, c.m_hat, c.i_hat,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&c.parent_age.to_le_bytes());
    out.extend_from_slice(&c.link_fate.to_le_bytes());
}

/// Reads little-endian values off the front of a byte slice.
struct Cursor<'a>(&'a [u8]);

impl Cursor<'_> {
    fn take<const K: usize>(&mut self) -> [u8; K] {
        let (head, rest) = self.0.split_at(K);
        self.0 = rest;
        head.try_into().expect("split_at gives K bytes")
    }
    fn f8(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn u8(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn u4(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
}

fn decode(bytes: &[u8]) -> LogEntry {
    let mut c = Cursor(bytes);
    let state = RobotState {
        x: c.f8(),
        y: c.f8(),
        theta: c.f8(),
        v: c.f8(),
        w: c.f8(),
        a_v: c.f8(),
        a_w: c.f8(),
    };
    let cmd = Command {
        step: c.u8(),
        robot: c.u4(),
        mode: c.u4(),
        v_d: c.f8(),
        w_d: c.f8(),
        r_v: c.f8(),
        r_w: c.f8(),
        tau_l: c.f8(),
        tau_a: c.f8(),
        m_hat: c.f8(),
        i_hat: c.f8(),
        parent_age: c.u8(),
        link_fate: c.u8(),
    };
    LogEntry { state, cmd }
}

/// How a log ends, known once every record has been read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogEnd {
    /// The last record is the run's last step.
    Complete,
    /// The records stop at a record boundary before the run's last step (the run was stopped,
    /// or the orchestrator was killed between two writes).
    Stopped {
        /// The last step in the log (`None`: no record at all).
        last_step: Option<u64>,
    },
    /// A partial record follows the last complete one (the writer was killed mid-record).
    Torn {
        /// The last complete step in the log (`None`: no complete record).
        last_step: Option<u64>,
        /// Bytes of the partial record that were left out.
        trailing_bytes: usize,
    },
}

impl LogEnd {
    /// A sentence for a user: how the log ends, `None` when it is complete.
    pub fn describe(&self, steps: u64) -> Option<String> {
        let upto = |s: &Option<u64>| match s {
            Some(k) => format!("ends at step {k} of {steps}"),
            None => "holds no complete step".into(),
        };
        match self {
            Self::Complete => None,
            Self::Stopped { last_step } => Some(format!(
                "the log {} (the run stopped early)",
                upto(last_step)
            )),
            Self::Torn {
                last_step,
                trailing_bytes,
            } => Some(format!(
                "the log {}; a partial record of {trailing_bytes} bytes after it was left out (the run was killed)",
                upto(last_step)
            )),
        }
    }
}

/// Reads a log record by record.
pub struct LogReader<R: Read> {
    inp: R,
    buf: Vec<u8>,
    /// The header read at open.
    pub header: LogHeader,
    index: u64,
    last_step: Option<u64>,
    end: Option<LogEnd>,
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
        let got = read_full(&mut inp, &mut magic)?;
        if got == 0 {
            return Err(LogError::Empty);
        }
        if got < 8 || magic[..7] != MAGIC[..7] {
            return Err(LogError::Magic(magic[..got].to_vec()));
        }
        match magic[7] {
            1 => return Err(LogError::Legacy),
            VERSION => {}
            v => return Err(LogError::Version(v)),
        }
        let mut off = [0u8; 8];
        if read_full(&mut inp, &mut off)? < 8 {
            return Err(LogError::Header("the file ends inside the header".into()));
        }
        let data = u64::from_le_bytes(off);
        if !(16..=MAX_HEADER).contains(&data) {
            return Err(LogError::Header(format!("data offset {data} out of range")));
        }
        let mut json = vec![0u8; data as usize - 16];
        if read_full(&mut inp, &mut json)? < json.len() {
            return Err(LogError::Header("the file ends inside the header".into()));
        }
        let header = serde_json::from_slice::<HeaderJson>(&json)
            .map_err(|e| LogError::Header(e.to_string()))?
            .into_header()?;
        Ok(Self {
            inp,
            buf: vec![0; header.record_bytes()],
            header,
            index: 0,
            last_step: None,
            end: None,
        })
    }

    /// The next complete record, `None` at the end of the file or before a partial record.
    pub fn next_record(&mut self) -> Result<Option<StepRecord>, LogError> {
        if self.end.is_some() {
            return Ok(None);
        }
        let got = read_full(&mut self.inp, &mut self.buf)?;
        if got < self.buf.len() {
            self.end = Some(self.ending(got));
            return Ok(None);
        }
        let step = u64::from_le_bytes(self.buf[..8].try_into().expect("8 bytes"));
        if step > self.header.steps || self.last_step.is_some_and(|s| step <= s) {
            return Err(LogError::Record {
                index: self.index,
                what: format!("step {step} after {:?} (corrupt file)", self.last_step),
            });
        }
        let entries = self.buf[8..]
            .chunks_exact(ENTRY_BYTES)
            .map(decode)
            .collect();
        self.index += 1;
        self.last_step = Some(step);
        Ok(Some(StepRecord { step, entries }))
    }

    fn ending(&self, trailing: usize) -> LogEnd {
        match (trailing, self.last_step) {
            (0, Some(k)) if k == self.header.steps => LogEnd::Complete,
            (0, last_step) => LogEnd::Stopped { last_step },
            (trailing_bytes, last_step) => LogEnd::Torn {
                last_step,
                trailing_bytes,
            },
        }
    }

    /// How the log ends; `None` until [`LogReader::next_record`] has returned `None`.
    pub fn end(&self) -> Option<LogEnd> {
        self.end
    }

    /// Every remaining complete record.
    pub fn records(mut self) -> Result<Vec<StepRecord>, LogError> {
        let mut out = Vec::new();
        while let Some(r) = self.next_record()? {
            out.push(r);
        }
        Ok(out)
    }
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_full<R: Read>(inp: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match inp.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

#[cfg(test)]
mod fuzz;
#[cfg(test)]
mod tests;
