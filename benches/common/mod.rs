//! Set-up shared by the bench binaries.

use grainbox::scene::config::{Origin, Scene};
use std::time::Duration;

/// The paper's scene (configs/lee_A0.01_f100.toml) with `n` disks in a box of width W = N/100
/// cm (at least 1): a bed about 20 layers deep for every N.
pub fn paper_scene(n: usize) -> Scene {
    let w = (n as f64 / 100.0).max(1.0);
    Scene::from_toml(
        include_str!("../../configs/lee_A0.01_f100.toml"),
        Origin::Default,
        &[format!("particles.count={n}"), format!("box.width={w}")],
    )
    .expect("bench scene is valid")
}

/// The paper's scene under the Hertz–Mindlin law (configs/lee_hertz.toml: k_n = k_s = 1.6667e7
/// dyn/cm², γ_n = 4.4323e4 1/(cm·s), μ = 0.2, shear truncation on) with `n` disks in a box of
/// width W = N/100 cm (at least 1), as [`paper_scene`].
#[allow(dead_code)] // (not every bench compares the laws)
pub fn hertz_scene(n: usize) -> Scene {
    let w = (n as f64 / 100.0).max(1.0);
    Scene::from_toml(
        include_str!("../../configs/lee_hertz.toml"),
        Origin::Default,
        &[format!("particles.count={n}"), format!("box.width={w}")],
    )
    .expect("bench scene is valid")
}

/// The whole number in environment variable `key`, else `default` (panics on anything else).
#[allow(dead_code)] // (not every bench reads the environment)
pub fn number(key: &str, default: usize) -> usize {
    match std::env::var(key) {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("{key} must be a whole number (got {v:?})")),
        Err(_) => default,
    }
}

/// The median of `v` (sorted in place; the upper one of the middle two for an even count).
#[allow(dead_code)] // (not every bench takes medians itself)
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The CPU time this thread has run, from `CLOCK_THREAD_CPUTIME_ID` (ns resolution): unlike wall
/// time, it does not count the time other processes of a shared machine hold this thread's core.
/// Only what runs on the calling thread is counted (not a rayon pool's other threads).
#[allow(dead_code)] // (not every bench times on the CPU clock)
pub fn thread_cpu_time() -> Duration {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec for the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// Criterion's batches of one case timed on this thread's CPU clock ([`thread_cpu_time`], for
/// `Bencher::iter_custom`), keeping the fastest batch's time per call. On the shared 2-core VM
/// the batches of one case fall in two clusters about 2× apart even on the CPU clock (the
/// vCPU slows while the other one is busy), and criterion's mean and median mix the two in
/// whatever share the neighbours chose; the fastest batch is the uncontended cost.
#[allow(dead_code)] // (not every bench times on the CPU clock)
pub struct CpuClock {
    fastest: f64,
}

impl Default for CpuClock {
    fn default() -> CpuClock {
        CpuClock::new()
    }
}

#[allow(dead_code)] // (not every bench times on the CPU clock)
impl CpuClock {
    /// No batch timed yet.
    pub fn new() -> CpuClock {
        CpuClock {
            fastest: f64::INFINITY,
        }
    }

    /// `iters` calls of `f`, timed.
    pub fn time(&mut self, iters: u64, mut f: impl FnMut()) -> Duration {
        let start = thread_cpu_time();
        for _ in 0..iters {
            f();
        }
        let took = thread_cpu_time() - start;
        self.fastest = self.fastest.min(took.as_secs_f64() / iters as f64);
        took
    }

    /// The fastest batch's CPU time per call, s (`None` before any: a case criterion filtered
    /// out).
    pub fn fastest(&self) -> Option<f64> {
        self.fastest.is_finite().then_some(self.fastest)
    }
}
