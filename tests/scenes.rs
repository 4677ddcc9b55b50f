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
