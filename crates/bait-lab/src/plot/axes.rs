//! Axes: linear and logarithmic scales with "nice" ticks, a plot frame that maps data to
//! pixels and draws its grid, ticks and labels, and legends.

use super::palette::Colour;
use super::svg::{text_width, Anchor, Stroke, Svg, TextStyle};

/// Tick label size (px).
pub(crate) const TICK_SIZE: f64 = 12.0;
/// Axis title size (px).
pub(crate) const LABEL_SIZE: f64 = 14.0;
/// Panel title size (px).
pub(crate) const PANEL_TITLE_SIZE: f64 = 15.0;
/// Figure title size (px).
pub(crate) const TITLE_SIZE: f64 = 20.0;
/// Legend text size (px).
pub(crate) const LEGEND_SIZE: f64 = 13.0;
/// Angle of the controller names under a categorical axis (degrees).
pub(crate) const NAME_ANGLE: f64 = -35.0;

/// The figure title, centred at the top.
pub(crate) fn figure_title(svg: &mut Svg, width: f64, title: &str) {
    svg.text(
        width / 2.0,
        34.0,
        title,
        TextStyle::new(TITLE_SIZE).anchor(Anchor::Middle),
    );
}

/// Vertical extent (px) of the longest of `names` written at [`NAME_ANGLE`].
pub(crate) fn rotated_names_height<'a>(names: impl IntoIterator<Item = &'a str>) -> f64 {
    let widest = names
        .into_iter()
        .map(|n| text_width(n, TICK_SIZE))
        .fold(0.0, f64::max);
    let (sin, cos) = NAME_ANGLE.to_radians().abs().sin_cos();
    widest * sin + TICK_SIZE * cos
}

/// A controller name under a categorical axis, ending at (`cx`, `y`) and written at
/// [`NAME_ANGLE`].
pub(crate) fn rotated_name(svg: &mut Svg, cx: f64, y: f64, name: &str) {
    svg.text(
        cx + 4.0,
        y,
        name,
        TextStyle::new(TICK_SIZE)
            .anchor(Anchor::End)
            .rotate(NAME_ANGLE)
            .colour(Colour::AXIS),
    );
}

/// How data values map onto an axis.
/// The most major ticks a linear axis draws; `nice_step` gives about the target asked for, so
/// only an axis whose range overflowed comes near it.
const MAX_TICKS: i64 = 1000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ScaleKind {
    /// Linear.
    Linear,
    /// Base-10 logarithmic (the domain must be positive).
    Log10,
}

/// A data interval and its scale.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Axis {
    /// Lower end.
    pub min: f64,
    /// Upper end.
    pub max: f64,
    /// Scale.
    pub kind: ScaleKind,
}

/// A step of 1, 2, 2.5 or 5 times a power of ten near `range / target`.
pub(crate) fn nice_step(range: f64, target: usize) -> f64 {
    let raw = (range / target.max(1) as f64).abs();
    if !raw.is_finite() || raw == 0.0 {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nf = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 2.5 {
        2.5
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nf * mag
}

/// Decimals needed to print multiples of `step`.
fn decimals(step: f64) -> usize {
    let mut d = 0usize;
    let mut s = step.abs();
    while d < 6 && (s - s.round()).abs() > 1e-6 * s.max(1.0) {
        s *= 10.0;
        d += 1;
    }
    d
}

fn format_tick(v: f64, decimals: usize) -> String {
    // Avoid "-0.0" from rounding noise.
    let v = if v.abs() < 0.5 * 10f64.powi(-(decimals as i32)) {
        0.0
    } else {
        v
    };
    format!("{v:.decimals$}").replace('-', "\u{2212}")
}

impl Axis {
    /// A linear axis over `[lo, hi]` widened to whole tick steps (about `target` ticks).
    /// A degenerate or non-finite interval is widened around its value.
    pub fn nice(lo: f64, hi: f64, target: usize) -> Self {
        let (mut lo, mut hi) = if lo.is_finite() && hi.is_finite() {
            (lo.min(hi), lo.max(hi))
        } else {
            (0.0, 1.0)
        };
        if hi - lo < 1e-12 {
            let pad = if lo.abs() > 1e-12 { lo.abs() * 0.1 } else { 1.0 };
            lo -= pad;
            hi += pad;
        }
        let step = nice_step(hi - lo, target);
        Self {
            min: (lo / step).floor() * step,
            max: (hi / step).ceil() * step,
            kind: ScaleKind::Linear,
        }
    }

    /// A linear axis over exactly `[min, max]`.
    pub fn fixed(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            kind: ScaleKind::Linear,
        }
    }

    /// A logarithmic axis over whole decades covering `[lo, hi]` (both positive).
    pub fn log_decades(lo: f64, hi: f64) -> Self {
        let lo = if lo.is_finite() && lo > 0.0 { lo } else { 1e-3 };
        let hi = if hi.is_finite() && hi > lo { hi } else { lo * 10.0 };
        Self {
            min: 10f64.powf(lo.log10().floor()),
            max: 10f64.powf(hi.log10().ceil()),
            kind: ScaleKind::Log10,
        }
    }

    /// Position of `v` along the axis, 0 at `min` and 1 at `max`.
    pub fn frac(&self, v: f64) -> f64 {
        match self.kind {
            ScaleKind::Linear => (v - self.min) / (self.max - self.min),
            ScaleKind::Log10 => {
                let v = v.max(self.min * 1e-3);
                (v.log10() - self.min.log10()) / (self.max.log10() - self.min.log10())
            }
        }
    }

    /// Major ticks with their labels (about `target` of them on a linear axis; every
    /// decade on a log axis). A linear axis whose range is not finite (values near the
    /// largest float span more than it) has none, rather than one per unit step.
    pub fn ticks(&self, target: usize) -> Vec<(f64, String)> {
        match self.kind {
            ScaleKind::Linear => {
                let step = nice_step(self.max - self.min, target);
                let d = decimals(step);
                let first = (self.min / step - 1e-9).ceil() as i64;
                let last = (self.max / step + 1e-9).floor() as i64;
                let count = last.checked_sub(first).unwrap_or(i64::MAX);
                if !(self.max - self.min).is_finite() || count > MAX_TICKS {
                    return Vec::new();
                }
                (first..=last)
                    .map(|k| {
                        let v = k as f64 * step;
                        (v, format_tick(v, d))
                    })
                    .collect()
            }
            ScaleKind::Log10 => {
                let a = self.min.log10().round() as i32;
                let b = self.max.log10().round() as i32;
                (a..=b)
                    .map(|k| {
                        let v = 10f64.powi(k);
                        (v, format_tick(v, usize::try_from(-k).unwrap_or(0)))
                    })
                    .collect()
            }
        }
    }

    /// Minor ticks of a log axis (2…9 times each decade); none on a linear axis.
    pub fn minor_ticks(&self) -> Vec<f64> {
        if self.kind != ScaleKind::Log10 {
            return Vec::new();
        }
        let a = self.min.log10().round() as i32;
        let b = self.max.log10().round() as i32;
        (a..b)
            .flat_map(|k| (2..10).map(move |m| f64::from(m) * 10f64.powi(k)))
            .collect()
    }
}

/// A plot area on the canvas and the axes it shows.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    /// Left edge (px).
    pub x0: f64,
    /// Top edge (px).
    pub y0: f64,
    /// Width (px).
    pub w: f64,
    /// Height (px).
    pub h: f64,
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
}

/// Which parts of a frame's decoration to draw.
#[derive(Debug, Clone, Default)]
pub(crate) struct Decor<'a> {
    /// Title of the horizontal axis.
    pub x_label: Option<&'a str>,
    /// Title of the vertical axis.
    pub y_label: Option<&'a str>,
    /// Explicit horizontal ticks (value, label) instead of automatic ones.
    pub x_ticks: Option<Vec<(f64, String)>>,
    /// No labels on the horizontal ticks.
    pub no_x_tick_labels: bool,
    /// No vertical grid lines.
    pub no_x_grid: bool,
    /// No vertical ticks, labels or horizontal grid lines (a categorical vertical axis).
    pub no_y_ticks: bool,
    /// Panel title, left-aligned above the frame.
    pub title: Option<&'a str>,
    /// Colour of a small square drawn before the title.
    pub title_swatch: Option<Colour>,
}

impl Frame {
    /// Pixel x of a data value.
    pub fn px(&self, v: f64) -> f64 {
        self.x0 + self.x.frac(v) * self.w
    }

    /// Pixel y of a data value.
    pub fn py(&self, v: f64) -> f64 {
        self.y0 + self.h - self.y.frac(v) * self.h
    }

    /// Pixel position of a data point.
    pub fn pt(&self, x: f64, y: f64) -> (f64, f64) {
        (self.px(x), self.py(y))
    }

    /// Right edge (px).
    pub fn right(&self) -> f64 {
        self.x0 + self.w
    }

    /// Bottom edge (px).
    pub fn bottom(&self) -> f64 {
        self.y0 + self.h
    }

    /// Number of automatic ticks that fit along the horizontal axis.
    fn x_target(&self) -> usize {
        ((self.w / 90.0).round() as usize).clamp(2, 10)
    }

    /// Number of automatic ticks that fit along the vertical axis.
    fn y_target(&self) -> usize {
        ((self.h / 55.0).round() as usize).clamp(2, 8)
    }

    /// The vertical ticks this frame draws.
    pub fn y_ticks(&self) -> Vec<(f64, String)> {
        self.y.ticks(self.y_target())
    }

    /// Width of the widest vertical tick label (px).
    pub fn y_tick_width(&self) -> f64 {
        self.y_ticks()
            .iter()
            .map(|(_, l)| text_width(l, TICK_SIZE))
            .fold(0.0, f64::max)
    }

    /// Draws the background grid (call before the data).
    pub fn grid(&self, svg: &mut Svg, decor: &Decor<'_>) {
        let grid = Stroke::solid(Colour::GRID, 1.0);
        let minor = Stroke::solid(Colour::GRID, 0.6).opacity(0.6);
        for v in self.y.minor_ticks() {
            if v > self.y.min && v < self.y.max {
                let y = self.py(v);
                svg.line(self.x0, y, self.right(), y, minor);
            }
        }
        for (v, _) in self.y_ticks().into_iter().filter(|_| !decor.no_y_ticks) {
            let y = self.py(v);
            svg.line(self.x0, y, self.right(), y, grid);
        }
        if !decor.no_x_grid {
            for (v, _) in self.x_ticks(decor) {
                let x = self.px(v);
                svg.line(x, self.y0, x, self.bottom(), grid);
            }
        }
    }

    fn x_ticks(&self, decor: &Decor<'_>) -> Vec<(f64, String)> {
        decor
            .x_ticks
            .clone()
            .unwrap_or_else(|| self.x.ticks(self.x_target()))
    }

    /// Draws the frame, ticks, tick labels, axis titles and panel title (call after the data).
    pub fn axes(&self, svg: &mut Svg, decor: &Decor<'_>) {
        let axis = Stroke::solid(Colour::AXIS, 1.0);
        svg.rect(self.x0, self.y0, self.w, self.h, None, Some(axis));
        let tick_style = TextStyle::new(TICK_SIZE).colour(Colour::AXIS);
        for (v, label) in self.x_ticks(decor) {
            let x = self.px(v);
            svg.line(x, self.bottom(), x, self.bottom() + 5.0, axis);
            if !decor.no_x_tick_labels {
                svg.text(x, self.bottom() + 19.0, &label, tick_style.anchor(Anchor::Middle));
            }
        }
        for (v, label) in self.y_ticks().into_iter().filter(|_| !decor.no_y_ticks) {
            let y = self.py(v);
            svg.line(self.x0 - 5.0, y, self.x0, y, axis);
            svg.text(
                self.x0 - 8.0,
                y + TICK_SIZE * 0.35,
                &label,
                tick_style.anchor(Anchor::End),
            );
        }
        if let Some(l) = decor.x_label {
            let dy = if decor.no_x_tick_labels { 20.0 } else { 40.0 };
            svg.text(
                self.x0 + self.w / 2.0,
                self.bottom() + dy,
                l,
                TextStyle::new(LABEL_SIZE).anchor(Anchor::Middle),
            );
        }
        if let Some(l) = decor.y_label {
            let x = self.x0 - self.y_tick_width() - 18.0;
            let y = self.y0 + self.h / 2.0;
            svg.text(
                x,
                y,
                l,
                TextStyle::new(LABEL_SIZE).anchor(Anchor::Middle).rotate(-90.0),
            );
        }
        if let Some(t) = decor.title {
            let mut x = self.x0;
            if let Some(c) = decor.title_swatch {
                svg.rect(x, self.y0 - 19.0, 12.0, 12.0, Some((c, 1.0)), None);
                x += 18.0;
            }
            svg.text(x, self.y0 - 8.0, t, TextStyle::new(PANEL_TITLE_SIZE));
        }
    }

    /// Draws the dashed reference line (the paper's figure) across the frame at data value
    /// `v`; returns its pixel y for the caller's label.
    pub fn reference_line(&self, svg: &mut Svg, v: f64) -> f64 {
        let y = self.py(v);
        svg.line(
            self.x0,
            y,
            self.right(),
            y,
            Stroke::solid(Colour::VERMILLION, 1.6).dashed("7,4"),
        );
        y
    }

    /// Writes `message` in the middle of an empty frame.
    pub fn no_data(&self, svg: &mut Svg, message: &str) {
        svg.text(
            self.x0 + self.w / 2.0,
            self.y0 + self.h / 2.0,
            message,
            TextStyle::new(LABEL_SIZE)
                .anchor(Anchor::Middle)
                .colour(Colour::MUTED),
        );
    }

    /// Starts a group clipped to this frame.
    pub fn clip(&self, svg: &mut Svg) {
        svg.begin_clip(self.x0, self.y0, self.w, self.h);
    }
}

/// What a legend entry shows before its label.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Swatch {
    /// A short line in this stroke.
    Line(Stroke),
    /// A filled square.
    Fill(Colour),
    /// A box of a box plot (fill, outline).
    Box(Colour),
}

/// A legend: entries stacked vertically, or flowed into rows.
pub(crate) struct Legend {
    /// (swatch, label) pairs.
    pub entries: Vec<(Swatch, String)>,
}

const SWATCH_W: f64 = 28.0;
const ROW_H: f64 = 20.0;
const PAD: f64 = 8.0;

impl Legend {
    fn entry_width(label: &str) -> f64 {
        SWATCH_W + 8.0 + text_width(label, LEGEND_SIZE)
    }

    /// Size (px) of the vertical layout.
    pub fn column_size(&self) -> (f64, f64) {
        let w = self
            .entries
            .iter()
            .map(|(_, l)| Self::entry_width(l))
            .fold(0.0, f64::max);
        (w + 2.0 * PAD, self.entries.len() as f64 * ROW_H + 2.0 * PAD - 4.0)
    }

    fn swatch(svg: &mut Svg, x: f64, y: f64, s: Swatch) {
        match s {
            Swatch::Line(st) => svg.line(x, y, x + SWATCH_W, y, st),
            Swatch::Fill(c) => svg.rect(x + 6.0, y - 6.0, SWATCH_W - 12.0, 12.0, Some((c, 1.0)), None),
            Swatch::Box(c) => {
                svg.rect(
                    x + 6.0,
                    y - 6.0,
                    SWATCH_W - 12.0,
                    12.0,
                    Some((c, 0.35)),
                    Some(Stroke::solid(c, 1.5)),
                );
            }
        }
    }

    /// Draws the entries in a column with its top-left corner at (x, y), framed.
    pub fn draw_column(&self, svg: &mut Svg, x: f64, y: f64) {
        let (w, h) = self.column_size();
        svg.rect(
            x,
            y,
            w,
            h,
            Some((Colour::WHITE, 0.9)),
            Some(Stroke::solid(Colour::GRID, 1.0)),
        );
        for (i, (s, l)) in self.entries.iter().enumerate() {
            let cy = y + PAD + 8.0 + i as f64 * ROW_H;
            Self::swatch(svg, x + PAD, cy, *s);
            svg.text(
                x + PAD + SWATCH_W + 8.0,
                cy + LEGEND_SIZE * 0.35,
                l,
                TextStyle::new(LEGEND_SIZE),
            );
        }
    }

    /// Draws the entries side by side on one row centred on `cx`, baseline row at `y`
    /// (unframed). Returns the row's width.
    pub fn draw_row(&self, svg: &mut Svg, cx: f64, y: f64) -> f64 {
        let gap = 24.0;
        let total: f64 = self
            .entries
            .iter()
            .map(|(_, l)| Self::entry_width(l))
            .sum::<f64>()
            + gap * (self.entries.len().max(1) - 1) as f64;
        let mut x = cx - total / 2.0;
        for (s, l) in &self.entries {
            Self::swatch(svg, x, y, *s);
            svg.text(
                x + SWATCH_W + 8.0,
                y + LEGEND_SIZE * 0.35,
                l,
                TextStyle::new(LEGEND_SIZE),
            );
            x += Self::entry_width(l) + gap;
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_axis_whose_range_overflows_has_no_ticks() {
        // Positions near ±f64::MAX (an edited shard): the range is infinite, the tick step
        // fell back to 1, and the ticks were every integer of i64 (a capacity overflow).
        let axis = Axis::nice(-8.7e307, 8.7e307, 5);
        assert!(axis.ticks(5).is_empty());
        assert!(Axis::fixed(-f64::MAX, f64::MAX).ticks(5).is_empty());
        assert!(!Axis::nice(-1e300, 1e300, 5).ticks(5).is_empty());
    }

    #[test]
    fn nice_axes_cover_the_data() {
        let a = Axis::nice(0.3, 9.7, 5);
        assert_eq!((a.min, a.max), (0.0, 10.0));
        let t = a.ticks(5);
        assert_eq!(t.first().unwrap().1, "0");
        assert_eq!(t.last().unwrap().1, "10");
        let b = Axis::nice(2.0, 2.0, 5);
        assert!(b.min < 2.0 && b.max > 2.0);
    }

    #[test]
    fn tick_labels_have_the_needed_decimals() {
        let a = Axis::fixed(0.0, 1.0);
        let labels: Vec<String> = a.ticks(5).into_iter().map(|(_, l)| l).collect();
        assert_eq!(labels, ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        let n = Axis::fixed(-10.0, 10.0);
        assert!(n.ticks(4).iter().any(|(_, l)| l == "−10"));
    }

    #[test]
    fn log_axes_use_decades() {
        let a = Axis::log_decades(0.02, 300.0);
        assert_eq!((a.min, a.max), (0.01, 1000.0));
        let labels: Vec<String> = a.ticks(5).into_iter().map(|(_, l)| l).collect();
        assert_eq!(labels, ["0.01", "0.1", "1", "10", "100", "1000"]);
        assert!((a.frac(1.0) - 0.4).abs() < 1e-12);
        assert_eq!(a.minor_ticks().len(), 5 * 8);
    }
}
