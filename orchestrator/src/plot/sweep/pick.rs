//! Which columns of the table the figures show: `--x`, `--y` and `--metric` checked against it,
//! or their defaults (the first two axes with more than one value, `rms_err_l`).

use super::grid::Levels;
use super::names::companion;
use super::{Choice, SweepPlotError};
use crate::sweep::{Table, Ty, Val};

/// The metric drawn without `--metric`.
pub const DEFAULT_METRIC: &str = "rms_err_l";

/// Follower columns that are numbers but no metric.
const NOT_METRICS: [&str; 2] = ["follower", "depth"];

/// Where the columns the figures need sit in the table.
#[derive(Debug, Clone)]
pub(super) struct Columns {
    /// The seed, after the axis columns.
    pub(super) seed: usize,
    status: usize,
    run: Option<usize>,
    /// A follower's depth in the formation tree.
    pub(super) depth: Option<usize>,
    /// Whether a follower stayed inside the formation band.
    pub(super) band: Option<usize>,
}

impl Columns {
    /// The columns of `t`; a table without `seed` and `status` is no sweep's.
    pub(super) fn find(t: &Table) -> Result<Self, SweepPlotError> {
        let at = |name: &str| t.names.iter().position(|n| n == name);
        let need = |name: &'static str| at(name).ok_or(SweepPlotError::NotASweep(name));
        Ok(Self {
            seed: need("seed")?,
            status: need("status")?,
            run: at("run"),
            depth: at("depth"),
            band: at("within_band"),
        })
    }

    /// The status of the run of `row`: `ok`, `diverged`, `failed`.
    pub(super) fn status<'a>(&self, row: &'a [Val]) -> &'a str {
        match &row[self.status] {
            Val::S(s) => s,
            _ => "without a status",
        }
    }

    /// What tells the run of `row` from another: its axes, seed and folder.
    pub(super) fn run_key(&self, row: &[Val]) -> String {
        let mut key = format!("{:?}", &row[..=self.seed]);
        if let Some(Val::S(s)) = self.run.map(|c| &row[c]) {
            key.push_str(s);
        }
        key
    }

    /// The metric columns: the numeric follower columns.
    pub(super) fn metrics(&self, t: &Table) -> Vec<usize> {
        (self.seed + 1..t.names.len())
            .filter(|&c| matches!(t.types[c], Ty::I64 | Ty::F64))
            .filter(|&c| !NOT_METRICS.contains(&t.names[c].as_str()))
            .collect()
    }
}

/// The columns chosen.
#[derive(Debug, Clone, Copy)]
pub(super) struct Picked {
    /// The x axis.
    pub(super) x: usize,
    /// The y axis (series of the lines, rows of the heat map).
    pub(super) y: Option<usize>,
    /// The metric.
    pub(super) metric: usize,
    /// The metric drawn beside it in `sweep-lines`.
    pub(super) companion: Option<usize>,
}

/// The axis `name` (a column before the seed; `latency` finds `latency_ms`).
fn axis(
    t: &Table,
    cols: &Columns,
    flag: &'static str,
    name: &str,
) -> Result<usize, SweepPlotError> {
    let axes = &t.names[..cols.seed];
    axes.iter()
        .position(|n| n == name)
        .or_else(|| axes.iter().position(|n| *n == format!("{name}_ms")))
        .ok_or_else(|| SweepPlotError::UnknownAxis {
            flag,
            name: name.to_owned(),
            axes: axes.to_vec(),
        })
}

/// The columns `choice` asks for in `t`; `None` when it leaves the x axis to the table and
/// no axis has more than one value.
pub(super) fn pick(
    t: &Table,
    cols: &Columns,
    choice: &Choice,
) -> Result<Option<Picked>, SweepPlotError> {
    let metrics = cols.metrics(t);
    let wanted = choice.metric.as_deref().unwrap_or(DEFAULT_METRIC);
    let metric = metrics
        .iter()
        .copied()
        .find(|&c| t.names[c] == wanted)
        .ok_or_else(|| SweepPlotError::UnknownMetric {
            name: wanted.to_owned(),
            metrics: metrics.iter().map(|&c| t.names[c].clone()).collect(),
        })?;
    let given = |flag, n: &Option<String>| n.as_deref().map(|n| axis(t, cols, flag, n)).transpose();
    let (x, y) = (given("--x", &choice.x)?, given("--y", &choice.y)?);
    if x.is_some() && x == y {
        return Err(SweepPlotError::SameAxis(t.names[x.unwrap_or(0)].clone()));
    }
    let mut varied = (0..cols.seed).filter(|&c| Levels::of(t, c).len() > 1);
    let Some(x) = x.or_else(|| varied.find(|c| Some(*c) != y)) else {
        return Ok(None);
    };
    let y = y.or_else(|| (0..cols.seed).find(|&c| c != x && Levels::of(t, c).len() > 1));
    let companion = companion(&t.names[metric])
        .and_then(|name| metrics.iter().copied().find(|&c| t.names[c] == name));
    Ok(Some(Picked {
        x,
        y,
        metric,
        companion,
    }))
}
