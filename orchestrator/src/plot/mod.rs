//! Figures of runs ([`run`]) and of sweeps ([`sweep`]), drawn with plotters as PNG and SVG on
//! one toolkit: [`style`] (printed size, font, colours, dashes), [`axes`] (scales and ticks),
//! [`draw`] (panels, traces, legends) and [`render`] (files).
//!
//! Text is rendered with the bundled DejaVu Sans (`assets/`), so no system font is needed, and
//! every SVG names that family.

pub(crate) mod axes;
pub(crate) mod draw;
pub(crate) mod render;
pub mod run;
pub mod scaling;
pub(crate) mod style;
pub mod sweep;

pub use style::FigureSize;

#[cfg(test)]
pub(crate) mod svg_check;
