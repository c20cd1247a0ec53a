//! Statistical tests for repeated-measures designs (every subject — e.g. a trial seed —
//! observed once under every condition — e.g. a controller).
//!
//! * [`LongTable`]: complete within-subject data, from a long-format CSV or a matrix;
//! * [`rm_anova`]: one-way repeated-measures ANOVA with partial η² and the
//!   Greenhouse–Geisser correction (as `pingouin.rm_anova(correction=True)`);
//! * [`pairwise_paired_t`] / [`paired_t`]: paired t-tests with Bonferroni
//!   (as `scipy.stats.ttest_rel`, `pingouin.pairwise_tests(padjust="bonf")`);
//! * [`friedman()`]: Friedman's rank test with tie correction (as
//!   `scipy.stats.friedmanchisquare`);
//! * [`wilcoxon()`] / [`pairwise_wilcoxon`] / [`pairwise_wilcoxon_each`]: Wilcoxon signed-rank tests with SciPy's
//!   exact / permutation / normal switch (as `scipy.stats.wilcoxon`, SciPy ≥ 1.15);
//! * [`spearman()`]: Spearman's rank correlation (as `scipy.stats.spearmanr`).
//!
//! All tests are two-sided. Results derive [`serde::Serialize`] and implement
//! [`std::fmt::Display`]; [`render_pairwise_t`] and [`render_pairwise_wilcoxon`] format
//! families as text tables. Invalid input and undefined statistics (zero variance) give a
//! [`StatsError`]; nothing panics on user data. Reference values are produced by
//! `scripts/stats_fixtures.py` and checked by `tests/stats_reference.rs`.

mod anova;
mod common;
mod error;
mod friedman;
#[cfg(test)]
mod proptests;
mod render;
mod spearman;
mod table;
mod ttest;
mod wilcoxon;

pub use anova::{rm_anova, RmAnova};
pub use common::{bonferroni, MAX_ABS_VALUE, MAX_CONDITIONS};
pub use error::StatsError;
pub use friedman::{friedman, Friedman};
pub use spearman::{spearman, Spearman};
pub use table::LongTable;
pub use ttest::{paired_t, pairwise_paired_t, pairwise_paired_t_each, render_pairwise_t, PairedT, PairwiseT};
pub use wilcoxon::{
    pairwise_wilcoxon, pairwise_wilcoxon_each, render_pairwise_wilcoxon, wilcoxon, PairwiseWilcoxon,
    Wilcoxon, WilcoxonMethod, EXACT_MAX_N, PERMUTATION_MAX_N,
};

#[cfg(test)]
pub(crate) mod test_util {
    //! Builders for the unit tests.

    use super::LongTable;

    /// A table with subjects `s0, s1, …` and conditions `c0, c1, …` from rows of values.
    pub fn table(rows: &[&[f64]]) -> LongTable {
        let k = rows.first().map_or(0, |r| r.len());
        LongTable {
            subjects: (0..rows.len()).map(|i| format!("s{i}")).collect(),
            conditions: (0..k).map(|j| format!("c{j}")).collect(),
            values: rows.iter().map(|r| r.to_vec()).collect(),
        }
    }
}
