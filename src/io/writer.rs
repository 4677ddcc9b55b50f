//! Writing run files through the HDF5 C library: a run's file ([`H5Writer`]) and the
//! `/analysis` group ([`write_analysis`]).
//!
//! Layout: `/series/<name>` 1-D, appended one cycle at a time and flushed after each block, so a
//! killed run leaves a readable file holding every flushed sample; `/fields/{density, v_y,
//! temperature}` `[phase_bins, y_bins]` with `/fields/{y_edges, phase_edges}` (with
//! `output.y_bins = 0` the `/fields` group holds only a `description` attribute); `/summary`
//! attributes; root attributes with the provenance and `complete`, written true last. Every
//! dataset has a `units` attribute. The file format is HDF5 1.10's (SWMR needs it), which any
//! HDF5 ≥ 1.10 tool (h5dump, h5py, MATLAB, ...) reads. Files are written under a temporary name
//! and renamed into place when whole ([`crate::io::publish`]).

use std::path::{Path, PathBuf};

use hdf5::file::{FileAccessBuilder, FileCloseDegree, LibraryVersion};
use hdf5::types::VarLenUnicode;
use hdf5::{Dataset, File, Group, H5Type, Location};

use crate::run::observe::{Bins, FieldValues, Sample, SERIES, SERIES_DESCRIPTIONS};
use crate::run::protocol::{Sink, Summary};
use crate::run::snapshot::{Disks, Frame};
use crate::scene::config::Scene;

/// Writes one run's HDF5 file as the run goes: `<output>.part` (see [`crate::io::publish`]), in
/// HDF5's single-writer/multiple-reader mode once the samples start, renamed to `<output>` by
/// [`H5Writer::finish`] after its last write and close succeeded. The caller holds the output's
/// [`crate::io::publish::OutputLock`].
pub struct H5Writer {
    /// Open until finished or aborted; `None` after a close.
    file: Option<File>,
    /// The file being written, `<dest>.part`.
    path: PathBuf,
    /// Where the complete file goes.
    dest: PathBuf,
    series: Vec<Dataset>,
    /// `/series/y_species/<name>`, one per species of a mixture (none of one kind).
    species: Vec<Dataset>,
    /// The H5MD snapshot datasets (`output.snapshot_*`), when frames are taken.
    snapshots: Option<crate::io::h5md::Snapshots>,
    rows: usize,
    width: f64,
}

/// Seconds since 1970-01-01 UTC (0 if the clock is before it).
fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// How every grainbox file is opened for writing. The 1.10 format (superblock 3) is what SWMR
/// needs; any HDF5 from 1.10 (2016) on reads it. No sieve buffer: raw data goes to the file in
/// the write call itself, so a failed write fails that call instead of a later close whose
/// error nobody sees. `Semi` close: closing a file with an object still open is an error rather
/// than a close deferred to that object's drop, where a failed final write would be lost.
pub(crate) fn write_access(p: &mut FileAccessBuilder) -> &mut FileAccessBuilder {
    p.libver_bounds(LibraryVersion::V110, LibraryVersion::V110)
        .sieve_buf_size(0)
        .fclose_degree(FileCloseDegree::Semi)
}

fn err(e: impl std::fmt::Display, what: &str, path: &Path) -> String {
    // The HDF5 library's messages can span lines (a ctime() stamp ends in '\n'); ours are one.
    let e = e.to_string();
    let e = e.split_whitespace().collect::<Vec<_>>().join(" ");
    format!("{}: {what}: {e}", path.display())
}

/// Write (create) a scalar string attribute; a string HDF5 cannot hold becomes `<not representable>`.
pub(crate) fn str_attr(loc: &Location, name: &str, value: &str) -> hdf5::Result<()> {
    let v: VarLenUnicode = value
        .parse()
        .unwrap_or_else(|_| "<not representable>".parse().unwrap_or_default());
    loc.new_attr::<VarLenUnicode>()
        .shape(())
        .create(name)?
        .write_scalar(&v)
}

/// Write a scalar attribute, replacing an existing one of that name.
pub(crate) fn scalar_attr<T: H5Type>(loc: &Location, name: &str, value: T) -> hdf5::Result<()> {
    // Attributes may be rewritten (e.g. `complete`), so replace an existing one.
    if loc.attr(name).is_ok() {
        loc.delete_attr(name)?;
    }
    loc.new_attr::<T>()
        .shape(())
        .create(name)?
        .write_scalar(&value)
}

fn fixed(
    group: &Group,
    name: &str,
    shape: &[usize],
    data: &[f64],
    units: &str,
) -> hdf5::Result<()> {
    let ds = group.new_dataset::<f64>().shape(shape).create(name)?;
    ds.write_raw(data)?;
    str_attr(&ds, "units", units)
}

impl H5Writer {
    /// Create (or truncate) the in-progress file `<dest>.part` and write the provenance;
    /// `complete` starts false. `dest` itself is not touched until [`H5Writer::finish`].
    pub fn create(dest: &Path, scene: &Scene) -> Result<H5Writer, String> {
        let path = crate::io::publish::part_path(dest);
        // Under the output's lock the temporary file is ours: one that could not be set up
        // holds nothing and goes.
        let gone = |e: String| {
            let _ = std::fs::remove_file(crate::io::publish::part_path(dest));
            e
        };
        let file = File::with_options()
            .with_fapl(write_access)
            .create(&path)
            .map_err(|e| gone(err(e, "cannot create HDF5 file", &path)))?;
        let mut w = H5Writer {
            file: Some(file),
            path: path.clone(),
            dest: dest.to_path_buf(),
            series: Vec::new(),
            species: Vec::new(),
            snapshots: None,
            rows: 0,
            width: scene.geometry.width,
        };
        if let Err(e) = w.init(scene) {
            let e = err(e, "cannot write", &w.path);
            let _ = w.close();
            return Err(gone(e));
        }
        Ok(w)
    }

    fn file(&self) -> hdf5::Result<&File> {
        self.file
            .as_ref()
            .ok_or_else(|| hdf5::Error::from("the file was already closed after an error"))
    }

    fn init(&mut self, scene: &Scene) -> hdf5::Result<()> {
        let f = self.file()?;
        str_attr(f, "config", &scene.effective_toml)?;
        if let Some(state) = &scene.particles.initial {
            // The state the run started from, beside the config that names its file: the file
            // may move or change, the run file still describes its run.
            let text = crate::scene::initial::to_csv(state, "particles.initial of this run");
            str_attr(f, "initial_state", &text)?;
        }
        scalar_attr(f, "seed", scene.run.seed)?;
        str_attr(f, "version", crate::VERSION)?;
        str_attr(f, "git_rev", crate::GIT_REV.unwrap_or("unknown"))?;
        str_attr(f, "units", "CGS: cm, g, s, dyn")?;
        scalar_attr(f, "start_unix_time", unix_now())?;
        scalar_attr(f, "complete", false)?;
        let g = f.create_group("series")?;
        let mut series = Vec::new();
        for ((name, units), what) in SERIES.into_iter().zip(SERIES_DESCRIPTIONS) {
            let ds = g
                .new_dataset::<f64>()
                .chunk(scene.run.samples_per_cycle.clamp(64, 4096) as usize)
                .shape(0..)
                .create(name)?;
            str_attr(&ds, "units", units)?;
            str_attr(&ds, "description", what)?;
            series.push(ds);
        }
        let mut species = Vec::new();
        if !scene.particles.species.is_empty() {
            let y = g.create_group("y_species")?;
            str_attr(
                &y,
                "description",
                "each species' centre-of-mass height above the bottom plate's current position \
                 y_b(t), one dataset per [[particles.species]] named by its name, at the times \
                 of t",
            )?;
            for s in &scene.particles.species {
                let ds = y
                    .new_dataset::<f64>()
                    .chunk(scene.run.samples_per_cycle.clamp(64, 4096) as usize)
                    .shape(0..)
                    .create(s.name.as_str())?;
                str_attr(&ds, "units", "cm")?;
                str_attr(
                    &ds,
                    "description",
                    &format!(
                        "centre-of-mass height of the {} disks of species {} above the bottom plate",
                        s.count, s.name
                    ),
                )?;
                scalar_attr(&ds, "count", s.count as u64)?;
                scalar_attr(&ds, "density", s.density)?;
                species.push(ds);
            }
        }
        f.create_group("fields")?;
        f.create_group("summary")?;
        // SWMR allows no new objects: the snapshots' datasets exist, empty, from the start.
        let snapshots = if scene.output.snapshots.on() {
            Some(crate::io::h5md::Snapshots::create(f, scene)?)
        } else {
            None
        };
        f.flush()?;
        self.series = series;
        self.species = species;
        self.snapshots = snapshots;
        Ok(())
    }

    /// Path of the file being written (`<output>.part`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Close the file, checking the close: every object first, so that the file's own close is
    /// the real one and its error is ours.
    fn close(&mut self) -> hdf5::Result<()> {
        self.series.clear();
        self.species.clear();
        self.snapshots = None;
        match self.file.take() {
            Some(f) => f.close(),
            None => Ok(()),
        }
    }

    /// Reopen the closed file for the last writes (fields, summary, `complete`), outside SWMR:
    /// SWMR allows no new objects or attributes.
    fn reopen(&mut self) -> hdf5::Result<&File> {
        self.close()?;
        self.file = Some(
            File::with_options()
                .with_fapl(write_access)
                .open_rw(&self.path)?,
        );
        self.file()
    }

    /// Write the fields, the summary and the run attributes, then mark the file complete, close
    /// it and rename it to the output path. Any failure: one line, and the file left behind
    /// (`<output>.part`) says `complete = false`.
    pub fn finish(
        mut self,
        fields: &FieldValues,
        bins: &Bins,
        phase_edges: &[f64],
        summary: &Summary,
        steps: u64,
        wall_seconds: f64,
    ) -> Result<(), String> {
        let r = self
            .finish_inner(fields, bins, phase_edges, summary, steps, wall_seconds)
            .map_err(|e| err(e, "cannot write", &self.path))
            .and_then(|_| crate::io::publish::publish(&self.path, &self.dest));
        if let Err(e) = r {
            return Err(self.mark_failed(&e));
        }
        Ok(())
    }

    fn finish_inner(
        &mut self,
        fields: &FieldValues,
        bins: &Bins,
        phase_edges: &[f64],
        summary: &Summary,
        steps: u64,
        wall_seconds: f64,
    ) -> hdf5::Result<()> {
        let width = self.width;
        if let Some(s) = self.snapshots.as_mut() {
            s.write()?;
        }
        let f = self.reopen()?;
        let g = f.group("fields")?;
        if bins.n == 0 {
            // output.y_bins = 0: no fields were binned; the group stays, empty but for this.
            str_attr(
                &g,
                "description",
                "output.y_bins = 0: no phase-averaged fields (tau is taken about the whole \
                 bed's mean velocity)",
            )?;
        } else {
            let shape = [phase_edges.len() - 1, bins.n];
            fixed(&g, "density", &shape, &fields.density, "1 (area fraction)")?;
            fixed(&g, "v_y", &shape, &fields.v_y, "cm/s")?;
            fixed(&g, "temperature", &shape, &fields.temperature, "cm^2/s^2")?;
            let edges = bins.edges();
            fixed(&g, "y_edges", &[edges.len()], &edges, "cm")?;
            fixed(&g, "phase_edges", &[phase_edges.len()], phase_edges, "rad")?;
            if let Some(flow) = &fields.flow {
                let shape = [bins.n, flow.x_edges.len() - 1];
                fixed(&g, "flow_vx", &shape, &flow.v_x, "cm/s")?;
                fixed(&g, "flow_vy", &shape, &flow.v_y, "cm/s")?;
                fixed(&g, "flow_mass", &shape, &flow.mass, "g")?;
                fixed(&g, "x_edges", &[flow.x_edges.len()], &flow.x_edges, "cm")?;
                str_attr(
                    &g,
                    "flow_description",
                    "time-mean flow over every measured sample (all phases): axis 0 = height \
                     bin (y_edges), axis 1 = x bin (x_edges); flow_vx, flow_vy mass-weighted \
                     mean velocities, flow_mass the mean mass in the cell",
                )?;
            }
            str_attr(
                &g,
                "description",
                "phase-averaged over the measured cycles; axis 0 = phase bin, axis 1 = height \
                 bin; temperature T = <|v-u|^2> (both components, u = slab mean velocity), \
                 mass-weighted",
            )?;
        }
        drop(g);
        let s = f.group("summary")?;
        for (name, mean, std) in &summary.stats {
            scalar_attr(&s, &format!("{name}_mean"), *mean)?;
            scalar_attr(&s, &format!("{name}_std"), *std)?;
        }
        scalar_attr(&s, "y_rest", summary.y_rest)?;
        scalar_attr(&s, "total_mass", summary.total_mass)?;
        scalar_attr(&s, "weight_per_width", summary.weight_per_width)?;
        // Γ = A ω²/g under a name that cannot be read as γ_n or theory.gamma.
        scalar_attr(&s, "drive_Gamma", summary.gamma)?;
        str_attr(
            &s,
            "units",
            "y_exp: cm; v_y: cm/s; tau: cm^2/s^2; p_o, p_o_inst, weight_per_width: dyn/cm; \
             y_rest: cm; total_mass: g; drive_Gamma: 1 (the drive's peak acceleration A w^2 / g)",
        )?;
        drop(s);
        scalar_attr(f, "steps", steps)?;
        scalar_attr(f, "wall_seconds", wall_seconds)?;
        scalar_attr(f, "end_unix_time", unix_now())?;
        scalar_attr(f, "width", width)?;
        // Everything else is on disk before `complete` is set, and `complete` is on disk (the
        // close succeeded) before the file is renamed to its final path.
        f.flush()?;
        scalar_attr(f, "complete", true)?;
        f.flush()?;
        self.close()
    }

    /// After a failure: close what is open, then reopen the file and record the failure, so that
    /// whatever reached the disk before says `complete = false`. Returns the message to print.
    fn mark_failed(&mut self, message: &str) -> String {
        // Keep the frames taken (best effort: the failure may be the file's).
        if let Some(s) = self.snapshots.as_mut() {
            let _ = s.write();
        }
        let _ = self.close();
        let marked = (|| -> hdf5::Result<()> {
            let f = File::with_options()
                .with_fapl(write_access)
                .open_rw(&self.path)?;
            scalar_attr(&f, "complete", false)?;
            if f.attr("error").is_ok() {
                f.delete_attr("error")?;
            }
            str_attr(&f, "error", message)?;
            f.flush()?;
            f.close()
        })();
        match marked {
            Ok(()) => format!(
                "{message} ({} is left with complete = false)",
                self.path.display()
            ),
            Err(e) => {
                let e = e
                    .to_string()
                    .split_whitespace()
                    .collect::<Vec<_>>()
                    .join(" ");
                // Nothing can be written into it: a file that would still read as complete must
                // not be left to be taken for a result; any other keeps what it holds.
                let says_complete = File::open(&self.path)
                    .and_then(|f| f.attr("complete")?.read_scalar::<bool>())
                    .unwrap_or(false);
                if says_complete {
                    let _ = std::fs::remove_file(&self.path);
                    format!(
                        "{message}; {} could not be marked complete = false ({e}) and was removed",
                        self.path.display()
                    )
                } else {
                    format!(
                        "{message} ({} is left with complete = false; recording the error in it failed: {e})",
                        self.path.display()
                    )
                }
            }
        }
    }

    /// The run failed: record why in the `error` attribute and leave `complete = false`.
    /// Returns the line to print.
    pub fn abort(mut self, message: &str) -> String {
        self.mark_failed(message)
    }
}

impl Sink for H5Writer {
    fn start(&mut self, y_rest: f64, _bins: &Bins, _phase_bins: usize) -> Result<(), String> {
        let path = self.path.clone();
        (|| -> hdf5::Result<()> {
            let f = self.file()?;
            let s = f.group("summary")?;
            scalar_attr(&s, "y_rest", y_rest)?;
            drop(s);
            f.flush()?;
            // From here on only the series grow: readers may follow the run (SWMR). Nothing is
            // sampled before this point, so there is nothing to watch earlier.
            f.start_swmr()?;
            Ok(())
        })()
        .map_err(|e| err(e, "cannot write", &path))
    }

    fn samples(&mut self, block: &[Sample]) -> Result<(), String> {
        let path = self.path.clone();
        let (a, b) = (self.rows, self.rows + block.len());
        (|| -> hdf5::Result<()> {
            let mut col = vec![0.0; block.len()];
            for (c, ds) in self.series.iter().enumerate() {
                for (k, s) in block.iter().enumerate() {
                    col[k] = s.values()[c];
                }
                ds.resize(b)?;
                ds.write_slice(&col[..], a..b)?;
            }
            if let Some(s) = self.snapshots.as_mut() {
                s.write()?;
            }
            // Flush after every block: SWMR readers see whole cycles, and a kill leaves them.
            self.file()?.flush()
        })()
        .map_err(|e| err(e, "cannot append samples", &path))?;
        self.rows = b;
        Ok(())
    }

    fn heights(&mut self, block: &[f64]) -> Result<(), String> {
        let path = self.path.clone();
        let k = self.species.len();
        if k == 0 {
            return Ok(());
        }
        let rows = block.len() / k;
        let (a, b) = (self.rows, self.rows + rows);
        (|| -> hdf5::Result<()> {
            let mut col = vec![0.0; rows];
            for (c, ds) in self.species.iter().enumerate() {
                for (r, x) in col.iter_mut().enumerate() {
                    *x = block[r * k + c];
                }
                ds.resize(b)?;
                ds.write_slice(&col[..], a..b)?;
            }
            Ok(())
        })()
        .map_err(|e| err(e, "cannot append species heights", &path))
    }

    fn frames(&mut self, disks: &Disks, block: &[Frame]) -> Result<(), String> {
        let path = self.path.clone();
        (|| -> hdf5::Result<()> {
            let s = self.snapshots.as_mut().ok_or_else(|| {
                hdf5::Error::from("frames for a run whose scene takes no snapshots")
            })?;
            if s.push(disks, block) {
                s.write()?;
                self.file()?.flush()?;
            }
            Ok(())
        })()
        .map_err(|e| err(e, "cannot append snapshots", &path))
    }
}

/// Why `/analysis` was not stored by [`write_analysis`].
#[derive(Debug)]
pub enum StoreError {
    /// A live process is writing this run (its lock is held): the file is not ours to change.
    Busy(crate::io::publish::LockError),
    /// Reading, writing or renaming failed; the file is unchanged.
    Failed(String),
}

impl std::fmt::Display for StoreError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StoreError::Busy(e) => write!(f, "{e}"),
            StoreError::Failed(e) => write!(f, "{e}"),
        }
    }
}

/// The output path whose lock guards `file`: a run's in-progress `<out>.part` belongs to `<out>`.
fn guarded_output(file: &Path) -> PathBuf {
    match file.to_str().and_then(|s| s.strip_suffix(".part")) {
        Some(stem) if !stem.is_empty() => PathBuf::from(stem),
        _ => file.to_path_buf(),
    }
}

/// Open `path` for writing; a file whose writer died in SWMR mode still carries HDF5's
/// "open for writing" flags, which refuse a plain open: those are cleared (as `h5clear -s`
/// does). Used only on a private copy.
fn open_rw_clearing(path: &Path) -> hdf5::Result<File> {
    fn access(p: &mut FileAccessBuilder) -> &mut FileAccessBuilder {
        // Earliest..V110: a file of the older 1.8 layout stays readable by what read it before.
        write_access(p).libver_bounds(LibraryVersion::Earliest, LibraryVersion::V110)
    }
    match File::with_options().with_fapl(access).open_rw(path) {
        Ok(f) => Ok(f),
        Err(first) => {
            let mut builder = FileAccessBuilder::new();
            let fapl = access(&mut builder).finish()?;
            let name = c"clear_status_flags";
            let mut yes: u8 = 1;
            // SAFETY: H5Pset copies the registered size (one hbool_t byte) from `yes`; the
            // property exists in every 1.10+ file-access list (h5clear uses it).
            let set = unsafe {
                hdf5_sys::h5p::H5Pset(fapl.id(), name.as_ptr(), std::ptr::addr_of_mut!(yes).cast())
            };
            if set < 0 {
                return Err(first);
            }
            let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes())
                .map_err(|_| first.clone())?;
            // SAFETY: a valid NUL-terminated path and a valid property list.
            let id = unsafe {
                hdf5_sys::h5f::H5Fopen(c.as_ptr(), hdf5_sys::h5f::H5F_ACC_RDWR, fapl.id())
            };
            if id < 0 {
                return Err(first);
            }
            // SAFETY: `id` is a file identifier just returned by H5Fopen, owned from here on.
            unsafe { hdf5::from_id::<File>(id) }
        }
    }
}

/// Replace `/analysis` in `path` with `record` (re-running gives the same group, not a second
/// one), without ever changing `path` in place: under the output's lock, the file is copied to
/// `<path>.analyze.part`, the group written there, the copy closed and checked, then renamed over
/// `path`. A kill or a failed write at any point leaves `path` as it was.
pub fn write_analysis(
    path: &Path,
    record: &crate::io::runfile::AnalysisRecord,
) -> Result<(), StoreError> {
    let _lock =
        crate::io::publish::OutputLock::acquire(&guarded_output(path)).map_err(|e| match e {
            crate::io::publish::LockError::Held { .. } => StoreError::Busy(e),
            e => StoreError::Failed(e.to_string()),
        })?;
    let tmp = crate::io::publish::with_suffix(path, ".analyze.part");
    let fail = |e: String| {
        let _ = std::fs::remove_file(&tmp);
        StoreError::Failed(e)
    };
    std::fs::copy(path, &tmp).map_err(|e| {
        fail(format!(
            "{}: cannot copy to {}: {e}",
            path.display(),
            tmp.display()
        ))
    })?;
    let write = || -> hdf5::Result<()> {
        let file = open_rw_clearing(&tmp)?;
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
            str_attr(&ds, "units", units)?;
        }
        for (name, value, units) in &record.scalars {
            scalar_attr(&g, name, *value)?;
            str_attr(&g, &format!("{name}_units"), units)?;
        }
        for (name, text) in &record.notes {
            str_attr(&g, name, text)?;
        }
        str_attr(&g, "version", crate::VERSION)?;
        drop(g);
        file.flush()?;
        file.close()
    };
    write().map_err(|e| fail(err(e, "cannot write /analysis", path)))?;
    crate::io::publish::publish(&tmp, path).map_err(fail)
}
