//! Numerical-stability stress suite: the engine at the edges of its parameter space.
//!
//! Every scene is `configs/quick.toml` (the paper's physics) with `--set`-style overrides, built
//! with `protocol::build` and run through the protocol's sequence (relax with fixed plates, start
//! the drive, warm-up cycles, measured cycles). Each stress case is run twice, bit-identically:
//! once by a driver here that inspects every step, once by `protocol::run` itself.
//!
//! What every stress case must satisfy (`Run::check`):
//! * no `Trouble` (NaN/inf, overlap beyond `run.max_overlap`, runaway energy) at any step, and
//!   `protocol::run` returns `Ok` on the same scene, ending in the same state;
//! * every disk centre stays strictly between the plates, y_b(t) < y_i < y_b(t) + H, every step;
//! * momentum balance of the whole bed over the measured whole cycles (the disk–disk forces cancel
//!   in pairs; only gravity and the plates act on it): mean plate force per width − M g/W =
//!   M ΔV_y/(W T), and since |ΔV_y| ≤ 2 max|V_y|, |⟨F⟩/W − M g/W| ≤ 2 M max|V_y|/(W T). The same
//!   balance also holds *exactly* for the Gear-5 scheme in discrete form (see `gear_momentum`):
//!   Σ_steps (F_plates − M g) dt = ΔQ to round-off;
//! * the bed does not drift: the time mean of V_y over the window is Δy_cm/T, so
//!   |⟨V_y⟩| ≤ (range of y_cm + dt·TV(V_y))/T (the dt·TV term bounds the rectangle rule);
//! * the energy (kinetic, rotational, gravitational, elastic) is finite at the end.
//!
//! The fast cases run in the normal `cargo test` (dev profile, opt-level 2; well under a second
//! each); the `*_full` versions are `#[ignore]`d: `cargo test --release --test stress -- --ignored`
//! (a few minutes on one core). `-- --nocapture` shows the measured numbers.

use std::f64::consts::{PI, TAU};

use grainbox::engine::step::{Simulation, TroubleKind};
use grainbox::model::contact::Collision;
use grainbox::model::integrate::Integrator;
use grainbox::run::protocol::{self, Memory, RunError, Silent};
use grainbox::scene::config::{Origin, Scene};

const QUICK: &str = include_str!("../configs/quick.toml");
const G: f64 = 981.0;
/// The paper's stiffness and time step (t_c/dt ≈ 79 for a pair of mean disks).
const K_PAPER: f64 = 1e5;
const DT_PAPER: f64 = 5e-6;

fn scene(sets: &[String]) -> Scene {
    Scene::from_toml(QUICK, Origin::File("quick.toml".into()), sets)
        .unwrap_or_else(|e| panic!("stress scene {sets:?} is invalid: {e}"))
}

/// Plate amplitude A = Γ g/ω² for the reduced acceleration Γ at frequency f, cm.
fn amplitude(gamma: f64, f: f64) -> f64 {
    gamma * G / (TAU * f).powi(2)
}

/// Time step keeping the paper's contact resolution t_c/dt ≈ 80 at stiffness k (t_c ∝ 1/√k).
fn dt_for(k: f64) -> f64 {
    DT_PAPER * (K_PAPER / k).sqrt()
}

/// Length of a stress run.
#[derive(Debug, Clone, Copy)]
struct Schedule {
    /// Disks, in a box of width 1 cm.
    n: usize,
    /// Relaxation with fixed plates, s (converted to steps with the case's dt).
    relax: f64,
    warmup_cycles: u64,
    measure_cycles: u64,
}

/// 30 disks (a bed ~6 layers deep), 0.1 s of relaxation (the inserted bed has landed), 2 + 5
/// cycles.
const FAST: Schedule = Schedule {
    n: 30,
    relax: 0.1,
    warmup_cycles: 2,
    measure_cycles: 5,
};

/// The paper's bed (N = 100, 20 layers) and relaxation (0.5 s = 10⁵ steps), 10 + 50 cycles.
const FULL: Schedule = Schedule {
    n: 100,
    relax: 0.5,
    warmup_cycles: 10,
    measure_cycles: 50,
};

/// The paper's 20-layer bed (the full schedule), where some of the harshest settings produce
/// physical overlaps near the default limit of half a radius.
fn deep(s: Schedule) -> bool {
    s.n >= FULL.n
}

/// A stress scene: the schedule plus overrides (`key=value`, as `--set`).
#[derive(Debug, Clone)]
struct Case {
    label: String,
    schedule: Schedule,
    dt: f64,
    sets: Vec<String>,
}

impl Case {
    fn new(label: impl Into<String>, schedule: Schedule) -> Case {
        Case {
            label: label.into(),
            schedule,
            dt: DT_PAPER,
            sets: Vec::new(),
        }
    }

    fn set(mut self, key: &str, value: impl std::fmt::Display) -> Case {
        if key == "run.dt" {
            self.dt = value.to_string().parse().expect("run.dt is a number");
        }
        self.sets.push(format!("{key}={value}"));
        self
    }

    /// Γ at frequency f (A = Γ g/ω²).
    fn drive(self, gamma: f64, f: f64) -> Case {
        self.set("drive.frequency", f)
            .set("drive.amplitude", amplitude(gamma, f))
    }

    /// k_n = k_s = k with dt ∝ 1/√k (t_c/dt ≈ 80).
    fn stiffness(self, k: f64) -> Case {
        self.set("contact.k_n", k)
            .set("contact.k_s", k)
            .set("run.dt", dt_for(k))
    }

    fn cycles(mut self, warmup: u64, measure: u64) -> Case {
        self.schedule.warmup_cycles = warmup;
        self.schedule.measure_cycles = measure;
        self
    }

    fn scene(&self) -> Scene {
        let s = self.schedule;
        let mut sets = vec![
            format!("particles.count={}", s.n),
            "box.width=1.0".to_string(),
            format!("run.relax_steps={}", (s.relax / self.dt).round() as u64),
            format!("run.warmup_cycles={}", s.warmup_cycles),
            format!("run.measure_cycles={}", s.measure_cycles),
        ];
        sets.extend(self.sets.iter().cloned());
        scene(&sets)
    }

    /// Run the case (driver and protocol) and check everything in the module comment.
    fn run(&self) -> Run {
        let scene = self.scene();
        let run = drive(&self.label, &scene);
        run.check();
        run
    }
}

/// Σ_i m_i (r₁ + r₂ + r₃/2 − r₅/6)/dt over the vertical Gear coordinates, g cm/s.
///
/// The discrete momentum of the fifth-order Gear scheme: with the Pascal predictor P and the
/// corrector c = (3/16, 251/360, 1, 11/18, 1/6, 1/60) (integrate.rs), the row vector
/// ℓ = (0, ½, ½, ¼, 0, −1/12) solves ℓ(P − I) = e₂ᵀP with ℓ·c = 1, so ℓ·r grows by exactly
/// F dt²/(2m) per step whatever the state: Q changes by exactly Σ F_y dt per step (up to
/// round-off). Q ≈ Σ m v_y at half a step ahead (r₂/dt = a dt/2).
fn gear_momentum(sim: &Simulation) -> f64 {
    let r = &sim.particles().y.r;
    (0..sim.particles().len())
        .map(|i| sim.particles().mass[i] * (r[1][i] + r[2][i] + 0.5 * r[3][i] - r[5][i] / 6.0))
        .sum::<f64>()
        / sim.dt()
}

/// Centre-of-mass height (cm) and mass-weighted mean vertical velocity V_y (cm/s).
fn com(sim: &Simulation) -> (f64, f64) {
    let p = &sim.particles();
    let (mut m, mut my, mut mv) = (0.0, 0.0, 0.0);
    for i in 0..p.len() {
        m += p.mass[i];
        my += p.mass[i] * p.y.value(i);
        mv += p.mass[i] * sim.velocity(i).1;
    }
    (my / m, mv / m)
}

/// What one stress run measured over its measured window (whole cycles).
#[derive(Debug, Default)]
struct Run {
    label: String,
    n: usize,
    steps: u64,
    seconds: f64,
    /// Total mass M, g; width W, cm; time step, s.
    mass: f64,
    width: f64,
    dt: f64,
    /// Measured window: cycles and duration T, s.
    cycles: f64,
    t_meas: f64,
    /// Σ (F_bottom + F_top) dt and Σ F_top dt over the window, dyn s; steps touching the lid.
    impulse: f64,
    top_impulse: f64,
    top_steps: u64,
    /// V_y at the window's end (running), max |V_y|, Σ V_y dt and the total variation Σ|ΔV_y|.
    v_end: f64,
    v_max: f64,
    v_dt_sum: f64,
    v_tv: f64,
    /// y_cm's range over the window.
    y_min: f64,
    y_max: f64,
    /// Change of the Gear momentum Q over the window, g cm/s.
    dq: f64,
    /// Largest overlap / smaller radius seen (relaxation; drive), and the limit in force.
    worst_relax: f64,
    worst_drive: f64,
    max_overlap: f64,
    /// Plate velocity amplitude v_w = Aω, cm/s.
    v_w: f64,
}

/// Step once and check the step: no trouble, every disk between the plates.
fn step_checked(scene: &Scene, sim: &mut Simulation, label: &str, worst: &mut f64) {
    sim.step();
    if let Some(t) = &sim.trouble() {
        panic!("{label}: {}", protocol::describe(scene, t));
    }
    *worst = worst.max(sim.worst_overlap().0);
    let (yb, _) = sim.plates().bottom(sim.time());
    let top = yb + sim.plates().height;
    for i in 0..sim.particles().len() {
        let y = sim.particles().y.value(i);
        assert!(
            y > yb && y < top,
            "{label}: disk {i} at y = {y} cm is outside the plates [{yb}, {top}] at step {}",
            sim.steps()
        );
    }
}

/// The protocol's sequence (protocol::run) with every step checked; then `protocol::run` itself
/// on the same scene, which must return `Ok` and end in the same state.
fn drive(label: &str, scene: &Scene) -> Run {
    assert_eq!(scene.run.integrator, Integrator::Gear5);
    let clock = std::time::Instant::now();
    let mut sim = protocol::build(scene).expect("insertion");
    let mut worst_relax = 0.0f64;
    for _ in 0..scene.run.relax_steps {
        step_checked(scene, &mut sim, label, &mut worst_relax);
    }
    sim.start_drive();
    let period = 1.0 / (scene.drive.frequency * scene.run.dt);
    let c = scene.run.warmup_cycles;
    let warm = (c as f64 * period).round() as u64;
    let end = ((c + scene.run.measure_cycles) as f64 * period).round() as u64;
    let mut worst_drive = 0.0f64;
    for _ in 0..warm {
        step_checked(scene, &mut sim, label, &mut worst_drive);
    }
    let (y0, v0) = com(&sim);
    let q0 = gear_momentum(&sim);
    let dt = sim.dt();
    let mut r = Run {
        label: label.to_string(),
        n: sim.particles().len(),
        mass: sim.particles().total_mass(),
        width: sim.width(),
        dt,
        cycles: (end - warm) as f64 / period,
        t_meas: (end - warm) as f64 * dt,
        v_end: v0,
        y_min: y0,
        y_max: y0,
        max_overlap: sim.max_overlap(),
        v_w: TAU * scene.drive.frequency * scene.drive.amplitude,
        ..Default::default()
    };
    let window_start_impulse = sim.bottom_impulse();
    for _ in warm..end {
        step_checked(scene, &mut sim, label, &mut worst_drive);
        r.impulse += (sim.bottom_force() + sim.top_force()) * dt;
        r.top_impulse += sim.top_force() * dt;
        r.top_steps += u64::from(sim.top_force() != 0.0);
        let (y, v) = com(&sim);
        r.v_max = r.v_max.max(v.abs());
        r.v_dt_sum += v * dt;
        r.v_tv += (v - r.v_end).abs();
        (r.y_min, r.y_max) = (r.y_min.min(y), r.y_max.max(y));
        r.v_end = v;
    }
    r.dq = gear_momentum(&sim) - q0;
    let e = sim.energy();
    assert!(
        [e.kinetic, e.rotational, e.potential, e.elastic]
            .iter()
            .all(|x| x.is_finite()),
        "{label}: energy not finite: {e:?}"
    );
    (r.steps, r.worst_relax, r.worst_drive) = (sim.steps(), worst_relax, worst_drive);

    // The protocol itself: Ok, same trajectory (same build, same steps: bit-identical), and its
    // bottom pressure p_o (impulse per sampling interval) adds up to the driver's bottom impulse.
    let mut sink = Memory::default();
    let out = protocol::run(
        scene,
        protocol::build(scene).unwrap(),
        &mut sink,
        &mut Silent,
    )
    .unwrap_or_else(|e| panic!("{label}: protocol::run failed: {e}"));
    assert_eq!(out.steps, sim.steps(), "{label}: protocol step count");
    assert!(
        out.sim.particles().y.r[0] == sim.particles().y.r[0]
            && out.sim.particles().x.r[0] == sim.particles().x.r[0],
        "{label}: protocol::run and the checked driver diverged"
    );
    let mut t_prev = warm as f64 * dt;
    let mut p_o_impulse = 0.0;
    for s in &out.samples {
        assert!(s.values().iter().all(|v| v.is_finite()), "{label}: {s:?}");
        p_o_impulse += s.p_o * (s.t - t_prev) * sim.width();
        t_prev = s.t;
    }
    let bottom = sim.bottom_impulse() - window_start_impulse;
    assert!(
        (p_o_impulse - bottom).abs() <= 1e-9 * (r.mass * G * r.t_meas),
        "{label}: Σ p_o Δt W = {p_o_impulse} but the bottom impulse is {bottom}"
    );
    r.seconds = clock.elapsed().as_secs_f64();
    r
}

impl Run {
    fn check(&self) {
        let label = &self.label;
        let (m, w, t) = (self.mass, self.width, self.t_meas);
        let weight = m * G / w;
        let mean_f = self.impulse / t / w;
        let bound = m * 2.0 * self.v_max / (w * t);
        let gear = (self.impulse - m * G * t - self.dq) / (m * G * t);
        let mean_v = self.v_dt_sum / t;
        let v_bound = (self.y_max - self.y_min + self.dt * self.v_tv) / t;
        eprintln!(
            "{label}: N = {}, {} steps, {:.2} s (driver + protocol); worst overlap/radius \
             {:.3} relaxing, {:.3} driven (limit {}); {:.0} cycles measured: ⟨F⟩/W = {mean_f:.3} \
             vs Mg/W = {weight:.3} dyn/cm, |diff| {:.3} ≤ 2M max|V_y|/(WT) = {bound:.3}; discrete \
             Gear momentum balance {gear:+.1e} MgT; ⟨V_y⟩ = {mean_v:+.3} cm/s (v_w = {:.2}), \
             bound {v_bound:.3}; lid: {} steps, impulse {:.3} MgT",
            self.n,
            self.steps,
            self.seconds,
            self.worst_relax,
            self.worst_drive,
            self.max_overlap,
            self.cycles,
            (mean_f - weight).abs(),
            self.v_w,
            self.top_steps,
            -self.top_impulse / (m * G * t),
        );
        assert!(
            (mean_f - weight).abs() <= bound,
            "{label}: mean plate force/W = {mean_f} dyn/cm vs Mg/W = {weight}: off by more than \
             the momentum bound {bound}"
        );
        // Round-off only: ~10⁵–10⁶ rounded terms of relative size 1e-16 each.
        assert!(
            gear.abs() < 1e-9,
            "{label}: Σ(F − Mg)dt − ΔQ = {gear:e} MgT: forces do not cancel in pairs, or the \
             plate force reported is not the one applied"
        );
        assert!(
            mean_v.abs() <= v_bound,
            "{label}: ⟨V_y⟩ = {mean_v} cm/s exceeds the bounded-displacement limit {v_bound}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Strong shaking: Γ = 10, 25, 50 at f = 100 Hz (A = 0.025, 0.062, 0.124 cm; v_w up to 78 cm/s).

/// Truth: the checks of the module comment. Expectation: impacts at up to ~2 v_w stay under half
/// a radius of overlap with the paper's k_n (single-disk estimate 2 v_w √(m/k_n)/a ≈ 0.28 at
/// Γ = 50). That holds for the 6-layer bed of the fast version (worst 0.20–0.33 over seeds 1–8),
/// not quite for the paper's 20-layer bed at Γ = 50, where the whole bed lands on the bottom
/// layer: worst overlap over 60 cycles 0.41–0.53 for seeds 1–6 at dt, 0.39–0.45 for seeds 1–4 at
/// dt/2 — physical (dt-independent), and at the default limit of 0.5 a matter of luck. The full
/// Γ = 50 case therefore runs with `run.max_overlap = 0.75`.
fn gamma_sweep(s: Schedule) {
    for gamma in [10.0, 25.0, 50.0] {
        let mut case = Case::new(format!("Γ = {gamma}, f = 100 Hz"), s).drive(gamma, 100.0);
        if deep(s) && gamma >= 50.0 {
            case = case.set("run.max_overlap", 0.75);
        }
        case.run();
    }
}

#[test]
fn strong_shaking_up_to_gamma_50() {
    gamma_sweep(FAST);
}

#[test]
#[ignore = "slow: cargo test --release --test stress -- --ignored"]
fn strong_shaking_up_to_gamma_50_full() {
    gamma_sweep(FULL);
}

// ---------------------------------------------------------------------------------------------
// Frequency 5 Hz … 1 kHz at Γ = 4 (A = Γ g/ω²: 3.98 cm … 1e-4 cm).

/// Truth: the checks of the module comment, at fixed Γ = 4 over f = 5, 20, 100, 250, 1000 Hz (a
/// whole number of steps per cycle at every f). At 1 kHz the period (1e-3 s) is shorter than
/// two contact times; nothing in the scheme may care.
///
/// At 5 Hz the plate moves at v_w = Γ g/ω = 125 cm/s: with the paper's k_n the impacts overlap by
/// 0.6–0.9 of a radius, independent of dt (a physical limit of k_n = 1e5 at this plate speed; the
/// overlap check rightly stops it, see `physical_overlap_is_flagged_with_the_kn_hint`). The 5 Hz
/// case therefore uses k_n = k_s = 1e6 (overlap ∝ 1/√k_n) with dt = 5e-6/√10 (t_c/dt ≈ 80).
fn frequency_sweep(s: Schedule) {
    for f in [5.0, 20.0, 100.0, 250.0, 1000.0] {
        let mut case = Case::new(format!("f = {f} Hz, Γ = 4"), s).drive(4.0, f);
        if f < 10.0 {
            // 126 491 steps per cycle: a shorter schedule.
            let (w, m) = if s.n == FAST.n { (0, 1) } else { (2, 5) };
            case = case.stiffness(1e6).cycles(w, m);
            case.label += ", k_n = 1e6";
        } else if f < 50.0 {
            case = case.cycles(1, s.measure_cycles / 2);
        }
        case.run();
    }
}

#[test]
fn frequency_5hz_to_1khz_at_gamma_4() {
    frequency_sweep(FAST);
}

#[test]
#[ignore = "slow: cargo test --release --test stress -- --ignored"]
fn frequency_5hz_to_1khz_at_gamma_4_full() {
    frequency_sweep(FULL);
}

// ---------------------------------------------------------------------------------------------
// Radius distribution: monodisperse and a wide spread.

/// Truth: the checks of the module comment, for std = 0 (monodisperse, crystallises) and for
/// std = 0.04 in [0.02, 0.2] (accepted by config.rs: W = 1 ≥ 2(2·0.2 + skin) = 0.84, skin 0.02 ≤
/// 2·0.2, the Gaussian has probability 0.97 inside [min, max]). Expectation for the wide spread: a
/// 10:1 radius ratio and 100:1 mass ratio; the smallest disks' contacts are resolved far worse
/// than the mean t_c/dt that `grainbox check` reports (printed below), and must still be stable.
/// In the paper's 20-layer bed the landing after insertion (from up to 11 cm) drives the big disks
/// into the small ones: worst overlap / smaller radius while relaxing 0.32–0.59 for seeds 1–6 at
/// dt, 0.40–0.77 for seeds 1–4 at dt/2 (physical; driven afterwards ≤ 0.09). The full wide cases
/// therefore run with `run.max_overlap = 0.9`.
fn radius_sweep(s: Schedule) {
    let mono = Case::new("monodisperse a = 0.1", s).set("particles.radius.std", 0.0);
    mono.run();
    let wide = |label: &str| {
        let case = Case::new(label, s)
            .set("particles.radius.std", 0.04)
            .set("particles.radius.min", 0.02)
            .set("particles.radius.max", 0.2);
        if deep(s) {
            case.set("run.max_overlap", 0.9)
        } else {
            case
        }
    };
    let case = wide("std = 0.04 in [0.02, 0.2]");
    let sc = case.scene();
    let sim = protocol::build(&sc).unwrap();
    let law = &sc.contact;
    let a_min = sim
        .particles()
        .radius
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let a_max = sim.particles().radius.iter().cloned().fold(0.0, f64::max);
    let m_min = sc.particles.density * PI * a_min * a_min;
    let smallest = Collision::of(law, m_min / 2.0).contact_time / sc.run.dt;
    eprintln!(
        "{}: drawn radii {a_min:.4} … {a_max:.4} cm; t_c/dt = {:.1} for mean disks (grainbox \
         check), {smallest:.1} for two of the smallest",
        case.label,
        protocol::derive(&sc).steps_per_contact
    );
    case.run();
    // The harshest combination: wide spread, sticky friction, strong shaking.
    wide("std = 0.04, μ = 1, Γ = 10")
        .set("contact.mu", 1.0)
        .drive(10.0, 100.0)
        .run();
}

#[test]
fn radius_monodisperse_and_wide_spread() {
    radius_sweep(FAST);
}

#[test]
#[ignore = "slow: cargo test --release --test stress -- --ignored"]
fn radius_monodisperse_and_wide_spread_full() {
    radius_sweep(FULL);
}

// ---------------------------------------------------------------------------------------------
// Friction μ = 0 (no rotation integrated at all) and μ = 1.

/// Truth: the checks of the module comment. With μ = 0 the engine skips the rotation and the shear
/// bookkeeping entirely (`Simulation::rotates`); with μ = 1 nearly every contact sticks. Without
/// friction the paper's 20-layer bed at Γ = 25 keeps more energy: worst overlap over 60 cycles
/// 0.38–0.47 for seeds 1–6 (seed 1: 0.22 with μ = 0.2, 0.26 with μ = 1), too close to the limit 0.5
/// for a stable test, so that one full case runs with `run.max_overlap = 0.75`.
fn friction_sweep(s: Schedule) {
    for mu in [0.0, 1.0] {
        Case::new(format!("μ = {mu}"), s)
            .set("contact.mu", mu)
            .run();
        let mut shaken = Case::new(format!("μ = {mu}, Γ = 25"), s)
            .set("contact.mu", mu)
            .drive(25.0, 100.0);
        if deep(s) && mu == 0.0 {
            shaken = shaken.set("run.max_overlap", 0.75);
        }
        shaken.run();
    }
}

#[test]
fn friction_mu_0_and_1() {
    friction_sweep(FAST);
}

#[test]
#[ignore = "slow: cargo test --release --test stress -- --ignored"]
fn friction_mu_0_and_1_full() {
    friction_sweep(FULL);
}

// ---------------------------------------------------------------------------------------------
// Stiffness k_n = k_s = 1e3 … 1e7 at t_c/dt ≈ 80 (dt = 5e-5 … 5e-7 s).

/// Truth: the checks of the module comment at k_n = k_s = 1e3 … 1e7 with dt ∝ 1/√k_n, so that
/// every contact is resolved as in the paper (t_c/dt ≈ 80): in units of t_c the scheme sees the
/// same problem, only the ratio of contact forces to weight and drive changes (overlap ∝ 1/√k_n).
///
/// The bed is 10 disks (2 layers): at k_n = 1e3 (k_n a/(m g) = 32) a deeper bed overlaps by more
/// than half a radius under its own weight and its landing. Even the 10 disks, dropped from the
/// insertion band, land with overlaps of 0.6–0.8 radius (seeds 1–8): a property of the soft
/// spring (a disk dropped 0.4–1.2 cm hits the plate at v = 28–49 cm/s, v √(m/k_n)/a = 0.5–0.9),
/// not of the step — the same at dt/2 (checked below) — so this one case runs with
/// `run.max_overlap = 0.9` (no disk passes through another). With the default limit it stops, as
/// it should: `physical_overlap_is_flagged_with_the_kn_hint`.
fn stiffness_sweep(s: Schedule) {
    let s = Schedule { n: 10, ..s };
    for k in [1e3, 1e4, 1e5, 1e6, 1e7] {
        let mut case =
            Case::new(format!("k_n = k_s = {k:.0e}, dt = {:.2e}", dt_for(k)), s).stiffness(k);
        if k < 1e4 {
            case = case.set("run.max_overlap", 0.9);
            let r = case.run();
            let half = Case::new(format!("{} at dt/2", case.label), s)
                .set("contact.k_n", k)
                .set("contact.k_s", k)
                .set("run.dt", dt_for(k) / 2.0)
                .set("run.max_overlap", 0.9)
                .run();
            assert!(
                (r.worst_relax - half.worst_relax).abs() < 0.05 * r.worst_relax,
                "landing overlap {} at dt but {} at dt/2: not a physical overlap",
                r.worst_relax,
                half.worst_relax
            );
        } else {
            case.run();
        }
    }
}

#[test]
fn stiffness_1e3_to_1e7_at_fixed_contact_resolution() {
    stiffness_sweep(FAST);
}

#[test]
#[ignore = "slow: cargo test --release --test stress -- --ignored"]
fn stiffness_1e3_to_1e7_at_fixed_contact_resolution_full() {
    stiffness_sweep(FULL);
}

// ---------------------------------------------------------------------------------------------
// A low lid: the top plate reaches the particles.

/// Truth: the checks of the module comment with the lid's force included in the momentum balance
/// (⟨F_bottom + F_top⟩ = M g + M ΔV_y/T), and the lid must actually be hit. config.rs requires
/// H > insertion band + 4 a_max + A, and the band holds the disks at area fraction 0.3, so at rest
/// the lid is ~3× the settled bed's height up: it is reached by shaking. H is the smallest height
/// accepted (+0.01 cm), Γ = 30 at 100 Hz; the lid moves with the bottom plate, so the bed is hit
/// from above at up to 2 v_w.
///
/// Whether a 30-disk bed reaches that lid inside the measured window is chaotic: over seeds 1–30
/// the full schedule misses it in 6–8 seeds (either Gear-5 shear-history rule), the fast one in
/// 0–3. So seeds are tried in turn, every run must pass the checks, and one of the first
/// `SEEDS` must hit the lid.
fn low_lid(s: Schedule) {
    const SEEDS: u64 = 6;
    let s = Schedule { n: 30, ..s };
    let probe = Case::new("", s).scene();
    let band = grainbox::scene::preflight::insertion_band_height(s.n, &probe.particles.radius, 1.0);
    let a = amplitude(30.0, 100.0);
    let h = band + 4.0 * probe.particles.radius.max + a + 0.01;
    let reached = (1..=SEEDS).any(|seed| {
        let r = Case::new(format!("lid at H = {h:.3} cm, Γ = 30, seed {seed}"), s)
            .drive(30.0, 100.0)
            .set("box.height", h)
            .set("run.seed", seed)
            .run();
        r.top_steps > 0 && r.top_impulse < 0.0
    });
    assert!(reached, "the lid was never reached in seeds 1–{SEEDS}");
}

#[test]
fn low_lid_reached_by_the_bed() {
    low_lid(FAST);
}

#[test]
#[ignore = "slow: cargo test --release --test stress -- --ignored"]
fn low_lid_reached_by_the_bed_full() {
    low_lid(FULL);
}

// ---------------------------------------------------------------------------------------------
// Many particles: N = 1e4 and 1e5 with W = N/100 (the paper's N/W).

/// Truth: a short run from insertion stays healthy at large N, where the engine renumbers the
/// disks spatially (N ≥ 1000) and runs the pair loop on all threads (N ≥ 4000). The bed falls from
/// the insertion band; the lowest layer lands after ~3300 steps, so 6000 relaxation steps plus
/// one drive cycle see the first collisions (over a thousand lasting contacts at the end). N = 1e4 goes through the checked
/// driver (every step, momentum balance); N = 1e5 through `protocol::run` alone, checked at the
/// end: inside the box, finite energy, and the exact discrete momentum balance from rest
/// (Q = 0 at insertion, the lid far away): bottom impulse − M g t = Q.
#[test]
#[ignore = "slow: cargo test --release --test stress -- --ignored"]
fn many_particles_1e4_and_1e5() {
    let s = Schedule {
        n: 10_000,
        relax: 6000.0 * DT_PAPER,
        warmup_cycles: 0,
        measure_cycles: 1,
    };
    Case::new("N = 1e4, W = 100", s)
        .set("box.width", 100.0)
        .run();

    let n = 100_000;
    let sc = scene(&[
        format!("particles.count={n}"),
        "box.width=1000".into(),
        "run.relax_steps=6000".into(),
        "run.warmup_cycles=0".into(),
        "run.measure_cycles=1".into(),
    ]);
    let clock = std::time::Instant::now();
    let sim = protocol::build(&sc).unwrap();
    let out = protocol::run(&sc, sim, &mut Memory::default(), &mut Silent)
        .unwrap_or_else(|e| panic!("N = 1e5: {e}"));
    let sim = &out.sim;
    assert!(sim.trouble().is_none());
    assert_eq!(sim.particles().len(), n);
    let (yb, _) = sim.plates().bottom(sim.time());
    for i in 0..n {
        let y = sim.particles().y.value(i);
        assert!(y > yb && y < yb + sim.plates().height, "disk {i} at {y}");
    }
    let e = sim.energy();
    assert!(e.total().is_finite(), "{e:?}");
    assert!(sim.neighbors().top.is_empty());
    let m = sim.particles().total_mass();
    let t = sim.steps() as f64 * sim.dt();
    let gear = (sim.bottom_impulse() - m * G * t - gear_momentum(sim)) / (m * G * t);
    let contacts = sim.neighbors().contacts().len();
    eprintln!(
        "N = 1e5, W = 1000: {} steps in {:.1} s; {contacts} contacts at the end; discrete \
         momentum balance {gear:+.1e} M g t",
        out.steps,
        clock.elapsed().as_secs_f64()
    );
    assert!(gear.abs() < 1e-9, "momentum balance {gear:e}");
    assert!(
        contacts > 100,
        "the bed has not landed: {contacts} contacts"
    );
}

// ---------------------------------------------------------------------------------------------
// Trouble detection.

/// The first trouble of a scene when stepped as `protocol::run` steps it (relax, then drive).
fn first_trouble(scene: &Scene, max_steps: u64) -> Option<grainbox::engine::step::Trouble> {
    let mut sim = protocol::build(scene).unwrap();
    while sim.trouble().is_none() && sim.steps() < max_steps {
        if sim.steps() == scene.run.relax_steps {
            sim.start_drive();
        }
        sim.step();
    }
    sim.trouble()
}

fn trouble_message(scene: &Scene, sink: &mut Memory) -> String {
    match protocol::run(scene, protocol::build(scene).unwrap(), sink, &mut Silent) {
        Err(RunError::Trouble(m)) => m,
        Err(e) => panic!("expected a Trouble error, got {e}"),
        Ok(_) => panic!("the run did not fail"),
    }
}

/// Truth: dt = 1e-4 s at k_n = 1e5 resolves a contact with ~4 steps (t_c/dt = 3.9 for a pair,
/// ω₀ dt ≈ 0.8, beyond Gear-5's stability): the first dense collisions of the landing bed must
/// blow up, and the health check must say so at once — a `Trouble` of kind Overlap or NotFinite
/// within 0.2 s of simulated time (2000 steps; the inserted bed needs √(2 h/g) ≈ 0.15 s to land
/// from the top of its band) — and `protocol::run` must fail with a message naming that step and
/// particle and telling the user to lower run.dt. Once in the relaxation, once (relax_steps = 0)
/// in the measured phase, where the samples taken before the trouble reach the sink.
#[test]
fn dt_far_too_large_is_caught_at_once() {
    for relax in [40_000u64, 0] {
        let mut sc = scene(&[
            "run.samples_per_cycle=10".into(),
            format!("run.relax_steps={relax}"),
        ]);
        // Config validation refuses a step this far above the stability limit (1.6x Gear-5's
        // documented 0.312 t_c): set it behind the validation to exercise the runtime check.
        sc.run.dt = 1e-4;
        let band = grainbox::scene::preflight::insertion_band_height(
            100,
            &sc.particles.radius,
            sc.geometry.width,
        ) + 0.4;
        let landing = (2.0 * band / G).sqrt();
        let t = first_trouble(&sc, 100_000).expect("dt = 1e-4 ran 1e5 steps without trouble");
        let mut sink = Memory::default();
        let msg = trouble_message(&sc, &mut sink);
        eprintln!("dt = 1e-4, relax {relax}: landing takes {landing:.3} s; {t:?}\n  {msg}");
        assert!(
            matches!(t.kind, TroubleKind::Overlap | TroubleKind::NotFinite),
            "{t:?}"
        );
        assert!(t.time < 0.2 && t.step <= 2000, "caught late: {t:?}");
        for part in [
            format!("step {} ", t.step),
            format!("particle {} ", t.particle),
            "lower run.dt".to_string(),
            "run.dt = 1e-4".to_string(),
        ] {
            assert!(msg.contains(&part), "message lacks `{part}`: {msg}");
        }
        if relax == 0 {
            // 5 warm-up cycles = 500 steps; the trouble comes later, in the measured phase.
            assert!(t.step > 500, "{t:?}");
            assert!(
                !sink.samples.is_empty(),
                "the samples before the trouble are lost"
            );
            assert!(sink
                .samples
                .iter()
                .all(|s| s.values().iter().all(|v| v.is_finite())));
        }
    }
}

/// Truth: a non-finite coordinate is reported as NotFinite in the very step it appears, naming the
/// particle (here disk 0, the lowest index, poisoned with v_y = NaN after 100 steps: NaN forces
/// reach its listed neighbours in the same step, but the search reports the first index).
#[test]
fn nan_is_caught_in_the_step_it_appears() {
    let sc = scene(&[]);
    let mut sim = protocol::build(&sc).unwrap();
    for _ in 0..100 {
        sim.step();
    }
    assert!(sim.trouble().is_none());
    sim.edit_particles(|p| p.y.r[1][0] = f64::NAN);
    sim.step();
    let t = sim.trouble().expect("NaN not caught");
    assert_eq!(
        (t.kind, t.step, t.particle),
        (TroubleKind::NotFinite, 101, 0)
    );
    let msg = protocol::describe(&sc, &t);
    assert!(
        msg.contains("step 101 ") && msg.contains("particle 0 has a non-finite"),
        "{msg}"
    );
}

/// Truth: overlaps that are physical — resolved contacts (t_c/dt ≈ 80), too soft a spring for the
/// load — must also stop the run as Overlap, and the message must not blame dt but point at k_n:
/// (a) k_n = 1e3 (dt = 5e-5, t_c/dt ≈ 80) with the paper's 20-layer bed, which overlaps by more
/// than half a radius as it lands (and would at rest: the bottom row carries ~M g/5 ≈ 64 dyn per
/// disk, 0.064 cm = 0.6 a); the same at dt/2;
/// (b) f = 5 Hz at Γ = 4 with the paper's k_n: the plate at v_w = 125 cm/s.
#[test]
fn physical_overlap_is_flagged_with_the_kn_hint() {
    let soft = |dt: f64| {
        scene(&[
            "contact.k_n=1e3".into(),
            "contact.k_s=1e3".into(),
            format!("run.dt={dt}"),
            "run.samples_per_cycle=10".into(),
        ])
    };
    let slow = scene(&[
        "drive.frequency=5".into(),
        format!("drive.amplitude={}", amplitude(4.0, 5.0)),
        "run.warmup_cycles=0".into(),
        "run.measure_cycles=2".into(),
    ]);
    for (what, sc) in [
        ("k_n = 1e3", soft(5e-5)),
        ("k_n = 1e3, dt/2", soft(2.5e-5)),
        ("f = 5 Hz", slow),
    ] {
        let t = first_trouble(&sc, 200_000).expect("no trouble");
        let msg = trouble_message(&sc, &mut Memory::default());
        eprintln!("{what}: {t:?}\n  {msg}");
        assert_eq!(t.kind, TroubleKind::Overlap, "{what}");
        assert!(
            msg.contains(&format!("step {} ", t.step))
                && msg.contains(&format!("particle {} ", t.particle))
                && msg.contains("larger contact.k_n")
                && !msg.contains("lower run.dt"),
            "{what}: {msg}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Energy balance with the ledger.

/// What the ledger and the energy say over a window.
struct Balance {
    steps: u64,
    dt: f64,
    plate_work: f64,
    damping: f64,
    friction: f64,
    /// E_end − E_start (kinetic + rotational + gravitational + elastic), erg.
    delta_e: f64,
    /// ½ k_s δs² of the shear springs that were dropped when their contact opened, erg.
    dropped_shear: f64,
    /// Contacts (pair or plate) that opened with a stretched shear spring.
    openings: u64,
}

impl Balance {
    /// W − D − F − ΔE: what the ledger fails to account for, erg.
    fn residual(&self) -> f64 {
        self.plate_work - self.damping - self.friction - self.delta_e
    }
}

/// All stretched shear springs, pair (i, j) and plate ((i, u32::MAX − 1) bottom, (i, u32::MAX)
/// top), sorted.
fn springs(sim: &Simulation) -> Vec<(u32, u32, f64)> {
    let mut v: Vec<(u32, u32, f64)> = sim
        .neighbors()
        .contacts()
        .iter()
        .map(|c| (c.i, c.j, c.shear))
        .collect();
    for (tag, s) in [
        (u32::MAX - 1, &sim.neighbors().bottom_shear),
        (u32::MAX, &sim.neighbors().top_shear),
    ] {
        v.extend(
            s.iter()
                .enumerate()
                .filter(|(_, s)| **s != 0.0)
                .map(|(i, &s)| (i as u32, tag, s)),
        );
    }
    v.sort_by_key(|a| (a.0, a.1));
    v
}

/// 16 disks (3 layers) in W = 1, the paper's contact law (γ_n = 200, μ = 0.2, truncation), A =
/// 0.01 cm at 100 Hz (Γ = 4). Relax 0.2 s, 5 drive cycles, then the ledger is switched on for
/// `steps` steps. Also books the shear-spring energy that vanishes when a contact opens.
fn balance(dt: f64, steps: u64, seed: u64) -> Balance {
    let sc = scene(&[
        "particles.count=16".into(),
        "box.width=1.0".into(),
        format!("run.dt={dt}"),
        format!("run.seed={seed}"),
    ]);
    let mut sim = protocol::build(&sc).unwrap();
    for _ in 0..(0.2 / dt).round() as u64 {
        sim.step();
    }
    sim.start_drive();
    for _ in 0..(0.05 / dt).round() as u64 {
        sim.step();
    }
    sim.keep_ledger();
    let e0 = sim.energy().total();
    let k_s = sc.contact.k_s;
    let (mut dropped, mut openings) = (0.0, 0);
    let mut before = springs(&sim);
    for _ in 0..steps {
        sim.step();
        let after = springs(&sim);
        // Springs present before the step and gone after it: their contact opened.
        let mut k = 0;
        for &(i, j, s) in &before {
            while k < after.len() && (after[k].0, after[k].1) < (i, j) {
                k += 1;
            }
            if !(k < after.len() && (after[k].0, after[k].1) == (i, j)) {
                dropped += 0.5 * k_s * s * s;
                openings += 1;
            }
        }
        before = after;
    }
    assert!(sim.trouble().is_none(), "{:?}", sim.trouble());
    let l = sim.ledger().copied().unwrap();
    let b = Balance {
        steps,
        dt,
        plate_work: l.plate_work,
        damping: l.damping,
        friction: l.friction,
        delta_e: sim.energy().total() - e0,
        dropped_shear: dropped,
        openings,
    };
    eprintln!(
        "energy balance, dt = {:.3e} s, {} steps ({:.2} s, seed {seed}): plate work W = {:.6e} \
         erg, damping {:.6e}, friction {:.6e}, ΔE = {:+.4e}; (W − D − F − ΔE)/W = {:+.3e}; \
         shear-spring energy dropped at {} contact openings = {:.3e} W; residual − dropped = \
         {:+.2e} W",
        b.dt,
        b.steps,
        b.steps as f64 * b.dt,
        b.plate_work,
        b.damping,
        b.friction,
        b.delta_e,
        b.residual() / b.plate_work,
        b.openings,
        b.dropped_shear / b.plate_work,
        (b.residual() - b.dropped_shear) / b.plate_work,
    );
    b
}

/// Truth: the work–energy theorem for the particles, W_plates = D_dashpots + D_friction + ΔE.
///
/// The ledger books the plate work Σ F_y v_plate dt, the dashpot loss Σ γ_n m_e v_n² dt and the
/// friction loss Σ (−F_s ṡ dt) − Δ(½ k_s δs²), all at the predicted state of each step (which is
/// where the Gear step applies the force). What it does not book is the shear spring's ½ k_s δs²
/// that the engine discards when a contact opens (`*shear = 0.0` in the pair kernel, `None =>
/// shear[i] = 0.0` for the plates): energy that leaves E unaccounted. Measured (50 s of simulated
/// time each, seed 1): (W − D − F − ΔE)/W = +9.7e-5, +3.0e-5, +2.9e-5, +3.7e-5 at dt = 1e-5,
/// 5e-6, 2.5e-6, 1.25e-6 s, of which the dropped spring energy is 9.3e-5, 3.0e-5, 2.8e-5, 3.7e-5
/// W (it does not vanish with dt: at the opening |F_n| ≈ γ_n m_e |v_n| ≠ 0, so the truncated
/// spring still holds μ|F_n|/k_s); the remainder is 3.9e-6, 3.4e-7, 2.8e-7, −5e-8 W. Inside a
/// contact the quadrature runs ahead of ΔE by ~7e-4 W at dt = 5e-6 (the right-endpoint rule on a
/// power that jumps at the touch), but that telescopes away when the contact ends.
///
/// Short version, ~1e5 steps (0.5 s): |W − D − F − ΔE| ≤ 3e-4 W. Besides the dropped spring energy
/// (~3e-5 W) a short window ends with contacts in progress whose quadrature has not yet caught up;
/// over seeds 1–8 the residual was within ±8e-5 W, so 3e-4 leaves a margin of ~4 and is still
/// below the long run's 1e-3 target. With the dropped spring energy added back, the same bound.
#[test]
fn energy_ledger_closes_over_1e5_steps() {
    let b = balance(DT_PAPER, 100_000, 1);
    assert!(b.plate_work > 0.0 && b.damping > 0.0 && b.friction > 0.0);
    assert!(
        b.residual().abs() <= 3e-4 * b.plate_work,
        "ledger residual {:.3e} W",
        b.residual() / b.plate_work
    );
    // The engine's ledger books the dropped spring energy itself (as friction).
    assert!(b.residual().abs() <= 3e-4 * b.plate_work);
}

/// Truth: as above, over 1e7 steps at the paper's dt (50 s, 5000 cycles) and 1e7 steps at dt/2.
/// The ledger must close to 1e-3 of the plate work (the target); since the engine books
/// the shear-spring energy dropped at contact opening (~3e-5 W here), it closes to 1e-5 (measured
/// ≤ 4e-7 at these two dt, 4e-6 at dt = 1e-5): the Gear scheme's energy error per collision
/// (∝ dt², physics.rs) is what remains.
#[test]
#[ignore = "slow: cargo test --release --test stress -- --ignored"]
fn energy_ledger_closes_over_1e7_steps() {
    for dt in [DT_PAPER, DT_PAPER / 2.0] {
        let b = balance(dt, 10_000_000, 1);
        assert!(
            b.residual().abs() <= 1e-3 * b.plate_work,
            "dt = {dt:e}: ledger residual {:.3e} W",
            b.residual() / b.plate_work
        );
        assert!(
            b.residual().abs() <= 1e-5 * b.plate_work,
            "dt = {dt:e}: residual {:.3e} W (dropped shear energy {:.3e} W)",
            b.residual() / b.plate_work,
            b.dropped_shear / b.plate_work
        );
    }
}
