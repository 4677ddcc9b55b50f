//! Reproducibility of the fast paths: the parallel step and the spatial renumbering.

use grainbox::engine::step::Simulation;
use grainbox::run::protocol;
use grainbox::scene::config::{Origin, Scene};

fn bed(n: usize) -> Simulation {
    bed_with(n, &[])
}

fn bed_with(n: usize, extra: &[&str]) -> Simulation {
    let w = (n / 100).to_string();
    let mut sets: Vec<String> = vec![format!("particles.count={n}"), format!("box.width={w}")];
    sets.extend(extra.iter().map(|s| s.to_string()));
    let scene = Scene::from_toml(
        include_str!("../configs/quick.toml"),
        Origin::Default,
        &sets,
    )
    .expect("valid scene");
    // Inserted and assembled without `build`'s spatial renumbering: the insertion's random
    // order makes hundreds of pairs cross the blocks' boundaries (the crossing pass then runs on
    // the threads too) and gives the renumbering test something to reorder.
    let mut rng = grainbox::model::rng::Rng::new(scene.run.seed);
    let p = protocol::insert(&scene, &mut rng).expect("insertion");
    let mut sim = protocol::assemble(&scene, p);
    sim.set_sort_every(0);
    // The plan's visits (the order of large beds, the only one that runs on several threads),
    // also at these test sizes.
    sim.set_touching_first_from(0);
    sim
}

fn state_bits(sim: &Simulation) -> Vec<u64> {
    let p = &sim.particles();
    [&p.x, &p.y, &p.theta]
        .iter()
        .flat_map(|g| g.r.iter().flatten().map(|v| v.to_bits()))
        .chain(sim.neighbors().shear.iter().map(|v| v.to_bits()))
        .chain(sim.neighbors().bottom_shear.iter().map(|v| v.to_bits()))
        .chain(sim.neighbors().top_shear.iter().map(|v| v.to_bits()))
        .chain(sim.neighbors().left_shear.iter().map(|v| v.to_bits()))
        .chain(sim.neighbors().right_shear.iter().map(|v| v.to_bits()))
        .collect()
}

/// The same between moving sidewalls: a disk in a bottom corner sums its pair, plate and wall
/// forces in one order on one thread and on several.
#[test]
fn parallel_steps_between_sidewalls_are_bit_identical_to_serial() {
    let steps = 25_000;
    let walls = ["box.sidewalls=true", "box.sidewalls_move=true"];
    let run = |threads: usize, parallel_min: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = bed_with(1000, &walls);
            sim.set_parallel_min(parallel_min);
            for _ in 0..steps {
                sim.step();
            }
            sim
        })
    };
    let serial = run(1, usize::MAX);
    let nb = serial.neighbors();
    assert!(
        nb.left_shear
            .iter()
            .chain(&nb.right_shear)
            .any(|&s| s != 0.0),
        "disks lean on the walls"
    );
    for threads in [2, 3] {
        let par = run(threads, 0);
        assert_eq!(state_bits(&serial), state_bits(&par), "{threads} threads");
    }
}

/// Truth: the parallel loop adds the same terms in the same order as the serial one, so the
/// trajectories agree bit for bit, with 1, 2 or 3 threads.
#[test]
fn parallel_pair_loop_is_bit_identical_to_serial() {
    let steps = 25_000; // long enough for the bed to land: pairs in contact, δs in play
    let mut serial = bed(1000);
    serial.set_parallel_min(usize::MAX);
    for _ in 0..steps {
        serial.step();
    }
    for threads in [2, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let par = pool.install(|| {
            let mut sim = bed(1000);
            sim.set_parallel_min(0);
            for _ in 0..steps {
                sim.step();
            }
            sim
        });
        assert!(
            par.neighbors().contacts().len() > 100,
            "the bed should be in contact"
        );
        assert_eq!(state_bits(&serial), state_bits(&par), "{threads} threads");
        assert_eq!(
            serial.bottom_force().to_bits(),
            par.bottom_force().to_bits()
        );
        // (The blocks take their own plate contacts: the deepest one is still the serial one.)
        assert!(par.bottom_force() > 0.0, "the bed should rest on the plate");
        let (a, b) = (serial.worst_overlap(), par.worst_overlap());
        assert_eq!(
            (a.0.to_bits(), a.1),
            (b.0.to_bits(), b.1),
            "{threads} threads"
        );
    }
}

/// Truth: batches of fused steps on several threads (`Simulation::advance`, whose helper threads
/// wait busily between the parallel loops) give the serial bits, also when two runs share one
/// pool as a sweep's points do (the helpers then find the other thread busy and stand down) —
/// and they finish (no thread waits on another for ever).
#[test]
fn parallel_batches_are_bit_identical_alone_and_side_by_side() {
    let batches = 1_250; // 25,000 steps: the bed has landed
    let run = |parallel_min: usize| {
        let mut sim = bed(1000);
        sim.set_parallel_min(parallel_min);
        for _ in 0..batches {
            sim.advance(20);
        }
        sim
    };
    let serial = run(usize::MAX);
    assert!(
        serial.neighbors().contacts().len() > 100,
        "the bed should be in contact"
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let alone = pool.install(|| run(0));
    assert_eq!(
        state_bits(&serial),
        state_bits(&alone),
        "one run, two threads"
    );
    let (a, b) = pool.install(|| rayon::join(|| run(0), || run(0)));
    assert_eq!(
        state_bits(&serial),
        state_bits(&a),
        "two runs at once (first)"
    );
    assert_eq!(
        state_bits(&serial),
        state_bits(&b),
        "two runs at once (second)"
    );
}

/// Truth: renumbering the particles changes no physics — the same disks feel the same forces
/// (up to the round-off of a different summation order) and every contact keeps its δs.
#[test]
fn spatial_renumbering_keeps_forces_and_contacts() {
    let mut sim = bed(1000);
    for _ in 0..20_000 {
        sim.step();
    }
    let t = sim.time();
    let mut sorted = sim.clone();
    sorted.sort_spatially();
    sim.forces(t);
    sorted.forces(t);
    let key = |s: &Simulation, i: usize| {
        (
            s.particles().x.value(i).to_bits(),
            s.particles().y.value(i).to_bits(),
        )
    };
    let table = |s: &Simulation| {
        let mut c: Vec<_> = s
            .neighbors()
            .contacts()
            .iter()
            .map(|c| {
                let (a, b) = (key(s, c.i as usize), key(s, c.j as usize));
                (a.min(b), a.max(b), c.shear)
            })
            .collect();
        c.sort_by_key(|x| (x.0, x.1));
        c
    };
    let forces = |s: &Simulation| {
        let mut f: Vec<_> = (0..s.particles().len())
            .map(|i| {
                (
                    key(s, i),
                    s.particles().fx[i],
                    s.particles().fy[i],
                    s.particles().torque[i],
                )
            })
            .collect();
        f.sort_by_key(|e| e.0);
        f
    };
    let (ca, cb) = (table(&sim), table(&sorted));
    assert!(ca.len() > 100);
    assert_eq!(ca.len(), cb.len(), "contacts lost or gained");
    for (a, b) in ca.iter().zip(&cb) {
        assert_eq!((a.0, a.1), (b.0, b.1), "a different pair");
        assert!(
            (a.2 - b.2).abs() <= 1e-12 * a.2.abs().max(1e-12),
            "δs {} vs {}",
            a.2,
            b.2
        );
    }
    let (fa, fb) = (forces(&sim), forces(&sorted));
    let scale = sim.particles().mass.iter().cloned().fold(0.0, f64::max) * 981.0;
    for (a, b) in fa.iter().zip(&fb) {
        assert_eq!(a.0, b.0, "renumbering moved a particle");
        for (x, y) in [(a.1, b.1), (a.2, b.2), (a.3, b.3)] {
            assert!((x - y).abs() <= 1e-9 * scale, "{x} vs {y}");
        }
    }
    let sim = sorted;
    // Columns of cells left to right: x never steps back by more than a cell (< 0.5 cm).
    let order: Vec<f64> = (0..sim.particles().len())
        .map(|i| sim.particles().x.value(i))
        .collect();
    let back = order.windows(2).filter(|w| w[1] + 0.5 < w[0]).count();
    assert_eq!(back, 0, "particles are not in left-to-right column order");
}
