//! Sidewalls (`box.sidewalls`, `box.sidewalls_move`, docs/physics.md §20): a disk bouncing
//! between them against the plates' closed-form restitution, an oblique impact against the same
//! impact on a plate turned by 90°, no pair across the walls, the work–energy ledger with moving
//! walls, and the refusals.

mod common;

use std::f64::consts::PI;
use std::path::Path;

use grainbox::engine::step::Simulation;
use grainbox::model::contact::{Collision, CundallStrack};
use grainbox::model::state::Particles;
use grainbox::model::wall::{Plates, Sidewalls};
use grainbox::run::protocol;

use common::quick;

const RHO: f64 = 0.1;
const DT: f64 = 5e-6;

fn law(gamma_n: f64, mu: f64) -> CundallStrack {
    CundallStrack {
        k_n: 1e5,
        k_s: 1e5,
        gamma_n,
        mu,
        shear_truncation: true,
        onset_correction: false,
    }
}

/// Disks (x, y, a, vx, vy, ω) in a box of width `w` with fixed plates 100 cm apart, no gravity.
fn sim(bodies: &[[f64; 6]], w: f64, walls: Sidewalls, law: CundallStrack) -> Simulation {
    let a: Vec<f64> = bodies.iter().map(|b| b[2]).collect();
    let x: Vec<f64> = bodies.iter().map(|b| b[0]).collect();
    let y: Vec<f64> = bodies.iter().map(|b| b[1]).collect();
    let mut p = Particles::disks(RHO, a, &x, &y, DT);
    for (i, b) in bodies.iter().enumerate() {
        p.set_motion(i, b[3], b[4], b[5], 0.0, 0.0, DT);
    }
    let plates = Plates {
        sidewalls: walls,
        ..Plates::sine(0.0, 0.0, 100.0)
    };
    Simulation::new(p, plates, law.into(), w, 0.0, DT, 0.02)
}

fn mass(a: f64) -> f64 {
    RHO * PI * a * a
}

/// Truth: the linear spring–dashpot's restitution e_w of a disk on a rigid wall (m_e = m,
/// docs/physics.md §9.1). A disk crossing a 2 cm box at 10 cm/s bounces off the right wall, then
/// the left: its speed is e_w v₀, then e_w² v₀, to the integrator's error at the paper's dt
/// (< 2·10⁻³, as the plates' restitution in tests/physics.rs); head on, with friction, no spin
/// and no vertical velocity appear.
#[test]
fn a_disk_bounces_between_the_walls_with_the_plates_restitution() {
    let a = 0.1;
    let e_w = Collision::of(&law(200.0, 0.2), mass(a)).restitution;
    let mut s = sim(
        &[[1.0, 50.0, a, 10.0, 0.0, 0.0]],
        2.0,
        Sidewalls::Fixed,
        law(200.0, 0.2),
    );
    let mut bounces = Vec::new();
    let mut last: f64 = 10.0;
    for _ in 0..200_000 {
        s.step();
        let (vx, vy) = s.velocity(0);
        let touching = s.particles().x.value(0) < a || s.particles().x.value(0) > 2.0 - a;
        if !touching && vx.signum() != last.signum() {
            bounces.push(vx);
            last = vx;
        }
        assert!(
            vy.abs() < 1e-12 && s.spin(0).abs() < 1e-9,
            "{vy} {}",
            s.spin(0)
        );
        if bounces.len() == 2 {
            break;
        }
    }
    assert_eq!(bounces.len(), 2, "{bounces:?}");
    let want = [-e_w * 10.0, e_w * e_w * 10.0];
    for (got, want) in bounces.iter().zip(want) {
        assert!(
            ((got - want) / want).abs() < 2e-3,
            "{got} vs {want} (e_w = {e_w})"
        );
    }
    assert!(s.trouble().is_none());
}

/// Truth: symmetry. The wall at x = W is the bottom plate turned by +90°: a disk meeting it with
/// (vx, vy, ω) = (10, 3, 40) leaves as one meeting the plate with (3, −10, 40) does, its velocity
/// turned back (v_wall = (−v_plate,y, v_plate,x)). Friction slides and sticks during the contact
/// (μ = 0.5), so the tangential history is exercised.
#[test]
fn an_oblique_impact_on_a_wall_is_the_plates_turned_by_90_degrees() {
    let (a, w, law) = (0.1, 2.0, law(200.0, 0.5));
    // The touch falls mid-step (10 cm/s × 5 µs = 5·10⁻⁵ cm a step): round-off in x and y cannot
    // put the two onsets in different steps.
    let gap = 0.01 + 2.5e-5;
    let mut wall = sim(
        &[[w - a - gap, 50.0, a, 10.0, 3.0, 40.0]],
        w,
        Sidewalls::Fixed,
        law,
    );
    let mut plate = sim(
        &[[1.0, a + gap, a, 3.0, -10.0, 40.0]],
        w,
        Sidewalls::None,
        law,
    );
    for _ in 0..20_000 {
        wall.step();
        plate.step();
    }
    let (wv, pv) = (wall.velocity(0), plate.velocity(0));
    assert!(wv.0 < 0.0 && pv.1 > 0.0, "both bounced: {wv:?} {pv:?}");
    let close = |x: f64, y: f64| (x - y).abs() < 1e-9 * (1.0 + y.abs());
    assert!(close(wv.0, -pv.1) && close(wv.1, pv.0), "{wv:?} vs {pv:?}");
    assert!(
        close(wall.spin(0), plate.spin(0)),
        "{} vs {}",
        wall.spin(0),
        plate.spin(0)
    );
    // The spin changed: the tangential force acted.
    assert!((wall.spin(0) - 40.0).abs() > 1.0, "{}", wall.spin(0));
}

/// Two disks at x = 0.1 and 0.9 of a 1 cm box moving apart, each towards its wall: periodic, they
/// meet across x = 0 and collide; between walls each bounces off its own wall and no pair is ever
/// listed across the box.
#[test]
fn no_pair_reaches_across_the_walls() {
    // (Touching mid-step, 1.25·10⁻⁵ cm (half a step's travel) past 0.01 cm: the mirror images
    // touch in the same step whatever the round-off.)
    let off = 0.01 + 1.25e-5;
    let bodies = [
        [0.1 + off, 5.0, 0.1, -5.0, 0.0, 0.0],
        [0.9 - off, 5.0, 0.1, 5.0, 0.0, 0.0],
    ];
    let mut walls = sim(&bodies, 1.0, Sidewalls::Fixed, law(200.0, 0.2));
    let mut periodic = sim(&bodies, 1.0, Sidewalls::None, law(200.0, 0.2));
    let (mut across, mut met) = (0, 0);
    // 0.04 s: each has bounced and come back 0.2 cm, still more than a skin apart.
    for _ in 0..8_000 {
        walls.step();
        periodic.step();
        across += walls.neighbors().nbr().len();
        met += periodic.neighbors().contacts().len()
            + (!periodic.neighbors().nbr().is_empty()) as usize;
    }
    assert_eq!(across, 0, "a pair was listed across the walls");
    assert!(met > 0, "the periodic pair never met");
    let (v0, v1) = (walls.velocity(0).0, walls.velocity(1).0);
    assert!(v0 > 0.0 && v1 < 0.0, "each bounced off its wall: {v0} {v1}");
    assert!((v0 + v1).abs() < 1e-9, "mirror images: {v0} {v1}");
}

/// Truth: the work–energy theorem, W_walls = D_dashpots + D_friction + ΔE, with the plates and
/// the sidewalls doing the work. 16 disks between sidewalls 1 cm apart (quick.toml's law,
/// Γ = 4), relaxed 0.2 s, driven 0.05 s, then the ledger over 10⁵ steps: closes to 3·10⁻⁴ of
/// the work as the periodic box does (tests/stress.rs), fixed or moving with the plate.
#[test]
fn the_energy_ledger_closes_between_sidewalls() {
    for moving in [false, true] {
        let s = quick(&[
            "particles.count=16",
            "box.sidewalls=true",
            &format!("box.sidewalls_move={moving}"),
        ])
        .unwrap();
        let mut wall_contacts = 0;
        let (l, residual) = common::ledger_balance(&s, 100_000, |sim| {
            let nb = sim.neighbors();
            wall_contacts += nb
                .left_shear
                .iter()
                .chain(&nb.right_shear)
                .filter(|s| **s != 0.0)
                .count();
        });
        assert!(
            wall_contacts > 1000,
            "the walls were touched ({wall_contacts} contact-steps)"
        );
        assert!(
            residual.abs() <= 3e-4 * l.plate_work,
            "moving = {moving}: {:.3e} W",
            residual / l.plate_work
        );
    }
}

#[test]
fn sidewall_keys_are_checked() {
    let e = quick(&["box.sidewalls_move=true"]).unwrap_err();
    assert!(
        e.contains("box.sidewalls_move = true: needs box.sidewalls = true"),
        "{e}"
    );
    let e = quick(&["box.sidewalls=1"]).unwrap_err();
    assert!(
        e.contains("box.sidewalls = 1: expected true or false"),
        "{e}"
    );
    let e = quick(&["box.sidewalls=true", "run.max_overlap=1.0"]).unwrap_err();
    assert!(
        e.contains("run.max_overlap = 1.0: must be < 1 with box.sidewalls"),
        "{e}"
    );
    let s = quick(&["box.sidewalls=true"]).unwrap();
    assert_eq!(s.geometry.sidewalls, Sidewalls::Fixed);
    // The inserted bed lies wholly inside the walls.
    let sim = protocol::build(&s).unwrap();
    let p = sim.particles();
    for i in 0..p.len() {
        let (x, a) = (p.x.value(i), p.radius[i]);
        assert!(x >= a && x <= 1.0 - a, "disk {i} at x = {x}, a = {a}");
    }
}

/// Truth: the flow grid and the series are accumulated apart from the same samples. The grid's
/// cells hold the bed's whole mass on average (every disk lies inside the grid: y_max is twice
/// the rest bed's top) and its mass-weighted mean v_y over all cells is the series' mean V_y.
#[test]
fn the_flow_grid_holds_the_bed_and_its_mean_velocity() {
    let dir = std::env::temp_dir().join(format!("grainbox_flow_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("f.h5");
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let o = common::bin()
        .args([
            "run",
            cfg.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--set", "box.sidewalls=true", "--set", "output.x_bins=5"])
        .args(["--set", "run.measure_cycles=4"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = grainbox::io::runfile::RunFile::open(&out).unwrap();
    let flow = f
        .fields
        .as_ref()
        .unwrap()
        .flow
        .as_ref()
        .expect("flow written");
    assert_eq!(flow.x_edges.len(), 6);
    assert_eq!(flow.v_y.len(), 5 * 40);
    let m: f64 = flow.mass.iter().sum();
    let total = f.summary["total_mass"];
    assert!((m - total).abs() < 1e-9 * total, "{m} vs {total}");
    let mv: f64 = flow
        .mass
        .iter()
        .zip(&flow.v_y)
        .filter(|(m, _)| **m > 0.0)
        .map(|(m, v)| m * v)
        .sum();
    let series = f.series.v_y.iter().sum::<f64>() / f.series.v_y.len() as f64;
    assert!((mv / m - series).abs() < 1e-9, "{} vs {series}", mv / m);
    std::fs::remove_dir_all(&dir).ok();
}
