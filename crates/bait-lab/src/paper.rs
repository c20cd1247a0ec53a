//! The paper's reported results (Table I, the lane-progress totals, the ANOVA, the per-step
//! time, and the user study of §VI), for side-by-side comparison in reports. Reference data,
//! not parameters.

/// Table I, simulated-human rows: (controller, [φ BCE, φ MSE, z MSE, z cos, 1-ADE, H-ADE,
/// H-FDE] as (mean, std)).
pub const TABLE1: [(&str, [(f64, f64); 7]); 3] = [
    (
        "bait-trust",
        [
            (0.44, 0.25),
            (0.04, 0.03),
            (0.09, 0.10),
            (0.95, 0.04),
            (0.050, 0.010),
            (0.530, 0.060),
            (1.100, 0.140),
        ],
    ),
    (
        "bait-infl",
        [
            (0.69, 0.25),
            (0.05, 0.02),
            (0.04, 0.03),
            (0.97, 0.02),
            (0.050, 0.010),
            (0.510, 0.070),
            (1.070, 0.140),
        ],
    ),
    (
        "bait-adapt",
        [
            (0.52, 0.31),
            (0.05, 0.03),
            (0.07, 0.09),
            (0.96, 0.04),
            (0.050, 0.010),
            (0.520, 0.060),
            (1.090, 0.130),
        ],
    ),
];

/// Total human lane progress per trial reported in the text: (controller, mean, SE if given).
pub const LANE_PROGRESS: [(&str, f64, Option<f64>); 3] = [
    ("bait-trust", 1957.66, None),
    ("bait-infl", 1533.74, None),
    ("transparent-assertive", 1962.64, Some(36.58)),
];

/// The ordering of hypothesis H1: stackelberg ≈ trust > adapt > infl ≈ belief-entropy-stackelberg.
pub const H1_ORDER: &str = "stackelberg ≈ bait-trust > bait-adapt > bait-infl ≈ belief-entropy-stackelberg";

/// Repeated-measures ANOVA on the trial totals: F.
pub const ANOVA_F: f64 = 250.51;

/// Per-step time of the paper's implementation (s).
pub const STEP_TIME_S: f64 = 0.11;

/// Table I row of a controller, if the paper reports one.
pub fn table1_row(controller: &str) -> Option<&'static [(f64, f64); 7]> {
    TABLE1
        .iter()
        .find(|(name, _)| *name == controller)
        .map(|(_, row)| row)
}

/// Table I, in-person rows (the filter against the pseudo-labels of eq. pseudo_label), in the
/// layout of [`TABLE1`].
pub const TABLE1_IN_PERSON: [(&str, [(f64, f64); 7]); 3] = [
    (
        "bait-trust",
        [
            (0.32, 0.17),
            (0.02, 0.02),
            (0.01, 0.01),
            (1.00, 0.00),
            (0.046, 0.006),
            (0.584, 0.136),
            (1.301, 0.325),
        ],
    ),
    (
        "bait-infl",
        [
            (0.72, 0.18),
            (0.05, 0.02),
            (0.02, 0.01),
            (0.99, 0.01),
            (0.046, 0.005),
            (0.559, 0.118),
            (1.241, 0.283),
        ],
    ),
    (
        "bait-adapt",
        [
            (0.52, 0.26),
            (0.04, 0.02),
            (0.02, 0.01),
            (0.99, 0.01),
            (0.045, 0.005),
            (0.554, 0.116),
            (1.230, 0.278),
        ],
    ),
];

/// In-person Table I row of a controller, if the paper reports one.
pub fn table1_in_person_row(controller: &str) -> Option<&'static [(f64, f64); 7]> {
    TABLE1_IN_PERSON
        .iter()
        .find(|(name, _)| *name == controller)
        .map(|(_, row)| row)
}

/// Likert medians reported in §VI: (item, condition, median), discomfort raw.
pub const LIKERT_MEDIANS: [(&str, &str, f64); 11] = [
    ("comfort", "bait-trust", 5.0),
    ("comfort", "bait-infl", 2.0),
    ("comfort", "bait-adapt", 4.0),
    ("discomfort", "bait-trust", 3.0),
    ("discomfort", "bait-infl", 5.0),
    ("discomfort", "bait-adapt", 5.0),
    ("trust", "bait-trust", 5.0),
    ("trust", "bait-infl", 2.0),
    ("trust", "bait-adapt", 3.0),
    ("anticipation", "bait-trust", 6.0),
    ("anticipation", "bait-adapt", 4.0),
];

/// Friedman χ²(2) for trust (§VI), reported with p < 0.001.
pub const TRUST_FRIEDMAN_CHI2: f64 = 14.04;

/// The pairwise results §VI reports, as text: (analysis, a, b, the paper's value).
pub const STUDY_PAIRWISE: [(&str, &str, &str, &str); 8] = [
    ("lane progress", "bait-trust", "bait-adapt", "p < 0.01"),
    ("lane progress", "bait-infl", "bait-adapt", "p = 0.811"),
    ("comfort", "bait-trust", "bait-infl", "p < 0.005"),
    ("comfort", "bait-trust", "bait-adapt", "p < 0.005"),
    ("discomfort", "bait-trust", "bait-infl", "p < 0.005"),
    ("discomfort", "bait-trust", "bait-adapt", "p < 0.005"),
    ("trust", "bait-infl", "bait-adapt", "p = 0.0128"),
    ("anticipation", "bait-trust", "bait-adapt", "p = 0.003"),
];
