//! Kernel benchmarks: the contact law alone, and a whole time step of a settled bed.
//!
//! `cargo bench --bench kernels` (criterion). Machines here are shared: compare ratios from one
//! run, not absolute numbers across runs.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use grainbox::config::{Origin, Scene};
use grainbox::contact::CundallStrack;
use grainbox::protocol;
use std::hint::black_box;

fn scene(n: usize) -> Scene {
    let w = (n as f64 / 100.0).max(1.0);
    Scene::from_toml(
        include_str!("../configs/lee_A0.01_f100.toml"),
        Origin::Default,
        &[format!("particles.count={n}"), format!("box.width={w}")],
    )
    .expect("bench scene is valid")
}

fn contact_law(c: &mut Criterion) {
    let law = CundallStrack {
        k_n: 1e5,
        k_s: 1e5,
        gamma_n: 200.0,
        mu: 0.2,
        shear_truncation: true,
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

fn full_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("step_settled_bed");
    g.sample_size(10);
    for n in [100usize, 1_000, 10_000] {
        let s = scene(n);
        let mut sim = protocol::build(&s).expect("insertion");
        for _ in 0..100_000 {
            sim.step();
        }
        sim.start_drive();
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| sim.step())
        });
    }
    g.finish();
}

fn rebuild(c: &mut Criterion) {
    let mut g = c.benchmark_group("verlet_rebuild");
    g.sample_size(10);
    for n in [100usize, 1_000, 10_000] {
        let s = scene(n);
        let mut sim = protocol::build(&s).expect("insertion");
        for _ in 0..20_000 {
            sim.step();
        }
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| sim.rebuild())
        });
    }
    g.finish();
}

fn gear(c: &mut Criterion) {
    let mut g = c.benchmark_group("gear5");
    for n in [100usize, 10_000] {
        let mut q = grainbox::integrate::Gear::zeros(n);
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

criterion_group!(benches, contact_law, gear, full_step, rebuild);
criterion_main!(benches);
