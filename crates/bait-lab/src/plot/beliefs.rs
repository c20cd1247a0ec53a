//! Figure `beliefs`: the simulated human's belief φ^GT and the filter's estimate φ̂ over every
//! step of one trial, per controller, with the episode boundaries marked.

use super::axes::{figure_title, Axis, Decor, Frame, Legend, Swatch, LABEL_SIZE};
use super::palette::{controller_colour, Colour};
use super::svg::{Anchor, Stroke, Svg, TextStyle};
use super::FigureOptions;
use crate::experiment::ControllerRun;
use crate::records::StepRecord;

/// Figure title (also the SVG's `<title>`).
pub(crate) const TITLE: &str = "Belief traces";

/// φ^GT: a thin black line, drawn over the estimate.
const GT: Stroke = Stroke {
    colour: Colour::BLACK,
    width: 1.2,
    dash: None,
    opacity: 1.0,
};

/// φ̂: a broad translucent band in the controller's colour, under φ^GT, so the two stay
/// distinct for every controller (black and grey included).
fn hat_stroke(colour: Colour) -> Stroke {
    Stroke::solid(colour, 4.5).opacity(0.6)
}
const PHI_GT: &str = "φ^{GT}, simulated human";
const PHI_HAT: &str = "φ\u{302}, filter estimate";

/// The steps of one trial in play order.
fn trial_steps(run: &ControllerRun, trial: usize) -> Vec<&StepRecord> {
    let mut v: Vec<&StepRecord> = run
        .trials
        .iter()
        .filter(|t| t.trial == trial)
        .flat_map(|t| &t.steps)
        .collect();
    v.sort_by_key(|s| (s.episode, s.step));
    v
}

/// Draws the figure.
pub(crate) fn draw(runs: &[ControllerRun], opts: &FigureOptions) -> String {
    let panels: Vec<(&str, Vec<&StepRecord>)> = runs
        .iter()
        .map(|r| (r.name(), trial_steps(r, opts.belief_trial)))
        .collect();
    let title = format!("{TITLE}, trial {}", opts.belief_trial);
    let empty = format!("no steps recorded for trial {}", opts.belief_trial);
    draw_traces(&panels, &title, PHI_GT, &empty)
}

/// Draws one panel per (name, steps in play order): the reference φ (the `phi_gt` column,
/// legend `reference`) over the estimate φ̂; `empty` is shown in a panel without steps.
pub(crate) fn draw_traces(
    panels: &[(&str, Vec<&StepRecord>)],
    title: &str,
    reference: &str,
    empty: &str,
) -> String {
    let (lo, hi) = panels
        .iter()
        .flat_map(|(_, s)| s)
        .flat_map(|s| [s.phi_gt, Some(s.phi_hat)])
        .flatten()
        .filter(|v| v.is_finite())
        .fold((0.0f64, 1.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    // Headroom above the data for the episode numbers.
    let y = if lo >= 0.0 && hi <= 1.0 {
        Axis::fixed(-0.03, 1.17)
    } else {
        Axis::nice(lo, hi + 0.17 * (hi - lo), 4)
    };
    let max_steps = panels.iter().map(|(_, s)| s.len()).max().unwrap_or(0).max(1);

    let width = 1400.0;
    let plot_h = 150.0;
    let pitch = plot_h + 62.0;
    let first_top = 96.0;
    let legend_w = 230.0;
    let probe = Frame {
        x0: 0.0,
        y0: 0.0,
        w: 1.0,
        h: plot_h,
        x: Axis::fixed(0.0, 1.0),
        y,
    };
    let x0 = 26.0 + LABEL_SIZE + probe.y_tick_width();
    let plot_w = width - x0 - legend_w - 20.0;
    let height = first_top + panels.len() as f64 * pitch + 16.0;
    let mut svg = Svg::new(width, height);
    figure_title(&mut svg, width, title);
    svg.text(
        width / 2.0,
        58.0,
        "Every step of the trial's episodes in play order; dotted lines are episode boundaries, numbers the episodes.",
        TextStyle::new(12.0).anchor(Anchor::Middle).colour(Colour::MUTED),
    );

    for (row, (name, steps)) in panels.iter().enumerate() {
        let name = *name;
        let colour = controller_colour(name);
        let f = Frame {
            x0,
            y0: first_top + row as f64 * pitch,
            w: plot_w,
            h: plot_h,
            x: Axis::fixed(0.0, (max_steps as f64 - 1.0).max(1.0)),
            y,
        };
        let last = row + 1 == panels.len();
        let decor = Decor {
            x_label: last.then_some("Step of the trial (all episodes in order)"),
            y_label: Some("belief φ"),
            title: Some(name),
            title_swatch: Some(colour),
            ..Decor::default()
        };
        f.grid(&mut svg, &decor);
        // Episode boundaries and numbers.
        let starts: Vec<(usize, usize)> = steps
            .iter()
            .enumerate()
            .filter(|(i, s)| *i == 0 || steps[i - 1].episode != s.episode)
            .map(|(i, s)| (i, s.episode))
            .collect();
        let label_every = if starts.len() > 1 && f.w / starts.len() as f64 >= 22.0 {
            1
        } else {
            5
        };
        for (k, &(i, e)) in starts.iter().enumerate() {
            let end = starts.get(k + 1).map_or(steps.len(), |s| s.0);
            if i > 0 {
                let x = f.px(i as f64 - 0.5);
                svg.line(
                    x,
                    f.y0,
                    x,
                    f.bottom(),
                    Stroke::solid(Colour::MUTED, 1.0).dashed("2,3"),
                );
            }
            if (e + 1) % label_every == 0 || e == 0 {
                let cx = f.px((i + end) as f64 / 2.0 - 0.5);
                svg.text(
                    cx,
                    f.y0 + 13.0,
                    &(e + 1).to_string(),
                    TextStyle::new(10.0)
                        .anchor(Anchor::Middle)
                        .colour(Colour::MUTED)
                        .halo(),
                );
            }
        }
        f.clip(&mut svg);
        let gt: Vec<_> = steps
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.phi_gt.map(|p| f.pt(i as f64, p)))
            .collect();
        let hat: Vec<_> = steps
            .iter()
            .enumerate()
            .map(|(i, s)| f.pt(i as f64, s.phi_hat))
            .collect();
        svg.polyline(&hat, hat_stroke(colour));
        if !gt.is_empty() {
            svg.polyline(&gt, GT);
        }
        svg.end_group();
        if steps.is_empty() {
            f.no_data(&mut svg, empty);
        }
        f.axes(&mut svg, &decor);
        let legend = Legend {
            entries: vec![
                (Swatch::Line(GT), reference.into()),
                (Swatch::Line(hat_stroke(colour)), PHI_HAT.into()),
            ],
        };
        legend.draw_column(&mut svg, f.right() + 14.0, f.y0);
    }
    svg.finish(title)
}
