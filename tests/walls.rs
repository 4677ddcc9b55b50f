//! Plates of their own constants (`[contact.wall]`) and dampings from restitutions
//! (`contact.restitution`, `contact.wall.restitution`), against the linear spring–dashpot's
//! closed form (docs/physics.md §9.1) and the Hertzian reference collision.

mod common;

use std::f64::consts::PI;
use std::path::Path;

use grainbox::scene::config::Scene;
use grainbox::scene::initial::State;

use common::quick;

/// γ_n (1/s) whose linear spring–dashpot collision of effective mass `m_e` restitutes `e`: from
/// e = exp(−γ t_c/2), t_c = π/√(k/m_e − γ²/4), γ = 2 L ω₀/√(π² + L²) with L = −ln e.
fn gamma_for(e: f64, k: f64, m_e: f64) -> f64 {
    let l = -e.ln();
    2.0 * l * (k / m_e).sqrt() / (PI * PI + l * l).sqrt()
}

/// The mean disk of quick.toml's seed: `check`'s own mean mass.
fn mean_mass(s: &Scene) -> f64 {
    grainbox::run::protocol::derive(s).seeded_mass / s.particles.count as f64
}

#[test]
fn a_restitution_gives_the_closed_form_damping() {
    let s = quick(&["contact.restitution=0.9"]).unwrap();
    let m = mean_mass(&s);
    let want = gamma_for(0.9, 1e5, m / 2.0);
    assert!(
        (s.contact.gamma_n - want).abs() < 1e-9 * want,
        "{} vs {want}",
        s.contact.gamma_n
    );
    // The plates keep the particles' γ_n (1/s): their mean collision has m_e = m.
    assert_eq!(s.wall.gamma_n, s.contact.gamma_n);
    let s = quick(&["contact.wall.restitution=0.5"]).unwrap();
    assert_eq!(s.contact.gamma_n, 200.0);
    let want = gamma_for(0.5, 1e5, m);
    assert!(
        (s.wall.gamma_n - want).abs() < 1e-9 * want,
        "{}",
        s.wall.gamma_n
    );
    let d = grainbox::run::protocol::derive(&s);
    assert!((d.pw.restitution - 0.5).abs() < 1e-9, "{:?}", d.pw);
    // Plate stiffness given: the restitution refers to it.
    let s = quick(&["contact.wall.k_n=4e5", "contact.wall.restitution=0.7"]).unwrap();
    let want = gamma_for(0.7, 4e5, m);
    assert!((s.wall.gamma_n - want).abs() < 1e-9 * want);
    assert_eq!(s.wall.k_n, 4e5);
    assert_eq!(s.contact.k_n, 1e5);
}

/// The Hertzian restitution depends on the impact speed: the damping found reproduces it in the
/// reference collision (`HertzMindlin::impact`, a Runge–Kutta integration tested against the
/// closed form) at the scene's impact speed.
#[test]
fn a_hertzian_restitution_holds_at_the_impact_speed() {
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/lee_hertz.toml");
    let s = Scene::load(&cfg, &["contact.restitution=0.8".to_string()]).unwrap();
    let d = grainbox::run::protocol::derive(&s);
    assert!((d.pp.restitution - 0.8).abs() < 1e-9, "{:?}", d.pp);
    assert!(s.contact.gamma_n > 4.4323e4, "more damping than e = 0.96's");
}

/// Truth: the closed form. One disk (a = 0.1 cm, ρ = 0.1 g/cm²) moves at 10 cm/s onto the
/// bottom plate without gravity; it leaves at e_w · 10 cm/s with the plates' restitution,
/// whatever the particles' damping, and without plate friction it does not spin.
#[test]
fn a_disk_bounces_off_a_plate_by_the_plates_constants() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("one.csv");
    std::fs::write(&csv, "x,y,radius,vx,vy,omega\n1.0,0.15,0.1,3.0,-10,0\n").unwrap();
    let (out, last) = (dir.path().join("one.h5"), dir.path().join("last.csv"));
    let toml = dir.path().join("one.toml");
    let text = format!(
        r#"[particles]
density = 0.1
initial = {csv:?}
[contact]
k_n = 1.0e5
k_s = 1.0e5
gamma_n = 200.0
mu = 0.2
onset_correction = true
[contact.wall]
k_n = 3.0e5
mu = 0.0
restitution = 0.5
[box]
width = 2.0
height = 10.0
gravity = 0.0
[drive]
amplitude = 0.0
frequency = 20.0
[run]
dt = 2.0e-6
relax_steps = 0
warmup_cycles = 0
measure_cycles = 1
samples_per_cycle = 10
[output]
path = {out:?}
y_bins = 0
final_state = {last:?}
"#
    );
    std::fs::write(&toml, text).unwrap();
    let o = common::bin()
        .args(["run", toml.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = State::parse(&std::fs::read_to_string(&last).unwrap()).unwrap();
    // With the onset correction Gear-5 converges at second order here (e − 0.5: 1.2·10⁻⁵,
    // 3.3·10⁻⁶, 7.4·10⁻⁷ at dt = 4, 2, 1 µs); without it the first-order onset error is ~10⁻²
    // of e at this damping and depends on where in a step the contact begins.
    assert!((s.vy[0] / 10.0 - 0.5).abs() < 1e-5, "vy {}", s.vy[0]);
    assert!(
        (s.vx[0] - 3.0).abs() < 1e-12,
        "frictionless plate: vx {}",
        s.vx[0]
    );
    assert_eq!(s.omega[0], 0.0);
    // The run file's stored config holds the resolved plates' constants and reruns as stored.
    let f = grainbox::io::runfile::RunFile::open(&out).unwrap();
    assert_eq!(f.scene.wall.k_n, 3.0e5);
    assert_eq!(f.scene.wall.mu, 0.0);
    let m = 0.1 * PI * 0.01;
    let want = gamma_for(0.5, 3e5, m);
    assert!((f.scene.wall.gamma_n - want).abs() < 1e-9 * want);
    let w = &f.config["contact"]["wall"];
    assert_eq!(w["restitution"].as_float(), Some(0.5));
    assert_eq!(f.config["contact"]["gamma_n"].as_float(), Some(200.0));
}

#[test]
fn bad_restitutions_and_wall_constants_are_refused_with_the_key() {
    for (sets, key) in [
        (&["contact.restitution=1.5"][..], "contact.restitution"),
        (&["contact.restitution=-0.1"][..], "contact.restitution"),
        (&["contact.wall.k_n=-1"][..], "contact.wall.k_n"),
        (&["contact.wall.mu=-0.2"][..], "contact.wall.mu"),
        (
            &["contact.wall.restitution=2"][..],
            "contact.wall.restitution",
        ),
        // A plate a hundred times stiffer makes its contact the stability limit.
        (&["contact.wall.k_n=1e8"][..], "run.dt"),
    ] {
        let e = quick(sets).unwrap_err();
        assert!(e.contains(key) && !e.contains('\n'), "{sets:?}: {e}");
    }
    let e = quick(&["contact.wall.k_n=1e8"]).unwrap_err();
    assert!(e.contains("a disk on a plate"), "{e}");
    // Both from one source must agree.
    let e = quick(&["contact.gamma_n=100", "contact.restitution=0.9"]).unwrap_err();
    assert!(
        e.contains("contact.gamma_n") && e.contains("give one of them"),
        "{e}"
    );
}
