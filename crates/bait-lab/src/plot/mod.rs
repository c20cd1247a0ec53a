//! The paper's figures, written as SVG and PNG.
//!
//! [`write_figures`] draws four figures from the records of an experiment:
//!
//! * `lane_progress` — the total human lane progress per trial (mean ± standard error) as one
//!   bar per controller ("no data" in place of the bar of a controller without trials), and
//!   the mean progress of each episode (1…n) as one line per controller with a ±SE band;
//! * `trajectories` — per controller, the robot's (solid vermillion) and the human's (dashed
//!   blue) x–y paths of the early episodes next to the late ones, the windows `report.md`
//!   compares (the first and the last five of the run's episodes, 1–5 and 16–20 of the
//!   paper's 20; all of them when there are fewer): the mean path per step over all trials
//!   and episodes of the window, over a few thin individual paths, on the road (edges and
//!   lane divider);
//! * `beliefs` — φ^GT and φ̂ over every step of one trial (trial 0), per controller, with the
//!   episode boundaries marked;
//! * `timing` — the distribution of the wall time of one control step (filter + planner) per
//!   controller as a box plot on a log scale, with the paper's 110 ms drawn as a reference.
//!
//! Each figure is drawn once as SVG (text as real `<text>`), then rendered to PNG by `resvg`
//! with the embedded DejaVu Sans as its only font, so the PNG looks the same on every machine
//! and needs no system font library. Each controller has one colour (Okabe–Ito, colour-blind
//! safe) in every figure; see [`controller_colour`]. Files are written atomically.

mod axes;
mod beliefs;
mod bench_scaling;
mod lane_progress;
mod likert;
mod palette;
mod svg;
mod timing;
mod trajectories;

pub(crate) use beliefs::draw_traces;
pub(crate) use lane_progress::{draw_series as draw_progress_series, ProgressSeries};
pub(crate) use likert::{draw as draw_likert, LikertPanel};
pub use palette::{controller_colour, Colour};

use crate::experiment::ControllerRun;
use crate::records::{write_atomic, WriteError};
use crate::summary::Summary;
use std::path::{Path, PathBuf};

/// Why drawing the figures failed.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Writing a file (or creating the folder) failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// Rendering an SVG to PNG failed.
    #[error("rendering figure {figure}: {message}")]
    Render {
        /// The figure's name.
        figure: String,
        /// What went wrong.
        message: String,
    },
    /// There was nothing to plot.
    #[error("no controller runs to plot")]
    NoRuns,
}

/// The basenames of the figures, in the order [`write_figures`] writes them.
pub const FIGURE_NAMES: [&str; 4] = ["lane_progress", "trajectories", "beliefs", "timing"];

/// Road geometry drawn under the trajectories (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Road {
    /// Lower road edge.
    pub y_min: f64,
    /// Lane divider.
    pub divider: f64,
    /// Upper road edge.
    pub y_max: f64,
}

impl Default for Road {
    /// The paper's road: edges at y = −5 and y = 15, divider at y = 5.
    fn default() -> Self {
        Self {
            y_min: -5.0,
            divider: 5.0,
            y_max: 15.0,
        }
    }
}

impl Road {
    /// The road of a world configuration (divider half-way between the two lane centres).
    pub fn from_world(world: &bait::config::WorldConfig) -> Self {
        Self {
            y_min: world.road_y_min,
            divider: 0.5 * (world.human_lane_y + world.robot_lane_y),
            y_max: world.road_y_max,
        }
    }
}

/// Choices for [`write_figures_with`]; the defaults are the paper's.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureOptions {
    /// Road drawn under the trajectories.
    pub road: Road,
    /// Reference step time drawn in the timing figure (ms) *\[paper: 110\]*.
    pub reference_step_ms: f64,
    /// Trial whose belief traces are shown.
    pub belief_trial: usize,
    /// Thin individual paths drawn per group and car in the trajectory figure.
    pub individual_paths: usize,
    /// PNG pixels per SVG pixel.
    pub png_scale: f32,
}

impl Default for FigureOptions {
    fn default() -> Self {
        Self {
            road: Road::default(),
            reference_step_ms: 110.0,
            belief_trial: 0,
            individual_paths: 12,
            png_scale: 2.0,
        }
    }
}

/// One figure drawn as SVG text.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Basename of its files (one of [`FIGURE_NAMES`]).
    pub name: &'static str,
    /// The SVG document.
    pub svg: String,
}

/// Draws every figure as SVG without writing anything.
pub fn draw_figures(
    runs: &[ControllerRun],
    summary: &Summary,
    opts: &FigureOptions,
) -> Result<Vec<Figure>, PlotError> {
    if runs.is_empty() {
        return Err(PlotError::NoRuns);
    }
    Ok(vec![
        Figure {
            name: FIGURE_NAMES[0],
            svg: lane_progress::draw(runs, summary),
        },
        Figure {
            name: FIGURE_NAMES[1],
            svg: trajectories::draw(runs, summary, opts),
        },
        Figure {
            name: FIGURE_NAMES[2],
            svg: beliefs::draw(runs, opts),
        },
        Figure {
            name: FIGURE_NAMES[3],
            svg: timing::draw(runs, opts),
        },
    ])
}

/// Basename of the `bait bench` scaling figure.
pub const BENCH_FIGURE_NAME: &str = "bench_scaling";

/// Writes the `bait bench` figure — step time against K at the paper's particles, filter
/// time against N_φ·N_z at the paper's K, log–log with the linear-scaling line and the
/// paper's 110 ms — as `bench_scaling.svg` and `.png` into `dir` (created if missing),
/// atomically, and returns the two paths.
pub fn write_bench_figure(rows: &[crate::bench::BenchRow], dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let opts = FigureOptions::default();
    let svg = bench_scaling::draw(
        rows,
        crate::bench::PAPER_SAMPLES,
        crate::bench::PAPER_PARTICLES,
        opts.reference_step_ms,
    );
    let png = svg::render_png(&svg, opts.png_scale, BENCH_FIGURE_NAME)?;
    std::fs::create_dir_all(dir).map_err(|source| WriteError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let svg_path = dir.join(format!("{BENCH_FIGURE_NAME}.svg"));
    write_atomic(&svg_path, svg.as_bytes())?;
    let png_path = dir.join(format!("{BENCH_FIGURE_NAME}.png"));
    write_atomic(&png_path, &png)?;
    Ok(vec![svg_path, png_path])
}

/// Writes every figure with the paper's options; see [`write_figures_with`].
pub fn write_figures(
    runs: &[ControllerRun],
    summary: &Summary,
    dir: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    write_figures_with(runs, summary, dir, &FigureOptions::default())
}

/// Writes every figure as `NAME.svg` and `NAME.png` into `dir` (created if missing), each
/// file atomically, and returns the paths written (SVG then PNG, figure by figure).
///
/// Errors: [`PlotError::NoRuns`] when `runs` is empty; a write or render failure otherwise.
pub fn write_figures_with(
    runs: &[ControllerRun],
    summary: &Summary,
    dir: &Path,
    opts: &FigureOptions,
) -> Result<Vec<PathBuf>, PlotError> {
    let figures = draw_figures(runs, summary, opts)?;
    std::fs::create_dir_all(dir).map_err(|source| WriteError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut paths = Vec::with_capacity(2 * figures.len());
    for fig in &figures {
        paths.extend(write_figure(dir, fig.name, &fig.svg, opts.png_scale)?);
    }
    Ok(paths)
}

/// Writes one figure as `NAME.svg` and `NAME.png` into `dir` (which must exist), each file
/// atomically; returns both paths.
pub fn write_figure(dir: &Path, name: &str, svg: &str, png_scale: f32) -> Result<[PathBuf; 2], PlotError> {
    let png = svg::render_png(svg, png_scale, name)?;
    let svg_path = dir.join(format!("{name}.svg"));
    write_atomic(&svg_path, svg.as_bytes())?;
    let png_path = dir.join(format!("{name}.png"));
    write_atomic(&png_path, &png)?;
    Ok([svg_path, png_path])
}
