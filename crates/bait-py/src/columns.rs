//! Records as columns: a list of records (`StepRecord`, `EpisodeRecord`, …) turned into
//! (field name, values) pairs in the struct's field order, the shape of a pandas DataFrame
//! constructor's dict.

use serde::Serialize;

/// One column's values, as JSON values (numbers, strings, booleans, null for `None`).
pub type Column = Vec<serde_json::Value>;

/// The field names of a record type in declaration order (the CSV header serde writes).
fn field_order<T: Serialize>(record: &T) -> Vec<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    if w.serialize(record).is_err() {
        return Vec::new();
    }
    let bytes = w.into_inner().unwrap_or_default();
    let mut reader = csv::Reader::from_reader(bytes.as_slice());
    reader
        .headers()
        .map(|h| h.iter().map(str::to_string).collect())
        .unwrap_or_default()
}

/// The records as columns in field order (empty for no records).
pub fn to_columns<T: Serialize>(records: &[T]) -> Vec<(String, Column)> {
    let Some(first) = records.first() else {
        return Vec::new();
    };
    let names = field_order(first);
    let mut columns: Vec<(String, Column)> = names
        .into_iter()
        .map(|n| (n, Vec::with_capacity(records.len())))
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

    #[derive(Serialize)]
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
        assert!(to_columns::<Row>(&[]).is_empty());
    }
}
