//! Long-format repeated-measures data: one value per (subject, condition).
//!
//! [`LongTable`] is the input of every table-level test. It is built from a long-format CSV
//! ([`LongTable::from_csv_reader`]) or from a wide matrix ([`LongTable::from_matrix`]); both
//! enforce a complete within-subject design with finite values. The fields are public for
//! convenience, so every test re-checks the invariants with [`LongTable::validate`] before
//! indexing — a hand-built, inconsistent table yields an error, never a panic.

use super::common::usable;
use super::StatsError;
use crate::records::{csv_row_fault, RecordLines};
use serde::Serialize;
use std::collections::HashMap;
use std::io::Read;

/// A complete within-subject design: `values[s][c]` is subject `s` under condition `c`.
///
/// Subjects and conditions keep their order of first appearance in the input; that order
/// decides the orientation of pairwise comparisons (`a` before `b`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LongTable {
    /// Subject (block) identifiers, unique.
    pub subjects: Vec<String>,
    /// Condition (treatment) names, unique.
    pub conditions: Vec<String>,
    /// `values[subject][condition]`, all finite.
    pub values: Vec<Vec<f64>>,
}

/// Required CSV columns, in the order of the fields of a parsed row.
const COLUMNS: [&str; 3] = ["subject", "condition", "value"];

impl LongTable {
    /// Builds a table from a wide matrix (`values[subject][condition]`).
    ///
    /// # Errors
    /// [`StatsError::Shape`] if the matrix does not have `subjects.len()` rows of
    /// `conditions.len()` values, [`StatsError::DuplicateName`] for a repeated name,
    /// [`StatsError::NonFinite`] for NaN/∞, and [`StatsError::TooFewSubjects`] /
    /// [`StatsError::TooFewConditions`] if either list is empty.
    pub fn from_matrix(
        subjects: Vec<String>,
        conditions: Vec<String>,
        values: Vec<Vec<f64>>,
    ) -> Result<Self, StatsError> {
        let table = LongTable {
            subjects,
            conditions,
            values,
        };
        table.validate()?;
        Ok(table)
    }

    /// Reads a long-format CSV with a header naming the columns `subject`, `condition` and
    /// `value` (any order; names are matched exactly after trimming whitespace).
    ///
    /// Other columns are **ignored**, so per-trial metadata (seed, episode, …) may stay in
    /// the file. Cells are trimmed; `value` must parse as a finite `f64`. Subjects and
    /// conditions keep their order of first appearance.
    ///
    /// # Errors
    /// [`StatsError::Csv`] for malformed CSV, [`StatsError::MissingColumn`] /
    /// [`StatsError::DuplicateColumn`] for a bad header, [`StatsError::InvalidNumber`] or
    /// [`StatsError::NonFinite`] for a bad value, [`StatsError::DuplicateObservation`] /
    /// [`StatsError::MissingObservation`] for an incomplete design (naming the subject and
    /// condition), and [`StatsError::NoDataRows`] for a file without data rows. A bad value
    /// names its line and column.
    pub fn from_csv_reader<R: Read>(mut reader: R) -> Result<Self, StatsError> {
        // Read whole, so that a row's line is counted from its offset (the csv crate's own
        // count is wrong after CRLF line ends: `RecordLines`).
        let mut text = Vec::new();
        reader
            .read_to_end(&mut text)
            .map_err(|e| StatsError::Csv(csv::Error::from(e)))?;
        let mut lines = RecordLines::new(&text);
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_slice());
        let header = rdr.headers()?.clone();
        // The reader skips empty lines: an empty header is an empty file.
        if header.is_empty() {
            return Err(StatsError::NoDataRows { header: false });
        }
        let mut idx = [0usize; 3];
        for (slot, name) in idx.iter_mut().zip(COLUMNS) {
            let mut hits = header.iter().enumerate().filter(|(_, h)| *h == name);
            *slot = hits.next().ok_or(StatsError::MissingColumn(name))?.0;
            if hits.next().is_some() {
                return Err(StatsError::DuplicateColumn(name));
            }
        }

        let mut subjects = Vec::new();
        let mut conditions = Vec::new();
        let mut subject_ix = HashMap::new();
        let mut condition_ix = HashMap::new();
        let mut cells: HashMap<(usize, usize), f64> = HashMap::new();
        for record in rdr.records() {
            // A row the csv crate refuses, at its line of the file (the crate's own count is
            // the one `RecordLines` corrects).
            let record = record.map_err(|e| match (e.position(), csv_row_fault(e.kind(), &header)) {
                (Some(pos), Some(message)) => StatsError::BadRow {
                    line: lines.of(&text, pos),
                    message,
                },
                _ => StatsError::Csv(e),
            })?;
            let field = |i: usize| record.get(i).unwrap_or("");
            let (subject, condition, raw) = (field(idx[0]), field(idx[1]), field(idx[2]));
            let line = record.position().map_or(0, |p| lines.of(&text, p));
            let column = idx[2] + 1;
            let value: f64 = raw.parse().map_err(|_| StatsError::InvalidNumber {
                line,
                column,
                subject: subject.to_owned(),
                condition: condition.to_owned(),
                raw: raw.to_owned(),
            })?;
            if !usable(value) {
                return Err(StatsError::NonFinite {
                    at: format!("line {line}, column {column} ({})", cell_name(subject, condition)),
                    value,
                });
            }
            let s = intern(subject, &mut subjects, &mut subject_ix);
            let c = intern(condition, &mut conditions, &mut condition_ix);
            if cells.insert((s, c), value).is_some() {
                return Err(StatsError::DuplicateObservation {
                    subject: subject.to_owned(),
                    condition: condition.to_owned(),
                });
            }
        }

        if cells.is_empty() {
            return Err(StatsError::NoDataRows { header: true });
        }
        let mut values = Vec::with_capacity(subjects.len());
        for (s, subject) in subjects.iter().enumerate() {
            let row = conditions
                .iter()
                .enumerate()
                .map(|(c, condition)| {
                    cells
                        .get(&(s, c))
                        .copied()
                        .ok_or_else(|| StatsError::MissingObservation {
                            subject: subject.clone(),
                            condition: condition.clone(),
                        })
                })
                .collect::<Result<Vec<f64>, _>>()?;
            values.push(row);
        }
        Self::from_matrix(subjects, conditions, values)
    }

    /// Number of subjects.
    pub fn n_subjects(&self) -> usize {
        self.subjects.len()
    }

    /// Number of conditions.
    pub fn n_conditions(&self) -> usize {
        self.conditions.len()
    }

    /// Checks the invariants: at least one subject and condition, unique names, a
    /// rectangular matrix matching the name lists, and finite values.
    ///
    /// # Errors
    /// As for [`LongTable::from_matrix`].
    pub fn validate(&self) -> Result<(), StatsError> {
        if self.subjects.is_empty() {
            return Err(StatsError::TooFewSubjects { needed: 1, found: 0 });
        }
        if self.conditions.is_empty() {
            return Err(StatsError::TooFewConditions { needed: 1, found: 0 });
        }
        if self.conditions.len() > super::MAX_CONDITIONS {
            return Err(StatsError::TooManyConditions {
                max: super::MAX_CONDITIONS,
                found: self.conditions.len(),
            });
        }
        unique_names("subject", &self.subjects)?;
        unique_names("condition", &self.conditions)?;
        if self.values.len() != self.subjects.len() {
            return Err(StatsError::Shape(format!(
                "{} subjects but {} rows of values",
                self.subjects.len(),
                self.values.len()
            )));
        }
        for (subject, row) in self.subjects.iter().zip(&self.values) {
            if row.len() != self.conditions.len() {
                return Err(StatsError::Shape(format!(
                    "subject `{subject}` has {} values for {} conditions",
                    row.len(),
                    self.conditions.len()
                )));
            }
            for (condition, &value) in self.conditions.iter().zip(row) {
                if !usable(value) {
                    return Err(StatsError::NonFinite {
                        at: cell_name(subject, condition),
                        value,
                    });
                }
            }
        }
        Ok(())
    }

    /// Validates the table and checks that it has at least `min_subjects` subjects and
    /// `min_conditions` conditions — the common precondition of every test.
    pub(crate) fn require(&self, min_subjects: usize, min_conditions: usize) -> Result<(), StatsError> {
        self.validate()?;
        if self.n_subjects() < min_subjects {
            return Err(StatsError::TooFewSubjects {
                needed: min_subjects,
                found: self.n_subjects(),
            });
        }
        if self.n_conditions() < min_conditions {
            return Err(StatsError::TooFewConditions {
                needed: min_conditions,
                found: self.n_conditions(),
            });
        }
        Ok(())
    }

    /// The values of condition `c` across subjects. `c` must be in range (callers iterate
    /// over `0..n_conditions()` of a validated table).
    pub(crate) fn column(&self, c: usize) -> Vec<f64> {
        self.values.iter().map(|row| row[c]).collect()
    }
}

/// Human-readable location of a cell, for error messages.
fn cell_name(subject: &str, condition: &str) -> String {
    format!("subject `{subject}`, condition `{condition}`")
}

/// Index of `name` in `names`, appending it on first appearance.
fn intern(name: &str, names: &mut Vec<String>, index: &mut HashMap<String, usize>) -> usize {
    if let Some(&i) = index.get(name) {
        return i;
    }
    names.push(name.to_owned());
    index.insert(name.to_owned(), names.len() - 1);
    names.len() - 1
}

fn unique_names(kind: &'static str, names: &[String]) -> Result<(), StatsError> {
    let mut seen = std::collections::HashSet::new();
    match names.iter().find(|n| !seen.insert(n.as_str())) {
        Some(name) => Err(StatsError::DuplicateName {
            kind,
            name: name.clone(),
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<LongTable, StatsError> {
        LongTable::from_csv_reader(text.as_bytes())
    }

    #[test]
    fn at_most_max_conditions_are_held() {
        let table = |k: usize| {
            LongTable::from_matrix(
                vec!["s".into()],
                (0..k).map(|c| format!("c{c}")).collect(),
                vec![vec![1.0; k]],
            )
        };
        assert!(table(super::super::MAX_CONDITIONS).is_ok());
        let e = table(super::super::MAX_CONDITIONS + 1).unwrap_err();
        assert!(
            matches!(
                e,
                StatsError::TooManyConditions {
                    max: 1000,
                    found: 1001
                }
            ),
            "{e:?}"
        );
    }

    #[test]
    fn reads_any_column_order_and_ignores_extra_columns() {
        let t = parse(
            "value, seed ,condition,subject\n\
             1.5,9,B,s2\n 2,9,A,s2\n3e0,1,A,s1\n-4,1,B,s1\n",
        )
        .unwrap();
        assert_eq!(t.subjects, ["s2", "s1"]);
        assert_eq!(t.conditions, ["B", "A"]);
        assert_eq!(t.values, vec![vec![1.5, 2.0], vec![-4.0, 3.0]]);
    }

    #[test]
    fn accepts_a_byte_order_mark_and_crlf() {
        let t = parse("\u{feff}subject,condition,value\r\ns1,A,1\r\ns1,B,2\r\n").unwrap();
        assert_eq!((t.subjects.len(), t.conditions.len()), (1, 2));
    }

    #[test]
    fn header_errors() {
        assert!(matches!(
            parse("subject,value\ns,1\n"),
            Err(StatsError::MissingColumn("condition"))
        ));
        assert!(matches!(
            parse("subject,condition,value,value\ns,a,1,2\n"),
            Err(StatsError::DuplicateColumn("value"))
        ));
        let e = parse("subject,condition,value\n").unwrap_err();
        assert!(matches!(e, StatsError::NoDataRows { header: true }), "{e:?}");
        assert!(e.to_string().contains("no data rows"), "{e}");
        assert!(!e.to_string().contains("subjects"), "{e}");
        for empty in ["", "\n\n"] {
            let e = parse(empty).unwrap_err();
            assert!(matches!(e, StatsError::NoDataRows { header: false }), "{e:?}");
            assert!(e.to_string().contains("no data rows"), "{e}");
        }
    }

    #[test]
    fn value_errors_name_the_cell() {
        let e = parse("subject,condition,value\ns1,A,1\ns1,B,abc\n").unwrap_err();
        assert!(
            matches!(&e, StatsError::InvalidNumber { line: 3, subject, condition, .. }
            if subject == "s1" && condition == "B")
        );
        assert!(e.to_string().starts_with("line 3, column 3: "), "{e}");
        // The line and column of the cell, in any column order.
        let e = parse("subject,condition,value\ns1,A,1\ns1,B,NaN\n").unwrap_err();
        assert!(matches!(e, StatsError::NonFinite { .. }));
        assert_eq!(
            e.to_string(),
            "line 3, column 3 (subject `s1`, condition `B`): value NaN is not a finite number"
        );
        // A row the csv crate refuses, at its line, whatever the line ends.
        for text in [
            "subject,condition,value\r\ns1,A,1\r\n\r\ns1,B,2,9\r\n",
            "subject,condition,value\rs1,A,1\r\rs1,B,2,9\r",
        ] {
            let e = parse(text).unwrap_err();
            assert!(matches!(e, StatsError::BadRow { line: 4, .. }), "{text:?}: {e:?}");
            assert_eq!(e.to_string(), "line 4: the row has 4 cells, the header 3");
        }
        let e = LongTable::from_csv_reader(&b"subject,condition,value\r\ns1,A,1\r\ns\xff,B,2\r\n"[..])
            .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("line 3: column `subject`: invalid UTF-8"),
            "{e}"
        );
        // A CR inside a quoted cell of a CRLF file is no line end.
        let e = parse("subject,condition,value\r\n\"s\r1\",A,1\r\ns1,B,x\r\n").unwrap_err();
        assert!(e.to_string().starts_with("line 3, column 3: "), "{e}");
        // Whatever the line ends and blank lines: CRLF, CR alone (old Mac files), LF.
        for text in [
            "subject,condition,value\r\ns1,A,1\r\n\r\ns1,B,2\r\ns2,A,NaN\r\n",
            "subject,condition,value\rs1,A,1\r\rs1,B,2\rs2,A,NaN\r",
            "subject,condition,value\ns1,A,1\n\ns1,B,2\ns2,A,NaN\n",
        ] {
            let e = parse(text).unwrap_err();
            assert!(e.to_string().starts_with("line 5, column 3 "), "{text:?}: {e}");
        }
        let e = parse("value,subject,condition\n-inf,s1,A\n").unwrap_err();
        assert!(matches!(e, StatsError::NonFinite { .. }));
        assert!(
            e.to_string()
                .starts_with("line 2, column 1 (subject `s1`, condition `A`): value -inf "),
            "{e}"
        );
        // Finite, but its square overflows: once a NaN F and a panic inside statrs.
        let e = parse("subject,condition,value\ns1,A,1e155\n").unwrap_err();
        assert!(matches!(e, StatsError::NonFinite { .. }));
        assert!(e.to_string().contains("value 1e155 is beyond ±1e150"), "{e}");
        let big = super::super::MAX_ABS_VALUE;
        let ok = parse(&format!(
            "subject,condition,value\ns1,A,{big:e}\ns1,B,{:e}\n",
            -big
        ));
        assert!(ok.is_ok());
        let e = parse("subject,condition,value\ns1,A,\n").unwrap_err();
        assert!(matches!(e, StatsError::InvalidNumber { .. }));
        let e = parse("subject,condition,value\ns1,A,1,7\n").unwrap_err();
        assert!(matches!(e, StatsError::BadRow { line: 2, .. }), "{e:?}");
    }

    #[test]
    fn design_must_be_complete() {
        let e = parse("subject,condition,value\ns1,A,1\ns1,B,2\ns2,A,3\n").unwrap_err();
        assert!(matches!(&e, StatsError::MissingObservation { subject, condition }
            if subject == "s2" && condition == "B"));
        let e = parse("subject,condition,value\ns1,A,1\ns1,A,2\n").unwrap_err();
        assert!(
            matches!(&e, StatsError::DuplicateObservation { subject, condition }
            if subject == "s1" && condition == "A")
        );
    }

    #[test]
    fn from_matrix_checks_shape_names_and_values() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let ok = LongTable::from_matrix(s(&["a", "b"]), s(&["x"]), vec![vec![1.0], vec![2.0]]);
        assert_eq!(ok.unwrap().n_subjects(), 2);
        let e = LongTable::from_matrix(s(&["a", "b"]), s(&["x"]), vec![vec![1.0]]).unwrap_err();
        assert!(matches!(e, StatsError::Shape(_)));
        let e = LongTable::from_matrix(s(&["a"]), s(&["x", "y"]), vec![vec![1.0]]).unwrap_err();
        assert!(matches!(e, StatsError::Shape(_)));
        let e = LongTable::from_matrix(s(&["a", "a"]), s(&["x"]), vec![vec![1.0], vec![2.0]]);
        assert!(matches!(
            e,
            Err(StatsError::DuplicateName { kind: "subject", .. })
        ));
        let e = LongTable::from_matrix(s(&["a"]), s(&["x"]), vec![vec![f64::NAN]]);
        assert!(matches!(e, Err(StatsError::NonFinite { .. })));
        let e = LongTable::from_matrix(vec![], s(&["x"]), vec![]);
        assert!(matches!(e, Err(StatsError::TooFewSubjects { .. })));
        let e = LongTable::from_matrix(s(&["a"]), vec![], vec![vec![]]);
        assert!(matches!(e, Err(StatsError::TooFewConditions { .. })));
    }
}
