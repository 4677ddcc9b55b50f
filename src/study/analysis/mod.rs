//! Analysis of a run's samples and fields (paper Figs. 2–6): power spectrum, phase averages,
//! space–time maps, wave fronts and peak decay. Pure numerics on slices, so every function is
//! tested on synthetic signals with a known answer; [`run`] applies them to a run file and
//! [`theory`] holds the kinetic-theory predictions they are compared with. CGS units.

pub mod flow;
pub mod intruder;
pub mod run;
pub mod taps;
pub mod theory;

use std::f64::consts::TAU;

use rustfft::{num_complex::Complex, FftPlanner};

/// One-sided power spectrum of a real series.
///
/// Window: rectangular (none). The measured series spans a whole number of drive cycles, so the
/// drive frequency falls exactly on a bin and a window would only widen the peaks.
/// Normalisation: a one-sided power spectral density P_k (units of x² per Hz) such that
/// Σ_k P_k Δf equals the mean square (1/N) Σ x_n² of the input (Parseval), with Δf = 1/(N Δt).
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    /// Bin frequencies k Δf, k = 0 … N/2, Hz.
    pub frequency: Vec<f64>,
    /// Power spectral density per bin, (units of x)²/Hz.
    pub power: Vec<f64>,
    /// Bin width Δf = 1/(N Δt), Hz.
    pub df: f64,
}

/// The drive line against the rest of the spectrum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakRatio {
    /// Largest power within one bin of the drive frequency, (units of x)²/Hz.
    pub drive_power: f64,
    /// Frequency of the strongest local maximum more than two bins away from the drive
    /// frequency (DC excluded), Hz.
    pub other_frequency: f64,
    /// Its power, (units of x)²/Hz.
    pub other_power: f64,
    /// drive_power / other_power (> 1: the drive mode dominates).
    pub ratio: f64,
}

/// Power spectrum of `x` sampled every `dt` seconds (see [`Spectrum`] for window and
/// normalisation). The caller removes the mean when it wants the fluctuation only.
pub fn power_spectrum(x: &[f64], dt: f64) -> Spectrum {
    let n = x.len();
    if n == 0 {
        return Spectrum {
            frequency: Vec::new(),
            power: Vec::new(),
            df: f64::NAN,
        };
    }
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v, 0.0)).collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let df = 1.0 / (n as f64 * dt);
    let half = n / 2;
    let norm = 1.0 / (n as f64 * n as f64 * df);
    let power = (0..=half)
        .map(|k| {
            // Fold negative frequencies onto positive ones; DC and (even N) Nyquist are unique.
            let both = k != 0 && !(n % 2 == 0 && k == half);
            buf[k].norm_sqr() * norm * if both { 2.0 } else { 1.0 }
        })
        .collect();
    Spectrum {
        frequency: (0..=half).map(|k| k as f64 * df).collect(),
        power,
        df,
    }
}

impl Spectrum {
    /// Σ P_k Δf: the mean square of the input, (units of x)².
    pub fn total_power(&self) -> f64 {
        self.power.iter().sum::<f64>() * self.df
    }

    /// Frequency (Hz) and power of the highest bin, DC excluded.
    pub fn dominant(&self) -> (f64, f64) {
        self.power.iter().enumerate().skip(1).fold(
            (f64::NAN, f64::NEG_INFINITY),
            |best, (k, &p)| {
                if p > best.1 {
                    (self.frequency[k], p)
                } else {
                    best
                }
            },
        )
    }

    /// The power near the drive frequency `f` (Hz) against the strongest other peak.
    pub fn drive_ratio(&self, f: f64) -> PeakRatio {
        let n = self.power.len();
        let kf = (f / self.df).round() as isize;
        let near = |k: usize, w: isize| (k as isize - kf).abs() <= w;
        let drive_power = (0..n)
            .filter(|&k| near(k, 1))
            .map(|k| self.power[k])
            .fold(0.0, f64::max);
        let mut other = (f64::NAN, 0.0);
        for k in 1..n {
            let p = self.power[k];
            let left = self.power[k - 1];
            let right = if k + 1 < n { self.power[k + 1] } else { 0.0 };
            if p > left && p >= right && !near(k, 2) && p > other.1 {
                other = (self.frequency[k], p);
            }
        }
        PeakRatio {
            drive_power,
            other_frequency: other.0,
            other_power: other.1,
            ratio: drive_power / other.1,
        }
    }
}

/// Average of a series over the drive cycle, in phase bins of equal width.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseAverage {
    /// Bin edges, rad (bins + 1 values from 0 to 2π).
    pub edges: Vec<f64>,
    /// Mean phase of the samples in each bin, rad (the bin centre where it is empty).
    pub phase: Vec<f64>,
    /// Mean of the series in each bin (NaN where empty), units of the series.
    pub mean: Vec<f64>,
    /// Samples per bin.
    pub count: Vec<usize>,
}

/// Phase-average `x(t)` over the cycles of drive frequency `f` (Hz) in `bins` equal bins of the
/// drive phase φ = 2πft mod 2π (rad; plate y_b = A sin φ, t from the start of the drive).
///
/// Samples taken at exact multiples of the bin width (the protocol samples at k/(f·bins))
/// sit on bin edges; a shift of 10⁻⁶ bin puts each in the bin it starts, whatever the rounding
/// of f·t. The reported phase of a bin is the mean phase of its samples, so no half-bin bias.
pub fn phase_average(t: &[f64], x: &[f64], f: f64, bins: usize) -> PhaseAverage {
    let mut sum = vec![0.0; bins];
    let mut sum_phase = vec![0.0; bins];
    let mut count = vec![0usize; bins];
    for (&ti, &xi) in t.iter().zip(x) {
        let cyc = (f * ti).rem_euclid(1.0);
        let b = ((cyc * bins as f64 + 1e-6).floor() as usize) % bins;
        // The sample's phase measured from the bin's start (cyc may have wrapped to ~1).
        let start = b as f64 / bins as f64;
        let off = (cyc - start).rem_euclid(1.0);
        let off = if off > 0.5 { off - 1.0 } else { off };
        sum[b] += xi;
        sum_phase[b] += TAU * (start + off);
        count[b] += 1;
    }
    let width = TAU / bins as f64;
    PhaseAverage {
        edges: (0..=bins).map(|k| k as f64 * width).collect(),
        phase: (0..bins)
            .map(|b| {
                if count[b] > 0 {
                    sum_phase[b] / count[b] as f64
                } else {
                    (b as f64 + 0.5) * width
                }
            })
            .collect(),
        mean: (0..bins)
            .map(|b| {
                if count[b] > 0 {
                    sum[b] / count[b] as f64
                } else {
                    f64::NAN
                }
            })
            .collect(),
        count,
    }
}

impl PhaseAverage {
    /// The maximum of the average and its phase (rad): (value, phase).
    pub fn max(&self) -> (f64, f64) {
        let mut best = (f64::NAN, f64::NAN);
        for (m, p) in self.mean.iter().zip(&self.phase) {
            if m.is_finite() && (best.0.is_nan() || *m > best.0) {
                best = (*m, *p);
            }
        }
        best
    }

    /// Fraction of the average's fluctuation power (mean removed) in the fundamental, from a
    /// discrete Fourier series over the bins (empty bins are skipped; 1 = a pure sinusoid).
    pub fn fundamental_fraction(&self) -> f64 {
        let pts: Vec<(f64, f64)> = self
            .phase
            .iter()
            .zip(&self.mean)
            .filter(|(_, m)| m.is_finite())
            .map(|(p, m)| (*p, *m))
            .collect();
        let n = pts.len() as f64;
        let mean = pts.iter().map(|p| p.1).sum::<f64>() / n;
        let var = pts.iter().map(|p| (p.1 - mean).powi(2)).sum::<f64>() / n;
        let (c, s) = pts.iter().fold((0.0, 0.0), |(c, s), (p, m)| {
            (c + (m - mean) * p.cos(), s + (m - mean) * p.sin())
        });
        // Power of a₁ cos φ + b₁ sin φ is (a₁² + b₁²)/2 with a₁ = 2c/n, b₁ = 2s/n.
        2.0 * (c * c + s * s) / (n * n) / var
    }
}

pub use crate::io::map::Map;

/// The phase of the maximum of a field at each height (paper Fig. 5) and the maximum itself
/// (Fig. 6).
#[derive(Debug, Clone, PartialEq)]
pub struct WaveFront {
    /// Height bin centres, cm.
    pub y: Vec<f64>,
    /// φ_max(y), unwrapped upward from the lowest height with data, rad (NaN where no data).
    pub phase: Vec<f64>,
    /// The field's value at φ_max(y), units of the field (NaN where no data).
    pub peak: Vec<f64>,
}

/// φ_max(y) and the peak value for every height bin of `map`. The raw argmax lies in [0, 2π);
/// going up, each value is shifted by the multiple of 2π that brings it closest to the one
/// below, so a wave that takes more than one cycle to cross the bed gives a continuous curve.
pub fn wave_front(map: &Map) -> WaveFront {
    let pc = map.phase_centers();
    let mut phase = Vec::with_capacity(map.y_bins());
    let mut peak = Vec::with_capacity(map.y_bins());
    let mut prev: Option<f64> = None;
    for y in 0..map.y_bins() {
        let mut best: Option<(f64, usize)> = None;
        for p in 0..map.phase_bins() {
            let v = map.get(p, y);
            if v.is_finite() && best.is_none_or(|(b, _)| v > b) {
                best = Some((v, p));
            }
        }
        match best {
            None => {
                phase.push(f64::NAN);
                peak.push(f64::NAN);
            }
            Some((v, p)) => {
                let mut ph = pc[p];
                if let Some(q) = prev {
                    ph += TAU * ((q - ph) / TAU).round();
                }
                prev = Some(ph);
                phase.push(ph);
                peak.push(v);
            }
        }
    }
    WaveFront {
        y: map.y_centers(),
        phase,
        peak,
    }
}

/// Least-squares straight line y = intercept + slope·x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// Slope, units of y per unit of x.
    pub slope: f64,
    /// Intercept at x = 0, units of y.
    pub intercept: f64,
    /// Standard error of the slope from the residuals (NaN with two points).
    pub slope_err: f64,
    /// Points used.
    pub n: usize,
}

/// Fit a line to the finite (x, y) pairs with x in [x_lo, x_hi]; None with fewer than two.
pub fn fit_line(x: &[f64], y: &[f64], x_lo: f64, x_hi: f64) -> Option<LineFit> {
    let pts: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && b.is_finite() && **a >= x_lo && **a <= x_hi)
        .map(|(a, b)| (*a, *b))
        .collect();
    let n = pts.len();
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / nf;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / nf;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx == 0.0 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let ssr: f64 = pts
        .iter()
        .map(|p| (p.1 - intercept - slope * p.0).powi(2))
        .sum();
    let slope_err = if n > 2 {
        (ssr / (nf - 2.0) / sxx).sqrt()
    } else {
        f64::NAN
    };
    Some(LineFit {
        slope,
        intercept,
        slope_err,
        n,
    })
}

/// Wave speed from a front: a crest at phase φ_max(y) passes height y at time φ_max/(2πf) (plus
/// whole cycles), so the speed is c = 2πf / (dφ_max/dy), cm/s, from a line fitted over heights
/// [y_lo, y_hi] (cm). Returns (c, its standard error, the fit).
pub fn wave_speed(front: &WaveFront, f: f64, y_lo: f64, y_hi: f64) -> Option<(f64, f64, LineFit)> {
    let fit = fit_line(&front.y, &front.phase, y_lo, y_hi)?;
    let c = TAU * f / fit.slope;
    Some((c, (c * fit.slope_err / fit.slope).abs(), fit))
}

/// Exponential decay length λ (cm) of v(y) ∝ exp(−y/λ), from a line fitted to ln v over heights
/// [y_lo, y_hi] (cm); non-positive values are skipped. Returns (λ, its standard error, the fit of
/// ln v). λ < 0 means the values grow with height.
pub fn decay_length(
    y: &[f64],
    values: &[f64],
    y_lo: f64,
    y_hi: f64,
) -> Option<(f64, f64, LineFit)> {
    let ln: Vec<f64> = values
        .iter()
        .map(|&v| if v > 0.0 { v.ln() } else { f64::NAN })
        .collect();
    let fit = fit_line(y, &ln, y_lo, y_hi)?;
    let lambda = -1.0 / fit.slope;
    Some((lambda, (lambda * fit.slope_err / fit.slope).abs(), fit))
}

/// The heights that hold the body of the bed: from the centre of the lowest to that of the
/// highest height bin whose time-mean area fraction is at least half the largest one, cm.
/// Fits of wave speed and decay use this range: above it the few particles make φ_max noise.
pub fn bed_range(y: &[f64], density: &[f64]) -> Option<(f64, f64)> {
    let max = density
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::NAN, f64::max);
    if max.is_nan() || max <= 0.0 {
        return None;
    }
    let inside: Vec<f64> = y
        .iter()
        .zip(density)
        .filter(|(_, d)| **d >= 0.5 * max)
        .map(|(y, _)| *y)
        .collect();
    Some((*inside.first()?, *inside.last()?))
}

/// Mean and fluctuation δX = √(⟨X²⟩ − ⟨X⟩²) of a series (see [`crate::run::observe::mean_std`]).
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    crate::run::observe::mean_std(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sinusoid_peak_within_one_bin_and_parseval() {
        // 20 000 samples at 1e-4 s (the paper's Fig. 2 sampling); a frequency between bins.
        let (n, dt, f0) = (20_000, 1e-4, 23.37);
        let x: Vec<f64> = (0..n)
            .map(|k| {
                0.7 * (TAU * f0 * k as f64 * dt + 0.3).sin()
                    + 0.1 * (TAU * 100.0 * k as f64 * dt).cos()
            })
            .collect();
        let s = power_spectrum(&x, dt);
        assert!((s.df - 0.5).abs() < 1e-12);
        let (fd, _) = s.dominant();
        assert!((fd - f0).abs() <= s.df, "dominant {fd} Hz vs {f0} Hz");
        let ms = x.iter().map(|v| v * v).sum::<f64>() / n as f64;
        assert!(
            (s.total_power() - ms).abs() < 1e-12 * ms,
            "Parseval: {} vs {ms}",
            s.total_power()
        );
        // A sinusoid of amplitude a has mean square a²/2; on a bin, all of it in one bin (up to
        // the rectangular window's leakage from the off-bin 23.37 Hz line, ≲ 1 %).
        let r = s.drive_ratio(100.0);
        assert!((r.drive_power * s.df - 0.005).abs() < 1e-4, "{r:?}");
        assert!((r.other_frequency - f0).abs() <= s.df);
        assert!(r.ratio < 1.0);
    }

    #[test]
    fn parseval_odd_length_and_dc() {
        let x: Vec<f64> = (0..1001)
            .map(|k| 1.0 + ((k * 37) % 11) as f64 * 0.1)
            .collect();
        let s = power_spectrum(&x, 0.01);
        let ms = x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64;
        assert!((s.total_power() - ms).abs() < 1e-10 * ms);
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        assert!((s.power[0] * s.df - mean * mean).abs() < 1e-10);
    }

    #[test]
    fn phase_average_recovers_a_waveform() {
        // 200 cycles of 100 samples of 2 + 3 cos φ at f = 100 Hz, sampled on the bin edges.
        let f = 100.0;
        let t: Vec<f64> = (0..20_000).map(|k| (50.0 + k as f64 / 100.0) / f).collect();
        let x: Vec<f64> = t.iter().map(|&t| 2.0 + 3.0 * (TAU * f * t).cos()).collect();
        let pa = phase_average(&t, &x, f, 100);
        assert!(pa.count.iter().all(|&c| c == 200), "{:?}", &pa.count[..5]);
        for (p, m) in pa.phase.iter().zip(&pa.mean) {
            assert!((m - (2.0 + 3.0 * p.cos())).abs() < 1e-9);
        }
        let (v, ph) = pa.max();
        assert!((v - 5.0).abs() < 1e-9 && ph.abs() < 1e-6, "{v} at {ph}");
        assert!((pa.fundamental_fraction() - 1.0).abs() < 1e-9);
        // A square wave has 8/π² ≈ 0.81 of its power in the fundamental.
        let sq: Vec<f64> = t
            .iter()
            .map(|&t| (TAU * f * t + 0.01).sin().signum())
            .collect();
        let ff = phase_average(&t, &sq, f, 100).fundamental_fraction();
        assert!(
            (ff - 8.0 / std::f64::consts::PI.powi(2)).abs() < 0.01,
            "{ff}"
        );
    }

    /// A Gaussian pulse travelling up at speed c: v(y, t) = exp(−(t − y/c − n/f)²/(2σ²)) summed
    /// over cycles n, on the phase grid of one cycle.
    fn pulse_map(c: f64, f: f64, sigma: f64, decay: f64) -> Map {
        let (np, ny, dy) = (100, 40, 0.1);
        let mut values = vec![0.0; np * ny];
        for p in 0..np {
            let t = (p as f64 + 0.5) / np as f64 / f;
            for yb in 0..ny {
                let y = (yb as f64 + 0.5) * dy;
                let mut v = 0.0;
                for n in -10..10 {
                    let s = t - y / c - n as f64 / f;
                    v += (-s * s / (2.0 * sigma * sigma)).exp();
                }
                values[p * ny + yb] = v * (-y / decay).exp();
            }
        }
        Map {
            phase_edges: (0..=np).map(|k| TAU * k as f64 / np as f64).collect(),
            y_edges: (0..=ny).map(|k| k as f64 * dy).collect(),
            values,
        }
    }

    #[test]
    fn travelling_pulse_gives_its_speed() {
        // 100 cm/s at 100 Hz: 4 cycles to cross the 4 cm grid, so the front must be unwrapped.
        let (c, f) = (100.0, 100.0);
        let front = wave_front(&pulse_map(c, f, 1e-3, 1e9));
        let span = front.phase.last().unwrap() - front.phase[0];
        assert!(span > 3.0 * TAU, "unwrapped span {span}");
        let (speed, _, fit) = wave_speed(&front, f, 0.0, 4.0).unwrap();
        // φ_max is quantised to the 100 phase bins: slope error ≲ one bin over the range.
        assert!((speed - c).abs() < 0.02 * c, "speed {speed} cm/s vs {c}");
        assert_eq!(fit.n, 40);
    }

    #[test]
    fn exponential_peak_gives_its_decay_length() {
        let front = wave_front(&pulse_map(300.0, 100.0, 1e-3, 1.7));
        let (lambda, err, _) = decay_length(&front.y, &front.peak, 0.0, 4.0).unwrap();
        // The phase grid samples the pulse crest off-centre by up to half a bin, which varies
        // with y: allow 2 %.
        assert!((lambda - 1.7).abs() < 0.02 * 1.7, "λ = {lambda} ± {err}");
        let y: Vec<f64> = (0..30).map(|k| k as f64 * 0.1).collect();
        let v: Vec<f64> = y.iter().map(|y| 5.0 * (-y / 0.8f64).exp()).collect();
        let (l, _, _) = decay_length(&y, &v, 0.5, 2.5).unwrap();
        assert!((l - 0.8).abs() < 1e-12);
    }

    #[test]
    fn fit_line_exact_and_range() {
        let x = [0.0, 1.0, 2.0, 3.0, 10.0];
        let y = [1.0, 3.0, 5.0, 7.0, 100.0];
        let fit = fit_line(&x, &y, 0.0, 3.0).unwrap();
        assert!((fit.slope - 2.0).abs() < 1e-12 && (fit.intercept - 1.0).abs() < 1e-12);
        assert_eq!(fit.n, 4);
        assert!(fit_line(&x, &y, 5.0, 6.0).is_none());
    }

    #[test]
    fn bed_range_is_the_dense_part() {
        let y = [0.1, 0.3, 0.5, 0.7, 0.9];
        let d = [0.2, 0.8, 0.7, 0.41, 0.1];
        assert_eq!(bed_range(&y, &d), Some((0.3, 0.7)));
    }

    #[test]
    fn map_accessors() {
        let m = pulse_map(100.0, 100.0, 1e-3, 1.0);
        assert_eq!((m.phase_bins(), m.y_bins()), (100, 40));
        assert_eq!(m.time_mean().len(), 40);
        let (lo, hi) = m.range();
        assert!(lo >= 0.0 && hi <= 1.0 + 1e-9 && hi > 0.9);
    }
}
