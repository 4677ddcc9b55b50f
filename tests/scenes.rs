//! The classic vibrated-bed scenes of configs/ against the known results (slow: run with
//! `cargo test --release --test scenes -- --ignored`, as .ci/run does).

use std::path::{Path, PathBuf};
use std::process::Command;

use grainbox::io::runfile::RunFile;
use grainbox::study::analysis::flow::{rolls, Rolls};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
}

/// Run `configs/<name>` with `sets` into `out` (a child process each, so that several run side
/// by side).
fn start(name: &str, out: &Path, sets: &[&str]) -> std::process::Child {
    let mut c = Command::new(env!("CARGO_BIN_EXE_grainbox"));
    c.arg("run")
        .arg(config(name))
        .args(["--quiet", "--out"])
        .arg(out);
    for s in sets {
        c.args(["--set", s]);
    }
    c.stdout(std::process::Stdio::null()).spawn().unwrap()
}

fn rolls_of(out: &Path) -> Rolls {
    let f = RunFile::open(out).unwrap();
    let flow = f
        .fields
        .as_ref()
        .and_then(|m| m.flow.as_ref())
        .expect("a flow field");
    rolls(flow).expect("both bands seen")
}

/// Truth: the experiments (Knight, Jaeger & Nagel 1993; Ehrichs et al. 1995) and 2D simulations
/// since: between frictional walls a bed shaken at Γ ≈ 4 convects, down along the walls and up
/// in the middle; with frictionless walls the rolls vanish. configs/convection.toml (wall
/// μ = 0.5) against the same scene with μ_w = 0, two seeds each. Measured (docs/physics.md §20):
/// roll speed 1.33 and 1.12 cm/s (seeds 1, 2) with μ_w = 0.5, −0.14 and −0.33 cm/s with μ_w = 0
/// (no downward flow at the walls); 0.88 cm/s at μ_w = 0.25 and 1.61 at μ_w = 1.
#[test]
#[ignore = "slow: cargo test --release --test scenes -- --ignored"]
fn convection_goes_down_the_frictional_walls_and_stops_without_friction() {
    let dir = tempfile::tempdir().unwrap();
    let mut runs = Vec::new();
    for seed in [1, 2] {
        for mu in ["0.5", "0"] {
            let out = dir.path().join(format!("mu{mu}_s{seed}.h5"));
            let sets = [format!("contact.wall.mu={mu}"), format!("run.seed={seed}")];
            let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
            runs.push((mu, seed, out.clone(), start("convection.toml", &out, &sets)));
            if runs.len() % 2 == 0 {
                for (_, _, _, child) in runs.iter_mut().rev().take(2) {
                    assert!(child.wait().unwrap().success());
                }
            }
        }
    }
    for (mu, seed, out, _) in &runs {
        let r = rolls_of(out);
        eprintln!("wall mu = {mu}, seed {seed}: {r:?}");
        if *mu == "0.5" {
            assert!(
                r.walls < -0.5 && r.middle > 0.3,
                "mu_w = 0.5, seed {seed}: {r:?}"
            );
            assert!(r.speed > 0.7, "mu_w = 0.5, seed {seed}: {r:?}");
        } else {
            assert!(r.walls > -0.3, "frictionless walls, seed {seed}: {r:?}");
            assert!(r.speed < 0.3, "frictionless walls, seed {seed}: {r:?}");
        }
    }
}

/// The packing fractions of a tapped run's file (tap counts, φ), from `analyze`'s reading.
fn compaction_of(out: &Path) -> grainbox::study::analysis::taps::Compaction {
    let f = RunFile::open(out).unwrap();
    let a = grainbox::study::analysis::run::RunAnalysis::compute(&f).unwrap();
    a.compaction.expect("a tapped run")
}

/// Mean φ over the measurements after taps `from..=to`.
fn mean_phi(c: &grainbox::study::analysis::taps::Compaction, from: f64, to: f64) -> f64 {
    let v: Vec<f64> = (0..c.taps.len())
        .filter(|&k| (from..=to).contains(&c.taps[k]))
        .map(|k| c.phi[k])
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

/// Truth: the Chicago experiments (Knight et al. 1995; Nowak et al. 1998): a loose bed tapped
/// at Γ of a few g compacts, fast over the first taps and then slower than any power of the
/// tap count, towards a steady packing that is looser the harder the taps. configs/tapping.toml
/// (Γ = 2) and the same bed at Γ = 4, 60 taps each. Measured (docs/physics.md §22, 300 taps):
/// Γ = 2 from 0.820 to 0.840 within ~30 taps, Γ = 4 to 0.828 with three times the scatter.
#[test]
#[ignore = "slow: cargo test --release --test scenes -- --ignored"]
fn tapping_compacts_a_loose_bed_and_harder_taps_leave_it_looser() {
    let dir = tempfile::tempdir().unwrap();
    let gentle = dir.path().join("gamma2.h5");
    let hard = dir.path().join("gamma4.h5");
    let mut runs = [
        start("tapping.toml", &gentle, &["run.measure_cycles=300"]),
        start(
            "tapping.toml",
            &hard,
            &["run.measure_cycles=300", "drive.amplitude=0.1104"],
        ),
    ];
    for r in &mut runs {
        assert!(r.wait().unwrap().success());
    }
    let (g2, g4) = (compaction_of(&gentle), compaction_of(&hard));
    assert_eq!(g2.taps.len(), 61, "{:?}", g2.taps);
    let (early, late) = (mean_phi(&g2, 0.0, 3.0), mean_phi(&g2, 41.0, 60.0));
    let late4 = mean_phi(&g4, 41.0, 60.0);
    eprintln!(
        "Gamma = 2: phi {early:.4} over taps 0-3, {late:.4} over 41-60 (d phi/d ln n {:.4}); \
         Gamma = 4: {late4:.4} over 41-60",
        g2.log_slope
    );
    assert!(late - early > 0.008, "{early} -> {late}");
    assert!(g2.log_slope > 0.0);
    assert!(late - late4 > 0.005, "Gamma 2 {late}, Gamma 4 {late4}");
}

/// The intruder's way up in a brazil_nut.toml run (`analyze`'s reading of the snapshots).
fn intruder_of(out: &Path) -> grainbox::study::analysis::intruder::Intruder {
    let f = RunFile::open(out).unwrap();
    let a = grainbox::study::analysis::run::RunAnalysis::compute(&f).unwrap();
    a.intruder.expect("an intruder")
}

/// Truth: the Brazil-nut effect (Rosato et al. 1987; Knight, Jaeger & Nagel 1993; Duran et al.
/// 1993): a large intruder at the bottom of a bed shaken at a few g rises to the surface, faster
/// the harder the shaking. configs/brazil_nut.toml (Γ = 4) and the same bed at Γ = 3, 60
/// cycles each. Measured (docs/physics.md §23): the intruder surfaces after 41 cycles at Γ = 4,
/// later at Γ = 3 and sooner at Γ = 5.
#[test]
#[ignore = "slow: cargo test --release --test scenes -- --ignored"]
fn the_intruder_rises_to_the_surface_faster_under_harder_shaking() {
    let dir = tempfile::tempdir().unwrap();
    let csv = config("brazil_nut.csv");
    let initial = format!("particles.initial={:?}", csv.to_str().unwrap());
    let (g4, g3) = (dir.path().join("g4.h5"), dir.path().join("g3.h5"));
    let mut runs = [
        start("brazil_nut.toml", &g4, &[&initial, "run.measure_cycles=60"]),
        start(
            "brazil_nut.toml",
            &g3,
            &[&initial, "run.measure_cycles=60", "drive.amplitude=0.1864"],
        ),
    ];
    for r in &mut runs {
        assert!(r.wait().unwrap().success());
    }
    let (b4, b3) = (intruder_of(&g4), intruder_of(&g3));
    // The bed period-doubles: means over cycles 21–40 smooth the alternation.
    let mid = |b: &grainbox::study::analysis::intruder::Intruder| {
        b.height[21..=40].iter().sum::<f64>() / 20.0
    };
    let (m4, m3) = (mid(&b4), mid(&b3));
    eprintln!(
        "Gamma = 4: surfaced after {:?} cycles, Gamma = 3: {:?}; mean heights over cycles \
         21-40: {m4:.3}, {m3:.3} cm",
        b4.surfaced, b3.surfaced
    );
    // At rest on the plate before the drive: the centre one radius up, to the overlap.
    assert!((b4.height[0] - 0.4).abs() < 0.01, "{}", b4.height[0]);
    let up4 = b4
        .surfaced
        .expect("the intruder surfaces at Gamma = 4 within 60 cycles");
    assert!(up4 > 5.0 && up4 < 60.0, "{up4}");
    // Slower at Γ = 3: later at the surface (or not yet), and lower on the way.
    assert!(
        b3.surfaced.is_none_or(|c| c > up4),
        "{:?} {up4}",
        b3.surfaced
    );
    assert!(m3 < m4, "{m3} {m4}");
}

/// Truth: size segregation in a shaken mixture (Rosato, Strandburg, Prinz & Swendsen 1987;
/// Knight, Jaeger & Nagel 1993): the large disks of a randomly mixed bed rise above the small
/// ones. configs/mixture.toml (30 disks of radius 0.2 cm among 300 of 0.1 cm, Γ = 4 between
/// frictional walls), 300 cycles. Measured (docs/physics.md §24): the large species' mean height
/// above the small one's is 0.04 cm over the first 10 cycles and 0.46 cm over cycles 150–300.
#[test]
#[ignore = "slow: cargo test --release --test scenes -- --ignored"]
fn the_large_disks_of_a_mixture_rise_above_the_small_ones() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mixture.h5");
    let mut run = start("mixture.toml", &out, &["run.measure_cycles=300"]);
    assert!(run.wait().unwrap().success());
    let f = RunFile::open(&out).unwrap();
    let ys = &f.series.y_species;
    assert_eq!((ys[0].0.as_str(), ys[1].0.as_str()), ("small", "large"));
    let spc = f.scene.run.samples_per_cycle as usize;
    let lift = |from: usize, to: usize| {
        let (s, l) = (
            &ys[0].1[from * spc..to * spc],
            &ys[1].1[from * spc..to * spc],
        );
        (l.iter().sum::<f64>() - s.iter().sum::<f64>()) / s.len() as f64
    };
    let (early, late) = (lift(0, 10), lift(150, 300));
    eprintln!("large above small: {early:.3} cm over cycles 0-10, {late:.3} cm over 150-300");
    // Inserted at random: within a small radius of each other at first.
    assert!(early.abs() < 0.1, "{early}");
    assert!(late > 0.25 && late > early + 0.2, "{early} {late}");
}
