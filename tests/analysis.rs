//! End-to-end tests of `grainbox analyze` and `grainbox plot` on real (short) runs: the summary
//! table and /analysis, idempotence, incomplete files, refusal of bad files, and the figures.

use std::path::{Path, PathBuf};
use std::process::Output;

use hdf5::File;

mod common;
use common::bin;

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("grainbox starts")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A short run of the paper's physics at (A, f), written to `out`.
fn make_run(out: &Path, amplitude: f64, frequency: f64, seed: u64) {
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let o = run(&[
        "run",
        cfg.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "run.relax_steps=20000",
        "--set",
        "run.warmup_cycles=2",
        "--set",
        "run.measure_cycles=10",
        "--set",
        &format!("drive.amplitude={amplitude}"),
        "--set",
        &format!("drive.frequency={frequency}"),
        "--set",
        &format!("run.seed={seed}"),
    ]);
    assert!(o.status.success(), "run failed: {}", text(&o.stderr));
}

fn attr_f64(f: &File, path: &str, name: &str) -> f64 {
    f.group(path)
        .unwrap()
        .attr(name)
        .unwrap()
        .read_scalar::<f64>()
        .unwrap()
}

/// One shared run file per test binary is not possible without ordering; each test makes its own
/// (about a second each).
fn fresh(dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    make_run(&p, 0.01, 100.0, 3);
    p
}

#[test]
fn analyze_prints_theory_and_writes_analysis_idempotently() {
    let dir = tempfile::tempdir().unwrap();
    let p = fresh(dir.path(), "a.h5");
    let o = run(&["analyze", p.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    for needle in [
        "dominant frequency of y_exp",
        "max V_y(phi) at phase",
        "max p_o(phi) at phase",
        "wave speed from phi_max(y) of v_y",
        "decay length of peak v_y(y)",
        "decay length of peak T(y)",
        // v_w = 2π A f = 2π · 0.01 · 100 = 6.2832 (independent arithmetic), to four digits.
        "v_w = 6.283 cm/s",
        "wrote /analysis",
    ] {
        assert!(out.contains(needle), "missing {needle:?} in\n{out}");
    }
    assert!(!out.contains("INCOMPLETE"));
    // A table a terminal and a paper column hold: no line over 100 characters.
    for l in out.lines() {
        assert!(
            l.chars().count() <= 100,
            "{} columns: {l}",
            l.chars().count()
        );
    }
    let members = |p: &Path| {
        let f = File::open(p).unwrap();
        let g = f.group("analysis").unwrap();
        let mut m = g.member_names().unwrap();
        m.sort();
        (
            m,
            g.attr_names().unwrap().len(),
            attr_f64(&f, "analysis", "max_p_o"),
        )
    };
    let first = members(&p);
    {
        let f = File::open(&p).unwrap();
        // Single block (L97 §3; docs/physics.md §13, first order): max p_o = (Mg/W)(1 + Γ),
        // Γ = Aω²/g, from the run's own Mg/W.
        let w = attr_f64(&f, "summary", "weight_per_width");
        let gamma = 0.01 * (2.0 * std::f64::consts::PI * 100.0f64).powi(2) / 981.0;
        let th = attr_f64(&f, "analysis", "theory_max_p_o");
        assert!((th / (w * (1.0 + gamma)) - 1.0).abs() < 1e-9, "{th}");
        // The spectrum obeys Parseval: Σ P Δf = variance of y_exp, the run's own /summary δy_exp².
        let fr = f
            .dataset("analysis/spectrum_frequency")
            .unwrap()
            .read_raw::<f64>()
            .unwrap();
        let pw = f
            .dataset("analysis/spectrum_power")
            .unwrap()
            .read_raw::<f64>()
            .unwrap();
        let total: f64 = pw.iter().sum::<f64>() * (fr[1] - fr[0]);
        let dy = attr_f64(&f, "summary", "y_exp_std");
        assert!(
            (total / (dy * dy) - 1.0).abs() < 1e-6,
            "{total} vs {}",
            dy * dy
        );
        // 10 cycles × 100 samples: bin width f/10.
        assert!((fr[1] - fr[0] - 10.0).abs() < 1e-9);
        // The phase average holds 100 bins, each with one sample per cycle.
        let ph = f
            .dataset("analysis/phase")
            .unwrap()
            .read_raw::<f64>()
            .unwrap();
        assert_eq!(ph.len(), 100);
    }
    let o = run(&["analyze", p.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(
        members(&p),
        first,
        "re-running analyze must replace /analysis, not add to it"
    );
}

#[test]
fn incomplete_file_is_analysed_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let p = fresh(dir.path(), "killed.h5");
    {
        // What a killed run leaves: complete = false and no fields (written only at the end).
        let f = File::open_rw(&p).unwrap();
        f.delete_attr("complete").unwrap();
        f.new_attr::<bool>()
            .shape(())
            .create("complete")
            .unwrap()
            .write_scalar(&false)
            .unwrap();
        let g = f.group("fields").unwrap();
        for m in g.member_names().unwrap() {
            g.unlink(&m).unwrap();
        }
    }
    let o = run(&["analyze", p.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("complete = false"),
        "{}",
        text(&o.stderr)
    );
    let out = text(&o.stdout);
    assert!(out.contains("INCOMPLETE"), "{out}");
    assert!(out.contains("dominant frequency"), "{out}");
    let f = File::open(&p).unwrap();
    let a = f.group("analysis").unwrap();
    let flag = a
        .attr("complete_input")
        .unwrap()
        .read_scalar::<hdf5::types::VarLenUnicode>()
        .unwrap();
    assert_eq!(flag.as_str(), "false");
    assert!(!a.link_exists("phi_max_v_y"));
    // plot draws what it can (Figs. 2–3) and says the rest is missing.
    let figs = dir.path().join("figs");
    let o = run(&["plot", p.to_str().unwrap(), "--out", figs.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(figs.join("fig3b_po_phase.png").exists());
    assert!(!figs.join("fig4a_vy_map.png").exists());
    assert!(text(&o.stderr).contains("Figs. 4-6 are not drawn"));
}

fn refused(p: &Path, needle: &str) {
    let o = run(&["analyze", p.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}: {}",
        p.display(),
        text(&o.stderr)
    );
    let err = text(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "{needle:?} not in {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_files_are_refused_with_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let good = fresh(dir.path(), "good.h5");
    let bytes = std::fs::read(&good).unwrap();

    let truncated = dir.path().join("truncated.h5");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    refused(&truncated, "truncated");

    let foreign = dir.path().join("foreign.h5");
    {
        let f = File::create(&foreign).unwrap();
        f.new_dataset::<f64>()
            .shape([3])
            .create("x")
            .unwrap()
            .write_raw(&[1.0, 2.0, 3.0])
            .unwrap();
    }
    refused(&foreign, "not a grainbox run file");

    let txt = dir.path().join("notes.h5");
    std::fs::write(&txt, "this is text, not HDF5\n").unwrap();
    refused(&txt, "not an HDF5 file");

    let old = dir.path().join("old_layout.h5");
    std::fs::write(&old, &bytes).unwrap();
    {
        let f = File::open_rw(&old).unwrap();
        f.unlink("series").unwrap();
        // Closed here, not at some later drop: the child must not meet this process's lock.
        f.close().unwrap();
    }
    refused(&old, "missing /series");

    let o = run(&[
        "plot",
        txt.to_str().unwrap(),
        "--out",
        dir.path().join("f").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

/// A PNG of the expected size that is not blank: several colours, and a fair share of pixels
/// that are not the white background.
fn check_png(p: &Path, size: (u32, u32)) {
    let img = image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), size, "{}", p.display());
    let mut colours = std::collections::HashSet::new();
    let mut ink = 0usize;
    for px in img.pixels() {
        colours.insert(px.0);
        if px.0 != [255, 255, 255] {
            ink += 1;
        }
    }
    let frac = ink as f64 / (size.0 * size.1) as f64;
    assert!(
        colours.len() > 20,
        "{}: {} colours",
        p.display(),
        colours.len()
    );
    assert!(frac > 0.01, "{}: {frac:.4} of pixels drawn", p.display());
}

#[test]
fn plot_writes_every_figure_of_a_run_and_of_a_directory() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    std::fs::create_dir(&runs).unwrap();
    let p = runs.join("a0.01_f100.h5");
    make_run(&p, 0.01, 100.0, 1);
    make_run(&runs.join("a0.005_f200.h5"), 0.005, 200.0, 2);
    make_run(&runs.join("a0.02_f100.h5"), 0.02, 100.0, 1);
    std::fs::write(runs.join("summary.csv"), "A,f\n0.01,100\n").unwrap();
    let killed = runs.join("killed.h5");
    std::fs::copy(&p, &killed).unwrap();
    {
        let f = File::open_rw(&killed).unwrap();
        f.delete_attr("complete").unwrap();
        f.new_attr::<bool>()
            .shape(())
            .create("complete")
            .unwrap()
            .write_scalar(&false)
            .unwrap();
    }

    let figs = dir.path().join("figs");
    let o = run(&["plot", p.to_str().unwrap(), "--out", figs.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let index = std::fs::read_to_string(figs.join("index.html")).unwrap();
    for name in [
        "fig2_spectrum",
        "fig3a_vy_phase",
        "fig3b_po_phase",
        "fig4a_vy_map",
        "fig4b_T_map",
        "fig4c_density_map",
        "fig5_phase_of_max",
    ] {
        check_png(&figs.join(format!("{name}.png")), (900, 600));
        assert!(
            index.contains(&format!("{name}.png")),
            "{name} not in index.html"
        );
    }
    check_png(&figs.join("fig6_peak_decay.png"), (1600, 600));
    assert!(index.contains("dominant frequency"));
    // The page shows the run's whole configuration, defaults included.
    for key in [
        "[contact]",
        "law = \"cundall-strack\"",
        "integrator = ",
        "[theory]",
    ] {
        assert!(index.contains(key), "{key} not on the page");
    }

    let sweep = dir.path().join("sweep_figs");
    let o = run(&[
        "plot",
        runs.to_str().unwrap(),
        "--out",
        sweep.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let err = text(&o.stderr);
    assert!(
        err.contains("killed.h5") && err.contains("complete = false"),
        "{err}"
    );
    assert!(
        !err.contains("summary.csv"),
        "non-.h5 files are ignored: {err}"
    );
    assert!(text(&o.stdout).contains("3 runs"), "{}", text(&o.stdout));
    for name in ["fig1a_dy_exp", "fig1b_dtau", "fig1c_dV_y", "fig1d_dp_o"] {
        check_png(&sweep.join(format!("{name}.png")), (900, 600));
    }
    assert!(std::fs::read_to_string(sweep.join("index.html"))
        .unwrap()
        .contains("a0.005_f200.h5"));
}

/// docs/physics.md §15, check table row 3: V_y is the centre-of-mass velocity, so it must equal
/// dy/dt. Checked against the central difference of the stored y_exp (sampled every T/100: the
/// difference's own error for the 100 Hz motion is (ωΔt)²/6 ≈ 7e-4 of it).
#[test]
fn com_velocity_is_dy_dt() {
    let dir = tempfile::tempdir().unwrap();
    let p = fresh(dir.path(), "v.h5");
    let f = File::open(&p).unwrap();
    let read = |n: &str| {
        f.dataset(&format!("series/{n}"))
            .unwrap()
            .read_raw::<f64>()
            .unwrap()
    };
    let (t, y, v) = (read("t"), read("y_exp"), read("v_y"));
    let mean_v = v.iter().sum::<f64>() / v.len() as f64;
    let dv = (v.iter().map(|x| (x - mean_v).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
    let mut ss = 0.0;
    for k in 1..t.len() - 1 {
        let fd = (y[k + 1] - y[k - 1]) / (t[k + 1] - t[k - 1]);
        ss += (fd - v[k]).powi(2);
    }
    let rms = (ss / (t.len() - 2) as f64).sqrt();
    eprintln!("row 3: rms(V_y - dy/dt) / dV_y = {:.3e}", rms / dv);
    assert!(rms < 0.01 * dv, "rms {rms} cm/s vs dV_y {dv} cm/s");
}
