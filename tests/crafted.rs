//! Crafted and contended run files against `analyze`, `plot` and `compare`: a tiny file whose
//! datasets claim 10¹¹ values, datasets of the wrong type, rank or size, series of unequal length
//! in complete and incomplete files, a file another process holds locked, a file a live SWMR
//! writer is appending to, and one whose SWMR writer was killed. Every refusal is one line with
//! exit 2; nothing aborts, panics or calls a locked file "truncated or damaged".
//!
//! The contended cases use a real `grainbox run` in the background: in its relaxation its
//! `<out>.part` is locked by HDF5, once it samples it is written in SWMR mode, and a SIGKILL then
//! leaves HDF5's "open for writing" flags set.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use hdf5::types::VarLenUnicode;
use hdf5::File;

mod common;

/// The tests of this binary run one at a time: HDF5 opens files without close-on-exec, so a
/// child started by one test while another has a file open would inherit that file's lock, and
/// the contended cases run grainbox with file locking on.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

const SERIES: [&str; 7] = ["t", "wall_y", "y_exp", "v_y", "tau", "p_o", "p_o_inst"];

/// A dataset length no file of this test could hold: 10¹¹ values, 8·10¹¹ bytes.
const HUGE: usize = 100_000_000_000;

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// `grainbox ARGS` with HDF5 file locking off (see `common::bin`).
fn grainbox(args: &[&str]) -> (Output, Duration) {
    let t0 = Instant::now();
    let o = common::bin().args(args).output().expect("grainbox starts");
    (o, t0.elapsed())
}

/// `grainbox ARGS` with HDF5 file locking on, as a user's shell would run it.
fn grainbox_locking(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_grainbox"))
        .env_remove("HDF5_USE_FILE_LOCKING")
        .args(args)
        .output()
        .expect("grainbox starts")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A real, small, complete run (N = 100, 2 measured cycles of 100 samples).
fn real_run(dir: &Path) -> PathBuf {
    let out = dir.join("a.h5");
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let (o, _) = grainbox(&[
        "run",
        s(&cfg),
        "--quiet",
        "--out",
        s(&out),
        "--set",
        "run.relax_steps=2000",
        "--set",
        "run.warmup_cycles=1",
        "--set",
        "run.measure_cycles=2",
    ]);
    assert!(o.status.success(), "run failed: {}", text(&o.stderr));
    out
}

/// A copy of `real` named `name`, changed by `edit` (open read-write, closed afterwards).
fn crafted(real: &Path, name: &str, edit: impl FnOnce(&File)) -> PathBuf {
    let p = real.with_file_name(name);
    std::fs::copy(real, &p).unwrap();
    let f = File::open_rw(&p).unwrap();
    edit(&f);
    // Closed here, before any child starts: no child must inherit this process's lock.
    f.close().unwrap();
    p
}

fn set_complete(f: &File, value: bool) {
    f.delete_attr("complete").unwrap();
    f.new_attr::<bool>()
        .shape(())
        .create("complete")
        .unwrap()
        .write_scalar(&value)
        .unwrap();
}

fn read_series(f: &File, name: &str) -> Vec<f64> {
    f.dataset(&format!("series/{name}"))
        .unwrap()
        .read_raw::<f64>()
        .unwrap()
}

/// Replace `/series/<name>` by its first `n` values.
fn shorten(f: &File, name: &str, n: usize) {
    let v = read_series(f, name);
    assert!(n < v.len());
    let g = f.group("series").unwrap();
    g.unlink(name).unwrap();
    g.new_dataset::<f64>()
        .shape([n])
        .create(name)
        .unwrap()
        .write_raw(&v[..n])
        .unwrap();
}

/// Replace `/series/<name>` by a chunked dataset that claims [`HUGE`] values and was never
/// written: its chunks are unallocated, so the file stays small.
fn make_huge(f: &File, name: &str) {
    let g = f.group("series").unwrap();
    g.unlink(name).unwrap();
    g.new_dataset::<f64>()
        .shape([HUGE])
        .chunk(4096)
        .create(name)
        .unwrap();
}

/// Runs `analyze`, `plot` and `compare` (both ways round against `real`) on `bad` and checks that
/// each exits 2 with one line naming `bad` and containing every needle, quickly and without a
/// panic or a backtrace.
fn refused_by_every_command(real: &Path, bad: &Path, needles: &[&str]) {
    let figs = bad.with_extension("figs");
    let runs: [(&str, Vec<&str>); 4] = [
        ("analyze", vec!["analyze", s(bad)]),
        ("plot", vec!["plot", s(bad), "--out", s(&figs)]),
        ("compare A B", vec!["compare", s(real), s(bad)]),
        ("compare B A", vec!["compare", s(bad), s(real)]),
    ];
    for (what, args) in runs {
        let (o, took) = grainbox(&args);
        let err = text(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{what} {}: stdout {} stderr {err}",
            bad.display(),
            text(&o.stdout)
        );
        assert_eq!(err.trim_end().lines().count(), 1, "{what}: one line: {err}");
        assert!(err.contains(s(bad)), "{what}: names the file: {err}");
        for n in needles {
            assert!(err.contains(n), "{what}: {n:?} not in {err}");
        }
        for n in [
            "panicked",
            "backtrace",
            "internal error",
            "memory allocation",
        ] {
            assert!(!err.contains(n), "{what}: {err}");
        }
        assert!(took < Duration::from_secs(1), "{what} took {took:?}: {err}");
    }
}

#[test]
fn huge_series_in_a_tiny_file_are_refused_in_one_line() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let real = real_run(dir.path());
    let bad = crafted(&real, "huge.h5", |f| {
        for name in SERIES {
            make_huge(f, name);
        }
    });
    let size = std::fs::metadata(&bad).unwrap().len();
    assert!(size < 1 << 20, "the crafted file stays small: {size} bytes");
    refused_by_every_command(
        &real,
        &bad,
        &[
            "/series/t claims 100000000000 values (800000000000 bytes), more than the file could hold",
            &format!("(its size is {size} bytes)"),
        ],
    );
    // Only one series huge, the rest real: still refused, naming that series.
    let one = crafted(&real, "huge_tau.h5", |f| make_huge(f, "tau"));
    refused_by_every_command(&real, &one, &["/series/tau claims 100000000000 values"]);
}

/// A file big enough on disk (sparse: it takes no space) for a dataset that no memory could
/// hold: refused as more than this machine's memory.
#[test]
fn series_bigger_than_memory_are_refused_in_one_line() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let real = real_run(dir.path());
    let bad = crafted(&real, "sparse.h5", |f| {
        for name in SERIES {
            make_huge(f, name);
        }
    });
    // 1.2·10¹² bytes, more than the 8·10¹¹ bytes a huge series claims.
    let len = 1_200_000_000_000u64;
    if let Err(e) = std::fs::OpenOptions::new()
        .write(true)
        .open(&bad)
        .and_then(|f| f.set_len(len))
    {
        eprintln!("skipped: this file system has no sparse files of {len} bytes: {e}");
        return;
    }
    refused_by_every_command(
        &real,
        &bad,
        &[
            "/series/t claims 100000000000 values (800000000000 bytes), more than this machine's memory",
        ],
    );
}

#[test]
fn wrong_type_rank_or_field_size_is_refused_in_one_line() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let real = real_run(dir.path());
    let n = File::open(&real)
        .unwrap()
        .dataset("series/t")
        .unwrap()
        .size();

    let ints = crafted(&real, "int_tau.h5", |f| {
        let g = f.group("series").unwrap();
        g.unlink("tau").unwrap();
        let v: Vec<i32> = (0..n as i32).collect();
        g.new_dataset::<i32>()
            .shape([n])
            .create("tau")
            .unwrap()
            .write_raw(&v)
            .unwrap();
    });
    refused_by_every_command(
        &real,
        &ints,
        &["/series/tau holds int32 values, expected floating-point numbers"],
    );

    let text_series = crafted(&real, "text_t.h5", |f| {
        let g = f.group("series").unwrap();
        g.unlink("t").unwrap();
        let v: Vec<VarLenUnicode> = (0..n).map(|i| i.to_string().parse().unwrap()).collect();
        g.new_dataset::<VarLenUnicode>()
            .shape([n])
            .create("t")
            .unwrap()
            .write_raw(&v)
            .unwrap();
    });
    refused_by_every_command(
        &real,
        &text_series,
        &["/series/t holds unicode (var len) values, expected floating-point numbers"],
    );

    let two_d = crafted(&real, "2d_v_y.h5", |f| {
        let v = read_series(f, "v_y");
        let g = f.group("series").unwrap();
        g.unlink("v_y").unwrap();
        g.new_dataset::<f64>()
            .shape([n / 2, 2])
            .create("v_y")
            .unwrap()
            .write_raw(&v[..n / 2 * 2])
            .unwrap();
    });
    refused_by_every_command(
        &real,
        &two_d,
        &[&format!("/series/v_y is 2-D ({} × 2), expected 1-D", n / 2)],
    );

    let (phases, bins) = {
        let f = File::open(&real).unwrap();
        let shape = f.dataset("fields/temperature").unwrap().shape();
        (shape[0], shape[1])
    };
    let field = crafted(&real, "field_size.h5", |f| {
        let g = f.group("fields").unwrap();
        g.unlink("temperature").unwrap();
        g.new_dataset::<f64>()
            .shape([phases, bins - 1])
            .create("temperature")
            .unwrap()
            .write_raw(&vec![1.0; phases * (bins - 1)])
            .unwrap();
    });
    refused_by_every_command(
        &real,
        &field,
        &[&format!(
            "/fields/temperature is {phases} × {}, expected {phases} × {bins}",
            bins - 1
        )],
    );

    let flat = crafted(&real, "field_1d.h5", |f| {
        let v = f
            .dataset("fields/density")
            .unwrap()
            .read_raw::<f64>()
            .unwrap();
        let g = f.group("fields").unwrap();
        g.unlink("density").unwrap();
        g.new_dataset::<f64>()
            .shape([v.len()])
            .create("density")
            .unwrap()
            .write_raw(&v)
            .unwrap();
    });
    refused_by_every_command(
        &real,
        &flat,
        &[&format!(
            "/fields/density is 1-D ({}), expected 2-D",
            phases * bins
        )],
    );
}

#[test]
fn complete_file_with_unequal_series_is_refused_by_every_command() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let real = real_run(dir.path());
    let n = File::open(&real)
        .unwrap()
        .dataset("series/t")
        .unwrap()
        .size();
    let bad = crafted(&real, "unequal_complete.h5", |f| {
        shorten(f, "p_o", n - 37);
        shorten(f, "p_o_inst", n - 5);
    });
    refused_by_every_command(
        &real,
        &bad,
        &[&format!(
            "series of unequal length in a complete file (damaged): /series/t has {n} rows, \
             /series/p_o has {}",
            n - 37
        )],
    );
    // The library's one reader says the same.
    let e = grainbox::io::runfile::RunFile::open(&bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("/series/p_o has"), "{e}");
}

#[test]
fn incomplete_file_with_unequal_series_keeps_the_common_rows_and_says_so() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let real = real_run(dir.path());
    let n = File::open(&real)
        .unwrap()
        .dataset("series/t")
        .unwrap()
        .size();
    // A kill between two series' appends: the later series lack the last block.
    let killed = crafted(&real, "unequal_killed.h5", |f| {
        set_complete(f, false);
        shorten(f, "p_o", n - 37);
        shorten(f, "p_o_inst", n - 37);
    });

    // The reader keeps the n − 37 rows every series has and counts the 37 dropped.
    let r = grainbox::io::runfile::RunFile::open(&killed).unwrap();
    assert!(!r.complete);
    assert_eq!(r.dropped_rows, 37);
    assert_eq!(r.series.t.len(), n - 37);
    assert_eq!(r.series.p_o.len(), n - 37);
    assert_eq!(r.notes().len(), 1, "{:?}", r.notes());
    assert!(r.series_columns().iter().all(|(_, v)| v.len() == n - 37));
    drop(r);

    let said = format!(
        "dropped the last 37 rows of the longer series, kept the {} rows",
        n - 37
    );
    let (o, _) = grainbox(&["analyze", s(&killed)]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "analyze: {err}");
    assert!(err.contains(&said), "analyze says what it dropped: {err}");
    assert!(err.contains("complete = false"), "{err}");
    assert!(
        text(&o.stdout).contains("INCOMPLETE"),
        "{}",
        text(&o.stdout)
    );

    let figs = dir.path().join("figs");
    let (o, _) = grainbox(&["plot", s(&killed), "--out", s(&figs)]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "plot: {err}");
    assert!(err.contains(&said), "plot says what it dropped: {err}");
    assert!(figs.join("fig3b_po_phase.png").exists());

    // compare needs finished runs: an incomplete one is refused, whatever its series.
    for args in [
        ["compare", s(&real), s(&killed)],
        ["compare", s(&killed), s(&real)],
    ] {
        let (o, _) = grainbox(&args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(
            err.contains(s(&killed)) && err.contains("complete = false"),
            "{err}"
        );
    }
}

// ---- Files another process has open: a real `grainbox run` in the background ----

/// A `grainbox run` in the background, with HDF5 file locking on as in a shell; killed (SIGKILL)
/// when dropped.
struct Running {
    child: Child,
    /// The output path; the run writes `<out>.part`.
    part: PathBuf,
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Running {
    fn start(dir: &Path, name: &str, sets: &[&str]) -> Running {
        let out = dir.join(name);
        let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_grainbox"));
        cmd.env_remove("HDF5_USE_FILE_LOCKING")
            .args(["run", s(&cfg), "--quiet", "--out", s(&out)]);
        for kv in sets {
            cmd.args(["--set", kv]);
        }
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        Running {
            child,
            part: grainbox::io::publish::part_path(&out),
        }
    }

    /// Wait (up to a minute) until `ready` holds; the run must not end before.
    fn wait_until(&mut self, what: &str, mut ready: impl FnMut(&Path) -> bool) {
        let t0 = Instant::now();
        while !ready(&self.part) {
            if let Some(status) = self.child.try_wait().unwrap() {
                let mut err = String::new();
                let _ = self.child.stderr.take().unwrap().read_to_string(&mut err);
                panic!("the run ended ({status}) before {what}: {err}");
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "no {what} in a minute"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Wait until the run writes in SWMR mode and has flushed at least `rows` samples.
    fn wait_for_swmr_rows(&mut self, rows: usize) {
        self.wait_until("SWMR writing", |p| {
            plain_open_error(p).is_some_and(|e| e.contains("already open for write"))
                && grainbox::io::runfile::RunFile::open(p).is_ok_and(|r| r.series.t.len() >= rows)
        });
    }
}

/// The error of a plain read-only open of `p`, `None` when it opens (it is closed again).
fn plain_open_error(p: &Path) -> Option<String> {
    File::open(p).err().map(|e| e.to_string())
}

/// The relaxation of a run: its `.part` is open for writing, not yet in SWMR mode, so HDF5's
/// file lock is held. Every reader says so in one line, not "truncated or damaged".
#[test]
fn file_locked_by_a_live_writer_is_said_to_be_written_not_damaged() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let real = real_run(dir.path());
    let mut run = Running::start(
        dir.path(),
        "busy.h5",
        &["run.relax_steps=50000000", "run.measure_cycles=2"],
    );
    run.wait_until("the file lock", |p| {
        plain_open_error(p).is_some_and(|e| e.contains("unable to lock file"))
    });
    let busy = run.part.clone();
    let figs = dir.path().join("figs");
    for (what, args) in [
        ("analyze", vec!["analyze", s(&busy)]),
        ("plot", vec!["plot", s(&busy), "--out", s(&figs)]),
        ("compare", vec!["compare", s(&real), s(&busy)]),
        ("compare B A", vec!["compare", s(&busy), s(&real)]),
    ] {
        let o = grainbox_locking(&args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{what}: {err}");
        assert!(
            err.contains(&format!(
                "{}: being written by another process (HDF5 file lock held); wait for it to \
                 finish, or read it with SWMR",
                busy.display()
            )),
            "{what}: {err}"
        );
        assert!(
            !err.contains("truncated") && !err.contains("damaged"),
            "{what}: {err}"
        );
    }
    // Killed before it sampled anything: the 1.10 file keeps HDF5's "open for writing" mark, but
    // not the SWMR one. One line that says so, still not "truncated or damaged".
    drop(run);
    let o = grainbox_locking(&["analyze", s(&busy)]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("marked as open for writing") && err.contains("h5clear"),
        "{err}"
    );
}

/// A run that is sampling writes its `.part` in SWMR mode: `analyze` and `plot` read the
/// samples flushed so far as an incomplete file and say so; `compare` refuses it as unfinished.
#[test]
fn file_of_a_live_swmr_writer_is_read_as_incomplete() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let real = real_run(dir.path());
    let mut run = Running::start(
        dir.path(),
        "b.h5",
        &[
            "run.relax_steps=2000",
            "run.warmup_cycles=1",
            "run.measure_cycles=1000000",
        ],
    );
    run.wait_for_swmr_rows(200);
    let part = run.part.clone();
    // The reader opens it in SWMR mode, as incomplete.
    let r = grainbox::io::runfile::RunFile::open(&part).unwrap();
    assert!(!r.complete && r.being_written, "{:?}", r.notes());
    assert!(
        r.notes()[0].contains("read in SWMR mode"),
        "{:?}",
        r.notes()
    );
    drop(r);

    let o = grainbox_locking(&["analyze", s(&part)]);
    let (err, out) = (text(&o.stderr), text(&o.stdout));
    assert!(o.status.success(), "analyze: {err}");
    assert!(
        err.contains(&format!(
            "{}: open for writing by another process (or its writer was killed): read in SWMR \
             mode as an incomplete file",
            part.display()
        )),
        "{err}"
    );
    assert!(err.contains("complete = false"), "{err}");
    // The run holds its output's lock: /analysis is left for later, the file untouched.
    assert!(err.contains("/analysis not stored"), "{err}");
    assert!(
        !err.contains("truncated") && !err.contains("damaged"),
        "{err}"
    );
    assert!(
        out.contains("INCOMPLETE") && out.contains("dominant frequency"),
        "{out}"
    );

    let figs = dir.path().join("figs");
    let o = grainbox_locking(&["plot", s(&part), "--out", s(&figs)]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "plot: {err}");
    assert!(err.contains("read in SWMR mode"), "{err}");
    assert!(figs.join("fig3b_po_phase.png").exists());

    for args in [
        ["compare", s(&real), s(&part)],
        ["compare", s(&part), s(&real)],
    ] {
        let o = grainbox_locking(&args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "compare: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(
            err.contains(&format!(
                "{}: open for writing by another process",
                part.display()
            )),
            "{err}"
        );
    }
}

/// A run killed (SIGKILL) while it wrote in SWMR mode leaves HDF5's "open for writing" flags
/// set, so a plain open fails; the readers still read the samples it flushed, in SWMR mode.
#[test]
fn file_of_a_killed_swmr_writer_is_read_as_incomplete() {
    use std::os::unix::process::ExitStatusExt;
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let real = real_run(dir.path());
    let mut run = Running::start(
        dir.path(),
        "c.h5",
        &[
            "run.relax_steps=2000",
            "run.warmup_cycles=1",
            "run.measure_cycles=1000000",
        ],
    );
    run.wait_for_swmr_rows(200);
    run.child.kill().unwrap();
    let status = run.child.wait().unwrap();
    assert_eq!(status.signal(), Some(libc::SIGKILL), "{status}");
    let part = run.part.clone();
    drop(run);
    let e = plain_open_error(&part).expect("the flags are left set");
    assert!(e.contains("already open for write"), "{e}");

    let r = grainbox::io::runfile::RunFile::open(&part).unwrap();
    assert!(!r.complete && r.being_written && r.series.t.len() >= 200);
    let rows = r.series.t.len();
    drop(r);

    let figs = dir.path().join("figs");
    let o = grainbox_locking(&["plot", s(&part), "--out", s(&figs)]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "plot: {err}");
    assert!(err.contains("read in SWMR mode"), "{err}");
    assert!(figs.join("fig3b_po_phase.png").exists());

    let o = grainbox_locking(&["compare", s(&real), s(&part)]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "compare: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("open for writing by another process"), "{err}");

    let o = grainbox_locking(&["analyze", s(&part)]);
    let (err, out) = (text(&o.stderr), text(&o.stdout));
    assert!(o.status.success(), "analyze: {err}");
    assert!(
        err.contains("read in SWMR mode as an incomplete file"),
        "{err}"
    );
    assert!(
        err.contains(&format!("analysing the {rows} samples stored")),
        "{err}"
    );
    assert!(
        !err.contains("truncated") && !err.contains("damaged"),
        "{err}"
    );
    assert!(
        out.contains("INCOMPLETE") && out.contains("dominant frequency"),
        "{out}"
    );
}

/// A run asked for no fields (`output.y_bins = 0`) is complete without `/fields/v_y`: analyze,
/// plot and compare take it (they refused it as a damaged complete file).
#[test]
fn a_complete_run_without_fields_is_analysed_plotted_and_compared() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let run = |name: &str| {
        let out = dir.path().join(name);
        let (o, _) = grainbox(&[
            "run",
            s(&cfg),
            "--quiet",
            "--out",
            s(&out),
            "--set",
            "run.relax_steps=2000",
            "--set",
            "run.warmup_cycles=1",
            "--set",
            "run.measure_cycles=5",
            "--set",
            "output.y_bins=0",
        ]);
        assert!(o.status.success(), "run failed: {}", text(&o.stderr));
        out
    };
    let (a, b) = (run("a.h5"), run("b.h5"));
    let figs = dir.path().join("figs");
    for args in [
        vec!["analyze", s(&a)],
        vec!["plot", s(&a), "--out", s(&figs)],
        vec!["compare", s(&a), s(&b)],
    ] {
        let (o, _) = grainbox(&args);
        assert!(o.status.success(), "{args:?}: {}", text(&o.stderr));
    }
}
