//! The line panels of a sweep's figures, and `sweep-lines`: the metric against the x axis.

use super::grid::{Seed, Stat};
use super::names::{short_name, value_label};
use super::{Scale, Sweep};
use crate::plot::axes::Axis;
use crate::plot::draw::{Chart, DrawResult, Legend, Swatch, marker, panel, trace};
use crate::plot::style::{DARK, FONT, MID, Pen, Stroke};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// One line of a line panel: a median and a min-max band over seeds at each x.
pub(super) struct Series {
    pub(super) label: String,
    pub(super) colour: RGBColor,
    pub(super) points: Vec<(f64, Option<Stat>)>,
}

/// A panel of lines against a numeric x with ticks at the given values.
pub(super) struct LinePanel {
    pub(super) caption: String,
    pub(super) x_desc: String,
    pub(super) y_desc: String,
    pub(super) x_ticks: Vec<(f64, String)>,
    /// The x ticks are categories at 0, 1, ...: half a category of room on either side.
    pub(super) categorical: bool,
    /// A linear x range of its own, for values that reach past the ticks (the depth along a
    /// chain); `None`: the ticks' range, logarithmic when wide (see [`x_axis`]).
    pub(super) x_span: Option<(f64, f64)>,
    pub(super) series: Vec<Series>,
    /// Draw the min-max band and name it so in the legend.
    pub(super) band: Option<String>,
}

impl Sweep {
    pub(super) fn draw_lines<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let g = &self.g;
        let per = match self.followers_text() {
            Some(n) if g.followers.1 > 1 => format!(" of the mean over {n} followers"),
            _ => String::new(),
        };
        let what = if g.companion.is_some() {
            "error"
        } else {
            &g.metric.caption
        };
        let title = format!(
            "{what} against {}, {}{per}{}",
            short_name(&g.x.column),
            self.over_seeds(),
            self.left_out()
        );
        let area = self.titled(root, &title)?;
        let band = (g.seeds > 1).then(|| format!("min–max over {}", self.seeds_text()));
        let mut shown = vec![(&g.metric, false)];
        shown.extend(g.companion.iter().map(|c| (c, true)));
        let panels = area.split_evenly(self.panels(shown.len()));
        for (area, (name, second)) in panels.iter().zip(shown) {
            let value = move |s: &Seed| if second { s.companion } else { s.metric }.get();
            let lp = LinePanel {
                caption: name.caption.clone(),
                x_desc: super::names::axis_label(&g.x.column),
                y_desc: name.label.clone(),
                x_ticks: self.x_ticks(),
                categorical: g.x.values.is_none(),
                x_span: None,
                series: self.lines_by_y(value),
                band: band.clone(),
            };
            self.line_panel(area, &lp, joined)?;
        }
        Ok(())
    }

    /// The x axis's ticks: each value at its position.
    fn x_ticks(&self) -> Vec<(f64, String)> {
        let x = &self.g.x;
        (0..x.len())
            .map(|i| (x.position(i), x.texts[i].clone()))
            .collect()
    }

    /// `value` against x, one series per y value (one series without a y axis).
    fn lines_by_y(&self, value: impl Fn(&Seed) -> Option<f64> + Copy) -> Vec<Series> {
        let g = &self.g;
        let ny = g.ny();
        (0..ny)
            .map(|j| Series {
                label: g.y.as_ref().map_or_else(
                    || format!("mean over followers, {}", self.over_seeds()),
                    |y| value_label(&y.column, &y.texts[j]),
                ),
                colour: Self::line_colour(j, ny),
                points: (0..g.x.len())
                    .map(|i| (g.x.position(i), g.cell(i, j).over_seeds(value)))
                    .collect(),
            })
            .collect()
    }

    /// Draws `lp` on `area`: its legend above, then the lines, with a log y axis when the
    /// values span more than two decades.
    pub(super) fn line_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        lp: &LinePanel,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let st = &self.st;
        let area = area.titled(&lp.caption, (FONT, st.label()))?;
        let legend = line_legend(lp, st);
        let lh = legend.height(&area, area.dim_in_pixel().0, st);
        let (top, body) = area.split_vertically(lh);
        legend.draw(&top, st)?;
        let stats = lp
            .series
            .iter()
            .flat_map(|s| s.points.iter().filter_map(|p| p.1));
        let values = stats.flat_map(|s| [s.median, s.min, s.max]);
        let scale = Scale::fit(values, true, 0.5);
        let x = x_axis(lp);
        let logged = |desc: &str, log: bool| {
            if log {
                format!("{desc} (log)")
            } else {
                desc.to_owned()
            }
        };
        let (x0, x1) = (x.scale.lo, x.scale.hi);
        let x_log = x.scale.log;
        let chart = panel(
            &body,
            x,
            Axis::auto(scale, 6),
            Some(&logged(&lp.x_desc, x_log)),
            &logged(&lp.y_desc, scale.log),
            st,
        )?;
        let clamp = |v: f64| scale.clamp(v);
        if lp.band.is_some() {
            bands(&chart, lp, scale)?;
        }
        for (k, s) in lp.series.iter().enumerate() {
            let pen = series_pen(k, s, st);
            for run in runs(&s.points) {
                let pts: Vec<(f64, f64)> =
                    run.iter().map(|(x, st)| (*x, clamp(st.median))).collect();
                trace(&chart, &[pts], pen, joined)?;
                // A lone point has no band: its spread is a whisker.
                if lp.band.is_some() && run.len() == 1 {
                    let (x, st) = run[0];
                    let whisker = Pen::new(fade(s.colour), pen.width, Stroke::Solid);
                    trace(
                        &chart,
                        &[vec![(x, clamp(st.min)), (x, clamp(st.max))]],
                        whisker,
                        joined,
                    )?;
                }
            }
        }
        // Markers after every line, so that none hides under a later line.
        markers(&chart, lp, scale, st)?;
        if !lp
            .series
            .iter()
            .any(|s| s.points.iter().any(|p| p.1.is_some()))
        {
            let centred = Pos::new(HPos::Center, VPos::Center);
            let mid = if scale.log {
                (scale.lo * scale.hi).sqrt()
            } else {
                0.5 * (scale.lo + scale.hi)
            };
            let centre = if x_log {
                (x0 * x1).sqrt()
            } else {
                0.5 * (x0 + x1)
            };
            chart.plotting_area().draw(&Text::new(
                "no successful run",
                (centre, mid),
                (FONT, st.label()).into_font().color(&DARK).pos(centred),
            ))?;
        }
        Ok(())
    }
}

/// Numbers on x spanning more than this ratio (all positive) get a log x axis: burst lengths
/// 2, 8, 32; chains of 10 to 1,000 robots.
const X_LOG_RATIO: f64 = 10.0;

/// The x axis of `lp`: its ticks over the values with a margin, logarithmic for positive
/// numbers spanning more than [`X_LOG_RATIO`], half a category of room for categories.
fn x_axis(lp: &LinePanel) -> Axis {
    let xs: Vec<f64> = lp.x_ticks.iter().map(|t| t.0).collect();
    let span = match (xs.first(), xs.last()) {
        (Some(&a), Some(&b)) => Some(lp.x_span.unwrap_or((a, b))),
        _ => None,
    };
    let (x0, x1) = match span {
        Some((a, b)) if lp.categorical => (a - 0.5, b + 0.5),
        Some((a, b)) if lp.x_span.is_none() && a > 0.0 && b / a > X_LOG_RATIO => {
            let f = (b / a).powf(0.05);
            let mut axis = Axis::with_ticks(a / f, b * f, lp.x_ticks.clone());
            axis.scale.log = true;
            return axis;
        }
        Some((a, b)) if b > a => (a - 0.05 * (b - a), b + 0.05 * (b - a)),
        Some((a, _)) => (a - a.abs().max(1.0), a + a.abs().max(1.0)),
        None => (0.0, 1.0),
    };
    Axis::with_ticks(x0, x1, lp.x_ticks.clone())
}

/// The min-max band of every series, first, so that no line hides under another's band.
fn bands<DB: DrawingBackend>(chart: &Chart<'_, DB>, lp: &LinePanel, scale: Scale) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let clamp = |v: f64| scale.clamp(v);
    for s in &lp.series {
        for run in runs(&s.points).into_iter().filter(|r| r.len() > 1) {
            let upper = run.iter().map(|(x, st)| (*x, clamp(st.max)));
            let lower = run.iter().rev().map(|(x, st)| (*x, clamp(st.min)));
            let poly: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart
                .plotting_area()
                .draw(&Polygon::new(poly, s.colour.mix(0.18).filled()))?;
        }
    }
    Ok(())
}

/// Each series' marker at each of its medians.
fn markers<DB: DrawingBackend>(
    chart: &Chart<'_, DB>,
    lp: &LinePanel,
    scale: Scale,
    st: &crate::plot::style::Style,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let base = chart.plotting_area().get_base_pixel();
    let pa = chart.plotting_area().strip_coord_spec();
    for (k, s) in lp.series.iter().enumerate() {
        let (shape, filled) = marker(k, st.px(2.6));
        let pen = series_pen(k, s, st);
        // At most about 15 markers a line: enough to tell the lines apart.
        let every = s.points.len().div_ceil(15).max(1);
        let shown = s.points.iter().step_by(every);
        for (x, stat) in shown.filter_map(|(x, st)| st.map(|st| (*x, st))) {
            let c = chart.backend_coord(&(x, scale.clamp(stat.median)));
            let pts: Vec<(i32, i32)> = shape
                .iter()
                .map(|p| (c.0 - base.0 + p.0, c.1 - base.1 + p.1))
                .collect();
            let fill = if filled {
                s.colour.filled()
            } else {
                WHITE.filled()
            };
            pa.draw(&Polygon::new(pts.clone(), fill))?;
            let mut outline = pts.clone();
            outline.extend(pts.first());
            pa.draw(&PathElement::new(outline, s.colour.stroke_width(pen.width)))?;
        }
    }
    Ok(())
}

/// `c` 40 % of the way to white.
fn fade(c: RGBColor) -> RGBColor {
    let f = |v: u8| (f64::from(v) + 0.4 * (255.0 - f64::from(v))).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// The pen of the `k`-th series: its colour, and a dash of its own.
fn series_pen(k: usize, s: &Series, st: &crate::plot::style::Style) -> Pen {
    Pen::new(s.colour, st.line(), Stroke::CYCLE[k % Stroke::CYCLE.len()])
}

/// The legend above a line panel: one entry per series, and the band.
fn line_legend(lp: &LinePanel, st: &crate::plot::style::Style) -> Legend {
    let mut entries: Vec<(String, Swatch)> = lp
        .series
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let (shape, filled) = marker(k, st.px(2.6));
            (
                s.label.clone(),
                Swatch::Marker(series_pen(k, s, st), shape, filled),
            )
        })
        .collect();
    if let Some(b) = &lp.band {
        entries.push((b.clone(), Swatch::Band(MID)));
    }
    Legend { entries }
}

/// The stretches of consecutive points that have a value.
fn runs(points: &[(f64, Option<Stat>)]) -> Vec<Vec<(f64, Stat)>> {
    let mut out: Vec<Vec<(f64, Stat)>> = Vec::new();
    let mut open = false;
    for (x, st) in points {
        match st {
            Some(st) if open => out.last_mut().expect("open").push((*x, *st)),
            Some(st) => {
                out.push(vec![(*x, *st)]);
                open = true;
            }
            None => open = false,
        }
    }
    out
}
