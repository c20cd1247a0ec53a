//! `bait bench`: wall-clock time per control step of the filter, the planner and the whole
//! step, at the configuration's sizes and scaled up in K (samples) and N_φ·N_z (particles).
//!
//! [`bench_grid`] gives the rows of a configuration: first its own planner K and filter
//! N_φ, N_z (the headline row), then the scaling rows of [`DEFAULT_GRID`] (from the paper's
//! sizes), leaving out the one at the headline row's K and N_φ·N_z (the scaling figure plots
//! a row at its K and its N_φ·N_z, so the two would be two points at one x); for the default
//! configuration the headline row is the paper's sizes. Every row is checked against the
//! memory available before any runs ([`RowTooLarge`]): the headline row is refused if it
//! does not fit ([`BenchError::Memory`]), a scaling row that does not is left out
//! ([`Bench::skipped`]).
//!
//! Each row plays real episodes of `bait-adapt` against the simulated human on the calling
//! thread (the runner's own per-step timers), so the numbers are those of the experiment,
//! not of a synthetic loop. From `planner.parallel_min_samples` samples on, the planner's
//! rollouts run on the rayon pool (`threads` in each row), and from
//! `filter.parallel_min_particles` particles on the filter's window likelihoods do
//! (`filter_threads`); below them, everything runs on the calling thread.

use crate::budget::MemoryError;
use crate::runner::{run_trial, RunError};
use crate::summary::{ControllerTiming, Percentiles};
use bait::control::ControllerKind;
use bait::Config;
use serde::Serialize;
use std::fmt::Write;

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// Planner samples K.
    pub samples: usize,
    /// Long-term particles N_φ.
    pub n_phi: usize,
    /// Short-term particles per φ-particle N_z.
    pub n_z: usize,
    /// Steps timed.
    pub steps: usize,
    /// Threads the row's planner used (1 below `planner.parallel_min_samples`, the rayon
    /// pool's size from there on).
    pub threads: usize,
    /// Threads the row's filter used for its window likelihoods (1 below
    /// `filter.parallel_min_particles`, the rayon pool's size from there on).
    pub filter_threads: usize,
    /// Filter update (ms).
    pub filter_ms: Percentiles,
    /// Planner decision (ms).
    pub plan_ms: Percentiles,
    /// Whole control step, filter plus planner (ms).
    pub step_ms: Percentiles,
    /// The paper's 110 ms per step divided by the median step time (how many times faster).
    pub ratio_to_paper: f64,
    /// The instruction set the hot loops ran under ([`bait::simd_level`]).
    pub simd: &'static str,
}

/// The default grid: the paper's sizes (K = 100, N_φ × N_z = 20 × 50), then K scaled at the
/// paper's particles, then N_φ·N_z scaled at the paper's K.
pub const DEFAULT_GRID: [(usize, usize, usize); 8] = [
    (100, 20, 50),
    (300, 20, 50),
    (1_000, 20, 50),
    (3_000, 20, 50),
    (10_000, 20, 50),
    (100, 20, 100),
    (100, 40, 100),
    (100, 100, 100),
];

/// K of the paper (the particle sweep's K).
pub const PAPER_SAMPLES: usize = 100;
/// N_φ·N_z of the paper (the K sweep's particle count).
pub const PAPER_PARTICLES: usize = 20 * 50;

/// The rows `bait bench` measures for `cfg`, as (K, N_φ, N_z): the configuration's own sizes
/// first, then the rows of [`DEFAULT_GRID`] at another K or another N_φ·N_z (a scaling row at
/// the same K and N_φ·N_z, 20 × 50 for a configuration's 40 × 25, would be a second point at
/// the headline row's x in the scaling figure).
pub fn bench_grid(cfg: &Config) -> Vec<(usize, usize, usize)> {
    let headline = (cfg.planner.samples, cfg.filter.n_phi, cfg.filter.n_z);
    std::iter::once(headline)
        .chain(
            DEFAULT_GRID
                .into_iter()
                .filter(|row| scale(row) != scale(&headline)),
        )
        .collect()
}

/// Where the scaling figure plots a row: its K and its N_φ·N_z (None for a product beyond
/// `usize`, which no scaling row has).
fn scale(&(samples, n_phi, n_z): &(usize, usize, usize)) -> (usize, Option<usize>) {
    (samples, n_phi.checked_mul(n_z))
}

/// A row of the grid that would not fit in the memory available: the bench's error for the
/// first row ([`BenchError::Memory`]), a row left out for a scaling row ([`Bench::skipped`]).
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", self.name())]
pub struct RowTooLarge {
    /// The row's planner samples K.
    pub samples: usize,
    /// The row's N_φ.
    pub n_phi: usize,
    /// The row's N_z.
    pub n_z: usize,
    /// The refusal: the estimate against the memory available.
    #[source]
    pub source: MemoryError,
}

impl RowTooLarge {
    /// The row as messages name it (`bench row K = 100, N_phi = 20, N_z = 50`).
    pub fn name(&self) -> String {
        format!(
            "bench row K = {}, N_phi = {}, N_z = {}",
            self.samples, self.n_phi, self.n_z
        )
    }

    /// What `bait bench` warns of a scaling row it leaves out: which row, that the others are
    /// still measured, and why (the estimate against the memory available).
    pub fn left_out(&self) -> String {
        format!(
            "left out {}, which would need {} (the rest of the table is still measured)",
            self.name(),
            self.source.shortfall()
        )
    }
}

/// Why a bench could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The first row (the configuration's own sizes) would not fit in the memory available
    /// (no row has run).
    #[error(transparent)]
    Memory(RowTooLarge),
    /// A row's episodes failed.
    #[error(transparent)]
    Run(#[from] RunError),
}

/// What a bench measured, and the rows it left out.
#[derive(Debug)]
pub struct Bench {
    /// The rows measured, in the grid's order.
    pub rows: Vec<BenchRow>,
    /// The scaling rows that would not fit in memory.
    pub skipped: Vec<RowTooLarge>,
}

/// Times `episodes` episodes of `controller` for each (K, N_φ, N_z) of `grid`, after checking
/// that each row fits in the memory available: the first row (the configuration's own sizes,
/// [`bench_grid`]) is refused if it does not, nothing having run; a later (scaling) row that
/// does not is left out and reported in [`Bench::skipped`].
pub fn run_bench(
    base: &Config,
    controller: ControllerKind,
    grid: &[(usize, usize, usize)],
    episodes: usize,
) -> Result<Bench, BenchError> {
    run_bench_within(
        base,
        controller,
        grid,
        episodes,
        crate::budget::available_memory(),
    )
}

/// [`run_bench`] with `available` bytes of memory (None: unchecked).
fn run_bench_within(
    base: &Config,
    controller: ControllerKind,
    grid: &[(usize, usize, usize)],
    episodes: usize,
    available: Option<u64>,
) -> Result<Bench, BenchError> {
    let mut configs = Vec::with_capacity(grid.len());
    let mut skipped = Vec::new();
    for (i, &(samples, n_phi, n_z)) in grid.iter().enumerate() {
        let mut cfg = base.clone();
        cfg.planner.samples = samples;
        cfg.filter.n_phi = n_phi;
        cfg.filter.n_z = n_z;
        cfg.experiment.episodes = episodes;
        // One trial of one controller on the calling thread.
        cfg.experiment.trials = 1;
        match available.map(|bytes| crate::budget::check_against(&cfg, 1, 1, bytes)) {
            Some(Err(source)) => {
                let row = RowTooLarge {
                    samples,
                    n_phi,
                    n_z,
                    source,
                };
                if i == 0 {
                    return Err(BenchError::Memory(row));
                }
                skipped.push(row);
            }
            _ => configs.push(cfg),
        }
    }
    // One untimed episode first: the first row was measured cold (its filter 1.5× slower
    // than when it ran after another row).
    if let Some(first) = configs.first() {
        let mut warm_up = first.clone();
        warm_up.experiment.episodes = 1;
        run_trial(&warm_up, controller, 0)?;
    }
    let rows = configs
        .iter()
        .map(|cfg| {
            let trial = run_trial(cfg, controller, 0)?;
            let timing = ControllerTiming::of(trial.timing.iter());
            let threads = |parallel: bool| if parallel { rayon::current_num_threads() } else { 1 };
            Ok(BenchRow {
                samples: cfg.planner.samples,
                n_phi: cfg.filter.n_phi,
                n_z: cfg.filter.n_z,
                steps: trial.timing.len(),
                threads: threads(cfg.planner.parallel_rollouts()),
                filter_threads: threads(cfg.filter.parallel_likelihoods()),
                filter_ms: timing.filter_time_ms,
                plan_ms: timing.plan_time_ms,
                ratio_to_paper: crate::paper::STEP_TIME_S * 1e3 / timing.step_time_ms.median.max(1e-9),
                step_ms: timing.step_time_ms,
                simd: bait::simd_level(),
            })
        })
        .collect::<Result<_, BenchError>>()?;
    Ok(Bench { rows, skipped })
}

/// The rows as a text table, with the speed-up over the paper's 0.11 s per step, under a
/// line naming the instruction set they ran under.
pub fn render_bench(rows: &[BenchRow]) -> String {
    let mut s = String::new();
    if let Some(r) = rows.first() {
        let _ = writeln!(s, "instruction set: {}", r.simd);
    }
    let _ = writeln!(
        s,
        "{:>7} {:>5} {:>5} {:>6} | {:>9} {:>9} {:>7} | {:>9} {:>9} {:>7} | {:>9} {:>9} | {:>8}",
        "K",
        "N_phi",
        "N_z",
        "steps",
        "filter",
        "p99",
        "threads",
        "plan",
        "p99",
        "threads",
        "step",
        "p99",
        "vs 110ms"
    );
    for r in rows {
        let ratio = r.ratio_to_paper;
        let _ = writeln!(
            s,
            "{:>7} {:>5} {:>5} {:>6} | {:>7.3}ms {:>7.3}ms {:>7} | {:>7.3}ms {:>7.3}ms {:>7} | {:>7.3}ms {:>7.3}ms | {:>7.0}x",
            r.samples,
            r.n_phi,
            r.n_z,
            r.steps,
            r.filter_ms.median,
            r.filter_ms.p99,
            r.filter_threads,
            r.plan_ms.median,
            r.plan_ms.p99,
            r.threads,
            r.step_ms.median,
            r.step_ms.p99,
            ratio
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_report_threads_and_the_ratio_to_the_paper() {
        let mut cfg = Config::default();
        cfg.experiment.steps = 4;
        cfg.planner.parallel_min_samples = 16;
        cfg.filter.parallel_min_particles = 10;
        let rows = run_bench(&cfg, ControllerKind::BaitAdapt, &[(8, 2, 3), (16, 2, 5)], 1)
            .unwrap()
            .rows;
        assert_eq!(
            (rows[0].samples, rows[0].n_phi, rows[0].n_z, rows[0].steps),
            (8, 2, 3, 4)
        );
        assert_eq!((rows[0].threads, rows[0].filter_threads), (1, 1));
        let pool = rayon::current_num_threads();
        assert_eq!((rows[1].threads, rows[1].filter_threads), (pool, pool));
        for r in &rows {
            assert!((r.ratio_to_paper - 110.0 / r.step_ms.median).abs() <= 1e-9 * r.ratio_to_paper);
        }
        let json = serde_json::to_value(&rows).unwrap();
        for key in [
            "samples",
            "n_phi",
            "n_z",
            "threads",
            "filter_threads",
            "ratio_to_paper",
            "simd",
        ] {
            assert!(json[0].get(key).is_some(), "{key}");
        }
        for key in ["step_ms", "filter_ms", "plan_ms"] {
            assert!(json[0][key].get("median").is_some() && json[0][key].get("p99").is_some());
        }
        assert_eq!(json[0]["simd"], bait::simd_level());
        let table = render_bench(&rows);
        assert!(
            table.starts_with(&format!("instruction set: {}\n", bait::simd_level())),
            "{table}"
        );
        assert!(table.contains("threads") && table.lines().count() == 4, "{table}");
    }

    #[test]
    fn the_configuration_s_sizes_come_first_and_only_once() {
        let paper = Config::default();
        assert_eq!(bench_grid(&paper), DEFAULT_GRID);
        assert_eq!(DEFAULT_GRID[0], (PAPER_SAMPLES, 20, 50));
        let mut cfg = Config::default();
        cfg.planner.samples = 7;
        cfg.filter.n_phi = 3;
        cfg.filter.n_z = 4;
        let grid = bench_grid(&cfg);
        assert_eq!(grid[0], (7, 3, 4));
        assert_eq!(grid[1..], DEFAULT_GRID);
        // Sizes equal to a scaling row: that row is the headline row, not measured twice.
        cfg.planner.samples = 1_000;
        cfg.filter.n_phi = 20;
        cfg.filter.n_z = 50;
        let grid = bench_grid(&cfg);
        assert_eq!(grid.len(), DEFAULT_GRID.len());
        assert_eq!(grid[0], (1_000, 20, 50));
        assert_eq!(grid.iter().filter(|&&row| row == (1_000, 20, 50)).count(), 1);
        let mut rest = grid[1..].to_vec();
        rest.insert(2, (1_000, 20, 50));
        assert_eq!(rest, DEFAULT_GRID);
    }

    #[test]
    fn a_scaling_row_at_the_headline_row_s_k_and_particle_count_is_left_out() {
        // K = 100 at 40 × 25: the scaling row K = 100 at 20 × 50 was measured too, and the
        // figure (step time against K, filter time against N_phi·N_z) had two points at one x.
        let mut cfg = Config::default();
        cfg.filter.n_phi = 40;
        cfg.filter.n_z = 25;
        let grid = bench_grid(&cfg);
        assert_eq!(grid[0], (100, 40, 25));
        assert_eq!(grid[1..], DEFAULT_GRID[1..]);
        // A row of either sweep: K = 1 000 at 25 × 40, K = 100 at 50 × 40 (= 20 × 100).
        for (samples, n_phi, n_z, replaced) in [(1_000, 25, 40, 2), (100, 50, 40, 5)] {
            cfg.planner.samples = samples;
            cfg.filter.n_phi = n_phi;
            cfg.filter.n_z = n_z;
            let grid = bench_grid(&cfg);
            assert_eq!(grid[0], (samples, n_phi, n_z));
            let mut rest = grid[1..].to_vec();
            rest.insert(replaced, DEFAULT_GRID[replaced]);
            assert_eq!(rest, DEFAULT_GRID, "{samples}, {n_phi} × {n_z}");
        }
        // Whatever the sizes (a product beyond usize too), no two rows at one (K, N_phi·N_z).
        for (samples, n_phi, n_z) in [
            (7, 3, 4),
            (100, 1_000, 1),
            (10_000, 1, 1_000),
            (100, usize::MAX, 3),
        ] {
            cfg.planner.samples = samples;
            cfg.filter.n_phi = n_phi;
            cfg.filter.n_z = n_z;
            let grid = bench_grid(&cfg);
            let mut at: Vec<_> = grid.iter().map(scale).collect();
            at.sort_unstable();
            at.dedup();
            assert_eq!(at.len(), grid.len(), "{grid:?}");
        }
    }

    #[test]
    fn a_row_too_large_for_memory_is_refused_before_any_runs() {
        let mut cfg = Config::default();
        cfg.filter.n_phi = 100_000;
        cfg.filter.n_z = 100_000;
        let grid = bench_grid(&cfg);
        let err = run_bench_within(&cfg, ControllerKind::BaitAdapt, &grid, 1, Some(1 << 30)).unwrap_err();
        assert!(
            matches!(
                &err,
                BenchError::Memory(RowTooLarge { samples: 100, n_phi: 100_000, n_z: 100_000, source })
                    if source.field == "filter.n_phi"
            ),
            "{err}"
        );
        // The row's sizes, then the estimate against the memory available.
        let text = err.to_string();
        assert!(
            text.starts_with(
                "bench row K = 100, N_phi = 100000, N_z = 100000: invalid value for `filter.n_phi`: \
                 the run would need about "
            ),
            "{text}"
        );
        assert!(text.contains(", but 1.0 GiB is available: "), "{text}");
    }

    #[test]
    fn a_scaling_row_too_large_for_memory_is_left_out_and_the_rest_run() {
        // A long horizon: the configuration's own K fits, K = 10 000 does not. The whole bench
        // was once refused for that row, blaming the file.
        let mut cfg = Config::default();
        cfg.planner.samples = 2;
        cfg.planner.horizon = 2_000;
        cfg.filter.n_phi = 2;
        cfg.filter.n_z = 3;
        cfg.experiment.steps = 2;
        let grid = [(2, 2, 3), (10_000, 2, 3), (3, 2, 3)];
        let bench = run_bench_within(&cfg, ControllerKind::BaitAdapt, &grid, 1, Some(64 << 20)).unwrap();
        let measured: Vec<usize> = bench.rows.iter().map(|r| r.samples).collect();
        assert_eq!(measured, [2, 3]);
        assert_eq!(bench.skipped.len(), 1);
        let row = &bench.skipped[0];
        // The same row as the first row's refusal names it.
        assert!(
            row.to_string()
                .starts_with("bench row K = 10000, N_phi = 2, N_z = 3: invalid value for `planner."),
            "{row}"
        );
        // The warning says which row, why (the estimate against the memory available, not
        // the advice to change a field the user did not choose) and that the others are still
        // measured. It once read "bench row … left out: invalid value for …".
        let text = row.left_out();
        assert!(
            text.starts_with("left out bench row K = 10000, N_phi = 2, N_z = 3, which would need about "),
            "{text}"
        );
        assert!(
            text.ends_with(", but 64.0 MiB is available (the rest of the table is still measured)")
                && !text.contains("invalid value")
                && !text.contains("reduce"),
            "{text}"
        );
    }
}
