//! Energy accounting: the mechanical energy of the bed ([`Energy`], [`Simulation::energy`]) and
//! the ledger of the energy exchanged with the outside ([`Ledger`]).

use super::neighbor::min_image;
use super::step::Simulation;
use crate::model::law::ContactLaw;

/// Energy exchanged with the outside since the ledger was switched on, erg.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Ledger {
    /// Work of the plates on the particles, Σ F_y v_plate dt.
    pub plate_work: f64,
    /// Dissipated by the normal dashpots, Σ γ_n m_e v_n² dt.
    pub damping: f64,
    /// Dissipated by friction: work of the shear force on the slip minus the change of the shear
    /// springs' energy (the spring energy removed when truncated, slip under the Coulomb cap, and
    /// the energy a spring still holds when its contact opens and δs is forgotten).
    pub friction: f64,
}

impl Ledger {
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn add_contact(
        &mut self,
        law: &impl ContactLaw,
        (overlap, r_e): (f64, f64),
        m_e: f64,
        v_n: f64,
        slip: f64,
        f_s: f64,
        shear_old: f64,
        shear_new: f64,
        dt: f64,
    ) {
        let (damping, friction) =
            law.dissipation(overlap, r_e, m_e, v_n, slip, f_s, shear_old, shear_new, dt);
        self.damping += damping;
        self.friction += friction;
    }
}

/// Energy budget of the particles, erg.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Energy {
    /// Σ ½ m v².
    pub kinetic: f64,
    /// Σ ½ I ω².
    pub rotational: f64,
    /// Σ m g y.
    pub potential: f64,
    /// The contacts' spring energies ([`ContactLaw::elastic_energy`]; ½ k_n δ² + ½ k_s δs² for
    /// the linear law).
    pub elastic: f64,
}

impl Energy {
    /// Sum of all parts, erg.
    pub fn total(&self) -> f64 {
        self.kinetic + self.rotational + self.potential + self.elastic
    }
}

impl<L: ContactLaw> Simulation<L> {
    /// Total mechanical energy, erg: translational and rotational kinetic, gravitational
    /// (from y = 0) and the elastic energy of the normal springs and of the shear springs.
    pub fn energy(&self) -> Energy {
        let p = &self.p;
        let mut e = Energy::default();
        for i in 0..p.len() {
            let (vx, vy) = self.velocity(i);
            let w = self.spin(i);
            e.kinetic += 0.5 * p.mass[i] * (vx * vx + vy * vy);
            e.rotational += 0.5 * p.inertia(i) * w * w;
            e.potential += p.mass[i] * self.gravity * p.y.value(i);
        }
        let (yb, _) = self.plates.bottom(self.time);
        for i in 0..p.len() {
            for k in self.nb.start[i] as usize..self.nb.start[i + 1] as usize {
                let j = self.nb.nbr[k] as usize;
                let dx = min_image(p.x.value(i) - p.x.value(j), self.width);
                let dy = p.y.value(i) - p.y.value(j);
                let ov = p.radius[i] + p.radius[j] - (dx * dx + dy * dy).sqrt();
                if ov > 0.0 {
                    let r_e = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
                    let (normal, shear) = self.law.elastic_energy(ov, r_e, self.nb.shear[k]);
                    e.elastic += normal;
                    e.elastic += shear;
                }
            }
            for (plate_y, up, s) in [
                (yb, 1.0, self.nb.bottom_shear[i]),
                (yb + self.plates.height, -1.0, self.nb.top_shear[i]),
            ] {
                let ov = p.radius[i] - up * (p.y.value(i) - plate_y);
                if ov > 0.0 {
                    let a = p.radius[i];
                    e.elastic += self.wall.normal_energy(ov, a) + self.wall.shear_energy(ov, a, s);
                }
            }
            if !self.nb.left_shear.is_empty() {
                for (wall_x, side, s) in [
                    (0.0, 1.0, self.nb.left_shear[i]),
                    (self.width, -1.0, self.nb.right_shear[i]),
                ] {
                    let ov = p.radius[i] - side * (p.x.value(i) - wall_x);
                    if ov > 0.0 {
                        let a = p.radius[i];
                        e.elastic +=
                            self.wall.normal_energy(ov, a) + self.wall.shear_energy(ov, a, s);
                    }
                }
            }
        }
        e
    }
}
