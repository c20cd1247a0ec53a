//! The paper's §VI on an exported user study (`bait study analyze`).
//!
//! * **Lane progress:** the total per participant and condition (mean ± SE), per episode;
//!   Friedman across the conditions with Bonferroni-corrected Wilcoxon signed-rank post-hoc
//!   tests (α = 0.05 / 3), and the repeated-measures ANOVA with Bonferroni paired t-tests as
//!   in §V.
//! * **Likert, per item:** medians per condition, Friedman χ²(k − 1) and pairwise Wilcoxon
//!   with Bonferroni. Discomfort is analysed reverse-coded (8 − rating); its consistency with
//!   comfort is Spearman's ρ over every participant × condition.
//! * **In-person Table I:** the filter's recorded estimates against the pseudo-labels of
//!   eq. pseudo_label ([`crate::label`]), per condition (and against the ground truth for
//!   simulated participants).
//!
//! Incomplete data is analysed with what is complete: each analysis uses the participants
//! complete for it, and every one left out is listed with the reason ([`data::Exclusion`]).
//! Outputs: `report.md`, `stats.json` (the fixed schema of [`stats_json`]), `details.json`
//! (everything else), `labels.csv` and the figures.

pub mod data;
pub mod report;

pub use data::{Exclusion, Study, StudyError};

use crate::label::{
    label_records, with_labels_as_estimate, with_labels_as_truth, write_labels, LabelConfig, Labelling,
};
use crate::metrics::{table1_defined, MeanStd, TABLE1_METRICS};
use crate::records::{write_atomic, StepRecord};
use crate::stats::{
    friedman, pairwise_paired_t, pairwise_wilcoxon, rm_anova, spearman, Friedman, LongTable, PairwiseT,
    PairwiseWilcoxon, RmAnova, Spearman, StatsError,
};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The four Likert items, in the paper's order.
pub const LIKERT_ITEMS: [&str; 4] = ["comfort", "discomfort", "trust", "anticipation"];
/// The item analysed reverse-coded.
pub const REVERSE_CODED: &str = "discomfort";
/// The optional reverse-coded copy of it in `likert.csv`.
pub const REVERSED_ITEM: &str = "discomfort_reversed";
/// Points of the Likert scale *\[paper: 7\]*.
pub const LIKERT_POINTS: u8 = 7;

/// A statistic, or why it could not be computed.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Computed<T> {
    /// The result.
    Value(T),
    /// Why there is none (too few participants, zero variance, fewer than 3 conditions …).
    NotComputed(String),
}

impl<T> Computed<T> {
    /// The result, if any.
    pub fn value(&self) -> Option<&T> {
        match self {
            Computed::Value(v) => Some(v),
            Computed::NotComputed(_) => None,
        }
    }
}

impl<T> From<Result<T, StatsError>> for Computed<T> {
    fn from(r: Result<T, StatsError>) -> Self {
        match r {
            Ok(v) => Computed::Value(v),
            Err(e) => Computed::NotComputed(e.to_string()),
        }
    }
}

/// Lane progress across conditions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LaneProgress {
    /// Conditions with records.
    pub conditions: Vec<String>,
    /// Participants analysed.
    pub participants: Vec<String>,
    /// Total per participant, per condition: mean, std, n.
    pub totals: BTreeMap<String, MeanStd>,
    /// Per condition, per episode index: mean, std, n over participants.
    pub per_episode: BTreeMap<String, Vec<MeanStd>>,
    /// Friedman test on the totals.
    pub friedman: Computed<Friedman>,
    /// Pairwise Wilcoxon signed-rank tests on the totals (Bonferroni).
    pub wilcoxon: Computed<Vec<PairwiseWilcoxon>>,
    /// Repeated-measures ANOVA on the totals.
    pub rm_anova: Computed<RmAnova>,
    /// Pairwise paired t-tests on the totals (Bonferroni).
    pub paired_t: Computed<Vec<PairwiseT>>,
}

/// One Likert item across conditions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LikertItem {
    /// Conditions with ratings.
    pub conditions: Vec<String>,
    /// Participants analysed.
    pub participants: Vec<String>,
    /// Median per condition, as analysed (discomfort reverse-coded).
    pub median: BTreeMap<String, f64>,
    /// Median per condition of the ratings as given (discomfort raw).
    pub median_raw: BTreeMap<String, f64>,
    /// Counts of each scale point 1…7 per condition, as analysed.
    pub counts: BTreeMap<String, Vec<usize>>,
    /// Friedman test.
    pub friedman: Computed<Friedman>,
    /// Pairwise Wilcoxon signed-rank tests (Bonferroni).
    pub wilcoxon: Computed<Vec<PairwiseWilcoxon>>,
}

/// In-person Table I of one condition: metric → mean (std), a metric no scored step defines
/// left out.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimationTable {
    /// Participants whose steps are scored.
    pub participants: Vec<String>,
    /// The filter against the pseudo-labels.
    pub against_labels: BTreeMap<String, MeanStd>,
    /// The filter against the ground truth (simulated participants only).
    pub against_truth: Option<BTreeMap<String, MeanStd>>,
    /// The pseudo-labels against the ground truth (simulated participants only).
    pub labels_vs_truth: Option<BTreeMap<String, MeanStd>>,
}

/// The whole analysis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyAnalysis {
    /// Conditions, in table order.
    pub conditions: Vec<String>,
    /// Every participant seen.
    pub participants: Vec<String>,
    /// Order of conditions per participant.
    pub orders: BTreeMap<String, Vec<String>>,
    /// Episodes expected per participant and condition.
    pub expected_episodes: usize,
    /// Problems with the folder that exclude no one.
    pub notes: Vec<String>,
    /// Every participant left out of an analysis, and why.
    pub exclusions: Vec<Exclusion>,
    /// Lane progress.
    pub lane_progress: LaneProgress,
    /// Likert items by name.
    pub likert: BTreeMap<String, LikertItem>,
    /// Spearman's ρ of comfort and reverse-coded discomfort.
    pub discomfort_consistency: Computed<Spearman>,
    /// In-person Table I per condition.
    pub table1: BTreeMap<String, EstimationTable>,
    /// Pseudo-label sequences solved / converged / rejected.
    pub label_sequences: [usize; 3],
}

fn long_table(
    conditions: &[String],
    values: &BTreeMap<String, BTreeMap<String, f64>>,
) -> Result<LongTable, StatsError> {
    let mut subjects: Vec<String> = values.keys().cloned().collect();
    subjects.sort_by_key(|p| data::participant_key(p));
    let matrix = subjects
        .iter()
        .map(|s| {
            conditions
                .iter()
                .map(|c| values[s].get(c).copied().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    LongTable::from_matrix(subjects, conditions.to_vec(), matrix)
}

/// The median of a sample (mean of the middle two for an even count; NaN when empty).
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

fn lane_progress(study: &Study, exclusions: &mut Vec<Exclusion>) -> LaneProgress {
    let (keep, out) = study.complete_participants("lane progress");
    exclusions.extend(out);
    let n = study.expected_episodes;
    let conditions = study.recorded_conditions();
    let mut totals: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
    let mut per_episode: BTreeMap<String, Vec<MeanStd>> = BTreeMap::new();
    for c in &conditions {
        let kept: Vec<(&String, &Vec<_>)> = keep
            .iter()
            .map(|p| (p, &study.episodes[&(c.clone(), p.clone())]))
            .collect();
        // One slot per episode a kept participant has (at most the expected count, which
        // comes from the folder's configuration and may be any number).
        let longest = kept.iter().map(|(_, eps)| eps.len()).max().unwrap_or(0);
        let mut by_episode: Vec<Vec<f64>> = vec![Vec::new(); n.min(longest)];
        for (p, eps) in kept {
            let total: f64 = eps.iter().take(n).map(|e| e.lane_progress).sum();
            totals.entry(p.clone()).or_default().insert(c.clone(), total);
            for (e, slot) in eps.iter().zip(by_episode.iter_mut()) {
                slot.push(e.lane_progress);
            }
        }
        per_episode.insert(c.clone(), by_episode.iter().map(|v| MeanStd::of(v)).collect());
    }
    let summary = conditions
        .iter()
        .map(|c| {
            let v: Vec<f64> = totals.values().filter_map(|m| m.get(c).copied()).collect();
            (c.clone(), MeanStd::of(&v))
        })
        .collect();
    let table = long_table(&conditions, &totals);
    LaneProgress {
        conditions,
        participants: keep,
        totals: summary,
        per_episode,
        friedman: on(&table, friedman),
        wilcoxon: on(&table, pairwise_wilcoxon),
        rm_anova: on(&table, rm_anova),
        paired_t: on(&table, pairwise_paired_t),
    }
}

/// A test on a table that may itself have failed to build (too few participants …).
fn on<T>(
    table: &Result<LongTable, StatsError>,
    test: fn(&LongTable) -> Result<T, StatsError>,
) -> Computed<T> {
    match table {
        Ok(t) => test(t).into(),
        Err(e) => Computed::NotComputed(e.to_string()),
    }
}

fn likert_item(study: &Study, item: &str, exclusions: &mut Vec<Exclusion>) -> LikertItem {
    let (values, out) = study.item_ratings(item);
    exclusions.extend(out);
    let column = |c: &String| -> Vec<f64> { values.values().filter_map(|m| m.get(c).copied()).collect() };
    let mut median_as_analysed = BTreeMap::new();
    let mut median_raw = BTreeMap::new();
    let mut counts = BTreeMap::new();
    let conditions = study.rated_conditions();
    for c in &conditions {
        let v = column(c);
        let m = median(&v);
        median_as_analysed.insert(c.clone(), m);
        median_raw.insert(
            c.clone(),
            if item == REVERSE_CODED {
                data::reverse(m)
            } else {
                m
            },
        );
        let mut n = vec![0; usize::from(LIKERT_POINTS)];
        for x in v {
            n[x as usize - 1] += 1;
        }
        counts.insert(c.clone(), n);
    }
    let table = long_table(&conditions, &values);
    LikertItem {
        conditions,
        participants: values.keys().cloned().collect(),
        median: median_as_analysed,
        median_raw,
        counts,
        friedman: on(&table, friedman),
        wilcoxon: on(&table, pairwise_wilcoxon),
    }
}

fn consistency(study: &Study) -> Computed<Spearman> {
    let (comfort, _) = study.item_ratings("comfort");
    let (discomfort, _) = study.item_ratings(REVERSE_CODED);
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for (p, m) in &comfort {
        let Some(d) = discomfort.get(p) else { continue };
        for (c, v) in m {
            if let Some(w) = d.get(c) {
                x.push(*v);
                y.push(*w);
            }
        }
    }
    spearman(&x, &y).into()
}

fn estimation_tables(
    study: &Study,
    labels: &Labelling,
    exclusions: &mut Vec<Exclusion>,
) -> BTreeMap<String, EstimationTable> {
    let reports: BTreeMap<(String, String), &crate::label::SequenceReport> = labels
        .reports()
        .map(|r| ((r.condition.clone(), r.trial.to_string()), r))
        .collect();
    let mut out = BTreeMap::new();
    for c in &study.recorded_conditions() {
        let analysis = format!("table I: {c}");
        let mut keep = BTreeSet::new();
        for p in &study.participants {
            let reason = study
                .incomplete(p, c)
                .or_else(|| match reports.get(&(c.clone(), p.clone())) {
                    None => Some("no steps recorded".to_string()),
                    Some(r) if r.steps == 0 => Some(format!("not labelled: {}", r.status)),
                    Some(_) => None,
                });
            match reason {
                None => {
                    keep.insert(p.clone());
                }
                Some(reason) => exclusions.push(Exclusion {
                    participant: p.clone(),
                    analysis: analysis.clone(),
                    reason,
                }),
            }
        }
        let steps: Vec<StepRecord> = study
            .records
            .iter()
            .flat_map(|r| &r.steps)
            .filter(|s| &s.controller == c && keep.contains(&s.trial.to_string()))
            .cloned()
            .collect();
        let truth = steps.iter().any(|s| s.phi_gt.is_some());
        let mut participants: Vec<String> = keep.into_iter().collect();
        participants.sort_by_key(|p| data::participant_key(p));
        out.insert(
            c.clone(),
            EstimationTable {
                participants,
                against_labels: table1_defined(&with_labels_as_truth(&steps, labels)),
                against_truth: truth.then(|| table1_defined(&steps)),
                labels_vs_truth: truth.then(|| table1_defined(&with_labels_as_estimate(&steps, labels))),
            },
        );
    }
    out
}

/// Analyses a study that has been read and labelled.
pub fn analyse(study: &Study, labels: &Labelling) -> StudyAnalysis {
    let mut exclusions = Vec::new();
    let lane = lane_progress(study, &mut exclusions);
    let likert = if study.ratings.is_empty() {
        BTreeMap::new()
    } else {
        LIKERT_ITEMS
            .iter()
            .map(|item| (item.to_string(), likert_item(study, item, &mut exclusions)))
            .collect()
    };
    let table1 = estimation_tables(study, labels, &mut exclusions);
    let mut notes = study.notes.clone();
    notes.extend(study.unknown_items());
    let reports: Vec<_> = labels.reports().collect();
    StudyAnalysis {
        conditions: study.conditions.clone(),
        participants: study.participants.clone(),
        orders: study.orders.clone(),
        expected_episodes: study.expected_episodes,
        notes,
        exclusions,
        lane_progress: lane,
        likert,
        discomfort_consistency: consistency(study),
        table1,
        label_sequences: [
            reports.iter().filter(|r| r.steps > 0).count(),
            reports.iter().filter(|r| r.converged).count(),
            reports.iter().filter(|r| r.steps == 0).count(),
        ],
    }
}

fn wilcoxon_json(w: &Computed<Vec<PairwiseWilcoxon>>) -> serde_json::Value {
    match w {
        Computed::Value(rows) => rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "a": r.a, "b": r.b, "statistic": r.statistic, "p": r.p, "p_bonferroni": r.p_bonferroni
                })
            })
            .collect(),
        Computed::NotComputed(_) => serde_json::Value::Array(Vec::new()),
    }
}

/// `stats.json`: exactly `lane_progress.friedman.{chi2,p}`,
/// `lane_progress.wilcoxon[].{a,b,statistic,p,p_bonferroni}`, `likert.<item>.median.<condition>`,
/// `likert.<item>.friedman.{chi2,df,p}`, `likert.<item>.wilcoxon[]…` and
/// `table1.<condition>.<metric>.{mean,std}` (every metric of [`TABLE1_METRICS`]). A statistic
/// that could not be computed is null (an empty list for the Wilcoxon tests, and a metric no
/// scored step defines has a null mean and std); `details.json` says why.
pub fn stats_json(a: &StudyAnalysis) -> serde_json::Value {
    let f = a.lane_progress.friedman.value();
    let mut likert = serde_json::Map::new();
    for (item, l) in &a.likert {
        let fr = l.friedman.value();
        likert.insert(
            item.clone(),
            serde_json::json!({
                "median": l.median.iter().map(|(c, m)| (c.clone(), finite_or_null(*m))).collect::<serde_json::Map<_, _>>(),
                "friedman": {
                    "chi2": fr.map(|f| f.chi2), "df": fr.map(|f| f.df), "p": fr.map(|f| f.p)
                },
                "wilcoxon": wilcoxon_json(&l.wilcoxon),
            }),
        );
    }
    let table1: serde_json::Map<_, _> = a
        .table1
        .iter()
        .map(|(c, t)| {
            let metrics: serde_json::Map<_, _> = TABLE1_METRICS
                .iter()
                .map(|m| {
                    let v = t.against_labels.get(*m);
                    let json = serde_json::json!({ "mean": v.map(|v| v.mean), "std": v.map(|v| v.std) });
                    (m.to_string(), json)
                })
                .collect();
            (c.clone(), serde_json::Value::Object(metrics))
        })
        .collect();
    serde_json::json!({
        "lane_progress": {
            "friedman": { "chi2": f.map(|f| f.chi2), "p": f.map(|f| f.p) },
            "wilcoxon": wilcoxon_json(&a.lane_progress.wilcoxon),
        },
        "likert": likert,
        "table1": table1,
    })
}

fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// What [`analyze_folder`] wrote.
#[derive(Debug, Clone)]
pub struct AnalysisOutput {
    /// The analysis.
    pub analysis: StudyAnalysis,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

/// Reads, labels and analyses a study folder and writes `report.md`, `stats.json`,
/// `details.json`, `labels.csv` (with `labels_convergence.csv`) and `figures/` into `out`.
pub fn analyze_folder(dir: &Path, out: &Path, cfg: &LabelConfig) -> Result<AnalysisOutput, StudyError> {
    let study = Study::read(dir)?;
    let labels = label_records(&study.records, cfg);
    let analysis = analyse(&study, &labels);
    let mut files = Vec::new();
    let labels_path = out.join("labels.csv");
    files.push(write_labels(&labels_path, &labels)?);
    files.push(labels_path);
    let json = |v: &serde_json::Value| {
        let mut s = serde_json::to_string_pretty(v).unwrap_or_default();
        s.push('\n');
        s
    };
    let stats_path = out.join("stats.json");
    write_atomic(&stats_path, json(&stats_json(&analysis)).as_bytes())?;
    files.push(stats_path);
    let details = serde_json::to_value(&analysis).unwrap_or_default();
    let details_path = out.join("details.json");
    write_atomic(&details_path, json(&details).as_bytes())?;
    files.push(details_path);
    let figures = report::write_figures(&study, &analysis, &labels, &out.join("figures"))?;
    let report_path = out.join("report.md");
    write_atomic(&report_path, report::render(&analysis, &figures, out).as_bytes())?;
    files.push(report_path);
    files.extend(figures);
    Ok(AnalysisOutput { analysis, files })
}
