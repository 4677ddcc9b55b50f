//! The bottom plate's motion y_b(θ) as a function of the drive's clock θ = ω (t − t₀)
//! (docs/physics.md §19): the paper's sine, a sum of harmonics, or taps.

use std::f64::consts::TAU;

/// Most harmonics a [`Waveform::Harmonics`] holds: a fixed array keeps the plates `Copy` and the
/// per-step evaluation free of allocation.
pub const MAX_HARMONICS: usize = 8;

/// One term A sin(n (θ + φ) + φ_n) of a harmonic drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Harmonic {
    /// Multiple n of the drive frequency (n ≥ 1).
    pub n: u32,
    /// Amplitude A, cm.
    pub amplitude: f64,
    /// Phase φ_n, rad.
    pub phase: f64,
}

impl Harmonic {
    const ZERO: Harmonic = Harmonic {
        n: 1,
        amplitude: 0.0,
        phase: 0.0,
    };
}

/// How the bottom plate moves once the drive has started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Waveform {
    /// y_b = A sin(θ + φ): the paper's drive (φ = 0).
    Sine {
        /// Amplitude A, cm.
        amplitude: f64,
        /// Phase φ at the drive's start, rad.
        phase: f64,
    },
    /// y_b = Σ A_k sin(n_k (θ + φ) + φ_k): the first `len` of `terms`.
    Harmonics {
        /// The terms; those past `len` are unused.
        terms: [Harmonic; MAX_HARMONICS],
        /// Number of terms used.
        len: usize,
        /// Phase φ of the fundamental at the drive's start, rad (a shift of the whole waveform).
        phase: f64,
    },
    /// Taps: y_b = A sin θ during one cycle in every `every` (the first of each group), the
    /// plate at rest at y_b = 0 between them.
    Taps {
        /// Amplitude A of the tap cycle, cm.
        amplitude: f64,
        /// Cycles from the start of one tap to the next (≥ 1; 1 is the sine).
        every: u64,
    },
}

/// A waveform's extremes over its period, in units of the clock θ: multiply the velocity by ω
/// and the acceleration by ω² for cm/s and cm/s².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peaks {
    /// Largest |y_b|, cm.
    pub reach: f64,
    /// Largest |dy_b/dθ|, cm (the plate's speed is ω times it).
    pub velocity: f64,
    /// Largest |d²y_b/dθ²|, cm (the plate's acceleration is ω² times it).
    pub acceleration: f64,
}

impl Waveform {
    /// Harmonics from `(n, amplitude, phase)` rows; `None` when there are none or more than
    /// [`MAX_HARMONICS`].
    pub fn harmonics(rows: &[Harmonic], phase: f64) -> Option<Waveform> {
        if rows.is_empty() || rows.len() > MAX_HARMONICS {
            return None;
        }
        let mut terms = [Harmonic::ZERO; MAX_HARMONICS];
        terms[..rows.len()].copy_from_slice(rows);
        Some(Waveform::Harmonics {
            terms,
            len: rows.len(),
            phase,
        })
    }

    /// The used terms of a harmonic drive (empty for the others).
    pub fn terms(&self) -> &[Harmonic] {
        match self {
            Waveform::Harmonics { terms, len, .. } => &terms[..*len],
            _ => &[],
        }
    }

    /// Plate position (cm) and velocity (cm/s) at clock `theta` = ω (t − t₀) ≥ 0 (rad), for
    /// angular frequency `omega` (rad/s).
    #[inline]
    pub fn at(&self, theta: f64, omega: f64) -> (f64, f64) {
        match *self {
            Waveform::Sine { amplitude, phase } => {
                let (s, c) = (theta + phase).sin_cos();
                (amplitude * s, amplitude * omega * c)
            }
            Waveform::Harmonics { .. } => {
                let (mut y, mut v) = (0.0, 0.0);
                let shift = self.phase_shift();
                for h in self.terms() {
                    let n = h.n as f64;
                    let (s, c) = (n * (theta + shift) + h.phase).sin_cos();
                    y += h.amplitude * s;
                    v += h.amplitude * n * omega * c;
                }
                (y, v)
            }
            Waveform::Taps { amplitude, every } => {
                let cycle = (theta / TAU).floor();
                if cycle < 0.0 || (cycle as u64) % every != 0 {
                    return (0.0, 0.0);
                }
                let (s, c) = theta.sin_cos();
                (amplitude * s, amplitude * omega * c)
            }
        }
    }

    /// Where the plate rests before the drive starts: the waveform's position at θ = 0, cm (so
    /// the start does not jump it).
    pub fn rest(&self) -> f64 {
        self.at(0.0, 0.0).0
    }

    /// The phase φ of the fundamental at the drive's start, rad (0 for taps).
    pub fn phase_shift(&self) -> f64 {
        match *self {
            Waveform::Sine { phase, .. } | Waveform::Harmonics { phase, .. } => phase,
            Waveform::Taps { .. } => 0.0,
        }
    }

    /// Position (cm), velocity and acceleration (per unit clock, cm) at clock `theta`.
    fn derivatives(&self, theta: f64) -> [f64; 3] {
        let one = |a: f64, n: f64, arg: f64| {
            let (s, c) = arg.sin_cos();
            [a * s, a * n * c, -a * n * n * s]
        };
        match *self {
            Waveform::Sine { amplitude, phase } => one(amplitude, 1.0, theta + phase),
            Waveform::Harmonics { phase, .. } => self.terms().iter().fold([0.0; 3], |acc, h| {
                let n = h.n as f64;
                let d = one(h.amplitude, n, n * (theta + phase) + h.phase);
                [acc[0] + d[0], acc[1] + d[1], acc[2] + d[2]]
            }),
            Waveform::Taps { amplitude, .. } => one(amplitude, 1.0, theta),
        }
    }

    /// The extremes of |y_b| and its first two derivatives over one cycle (the tap cycle for
    /// taps: the rest between adds none). Closed form for one sine; for harmonics the largest of
    /// a dense sampling (64 points per period of the highest harmonic), refined by a parabola
    /// through the best sample and its neighbours (relative error ≲ 10⁻⁶).
    pub fn peaks(&self) -> Peaks {
        match *self {
            Waveform::Sine { amplitude, .. } | Waveform::Taps { amplitude, .. } => Peaks {
                reach: amplitude,
                velocity: amplitude,
                acceleration: amplitude,
            },
            Waveform::Harmonics { .. } => {
                let top = self.terms().iter().map(|h| h.n).max().unwrap_or(1) as usize;
                let samples = 64 * top.max(1) * 4;
                let h = TAU / samples as f64;
                let mut best = [(0.0f64, 0usize); 3];
                let values: Vec<[f64; 3]> = (0..samples)
                    .map(|i| self.derivatives(i as f64 * h))
                    .collect();
                for (i, d) in values.iter().enumerate() {
                    for k in 0..3 {
                        if d[k].abs() > best[k].0 {
                            best[k] = (d[k].abs(), i);
                        }
                    }
                }
                let refine = |k: usize| {
                    let (_, i) = best[k];
                    let at = |j: isize| {
                        values[(i as isize + j).rem_euclid(samples as isize) as usize][k].abs()
                    };
                    let (l, m, r) = (at(-1), at(0), at(1));
                    let curv = l - 2.0 * m + r;
                    if curv >= 0.0 {
                        return m;
                    }
                    // Vertex of the parabola through the three samples, evaluated exactly.
                    let off = 0.5 * (l - r) / curv;
                    let theta = (i as f64 + off.clamp(-1.0, 1.0)) * h;
                    self.derivatives(theta)[k].abs().max(m)
                };
                Peaks {
                    reach: refine(0),
                    velocity: refine(1),
                    acceleration: refine(2),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(n: u32, amplitude: f64, phase: f64) -> Harmonic {
        Harmonic {
            n,
            amplitude,
            phase,
        }
    }

    #[test]
    fn the_sine_is_the_papers_drive() {
        let w = Waveform::Sine {
            amplitude: 0.01,
            phase: 0.0,
        };
        let omega = TAU * 100.0;
        for theta in [0.0, 0.3, 2.0, 7.5, 1e3] {
            let (s, c) = f64::sin_cos(theta);
            assert_eq!(w.at(theta, omega), (0.01 * s, 0.01 * omega * c));
        }
        assert_eq!(w.rest(), 0.0);
    }

    #[test]
    fn a_phase_shifts_the_sine_and_sets_the_rest_position() {
        let w = Waveform::Sine {
            amplitude: 0.02,
            phase: -std::f64::consts::FRAC_PI_2,
        };
        assert!((w.rest() + 0.02).abs() < 1e-15, "starts at the bottom");
        let (y, v) = w.at(std::f64::consts::FRAC_PI_2, 1.0);
        assert!(y.abs() < 1e-15 && (v - 0.02).abs() < 1e-15);
    }

    #[test]
    fn harmonic_velocity_is_the_derivative_of_the_position() {
        let w = Waveform::harmonics(&[h(1, 0.01, 0.3), h(2, 0.004, 1.1), h(5, 0.001, -2.0)], 0.7)
            .unwrap();
        let omega = 2.0 * TAU * 50.0;
        for theta in [0.0, 0.4, 1.9, 3.3, 6.0] {
            let eps = 1e-5;
            let (yp, _) = w.at(theta + eps, omega);
            let (ym, _) = w.at(theta - eps, omega);
            let (_, v) = w.at(theta, omega);
            let fd = (yp - ym) / (2.0 * eps) * omega;
            assert!((v - fd).abs() < 1e-6 * v.abs().max(1.0), "{v} vs {fd}");
        }
    }

    #[test]
    fn one_harmonic_is_a_sine() {
        let w = Waveform::harmonics(&[h(1, 0.03, 0.0)], 0.25).unwrap();
        let s = Waveform::Sine {
            amplitude: 0.03,
            phase: 0.25,
        };
        for theta in [0.0, 1.0, 4.0] {
            let (a, b) = (w.at(theta, 3.0), s.at(theta, 3.0));
            assert!((a.0 - b.0).abs() < 1e-16 && (a.1 - b.1).abs() < 1e-15);
        }
        let p = w.peaks();
        for x in [p.reach, p.velocity, p.acceleration] {
            assert!((x - 0.03).abs() < 1e-9 * 0.03, "{p:?}");
        }
    }

    #[test]
    fn harmonic_peaks_match_where_the_terms_align() {
        // a = −A₁ sin θ + 9 A₃ sin 3θ (φ₃ = π) reaches (A₁ + 9 A₃) at θ = π/2: the bound is met.
        let (a1, a3) = (0.01, 0.002);
        let pi = std::f64::consts::PI;
        let w = Waveform::harmonics(&[h(1, a1, 0.0), h(3, a3, pi)], 0.0).unwrap();
        let p = w.peaks();
        assert!(
            ((p.acceleration - (a1 + 9.0 * a3)) / (a1 + 9.0 * a3)).abs() < 1e-6,
            "{p:?}"
        );
        // v = A₁ cos θ + 3 A₃ cos 3θ (φ₃ = 0) reaches A₁ + 3 A₃ at θ = 0.
        let w = Waveform::harmonics(&[h(1, a1, 0.0), h(3, a3, 0.0)], 0.0).unwrap();
        let p = w.peaks();
        assert!(
            ((p.velocity - (a1 + 3.0 * a3)) / (a1 + 3.0 * a3)).abs() < 1e-6,
            "{p:?}"
        );
        // y = A₁ sin θ + A₃ sin 3θ, largest at sin θ = ... checked against a brute-force maximum.
        let brute = (0..2_000_000)
            .map(|i| w.at(i as f64 * TAU / 2e6, 1.0).0.abs())
            .fold(0.0, f64::max);
        assert!(
            ((p.reach - brute) / brute).abs() < 1e-7,
            "{} vs {brute}",
            p.reach
        );
    }

    #[test]
    fn taps_rest_between_tap_cycles() {
        let w = Waveform::Taps {
            amplitude: 0.05,
            every: 3,
        };
        let omega = 10.0;
        // Inside the first cycle: the sine.
        let (y, v) = w.at(1.0, omega);
        assert_eq!((y, v), (0.05 * 1f64.sin(), 0.05 * omega * 1f64.cos()));
        // Cycles 1 and 2 at rest, cycle 3 taps again.
        assert_eq!(w.at(TAU + 1.0, omega), (0.0, 0.0));
        assert_eq!(w.at(2.0 * TAU + 3.0, omega), (0.0, 0.0));
        let (y, _) = w.at(3.0 * TAU + 1.0, omega);
        assert!((y - 0.05 * 1f64.sin()).abs() < 1e-15);
        // The plate ends each tap where it rests: continuous in position.
        let (y_end, _) = w.at(TAU - 1e-9, omega);
        assert!(y_end.abs() < 1e-10);
        assert_eq!(w.rest(), 0.0);
    }
}
