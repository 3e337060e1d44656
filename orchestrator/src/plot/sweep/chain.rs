//! `sweep-chain`: the metric along the formation tree, one line per x value (at the first y
//! value) and one line per y value (at the last x value).

use super::Sweep;
use super::grid::Stat;
use super::lines::{LinePanel, Series};
use super::names::{short_name, value_label, value_phrase};
use crate::plot::draw::DrawResult;
use plotters::coord::Shift;
use plotters::prelude::*;

impl Sweep {
    pub(super) fn draw_chain<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let g = &self.g;
        let title = format!(
            "{} along the chain, {}{}",
            g.metric.noun,
            self.over_seeds(),
            self.left_out()
        );
        let area = self.titled(root, &title)?;
        let x_ticks: Vec<(f64, String)> = depth_ticks(g.max_depth)
            .map(|d| (f64::from(d), d.to_string()))
            .collect();
        let panel = |caption: String, series: Vec<Series>| LinePanel {
            caption,
            x_desc: "depth (1 = follows the leader)".to_owned(),
            y_desc: g.metric.label.clone(),
            x_ticks: x_ticks.clone(),
            categorical: false,
            x_span: Some((1.0, f64::from(g.max_depth))),
            series,
            band: None,
        };
        let x = &g.x;
        let nx = x.len();
        let by_x: Vec<Series> = (0..nx)
            .map(|i| Series {
                label: value_label(&x.column, &x.texts[i]),
                colour: Self::line_colour(i, nx),
                points: self.chain_points(i, 0),
            })
            .collect();
        let per_x = format!("one line per {}", short_name(&x.column));
        let Some(y) = &g.y else {
            let area = area.split_evenly(self.panels(1));
            return self.line_panel(&area[0], &panel(per_x, by_x), joined);
        };
        let ny = y.len();
        let by_y = (0..ny)
            .map(|j| Series {
                label: value_label(&y.column, &y.texts[j]),
                colour: Self::line_colour(j, ny),
                points: self.chain_points(nx - 1, j),
            })
            .collect();
        let left = format!("{}, {per_x}", value_phrase(&y.column, &y.texts[0]));
        let right = format!(
            "{}, one line per {}",
            value_phrase(&x.column, &x.texts[nx - 1]),
            short_name(&y.column)
        );
        let panels = area.split_evenly(self.panels(2));
        self.line_panel(&panels[0], &panel(left, by_x), joined)?;
        self.line_panel(&panels[1], &panel(right, by_y), joined)
    }

    /// The metric against depth at the cell `(i, j)`: per depth the median over seeds of the
    /// mean over the followers there.
    fn chain_points(&self, i: usize, j: usize) -> Vec<(f64, Option<Stat>)> {
        let c = self.g.cell(i, j);
        (0..self.g.max_depth as usize)
            .map(|d| {
                let at = |s: &super::grid::Seed| s.depth.get(d).and_then(|m| m.get());
                ((d + 1) as f64, c.over_seeds(at))
            })
            .collect()
    }
}

/// The depths labelled on an axis up to `max`: 1 and every multiple of a step of 1, 2 or 5
/// times a power of ten, at most about ten labels.
fn depth_ticks(max: u32) -> impl Iterator<Item = u32> {
    let mut step = 1;
    while max / step > 10 {
        step = if step.to_string().starts_with('2') {
            step / 2 * 5
        } else {
            2 * step
        };
    }
    std::iter::once(1).chain((1..=max / step).map(move |k| k * step).filter(|&d| d > 1))
}

#[cfg(test)]
mod tests {
    #[test]
    fn depth_ticks_are_one_and_round_steps_at_most_about_ten() {
        let t = |max| super::depth_ticks(max).collect::<Vec<_>>();
        assert_eq!(t(5), [1, 2, 3, 4, 5]);
        assert_eq!(t(20), [1, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20]);
        assert_eq!(t(999), [1, 100, 200, 300, 400, 500, 600, 700, 800, 900]);
        assert_eq!(t(45), [1, 5, 10, 15, 20, 25, 30, 35, 40, 45]);
    }
}
