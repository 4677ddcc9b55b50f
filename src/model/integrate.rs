//! Fifth-order Gear predictor–corrector (six-value Nordsieck form) for second-order equations.
//!
//! Each coordinate q keeps the scaled derivatives `r_k = dt^k/k! · d^k q/dt^k`, k = 0..5. The
//! predictor is the Taylor (Pascal-triangle) update; after the force evaluation the corrector adds
//! `c_k Δ` with `Δ = a dt²/2 − r_2,predicted`. The coefficients are those for velocity-dependent
//! forces (Gear 1971; Allen & Tildesley App. E): c₀ = 3/16 instead of 3/20 for position-only forces.

/// The time integrators on offer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integrator {
    /// Fifth-order Gear predictor–corrector (the paper's).
    #[default]
    Gear5,
    /// Velocity Verlet with half-step velocities in the force (LAMMPS' scheme), for comparison.
    VelocityVerlet,
}

/// Corrector coefficients for second-order equations with velocity-dependent forces.
pub const GEAR5_CORRECTOR: [f64; 6] = [
    3.0 / 16.0,
    251.0 / 360.0,
    1.0,
    11.0 / 18.0,
    1.0 / 6.0,
    1.0 / 60.0,
];

/// Derivatives smaller than this are set to zero (see [`flush`]).
pub const FLUSH_BELOW: f64 = 1e-150;

/// Zero a derivative that has decayed below [`FLUSH_BELOW`].
///
/// At rest the corrector makes the higher derivatives decay geometrically through the subnormal
/// range, where each floating-point operation costs ~100× more: measured on a settled bed of 10⁴
/// disks, predict + correct took 740 µs/step without this and 160 µs/step with it (and the
/// paper scene ran 2.4× faster overall). A scaled
/// derivative below 1e-150 cannot change a position of order 1 cm anyway.
#[inline(always)]
pub fn flush(v: f64) -> f64 {
    if v.abs() < FLUSH_BELOW {
        0.0
    } else {
        v
    }
}

/// The six scaled derivative arrays of one coordinate for all particles.
///
/// Structure of arrays: the predictor and corrector stream through each order as a flat slice,
/// which the compiler vectorises; the force loop reads `r[0]`, `r[1]` and `moved`.
#[derive(Debug, Clone, Default)]
pub struct Gear {
    /// `r[k][i]` = dt^k/k! · (d/dt)^k q_i.
    pub r: [Vec<f64>; 6],
    /// The increment q(t + dt) − q(t) of the last step's drift to the state the force sees, in
    /// the coordinate's unit: for Gear-5 the predictor's r₁ + r₂ + r₃ + r₄ + r₅ (the exact
    /// integral over the step of the predicted rate polynomial), for velocity Verlet the drift
    /// r₁ = v(t + dt/2) dt. The shear history's increment (docs/physics.md §5.1). Scratch of
    /// the step: not part of the state (a restored run recomputes it at its first predictor),
    /// so not compared by `==` and zero until the first step.
    pub moved: Vec<f64>,
}

/// Equal when the derivative arrays are equal ([`Gear::moved`] is the step's scratch).
impl PartialEq for Gear {
    fn eq(&self, other: &Gear) -> bool {
        self.r == other.r
    }
}

impl Gear {
    /// `n` coordinates at rest at zero.
    pub fn zeros(n: usize) -> Gear {
        Gear {
            r: std::array::from_fn(|_| vec![0.0; n]),
            moved: vec![0.0; n],
        }
    }

    /// Number of coordinates.
    pub fn len(&self) -> usize {
        self.r[0].len()
    }

    /// True when there are no coordinates.
    pub fn is_empty(&self) -> bool {
        self.r[0].is_empty()
    }

    /// Set coordinate `i` to value `q`, rate `v` and acceleration `a` (higher derivatives zero).
    pub fn set(&mut self, i: usize, q: f64, v: f64, a: f64, dt: f64) {
        self.r[0][i] = q;
        self.r[1][i] = v * dt;
        self.r[2][i] = a * dt * dt / 2.0;
        for k in 3..6 {
            self.r[k][i] = 0.0;
        }
    }

    /// Value of coordinate `i`.
    #[inline(always)]
    pub fn value(&self, i: usize) -> f64 {
        self.r[0][i]
    }

    /// Rate of coordinate `i` (`r_1/dt`).
    #[inline(always)]
    pub fn rate(&self, i: usize, dt: f64) -> f64 {
        self.r[1][i] / dt
    }

    /// Taylor predictor, all coordinates (and their increments, [`Gear::moved`]).
    pub fn predict(&mut self) {
        self.moved_mut();
        predict_block(orders(&mut self.r), &mut self.moved);
    }

    /// [`Gear::moved`] at the length of the orders (resized after the arrays were replaced
    /// or renumbered, e.g. by a restore).
    fn moved_mut(&mut self) -> &mut [f64] {
        let n = self.r[0].len();
        if self.moved.len() != n {
            self.moved.resize(n, 0.0);
        }
        &mut self.moved
    }

    /// Corrector, all coordinates: `force[i] * inv_mass[i]` is the acceleration at the predicted
    /// state (s⁻² times the coordinate's unit).
    pub fn correct(&mut self, force: &[f64], inv_mass: &[f64], dt: f64) {
        correct_block(orders(&mut self.r), force, inv_mass, dt);
    }

    /// [`correct_predict_block`] on all coordinates.
    pub fn correct_predict(&mut self, force: &[f64], inv_mass: &[f64], dt: f64) {
        self.moved_mut();
        correct_predict_block(orders(&mut self.r), &mut self.moved, force, inv_mass, dt);
    }

    /// The six orders and [`Gear::moved`] cut into consecutive blocks of `size` particles (the
    /// last may be shorter), for loops that hand the blocks to different threads.
    pub fn blocks_mut(&mut self, size: usize) -> Vec<(Orders<'_>, &mut [f64])> {
        self.moved_mut();
        let [r0, r1, r2, r3, r4, r5] = &mut self.r;
        r0.chunks_mut(size)
            .zip(r1.chunks_mut(size))
            .zip(r2.chunks_mut(size))
            .zip(r3.chunks_mut(size))
            .zip(r4.chunks_mut(size))
            .zip(r5.chunks_mut(size))
            .zip(self.moved.chunks_mut(size))
            .map(|((((((a, b), c), d), e), f), m)| ([a, b, c, d, e, f], m))
            .collect()
    }
}

/// Taylor predictor on one block of the six orders (all of the same length), with each
/// coordinate's increment over the step into `moved` ([`Gear::moved`]).
pub fn predict_block(r: [&mut [f64]; 6], moved: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        unsafe { predict_avx2(r, moved) };
        return;
    }
    predict_orders(r, moved);
}

/// Corrector on one block of the six orders; `force` and `inv_mass` hold the block's particles.
pub fn correct_block(r: [&mut [f64]; 6], force: &[f64], inv_mass: &[f64], dt: f64) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        unsafe { correct_avx2(r, force, inv_mass, dt) };
        return;
    }
    correct_orders(r, force, inv_mass, dt);
}

/// The corrector of this step and the predictor of the next in one pass: each order is read and
/// written once instead of twice. The same operations in the same order as [`correct_block`]
/// followed by [`predict_block`] (bit-identical, `moved` included).
pub fn correct_predict_block(
    r: [&mut [f64]; 6],
    moved: &mut [f64],
    force: &[f64],
    inv_mass: &[f64],
    dt: f64,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F (checked just above).
        return unsafe { correct_predict_avx512(r, moved, force, inv_mass, dt) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { correct_predict_avx2(r, moved, force, inv_mass, dt) };
    }
    correct_predict_kernel(r, moved, force, inv_mass, dt)
}

/// [`correct_predict_block`]'s kernel (inlined into each compiled copy).
#[inline(always)]
fn correct_predict_kernel(
    r: [&mut [f64]; 6],
    moved: &mut [f64],
    force: &[f64],
    inv_mass: &[f64],
    dt: f64,
) {
    let [r0, r1, r2, r3, r4, r5] = r;
    correct_kernel::<true>(r0, r1, r2, r3, r4, r5, moved, force, inv_mass, dt);
}

/// `unsafe fn $name(args) -> ret`: `$kernel` compiled for the CPU feature `$feature` (the caller
/// checks that the CPU has it), one line per compiled copy.
macro_rules! compiled_for {
    ($feature:literal: fn $name:ident($($arg:ident: $ty:ty),*) $(-> $ret:ty)? = $kernel:path) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feature)]
        unsafe fn $name($($arg: $ty),*) $(-> $ret)? {
            $kernel($($arg),*)
        }
    };
}

// The same loops compiled twice: for the baseline x86-64 (SSE2) and for AVX2, chosen at run time;
// the fused pass, which runs 19 steps in 20, a third time for AVX-512 (eight lanes: 1.02–1.03× a
// whole step at N = 1,000, neutral at 10⁴; BENCHMARKS.md, row "Row loop and Gear kernels
// compiled for AVX2"). Only the vector width differs (no FMA contraction), so all give
// bit-identical results.
compiled_for!("avx2": fn predict_avx2(r: Orders, moved: &mut [f64]) = predict_orders);
compiled_for!("avx2": fn correct_avx2(r: Orders, f: &[f64], m: &[f64], dt: f64) = correct_orders);
compiled_for!("avx2": fn correct_predict_avx2(
    r: Orders, moved: &mut [f64], f: &[f64], m: &[f64], dt: f64) = correct_predict_kernel);
compiled_for!("avx512f": fn correct_predict_avx512(
    r: Orders, moved: &mut [f64], f: &[f64], m: &[f64], dt: f64) = correct_predict_kernel);

/// One coordinate's six Gear orders (or one block of them), each a slice of one length.
pub type Orders<'a> = [&'a mut [f64]; 6];

/// [`predict_kernel`] on the six orders.
#[inline(always)]
fn predict_orders(r: [&mut [f64]; 6], moved: &mut [f64]) {
    let [r0, r1, r2, r3, r4, r5] = r;
    predict_kernel(r0, r1, r2, r3, r4, r5, moved)
}

/// [`correct_kernel`] (corrector alone) on the six orders.
#[inline(always)]
fn correct_orders(r: [&mut [f64]; 6], force: &[f64], inv_mass: &[f64], dt: f64) {
    let [r0, r1, r2, r3, r4, r5] = r;
    correct_kernel::<false>(r0, r1, r2, r3, r4, r5, &mut [], force, inv_mass, dt);
}

/// The six orders as slices of one length: the compiler then drops the bounds checks and
/// vectorises the loops over them.
#[inline(always)]
fn orders(r: &mut [Vec<f64>; 6]) -> [&mut [f64]; 6] {
    let [r0, r1, r2, r3, r4, r5] = r;
    [r0, r1, r2, r3, r4, r5].map(|v| &mut v[..])
}

/// The corrector on one coordinate's six orders `q` (as predicted), given its acceleration
/// term `a_h` = a dt²/2 at the predicted state.
#[inline(always)]
fn corrected(q: [f64; 6], a_h: f64) -> [f64; 6] {
    let c = GEAR5_CORRECTOR;
    let delta = a_h - q[2];
    [
        q[0] + c[0] * delta,
        flush(q[1] + c[1] * delta),
        flush(q[2] + c[2] * delta),
        flush(q[3] + c[3] * delta),
        flush(q[4] + c[4] * delta),
        flush(q[5] + c[5] * delta),
    ]
}

/// The Taylor (Pascal-triangle) predictor on one coordinate's six orders, and the increment
/// it adds to the value, r₁ + r₂ + r₃ + r₄ + r₅: the integral over the step of the predicted
/// rate polynomial Σ k r_k (t/dt)^(k−1) / dt, the shear history's increment
/// (docs/physics.md §5.1).
#[inline(always)]
fn predicted(b: [f64; 6]) -> ([f64; 6], f64) {
    let [b0, b1, b2, b3, b4, b5] = b;
    let moved = b1 + b2 + b3 + b4 + b5;
    let p = [
        b0 + moved,
        b1 + 2.0 * b2 + 3.0 * b3 + 4.0 * b4 + 5.0 * b5,
        b2 + 3.0 * b3 + 6.0 * b4 + 10.0 * b5,
        b3 + 4.0 * b4 + 10.0 * b5,
        b4 + 5.0 * b5,
        b5,
    ];
    (p, moved)
}

// The kernels take each order as its own argument: references passed directly are known not to
// alias (inside an array they are not), so the loops vectorise without run-time overlap checks.
#[inline(always)]
fn predict_kernel(
    r0: &mut [f64],
    r1: &mut [f64],
    r2: &mut [f64],
    r3: &mut [f64],
    r4: &mut [f64],
    r5: &mut [f64],
    moved: &mut [f64],
) {
    let n = r0.len();
    let (r1, r2, r3, r4, r5, moved) = (
        &mut r1[..n],
        &mut r2[..n],
        &mut r3[..n],
        &mut r4[..n],
        &r5[..n],
        &mut moved[..n],
    );
    for i in 0..n {
        let (p, m) = predicted([r0[i], r1[i], r2[i], r3[i], r4[i], r5[i]]);
        (r0[i], r1[i], r2[i], r3[i], r4[i]) = (p[0], p[1], p[2], p[3], p[4]);
        moved[i] = m;
    }
}

/// The corrector loop; with `PREDICT` the next step's predictor follows in the same pass (a
/// constant, so each variant compiles to its own branch-free loop) and writes `moved` (unused
/// without it, may then be empty).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn correct_kernel<const PREDICT: bool>(
    r0: &mut [f64],
    r1: &mut [f64],
    r2: &mut [f64],
    r3: &mut [f64],
    r4: &mut [f64],
    r5: &mut [f64],
    moved: &mut [f64],
    force: &[f64],
    inv_mass: &[f64],
    dt: f64,
) {
    let h = 0.5 * dt * dt;
    let n = r0.len();
    let moved = if PREDICT { &mut moved[..n] } else { moved };
    let (r1, r2, r3, r4, r5) = (
        &mut r1[..n],
        &mut r2[..n],
        &mut r3[..n],
        &mut r4[..n],
        &mut r5[..n],
    );
    let (force, inv_mass) = (&force[..n], &inv_mass[..n]);
    for i in 0..n {
        let q = corrected(
            [r0[i], r1[i], r2[i], r3[i], r4[i], r5[i]],
            force[i] * inv_mass[i] * h,
        );
        let p = if PREDICT {
            let (p, m) = predicted(q);
            moved[i] = m;
            p
        } else {
            q
        };
        (r0[i], r1[i], r2[i], r3[i], r4[i], r5[i]) = (p[0], p[1], p[2], p[3], p[4], p[5]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Harmonic oscillator q'' = −q: exact q = cos t. Error falls by ≥ 2^4 per halving of dt.
    #[test]
    fn harmonic_oscillator_converges_at_high_order() {
        let err = |dt: f64| {
            let mut g = Gear::zeros(1);
            g.set(0, 1.0, 0.0, -1.0, dt);
            // Exact higher derivatives: q''' = 0 at t = 0, q'''' = 1.
            g.r[4][0] = dt.powi(4) / 24.0;
            let steps = (10.0 / dt).round() as usize;
            for _ in 0..steps {
                g.predict();
                let f = [-g.r[0][0]];
                g.correct(&f, &[1.0], dt);
            }
            (g.value(0) - (steps as f64 * dt).cos()).abs()
        };
        let (e1, e2) = (err(0.02), err(0.01));
        assert!(e1 / e2 > 16.0, "order too low: {e1} / {e2}");
        assert!(e2 < 1e-7);
    }
}
