//! Reading a grainbox run file (the layout written by [`crate::output`]) and writing its
//! `/analysis` group. The read side of the HDF5 layout: a file that is not HDF5, not a grainbox
//! file, truncated or of an older layout is refused with a one-line [`ReadError`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hdf5::file::LibraryVersion;
use hdf5::types::VarLenUnicode;
use hdf5::{File, Group, Location};

use crate::analysis::Map;
use crate::config::{Origin, Scene};

/// Why a file cannot be analysed: one line naming the file.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct ReadError {
    /// The file.
    pub path: String,
    /// What is wrong with it.
    pub reason: String,
}

/// The series a grainbox file must hold (name, units), all 1-D of one length.
pub const REQUIRED_SERIES: [&str; 7] = ["t", "wall_y", "y_exp", "v_y", "tau", "p_o", "p_o_inst"];

/// The time series of `/series`, SI-free CGS units as stored.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Time since the drive started, s.
    pub t: Vec<f64>,
    /// Bottom plate position, cm.
    pub wall_y: Vec<f64>,
    /// Centre-of-mass expansion y − y_rest, cm.
    pub y_exp: Vec<f64>,
    /// Centre-of-mass velocity V_y, cm/s.
    pub v_y: Vec<f64>,
    /// Mean granular temperature τ, cm²/s².
    pub tau: Vec<f64>,
    /// Bottom pressure, interval-averaged, dyn/cm.
    pub p_o: Vec<f64>,
    /// Bottom pressure at the sample step, dyn/cm.
    pub p_o_inst: Vec<f64>,
}

/// The phase-averaged fields of `/fields`.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldMaps {
    /// Mass-weighted v_y(φ, y), cm/s.
    pub v_y: Map,
    /// Temperature T(φ, y) = ⟨|v − u|²⟩, cm²/s².
    pub temperature: Map,
    /// Area fraction ρ(φ, y), 1.
    pub density: Map,
}

/// A grainbox run file, read.
#[derive(Debug, Clone)]
pub struct RunFile {
    /// Where it was read from.
    pub path: PathBuf,
    /// The scene it was run with (root attribute `config`, validated again).
    pub scene: Scene,
    /// Root attribute `complete`: false if the run was killed or failed.
    pub complete: bool,
    /// Root attribute `error`, when the run recorded a failure.
    pub error: Option<String>,
    /// The samples.
    pub series: Series,
    /// The fields (written only when the run completed).
    pub fields: Option<FieldMaps>,
    /// The numeric `/summary` attributes by name (units in its `units` attribute).
    pub summary: BTreeMap<String, f64>,
}

fn str_attr(loc: &Location, name: &str) -> Option<String> {
    loc.attr(name)
        .ok()?
        .read_scalar::<VarLenUnicode>()
        .ok()
        .map(|s| s.as_str().to_string())
}

impl RunFile {
    /// Open and read `path`; refuse anything that is not a whole grainbox file of this layout.
    pub fn open(path: &Path) -> Result<RunFile, ReadError> {
        let bad = |reason: String| ReadError {
            path: path.display().to_string(),
            reason,
        };
        let meta = std::fs::metadata(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        if !meta.is_file() {
            return Err(bad("not a file".into()));
        }
        let file = File::open(path).map_err(|e| {
            let msg = e.to_string();
            let why = if msg.contains("signature") {
                "not an HDF5 file".to_string()
            } else if msg.contains("truncated") || msg.contains("eof") {
                "truncated HDF5 file".to_string()
            } else {
                format!(
                    "cannot be opened as HDF5 (truncated or damaged?): {}",
                    msg.lines().next().unwrap_or("")
                )
            };
            bad(why)
        })?;
        let text = str_attr(&file, "config")
            .ok_or_else(|| bad("not a grainbox run file (no `config` root attribute)".into()))?;
        let complete = file
            .attr("complete")
            .and_then(|a| a.read_scalar::<bool>())
            .map_err(|_| {
                bad(
                    "not a grainbox run file of this layout (no boolean `complete` attribute)"
                        .into(),
                )
            })?;
        let scene = Scene::from_toml(
            &text,
            Origin::Stored(format!("{}:/config", path.display())),
            &[],
        )
        .map_err(|e| bad(format!("stored config is not valid for this grainbox: {e}")))?;
        let layout = |what: &str| {
            bad(format!(
                "not a grainbox run file of this layout (missing {what}; written by an older grainbox?)"
            ))
        };
        let series_group = file.group("series").map_err(|_| layout("/series"))?;
        let mut cols: Vec<Vec<f64>> = Vec::new();
        for name in REQUIRED_SERIES {
            let ds = series_group
                .dataset(name)
                .map_err(|_| layout(&format!("/series/{name}")))?;
            if ds.ndim() != 1 {
                return Err(layout(&format!("a 1-D /series/{name}")));
            }
            cols.push(
                ds.read_raw::<f64>()
                    .map_err(|e| bad(format!("cannot read /series/{name}: {e}")))?,
            );
        }
        let n = cols.iter().map(Vec::len).min().unwrap_or(0);
        if cols.iter().any(|c| c.len() != n) {
            // A kill between two columns' appends: keep the rows every column has.
            for c in cols.iter_mut() {
                c.truncate(n);
            }
        }
        let mut it = cols.into_iter();
        let mut next = || it.next().unwrap_or_default();
        let series = Series {
            t: next(),
            wall_y: next(),
            y_exp: next(),
            v_y: next(),
            tau: next(),
            p_o: next(),
            p_o_inst: next(),
        };
        let fields = match file.group("fields") {
            Ok(g) if g.link_exists("v_y") => Some(read_fields(&g).map_err(bad)?),
            Ok(_) if complete => return Err(layout("/fields/v_y in a complete file")),
            Ok(_) => None,
            Err(_) => return Err(layout("/fields")),
        };
        let mut summary = BTreeMap::new();
        if let Ok(g) = file.group("summary") {
            for name in g.attr_names().unwrap_or_default() {
                if let Ok(v) = g.attr(&name).and_then(|a| a.read_scalar::<f64>()) {
                    summary.insert(name, v);
                }
            }
        }
        if complete && !summary.contains_key("y_exp_std") {
            return Err(layout("/summary attribute y_exp_std in a complete file"));
        }
        Ok(RunFile {
            path: path.to_path_buf(),
            scene,
            complete,
            error: str_attr(&file, "error"),
            series,
            fields,
            summary,
        })
    }
}

fn read_fields(g: &Group) -> Result<FieldMaps, String> {
    let vec = |name: &str| -> Result<Vec<f64>, String> {
        g.dataset(name)
            .and_then(|d| d.read_raw::<f64>())
            .map_err(|e| format!("cannot read /fields/{name}: {e}"))
    };
    let phase_edges = vec("phase_edges")?;
    let y_edges = vec("y_edges")?;
    let cells = (phase_edges.len().max(1) - 1) * (y_edges.len().max(1) - 1);
    let map = |name: &str| -> Result<Map, String> {
        let values = vec(name)?;
        if values.len() != cells || cells == 0 {
            return Err(format!(
                "/fields/{name} has {} values, expected {cells} (phase bins × height bins)",
                values.len()
            ));
        }
        Ok(Map {
            phase_edges: phase_edges.clone(),
            y_edges: y_edges.clone(),
            values,
        })
    };
    Ok(FieldMaps {
        v_y: map("v_y")?,
        temperature: map("temperature")?,
        density: map("density")?,
    })
}

/// Contents of `/analysis`: 1-D datasets (name, values, units) and scalar attributes
/// (name, value, units).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AnalysisRecord {
    /// Datasets.
    pub datasets: Vec<(String, Vec<f64>, String)>,
    /// Scalar attributes; the units of each go into the attribute `<name>_units`.
    pub scalars: Vec<(String, f64, String)>,
    /// String attributes (descriptions, fit ranges in words).
    pub notes: Vec<(String, String)>,
}

/// Replace `/analysis` in `path` with `record` (re-running gives the same group, not a second
/// one). Format bounded to HDF5 1.8 like the rest of the file.
pub fn write_analysis(path: &Path, record: &AnalysisRecord) -> Result<(), String> {
    let run = || -> hdf5::Result<()> {
        let file = File::with_options()
            .with_fapl(|p| p.libver_bounds(LibraryVersion::Earliest, LibraryVersion::V18))
            .open_rw(path)?;
        if file.link_exists("analysis") {
            file.unlink("analysis")?;
        }
        let g = file.create_group("analysis")?;
        for (name, data, units) in &record.datasets {
            let ds = g
                .new_dataset::<f64>()
                .shape([data.len()])
                .create(name.as_str())?;
            ds.write_raw(data)?;
            crate::output::str_attr(&ds, "units", units)?;
        }
        for (name, value, units) in &record.scalars {
            crate::output::scalar_attr(&g, name, *value)?;
            crate::output::str_attr(&g, &format!("{name}_units"), units)?;
        }
        for (name, text) in &record.notes {
            crate::output::str_attr(&g, name, text)?;
        }
        crate::output::str_attr(&g, "version", crate::VERSION)?;
        file.flush()?;
        file.close()
    };
    run().map_err(|e| format!("{}: cannot write /analysis: {e}", path.display()))
}
