//! What the labelling reads, and what it refuses: the condition folders of a records root,
//! their `steps.csv`, and the `config.toml` each was recorded with.
//!
//! A `steps.csv` is refused as a whole ([`LabelError::Row`], naming the file and the line)
//! for a number that is not finite (NaN, ±inf, or a literal such as `1e999` that overflows)
//! in a column the labels or Table I read, and for a second row of the same (controller,
//! trial, episode, step). Empty cells stay what they mean (no ground truth, no β, …). A
//! `config.toml` that exists but cannot be read or parsed is an error; only a missing one
//! falls back to the next candidate, and then to the defaults.

use super::LabelError;
use crate::records::{ReadError, StepRecord};
use bait::config::Config;
use std::collections::hash_map::{Entry, HashMap};
use std::path::{Path, PathBuf};

/// The key of a step row: (controller, trial, episode, step).
pub type StepKey = (String, usize, usize, usize);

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

/// The numeric cells of a step row that eq. pseudo_label reads (the state, the robot's
/// control and b_y; see [`super::sequence_data`]), by column name.
fn label_inputs(r: &StepRecord) -> [(&'static str, f64); 11] {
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
}

/// The numeric cells of a step row that Table I and the check of the labels read (see
/// [`crate::metrics::step_metrics`]), by column name; an empty cell is `None`.
fn scored_cells(r: &StepRecord) -> [(&'static str, Option<f64>); 9] {
    [
        ("phi_gt", r.phi_gt),
        ("z_gt_progress", r.z_gt_progress),
        ("z_gt_safety", r.z_gt_safety),
        ("phi_hat", Some(r.phi_hat)),
        ("z_hat_progress", Some(r.z_hat_progress)),
        ("z_hat_safety", Some(r.z_hat_safety)),
        ("ade_1", r.ade_1),
        ("ade_h", r.ade_h),
        ("fde_h", r.fde_h),
    ]
}

/// The first of `cells` that holds a number that is not finite: its column and value.
fn first_non_finite(
    cells: impl IntoIterator<Item = (&'static str, Option<f64>)>,
) -> Option<(&'static str, f64)> {
    cells
        .into_iter()
        .find_map(|(column, v)| v.filter(|v| !v.is_finite()).map(|v| (column, v)))
}

/// The first input of eq. pseudo_label in a step row that is not finite: its column and value.
pub(super) fn non_finite_input(r: &StepRecord) -> Option<(&'static str, f64)> {
    first_non_finite(label_inputs(r).map(|(column, v)| (column, Some(v))))
}

/// The first cell of a step row that feeds the labels or Table I and is not finite.
fn non_finite_cell(r: &StepRecord) -> Option<(&'static str, f64)> {
    non_finite_input(r).or_else(|| first_non_finite(scored_cells(r)))
}

/// The line each record of a CSV text starts on. The csv crate's own count
/// ([`csv::Position::line`]) is one short after a CRLF line end and for the first record
/// after a blank line (BurntSushi/rust-csv#395, #208), so lines are counted here from the
/// records' byte offsets, which are exact.
struct RecordLines<'a> {
    text: &'a [u8],
    /// Where the previous record starts.
    offset: usize,
    /// Its line.
    line: u64,
}

impl<'a> RecordLines<'a> {
    fn new(text: &'a [u8]) -> Self {
        Self {
            text,
            offset: 0,
            line: 1,
        }
    }

    /// The line of the record at `pos` (called for the records in file order).
    fn of(&mut self, pos: &csv::Position) -> u64 {
        // A record's offset may point at the end of the line before it (the LF of a CRLF)
        // or at skipped blank lines: no record starts with a line end.
        let mut start = usize::try_from(pos.byte()).map_or(self.text.len(), |b| b.min(self.text.len()));
        while matches!(self.text.get(start), Some(b'\r' | b'\n')) {
            start += 1;
        }
        let passed = &self.text[self.offset.min(start)..start];
        self.line += passed.iter().filter(|&&b| b == b'\n').count() as u64;
        self.offset = start;
        self.line
    }
}

/// Reads a `steps.csv` (as [`crate::records::read_csv`] does, keeping each row's line) and
/// refuses a non-finite number in a column that feeds the labels or Table I, or a second
/// row of the same step.
fn read_steps(path: &Path) -> Result<Vec<StepRecord>, LabelError> {
    let shown = || path.display().to_string();
    let csv_err = |source| ReadError::Csv {
        path: shown(),
        source,
    };
    let text = std::fs::read(path).map_err(|source| ReadError::Io {
        path: shown(),
        source,
    })?;
    let mut lines = RecordLines::new(&text);
    let mut reader = csv::Reader::from_reader(text.as_slice());
    let headers = reader.headers().map_err(csv_err)?.clone();
    let mut first_line: HashMap<StepKey, u64> = HashMap::new();
    let mut steps = Vec::new();
    for record in reader.records() {
        let record = record.map_err(csv_err)?;
        let line = record.position().map_or(0, |p| lines.of(p));
        let row: StepRecord = record.deserialize(Some(&headers)).map_err(csv_err)?;
        let refuse = |message: String| LabelError::Row {
            path: shown(),
            line,
            message,
        };
        if let Some((column, v)) = non_finite_cell(&row) {
            return Err(refuse(format!("column `{column}`: {v} is not a finite number")));
        }
        let key = (row.controller.clone(), row.trial, row.episode, row.step);
        match first_line.entry(key) {
            Entry::Occupied(first) => {
                let (controller, trial, episode, step) = first.key();
                return Err(refuse(format!(
                    "a duplicate row: controller {controller}, trial {trial}, episode {episode}, \
                     step {step} is already on line {}",
                    first.get()
                )));
            }
            Entry::Vacant(slot) => {
                slot.insert(line);
            }
        }
        steps.push(row);
    }
    Ok(steps)
}

/// The folders of a records root that hold `steps.csv`: the root itself (a `bait run`
/// folder), or else its sub-folders (a `bait reproduce` or `bait study export` folder), sorted.
pub fn condition_dirs(root: &Path) -> Result<Vec<PathBuf>, LabelError> {
    if root.join("steps.csv").is_file() {
        return Ok(vec![root.to_path_buf()]);
    }
    let entries = std::fs::read_dir(root).map_err(|source| ReadError::Io {
        path: root.display().to_string(),
        source,
    })?;
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("steps.csv").is_file())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(LabelError::NoRecords(root.display().to_string()));
    }
    Ok(dirs)
}

fn load_config(path: &Path) -> Result<Config, LabelError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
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
    for path in [dir.join("config.toml"), root.join("config.toml")] {
        match std::fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            _ => return Ok((load_config(&path)?, path.display().to_string())),
        }
    }
    Ok((Config::default(), "defaults".to_string()))
}

/// Reads every condition folder of a records root with its configuration.
pub fn read_records(root: &Path) -> Result<Vec<ConditionRecords>, LabelError> {
    let mut out = Vec::new();
    for dir in condition_dirs(root)? {
        let steps = read_steps(&dir.join("steps.csv"))?;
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
}
