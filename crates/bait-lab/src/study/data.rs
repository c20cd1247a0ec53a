//! Reading an exported study folder and deciding, per analysis, which participants are
//! complete. Nothing is dropped silently: every participant left out of an analysis gets an
//! [`Exclusion`] with the reason.
//!
//! The folder (`bait study export`, or `bait reproduce` output plus the two files below):
//!
//! * `<condition>/episodes.csv`, `<condition>/steps.csv` — `bait run`'s records, trial =
//!   participant; each controller's rows in one condition folder. Both are read as the
//!   labelling reads records ([`crate::label::input`]): a number that is not finite or beyond
//!   its bound in a column that is read refuses the file, naming the line and the column (of
//!   `episodes.csv` the analysis reads only `lane_progress`, see [`episode_cells`]), and so
//!   do a second row of the same (controller, trial, episode), naming both lines, and a
//!   participant whose lane progress in a condition sums in magnitude beyond the bound;
//! * `likert.csv` — long format `participant,condition,order,item,value`, items `comfort`,
//!   `discomfort` (raw), `trust`, `anticipation`, and optionally `discomfort_reversed`
//!   (8 − raw, checked against the raw rating); other columns are ignored;
//! * `participants.csv` — `participant,order` with the conditions in the order driven,
//!   separated by `;`, and optionally `number`: the participant's number, which is the
//!   records' `trial` (a `bait study export` names participants by id in `likert.csv`; with
//!   `number` every file is keyed by it). Other columns (demographics) are ignored. Optional:
//!   without it (or its `number`), `likert.csv` must name participants by their trial number.
//!   A folder where none of the participants `likert.csv` and `participants.csv` name is a
//!   recorded trial is refused ([`StudyError::Unmatched`]): every participant would be
//!   counted twice, once by id and once by number, and excluded from every analysis under
//!   each.
//!
//! Lines named in errors and exclusions are the lines of the file (CRLF line ends, blank
//! lines and quoted line breaks counted; [`CsvRows`]). A CSV file without even a header line
//! holds no rows; a folder that holds no participant at all (no episode, step, rating or
//! `participants.csv` row) is refused ([`StudyError::NoParticipants`]).

use super::{LIKERT_ITEMS, LIKERT_POINTS, LIKERT_TABLE, PARTICIPANTS_TABLE, REVERSED_ITEM, REVERSE_CODED};
use crate::experiment::files;
use crate::label::input::{check_cells, read_rows, Cell, ControllerFolders, CsvRows, FirstLines};
use crate::label::{read_records, ConditionRecords, LabelError};
use crate::records::{EpisodeRecord, ReadError};
use crate::stats::MAX_ABS_VALUE;
use bait::control::ControllerKind;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Why a study folder could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The records could not be read.
    #[error(transparent)]
    Records(#[from] LabelError),
    /// A records file could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// `likert.csv` or `participants.csv` is malformed as a whole.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// `likert.csv` (or `participants.csv`) names participants by ids none of which is a
    /// recorded trial, and no `number` column of `participants.csv` maps them.
    #[error("{dir}: {message}")]
    Unmatched {
        /// The study folder.
        dir: String,
        /// The ids and trials, and what is missing to match them.
        message: String,
    },
    /// The folder holds no participant: no episode, step, rating or `participants.csv` row.
    #[error("{0}: the study holds no participants (no episode, step or rating is recorded)")]
    NoParticipants(String),
    /// Neither the study folder nor a condition folder holds `config.toml`.
    #[error(
        "{0} is missing: the pseudo-labels' human model and the episodes each participant \
         should have come from it (`bait study export` writes it; copy it back beside \
         likert.csv). `bait label` falls back to the built-in defaults and says so; the \
         study's confirmatory tests are not run on a guessed configuration"
    )]
    MissingConfig(String),
    /// A condition folder the study does not list, or more episodes than the study expects.
    #[error("{path}: {message}")]
    Inconsistent {
        /// The folder or file.
        path: String,
        /// What does not fit.
        message: String,
    },
    /// The output folder cannot be used.
    #[error("{path}: {message}")]
    Output {
        /// The folder.
        path: String,
        /// Why.
        message: String,
    },
    /// Writing an output failed.
    #[error(transparent)]
    Write(#[from] crate::records::WriteError),
    /// Drawing a figure failed.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

/// A participant left out of one analysis, and why.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct Exclusion {
    /// Participant id: the one typed on the study page (`participants.csv`'s `participant`),
    /// or the number where no id maps to it.
    pub participant: String,
    /// The participant's number (the records' trial), the key of every other table.
    pub number: String,
    /// The analysis (`lane progress`, `likert: trust`, `table I: bait-trust`, …).
    pub analysis: String,
    /// Why.
    pub reason: String,
}

/// One rating as read (the value kept as text until it is checked).
#[derive(Debug, Clone, PartialEq)]
pub struct Rating {
    /// Participant id.
    pub participant: String,
    /// Condition.
    pub condition: String,
    /// Item.
    pub item: String,
    /// The cell as written.
    pub raw: String,
    /// Line in `likert.csv`.
    pub line: u64,
}

/// An exported study.
#[derive(Debug, Clone)]
pub struct Study {
    /// Conditions, in the order used for tables and pairwise tests.
    pub conditions: Vec<String>,
    /// Every participant id seen anywhere, sorted (numerically where possible).
    pub participants: Vec<String>,
    /// Episodes each participant should have per condition.
    pub expected_episodes: usize,
    /// Per condition folder: the steps and configuration.
    pub records: Vec<ConditionRecords>,
    /// Episodes per (condition, participant), sorted by episode.
    pub episodes: BTreeMap<(String, String), Vec<EpisodeRecord>>,
    /// Every rating row.
    pub ratings: Vec<Rating>,
    /// Order of conditions per participant (from `participants.csv`).
    pub orders: BTreeMap<String, Vec<String>>,
    /// The id typed for each participant number (`participants.csv` with a `number` column).
    pub ids: BTreeMap<String, String>,
    /// Simulated participants analysed (`bot` = true in `participants.csv`; the study holds
    /// no people).
    pub bots_analysed: usize,
    /// Simulated participants left out: the study also holds people.
    pub bots_left_out: usize,
    /// Problems with the folder that exclude no one (a missing file, a missing condition).
    pub notes: Vec<String>,
}

/// The numeric cells of an `episodes.csv` row that the analysis reads: only `lane_progress`
/// (the lane-progress tests, table and figure). `min_distance`, `phi_gt_end`,
/// `phi_hat_end` and `beta` feed no computation and no output of the study, so they are not
/// checked (a damaged one refuses nothing that is analysed).
pub fn episode_cells(e: &EpisodeRecord) -> [Cell; 1] {
    [("lane_progress", Some(e.lane_progress), MAX_ABS_VALUE)]
}

/// Reads an `episodes.csv`, refusing a number that cannot be used in a column the analysis
/// reads ([`episode_cells`]) or a second row of the same (controller, trial, episode), which
/// would count the episode twice.
fn read_episodes(path: &Path) -> Result<Vec<EpisodeRecord>, LabelError> {
    let mut first_lines = FirstLines::default();
    read_rows(path, |e: &EpisodeRecord, line| {
        check_cells(episode_cells(e))?;
        let key = (e.controller.clone(), e.trial, e.episode);
        first_lines.claim(key, line, |(controller, trial, episode)| {
            format!("controller {controller}, trial {trial}, episode {episode}")
        })
    })
}

/// Refuses a participant whose lane progress in one condition, summed in magnitude over
/// its episodes, is beyond [`MAX_ABS_VALUE`]: every total the analysis forms from those
/// episodes is within it, so the totals' sums of squares stay finite (each episode within
/// the bound, 14 000 of them once made the spread of the totals inf).
fn check_lane_totals(path: &Path, rows: &[EpisodeRecord]) -> Result<(), StudyError> {
    let mut sums: BTreeMap<(&str, usize), (f64, usize)> = BTreeMap::new();
    for e in rows {
        let (sum, n) = sums.entry((&e.controller, e.trial)).or_default();
        *sum += e.lane_progress.abs();
        *n += 1;
    }
    match sums.into_iter().find(|(_, (sum, _))| *sum > MAX_ABS_VALUE) {
        Some(((condition, participant), (sum, n))) => Err(format_err(
            path,
            format!(
                "participant {participant}, `{condition}`: `lane_progress` sums to {sum:.3e} in \
                 magnitude over {n} episodes, beyond ±{MAX_ABS_VALUE:e} (larger totals \
                 overflow the sums of the statistics)"
            ),
        )),
        None => Ok(()),
    }
}

/// Sort key that puts `2` before `10` and numbers before other ids.
pub fn participant_key(id: &str) -> (u8, u64, String) {
    match id.parse::<u64>() {
        Ok(n) => (0, n, String::new()),
        Err(_) => (1, 0, id.to_string()),
    }
}

fn format_err(path: &Path, message: impl Into<String>) -> StudyError {
    StudyError::Format {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// The index of each required column of a CSV header.
fn columns(path: &Path, headers: &csv::StringRecord, names: &[&str]) -> Result<Vec<usize>, StudyError> {
    names
        .iter()
        .map(|name| {
            headers
                .iter()
                .position(|h| h.trim() == *name)
                .ok_or_else(|| format_err(path, format!("the header has no `{name}` column")))
        })
        .collect()
}

/// `likert.csv` or `participants.csv` read as [`CsvRows`] (rows of any number of cells);
/// None for a file without even a header line, which holds no rows.
fn open_csv(path: &Path) -> Result<Option<CsvRows>, StudyError> {
    let rows = CsvRows::open(path, true).map_err(malformed)?;
    Ok((!rows.headers().is_empty()).then_some(rows))
}

/// A row of `likert.csv` or `participants.csv` that cannot be read, as the file's
/// [`StudyError::Format`] (`line N: …`).
fn malformed(e: LabelError) -> StudyError {
    match e {
        LabelError::Row { path, line, message } => StudyError::Format {
            path,
            message: format!("line {line}: {message}"),
        },
        e => e.into(),
    }
}

/// Refuses a condition cell of `path` (at `at`: line, and column where known) that names no
/// controller, quoting at most 40 of its characters.
fn check_condition(path: &Path, at: &str, condition: &str) -> Result<(), StudyError> {
    if ControllerKind::from_name(condition).is_some() {
        return Ok(());
    }
    let shown: String = condition.chars().take(40).collect();
    Err(format_err(
        path,
        format!("{at}: condition `{shown}` is not a controller's name"),
    ))
}

fn read_ratings(path: &Path) -> Result<Vec<Rating>, StudyError> {
    let Some(mut reader) = open_csv(path)? else {
        return Ok(Vec::new());
    };
    let idx = columns(
        path,
        reader.headers(),
        &["participant", "condition", "item", "value"],
    )?;
    let mut out = Vec::new();
    while let Some((row, line)) = reader.next_row().map_err(malformed)? {
        // A cell that is not a rating is a typo, not missing data: refused like a damaged
        // number in the records (an empty cell is a rating not given: an exclusion).
        let item = row.get(idx[2]).unwrap_or("").trim();
        let value = row.get(idx[3]).unwrap_or("").trim();
        if (LIKERT_ITEMS.contains(&item) || item == REVERSED_ITEM) && !value.is_empty() {
            if let Err(e) = parse_rating(value) {
                return Err(format_err(
                    path,
                    format!("line {line}, column {} (`value`): {e}", idx[3] + 1),
                ));
            }
        }
        let cell = |i: usize| row.get(idx[i]).unwrap_or("").trim().to_string();
        // A condition is a controller (what the records name); any other text would only be
        // drawn into the figures (a 2 MB name took minutes to lay out).
        let condition = cell(1);
        check_condition(path, &format!("line {line}"), &condition)?;
        out.push(Rating {
            participant: cell(0),
            condition,
            item: cell(2),
            raw: cell(3),
            line,
        });
    }
    Ok(out)
}

/// What `participants.csv` says: the order of conditions per participant; when it has a
/// `number` column, as `bait study export` writes, each participant id's number (the
/// `trial` of the records; None without one); and, from its `bot` column, whether each
/// participant is simulated. Everything is keyed by number where the file gives one.
#[derive(Debug, Default)]
struct Orders {
    orders: BTreeMap<String, Vec<String>>,
    numbers: Option<BTreeMap<String, String>>,
    bots: BTreeMap<String, bool>,
}

/// A `bot` cell: `true`/`false` (as `bait study export` writes), also `1`/`0`, `yes`/`no`;
/// None when empty.
fn parse_bot(cell: &str) -> Result<Option<bool>, String> {
    match cell.to_ascii_lowercase().as_str() {
        "" => Ok(None),
        "true" | "1" | "yes" => Ok(Some(true)),
        "false" | "0" | "no" => Ok(Some(false)),
        _ => Err(format!("`{cell}` is not `true` or `false`")),
    }
}

fn read_orders(path: &Path) -> Result<Orders, StudyError> {
    let Some(mut reader) = open_csv(path)? else {
        return Ok(Orders::default());
    };
    let idx = columns(path, reader.headers(), &["participant", "order"])?;
    let number = reader.headers().iter().position(|h| h.trim() == "number");
    let bot = reader.headers().iter().position(|h| h.trim() == "bot");
    let mut out = Orders::default();
    let mut numbers = BTreeMap::new();
    // The line of each participant number met, which no other participant may take.
    let mut number_lines: BTreeMap<usize, u64> = BTreeMap::new();
    while let Some((row, line)) = reader.next_row().map_err(malformed)? {
        let mut id = row.get(idx[0]).unwrap_or("").trim().to_string();
        if let Some(i) = number {
            // The number maps the id to the records' trial: one that is not a whole number,
            // or that two participants share, would put one person's ratings on another's
            // records (or on none).
            let cell = row.get(i).unwrap_or("").trim();
            let at = format!("line {line}, column {} (`number`)", i + 1);
            let n: usize = cell.parse().map_err(|_| {
                format_err(
                    path,
                    format!("{at}: `{cell}` is not a participant number (a whole number from 0)"),
                )
            })?;
            if let Some(first) = number_lines.insert(n, line) {
                return Err(format_err(
                    path,
                    format!("{at}: participant number {n} is also the number on line {first}"),
                ));
            }
            numbers.insert(id, n.to_string());
            id = n.to_string();
        }
        let mut order = Vec::new();
        for c in row
            .get(idx[1])
            .unwrap_or("")
            .split(';')
            .map(str::trim)
            .filter(|c| !c.is_empty())
        {
            // As a rating's condition: a typo would be analysed as a condition of its own.
            check_condition(path, &format!("line {line}, column {} (`order`)", idx[1] + 1), c)?;
            order.push(c.to_string());
        }
        if let Some(i) = bot {
            match parse_bot(row.get(i).unwrap_or("").trim()) {
                Ok(Some(b)) => {
                    out.bots.insert(id.clone(), b);
                }
                Ok(None) => {}
                Err(e) => {
                    return Err(format_err(
                        path,
                        format!("line {line}, column {} (`bot`): {e}", i + 1),
                    ))
                }
            }
        }
        out.orders.insert(id, order);
    }
    out.numbers = number.map(|_| numbers);
    Ok(out)
}

/// Up to three of `ids` in participant order, and how many there are: `bot-0, bot-1,
/// bot-2, … (10 in all)`.
fn some_ids<'a>(ids: impl IntoIterator<Item = &'a String>) -> String {
    let mut ids: Vec<&String> = ids.into_iter().collect();
    ids.sort_by_key(|p| participant_key(p));
    let shown: Vec<&str> = ids.iter().take(3).map(|p| p.as_str()).collect();
    if ids.len() > shown.len() {
        format!("{}, … ({} in all)", shown.join(", "), ids.len())
    } else {
        shown.join(", ")
    }
}

/// Refuses a study whose `likert.csv` and `participants.csv` (`named`, by file) name
/// participants none of whom is a recorded trial (`recorded`), when both name someone: the
/// files are keyed by id and the records by number, and only the `number` column of
/// `participants.csv` (`has_numbers`; `orders_file`: whether the file is there) maps one to
/// the other. Matched as they are, every participant would be counted twice.
fn check_matched(
    dir: &Path,
    named: &[(&str, BTreeSet<&String>)],
    recorded: &BTreeSet<String>,
    orders_file: bool,
    has_numbers: bool,
) -> Result<(), StudyError> {
    let all: BTreeSet<&String> = named
        .iter()
        .flat_map(|(_, ids)| ids.iter().copied())
        .filter(|p| !p.is_empty())
        .collect();
    if all.is_empty() || recorded.is_empty() || all.iter().any(|p| recorded.contains(*p)) {
        return Ok(());
    }
    let files: Vec<&str> = named
        .iter()
        .filter(|(_, ids)| !ids.is_empty())
        .map(|(file, _)| *file)
        .collect();
    let missing = if !orders_file {
        "participants.csv, which maps them, is missing"
    } else if !has_numbers {
        "participants.csv has no `number` column to map them"
    } else {
        "the `number` column of participants.csv maps none of them to a recorded trial"
    };
    Err(StudyError::Unmatched {
        dir: dir.display().to_string(),
        message: format!(
            "{} {} participants {} and the records name trials {}: no participant is in \
             both, and {missing}. The `number` column of participants.csv maps each \
             participant id to the records' trial, as `bait study export` writes it; without \
             it every participant would be counted twice, once by id and once by number",
            files.join(" and "),
            if files.len() == 1 { "names" } else { "name" },
            some_ids(all),
            some_ids(recorded)
        ),
    })
}

/// Conditions in the order of the controller list when they are controller names (the
/// paper's trust, infl, adapt), then any others by name.
fn condition_order(names: BTreeSet<String>) -> Vec<String> {
    let rank = |n: &str| {
        bait::control::ControllerKind::ALL
            .iter()
            .position(|k| k.name() == n)
            .unwrap_or(usize::MAX)
    };
    let mut v: Vec<String> = names.into_iter().collect();
    v.sort_by(|a, b| (rank(a), a).cmp(&(rank(b), b)));
    v
}

/// What an analysis does with simulated participants (`bot` = true in participants.csv).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Bots {
    /// Beside people, bots are left out (the people are the study); a study of bots alone is
    /// analysed, saying so.
    #[default]
    LeftOutBesidePeople,
    /// Every participant is analysed, bots beside people (a pilot that mixes them, say);
    /// the report says how many are bots.
    Kept,
}

impl Study {
    /// Reads a study folder, leaving out bots beside people ([`Study::read_with`]).
    pub fn read(dir: &Path) -> Result<Self, StudyError> {
        Self::read_with(dir, Bots::default())
    }

    /// Reads a study folder, doing with simulated participants what `bots` says. Missing
    /// `likert.csv` or `participants.csv` are notes, not errors.
    pub fn read_with(dir: &Path, bots_rule: Bots) -> Result<Self, StudyError> {
        let mut records = read_records(dir)?;
        let mut notes = Vec::new();
        let mut episodes: BTreeMap<(String, String), Vec<EpisodeRecord>> = BTreeMap::new();
        let mut conditions = BTreeSet::new();
        let mut participants = BTreeSet::new();
        let mut expected_from_config = None;
        let mut missing_config = None;
        let mut episode_folders = ControllerFolders::new(files::EPISODES);
        // The controllers of each condition folder, to check them against participants.csv.
        let mut folder_conditions: Vec<(std::path::PathBuf, BTreeSet<String>)> = Vec::new();
        // Condition folders holding episodes.csv but no steps.csv (lane progress needs only
        // episodes.csv): read too, with a note naming the missing file.
        let mut episode_dirs: Vec<std::path::PathBuf> = records.iter().map(|r| r.dir.clone()).collect();
        if !dir.join(files::STEPS).is_file() {
            if let Ok(entries) = std::fs::read_dir(dir) {
                let mut extra: Vec<std::path::PathBuf> = entries
                    .filter_map(Result::ok)
                    .map(|e| e.path())
                    .filter(|p| p.join(files::EPISODES).is_file() && !p.join(files::STEPS).is_file())
                    .collect();
                extra.sort();
                for p in &extra {
                    notes.push(format!(
                        "{} is missing: lane progress of this folder from its episodes.csv; no \
                         pseudo-labels, Table I or trace figure for it",
                        p.join(files::STEPS).display()
                    ));
                }
                episode_dirs.extend(extra);
            }
        }
        for r in &records {
            if r.config_source != "defaults" {
                expected_from_config = Some(r.config.experiment.episodes);
            } else {
                missing_config.get_or_insert_with(|| dir.join(files::CONFIG).display().to_string());
            }
        }
        for folder in &episode_dirs {
            let path = folder.join(files::EPISODES);
            let rows: Vec<EpisodeRecord> = if path.is_file() {
                read_episodes(&path)?
            } else {
                notes.push(format!("{} is missing", path.display()));
                Vec::new()
            };
            episode_folders.claim(folder, rows.iter().map(|e| e.controller.as_str()))?;
            check_lane_totals(&path, &rows)?;
            folder_conditions.push((
                folder.clone(),
                rows.iter().map(|e| e.controller.clone()).collect(),
            ));
            for e in rows {
                conditions.insert(e.controller.clone());
                participants.insert(e.trial.to_string());
                episodes
                    .entry((e.controller.clone(), e.trial.to_string()))
                    .or_default()
                    .push(e);
            }
        }
        for r in &records {
            let steps: BTreeSet<String> = r.steps.iter().map(|s| s.controller.clone()).collect();
            if let Some((_, c)) = folder_conditions.iter_mut().find(|(d, _)| *d == r.dir) {
                c.extend(steps.iter().cloned());
            }
            for s in &r.steps {
                conditions.insert(s.controller.clone());
                participants.insert(s.trial.to_string());
            }
        }
        for v in episodes.values_mut() {
            v.sort_by_key(|e| e.episode);
        }
        let likert = dir.join(LIKERT_TABLE);
        let mut ratings = if likert.is_file() {
            read_ratings(&likert)?
        } else {
            notes.push(format!("{LIKERT_TABLE} is missing: no Likert analysis"));
            Vec::new()
        };
        if likert.is_file() && ratings.is_empty() {
            notes.push(format!("{LIKERT_TABLE} holds no ratings: no Likert analysis"));
        }
        let orders_path = dir.join(PARTICIPANTS_TABLE);
        let orders_file = orders_path.is_file();
        let Orders {
            mut orders,
            numbers,
            bots,
        } = if orders_file {
            read_orders(&orders_path)?
        } else {
            notes.push(format!(
                "{PARTICIPANTS_TABLE} is missing: the order of conditions is unknown"
            ));
            Orders::default()
        };
        // A study export names participants by id in likert.csv and by number (the records'
        // trial) in the records: key everything by the number.
        let mut ids = BTreeMap::new();
        if let Some(numbers) = &numbers {
            for r in &mut ratings {
                if let Some(n) = numbers.get(&r.participant) {
                    r.participant = n.clone();
                }
            }
            for (id, n) in numbers {
                ids.insert(n.clone(), id.clone());
            }
        }
        check_matched(
            dir,
            &[
                (LIKERT_TABLE, ratings.iter().map(|r| &r.participant).collect()),
                (PARTICIPANTS_TABLE, orders.keys().collect()),
            ],
            &participants,
            orders_file,
            numbers.is_some(),
        )?;
        // A condition folder no participant drove (by participants.csv) is another study's.
        let listed: BTreeSet<&String> = orders.values().flatten().collect();
        if !listed.is_empty() {
            for (folder, cs) in &folder_conditions {
                if let Some(c) = cs.iter().find(|c| !listed.contains(c)) {
                    return Err(StudyError::Inconsistent {
                        path: folder.display().to_string(),
                        message: format!(
                            "condition `{c}` is in no participant's order in {} (which lists {}): \
                             is this folder left over from another study? Remove it, or export \
                             the study into an empty folder",
                            orders_path.display(),
                            condition_order(listed.iter().map(|c| c.to_string()).collect())
                                .iter()
                                .map(|c| format!("`{c}`"))
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    });
                }
            }
        }
        for r in &ratings {
            participants.insert(r.participant.clone());
            conditions.insert(r.condition.clone());
        }
        for order in orders.values() {
            conditions.extend(order.iter().cloned());
        }
        // Registered (participants.csv) but without an episode, a step or a rating: someone
        // who gave their demographics and left. Not a participant of any analysis, so neither
        // counted as analysed nor as the people beside whom bots are left out.
        let registered_only: Vec<String> = orders
            .keys()
            .filter(|p| !p.is_empty() && !participants.contains(*p))
            .cloned()
            .collect();
        if !registered_only.is_empty() {
            notes.push(format!(
                "{} registered participant{} without any episode or rating, not analysed: {}",
                registered_only.len(),
                if registered_only.len() == 1 { "" } else { "s" },
                registered_only
                    .iter()
                    .map(|p| format!("`{}`", ids.get(p).unwrap_or(p)))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            orders.retain(|p, _| participants.contains(p));
        }
        participants.retain(|p| !p.is_empty());
        if participants.is_empty() {
            return Err(StudyError::NoParticipants(dir.display().to_string()));
        }
        if let Some(path) = missing_config {
            return Err(StudyError::MissingConfig(path));
        }
        // Simulated participants (`bot`) beside people: the people are the study.
        let is_bot = |p: &String| bots.get(p).copied().unwrap_or(false);
        let n_bots = participants.iter().filter(|p| is_bot(p)).count();
        let (mut bots_analysed, mut bots_left_out) = (0, 0);
        let beside_people = n_bots > 0 && n_bots < participants.len();
        if beside_people && bots_rule == Bots::Kept {
            bots_analysed = n_bots;
            notes.push(format!(
                "{n_bots} simulated participant{} (`bot` = true in participants.csv) analysed \
                 beside {} people, as asked (`--with-bots`)",
                if n_bots == 1 { "" } else { "s" },
                participants.len() - n_bots
            ));
        } else if beside_people {
            bots_left_out = n_bots;
            let left: BTreeSet<String> = participants.iter().filter(|p| is_bot(p)).cloned().collect();
            participants.retain(|p| !left.contains(p));
            episodes.retain(|(_, p), _| !left.contains(p));
            ratings.retain(|r| !left.contains(&r.participant));
            orders.retain(|p, _| !left.contains(p));
            for r in &mut records {
                r.steps.retain(|s| !left.contains(&s.trial.to_string()));
            }
            notes.push(format!(
                "{n_bots} simulated participant{} (`bot` = true in participants.csv) left out: \
                 the study also holds {} people, who alone are analysed",
                if n_bots == 1 { "" } else { "s" },
                participants.len()
            ));
        } else if n_bots > 0 {
            bots_analysed = n_bots;
            notes.push(format!(
                "every participant is simulated (`bot` = true in participants.csv): the \
                 analysis is of {n_bots} bots, not of people"
            ));
        }
        let recorded: BTreeSet<&String> = episodes.keys().map(|(c, _)| c).collect();
        for c in &conditions {
            if !recorded.contains(c) {
                notes.push(format!("condition `{c}` has no recorded episodes"));
            }
        }
        let expected_episodes =
            expected_from_config.unwrap_or_else(|| episodes.values().map(Vec::len).max().unwrap_or(0));
        // More episodes than the configuration expects: not cut to the expected count.
        if expected_from_config.is_some() {
            if let Some(((c, p), eps)) = episodes.iter().find(|(_, eps)| eps.len() > expected_episodes) {
                let folder = folder_conditions
                    .iter()
                    .find(|(_, cs)| cs.contains(c))
                    .map_or_else(|| dir.to_path_buf(), |(d, _)| d.clone());
                return Err(StudyError::Inconsistent {
                    path: folder.join(files::EPISODES).display().to_string(),
                    message: format!(
                        "participant {} has {} episodes of `{c}`, more than the {expected_episodes} \
                         of `experiment.episodes` in config.toml: is this folder left over from \
                         another study?",
                        ids.get(p)
                            .map_or_else(|| p.clone(), |id| format!("{id} (number {p})")),
                        eps.len()
                    ),
                });
            }
        }
        let mut participants: Vec<String> = participants.into_iter().collect();
        participants.sort_by_key(|p| participant_key(p));
        Ok(Self {
            conditions: condition_order(conditions),
            participants,
            expected_episodes,
            records,
            episodes,
            ratings,
            orders,
            ids,
            bots_analysed,
            bots_left_out,
            notes,
        })
    }

    /// The id of participant number `p` (the one typed), or `p` where nothing maps it.
    pub fn id(&self, p: &str) -> String {
        self.ids.get(p).cloned().unwrap_or_else(|| p.to_string())
    }

    /// The conditions with any recorded episode, in table order.
    pub fn recorded_conditions(&self) -> Vec<String> {
        let recorded: BTreeSet<&String> = self.episodes.keys().map(|(c, _)| c).collect();
        self.conditions
            .iter()
            .filter(|c| recorded.contains(c))
            .cloned()
            .collect()
    }

    /// The conditions with any rating, in table order.
    pub fn rated_conditions(&self) -> Vec<String> {
        let rated: BTreeSet<&String> = self.ratings.iter().map(|r| &r.condition).collect();
        self.conditions
            .iter()
            .filter(|c| rated.contains(c))
            .cloned()
            .collect()
    }

    /// Why participant `p` has not completed condition `c` (None when complete: every
    /// expected episode, numbered 0…n−1).
    pub fn incomplete(&self, p: &str, c: &str) -> Option<String> {
        let Some(eps) = self.episodes.get(&(c.to_string(), p.to_string())) else {
            return Some(format!("no episodes recorded for `{c}`"));
        };
        let numbered = eps.iter().enumerate().all(|(i, e)| e.episode == i);
        if eps.len() < self.expected_episodes || !numbered {
            return Some(format!(
                "finished {} of {} episodes of `{c}`",
                eps.len().min(self.expected_episodes),
                self.expected_episodes
            ));
        }
        None
    }

    /// The number of step rows of each (condition, participant number, episode), over every
    /// condition folder: what [`Study::steps_incomplete`] compares with `episodes.csv`.
    pub fn step_counts(&self) -> BTreeMap<(&str, usize, usize), usize> {
        let mut rows = BTreeMap::new();
        for s in self.records.iter().flat_map(|r| &r.steps) {
            *rows
                .entry((s.controller.as_str(), s.trial, s.episode))
                .or_default() += 1;
        }
        rows
    }

    /// Why the step rows of participant `p` under condition `c` (counted by
    /// [`Study::step_counts`]) do not cover the episodes `episodes.csv` records for them: an
    /// episode with fewer or more rows than its `steps`, or rows of an episode it does not
    /// record. None when they match (or no episode is recorded: [`Study::incomplete`] says so).
    pub fn steps_incomplete(
        &self,
        p: &str,
        c: &str,
        counts: &BTreeMap<(&str, usize, usize), usize>,
    ) -> Option<String> {
        let eps = self.episodes.get(&(c.to_string(), p.to_string()))?;
        // Participants are keyed by the records' trial number.
        let trial: usize = p.parse().ok()?;
        let rows = counts.range((c, trial, 0)..=(c, trial, usize::MAX));
        let recorded: BTreeSet<usize> = eps.iter().map(|e| e.episode).collect();
        for e in eps {
            let n = counts.get(&(c, trial, e.episode)).copied().unwrap_or(0);
            if n != e.steps {
                return Some(format!(
                    "steps.csv holds {n} of the {} steps episodes.csv records for episode {} of `{c}`",
                    e.steps, e.episode
                ));
            }
        }
        rows.map(|(&(_, _, e), _)| e)
            .find(|e| !recorded.contains(e))
            .map(|e| {
                format!("steps.csv holds steps of episode {e} of `{c}`, which episodes.csv does not record")
            })
    }

    /// The participants who completed every recorded condition, and an exclusion for each
    /// other one.
    pub fn complete_participants(&self, analysis: &str) -> (Vec<String>, Vec<Exclusion>) {
        let mut keep = Vec::new();
        let mut out = Vec::new();
        let conditions = self.recorded_conditions();
        for p in &self.participants {
            let reasons: Vec<String> = conditions.iter().filter_map(|c| self.incomplete(p, c)).collect();
            if reasons.is_empty() {
                keep.push(p.clone());
            } else {
                out.push(Exclusion {
                    participant: self.id(p),
                    number: p.clone(),
                    analysis: analysis.to_string(),
                    reason: reasons.join("; "),
                });
            }
        }
        (keep, out)
    }

    /// The checked ratings of one item: participant → condition → value (reverse-coded for
    /// discomfort), for the participants with a valid rating in every rated condition, and an
    /// exclusion for each other one.
    pub fn item_ratings(&self, item: &str) -> (BTreeMap<String, BTreeMap<String, f64>>, Vec<Exclusion>) {
        let analysis = format!("likert: {item}");
        let mut by_participant: BTreeMap<&str, BTreeMap<&str, Vec<&Rating>>> = BTreeMap::new();
        let mut reversed: BTreeMap<(&str, &str), Vec<&Rating>> = BTreeMap::new();
        for r in &self.ratings {
            if r.item == item {
                by_participant
                    .entry(&r.participant)
                    .or_default()
                    .entry(&r.condition)
                    .or_default()
                    .push(r);
            } else if item == REVERSE_CODED && r.item == REVERSED_ITEM {
                reversed
                    .entry((&r.participant, &r.condition))
                    .or_default()
                    .push(r);
            }
        }
        let mut keep = BTreeMap::new();
        let mut out = Vec::new();
        let conditions = self.rated_conditions();
        for p in &self.participants {
            let mut values = BTreeMap::new();
            let mut reasons = Vec::new();
            for c in &conditions {
                let rows = by_participant
                    .get(p.as_str())
                    .and_then(|m| m.get(c.as_str()))
                    .map_or(&[][..], |v| v.as_slice());
                match rows {
                    [] => reasons.push(format!("no `{item}` rating for `{c}`")),
                    [r] => match parse_rating(&r.raw) {
                        Err(e) => {
                            reasons.push(format!("`{item}` for `{c}` (likert.csv line {}): {e}", r.line))
                        }
                        Ok(v) => {
                            let check = reversed.get(&(p.as_str(), c.as_str()));
                            let bad_reversed = check.is_some_and(|rows| {
                                rows.iter()
                                    .any(|rr| parse_rating(&rr.raw).ok() != Some(reverse(v)))
                            });
                            if bad_reversed {
                                reasons.push(format!(
                                    "`{REVERSED_ITEM}` for `{c}` is not {} − the raw rating {v}",
                                    LIKERT_POINTS + 1
                                ));
                            } else {
                                let v = if item == REVERSE_CODED { reverse(v) } else { v };
                                values.insert(c.clone(), v);
                            }
                        }
                    },
                    many => reasons.push(format!("{} `{item}` ratings for `{c}`", many.len())),
                }
            }
            if reasons.is_empty() {
                keep.insert(p.clone(), values);
            } else if !self.ratings.is_empty() {
                out.push(Exclusion {
                    participant: self.id(p),
                    number: p.clone(),
                    analysis: analysis.clone(),
                    reason: reasons.join("; "),
                });
            }
        }
        (keep, out)
    }

    /// Ratings with an item name that is not one of the four (or the reversed discomfort).
    pub fn unknown_items(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .ratings
            .iter()
            .filter(|r| !LIKERT_ITEMS.contains(&r.item.as_str()) && r.item != REVERSED_ITEM)
            .map(|r| format!("likert.csv line {}: unknown item `{}`", r.line, r.item))
            .collect();
        v.dedup();
        v
    }
}

/// The reverse-coded value of a rating on the 7-point scale: 8 − v.
pub fn reverse(v: f64) -> f64 {
    f64::from(LIKERT_POINTS) + 1.0 - v
}

/// A rating must be an integer 1…7 (an empty cell is a rating not given).
fn parse_rating(raw: &str) -> Result<f64, String> {
    if raw.is_empty() {
        return Err("the rating is empty (not given)".into());
    }
    let scale = format!("a rating is an integer 1–{LIKERT_POINTS}");
    let v: f64 = raw
        .parse()
        .map_err(|_| format!("`{raw}` is not a number ({scale})"))?;
    if !v.is_finite() || v.fract() != 0.0 || !(1.0..=f64::from(LIKERT_POINTS)).contains(&v) {
        return Err(format!("`{raw}` is not on the scale ({scale})"));
    }
    Ok(v)
}
