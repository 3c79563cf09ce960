//! A [`Table`] as Apache Parquet (through Arrow, the crates rerun already builds), readable
//! by pandas, polars, DuckDB and Spark: Int64, Float64, Boolean and UTF-8 columns, nullable,
//! Snappy-compressed, one row group.

use std::sync::Arc;

use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use super::table::{Table, Values};

/// The table as Parquet bytes.
pub fn to_parquet(table: &Table) -> Result<Vec<u8>, String> {
    let fields: Vec<Field> = table
        .columns
        .iter()
        .map(|c| {
            let ty = match c.values {
                Values::Int(_) => DataType::Int64,
                Values::Float(_) => DataType::Float64,
                Values::Bool(_) => DataType::Boolean,
                Values::Text(_) => DataType::Utf8,
            };
            Field::new(&c.name, ty, true)
        })
        .collect();
    let arrays: Vec<ArrayRef> = table
        .columns
        .iter()
        .map(|c| -> ArrayRef {
            match &c.values {
                Values::Int(v) => Arc::new(Int64Array::from(v.clone())),
                Values::Float(v) => Arc::new(Float64Array::from(v.clone())),
                Values::Bool(v) => Arc::new(BooleanArray::from(v.clone())),
                Values::Text(v) => Arc::new(StringArray::from(v.clone())),
            }
        })
        .collect();
    let schema = Arc::new(Schema::new(fields));
    let batch = if arrays.is_empty() {
        RecordBatch::new_empty(schema.clone())
    } else {
        RecordBatch::try_new(schema.clone(), arrays).map_err(|e| e.to_string())?
    };
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let mut out = Vec::new();
    let mut writer =
        ArrowWriter::try_new(&mut out, schema, Some(props)).map_err(|e| e.to_string())?;
    writer.write(&batch).map_err(|e| e.to_string())?;
    writer.close().map_err(|e| e.to_string())?;
    Ok(out)
}
