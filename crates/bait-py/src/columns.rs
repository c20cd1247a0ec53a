//! Records as columns: a list of records (`StepRecord`, `EpisodeRecord`, …) turned into
//! (field name, values) pairs in the struct's field order, the shape of a pandas DataFrame
//! constructor's dict.

use bait_lab::records::field_names;
use serde::{Deserialize, Serialize};

/// One column's values, as JSON values (numbers, strings, booleans, null for `None`, which
/// the Python layer gives as NaN).
pub type Column = Vec<serde_json::Value>;

/// The records as columns in field order (the CSV header's), each of its records' values;
/// a column for every field also when there are no records, so that a DataFrame made of no
/// records still has its columns.
pub fn to_columns<'de, T: Serialize + Deserialize<'de>>(records: &[T]) -> Vec<(String, Column)> {
    let mut columns: Vec<(String, Column)> = field_names::<T>()
        .iter()
        .map(|&n| (n.to_string(), Vec::with_capacity(records.len())))
        .collect();
    for r in records {
        let serde_json::Value::Object(mut map) = serde_json::to_value(r).unwrap_or_default() else {
            continue;
        };
        for (name, column) in &mut columns {
            column.push(map.remove(name.as_str()).unwrap_or(serde_json::Value::Null));
        }
    }
    columns
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize, Deserialize)]
    struct Row {
        b: u32,
        a: Option<f64>,
        name: String,
    }

    #[test]
    fn columns_keep_the_field_order_and_nulls() {
        let rows = [
            Row {
                b: 1,
                a: Some(0.5),
                name: "x".into(),
            },
            Row {
                b: 2,
                a: None,
                name: "y".into(),
            },
        ];
        let cols = to_columns(&rows);
        let names: Vec<&str> = cols.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["b", "a", "name"]);
        assert_eq!(cols[1].1, [serde_json::json!(0.5), serde_json::Value::Null]);
        assert_eq!(cols[2].1, [serde_json::json!("x"), serde_json::json!("y")]);
        // No records: every column, each empty.
        let empty = to_columns::<Row>(&[]);
        let names: Vec<&str> = empty.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["b", "a", "name"]);
        assert!(empty.iter().all(|(_, c)| c.is_empty()));
    }
}
