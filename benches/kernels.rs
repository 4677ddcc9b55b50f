//! Kernel benchmarks (criterion): the contact law alone, the Gear loops, a Verlet rebuild, the
//! force evaluation and a whole vibrating step, on settled polydisperse beds of the paper's
//! physics at N = 100, 1,000, 10,000 and 100,000 (W = N/100, a ~20-layer bed).
//!
//! `cargo bench --bench kernels` (one thread: `RAYON_NUM_THREADS=1 cargo bench --bench kernels`).
//! Machines here are shared: compare ratios from one run, not absolute numbers across runs.
//!
//! Settling 10⁵ disks from scratch would take minutes, so the N = 1,000 bed is settled once
//! (10⁵ steps with fixed plates, as the protocol does) and tiled side by side: the box is
//! periodic in x, so the copies join seamlessly into a settled bed of any multiple of W.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use grainbox::engine::step::Simulation;
use grainbox::model::contact::CundallStrack;
use grainbox::model::state::Particles;
use grainbox::run::protocol;
use std::hint::black_box;
use std::sync::OnceLock;

const SIZES: [usize; 4] = [100, 1_000, 10_000, 100_000];

mod common;
use common::paper_scene;

fn settled(n: usize) -> Simulation {
    let mut sim = protocol::build(&paper_scene(n)).expect("insertion");
    for _ in 0..100_000 {
        sim.step();
    }
    sim
}

/// A settled bed of `n` disks: N = 100 settled directly, larger N tiled from the N = 1,000 bed.
fn bed(n: usize) -> Simulation {
    static SMALL: OnceLock<Simulation> = OnceLock::new();
    static BASE: OnceLock<Simulation> = OnceLock::new();
    if n == 100 {
        return SMALL.get_or_init(|| settled(100)).clone();
    }
    let base = BASE.get_or_init(|| settled(1_000));
    let copies = n / 1_000;
    let w = base.width();
    let p = base.particles();
    let (mut r, mut x, mut y) = (Vec::new(), Vec::new(), Vec::new());
    for c in 0..copies {
        for i in 0..p.len() {
            r.push(p.radius[i]);
            x.push(p.x.value(i) + c as f64 * w);
            y.push(p.y.value(i));
        }
    }
    let dt = base.dt();
    let mut tiled = Particles::disks(0.1, r, &x, &y, dt);
    for c in 0..copies {
        for i in 0..p.len() {
            let (vx, vy) = base.velocity(i);
            tiled.set_motion(c * p.len() + i, vx, vy, base.spin(i), 0.0, -981.0, dt);
        }
    }
    let mut sim = Simulation::new(
        tiled,
        *base.plates(),
        *base.law(),
        w * copies as f64,
        base.gravity(),
        dt,
        base.neighbors().skin,
    );
    sim.set_sort_every(16);
    // Let the tiles' Gear histories and shear springs settle into each other.
    for _ in 0..2_000 {
        sim.step();
    }
    sim
}

fn contact_law(c: &mut Criterion) {
    let law = CundallStrack {
        k_n: 1e5,
        k_s: 1e5,
        gamma_n: 200.0,
        mu: 0.2,
        shear_truncation: true,
        onset_correction: false,
    };
    let mut g = c.benchmark_group("contact_law");
    g.throughput(Throughput::Elements(1024));
    let inputs: Vec<(f64, f64, f64)> = (0..1024)
        .map(|k| {
            let s = k as f64 / 1024.0;
            (1e-4 * (1.0 + s), -3.0 + 6.0 * s, 2.0 * s - 1.0)
        })
        .collect();
    g.bench_function("force_x1024", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &(ov, vn, slip) in &inputs {
                let f = law.force(black_box(ov), vn, slip, 1.6e-3, 1e-6, 5e-6);
                acc += f.f_n + f.f_s + f.shear;
            }
            acc
        })
    });
    g.finish();
}

fn gear(c: &mut Criterion) {
    let mut g = c.benchmark_group("gear5");
    for n in [100usize, 10_000] {
        let mut q = grainbox::model::integrate::Gear::zeros(n);
        for i in 0..n {
            q.set(i, i as f64, 1.0, -981.0, 5e-6);
        }
        let f: Vec<f64> = (0..n).map(|i| -(i as f64) * 1e-3).collect();
        let inv_m = vec![300.0; n];
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::new("predict_correct", n), &n, |b, _| {
            b.iter(|| {
                q.predict();
                q.correct(black_box(&f), &inv_m, 5e-6);
            })
        });
    }
    g.finish();
}

fn bed_kernels(c: &mut Criterion) {
    let mut g = c.benchmark_group("settled_bed");
    g.sample_size(10);
    for n in SIZES {
        let mut sim = bed(n);
        eprintln!(
            "N = {n}: {} Verlet pairs, {} in contact",
            sim.neighbors().nbr().len(),
            sim.neighbors().contacts().len()
        );
        g.throughput(Throughput::Elements(n as u64));
        let t = sim.time();
        g.bench_with_input(BenchmarkId::new("forces", n), &n, |b, _| {
            b.iter(|| sim.forces(t))
        });
        g.bench_with_input(BenchmarkId::new("rebuild", n), &n, |b, _| {
            b.iter(|| sim.rebuild())
        });
        sim.start_drive();
        g.bench_with_input(BenchmarkId::new("step_vibrating", n), &n, |b, _| {
            b.iter(|| sim.step())
        });
    }
    g.finish();
}

criterion_group!(benches, contact_law, gear, bed_kernels);
criterion_main!(benches);
