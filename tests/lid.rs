//! A lid close to the bed (docs/physics.md §21): below the height the random insertion needs, the
//! bed is poured under a raised lid, which closes once the disks are at rest; a lid that cannot
//! hold the bed is refused by `box.height`.

mod common;
use common::quick;
use grainbox::engine::step::Simulation;
use grainbox::run::observe::{bed_top, center_of_mass_y};
use grainbox::run::protocol::{self, RunError};

/// `sim` after `steps` more steps with the plates fixed, and the mean bottom and top plate forces
/// over the last 2,000 of them (dyn).
fn settle(mut sim: Simulation, steps: u64) -> (Simulation, f64, f64) {
    let (mut bottom, mut top) = (0.0, 0.0);
    for k in 0..steps {
        sim.step();
        if k + 2_000 >= steps {
            bottom += sim.bottom_force() / 2_000.0;
            top += sim.top_force() / 2_000.0;
        }
    }
    (sim, bottom, top)
}

/// The paper's bed (N = 100, W = 1 cm) comes to rest about 4 cm tall, a twelve-centimetre band
/// above the 0.3 area fraction of the insertion: a lid at 1.2× the rest height gets a poured bed,
/// every disk below the lid, and after the relaxation the same bed as in the open box: the bottom
/// plate carries the weight M g (the lid touches nothing), and the centre of mass is within 2 %.
#[test]
fn a_lid_at_1_2_times_the_rest_height_holds_the_same_bed_at_rest() {
    let open = quick(&[]).unwrap();
    assert!(!protocol::poured(&open));
    let (sim, bottom, _) = settle(protocol::build(&open).unwrap(), 60_000);
    let rest = bed_top(&sim);
    let y_open = center_of_mass_y(&sim);
    let weight: f64 = sim.particles().mass.iter().sum::<f64>() * 981.0;
    assert!((bottom / weight - 1.0).abs() < 0.01, "{bottom} {weight}");
    assert!((3.6..4.4).contains(&rest), "rest height {rest} cm");

    let h = 1.2 * rest;
    let lidded = quick(&[&format!("box.height={h}")]).unwrap();
    assert!(protocol::poured(&lidded));
    let sim = protocol::build(&lidded).unwrap();
    let poured_y = sim.particles().y.r[0].clone();
    let p = sim.particles();
    for i in 0..p.len() {
        assert!(p.y.value(i) + p.radius[i] < h, "disk {i} above the lid");
    }
    let (sim, bottom, top) = settle(sim, 60_000);
    assert!(bed_top(&sim) < h);
    assert_eq!(top, 0.0, "the lid presses on the bed");
    assert!((bottom / weight - 1.0).abs() < 0.01, "{bottom} {weight}");
    let y = center_of_mass_y(&sim);
    assert!((y / y_open - 1.0).abs() < 0.02, "{y} against {y_open}");
    // The same seed, the same poured bed.
    assert_eq!(
        protocol::build(&lidded).unwrap().particles().y.r[0],
        poured_y
    );
}

/// A lid below what the densest packing would fill is refused at once by `box.height`; one
/// above it but below the bed at rest stops the pour with the height the bed needs.
#[test]
fn a_lid_too_low_for_the_bed_is_refused_with_the_height_it_needs() {
    let e = quick(&["box.height=3.5"]).unwrap_err();
    assert!(e.contains("box.height") && e.contains("cannot fit"), "{e}");
    let scene = quick(&["box.height=4.05"]).unwrap();
    assert!(protocol::poured(&scene));
    let e = match protocol::build(&scene) {
        Err(e @ RunError::Pour { .. }) => e.to_string(),
        Err(e) => panic!("another error: {e}"),
        Ok(_) => panic!("a 4.05 cm lid over a 4 cm bed was accepted"),
    };
    assert!(
        e.starts_with("box.height = 4.05 cm:") && e.contains("raise box.height above"),
        "{e}"
    );
}

/// The CLI runs a poured scene to the end and `check` says it is poured.
#[test]
fn a_poured_scene_runs_from_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lid.h5");
    let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let sets = [
        "box.height=5".to_string(),
        format!("output.path={:?}", out.to_str().unwrap()),
        "run.measure_cycles=2".into(),
        "run.warmup_cycles=0".into(),
    ];
    let mut args = vec!["check".to_string(), cfg.to_str().unwrap().into()];
    for s in &sets {
        args.extend(["--set".into(), s.clone()]);
    }
    let o = common::bin().args(&args).output().unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("poured"));
    args[0] = "run".into();
    args.push("--quiet".into());
    let o = common::bin().args(&args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.exists());
}

/// Ctrl-C during a pour (before the run's first step): exit 130, one line naming the pour,
/// and no file left behind, since there is nothing to resume. 2,000 disks pour for ≈ 6.5·10⁴
/// steps, several seconds; the signal comes after one.
#[test]
fn an_interrupted_pour_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pour.h5");
    let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let child = common::bin()
        .args([
            "run",
            cfg.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--set", "box.height=6", "--set", "particles.count=2000"])
        .args(["--set", "box.width=20"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(1));
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(
        err.contains("pour phase") && err.contains("nothing written"),
        "{err}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
}
