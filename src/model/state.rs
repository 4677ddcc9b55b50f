//! Particle state: radii, masses, inertia and the Gear derivative arrays of x, y and θ.

use crate::model::integrate::Gear;

/// All particles, as a structure of arrays (the force loop reads radius, mass, position and
/// velocity of both partners; separate flat arrays keep each stream contiguous).
#[derive(Debug, Clone, PartialEq)]
pub struct Particles {
    /// Each particle's number as given (0..N in the order of creation), carried through every
    /// renumbering ([`Particles::permute`]), so that a state is written in the order it was read.
    pub id: Vec<u32>,
    /// Radius a_i, cm.
    pub radius: Vec<f64>,
    /// Mass m_i = ρ π a_i², g.
    pub mass: Vec<f64>,
    /// 1/m_i, 1/g.
    pub inv_mass: Vec<f64>,
    /// 1/I_i with I_i = m_i a_i²/2 (disk), 1/(g cm²).
    pub inv_inertia: Vec<f64>,
    /// Horizontal position, cm, and its scaled derivatives. Wrapped into [0, W) at each Verlet
    /// build; between builds x may leave [0, W) by less than the skin (`Simulation::pair_shift`).
    pub x: Gear,
    /// Vertical position, cm, and its scaled derivatives.
    pub y: Gear,
    /// Rotation angle θ (counter-clockwise), rad, and its scaled derivatives.
    pub theta: Gear,
    /// Force, x component, dyn (filled by the force loop).
    pub fx: Vec<f64>,
    /// Force, y component, dyn.
    pub fy: Vec<f64>,
    /// Torque (z, counter-clockwise), dyn·cm.
    pub torque: Vec<f64>,
}

impl Particles {
    /// Disks of areal density `density` (g/cm²) with the given radii and centres, at rest.
    pub fn disks(density: f64, radius: Vec<f64>, x: &[f64], y: &[f64], dt: f64) -> Particles {
        let n = radius.len();
        Particles::disks_of(&vec![density; n], radius, x, y, dt)
    }

    /// Disks with one areal density each (`density[i]`, g/cm²: a mixture of species), the
    /// given radii and centres, at rest.
    pub fn disks_of(density: &[f64], radius: Vec<f64>, x: &[f64], y: &[f64], dt: f64) -> Particles {
        let n = radius.len();
        assert_eq!(x.len(), n);
        assert_eq!(y.len(), n);
        assert_eq!(density.len(), n);
        let mass: Vec<f64> = radius
            .iter()
            .zip(density)
            .map(|(a, rho)| rho * std::f64::consts::PI * a * a)
            .collect();
        let inv_mass = mass.iter().map(|m| 1.0 / m).collect();
        let inv_inertia = mass
            .iter()
            .zip(&radius)
            .map(|(m, a)| 2.0 / (m * a * a))
            .collect();
        let mut p = Particles {
            id: (0..n as u32).collect(),
            radius,
            mass,
            inv_mass,
            inv_inertia,
            x: Gear::zeros(n),
            y: Gear::zeros(n),
            theta: Gear::zeros(n),
            fx: vec![0.0; n],
            fy: vec![0.0; n],
            torque: vec![0.0; n],
        };
        for i in 0..n {
            p.x.set(i, x[i], 0.0, 0.0, dt);
            p.y.set(i, y[i], 0.0, 0.0, dt);
        }
        p
    }

    /// Renumber the particles: new particle k is old particle `order[k]`.
    pub fn permute(&mut self, order: &[u32]) {
        fn apply(v: &mut Vec<f64>, order: &[u32]) {
            let old = std::mem::take(v);
            *v = order.iter().map(|&i| old[i as usize]).collect();
        }
        let old = std::mem::take(&mut self.id);
        self.id = order.iter().map(|&i| old[i as usize]).collect();
        for v in [
            &mut self.radius,
            &mut self.mass,
            &mut self.inv_mass,
            &mut self.inv_inertia,
            &mut self.fx,
            &mut self.fy,
            &mut self.torque,
        ] {
            apply(v, order);
        }
        for g in [&mut self.x, &mut self.y, &mut self.theta] {
            for r in g.r.iter_mut() {
                apply(r, order);
            }
            // A renumbering at a Verlet build falls between the predictor and the forces, which
            // read the step's increments (docs/physics.md §5.1): they move with their particles.
            if g.moved.len() == order.len() {
                apply(&mut g.moved, order);
            }
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// True when every per-particle array (radius, masses, the six orders of x, y and θ, the
    /// forces) holds exactly `n` values.
    pub fn is_consistent(&self, n: usize) -> bool {
        let scalars = [
            &self.radius,
            &self.mass,
            &self.inv_mass,
            &self.inv_inertia,
            &self.fx,
            &self.fy,
            &self.torque,
        ];
        let orders = [&self.x, &self.y, &self.theta];
        self.id.len() == n
            && scalars.iter().all(|v| v.len() == n)
            && orders.iter().all(|g| g.r.iter().all(|r| r.len() == n))
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }

    /// Total mass, g.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Moment of inertia I_i, g cm².
    pub fn inertia(&self, i: usize) -> f64 {
        1.0 / self.inv_inertia[i]
    }

    /// Set particle `i`'s velocity (cm/s) and angular velocity (rad/s); higher derivatives are
    /// cleared, the accelerations set to `ax`, `ay` (cm/s²).
    #[allow(clippy::too_many_arguments)]
    pub fn set_motion(
        &mut self,
        i: usize,
        vx: f64,
        vy: f64,
        omega: f64,
        ax: f64,
        ay: f64,
        dt: f64,
    ) {
        let (x, y, th) = (self.x.value(i), self.y.value(i), self.theta.value(i));
        self.x.set(i, x, vx, ax, dt);
        self.y.set(i, y, vy, ay, dt);
        self.theta.set(i, th, omega, 0.0, dt);
    }
}
