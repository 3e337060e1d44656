//! The look shared by every figure: printed size, font, text sizes, colours and line styles.
//!
//! Sizes are given in points at the printed size ([`FigureSize`]) and turned into pixels here,
//! so that a figure drawn for one column of a paper has 8-10 pt text once printed there.

use plotters::style::{FontStyle, RGBAColor, RGBColor, register_font};
use std::sync::OnceLock;

/// The font family every figure uses: the bundled DejaVu Sans, registered under its own name so
/// that an SVG names the family it was laid out with.
pub(crate) const FONT: &str = "DejaVu Sans";
const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the bundled font once; `false` if it could not be loaded.
pub(crate) fn register_bundled_font() -> bool {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok())
}

/// The printed size a figure is drawn for. Text is 8-10 pt and lines about 1 pt at that size.
/// A `clap::ValueEnum`, so that a command-line option can take it as `screen` or `column`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum FigureSize {
    /// 7 in wide at 200 dpi (1400 px): a page-wide figure, or a look on screen. With a title.
    /// The default.
    #[default]
    Screen,
    /// 3.5 in wide at 300 dpi (1050 px): one column of a two-column paper. No title (a paper's
    /// caption says it), panels stacked.
    Column,
}

impl FigureSize {
    /// Printed width [in].
    pub fn width_in(self) -> f64 {
        match self {
            Self::Screen => 7.0,
            Self::Column => 3.5,
        }
    }

    /// Pixels per inch of the PNG, and SVG user units per inch.
    pub fn dpi(self) -> f64 {
        match self {
            Self::Screen => 200.0,
            Self::Column => 300.0,
        }
    }

    /// Image width [px].
    pub fn width_px(self) -> u32 {
        (self.width_in() * self.dpi()).round() as u32
    }

    /// The pixel sizes of text, lines and margins at this size.
    pub(crate) fn style(self) -> Style {
        Style {
            size: self,
            px_per_pt: self.dpi() / 72.0,
        }
    }
}

/// Text, line and spacing sizes in pixels for one [`FigureSize`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Style {
    pub(crate) size: FigureSize,
    px_per_pt: f64,
}

impl Style {
    /// `pt` points in pixels.
    pub(crate) fn px(&self, pt: f64) -> f64 {
        pt * self.px_per_pt
    }

    /// `pt` points in whole pixels, at least 1.
    pub(crate) fn ipx(&self, pt: f64) -> u32 {
        self.px(pt).round().max(1.0) as u32
    }

    /// A plotters font size for `pt`-point text: plotters' SVG backend writes `size / 1.24` as
    /// the CSS font size, and its bitmap backend's glyphs match that. Whole pixels, rounded up,
    /// because the axis labels take whole pixels (rounded down).
    pub(crate) fn font(&self, pt: f64) -> f64 {
        (1.24 * self.px(pt)).ceil()
    }

    /// Tick labels and legend entries.
    pub(crate) fn text(&self) -> f64 {
        self.font(8.0)
    }

    /// Axis descriptions.
    pub(crate) fn label(&self) -> f64 {
        self.font(8.5)
    }

    /// Figure titles and panel captions.
    pub(crate) fn title(&self) -> f64 {
        self.font(9.5)
    }

    /// About how many ticks a time axis of a panel in a two-column grid takes.
    pub(crate) fn time_ticks(&self) -> usize {
        match self.size {
            FigureSize::Screen => 6,
            FigureSize::Column => 3,
        }
    }

    /// Whether the figure carries a title (a paper's caption replaces it).
    pub(crate) fn titled(&self) -> bool {
        self.size == FigureSize::Screen
    }

    /// The width of a data line [px].
    pub(crate) fn line(&self) -> u32 {
        self.ipx(0.85)
    }

    /// Space around a panel [px].
    pub(crate) fn margin(&self) -> u32 {
        self.ipx(4.0)
    }

    /// Room for the x tick labels and the x description [px].
    pub(crate) fn x_label_area(&self) -> u32 {
        self.ipx(24.0)
    }

    /// Room for the y tick labels and the y description [px].
    pub(crate) fn y_label_area(&self) -> u32 {
        self.ipx(44.0)
    }

    /// Length of a tick mark [px].
    pub(crate) fn tick(&self) -> i32 {
        self.ipx(2.5) as i32
    }
}

/// How a line is stroked: its pattern, in multiples of its width (on, off, on, off, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stroke {
    Solid,
    Dashed,
    Dotted,
    DashDot,
    LongDash,
    DashDotDot,
}

impl Stroke {
    /// The styles followers cycle through, so that coinciding curves stay distinguishable.
    pub(crate) const CYCLE: [Stroke; 6] = [
        Stroke::Solid,
        Stroke::Dashed,
        Stroke::DashDot,
        Stroke::Dotted,
        Stroke::LongDash,
        Stroke::DashDotDot,
    ];

    /// On-off lengths in line widths; empty when solid.
    pub(crate) fn pattern(self) -> &'static [f64] {
        match self {
            Stroke::Solid => &[],
            Stroke::Dashed => &[4.0, 2.0],
            Stroke::Dotted => &[1.0, 1.6],
            Stroke::DashDot => &[4.5, 1.6, 1.0, 1.6],
            Stroke::LongDash => &[9.0, 2.5],
            Stroke::DashDotDot => &[4.5, 1.6, 1.0, 1.6, 1.0, 1.6],
        }
    }

    /// The opacity that tags a dashed polyline in the SVG until the renderer turns it into a
    /// `stroke-dasharray` (plotters writes no dash attribute).
    pub(crate) fn svg_tag(self) -> Option<f64> {
        const TAGS: [f64; 6] = [1.0, 0.9991, 0.9992, 0.9993, 0.9994, 0.9995];
        let i = Self::CYCLE.iter().position(|d| *d == self)?;
        (i > 0).then_some(TAGS[i])
    }
}

/// A line's colour, width [px] and dash.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pen {
    pub(crate) colour: RGBColor,
    pub(crate) width: u32,
    pub(crate) dash: Stroke,
}

impl Pen {
    pub(crate) fn new(colour: RGBColor, width: u32, dash: Stroke) -> Self {
        Self {
            colour,
            width,
            dash,
        }
    }

    /// The colour to stroke a whole polyline with in the SVG: tagged when dashed.
    pub(crate) fn svg_colour(self) -> RGBAColor {
        let RGBColor(r, g, b) = self.colour;
        RGBAColor(r, g, b, self.dash.svg_tag().unwrap_or(1.0))
    }
}

/// Colours of the first robots: the leader black, then a qualitative palette.
pub(crate) const PALETTE: [RGBColor; 12] = [
    RGBColor(0, 0, 0),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(57, 59, 121),
    RGBColor(173, 73, 74),
];

/// A viridis-like colour map, `u` in [0, 1].
pub(crate) fn colour_map(u: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let x = u.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

pub(crate) const GREY: RGBColor = RGBColor(150, 150, 150);
pub(crate) const DARK: RGBColor = RGBColor(90, 90, 90);
pub(crate) const LIGHT: RGBColor = RGBColor(238, 238, 238);
pub(crate) const MID: RGBColor = RGBColor(210, 210, 210);
/// The frame of a plotting area; no other element uses it (tests find the frames by it).
pub(crate) const AXIS: RGBColor = RGBColor(40, 40, 40);
/// The frame of a legend; no other element uses it.
pub(crate) const LEGEND_EDGE: RGBColor = RGBColor(170, 170, 171);
