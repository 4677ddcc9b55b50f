//! Drives other than the paper's sine (`drive.phase`, `drive.waveform = "harmonics" | "taps"`,
//! docs/physics.md §19): the plate's motion against its closed form, Γ and v_w against the
//! analytic peaks, the energy ledger (work–energy theorem) under each waveform, and the refusals.

mod common;

use std::f64::consts::{PI, TAU};
use std::path::Path;

use grainbox::io::runfile::RunFile;
use grainbox::run::protocol;
use grainbox::scene::config::{Origin, Scene};

use common::quick;

/// quick.toml with `[drive]` = `drive` (its lines, TOML) and then `sets`: the harmonics take no
/// `drive.amplitude`, which quick.toml gives.
fn quick_drive(drive: &str, sets: &[&str]) -> Result<Scene, String> {
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let text = std::fs::read_to_string(cfg).unwrap();
    let (head, tail) = text.split_once("[drive]").unwrap();
    let (_, rest) = tail.split_once("[run]").unwrap();
    let text = format!("{head}[drive]\n{drive}\n\n[run]{rest}");
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::from_toml(&text, Origin::File("quick.toml".into()), &sets).map_err(|e| e.to_string())
}

/// quick.toml driven by the harmonics `rows` (`[[n, amplitude, phase], ...]`) of 100 Hz.
fn harmonics(rows: &str, sets: &[&str]) -> Result<Scene, String> {
    quick_drive(
        &format!("frequency = 100.0\nwaveform = \"harmonics\"\nharmonics = {rows}"),
        sets,
    )
}

#[test]
fn gamma_and_v_w_are_the_waveforms_peaks() {
    // a_b = ω² (−A₁ sin θ + 9 A₃ sin 3θ) with φ₃ = π: both terms peak together at θ = π/2.
    let s = harmonics("[[1, 0.01, 0.0], [3, 0.002, 3.141592653589793]]", &[]).unwrap();
    let w = TAU * s.drive.frequency;
    let d = protocol::derive(&s);
    let want = (0.01 + 9.0 * 0.002) * w * w / 981.0;
    assert!(
        (d.gamma - want).abs() < 1e-6 * want,
        "{} vs {want}",
        d.gamma
    );
    // v_b = ω (A₁ cos θ + 3 A₃ cos 3θ) with φ₃ = 0 peaks at θ = 0.
    let s = harmonics("[[1, 0.01, 0], [3, 0.002, 0]]", &[]).unwrap();
    let d = protocol::derive(&s);
    let want = (0.01 + 3.0 * 0.002) * w;
    assert!((d.v_w - want).abs() < 1e-6 * want, "{} vs {want}", d.v_w);
    // The taps' tap cycle is the sine's: the same Γ and v_w as A sin(ωt).
    let sine = protocol::derive(&quick(&[]).unwrap());
    let taps = protocol::derive(&quick(&["drive.waveform=\"taps\"", "drive.tap_every=5"]).unwrap());
    assert_eq!((sine.gamma, sine.v_w), (taps.gamma, taps.v_w));
}

#[test]
fn the_plate_starts_where_the_phase_puts_it() {
    let s = quick(&["drive.phase=-1.5707963267948966"]).unwrap();
    let mut sim = protocol::build(&s).unwrap();
    // At rest at the waveform's start, y_b = A sin(−π/2) = −A, through the relaxation...
    let (y, v) = sim.plates().bottom(0.0);
    assert!((y + s.drive.amplitude).abs() < 1e-15 && v == 0.0, "{y} {v}");
    // ...then moving as A sin(ωt − π/2): no jump at the start.
    sim.start_drive();
    let t0 = sim.time();
    let w = TAU * s.drive.frequency;
    for k in 0..7 {
        let t = t0 + k as f64 * 1.3e-3;
        let (y, v) = sim.plates().bottom(t);
        let th = w * (t - t0) - PI / 2.0;
        assert!((y - s.drive.amplitude * th.sin()).abs() < 1e-15);
        assert!((v - s.drive.amplitude * w * th.cos()).abs() < 1e-11);
    }
}

/// The run file's plate series is the waveform at its sample times: the drive reaches the file
/// with its phase, harmonics and their phases, and `t` counts from the drive's start.
#[test]
fn the_run_files_plate_follows_the_harmonics() {
    let dir = tempfile_dir("harmonics_run");
    let out = dir.join("h.h5");
    let cfg = dir.join("h.toml");
    let quick = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let text = std::fs::read_to_string(quick).unwrap().replace(
        "amplitude = 0.01       # cm",
        "waveform = \"harmonics\"\nharmonics = [[1, 0.008, 0.4], [2, 0.003, -1.0]]  # [n, cm, rad]\nphase = 0.25",
    );
    std::fs::write(&cfg, text).unwrap();
    let st = common::bin()
        .args([
            "run",
            cfg.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .args([
            "--set",
            "run.relax_steps=2000",
            "--set",
            "run.measure_cycles=3",
        ])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let f = RunFile::open(&out).unwrap();
    let w = TAU * f.scene.drive.frequency;
    assert!(f.series.t.len() >= 300);
    for (t, y) in f.series.t.iter().zip(&f.series.wall_y) {
        let th = w * t + 0.25;
        let want = 0.008 * (th + 0.4).sin() + 0.003 * (2.0 * th - 1.0).sin();
        assert!((y - want).abs() < 1e-9, "t = {t}: {y} vs {want}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn tempfile_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("grainbox_drives_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Truth: the work–energy theorem, W_plates = D_dashpots + D_friction + ΔE, whatever moves the
/// plate. 16 disks in W = 1 (quick.toml's law), relaxed 0.2 s, driven 0.05 s, then the ledger
/// over 10⁵ steps (0.5 s). The paper's sine closes to ~1e-4 W over this window
/// (tests/stress.rs); the same bound holds for a phased sine, harmonics and taps.
#[test]
fn the_energy_ledger_closes_under_every_waveform() {
    for sets in [
        vec!["drive.phase=2.0"],
        vec![
            "drive.waveform=\"taps\"",
            "drive.tap_every=4",
            "drive.amplitude=0.03",
        ],
        vec!["harmonics"],
    ] {
        let small = ["particles.count=16", "box.width=1.0"];
        let s = if sets == ["harmonics"] {
            harmonics(
                "[[1, 0.008, 0.0], [2, 0.003, 1.0], [3, 0.001, 2.0]]",
                &small,
            )
            .unwrap()
        } else {
            let mut all = small.to_vec();
            all.extend(sets.iter().copied());
            quick(&all).unwrap()
        };
        eprintln!("{sets:?}:");
        let (l, residual) = common::ledger_balance(&s, 100_000, |_| {});
        assert!(l.plate_work > 0.0 && l.damping > 0.0, "{sets:?}: {l:?}");
        assert!(
            residual.abs() <= 3e-4 * l.plate_work,
            "{sets:?}: ledger residual {:.3e} W",
            residual / l.plate_work
        );
    }
}

/// Taps: the plate rests between tap cycles and so does the bed. 100 disks, a tap of Γ ≈ 8 every
/// 20 cycles of 100 Hz: by the end of the 190 ms of rest the bed's kinetic energy has fallen below
/// 10⁻³ of M g ā, the energy that lifts the bed by one mean radius (a settled bed, which the
/// compaction measurement needs; measured 2.4·10⁻⁴ and 8·10⁻⁵ of it after the first two taps,
/// from ~0.35 M g ā during a tap).
#[test]
fn taps_let_the_bed_settle_between_taps() {
    let s = quick(&[
        "drive.waveform=\"taps\"",
        "drive.tap_every=20",
        "drive.amplitude=0.02",
    ])
    .unwrap();
    let mut sim = protocol::build(&s).unwrap();
    let dt = s.run.dt;
    let kinetic = |sim: &grainbox::engine::step::Simulation| {
        let e = sim.energy();
        e.kinetic + e.rotational
    };
    // The insertion band is ~10 cm tall: 1 s lets the poured bed come to rest.
    for _ in 0..(1.0 / dt).round() as u64 {
        sim.step();
    }
    eprintln!("before the taps: kinetic energy {:.4e} erg", kinetic(&sim));
    sim.start_drive();
    let t0 = sim.time();
    let period = 1.0 / s.drive.frequency;
    let per_cycle = (period / dt).round() as u64;
    // The energy that lifts the whole bed by one mean radius, erg.
    let lift = protocol::derive(&s).seeded_mass * 981.0 * s.particles.radius.mean;
    for tap in 0..2 {
        let mut peak: f64 = 0.0;
        for _ in 0..per_cycle {
            sim.step();
            peak = peak.max(kinetic(&sim));
        }
        // The plate is back at rest, at y_b = 0.
        let (y, v) = sim.plates().bottom(sim.time() + 0.5 * period);
        assert_eq!((y, v), (0.0, 0.0), "tap {tap}");
        for _ in 0..19 * per_cycle {
            sim.step();
        }
        let end = kinetic(&sim);
        eprintln!("tap {tap}: peak kinetic energy {peak:.4e} erg, after the rest {end:.4e} erg");
        assert!(
            end < 1e-3 * lift,
            "tap {tap}: {end:e} erg left, peak {peak:e}, M g a {lift:e}"
        );
        assert!(((sim.time() - t0) / period - 20.0 * (tap + 1) as f64).abs() < 1e-6);
    }
}

#[test]
fn drive_keys_of_another_waveform_are_refused_by_name() {
    let cases: [(&[&str], &str, &str); 9] = [
        (&["drive.tap_every=3"], "drive.tap_every", "only read with"),
        (
            &["drive.harmonics=[[1, 0.01, 0]]"],
            "drive.harmonics",
            "only read with",
        ),
        (
            &[
                "drive.waveform=\"harmonics\"",
                "drive.harmonics=[[1, 0.01, 0]]",
            ],
            "drive.amplitude",
            "the harmonics give",
        ),
        (
            &["drive.waveform=\"taps\""],
            "drive.tap_every",
            "required key is missing",
        ),
        (
            &["drive.waveform=\"taps\"", "drive.tap_every=0"],
            "drive.tap_every",
            "[1, ",
        ),
        (
            &[
                "drive.waveform=\"taps\"",
                "drive.tap_every=2",
                "drive.phase=1",
            ],
            "drive.phase",
            "at rest",
        ),
        (
            &["drive.waveform=\"square\""],
            "drive.waveform",
            "\"harmonics\"",
        ),
        (
            &["drive.harmonics=[[1, 0.01]]"],
            "drive.harmonics",
            "[n, amplitude, phase] rows",
        ),
        (&["drive.phase=\"up\""], "drive.phase", "expected a number"),
    ];
    for (sets, key, why) in cases {
        let e = quick(sets).unwrap_err();
        assert!(
            e.contains(&format!("{key} = ")) && e.contains(why),
            "{sets:?}: {e}"
        );
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    let e = quick_drive("frequency = 100.0\nwaveform = \"harmonics\"", &[]).unwrap_err();
    assert!(e.contains("drive.harmonics = <missing>"), "{e}");
    // Harmonic rows: integer n ≥ 1, once each, finite non-negative amplitudes, at most 8.
    let no_amp = |rows: &str| harmonics(rows, &[]);
    assert!(no_amp("[[1, 0.01, 0], [2, 0.004, 1.0]]").is_ok());
    for (rows, why) in [
        ("[[0, 0.01, 0]]", "row 1: n = 0"),
        ("[[1.5, 0.01, 0]]", "row 1: n = 1.5"),
        (
            "[[1, 0.01, 0], [1, 0.02, 0]]",
            "row 2: harmonic n = 1 is given twice",
        ),
        ("[[1, -0.01, 0]]", "row 1: the amplitude"),
        ("[]", "1 to 8 rows"),
        (
            "[[1,0,0],[2,0,0],[3,0,0],[4,0,0],[5,0,0],[6,0,0],[7,0,0],[8,0,0],[9,0,0]]",
            "1 to 8 rows",
        ),
    ] {
        let e = no_amp(rows).unwrap_err();
        assert!(
            e.contains("drive.harmonics = ") && e.contains(why),
            "{rows}: {e}"
        );
    }
}

/// A tapped run's file through `analyze` and `plot`: the packing fraction at rest after every
/// tap ([`grainbox::study::analysis::taps`]) against the centre of mass it is read from, stored
/// in `/analysis`, and drawn in compaction.png. configs/tapping.toml cut to 12 taps.
#[test]
fn analyze_and_plot_read_the_packing_between_taps() {
    let dir = tempfile_dir("tapping");
    let out = dir.join("t.h5");
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/tapping.toml");
    let run = |args: &[&str]| {
        let o = common::bin().args(args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let (cfg, out_s) = (cfg.to_str().unwrap(), out.to_str().unwrap());
    run(&[
        "run",
        cfg,
        "--quiet",
        "--out",
        out_s,
        "--set",
        "run.measure_cycles=60",
        "--set",
        "particles.count=60",
        "--set",
        "box.width=1",
    ]);
    let table = run(&["analyze", out_s]);
    assert!(
        table.contains("packing fraction at rest") && table.contains("log law"),
        "{table}"
    );
    let f = RunFile::open(&out).unwrap();
    let a = grainbox::study::analysis::run::RunAnalysis::compute(&f).unwrap();
    let c = a.compaction.expect("a tapped run");
    assert_eq!(c.taps.len(), 13);
    // φ after tap 6 from the mean centre of mass over the cycle before tap 7: taps every
    // 5/30 s from t = 0, so t in [1 − 1/30, 1) s (the samples fall on whole steps, so each end
    // is taken half a sample early).
    let s = &f.series;
    let half = 0.5 * (s.t[1] - s.t[0]);
    let window: Vec<f64> = (0..s.t.len())
        .filter(|&k| s.t[k] >= 1.0 - 1.0 / 30.0 - half && s.t[k] < 1.0 - half)
        .map(|k| s.y_exp[k])
        .collect();
    assert_eq!(window.len(), 20);
    let y_cm = f.summary["y_rest"] + window.iter().sum::<f64>() / 20.0;
    let area = f.summary["total_mass"] / 0.1;
    assert!((c.phi[6] - area / (2.0 * 1.0 * y_cm)).abs() < 1e-12);
    assert!(c.phi.iter().all(|p| (0.7..0.91).contains(p)), "{:?}", c.phi);
    let figs = dir.join("figs");
    run(&["plot", out_s, "--out", figs.to_str().unwrap()]);
    assert!(figs.join("compaction.png").exists());
    std::fs::remove_dir_all(&dir).ok();
}
