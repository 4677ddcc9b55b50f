//! Kinetic-theory predictions (L97 §3, Haff 1983; docs/physics.md §13) to set beside the
//! measurements. CGS units: cm, g, s, dyn; 2D densities are per unit area (g/cm²) and forces
//! per unit width (dyn/cm).
//!
//! First order ("single block", §13): the pile moves with the plate, y_b = A sin φ, so
//! V_y(φ) = v_w cos φ with v_w = 2πAf (δV_y = v_w/√2, max v_w at φ = 0), and the bottom
//! pressure is p_o(φ) = (Mg/W)(1 − Γ sin φ) with Γ = Aω²/g (max (Mg/W)(1 + Γ) at φ = 3π/2,
//! δp_o = M A ω²/(√2 W)); p⁽¹⁾(y) = ρ_o A ω² (y_o − y).
//!
//! Zeroth order (time averages, §13): p⁽⁰⁾(y) = ρ_o g (y_o − y); T⁽⁰⁾(y) = B² v_w²
//! [I₀((y_o − y)/ℓ)/I₀(y_o/ℓ)]² (the regular solution of the zeroth-order energy equation; the
//! paper prints its large-argument form with a typo, see docs/physics.md §14 A14);
//! s⁽⁰⁾(y) = t d T⁽⁰⁾/(g (y_o − y)) from p = t d ρ T/s; ℓ = d √(r/γ);
//! B² = (1 + e_w)² / [1 − e_w² − (2rd/(aℓ))(1 − ℓ/(2y_o))].
//!
//! The constants t, q, r, γ, e_w, a are undetermined O(1) numbers of the theory (their L95
//! values could not be read); they come from the scene's `[theory]` table
//! ([`crate::scene::config::TheoryParams`]).

use std::f64::consts::{PI, SQRT_2, TAU};

/// The theory's constants, resolved (none left to be derived).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constants {
    /// Pressure constant t in p = t d ρ T/s.
    pub t: f64,
    /// Viscosity constant q in η = q d² ρ √T/s (enters no prediction computed here).
    pub q: f64,
    /// Conductivity constant r in K = r d² √T/s.
    pub r: f64,
    /// Dissipation constant γ in I = γ ρ T^{3/2}/s.
    pub gamma: f64,
    /// Particle–wall restitution e_w.
    pub e_w: f64,
    /// Moving-boundary constant a of L95's boundary condition.
    pub a: f64,
}

/// What the predictions depend on besides the constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Drive amplitude A, cm.
    pub amplitude: f64,
    /// Drive frequency f, Hz.
    pub frequency: f64,
    /// Gravity g, cm/s².
    pub gravity: f64,
    /// Total particle mass M, g.
    pub total_mass: f64,
    /// Box width W, cm.
    pub width: f64,
    /// Height of the free surface y_o, cm.
    pub y_o: f64,
    /// Mean particle diameter d, cm.
    pub d: f64,
}

/// The predictions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Theory {
    /// Inputs used.
    pub inputs: Inputs,
    /// Constants used.
    pub constants: Constants,
    /// Angular frequency ω = 2πf, 1/s.
    pub omega: f64,
    /// Maximum plate speed v_w = 2πAf, cm/s.
    pub v_w: f64,
    /// Dimensionless acceleration Γ = Aω²/g.
    pub accel: f64,
    /// Maximum-packing density ρ_o = M/(W y_o), g/cm².
    pub rho_o: f64,
    /// Mean bottom pressure Mg/W, dyn/cm.
    pub mean_p_o: f64,
    /// Single-block fluctuation δV_y = v_w/√2, cm/s.
    pub dv_y: f64,
    /// Single-block maximum of V_y(φ), = v_w, cm/s.
    pub max_v_y: f64,
    /// Its phase, rad (0 for the plate y_b = A sin φ).
    pub phase_max_v_y: f64,
    /// Single-block maximum of p_o(φ), (Mg/W)(1 + Γ), dyn/cm.
    pub max_p_o: f64,
    /// Its phase, 3π/2 rad.
    pub phase_max_p_o: f64,
    /// Single-block fluctuation δp_o = M A ω²/(√2 W), dyn/cm.
    pub dp_o: f64,
    /// Dissipation length ℓ = d √(r/γ), cm.
    pub ell: f64,
    /// B² (≤ 0 means the theory has no steady T⁽⁰⁾ for these constants).
    pub b2: f64,
}

impl Theory {
    /// Evaluate the predictions.
    pub fn new(inputs: Inputs, constants: Constants) -> Theory {
        let Inputs {
            amplitude: a_drive,
            frequency: f,
            gravity: g,
            total_mass: m,
            width: w,
            y_o,
            d,
        } = inputs;
        let Constants {
            r, gamma, e_w, a, ..
        } = constants;
        let omega = TAU * f;
        let v_w = omega * a_drive;
        let accel = a_drive * omega * omega / g;
        let mean_p_o = m * g / w;
        let ell = d * (r / gamma).sqrt();
        let denom = 1.0 - e_w * e_w - (2.0 * r * d / (a * ell)) * (1.0 - ell / (2.0 * y_o));
        Theory {
            inputs,
            constants,
            omega,
            v_w,
            accel,
            rho_o: m / (w * y_o),
            mean_p_o,
            dv_y: v_w / SQRT_2,
            max_v_y: v_w,
            phase_max_v_y: 0.0,
            max_p_o: mean_p_o * (1.0 + accel),
            phase_max_p_o: 1.5 * PI,
            dp_o: m * a_drive * omega * omega / (SQRT_2 * w),
            ell,
            b2: (1.0 + e_w).powi(2) / denom,
        }
    }

    /// Single-block V_y(φ) = v_w cos φ, cm/s.
    pub fn v_y(&self, phase: f64) -> f64 {
        self.v_w * phase.cos()
    }

    /// Single-block bottom pressure p_o(φ) = (Mg/W)(1 − Γ sin φ), dyn/cm.
    pub fn p_o(&self, phase: f64) -> f64 {
        self.mean_p_o * (1.0 - self.accel * phase.sin())
    }

    /// First-order pressure amplitude p⁽¹⁾(y) = ρ_o A ω² (y_o − y), dyn/cm.
    pub fn p1(&self, y: f64) -> f64 {
        self.rho_o * self.inputs.amplitude * self.omega.powi(2) * (self.inputs.y_o - y)
    }

    /// Time-averaged pressure p⁽⁰⁾(y) = ρ_o g (y_o − y), dyn/cm.
    pub fn p0(&self, y: f64) -> f64 {
        self.rho_o * self.inputs.gravity * (self.inputs.y_o - y)
    }

    /// Time-averaged temperature T⁽⁰⁾(y), cm²/s², for 0 ≤ y ≤ y_o; None where B² ≤ 0.
    pub fn t0(&self, y: f64) -> Option<f64> {
        if self.b2.is_nan() || self.b2 <= 0.0 || !(0.0..=self.inputs.y_o).contains(&y) {
            return None;
        }
        let u = (self.inputs.y_o - y) / self.ell;
        let v = self.inputs.y_o / self.ell;
        let ratio = bessel_i0e(u) / bessel_i0e(v) * (u - v).exp();
        Some(self.b2 * self.v_w * self.v_w * ratio * ratio)
    }

    /// Time-averaged gap s⁽⁰⁾(y) = t d T⁽⁰⁾/(g (y_o − y)), cm; None where T⁽⁰⁾ is or at y_o.
    pub fn s0(&self, y: f64) -> Option<f64> {
        let dy = self.inputs.y_o - y;
        let t0 = self.t0(y)?;
        (dy > 0.0).then(|| self.constants.t * self.inputs.d * t0 / (self.inputs.gravity * dy))
    }

    /// Smallest boundary constant a for which B² > 0 with the other constants, or None when
    /// any a > 0 works (the bracket 1 − ℓ/(2y_o) ≤ 0).
    pub fn min_a_for_positive_b2(&self) -> Option<f64> {
        let Constants { r, e_w, .. } = self.constants;
        let k = 2.0 * r * self.inputs.d / self.ell * (1.0 - self.ell / (2.0 * self.inputs.y_o));
        (k > 0.0).then(|| k / (1.0 - e_w * e_w))
    }
}

/// e^{−x} I₀(x), the exponentially scaled modified Bessel function of order 0, for x ≥ 0
/// (relative error < 1e-12: power series below 30, the asymptotic series above).
pub fn bessel_i0e(x: f64) -> f64 {
    let x = x.abs();
    if x < 30.0 {
        let q = 0.25 * x * x;
        let (mut term, mut sum) = (1.0, 1.0);
        let mut k = 1.0;
        while term > 1e-17 * sum {
            term *= q / (k * k);
            sum += term;
            k += 1.0;
        }
        sum * (-x).exp()
    } else {
        // I₀(x) ~ e^x/√(2πx) Σ ((2k−1)!!)² / (k! (8x)^k)
        let (mut term, mut sum) = (1.0, 1.0);
        for k in 1..12 {
            let kf = k as f64;
            term *= (2.0 * kf - 1.0).powi(2) / (kf * 8.0 * x);
            sum += term;
        }
        sum / (TAU * x).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Theory {
        Theory::new(
            Inputs {
                amplitude: 0.03,
                frequency: 100.0,
                gravity: 981.0,
                total_mass: 0.327,
                width: 1.0,
                y_o: 4.0,
                d: 0.2,
            },
            Constants {
                t: 1.0,
                q: 1.0,
                r: 1.0,
                gamma: 0.0765,
                e_w: 0.946,
                a: 20.0,
            },
        )
    }

    #[test]
    fn bessel_known_values() {
        // I₀(1) = 1.2660658777520082, I₀(5) = 27.239871823604442, I₀(40) = 1.4894774793419899e16
        assert!((bessel_i0e(0.0) - 1.0).abs() < 1e-15);
        assert!((bessel_i0e(1.0) * 1f64.exp() - 1.266_065_877_752_008_2).abs() < 1e-14);
        assert!((bessel_i0e(5.0) * 5f64.exp() / 27.239_871_823_604_442 - 1.0).abs() < 1e-13);
        assert!((bessel_i0e(40.0) * 40f64.exp() / 1.489_477_479_341_99e16 - 1.0).abs() < 1e-12);
        // Either side of the switch from series to asymptotic form (I₀ by a 50-digit series).
        assert!((bessel_i0e(29.9) * 29.9f64.exp() / 708_478_330_489.015_5 - 1.0).abs() < 1e-12);
        assert!((bessel_i0e(30.0) * 30f64.exp() / 781_672_297_823.977_5 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn single_block_numbers_match_the_driving_table() {
        // docs/physics.md §15, driving table: f = 100, A = 0.03 → v_w = 18.85, Γ = 12.07,
        // max/Mg = 13.07.
        let th = paper();
        assert!((th.v_w - 18.849_555_921_538_76).abs() < 1e-9);
        assert!((th.accel - 12.07).abs() < 0.01);
        assert!((th.max_p_o / th.mean_p_o - 13.07).abs() < 0.01);
        assert!((th.dv_y - th.v_w / 2f64.sqrt()).abs() < 1e-12);
        // p_o(φ) peaks at 3π/2 with the stated value, V_y(φ) at 0.
        assert!((th.p_o(1.5 * PI) - th.max_p_o).abs() < 1e-9);
        assert!((th.v_y(0.0) - th.max_v_y).abs() < 1e-12);
        // Bottom values of p⁽⁰⁾, p⁽¹⁾: weight per width and M A ω² / W (momentum balance).
        assert!((th.p0(0.0) - 0.327 * 981.0).abs() < 1e-9);
        assert!((th.p1(0.0) - 0.327 * 0.03 * th.omega.powi(2)).abs() < 1e-6);
        // δp_o is the rms of the sinusoid p_o(φ) − Mg/W.
        let n = 1000;
        let ms = (0..n)
            .map(|k| (th.p_o(TAU * k as f64 / n as f64) - th.mean_p_o).powi(2))
            .sum::<f64>()
            / n as f64;
        assert!((ms.sqrt() / th.dp_o - 1.0).abs() < 1e-9);
    }

    #[test]
    fn t0_solves_the_zeroth_order_energy_equation() {
        // d/dy[(y_o − y) U′] = (y_o − y) U/ℓ² with U = √T0, checked by finite differences.
        let th = paper();
        assert!(th.b2 > 0.0);
        let u = |y: f64| th.t0(y).unwrap().sqrt();
        let (yo, l2, h) = (th.inputs.y_o, th.ell * th.ell, 1e-3);
        for &y in &[0.3, 1.0, 2.0, 3.5] {
            let flux = |y: f64| (yo - y) * (u(y + h / 2.0) - u(y - h / 2.0)) / h;
            let lhs = (flux(y + h / 2.0) - flux(y - h / 2.0)) / h;
            let rhs = (yo - y) * u(y) / l2;
            assert!(
                (lhs - rhs).abs() < 1e-4 * rhs.abs(),
                "y {y}: {lhs} vs {rhs}"
            );
        }
        // T0(0) = B² v_w², finite at the free surface, and near the bottom the large-argument
        // form B² v_w² y_o/(y_o − y) e^{−2y/ℓ} (docs/physics.md §13, zeroth order) holds to
        // O(ℓ/y_o).
        assert!((th.t0(0.0).unwrap() - th.b2 * th.v_w * th.v_w).abs() < 1e-9 * th.t0(0.0).unwrap());
        assert!(th.t0(yo).unwrap().is_finite());
        let y = 0.5;
        let asym = th.b2 * th.v_w.powi(2) * yo / (yo - y) * (-2.0 * y / th.ell).exp();
        assert!((th.t0(y).unwrap() / asym - 1.0).abs() < 0.1);
        // s0 from the equation of state: p0 = t d ρ_o T0/s0.
        let s = th.s0(1.0).unwrap();
        assert!(
            (th.p0(1.0) - th.constants.t * th.inputs.d * th.rho_o * th.t0(1.0).unwrap() / s).abs()
                < 1e-9 * th.p0(1.0)
        );
    }

    #[test]
    fn b2_sign_and_threshold() {
        let mut c = paper().constants;
        c.a = 1.0;
        let th = Theory::new(paper().inputs, c);
        assert!(th.b2 < 0.0 && th.t0(1.0).is_none());
        let a_min = th.min_a_for_positive_b2().unwrap();
        c.a = a_min * 1.01;
        assert!(Theory::new(paper().inputs, c).b2 > 0.0);
        c.a = a_min * 0.99;
        assert!(Theory::new(paper().inputs, c).b2 < 0.0);
    }
}
