//! `run.dt = "auto"` (docs/physics.md §9.4): the chosen step meets the tolerance against
//! independent truths (the spring–dashpot's closed-form restitution, a dt → 0 reference of the
//! stick–slip collisions), a larger one does not, and the CLI chooses, stores and refuses as
//! the README says.

mod common;

use grainbox::model::contact::{Collision, CundallStrack};
use grainbox::model::integrate::Integrator;
use grainbox::scene::config::{DtRule, Origin, Scene};
use grainbox::study::accuracy::{self, Disk, Partner};
use grainbox::study::timestep::{self, TOLERANCE_MARGIN};

fn quick(sets: &[&str]) -> Scene {
    let text = std::fs::read_to_string("configs/quick.toml").unwrap();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::from_toml(&text, Origin::File("quick.toml".into()), &sets).unwrap()
}

/// Every criterion, measured again at a step: restitution against the closed form, the
/// tangential impulse against the dt → 0 reference.
fn errors_at(law: &CundallStrack, integrator: Integrator, disk: Disk, dt: f64) -> Vec<f64> {
    let mut out = Vec::new();
    for partner in [Partner::Disk, Partner::Plate] {
        let r = accuracy::restitution(law, disk, partner, dt, integrator, accuracy::DEFAULT_PHASES);
        let truth = Collision::of(law, partner.effective_mass(disk.mass()));
        out.push(r.worst / truth.restitution);
        let reference = accuracy::stick_slip_reference(law, disk, partner);
        out.push(accuracy::stick_slip_error(
            law, disk, partner, dt, integrator, &reference,
        ));
    }
    out
}

/// Truth: the analytic restitution and the dt → 0 collisions. For the paper's law with and
/// without the onset correction, both integrators, at tolerances 10⁻² and 10⁻³: at the chosen
/// step every criterion is within the tolerance for the smallest and the mean disk; at the
/// binding limit × 1.5 (past the bisection and the margin) the binding disk misses it.
#[test]
fn the_chosen_step_meets_the_tolerance_and_a_larger_one_does_not() {
    for onset in [false, true] {
        for integrator in [Integrator::Gear5, Integrator::VelocityVerlet] {
            for tol in [1e-2, 1e-3] {
                let integ = match integrator {
                    Integrator::Gear5 => "gear5",
                    Integrator::VelocityVerlet => "verlet",
                };
                let scene = quick(&[
                    "run.dt=\"auto\"",
                    &format!("run.tolerance={tol:e}"),
                    &format!("run.integrator=\"{integ}\""),
                    &format!("contact.onset_correction={onset}"),
                ]);
                assert_eq!(scene.run.dt_rule, DtRule::Auto);
                let (scene, choice) = timestep::resolve(scene).unwrap();
                let choice = choice.unwrap();
                assert_eq!(scene.run.dt_rule, DtRule::Chosen);
                assert_eq!(scene.run.dt, choice.dt);
                let law = scene.contact;
                let density = scene.particles.density;
                let disks = [
                    scene.particles.radius.smallest(),
                    scene.particles.radius.mean,
                ]
                .map(|radius| Disk { radius, density });
                for disk in disks {
                    let e = errors_at(&law, integrator, disk, choice.dt);
                    assert!(
                        e.iter().all(|&x| x < tol),
                        "onset {onset} {integ} tol {tol}: errors {e:?} at {:e} s (disk {disk:?})",
                        choice.dt
                    );
                }
                let binding = choice
                    .limits
                    .iter()
                    .filter_map(|l| l.dt.map(|dt| (dt, &l.what)))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .unwrap();
                if binding.0 * TOLERANCE_MARGIN < choice.stability {
                    let disk = if binding.1.contains("smallest") {
                        disks[0]
                    } else {
                        disks[1]
                    };
                    let e = errors_at(&law, integrator, disk, 1.5 * binding.0);
                    assert!(
                        e.iter().any(|&x| x >= tol),
                        "onset {onset} {integ} tol {tol}: {} at 1.5 × {:e} s still met: {e:?}",
                        binding.1,
                        binding.0
                    );
                }
                eprintln!(
                    "onset {onset:<5} {integ:<6} tol {tol:e}: dt {:.3e} s, set by {}",
                    choice.dt,
                    choice.binding()
                );
            }
        }
    }
}

/// Truth: determinism. A resumed run chooses again: the same scene gives the same bits, and the
/// stored effective TOML holds the number, which reloads as a given step.
#[test]
fn the_choice_is_reproducible_and_stored_as_a_number() {
    let a = timestep::resolve(quick(&["run.dt=\"auto\""])).unwrap().0;
    let b = timestep::resolve(quick(&["run.dt=\"auto\"", "run.seed=7"]))
        .unwrap()
        .0;
    assert_eq!(a.run.dt.to_bits(), b.run.dt.to_bits());
    let fresh = timestep::choose(&a);
    assert_eq!(fresh.dt.to_bits(), a.run.dt.to_bits());
    let stored = Scene::from_stored(&a.effective_toml, Origin::Stored("x".into()), None).unwrap();
    assert_eq!(stored.run.dt_rule, DtRule::Given);
    assert_eq!(stored.run.dt.to_bits(), a.run.dt.to_bits());
    assert_eq!(stored.run.tolerance, 1e-3);
}

/// Truth: the README's promise for bad input — one line naming the key and value, exit 2 —
/// and a run with `"auto"` writes the chosen step and the tolerance into the run file.
#[test]
fn cli_chooses_stores_and_refuses() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.h5");
    let o = common::bin()
        .args(["run", "configs/quick.toml", "--quiet", "--out"])
        .arg(&out)
        .args(["--set", "run.dt=\"auto\"", "--set", "run.tolerance=1e-2"])
        .args([
            "--set",
            "run.relax_steps=2000",
            "--set",
            "run.warmup_cycles=0",
        ])
        .args(["--set", "run.measure_cycles=1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = grainbox::io::runfile::RunFile::open(&out).unwrap();
    let chosen = timestep::resolve(quick(&["run.dt=\"auto\"", "run.tolerance=1e-2"]))
        .unwrap()
        .0
        .run
        .dt;
    assert_eq!(f.scene.run.dt.to_bits(), chosen.to_bits());
    assert_eq!(f.scene.run.tolerance, 1e-2);

    for (set, key) in [
        ("run.dt=\"fast\"", "run.dt"),
        ("run.tolerance=0.7", "run.tolerance"),
        ("run.tolerance=-1e-3", "run.tolerance"),
        ("run.tolerance=\"auto\"", "run.tolerance"),
    ] {
        let o = common::bin()
            .args(["check", "configs/quick.toml", "--set", set])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{set}: {err}");
        assert!(err.contains(key), "{set}: {err}");
    }

    let o = common::bin()
        .args(["check", "configs/quick.toml", "--set", "run.dt=\"auto\""])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    assert!(text.contains("run.dt = \"auto\""), "{text}");
    assert!(text.contains("stick-slip tangential impulse"), "{text}");
}
