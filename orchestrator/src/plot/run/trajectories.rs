//! The trajectory figure: x-y paths at equal scale, starts, poses and formation links.

use super::{Figure, LEGEND_ROBOTS};
use crate::plot::axes::{Axis, Scale, decimals_for, nice_step};
use crate::plot::draw::{Chart, DrawResult, Legend, Swatch, panel, split_missing, trace};
use crate::plot::style::{DARK, GREY, MID, Pen, Stroke};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The colour of contact marks (the palette's red).
const CONTACT: RGBColor = RGBColor(214, 39, 40);
/// Most instants at which the poses are drawn as triangles (first and last step included).
const POSE_INSTANTS: usize = 6;

impl Figure {
    /// The x-y extent of everything the trajectory figure shows [px].
    fn extent(&self) -> (f64, f64, f64, f64) {
        let mut b = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        let points = self
            .traces
            .pose
            .iter()
            .map(|p| (p[0], p[1]))
            .chain(self.reference.iter().copied());
        for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
        if !b.0.is_finite() {
            return (-1.0, 1.0, -1.0, 1.0);
        }
        b
    }

    /// Image height of the trajectory figure for a width `w` [px]: the data's aspect within
    /// bounds, plus the legend and the axis labels.
    pub(super) fn trajectory_height(&self, w: u32) -> f64 {
        let (x0, x1, y0, y1) = self.extent();
        let aspect = ((y1 - y0).max(1.0) / (x1 - x0).max(1.0)).clamp(0.4, 1.3);
        let st = &self.st;
        let plot_w = f64::from(w) - f64::from(st.y_label_area() + 3 * st.margin());
        let legend = st.px(12.0) * (self.trajectory_legend_len() as f64 / 3.0).ceil() + st.px(10.0);
        let title = if st.titled() { st.px(18.0) } else { 0.0 };
        plot_w * aspect + f64::from(st.x_label_area() + 2 * st.margin()) + legend + title
    }

    fn trajectory_legend_len(&self) -> usize {
        let n = self.traces.robots;
        let robots = if n <= LEGEND_ROBOTS { n } else { 2 };
        robots
            + 2
            + usize::from(!self.reference.is_empty())
            + usize::from(!self.traces.failures.is_empty())
            + usize::from(!self.contacts.0.is_empty())
    }

    /// The samples nearest to round times from the first to the last sample, leaving out those
    /// closer than `spacing` [px] along the leader's path to the last one kept (so that poses
    /// never pile up); the last sample always stays, the first only when far enough from it.
    fn pose_instants(&self, spacing: f64) -> (Vec<usize>, f64) {
        let tr = &self.traces;
        let t = &tr.t;
        let n = t.len();
        let (t0, t1) = (t[0], t[n - 1]);
        if n == 1 || t1 <= t0 {
            return (vec![0], 1.0);
        }
        // Path length of the leader up to each sample.
        let mut s = vec![0.0; n];
        for k in 1..n {
            let (a, b) = (tr.pose(k - 1, 0), tr.pose(k, 0));
            let d = (b[0] - a[0]).hypot(b[1] - a[1]);
            s[k] = s[k - 1] + if d.is_finite() { d } else { 0.0 };
        }
        let step = nice_step((t1 - t0) / (POSE_INSTANTS - 1) as f64);
        let mut candidates = Vec::new();
        let mut j = 0;
        let mut target = t0;
        while target < t1 - 0.3 * step {
            while j + 1 < n && (t[j + 1] - target).abs() <= (t[j] - target).abs() {
                j += 1;
            }
            candidates.push(j);
            target = t0 + candidates.len() as f64 * step;
        }
        let mut out: Vec<usize> = Vec::new();
        for k in candidates {
            if out.last().is_none_or(|&l| s[k] - s[l] >= spacing) && s[n - 1] - s[k] >= spacing {
                out.push(k);
            }
        }
        out.push(n - 1);
        out.dedup();
        (out, step)
    }

    pub(super) fn draw_trajectories<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (tr, st) = (&self.traces, &self.st);
        let area = self.titled(root, "trajectories")?;
        let (x0, x1, y0, y1) = self.extent();
        let (aw, _) = area.dim_in_pixel();
        let size = {
            // Triangles: 1.8 % of the data's extent, small beside the formation's spacing, never
            // below 4 pt (the scale estimated from the width: the legend is not laid out yet).
            let extent = (x1 - x0).max(y1 - y0).max(1.0);
            let per_px = 1.1 * extent / f64::from(aw.saturating_sub(st.y_label_area()).max(1));
            (0.018 * extent)
                .min(self.min_l_d.map_or(f64::INFINITY, |l| 0.3 * l))
                .max(st.px(4.0) * per_px)
        };
        let (instants, step) = self.pose_instants(4.0 * size);
        let legend = self.trajectory_legend(&instants, step);
        let lh = legend.height(&area, aw, st);
        let (top, body) = area.split_vertically(lh);
        legend.draw(&top, st)?;

        // Equal axis scale: widen the data range of one axis to the plotting area's aspect.
        let (bw, bh) = body.dim_in_pixel();
        let pw = f64::from(
            bw.saturating_sub(3 * st.margin() + st.y_label_area() + st.ipx(6.0))
                .max(1),
        );
        let ph = f64::from(
            bh.saturating_sub(2 * st.margin() + st.x_label_area())
                .max(1),
        );
        let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1.0);
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let per_px = ((x1 - x0 + 2.0 * pad) / pw).max((y1 - y0 + 2.0 * pad) / ph);
        let (hx, hy) = (0.5 * per_px * pw, 0.5 * per_px * ph);
        let x = Axis::auto(Scale::linear(cx - hx, cx + hx), 7);
        let y = Axis::auto(Scale::linear(cy - hy, cy + hy), 6);
        let mut chart = panel(&body, x, y, Some("x [px]"), "y [px]", st)?;

        if !self.reference.is_empty() {
            let pen = Pen::new(GREY, st.line(), Stroke::Dashed);
            trace(
                &chart,
                &split_missing(self.reference.iter().copied()),
                pen,
                joined,
            )?;
        }
        // Formation links at the pose instants, as the tree was then (a failed robot has none).
        for &k in &instants {
            let t = tr.t[k];
            let linked = (0..tr.followers.len()).filter(|&j| !tr.stopped_at(j, t));
            chart.draw_series(linked.map(|j| {
                let (a, b) = (
                    tr.pose(k, tr.followers[j].id),
                    tr.pose(k, tr.parent_at(j, t)),
                );
                PathElement::new(vec![(a[0], a[1]), (b[0], b[1])], MID.stroke_width(1))
            }))?;
        }
        // The leader (solid) first, so that dashed followers on its path still show.
        for i in 0..tr.robots {
            let points = (0..tr.samples())
                .map(|k| tr.pose(k, i))
                .map(|p| (p[0], p[1]));
            trace(&chart, &split_missing(points), self.robot_pen(i), joined)?;
        }
        // Start circles, unless the poses at the first instant show the starts.
        let starts = if instants.first() == Some(&0) {
            0
        } else {
            tr.robots
        };
        chart.draw_series((0..starts).map(|i| {
            let p = tr.pose(0, i);
            Circle::new(
                (p[0], p[1]),
                st.ipx(2.5),
                self.colours[i].stroke_width(st.line()),
            )
        }))?;
        self.poses(&chart, &instants, size)?;
        self.failure_marks(&chart, size)?;
        self.contact_marks(&chart)
    }

    /// A red disc edged in black where each contact between two robots began.
    fn contact_marks<DB: DrawingBackend>(&self, chart: &Chart<'_, DB>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let r = self.st.ipx(4.0);
        let area = chart.plotting_area();
        for p in &self.contacts.0 {
            let at = (p[0], p[1]);
            area.draw(&Circle::new(at, r, CONTACT.mix(0.75).filled()))?;
            area.draw(&Circle::new(at, r, DARK.stroke_width(1)))?;
        }
        Ok(())
    }

    /// A cross in the robot's colour, edged in black, where each planned failure happened.
    fn failure_marks<DB: DrawingBackend>(&self, chart: &Chart<'_, DB>, size: f64) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        for &(r, _, p) in &self.traces.failures {
            let outline: Vec<(f64, f64)> = cross(1.0)
                .iter()
                .map(|&(x, y)| (p[0] + 1.3 * size * x, p[1] + 1.3 * size * y))
                .collect();
            let area = chart.plotting_area();
            area.draw(&Polygon::new(outline.clone(), self.colours[r].filled()))?;
            let mut closed = outline;
            closed.push(closed[0]);
            area.draw(&PathElement::new(closed, DARK.stroke_width(1)))?;
        }
        Ok(())
    }

    /// Triangles pointing along the heading at the pose `instants`, `size` long in data units so
    /// that the equal scale keeps their shape.
    fn poses<DB: DrawingBackend>(
        &self,
        chart: &Chart<'_, DB>,
        instants: &[usize],
        size: f64,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let tr = &self.traces;
        let triangle = |p: [f64; 3]| {
            let (s, c) = p[2].sin_cos();
            let at =
                |f: f64, l: f64| (p[0] + size * (f * c - l * s), p[1] + size * (f * s + l * c));
            vec![at(1.0, 0.0), at(-0.6, 0.55), at(-0.6, -0.55)]
        };
        for &k in instants {
            for i in 0..tr.robots {
                let p = tr.pose(k, i);
                if p.iter().all(|v| v.is_finite()) {
                    chart
                        .plotting_area()
                        .draw(&Polygon::new(triangle(p), self.colours[i].filled()))?;
                }
            }
        }
        Ok(())
    }

    fn trajectory_legend(&self, instants: &[usize], step: f64) -> Legend {
        let tr = &self.traces;
        let mut entries = Vec::new();
        for i in 0..tr.robots {
            if tr.robots <= LEGEND_ROBOTS || i == 0 {
                entries.push((Self::label(i), Swatch::Line(self.robot_pen(i))));
            } else if i == 1 {
                let text = format!("F1 to F{}, colour by index", tr.robots - 1);
                entries.push((text, Swatch::ColourMap));
            }
        }
        if !self.reference.is_empty() {
            let pen = Pen::new(GREY, self.st.line(), Stroke::Dashed);
            entries.push(("reference".to_owned(), Swatch::Line(pen)));
        }
        if instants.first() != Some(&0) {
            entries.push(("start".to_owned(), Swatch::Circle(DARK)));
        }
        let d = decimals_for(step);
        let times: Vec<String> = instants
            .iter()
            .map(|&k| format!("{:.*}", d, tr.t[k]))
            .collect();
        let poses = format!("pose at t = {} s", times.join(", "));
        entries.push((poses, Swatch::Triangle(DARK)));
        if !tr.failures.is_empty() {
            let px = self.st.px(4.5);
            let mark: Vec<(i32, i32)> = cross(px)
                .iter()
                .map(|&(x, y)| (x.round() as i32, -y.round() as i32))
                .collect();
            let text = tr
                .failures
                .iter()
                .map(|&(r, t, _)| format!("{} at {t:.1} s", Self::label(r)))
                .collect::<Vec<_>>()
                .join(", ");
            let pen = Pen::new(DARK, 0, Stroke::Solid);
            entries.push((format!("failure: {text}"), Swatch::Marker(pen, mark, true)));
        }
        if let (Some(&[x, y]), n) = (self.contacts.0.first(), self.contacts.1) {
            let what = if n == 1 { "contact" } else { "contacts" };
            let text = format!("{n} {what} (bodies overlap), first at ({x:.0}, {y:.0})");
            entries.push((text, Swatch::Disc(CONTACT)));
        }
        Legend { entries }
    }
}

/// The outline of a cross (an x) of half-size `r`: two bars of a third of its size, at 45 deg.
fn cross(r: f64) -> Vec<(f64, f64)> {
    let w = r / 3.0;
    let plus = [
        (w, r),
        (w, w),
        (r, w),
        (r, -w),
        (w, -w),
        (w, -r),
        (-w, -r),
        (-w, -w),
        (-r, -w),
        (-r, w),
        (-w, w),
        (-w, r),
    ];
    let (s, c) = std::f64::consts::FRAC_PI_4.sin_cos();
    plus.iter()
        .map(|&(x, y)| ((x * c - y * s) / 1.2, (x * s + y * c) / 1.2))
        .collect()
}
