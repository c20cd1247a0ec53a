//! `bait study analyze` on the fixture study `tests/fixtures/study/` (6 participants × 3
//! conditions × 2 episodes × 4 steps, recorded by `bait run`; ratings and the SciPy reference
//! from `scripts/stats_fixtures.py`), and on damaged copies of it: a participant missing a
//! condition, a participant who did not finish, a rating out of range, a whole condition
//! missing. Damaged data is analysed with what is complete and every exclusion is listed.
//! Labels do not depend on the number of threads.

use bait_lab::label::LabelConfig;
use bait_lab::stats::{friedman, LongTable, PairwiseWilcoxon};
use bait_lab::study::{analyze_folder, Computed, Pairwise, StudyAnalysis};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const REL: f64 = 1e-9;

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/study")
}

/// A fresh temporary folder, removed when the returned guard is dropped.
fn temp(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bait-study-{tag}-"))
        .tempdir()
        .unwrap()
}

/// Copies the fixture study into `dst`.
fn copy_fixture(dst: &Path) {
    for entry in walk(&fixture()) {
        let rel = entry.strip_prefix(fixture()).unwrap();
        let to = dst.join(rel);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(&entry, &to).unwrap();
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// Keeps the lines of a CSV file (header always) for which `keep(line)` holds.
fn filter_lines(path: &Path, keep: impl Fn(&str) -> bool) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let mut out = format!("{}\n", lines.next().unwrap());
    for l in lines.filter(|l| keep(l)) {
        out.push_str(l);
        out.push('\n');
    }
    std::fs::write(path, out).unwrap();
}

#[derive(Deserialize)]
struct FriedmanRef {
    chi2: f64,
    p: f64,
}

#[derive(Deserialize)]
struct WilcoxonRef {
    a: String,
    b: String,
    statistic: f64,
    p: f64,
    p_bonferroni: f64,
}

#[derive(Deserialize)]
struct LaneRef {
    totals: Vec<Vec<f64>>,
    friedman: FriedmanRef,
    wilcoxon: Vec<WilcoxonRef>,
}

#[derive(Deserialize)]
struct ItemRef {
    median: BTreeMap<String, f64>,
    friedman: FriedmanRef,
    wilcoxon: Vec<WilcoxonRef>,
}

#[derive(Deserialize)]
struct SpearmanRef {
    rho: f64,
    p: f64,
}

#[derive(Deserialize)]
struct Reference {
    conditions: Vec<String>,
    lane_progress: LaneRef,
    likert: BTreeMap<String, ItemRef>,
    spearman_comfort_discomfort: SpearmanRef,
}

fn reference() -> Reference {
    serde_json::from_str(&std::fs::read_to_string(fixture().join("reference.json")).unwrap()).unwrap()
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= REL * b.abs().max(1e-12) + 1e-12,
        "{what}: {a} vs SciPy {b}"
    );
}

fn check_wilcoxon(ours: &Pairwise<PairwiseWilcoxon>, theirs: &[WilcoxonRef], what: &str) {
    let ours = ours.value().unwrap_or_else(|| panic!("{what}: {ours:?}"));
    assert_eq!(ours.len(), theirs.len(), "{what}");
    for (pair, t) in ours.iter().zip(theirs) {
        let o = pair
            .test
            .value()
            .unwrap_or_else(|| panic!("{what} {}-{}: {:?}", pair.a, pair.b, pair.test));
        assert_eq!((&o.a, &o.b), (&t.a, &t.b), "{what}");
        close(o.statistic, t.statistic, &format!("{what} {}-{} W", o.a, o.b));
        close(o.p, t.p, &format!("{what} {}-{} p", o.a, o.b));
        close(
            o.p_bonferroni,
            t.p_bonferroni,
            &format!("{what} {}-{} p_bonf", o.a, o.b),
        );
    }
}

fn analyze(dir: &Path, out: &Path) -> StudyAnalysis {
    analyze_folder(dir, out, &LabelConfig::default())
        .unwrap()
        .analysis
}

#[test]
fn the_fixture_study_matches_scipy() {
    let tmp = temp("fixture");
    let out = tmp.path();
    let a = analyze(&fixture(), out);
    let r = reference();
    assert_eq!(a.conditions, r.conditions);
    assert!(a.exclusions.is_empty(), "{:?}", a.exclusions);
    let lp = &a.lane_progress;
    assert_eq!(lp.participants.len(), 6);
    let f = lp.friedman.value().unwrap();
    close(f.chi2, r.lane_progress.friedman.chi2, "lane progress χ²");
    close(f.p, r.lane_progress.friedman.p, "lane progress p");
    check_wilcoxon(&lp.wilcoxon, &r.lane_progress.wilcoxon, "lane progress");
    for (j, c) in r.conditions.iter().enumerate() {
        let mean = r.lane_progress.totals.iter().map(|row| row[j]).sum::<f64>() / 6.0;
        close(lp.totals[c].mean, mean, "lane progress mean");
    }
    for (item, want) in &r.likert {
        let l = &a.likert[item];
        let medians: BTreeMap<String, f64> = l.median.iter().map(|(c, m)| (c.clone(), m.unwrap())).collect();
        assert_eq!(medians, want.median, "{item} medians");
        let f = l.friedman.value().unwrap();
        close(f.chi2, want.friedman.chi2, &format!("{item} χ²"));
        close(f.p, want.friedman.p, &format!("{item} p"));
        check_wilcoxon(&l.wilcoxon, &want.wilcoxon, item);
    }
    let rho = a.discomfort_consistency.value().unwrap();
    close(rho.rho, r.spearman_comfort_discomfort.rho, "Spearman ρ");
    close(rho.p, r.spearman_comfort_discomfort.p, "Spearman p");

    // stats.json has exactly the issue's keys
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    let keys = |v: &serde_json::Value| -> Vec<String> {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(
        keys(&stats),
        ["lane_progress", "likert", "participants", "table1"]
    );
    assert_eq!(
        keys(&stats["participants"]),
        ["analysed", "bots_analysed", "bots_left_out"]
    );
    assert_eq!(stats["participants"]["analysed"], 6);
    assert_eq!(keys(&stats["lane_progress"]), ["friedman", "wilcoxon"]);
    assert_eq!(keys(&stats["lane_progress"]["friedman"]), ["chi2", "df", "p"]);
    for w in stats["lane_progress"]["wilcoxon"].as_array().unwrap() {
        assert_eq!(keys(w), ["a", "b", "p", "p_bonferroni", "statistic"]);
    }
    assert_eq!(
        keys(&stats["likert"]),
        ["anticipation", "comfort", "discomfort", "trust"]
    );
    for item in ["comfort", "discomfort", "trust", "anticipation"] {
        let l = &stats["likert"][item];
        if item == "discomfort" {
            assert_eq!(
                keys(l),
                [
                    "friedman",
                    "median",
                    "median_reverse_coded",
                    "reverse_coded",
                    "wilcoxon"
                ]
            );
            // `median` is raw, as the paper reports; the reverse-coded ones say so
            for (c, m) in l["median"].as_object().unwrap() {
                let m = m.as_f64().unwrap();
                assert_eq!(m, a.likert[item].median_raw[c].unwrap(), "{c}");
                assert_eq!(l["median_reverse_coded"][c].as_f64().unwrap(), 8.0 - m, "{c}");
            }
            assert_eq!(l["reverse_coded"], true);
        } else {
            assert_eq!(keys(l), ["friedman", "median", "reverse_coded", "wilcoxon"]);
            assert_eq!(l["reverse_coded"], false);
        }
        assert_eq!(keys(&l["friedman"]), ["chi2", "df", "p"]);
        assert_eq!(keys(&l["median"]), ["bait-adapt", "bait-infl", "bait-trust"]);
    }
    close(
        stats["likert"]["trust"]["friedman"]["chi2"].as_f64().unwrap(),
        r.likert["trust"].friedman.chi2,
        "stats.json trust χ²",
    );
    for c in ["bait-trust", "bait-infl", "bait-adapt"] {
        let t = &stats["table1"][c];
        assert_eq!(
            keys(t),
            ["ade_1", "ade_h", "fde_h", "phi_bce", "phi_mse", "z_cos", "z_mse"]
        );
        assert_eq!(keys(&t["phi_mse"]), ["mean", "std"]);
        assert!(t["phi_mse"]["mean"].as_f64().unwrap().is_finite());
        // Four-step episodes, shorter than the horizon: no step has an H-step error.
        for m in ["ade_h", "fde_h"] {
            assert!(
                t[m]["mean"].is_null() && t[m]["std"].is_null(),
                "{c} {m}: {}",
                t[m]
            );
        }
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("nothing was excluded"), "{report}");
    assert!(report.contains("14.04"), "the paper's trust χ² is beside ours");
    for fig in ["likert.png", "lane_progress.png", "phi_labels/participant_0.png"] {
        assert!(out.join("figures").join(fig).is_file(), "{fig}");
    }
}

#[test]
fn damaged_data_is_analysed_with_what_is_complete_and_every_exclusion_is_listed() {
    let tmp = temp("damaged");
    let dir = tmp.path();
    copy_fixture(dir);
    // participant 5 has no records for bait-infl
    for f in ["episodes.csv", "steps.csv"] {
        filter_lines(&dir.join("bait-infl").join(f), |l| !l.starts_with("bait-infl,5,"));
    }
    // participant 4 did not finish bait-adapt (its second episode is missing)
    for f in ["episodes.csv", "steps.csv"] {
        filter_lines(&dir.join("bait-adapt").join(f), |l| {
            !l.starts_with("bait-adapt,4,1,")
        });
    }
    // participant 3 left trust of bait-trust unrated (an empty cell; a 9 is refused)
    let likert = dir.join("likert.csv");
    let text = std::fs::read_to_string(&likert).unwrap();
    let damaged: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("3,bait-trust,") && l.contains(",trust,") {
                let mut cells: Vec<&str> = l.split(',').collect();
                cells[4] = "";
                cells.join(",")
            } else {
                l.to_string()
            }
        })
        .collect();
    std::fs::write(&likert, damaged.join("\n") + "\n").unwrap();

    let out = dir.join("out");
    let a = analyze(dir, &out);
    let excluded = |analysis: &str| -> Vec<(String, String)> {
        a.exclusions
            .iter()
            .filter(|e| e.analysis == analysis)
            .map(|e| (e.participant.clone(), e.reason.clone()))
            .collect()
    };
    let lane = excluded("lane progress");
    assert_eq!(lane.len(), 2, "{lane:?}");
    assert_eq!(lane[0].0, "4");
    assert!(
        lane[0].1.contains("finished 1 of 2 episodes of `bait-adapt`"),
        "{lane:?}"
    );
    assert_eq!(lane[1].0, "5");
    assert!(
        lane[1].1.contains("no episodes recorded for `bait-infl`"),
        "{lane:?}"
    );
    let trust = excluded("likert: trust");
    assert_eq!(trust.len(), 1, "{trust:?}");
    assert_eq!(trust[0].0, "3");
    assert!(trust[0].1.contains("the rating is empty"), "{trust:?}");
    assert!(excluded("likert: comfort").is_empty());
    assert_eq!(excluded("table I: bait-infl").len(), 1);
    assert_eq!(excluded("table I: bait-adapt").len(), 1);
    assert!(excluded("table I: bait-trust").is_empty());

    // the lane-progress tests use exactly the four complete participants
    let r = reference();
    let lp = &a.lane_progress;
    assert_eq!(lp.participants, ["0", "1", "2", "3"]);
    let complete = LongTable::from_matrix(
        lp.participants.clone(),
        r.conditions.clone(),
        r.lane_progress.totals[..4].to_vec(),
    )
    .unwrap();
    let want = friedman(&complete).unwrap();
    let got = lp.friedman.value().unwrap();
    close(got.chi2, want.chi2, "χ² over the complete participants");
    assert_eq!(a.likert["trust"].participants, ["0", "1", "2", "4", "5"]);
    assert_eq!(a.likert["comfort"].participants.len(), 6);

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "| 4 | lane progress | finished 1 of 2 episodes of `bait-adapt` |",
        "| 5 | lane progress | no episodes recorded for `bait-infl` |",
        "| 3 | likert: trust |",
    ] {
        assert!(report.contains(needle), "missing `{needle}` in\n{report}");
    }
}

#[test]
fn a_condition_missing_from_the_records_leaves_the_others_analysed() {
    let tmp = temp("missing-condition");
    let dir = tmp.path();
    copy_fixture(dir);
    std::fs::remove_dir_all(dir.join("bait-adapt")).unwrap();
    let out = dir.join("out");
    let a = analyze(dir, &out);
    assert!(
        a.notes
            .iter()
            .any(|n| n.contains("`bait-adapt` has no recorded episodes")),
        "{:?}",
        a.notes
    );
    let lp = &a.lane_progress;
    assert_eq!(lp.conditions, ["bait-trust", "bait-infl"]);
    assert_eq!(lp.participants.len(), 6);
    // Friedman needs three conditions; the one pair is still tested
    assert!(matches!(lp.friedman, Computed::NotComputed(_)));
    assert_eq!(lp.wilcoxon.value().unwrap().len(), 1);
    // the ratings of all three conditions are still analysed
    assert!(a.likert["trust"].friedman.value().is_some());
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    assert!(stats["lane_progress"]["friedman"]["chi2"].is_null());
}

#[test]
fn labels_do_not_depend_on_the_number_of_threads() {
    let label = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| bait_lab::label::label_folder(&fixture(), &LabelConfig::default()))
            .unwrap()
            .1
    };
    let one = label(1);
    assert_eq!(one.sequences.len(), 18);
    assert_eq!(one, label(3));
}

/// Renames the participant (the first column) of every row of the CSV file `dir/file` to
/// `id` of its name, and keeps the old name as a last column `kept` when given.
fn rename_participants(dir: &Path, file: &str, id: impl Fn(&str) -> String, kept: Option<&str>) {
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let mut out = match kept {
        Some(column) => format!("{header},{column}\n"),
        None => format!("{header}\n"),
    };
    for l in lines {
        let (p, rest) = l.split_once(',').unwrap();
        out.push_str(&format!("{},{rest}", id(p)));
        if kept.is_some() {
            out.push_str(&format!(",{p}"));
        }
        out.push('\n');
    }
    std::fs::write(dir.join(file), out).unwrap();
}

/// The fixture copied to `dir` with its participants named `id(number)` in likert.csv and
/// participants.csv, the number kept in the latter's `number` column, as `bait study export`
/// writes them.
fn copy_fixture_named_by_id(dir: &Path, id: impl Fn(&str) -> String + Copy) {
    copy_fixture(dir);
    rename_participants(dir, "likert.csv", id, None);
    rename_participants(dir, "participants.csv", id, Some("number"));
}

#[test]
fn participants_named_by_id_are_joined_to_their_records_by_number() {
    // As `bait study export` writes it: ids in likert.csv and participants.csv, the number
    // (the records' trial) in participants.csv.
    let tmp = temp("ids");
    let dir = tmp.path().join("records");
    copy_fixture_named_by_id(&dir, |n| format!("P-{n}"));

    let by_number = analyze(&fixture(), &tmp.path().join("out-ref"));
    let by_id = analyze(&dir, &tmp.path().join("out-ids"));
    assert!(by_id.exclusions.is_empty(), "{:?}", by_id.exclusions);
    for item in ["comfort", "discomfort", "trust", "anticipation"] {
        assert_eq!(by_id.likert[item].median, by_number.likert[item].median, "{item}");
    }
    assert_eq!(
        by_id.lane_progress.participants,
        by_number.lane_progress.participants
    );
}

#[test]
fn ids_that_are_no_recorded_trial_and_nothing_maps_are_refused_naming_the_missing_file() {
    // A bot study exported, its participants.csv left out: likert.csv names bot-0 …, the
    // records trial 0 …. It was analysed as twice the participants, each excluded under one
    // name ("no episodes recorded") and again under the other ("no `comfort` rating").
    let tmp = temp("unmatched");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let bot = |n: &str| format!("bot-{n}");
    rename_participants(&dir, "likert.csv", bot, None);
    std::fs::remove_file(dir.join("participants.csv")).unwrap();
    let out = tmp.path().join("out");
    let refused = |what: &str| {
        let err = analyze_folder(&dir, &out, &LabelConfig::default()).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "{}: {what} participants bot-0, bot-1, bot-2, … (6 in all) and the records name \
                 trials 0, 1, 2, … (6 in all): no participant is in both, and {}. The `number` \
                 column of participants.csv maps each participant id to the records' trial, as \
                 `bait study export` writes it; without it every participant would be counted \
                 twice, once by id and once by number",
                dir.display(),
                if what.contains(" and ") {
                    "participants.csv has no `number` column to map them"
                } else {
                    "participants.csv, which maps them, is missing"
                }
            )
        );
        assert!(!out.exists(), "nothing is written for a study that is refused");
    };
    refused("likert.csv names");
    // participants.csv naming them by id too, without the `number` column
    std::fs::copy(fixture().join("participants.csv"), dir.join("participants.csv")).unwrap();
    rename_participants(&dir, "participants.csv", bot, None);
    refused("likert.csv and participants.csv name");

    // Named by number, as the records are, the ratings need no participants.csv (the
    // documented way): the six participants, nobody excluded.
    let plain = tmp.path().join("plain");
    copy_fixture(&plain);
    std::fs::remove_file(plain.join("participants.csv")).unwrap();
    let a = analyze(&plain, &tmp.path().join("plain-out"));
    assert_eq!(a.participants, ["0", "1", "2", "3", "4", "5"]);
    assert!(a.exclusions.is_empty(), "{:?}", a.exclusions);
    assert_eq!(a.likert["trust"].participants.len(), 6);
    assert!(
        a.notes
            .iter()
            .any(|n| n.starts_with("participants.csv is missing")),
        "{:?}",
        a.notes
    );
}

#[test]
fn a_study_that_holds_no_participants_is_refused_saying_so() {
    // A study no one has taken part in, exported with header lines alone or (as exports once
    // were) empty files: the empty likert.csv was refused as having no `participant` column.
    for headers in [true, false] {
        let tmp = temp("nobody");
        let dir = tmp.path().join("study");
        for file in [
            "bait-trust/steps.csv",
            "bait-trust/episodes.csv",
            "likert.csv",
            "participants.csv",
        ] {
            let text = std::fs::read_to_string(fixture().join(file)).unwrap();
            let header = format!("{}\n", text.lines().next().unwrap());
            let path = dir.join(file);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, if headers { header.as_str() } else { "" }).unwrap();
        }
        let out = tmp.path().join("out");
        let err = analyze_folder(&dir, &out, &LabelConfig::default()).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "{}: the study holds no participants (no episode, step or rating is recorded)",
                dir.display()
            ),
            "header lines: {headers}"
        );
        assert!(!out.exists());
    }
}

#[test]
fn a_configuration_expecting_absurdly_many_episodes_allocates_nothing_for_them() {
    // The expected episode count comes from the folder's config.toml; once it sized an
    // allocation (u64::MAX: capacity overflow; 10^8: 2.4 GB). The most a configuration
    // accepts is the largest TOML integer.
    let tmp = temp("episodes");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let cfg = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    let cfg = cfg.replacen("episodes = 2\n", &format!("episodes = {}\n", i64::MAX), 1);
    std::fs::write(dir.join("config.toml"), cfg).unwrap();
    let a = analyze(&dir, &tmp.path().join("out"));
    // Nobody drove that many episodes: every participant is excluded from lane progress,
    // and the totals over no one are no value (they once read `0.00 ± 0.00`).
    assert!(a.lane_progress.participants.is_empty());
    assert!(
        a.exclusions.iter().any(|e| e.analysis == "lane progress"),
        "{:?}",
        a.exclusions
    );
    let report = std::fs::read_to_string(tmp.path().join("out").join("report.md")).unwrap();
    for c in ["bait-trust", "bait-infl", "bait-adapt"] {
        assert!(
            report.contains(&format!("| {c} | — (no participant complete) |")),
            "{report}"
        );
    }
}

#[test]
fn a_rating_of_a_condition_that_is_no_controller_is_refused() {
    // Once drawn into the figures: a 2 MB name took minutes to lay out.
    let tmp = temp("condition");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let likert = std::fs::read_to_string(dir.join("likert.csv")).unwrap();
    let long = "x".repeat(100_000);
    let first = likert.lines().nth(1).unwrap();
    let (p, rest) = first.split_once(',').unwrap();
    let (_, rest) = rest.split_once(',').unwrap();
    std::fs::write(dir.join("likert.csv"), format!("{likert}{p},{long},{rest}\n")).unwrap();
    let err = analyze_folder(&dir, &tmp.path().join("out"), &LabelConfig::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("likert.csv") && msg.contains("not a controller"),
        "{}",
        &msg[..msg.len().min(300)]
    );
    assert!(msg.len() < 1000, "the message quotes the name in full");
}

/// Sets the cell of `column` on (1-based) line `line` of a CSV file without quoted cells,
/// and writes it back with CRLF line ends (which the csv crate's own line count gets wrong).
fn set_cell_crlf(path: &Path, line: usize, column: &str, value: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let col = lines[0].split(',').position(|h| h == column).unwrap();
    let mut cells: Vec<String> = lines[line - 1].split(',').map(String::from).collect();
    cells[col] = value.into();
    lines[line - 1] = cells.join(",");
    std::fs::write(path, lines.join("\r\n") + "\r\n").unwrap();
}

#[test]
fn a_lane_progress_that_is_no_number_or_too_large_is_refused_naming_the_file_line_and_column() {
    // Once reported as `NaN ± NaN` and drawn as NaN ticks; then refused naming neither the
    // line nor the column, and 1e308 still overflowed the totals and their spread to inf.
    for (bad, why) in [
        ("NaN", "NaN is not a finite number"),
        ("-inf", "-inf is not a finite number"),
        ("1e999", "inf is not a finite number"),
        (
            "1e308",
            "1e308 is beyond ±1e150 (larger values overflow the sums of the statistics)",
        ),
    ] {
        let tmp = temp("nan");
        let dir = tmp.path().join("study");
        copy_fixture(&dir);
        let path = dir.join("bait-infl").join("episodes.csv");
        set_cell_crlf(&path, 5, "lane_progress", bad);
        let err = analyze_folder(&dir, &tmp.path().join("out"), &LabelConfig::default()).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!("{}: line 5: column `lane_progress`: {why}", path.display()),
            "{bad}"
        );
    }
}

#[test]
fn lane_progress_whose_totals_would_overflow_is_refused() {
    // Every episode within the bound, 14 000 of them: once reported as `0.00 ± inf`.
    let tmp = temp("totals");
    let dir = tmp.path().join("study");
    let folder = dir.join("bait-trust");
    std::fs::create_dir_all(&folder).unwrap();
    let episodes = 14_000;
    let cfg = std::fs::read_to_string(fixture().join("config.toml")).unwrap();
    let cfg = cfg.replacen("episodes = 2\n", &format!("episodes = {episodes}\n"), 1);
    std::fs::write(dir.join("config.toml"), cfg).unwrap();
    std::fs::copy(fixture().join("bait-trust/steps.csv"), folder.join("steps.csv")).unwrap();
    let text = std::fs::read_to_string(fixture().join("bait-trust/episodes.csv")).unwrap();
    let mut rows = format!("{}\n", text.lines().next().unwrap());
    for (participant, lane) in [(0, "1e150"), (1, "-1e150")] {
        for e in 0..episodes {
            rows.push_str(&format!(
                "bait-trust,{participant},{e},{lane},false,false,15.0,0.7,0.7,0.0,0,4\n"
            ));
        }
    }
    let path = folder.join("episodes.csv");
    std::fs::write(&path, rows).unwrap();
    let err = analyze_folder(&dir, &tmp.path().join("out"), &LabelConfig::default()).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: participant 0, `bait-trust`: `lane_progress` sums to 1.400e154 in magnitude over \
             14000 episodes, beyond ±1e150 (larger totals overflow the sums of the statistics)",
            path.display()
        )
    );
}

#[test]
fn a_damaged_episodes_column_the_analysis_does_not_read_refuses_nothing() {
    // min_distance, phi_gt_end, phi_hat_end and beta feed no computation and no output.
    let tmp = temp("unread");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let path = dir.join("bait-trust").join("episodes.csv");
    for (line, column) in [
        (2, "min_distance"),
        (3, "phi_gt_end"),
        (4, "phi_hat_end"),
        (5, "beta"),
    ] {
        set_cell_crlf(&path, line, column, "NaN");
    }
    let out = tmp.path().join("out");
    let reference = tmp.path().join("reference");
    assert_eq!(analyze(&dir, &out), analyze(&fixture(), &reference));
    for f in ["stats.json", "details.json"] {
        let read = |dir: &Path| std::fs::read_to_string(dir.join(f)).unwrap();
        assert_eq!(read(&out), read(&reference), "{f}");
    }
}

#[test]
fn two_condition_folders_holding_the_same_controller_are_refused_naming_both() {
    // Once analysed together: labels and episodes are matched by controller, trial, episode
    // and step, so the copy's rows mixed with the original's.
    let tmp = temp("split");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let copy = dir.join("bait-trust-again");
    std::fs::create_dir(&copy).unwrap();
    for f in ["episodes.csv", "steps.csv"] {
        std::fs::copy(dir.join("bait-trust").join(f), copy.join(f)).unwrap();
    }
    let out = tmp.path().join("out");
    let err = analyze_folder(&dir, &out, &LabelConfig::default()).unwrap_err();
    assert!(
        err.to_string().starts_with(&format!(
            "{} and {} both hold rows of controller `bait-trust` in their steps.csv: ",
            dir.join("bait-trust").display(),
            copy.display()
        )),
        "{err}"
    );
    // the same controller in two folders' episodes.csv alone
    std::fs::remove_dir_all(&copy).unwrap();
    let infl = dir.join("bait-infl").join("episodes.csv");
    let text = std::fs::read_to_string(&infl).unwrap();
    std::fs::write(&infl, text.replace("\nbait-infl,", "\nbait-trust,")).unwrap();
    let err = analyze_folder(&dir, &out, &LabelConfig::default()).unwrap_err();
    assert!(
        err.to_string().starts_with(&format!(
            "{} and {} both hold rows of controller `bait-trust` in their episodes.csv: ",
            dir.join("bait-infl").display(),
            dir.join("bait-trust").display()
        )),
        "{err}"
    );
    assert!(!out.exists(), "nothing is written for a study that is refused");
}

#[test]
fn likert_lines_are_the_lines_of_the_file_with_crlf_line_ends_blank_lines_and_quoted_line_breaks() {
    // The csv crate's own line numbers, once reported, are one short after each CRLF line end
    // and blank line.
    let tmp = temp("likert-lines");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let path = dir.join("likert.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut rows: Vec<String> = text.lines().map(String::from).collect();
    // participant 3 leaves trust of bait-trust unrated (an empty cell)
    let bad = rows
        .iter()
        .position(|l| l.starts_with("3,bait-trust,") && l.contains(",trust,"))
        .unwrap();
    rows[bad] = rows[bad].rsplit_once(',').unwrap().0.to_string() + ",";
    rows.push("0,bait-trust,1,patience,5".into());
    // a blank line after the header, and an `order` cell (not read) holding a line break
    let (p, rest) = rows[1].split_once(',').unwrap();
    let (c, rest) = rest.split_once(',').unwrap();
    let (_, rest) = rest.split_once(',').unwrap();
    rows[1] = format!("{p},{c},\"1\r\nfirst\",{rest}");
    rows.insert(1, String::new());
    std::fs::write(&path, rows.join("\r\n") + "\r\n").unwrap();
    // every row after the first is two lines further down the file
    let (bad_line, last_line) = (bad + 3, rows.len() + 1);

    let a = analyze(&dir, &tmp.path().join("out"));
    let trust: Vec<&str> = a
        .exclusions
        .iter()
        .filter(|e| e.analysis == "likert: trust")
        .map(|e| e.reason.as_str())
        .collect();
    assert_eq!(
        trust,
        [format!(
            "`trust` for `bait-trust` (likert.csv line {bad_line}): the rating is empty (not given)"
        )]
    );
    assert!(
        a.notes
            .contains(&format!("likert.csv line {last_line}: unknown item `patience`")),
        "{:?}",
        a.notes
    );

    // a rating off the scale is refused naming its line and column
    let mut off = rows.clone();
    off[bad + 1].push('9');
    std::fs::write(&path, off.join("\r\n") + "\r\n").unwrap();
    let err = analyze_folder(&dir, &tmp.path().join("out3"), &LabelConfig::default()).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: line {bad_line}, column 5 (`value`): `9` is not on the scale (a rating is an \
             integer 1–7)",
            path.display()
        )
    );

    // a refused row names its line too
    rows[last_line - 2] = "0,nobody,1,comfort,5".into();
    std::fs::write(&path, rows.join("\r\n") + "\r\n").unwrap();
    let err = analyze_folder(&dir, &tmp.path().join("out2"), &LabelConfig::default()).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: line {last_line}: condition `nobody` is not a controller's name",
            path.display()
        )
    );
}

#[test]
fn a_duplicated_episode_row_is_refused_naming_the_file_and_both_lines() {
    // Once analysed as a participant who had not finished the condition ("finished 2 of 2
    // episodes"), though every episode was there.
    let tmp = temp("duplicate-episode");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let path = dir.join("bait-infl").join("episodes.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert!(rows[2].starts_with("bait-infl,0,1,"), "{}", rows[2]);
    std::fs::write(&path, format!("{text}{}\n", rows[2])).unwrap();
    let out = tmp.path().join("out");
    let err = analyze_folder(&dir, &out, &LabelConfig::default()).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: line {}: a duplicate row: controller bait-infl, trial 0, episode 1 is already \
             on line 3",
            path.display(),
            rows.len() + 1
        )
    );
    assert!(!out.exists(), "nothing is written for a study that is refused");
}

#[test]
fn a_condition_with_no_participant_to_total_is_drawn_without_a_bar() {
    // Nobody completed the three episodes the configuration expects: the totals are over no
    // one, and were drawn as bars at 0 labelled 0.0, which reads as a measured zero.
    let tmp = temp("no-bars");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let cfg = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    std::fs::write(
        dir.join("config.toml"),
        cfg.replacen("episodes = 2\n", "episodes = 3\n", 1),
    )
    .unwrap();
    let out = tmp.path().join("out");
    let a = analyze(&dir, &out);
    assert!(a.lane_progress.participants.is_empty());
    let figure = |out: &Path| std::fs::read_to_string(out.join("figures/lane_progress.svg")).unwrap();
    let bars = |svg: &str| svg.matches(r#"fill-opacity="0.85""#).count();
    let svg = figure(&out);
    assert_eq!(svg.matches(">no data</text>").count(), 3, "{svg}");
    assert_eq!(bars(&svg), 0, "{svg}");
    // with participants, every condition has its bar
    let complete = tmp.path().join("complete");
    analyze(&fixture(), &complete);
    let svg = figure(&complete);
    assert!(!svg.contains("no data"), "{svg}");
    assert_eq!(bars(&svg), 3, "{svg}");
}

/// Rewrites `dir/file` (a CSV with a header) row by row: `edit(header, cells)`.
fn edit_rows(path: &Path, edit: impl Fn(&[String], &mut Vec<String>)) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut out = format!("{}\n", header.join(","));
    for l in lines {
        let mut cells: Vec<String> = l.split(',').map(String::from).collect();
        edit(&header, &mut cells);
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    std::fs::write(path, out).unwrap();
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

#[test]
fn an_undefined_pair_leaves_the_other_pairs_tested_and_the_family_at_three() {
    // bait-adapt made equal to bait-infl for every participant, in lane progress (every
    // episode) and in comfort: that pair is undefined; it once voided all three tests.
    let tmp = temp("tied-pair");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    let infl = std::fs::read_to_string(dir.join("bait-infl/episodes.csv")).unwrap();
    let lp: BTreeMap<(String, String), String> = infl
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            ((c[1].to_string(), c[2].to_string()), c[3].to_string())
        })
        .collect();
    edit_rows(&dir.join("bait-adapt/episodes.csv"), |_, c| {
        c[3] = lp[&(c[1].clone(), c[2].clone())].clone();
    });
    let ratings = std::fs::read_to_string(dir.join("likert.csv")).unwrap();
    let comfort_infl: BTreeMap<String, String> = ratings
        .lines()
        .filter(|l| l.contains(",bait-infl,") && l.contains(",comfort,"))
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[0].to_string(), c[4].to_string())
        })
        .collect();
    edit_rows(&dir.join("likert.csv"), |h, c| {
        if c[col(h, "condition")] == "bait-adapt" && c[col(h, "item")] == "comfort" {
            c[4] = comfort_infl[&c[0]].clone();
        }
    });
    let out = tmp.path().join("out");
    let a = analyze(&dir, &out);
    // SciPy 1.17: wilcoxon(trust, infl) and ttest_rel(trust, infl) on the totals; the same
    // for (trust, adapt); comfort: wilcoxon(trust, infl).
    let check = |pairs: &Pairwise<PairwiseWilcoxon>, w: f64, p: f64, what: &str| {
        let pairs = pairs.value().unwrap_or_else(|| panic!("{what}: {pairs:?}"));
        assert_eq!(pairs.len(), 3, "{what}");
        for pair in &pairs[..2] {
            let t = pair.test.value().unwrap_or_else(|| panic!("{what}: {pair:?}"));
            close(t.statistic, w, what);
            close(t.p, p, what);
            close(t.p_bonferroni, (3.0 * p).min(1.0), what);
        }
        assert_eq!(
            (pairs[2].a.as_str(), pairs[2].b.as_str()),
            ("bait-infl", "bait-adapt")
        );
        match &pairs[2].test {
            Computed::NotComputed(why) => assert!(why.contains("all paired differences are zero"), "{why}"),
            v => panic!("{what}: {v:?}"),
        }
    };
    check(&a.lane_progress.wilcoxon, 8.0, 0.6875, "lane progress");
    check(&a.likert["comfort"].wilcoxon, 0.0, 0.03125, "comfort");
    let t = a.lane_progress.paired_t.value().unwrap();
    assert_eq!(t.len(), 3);
    for pair in &t[..2] {
        let t = pair.test.value().unwrap();
        close(t.t, -0.5252767353749014, "t");
        close(t.p, 0.6218423969697006, "t p");
        close(t.p_bonferroni, 1.0, "t p_bonf");
    }
    assert!(matches!(t[2].test, Computed::NotComputed(_)));

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| bait-infl | bait-adapt | — | — | not computed: paired t-test: undefined"),
        "{report}"
    );
    assert!(
        report.contains("| bait-infl | bait-adapt | — | — (not computed: wilcoxon: undefined"),
        "{report}"
    );
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    let w = stats["likert"]["comfort"]["wilcoxon"].as_array().unwrap();
    assert_eq!(w.len(), 3);
    assert!(w[2]["p"].is_null() && w[2]["statistic"].is_null());
    close(
        w[0]["p_bonferroni"].as_f64().unwrap(),
        0.09375,
        "stats.json p_bonf",
    );
}

/// Adds a `bot` column to participants.csv: `bot(participant)`.
fn mark_bots(dir: &Path, bot: impl Fn(&str) -> bool) {
    let path = dir.join("participants.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let mut out = format!("{},bot\n", lines.next().unwrap());
    for l in lines {
        let p = l.split(',').next().unwrap();
        out.push_str(&format!("{l},{}\n", bot(p)));
    }
    std::fs::write(path, out).unwrap();
}

#[test]
fn bots_beside_people_are_left_out_and_a_study_of_bots_alone_says_so() {
    let tmp = temp("bots");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    mark_bots(&dir, |p| p.parse::<u32>().unwrap() < 3);
    let out = tmp.path().join("out");
    let a = analyze(&dir, &out);
    assert_eq!(a.participants, ["3", "4", "5"]);
    assert_eq!((a.bots_left_out, a.bots_analysed), (3, 0));
    assert_eq!(a.lane_progress.participants, ["3", "4", "5"]);
    assert_eq!(a.likert["trust"].participants, ["3", "4", "5"]);
    for t in a.table1.values() {
        assert_eq!(t.participants, ["3", "4", "5"]);
        assert_eq!(t.truth_participants, ["3", "4", "5"]);
    }
    assert!(a.exclusions.is_empty(), "{:?}", a.exclusions);
    // the Friedman test on the people alone (reference.json's totals of 3, 4, 5)
    let r = reference();
    let people = LongTable::from_matrix(
        a.participants.clone(),
        r.conditions.clone(),
        r.lane_progress.totals[3..].to_vec(),
    )
    .unwrap();
    close(
        a.lane_progress.friedman.value().unwrap().chi2,
        friedman(&people).unwrap().chi2,
        "χ² of the people",
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("**3 simulated participants (`bot` = true in participants.csv) left out**"),
        "{report}"
    );
    assert!(
        report.contains("| bait-trust | ground truth (n = 3) |"),
        "{report}"
    );
    assert!(
        report.contains("| bait-trust | pseudo-labels (n = 3) |"),
        "{report}"
    );
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    assert_eq!(stats["participants"]["analysed"], 3);
    assert_eq!(stats["participants"]["bots_left_out"], 3);
    assert!(!out.join("figures/phi_labels/participant_0.png").exists());

    // kept beside the people when asked: all six analysed, three said to be bots
    let kept = bait_lab::study::analyze_folder_with(
        &dir,
        &tmp.path().join("out-kept"),
        &LabelConfig::default(),
        bait_lab::study::Bots::Kept,
    )
    .unwrap()
    .analysis;
    assert_eq!(kept.participants.len(), 6);
    assert_eq!((kept.bots_left_out, kept.bots_analysed), (0, 3));
    assert_eq!(kept.lane_progress.participants.len(), 6);
    let report = std::fs::read_to_string(tmp.path().join("out-kept/report.md")).unwrap();
    assert!(
        report.contains("**3 of the 6 participants are simulated**"),
        "{report}"
    );
    assert!(!report.contains("Every participant is simulated"), "{report}");

    // bots alone: analysed, and said to be bots
    let only = tmp.path().join("only");
    copy_fixture(&only);
    mark_bots(&only, |_| true);
    let a = analyze(&only, &tmp.path().join("out-only"));
    assert_eq!((a.bots_left_out, a.bots_analysed), (0, 6));
    assert_eq!(a.participants.len(), 6);
    let report = std::fs::read_to_string(tmp.path().join("out-only/report.md")).unwrap();
    assert!(report.contains("**Every participant is simulated**"), "{report}");
    assert!(
        report.contains("| bait-trust | ground truth (n = 6) |"),
        "{report}"
    );

    // a `bot` cell that is neither is refused naming line and column
    let bad = tmp.path().join("bad");
    copy_fixture(&bad);
    mark_bots(&bad, |_| true);
    let path = bad.join("participants.csv");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replacen(",true\n", ",maybe\n", 1);
    std::fs::write(&path, text).unwrap();
    let err = analyze_folder(&bad, &tmp.path().join("out-bad"), &LabelConfig::default()).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: line 2, column 4 (`bot`): `maybe` is not `true` or `false`",
            path.display()
        )
    );
}

#[test]
fn an_item_no_participant_completes_shows_no_nan_and_the_right_minimum() {
    let tmp = temp("nan");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    filter_lines(&dir.join("likert.csv"), |l| {
        !(l.contains(",bait-infl,") && l.contains(",comfort,"))
    });
    let out = tmp.path().join("out");
    let a = analyze(&dir, &out);
    assert!(a.likert["comfort"].participants.is_empty());
    assert_eq!(a.likert["comfort"].median["bait-trust"], None);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!report.contains("NaN"), "{report}");
    assert!(
        report.contains("| bait-trust | — (no participant complete) | 5 |"),
        "{report}"
    );
    assert!(
        report.contains("Friedman test not computed: need at least 2 subjects, got 0."),
        "{report}"
    );
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    assert!(stats["likert"]["comfort"]["median"]["bait-trust"].is_null());
}

#[test]
fn analyze_over_an_earlier_analysis_replaces_it_whole_and_refuses_a_folder_of_other_files() {
    let tmp = temp("swap");
    let out = tmp.path().join("out");
    analyze(&fixture(), &out);
    // a figure of a participant since removed from the data, and a write left half-done
    let stale = out.join("figures/phi_labels/participant_99.png");
    std::fs::write(&stale, b"old").unwrap();
    std::fs::write(out.join("report.md"), b"old").unwrap();
    let again = analyze_folder(&fixture(), &out, &LabelConfig::default()).unwrap();
    assert!(!stale.exists(), "a stale figure survived");
    assert!(std::fs::read_to_string(out.join("report.md"))
        .unwrap()
        .starts_with("# User study"));
    for f in &again.files {
        assert!(f.starts_with(&out) && f.is_file(), "{}", f.display());
    }
    // nothing left beside it
    let beside: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(beside, [std::ffi::OsString::from("out")]);

    // a folder holding a file analyze does not write is refused, and kept as it was
    let mine = tmp.path().join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("thesis.tex"), b"mine").unwrap();
    let err = analyze_folder(&fixture(), &mine, &LabelConfig::default()).unwrap_err();
    assert!(
        err.to_string().starts_with(&format!(
            "{}: holds `thesis.tex`, which `bait study analyze` does not write",
            mine.display()
        )),
        "{err}"
    );
    assert_eq!(std::fs::read(mine.join("thesis.tex")).unwrap(), b"mine");
    assert_eq!(std::fs::read_dir(&mine).unwrap().count(), 1);
}

#[test]
fn a_study_without_config_toml_is_refused_naming_the_file() {
    let tmp = temp("no-config");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    std::fs::remove_file(dir.join("config.toml")).unwrap();
    let out = tmp.path().join("out");
    let err = analyze_folder(&dir, &out, &LabelConfig::default()).unwrap_err();
    assert!(
        err.to_string().starts_with(&format!(
            "{} is missing: the pseudo-labels' human model",
            dir.join("config.toml").display()
        )),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn a_condition_folder_without_steps_csv_keeps_its_lane_progress() {
    let tmp = temp("no-steps");
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    std::fs::remove_file(dir.join("bait-trust/steps.csv")).unwrap();
    let a = analyze(&dir, &tmp.path().join("out"));
    assert_eq!(
        a.lane_progress.conditions,
        ["bait-trust", "bait-infl", "bait-adapt"]
    );
    assert_eq!(a.lane_progress.participants.len(), 6);
    let r = reference();
    close(
        a.lane_progress.friedman.value().unwrap().chi2,
        r.lane_progress.friedman.chi2,
        "lane progress χ²",
    );
    assert!(
        a.notes.iter().any(|n| n.starts_with(&format!(
            "{} is missing: lane progress of this folder from its episodes.csv",
            dir.join("bait-trust/steps.csv").display()
        ))),
        "{:?}",
        a.notes
    );
    assert!(
        !a.notes.iter().any(|n| n.contains("no recorded episodes")),
        "{:?}",
        a.notes
    );
    assert!(!a.table1.contains_key("bait-trust"));
    assert!(a.exclusions.is_empty(), "{:?}", a.exclusions);
}

#[test]
fn a_rating_or_order_that_is_a_typo_is_refused_naming_file_line_and_column() {
    let tmp = temp("typos");
    for (i, (file, from, to, want)) in [
        (
            "likert.csv",
            "0,bait-trust,1,comfort,6",
            "0,bait-trust,1,comfort,seven",
            "line 2, column 5 (`value`): `seven` is not a number (a rating is an integer 1–7)",
        ),
        (
            "likert.csv",
            "0,bait-trust,1,comfort,6",
            "0,bait-trust,1,comfort,NaN",
            "line 2, column 5 (`value`): `NaN` is not on the scale (a rating is an integer 1–7)",
        ),
        (
            "likert.csv",
            "0,bait-trust,1,comfort,6",
            "0,bait-trust,1,comfort,4.5",
            "line 2, column 5 (`value`): `4.5` is not on the scale (a rating is an integer 1–7)",
        ),
        (
            "participants.csv",
            "0,bait-trust;",
            "0,bait-trsut;",
            "line 2, column 2 (`order`): condition `bait-trsut` is not a controller's name",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let dir = tmp.path().join(format!("study-{i}"));
        copy_fixture(&dir);
        let path = dir.join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(from));
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
        let err = analyze_folder(&dir, &tmp.path().join("out"), &LabelConfig::default()).unwrap_err();
        assert_eq!(err.to_string(), format!("{}: {want}", path.display()));
    }
}

#[test]
fn a_condition_folder_or_episodes_the_study_does_not_list_are_refused() {
    let tmp = temp("other-study");
    // participants.csv lists only trust and infl: bait-adapt/ is another study's
    let dir = tmp.path().join("study");
    copy_fixture(&dir);
    edit_rows(&dir.join("participants.csv"), |_, c| {
        c[1] = c[1]
            .split(';')
            .filter(|c| *c != "bait-adapt")
            .collect::<Vec<_>>()
            .join(";");
    });
    let err = analyze_folder(&dir, &tmp.path().join("out"), &LabelConfig::default()).unwrap_err();
    assert!(
        err.to_string().starts_with(&format!(
            "{}: condition `bait-adapt` is in no participant's order",
            dir.join("bait-adapt").display()
        )),
        "{err}"
    );
    // config.toml expects 1 episode, the records hold 2: refused, not cut to the first
    let dir = tmp.path().join("study2");
    copy_fixture(&dir);
    let cfg = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    std::fs::write(
        dir.join("config.toml"),
        cfg.replacen("episodes = 2\n", "episodes = 1\n", 1),
    )
    .unwrap();
    let err = analyze_folder(&dir, &tmp.path().join("out"), &LabelConfig::default()).unwrap_err();
    assert!(
        err.to_string()
            .contains("participant 0 has 2 episodes of `bait-adapt`, more than the 1"),
        "{err}"
    );
}

#[test]
fn participants_are_named_by_their_id_in_exclusions_and_figures() {
    let tmp = temp("named");
    let dir = tmp.path().join("study");
    copy_fixture_named_by_id(&dir, |n| format!("P/{n}"));
    filter_lines(&dir.join("likert.csv"), |l| {
        !l.starts_with("P/1,bait-trust,1,trust,")
    });
    let out = tmp.path().join("out");
    let a = analyze(&dir, &out);
    let e: Vec<(&str, &str)> = a
        .exclusions
        .iter()
        .map(|e| (e.participant.as_str(), e.number.as_str()))
        .collect();
    assert_eq!(e, [("P/1", "1")]);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| P/1 (1) | likert: trust |"), "{report}");
    assert!(out.join("figures/phi_labels/participant_P_0.png").is_file());
    assert!(!out.join("figures/phi_labels/participant_0.png").exists());
}

#[test]
fn a_participant_number_that_is_no_whole_number_or_is_taken_twice_is_refused_naming_the_line() {
    // The number maps an id to the records' trial; once `x`, `1.0`, an empty cell or a
    // number two participants shared was taken as a key of its own, and the analysis went on
    // with one person's ratings on another's records or on none.
    // The error of the fixture named by id with the number on `line` set to `bad` (None: the
    // number of the first participant), and that first number.
    let refused = |line: usize, bad: Option<&str>| {
        let tmp = temp("number");
        let dir = tmp.path().join("study");
        copy_fixture_named_by_id(&dir, |n| format!("P-{n}"));
        let path = dir.join("participants.csv");
        let text = std::fs::read_to_string(&path).unwrap();
        let first = text
            .lines()
            .nth(1)
            .unwrap()
            .rsplit(',')
            .next()
            .unwrap()
            .to_string();
        set_cell_crlf(&path, line, "number", bad.unwrap_or(&first));
        let err = analyze_folder(&dir, &tmp.path().join("out"), &LabelConfig::default()).unwrap_err();
        (err.to_string(), first)
    };
    for (line, bad) in [(2, "x"), (2, "1.0"), (3, ""), (2, "-1")] {
        let (msg, _) = refused(line, Some(bad));
        let why = format!("line {line}, column");
        assert!(
            msg.contains(&why)
                && msg.contains(&format!(
                    "`{bad}` is not a participant number (a whole number from 0)"
                )),
            "{bad}: {msg}"
        );
    }
    let (msg, taken) = refused(3, None);
    assert!(
        msg.contains("line 3, column")
            && msg.contains(&format!(
                "participant number {taken} is also the number on line 2"
            )),
        "{msg}"
    );
}

#[test]
fn steps_that_do_not_cover_the_recorded_episodes_exclude_the_participant_from_table_i() {
    // Table I and the labels once kept a participant whose steps.csv had lost an episode,
    // or some steps of one, while episodes.csv still recorded them whole.
    let tmp = temp("steps-lost");
    let dir = tmp.path();
    copy_fixture(dir);
    let steps = dir.join("bait-trust").join("steps.csv");
    filter_lines(&steps, |l| {
        !l.starts_with("bait-trust,5,1,") && !l.starts_with("bait-trust,4,0,3,")
    });
    let a = analyze(dir, &dir.join("out"));
    let table: Vec<(&str, &str)> = a
        .exclusions
        .iter()
        .filter(|e| e.analysis == "table I: bait-trust")
        .map(|e| (e.participant.as_str(), e.reason.as_str()))
        .collect();
    assert_eq!(
        table,
        [
            (
                "4",
                "steps.csv holds 3 of the 4 steps episodes.csv records for episode 0 of `bait-trust`"
            ),
            (
                "5",
                "steps.csv holds 0 of the 4 steps episodes.csv records for episode 1 of `bait-trust`"
            ),
        ]
    );
    // The lane-progress analysis reads episodes.csv, which is whole.
    assert!(a.exclusions.iter().all(|e| e.analysis.starts_with("table I")));
    assert_eq!(a.lane_progress.participants.len(), 6);
}

#[test]
fn a_registered_participant_without_data_is_noted_and_neither_analysed_nor_counted() {
    // Someone who gave their demographics and closed the tab is in participants.csv only. They
    // were counted as analysed, and as the people beside whom every bot was left out.
    let tmp = temp("registered-only");
    let dir = tmp.path();
    copy_fixture(dir);
    let participants = dir.join("participants.csv");
    let text = std::fs::read_to_string(&participants).unwrap();
    let mut lines = text.lines();
    let mut bots = format!("{},bot\n", lines.next().unwrap());
    for l in lines {
        bots.push_str(&format!("{l},true\n"));
    }
    bots.push_str("6,bait-trust;bait-infl;bait-adapt,31,false\n");
    std::fs::write(&participants, bots).unwrap();
    let a = analyze(dir, &dir.join("out"));
    assert_eq!(a.participants.len(), 6, "{:?}", a.participants);
    assert_eq!((a.bots_analysed, a.bots_left_out), (6, 0));
    assert!(a.exclusions.iter().all(|e| e.participant != "6"));
    assert!(
        a.notes
            .iter()
            .any(|n| n == "1 registered participant without any episode or rating, not analysed: `6`"),
        "{:?}",
        a.notes
    );
    assert_eq!(a.lane_progress.participants.len(), 6);
}

#[test]
fn a_sequence_reported_converged_meets_the_tolerance_at_the_labels_written() {
    // Without the cost rule only the gradient can stop the solver; a sequence was reported
    // converged while its labels, the best iterate and not the last, had a gradient above the
    // tolerance (bait-trust, trial 0: 3.97e-7 against 1e-7).
    let tmp = temp("converged");
    let cfg = LabelConfig {
        tol_cost: 0.0,
        ..LabelConfig::default()
    };
    let out = tmp.path().join("out");
    analyze_folder(&fixture(), &out, &cfg).unwrap();
    let text = std::fs::read_to_string(out.join("labels_convergence.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (converged, grad) = (col("converged"), col("grad_rms"));
    let mut rows = 0;
    for l in lines {
        let cells: Vec<&str> = l.split(',').collect();
        if cells[converged] == "true" {
            let g: f64 = cells[grad].parse().unwrap();
            assert!(g <= cfg.tol_grad, "converged at grad_rms {g}: {l}");
            rows += 1;
        }
    }
    assert!(rows > 0, "no sequence converged: {text}");
}
