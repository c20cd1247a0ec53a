//! Figure `lane_progress`: total human lane progress per trial (bars, mean ± SE) and mean
//! progress per episode (one line per controller, ±SE band). A controller or condition with
//! no trial or participant to total over has no bar but a "no data" mark, never a bar at 0,
//! and no line, which its legend entry says ("no data").

use super::axes::{
    figure_title, rotated_name, rotated_names_height, Axis, Decor, Frame, Legend, Swatch, LABEL_SIZE,
};
use super::palette::{controller_colour, Colour};
use super::svg::{Anchor, Stroke, Svg, TextStyle};
use crate::experiment::ControllerRun;
use crate::summary::{summarise_controller, MeanSe, Summary};

/// Figure title (also the SVG's `<title>`).
pub(crate) const TITLE: &str = "Human lane progress";

/// Mean and standard error over trials of each episode index's lane progress.
fn per_episode_se(run: &ControllerRun, n: usize) -> Vec<f64> {
    (0..n)
        .map(|e| {
            let v: Vec<f64> = run
                .trials
                .iter()
                .filter_map(|t| t.episodes.iter().find(|r| r.episode == e))
                .map(|r| r.lane_progress)
                .collect();
            if v.len() < 2 {
                return 0.0;
            }
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
            (var / v.len() as f64).sqrt()
        })
        .collect()
}

/// Episode-axis ticks: 1 and the multiples of 5 (every episode when there are few).
pub(crate) fn episode_ticks(n: usize) -> Vec<(f64, String)> {
    let every = if n <= 10 { 1 } else { 5 };
    let mut t: Vec<usize> = (1..=n).filter(|e| *e == 1 || e % every == 0).collect();
    t.dedup();
    t.into_iter().map(|e| (e as f64, e.to_string())).collect()
}

/// One bar and one line of the figure: a controller or a study condition.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ProgressSeries {
    /// Controller or condition name (also picks the colour).
    pub name: String,
    /// Total lane progress per trial or participant: mean and SE; None when there is no
    /// trial or participant to total over.
    pub total: Option<MeanSe>,
    /// Mean progress of each episode index.
    pub per_episode: Vec<f64>,
    /// Its standard error (0 where fewer than two values).
    pub per_episode_se: Vec<f64>,
}

/// What stands in for the bar of a series with no total.
const NO_DATA: &str = "no data";

/// One total's bar at `cx` (of `n` in the frame) from the zero line at `zero`, with its SE
/// whiskers and its mean written above (below, when negative).
fn draw_bar(svg: &mut Svg, f: &Frame, cx: f64, zero: f64, t: MeanSe, c: Colour, n: usize) {
    let bw = f.w / n.max(1) as f64 * 0.62;
    let y = f.py(t.mean);
    svg.rect(
        cx - bw / 2.0,
        y,
        bw,
        zero - y,
        Some((c, 0.85)),
        Some(Stroke::solid(c, 1.0)),
    );
    let (ya, yb) = (f.py(t.mean + t.se), f.py(t.mean - t.se));
    let err = Stroke::solid(Colour::TEXT, 1.4);
    svg.line(cx, ya, cx, yb, err);
    svg.line(cx - 7.0, ya, cx + 7.0, ya, err);
    svg.line(cx - 7.0, yb, cx + 7.0, yb, err);
    let label = format!("{:.1}", t.mean);
    let ly = if t.mean >= 0.0 {
        ya.min(zero) - 6.0
    } else {
        yb.max(zero) + 14.0
    };
    svg.text(
        cx,
        ly,
        &label,
        TextStyle::new(11.0).anchor(Anchor::Middle).colour(Colour::AXIS),
    );
}

/// Draws the figure of an experiment's controllers.
pub(crate) fn draw(runs: &[ControllerRun], summary: &Summary) -> String {
    let rows: Vec<ProgressSeries> = runs
        .iter()
        .map(|r| {
            let name = r.name().to_string();
            let s = summary
                .controllers
                .get(&name)
                .cloned()
                .unwrap_or_else(|| summarise_controller(r));
            ProgressSeries {
                per_episode_se: per_episode_se(r, s.lane_progress_per_episode.len()),
                name,
                total: (s.trials > 0).then_some(s.lane_progress_total),
                per_episode: s.lane_progress_per_episode,
            }
        })
        .collect();
    draw_series(&rows, "trial")
}

/// Draws the figure for any series; `unit` names what a total is taken over ("trial",
/// "participant").
pub(crate) fn draw_series(rows: &[ProgressSeries], unit: &str) -> String {
    let n = rows.len();
    let n_eps = rows.iter().map(|s| s.per_episode.len()).max().unwrap_or(0);

    // Left: bars.
    let (lo, hi) = rows
        .iter()
        .filter_map(|s| s.total)
        .fold((0.0f64, 0.0f64), |(lo, hi), t| {
            (lo.min(t.mean - t.se), hi.max(t.mean + t.se))
        });
    let top = 80.0;
    let plot_h = 360.0;
    let pad = |v: f64| {
        if v == 0.0 {
            0.0
        } else {
            v + 0.08 * (hi - lo).max(1e-9) * v.signum()
        }
    };
    let mut left = Frame {
        x0: 0.0,
        y0: top,
        w: (n as f64 * 64.0).clamp(260.0, 520.0),
        h: plot_h,
        x: Axis::fixed(0.0, n as f64),
        y: Axis::nice(pad(lo), pad(hi), 6),
    };
    left.x0 = 28.0 + LABEL_SIZE + left.y_tick_width();
    let left_bottom = 14.0 + rotated_names_height(rows.iter().map(|s| s.name.as_ref())) + 16.0;

    // Right: lines.
    let (llo, lhi) = rows
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
            s.per_episode
                .iter()
                .zip(s.per_episode_se.iter().chain(std::iter::repeat(&0.0)))
                .fold((lo, hi), |(lo, hi), (m, e)| (lo.min(m - e), hi.max(m + e)))
        });
    let mut right = Frame {
        x0: 0.0,
        y0: top,
        w: 560.0,
        h: plot_h,
        x: Axis::fixed(0.5, n_eps.max(1) as f64 + 0.5),
        y: Axis::nice(llo - 0.04 * (lhi - llo), lhi + 0.04 * (lhi - llo), 6),
    };
    right.x0 = left.right() + 40.0 + LABEL_SIZE + right.y_tick_width() + 18.0;
    let legend = Legend {
        entries: rows
            .iter()
            .map(|s| {
                // A series without values draws no line: the legend says so.
                let label = if s.per_episode.is_empty() {
                    format!("{} ({NO_DATA})", s.name)
                } else {
                    s.name.clone()
                };
                (Swatch::Fill(controller_colour(&s.name)), label)
            })
            .collect(),
    };
    let (lw, _) = legend.column_size();
    let width = right.right() + 24.0 + lw + 20.0;
    let height = top + plot_h + left_bottom.max(56.0) + 16.0;
    let mut svg = Svg::new(width, height);
    figure_title(&mut svg, width, TITLE);

    // Bars with SE whiskers.
    let y_label = format!("Total lane progress per {unit} (mean ± SE)");
    let panel_title = format!("Per {unit}");
    let left_decor = Decor {
        y_label: Some(&y_label),
        x_ticks: Some(Vec::new()),
        no_x_grid: true,
        title: Some(&panel_title),
        ..Decor::default()
    };
    left.grid(&mut svg, &left_decor);
    let zero = left.py(0.0);
    for (i, s) in rows.iter().enumerate() {
        let name = &s.name;
        let cx = left.px(i as f64 + 0.5);
        match s.total {
            Some(t) => draw_bar(&mut svg, &left, cx, zero, t, controller_colour(name), n),
            None => svg.text(
                cx,
                zero - 6.0,
                NO_DATA,
                TextStyle::new(11.0).anchor(Anchor::Middle).colour(Colour::MUTED),
            ),
        }
        rotated_name(&mut svg, cx, left.bottom() + 14.0, name);
    }
    svg.line(
        left.x0,
        zero,
        left.right(),
        zero,
        Stroke::solid(Colour::AXIS, 1.0),
    );
    left.axes(&mut svg, &left_decor);

    // Per-episode lines with SE bands.
    let right_decor = Decor {
        x_label: Some("Episode"),
        y_label: Some("Lane progress per episode (mean ± SE)"),
        x_ticks: Some(episode_ticks(n_eps)),
        title: Some("Per episode"),
        ..Decor::default()
    };
    right.grid(&mut svg, &right_decor);
    right.clip(&mut svg);
    for s in rows {
        let (name, m, se) = (&s.name, &s.per_episode, &s.per_episode_se);
        if se.iter().any(|e| *e > 0.0) {
            let mut band: Vec<(f64, f64)> = m
                .iter()
                .zip(se)
                .enumerate()
                .map(|(e, (m, s))| right.pt(e as f64 + 1.0, m + s))
                .collect();
            band.extend(
                m.iter()
                    .zip(se)
                    .enumerate()
                    .rev()
                    .map(|(e, (m, s))| right.pt(e as f64 + 1.0, m - s)),
            );
            svg.polygon(&band, controller_colour(name), 0.15);
        }
    }
    for s in rows {
        let c = controller_colour(&s.name);
        let pts: Vec<(f64, f64)> = s
            .per_episode
            .iter()
            .enumerate()
            .map(|(e, v)| right.pt(e as f64 + 1.0, *v))
            .collect();
        svg.polyline(&pts, Stroke::solid(c, 2.2));
        for (x, y) in pts {
            svg.circle(x, y, 3.0, c, Some(Stroke::solid(Colour::WHITE, 0.8)));
        }
    }
    svg.end_group();
    right.axes(&mut svg, &right_decor);
    legend.draw_column(&mut svg, right.right() + 24.0, top);
    svg.finish(TITLE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_series_without_values_is_marked_in_the_legend_and_draws_no_line() {
        let with = ProgressSeries {
            name: "bait-trust".into(),
            total: Some(MeanSe { mean: 200.0, se: 5.0 }),
            per_episode: vec![100.0, 100.0],
            per_episode_se: vec![2.0, 3.0],
        };
        let without = ProgressSeries {
            name: "bait-infl".into(),
            total: None,
            per_episode: Vec::new(),
            per_episode_se: Vec::new(),
        };
        let svg = draw_series(&[with, without], "participant");
        assert!(svg.contains("bait-infl (no data)"), "{svg}");
        assert!(!svg.contains("bait-trust (no data)"));
        // Two per-episode points of the one series with values, none of the other.
        assert_eq!(svg.matches("<polyline").count(), 1, "{svg}");
    }
}
