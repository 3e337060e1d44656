//! Writing a figure as PNG and SVG. The SVG gets its printed size in inches, the bundled font's
//! family name, and real dashes (`stroke-dasharray`) where plotters can only draw solid lines.

use super::draw::DrawResult;
use super::style::{FigureSize, Stroke};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// A picture that can draw itself on any plotters backend (`joined`: the SVG backend, which
/// takes long polylines whole).
pub(crate) trait Picture {
    /// Draws the picture on `root`.
    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, joined: bool) -> DrawResult
    where
        DB::ErrorType: 'static;
}

/// Draws `pic` as `dir/stem.png` and `dir/stem.svg` at `px` pixels for a figure of `size`,
/// pushing both paths to `files`. On failure, the file that failed and the message.
pub(crate) fn render_png_svg(
    dir: &Path,
    stem: &str,
    px: (u32, u32),
    size: FigureSize,
    pic: &impl Picture,
    files: &mut Vec<PathBuf>,
) -> Result<(), (PathBuf, String)> {
    let png = dir.join(format!("{stem}.png"));
    let mut rgb = vec![0u8; px.0 as usize * px.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, px).into_drawing_area();
        pic.paint(&root, false)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| (png.clone(), e.to_string()))?;
    }
    write_png(&png, px, &rgb).map_err(|e| (png.clone(), e.to_string()))?;
    files.push(png);
    let svg = dir.join(format!("{stem}.svg"));
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, px).into_drawing_area();
        pic.paint(&root, true)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| (svg.clone(), e.to_string()))?;
    }
    std::fs::write(&svg, finish_svg(&text, px, size)).map_err(|e| (svg.clone(), e.to_string()))?;
    files.push(svg);
    Ok(())
}

/// Writes 8-bit RGB pixels `rgb` of a `w` x `h` picture as the PNG `path`, compressed with
/// `fdeflate` (png's `Compression::Fast`): a figure of flat colours and thin lines comes out
/// about as small as at the default level, in a fraction of the time, which is most of a short
/// run's time after its last step.
fn write_png(path: &Path, (w, h): (u32, u32), rgb: &[u8]) -> Result<(), png::EncodingError> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    let mut out = enc.write_header()?;
    out.write_image_data(rgb)?;
    out.finish()
}

/// The SVG of plotters with its size in inches and tagged polylines dashed.
fn finish_svg(svg: &str, (w, h): (u32, u32), size: FigureSize) -> String {
    let inches = |v: u32| format!("{:.3}in", f64::from(v) / size.dpi());
    let mut out = String::with_capacity(svg.len() + 64);
    for (i, line) in svg.lines().enumerate() {
        if i == 0 && line.starts_with("<svg") {
            out.push_str(&line.replacen(
                &format!("width=\"{w}\" height=\"{h}\""),
                &format!("width=\"{}\" height=\"{}\"", inches(w), inches(h)),
                1,
            ));
        } else {
            out.push_str(&dashed(line));
        }
        out.push('\n');
    }
    out
}

/// `line` with a dash tag (see [`Stroke::svg_tag`]) replaced by its `stroke-dasharray`.
fn dashed(line: &str) -> String {
    if !line.starts_with("<polyline") {
        return line.to_owned();
    }
    for dash in Stroke::CYCLE {
        let Some(tag) = dash.svg_tag() else { continue };
        let attr = format!("opacity=\"{tag}\"");
        if line.contains(&attr) {
            let width: f64 = attribute(line, "stroke-width")
                .and_then(|v| v.parse().ok())
                .unwrap_or(1.0);
            let scale = width.max(1.5);
            let array: Vec<String> = dash
                .pattern()
                .iter()
                .map(|v| format!("{:.1}", v * scale))
                .collect();
            return line.replacen(
                &attr,
                &format!("opacity=\"1\" stroke-dasharray=\"{}\"", array.join(" ")),
                1,
            );
        }
    }
    line.to_owned()
}

/// The value of `name="..."` in one SVG element.
pub(crate) fn attribute<'a>(element: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let start = element.find(&key)? + key.len();
    let len = element[start..].find('"')?;
    Some(&element[start..start + len])
}
