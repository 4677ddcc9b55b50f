//! The paper in one command (`grainbox reproduce`): the Fig. 1 sweep and the single runs behind
//! Figs. 2–6, run as resumable sweeps, then analysed and drawn, and a report page with every
//! figure, a validation table against the paper's claims and the wall time spent.
//!
//! A paper file names two sweep files (relative to itself): `fig1`, the scaling sweep, and `runs`,
//! the single runs. Output layout under `--out DIR`: `DIR/fig1/runs/*.h5` (+ summary tables) and
//! `DIR/fig1/*.png`; `DIR/runs/*.h5`; `DIR/<run name>/*.png` with its own `index.html`;
//! `DIR/index.html`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::io::runfile::RunFile;
use crate::study::analysis::run::RunAnalysis;
use crate::study::figures::{self, Figure, SweepPoint};
use crate::study::sweep::{self, Plan, SweepError};

/// A loaded paper file: both sweeps, validated, with their output directories under `out`.
#[derive(Debug, Clone)]
pub struct Paper {
    /// The paper file.
    pub path: PathBuf,
    /// The Fig. 1 sweep (runs into `out/fig1/runs`).
    pub fig1: Plan,
    /// The single runs (into `out/runs`).
    pub runs: Plan,
    /// Report directory.
    pub out: PathBuf,
}

impl Paper {
    /// Read the paper file at `path` and load both sweeps (every point validated) for the report
    /// directory `out`.
    pub fn load(path: &Path, out: &Path) -> Result<Paper, SweepError> {
        let bad = |m: String| SweepError(format!("{}: {m}", path.display()));
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| bad(e.message().replace('\n', " ")))?;
        let dir = path.parent().unwrap_or(Path::new(""));
        let file = |key: &str| -> Result<PathBuf, SweepError> {
            match table.get(key) {
                Some(toml::Value::String(s)) => Ok(dir.join(s)),
                Some(v) => Err(bad(format!("{key} = {v}: expected a file name (string)"))),
                None => Err(bad(format!("{key}: missing (the sweep file of {key})"))),
            }
        };
        let (fig1, runs) = (file("fig1")?, file("runs")?);
        if let Some(k) = table.keys().find(|k| *k != "fig1" && *k != "runs") {
            return Err(bad(format!("{k}: unknown key (expected fig1, runs)")));
        }
        Ok(Paper {
            path: path.to_path_buf(),
            fig1: Plan::load(&fig1, Some(&out.join("fig1").join("runs")))?,
            runs: Plan::load(&runs, Some(&out.join("runs")))?,
            out: out.to_path_buf(),
        })
    }
}

/// How a check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Within the stated tolerance of the paper's claim.
    Agrees,
    /// Outside it.
    Disagrees,
    /// The runs it needs are missing.
    NotRun,
}

impl Verdict {
    fn of(ok: bool) -> Verdict {
        if ok {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Agrees => "agrees",
            Verdict::Disagrees => "disagrees",
            Verdict::NotRun => "not run",
        }
    }
}

/// One row of the validation table (numbered as the check table of docs/physics.md §15).
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// Row number in the check table of docs/physics.md §15.
    pub row: u32,
    /// What and where (A, f).
    pub quantity: String,
    /// The paper's claim and the tolerance applied.
    pub claim: String,
    /// What grainbox measured, with units.
    pub measured: String,
    /// The outcome.
    pub verdict: Verdict,
}

/// A single run read back and analysed.
#[derive(Debug, Clone)]
pub struct Single {
    /// Name (the file stem).
    pub name: String,
    /// Total weight per width Mg/W, dyn/cm.
    pub weight_per_width: f64,
    /// The analysis.
    pub analysis: RunAnalysis,
}

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1e-300)
}

fn find(singles: &[Single], a: f64, f: f64) -> Option<&Single> {
    singles
        .iter()
        .find(|s| same(s.analysis.amplitude, a) && same(s.analysis.frequency, f))
}

/// Phase (rad) → distance in cycles from 0 (mod 1), in [0, 0.5].
fn cycles_from_zero(phase: f64) -> f64 {
    let c = (phase / std::f64::consts::TAU).rem_euclid(1.0);
    c.min(1.0 - c)
}

/// Seed-averaged fluctuation of each sweep point, grouped by x = Af (rounded to 1e-9 cm/s), then
/// frequency: `x → [(f, mean δq)]`.
fn by_x(points: &[SweepPoint], q: fn(&SweepPoint) -> f64) -> BTreeMap<i64, Vec<(f64, f64)>> {
    let mut acc: BTreeMap<(i64, i64), (f64, usize, f64)> = BTreeMap::new();
    for p in points {
        let key = (
            (p.af() * 1e9).round() as i64,
            (p.frequency * 1e6).round() as i64,
        );
        let e = acc.entry(key).or_insert((0.0, 0, p.frequency));
        e.0 += q(p);
        e.1 += 1;
    }
    let mut out: BTreeMap<i64, Vec<(f64, f64)>> = BTreeMap::new();
    for ((x, _), (sum, n, f)) in acc {
        out.entry(x).or_default().push((f, sum / n as f64));
    }
    out
}

/// Largest max/min ratio across frequencies at one x, over all x with ≥ 2 frequencies.
fn worst_spread(groups: &BTreeMap<i64, Vec<(f64, f64)>>) -> Option<f64> {
    groups
        .values()
        .filter(|v| v.len() >= 2)
        .map(|v| {
            let hi = v.iter().map(|p| p.1).fold(f64::MIN, f64::max);
            let lo = v.iter().map(|p| p.1).fold(f64::MAX, f64::min);
            hi / lo
        })
        .reduce(f64::max)
}

/// RMS residual of a straight-line least-squares fit of `y` on `x`.
fn fit_rms(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (pts.iter()
        .map(|p| (p.1 - my - b * (p.0 - mx)).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

/// The validation table: the paper's checkable claims (docs/physics.md §15, the check table)
/// against the single runs (`singles`) and the Fig. 1 sweep (`fig1`). Each tolerance is that
/// table's.
pub fn checks(singles: &[Single], fig1: &[SweepPoint]) -> Vec<Check> {
    let mut out = Vec::new();
    let mut push = |row, quantity: &str, claim: &str, r: Option<(String, bool)>| {
        let (measured, verdict) = match r {
            Some((m, ok)) => (m, Verdict::of(ok)),
            None => ("—".to_string(), Verdict::NotRun),
        };
        out.push(Check {
            row,
            quantity: quantity.into(),
            claim: claim.into(),
            measured,
            verdict,
        });
    };
    let stat = |s: &Single, name: &str| s.analysis.stat(name);

    let worst_p = singles
        .iter()
        .map(|s| (stat(s, "p_o").0 / s.weight_per_width - 1.0).abs())
        .reduce(f64::max);
    push(
        1,
        "mean p_o / (Mg/W), every single run",
        "= 1 (momentum balance), ±1 %",
        worst_p.map(|w| (format!("worst |ratio − 1| = {:.2} %", 100.0 * w), w < 0.01)),
    );
    let worst_v = singles
        .iter()
        .map(|s| {
            let (m, d) = stat(s, "v_y");
            (m / d).abs()
        })
        .reduce(f64::max);
    push(
        2,
        "mean V_y, every single run",
        "0: |mean| < 0.02 δV_y",
        worst_v.map(|w| (format!("worst |mean|/δV_y = {w:.4}"), w < 0.02)),
    );
    push(
        4,
        "dominant frequency of y_exp, A = 0.01 cm, f = 100 Hz",
        "the 100 Hz driving mode (Fig. 2a), within one bin",
        find(singles, 0.01, 100.0).map(|s| {
            let a = &s.analysis;
            let d = a.dominant.0;
            (
                format!("{d:.2} Hz (bin {:.3} Hz)", a.spectrum.df),
                (d - 100.0).abs() <= 1.5 * a.spectrum.df,
            )
        }),
    );
    push(
        5,
        "dominant frequency of y_exp, A = 0.03 cm, f = 100 Hz",
        "≈ 20 Hz (Fig. 2b): in 15–30 Hz and above the 100 Hz line",
        find(singles, 0.03, 100.0).map(|s| {
            let a = &s.analysis;
            let d = a.dominant.0;
            (
                format!(
                    "{d:.2} Hz; power at 100 Hz / strongest other peak = {:.3}",
                    a.drive_ratio.ratio
                ),
                (15.0..=30.0).contains(&d) && a.drive_ratio.ratio < 1.0,
            )
        }),
    );
    push(
        9,
        "max V_y(φ), A = 0.03 cm, f = 100 Hz",
        "≈ 2.4 cm/s (theory 6π ≈ 18.8), ±30 %",
        find(singles, 0.03, 100.0).map(|s| {
            let m = s.analysis.v_y_phase.max().0;
            (format!("{m:.3} cm/s"), (m / 2.4 - 1.0).abs() <= 0.3)
        }),
    );
    push(
        11,
        "max p_o(φ), A = 0.03 cm, f = 100 Hz",
        "≈ 400 dyn/cm (theory ≈ 4000), ±30 %",
        find(singles, 0.03, 100.0).map(|s| {
            let m = s.analysis.p_o_phase.max().0;
            (format!("{m:.1} dyn/cm"), (m / 400.0 - 1.0).abs() <= 0.3)
        }),
    );
    let phases: Vec<f64> = [0.01, 0.03]
        .iter()
        .filter_map(|&a| find(singles, a, 100.0))
        .map(|s| cycles_from_zero(s.analysis.p_o_phase.max().1))
        .collect();
    push(
        12,
        "phase of max p_o(φ), f = 100 Hz, A = 0.01 and 0.03 cm",
        "≈ 0 (not 3π/2): within ±0.1 cycle",
        (!phases.is_empty()).then(|| {
            let w = phases.iter().cloned().fold(0.0, f64::max);
            (format!("worst {w:.3} cycle from 0"), w <= 0.1)
        }),
    );
    push(
        14,
        "max of the v_y(y, φ) field, A = 0.01 cm, f = 100 Hz",
        "≈ 6 cm/s (Fig. 4a), 6 ± 1.5",
        find(singles, 0.01, 100.0)
            .and_then(|s| s.analysis.fields.as_ref())
            .map(|fa| {
                let m = fa
                    .maps
                    .v_y
                    .values
                    .iter()
                    .cloned()
                    .filter(|v| v.is_finite())
                    .fold(f64::MIN, f64::max);
                (format!("{m:.2} cm/s"), (m - 6.0).abs() <= 1.5)
            }),
    );
    let speed = |f| {
        find(singles, 0.01, f)
            .and_then(|s| s.analysis.fields.as_ref())
            .and_then(|fa| fa.v_y.speed)
            .map(|s| s.0)
    };
    push(
        18,
        "wave speed from φ_max(y) of v_y, A = 0.01 cm, f = 50 vs 100 Hz",
        "about unchanged: within ±30 %",
        speed(50.0).zip(speed(100.0)).map(|(a, b)| {
            (
                format!("{a:.0} cm/s (50 Hz) vs {b:.0} cm/s (100 Hz)"),
                (a / b - 1.0).abs() <= 0.3,
            )
        }),
    );

    // Fig. 1 (rows 22–25): seed means grouped by x = Af.
    let has_sweep = !fig1.is_empty();
    let dy: Vec<SweepPoint> = fig1
        .iter()
        .filter(|p| !(same(p.frequency, 20.0) && p.af() <= 1.0 + 1e-9))
        .cloned()
        .collect();
    let spread_dy = by_x(&dy, |p| p.dy_exp)
        .values()
        .filter(|v| v.len() >= 2)
        .map(|v| {
            let m = v.iter().map(|p| p.1).sum::<f64>() / v.len() as f64;
            v.iter().map(|p| (p.1 / m - 1.0).abs()).fold(0.0, f64::max)
        })
        .reduce(f64::max);
    push(
        22,
        "δy_exp against Af, Fig. 1 sweep (f = 20 Hz at Af ≤ 1 left out)",
        "collapses: every f within ±20 % of the mean over f at each Af",
        if has_sweep { spread_dy } else { None }
            .map(|w| (format!("worst deviation {:.0} %", 100.0 * w), w <= 0.2)),
    );
    let log_pts = |x: fn(&SweepPoint) -> f64| -> Vec<(f64, f64)> {
        fig1.iter()
            .filter(|p| p.dp_o > 0.0)
            .map(|p| (x(p).ln(), p.dp_o.ln()))
            .collect()
    };
    push(
        23,
        "δp_o against Af and against Af², Fig. 1 sweep",
        "collapses in Af, not Af²: smaller scatter about a power law in Af",
        (fig1.len() >= 3).then(|| {
            let r1 = fit_rms(&log_pts(|p| p.af()));
            let r2 = fit_rms(&log_pts(|p| p.amplitude * p.frequency * p.frequency));
            (
                format!("rms of ln δp_o about a power law: {r1:.3} (Af), {r2:.3} (Af²)"),
                r1 < r2,
            )
        }),
    );
    for (row, name, q) in [
        (
            24,
            "δτ",
            (|p: &SweepPoint| p.dtau) as fn(&SweepPoint) -> f64,
        ),
        (25, "δV_y", |p: &SweepPoint| p.dv_y),
    ] {
        push(
            row,
            &format!("{name} against Af, Fig. 1 sweep"),
            "no collapse: at some Af the frequencies differ by ≥ 2×",
            if has_sweep {
                worst_spread(&by_x(fig1, q))
            } else {
                None
            }
            .map(|w| {
                (
                    format!("largest max/min over f at one Af: {w:.2}"),
                    w >= 2.0,
                )
            }),
        );
    }
    out
}

/// What [`run`] did.
#[derive(Debug, Clone)]
pub struct Report {
    /// Runs started by this invocation (both sweeps).
    pub ran: usize,
    /// Runs skipped as already complete.
    pub skipped: usize,
    /// Runs that failed, with why.
    pub failed: Vec<String>,
    /// The validation table.
    pub checks: Vec<Check>,
    /// Figures written, by directory relative to the report directory.
    pub figures: Vec<(String, Vec<Figure>)>,
    /// Wall time of this invocation, s.
    pub seconds: f64,
    /// The report page.
    pub index: PathBuf,
}

/// Run everything in `paper` (both sweeps with `jobs` workers; completed runs are skipped), then
/// analyse, draw and write the report. `progress` sees both sweeps' events.
pub fn run(
    paper: &Paper,
    jobs: usize,
    progress: &(dyn Fn(sweep::Event) + Sync),
) -> Result<Report, SweepError> {
    let t0 = std::time::Instant::now();
    // The report directory is written last, after every run: find out now that it can be.
    let probe = paper.out.join(".grainbox-write-test");
    crate::io::publish::ensure_parent(&probe)
        .and_then(|_| {
            std::fs::write(&probe, b"")
                .and_then(|_| std::fs::remove_file(&probe))
                .map_err(|e| format!("{}: cannot write: {e}", paper.out.display()))
        })
        .map_err(SweepError)?;
    let opts = sweep::Options {
        jobs,
        shard: None,
        force: false,
        stop: None,
    };
    let (mut ran, mut skipped, mut failed) = (0, 0, Vec::new());
    for plan in [&paper.runs, &paper.fig1] {
        let r = sweep::run(plan, &opts, progress)?;
        ran += r.ran.len() - r.elsewhere().count();
        skipped += r.skipped.len();
        for f in r.failed() {
            failed.push(format!(
                "{}: {}",
                plan.points[f.index].name,
                f.outcome.as_ref().err().map_or("", |e| e.as_str())
            ));
        }
    }
    let err = |e: String| SweepError(e);

    let mut figures = Vec::new();
    let mut singles = Vec::new();
    for p in &paper.runs.points {
        let Ok(file) = RunFile::open(p.path()) else {
            continue; // failed: listed above
        };
        if !file.complete {
            continue;
        }
        let analysis = RunAnalysis::compute(&file).map_err(err)?;
        crate::io::writer::write_analysis(p.path(), &analysis.record())
            .map_err(|e| err(e.to_string()))?;
        let dir = paper.out.join(&p.name);
        let figs = figures::plot_run(
            &analysis,
            Some(p.path()),
            &format!("grainbox: {}", p.name),
            &dir,
        )
        .map_err(err)?;
        figures.push((p.name.clone(), figs));
        singles.push(Single {
            name: p.name.clone(),
            weight_per_width: analysis.theory.mean_p_o,
            analysis,
        });
    }
    let runs_dir = &paper.fig1.out_dir;
    let (points, _) = figures::sweep_points(runs_dir).map_err(err)?;
    if !points.is_empty() {
        let dir = paper.out.join("fig1");
        let figs = figures::plot_sweep(&points, "grainbox: Fig. 1 sweep", &dir).map_err(err)?;
        figures.push(("fig1".into(), figs));
        let s = sweep::summary(&paper.fig1)?;
        sweep::write_summary(&paper.fig1, &s)?;
    }
    let checks = checks(&singles, &points);
    let seconds = t0.elapsed().as_secs_f64();
    let index = paper.out.join("index.html");
    let report = Report {
        ran,
        skipped,
        failed,
        checks,
        figures,
        seconds,
        index,
    };
    crate::io::publish::write_whole(&report.index, html(paper, &report).as_bytes())
        .map_err(SweepError)?;
    Ok(report)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The validation table as plain text (what the CLI prints).
pub fn checks_table(checks: &[Check]) -> String {
    let mut s = String::new();
    for c in checks {
        let _ = writeln!(
            s,
            "row {:>2}  {:<10} {} — paper: {} — grainbox: {}",
            c.row,
            c.verdict.name(),
            c.quantity,
            c.claim,
            c.measured
        );
    }
    s
}

fn html(paper: &Paper, r: &Report) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>grainbox: J. Lee 1997 \
         reproduced</title></head>\n<body style=\"font-family: sans-serif\">\n<h1>J. Lee, \
         “Time dependent behavior of granular material in a vibrating box” (1997), reproduced \
         by grainbox {}</h1>\n<p>From <code>{}</code>: {} single runs and the Fig. 1 sweep of \
         {} runs. This invocation ran {} runs and skipped {} already complete; wall time \
         <b>{:.1} s</b>. CGS units throughout. Re-running the same command resumes: only \
         missing runs are computed.</p>\n",
        crate::VERSION,
        esc(&paper.path.display().to_string()),
        paper.runs.points.len(),
        paper.fig1.points.len(),
        r.ran,
        r.skipped,
        r.seconds
    );
    if !r.failed.is_empty() {
        h.push_str("<h2>Failed runs</h2>\n<ul>\n");
        for f in &r.failed {
            let _ = writeln!(h, "<li>{}</li>", esc(f));
        }
        h.push_str("</ul>\n");
    }
    h.push_str(
        "<h2>Validation against the paper</h2>\n<p>Rows of docs/physics.md §15 that these \
         runs can check, each with the tolerance stated there (single runs are seed 1; Fig. 1 \
         values are seed means). VALIDATION.md has the ensemble version.</p>\n<table \
         border=\"1\" cellpadding=\"4\">\n<tr><th>row</th><th>quantity</th><th>paper</th>\
         <th>grainbox</th><th>verdict</th></tr>\n",
    );
    for c in &r.checks {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            c.row,
            esc(&c.quantity),
            esc(&c.claim),
            esc(&c.measured),
            c.verdict.name()
        );
    }
    h.push_str("</table>\n");
    for (dir, figs) in &r.figures {
        let _ = writeln!(
            h,
            "<h2>{}</h2>\n<p><a href=\"{0}/index.html\">{0}/index.html</a></p>",
            esc(dir)
        );
        for f in figs {
            let _ = writeln!(
                h,
                "<h3>{} — {}</h3>\n<p>{}</p>\n<img src=\"{}/{}\" style=\"max-width: 100%\">",
                f.paper,
                esc(&f.file),
                esc(&f.caption),
                esc(dir),
                esc(&f.file)
            );
        }
    }
    h.push_str("</body></html>\n");
    h
}
