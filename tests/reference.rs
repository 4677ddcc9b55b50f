//! Stored reference runs (tests/reference/): every scene must reproduce its stored run, and the
//! test must fail when the physics changes (the test of the test). `grainbox compare` exit codes:
//! 0 agree, 1 differ, 2 unusable input.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::bin;

fn reference_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference")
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

/// Run reference scene `name` (with `--set` overrides) into `dir`; the file written.
fn run_scene(dir: &Path, name: &str, sets: &[&str]) -> PathBuf {
    let out = dir.join(format!("{name}-{}.h5", sets.len()));
    let cfg = reference_dir().join(format!("{name}.toml"));
    let mut args = vec![
        "run",
        cfg.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = run(&args);
    assert!(o.status.success(), "{name}: {}", text(&o));
    out
}

fn compare(a: &Path, b: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["compare", a.to_str().unwrap(), b.to_str().unwrap()];
    args.extend(extra);
    run(&args)
}

fn scenes() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(reference_dir())
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn every_reference_scene_reproduces_its_stored_run() {
    let dir = tempfile::tempdir().unwrap();
    let names = scenes();
    assert!(names.len() >= 3, "reference scenes: {names:?}");
    for name in names {
        let stored = reference_dir().join(format!("{name}.h5"));
        assert!(
            stored.exists(),
            "{name}: no stored run {}",
            stored.display()
        );
        let new = run_scene(dir.path(), &name, &[]);
        let o = compare(&stored, &new, &[]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{name} no longer reproduces its reference run (if the change is intended, \
             regenerate with `grainbox run tests/reference/{name}.toml --update-reference` and \
             update tests/reference/README.md):\n{}",
            text(&o)
        );
    }
}

/// The test of the test: a 2 % stiffer normal spring must make the comparison fail, naming the
/// series that moved.
#[test]
fn a_small_change_of_k_n_fails_the_reference_comparison() {
    let dir = tempfile::tempdir().unwrap();
    for name in scenes() {
        let stored = reference_dir().join(format!("{name}.h5"));
        let changed = run_scene(dir.path(), &name, &["contact.k_n=1.02e5"]);
        let o = compare(&stored, &changed, &[]);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {t}");
        assert!(t.contains("series y_exp") && t.contains("DIFFERS"), "{t}");
        assert!(t.contains("config differs: contact.k_n"), "{t}");
    }
}

/// A change of the last bit of the density (a round-off-sized perturbation, like a build that
/// sums in another order) parts the trajectories, so the sample-by-sample level fails; the
/// statistics agree within their errors. A real change of the dissipation (γ_n four times: the
/// restitution goes from 0.96 to 0.85) fails the statistical level too. (γ_n doubled, 0.96 to
/// 0.92, is within the power of these 20-disk runs only for some realisations: 4.4 σ and 2.8 σ
/// in mean τ for two of the scenes in runs of an engine that summed in another order.)
#[test]
fn round_off_passes_statistically_and_a_physics_change_does_not() {
    let dir = tempfile::tempdir().unwrap();
    for name in scenes() {
        let stored = reference_dir().join(format!("{name}.h5"));
        let ulp = run_scene(
            dir.path(),
            &name,
            &["particles.density=0.10000000000000002"],
        );
        let o = compare(&stored, &ulp, &[]);
        assert_eq!(o.status.code(), Some(1), "{name}: {}", text(&o));
        let o = compare(&stored, &ulp, &["--statistical"]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", text(&o));

        let damped = run_scene(dir.path(), &name, &["contact.gamma_n=800"]);
        let o = compare(&stored, &damped, &["--statistical"]);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {t}");
        assert!(t.contains("mean tau"), "{name}: {t}");
    }
}

#[test]
fn unusable_inputs_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = reference_dir().join("n20_f100_A0.01.h5");

    let text_file = d.join("notes.h5");
    std::fs::write(&text_file, "not an HDF5 file\n").unwrap();

    let bytes = std::fs::read(&good).unwrap();
    let truncated = d.join("truncated.h5");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();

    let foreign = d.join("foreign.h5");
    {
        let f = hdf5::File::create(&foreign).unwrap();
        f.new_dataset::<f64>()
            .shape([3])
            .create("x")
            .unwrap()
            .write_raw(&[1.0, 2.0, 3.0])
            .unwrap();
    }

    let incomplete = d.join("incomplete.h5");
    std::fs::copy(&good, &incomplete).unwrap();
    {
        let f = hdf5::File::open_rw(&incomplete).unwrap();
        f.delete_attr("complete").unwrap();
        f.new_attr::<bool>()
            .shape(())
            .create("complete")
            .unwrap()
            .write_scalar(&false)
            .unwrap();
    }

    let short = run_scene(d, "n20_f100_A0.01", &["run.measure_cycles=2"]);

    for (bad, needle) in [
        (d.join("missing.h5"), "no such file"),
        (text_file, "not an HDF5 file"),
        (truncated, "truncated"),
        (foreign, "not a grainbox run file"),
        (incomplete, "complete = false"),
        (short, "at least 4"),
    ] {
        for (a, b) in [(&good, &bad), (&bad, &good)] {
            let o = compare(a, b, &[]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{}: {}", bad.display(), text(&o));
            assert!(err.contains(needle), "{}: {err}", bad.display());
            assert_eq!(err.trim_end().lines().count(), 1, "{err}");
            assert!(o.stdout.is_empty(), "{}", text(&o));
        }
    }
}

/// Two seeds are two packings: the statistical mode compares what is comparable across packings
/// (the expansion y_exp, not the height y; the pressures in units of the bed's weight per width,
/// whose time mean is 1 by the momentum balance of the bed) and names the pair as different
/// packings; a same-seed comparison does not.
#[test]
fn seeds_are_compared_on_quantities_comparable_across_packings() {
    let dir = tempfile::tempdir().unwrap();
    let name = "n20_f100_A0.01";
    let stored = reference_dir().join(format!("{name}.h5"));
    let other = run_scene(dir.path(), name, &["run.seed=7"]);
    let o = compare(&stored, &other, &["--statistical", "--all"]);
    let t = text(&o);
    assert!(t.contains("different packings (run.seed)"), "{t}");
    assert!(t.contains("\"same physics?\" is --statistical"), "{t}");
    assert!(t.contains("mean y_exp"), "{t}");
    assert!(!t.contains("y_rest"), "{t}");
    // mean p_o/(Mg/W) = 1 in both runs: the plates carry the bed's weight on time average.
    let row = t
        .lines()
        .find(|l| l.starts_with("mean p_o/(Mg/W)"))
        .unwrap_or_else(|| panic!("no p_o row: {t}"));
    let v: Vec<f64> = row
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    assert!(v.len() >= 2, "{row}");
    for x in &v[..2] {
        assert!((x - 1.0).abs() < 0.02, "{row}");
    }
    let same = compare(&stored, &stored, &["--statistical"]);
    assert_eq!(same.status.code(), Some(0));
    assert!(!text(&same).contains("different packings"));
}
