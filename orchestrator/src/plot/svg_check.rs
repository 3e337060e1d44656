//! Reading back what an SVG figure shows, for tests: its frames, legends, lines and marks.

use super::render::attribute;
use super::style::{AXIS, LEGEND_EDGE};
use plotters::style::RGBColor;

/// `#RRGGBB` as plotters writes it.
pub(crate) fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// An axis-aligned box [px].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rect {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) w: f64,
    pub(crate) h: f64,
}

impl Rect {
    pub(crate) fn overlaps(&self, o: &Rect) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }

    pub(crate) fn contains(&self, (x, y): (f64, f64)) -> bool {
        x >= self.x - 0.5
            && x <= self.x + self.w + 0.5
            && y >= self.y - 0.5
            && y <= self.y + self.h + 0.5
    }
}

/// One `<polyline>`.
#[derive(Debug, Clone)]
pub(crate) struct Line {
    pub(crate) stroke: String,
    pub(crate) width: u32,
    pub(crate) dash: Option<String>,
    pub(crate) points: Vec<(f64, f64)>,
}

/// The elements of an SVG written by the renderer (one element per line).
pub(crate) struct Svg {
    pub(crate) text: String,
}

fn num(e: &str, name: &str) -> f64 {
    attribute(e, name)
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

impl Svg {
    pub(crate) fn read(path: &std::path::Path) -> Self {
        Self {
            text: std::fs::read_to_string(path).unwrap(),
        }
    }

    fn rects(&self, stroke: RGBColor) -> Vec<Rect> {
        let s = format!("stroke=\"{}\"", hex(stroke));
        self.text
            .lines()
            .filter(|l| l.starts_with("<rect") && l.contains(&s) && l.contains("fill=\"none\""))
            .map(|e| Rect {
                x: num(e, "x"),
                y: num(e, "y"),
                w: num(e, "width"),
                h: num(e, "height"),
            })
            .collect()
    }

    /// The frames of the plotting areas, in drawing order.
    pub(crate) fn frames(&self) -> Vec<Rect> {
        self.rects(AXIS)
    }

    /// The boxes of the legends.
    pub(crate) fn legends(&self) -> Vec<Rect> {
        self.rects(LEGEND_EDGE)
    }

    /// Every polyline.
    pub(crate) fn lines(&self) -> Vec<Line> {
        self.text
            .lines()
            .filter(|l| l.starts_with("<polyline"))
            .map(|e| Line {
                stroke: attribute(e, "stroke").unwrap_or_default().to_owned(),
                width: num(e, "stroke-width") as u32,
                dash: attribute(e, "stroke-dasharray").map(str::to_owned),
                points: attribute(e, "points")
                    .unwrap_or_default()
                    .split_whitespace()
                    .filter_map(|p| {
                        let (x, y) = p.split_once(',')?;
                        Some((x.parse().ok()?, y.parse().ok()?))
                    })
                    .collect(),
            })
            .collect()
    }

    /// The polylines in `colour` lying inside `frame`.
    pub(crate) fn lines_in(&self, frame: &Rect, colour: RGBColor) -> Vec<Line> {
        self.lines()
            .into_iter()
            .filter(|l| l.stroke == hex(colour) && l.points.iter().all(|p| frame.contains(*p)))
            .collect()
    }

    /// Centres of the filled circles in `colour`.
    pub(crate) fn dots(&self, colour: RGBColor) -> Vec<(f64, f64)> {
        let fill = format!("fill=\"{}\"", hex(colour));
        self.text
            .lines()
            .filter(|l| l.starts_with("<circle") && l.contains(&fill))
            .map(|e| (num(e, "cx"), num(e, "cy")))
            .collect()
    }

    /// Elements starting with `<tag` whose text contains `needle`.
    pub(crate) fn count(&self, tag: &str, needle: &str) -> usize {
        self.text
            .lines()
            .filter(|l| l.starts_with(tag) && l.contains(needle))
            .count()
    }

    /// Every text: its anchor `(x, y)` and what it says (entities as written).
    /// (plotters writes the body on a line of its own between the tags).
    pub(crate) fn texts(&self) -> Vec<((f64, f64), String)> {
        self.text
            .split("<text")
            .skip(1)
            .filter_map(|e| {
                let body = &e[e.find('>')? + 1..e.find("</text>")?];
                Some(((num(e, "x"), num(e, "y")), body.trim().to_owned()))
            })
            .collect()
    }

    /// The anchors of the texts that say exactly `what`.
    pub(crate) fn text_at(&self, what: &str) -> Vec<(f64, f64)> {
        self.texts()
            .into_iter()
            .filter(|(_, t)| t == what)
            .map(|(p, _)| p)
            .collect()
    }

    /// The font sizes of every text [SVG user units].
    pub(crate) fn font_sizes(&self) -> Vec<f64> {
        self.text
            .lines()
            .filter(|l| l.starts_with("<text"))
            .map(|e| num(e, "font-size"))
            .collect()
    }
}
