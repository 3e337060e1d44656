//! `log.parquet`: the table of [`super::rows::COLUMNS`] as typed Parquet columns (uncompressed,
//! one row group per 65,536 rows); the derived columns are nullable (null for the leader).
//!
//! `pandas.read_parquet` (pyarrow) gives the same frame as `pandas.read_csv` of the CSV export.

use super::rows::{COLUMNS, Clock, derived};
use super::{EncodeError, Sink};
use crate::record::log::{LogHeader, StepRecord};
use parquet::data_type::{DoubleType, Int32Type, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;
use std::io::Write;
use std::sync::Arc;

/// Rows buffered before a row group is written.
const ROW_GROUP: usize = 1 << 16;

/// Physical type of each column of [`COLUMNS`], and whether it may be null.
const TYPES: [(Kind, bool); 27] = {
    use Kind::{F64, I32, I64};
    [
        (I64, false), // step
        (F64, false), // t
        (I32, false), // robot
        (I32, true),  // parent
        (F64, false), // x
        (F64, false), // y
        (F64, false), // theta
        (F64, false), // v
        (F64, false), // w
        (F64, false), // a_v
        (F64, false), // a_w
        (I32, false), // mode
        (F64, false), // v_d
        (F64, false), // w_d
        (F64, false), // r_v
        (F64, false), // r_w
        (F64, false), // tau_l
        (F64, false), // tau_a
        (F64, false), // m_hat
        (F64, false), // i_hat
        (I64, false), // parent_age
        (I32, true),  // link_dropped
        (I64, true),  // link_delay
        (F64, true),  // l
        (F64, true),  // phi
        (F64, true),  // err_l
        (F64, true),  // err_phi
    ]
};

#[derive(Debug, Clone, Copy)]
enum Kind {
    F64,
    I64,
    I32,
}

/// One cell of a row.
#[derive(Debug, Clone, Copy)]
enum Cell {
    F(f64),
    I(i64),
    Null,
}

/// The buffered values of one column.
#[derive(Debug, Default)]
struct Column {
    f: Vec<f64>,
    i64: Vec<i64>,
    i32: Vec<i32>,
    defs: Vec<i16>,
}

/// The Parquet schema of the table.
fn schema() -> String {
    let fields: Vec<String> = COLUMNS
        .iter()
        .zip(TYPES)
        .map(|(name, (kind, null))| {
            let rep = if null { "optional" } else { "required" };
            let ty = match kind {
                Kind::F64 => "double",
                Kind::I64 => "int64",
                Kind::I32 => "int32",
            };
            format!("{rep} {ty} {name};")
        })
        .collect();
    format!("message formation_log {{ {} }}", fields.join(" "))
}

/// Writes the Parquet table.
pub struct ParquetSink<W: Write + Send> {
    writer: SerializedFileWriter<W>,
    tree: crate::record::tree::Tree,
    clock: Clock,
    cols: Vec<Column>,
    buffered: usize,
    rows: u64,
}

impl<W: Write + Send> ParquetSink<W> {
    /// Starts a Parquet file on `out`.
    pub fn new(out: W, header: &LogHeader) -> Result<Self, EncodeError> {
        let schema = parse_message_type(&schema())?;
        let props = WriterProperties::builder()
            .set_created_by(format!("formation {}", env!("CARGO_PKG_VERSION")))
            .build();
        let writer = SerializedFileWriter::new(out, Arc::new(schema), Arc::new(props))?;
        Ok(Self {
            writer,
            tree: crate::record::tree::Tree::of_header(header),
            clock: Clock::new(header.dt),
            cols: (0..COLUMNS.len()).map(|_| Column::default()).collect(),
            buffered: 0,
            rows: 0,
        })
    }

    fn row(&self, rec: &StepRecord, robot: usize) -> [Cell; 27] {
        let (s, c) = (&rec.entries[robot].state, &rec.entries[robot].cmd);
        let d = derived(&self.tree, rec.step, robot, &rec.entries);
        let opt_f = |v: Option<f64>| v.map_or(Cell::Null, Cell::F);
        let opt_i = |v: Option<i64>| v.map_or(Cell::Null, Cell::I);
        let (f, i) = (Cell::F, Cell::I);
        [
            i(rec.step as i64),
            f(self.clock.seconds(rec.step)),
            i(robot as i64),
            opt_i(d.map(|d| i64::from(d.parent))),
            f(s.x),
            f(s.y),
            f(s.theta),
            f(s.v),
            f(s.w),
            f(s.a_v),
            f(s.a_w),
            i(i64::from(c.mode)),
            f(c.v_d),
            f(c.w_d),
            f(c.r_v),
            f(c.r_w),
            f(c.tau_l),
            f(c.tau_a),
            f(c.m_hat),
            f(c.i_hat),
            i(c.parent_age as i64),
            opt_i(d.map(|d| i64::from(d.link_dropped))),
            opt_i(d.and_then(|d| d.link_delay).map(|k| k as i64)),
            opt_f(d.map(|d| d.l)),
            opt_f(d.map(|d| d.phi)),
            opt_f(d.map(|d| d.err_l)),
            opt_f(d.map(|d| d.err_phi)),
        ]
    }

    fn push(&mut self, row: &[Cell; 27]) {
        for ((col, cell), (kind, null)) in self.cols.iter_mut().zip(row).zip(TYPES) {
            if null {
                col.defs.push(i16::from(!matches!(cell, Cell::Null)));
            }
            match (kind, *cell) {
                (Kind::F64, Cell::F(v)) => col.f.push(v),
                (Kind::I64, Cell::I(v)) => col.i64.push(v),
                (Kind::I32, Cell::I(v)) => col.i32.push(v as i32),
                (_, Cell::Null) => {}
                _ => unreachable!("a cell of the column's kind"),
            }
        }
        self.buffered += 1;
    }

    fn flush_group(&mut self) -> parquet::errors::Result<()> {
        if self.buffered == 0 {
            return Ok(());
        }
        let mut group = self.writer.next_row_group()?;
        for (col, (kind, null)) in self.cols.iter_mut().zip(TYPES) {
            let mut w = group.next_column()?.expect("one writer per column");
            let defs = null.then_some(col.defs.as_slice());
            match kind {
                Kind::F64 => w.typed::<DoubleType>().write_batch(&col.f, defs, None)?,
                Kind::I64 => w.typed::<Int64Type>().write_batch(&col.i64, defs, None)?,
                Kind::I32 => w.typed::<Int32Type>().write_batch(&col.i32, defs, None)?,
            };
            w.close()?;
            *col = Column::default();
        }
        group.close()?;
        self.rows += self.buffered as u64;
        self.buffered = 0;
        Ok(())
    }
}

impl<W: Write + Send> Sink for ParquetSink<W> {
    fn record(&mut self, rec: &StepRecord) -> Result<(), EncodeError> {
        self.tree.at_record(rec);
        for robot in 0..rec.entries.len() {
            let row = self.row(rec, robot);
            self.push(&row);
        }
        if self.buffered >= ROW_GROUP {
            self.flush_group()?;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<u64, EncodeError> {
        self.flush_group()?;
        let rows = self.rows;
        let out = self.writer.into_inner()?;
        super::flush(out)?;
        Ok(rows)
    }
}
