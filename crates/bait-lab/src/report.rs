//! `report.md`: the paper's tables side by side with ours, the ANOVA and post-hoc tests and
//! the figures; and `timing.md`, the wall time of the control steps — generated from the
//! outputs, no hand-written numbers.

use crate::metrics::TABLE1_METRICS;
use crate::paper;
use crate::reproduce::Stats;
use crate::summary::{Summary, Timing};
use bait::Config;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};

fn p_text(p: f64) -> String {
    if p < 0.001 {
        "< 0.001".into()
    } else {
        p_digits(p)
    }
}

/// `p < 0.001` or `p = 0.123`.
fn p_relation(p: f64) -> String {
    if p < 0.001 {
        "p < 0.001".into()
    } else {
        format!("p = {}", p_digits(p))
    }
}

/// p to three decimals, or four where three would round it to α = 0.05 (0.0496 and 0.0504
/// both showed as 0.050, beside opposite verdicts of a p > 0.05 finding).
fn p_digits(p: f64) -> String {
    if (p - 0.05).abs() < 0.0005 {
        format!("{p:.4}")
    } else {
        format!("{p:.3}")
    }
}

/// The entries of a per-controller map in `order` (names missing from `order` follow, sorted).
fn ordered<'a, T>(controllers: &'a BTreeMap<String, T>, order: &[&str]) -> Vec<(&'a String, &'a T)> {
    let mut rows: Vec<_> = controllers.iter().collect();
    rows.sort_by_key(|(name, _)| order.iter().position(|o| o == name).unwrap_or(order.len()));
    rows
}

/// One of the paper's §V findings, checked against a reproduction.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// What the paper reports (or the issue requires), in words.
    pub claim: String,
    /// The paper's figure, where it gives one.
    pub paper: String,
    /// What we measured.
    pub ours: String,
    /// Whether our measurement reproduces the claim, or why it is not decided.
    pub verdict: Verdict,
}

/// Whether a [`Finding`] is reproduced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The measurement reproduces the claim.
    Reproduced,
    /// The measurement contradicts the claim.
    NotReproduced,
    /// The statistic the claim needs is undefined for these data ([`Stats::undefined`]).
    Undefined,
    /// The data cannot decide the claim: a Table I metric no step defines, early and late
    /// episodes that overlap.
    Undecided,
    /// A controller the claim is about did not run.
    NotRun,
}

impl Verdict {
    /// The verdict of a claim that was decided: `holds` or not.
    fn of(holds: bool) -> Self {
        if holds {
            Self::Reproduced
        } else {
            Self::NotReproduced
        }
    }

    /// Whether the claim was decided (reproduced or not).
    pub fn is_decided(self) -> bool {
        matches!(self, Self::Reproduced | Self::NotReproduced)
    }

    /// The report's "reproduced" column.
    fn text(self) -> &'static str {
        match self {
            Self::Reproduced => "yes",
            Self::NotReproduced => "**no**",
            Self::Undefined => "— (undefined)",
            Self::Undecided => "— (undecided)",
            Self::NotRun => "— (not run)",
        }
    }
}

/// The post-hoc or ablation test between `a` and `b` (either order), with the sign of the
/// mean difference turned to `a − b`.
fn pair<'a>(stats: &'a Stats, a: &str, b: &str) -> Option<(f64, &'a crate::stats::PairwiseT)> {
    stats.posthoc.iter().chain(&stats.ablation).find_map(|t| {
        if t.a == a && t.b == b {
            Some((t.mean_diff, t))
        } else if t.a == b && t.b == a {
            Some((-t.mean_diff, t))
        } else {
            None
        }
    })
}

/// Episodes in each of the two windows that the per-episode columns, the mechanism findings
/// and the trajectory figure's panels compare: the first and the last five *\[paper: of 20
/// episodes\]*.
const WINDOW: usize = 5;

/// The first (`late` = false) or last [`WINDOW`] of `episodes` episodes, 0-based (all of
/// them when there are fewer).
pub(crate) fn window(episodes: usize, late: bool) -> Range<usize> {
    let n = episodes.min(WINDOW);
    if late {
        episodes - n..episodes
    } else {
        0..n
    }
}

/// A window as the report names it, 1-based: `1–5`, `16–20` (`1` for a single episode,
/// `none` for no episodes).
fn window_text(episodes: usize, late: bool) -> String {
    let w = window(episodes, late);
    match w.len() {
        0 => "none".into(),
        1 => w.end.to_string(),
        _ => format!("{}–{}", w.start + 1, w.end),
    }
}

/// A window named in a sentence: `episodes 16–20`, `episode 1`.
pub(crate) fn window_named(episodes: usize, late: bool) -> String {
    let noun = if window(episodes, late).len() == 1 {
        "episode"
    } else {
        "episodes"
    };
    format!("{noun} {}", window_text(episodes, late))
}

/// Mean of a per-episode series over its first (`late` = false) or last [`WINDOW`] entries.
fn five(series: &[f64], late: bool) -> f64 {
    let part = &series[window(series.len(), late)];
    if part.is_empty() {
        return f64::NAN;
    }
    part.iter().sum::<f64>() / part.len() as f64
}

/// Episodes per trial of the run (the most of any controller; a run gives each as many).
pub(crate) fn run_episodes(summary: &Summary) -> usize {
    summary
        .controllers
        .values()
        .map(|c| c.episodes)
        .max()
        .unwrap_or(0)
}

/// What a finding whose test is undefined for the data says in the "ours" column.
const UNDEFINED: &str = "undefined";
/// How the "ours" column of a finding the data cannot decide begins (the reason follows).
const UNDECIDED: &str = "undecided";

/// Significance level of the post-hoc claims ("≈" means p above it, "above" p below the
/// strict one) *\[paper: Bonferroni-corrected, α = 0.05; "all pairwise p < 0.001"\]*.
const ALPHA: f64 = 0.05;
/// The strict level of the paper's "p < 0.001" claims.
const ALPHA_STRICT: f64 = 0.001;

/// Checks every §V finding of the paper (and the mechanism behind it) against a reproduction:
/// the post-hoc relations, collisions, magnitudes, the exploitation mechanism from the
/// per-episode summary, and Table I's estimation accuracy for the BAIT variants.
/// A claim whose test is undefined for these data ([`Stats::undefined`]) is marked
/// undefined rather than decided; one the data cannot decide (a Table I metric no step
/// defines; a mechanism finding when the early and late windows overlap, fewer than
/// 2 × 5 episodes) is marked undecided, with the reason.
pub fn findings(summary: &Summary, stats: &Stats) -> Vec<Finding> {
    let mut out = Vec::new();
    let c = |n: &str| summary.controllers.get(n);
    // What a claim on a pair says, and its verdict, when there is no test of it: undefined,
    // or not run.
    let missing = |a: &str, b: &str| {
        if stats.pair_undefined(a, b) {
            (UNDEFINED, Verdict::Undefined)
        } else {
            ("—", Verdict::NotRun)
        }
    };
    let pair = |a: &str, b: &str| pair(stats, a, b);
    // Post-hoc relations on the trial totals.
    let same = |a: &str, b: &str| {
        let ours = pair(a, b).map(|(d, t)| {
            (
                format!("Δ = {d:.1}, {}", p_relation(t.p_bonferroni)),
                t.p_bonferroni > ALPHA,
            )
        });
        Finding {
            claim: format!("{a} ≈ {b}"),
            paper: "p > 0.05".into(),
            ours: ours.as_ref().map_or(missing(a, b).0.into(), |o| o.0.clone()),
            verdict: ours.map_or(missing(a, b).1, |o| Verdict::of(o.1)),
        }
    };
    let above = |a: &str, b: &str| {
        let ours = pair(a, b).map(|(d, t)| {
            (
                format!("Δ = {d:.1}, {}", p_relation(t.p_bonferroni)),
                d > 0.0 && t.p_bonferroni < ALPHA_STRICT,
            )
        });
        Finding {
            claim: format!("{a} > {b}"),
            paper: "p < 0.001".into(),
            ours: ours.as_ref().map_or(missing(a, b).0.into(), |o| o.0.clone()),
            verdict: ours.map_or(missing(a, b).1, |o| Verdict::of(o.1)),
        }
    };
    out.push(same("stackelberg", "bait-trust"));
    for a in ["stackelberg", "bait-trust"] {
        for b in ["bait-infl", "belief-entropy-stackelberg"] {
            out.push(above(a, b));
        }
    }
    out.push(same("bait-infl", "belief-entropy-stackelberg"));
    out.push(above("stackelberg", "bait-adapt"));
    out.push(above("bait-trust", "bait-adapt"));
    out.push(above("bait-adapt", "bait-infl"));
    out.push(above("bait-adapt", "belief-entropy-stackelberg"));
    out.push(same("transparent-assertive", "bait-trust"));
    out.push(above("transparent-assertive", "bait-infl"));
    // Collisions.
    let collisions: usize = summary.controllers.values().map(|c| c.collisions).sum();
    out.push(Finding {
        claim: "no collision".into(),
        paper: "—".into(),
        ours: format!("{collisions} in all controllers' episodes"),
        verdict: Verdict::of(collisions == 0),
    });
    // Magnitudes.
    let gap = c("bait-trust")
        .zip(c("bait-infl"))
        .map(|(t, i)| t.lane_progress_total.mean - i.lane_progress_total.mean);
    out.push(Finding {
        claim: "bait-trust − bait-infl ≥ 300".into(),
        paper: format!("{:.0}", paper::LANE_PROGRESS[0].1 - paper::LANE_PROGRESS[1].1),
        ours: gap.map_or("—".into(), |g| format!("{g:.0}")),
        verdict: gap.map_or(Verdict::NotRun, |g| Verdict::of(g >= 300.0)),
    });
    out.push(Finding {
        claim: "RM-ANOVA F ≥ 100".into(),
        paper: format!("{:.2}", paper::ANOVA_F),
        ours: stats
            .rm_anova
            .as_ref()
            .map_or(UNDEFINED.into(), |a| format!("{:.2}", a.f)),
        verdict: stats
            .rm_anova
            .as_ref()
            .map_or(Verdict::Undefined, |a| Verdict::of(a.f >= 100.0)),
    });
    // Mechanism: the static policies are read as yielding and exploited, the influencing
    // ones keep the merge. Each is about the late episodes against the early ones, so the
    // data cannot decide it when the two windows overlap.
    let episodes = run_episodes(summary);
    let (early, late) = (window_text(episodes, false), window_text(episodes, true));
    let (early_named, late_named) = (window_named(episodes, false), window_named(episodes, true));
    let overlap = (episodes < 2 * WINDOW).then(|| {
        format!(
            "{UNDECIDED}: episodes {early} and {late} overlap ({} episodes needed)",
            2 * WINDOW
        )
    });
    // A mechanism finding on what was measured (as shown, whether it holds; None when the
    // controller did not run).
    let mechanism = |claim: String, paper: &str, measured: Option<(String, bool)>| Finding {
        claim,
        paper: paper.into(),
        verdict: match (&measured, &overlap) {
            (None, _) => Verdict::NotRun,
            (Some(_), Some(_)) => Verdict::Undecided,
            (Some((_, holds)), None) => Verdict::of(*holds),
        },
        ours: match (measured, &overlap) {
            (None, _) => "—".into(),
            (Some(_), Some(why)) => why.clone(),
            (Some((shown, _)), None) => shown,
        },
    };
    for n in ["stackelberg", "bait-trust"] {
        let phi = c(n)
            .and_then(|c| c.phi_gt_end_per_episode.as_ref())
            .map(|v| five(v, true));
        out.push(mechanism(
            format!("{n}: the human believes the robot yields (mean φ^GT at the end of {late_named} > 0.6)"),
            "\"the human becomes assertive upon perceiving that the robot will yield\"",
            phi.map(|p| (format!("{p:.2}"), p > 0.6)),
        ));
        let merge = c(n).map(|c| {
            (
                five(&c.merge_success_per_episode, false),
                five(&c.merge_success_per_episode, true),
            )
        });
        out.push(mechanism(
            format!("{n}: merge success falls by ≥ 0.15 from {early_named} to {late}"),
            "secures the merge early, then the human exploits it",
            merge.map(|(e, l)| (format!("{e:.2} → {l:.2}"), e - l >= 0.15)),
        ));
    }
    for n in ["bait-infl", "belief-entropy-stackelberg"] {
        let merge = c(n).map(|c| five(&c.merge_success_per_episode, true));
        out.push(mechanism(
            format!("{n}: influence holds (merge success in {late_named} ≥ 0.6)"),
            "maintains influence",
            merge.map(|l| (format!("{l:.2}"), l >= 0.6)),
        ));
    }
    // Estimation (Table I).
    for n in ["bait-trust", "bait-infl", "bait-adapt"] {
        let row = paper::table1_row(n);
        for (k, label, col, ok) in [
            (
                "phi_mse",
                "φ MSE ≤ 0.06",
                1,
                (|v: f64| v <= 0.06) as fn(f64) -> bool,
            ),
            ("z_cos", "z cos ≥ 0.93", 3, |v| v >= 0.93),
            ("ade_h", "H-ADE ≤ 0.7", 5, |v| v <= 0.7),
        ] {
            // None: the controller did not run; Some(None): no step of it defines the metric.
            let v = c(n).map(|c| c.table1.get(k).map(|v| v.mean));
            out.push(Finding {
                claim: format!("{n}: {label}"),
                paper: row.map_or("—".into(), |r| format!("{:.2}", r[col].0)),
                ours: match v {
                    None => "—".into(),
                    Some(None) => format!("{UNDECIDED}: no step has a value (n = 0)"),
                    Some(Some(v)) => format!("{v:.3}"),
                },
                verdict: match v {
                    None => Verdict::NotRun,
                    Some(None) => Verdict::Undecided,
                    Some(Some(v)) => Verdict::of(ok(v)),
                },
            });
        }
    }
    out
}

/// The ANOVA and the Bonferroni-corrected post-hoc tests of `stats` into `s`.
fn render_tests(s: &mut String, stats: &Stats) {
    let _ = writeln!(s, "## Repeated-measures ANOVA ({})\n", stats.dependent_variable);
    if let Some(a) = &stats.rm_anova {
        let _ = writeln!(
            s,
            "Conditions: {}. F({:.0}, {:.0}) = {:.2}, p {}, partial η² = {:.3}; Greenhouse–Geisser ε = {:.3}, \
             corrected p {}. Paper: F = {:.2}, p < 0.001.\n",
            stats.conditions.join(", "),
            a.df1,
            a.df2,
            a.f,
            p_text(a.p),
            a.partial_eta_sq,
            a.epsilon_gg,
            p_text(a.p_gg),
            paper::ANOVA_F
        );
    }
    if !stats.undefined.is_empty() {
        let _ = writeln!(
            s,
            "Undefined for these data (left out below; the findings that need them are marked undefined):\n"
        );
        for u in &stats.undefined {
            let _ = writeln!(s, "- {}: {}", u.test, u.reason);
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(
        s,
        "Bonferroni-corrected paired t-tests (m: the tests the correction counts; the pairs of \
         the ANOVA's conditions are one family, the ablation pairs another):\n"
    );
    let _ = writeln!(s, "| a | b | mean a − b | t | p (Bonferroni) | m |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    // The families as the tests were corrected: every pair of the ANOVA's conditions (its
    // undefined pairs included) and the ablation's pairs against bait-trust and bait-infl.
    let k = stats.conditions.len();
    for (family, m) in [
        (&stats.posthoc, k * k.saturating_sub(1) / 2),
        (&stats.ablation, crate::reproduce::ABLATION_PAIRS),
    ] {
        for t in family {
            let _ = writeln!(
                s,
                "| {} | {} | {:.1} | {:.2} | {} | {m} |",
                t.a,
                t.b,
                t.mean_diff,
                t.t,
                p_text(t.p_bonferroni)
            );
        }
    }
}

/// Renders the report, controllers in `order`; figure paths are made relative to `out`.
pub fn render_report(
    cfg: &Config,
    summary: &Summary,
    stats: &Stats,
    figures: &[PathBuf],
    out: &Path,
    order: &[&str],
) -> String {
    let mut s = String::new();
    let e = &cfg.experiment;
    let _ = writeln!(s, "# BAIT: reproduction of the simulation experiment\n");
    let _ = writeln!(
        s,
        "{} trials × {} episodes × {} steps per controller, seed {}, K = {}, H = {}, N_φ = {}, N_z = {}. \
         Generated by `bait reproduce`; the configuration is `config.toml` beside this file.\n",
        e.trials,
        e.episodes,
        e.steps,
        e.seed,
        cfg.planner.samples,
        cfg.planner.horizon,
        cfg.filter.n_phi,
        cfg.filter.n_z
    );

    let found = findings(summary, stats);
    let n_ok = found.iter().filter(|f| f.verdict == Verdict::Reproduced).count();
    let _ = writeln!(
        s,
        "## Findings of paper §V: {n_ok} of {} reproduced\n",
        found.len()
    );
    let _ = writeln!(s, "| finding | paper | ours | reproduced |");
    let _ = writeln!(s, "|---|---|---|---|");
    for f in &found {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            f.claim,
            f.paper,
            f.ours,
            f.verdict.text()
        );
    }
    let _ = writeln!(s);

    let _ = writeln!(s, "## Task performance: total human lane progress per trial\n");
    let episodes = run_episodes(summary);
    let (early, late) = (window_text(episodes, false), window_text(episodes, true));
    let _ = writeln!(
        s,
        "| controller | ours: mean ± SE | paper | merge success | collisions | progress eps {early} | eps {late} | merge eps {early} → {late} | φ^GT at episode end, {early} → {late} |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (name, c) in ordered(&summary.controllers, order) {
        let paper = paper::LANE_PROGRESS
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, m, se)| se.map_or(format!("{m:.2}"), |se| format!("{m:.2} ± {se:.2}")))
            .unwrap_or_else(|| "—".into());
        let early = five(&c.lane_progress_per_episode, false);
        let late = five(&c.lane_progress_per_episode, true);
        let merge = &c.merge_success_per_episode;
        let phi = c.phi_gt_end_per_episode.as_ref().map_or("—".into(), |v| {
            format!("{:.2} → {:.2}", five(v, false), five(v, true))
        });
        let _ = writeln!(
            s,
            "| {name} | {:.1} ± {:.1} | {paper} | {:.3} | {} | {early:.1} | {late:.1} | {:.2} → {:.2} | {phi} |",
            c.lane_progress_total.mean,
            c.lane_progress_total.se,
            c.merge_success_rate,
            c.collisions,
            five(merge, false),
            five(merge, true)
        );
    }
    let mut ranking: Vec<(&String, f64)> = summary
        .controllers
        .iter()
        .map(|(n, c)| (n, c.lane_progress_total.mean))
        .collect();
    ranking.sort_by(|a, b| b.1.total_cmp(&a.1));
    let ours: Vec<String> = ranking.iter().map(|(n, m)| format!("{n} ({m:.0})")).collect();
    let _ = writeln!(
        s,
        "\nOrdering, ours: {}.  \nPaper (H1): {}.\n",
        ours.join(" > "),
        paper::H1_ORDER
    );

    render_tests(&mut s, stats);

    let _ = writeln!(
        s,
        "\n## Table I: estimation and prediction, step-wise mean (std)\n"
    );
    let _ = writeln!(
        s,
        "| controller | source | φ BCE | φ MSE | z MSE | z cos | 1-ADE | H-ADE | H-FDE |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (name, c) in ordered(&summary.controllers, order) {
        let cells: Vec<String> = TABLE1_METRICS
            .iter()
            .map(|m| {
                c.table1
                    .get(*m)
                    .map_or("—".into(), |v| format!("{:.3} ({:.3})", v.mean, v.std))
            })
            .collect();
        let _ = writeln!(s, "| {name} | ours | {} |", cells.join(" | "));
        if let Some(row) = paper::table1_row(name) {
            let cells: Vec<String> = row.iter().map(|(m, sd)| format!("{m:.3} ({sd:.3})")).collect();
            let _ = writeln!(s, "| {name} | paper | {} |", cells.join(" | "));
        }
    }

    let _ = writeln!(
        s,
        "\nThe wall time of the control steps on this machine is in `timing.md` beside this \
         file: it is the one output that differs from run to run.\n"
    );

    let _ = writeln!(s, "\n## Figures\n");
    for f in figures
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
    {
        let rel = f.strip_prefix(out).unwrap_or(f);
        let stem = f
            .file_stem()
            .map(|x| x.to_string_lossy().into_owned())
            .unwrap_or_default();
        let _ = writeln!(s, "![{stem}]({})\n", rel.display());
    }
    s
}

/// Renders `timing.md`: the wall time of a control step of each controller (filter plus
/// planner, median and p99, on this machine) against the paper's 110 ms, controllers in `order`.
pub fn render_timing(cfg: &Config, timing: &Timing, order: &[&str]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Timing per control step (filter + planner, this machine)\n");
    let _ = writeln!(
        s,
        "K = {}, H = {}, N_φ = {}, N_z = {}. Wall-clock times: they differ from run to run, \
         unlike every other output of `bait reproduce`.\n",
        cfg.planner.samples, cfg.planner.horizon, cfg.filter.n_phi, cfg.filter.n_z
    );
    let _ = writeln!(
        s,
        "| controller | median (ms) | p99 (ms) | filter median | plan median | paper 110 ms ÷ median |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for (name, c) in ordered(&timing.controllers, order) {
        let t = &c.step_time_ms;
        let ratio = if t.median > 0.0 {
            paper::STEP_TIME_S * 1e3 / t.median
        } else {
            f64::INFINITY
        };
        let _ = writeln!(
            s,
            "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {ratio:.0}× |",
            t.median, t.p99, c.filter_time_ms.median, c.plan_time_ms.median
        );
    }
    let _ = writeln!(s, "\n![timing](figures/timing.png)");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reproduce::UndefinedTest;
    use crate::reproduce::ANOVA_CONTROLLERS;

    #[test]
    fn a_p_value_beside_alpha_is_shown_to_the_digit_that_decides_it() {
        assert_eq!(p_relation(0.0504), "p = 0.0504");
        assert_eq!(p_relation(0.0496), "p = 0.0496");
        assert_eq!(p_relation(0.123), "p = 0.123");
        assert_eq!(p_text(0.0004), "< 0.001");
        assert_eq!(p_text(0.057), "0.057");
    }
    use crate::stats::{bonferroni, pairwise_paired_t, rm_anova, LongTable};
    use crate::summary::{ControllerSummary, MeanSe};

    /// A controller summary of `episodes` episodes with the given totals' mean, and per-episode
    /// merge success and end-of-episode φ^GT at the first value in the first half of the
    /// episodes, at the second in the second half.
    fn controller(episodes: usize, mean: f64, merge: [f64; 2], phi: [f64; 2]) -> ControllerSummary {
        let series = |v: [f64; 2]| {
            (0..episodes)
                .map(|e| if e < episodes / 2 { v[0] } else { v[1] })
                .collect()
        };
        let table1 = [("phi_mse", 0.03), ("z_cos", 0.95), ("ade_h", 0.6)]
            .into_iter()
            .map(|(k, v)| {
                (
                    k.to_string(),
                    crate::metrics::MeanStd {
                        mean: v,
                        std: 0.0,
                        n: 1,
                    },
                )
            })
            .collect();
        ControllerSummary {
            trials: 8,
            episodes,
            lane_progress_total: MeanSe { mean, se: 1.0 },
            lane_progress_per_episode: vec![mean / episodes as f64; episodes],
            merge_success_rate: 0.5,
            merge_success_per_episode: series(merge),
            collisions: 0,
            phi_gt_end_per_episode: Some(series(phi)),
            beta_per_episode: None,
            table1,
        }
    }

    /// Stats over 8 subjects whose totals are `means` plus a per-subject offset and noise.
    fn stats(means: &[(&str, f64)]) -> Stats {
        let values: Vec<Vec<f64>> = (0..8)
            .map(|s| {
                ANOVA_CONTROLLERS
                    .iter()
                    .enumerate()
                    .map(|(i, n)| {
                        let m = means.iter().find(|(c, _)| *c == n.name()).map_or(0.0, |x| x.1);
                        m + 10.0 * s as f64 + (((s * 7 + i * 3) * (s + i + 1)) % 11) as f64
                    })
                    .collect()
            })
            .collect();
        let subjects = (0..8).map(|s| format!("s{s}")).collect();
        let conditions = ANOVA_CONTROLLERS.iter().map(|k| k.name().to_string()).collect();
        let table = LongTable::from_matrix(subjects, conditions, values.clone()).unwrap();
        let ta = |name: &str| means.iter().find(|(c, _)| *c == name).map_or(0.0, |x| x.1);
        let ablation = ["bait-trust", "bait-infl"]
            .iter()
            .map(|&a| {
                let rows = (0..8)
                    .map(|s| {
                        vec![
                            ta(a) + 10.0 * s as f64,
                            ta(ABLATION_NAME) + 10.0 * s as f64 + (s % 3) as f64,
                        ]
                    })
                    .collect();
                let pair = LongTable::from_matrix(
                    (0..8).map(|s| format!("s{s}")).collect(),
                    vec![a.to_string(), ABLATION_NAME.to_string()],
                    rows,
                )
                .unwrap();
                let mut t = pairwise_paired_t(&pair).unwrap().remove(0);
                t.p_bonferroni = bonferroni(t.p, 2);
                t
            })
            .collect();
        Stats {
            dependent_variable: "total".into(),
            conditions: table.conditions.clone(),
            rm_anova: Some(rm_anova(&table).unwrap()),
            posthoc: pairwise_paired_t(&table).unwrap(),
            ablation,
            undefined: Vec::new(),
        }
    }

    const ABLATION_NAME: &str = crate::reproduce::ABLATION.name();

    /// Trial means in the paper's pattern (H1).
    const PAPERLIKE: [(&str, f64); 6] = [
        ("stackelberg", 2000.0),
        ("bait-trust", 2000.5),
        ("bait-adapt", 1800.0),
        ("bait-infl", 1600.0),
        ("belief-entropy-stackelberg", 1600.5),
        (ABLATION_NAME, 2000.2),
    ];

    /// The summary of runs of `episodes` episodes with trial means `means` and the paper's
    /// mechanism: the static policies exploited (merge success falls, φ^GT rises), the
    /// influencing ones holding the merge.
    fn summary_of(means: &[(&str, f64)], episodes: usize) -> Summary {
        let exploited = ([0.8, 0.4], [0.5, 0.9]);
        let holds = ([0.7, 0.8], [0.5, 0.5]);
        Summary {
            controllers: means
                .iter()
                .map(|&(n, m)| {
                    let (merge, phi) = if n == "bait-infl" || n == "belief-entropy-stackelberg" {
                        holds
                    } else {
                        exploited
                    };
                    (n.to_string(), controller(episodes, m, merge, phi))
                })
                .collect(),
        }
    }

    /// The report of `summary` with `stats`, no figures.
    fn report_of(summary: &Summary, stats: &Stats) -> String {
        render_report(&Config::default(), summary, stats, &[], Path::new("out"), &[])
    }

    #[test]
    fn findings_report_the_paper_pattern_as_reproduced_and_a_broken_one_as_not() {
        let paperlike = PAPERLIKE;
        let summary = |means: &[(&str, f64)]| summary_of(means, 20);
        let found = findings(&summary(&paperlike), &stats(&paperlike));
        let failed: Vec<_> = found
            .iter()
            .filter(|f| f.verdict != Verdict::Reproduced)
            .collect();
        assert!(failed.is_empty(), "{failed:#?}");
        assert!(found.iter().any(|f| f.claim == "stackelberg ≈ bait-trust"));

        // adapt level with trust: the two "trust > adapt"-style claims fail, nothing else.
        let mut flat = paperlike;
        flat[2].1 = 2000.0;
        let found = findings(&summary(&flat), &stats(&flat));
        let failed: Vec<&str> = found
            .iter()
            .filter(|f| f.verdict != Verdict::Reproduced)
            .map(|f| f.claim.as_str())
            .collect();
        assert_eq!(failed, ["stackelberg > bait-adapt", "bait-trust > bait-adapt"]);

        // An undefined ANOVA and an undefined pair: those claims are undecided and say so;
        // every other claim is still decided.
        let mut some_undefined = stats(&paperlike);
        some_undefined.rm_anova = None;
        some_undefined
            .posthoc
            .retain(|t| !(t.a == "stackelberg" && t.b == "bait-trust"));
        for test in ["rm_anova", "stackelberg vs bait-trust"] {
            some_undefined.undefined.push(UndefinedTest {
                test: test.into(),
                reason: "undefined because all paired differences are equal".into(),
            });
        }
        let found = findings(&summary(&paperlike), &some_undefined);
        let undecided: Vec<(&str, &str)> = found
            .iter()
            .filter(|f| f.verdict == Verdict::Undefined)
            .map(|f| (f.claim.as_str(), f.ours.as_str()))
            .collect();
        assert_eq!(
            undecided,
            [
                ("stackelberg ≈ bait-trust", UNDEFINED),
                ("RM-ANOVA F ≥ 100", UNDEFINED)
            ]
        );
        assert!(found
            .iter()
            .filter(|f| f.verdict.is_decided())
            .all(|f| f.verdict == Verdict::Reproduced));
    }

    #[test]
    fn the_paired_tests_say_which_family_each_was_corrected_in() {
        // The post-hoc pairs (over 10, an undefined pair still counted) and the ablation's
        // (over 2) were listed as one table of "Bonferroni-corrected" tests.
        let mut tests = stats(&PAPERLIKE);
        tests
            .posthoc
            .retain(|t| !(t.a == "stackelberg" && t.b == "bait-trust"));
        let report = report_of(&summary_of(&PAPERLIKE, 20), &tests);
        let rows: Vec<&str> = report
            .lines()
            .skip_while(|l| !l.starts_with("| a | b | mean a − b | t | p (Bonferroni) | m |"))
            .skip(2)
            .take_while(|l| l.starts_with('|'))
            .collect();
        assert_eq!(rows.len(), 9 + tests.ablation.len(), "{report}");
        assert!(!tests.ablation.is_empty());
        assert!(rows[..9].iter().all(|r| r.ends_with("| 10 |")), "{rows:#?}");
        assert!(rows[9..].iter().all(|r| r.ends_with("| 2 |")), "{rows:#?}");
    }

    /// The claims of `findings` that are not reproduced.
    fn failing(summary: &Summary, stats: &Stats) -> Vec<String> {
        findings(summary, stats)
            .into_iter()
            .filter(|f| f.verdict != Verdict::Reproduced)
            .map(|f| f.claim)
            .collect()
    }

    #[test]
    fn each_claim_fails_alone_just_beyond_its_threshold() {
        let paper = || summary_of(&PAPERLIKE, 20);
        let tests = stats(&PAPERLIKE);
        let set = |s: &mut Summary, n: &str, f: &dyn Fn(&mut ControllerSummary)| {
            f(s.controllers.get_mut(n).unwrap());
        };
        let late = |v: &mut Vec<f64>, x: f64| v[10..].fill(x);
        let table1 = |c: &mut ControllerSummary, k: &str, v: f64| c.table1.get_mut(k).unwrap().mean = v;
        type Change = Box<dyn Fn(&mut Summary, &mut Stats)>;
        let cases: Vec<(Change, Vec<&str>)> = vec![
            // A relation reversed, significantly: "above" needs the sign, not only p.
            (
                Box::new(|s, t| {
                    let mut means = PAPERLIKE;
                    means[2].1 = 1500.0;
                    *t = stats(&means);
                    *s = summary_of(&means, 20);
                }),
                vec!["bait-adapt > bait-infl", "bait-adapt > belief-entropy-stackelberg"],
            ),
            // Two controllers apart that should be level.
            (
                Box::new(|s, t| {
                    let mut means = PAPERLIKE;
                    means[0].1 = 2100.0;
                    *t = stats(&means);
                    *s = summary_of(&means, 20);
                }),
                vec!["stackelberg ≈ bait-trust"],
            ),
            (
                Box::new(move |s, _| set(s, "bait-infl", &|c| c.collisions = 1)),
                vec!["no collision"],
            ),
            // trust − infl = 299 in the summary's totals (the tests unchanged).
            (
                Box::new(move |s, _| set(s, "bait-infl", &|c| c.lane_progress_total.mean = 2000.5 - 299.0)),
                vec!["bait-trust − bait-infl ≥ 300"],
            ),
            (
                Box::new(|_, t| t.rm_anova.as_mut().unwrap().f = 99.99),
                vec!["RM-ANOVA F ≥ 100"],
            ),
            (
                Box::new(move |s, _| {
                    set(s, "stackelberg", &|c| late(c.phi_gt_end_per_episode.as_mut().unwrap(), 0.6))
                }),
                vec!["stackelberg: the human believes the robot yields (mean φ^GT at the end of episodes 16–20 > 0.6)"],
            ),
            (
                Box::new(move |s, _| set(s, "bait-trust", &|c| late(&mut c.merge_success_per_episode, 0.66))),
                vec!["bait-trust: merge success falls by ≥ 0.15 from episodes 1–5 to 16–20"],
            ),
            (
                Box::new(move |s, _| {
                    set(s, "belief-entropy-stackelberg", &|c| late(&mut c.merge_success_per_episode, 0.59))
                }),
                vec!["belief-entropy-stackelberg: influence holds (merge success in episodes 16–20 ≥ 0.6)"],
            ),
            (
                Box::new(move |s, _| set(s, "bait-trust", &|c| table1(c, "phi_mse", 0.061))),
                vec!["bait-trust: φ MSE ≤ 0.06"],
            ),
            (
                Box::new(move |s, _| set(s, "bait-infl", &|c| table1(c, "z_cos", 0.929))),
                vec!["bait-infl: z cos ≥ 0.93"],
            ),
            (
                Box::new(move |s, _| set(s, "bait-adapt", &|c| table1(c, "ade_h", 0.701))),
                vec!["bait-adapt: H-ADE ≤ 0.7"],
            ),
        ];
        assert!(failing(&paper(), &tests).is_empty());
        for (change, expected) in cases {
            let (mut s, mut t) = (paper(), tests.clone());
            change(&mut s, &mut t);
            assert_eq!(failing(&s, &t), expected);
        }
        // At the thresholds themselves the claims hold (≥ and ≤ are inclusive).
        let mut s = paper();
        set(&mut s, "bait-infl", &|c| {
            c.lane_progress_total.mean = 2000.5 - 300.0
        });
        set(&mut s, "bait-trust", &|c| table1(c, "phi_mse", 0.06));
        set(&mut s, "bait-infl", &|c| {
            late(&mut c.merge_success_per_episode, 0.6)
        });
        let mut t = tests.clone();
        t.rm_anova.as_mut().unwrap().f = 100.0;
        assert!(failing(&s, &t).is_empty(), "{:?}", failing(&s, &t));
    }

    #[test]
    fn a_claim_on_a_controller_that_did_not_run_is_marked_not_run() {
        // A run without bait-adapt: each claim on it is neither reproduced nor failed.
        let ran: Vec<(&str, f64)> = PAPERLIKE
            .iter()
            .copied()
            .filter(|(n, _)| *n != "bait-adapt")
            .collect();
        let summary = summary_of(&ran, 20);
        let mut stats = stats(&ran);
        stats
            .posthoc
            .retain(|t| t.a != "bait-adapt" && t.b != "bait-adapt");
        let found = findings(&summary, &stats);
        let not_run: Vec<&str> = found
            .iter()
            .filter(|f| f.verdict == Verdict::NotRun)
            .map(|f| f.claim.as_str())
            .collect();
        assert_eq!(
            not_run,
            [
                "stackelberg > bait-adapt",
                "bait-trust > bait-adapt",
                "bait-adapt > bait-infl",
                "bait-adapt > belief-entropy-stackelberg",
                "bait-adapt: φ MSE ≤ 0.06",
                "bait-adapt: z cos ≥ 0.93",
                "bait-adapt: H-ADE ≤ 0.7",
            ]
        );
        assert!(found
            .iter()
            .all(|f| f.verdict == Verdict::Reproduced || f.verdict == Verdict::NotRun));
        let report = report_of(&summary, &stats);
        assert!(
            report.contains("| stackelberg > bait-adapt | p < 0.001 | — | — (not run) |"),
            "{report}"
        );
    }

    #[test]
    fn a_table1_metric_no_step_defines_leaves_its_finding_undecided() {
        // Episodes shorter than the planner horizon: no step scores H-ADE. It once read
        // 0.000, and "bait-trust: H-ADE ≤ 0.7" was reproduced.
        let stats = stats(&PAPERLIKE);
        let mut summary = summary_of(&PAPERLIKE, 20);
        let trust = summary.controllers.get_mut("bait-trust").unwrap();
        trust.table1.remove("ade_h");
        let found = findings(&summary, &stats);
        let undecided: Vec<(&str, &str)> = found
            .iter()
            .filter(|f| f.verdict != Verdict::Reproduced)
            .map(|f| (f.claim.as_str(), f.ours.as_str()))
            .collect();
        let why = "undecided: no step has a value (n = 0)";
        assert_eq!(undecided, [("bait-trust: H-ADE ≤ 0.7", why)]);
        assert!(found
            .iter()
            .all(|f| f.verdict.is_decided() || (f.verdict, f.ours.as_str()) == (Verdict::Undecided, why)));
        let report = report_of(&summary, &stats);
        assert!(
            report.contains(&format!(
                "| bait-trust: H-ADE ≤ 0.7 | 0.53 | {why} | — (undecided) |"
            )),
            "{report}"
        );
        let row = report
            .lines()
            .find(|l| l.starts_with("| bait-trust | ours |"))
            .unwrap();
        let h_ade = row.split('|').map(str::trim).nth(8);
        assert_eq!(h_ade, Some("—"), "{row}");
    }

    #[test]
    fn the_early_and_late_windows_are_the_runs_and_overlapping_ones_decide_nothing() {
        // A 2-episode run once compared "episodes 1–5" with "16–20", both its two episodes,
        // and found the human believing the robot yields.
        let stats = stats(&PAPERLIKE);
        let windowed = |episodes: usize| -> Vec<Finding> {
            findings(&summary_of(&PAPERLIKE, episodes), &stats)
                .into_iter()
                .filter(|f| f.claim.contains("episodes"))
                .collect()
        };
        let header = |episodes: usize| -> String {
            let report = report_of(&summary_of(&PAPERLIKE, episodes), &stats);
            report
                .lines()
                .find(|l| l.starts_with("| controller | ours: mean ± SE |"))
                .unwrap()
                .to_string()
        };
        // 20 episodes: the windows and the text as ever, every finding decided.
        let found = windowed(20);
        let claims: Vec<&str> = found.iter().map(|f| f.claim.as_str()).collect();
        assert_eq!(
            claims,
            [
                "stackelberg: the human believes the robot yields (mean φ^GT at the end of episodes 16–20 > 0.6)",
                "stackelberg: merge success falls by ≥ 0.15 from episodes 1–5 to 16–20",
                "bait-trust: the human believes the robot yields (mean φ^GT at the end of episodes 16–20 > 0.6)",
                "bait-trust: merge success falls by ≥ 0.15 from episodes 1–5 to 16–20",
                "bait-infl: influence holds (merge success in episodes 16–20 ≥ 0.6)",
                "belief-entropy-stackelberg: influence holds (merge success in episodes 16–20 ≥ 0.6)",
            ]
        );
        assert!(
            found.iter().all(|f| f.verdict == Verdict::Reproduced),
            "{found:#?}"
        );
        assert_eq!(
            header(20),
            "| controller | ours: mean ± SE | paper | merge success | collisions | progress eps 1–5 | eps 16–20 | merge eps 1–5 → 16–20 | φ^GT at episode end, 1–5 → 16–20 |"
        );
        // 10 and 12 episodes: the windows are apart, named as they are, and decide.
        for (episodes, late) in [(10, "6–10"), (12, "8–12")] {
            let found = windowed(episodes);
            assert_eq!(found.len(), 6);
            assert!(
                found.iter().all(|f| f.verdict == Verdict::Reproduced),
                "{found:#?}"
            );
            assert!(found[1].claim.ends_with(&format!("from episodes 1–5 to {late}")));
            assert!(header(episodes).contains(&format!("merge eps 1–5 → {late}")));
        }
        // 2 and 9 episodes: the windows overlap; every finding on them is undecided and says
        // why, whatever the values (with 2 episodes φ^GT's mean is 0.7, above 0.6).
        for (episodes, early, late) in [(2, "1–2", "1–2"), (9, "1–5", "5–9")] {
            let found = windowed(episodes);
            assert_eq!(found.len(), 6);
            let why = format!("undecided: episodes {early} and {late} overlap (10 episodes needed)");
            for f in &found {
                assert_eq!(
                    (f.verdict, f.ours.as_str()),
                    (Verdict::Undecided, why.as_str()),
                    "{f:#?}"
                );
            }
            assert_eq!(
                found[1].claim,
                format!("stackelberg: merge success falls by ≥ 0.15 from episodes {early} to {late}")
            );
            assert!(header(episodes).contains(&format!(
                "| progress eps {early} | eps {late} | merge eps {early} → {late} | φ^GT at episode end, {early} → {late} |"
            )));
            let report = report_of(&summary_of(&PAPERLIKE, episodes), &stats);
            assert!(
                report.contains(&format!(
                    "| bait-infl: influence holds (merge success in episodes {late} ≥ 0.6) | maintains influence | {why} | — (undecided) |"
                )),
                "{report}"
            );
            assert_eq!(report.matches("— (undecided)").count(), 6, "{report}");
        }
    }

    #[test]
    fn early_and_late_means_take_five_episodes() {
        let v: Vec<f64> = (0..20).map(f64::from).collect();
        assert_eq!(five(&v, false), 2.0);
        assert_eq!(five(&v, true), 17.0);
        assert_eq!(five(&v[..3], true), 1.0);
        assert!(five(&[], true).is_nan());
        let texts = |n: usize| (window_text(n, false), window_text(n, true));
        assert_eq!(texts(20), ("1–5".into(), "16–20".into()));
        assert_eq!(texts(7), ("1–5".into(), "3–7".into()));
        assert_eq!(texts(2), ("1–2".into(), "1–2".into()));
        assert_eq!(texts(1), ("1".into(), "1".into()));
        assert_eq!(window_named(20, true), "episodes 16–20");
        assert_eq!(window_named(1, true), "episode 1");
    }
}
