//! `grainbox reproduce` end to end on a small paper file: both sweeps run, every figure and the
//! report page are written, the validation table names its rows, and a second call only skips.

use std::path::Path;
use std::process::Command;

mod common;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn reproduce_runs_everything_writes_the_report_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let quick = root().join("configs/quick.toml");
    // Single runs: the quick scene (paper physics, short protocol) at A = 0.01 and 0.03, f = 100.
    std::fs::write(
        d.join("runs.toml"),
        format!(
            "base = {:?}\n[grid]\n\"run.measure_cycles\" = 8\n\"drive.amplitude\" = [0.01, 0.03]\n",
            quick.to_str().unwrap()
        ),
    )
    .unwrap();
    std::fs::write(
        d.join("paper.toml"),
        format!(
            "fig1 = {:?}\nruns = \"runs.toml\"\n",
            root().join("configs/quick_sweep.toml").to_str().unwrap()
        ),
    )
    .unwrap();
    let out = d.join("report");
    let run = || {
        Command::new(env!("CARGO_BIN_EXE_grainbox"))
            .args(["reproduce", "--quiet", "--jobs", "2", "--out"])
            .arg(&out)
            .arg(d.join("paper.toml"))
            .output()
            .unwrap()
    };
    let o = run();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("ran 14 runs, skipped 0"), "{stdout}");
    for row in [1, 2, 4, 5, 9, 11, 12, 14, 22, 23, 24, 25] {
        assert!(
            stdout.contains(&format!("row {row:>2}  ")),
            "row {row} missing:\n{stdout}"
        );
    }
    // Row 18 needs f = 50 and 100 at A = 0.01 among the single runs: reported as not run.
    assert!(stdout.contains("row 18  not run"), "{stdout}");
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(index.contains("Validation against the paper"));
    // Every image the page shows exists and is a PNG.
    let mut images = 0;
    for part in index.split("<img src=\"").skip(1) {
        let file = &part[..part.find('"').unwrap()];
        let bytes = std::fs::read(out.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(&bytes[1..4], b"PNG", "{file}");
        images += 1;
    }
    // Figs. 2–6 (8 files) for each single run, Fig. 1a–d once.
    assert_eq!(images, 2 * 8 + 4, "{index}");
    assert!(out.join("fig1/runs/summary.csv").exists());
    // The report and one run's figures page, as a reader sees them in a browser.
    common::assert_page_reads(&out.join("index.html"), 20);
    let one = std::fs::read_dir(out.join("fig1/runs"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            p.extension().is_some_and(|x| x == "h5")
                && p.file_name().is_none_or(|n| n != "summary.h5")
        })
        .expect("a run file");
    let figs = d.join("figs");
    let o = common::bin()
        .args(["plot", "--quiet", "--out"])
        .arg(&figs)
        .arg(&one)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    common::assert_page_reads(&figs.join("index.html"), 8);
    // Resumable: a second call runs nothing.
    let o = run();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    assert!(stdout.contains("ran 0 runs, skipped 14"), "{stdout}");
}

#[test]
fn a_bad_paper_file_is_refused_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("paper.toml");
    for (text, needle) in [
        ("runs = \"x.toml\"\n", "fig1: missing"),
        ("fig1 = 3\nruns = \"x.toml\"\n", "fig1 = 3"),
        (
            "fig1 = \"a.toml\"\nruns = \"b.toml\"\nextra = 1\n",
            "extra: unknown key",
        ),
        ("fig1 = \n", "paper.toml"),
    ] {
        std::fs::write(&p, text).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_grainbox"))
            .args(["reproduce", "--quiet"])
            .arg(&p)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(needle), "{needle}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}

/// The test of the browser check: a page with a missing image and a line wider than the window
/// is caught on both counts (and a real image counts as loaded).
#[test]
fn the_browser_check_sees_a_broken_image_and_a_too_wide_page() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    image::RgbImage::from_pixel(40, 30, image::Rgb([200, 30, 30]))
        .save(d.join("ok.png"))
        .unwrap();
    std::fs::write(
        d.join("index.html"),
        format!(
            "<!DOCTYPE html><html><body><h1>probe</h1><img src=\"ok.png\"><img src=\"missing.png\">\
             <pre>{}</pre></body></html>",
            "x".repeat(400)
        ),
    )
    .unwrap();
    let Some(c) = common::check_page(&d.join("index.html")) else {
        eprintln!("skipped: no chromium");
        return;
    };
    assert_eq!(c.images, 2, "{c:?}");
    assert_eq!(c.broken, vec!["missing.png".to_string()], "{c:?}");
    assert!(c.scroll_width > c.inner_width, "{c:?}");
    assert!(c.ink > 0.0, "{c:?}");
}
