//! End-to-end tests of the `grainbox` binary: bad input, the HDF5 layout, reproducibility.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::bin;

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("grainbox starts")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A short protocol of the paper's physics: enough to exercise every output, quick in CI.
const SHORT: [&str; 6] = [
    "--set",
    "run.relax_steps=10000",
    "--set",
    "run.warmup_cycles=1",
    "--set",
    "run.measure_cycles=4",
];

#[test]
fn bad_configs_exit_2_naming_the_key_and_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bad.h5");
    let out_s = out.to_str().unwrap();
    // (override, key the message must name)
    let cases: &[(&str, &str)] = &[
        ("contact.k_nn=1e5", "contact.k_nn"),            // unknown key
        ("nosuch.key=1", "nosuch.key"),                  // unknown section
        ("run.dt=\"fast\"", "run.dt"),                   // wrong type
        ("particles.count=1.5", "particles.count"),      // wrong type (not an integer)
        ("contact.k_n=0", "contact.k_n"),                // non-positive stiffness
        ("contact.k_n=-1e5", "contact.k_n"),             // non-positive stiffness
        ("particles.density=-0.1", "particles.density"), // non-positive density
        ("run.dt=0", "run.dt"),                          // non-positive dt
        ("box.width=-1", "box.width"),                   // non-positive width
        ("drive.frequency=0", "drive.frequency"),        // non-positive frequency
        ("drive.amplitude=-0.01", "drive.amplitude"),    // negative amplitude
        ("particles.radius.min=0.2", "particles.radius.min"), // min > max
        ("box.height=2", "box.height"),                  // bed cannot be inserted
        ("run.dt=nan", "run.dt"),                        // not finite
        ("particles.radius.mean=5", "particles.radius.mean"), // no mass inside [min, max]
        ("run.samples_per_cycle=1000000", "run.samples_per_cycle"), // sample interval < dt
        ("contact.shear_truncation=1", "contact.shear_truncation"), // wrong type
    ];
    for (set, key) in cases {
        let o = run(&[
            "run",
            config("quick.toml").to_str().unwrap(),
            "--quiet",
            "--out",
            out_s,
            "--set",
            set,
        ]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "--set {set}: {err}");
        assert!(
            err.contains(key),
            "--set {set}: message does not name {key}: {err}"
        );
        assert!(
            err.contains("--set"),
            "--set {set}: message does not name its origin: {err}"
        );
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "--set {set}: not one line: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists(), "--set {set}: output file left behind");
    }

    // The same classes from a file: the message names the file.
    let bad = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(config("quick.toml"))
        .unwrap()
        .replace("k_n = 1.0e5", "k_n = -3.0");
    std::fs::write(&bad, text).unwrap();
    let o = run(&["check", bad.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("contact.k_n = -3.0"),
        "{err}"
    );

    let typo = dir.path().join("typo.toml");
    let text = std::fs::read_to_string(config("quick.toml"))
        .unwrap()
        .replace("gamma_n =", "gama_n =");
    std::fs::write(&typo, text).unwrap();
    let o = run(&["check", typo.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("contact.gama_n"), "{}", stderr(&o));

    let o = run(&["check", "/nonexistent/scene.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/scene.toml"));

    let garbage = dir.path().join("garbage.toml");
    std::fs::write(&garbage, "[particles\ncount = ").unwrap();
    let o = run(&["check", garbage.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not valid TOML"), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
}

/// Hostile files through the real binary (`check` and `run`): exit 2, exactly one stderr line
/// beginning `grainbox: ` and naming the key where there is one, never a panic, no output file.
#[test]
fn hostile_files_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let quick = std::fs::read_to_string(config("quick.toml")).unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let long = format!("{quick}\n[x]\ny = \"{}\"", "z".repeat(1 << 20));
    let deep = format!("{} = 1\n{quick}", vec!["a"; 100_000].join("."));
    let nested = format!("{quick}\nq = {}1{}", "[".repeat(10_000), "]".repeat(10_000));
    // (file, the text the message must contain)
    let cases: Vec<(std::path::PathBuf, &str)> = vec![
        (write("empty.toml", b""), "particles.count"),
        (
            write("binary.toml", &[0xff, 0xfe, 0, 0x80, b'\n', 0xc3]),
            "cannot read",
        ),
        (
            write("half.toml", &quick.as_bytes()[..quick.len() / 2]),
            "half.toml",
        ),
        (
            write(
                "nan.toml",
                quick.replace("dt = 5.0e-6", "dt = nan").as_bytes(),
            ),
            "run.dt",
        ),
        (
            write(
                "inf.toml",
                quick.replace("k_n = 1.0e5", "k_n = -inf").as_bytes(),
            ),
            "contact.k_n",
        ),
        (
            write(
                "huge_n.toml",
                quick
                    .replace("count = 100 ", "count = 1000000000 ")
                    .as_bytes(),
            ),
            "estimated",
        ),
        (
            write(
                "dt.toml",
                quick.replace("dt = 5.0e-6", "dt = 7e-5").as_bytes(),
            ),
            "stability limit",
        ),
        (
            write(
                "stroke.toml",
                quick
                    .replace("amplitude = 0.01", "amplitude = 1e5")
                    .as_bytes(),
            ),
            "drive.amplitude",
        ),
        (
            write(
                "radius.toml",
                quick.replace("mean = 0.1", "mean = 0.9").as_bytes(),
            ),
            "particles.radius.mean",
        ),
        (write("long.toml", long.as_bytes()), "x.y"),
        (write("deep.toml", deep.as_bytes()), "not valid TOML"),
        (write("nested.toml", nested.as_bytes()), "not valid TOML"),
        (
            write("dup.toml", format!("{quick}\n[run]\ndt = 1e-6").as_bytes()),
            "not valid TOML",
        ),
        (write("newline\nname.toml", b"[a"), "not valid TOML"),
        (dir.path().to_path_buf(), "cannot read"),
    ];
    let out = dir.path().join("out.h5");
    for (file, needle) in &cases {
        for cmd in ["check", "run"] {
            let mut args = vec![cmd, file.to_str().unwrap()];
            if cmd == "run" {
                args.extend(["--quiet", "--out", out.to_str().unwrap()]);
            }
            let o = run(&args);
            let err = stderr(&o);
            let name = file.file_name().unwrap().to_string_lossy();
            assert_eq!(o.status.code(), Some(2), "{cmd} {name}: {err}");
            assert_eq!(err.trim_end().lines().count(), 1, "{cmd} {name}: {err}");
            assert!(err.starts_with("grainbox: "), "{cmd} {name}: {err}");
            assert!(
                err.contains(needle),
                "{cmd} {name}: lacks `{needle}`: {err}"
            );
            assert!(!err.contains("panicked"), "{cmd} {name}: {err}");
            assert!(err.len() < 1000, "{cmd} {name}: {} bytes", err.len());
            assert!(!out.exists(), "{cmd} {name}: output file left behind");
        }
    }
}

#[test]
fn check_prints_the_derived_numbers() {
    let o = run(&["check", config("lee_A0.01_f100.toml").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "N ",
        "Mg/W",
        "Gamma",
        "v_w",
        "t_c",
        "e_w",
        "t_c/dt",
        "total steps",
    ] {
        assert!(text.contains(needle), "missing {needle}:\n{text}");
    }
    // Γ = A(2πf)²/g = 0.01·(200π)²/981 = 4.0243 (docs/physics.md §15, driving table).
    assert!(text.contains("4.0243"), "{text}");
    // Under-resolved contacts are warned about.
    let o = run(&[
        "check",
        config("lee_A0.01_f100.toml").to_str().unwrap(),
        "--set",
        "run.dt=5e-5",
    ]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("warning: t_c/dt"));
    // A wide radius spread: mean disks are resolved (t_c/dt ≈ 86) but the smallest are not.
    let o = run(&[
        "check",
        config("lee_A0.01_f100.toml").to_str().unwrap(),
        "--set",
        "particles.radius.std=0.04",
        "--set",
        "particles.radius.min=0.02",
        "--set",
        "particles.radius.max=0.2",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("warning: t_c/dt") && text.contains("smallest"),
        "{text}"
    );
    // The paper's box (H = 1e4) is out of reach; a 4.3 cm lid over a bed shaken at Γ = 40 is not
    // (the stress suite sees such a bed hit it within a few hundred steps).
    let o = run(&["check", config("lee_A0.01_f100.toml").to_str().unwrap()]);
    assert!(!String::from_utf8_lossy(&o.stdout).contains("top plate"));
    let o = run(&[
        "check",
        config("lee_A0.01_f100.toml").to_str().unwrap(),
        "--set",
        "particles.count=30",
        "--set",
        "box.height=4.3",
        "--set",
        "drive.amplitude=0.1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("warning: the top plate"), "{text}");
}

fn read_series(file: &hdf5::File, name: &str) -> Vec<f64> {
    file.dataset(&format!("series/{name}"))
        .unwrap()
        .read_raw::<f64>()
        .unwrap()
}

#[test]
fn quick_run_writes_the_whole_layout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("quick.h5");
    let cfg = config("quick.toml");
    let mut args = vec![
        "run",
        cfg.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(&SHORT);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let f = hdf5::File::open(&out).unwrap();
    let complete: bool = f.attr("complete").unwrap().read_scalar().unwrap();
    assert!(complete);
    let config_text: hdf5::types::VarLenUnicode = f.attr("config").unwrap().read_scalar().unwrap();
    // The stored config is the effective one: overrides and --out applied, and it parses back.
    assert!(config_text.as_str().contains("measure_cycles = 4"));
    assert!(config_text.as_str().contains(out.to_str().unwrap()));
    grainbox::scene::config::Scene::from_toml(
        config_text.as_str(),
        grainbox::scene::config::Origin::Default,
        &[],
    )
    .unwrap();
    for a in [
        "seed",
        "version",
        "git_rev",
        "steps",
        "wall_seconds",
        "complete",
    ] {
        assert!(f.attr(a).is_ok(), "missing root attribute {a}");
    }
    let n = 4 * 100;
    for (name, _) in grainbox::run::observe::SERIES {
        let ds = f.dataset(&format!("series/{name}")).unwrap();
        assert_eq!(ds.shape(), vec![n], "series/{name}");
        assert!(ds.attr("units").is_ok(), "series/{name} has no units");
        let what = ds
            .attr("description")
            .and_then(|a| a.read_scalar::<hdf5::types::VarLenUnicode>())
            .unwrap_or_else(|e| panic!("series/{name} has no description: {e}"));
        assert!(what.len() > 10, "series/{name}: {what}");
    }
    let fields = f.group("fields").unwrap();
    for name in ["density", "v_y", "temperature"] {
        let ds = fields.dataset(name).unwrap();
        assert_eq!(ds.shape(), vec![100, 40], "fields/{name}");
        assert!(ds.attr("units").is_ok());
    }
    assert_eq!(fields.dataset("y_edges").unwrap().shape(), vec![41]);
    assert_eq!(fields.dataset("phase_edges").unwrap().shape(), vec![101]);
    assert!(fields.dataset("y_edges").unwrap().attr("units").is_ok());
    let summary = f.group("summary").unwrap();
    for q in ["y_exp", "v_y", "tau", "p_o"] {
        for s in ["mean", "std"] {
            assert!(summary.attr(&format!("{q}_{s}")).is_ok(), "summary {q}_{s}");
        }
    }
    for a in ["y_rest", "total_mass", "weight_per_width", "drive_Gamma"] {
        assert!(summary.attr(a).is_ok(), "summary {a}");
    }

    // Physics of the file, against identities rather than stored numbers.
    let t = read_series(&f, "t");
    let dt_s = 1.0 / (100.0 * 100.0);
    for (k, w) in t.windows(2).enumerate() {
        assert!(
            (w[1] - w[0] - dt_s).abs() < 1e-9,
            "sample {k}: interval {}",
            w[1] - w[0]
        );
    }
    // The plate follows A sin(2π f t).
    let wall = read_series(&f, "wall_y");
    for (ti, wi) in t.iter().zip(&wall) {
        assert!((wi - 0.01 * (std::f64::consts::TAU * 100.0 * ti).sin()).abs() < 1e-12);
    }
    // Momentum balance: the mean impulse-averaged bottom pressure is Mg/W up to M ΔV_y/(W T),
    // and |ΔV_y| is bounded by twice the largest |V_y| seen.
    let p_o = read_series(&f, "p_o");
    let v_y = read_series(&f, "v_y");
    let m: f64 = summary.attr("total_mass").unwrap().read_scalar().unwrap();
    let mg_w: f64 = summary
        .attr("weight_per_width")
        .unwrap()
        .read_scalar()
        .unwrap();
    let mean_p = p_o.iter().sum::<f64>() / p_o.len() as f64;
    let vmax = v_y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let bound = m * 2.0 * vmax / (1.0 * n as f64 * dt_s);
    assert!(
        (mean_p - mg_w).abs() <= bound,
        "mean p_o {mean_p} vs Mg/W {mg_w} (bound {bound})"
    );
}

#[test]
fn same_seed_same_series_other_seed_differs() {
    let dir = tempfile::tempdir().unwrap();
    let go = |name: &str, seed: &str| {
        let out = dir.path().join(name);
        let seed_set = format!("run.seed={seed}");
        let cfg = config("quick.toml");
        let mut args = vec![
            "run",
            cfg.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--set",
            &seed_set,
        ];
        args.extend_from_slice(&SHORT);
        let o = run(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let f = hdf5::File::open(&out).unwrap();
        grainbox::run::observe::SERIES
            .iter()
            .map(|(n, _)| read_series(&f, n))
            .collect::<Vec<_>>()
    };
    let a = go("a.h5", "5");
    let b = go("b.h5", "5");
    let c = go("c.h5", "6");
    for (k, (sa, sb)) in a.iter().zip(&b).enumerate() {
        let same = sa.iter().zip(sb).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(
            same,
            "series {} differs between identical runs",
            grainbox::run::observe::SERIES[k].0
        );
    }
    assert_ne!(a[2], c[2], "a different seed gave the same y_exp");
}

/// `output.y_bins = 0`: a complete file whose `/fields` group holds no datasets, only a
/// description; the series and summary are all there.
#[test]
fn zero_y_bins_writes_no_field_datasets() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nofields.h5");
    let cfg = config("quick.toml");
    let mut args = vec![
        "run",
        cfg.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "output.y_bins=0",
    ];
    args.extend_from_slice(&SHORT);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let f = hdf5::File::open(&out).unwrap();
    let complete: bool = f.attr("complete").unwrap().read_scalar().unwrap();
    assert!(complete);
    let fields = f.group("fields").unwrap();
    assert!(fields.member_names().unwrap().is_empty());
    assert!(fields.attr("description").is_ok());
    assert_eq!(read_series(&f, "tau").len(), 4 * 100);
    assert!(f.group("summary").unwrap().attr("tau_mean").is_ok());
}

/// A reader that closes the pipe early (`grainbox check … | head -1`) ends the program quietly:
/// no "internal error", no panic message on stderr.
#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::process::Stdio;
    let mut child = bin()
        .arg("check")
        .arg(config("quick.toml"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close our end before the program prints (it validates and derives first), so that every
    // write it makes meets a closed pipe.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !err.contains("internal error") && !err.contains("panicked"),
        "{err}"
    );
}

/// Truth: the README's conventions. `--version` names the git revision the run files store;
/// `-q` and `-o` are `--quiet` and `--out`; `run` says what `check` warns about (here an
/// under-resolved contact, t_c/dt < 20) before running; `check` without gravity says Γ is
/// undefined instead of printing inf; `compare --help` shows its default as written.
#[test]
fn short_flags_version_and_warnings() {
    let o = run(&["--version"]);
    let v = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success() && v.contains("(git "), "{v}");
    if let Some(rev) = option_env!("GRAINBOX_GIT_REV") {
        assert!(v.contains(rev), "{v}");
    }

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w.h5");
    let quick = config("quick.toml");
    let o = bin()
        .arg("run")
        .arg(&quick)
        .args(["-q", "-o"])
        .arg(&out)
        .args(["--set", "run.dt=5e-5", "--set", "run.relax_steps=100"])
        .args([
            "--set",
            "run.warmup_cycles=0",
            "--set",
            "run.measure_cycles=1",
        ])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.exists());
    assert!(
        err.contains("warning: t_c/dt") && err.contains("under-resolved"),
        "{err}"
    );

    let o = bin()
        .arg("check")
        .arg(&quick)
        .args(["--set", "box.gravity=0"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(text.contains("undefined (box.gravity = 0)"), "{text}");
    assert!(!text.contains("inf"), "{text}");

    let o = run(&["compare", "--help"]);
    let help = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(help.contains("--sample-tolerance <REL>"), "{help}");
    assert!(help.contains("[default: 1e-9]"), "{help}");
}

/// Truth: the schema. The stored config is the resolved scene: every key the schema accepts is
/// in it with its value (but those of another drive waveform), defaults included (here `run.integrator`, `run.skin`,
/// `contact.onset_correction` and `theory.*` are not in quick.toml), so a file still describes
/// its run after a default changes.
#[test]
fn stored_config_names_every_key() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.h5");
    let o = bin()
        .arg("run")
        .arg(config("quick.toml"))
        .args(["-q", "-o"])
        .arg(&out)
        .args([
            "--set",
            "run.relax_steps=100",
            "--set",
            "run.warmup_cycles=0",
        ])
        .args(["--set", "run.measure_cycles=1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let f = grainbox::io::runfile::RunFile::open(&out).unwrap();
    // The keys only another waveform reads (a sine's file would refuse them on re-reading).
    let other_drives = ["drive.harmonics", "drive.tap_every"];
    for key in grainbox::scene::config::schema_keys() {
        // A mixture's tables replace count, density and radius; this scene has one kind.
        if key == "particles.species" {
            assert!(f.config["particles"].get("species").is_none());
            continue;
        }
        if other_drives.contains(&key) {
            assert!(f.config["drive"].get(&key[6..]).is_none(), "{key}");
            continue;
        }
        let mut cur = toml::Value::Table(f.config.clone());
        for part in key.split('.') {
            cur = cur
                .get(part)
                .unwrap_or_else(|| panic!("{key} missing from the stored config"))
                .clone();
        }
    }
}

/// Truth: the README. `analyze --set theory.*` changes the kinetic-theory constants of the
/// analysis without rerunning; any other key is refused in one line (exit 2), since the samples
/// were made with it.
#[test]
fn analyze_takes_theory_sets_only() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.h5");
    let o = bin()
        .arg("run")
        .arg(config("quick.toml"))
        .args(["-q", "-o"])
        .arg(&out)
        .args(SHORT)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let a = bin().arg("analyze").arg(&out).output().unwrap();
    let b = bin()
        .arg("analyze")
        .arg(&out)
        .args(["--set", "theory.q=2"])
        .output()
        .unwrap();
    let (a, b) = (
        String::from_utf8_lossy(&a.stdout).into_owned(),
        String::from_utf8_lossy(&b.stdout).into_owned(),
    );
    assert!(a.contains("q = 1,") && b.contains("q = 2,"), "{a}\n{b}");
    let o = bin()
        .arg("analyze")
        .arg(&out)
        .args(["--set", "run.dt=1e-6"])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("only theory.*"), "{err}");
}

/// One CLI convention: every subcommand takes `-q`/`--quiet`; a directory output is `--out-dir`
/// (`-o`, and `--out` kept as an old spelling); quiet means silence where all is well and the
/// warnings or the exit code where it is not.
#[test]
fn every_subcommand_is_quiet_on_request_and_directories_are_out_dir() {
    for sub in [
        "check",
        "run",
        "analyze",
        "plot",
        "sweep",
        "reproduce",
        "compare",
        "export",
        "movie",
    ] {
        let o = run(&[sub, "--help"]);
        let help = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(help.contains("-q, --quiet"), "{sub} --help: {help}");
    }
    for sub in ["plot", "sweep", "reproduce", "export"] {
        let o = run(&[sub, "--help"]);
        let help = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(help.contains("-o, --out-dir <DIR>"), "{sub} --help: {help}");
    }

    let quick = config("quick.toml");
    let q = quick.to_str().unwrap();
    let o = run(&["check", q, "-q"]);
    assert!(o.status.success() && o.stdout.is_empty(), "{}", stderr(&o));
    let o = run(&["check", q, "-q", "--set", "run.dt=5e-5"]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        text.lines().count() >= 1 && text.lines().all(|l| l.starts_with("warning: ")),
        "{text}"
    );

    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.h5"), dir.path().join("b.h5"));
    for (out, seed) in [(&a, "1"), (&b, "2")] {
        let o = bin()
            .arg("run")
            .arg(&quick)
            .args(["-q", "-o"])
            .arg(out)
            .args(SHORT)
            .args(["--set", &format!("run.seed={seed}")])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let (a_s, b_s) = (a.to_str().unwrap(), b.to_str().unwrap());
    let o = run(&["compare", "-q", a_s, a_s]);
    assert!(o.status.code() == Some(0) && o.stdout.is_empty());
    let o = run(&["compare", "-q", a_s, b_s]);
    assert!(
        o.status.code() == Some(1) && o.stdout.is_empty(),
        "another seed differs sample by sample"
    );
    let o = run(&["analyze", "-q", a_s]);
    assert!(o.status.success() && o.stdout.is_empty(), "{}", stderr(&o));
    let figs = dir.path().join("figs");
    let o = run(&["plot", a_s, "-q", "--out-dir", figs.to_str().unwrap()]);
    assert!(o.status.success() && o.stdout.is_empty(), "{}", stderr(&o));
    assert!(figs.join("index.html").exists());
    let old = dir.path().join("old");
    let o = run(&["plot", a_s, "-q", "--out", old.to_str().unwrap()]);
    assert!(
        o.status.success() && old.join("index.html").exists(),
        "{}",
        stderr(&o)
    );
}
