//! A study database edited by hand, or made by something else, is refused with an input
//! error (exit code 2 on the command line) that names the file, the table, the row and the
//! column: a cell of the wrong type, NULL where a value is required, a number that is not
//! finite (SQLite keeps an infinity in a REAL column), a participant's order naming an unknown
//! controller, a missing table or column. `bait study serve` checks the schema at start, not
//! when the first participant connects, and does not put an empty table in the place of one
//! dropped from a study's file; what it meets in the file while serving is reported naming
//! the file too, in the server's log and the session's row, while the participant's page is
//! told to call the experimenter and learns no path.

mod common;

use bait::control::ControllerKind;
use bait::sim::{Control, JointState, VehicleState};
use bait_lab::records::StepRecord;
use bait_lab::runner::run_trial;
use bait_study::db::{Response, StepExtras, StudyDb};
use bait_study::export::export;
use bait_study::protocol::ServerMsg;
use bait_study::server::Server;
use bait_study::{Study, StudyError};
use std::error::Error;
use std::path::{Path, PathBuf};

const CONDITION: &str = "scripted-merge";

fn study() -> Study {
    common::small_study(CONDITION, 1, 3, 20)
}

/// A finished study of one participant, one episode of three steps, written through
/// [`StudyDb`] as the server writes it: episode id 1, steps 0 to 2, each with the live
/// extras of [`extras`]; session id 1, left open.
fn make_db(path: &Path) {
    let study = study();
    let mut db = StudyDb::open(path, &study.description()).unwrap();
    db.register("P01", "f", 30, "none", false, |_| vec![CONDITION.into()])
        .unwrap();
    let session = db.begin_session("P01", "test", 1, 0).unwrap();
    let kind = ControllerKind::from_name(CONDITION).unwrap();
    let trial = run_trial(&study.cfg, kind, 0).unwrap();
    for e in &trial.episodes {
        let id = db
            .begin_episode(session, "P01", 1, "A", CONDITION, 0, e.episode)
            .unwrap();
        for s in trial.steps.iter().filter(|s| s.episode == e.episode) {
            db.insert_step(id, s, &extras(s)).unwrap();
        }
        db.finish_episode(id, e, &[]).unwrap();
    }
    db.insert_response(&Response {
        participant: "P01".into(),
        block: 1,
        label: "A".into(),
        controller: CONDITION.into(),
        values: [5, 3, 6, 4],
        comment: String::new(),
    })
    .unwrap();
}

/// The live extras [`make_db`] stores with step `s`: each a value of its own.
fn extras(s: &StepRecord) -> StepExtras {
    let car = |x, y, theta, v| VehicleState { x, y, theta, v };
    StepExtras {
        to: JointState {
            robot: car(
                s.robot_x + 1.0,
                s.robot_y + 2.0,
                s.robot_theta + 3.0,
                s.robot_v + 4.0,
            ),
            human: car(
                s.human_x + 5.0,
                s.human_y + 6.0,
                s.human_theta + 7.0,
                s.human_v + 8.0,
            ),
        },
        input: Control::new(s.human_steer + 0.01, s.human_accel - 0.02),
        input_samples: 3 + s.step,
        invalid_inputs: 1,
        late_inputs: 2,
        latency_ms: 1.5,
        plan_ms: 0.75,
        filter_ms: 0.25,
    }
}

/// A copy of the database at `db`, edited by `sql`.
fn tampered(db: &Path, name: &str, sql: &str) -> PathBuf {
    let copy = db.with_file_name(name);
    std::fs::copy(db, &copy).unwrap();
    rusqlite::Connection::open(&copy)
        .unwrap()
        .execute_batch(sql)
        .unwrap();
    copy
}

/// The export of a database edited by `sql` must fail with an input error whose message is
/// `study database <the file>: <expected>`.
fn assert_export_error(db: &Path, name: &str, sql: &str, expected: &str) {
    let copy = tampered(db, &format!("{name}.sqlite"), sql);
    let out = copy.with_file_name(format!("{name}-export"));
    let err = export(&copy, &out).unwrap_err();
    assert!(err.is_input(), "{name}: an input error (exit code 2): {err}");
    // What the command line prints is the error and its sources: nothing said twice.
    assert!(err.source().is_none(), "{name}: {err}: {:?}", err.source());
    assert_eq!(
        err.to_string(),
        format!("study database {}: {expected}", copy.display()),
        "{name}"
    );
}

#[test]
fn a_bad_cell_is_an_input_error_naming_the_table_the_row_and_the_column() {
    let tmp = common::temp_dir("bad-cell");
    let db = tmp.path().join("study.sqlite");
    make_db(&db);
    let out = tmp.path().join("export");
    let summary = export(&db, &out).unwrap();
    assert_eq!(
        (summary.conditions[0].episodes, summary.conditions[0].steps),
        (1, 3)
    );
    // The live columns, each from its own column (every one holds a value of its own).
    let live = common::checked_live_rows(&db, &out, CONDITION);
    let trial = run_trial(&study().cfg, ControllerKind::from_name(CONDITION).unwrap(), 0).unwrap();
    assert_eq!(live.len(), trial.steps.len());
    for (l, s) in live.iter().zip(&trial.steps) {
        let x = extras(s);
        assert_eq!(
            (l.participant.as_str(), l.trial, l.episode, l.step),
            ("P01", 0, s.episode, s.step)
        );
        assert_eq!((l.input_steer, l.input_accel), (x.input.steer, x.input.accel));
        assert_eq!(
            (l.input_samples, l.invalid_inputs, l.late_inputs),
            (3 + s.step, 1, 2)
        );
        assert_eq!((l.latency_ms, l.plan_ms, l.filter_ms), (1.5, 0.75, 0.25));
        assert_eq!(
            [l.to_robot_x, l.to_robot_y, l.to_robot_theta, l.to_robot_v],
            [x.to.robot.x, x.to.robot.y, x.to.robot.theta, x.to.robot.v]
        );
        assert_eq!(
            [l.to_human_x, l.to_human_y, l.to_human_theta, l.to_human_v],
            [x.to.human.x, x.to.human.y, x.to.human.theta, x.to.human.v]
        );
        assert!(l.wall_ms > 1_600_000_000_000, "ms since the epoch: {}", l.wall_ms);
    }
    // The session, still open: no end.
    let sessions = common::checked_sessions(&db, &out);
    assert_eq!(sessions.len(), 1);
    assert_eq!(
        (
            &sessions[0].1[..],
            sessions[0].3,
            &sessions[0].4,
            &sessions[0].5[..]
        ),
        ("P01", None, &None, "test")
    );

    for (name, sql, expected) in [
        (
            "text-in-real",
            "UPDATE steps SET robot_x = 'fast' WHERE step = 1",
            "table `steps`, row (episode_id 1, step 1), column `robot_x`: \
             holds the text \"fast\" where a finite real number is expected",
        ),
        (
            "negative-index",
            "UPDATE episodes SET trial = -1",
            "table `episodes`, row (id 1), column `trial`: \
             holds -1 where a non-negative integer is expected",
        ),
        (
            "null-progress",
            "UPDATE episodes SET lane_progress = NULL",
            "table `episodes`, row (id 1), column `lane_progress`: \
             is empty (NULL) where a finite real number is expected",
        ),
        (
            "blob-in-text",
            "UPDATE steps SET overlay = x'0102' WHERE step = 2",
            "table `steps`, row (episode_id 1, step 2), column `overlay`: \
             holds a 2-byte blob where text is expected",
        ),
        (
            "text-age",
            "UPDATE participants SET age = 'thirty'",
            "table `participants`, row (participant \"P01\"), column `age`: \
             holds the text \"thirty\" where an integer from 0 to 4294967295 is expected",
        ),
        (
            "text-rating",
            "PRAGMA ignore_check_constraints = ON; UPDATE responses SET trust = 'high'",
            "table `responses`, row (participant \"P01\", block 1), column `trust`: \
             holds the text \"high\" where an integer from 0 to 255 is expected",
        ),
        (
            "blob-meta",
            "UPDATE meta SET value = x'00ff' WHERE key = 'conditions'",
            "table `meta`, row (key \"conditions\"), column `value`: \
             holds a 2-byte blob where text is expected",
        ),
        (
            "unknown-condition",
            "UPDATE participants SET conditions = 'scripted-merge;warp-drive'",
            "table `participants`, row (participant \"P01\"), column `conditions`: holds the text \
             \"scripted-merge;warp-drive\" where a `;`-separated list of controller names is expected",
        ),
        (
            "no-condition",
            "UPDATE participants SET conditions = ''",
            "table `participants`, row (participant \"P01\"), column `conditions`: holds the text \
             \"\" where a `;`-separated list of controller names is expected",
        ),
        (
            "unknown-study-condition",
            "UPDATE meta SET value = 'scripted-merge,warp-drive' WHERE key = 'conditions'",
            "table `meta`, row (key \"conditions\"), column `value`: \
             holds the text \"scripted-merge,warp-drive\" where a `,`-separated list of \
             controller names is expected (\"warp-drive\" is none)",
        ),
        (
            "text-input",
            "UPDATE steps SET input_steer = 'left' WHERE step = 1",
            "table `steps`, row (episode_id 1, step 1), column `input_steer`: \
             holds the text \"left\" where a finite real number is expected",
        ),
        (
            "negative-late-inputs",
            "UPDATE steps SET late_inputs = -2 WHERE step = 0",
            "table `steps`, row (episode_id 1, step 0), column `late_inputs`: \
             holds -2 where a non-negative integer is expected",
        ),
        (
            "text-wall-time",
            "UPDATE steps SET wall_ms = 'noon' WHERE step = 2",
            "table `steps`, row (episode_id 1, step 2), column `wall_ms`: \
             holds the text \"noon\" where an integer is expected",
        ),
        (
            "blob-state",
            "UPDATE steps SET to_human_v = x'00' WHERE step = 0",
            "table `steps`, row (episode_id 1, step 0), column `to_human_v`: \
             holds a 1-byte blob where a finite real number is expected",
        ),
        (
            "negative-bad-messages",
            "UPDATE sessions SET bad_messages = -1",
            "table `sessions`, row (id 1), column `bad_messages`: \
             holds -1 where a non-negative integer is expected",
        ),
        (
            "real-end-time",
            "UPDATE sessions SET ended_ms = 1.5",
            "table `sessions`, row (id 1), column `ended_ms`: \
             holds 1.5 where an integer is expected",
        ),
        (
            "blob-user-agent",
            "UPDATE sessions SET user_agent = x'ff'",
            "table `sessions`, row (id 1), column `user_agent`: \
             holds a 1-byte blob where text is expected",
        ),
        (
            "off-scale-rating",
            "PRAGMA ignore_check_constraints = ON; UPDATE responses SET discomfort = 9",
            "table `responses`, row (participant \"P01\", block 1): \
             `discomfort` must be an integer from 1 to 7, got 9",
        ),
    ] {
        assert_export_error(&db, name, sql, expected);
    }
}

#[test]
fn an_infinite_real_is_refused_not_exported() {
    let tmp = common::temp_dir("non-finite");
    let db = tmp.path().join("study.sqlite");
    make_db(&db);
    // 9e999 is stored as +∞. (SQLite cannot keep a NaN: it stores NULL instead, which a
    // required column refuses as above.)
    for (name, sql, expected) in [
        (
            "latency",
            "UPDATE steps SET latency_ms = 9e999 WHERE step = 0",
            "table `steps`, row (episode_id 1, step 0), column `latency_ms`: \
             holds inf where a finite real number is expected",
        ),
        (
            "input-accel",
            "UPDATE steps SET input_accel = 9e999 WHERE step = 1",
            "table `steps`, row (episode_id 1, step 1), column `input_accel`: \
             holds inf where a finite real number is expected",
        ),
        (
            "robot-x",
            "UPDATE steps SET robot_x = -9e999 WHERE step = 2",
            "table `steps`, row (episode_id 1, step 2), column `robot_x`: \
             holds -inf where a finite real number is expected",
        ),
        (
            "lane-progress",
            "UPDATE episodes SET lane_progress = 9e999",
            "table `episodes`, row (id 1), column `lane_progress`: \
             holds inf where a finite real number is expected",
        ),
        (
            "nullable-ade",
            "UPDATE steps SET ade_1 = -9e999 WHERE step = 1",
            "table `steps`, row (episode_id 1, step 1), column `ade_1`: \
             holds -inf where a finite real number is expected",
        ),
    ] {
        assert_export_error(&db, name, sql, expected);
        let out = tmp.path().join(format!("{name}-export"));
        assert!(!out.exists(), "{name}: nothing is written");
    }
}

/// Starts a server of [`study`] on the database at `path`.
async fn start(path: &Path) -> Result<Server, StudyError> {
    Server::start(path, "127.0.0.1", 0, study()).await
}

/// `e` is the input error of a file that lacks the schema, ending with `expected`.
fn assert_lacks_schema(e: StudyError, expected: &str) {
    assert!(e.is_input(), "{e}");
    let message = e.to_string();
    assert!(
        message.contains("lacks the study's schema") && message.ends_with(expected),
        "{message}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_missing_a_column_is_refused_at_start_and_at_export() {
    let tmp = common::temp_dir("schema");
    let db = tmp.path().join("study.sqlite");
    make_db(&db);

    let one = tampered(&db, "one.sqlite", "ALTER TABLE steps DROP COLUMN latency_ms;");
    let e = start(&one).await.err().expect("refused at start");
    assert_lacks_schema(e, "table `steps` has no column `latency_ms`");
    let e = export(&one, &tmp.path().join("one-export")).unwrap_err();
    assert_lacks_schema(e, "table `steps` has no column `latency_ms`");

    let many = tampered(
        &db,
        "many.sqlite",
        "ALTER TABLE episodes DROP COLUMN beta; ALTER TABLE episodes DROP COLUMN min_distance; \
         ALTER TABLE sessions DROP COLUMN user_agent;",
    );
    let e = start(&many).await.err().expect("refused at start");
    assert_lacks_schema(
        e,
        "table `sessions` has no column `user_agent`; table `episodes` has no columns `min_distance`, `beta`",
    );

    // The untouched database serves, and while it does the export is refused as locked.
    let server = start(&db).await.unwrap();
    let e = export(&db, &tmp.path().join("locked-export")).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("locked"), "{e}");
    server.stop().await;
    export(&db, &tmp.path().join("export")).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_missing_a_table_is_refused_at_start_not_given_an_empty_one() {
    let tmp = common::temp_dir("no-table");
    let db = tmp.path().join("study.sqlite");
    make_db(&db);
    let all_but_meta = "DROP TABLE responses; DROP TABLE steps; DROP TABLE episodes; \
                        DROP TABLE sessions; DROP TABLE participants;";
    for (name, sql, expected) in [
        // Every rating would be lost: the export would find an empty table in its place.
        (
            "no-responses",
            "DROP TABLE responses;".to_string(),
            "there is no table `responses`",
        ),
        // A `meta` table alone still holds a study.
        (
            "only-meta",
            all_but_meta.to_string(),
            "there is no table `participants`; there is no table `sessions`; \
             there is no table `episodes`; there is no table `steps`; there is no table `responses`",
        ),
        // Another program's file is not written into.
        (
            "foreign",
            format!("{all_but_meta} DROP TABLE meta; CREATE TABLE notes (text TEXT);"),
            "there is no table `meta`; there is no table `participants`; there is no table `sessions`; \
             there is no table `episodes`; there is no table `steps`; there is no table `responses`",
        ),
    ] {
        let copy = tampered(&db, &format!("{name}.sqlite"), &sql);
        let e = start(&copy).await.err().expect("refused at start");
        assert_lacks_schema(e, expected);
        // The refused start left the file as it was, and the export refuses it too.
        let e = export(&copy, &tmp.path().join(format!("{name}-export"))).unwrap_err();
        assert_lacks_schema(e, expected);
    }

    // A new file, and an empty one, are given the schema.
    let empty = tmp.path().join("empty.sqlite");
    std::fs::write(&empty, b"").unwrap();
    for path in [tmp.path().join("new.sqlite"), empty] {
        start(&path).await.unwrap().stop().await;
        let summary = export(&path, &path.with_extension("export")).unwrap();
        assert_eq!(summary.participants, 0, "{}", path.display());
    }
}

/// What the page of a participant is told when the server cannot go on with the database.
const STORE_REFUSAL: &str =
    "the server cannot use the study data; please call the experimenter (the server's log has the reason)";

/// What the page of a participant is told when the server cannot go on with the loop.
const SESSION_REFUSAL: &str =
    "the server stopped this session; please call the experimenter (the server's log has the reason)";

/// The `end_reason` of the last session row of the database at `db` (the server stopped).
fn last_end_reason(db: &Path) -> String {
    rusqlite::Connection::open(db)
        .unwrap()
        .query_row(
            "SELECT end_reason FROM sessions ORDER BY id DESC LIMIT 1",
            [],
            |r| r.get(0),
        )
        .unwrap()
}

/// The message of the `refused` a client gets after `hello` as `id` (and `start`, when the
/// server first says `welcome`).
async fn refusal(server: &Server, id: &str) -> String {
    let mut c = common::Client::connect(server).await;
    c.send(serde_json::json!({"type": "hello", "participant": id}))
        .await;
    loop {
        match c.recv().await.expect("the server refuses before it closes") {
            ServerMsg::Refused { message } => return message,
            ServerMsg::Ready { .. } => c.send(serde_json::json!({"type": "start"})).await,
            ServerMsg::Welcome { .. } => {}
            other => panic!("{id}: unexpected {other:?}"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_cell_is_refused_naming_the_file_at_start_and_with_a_fixed_text_on_the_page() {
    let tmp = common::temp_dir("serve-bad-cell");
    let db = tmp.path().join("study.sqlite");
    make_db(&db);
    // At start: the study's description in `meta`.
    let copy = tampered(
        &db,
        "blob-meta.sqlite",
        "UPDATE meta SET value = x'00ff' WHERE key = 'conditions'",
    );
    let e = start(&copy).await.err().expect("refused at start");
    assert!(e.is_input(), "{e}");
    assert_eq!(
        e.to_string(),
        format!(
            "study database {}: table `meta`, row (key \"conditions\"), column `value`: \
             holds a 2-byte blob where text is expected",
            copy.display()
        )
    );
    // When the participant comes back: their row. The page (anyone's, on a server listening
    // on every interface) gets the fixed refusal, which names no path; the reason goes to
    // the server's log only (no session row exists yet).
    let copy = tampered(&db, "text-age.sqlite", "UPDATE participants SET age = 'thirty'");
    let server = start(&copy).await.unwrap();
    let message = refusal(&server, "P01").await;
    server.stop().await;
    assert_eq!(message, STORE_REFUSAL);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_logged_step_that_cannot_be_replayed_names_the_file_and_the_row_but_not_to_the_page() {
    let tmp = common::temp_dir("bad-replay");
    let db = tmp.path().join("study.sqlite");
    let study = || common::small_study(CONDITION, 2, 3, 20);
    let server = common::serve(&db, study()).await;
    // P01 finishes the practice and the condition's first episode, then leaves.
    assert!(!common::scripted_person(&server, "P01", Some((1, 1, 0))).await);
    server.stop().await;
    let episode_id: i64 = rusqlite::Connection::open(&db)
        .unwrap()
        .query_row(
            "SELECT id FROM episodes WHERE participant = 'P01' AND block = 1 AND episode = 0 \
             AND status = 'finished'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    // Going on replays that episode's log: a step the loop refuses, and a cell of a step
    // the database refuses. The session's row (and the server's log) names the file and the
    // row; the page, anyone's on a server listening on every interface, learns no path.
    for (name, sql, page, stop, what) in [
        (
            "bad-action",
            "UPDATE steps SET human_action = 999",
            SESSION_REFUSAL,
            "loop error",
            " cannot be replayed: human action 999 is outside the grid",
        ),
        (
            "text-state",
            "UPDATE steps SET to_robot_x = 'fast'",
            STORE_REFUSAL,
            "database error",
            ", column `to_robot_x`: holds the text \"fast\" where a finite real number is expected",
        ),
    ] {
        let sql = format!("{sql} WHERE episode_id = {episode_id} AND step = 1");
        let copy = tampered(&db, &format!("{name}.sqlite"), &sql);
        let server = common::serve(&copy, study()).await;
        let message = refusal(&server, "P01").await;
        server.stop().await;
        assert_eq!(message, page, "{name}");
        let reason = last_end_reason(&copy);
        let expected = format!(
            "{stop}: study database {}: table `steps`, row (episode_id {episode_id}, step 1){what}",
            copy.display()
        );
        assert!(reason.starts_with(&expected), "{name}: {reason}");
    }
}

#[test]
fn a_stored_configuration_that_does_not_load_or_is_missing_is_exported_with_a_note() {
    let tmp = common::temp_dir("config-note");
    let db = tmp.path().join("study.sqlite");
    make_db(&db);
    // Once exported silently: the analysis then refused the export's file, or took the
    // defaults, with nothing said at the export.
    let stale = tampered(
        &db,
        "stale.sqlite",
        "UPDATE meta SET value = '[[[ not toml' WHERE key = 'config'",
    );
    let out = tmp.path().join("stale-export");
    let summary = export(&stale, &out).unwrap();
    assert_eq!(
        std::fs::read_to_string(out.join("config.toml")).unwrap(),
        "[[[ not toml"
    );
    assert!(
        summary.notes().iter().any(|n| n.contains("no longer loads")),
        "{:?}",
        summary.notes()
    );
    let missing = tampered(&db, "missing.sqlite", "DELETE FROM meta WHERE key = 'config'");
    let out = tmp.path().join("missing-export");
    let summary = export(&missing, &out).unwrap();
    assert!(!out.join("config.toml").exists());
    assert!(
        summary
            .notes()
            .iter()
            .any(|n| n.contains("holds no configuration")),
        "{:?}",
        summary.notes()
    );
    // The database as the server made it: nothing to note.
    assert!(export(&db, &tmp.path().join("export"))
        .unwrap()
        .notes()
        .is_empty());
}
