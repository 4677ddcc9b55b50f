//! Reliability: checkpoint and bit-exact restart, signals, SIGKILL, a full disk, unwritable
//! paths, reproducibility over thread counts. See RELIABILITY.md for the list of faults tried.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use grainbox::run::checkpoint;
use grainbox::run::observe::Sample;
use grainbox::run::protocol::{
    self, Control, Memory, Outcome, Phase, Progress, RunError, RunState, Silent,
};
use grainbox::scene::config::{Origin, Scene};

mod common;
use common::bin;

fn quick(sets: &[&str]) -> Scene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::from_toml(
        include_str!("../configs/quick.toml"),
        Origin::File("quick.toml".into()),
        &sets,
    )
    .unwrap()
}

/// Short: 3000 relaxation steps, 2 warm-up and 4 measured cycles of the paper's physics.
fn short_scene() -> Scene {
    quick(&[
        "run.relax_steps=3000",
        "run.warmup_cycles=2",
        "run.measure_cycles=4",
    ])
}

fn bits(samples: &[Sample]) -> Vec<u64> {
    samples
        .iter()
        .flat_map(|s| s.values().map(f64::to_bits))
        .collect()
}

fn field_bits(o: &Outcome) -> Vec<u64> {
    let v = &o.field_values;
    v.density
        .iter()
        .chain(&v.v_y)
        .chain(&v.temperature)
        .map(|x| x.to_bits())
        .collect()
}

/// Sets `flag` once the protocol reports `at` units done in `phase` — a user pressing Ctrl-C at
/// a chosen moment.
struct StopAt<'a> {
    phase: Phase,
    at: u64,
    current: Option<Phase>,
    flag: &'a AtomicBool,
}

impl Progress for StopAt<'_> {
    fn phase(&mut self, phase: Phase, _: u64) {
        self.current = Some(phase);
    }
    fn advance(&mut self, done: u64) {
        if self.current == Some(self.phase) && done >= self.at {
            self.flag.store(true, Ordering::Relaxed);
        }
    }
}

/// Run from `st` until stopped in `phase` at `at`; returns the checkpoint bytes written on stop.
fn interrupt(scene: &Scene, st: RunState, phase: Phase, at: u64) -> Vec<u8> {
    let flag = AtomicBool::new(false);
    let last = RefCell::new(Vec::new());
    let mut save = |s: &RunState| {
        *last.borrow_mut() = checkpoint::encode(scene, s, 0.0);
        Ok(())
    };
    let mut ctl = Control {
        stop: Some(&flag),
        checkpoint: Some(&mut save),
        // Periodic checkpoints too, at a cadence unrelated to the phases.
        every_steps: Some(777),
        every_seconds: f64::INFINITY,
    };
    let mut progress = StopAt {
        phase,
        at,
        current: None,
        flag: &flag,
    };
    match protocol::run_from(scene, st, &mut Memory::default(), &mut progress, &mut ctl) {
        Err(RunError::Interrupted {
            phase: p,
            checkpointed,
            ..
        }) => {
            assert_eq!(p, phase);
            assert!(checkpointed);
        }
        other => panic!(
            "expected an interruption in {phase:?}, got {:?}",
            other.map(|_| ())
        ),
    }
    last.into_inner()
}

/// Interrupted in relaxation, resumed, interrupted in the warm-up, resumed, interrupted while
/// measuring, resumed: every sample, every field value and the final state are bit-identical to
/// an uninterrupted run.
#[test]
fn resume_after_each_phase_is_bit_identical() {
    resume_is_bit_identical(&short_scene());
}

/// The same from 2,000 disks on, where the pair loop visits the pairs in the plan's order (made
/// at each build from the build's positions, which the checkpoint holds).
#[test]
fn resume_is_bit_identical_in_the_plan_order() {
    let scene = quick(&[
        "particles.count=2000",
        "box.width=20",
        "run.relax_steps=3000",
        "run.warmup_cycles=2",
        "run.measure_cycles=4",
    ]);
    assert!(scene.particles.count >= grainbox::engine::step::TOUCHING_FIRST_FROM);
    resume_is_bit_identical(&scene);
}

fn resume_is_bit_identical(scene: &Scene) {
    let scene = scene.clone();
    let reference = protocol::run(
        &scene,
        protocol::build(&scene).unwrap(),
        &mut Memory::default(),
        &mut Silent,
    )
    .unwrap();

    let path = Path::new("test.ckpt");
    let mut st = RunState::fresh(protocol::build(&scene).unwrap());
    for (phase, at) in [
        (Phase::Relax, 2000),
        (Phase::Warmup, 1),
        (Phase::Measure, 2),
    ] {
        let bytes = interrupt(&scene, st, phase, at);
        let (resumed, _) = checkpoint::decode(&scene, &bytes, path).unwrap();
        assert_eq!(resumed.phase(&scene), phase);
        st = resumed;
    }
    assert!(!st.samples.is_empty(), "the last stop was mid-measurement");
    let mut sink = Memory::default();
    let done =
        protocol::run_from(&scene, st, &mut sink, &mut Silent, &mut Control::none()).unwrap();
    assert_eq!(bits(&done.samples), bits(&reference.samples));
    assert_eq!(bits(&sink.samples), bits(&reference.samples));
    assert_eq!(field_bits(&done), field_bits(&reference));
    assert_eq!(done.sim.particles(), reference.sim.particles());
    assert_eq!(done.sim.neighbors(), reference.sim.neighbors());
    assert_eq!(done.summary, reference.summary);
}

/// write → read → write gives the same bytes, at a state that has every part filled (contacts
/// with δs, observer accumulators, samples, a ledger).
#[test]
fn checkpoint_round_trip_is_byte_identical() {
    let scene = short_scene();
    let mut sim = protocol::build(&scene).unwrap();
    sim.keep_ledger();
    let bytes = interrupt(&scene, RunState::fresh(sim), Phase::Measure, 2);
    let (st, wall) = checkpoint::decode(&scene, &bytes, Path::new("x")).unwrap();
    assert!(
        st.sim.neighbors().shear.iter().any(|&s| s != 0.0),
        "contacts carry δs"
    );
    assert!(st.sim.ledger().is_some() && st.observer.is_some());
    assert_eq!(checkpoint::encode(&scene, &st, wall), bytes);
}

#[test]
fn checkpoint_of_another_scene_or_damaged_is_refused() {
    let scene = short_scene();
    let bytes = interrupt(
        &scene,
        RunState::fresh(protocol::build(&scene).unwrap()),
        Phase::Warmup,
        1,
    );
    let p = Path::new("run.h5.ckpt");
    let msg = |r: Result<_, checkpoint::CheckpointError>| match r {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted"),
    };
    let other = quick(&[
        "run.relax_steps=3000",
        "run.warmup_cycles=2",
        "run.measure_cycles=4",
        "contact.k_n=2e5",
    ]);
    assert!(msg(checkpoint::decode(&other, &bytes, p)).contains("different scene"));
    let truncated = &bytes[..bytes.len() / 2];
    assert!(msg(checkpoint::decode(&scene, truncated, p)).contains("truncated or damaged"));
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 3] ^= 0x10;
    assert!(msg(checkpoint::decode(&scene, &flipped, p)).contains("checksum"));
    assert!(msg(checkpoint::decode(&scene, b"[run]\ndt = 1\n", p)).contains("not a grainbox"));
    let e = msg(checkpoint::decode(&other, &bytes, p));
    assert!(!e.contains('\n'), "one line: {e}");
}

/// The whole protocol's output is bit-identical with the parallel pair loop on 1 and 2 threads.
#[test]
fn output_is_bit_identical_on_one_and_two_threads() {
    let scene = short_scene();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = protocol::build(&scene).unwrap();
            sim.set_parallel_min(0);
            sim.set_touching_first_from(0); // the order that runs on several threads
            protocol::run(&scene, sim, &mut Memory::default(), &mut Silent).unwrap()
        })
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(bits(&one.samples), bits(&two.samples));
    assert_eq!(field_bits(&one), field_bits(&two));
}

/// A sink that fails like a full disk after `ok` blocks.
struct FullDisk {
    ok: usize,
}

impl protocol::Sink for FullDisk {
    fn start(&mut self, _: f64, _: &grainbox::run::observe::Bins, _: usize) -> Result<(), String> {
        Ok(())
    }
    fn samples(&mut self, _: &[Sample]) -> Result<(), String> {
        if self.ok == 0 {
            return Err("No space left on device (os error 28)".into());
        }
        self.ok -= 1;
        Ok(())
    }
    fn frames(
        &mut self,
        _: &grainbox::run::snapshot::Disks,
        _: &[grainbox::run::snapshot::Frame],
    ) -> Result<(), String> {
        Ok(())
    }
}

#[test]
fn a_failing_sink_ends_the_run_with_an_output_error() {
    let scene = short_scene();
    let r = protocol::run(
        &scene,
        protocol::build(&scene).unwrap(),
        &mut FullDisk { ok: 2 },
        &mut Silent,
    );
    match r {
        Err(RunError::Output(m)) => assert!(m.contains("No space")),
        other => panic!("expected an output error, got {:?}", other.map(|_| ())),
    }
}

// ---- the real binary -------------------------------------------------------------------------

fn config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml")
}

/// 2000 relaxation steps (not a settled bed: the point is time spent measuring), 1 warm-up and 40
/// measured cycles, a checkpoint every cycle.
const CLI_SETS: [&str; 8] = [
    "run.relax_steps=2000",
    "run.warmup_cycles=1",
    "run.measure_cycles=40",
    "run.checkpoint_every=1",
    "output.y_bins=20",
    "output.phase_bins=50",
    "run.seed=7",
    "run.samples_per_cycle=100",
];
const CLI_ROWS: usize = 40 * 100;

fn grainbox_run(out: &Path, extra: &[&str]) -> Command {
    let mut c = bin();
    c.arg("run")
        .arg(config())
        .arg("--quiet")
        .arg("--out")
        .arg(out);
    for s in CLI_SETS {
        c.args(["--set", s]);
    }
    c.args(extra);
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

/// Every series and field of a grainbox file, as bits, and its `complete` flag.
fn contents(path: &Path) -> (Vec<(String, Vec<u64>)>, bool) {
    let f = open_any(path);
    let mut out = Vec::new();
    for group in ["series", "fields"] {
        let Ok(g) = f.group(group) else { continue };
        let mut names = g.member_names().unwrap();
        names.sort();
        for n in names {
            let v: Vec<f64> = g.dataset(&n).unwrap().read_raw().unwrap();
            out.push((
                format!("{group}/{n}"),
                v.into_iter().map(f64::to_bits).collect(),
            ));
        }
    }
    let complete = f
        .attr("complete")
        .and_then(|a| a.read_scalar::<bool>())
        .unwrap();
    (out, complete)
}

/// Open a run file as any HDF5 reader can: plainly, or (a writer killed in SWMR mode leaves
/// the file flagged as open for writing) in SWMR read mode, as `h5py.File(..., swmr=True)` does.
fn open_any(path: &Path) -> hdf5::File {
    hdf5::File::open(path)
        .or_else(|_| hdf5::File::open_as(path, hdf5::file::OpenMode::ReadSWMR))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The in-progress file of a run whose output is `out`.
fn part(out: &Path) -> PathBuf {
    grainbox::io::publish::part_path(out)
}

fn rows(path: &Path) -> usize {
    let f = open_any(path);
    f.dataset("series/y_exp").unwrap().shape()[0]
}

fn finish(child: Child) -> (i32, String) {
    let o = child.wait_with_output().unwrap();
    let code = o.status.code().unwrap_or(-1);
    (code, String::from_utf8_lossy(&o.stderr).into_owned())
}

fn reference(dir: &Path) -> Vec<(String, Vec<u64>)> {
    let out = dir.join("reference.h5");
    let (code, err) = finish(grainbox_run(&out, &[]).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    let (c, complete) = contents(&out);
    assert!(complete);
    assert!(
        !checkpoint::path_for(&out).exists(),
        "a complete run leaves no checkpoint"
    );
    c
}

/// Steps of the CLI scene: 2000 relaxing, 2000 warming up, 40 × 2000 measuring.
const CLI_STEPS: u64 = 84_000;

/// Deterministic target steps spread over the run's warm-up and measurement (checkpoints, hence
/// the first moment a hit can be placed, come every 2000 steps: the end of relaxation), before its
/// last tenth. Stops during relaxation are tested through the library above.
fn moments(n: usize, seed: u64) -> Vec<u64> {
    let mut rng = grainbox::model::rng::Rng::new(seed);
    let mut m: Vec<u64> = (0..n)
        .map(|_| (1000.0 + rng.uniform() * 0.9 * CLI_STEPS as f64) as u64)
        .collect();
    m.sort_unstable();
    m
}

/// The scene the CLI runs for `out`, to read its checkpoints.
fn cli_scene(out: &Path) -> Scene {
    let sets: Vec<String> = CLI_SETS.iter().map(|s| s.to_string()).collect();
    Scene::load(&config(), &sets)
        .unwrap()
        .with_output_path(out.to_path_buf())
}

/// Wait until the running `child` has checkpointed at or beyond `step` (checkpoints come every
/// 2000 steps), so that the hit lands at a chosen point of the simulation whatever the machine's
/// speed. False if the child ended first.
fn wait_for_step(child: &mut Child, out: &Path, step: u64) -> bool {
    let scene = cli_scene(out);
    let ckpt = checkpoint::path_for(out);
    let t = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        if let Ok((st, _)) = checkpoint::load(&scene, &ckpt) {
            if st.sim.steps() >= step {
                return true;
            }
        }
        assert!(t.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Resume `out` and check it ends complete and bit-identical to `want`.
fn resume_matches(out: &Path, want: &[(String, Vec<u64>)], what: &str) {
    let (code, err) = finish(grainbox_run(out, &["--resume"]).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    let (got, complete) = contents(out);
    assert!(complete);
    assert!(
        got == want,
        "{what}: resumed output differs from the uninterrupted run"
    );
}

/// SIGINT and SIGTERM at chosen steps (real child processes): exit 130 with a one-line resume
/// hint, `complete = false`, a checkpoint; `--resume` then finishes bit-identical to an
/// uninterrupted run.
#[test]
fn signals_stop_cleanly_and_resume_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let want = reference(dir.path());
    for (k, step) in moments(4, 11).into_iter().enumerate() {
        let sig = if k % 2 == 0 {
            libc::SIGINT
        } else {
            libc::SIGTERM
        };
        let out = dir.path().join(format!("sig{k}.h5"));
        let mut child = grainbox_run(&out, &[]).spawn().unwrap();
        assert!(
            wait_for_step(&mut child, &out, step),
            "ended before step {step}"
        );
        unsafe {
            libc::kill(child.id() as i32, sig);
        }
        let (code, err) = finish(child);
        assert_eq!(code, 130, "{err}");
        assert!(
            err.contains("interrupted at step") && err.contains("--resume"),
            "{err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(
            !out.exists(),
            "nothing appears at the output path before it is complete"
        );
        let (_, complete) = contents(&part(&out));
        assert!(!complete);
        assert!(checkpoint::path_for(&out).exists());
        resume_matches(&out, &want, &format!("signal {sig} after step {step}"));
    }
}

/// SIGKILL at chosen steps (real child processes): the file opens with the HDF5 library, holds
/// whole flushed cycles only, says `complete = false`; `--resume` finishes it bit-identical.
#[test]
fn sigkill_leaves_a_readable_file_and_resume_finishes_it() {
    let dir = tempfile::tempdir().unwrap();
    let want = reference(dir.path());
    let mut jitter = grainbox::model::rng::Rng::new(5);
    let mut finished = 0;
    for (k, step) in moments(5, 23).into_iter().enumerate() {
        let out = dir.path().join(format!("kill{k}.h5"));
        let mut child = grainbox_run(&out, &[]).spawn().unwrap();
        assert!(
            wait_for_step(&mut child, &out, step),
            "ended before step {step}"
        );
        // Then up to about a cycle more, so that the kill lands anywhere in a cycle (mid-step,
        // mid-flush, mid-checkpoint), not just after a checkpoint.
        std::thread::sleep(Duration::from_micros((jitter.uniform() * 20_000.0) as u64));
        child.kill().unwrap(); // SIGKILL
        let (code, _) = finish(child);
        if code == 0 {
            finished += 1; // the jitter outlasted the run: nothing was killed
            continue;
        }
        assert!(
            !out.exists(),
            "nothing appears at the output path before it is complete"
        );
        let (_, complete) = contents(&part(&out));
        assert!(!complete);
        let n = rows(&part(&out));
        assert!(n % 100 == 0 && n <= CLI_ROWS, "{n} rows: whole cycles only");
        resume_matches(&out, &want, &format!("SIGKILL after step {step}"));
    }
    assert!(finished <= 1, "{finished} of 5 runs ended before the kill");
}

#[test]
fn resume_refuses_a_changed_config_and_restarts_without_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.h5");
    // No checkpoint yet: --resume says so and runs from the start.
    let (code, err) = finish(grainbox_run(&out, &["--resume"]).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("starting from the beginning"), "{err}");
    // A complete file and no checkpoint: nothing to do.
    let (code, err) = finish(grainbox_run(&out, &["--resume"]).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("nothing to resume"), "{err}");
    // A checkpoint of another scene is refused with exit 2.
    let ckpt = checkpoint::path_for(&out);
    let scene = short_scene();
    let bytes = interrupt(
        &scene,
        RunState::fresh(protocol::build(&scene).unwrap()),
        Phase::Relax,
        1000,
    );
    std::fs::write(&ckpt, bytes).unwrap();
    let (code, err) = finish(grainbox_run(&out, &["--resume"]).spawn().unwrap());
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("cannot resume") && err.contains("different scene"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

/// Wait for `child` at most `limit`; kill it and fail if it is still running then.
fn finish_within(mut child: Child, limit: Duration) -> (i32, String) {
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > limit {
            let _ = child.kill();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    finish(child)
}

/// An output path that cannot be created is reported before any work: the scene asks for 10⁹
/// relaxation steps (about an hour), and the error must come before any of them.
#[test]
fn unwritable_output_is_reported_before_the_simulation() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain-file");
    std::fs::write(&file, "not a directory").unwrap();
    let long = ["--set", "run.relax_steps=1000000000"];
    // A directory that cannot exist, and a directory in which no file can be created.
    for out in [file.join("run.h5"), PathBuf::from("/proc/grainbox-test.h5")] {
        let child = grainbox_run(&out, &long).spawn().unwrap();
        let (code, err) = finish_within(child, Duration::from_secs(60));
        assert_eq!(code, 1, "{err}");
        assert!(
            err.contains("cannot create directory") || err.contains("cannot create"),
            "{err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    // A missing directory is created, and said so.
    let out = dir.path().join("new/dir/run.h5");
    let o = grainbox_run(&out, &["--set", "run.measure_cycles=1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("created output directory"), "{err}");
}

/// A real full disk: a 192 KiB tmpfs (needs root, as in CI; elsewhere the test says it skipped).
#[test]
fn full_disk_ends_the_run_with_an_error_and_nothing_complete() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("small");
    std::fs::create_dir(&mnt).unwrap();
    let ok = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=192k", "tmpfs"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        // CI sets GRAINBOX_REQUIRE_TMPFS=1: there the test must run, not pass by skipping.
        assert!(
            std::env::var_os("GRAINBOX_REQUIRE_TMPFS").is_none(),
            "GRAINBOX_REQUIRE_TMPFS is set but a tmpfs cannot be mounted here"
        );
        eprintln!(
            "full_disk: cannot mount a tmpfs here (not root?): only the injected fault is tested"
        );
        return;
    }
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(self.0).status();
        }
    }
    let _guard = Unmount(&mnt);
    // First the checkpoint fills the disk, then (no periodic checkpoints) the HDF5 file does.
    for (k, extra) in [[].as_slice(), &["--set", "run.checkpoint_every=1000"]]
        .into_iter()
        .enumerate()
    {
        let out = mnt.join(format!("run{k}.h5"));
        let o = grainbox_run(&out, extra).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("No space left on device"), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out.exists(), "a run on a full disk never appears complete");
        if let Ok(f) = hdf5::File::open(part(&out)) {
            let complete = f.attr("complete").and_then(|a| a.read_scalar::<bool>());
            assert!(
                !complete.unwrap_or(false),
                "a file on a full disk is never complete"
            );
        }
        for f in std::fs::read_dir(&mnt).unwrap() {
            std::fs::remove_file(f.unwrap().path()).unwrap();
        }
    }
}

/// `Simulation::advance` (each corrector fused with the next predictor within a batch) leaves
/// the same bits as the same number of plain steps: across batch ends, Verlet rebuilds with
/// spatial renumbering (N = 1,000) and the energy check every 1,024 steps; with and without
/// friction (rotation integrated or not), and on two threads (the parallel step's fused path)
/// against plain serial steps.
#[test]
fn fused_batches_equal_plain_steps() {
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for (mu, threads) in [("0.2", 1), ("0", 1), ("0.2", 2)] {
        let scene = quick(&[
            "particles.count=1000",
            "box.width=10",
            &format!("contact.mu={mu}"),
        ]);
        let mut a = protocol::build(&scene).unwrap();
        a.set_touching_first_from(0); // the order that runs on several threads
        for _ in 0..3000 {
            a.step(); // the bed still falls: many rebuilds below
        }
        a.start_drive();
        let mut b = a.clone();
        b.set_parallel_min(0);
        let builds = a.neighbors().builds;
        for _ in 0..5000 {
            a.step();
        }
        let batches = |b: &mut grainbox::engine::step::Simulation| {
            for k in [1, 7, 300, 1024, 2000, 1668] {
                b.advance(k);
            }
        };
        if threads == 1 {
            batches(&mut b);
        } else {
            two.install(|| batches(&mut b));
        }
        let case = format!("mu = {mu}, {threads} thread(s)");
        assert!(
            a.neighbors().builds > builds + 10,
            "too few rebuilds to test"
        );
        assert_eq!(a.steps(), b.steps());
        assert_eq!(a.time().to_bits(), b.time().to_bits());
        assert_eq!(a.bottom_impulse().to_bits(), b.bottom_impulse().to_bits());
        assert_eq!(a.particles(), b.particles(), "{case}");
        assert_eq!(a.neighbors(), b.neighbors(), "{case}");
        assert!(a.trouble().is_none() && b.trouble().is_none());
    }
}

/// The same between moving sidewalls (`box.sidewalls_move`): the walls' candidate lists and
/// springs are checkpointed (the bed has landed, so they hold contacts when stopped).
#[test]
fn resume_is_bit_identical_between_moving_sidewalls() {
    let scene = quick(&[
        "box.sidewalls=true",
        "box.sidewalls_move=true",
        "run.relax_steps=30000",
        "run.warmup_cycles=2",
        "run.measure_cycles=4",
    ]);
    resume_is_bit_identical(&scene);
    let done = protocol::run(
        &scene,
        protocol::build(&scene).unwrap(),
        &mut Memory::default(),
        &mut Silent,
    )
    .unwrap();
    let nb = done.sim.neighbors();
    assert!(
        !nb.left.is_empty() && !nb.right.is_empty(),
        "wall candidates"
    );
    assert!(
        nb.left_shear
            .iter()
            .chain(&nb.right_shear)
            .any(|&s| s != 0.0),
        "wall springs in contact"
    );
}
