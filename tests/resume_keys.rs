//! Which keys may change between a stop and `--resume` (real child processes): the output path
//! spelled another way or from another working directory, the checkpoint cadence and the
//! `theory.*` constants are accepted and the resumed file is bit-identical, in every series and
//! field, to an uninterrupted run; a key that shapes the trajectory is refused with exit 2.
//! What is hashed and why: `grainbox::run::checkpoint::scene_fingerprint`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use grainbox::run::checkpoint;
use grainbox::scene::config::Scene;

mod common;
use common::bin;

fn config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml")
}

/// quick.toml, short: 4000 relaxation steps, 1 warm-up and 60 measured cycles (2000 steps each),
/// 126,000 steps in all (about half a second). The last interrupt is sent after the checkpoint
/// at step 12,000, so even a test process descheduled for a while lands it well before the end.
const SETS: [&str; 3] = [
    "run.relax_steps=4000",
    "run.warmup_cycles=1",
    "run.measure_cycles=60",
];

/// `grainbox run` of the short scene in `dir` with `--out out` and the extra `--set`s and flags.
fn grainbox_run(dir: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = bin();
    c.current_dir(dir)
        .arg("run")
        .arg(config())
        .arg("--quiet")
        .arg("--out")
        .arg(out);
    for s in SETS {
        c.args(["--set", s]);
    }
    c.args(extra);
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn finish(child: Child) -> (i32, String) {
    let o = child.wait_with_output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The short scene with `extra` overrides (`--set` values), as the binary validates it.
fn scene(extra: &[&str]) -> Scene {
    let sets: Vec<String> = SETS.iter().chain(extra).map(|s| s.to_string()).collect();
    Scene::load(&config(), &sets).unwrap()
}

/// Every dataset of `/series` and `/fields` of a complete grainbox file, as bits.
fn contents(path: &Path) -> Vec<(String, Vec<u64>)> {
    let f = hdf5::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let complete = f
        .attr("complete")
        .and_then(|a| a.read_scalar::<bool>())
        .unwrap();
    assert!(complete, "{} is not complete", path.display());
    let mut out = Vec::new();
    for group in ["series", "fields"] {
        let g = f.group(group).unwrap();
        let mut names = g.member_names().unwrap();
        assert!(!names.is_empty(), "{}: /{group} is empty", path.display());
        names.sort();
        for n in names {
            let v: Vec<f64> = g.dataset(&n).unwrap().read_raw().unwrap();
            out.push((
                format!("{group}/{n}"),
                v.into_iter().map(f64::to_bits).collect(),
            ));
        }
    }
    out
}

/// The uninterrupted run (default cadence, default theory), computed once.
fn reference() -> &'static [(String, Vec<u64>)] {
    static REF: OnceLock<Vec<(String, Vec<u64>)>> = OnceLock::new();
    REF.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("reference.h5");
        let (code, err) = finish(grainbox_run(dir.path(), &out, &[]).spawn().unwrap());
        assert_eq!(code, 0, "{err}");
        let c = contents(&out);
        assert!(
            c.iter()
                .any(|(n, v)| n == "series/y_exp" && v.len() == 60 * 100),
            "60 cycles of 100 samples"
        );
        c
    })
}

/// Start a run (in `dir`, `--out out`, `extra`), wait until its checkpoint `ckpt` holds step
/// `step` or later, SIGINT it and check that it stopped with a checkpoint (exit 130). The
/// checkpoint is read with the short scene without `extra`: the cadence and theory keys the
/// runs change do not enter the fingerprint.
fn interrupt_after(dir: &Path, out: &Path, ckpt: &Path, extra: &[&str], step: u64) {
    let scene = scene(&[]);
    // A checkpoint left by the previous stop may already be past `step` (a stop lands at the
    // next batch boundary after the signal): wait for one this child wrote, later than that, or
    // the signal may come before the child has installed its handler.
    let before = checkpoint::load(&scene, ckpt).map_or(0, |(st, _)| st.sim.steps());
    let mut child = grainbox_run(dir, out, extra).spawn().unwrap();
    let t = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let (_, err) = finish(child);
            panic!("the run ended ({status}) before its checkpoint reached step {step}: {err}");
        }
        if let Ok((st, _)) = checkpoint::load(&scene, ckpt) {
            if st.sim.steps() >= step && st.sim.steps() > before {
                break;
            }
        }
        assert!(t.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(2));
    }
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let (code, err) = finish(child);
    assert_eq!(
        code, 130,
        "not interrupted (ended before the signal?): {err}"
    );
    assert!(err.contains("interrupted at step"), "{err}");
    let (st, _) = checkpoint::load(&scene, ckpt).unwrap();
    assert!(
        st.sim.steps() >= step,
        "checkpoint at step {}",
        st.sim.steps()
    );
}

/// One run stopped three times and resumed three times, each leg naming the same output file
/// differently and changing the checkpoint cadence and a theory constant:
///
/// 1. in `D`: `--out ./run/a.h5`, a checkpoint every cycle; stopped in the relaxation;
/// 2. in `D`: `--out run/a.h5 --resume`, every 2 cycles, `theory.t = 2`; stopped in the warm-up
///    or just after;
/// 3. in `D/elsewhere`: `--out D/run/a.h5` (absolute) `--resume`, every 3 cycles,
///    `theory.gamma = 0.5`, `theory.e_w = 0.8`; stopped while measuring;
/// 4. in `D/run`: `--out a.h5 --resume`, by wall time every 10 minutes (none during the run),
///    `theory.a = 3`, `theory.q = 0.5`, `theory.r = 2`; runs to the end.
///
/// Every series and field of the result is bit-identical to the uninterrupted run.
#[test]
fn resume_accepts_another_path_spelling_cadence_and_theory_and_is_bit_identical() {
    let want = reference();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().canonicalize().unwrap();
    let elsewhere = d.join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    let file = d.join("run/a.h5");
    let ckpt = checkpoint::path_for(&file);

    interrupt_after(
        &d,
        Path::new("./run/a.h5"),
        &ckpt,
        &["--set", "run.checkpoint_every=1"],
        2000,
    );
    interrupt_after(
        &d,
        Path::new("run/a.h5"),
        &ckpt,
        &[
            "--resume",
            "--set",
            "run.checkpoint_every=2",
            "--set",
            "theory.t=2",
        ],
        4000,
    );
    interrupt_after(
        &elsewhere,
        &file,
        &ckpt,
        &[
            "--resume",
            "--set",
            "run.checkpoint_every=3",
            "--set",
            "theory.gamma=0.5",
            "--set",
            "theory.e_w=0.8",
        ],
        12000,
    );
    let last = [
        "--resume",
        "--set",
        "run.checkpoint_every=0",
        "--set",
        "run.checkpoint_minutes=10",
        "--set",
        "theory.a=3",
        "--set",
        "theory.q=0.5",
        "--set",
        "theory.r=2",
    ];
    let (code, err) = finish(
        grainbox_run(&d.join("run"), Path::new("a.h5"), &last)
            .spawn()
            .unwrap(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("cannot resume"), "{err}");
    assert!(!ckpt.exists(), "a complete run leaves no checkpoint");
    let got = contents(&file);
    assert_eq!(got.len(), want.len(), "the same datasets");
    for ((name, a), (wname, b)) in got.iter().zip(want) {
        assert_eq!(name, wname);
        assert!(
            a == b,
            "{name}: the resumed run differs from the uninterrupted one"
        );
    }
}

/// A checkpoint is refused (exit 2, one line, the checkpoint kept) when a key that shapes the
/// trajectory or the stored grid changed; resumed with the original values it then finishes
/// bit-identical.
#[test]
fn resume_refuses_a_changed_trajectory_key() {
    let want = reference();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let out = d.join("b.h5");
    let ckpt = checkpoint::path_for(&out);
    interrupt_after(d, &out, &ckpt, &["--set", "run.checkpoint_every=1"], 6000);
    for set in [
        "contact.k_n=1.1e5",
        "contact.onset_correction=true",
        "particles.count=101",
        "drive.amplitude=0.011",
        "box.gravity=980",
        "run.seed=2",
        "run.skin=0.05",
        "run.measure_cycles=61",
        "run.integrator=\"verlet\"",
        "output.y_bins=20",
        "output.y_max=3",
    ] {
        let (code, err) = finish(
            grainbox_run(d, &out, &["--resume", "--set", set])
                .spawn()
                .unwrap(),
        );
        assert_eq!(code, 2, "--set {set}: {err}");
        assert!(
            err.contains("cannot resume") && err.contains("different scene"),
            "--set {set}: {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "--set {set}: {err}");
        assert!(ckpt.exists(), "--set {set}: the checkpoint is kept");
    }
    // The same value spelled differently is the same scene: 1e5 as an integer.
    let (code, err) = finish(
        grainbox_run(d, &out, &["--resume", "--set", "contact.k_n=100000"])
            .spawn()
            .unwrap(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(contents(&out) == want, "resumed output differs");
}
