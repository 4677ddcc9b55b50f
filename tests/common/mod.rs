//! Helpers shared by the integration tests.

use std::process::Command;

/// The grainbox binary, ready to run as a child process.
///
/// HDF5 file locking is off in the child: HDF5 opens files without close-on-exec, so a file this
/// test process has open is inherited, lock and all, by any child another test thread spawns at
/// that moment, and that child holds the lock until it exits — after this process has closed the
/// file. A child of ours opening the same file then fails with "unable to lock file" (seen in
/// tests/analysis.rs). The tests never have two writers on one file, so the lock guards nothing
/// here.
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_grainbox"));
    c.env("HDF5_USE_FILE_LOCKING", "FALSE");
    c
}

/// Every dataset of the groups `groups` of a run file, as bits, by path (`series/t`, ...), for
/// bit-for-bit comparisons. Opens plainly, or in SWMR read mode (a writer that died in SWMR mode
/// leaves its file flagged as open for writing).
#[allow(dead_code)] // not every test binary compares files
pub fn dataset_bits(path: &std::path::Path, groups: &[&str]) -> Vec<(String, Vec<u64>)> {
    let f = hdf5::File::open(path)
        .or_else(|_| hdf5::File::open_as(path, hdf5::file::OpenMode::ReadSWMR))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    for g in groups {
        let Ok(grp) = f.group(g) else { continue };
        let mut names = grp.member_names().unwrap();
        names.sort();
        for n in names {
            let v: Vec<f64> = grp.dataset(&n).unwrap().read_raw().unwrap();
            out.push((
                format!("{g}/{n}"),
                v.into_iter().map(f64::to_bits).collect(),
            ));
        }
    }
    out
}
