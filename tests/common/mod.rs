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
