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
    /// Where step time goes, when profiling is switched on (`grainbox run --profile`).
    pub profile: Option<Profile>,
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

    /// Advance one time step.
    pub fn step(&mut self) {
        let dt = self.dt;
        let mut clock = self.profile.as_ref().map(|_| Instant::now());
        self.p.x.predict();
        self.p.y.predict();
        self.p.theta.predict();
        self.wrap_x();
        self.lap(&mut clock, 0);
        let t_new = self.time + dt;
        if self
            .nb
            .needs_rebuild(&self.p.x.r[0], &self.p.y.r[0], self.width)
        {
            self.rebuild();
        }
        self.lap(&mut clock, 1);
        self.forces(t_new);
        self.lap(&mut clock, 2);
        let p = &mut self.p;
        p.x.correct(&p.fx, &p.inv_mass, dt);
        p.y.correct(&p.fy, &p.inv_mass, dt);
        p.theta.correct(&p.torque, &p.inv_inertia, dt);
        self.wrap_x();
        self.lap(&mut clock, 3);
        self.time = t_new;
        self.steps += 1;
        self.bottom_impulse += self.bottom_force * dt;
    }

    #[inline]
    fn lap(&mut self, clock: &mut Option<Instant>, section: usize) {
        if let (Some(c), Some(p)) = (clock.as_mut(), self.profile.as_mut()) {
            let now = Instant::now();
            p.seconds[section] += (now - *c).as_secs_f64();
            *c = now;
        }
    }

    /// Forces and torques at the predicted state (time `t`), into `p.fx`, `p.fy`, `p.torque`.
    pub fn forces(&mut self, t: f64) {
        let dt = self.dt;
        let w = self.width;
        let law = self.law;
        let p = &mut self.p;
        let nb = &mut self.nb;
        let n = p.len();
        let inv_dt = 1.0 / dt;
        for i in 0..n {
            p.fx[i] = 0.0;
            p.fy[i] = -p.mass[i] * self.gravity;
            p.torque[i] = 0.0;
        }
        let (x, y, th) = (&p.x.r, &p.y.r, &p.theta.r);
        for i in 0..n {
            let (xi, yi, ai, mi) = (x[0][i], y[0][i], p.radius[i], p.mass[i]);
            let (vxi, vyi, wi) = (x[1][i] * inv_dt, y[1][i] * inv_dt, th[1][i] * inv_dt);
            let (mut fxi, mut fyi, mut ti) = (0.0, 0.0, 0.0);
            for k in nb.start[i] as usize..nb.start[i + 1] as usize {
                let j = nb.nbr[k] as usize;
                let dx = min_image(xi - x[0][j], w);
                let dy = yi - y[0][j];
                let sum = ai + p.radius[j];
                let d2 = dx * dx + dy * dy;
                if d2 >= sum * sum {
                    nb.shear[k] = 0.0; // contact over: forget δs
                    continue;
                }
                let d = d2.sqrt();
                let (nx, ny) = (dx / d, dy / d);
                let (sx, sy) = (ny, -nx); // ŝ: n̂ turned clockwise by π/2
                let (vx, vy) = (vxi - x[1][j] * inv_dt, vyi - y[1][j] * inv_dt);
                let aj = p.radius[j];
                let slip = vx * sx + vy * sy + ai * wi + aj * th[1][j] * inv_dt;
                let mj = p.mass[j];
                let m_e = mi * mj / (mi + mj);
                let c = law.force(sum - d, vx * nx + vy * ny, slip, m_e, nb.shear[k], dt);
                nb.shear[k] = c.shear;
                let (fx, fy) = (c.f_n * nx + c.f_s * sx, c.f_n * ny + c.f_s * sy);
                fxi += fx;
                fyi += fy;
                ti += ai * c.f_s;
                p.fx[j] -= fx;
                p.fy[j] -= fy;
                p.torque[j] += aj * c.f_s;
            }
            p.fx[i] += fxi;
            p.fy[i] += fyi;
            p.torque[i] += ti;
        }

        // Plates: only the candidates found at the last rebuild can touch them.
        let (yb, vb) = self.plates.bottom(t);
        let mut bottom_force = 0.0;
        for &i in &nb.bottom {
            let i = i as usize;
            let f = plate_contact(
                &law,
                1.0,
                y[0][i],
                x[1][i] * inv_dt,
                y[1][i] * inv_dt,
                th[1][i] * inv_dt,
                p.radius[i],
                p.mass[i],
                yb,
                vb,
                nb.bottom_shear[i],
                dt,
            );
            match f {
                Some(f) => {
                    p.fx[i] += f.fx;
                    p.fy[i] += f.fy;
                    p.torque[i] += f.torque;
                    nb.bottom_shear[i] = f.shear;
                    bottom_force += f.fy;
                }
                None => nb.bottom_shear[i] = 0.0,
            }
        }
        self.bottom_force = bottom_force;
        let yt = self.plates.height + yb;
        let mut top_force = 0.0;
        for &i in &nb.top {
            let i = i as usize;
            let f = plate_contact(
                &law,
                -1.0,
                y[0][i],
                x[1][i] * inv_dt,
                y[1][i] * inv_dt,
                th[1][i] * inv_dt,
                p.radius[i],
                p.mass[i],
                yt,
                vb,
                nb.top_shear[i],
                dt,
            );
            match f {
                Some(f) => {
                    p.fx[i] += f.fx;
                    p.fy[i] += f.fy;
                    p.torque[i] += f.torque;
                    nb.top_shear[i] = f.shear;
                    top_force += f.fy;
                }
                None => nb.top_shear[i] = 0.0,
            }
        }
        self.top_force = top_force;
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
