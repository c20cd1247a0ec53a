//! The study database: SQLite in WAL mode with tables `meta`, `participants`, `sessions`,
//! `episodes`, `steps` and `responses`.
//!
//! Every step is its own transaction, committed as it happens (WAL, `synchronous = FULL`: a
//! committed step is on the disk before the commit returns, so it survives a killed server
//! and a power cut alike; about 0.3 ms per step on this project's test machine, against a
//! decision step of 100 ms). The
//! server holds the file in exclusive locking mode, so a second server on the same file is
//! refused at start instead of interleaving two studies. A step row carries every column of
//! `bait run`'s `steps.csv` ([`StepRecord`]), the state it reached (what a resume replays) and
//! the live extras (the driver's raw input, invalid and late inputs, latency). An episode row
//! is `open` while it runs, then `finished` (with [`EpisodeRecord`]'s columns) or `aborted`
//! (the client vanished; the episode is played again on resume and the aborted attempt's
//! steps stay in the database, outside the export).
//!
//! A database is the user's input like any file (it may be edited by hand or made by
//! something else). Only a new or empty file is given the schema; every other open, by
//! `bait study serve` as by `bait study export`, checks that each table of the schema exists
//! and has each of its columns ([`DbError::Schema`]), so that such a file is refused at
//! start (a table dropped from it is not replaced by an empty one). Every row is read cell
//! by cell, and a cell that does not hold what the study writes (the wrong type, NULL where
//! a value is required, an integer out of range, a number that is not finite, a participant's
//! order naming no controller or an unknown one) is a [`DbError::Cell`] naming the table, the
//! row's key and the column. Every [`DbError`] names the file.

use bait::control::ControllerKind;
use bait::sim::{JointState, VehicleState};
use bait_lab::records::{EpisodeRecord, StepRecord};
use rusqlite::types::{FromSql, ValueRef};
use rusqlite::{params, Connection, OpenFlags, OptionalExtension, Params};
use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A database failure, with what was being done.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// The file cannot be opened or written (missing folder, read-only, locked by another
    /// server, not a database).
    #[error("study database {path}: {message}")]
    Open {
        /// The file.
        path: String,
        /// What went wrong, in words.
        message: String,
    },
    /// The database was made for another study (conditions, episodes or configuration).
    #[error("study database {path} was created for a different study: {message}")]
    Mismatch {
        /// The file.
        path: String,
        /// What differs.
        message: String,
    },
    /// A table or a column of the study's schema is missing (a file made by something
    /// else, or edited by hand).
    #[error("study database {path} lacks the study's schema: {message}")]
    Schema {
        /// The file.
        path: String,
        /// Every missing table and column, by name.
        message: String,
    },
    /// A cell holds a value the study cannot have written (a file edited by hand): the
    /// wrong type, NULL where a value is required, an integer out of range, a number that
    /// is not finite.
    #[error("study database {path}: table `{table}`, row ({row}), column `{column}`: {message}")]
    Cell {
        /// The file.
        path: String,
        /// The table.
        table: &'static str,
        /// The row's key, `column value` pairs (e.g. `episode_id 3, step 7`).
        row: String,
        /// The column.
        column: String,
        /// What it holds and what it should, in words.
        message: String,
    },
    /// A statement failed.
    ///
    /// The SQLite error is shown in the message and is not the [`source`] of this one:
    /// rusqlite's own chain ends in the SQLite code (`Error code 11: database disk image is
    /// malformed`), which for most codes repeats the message, so a report of the chain would
    /// say it twice.
    ///
    /// [`source`]: std::error::Error::source
    #[error("study database {path}: {error}")]
    Sql {
        /// The file.
        path: String,
        /// What SQLite said.
        error: rusqlite::Error,
    },
}

/// The [`DbError::Sql`] of a statement on the file at `path`.
fn sql_error(path: &str) -> impl Fn(rusqlite::Error) -> DbError + '_ {
    move |error| DbError::Sql {
        path: path.to_string(),
        error,
    }
}

impl DbError {
    /// The failure was caused by the database file the user gave (exit code 2): it cannot
    /// be opened, belongs to another study, lacks the schema, holds a bad cell, or SQLite
    /// finds it damaged or not a database at all.
    pub fn is_input(&self) -> bool {
        match self {
            DbError::Sql { error, .. } => matches!(
                error.sqlite_error_code(),
                Some(rusqlite::ErrorCode::DatabaseCorrupt | rusqlite::ErrorCode::NotADatabase)
            ),
            _ => true,
        }
    }
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS participants (
    participant TEXT PRIMARY KEY,
    number INTEGER NOT NULL UNIQUE,
    gender TEXT NOT NULL,
    age INTEGER NOT NULL,
    av_experience TEXT NOT NULL,
    conditions TEXT NOT NULL,
    bot INTEGER NOT NULL,
    created_ms INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS sessions (
    id INTEGER PRIMARY KEY,
    participant TEXT NOT NULL REFERENCES participants(participant),
    started_ms INTEGER NOT NULL,
    ended_ms INTEGER,
    end_reason TEXT,
    user_agent TEXT,
    resumed_block INTEGER NOT NULL,
    resumed_episode INTEGER NOT NULL,
    invalid_inputs INTEGER NOT NULL DEFAULT 0,
    bad_messages INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS episodes (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    participant TEXT NOT NULL REFERENCES participants(participant),
    block INTEGER NOT NULL,
    label TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('open', 'finished', 'aborted')),
    started_ms INTEGER NOT NULL,
    finished_ms INTEGER,
    controller TEXT NOT NULL,
    trial INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    lane_progress REAL,
    merged INTEGER,
    collision INTEGER,
    min_distance REAL,
    phi_gt_end REAL,
    phi_hat_end REAL,
    beta REAL,
    offroad_steps INTEGER,
    steps INTEGER
);
CREATE UNIQUE INDEX IF NOT EXISTS one_finished_episode
    ON episodes(participant, block, episode) WHERE status = 'finished';
CREATE TABLE IF NOT EXISTS steps (
    episode_id INTEGER NOT NULL REFERENCES episodes(id),
    controller TEXT NOT NULL, trial INTEGER NOT NULL, episode INTEGER NOT NULL, step INTEGER NOT NULL,
    robot_x REAL NOT NULL, robot_y REAL NOT NULL, robot_theta REAL NOT NULL, robot_v REAL NOT NULL,
    human_x REAL NOT NULL, human_y REAL NOT NULL, human_theta REAL NOT NULL, human_v REAL NOT NULL,
    robot_steer REAL NOT NULL, robot_accel REAL NOT NULL,
    human_action INTEGER NOT NULL, human_steer REAL NOT NULL, human_accel REAL NOT NULL,
    phi_gt REAL, z_gt_progress REAL, z_gt_safety REAL, overlay TEXT NOT NULL,
    b_y REAL NOT NULL, i_int INTEGER NOT NULL,
    phi_hat REAL NOT NULL, z_hat_progress REAL NOT NULL, z_hat_safety REAL NOT NULL,
    ade_1 REAL, ade_h REAL, fde_h REAL,
    beta REAL, costs TEXT NOT NULL, gated_fraction REAL,
    to_robot_x REAL NOT NULL, to_robot_y REAL NOT NULL, to_robot_theta REAL NOT NULL, to_robot_v REAL NOT NULL,
    to_human_x REAL NOT NULL, to_human_y REAL NOT NULL, to_human_theta REAL NOT NULL, to_human_v REAL NOT NULL,
    input_steer REAL NOT NULL, input_accel REAL NOT NULL,
    input_samples INTEGER NOT NULL, invalid_inputs INTEGER NOT NULL, late_inputs INTEGER NOT NULL,
    latency_ms REAL NOT NULL, plan_ms REAL NOT NULL, filter_ms REAL NOT NULL,
    wall_ms INTEGER NOT NULL,
    PRIMARY KEY (episode_id, step)
);
CREATE TABLE IF NOT EXISTS responses (
    participant TEXT NOT NULL REFERENCES participants(participant),
    block INTEGER NOT NULL,
    label TEXT NOT NULL,
    controller TEXT NOT NULL,
    comfort INTEGER NOT NULL CHECK (comfort BETWEEN 1 AND 7),
    discomfort INTEGER NOT NULL CHECK (discomfort BETWEEN 1 AND 7),
    trust INTEGER NOT NULL CHECK (trust BETWEEN 1 AND 7),
    anticipation INTEGER NOT NULL CHECK (anticipation BETWEEN 1 AND 7),
    comment TEXT NOT NULL,
    answered_ms INTEGER NOT NULL,
    PRIMARY KEY (participant, block)
);
";

/// The columns of a [`StepRecord`], in its field order.
const STEP_RECORD_COLUMNS: &str =
    "controller, trial, episode, step, robot_x, robot_y, robot_theta, robot_v, \
     human_x, human_y, human_theta, human_v, robot_steer, robot_accel, human_action, human_steer, \
     human_accel, phi_gt, z_gt_progress, z_gt_safety, overlay, b_y, i_int, phi_hat, z_hat_progress, \
     z_hat_safety, ade_1, ade_h, fde_h, beta, costs, gated_fraction";

/// The columns of a [`StepExtras`], in its field order: s^{t+1}, then the live extras.
const STEP_EXTRAS_COLUMNS: &str = "to_robot_x, to_robot_y, to_robot_theta, to_robot_v, \
     to_human_x, to_human_y, to_human_theta, to_human_v, input_steer, input_accel, \
     input_samples, invalid_inputs, late_inputs, latency_ms, plan_ms, filter_ms";

/// The columns of an [`EpisodeRecord`], in its field order.
const EPISODE_RECORD_COLUMNS: &str = "controller, trial, episode, lane_progress, merged, collision, \
     min_distance, phi_gt_end, phi_hat_end, beta, offroad_steps, steps";

/// A table as the readers name it in errors: its name and the columns of its key.
struct Table {
    name: &'static str,
    key: &'static [&'static str],
}

const META: Table = Table {
    name: "meta",
    key: &["key"],
};
const PARTICIPANTS: Table = Table {
    name: "participants",
    key: &["participant"],
};
const SESSIONS: Table = Table {
    name: "sessions",
    key: &["id"],
};
const EPISODES: Table = Table {
    name: "episodes",
    key: &["id"],
};
const STEPS: Table = Table {
    name: "steps",
    key: &["episode_id", "step"],
};
const RESPONSES: Table = Table {
    name: "responses",
    key: &["participant", "block"],
};

/// A type a cell is read as: what the cell must hold, in words, and whether a value that
/// converts is one the study can have written.
trait CellValue: FromSql {
    /// What the cell must hold (`a finite real number`).
    const EXPECTED: &'static str;
    /// Whether the value is one the study writes.
    fn is_valid(&self) -> bool {
        true
    }
}

impl CellValue for f64 {
    const EXPECTED: &'static str = "a finite real number";
    /// SQLite keeps an infinity in a REAL column (and turns NaN into NULL); the study never
    /// writes either.
    fn is_valid(&self) -> bool {
        self.is_finite()
    }
}

impl CellValue for String {
    const EXPECTED: &'static str = "text";
}

impl CellValue for i64 {
    const EXPECTED: &'static str = "an integer";
}

impl CellValue for usize {
    const EXPECTED: &'static str = "a non-negative integer";
}

impl CellValue for u32 {
    const EXPECTED: &'static str = "an integer from 0 to 4294967295";
}

impl CellValue for u8 {
    const EXPECTED: &'static str = "an integer from 0 to 255";
}

impl CellValue for bool {
    const EXPECTED: &'static str = "an integer (0 or 1)";
}

/// A nullable column: NULL reads as `None`, any other value as `T` (so what is expected
/// when it is neither is `T`'s).
impl<T: CellValue> CellValue for Option<T> {
    const EXPECTED: &'static str = T::EXPECTED;
    fn is_valid(&self) -> bool {
        self.as_ref().is_none_or(T::is_valid)
    }
}

/// A cell's value as an error shows it: text quoted (and cut short), numbers as they are.
/// `text` as a message shows a cell's text: quoted, escaped and cut as [`show`] does.
pub(crate) fn show_text(text: &str) -> String {
    show(ValueRef::Text(text.as_bytes()))
}

fn show(v: ValueRef<'_>) -> String {
    const MAX_CHARS: usize = 40;
    match v {
        ValueRef::Null => "NULL".into(),
        ValueRef::Integer(i) => i.to_string(),
        ValueRef::Real(f) => format!("{f:?}"),
        ValueRef::Text(t) => {
            let t = String::from_utf8_lossy(t);
            let mut cut: String = t.chars().take(MAX_CHARS).collect();
            if cut.len() < t.len() {
                cut.push('…');
            }
            format!("{cut:?}")
        }
        ValueRef::Blob(b) => format!("a {}-byte blob", b.len()),
    }
}

/// A row of a query over one table, read cell by cell: a cell that does not hold what its
/// field needs is a [`DbError::Cell`] naming the table, the row (by its key, which the
/// query selects) and the column.
struct CheckedRow<'a, 's> {
    row: &'a rusqlite::Row<'s>,
    table: &'static Table,
    /// The database file.
    path: &'a str,
}

impl CheckedRow<'_, '_> {
    /// The cell of column `idx`, checked.
    fn get<T: CellValue>(&self, idx: usize) -> Result<T, DbError> {
        let value = self.row.get_ref(idx).map_err(sql_error(self.path))?;
        match T::column_result(value) {
            Ok(v) if v.is_valid() => Ok(v),
            _ => Err(self.bad_cell(idx, T::EXPECTED)),
        }
    }

    /// The [`DbError::Cell`] of column `idx`, whose cell does not hold `expected` (in words,
    /// `a finite real number`).
    fn bad_cell(&self, idx: usize, expected: &str) -> DbError {
        let sql = sql_error(self.path);
        let (value, column) = match (self.row.get_ref(idx), self.statement().column_name(idx)) {
            (Ok(value), Ok(column)) => (value, column),
            (Err(e), _) | (_, Err(e)) => return sql(e),
        };
        let held = match value {
            ValueRef::Null => "is empty (NULL)".to_string(),
            ValueRef::Text(_) => format!("holds the text {}", show(value)),
            _ => format!("holds {}", show(value)),
        };
        DbError::Cell {
            path: self.path.to_string(),
            table: self.table.name,
            row: self.key(),
            column: column.to_string(),
            message: format!("{held} where {expected} is expected"),
        }
    }

    /// The query the row comes from (its column names).
    fn statement(&self) -> &rusqlite::Statement<'_> {
        self.row.as_ref()
    }

    /// The row's key as `column value` pairs, from the key columns the query selects.
    fn key(&self) -> String {
        let statement = self.statement();
        let pairs: Vec<String> = self
            .table
            .key
            .iter()
            .filter_map(|&column| {
                let idx = statement.column_index(column).ok()?;
                Some(format!("{column} {}", show(self.row.get_ref(idx).ok()?)))
            })
            .collect();
        pairs.join(", ")
    }
}

/// The names of a table's columns, in order (none when there is no such table).
fn table_columns(conn: &Connection, table: &str) -> rusqlite::Result<Vec<String>> {
    let mut st = conn.prepare("SELECT name FROM pragma_table_info(?1)")?;
    let names = st.query_map([table], |r| r.get(0))?;
    names.collect()
}

/// Every table of [`SCHEMA`] with its columns, read from an empty database made with it.
fn schema_tables() -> rusqlite::Result<Vec<(String, Vec<String>)>> {
    let conn = Connection::open_in_memory()?;
    conn.execute_batch(SCHEMA)?;
    let tables = conn
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY rowid")?
        .query_map([], |r| r.get::<_, String>(0))?
        .collect::<rusqlite::Result<Vec<_>>>()?;
    tables
        .into_iter()
        .map(|t| {
            let columns = table_columns(&conn, &t)?;
            Ok((t, columns))
        })
        .collect()
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// A registered participant.
#[derive(Debug, Clone, PartialEq)]
pub struct Participant {
    /// Id.
    pub participant: String,
    /// Number (0-based, order of registration).
    pub number: usize,
    /// Gender.
    pub gender: String,
    /// Age (years).
    pub age: u32,
    /// Prior AV experience.
    pub av_experience: String,
    /// The conditions in the participant's order (controllers by construction: a row whose
    /// order names an unknown one is refused when it is read).
    pub conditions: Vec<ControllerKind>,
    /// A simulated participant.
    pub bot: bool,
}

/// A Likert response to one block.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    /// Participant id.
    pub participant: String,
    /// Block (1 = the first condition).
    pub block: usize,
    /// Neutral label shown.
    pub label: String,
    /// Controller behind it.
    pub controller: String,
    /// comfort, discomfort (raw), trust, anticipation.
    pub values: [u8; 4],
    /// Free comment (may be empty).
    pub comment: String,
}

/// The live extras of a step row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepExtras {
    /// s^{t+1}.
    pub to: JointState,
    /// The driver's time-mean control over the step (what the model mapped to the grid).
    pub input: bait::sim::Control,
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
}

/// A step row as it is stored: its [`StepRecord`], its [`StepExtras`] and when it was
/// committed.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredStep {
    /// The columns of `bait run`'s `steps.csv`.
    pub record: StepRecord,
    /// s^{t+1} and the live extras.
    pub extras: StepExtras,
    /// When the step was committed (ms since the Unix epoch).
    pub wall_ms: i64,
}

/// A finished episode of a condition as it is stored: its row's id, its participant and
/// its [`EpisodeRecord`].
#[derive(Debug, Clone, PartialEq)]
pub struct StoredEpisode {
    /// The row's id (the `episode_id` of its steps).
    pub id: i64,
    /// Participant id.
    pub participant: String,
    /// The columns of `bait run`'s `episodes.csv`.
    pub record: EpisodeRecord,
}

/// A row of the `sessions` table: one connection of a participant, from `hello` to its end.
#[derive(Debug, Clone, PartialEq)]
pub struct Session {
    /// Id (in order of opening).
    pub id: i64,
    /// Participant id.
    pub participant: String,
    /// When it opened (ms since the Unix epoch).
    pub started_ms: i64,
    /// When it closed; None while it is open, or when a server stopped without closing it.
    pub ended_ms: Option<i64>,
    /// Why it ended; None while it is open.
    pub end_reason: Option<String>,
    /// What the client said it is (the browser's user agent; empty when it said nothing,
    /// None in a row that holds NULL).
    pub user_agent: Option<String>,
    /// The block the session began at.
    pub resumed_block: usize,
    /// The episode the session began at.
    pub resumed_episode: usize,
    /// Inputs that were out of range or not finite (clamped).
    pub invalid_inputs: usize,
    /// Client messages refused.
    pub bad_messages: usize,
}

/// The study database.
#[derive(Debug)]
pub struct StudyDb {
    conn: Connection,
    /// The file, as errors name it.
    path: String,
}

fn open_error(path: &Path, e: &rusqlite::Error) -> DbError {
    let message = match e.sqlite_error_code() {
        Some(rusqlite::ErrorCode::ReadOnly) => {
            "the file is read-only: the server needs to write it".to_string()
        }
        Some(rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked) => {
            "the database is locked (is another `bait study serve` using it?)".to_string()
        }
        Some(rusqlite::ErrorCode::NotADatabase) => "the file is not a SQLite database".to_string(),
        Some(rusqlite::ErrorCode::CannotOpen) => format!("cannot open it ({e})"),
        _ => e.to_string(),
    };
    DbError::Open {
        path: path.display().to_string(),
        message,
    }
}

impl StudyDb {
    /// Opens (or creates) the database for writing, in WAL mode, holding it exclusively;
    /// `study` is the description of the study (conditions, episodes, configuration) that a
    /// database made earlier must match. A new or empty file is given the schema; any other
    /// file must have all of it ([`DbError::Schema`]), so that a table dropped from a study's
    /// file is not replaced by an empty one.
    pub fn open(path: &Path, study: &[(&str, String)]) -> Result<Self, DbError> {
        let err = |e: rusqlite::Error| open_error(path, &e);
        if let Ok(meta) = std::fs::metadata(path) {
            if meta.permissions().readonly() {
                return Err(DbError::Open {
                    path: path.display().to_string(),
                    message: "the file is read-only: the server needs to write it".into(),
                });
            }
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE
                | OpenFlags::SQLITE_OPEN_CREATE
                | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(err)?;
        conn.busy_timeout(Duration::from_millis(500)).map_err(err)?;
        conn.pragma_update(None, "locking_mode", "EXCLUSIVE")
            .map_err(err)?;
        let mode: String = conn
            .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
            .map_err(err)?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(DbError::Open {
                path: path.display().to_string(),
                message: format!("cannot switch to WAL mode (journal mode is {mode})"),
            });
        }
        conn.pragma_update(None, "synchronous", "FULL").map_err(err)?;
        conn.pragma_update(None, "foreign_keys", "ON").map_err(err)?;
        // The first write takes the exclusive lock: a locked or read-only file fails here.
        conn.execute_batch("BEGIN IMMEDIATE").map_err(err)?;
        let db = Self {
            conn,
            path: path.display().to_string(),
        };
        // Only a new or empty file is given the schema. `CREATE TABLE IF NOT EXISTS` would
        // put an empty table in the place of one dropped from a study's file, and the
        // study's data would be lost without a word; such a file is refused instead (the
        // open transaction is rolled back when `db` is dropped).
        let objects: i64 = db
            .conn
            .query_row("SELECT count(*) FROM sqlite_master", [], |r| r.get(0))
            .map_err(err)?;
        if objects > 0 {
            db.check_schema(path)?;
        }
        // On a file that has the schema's tables, this adds only what it lacks beyond them
        // (the index).
        db.conn.execute_batch(&format!("{SCHEMA} COMMIT;")).map_err(err)?;
        db.check_study(path, study)?;
        Ok(db)
    }

    /// Opens an existing database for reading (export).
    pub fn open_read_only(path: &Path) -> Result<Self, DbError> {
        if !path.is_file() {
            return Err(DbError::Open {
                path: path.display().to_string(),
                message: if path.is_dir() {
                    "a folder, not a database file".into()
                } else {
                    "no such file".into()
                },
            });
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| open_error(path, &e))?;
        conn.busy_timeout(Duration::from_millis(500))
            .map_err(|e| open_error(path, &e))?;
        let db = Self {
            conn,
            path: path.display().to_string(),
        };
        // Also fails clearly when the file is not a database or a server holds it.
        db.check_schema(path)?;
        Ok(db)
    }

    /// Refuses a database that lacks a table or a column of [`SCHEMA`], naming each, so that
    /// such a file fails when it is opened and not when the first participant connects or
    /// at export.
    fn check_schema(&self, path: &Path) -> Result<(), DbError> {
        let mut missing = Vec::new();
        for (table, expected) in schema_tables().map_err(sql_error(&self.path))? {
            let found = table_columns(&self.conn, &table).map_err(|e| open_error(path, &e))?;
            if found.is_empty() {
                missing.push(format!("there is no table `{table}`"));
                continue;
            }
            let absent: Vec<String> = expected
                .iter()
                .filter(|c| !found.iter().any(|f| f.eq_ignore_ascii_case(c)))
                .map(|c| format!("`{c}`"))
                .collect();
            if !absent.is_empty() {
                let plural = if absent.len() > 1 { "s" } else { "" };
                missing.push(format!(
                    "table `{table}` has no column{plural} {}",
                    absent.join(", ")
                ));
            }
        }
        if missing.is_empty() {
            Ok(())
        } else {
            Err(DbError::Schema {
                path: path.display().to_string(),
                message: missing.join("; "),
            })
        }
    }

    /// The rows of a query over `table` (which selects the table's key columns), each read
    /// through a [`CheckedRow`].
    fn rows<T>(
        &self,
        table: &'static Table,
        sql: &str,
        params: impl Params,
        read: impl FnMut(&CheckedRow<'_, '_>) -> Result<T, DbError>,
    ) -> Result<Vec<T>, DbError> {
        rows_of(&self.conn, &self.path, table, sql, params, read)
    }

    fn check_study(&self, path: &Path, study: &[(&str, String)]) -> Result<(), DbError> {
        for (key, value) in study {
            match self.meta(key)? {
                None => {
                    self.conn
                        .execute(
                            "INSERT INTO meta (key, value) VALUES (?1, ?2)",
                            params![key, value],
                        )
                        .map_err(sql_error(&self.path))?;
                }
                Some(s) if &s == value => {}
                Some(s) => {
                    let short = |t: &str| t.lines().next().unwrap_or("").to_string();
                    return Err(DbError::Mismatch {
                        path: path.display().to_string(),
                        message: format!(
                            "`{key}` is `{}` there and `{}` now (use a new --db file)",
                            short(&s),
                            short(value)
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// The file, as errors name it.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// A value of the `meta` table.
    pub fn meta(&self, key: &str) -> Result<Option<String>, DbError> {
        let values = self.rows(&META, "SELECT key, value FROM meta WHERE key = ?1", [key], |r| {
            r.get(1)
        })?;
        Ok(values.into_iter().next())
    }

    /// The participant with this id.
    pub fn participant(&self, id: &str) -> Result<Option<Participant>, DbError> {
        let found = self.rows(
            &PARTICIPANTS,
            &format!("SELECT {PARTICIPANT_COLUMNS} FROM participants WHERE participant = ?1"),
            [id],
            participant_row,
        )?;
        Ok(found.into_iter().next())
    }

    /// The ids of the registered participants that begin with `prefix`.
    pub fn participants_with_prefix(&self, prefix: &str) -> Result<Vec<String>, DbError> {
        self.rows(
            &PARTICIPANTS,
            "SELECT participant FROM participants WHERE substr(participant, 1, length(?1)) = ?1",
            [prefix],
            |r| r.get(0),
        )
    }

    /// Every participant, by number.
    pub fn participants(&self) -> Result<Vec<Participant>, DbError> {
        self.rows(
            &PARTICIPANTS,
            &format!("SELECT {PARTICIPANT_COLUMNS} FROM participants ORDER BY number"),
            [],
            participant_row,
        )
    }

    /// Registers a participant under the next number; `order` maps the number to the
    /// conditions in the participant's order, by controller name. The participant is read
    /// back from the row as written, so an order that a later read would refuse (naming no
    /// controller or an unknown one) is refused here, a [`DbError::Cell`] of the row, and
    /// nothing is stored.
    pub fn register(
        &mut self,
        id: &str,
        gender: &str,
        age: u32,
        av_experience: &str,
        bot: bool,
        order: impl FnOnce(usize) -> Vec<String>,
    ) -> Result<Participant, DbError> {
        let tx = self.conn.transaction().map_err(sql_error(&self.path))?;
        // One past the largest number given, not the count: a participant deleted by hand (a
        // mistyped id) would otherwise make the next number one already taken.
        let number: i64 = tx
            .query_row("SELECT coalesce(max(number) + 1, 0) FROM participants", [], |r| {
                r.get(0)
            })
            .map_err(sql_error(&self.path))?;
        let conditions = order(number as usize);
        tx.execute(
            "INSERT INTO participants (participant, number, gender, age, av_experience, conditions, bot, created_ms) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            params![id, number, gender, age, av_experience, conditions.join(";"), bot, now_ms()],
        ).map_err(sql_error(&self.path))?;
        // The row as a later read sees it (the transaction is rolled back when it is refused).
        let registered = rows_of(
            &tx,
            &self.path,
            &PARTICIPANTS,
            &format!("SELECT {PARTICIPANT_COLUMNS} FROM participants WHERE participant = ?1"),
            [id],
            participant_row,
        )?;
        let Some(registered) = registered.into_iter().next() else {
            return Err(sql_error(&self.path)(rusqlite::Error::QueryReturnedNoRows));
        };
        tx.commit().map_err(sql_error(&self.path))?;
        Ok(registered)
    }

    /// Opens a session row; returns its id.
    pub fn begin_session(
        &self,
        participant: &str,
        user_agent: &str,
        block: usize,
        episode: usize,
    ) -> Result<i64, DbError> {
        self.conn
            .execute(
                "INSERT INTO sessions (participant, started_ms, user_agent, resumed_block, resumed_episode) \
             VALUES (?1, ?2, ?3, ?4, ?5)",
                params![participant, now_ms(), user_agent, block, episode],
            )
            .map_err(sql_error(&self.path))?;
        Ok(self.conn.last_insert_rowid())
    }

    /// Closes a session row.
    pub fn end_session(
        &self,
        id: i64,
        reason: &str,
        invalid_inputs: usize,
        bad_messages: usize,
    ) -> Result<(), DbError> {
        self.conn.execute(
            "UPDATE sessions SET ended_ms = ?2, end_reason = ?3, invalid_inputs = ?4, bad_messages = ?5 WHERE id = ?1",
            params![id, now_ms(), reason, invalid_inputs, bad_messages],
        ).map_err(sql_error(&self.path))?;
        Ok(())
    }

    /// Marks every episode a crashed server left `open` as aborted, and its sessions as
    /// ended by the crash (at start); returns the episodes.
    pub fn abort_open_episodes(&self) -> Result<usize, DbError> {
        self.conn.execute(
            "UPDATE sessions SET end_reason = 'the server stopped without closing it' WHERE ended_ms IS NULL",
            [],
        ).map_err(sql_error(&self.path))?;
        self.conn
            .execute("UPDATE episodes SET status = 'aborted' WHERE status = 'open'", [])
            .map_err(sql_error(&self.path))
    }

    /// Opens an episode row; returns its id.
    #[allow(clippy::too_many_arguments)]
    pub fn begin_episode(
        &self,
        session: i64,
        participant: &str,
        block: usize,
        label: &str,
        controller: &str,
        trial: usize,
        episode: usize,
    ) -> Result<i64, DbError> {
        self.conn.execute(
            "INSERT INTO episodes (session_id, participant, block, label, status, started_ms, controller, trial, episode) \
             VALUES (?1, ?2, ?3, ?4, 'open', ?5, ?6, ?7, ?8)",
            params![session, participant, block, label, now_ms(), controller, trial, episode],
        ).map_err(sql_error(&self.path))?;
        Ok(self.conn.last_insert_rowid())
    }

    /// Commits one step.
    pub fn insert_step(&self, episode_id: i64, r: &StepRecord, x: &StepExtras) -> Result<(), DbError> {
        self.conn.execute(
            &format!(
                "INSERT INTO steps (episode_id, {STEP_RECORD_COLUMNS}, \
                 to_robot_x, to_robot_y, to_robot_theta, to_robot_v, to_human_x, to_human_y, to_human_theta, to_human_v, \
                 input_steer, input_accel, input_samples, invalid_inputs, late_inputs, latency_ms, plan_ms, filter_ms, wall_ms) \
                 VALUES ({})",
                (1..=50).map(|i| format!("?{i}")).collect::<Vec<_>>().join(", ")
            ),
            params![
                episode_id,
                r.controller,
                r.trial,
                r.episode,
                r.step,
                r.robot_x,
                r.robot_y,
                r.robot_theta,
                r.robot_v,
                r.human_x,
                r.human_y,
                r.human_theta,
                r.human_v,
                r.robot_steer,
                r.robot_accel,
                r.human_action,
                r.human_steer,
                r.human_accel,
                r.phi_gt,
                r.z_gt_progress,
                r.z_gt_safety,
                r.overlay,
                r.b_y,
                r.i_int,
                r.phi_hat,
                r.z_hat_progress,
                r.z_hat_safety,
                r.ade_1,
                r.ade_h,
                r.fde_h,
                r.beta,
                r.costs,
                r.gated_fraction,
                x.to.robot.x,
                x.to.robot.y,
                x.to.robot.theta,
                x.to.robot.v,
                x.to.human.x,
                x.to.human.y,
                x.to.human.theta,
                x.to.human.v,
                x.input.steer,
                x.input.accel,
                x.input_samples,
                x.invalid_inputs,
                x.late_inputs,
                x.latency_ms,
                x.plan_ms,
                x.filter_ms,
                now_ms(),
            ],
        ).map_err(sql_error(&self.path))?;
        Ok(())
    }

    /// Closes an episode as finished, with its record and the prediction errors of its
    /// steps (`errors[t]` = (ade_1, ade_h, fde_h) of step t), in one transaction.
    pub fn finish_episode(
        &mut self,
        episode_id: i64,
        e: &EpisodeRecord,
        errors: &[(Option<f64>, Option<f64>, Option<f64>)],
    ) -> Result<(), DbError> {
        let tx = self.conn.transaction().map_err(sql_error(&self.path))?;
        tx.execute(
            "UPDATE episodes SET status = 'finished', finished_ms = ?2, lane_progress = ?3, merged = ?4, \
             collision = ?5, min_distance = ?6, phi_gt_end = ?7, phi_hat_end = ?8, beta = ?9, \
             offroad_steps = ?10, steps = ?11 WHERE id = ?1",
            params![
                episode_id,
                now_ms(),
                e.lane_progress,
                e.merged,
                e.collision,
                e.min_distance,
                e.phi_gt_end,
                e.phi_hat_end,
                e.beta,
                e.offroad_steps,
                e.steps
            ],
        )
        .map_err(sql_error(&self.path))?;
        {
            let mut st = tx
                .prepare(
                    "UPDATE steps SET ade_1 = ?3, ade_h = ?4, fde_h = ?5 WHERE episode_id = ?1 AND step = ?2",
                )
                .map_err(sql_error(&self.path))?;
            for (t, (a1, ah, fh)) in errors.iter().enumerate() {
                st.execute(params![episode_id, t, a1, ah, fh])
                    .map_err(sql_error(&self.path))?;
            }
        }
        tx.commit().map_err(sql_error(&self.path))?;
        Ok(())
    }

    /// Marks an episode aborted (the client vanished).
    pub fn abort_episode(&self, episode_id: i64) -> Result<(), DbError> {
        self.conn
            .execute(
                "UPDATE episodes SET status = 'aborted', finished_ms = ?2 WHERE id = ?1 AND status = 'open'",
                params![episode_id, now_ms()],
            )
            .map_err(sql_error(&self.path))?;
        Ok(())
    }

    /// Ids of a participant's finished episodes of `block`, by episode index.
    pub fn finished_episodes(&self, participant: &str, block: usize) -> Result<Vec<(usize, i64)>, DbError> {
        self.rows(
            &EPISODES,
            "SELECT episode, id FROM episodes WHERE participant = ?1 AND block = ?2 AND status = 'finished' ORDER BY episode",
            params![participant, block],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
    }

    /// The logged steps of an episode for a replay: (s^{t+1}, grid action, robot control).
    pub fn replay_steps(
        &self,
        episode_id: i64,
    ) -> Result<Vec<(JointState, usize, bait::sim::Control)>, DbError> {
        self.rows(
            &STEPS,
            "SELECT to_robot_x, to_robot_y, to_robot_theta, to_robot_v, \
             to_human_x, to_human_y, to_human_theta, to_human_v, human_action, robot_steer, robot_accel, \
             episode_id, step FROM steps WHERE episode_id = ?1 ORDER BY step",
            [episode_id],
            |r| {
                Ok((
                    joint_state(r, 0)?,
                    r.get(8)?,
                    bait::sim::Control::new(r.get(9)?, r.get(10)?),
                ))
            },
        )
    }

    /// Stores a block's Likert answers.
    pub fn insert_response(&self, r: &Response) -> Result<(), DbError> {
        let [c, d, t, a] = r.values;
        self.conn.execute(
            "INSERT OR REPLACE INTO responses (participant, block, label, controller, comfort, discomfort, trust, \
             anticipation, comment, answered_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
            params![r.participant, r.block, r.label, r.controller, c, d, t, a, r.comment, now_ms()],
        ).map_err(sql_error(&self.path))?;
        Ok(())
    }

    /// Whether the participant has answered the Likert items of `block`.
    pub fn has_response(&self, participant: &str, block: usize) -> Result<bool, DbError> {
        Ok(self
            .conn
            .query_row(
                "SELECT 1 FROM responses WHERE participant = ?1 AND block = ?2",
                params![participant, block],
                |_| Ok(()),
            )
            .optional()
            .map_err(sql_error(&self.path))?
            .is_some())
    }

    /// Every response, by participant number and block.
    pub fn responses(&self) -> Result<Vec<Response>, DbError> {
        self.rows(
            &RESPONSES,
            "SELECT r.participant, r.block, r.label, r.controller, \
             r.comfort, r.discomfort, r.trust, r.anticipation, r.comment \
             FROM responses r JOIN participants p USING (participant) ORDER BY p.number, r.block",
            [],
            |r| {
                Ok(Response {
                    participant: r.get(0)?,
                    block: r.get(1)?,
                    label: r.get(2)?,
                    controller: r.get(3)?,
                    values: [r.get(4)?, r.get(5)?, r.get(6)?, r.get(7)?],
                    comment: r.get(8)?,
                })
            },
        )
    }

    /// The finished episodes of `controller` in blocks ≥ 1 (not the practice), by trial and
    /// episode.
    pub fn episode_records(&self, controller: &str) -> Result<Vec<StoredEpisode>, DbError> {
        self.rows(
            &EPISODES,
            &format!(
                "SELECT id, participant, {EPISODE_RECORD_COLUMNS} FROM episodes \
                 WHERE controller = ?1 AND block >= 1 AND status = 'finished' ORDER BY trial, episode"
            ),
            [controller],
            |r| {
                Ok(StoredEpisode {
                    id: r.get(0)?,
                    participant: r.get(1)?,
                    record: EpisodeRecord {
                        controller: r.get(2)?,
                        trial: r.get(3)?,
                        episode: r.get(4)?,
                        lane_progress: r.get(5)?,
                        merged: r.get(6)?,
                        collision: r.get(7)?,
                        min_distance: r.get(8)?,
                        phi_gt_end: r.get(9)?,
                        phi_hat_end: r.get(10)?,
                        beta: r.get(11)?,
                        offroad_steps: r.get(12)?,
                        steps: r.get(13)?,
                    },
                })
            },
        )
    }

    /// The steps of an episode, every column, by step.
    pub fn episode_steps(&self, episode_id: i64) -> Result<Vec<StoredStep>, DbError> {
        self.rows(
            &STEPS,
            &format!(
                "SELECT {STEP_RECORD_COLUMNS}, {STEP_EXTRAS_COLUMNS}, wall_ms, episode_id \
                 FROM steps WHERE episode_id = ?1 ORDER BY step"
            ),
            [episode_id],
            |r| {
                // The extras follow the record's columns.
                let at = STEP_RECORD_COLUMNS.split(',').count();
                Ok(StoredStep {
                    record: StepRecord {
                        controller: r.get(0)?,
                        trial: r.get(1)?,
                        episode: r.get(2)?,
                        step: r.get(3)?,
                        robot_x: r.get(4)?,
                        robot_y: r.get(5)?,
                        robot_theta: r.get(6)?,
                        robot_v: r.get(7)?,
                        human_x: r.get(8)?,
                        human_y: r.get(9)?,
                        human_theta: r.get(10)?,
                        human_v: r.get(11)?,
                        robot_steer: r.get(12)?,
                        robot_accel: r.get(13)?,
                        human_action: r.get(14)?,
                        human_steer: r.get(15)?,
                        human_accel: r.get(16)?,
                        phi_gt: r.get(17)?,
                        z_gt_progress: r.get(18)?,
                        z_gt_safety: r.get(19)?,
                        overlay: r.get(20)?,
                        b_y: r.get(21)?,
                        i_int: r.get(22)?,
                        phi_hat: r.get(23)?,
                        z_hat_progress: r.get(24)?,
                        z_hat_safety: r.get(25)?,
                        ade_1: r.get(26)?,
                        ade_h: r.get(27)?,
                        fde_h: r.get(28)?,
                        beta: r.get(29)?,
                        costs: r.get(30)?,
                        gated_fraction: r.get(31)?,
                    },
                    extras: StepExtras {
                        to: joint_state(r, at)?,
                        input: bait::sim::Control::new(r.get(at + 8)?, r.get(at + 9)?),
                        input_samples: r.get(at + 10)?,
                        invalid_inputs: r.get(at + 11)?,
                        late_inputs: r.get(at + 12)?,
                        latency_ms: r.get(at + 13)?,
                        plan_ms: r.get(at + 14)?,
                        filter_ms: r.get(at + 15)?,
                    },
                    wall_ms: r.get(at + 16)?,
                })
            },
        )
    }

    /// Every session, by id.
    pub fn sessions(&self) -> Result<Vec<Session>, DbError> {
        self.rows(
            &SESSIONS,
            "SELECT id, participant, started_ms, ended_ms, end_reason, user_agent, resumed_block, \
             resumed_episode, invalid_inputs, bad_messages FROM sessions ORDER BY id",
            [],
            |r| {
                Ok(Session {
                    id: r.get(0)?,
                    participant: r.get(1)?,
                    started_ms: r.get(2)?,
                    ended_ms: r.get(3)?,
                    end_reason: r.get(4)?,
                    user_agent: r.get(5)?,
                    resumed_block: r.get(6)?,
                    resumed_episode: r.get(7)?,
                    invalid_inputs: r.get(8)?,
                    bad_messages: r.get(9)?,
                })
            },
        )
    }

    /// Step latencies (ms) of every stored step of `controller` (conditions only, every
    /// attempt), in order of commit.
    pub fn latencies(&self, controller: &str) -> Result<Vec<f64>, DbError> {
        self.rows(
            &STEPS,
            "SELECT s.latency_ms, s.episode_id, s.step FROM steps s JOIN episodes e ON s.episode_id = e.id \
             WHERE s.controller = ?1 AND e.block >= 1 ORDER BY s.rowid",
            [controller],
            |r| r.get(0),
        )
    }

    /// The aborted attempts at the episodes of `controller` (conditions only): a lost
    /// connection, a stopped server or an episode not driven (driven again later, unless the
    /// participant never came back).
    pub fn aborted_attempts(&self, controller: &str) -> Result<usize, DbError> {
        self.conn
            .query_row(
                "SELECT count(*) FROM episodes WHERE controller = ?1 AND block >= 1 AND status = 'aborted'",
                [controller],
                |r| r.get(0),
            )
            .map_err(sql_error(&self.path))
    }

    /// A single number from a query (for checks and reports).
    pub fn count(&self, sql: &str) -> Result<i64, DbError> {
        self.conn
            .query_row(sql, [], |r| r.get(0))
            .map_err(sql_error(&self.path))
    }
}

/// The rows of a query on `conn` (the database at `path`, or a transaction on it) over
/// `table` (which selects the table's key columns), each read through a [`CheckedRow`].
fn rows_of<T>(
    conn: &Connection,
    path: &str,
    table: &'static Table,
    sql: &str,
    params: impl Params,
    mut read: impl FnMut(&CheckedRow<'_, '_>) -> Result<T, DbError>,
) -> Result<Vec<T>, DbError> {
    let mut st = conn.prepare(sql).map_err(sql_error(path))?;
    let mut rows = st.query(params).map_err(sql_error(path))?;
    let mut out = Vec::new();
    while let Some(row) = rows.next().map_err(sql_error(path))? {
        out.push(read(&CheckedRow { row, table, path })?);
    }
    Ok(out)
}

/// The joint state of the 8 cells from `at` on: the robot's x, y, θ, v, then the human's.
fn joint_state(r: &CheckedRow<'_, '_>, at: usize) -> Result<JointState, DbError> {
    let car = |i: usize| -> Result<VehicleState, DbError> {
        Ok(VehicleState {
            x: r.get(i)?,
            y: r.get(i + 1)?,
            theta: r.get(i + 2)?,
            v: r.get(i + 3)?,
        })
    };
    Ok(JointState {
        robot: car(at)?,
        human: car(at + 4)?,
    })
}

/// The columns [`participant_row`] reads.
const PARTICIPANT_COLUMNS: &str = "participant, number, gender, age, av_experience, conditions, bot";

fn participant_row(r: &CheckedRow<'_, '_>) -> Result<Participant, DbError> {
    // The participant's order names the controllers the server runs.
    let conditions: Option<Vec<ControllerKind>> = r
        .get::<String>(5)?
        .split(';')
        .filter(|s| !s.is_empty())
        .map(ControllerKind::from_name)
        .collect();
    let Some(conditions) = conditions.filter(|c| !c.is_empty()) else {
        return Err(r.bad_cell(5, "a `;`-separated list of controller names"));
    };
    Ok(Participant {
        participant: r.get(0)?,
        number: r.get(1)?,
        gender: r.get(2)?,
        age: r.get(3)?,
        av_experience: r.get(4)?,
        conditions,
        bot: r.get(6)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_commit_is_synced_to_the_disk() {
        // WAL with `synchronous = NORMAL` leaves the last commits to the operating system's
        // cache: a power cut during a session could take steps the participant drove.
        let tmp = tempfile::tempdir().unwrap();
        let db = StudyDb::open(&tmp.path().join("study.sqlite"), &[]).unwrap();
        let sync: i64 = db.conn.query_row("PRAGMA synchronous", [], |r| r.get(0)).unwrap();
        assert_eq!(sync, 2, "FULL");
        let mode: String = db
            .conn
            .query_row("PRAGMA journal_mode", [], |r| r.get(0))
            .unwrap();
        assert_eq!(mode, "wal");
    }

    #[test]
    fn exporting_from_a_folder_or_a_missing_file_says_which() {
        let tmp = tempfile::tempdir().unwrap();
        let message = |path: &Path| match StudyDb::open_read_only(path) {
            Err(DbError::Open { message, .. }) => message,
            other => panic!("{}: {:?}", path.display(), other.map(|_| ())),
        };
        assert_eq!(message(tmp.path()), "a folder, not a database file");
        assert_eq!(message(&tmp.path().join("missing.sqlite")), "no such file");
    }

    #[test]
    fn an_order_naming_no_controller_or_an_unknown_one_is_not_registered() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("study.sqlite");
        let mut db = StudyDb::open(&path, &[]).unwrap();
        for (order, text) in [
            (vec!["scripted-merge", "warp-drive"], "scripted-merge;warp-drive"),
            (vec![], ""),
        ] {
            let order = || order.iter().map(|c| c.to_string()).collect();
            let e = db.register("P01", "f", 30, "no", false, |_| order()).unwrap_err();
            assert_eq!(
                e.to_string(),
                format!(
                    "study database {}: table `participants`, row (participant \"P01\"), column `conditions`: \
                     holds the text {text:?} where a `;`-separated list of controller names is expected",
                    path.display()
                )
            );
            assert_eq!(
                db.participant("P01").unwrap(),
                None,
                "{text:?}: nothing is stored"
            );
        }
        let p = db
            .register("P01", "f", 30, "no", false, |_| vec!["scripted-merge".into()])
            .unwrap();
        assert_eq!(
            (p.number, &p.conditions[..]),
            (0, &[ControllerKind::ScriptedMerge][..])
        );
        assert_eq!(db.participants().unwrap(), [p]);
    }

    #[test]
    fn a_participant_deleted_by_hand_leaves_its_number_unused_not_taken_twice() {
        let tmp = tempfile::tempdir().unwrap();
        let mut db = StudyDb::open(&tmp.path().join("study.sqlite"), &[]).unwrap();
        let order = |_| vec!["scripted-merge".to_string()];
        for id in ["typo", "P01", "P02"] {
            db.register(id, "f", 30, "no", false, order).unwrap();
        }
        db.conn
            .execute("DELETE FROM participants WHERE participant = 'typo'", [])
            .unwrap();
        let p = db.register("P03", "f", 30, "no", false, order).unwrap();
        assert_eq!(p.number, 3);
    }
}
