//! Reading finished runs back from their HDF5 files, and writing result tables (CSV and HDF5).
//!
//! [`crate::io::writer`] writes a run; this module is the reader used by sweeps (is a point done?
//! what are its summary statistics?) and by `grainbox compare`. A file is a *grainbox run* when
//! it is HDF5 with the root attributes `config` and `complete` and a `/series` group; anything
//! else is refused with a one-line reason.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hdf5::types::VarLenUnicode;
use hdf5::File;

use crate::io::runfile::{
    equalize_series, open_hdf5, read_f64, read_field_maps, FieldMaps, Opened,
};
use crate::run::observe::SERIES;

/// The three phase-averaged fields, in the order `/fields` stores them.
pub const FIELDS: [&str; 3] = ["density", "v_y", "temperature"];

/// A grainbox run file, opened and identified.
pub struct RunFile {
    /// The HDF5 file, open read-only.
    pub file: File,
    /// The effective scene TOML stored in the `config` attribute.
    pub config_text: String,
    /// `config_text` parsed.
    pub config: toml::Table,
    /// The `complete` attribute: true only once everything was written (false, whatever the
    /// attribute says, for a file opened in SWMR-read mode).
    pub complete: bool,
    /// Opened in SWMR-read mode: a process has the file open for writing, or had and was killed.
    pub being_written: bool,
    /// Where it was opened from (for the messages).
    pub path: PathBuf,
}

/// What is at a point's output path.
pub enum Status {
    /// No file.
    Missing,
    /// A file that is not a complete grainbox run (killed, failed, foreign): why.
    Incomplete(String),
    /// A complete run.
    Complete(Box<RunFile>),
}

/// Whether the file starts with the HDF5 superblock signature (files written by grainbox do;
/// a user block would move it to 512, 1024, ... which grainbox never writes).
fn has_hdf5_signature(path: &Path) -> bool {
    use std::io::Read;
    let mut sig = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut sig))
        .is_ok()
        && sig == *b"\x89HDF\r\n\x1a\n"
}

fn read_string_attr(file: &File, name: &str) -> hdf5::Result<String> {
    Ok(file
        .attr(name)?
        .read_scalar::<VarLenUnicode>()?
        .as_str()
        .to_string())
}

impl RunFile {
    /// Open `path` and check that it is a grainbox run (complete or not). The error is one line
    /// naming the file and why it is unusable. A file another process is writing is opened in
    /// SWMR-read mode when it can be, and is then incomplete (`crate::io::runfile::open_hdf5`).
    pub fn open(path: &Path) -> Result<RunFile, String> {
        let p = path.display();
        if !path.exists() {
            return Err(format!("{p}: no such file"));
        }
        if !has_hdf5_signature(path) {
            return Err(format!(
                "{p}: not an HDF5 file (or truncated before its superblock)"
            ));
        }
        let Opened { file, swmr } = open_hdf5(path).map_err(|e| format!("{p}: {e}"))?;
        let config_text = read_string_attr(&file, "config")
            .map_err(|_| format!("{p}: not a grainbox run file (no root attribute `config`)"))?;
        let complete = file
            .attr("complete")
            .and_then(|a| a.read_scalar::<bool>())
            .map_err(|_| format!("{p}: not a grainbox run file (no root attribute `complete`)"))?
            && !swmr;
        if file.group("series").is_err() {
            return Err(format!("{p}: not a grainbox run file (no /series group)"));
        }
        let config = config_text
            .parse::<toml::Table>()
            .map_err(|_| format!("{p}: the `config` attribute is not valid TOML"))?;
        Ok(RunFile {
            file,
            path: path.to_path_buf(),
            config_text,
            config,
            complete,
            being_written: swmr,
        })
    }

    /// What is at `path`: missing, incomplete (with the reason) or a complete run.
    pub fn status(path: &Path) -> Status {
        if !path.exists() {
            return Status::Missing;
        }
        match RunFile::open(path) {
            Err(e) => Status::Incomplete(e),
            Ok(f) if !f.complete => Status::Incomplete(format!(
                "{}: complete = false (killed or failed run)",
                path.display()
            )),
            Ok(f) => Status::Complete(Box::new(f)),
        }
    }

    /// A numeric value of the stored config by dotted key (integers widened to f64).
    pub fn config_f64(&self, key: &str) -> Option<f64> {
        let mut cur = &self.config;
        let parts: Vec<&str> = key.split('.').collect();
        for p in &parts[..parts.len() - 1] {
            cur = cur.get(*p)?.as_table()?;
        }
        match cur.get(parts[parts.len() - 1])? {
            toml::Value::Float(x) => Some(*x),
            toml::Value::Integer(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// The `seed` root attribute.
    pub fn seed(&self) -> Result<u64, String> {
        self.file
            .attr("seed")
            .and_then(|a| a.read_scalar::<u64>())
            .map_err(|e| format!("{}: attribute seed: {e}", self.file.filename()))
    }

    /// Every numeric attribute of `/summary` (`y_exp_mean`, `tau_std`, `gamma`, ...).
    pub fn summary(&self) -> Result<BTreeMap<String, f64>, String> {
        let name = self.file.filename();
        let g = self
            .file
            .group("summary")
            .map_err(|e| format!("{name}: /summary: {e}"))?;
        let mut out = BTreeMap::new();
        for a in g
            .attr_names()
            .map_err(|e| format!("{name}: /summary: {e}"))?
        {
            if let Ok(v) = g.attr(&a).and_then(|x| x.read_scalar::<f64>()) {
                out.insert(a, v);
            }
        }
        Ok(out)
    }

    /// The time series `/series/<name>` for every name of [`SERIES`], in that order, and the
    /// number of rows dropped to make them the same length: series of unequal length are refused
    /// in a complete file and cut to the rows every series has in an incomplete one
    /// ([`crate::io::runfile::equalize_series`], the policy of every command).
    #[allow(clippy::type_complexity)]
    pub fn series(&self) -> Result<(Vec<(&'static str, Vec<f64>)>, usize), String> {
        let p = self.path.display();
        let mut out = Vec::new();
        for (name, _) in SERIES {
            let full = format!("/series/{name}");
            let ds = self
                .file
                .dataset(&full)
                .map_err(|_| format!("{p}: not a grainbox run file (no {full})"))?;
            let (v, _) = read_f64(&self.path, &ds, &full, 1).map_err(|e| format!("{p}: {e}"))?;
            out.push((name, v));
        }
        let dropped = equalize_series(self.complete, &mut out).map_err(|e| format!("{p}: {e}"))?;
        Ok((out, dropped))
    }

    /// The phase-averaged fields `/fields/<name>` (flattened `[phase, y]`) of [`FIELDS`], each
    /// checked to be [phase bins, height bins] as `/fields/phase_edges` and `/fields/y_edges`
    /// give.
    pub fn fields(&self) -> Result<Vec<(&'static str, Vec<f64>)>, String> {
        let p = self.path.display();
        let maps = read_field_maps(&self.path, &self.file)
            .map_err(|e| format!("{p}: {e}"))?
            .ok_or_else(|| format!("{p}: no phase-averaged fields (no /fields/v_y)"))?;
        let FieldMaps {
            v_y,
            temperature,
            density,
        } = maps;
        // The order of FIELDS.
        Ok(vec![
            ("density", density.values),
            ("v_y", v_y.values),
            ("temperature", temperature.values),
        ])
    }
}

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
    let mut s = columns
        .iter()
        .map(|c| c.name.as_str())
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

/// Write tables to one HDF5 file: one group per table, one 1-D dataset per column with a
/// `units` attribute, and a `description` attribute on each group.
pub fn write_h5_tables(path: &Path, tables: &[(&str, &str, &[Column])]) -> Result<(), String> {
    let e = |e: hdf5::Error| format!("{}: cannot write: {e}", path.display());
    // Written as every grainbox file is: failed writes fail their call, the close is checked.
    let file = File::with_options()
        .with_fapl(crate::io::writer::write_access)
        .create(path)
        .map_err(e)?;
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
        assert_eq!(csv(&cols), "name,x\na,0.1\n\"b,c\",\n");
    }
}
