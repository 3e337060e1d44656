//! What a run records and reports, and what reads it back: the log (format 2, documented in
//! docs/log-format.md) and the sink that writes it off the step path, the metrics, the
//! divergence check, `summary.json` and its table for the terminal, the exports (CSV, Parquet,
//! MCAP), the Foxglove channels of a step (live view and MCAP) and `formation summarize`.
//!
//! May import `scenario` and `spec`; never `run`, `process`, `cli` or `plot`.

pub mod clock;
pub mod contacts;
pub mod diverge;
pub mod export;
pub mod foxglove;
mod link_stats;
pub mod log;
pub mod metrics;
mod recovery;
pub mod sink;
pub mod snapshot;
pub mod summarize;
pub mod summary;
pub mod sweep_point;
pub mod table;
pub mod traces;
pub mod tree;
