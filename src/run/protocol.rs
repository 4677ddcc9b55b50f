//! The paper's protocol (L97 §2): random insertion, relaxation with fixed plates, `y_rest`,
//! warm-up cycles, measured cycles; and the derived numbers `grainbox check` prints.

use crate::engine::step::{Simulation, Trouble, TroubleKind};
use crate::model::contact::Collision;
use crate::model::law::ContactLaw;
use crate::model::rng::Rng;
use crate::model::state::Particles;
use crate::model::wall::Plates;
use crate::run::observe::{
    bed_top, center_of_mass_y, mean_std, species_heights, Bins, FieldValues, Fields, Flow,
    Observer, Sample,
};
use crate::run::snapshot::{frame_steps, Disks, Frame};
use crate::scene::config::{DtRule, RadiusDist, Scene};
use crate::scene::preflight::{insertion_band_height, insertion_height};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// From this many particles on, the protocol renumbers them spatially once they are inserted
/// and then every 16 Verlet builds.
pub const SORT_MIN_PARTICLES: usize = 1000;

/// Lowest centre height of an inserted disk above the plate, in units of its radius.
const INSERTION_FLOOR: f64 = 1.5;

/// Draw `n` radii from the truncated Gaussian (draws outside [min, max] are redrawn).
pub fn draw_radii(rng: &mut Rng, r: &RadiusDist, n: usize) -> Vec<f64> {
    (0..n)
        .map(|_| rng.truncated_normal(r.mean, r.std, r.min, r.max))
        .collect()
}

/// Why the protocol stopped early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Random insertion found no free place.
    #[error("{}: the bed cannot be inserted: no free place for disk {index} after {tries} tries in a band {band:.3} cm tall", if *.mixture { format!("particles.species ({count} disks)") } else { format!("particles.count = {count}") })]
    Insertion {
        /// N requested.
        count: usize,
        /// The disks are a mixture's (`[[particles.species]]`), counted by their species.
        mixture: bool,
        /// Disk that could not be placed.
        index: usize,
        /// Attempts made for it.
        tries: usize,
        /// Band height, cm.
        band: f64,
    },
    /// A poured bed ([`pour`]) did not come to rest below the lid.
    #[error("box.height = {height} cm: {}", pour_failure(*.top, *.clearance, *.at_rest, *.steps))]
    Pour {
        /// The lid's height, cm.
        height: f64,
        /// The bed's highest point above the bottom plate at the end, cm.
        top: f64,
        /// The room the bed must leave below the lid (one largest radius), cm.
        clearance: f64,
        /// Whether the bed was at rest (above the lid) when the pour gave up.
        at_rest: bool,
        /// Steps poured.
        steps: u64,
    },
    /// The scene's `run.dt = "auto"` has not been chosen (`study::timestep::resolve`).
    #[error("run.dt = \"auto\": the step must be chosen before the run is built")]
    StepNotChosen,
    /// The engine's health check stopped the run.
    #[error("numerical trouble: {0}")]
    Trouble(String),
    /// The output sink failed (disk full, unwritable file, ...).
    #[error("output: {0}")]
    Output(String),
    /// A checkpoint could not be written.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// Asked to stop (e.g. by SIGINT or SIGTERM); the state was checkpointed if a checkpoint
    /// writer was given.
    #[error("interrupted at step {step} (t = {time:.6} s, {} phase)", phase.name())]
    Interrupted {
        /// Steps taken when it stopped.
        step: u64,
        /// Simulation time, s.
        time: f64,
        /// Phase it was in.
        phase: Phase,
        /// Whether the state went to a checkpoint.
        checkpointed: bool,
    },
}

/// [`RunError::Pour`]'s explanation.
fn pour_failure(top: f64, clearance: f64, at_rest: bool, steps: u64) -> String {
    if at_rest {
        format!(
            "the poured bed comes to rest with its top at {top:.4} cm above the bottom plate, \
             above the lid less one largest radius ({clearance} cm); raise box.height above {:.4} cm",
            top + clearance
        )
    } else {
        format!("the poured bed is not at rest after {steps} steps (its top at {top:.4} cm above the bottom plate); raise box.height")
    }
}

/// The error for the engine's health check, with a suggestion for the user.
fn healthy(scene: &Scene, sim: &Simulation) -> Result<(), RunError> {
    match &sim.trouble() {
        None => Ok(()),
        Some(t) => Err(RunError::Trouble(describe(scene, t))),
    }
}

/// One line: step, time, particle, what went wrong, and what to change.
pub fn describe(scene: &Scene, t: &Trouble) -> String {
    let d = derive(scene);
    let what = match t.kind {
        TroubleKind::NotFinite => format!(
            "particle {} has a non-finite position or velocity",
            t.particle
        ),
        TroubleKind::Overlap => format!(
            "particle {} overlaps by {:.2} of a radius (limit run.max_overlap = {})",
            t.particle, t.value, scene.run.max_overlap
        ),
        TroubleKind::RunawayEnergy => format!(
            "kinetic energy per mass {:.3e} cm^2/s^2 is beyond anything the drive can supply",
            t.value
        ),
    };
    let hint = if d.steps_per_contact_min < 20.0 {
        format!(
            "run.dt = {:e} s is above t_c/20 = {:.3e} s of the shortest contact of the smallest disks: lower run.dt",
            scene.run.dt,
            d.contact_time_min / 20.0,
        )
    } else if sim_driving(t, scene) {
        format!(
            "t_c/dt = {:.0} is resolved; a larger contact.k_n (overlaps) or a gentler drive may help",
            d.steps_per_contact_min
        )
    } else {
        format!(
            "t_c/dt = {:.0} is resolved and the plates were still fixed: a larger contact.k_n \
             (overlaps on landing) or a lower insertion may help",
            d.steps_per_contact_min
        )
    };
    format!("step {} (t = {:.6} s): {what}; {hint}", t.step, t.time)
}

/// Whether the trouble happened after the relaxation, i.e. with the plates moving.
fn sim_driving(t: &Trouble, scene: &Scene) -> bool {
    t.step > scene.run.relax_steps
}

/// Insert N disks at random non-overlapping positions in the band above the bottom plate.
pub fn insert(scene: &Scene, rng: &mut Rng) -> Result<Particles, RunError> {
    let n = scene.particles.count;
    let rd = &scene.particles.radius;
    let w = scene.geometry.width;
    let (radii, density) = scene.particles.draw(rng, usize::MAX);
    let band = insertion_band_height(n, rd, w);
    let walls = scene.geometry.sidewalls.on();
    let y_lo = INSERTION_FLOOR * rd.max + scene.drive.amplitude;
    // A grid of cells one max-diameter wide: overlap checks look at 3×3 cells only.
    let cell = 2.0 * rd.max;
    let nx = ((w / cell).floor() as usize).max(1);
    let ny = ((band / cell).ceil() as usize).max(1) + 1;
    let cw = w / nx as f64;
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
    let (mut xs, mut ys) = (vec![f64::NAN; n], vec![f64::NAN; n]);
    // A mixture places its largest disks first, while the band is emptiest (the disks keep
    // their numbers, species by species); one kind places them in order.
    let mut order: Vec<usize> = (0..n).collect();
    if !scene.particles.species.is_empty() {
        order.sort_by(|&i, &j| radii[j].total_cmp(&radii[i]));
    }
    const TRIES: usize = 10_000;
    for &i in &order {
        let a = radii[i];
        let mut placed = false;
        for _ in 0..TRIES {
            // Between sidewalls a disk lies wholly inside [0, W]; the periodic box wraps.
            let x = if walls {
                a + rng.uniform() * (w - 2.0 * a)
            } else {
                rng.uniform() * w
            };
            let y = y_lo + rng.uniform() * band;
            let cx = ((x / cw) as usize).min(nx - 1);
            let cy = (((y - y_lo) / cell) as usize).min(ny - 1);
            let mut free = true;
            'search: for oy in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                for ox in [cx + nx - 1, cx, cx + 1] {
                    for &j in &grid[oy * nx + ox % nx] {
                        let j = j as usize;
                        let dx = if walls {
                            x - xs[j]
                        } else {
                            crate::engine::neighbor::min_image(x - xs[j], w)
                        };
                        let dy = y - ys[j];
                        let s = a + radii[j];
                        if dx * dx + dy * dy < s * s {
                            free = false;
                            break 'search;
                        }
                    }
                }
            }
            if free {
                grid[cy * nx + cx].push(i as u32);
                xs[i] = x;
                ys[i] = y;
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(RunError::Insertion {
                count: n,
                mixture: !scene.particles.species.is_empty(),
                index: i,
                tries: TRIES,
                band,
            });
        }
    }
    Ok(Particles::disks_of(&density, radii, &xs, &ys, scene.run.dt))
}

/// The disks of an initial state (`particles.initial`, or a poured bed's state), with their
/// velocities and spins; the accelerations start at 0, as after an insertion. Row k is disk k
/// as created, so a mixture's disks keep their species' densities.
pub fn from_state(scene: &Scene, s: &crate::scene::initial::State) -> Particles {
    let dt = scene.run.dt;
    let kinds = &scene.particles;
    let density: Vec<f64> = (0..s.len() as u32)
        .map(|k| match kinds.species.get(kinds.species_of(k)) {
            Some(sp) => sp.density,
            None => kinds.density,
        })
        .collect();
    let mut p = Particles::disks_of(&density, s.radius.clone(), &s.x, &s.y, dt);
    for i in 0..s.len() {
        p.set_motion(i, s.vx[i], s.vy[i], s.omega[i], 0.0, 0.0, dt);
    }
    p
}

/// The state of `sim` as CSV rows in the particles' original order (`Particles::id`), x wrapped
/// into [0, W): the columns of `particles.initial`.
pub fn final_state(sim: &Simulation) -> crate::scene::initial::State {
    let f = Frame::take(sim);
    let n = f.len();
    crate::scene::initial::State {
        x: f.x,
        y: f.y,
        radius: Disks::of(sim).radius,
        vx: f.vx,
        vy: f.vy,
        omega: f.omega,
        line: vec![0; n],
    }
}

/// Build the simulation of a scene: insertion with the scene's seed (or the initial state), plates fixed; from
/// [`SORT_MIN_PARTICLES`] on, the particles numbered in spatial order.
pub fn build(scene: &Scene) -> Result<Simulation, RunError> {
    build_with(scene, &mut Silent, None)
}

/// [`build`], reporting a pour (a lid below the insertion band, [`pour`]) to `progress`; a pour
/// stops with [`RunError::Interrupted`] (nothing checkpointed) once `stop` is set.
pub fn build_with(
    scene: &Scene,
    progress: &mut dyn Progress,
    stop: Option<&AtomicBool>,
) -> Result<Simulation, RunError> {
    if scene.run.dt_rule == DtRule::Auto {
        return Err(RunError::StepNotChosen);
    }
    let p = match &scene.particles.initial {
        Some(state) => from_state(scene, state),
        None => {
            let p = insert(scene, &mut Rng::new(scene.run.seed))?;
            if poured(scene) {
                pour(scene, p, progress, stop)?
            } else {
                p
            }
        }
    };
    let mut sim = assemble(scene, p);
    // The insertion order is random in space: renumber now, not at the 16th build. (Until then,
    // at N = 10⁴ on two threads, ≈ 1,450 pairs per build crossed the blocks' boundary, ≈ 10
    // after it, and those 16 builds span 24 % of a 20,000-step relaxation: BENCHMARKS.md,
    // row "Spatial renumbering".)
    if sim.sort_every() > 0 {
        sim.sort_spatially();
    }
    Ok(sim)
}

/// Whether the scene's bed is poured: its lid lies below the height the random insertion
/// needs ([`insertion_height`]; no initial state).
pub fn poured(scene: &Scene) -> bool {
    let (n, r, w) = (
        scene.particles.count,
        &scene.particles.radius,
        scene.geometry.width,
    );
    scene.particles.initial.is_none()
        && insertion_height(n, r, w, scene.drive.amplitude) >= scene.geometry.height
}

/// Longest pour, in fall times from the top of the insertion band: the paper's bed comes to rest
/// in about two (docs/physics.md §21); twenty times that allows for livelier disks.
const POUR_FALLS: u32 = 40;

/// Steps between the pour's checks of the bed.
const POUR_CHECK_EVERY: u64 = 1_000;

/// A bed for a lid below the insertion band: the inserted disks `p` fall, plates fixed, in the
/// scene's box with its lid raised above the band, until the bed lies below the scene's lid with
/// one largest radius to spare and no disk can rise by more than a mean radius (v² < 2 g ā);
/// the lid then closes at `box.height` and the relaxation starts from this state (positions,
/// velocities and spins; shear springs and accelerations start at zero, as after an insertion).
/// As an experimenter fills a box and closes it. [`RunError::Pour`] if the bed is not at rest
/// below the lid after 40 fall times.
pub fn pour(
    scene: &Scene,
    p: Particles,
    progress: &mut dyn Progress,
    stop: Option<&AtomicBool>,
) -> Result<Particles, RunError> {
    let (n, r, w, a) = (
        scene.particles.count,
        &scene.particles.radius,
        scene.geometry.width,
        scene.drive.amplitude,
    );
    let raised = insertion_height(n, r, w, a);
    let mut sim = assemble_in(scene, p, raised);
    if sim.sort_every() > 0 {
        sim.sort_spatially();
    }
    let g = scene.geometry.gravity;
    let fall = (2.0 * raised / g).sqrt();
    // (Validation refuses a poured scene without gravity: nothing would fall.)
    let fall_steps = (fall / scene.run.dt).ceil() as u64;
    let most = (POUR_FALLS as u64)
        .saturating_mul(fall_steps)
        .max(POUR_CHECK_EVERY);
    let mut rest_since = None;
    let lid = sim.plates().bottom(0.0).0 + scene.geometry.height - r.max;
    let v2_rest = 2.0 * g * r.mean;
    progress.phase(Phase::Pour, most);
    loop {
        sim.advance(POUR_CHECK_EVERY);
        if let Some(t) = sim.trouble() {
            // The pour's own clock, the plates fixed: the relaxation's hint, its step named.
            let text = describe(scene, &Trouble { step: 0, ..t });
            let rest = text.split_once("): ").map_or(text.as_str(), |(_, r)| r);
            return Err(RunError::Trouble(format!(
                "while pouring the bed, pour step {} (t = {:.6} s): {rest}",
                t.step, t.time
            )));
        }
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            return Err(RunError::Interrupted {
                step: sim.steps(),
                time: sim.time(),
                phase: Phase::Pour,
                checkpointed: false,
            });
        }
        progress.advance(sim.steps().min(most));
        let fastest = (0..sim.particles().len())
            .map(|i| {
                let (vx, vy) = sim.velocity(i);
                vx * vx + vy * vy
            })
            .fold(0.0, f64::max);
        let top = bed_top(&sim);
        let still = fastest < v2_rest;
        // At least one fall time: a disk not yet fallen by ā also moves slower than v_rest.
        if still && top < lid && sim.steps() >= fall_steps {
            return Ok(from_state(scene, &final_state(&sim)));
        }
        // A bed at rest above the lid compacts no further by much: two more fall times.
        let since = *rest_since.get_or_insert(sim.steps());
        if !still {
            rest_since = None;
        }
        if sim.steps() >= most || (still && sim.steps() - since >= fall_steps.saturating_mul(2)) {
            return Err(RunError::Pour {
                height: scene.geometry.height,
                top: top - sim.plates().bottom(0.0).0,
                clearance: r.max,
                at_rest: still,
                steps: sim.steps(),
            });
        }
    }
}

/// The simulation of a scene around given particles: the scene's law, plates (fixed), geometry,
/// integrator and limits; the neighbour tables built from the particles' positions.
pub fn assemble(scene: &Scene, p: Particles) -> Simulation {
    assemble_in(scene, p, scene.geometry.height)
}

/// [`assemble`] with the lid at `height` (cm) above the bottom plate instead of `box.height`.
fn assemble_in(scene: &Scene, p: Particles, height: f64) -> Simulation {
    assert!(
        scene.run.dt_rule != DtRule::Auto,
        "run.dt = \"auto\" must be chosen before a simulation is assembled"
    );
    let mut sim = Simulation::new(
        p,
        Plates {
            height,
            ..plates(scene)
        },
        scene.law,
        scene.geometry.width,
        scene.geometry.gravity,
        scene.run.dt,
        scene.run.skin,
    );
    sim.set_wall(scene.wall_law);
    sim.set_integrator(scene.run.integrator);
    // Large beds: keep memory order close to spatial order (measured: see BENCHMARKS.md).
    if scene.particles.count >= SORT_MIN_PARTICLES {
        sim.set_sort_every(16);
    }
    sim.set_max_overlap(scene.run.max_overlap);
    // Runaway bound: a disk launched at 10× the plate speed from the bed's top, with a wide
    // margin; healthy runs stay orders of magnitude below.
    let v_w = scene.drive.peak_velocity();
    let band = insertion_band_height(
        scene.particles.count,
        &scene.particles.radius,
        scene.geometry.width,
    );
    // An initial state brings its own kinetic energy: the fastest disk's v² + (aω)², the same
    // margin.
    let v0_2 = scene.particles.initial.as_ref().map_or(0.0, |s| {
        (0..s.len())
            .map(|i| s.vx[i].powi(2) + s.vy[i].powi(2) + (s.radius[i] * s.omega[i]).powi(2))
            .fold(0.0, f64::max)
    });
    sim.set_max_specific_ke(
        100.0
            * (100.0 * (v_w * v_w + v0_2)
                + 2.0 * scene.geometry.gravity * (band + scene.geometry.height.min(1e3))),
    );
    sim
}

/// The scene's plates, not yet driven.
pub fn plates(scene: &Scene) -> Plates {
    Plates {
        sidewalls: scene.geometry.sidewalls,
        ..Plates::new(
            scene.drive.waveform,
            std::f64::consts::TAU * scene.drive.frequency,
            scene.geometry.height,
        )
    }
}

/// The protocol's phases, for progress reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Before the run: the bed is poured under a raised lid ([`pour`]), plates fixed.
    Pour,
    /// Plates fixed, the bed settles.
    Relax,
    /// Plates vibrate; nothing is recorded.
    Warmup,
    /// Plates vibrate; samples and fields are recorded.
    Measure,
}

impl Phase {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Pour => "pour",
            Phase::Relax => "relax",
            Phase::Warmup => "warm-up",
            Phase::Measure => "measure",
        }
    }
}

/// Where the protocol reports what it does; the CLI draws a progress bar from it.
pub trait Progress {
    /// A phase begins; `total` units (steps while relaxing, cycles while vibrating).
    fn phase(&mut self, phase: Phase, total: u64);
    /// `done` units of the current phase are finished.
    fn advance(&mut self, done: u64);
}

/// No progress output.
pub struct Silent;

impl Progress for Silent {
    fn phase(&mut self, _: Phase, _: u64) {}
    fn advance(&mut self, _: u64) {}
}

/// Receives the measurements as they are made (the HDF5 writer is one).
pub trait Sink {
    /// Relaxation is over: the rest height and the field grid are known.
    fn start(&mut self, y_rest: f64, bins: &Bins, phase_bins: usize) -> Result<(), String>;
    /// One cycle's samples, in time order.
    fn samples(&mut self, block: &[Sample]) -> Result<(), String>;
    /// The species' heights above the plate (cm) at the samples of the next [`Sink::samples`]
    /// block, one row per sample of one value per species; called just before it, and only for
    /// a mixture (`[[particles.species]]`).
    fn heights(&mut self, _block: &[f64]) -> Result<(), String> {
        Ok(())
    }
    /// Particle snapshots in time order (`output.snapshot_*`; never called without them), with
    /// the disks' radii and masses; the first call comes after [`Sink::start`].
    fn frames(&mut self, disks: &Disks, block: &[Frame]) -> Result<(), String>;
}

/// A sink that keeps everything in memory.
#[derive(Debug, Default, Clone)]
pub struct Memory {
    /// All samples.
    pub samples: Vec<Sample>,
    /// The species' heights at every sample (cm; row-major, one value per species).
    pub heights: Vec<f64>,
    /// All frames.
    pub frames: Vec<Frame>,
}

impl Sink for Memory {
    fn start(&mut self, _: f64, _: &Bins, _: usize) -> Result<(), String> {
        Ok(())
    }
    fn samples(&mut self, block: &[Sample]) -> Result<(), String> {
        self.samples.extend_from_slice(block);
        Ok(())
    }
    fn heights(&mut self, block: &[f64]) -> Result<(), String> {
        self.heights.extend_from_slice(block);
        Ok(())
    }
    fn frames(&mut self, _: &Disks, block: &[Frame]) -> Result<(), String> {
        self.frames.extend_from_slice(block);
        Ok(())
    }
}

/// Mean and fluctuation of each series over the measured samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// (name, mean, std) for y_exp, v_y, tau, p_o, p_o_inst.
    pub stats: Vec<(&'static str, f64, f64)>,
    /// Rest centre-of-mass height, cm.
    pub y_rest: f64,
    /// Total particle mass M, g.
    pub total_mass: f64,
    /// M g / W, dyn/cm.
    pub weight_per_width: f64,
    /// Γ = A ω² / g.
    pub gamma: f64,
}

/// Everything a finished run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// All measured samples.
    pub samples: Vec<Sample>,
    /// Each species' height above the plate at every sample, cm (row-major, one value per
    /// species; empty without species).
    pub heights: Vec<f64>,
    /// All snapshots (`output.snapshot_*`).
    pub frames: Vec<Frame>,
    /// Field accumulators.
    pub fields: Fields,
    /// Derived field values.
    pub field_values: FieldValues,
    /// Summary statistics.
    pub summary: Summary,
    /// Steps taken in all.
    pub steps: u64,
    /// Wall-clock seconds spent sampling and handing samples to the sink, s.
    pub observe_seconds: f64,
    /// Steps and wall-clock seconds of each phase (relax, warm-up, measure).
    pub phases: [PhaseTime; 3],
    /// The final state.
    pub sim: Simulation,
}

impl Outcome {
    /// Where a profiled run's time went (`--profile`): each section of the step, then the
    /// observers and output, with its seconds; `None` when the run was not profiled.
    pub fn time_by_section(&self) -> Option<Vec<(&'static str, f64)>> {
        let p = self.sim.profile()?;
        let mut parts: Vec<(&'static str, f64)> = crate::engine::step::Profile::SECTIONS
            .iter()
            .copied()
            .zip(p.seconds)
            .collect();
        parts.push(("observe+output", self.observe_seconds));
        Some(parts)
    }
}

/// Steps and wall time of one protocol phase.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTime {
    /// Steps taken in the phase.
    pub steps: u64,
    /// Wall-clock time, s.
    pub seconds: f64,
}

/// Summary of a measured series.
pub fn summarize(scene: &Scene, sim: &Simulation, y_rest: f64, samples: &[Sample]) -> Summary {
    let col = |f: fn(&Sample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
    let mut stats = Vec::new();
    for (name, f) in [
        ("y_exp", (|s: &Sample| s.y_exp) as fn(&Sample) -> f64),
        ("v_y", |s| s.v_y),
        ("tau", |s| s.tau),
        ("p_o", |s| s.p_o),
        ("p_o_inst", |s| s.p_o_inst),
    ] {
        let (m, sd) = mean_std(&col(f));
        stats.push((name, m, sd));
    }
    let total_mass = sim.particles().total_mass();
    Summary {
        stats,
        y_rest,
        total_mass,
        weight_per_width: total_mass * scene.geometry.gravity / scene.geometry.width,
        gamma: derived_gamma(scene),
    }
}

fn derived_gamma(scene: &Scene) -> f64 {
    if scene.geometry.gravity > 0.0 {
        scene.drive.peak_acceleration() / scene.geometry.gravity
    } else {
        f64::INFINITY
    }
}

/// Step indices (counted from the drive start) at which the measured samples are taken: sample k
/// is the step nearest to t = (warm-up + (k+1)/S) periods.
pub fn sample_steps(scene: &Scene) -> impl Iterator<Item = u64> + '_ {
    let period = 1.0 / scene.drive.frequency;
    let s = scene.run.samples_per_cycle;
    let total = scene.run.measure_cycles * s;
    let dt = scene.run.dt;
    let w = scene.run.warmup_cycles as f64;
    (0..total).map(move |k| ((w + (k + 1) as f64 / s as f64) * period / dt).round() as u64)
}

/// Where a run stands between two steps: everything needed to continue it bit for bit (a
/// checkpoint is this, written to disk). The insertion RNG is not part of it: insertion is the
/// only consumer of random numbers, and it is over before the first step.
#[derive(Debug, Clone, PartialEq)]
pub struct RunState {
    /// The simulation.
    pub sim: Simulation,
    /// Rest height y_rest (cm) and the field grid, fixed at the end of relaxation.
    pub rest: Option<(f64, Bins)>,
    /// The measuring observer, from the end of the warm-up on.
    pub observer: Option<Observer>,
    /// Every sample measured so far.
    pub samples: Vec<Sample>,
    /// Each species' height above the plate at every sample so far, cm (`samples.len()` rows of
    /// one value per species, row-major; empty without species).
    pub heights: Vec<f64>,
    /// Every snapshot taken so far.
    pub frames: Vec<Frame>,
    /// Wall-clock seconds spent in each phase (relax, warm-up, measure) so far, s.
    pub phase_seconds: [f64; 3],
    /// Wall-clock seconds spent sampling and handing samples to the sink so far, s.
    pub observe_seconds: f64,
}

impl RunState {
    /// The state of a freshly [`build`]-ed simulation, before its first step.
    pub fn fresh(sim: Simulation) -> RunState {
        RunState {
            sim,
            rest: None,
            observer: None,
            samples: Vec::new(),
            heights: Vec::new(),
            frames: Vec::new(),
            phase_seconds: [0.0; 3],
            observe_seconds: 0.0,
        }
    }

    /// The protocol phase the next step belongs to.
    pub fn phase(&self, scene: &Scene) -> Phase {
        if self.sim.steps() < scene.run.relax_steps {
            Phase::Relax
        } else if self.observer.is_none() && self.sim.steps() < warmup_end(scene) {
            Phase::Warmup
        } else {
            Phase::Measure
        }
    }
}

/// Called with the complete run state at each checkpoint moment; an `Err` stops the run.
pub type CheckpointFn<'a> = dyn FnMut(&RunState) -> Result<(), String> + 'a;

/// What the caller asks of a run between steps: when to checkpoint, when to stop.
#[derive(Default)]
pub struct Control<'a> {
    /// Once set (by a signal handler, say), the run checkpoints at the next batch boundary (at
    /// most [`BATCH`] steps later) and returns [`RunError::Interrupted`].
    pub stop: Option<&'a AtomicBool>,
    /// Receives the state at checkpoint moments (periodic, and on stop).
    pub checkpoint: Option<&'a mut CheckpointFn<'a>>,
    /// Periodic checkpoints every this many steps (counted from step 0); `None`: by wall time.
    pub every_steps: Option<u64>,
    /// Periodic checkpoints after this much wall time since the last one, s (when
    /// `every_steps` is `None`).
    pub every_seconds: f64,
}

impl<'a> Control<'a> {
    /// No checkpoints, no stopping.
    pub fn none() -> Control<'a> {
        Control {
            every_seconds: f64::INFINITY,
            ..Default::default()
        }
    }

    /// The scene's checkpoint cadence (`run.checkpoint_every` cycles, or every
    /// `run.checkpoint_minutes` of wall time), delivering states to `checkpoint`.
    pub fn for_scene(
        scene: &Scene,
        stop: Option<&'a AtomicBool>,
        checkpoint: &'a mut CheckpointFn<'a>,
    ) -> Control<'a> {
        let cycle = 1.0 / (scene.drive.frequency * scene.run.dt);
        let every = scene.run.checkpoint_every;
        Control {
            stop,
            checkpoint: Some(checkpoint),
            every_steps: (every > 0).then(|| ((every as f64 * cycle).round() as u64).max(1)),
            every_seconds: scene.run.checkpoint_minutes * 60.0,
        }
    }
}

/// The longest batch of steps [`Simulation::advance`] takes between two looks of the protocol
/// (stop requests, checkpoints), steps; a divisor of 1,024 so that the wall-time checkpoint test
/// at every 1,024th step still sees that step.
pub const BATCH: u64 = 256;

/// Applies a [`Control`] between steps and keeps the wall-clock accounts.
struct Gate<'c, 'a> {
    ctl: &'c mut Control<'a>,
    since_checkpoint: Instant,
    phase_clock: Instant,
}

impl Gate<'_, '_> {
    /// Charge the wall time since the last call to phase `k`.
    fn account(&mut self, st: &mut RunState, k: usize) {
        st.phase_seconds[k] += self.phase_clock.elapsed().as_secs_f64();
        self.phase_clock = Instant::now();
    }

    /// Steps to take from step `now` before the run looks at the state again: up to `to` (the
    /// next sample or the phase's end), ending on every multiple of [`BATCH`] steps (so a stop
    /// request waits at most that long) and of the checkpoint interval. Within a batch the
    /// simulation fuses each corrector with the next predictor ([`Simulation::advance`]).
    fn batch(&self, now: u64, to: u64) -> u64 {
        let next = |every: u64| (now / every + 1) * every;
        let mut end = to.min(next(BATCH));
        if let Some(n) = self.ctl.every_steps {
            end = end.min(next(n));
        }
        end.saturating_sub(now).max(1)
    }

    /// After each batch of steps of phase `k`: checkpoint if due, stop if asked.
    #[inline]
    fn between(&mut self, st: &mut RunState, k: usize) -> Result<(), RunError> {
        let steps = st.sim.steps();
        let stop = self.ctl.stop.is_some_and(|s| s.load(Ordering::Relaxed));
        let due = self.ctl.checkpoint.is_some()
            && match self.ctl.every_steps {
                Some(n) => steps % n == 0,
                None => {
                    steps % 1024 == 0
                        && self.since_checkpoint.elapsed().as_secs_f64() >= self.ctl.every_seconds
                }
            };
        if stop || due {
            self.account(st, k);
            if let Some(save) = self.ctl.checkpoint.as_mut() {
                save(st).map_err(RunError::Checkpoint)?;
            }
            self.since_checkpoint = Instant::now();
            if stop {
                return Err(RunError::Interrupted {
                    step: steps,
                    time: st.sim.time(),
                    phase: PHASES[k],
                    checkpointed: self.ctl.checkpoint.is_some(),
                });
            }
        }
        Ok(())
    }
}

const PHASES: [Phase; 3] = [Phase::Relax, Phase::Warmup, Phase::Measure];

/// Step at which the warm-up ends and measuring begins.
pub fn warmup_end(scene: &Scene) -> u64 {
    let steps_per_cycle = 1.0 / (scene.drive.frequency * scene.run.dt);
    scene.run.relax_steps + (scene.run.warmup_cycles as f64 * steps_per_cycle).round() as u64
}

/// Run the whole protocol on a freshly [`build`]-ed simulation, feeding `sink` one cycle of
/// samples at a time.
pub fn run(
    scene: &Scene,
    sim: Simulation,
    sink: &mut dyn Sink,
    progress: &mut dyn Progress,
) -> Result<Outcome, RunError> {
    run_from(
        scene,
        RunState::fresh(sim),
        sink,
        progress,
        &mut Control::none(),
    )
}

/// Run the protocol from `st` (fresh, or read back from a checkpoint) to its end. A resumed run
/// first hands the sink the rest height and every sample measured before the checkpoint, so the
/// sink ends up with exactly what an uninterrupted run gives it.
pub fn run_from(
    scene: &Scene,
    mut st: RunState,
    sink: &mut dyn Sink,
    progress: &mut dyn Progress,
    ctl: &mut Control,
) -> Result<Outcome, RunError> {
    let relax = scene.run.relax_steps;
    let warm_end = warmup_end(scene);
    let steps_per_cycle = 1.0 / (scene.drive.frequency * scene.run.dt);
    let spc = scene.run.samples_per_cycle as usize;
    // A mixture's species heights: `kinds` values a sample.
    let kinds = scene.particles.species.len();
    let mixture = kinds > 0;
    let mut gate = Gate {
        ctl,
        since_checkpoint: Instant::now(),
        phase_clock: Instant::now(),
    };
    // The steps of the snapshots still to take.
    let shots = frame_steps(scene);
    let disks = (!shots.is_empty()).then(|| Disks::of(&st.sim));
    // The next frame's step (u64::MAX: none left).
    let next_shot = |st: &RunState| shots.get(st.frames.len()).copied().unwrap_or(u64::MAX);
    // Take the frames due at this step and hand them to the sink.
    let shoot = |st: &mut RunState, sink: &mut dyn Sink| -> Result<(), RunError> {
        let from = st.frames.len();
        while next_shot(st) == st.sim.steps() {
            st.frames.push(Frame::take(&st.sim));
        }
        match &disks {
            Some(d) if st.frames.len() > from => {
                sink.frames(d, &st.frames[from..]).map_err(RunError::Output)
            }
            _ => Ok(()),
        }
    };
    if let Some((y_rest, bins)) = &st.rest {
        sink.start(*y_rest, bins, scene.output.phase_bins)
            .map_err(RunError::Output)?;
        if !st.samples.is_empty() {
            if mixture {
                sink.heights(&st.heights).map_err(RunError::Output)?;
            }
            sink.samples(&st.samples).map_err(RunError::Output)?;
        }
        if let (Some(d), false) = (&disks, st.frames.is_empty()) {
            sink.frames(d, &st.frames).map_err(RunError::Output)?;
        }
    }

    if st.sim.steps() < relax {
        progress.phase(Phase::Relax, relax);
        while st.sim.steps() < relax {
            st.sim.advance(gate.batch(st.sim.steps(), relax));
            healthy(scene, &st.sim)?;
            progress.advance(st.sim.steps());
            gate.between(&mut st, 0)?;
        }
        progress.advance(relax);
        gate.account(&mut st, 0);
    }
    if st.rest.is_none() {
        let y_rest = center_of_mass_y(&st.sim);
        let y_max = scene
            .output
            .y_max
            .unwrap_or_else(|| 2.0 * bed_top(&st.sim).max(scene.particles.radius.max));
        let bins = Bins::new(-scene.drive.amplitude, y_max, scene.output.y_bins);
        sink.start(y_rest, &bins, scene.output.phase_bins)
            .map_err(RunError::Output)?;
        st.rest = Some((y_rest, bins));
    }
    if st.sim.plates().drive_start.is_none() {
        st.sim.start_drive();
    }
    // The relaxed packing, as the drive starts.
    shoot(&mut st, sink)?;

    if st.observer.is_none() {
        progress.phase(Phase::Warmup, scene.run.warmup_cycles);
        let cycles = |steps: u64| ((steps - relax) as f64 / steps_per_cycle) as u64;
        progress.advance(cycles(st.sim.steps()));
        while st.sim.steps() < warm_end {
            let to = warm_end.min(next_shot(&st));
            st.sim.advance(gate.batch(st.sim.steps(), to));
            healthy(scene, &st.sim)?;
            shoot(&mut st, sink)?;
            progress.advance(cycles(st.sim.steps()));
            gate.between(&mut st, 1)?;
        }
        gate.account(&mut st, 1);
        let (y_rest, bins) = st.rest.clone().expect("set above");
        let mut observer = Observer::new(&st.sim, y_rest, bins, scene.output.phase_bins);
        if scene.output.x_bins > 0 {
            let rows = observer.fields.bins.n;
            let width = scene.geometry.width;
            observer.fields.flow = Some(Flow::new(scene.output.x_bins, width, rows));
        }
        st.observer = Some(observer);
    }

    progress.phase(Phase::Measure, scene.run.measure_cycles);
    progress.advance((st.samples.len() / spc) as u64);
    let targets: Vec<u64> = sample_steps(scene).map(|k| relax + k).collect();
    st.samples.reserve(targets.len() - st.samples.len());
    // Samples up to `flushed` are with the sink; the rest wait for their cycle to complete.
    let mut flushed = st.samples.len();
    while st.samples.len() < targets.len() {
        let target = targets[st.samples.len()];
        while st.sim.steps() < target {
            let to = target.min(next_shot(&st));
            st.sim.advance(gate.batch(st.sim.steps(), to));
            if let Err(e) = healthy(scene, &st.sim)
                .and_then(|_| shoot(&mut st, sink))
                .and_then(|_| gate.between(&mut st, 2))
            {
                // Keep what was measured up to here; the sink marks nothing complete.
                if flushed < st.samples.len() {
                    if mixture {
                        let _ = sink.heights(&st.heights[flushed * kinds..]);
                    }
                    let _ = sink.samples(&st.samples[flushed..]);
                }
                return Err(e);
            }
        }
        let t_obs = Instant::now();
        let obs = st.observer.as_mut().expect("created after the warm-up");
        let sample = obs.sample(&st.sim);
        st.samples.push(sample);
        species_heights(&st.sim, &scene.particles, &mut st.heights);
        if st.samples.len() % spc == 0 || st.samples.len() == targets.len() {
            if mixture {
                sink.heights(&st.heights[flushed * kinds..])
                    .map_err(RunError::Output)?;
            }
            sink.samples(&st.samples[flushed..])
                .map_err(RunError::Output)?;
            flushed = st.samples.len();
            progress.advance((st.samples.len() / spc) as u64);
        }
        st.observe_seconds += t_obs.elapsed().as_secs_f64();
    }
    gate.account(&mut st, 2);

    let sim = st.sim;
    let (y_rest, _) = st.rest.expect("set above");
    let fields = st.observer.expect("created after the warm-up").fields;
    let summary = summarize(scene, &sim, y_rest, &st.samples);
    let field_values = fields.values(scene.geometry.width);
    let phase_steps = [relax, warm_end - relax, sim.steps() - warm_end];
    let phases = std::array::from_fn(|k| PhaseTime {
        steps: phase_steps[k],
        seconds: st.phase_seconds[k],
    });
    Ok(Outcome {
        samples: st.samples,
        heights: st.heights,
        frames: st.frames,
        fields,
        field_values,
        summary,
        steps: sim.steps(),
        phases,
        observe_seconds: st.observe_seconds,
        sim,
    })
}

/// Numbers a physicist checks before spending CPU (`grainbox check`).
#[derive(Debug, Clone, PartialEq)]
pub struct Derived {
    /// N.
    pub count: usize,
    /// Expected total mass N ρ π ⟨a²⟩, g (exact for the drawn radii with `seeded_mass`).
    pub total_mass: f64,
    /// Total mass of the radii the seed actually draws, g.
    pub seeded_mass: f64,
    /// M g / W, dyn/cm (drawn radii).
    pub weight_per_width: f64,
    /// Γ = A ω²/g (the plate's largest acceleration over g, whatever the waveform).
    pub gamma: f64,
    /// The plate's largest speed v_w (2π A f for the sine), cm/s.
    pub v_w: f64,
    /// Particle–particle collision of two mean disks (at [`Derived::impact_speed`]).
    pub pp: Collision,
    /// Particle–plate collision of a mean disk (at [`Derived::impact_speed`]).
    pub pw: Collision,
    /// The speed the collisions are evaluated at, cm/s ([`Scene::impact_speed`]; the linear
    /// law's do not depend on it).
    pub impact_speed: f64,
    /// The law's `contact.law` name.
    pub law: &'static str,
    /// True for the paper's linear law (speed-independent collisions, `run.dt = "auto"`).
    pub linear: bool,
    /// Units of `contact.k_n`, `contact.k_s` and of `contact.gamma_n` under the law.
    pub units: (&'static str, &'static str),
    /// Steps per contact t_c/dt of two mean disks.
    pub steps_per_contact: f64,
    /// Steps per contact t_c/dt of the two smallest disks the seed draws (the worst resolved).
    pub steps_per_contact_min: f64,
    /// Shortest contact time of a smallest disk: with another, or with a plate stiffer than the
    /// disks, s.
    pub contact_time_min: f64,
    /// Total steps of the protocol.
    pub total_steps: u64,
    /// Warnings.
    pub warnings: Vec<String>,
}

/// Derived numbers of a scene.
pub fn derive(scene: &Scene) -> Derived {
    let r = &scene.particles.radius;
    let rho = scene.particles.density;
    let pi = std::f64::consts::PI;
    // The disks the run has: an initial state's own, else the seed's draw.
    let (radii, density) = match &scene.particles.initial {
        Some(state) => (state.radius.clone(), vec![rho; state.len()]),
        None => scene
            .particles
            .draw(&mut Rng::new(scene.run.seed), usize::MAX),
    };
    let seeded_mass: f64 = radii
        .iter()
        .zip(&density)
        .map(|(a, rho)| rho * pi * a * a)
        .sum();
    let mean_mass = seeded_mass / scene.particles.count as f64;
    // The mean disk's radius: √⟨a²⟩ of the drawn radii (its mass is the mean mass).
    let a_mean = (mean_mass / (rho * pi)).sqrt();
    let (law, v) = (scene.law, scene.impact_speed());
    let linear = matches!(law, crate::model::laws::Law::CundallStrack(_));
    let pp = law.impact(mean_mass / 2.0, a_mean / 2.0, v);
    let pw = scene.wall_law.impact(mean_mass, a_mean, v);
    let steps_per_contact = pp.contact_time.min(pw.contact_time) / scene.run.dt;
    // The lightest disk drawn (of one kind: the smallest).
    let (a_min, m_min) =
        radii
            .iter()
            .zip(&density)
            .fold((f64::INFINITY, f64::INFINITY), |(a0, m0), (&a, &rho)| {
                let m = rho * pi * a * a;
                if m < m0 || (m == m0 && a < a0) {
                    (a, m)
                } else {
                    (a0, m0)
                }
            });
    let pair_min = law.impact(0.5 * m_min, a_min / 2.0, v).contact_time;
    // A plate stiffer than the disks (`[contact.wall]`) makes its contact the shorter one.
    let plate_min = scene.wall_law.impact(m_min, a_min, v).contact_time;
    let (contact_time_min, shortest) = if plate_min < pair_min {
        (plate_min, "a smallest disk on a plate")
    } else {
        (pair_min, "the two smallest disks")
    };
    let steps_per_contact_min = contact_time_min / scene.run.dt;
    let steps_per_cycle = 1.0 / (scene.drive.frequency * scene.run.dt);
    let total_steps = scene.run.relax_steps
        + ((scene.run.warmup_cycles + scene.run.measure_cycles) as f64 * steps_per_cycle).round()
            as u64;
    let mut warnings = Vec::new();
    if steps_per_contact_min < 20.0 {
        warnings.push(format!(
            "t_c/dt = {steps_per_contact_min:.1} < 20 for {shortest} (a = {a_min:.4} cm; \
             {steps_per_contact:.1} for mean disks): contacts are under-resolved (lower run.dt)"
        ));
    }
    // Can the shaken bed reach the top plate? The settled bed's height (area fraction ~0.8) plus
    // the ballistic rise of a disk thrown up at twice the plate's speed amplitude: a rough bound,
    // meant to flag scenes whose lid matters, not to prove that one does not.
    let v_w = scene.drive.peak_velocity();
    let mean_a2 = r.mean * r.mean + r.std * r.std;
    // (An initial state's bed is where its disks are: its highest top above the plate.)
    let bed = scene.particles.initial.as_ref().map_or(
        scene.particles.count as f64 * pi * mean_a2 / (0.8 * scene.geometry.width),
        |s| {
            (0..s.len())
                .map(|i| s.y[i] + s.radius[i])
                .fold(0.0, f64::max)
        },
    );
    let rise = if v_w == 0.0 {
        0.0 // nothing is thrown up
    } else if scene.geometry.gravity > 0.0 {
        (2.0 * v_w).powi(2) / (2.0 * scene.geometry.gravity)
    } else {
        f64::INFINITY
    };
    let reach = scene.drive.amplitude + bed + rise;
    if reach >= scene.geometry.height - scene.drive.amplitude {
        let rise = if rise.is_finite() {
            format!("{rise:.3} cm")
        } else {
            "unbounded without gravity".into()
        };
        warnings.push(format!(
            "the top plate (lowest at H - A = {:.3} cm) is within reach of the shaken bed \
             (bed {bed:.3} cm + rise at 2 v_w {rise})",
            scene.geometry.height - scene.drive.amplitude
        ));
    }
    Derived {
        count: scene.particles.count,
        total_mass: scene.particles.count as f64 * rho * pi * (r.mean * r.mean + r.std * r.std),
        seeded_mass,
        weight_per_width: seeded_mass * scene.geometry.gravity / scene.geometry.width,
        gamma: derived_gamma(scene),
        v_w,
        pp,
        pw,
        impact_speed: v,
        law: law.name(),
        linear,
        units: law.units(),
        steps_per_contact,
        steps_per_contact_min,
        contact_time_min,
        total_steps,
        warnings,
    }
}
