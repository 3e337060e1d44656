//! Drawing on a chart: framed panels with our own ticks, traces that break where a wrapped angle
//! jumps or a value is missing, dashes, and a legend laid out beside the axes, never on them.

use super::axes::Axis;
use super::style::{AXIS, LEGEND_EDGE, LIGHT, MID, Pen, Stroke, Style, colour_map};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::error::Error;
use std::f64::consts::{PI, TAU};

pub(crate) type DrawResult = Result<(), Box<dyn Error + Send + Sync>>;

/// Every chart: x and y over an [`Axis`].
pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<Axis, Axis>>;

/// `root` less a title `scenario: what` (when the size carries one). A long title is set
/// smaller rather than cut at the edges (DejaVu Sans: about 0.56 em a character).
pub(crate) fn titled<DB: DrawingBackend>(
    st: &Style,
    root: &DrawingArea<DB, Shift>,
    scenario: &str,
    what: &str,
) -> Result<DrawingArea<DB, Shift>, Box<dyn Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    if !st.titled() {
        return Ok(root.clone());
    }
    let title = format!("{scenario}: {what}");
    let width = f64::from(root.dim_in_pixel().0);
    let fits = 0.95 * width / (0.56 * title.chars().count() as f64);
    Ok(root.titled(&title, (super::style::FONT, st.title().min(fits)))?)
}

/// A framed panel on `area` with `x` and `y`, tick labels, light mesh lines and the axis
/// descriptions (`x_desc` `None`: no x labels, for a panel above another on the same time axis).
pub(crate) fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: Axis,
    y: Axis,
    x_desc: Option<&str>,
    y_desc: &str,
    st: &Style,
) -> Result<Chart<'a, DB>, Box<dyn Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    let (xa, ya) = (x.clone(), y.clone());
    // Long tick labels (0.00020) get the room they need beside the y description.
    let longest = y
        .ticks
        .iter()
        .map(|t| t.1.chars().count())
        .max()
        .unwrap_or(0);
    let need = 1.6 * st.label() + 0.62 * st.text() * longest as f64 + f64::from(st.ipx(6.0));
    let y_area = st.y_label_area().max(need.ceil() as u32);
    let mut chart = ChartBuilder::on(area)
        .margin(st.margin())
        .margin_right(st.margin() + st.ipx(6.0))
        .x_label_area_size(if x_desc.is_some() {
            st.x_label_area()
        } else {
            st.ipx(6.0)
        })
        .y_label_area_size(y_area)
        .build_cartesian_2d(x, y)?;
    let fx = |v: &f64| xa.label(*v);
    let fy = |v: &f64| ya.label(*v);
    let blank = |_: &f64| String::new();
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(y_desc)
        .y_label_formatter(&fy)
        .label_style((super::style::FONT, st.text()))
        .axis_desc_style((super::style::FONT, st.label()))
        .axis_style(AXIS.stroke_width(1))
        .set_all_tick_mark_size(st.tick())
        .bold_line_style(MID.stroke_width(1))
        .light_line_style(LIGHT.stroke_width(1));
    if let Some(d) = x_desc {
        mesh.x_desc(d).x_label_formatter(&fx);
    } else {
        mesh.x_label_formatter(&blank);
    }
    mesh.draw()?;
    frame(&chart.plotting_area().strip_coord_spec())?;
    Ok(chart)
}

/// A box around a plotting area, in [`AXIS`].
fn frame<DB: DrawingBackend>(pa: &DrawingArea<DB, Shift>) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (w, h) = pa.dim_in_pixel();
    let (w, h) = (w as i32 - 1, h as i32 - 1);
    pa.draw(&Rectangle::new([(0, 0), (w, h)], AXIS.stroke_width(1)))?;
    Ok(())
}

/// Splits `points` where a value is not finite.
pub(crate) fn split_missing(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for p in points {
        if p.0.is_finite() && p.1.is_finite() {
            runs.last_mut().expect("never empty").push(p);
        } else if !runs.last().expect("never empty").is_empty() {
            runs.push(Vec::new());
        }
    }
    runs.retain(|r| !r.is_empty());
    runs
}

/// Splits `points` (positive values for a log axis) where they fall below `floor`, ending and
/// starting each run on the floor at the crossing (linear in the logarithm), so that a line
/// leaves the panel through its bottom instead of lying along it.
pub(crate) fn split_below(
    points: impl IntoIterator<Item = (f64, f64)>,
    floor: f64,
) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let mut last: Option<(f64, f64)> = None;
    let at_floor = |a: (f64, f64), b: (f64, f64)| {
        let (la, lb, lf) = (a.1.max(1e-300).ln(), b.1.max(1e-300).ln(), floor.ln());
        let s = ((lf - la) / (lb - la)).clamp(0.0, 1.0);
        (a.0 + s * (b.0 - a.0), floor)
    };
    for p in points
        .into_iter()
        .filter(|p| p.0.is_finite() && !p.1.is_nan())
    {
        let above = p.1 >= floor;
        match last {
            Some(l) if (l.1 >= floor) != above => {
                let c = at_floor(l, p);
                if above {
                    cur = vec![c, p];
                } else {
                    cur.push(c);
                    out.push(std::mem::take(&mut cur));
                }
            }
            _ if above => cur.push(p),
            _ => {}
        }
        last = Some(p);
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Splits a series of angles wrapped into (-pi, pi] where it jumps across +-pi, ending one run
/// on the border and starting the next on the opposite one at the crossing time (linear in the
/// unwrapped angle), so that no stroke crosses the panel.
pub(crate) fn split_wrapped(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    for run in split_missing(points) {
        let mut cur = vec![run[0]];
        for w in run.windows(2) {
            let ((t0, a), (t1, b)) = (w[0], w[1]);
            if (b - a).abs() > PI {
                // The short way round from a to b crosses the border at +pi (going up) or -pi.
                let d = b - a - TAU * (b - a).signum();
                let edge = if d > 0.0 { PI } else { -PI };
                let s = ((edge - a) / d).clamp(0.0, 1.0);
                let tc = t0 + s * (t1 - t0);
                cur.push((tc, edge));
                out.push(std::mem::replace(&mut cur, vec![(tc, -edge)]));
            }
            cur.push((t1, b));
        }
        out.push(cur);
    }
    out
}

/// Draws each run of `runs` as a line with `pen`. Points closer than 2 px to the last kept one
/// are dropped (the last point always kept). `joined`: the SVG backend, which gets one polyline
/// per run (dashes become a `stroke-dasharray`); the bitmap backend gets one element per
/// segment, because it fills a wide polyline as one polygon whose joins spike at sharp turns.
pub(crate) fn trace<DB: DrawingBackend>(
    chart: &Chart<'_, DB>,
    runs: &[Vec<(f64, f64)>],
    pen: Pen,
    joined: bool,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let pa = chart.plotting_area().strip_coord_spec();
    let base = pa.get_base_pixel();
    for run in runs {
        let px: Vec<(f64, f64)> = run
            .iter()
            .map(|p| {
                let q = chart.backend_coord(p);
                (f64::from(q.0 - base.0), f64::from(q.1 - base.1))
            })
            .collect();
        let px = thin(&px, 2.0);
        if px.len() < 2 {
            continue;
        }
        let round = |p: &(f64, f64)| (p.0.round() as i32, p.1.round() as i32);
        if joined {
            let style = pen.svg_colour().stroke_width(pen.width);
            pa.draw(&PathElement::new(
                px.iter().map(round).collect::<Vec<_>>(),
                style,
            ))?;
            continue;
        }
        let style = pen.colour.stroke_width(pen.width);
        let scale = f64::from(pen.width).max(1.5);
        let pieces = if pen.dash == Stroke::Solid {
            vec![px]
        } else {
            let pattern: Vec<f64> = pen.dash.pattern().iter().map(|v| v * scale).collect();
            dash_pieces(&px, &pattern)
        };
        for piece in pieces {
            let pts: Vec<(i32, i32)> = piece.iter().map(round).collect();
            for w in pts.windows(2) {
                pa.draw(&PathElement::new(vec![w[0], w[1]], style))?;
            }
        }
    }
    Ok(())
}

/// The points of `px` at least `min` px from the last kept one, and the last one.
fn thin(px: &[(f64, f64)], min: f64) -> Vec<(f64, f64)> {
    let mut kept: Vec<(f64, f64)> = Vec::with_capacity(px.len());
    let mut tail = None;
    for &p in px {
        let near = kept
            .last()
            .is_some_and(|l| (p.0 - l.0).hypot(p.1 - l.1) < min);
        if near {
            tail = Some(p);
        } else {
            kept.push(p);
            tail = None;
        }
    }
    kept.extend(tail);
    kept
}

/// The "on" pieces of the polyline `px` under the on-off `pattern` [px], which runs on across
/// the vertices.
fn dash_pieces(px: &[(f64, f64)], pattern: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur = vec![px[0]];
    let (mut k, mut left) = (0, pattern[0]);
    for w in px.windows(2) {
        let (mut a, b) = (w[0], w[1]);
        let mut d = (b.0 - a.0).hypot(b.1 - a.1);
        while d > left {
            let t = left / d;
            let m = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if k % 2 == 0 {
                cur.push(m);
                out.push(std::mem::take(&mut cur));
            } else {
                cur = vec![m];
            }
            k = (k + 1) % pattern.len();
            d -= left;
            a = m;
            left = pattern[k];
        }
        left -= d;
        if k % 2 == 0 {
            cur.push(b);
        }
    }
    if k % 2 == 0 && cur.len() > 1 {
        out.push(cur);
    }
    out
}

/// What a legend entry shows beside its label.
#[derive(Debug, Clone)]
pub(crate) enum Swatch {
    /// A line in its pen.
    Line(Pen),
    /// A filled box, for a shaded band.
    Band(RGBColor),
    /// A filled triangle, for poses.
    Triangle(RGBColor),
    /// A hollow circle, for start positions.
    Circle(RGBColor),
    /// A filled circle edged in black, for contacts.
    Disc(RGBColor),
    /// A strip of the colour map, for robots coloured by index.
    ColourMap,
    /// A line with a marker (outline in px around 0, and whether it is filled) on it.
    Marker(Pen, Vec<(i32, i32)>, bool),
}

/// A legend: labelled swatches flowing in rows, drawn in a strip beside the axes.
pub(crate) struct Legend {
    pub(crate) entries: Vec<(String, Swatch)>,
}

impl Legend {
    /// The rows of entry indices and their widths [px] on an area `width` px wide.
    fn rows<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        width: u32,
        st: &Style,
    ) -> Vec<(Vec<usize>, f64)> {
        let font: TextStyle = (super::style::FONT, st.text()).into();
        let avail = f64::from(width) - st.px(12.0);
        let mut rows: Vec<(Vec<usize>, f64)> = Vec::new();
        for (i, (label, _)) in self.entries.iter().enumerate() {
            let text = area.estimate_text_size(label, &font).map_or(0, |s| s.0);
            let w = Self::swatch(st) + st.px(3.0) + f64::from(text) + st.px(10.0);
            match rows.last_mut() {
                Some((row, used)) if *used + w <= avail => {
                    row.push(i);
                    *used += w;
                }
                _ => rows.push((vec![i], w)),
            }
        }
        rows
    }

    /// Height the legend takes on an area `width` px wide [px].
    pub(crate) fn height<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        width: u32,
        st: &Style,
    ) -> u32 {
        if self.entries.is_empty() {
            return 0;
        }
        let rows = self.rows(area, width, st).len();
        (rows as f64 * Self::row(st) + st.px(7.0)).ceil() as u32
    }

    fn row(st: &Style) -> f64 {
        st.px(11.0)
    }

    fn swatch(st: &Style) -> f64 {
        st.px(17.0)
    }

    /// Draws the legend centred on `area`, its box in [`LEGEND_EDGE`].
    pub(crate) fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        st: &Style,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        if self.entries.is_empty() {
            return Ok(());
        }
        let (w, _) = area.dim_in_pixel();
        let rows = self.rows(area, w, st);
        let used = rows.iter().map(|r| r.1).fold(0.0, f64::max) + st.px(6.0);
        let x0 = (0.5 * (f64::from(w) - used)).max(1.0);
        let (top, pad) = (st.px(2.0), st.px(3.0));
        let bottom = top + 2.0 * pad + rows.len() as f64 * Self::row(st) - st.px(1.0);
        area.draw(&Rectangle::new(
            [
                (x0.round() as i32, top.round() as i32),
                ((x0 + used).round() as i32, bottom.round() as i32),
            ],
            LEGEND_EDGE.stroke_width(1),
        ))?;
        let font = (super::style::FONT, st.text())
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Center));
        let text_font: TextStyle = (super::style::FONT, st.text()).into();
        for (r, (row, _)) in rows.iter().enumerate() {
            let y = top + pad + (r as f64 + 0.5) * Self::row(st);
            let mut x = x0 + st.px(4.0);
            for &i in row {
                let (label, swatch) = &self.entries[i];
                let at = (x.round() as i32, y.round() as i32);
                draw_swatch(area, swatch, at, st)?;
                let tx = x + Self::swatch(st) + st.px(3.0);
                area.draw(&Text::new(
                    label.clone(),
                    (tx.round() as i32, at.1),
                    font.clone(),
                ))?;
                let text = area
                    .estimate_text_size(label, &text_font)
                    .map_or(0, |s| s.0);
                x = tx + f64::from(text) + st.px(10.0);
            }
        }
        Ok(())
    }
}

/// Draws `swatch` with its left end at `at`.
fn draw_swatch<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    swatch: &Swatch,
    (x, y): (i32, i32),
    st: &Style,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let len = Legend::swatch(st).round() as i32;
    let half = st.ipx(3.0) as i32;
    match swatch {
        Swatch::Line(pen) | Swatch::Marker(pen, _, _) => {
            let line = [
                (f64::from(x), f64::from(y)),
                (f64::from(x + len), f64::from(y)),
            ];
            let pieces = if pen.dash == Stroke::Solid {
                vec![line.to_vec()]
            } else {
                let scale = f64::from(pen.width).max(1.5);
                let p: Vec<f64> = pen.dash.pattern().iter().map(|v| v * scale).collect();
                dash_pieces(&line, &p)
            };
            for piece in pieces {
                let pts: Vec<(i32, i32)> = piece
                    .iter()
                    .map(|p| (p.0.round() as i32, p.1.round() as i32))
                    .collect();
                area.draw(&PathElement::new(pts, pen.colour.stroke_width(pen.width)))?;
            }
            if let Swatch::Marker(pen, shape, filled) = swatch {
                let c = (x + len / 2, y);
                let pts: Vec<(i32, i32)> = shape.iter().map(|p| (c.0 + p.0, c.1 + p.1)).collect();
                let fill = if *filled {
                    pen.colour.filled()
                } else {
                    WHITE.filled()
                };
                area.draw(&Polygon::new(pts.clone(), fill))?;
                let mut outline = pts.clone();
                outline.extend(pts.first());
                area.draw(&PathElement::new(
                    outline,
                    pen.colour.stroke_width(pen.width),
                ))?;
            }
        }
        Swatch::Band(c) => {
            area.draw(&Rectangle::new(
                [(x, y - half), (x + len, y + half)],
                c.filled(),
            ))?;
        }
        Swatch::Triangle(c) => {
            let tri = vec![
                (x + len - 2, y),
                (x + len / 3, y - half),
                (x + len / 3, y + half),
            ];
            area.draw(&Polygon::new(tri, c.filled()))?;
        }
        Swatch::Circle(c) => {
            area.draw(&Circle::new(
                (x + len / 2, y),
                half,
                c.stroke_width(st.line()),
            ))?;
        }
        Swatch::Disc(c) => {
            let at = (x + len / 2, y);
            area.draw(&Circle::new(at, half, c.mix(0.75).filled()))?;
            area.draw(&Circle::new(at, half, BLACK.stroke_width(1)))?;
        }
        Swatch::ColourMap => {
            let n = 8;
            for k in 0..n {
                let (a, b) = (x + len * k / n, x + len * (k + 1) / n);
                let c = colour_map(f64::from(k) / f64::from(n - 1));
                area.draw(&Rectangle::new([(a, y - half), (b, y + half)], c.filled()))?;
            }
        }
    }
    Ok(())
}

/// The marker of the `k`-th series, as a pixel outline of radius about `r` around 0 and whether
/// it is filled: shapes and fills differ, so that series whose lines coincide still show each one.
pub(crate) fn marker(k: usize, r: f64) -> (Vec<(i32, i32)>, bool) {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, TAU};
    let polygon = |n: usize, r: f64, turn: f64| -> Vec<(i32, i32)> {
        (0..n)
            .map(|i| {
                let a = turn + TAU * i as f64 / n as f64;
                ((r * a.cos()).round() as i32, (-r * a.sin()).round() as i32)
            })
            .collect()
    };
    match k % 6 {
        0 => (polygon(16, 0.8 * r, 0.0), true),
        1 => (polygon(4, 1.3 * r, FRAC_PI_4), false),
        2 => (polygon(3, 1.1 * r, FRAC_PI_2), true),
        3 => (polygon(4, 1.3 * r, 0.0), false),
        4 => (polygon(16, 1.1 * r, 0.0), false),
        _ => (polygon(4, r, FRAC_PI_4), true),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wrapped_angle_is_split_at_each_jump_and_each_run_ends_on_the_border() {
        // Rising through pi: 3.0, 3.1, then -3.1 (= 3.18), -3.0.
        let runs = split_wrapped([(0.0, 3.0), (1.0, 3.1), (2.0, -3.1), (3.0, -3.0)]);
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0].last().unwrap().1, PI);
        assert_eq!(runs[1][0].1, -PI);
        let tc = runs[0].last().unwrap().0;
        assert!(tc > 1.0 && tc < 2.0, "{tc}");
        for run in &runs {
            assert!(run.windows(2).all(|w| (w[1].1 - w[0].1).abs() <= PI));
        }
    }

    #[test]
    fn a_log_line_leaves_through_the_floor_and_comes_back() {
        let runs = split_below([(0.0, 10.0), (1.0, 0.1), (2.0, 1e-9), (3.0, 10.0)], 1.0);
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0], vec![(0.0, 10.0), (0.5, 1.0)]);
        assert_eq!(runs[1][0].1, 1.0);
        assert_eq!(*runs[1].last().unwrap(), (3.0, 10.0));
    }

    #[test]
    fn missing_values_break_a_line() {
        let runs = split_missing([(0.0, 1.0), (1.0, f64::NAN), (2.0, 1.0), (3.0, 2.0)]);
        assert_eq!(runs, vec![vec![(0.0, 1.0)], vec![(2.0, 1.0), (3.0, 2.0)]]);
    }

    #[test]
    fn dashes_keep_their_pattern_across_vertices() {
        let pieces = dash_pieces(&[(0.0, 0.0), (7.0, 0.0), (20.0, 0.0)], &[4.0, 2.0]);
        let lens: Vec<f64> = pieces
            .iter()
            .map(|p| p.last().unwrap().0 - p[0].0)
            .collect();
        assert_eq!(lens, vec![4.0, 4.0, 4.0, 2.0]);
    }
}
