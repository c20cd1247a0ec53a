//! `bait bench`: wall-clock time per control step of the filter, the planner and the whole
//! step, at the paper's sizes and scaled up in K (samples) and N_φ·N_z (particles).
//!
//! Each row plays real episodes of `bait-adapt` against the simulated human on the calling
//! thread (the runner's own per-step timers), so the numbers are those of the experiment,
//! not of a synthetic loop. From `planner.parallel_min_samples` samples on, the planner's
//! rollouts run on the rayon pool.

use crate::runner::{run_trial, RunError};
use crate::summary::Percentiles;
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
    /// Filter update (ms).
    pub filter_ms: Percentiles,
    /// Planner decision (ms).
    pub plan_ms: Percentiles,
    /// Whole control step, filter plus planner (ms).
    pub step_ms: Percentiles,
}

/// The default grid: the paper's sizes, then K ∈ {1 000, 10 000}, then larger particle sets.
pub const DEFAULT_GRID: [(usize, usize, usize); 5] = [
    (100, 20, 50),
    (1_000, 20, 50),
    (10_000, 20, 50),
    (100, 40, 100),
    (100, 100, 100),
];

/// Times `episodes` episodes of `controller` for each (K, N_φ, N_z) of `grid`.
pub fn run_bench(
    base: &Config,
    controller: ControllerKind,
    grid: &[(usize, usize, usize)],
    episodes: usize,
) -> Result<Vec<BenchRow>, RunError> {
    grid.iter()
        .map(|&(samples, n_phi, n_z)| {
            let mut cfg = base.clone();
            cfg.planner.samples = samples;
            cfg.filter.n_phi = n_phi;
            cfg.filter.n_z = n_z;
            cfg.experiment.episodes = episodes;
            let trial = run_trial(&cfg, controller, 0)?;
            let t = &trial.timing;
            Ok(BenchRow {
                samples,
                n_phi,
                n_z,
                steps: t.len(),
                filter_ms: Percentiles::of(t.iter().map(|x| x.filter_ms).collect()),
                plan_ms: Percentiles::of(t.iter().map(|x| x.plan_ms).collect()),
                step_ms: Percentiles::of(t.iter().map(|x| x.filter_ms + x.plan_ms).collect()),
            })
        })
        .collect()
}

/// The rows as a text table, with the speed-up over the paper's 0.11 s per step.
pub fn render_bench(rows: &[BenchRow]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>7} {:>5} {:>5} {:>6} | {:>9} {:>9} | {:>9} {:>9} | {:>9} {:>9} | {:>8}",
        "K", "N_phi", "N_z", "steps", "filter", "p99", "plan", "p99", "step", "p99", "vs 110ms"
    );
    for r in rows {
        let ratio = crate::paper::STEP_TIME_S * 1e3 / r.step_ms.median.max(1e-9);
        let _ = writeln!(
            s,
            "{:>7} {:>5} {:>5} {:>6} | {:>7.3}ms {:>7.3}ms | {:>7.3}ms {:>7.3}ms | {:>7.3}ms {:>7.3}ms | {:>7.0}x",
            r.samples,
            r.n_phi,
            r.n_z,
            r.steps,
            r.filter_ms.median,
            r.filter_ms.p99,
            r.plan_ms.median,
            r.plan_ms.p99,
            r.step_ms.median,
            r.step_ms.p99,
            ratio
        );
    }
    s
}
