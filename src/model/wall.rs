//! The two rigid plates and the particle–plate contact (paper: eqs. fn–tq with a_j = 0, m_e = m_i).

use crate::model::drive::Waveform;
use crate::model::law::{ContactForce, ContactLaw};

/// Bottom plate at y_b(t) = the drive's waveform at θ = ω (t − t_0) once the drive has started
/// (the paper's A sin θ by default; at rest at the waveform's θ = 0 position before); top plate at
/// H + y_b(t). Rigid: collisions do not move them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plates {
    /// Largest excursion |y_b| of the bottom plate, cm (A for the sine and taps): `wave`'s
    /// reach, as the constructors set it.
    pub amplitude: f64,
    /// Angular frequency ω = 2π f of the drive's clock, rad/s.
    pub omega: f64,
    /// Plate separation H, cm.
    pub height: f64,
    /// Simulation time at which the drive started, s (`None`: plates fixed at their rest).
    pub drive_start: Option<f64>,
    /// How the bottom plate moves (docs/physics.md §19).
    pub wave: Waveform,
    /// Flat vertical walls at x = 0 and x = W, or none (x periodic).
    pub sidewalls: Sidewalls,
}

/// Vertical walls at x = 0 and x = W (`box.sidewalls`, docs/physics.md §20): none (x periodic,
/// the paper's box), fixed, or moving vertically with the bottom plate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sidewalls {
    /// No sidewalls: x is periodic with period W.
    #[default]
    None,
    /// Fixed walls.
    Fixed,
    /// Walls moving with the bottom plate's velocity (`box.sidewalls_move = true`).
    Moving,
}

impl Sidewalls {
    /// Whether there are walls (x not periodic).
    #[inline]
    pub fn on(self) -> bool {
        self != Sidewalls::None
    }
}

impl Plates {
    /// Plates `height` apart, the bottom one moving by `wave` at angular frequency `omega`
    /// (rad/s) once started.
    pub fn new(wave: Waveform, omega: f64, height: f64) -> Plates {
        Plates {
            amplitude: wave.peaks().reach,
            omega,
            height,
            drive_start: None,
            wave,
            sidewalls: Sidewalls::None,
        }
    }

    /// Plates `height` apart driven by the paper's sine A sin(ω (t − t₀)), amplitude A in cm.
    pub fn sine(amplitude: f64, omega: f64, height: f64) -> Plates {
        Plates::new(
            Waveform::Sine {
                amplitude,
                phase: 0.0,
            },
            omega,
            height,
        )
    }

    /// Bottom plate position (cm) and velocity (cm/s) at simulation time `t` (s).
    #[inline]
    pub fn bottom(&self, t: f64) -> (f64, f64) {
        match self.drive_start {
            None => (self.wave.rest(), 0.0),
            Some(t0) => self.wave.at(self.omega * (t - t0), self.omega),
        }
    }

    /// Drive phase φ = ω(t − t_0) mod 2π at time `t`, rad (0 before the drive starts): the
    /// drive's clock, which phase averages and fields bin by whatever the waveform (the sine
    /// with `drive.phase` φ₀ is at A sin(φ + φ₀)).
    pub fn phase(&self, t: f64) -> f64 {
        match self.drive_start {
            None => 0.0,
            Some(t0) => (self.omega * (t - t0)).rem_euclid(std::f64::consts::TAU),
        }
    }

    /// Lowest and highest position the bottom plate can take, cm.
    pub fn bottom_range(&self) -> (f64, f64) {
        (-self.amplitude, self.amplitude)
    }
}

/// Force and torque of a plate on a disk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlateForce {
    /// Force on the disk, x component, dyn.
    pub fx: f64,
    /// Force on the disk, y component, dyn.
    pub fy: f64,
    /// Torque on the disk, dyn·cm.
    pub torque: f64,
    /// Shear displacement to carry to the next step, cm.
    pub shear: f64,
}

/// Contact of a disk (centre height `y`, velocity `(vx, vy)`, spin `omega`, radius `a`, mass `m`)
/// with a horizontal plate at height `plate_y` moving with `plate_v`. `up` = +1 for the bottom
/// plate (n̂ = +ŷ, from plate to disk), −1 for the top plate. Returns `None` without overlap.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn plate_contact(
    law: &impl ContactLaw,
    up: f64,
    y: f64,
    vx: f64,
    vy: f64,
    omega: f64,
    a: f64,
    m: f64,
    plate_y: f64,
    plate_v: f64,
    shear: f64,
    dt: f64,
) -> Option<PlateForce> {
    let overlap = a - up * (y - plate_y);
    if overlap <= 0.0 {
        return None;
    }
    // n̂ = (0, up); ŝ = n̂ turned clockwise = (up, 0); the plate has no horizontal motion.
    let v_n = up * (vy - plate_v);
    let slip = up * vx + a * omega;
    // The plate is a disk of infinite radius: R_e = a.
    let ContactForce { f_n, f_s, shear } = law.force(overlap, a, v_n, slip, m, shear, dt);
    Some(PlateForce {
        fx: up * f_s,
        fy: up * f_n,
        torque: a * f_s,
        shear,
    })
}

/// Contact of a disk (centre `x`, velocity `(vx, vy)`, spin `omega`, radius `a`, mass `m`) with
/// a vertical wall at `wall_x` moving vertically at `wall_vy`. `side` = +1 for the wall at
/// x = 0 (n̂ = +x̂, from the wall to the disk), −1 for the wall at x = W. The tangent is n̂
/// turned clockwise, ŝ = (0, −side), as for the plates; returns `None` without overlap.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn side_contact(
    law: &impl ContactLaw,
    side: f64,
    x: f64,
    vx: f64,
    vy: f64,
    omega: f64,
    a: f64,
    m: f64,
    wall_x: f64,
    wall_vy: f64,
    shear: f64,
    dt: f64,
) -> Option<PlateForce> {
    let overlap = a - side * (x - wall_x);
    if overlap <= 0.0 {
        return None;
    }
    // The contact point's velocity v + ω ẑ × (−a n̂) relative to the wall, along ŝ.
    let v_n = side * vx;
    let slip = -side * (vy - wall_vy) + a * omega;
    let ContactForce { f_n, f_s, shear } = law.force(overlap, a, v_n, slip, m, shear, dt);
    Some(PlateForce {
        fx: side * f_n,
        fy: -side * f_s,
        torque: a * f_s,
        shear,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::contact::CundallStrack;

    /// Truth: symmetry. The wall at x = W (side −1) is the bottom plate turned by +90°: a disk
    /// pressed into it with (vx, vy, ω) feels the force of one pressed into the plate with
    /// (vy, −vx, ω), turned back, F_wall = (−F_plate,y, F_plate,x), the same torque and spring.
    /// (Overlaps and speeds chosen exact in binary, so the two agree to the bit.)
    #[test]
    fn a_sidewall_is_a_plate_turned_by_90_degrees() {
        let law = CundallStrack {
            k_n: 1e5,
            k_s: 8e4,
            gamma_n: 200.0,
            mu: 0.3,
            shear_truncation: true,
            onset_correction: false,
        };
        let (a, m, dt) = (0.25, 0.02, 5e-6);
        for (vx, vy, w, shear) in [(10.0, 3.0, 40.0, 0.0), (2.5, -6.0, -8.0, 1e-4)] {
            let side =
                side_contact(&law, -1.0, -0.1875, vx, vy, w, a, m, 0.0, 0.0, shear, dt).unwrap();
            let plate =
                plate_contact(&law, 1.0, 0.1875, vy, -vx, w, a, m, 0.0, 0.0, shear, dt).unwrap();
            assert_eq!(side.fx, -plate.fy);
            assert_eq!(side.fy, plate.fx);
            assert_eq!(side.torque, plate.torque);
            assert_eq!(side.shear, plate.shear);
        }
        // Apart from the wall: no contact.
        assert!(side_contact(&law, 1.0, 0.3, 1.0, 0.0, 0.0, a, m, 0.0, 0.0, 0.0, dt).is_none());
    }
}
