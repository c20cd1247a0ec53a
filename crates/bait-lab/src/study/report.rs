//! The study's figures and `report.md`, with the paper's §VI values beside ours.
//!
//! Figures (SVG and PNG, in `figures/`): `likert` (diverging stacked bars per item and
//! condition), `lane_progress` (total per participant and per episode, per condition) and
//! `phi_labels/participant_<id>` (per participant and condition, the filter's φ̂ over every
//! step against the pseudo-label; `<id>` is the id typed on the study page, its characters
//! other than letters, digits, `-`, `_` and `.` made `_`, and `_<number>` appended where two
//! ids would share a name).

use super::{
    Computed, Pairwise, Study, StudyAnalysis, StudyError, LIKERT_ITEMS, LIKERT_POINTS, REVERSE_CODED,
};
use crate::label::{with_labels_as_truth, Labelling};
use crate::metrics::TABLE1_METRICS;
use crate::paper;
use crate::plot::{
    draw_likert, draw_progress_series, draw_traces, write_figure, LikertPanel, ProgressSeries,
};
use crate::records::StepRecord;
use crate::stats::{PairwiseT, PairwiseWilcoxon};
use crate::summary::MeanSe;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// PNG pixels per SVG pixel.
const PNG_SCALE: f32 = 1.5;

/// Draws and writes every figure; returns the paths written.
pub fn write_figures(
    study: &Study,
    a: &StudyAnalysis,
    labels: &Labelling,
    dir: &Path,
) -> Result<Vec<PathBuf>, StudyError> {
    let mut files = Vec::new();
    if !a.likert.is_empty() {
        let titles: Vec<String> = LIKERT_ITEMS
            .iter()
            .map(|i| {
                if *i == REVERSE_CODED {
                    format!("{i} (reverse-coded)")
                } else {
                    i.to_string()
                }
            })
            .collect();
        let panels: Vec<LikertPanel<'_>> = LIKERT_ITEMS
            .iter()
            .zip(&titles)
            .filter_map(|(item, title)| {
                let l = a.likert.get(*item)?;
                Some(LikertPanel {
                    title,
                    bars: l
                        .conditions
                        .iter()
                        .filter_map(|c| l.counts.get(c).map(|n| (c.as_str(), n.as_slice())))
                        .collect(),
                })
            })
            .collect();
        let svg = draw_likert(&panels, usize::from(LIKERT_POINTS));
        files.extend(write_figure(dir, "likert", &svg, PNG_SCALE)?);
    }
    let series: Vec<ProgressSeries> = a
        .lane_progress
        .conditions
        .iter()
        .map(|c| {
            let per = &a.lane_progress.per_episode[c];
            let total = a.lane_progress.totals[c];
            ProgressSeries {
                name: c.clone(),
                total: (total.n > 0).then(|| MeanSe::from(total)),
                per_episode: per.iter().map(|m| m.mean).collect(),
                per_episode_se: per.iter().map(|m| if m.n > 1 { m.se() } else { 0.0 }).collect(),
            }
        })
        .collect();
    let svg = draw_progress_series(&series, "participant");
    files.extend(write_figure(dir, "lane_progress", &svg, PNG_SCALE)?);

    let all: Vec<StepRecord> = study
        .records
        .iter()
        .flat_map(|r| r.steps.iter().cloned())
        .collect();
    let labelled = with_labels_as_truth(&all, labels);
    let traces = dir.join("phi_labels");
    let names = figure_names(a);
    for p in &a.participants {
        let panels: Vec<(&str, Vec<&StepRecord>)> = a
            .conditions
            .iter()
            .map(|c| {
                let mut steps: Vec<&StepRecord> = labelled
                    .iter()
                    .filter(|s| &s.controller == c && s.trial.to_string() == *p)
                    .collect();
                steps.sort_by_key(|s| (s.episode, s.step));
                (c.as_str(), steps)
            })
            .collect();
        if panels.iter().all(|(_, s)| s.is_empty()) {
            continue;
        }
        let svg = draw_traces(
            &panels,
            &format!(
                "φ\u{302} against the pseudo-label, participant {}",
                participant(a, p)
            ),
            "pseudo-label φ\u{303}",
            "no steps recorded",
        );
        files.extend(write_figure(
            &traces,
            &format!("participant_{}", names[p]),
            &svg,
            PNG_SCALE,
        )?);
    }
    Ok(files)
}

/// The file name (without `participant_`) of each participant's trace figure: the id typed,
/// made safe for a file name, and `_<number>` where two ids would share a name.
pub fn figure_names(a: &StudyAnalysis) -> std::collections::BTreeMap<String, String> {
    let safe = |p: &String| -> String {
        let id = a.ids.get(p).unwrap_or(p);
        let s: String = id
            .chars()
            .take(64)
            .map(|c| {
                if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if s.is_empty() || s.starts_with('.') {
            format!("_{s}")
        } else {
            s
        }
    };
    let mut count: std::collections::BTreeMap<String, usize> = Default::default();
    for p in &a.participants {
        *count.entry(safe(p)).or_default() += 1;
    }
    a.participants
        .iter()
        .map(|p| {
            let s = safe(p);
            let name = if count[&s] > 1 { format!("{s}_{p}") } else { s };
            (p.clone(), name)
        })
        .collect()
}

/// A participant as the report names them: the id typed, with the number (the records'
/// trial) in parentheses where they differ.
fn participant(a: &StudyAnalysis, p: &str) -> String {
    match a.ids.get(p) {
        Some(id) if id != p => format!("{id} ({p})"),
        _ => p.to_string(),
    }
}

/// `text` on one line of Markdown: a line break (which a quoted CSV cell can hold, in a
/// participant id say) made a space, so that a list item or a table row stays one.
fn md_line(text: &str) -> String {
    text.replace("\r\n", " ").replace(['\r', '\n'], " ")
}

/// `text` as one cell of a Markdown table: on one line ([`md_line`]), and a `|`, which would
/// start another cell whatever escapes it, shown as `¦`.
fn md_cell(text: &str) -> String {
    md_line(text).replace('|', "¦")
}

fn p_fmt(p: f64) -> String {
    if p == 0.0 {
        "< 1e-300".into()
    } else if p < 0.001 {
        format!("{p:.2e}")
    } else {
        format!("{p:.4}")
    }
}

fn not_computed<T>(c: &Computed<T>) -> String {
    match c {
        Computed::Value(_) => String::new(),
        Computed::NotComputed(why) => format!("not computed: {why}"),
    }
}

fn paper_pair(analysis: &str, a: &str, b: &str) -> &'static str {
    paper::STUDY_PAIRWISE
        .iter()
        .find(|(x, pa, pb, _)| *x == analysis && ((*pa == a && *pb == b) || (*pa == b && *pb == a)))
        .map_or("", |r| r.3)
}

fn wilcoxon_rows(s: &mut String, analysis: &str, w: &Pairwise<PairwiseWilcoxon>) {
    match w {
        Computed::Value(rows) => {
            s.push_str("| a | b | W | p | p (Bonferroni) | paper |\n|---|---|---|---|---|---|\n");
            for pair in rows {
                match &pair.test {
                    Computed::Value(r) => {
                        let _ = writeln!(
                            s,
                            "| {} | {} | {} | {} | {}{} | {} |",
                            r.a,
                            r.b,
                            r.statistic,
                            p_fmt(r.p),
                            p_fmt(r.p_bonferroni),
                            if r.p_bonferroni < 0.05 { " *" } else { "" },
                            paper_pair(analysis, &r.a, &r.b)
                        );
                    }
                    Computed::NotComputed(why) => {
                        let _ = writeln!(
                            s,
                            "| {} | {} | — | — (not computed: {}) | — | {} |",
                            pair.a,
                            pair.b,
                            md_cell(why),
                            paper_pair(analysis, &pair.a, &pair.b)
                        );
                    }
                }
            }
            let _ = writeln!(
                s,
                "\n\\* significant at α = 0.05 after Bonferroni (α = 0.05/{} on the raw p; a pair not computed stays in the family).\n",
                rows.len()
            );
        }
        Computed::NotComputed(_) => {
            let _ = writeln!(s, "Wilcoxon tests {}.\n", not_computed(w));
        }
    }
}

fn paired_t_rows(s: &mut String, t: &Pairwise<PairwiseT>) {
    match t {
        Computed::Value(rows) => {
            s.push_str("| a | b | mean difference | t | p (Bonferroni) |\n|---|---|---|---|---|\n");
            for pair in rows {
                match &pair.test {
                    Computed::Value(r) => {
                        let _ = writeln!(
                            s,
                            "| {} | {} | {:.2} | {:.3} | {} |",
                            r.a,
                            r.b,
                            r.mean_diff,
                            r.t,
                            p_fmt(r.p_bonferroni)
                        );
                    }
                    Computed::NotComputed(why) => {
                        let _ = writeln!(
                            s,
                            "| {} | {} | — | — | not computed: {} |",
                            pair.a,
                            pair.b,
                            md_cell(why)
                        );
                    }
                }
            }
            s.push('\n');
        }
        Computed::NotComputed(_) => {
            let _ = writeln!(s, "Paired t-tests {}.\n", not_computed(t));
        }
    }
}

/// A median, or why there is none.
fn median_cell(m: Option<f64>) -> String {
    m.map_or_else(|| "— (no participant complete)".into(), |m| m.to_string())
}

fn paper_median(item: &str, condition: &str) -> String {
    paper::LIKERT_MEDIANS
        .iter()
        .find(|(i, c, _)| *i == item && *c == condition)
        .map_or("–".into(), |r| format!("{}", r.2))
}

/// `report.md`: the data, every exclusion, lane progress, Likert, in-person Table I and the
/// figures, with the paper's values beside ours.
pub fn render(a: &StudyAnalysis, figures: &[PathBuf], out: &Path) -> String {
    let mut s = String::from("# User study analysis (paper §VI)\n\n");
    let _ = writeln!(
        s,
        "Generated by `bait study analyze`. {} participants, conditions {}, {} episodes each.\n",
        a.participants.len(),
        a.conditions
            .iter()
            .map(|c| format!("`{}`", md_line(c)))
            .collect::<Vec<_>>()
            .join(", "),
        a.expected_episodes
    );
    if a.bots_left_out > 0 {
        let _ = writeln!(
            s,
            "**{} simulated participants (`bot` = true in participants.csv) left out**: the study also holds people, who alone are analysed.\n",
            a.bots_left_out
        );
    } else if a.bots_analysed == a.participants.len() && a.bots_analysed > 0 {
        let _ = writeln!(
            s,
            "**Every participant is simulated** (`bot` = true in participants.csv): these are {} bots, not people.\n",
            a.bots_analysed
        );
    } else if a.bots_analysed > 0 {
        let _ = writeln!(
            s,
            "**{} of the {} participants are simulated** (`bot` = true in participants.csv), analysed beside the people as asked (`--with-bots`).\n",
            a.bots_analysed,
            a.participants.len()
        );
    }
    if !a.orders.is_empty() {
        s.push_str("Orders of conditions driven:\n\n| order | participants |\n|---|---|\n");
        let mut by_order: std::collections::BTreeMap<String, Vec<&str>> = Default::default();
        for (p, o) in &a.orders {
            by_order.entry(o.join(" → ")).or_default().push(p);
        }
        for (o, ps) in by_order {
            let _ = writeln!(s, "| {} | {} |", md_cell(&o), ps.len());
        }
        s.push('\n');
    }
    s.push_str("## Data quality and exclusions\n\n");
    if a.notes.is_empty() && a.exclusions.is_empty() {
        s.push_str("Every participant is complete; nothing was excluded.\n\n");
    }
    for n in &a.notes {
        let _ = writeln!(s, "- note: {}", md_line(n));
    }
    if !a.exclusions.is_empty() {
        s.push_str("\n| participant | excluded from | reason |\n|---|---|---|\n");
        for e in &a.exclusions {
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                md_cell(&participant(a, &e.number)),
                md_cell(&e.analysis),
                md_cell(&e.reason)
            );
        }
    }
    s.push('\n');

    // Lane progress
    let lp = &a.lane_progress;
    let _ = writeln!(
        s,
        "## Lane progress\n\n{} participants complete in every condition.\n\n| condition | total per participant (mean ± SE) |\n|---|---|",
        lp.participants.len()
    );
    for c in &lp.conditions {
        let t = lp.totals[c];
        if t.n == 0 {
            let _ = writeln!(s, "| {c} | — (no participant complete) |");
        } else if t.n == 1 {
            let _ = writeln!(s, "| {c} | {:.2} (one participant: no spread) |", t.mean);
        } else {
            let _ = writeln!(s, "| {c} | {:.2} ± {:.2} |", t.mean, t.se());
        }
    }
    s.push('\n');
    match &lp.friedman {
        Computed::Value(f) => {
            let _ = writeln!(s, "Friedman χ²({}) = {:.2}, p = {}.\n", f.df, f.chi2, p_fmt(f.p));
        }
        c => {
            let _ = writeln!(s, "Friedman test {}.\n", not_computed(c));
        }
    }
    wilcoxon_rows(&mut s, "lane progress", &lp.wilcoxon);
    match &lp.rm_anova {
        Computed::Value(r) => {
            let _ = writeln!(
                s,
                "Repeated-measures ANOVA (as §V): F({:.0}, {:.0}) = {:.2}, p = {} (Greenhouse–Geisser ε = {:.3}, p = {}).\n",
                r.df1,
                r.df2,
                r.f,
                p_fmt(r.p),
                r.epsilon_gg,
                p_fmt(r.p_gg)
            );
        }
        c => {
            let _ = writeln!(s, "Repeated-measures ANOVA {}.\n", not_computed(c));
        }
    }
    paired_t_rows(&mut s, &lp.paired_t);

    // Likert
    s.push_str("## Likert items\n\n");
    if a.likert.is_empty() {
        s.push_str("No ratings (likert.csv missing or empty).\n\n");
    }
    for item in LIKERT_ITEMS {
        let Some(l) = a.likert.get(item) else { continue };
        let _ = writeln!(
            s,
            "### {item}\n\n{} participants with a valid rating in every condition.\n",
            l.participants.len()
        );
        if item == REVERSE_CODED {
            s.push_str("Analysed reverse-coded (8 − rating); the paper's medians are raw.\n\n");
            s.push_str(
                "| condition | median (reverse-coded) | median (raw) | paper (raw) |\n|---|---|---|---|\n",
            );
            for c in &l.conditions {
                let _ = writeln!(
                    s,
                    "| {c} | {} | {} | {} |",
                    median_cell(l.median[c]),
                    median_cell(l.median_raw[c]),
                    paper_median(item, c)
                );
            }
        } else {
            s.push_str("| condition | median | paper |\n|---|---|---|\n");
            for c in &l.conditions {
                let _ = writeln!(
                    s,
                    "| {c} | {} | {} |",
                    median_cell(l.median[c]),
                    paper_median(item, c)
                );
            }
        }
        s.push('\n');
        match &l.friedman {
            Computed::Value(f) => {
                let paper = if item == "trust" {
                    format!(" (paper: χ²(2) = {}, p < 0.001)", paper::TRUST_FRIEDMAN_CHI2)
                } else {
                    String::new()
                };
                let _ = writeln!(
                    s,
                    "Friedman χ²({}) = {:.2}, p = {}{paper}.\n",
                    f.df,
                    f.chi2,
                    p_fmt(f.p)
                );
            }
            c => {
                let _ = writeln!(s, "Friedman test {}.\n", not_computed(c));
            }
        }
        wilcoxon_rows(&mut s, item, &l.wilcoxon);
    }
    match &a.discomfort_consistency {
        Computed::Value(r) => {
            let _ = writeln!(
                s,
                "Consistency of discomfort with comfort: Spearman ρ(comfort, reverse-coded discomfort) = {:.3}, p = {}, over {} participant × condition ratings (ρ near 1: the reverse-coded item agrees).\n",
                r.rho,
                p_fmt(r.p),
                r.n
            );
        }
        c => {
            let _ = writeln!(s, "Consistency of discomfort with comfort {}.\n", not_computed(c));
        }
    }

    // Table I
    let [solved, converged, rejected] = a.label_sequences;
    let _ = writeln!(
        s,
        "## In-person Table I\n\nThe filter's recorded estimates against the pseudo-labels of eq. pseudo_label ({solved} sequences labelled, {converged} converged, {rejected} rejected; `labels.csv`, `labels_convergence.csv`). Step-wise mean (std); the paper's in-person row below ours.\n"
    );
    s.push_str("| condition | against | φ BCE | φ MSE | z MSE | z cos | 1-ADE | H-ADE | H-FDE |\n|---|---|---|---|---|---|---|---|---|\n");
    for (c, t) in a
        .conditions
        .iter()
        .filter_map(|c| a.table1.get(c).map(|t| (c, t)))
    {
        let mut rows = vec![(
            format!("pseudo-labels (n = {})", t.participants.len()),
            &t.against_labels,
        )];
        if let Some(truth) = &t.against_truth {
            rows.push((
                format!("ground truth (n = {})", t.truth_participants.len()),
                truth,
            ));
        }
        for (against, m) in rows {
            let _ = write!(s, "| {c} | {against} |");
            for k in TABLE1_METRICS {
                match m.get(k) {
                    Some(v) => {
                        let _ = write!(s, " {:.3} ({:.3}) |", v.mean, v.std);
                    }
                    None => s.push_str(" – |"),
                }
            }
            s.push('\n');
        }
        if let Some(row) = paper::table1_in_person_row(c) {
            let _ = write!(s, "| {c} | paper (in-person) |");
            for (m, sd) in row {
                let _ = write!(s, " {m:.3} ({sd:.3}) |");
            }
            s.push('\n');
        }
    }
    s.push('\n');
    if a.table1.values().any(|t| t.labels_vs_truth.is_some()) {
        s.push_str("Simulated participants: the pseudo-labels themselves against the ground truth.\n\n| condition | φ MSE | z MSE | z cos |\n|---|---|---|---|\n");
        for (c, t) in a
            .conditions
            .iter()
            .filter_map(|c| a.table1.get(c).map(|t| (c, t)))
        {
            let Some(m) = &t.labels_vs_truth else { continue };
            let cell = |k: &str| {
                m.get(k)
                    .map_or("–".into(), |v| format!("{:.3} ({:.3})", v.mean, v.std))
            };
            let _ = writeln!(
                s,
                "| {c} | {} | {} | {} |",
                cell("phi_mse"),
                cell("z_mse"),
                cell("z_cos")
            );
        }
        s.push('\n');
    }

    s.push_str("## Figures\n\n");
    for f in figures
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
    {
        let rel = f.strip_prefix(out).unwrap_or(f);
        let _ = writeln!(s, "- `{}`", rel.display());
    }
    s
}

#[cfg(test)]
mod tests {
    use super::{md_cell, md_line};

    #[test]
    fn a_cell_keeps_its_table_row() {
        // A participant id quoted over two lines in likert.csv once split the exclusions table.
        assert_eq!(md_cell("P\r\n01"), "P 01");
        assert_eq!(md_cell("a\nb\rc"), "a b c");
        assert_eq!(md_cell("x | y"), "x ¦ y");
        assert_eq!(md_cell("a\\|b"), "a\\¦b");
        assert_eq!(md_cell("bot-3"), "bot-3");
        // A list item only needs one line: its `|` is text.
        assert_eq!(md_line("condition `x|y\nz`"), "condition `x|y z`");
    }
}
