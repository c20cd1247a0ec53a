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

pub use data::{Bots, Exclusion, Study, StudyError};

use crate::label::{
    label_records, with_labels_as_estimate, with_labels_as_truth, write_labels, LabelConfig, Labelling,
};
use crate::metrics::{table1_defined, MeanStd, TABLE1_METRICS};
use crate::records::{write_atomic, StepRecord};
use crate::stats::{
    friedman, pairwise_paired_t_each, pairwise_wilcoxon_each, rm_anova, spearman, Friedman, LongTable,
    PairwiseT, PairwiseWilcoxon, RmAnova, Spearman, StatsError,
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
/// The export's Likert answers, long format (`participant,condition,order,item,value`).
pub const LIKERT_TABLE: &str = "likert.csv";
/// The export's free-text comments, one row per questionnaire.
pub const COMMENTS_TABLE: &str = "comments.csv";
/// The export's participants: demographics and the condition order.
pub const PARTICIPANTS_TABLE: &str = "participants.csv";
/// The export's sessions: one row per connection that drove.
pub const SESSIONS_TABLE: &str = "sessions.csv";
/// The tables a study export (`bait study export`) writes at its top level, beside one folder
/// per condition: the questionnaires, the participants and their sessions.
pub const EXPORT_TABLES: [&str; 4] = [LIKERT_TABLE, COMMENTS_TABLE, PARTICIPANTS_TABLE, SESSIONS_TABLE];
/// The drives' log a study export writes in each condition's folder beside its records.
pub const LIVE_FILE: &str = "live.csv";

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

/// One pair of conditions of a post-hoc family: its test, or why that pair's test is
/// undefined (every paired difference zero or equal). Each pair is computed on its own; the
/// Bonferroni family is every pair of the conditions, computed or not.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pair<T> {
    /// First condition (earlier in table order).
    pub a: String,
    /// Second condition.
    pub b: String,
    /// The test of `a` against `b`.
    pub test: Computed<T>,
}

/// A post-hoc family: one [`Pair`] per pair of conditions, or why the family as a whole could
/// not be computed (too few participants or conditions).
pub type Pairwise<T> = Computed<Vec<Pair<T>>>;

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
    pub wilcoxon: Pairwise<PairwiseWilcoxon>,
    /// Repeated-measures ANOVA on the totals.
    pub rm_anova: Computed<RmAnova>,
    /// Pairwise paired t-tests on the totals (Bonferroni).
    pub paired_t: Pairwise<PairwiseT>,
}

/// One Likert item across conditions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LikertItem {
    /// Conditions with ratings.
    pub conditions: Vec<String>,
    /// Participants analysed.
    pub participants: Vec<String>,
    /// Median per condition, as analysed (discomfort reverse-coded); None when no
    /// participant has a valid rating in every condition.
    pub median: BTreeMap<String, Option<f64>>,
    /// Median per condition of the ratings as given (discomfort raw); None as `median`.
    pub median_raw: BTreeMap<String, Option<f64>>,
    /// Counts of each scale point 1…7 per condition, as analysed.
    pub counts: BTreeMap<String, Vec<usize>>,
    /// Friedman test.
    pub friedman: Computed<Friedman>,
    /// Pairwise Wilcoxon signed-rank tests (Bonferroni).
    pub wilcoxon: Pairwise<PairwiseWilcoxon>,
}

/// In-person Table I of one condition: metric → mean (std), a metric no scored step defines
/// left out.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimationTable {
    /// Participants whose steps are scored.
    pub participants: Vec<String>,
    /// The filter against the pseudo-labels.
    pub against_labels: BTreeMap<String, MeanStd>,
    /// The participants whose steps record the ground truth (simulated participants), over
    /// whom `against_truth` and `labels_vs_truth` are computed.
    pub truth_participants: Vec<String>,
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
    /// Every participant analysed (by number, the records' trial).
    pub participants: Vec<String>,
    /// The id typed for each participant number, where `participants.csv` maps them.
    pub ids: BTreeMap<String, String>,
    /// Simulated participants (`bot` = true in `participants.csv`) analysed.
    pub bots_analysed: usize,
    /// Simulated participants left out because the study also holds people.
    pub bots_left_out: usize,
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
    if subjects.len() < MIN_PARTICIPANTS {
        return Err(StatsError::TooFewSubjects {
            needed: MIN_PARTICIPANTS,
            found: subjects.len(),
        });
    }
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

/// The median of a sample (mean of the middle two for an even count; None when empty).
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => None,
        n if n % 2 == 1 => Some(v[n / 2]),
        n => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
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
        wilcoxon: pairs(&table, pairwise_wilcoxon_each),
        rm_anova: on(&table, rm_anova),
        paired_t: pairs(&table, pairwise_paired_t_each),
    }
}

/// Participants every test of the study needs: with one, no test is one (a Wilcoxon p is
/// 1, a spread is 0), and the table of none cannot even be built.
const MIN_PARTICIPANTS: usize = 2;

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

/// A pairwise test that goes on past an undefined pair (`pairwise_*_each`).
type PairwiseTest<T> = fn(&LongTable) -> Result<Vec<Result<T, StatsError>>, StatsError>;

/// A post-hoc family on a table, each pair on its own (an undefined pair is that pair's
/// [`Computed::NotComputed`], the others are still tested and corrected over every pair).
fn pairs<T>(table: &Result<LongTable, StatsError>, test: PairwiseTest<T>) -> Pairwise<T> {
    let each = match table {
        Ok(t) => test(t),
        Err(e) => return Computed::NotComputed(e.to_string()),
    };
    match each {
        Err(e) => Computed::NotComputed(e.to_string()),
        Ok(rows) => {
            let names = table.as_ref().map(pair_names).unwrap_or_default();
            Computed::Value(
                rows.into_iter()
                    .zip(names)
                    .map(|(r, (a, b))| Pair {
                        test: match r {
                            Ok(v) => Computed::Value(v),
                            Err(StatsError::Pair { source, .. }) => Computed::NotComputed(source.to_string()),
                            Err(e) => Computed::NotComputed(e.to_string()),
                        },
                        a,
                        b,
                    })
                    .collect(),
            )
        }
    }
}

/// The pairs of a table's conditions in the order the pairwise tests return them.
fn pair_names(t: &LongTable) -> Vec<(String, String)> {
    let c = &t.conditions;
    (0..c.len())
        .flat_map(|i| (i + 1..c.len()).map(move |j| (c[i].clone(), c[j].clone())))
        .collect()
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
                m.map(data::reverse)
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
    let mut participants: Vec<String> = values.keys().cloned().collect();
    participants.sort_by_key(|p| data::participant_key(p));
    LikertItem {
        conditions,
        participants,
        median: median_as_analysed,
        median_raw,
        counts,
        friedman: on(&table, friedman),
        wilcoxon: pairs(&table, pairwise_wilcoxon_each),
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
    let step_counts = study.step_counts();
    // A condition folder without steps.csv has nothing to score (a note says so).
    let stepped: BTreeSet<&str> = step_counts.keys().map(|&(c, _, _)| c).collect();
    for c in study
        .recorded_conditions()
        .iter()
        .filter(|c| stepped.contains(c.as_str()))
    {
        let analysis = format!("table I: {c}");
        let mut keep = BTreeSet::new();
        for p in &study.participants {
            let reason = study
                .incomplete(p, c)
                .or_else(|| study.steps_incomplete(p, c, &step_counts))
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
                    participant: study.id(p),
                    number: p.clone(),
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
        let truth_steps: Vec<StepRecord> = steps.iter().filter(|s| s.phi_gt.is_some()).cloned().collect();
        let truth = !truth_steps.is_empty();
        let mut truth_participants: Vec<String> = truth_steps
            .iter()
            .map(|s| s.trial.to_string())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        truth_participants.sort_by_key(|p| data::participant_key(p));
        let mut participants: Vec<String> = keep.into_iter().collect();
        participants.sort_by_key(|p| data::participant_key(p));
        out.insert(
            c.clone(),
            EstimationTable {
                participants,
                against_labels: table1_defined(&with_labels_as_truth(&steps, labels)),
                truth_participants,
                against_truth: truth.then(|| table1_defined(&truth_steps)),
                labels_vs_truth: truth
                    .then(|| table1_defined(&with_labels_as_estimate(&truth_steps, labels))),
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
        ids: study.ids.clone(),
        bots_analysed: study.bots_analysed,
        bots_left_out: study.bots_left_out,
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

fn wilcoxon_json(w: &Pairwise<PairwiseWilcoxon>) -> serde_json::Value {
    match w {
        Computed::Value(rows) => rows
            .iter()
            .map(|r| {
                let t = r.test.value();
                serde_json::json!({
                    "a": r.a, "b": r.b, "statistic": t.map(|t| t.statistic), "p": t.map(|t| t.p),
                    "p_bonferroni": t.map(|t| t.p_bonferroni)
                })
            })
            .collect(),
        Computed::NotComputed(_) => serde_json::Value::Array(Vec::new()),
    }
}

fn medians_json(m: &BTreeMap<String, Option<f64>>) -> serde_json::Value {
    m.iter()
        .map(|(c, m)| (c.clone(), m.map_or(serde_json::Value::Null, finite_or_null)))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// `stats.json`: exactly `participants.{analysed,bots_analysed,bots_left_out}`,
/// `lane_progress.friedman.{chi2,df,p}`,
/// `lane_progress.wilcoxon[].{a,b,statistic,p,p_bonferroni}` (one entry per pair of
/// conditions), `likert.<item>.median.<condition>` (the ratings as given, raw, as the paper
/// reports them), `likert.<item>.reverse_coded` (true for discomfort, whose tests run on
/// 8 − rating, and which alone has `likert.discomfort.median_reverse_coded.<condition>`),
/// `likert.<item>.friedman.{chi2,df,p}`, `likert.<item>.wilcoxon[]…` and
/// `table1.<condition>.<metric>.{mean,std}` (every metric of [`TABLE1_METRICS`]). A statistic
/// that could not be computed is null (a Wilcoxon pair whose test is undefined has a null
/// statistic and p; a family that could not be computed at all is an empty list; a median
/// over no participant is null; a metric no scored step defines has a null mean and std);
/// `details.json` says why.
pub fn stats_json(a: &StudyAnalysis) -> serde_json::Value {
    let f = a.lane_progress.friedman.value();
    let mut likert = serde_json::Map::new();
    for (item, l) in &a.likert {
        let fr = l.friedman.value();
        let mut entry = serde_json::json!({
            "median": medians_json(&l.median_raw),
            "reverse_coded": item == REVERSE_CODED,
            "friedman": {
                "chi2": fr.map(|f| f.chi2), "df": fr.map(|f| f.df), "p": fr.map(|f| f.p)
            },
            "wilcoxon": wilcoxon_json(&l.wilcoxon),
        });
        if item == REVERSE_CODED {
            entry["median_reverse_coded"] = medians_json(&l.median);
        }
        likert.insert(item.clone(), entry);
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
        "participants": {
            "analysed": a.participants.len(),
            "bots_analysed": a.bots_analysed,
            "bots_left_out": a.bots_left_out,
        },
        "lane_progress": {
            "friedman": { "chi2": f.map(|f| f.chi2), "df": f.map(|f| f.df), "p": f.map(|f| f.p) },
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

/// Whether `rel` (a path inside an output folder, `/`-separated) is a file or folder that
/// [`analyze_folder`] writes.
fn analysis_owns(rel: &str, is_dir: bool) -> bool {
    let figure = |name: &str| {
        name.strip_suffix(".png")
            .or_else(|| name.strip_suffix(".svg"))
            .map(str::to_string)
    };
    match rel.split('/').collect::<Vec<_>>().as_slice() {
        [f] if !is_dir => [
            "report.md",
            "stats.json",
            "details.json",
            "labels.csv",
            "labels_convergence.csv",
        ]
        .contains(f),
        ["figures"] | ["figures", "phi_labels"] => is_dir,
        ["figures", f] if !is_dir => figure(f).is_some_and(|n| n == "likert" || n == "lane_progress"),
        ["figures", "phi_labels", f] if !is_dir => figure(f).is_some_and(|n| n.starts_with("participant_")),
        _ => false,
    }
}

/// Refuses an output folder that holds anything [`analyze_folder`] did not write (it is
/// replaced as a whole), naming the first such entry.
fn check_output(out: &Path) -> Result<(), StudyError> {
    let refuse = |message: String| StudyError::Output {
        path: out.display().to_string(),
        message,
    };
    match crate::records::foreign_entry(out, analysis_owns).map_err(refuse)? {
        None => Ok(()),
        Some(rel) => Err(refuse(format!(
            "holds `{}`, which `bait study analyze` does not write; the output folder is \
             replaced as a whole, so give an empty or new folder, or one an earlier \
             analysis wrote",
            rel.display()
        ))),
    }
}

/// Reads, labels and analyses a study folder and writes `report.md`, `stats.json`,
/// `details.json`, `labels.csv` (with `labels_convergence.csv`) and `figures/` into `out`.
///
/// `out` is written whole: into a fresh folder beside it, which then replaces it (so no file
/// of an earlier analysis survives, say the figure of a participant since removed from the
/// data). An `out` holding anything this function does not write is refused
/// ([`StudyError::Output`]), so that no other folder is ever replaced.
pub fn analyze_folder(dir: &Path, out: &Path, cfg: &LabelConfig) -> Result<AnalysisOutput, StudyError> {
    analyze_folder_with(dir, out, cfg, Bots::default())
}

/// [`analyze_folder`], doing with simulated participants what `bots` says ([`Bots`]).
pub fn analyze_folder_with(
    dir: &Path,
    out: &Path,
    cfg: &LabelConfig,
    bots: Bots,
) -> Result<AnalysisOutput, StudyError> {
    let study = Study::read_with(dir, bots)?;
    check_output(out)?;
    let labels = label_records(&study.records, cfg);
    let analysis = analyse(&study, &labels);
    let files = crate::records::write_whole(out, "analyze", |tmp| -> Result<Vec<PathBuf>, StudyError> {
        let files = write_outputs(&study, &analysis, &labels, tmp)?;
        // Named where they are once the folder is in place.
        Ok(files
            .into_iter()
            .map(|f| {
                f.strip_prefix(tmp)
                    .map_or_else(|_| f.clone(), |rel| out.join(rel))
            })
            .collect())
    })?;
    Ok(AnalysisOutput { analysis, files })
}

/// Writes every output of an analysis into `out`, each file atomically.
fn write_outputs(
    study: &Study,
    analysis: &StudyAnalysis,
    labels: &Labelling,
    out: &Path,
) -> Result<Vec<PathBuf>, StudyError> {
    let mut files = Vec::new();
    let labels_path = out.join("labels.csv");
    files.push(write_labels(&labels_path, labels)?);
    files.push(labels_path);
    let json = |v: &serde_json::Value| {
        let mut s = serde_json::to_string_pretty(v).unwrap_or_default();
        s.push('\n');
        s
    };
    let stats_path = out.join("stats.json");
    write_atomic(&stats_path, json(&stats_json(analysis)).as_bytes())?;
    files.push(stats_path);
    let details = serde_json::to_value(analysis).unwrap_or_default();
    let details_path = out.join("details.json");
    write_atomic(&details_path, json(&details).as_bytes())?;
    files.push(details_path);
    let figures = report::write_figures(study, analysis, labels, &out.join("figures"))?;
    let report_path = out.join("report.md");
    write_atomic(&report_path, report::render(analysis, &figures, out).as_bytes())?;
    files.push(report_path);
    files.extend(figures);
    Ok(files)
}
