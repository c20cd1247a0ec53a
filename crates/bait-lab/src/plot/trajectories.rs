//! Figure `trajectories`: per controller, the robot's and the human's x–y paths in the early
//! episodes next to the late ones, on the road. The two windows are the run's, as
//! `report.md` names and compares them ([`crate::report::window`]): the first and the last
//! five of the run's episodes per trial (all of them when there are fewer).

use super::axes::{figure_title, Axis, Decor, Frame, Legend, Swatch, LABEL_SIZE};
use super::palette::{controller_colour, Colour};
use super::svg::{Anchor, Stroke, Svg, TextStyle};
use super::{FigureOptions, Road};
use crate::experiment::ControllerRun;
use crate::records::StepRecord;
use crate::report::{run_episodes, window, window_named};
use crate::summary::Summary;
use std::collections::BTreeMap;

/// Figure title (also the SVG's `<title>`).
pub(crate) const TITLE: &str = "Robot and human trajectories, early versus late episodes";

const ROBOT: Colour = Colour::VERMILLION;
const HUMAN: Colour = Colour::BLUE;
const HUMAN_DASH: &str = "9,5";
const THIN_DASH: &str = "4,3";
const EDGE: Stroke = Stroke {
    colour: Colour(0x55, 0x55, 0x55),
    width: 1.6,
    dash: None,
    opacity: 1.0,
};
const DIVIDER: Stroke = Stroke {
    colour: Colour(0x99, 0x99, 0x99),
    width: 1.3,
    dash: Some("12,9"),
    opacity: 1.0,
};
/// Steps between the time markers on the mean paths.
const MARK_EVERY: usize = 10;

/// One episode's positions, step by step: (robot, human).
type Path = Vec<((f64, f64), (f64, f64))>;

/// Every episode of a run as a path, keyed by (trial, episode).
fn episode_paths(run: &ControllerRun) -> BTreeMap<(usize, usize), Path> {
    let mut by: BTreeMap<(usize, usize), Vec<&StepRecord>> = BTreeMap::new();
    for s in run.steps() {
        by.entry((s.trial, s.episode)).or_default().push(s);
    }
    by.into_iter()
        .map(|(k, mut v)| {
            v.sort_by_key(|s| s.step);
            (
                k,
                v.iter()
                    .map(|s| ((s.robot_x, s.robot_y), (s.human_x, s.human_y)))
                    .collect(),
            )
        })
        .collect()
}

/// The mean path per step over `paths`, kept while at least half of them last that long.
fn mean_path(paths: &[&Path]) -> Path {
    let need = paths.len().div_ceil(2).max(1);
    let longest = paths.iter().map(|p| p.len()).max().unwrap_or(0);
    let mut out = Vec::with_capacity(longest);
    for k in 0..longest {
        let at: Vec<_> = paths.iter().filter_map(|p| p.get(k)).collect();
        if at.len() < need {
            break;
        }
        let n = at.len() as f64;
        let sum = at.iter().fold([0.0; 4], |a, ((rx, ry), (hx, hy))| {
            [a[0] + rx, a[1] + ry, a[2] + hx, a[3] + hy]
        });
        out.push(((sum[0] / n, sum[1] / n), (sum[2] / n, sum[3] / n)));
    }
    out
}

/// The road surface (drawn under the grid).
fn draw_road_surface(svg: &mut Svg, f: &Frame, road: &Road) {
    let (ya, yb) = (f.py(road.y_max), f.py(road.y_min));
    svg.begin_clip(f.x0, f.y0, f.w, f.h);
    svg.rect(
        f.x0,
        ya,
        f.w,
        yb - ya,
        Some((Colour(0xf0, 0xf0, 0xf0), 1.0)),
        None,
    );
    svg.end_group();
}

/// The road edges and the lane divider.
fn draw_road_lines(svg: &mut Svg, f: &Frame, road: &Road) {
    let (ya, yb) = (f.py(road.y_max), f.py(road.y_min));
    svg.line(f.x0, ya, f.right(), ya, EDGE);
    svg.line(f.x0, yb, f.right(), yb, EDGE);
    let yd = f.py(road.divider);
    svg.line(f.x0, yd, f.right(), yd, DIVIDER);
}

/// Draws the figure of `runs`, whose episodes per trial `summary` gives.
pub(crate) fn draw(runs: &[ControllerRun], summary: &Summary, opts: &FigureOptions) -> String {
    let road = opts.road;
    let episodes = run_episodes(summary);
    let windows = [false, true].map(|late| (window(episodes, late), window_named(episodes, late)));
    let all: Vec<BTreeMap<(usize, usize), Path>> = runs.iter().map(episode_paths).collect();

    // Shared axes over every controller, so panels compare directly.
    let (mut xlo, mut xhi, mut ylo, mut yhi) = (f64::INFINITY, f64::NEG_INFINITY, road.y_min, road.y_max);
    for p in all.iter().flat_map(|m| m.values()).flatten() {
        for (x, y) in [p.0, p.1] {
            if x.is_finite() && y.is_finite() {
                xlo = xlo.min(x);
                xhi = xhi.max(x);
                ylo = ylo.min(y);
                yhi = yhi.max(y);
            }
        }
    }
    let x_pad = 0.02 * (xhi - xlo);
    let x_axis = Axis::nice(xlo - x_pad, xhi + x_pad, 8);
    let margin = 0.1 * (road.y_max - road.y_min).abs();
    let y_axis = Axis::fixed(
        (ylo - margin).max(road.y_min - 4.0 * margin),
        (yhi + margin).min(road.y_max + 4.0 * margin),
    );

    let width = 1400.0;
    let plot_h = 150.0;
    let pitch = plot_h + 64.0;
    let first_top = 112.0;
    let probe = Frame {
        x0: 0.0,
        y0: 0.0,
        w: 1.0,
        h: plot_h,
        x: x_axis,
        y: y_axis,
    };
    let x0 = 26.0 + LABEL_SIZE + probe.y_tick_width();
    let gap = 56.0;
    let plot_w = (width - x0 - gap - 24.0) / 2.0;
    let height = first_top + runs.len() as f64 * pitch + 20.0;
    let mut svg = Svg::new(width, height);
    figure_title(&mut svg, width, TITLE);
    let legend = Legend {
        entries: vec![
            (Swatch::Line(Stroke::solid(ROBOT, 2.6)), "robot, mean path".into()),
            (
                Swatch::Line(Stroke::solid(HUMAN, 2.6).dashed(HUMAN_DASH)),
                "human, mean path".into(),
            ),
            (
                Swatch::Line(Stroke::solid(ROBOT, 1.0).opacity(0.45)),
                "robot, single episodes".into(),
            ),
            (
                Swatch::Line(Stroke::solid(HUMAN, 1.0).dashed(THIN_DASH).opacity(0.45)),
                "human, single episodes".into(),
            ),
            (Swatch::Line(EDGE), "road edge".into()),
            (Swatch::Line(DIVIDER), "lane divider".into()),
        ],
    };
    legend.draw_row(&mut svg, width / 2.0, 62.0);
    svg.text(
        width / 2.0,
        84.0,
        &format!(
            "Mean position per step over every trial's episodes in the panel's window (while at least half of them last); \
             ● marks the start, small dots every {MARK_EVERY} steps."
        ),
        TextStyle::new(12.0).anchor(Anchor::Middle).colour(Colour::MUTED),
    );

    for (row, (run, paths)) in runs.iter().zip(&all).enumerate() {
        let name = run.name();
        for (col, (range, named)) in windows.iter().enumerate() {
            let f = Frame {
                x0: x0 + col as f64 * (plot_w + gap),
                y0: first_top + row as f64 * pitch,
                w: plot_w,
                h: plot_h,
                x: x_axis,
                y: y_axis,
            };
            let title = format!("{name} · {named}");
            let last = row + 1 == runs.len();
            let decor = Decor {
                x_label: last.then_some("x (m)"),
                y_label: Some("y (m)"),
                title: Some(&title),
                title_swatch: Some(controller_colour(name)),
                ..Decor::default()
            };
            draw_road_surface(&mut svg, &f, &road);
            f.grid(&mut svg, &decor);
            let group: Vec<&Path> = paths
                .iter()
                .filter(|((_, e), _)| range.contains(e))
                .map(|(_, p)| p)
                .collect();
            f.clip(&mut svg);
            draw_road_lines(&mut svg, &f, &road);
            for p in group.iter().take(opts.individual_paths) {
                let r: Vec<_> = p.iter().map(|(r, _)| f.pt(r.0, r.1)).collect();
                let h: Vec<_> = p.iter().map(|(_, h)| f.pt(h.0, h.1)).collect();
                svg.polyline(&r, Stroke::solid(ROBOT, 0.9).opacity(0.35));
                svg.polyline(&h, Stroke::solid(HUMAN, 0.9).dashed(THIN_DASH).opacity(0.35));
            }
            let mean = mean_path(&group);
            let r: Vec<_> = mean.iter().map(|(r, _)| f.pt(r.0, r.1)).collect();
            let h: Vec<_> = mean.iter().map(|(_, h)| f.pt(h.0, h.1)).collect();
            svg.polyline(&h, Stroke::solid(HUMAN, 2.6).dashed(HUMAN_DASH));
            svg.polyline(&r, Stroke::solid(ROBOT, 2.6));
            for (pts, c) in [(&h, HUMAN), (&r, ROBOT)] {
                for &(x, y) in pts.iter().skip(MARK_EVERY).step_by(MARK_EVERY) {
                    svg.circle(x, y, 2.4, c, Some(Stroke::solid(Colour::WHITE, 0.6)));
                }
                if let Some(&(x, y)) = pts.first() {
                    svg.circle(x, y, 4.5, c, Some(Stroke::solid(Colour::WHITE, 1.0)));
                }
            }
            svg.end_group();
            if group.is_empty() {
                f.no_data(&mut svg, "no episodes");
            }
            f.axes(&mut svg, &decor);
        }
    }
    svg.finish(TITLE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_path_stops_when_most_episodes_ended() {
        let p = |n: usize, v: f64| -> Path { (0..n).map(|k| ((k as f64, v), (k as f64, -v))).collect() };
        let (a, b, c) = (p(4, 0.0), p(4, 2.0), p(2, 4.0));
        let m = mean_path(&[&a, &b, &c]);
        assert_eq!(m.len(), 4);
        assert_eq!(m[0].0, (0.0, 2.0));
        assert_eq!(m[3].0, (3.0, 1.0));
        assert!(mean_path(&[]).is_empty());
    }
}
