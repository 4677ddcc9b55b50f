//! The one reader of grainbox run files (the layout written by [`crate::io::writer`]), used by
//! every command: [`RunFile::open`] reads a whole file (analyze, plot, compare, reproduce) and
//! [`RunFile::status`] says whether a path holds a complete run (sweep, resume). A file that is
//! not HDF5, not a grainbox file, truncated or of an older layout is refused with a one-line
//! [`ReadError`]. The checks, each written once:
//!
//! * `open_hdf5`: open read-only; a file another process is writing is opened in SWMR-read
//!   mode when it can be (then read as incomplete), and said to be locked when it cannot —
//!   never called truncated or damaged;
//! * `read_f64`: read a dataset only after its rank, type and size are checked against the
//!   file's size on disk and the machine's memory, so a tiny crafted file whose datasets claim
//!   10¹¹ values is refused in one line instead of aborting the process;
//! * [`equalize_series`]: the one policy for `/series` of unequal length.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hdf5::file::OpenMode;
use hdf5::types::{TypeDescriptor, VarLenUnicode};
use hdf5::{Dataset, File, Group, Location};

use crate::io::map::Map;
use crate::scene::config::{Origin, Scene};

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
    /// A mixture's `/series/y_species/<name>`: each species' name and centre-of-mass height
    /// above the bottom plate, cm, in the scene's species order (empty for one kind).
    pub y_species: Vec<(String, Vec<f64>)>,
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
    /// The time-mean flow (`output.x_bins` > 0), or none.
    pub flow: Option<FlowMaps>,
}

/// The time-mean flow field of `/fields/flow_*`, `[y][x]` row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct FlowMaps {
    /// Height bin edges, cm.
    pub y_edges: Vec<f64>,
    /// x bin edges, cm.
    pub x_edges: Vec<f64>,
    /// Mass-weighted mean v_x, cm/s (NaN where no disk was seen).
    pub v_x: Vec<f64>,
    /// Mass-weighted mean v_y, cm/s (NaN where no disk was seen).
    pub v_y: Vec<f64>,
    /// Mean mass in the cell, g.
    pub mass: Vec<f64>,
}

/// A grainbox run file, read.
#[derive(Debug, Clone)]
pub struct RunFile {
    /// Where it was read from.
    pub path: PathBuf,
    /// The scene it was run with (root attribute `config`, validated again).
    pub scene: Scene,
    /// Root attribute `complete`: false if the run was killed or failed — and false for a file
    /// opened in SWMR-read mode ([`RunFile::being_written`]), whatever the attribute says.
    pub complete: bool,
    /// Root attribute `error`, when the run recorded a failure.
    pub error: Option<String>,
    /// The samples.
    pub series: Series,
    /// Rows dropped from the end of the longer series of an incomplete file so that every
    /// series has the same length ([`equalize_series`]); 0 when they had.
    pub dropped_rows: usize,
    /// The file was opened in SWMR-read mode: a process has it open for writing, or one that had
    /// was killed (`open_hdf5`).
    pub being_written: bool,
    /// The fields (written only when the run completed).
    pub fields: Option<FieldMaps>,
    /// The numeric `/summary` attributes by name (units in its `units` attribute).
    pub summary: BTreeMap<String, f64>,
    /// The stored effective TOML (root attribute `config`), as text.
    pub config_text: String,
    /// `config_text` parsed as a table (what sweeps compare against a point's configuration).
    pub config: toml::Table,
    /// Root attribute `seed`.
    pub seed: u64,
    /// The CSV of `particles.initial` stored beside the config (root attribute `initial_state`).
    pub initial_state: Option<String>,
}

/// What is at an output path.
pub enum Status {
    /// No file.
    Missing,
    /// A file that is not a complete grainbox run (killed, failed, being written, foreign,
    /// damaged): why, in one line.
    Incomplete(String),
    /// A complete run.
    Complete(Box<RunFile>),
}

/// The three phase-averaged fields, in the order `/fields` stores them.
pub const FIELDS: [&str; 3] = ["density", "v_y", "temperature"];

fn str_attr(loc: &Location, name: &str) -> Option<String> {
    loc.attr(name)
        .ok()?
        .read_scalar::<VarLenUnicode>()
        .ok()
        .map(|s| s.as_str().to_string())
}

/// The first line of an HDF5 error, whitespace runs collapsed (HDF5's messages can span lines).
fn one_line(e: &impl std::fmt::Display) -> String {
    let e = e.to_string();
    let first = e.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    first.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// What a reader says about a file whose HDF5 lock another process holds.
pub const BEING_WRITTEN: &str = "being written by another process (HDF5 file lock held); wait for it to finish, or read it with SWMR";

/// An HDF5 file opened for reading by `open_hdf5`.
pub(crate) struct Opened {
    /// The file, read-only.
    pub file: File,
    /// Opened in SWMR-read mode: read it as an incomplete file.
    pub swmr: bool,
}

/// Open `path` read-only, as every reader of a run file does. The error is a one-line reason,
/// without the path.
///
/// A file another process has open for writing cannot be opened normally: HDF5 1.10 locks it
/// (`unable to lock file, errno = 11`), or — once the writer switched to SWMR mode, and also
/// after such a writer was killed — its superblock says it is open for writing. The open is then
/// retried in SWMR-read mode; if that works the caller reads the file as incomplete (the samples
/// flushed so far). If it does not, the reason says who holds the file, not "truncated".
pub(crate) fn open_hdf5(path: &Path) -> Result<Opened, String> {
    let first = match File::open(path) {
        Ok(file) => return Ok(Opened { file, swmr: false }),
        Err(e) => one_line(&e),
    };
    let low = first.to_lowercase();
    // Another process holds HDF5's lock (EAGAIN / EWOULDBLOCK from flock).
    let locked = |m: &str| {
        m.contains("unable to lock file")
            && (m.contains("errno = 11")
                || m.contains("errno = 35")
                || m.contains("resource temporarily unavailable"))
    };
    if low.contains("unable to lock file") && !locked(&low) {
        // No locks on this file system (NFS without lockd, ...): nobody else is to blame.
        return Err(format!(
            "HDF5 cannot lock files on this file system ({first}); HDF5_USE_FILE_LOCKING=FALSE \
             reads it without the lock"
        ));
    }
    if low.contains("signature") {
        return Err("not an HDF5 file".to_string());
    }
    // Whatever else refused the plain open — a live writer's lock or its open-for-write mark, a
    // killed SWMR writer's mark, or a live SWMR file that looks truncated between two flushes
    // (its end of allocation runs ahead of the bytes on disk) — SWMR read mode may still read it.
    let retry = match File::with_options().open_as(path, OpenMode::ReadSWMR) {
        Ok(file) => return Ok(Opened { file, swmr: true }),
        Err(e) => one_line(&e).to_lowercase(),
    };
    if locked(&low) || locked(&retry) {
        return Err(BEING_WRITTEN.to_string());
    }
    let marked = ["already open for write", "file is already open", "swmr"];
    Err(if marked.iter().any(|m| low.contains(m)) {
        "marked as open for writing (by a process that has it open, or had it and was killed), \
         and not readable in SWMR mode; if no process writes it, `h5clear -s` clears the mark"
            .to_string()
    } else if low.contains("truncated") || low.contains("eof") {
        "truncated HDF5 file".to_string()
    } else {
        format!("cannot be opened as HDF5 (truncated or damaged?): {first}")
    })
}

/// Bytes of memory available to this process now (Linux: `MemAvailable`; elsewhere the free
/// physical pages), `u64::MAX` when unknown.
fn available_memory() -> u64 {
    let from_meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        s.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().strip_suffix("kB"))
            .and_then(|v| v.trim().parse::<u64>().ok())
            .map(|kb| kb.saturating_mul(1024))
    });
    from_meminfo.unwrap_or_else(|| {
        // SAFETY: sysconf has no preconditions.
        let (pages, size) = unsafe {
            (
                libc::sysconf(libc::_SC_AVPHYS_PAGES),
                libc::sysconf(libc::_SC_PAGESIZE),
            )
        };
        if pages > 0 && size > 0 {
            (pages as u64).saturating_mul(size as u64)
        } else {
            u64::MAX
        }
    })
}

/// Read the dataset `name` (a full path such as `/series/t`, for the messages) of the file at
/// `path` as `f64`, with its shape. Every read of a dataset of a file the user gave us goes
/// through here: before any memory is allocated it checks that the dataset
///
/// * has `ndim` dimensions,
/// * holds floating-point numbers (what grainbox writes; converted to `f64` exactly),
/// * claims no more bytes (values × size of a stored value) than the file has on disk —
///   grainbox writes neither compressed nor fill-value-only datasets, so a dataset bigger than
///   its file is a crafted or damaged header, not data —
/// * and needs no more memory than the machine has available.
///
/// The error is a one-line reason without the path.
pub(crate) fn read_f64(
    path: &Path,
    ds: &Dataset,
    name: &str,
    ndim: usize,
) -> Result<(Vec<f64>, Vec<usize>), String> {
    let space = ds
        .space()
        .map_err(|e| format!("cannot read {name}: {}", one_line(&e)))?;
    let shape = space.shape();
    if shape.len() != ndim {
        let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        return Err(format!(
            "{name} is {}-D ({}), expected {ndim}-D",
            shape.len(),
            if dims.is_empty() {
                "a scalar".to_string()
            } else {
                dims.join(" × ")
            }
        ));
    }
    let dtype = ds
        .dtype()
        .map_err(|e| format!("cannot read {name}: {}", one_line(&e)))?;
    match dtype.to_descriptor() {
        Ok(TypeDescriptor::Float(_)) => {}
        Ok(other) => {
            return Err(format!(
                "{name} holds {other} values, expected floating-point numbers"
            ))
        }
        Err(_) => {
            return Err(format!(
                "{name} holds values of a type that is not a number, expected floating-point \
                 numbers"
            ))
        }
    }
    let values = shape
        .iter()
        .try_fold(1u128, |n, &d| n.checked_mul(d as u128))
        .unwrap_or(u128::MAX);
    let bytes = values.saturating_mul(dtype.size() as u128);
    let on_disk = std::fs::metadata(path).map(|m| m.len()).unwrap_or(u64::MAX);
    if bytes > on_disk as u128 {
        return Err(format!(
            "{name} claims {values} values ({bytes} bytes), more than the file could hold (its \
             size is {on_disk} bytes)"
        ));
    }
    // The values as f64, and room for HDF5's conversion of narrower floats.
    let needed = values.saturating_mul(8 + dtype.size().min(8) as u128);
    let memory = available_memory();
    if needed > memory as u128 || usize::try_from(values).is_err() {
        return Err(format!(
            "{name} claims {values} values ({bytes} bytes), more than this machine's memory \
             ({memory} bytes available)"
        ));
    }
    let v = ds
        .read_raw::<f64>()
        .map_err(|e| format!("cannot read {name}: {}", one_line(&e)))?;
    Ok((v, shape))
}

/// Make the series of one file the same length. `columns` are (name, values) in the file's
/// order; the result is the number of rows dropped.
///
/// The writer appends every series by the same rows, one series after the other, so series of
/// unequal length are a kill between two series' appends — or damage. One policy, the same in
/// every command that reads a run file (analyze, plot, reproduce through [`RunFile`]; sweep and
/// compare alike):
///
/// * a **complete** file (`complete = true`) with series of unequal length is damaged: refused,
///   naming the longest and the shortest series and their lengths;
/// * an **incomplete** file (killed, failed, still being written) keeps the rows every series
///   has; the longer series lose their last rows, and the number of rows dropped is returned for
///   the command to say (on stderr).
pub fn equalize_series(complete: bool, columns: &mut [(&str, Vec<f64>)]) -> Result<usize, String> {
    // The first of the longest and the first of the shortest, in file order.
    let Some(longest) = columns
        .iter()
        .min_by_key(|(_, v)| std::cmp::Reverse(v.len()))
    else {
        return Ok(0);
    };
    let shortest = columns
        .iter()
        .min_by_key(|(_, v)| v.len())
        .unwrap_or(longest);
    let (hi, lo) = (longest.1.len(), shortest.1.len());
    if hi == lo {
        return Ok(0);
    }
    if complete {
        return Err(format!(
            "series of unequal length in a complete file (damaged): /series/{} has {hi} rows, \
             /series/{} has {lo}",
            longest.0, shortest.0
        ));
    }
    for (_, v) in columns.iter_mut() {
        v.truncate(lo);
    }
    Ok(hi - lo)
}

/// Read `/fields` of an open run file: `None` when it holds no maps (a killed run, or
/// `output.y_bins = 0`). Each map must be 2-D, [phase bins, height bins] as the edges give.
pub(crate) fn read_field_maps(path: &Path, file: &File) -> Result<Option<FieldMaps>, String> {
    let Ok(g) = file.group("fields") else {
        return Err(
            "not a grainbox run file of this layout (missing /fields; written by an older \
             grainbox?)"
                .into(),
        );
    };
    if !g.link_exists("v_y") {
        return Ok(None);
    }
    read_fields(path, &g).map(Some)
}

impl RunFile {
    /// Open and read `path`; refuse anything that is not a whole grainbox file of this layout.
    pub fn open(path: &Path) -> Result<RunFile, ReadError> {
        let bad = |reason: String| ReadError {
            path: path.display().to_string(),
            reason,
        };
        let meta = std::fs::metadata(path).map_err(|e| {
            bad(match e.kind() {
                std::io::ErrorKind::NotFound => "no such file".to_string(),
                _ => format!("cannot read: {e}"),
            })
        })?;
        if !meta.is_file() {
            return Err(bad("not a file".into()));
        }
        let Opened { file, swmr } = open_hdf5(path).map_err(bad)?;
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
            })?
            && !swmr;
        let initial = str_attr(&file, "initial_state");
        let scene = Scene::from_stored(
            &text,
            Origin::Stored(format!("{}:/config", path.display())),
            initial.as_deref(),
        )
        .map_err(|e| bad(format!("stored config is not valid for this grainbox: {e}")))?;
        let layout = |what: &str| {
            bad(format!(
                "not a grainbox run file of this layout (missing {what}; written by an older grainbox?)"
            ))
        };
        let series_group = file.group("series").map_err(|_| layout("/series"))?;
        let mut cols: Vec<(&str, Vec<f64>)> = Vec::new();
        for name in REQUIRED_SERIES {
            let ds = series_group
                .dataset(name)
                .map_err(|_| layout(&format!("/series/{name}")))?;
            let (v, _) = read_f64(path, &ds, &format!("/series/{name}"), 1).map_err(bad)?;
            cols.push((name, v));
        }
        let species: Vec<String> = scene
            .particles
            .species
            .iter()
            .map(|s| format!("y_species/{}", s.name))
            .collect();
        for name in &species {
            let ds = series_group
                .dataset(name)
                .map_err(|_| layout(&format!("/series/{name}")))?;
            let (v, _) = read_f64(path, &ds, &format!("/series/{name}"), 1).map_err(bad)?;
            cols.push((name, v));
        }
        let dropped_rows = equalize_series(complete, &mut cols).map_err(bad)?;
        let mut it = cols.into_iter().map(|(_, v)| v);
        let mut next = || it.next().unwrap_or_default();
        let mut series = Series {
            t: next(),
            wall_y: next(),
            y_exp: next(),
            v_y: next(),
            tau: next(),
            p_o: next(),
            p_o_inst: next(),
            y_species: Vec::new(),
        };
        for s in &scene.particles.species {
            series.y_species.push((s.name.clone(), next()));
        }
        let fields = read_field_maps(path, &file).map_err(bad)?;
        // A complete run has its fields, unless it was asked for none (`output.y_bins = 0`).
        if fields.is_none() && complete && scene.output.y_bins > 0 {
            return Err(layout("/fields/v_y in a complete file"));
        }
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
        let config = text
            .parse::<toml::Table>()
            .map_err(|_| bad("the `config` attribute is not valid TOML".into()))?;
        let seed = file
            .attr("seed")
            .and_then(|a| a.read_scalar::<u64>())
            .map_err(|_| layout("the root attribute seed"))?;
        Ok(RunFile {
            initial_state: initial.clone(),
            path: path.to_path_buf(),
            scene,
            complete,
            error: str_attr(&file, "error"),
            series,
            dropped_rows,
            being_written: swmr,
            fields,
            summary,
            config_text: text,
            config,
            seed,
        })
    }

    /// What is at `path`: missing, incomplete (with the reason) or a complete run.
    pub fn status(path: &Path) -> Status {
        if !path.exists() {
            return Status::Missing;
        }
        match RunFile::open(path) {
            Err(e) => Status::Incomplete(e.to_string()),
            Ok(f) if f.being_written => Status::Incomplete(format!(
                "{}: being written by another process (or its writer was killed)",
                path.display()
            )),
            Ok(f) if !f.complete => Status::Incomplete(format!(
                "{}: complete = false (killed or failed run)",
                path.display()
            )),
            Ok(f) => Status::Complete(Box::new(f)),
        }
    }

    /// Change the kinetic-theory constants the analysis uses (`--set theory.KEY=VALUE`), the
    /// run itself as stored: any other key is refused, since the samples were made with it.
    pub fn set_theory(&mut self, sets: &[String]) -> Result<(), String> {
        if sets.is_empty() {
            return Ok(());
        }
        for kv in sets {
            let key = kv.split('=').next().unwrap_or("").trim();
            if !key.starts_with("theory.") {
                return Err(format!(
                    "--set {kv}: only theory.* can change after a run (the samples were made with {key})"
                ));
            }
        }
        self.scene = Scene::from_stored_with(
            &self.config_text,
            Origin::Stored(format!("{}:/config", self.path.display())),
            self.initial_state.as_deref(),
            sets,
        )
        .map_err(|e| e.to_string())?;
        Ok(())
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

    /// The series by name, in the order of [`crate::run::observe::SERIES`].
    pub fn series_columns(&self) -> Vec<(&'static str, &[f64])> {
        let s = &self.series;
        vec![
            ("t", &s.t[..]),
            ("wall_y", &s.wall_y[..]),
            ("y_exp", &s.y_exp[..]),
            ("v_y", &s.v_y[..]),
            ("tau", &s.tau[..]),
            ("p_o", &s.p_o[..]),
            ("p_o_inst", &s.p_o_inst[..]),
        ]
    }

    /// The phase-averaged fields by name (flattened `[phase, y]`), in the order of [`FIELDS`];
    /// empty when the file has none.
    pub fn field_columns(&self) -> Vec<(&'static str, &[f64])> {
        match &self.fields {
            Some(m) => vec![
                ("density", &m.density.values[..]),
                ("v_y", &m.v_y.values[..]),
                ("temperature", &m.temperature.values[..]),
            ],
            None => Vec::new(),
        }
    }

    /// What the command must say about how the file was read (one line each, naming the file):
    /// SWMR-read mode, rows dropped from unequal series. Empty for a whole file read as stored.
    pub fn notes(&self) -> Vec<String> {
        let p = self.path.display();
        let mut notes = Vec::new();
        if self.being_written {
            notes.push(format!(
                "{p}: open for writing by another process (or its writer was killed): read in \
                 SWMR mode as an incomplete file, with the samples flushed so far"
            ));
        }
        if self.dropped_rows > 0 {
            notes.push(format!(
                "{p}: series of unequal length (the run stopped between two series' appends): \
                 dropped the last {} rows of the longer series, kept the {} rows every series has",
                self.dropped_rows,
                self.series.t.len()
            ));
        }
        notes
    }
}

fn read_fields(path: &Path, g: &Group) -> Result<FieldMaps, String> {
    let dataset = |name: &str| {
        g.dataset(name).map_err(|_| {
            format!(
                "not a grainbox run file of this layout (missing /fields/{name}; written by an \
                 older grainbox?)"
            )
        })
    };
    let vec = |name: &str| -> Result<Vec<f64>, String> {
        read_f64(path, &dataset(name)?, &format!("/fields/{name}"), 1).map(|(v, _)| v)
    };
    let phase_edges = vec("phase_edges")?;
    let y_edges = vec("y_edges")?;
    let expected = [
        phase_edges.len().saturating_sub(1),
        y_edges.len().saturating_sub(1),
    ];
    for (name, n) in [
        ("phase_edges", phase_edges.len()),
        ("y_edges", y_edges.len()),
    ] {
        if n < 2 {
            return Err(format!(
                "/fields/{name} has {n} values, fewer than the two edges of one bin"
            ));
        }
    }
    let map = |name: &str| -> Result<Map, String> {
        let full = format!("/fields/{name}");
        let (values, shape) = read_f64(path, &dataset(name)?, &full, 2)?;
        if shape != expected {
            return Err(format!(
                "{full} is {} × {}, expected {} × {} (phase bins × height bins, from \
                 /fields/phase_edges and /fields/y_edges)",
                shape[0], shape[1], expected[0], expected[1]
            ));
        }
        Ok(Map {
            phase_edges: phase_edges.clone(),
            y_edges: y_edges.clone(),
            values,
        })
    };
    let flow = if g.link_exists("flow_vx") {
        let x_edges = vec("x_edges")?;
        if x_edges.len() < 2 {
            return Err(format!(
                "/fields/x_edges has {} values, fewer than the two edges of one bin",
                x_edges.len()
            ));
        }
        let want = [y_edges.len() - 1, x_edges.len().saturating_sub(1)];
        let grid = |name: &str| -> Result<Vec<f64>, String> {
            let full = format!("/fields/{name}");
            let (values, shape) = read_f64(path, &dataset(name)?, &full, 2)?;
            if shape != want {
                return Err(format!(
                    "{full} is {} × {}, expected {} × {} (height bins × x bins, from \
                     /fields/y_edges and /fields/x_edges)",
                    shape[0], shape[1], want[0], want[1]
                ));
            }
            Ok(values)
        };
        Some(FlowMaps {
            v_x: grid("flow_vx")?,
            v_y: grid("flow_vy")?,
            mass: grid("flow_mass")?,
            y_edges: y_edges.clone(),
            x_edges,
        })
    } else {
        None
    };
    Ok(FieldMaps {
        v_y: map("v_y")?,
        temperature: map("temperature")?,
        density: map("density")?,
        flow,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn cols(lens: &[usize]) -> Vec<(&'static str, Vec<f64>)> {
        REQUIRED_SERIES
            .iter()
            .zip(lens)
            .map(|(n, &k)| (*n, (0..k).map(|i| i as f64).collect()))
            .collect()
    }

    #[test]
    fn unequal_series_are_refused_when_complete_and_cut_when_not() {
        let mut equal = cols(&[5; 7]);
        assert_eq!(equalize_series(true, &mut equal), Ok(0));
        assert_eq!(equalize_series(false, &mut equal), Ok(0));

        let lens = [9, 9, 9, 9, 9, 6, 7];
        let e = equalize_series(true, &mut cols(&lens)).unwrap_err();
        assert!(e.contains("/series/t has 9 rows, /series/p_o has 6"), "{e}");
        let mut c = cols(&lens);
        assert_eq!(equalize_series(false, &mut c), Ok(3));
        assert!(c.iter().all(|(_, v)| v == &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]));
        assert_eq!(equalize_series(false, &mut []), Ok(0));
    }

    #[test]
    fn datasets_are_checked_before_they_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.h5");
        {
            let f = File::create(&p).unwrap();
            f.new_dataset::<f64>()
                .shape([3])
                .create("ok")
                .unwrap()
                .write_raw(&[1.0, 2.0, 3.0])
                .unwrap();
            f.new_dataset::<f32>()
                .shape([2])
                .create("narrow")
                .unwrap()
                .write_raw(&[0.5f32, 1.5])
                .unwrap();
            f.new_dataset::<u8>().shape([2]).create("bytes").unwrap();
            f.new_dataset::<f64>()
                .shape([2, 2])
                .create("square")
                .unwrap();
            f.new_dataset::<f64>()
                .shape([1usize << 40])
                .chunk(1024)
                .create("huge")
                .unwrap();
            f.close().unwrap();
        }
        let f = File::open(&p).unwrap();
        let read = |name: &str, ndim| read_f64(&p, &f.dataset(name).unwrap(), name, ndim);
        assert_eq!(read("ok", 1).unwrap(), (vec![1.0, 2.0, 3.0], vec![3]));
        assert_eq!(read("narrow", 1).unwrap().0, vec![0.5, 1.5]);
        assert!(read("ok", 2)
            .unwrap_err()
            .contains("ok is 1-D (3), expected 2-D"));
        assert!(read("square", 1)
            .unwrap_err()
            .contains("square is 2-D (2 × 2), expected 1-D"));
        assert!(read("bytes", 1)
            .unwrap_err()
            .contains("bytes holds uint8 values"));
        let e = read("huge", 1).unwrap_err();
        assert!(
            e.contains(&format!(
                "huge claims {} values ({} bytes), more than the file could hold",
                1u64 << 40,
                8u64 << 40
            )),
            "{e}"
        );
    }

    #[test]
    fn hdf5_errors_are_one_line() {
        assert_eq!(one_line(&"  \nfirst   line\n second"), "first line");
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("text.h5");
        std::fs::write(&p, "not HDF5").unwrap();
        let e = open_hdf5(&p).err().unwrap();
        assert!(!e.contains('\n'), "{e}");
    }
}
