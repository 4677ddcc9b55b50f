//! Fault injection at every write: each `pwrite64` of a short `run`, of `analyze` and of a small
//! `sweep` is made to fail in turn (strace's `-e inject`, an isolated ENOSPC as a quota, EIO or a
//! network file system gives), and `analyze` is also killed at each of its writes. What must
//! hold each time: exit 0 only with a file equal to the uninjected one; after any failure one
//! line on stderr, a non-zero exit, nothing at the output path that was not there before, and no
//! file anywhere that says `complete = true` without being whole.
//!
//! Needs strace (Debian's package; `.ci/run` installs it and sets `GRAINBOX_REQUIRE_STRACE=1`,
//! so that there a missing strace fails instead of skipping).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::bin;

/// A short scene: a few thousand steps, three measured cycles, fields on.
const SETS: [&str; 4] = [
    "run.relax_steps=2000",
    "run.warmup_cycles=1",
    "run.measure_cycles=3",
    "particles.count=60",
];

fn config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml")
}

fn have_strace() -> bool {
    let ok = Command::new("strace")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("GRAINBOX_REQUIRE_STRACE").is_none(),
            "GRAINBOX_REQUIRE_STRACE is set but strace cannot be run"
        );
        eprintln!("faults: no strace on this machine: the fault-injection tests skip");
    }
    ok
}

/// The grainbox command `args` under strace, failing (or killing at) the `n`-th pwrite64 when
/// `n` is given, with the trace written to `log`.
fn traced(args: &[&std::ffi::OsStr], inject: Option<(usize, &str)>, log: &Path) -> Output {
    let exe = common::bin().get_program().to_owned();
    let mut c = Command::new("strace");
    c.env("HDF5_USE_FILE_LOCKING", "FALSE"); // as common::bin() does, for the same reason
    c.args(["-f", "-qq", "-e", "trace=pwrite64", "-o"]).arg(log);
    if let Some((n, what)) = inject {
        c.args(["-e", &format!("inject=pwrite64:{what}:when={n}")]);
    }
    c.arg(exe).args(args);
    c.output().unwrap()
}

/// How many pwrite64 calls the trace in `log` shows.
fn writes(log: &Path) -> usize {
    std::fs::read_to_string(log)
        .unwrap()
        .lines()
        .filter(|l| l.contains("pwrite64("))
        .count()
}

fn run_args(out: &Path) -> Vec<std::ffi::OsString> {
    let mut a: Vec<std::ffi::OsString> = vec!["run".into(), config().into(), "--quiet".into()];
    a.push("--out".into());
    a.push(out.into());
    for s in SETS {
        a.push("--set".into());
        a.push(s.into());
    }
    a
}

fn refs(v: &[std::ffi::OsString]) -> Vec<&std::ffi::OsStr> {
    v.iter().map(|s| s.as_os_str()).collect()
}

/// Open plainly, or in SWMR read mode (a writer that died while in SWMR mode).
fn open(path: &Path) -> Option<hdf5::File> {
    hdf5::File::open(path)
        .or_else(|_| hdf5::File::open_as(path, hdf5::file::OpenMode::ReadSWMR))
        .ok()
}

fn complete(path: &Path) -> Option<bool> {
    open(path)?
        .attr("complete")
        .ok()?
        .read_scalar::<bool>()
        .ok()
}

/// Every dataset under `groups`, as bits, by path.
fn datasets(path: &Path, groups: &[&str]) -> Vec<(String, Vec<u64>)> {
    common::dataset_bits(path, groups)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A failed command said one thing, on one line, and it was not a panic.
fn one_line(o: &Output, what: &str) {
    let e = stderr(o);
    assert!(
        !e.contains("panicked") && !e.contains("RUST_BACKTRACE"),
        "{what}: {e}"
    );
    assert_eq!(e.trim().lines().count(), 1, "{what}: {e}");
}

#[test]
fn every_failed_write_of_a_run_is_reported_and_nothing_incomplete_is_published() {
    if !have_strace() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("trace");
    let base = dir.path().join("base.h5");
    let o = traced(&refs(&run_args(&base)), None, &log);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = datasets(&base, &["series", "fields"]);
    assert!(want.iter().any(|(n, _)| n == "fields/density"));
    let total = writes(&log);
    assert!(total > 20, "only {total} writes traced");
    let (mut failed, mut passed) = (0, 0);
    for n in 1..=total + 2 {
        let out = dir.path().join(format!("i{n}.h5"));
        let o = traced(&refs(&run_args(&out)), Some((n, "error=ENOSPC")), &log);
        let part = grainbox::io::publish::part_path(&out);
        if o.status.success() {
            passed += 1;
            assert_eq!(
                datasets(&out, &["series", "fields"]),
                want,
                "write {n}: exit 0"
            );
            assert_eq!(complete(&out), Some(true), "write {n}");
            assert!(!part.exists(), "write {n}: exit 0 leaves no .part");
        } else {
            failed += 1;
            assert_eq!(o.status.code(), Some(1), "write {n}: {}", stderr(&o));
            one_line(&o, &format!("write {n}"));
            assert!(
                !out.exists(),
                "write {n} failed, yet {} exists",
                out.display()
            );
            assert_ne!(
                complete(&part),
                Some(true),
                "write {n}: .part says complete"
            );
        }
    }
    eprintln!("faults: run: {total} writes, each failed in turn: {failed} runs failed cleanly, {passed} unaffected");
    // Every write up to the last must matter; the two past the end must not.
    assert!(
        failed >= total - 2,
        "{failed} of {total} injected writes failed the run"
    );
    assert!(passed >= 2, "{passed}");
}

#[test]
fn every_failed_or_killed_write_of_analyze_leaves_the_file_as_it_was() {
    if !have_strace() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("trace");
    let base = dir.path().join("base.h5");
    let o = bin().args(refs(&run_args(&base))).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let original = std::fs::read(&base).unwrap();
    // The uninjected analysis, for comparison.
    let good = dir.path().join("good.h5");
    std::fs::write(&good, &original).unwrap();
    let o = traced(&["analyze".as_ref(), good.as_os_str()], None, &log);
    assert!(o.status.success(), "{}", stderr(&o));
    let total = writes(&log);
    assert!(total > 5, "only {total} writes traced");
    let analysed = datasets(&good, &["series", "fields", "analysis"]);
    assert!(analysed.iter().any(|(n, _)| n.starts_with("analysis/")));
    eprintln!("faults: analyze: {total} writes, each failed and killed in turn");
    for what in ["error=ENOSPC", "signal=KILL"] {
        for n in 1..=total + 1 {
            let f = dir.path().join("a.h5");
            std::fs::write(&f, &original).unwrap();
            let o = traced(&["analyze".as_ref(), f.as_os_str()], Some((n, what)), &log);
            if o.status.success() {
                assert_eq!(
                    datasets(&f, &["series", "fields", "analysis"]),
                    analysed,
                    "{what} at write {n}: exit 0"
                );
            } else {
                if what == "error=ENOSPC" {
                    assert_eq!(o.status.code(), Some(1), "write {n}: {}", stderr(&o));
                    one_line(&o, &format!("{what} at write {n}"));
                }
                assert!(
                    std::fs::read(&f).unwrap() == original,
                    "{what} at write {n}: the file changed"
                );
                // And it can be analysed afterwards.
                let o = bin().arg("analyze").arg(&f).output().unwrap();
                assert!(o.status.success(), "after {what} at {n}: {}", stderr(&o));
            }
            let _ = std::fs::remove_file(grainbox::io::publish::with_suffix(&f, ".analyze.part"));
        }
    }
}

#[test]
fn every_failed_write_of_a_sweep_leaves_the_point_not_done_and_a_rerun_finishes_it() {
    if !have_strace() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("trace");
    let sweep = dir.path().join("s.toml");
    std::fs::write(
        &sweep,
        format!(
            "base = {:?}\nout = \"runs\"\n[grid]\n\"run.relax_steps\" = 2000\n\
             \"run.warmup_cycles\" = 1\n\"run.measure_cycles\" = 2\n\"particles.count\" = 40\n\
             \"run.seed\" = [1, 2]\n",
            config().display().to_string()
        ),
    )
    .unwrap();
    let args = |out: &Path| -> Vec<std::ffi::OsString> {
        vec![
            "sweep".into(),
            sweep.clone().into(),
            "--jobs".into(),
            "1".into(),
            "--quiet".into(),
            "--out".into(),
            out.into(),
        ]
    };
    let base = dir.path().join("base");
    let o = traced(&refs(&args(&base)), None, &log);
    assert!(o.status.success(), "{}", stderr(&o));
    let total = writes(&log);
    let names = ["seed1.h5", "seed2.h5"];
    let want: Vec<_> = names
        .iter()
        .map(|n| datasets(&base.join(n), &["series", "fields"]))
        .collect();
    eprintln!("faults: sweep: {total} writes, each failed in turn");
    for n in 1..=total + 1 {
        let out = dir.path().join(format!("s{n}"));
        let o = traced(&refs(&args(&out)), Some((n, "error=ENOSPC")), &log);
        for (k, name) in names.iter().enumerate() {
            let f = out.join(name);
            if f.exists() {
                // Whatever is published is whole.
                assert_eq!(complete(&f), Some(true), "write {n}: {name}");
                assert_eq!(
                    datasets(&f, &["series", "fields"]),
                    want[k],
                    "write {n}: {name}"
                );
            } else {
                assert!(!o.status.success(), "write {n}: exit 0 without {name}");
            }
            assert_ne!(
                complete(&grainbox::io::publish::part_path(&f)),
                Some(true),
                "write {n}: {name}.part says complete"
            );
        }
        if !o.status.success() {
            // The failed point is not counted done: a rerun without the fault finishes it.
            let o = bin().args(refs(&args(&out))).output().unwrap();
            assert!(o.status.success(), "rerun after write {n}: {}", stderr(&o));
            for (k, name) in names.iter().enumerate() {
                assert_eq!(datasets(&out.join(name), &["series", "fields"]), want[k]);
            }
        }
    }
}

/// A run long enough (a few seconds) to be caught while it runs.
fn long_run(out: &Path) -> Command {
    let mut c = bin();
    c.args(refs(&run_args(out)))
        .args([
            "--set",
            "run.measure_cycles=1500",
            "--set",
            "particles.count=100",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    c
}

/// Wait until `path` exists (the run has started writing), at most a minute.
fn wait_for(path: &Path) {
    let t = std::time::Instant::now();
    while !path.exists() {
        assert!(
            t.elapsed().as_secs() < 60,
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

#[test]
fn a_second_writer_or_a_resume_of_a_live_run_is_refused_and_the_first_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.h5");
    // A complete result already at the path, held open by a reader (a notebook's h5py).
    let o = bin().args(refs(&run_args(&out))).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let old = datasets(&out, &["series", "fields"]);
    let reader = hdf5::File::open(&out).unwrap();
    // A new run replaces it (another seed); a second writer meanwhile is refused.
    let first = long_run(&out)
        .args(["--set", "run.seed=7"])
        .spawn()
        .unwrap();
    let part = grainbox::io::publish::part_path(&out);
    wait_for(&part);
    for extra in [&[][..], &["--resume"][..]] {
        let o = bin()
            .args(refs(&run_args(&out)))
            .args(extra)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        one_line(&o, "second writer");
        let e = stderr(&o);
        assert!(
            e.contains(&out.display().to_string()) && e.contains(&format!("pid {}", first.id())),
            "{e}"
        );
        // The complete file is untouched while its replacement is written.
        assert_eq!(datasets(&out, &["series", "fields"]), old, "{extra:?}");
    }
    // The run in progress can be read (SWMR) by analyze, which does not write into it, once
    // its first measured cycle is flushed (until then analyze says there is nothing to analyse).
    let t = std::time::Instant::now();
    let o = loop {
        let o = bin().arg("analyze").arg(&part).output().unwrap();
        if o.status.success() || t.elapsed().as_secs() > 30 {
            break o;
        }
        assert!(stderr(&o).contains("nothing to analyse"), "{}", stderr(&o));
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("not stored"), "{}", stderr(&o));
    let o = first.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(complete(&out), Some(true));
    assert_ne!(
        datasets(&out, &["series", "fields"]),
        old,
        "replaced by the new run"
    );
    // The reader still holds the old result, whole.
    let t: Vec<f64> = reader.dataset("series/t").unwrap().read_raw().unwrap();
    assert_eq!(
        t.len(),
        old.iter().find(|(n, _)| n == "series/t").unwrap().1.len()
    );
    assert!(
        !grainbox::io::publish::lock_path(&out).exists(),
        "the lock goes with its run"
    );
}

#[test]
fn two_sweeps_on_one_directory_share_the_points_and_run_each_once() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = dir.path().join("s.toml");
    std::fs::write(
        &sweep,
        format!(
            "base = {:?}\nout = \"runs\"\n[grid]\n\"run.relax_steps\" = 2000\n\
             \"run.warmup_cycles\" = 1\n\"run.measure_cycles\" = 200\n\"particles.count\" = 60\n\
             \"run.seed\" = [1, 2, 3, 4]\n",
            config().display().to_string()
        ),
    )
    .unwrap();
    let start = || {
        bin()
            .arg("sweep")
            .arg(&sweep)
            .args(["--jobs", "1", "--quiet", "--out"])
            .arg(dir.path().join("runs"))
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (start(), start());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let text = |o: &Output| String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(a.status.success(), "{}{}", text(&a), stderr(&a));
    assert!(b.status.success(), "{}{}", text(&b), stderr(&b));
    let ran = |o: &Output| text(o).lines().filter(|l| l.starts_with("ran ")).count();
    assert_eq!(
        ran(&a) + ran(&b),
        4,
        "each point once:\n{}\n{}",
        text(&a),
        text(&b)
    );
    for k in 1..=4 {
        assert_eq!(
            complete(&dir.path().join(format!("runs/seed{k}.h5"))),
            Some(true)
        );
    }
}

/// A checkpoint that cannot be written is found before the insertion, not at the first
/// checkpoint: the scene asks for 10⁹ relaxation steps, and the error must come at once.
#[test]
fn an_unwritable_checkpoint_location_is_reported_before_the_first_step() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.h5");
    for blocker in [".ckpt", ".ckpt.tmp"] {
        let b = grainbox::io::publish::with_suffix(&out, blocker);
        std::fs::create_dir(&b).unwrap();
        let t = std::time::Instant::now();
        let o = bin()
            .args(refs(&run_args(&out)))
            .args(["--set", "run.relax_steps=1000000000"])
            .output()
            .unwrap();
        assert!(
            t.elapsed().as_secs() < 30,
            "{blocker}: took {:?}",
            t.elapsed()
        );
        assert_eq!(o.status.code(), Some(1), "{blocker}: {}", stderr(&o));
        one_line(&o, blocker);
        assert!(stderr(&o).contains("checkpoint"), "{}", stderr(&o));
        assert!(!out.exists() && !grainbox::io::publish::part_path(&out).exists());
        std::fs::remove_dir(&b).unwrap();
    }
}
