//! A small, explicitly specified random number generator (xoshiro256**, seeded by SplitMix64).
//!
//! Written out here rather than taken from a crate so that a seed gives the same particles on every
//! build and crate version, and so that its four words of state can be checkpointed as they are.

/// xoshiro256** (Blackman & Vigna 2018).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rng {
    /// The generator's whole state.
    pub s: [u64; 4],
}

impl Rng {
    /// Seed through SplitMix64, as the generator's authors recommend.
    pub fn new(seed: u64) -> Rng {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
        }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal deviate (Box–Muller, one of the pair; simple and reproducible).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// A Gaussian of `mean` and `std` truncated to [min, max] by redrawing every value outside
    /// (the radius distribution).
    pub fn truncated_normal(&mut self, mean: f64, std: f64, min: f64, max: f64) -> f64 {
        loop {
            let a = mean + std * self.normal();
            if a >= min && a <= max {
                return a;
            }
        }
    }
}

/// Mean mass (g) of the `n` disks of areal density `density` (g/cm²) whose radii (cm) seed `seed`
/// draws first from the truncated Gaussian `(mean, std, min, max)`: the run's own mean disk,
/// known before the run.
pub fn mean_disk_mass(
    seed: u64,
    (mean, std, min, max): (f64, f64, f64, f64),
    n: usize,
    density: f64,
) -> f64 {
    let mut rng = Rng::new(seed);
    let sum: f64 = (0..n)
        .map(|_| {
            let a = rng.truncated_normal(mean, std, min, max);
            a * a
        })
        .sum();
    density * std::f64::consts::PI * sum / n.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_and_normal_moments() {
        let mut r = Rng::new(42);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let z = r.normal();
            s += z;
            s2 += z * z;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        // Standard errors: 1/sqrt(n) = 2.2e-3 for the mean, sqrt(2/n) = 3.2e-3 for the variance.
        assert!(mean.abs() < 1e-2, "{mean}");
        assert!((var - 1.0).abs() < 1.5e-2, "{var}");
        let u: f64 = (0..n).map(|_| r.uniform()).sum::<f64>() / n as f64;
        assert!((u - 0.5).abs() < 3e-3);
    }

    #[test]
    fn same_seed_same_stream() {
        let (mut a, mut b) = (Rng::new(7), Rng::new(7));
        assert!((0..100).all(|_| a.next_u64() == b.next_u64()));
        assert_ne!(Rng::new(7).next_u64(), Rng::new(8).next_u64());
    }
}
