//! Axes: value ranges, linear and logarithmic scales, their ticks and labels, and the one
//! [`Axis`] type every chart uses for x and y (so that one function draws either kind).

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use std::ops::Range;

/// A y axis turns logarithmic when its largest value exceeds its smallest by this factor.
pub(crate) const LOG_RATIO: f64 = 100.0;

/// The smallest "nice" step (1, 2, 2.5 or 5 times a power of ten) at least `x`.
pub(crate) fn nice_step(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= x * (1.0 - 1e-9))
        .unwrap_or(10.0 * p)
}

/// Decimals needed to print multiples of `step`.
pub(crate) fn decimals_for(step: f64) -> usize {
    (0..6)
        .find(|&d| {
            let s = step * 10f64.powi(d as i32);
            (s - s.round()).abs() < 1e-6 * s.max(1.0)
        })
        .unwrap_or(6)
}

/// A y range holding every finite value (and 0 if `zero`), padded by 5 % [unit of the values].
pub(crate) fn value_range(values: impl Iterator<Item = f64>, zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = if zero {
        (0.0, 0.0)
    } else {
        (f64::INFINITY, f64::NEG_INFINITY)
    };
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-9 * hi.abs().max(lo.abs()).max(1e-12) {
        let d = 0.5 * hi.abs().max(lo.abs()).max(1e-3);
        return (lo - d, hi + d);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// A value range with its mapping to [0, 1], linear or logarithmic.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scale {
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) log: bool,
}

impl Scale {
    /// A linear range.
    pub(crate) fn linear(lo: f64, hi: f64) -> Self {
        Self { lo, hi, log: false }
    }

    /// The range of the finite `values`: logarithmic when they are positive and span more than
    /// [`LOG_RATIO`]. On a linear scale, non-negative values take in 0 when the smallest is at
    /// most `zero_within` times the largest (1: always). `pad` widens the range by 6 % (a
    /// fraction of its decades on a log scale), never below 0 for non-negative values.
    pub(crate) fn fit(values: impl Iterator<Item = f64>, pad: bool, zero_within: f64) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            return Self::linear(0.0, 1.0);
        }
        if lo > 0.0 && hi / lo > LOG_RATIO {
            return Self::log_fit(lo, hi, pad);
        }
        if lo >= 0.0 && lo <= zero_within * hi {
            lo = 0.0;
        }
        let span = hi - lo;
        let floor = |v: f64| if lo >= 0.0 && v < 0.0 { 0.0 } else { v };
        if span <= 1e-9 * hi.abs().max(lo.abs()).max(1e-12) {
            let d = 0.5 * hi.abs().max(1e-3);
            return Self::linear(floor(lo - d), hi + d);
        }
        let p = if pad { 0.06 * span } else { 0.0 };
        Self::linear(floor(lo - p), hi + p)
    }

    /// A log range over `lo..hi` (both positive), padded out to a near 1-2-5 value if `pad`.
    pub(crate) fn log_fit(lo: f64, hi: f64, pad: bool) -> Self {
        if !pad {
            return Self { lo, hi, log: true };
        }
        let f = (hi / lo).powf(0.04);
        // Out to a 1-2-5 value when it is near, so that both ends carry a tick.
        let snap = |v: f64, down: bool| {
            let k = v.log10().floor();
            let near = [1.0, 2.0, 5.0, 10.0]
                .into_iter()
                .map(|m| m * 10f64.powf(k))
                .filter(|t| if down { *t <= v } else { *t >= v })
                .min_by(|a, b| (a / v).ln().abs().total_cmp(&(b / v).ln().abs()));
            near.filter(|t| (t / v).ln().abs() < 1.5f64.ln())
                .unwrap_or(v)
        };
        Self {
            lo: snap(lo / f, true),
            hi: snap(hi * f, false),
            log: true,
        }
    }

    /// Position of `v` in the range, 0 at `lo`, 1 at `hi`.
    pub(crate) fn u(&self, v: f64) -> f64 {
        if self.log {
            (v.max(self.lo).ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }

    /// `v` moved inside the range (a log axis cannot show a value at or below 0).
    pub(crate) fn clamp(&self, v: f64) -> f64 {
        if v.is_nan() {
            v
        } else {
            v.clamp(self.lo, self.hi)
        }
    }

    /// About `n` labelled ticks and the light mesh points inside the range.
    pub(crate) fn ticks(&self, n: usize) -> (Vec<(f64, String)>, Vec<f64>) {
        let inside = |v: &f64| *v >= self.lo * (1.0 - 1e-9) && *v <= self.hi * (1.0 + 1e-9);
        if self.log {
            let (k0, k1) = (
                self.lo.log10().floor() as i32,
                self.hi.log10().ceil() as i32,
            );
            let decade = |ms: &[f64]| -> Vec<f64> {
                (k0..=k1)
                    .flat_map(|k| ms.iter().map(move |m| m * 10f64.powi(k)))
                    .filter(inside)
                    .collect()
            };
            let mut bold = decade(&[1.0, 2.0, 5.0]);
            if bold.len() > n + 3 {
                bold = decade(&[1.0]);
                // Every other decade when even those are too many.
                if bold.len() > n + 3 {
                    bold.retain(|v| v.log10().round() as i64 % 2 == 0);
                }
            } else if bold.len() < 2 {
                bold = decade(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            }
            let light = decade(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            let labelled = bold.into_iter().map(|v| (v, log_label(v))).collect();
            (labelled, light)
        } else {
            let step = nice_step((self.hi - self.lo) / n.max(1) as f64);
            let d = decimals_for(step);
            let first = (self.lo / step).ceil() as i64;
            let last = (self.hi / step).floor() as i64;
            let bold = (first..=last)
                .map(|k| {
                    let v = k as f64 * step;
                    (v, format!("{:.*}", d, v + 0.0).replace('-', "−"))
                })
                .collect();
            let light = (2 * first - 1..=2 * last + 1)
                .map(|k| (k as f64 + 0.0) * 0.5 * step)
                .filter(inside)
                .collect();
            (bold, light)
        }
    }
}

/// A tick on a log axis: `0.05`, `2`, `100`, `10⁻³`, `10⁵`.
pub(crate) fn log_label(v: f64) -> String {
    let k = v.log10().round();
    let decade = (v / 10f64.powf(k) - 1.0).abs() < 1e-9;
    if decade && !(-2.0..4.0).contains(&k) {
        const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
        let digits: String = (k.abs() as u64)
            .to_string()
            .chars()
            .map(|c| SUP[c.to_digit(10).unwrap_or(0) as usize])
            .collect();
        format!("10{}{digits}", if k < 0.0 { "⁻" } else { "" })
    } else if v >= 1e5 {
        format!("{v:.0e}")
    } else if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{:.*}", (-v.log10()).ceil() as usize, v)
    }
}

/// An axis over a [`Scale`] with the ticks (labelled) and mesh lines (light) we choose.
#[derive(Debug, Clone)]
pub(crate) struct Axis {
    pub(crate) scale: Scale,
    pub(crate) ticks: Vec<(f64, String)>,
    pub(crate) light: Vec<f64>,
}

impl Axis {
    /// An axis over `scale` with about `n` ticks.
    pub(crate) fn auto(scale: Scale, n: usize) -> Self {
        let (ticks, light) = scale.ticks(n);
        Self {
            scale,
            ticks,
            light,
        }
    }

    /// A linear axis over `lo..hi` with the given ticks and no light lines.
    pub(crate) fn with_ticks(lo: f64, hi: f64, ticks: Vec<(f64, String)>) -> Self {
        Self {
            scale: Scale::linear(lo, hi),
            ticks,
            light: Vec::new(),
        }
    }

    /// An angle axis over [-pi, pi] ticked at multiples of pi/2.
    pub(crate) fn angle() -> Self {
        use std::f64::consts::{FRAC_PI_2, PI};
        let ticks = [
            (-PI, "−π"),
            (-FRAC_PI_2, "−π/2"),
            (0.0, "0"),
            (FRAC_PI_2, "π/2"),
            (PI, "π"),
        ];
        let light = (-3..=3).map(|k| f64::from(k) * PI / 4.0).collect();
        Self {
            scale: Scale::linear(-PI, PI),
            ticks: ticks.iter().map(|(v, s)| (*v, (*s).to_owned())).collect(),
            light,
        }
    }

    /// The label of the tick nearest to `v`.
    pub(crate) fn label(&self, v: f64) -> String {
        self.ticks
            .iter()
            .min_by(|a, b| (a.0 - v).abs().total_cmp(&(b.0 - v).abs()))
            .map(|t| t.1.clone())
            .unwrap_or_default()
    }
}

impl Ranged for Axis {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let u = self.scale.u(*v);
        let len = f64::from(limit.1 - limit.0);
        if !u.is_finite() {
            return limit.0;
        }
        limit.0 + (len * u + 1e-3 * len.signum()).floor() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.ticks.iter().map(|t| t.0).collect()
        }
    }

    fn range(&self) -> Range<f64> {
        self.scale.lo..self.scale.hi
    }
}
