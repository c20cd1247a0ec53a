//! What `bait label` refuses to read, on damaged copies of one condition of the fixture study
//! (`tests/fixtures/study/bait-trust`, recorded by `bait run`) laid out as a `bait run`
//! folder: a number that is not finite or beyond its bound, a duplicated row, a row that is
//! no CSV row of the file (a cell too many, invalid UTF-8), a `config.toml` that cannot be
//! read and two condition folders holding the same controller are errors naming the file
//! (and the line and column, or the step, or both folders);
//! empty cells that mean "unknown", numbers at their bounds and a missing `config.toml` are
//! not.

use bait_lab::label::input::MAX_ABS_SQUARED;
use bait_lab::label::{check_labels, label_folder, read_records, render_checks, LabelConfig, LabelError};
use bait_lab::stats::MAX_ABS_VALUE;
use std::path::{Path, PathBuf};

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/study")
}

/// A `bait run` folder in a fresh temporary folder: the fixture's bait-trust records and
/// its configuration. The guard removes it when dropped.
fn run_folder() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::Builder::new()
        .prefix("bait-label-inputs-")
        .tempdir()
        .unwrap();
    let run = tmp.path().join("run");
    std::fs::create_dir(&run).unwrap();
    for f in ["steps.csv", "episodes.csv"] {
        std::fs::copy(fixture().join("bait-trust").join(f), run.join(f)).unwrap();
    }
    std::fs::copy(fixture().join("config.toml"), run.join("config.toml")).unwrap();
    (tmp, run)
}

/// The lines of a CSV file.
fn lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(String::from)
        .collect()
}

fn write_lines(path: &Path, lines: &[String]) {
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

/// Sets the cell of `column` on (1-based) line `line` of a CSV file without quoted cells.
fn set_cell(path: &Path, line: usize, column: &str, value: &str) {
    let mut rows = lines(path);
    let col = rows[0].split(',').position(|h| h == column).unwrap();
    let mut cells: Vec<&str> = rows[line - 1].split(',').collect();
    cells[col] = value;
    rows[line - 1] = cells.join(",");
    write_lines(path, &rows);
}

/// The error of reading a records folder that must be refused.
fn refused(dir: &Path) -> String {
    match read_records(dir) {
        Ok(r) => panic!(
            "{} was read ({} rows, human model from {})",
            dir.display(),
            r[0].steps.len(),
            r[0].config_source
        ),
        Err(e) => e.to_string(),
    }
}

/// Labelling the folder fails on `line` of its steps.csv (`what`: the case, for the message).
fn assert_labelling_refuses_line(run: &Path, line: u64, what: &str) {
    let result = label_folder(run, &LabelConfig::default());
    assert!(
        matches!(&result, Err(LabelError::Row { line: l, .. }) if *l == line),
        "{what}: {:?}",
        result.err()
    );
}

#[test]
fn a_number_that_is_not_finite_is_refused_naming_the_file_line_and_column() {
    // Once read as they were: Table I silently dropped the step (or printed `inf`), and a
    // non-finite state only rejected its sequence.
    for (column, value) in [
        ("ade_1", "inf"),
        ("ade_h", "-inf"),
        ("phi_gt", "NaN"),
        ("z_gt_safety", "1e999"),
        ("phi_hat", "inf"),
        ("z_hat_progress", "nan"),
        ("human_v", "inf"),
        ("b_y", "NaN"),
    ] {
        let (_tmp, run) = run_folder();
        let steps = run.join("steps.csv");
        set_cell(&steps, 4, column, value);
        let msg = refused(&run);
        let want = format!("{}: line 4: column `{column}`: ", steps.display());
        assert!(
            msg.starts_with(&want) && msg.ends_with("is not a finite number"),
            "{column} = {value}: {msg}"
        );
        assert_labelling_refuses_line(&run, 4, &format!("{column} = {value}"));
    }
}

#[test]
fn a_cell_that_does_not_parse_is_refused_naming_the_file_line_and_column() {
    // The csv crate names the field by its index only ("field 11: cannot parse float from
    // empty string").
    for (column, value, why) in [
        ("human_x", "", "cannot parse float from empty string"),
        ("human_action", "x", "invalid digit found in string"),
    ] {
        let (_tmp, run) = run_folder();
        let steps = run.join("steps.csv");
        set_cell(&steps, 5, column, value);
        let want = format!("{}: line 5: column `{column}`: {why}", steps.display());
        assert_eq!(refused(&run), want);
    }
}

#[test]
fn the_line_is_the_line_of_the_file_with_crlf_line_ends_blank_lines_and_quoted_line_breaks() {
    // The csv crate's own line numbers are one short after a CRLF or a blank line.
    let (_tmp, run) = run_folder();
    let steps = run.join("steps.csv");
    set_cell(&steps, 6, "ade_1", "inf");
    let damaged = lines(&steps);
    std::fs::write(&steps, damaged.join("\r\n") + "\r\n").unwrap();
    assert!(
        refused(&run).contains(": line 6: column `ade_1`"),
        "{}",
        refused(&run)
    );
    // a blank line before the row, and a cell holding a line break (quoted)
    let mut rows = damaged.clone();
    rows.insert(2, String::new());
    let costs = rows[0].split(',').position(|h| h == "costs").unwrap();
    let mut cells: Vec<&str> = rows[3].split(',').collect();
    cells[costs] = "\"a\nb\"";
    rows[3] = cells.join(",");
    write_lines(&steps, &rows);
    // the row of line 6 is now on line 8 of the file
    assert_eq!(lines(&steps)[7], damaged[5]);
    assert!(
        refused(&run).contains(": line 8: column `ade_1`"),
        "{}",
        refused(&run)
    );
}

#[test]
fn a_row_that_is_no_csv_row_of_the_file_is_refused_naming_its_line_in_a_crlf_file() {
    // The csv crate's own errors named its line count, one short after CRLF line ends.
    let (_tmp, run) = run_folder();
    let steps = run.join("steps.csv");
    let original = lines(&steps);
    let width = original[0].split(',').count();
    let crlf = |rows: &[String]| rows.join("\r\n") + "\r\n";
    // a cell too many on line 6
    let mut rows = original.clone();
    rows[5].push_str(",1");
    std::fs::write(&steps, crlf(&rows)).unwrap();
    assert_eq!(
        refused(&run),
        format!(
            "{}: line 6: the row has {} cells, the header {width}",
            steps.display(),
            width + 1
        )
    );
    // a cell that is not UTF-8 on line 5, named by its column
    assert!(original[4].starts_with("bait-trust,"), "{}", original[4]);
    let mut text = crlf(&original).into_bytes();
    text[crlf(&original[..4]).len() + "bait-trust".len() - 1] = 0xff;
    std::fs::write(&steps, &text).unwrap();
    assert_eq!(
        refused(&run),
        format!("{}: line 5: column `controller`: invalid UTF-8", steps.display())
    );
    assert_labelling_refuses_line(&run, 5, "invalid UTF-8");
}

#[test]
fn empty_cells_that_mean_unknown_are_still_read_and_labelled() {
    let (_tmp, run) = run_folder();
    let steps = run.join("steps.csv");
    // no ground truth, no β, no planner, no prediction error on this row
    for column in [
        "phi_gt",
        "z_gt_progress",
        "z_gt_safety",
        "overlay",
        "ade_1",
        "ade_h",
        "fde_h",
        "beta",
        "costs",
        "gated_fraction",
    ] {
        set_cell(&steps, 3, column, "");
    }
    let (records, labelling) = label_folder(&run, &LabelConfig::default()).unwrap();
    assert_eq!(records[0].steps[1].phi_gt, None);
    assert_eq!(records[0].steps[1].beta, None);
    assert_eq!(labelling.labels().count(), lines(&steps).len() - 1);
    assert!(labelling.reports().all(|r| r.steps > 0), "{labelling:?}");
}

#[test]
fn a_duplicated_row_is_refused_as_a_duplicate_naming_the_step_and_both_lines() {
    // Once rejected as "follows step 2 (a step is missing)".
    let (_tmp, run) = run_folder();
    let steps = run.join("steps.csv");
    let original = lines(&steps);
    assert!(original[3].starts_with("bait-trust,0,0,2,"), "{}", original[3]);
    let mut rows = original.clone();
    rows.insert(4, original[3].clone());
    write_lines(&steps, &rows);
    let msg = refused(&run);
    assert_eq!(
        msg,
        format!(
            "{}: line 5: a duplicate row: controller bait-trust, trial 0, episode 0, step 2 is \
             already on line 4",
            steps.display()
        )
    );
    // not only next to the first: the same step again at the end of the file
    let mut rows = original.clone();
    rows.push(original[3].clone());
    write_lines(&steps, &rows);
    let msg = refused(&run);
    assert!(
        msg.contains(&format!("line {}: a duplicate row", rows.len())) && msg.ends_with("line 4"),
        "{msg}"
    );
}

#[test]
fn a_config_toml_that_cannot_be_read_is_an_error_naming_it() {
    // Once skipped: the labels silently used the default human model.
    let (tmp, run) = run_folder();
    let config = run.join("config.toml");
    std::fs::remove_file(&config).unwrap();
    std::fs::create_dir(&config).unwrap();
    let msg = refused(&run);
    assert!(
        msg.starts_with(&format!("cannot read {}: ", config.display())),
        "{msg}"
    );
    // also when the records root has a readable one to fall back on
    let root = tmp.path();
    std::fs::copy(fixture().join("config.toml"), root.join("config.toml")).unwrap();
    let msg = refused(root);
    assert!(
        msg.starts_with(&format!("cannot read {}: ", config.display())),
        "{msg}"
    );
    // a dangling link is no missing file either
    #[cfg(unix)]
    {
        std::fs::remove_dir(&config).unwrap();
        std::os::unix::fs::symlink(run.join("gone.toml"), &config).unwrap();
        let msg = refused(&run);
        assert!(
            msg.starts_with(&format!("cannot read {}: ", config.display())),
            "{msg}"
        );
    }
}

#[test]
fn a_missing_config_toml_still_falls_back_to_the_root_then_the_defaults() {
    let (tmp, run) = run_folder();
    std::fs::remove_file(run.join("config.toml")).unwrap();
    assert_eq!(read_records(&run).unwrap()[0].config_source, "defaults");
    // a folder of condition folders: the root's configuration
    let root = tmp.path();
    let root_config = root.join("config.toml");
    std::fs::copy(fixture().join("config.toml"), &root_config).unwrap();
    let records = read_records(root).unwrap();
    assert_eq!(records[0].dir, run);
    assert_eq!(records[0].config_source, root_config.display().to_string());
}

#[test]
fn a_number_beyond_its_bound_is_refused_naming_the_file_line_column_value_and_bound() {
    // Once read as they were: 1e308 overflowed Table I's means to inf, and a φ̂ of 1e150 (its
    // square 1e300) the standard deviation of φ MSE.
    for (column, value, bound) in [
        ("ade_1", "1e308", "1e150"),
        ("fde_h", "-2.5e151", "1e150"),
        ("robot_x", "1e200", "1e150"),
        ("b_y", "1.5e151", "1e150"),
        ("phi_hat", "1e150", "1e75"),
        ("z_gt_safety", "-3e75", "1e75"),
        ("z_hat_progress", "2e75", "1e75"),
    ] {
        let (_tmp, run) = run_folder();
        let steps = run.join("steps.csv");
        set_cell(&steps, 4, column, value);
        assert_eq!(
            refused(&run),
            format!(
                "{}: line 4: column `{column}`: {value} is beyond ±{bound} (larger values \
                 overflow the sums of the statistics)",
                steps.display()
            )
        );
        assert_labelling_refuses_line(&run, 4, &format!("{column} = {value}"));
    }
}

#[test]
fn numbers_at_their_bounds_are_read_and_labelled_and_table_i_stays_finite() {
    let (_tmp, run) = run_folder();
    let steps = run.join("steps.csv");
    let rows = lines(&steps).len();
    // every other row at the bounds, so the standard deviations see them too
    for line in (2..=rows).step_by(2) {
        set_cell(&steps, line, "ade_1", &format!("{MAX_ABS_VALUE:e}"));
        set_cell(&steps, line, "fde_h", &format!("{:e}", -MAX_ABS_VALUE));
        set_cell(&steps, line, "phi_hat", &format!("{:e}", -MAX_ABS_SQUARED));
        set_cell(&steps, line, "z_gt_progress", &format!("{MAX_ABS_SQUARED:e}"));
    }
    // States at the bound: one is labelled (trial 0); the other (trial 1) drives ẑ to 1e153,
    // whose square Table I could not hold, and is rejected (once labelled so: z MSE inf).
    set_cell(&steps, 4, "human_x", &format!("{MAX_ABS_VALUE:e}"));
    set_cell(&steps, 11, "human_v", &format!("{MAX_ABS_VALUE:e}"));
    let (records, labelling) = label_folder(&run, &LabelConfig::default()).unwrap();
    assert_eq!(records[0].steps.len(), rows - 1);
    for l in labelling.labels() {
        let label = [l.phi_label, l.z_progress_label, l.z_safety_label];
        assert!(label.iter().all(|v| v.abs() <= MAX_ABS_SQUARED), "{l:?}");
    }
    for r in labelling.reports() {
        if r.trial == 1 {
            assert!(r.steps == 0 && r.status.contains("beyond ±1e75"), "{}", r.status);
        } else {
            assert!(r.steps > 0, "{r:?}");
        }
    }
    let checks = check_labels(&records, &labelling);
    for c in &checks {
        let tables = [
            Some(&c.table1_labels),
            c.table1_truth.as_ref(),
            c.labels_vs_truth.as_ref(),
        ];
        for (metric, m) in tables.into_iter().flatten().flatten() {
            assert!(m.mean.is_finite() && m.std.is_finite(), "{metric}: {m:?}");
        }
    }
    let text = render_checks(&checks);
    let words = text.split(|c: char| !c.is_alphanumeric());
    assert!(!words.into_iter().any(|w| w == "inf" || w == "NaN"), "{text}");
}

#[test]
fn two_condition_folders_holding_the_same_controller_are_refused_naming_both() {
    // Once read together: labels are matched by (controller, trial, episode, step) across
    // the folders, so the two folders' labels and Table I rows mixed silently.
    let (tmp, run) = run_folder();
    let root = tmp.path();
    let again = root.join("run-again");
    std::fs::create_dir(&again).unwrap();
    let original = lines(&run.join("steps.csv"));
    // only trial 5 in the second folder: no step is in both, the controller is
    let trial_5: Vec<String> = original
        .iter()
        .enumerate()
        .filter(|(i, l)| *i == 0 || l.starts_with("bait-trust,5,"))
        .map(|(_, l)| l.clone())
        .collect();
    assert!(trial_5.len() > 1);
    write_lines(&again.join("steps.csv"), &trial_5);
    let want = format!(
        "{} and {} both hold rows of controller `bait-trust` in their steps.csv: rows are \
         matched by controller, trial, episode and step, so a controller's rows must be in \
         one condition folder",
        run.display(),
        again.display()
    );
    assert_eq!(refused(root), want);
    assert!(matches!(
        label_folder(root, &LabelConfig::default()),
        Err(LabelError::SplitController { .. })
    ));
    // another controller in the second folder is another condition
    let renamed: Vec<String> = trial_5
        .iter()
        .map(|l| l.replacen("bait-trust,", "bait-infl,", 1))
        .collect();
    write_lines(&again.join("steps.csv"), &renamed);
    let records = read_records(root).unwrap();
    assert_eq!(records.len(), 2);
    // and a folder whose rows hold both controllers is refused again
    let mut both = renamed.clone();
    both.push(original[1].clone());
    write_lines(&again.join("steps.csv"), &both);
    assert_eq!(refused(root), want);
}
