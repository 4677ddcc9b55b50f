//! Runs that start from a CSV state (`particles.initial`) and write their last one
//! (`output.final_state`): a collision checked against its closed form, runs chained through the
//! files, and the refusals of bad files.

mod common;

use std::path::Path;

use grainbox::io::runfile::RunFile;
use grainbox::scene::initial::State;

/// The scene around a state file: no insertion keys, no drive, no gravity, one measured cycle
/// of 0.1 s (20,000 steps at dt = 5·10⁻⁶ s).
fn collision_toml(csv: &Path, out: &Path, extra: &str) -> String {
    format!(
        r#"[particles]
density = 0.1
initial = {csv:?}
[contact]
k_n = 1.0e5
k_s = 1.0e5
gamma_n = 200.0
mu = 0.2
[box]
width = 2.0
height = 10.0
gravity = 0.0
[drive]
amplitude = 0.0
frequency = 10.0
[run]
dt = 5.0e-6
relax_steps = 0
warmup_cycles = 0
measure_cycles = 1
samples_per_cycle = 10
[output]
path = {out:?}
y_bins = 0
{extra}
"#
    )
}

fn run_ok(args: &[&str]) -> String {
    let o = common::bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "grainbox {args:?}: {err}");
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// Truth: the linear spring–dashpot's closed form (docs/physics.md §9.1). Two equal disks
/// (a = 0.1 cm, ρ = 0.1 g/cm², m_e = m/2) meet head on at ±5 cm/s; afterwards their relative
/// speed is e·10 cm/s with e = exp(−γ_n t_c/2), t_c = π/√(k_n/m_e − γ_n²/4); momentum is
/// conserved, nothing moves in y and nothing spins. Gear-5's first-order onset error at
/// dt = 5·10⁻⁶ s is below 10⁻³ in e (BENCHMARKS.md, "Run time against error").
#[test]
fn a_collision_from_a_file_ends_as_the_closed_form_says() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("pair.csv");
    std::fs::write(
        &csv,
        "# two disks 0.2 cm apart, closing at 10 cm/s\nx,y,radius,vx\n0.7,5,0.1,5\n1.1,5,0.1,-5\n",
    )
    .unwrap();
    let (out, last) = (dir.path().join("pair.h5"), dir.path().join("last.csv"));
    let toml = dir.path().join("pair.toml");
    let extra = format!("final_state = {last:?}");
    std::fs::write(&toml, collision_toml(&csv, &out, &extra)).unwrap();
    run_ok(&["run", toml.to_str().unwrap(), "--quiet"]);
    let s = State::parse(&std::fs::read_to_string(&last).unwrap()).unwrap();
    assert_eq!(s.len(), 2);
    let m = 0.1 * std::f64::consts::PI * 0.01;
    let (k, gamma) = (1e5, 200.0);
    let w_d = (k / (m / 2.0) - gamma * gamma / 4.0).sqrt();
    let e = (-gamma * std::f64::consts::PI / w_d / 2.0).exp();
    let measured = (s.vx[1] - s.vx[0]) / 10.0;
    assert!(
        (measured - e).abs() < 1e-3,
        "restitution {measured}, closed form {e}"
    );
    assert!((s.vx[0] + s.vx[1]).abs() < 1e-12, "momentum {:?}", s.vx);
    assert_eq!((s.y[0], s.y[1]), (5.0, 5.0));
    assert_eq!(
        (s.vy[0], s.vy[1], s.omega[0], s.omega[1]),
        (0.0, 0.0, 0.0, 0.0)
    );
    // After 0.1 s the disks have separated: 0 moved left, 1 right, in the file's order.
    assert!(s.x[0] < 0.7 && s.x[1] > 1.1, "{:?}", s.x);
}

/// A bed relaxed once is the start of a second run: the second run reads the first one's final
/// state (N = 1,200, so the engine renumbers the disks spatially; the state is still written in
/// the file's order), stores it in its run file, and can be analysed after the CSV is gone.
#[test]
fn runs_chain_through_the_final_state() {
    let dir = tempfile::tempdir().unwrap();
    let (first, relaxed) = (dir.path().join("first.h5"), dir.path().join("relaxed.csv"));
    run_ok(&[
        "run",
        "configs/quick.toml",
        "--quiet",
        "--out",
        first.to_str().unwrap(),
        "--set",
        "particles.count=1200",
        "--set",
        "box.width=12",
        "--set",
        "run.relax_steps=4000",
        "--set",
        "run.warmup_cycles=0",
        "--set",
        "run.measure_cycles=1",
        "--set",
        &format!("output.final_state={:?}", relaxed.to_str().unwrap()),
    ]);
    let a = State::parse(&std::fs::read_to_string(&relaxed).unwrap()).unwrap();
    assert_eq!(a.len(), 1200);
    assert!(
        a.x.iter().all(|&x| (0.0..12.0).contains(&x)),
        "x wrapped into [0, W)"
    );
    // The first run's radii, in the order they were inserted: the file's order.
    let stored = RunFile::open(&first).unwrap();
    assert!(stored.scene.particles.initial.is_none());

    // The second run from it, with no relaxation; its own final state too.
    let mut t: toml::Table = std::fs::read_to_string("configs/quick.toml")
        .unwrap()
        .parse()
        .unwrap();
    let mut particles = toml::Table::new();
    particles.insert("density".into(), 0.1.into());
    particles.insert("initial".into(), relaxed.display().to_string().into());
    t.insert("particles".into(), particles.into());
    let (second, again) = (dir.path().join("second.h5"), dir.path().join("again.csv"));
    let toml_path = dir.path().join("second.toml");
    std::fs::write(&toml_path, toml::to_string(&t).unwrap()).unwrap();
    run_ok(&[
        "run",
        toml_path.to_str().unwrap(),
        "--quiet",
        "--out",
        second.to_str().unwrap(),
        "--set",
        "box.width=12",
        "--set",
        "run.relax_steps=0",
        "--set",
        "run.warmup_cycles=0",
        "--set",
        "run.measure_cycles=1",
        "--set",
        &format!("output.final_state={:?}", again.to_str().unwrap()),
    ]);
    let b = State::parse(&std::fs::read_to_string(&again).unwrap()).unwrap();
    assert_eq!(b.radius, a.radius, "the disks keep the file's order");
    // The run file holds the state it started from, bit for bit.
    std::fs::remove_file(&relaxed).unwrap();
    let run = RunFile::open(&second).unwrap();
    let kept = run.scene.particles.initial.as_ref().expect("stored state");
    assert!(
        kept.bits().eq(a.bits()),
        "stored state differs from the file"
    );
    assert_eq!(run.scene.particles.count, 1200);
    run_ok(&["analyze", second.to_str().unwrap()]);
}

/// Every fault of a state file is one line naming `particles.initial` (or the key it replaces),
/// the line and column where it applies, and exit 2.
#[test]
fn bad_state_files_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.h5");
    let cases: &[(&str, &str, &str)] = &[
        (
            "x,y,radius\n0.5,5,0.1\n0.9,nan,0.1\n",
            "",
            "line 3, column y",
        ),
        (
            "x,y\n0.5,5\n",
            "",
            "column radius: required column is missing",
        ),
        (
            "x,y,radius\n0.5,5,0.1\n0.6,5,0.1\n",
            "",
            "line 3, column x: the disk overlaps the disk of line 2",
        ),
        (
            "x,y,radius\n2.5,5,0.1\n",
            "",
            "line 2, column x: 2.5 is outside [0, box.width = 2)",
        ),
        (
            "x,y,radius\n0.5,0.02,0.1\n",
            "",
            "line 2, column y: the disk overlaps a plate",
        ),
        (
            "x,y,radius\n0.5,5,0.1\n",
            "[particles.radius]\nmean = 0.1\n",
            "particles.radius.mean",
        ),
    ];
    for (k, (text, extra, needle)) in cases.iter().enumerate() {
        let csv = dir.path().join(format!("s{k}.csv"));
        std::fs::write(&csv, text).unwrap();
        let toml = dir.path().join(format!("s{k}.toml"));
        std::fs::write(&toml, collision_toml(&csv, &out, "")).unwrap();
        if !extra.is_empty() {
            let mut t = std::fs::read_to_string(&toml).unwrap();
            t = t.replacen("[contact]", &format!("{extra}[contact]"), 1);
            std::fs::write(&toml, t).unwrap();
        }
        for cmd in ["check", "run"] {
            let mut args = vec![cmd, toml.to_str().unwrap()];
            if cmd == "run" {
                args.push("--quiet");
            }
            let o = common::bin().args(&args).output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{cmd} case {k}: {err}");
            assert_eq!(err.trim_end().lines().count(), 1, "{cmd} case {k}: {err}");
            assert!(
                err.contains(needle),
                "{cmd} case {k}: lacks {needle:?}: {err}"
            );
        }
    }
    // A file that is not there.
    let toml = dir.path().join("gone.toml");
    std::fs::write(
        &toml,
        collision_toml(&dir.path().join("gone.csv"), &out, ""),
    )
    .unwrap();
    let o = common::bin()
        .args(["check", toml.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("particles.initial") && err.contains("cannot read the file"),
        "{err}"
    );
    assert!(!out.exists(), "nothing is written for a refused scene");
}
