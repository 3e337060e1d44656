//! The sweep's tidy table, typed: one row per (run, follower), every axis a column of its own,
//! then the seed, the follower's summary and link, the run's leader tracking, its status and
//! reason, and its folder under `runs/`. [`Table::csv`] prints it as `sweep.csv`; `parquet` writes it as `sweep.parquet`.

use crate::record::sweep_point::{Cell, Point};
use std::fmt::Write as _;

/// A value of the table.
#[derive(Debug, Clone, PartialEq)]
pub enum Val {
    /// A whole number.
    I(i64),
    /// A number.
    F(f64),
    /// A boolean.
    B(bool),
    /// Text.
    S(String),
    /// Nothing (a failed run's numbers, a follower without a settling time).
    Null,
}

/// A column's type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ty {
    /// 64-bit integers.
    I64,
    /// 64-bit floats.
    F64,
    /// Booleans.
    Bool,
    /// UTF-8 text.
    Text,
}

/// The columns of every follower row after the axes and the seed, and their types.
const FOLLOWER_COLUMNS: [(&str, Ty); 22] = [
    ("follower", Ty::I64),
    ("depth", Ty::I64),
    ("rms_err_l", Ty::F64),
    ("peak_err_l", Ty::F64),
    ("rms_err_phi", Ty::F64),
    ("max_err_phi", Ty::F64),
    ("final_err_l", Ty::F64),
    ("final_err_phi", Ty::F64),
    ("settling_time_s", Ty::F64),
    ("within_band", Ty::Bool),
    ("loss_seen", Ty::F64),
    ("mean_delay_ms", Ty::F64),
    ("max_delay_ms", Ty::F64),
    ("longest_outage_s", Ty::F64),
    ("min_distance_px", Ty::F64),
    ("contacts", Ty::I64),
    ("contact_s", Ty::F64),
    ("leader_final_tracking_err", Ty::F64),
    ("leader_max_tracking_err", Ty::F64),
    ("status", Ty::Text),
    ("reason", Ty::Text),
    ("run", Ty::Text),
];

/// The typed table.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub names: Vec<String>,
    /// Column types.
    pub types: Vec<Ty>,
    /// Rows, one value per column.
    pub rows: Vec<Vec<Val>>,
}

fn cell_val(c: &Cell) -> Val {
    match c {
        Cell::Int(n) => Val::I(*n),
        Cell::Float(x) => Val::F(*x),
        Cell::Bool(b) => Val::B(*b),
        Cell::Text(t) => Val::S(t.clone()),
    }
}

fn cell_ty(c: Option<&Cell>) -> Ty {
    match c {
        Some(Cell::Int(_)) => Ty::I64,
        Some(Cell::Float(_)) => Ty::F64,
        Some(Cell::Bool(_)) => Ty::Bool,
        _ => Ty::Text,
    }
}

/// The table of `points`, whose axis columns are `columns`.
pub fn table(columns: &[String], points: &[Point]) -> Table {
    let mut names: Vec<String> = columns.to_vec();
    let mut types: Vec<Ty> = (0..columns.len())
        .map(|i| cell_ty(points.first().and_then(|p| p.axes.get(i))))
        .collect();
    names.push("seed".into());
    types.push(Ty::I64);
    for (n, t) in FOLLOWER_COLUMNS {
        names.push(n.into());
        types.push(t);
    }
    let mut rows = Vec::new();
    for p in points {
        let mut head: Vec<Val> = p.axes.iter().map(cell_val).collect();
        head.push(Val::I(p.seed as i64));
        let tail = [
            Val::S(p.status.into()),
            Val::S(p.reason.clone()),
            Val::S(p.name.clone()),
        ];
        let Some(sum) = &p.summary else {
            let mut row = head;
            row.extend(std::iter::repeat_n(Val::Null, FOLLOWER_COLUMNS.len() - 3));
            row.extend(tail);
            rows.push(row);
            continue;
        };
        let opt = |v: Option<f64>| v.map_or(Val::Null, Val::F);
        for (f, depth) in sum.followers.iter().zip(&p.depth) {
            let link = sum.links.iter().find(|l| l.follower == f.id);
            let near = sum
                .contacts
                .as_ref()
                .and_then(|c| c.robots.get(f.id as usize));
            let mut row = head.clone();
            row.extend([
                Val::I(i64::from(f.id)),
                Val::I(i64::from(*depth)),
                Val::F(f.rms_err_l),
                Val::F(f.peak_err_l),
                Val::F(f.rms_err_phi),
                Val::F(f.max_err_phi),
                Val::F(f.final_err_l),
                Val::F(f.final_err_phi),
                opt(f.settling_time_s),
                Val::B(f.within_band),
                opt(link.map(|l| l.loss_rate)),
                opt(link.map(|l| l.mean_delay_s * 1e3)),
                opt(link.map(|l| l.max_delay_s * 1e3)),
                opt(link.map(|l| l.longest_outage_s)),
                opt(near.and_then(|c| c.min_distance_px)),
                near.map_or(Val::Null, |c| Val::I(c.contacts as i64)),
                opt(near.map(|c| c.contact_s)),
                Val::F(sum.leader.final_tracking_err),
                Val::F(sum.leader.max_tracking_err),
            ]);
            row.extend(tail.clone());
            rows.push(row);
        }
    }
    Table { names, types, rows }
}

impl Table {
    /// The table as CSV: numbers shortest round trip, empty cells for nothing, text quoted when
    /// it holds a comma, a quote, a space or a line break.
    pub fn csv(&self) -> String {
        let mut s = self
            .names
            .iter()
            .map(|n| csv_text(n))
            .collect::<Vec<_>>()
            .join(",");
        s.push('\n');
        for row in &self.rows {
            for (i, v) in row.iter().enumerate() {
                if i > 0 {
                    s.push(',');
                }
                let _ = match v {
                    Val::I(n) => write!(s, "{n}"),
                    Val::F(x) => write!(s, "{x}"),
                    Val::B(b) => write!(s, "{b}"),
                    Val::S(t) => write!(s, "{}", csv_text(t)),
                    Val::Null => Ok(()),
                };
            }
            s.push('\n');
        }
        s
    }
}

/// A CSV cell holding text: quoted (inner quotes doubled) when it needs to be.
pub fn csv_text(t: &str) -> String {
    if t.contains([',', '"', '\n', ' ']) {
        format!("\"{}\"", t.replace('"', "\"\""))
    } else {
        t.to_owned()
    }
}
