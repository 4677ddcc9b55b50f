//! Comparing two runs (`grainbox compare A.h5 B.h5`): are they the same physics?
//!
//! Two levels:
//!
//! * **Sample by sample** — every `/series/*` and `/fields/*` value of A against B, within a
//!   tolerance relative to the RMS of the series: `|a_i − b_i| ≤ tolerance · max(rms_A, rms_B)`
//!   (NaN equals NaN). The same build and scene reproduce a run bit for bit, so this is the
//!   regression test for the same build. Granular dynamics are chaotic: any change of round-off
//!   (compiler, instruction set, summation order) makes trajectories part after a few thousand
//!   collisions, so this level is expected to fail across such changes.
//! * **Statistical** — the summary statistics of each series, mean and fluctuation
//!   δq = √(⟨q²⟩ − ⟨q⟩²) of y_exp, V_y, τ, p_o and p_o_inst, computed from the series, must
//!   agree within their statistical error. Only quantities comparable across packings are
//!   compared: the expansion y_exp = y − y_rest, not the height y, which carries its packing's
//!   rest height; the bottom pressures in units of the bed's weight per width, p_o/(Mg/W), since
//!   M is drawn with the radii. The error is a jackknife over `B` ≤ [`MAX_BATCHES`] contiguous
//!   batches of whole cycles. A and B agree on a statistic when
//!   `|s_A − s_B| ≤ sigmas · √(se_A² + se_B²)`. This is the test for builds that change
//!   round-off but not the physics.
//!
//! By default both levels must agree; `statistical_only` asks only for the second. Which answers
//! what is [`MODES`]: two seeds are two packings, whose statistics differ by more than one run's
//! error (the spread between packings, VALIDATION.md), so a pair of seeds is reported as such
//! ([`Report::packings`]) rather than judged by one run's error bars.

use std::path::Path;

use crate::io::runfile::RunFile;

/// Which mode answers which question, in one line (printed by `grainbox compare`).
pub const MODES: &str =
    "\"same run?\" is the default (sample by sample: same build, scene and seed); \
\"same physics?\" is --statistical (same scene and seed under another build, compiler or \
round-off); two seeds are two packings: compare seed ensembles (sweep --summary), not one pair";

/// Comparison settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Relative tolerance of the sample-by-sample level (relative to the series' RMS).
    pub tolerance: f64,
    /// Allowed distance of two statistics, in combined standard errors.
    pub sigmas: f64,
    /// Skip the sample-by-sample level.
    pub statistical_only: bool,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            tolerance: 1e-9,
            sigmas: 5.0,
            statistical_only: false,
        }
    }
}

/// One compared quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// What: `series y_exp`, `mean tau`, `fluctuation p_o`, ...
    pub what: String,
    /// Units of a and b.
    pub units: &'static str,
    /// Value in A (for series: the RMS; for statistics: the statistic).
    pub a: f64,
    /// Value in B.
    pub b: f64,
    /// How far apart, in words (`max |Δ|/rms 3e-2 at sample 812`, `2.1 σ`).
    pub distance: String,
    /// Within the tolerance.
    pub agree: bool,
}

/// The result of [`compare`].
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Sample-by-sample rows (empty with `statistical_only`).
    pub samples: Vec<Row>,
    /// Statistical rows.
    pub statistics: Vec<Row>,
    /// Config keys whose values differ (`key: a vs b`), for information; output.path ignored.
    pub config_differences: Vec<String>,
    /// Batches used for the statistical errors.
    pub batches: usize,
    /// When A and B are different packings (their seeds, particle counts or radius
    /// distributions differ), which keys say so: their statistics then differ by the packing
    /// spread, which one run's error bars do not contain.
    pub packings: Option<String>,
}

impl Report {
    /// Every row agrees.
    pub fn agree(&self) -> bool {
        self.samples.iter().chain(&self.statistics).all(|r| r.agree)
    }

    /// A text table of the rows that disagree (all rows with `all`).
    pub fn table(&self, all: bool) -> String {
        let mut s = format!(
            "{:<28} {:>14} {:>14}  {:<10} {}\n",
            "quantity", "A", "B", "units", "distance"
        );
        for r in self.samples.iter().chain(&self.statistics) {
            if all || !r.agree {
                s.push_str(&format!(
                    "{:<28} {:>14.6e} {:>14.6e}  {:<10} {}{}\n",
                    r.what,
                    r.a,
                    r.b,
                    r.units,
                    r.distance,
                    if r.agree { "" } else { "   DIFFERS" }
                ));
            }
        }
        s
    }
}

fn rms(x: &[f64]) -> f64 {
    let finite: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return 0.0;
    }
    (finite.iter().map(|v| v * v).sum::<f64>() / finite.len() as f64).sqrt()
}

/// Sample-by-sample comparison of one array.
fn compare_samples(what: String, units: &'static str, a: &[f64], b: &[f64], tol: f64) -> Row {
    let (ra, rb) = (rms(a), rms(b));
    if a.len() != b.len() {
        return Row {
            what,
            units,
            a: ra,
            b: rb,
            distance: format!("{} vs {} values", a.len(), b.len()),
            agree: false,
        };
    }
    let scale = ra.max(rb).max(f64::MIN_POSITIVE);
    // A field cell no disk visited is NaN: empty in both runs is agreement; empty in one only is a
    // difference, counted apart rather than as an infinite distance.
    let (mut worst, mut at, mut over, mut empty) = (0.0f64, 0usize, 0usize, 0usize);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if x.is_nan() || y.is_nan() {
            if x.is_nan() != y.is_nan() {
                empty += 1;
            }
            continue;
        }
        let d = (x - y).abs() / scale;
        if d > tol {
            over += 1;
        }
        if d > worst {
            worst = d;
            at = i;
        }
    }
    let mut distance = if worst == 0.0 && empty == 0 {
        "identical".to_string()
    } else {
        format!(
            "max |Δ|/rms {worst:.2e} at {at}; {over} of {} beyond tolerance",
            a.len()
        )
    };
    if empty > 0 {
        distance.push_str(&format!("; {empty} empty in one run only"));
    }
    Row {
        what,
        units,
        a: ra,
        b: rb,
        distance,
        agree: over == 0 && empty == 0,
    }
}

/// Mean and fluctuation of a slice.
fn mean_fluct(x: &[f64]) -> (f64, f64) {
    crate::run::observe::mean_std(x)
}

/// Fewest measured cycles (= batches) for a statistical comparison.
pub const MIN_BATCHES: usize = 4;
/// Most batches: fewer, longer batches keep slow fluctuations (many cycles long in small beds)
/// inside the batches, so the batches are closer to independent.
pub const MAX_BATCHES: usize = 10;

/// `[(mean, se), (fluctuation, se)]` of a series: the statistics of the whole series, with
/// jackknife standard errors over `batches` contiguous batches (leave one batch out at a time:
/// se² = (B − 1)/B · Σ (s₍ₖ₎ − s̄)²). The jackknife sees between-batch variation of the mean that
/// a per-batch fluctuation would miss.
fn jackknife(x: &[f64], batches: usize) -> [(f64, f64); 2] {
    let (m, s) = mean_fluct(x);
    let len = x.len() / batches;
    let b = batches as f64;
    let mut loo: Vec<(f64, f64)> = Vec::with_capacity(batches);
    for k in 0..batches {
        let rest: Vec<f64> = x[..k * len]
            .iter()
            .chain(&x[(k + 1) * len..batches * len])
            .copied()
            .collect();
        loo.push(mean_fluct(&rest));
    }
    let se = |f: fn(&(f64, f64)) -> f64| {
        let mean = loo.iter().map(f).sum::<f64>() / b;
        ((b - 1.0) / b * loo.iter().map(|v| (f(v) - mean).powi(2)).sum::<f64>()).sqrt()
    };
    [(m, se(|v| v.0)), (s, se(|v| v.1))]
}

/// Compare runs `a` and `b`. `Err` is a one-line reason why an input is unusable (missing, not
/// HDF5, not a grainbox run, incomplete, truncated, too short for statistics).
pub fn compare(a: &Path, b: &Path, opts: &Options) -> Result<Report, String> {
    let open = |p: &Path| -> Result<RunFile, String> {
        let f = RunFile::open(p).map_err(|e| e.to_string())?;
        if f.being_written {
            return Err(format!(
                "{}: open for writing by another process (or its writer was killed): the run has \
                 not finished (complete = false); compare needs finished runs",
                p.display()
            ));
        }
        if !f.complete {
            return Err(format!(
                "{}: complete = false: the run was killed, failed or is still running",
                p.display()
            ));
        }
        Ok(f)
    };
    let (fa, fb) = (open(a)?, open(b)?);
    // Both complete, so no rows were dropped: unequal series in a complete file are refused.
    let (sa, sb) = (fa.series_columns(), fb.series_columns());
    // Runs asked for no fields (`output.y_bins = 0`) have none to compare.
    let no_fields = |f: &RunFile| f.config_f64("output.y_bins") == Some(0.0);
    let (qa, qb) = if no_fields(&fa) && no_fields(&fb) {
        (Vec::new(), Vec::new())
    } else {
        fn fields(f: &RunFile) -> Result<Vec<(&'static str, &[f64])>, String> {
            let q = f.field_columns();
            if q.is_empty() {
                Err(format!(
                    "{}: no phase-averaged fields (no /fields/v_y)",
                    f.path.display()
                ))
            } else {
                Ok(q)
            }
        }
        (fields(&fa)?, fields(&fb)?)
    };

    let mut config_differences = Vec::new();
    // Defaults filled in: a file that did not list them ran with them.
    let filled = crate::scene::config::comparable;
    let (la, lb) = (flatten(&filled(&fa.config)), flatten(&filled(&fb.config)));
    let mut keys: Vec<&String> = la.iter().chain(&lb).map(|(k, _)| k).collect();
    keys.sort();
    keys.dedup();
    for k in keys {
        if k == "output.path" {
            continue;
        }
        let va = la.iter().find(|(q, _)| q == k).map(|(_, v)| v.as_str());
        let vb = lb.iter().find(|(q, _)| q == k).map(|(_, v)| v.as_str());
        if va != vb {
            config_differences.push(format!(
                "{k}: {} vs {}",
                va.unwrap_or("(default)"),
                vb.unwrap_or("(default)")
            ));
        }
    }

    let units = |name: &str| {
        crate::run::observe::SERIES
            .iter()
            .find(|(n, _)| *n == name)
            .map_or("", |(_, u)| *u)
    };
    let mut samples = Vec::new();
    if !opts.statistical_only {
        for ((name, x), (_, y)) in sa.iter().zip(&sb) {
            samples.push(compare_samples(
                format!("series {name}"),
                units(name),
                x,
                y,
                opts.tolerance,
            ));
        }
        // A mixture's species heights, when both files have the same species (the configs'
        // difference says so when they do not).
        let (ya, yb) = (&fa.series.y_species, &fb.series.y_species);
        if ya.iter().map(|(n, _)| n).eq(yb.iter().map(|(n, _)| n)) {
            for ((name, x), (_, y)) in ya.iter().zip(yb) {
                samples.push(compare_samples(
                    format!("series y_species/{name}"),
                    "cm",
                    x,
                    y,
                    opts.tolerance,
                ));
            }
        }
        for ((name, x), (_, y)) in qa.iter().zip(&qb) {
            let u = match *name {
                "density" => "1",
                "v_y" => "cm/s",
                _ => "cm^2/s^2",
            };
            samples.push(compare_samples(
                format!("field {name}"),
                u,
                x,
                y,
                opts.tolerance,
            ));
        }
    }

    // Batches of whole cycles, at most MAX_BATCHES, from the shorter of the two runs.
    let spc =
        |f: &RunFile| (f.config_f64("run.samples_per_cycle").unwrap_or(100.0) as usize).max(1);
    let cycles = |f: &RunFile, n: usize| n / spc(f);
    let na = sa[0].1.len();
    let nb = sb[0].1.len();
    let c = cycles(&fa, na).min(cycles(&fb, nb));
    if c < MIN_BATCHES {
        return Err(format!(
            "{}: {c} measured cycles: at least {MIN_BATCHES} are needed to estimate statistical errors",
            if cycles(&fa, na) < MIN_BATCHES { a } else { b }.display()
        ));
    }
    let batches = c.min(MAX_BATCHES);
    // The bed's weight per width M g / W, dyn/cm: the scale of the bottom pressure.
    let weight = |f: &RunFile| -> Result<f64, String> {
        let m = f
            .summary
            .get("total_mass")
            .copied()
            .ok_or_else(|| format!("{}: /summary has no total_mass", f.path.display()))?;
        Ok(m * f.scene.geometry.gravity / f.scene.geometry.width)
    };
    let weights = [weight(&fa)?, weight(&fb)?];
    let mut statistics = Vec::new();
    // The five series' statistics, then a mixture's species heights when both files have the
    // same species: (name, unit, A's series, B's series).
    fn series<'a>(s: &[(&'static str, &'a [f64])], name: &str) -> &'a [f64] {
        s.iter()
            .find(|(n, _)| *n == name)
            .expect("series present")
            .1
    }
    let mut columns: Vec<(String, &'static str, [&[f64]; 2])> =
        ["y_exp", "v_y", "tau", "p_o", "p_o_inst"]
            .into_iter()
            .map(|name| {
                (
                    name.to_string(),
                    units(name),
                    [series(&sa, name), series(&sb, name)],
                )
            })
            .collect();
    let (ya, yb) = (&fa.series.y_species, &fb.series.y_species);
    if ya.iter().map(|(n, _)| n).eq(yb.iter().map(|(n, _)| n)) {
        for ((n, x), (_, y)) in ya.iter().zip(yb) {
            columns.push((format!("y_species/{n}"), "cm", [&x[..], &y[..]]));
        }
    }
    for (name, unit, pair) in &columns {
        let name = name.as_str();
        let mut est = Vec::new();
        for (k, (x, f)) in [(pair[0], &fa), (pair[1], &fb)].into_iter().enumerate() {
            // Whole cycles only, the same number in every batch.
            let keep = (x.len() / spc(f) / batches) * batches * spc(f);
            // Pressures in units of M g / W: the mass is one packing's draw of the radii.
            let scale = if name.starts_with("p_o") && weights[k] > 0.0 {
                1.0 / weights[k]
            } else {
                1.0
            };
            let x: Vec<f64> = x[..keep].iter().map(|v| v * scale).collect();
            est.push(jackknife(&x, batches));
        }
        let (mean_label, fluct_label, unit) = if name.starts_with("p_o") {
            (
                format!("mean {name}/(Mg/W)"),
                format!("fluctuation {name}/(Mg/W)"),
                "1",
            )
        } else {
            (format!("mean {name}"), format!("fluctuation {name}"), *unit)
        };
        for (what, j) in [(mean_label, 0usize), (fluct_label, 1)] {
            let (x, ex) = est[0][j];
            let (y, ey) = est[1][j];
            let err = (ex * ex + ey * ey).sqrt();
            let d = (x - y).abs();
            let (agree, distance) = if d == 0.0 {
                (true, "identical".to_string())
            } else if err > 0.0 && err.is_finite() {
                let z = d / err;
                (z <= opts.sigmas, format!("{z:.2} σ (σ = {err:.3e})"))
            } else {
                (false, "differs, no statistical error".to_string())
            };
            statistics.push(Row {
                what,
                units: unit,
                a: x,
                b: y,
                distance,
                agree,
            });
        }
    }
    // Keys that draw the packing: a difference in any makes A and B two packings.
    let packing_keys = ["run.seed", "particles."];
    let differing: Vec<&str> = config_differences
        .iter()
        .filter(|d| {
            // Densities and names do not move the inserted disks; counts and radii do.
            let key = d.split(':').next().unwrap_or(d);
            let mass_only = key == "particles.density"
                || (key.starts_with("particles.species[")
                    && (key.ends_with("].density") || key.ends_with("].name")));
            packing_keys.iter().any(|k| d.starts_with(k)) && !mass_only
        })
        .map(|d| d.split(':').next().unwrap_or(d))
        .collect();
    let packings = (!differing.is_empty()).then(|| differing.join(", "));
    Ok(Report {
        samples,
        statistics,
        config_differences,
        batches,
        packings,
    })
}

/// (dotted key, value as TOML text) of every leaf of a config.
fn flatten(t: &toml::Table) -> Vec<(String, String)> {
    let mut leaves = Vec::new();
    crate::scene::config::leaf_paths("", t, &mut leaves);
    let mut out = Vec::new();
    for (k, v) in leaves {
        // An array of tables (`[[particles.species]]`) by its tables' keys, numbered from 1.
        match v.as_array() {
            Some(a) if !a.is_empty() && a.iter().all(toml::Value::is_table) => {
                for (i, x) in a.iter().enumerate() {
                    let mut sub = Vec::new();
                    let table = x.as_table().expect("checked above");
                    crate::scene::config::leaf_paths(&format!("{k}[{}]", i + 1), table, &mut sub);
                    out.extend(sub.into_iter().map(|(k, v)| (k, v.to_string())));
                }
            }
            _ => out.push((k, v.to_string())),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_agree_within_tolerance_and_count_outliers() {
        let a = [1.0, -1.0, 1.0, f64::NAN];
        let b = [1.0, -1.0 + 1e-12, 1.0, f64::NAN];
        assert!(compare_samples("x".into(), "", &a, &b, 1e-9).agree);
        let c = [1.0, -1.0, 1.1, f64::NAN];
        let r = compare_samples("x".into(), "", &a, &c, 1e-9);
        assert!(!r.agree);
        assert!(r.distance.contains("1 of 4"), "{}", r.distance);
        assert!(!compare_samples("x".into(), "", &a, &a[..3], 1e-9).agree);
        let r = compare_samples("x".into(), "", &a, &[1.0, -1.0, 1.0, 0.0], 1e-9);
        assert!(!r.agree);
        // An empty cell on one side is named as such, never as an infinite distance.
        assert!(
            r.distance.contains("1 empty in one run only"),
            "{}",
            r.distance
        );
        assert!(!r.distance.contains("inf"), "{}", r.distance);
    }

    #[test]
    fn batch_errors_of_white_noise_scale_as_one_over_root_n() {
        // Independent uniform values on [0, 1): mean 1/2, std 1/√12; the standard error of the
        // mean of 20 000 values is 1/√(12 · 20 000) = 2.04e-3.
        let mut rng = crate::model::rng::Rng::new(3);
        let x: Vec<f64> = (0..20_000).map(|_| rng.uniform()).collect();
        let [(m, se), (s, _)] = jackknife(&x, 20);
        assert!((m - 0.5).abs() < 4.0 * se);
        assert!((s - (1.0f64 / 12.0).sqrt()).abs() < 0.01);
        let expected = (1.0 / (12.0 * 20_000.0f64)).sqrt();
        // The batch estimate from 20 batches is good to ~ 1/√(2·19) ≈ 16 %; allow 50 %.
        assert!((se / expected - 1.0).abs() < 0.5, "se {se} vs {expected}");
    }
}
