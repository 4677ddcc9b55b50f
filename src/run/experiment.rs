//! Few-body experiments: a handful of disks placed by hand between two fixed plates, with no
//! drive, no insertion and no observers, stepped one step at a time and looked at after each.
//! These are the collisions that test a law and an integrator against closed forms
//! (`study::accuracy`, `grainbox check`); the caller decides what to measure. CGS units.

use crate::engine::neighbor::min_image;
use crate::engine::step::Simulation;
use crate::model::integrate::Integrator;
use crate::model::laws::Law;
use crate::model::state::Particles;
use crate::model::wall::Plates;

/// Plate separation of an experiment whose top plate plays no part, cm.
pub const FAR: f64 = 1e4;

/// Verlet skin of the experiments, cm (few disks: the table's cost is nothing).
const SKIN: f64 = 0.02;

/// One disk at t = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Centre x, cm (the box is periodic in x).
    pub x: f64,
    /// Centre y above the bottom plate, cm.
    pub y: f64,
    /// Radius, cm.
    pub radius: f64,
    /// Velocity, cm/s.
    pub v: [f64; 2],
    /// Angular velocity, rad/s.
    pub omega: f64,
    /// Vertical acceleration the integrator's history starts from, cm/s² (−g for a disk in free
    /// fall, 0 to start from the forces' first evaluation).
    pub ay: f64,
}

impl Body {
    /// A disk of radius `radius` (cm) at (x, y) moving at (vx, vy) cm/s, not spinning, its
    /// history starting from zero acceleration.
    pub fn moving(x: f64, y: f64, radius: f64, vx: f64, vy: f64) -> Body {
        Body {
            x,
            y,
            radius,
            v: [vx, vy],
            omega: 0.0,
            ay: 0.0,
        }
    }
}

/// The box and the clock of an experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    /// Areal density of every disk, g/cm².
    pub density: f64,
    /// Periodic width W, cm.
    pub width: f64,
    /// Distance between the fixed plates (bottom at y = 0), cm.
    pub plate_gap: f64,
    /// Gravity (in −y), cm/s².
    pub gravity: f64,
    /// Time step, s.
    pub dt: f64,
    /// Time integrator.
    pub integrator: Integrator,
}

/// A few disks under a contact law, stepped by the engine.
#[derive(Debug, Clone)]
pub struct Experiment {
    sim: Simulation,
}

impl Experiment {
    /// The disks `bodies` in the box of `setup`, under `law`.
    pub fn new(law: impl Into<Law>, bodies: &[Body], setup: Setup) -> Experiment {
        let dt = setup.dt;
        let field = |f: fn(&Body) -> f64| bodies.iter().map(f).collect::<Vec<f64>>();
        let (a, x, y) = (field(|b| b.radius), field(|b| b.x), field(|b| b.y));
        let mut p = Particles::disks(setup.density, a, &x, &y, dt);
        for (i, b) in bodies.iter().enumerate() {
            p.set_motion(i, b.v[0], b.v[1], b.omega, 0.0, b.ay, dt);
        }
        let plates = Plates::sine(0.0, 0.0, setup.plate_gap);
        let mut sim = Simulation::new(p, plates, law.into(), setup.width, setup.gravity, dt, SKIN);
        sim.set_integrator(setup.integrator);
        Experiment { sim }
    }

    /// One time step.
    pub fn step(&mut self) {
        self.sim.step();
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.sim.steps()
    }

    /// True once the engine has flagged trouble (a non-finite value, an overlap beyond half a
    /// radius).
    pub fn failed(&self) -> bool {
        self.sim.trouble().is_some()
    }

    /// Number of disks.
    pub fn len(&self) -> usize {
        self.sim.particles().len()
    }

    /// True without disks.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Centre x of disk `i`, cm (in [0, W) after each Verlet build, possibly just outside
    /// between builds).
    pub fn x(&self, i: usize) -> f64 {
        self.sim.particles().x.value(i)
    }

    /// Centre y of disk `i`, cm.
    pub fn y(&self, i: usize) -> f64 {
        self.sim.particles().y.value(i)
    }

    /// x_i − x_j by the minimum image, cm.
    pub fn dx(&self, i: usize, j: usize) -> f64 {
        min_image(self.x(i) - self.x(j), self.sim.width())
    }

    /// Velocity of disk `i`, cm/s.
    pub fn velocity(&self, i: usize) -> (f64, f64) {
        self.sim.velocity(i)
    }

    /// Angular velocity of disk `i`, rad/s.
    pub fn spin(&self, i: usize) -> f64 {
        self.sim.spin(i)
    }

    /// Total energy (kinetic, rotational, potential, elastic), erg.
    pub fn energy(&self) -> f64 {
        self.sim.energy().total()
    }

    /// Overlaps (cm, > 0 when touching) of every pair i < j in order (minimum image in x), then
    /// of every disk with the bottom plate, into `out`.
    pub fn overlaps(&self, out: &mut Vec<f64>) {
        let p = self.sim.particles();
        let n = p.len();
        out.clear();
        for i in 0..n {
            for j in i + 1..n {
                let dx = self.dx(i, j);
                let dy = p.y.value(i) - p.y.value(j);
                out.push(p.radius[i] + p.radius[j] - (dx * dx + dy * dy).sqrt());
            }
        }
        let (yb, _) = self.sim.plates().bottom(self.sim.time());
        for i in 0..n {
            out.push(p.radius[i] - (p.y.value(i) - yb));
        }
    }
}
