//! A vibrating polydisperse bed built from the model alone, for the engine's own unit tests (the
//! engine knows no scene and no protocol).

use super::step::Simulation;
use crate::model::contact::CundallStrack;
use crate::model::rng::Rng;
use crate::model::state::Particles;
use crate::model::wall::Plates;

/// The paper's law (docs/physics.md §14 A2): k_n = k_s = 10⁵ dyn/cm, γ_n = 200 s⁻¹, μ = 0.2.
pub(super) fn paper_law() -> CundallStrack {
    CundallStrack {
        k_n: 1e5,
        k_s: 1e5,
        gamma_n: 200.0,
        mu: 0.2,
        shear_truncation: true,
        onset_correction: false,
    }
}

/// `n` disks (radii 0.1 ± 0.02 cm, clipped to [0.05, 0.15]; ρ = 0.1 g/cm²) on a jittered lattice
/// of at least 0.31 cm (jitter ±0.004 cm) in a periodic box `width` cm wide, at rest, above fixed plates 10⁴ cm apart, with
/// gravity 981 cm/s² and dt = 5·10⁻⁶ s: nothing overlaps yet.
pub(super) fn lattice_bed(n: usize, width: f64, seed: u64) -> Simulation {
    let mut rng = Rng::new(seed);
    let per_row = (width / 0.31).floor().max(1.0) as usize;
    let (mut a, mut x, mut y) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        let (row, col) = (i / per_row, i % per_row);
        a.push((0.1 + 0.02 * rng.normal()).clamp(0.05, 0.15));
        x.push((col as f64 + 0.5) * width / per_row as f64 + 0.008 * (rng.uniform() - 0.5));
        y.push(0.2 + 0.31 * row as f64 + 0.008 * (rng.uniform() - 0.5));
    }
    let dt = 5e-6;
    let p = Particles::disks(0.1, a, &x, &y, dt);
    let plates = Plates::sine(0.01, std::f64::consts::TAU * 100.0, 1e4);
    Simulation::new(p, plates, paper_law().into(), width, 981.0, dt, 0.04)
}

/// [`lattice_bed`] settled for 0.15 s with the plates at rest (the disks land: a fall of the
/// top row of 200 disks in 4 cm takes ≈ 0.1 s), then driven (A = 0.01 cm, f = 100 Hz) for 500 steps: pairs touching
/// and apart, contacts sticking and sliding.
pub(super) fn vibrating_bed(n: usize, width: f64, seed: u64) -> Simulation {
    let mut sim = lattice_bed(n, width, seed);
    sim.advance(30_000);
    sim.start_drive();
    sim.advance(500);
    sim
}
