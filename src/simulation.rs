//! The time step: predict → neighbours if needed → forces → correct.

use crate::contact::CundallStrack;
use crate::neighbor::{min_image, Domain, Neighbors};
use crate::state::Particles;
use crate::wall::{plate_contact, Plates};
use std::time::Instant;

/// A running simulation: particles, plates, the law, the neighbour tables and the clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// Particle state.
    pub p: Particles,
    /// Plate motion.
    pub plates: Plates,
    /// Contact law.
    pub law: CundallStrack,
    /// Verlet and contact tables.
    pub nb: Neighbors,
    /// Periodic width W, cm.
    pub width: f64,
    /// Gravity g (acting in −y), cm/s².
    pub gravity: f64,
    /// Time step, s.
    pub dt: f64,
    /// Simulation time, s.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Vertical force of the bottom plate on the particles in the last step, dyn.
    pub bottom_force: f64,
    /// Vertical force of the top plate on the particles in the last step, dyn (≤ 0).
    pub top_force: f64,
    /// Σ over steps of `bottom_force · dt` since the start, dyn·s (observers difference it).
    pub bottom_impulse: f64,
    /// Effective mass m_i m_j/(m_i + m_j) of each Verlet pair, in the table's order, g.
    pub pair_me: Vec<f64>,
    /// Where step time goes, when profiling is switched on (`grainbox run --profile`).
    pub profile: Option<Profile>,
    /// Time integrator.
    pub integrator: Integrator,
    /// Energy bookkeeping (plate work, dissipation), when switched on (`Some`), erg.
    pub ledger: Option<Ledger>,
    /// Largest overlap accepted, as a fraction of the smaller radius, before the step is flagged.
    pub max_overlap: f64,
    /// Largest overlap / radius of the last force evaluation, and a particle involved.
    pub worst_overlap: (f64, usize),
    /// Kinetic energy per unit mass (cm²/s²) above which the run counts as blowing up; checked
    /// every 1024 steps.
    pub max_specific_ke: f64,
    /// The first problem found, if any; the simulation keeps stepping, the caller decides.
    pub trouble: Option<Trouble>,
}

/// The time integrators on offer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integrator {
    /// Fifth-order Gear predictor–corrector (the paper's).
    #[default]
    Gear5,
    /// Velocity Verlet with half-step velocities in the force (LAMMPS' scheme), for comparison.
    VelocityVerlet,
}

/// Energy exchanged with the outside since the ledger was switched on, erg.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Ledger {
    /// Work of the plates on the particles, Σ F_y v_plate dt.
    pub plate_work: f64,
    /// Dissipated by the normal dashpots, Σ γ_n m_e v_n² dt.
    pub damping: f64,
    /// Dissipated by friction: work of the shear force on the slip minus the change of the shear
    /// springs' energy (the spring energy removed when truncated, and slip under the Coulomb cap).
    pub friction: f64,
}

impl Ledger {
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn add_contact(
        &mut self,
        law: &CundallStrack,
        m_e: f64,
        v_n: f64,
        slip: f64,
        f_s: f64,
        shear_old: f64,
        shear_new: f64,
        dt: f64,
    ) {
        self.damping += law.gamma_n * m_e * v_n * v_n * dt;
        self.friction +=
            -f_s * slip * dt - 0.5 * law.k_s * (shear_new * shear_new - shear_old * shear_old);
    }
}

/// What went wrong in a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TroubleKind {
    /// A position or velocity became NaN or infinite.
    NotFinite,
    /// Two disks (or a disk and a plate) overlap by more than the accepted fraction of a radius.
    Overlap,
    /// The kinetic energy grew beyond any bound the drive can explain.
    RunawayEnergy,
}

/// The first problem the health check found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trouble {
    /// Step count when it was found.
    pub step: u64,
    /// Simulation time, s.
    pub time: f64,
    /// A particle involved.
    pub particle: usize,
    /// What went wrong.
    pub kind: TroubleKind,
    /// The offending value (coordinate, overlap/radius or kinetic energy per mass).
    pub value: f64,
}

/// Wall-clock seconds spent in each section of the step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    /// predict, neighbours (check and rebuild), forces, correct; s.
    pub seconds: [f64; 4],
}

impl Profile {
    /// Section names, in the order of `seconds`.
    pub const SECTIONS: [&'static str; 4] = ["predict", "neighbours", "forces", "correct"];
}

impl Simulation {
    /// Assemble a simulation; the neighbour tables are built immediately.
    pub fn new(
        p: Particles,
        plates: Plates,
        law: CundallStrack,
        width: f64,
        gravity: f64,
        dt: f64,
        skin: f64,
    ) -> Simulation {
        let n = p.len();
        let mut sim = Simulation {
            p,
            plates,
            law,
            nb: Neighbors::new(n, skin),
            width,
            gravity,
            dt,
            time: 0.0,
            steps: 0,
            bottom_force: 0.0,
            top_force: 0.0,
            bottom_impulse: 0.0,
            profile: None,
            pair_me: Vec::new(),
            integrator: Integrator::Gear5,
            ledger: None,
            max_overlap: 0.5,
            max_specific_ke: f64::INFINITY,
            worst_overlap: (0.0, 0),
            trouble: None,
        };
        sim.wrap_x();
        sim.rebuild();
        sim
    }

    fn domain(&self) -> Domain {
        let (_, hi) = self.plates.bottom_range();
        Domain {
            width: self.width,
            bottom_range: self.plates.bottom_range(),
            top_lowest: self.plates.height - hi,
        }
    }

    /// Force a Verlet rebuild now (contact history is carried over).
    pub fn rebuild(&mut self) {
        let dom = self.domain();
        self.nb
            .build(&self.p.x.r[0], &self.p.y.r[0], &self.p.radius, &dom);
        // The effective mass of each listed pair, once per build instead of a division per
        // contact per step.
        let m = &self.p.mass;
        self.pair_me.clear();
        for i in 0..m.len() {
            for k in self.nb.start[i] as usize..self.nb.start[i + 1] as usize {
                let j = self.nb.nbr[k] as usize;
                self.pair_me.push(m[i] * m[j] / (m[i] + m[j]));
            }
        }
    }

    fn wrap_x(&mut self) {
        let w = self.width;
        for x in self.p.x.r[0].iter_mut() {
            if *x >= w {
                *x -= w;
            } else if *x < 0.0 {
                *x += w;
            }
            if !(0.0..w).contains(x) {
                *x = x.rem_euclid(w);
            }
        }
    }

    /// Start the plate drive at the current time (plate at y_b = 0 moving up).
    pub fn start_drive(&mut self) {
        self.plates.drive_start = Some(self.time);
    }

    /// Advance one time step with the chosen integrator. Afterwards `trouble` is set if the step
    /// produced a non-finite coordinate or an overlap beyond `max_overlap` of a radius.
    pub fn step(&mut self) {
        match self.integrator {
            Integrator::Gear5 => self.step_gear(),
            Integrator::VelocityVerlet => self.step_verlet(),
        }
        self.steps += 1;
        self.bottom_impulse += self.bottom_force * self.dt;
        self.inspect();
    }

    /// True when some contact can exert a torque (μ > 0 and k_s > 0): otherwise the rotation is
    /// not integrated at all (ω stays as it is and θ enters no force).
    pub fn rotates(&self) -> bool {
        self.law.mu > 0.0 && self.law.k_s > 0.0
    }

    fn step_gear(&mut self) {
        let dt = self.dt;
        let rotates = self.rotates();
        let mut clock = self.profile.as_ref().map(|_| Instant::now());
        self.p.x.predict();
        self.p.y.predict();
        if rotates {
            self.p.theta.predict();
        }
        // No wrap here: the predictor moves x by less than the skin, min_image copes with a
        // coordinate just outside [0, W), and the corrector's wrap follows.
        self.lap(&mut clock, 0);
        self.neighbors();
        self.lap(&mut clock, 1);
        let t_new = self.time + dt;
        self.forces(t_new);
        self.lap(&mut clock, 2);
        let p = &mut self.p;
        p.x.correct(&p.fx, &p.inv_mass, dt);
        p.y.correct(&p.fy, &p.inv_mass, dt);
        if rotates {
            p.theta.correct(&p.torque, &p.inv_inertia, dt);
        }
        self.wrap_x();
        self.lap(&mut clock, 3);
        self.time = t_new;
    }

    /// Velocity Verlet in the same storage: r₀ = q, r₁ = q̇ dt, r₂ = q̈ dt²/2. The force sees the
    /// half-step velocity (as in LAMMPS' `fix nve/sphere`).
    fn step_verlet(&mut self) {
        let dt = self.dt;
        let rotates = self.rotates();
        let mut clock = self.profile.as_ref().map(|_| Instant::now());
        let coords: &mut [&mut crate::integrate::Gear] = if rotates {
            &mut [&mut self.p.x, &mut self.p.y, &mut self.p.theta]
        } else {
            &mut [&mut self.p.x, &mut self.p.y]
        };
        for q in coords.iter_mut() {
            let [r0, r1, r2, ..] = &mut q.r;
            for i in 0..r0.len() {
                r1[i] += r2[i];
                r0[i] += r1[i];
            }
        }
        self.wrap_x();
        self.lap(&mut clock, 0);
        self.neighbors();
        self.lap(&mut clock, 1);
        let t_new = self.time + dt;
        self.forces(t_new);
        self.lap(&mut clock, 2);
        let h = 0.5 * dt * dt;
        let p = &mut self.p;
        let kick = |q: &mut crate::integrate::Gear, f: &[f64], inv_m: &[f64]| {
            let [_, r1, r2, ..] = &mut q.r;
            for i in 0..r1.len() {
                r2[i] = f[i] * inv_m[i] * h;
                r1[i] += r2[i];
            }
        };
        kick(&mut p.x, &p.fx, &p.inv_mass);
        kick(&mut p.y, &p.fy, &p.inv_mass);
        if rotates {
            kick(&mut p.theta, &p.torque, &p.inv_inertia);
        }
        self.lap(&mut clock, 3);
        self.time = t_new;
    }

    #[inline]
    fn lap(&mut self, clock: &mut Option<Instant>, section: usize) {
        if let (Some(c), Some(p)) = (clock.as_mut(), self.profile.as_mut()) {
            let now = Instant::now();
            p.seconds[section] += (now - *c).as_secs_f64();
            *c = now;
        }
    }

    fn neighbors(&mut self) {
        if self
            .nb
            .needs_rebuild(&self.p.x.r[0], &self.p.y.r[0], self.width)
        {
            self.rebuild();
        }
    }

    /// The per-step health check: non-finite coordinates, excessive overlap. O(N) additions,
    /// vectorised; the slow search for the culprit runs only once something is wrong.
    fn inspect(&mut self) {
        if self.trouble.is_some() {
            return;
        }
        let sum: f64 = self.p.x.r[0].iter().sum::<f64>()
            + self.p.y.r[0].iter().sum::<f64>()
            + self.p.y.r[1].iter().sum::<f64>();
        if !sum.is_finite() {
            let p = &self.p;
            let i = (0..p.len())
                .find(|&i| {
                    !(p.x.value(i).is_finite()
                        && p.y.value(i).is_finite()
                        && p.y.r[1][i].is_finite())
                })
                .unwrap_or(0);
            self.trouble = Some(Trouble {
                step: self.steps,
                time: self.time,
                particle: i,
                kind: TroubleKind::NotFinite,
                value: p.y.value(i),
            });
        } else if self.steps % 1024 == 0 && self.max_specific_ke.is_finite() {
            let e = self.energy();
            let ke = (e.kinetic + e.rotational) / self.p.total_mass();
            if ke > self.max_specific_ke {
                self.trouble = Some(Trouble {
                    step: self.steps,
                    time: self.time,
                    particle: 0,
                    kind: TroubleKind::RunawayEnergy,
                    value: ke,
                });
            }
        }
        if self.trouble.is_none() && self.worst_overlap.0 > self.max_overlap {
            let (ratio, i) = self.worst_overlap;
            self.trouble = Some(Trouble {
                step: self.steps,
                time: self.time,
                particle: i,
                kind: TroubleKind::Overlap,
                value: ratio,
            });
        }
    }

    /// Forces and torques at the predicted state (time `t`), into `p.fx`, `p.fy`, `p.torque`.
    pub fn forces(&mut self, t: f64) {
        let p = &mut self.p;
        for i in 0..p.len() {
            p.fx[i] = 0.0;
            p.fy[i] = -p.mass[i] * self.gravity;
            p.torque[i] = 0.0;
        }
        self.worst_overlap = (0.0, 0);
        // The law's variants are resolved once here, not per pair: no shear bookkeeping without
        // friction, no energy ledger unless asked for.
        match (self.rotates(), self.ledger.is_some()) {
            (true, false) => self.pair_forces::<true, false>(),
            (false, false) => self.pair_forces::<false, false>(),
            (true, true) => self.pair_forces::<true, true>(),
            (false, true) => self.pair_forces::<false, true>(),
        }
        let (yb, vb) = self.plates.bottom(t);
        self.bottom_force = self.plate_forces(1.0, yb, vb);
        self.top_force = if self.nb.top.is_empty() {
            0.0
        } else {
            self.plate_forces(-1.0, self.plates.height + yb, vb)
        };
    }

    fn pair_forces<const FRICTION: bool, const LEDGER: bool>(&mut self) {
        let dt = self.dt;
        let w = self.width;
        let law = self.law;
        let inv_dt = 1.0 / dt;
        let p = &mut self.p;
        let nb = &mut self.nb;
        let n = p.radius.len();
        // Every per-particle slice cut to exactly n: one bounds check on j covers all of them.
        let (x0, x1) = (&p.x.r[0][..n], &p.x.r[1][..n]);
        let (y0, y1) = (&p.y.r[0][..n], &p.y.r[1][..n]);
        let (w1, rad) = (&p.theta.r[1][..n], &p.radius[..n]);
        let (fx, fy, tq) = (&mut p.fx[..n], &mut p.fy[..n], &mut p.torque[..n]);
        let (mut worst, mut worst_i) = self.worst_overlap;
        let mut ledger = Ledger::default();
        for i in 0..n {
            let (xi, yi, ai) = (x0[i], y0[i], rad[i]);
            let (vxi, vyi) = (x1[i] * inv_dt, y1[i] * inv_dt);
            let wi = if FRICTION { w1[i] * inv_dt } else { 0.0 };
            let (mut fxi, mut fyi, mut ti) = (0.0, 0.0, 0.0);
            let row = nb.start[i] as usize..nb.start[i + 1] as usize;
            let pairs = nb.nbr[row.clone()]
                .iter()
                .zip(&mut nb.shear[row.clone()])
                .zip(&self.pair_me[row]);
            for ((&j, shear), &m_e) in pairs {
                let j = j as usize;
                let dx = min_image(xi - x0[j], w);
                let dy = yi - y0[j];
                let aj = rad[j];
                let sum = ai + aj;
                let d2 = dx * dx + dy * dy;
                if d2 >= sum * sum {
                    if FRICTION {
                        *shear = 0.0; // contact over: forget δs
                    }
                    continue;
                }
                let d = d2.sqrt();
                let inv_d = 1.0 / d;
                let (nx, ny) = (dx * inv_d, dy * inv_d);
                let (vx, vy) = (vxi - x1[j] * inv_dt, vyi - y1[j] * inv_dt);
                let overlap = sum - d;
                let ratio = overlap / ai.min(aj);
                if ratio > worst {
                    (worst, worst_i) = (ratio, i);
                }
                let v_n = vx * nx + vy * ny;
                let (f_x, f_y) = if FRICTION {
                    let (sx, sy) = (ny, -nx); // ŝ: n̂ turned clockwise by π/2
                    let slip = vx * sx + vy * sy + ai * wi + aj * w1[j] * inv_dt;
                    let old = *shear;
                    let c = law.force(overlap, v_n, slip, m_e, old, dt);
                    *shear = c.shear;
                    ti += ai * c.f_s;
                    tq[j] += aj * c.f_s;
                    if LEDGER {
                        ledger.add_contact(&law, m_e, v_n, slip, c.f_s, old, c.shear, dt);
                    }
                    (c.f_n * nx + c.f_s * sx, c.f_n * ny + c.f_s * sy)
                } else {
                    let f_n = law.k_n * overlap - law.gamma_n * m_e * v_n; // eq. (fn)
                    if LEDGER {
                        ledger.add_contact(&law, m_e, v_n, 0.0, 0.0, 0.0, 0.0, dt);
                    }
                    (f_n * nx, f_n * ny)
                };
                fxi += f_x;
                fyi += f_y;
                fx[j] -= f_x;
                fy[j] -= f_y;
            }
            fx[i] += fxi;
            fy[i] += fyi;
            if FRICTION {
                tq[i] += ti;
            }
        }
        self.worst_overlap = (worst, worst_i);
        if let Some(l) = self.ledger.as_mut() {
            l.damping += ledger.damping;
            l.friction += ledger.friction;
        }
    }

    /// One plate (`up` = +1 bottom, −1 top) at height `plate_y` moving at `plate_v`: adds its
    /// forces to its candidates and returns the vertical force it exerts, dyn.
    fn plate_forces(&mut self, up: f64, plate_y: f64, plate_v: f64) -> f64 {
        let dt = self.dt;
        let inv_dt = 1.0 / dt;
        let law = self.law;
        let friction = self.rotates();
        let p = &mut self.p;
        let (list, shear) = if up > 0.0 {
            (&self.nb.bottom, &mut self.nb.bottom_shear)
        } else {
            (&self.nb.top, &mut self.nb.top_shear)
        };
        let mut total = 0.0;
        let mut ledger = Ledger::default();
        for &i in list {
            let i = i as usize;
            let (a, m) = (p.radius[i], p.mass[i]);
            let (vx, vy) = (p.x.r[1][i] * inv_dt, p.y.r[1][i] * inv_dt);
            let w = if friction {
                p.theta.r[1][i] * inv_dt
            } else {
                0.0
            };
            let old = shear[i];
            match plate_contact(
                &law,
                up,
                p.y.r[0][i],
                vx,
                vy,
                w,
                a,
                m,
                plate_y,
                plate_v,
                old,
                dt,
            ) {
                Some(f) => {
                    p.fx[i] += f.fx;
                    p.fy[i] += f.fy;
                    p.torque[i] += f.torque;
                    shear[i] = f.shear;
                    total += f.fy;
                    let ratio = (a - up * (p.y.r[0][i] - plate_y)) / a;
                    if ratio > self.worst_overlap.0 {
                        self.worst_overlap = (ratio, i);
                    }
                    if self.ledger.is_some() {
                        let slip = up * vx + a * w;
                        let f_s = f.fx * up;
                        ledger.add_contact(
                            &law,
                            m,
                            up * (vy - plate_v),
                            slip,
                            f_s,
                            old,
                            f.shear,
                            dt,
                        );
                        ledger.plate_work += f.fy * plate_v * dt;
                    }
                }
                None => shear[i] = 0.0,
            }
        }
        if let Some(l) = self.ledger.as_mut() {
            l.damping += ledger.damping;
            l.friction += ledger.friction;
            l.plate_work += ledger.plate_work;
        }
        total
    }

    /// Velocity of particle `i`, cm/s.
    pub fn velocity(&self, i: usize) -> (f64, f64) {
        (self.p.x.rate(i, self.dt), self.p.y.rate(i, self.dt))
    }

    /// Angular velocity of particle `i`, rad/s.
    pub fn spin(&self, i: usize) -> f64 {
        self.p.theta.rate(i, self.dt)
    }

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
                    e.elastic += 0.5 * self.law.k_n * ov * ov;
                    e.elastic += 0.5 * self.law.k_s * self.nb.shear[k].powi(2);
                }
            }
            for (plate_y, up, s) in [
                (yb, 1.0, self.nb.bottom_shear[i]),
                (yb + self.plates.height, -1.0, self.nb.top_shear[i]),
            ] {
                let ov = p.radius[i] - up * (p.y.value(i) - plate_y);
                if ov > 0.0 {
                    e.elastic += 0.5 * self.law.k_n * ov * ov + 0.5 * self.law.k_s * s * s;
                }
            }
        }
        e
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
    /// Σ ½ k_n δ² + ½ k_s δs² over contacts.
    pub elastic: f64,
}

impl Energy {
    /// Sum of all parts, erg.
    pub fn total(&self) -> f64 {
        self.kinetic + self.rotational + self.potential + self.elastic
    }
}
