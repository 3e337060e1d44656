//! One point of a `formation sweep` grid and what its run gave (rows of `sweep.csv`).

use crate::record::metrics::Summary;

/// The value of one axis at a grid point, typed for the table: an axis whose values are all
/// integers is an integer column, all numbers a float column, all booleans a boolean column,
/// anything else text as given. Durations are floats in milliseconds.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// A whole number.
    Int(i64),
    /// A number.
    Float(f64),
    /// A boolean.
    Bool(bool),
    /// Text, as given on the command line or in the experiment.
    Text(String),
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Cell::Int(n) => write!(f, "{n}"),
            Cell::Float(x) => write!(f, "{x}"),
            Cell::Bool(b) => write!(f, "{b}"),
            Cell::Text(t) => f.write_str(t),
        }
    }
}

impl Cell {
    /// The value as JSON (numbers stay numbers).
    pub fn json(&self) -> serde_json::Value {
        match self {
            Cell::Int(n) => (*n).into(),
            Cell::Float(x) => (*x).into(),
            Cell::Bool(b) => (*b).into(),
            Cell::Text(t) => t.as_str().into(),
        }
    }
}

/// One grid point's result.
#[derive(Debug, Clone)]
pub struct Point {
    /// The run's folder name under `runs/`.
    pub name: String,
    /// The value of every axis but the seed, in the order of the sweep's columns.
    pub axes: Vec<Cell>,
    /// Seed.
    pub seed: u64,
    /// The run's summary (None when the run failed).
    pub summary: Option<Summary>,
    /// `ok`, `diverged` (the summary covers the steps up to it) or `failed`.
    pub status: &'static str,
    /// Why the run diverged or failed (empty when ok).
    pub reason: String,
    /// Depth of each follower in the formation tree (1 = follows the leader), by follower order.
    pub depth: Vec<u32>,
}
