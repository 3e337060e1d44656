//! `log.csv`: one row per (logged step, robot) with the columns of [`super::rows::COLUMNS`].
//!
//! Floats are printed shortest-round-trip (`{}` of `f64`): parsing a cell gives back the exact
//! value in the log. Cells that do not apply (the leader's parent, l, phi, errors and link) are
//! empty, which pandas reads as NaN.

use super::rows::{COLUMNS, Clock, derived};
use super::{EncodeError, Sink};
use crate::record::log::{LogHeader, StepRecord};
use ipc_types::LogEntry;
use std::io::{self, Write};

/// The CSV header row.
pub fn csv_header() -> String {
    COLUMNS.join(",")
}

/// Writes the CSV table.
pub struct CsvSink<W: Write> {
    out: W,
    tree: crate::record::tree::Tree,
    clock: Clock,
    rows: u64,
}

impl<W: Write> CsvSink<W> {
    /// Writes the header row to `out`.
    pub fn new(mut out: W, header: &LogHeader) -> io::Result<Self> {
        writeln!(out, "{}", csv_header())?;
        Ok(Self {
            out,
            tree: crate::record::tree::Tree::of_header(header),
            clock: Clock::new(header.dt),
            rows: 0,
        })
    }

    fn write_step(&mut self, rec: &StepRecord) -> io::Result<()> {
        let t = self.clock.text(rec.step);
        self.tree.at_record(rec);
        for (robot, e) in rec.entries.iter().enumerate() {
            let d = derived(&self.tree, rec.step, robot, &rec.entries);
            let parent = d.map_or(String::new(), |d| d.parent.to_string());
            write!(self.out, "{},{t},{robot},{parent},", rec.step)?;
            write_logged(&mut self.out, e)?;
            match d {
                Some(d) => {
                    let delay = d.link_delay.map_or(String::new(), |k| k.to_string());
                    writeln!(
                        self.out,
                        ",{},{delay},{},{},{},{}",
                        d.link_dropped, d.l, d.phi, d.err_l, d.err_phi
                    )?;
                }
                None => writeln!(self.out, ",,,,,,")?,
            }
            self.rows += 1;
        }
        Ok(())
    }
}

/// Writes the logged columns of one entry, `x` to `parent_age` (no newline).
fn write_logged<W: Write>(out: &mut W, e: &LogEntry) -> io::Result<()> {
    let (s, c) = (&e.state, &e.cmd);
    write!(
        out,
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        s.x,
        s.y,
        s.theta,
        s.v,
        s.w,
        s.a_v,
        s.a_w,
        c.mode,
        c.v_d,
        c.w_d,
        c.r_v,
        c.r_w,
        c.tau_l,
        c.tau_a,
        c.m_hat,
        c.i_hat,
        c.parent_age
    )
}

impl<W: Write> Sink for CsvSink<W> {
    fn record(&mut self, rec: &StepRecord) -> Result<(), EncodeError> {
        Ok(self.write_step(rec)?)
    }

    fn finish(self: Box<Self>) -> Result<u64, EncodeError> {
        let rows = self.rows;
        super::flush(self.out)?;
        Ok(rows)
    }
}
