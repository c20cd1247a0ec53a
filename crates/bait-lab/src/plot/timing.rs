//! Figure `timing`: the distribution of the wall time of one control step (filter update plus
//! the controller's decision) per controller, on a log scale, against the paper's budget.

use super::axes::{
    figure_title, rotated_name, rotated_names_height, Axis, Decor, Frame, Legend, Swatch, LABEL_SIZE,
};
use super::palette::{controller_colour, Colour};
use super::svg::{Anchor, Stroke, Svg, TextStyle};
use super::FigureOptions;
use crate::experiment::ControllerRun;

/// Figure title (also the SVG's `<title>`).
pub(crate) const TITLE: &str = "Time per control step";

/// The quantiles a box shows (nearest rank, as in `summary.json`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct BoxStats {
    p1: f64,
    q1: f64,
    median: f64,
    q3: f64,
    p99: f64,
    max: f64,
}

impl BoxStats {
    fn of(mut v: Vec<f64>) -> Option<Self> {
        v.retain(|x| x.is_finite());
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Self {
            p1: at(0.01),
            q1: at(0.25),
            median: at(0.5),
            q3: at(0.75),
            p99: at(0.99),
            max: v[v.len() - 1],
        })
    }
}

/// Three significant digits.
fn ms(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else if v >= 1.0 {
        format!("{v:.2}")
    } else {
        let d = (-v.log10().floor()) as usize + 2;
        format!("{v:.d$}", d = d.min(6))
    }
}

/// Draws the figure.
pub(crate) fn draw(runs: &[ControllerRun], opts: &FigureOptions) -> String {
    let stats: Vec<Option<BoxStats>> = runs
        .iter()
        .map(|r| BoxStats::of(r.timing().map(|t| t.filter_ms + t.plan_ms).collect()))
        .collect();
    let reference = opts.reference_step_ms;
    let positive_min = stats
        .iter()
        .flatten()
        .map(|s| s.p1)
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let lo = if positive_min.is_finite() {
        positive_min.min(reference)
    } else {
        reference / 100.0
    };
    let hi = stats
        .iter()
        .flatten()
        .map(|s| s.max)
        .fold(reference * 1.5, f64::max);
    let y = Axis::log_decades(lo * 0.9, hi);
    let n = runs.len();
    let top = 80.0;
    let plot_h = 400.0;
    let mut f = Frame {
        x0: 0.0,
        y0: top,
        w: (n as f64 * 105.0).max(360.0),
        h: plot_h,
        x: Axis::fixed(0.0, n as f64),
        y,
    };
    f.x0 = 28.0 + LABEL_SIZE + f.y_tick_width();
    let legend = Legend {
        entries: vec![
            (Swatch::Box(Colour::MUTED), "25–75 %".into()),
            (Swatch::Line(Stroke::solid(Colour::TEXT, 2.4)), "median".into()),
            (
                Swatch::Line(Stroke::solid(Colour::TEXT, 1.2)),
                "whiskers: 1–99 %".into(),
            ),
            (
                Swatch::Line(Stroke::solid(Colour::VERMILLION, 1.6).dashed("7,4")),
                format!("{} ms (paper)", ms(reference)),
            ),
        ],
    };
    let (lw, _) = legend.column_size();
    let bottom = 14.0 + rotated_names_height(runs.iter().map(|r| r.name())) + 20.0;
    let width = f.right() + 24.0 + lw + 20.0;
    let height = top + plot_h + bottom;
    let mut svg = Svg::new(width, height);
    figure_title(&mut svg, width, TITLE);
    svg.text(
        width / 2.0,
        56.0,
        "Wall time of the filter update plus the controller's decision; × marks the maximum.",
        TextStyle::new(12.0).anchor(Anchor::Middle).colour(Colour::MUTED),
    );
    let decor = Decor {
        y_label: Some("Step time (ms, log scale)"),
        x_ticks: Some(Vec::new()),
        no_x_grid: true,
        ..Decor::default()
    };
    f.grid(&mut svg, &decor);
    let yr = f.reference_line(&mut svg, reference);
    // Label the reference line over the slot whose box lies farthest from it.
    let distance = |s: &Option<BoxStats>| {
        s.map_or(f64::INFINITY, |s| {
            let (a, b) = (y.frac(s.p1), y.frac(s.max) + 0.08);
            let r = y.frac(reference);
            if r < a {
                a - r
            } else if r > b {
                r - b
            } else {
                0.0
            }
        })
    };
    let best = (0..n)
        .max_by(|&a, &b| {
            distance(&stats[a])
                .total_cmp(&distance(&stats[b]))
                .then(b.cmp(&a))
        })
        .unwrap_or(0);
    svg.text(
        f.px(best as f64 + 0.5),
        yr - 6.0,
        &format!("{} ms", ms(reference)),
        TextStyle::new(12.0)
            .anchor(Anchor::Middle)
            .colour(Colour::VERMILLION)
            .halo(),
    );
    let slot = f.w / n.max(1) as f64;
    for (i, (run, s)) in runs.iter().zip(&stats).enumerate() {
        let name = run.name();
        let c = controller_colour(name);
        let cx = f.px(i as f64 + 0.5);
        rotated_name(&mut svg, cx, f.bottom() + 14.0, name);
        let Some(s) = s else {
            svg.text(
                cx,
                f.bottom() - 12.0,
                "no data",
                TextStyle::new(11.0).anchor(Anchor::Middle).colour(Colour::MUTED),
            );
            continue;
        };
        let bw = slot * 0.5;
        let p = |v: f64| f.py(v.max(y.min));
        let whisker = Stroke::solid(Colour::TEXT, 1.2);
        svg.line(cx, p(s.p99), cx, p(s.q3), whisker);
        svg.line(cx, p(s.q1), cx, p(s.p1), whisker);
        svg.line(cx - bw / 4.0, p(s.p99), cx + bw / 4.0, p(s.p99), whisker);
        svg.line(cx - bw / 4.0, p(s.p1), cx + bw / 4.0, p(s.p1), whisker);
        let (ya, yb) = (p(s.q3), p(s.q1));
        svg.rect(
            cx - bw / 2.0,
            ya,
            bw,
            (yb - ya).max(1.0),
            Some((c, 0.35)),
            Some(Stroke::solid(c, 1.6)),
        );
        svg.line(
            cx - bw / 2.0,
            p(s.median),
            cx + bw / 2.0,
            p(s.median),
            Stroke::solid(Colour::TEXT, 2.4),
        );
        let (mx, my) = (cx, p(s.max));
        let cross = Stroke::solid(Colour::TEXT, 1.2);
        svg.line(mx - 4.0, my - 4.0, mx + 4.0, my + 4.0, cross);
        svg.line(mx - 4.0, my + 4.0, mx + 4.0, my - 4.0, cross);
        let label_y = (my.min(p(s.p99)) - 10.0).max(f.y0 + 26.0);
        let small = TextStyle::new(10.5)
            .anchor(Anchor::Middle)
            .colour(Colour::AXIS)
            .halo();
        svg.text(cx, label_y - 13.0, &format!("median {}", ms(s.median)), small);
        svg.text(cx, label_y, &format!("p99 {}", ms(s.p99)), small);
    }
    f.axes(&mut svg, &decor);
    legend.draw_column(&mut svg, f.right() + 24.0, top);
    svg.finish(TITLE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_stats_use_nearest_rank() {
        let s = BoxStats::of((1..=100).map(f64::from).collect()).unwrap();
        assert_eq!(
            (s.p1, s.q1, s.median, s.q3, s.p99, s.max),
            (1.0, 25.0, 50.0, 75.0, 99.0, 100.0)
        );
        assert!(BoxStats::of(Vec::new()).is_none());
    }

    #[test]
    fn millisecond_labels() {
        assert_eq!(ms(110.0), "110");
        assert_eq!(ms(12.345), "12.3");
        assert_eq!(ms(0.01234), "0.0123");
    }
}
