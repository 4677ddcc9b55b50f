//! The plate rows: the contacts of the bottom and top plates with their candidates, added to
//! the particles' forces in list order.

use super::blocks::Forces;
use super::energy::Ledger;
use super::frame::PairView;
use super::step::Simulation;
use crate::model::law::ContactLaw;
use crate::model::wall::{plate_contact, side_contact};

/// A plate as the force loops see it: `up` = +1 for the bottom plate (n̂ = +ŷ), −1 for the top;
/// its height `y` (cm) and speed `v` (cm/s).
#[derive(Clone, Copy)]
pub(super) struct PlateJob {
    pub(super) up: f64,
    pub(super) y: f64,
    pub(super) v: f64,
}

/// A plate's candidates within one block of particles (the block of the [`Forces`] they go
/// to): their numbers (increasing), the plate's δs of the block's particles (indexed like the
/// forces, from `first`), and where each candidate's F_y goes (0 without contact).
pub(super) struct PlateRows<'a> {
    pub(super) list: &'a [u32],
    pub(super) shear: &'a mut [f64],
    pub(super) fy: &'a mut [f64],
}

/// The plate's contacts with its candidates (the wall law, [`plate_contact`]) added to their
/// forces in list order; returns the largest overlap / radius and the first candidate at it
/// ((0, 0) without contact). The ledger, when given, receives the contacts' dissipation and
/// the plate's work.
#[allow(clippy::too_many_arguments)]
pub(super) fn plate_rows(
    v: &PairView,
    law: &impl ContactLaw,
    mass: &[f64],
    plate: PlateJob,
    friction: bool,
    job: PlateRows,
    f: &mut Forces,
    mut ledger: Option<&mut Ledger>,
) -> (f64, usize) {
    let (dt, inv_dt, up) = (v.dt, v.inv_dt, plate.up);
    let mut worst = (0.0, 0);
    for (&i, fy) in job.list.iter().zip(job.fy.iter_mut()) {
        let i = i as usize;
        let k = i - f.first;
        let (a, m) = (v.rad[i], mass[i]);
        // The normal rate from the velocity (the dashpot), the slip from the increments over the
        // step, as the pairs (docs/physics.md §5.1).
        let (vx, vy) = (v.mx[i] * inv_dt, v.y1[i] * inv_dt);
        let w = if friction { v.mw[i] * inv_dt } else { 0.0 };
        let old = job.shear[k];
        let y = v.y0[i];
        match plate_contact(law, up, y, vx, vy, w, a, m, plate.y, plate.v, old, dt) {
            Some(c) => {
                f.fx[k] += c.fx;
                f.fy[k] += c.fy;
                f.tq[k] += c.torque;
                job.shear[k] = c.shear;
                *fy = c.fy;
                let ratio = (a - up * (y - plate.y)) / a;
                if ratio > worst.0 {
                    worst = (ratio, i);
                }
                if let Some(l) = ledger.as_deref_mut() {
                    let f_s = c.fx * up;
                    // The work at the applied rate, as the pairs' ledger (docs/physics.md §5.1).
                    let w1 = if friction { v.w1[i] * inv_dt } else { 0.0 };
                    let (v_n, slip) = (up * (vy - plate.v), up * v.x1[i] * inv_dt + a * w1);
                    let g = (a - up * (y - plate.y), a);
                    l.add_contact(law, g, m, v_n, slip, f_s, old, c.shear, dt);
                    l.plate_work += c.fy * plate.v * dt;
                }
            }
            None => {
                if let Some(l) = ledger.as_deref_mut() {
                    l.friction += law.shear_energy(0.0, a, old);
                }
                job.shear[k] = 0.0;
            }
        }
    }
    worst
}

/// The plain sum from the first value to the last (the serial loops' order, so that every path
/// that sums the same values gets the same bits).
pub(super) fn sum_in_order(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |t, &x| t + x)
}

impl<L: ContactLaw> Simulation<L> {
    /// One plate's contacts with its candidate list, added to the forces; returns the plate's
    /// total normal force on the particles (dyn, the bottom pressure's numerator). `up` = +1 for
    /// the bottom plate at `plate_y` (cm), −1 for the top; `plate_v` its speed, cm/s.
    /// `law` is the plates' law (the simulation's `wall`), resolved to its concrete type
    /// ([`ContactLaw::visit`]).
    pub(super) fn plate_forces<M: ContactLaw>(
        &mut self,
        law: M,
        up: f64,
        plate_y: f64,
        plate_v: f64,
    ) -> f64 {
        let plate = PlateJob {
            up,
            y: plate_y,
            v: plate_v,
        };
        let (friction, n) = (self.rotates(), self.p.len());
        let p = &mut self.p;
        let (list, shear) = if up > 0.0 {
            (&self.nb.bottom, &mut self.nb.bottom_shear)
        } else {
            (&self.nb.top, &mut self.nb.top_shear)
        };
        let mut fy = std::mem::take(&mut self.plate_fy);
        fy.clear();
        fy.resize(list.len(), 0.0);
        let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &law, self.dt);
        let mut f = Forces {
            fx: &mut p.fx[..n],
            fy: &mut p.fy[..n],
            tq: &mut p.torque[..n],
            first: 0,
        };
        let mut ledger = self.ledger.map(|_| Ledger::default());
        let job = PlateRows {
            list,
            shear: &mut shear[..n],
            fy: &mut fy,
        };
        let worst = plate_rows(
            &v,
            &law,
            &p.mass,
            plate,
            friction,
            job,
            &mut f,
            ledger.as_mut(),
        );
        if worst.0 > self.worst_overlap.0 {
            self.worst_overlap = worst;
        }
        if let (Some(l), Some(total)) = (ledger, self.ledger.as_mut()) {
            total.damping += l.damping;
            total.friction += l.friction;
            total.plate_work += l.plate_work;
        }
        let total = sum_in_order(&fy);
        self.plate_fy = fy;
        total
    }

    /// One sidewall's contacts with its candidates (docs/physics.md §20), added to the forces:
    /// `side` = +1 for the wall at x = `wall_x` = 0, −1 for the one at x = W; `wall_v` its
    /// vertical speed, cm/s. Serial, after the pair and plate loops: only scenes with sidewalls
    /// pay for it. The ledger, when kept, receives the contacts' dissipation and the wall's work.
    pub(super) fn side_forces<M: ContactLaw>(
        &mut self,
        law: M,
        side: f64,
        wall_x: f64,
        wall_v: f64,
    ) {
        let friction = self.rotates();
        let p = &mut self.p;
        let (list, shear) = if side > 0.0 {
            (&self.nb.left, &mut self.nb.left_shear)
        } else {
            (&self.nb.right, &mut self.nb.right_shear)
        };
        let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &law, self.dt);
        let (dt, inv_dt) = (v.dt, v.inv_dt);
        let mut worst = self.worst_overlap;
        for &i in list {
            let i = i as usize;
            let (a, m) = (v.rad[i], p.mass[i]);
            // The normal rate from the velocity, the slip from the step's increments, as the
            // plates (docs/physics.md §5.1).
            let (vx, vy) = (v.x1[i] * inv_dt, v.my[i] * inv_dt);
            let w = if friction { v.mw[i] * inv_dt } else { 0.0 };
            let (old, x) = (shear[i], v.x0[i]);
            match side_contact(&law, side, x, vx, vy, w, a, m, wall_x, wall_v, old, dt) {
                Some(c) => {
                    p.fx[i] += c.fx;
                    p.fy[i] += c.fy;
                    p.torque[i] += c.torque;
                    shear[i] = c.shear;
                    let overlap = a - side * (x - wall_x);
                    if overlap / a > worst.0 {
                        worst = (overlap / a, i);
                    }
                    if let Some(l) = self.ledger.as_mut() {
                        let f_s = -side * c.fy;
                        let w1 = if friction { v.w1[i] * inv_dt } else { 0.0 };
                        let slip = -side * (v.y1[i] * inv_dt - wall_v) + a * w1;
                        let mut part = Ledger::default();
                        part.add_contact(
                            &law,
                            (overlap, a),
                            m,
                            side * vx,
                            slip,
                            f_s,
                            old,
                            c.shear,
                            dt,
                        );
                        l.damping += part.damping;
                        l.friction += part.friction;
                        l.plate_work += c.fy * wall_v * dt;
                    }
                }
                None => {
                    if let Some(l) = self.ledger.as_mut() {
                        l.friction += law.shear_energy(0.0, a, old);
                    }
                    shear[i] = 0.0;
                }
            }
        }
        self.worst_overlap = worst;
    }
}
