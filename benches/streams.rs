//! What two cores give the Gear kernels alone (a bench binary, not criterion): the predictor and
//! the fused corrector–predictor on x, y and θ of N particles, on one thread and on two
//! persistent threads that each keep their half of the particles and meet at a spin barrier
//! after every pass (no thread pool, no hand-over: the best case for the engine's split).
//!
//! `cargo bench --bench streams` (environment, optional: `NS="10000 30000"` particle counts,
//! `ROUNDS=3` alternating rounds). Printed per N: µs per pass on one and two threads (medians)
//! and the speed-up of each round's pair. BENCHMARKS.md, "Two cores", uses it to tell what the
//! corrector's memory traffic allows from what the threading costs.
//!
//! Then what handing a parallel region to the second thread costs by itself: a region of two
//! near-empty blocks, (a) split by rayon to a helper that waits busily in `rayon::yield_now`
//! (how the engine's step runs, `busy_pool` in src/engine/step.rs), (b) published to a persistent
//! helper that spins on a counter (a team with a spin barrier), (c) both blocks on the calling
//! thread. Printed: µs per region, medians over the rounds (BENCHMARKS.md, "Two cores", the
//! ceiling).

use grainbox::model::integrate::{correct_predict_block, predict_block, Gear};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

#[allow(dead_code)] // (paper_scene serves the other benches)
mod common;
use common::{median, number};

/// µs per pass of `pass` over `threads` halves of three Gears of `n` particles, `reps` passes.
fn timed(n: usize, threads: usize, reps: usize, fused: bool) -> f64 {
    let mut gears: Vec<Gear> = (0..3).map(|_| Gear::zeros(n)).collect();
    for g in gears.iter_mut() {
        for (k, r) in g.r.iter_mut().enumerate() {
            for (i, v) in r.iter_mut().enumerate() {
                *v = (i + k) as f64 * 1e-9; // small values: nothing overflows over the passes
            }
        }
    }
    let (force, inv_mass) = (vec![1e-3; n], vec![1.0; n]);
    let b = n.div_ceil(threads);
    let [gx, gy, gt] = &mut gears[..] else {
        unreachable!()
    };
    let blocks: Vec<_> = gx
        .blocks_mut(b)
        .into_iter()
        .zip(gy.blocks_mut(b))
        .zip(gt.blocks_mut(b))
        .collect();
    let barrier = AtomicUsize::new(0);
    let start = Instant::now();
    std::thread::scope(|s| {
        for (c, ((mut x, mut y), mut t)) in blocks.into_iter().enumerate() {
            let (barrier, force, inv_mass) = (&barrier, &force, &inv_mass);
            s.spawn(move || {
                let r = c * b..c * b + x.0[0].len();
                let (f, m) = (&force[r.clone()], &inv_mass[r]);
                for rep in 0..reps {
                    for (g, moved) in [&mut x, &mut y, &mut t] {
                        let g = g.each_mut().map(|v| &mut **v);
                        if fused {
                            correct_predict_block(g, moved, f, m, 5e-6);
                        } else {
                            predict_block(g, moved);
                        }
                    }
                    barrier.fetch_add(1, Ordering::AcqRel);
                    while barrier.load(Ordering::Acquire) < (rep + 1) * threads {
                        std::hint::spin_loop();
                    }
                }
            });
        }
    });
    start.elapsed().as_secs_f64() * 1e6 / reps as f64
}

/// A block's near-empty work (a few dozen ns), kept from being optimised away.
fn tiny(c: usize, r: usize) -> u64 {
    let mut a = (r * 2 + c) as u64;
    for k in 0..32 {
        a = std::hint::black_box(a.wrapping_mul(6364136223846793005).wrapping_add(k));
    }
    a
}

/// µs per two-block region over `reps` regions: `how` = 0 rayon with a busy helper, 1 a spinning
/// persistent helper, 2 the calling thread alone.
fn hand_over(how: usize, reps: usize) -> f64 {
    use std::sync::atomic::AtomicBool;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a two-thread pool");
    let (stop, epoch, done) = (
        AtomicBool::new(false),
        AtomicUsize::new(0),
        AtomicUsize::new(0),
    );
    let mut sum = 0u64;
    let start = Instant::now();
    pool.install(|| {
        rayon::scope(|s| {
            if how < 2 {
                s.spawn(|_| {
                    let mut seen = 0;
                    while !stop.load(Ordering::Acquire) {
                        let e = epoch.load(Ordering::Acquire);
                        if how == 1 && e != seen {
                            seen = e;
                            std::hint::black_box(tiny(1, e));
                            done.fetch_add(1, Ordering::AcqRel);
                        } else if rayon::yield_now() != Some(rayon::Yield::Executed) {
                            std::hint::spin_loop();
                        }
                    }
                });
            }
            for r in 0..reps {
                sum += match how {
                    0 => {
                        let (a, b) = rayon::join(|| tiny(0, r), || tiny(1, r));
                        a ^ b
                    }
                    1 => {
                        epoch.store(r + 1, Ordering::Release);
                        let a = tiny(0, r);
                        while done.load(Ordering::Acquire) < r + 1 {
                            std::hint::spin_loop();
                        }
                        a
                    }
                    _ => tiny(0, r) ^ tiny(1, r),
                };
            }
            stop.store(true, Ordering::Release);
        })
    });
    std::hint::black_box(sum);
    start.elapsed().as_secs_f64() * 1e6 / reps as f64
}

fn main() {
    let rounds = number("ROUNDS", 3).max(1);
    let ns = std::env::var("NS").unwrap_or_else(|_| "10000 30000".to_string());
    println!("| N | kernel | 1 thread µs/pass (median) | 2 threads µs/pass (median) | speed-up per round |");
    println!("|---|---|---|---|---|");
    for n in ns.split_whitespace() {
        let n: usize = n
            .parse()
            .unwrap_or_else(|_| panic!("NS must hold particle counts (got {n:?})"));
        let reps = (20_000_000 / n).max(10);
        for (fused, name) in [(false, "predictor"), (true, "fused corrector–predictor")] {
            let (mut one, mut two, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
            for _ in 0..rounds {
                let a = timed(n, 1, reps, fused);
                let b = timed(n, 2, reps, fused);
                ratios.push(format!("{:.2}", a / b));
                one.push(a);
                two.push(b);
            }
            println!(
                "| {n} | {name} (x, y, θ) | {:.1} | {:.1} | {} |",
                median(&mut one),
                median(&mut two),
                ratios.join(" / ")
            );
        }
    }
    println!();
    println!("| region of two near-empty blocks | µs per region (median) | per round |");
    println!("|---|---|---|");
    let names = [
        "rayon::join, helper busy in rayon::yield_now (the engine's step)",
        "persistent helper spinning on a counter (spin barrier)",
        "both blocks on the calling thread",
    ];
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); 3];
    for _ in 0..rounds {
        for (how, t) in times.iter_mut().enumerate() {
            t.push(hand_over(how, 200_000));
        }
    }
    for (name, mut t) in names.iter().zip(times) {
        let each: Vec<String> = t.iter().map(|v| format!("{v:.3}")).collect();
        println!("| {name} | {:.3} | {} |", median(&mut t), each.join(" / "));
    }
}
