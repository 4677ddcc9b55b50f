//! `run.dt = "auto"`: the largest time step that meets the scene's `run.tolerance`
//! (docs/physics.md §9.4).
//!
//! The step is the smallest of the limits [`choose`] measures on the scene's own law,
//! integrator and disks (the smallest and the mean radius), each the largest step at which:
//!
//! * the restitution of a head-on disk–disk and disk–plate collision is within the tolerance
//!   (relative, worst over [`accuracy::DEFAULT_PHASES`] onset phases: [`accuracy::restitution`]);
//! * the tangential impulse of an oblique stick–slip collision with a disk and with the plate is
//!   within the tolerance (relative, worst over [`accuracy::STICK_SLIP_SHIFTS`] touch
//!   positions: [`accuracy::stick_slip_error`]);
//!
//! then a margin: the step taken is [`TOLERANCE_MARGIN`] of the smallest of those, and at most
//! [`AUTO_STABILITY_MARGIN`] of the stability limit the scene already checks ([`DtLimit`](crate::scene::preflight::DtLimit)).
//! The search is deterministic, so a resumed run chooses the same step; choices are kept for
//! the process ([`resolve`]), since a sweep's points share them.

use std::collections::HashMap;
use std::sync::Mutex;

use crate::model::contact::{Collision, CundallStrack};
use crate::model::integrate::Integrator;
use crate::scene::config::{DtRule, Scene, AUTO_STABILITY_MARGIN};
use crate::study::accuracy::{self, Disk, Partner};

/// The step taken is this fraction of the largest step that met every tolerance: the phases
/// sampled are a finite set, and a scene's disks are not only the two sizes measured.
pub const TOLERANCE_MARGIN: f64 = 0.8;

/// One limit on the step: what it is and the largest step (s) it allows.
#[derive(Debug, Clone, PartialEq)]
pub struct Limit {
    /// What was measured, e.g. "restitution, smallest disks, pair".
    pub what: String,
    /// The largest step meeting it, s (`None`: not met even at the smallest step tried,
    /// t_c × min(10⁻³, tolerance)).
    pub dt: Option<f64>,
}

/// The chosen step and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// The step, s.
    pub dt: f64,
    /// The tolerance it was chosen for (relative).
    pub tolerance: f64,
    /// Every limit measured.
    pub limits: Vec<Limit>,
    /// The stability limit's share, s ([`AUTO_STABILITY_MARGIN`] × the limit).
    pub stability: f64,
}

impl Choice {
    /// The limit that sets the step: the accuracy limit (with its margin) or the stability one.
    pub fn binding(&self) -> String {
        let worst = self
            .limits
            .iter()
            .min_by(|a, b| a.dt.unwrap_or(0.0).total_cmp(&b.dt.unwrap_or(0.0)));
        match worst {
            Some(l) if l.dt.unwrap_or(0.0) * TOLERANCE_MARGIN < self.stability => format!(
                "{} ({:.3e} s × {TOLERANCE_MARGIN})",
                l.what,
                l.dt.unwrap_or(0.0)
            ),
            _ => format!("stability ({AUTO_STABILITY_MARGIN} of the limit)"),
        }
    }
}

/// The scene's smallest and mean disks (radius, cm; the scene's density).
fn disks(scene: &Scene) -> [(&'static str, Disk); 2] {
    let density = scene.particles.density;
    if !scene.particles.species.is_empty() {
        // A mixture: its lightest disk (with its species' density), and the mean disk of the
        // bed's area density.
        let (rho, min) = scene.particles.lightest();
        return [
            (
                "smallest disks",
                Disk {
                    radius: min,
                    density: rho,
                },
            ),
            (
                "mean disks",
                Disk {
                    radius: scene.particles.radius.mean,
                    density,
                },
            ),
        ];
    }
    let (min, mean) = match &scene.particles.initial {
        Some(state) => {
            let r = &state.radius;
            let min = r.iter().copied().fold(f64::INFINITY, f64::min);
            (min, r.iter().sum::<f64>() / r.len() as f64)
        }
        None => (
            scene.particles.radius.smallest(),
            scene.particles.radius.mean,
        ),
    };
    [
        (
            "smallest disks",
            Disk {
                radius: min,
                density,
            },
        ),
        (
            "mean disks",
            Disk {
                radius: mean,
                density,
            },
        ),
    ]
}

/// The smallest step tried, as a fraction of t_c: t_c/1000, or smaller for tolerances below
/// 10⁻³ (a first-order error of 10⁻⁴ needs steps near t_c/1000 already).
fn first_try(tolerance: f64) -> f64 {
    tolerance.min(1e-3)
}

/// Measure every limit of the module comment for `law` (and `wall`, the plates' constants) with
/// `integrator` and `disks`, at
/// relative `tolerance`; `stability` is the scene's stability limit, s.
pub fn choose_for(
    law: &CundallStrack,
    wall: &CundallStrack,
    integrator: Integrator,
    disks: &[(&str, Disk)],
    tolerance: f64,
    stability: f64,
) -> Choice {
    let cap = stability * AUTO_STABILITY_MARGIN;
    let mut limits = Vec::new();
    for &(label, disk) in disks {
        for partner in [Partner::Disk, Partner::Plate] {
            // A disk on a plate collides by the plates' constants (`[contact.wall]`).
            let law = match partner {
                Partner::Disk => law,
                Partner::Plate => wall,
            };
            let c = Collision::of(law, partner.effective_mass(disk.mass()));
            let what = |kind| format!("{kind}, {label}, {}", partner.label());
            let start = c.contact_time * first_try(tolerance);
            let dt = accuracy::largest_on_the_way_up(start, cap, |dt| {
                let r = accuracy::restitution(
                    law,
                    disk,
                    partner,
                    dt,
                    integrator,
                    accuracy::DEFAULT_PHASES,
                );
                r.worst / r.analytic < tolerance // NaN (broken) fails
            });
            limits.push(Limit {
                what: what("restitution"),
                dt,
            });
            if law.mu > 0.0 && law.k_s > 0.0 {
                let reference = accuracy::stick_slip_reference(law, disk, partner);
                let dt = accuracy::largest_on_the_way_up(start, cap, |dt| {
                    accuracy::stick_slip_error(law, disk, partner, dt, integrator, &reference)
                        < tolerance
                });
                limits.push(Limit {
                    what: what("stick-slip tangential impulse"),
                    dt,
                });
            }
        }
    }
    let accurate = limits
        .iter()
        .map(|l| l.dt.unwrap_or(0.0))
        .fold(f64::INFINITY, f64::min);
    Choice {
        dt: three_digits_down((accurate * TOLERANCE_MARGIN).min(cap)),
        tolerance,
        limits,
        stability: cap,
    }
}

/// `x` > 0 rounded down to three significant digits (a step a person can read and type), as
/// the nearest double of that decimal, itself ≤ `x`.
fn three_digits_down(x: f64) -> f64 {
    if !(x > 0.0 && x.is_finite()) {
        return x;
    }
    // x = m · 10^e with m in [100, 1000): m's floor, as the decimal m/10^-e (or m·10^e) parses.
    let e = x.log10().floor() as i32 - 2;
    let mut m = (x / 10f64.powi(e)).floor();
    loop {
        let y: f64 = format!("{m}e{e}").parse().unwrap_or(x);
        if y <= x || m <= 1.0 {
            return y;
        }
        m -= 1.0;
    }
}

/// The step for `scene` at its `run.tolerance`, whatever its `run.dt` (what `check` prints).
pub fn choose(scene: &Scene) -> Choice {
    let limit = scene.dt_limit();
    choose_for(
        &scene.contact,
        &scene.wall,
        scene.run.integrator,
        &disks(scene),
        scene.run.tolerance,
        limit.dt_max,
    )
}

/// Choices made in this process, by the bits of everything [`choose`] reads.
static CHOSEN: Mutex<Option<HashMap<Vec<u64>, Choice>>> = Mutex::new(None);

fn key(scene: &Scene) -> Vec<u64> {
    let c = &scene.contact;
    let mut k: Vec<u64> = [
        c.k_n,
        c.k_s,
        c.gamma_n,
        c.mu,
        scene.particles.density,
        scene.run.tolerance,
    ]
    .iter()
    .map(|x| x.to_bits())
    .collect();
    let w = &scene.wall;
    k.extend([w.k_n, w.k_s, w.gamma_n, w.mu].map(f64::to_bits));
    k.push(u64::from(c.shear_truncation) | u64::from(c.onset_correction) << 1);
    k.push(scene.run.integrator as u64);
    let r = &scene.particles.radius;
    k.extend([r.mean, r.std, r.min, r.max].map(f64::to_bits));
    for (_, d) in disks(scene) {
        k.push(d.radius.to_bits());
        k.push(d.density.to_bits());
    }
    k
}

/// The scene with its step chosen when `run.dt = "auto"` (unchanged otherwise), and the choice.
/// The error is one line beginning `run.dt = "auto": `.
pub fn resolve(scene: Scene) -> Result<(Scene, Option<Choice>), String> {
    if scene.run.dt_rule != DtRule::Auto {
        return Ok((scene, None));
    }
    let k = key(&scene);
    let known = CHOSEN
        .lock()
        .ok()
        .and_then(|m| m.as_ref().and_then(|m| m.get(&k).cloned()));
    let choice = match known {
        Some(c) => c,
        None => {
            let c = choose(&scene);
            if let Ok(mut m) = CHOSEN.lock() {
                m.get_or_insert_with(HashMap::new).insert(k, c.clone());
            }
            c
        }
    };
    if choice.dt.is_nan() || choice.dt <= 0.0 {
        let failed: Vec<&str> = choice
            .limits
            .iter()
            .filter(|l| l.dt.is_none())
            .map(|l| l.what.as_str())
            .collect();
        return Err(format!(
            "run.dt = \"auto\": no step meets run.tolerance = {:e} (not met even at t_c × {:e}: {}): raise run.tolerance or give run.dt",
            scene.run.tolerance,
            first_try(scene.run.tolerance),
            failed.join("; ")
        ));
    }
    let dt = choice.dt;
    let scene = scene
        .with_chosen_dt(dt)
        .map_err(|e| format!("run.dt = \"auto\": {e}"))?;
    Ok((scene, Some(choice)))
}
