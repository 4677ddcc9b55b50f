//! The time step: predict → neighbours if needed → forces → correct.

use crate::engine::neighbor::{min_image, Domain, Neighbors};
use crate::model::contact::{ContactForce, CundallStrack};
use crate::model::integrate::{correct_block, correct_predict_block, predict_block, Integrator};
use crate::model::state::Particles;
use crate::model::wall::{plate_contact, Plates};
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
    /// From this many particles on, the step runs on all rayon threads (same result). Step from
    /// a thread of the pool (`ThreadPool::install`, as `grainbox run` does): from any other
    /// thread each of a step's parallel loops waits for the pool's threads to wake, and at
    /// N = 10⁴ two threads then gained nothing (BENCHMARKS.md, row "Busy-waiting pool").
    pub parallel_min: usize,
    /// From this many particles the pair loop visits the pairs that touched at the last build
    /// first (the parallel loop's plan) and may run on several threads; below, it runs the rows
    /// in table order on one thread, which is faster while the CPU can learn which listed pairs
    /// touch. The order of summation follows this choice (not the thread count): results are
    /// bit-identical for any number of threads either way, but not between the two orders. Not
    /// kept in checkpoints (a restored run takes the default, as `grainbox run` always does).
    pub touching_first_from: usize,
    /// How the parallel pair loop splits the current Verlet table between tasks.
    plan: Plan,
    /// The parallel loop's forces of the pairs that cross a block boundary: (F_x, F_y, F_s) on
    /// the first partner, in the plan's order.
    ext_buf: Vec<[f64; 3]>,
    /// Each plate candidate's F_y of the last force evaluation, dyn (bottom, top; 0 without
    /// contact): the plates' totals are summed from it in list order.
    plate_fy: Vec<f64>,
    /// Renumber the particles spatially every this many Verlet builds (0 = never). Particle
    /// indices then change during the run: code that follows one particle must leave it at 0.
    pub sort_every: u64,
    /// Effective mass m_i m_j/(m_i + m_j) of each Verlet pair, in the table's order, g.
    pub pair_me: Vec<f64>,
    /// Each Verlet pair's periodic image in x, in the table's order: −W, 0 or +W (cm), added to
    /// x_i − x_j in the pair loop. Set at each build from the build's positions; x is wrapped
    /// into [0, W) only at a build, so between builds every pair keeps its image and the loop
    /// needs no minimum-image test (a particle leaves [0, W) by less than the skin meanwhile;
    /// the test cost ≈ 2.5 % of a step at N = 1,000, BENCHMARKS.md, row "Fixed periodic images
    /// between builds"). Moving a particle by a period by hand between builds (wrapping x
    /// yourself) leaves its pairs' images wrong, and the displacement test does not see it:
    /// call [`Simulation::rebuild`].
    pub pair_shift: Vec<f64>,
    /// Where step time goes, when profiling is switched on (`grainbox run --profile`).
    pub profile: Option<Profile>,
    /// Time integrator.
    pub integrator: Integrator,
    /// Energy bookkeeping (plate work, dissipation), when switched on (`Some`), erg.
    pub ledger: Option<Ledger>,
    /// Largest overlap accepted, as a fraction of the smaller radius, before the step is flagged.
    pub max_overlap: f64,
    /// Largest overlap / smaller radius of the last force evaluation, and — when that exceeds
    /// `max_overlap` — a particle of the contact (for a pair, the smallest first partner at
    /// that ratio), else 0.
    pub worst_overlap: (f64, usize),
    /// Kinetic energy per unit mass (cm²/s²) above which the run counts as blowing up; checked
    /// every 1024 steps.
    pub max_specific_ke: f64,
    /// The first problem found, if any; the simulation keeps stepping, the caller decides.
    pub trouble: Option<Trouble>,
}

/// Default [`Simulation::parallel_min`]: from this many particles a step uses every rayon thread.
/// Measured on the 2-core VM, 1 against 2 threads alternating in one process on the same settled,
/// vibrating bed (BENCHMARKS.md, "Two cores"): N = 1,000 0.97×, 2,000 1.2×, 5,000 1.45×,
/// 10,000 1.4–1.5×.
pub const PARALLEL_MIN: usize = 2_000;

/// Default [`Simulation::touching_first_from`]. Measured on the 2-core VM, whole `grainbox run`
/// measure phases of the row loop against the plan's visits (with the four lanes), one thread
/// (BENCHMARKS.md, row "Touching pairs first"): N = 100 0.81×, 1,000 0.91×, 3,000 1.21×,
/// 10⁴ ≈ 1.3×.
pub const TOUCHING_FIRST_FROM: usize = 2_000;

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
            pair_shift: Vec::new(),
            sort_every: 0,
            parallel_min: PARALLEL_MIN,
            touching_first_from: TOUCHING_FIRST_FROM,
            plan: Plan::default(),
            ext_buf: Vec::new(),
            plate_fy: Vec::new(),
            integrator: Integrator::Gear5,
            ledger: None,
            max_overlap: 0.5,
            max_specific_ke: f64::INFINITY,
            worst_overlap: (0.0, 0),
            trouble: None,
        };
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

    /// Force a Verlet rebuild now (contact history is carried over). Every `sort_every`-th
    /// build first renumbers the particles in spatial order.
    pub fn rebuild(&mut self) {
        // The one place x is wrapped into [0, W): each pair's image is then fixed until the next
        // build (`pair_shift`).
        self.wrap_x();
        let dom = self.domain();
        if self.sort_every > 0 && self.nb.builds % self.sort_every == 0 {
            self.sort_spatially(); // builds the table too
            return;
        }
        let parallel = self.parallel();
        let p = &self.p;
        self.nb
            .rebuild(&p.x.r[0], &p.y.r[0], &p.radius, &dom, parallel);
        self.update_pair_masses();
    }

    /// Renumber the particles by cell so that neighbours are close in memory (the force loop's
    /// gathers then hit the cache), carrying the contact table and plate histories along. A
    /// pair's δs is unchanged when its two particles swap roles: n̂ and ŝ both flip sign, so the
    /// slip rate (V_i − V_j)·ŝ + a_i ω_i + a_j ω_j is the same.
    pub fn sort_spatially(&mut self) {
        let a_max = self.p.radius.iter().cloned().fold(0.0, f64::max);
        let order = crate::engine::neighbor::spatial_order(
            &self.p.x.r[0],
            &self.p.y.r[0],
            self.width,
            2.0 * a_max + self.nb.skin,
        );
        let mut new_of = vec![0u32; order.len()];
        for (k, &i) in order.iter().enumerate() {
            new_of[i as usize] = k as u32;
        }
        let mut history: Vec<crate::engine::neighbor::Contact> = self
            .nb
            .contacts()
            .into_iter()
            .map(|c| {
                let (a, b) = (new_of[c.i as usize], new_of[c.j as usize]);
                crate::engine::neighbor::Contact {
                    i: a.min(b),
                    j: a.max(b),
                    shear: c.shear,
                }
            })
            .collect();
        history.sort_by_key(|c| (c.i, c.j));
        self.p.permute(&order);
        let permute = |v: &Vec<f64>| order.iter().map(|&i| v[i as usize]).collect::<Vec<f64>>();
        self.nb.bottom_shear = permute(&self.nb.bottom_shear);
        self.nb.top_shear = permute(&self.nb.top_shear);
        let dom = self.domain();
        self.nb.build_with(
            &self.p.x.r[0],
            &self.p.y.r[0],
            &self.p.radius,
            &dom,
            &history,
            self.parallel(),
        );
        self.update_pair_masses();
    }

    fn update_pair_masses(&mut self) {
        // The effective mass of each listed pair, once per build instead of a division per
        // contact per step; the rows shared between the threads as in the build.
        let (m, start, nbr) = (&self.p.mass, &self.nb.start, &self.nb.nbr);
        let masses = |rows: std::ops::Range<usize>, out: &mut [f64]| {
            let base = start[rows.start] as usize;
            for i in rows {
                for k in start[i] as usize..start[i + 1] as usize {
                    let j = nbr[k] as usize;
                    out[k - base] = m[i] * m[j] / (m[i] + m[j]);
                }
            }
        };
        self.pair_me.clear();
        self.pair_me.resize(nbr.len(), 0.0);
        let parallel = self.parallel();
        crate::engine::neighbor::each_row_piece(&mut self.pair_me, start, parallel, masses);
        self.update_pair_shifts();
    }

    /// [`Simulation::pair_shift`] from the positions of the last build (`nb.x_ref`), exactly
    /// ±W or 0 (also after a checkpoint is restored, which keeps the table).
    pub(crate) fn update_pair_shifts(&mut self) {
        let (x, start, nbr, w) = (&self.nb.x_ref, &self.nb.start, &self.nb.nbr, self.width);
        let shifts = |rows: std::ops::Range<usize>, out: &mut [f64]| {
            let base = start[rows.start] as usize;
            for i in rows {
                for k in start[i] as usize..start[i + 1] as usize {
                    let dx = x[i] - x[nbr[k] as usize];
                    out[k - base] = if dx > 0.5 * w {
                        -w
                    } else if dx < -0.5 * w {
                        w
                    } else {
                        0.0
                    };
                }
            }
        };
        self.pair_shift.clear();
        self.pair_shift.resize(nbr.len(), 0.0);
        let parallel = self.parallel();
        crate::engine::neighbor::each_row_piece(&mut self.pair_shift, start, parallel, shifts);
    }

    fn wrap_x(&mut self) {
        if wrap_block(&mut self.p.x.r[0], self.width) {
            self.wrap_far();
        }
    }

    /// Wrap the x that moved farther than one period (or are NaN): rare, one by one.
    fn wrap_far(&mut self) {
        let w = self.width;
        for x in self.p.x.r[0].iter_mut() {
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
        let finite = match self.integrator {
            Integrator::Gear5 if self.parallel() => self.step_gear_parallel(),
            Integrator::Gear5 => {
                self.step_gear();
                None
            }
            Integrator::VelocityVerlet => {
                self.step_verlet();
                None
            }
        };
        self.end_step(finite);
    }

    /// What ends every step: the count, the bottom plate's impulse, the health check.
    fn end_step(&mut self, finite: Option<bool>) {
        self.steps += 1;
        self.bottom_impulse += self.bottom_force * self.dt;
        self.inspect(finite);
    }

    /// True when the state after step `s` of a batch of `k` (0-based) must be the corrected one:
    /// the batch's last step, the step before the energy check of every 1,024th, and a step whose
    /// overlap the health check will report.
    fn looked_at(&self, s: u64, k: u64) -> bool {
        s + 1 == k || (self.steps + 1) % 1024 == 0 || self.worst_overlap.0 > self.max_overlap
    }

    /// Advance `k` steps: the same result, bit for bit, as `k` calls of [`Simulation::step`]
    /// (stopping early when `trouble` is set), faster. Within the batch the corrector of each
    /// step and the predictor of the next run as one pass over the Gear orders
    /// ([`crate::model::integrate::correct_predict_block`]), so between those steps the state holds the
    /// next step's prediction; it is corrected again after the last step, before every
    /// 1,024th step's energy check and before an overlap the health check will report. Callers
    /// look at the state only between batches. On several threads the parallel step is fused
    /// the same way; velocity Verlet and profiling (`--profile`) take plain steps.
    pub fn advance(&mut self, k: u64) {
        let fused = self.integrator == Integrator::Gear5 && self.profile.is_none();
        if fused && self.parallel() {
            self.advance_parallel(k);
            return;
        }
        if !fused {
            for _ in 0..k {
                self.step();
                if self.trouble.is_some() {
                    return;
                }
            }
            return;
        }
        let (dt, rotates) = (self.dt, self.rotates());
        let mut predicted = false;
        for s in 0..k {
            if !predicted {
                self.p.x.predict();
                self.p.y.predict();
                if rotates {
                    self.p.theta.predict();
                }
            }
            self.neighbors();
            let t_new = self.time + dt;
            self.forces(t_new);
            let look = self.looked_at(s, k);
            let p = &mut self.p;
            if look {
                p.x.correct(&p.fx, &p.inv_mass, dt);
                p.y.correct(&p.fy, &p.inv_mass, dt);
                if rotates {
                    p.theta.correct(&p.torque, &p.inv_inertia, dt);
                }
            } else {
                p.x.correct_predict(&p.fx, &p.inv_mass, dt);
                p.y.correct_predict(&p.fy, &p.inv_mass, dt);
                if rotates {
                    p.theta.correct_predict(&p.torque, &p.inv_inertia, dt);
                }
            }
            predicted = !look;
            self.time = t_new;
            self.end_step(None);
            if self.trouble.is_some() {
                return;
            }
        }
    }

    /// [`Simulation::advance`] with the parallel step (the same bits as its plain steps, and so
    /// as the serial ones).
    fn advance_parallel(&mut self, k: u64) {
        busy_pool(|| self.advance_parallel_steps(k));
    }

    fn advance_parallel_steps(&mut self, k: u64) {
        let dt = self.dt;
        let mut shift2 = None;
        for s in 0..k {
            let d2 = match shift2.take() {
                Some(d2) => d2,
                None => self.predict_parallel(),
            };
            let p = &self.p;
            if self.nb.rebuild_due(d2, &p.x.r[0], &p.y.r[0], self.width) {
                self.rebuild();
            }
            let t_new = self.time + dt;
            self.forces(t_new);
            let look = self.looked_at(s, k);
            let (d2, finite) = self.correct_parallel(!look);
            if !look {
                shift2 = Some(d2);
            }
            self.time = t_new;
            self.end_step(Some(finite));
            if self.trouble.is_some() {
                return;
            }
        }
    }

    /// True when this step runs on several threads: enough particles and more than one thread.
    fn parallel(&self) -> bool {
        self.p.len() >= self.parallel_min && rayon::current_num_threads() > 1
    }

    /// [`Simulation::step_gear`] on all threads: the elementwise loops (predictor with the
    /// displacement test, corrector with the finiteness test) in one block of
    /// particles per thread, the pair loop split as in `pair_forces`. Every
    /// particle sees the same operations as in the serial step: the same bits for any number of
    /// threads. Returns whether every coordinate is finite.
    fn step_gear_parallel(&mut self) -> Option<bool> {
        let mut clock = self.profile.as_ref().map(|_| Instant::now());
        let shift2 = self.predict_parallel();
        self.lap(&mut clock, 0);
        let p = &self.p;
        if self
            .nb
            .rebuild_due(shift2, &p.x.r[0], &p.y.r[0], self.width)
        {
            self.rebuild();
        }
        self.lap(&mut clock, 1);
        let t_new = self.time + self.dt;
        self.forces(t_new);
        self.lap(&mut clock, 2);
        let (_, finite) = self.correct_parallel(false);
        self.lap(&mut clock, 3);
        self.time = t_new;
        Some(finite)
    }

    /// The predictor on all threads, one block of particles per thread; returns the largest
    /// squared displacement since the last Verlet build, cm² ([`Neighbors::rebuild_due`]).
    fn predict_parallel(&mut self) -> f64 {
        use rayon::prelude::*;
        let rotates = self.rotates();
        let b = par_block(self.p.len());
        let (width, nb) = (self.width, &self.nb);
        let p = &mut self.p;
        coordinate_blocks(&mut p.x, &mut p.y, &mut p.theta, b, rotates)
            .into_par_iter()
            .enumerate()
            .map(|(c, (mut x, mut y, t))| {
                predict_block(x.each_mut().map(|v| &mut **v));
                predict_block(y.each_mut().map(|v| &mut **v));
                if let Some(t) = t {
                    predict_block(t);
                }
                nb.block_shift2(c * b, x[0], y[0], width)
            })
            .reduce(|| 0.0, |a, b| if b > a { b } else { a })
    }

    /// The corrector on all threads, one block of particles per thread;
    /// with `then_predict` fused with the next step's predictor ([`Simulation::advance`]).
    /// Returns the largest squared displacement since the last build after that predictor (cm²;
    /// 0 without it) and whether x, y and ẏ are all finite.
    fn correct_parallel(&mut self, then_predict: bool) -> (f64, bool) {
        use rayon::prelude::*;
        let (dt, rotates) = (self.dt, self.rotates());
        let b = par_block(self.p.len());
        let (width, nb) = (self.width, &self.nb);
        let p = &mut self.p;
        let (fx, fy, tq) = (&p.fx, &p.fy, &p.torque);
        let (inv_m, inv_i) = (&p.inv_mass, &p.inv_inertia);
        let (shift2, finite) = coordinate_blocks(&mut p.x, &mut p.y, &mut p.theta, b, rotates)
            .into_par_iter()
            .enumerate()
            .map(|(c, (mut x, mut y, t))| {
                let r = c * b..c * b + x[0].len();
                let (im, ii) = (&inv_m[r.clone()], &inv_i[r.clone()]);
                let xs = x.each_mut().map(|v| &mut **v);
                let ys = y.each_mut().map(|v| &mut **v);
                let shift2 = if then_predict {
                    correct_predict_block(xs, &fx[r.clone()], im, dt);
                    correct_predict_block(ys, &fy[r.clone()], im, dt);
                    if let Some(t) = t {
                        correct_predict_block(t, &tq[r], ii, dt);
                    }
                    nb.block_shift2(c * b, x[0], y[0], width)
                } else {
                    correct_block(xs, &fx[r.clone()], im, dt);
                    correct_block(ys, &fy[r.clone()], im, dt);
                    if let Some(t) = t {
                        correct_block(t, &tq[r], ii, dt);
                    }
                    0.0
                };
                let finite = all_finite(x[0]) & all_finite(y[0]) & all_finite(y[1]);
                (shift2, finite)
            })
            .reduce(
                || (0.0, true),
                |a, b| (if b.0 > a.0 { b.0 } else { a.0 }, a.1 & b.1),
            );
        (shift2, finite)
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
        // No wrap here: x is wrapped at the Verlet builds only (see `pair_shift`).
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
        self.lap(&mut clock, 3);
        self.time = t_new;
    }

    /// Velocity Verlet in the same storage: r₀ = q, r₁ = q̇ dt, r₂ = q̈ dt²/2. The force sees the
    /// half-step velocity (as in LAMMPS' `fix nve/sphere`).
    fn step_verlet(&mut self) {
        let dt = self.dt;
        let rotates = self.rotates();
        let mut clock = self.profile.as_ref().map(|_| Instant::now());
        let coords: &mut [&mut crate::model::integrate::Gear] = if rotates {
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
        self.lap(&mut clock, 0);
        self.neighbors();
        self.lap(&mut clock, 1);
        let t_new = self.time + dt;
        self.forces(t_new);
        self.lap(&mut clock, 2);
        let h = 0.5 * dt * dt;
        let p = &mut self.p;
        let kick = |q: &mut crate::model::integrate::Gear, f: &[f64], inv_m: &[f64]| {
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
    /// `finite`: whether x, y and ẏ are all finite, when the step already found out.
    fn inspect(&mut self, finite: Option<bool>) {
        if self.trouble.is_some() {
            return;
        }
        let finite = finite.unwrap_or_else(|| {
            let p = &self.p;
            all_finite(&p.x.r[0]) & all_finite(&p.y.r[0]) & all_finite(&p.y.r[1])
        });
        if !finite {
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
        self.worst_overlap = (0.0, 0);
        // The law's variants are resolved once here, not per pair: no shear bookkeeping without
        // friction, no energy ledger unless asked for.
        // (Testing the onset switch per contact, with the truncation flag, cost ≈ 9 % of a step
        // at N = 1,000.)
        let (yb, vb) = self.plates.bottom(t);
        let plates = [
            PlateJob {
                up: 1.0,
                y: yb,
                v: vb,
            },
            PlateJob {
                up: -1.0,
                y: self.plates.height + yb,
                v: vb,
            },
        ];
        let with_plates = match (
            self.rotates(),
            self.ledger.is_some(),
            self.law.onset_correction,
        ) {
            (true, false, false) => self.pair_forces::<true, false, false>(plates),
            (false, false, false) => self.pair_forces::<false, false, false>(plates),
            (true, true, false) => self.pair_forces::<true, true, false>(plates),
            (false, true, false) => self.pair_forces::<false, true, false>(plates),
            (true, false, true) => self.pair_forces::<true, false, true>(plates),
            (false, false, true) => self.pair_forces::<false, false, true>(plates),
            (true, true, true) => self.pair_forces::<true, true, true>(plates),
            (false, true, true) => self.pair_forces::<false, true, true>(plates),
        };
        if let Some([bottom, top]) = with_plates {
            (self.bottom_force, self.top_force) = (bottom, top);
            return;
        }
        self.bottom_force = self.plate_forces(1.0, yb, vb);
        self.top_force = if self.nb.top.is_empty() {
            0.0
        } else {
            self.plate_forces(-1.0, self.plates.height + yb, vb)
        };
    }

    /// Gravity and the pair forces, into `p.fx`, `p.fy`, `p.torque` (overwritten). Below
    /// [`Simulation::touching_first_from`] particles the rows run in table order on this thread
    /// ([`row_pairs`]). From there on the pairs are visited in the [`Plan`]'s order — those
    /// touching at the build first, then the others — and the rows cut into one block per
    /// thread (one block when serial); a block's task owns its particles' forces and its rows'
    /// pairs. A pair whose second partner lies in a later block ("crossing") is evaluated first
    /// (pass 1, into `ext_buf`); pass 2 then, per block, starts its particles from gravity,
    /// receives the touching crossing forces of earlier blocks, visits its touching pairs,
    /// receives the other crossing forces, visits its other pairs, taking its own crossing pairs
    /// from the buffer. Every particle thus gets the same terms in the same order as in one
    /// serial sweep over the plan: bit-identical for any number of threads. With several blocks
    /// each block then adds its particles' contacts with the `plates` (as the serial
    /// [`Simulation::plate_forces`] would after the loop, in the same order) and the plates'
    /// total forces (bottom, top; dyn) are returned; otherwise `None`, the plates left to the
    /// caller.
    fn pair_forces<const FRICTION: bool, const LEDGER: bool, const ONSET: bool>(
        &mut self,
        plates: [PlateJob; 2],
    ) -> Option<[f64; 2]> {
        use rayon::prelude::*;
        let n = self.p.radius.len();
        // (The ledger's sums would depend on the split: with it the loop stays serial.)
        let blocks = if !LEDGER && self.parallel() {
            rayon::current_num_threads().min(n.div_ceil(64)).max(1)
        } else {
            1
        };
        let nb = &mut self.nb;
        // Once per build (O(N) at every step cost ≈ 3 % of a two-thread step at N = 10⁴); the
        // particle count is compared every time, since `p` is public. The plan is made from the
        // table just verified (`verified` is reset whenever the table changes), which is what
        // lets the loops below index by it unchecked.
        let fresh = nb.verified.0 != Some(n);
        if fresh {
            checked_table(&nb.start, &nb.nbr, n);
            nb.verified.0 = Some(n);
        }
        if n < self.touching_first_from {
            let m = nb.nbr.len();
            let p = &mut self.p;
            let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &self.law, self.dt);
            let f = Forces {
                fx: &mut p.fx[..n],
                fy: &mut p.fy[..n],
                tq: &mut p.torque[..n],
                first: 0,
            };
            let rows = Rows {
                start: &nb.start[..n + 1],
                nbr: &nb.nbr[..m],
                pair_me: &self.pair_me[..m],
                pair_shift: &self.pair_shift[..m],
                shear: &mut nb.shear[..m],
                mass: &p.mass[..n],
                g: self.gravity,
            };
            let (worst, l) = row_pairs::<FRICTION, LEDGER, ONSET>(&v, &self.law, rows, f);
            self.found_overlap(worst);
            if let Some(total) = self.ledger.as_mut() {
                total.damping += l.damping;
                total.friction += l.friction;
            }
            return None;
        }
        if fresh
            || self.plan.builds != nb.builds
            || self.plan.len() != blocks
            || self.plan.rows[blocks] != n
        {
            let at_build = Touching {
                x: &nb.x_ref,
                y: &nb.y_ref,
                rad: &self.p.radius,
                width: self.width,
            };
            self.plan = Plan::new(&nb.start, &nb.nbr, &at_build, n, blocks, nb.builds);
        }
        let plan = &self.plan;
        let m = nb.nbr.len();
        self.ext_buf.resize(plan.ext_k.len(), [0.0; 3]);
        let p = &mut self.p;
        let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &self.law, self.dt);
        let t = Tables {
            start: &nb.start[..n + 1],
            nbr: &nb.nbr[..m],
            pair_me: &self.pair_me[..m],
            pair_shift: &self.pair_shift[..m],
            plan,
        };
        let (law, g) = (self.law, self.gravity);
        let pair_lens = || {
            plan.rows
                .windows(2)
                .map(|r| (t.start[r[1]] - t.start[r[0]]) as usize)
        };
        let row_lens = || plan.rows.windows(2).map(|r| r[1] - r[0]);
        if blocks == 1 {
            // One block, no crossing pairs (no splitting, no allocation per step).
            let f = Forces {
                fx: &mut p.fx[..n],
                fy: &mut p.fy[..n],
                tq: &mut p.torque[..n],
                first: 0,
            };
            let block = BlockJob {
                c: 0,
                shear: &mut nb.shear[..m],
                ext: &[],
                f,
                mass: &p.mass[..n],
                g,
            };
            let (worst, l) = block_pairs::<FRICTION, LEDGER, ONSET, false>(&v, &law, &t, block);
            self.found_overlap(worst);
            if let Some(total) = self.ledger.as_mut() {
                total.damping += l.damping;
                total.friction += l.friction;
            }
            return None;
        }
        // Several blocks (never with the ledger, see above).
        let mut shear = split_by(&mut nb.shear[..m], pair_lens());
        let mut found: Vec<f64> = Vec::with_capacity(2 * blocks);
        if !plan.ext_k.is_empty() {
            let ext = split_by(
                &mut self.ext_buf,
                plan.ext_start.windows(2).map(|e| e[1] - e[0]),
            );
            let cross = |(c, (shear, ext)): (usize, (&mut &mut [f64], &mut [[f64; 3]]))| {
                crossing_pairs::<FRICTION, ONSET>(&v, &law, &t, c, shear, ext)
            };
            // Tens of pairs take less than handing them to the other threads and waiting for
            // them (the same values either way: each pair's force is its own).
            if plan.ext_k.len() < CROSSING_ON_THREADS {
                found.extend(shear.iter_mut().zip(ext).enumerate().map(cross));
            } else {
                found.par_extend(shear.par_iter_mut().zip(ext).enumerate().map(cross));
            }
        }
        let ext = &self.ext_buf[..];
        // Each block also takes its particles' plate contacts once its pairs are done (a
        // particle's pair forces are then complete): the plates' candidate lists are sorted, so
        // each block's are one piece of them. Serially, after the loop, they cost twice as much
        // on two threads as on one (the block's force lines travel to the other core and back).
        // Where each block's candidates start in the plates' lists (and where the lists end).
        let at = |list: &[u32]| -> Vec<usize> {
            let start = |r: usize| list.partition_point(|&i| (i as usize) < r);
            plan.rows.iter().map(|&r| start(r)).collect()
        };
        let (b_at, t_at) = (at(&nb.bottom), at(&nb.top));
        let lens = |at: &[usize]| at.windows(2).map(|w| w[1] - w[0]).collect::<Vec<_>>();
        let n_b = nb.bottom.len();
        self.plate_fy.clear();
        self.plate_fy.resize(n_b + nb.top.len(), 0.0);
        let (b_fy, t_fy) = self.plate_fy.split_at_mut(n_b);
        let plate_parts = split_by(&mut nb.bottom_shear[..n], row_lens())
            .into_iter()
            .zip(split_by(&mut nb.top_shear[..n], row_lens()))
            .zip(split_by(b_fy, lens(&b_at).into_iter()))
            .zip(split_by(t_fy, lens(&t_at).into_iter()));
        let (bottom, top) = (&nb.bottom[..], &nb.top[..]);
        let parts: Vec<_> = split_by(&mut p.fx[..n], row_lens())
            .into_iter()
            .zip(split_by(&mut p.fy[..n], row_lens()))
            .zip(split_by(&mut p.torque[..n], row_lens()))
            .zip(shear)
            .zip(plate_parts)
            .map(|((((fx, fy), tq), shear), plate)| (fx, fy, tq, shear, plate))
            .collect();
        let mass = &p.mass[..n];
        let done: Vec<_> = parts
            .into_par_iter()
            .enumerate()
            .map(|(c, (fx, fy, tq, shear, plate))| {
                let (first, len) = (plan.rows[c], fx.len());
                let f = Forces {
                    fx: &mut *fx,
                    fy: &mut *fy,
                    tq: &mut *tq,
                    first,
                };
                let block = BlockJob {
                    c,
                    shear,
                    ext,
                    f,
                    mass: &mass[first..first + len],
                    g,
                };
                let pairs = block_pairs::<FRICTION, false, ONSET, true>(&v, &law, &t, block).0;
                let mut f = Forces { fx, fy, tq, first };
                let (((b_shear, t_shear), b_fy), t_fy) = plate;
                let [bottom, top] = [
                    (plates[0], &bottom[b_at[c]..b_at[c + 1]], b_shear, b_fy),
                    (plates[1], &top[t_at[c]..t_at[c + 1]], t_shear, t_fy),
                ]
                .map(|(plate, list, shear, fy)| {
                    let job = PlateRows { list, shear, fy };
                    plate_rows(&v, &law, mass, plate, FRICTION, job, &mut f, None)
                });
                (pairs, bottom, top)
            })
            .collect();
        let worst = found
            .into_iter()
            .chain(done.iter().map(|d| d.0))
            .fold(0.0, |a, w| if w > a { w } else { a });
        self.found_overlap(worst);
        // The plates' deepest contacts in list order (bottom, then top), after the pairs'.
        for d in done.iter().map(|d| d.1).chain(done.iter().map(|d| d.2)) {
            if d.0 > self.worst_overlap.0 {
                self.worst_overlap = d;
            }
        }
        let (b_fy, t_fy) = self.plate_fy.split_at(n_b);
        Some([sum_in_order(b_fy), sum_in_order(t_fy)])
    }

    /// Record the pair loop's largest overlap ratio, `worst`. The loop keeps the ratio alone
    /// (keeping its particle as well cost ≈ 5 % of a step at N = 1,000); when it is one the
    /// health check will report, the particle is found here by a second look at the table (the
    /// predicted positions are still those the loop saw): the smallest first partner of the
    /// pairs at that ratio, whatever the visiting order or the split between threads.
    fn found_overlap(&mut self, worst: f64) {
        let i = if worst > self.max_overlap {
            self.overlapping_particle(worst)
        } else {
            0
        };
        self.worst_overlap = (worst, i);
    }

    /// The smallest first partner i of a touching pair whose overlap ratio is `ratio`, computed
    /// exactly as the pair loop does (0 if there is none).
    fn overlapping_particle(&self, ratio: f64) -> usize {
        let p = &self.p;
        let (start, nbr) = (&self.nb.start, &self.nb.nbr);
        let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &self.law, self.dt);
        (0..p.len())
            .find(|&i| {
                let pi = v.particle(i);
                (start[i] as usize..start[i + 1] as usize).any(|k| {
                    let j = nbr[k] as usize;
                    let dx = (pi.x - v.x0[j]) + self.pair_shift[k];
                    let dy = pi.y - v.y0[j];
                    let (d2, sum) = (dx * dx + dy * dy, pi.a + v.rad[j]);
                    d2 < sum * sum && Frame::of([dx, dy, d2, sum], pi.a, v.rad[j]).ratio == ratio
                })
            })
            .unwrap_or(0)
    }

    /// One plate's contacts with its candidate list, added to the forces; returns the plate's
    /// total normal force on the particles (dyn, the bottom pressure's numerator). `up` = +1 for
    /// the bottom plate at `plate_y` (cm), −1 for the top; `plate_v` its speed, cm/s.
    fn plate_forces(&mut self, up: f64, plate_y: f64, plate_v: f64) -> f64 {
        let plate = PlateJob {
            up,
            y: plate_y,
            v: plate_v,
        };
        let (law, friction, n) = (self.law, self.rotates(), self.p.len());
        let p = &mut self.p;
        let (list, shear) = if up > 0.0 {
            (&self.nb.bottom, &mut self.nb.bottom_shear)
        } else {
            (&self.nb.top, &mut self.nb.top_shear)
        };
        let mut fy = std::mem::take(&mut self.plate_fy);
        fy.clear();
        fy.resize(list.len(), 0.0);
        let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &self.law, self.dt);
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

/// Wrap every x in `xs` by one period W (cm) where it left [0, W); true when some x is still
/// outside (moved farther than one period: fixed by the caller). Selects, no call in the loop,
/// so it vectorises; the same bits as the conditional subtraction or addition.
#[inline(always)]
fn wrap_once(xs: &mut [f64], w: f64) -> bool {
    let mut outside = 0u64;
    for x in xs.iter_mut() {
        let y = if *x >= w {
            *x - w
        } else if *x < 0.0 {
            *x + w
        } else {
            *x
        };
        *x = y;
        outside |= ((y < 0.0) | (y >= w)) as u64; // a NaN stays NaN: the health check's job
    }
    outside != 0
}

// The same loop compiled for AVX2, chosen at run time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn wrap_avx2(xs: &mut [f64], w: f64) -> bool {
    wrap_once(xs, w)
}

/// Panic unless the Verlet table is well formed for `n` particles: n + 1 row starts, ordered,
/// from 0 to the table's length, and every partner index below `n`. The pair kernel then reads
/// and writes the per-pair and per-particle arrays without bounds checks. The table is public, so
/// this is checked on every force evaluation (vectorised passes over the table: ~1 % of the loop).
#[inline]
fn checked_table(start: &[u32], nbr: &[u32], n: usize) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { checked_table_avx2(start, nbr, n) };
    }
    checked_table_lanes(start, nbr, n)
}

// The same checks compiled for AVX2, chosen at run time (integer comparisons: the same verdict).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn checked_table_avx2(start: &[u32], nbr: &[u32], n: usize) {
    checked_table_lanes(start, nbr, n)
}

/// [`checked_table`]'s passes written in eight lanes (a maximum by selects, an OR of
/// comparisons), so that they vectorise: as folds over the slices they ran one element at a
/// time and cost 7 % of a step's instructions at N = 1,000.
#[inline(always)]
fn checked_table_lanes(start: &[u32], nbr: &[u32], n: usize) {
    let mut max = [0u32; 8];
    let mut it = nbr.chunks_exact(8);
    for c in &mut it {
        for l in 0..8 {
            max[l] = if c[l] > max[l] { c[l] } else { max[l] };
        }
    }
    let max = it.remainder().iter().chain(&max).fold(0, |m, &j| m.max(j));
    let (lo, hi) = (
        &start[..start.len().saturating_sub(1)],
        start.get(1..).unwrap_or(&[]),
    );
    let mut disorder = [0u32; 8];
    let (mut a, mut b) = (lo.chunks_exact(8), hi.chunks_exact(8));
    for (x, y) in (&mut a).zip(&mut b) {
        for l in 0..8 {
            disorder[l] |= (x[l] > y[l]) as u32;
        }
    }
    let tail = a.remainder().iter().zip(b.remainder()).any(|(x, y)| x > y);
    let ordered = !tail && disorder.iter().all(|&d| d == 0);
    assert!(
        start.len() == n + 1
            && start[0] == 0
            && start[n] as usize == nbr.len()
            && ordered
            && (nbr.is_empty() || (max as usize) < n),
        "malformed Verlet table for {n} particles"
    );
}

/// The pair kernel's inputs: per-particle slices cut to one length (one bounds check on j covers
/// them all) and the step's constants.
struct PairView<'a> {
    x0: &'a [f64],
    x1: &'a [f64],
    y0: &'a [f64],
    y1: &'a [f64],
    w1: &'a [f64],
    rad: &'a [f64],
    dt: f64,
    inv_dt: f64,
    /// γ_n/dt, 1/s² (the law per step, [`CundallStrack::force_step`]).
    damp: f64,
}

/// Particle i's values, read once per row: position (cm), Gear first orders Δx₁, Δy₁ (cm),
/// a Δθ₁ (cm) and radius a (cm).
struct PairI {
    x: f64,
    y: f64,
    x1: f64,
    y1: f64,
    aw: f64,
    a: f64,
}

/// A listed pair's constants for the step: its effective mass m_i m_j/(m_i + m_j) (g) and x
/// image shift (cm, [`Simulation::pair_shift`]).
#[derive(Clone, Copy)]
struct PairK {
    m_e: f64,
    shift: f64,
}

impl<'a> PairView<'a> {
    fn new(
        x: &'a crate::model::integrate::Gear,
        y: &'a crate::model::integrate::Gear,
        th: &'a crate::model::integrate::Gear,
        rad: &'a [f64],
        law: &CundallStrack,
        dt: f64,
    ) -> Self {
        let n = rad.len();
        PairView {
            x0: &x.r[0][..n],
            x1: &x.r[1][..n],
            y0: &y.r[0][..n],
            y1: &y.r[1][..n],
            w1: &th.r[1][..n],
            rad,
            dt,
            inv_dt: 1.0 / dt,
            damp: law.gamma_n / dt,
        }
    }

    /// Particle `i`'s values (panics unless i < n).
    #[inline(always)]
    fn particle(&self, i: usize) -> PairI {
        assert!(i < self.rad.len());
        // SAFETY: `new` cut every slice of the view to n = rad.len() > i.
        let at = |s: &[f64]| unsafe { *s.get_unchecked(i) };
        PairI {
            x: at(self.x0),
            y: at(self.y0),
            x1: at(self.x1),
            y1: at(self.y1),
            aw: at(self.rad) * at(self.w1),
            a: at(self.rad),
        }
    }

    /// One pair (i, j) with its constants `pair`: `None` when apart (δs forgotten), else the
    /// force on i (dyn) and F_s.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn pair<const FRICTION: bool, const LEDGER: bool, const ONSET: bool>(
        &self,
        law: &CundallStrack,
        pi: &PairI,
        j: usize,
        pair: PairK,
        shear: &mut f64,
        worst: &mut f64,
        ledger: &mut Ledger,
    ) -> Option<(f64, f64, f64)> {
        debug_assert!(j < self.rad.len());
        // SAFETY: every caller passes a j from the Verlet table, which `checked_table` has
        // verified to be < n = the length of every slice of the view.
        let at = |s: &[f64]| unsafe { *s.get_unchecked(j) };
        let m_e = pair.m_e;
        let dx = (pi.x - at(self.x0)) + pair.shift;
        let dy = pi.y - at(self.y0);
        let aj = at(self.rad);
        let sum = pi.a + aj;
        let d2 = dx * dx + dy * dy;
        if d2 >= sum * sum {
            if FRICTION {
                if LEDGER {
                    // The spring's energy leaves the model with the contact: dissipated.
                    ledger.friction += 0.5 * law.k_s * *shear * *shear;
                }
                *shear = 0.0; // contact over: forget δs
            }
            return None;
        }
        let c = Frame::of([dx, dy, d2, sum], pi.a, aj);
        // The largest ratio, whatever the order of the visits (its particle: `found_overlap`).
        *worst = if c.ratio > *worst { c.ratio } else { *worst };
        let c = c.moving(
            [pi.x1, pi.y1, pi.aw],
            [at(self.x1), at(self.y1), aj * at(self.w1)],
        );
        let (v_n, slip) = (c.d_n * self.inv_dt, c.d_s * self.inv_dt); // (the ledger's rates)
        if FRICTION {
            let old = *shear;
            let (f_x, f_y, f) = c.force::<ONSET>(law, m_e, old, self.damp);
            *shear = f.shear;
            if LEDGER {
                ledger.add_contact(law, m_e, v_n, slip, f.f_s, old, f.shear, self.dt);
            }
            Some((f_x, f_y, f.f_s))
        } else {
            // eq. (fn), as with friction
            let f_n = law.normal_force_step::<ONSET>(c.overlap, c.d_n, m_e, self.damp);
            if LEDGER {
                ledger.add_contact(law, m_e, v_n, 0.0, 0.0, 0.0, 0.0, self.dt);
            }
            Some((f_n * c.nx, f_n * c.ny, 0.0))
        }
    }
}

/// A touching pair's contact frame and relative motion: what the law needs, computed once for
/// the one-by-one visits (`PairView::pair`) and the lanes (`touching_lanes`) alike, so that
/// both give the same bits.
struct Frame {
    /// n̂ = (R_i − R_j)/|R_i − R_j|.
    nx: f64,
    ny: f64,
    /// a_i + a_j − |R_i − R_j|, cm.
    overlap: f64,
    /// Overlap / the smaller radius.
    ratio: f64,
    /// This step's normal approach v·n̂ dt, cm.
    d_n: f64,
    /// This step's slip along ŝ (n̂ turned clockwise by π/2), rolling included: (ds/dt) dt, cm.
    d_s: f64,
}

impl Frame {
    /// The geometry, from `[dx, dy, dx² + dy², a_i + a_j]` (cm, cm²) and the radii (cm); the
    /// motion is filled in by [`Frame::moving`].
    #[inline(always)]
    fn of(geo: [f64; 4], ai: f64, aj: f64) -> Frame {
        let [dx, dy, d2, sum] = geo;
        let d = d2.sqrt();
        // 1/d as d/d²: the division no longer waits for the square root, which shortens a
        // contact's longest chain of latencies (1.07–1.10× a whole step at N = 1,000, 1.04× at
        // 10⁴, BENCHMARKS.md, row "1/d as d·(1/d²)"); within 2 ulp of 1/d.
        let inv_d = d * (1.0 / d2);
        let overlap = sum - d;
        Frame {
            nx: dx * inv_d,
            ny: dy * inv_d,
            overlap,
            ratio: overlap / if ai < aj { ai } else { aj },
            d_n: 0.0,
            d_s: 0.0,
        }
    }

    /// With this step's relative motion, from each partner's `[Δx₁, Δy₁, a Δθ₁]` (its Gear first
    /// orders, rate × dt, the last times its radius; cm).
    #[inline(always)]
    fn moving(self, i: [f64; 3], j: [f64; 3]) -> Frame {
        let ([x1i, y1i, awi], [x1j, y1j, awj]) = (i, j);
        let (ux, uy) = (x1i - x1j, y1i - y1j);
        let (sx, sy) = (self.ny, -self.nx);
        Frame {
            d_n: ux * self.nx + uy * self.ny,
            d_s: ux * sx + uy * sy + (awi + awj),
            ..self
        }
    }

    /// The Cundall–Strack forces in this frame (δs `shear` before the step, cm; `damp` = γ_n/dt,
    /// 1/s²): the force on i (F_x, F_y), dyn, and the law's result.
    #[inline(always)]
    fn force<const ONSET: bool>(
        &self,
        law: &CundallStrack,
        m_e: f64,
        shear: f64,
        damp: f64,
    ) -> (f64, f64, ContactForce) {
        let c = law.force_step::<ONSET>(self.overlap, self.d_n, self.d_s, m_e, shear, damp);
        let (sx, sy) = (self.ny, -self.nx);
        (
            c.f_n * self.nx + c.f_s * sx,
            c.f_n * self.ny + c.f_s * sy,
            c,
        )
    }
}

/// The order in which the pair loop visits one Verlet table, and its split between tasks.
///
/// The pairs that touched at the build come first, then the rest (each part in table order):
/// whether a listed pair touches is a branch the CPU cannot learn for the ≈ 25,000 pairs of an
/// N = 10⁴ bed, taken in table order, but between two builds few pairs change side, so in this
/// order it is nearly always taken, then nearly always not (BENCHMARKS.md, row "Touching pairs
/// first").
/// The order is a function of the table and the build's positions only, so a run restored from
/// a checkpoint sums its forces as the uninterrupted run did.
#[derive(Debug, Clone, Default, PartialEq)]
struct Plan {
    /// The Verlet build this plan was made for.
    builds: u64,
    /// Block c holds the rows (particles) `rows[c]..rows[c + 1]`.
    rows: Vec<usize>,
    /// Crossing pairs (second partner in a later block than the first), block by block in the
    /// loop's order: their pair index and first partner.
    ext_k: Vec<u32>,
    ext_i: Vec<u32>,
    /// Block c's own crossing pairs are `ext_start[c]..ext_start[c + 1]`.
    ext_start: Vec<usize>,
    /// The loop's visits, block by block: first partner, second partner and pair index; a
    /// crossing pair has `CROSSING` as its second partner and its place in `ext_k` as index.
    ord_i: Vec<u32>,
    ord_j: Vec<u32>,
    ord_k: Vec<u32>,
    /// Block c's visits are `ord_start[c]..ord_start[c + 1]`, the pairs apart at the build from
    /// `ord_apart[c]` on.
    ord_start: Vec<usize>,
    ord_apart: Vec<usize>,
    /// Per block: the crossing pairs whose second partner it owns, in the loop's order (all
    /// touching ones of every block, then all apart ones), and where the apart ones begin.
    incoming: Vec<Vec<u32>>,
    incoming_apart: Vec<usize>,
}

/// Marks a crossing pair in `Plan::ord_j`.
const CROSSING: u32 = u32::MAX;

/// Positions (cm) and radii (cm) for the plan's touch test at the build.
struct Touching<'a> {
    x: &'a [f64],
    y: &'a [f64],
    rad: &'a [f64],
    width: f64,
}

impl Touching<'_> {
    /// Whether i and j overlapped at these positions (false if one has none: any order is
    /// correct, this one only the fastest).
    fn pair(&self, i: usize, j: usize) -> bool {
        match (self.x.get(i), self.x.get(j), self.y.get(i), self.y.get(j)) {
            (Some(&xi), Some(&xj), Some(&yi), Some(&yj)) => {
                let (dx, dy) = (min_image(xi - xj, self.width), yi - yj);
                let sum = self.rad[i] + self.rad[j];
                dx * dx + dy * dy < sum * sum
            }
            _ => false,
        }
    }
}

impl Plan {
    /// The plan of a table (`start`, `nbr`) that `checked_table` has verified for `n`
    /// particles, in `blocks` blocks.
    fn new(
        start: &[u32],
        nbr: &[u32],
        at_build: &Touching,
        n: usize,
        blocks: usize,
        builds: u64,
    ) -> Plan {
        // Equal numbers of pairs per block (the work), on row boundaries.
        let pairs = start[n] as usize;
        let mut rows = vec![0];
        for c in 1..blocks {
            let target = (pairs * c / blocks) as u32;
            let r = start[..=n].partition_point(|&s| s < target).min(n);
            rows.push(r.max(*rows.last().unwrap()));
        }
        rows.push(n);
        let mut plan = Plan {
            builds,
            incoming: vec![Vec::new(); blocks],
            ord_i: vec![0; pairs],
            ord_j: vec![0; pairs],
            ord_k: vec![0; pairs],
            ..Default::default()
        };
        // Each block fills its own stretch of the visits (one slot per pair of its rows).
        let mut stretches = Vec::with_capacity(blocks);
        let (mut oi, mut oj, mut ok) = (
            &mut plan.ord_i[..],
            &mut plan.ord_j[..],
            &mut plan.ord_k[..],
        );
        for c in 0..blocks {
            let len = (start[rows[c + 1]] - start[rows[c]]) as usize;
            let (a, rest_i) = std::mem::take(&mut oi).split_at_mut(len);
            let (b, rest_j) = std::mem::take(&mut oj).split_at_mut(len);
            let (d, rest_k) = std::mem::take(&mut ok).split_at_mut(len);
            (oi, oj, ok) = (rest_i, rest_j, rest_k);
            stretches.push((rows[c]..rows[c + 1], [a, b, d]));
        }
        let fill = |(rows, ord): (std::ops::Range<usize>, [&mut [u32]; 3])| {
            fill_block(start, nbr, at_build, rows, ord)
        };
        let parts: Vec<BlockOrder> = if blocks > 1 {
            use rayon::prelude::*;
            stretches.into_par_iter().map(fill).collect()
        } else {
            stretches.into_iter().map(fill).collect()
        };
        let (mut ord_at, mut ext_at) = (0, 0);
        let mut ext_apart = Vec::with_capacity(blocks);
        for (c, part) in parts.into_iter().enumerate() {
            plan.ord_start.push(ord_at);
            plan.ord_apart.push(ord_at + part.touching);
            plan.ext_start.push(ext_at);
            ext_apart.push(ext_at + part.ext_touching);
            ord_at += (start[rows[c + 1]] - start[rows[c]]) as usize;
            ext_at += part.ext_k.len();
            plan.ext_k.extend(part.ext_k);
            plan.ext_i.extend(part.ext_i);
        }
        plan.ord_start.push(ord_at);
        plan.ext_start.push(ext_at);
        // A block receives the touching crossing pairs of all earlier blocks, then the apart ones.
        for apart in [false, true] {
            if apart {
                plan.incoming_apart = plan.incoming.iter().map(Vec::len).collect();
            }
            for (c, &mid) in ext_apart.iter().enumerate() {
                let part = if apart {
                    mid..plan.ext_start[c + 1]
                } else {
                    plan.ext_start[c]..mid
                };
                for e in part {
                    let j = nbr[plan.ext_k[e] as usize] as usize;
                    let owner = rows.partition_point(|&r| r <= j) - 1;
                    plan.incoming[owner].push(e as u32);
                }
            }
        }
        plan.rows = rows;
        plan
    }

    /// Number of blocks.
    fn len(&self) -> usize {
        self.rows.len().saturating_sub(1)
    }
}

/// One block's part of a [`Plan`], from [`fill_block`].
struct BlockOrder {
    /// Visits of pairs touching at the build (they come first).
    touching: usize,
    /// The block's crossing pairs in its order (pair index, first partner), and how many of
    /// them touched at the build (they come first).
    ext_k: Vec<u32>,
    ext_i: Vec<u32>,
    ext_touching: usize,
}

/// Fill block `rows`'s visits `ord` (first partner, second partner, pair index; one slot per
/// pair of its rows): touching pairs in table order from the front, the others from the back,
/// then turned round, so that no branch depends on the class (it would cost as much here as in
/// the force loop). A crossing pair's index is its place in the block's own crossing list.
fn fill_block(
    start: &[u32],
    nbr: &[u32],
    at_build: &Touching,
    rows: std::ops::Range<usize>,
    ord: [&mut [u32]; 3],
) -> BlockOrder {
    let [ord_i, ord_j, ord_k] = ord;
    let end = rows.end;
    let (mut front, mut back) = (0, ord_i.len());
    let mut ext = [(Vec::new(), Vec::new()), (Vec::new(), Vec::new())];
    for i in rows {
        let row = start[i] as usize..start[i + 1] as usize;
        for (k, &j) in row.clone().zip(&nbr[row]) {
            let touch = at_build.pair(i, j as usize);
            let q = if touch { front } else { back - 1 };
            ord_i[q] = i as u32;
            ord_j[q] = j;
            ord_k[q] = k as u32;
            // Rare (a block's edge), so a branch.
            if j as usize >= end {
                let (ks, is) = &mut ext[usize::from(!touch)];
                ord_j[q] = CROSSING;
                ord_k[q] = ks.len() as u32;
                ks.push(k as u32);
                is.push(i as u32);
            }
            front += usize::from(touch);
            back -= usize::from(!touch);
        }
    }
    debug_assert_eq!(front, back);
    ord_i[front..].reverse();
    ord_j[front..].reverse();
    ord_k[front..].reverse();
    let [(mut ext_k, mut ext_i), (apart_k, apart_i)] = ext;
    let ext_touching = ext_k.len();
    for (j, k) in ord_j[front..].iter().zip(&mut ord_k[front..]) {
        if *j == CROSSING {
            *k += ext_touching as u32;
        }
    }
    ext_k.extend(apart_k);
    ext_i.extend(apart_i);
    BlockOrder {
        touching: front,
        ext_k,
        ext_i,
        ext_touching,
    }
}

/// The per-step tables the pair loop reads: the Verlet rows, the pairs' effective masses and the
/// split.
struct Tables<'a> {
    start: &'a [u32],
    nbr: &'a [u32],
    pair_me: &'a [f64],
    pair_shift: &'a [f64],
    plan: &'a Plan,
}

/// A plate as the force loops see it: `up` = +1 for the bottom plate (n̂ = +ŷ), −1 for the top;
/// its height `y` (cm) and speed `v` (cm/s).
#[derive(Clone, Copy)]
struct PlateJob {
    up: f64,
    y: f64,
    v: f64,
}

/// A plate's candidates within one block of particles (the block of the [`Forces`] they go
/// to): their numbers (increasing), the plate's δs of the block's particles (indexed like the
/// forces, from `first`), and where each candidate's F_y goes (0 without contact).
struct PlateRows<'a> {
    list: &'a [u32],
    shear: &'a mut [f64],
    fy: &'a mut [f64],
}

/// The plate's contacts with its candidates (the wall law, [`plate_contact`]) added to their
/// forces in list order; returns the largest overlap / radius and the first candidate at it
/// ((0, 0) without contact). The ledger, when given, receives the contacts' dissipation and
/// the plate's work.
#[allow(clippy::too_many_arguments)]
fn plate_rows(
    v: &PairView,
    law: &CundallStrack,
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
        let (vx, vy) = (v.x1[i] * inv_dt, v.y1[i] * inv_dt);
        let w = if friction { v.w1[i] * inv_dt } else { 0.0 };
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
                    let (v_n, slip) = (up * (vy - plate.v), up * vx + a * w);
                    l.add_contact(law, m, v_n, slip, f_s, old, c.shear, dt);
                    l.plate_work += c.fy * plate.v * dt;
                }
            }
            None => {
                if let Some(l) = ledger.as_deref_mut() {
                    l.friction += 0.5 * law.k_s * old * old;
                }
                job.shear[k] = 0.0;
            }
        }
    }
    worst
}

/// One block's share of the force arrays: particles `first..first + fx.len()`.
struct Forces<'a> {
    fx: &'a mut [f64],
    fy: &'a mut [f64],
    tq: &'a mut [f64],
    first: usize,
}

impl Forces<'_> {
    /// Add (F_x, F_y) and the torque to particle `i`.
    ///
    /// # Safety
    /// `i − first` must be below the block's length.
    #[inline(always)]
    unsafe fn add_unchecked<const FRICTION: bool>(
        &mut self,
        i: usize,
        f_x: f64,
        f_y: f64,
        torque: f64,
    ) {
        let o = i - self.first;
        *self.fx.get_unchecked_mut(o) += f_x;
        *self.fy.get_unchecked_mut(o) += f_y;
        if FRICTION {
            *self.tq.get_unchecked_mut(o) += torque;
        }
    }

    /// [`Forces::react`] without the check.
    ///
    /// # Safety
    /// `j − first` must be below the block's length.
    #[inline(always)]
    unsafe fn react_unchecked<const FRICTION: bool>(
        &mut self,
        j: usize,
        f_x: f64,
        f_y: f64,
        torque: f64,
    ) {
        let o = j - self.first;
        *self.fx.get_unchecked_mut(o) -= f_x;
        *self.fy.get_unchecked_mut(o) -= f_y;
        if FRICTION {
            *self.tq.get_unchecked_mut(o) += torque;
        }
    }

    /// Subtract (F_x, F_y) from particle `j` and add its torque `a_j F_s`, when `j` is in the
    /// block (else panic: the table does not match the plan).
    #[inline(always)]
    fn react<const FRICTION: bool>(&mut self, j: usize, f_x: f64, f_y: f64, torque: f64) {
        let o = j.wrapping_sub(self.first);
        assert!(o < self.fx.len(), "Verlet table out of step with its split");
        // SAFETY: o < fx.len() (just checked) = fy.len() = tq.len() (one split of each).
        unsafe {
            *self.fx.get_unchecked_mut(o) -= f_x;
            *self.fy.get_unchecked_mut(o) -= f_y;
            if FRICTION {
                *self.tq.get_unchecked_mut(o) += torque;
            }
        }
    }
}

/// Pass 1 of the pair loop for block `c`: its crossing pairs, forces into `out`. `shear` holds
/// the block's pairs' δs. Returns the largest overlap ratio.
fn crossing_pairs<const FRICTION: bool, const ONSET: bool>(
    v: &PairView,
    law: &CundallStrack,
    t: &Tables,
    c: usize,
    shear: &mut [f64],
    out: &mut [[f64; 3]],
) -> f64 {
    let plan = t.plan;
    let k0 = t.start[plan.rows[c]] as usize;
    let e0 = plan.ext_start[c];
    let mut worst = 0.0;
    let mut ledger = Ledger::default();
    for (o, f) in out.iter_mut().enumerate() {
        let (k, i) = (plan.ext_k[e0 + o] as usize, plan.ext_i[e0 + o] as usize);
        *f = v
            .pair::<FRICTION, false, ONSET>(
                law,
                &v.particle(i),
                t.nbr[k] as usize,
                PairK {
                    m_e: t.pair_me[k],
                    shift: t.pair_shift[k],
                },
                &mut shear[k - k0],
                &mut worst,
                &mut ledger,
            )
            .map_or([0.0; 3], |(a, b, c)| [a, b, c]);
    }
    worst
}

/// One block's share of pass 2: block number `c`, its pairs' δs `shear` (cm), the crossing
/// forces `ext` of pass 1 (dyn), its force arrays `f`, its particles' masses (g) and gravity
/// `g` (cm/s²).
struct BlockJob<'a> {
    c: usize,
    shear: &'a mut [f64],
    ext: &'a [[f64; 3]],
    f: Forces<'a>,
    mass: &'a [f64],
    g: f64,
}

/// Pass 2 of the pair loop for one block: its particles start from gravity, then its pairs run
/// in the plan's order (crossing pairs' forces from `ext`), the crossing forces the block
/// receives inserted where that order puts them.
fn block_pairs<const FRICTION: bool, const LEDGER: bool, const ONSET: bool, const CROSS: bool>(
    v: &PairView,
    law: &CundallStrack,
    t: &Tables,
    block: BlockJob,
) -> (f64, Ledger) {
    let laned = FRICTION && !LEDGER && !ONSET;
    #[cfg(target_arch = "x86_64")]
    if laned && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { block_pairs_avx2::<CROSS>(v, law, t, block) };
    }
    if laned {
        block_pairs_kernel::<true, false, false, CROSS, true>(v, law, t, block)
    } else {
        block_pairs_kernel::<FRICTION, LEDGER, ONSET, CROSS, false>(v, law, t, block)
    }
}

/// [`block_pairs`] compiled for AVX2, where [`touching_lanes`] runs four lanes in one vector
/// (the baseline's two-wide code gained nothing). Only the vector width differs (no FMA
/// contraction): bit-identical to the baseline copy.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_pairs_avx2<const CROSS: bool>(
    v: &PairView,
    law: &CundallStrack,
    t: &Tables,
    block: BlockJob,
) -> (f64, Ledger) {
    block_pairs_kernel::<true, false, false, CROSS, true>(v, law, t, block)
}

/// [`block_pairs`]'s body (inlined into each compiled copy); `LANED` (with friction, without
/// the ledger and the onset correction) runs the touching visits four at a time
/// ([`touching_lanes`]), else one by one.
#[inline(always)]
fn block_pairs_kernel<
    const FRICTION: bool,
    const LEDGER: bool,
    const ONSET: bool,
    const CROSS: bool,
    const LANED: bool,
>(
    v: &PairView,
    law: &CundallStrack,
    t: &Tables,
    block: BlockJob,
) -> (f64, Ledger) {
    let BlockJob {
        c,
        shear,
        ext,
        mut f,
        mass,
        g,
    } = block;
    let plan = t.plan;
    f.fx.fill(0.0);
    f.tq.fill(0.0);
    for (fy, m) in f.fy.iter_mut().zip(mass) {
        *fy = -m * g;
    }
    let (rows, k0) = (
        plan.rows[c]..plan.rows[c + 1],
        t.start[plan.rows[c]] as usize,
    );
    let (ord, apart) = (plan.ord_start[c]..plan.ord_start[c + 1], plan.ord_apart[c]);
    assert!(t.start[rows.end] as usize - k0 == shear.len() && rows.end <= v.rad.len());
    assert!(rows.len() == f.fx.len() && f.fx.len() == f.fy.len() && f.fy.len() == f.tq.len());
    assert!(ord.end <= plan.ord_i.len() && ord.end <= plan.ord_j.len());
    assert!(ord.end <= plan.ord_k.len() && (ord.start..=ord.end).contains(&apart));
    let mut worst = 0.0;
    let mut ledger = Ledger::default();
    let receive = |f: &mut Forces, part: &[u32]| {
        for &e in part {
            let j = t.nbr[plan.ext_k[e as usize] as usize] as usize;
            let [f_x, f_y, f_s] = ext[e as usize];
            f.react::<FRICTION>(j, f_x, f_y, v.rad[j] * f_s);
        }
    };
    let (incoming, split) = if CROSS {
        (&plan.incoming[c][..], plan.incoming_apart[c])
    } else {
        (&[][..], 0)
    };
    // The block's own crossing pairs' forces (a visit's index for one is its place here).
    let own_ext = if CROSS {
        &ext[plan.ext_start[c]..plan.ext_start[c + 1]]
    } else {
        &[][..]
    };
    receive(&mut f, &incoming[..split]);
    let mut q0 = ord.start;
    if LANED && FRICTION && !LEDGER && !ONSET {
        while q0 + LANES <= apart {
            touching_lanes::<CROSS>(v, law, t, q0, k0, shear, own_ext, &mut f, &mut worst);
            q0 += LANES;
        }
    }
    let mut visits = |qs: std::ops::Range<usize>, f: &mut Forces| {
        for q in qs {
            visit::<FRICTION, LEDGER, ONSET, CROSS>(
                v,
                law,
                t,
                q,
                k0,
                shear,
                own_ext,
                f,
                &mut worst,
                &mut ledger,
            );
        }
    };
    visits(q0..apart, &mut f);
    receive(&mut f, &incoming[split..]);
    visits(apart..ord.end, &mut f);
    (worst, ledger)
}

/// Visits evaluated side by side.
const LANES: usize = 4;

/// Visits `q0..q0 + LANES` of the plan with friction, as `visit` would make them one by one,
/// but the law for all of them at once, lane by lane (the compiler's vector code: a contact's
/// square root and divisions are most of its cost), then the forces added in the visits' order.
#[allow(clippy::too_many_arguments, clippy::neg_cmp_op_on_partial_ord)]
#[inline(always)]
fn touching_lanes<const CROSS: bool>(
    v: &PairView,
    law: &CundallStrack,
    t: &Tables,
    q0: usize,
    k0: usize,
    shear: &mut [f64],
    ext: &[[f64; 3]],
    f: &mut Forces,
    worst: &mut f64,
) {
    let plan = t.plan;
    type L = [f64; LANES];
    let (mut ii, mut jj, mut kk) = ([0usize; LANES], [0u32; LANES], [0usize; LANES]);
    let (mut xi, mut yi, mut x1i, mut y1i, mut awi, mut ai): (L, L, L, L, L, L) =
        Default::default();
    let (mut xj, mut yj, mut x1j, mut y1j, mut w1j, mut aj): (L, L, L, L, L, L) =
        Default::default();
    let (mut old, mut me, mut shift): (L, L, L) = Default::default();
    for l in 0..LANES {
        // SAFETY: as in `visit`; a crossing visit reads particle i as its partner and the
        // block's first pair (the lane's results are not used).
        unsafe {
            let q = q0 + l;
            let i = *plan.ord_i.get_unchecked(q) as usize;
            let j = *plan.ord_j.get_unchecked(q);
            let cross = CROSS && j == CROSSING;
            let (jn, kn) = if cross {
                (i, k0)
            } else {
                (j as usize, *plan.ord_k.get_unchecked(q) as usize)
            };
            ii[l] = i;
            jj[l] = j;
            kk[l] = if cross {
                *plan.ord_k.get_unchecked(q) as usize
            } else {
                kn
            };
            let at = |s: &[f64], n: usize| *s.get_unchecked(n);
            xi[l] = at(v.x0, i);
            yi[l] = at(v.y0, i);
            x1i[l] = at(v.x1, i);
            y1i[l] = at(v.y1, i);
            awi[l] = at(v.rad, i) * at(v.w1, i);
            ai[l] = at(v.rad, i);
            xj[l] = at(v.x0, jn);
            yj[l] = at(v.y0, jn);
            x1j[l] = at(v.x1, jn);
            y1j[l] = at(v.y1, jn);
            w1j[l] = at(v.w1, jn);
            aj[l] = at(v.rad, jn);
            old[l] = *shear.get_unchecked(kn - k0);
            me[l] = *t.pair_me.get_unchecked(kn);
            shift[l] = *t.pair_shift.get_unchecked(kn);
        }
    }
    // The law lane by lane, through the same `Frame` as `PairView::pair` (selects for its
    // branches).
    let (mut touch, mut fx, mut fy, mut fs, mut sh, mut ratio) = (
        [false; LANES],
        L::default(),
        L::default(),
        L::default(),
        L::default(),
        L::default(),
    );
    for l in 0..LANES {
        let dx = (xi[l] - xj[l]) + shift[l];
        let dy = yi[l] - yj[l];
        let sum = ai[l] + aj[l];
        let d2 = dx * dx + dy * dy;
        // (Written as `pair`'s test: a NaN distance counts as touching, and the health check
        // then stops the run.)
        touch[l] = !(d2 >= sum * sum);
        let c = Frame::of([dx, dy, d2, sum], ai[l], aj[l])
            .moving([x1i[l], y1i[l], awi[l]], [x1j[l], y1j[l], aj[l] * w1j[l]]);
        ratio[l] = c.ratio;
        let (f_x, f_y, f) = c.force::<false>(law, me[l], old[l], v.damp);
        (fx[l], fy[l], fs[l], sh[l]) = (f_x, f_y, f.f_s, f.shear);
    }
    for l in 0..LANES {
        let i = ii[l];
        if CROSS && jj[l] == CROSSING {
            let [f_x, f_y, f_s] = ext[kk[l]];
            // SAFETY: i is in the block.
            unsafe { f.add_unchecked::<true>(i, f_x, f_y, ai[l] * f_s) };
            continue;
        }
        // SAFETY: as in `visit`.
        let s = unsafe { shear.get_unchecked_mut(kk[l] - k0) };
        if !touch[l] {
            *s = 0.0;
            continue;
        }
        *s = sh[l];
        *worst = if ratio[l] > *worst { ratio[l] } else { *worst };
        // SAFETY: as in `visit`.
        unsafe {
            f.add_unchecked::<true>(i, fx[l], fy[l], ai[l] * fs[l]);
            f.react_unchecked::<true>(jj[l] as usize, fx[l], fy[l], aj[l] * fs[l]);
        }
    }
}

/// Visit `q` of the plan (within the block whose pairs' δs are `shear`, from pair `k0` on):
/// the pair's forces on both partners, or a crossing pair's on its first from `ext`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn visit<const FRICTION: bool, const LEDGER: bool, const ONSET: bool, const CROSS: bool>(
    v: &PairView,
    law: &CundallStrack,
    t: &Tables,
    q: usize,
    k0: usize,
    shear: &mut [f64],
    ext: &[[f64; 3]],
    f: &mut Forces,
    worst: &mut f64,
    ledger: &mut Ledger,
) {
    let plan = t.plan;
    // SAFETY: q lies in the block's visits (asserted by the caller). The plan was made from the
    // table `checked_table` verified for this n (see `pair_forces`): every i and j is a particle
    // of the block (j < the block's end, i at least its start), and k a pair of the block's rows
    // (k − k0 < shear.len()) or, for a crossing pair, a place in `ext`.
    let (i, j, k) = unsafe {
        (
            *plan.ord_i.get_unchecked(q) as usize,
            *plan.ord_j.get_unchecked(q),
            *plan.ord_k.get_unchecked(q) as usize,
        )
    };
    let pi = v.particle(i);
    if CROSS && j == CROSSING {
        let [f_x, f_y, f_s] = ext[k];
        // SAFETY: i is in the block (above).
        unsafe { f.add_unchecked::<FRICTION>(i, f_x, f_y, pi.a * f_s) };
        return;
    }
    let j = j as usize;
    // SAFETY: as above.
    let (shear, pair) = unsafe {
        let pair = PairK {
            m_e: *t.pair_me.get_unchecked(k),
            shift: *t.pair_shift.get_unchecked(k),
        };
        (shear.get_unchecked_mut(k - k0), pair)
    };
    let Some((f_x, f_y, f_s)) =
        v.pair::<FRICTION, LEDGER, ONSET>(law, &pi, j, pair, shear, worst, ledger)
    else {
        return;
    };
    // SAFETY: i and j are in the block (above), j < n = the length of rad.
    unsafe {
        f.add_unchecked::<FRICTION>(i, f_x, f_y, pi.a * f_s);
        let torque = v.rad.get_unchecked(j) * f_s;
        f.react_unchecked::<FRICTION>(j, f_x, f_y, torque);
    }
}

/// The whole table, for the row loop: rows `start`, partners `nbr`, effective masses `pair_me`
/// (g) and δs `shear` (cm) per pair; the particles' masses (g) and gravity `g` (cm/s²).
struct Rows<'a> {
    start: &'a [u32],
    nbr: &'a [u32],
    pair_me: &'a [f64],
    pair_shift: &'a [f64],
    shear: &'a mut [f64],
    mass: &'a [f64],
    g: f64,
}

/// The pair loop of a small bed, one thread: gravity, then the rows in table order, each row's
/// own terms summed aside and added at its end. Below [`Simulation::touching_first_from`]
/// particles the CPU learns the whole table's touch pattern, and this loop beats the plan's
/// visits (BENCHMARKS.md, row "Touching pairs first"). Compiled for AVX2 where the CPU has it
/// ([`row_pairs_avx2`]).
fn row_pairs<const FRICTION: bool, const LEDGER: bool, const ONSET: bool>(
    v: &PairView,
    law: &CundallStrack,
    rows: Rows,
    f: Forces,
) -> (f64, Ledger) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { row_pairs_avx2::<FRICTION, LEDGER, ONSET>(v, law, rows, f) };
    }
    row_pairs_kernel::<FRICTION, LEDGER, ONSET>(v, law, rows, f)
}

/// [`row_pairs`] compiled for AVX2: the same scalar code in three-operand (VEX) form, which
/// saves the register copies of the two-operand baseline (≈ 4 % of a step at N = 1,000,
/// BENCHMARKS.md, row "Row loop and Gear kernels compiled for AVX2"). No FMA contraction:
/// bit-identical to the baseline copy.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn row_pairs_avx2<const FRICTION: bool, const LEDGER: bool, const ONSET: bool>(
    v: &PairView,
    law: &CundallStrack,
    rows: Rows,
    f: Forces,
) -> (f64, Ledger) {
    row_pairs_kernel::<FRICTION, LEDGER, ONSET>(v, law, rows, f)
}

/// [`row_pairs`]'s body (inlined into each compiled copy).
#[inline(always)]
fn row_pairs_kernel<const FRICTION: bool, const LEDGER: bool, const ONSET: bool>(
    v: &PairView,
    law: &CundallStrack,
    rows: Rows,
    mut f: Forces,
) -> (f64, Ledger) {
    let Rows {
        start,
        nbr,
        pair_me,
        pair_shift,
        shear,
        mass,
        g,
    } = rows;
    let n = mass.len();
    f.fx.fill(0.0);
    f.tq.fill(0.0);
    for (fy, m) in f.fy.iter_mut().zip(mass) {
        *fy = -m * g;
    }
    let m = nbr.len();
    assert!(start.len() == n + 1 && start[n] as usize == m && shear.len() == m);
    assert!(pair_me.len() == m && pair_shift.len() == m && v.rad.len() == n && f.first == 0);
    assert!(f.fx.len() == n && f.fy.len() == n && f.tq.len() == n);
    let mut worst = 0.0;
    let mut ledger = Ledger::default();
    for i in 0..n {
        let (mut fxi, mut fyi, mut ti) = (0.0, 0.0, 0.0);
        let pi = v.particle(i);
        for k in start[i] as usize..start[i + 1] as usize {
            // SAFETY: `checked_table` verified that the rows are ordered and end at m (the
            // length of nbr, pair_me, pair_shift and shear, asserted above), and every j < n.
            let (j, shear, pair) = unsafe {
                let pair = PairK {
                    m_e: *pair_me.get_unchecked(k),
                    shift: *pair_shift.get_unchecked(k),
                };
                (
                    *nbr.get_unchecked(k) as usize,
                    shear.get_unchecked_mut(k),
                    pair,
                )
            };
            let Some((f_x, f_y, f_s)) = v.pair::<FRICTION, LEDGER, ONSET>(
                law,
                &pi,
                j,
                pair,
                shear,
                &mut worst,
                &mut ledger,
            ) else {
                continue;
            };
            fxi += f_x;
            fyi += f_y;
            if FRICTION {
                ti += pi.a * f_s;
            }
            // SAFETY: j < n (`checked_table`), the length of rad and of the force arrays.
            unsafe {
                let torque = v.rad.get_unchecked(j) * f_s;
                f.react_unchecked::<FRICTION>(j, f_x, f_y, torque);
            }
        }
        f.fx[i] += fxi;
        f.fy[i] += fyi;
        if FRICTION {
            f.tq[i] += ti;
        }
    }
    (worst, ledger)
}

/// One block of `size` particles' six orders.
type Block<'a> = [&'a mut [f64]; 6];

/// The x, y and (when the rotation is integrated) θ orders in consecutive blocks of `size`
/// particles, one item per block, for the elementwise loops that hand blocks to threads.
fn coordinate_blocks<'a>(
    x: &'a mut crate::model::integrate::Gear,
    y: &'a mut crate::model::integrate::Gear,
    theta: &'a mut crate::model::integrate::Gear,
    size: usize,
    rotates: bool,
) -> Vec<(Block<'a>, Block<'a>, Option<Block<'a>>)> {
    let mut th = if rotates {
        theta.blocks_mut(size)
    } else {
        Vec::new()
    }
    .into_iter();
    x.blocks_mut(size)
        .into_iter()
        .zip(y.blocks_mut(size))
        .map(|(x, y)| (x, y, th.next()))
        .collect()
}

/// Run `f` (on this thread) while the rayon pool's other threads wait busily for the parallel
/// work `f` hands out, instead of going to sleep between a step's parallel loops.
///
/// A rayon worker that finds nothing to do soon sleeps; the next parallel loop must wake it (≈ 10
/// µs), and on this VM it then ran its block about half as fast as the thread that never slept
/// (blocks of the corrector at N = 10⁴: 41 µs on the caller, 78 µs on the woken worker): a
/// halted vCPU comes back with cold caches. Busy-waiting helpers keep both (BENCHMARKS.md, row
/// "Busy-waiting pool"). Only when the other threads are free: if the helpers do not all start
/// within 100 µs (a sweep running other points on them), `f` runs as before, the late helpers
/// exit at once, and this thread's next 64 calls do not try (so a sweep loses < 2 µs per
/// batch, not 100).
fn busy_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    thread_local! {
        /// Calls left before this thread tries to start helpers again.
        static BACK_OFF: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
    }
    /// Sets the flag when dropped, also while unwinding: the helpers must not outlive `f`.
    struct Release<'a>(&'a AtomicBool);
    impl Drop for Release<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Release);
        }
    }
    let helpers = rayon::current_num_threads().saturating_sub(1);
    let back_off = BACK_OFF.get();
    if helpers == 0 || back_off > 0 {
        BACK_OFF.set(back_off.saturating_sub(1));
        return f();
    }
    let stop = AtomicBool::new(false);
    let started = AtomicUsize::new(0);
    rayon::scope(|s| {
        for _ in 0..helpers {
            s.spawn(|_| {
                if stop.load(Ordering::Acquire) {
                    return;
                }
                started.fetch_add(1, Ordering::AcqRel);
                // Take whatever parallel work appears; spin when there is none.
                while !stop.load(Ordering::Acquire) {
                    if rayon::yield_now() != Some(rayon::Yield::Executed) {
                        std::hint::spin_loop();
                    }
                }
            });
        }
        let release = Release(&stop);
        let deadline = Instant::now() + std::time::Duration::from_micros(100);
        while started.load(Ordering::Acquire) < helpers && Instant::now() < deadline {
            std::hint::spin_loop();
        }
        if started.load(Ordering::Acquire) < helpers {
            drop(release); // the other threads are busy elsewhere: no helpers for a while
            BACK_OFF.set(64);
            return f();
        }
        let r = f();
        drop(release);
        r
    })
}

/// From this many pairs crossing a block boundary the parallel pair loop evaluates them on all
/// threads (its pass 1), below on the calling thread. Two threads at N = 10⁴ in spatial order:
/// 6–47 crossing pairs per build in the relaxation; the pass took 5–6 µs a step on both threads
/// (a region waits for its slower block), 4.1 on one (scratch timers; the settled bed's 1.5–2.6
/// → 1.1 µs). A bed in random order (≈ 1,450 at N = 10⁴) takes the threads.
const CROSSING_ON_THREADS: usize = 512;

/// `v` cut into consecutive pieces of the given lengths.
fn split_by<T>(v: &mut [T], lens: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    let mut rest = v;
    for len in lens {
        let (now, later) = std::mem::take(&mut rest).split_at_mut(len);
        out.push(now);
        rest = later;
    }
    out
}

/// The plain sum from the first value to the last (the serial loops' order, so that every path
/// that sums the same values gets the same bits).
fn sum_in_order(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |t, &x| t + x)
}

/// Particles per task of the parallel elementwise loops: one block per thread (the blocks never
/// change a result, only who computes it), a multiple of 8 so that vector loops stay aligned.
fn par_block(n: usize) -> usize {
    n.div_ceil(rayon::current_num_threads())
        .next_multiple_of(8)
        .max(8)
}

/// True when every value is finite: x − x is 0 for a finite x and NaN otherwise, so a sum of
/// them (in four lanes, so it vectorises) is 0 or NaN, whatever the values' size or order.
fn all_finite(v: &[f64]) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { finite_avx2(v) };
    }
    finite_lanes(v)
}

// The same loop compiled for AVX2, chosen at run time (the same answer).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn finite_avx2(v: &[f64]) -> bool {
    finite_lanes(v)
}

#[inline(always)]
#[allow(clippy::eq_op)] // x − x is the point: 0 or NaN
fn finite_lanes(v: &[f64]) -> bool {
    // Sixteen lanes, so that four vectors add side by side: with four (one AVX2 vector) the
    // loop waited on one addition's latency per four values (≈ 2.5 % of a step at N = 1,000).
    let mut acc = [0.0f64; 16];
    let mut it = v.chunks_exact(16);
    for c in &mut it {
        for l in 0..16 {
            acc[l] += c[l] - c[l];
        }
    }
    let rest: f64 = it.remainder().iter().map(|x| x - x).sum();
    acc.iter().sum::<f64>() + rest == 0.0
}

/// Wrap by one period W (cm) every x that left [0, W); true when some x is still outside.
fn wrap_block(xs: &mut [f64], w: f64) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { wrap_avx2(xs, w) };
    }
    wrap_once(xs, w)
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

#[cfg(test)]
mod tests {
    use super::{
        block_pairs_kernel, checked_table, BlockJob, Forces, PairView, Plan, Tables, Touching,
        CROSSING,
    };
    use crate::model::rng::Rng;

    /// The touching visits four at a time (`touching_lanes`) give the same forces, torques, δs
    /// and largest overlap, bit for bit, as the visits one by one, on a vibrating polydisperse
    /// bed (pairs touching and apart, contacts sticking and sliding).
    #[test]
    fn laned_visits_equal_the_visits_one_by_one() {
        let scene = crate::scene::config::Scene::from_toml(
            include_str!("../../configs/lee_A0.01_f100.toml"),
            crate::scene::config::Origin::Default,
            &["particles.count=200".into(), "box.width=2".into()],
        )
        .unwrap();
        let mut sim = crate::run::protocol::build(&scene).unwrap();
        // Long enough for the inserted disks to land (a fall of ≈ 0.15 s).
        for _ in 0..30_000 {
            sim.step();
        }
        sim.start_drive();
        for _ in 0..500 {
            sim.step();
        }
        let n = sim.p.radius.len();
        let nb = &sim.nb;
        let at = Touching {
            x: &nb.x_ref,
            y: &nb.y_ref,
            rad: &sim.p.radius,
            width: sim.width,
        };
        let plan = Plan::new(&nb.start, &nb.nbr, &at, n, 1, nb.builds);
        let v = PairView::new(
            &sim.p.x,
            &sim.p.y,
            &sim.p.theta,
            &sim.p.radius,
            &sim.law,
            sim.dt,
        );
        let t = Tables {
            start: &nb.start,
            nbr: &nb.nbr,
            pair_me: &sim.pair_me,
            pair_shift: &sim.pair_shift,
            plan: &plan,
        };
        let run = |laned: bool| {
            let (mut fx, mut fy, mut tq, mut shear) =
                (vec![0.0; n], vec![0.0; n], vec![0.0; n], nb.shear.clone());
            let f = Forces {
                fx: &mut fx,
                fy: &mut fy,
                tq: &mut tq,
                first: 0,
            };
            let block = BlockJob {
                c: 0,
                shear: &mut shear,
                ext: &[],
                f,
                mass: &sim.p.mass,
                g: sim.gravity,
            };
            let law = &sim.law;
            let (worst, _) = if laned {
                block_pairs_kernel::<true, false, false, false, true>(&v, law, &t, block)
            } else {
                block_pairs_kernel::<true, false, false, false, false>(&v, law, &t, block)
            };
            let bits = |a: &[f64]| a.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            (bits(&fx), bits(&fy), bits(&tq), bits(&shear), worst)
        };
        let (one, four) = (run(false), run(true));
        let touching = plan.ord_apart[0];
        assert!(
            touching >= 40 && plan.ord_i.len() > touching,
            "{touching} of {}",
            plan.ord_i.len()
        );
        assert!(
            one.3.iter().filter(|&&s| s != 0).count() >= 40,
            "too few contacts with δs"
        );
        assert!(one.4 > 0.0);
        assert!(
            one == four,
            "laned visits differ from the visits one by one"
        );
    }

    /// The pair loop keeps only the largest overlap ratio; beyond `max_overlap` the particle is
    /// looked up afterwards. Two disks pushed 0.6 of the smaller radius into each other (a
    /// ratio computed here from the positions) must be found, by value and by particle, in the
    /// row loop and in the plan's order on one and on two blocks; below the limit no particle
    /// is named.
    #[test]
    fn the_deepest_overlap_is_found_with_its_particle() {
        let scene = crate::scene::config::Scene::from_toml(
            include_str!("../../configs/lee_A0.01_f100.toml"),
            crate::scene::config::Origin::Default,
            &["particles.count=300".into(), "box.width=3".into()],
        )
        .unwrap();
        for (first_from, threads) in [(usize::MAX, 1), (0, 1), (0, 2)] {
            let mut sim = crate::run::protocol::build(&scene).unwrap();
            sim.touching_first_from = first_from;
            sim.parallel_min = 0;
            let (a, b) = (17, 230);
            let (ra, rb) = (sim.p.radius[a], sim.p.radius[b]);
            let want = 0.6;
            // b to the right of a, at the distance that gives overlap / min(ra, rb) = want.
            let d = ra + rb - want * ra.min(rb);
            let (xa, ya) = (sim.p.x.r[0][a], sim.p.y.r[0][a]);
            sim.p.x.r[0][b] = (xa + d).rem_euclid(sim.width);
            sim.p.y.r[0][b] = ya;
            sim.rebuild();
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| sim.forces(0.0));
            let (ratio, i) = sim.worst_overlap;
            let what = format!("touching_first_from {first_from}, {threads} thread(s)");
            assert!((ratio - want).abs() < 1e-9, "{what}: ratio {ratio}");
            assert!(i == a || i == b, "{what}: particle {i}, not {a} or {b}");
            sim.max_overlap = 0.7;
            pool.install(|| sim.forces(0.0));
            assert_eq!(sim.worst_overlap, (ratio, 0), "{what}: below the limit");
        }
    }

    /// The plan visits every pair of the table exactly once, each block its own rows' pairs,
    /// those touching at the build before the others and each part in table order; a crossing
    /// pair (second partner in a later block) points at its own entry, and the block owning its
    /// second partner receives it once, touching ones first and each part in table order.
    #[test]
    fn plan_visits_every_pair_once_touching_first() {
        let mut rng = Rng::new(7);
        let (n, width) = (400, 4.0);
        let x: Vec<f64> = (0..n).map(|_| width * rng.uniform()).collect();
        let y: Vec<f64> = (0..n).map(|_| 4.0 * rng.uniform()).collect();
        let rad: Vec<f64> = (0..n).map(|_| 0.08 + 0.04 * rng.uniform()).collect();
        // Partners within 30 indices on (as a cell-ordered table), contacts or not.
        let (mut start, mut nbr) = (vec![0u32], Vec::new());
        for i in 0..n {
            for j in i + 1..(i + 30).min(n) {
                if rng.uniform() < 0.2 {
                    nbr.push(j as u32);
                }
            }
            start.push(nbr.len() as u32);
        }
        checked_table(&start, &nbr, n);
        let at = Touching {
            x: &x,
            y: &y,
            rad: &rad,
            width,
        };
        let touching = |k: usize, i: usize| at.pair(i, nbr[k] as usize);
        let row_of = |k: usize| start.partition_point(|&s| s as usize <= k) - 1;
        assert!(
            (0..nbr.len()).any(|k| touching(k, row_of(k))),
            "no touching pair"
        );
        for blocks in 1..=4 {
            let plan = Plan::new(&start, &nbr, &at, n, blocks, 1);
            assert_eq!(plan.len(), blocks);
            let mut seen = vec![0; nbr.len()];
            let mut received = vec![0; plan.ext_k.len()];
            for c in 0..blocks {
                let (rows, e0) = (plan.rows[c]..plan.rows[c + 1], plan.ext_start[c]);
                let mut order = Vec::new();
                for q in plan.ord_start[c]..plan.ord_start[c + 1] {
                    let (i, j) = (plan.ord_i[q] as usize, plan.ord_j[q]);
                    let k = if j == CROSSING {
                        let e = e0 + plan.ord_k[q] as usize;
                        assert!(e < plan.ext_start[c + 1] && plan.ext_i[e] as usize == i);
                        let k = plan.ext_k[e] as usize;
                        assert!(
                            nbr[k] as usize >= rows.end,
                            "crossing pair inside the block"
                        );
                        k
                    } else {
                        assert!((j as usize) < rows.end && nbr[plan.ord_k[q] as usize] == j);
                        plan.ord_k[q] as usize
                    };
                    assert!(rows.contains(&i) && row_of(k) == i);
                    let apart = q >= plan.ord_apart[c];
                    assert_eq!(touching(k, i), !apart, "pair {k} in the wrong part");
                    order.push((apart, k));
                    seen[k] += 1;
                }
                assert!(
                    order.windows(2).all(|w| w[0] < w[1]),
                    "block {c} out of order"
                );
                let inc = &plan.incoming[c];
                let split = plan.incoming_apart[c];
                let key = |e: u32| {
                    let k = plan.ext_k[e as usize] as usize;
                    (!touching(k, row_of(k)), k)
                };
                for (o, &e) in inc.iter().enumerate() {
                    assert!(rows.contains(&(nbr[plan.ext_k[e as usize] as usize] as usize)));
                    assert_eq!(key(e).0, o >= split);
                    received[e as usize] += 1;
                }
                assert!(inc.windows(2).all(|w| key(w[0]) < key(w[1])));
            }
            assert!(
                seen.iter().all(|&s| s == 1),
                "{blocks} blocks: a pair not visited once"
            );
            assert!(
                received.iter().all(|&r| r == 1),
                "{blocks} blocks: crossing not received once"
            );
            assert_eq!(plan.ext_k.is_empty(), blocks == 1);
        }
    }

    /// A well-formed table of 30 rows passes; a partner ≥ n or a row start out of order (in the
    /// vector part or in the tail of the passes) is refused.
    #[test]
    fn verlet_table_check_refuses_malformed_tables() {
        let n = 30;
        let start: Vec<u32> = (0..=n as u32).map(|i| 2 * i).collect();
        let nbr: Vec<u32> = (0..2 * n as u32)
            .map(|k| (k / 2 + 1).min(n as u32 - 1))
            .collect();
        checked_table(&start, &nbr, n);
        for bad in [3, 2 * n - 1] {
            let mut b = nbr.clone();
            b[bad] = n as u32;
            let r = std::panic::catch_unwind(|| checked_table(&start, &b, n));
            assert!(r.is_err(), "partner n at {bad} accepted");
        }
        for bad in [5, n - 1] {
            let mut s = start.clone();
            s[bad] = s[bad + 1] + 1;
            let r = std::panic::catch_unwind(|| checked_table(&s, &nbr, n));
            assert!(r.is_err(), "row start {bad} out of order accepted");
        }
    }
}
