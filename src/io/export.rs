//! Snapshots in the formats other programs read (`grainbox export`), one file per frame,
//! numbered `<stem>_00000.<ext>` so that OVITO and ParaView find the sequence:
//!
//! * `xyz`: extended XYZ (OVITO, ASE) with the lattice (W, H, and a unit z), `pbc="T F F"`, the
//!   time and step, and per disk `id`, `radius`, position, velocity (z = 0) and `omega_z`;
//! * `lammps-dump`: a LAMMPS text dump (`ITEM: ATOMS id radius x y vx vy omegaz`, ids from 1,
//!   box `pp ff pp` with y between the plates of that frame, z ∈ [−½, ½] as LAMMPS's 2D boxes);
//! * `vtk`: legacy VTK polydata (ParaView), one vertex per disk, with `radius`, `velocity`,
//!   `omega_z` and `id` as point data.
//!
//! Units are the run's: cm, s, cm/s, rad/s (said in each file's comment or title). Numbers are
//! written in the shortest form that reads back to the same bits.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::io::frames::FrameFile;
use crate::run::snapshot::{Disks, Frame};

/// An export format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Extended XYZ.
    Xyz,
    /// LAMMPS text dump.
    LammpsDump,
    /// Legacy VTK polydata.
    Vtk,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Format, String> {
        match s {
            "xyz" => Ok(Format::Xyz),
            "lammps-dump" => Ok(Format::LammpsDump),
            "vtk" => Ok(Format::Vtk),
            _ => Err(format!("{s:?}: expected xyz, lammps-dump or vtk")),
        }
    }
}

impl Format {
    /// The file name extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Xyz => "xyz",
            Format::LammpsDump => "dump",
            Format::Vtk => "vtk",
        }
    }

    /// One frame as the format's text.
    pub fn text(self, f: &FrameFile, disks: &Disks, fr: &Frame) -> String {
        match self {
            Format::Xyz => xyz(f, disks, fr),
            Format::LammpsDump => lammps_dump(f, disks, fr),
            Format::Vtk => vtk(disks, fr),
        }
    }
}

fn xyz(f: &FrameFile, d: &Disks, fr: &Frame) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}", fr.len());
    let _ = writeln!(
        s,
        "Lattice=\"{} 0 0 0 {} 0 0 0 1\" Origin=\"0 {} -0.5\" pbc=\"T F F\" Time={} Timestep={} \
         Properties=id:I:1:radius:R:1:pos:R:3:velo:R:3:omega_z:R:1 units=\"cm s cm/s rad/s\"",
        f.width, f.height, fr.bottom, fr.time, fr.step
    );
    for i in 0..fr.len() {
        let _ = writeln!(
            s,
            "{} {} {} {} 0 {} {} 0 {}",
            i, d.radius[i], fr.x[i], fr.y[i], fr.vx[i], fr.vy[i], fr.omega[i]
        );
    }
    s
}

fn lammps_dump(f: &FrameFile, d: &Disks, fr: &Frame) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "ITEM: TIME\n{}", fr.time);
    let _ = writeln!(s, "ITEM: TIMESTEP\n{}", fr.step);
    let _ = writeln!(s, "ITEM: NUMBER OF ATOMS\n{}", fr.len());
    let _ = writeln!(s, "ITEM: BOX BOUNDS pp ff pp");
    let _ = writeln!(s, "0 {}", f.width);
    let _ = writeln!(s, "{} {}", fr.bottom, fr.bottom + f.height);
    let _ = writeln!(s, "-0.5 0.5");
    let _ = writeln!(s, "ITEM: ATOMS id radius x y vx vy omegaz");
    for i in 0..fr.len() {
        let _ = writeln!(
            s,
            "{} {} {} {} {} {} {}",
            i + 1,
            d.radius[i],
            fr.x[i],
            fr.y[i],
            fr.vx[i],
            fr.vy[i],
            fr.omega[i]
        );
    }
    s
}

fn vtk(d: &Disks, fr: &Frame) -> String {
    let n = fr.len();
    let mut s = String::new();
    let _ = writeln!(s, "# vtk DataFile Version 3.0");
    let _ = writeln!(
        s,
        "grainbox frame: step {} t = {} s; cm, cm/s, rad/s",
        fr.step, fr.time
    );
    let _ = writeln!(s, "ASCII\nDATASET POLYDATA\nPOINTS {n} double");
    for i in 0..n {
        let _ = writeln!(s, "{} {} 0", fr.x[i], fr.y[i]);
    }
    let _ = writeln!(s, "VERTICES {n} {}", 2 * n);
    for i in 0..n {
        let _ = writeln!(s, "1 {i}");
    }
    let _ = writeln!(
        s,
        "POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default"
    );
    for r in &d.radius {
        let _ = writeln!(s, "{r}");
    }
    let _ = writeln!(s, "VECTORS velocity double");
    for i in 0..n {
        let _ = writeln!(s, "{} {} 0", fr.vx[i], fr.vy[i]);
    }
    let _ = writeln!(s, "SCALARS omega_z double 1\nLOOKUP_TABLE default");
    for w in &fr.omega {
        let _ = writeln!(s, "{w}");
    }
    let _ = writeln!(s, "SCALARS id int 1\nLOOKUP_TABLE default");
    for i in 0..n {
        let _ = writeln!(s, "{i}");
    }
    s
}

/// Write the frames `which` of `f` into `dir` (created if missing), each whole or not at all
/// ([`crate::io::publish::write_whole`]); `done` is called after each. Returns the paths.
pub fn export(
    f: &FrameFile,
    format: Format,
    which: &[usize],
    dir: &Path,
    mut done: impl FnMut(usize),
) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    let stem = f
        .path
        .file_stem()
        .map_or_else(|| "frame".into(), |s| s.to_string_lossy().into_owned());
    let mut out = Vec::with_capacity(which.len());
    for (k, &i) in which.iter().enumerate() {
        let fr = f.frame(i)?;
        let path = dir.join(format!("{stem}_{i:05}.{}", format.extension()));
        crate::io::publish::write_whole(&path, format.text(f, &f.disks, &fr).as_bytes())?;
        out.push(path);
        done(k + 1);
    }
    Ok(out)
}
