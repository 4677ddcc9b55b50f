//! Reading a run file's snapshots (the H5MD layout of [`crate::io::h5md`]) one frame at a time,
//! so that exporting or filming a long run never holds more than one frame. A killed run's file
//! is read up to its last whole frame.

use std::path::{Path, PathBuf};

use hdf5::{Dataset, File};

use crate::io::h5md::GROUP;
use crate::io::runfile::open_hdf5;
use crate::run::snapshot::{Disks, Frame};

/// The snapshots of one run file.
pub struct FrameFile {
    /// Where they were read from.
    pub path: PathBuf,
    /// Box width W, cm (periodic in x unless `sidewalls`).
    pub width: f64,
    /// Whether the box has sidewalls (H5MD `box@boundary` of x is "none").
    pub sidewalls: bool,
    /// Plate separation H, cm.
    pub height: f64,
    /// The disks' radii and masses.
    pub disks: Disks,
    /// Each frame's step, time since the drive started (s), bottom plate (cm) and drive phase
    /// (rad).
    pub index: Vec<(u64, f64, f64, f64)>,
    position: Dataset,
    velocity: Dataset,
    spin: Dataset,
    _file: File,
}

fn one_line(e: impl std::fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

impl FrameFile {
    /// Open `path`'s snapshots; a file without them, or whose layout is not grainbox's H5MD,
    /// is refused in one line naming the file.
    pub fn open(path: &Path) -> Result<FrameFile, String> {
        let at = |e: String| format!("{}: {e}", path.display());
        let opened = open_hdf5(path).map_err(at)?;
        let f = opened.file;
        let g = f.group(&format!("particles/{GROUP}")).map_err(|_| {
            at(
                "no particle snapshots (/particles/disks): run with output.snapshot_every > 0"
                    .into(),
            )
        })?;
        let read = |name: &str| -> Result<Vec<f64>, String> {
            let ds = g
                .dataset(name)
                .map_err(|e| at(format!("/particles/{GROUP}/{name}: {}", one_line(e))))?;
            crate::io::runfile::read_f64(path, &ds, &format!("/particles/{GROUP}/{name}"), 1)
                .map(|(v, _)| v)
                .map_err(at)
        };
        let edges = read("box/edges")?;
        // Files written before sidewalls existed say "periodic" too.
        let sidewalls = g
            .group("box")
            .and_then(|b| b.attr("boundary"))
            .and_then(|a| a.read_raw::<hdf5::types::VarLenUnicode>())
            .is_ok_and(|v| v.first().is_some_and(|x| x.as_str() == "none"));
        let (radius, mass) = (read("radius")?, read("mass")?);
        let time = read("position/time")?;
        let steps: Vec<i64> = g
            .dataset("position/step")
            .and_then(|d| d.read_raw::<i64>())
            .map_err(|e| at(format!("/particles/{GROUP}/position/step: {}", one_line(e))))?;
        let obs = |name: &str| -> Result<Vec<f64>, String> {
            let ds = f
                .dataset(&format!("observables/{name}/value"))
                .map_err(|e| at(format!("/observables/{name}: {}", one_line(e))))?;
            crate::io::runfile::read_f64(path, &ds, &format!("/observables/{name}"), 1)
                .map(|(v, _)| v)
                .map_err(at)
        };
        let (bottom, phase) = (obs("bottom_plate")?, obs("drive_phase")?);
        let value = |name: &str| {
            g.dataset(&format!("{name}/value"))
                .map_err(|e| at(format!("/particles/{GROUP}/{name}: {}", one_line(e))))
        };
        let (position, velocity, spin) = (
            value("position")?,
            value("velocity")?,
            value("angular_velocity")?,
        );
        let n = radius.len();
        if edges.len() != 2 || mass.len() != n {
            return Err(at("box edges or disk masses of the wrong size".into()));
        }
        // A kill between two datasets' appends leaves some a frame longer: whole frames only.
        let frames = [
            time.len(),
            steps.len(),
            bottom.len(),
            phase.len(),
            position.shape().first().copied().unwrap_or(0),
            velocity.shape().first().copied().unwrap_or(0),
            spin.shape().first().copied().unwrap_or(0),
        ]
        .into_iter()
        .min()
        .unwrap_or(0);
        if position.shape().get(1) != Some(&n) || spin.shape().get(1) != Some(&n) {
            return Err(at(format!(
                "snapshots of {:?} and {:?} values for {n} disks",
                position.shape(),
                spin.shape()
            )));
        }
        let index = (0..frames)
            .map(|k| (steps[k].max(0) as u64, time[k], bottom[k], phase[k]))
            .collect();
        Ok(FrameFile {
            path: path.to_path_buf(),
            width: edges[0],
            sidewalls,
            height: edges[1],
            disks: Disks { radius, mass },
            index,
            position,
            velocity,
            spin,
            _file: f,
        })
    }

    /// Number of whole frames.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// True without frames.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Frame `k` (0-based, below [`FrameFile::len`]).
    pub fn frame(&self, k: usize) -> Result<Frame, String> {
        let at = |e: hdf5::Error| format!("{}: frame {k}: {}", self.path.display(), one_line(e));
        let (step, time, bottom, phase) = self.index[k];
        let pos: ndarray::Array3<f64> = self.position.read_slice((k..k + 1, .., ..)).map_err(at)?;
        let vel: ndarray::Array3<f64> = self.velocity.read_slice((k..k + 1, .., ..)).map_err(at)?;
        let spin: ndarray::Array2<f64> = self.spin.read_slice((k..k + 1, ..)).map_err(at)?;
        let n = self.disks.radius.len();
        Ok(Frame {
            step,
            time,
            bottom,
            phase,
            x: (0..n).map(|i| pos[[0, i, 0]]).collect(),
            y: (0..n).map(|i| pos[[0, i, 1]]).collect(),
            vx: (0..n).map(|i| vel[[0, i, 0]]).collect(),
            vy: (0..n).map(|i| vel[[0, i, 1]]).collect(),
            omega: (0..n).map(|i| spin[[0, i]]).collect(),
        })
    }
}

/// A selection of frames as Python writes a slice, `start:stop:step` (each part optional,
/// negative counts from the end), or one index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRange {
    start: Option<i64>,
    stop: Option<i64>,
    step: i64,
    single: bool,
}

impl std::str::FromStr for FrameRange {
    type Err = String;
    fn from_str(s: &str) -> Result<FrameRange, String> {
        let bad = || format!("{s:?}: expected a frame index or start:stop[:step], e.g. 0:100:5");
        let part = |p: &str| -> Result<Option<i64>, String> {
            let p = p.trim();
            if p.is_empty() {
                Ok(None)
            } else {
                p.parse().map(Some).map_err(|_| bad())
            }
        };
        let parts: Vec<&str> = s.split(':').collect();
        let r = match parts.as_slice() {
            [one] => FrameRange {
                start: Some(part(one)?.ok_or_else(bad)?),
                stop: None,
                step: 1,
                single: true,
            },
            [a, b] => FrameRange {
                start: part(a)?,
                stop: part(b)?,
                step: 1,
                single: false,
            },
            [a, b, c] => FrameRange {
                start: part(a)?,
                stop: part(b)?,
                step: part(c)?.unwrap_or(1),
                single: false,
            },
            _ => return Err(bad()),
        };
        if r.step <= 0 {
            return Err(format!("{s:?}: the step must be a positive integer"));
        }
        Ok(r)
    }
}

impl FrameRange {
    /// Every frame.
    pub fn all() -> FrameRange {
        FrameRange {
            start: None,
            stop: None,
            step: 1,
            single: false,
        }
    }

    /// The frame indices this selects out of `len` frames.
    pub fn indices(&self, len: usize) -> Vec<usize> {
        let n = len as i64;
        let at = |i: i64| if i < 0 { (n + i).max(0) } else { i.min(n) };
        if self.single {
            let i = self.start.map_or(0, |i| if i < 0 { n + i } else { i });
            return if (0..n).contains(&i) {
                vec![i as usize]
            } else {
                Vec::new()
            };
        }
        let (a, b) = (self.start.map_or(0, at), self.stop.map_or(n, at));
        (a..b)
            .step_by(self.step as usize)
            .map(|i| i as usize)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::FrameRange;

    #[test]
    fn frame_ranges_read_as_python_slices() {
        let idx = |s: &str| s.parse::<FrameRange>().unwrap().indices(10);
        assert_eq!(idx(":"), (0..10).collect::<Vec<_>>());
        assert_eq!(idx("2:8:3"), vec![2, 5]);
        assert_eq!(idx("-3:"), vec![7, 8, 9]);
        assert_eq!(idx("::4"), vec![0, 4, 8]);
        assert_eq!(idx("-1"), vec![9]);
        assert_eq!(idx("12"), Vec::<usize>::new());
        assert!("1:2:0".parse::<FrameRange>().is_err());
        assert!("a:b".parse::<FrameRange>().is_err());
        assert!("1:2:3:4".parse::<FrameRange>().is_err());
    }
}
