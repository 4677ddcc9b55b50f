//! HDF5 output (design.md §5) through the HDF5 C library. The only module that knows HDF5.
//!
//! Layout: `/series/<name>` 1-D, appended one cycle at a time and flushed after each block, so a
//! killed run leaves a readable file holding every flushed sample; `/fields/{density, v_y,
//! temperature}` `[phase_bins, y_bins]` with `/fields/{y_edges, phase_edges}` (with
//! `output.y_bins = 0` the `/fields` group holds only a `description` attribute); `/summary`
//! attributes; root attributes with the provenance and `complete`, written true last. Every
//! dataset has a `units` attribute. The file format is bounded to HDF5 1.8 so any HDF5 ≥ 1.8
//! tool (h5dump, h5py, MATLAB, ...) reads it.

use std::path::{Path, PathBuf};

use hdf5::file::LibraryVersion;
use hdf5::types::VarLenUnicode;
use hdf5::{Dataset, File, Group, H5Type, Location};

use crate::config::Scene;
use crate::observe::{Bins, FieldValues, Sample, SERIES};
use crate::protocol::{Sink, Summary};

/// Writes one run's HDF5 file as the run goes.
pub struct H5Writer {
    file: File,
    path: PathBuf,
    series: Vec<Dataset>,
    rows: usize,
    width: f64,
}

/// Seconds since 1970-01-01 UTC (0 if the clock is before it).
fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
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
    /// Create (or truncate) `path` and write the provenance; `complete` starts false.
    pub fn create(path: &Path, scene: &Scene) -> Result<H5Writer, String> {
        let file = File::with_options()
            .with_fapl(|p| p.libver_bounds(LibraryVersion::Earliest, LibraryVersion::V18))
            .create(path)
            .map_err(|e| err(e, "cannot create HDF5 file", path))?;
        let mut w = H5Writer {
            file,
            path: path.to_path_buf(),
            series: Vec::new(),
            rows: 0,
            width: scene.geometry.width,
        };
        w.init(scene).map_err(|e| err(e, "cannot write", path))?;
        Ok(w)
    }

    fn init(&mut self, scene: &Scene) -> hdf5::Result<()> {
        let f = &self.file;
        str_attr(f, "config", &scene.effective_toml)?;
        scalar_attr(f, "seed", scene.run.seed)?;
        str_attr(f, "version", crate::VERSION)?;
        str_attr(f, "git_rev", crate::GIT_REV.unwrap_or("unknown"))?;
        str_attr(f, "units", "CGS: cm, g, s, dyn")?;
        scalar_attr(f, "start_unix_time", unix_now())?;
        scalar_attr(f, "complete", false)?;
        let g = f.create_group("series")?;
        for (name, units) in SERIES {
            let ds = g
                .new_dataset::<f64>()
                .chunk(scene.run.samples_per_cycle.clamp(64, 4096) as usize)
                .shape(0..)
                .create(name)?;
            str_attr(&ds, "units", units)?;
            self.series.push(ds);
        }
        f.create_group("fields")?;
        f.create_group("summary")?;
        f.flush()
    }

    /// Path of the file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write the fields, the summary and the run attributes, then mark the file complete.
    pub fn finish(
        self,
        fields: &FieldValues,
        bins: &Bins,
        phase_edges: &[f64],
        summary: &Summary,
        steps: u64,
        wall_seconds: f64,
    ) -> Result<(), String> {
        let path = self.path.clone();
        self.finish_inner(fields, bins, phase_edges, summary, steps, wall_seconds)
            .map_err(|e| err(e, "cannot write", &path))
    }

    fn finish_inner(
        self,
        fields: &FieldValues,
        bins: &Bins,
        phase_edges: &[f64],
        summary: &Summary,
        steps: u64,
        wall_seconds: f64,
    ) -> hdf5::Result<()> {
        let f = &self.file;
        let g = f.group("fields")?;
        if bins.n == 0 {
            // output.y_bins = 0: no fields were binned; the group stays, empty but for this.
            str_attr(
                &g,
                "description",
                "output.y_bins = 0: no phase-averaged fields (tau is taken about the whole \
                 bed's mean velocity)",
            )?;
            return self.finish_summary(summary, steps, wall_seconds);
        }
        let shape = [phase_edges.len() - 1, bins.n];
        fixed(&g, "density", &shape, &fields.density, "1 (area fraction)")?;
        fixed(&g, "v_y", &shape, &fields.v_y, "cm/s")?;
        fixed(&g, "temperature", &shape, &fields.temperature, "cm^2/s^2")?;
        let edges = bins.edges();
        fixed(&g, "y_edges", &[edges.len()], &edges, "cm")?;
        fixed(&g, "phase_edges", &[phase_edges.len()], phase_edges, "rad")?;
        str_attr(
            &g,
            "description",
            "phase-averaged over the measured cycles; axis 0 = phase bin, axis 1 = height bin; \
             temperature T = <|v-u|^2> (both components, u = slab mean velocity), mass-weighted",
        )?;
        self.finish_summary(summary, steps, wall_seconds)
    }

    /// The summary and run attributes, then `complete = true`, and close.
    fn finish_summary(self, summary: &Summary, steps: u64, wall_seconds: f64) -> hdf5::Result<()> {
        let f = &self.file;
        let s = f.group("summary")?;
        for (name, mean, std) in &summary.stats {
            scalar_attr(&s, &format!("{name}_mean"), *mean)?;
            scalar_attr(&s, &format!("{name}_std"), *std)?;
        }
        scalar_attr(&s, "y_rest", summary.y_rest)?;
        scalar_attr(&s, "total_mass", summary.total_mass)?;
        scalar_attr(&s, "weight_per_width", summary.weight_per_width)?;
        scalar_attr(&s, "gamma", summary.gamma)?;
        str_attr(
            &s,
            "units",
            "y_exp: cm; v_y: cm/s; tau: cm^2/s^2; p_o, p_o_inst, weight_per_width: dyn/cm; \
             y_rest: cm; total_mass: g; gamma: 1",
        )?;
        scalar_attr(f, "steps", steps)?;
        scalar_attr(f, "wall_seconds", wall_seconds)?;
        scalar_attr(f, "end_unix_time", unix_now())?;
        scalar_attr(f, "width", self.width)?;
        f.flush()?;
        scalar_attr(f, "complete", true)?;
        f.flush()?;
        self.file.close()
    }
}

impl H5Writer {
    /// The run failed: record why in the `error` attribute, flush, and leave `complete = false`.
    pub fn abort(self, message: &str) -> Result<(), String> {
        let path = self.path.clone();
        (|| -> hdf5::Result<()> {
            str_attr(&self.file, "error", message)?;
            self.file.flush()
        })()
        .map_err(|e| err(e, "cannot write", &path))
    }
}

impl Sink for H5Writer {
    fn start(&mut self, y_rest: f64, _bins: &Bins, _phase_bins: usize) -> Result<(), String> {
        let path = self.path.clone();
        (|| -> hdf5::Result<()> {
            let s = self.file.group("summary")?;
            scalar_attr(&s, "y_rest", y_rest)?;
            self.file.flush()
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
            // Flush after every block: an unflushed HDF5 file may be unreadable after a kill.
            self.file.flush()
        })()
        .map_err(|e| err(e, "cannot append samples", &path))?;
        self.rows = b;
        Ok(())
    }
}
