//! Figure `likert`: the distribution of each Likert item per condition as diverging stacked
//! bars. Each bar is 100 % of the participants analysed; the neutral point is split across
//! zero, disagreement extends left (vermillion), agreement right (blue). Discomfort is drawn
//! reverse-coded, as it is analysed, so right is the favourable side for every item.

use super::axes::{figure_title, Axis, Decor, Frame, Legend, Swatch};
use super::palette::{controller_colour, Colour};
use super::svg::{text_width, Anchor, Stroke, Svg, TextStyle};

/// Figure title (also the SVG's `<title>`).
pub(crate) const TITLE: &str = "Likert ratings";

/// One item: its title and, per condition, the count of each scale point (1 first).
pub(crate) struct LikertPanel<'a> {
    /// Item title.
    pub title: &'a str,
    /// (condition, counts of points 1…K).
    pub bars: Vec<(&'a str, &'a [usize])>,
}

/// The colour of scale point `i` (0-based) of `k`: vermillion below the middle, grey at it,
/// blue above, darker toward the ends.
fn point_colour(i: usize, k: usize) -> Colour {
    let mid = (k as f64 - 1.0) / 2.0;
    let d = i as f64 - mid;
    if d.abs() < 0.25 {
        return Colour(0xc8, 0xc8, 0xc8);
    }
    let strength = (d.abs() / mid.max(1.0)).clamp(0.0, 1.0);
    let base = if d < 0.0 { Colour::VERMILLION } else { Colour::BLUE };
    base.lighten(0.65 * (1.0 - strength))
}

/// Draws the figure; `points` is the scale's number of points.
pub(crate) fn draw(panels: &[LikertPanel<'_>], points: usize) -> String {
    let width = 1000.0;
    let bar_h = 26.0;
    let name_w = panels
        .iter()
        .flat_map(|p| p.bars.iter().map(|(c, _)| text_width(c, 13.0)))
        .fold(0.0, f64::max);
    let x0 = 24.0 + name_w + 12.0;
    let plot_w = width - x0 - 40.0;
    let top = 120.0;
    let gap = 70.0;
    let heights: Vec<f64> = panels
        .iter()
        .map(|p| p.bars.len().max(1) as f64 * (bar_h + 10.0) + 10.0)
        .collect();
    let height = top + heights.iter().sum::<f64>() + gap * panels.len() as f64 + 20.0;
    let mut svg = Svg::new(width, height);
    figure_title(&mut svg, width, TITLE);
    let legend = Legend {
        entries: (0..points)
            .map(|i| (Swatch::Fill(point_colour(i, points)), (i + 1).to_string()))
            .collect(),
    };
    legend.draw_row(&mut svg, width / 2.0, 62.0);
    svg.text(
        width / 2.0,
        88.0,
        "Share of participants per rating; the middle point is split across 0 (discomfort reverse-coded).",
        TextStyle::new(12.0).anchor(Anchor::Middle).colour(Colour::MUTED),
    );
    let ticks: Vec<(f64, String)> = [-1.0, -0.5, 0.0, 0.5, 1.0]
        .iter()
        .map(|&v: &f64| (v, format!("{:.0} %", v.abs() * 100.0)))
        .collect();
    let mut y0 = top;
    for (panel, h) in panels.iter().zip(&heights) {
        let n = panel.bars.len().max(1);
        let f = Frame {
            x0,
            y0,
            w: plot_w,
            h: *h,
            x: Axis::fixed(-1.0, 1.0),
            y: Axis::fixed(0.0, n as f64),
        };
        let decor = Decor {
            x_ticks: Some(ticks.clone()),
            title: Some(panel.title),
            no_y_ticks: true,
            ..Decor::default()
        };
        f.grid(&mut svg, &decor);
        for (row, (condition, counts)) in panel.bars.iter().enumerate() {
            let total: usize = counts.iter().sum();
            let cy = f.py(n as f64 - row as f64 - 0.5);
            svg.text(
                x0 - 10.0,
                cy + 4.5,
                condition,
                TextStyle::new(13.0)
                    .anchor(Anchor::End)
                    .colour(controller_colour(condition)),
            );
            if total == 0 {
                continue;
            }
            let share: Vec<f64> = counts.iter().map(|&c| c as f64 / total as f64).collect();
            let k = share.len();
            let below: f64 =
                share[..k / 2].iter().sum::<f64>() + if k % 2 == 1 { share[k / 2] / 2.0 } else { 0.0 };
            let mut x = -below;
            for (i, s) in share.iter().enumerate() {
                if *s > 0.0 {
                    svg.rect(
                        f.px(x),
                        cy - bar_h / 2.0,
                        f.px(x + s) - f.px(x),
                        bar_h,
                        Some((point_colour(i, k), 1.0)),
                        Some(Stroke::solid(Colour::WHITE, 0.8)),
                    );
                }
                x += s;
            }
        }
        svg.line(
            f.px(0.0),
            f.y0,
            f.px(0.0),
            f.bottom(),
            Stroke::solid(Colour::AXIS, 1.2),
        );
        f.axes(&mut svg, &decor);
        y0 += h + gap;
    }
    svg.finish(TITLE)
}
