//! One thread against all threads, on the same bed in one process (a bench binary, not criterion).
//!
//! `cargo bench --bench threads` (environment, all optional: `NS="2000 10000"` particle counts,
//! `ROUNDS=5` alternating rounds, `RELAX=30000` settling steps, `THREADS=2` the second pool,
//! `WORK=4000000` particle-steps per round and copy — longer rounds average the host's moods).
//!
//! For each N: the paper's scene (configs/lee_A0.01_f100.toml, W = N/100, a ~20-layer bed) is
//! settled with fixed plates and driven for one cycle; the state is then cloned, and the two copies
//! step in turn, C steps each (about WORK particle-steps, in batches of 20 as between two samples
//! of a run: `Simulation::advance`), one on a 1-thread rayon pool and one on
//! a THREADS-thread pool, ROUNDS times: A B A B … so that the shared host's changing speed hits
//! both alike. Printed: the median ns per particle-step of each, the speed-up of every round (A
//! time / B time) with its min / median / max, and whether the two copies ended bit-identical
//! (they must: the parallel step adds the same terms in the same order).

use grainbox::engine::step::Simulation;
use grainbox::run::protocol;
use std::time::Instant;

mod common;
use common::{median, number, paper_scene};

fn settled(n: usize, relax: usize) -> Simulation {
    let mut sim = protocol::build(&paper_scene(n)).expect("insertion");
    for _ in 0..relax {
        sim.step();
    }
    sim.start_drive();
    for _ in 0..2_000 {
        sim.step(); // one drive cycle at f = 100 Hz, dt = 5e-6 s
    }
    sim.set_parallel_min(0); // the pool's size alone decides
    sim
}

fn main() {
    let rounds = number("ROUNDS", 5).max(1);
    let relax = number("RELAX", 30000);
    let threads = number("THREADS", 2).max(2);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let many = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    println!(
        "# 1 thread vs {threads} threads, {rounds} alternating rounds, {relax} settling steps; nproc = {}",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!("| N | steps per round | 1 thread ns/particle-step (median) | {threads} threads ns/particle-step (median) | speed-up min | median | max | bit-identical |");
    println!("|---|---|---|---|---|---|---|---|");
    let ns = std::env::var("NS").unwrap_or_else(|_| "2000 10000".to_string());
    for n in ns.split_whitespace() {
        let n: usize = n
            .parse()
            .unwrap_or_else(|_| panic!("NS must hold particle counts (got {n:?})"));
        let base = settled(n, relax);
        let (mut a, mut b) = (base.clone(), base);
        let steps = (number("WORK", 4_000_000) / n).max(200) / 20 * 20;
        let (mut ta, mut tb, mut ratio) = (vec![], vec![], vec![]);
        for _ in 0..rounds {
            let t = Instant::now();
            one.install(|| (0..steps / 20).for_each(|_| a.advance(20)));
            let t1 = t.elapsed().as_secs_f64();
            let t = Instant::now();
            many.install(|| (0..steps / 20).for_each(|_| b.advance(20)));
            let t2 = t.elapsed().as_secs_f64();
            let per = |t: f64| t / (steps * n) as f64 * 1e9;
            ta.push(per(t1));
            tb.push(per(t2));
            ratio.push(t1 / t2);
        }
        let same = a.particles() == b.particles()
            && a.neighbors() == b.neighbors()
            && a.time() == b.time();
        let (lo, hi) = ratio
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &r| (l.min(r), h.max(r)));
        println!(
            "| {n} | {steps} | {:.1} | {:.1} | {lo:.2} | {:.2} | {hi:.2} | {same} |",
            median(&mut ta),
            median(&mut tb),
            median(&mut ratio)
        );
    }
}
