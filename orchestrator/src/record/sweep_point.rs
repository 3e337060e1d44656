//! One point of a `formation sweep` grid and what its run gave (a row of `sweep.csv`, a mark in
//! the sweep figures).

use crate::record::metrics::Summary;

/// One grid point's result.
#[derive(Debug, Clone)]
pub struct Point {
    /// Latency [ms].
    pub latency_ms: f64,
    /// Loss probability.
    pub loss: f64,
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
