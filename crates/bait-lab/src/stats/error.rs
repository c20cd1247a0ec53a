//! The error type shared by every statistics routine.
//!
//! No routine in [`crate::stats`] panics on user input: malformed files, incomplete designs,
//! non-finite values and data for which a statistic is undefined (zero variance) are all
//! reported as a [`StatsError`] that names the offending subject, condition or pair.

/// Why a statistic could not be computed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StatsError {
    /// The CSV reader failed where no row is to blame (an I/O error, …).
    #[error("CSV error: {0}")]
    Csv(#[from] csv::Error),

    /// A row the CSV reader refuses: another number of cells than the header, invalid UTF-8.
    #[error("line {line}: {message}")]
    BadRow {
        /// 1-based line number in the CSV file.
        line: u64,
        /// What is wrong with it (naming the column of a cell).
        message: String,
    },

    /// A required column (`subject`, `condition` or `value`) is missing from the CSV header.
    #[error("CSV header has no `{0}` column (required: subject, condition, value)")]
    MissingColumn(&'static str),

    /// A required column appears more than once in the CSV header.
    #[error("CSV header has the `{0}` column more than once")]
    DuplicateColumn(&'static str),

    /// The CSV has no data rows: it is empty, or has a header and nothing under it.
    #[error("{}", if *header {
        "no data rows: the CSV has a header but no observations under it"
    } else {
        "no data rows: the CSV is empty (it needs a header naming subject, condition and value, \
         then one row per observation)"
    })]
    NoDataRows {
        /// Whether the CSV has a header.
        header: bool,
    },

    /// A `value` cell could not be parsed as a number.
    #[error(
        "line {line}, column {column}: value {raw:?} (subject `{subject}`, condition `{condition}`) is not a number"
    )]
    InvalidNumber {
        /// 1-based line number in the CSV file.
        line: u64,
        /// 1-based column number of the `value` cell.
        column: usize,
        /// Subject of the offending row.
        subject: String,
        /// Condition of the offending row.
        condition: String,
        /// The cell text as read.
        raw: String,
    },

    /// A value is NaN, infinite or beyond ±[`MAX_ABS_VALUE`](super::MAX_ABS_VALUE) (whose
    /// squares would overflow the sums of squares).
    #[error("{at}: {}", unusable(*value))]
    NonFinite {
        /// Where the value sits: the line and column of a CSV cell with its subject and
        /// condition, a subject/condition pair, or a slice index.
        at: String,
        /// The offending value.
        value: f64,
    },

    /// A subject has more than one value for the same condition.
    #[error("subject `{subject}` has more than one value for condition `{condition}`")]
    DuplicateObservation {
        /// The subject.
        subject: String,
        /// The repeated condition.
        condition: String,
    },

    /// A subject has no value for a condition (the within-subject design must be complete).
    #[error("subject `{subject}` has no value for condition `{condition}` (every subject needs one value per condition)")]
    MissingObservation {
        /// The subject.
        subject: String,
        /// The missing condition.
        condition: String,
    },

    /// A subject or condition name occurs twice in [`LongTable::from_matrix`](super::LongTable::from_matrix).
    #[error("{kind} `{name}` is listed more than once")]
    DuplicateName {
        /// `"subject"` or `"condition"`.
        kind: &'static str,
        /// The repeated name.
        name: String,
    },

    /// The value matrix does not match the subject and condition lists.
    #[error("shape mismatch: {0}")]
    Shape(String),

    /// Fewer subjects (paired observations) than the statistic needs.
    #[error("need at least {needed} subjects, got {found}")]
    TooFewSubjects {
        /// Minimum required.
        needed: usize,
        /// Number present.
        found: usize,
    },

    /// Friedman's test on fewer than 3 conditions: like `scipy.stats.friedmanchisquare`, it
    /// needs 3; two conditions are compared by the Wilcoxon signed-rank test.
    #[error(
        "Friedman's test needs at least 3 conditions (as scipy.stats.friedmanchisquare), got {found}; \
         for two conditions use the Wilcoxon signed-rank test (`wilcoxon`)"
    )]
    FriedmanTooFewConditions {
        /// Number present.
        found: usize,
    },

    /// More conditions than a table may hold ([`super::MAX_CONDITIONS`]): their pairwise
    /// comparisons alone would be k(k − 1)/2 tests.
    #[error("{found} conditions: at most {max} are analysed (their pairwise tests would number k(k-1)/2)")]
    TooManyConditions {
        /// The limit.
        max: usize,
        /// Number present.
        found: usize,
    },

    /// Fewer conditions than the statistic needs.
    #[error("need at least {needed} conditions, got {found}")]
    TooFewConditions {
        /// Minimum required.
        needed: usize,
        /// Number present.
        found: usize,
    },

    /// The two samples of a paired test differ in length.
    #[error("paired samples differ in length ({x} and {y})")]
    LengthMismatch {
        /// Length of the first sample.
        x: usize,
        /// Length of the second sample.
        y: usize,
    },

    /// The statistic is undefined because the relevant variance is zero
    /// (e.g. constant paired differences, all values tied, no residual error).
    #[error("{test}: undefined because {reason}")]
    ZeroVariance {
        /// The test that failed (`"rm_anova"`, `"paired t-test"`, …).
        test: &'static str,
        /// What is degenerate about the data.
        reason: &'static str,
    },

    /// A distribution could not be constructed (internal; should not happen for validated data).
    #[error("invalid distribution parameters: {0}")]
    Distribution(String),

    /// A pairwise test failed for one pair of conditions.
    #[error("{a} vs {b}: {source}")]
    Pair {
        /// First condition of the pair.
        a: String,
        /// Second condition of the pair.
        b: String,
        /// The underlying error.
        #[source]
        source: Box<StatsError>,
    },
}

/// Why `value` is refused, as [`StatsError::NonFinite`] says it.
fn unusable(value: f64) -> String {
    if value.is_finite() {
        format!(
            "value {value:e} is beyond ±{:e} (larger values overflow the sums of squares; rescale them)",
            super::MAX_ABS_VALUE
        )
    } else {
        format!("value {value} is not a finite number")
    }
}

impl StatsError {
    /// Whether the data are valid but the statistic is undefined for them (zero variance,
    /// here or in a pair's test), as opposed to invalid input.
    pub fn is_undefined(&self) -> bool {
        match self {
            Self::ZeroVariance { .. } => true,
            Self::Pair { source, .. } => source.is_undefined(),
            _ => false,
        }
    }
}
