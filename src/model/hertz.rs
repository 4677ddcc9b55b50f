//! The Hertz–Mindlin law in the form of LAMMPS `pair gran/hertz/history` (and `fix wall/gran
//! hertz/history` for the plates), with no tangential damping (γ_t = 0) and the Coulomb cap and
//! shear truncation of the linear law (docs/physics.md §17).
//!
//! With p = √(δ R_e) (R_e = a_i a_j/(a_i + a_j), a_i for a plate):
//!
//! * F_n = p (k_n δ − γ_n m_e v_n) (unclipped, as LAMMPS and the linear law);
//! * F_s = −sign(δs) min(p k_s |δs|, μ |F_n|), δs truncated to μ|F_n|/(p k_s) while sliding.
//!
//! **2D convention.** A disk is treated as LAMMPS treats its 2D discs: the 3D Hertz expression
//! p = √(δ R_e) is kept unchanged (the contact of two parallel cylinders would be linear in δ
//! with a logarithmic correction, which no peer code uses), so that the same constants give the
//! same forces in grainbox and in a LAMMPS 2D deck. Units follow: k_n and k_s in dyn/cm², γ_n in
//! 1/(cm·s). CGS throughout.

use crate::model::contact::{clamp, Collision};
use crate::model::law::{ContactForce, ContactLaw};
use crate::model::laws::{Constants, FromConstants};

/// The Hertzian law's constants (the scene's `[contact]` section under `law = "hertz-mindlin"`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzMindlin {
    /// Normal stiffness k_n, dyn/cm² (F_n = k_n δ √(δ R_e) without damping).
    pub k_n: f64,
    /// Tangential stiffness k_s, dyn/cm² (the shear spring's stiffness is k_s √(δ R_e)).
    pub k_s: f64,
    /// Normal damping γ_n, 1/(cm·s) (multiplied by m_e √(δ R_e)).
    pub gamma_n: f64,
    /// Coulomb friction coefficient μ (dimensionless).
    pub mu: f64,
    /// Cap the stored δs at μ|F_n|/(k_s √(δ R_e)) while sliding.
    pub shear_truncation: bool,
}

/// The elastic Hertzian collision's contact time in units of δ_max/v:
/// 2 ∫₀¹ (1 − x^{5/2})^{−1/2} dx = (4/5) B(2/5, 1/2).
pub const ELASTIC_TIME_FACTOR: f64 = 2.943_275_184_324_704_7;

/// One head-on collision of the law at an impact speed: what `grainbox check` prints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impact {
    /// Impact speed, cm/s.
    pub speed: f64,
    /// Largest overlap, cm.
    pub max_overlap: f64,
    /// Contact duration (δ > 0), s.
    pub contact_time: f64,
    /// Normal coefficient of restitution (separation speed / impact speed).
    pub restitution: f64,
}

impl HertzMindlin {
    /// The elastic (γ_n = 0) head-on collision at speed `v` (cm/s) of effective mass `m_e` (g)
    /// and radius `r_e` (cm), in closed form: δ_max = (5 m_e v²/(4 k_n √R_e))^{2/5}, t_c =
    /// [`ELASTIC_TIME_FACTOR`] δ_max / v.
    pub fn elastic_impact(&self, m_e: f64, r_e: f64, v: f64) -> Impact {
        let k = self.k_n * r_e.sqrt();
        let max_overlap = (1.25 * m_e * v * v / k).powf(0.4);
        Impact {
            speed: v,
            max_overlap,
            contact_time: ELASTIC_TIME_FACTOR * max_overlap / v,
            restitution: 1.0,
        }
    }

    /// The damped head-on collision at speed `v` (cm/s) of effective mass `m_e` (g) and radius
    /// `r_e` (cm): no closed form (e depends on v), so the one-dimensional equation m_e δ̈ =
    /// −F_n(δ, δ̇) is integrated by classical Runge–Kutta with 20,000 steps per elastic contact
    /// time, the separation (δ back to 0: the law is unclipped, as the engine's) found by linear
    /// interpolation. This is the reference the engine's integrators are tested against; it
    /// shares no code with them.
    pub fn impact(&self, m_e: f64, r_e: f64, v: f64) -> Impact {
        let elastic = self.elastic_impact(m_e, r_e, v);
        let h = elastic.contact_time / 20_000.0;
        let accel = |d: f64, u: f64| {
            // u = dδ/dt (> 0 while approaching), v_n = −u.
            let p = (d.max(0.0) * r_e).sqrt();
            -p * (self.k_n * d + self.gamma_n * m_e * u) / m_e
        };
        let (mut t, mut d, mut u, mut max_d) = (0.0_f64, 0.0_f64, v, 0.0_f64);
        loop {
            let (d0, u0) = (d, u);
            let (k1d, k1u) = (u, accel(d, u));
            let (k2d, k2u) = (
                u + 0.5 * h * k1u,
                accel(d + 0.5 * h * k1d, u + 0.5 * h * k1u),
            );
            let (k3d, k3u) = (
                u + 0.5 * h * k2u,
                accel(d + 0.5 * h * k2d, u + 0.5 * h * k2u),
            );
            let (k4d, k4u) = (u + h * k3u, accel(d + h * k3d, u + h * k3u));
            d += h / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d);
            u += h / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u);
            t += h;
            max_d = max_d.max(d);
            if u < 0.0 && d <= 0.0 {
                let s = d0 / (d0 - d);
                let u_sep = u0 + s * (u - u0);
                return Impact {
                    speed: v,
                    max_overlap: max_d,
                    contact_time: t - h + s * h,
                    restitution: -u_sep / v,
                };
            }
            if t > 100.0 * elastic.contact_time {
                return Impact {
                    speed: v,
                    max_overlap: max_d,
                    contact_time: f64::INFINITY,
                    restitution: 0.0,
                };
            }
        }
    }

    /// The stiffness dF_n/dδ = (3/2) k_n √(R_e δ) at overlap `delta` (cm), dyn/cm: what sets the
    /// stability limit at a given impact.
    pub fn stiffness(&self, r_e: f64, delta: f64) -> f64 {
        1.5 * self.k_n * (r_e * delta).sqrt()
    }
}

impl ContactLaw for HertzMindlin {
    /// No onset variant.
    #[inline(always)]
    fn onset_correction(&self) -> bool {
        false
    }

    /// μ > 0 and k_s > 0.
    #[inline(always)]
    fn has_friction(&self) -> bool {
        self.mu > 0.0 && self.k_s > 0.0
    }

    /// γ_n/dt, 1/(cm·s²).
    #[inline(always)]
    fn damp(&self, dt: f64) -> f64 {
        self.gamma_n / dt
    }

    #[inline(always)]
    fn normal_force_step<const ONSET: bool>(
        &self,
        overlap: f64,
        r_e: f64,
        d_n: f64,
        m_e: f64,
        damp: f64,
    ) -> f64 {
        (overlap * r_e).sqrt() * (self.k_n * overlap - damp * m_e * d_n)
    }

    #[inline(always)]
    fn force_step<const ONSET: bool>(
        &self,
        overlap: f64,
        r_e: f64,
        d_n: f64,
        d_s: f64,
        m_e: f64,
        shear: f64,
        damp: f64,
    ) -> ContactForce {
        // Every force of the law is p = √(δ R_e) times the linear law's expression, so p is
        // factored out: the Coulomb limit of δs, μ|F_n|/(k_s p), is μ|g|/k_s with g the
        // bracket, and F_s = −p clamp(k_s δs, μ|g|). The square root then runs beside the cap
        // and its division instead of before them, which shortens a contact's longest chain
        // of latencies (BENCHMARKS.md, "Contact laws"). The same law to round-off.
        let p = (overlap * r_e).sqrt();
        let g = self.k_n * overlap - damp * m_e * d_n;
        let cap = self.mu * g.abs();
        let shear = shear + d_s;
        let f_s = -p * clamp(self.k_s * shear, cap);
        // As the linear law: a zero divisor (no truncation) makes the limit ∞ (or NaN), which
        // the clamp passes δs through unchanged.
        let divisor = if self.shear_truncation { self.k_s } else { 0.0 };
        let shear = clamp(shear, cap / divisor);
        ContactForce {
            f_n: p * g,
            f_s,
            shear,
        }
    }

    #[inline]
    fn force(
        &self,
        overlap: f64,
        r_e: f64,
        v_n: f64,
        slip: f64,
        m_e: f64,
        shear: f64,
        dt: f64,
    ) -> ContactForce {
        self.force_step::<false>(
            overlap,
            r_e,
            v_n * dt,
            slip * dt,
            m_e,
            shear,
            self.gamma_n / dt,
        )
    }

    /// (2/5) k_n √R_e δ^{5/2}.
    #[inline(always)]
    fn normal_energy(&self, overlap: f64, r_e: f64) -> f64 {
        0.4 * self.k_n * overlap * overlap * (overlap * r_e).sqrt()
    }

    /// ½ k_s √(δ R_e) δs²: the shear spring at the current overlap (its stiffness changes with
    /// δ, so the energy a spring holds is taken at the overlap of the moment; it vanishes as
    /// the contact opens).
    #[inline(always)]
    fn shear_energy(&self, overlap: f64, r_e: f64, shear: f64) -> f64 {
        0.5 * self.k_s * (overlap * r_e).sqrt() * shear * shear
    }

    /// [`HertzMindlin::impact`] as a [`Collision`]; ω₀ = π/t_c of the elastic collision (what
    /// a linear spring of the same contact time would have).
    fn impact(&self, m_e: f64, r_e: f64, v: f64) -> Collision {
        let i = HertzMindlin::impact(self, m_e, r_e, v);
        Collision {
            omega0: std::f64::consts::PI / self.elastic_impact(m_e, r_e, v).contact_time,
            contact_time: i.contact_time,
            restitution: i.restitution,
        }
    }

    /// π/√(k/m_e) with k = dF_n/dδ at the elastic collision's deepest overlap
    /// ([`HertzMindlin::stiffness`]).
    fn stability_time(&self, m_e: f64, r_e: f64, v: f64) -> f64 {
        let k = self.stiffness(r_e, self.elastic_impact(m_e, r_e, v).max_overlap);
        std::f64::consts::PI / (k / m_e).sqrt()
    }

    /// The dashpot's γ_n m_e √(δ R_e) v_n² dt; the shear force's work −F_s (ds/dt) dt less the
    /// change of the spring's energy at this step's overlap (the part of that change due to the
    /// stiffness following δ is booked with friction: the ledger closes, to that term, at dt²).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn dissipation(
        &self,
        overlap: f64,
        r_e: f64,
        m_e: f64,
        v_n: f64,
        slip: f64,
        f_s: f64,
        shear_old: f64,
        shear_new: f64,
        dt: f64,
    ) -> (f64, f64) {
        let p = (overlap * r_e).sqrt();
        let damping = self.gamma_n * m_e * p * v_n * v_n * dt;
        let friction =
            -f_s * slip * dt - 0.5 * self.k_s * p * (shear_new * shear_new - shear_old * shear_old);
        (damping, friction)
    }
}

/// The Hertzian law has no onset variant: `contact.onset_correction = true` is refused.
impl FromConstants for HertzMindlin {
    /// The constants multiply √(δ R_e) (cm): one length more in their units.
    const UNITS: (&'static str, &'static str) = ("dyn/cm^2", "1/(cm s)");

    fn from_constants(c: &Constants) -> Result<Self, (&'static str, String)> {
        if c.onset_correction {
            return Err((
                "contact.onset_correction",
                "is a variant of the cundall-strack law; the hertz-mindlin law has none (set it to false)".into(),
            ));
        }
        Ok(HertzMindlin {
            k_n: c.k_n,
            k_s: c.k_s,
            gamma_n: c.gamma_n,
            mu: c.mu,
            shear_truncation: c.shear_truncation,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> HertzMindlin {
        HertzMindlin {
            k_n: 1.7e7,
            k_s: 1.7e7,
            gamma_n: 2000.0,
            mu: 0.2,
            shear_truncation: true,
        }
    }

    /// The springs' forces are the derivatives of their energies (central differences), the
    /// normal force is LAMMPS's expression, the cap and truncation hold.
    #[test]
    fn forces_are_the_energies_derivatives_and_capped() {
        let l = law();
        let (r, h) = (0.05, 1e-9);
        for x in [1e-5, 1e-4, 1e-3] {
            let f_n = l.normal_force_step::<false>(x, r, 0.0, 1.0, 0.0);
            let de = (l.normal_energy(x + h, r) - l.normal_energy(x - h, r)) / (2.0 * h);
            assert!((f_n - de).abs() < 1e-6 * f_n, "normal {x}: {f_n} vs {de}");
            assert!((f_n - l.k_n * x * (x * r).sqrt()).abs() < 1e-9 * f_n);
            let s = 1e-7;
            let c = l.force_step::<false>(x, r, 0.0, 0.0, 1.0, s, 0.0);
            let de = (l.shear_energy(x, r, s + h * 1e-3) - l.shear_energy(x, r, s - h * 1e-3))
                / (2.0 * h * 1e-3);
            assert!(
                (c.f_s + de).abs() < 1e-5 * de,
                "shear {x}: {} vs {de}",
                c.f_s
            );
            // Far beyond the cap: |F_s| = μ F_n, δs truncated to μ F_n/(k_s p).
            let c = l.force_step::<false>(x, r, 0.0, 0.0, 1.0, 1.0, 0.0);
            assert!((c.f_s + 0.2 * f_n).abs() < 1e-12 * f_n);
            assert!((c.shear - 0.2 * f_n / (l.k_s * (x * r).sqrt())).abs() < 1e-12 * c.shear);
        }
        // LAMMPS's dashpot: √(δ R_e) γ_n m_e (approach speed).
        let f = l.force(1e-4, r, -3.0, 0.0, 0.5, 0.0, 1e-6).f_n;
        let p = (1e-4 * r).sqrt();
        assert!((f - p * (l.k_n * 1e-4 + 2000.0 * 0.5 * 3.0)).abs() < 1e-9 * f);
    }

    /// The reference integrator reproduces the closed-form elastic collision, and the damped
    /// restitution falls with the impact speed (1 − e ∝ v^{1/5} for weak damping).
    #[test]
    fn impact_reference_is_converged_and_speed_dependent() {
        let elastic = HertzMindlin {
            gamma_n: 0.0,
            ..law()
        };
        let (m, r) = (1.6e-3, 0.05);
        for v in [1.0, 10.0, 100.0] {
            let a = elastic.elastic_impact(m, r, v);
            let b = elastic.impact(m, r, v);
            assert!(
                (b.contact_time / a.contact_time - 1.0).abs() < 1e-6,
                "{a:?} {b:?}"
            );
            assert!((b.max_overlap / a.max_overlap - 1.0).abs() < 1e-8);
            assert!((b.restitution - 1.0).abs() < 1e-8);
        }
        let l = HertzMindlin {
            gamma_n: 200.0,
            ..law()
        };
        let e: Vec<f64> = [1.0, 32.0]
            .iter()
            .map(|&v| l.impact(m, r, v).restitution)
            .collect();
        assert!(e[0] > e[1] && e[1] > 0.5, "{e:?}");
        // 32^{1/5} = 2: the loss doubles (to a few per cent, weak damping).
        let ratio = (1.0 - e[1]) / (1.0 - e[0]);
        assert!((ratio - 2.0).abs() < 0.1, "{ratio}");
    }
}
