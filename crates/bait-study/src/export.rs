//! `bait study export`: the database as files the rest of the project reads unchanged.
//!
//! - `DIR/<condition>/episodes.csv` and `steps.csv`: `bait run`'s format exactly
//!   ([`EpisodeRecord`], [`StepRecord`]), trial = participant number, the finished episodes
//!   of the conditions only (not the practice, not aborted attempts); the ground-truth
//!   columns are empty for people and filled for bots;
//! - `DIR/<condition>/live.csv`: what the database holds of those steps beyond `bait run`'s
//!   format, one row per row of `steps.csv`, in the same order ([`LiveRow`]):
//!   `participant,trial,episode,step` (participant id, participant number, episode, step), the
//!   driver's own time-mean wheel and pedal input over the step (`input_steer`,
//!   `input_accel`: `steps.csv`'s `human_steer`, `human_accel` are the grid action it was
//!   snapped to), `input_samples` (input messages of the step), `invalid_inputs` (clamped),
//!   `late_inputs` (for a step already closed), `latency_ms` (input window closed → next
//!   control sent), `plan_ms`, `filter_ms`, `wall_ms` (when the step was committed, ms since
//!   the Unix epoch) and the state after the step (`to_robot_x` … `to_human_v`);
//! - `DIR/likert.csv`: `participant,condition,order,item,value`, long format, one row per
//!   item, with `discomfort` raw and `discomfort_reversed` (8 − raw) marked as the
//!   reverse-coded item;
//! - `DIR/comments.csv`: `participant,condition,order,comment`;
//! - `DIR/participants.csv`: `participant,number,gender,age,av_experience,bot,order` (the
//!   conditions in the participant's order, `;`-joined);
//! - `DIR/sessions.csv`: every row of the database's `sessions` table (one per connection of
//!   a participant), by id, with its columns `id`, `participant`, `started_ms`, `ended_ms`,
//!   `end_reason`, `user_agent`, `resumed_block`, `resumed_episode`, `invalid_inputs` and
//!   `bad_messages` (times in ms since the Unix epoch; `ended_ms` and `end_reason` are empty
//!   for a session a killed server left open, and `ended_ms` alone once the next start of the
//!   server has marked it ended by the stop; `user_agent` is empty where the client sent none;
//!   the block and episode the session began at; the inputs clamped and the client messages
//!   refused over it);
//! - `DIR/config.toml`: the study's configuration, with `experiment.trials` set to one past
//!   the largest participant number (the range of `steps.csv`'s `trial`; at least 1) in place
//!   of the simulation's count, and a comment line that says so; a stored configuration that
//!   no longer loads (a database made by an older build, or edited) is written as stored.
//!
//! The participants' own words (a comment, a gender), the user agent a client sent and the
//! participant ids (plain as the server takes them, but a database may have been edited) are
//! written as typed, except that a cell a spreadsheet would run as a formula (one that begins
//! with `=`, `+`, `-`, `@`, a tab or a carriage return) gets a leading apostrophe, which
//! spreadsheets show as text.
//!
//! Every file is written atomically, and only once the whole database has been read and
//! checked: a bad cell ([`DbError::Cell`](crate::db::DbError::Cell)) or a missing column
//! is an input error and nothing is written. Every CSV file has its header line, also
//! when it has no rows (a study no one has taken part in yet).

use crate::db::{StoredStep, StudyDb};
use crate::protocol::{likert_value, LIKERT_ITEMS};
use crate::StudyError;
use bait::control::ControllerKind;
use bait_lab::records::{write_atomic, write_csv, EpisodeRecord, StepRecord};
use bait_lab::study::{
    COMMENTS_TABLE, EXPORT_TABLES, LIKERT_TABLE, LIVE_FILE, PARTICIPANTS_TABLE, SESSIONS_TABLE,
};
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
    participant: Cow<'a, str>,
    condition: &'a str,
    order: usize,
    comment: Cow<'a, str>,
}

/// A row of `<condition>/live.csv`: what the database holds of a step beyond its row of
/// `steps.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiveRow {
    /// Participant id.
    pub participant: String,
    /// Participant number (the `trial` of `steps.csv`).
    pub trial: usize,
    /// Episode index.
    pub episode: usize,
    /// Step index t.
    pub step: usize,
    /// The driver's time-mean steering over the step (rad).
    pub input_steer: f64,
    /// The driver's time-mean acceleration over the step (m/s²).
    pub input_accel: f64,
    /// Input messages received for the step.
    pub input_samples: usize,
    /// Inputs that were out of range or not finite (clamped).
    pub invalid_inputs: usize,
    /// Inputs that arrived for a step already closed.
    pub late_inputs: usize,
    /// Close of the step's input window → the next control handed to the socket (ms).
    pub latency_ms: f64,
    /// Controller `act` (ms).
    pub plan_ms: f64,
    /// Filter update (ms).
    pub filter_ms: f64,
    /// When the step was committed (ms since the Unix epoch).
    pub wall_ms: i64,
    /// s^{t+1}: the robot's x.
    pub to_robot_x: f64,
    /// s^{t+1}: the robot's y.
    pub to_robot_y: f64,
    /// s^{t+1}: the robot's heading.
    pub to_robot_theta: f64,
    /// s^{t+1}: the robot's speed.
    pub to_robot_v: f64,
    /// s^{t+1}: the human's x.
    pub to_human_x: f64,
    /// s^{t+1}: the human's y.
    pub to_human_y: f64,
    /// s^{t+1}: the human's heading.
    pub to_human_theta: f64,
    /// s^{t+1}: the human's speed.
    pub to_human_v: f64,
}

impl LiveRow {
    /// The row of a stored step of `participant`.
    fn new(participant: &str, s: &StoredStep) -> Self {
        let (r, x) = (&s.record, &s.extras);
        Self {
            participant: spreadsheet_text(participant).into_owned(),
            trial: r.trial,
            episode: r.episode,
            step: r.step,
            input_steer: x.input.steer,
            input_accel: x.input.accel,
            input_samples: x.input_samples,
            invalid_inputs: x.invalid_inputs,
            late_inputs: x.late_inputs,
            latency_ms: x.latency_ms,
            plan_ms: x.plan_ms,
            filter_ms: x.filter_ms,
            wall_ms: s.wall_ms,
            to_robot_x: x.to.robot.x,
            to_robot_y: x.to.robot.y,
            to_robot_theta: x.to.robot.theta,
            to_robot_v: x.to.robot.v,
            to_human_x: x.to.human.x,
            to_human_y: x.to.human.y,
            to_human_theta: x.to.human.theta,
            to_human_v: x.to.human.v,
        }
    }
}

#[derive(Serialize, Deserialize)]
struct SessionRow<'a> {
    id: i64,
    participant: Cow<'a, str>,
    started_ms: i64,
    ended_ms: Option<i64>,
    end_reason: Option<Cow<'a, str>>,
    user_agent: Cow<'a, str>,
    resumed_block: usize,
    resumed_episode: usize,
    invalid_inputs: usize,
    bad_messages: usize,
}

#[derive(Serialize, Deserialize)]
struct ParticipantRow<'a> {
    participant: Cow<'a, str>,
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
    /// Rows of `sessions.csv`.
    pub sessions: usize,
    /// Why `config.toml` is not the study's configuration with the participants' trials:
    /// the database holds none (nothing written), or one that no longer loads (written as
    /// stored). None when it is.
    pub config_problem: Option<String>,
}

impl ExportSummary {
    /// What the user should be told beyond the counts: that the study holds no participants
    /// yet, and what is wrong with its configuration ([`ExportSummary::config_problem`]).
    pub fn notes(&self) -> Vec<String> {
        let empty = (self.participants == 0).then(|| {
            "the study holds no participants yet: every file has its header and no rows".to_string()
        });
        empty.into_iter().chain(self.config_problem.clone()).collect()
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
                participant: spreadsheet_text(&r.participant).into_owned(),
                condition: r.controller.clone(),
                order: r.block,
                item: item.into(),
                value,
            });
        }
    }
    Ok(rows)
}

/// The rows of one condition's files: its finished episodes (not the practice, not aborted
/// attempts) by trial and episode, their steps, and the live rows of those steps.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConditionRecords {
    /// `episodes.csv`.
    pub episodes: Vec<EpisodeRecord>,
    /// `steps.csv`.
    pub steps: Vec<StepRecord>,
    /// `live.csv`: row i is of the step of `steps[i]`.
    pub live: Vec<LiveRow>,
}

/// The records of one condition.
pub fn condition_records(db: &StudyDb, condition: &str) -> Result<ConditionRecords, StudyError> {
    let mut records = ConditionRecords::default();
    for e in db.episode_records(condition)? {
        for s in db.episode_steps(e.id)? {
            records.live.push(LiveRow::new(&e.participant, &s));
            records.steps.push(s.record);
        }
        records.episodes.push(e.record);
    }
    Ok(records)
}

/// The files an export writes in a condition's folder.
const CONDITION_FILES: [&str; 3] = ["episodes.csv", "steps.csv", LIVE_FILE];

/// Whether `rel` (a path inside an export folder, `/`-separated) is one an export writes: a
/// condition's folder and its files, the top-level tables ([`EXPORT_TABLES`]) and
/// `config.toml`, and `bait label`'s labels (`labels.csv`, its default output, and the like).
fn export_owns(rel: &str, is_dir: bool) -> bool {
    let condition = |name: &str| ControllerKind::from_name(name).is_some();
    match rel.split('/').collect::<Vec<_>>().as_slice() {
        [folder] if is_dir => condition(folder),
        [file] => {
            EXPORT_TABLES.contains(file)
                || *file == "config.toml"
                || (file.starts_with("labels") && file.ends_with(".csv"))
        }
        [folder, file] if !is_dir => condition(folder) && CONDITION_FILES.contains(file),
        _ => false,
    }
}

/// Refuses an `out` that holds anything but an earlier export (and `bait label`'s labels,
/// derived from it), which [`export`] replaces as a whole: a folder of the user's own is never
/// removed, and no file of an earlier study survives into the new export.
fn check_replaceable(out: &Path) -> Result<(), StudyError> {
    let refuse =
        |why: String| StudyError::Input(format!("invalid value for `--out`: {}: {why}", out.display()));
    match bait_lab::records::foreign_entry(out, export_owns).map_err(refuse)? {
        None => Ok(()),
        Some(rel) => Err(refuse(format!(
            "holds {}, which no export wrote; an export replaces its folder as a whole, so choose an \
             empty or new folder",
            out.join(rel).display()
        ))),
    }
}

/// Exports the database at `db_path` into the folder `out`: made in a sibling folder and moved
/// into place once complete, replacing an earlier export there as a whole (a folder that holds
/// anything else is refused, before the database is read).
pub fn export(db_path: &Path, out: &Path) -> Result<ExportSummary, StudyError> {
    if bait_lab::records::folder_name(out).is_none() {
        return Err(StudyError::Input(format!(
            "invalid value for `--out`: {} names no folder of its own (an export is made beside it, then \
             moved into place): give its name, e.g. `export`",
            out.display()
        )));
    }
    check_replaceable(out)?;
    bait_lab::records::write_whole(out, "export", |staged| export_into(db_path, staged))
}

/// Exports the database at `db_path` into the folder `out`, file by file.
fn export_into(db_path: &Path, out: &Path) -> Result<ExportSummary, StudyError> {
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
        let rows = condition_records(&db, condition)?;
        let aborted = db.aborted_attempts(condition)?;
        records.push((condition, rows, db.latencies(condition)?, aborted));
    }
    let likert = likert_rows(&db)?;
    let responses = db.responses()?;
    let participants = db.participants()?;
    let sessions = db.sessions()?;
    let config = db.meta("config")?;

    let mut summary = ExportSummary::default();
    for (condition, rows, mut latency, aborted) in records {
        let ConditionRecords {
            episodes,
            steps,
            live,
        } = rows;
        let dir = out.join(condition);
        write_csv(&dir.join("episodes.csv"), &episodes)?;
        write_csv(&dir.join("steps.csv"), &steps)?;
        write_csv(&dir.join(LIVE_FILE), &live)?;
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
    write_csv(&out.join(LIKERT_TABLE), &likert)?;
    summary.likert_rows = likert.len();
    let comments: Vec<CommentRow<'_>> = responses
        .iter()
        .map(|r| CommentRow {
            participant: spreadsheet_text(&r.participant),
            condition: &r.controller,
            order: r.block,
            comment: spreadsheet_text(&r.comment),
        })
        .collect();
    write_csv(&out.join(COMMENTS_TABLE), &comments)?;
    let rows: Vec<ParticipantRow<'_>> = participants
        .iter()
        .map(|p| ParticipantRow {
            participant: spreadsheet_text(&p.participant),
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
    write_csv(&out.join(PARTICIPANTS_TABLE), &rows)?;
    summary.participants = rows.len();
    let sessions: Vec<SessionRow<'_>> = sessions
        .iter()
        .map(|s| SessionRow {
            id: s.id,
            participant: spreadsheet_text(&s.participant),
            started_ms: s.started_ms,
            ended_ms: s.ended_ms,
            end_reason: s.end_reason.as_deref().map(Cow::Borrowed),
            user_agent: spreadsheet_text(s.user_agent.as_deref().unwrap_or_default()),
            resumed_block: s.resumed_block,
            resumed_episode: s.resumed_episode,
            invalid_inputs: s.invalid_inputs,
            bad_messages: s.bad_messages,
        })
        .collect();
    write_csv(&out.join(SESSIONS_TABLE), &sessions)?;
    summary.sessions = sessions.len();
    match config {
        Some(stored) => {
            let trials = participants.iter().map(|p| p.number + 1).max().unwrap_or(1);
            let (text, problem) = exported_config(&stored, trials);
            write_atomic(&out.join("config.toml"), text.as_bytes())?;
            summary.config_problem = problem;
        }
        None => {
            summary.config_problem = Some(
                "the database holds no configuration (its `meta` row `config` is missing): no \
                 config.toml was written, so `bait label` and `bait study analyze` take the defaults"
                    .into(),
            )
        }
    }
    Ok(summary)
}

/// The study's stored configuration as the export writes it: `experiment.trials` is the
/// study's `trials` (the participants, by number) instead of the simulation's count, which a
/// study never ran. A configuration that no longer loads is returned as stored, with why (the
/// records are exported all the same; what reads the file will refuse it, naming it).
fn exported_config(stored: &str, trials: usize) -> (String, Option<String>) {
    match bait::config::Config::from_toml_str(stored) {
        Ok(mut cfg) => {
            cfg.experiment.trials = trials;
            let text = format!(
                "# `bait study export`: experiment.trials = {trials} is one past the largest \
                 participant number (steps.csv's `trial`), not a simulation's count\n{}",
                cfg.to_toml_string()
            );
            (text, None)
        }
        Err(e) => (
            stored.to_string(),
            Some(format!(
                "the database's configuration no longer loads ({e}): config.toml holds it as \
                 stored, and `bait label` and `bait study analyze` will refuse it until it is mended"
            )),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::Response;

    #[test]
    fn the_exported_configuration_counts_the_participants_and_keeps_one_that_no_longer_loads() {
        let mut cfg = bait::config::Config::default();
        cfg.experiment.episodes = 3;
        let (text, problem) = exported_config(&cfg.to_toml_string(), 7);
        assert_eq!(problem, None);
        let read = bait::config::Config::from_toml_str(&text).unwrap();
        assert_eq!((read.experiment.trials, read.experiment.episodes), (7, 3));
        assert!(
            text.starts_with("# `bait study export`: experiment.trials = 7"),
            "{text}"
        );
        let stale = "[world]\ndt = 0.0\n";
        let (text, problem) = exported_config(stale, 7);
        assert_eq!(text, stale);
        assert!(problem.unwrap().contains("world.dt"));
    }

    #[test]
    fn a_participants_text_that_a_spreadsheet_would_run_is_exported_as_text() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("study.sqlite");
        let mut db = StudyDb::open(&path, &[("conditions", "bait-trust".into())]).unwrap();
        let formula = "=HYPERLINK(\"http://x\",\"click\")";
        db.register("P1", formula, 30, "no", false, |_| vec!["bait-trust".into()])
            .unwrap();
        // An id the server never takes, as an edited database may hold it.
        let id = "-A1+A2";
        db.register(id, "female", 30, "no", false, |_| vec!["bait-trust".into()])
            .unwrap();
        for (participant, comment) in [("P1", "@SUM(A1)"), (id, "fine, =) so to say")] {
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
        for file in ["participants.csv", "comments.csv", "likert.csv"] {
            let ids = column(file, "participant");
            assert!(
                ids.contains(&format!("'{id}")) && ids.contains(&"P1".to_string()),
                "{file}: {ids:?}"
            );
        }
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

    /// A database of one participant P1 who saw `conditions` (`,`-separated).
    fn one_participant_db(path: &Path, conditions: &str) {
        let mut db = StudyDb::open(path, &[("conditions", conditions.into())]).unwrap();
        let order: Vec<String> = conditions.split(',').map(String::from).collect();
        db.register("P1", "f", 30, "no", false, |_| order.clone())
            .unwrap();
    }

    #[test]
    fn an_export_replaces_an_earlier_one_whole_and_never_a_folder_of_the_users() {
        // Once an export into the folder of another study's export left that study's condition
        // folders in place, and the analysis paired its participants with the new study's.
        let tmp = tempfile::tempdir().unwrap();
        let (first, second) = (tmp.path().join("a.sqlite"), tmp.path().join("b.sqlite"));
        one_participant_db(&first, "bait-trust,bait-adapt");
        one_participant_db(&second, "bait-trust,bait-infl");
        let out = tmp.path().join("export");
        export(&first, &out).unwrap();
        std::fs::write(out.join("labels.csv"), "derived\n").unwrap();
        assert!(out.join("bait-adapt").join("steps.csv").is_file());
        export(&second, &out).unwrap();
        let mut names: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [
                "bait-infl",
                "bait-trust",
                "comments.csv",
                "likert.csv",
                "participants.csv",
                "sessions.csv"
            ],
            "nothing of the first study is left"
        );
        let staging = || {
            std::fs::read_dir(tmp.path())
                .unwrap()
                .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with('.'))
                .count()
        };
        assert_eq!(staging(), 0, "no staging folder is left beside it");

        // A folder holding anything else is refused, untouched, before the database is read.
        std::fs::write(out.join("notes.txt"), "mine").unwrap();
        let err = export(&first, &out).unwrap_err().to_string();
        assert!(err.contains("notes.txt") && err.contains("`--out`"), "{err}");
        assert!(out.join("bait-infl").is_dir() && out.join("notes.txt").is_file());
        std::fs::remove_file(out.join("notes.txt")).unwrap();
        std::fs::write(out.join("bait-trust").join("mine.csv"), "x").unwrap();
        assert!(export(&first, &out).unwrap_err().to_string().contains("mine.csv"));
        std::fs::remove_file(out.join("bait-trust").join("mine.csv")).unwrap();

        // A failed export leaves the earlier one as it was.
        let err = export(&tmp.path().join("missing.sqlite"), &out);
        assert!(err.is_err());
        assert!(out.join("bait-infl").join("steps.csv").is_file());
        assert_eq!(staging(), 0);
        assert!(export(&first, Path::new("..")).is_err());
    }

    #[test]
    fn sessions_csv_holds_every_session_with_its_end_and_a_user_agent_as_text() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("study.sqlite");
        let mut db = StudyDb::open(&path, &[("conditions", "bait-trust".into())]).unwrap();
        for id in ["P1", "P2"] {
            db.register(id, "f", 30, "no", false, |_| vec!["bait-trust".into()])
                .unwrap();
        }
        let agent = "=cmd|' /C calc'!A0";
        // Closed; then one a stopped server left open, marked by the next start; then one
        // left open.
        let done = db.begin_session("P1", agent, 0, 0).unwrap();
        db.end_session(done, "done", 2, 1).unwrap();
        db.begin_session("P2", "Mozilla/5.0 (X11)", 1, 3).unwrap();
        db.abort_open_episodes().unwrap();
        db.begin_session("P1", "", 2, 0).unwrap();
        let time = |sql: &str| db.count(sql).unwrap();
        let started: Vec<i64> = (1..=3)
            .map(|id| time(&format!("SELECT started_ms FROM sessions WHERE id = {id}")))
            .collect();
        let ended = time("SELECT ended_ms FROM sessions WHERE id = 1");
        drop(db);
        let out = tmp.path().join("export");
        let summary = export(&path, &out).unwrap();
        assert_eq!(summary.sessions, 3);
        assert_eq!(
            std::fs::read_to_string(out.join("sessions.csv")).unwrap(),
            format!(
                "id,participant,started_ms,ended_ms,end_reason,user_agent,resumed_block,\
                 resumed_episode,invalid_inputs,bad_messages\n\
                 1,P1,{},{ended},done,'=cmd|' /C calc'!A0,0,0,2,1\n\
                 2,P2,{},,the server stopped without closing it,Mozilla/5.0 (X11),1,3,0,0\n\
                 3,P1,{},,,,2,0,0,0\n",
                started[0], started[1], started[2]
            )
        );
    }
}
