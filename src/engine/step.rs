//! The time step: predict → neighbours if needed → forces → correct.

use super::health::all_finite;
use super::neighbor::{Domain, Neighbors};
use super::plan::Plan;
use super::plates::PlateJob;
use super::pool::busy_pool;
use super::simd::compiled_for;
use crate::model::integrate::{correct_block, correct_predict_block, predict_block, Integrator};
use crate::model::law::{ContactLaw, LawVisitor};
use crate::model::laws::Law;
use crate::model::state::Particles;
use crate::model::wall::{Plates, Sidewalls};
use std::time::Instant;

pub use super::energy::{Energy, Ledger};
pub use super::health::{Trouble, TroubleKind};
pub use super::profile::Profile;

/// A running simulation: particles, plates, the law, the neighbour tables and the clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation<L: ContactLaw = Law> {
    /// Particle state.
    pub(super) p: Particles,
    /// Plate motion.
    pub(super) plates: Plates,
    /// Contact law (one of the registered [`Law`]s unless a concrete [`ContactLaw`] is named).
    pub(super) law: L,
    /// The same law with the plates' constants (`[contact.wall]`; the particles' by default).
    pub(super) wall: L,
    /// Verlet and contact tables.
    pub(super) nb: Neighbors,
    /// Periodic width W, cm.
    pub(super) width: f64,
    /// Gravity g (acting in −y), cm/s².
    pub(super) gravity: f64,
    /// Time step, s.
    pub(super) dt: f64,
    /// Simulation time, s.
    pub(super) time: f64,
    /// Steps taken.
    pub(super) steps: u64,
    /// Vertical force of the bottom plate on the particles in the last step, dyn.
    pub(super) bottom_force: f64,
    /// Vertical force of the top plate on the particles in the last step, dyn (≤ 0).
    pub(super) top_force: f64,
    /// Σ over steps of `bottom_force · dt` since the start, dyn·s (observers difference it).
    pub(super) bottom_impulse: f64,
    /// From this many particles on, the step runs on all rayon threads (same result). Step from
    /// a thread of the pool (`ThreadPool::install`, as `grainbox run` does): from any other
    /// thread each of a step's parallel loops waits for the pool's threads to wake, and at
    /// N = 10⁴ two threads then gained nothing (BENCHMARKS.md, row "Busy-waiting pool").
    pub(super) parallel_min: usize,
    /// From this many particles the pair loop visits the pairs that touched at the last build
    /// first (the parallel loop's plan) and may run on several threads; below, it runs the rows
    /// in table order on one thread, which is faster while the CPU can learn which listed pairs
    /// touch. The order of summation follows this choice (not the thread count): results are
    /// bit-identical for any number of threads either way, but not between the two orders. Not
    /// kept in checkpoints (a restored run takes the default, as `grainbox run` always does).
    pub(super) touching_first_from: usize,
    /// How the parallel pair loop splits the current Verlet table between tasks.
    pub(super) plan: Plan,
    /// The parallel loop's forces of the pairs that cross a block boundary: (F_x, F_y, F_s) on
    /// the first partner, in the plan's order.
    pub(super) ext_buf: Vec<[f64; 3]>,
    /// Each plate candidate's F_y of the last force evaluation, dyn (bottom, top; 0 without
    /// contact): the plates' totals are summed from it in list order.
    pub(super) plate_fy: Vec<f64>,
    /// Renumber the particles spatially every this many Verlet builds (0 = never). Particle
    /// indices then change during the run: code that follows one particle must leave it at 0.
    pub(super) sort_every: u64,
    /// Effective mass m_i m_j/(m_i + m_j) of each Verlet pair, in the table's order, g.
    pub(super) pair_me: Vec<f64>,
    /// Each Verlet pair's periodic image in x, in the table's order: −W, 0 or +W (cm), added to
    /// x_i − x_j in the pair loop. Set at each build from the build's positions; x is wrapped
    /// into [0, W) only at a build, so between builds every pair keeps its image and the loop
    /// needs no minimum-image test (a particle leaves [0, W) by less than the skin meanwhile;
    /// the test cost ≈ 2.5 % of a step at N = 1,000, BENCHMARKS.md, row "Fixed periodic images
    /// between builds"). Edits from outside ([`Simulation::edit_particles`]) rebuild the
    /// table, so every image matches its positions.
    pub(super) pair_shift: Vec<f64>,
    /// Where step time goes, when profiling is switched on (`grainbox run --profile`).
    pub(super) profile: Option<Profile>,
    /// Time integrator.
    pub(super) integrator: Integrator,
    /// Energy bookkeeping (plate work, dissipation), when switched on (`Some`), erg.
    pub(super) ledger: Option<Ledger>,
    /// Largest overlap accepted, as a fraction of the smaller radius, before the step is flagged.
    pub(super) max_overlap: f64,
    /// Largest overlap / smaller radius of the last force evaluation, and — when that exceeds
    /// `max_overlap` — a particle of the contact (for a pair, the smallest first partner at
    /// that ratio), else 0.
    pub(super) worst_overlap: (f64, usize),
    /// Kinetic energy per unit mass (cm²/s²) above which the run counts as blowing up; checked
    /// every 1024 steps.
    pub(super) max_specific_ke: f64,
    /// The first problem found, if any; the simulation keeps stepping, the caller decides.
    pub(super) trouble: Option<Trouble>,
}

/// Default [`Simulation::set_parallel_min`]: from this many particles a step uses every rayon thread.
/// Measured on the 2-core VM, 1 against 2 threads alternating in one process on the same settled,
/// vibrating bed (BENCHMARKS.md, "Two cores"): N = 1,000 0.97×, 2,000 1.2×, 5,000 1.45×,
/// 10,000 1.4–1.5×.
pub const PARALLEL_MIN: usize = 2_000;

/// Default [`Simulation::set_touching_first_from`]. Measured on the 2-core VM, whole `grainbox run`
/// measure phases of the row loop against the plan's visits (with the four lanes), one thread
/// (BENCHMARKS.md, row "Touching pairs first"): N = 100 0.81×, 1,000 0.91×, 3,000 1.21×,
/// 10⁴ ≈ 1.3×.
pub const TOUCHING_FIRST_FROM: usize = 2_000;

impl<L: ContactLaw> Simulation<L> {
    /// Assemble a simulation; the neighbour tables are built immediately.
    pub fn new(
        p: Particles,
        plates: Plates,
        law: L,
        width: f64,
        gravity: f64,
        dt: f64,
        skin: f64,
    ) -> Self {
        let n = p.len();
        let mut sim = Simulation {
            p,
            plates,
            law,
            wall: law,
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
            sidewalls: self.plates.sidewalls.on(),
        }
    }

    /// Force a Verlet rebuild now (contact history is carried over). Every `sort_every`-th
    /// build first renumbers the particles in spatial order.
    pub fn rebuild(&mut self) {
        // The one place x is wrapped into [0, W): each pair's image is then fixed until the next
        // build (`pair_shift`).
        self.wrap_x();
        if self.sort_every > 0 && self.nb.builds % self.sort_every == 0 {
            self.sort_spatially(); // builds the table too
            return;
        }
        self.build_table();
    }

    /// Build the tables from x (already in [0, W)) and y without renumbering the particles.
    pub(super) fn build_table(&mut self) {
        let dom = self.domain();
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
        if !self.nb.left_shear.is_empty() {
            self.nb.left_shear = permute(&self.nb.left_shear);
            self.nb.right_shear = permute(&self.nb.right_shear);
        }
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

    pub(super) fn wrap_x(&mut self) {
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
            self.refresh_table();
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
    pub(super) fn parallel(&self) -> bool {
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
            .map(|(c, ((mut x, mx), (mut y, my), t))| {
                predict_block(x.each_mut().map(|v| &mut **v), mx);
                predict_block(y.each_mut().map(|v| &mut **v), my);
                if let Some((t, mt)) = t {
                    predict_block(t, mt);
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
            .map(|(c, ((mut x, mx), (mut y, my), t))| {
                let r = c * b..c * b + x[0].len();
                let (im, ii) = (&inv_m[r.clone()], &inv_i[r.clone()]);
                let xs = x.each_mut().map(|v| &mut **v);
                let ys = y.each_mut().map(|v| &mut **v);
                let shift2 = if then_predict {
                    correct_predict_block(xs, mx, &fx[r.clone()], im, dt);
                    correct_predict_block(ys, my, &fy[r.clone()], im, dt);
                    if let Some((t, mt)) = t {
                        correct_predict_block(t, mt, &tq[r], ii, dt);
                    }
                    nb.block_shift2(c * b, x[0], y[0], width)
                } else {
                    correct_block(xs, &fx[r.clone()], im, dt);
                    correct_block(ys, &fy[r.clone()], im, dt);
                    if let Some((t, _)) = t {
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

    /// True when some contact can exert a torque ([`ContactLaw::has_friction`]; for
    /// Cundall–Strack μ > 0 and k_s > 0): otherwise the rotation is not integrated at all (ω
    /// stays as it is and θ enters no force).
    pub fn rotates(&self) -> bool {
        self.law.has_friction() || self.wall.has_friction()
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
        self.refresh_table();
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
            let crate::model::integrate::Gear { r, moved } = &mut **q;
            let [r0, r1, r2, ..] = r;
            moved.resize(r0.len(), 0.0);
            for i in 0..r0.len() {
                r1[i] += r2[i];
                r0[i] += r1[i];
            }
            // The drift is the step's increment (docs/physics.md §5.1): the shear history adds
            // the same slip as before, r₁ at the half step.
            moved.copy_from_slice(r1);
        }
        self.lap(&mut clock, 0);
        self.refresh_table();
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

    fn refresh_table(&mut self) {
        if self
            .nb
            .needs_rebuild(&self.p.x.r[0], &self.p.y.r[0], self.width)
        {
            self.rebuild();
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
        let (law, wall) = (self.law, self.wall);
        (self.bottom_force, self.top_force) = law.visit(&wall, Forcing { sim: self, plates });
    }

    /// [`Simulation::forces`] with the law resolved to its concrete type `M` (`wall`: with the
    /// plates' constants): the pair and plate loops monomorphised for it. Returns the plates'
    /// vertical forces (bottom, top), dyn.
    fn forces_with<M: ContactLaw>(&mut self, law: M, wall: M, plates: [PlateJob; 2]) -> (f64, f64) {
        let with_plates = match (
            self.rotates(),
            self.ledger.is_some(),
            law.onset_correction(),
        ) {
            (true, false, false) => self.pair_forces::<M, true, false, false>(law, wall, plates),
            (false, false, false) => self.pair_forces::<M, false, false, false>(law, wall, plates),
            (true, true, false) => self.pair_forces::<M, true, true, false>(law, wall, plates),
            (false, true, false) => self.pair_forces::<M, false, true, false>(law, wall, plates),
            (true, false, true) => self.pair_forces::<M, true, false, true>(law, wall, plates),
            (false, false, true) => self.pair_forces::<M, false, false, true>(law, wall, plates),
            (true, true, true) => self.pair_forces::<M, true, true, true>(law, wall, plates),
            (false, true, true) => self.pair_forces::<M, false, true, true>(law, wall, plates),
        };
        let (bottom, top) = match with_plates {
            Some([bottom, top]) => (bottom, top),
            None => {
                let [b, t] = plates;
                let bottom = self.plate_forces(wall, 1.0, b.y, b.v);
                let top = if self.nb.top.is_empty() {
                    0.0
                } else {
                    self.plate_forces(wall, -1.0, t.y, t.v)
                };
                (bottom, top)
            }
        };
        // The sidewalls last on every path (the blocked loops add the plates inside), so that a
        // disk in a corner sums pair, plate and wall in one order whatever the thread count.
        if self.plates.sidewalls.on() {
            let v = match self.plates.sidewalls {
                Sidewalls::Moving => plates[0].v,
                _ => 0.0,
            };
            self.side_forces(wall, 1.0, 0.0, v);
            self.side_forces(wall, -1.0, self.width, v);
        }
        (bottom, top)
    }

    /// Velocity of particle `i`, cm/s.
    pub fn velocity(&self, i: usize) -> (f64, f64) {
        (self.p.x.rate(i, self.dt), self.p.y.rate(i, self.dt))
    }

    /// Angular velocity of particle `i`, rad/s.
    pub fn spin(&self, i: usize) -> f64 {
        self.p.theta.rate(i, self.dt)
    }
}

/// The force evaluation as work for a concrete law ([`ContactLaw::visit`]).
struct Forcing<'a, L: ContactLaw> {
    sim: &'a mut Simulation<L>,
    plates: [PlateJob; 2],
}

impl<L: ContactLaw> LawVisitor for Forcing<'_, L> {
    type Output = (f64, f64);
    #[inline(always)]
    fn visit<M: ContactLaw>(self, law: &M, wall: &M) -> (f64, f64) {
        self.sim.forces_with(*law, *wall, self.plates)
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

compiled_for! {
    /// Wrap by one period W (cm) every x that left [0, W); true when some x is still outside.
    fn wrap_block(xs: &mut [f64], w: f64) -> bool = wrap_once;
    // The same loop compiled for AVX2, chosen at run time.
    unsafe fn wrap_avx2 for "avx2"
}

/// One block of `size` particles' six orders and increments ([`Gear::moved`](crate::model::integrate::Gear::moved)).
type Block<'a> = ([&'a mut [f64]; 6], &'a mut [f64]);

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

/// Particles per task of the parallel elementwise loops: one block per thread (the blocks never
/// change a result, only who computes it), a multiple of 8 so that vector loops stay aligned.
fn par_block(n: usize) -> usize {
    n.div_ceil(rayon::current_num_threads())
        .next_multiple_of(8)
        .max(8)
}
