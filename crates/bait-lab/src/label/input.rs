//! What the labelling and the study analysis read, and what they refuse: the condition
//! folders of a records root, their `steps.csv` (and, for the study, `episodes.csv`), and the
//! `config.toml` each was recorded with.
//!
//! A records file is refused as a whole ([`LabelError::Row`], naming the file, the line and
//! the column) for a number in a column that is read that is not finite (NaN, ±inf, or a
//! literal such as `1e999` that overflows) or whose magnitude is beyond its bound:
//! [`MAX_ABS_VALUE`] (1e150, whose squares stay finite), and [`MAX_ABS_SQUARED`] (1e75) for
//! the φ and z columns, whose differences Table I squares (φ MSE, z MSE) before its standard
//! deviation squares them again; for a row that does not parse (a cell, naming its column;
//! invalid UTF-8; a number of cells other than the header's); and for a line longer than
//! [`MAX_CSV_LINE_BYTES`](crate::records::MAX_CSV_LINE_BYTES) (1 MiB), refused after reading
//! no more than that, so that `/dev/zero` or a large file without a line break is not read
//! into memory until the process is killed. [`read_rows`] reads a file so and
//! [`check_cells`] is the test; the study analysis reads `episodes.csv` with them, and its
//! `likert.csv` and `participants.csv` with [`CsvRows`], which gives each row the line of the
//! file it starts on (the csv crate's own count is wrong after CRLF line ends and blank
//! lines). A `steps.csv` is also refused for a second row of the same
//! (controller, trial, episode, step), naming both lines ([`FirstLines`]), and a records
//! root for two condition folders holding rows of the same controller
//! ([`LabelError::SplitController`]: labels and episodes are matched by controller, trial,
//! episode and step, so the folders' rows would mix). Empty cells stay what they mean (no
//! ground truth, no β, …). A `config.toml` that exists but cannot be read or parsed is an
//! error; only a missing one falls back to the next candidate, and then to the defaults.

use super::LabelError;
use crate::experiment::files;
use crate::records::{csv_row_fault, LineLimited, LineTooLong, ReadError, RecordLines, StepRecord};
use crate::stats::MAX_ABS_VALUE;
use bait::config::Config;
use serde::de::DeserializeOwned;
use std::collections::hash_map::{Entry, HashMap};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The key of a step row: (controller, trial, episode, step).
pub type StepKey = (String, usize, usize, usize);

/// The largest magnitude of a φ or z column of `steps.csv` (√[`MAX_ABS_VALUE`]): Table I
/// squares their differences (φ MSE, z MSE, at most 4 · 1e150) and its standard deviation
/// squares those again, which stays finite over millions of steps.
pub const MAX_ABS_SQUARED: f64 = 1e75;

/// The records of one condition folder and the configuration it was recorded with.
#[derive(Debug, Clone)]
pub struct ConditionRecords {
    /// The folder holding `steps.csv`.
    pub dir: PathBuf,
    /// Its step rows.
    pub steps: Vec<StepRecord>,
    /// The configuration (`config.toml` of the folder or of the records root; defaults if
    /// neither exists).
    pub config: Config,
    /// Where `config` came from (a path, or "defaults").
    pub config_source: String,
}

/// A numeric cell of a row as it is checked: its column, its number (`None` when the cell
/// is empty) and the largest magnitude the number may have.
pub type Cell = (&'static str, Option<f64>, f64);

/// The numeric cells of a step row that eq. pseudo_label reads (the state, the robot's
/// control and b_y; see [`super::sequence_data`]).
fn label_inputs(r: &StepRecord) -> [Cell; 11] {
    [
        ("robot_x", r.robot_x),
        ("robot_y", r.robot_y),
        ("robot_theta", r.robot_theta),
        ("robot_v", r.robot_v),
        ("human_x", r.human_x),
        ("human_y", r.human_y),
        ("human_theta", r.human_theta),
        ("human_v", r.human_v),
        ("robot_steer", r.robot_steer),
        ("robot_accel", r.robot_accel),
        ("b_y", r.b_y),
    ]
    .map(|(column, v)| (column, Some(v), MAX_ABS_VALUE))
}

/// The numeric cells of a step row that Table I and the check of the labels read (see
/// [`crate::metrics::step_metrics`]); an empty cell is `None`.
fn scored_cells(r: &StepRecord) -> [Cell; 9] {
    [
        ("phi_gt", r.phi_gt, MAX_ABS_SQUARED),
        ("z_gt_progress", r.z_gt_progress, MAX_ABS_SQUARED),
        ("z_gt_safety", r.z_gt_safety, MAX_ABS_SQUARED),
        ("phi_hat", Some(r.phi_hat), MAX_ABS_SQUARED),
        ("z_hat_progress", Some(r.z_hat_progress), MAX_ABS_SQUARED),
        ("z_hat_safety", Some(r.z_hat_safety), MAX_ABS_SQUARED),
        ("ade_1", r.ade_1, MAX_ABS_VALUE),
        ("ade_h", r.ade_h, MAX_ABS_VALUE),
        ("fde_h", r.fde_h, MAX_ABS_VALUE),
    ]
}

/// Why a number cannot be used, if it cannot: it is not finite, or beyond ±`max`.
fn unusable(v: f64, max: f64) -> Option<String> {
    if !v.is_finite() {
        Some(format!("{v} is not a finite number"))
    } else if v.abs() > max {
        Some(format!(
            "{v:e} is beyond ±{max:e} (larger values overflow the sums of the statistics)"
        ))
    } else {
        None
    }
}

/// The first of `cells` whose number cannot be used: its column and why.
fn first_unusable(cells: impl IntoIterator<Item = Cell>) -> Option<(&'static str, String)> {
    cells
        .into_iter()
        .find_map(|(column, v, max)| unusable(v?, max).map(|why| (column, why)))
}

/// Refuses the first of `cells` whose number cannot be used, naming its column and why
/// (the message of a [`LabelError::Row`]; see [`read_rows`]).
pub fn check_cells(cells: impl IntoIterator<Item = Cell>) -> Result<(), String> {
    match first_unusable(cells) {
        Some((column, why)) => Err(format!("column `{column}`: {why}")),
        None => Ok(()),
    }
}

/// The first input of eq. pseudo_label in a step row that cannot be used: its column and why.
pub(super) fn unusable_input(r: &StepRecord) -> Option<(&'static str, String)> {
    first_unusable(label_inputs(r))
}

/// The records of a CSV file with a header line, each with the line of the file it starts
/// on ([`RecordLines`]). A row the csv crate refuses (invalid UTF-8; with `flexible` off,
/// a number of cells other than the header's) is refused as a [`LabelError::Row`] naming the
/// file, the line and, for a cell, its column.
pub struct CsvRows {
    path: String,
    reader: csv::Reader<std::io::Cursor<Vec<u8>>>,
    headers: csv::StringRecord,
    lines: RecordLines,
}

impl CsvRows {
    /// Reads `path` whole and its header line (`flexible`: rows may have any number of
    /// cells). A file without even a header line has an empty header and no rows. A line
    /// longer than [`MAX_CSV_LINE_BYTES`](crate::records::MAX_CSV_LINE_BYTES) is refused
    /// ([`LabelError::Row`], naming the file and the line) after reading no more than that: a
    /// `steps.csv` may be hundreds of MB, so the file is bounded by its lines, not its size.
    pub fn open(path: &Path, flexible: bool) -> Result<Self, LabelError> {
        use std::io::Read;
        let mut text = Vec::new();
        std::fs::File::open(path)
            .and_then(|file| LineLimited::new(file).read_to_end(&mut text))
            .map_err(|source| match LineTooLong::of(&source) {
                Some(long) => LabelError::Row {
                    path: path.display().to_string(),
                    line: long.line,
                    message: LineTooLong::reason(),
                },
                None => ReadError::Io {
                    path: path.display().to_string(),
                    source,
                }
                .into(),
            })?;
        let lines = RecordLines::new(&text);
        let mut rows = Self {
            path: path.display().to_string(),
            reader: csv::ReaderBuilder::new()
                .flexible(flexible)
                .from_reader(std::io::Cursor::new(text)),
            headers: csv::StringRecord::new(),
            lines,
        };
        rows.headers = match rows.reader.headers() {
            Ok(headers) => headers.clone(),
            Err(e) => return Err(rows.refuse(e)),
        };
        Ok(rows)
    }

    /// The header line.
    pub fn headers(&self) -> &csv::StringRecord {
        &self.headers
    }

    /// The next row and its line; None at the end of the file.
    pub fn next_row(&mut self) -> Result<Option<(csv::StringRecord, u64)>, LabelError> {
        let mut record = csv::StringRecord::new();
        match self.reader.read_record(&mut record) {
            Ok(false) => Ok(None),
            Ok(true) => {
                let line = record.position().map_or(0, |p| self.line_of(p));
                Ok(Some((record, line)))
            }
            Err(e) => Err(self.refuse(e)),
        }
    }

    /// The line of the record at `pos` (the records in file order).
    fn line_of(&mut self, pos: &csv::Position) -> u64 {
        self.lines.of(self.reader.get_ref().get_ref(), pos)
    }

    /// The file refused for `e`, an error of the row just read.
    fn refuse(&mut self, e: csv::Error) -> LabelError {
        let line = e.position().cloned().map(|pos| self.line_of(&pos));
        self.refuse_at(line, e)
    }

    /// The file refused for `e` at the row on `line` ([`csv_row_fault`]), or as a whole for an
    /// error of no row.
    pub fn refuse_at(&self, line: Option<u64>, e: csv::Error) -> LabelError {
        match (line, csv_row_fault(e.kind(), &self.headers)) {
            (Some(line), Some(message)) => self.refuse_line(line, message),
            _ => ReadError::Csv {
                path: self.path.clone(),
                source: e,
            }
            .into(),
        }
    }

    /// The file refused at `line`, saying why.
    pub fn refuse_line(&self, line: u64, message: String) -> LabelError {
        LabelError::Row {
            path: self.path.clone(),
            line,
            message,
        }
    }
}

/// Reads the rows of a CSV file with a header line (as [`crate::records::read_csv`] does)
/// and refuses the file ([`LabelError::Row`], naming it and the line) at the first row that
/// does not parse (naming the column) or for which `check`, given the row and its line,
/// gives a message. Lines are those of the file ([`CsvRows`]).
pub fn read_rows<T: DeserializeOwned>(
    path: &Path,
    mut check: impl FnMut(&T, u64) -> Result<(), String>,
) -> Result<Vec<T>, LabelError> {
    let mut csv = CsvRows::open(path, false)?;
    let mut rows = Vec::new();
    while let Some((record, line)) = csv.next_row()? {
        let row: T = record
            .deserialize(Some(csv.headers()))
            .map_err(|e| csv.refuse_at(Some(line), e))?;
        check(&row, line).map_err(|message| csv.refuse_line(line, message))?;
        rows.push(row);
    }
    Ok(rows)
}

/// The line of the first row of each key of a file: a second row of a key already met is
/// refused as a duplicate, naming the line of the first.
#[derive(Debug)]
pub struct FirstLines<K>(HashMap<K, u64>);

impl<K> Default for FirstLines<K> {
    /// No row met yet.
    fn default() -> Self {
        Self(HashMap::new())
    }
}

impl<K: Eq + std::hash::Hash> FirstLines<K> {
    /// Records that the row of `key` is on `line`; refuses a second row of it, `name`
    /// saying what the key is (`controller bait-trust, trial 0, episode 1`).
    pub fn claim(&mut self, key: K, line: u64, name: impl FnOnce(&K) -> String) -> Result<(), String> {
        match self.0.entry(key) {
            Entry::Occupied(first) => Err(format!(
                "a duplicate row: {} is already on line {}",
                name(first.key()),
                first.get()
            )),
            Entry::Vacant(slot) => {
                slot.insert(line);
                Ok(())
            }
        }
    }
}

/// Refuses a step row with a number that cannot be used in a column that feeds the labels or
/// Table I, naming the column and why (the records' readers and a resumed run's shards).
pub fn check_step_row(row: &StepRecord) -> Result<(), String> {
    check_cells(label_inputs(row).into_iter().chain(scored_cells(row)))
}

/// Reads a `steps.csv`, refusing a number that cannot be used in a column that feeds the
/// labels or Table I, or a second row of the same step.
fn read_steps(path: &Path) -> Result<Vec<StepRecord>, LabelError> {
    let mut first_lines: FirstLines<StepKey> = FirstLines::default();
    read_rows(path, |row: &StepRecord, line| {
        check_step_row(row)?;
        let key = (row.controller.clone(), row.trial, row.episode, row.step);
        first_lines.claim(key, line, |(controller, trial, episode, step)| {
            format!("controller {controller}, trial {trial}, episode {episode}, step {step}")
        })
    })
}

/// The condition folder each controller's rows are in, as the folders of a records root are
/// read: a second folder with rows of the same controller is refused
/// ([`LabelError::SplitController`]).
#[derive(Debug)]
pub struct ControllerFolders {
    /// The file of each folder whose rows these are (`steps.csv`, `episodes.csv`).
    file: &'static str,
    /// Controller → the folder its rows were first met in.
    folders: HashMap<String, PathBuf>,
}

impl ControllerFolders {
    /// No folder read yet, of the rows of `file`.
    pub fn new(file: &'static str) -> Self {
        Self {
            file,
            folders: HashMap::new(),
        }
    }

    /// Records that `dir` holds rows of `controllers`; refuses one already met in another
    /// folder, naming both.
    pub fn claim<'a>(
        &mut self,
        dir: &Path,
        controllers: impl IntoIterator<Item = &'a str>,
    ) -> Result<(), LabelError> {
        for controller in controllers.into_iter().collect::<BTreeSet<_>>() {
            match self.folders.get(controller) {
                Some(first) if first != dir => {
                    return Err(LabelError::SplitController {
                        controller: controller.to_string(),
                        file: self.file,
                        first: first.display().to_string(),
                        second: dir.display().to_string(),
                    })
                }
                Some(_) => {}
                None => {
                    self.folders.insert(controller.to_string(), dir.to_path_buf());
                }
            }
        }
        Ok(())
    }
}

/// The folders of a records root that hold `steps.csv`: the root itself (a `bait run`
/// folder), or else its sub-folders (a `bait reproduce` or `bait study export` folder), sorted.
pub fn condition_dirs(root: &Path) -> Result<Vec<PathBuf>, LabelError> {
    if root.join(files::STEPS).is_file() {
        return Ok(vec![root.to_path_buf()]);
    }
    let entries = std::fs::read_dir(root).map_err(|source| ReadError::Io {
        path: root.display().to_string(),
        source,
    })?;
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join(files::STEPS).is_file())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(LabelError::NoRecords(root.display().to_string()));
    }
    Ok(dirs)
}

fn load_config(path: &Path) -> Result<Config, LabelError> {
    let text = bait::config::read_config_file(path).map_err(|source| ReadError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Config::from_toml_str(&text).map_err(|e| LabelError::Config {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// The configuration a condition folder was recorded with and where it came from: the first
/// of `dir/config.toml` and `root/config.toml` that exists, the defaults when neither does.
/// One that exists but cannot be read (a folder, a dangling link, no permission) or parsed
/// is an error, never a reason to fall back.
fn condition_config(dir: &Path, root: &Path) -> Result<(Config, String), LabelError> {
    for path in [dir.join(files::CONFIG), root.join(files::CONFIG)] {
        match std::fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            _ => return Ok((load_config(&path)?, path.display().to_string())),
        }
    }
    Ok((Config::default(), "defaults".to_string()))
}

/// Reads every condition folder of a records root with its configuration; two folders
/// holding rows of the same controller are refused.
pub fn read_records(root: &Path) -> Result<Vec<ConditionRecords>, LabelError> {
    let mut out = Vec::new();
    let mut folders = ControllerFolders::new(files::STEPS);
    for dir in condition_dirs(root)? {
        let steps = read_steps(&dir.join(files::STEPS))?;
        folders.claim(&dir, steps.iter().map(|s| s.controller.as_str()))?;
        let (config, config_source) = condition_config(&dir, root)?;
        out.push(ConditionRecords {
            dir,
            steps,
            config,
            config_source,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_audited_columns_are_columns_of_steps_csv() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/study/bait-trust/steps.csv");
        let text = std::fs::read_to_string(&path).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let r = &read_steps(&path).unwrap()[0];
        let columns: Vec<&str> = label_inputs(r)
            .iter()
            .map(|c| c.0)
            .chain(scored_cells(r).iter().map(|c| c.0))
            .collect();
        for c in &columns {
            assert!(header.contains(c), "`{c}` is not a column of {header:?}");
        }
        let mut unique = columns.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), columns.len(), "{columns:?}");
    }

    #[test]
    fn within_the_bounds_table_i_is_finite_and_beyond_the_squared_one_its_spread_is_not() {
        assert!((MAX_ABS_SQUARED * MAX_ABS_SQUARED / MAX_ABS_VALUE - 1.0).abs() < 1e-12);
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/study/bait-trust/steps.csv");
        let steps = read_steps(&path).unwrap();
        // every other row at the bounds
        let table = |phi_hat: f64| {
            let mut steps = steps.clone();
            for r in steps.iter_mut().step_by(2) {
                r.phi_hat = phi_hat;
                r.z_hat_safety = -phi_hat;
                r.ade_1 = Some(MAX_ABS_VALUE);
            }
            crate::metrics::table1(&steps)
        };
        for (metric, m) in table(MAX_ABS_SQUARED) {
            assert!(m.mean.is_finite() && m.std.is_finite(), "{metric}: {m:?}");
        }
        // φ MSE squares φ̂ − φ^GT and its std squares that again
        let beyond = table(MAX_ABS_VALUE);
        assert!(beyond["phi_mse"].std.is_infinite() && beyond["z_mse"].std.is_infinite());
    }

    #[test]
    #[cfg(unix)]
    fn a_line_longer_than_the_limit_refuses_the_file_at_its_line_after_reading_no_more() {
        use crate::records::MAX_CSV_LINE_BYTES;
        // Read whole, /dev/zero (no line break, no end) would take all the memory.
        let e = CsvRows::open(Path::new("/dev/zero"), true)
            .err()
            .unwrap()
            .to_string();
        assert_eq!(e, "/dev/zero: line 1: longer than 1 MiB: not a CSV file of rows");
        // The records of a study: a `steps.csv` after its header line, and hand-made
        // tables, flexible or not, whose second line is a byte too long.
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/study/bait-trust/steps.csv");
        let header = std::fs::read_to_string(fixture).unwrap();
        let header = header.lines().next().unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("steps.csv");
        let long = "x".repeat(MAX_CSV_LINE_BYTES as usize);
        std::fs::write(&path, format!("{header}\n{long}x\nno,more\n")).unwrap();
        let e = read_steps(&path).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "{}: line 2: longer than 1 MiB: not a CSV file of rows",
                path.display()
            )
        );
        assert!(matches!(
            CsvRows::open(&path, true),
            Err(LabelError::Row { line: 2, .. })
        ));
        // A line of the longest length is a line (here a row of one cell).
        std::fs::write(&path, format!("a\n{long}\r\n")).unwrap();
        let mut rows = CsvRows::open(&path, false).unwrap();
        let (row, line) = rows.next_row().unwrap().unwrap();
        assert_eq!((row.len(), row[0].len(), line), (1, long.len(), 2));
    }
}
