//! Figure `bench_scaling`: the `bait bench` rows as two log–log panels — the whole step's
//! median (and p99) against the planner's samples K at the paper's particle count, and the
//! filter's median (and p99) against N_φ·N_z at the paper's K — each with the line through
//! its first point proportional to the size (linear scaling) and the paper's 110 ms.

use super::axes::{figure_title, Axis, Decor, Frame, Legend, Swatch, LABEL_SIZE};
use super::palette::Colour;
use super::svg::{Anchor, Stroke, Svg, TextStyle};
use crate::bench::BenchRow;

/// Figure title (also the SVG's `<title>`).
pub(crate) const TITLE: &str = "Control-step time against problem size";

/// One panel's points: (size, median ms, p99 ms), sorted by size.
type Series = Vec<(f64, f64, f64)>;

/// The K sweep (rows at the paper's N_φ·N_z) and the particle sweep (rows at the paper's K).
fn series(rows: &[BenchRow], paper_k: usize, paper_particles: usize) -> (Series, Series) {
    let mut by_k: Series = rows
        .iter()
        .filter(|r| r.n_phi * r.n_z == paper_particles)
        .map(|r| (r.samples as f64, r.step_ms.median, r.step_ms.p99))
        .collect();
    let mut by_particles: Series = rows
        .iter()
        .filter(|r| r.samples == paper_k)
        .map(|r| ((r.n_phi * r.n_z) as f64, r.filter_ms.median, r.filter_ms.p99))
        .collect();
    by_k.sort_by(|a, b| a.0.total_cmp(&b.0));
    by_particles.sort_by(|a, b| a.0.total_cmp(&b.0));
    (by_k, by_particles)
}

/// Draws one panel at `x0`.
fn panel(svg: &mut Svg, x0: f64, top: f64, s: &Series, x_label: &str, title: &str, reference: f64) -> f64 {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let xs: Vec<f64> = s.iter().map(|p| p.0).filter(|v| positive(*v)).collect();
    let ys: Vec<f64> = s
        .iter()
        .flat_map(|p| [p.1, p.2])
        .filter(|v| positive(*v))
        .chain([reference])
        .collect();
    let (xlo, xhi) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(0.0, f64::max),
    );
    let (ylo, yhi) = (
        ys.iter().copied().fold(f64::INFINITY, f64::min),
        ys.iter().copied().fold(0.0, f64::max),
    );
    let mut f = Frame {
        x0,
        y0: top,
        w: 380.0,
        h: 320.0,
        x: Axis::log_decades(
            if xlo.is_finite() { xlo * 0.8 } else { 1.0 },
            (xhi * 1.25).max(10.0),
        ),
        y: Axis::log_decades(if ylo.is_finite() { ylo * 0.8 } else { 0.01 }, yhi * 1.5),
    };
    f.x0 = x0 + 28.0 + LABEL_SIZE + f.y_tick_width();
    let decor = Decor {
        x_label: Some(x_label),
        y_label: Some("time (ms, log scale)"),
        title: Some(title),
        ..Decor::default()
    };
    f.grid(svg, &decor);
    if s.is_empty() {
        f.no_data(svg, "no rows");
        f.axes(svg, &decor);
        return f.right();
    }
    let yr = f.reference_line(svg, reference);
    svg.text(
        f.x0 + 6.0,
        yr - 6.0,
        &format!("{reference:.0} ms (paper)"),
        TextStyle::new(11.0)
            .anchor(Anchor::Start)
            .colour(Colour::VERMILLION)
            .halo(),
    );
    let (x1, y1) = (s[0].0, s[0].1);
    if positive(x1) && positive(y1) {
        let linear: Vec<(f64, f64)> = [f.x.min, f.x.max]
            .iter()
            .map(|&x| (x, y1 * x / x1))
            .filter(|&(_, y)| y >= f.y.min && y <= f.y.max)
            .map(|(x, y)| f.pt(x, y))
            .collect();
        let x_at = |y: f64| x1 * y / y1;
        let mut pts = linear;
        for y in [f.y.min, f.y.max] {
            let x = x_at(y);
            if x > f.x.min && x < f.x.max {
                pts.push(f.pt(x, y));
            }
        }
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        if pts.len() >= 2 {
            svg.polyline(&pts, Stroke::solid(Colour::MUTED, 1.2).dashed("3,3"));
        }
    }
    let median: Vec<(f64, f64)> = s
        .iter()
        .filter(|p| positive(p.1))
        .map(|p| f.pt(p.0, p.1))
        .collect();
    let p99: Vec<(f64, f64)> = s
        .iter()
        .filter(|p| positive(p.2))
        .map(|p| f.pt(p.0, p.2))
        .collect();
    svg.polyline(&p99, Stroke::solid(Colour::BLUE, 1.2).dashed("6,3"));
    svg.polyline(&median, Stroke::solid(Colour::BLUE, 2.2));
    for &(x, y) in &median {
        svg.circle(x, y, 3.5, Colour::BLUE, None);
    }
    f.axes(svg, &decor);
    f.right()
}

/// Draws the figure from `bait bench` rows; `paper_k` and `paper_particles` select the two
/// sweeps (the rows at the other size fixed to the paper's).
pub(crate) fn draw(rows: &[BenchRow], paper_k: usize, paper_particles: usize, reference_ms: f64) -> String {
    let (by_k, by_particles) = series(rows, paper_k, paper_particles);
    let top = 80.0;
    let legend = Legend {
        entries: vec![
            (Swatch::Line(Stroke::solid(Colour::BLUE, 2.2)), "median".into()),
            (
                Swatch::Line(Stroke::solid(Colour::BLUE, 1.2).dashed("6,3")),
                "p99".into(),
            ),
            (
                Swatch::Line(Stroke::solid(Colour::MUTED, 1.2).dashed("3,3")),
                "linear in size".into(),
            ),
        ],
    };
    let (lw, _) = legend.column_size();
    // Two panels of 380 px plus their y-axis labels.
    let panels = 2.0 * (380.0 + 110.0) + 30.0;
    let width = panels + 24.0 + lw + 20.0;
    let height = top + 320.0 + 70.0;
    let mut svg = Svg::new(width, height);
    figure_title(&mut svg, width, TITLE);
    svg.text(
        width / 2.0,
        56.0,
        "bait bench: wall time per control step of bait-adapt in closed loop",
        TextStyle::new(12.0).anchor(Anchor::Middle).colour(Colour::MUTED),
    );
    let right = panel(
        &mut svg,
        0.0,
        top,
        &by_k,
        "planner samples K",
        &format!("whole step, N_φ·N_z = {paper_particles}"),
        reference_ms,
    );
    let right = panel(
        &mut svg,
        right + 30.0,
        top,
        &by_particles,
        "particles N_φ·N_z",
        &format!("filter update, K = {paper_k}"),
        reference_ms,
    );
    legend.draw_column(&mut svg, right + 24.0, top);
    svg.finish(TITLE)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::Percentiles;

    fn row(samples: usize, n_phi: usize, n_z: usize, step: f64, filter: f64) -> BenchRow {
        let p = |m: f64| Percentiles::of(vec![m, m, 2.0 * m]);
        BenchRow {
            samples,
            n_phi,
            n_z,
            steps: 3,
            threads: 2,
            filter_threads: 1,
            filter_ms: p(filter),
            plan_ms: p(step - filter),
            step_ms: p(step),
            ratio_to_paper: 110.0 / step,
            simd: "scalar",
        }
    }

    #[test]
    fn sweeps_take_the_rows_at_the_paper_sizes() {
        let rows = [
            row(1000, 20, 50, 2.0, 0.05),
            row(100, 20, 50, 0.1, 0.05),
            row(100, 100, 100, 0.6, 0.5),
            row(1000, 100, 100, 3.0, 0.5),
        ];
        let (k, p) = series(&rows, 100, 1000);
        assert_eq!(k.iter().map(|s| s.0).collect::<Vec<_>>(), vec![100.0, 1000.0]);
        assert_eq!(p.iter().map(|s| s.0).collect::<Vec<_>>(), vec![1000.0, 10000.0]);
        assert_eq!(p[1].1, 0.5);
        let svg = draw(&rows, 100, 1000, 110.0);
        assert!(svg.contains(TITLE) && svg.contains("planner samples K") && svg.contains("<polyline"));
    }
}
