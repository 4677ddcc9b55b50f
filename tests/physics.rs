//! Analytic physics tests of the engine (docs/physics.md §9.1 and §16, analytic test cases).
//!
//! Every test states the independent truth it checks: a closed-form solution of the contact law
//! (§9.1), a conservation law (energy, momentum balance of a static bed) or an exact property of
//! the integrator (free fall) or of the geometry (periodic images, contact history). The scenes
//! are built directly with the library API; parameters are the paper's unless stated: k_n = k_s =
//! 1e5 dyn/cm, γ_n = 200 1/s, μ = 0.2, areal density 0.1 g/cm², a = 0.1 cm, dt = 5e-6 s,
//! g = 981 cm/s². Run with `cargo test --test physics -- --nocapture` to see the measured numbers.

use std::f64::consts::PI;

use grainbox::engine::step::Simulation;
use grainbox::model::contact::{Collision, CundallStrack};
use grainbox::model::state::Particles;
use grainbox::model::wall::Plates;
use grainbox::scene::config::{Origin, Scene};

const K_N: f64 = 1e5;
const K_S: f64 = 1e5;
const GAMMA_N: f64 = 200.0;
const MU: f64 = 0.2;
const RHO: f64 = 0.1;
const A: f64 = 0.1;
const DT: f64 = 5e-6;
const G: f64 = 981.0;
const SKIN: f64 = 0.02;
/// Plate separation far beyond reach: the top plate never matters unless a test says so.
const H: f64 = 1e4;

fn law(gamma_n: f64, mu: f64, shear_truncation: bool) -> CundallStrack {
    CundallStrack {
        k_n: K_N,
        k_s: K_S,
        gamma_n,
        mu,
        shear_truncation,
        onset_correction: false,
    }
}

fn paper_law() -> CundallStrack {
    law(GAMMA_N, MU, true)
}

fn fixed_plates() -> Plates {
    Plates::sine(0.0, 0.0, H)
}

fn disk_mass(a: f64) -> f64 {
    RHO * PI * a * a
}

/// Start and end of one contact, from the overlap sampled at the end of every step: the times at
/// which the linear interpolation of the overlap crosses zero (the overlap is linear in time to
/// O(dt²) near both ends, where the force is small), plus the number of steps whose force
/// evaluation saw the contact.
#[derive(Debug, Default)]
struct ContactClock {
    prev: Option<(f64, f64)>,
    start: Option<f64>,
    end: Option<f64>,
    force_steps: usize,
}

impl ContactClock {
    fn record(&mut self, t: f64, overlap: f64, force_on: bool) {
        if let Some((t0, d0)) = self.prev {
            let cross = t0 + (t - t0) * d0 / (d0 - overlap);
            if self.start.is_none() && d0 <= 0.0 && overlap > 0.0 {
                self.start = Some(cross);
            }
            if self.start.is_some() && self.end.is_none() && d0 > 0.0 && overlap <= 0.0 {
                self.end = Some(cross);
            }
        }
        if force_on && self.end.is_none() {
            self.force_steps += 1;
        }
        self.prev = Some((t, overlap));
    }

    fn duration(&self) -> f64 {
        self.end.expect("contact never ended") - self.start.expect("contact never started")
    }
}

/// What one measured collision gave.
#[derive(Debug)]
struct Impact {
    /// Measured restitution.
    e: f64,
    /// Contact time from the interpolated overlap zero crossings, s.
    t_c: f64,
    /// Steps whose force evaluation saw the contact, times dt, s.
    t_c_steps: f64,
    /// The analytic collision (docs/physics.md §9.1).
    truth: Collision,
}

impl Impact {
    fn report(&self, label: &str, dt: f64) {
        eprintln!(
            "{label}: dt = {dt:.3e}: e = {:.6} (analytic {:.6}, error {:+.2e}); \
             t_c = {:.5e} s (analytic {:.5e}, error {:+.1e} dt; force steps {} → error {:+.0} dt)",
            self.e,
            self.truth.restitution,
            self.e - self.truth.restitution,
            self.t_c,
            self.truth.contact_time,
            (self.t_c - self.truth.contact_time) / dt,
            (self.t_c_steps / dt).round(),
            (self.t_c_steps - self.truth.contact_time) / dt,
        );
    }
}

/// Two disks of radii `ai` (left) and `aj` (right) approach head-on along x at +v0 and −v0, no
/// gravity, far from both plates.
fn pp_impact(ai: f64, aj: f64, v0: f64, dt: f64, phase: f64) -> Impact {
    // Gap between the surfaces at t = 0: contact begins `phase` of a step after step 40.
    let gap = 2.0 * v0 * (40.0 + phase) * dt;
    let (xi, xj, y) = (5.0 - ai - 0.5 * gap, 5.0 + aj + 0.5 * gap, 50.0);
    let mut p = Particles::disks(RHO, vec![ai, aj], &[xi, xj], &[y, y], dt);
    p.set_motion(0, v0, 0.0, 0.0, 0.0, 0.0, dt);
    p.set_motion(1, -v0, 0.0, 0.0, 0.0, 0.0, dt);
    let m_e = p.mass[0] * p.mass[1] / (p.mass[0] + p.mass[1]);
    let law = paper_law();
    let mut sim = Simulation::new(p, fixed_plates(), law, 10.0, 0.0, dt, SKIN);
    let mut clock = ContactClock::default();
    let overlap = |s: &Simulation<CundallStrack>| {
        ai + aj - (s.particles().x.value(1) - s.particles().x.value(0))
    };
    clock.record(0.0, overlap(&sim), false);
    let mut after = 0;
    // After separation keep going until the Gear history has decayed and the velocities are free.
    while after < 200 {
        sim.step();
        clock.record(sim.time(), overlap(&sim), sim.particles().fx[0] != 0.0);
        if clock.end.is_some() {
            after += 1;
        }
        assert!(sim.steps() < 1_000_000, "no collision");
    }
    let (vi, _) = sim.velocity(0);
    let (vj, _) = sim.velocity(1);
    Impact {
        // Relative normal velocity along n̂ = (R_i − R_j)/|r| = −x̂: before −2v0, after vi − vj.
        e: (vj - vi) / (2.0 * v0),
        t_c: clock.duration(),
        t_c_steps: clock.force_steps as f64 * dt,
        truth: Collision::of(&law, m_e),
    }
}

/// A disk of radius `a` moving down at `v0` (no gravity) hits the bottom plate. With `drive`
/// = (A, f) the plate moves as A sin(2π f t) from t = 0. Restitution is measured on the velocity
/// relative to the plate at the start and at the end of the contact.
fn pw_impact(a: f64, v0: f64, dt: f64, phase: f64, drive: Option<(f64, f64)>) -> (Impact, f64) {
    let v_b = drive.map_or(0.0, |(amp, f)| amp * 2.0 * PI * f);
    let gap = (v0 + v_b) * (40.0 + phase) * dt;
    let mut p = Particles::disks(RHO, vec![a], &[5.0], &[a + gap], dt);
    p.set_motion(0, 0.0, -v0, 0.0, 0.0, 0.0, dt);
    let m = p.mass[0];
    let law = paper_law();
    let mut plates = fixed_plates();
    if let Some((amp, f)) = drive {
        plates = Plates::sine(amp, 2.0 * PI * f, H);
    }
    let mut sim = Simulation::new(p, plates, law, 10.0, 0.0, dt, SKIN);
    if drive.is_some() {
        sim.start_drive();
    }
    let overlap = |s: &Simulation<CundallStrack>| {
        a - (s.particles().y.value(0) - s.plates().bottom(s.time()).0)
    };
    let mut clock = ContactClock::default();
    clock.record(0.0, overlap(&sim), false);
    let mut after = 0;
    while after < 200 {
        sim.step();
        clock.record(sim.time(), overlap(&sim), sim.bottom_force() != 0.0);
        if clock.end.is_some() {
            after += 1;
        }
        assert!(sim.steps() < 1_000_000, "no collision");
    }
    let (_, vb_on) = sim.plates().bottom(clock.start.unwrap());
    let (_, vb_off) = sim.plates().bottom(clock.end.unwrap());
    let (_, vy) = sim.velocity(0);
    let imp = Impact {
        e: -(vy - vb_off) / (-v0 - vb_on),
        t_c: clock.duration(),
        t_c_steps: clock.force_steps as f64 * dt,
        truth: Collision::of(&law, m),
    };
    (imp, vb_on)
}

fn check_impact(imp: &Impact, dt: f64, e_tol: f64) {
    let de = (imp.e - imp.truth.restitution).abs();
    assert!(
        de < e_tol,
        "e = {} vs analytic {} (|error| {de:.2e} ≥ {e_tol:.0e})",
        imp.e,
        imp.truth.restitution
    );
    let dtc = (imp.t_c - imp.truth.contact_time).abs();
    assert!(
        dtc <= 2.0 * dt,
        "t_c = {} vs analytic {} ({:.2} dt)",
        imp.t_c,
        imp.truth.contact_time,
        dtc / dt
    );
    let dtc_steps = (imp.t_c_steps - imp.truth.contact_time).abs();
    assert!(
        dtc_steps <= 2.0 * dt,
        "steps in contact × dt = {} vs analytic {} ({:.2} dt)",
        imp.t_c_steps,
        imp.truth.contact_time,
        dtc_steps / dt
    );
}

/// Onset phases of the contact within a step (fraction of dt between the last force evaluation
/// without overlap and the touch), (k + ½)/20: the discretisation error of e depends on them
/// (docs/physics.md §16.1; why: §9.2). Phase 0 (touch exactly at a step) is avoided: there
/// round-off decides which step sees the contact.
const PHASES: usize = 20;

/// Runs one collision over all onset phases at dt and dt/4; checks every run against the analytic
/// collision and the convergence of the worst case. Returns the worst |e − e_analytic| at dt and
/// at dt/4, and e of every run in (dt, phase) order.
fn restitution_case(label: &str, impact: impl Fn(f64, f64) -> Impact) -> ([f64; 2], Vec<f64>) {
    let mut worst = [0.0f64; 2];
    let mut es = Vec::new();
    for (k, dt) in [DT, DT / 4.0].into_iter().enumerate() {
        let (mut worst_tc, mut worst_steps) = (0.0f64, 0.0f64);
        let mut line = String::new();
        for n in 0..PHASES {
            let ph = (n as f64 + 0.5) / PHASES as f64;
            let imp = impact(dt, ph);
            check_impact(&imp, dt, 2e-3);
            let de = imp.e - imp.truth.restitution;
            worst[k] = worst[k].max(de.abs());
            worst_tc = worst_tc.max((imp.t_c - imp.truth.contact_time).abs() / dt);
            worst_steps = worst_steps.max((imp.t_c_steps - imp.truth.contact_time).abs() / dt);
            line += &format!(" {de:+.1e}");
            es.push(imp.e);
            if n == 0 {
                imp.report(&format!("{label}, onset phase {ph}"), dt);
            }
        }
        eprintln!("{label}: dt = {dt:.3e}: e − e_analytic over onset phases:{line}");
        eprintln!(
            "{label}: dt = {dt:.3e}: worst |e − e_analytic| = {:.2e}; worst |t_c − t_c,analytic| \
             = {worst_tc:.1e} dt (interpolated), {worst_steps:.2} dt (steps in contact)",
            worst[k]
        );
    }
    // Convergence. The dashpot force jumps at δ = 0, so the error of e is first order in dt and
    // oscillates with the onset phase (docs/physics.md §16.1, §9.2): the worst case over the phases
    // must shrink when dt is divided by 4 (first order: by ~4), and be well inside 1e-3.
    assert!(
        worst[1] < 1e-3,
        "{label}: worst e error at dt/4 = {:.2e}",
        worst[1]
    );
    assert!(
        worst[1] < 0.5 * worst[0],
        "{label}: e does not converge: worst error {:.2e} at dt, {:.2e} at dt/4",
        worst[0],
        worst[1]
    );
    (worst, es)
}

/// Truth: the linear spring–dashpot δ'' + γ_n δ' + (k_n/m_e) δ = 0 (docs/physics.md §9.1) gives
/// t_c = π/ω_d and e = exp(−γ_n t_c/2) with ω_d = √(k_n/m_e − γ_n²/4), independent of the impact
/// speed (the law is linear) and, expressed with m_e = m_i m_j/(m_i + m_j), of how the mass is
/// split between the partners.
#[test]
fn restitution_particle_particle() {
    let m = disk_mass(A);
    let truth = Collision::of(&paper_law(), m / 2.0);
    eprintln!(
        "pp analytic (a = {A}, m_e = m/2): e = {:.6}, t_c = {:.4e} s",
        truth.restitution, truth.contact_time
    );
    let (_, e5) = restitution_case("pp a = 0.1, v0 = 5", |dt, ph| {
        let imp = pp_impact(A, A, 5.0, dt, ph);
        assert!((imp.truth.restitution - truth.restitution).abs() < 1e-14);
        imp
    });
    let (_, e20) = restitution_case("pp a = 0.1, v0 = 20", |dt, ph| {
        pp_impact(A, A, 20.0, dt, ph)
    });
    // Speed independence: the law and the integrator are linear in the state, so at equal onset
    // phase a 4× faster collision is the same collision scaled by 4 (up to round-off).
    for (a, b) in e5.iter().zip(&e20) {
        assert!((a - b).abs() < 1e-9, "e(v0 = 5) = {a} but e(v0 = 20) = {b}");
    }
    // Unequal masses: the same law with m_e = m_i m_j/(m_i + m_j).
    let (mi, mj) = (disk_mass(0.08), disk_mass(0.12));
    let truth = Collision::of(&paper_law(), mi * mj / (mi + mj));
    restitution_case("pp a = 0.08 / 0.12, v0 = 10", |dt, ph| {
        let imp = pp_impact(0.08, 0.12, 10.0, dt, ph);
        assert!((imp.truth.restitution - truth.restitution).abs() < 1e-14);
        imp
    });
}

/// Truth: as above with the plate as an infinitely heavy partner, m_e = m (docs/physics.md §9.1,
/// §7, §14 A6); against a moving plate the same law holds for the velocity relative to the plate.
#[test]
fn restitution_particle_wall() {
    let truth = Collision::of(&paper_law(), disk_mass(A));
    eprintln!(
        "pw analytic (a = {A}, m_e = m): e_w = {:.6}, t_c = {:.4e} s",
        truth.restitution, truth.contact_time
    );
    let (_, e5) = restitution_case("pw fixed plate, v0 = 5", |dt, ph| {
        let (imp, _) = pw_impact(A, 5.0, dt, ph, None);
        assert!((imp.truth.restitution - truth.restitution).abs() < 1e-14);
        imp
    });
    let (_, e20) = restitution_case("pw fixed plate, v0 = 20", |dt, ph| {
        pw_impact(A, 20.0, dt, ph, None).0
    });
    for (a, b) in e5.iter().zip(&e20) {
        assert!(
            (a - b).abs() < 1e-9,
            "e_w(v0 = 5) = {a} but e_w(v0 = 20) = {b}"
        );
    }
    // Moving plate: A = 10 cm, f = 0.1 Hz, hit just after the drive starts, where the plate moves
    // up at v_b = Aω cos ωt ≈ Aω = 6.28 cm/s. In the plate frame the disk feels the extra inertial
    // force −m ÿ_b with |ÿ_b| = Aω² |sin ωt| ≤ Aω³ t ≈ 2.5e-3 cm/s² over the first 1e-3 s; it
    // changes the relative velocity by ≤ |ÿ_b| t_c ≈ 1.4e-6 cm/s out of ≈ 16 cm/s, i.e. e by
    // < 1e-7, far below the 2e-3 tolerance: the fixed-plate analytics apply unchanged.
    let (amp, f) = (10.0, 0.1);
    let aw = amp * 2.0 * PI * f;
    restitution_case("pw moving plate (A = 10, f = 0.1), v0 = 10", |dt, ph| {
        let (imp, vb) = pw_impact(A, 10.0, dt, ph, Some((amp, f)));
        assert!(
            (vb - aw).abs() < 1e-6 * aw,
            "plate velocity {vb} vs Aω {aw}"
        );
        imp
    });
}

/// ∫|F_n| dt / m_e over one analytic collision at normal impact speed `v` (docs/physics.md §9.1):
/// with δ' = v e^{−βt}[cos ω_d t − (β/ω_d) sin ω_d t], β = γ_n/2, the normal force −m_e δ'' changes
/// sign (the unclipped dashpot pulls at the end) where δ' is minimal, so
/// ∫|δ''| = v(1 − e) − 2 δ'_min.
fn abs_normal_impulse_per_mass(c: &Collision, gamma_n: f64, v: f64) -> f64 {
    let beta = 0.5 * gamma_n;
    let wd = PI / c.contact_time;
    let rate = |t: f64| v * (-beta * t).exp() * ((wd * t).cos() - beta / wd * (wd * t).sin());
    // δ'' = 0: tan ω_d t = 2βω_d/(β² − ω_d²), on the second half of the contact.
    let t_min = (PI - (2.0 * beta * wd / (wd * wd - beta * beta)).atan()) / wd;
    v * (1.0 - c.restitution) - 2.0 * rate(t_min)
}

/// A disk hits a fixed plate obliquely at (vx, ∓vy) with no spin, g = 0: the bottom plate
/// (`top = false`, plates far apart) or the top plate at H = 1 (`top = true`). Returns
/// (e, Δv_x, a Δω, analytic collision).
fn oblique_wall_impact(top: bool, vx: f64, vy: f64) -> (f64, f64, f64, Collision) {
    let gap = vy * 40.3 * DT;
    let mut plates = fixed_plates();
    let (y0, vy0) = if top {
        plates.height = 1.0;
        (1.0 - A - gap, vy)
    } else {
        (A + gap, -vy)
    };
    let mut p = Particles::disks(RHO, vec![A], &[5.0], &[y0], DT);
    p.set_motion(0, vx, vy0, 0.0, 0.0, 0.0, DT);
    let truth = Collision::of(&paper_law(), p.mass[0]);
    let mut sim = Simulation::new(p, plates, paper_law(), 10.0, 0.0, DT, SKIN);
    let overlap = |s: &Simulation<CundallStrack>| {
        let y = s.particles().y.value(0);
        if top {
            A - (s.plates().height - y)
        } else {
            A - y
        }
    };
    let mut clock = ContactClock::default();
    clock.record(0.0, overlap(&sim), false);
    let mut after = 0;
    while after < 100 {
        sim.step();
        clock.record(sim.time(), overlap(&sim), false);
        if clock.end.is_some() {
            after += 1;
        }
        assert!(sim.steps() < 100_000, "no collision");
    }
    let (vx1, vy1) = sim.velocity(0);
    (-vy1 / vy0, vx1 - vx, A * sim.spin(0), truth)
}

/// Truth: friction acts at the contact point, so the angular momentum about it, I ω ∓ m a v_x, is
/// conserved: a Δω = 2 Δv_x at the bottom plate (contact below the centre) and a Δω = −2 Δv_x at
/// the top plate (contact above) — a disk sliding in +x spins clockwise on the floor and
/// counter-clockwise under the ceiling, both driving the contact-point velocity towards 0. A
/// disk that slides throughout the contact loses Δv_x = −μ ∫|F_n| dt / m (Coulomb), with ∫|F_n|
/// from the analytic collision; the normal restitution is e_w as for a head-on impact.
#[test]
fn oblique_wall_impact_friction() {
    let (vx, vy) = (30.0, 5.0);
    for top in [false, true] {
        let (e, dvx, a_dw, truth) = oblique_wall_impact(top, vx, vy);
        let sign = if top { -1.0 } else { 1.0 };
        let coulomb = -MU * abs_normal_impulse_per_mass(&truth, GAMMA_N, vy);
        eprintln!(
            "oblique impact on the {} plate: e = {e:.6} (analytic {:.6}); Δv_x = {dvx:.5} cm/s \
             (Coulomb, sliding throughout: {coulomb:.5}, ratio {:.6}); a Δω = {a_dw:.5} cm/s \
             (angular momentum about the contact: {:.5})",
            if top { "top" } else { "bottom" },
            truth.restitution,
            dvx / coulomb,
            sign * 2.0 * dvx
        );
        // Still sliding at the end: the contact point keeps moving forwards.
        assert!(vx + dvx + sign * a_dw > 0.0);
        assert!((e - truth.restitution).abs() < 2e-3, "e = {e}");
        assert!(sign * a_dw < 0.0, "wrong spin direction: a Δω = {a_dw}");
        assert!(
            (a_dw - sign * 2.0 * dvx).abs() < 1e-9 * dvx.abs(),
            "a Δω = {a_dw}, Δv_x = {dvx}"
        );
        assert!(
            (dvx / coulomb - 1.0).abs() < 1e-2,
            "Δv_x = {dvx} vs {coulomb}"
        );
    }
}

/// Overlaps of every pair (minimum image in x) and of every disk with the bottom plate, in a
/// fixed order: pairs (i < j) first, then plates.
fn overlaps(sim: &Simulation<CundallStrack>) -> Vec<f64> {
    let p = &sim.particles();
    let n = p.len();
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let mut dx = p.x.value(i) - p.x.value(j);
            dx -= sim.width() * (dx / sim.width()).round();
            let dy = p.y.value(i) - p.y.value(j);
            out.push(p.radius[i] + p.radius[j] - (dx * dx + dy * dy).sqrt());
        }
    }
    let (yb, _) = sim.plates().bottom(sim.time());
    for i in 0..n {
        out.push(p.radius[i] - (p.y.value(i) - yb));
    }
    out
}

struct EnergyRun {
    e0: f64,
    e_end: f64,
    collisions: usize,
    /// Σ |E_after − E_before| over the collision-free intervals, erg.
    abs_jumps: f64,
    /// max |E(t) − E0| over every step, also in mid-contact (spring energy included), erg.
    max_dev: f64,
    e_kin0: f64,
}

/// Four disks in a narrow periodic box bouncing on the fixed plate and on each other, γ_n = 0,
/// μ = 0, gravity on.
fn bouncing_gas(dt: f64, t_end: f64) -> EnergyRun {
    let radii = vec![0.1, 0.09, 0.11, 0.1];
    let xs = [0.1, 0.3, 0.45, 0.2];
    let ys = [0.3, 0.6, 0.9, 1.2];
    let vx = [15.0, -10.0, 5.0, -12.0];
    let mut p = Particles::disks(RHO, radii, &xs, &ys, dt);
    for (i, &v) in vx.iter().enumerate() {
        p.set_motion(i, v, 0.0, 0.0, 0.0, -G, dt);
    }
    let mut sim = Simulation::new(p, fixed_plates(), law(0.0, 0.0, true), 0.6, G, dt, SKIN);
    let e0 = sim.energy().total();
    let e_kin0 = sim.energy().kinetic;
    let mut touching = vec![false; overlaps(&sim).len()];
    let (mut collisions, mut pending, mut free_steps) = (0, 0, 0usize);
    let (mut e_ref, mut abs_jumps, mut max_dev) = (e0, 0.0, 0.0f64);
    let steps = (t_end / dt).round() as u64;
    for _ in 0..steps {
        sim.step();
        max_dev = max_dev.max((sim.energy().total() - e0).abs());
        let ov = overlaps(&sim);
        let mut any = false;
        for (t, &o) in touching.iter_mut().zip(&ov) {
            if o > 0.0 && !*t {
                pending += 1;
            }
            *t = o > 0.0;
            any |= *t;
        }
        free_steps = if any { 0 } else { free_steps + 1 };
        // The Gear history relaxes to free flight within ~5 steps after a contact ends; 50 is safe.
        if free_steps == 50 && pending > 0 {
            let e = sim.energy().total();
            abs_jumps += (e - e_ref).abs();
            e_ref = e;
            collisions += pending;
            pending = 0;
        }
    }
    EnergyRun {
        e0,
        e_end: e_ref,
        collisions,
        abs_jumps,
        max_dev,
        e_kin0,
    }
}

/// Truth: with γ_n = 0 and μ = 0 the forces derive from the potential Σ m g y + Σ ½ k_n δ², so
/// the total energy (kinetic + rotational + gravitational + elastic) is conserved; the Gear
/// integrator is not symplectic, so each collision leaves a small error that must shrink with dt
/// (docs/physics.md §16.2: budget |ΔE|/E ≲ 1e-3 per collision).
#[test]
fn energy_conserved_without_damping() {
    let t_end = 0.4;
    let mut per_collision = Vec::new();
    for dt in [DT, DT / 4.0] {
        let r = bouncing_gas(dt, t_end);
        let net = (r.e_end - r.e0).abs() / r.e0 / r.collisions as f64;
        let abs = r.abs_jumps / r.e0 / r.collisions as f64;
        eprintln!(
            "energy: dt = {dt:.3e}: E0 = {:.6e} erg (kinetic {:.3e}), {} collisions in {t_end} s; \
             (E_end − E0)/E0 = {:+.3e}; per collision: |net drift|/E0 = {net:.2e}, \
             mean |ΔE|/E0 = {abs:.2e}; max |E(t) − E0|/E0 over all steps = {:.2e}",
            r.e0,
            r.e_kin0,
            r.collisions,
            (r.e_end - r.e0) / r.e0,
            r.max_dev / r.e0,
        );
        assert!(r.collisions >= 50, "only {} collisions", r.collisions);
        // Also in mid-contact, where up to several % of E sits in the normal springs: the total
        // (with the elastic term) stays within the accumulated integration error.
        assert!(
            r.max_dev < 1e-3 * r.e0,
            "E(t) strays by {:.2e} E0 at dt = {dt:.1e}",
            r.max_dev / r.e0
        );
        assert!(
            abs < 1e-3,
            "|ΔE|/E per collision = {abs:.2e} at dt = {dt:.1e}"
        );
        per_collision.push(abs);
    }
    // Convergence: a quarter of the step must give a smaller error per collision by at least the
    // first-order factor 4 (observed: ≈ 16, i.e. ∝ dt²).
    assert!(
        per_collision[1] < 0.25 * per_collision[0],
        "energy error per collision does not shrink with dt: {:.2e} → {:.2e}",
        per_collision[0],
        per_collision[1]
    );
}

/// (t, v_x, a ω) after every step of a sliding disk.
fn sliding_disk(v0: f64, truncation: bool, t_end: f64) -> Vec<(f64, f64, f64)> {
    let m = disk_mass(A);
    let y0 = A - m * G / K_N; // equilibrium overlap m g/k_n
    let mut p = Particles::disks(RHO, vec![A], &[1.0], &[y0], DT);
    // Vertical force balance (a_y = 0) and the Coulomb deceleration −μg from the first step.
    p.set_motion(0, v0, 0.0, 0.0, -MU * G, 0.0, DT);
    let law = law(GAMMA_N, MU, truncation);
    let mut sim = Simulation::new(p, fixed_plates(), law, 10.0, G, DT, SKIN);
    let steps = (t_end / DT).round() as usize;
    let mut trace = Vec::with_capacity(steps);
    for _ in 0..steps {
        sim.step();
        trace.push((sim.time(), sim.velocity(0).0, A * sim.spin(0)));
    }
    trace
}

/// Truth (docs/physics.md §16.4): a disk launched sliding with v0 and no spin on a flat plate
/// decelerates as v = v0 − μ g t while friction spins it up as a ω = −2 μ g t (I = m a²/2; ω < 0,
/// clockwise, so that the contact-point velocity v + a ω falls); rolling (v + a ω = 0) starts at
/// t* = v0/(3 μ g) with v* = (2/3) v0 and then persists (rolling without slip needs no force).
/// With the literal, untruncated shear spring (A3) the saturated spring keeps pushing after the
/// slip reverses and v oscillates between ≈ v0/3 and v0 for ever.
#[test]
fn sliding_disk_reaches_rolling() {
    let v0 = 10.0;
    let t_star = v0 / (3.0 * MU * G);
    let hold = 0.2;
    let trace = sliding_disk(v0, true, t_star + hold + 0.005);
    let slip = |&(_, v, aw): &(f64, f64, f64)| v + aw;
    // First step at which the contact point stops sliding forwards (interpolated).
    let k = trace
        .iter()
        .position(|s| slip(s) <= 0.0)
        .expect("the disk never reaches rolling");
    let (t0, s0) = (trace[k - 1].0, slip(&trace[k - 1]));
    let (t1, s1) = (trace[k].0, slip(&trace[k]));
    let t_roll = t0 + (t1 - t0) * s0 / (s0 - s1);
    // Coulomb phase: sign convention and the linear laws.
    for s in &trace[..k] {
        let (t, v, aw) = *s;
        assert!(
            aw < 0.0,
            "t = {t}: a ω = {aw} must be negative (clockwise) for v_x > 0"
        );
        if t > 20.0 * DT {
            assert!(
                (v - (v0 - MU * G * t)).abs() < 1e-3 * v0,
                "t = {t}: v = {v}"
            );
            assert!(
                (aw + 2.0 * MU * G * t).abs() < 1e-3 * v0,
                "t = {t}: a ω = {aw}"
            );
        }
    }
    // Rolling: from t_roll on for `hold` seconds, v stays at (2/3) v0 and the contact point at rest.
    let after: Vec<_> = trace
        .iter()
        .filter(|s| s.0 >= t_roll && s.0 <= t_roll + hold)
        .collect();
    let v_mean = after.iter().map(|s| s.1).sum::<f64>() / after.len() as f64;
    let v_dev = after
        .iter()
        .map(|s| (s.1 - 2.0 * v0 / 3.0).abs())
        .fold(0.0, f64::max);
    let slip_max = after.iter().map(|s| slip(s).abs()).fold(0.0, f64::max);
    eprintln!(
        "rolling (truncated shear): t* = {t_roll:.5} s, analytic v0/(3μg) = {t_star:.5} s, ratio \
         {:.4}; v/v0 over the next {hold} s: mean {:.5} (analytic 2/3), max |v − 2v0/3|/v0 = \
         {:.2e}; max |v + aω|/v0 = {:.2e}",
        t_roll / t_star,
        v_mean / v0,
        v_dev / v0,
        slip_max / v0
    );
    assert!(
        (t_roll / t_star - 1.0).abs() < 0.05,
        "t* = {t_roll} vs {t_star}"
    );
    assert!(after.last().unwrap().0 > t_roll + hold - 2.0 * DT);
    assert!((v_mean / v0 - 2.0 / 3.0).abs() < 0.01, "mean v = {v_mean}");
    assert!(v_dev < 0.03 * v0, "v strays {v_dev} from 2v0/3");
    assert!(
        slip_max < 0.01 * v0,
        "contact point slips at {slip_max} cm/s"
    );

    // Literal reading (no truncation): the same launch does not settle.
    let trace = sliding_disk(v0, false, t_star + hold + 0.005);
    let late: Vec<f64> = trace
        .iter()
        .filter(|s| s.0 >= 2.0 * t_star && s.0 <= t_star + hold)
        .map(|s| s.1)
        .collect();
    let lo = late.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = late.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let far = late
        .iter()
        .filter(|v| (*v - 2.0 * v0 / 3.0).abs() > 0.1 * v0)
        .count() as f64
        / late.len() as f64;
    eprintln!(
        "no truncation: v/v0 ranges over [{:.3}, {:.3}] after 2 t*; {:.0} % of the time further \
         than 0.1 v0 from 2/3",
        lo / v0,
        hi / v0,
        100.0 * far
    );
    assert!(hi - lo > 0.5 * v0, "v range [{lo}, {hi}]: it settled");
    assert!(far > 0.5, "v spends only {far} of the time away from 2v0/3");
}

/// Truth: under constant gravity the exact trajectory y = y0 + v0 t − g t²/2 is a quadratic,
/// which the 6-value Gear predictor reproduces exactly (the corrector's Δ vanishes) when the
/// history starts exact (r2 = −g dt²/2): errors are round-off only (docs/physics.md §16.3).
#[test]
fn free_fall_is_exact() {
    let (x0, y0, vx, vy) = (3.0, 50.0, 2.0, 30.0);
    let mut p = Particles::disks(RHO, vec![A], &[x0], &[y0], DT);
    p.set_motion(0, vx, vy, 7.0, 0.0, -G, DT);
    let mut sim = Simulation::new(p, fixed_plates(), paper_law(), 10.0, G, DT, SKIN);
    let steps = 20_000;
    let mut worst: f64 = 0.0;
    for n in 1..=steps {
        sim.step();
        let t = n as f64 * DT;
        let y = y0 + vy * t - 0.5 * G * t * t;
        worst = worst.max((sim.particles().y.value(0) - y).abs());
    }
    let t = steps as f64 * DT;
    let y = y0 + vy * t - 0.5 * G * t * t;
    let (vxn, vyn) = sim.velocity(0);
    eprintln!(
        "free fall: t = {t} s: y − exact = {:+.2e} cm (worst over the run {worst:.2e}), \
         v_y − exact = {:+.2e} cm/s, x − exact = {:+.2e}, ω − 7 = {:+.2e}",
        sim.particles().y.value(0) - y,
        vyn - (vy - G * t),
        sim.particles().x.value(0) - (x0 + vx * t),
        sim.spin(0) - 7.0
    );
    assert!(
        worst < 1e-12 * y0.abs().max(y.abs()) + 1e-12,
        "y off by {worst}"
    );
    assert!(
        (vyn - (vy - G * t)).abs() < 1e-12 * vy.abs().max(G * t),
        "v_y = {vyn}"
    );
    assert!((sim.particles().x.value(0) - (x0 + vx * t)).abs() < 1e-12 * 10.0);
    assert!((vxn - vx).abs() < 1e-12 * vx);
    assert!((sim.spin(0) - 7.0).abs() < 1e-12 * 7.0);
    assert!((sim.time() - t).abs() < 1e-12 * t);
}

/// Forces [fx, fy, torque] on both disks of an overlapping pair after one force evaluation. Disk 0
/// is centred at (x0, 0.5), disk 1 at distance 0.195 (overlap 5e-3 cm) in direction `angle`; both
/// move and spin, and the pair carries the shear displacement `shear` from earlier steps.
fn pair_forces(width: f64, x0: f64, angle: f64, shear: f64) -> [f64; 6] {
    let d = 2.0 * A - 5e-3;
    let xs = [x0, x0 + d * angle.cos()]; // Simulation::new wraps x into [0, W)
    let ys = [0.5, 0.5 + d * angle.sin()];
    let mut p = Particles::disks(RHO, vec![A, A], &xs, &ys, DT);
    p.set_motion(0, 3.0, -1.0, 40.0, 0.0, 0.0, DT);
    p.set_motion(1, -2.0, 0.5, -25.0, 0.0, 0.0, DT);
    let mut sim = Simulation::new(p, fixed_plates(), paper_law(), width, 0.0, DT, SKIN);
    assert_eq!(sim.neighbors().nbr(), [1], "the pair must be listed");
    sim.pair_shear_mut()[0] = shear;
    sim.forces(sim.time());
    let p = &sim.particles();
    [p.fx[0], p.fy[0], p.torque[0], p.fx[1], p.fy[1], p.torque[1]]
}

/// Truth: the box is periodic in x, so a contact is a function of the separation vector only —
/// the same pair straddling x = 0 ≡ W feels the same forces and torques as in the middle of the
/// box (and Newton's third law holds for the pair in both places).
#[test]
fn periodic_contact_same_force() {
    let w = 10.0;
    // δs = 2e-5 cm: k_s δs = 2 dyn, well below μ F_n ≈ 100 dyn, so the shear force is elastic and
    // depends on δs and on the slip of this step (translation and both spins).
    let shear = 2e-5;
    for (angle, edges) in [
        // x0 such that the centres lie on either side of x = 0 ≡ W (|Δx| = 0.171, 0.171, 0.081).
        (0.5f64, [w - 0.05, w - 0.17, w - 1e-4]),
        (PI - 0.5, [0.05, 0.17, 1e-4]),
        (-2.0, [0.0, 0.02, 0.07]),
    ] {
        let mid = pair_forces(w, 5.0, angle, shear);
        let scale = mid[0].hypot(mid[1]);
        let torque_scale = mid[2].abs();
        assert!(
            torque_scale > 1e-3 * A * scale,
            "shear too small to test: {mid:?}"
        );
        // Newton's third law: equal and opposite forces; equal torques (both a F_s).
        assert!((mid[0] + mid[3]).abs() < 1e-12 * scale && (mid[1] + mid[4]).abs() < 1e-12 * scale);
        assert!((mid[2] - mid[5]).abs() < 1e-12 * torque_scale);
        for x0 in edges {
            let f = pair_forces(w, x0, angle, shear);
            let mut worst: f64 = 0.0;
            for c in 0..6 {
                let s = if c % 3 == 2 { torque_scale } else { scale };
                worst = worst.max((f[c] - mid[c]).abs() / s);
            }
            eprintln!(
                "periodic: angle {angle:+.3}, x0 = {x0}: |F| = {scale:.4} dyn, torque {:.4e} \
                 dyn cm; max relative difference to the mid-box pair {worst:.1e}",
                mid[2]
            );
            assert!(worst < 1e-12, "x0 = {x0}: {f:?} vs mid-box {mid:?}");
        }
    }
}

/// An oblique, spinning collision of two disks whose centre of mass drifts at 100 cm/s in x, in
/// the middle of the box (x ≈ 5) and so that the pair crosses x = W ≡ 0 while in contact.
/// Returns, after every step: the separation (min-imaged Δx, Δy), both velocities and spins.
fn drifting_collision(x_start: f64) -> (Vec<[f64; 8]>, u64) {
    let w = 10.0;
    // Apart by 2.03e-3 cm, closing at 10 cm/s: the contact begins within step 41, not at a
    // step's end (where round-off could move it by one step, and the dashpot's jump with it).
    let d = 2.0 * A + 2.03e-3;
    let (xs, ys) = ([x_start, x_start + 0.8 * d], [0.5, 0.5 + 0.6 * d]);
    let mut p = Particles::disks(RHO, vec![A, A], &xs, &ys, DT);
    p.set_motion(0, 100.0 + 4.0, 3.0, 30.0, 0.0, 0.0, DT);
    p.set_motion(1, 100.0 - 4.0, -3.0, -10.0, 0.0, 0.0, DT);
    let mut sim = Simulation::new(p, fixed_plates(), paper_law(), w, 0.0, DT, SKIN);
    let builds = sim.neighbors().builds;
    let mut out = Vec::new();
    for _ in 0..400 {
        sim.step();
        let p = &sim.particles();
        let mut dx = p.x.value(1) - p.x.value(0);
        dx -= w * (dx / w).round();
        let (v0, v1) = (sim.velocity(0), sim.velocity(1));
        out.push([
            dx,
            p.y.value(1) - p.y.value(0),
            v0.0,
            v0.1,
            v1.0,
            v1.1,
            sim.spin(0),
            sim.spin(1),
        ]);
    }
    assert!(sim.trouble().is_none(), "{:?}", sim.trouble());
    (out, sim.neighbors().builds - builds)
}

/// Truth: periodic in x, so a collision is a function of the relative motion only — the same
/// drifting collision seen across x = W ≡ 0 while in contact (x is wrapped only at the Verlet
/// builds, each pair's periodic image kept in between, so one disk leaves [0, W) for a while)
/// follows the mid-box one to round-off.
#[test]
fn collision_across_the_boundary_follows_the_mid_box_one() {
    // The contact lasts ≈ t_c = 4e-4 s from step ≈ 40 on; the centre of mass moves 0.04 cm in
    // it: started 0.06 cm before W, the pair is across x = W in the middle of its contact.
    let (mid, builds) = drifting_collision(5.0 - 0.06);
    let (edge, _) = drifting_collision(10.0 - 0.06);
    assert!(
        builds >= 5,
        "only {builds} builds: the test must cross some"
    );
    let d_n0 = mid[0][0].hypot(mid[0][1]);
    let d_n = mid
        .iter()
        .map(|s| s[0].hypot(s[1]))
        .fold(f64::INFINITY, f64::min);
    assert!(
        d_n < 2.0 * A - 1e-3,
        "no contact: closest {d_n} (start {d_n0})"
    );
    let (vx_after, spin_after) = (mid[399][2], mid[399][6]);
    assert!(
        (vx_after - 104.0).abs() > 0.1 && (spin_after - 30.0).abs() > 1.0,
        "no collision"
    );
    for (k, (a, b)) in mid.iter().zip(&edge).enumerate() {
        for c in 0..8 {
            let scale = if c < 2 { 2.0 * A } else { 100.0 };
            assert!(
                (a[c] - b[c]).abs() < 1e-10 * scale,
                "step {k}, value {c}: mid-box {} vs across the boundary {}",
                a[c],
                b[c]
            );
        }
    }
}

/// Full state (x, y, θ and their rates) of every particle.
fn snapshot(sim: &Simulation<CundallStrack>) -> Vec<f64> {
    let p = &sim.particles();
    let mut out = Vec::new();
    for g in [&p.x, &p.y, &p.theta] {
        out.extend_from_slice(&g.r[0]);
        out.extend_from_slice(&g.r[1]);
    }
    out
}

/// Two disks stacked on the plate under gravity with small tangential velocities (so both the
/// disk–disk and the disk–plate shear springs oscillate elastically, δs ≠ 0, below the Coulomb
/// cap), plus a fast distant disk whose motion makes a small skin trigger a rebuild every step.
fn stacked_pair(skin: f64) -> Simulation<CundallStrack> {
    let m = disk_mass(A);
    let y0 = A - 2.0 * m * G / K_N; // carries both weights
    let y1 = y0 + 2.0 * A - m * G / K_N; // carries its own
    let mut p = Particles::disks(RHO, vec![A; 3], &[2.0, 2.0, 6.0], &[y0, y1, 20.0], DT);
    p.set_motion(0, -0.005, 0.0, 0.0, 0.0, 0.0, DT);
    p.set_motion(1, 0.01, 0.0, 0.0, 0.0, 0.0, DT);
    p.set_motion(2, 50.0, 0.0, 0.0, 0.0, -G, DT);
    Simulation::new(p, fixed_plates(), paper_law(), 10.0, G, DT, skin)
}

/// Truth: the contact history is state, not bookkeeping — a Verlet rebuild (forced, or triggered
/// by a small skin) must carry every δs over unchanged, so the trajectory is bit-identical to the
/// one without rebuilds (the listed non-contact pairs contribute exactly nothing).
#[test]
fn shear_history_survives_rebuild() {
    let steps = 3000;
    let mut plain = stacked_pair(SKIN);
    let mut forced = stacked_pair(SKIN);
    let mut small_skin = stacked_pair(1e-4);
    let builds0 = small_skin.neighbors().builds;
    let mut checked = 0;
    for n in 0..steps {
        plain.step();
        forced.step();
        small_skin.step();
        let before = forced.neighbors().contacts();
        let plate_before = forced.neighbors().bottom_shear.clone();
        forced.rebuild();
        assert_eq!(
            forced.neighbors().contacts(),
            before,
            "step {n}: rebuild changed the contact table"
        );
        assert_eq!(
            forced.neighbors().bottom_shear,
            plate_before,
            "step {n}: rebuild changed plate δs"
        );
        let s = snapshot(&plain);
        assert_eq!(
            snapshot(&forced),
            s,
            "step {n}: forced rebuilds changed the trajectory"
        );
        assert_eq!(
            snapshot(&small_skin),
            s,
            "step {n}: a small skin changed the trajectory"
        );
        assert_eq!(
            small_skin.neighbors().contacts(),
            plain.neighbors().contacts()
        );
        if n % 100 == 99 {
            // The pair (0, 1) is in contact with a non-zero, elastic (uncapped) δs, and so is the
            // lower disk with the plate.
            assert_eq!(before.len(), 1, "step {n}: contacts {before:?}");
            let c = before[0];
            assert_eq!((c.i, c.j), (0, 1));
            let dy = forced.particles().y.value(1) - forced.particles().y.value(0);
            let dx = forced.particles().x.value(1) - forced.particles().x.value(0);
            let f_n = K_N * (2.0 * A - dx.hypot(dy)); // normal velocity is ~0: dashpot negligible
            assert!(
                c.shear != 0.0 && K_S * c.shear.abs() < 0.9 * MU * f_n,
                "step {n}: {c:?}"
            );
            let sb = plate_before[0];
            assert!(sb != 0.0 && K_S * sb.abs() < 0.9 * MU * 2.0 * disk_mass(A) * G);
            checked += 1;
        }
    }
    let auto_builds = small_skin.neighbors().builds - builds0;
    let c = plain.neighbors().contacts()[0];
    eprintln!(
        "rebuild: {steps} steps bit-identical with {steps} forced rebuilds and with {auto_builds} \
         automatic rebuilds (skin 1e-4); final pair δs = {:.3e} cm, plate δs = {:.3e} cm",
        c.shear,
        plain.neighbors().bottom_shear[0]
    );
    assert_eq!(checked, steps / 100);
    assert!(
        auto_builds as usize > steps / 2,
        "only {auto_builds} rebuilds with the small skin"
    );
}

/// Vertical momentum of all particles, g cm/s.
fn momentum_y(sim: &Simulation) -> f64 {
    (0..sim.particles().len())
        .map(|i| sim.particles().mass[i] * sim.velocity(i).1)
        .sum()
}

/// Truth (docs/physics.md §16.3): a bed at rest on the fixed plate, periodic in x (no side walls,
/// no Janssen screening), is held up by the plate alone, so the time-mean force of the plate on it
/// is its weight M g, up to the change ΔP of the bed's vertical momentum over the averaging time T
/// (Newton's second law for the whole bed: the disk–disk forces cancel in pairs).
#[test]
fn static_bed_pressure_equals_weight() {
    // quick.toml: N = 100 disks, W = 1; relax with fixed plates for the paper's 1e5 steps, and
    // on in pieces of 1e4 while a disk still moves (22 of 24 seeds are at rest after 1e5 steps,
    // the others by 1.4e5: a late rattler), then average over 1e5 steps (0.5 s, many periods of
    // the bed's slow elastic breathing mode).
    let avg = 100_000;
    let scene = Scene::from_toml(include_str!("../configs/quick.toml"), Origin::Default, &[])
        .expect("quick.toml");
    assert!(scene.drive.amplitude > 0.0 && scene.geometry.gravity == G);
    let mut sim = grainbox::run::protocol::build(&scene).expect("insertion");
    let speed = |sim: &Simulation| {
        (0..sim.particles().len())
            .map(|i| sim.velocity(i).0.hypot(sim.velocity(i).1))
            .fold(0.0, f64::max)
    };
    let mut relax = 0;
    while relax < 100_000 || (speed(&sim) >= 0.5 && relax < 300_000) {
        for _ in 0..10_000 {
            sim.step();
        }
        relax += 10_000;
    }
    assert!(sim.plates().drive_start.is_none(), "plates must stay fixed");
    let v_max = speed(&sim);
    let p0 = momentum_y(&sim);
    let mut sum = 0.0;
    for _ in 0..avg {
        sim.step();
        sum += sim.bottom_force();
    }
    let dp = momentum_y(&sim) - p0;
    let w = scene.geometry.width;
    let weight = sim.particles().total_mass() * G / w;
    let pressure = sum / avg as f64 / w;
    let t_avg = avg as f64 * sim.dt();
    let inertial = dp / (t_avg * weight * w);
    eprintln!(
        "static bed: N = {}, relaxed {relax} steps (max speed {v_max:.2e} cm/s), averaged over \
         {avg} steps: p_o = {pressure:.4} dyn/cm, M g/W = {weight:.4} dyn/cm, ratio {:.7}; \
         ΔP/(T M g) = {inertial:+.2e}, momentum-balance residual {:+.1e}",
        sim.particles().len(),
        pressure / weight,
        pressure / weight - 1.0 - inertial
    );
    assert!(
        sim.neighbors().top.is_empty(),
        "the top plate must be out of reach"
    );
    assert!(
        v_max < 0.5,
        "the bed is not at rest: max speed {v_max} cm/s"
    );
    assert!(
        (pressure / weight - 1.0).abs() < 1e-3,
        "p_o/(M g/W) = {}",
        pressure / weight
    );
    // The same balance including the momentum change, much tighter (Gear is not exactly
    // momentum-conserving step by step, but its error does not accumulate).
    assert!(
        (pressure / weight - 1.0 - inertial).abs() < 1e-5,
        "mean plate force − M g = {:.3e} M g but ΔP/T = {inertial:.3e} M g",
        pressure / weight - 1.0
    );
}

/// Truth: the spring–dashpot analytics (docs/physics.md §9.1) again. The paper's law evaluated once
/// per step misses part of the dashpot's jump at each end of a contact (first order in dt, ≈ γ_n dt
/// at worst); `contact.onset_correction` accounts for the partial step and must remove that error
/// for both integrators, for particle–particle and particle–plate collisions, at the paper's dt,
/// with friction and without (μ = 0 takes the engine's frictionless pair path).
#[test]
fn onset_correction_removes_the_first_order_error() {
    use grainbox::model::integrate::Integrator;
    use grainbox::study::accuracy::{restitution, Disk, Partner};
    let disk = Disk {
        radius: A,
        density: RHO,
    };
    for (integrator, mu) in [
        (Integrator::Gear5, MU),
        (Integrator::VelocityVerlet, MU),
        (Integrator::Gear5, 0.0),
    ] {
        for partner in [Partner::Disk, Partner::Plate] {
            let plain = restitution(&law(GAMMA_N, mu, true), disk, partner, DT, integrator, 20);
            let mut corrected_law = law(GAMMA_N, mu, true);
            corrected_law.onset_correction = true;
            let corrected = restitution(&corrected_law, disk, partner, DT, integrator, 20);
            eprintln!(
                "{integrator:?} μ = {mu} {}: worst |e - e_analytic| {:.2e} plain, {:.2e} with onset correction",
                partner.label(),
                plain.worst,
                corrected.worst
            );
            assert!(
                plain.worst > 3e-4,
                "the plain law should show the onset error"
            );
            assert!(
                corrected.worst < 3e-5 && corrected.worst < plain.worst / 20.0,
                "{integrator:?} μ = {mu} {}: {} vs {}",
                partner.label(),
                corrected.worst,
                plain.worst
            );
        }
    }
}
