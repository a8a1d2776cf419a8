//! A table as a Parquet file (`coordctl export --format parquet`): one optional column
//! per table column with its type — whole numbers as INT64, floating-point numbers as
//! DOUBLE (the stored bits, nothing rounded), booleans as BOOLEAN, text as UTF-8 strings —
//! so that pandas, polars or DuckDB read typed columns without guessing. An empty cell is
//! a null. GZIP-compressed (pure Rust, the codec the PNG encoder already builds; pandas,
//! polars and DuckDB read it), in row groups of [`ROW_GROUP`] rows: the paper's 262,440
//! training runs are committed as such tables.

use std::sync::Arc;

use ::parquet::basic::Compression;

use ::parquet::basic::{LogicalType, Repetition, Type as Physical};
use ::parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use ::parquet::file::properties::{EnabledStatistics, WriterProperties};
use ::parquet::file::writer::SerializedFileWriter;
use ::parquet::schema::types::Type;
use serde_json::Value;

use super::{ColumnType, Table};

/// Rows per row group.
const ROW_GROUP: usize = 65_536;

/// The Parquet schema of a table.
fn schema(table: &Table) -> anyhow::Result<Type> {
    let fields = table
        .header
        .iter()
        .zip(&table.types)
        .map(|(name, t)| {
            let b = match t {
                ColumnType::Int => Type::primitive_type_builder(name, Physical::INT64),
                ColumnType::Float => Type::primitive_type_builder(name, Physical::DOUBLE),
                ColumnType::Bool => Type::primitive_type_builder(name, Physical::BOOLEAN),
                ColumnType::Text => Type::primitive_type_builder(name, Physical::BYTE_ARRAY)
                    .with_logical_type(Some(LogicalType::String)),
            };
            Ok(Arc::new(b.with_repetition(Repetition::OPTIONAL).build()?))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Type::group_type_builder("goodbody")
        .with_fields(fields)
        .build()?)
}

/// The values of one column over some rows, and their definition levels (0: null).
fn column<T>(
    rows: &[Vec<Value>],
    col: usize,
    name: &str,
    get: impl Fn(&Value) -> Option<T>,
) -> anyhow::Result<(Vec<T>, Vec<i16>)> {
    let mut values = Vec::with_capacity(rows.len());
    let mut defined = Vec::with_capacity(rows.len());
    for row in rows {
        match row.get(col) {
            None | Some(Value::Null) => defined.push(0),
            Some(v) => {
                values.push(get(v).ok_or_else(|| {
                    anyhow::anyhow!("column {name}: {v} is not of the column's type")
                })?);
                defined.push(1);
            }
        }
    }
    Ok((values, defined))
}

/// The Parquet file of `table`, compressed with GZIP (files that are kept and shared).
pub fn to_parquet(table: &Table) -> anyhow::Result<Vec<u8>> {
    let props = WriterProperties::builder()
        .set_created_by(format!("goodbody {}", env!("CARGO_PKG_VERSION")))
        .set_compression(Compression::GZIP(Default::default()));
    write_parquet(table, props.build())
}

/// The Parquet file of `table` for bytes that are read at once in memory (Python's
/// frames) and never stored: the same columns and values, plainly encoded — no
/// compression, no dictionaries, no statistics, which would only cost time here.
pub fn to_parquet_uncompressed(table: &Table) -> anyhow::Result<Vec<u8>> {
    let props = WriterProperties::builder()
        .set_created_by(format!("goodbody {}", env!("CARGO_PKG_VERSION")))
        .set_compression(Compression::UNCOMPRESSED)
        .set_dictionary_enabled(false)
        .set_statistics_enabled(EnabledStatistics::None);
    write_parquet(table, props.build())
}

fn write_parquet(table: &Table, props: WriterProperties) -> anyhow::Result<Vec<u8>> {
    let props = Arc::new(props);
    let mut out = Vec::new();
    let mut writer = SerializedFileWriter::new(&mut out, Arc::new(schema(table)?), props)?;
    for rows in table.rows.chunks(ROW_GROUP) {
        let mut group = writer.next_row_group()?;
        let mut col = 0;
        while let Some(mut w) = group.next_column()? {
            let name = &table.header[col];
            match table.types[col] {
                ColumnType::Int => {
                    let (v, d) = column(rows, col, name, |v| {
                        v.as_i64()
                            .or_else(|| v.as_u64().and_then(|u| i64::try_from(u).ok()))
                    })?;
                    w.typed::<Int64Type>().write_batch(&v, Some(&d), None)?;
                }
                ColumnType::Float => {
                    let (v, d) = column(rows, col, name, Value::as_f64)?;
                    w.typed::<DoubleType>().write_batch(&v, Some(&d), None)?;
                }
                ColumnType::Bool => {
                    let (v, d) = column(rows, col, name, Value::as_bool)?;
                    w.typed::<BoolType>().write_batch(&v, Some(&d), None)?;
                }
                ColumnType::Text => {
                    let text = |v: &Value| {
                        Some(ByteArray::from(
                            v.as_str()
                                .map_or_else(|| v.to_string(), str::to_string)
                                .into_bytes(),
                        ))
                    };
                    let (v, d) = column(rows, col, name, text)?;
                    w.typed::<ByteArrayType>().write_batch(&v, Some(&d), None)?;
                }
            }
            w.close()?;
            col += 1;
        }
        group.close()?;
    }
    writer.close()?;
    Ok(out)
}
