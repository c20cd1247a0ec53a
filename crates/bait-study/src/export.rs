//! `bait study export`: the database as files the rest of the project reads unchanged.
//!
//! - `DIR/<condition>/episodes.csv` and `steps.csv`: `bait run`'s format exactly
//!   ([`EpisodeRecord`], [`StepRecord`]), trial = participant number, the finished episodes
//!   of the conditions only (not the practice, not aborted attempts); the ground-truth
//!   columns are empty for people and filled for bots;
//! - `DIR/likert.csv`: `participant,condition,order,item,value`, long format, one row per
//!   item, with `discomfort` raw and `discomfort_reversed` (8 − raw) marked as the
//!   reverse-coded item;
//! - `DIR/comments.csv`: `participant,condition,order,comment`;
//! - `DIR/participants.csv`: `participant,number,gender,age,av_experience,bot,order` (the
//!   conditions in the participant's order, `;`-joined);
//! - `DIR/config.toml`: the study's configuration.
//!
//! The participants' own words (a comment, a gender) are written as typed, except that a
//! cell a spreadsheet would run as a formula (one that begins with `=`, `+`, `-`, `@`, a tab
//! or a carriage return) gets a leading apostrophe, which spreadsheets show as text.
//!
//! Every file is written atomically, and only once the whole database has been read and
//! checked: a bad cell ([`DbError::Cell`](crate::db::DbError::Cell)) or a missing column
//! is an input error and nothing is written. Every CSV file has its header line, also
//! when it has no rows (a study no one has taken part in yet).

use crate::db::StudyDb;
use crate::protocol::{likert_value, LIKERT_ITEMS};
use crate::StudyError;
use bait::control::ControllerKind;
use bait_lab::records::{write_atomic, write_csv, EpisodeRecord, StepRecord};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::path::Path;

/// A row of `likert.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LikertRow {
    /// Participant id.
    pub participant: String,
    /// Controller.
    pub condition: String,
    /// Position of the condition in the participant's order (1 = first).
    pub order: usize,
    /// comfort, discomfort, discomfort_reversed, trust or anticipation.
    pub item: String,
    /// 1–7.
    pub value: u8,
}

#[derive(Serialize, Deserialize)]
struct CommentRow<'a> {
    participant: &'a str,
    condition: &'a str,
    order: usize,
    comment: Cow<'a, str>,
}

#[derive(Serialize, Deserialize)]
struct ParticipantRow<'a> {
    participant: &'a str,
    number: usize,
    gender: Cow<'a, str>,
    age: u32,
    av_experience: &'a str,
    bot: bool,
    order: String,
}

/// One condition's part of an export.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConditionSummary {
    /// Controller.
    pub condition: String,
    /// Finished episodes exported.
    pub episodes: usize,
    /// Their steps.
    pub steps: usize,
    /// Median and 99th percentile of the stored step latency (input window closed → next
    /// control sent, ms) over every step of the condition, None without steps.
    pub latency_ms: Option<(f64, f64)>,
    /// Attempts at its episodes that were aborted (not exported): most were driven again, but
    /// a participant who left has theirs here too.
    pub aborted: usize,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExportSummary {
    /// Per condition.
    pub conditions: Vec<ConditionSummary>,
    /// Participants.
    pub participants: usize,
    /// Likert rows.
    pub likert_rows: usize,
}

impl ExportSummary {
    /// What the user should be told beyond the counts: that the study holds no
    /// participants yet, when it does not.
    pub fn note(&self) -> Option<&'static str> {
        (self.participants == 0)
            .then_some("the study holds no participants yet: every file has its header and no rows")
    }
}

/// A participant's text as a CSV cell: as typed, or with a leading apostrophe when a
/// spreadsheet would otherwise run it as a formula (OWASP's advice on CSV injection).
fn spreadsheet_text(text: &str) -> Cow<'_, str> {
    if text.starts_with(['=', '+', '-', '@', '\t', '\r']) {
        Cow::Owned(format!("'{text}"))
    } else {
        Cow::Borrowed(text)
    }
}

/// The Likert rows of the database, in participant and block order.
pub fn likert_rows(db: &StudyDb) -> Result<Vec<LikertRow>, StudyError> {
    let mut rows = Vec::new();
    for r in db.responses()? {
        // The database's CHECK constraints keep ratings in 1..=7; a file edited or made
        // elsewhere may not (a reversed 9 would wrap around).
        for (v, (item, _)) in r.values.iter().zip(LIKERT_ITEMS) {
            likert_value(item, f64::from(*v)).map_err(|e| {
                StudyError::Input(format!(
                    "study database {}: table `responses`, row (participant {:?}, block {}): {e}",
                    db.path(),
                    r.participant,
                    r.block
                ))
            })?;
        }
        let [comfort, discomfort, trust, anticipation] = r.values;
        for (item, value) in [
            ("comfort", comfort),
            ("discomfort", discomfort),
            ("discomfort_reversed", 8 - discomfort),
            ("trust", trust),
            ("anticipation", anticipation),
        ] {
            rows.push(LikertRow {
                participant: r.participant.clone(),
                condition: r.controller.clone(),
                order: r.block,
                item: item.into(),
                value,
            });
        }
    }
    Ok(rows)
}

/// The records of one condition: (episodes, steps).
pub fn condition_records(
    db: &StudyDb,
    condition: &str,
) -> Result<(Vec<EpisodeRecord>, Vec<StepRecord>), StudyError> {
    let mut episodes = Vec::new();
    let mut steps = Vec::new();
    for (id, e) in db.episode_records(condition)? {
        steps.extend(db.step_records(id)?);
        episodes.push(e);
    }
    Ok((episodes, steps))
}

/// Exports the database at `db_path` into `out`.
pub fn export(db_path: &Path, out: &Path) -> Result<ExportSummary, StudyError> {
    let db = StudyDb::open_read_only(db_path)?;
    // Everything is read, and so checked, before anything is written: a bad cell anywhere
    // leaves no partial export behind.
    let conditions = db.meta("conditions")?.unwrap_or_default();
    let mut records = Vec::new();
    for condition in conditions.split(',').filter(|c| !c.is_empty()) {
        // Each condition names a folder of the export: only a controller's name may.
        if ControllerKind::from_name(condition).is_none() {
            return Err(StudyError::Input(format!(
                "study database {}: table `meta`, row (key \"conditions\"), column `value`: \
                 holds the text {} where a `,`-separated list of controller names is expected \
                 ({} is none)",
                db.path(),
                crate::db::show_text(&conditions),
                crate::db::show_text(condition)
            )));
        }
        let (episodes, steps) = condition_records(&db, condition)?;
        let aborted = db.aborted_attempts(condition)?;
        records.push((condition, episodes, steps, db.latencies(condition)?, aborted));
    }
    let likert = likert_rows(&db)?;
    let responses = db.responses()?;
    let participants = db.participants()?;
    let config = db.meta("config")?;

    let mut summary = ExportSummary::default();
    for (condition, episodes, steps, mut latency, aborted) in records {
        let dir = out.join(condition);
        write_csv(&dir.join("episodes.csv"), &episodes)?;
        write_csv(&dir.join("steps.csv"), &steps)?;
        latency.sort_by(f64::total_cmp);
        let quantile = |q: f64| latency[((latency.len() - 1) as f64 * q).round() as usize];
        summary.conditions.push(ConditionSummary {
            condition: condition.to_string(),
            episodes: episodes.len(),
            steps: steps.len(),
            latency_ms: (!latency.is_empty()).then(|| (quantile(0.5), quantile(0.99))),
            aborted,
        });
    }
    write_csv(&out.join("likert.csv"), &likert)?;
    summary.likert_rows = likert.len();
    let comments: Vec<CommentRow<'_>> = responses
        .iter()
        .map(|r| CommentRow {
            participant: &r.participant,
            condition: &r.controller,
            order: r.block,
            comment: spreadsheet_text(&r.comment),
        })
        .collect();
    write_csv(&out.join("comments.csv"), &comments)?;
    let rows: Vec<ParticipantRow<'_>> = participants
        .iter()
        .map(|p| ParticipantRow {
            participant: &p.participant,
            number: p.number,
            gender: spreadsheet_text(&p.gender),
            age: p.age,
            av_experience: &p.av_experience,
            bot: p.bot,
            order: p
                .conditions
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(";"),
        })
        .collect();
    write_csv(&out.join("participants.csv"), &rows)?;
    summary.participants = rows.len();
    if let Some(cfg) = config {
        write_atomic(&out.join("config.toml"), cfg.as_bytes())?;
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::Response;

    #[test]
    fn a_participants_text_that_a_spreadsheet_would_run_is_exported_as_text() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("study.sqlite");
        let mut db = StudyDb::open(&path, &[("conditions", "bait-trust".into())]).unwrap();
        let formula = "=HYPERLINK(\"http://x\",\"click\")";
        db.register("P1", formula, 30, "no", false, |_| vec!["bait-trust".into()])
            .unwrap();
        db.register("P2", "female", 30, "no", false, |_| vec!["bait-trust".into()])
            .unwrap();
        for (participant, comment) in [("P1", "@SUM(A1)"), ("P2", "fine, =) so to say")] {
            db.insert_response(&Response {
                participant: participant.into(),
                block: 1,
                label: "Vehicle A".into(),
                controller: "bait-trust".into(),
                values: [4; 4],
                comment: comment.into(),
            })
            .unwrap();
        }
        drop(db);
        let out = tmp.path().join("export");
        export(&path, &out).unwrap();
        let column = |file: &str, name: &str| -> Vec<String> {
            let mut r = csv::Reader::from_path(out.join(file)).unwrap();
            let at = r.headers().unwrap().iter().position(|h| h == name).unwrap();
            r.records().map(|row| row.unwrap()[at].to_string()).collect()
        };
        assert_eq!(
            column("participants.csv", "gender"),
            [format!("'{formula}"), "female".into()]
        );
        assert_eq!(
            column("comments.csv", "comment"),
            ["'@SUM(A1)", "fine, =) so to say"]
        );
        for (text, cell) in [
            ("-1+2", "'-1+2"),
            ("+1", "'+1"),
            ("\tx", "'\tx"),
            ("a=b", "a=b"),
            ("", ""),
        ] {
            assert_eq!(spreadsheet_text(text), cell);
        }
    }
}
