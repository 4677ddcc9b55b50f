//! Why a large bed costs more per particle than a small one: the force loop over states whose
//! contact patterns the CPU has seen before, against states it has not (a bench binary).
//!
//! `cargo bench --bench patterns` (environment, all optional: `N=1000` particles, `K=8` states,
//! `ROUNDS=3`, `RELAX=50000` settling steps).
//!
//! The paper's scene (W = N/100) is settled with fixed plates and driven for 2,000 steps. Then
//! `Simulation::forces` is timed three ways, each ≈ 4e6 particle-evaluations, one thread:
//! 1. one state, evaluated again and again;
//! 2. K clones of that state (K times the data, every copy holding the same numbers), in turn;
//! 3. K different states of the same run (1,000 steps apart), in turn.
//!
//! Printed: ns per particle for each, the median of ROUNDS. If (2) costs what (1) does while (3)
//! costs far more, the loss comes from what the data say — the branch outcomes and the order of
//! the reads and writes, which the CPU learns for one state's few thousand pairs and cannot for
//! K × as many — and not from the data's size (the same in (2) and (3)).

use grainbox::engine::step::Simulation;
use grainbox::run::protocol;
use std::time::Instant;

mod common;
use common::{median, number, paper_scene};

/// Median ns per particle of `forces` over `reps` evaluations, the states taken in turn.
fn per_particle(states: &mut [Simulation], reps: usize, rounds: usize) -> f64 {
    let n = states[0].particles().len();
    let mut t: Vec<f64> = (0..rounds)
        .map(|_| {
            let start = Instant::now();
            for r in 0..reps {
                let s = &mut states[r % states.len()];
                let time = s.time();
                s.forces(time);
            }
            start.elapsed().as_secs_f64() * 1e9 / (reps * n) as f64
        })
        .collect();
    median(&mut t)
}

fn main() {
    let n = number("N", 1_000);
    let k = number("K", 8).max(1);
    let rounds = number("ROUNDS", 3).max(1);
    let relax = number("RELAX", 50_000);
    let scene = paper_scene(n);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    pool.install(|| {
        let mut sim = protocol::build(&scene).expect("insertion");
        for _ in 0..relax / 20 {
            sim.advance(20);
        }
        sim.start_drive();
        for _ in 0..100 {
            sim.advance(20);
        }
        let reps = (4_000_000 / n).max(k);
        let mut one = vec![sim.clone()];
        let mut copies: Vec<Simulation> = (0..k).map(|_| sim.clone()).collect();
        let mut different: Vec<Simulation> = (0..k)
            .map(|_| {
                for _ in 0..50 {
                    sim.advance(20);
                }
                sim.clone()
            })
            .collect();
        println!(
            "N = {n}, {} listed pairs, K = {k}, one thread; ns per particle (median of {rounds}):",
            sim.neighbors().nbr().len()
        );
        println!(
            "  one state            {:6.1}",
            per_particle(&mut one, reps, rounds)
        );
        println!(
            "  {k} copies of it      {:6.1}",
            per_particle(&mut copies, reps, rounds)
        );
        println!(
            "  {k} different states  {:6.1}",
            per_particle(&mut different, reps, rounds)
        );
    });
}
