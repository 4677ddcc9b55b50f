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
//!
//! Per law (`law_alone`, `pair_loop`): the paper's linear law (`cundall-strack`) against the
//! Hertzian one of configs/lee_hertz.toml (`hertz-mindlin`), both in contacts per second, so a
//! law's cost can be read apart from the loop's. Each law's beds are settled under that law
//! (the same insertion, seed and protocol; the Hertzian constants give about the linear law's
//! overlaps, not the same ones), so each bed is at rest under the law it is measured with.
//! `RAYON_NUM_THREADS=1 cargo bench --bench kernels -- 'law_alone|pair_loop'` runs only these
//! (the linear beds of `settled_bed` are still built: they are the linear law's beds here).
//! These two groups are timed on the thread's CPU clock, not the wall clock (the other groups'),
//! and each case also prints its fastest batch ([`CpuClock`]): on the shared 2-core VM, wall-clock
//! repeats of one case differed by up to 1.6× and the laws' ratio ranged over 0.8–1.7 from run to
//! run. The CPU clock leaves out the time the thread waits for its core, but not the slowdown
//! while the other vCPU is busy (batches of one case cluster about 2× apart, in any share):
//! compare the laws by their fastest batches, and repeat the run.

use criterion::measurement::WallTime;
use criterion::{
    criterion_group, criterion_main, BenchmarkGroup, BenchmarkId, Criterion, Throughput,
};
use grainbox::engine::neighbor::min_image;
use grainbox::engine::step::Simulation;
use grainbox::model::contact::CundallStrack;
use grainbox::model::law::{ContactForce, ContactLaw, LawVisitor};
use grainbox::model::state::Particles;
use grainbox::run::protocol;
use grainbox::scene::config::Scene;
use std::hint::black_box;
use std::sync::OnceLock;

const SIZES: [usize; 4] = [100, 1_000, 10_000, 100_000];

/// The [`SIZES`] this run builds beds for: all, or those up to `KERNELS_MAX_N` (settling and
/// knitting the N = 10⁵ beds takes minutes; a quick comparison at small N needs none of it).
fn sizes() -> impl Iterator<Item = usize> {
    let max = common::number("KERNELS_MAX_N", usize::MAX);
    SIZES.into_iter().filter(move |&n| n <= max)
}

mod common;
use common::{hertz_scene, paper_scene, CpuClock};

/// The laws compared (`law_alone`, `pair_loop`), each with the scene of `n` disks that carries
/// its constants: the paper's linear law (index 0, the beds of `settled_bed`) and the Hertzian
/// law of configs/lee_hertz.toml (index 1).
const LAWS: [fn(usize) -> Scene; 2] = [paper_scene, hertz_scene];

/// [`LAWS`]' index of the paper's linear law.
const LINEAR: usize = 0;

fn settled(scene: &Scene) -> Simulation {
    let mut sim = protocol::build(scene).expect("insertion");
    for _ in 0..100_000 {
        sim.step();
    }
    sim
}

/// A settled bed of `n` disks (one of [`SIZES`]) under law `law` ([`LAWS`]): N = 100 settled
/// directly, larger N tiled from the N = 1,000 bed. Built once per law and size (a bed of 10⁵
/// disks takes ≈ 2,000 steps of 8 ms to knit), handed out as copies.
fn bed(law: usize, n: usize) -> Simulation {
    static BEDS: [[OnceLock<Simulation>; SIZES.len()]; LAWS.len()] =
        [const { [const { OnceLock::new() }; SIZES.len()] }; LAWS.len()];
    let size = SIZES.iter().position(|&s| s == n).expect("a bench size");
    BEDS[law][size].get_or_init(|| build_bed(law, n)).clone()
}

/// [`bed`], built.
fn build_bed(law: usize, n: usize) -> Simulation {
    static SMALL: [OnceLock<Simulation>; LAWS.len()] = [const { OnceLock::new() }; LAWS.len()];
    static BASE: [OnceLock<Simulation>; LAWS.len()] = [const { OnceLock::new() }; LAWS.len()];
    if n == 100 {
        return SMALL[law].get_or_init(|| settled(&LAWS[law](100))).clone();
    }
    let base = BASE[law].get_or_init(|| settled(&LAWS[law](1_000)));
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

/// 1,024 contacts for the law alone, as (overlap δ, R_e, d_n = v_n dt, d_s = (ds/dt) dt, m_e,
/// carried δs): δ log-spread over 10⁻⁵–10⁻³ cm (a settled 20-layer bed's top to its bottom, and
/// impacts), R_e = 0.025–0.075 cm and m_e = 0.8–2.4 mg (the radii 0.05–0.15 cm of the paper's
/// distribution), v_n = ±3 cm/s and slip ±1 cm/s (the bed's shaken grains; dt = 5 µs), the
/// history up to 1.25 μδ either way (for either law the Coulomb limit of δs is ≈ μδ at
/// k_s = k_n), so that ≈ 1 in 4 contacts slides (26 % linear, 27 % Hertzian). The variables are shuffled against each other (one
/// stride each), so neighbouring contacts differ as in a table; both laws are branch-free.
fn law_inputs(dt: f64) -> Vec<[f64; 6]> {
    let u = |k: usize, stride: usize| ((k * stride) % 1024) as f64 / 1023.0;
    (0..1024)
        .map(|k| {
            let overlap = 1e-5 * 100f64.powf(u(k, 1));
            [
                overlap,
                0.025 + 0.05 * u(k, 389),
                (-3.0 + 6.0 * u(k, 97)) * dt,
                (-1.0 + 2.0 * u(k, 613)) * dt,
                8e-4 + 1.6e-3 * u(k, 211),
                0.25 * overlap * (2.0 * u(k, 851) - 1.0),
            ]
        })
        .collect()
}

/// The law alone, monomorphised for it as the engine's loops are after
/// [`ContactLaw::visit`]: [`ContactLaw::force_step`] (the pair loop's entry, `damp` computed once)
/// over [`law_inputs`], each result stored (not summed: a sum would chain the contacts on the
/// adder's latency and time that instead).
struct LawAlone<'a, 'g> {
    group: &'a mut BenchmarkGroup<'g, WallTime>,
    name: &'static str,
    dt: f64,
}

impl LawVisitor for LawAlone<'_, '_> {
    type Output = ();
    fn visit<M: ContactLaw>(self, law: &M, _wall: &M) {
        let law = *law;
        let inputs = law_inputs(self.dt);
        let mut out = vec![
            ContactForce {
                f_n: 0.0,
                f_s: 0.0,
                shear: 0.0,
            };
            inputs.len()
        ];
        let damp = law.damp(self.dt);
        assert!(!law.onset_correction(), "the bench runs the plain variant");
        self.group
            .throughput(Throughput::Elements(inputs.len() as u64));
        let mut clock = CpuClock::new();
        self.group
            .bench_function(BenchmarkId::from_parameter(self.name), |b| {
                b.iter_custom(|iters| {
                    clock.time(iters, || {
                        for (o, &[ov, r_e, d_n, d_s, m_e, shear]) in
                            out.iter_mut().zip(black_box(&inputs))
                        {
                            *o = law.force_step::<false>(ov, r_e, d_n, d_s, m_e, shear, damp);
                        }
                        black_box(&mut out);
                    })
                })
            });
        if let Some(t) = clock.fastest() {
            let per = t / inputs.len() as f64;
            eprintln!(
                "law_alone/{}: fastest batch {:.2} ns per contact, {:.4e} contacts/s",
                self.name,
                per * 1e9,
                1.0 / per
            );
        }
    }
}

/// Each law alone ([`LawAlone`]), in contacts per second: `law_alone/<contact.law>`.
fn law_alone(c: &mut Criterion) {
    let mut g = c.benchmark_group("law_alone");
    for scene in LAWS.map(|s| s(100)) {
        scene.law.visit(
            &scene.law,
            LawAlone {
                group: &mut g,
                name: scene.law.name(),
                dt: scene.run.dt,
            },
        );
    }
    g.finish();
}

/// Disk pairs touching at the current positions (overlap > 0; the plates' contacts are not
/// counted): the contacts the pair loop computes a force for. Every one is in the Verlet table.
fn touching_pairs(sim: &Simulation) -> usize {
    let (nb, p, w) = (sim.neighbors(), sim.particles(), sim.width());
    let (start, nbr) = (nb.start(), nb.nbr());
    let mut touching = 0;
    for i in 0..p.len() {
        for &j in &nbr[start[i] as usize..start[i + 1] as usize] {
            let j = j as usize;
            let dx = min_image(p.x.value(i) - p.x.value(j), w);
            let dy = p.y.value(i) - p.y.value(j);
            let reach = p.radius[i] + p.radius[j];
            touching += usize::from(dx * dx + dy * dy < reach * reach);
        }
    }
    touching
}

/// Disks touching the bottom plate (fixed at y = 0 in a settled bed, as the top one is far away).
fn plate_contacts(sim: &Simulation) -> usize {
    let (y_b, _) = sim.plates().bottom(sim.time());
    let p = sim.particles();
    (0..p.len())
        .filter(|&i| p.y.value(i) - p.radius[i] < y_b)
        .count()
}

/// The law inside the pair loop: one force evaluation [`Simulation::forces`] of each law's settled
/// bed (plates fixed), in contacts per second = touching disk pairs (counted once, before the
/// timing: [`touching_pairs`]) × evaluations per second; `pair_loop/<contact.law>/<N>`. The
/// evaluation also runs the plate loop (≈ N/200 disks on the bottom plate, ≈ 1/400 of the
/// pairs), booked to the pairs. Repeated evaluations at one state re-add the same slip to each
/// stored δs, which the truncation keeps at the Coulomb limit; the cost does not depend on it.
/// On one thread whatever the pool's size (the pair loop's cost per core, and all of it on the
/// CPU clock of the thread that times it), otherwise the engine's defaults: below N = 2,000 the
/// row loop evaluates the law contact by contact, as `law_alone` does; from N = 2,000 (touching
/// pairs first) four contacts at a time in AVX2 lanes (src/engine/lanes.rs), where the Hertzian
/// square root is one vector instruction for four, so the law's share of a contact differs.
fn pair_loop(c: &mut Criterion) {
    let mut g = c.benchmark_group("pair_loop");
    // Many short batches: more of them fall in a quiet moment of the other vCPU (N = 10⁵: ≈ 8 ms
    // an evaluation, ≈ 12 a batch on average).
    g.sample_size(30);
    for n in sizes() {
        for law in 0..LAWS.len() {
            let mut sim = bed(law, n);
            sim.set_parallel_min(usize::MAX);
            let name = sim.law().name();
            let touching = touching_pairs(&sim);
            eprintln!(
                "{name}, N = {n}: {} Verlet pairs, {touching} touching, {} on the bottom plate",
                sim.neighbors().nbr().len(),
                plate_contacts(&sim)
            );
            g.throughput(Throughput::Elements(touching as u64));
            let t = sim.time();
            let mut clock = CpuClock::new();
            g.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                b.iter_custom(|iters| clock.time(iters, || sim.forces(t)))
            });
            if let Some(e) = clock.fastest() {
                eprintln!(
                    "pair_loop/{name}/{n}: fastest batch {:.4e} s per evaluation, {:.2} ns per \
                     contact, {:.4e} contacts/s",
                    e,
                    e / touching as f64 * 1e9,
                    touching as f64 / e
                );
            }
        }
    }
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
    for n in sizes() {
        let mut sim = bed(LINEAR, n);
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

criterion_group!(
    benches,
    contact_law,
    gear,
    bed_kernels,
    law_alone,
    pair_loop
);
criterion_main!(benches);
