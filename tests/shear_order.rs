//! Convergence order of the tangential history (docs/physics.md §5.1): stick–slip collisions,
//! whose slip reverses during the contact, integrated at a ladder of steps and compared with
//! the dt → 0 limit (velocity Verlet with the onset correction at dt = 10⁻⁸ s, whose error is
//! second order, ~10⁻⁸ of the scales there). The order is the log–log slope of the error
//! over dt. Run with `cargo test --release --test shear_order -- --nocapture` to see the
//! tables.

use grainbox::model::contact::CundallStrack;
use grainbox::model::integrate::Integrator;
use grainbox::run::experiment::{Body, Experiment, Setup, FAR};

/// The paper's law (k_n = k_s = 10⁵ dyn/cm, γ_n = 200 1/s, μ = 0.2, truncated history), or
/// with friction `mu`.
fn law(onset: bool, mu: f64) -> CundallStrack {
    CundallStrack {
        k_n: 1e5,
        k_s: 1e5,
        gamma_n: 200.0,
        mu,
        shear_truncation: true,
        onset_correction: onset,
    }
}

/// Duration of every run, s: the contact (≈ 4–6·10⁻⁴ s) and the approach fit well inside, and
/// it is a whole number of every step of the ladder.
const T: f64 = 2e-3;

/// The steps of the ladder, s (the paper's 5·10⁻⁶ s in the middle).
const DTS: [f64; 6] = [2e-5, 1e-5, 5e-6, 2.5e-6, 1.25e-6, 6.25e-7];

/// The dt → 0 reference's step, s.
const DT_REF: f64 = 1e-8;

/// Speed and spin scales of the cases: 20 cm/s, 50 rad/s.
const SPEED: f64 = 20.0;
const SPIN: f64 = 50.0;

/// A collision case: its bodies (no gravity, far from the plates unless it is the plate case).
#[derive(Clone, Copy)]
enum Case {
    /// The stick–slip pair: disks a = 0.1 and 0.08 cm, disk 1 at +20 cm/s spinning at 50 rad/s,
    /// impact parameter 0.5 (a₁ + a₂) (disk 1 below the line of disk 2's centre), disk 2 at
    /// rest; disk 2 leaves spinning at 29.89 rad/s.
    Pair,
    /// A disk a = 0.1 cm hitting the bottom plate at (10, −20) cm/s spinning at −50 rad/s: the
    /// contact point slips at +5 cm/s, sticks early and springs back.
    Plate,
    /// [`Case::Plate`] with μ = 10: the contact sticks from the touch until the dashpot turns
    /// F_n attractive near the end, where the Coulomb limit μ|F_n| passes through zero.
    StuckPlate,
    /// [`Case::Pair`] without friction (μ = 0): the normal force alone, on an oblique (curved)
    /// approach.
    SmoothPair,
}

/// The post-collision state: each disk's (v_x, v_y, ω), cm/s and rad/s, after time [`T`];
/// and how often the contact's slip rate changed sign while touching (≥ 1: stick–slip).
fn run(case: Case, integrator: Integrator, onset: bool, dt: f64) -> (Vec<[f64; 3]>, usize) {
    run_at(case, integrator, onset, dt, 0.0)
}

/// [`run`] with the first touch `shift` cm further away (`shift`/20 s later for both cases'
/// 20 cm/s approach), to move the touch's phase within a step.
fn run_at(
    case: Case,
    integrator: Integrator,
    onset: bool,
    dt: f64,
    shift: f64,
) -> (Vec<[f64; 3]>, usize) {
    let setup = Setup {
        density: 0.1,
        width: 20.0,
        plate_gap: FAR,
        gravity: 0.0,
        dt,
        integrator,
    };
    let body = |x, y, radius, v, omega| Body {
        x,
        y,
        radius,
        v,
        omega,
        ay: 0.0,
    };
    let bodies = match case {
        Case::Pair | Case::SmoothPair => {
            let (a1, a2): (f64, f64) = (0.1, 0.08);
            let b = 0.5 * (a1 + a2);
            // Disk 1 starts 0.004 cm (2·10⁻⁴ s) short of the touch along x.
            let x0 = ((a1 + a2) * (a1 + a2) - b * b).sqrt() + 0.004 + shift;
            vec![
                body(5.0 - x0, 5.0 - b, a1, [SPEED, 0.0], SPIN),
                body(5.0, 5.0, a2, [0.0, 0.0], 0.0),
            ]
        }
        Case::Plate | Case::StuckPlate => {
            vec![body(5.0, 0.1 + 0.004 + shift, 0.1, [10.0, -SPEED], -SPIN)]
        }
    };
    let radii: Vec<f64> = bodies.iter().map(|b| b.radius).collect();
    let mu = match case {
        Case::StuckPlate => 10.0,
        Case::SmoothPair => 0.0,
        Case::Pair | Case::Plate => 0.2,
    };
    let mut e = Experiment::new(law(onset, mu), &bodies, setup);
    let steps = (T / dt).round() as u64;
    let (mut last, mut reversals) = (0.0, 0);
    for _ in 0..steps {
        e.step();
        // The slip rate at the contact point while touching (docs/physics.md §3, §7).
        let slip = match case {
            Case::Pair | Case::SmoothPair => {
                let (dx, dy) = (e.dx(0, 1), e.y(0) - e.y(1));
                let d = (dx * dx + dy * dy).sqrt();
                let (sx, sy) = (dy / d, -dx / d);
                let ((u0, v0), (u1, v1)) = (e.velocity(0), e.velocity(1));
                let touching = d < radii[0] + radii[1];
                touching.then(|| {
                    (u0 - u1) * sx + (v0 - v1) * sy + radii[0] * e.spin(0) + radii[1] * e.spin(1)
                })
            }
            Case::Plate | Case::StuckPlate => {
                (e.y(0) < radii[0]).then(|| e.velocity(0).0 + radii[0] * e.spin(0))
            }
        };
        if let Some(s) = slip {
            if s * last < 0.0 {
                reversals += 1;
            }
            last = s;
        }
    }
    assert!(!e.failed());
    let state = (0..e.len())
        .map(|i| {
            let (vx, vy) = e.velocity(i);
            [vx, vy, e.spin(i)]
        })
        .collect();
    (state, reversals)
}

/// Largest errors of the speeds (cm/s) and spins (rad/s) of `got` against `reference`.
fn errors(got: &[[f64; 3]], reference: &[[f64; 3]]) -> (f64, f64) {
    let (mut v, mut w) = (0.0f64, 0.0f64);
    for (g, r) in got.iter().zip(reference) {
        v = v.max((g[0] - r[0]).abs()).max((g[1] - r[1]).abs());
        w = w.max((g[2] - r[2]).abs());
    }
    (v, w)
}

/// Least-squares slope of log(err) over log(dt).
fn slope(dts: &[f64], errs: &[f64]) -> f64 {
    let n = dts.len() as f64;
    let (xs, ys): (Vec<f64>, Vec<f64>) =
        dts.iter().zip(errs).map(|(d, e)| (d.ln(), e.ln())).unzip();
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

/// The ladder of one case: per integrator, the errors (speed, spin) at each dt.
struct Ladder {
    gear: Vec<(f64, f64)>,
    verlet: Vec<(f64, f64)>,
}

fn ladder(case: Case, onset: bool, label: &str) -> Ladder {
    let (reference, reversals) = run(case, Integrator::VelocityVerlet, true, DT_REF);
    assert!(
        reversals >= 1,
        "{label}: the slip never reverses (not stick–slip)"
    );
    eprintln!("{label} (onset correction {onset}): reference {reference:?}");
    let mut l = Ladder {
        gear: Vec::new(),
        verlet: Vec::new(),
    };
    eprintln!("  dt        Gear-5 |Δv|  Gear-5 |Δω|  Verlet |Δv|  Verlet |Δω|");
    for &dt in &DTS {
        let g = errors(&run(case, Integrator::Gear5, onset, dt).0, &reference);
        let v = errors(
            &run(case, Integrator::VelocityVerlet, onset, dt).0,
            &reference,
        );
        eprintln!(
            "  {dt:.3e}  {:.3e}    {:.3e}    {:.3e}    {:.3e}",
            g.0, g.1, v.0, v.1
        );
        l.gear.push(g);
        l.verlet.push(v);
    }
    let s = |e: &[(f64, f64)], f: fn(&(f64, f64)) -> f64| {
        slope(&DTS, &e.iter().map(f).collect::<Vec<f64>>())
    };
    eprintln!(
        "  slopes: Gear-5 v {:.2} ω {:.2}; Verlet v {:.2} ω {:.2}",
        s(&l.gear, |e| e.0),
        s(&l.gear, |e| e.1),
        s(&l.verlet, |e| e.0),
        s(&l.verlet, |e| e.1)
    );
    l
}

/// Error of a ladder at `dt`: (speed, spin).
fn at(l: &[(f64, f64)], dt: f64) -> (f64, f64) {
    l[DTS.iter().position(|&d| d == dt).unwrap()]
}

/// The paper's step, s.
const PAPER_DT: f64 = 5e-6;

/// Geometric mean of `errs`.
fn geomean(errs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = errs.collect();
    (v.iter().map(|e| e.ln()).sum::<f64>() / v.len() as f64).exp()
}

/// Truth: the dt → 0 limit (Verlet at 10⁻⁸ s). The stick–slip pair with the paper's law
/// as it stands (no onset correction): with the history's increment (docs/physics.md §5.1)
/// Gear-5's post-collision spins and speeds at the paper's dt are within 5·10⁻⁴ of the scales
/// (the end-of-step rule was 0.87 rad/s off in ω₂, 1.7·10⁻² of 50 rad/s) and no worse than
/// velocity Verlet's but for the phase of the contact's events (a factor 1.5 allowed; measured
/// 1.05 in ω, 1.03 in v).
#[test]
fn issue_pair_at_the_papers_dt() {
    let l = ladder(Case::Pair, false, "pair");
    let (g, v) = (at(&l.gear, PAPER_DT), at(&l.verlet, PAPER_DT));
    assert!(g.0 < 5e-4 * SPEED && g.1 < 5e-4 * SPIN, "Gear-5 {g:?}");
    assert!(
        g.0 < 1.5 * v.0 && g.1 < 1.5 * v.1,
        "Gear-5 {g:?}, Verlet {v:?}"
    );
}

/// Truth: the dt → 0 limit. The stick–slip pair with the onset correction: Gear-5 converges at
/// second order where the error is asymptotic (errors falling at least as dt^1.9 over the
/// ladder's three smallest steps, 2.5·10⁻⁶…6.25·10⁻⁷ s; measured 2.11 in v and ω), within
/// 5·10⁻⁴ of the scales at the paper's dt and no worse there than Verlet (measured 7.96·10⁻⁴
/// cm/s and 2.33·10⁻² rad/s against 9.12·10⁻⁴ and 2.49·10⁻²). Above 2.5·10⁻⁶ s the spin's
/// error is not yet asymptotic (3.8·10⁻² rad/s at 10⁻⁵ s, 1.8·10⁻³ at 2·10⁻⁵ s through a
/// cancellation), so the whole ladder's slope is 0.62. This ladder's touch falls on a force
/// evaluation (its approach lasts a whole number of each step); before the law knew a
/// contact's first step from its history (docs/physics.md §5.1) that touch was missed and
/// the ladder's slopes were 1.69 in v and 1.74 in ω, with a first-order error on that touch.
#[test]
fn stick_slip_pair_converges() {
    let l = ladder(Case::Pair, true, "pair");
    let (g, v) = (at(&l.gear, PAPER_DT), at(&l.verlet, PAPER_DT));
    assert!(g.0 < 5e-4 * SPEED && g.1 < 5e-4 * SPIN, "Gear-5 {g:?}");
    assert!(
        g.0 <= 1.01 * v.0 && g.1 <= 1.01 * v.1,
        "Gear-5 {g:?}, Verlet {v:?}"
    );
    let fine = &DTS[3..];
    let speed: Vec<f64> = l.gear[3..].iter().map(|e| e.0).collect();
    let spin: Vec<f64> = l.gear[3..].iter().map(|e| e.1).collect();
    let (s_v, s_w) = (slope(fine, &speed), slope(fine, &spin));
    assert!(s_v > 1.9 && s_w > 1.9, "slopes {s_v} {s_w}");
}

/// Truth: the dt → 0 limit. A touch that falls on a force evaluation, without friction (the
/// pair's oblique approach, [`Case::SmoothPair`]): the evaluation at the touch sees the disks
/// apart, the next sees δ a little above |v_n| dt (the approach's curvature), and the onset
/// correction must still take that step for the contact's first. It knows from the history
/// (+0 while apart, docs/physics.md §5.1): Gear-5's speeds within 2·10⁻⁶ of the scale at the
/// paper's dt and half of it (measured 5.5·10⁻⁷ and 7.7·10⁻⁸; 3.3·10⁻⁴ and 1.4·10⁻⁴, first
/// order, when the step was recognised by δ < |v_n| dt alone).
#[test]
fn a_touch_on_an_evaluation_is_a_first_step() {
    let (reference, _) = run(Case::SmoothPair, Integrator::VelocityVerlet, true, DT_REF);
    for dt in [PAPER_DT, PAPER_DT / 2.0] {
        let (v, w) = errors(
            &run(Case::SmoothPair, Integrator::Gear5, true, dt).0,
            &reference,
        );
        eprintln!("smooth pair, touch on an evaluation, dt {dt:e}: |Δv| {v:.3e} cm/s");
        assert!(v < 2e-6 * SPEED && w == 0.0, "dt {dt}: {v} {w}");
    }
}

/// Truth: the dt → 0 limit. The stick–slip disk–plate collision with the onset correction:
/// Gear-5 converges at second order (measured slope 2.07 in v and ω, Verlet 1.16; demanded
/// 1.9, and the error at the smallest dt below 1/100 of the largest's), over the ladder at
/// least as close to the limit as Verlet (geometric means of the errors within a factor 1.5
/// of Verlet's). Before the history restarted where the Coulomb limit passes zero
/// (docs/physics.md §5.1) the slope was 1.72. At the paper's dt Gear-5 is 1.0·10⁻² rad/s
/// off, Verlet 2.7·10⁻² (without the shear history's onset weighting both were 0.17–0.19
/// rad/s off).
#[test]
fn stick_slip_plate_converges() {
    let l = ladder(Case::Plate, true, "plate");
    for (k, f) in [(0, SPEED), (1, SPIN)] {
        let pick = |e: &(f64, f64)| if k == 0 { e.0 } else { e.1 };
        let g: Vec<f64> = l.gear.iter().map(pick).collect();
        let v: Vec<f64> = l.verlet.iter().map(pick).collect();
        assert!(slope(&DTS, &g) > 1.9, "order {} ({k})", slope(&DTS, &g));
        assert!(g[g.len() - 1] < g[0] / 100.0, "{g:?}");
        let ratio = geomean(g.iter().copied()) / geomean(v.iter().copied());
        assert!(ratio < 1.5, "Gear-5 / Verlet {ratio} ({k})");
        assert!(g[0] < 0.05 * f);
    }
}

/// Truth: the dt → 0 limit at the same touch phase. The worst error over eight phases of the
/// touch within a step ((k + ½)/8 of a step's travel further away), both stick–slip cases,
/// both integrators, with the onset correction: within 10⁻³ of the speed and spin scales at
/// the paper's dt (measured, Gear-5: pair 4.8·10⁻⁴, plate 1.6·10⁻⁴ of the spin scale; 4.8·10⁻⁴
/// and 9.5·10⁻⁴ before the history restarted where the Coulomb limit passes zero, 9.9·10⁻⁴ and
/// 4.3·10⁻³ without the shear history's onset weighting, docs/physics.md §5.1), and falling
/// with dt (error at 6.25·10⁻⁷ s below 1/20 of that at 2·10⁻⁵ s, both integrators; for Gear-5
/// below 1/25 of that at the paper's dt, a slope above 1.5: measured 1/44 and 1/34, slopes 1.82
/// and 1.70, where they were 1.04 and 1.12 before the restart). Verlet's dashpot keeps a
/// first-order error (measured 1/13 and 1/9 from the paper's dt).
#[test]
fn stick_slip_worst_over_touch_phases() {
    for case in [Case::Pair, Case::Plate] {
        for integrator in [Integrator::Gear5, Integrator::VelocityVerlet] {
            let worst: Vec<f64> = [2e-5, PAPER_DT, 6.25e-7]
                .iter()
                .map(|&dt| {
                    (0..8)
                        .map(|k| {
                            let shift = (k as f64 + 0.5) / 8.0 * dt * SPEED;
                            let r = run_at(case, Integrator::VelocityVerlet, true, DT_REF, shift).0;
                            let (v, w) = errors(&run_at(case, integrator, true, dt, shift).0, &r);
                            (v / SPEED).max(w / SPIN)
                        })
                        .fold(0.0, f64::max)
                })
                .collect();
            eprintln!(
                "{integrator:?}: worst over 8 touch phases at 2e-5, 5e-6, 6.25e-7 s: {worst:?}"
            );
            assert!(worst[1] < 1e-3, "{integrator:?} {worst:?}");
            assert!(worst[2] < worst[0] / 20.0, "{integrator:?} {worst:?}");
            if integrator == Integrator::Gear5 {
                assert!(worst[2] < worst[1] / 25.0, "{worst:?}");
            }
        }
    }
}

/// Truth: the dt → 0 limit at the same touch phase. A contact that sticks to its end
/// ([`Case::StuckPlate`], μ = 10), with the onset correction: where the dashpot turns F_n
/// attractive, the Coulomb limit passes through zero and the history restarts there
/// (`CundallStrack`'s onset variant, docs/physics.md §5.1). Sampled once a step, the zero
/// was missed and the spring kept the last sampled limit, μ k_n v_n dt/k_s: the spin left
/// 3.8 % off at the paper's dt and fell as dt (Gear-5, worst over these phases, of the spin
/// scale: 3.8·10⁻², 1.7·10⁻², 8.5·10⁻³ at 5·10⁻⁶, 2.5·10⁻⁶, 1.25·10⁻⁶ s; slope 1.08).
/// Demanded: within 10⁻² at the paper's dt and a slope above 1.5 (measured with the restart:
/// 7.2·10⁻³, 7.7·10⁻⁴, 3.5·10⁻⁴; slope 2.2).
#[test]
fn a_contact_stuck_to_its_end_restarts_where_the_limit_passes_zero() {
    let dts = [PAPER_DT, 2.5e-6, 1.25e-6];
    let worst: Vec<f64> = dts
        .iter()
        .map(|&dt| {
            (0..8)
                .map(|k| {
                    let shift = (k as f64 + 0.5) / 8.0 * dt * SPEED;
                    let case = Case::StuckPlate;
                    let r = run_at(case, Integrator::VelocityVerlet, true, DT_REF, shift).0;
                    let (v, w) = errors(&run_at(case, Integrator::Gear5, true, dt, shift).0, &r);
                    (v / SPEED).max(w / SPIN)
                })
                .fold(0.0, f64::max)
        })
        .collect();
    eprintln!("stuck plate, Gear-5: worst over 8 touch phases at {dts:?} s: {worst:?}");
    assert!(worst[0] < 1e-2, "{worst:?}");
    assert!(slope(&dts, &worst) > 1.5, "order {}", slope(&dts, &worst));
}
