//! The error figure (linear and semilog panels) and the estimates figure.

use super::{Figure, LEGEND_ROBOTS};
use crate::plot::axes::{Axis, Scale, value_range};
use crate::plot::draw::{
    Chart, DrawResult, Legend, Swatch, panel, split_below, split_missing, split_wrapped, trace,
};
use crate::plot::style::{DARK, MID, Pen, Stroke};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::f64::consts::FRAC_PI_2;

/// The semilog panels span at most this many decades below their largest value.
const LOG_DECADES: f64 = 5.0;

/// A filled dot's outline around 0 [px].
pub(crate) fn dot(r: f64) -> Vec<(i32, i32)> {
    (0..12)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / 12.0;
            ((r * a.cos()).round() as i32, (r * a.sin()).round() as i32)
        })
        .collect()
}

impl Figure {
    /// The settling band on error `c` (0: |l - l_d| [px], 1: |phi - phi_d| [rad]) of the
    /// `j`-th follower.
    fn band(&self, c: usize, j: usize) -> f64 {
        if c == 0 {
            self.settle_l_frac * self.traces.followers[j].l_d
        } else {
            self.band_phi
        }
    }

    /// The band on error `c` if every follower has the same.
    fn common_band(&self, c: usize) -> Option<f64> {
        let n = self.traces.followers.len();
        let b = (n > 0).then(|| self.band(c, 0))?;
        (0..n).all(|j| self.band(c, j) == b).then_some(b)
    }

    fn envelope(&self) -> bool {
        self.traces.followers.len() > self.traces.err_lines
    }

    pub(super) fn draw_errors<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (tr, st) = (&self.traces, &self.st);
        let nf = tr.followers.len();
        let what = if self.envelope() {
            format!(
                "formation errors (lines F1 to F{}, grey band all {nf} followers)",
                tr.err_lines
            )
        } else {
            "formation errors".to_owned()
        };
        let area = self.titled(root, &what)?;
        let legend = self.error_legend();
        let lh = legend.height(&area, area.dim_in_pixel().0, st);
        let (top, body) = area.split_vertically(lh);
        legend.draw(&top, st)?;
        let panels = body.split_evenly((2, 2));
        for c in 0..2 {
            self.error_panel(&panels[2 * c], c, joined)?;
            self.log_panel(&panels[2 * c + 1], c, joined)?;
        }
        Ok(())
    }

    fn error_legend(&self) -> Legend {
        let (tr, st) = (&self.traces, &self.st);
        let mut entries: Vec<(String, Swatch)> = (0..tr.err_lines)
            .map(|j| {
                (
                    Self::label(tr.followers[j].id),
                    Swatch::Line(self.error_pen(j)),
                )
            })
            .collect();
        if self.envelope() {
            let text = format!("max |error|, all {} followers", tr.followers.len());
            entries.push((text, Swatch::Band(MID)));
        }
        if !tr.followers.is_empty() {
            let band = Pen::new(DARK, st.ipx(0.6), Stroke::Dashed);
            entries.push(("settling band".to_owned(), Swatch::Line(band)));
            let mark = Pen::new(DARK, st.ipx(0.6), Stroke::Dotted);
            entries.push((
                "settling time".to_owned(),
                Swatch::Marker(mark, dot(st.px(1.7)), true),
            ));
        }
        Legend { entries }
    }

    /// `l - l_d` (`c` 0) or `wrap(phi - phi_d)` (`c` 1) against time, on a linear axis.
    fn error_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        c: usize,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let tr = &self.traces;
        let envelope = self.envelope();
        let lines = (0..tr.err_lines).flat_map(|j| tr.error_series(j, c).map(|p| p.1));
        let env = tr
            .env
            .iter()
            .filter(|_| envelope)
            .flat_map(|e| [e[c], -e[c]]);
        // The band does not widen the range: errors well inside it must stay readable.
        let (lo, hi) = value_range(lines.chain(env), true);
        let y = if c == 1 && lo.abs().max(hi.abs()) > FRAC_PI_2 {
            Axis::angle()
        } else {
            Axis::auto(Scale::linear(lo, hi), 5)
        };
        let (x_desc, y_desc) = if c == 0 {
            (None, "l − l_d [px]")
        } else {
            (Some("t [s]"), "φ − φ_d [rad]")
        };
        let (ylo, yhi) = (y.scale.lo, y.scale.hi);
        let chart = panel(area, self.time_axis(), y, x_desc, y_desc, &self.st)?;
        if envelope {
            let upper = tr.t.iter().zip(&tr.env).map(|(&t, e)| (t, e[c].min(yhi)));
            let lower =
                tr.t.iter()
                    .zip(&tr.env)
                    .rev()
                    .map(|(&t, e)| (t, (-e[c]).max(ylo)));
            let poly: Vec<(f64, f64)> = upper.chain(lower).filter(|p| p.1.is_finite()).collect();
            chart
                .plotting_area()
                .draw(&Polygon::new(poly, MID.filled()))?;
        }
        if let Some(b) = self.common_band(c) {
            let (t0, t1) = self.time_span();
            let pen = Pen::new(DARK, self.st.ipx(0.6), Stroke::Dashed);
            for v in [b, -b].into_iter().filter(|v| (ylo..=yhi).contains(v)) {
                trace(&chart, &[vec![(t0, v), (t1, v)]], pen, joined)?;
            }
        }
        // F1 (solid) first, so that a dashed line on it still shows.
        for j in 0..tr.err_lines {
            let runs = if c == 1 {
                split_wrapped(tr.error_series(j, c))
            } else {
                split_missing(tr.error_series(j, c))
            };
            trace(&chart, &runs, self.error_pen(j), joined)?;
        }
        self.event_marks(&chart, (ylo, yhi), c == 0, joined)
    }

    /// A dotted vertical line at each planned event, labelled with what it set on the top panels
    /// (`label`).
    fn event_marks<DB: DrawingBackend>(
        &self,
        chart: &Chart<'_, DB>,
        (ylo, yhi): (f64, f64),
        label: bool,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let st = &self.st;
        let (t0, t1) = self.time_span();
        let pen = Pen::new(DARK, st.ipx(0.6), Stroke::Dotted);
        let font = (crate::plot::style::FONT, st.text())
            .into_font()
            .color(&DARK)
            .pos(Pos::new(HPos::Left, VPos::Top));
        let shown = self.events.iter().filter(|(t, _)| (t0..=t1).contains(t));
        for (i, (t, what)) in shown.enumerate() {
            trace(chart, &[vec![(*t, ylo), (*t, yhi)]], pen, joined)?;
            if label {
                // Labels of nearby events would overprint: each is a row below the one before
                // (three rows, then from the top again).
                let y = yhi - (i % 3) as f64 * 0.07 * (yhi - ylo);
                chart
                    .plotting_area()
                    .draw(&Text::new(what.clone(), (*t, y), font.clone()))?;
            }
        }
        Ok(())
    }

    /// `|l - l_d|` (`c` 0) or `|phi - phi_d|` (`c` 1) against time on a log axis, with the
    /// settling band and each drawn follower's settling time.
    fn log_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        c: usize,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let tr = &self.traces;
        let envelope = self.envelope();
        let lines = (0..tr.err_lines).flat_map(|j| tr.error_series(j, c).map(|p| p.1.abs()));
        let env = tr.env.iter().filter(|_| envelope).map(|e| e[c]);
        let bands = (0..tr.err_lines).map(|j| self.band(c, j));
        let values: Vec<f64> = lines.chain(env).filter(|v| v.is_finite()).collect();
        let hi = values
            .iter()
            .copied()
            .chain(bands.clone())
            .fold(0.0, f64::max);
        let floor = hi * 10f64.powf(-LOG_DECADES);
        let lo = values
            .iter()
            .copied()
            .filter(|v| *v > floor)
            .chain(bands.map(|b| 0.5 * b))
            .fold(f64::INFINITY, f64::min);
        let scale = if hi > 0.0 && lo.is_finite() && lo < hi {
            Scale::log_fit(lo, hi, true)
        } else {
            Scale::linear(0.0, hi.max(1e-3))
        };
        let (x_desc, y_desc) = if c == 0 {
            (None, "|l − l_d| [px]")
        } else {
            (Some("t [s]"), "|φ − φ_d| [rad]")
        };
        let chart = panel(
            area,
            self.time_axis(),
            Axis::auto(scale, 5),
            x_desc,
            y_desc,
            &self.st,
        )?;
        let clamp = |v: f64| scale.clamp(v);
        if envelope {
            let (t0, t1) = self.time_span();
            let upper = tr.t.iter().zip(&tr.env).map(|(&t, e)| (t, clamp(e[c])));
            let poly: Vec<(f64, f64)> = upper
                .chain([(t1, scale.lo), (t0, scale.lo)])
                .filter(|p| p.1.is_finite())
                .collect();
            chart
                .plotting_area()
                .draw(&Polygon::new(poly, MID.filled()))?;
        }
        if let Some(b) = self.common_band(c) {
            let (t0, t1) = self.time_span();
            let pen = Pen::new(DARK, self.st.ipx(0.6), Stroke::Dashed);
            trace(&chart, &[vec![(t0, clamp(b)), (t1, clamp(b))]], pen, joined)?;
        }
        for j in 0..tr.err_lines {
            let points = tr
                .error_series(j, c)
                // A NaN (a follower that has failed) stays a gap, not the top of the panel.
                .map(|(t, e)| (t, if e.is_nan() { e } else { e.abs().min(scale.hi) }));
            let runs = if scale.log {
                split_below(points, scale.lo)
            } else {
                split_missing(points)
            };
            trace(&chart, &runs, self.error_pen(j), joined)?;
        }
        self.event_marks(&chart, (scale.lo, scale.hi), false, joined)?;
        self.settling_marks(&chart, c, scale, joined)
    }

    /// A dotted drop line and a dot at each drawn follower's settling time, on its band.
    fn settling_marks<DB: DrawingBackend>(
        &self,
        chart: &Chart<'_, DB>,
        c: usize,
        scale: Scale,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let st = &self.st;
        for j in 0..self.traces.err_lines {
            let Some(ts) = self.settling[j] else { continue };
            if self.traces.followers[j].stopped.is_some() {
                continue; // a follower that failed settles nowhere
            }
            let pen = self.error_pen(j);
            let b = scale.clamp(self.band(c, j));
            let drop = Pen::new(pen.colour, st.ipx(0.6), Stroke::Dotted);
            trace(chart, &[vec![(ts, scale.lo), (ts, b)]], drop, joined)?;
            let r = st.ipx(1.7);
            chart
                .plotting_area()
                .draw(&Circle::new((ts, b), r, pen.colour.filled()))?;
            chart
                .plotting_area()
                .draw(&Circle::new((ts, b), r, WHITE.stroke_width(1)))?;
        }
        Ok(())
    }

    /// Whether the estimates figure shows the followers as a band (their range at each sample)
    /// with lines for the first [`ERROR_LINES`](super::ERROR_LINES) only: beyond [`LEGEND_ROBOTS`] robots, where a
    /// line each is a blur (and at N = 1,000 most of the plotting time).
    fn estimate_band(&self) -> bool {
        self.traces.robots > LEGEND_ROBOTS
    }

    /// The robots drawn as estimate lines, with their pens: every robot, or for a large fleet
    /// the leader and the followers the errors figure draws, in the same pens.
    fn estimate_lines(&self) -> Vec<(usize, Pen)> {
        let tr = &self.traces;
        if !self.estimate_band() {
            return (0..tr.robots).map(|i| (i, self.robot_pen(i))).collect();
        }
        let followers = (0..tr.err_lines).map(|j| (tr.followers[j].id, self.error_pen(j)));
        std::iter::once((0, self.robot_pen(0)))
            .chain(followers)
            .collect()
    }

    /// The true mass (`c` 0) or inertia (`c` 1) of robot `i`.
    fn truth_of(&self, c: usize, i: usize) -> f64 {
        if c == 0 {
            self.truth[i].0
        } else {
            self.truth[i].1
        }
    }

    /// Whether every robot has the same true value `c`.
    fn one_truth(&self, c: usize) -> bool {
        (1..self.traces.robots).all(|i| self.truth_of(c, i) == self.truth_of(c, 0))
    }

    fn estimates_legend(&self) -> Legend {
        let robots = self.traces.robots;
        let mut entries: Vec<(String, Swatch)> = Vec::new();
        if robots <= LEGEND_ROBOTS {
            for i in 0..robots {
                entries.push((Self::label(i), Swatch::Line(self.robot_pen(i))));
            }
        } else {
            for (i, pen) in self.estimate_lines() {
                entries.push((Self::label(i), Swatch::Line(pen)));
            }
            let text = format!("range of all {} followers", robots - 1);
            entries.push((text, Swatch::Band(MID)));
        }
        let truth_pen = Pen::new(DARK, self.st.ipx(0.6), Stroke::Dashed);
        let truth_label = if self.one_truth(0) && self.one_truth(1) {
            "true value"
        } else {
            "true values (thin dashed)"
        };
        entries.push((truth_label.to_owned(), Swatch::Line(truth_pen)));
        Legend { entries }
    }

    pub(super) fn draw_estimates<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let st = &self.st;
        let area = self.titled(root, "mass and inertia estimates")?;
        let legend = self.estimates_legend();
        let lh = legend.height(&area, area.dim_in_pixel().0, st);
        let (top, body) = area.split_vertically(lh);
        legend.draw(&top, st)?;
        let panels = body.split_evenly((2, 1));
        let units = ["m_hat [kg]", "I_hat [kg px²]"];
        for (c, (panel_area, desc)) in panels.iter().zip(units).enumerate() {
            self.estimates_panel(panel_area, c, desc, joined)?;
        }
        Ok(())
    }

    /// The range `(lo, hi)` of the followers' estimates `c` at each sample (NaN-free; a sample
    /// without any estimate has none).
    fn estimate_range(&self, c: usize) -> Vec<(f64, f64, f64)> {
        let tr = &self.traces;
        (0..tr.samples())
            .filter_map(|k| {
                let row = &tr.est[k * tr.robots + 1..(k + 1) * tr.robots];
                let (lo, hi) = row
                    .iter()
                    .map(|e| e[c])
                    .filter(|v| v.is_finite())
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v), hi.max(v))
                    });
                (lo <= hi).then_some((tr.t[k], lo, hi))
            })
            .collect()
    }

    /// The estimates `c` (0: mass, 1: inertia) of every robot against time, the true values
    /// dashed; for a large fleet, the followers' range as a band under the first lines.
    fn estimates_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        c: usize,
        desc: &str,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let tr = &self.traces;
        let est =
            |i: usize| (0..tr.samples()).map(move |k| (tr.t[k], tr.est[k * tr.robots + i][c]));
        let values = (0..tr.robots).flat_map(|i| est(i).map(|p| p.1));
        let truths = (0..tr.robots).map(|i| self.truth_of(c, i));
        let (lo, hi) = value_range(values.chain(truths), false);
        let x_desc = (c == 1).then_some("t [s]");
        let y = Axis::auto(Scale::linear(lo, hi), 5);
        let chart = panel(area, self.time_axis(), y, x_desc, desc, &self.st)?;
        if self.estimate_band() {
            let range = self.estimate_range(c);
            let upper = range.iter().map(|&(t, _, hi)| (t, hi));
            let lower = range.iter().rev().map(|&(t, lo, _)| (t, lo));
            let poly: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart
                .plotting_area()
                .draw(&Polygon::new(poly, MID.filled()))?;
        }
        let (t0, t1) = self.time_span();
        let lines = self.estimate_lines();
        let one = self.one_truth(c);
        let truth_lines = if one { &lines[..1] } else { &lines[..] };
        for &(i, pen) in truth_lines {
            let col = if one { DARK } else { pen.colour };
            let pen = Pen::new(col, self.st.ipx(0.6), Stroke::Dashed);
            let v = self.truth_of(c, i);
            trace(&chart, &[vec![(t0, v), (t1, v)]], pen, joined)?;
        }
        for &(i, pen) in &lines {
            trace(&chart, &split_missing(est(i)), pen, joined)?;
        }
        Ok(())
    }
}
