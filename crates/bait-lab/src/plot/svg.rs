//! A small SVG writer, text measurement with the embedded font, and rasterisation to PNG.
//!
//! Every figure is drawn once, as SVG text; the PNG is that SVG rendered by `resvg` with the
//! embedded DejaVu Sans as its only font, so the two files show the same picture and the PNG
//! does not depend on the fonts of the machine.

use super::palette::Colour;
use super::PlotError;
use resvg::tiny_skia;
use resvg::usvg;
use std::fmt::Write;
use std::sync::{Arc, OnceLock};

/// DejaVu Sans (see `assets/DejaVu-LICENSE.txt`).
pub(crate) static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The family name of [`FONT`], first in the SVG's `font-family` list.
const FONT_FAMILY: &str = "DejaVu Sans";

/// Formats a coordinate with at most two decimals, without trailing zeros.
pub(crate) fn num(v: f64) -> String {
    let v = if v.is_finite() { v } else { 0.0 };
    let mut s = format!("{v:.2}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if s == "-0" {
        s = "0".into();
    }
    s
}

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

/// A run of text, either on the baseline or raised as a superscript.
struct Span<'a> {
    text: &'a str,
    sup: bool,
}

/// Splits `a^{b}c` into spans; `^{…}` marks a superscript.
fn spans(text: &str) -> Vec<Span<'_>> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("^{") {
        let Some(len) = rest[i + 2..].find('}') else { break };
        if i > 0 {
            out.push(Span {
                text: &rest[..i],
                sup: false,
            });
        }
        out.push(Span {
            text: &rest[i + 2..i + 2 + len],
            sup: true,
        });
        rest = &rest[i + 3 + len..];
    }
    if !rest.is_empty() {
        out.push(Span {
            text: rest,
            sup: false,
        });
    }
    out
}

/// Size of a superscript relative to its text.
const SUP_SCALE: f64 = 0.7;

fn face() -> Option<&'static ttf_parser::Face<'static>> {
    static FACE: OnceLock<Option<ttf_parser::Face<'static>>> = OnceLock::new();
    FACE.get_or_init(|| ttf_parser::Face::parse(FONT, 0).ok())
        .as_ref()
}

fn plain_width(text: &str, size: f64) -> f64 {
    let Some(face) = face() else {
        return 0.55 * size * text.chars().count() as f64;
    };
    let upem = f64::from(face.units_per_em());
    text.chars()
        .map(|c| match face.glyph_index(c) {
            Some(g) => f64::from(face.glyph_hor_advance(g).unwrap_or(0)) / upem * size,
            None => 0.6 * size,
        })
        .sum()
}

/// Width in pixels of `text` (with `^{…}` superscripts) set in the embedded font at `size`.
pub(crate) fn text_width(text: &str, size: f64) -> f64 {
    spans(text)
        .iter()
        .map(|s| plain_width(s.text, if s.sup { size * SUP_SCALE } else { size }))
        .sum()
}

/// Horizontal alignment of text relative to its anchor point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Anchor {
    /// The text starts at the point.
    Start,
    /// The text is centred on the point.
    Middle,
    /// The text ends at the point.
    End,
}

/// How a piece of text looks.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TextStyle {
    /// Font size (px).
    pub size: f64,
    /// Horizontal alignment.
    pub anchor: Anchor,
    /// Colour.
    pub colour: Colour,
    /// Rotation about the anchor point (degrees, clockwise).
    pub rotate: f64,
    /// A white outline behind the glyphs, to keep the text readable over lines.
    pub halo: bool,
}

impl TextStyle {
    /// Dark grey text of `size`, starting at its point.
    pub fn new(size: f64) -> Self {
        Self {
            size,
            anchor: Anchor::Start,
            colour: Colour::TEXT,
            rotate: 0.0,
            halo: false,
        }
    }

    /// With another alignment.
    pub fn anchor(mut self, anchor: Anchor) -> Self {
        self.anchor = anchor;
        self
    }

    /// With another colour.
    pub fn colour(mut self, colour: Colour) -> Self {
        self.colour = colour;
        self
    }

    /// Rotated about its point.
    pub fn rotate(mut self, degrees: f64) -> Self {
        self.rotate = degrees;
        self
    }

    /// With a white outline behind the glyphs.
    pub fn halo(mut self) -> Self {
        self.halo = true;
        self
    }
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stroke {
    /// Colour.
    pub colour: Colour,
    /// Width (px).
    pub width: f64,
    /// Dash pattern (`stroke-dasharray`), solid when `None`.
    pub dash: Option<&'static str>,
    /// Opacity in 0…1.
    pub opacity: f64,
}

impl Stroke {
    /// A solid, opaque line.
    pub fn solid(colour: Colour, width: f64) -> Self {
        Self {
            colour,
            width,
            dash: None,
            opacity: 1.0,
        }
    }

    /// With a dash pattern.
    pub fn dashed(mut self, dash: &'static str) -> Self {
        self.dash = Some(dash);
        self
    }

    /// With an opacity.
    pub fn opacity(mut self, opacity: f64) -> Self {
        self.opacity = opacity;
        self
    }

    fn attrs(&self) -> String {
        let mut s = format!(
            r#" fill="none" stroke="{}" stroke-width="{}" stroke-linejoin="round" stroke-linecap="butt""#,
            self.colour,
            num(self.width)
        );
        if let Some(d) = self.dash {
            let _ = write!(s, r#" stroke-dasharray="{d}""#);
        }
        if self.opacity < 1.0 {
            let _ = write!(s, r#" stroke-opacity="{}""#, num(self.opacity));
        }
        s
    }
}

/// An SVG document under construction, in pixel units.
pub(crate) struct Svg {
    width: f64,
    height: f64,
    body: String,
    clips: usize,
}

impl Svg {
    /// An empty white canvas.
    pub fn new(width: f64, height: f64) -> Self {
        let mut svg = Self {
            width,
            height,
            body: String::new(),
            clips: 0,
        };
        svg.rect(0.0, 0.0, width, height, Some((Colour::WHITE, 1.0)), None);
        svg
    }

    /// A straight line.
    pub fn line(&mut self, x1: f64, y1: f64, x2: f64, y2: f64, stroke: Stroke) {
        let _ = writeln!(
            self.body,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}"{}/>"#,
            num(x1),
            num(y1),
            num(x2),
            num(y2),
            stroke.attrs()
        );
    }

    /// An open path through `points` (nothing when fewer than two).
    pub fn polyline(&mut self, points: &[(f64, f64)], stroke: Stroke) {
        if points.len() < 2 {
            return;
        }
        let mut pts = String::with_capacity(points.len() * 12);
        for (i, (x, y)) in points.iter().enumerate() {
            if i > 0 {
                pts.push(' ');
            }
            let _ = write!(pts, "{},{}", num(*x), num(*y));
        }
        let _ = writeln!(self.body, r#"<polyline points="{pts}"{}/>"#, stroke.attrs());
    }

    /// A closed, filled polygon.
    pub fn polygon(&mut self, points: &[(f64, f64)], fill: Colour, opacity: f64) {
        if points.len() < 3 {
            return;
        }
        let pts: Vec<String> = points
            .iter()
            .map(|(x, y)| format!("{},{}", num(*x), num(*y)))
            .collect();
        let _ = writeln!(
            self.body,
            r#"<polygon points="{}" fill="{fill}" fill-opacity="{}" stroke="none"/>"#,
            pts.join(" "),
            num(opacity)
        );
    }

    /// A rectangle, filled (colour, opacity) and/or stroked.
    pub fn rect(
        &mut self,
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        fill: Option<(Colour, f64)>,
        stroke: Option<Stroke>,
    ) {
        let (x, w) = if w < 0.0 { (x + w, -w) } else { (x, w) };
        let (y, h) = if h < 0.0 { (y + h, -h) } else { (y, h) };
        let mut attrs = match fill {
            Some((c, o)) if o < 1.0 => format!(r#" fill="{c}" fill-opacity="{}""#, num(o)),
            Some((c, _)) => format!(r#" fill="{c}""#),
            None => r#" fill="none""#.to_string(),
        };
        if let Some(s) = stroke {
            attrs.push_str(&s.attrs().replacen(r#" fill="none""#, "", 1));
        }
        let _ = writeln!(
            self.body,
            r#"<rect x="{}" y="{}" width="{}" height="{}"{attrs}/>"#,
            num(x),
            num(y),
            num(w),
            num(h)
        );
    }

    /// A filled circle.
    pub fn circle(&mut self, cx: f64, cy: f64, r: f64, fill: Colour, stroke: Option<Stroke>) {
        let extra = stroke
            .map(|s| s.attrs().replacen(r#" fill="none""#, "", 1))
            .unwrap_or_default();
        let _ = writeln!(
            self.body,
            r#"<circle cx="{}" cy="{}" r="{}" fill="{fill}"{extra}/>"#,
            num(cx),
            num(cy),
            num(r)
        );
    }

    /// Text with its baseline at `y`; `^{…}` in `text` is set as a superscript.
    pub fn text(&mut self, x: f64, y: f64, text: &str, style: TextStyle) {
        let anchor = match style.anchor {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        };
        let mut attrs = format!(
            r#"x="{}" y="{}" font-size="{}" fill="{}" text-anchor="{anchor}""#,
            num(x),
            num(y),
            num(style.size),
            style.colour
        );
        if style.halo {
            attrs.push_str(
                r##" stroke="#ffffff" stroke-width="3" stroke-linejoin="round" paint-order="stroke""##,
            );
        }
        if style.rotate != 0.0 {
            let _ = write!(
                attrs,
                r#" transform="rotate({} {} {})""#,
                num(style.rotate),
                num(x),
                num(y)
            );
        }
        let mut content = String::new();
        for s in spans(text) {
            if s.sup {
                let _ = write!(
                    content,
                    r#"<tspan font-size="{}" baseline-shift="super">{}</tspan>"#,
                    num(style.size * SUP_SCALE),
                    escape(s.text)
                );
            } else {
                content.push_str(&escape(s.text));
            }
        }
        let _ = writeln!(self.body, "<text {attrs}>{content}</text>");
    }

    /// Starts a group clipped to a rectangle; close it with [`Svg::end_group`].
    pub fn begin_clip(&mut self, x: f64, y: f64, w: f64, h: f64) {
        self.clips += 1;
        let id = self.clips;
        let _ = writeln!(
            self.body,
            r#"<clipPath id="clip{id}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath>"#,
            num(x),
            num(y),
            num(w),
            num(h)
        );
        let _ = writeln!(self.body, r#"<g clip-path="url(#clip{id})">"#);
    }

    /// Ends a group started by [`Svg::begin_clip`].
    pub fn end_group(&mut self) {
        self.body.push_str("</g>\n");
    }

    /// The finished document, with `title` as its `<title>`.
    pub fn finish(self, title: &str) -> String {
        format!(
            concat!(
                r#"<?xml version="1.0" encoding="UTF-8"?>"#,
                "\n",
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" "#,
                r#"font-family="{family}, Verdana, Arial, sans-serif">"#,
                "\n<title>{title}</title>\n{body}</svg>\n"
            ),
            w = num(self.width),
            h = num(self.height),
            family = FONT_FAMILY,
            title = escape(title),
            body = self.body
        )
    }
}

fn font_db() -> Arc<usvg::fontdb::Database> {
    static DB: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_font_data(FONT.to_vec());
        db.set_sans_serif_family(FONT_FAMILY);
        db.set_serif_family(FONT_FAMILY);
        Arc::new(db)
    })
    .clone()
}

/// Renders an SVG document to PNG bytes at `scale` pixels per SVG unit, using only the
/// embedded font.
pub(crate) fn render_png(svg: &str, scale: f32, figure: &str) -> Result<Vec<u8>, PlotError> {
    let err = |message: String| PlotError::Render {
        figure: figure.to_string(),
        message,
    };
    let opt = usvg::Options {
        font_family: FONT_FAMILY.to_string(),
        fontdb: font_db(),
        ..Default::default()
    };
    let tree = usvg::Tree::from_str(svg, &opt).map_err(|e| err(e.to_string()))?;
    let size = tree
        .size()
        .to_int_size()
        .scale_by(scale)
        .ok_or_else(|| err(format!("cannot scale the canvas by {scale}")))?;
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| {
        err(format!(
            "cannot allocate a {}×{} image",
            size.width(),
            size.height()
        ))
    })?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    pixmap.encode_png().map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        assert_eq!(num(1.0), "1");
        assert_eq!(num(1.256), "1.26");
        assert_eq!(num(-0.001), "0");
        assert_eq!(num(f64::NAN), "0");
    }

    #[test]
    fn superscripts_split() {
        let s = spans("φ^{GT} end");
        assert_eq!(s.len(), 3);
        assert!(s[1].sup);
        assert_eq!(s[1].text, "GT");
        assert!(text_width("φ^{GT}", 10.0) < text_width("φGT", 10.0));
    }

    #[test]
    fn text_renders_with_the_embedded_font() {
        let mut svg = Svg::new(200.0, 40.0);
        svg.text(10.0, 28.0, "Hello φ^{GT}", TextStyle::new(20.0));
        let png = render_png(&svg.finish("t"), 1.0, "t").unwrap();
        let img = tiny_skia::Pixmap::decode_png(&png).unwrap();
        let dark = img.pixels().iter().filter(|p| p.red() < 100).count();
        assert!(dark > 50, "text was not drawn ({dark} dark pixels)");
    }

    #[test]
    fn text_is_measured_with_the_font() {
        let w = text_width("Hello", 20.0);
        assert!(w > 40.0 && w < 70.0, "{w}");
    }
}
