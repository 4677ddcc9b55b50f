//! Particle snapshots (`output.snapshot_*`, docs/output.md "Snapshots"): when frames are taken
//! and what one holds. A frame reads the simulation and never changes it; taking frames moves
//! batch boundaries only, which leaves every bit of the run as it is
//! ([`crate::engine::step::Simulation::advance`]).

use crate::engine::step::Simulation;
use crate::scene::config::Scene;

/// One snapshot of every disk, in the particles' original order (`Particles::id`): entry `i` of
/// each vector is disk `i` in every frame, whatever the engine's spatial renumbering did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    /// Steps since the run began (relaxation included), the H5MD `step`.
    pub step: u64,
    /// Time since the drive started, s (the `/series/t` clock; 0 for the relaxed packing).
    pub time: f64,
    /// Bottom plate position, cm (the top plate is `box.height` above it).
    pub bottom: f64,
    /// Drive phase ω(t − t₀) mod 2π, rad.
    pub phase: f64,
    /// Centre x wrapped into [0, W), cm.
    pub x: Vec<f64>,
    /// Centre y, cm (lab frame: y = 0 is the bottom plate at rest).
    pub y: Vec<f64>,
    /// Velocity x, cm/s.
    pub vx: Vec<f64>,
    /// Velocity y, cm/s.
    pub vy: Vec<f64>,
    /// Angular velocity, rad/s (counter-clockwise positive).
    pub omega: Vec<f64>,
}

/// What does not change between frames, in the same order as a [`Frame`]'s vectors.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Disks {
    /// Radius, cm.
    pub radius: Vec<f64>,
    /// Mass, g.
    pub mass: Vec<f64>,
}

/// The order that lists disks by their original number: `order[k]` is the engine's index of
/// disk `k`.
fn original_order(sim: &Simulation) -> Vec<usize> {
    let p = sim.particles();
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by_key(|&i| p.id[i]);
    order
}

impl Disks {
    /// The disks of `sim` in their original order.
    pub fn of(sim: &Simulation) -> Disks {
        let p = sim.particles();
        let order = original_order(sim);
        Disks {
            radius: order.iter().map(|&i| p.radius[i]).collect(),
            mass: order.iter().map(|&i| p.mass[i]).collect(),
        }
    }
}

impl Frame {
    /// The state of `sim` now.
    pub fn take(sim: &Simulation) -> Frame {
        let p = sim.particles();
        let w = sim.width();
        let order = original_order(sim);
        let t = sim.time();
        let t0 = sim.plates().drive_start.unwrap_or(t);
        let mut f = Frame {
            step: sim.steps(),
            time: t - t0,
            bottom: sim.plates().bottom(t).0,
            phase: sim.plates().phase(t),
            ..Frame::default()
        };
        for i in order {
            let (vx, vy) = sim.velocity(i);
            let x = p.x.value(i).rem_euclid(w);
            // rem_euclid of a tiny negative x can round to W itself.
            f.x.push(if x < w { x } else { 0.0 });
            f.y.push(p.y.value(i));
            f.vx.push(vx);
            f.vy.push(vy);
            f.omega.push(sim.spin(i));
        }
        f
    }

    /// Number of disks.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True for a frame without disks.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Mass-weighted centre-of-mass height, cm.
    pub fn center_of_mass_y(&self, disks: &Disks) -> f64 {
        let m: f64 = disks.mass.iter().sum();
        disks
            .mass
            .iter()
            .zip(&self.y)
            .map(|(m, y)| m * y)
            .sum::<f64>()
            / m
    }
}

/// The steps (counted from the run's first step) at which a scene takes frames, ascending and
/// distinct: the relaxed packing when the drive starts, the periodic window
/// ([`crate::scene::config::Snapshots::times`], each rounded to the nearest step), and the last
/// step. Empty without snapshots.
pub fn frame_steps(scene: &Scene) -> Vec<u64> {
    let snaps = &scene.output.snapshots;
    if !snaps.on() {
        return Vec::new();
    }
    let relax = scene.run.relax_steps;
    let steps_per_cycle = 1.0 / (scene.drive.frequency * scene.run.dt);
    let total = (scene.run.warmup_cycles + scene.run.measure_cycles) as f64;
    let end = crate::run::protocol::sample_steps(scene)
        .last()
        .map_or(relax, |k| relax + k);
    let mut steps = vec![relax];
    steps.extend(
        snaps
            .times(total)
            .map(|c| relax + (c * steps_per_cycle).round() as u64)
            .filter(|&s| s <= end),
    );
    steps.push(end);
    steps.sort_unstable();
    steps.dedup();
    steps
}
