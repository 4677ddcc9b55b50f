//! Compaction under taps (`drive.waveform = "taps"`, docs/physics.md §22): the packing fraction
//! of the bed at rest between taps, and the logarithmic compaction law of the Chicago
//! experiments (Knight, Fandrich, Lau, Jaeger & Nagel 1995) fitted to it.

/// The bed's packing fraction before the first tap and after each tap, and the law fitted.
#[derive(Debug, Clone, PartialEq)]
pub struct Compaction {
    /// Taps before each measurement (0: the relaxed bed, before the first tap).
    pub taps: Vec<f64>,
    /// Packing fraction φ after that many taps ([`packing_fraction`]).
    pub phi: Vec<f64>,
    /// The law fitted to (taps, φ), when there are enough taps to fit it.
    pub fit: Option<LogLaw>,
    /// dφ/d ln(1 + n) by least squares over every measurement: the compaction per e-fold of
    /// taps, a model-free rate (> 0: the bed compacts).
    pub log_slope: f64,
}

/// φ(n) = φ_f − Δφ / (1 + B ln(1 + n/τ)) (Knight et al. 1995, eq. 1): the packing fraction
/// after n taps, from φ_f − Δφ at n = 0 towards φ_f, slower than any power of n.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogLaw {
    /// φ_f, the final packing fraction.
    pub phi_f: f64,
    /// Δφ, the compaction still to come at n = 0.
    pub delta: f64,
    /// B (dimensionless).
    pub b: f64,
    /// τ, taps.
    pub tau: f64,
    /// Root-mean-square residual of φ.
    pub rms: f64,
    /// Whether a constant ended on the edge of its range ([`fit`]): the taps do not pin the law.
    pub at_bound: bool,
}

impl LogLaw {
    /// φ after `n` taps.
    pub fn at(&self, n: f64) -> f64 {
        self.phi_f - self.delta / (1.0 + self.b * (1.0 + n / self.tau).ln())
    }
}

/// The densest packing of disks, π/(2√3) (hexagonal): the largest φ_f a fit may take.
pub const HEXAGONAL: f64 = 0.906_899_682_117_108_9;

/// Fewest measurements after taps for a fit: the law has four constants.
pub const MIN_TAPS_FOR_FIT: usize = 8;

/// The packing fraction of a bed at rest whose centre of mass lies `y_cm` (cm) above the bottom
/// plate: its disks' area `area` (cm²) over the area of a column of width `width` (cm) and
/// twice that height. This is the bed of uniform packing with a flat top and the same centre of
/// mass; the loose surface layer makes it an estimate, the same for every tap, so that its
/// changes are the bed's compaction (Δφ/φ = −Δy_cm/y_cm).
pub fn packing_fraction(area: f64, width: f64, y_cm: f64) -> f64 {
    area / (2.0 * width * y_cm)
}

/// The compaction of a tapped run from its series: times `t` (s since the drive started) and
/// `y_exp` (cm, centre of mass − `y_rest`), one tap at the start of every `every` cycles of
/// `period` (s). After tap k, φ is taken from the mean centre of mass over the last cycle
/// before the next tap (the bed at rest), for every such cycle wholly inside the series; the
/// relaxed bed (y_rest) is tap 0. `None` unless `every` ≥ 2.
pub fn compaction(
    t: &[f64],
    y_exp: &[f64],
    y_rest: f64,
    area: f64,
    width: f64,
    period: f64,
    every: u64,
) -> Option<Compaction> {
    if every < 2 || t.is_empty() || period.is_nan() || period <= 0.0 {
        return None;
    }
    let group = every as f64 * period;
    // Sample times are multiples of period / samples_per_cycle: a window's ends sit on sample
    // times, so each end is taken with half a sample's slack to the inside of the window.
    let slack = if t.len() > 1 {
        0.5 * (t[1] - t[0])
    } else {
        0.0
    };
    let (mut taps, mut phi) = (vec![0.0], vec![packing_fraction(area, width, y_rest)]);
    for k in 1.. {
        let (lo, hi) = (k as f64 * group - period, k as f64 * group);
        if hi > t[t.len() - 1] + 3.0 * slack {
            break;
        }
        let (mut sum, mut n) = (0.0, 0usize);
        for (&ti, &y) in t.iter().zip(y_exp) {
            if ti >= lo - slack && ti < hi - slack {
                sum += y;
                n += 1;
            }
        }
        if n == 0 {
            continue;
        }
        taps.push(k as f64);
        phi.push(packing_fraction(area, width, y_rest + sum / n as f64));
    }
    let fit = (taps.len() > MIN_TAPS_FOR_FIT)
        .then(|| fit(&taps, &phi))
        .flatten();
    let ln: Vec<f64> = taps.iter().map(|n| n.ln_1p()).collect();
    let log_slope =
        super::fit_line(&ln, &phi, f64::NEG_INFINITY, f64::INFINITY).map_or(f64::NAN, |l| l.slope);
    Some(Compaction {
        taps,
        phi,
        fit,
        log_slope,
    })
}

/// The [`LogLaw`] of least squares through (n, φ): for given B and τ the law is linear in φ_f
/// and Δφ (φ_f at most [`HEXAGONAL`]), solved exactly; B and τ by a search over a log grid
/// (B in 10⁻²…10², τ from 0.1 taps to the last tap) refined four times around the best point.
/// `None` if no point of the grid fits.
pub fn fit(n: &[f64], phi: &[f64]) -> Option<LogLaw> {
    let linear = |b: f64, tau: f64| -> Option<LogLaw> {
        // φ = φ_f − Δφ x, x = 1/(1 + B ln(1 + n/τ)).
        let m = n.len() as f64;
        let x: Vec<f64> = n
            .iter()
            .map(|&k| 1.0 / (1.0 + b * (1.0 + k / tau).ln()))
            .collect();
        let (sx, sy) = (x.iter().sum::<f64>(), phi.iter().sum::<f64>());
        let sxx: f64 = x.iter().map(|v| v * v).sum();
        let sxy: f64 = x.iter().zip(phi).map(|(a, c)| a * c).sum();
        let det = m * sxx - sx * sx;
        if det.is_nan() || det.abs() <= 1e-300 {
            return None;
        }
        let mut slope = (m * sxy - sx * sy) / det;
        let mut phi_f = (sy - slope * sx) / m;
        // Noisy taps let the law slide towards φ_f → ∞ with B → 0 (its small-B limit is
        // linear in ln n): φ_f is held at the hexagonal packing, the densest of disks.
        if phi_f > HEXAGONAL {
            phi_f = HEXAGONAL;
            // φ_f − φ = Δφ x: least squares for Δφ alone.
            slope = -x
                .iter()
                .zip(phi)
                .map(|(a, c)| a * (HEXAGONAL - c))
                .sum::<f64>()
                / sxx;
        }
        let sse: f64 = x
            .iter()
            .zip(phi)
            .map(|(a, c)| (c - (phi_f + slope * a)).powi(2))
            .sum();
        Some(LogLaw {
            phi_f,
            delta: -slope,
            b,
            tau,
            rms: (sse / m).sqrt(),
            at_bound: false,
        })
    };
    // τ beyond the last tap makes the law linear in n over the data, B beyond 10² or below
    // 10⁻² a step or a straight line in ln n: the search stays inside, and says when it ends
    // on an edge.
    let last = n.iter().copied().fold(1.0, f64::max);
    let (b_range, t_range) = ((-2.0, 2.0), (-1.0, last.log10()));
    let (mut lb, mut lt, mut span) = (0.0_f64, 0.5 * (t_range.0 + t_range.1), 2.0_f64);
    let mut best: Option<LogLaw> = None;
    for _ in 0..5 {
        const STEPS: i32 = 24;
        let (cb, ct) = (lb, lt);
        for i in -STEPS..=STEPS {
            for j in -STEPS..=STEPS {
                let clampf = |v: f64, (lo, hi): (f64, f64)| v.clamp(lo, hi);
                let b = 10f64.powf(clampf(cb + span * i as f64 / STEPS as f64, b_range));
                let tau = 10f64.powf(clampf(ct + span * j as f64 / STEPS as f64, t_range));
                if let Some(l) = linear(b, tau) {
                    if l.rms.is_finite() && best.is_none_or(|o| l.rms < o.rms) {
                        best = Some(l);
                        (lb, lt) = (b.log10(), tau.log10());
                    }
                }
            }
        }
        span /= 4.0;
    }
    let edge = |v: f64, (lo, hi): (f64, f64)| {
        let l = v.log10();
        (l - lo).abs() < 1e-9 || (l - hi).abs() < 1e-9
    };
    best.map(|l| LogLaw {
        at_bound: l.phi_f == HEXAGONAL || edge(l.b, b_range) || edge(l.tau, t_range),
        ..l
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The law's own values are fitted back to its constants; a bed at y_cm = 2 cm of 3.3 cm²
    /// in 1 cm is at φ = 0.825.
    #[test]
    fn fit_recovers_the_constants_of_the_law() {
        let law = LogLaw {
            phi_f: 0.84,
            delta: 0.03,
            b: 0.5,
            tau: 4.0,
            rms: 0.0,
            at_bound: false,
        };
        let n: Vec<f64> = (0..200).map(|k| k as f64).collect();
        let phi: Vec<f64> = n.iter().map(|&k| law.at(k)).collect();
        let f = fit(&n, &phi).unwrap();
        assert!(f.rms < 1e-6, "{f:?}");
        for k in [0.0, 10.0, 100.0, 199.0] {
            assert!((f.at(k) - law.at(k)).abs() < 1e-5, "{f:?}");
        }
        assert!(
            (f.phi_f - 0.84).abs() < 2e-3 && (f.b / 0.5 - 1.0).abs() < 0.1,
            "{f:?}"
        );
        assert!((packing_fraction(3.3, 1.0, 2.0) - 0.825).abs() < 1e-12);
    }

    /// After k taps φ comes from the last cycle before tap k + 1; tap 0 is the relaxed bed.
    #[test]
    fn compaction_reads_the_cycle_before_each_tap() {
        let (period, every, spc) = (0.1, 3u64, 10);
        let t: Vec<f64> = (0..spc * 3 * 5)
            .map(|k| k as f64 * period / spc as f64)
            .collect();
        // The centre of mass drops 0.01 cm at every tap and is noise-free at rest.
        let y: Vec<f64> = t
            .iter()
            .map(|&ti| -0.01 * ((ti / (every as f64 * period)).floor() + 1.0))
            .collect();
        let c = compaction(&t, &y, 2.0, 4.0, 1.0, period, every).unwrap();
        assert_eq!(c.taps, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        for (k, phi) in c.phi.iter().enumerate() {
            let y_cm = 2.0 - 0.01 * k as f64;
            assert!((phi - 4.0 / (2.0 * y_cm)).abs() < 1e-12, "{k} {phi}");
        }
        assert!(compaction(&t, &y, 2.0, 4.0, 1.0, period, 1).is_none());
    }
}
