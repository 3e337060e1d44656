//! `sweep.parquet`: the tidy [`Table`] as one row group of typed, nullable columns (int64,
//! double, boolean, UTF-8), read by `pandas.read_parquet` with the types of the table, and
//! back into a [`Table`] by [`from_parquet`] (`formation sweep plot`).

use super::tidy::{Table, Ty, Val};
use parquet::basic::{LogicalType, Repetition, Type as Physical};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::errors::ParquetError;
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::types::Type;
use std::sync::Arc;

/// The Parquet schema of `t`.
fn schema(t: &Table) -> parquet::errors::Result<Type> {
    let fields = t
        .names
        .iter()
        .zip(&t.types)
        .map(|(name, ty)| {
            let b = match ty {
                Ty::I64 => Type::primitive_type_builder(name, Physical::INT64),
                Ty::F64 => Type::primitive_type_builder(name, Physical::DOUBLE),
                Ty::Bool => Type::primitive_type_builder(name, Physical::BOOLEAN),
                Ty::Text => Type::primitive_type_builder(name, Physical::BYTE_ARRAY)
                    .with_logical_type(Some(LogicalType::String)),
            };
            b.with_repetition(Repetition::OPTIONAL)
                .build()
                .map(Arc::new)
        })
        .collect::<parquet::errors::Result<Vec<_>>>()?;
    Type::group_type_builder("sweep")
        .with_fields(fields)
        .build()
}

/// `t` as the bytes of a Parquet file.
pub fn to_parquet(t: &Table) -> parquet::errors::Result<Vec<u8>> {
    let props = WriterProperties::builder()
        .set_created_by(format!("formation {}", env!("CARGO_PKG_VERSION")))
        .build();
    let mut buf = Vec::new();
    let mut w = SerializedFileWriter::new(&mut buf, Arc::new(schema(t)?), Arc::new(props))?;
    let mut group = w.next_row_group()?;
    for (c, ty) in t.types.iter().enumerate() {
        let cells = t.rows.iter().map(|r| &r[c]);
        let defs: Vec<i16> = cells.clone().map(|v| i16::from(*v != Val::Null)).collect();
        let mut col = group.next_column()?.expect("one writer per column");
        match ty {
            Ty::I64 => {
                let v: Vec<i64> = cells
                    .filter_map(|v| if let Val::I(n) = v { Some(*n) } else { None })
                    .collect();
                col.typed::<Int64Type>()
                    .write_batch(&v, Some(&defs), None)?;
            }
            Ty::F64 => {
                let v: Vec<f64> = cells
                    .filter_map(|v| if let Val::F(x) = v { Some(*x) } else { None })
                    .collect();
                col.typed::<DoubleType>()
                    .write_batch(&v, Some(&defs), None)?;
            }
            Ty::Bool => {
                let v: Vec<bool> = cells
                    .filter_map(|v| if let Val::B(b) = v { Some(*b) } else { None })
                    .collect();
                col.typed::<BoolType>().write_batch(&v, Some(&defs), None)?;
            }
            Ty::Text => {
                let v: Vec<ByteArray> = cells
                    .filter_map(|v| {
                        if let Val::S(s) = v {
                            Some(ByteArray::from(s.as_str()))
                        } else {
                            None
                        }
                    })
                    .collect();
                col.typed::<ByteArrayType>()
                    .write_batch(&v, Some(&defs), None)?;
            }
        }
        col.close()?;
    }
    group.close()?;
    w.close()?;
    Ok(buf)
}

/// The table of a Parquet file of int64, double, boolean and UTF-8 columns, as [`to_parquet`]
/// writes them; another column type is an error naming it.
pub fn from_parquet(file: std::fs::File) -> parquet::errors::Result<Table> {
    let r = SerializedFileReader::new(file)?;
    let mut names = Vec::new();
    let mut types = Vec::new();
    for c in r.metadata().file_metadata().schema_descr().columns() {
        types.push(match c.physical_type() {
            Physical::INT64 => Ty::I64,
            Physical::DOUBLE => Ty::F64,
            Physical::BOOLEAN => Ty::Bool,
            Physical::BYTE_ARRAY => Ty::Text,
            other => {
                let why = format!(
                    "column {}: {other} is no column type of a sweep table",
                    c.name()
                );
                return Err(ParquetError::General(why));
            }
        });
        names.push(c.name().to_owned());
    }
    let rows = r
        .get_row_iter(None)?
        .map(|row| row?.get_column_iter().map(|(_, f)| val(f)).collect())
        .collect::<parquet::errors::Result<_>>()?;
    Ok(Table { names, types, rows })
}

/// A cell read back.
fn val(f: &Field) -> parquet::errors::Result<Val> {
    Ok(match f {
        Field::Null => Val::Null,
        Field::Long(n) => Val::I(*n),
        Field::Double(x) => Val::F(*x),
        Field::Bool(b) => Val::B(*b),
        Field::Str(s) => Val::S(s.clone()),
        other => return Err(ParquetError::General(format!("a cell {other}"))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_reads_back_with_its_types_and_nulls() {
        let t = Table {
            names: vec![
                "gains.unified.c1".into(),
                "seed".into(),
                "ok".into(),
                "status".into(),
            ],
            types: vec![Ty::F64, Ty::I64, Ty::Bool, Ty::Text],
            rows: vec![
                vec![Val::F(0.5), Val::I(3), Val::B(true), Val::S("ok".into())],
                vec![Val::Null, Val::I(4), Val::Null, Val::S("failed".into())],
            ],
        };
        let bytes = to_parquet(&t).unwrap();
        let file = tempfile::tempfile().unwrap();
        std::io::Write::write_all(&mut &file, &bytes).unwrap();
        let r = SerializedFileReader::new(file).unwrap();
        assert_eq!(r.metadata().file_metadata().num_rows(), 2);
        let rows: Vec<String> = r
            .get_row_iter(None)
            .unwrap()
            .map(|row| row.unwrap().to_string())
            .collect();
        assert_eq!(
            rows[0],
            "{gains.unified.c1: 0.5, seed: 3, ok: true, status: \"ok\"}"
        );
        assert_eq!(
            rows[1],
            "{gains.unified.c1: null, seed: 4, ok: null, status: \"failed\"}"
        );
    }

    #[test]
    fn a_table_written_reads_back_the_same() {
        let t = Table {
            names: vec![
                "stale".into(),
                "seed".into(),
                "rms_err_l".into(),
                "ok".into(),
            ],
            types: vec![Ty::Text, Ty::I64, Ty::F64, Ty::Bool],
            rows: vec![
                vec![Val::S("hold".into()), Val::I(0), Val::F(1.5), Val::B(true)],
                vec![Val::S("predict".into()), Val::I(1), Val::Null, Val::Null],
                vec![
                    Val::S("x, \"y\"".into()),
                    Val::I(-2),
                    Val::F(f64::NAN),
                    Val::B(false),
                ],
            ],
        };
        let file = tempfile::tempfile().unwrap();
        std::io::Write::write_all(&mut &file, &to_parquet(&t).unwrap()).unwrap();
        let back = from_parquet(file).unwrap();
        assert_eq!((&back.names, &back.types), (&t.names, &t.types));
        assert_eq!(back.rows[..2], t.rows[..2]);
        assert!(matches!(back.rows[2][2], Val::F(x) if x.is_nan()));
        assert_eq!(back.rows[2][0], t.rows[2][0]);
    }
}
