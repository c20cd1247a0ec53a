//! The paper's reported simulation results (Table I, the lane-progress totals, the ANOVA and
//! the per-step time), for side-by-side comparison in reports. Reference data, not parameters.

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
