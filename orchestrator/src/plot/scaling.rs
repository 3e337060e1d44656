//! The cost-against-size figure of `formation bench --scaling`: robot-steps/s and the memory of
//! every process of a run against the team size, log-log, one line per way of running, with the
//! compute limit as dashed lines.

use super::axes::{Axis, Scale};
use super::draw::{DrawResult, Legend, Swatch, marker, panel, trace};
use super::render::{Picture, render_png_svg};
use super::style::{DARK, FONT, FigureSize, PALETTE, Pen, Stroke, Style, register_bundled_font};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One way of running: its label and its `(robots, value)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// Its name in the legend.
    pub label: String,
    /// `(robots, value)`, in increasing robots.
    pub points: Vec<(f64, f64)>,
}

/// What the figure shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Millions of robot-steps/s against robots, a line per way.
    pub rate: Vec<Line>,
    /// Memory [MiB] against robots, a line per way.
    pub memory: Vec<Line>,
    /// Horizontal lines on the rate panel: their label and millions of robot-steps/s.
    pub limits: Vec<(String, f64)>,
}

/// The figure drawn at a size.
struct Shown<'a>(&'a Figure, Style);

/// Draws `scaling.png` and `scaling.svg` into `dir`; on failure, the file and the message.
///
/// # Errors
/// The bundled font cannot be registered, or a file cannot be written.
pub fn draw(dir: &Path, fig: &Figure) -> Result<(), (PathBuf, String)> {
    if !register_bundled_font() {
        return Err((dir.to_path_buf(), "the bundled font did not load".into()));
    }
    let size = FigureSize::Screen;
    let w = size.width_px();
    let px = (w, (f64::from(w) * 0.5).round() as u32);
    let mut files = Vec::new();
    render_png_svg(
        dir,
        "scaling",
        px,
        size,
        &Shown(fig, size.style()),
        &mut files,
    )
}

impl Picture for Shown<'_> {
    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, joined: bool) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (fig, st) = (self.0, &self.1);
        root.fill(&WHITE)?;
        let area = root.titled(
            "cost against team size (formation bench --scaling)",
            (FONT, st.title()),
        )?;
        let legend = legend(fig, st);
        let lh = legend.height(&area, area.dim_in_pixel().0, st);
        let (top, body) = area.split_vertically(lh);
        legend.draw(&top, st)?;
        let panels = body.split_evenly((1, 2));
        let limits: Vec<Line> = fig
            .limits
            .iter()
            .map(|(label, v)| Line {
                label: label.clone(),
                points: x_span(fig).map(|x| (x, *v)).to_vec(),
            })
            .collect();
        lines_panel(
            &panels[0],
            &fig.rate,
            &limits,
            "million robot-steps/s (log)",
            st,
            joined,
        )?;
        lines_panel(
            &panels[1],
            &fig.memory,
            &[],
            "memory of every process, Pss [MiB] (log)",
            st,
            joined,
        )?;
        Ok(())
    }
}

/// The smallest and largest team size of the figure.
fn x_span(fig: &Figure) -> [f64; 2] {
    let xs = fig
        .rate
        .iter()
        .chain(&fig.memory)
        .flat_map(|l| l.points.iter().map(|p| p.0));
    let (lo, hi) = xs.fold((f64::INFINITY, 0.0_f64), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    if lo.is_finite() {
        [lo, hi.max(lo * 10.0)]
    } else {
        [1.0, 10.0]
    }
}

/// The colour of the `k`-th way.
fn colour(k: usize) -> RGBColor {
    PALETTE[1 + k % (PALETTE.len() - 1)]
}

/// One entry per way, then one per limit.
fn legend(fig: &Figure, st: &Style) -> Legend {
    let mut entries: Vec<(String, Swatch)> = fig
        .rate
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let (shape, filled) = marker(k, st.px(2.6));
            let pen = Pen::new(colour(k), st.line(), Stroke::Solid);
            (l.label.clone(), Swatch::Marker(pen, shape, filled))
        })
        .collect();
    for (k, (label, _)) in fig.limits.iter().enumerate() {
        let dash = if k == 0 {
            Stroke::Dashed
        } else {
            Stroke::Dotted
        };
        entries.push((label.clone(), Swatch::Line(Pen::new(DARK, st.line(), dash))));
    }
    Legend { entries }
}

/// A log-log panel of `lines` (and the dashed `limits`) against robots.
fn lines_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lines: &[Line],
    limits: &[Line],
    y_desc: &str,
    st: &Style,
    joined: bool,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let ys = lines
        .iter()
        .chain(limits)
        .flat_map(|l| l.points.iter().map(|p| p.1));
    let (ylo, yhi) = ys
        .filter(|v| *v > 0.0)
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    let (ylo, yhi) = if ylo.is_finite() {
        (ylo, yhi.max(ylo * 10.0))
    } else {
        (1.0, 10.0)
    };
    let [xlo, xhi] = x_span_of(lines);
    let x = Axis::auto(Scale::log_fit(xlo, xhi, true), 6);
    let y = Axis::auto(Scale::log_fit(ylo, yhi, true), 6);
    let chart = panel(area, x, y, Some("robots (log)"), y_desc, st)?;
    for (k, l) in limits.iter().enumerate() {
        let dash = if k == 0 {
            Stroke::Dashed
        } else {
            Stroke::Dotted
        };
        trace(
            &chart,
            std::slice::from_ref(&l.points),
            Pen::new(DARK, st.line(), dash),
            joined,
        )?;
    }
    let base = chart.plotting_area().get_base_pixel();
    let pa = chart.plotting_area().strip_coord_spec();
    for (k, l) in lines.iter().enumerate() {
        let c = colour(k);
        trace(
            &chart,
            std::slice::from_ref(&l.points),
            Pen::new(c, st.line(), Stroke::Solid),
            joined,
        )?;
        let (shape, filled) = marker(k, st.px(2.6));
        for p in &l.points {
            let at = chart.backend_coord(p);
            let pts: Vec<(i32, i32)> = shape
                .iter()
                .map(|q| (at.0 - base.0 + q.0, at.1 - base.1 + q.1))
                .collect();
            let fill = if filled { c.filled() } else { WHITE.filled() };
            pa.draw(&Polygon::new(pts.clone(), fill))?;
            let mut outline = pts.clone();
            outline.extend(pts.first());
            pa.draw(&PathElement::new(outline, c.stroke_width(st.line())))?;
        }
    }
    Ok(())
}

/// The team sizes `lines` span.
fn x_span_of(lines: &[Line]) -> [f64; 2] {
    x_span(&Figure {
        rate: lines.to_vec(),
        memory: Vec::new(),
        limits: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig() -> Figure {
        let l = |label: &str, k: f64| Line {
            label: label.into(),
            points: vec![(3.0, 1e5 * k), (1000.0, 3e6 * k), (100_000.0, 3.7e6 * k)],
        };
        Figure {
            rate: vec![l("multi-process", 1.0), l("in-process", 0.9)],
            memory: vec![l("multi-process", 1e-4), l("in-process", 0.7e-4)],
            limits: vec![
                ("compute limit, 1 CPU".into(), 3.6e6),
                ("compute limit, 2 CPUs".into(), 7.2e6),
            ],
        }
    }

    #[test]
    fn the_figure_is_drawn_as_png_and_svg_with_every_legend_entry() {
        let dir = tempfile::tempdir().unwrap();
        draw(dir.path(), &fig()).expect("drawn");
        let png = std::fs::metadata(dir.path().join("scaling.png")).unwrap();
        assert!(
            png.len() > 10_000,
            "a PNG of a real figure: {} B",
            png.len()
        );
        let svg = std::fs::read_to_string(dir.path().join("scaling.svg")).unwrap();
        for label in [
            "multi-process",
            "in-process",
            "compute limit, 2 CPUs",
            "robots (log)",
        ] {
            assert!(svg.contains(label), "the SVG names {label}");
        }
        assert!(svg.contains("stroke-dasharray"), "the limits are dashed");
    }

    #[test]
    fn the_x_span_covers_every_point_and_a_lone_size_gets_a_decade() {
        assert_eq!(x_span(&fig()), [3.0, 100_000.0]);
        let one = Figure {
            rate: vec![Line {
                label: "a".into(),
                points: vec![(50.0, 1.0)],
            }],
            memory: Vec::new(),
            limits: Vec::new(),
        };
        assert_eq!(x_span(&one), [50.0, 500.0]);
    }
}
