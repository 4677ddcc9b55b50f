//! The Hertz–Mindlin law (`contact.law = "hertz-mindlin"`, docs/physics.md §17) in the engine,
//! against independent truths: the closed-form elastic Hertz collision (contact time ∝ v^{−1/5}
//! with its prefactor, largest overlap), the damped law's speed-dependent restitution from a
//! separate Runge–Kutta integration of the one-dimensional contact (`HertzMindlin::impact`, no
//! code shared with the engine), energy conservation without damping, and the rolling speed
//! 2/3 v₀ a sliding disk reaches on a plate. Run with `--nocapture` to see the numbers.

use std::f64::consts::PI;

use grainbox::model::hertz::{HertzMindlin, ELASTIC_TIME_FACTOR};
use grainbox::model::integrate::Integrator;
use grainbox::run::experiment::{Body, Experiment, Setup, FAR};

const RHO: f64 = 0.1;
const A: f64 = 0.1;

/// The constants of `configs/lee_hertz.toml`.
fn law(gamma_n: f64, mu: f64) -> HertzMindlin {
    HertzMindlin {
        k_n: 1.6667e7,
        k_s: 1.6667e7,
        gamma_n,
        mu,
        shear_truncation: true,
    }
}

fn setup(dt: f64, gravity: f64) -> Setup {
    Setup {
        density: RHO,
        width: 100.0,
        plate_gap: FAR,
        gravity,
        dt,
        integrator: Integrator::Gear5,
    }
}

/// Two disks of radius A approaching head-on at relative speed `v` (cm/s), no gravity: the
/// contact time (interpolated zero crossings of the overlap), largest overlap and restitution.
fn pp_collision(l: HertzMindlin, v: f64, dt: f64, integrator: Integrator) -> (f64, f64, f64) {
    let gap = v * 20.0 * dt;
    let (x1, x2) = (50.0 - A - 0.5 * gap, 50.0 + A + 0.5 * gap);
    let bodies = [
        Body::moving(x1, 50.0, A, 0.5 * v, 0.0),
        Body::moving(x2, 50.0, A, -0.5 * v, 0.0),
    ];
    let mut e = Experiment::new(
        l,
        &bodies,
        Setup {
            integrator,
            ..setup(dt, 0.0)
        },
    );
    let (mut prev, mut t, mut start, mut end, mut max) = (-gap, 0.0, None, None, 0.0_f64);
    let mut ov = Vec::new();
    while end.is_none() {
        e.step();
        t += dt;
        e.overlaps(&mut ov);
        let d = ov[0];
        max = max.max(d);
        let cross = t - dt + dt * prev / (prev - d);
        if start.is_none() && prev <= 0.0 && d > 0.0 {
            start = Some(cross);
        }
        if start.is_some() && prev > 0.0 && d <= 0.0 {
            end = Some(cross);
        }
        prev = d;
        assert!(t < 1.0, "no collision");
    }
    for _ in 0..5 {
        e.step();
    }
    let u = e.velocity(1).0 - e.velocity(0).0;
    (end.unwrap() - start.unwrap(), max, u / v)
}

/// A disk of radius A falling at `v` (cm/s) onto the fixed bottom plate, no gravity: the
/// restitution.
fn plate_collision(l: HertzMindlin, v: f64, dt: f64) -> f64 {
    let body = Body::moving(10.0, A + 20.0 * v * dt, A, 0.0, -v);
    let mut e = Experiment::new(l, &[body], setup(dt, 0.0));
    let mut ov = Vec::new();
    let mut touched = false;
    loop {
        e.step();
        e.overlaps(&mut ov);
        touched |= ov[0] > 0.0;
        if touched && ov[0] < -v * 5.0 * dt {
            return e.velocity(0).1 / v;
        }
        assert!(e.steps() < 10_000_000, "no bounce");
    }
}

fn mass(a: f64) -> f64 {
    RHO * PI * a * a
}

/// Elastic contact time t_c = 2.943 δ_max/v with δ_max = (5 m_e v²/(4 k_n √R_e))^{2/5}: the
/// engine within 2·10⁻⁴ of it at three speeds two decades apart, and the log–log slope of t_c
/// against v is −1/5.
#[test]
fn elastic_contact_time_scales_as_v_to_the_minus_one_fifth() {
    let l = law(0.0, 0.0);
    let (m_e, r_e) = (0.5 * mass(A), 0.5 * A);
    let speeds = [1.0, 10.0, 100.0];
    let mut times = Vec::new();
    for v in speeds {
        let truth = l.elastic_impact(m_e, r_e, v);
        let dt = truth.contact_time / 2000.0;
        let (t_c, max, e) = pp_collision(l, v, dt, Integrator::Gear5);
        eprintln!(
            "v = {v} cm/s: t_c = {t_c:.6e} s (closed form {:.6e}), δ_max = {max:.6e} cm ({:.6e}), e = {e:.7}",
            truth.contact_time, truth.max_overlap
        );
        assert!(
            (t_c / truth.contact_time - 1.0).abs() < 2e-4,
            "{t_c} vs {truth:?}"
        );
        assert!((max / truth.max_overlap - 1.0).abs() < 1e-4);
        assert!((e - 1.0).abs() < 1e-4, "elastic: e = {e}");
        // The prefactor itself: t_c v / δ_max.
        assert!((t_c * v / max / ELASTIC_TIME_FACTOR - 1.0).abs() < 3e-4);
        times.push(t_c);
    }
    let slope = (times[2] / times[0]).ln() / (speeds[2] / speeds[0]).ln();
    eprintln!("log-log slope of t_c(v): {slope:.5}");
    assert!((slope + 0.2).abs() < 1e-3, "slope {slope}");
}

/// Damped restitution at three impact speeds against the converged one-dimensional reference
/// (Runge–Kutta, `HertzMindlin::impact`): within 2·10⁻⁴ with Gear-5 and with velocity Verlet at
/// t_c/200, for two disks and for a disk on a plate, and falling with the speed as the damped
/// Hertz law's does (1 − e ∝ v^{1/5}).
#[test]
fn damped_restitution_follows_the_reference_at_three_speeds() {
    let l = law(4.4323e4, 0.0);
    let (m_e, r_e) = (0.5 * mass(A), 0.5 * A);
    let mut last = 1.0;
    for v in [2.0, 10.0, 50.0] {
        let truth = l.impact(m_e, r_e, v);
        for integ in [Integrator::Gear5, Integrator::VelocityVerlet] {
            let dt = truth.contact_time / 200.0;
            let (t_c, _, e) = pp_collision(l, v, dt, integ);
            eprintln!(
                "v = {v} cm/s, {integ:?}: e = {e:.6} (reference {:.6}), t_c = {t_c:.5e} s ({:.5e})",
                truth.restitution, truth.contact_time
            );
            assert!(
                (e - truth.restitution).abs() < 2e-4,
                "{integ:?} v = {v}: {e} vs {truth:?}"
            );
            assert!((t_c / truth.contact_time - 1.0).abs() < 5e-3);
        }
        assert!(truth.restitution < last, "e must fall with the speed");
        last = truth.restitution;
        // A disk on a plate: m_e = m, R_e = a.
        let wall = l.impact(mass(A), A, v);
        let e_w = plate_collision(l, v, wall.contact_time / 200.0);
        eprintln!(
            "v = {v} cm/s, plate: e_w = {e_w:.6} (reference {:.6})",
            wall.restitution
        );
        assert!(
            (e_w - wall.restitution).abs() < 2e-4,
            "plate v = {v}: {e_w} vs {wall:?}"
        );
    }
    // The paper-matched constants: e ≈ 0.960 at the paper's plate speed 6.28 cm/s (mean disk).
    let e = l.impact(m_e, r_e, 2.0 * PI).restitution;
    assert!((e - 0.960).abs() < 3e-3, "{e}");
}

/// Without damping or friction, a disk bouncing on the bottom plate under gravity beside a
/// second disk it hits keeps its total energy (kinetic + potential + the Hertzian springs'
/// (2/5) k_n √R_e δ^{5/2}): the largest drift over many contacts falls with dt at Gear-5's
/// order in a contact (log₂ of the ratio per halving ≥ 1.5) and is below 10⁻⁶ at dt = 5·10⁻⁷ s.
#[test]
fn energy_is_conserved_without_damping() {
    let l = law(0.0, 0.0);
    let drift = |dt: f64| {
        let bodies = [
            Body::moving(10.0, 0.5, A, 3.0, 0.0),
            Body::moving(10.5, 0.8, 0.08, -2.0, 0.0),
        ];
        let mut e = Experiment::new(l, &bodies, setup(dt, 981.0));
        let e0 = e.energy();
        let (mut worst, mut touching, mut ov) = (0.0_f64, 0.0, Vec::new());
        for _ in 0..(0.4 / dt) as usize {
            e.step();
            e.overlaps(&mut ov);
            touching += ov.iter().filter(|&&d| d > 0.0).count() as f64 * dt;
            worst = worst.max((e.energy() / e0 - 1.0).abs());
        }
        (worst, touching)
    };
    let runs: Vec<(f64, f64)> = [2e-6, 1e-6, 5e-7].iter().map(|&dt| drift(dt)).collect();
    for (dt, (w, t)) in [2e-6, 1e-6, 5e-7].iter().zip(&runs) {
        eprintln!("dt = {dt:e} s: largest energy drift {w:.3e} over {t:.3e} s of contact");
    }
    assert!(runs[2].1 > 2e-3, "the disks must touch: {:?}", runs[2]);
    let order = (runs[0].0 / runs[2].0).log2() / 2.0;
    eprintln!("drift order in dt: {order:.2}");
    assert!(order > 1.5, "{runs:?}");
    assert!(runs[2].0 < 1e-6, "{runs:?}");
}

/// A disk set down on the plate sliding at v₀ without spin rolls, once the slip has stopped, at
/// v₀/(1 + I/(m a²)) = 2/3 v₀ with a ω = v: friction's impulse is all that acts, whatever the
/// law's tangential stiffness.
#[test]
fn a_sliding_disk_rolls_at_two_thirds_of_its_speed() {
    let l = law(4.4323e4, 0.2);
    let (g, v0) = (981.0, 10.0);
    // Rest overlap m g = k_n √a δ^{3/2}.
    let delta = (mass(A) * g / (l.k_n * A.sqrt())).powf(2.0 / 3.0);
    let mut body = Body::moving(10.0, A - delta, A, v0, 0.0);
    body.ay = 0.0;
    let mut e = Experiment::new(l, &[body], setup(2e-6, g));
    // Slip ends at t = v₀/(3 μ g) ≈ 0.017 s; the stuck shear spring then oscillates (no
    // tangential damping, as in the linear law) about rolling, with a period near 1 ms: the
    // speeds are averaged over 0.03–0.06 s.
    let (mut vx, mut w, mut n) = (0.0, 0.0, 0.0);
    for k in 0..30_000 {
        e.step();
        if k >= 15_000 {
            vx += e.velocity(0).0;
            w += e.spin(0);
            n += 1.0;
        }
    }
    let (vx, w) = (vx / n, w / n);
    eprintln!(
        "mean v = {vx:.6} cm/s (2/3 v0 = {:.6}), mean -a w = {:.6}",
        2.0 * v0 / 3.0,
        -A * w
    );
    assert!((vx / (2.0 * v0 / 3.0) - 1.0).abs() < 1e-4, "{vx}");
    // Rolling without slip (ω negative for motion in +x with ŝ's convention: a ω = −v).
    assert!((A * w.abs() / vx - 1.0).abs() < 1e-4, "{w}");
}

mod common;
use common::bin;

fn config(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
}

/// `grainbox check`'s "particle-particle t_c, e" numbers for a config.
fn pp_collision_of(name: &str) -> (f64, f64) {
    let o = bin().arg("check").arg(config(name)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let line = text
        .lines()
        .find(|l| l.starts_with("particle-particle t_c, e"))
        .unwrap_or_else(|| panic!("no pp line in {text}"));
    let rest = line.trim_start_matches("particle-particle t_c, e").trim();
    let mut it = rest
        .split([' ', ','])
        .filter(|s| !s.is_empty() && *s != "s");
    let t_c: f64 = it.next().unwrap().parse().unwrap();
    let e: f64 = it.next().unwrap().parse().unwrap();
    (t_c, e)
}

/// `configs/lee_hertz.toml` is the paper's scene with the Hertzian law matched to the linear
/// one: the same contact time and restitution for two mean disks at the plate's speed (what
/// `check` prints for each), and it runs end to end, its file naming the law.
#[test]
fn lee_hertz_is_matched_to_the_linear_law_and_runs() {
    let (t_lin, e_lin) = pp_collision_of("lee_A0.01_f100.toml");
    let (t_hz, e_hz) = pp_collision_of("lee_hertz.toml");
    eprintln!("linear t_c = {t_lin:e} s, e = {e_lin}; hertz t_c = {t_hz:e} s, e = {e_hz}");
    assert!((t_hz / t_lin - 1.0).abs() < 1e-3, "{t_hz} vs {t_lin}");
    assert!((e_hz - e_lin).abs() < 1e-4, "{e_hz} vs {e_lin}");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("hz.h5");
    let o = bin()
        .arg("run")
        .arg(config("lee_hertz.toml"))
        .args(["-q", "-o"])
        .arg(&out)
        .args(["--set", "run.warmup_cycles=1"])
        .args(["--set", "run.measure_cycles=4"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = grainbox::io::runfile::RunFile::open(&out).unwrap();
    let law = f.config["contact"]["law"].as_str().unwrap().to_string();
    assert_eq!(law, "hertz-mindlin");
    // Four measured cycles of 100 samples; the bed's expansion y_exp stays within a few plate
    // amplitudes (A = 0.01 cm) of rest, as the linear law's does.
    let y = &f.series.y_exp;
    assert_eq!(y.len(), 400);
    let worst = y.iter().fold(0.0_f64, |m, &y| m.max(y.abs()));
    assert!(worst < 0.2, "|y_exp| up to {worst} cm");
}

/// Bad values for the second law get one line naming the key, exit 2.
#[test]
fn bad_law_values_are_refused_in_one_line() {
    let cases: &[(&[&str], &str)] = &[
        (&["contact.law=\"hooke\""], "contact.law"),
        (
            &["contact.onset_correction=true"],
            "contact.onset_correction",
        ),
        (&["run.dt=\"auto\""], "run.dt"),
        // Above the stability limit (4.0e-5 s for the smallest disks at 10 v_w).
        (&["run.dt=1e-4"], "run.dt"),
        (&["contact.k_n=-1e7"], "contact.k_n"),
        (&["contact.gamma_n=-1"], "contact.gamma_n"),
    ];
    for (sets, key) in cases {
        let mut c = bin();
        c.arg("check").arg(config("lee_hertz.toml"));
        for s in *sets {
            c.args(["--set", s]);
        }
        let o = c.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert!(err.contains(key), "{sets:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{sets:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
