//! One follower's recovery from each planned event, in constant time per step whatever the
//! number of events.
//!
//! The recovery from event k (at step `s_k`) ends at `back_k`, the first step from which the
//! follower stays inside its settling band to the end: with `b` the start of its last stretch
//! inside the band, `back_k = max(b, s_k)` (none if it is outside at the end). Its peaks are the
//! largest errors over `[s_k, back_k]` (to the end without a `back_k`). Peaks over such ranges
//! nest: the range from `s_k` is the segment `[s_k, s_{k+1})` followed by the range from
//! `s_{k+1}`. So only the newest segment's running peak moves each step; a segment's peak is
//! frozen when the next event starts, and the peak at the last entry into the band is kept.

use super::metrics::Recovery;

/// The largest of `m` and `x`, where a NaN `x` sticks: a run that blew up must not report a
/// finite peak.
#[inline]
fn max_nan(m: f64, x: f64) -> f64 {
    if x.is_nan() || x > m { x } else { m }
}

#[inline]
fn max2(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (max_nan(a.0, b.0), max_nan(a.1, b.1))
}

/// The recoveries of one follower from every event of the run.
#[derive(Debug, Clone, Default)]
pub(crate) struct Recoveries {
    /// Each event's step, in step order.
    starts: Vec<u64>,
    /// How many have started.
    started: usize,
    /// `(|e_l|, |e_phi|)` at each started event's own step (`None` until that step is pushed).
    first: Vec<Option<(f64, f64)>>,
    /// Peak of each closed segment `[s_i, s_{i+1})`.
    seg: Vec<(f64, f64)>,
    /// Running peak of the newest segment.
    run: (f64, f64),
    /// The last entry into the band: its step, the segment it fell in, that segment's peak then.
    entry: Option<(u64, usize, (f64, f64))>,
}

impl Recoveries {
    /// The recoveries from events at `starts` (in step order), none started yet.
    pub(crate) fn new(starts: Vec<u64>) -> Self {
        Self {
            first: Vec::with_capacity(starts.len()),
            seg: Vec::with_capacity(starts.len()),
            starts,
            ..Self::default()
        }
    }

    /// The step of the next event to start (`u64::MAX` when none is left).
    pub(crate) fn next_start(&self) -> u64 {
        self.starts.get(self.started).copied().unwrap_or(u64::MAX)
    }

    /// Starts every event due at or before `step`.
    #[cold]
    pub(crate) fn start_due(&mut self, step: u64) {
        while self.next_start() <= step {
            if self.started > 0 {
                self.seg.push(self.run);
            }
            self.run = (0.0, 0.0);
            self.first.push(None);
            self.started += 1;
        }
    }

    /// Takes step `step`'s errors `(e_l, e_phi)`; `entered` when the follower came back inside
    /// its settling band at this step.
    #[inline]
    pub(crate) fn push(&mut self, step: u64, e: (f64, f64), entered: bool) {
        if self.started == 0 {
            return;
        }
        let a = (e.0.abs(), e.1.abs());
        self.run = max2(self.run, a);
        if self.first.last() == Some(&None) {
            self.fill_first(a);
        }
        if entered {
            self.entry = Some((step, self.started - 1, self.run));
        }
    }

    #[cold]
    fn fill_first(&mut self, a: (f64, f64)) {
        for f in self.first.iter_mut().rev().take_while(|f| f.is_none()) {
            *f = Some(a);
        }
    }

    /// Event `k`'s recovery for follower `id`, where the follower's last stretch inside the band
    /// started at `band_since` (`None`: outside at the end); `dt` [s].
    pub(crate) fn finish(&self, k: usize, id: u32, band_since: Option<u64>, dt: f64) -> Recovery {
        let s = self.starts[k];
        let tail = |from: usize, to: usize, last: (f64, f64)| {
            self.seg[from.min(to)..to]
                .iter()
                .fold(last, |m, &p| max2(m, p))
        };
        let (back, peak) = match (band_since, self.entry) {
            (Some(b), _) if b <= s => (Some(s), self.first[k].unwrap_or((0.0, 0.0))),
            (Some(b), Some((at, j, run))) if at == b => (Some(b), tail(k, j, run)),
            _ => (None, tail(k, self.seg.len(), self.run)),
        };
        Recovery {
            follower: id,
            recovery_s: back.map(|b| (b - s) as f64 * dt),
            peak_err_l: peak.0,
            peak_err_phi: peak.1,
            link: None,
        }
    }

    /// How many events have started.
    pub(crate) fn started(&self) -> usize {
        self.started
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The recovery as the definition says, from every step's errors kept: the reference.
    fn by_definition(errs: &[(f64, bool)], s: usize) -> (Option<usize>, f64) {
        let back = match errs.iter().rposition(|e| !e.1) {
            None => Some(s),
            Some(last) if last + 1 < errs.len() => Some((last + 1).max(s)),
            Some(_) => None,
        };
        let until = back.map_or(errs.len(), |b| b + 1);
        let peak = errs[s..until].iter().map(|e| e.0.abs()).fold(0.0, f64::max);
        (back, peak)
    }

    #[test]
    fn recoveries_match_the_definition_for_any_errors_and_events() {
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as f64 / (1u64 << 31) as f64
        };
        for _ in 0..200 {
            let n = 60;
            let errs: Vec<(f64, bool)> = (0..n)
                .map(|_| {
                    let e = next() * 2.0 - 1.0;
                    (e, e.abs() < 0.6)
                })
                .collect();
            let mut starts: Vec<u64> = (0..4).map(|_| (next() * n as f64) as u64).collect();
            starts.sort_unstable();
            let mut r = Recoveries::new(starts.clone());
            let mut since = None;
            for (k, &(e, inside)) in errs.iter().enumerate() {
                let k = k as u64;
                if k >= r.next_start() {
                    r.start_due(k);
                }
                let entered = inside && since.is_none();
                since = if inside { since.or(Some(k)) } else { None };
                r.push(k, (e, 0.0), entered);
            }
            for (i, &s) in starts.iter().enumerate() {
                let got = r.finish(i, 1, since, 1.0);
                let (back, peak) = by_definition(&errs, s as usize);
                assert_eq!(
                    got.recovery_s,
                    back.map(|b| (b - s as usize) as f64),
                    "{starts:?} {errs:?}"
                );
                assert_eq!(got.peak_err_l, peak, "event {i} at {s}");
            }
        }
    }
}
