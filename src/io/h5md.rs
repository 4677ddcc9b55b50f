//! Particle snapshots inside the run file, in the H5MD 1.1 layout (docs/output.md "Snapshots";
//! the specification: <https://www.nongnu.org/h5md/h5md.html>), so that any H5MD reader
//! (pyh5md, VMD's and OVITO's H5MD plug-ins, MDAnalysis) finds them without knowing grainbox:
//!
//! * `/h5md`: `version = [1, 1]`; `author` (`name`: the user who ran it), `creator` (`name =
//!   grainbox`, `version`);
//! * `/particles/disks/box`: `dimension = 2`, `boundary = ["periodic", "none"]`, `edges = [W, H]`
//!   (cm; H the plate separation, which does not change: the plates move together);
//! * `/particles/disks/{position, velocity}` `[frame, disk, 2]` and `angular_velocity` `[frame,
//!   disk]` (H5MD allows elements of its own), each a time-dependent element with `step`, `time`
//!   and `value`; `velocity` and `angular_velocity` share `position`'s `step` and `time` (hard
//!   links, as H5MD allows);
//! * `/particles/disks/{radius, mass, id}` `[disk]`, time-independent; with
//!   `[[particles.species]]`, `species` `[disk]` too (H5MD's integer species, 0-based in the
//!   order of the tables; attribute `names`);
//! * `/observables/{bottom_plate, top_plate}` (cm) and `drive_phase` (rad) `[frame]`, sharing
//!   the same `step` and `time`.
//!
//! Every value carries its `unit` (H5MD's attribute; CGS). Positions are wrapped into [0, W) in
//! x; y is the lab frame (the plate at rest is y = 0). Disk `i` is the same disk in every frame.
//! The datasets are created before the file enters SWMR mode (which allows no new objects) and
//! grow by the frames taken in each cycle ([`Snapshots::push`], [`Snapshots::write`]), written
//! and flushed with the series' block of that cycle.

use hdf5::types::VarLenUnicode;
use hdf5::{Dataset, File, Group, H5Type};

use crate::io::writer::str_attr;
use crate::run::snapshot::{Disks, Frame};
use crate::scene::config::Scene;

/// The particles group's name under `/particles`.
pub const GROUP: &str = "disks";

/// The growing datasets of one run's snapshots.
pub struct Snapshots {
    step: Dataset,
    time: Dataset,
    position: Dataset,
    velocity: Dataset,
    spin: Dataset,
    plates: [Dataset; 3],
    fixed: [Dataset; 2],
    id: Dataset,
    count: usize,
    height: f64,
    frames: usize,
    /// Frames handed over and not yet written (see [`Snapshots::push`]).
    pending: Vec<Frame>,
    disks: Option<Disks>,
    written_at: std::time::Instant,
}

/// Longest wall time frames wait for the series' next flush before they are written and flushed
/// on their own (the warm-up has no series), s.
const PENDING_SECONDS: f64 = 1.0;

fn unit(ds: &Dataset, u: &str) -> hdf5::Result<()> {
    str_attr(ds, "unit", u)
}

/// The name of the user running this process, from the password database (a job started by
/// cron or a batch system may have neither `USER` nor `LOGNAME`).
fn login_name() -> Option<String> {
    // SAFETY: getpwuid returns null or a pointer to a static record, read here at once; the
    // name is a NUL-terminated string inside it.
    unsafe {
        let pw = libc::getpwuid(libc::getuid());
        if pw.is_null() || (*pw).pw_name.is_null() {
            return None;
        }
        std::ffi::CStr::from_ptr((*pw).pw_name)
            .to_str()
            .ok()
            .map(str::to_string)
    }
}

/// Bytes per chunk the frames are grouped into: small enough that reading one frame reads little
/// more, large enough that appending a frame rarely allocates a chunk or touches the chunk index
/// (with one frame a chunk, the index work was most of a frame's cost).
const CHUNK_BYTES: usize = 64 * 1024;

/// An empty dataset growing along its first axis, as many frames a chunk as fit [`CHUNK_BYTES`].
fn growing<T: H5Type>(g: &Group, name: &str, rest: &[usize]) -> hdf5::Result<Dataset> {
    let shape: Vec<hdf5::Extent> = std::iter::once(hdf5::Extent::resizable(0))
        .chain(rest.iter().map(|&n| hdf5::Extent::fixed(n)))
        .collect();
    let row = std::mem::size_of::<T>() * rest.iter().product::<usize>();
    let rows = (CHUNK_BYTES / row.max(1)).clamp(1, 256);
    let chunk: Vec<usize> = std::iter::once(rows).chain(rest.iter().copied()).collect();
    g.new_dataset::<T>().shape(shape).chunk(chunk).create(name)
}

impl Snapshots {
    /// Create the H5MD groups and empty datasets of `scene`'s snapshots in `f`.
    pub fn create(f: &File, scene: &Scene) -> hdf5::Result<Snapshots> {
        let n = scene.particles.count;
        let h5md = f.create_group("h5md")?;
        h5md.new_attr::<i32>()
            .shape([2])
            .create("version")?
            .write(&[1, 1])?;
        let author = h5md.create_group("author")?;
        let user = std::env::var("USER")
            .or_else(|_| std::env::var("LOGNAME"))
            .ok()
            .filter(|u| !u.is_empty())
            .or_else(login_name)
            .unwrap_or_else(|| "unknown".into());
        str_attr(&author, "name", &user)?;
        let creator = h5md.create_group("creator")?;
        str_attr(&creator, "name", "grainbox")?;
        str_attr(&creator, "version", crate::VERSION)?;

        let disks = f.create_group("particles")?.create_group(GROUP)?;
        let b = disks.create_group("box")?;
        b.new_attr::<i32>()
            .shape(())
            .create("dimension")?
            .write_scalar(&2)?;
        // H5MD's boundary per axis: x periodic unless the box has sidewalls.
        let x = match scene.geometry.sidewalls {
            crate::model::wall::Sidewalls::None => "periodic",
            _ => "none",
        };
        let names: Vec<VarLenUnicode> = [x, "none"]
            .iter()
            .map(|s| s.parse().unwrap_or_default())
            .collect();
        b.new_attr::<VarLenUnicode>()
            .shape([2])
            .create("boundary")?
            .write(&names)?;
        let edges = b.new_dataset::<f64>().shape([2]).create("edges")?;
        edges.write(&[scene.geometry.width, scene.geometry.height])?;
        unit(&edges, "cm")?;

        let position = disks.create_group("position")?;
        let step = growing::<i64>(&position, "step", &[])?;
        let time = growing::<f64>(&position, "time", &[])?;
        unit(&time, "s")?;
        let value = growing::<f64>(&position, "value", &[n, 2])?;
        unit(&value, "cm")?;
        let element = |name: &str, rest: &[usize], u: &str| -> hdf5::Result<Dataset> {
            let g = disks.create_group(name)?;
            g.link_hard(&format!("/particles/{GROUP}/position/step"), "step")?;
            g.link_hard(&format!("/particles/{GROUP}/position/time"), "time")?;
            let v = growing::<f64>(&g, "value", rest)?;
            unit(&v, u)?;
            Ok(v)
        };
        let velocity = element("velocity", &[n, 2], "cm s-1")?;
        let spin = element("angular_velocity", &[n], "rad s-1")?;
        let fixed = |name: &str, u: &str| -> hdf5::Result<Dataset> {
            let ds = disks.new_dataset::<f64>().shape([n]).create(name)?;
            unit(&ds, u)?;
            Ok(ds)
        };
        let radius = fixed("radius", "cm")?;
        let mass = fixed("mass", "g")?;
        let id = disks.new_dataset::<i64>().shape([n]).create("id")?;
        let kinds = &scene.particles.species;
        if !kinds.is_empty() {
            // Fixed by the scene (disks are listed by their number): written now.
            let of: Vec<i32> = (0..n as u32)
                .map(|k| scene.particles.species_of(k) as i32)
                .collect();
            let ds = disks.new_dataset::<i32>().shape([n]).create("species")?;
            ds.write_raw(&of)?;
            let names: Vec<&str> = kinds.iter().map(|s| s.name.as_str()).collect();
            str_attr(
                &ds,
                "description",
                "the disk's species, 0-based in the order of the [[particles.species]] tables",
            )?;
            str_attr(&ds, "names", &names.join(","))?;
        }
        str_attr(
            &id,
            "description",
            "the disk's number as inserted (or its row in particles.initial), 0-based",
        )?;

        let obs = f.create_group("observables")?;
        let observable = |name: &str, u: &str| -> hdf5::Result<Dataset> {
            let g = obs.create_group(name)?;
            g.link_hard(&format!("/particles/{GROUP}/position/step"), "step")?;
            g.link_hard(&format!("/particles/{GROUP}/position/time"), "time")?;
            let v = growing::<f64>(&g, "value", &[])?;
            unit(&v, u)?;
            Ok(v)
        };
        let plates = [
            observable("bottom_plate", "cm")?,
            observable("top_plate", "cm")?,
            observable("drive_phase", "rad")?,
        ];
        Ok(Snapshots {
            step,
            time,
            position: value,
            velocity,
            spin,
            plates,
            fixed: [radius, mass],
            id,
            count: n,
            height: scene.geometry.height,
            frames: 0,
            pending: Vec::new(),
            disks: None,
            written_at: std::time::Instant::now(),
        })
    }

    /// Append `block` (and, with the first frames, the disks' radii, masses and numbers); the
    /// caller flushes.
    /// Take frames to write. They are written with the series' next block ([`Snapshots::write`]
    /// before its flush), so that a frame a cycle, or twenty, costs one write per dataset a
    /// cycle: each write has a fixed cost in the library far above that of its bytes. True when
    /// they have waited a second of wall time (the warm-up has no series) and should be written
    /// and flushed now.
    pub fn push(&mut self, disks: &Disks, block: &[Frame]) -> bool {
        if self.disks.is_none() {
            self.disks = Some(disks.clone());
        }
        if self.pending.is_empty() {
            self.written_at = std::time::Instant::now();
        }
        self.pending.extend_from_slice(block);
        self.written_at.elapsed().as_secs_f64() >= PENDING_SECONDS
    }

    /// Write the frames taken so far (the caller flushes the file).
    pub fn write(&mut self) -> hdf5::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let block = std::mem::take(&mut self.pending);
        let disks = self.disks.take().unwrap_or_default();
        let r = self.append(&disks, &block);
        self.disks = Some(disks);
        r
    }

    fn append(&mut self, disks: &Disks, block: &[Frame]) -> hdf5::Result<()> {
        let n = self.count;
        if self.frames == 0 {
            self.fixed[0].write_raw(&disks.radius)?;
            self.fixed[1].write_raw(&disks.mass)?;
            let id: Vec<i64> = (0..n as i64).collect();
            self.id.write_raw(&id)?;
        }
        let (a, b) = (self.frames, self.frames + block.len());
        for ds in [&self.step, &self.time] {
            ds.resize([b])?;
        }
        for ds in &self.plates {
            ds.resize([b])?;
        }
        self.position.resize([b, n, 2])?;
        self.velocity.resize([b, n, 2])?;
        self.spin.resize([b, n])?;
        let steps: Vec<i64> = block.iter().map(|f| f.step as i64).collect();
        self.step.write_slice(&steps[..], a..b)?;
        let col = |f: fn(&Frame) -> f64| block.iter().map(f).collect::<Vec<f64>>();
        self.time.write_slice(&col(|f| f.time)[..], a..b)?;
        self.plates[0].write_slice(&col(|f| f.bottom)[..], a..b)?;
        let h = self.height;
        let top: Vec<f64> = block.iter().map(|f| f.bottom + h).collect();
        self.plates[1].write_slice(&top[..], a..b)?;
        self.plates[2].write_slice(&col(|f| f.phase)[..], a..b)?;
        // One write per dataset for the whole block: each write has a fixed cost in the library
        // (dataspaces, selections, property lists) far above that of its bytes.
        let shape_err = |e: ndarray::ShapeError| hdf5::Error::from(e.to_string().as_str());
        let k = block.len();
        for (ds, pick) in [
            (
                &self.position,
                (|f: &Frame| (&f.x, &f.y)) as fn(&Frame) -> (&Vec<f64>, &Vec<f64>),
            ),
            (&self.velocity, |f: &Frame| (&f.vx, &f.vy)),
        ] {
            let mut xy = Vec::with_capacity(2 * n * k);
            for fr in block {
                let (x, y) = pick(fr);
                for i in 0..n {
                    xy.push(x[i]);
                    xy.push(y[i]);
                }
            }
            let view = ndarray::ArrayView3::from_shape((k, n, 2), &xy).map_err(shape_err)?;
            ds.write_slice(view, (a..b, .., ..))?;
        }
        let spin: Vec<f64> = block.iter().flat_map(|f| f.omega.iter().copied()).collect();
        let view = ndarray::ArrayView2::from_shape((k, n), &spin).map_err(shape_err)?;
        self.spin.write_slice(view, (a..b, ..))?;
        self.frames = b;
        Ok(())
    }
}
