//! Result tables: columns of numbers or text, written as CSV and as HDF5 (a sweep's summary).

use std::path::Path;

use hdf5::types::VarLenUnicode;
use hdf5::File;

/// One column of a result table.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Column name (CSV header, HDF5 dataset name).
    pub name: String,
    /// Units of the values ("1" for dimensionless, "" for text).
    pub units: String,
    /// The values, one per row.
    pub data: ColumnData,
}

/// Values of a [`Column`].
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    /// Numbers (NaN = not available).
    Num(Vec<f64>),
    /// Text.
    Text(Vec<String>),
}

impl ColumnData {
    fn len(&self) -> usize {
        match self {
            ColumnData::Num(v) => v.len(),
            ColumnData::Text(v) => v.len(),
        }
    }
}

/// The CSV text of a table: a header of column names, then one line per row. Numbers are
/// written with full precision (shortest round-trip form), NaN as an empty field.
pub fn csv(columns: &[Column]) -> String {
    let rows = columns.first().map_or(0, |c| c.data.len());
    // The header names each column with its unit, `name [unit]` (dimensionless and text
    // columns by name alone), so that the file describes itself.
    let mut s = columns
        .iter()
        .map(|c| match c.units.as_str() {
            "" | "1" => c.name.clone(),
            u => format!("{} [{u}]", c.name),
        })
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    for r in 0..rows {
        let cells: Vec<String> = columns
            .iter()
            .map(|c| match &c.data {
                ColumnData::Num(v) if v[r].is_nan() => String::new(),
                ColumnData::Num(v) => format!("{}", v[r]),
                ColumnData::Text(v) if v[r].contains([',', '"', '\n']) => {
                    format!("\"{}\"", v[r].replace('"', "\"\""))
                }
                ColumnData::Text(v) => v[r].clone(),
            })
            .collect();
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

/// Root attribute `kind` of a tables file: what tells it from a run file in a run directory.
pub const TABLES_KIND: &str = "grainbox tables";

/// True when `path` is a tables file ([`write_h5_tables`]) rather than a run: it says so
/// (`kind`), or, written before it did, it is a sweep's `summary.h5` without a run's `config`.
pub fn is_tables_file(path: &Path) -> bool {
    let Ok(f) = File::open(path) else {
        return false;
    };
    if let Ok(a) = f.attr("kind") {
        if let Ok(v) = a.read_scalar::<VarLenUnicode>() {
            return v.as_str() == TABLES_KIND;
        }
    }
    path.file_name().is_some_and(|n| n == "summary.h5") && f.attr("config").is_err()
}

/// Write tables to one HDF5 file: one group per table, one 1-D dataset per column with a
/// `units` attribute, and a `description` attribute on each group.
pub fn write_h5_tables(path: &Path, tables: &[(&str, &str, &[Column])]) -> Result<(), String> {
    let e = |e: hdf5::Error| format!("{}: cannot write: {e}", path.display());
    // Written as every grainbox file is: failed writes fail their call, the close is checked.
    let file = File::with_options()
        .with_fapl(crate::io::writer::write_access)
        .create(path)
        .map_err(e)?;
    crate::io::writer::str_attr(&file, "kind", TABLES_KIND).map_err(e)?;
    for (group, description, columns) in tables {
        let g = file.create_group(group).map_err(e)?;
        crate::io::writer::str_attr(&g, "description", description).map_err(e)?;
        for c in columns.iter() {
            let ds = match &c.data {
                ColumnData::Num(v) => {
                    let ds = g
                        .new_dataset::<f64>()
                        .shape([v.len()])
                        .create(c.name.as_str())
                        .map_err(e)?;
                    ds.write_raw(v).map_err(e)?;
                    ds
                }
                ColumnData::Text(v) => {
                    let vals: Vec<VarLenUnicode> =
                        v.iter().map(|s| s.parse().unwrap_or_default()).collect();
                    let ds = g
                        .new_dataset::<VarLenUnicode>()
                        .shape([vals.len()])
                        .create(c.name.as_str())
                        .map_err(e)?;
                    ds.write_raw(&vals).map_err(e)?;
                    ds
                }
            };
            crate::io::writer::str_attr(&ds, "units", &c.units).map_err(e)?;
        }
    }
    file.close().map_err(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_quotes_text_and_blanks_nan() {
        let cols = vec![
            Column {
                name: "name".into(),
                units: String::new(),
                data: ColumnData::Text(vec!["a".into(), "b,c".into()]),
            },
            Column {
                name: "x".into(),
                units: "cm".into(),
                data: ColumnData::Num(vec![0.1, f64::NAN]),
            },
        ];
        assert_eq!(csv(&cols), "name,x [cm]\na,0.1\n\"b,c\",\n");
    }
}
