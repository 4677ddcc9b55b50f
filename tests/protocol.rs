//! The protocol through the library: insertion, the top plate, zero-length phases.

use grainbox::engine::neighbor::min_image;
use grainbox::run::protocol::{self, Memory, Silent};
use grainbox::scene::config::{Origin, Scene};

fn quick(sets: &[&str]) -> Scene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::from_toml(
        include_str!("../configs/quick.toml"),
        Origin::File("quick.toml".into()),
        &sets,
    )
    .unwrap()
}

/// A large bed leaves `build` numbered in spatial order (insertion places disks at random, and
/// the periodic renumbering would first come at the 16th Verlet build); a small one keeps its
/// insertion order.
#[test]
fn a_large_bed_starts_in_spatial_order() {
    for (n, w, sorted) in [("2000", "20.0", true), ("500", "5.0", false)] {
        let scene = quick(&[&format!("particles.count={n}"), &format!("box.width={w}")]);
        let sim = protocol::build(&scene).unwrap();
        let p = &sim.particles();
        let a_max = p.radius.iter().cloned().fold(0.0, f64::max);
        let order = grainbox::engine::neighbor::spatial_order(
            &p.x.r[0],
            &p.y.r[0],
            sim.width(),
            2.0 * a_max + sim.neighbors().skin,
        );
        let in_order = order.iter().enumerate().all(|(k, &i)| i as usize == k);
        assert_eq!(in_order, sorted, "N = {n}");
    }
}

/// Insertion scales with N/W: 10⁴ disks in W = 100 are placed without overlap above the plate.
#[test]
fn insertion_scales_with_n_over_w_and_never_overlaps() {
    for (n, w) in [("100", "1.0"), ("10000", "100.0")] {
        let scene = quick(&[&format!("particles.count={n}"), &format!("box.width={w}")]);
        let sim = protocol::build(&scene).unwrap();
        let p = &sim.particles();
        let w = scene.geometry.width;
        assert_eq!(p.len(), scene.particles.count);
        // Every listed pair (the Verlet table is checked against brute force in its unit test),
        // then all pairs for the small case.
        for i in 0..p.len() {
            assert!(p.y.value(i) - p.radius[i] > 0.0, "disk {i} below the plate");
            assert!((0.0..w).contains(&p.x.value(i)));
            let a = p.radius[i];
            assert!(a >= scene.particles.radius.min && a <= scene.particles.radius.max);
        }
        for i in 0..p.len() {
            for k in sim.neighbors().start()[i] as usize..sim.neighbors().start()[i + 1] as usize {
                let j = sim.neighbors().nbr()[k] as usize;
                let dx = min_image(p.x.value(i) - p.x.value(j), w);
                let dy = p.y.value(i) - p.y.value(j);
                assert!(
                    (dx * dx + dy * dy).sqrt() >= p.radius[i] + p.radius[j],
                    "disks {i} and {j} overlap at insertion"
                );
            }
        }
        if p.len() <= 100 {
            for i in 0..p.len() {
                for j in i + 1..p.len() {
                    let dx = min_image(p.x.value(i) - p.x.value(j), w);
                    let dy = p.y.value(i) - p.y.value(j);
                    assert!((dx * dx + dy * dy).sqrt() >= p.radius[i] + p.radius[j]);
                }
            }
        }
        // The band height is the same for the same N/W: compare the bed tops.
        let top = (0..p.len()).map(|i| p.y.value(i)).fold(0.0f64, f64::max);
        let band = grainbox::scene::preflight::insertion_band_height(
            scene.particles.count,
            &scene.particles.radius,
            w,
        );
        assert!(
            top <= band + 3.0 * scene.particles.radius.max,
            "{top} vs band {band}"
        );
    }
}

/// The radius distribution is the truncated Gaussian: sample mean and std near the truncated
/// moments (mean 0.1, std slightly below 0.02 after cutting at ±2.5σ).
#[test]
fn radii_follow_the_truncated_gaussian() {
    let scene = quick(&[]);
    let mut rng = grainbox::model::rng::Rng::new(11);
    let r = protocol::draw_radii(&mut rng, &scene.particles.radius, 100_000);
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    let sd = (r.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / r.len() as f64).sqrt();
    assert!((mean - 0.1).abs() < 3e-4, "{mean}");
    // Truncation at ±2.5σ: std = σ·sqrt(1 − 2·2.5·φ(2.5)/(2Φ(2.5)−1)) = 0.019092.
    assert!((sd - 0.019092).abs() < 2e-4, "{sd}");
    assert!(r.iter().all(|&a| (0.05..=0.15).contains(&a)));
}

/// In the paper's box (H = 10⁴) no particle is a top-plate candidate: the top plate costs nothing.
/// In a short box the particles reach it and are pushed back down, never passing through.
#[test]
fn top_plate_is_free_when_far_and_stops_particles_when_near() {
    let mut sim = protocol::build(&quick(&[])).unwrap();
    for _ in 0..2000 {
        sim.step();
    }
    assert!(sim.neighbors().top.is_empty());

    // Strong shaking (Γ ≈ 40) in a 3 cm box with a thin bed of 20 disks.
    let scene = quick(&[
        "particles.count=20",
        "box.height=3.5",
        "drive.amplitude=0.1",
        "drive.frequency=100",
    ]);
    let mut sim = protocol::build(&scene).unwrap();
    sim.start_drive();
    let mut touched = 0;
    for _ in 0..100_000 {
        sim.step();
        if sim.top_force() < 0.0 {
            touched += 1;
        }
        let (yb, _) = sim.plates().bottom(sim.time());
        for i in 0..sim.particles().len() {
            let y = sim.particles().y.value(i);
            assert!(
                y < scene.geometry.height + yb,
                "disk {i} passed through the top plate"
            );
            assert!(y > yb, "disk {i} passed through the bottom plate");
        }
    }
    assert!(touched > 0, "no particle reached the top plate");
}

/// Relaxation and warm-up may be empty; the series then starts right at the drive's start.
#[test]
fn zero_relax_and_warmup_are_allowed() {
    let scene = quick(&[
        "run.relax_steps=0",
        "run.warmup_cycles=0",
        "run.measure_cycles=2",
    ]);
    let sim = protocol::build(&scene).unwrap();
    let mut sink = Memory::default();
    let out = protocol::run(&scene, sim, &mut sink, &mut Silent).unwrap();
    assert_eq!(sink.samples.len(), 200);
    assert_eq!(out.samples.len(), 200);
    assert!((sink.samples[0].t - 1e-4).abs() < 1e-12);
    assert_eq!(out.steps, 4000);
}

/// `output.y_bins = 0` bins nothing and leaves the dynamics alone: the same trajectory (y_exp,
/// p_o bit for bit), no field cells, and τ taken about the whole bed's mean velocity, which by
/// the law of total variance is at least τ about the slab means (within-slab + between-slab
/// fluctuation) in every sample.
#[test]
fn zero_y_bins_means_no_fields_and_one_slab() {
    let common = [
        "run.relax_steps=4000",
        "run.warmup_cycles=0",
        "run.measure_cycles=2",
    ];
    let go = |y_bins: &str| {
        let mut sets = common.to_vec();
        sets.push(y_bins);
        let scene = quick(&sets);
        let sim = protocol::build(&scene).unwrap();
        protocol::run(&scene, sim, &mut Memory::default(), &mut Silent).unwrap()
    };
    let (binned, none) = (go("output.y_bins=40"), go("output.y_bins=0"));
    assert!(none.fields.mass.is_empty() && none.field_values.density.is_empty());
    assert!(none.fields.bins.edges().is_empty());
    assert_eq!(binned.samples.len(), none.samples.len());
    let mut strictly = 0;
    for (b, n) in binned.samples.iter().zip(&none.samples) {
        assert_eq!((b.y_exp, b.p_o), (n.y_exp, n.p_o));
        assert!(n.tau >= b.tau * (1.0 - 1e-12), "{} < {}", n.tau, b.tau);
        strictly += (n.tau > b.tau * 1.001) as usize;
    }
    // The bed moves as a whole and its slabs differ: the between-slab part is not zero.
    assert!(strictly > none.samples.len() / 2, "{strictly}");
}
