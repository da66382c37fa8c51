//! Rendering artifacts for humans (`pbfsim show`) and scripts (`--json`).

use arrow_array::{Array, RecordBatch, cast::AsArray, types};
use arrow_schema::DataType;
use serde_json::{Map, Value};

/// One cell as JSON. Floats keep full precision (shortest round-trip form);
/// non-finite floats become `null`.
pub fn cell(col: &dyn Array, row: usize) -> Value {
    if col.is_null(row) {
        return Value::Null;
    }
    match col.data_type() {
        DataType::UInt32 => Value::from(col.as_primitive::<types::UInt32Type>().value(row)),
        DataType::UInt64 => Value::from(col.as_primitive::<types::UInt64Type>().value(row)),
        DataType::Int32 => Value::from(col.as_primitive::<types::Int32Type>().value(row)),
        DataType::Int64 => Value::from(col.as_primitive::<types::Int64Type>().value(row)),
        DataType::Float64 => {
            serde_json::Number::from_f64(col.as_primitive::<types::Float64Type>().value(row)).map_or(Value::Null, Value::Number)
        }
        DataType::Boolean => Value::Bool(col.as_boolean().value(row)),
        DataType::Utf8 => Value::String(col.as_string::<i32>().value(row).to_string()),
        other => Value::String(format!("<{other}>")),
    }
}

/// Row `row` as a JSON object keyed by column name.
pub fn row_json(batch: &RecordBatch, row: usize) -> Map<String, Value> {
    let schema = batch.schema();
    schema
        .fields()
        .iter()
        .zip(batch.columns())
        .map(|(f, c)| (f.name().clone(), cell(c.as_ref(), row)))
        .collect()
}

/// Schema, row count and the first `rows` rows as an aligned text table.
pub fn render(batch: &RecordBatch, rows: usize) -> String {
    let schema = batch.schema();
    let mut out = String::new();
    out.push_str("schema:\n");
    for f in schema.fields() {
        out.push_str(&format!("  {:<28} {}\n", f.name(), f.data_type()));
    }
    out.push_str(&format!("rows: {}\n", batch.num_rows()));
    let n = rows.min(batch.num_rows());
    if n == 0 {
        return out;
    }
    let header: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
    let body: Vec<Vec<String>> = (0..n)
        .map(|r| {
            batch
                .columns()
                .iter()
                .map(|c| match cell(c.as_ref(), r) {
                    Value::Number(x) if x.is_f64() => format!("{:.6e}", x.as_f64().unwrap_or(f64::NAN)),
                    Value::String(s) => s,
                    v => v.to_string(),
                })
                .collect()
        })
        .collect();
    let widths: Vec<usize> = (0..header.len())
        .map(|j| body.iter().map(|r| r[j].len()).chain([header[j].len()]).max().unwrap_or(0))
        .collect();
    let line = |cells: &[String]| {
        cells.iter().zip(&widths).map(|(c, w)| format!("{c:>w$}")).collect::<Vec<_>>().join("  ") + "\n"
    };
    out.push_str(&line(&header));
    for r in &body {
        out.push_str(&line(r));
    }
    if n < batch.num_rows() {
        out.push_str(&format!("... {} more rows\n", batch.num_rows() - n));
    }
    out
}

/// Builds a batch for `slot` from named columns given in the slot's order.
pub fn build(slot: &crate::pipeline::Slot, columns: Vec<Column>) -> Result<RecordBatch, crate::pipeline::StoreError> {
    use std::sync::Arc;
    let schema = (slot.schema)();
    let arrays: Vec<arrow_array::ArrayRef> = columns
        .into_iter()
        .map(|c| -> arrow_array::ArrayRef {
            match c {
                Column::F64(v) => Arc::new(arrow_array::Float64Array::from(v)),
                Column::U32(v) => Arc::new(arrow_array::UInt32Array::from(v)),
                Column::U64(v) => Arc::new(arrow_array::UInt64Array::from(v)),
                Column::Bool(v) => Arc::new(arrow_array::BooleanArray::from(v)),
                Column::Str(v) => Arc::new(arrow_array::StringArray::from(v)),
            }
        })
        .collect();
    RecordBatch::try_new(schema, arrays).map_err(|e| crate::pipeline::StoreError::Schema {
        slot: slot.name.to_string(),
        message: e.to_string(),
    })
}

/// A column's values, for [`build`].
pub enum Column {
    F64(Vec<f64>),
    U32(Vec<u32>),
    U64(Vec<u64>),
    Bool(Vec<bool>),
    Str(Vec<String>),
}

impl Column {
    /// A `Float64` column of one field of each row.
    pub fn of_f64<T>(rows: &[T], field: impl Fn(&T) -> f64) -> Self {
        Column::F64(rows.iter().map(field).collect())
    }

    /// A `UInt32` column of one field of each row.
    pub fn of_u32<T>(rows: &[T], field: impl Fn(&T) -> u32) -> Self {
        Column::U32(rows.iter().map(field).collect())
    }
}

fn column<'a>(batch: &'a RecordBatch, slot: &str, name: &str) -> Result<&'a arrow_array::ArrayRef, crate::pipeline::StoreError> {
    batch.column_by_name(name).ok_or_else(|| crate::pipeline::StoreError::Schema {
        slot: slot.to_string(),
        message: format!("no column `{name}`"),
    })
}

/// A `Float64` column by name.
pub fn f64s<'a>(batch: &'a RecordBatch, slot: &str, name: &str) -> Result<&'a [f64], crate::pipeline::StoreError> {
    column(batch, slot, name)?
        .as_primitive_opt::<types::Float64Type>()
        .map(|a| a.values().as_ref())
        .ok_or_else(|| crate::pipeline::StoreError::Schema { slot: slot.into(), message: format!("`{name}` is not Float64") })
}

/// A `UInt32` column by name.
pub fn u32s<'a>(batch: &'a RecordBatch, slot: &str, name: &str) -> Result<&'a [u32], crate::pipeline::StoreError> {
    column(batch, slot, name)?
        .as_primitive_opt::<types::UInt32Type>()
        .map(|a| a.values().as_ref())
        .ok_or_else(|| crate::pipeline::StoreError::Schema { slot: slot.into(), message: format!("`{name}` is not UInt32") })
}

/// Builds a batch for `slot` from rows of any serialisable struct whose field
/// names are the slot's column names (extra fields are ignored). For small
/// tables; large ones build their columns directly. A `NaN` float (which
/// serialises as `null`) is kept as `NaN`.
pub fn from_rows<T: serde::Serialize>(slot: &crate::pipeline::Slot, rows: &[T]) -> Result<RecordBatch, crate::pipeline::StoreError> {
    let err = |message: String| crate::pipeline::StoreError::Schema { slot: slot.name.to_string(), message };
    let values: Vec<Value> = rows.iter().map(serde_json::to_value).collect::<Result<_, _>>().map_err(|e| err(e.to_string()))?;
    let schema = (slot.schema)();
    let mut columns = Vec::with_capacity(schema.fields().len());
    for f in schema.fields() {
        let name = f.name();
        let cell = |v: &Value| v.get(name).cloned().ok_or_else(|| err(format!("row lacks field `{name}`")));
        let bad = |v: &Value| err(format!("field `{name}` = {v} does not fit {}", f.data_type()));
        columns.push(match f.data_type() {
            DataType::Float64 => Column::F64(
                values
                    .iter()
                    .map(|r| match cell(r)? {
                        Value::Null => Ok(f64::NAN),
                        v => v.as_f64().ok_or_else(|| bad(&v)),
                    })
                    .collect::<Result<_, _>>()?,
            ),
            DataType::UInt32 => Column::U32(
                values
                    .iter()
                    .map(|r| cell(r).and_then(|v| v.as_u64().and_then(|x| u32::try_from(x).ok()).ok_or_else(|| bad(&v))))
                    .collect::<Result<_, _>>()?,
            ),
            DataType::UInt64 => Column::U64(
                values.iter().map(|r| cell(r).and_then(|v| v.as_u64().ok_or_else(|| bad(&v)))).collect::<Result<_, _>>()?,
            ),
            DataType::Boolean => Column::Bool(
                values.iter().map(|r| cell(r).and_then(|v| v.as_bool().ok_or_else(|| bad(&v)))).collect::<Result<_, _>>()?,
            ),
            other => return Err(err(format!("from_rows does not handle {other}"))),
        });
    }
    build(slot, columns)
}
