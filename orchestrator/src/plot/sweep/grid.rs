//! The figures' grid, reduced from the sweep's tidy table: the x axis, the optional y axis
//! (series of the lines, rows of the heat map), the metric, and at every (x, y) what its runs
//! gave, per seed the mean over followers.

use super::names::MetricName;
use super::pick::{Columns, pick};
use super::{Choice, SweepPlotError};
use crate::sweep::{Table, Ty, Val};
use std::collections::{BTreeMap, HashMap};

/// A grid value as a label: `20`, `0.25`, `12.5`.
pub(super) fn number(v: f64) -> String {
    format!("{}", v + 0.0)
}

/// A table value as a label (a number as [`number`] prints it).
fn val_text(v: &Val) -> String {
    match v {
        Val::I(n) => n.to_string(),
        Val::F(x) => number(*x),
        Val::B(b) => b.to_string(),
        Val::S(s) => s.clone(),
        Val::Null => String::new(),
    }
}

/// A number of the table, `None` for anything else.
pub(super) fn num(v: &Val) -> Option<f64> {
    match v {
        Val::I(n) => Some(*n as f64),
        Val::F(x) => Some(*x),
        _ => None,
    }
}

/// One axis of the figures: a column of the table and its distinct values.
#[derive(Debug, Clone)]
pub(super) struct Levels {
    /// The column.
    pub(super) column: String,
    /// The values as labels: ascending for a number column, else in the table's order (the
    /// order the sweep gave them).
    pub(super) texts: Vec<String>,
    /// The values, when the column holds numbers (then a line figure's x axis is numeric).
    pub(super) values: Option<Vec<f64>>,
    /// Index of each label.
    index: HashMap<String, usize>,
}

impl Levels {
    /// The distinct values of column `c` of `t` (nothing counts as no value).
    pub(super) fn of(t: &Table, c: usize) -> Self {
        let numeric = matches!(t.types[c], Ty::I64 | Ty::F64);
        let mut seen: Vec<(String, f64)> = Vec::new();
        for row in &t.rows {
            let v = &row[c];
            let text = val_text(v);
            if *v != Val::Null && !seen.iter().any(|(s, _)| *s == text) {
                seen.push((text, num(v).unwrap_or(f64::NAN)));
            }
        }
        if numeric {
            seen.sort_by(|a, b| a.1.total_cmp(&b.1));
        }
        let index = seen
            .iter()
            .enumerate()
            .map(|(k, (s, _))| (s.clone(), k))
            .collect();
        Self {
            column: t.names[c].clone(),
            values: numeric.then(|| seen.iter().map(|s| s.1).collect()),
            texts: seen.into_iter().map(|s| s.0).collect(),
            index,
        }
    }

    /// Number of distinct values.
    pub(super) fn len(&self) -> usize {
        self.texts.len()
    }

    /// Where value `k` sits on a line figure's x axis: the value itself, or `k` for text.
    pub(super) fn position(&self, k: usize) -> f64 {
        self.values.as_ref().map_or(k as f64, |v| v[k])
    }

    fn find(&self, v: &Val) -> Option<usize> {
        self.index.get(&val_text(v)).copied()
    }
}

/// Median and range over seeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Stat {
    pub(super) median: f64,
    pub(super) min: f64,
    pub(super) max: f64,
}

/// Median, smallest and largest of `values`, `None` if empty.
pub(super) fn spread(mut values: Vec<f64>) -> Option<Stat> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let median = if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    };
    Some(Stat {
        median,
        min: values[0],
        max: values[n - 1],
    })
}

/// A running mean.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Mean {
    sum: f64,
    n: usize,
}

impl Mean {
    fn add(&mut self, v: f64) {
        self.sum += v;
        self.n += 1;
    }

    /// The mean, `None` of nothing.
    pub(super) fn get(self) -> Option<f64> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }
}

/// The followers of one seed at one cell (of one run, unless a third axis varies too): the
/// means over them of the finite values.
#[derive(Debug, Clone, Default)]
pub(super) struct Seed {
    /// The metric.
    pub(super) metric: Mean,
    /// The companion metric.
    pub(super) companion: Mean,
    /// The metric of the followers at depth `d + 1`.
    pub(super) depth: Vec<Mean>,
}

/// Everything at one (x, y) of the grid.
#[derive(Debug, Clone, Default)]
pub(super) struct Cell {
    /// Runs at this cell, those left out included.
    pub(super) runs: usize,
    /// Runs left out (status other than ok), by status.
    pub(super) left: BTreeMap<String, usize>,
    /// The followers of the runs kept, by seed.
    pub(super) seeds: BTreeMap<i64, Seed>,
    /// Follower rows of the runs kept that say whether they stayed in the band.
    pub(super) pairs: usize,
    /// Of those, the followers that stayed inside the formation band.
    pub(super) in_band: usize,
    /// Follower rows whose metric is not finite (a run that blew up).
    pub(super) diverged: usize,
    /// Follower rows without a value of the metric (never settled, say).
    pub(super) missing: usize,
    /// The mean over seeds and followers of the finite values of the metric.
    pub(super) total: Mean,
}

impl Cell {
    /// Runs left out.
    pub(super) fn left_out(&self) -> usize {
        self.left.values().sum()
    }

    /// Fraction of the follower rows that stayed inside the formation band.
    pub(super) fn band_fraction(&self) -> Option<f64> {
        (self.pairs > 0).then(|| self.in_band as f64 / self.pairs as f64)
    }

    /// The median and range over seeds of `value`.
    pub(super) fn over_seeds(&self, value: impl Fn(&Seed) -> Option<f64>) -> Option<Stat> {
        spread(self.seeds.values().filter_map(value).collect())
    }

    /// Why nothing is left to show: `2/2 runs failed`.
    pub(super) fn left_note(&self) -> String {
        let n = self.left_out();
        match self.left.keys().next() {
            Some(status) if self.left.len() == 1 => format!("{n}/{} runs {status}", self.runs),
            _ => format!("{n}/{} runs left out", self.runs),
        }
    }
}

/// The grid of a sweep.
#[derive(Debug, Clone)]
pub(super) struct Grid {
    /// The x axis.
    pub(super) x: Levels,
    /// The series of the lines and the rows of the heat map.
    pub(super) y: Option<Levels>,
    /// The metric.
    pub(super) metric: MetricName,
    /// The metric drawn beside it in `sweep-lines`.
    pub(super) companion: Option<MetricName>,
    /// Distinct seeds.
    pub(super) seeds: usize,
    /// Fewest and most followers of a run kept.
    pub(super) followers: (usize, usize),
    /// Deepest follower in the formation tree.
    pub(super) max_depth: u32,
    /// Runs, and those left out by status, over the grid.
    pub(super) runs: usize,
    pub(super) left: BTreeMap<String, usize>,
    /// Follower rows of the runs kept without a finite value, or without a value.
    pub(super) diverged: usize,
    pub(super) missing: usize,
    /// `cells[j * x.len() + i]`.
    cells: Vec<Cell>,
}

impl Grid {
    /// The grid of `t` for `choice`; `None` when no axis is varied (and none chosen).
    pub(super) fn new(t: &Table, choice: &Choice) -> Result<Option<Self>, SweepPlotError> {
        let cols = Columns::find(t)?;
        let Some(p) = pick(t, &cols, choice)? else {
            return Ok(None);
        };
        let x = Levels::of(t, p.x);
        let y = p.y.map(|c| Levels::of(t, c));
        let ny = y.as_ref().map_or(1, Levels::len);
        let mut g = Self {
            metric: MetricName::of(&t.names[p.metric]),
            companion: p.companion.map(|c| MetricName::of(&t.names[c])),
            seeds: Levels::of(t, cols.seed).len(),
            followers: (usize::MAX, 0),
            max_depth: 0,
            runs: 0,
            left: BTreeMap::new(),
            diverged: 0,
            missing: 0,
            cells: vec![Cell::default(); x.len() * ny],
            x,
            y,
        };
        // Follower rows of each run, and whether it is kept.
        let mut runs: HashMap<String, (usize, bool)> = HashMap::new();
        for row in &t.rows {
            let Some(k) = g.cell_of(row, p.x, p.y) else {
                continue;
            };
            let ok = cols.status(row) == "ok";
            let seen = runs.entry(cols.run_key(row)).or_insert((0, ok));
            if seen.0 == 0 {
                g.runs += 1;
                g.cells[k].runs += 1;
                if !ok {
                    let s = cols.status(row).to_owned();
                    *g.cells[k].left.entry(s.clone()).or_insert(0) += 1;
                    *g.left.entry(s).or_insert(0) += 1;
                }
            }
            seen.0 += 1;
            if let Some(d) = cols.depth.and_then(|c| num(&row[c])) {
                g.max_depth = g.max_depth.max(d as u32);
            }
            if ok {
                g.add(k, row, &cols, &p);
            }
        }
        let kept = runs.values().filter(|r| r.1).map(|r| r.0);
        g.followers = kept.fold((usize::MAX, 0), |(lo, hi), n| (lo.min(n), hi.max(n)));
        if g.followers.1 == 0 {
            g.followers = (0, 0);
        }
        g.diverged = g.cells.iter().map(|c| c.diverged).sum();
        g.missing = g.cells.iter().map(|c| c.missing).sum();
        Ok(Some(g))
    }

    /// The cell of `row`, `None` when an axis has no value there.
    fn cell_of(&self, row: &[Val], x: usize, y: Option<usize>) -> Option<usize> {
        let i = self.x.find(&row[x])?;
        let j = match (&self.y, y) {
            (Some(levels), Some(c)) => levels.find(&row[c])?,
            _ => 0,
        };
        Some(j * self.x.len() + i)
    }

    /// Adds the follower `row` of a run kept to cell `k`.
    fn add(&mut self, k: usize, row: &[Val], cols: &Columns, p: &super::pick::Picked) {
        let cell = &mut self.cells[k];
        if let Some(Val::B(b)) = cols.band.map(|c| &row[c]) {
            cell.pairs += 1;
            cell.in_band += usize::from(*b);
        }
        let seed = match row[cols.seed] {
            Val::I(s) => s,
            _ => 0,
        };
        let acc = cell.seeds.entry(seed).or_default();
        if let Some(v) = p
            .companion
            .and_then(|c| num(&row[c]))
            .filter(|v| v.is_finite())
        {
            acc.companion.add(v);
        }
        let v = match num(&row[p.metric]) {
            None => {
                cell.missing += 1;
                return;
            }
            Some(v) if !v.is_finite() => {
                cell.diverged += 1;
                return;
            }
            Some(v) => v,
        };
        acc.metric.add(v);
        cell.total.add(v);
        if let Some(d) = cols.depth.and_then(|c| num(&row[c])).filter(|d| *d >= 1.0) {
            let d = d as usize;
            if acc.depth.len() < d {
                acc.depth.resize(d, Mean::default());
            }
            acc.depth[d - 1].add(v);
        }
    }

    /// Values of the y axis (1 without one).
    pub(super) fn ny(&self) -> usize {
        self.y.as_ref().map_or(1, Levels::len)
    }

    /// The cell at x value `i`, y value `j`.
    pub(super) fn cell(&self, i: usize, j: usize) -> &Cell {
        &self.cells[j * self.x.len() + i]
    }

    /// Every cell.
    pub(super) fn cells(&self) -> &[Cell] {
        &self.cells
    }
}
