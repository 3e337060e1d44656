//! The heat map of a sweep: x by y, one panel per quantity, each with a colour bar.

use super::grid::Cell;
use super::names::{axis_label, short_name};
use super::{STRIPS, Scale, Sweep};
use crate::plot::axes::Axis;
use crate::plot::draw::{Chart, DrawResult};
use crate::plot::style::{DARK, FONT, LIGHT, colour_map};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// `v` to 4 significant digits (at most 4 decimals): `13.28`, `0.8123`, `1234`.
fn cell_text(v: f64) -> String {
    let d = (3.0 - v.abs().max(1e-12).log10().floor()).clamp(0.0, 4.0);
    format!("{:.*}", d as usize, v + 0.0)
}

/// Black or white, whichever reads better on `c`.
fn text_on(c: RGBColor) -> RGBColor {
    let lum = 0.299 * f64::from(c.0) + 0.587 * f64::from(c.1) + 0.114 * f64::from(c.2);
    if lum < 140.0 { WHITE } else { BLACK }
}

/// One panel of the heat map.
struct HeatPanel {
    caption: String,
    /// Per cell (`y * nx + x`): the colour position in [0, 1] and two lines of text.
    cells: Vec<Option<(f64, String, String)>>,
    /// Colour of a position in [0, 1].
    colour: fn(f64) -> RGBColor,
    /// Colour bar ticks at positions in [0, 1].
    bar_ticks: Vec<(f64, String)>,
}

impl Sweep {
    pub(super) fn draw_heatmap<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let g = &self.g;
        let per = self
            .followers_text()
            .map_or_else(String::new, |n| format!(" × {n} followers"));
        let y = g.y.as_ref().map_or("", |y| short_name(&y.column));
        let title = format!(
            "{} × {y}, over {}{per}{}",
            short_name(&g.x.column),
            self.seeds_text(),
            self.left_out()
        );
        let area = self.titled(root, &title)?;
        let note = |c: &Cell| {
            if c.left_out() > 0 {
                c.left_note()
            } else if c.diverged > 0 {
                format!("{} diverged, left out", c.diverged)
            } else if c.missing > 0 {
                format!("{} without a value", c.missing)
            } else {
                String::new()
            }
        };
        // From 0, so that a few percent between cells does not look like the whole range.
        let rms = Scale::fit(g.cells().iter().filter_map(|c| c.total.get()), false, 1.0);
        let (ticks, _) = rms.ticks(6);
        let rms_panel = HeatPanel {
            caption: if rms.log {
                format!("mean {}, log colour scale", g.metric.label)
            } else {
                format!("mean {}", g.metric.label)
            },
            cells: g
                .cells()
                .iter()
                .map(|c| c.total.get().map(|v| (rms.u(v), cell_text(v), note(c))))
                .collect(),
            colour: colour_map,
            bar_ticks: ticks.into_iter().map(|(v, s)| (rms.u(v), s)).collect(),
        };
        let band_panel = HeatPanel {
            caption: "within the formation band [% of seed × follower]".to_owned(),
            cells: g
                .cells()
                .iter()
                .map(|c| {
                    c.band_fraction().map(|f| {
                        // A diverged follower counts here (it left the band), so no note on it.
                        let note = if c.left_out() > 0 {
                            c.left_note()
                        } else {
                            format!("{} of {}", c.in_band, c.pairs)
                        };
                        (f, format!("{:.0} %", 100.0 * f), note)
                    })
                })
                .collect(),
            colour: |u| colour_map(1.0 - u),
            bar_ticks: (0..=4)
                .map(|k| (f64::from(k) / 4.0, format!("{}", 25 * k)))
                .collect(),
        };
        let panels = area.split_evenly(self.panels(2));
        self.heat_panel(&panels[0], &rms_panel)?;
        self.heat_panel(&panels[1], &band_panel)?;
        Ok(())
    }

    fn heat_panel<DB: DrawingBackend>(
        &self,
        panel: &DrawingArea<DB, Shift>,
        hp: &HeatPanel,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let g = &self.g;
        let (nx, ny) = (g.x.len(), g.ny());
        let y_levels = g.y.as_ref().map_or_else(Vec::new, |y| y.texts.clone());
        let y_desc =
            g.y.as_ref()
                .map_or_else(String::new, |y| axis_label(&y.column));
        let st = &self.st;
        let area = panel.titled(&hp.caption, (FONT, st.label()))?;
        let (w, _) = area.dim_in_pixel();
        let (main, bar) = area.split_horizontally(w.saturating_sub(st.ipx(40.0)));
        let keys = |n: usize| {
            (0..n)
                .map(|i| (i as f64, String::new()))
                .collect::<Vec<_>>()
        };
        let mut chart = ChartBuilder::on(&main)
            .margin(st.margin())
            .x_label_area_size(st.x_label_area())
            .y_label_area_size(st.y_label_area())
            .build_cartesian_2d(
                Axis::with_ticks(-0.5, nx as f64 - 0.5, keys(nx)),
                Axis::with_ticks(-0.5, ny as f64 - 0.5, keys(ny)),
            )?;
        let at = |texts: &[String], v: f64| {
            let k = v.round().clamp(0.0, texts.len().saturating_sub(1) as f64) as usize;
            texts.get(k).cloned().unwrap_or_default()
        };
        let x_label = |v: &f64| at(&g.x.texts, *v);
        let y_label = |v: &f64| at(&y_levels, *v);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(axis_label(&g.x.column))
            .y_desc(y_desc)
            .x_label_formatter(&x_label)
            .y_label_formatter(&y_label)
            .label_style((FONT, st.text()))
            .axis_desc_style((FONT, st.label()))
            .draw()?;
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let (cw, ch) = (f64::from(pw) / nx as f64, f64::from(ph) / ny as f64);
        let size = (0.24 * ch).min(0.2 * cw).min(st.font(10.0));
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (i as f64, j as f64);
                let rect = [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)];
                let cell = &hp.cells[j * nx + i];
                let fill = cell.as_ref().map_or(LIGHT, |c| (hp.colour)(c.0));
                chart.draw_series([
                    Rectangle::new(rect, fill.filled()),
                    Rectangle::new(rect, WHITE.stroke_width(2)),
                ])?;
                if size < st.font(5.0) {
                    continue;
                }
                self.cell_label(&chart, (i, j), cell.as_ref(), fill, (size, cw))?;
            }
        }

        if hp.cells.iter().all(Option::is_none) {
            return Ok(()); // nothing to read off a colour bar
        }
        self.colour_bar(&bar, hp)
    }

    /// The value and note of the cell `(i, j)` (`size` [px] for the value, `cw` the cell's
    /// width [px]), in black or white, whichever reads better on `fill`.
    fn cell_label<DB: DrawingBackend>(
        &self,
        chart: &Chart<'_, DB>,
        (i, j): (usize, usize),
        cell: Option<&(f64, String, String)>,
        fill: RGBColor,
        (size, cw): (f64, f64),
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let st = &self.st;
        let (x, y) = (i as f64, j as f64);
        let ink = text_on(fill);
        let centred = Pos::new(HPos::Center, VPos::Center);
        let (main_text, note) = if let Some((_, v, n)) = cell {
            (v.clone(), n.clone())
        } else {
            let c = self.g.cell(i, j);
            let why = if c.runs == 0 {
                "no run".to_owned()
            } else if c.left_out() == c.runs {
                c.left_note()
            } else {
                "no finite value".to_owned()
            };
            ("—".to_owned(), why)
        };
        // A note fits its cell's width (a DejaVu character is about 0.55 em wide).
        let small = (0.7 * size)
            .max(st.font(6.0))
            .min(0.85 * cw / (0.55 * note.chars().count().max(1) as f64));
        let big = (FONT, size).into_font().color(&ink).pos(centred);
        let little = (FONT, small).into_font().color(&ink).pos(centred);
        let off = if note.is_empty() {
            0
        } else {
            (0.35 * size) as i32
        };
        chart
            .plotting_area()
            .draw(&(EmptyElement::at((x, y)) + Text::new(main_text, (0, -off), big)))?;
        if !note.is_empty() && small >= st.font(5.0) {
            let below = (0.45 * size + 0.5 * small) as i32;
            chart
                .plotting_area()
                .draw(&(EmptyElement::at((x, y)) + Text::new(note, (0, below), little)))?;
        }
        Ok(())
    }

    /// The colour bar of `hp` on `bar`, level with the cells.
    fn colour_bar<DB: DrawingBackend>(
        &self,
        bar: &DrawingArea<DB, Shift>,
        hp: &HeatPanel,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let st = &self.st;
        // Its ticks drawn by hand, because the mesh's
        // tick marks beside a label read as minus signs.
        let mut cb = ChartBuilder::on(bar)
            .margin(st.margin())
            .margin_left(st.ipx(4.0))
            .margin_right(st.ipx(24.0))
            .x_label_area_size(st.x_label_area())
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
        cb.draw_series((0..STRIPS).map(|k| {
            let (u0, u1) = (k as f64 / STRIPS as f64, (k + 1) as f64 / STRIPS as f64);
            Rectangle::new(
                [(0.0, u0), (1.0, u1)],
                (hp.colour)(0.5 * (u0 + u1)).filled(),
            )
        }))?;
        cb.draw_series(std::iter::once(Rectangle::new(
            [(0.0, 0.0), (1.0, 1.0)],
            DARK.stroke_width(1),
        )))?;
        let left = Pos::new(HPos::Left, VPos::Center);
        cb.draw_series(hp.bar_ticks.iter().map(|(u, label)| {
            EmptyElement::at((1.0, *u))
                + PathElement::new(vec![(0, 0), (st.tick(), 0)], DARK.stroke_width(1))
                + Text::new(
                    label.clone(),
                    (st.tick() + st.ipx(2.0) as i32, 0),
                    (FONT, st.text()).into_font().color(&BLACK).pos(left),
                )
        }))?;
        Ok(())
    }
}
