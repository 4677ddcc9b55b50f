//! `grainbox sweep` end to end: resumable after a kill, never overwrites, refuses stale files,
//! the summary tables, the Slurm script, bad sweep files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

use grainbox::io::runfile::{RunFile, Status};

mod common;
use common::bin;

fn quick_sweep() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick_sweep.toml")
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("grainbox starts")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Complete `.h5` files in `dir` with their modification times.
fn completed(dir: &Path) -> BTreeMap<String, SystemTime> {
    let mut out = BTreeMap::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "h5") && !p.ends_with("summary.h5") {
            out.insert(
                p.file_name().unwrap().to_string_lossy().into_owned(),
                e.metadata().unwrap().modified().unwrap(),
            );
        }
    }
    out
}

/// Names of the points a sweep run reports as run ("ran INDEX NAME (...)").
fn ran(o: &Output) -> Vec<String> {
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| l.strip_prefix("ran "))
        .map(|l| l.split_whitespace().nth(1).unwrap().to_string())
        .collect()
}

#[test]
fn killed_sweep_resumes_running_only_the_missing_points() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("q");
    let out_s = out.to_str().unwrap();
    let sweep = quick_sweep();
    let sweep_s = sweep.to_str().unwrap();

    // Start the sweep with one worker and kill it once a third of the points are done.
    let mut child = bin()
        .args(["sweep", sweep_s, "--out", out_s, "--jobs", "1", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while completed(&out).len() < 4 {
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "sweep made no progress"
        );
        if let Some(status) = child.try_wait().unwrap() {
            panic!("sweep ended before it was killed: {status}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = completed(&out);
    assert!(
        before.len() >= 4 && before.len() < 12,
        "{} done at the kill",
        before.len()
    );
    // Everything under a final name is a complete run: the kill lost only the point in flight.
    for name in before.keys() {
        assert!(
            matches!(RunFile::status(&out.join(name)), Status::Complete(_)),
            "{name} is not complete"
        );
    }

    // A summary now flags the points it lacks: on stdout, in summary_missing.txt and in the
    // HDF5 tables' descriptions.
    let o = run(&["sweep", sweep_s, "--out", out_s, "--summary"]);
    assert!(o.status.success(), "{}", text(&o));
    let k = before.len();
    assert!(
        text(&o).contains(&format!("{k} of 12 points complete")),
        "{}",
        text(&o)
    );
    let flag = std::fs::read_to_string(out.join("summary_missing.txt")).unwrap();
    assert!(
        flag.starts_with(&format!("INCOMPLETE: {} of 12 points missing:", 12 - k)),
        "{flag}"
    );
    let h5 = hdf5::File::open(out.join("summary.h5")).unwrap();
    let desc: hdf5::types::VarLenUnicode = h5
        .group("mean")
        .unwrap()
        .attr("description")
        .unwrap()
        .read_scalar()
        .unwrap();
    assert!(desc.as_str().contains("INCOMPLETE"), "{}", desc.as_str());
    drop(h5);

    // Resume: only the missing points run, the completed files are not touched.
    let o = run(&["sweep", sweep_s, "--out", out_s, "--jobs", "2", "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains(&format!("skipped {} completed", before.len())),
        "{}",
        text(&o)
    );
    let after = completed(&out);
    assert_eq!(after.len(), 12);
    for (name, t) in &before {
        assert_eq!(after[name], *t, "{name} was rewritten");
    }
    let mut rerun = ran(&o);
    rerun.sort();
    let mut missing: Vec<String> = after
        .keys()
        .filter(|k| !before.contains_key(*k))
        .map(|k| k.trim_end_matches(".h5").to_string())
        .collect();
    missing.sort();
    assert_eq!(rerun, missing);
    assert!(
        std::fs::read_dir(&out)
            .unwrap()
            .flatten()
            .all(|e| !e.path().to_string_lossy().ends_with(".part")),
        "a .part file is left over"
    );

    // A third run has nothing to do.
    let o = run(&["sweep", sweep_s, "--out", out_s, "--quiet"]);
    assert!(
        text(&o).contains("0 to run, skipped 12 completed"),
        "{}",
        text(&o)
    );
    assert_eq!(completed(&out), after);

    // --force reruns (here one shard of one point) and replaces only that file.
    let o = run(&[
        "sweep", sweep_s, "--out", out_s, "--quiet", "--force", "--shard", "5/12",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(ran(&o), ["amplitude0.01_frequency50_seed2"]);
    let forced = completed(&out);
    for (name, t) in &after {
        if name == "amplitude0.01_frequency50_seed2.h5" {
            assert!(forced[name] > *t, "--force did not rewrite {name}");
        } else {
            assert_eq!(forced[name], *t, "{name} was rewritten");
        }
    }

    summary_has_a_row_per_run_and_seed_means(&out);
    stale_files_are_refused(&out);
}

/// Parse a CSV written by the sweep into (header, rows).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let t = std::fs::read_to_string(path).unwrap();
    let mut lines = t.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn summary_has_a_row_per_run_and_seed_means(out: &Path) {
    // The same directory spelled relatively (the runs were made with an absolute --out, as an
    // --emit-slurm script does): the sweep recognises its own runs.
    let o = bin()
        .current_dir(out.parent().unwrap())
        .args(["sweep", quick_sweep().to_str().unwrap(), "--out"])
        .arg(out.file_name().unwrap())
        .arg("--summary")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("12 of 12 points complete"),
        "{}",
        text(&o)
    );
    let o = run(&[
        "sweep",
        quick_sweep().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--summary",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("12 of 12 points complete"),
        "{}",
        text(&o)
    );
    assert!(
        !out.join("summary_missing.txt").exists(),
        "stale missing flag"
    );
    let (h, rows) = read_csv(&out.join("summary.csv"));
    // Headers carry their units, "name [unit]"; columns are looked up by name.
    let bare = |c: &String| c.split(" [").next().unwrap().to_string();
    let col = |name: &str| {
        h.iter()
            .position(|c| bare(c) == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    for (c, unit) in [
        ("A", "cm"),
        ("f", "Hz"),
        ("x", "cm/s"),
        ("y_exp_mean", "cm"),
        ("tau_std", "cm^2/s^2"),
        ("p_o_mean", "dyn/cm"),
    ] {
        assert!(
            h.contains(&format!("{c} [{unit}]")),
            "{c} [{unit}] in {h:?}"
        );
    }
    // No column twice: the swept drive.amplitude, drive.frequency, run.seed are A, f, seed.
    for dup in ["drive.amplitude", "drive.frequency", "run.seed"] {
        assert!(!h.iter().any(|c| bare(c) == dup), "{dup} repeated in {h:?}");
    }
    let mut seen: Vec<String> = h.iter().map(bare).collect();
    seen.sort();
    seen.dedup();
    assert_eq!(seen.len(), h.len(), "{h:?}");
    for c in [
        "A",
        "f",
        "x",
        "Gamma",
        "seed",
        "y_exp_mean",
        "y_exp_std",
        "v_y_mean",
        "v_y_std",
        "tau_mean",
        "tau_std",
        "p_o_mean",
        "p_o_std",
    ] {
        col(c);
    }
    assert_eq!(rows.len(), 12);
    let f = |r: &Vec<String>, c: &str| r[col(c)].parse::<f64>().unwrap();
    let mut names: Vec<&str> = rows.iter().map(|r| r[col("name")].as_str()).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), 12);
    for r in &rows {
        let (a, fr) = (f(r, "A"), f(r, "f"));
        let file = RunFile::open(&out.join(format!("{}.h5", r[col("name")]))).unwrap();
        assert_eq!(a, file.scene.drive.amplitude);
        assert_eq!(fr, file.scene.drive.frequency);
        assert_eq!(f(r, "x"), a * fr);
        // Γ = A ω² / g with g = 981 cm/s², computed here independently.
        let gamma = a * (std::f64::consts::TAU * fr).powi(2) / 981.0;
        assert!((f(r, "Gamma") / gamma - 1.0).abs() < 1e-12);
        assert_eq!(f(r, "seed"), file.scene.run.seed as f64);
        // The row is the file's own /summary.
        let s = &file.summary;
        assert_eq!(f(r, "tau_std"), s["tau_std"]);
        assert_eq!(f(r, "p_o_mean"), s["p_o_mean"]);
    }
    // Seed means: 6 groups of 2; mean = average of the two rows, se = |a - b| / 2 for n = 2.
    let (hm, means) = read_csv(&out.join("summary_mean.csv"));
    let cm = |name: &str| hm.iter().position(|c| bare(c) == name).unwrap();
    assert_eq!(means.len(), 6);
    assert!(!hm.iter().any(|c| bare(c) == "run.seed"));
    for m in &means {
        let fm = |c: &str| m[cm(c)].parse::<f64>().unwrap();
        assert_eq!(fm("seeds"), 2.0);
        // The group's name: its points' names without the seed.
        let name = &m[cm("name")];
        assert!(
            rows.iter()
                .filter(|r| r[col("name")].starts_with(&format!("{name}_seed")))
                .count()
                == 2,
            "{name}"
        );
        let pair: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| f(r, "A") == fm("A") && f(r, "f") == fm("f"))
            .collect();
        assert_eq!(pair.len(), 2);
        for q in ["y_exp_std", "tau_mean", "p_o_std"] {
            let (a, b) = (f(pair[0], q), f(pair[1], q));
            assert!((fm(q) - (a + b) / 2.0).abs() <= 1e-12 * (a.abs() + b.abs()));
            let se = fm(&format!("{q}_se"));
            assert!((se - (a - b).abs() / 2.0).abs() <= 1e-9 * (a.abs() + b.abs()));
        }
    }
    // The HDF5 table holds the same rows.
    let h5 = hdf5::File::open(out.join("summary.h5")).unwrap();
    let tau: Vec<f64> = h5.dataset("runs/tau_mean").unwrap().read_raw().unwrap();
    assert_eq!(tau.len(), 12);
    assert_eq!(tau[0], f(&rows[0], "tau_mean"));
    let seeds: Vec<f64> = h5.dataset("mean/seeds").unwrap().read_raw().unwrap();
    assert_eq!(seeds, vec![2.0; 6]);
}

/// A sweep whose configuration changed finds complete files of the old one: it refuses to run
/// (exit 2) and leaves them alone, unless --force.
fn stale_files_are_refused(out: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let edited = dir.path().join("edited.toml");
    let text_in = std::fs::read_to_string(quick_sweep()).unwrap();
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let text_out = text_in
        .replace(
            "base = \"quick.toml\"",
            &format!("base = {:?}", base.to_str().unwrap()),
        )
        .replace("\"particles.count\" = 40", "\"particles.count\" = 41");
    assert_ne!(text_in, text_out);
    std::fs::write(&edited, text_out).unwrap();
    let before = completed(out);
    let o = run(&[
        "sweep",
        edited.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("different configuration"), "{}", text(&o));
    assert_eq!(completed(out), before);
}

#[test]
fn bad_sweep_files_exit_2_naming_point_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let out = dir.path().join("o");
    for (body, needle) in [
        (
            "[grid]\n\"drive.amplitude\" = [0.01, 0.02, -0.5]\n",
            "point 2 (amplitude-0.5): drive.amplitude = -0.5",
        ),
        ("[grid]\n\"contact.kn\" = [1.0, 2.0]\n", "contact.kn"),
        ("[grid]\n\"run.seed\" = [1, 1]\n", "both named"),
        ("[grid]\n\"run.seed\" = []\n", "empty list"),
        ("grid = 3\n", "grid: expected a table"),
    ] {
        let f = dir.path().join("bad.toml");
        std::fs::write(&f, format!("base = {:?}\n{body}", base.to_str().unwrap())).unwrap();
        let o = run(&["sweep", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{body}: {err}");
        assert!(err.contains(needle), "{body}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(!out.exists(), "{body}: output created");
    }
}

#[test]
fn emitted_slurm_script_has_the_array_resources_and_shard_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = run(&[
        "sweep",
        quick_sweep().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--emit-slurm",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.starts_with("#!/bin/bash\n"));
    for line in [
        "#SBATCH --array=0-3",
        "#SBATCH --time=00:05:00",
        "#SBATCH --mem=500M",
        "#SBATCH --cpus-per-task=1",
        "--shard \"$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT\"",
        "--jobs \"${SLURM_CPUS_PER_TASK:-1}\"",
        // The summary: a job of its own after the whole array, submitted by its first task.
        "if [ \"$SLURM_ARRAY_TASK_ID\" = \"${SLURM_ARRAY_TASK_MIN:-0}\" ]; then",
        "sbatch --dependency=afterany:\"$SLURM_ARRAY_JOB_ID\"",
        "--summary'",
    ] {
        assert!(s.contains(line), "missing {line}:\n{s}");
    }
    // sbatch writes its logs into the output directory: it must exist.
    assert!(out.is_dir());
    // The script is valid shell.
    let path = dir.path().join("s.sbatch");
    std::fs::write(&path, s.as_bytes()).unwrap();
    let sh = Command::new("bash")
        .args(["-n", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(sh.status.success(), "{}", text(&sh));
}

/// Every series and field of a run file, as bits.
fn bits(path: &Path) -> Vec<(String, Vec<u64>)> {
    common::dataset_bits(path, &["series", "fields"])
}

/// SIGTERM to a sweep (a batch system's preemption): the running point stops at a batch
/// boundary with a checkpoint, no new point starts, exit 130; the same command then resumes the
/// point from its checkpoint and runs the rest, every file bit-identical to an uninterrupted
/// sweep's.
#[test]
fn a_stopped_sweep_checkpoints_its_running_point_and_resumes_it_bit_identically() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = dir.path().join("s.toml");
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    std::fs::write(
        &sweep,
        format!(
            "base = {:?}\nout = \"runs\"\n[grid]\n\"run.relax_steps\" = 2000\n\
             \"run.warmup_cycles\" = 1\n\"run.measure_cycles\" = 150\n\"particles.count\" = 60\n\
             \"run.checkpoint_every\" = 1\n\"run.seed\" = [1, 2]\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    let sweep_into = |out: &Path| {
        let mut c = bin();
        c.arg("sweep")
            .arg(&sweep)
            .args(["--jobs", "1", "--quiet", "--out"])
            .arg(out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    };
    let want_dir = dir.path().join("want");
    let o = sweep_into(&want_dir).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));

    let out = dir.path().join("runs");
    let child = sweep_into(&out).spawn().unwrap();
    // Both points have the same cost, so the first to run is the lower index: seed1.
    let ckpt = out.join("seed1.h5.ckpt");
    let t = Instant::now();
    while !ckpt.exists() {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "no checkpoint appeared"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    assert!(text(&o).contains("resumes them"), "{}", text(&o));
    assert!(ckpt.exists(), "the stopped point keeps its checkpoint");
    assert!(
        !out.join("seed1.h5").exists(),
        "nothing incomplete is published"
    );
    assert!(
        !out.join("seed2.h5").exists() && !out.join("seed2.h5.part").exists(),
        "no new point starts after the stop"
    );

    let o = sweep_into(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    for name in ["seed1.h5", "seed2.h5"] {
        assert_eq!(bits(&out.join(name)), bits(&want_dir.join(name)), "{name}");
    }
    assert!(!ckpt.exists(), "a completed point deletes its checkpoint");
}

/// `sweep --set KEY=VALUE` applies to every point: each point's stored scene has the value, the
/// points are the same, the Slurm script passes it on to every task, and a key the sweep varies
/// (or output.path) is refused with exit 2.
#[test]
fn set_applies_to_every_point_and_reaches_the_slurm_tasks() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let sweep = quick_sweep();
    let short = [
        "--set",
        "run.relax_steps=2000",
        "--set",
        "run.warmup_cycles=0",
        "--set",
        "run.measure_cycles=1",
        "--set",
        "run.integrator=\"verlet\"",
    ];
    let mut args = vec![
        "sweep",
        sweep.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(["--quiet", "--shard", "0/6"]);
    args.extend(short);
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
    let files = completed(&out);
    assert_eq!(files.len(), 2, "12 points, shard 0 of 6: {files:?}");
    for name in files.keys() {
        let f = RunFile::open(&out.join(name)).unwrap();
        let r = &f.scene.run;
        assert_eq!((r.relax_steps, r.measure_cycles), (2000, 1), "{name}");
        assert_eq!(
            r.integrator,
            grainbox::model::integrate::Integrator::VelocityVerlet,
            "{name}"
        );
    }
    let mut emit = vec![
        "sweep",
        sweep.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    emit.extend(short);
    emit.push("--emit-slurm");
    let o = run(&emit);
    assert!(o.status.success(), "{}", text(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("--set 'run.integrator=\"verlet\"'")
            && s.contains("--set 'run.relax_steps=2000'"),
        "{s}"
    );
    for bad in ["drive.amplitude=0.03", "output.path=x.h5"] {
        let o = run(&["sweep", sweep.to_str().unwrap(), "--list", "--set", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", text(&o));
        assert!(text(&o).contains(bad), "{bad}: {}", text(&o));
    }
}
