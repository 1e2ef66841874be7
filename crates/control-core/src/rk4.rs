//! Classical fourth-order Runge-Kutta discretisation with sub-steps.

use crate::{
    Adjoint, ContinuousDynamics, ContinuousJacobian, DiscreteDynamics, Error, Linearization,
    Linearize, StepTape,
};
use nalgebra::{SMatrix, SVector};

/// A public method `$name` that runs `$avx2`, the AVX2 + FMA build of `$portable`, where
/// the CPU has those instructions (`crate::avx2_fma`) and `$portable` elsewhere. Both
/// builds run the same operations in the same order (Rust does not contract `a * b + c`
/// into an FMA), so their results are bit-identical; `$portable` is `#[inline(always)]`
/// so that it, and the model methods inlined into it, are compiled into each build.
macro_rules! simd_dispatch {
    ($(#[$doc:meta])* pub fn $name:ident / $avx2:ident / $portable:ident
        ($($arg:ident: $ty:ty),*) -> $ret:ty where M: $bound:ident;) => {
        $(#[$doc])*
        pub fn $name<const NX: usize, const NU: usize>(&self, $($arg: $ty),*) -> $ret
        where
            M: $bound<NX, NU>,
        {
            #[cfg(all(feature = "std", target_arch = "x86_64"))]
            {
                if crate::avx2_fma() {
                    #[allow(unsafe_code)]
                    // SAFETY: the CPU reported AVX2 and FMA (`avx2_fma`).
                    return unsafe { self.$avx2($($arg),*) };
                }
            }
            self.$portable($($arg),*)
        }

        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2<const NX: usize, const NU: usize>(&self, $($arg: $ty),*) -> $ret
        where
            M: $bound<NX, NU>,
        {
            self.$portable($($arg),*)
        }
    };
}

/// Turns a continuous model into a discrete one: one sample of length `dt` is integrated by
/// `substeps` classical RK4 steps with the input held constant (zero-order hold).
///
/// Sample `k` starts at time `t0 + k * dt`, so time-varying models (currents, references)
/// see the right clock.
///
/// When the wrapped model implements [`ContinuousJacobian`], [`Linearize`] is the exact
/// derivative of the RK4 map (the stage Jacobians chained through the sub-steps), not a
/// finite difference of it.
///
/// ```
/// use control_core::{ContinuousDynamics, DiscreteDynamics, Error, Rk4};
/// use nalgebra::Vector1;
/// struct Decay;
/// impl ContinuousDynamics<1, 1> for Decay {
///     fn derivative(&self, x: &Vector1<f64>, _u: &Vector1<f64>, _t: f64) -> Result<Vector1<f64>, Error> {
///         Ok(-x)
///     }
/// }
/// let rk = Rk4::new(Decay, 0.1, 10).unwrap();
/// let x1 = rk.step(&Vector1::new(1.0), &Vector1::new(0.0), 0).unwrap();
/// assert!((x1[0] - (-0.1f64).exp()).abs() < 1e-10);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Rk4<M> {
    model: M,
    dt: f64,
    substeps: usize,
    t0: f64,
}

impl<M> Rk4<M> {
    /// Wraps `model` with sample time `dt` split into `substeps` RK4 steps.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when `dt` is not finite and positive or `substeps` is 0.
    pub fn new(model: M, dt: f64, substeps: usize) -> Result<Self, Error> {
        crate::check_positive("RK4 sample time dt", dt)?;
        if substeps == 0 {
            return Err(Error::InvalidParameter {
                what: "RK4 substeps",
                value: 0.0,
                reason: "at least one sub-step is needed",
            });
        }
        Ok(Self {
            model,
            dt,
            substeps,
            t0: 0.0,
        })
    }

    /// Sets the time of sample 0 (default 0).
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a NaN or infinite start time.
    pub fn with_start_time(mut self, t0: f64) -> Result<Self, Error> {
        crate::check_finite("RK4 start time", &[t0])?;
        self.t0 = t0;
        Ok(self)
    }

    /// The wrapped model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The wrapped model, mutably (e.g. to change a parameter between samples).
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }

    /// Unwraps the model.
    pub fn into_inner(self) -> M {
        self.model
    }

    /// Sample time in seconds.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Number of RK4 steps per sample.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Time of sample `k`.
    pub fn time_of(&self, k: usize) -> f64 {
        self.t0 + k as f64 * self.dt
    }

    simd_dispatch! {
        /// Integrates one sample starting at absolute time `t` with the input held at `u`.
        ///
        /// # Errors
        /// Whatever the model reports, or [`Error::NonFinite`] if the result is not finite.
        pub fn integrate / integrate_avx2 / integrate_portable (
            x: &SVector<f64, NX>,
            u: &SVector<f64, NU>,
            t: f64
        ) -> Result<SVector<f64, NX>, Error>
        where M: ContinuousDynamics;
    }

    #[inline(always)]
    fn integrate_portable<const NX: usize, const NU: usize>(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
    ) -> Result<SVector<f64, NX>, Error>
    where
        M: ContinuousDynamics<NX, NU>,
    {
        let h = self.dt / self.substeps as f64;
        let mut x = *x;
        for s in 0..self.substeps {
            let ts = t + s as f64 * h;
            x = rk4(&self.model, &x, u, TimeStep { t: ts, h })?;
        }
        crate::check_finite("RK4 result", x.as_slice())?;
        Ok(x)
    }

    simd_dispatch! {
        /// Integrates one sample and returns the exact Jacobians of the RK4 map.
        ///
        /// # Errors
        /// Whatever the model reports.
        pub fn integrate_with_jacobian / integrate_with_jacobian_avx2 / integrate_with_jacobian_portable (
            x: &SVector<f64, NX>,
            u: &SVector<f64, NU>,
            t: f64
        ) -> Result<Linearization<NX, NU>, Error>
        where M: ContinuousJacobian;
    }

    #[inline(always)]
    fn integrate_with_jacobian_portable<const NX: usize, const NU: usize>(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
    ) -> Result<Linearization<NX, NU>, Error>
    where
        M: ContinuousJacobian<NX, NU>,
    {
        let h = self.dt / self.substeps as f64;
        let mut x = *x;
        // Sensitivities of the current iterate with respect to the initial state and the input.
        let mut sx = SMatrix::<f64, NX, NX>::identity();
        let mut su = SMatrix::<f64, NX, NU>::zeros();
        for s in 0..self.substeps {
            let ts = t + s as f64 * h;
            let l1 = self.model.jacobian(&x, u, ts)?;
            let x2 = x + l1.value * (h / 2.0);
            let l2 = self.model.jacobian(&x2, u, ts + h / 2.0)?;
            let x3 = x + l2.value * (h / 2.0);
            let l3 = self.model.jacobian(&x3, u, ts + h / 2.0)?;
            let x4 = x + l3.value * h;
            let l4 = self.model.jacobian(&x4, u, ts + h)?;
            // Stage derivatives w.r.t. the sub-step's starting point (dk/dx, whose direct
            // partials are the A_i themselves) and the input (dk/du).
            let stages = [&l2.a, &l3.a, &l4.a];
            let mut phi_x = rk4_sensitivity_increment(h, stages, [&l1.a, &l2.a, &l3.a, &l4.a]);
            for i in 0..NX {
                phi_x[(i, i)] += 1.0;
            }
            let phi_u = rk4_sensitivity_increment(h, stages, [&l1.b, &l2.b, &l3.b, &l4.b]);
            x += (l1.value + l2.value * 2.0 + l3.value * 2.0 + l4.value) * (h / 6.0);
            chain_substep(s, (&mut sx, &mut su), phi_x, phi_u);
        }
        crate::check_finite("RK4 result", x.as_slice())?;
        Ok(Linearization {
            value: x,
            a: sx,
            b: su,
        })
    }

    simd_dispatch! {
        /// Integrates one sample like [`Rk4::integrate_with_jacobian`] (the same value) and
        /// returns the first-order transition of each sub-step instead of the exact Jacobian
        /// of the RK4 map: I + h A and h B with A, B the model's Jacobians at the sub-step's
        /// start, chained through the sub-steps. One Jacobian and three derivatives per
        /// sub-step instead of four Jacobians and the stage products; the Jacobians are off
        /// by O(h^2) per sub-step (the exact ones carry (h A)^2 / 2 + ...). See
        /// [`Rk4FirstOrder`].
        ///
        /// # Errors
        /// Whatever the model reports, or [`Error::NonFinite`] if the result is not finite.
        pub fn integrate_with_first_order_jacobian / integrate_with_first_order_jacobian_avx2 / integrate_with_first_order_jacobian_portable (
            x: &SVector<f64, NX>,
            u: &SVector<f64, NU>,
            t: f64
        ) -> Result<Linearization<NX, NU>, Error>
        where M: ContinuousJacobian;
    }

    #[inline(always)]
    fn integrate_with_first_order_jacobian_portable<const NX: usize, const NU: usize>(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
    ) -> Result<Linearization<NX, NU>, Error>
    where
        M: ContinuousJacobian<NX, NU>,
    {
        let h = self.dt / self.substeps as f64;
        let mut x = *x;
        let mut sx = SMatrix::<f64, NX, NX>::identity();
        let mut su = SMatrix::<f64, NX, NU>::zeros();
        for s in 0..self.substeps {
            let ts = t + s as f64 * h;
            let l1 = self.model.jacobian(&x, u, ts)?;
            // The stages as in `integrate_with_jacobian` (the same sums: the same value).
            let k2 = self
                .model
                .derivative(&(x + l1.value * (h / 2.0)), u, ts + h / 2.0)?;
            let k3 = self
                .model
                .derivative(&(x + k2 * (h / 2.0)), u, ts + h / 2.0)?;
            let k4 = self.model.derivative(&(x + k3 * h), u, ts + h)?;
            x += (l1.value + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            let mut phi_x = l1.a * h;
            for i in 0..NX {
                phi_x[(i, i)] += 1.0;
            }
            chain_substep(s, (&mut sx, &mut su), phi_x, l1.b * h);
        }
        crate::check_finite("RK4 result", x.as_slice())?;
        Ok(Linearization {
            value: x,
            a: sx,
            b: su,
        })
    }
}

/// An [`Rk4`] model whose [`Linearize`] is first order: the state advances by RK4 exactly
/// as [`Rk4`]'s does, but the Jacobians are I + h A and h B per sub-step
/// ([`Rk4::integrate_with_first_order_jacobian`]) instead of the exact derivative of the
/// RK4 map.
///
/// For a Kalman filter's covariance transition where the exact sensitivities cost too
/// much: one Jacobian and three derivatives per sub-step instead of four Jacobians and
/// three N x N x N products. The transition is off by O(h^2) per sub-step, which is small
/// against the model's time constants when h |lambda| is small (h |lambda| = 0.1 leaves
/// about 0.5 %). Not for an MPC's SQP, whose steps need the exact derivative of the
/// prediction. The provided adjoint methods of [`Linearize`] use these Jacobians too.
///
/// ```
/// use control_core::{ContinuousDynamics, ContinuousJacobian, Error, Linearize, Rk4, Rk4FirstOrder};
/// use nalgebra::{Matrix2, Vector1, Vector2};
/// struct Oscillator; // x_dot = [x1, -x0 + u]
/// impl ContinuousDynamics<2, 1> for Oscillator {
///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
///         Ok(Vector2::new(x[1], -x[0] + u[0]))
///     }
/// }
/// impl ContinuousJacobian<2, 1> for Oscillator {}
/// let exact = Rk4::new(Oscillator, 0.1, 1)?;
/// let first = Rk4FirstOrder::new(Rk4::new(Oscillator, 0.1, 1)?);
/// let (x, u) = (Vector2::new(1.0, 0.0), Vector1::new(0.5));
/// let (e, f) = (exact.linearize(&x, &u, 0)?, first.linearize(&x, &u, 0)?);
/// assert_eq!(e.value, f.value);                                    // the same RK4 step
/// let i_plus_ha = Matrix2::new(1.0, 0.1, -0.1, 1.0);
/// assert!((f.a - i_plus_ha).amax() < 1e-8);                        // I + h A (A by differences here)
/// assert!((e.a - f.a).amax() < 0.006);                             // (h A)^2 / 2 = 0.005 apart
/// # Ok::<(), Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Rk4FirstOrder<M> {
    rk4: Rk4<M>,
}

impl<M> Rk4FirstOrder<M> {
    /// The first-order linearisation of `rk4` (its sample time, sub-steps and start time).
    ///
    /// ```
    /// use control_core::{DiscreteDynamics, Error, Rk4, Rk4FirstOrder};
    /// # use control_core::ContinuousDynamics;
    /// # use nalgebra::Vector1;
    /// # struct Decay;
    /// # impl ContinuousDynamics<1, 1> for Decay {
    /// #     fn derivative(&self, x: &Vector1<f64>, _u: &Vector1<f64>, _t: f64) -> Result<Vector1<f64>, Error> { Ok(-x) }
    /// # }
    /// let model = Rk4FirstOrder::new(Rk4::new(Decay, 0.5, 2)?);
    /// assert_eq!(model.sample_time(), 0.5);
    /// assert_eq!(model.rk4().substeps(), 2);
    /// # Ok::<(), Error>(())
    /// ```
    pub fn new(rk4: Rk4<M>) -> Self {
        Self { rk4 }
    }

    /// The RK4 discretisation it wraps.
    pub fn rk4(&self) -> &Rk4<M> {
        &self.rk4
    }

    /// Unwraps it.
    pub fn into_inner(self) -> Rk4<M> {
        self.rk4
    }
}

impl<M, const NX: usize, const NU: usize> DiscreteDynamics<NX, NU> for Rk4FirstOrder<M>
where
    M: ContinuousDynamics<NX, NU>,
{
    fn sample_time(&self) -> f64 {
        self.rk4.dt
    }

    fn step(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<SVector<f64, NX>, Error> {
        self.rk4.step(x, u, k)
    }
}

impl<M, const NX: usize, const NU: usize> Linearize<NX, NU> for Rk4FirstOrder<M>
where
    M: ContinuousJacobian<NX, NU>,
{
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<Linearization<NX, NU>, Error> {
        crate::check_finite("linearisation state", x.as_slice())?;
        crate::check_finite("linearisation input", u.as_slice())?;
        self.rk4
            .integrate_with_first_order_jacobian(x, u, self.rk4.time_of(k))
    }
}

/// Chains sub-step `s`'s sensitivities (phi_x, phi_u) onto the sample's so far: the
/// first sub-step starts from the identity and zero sensitivities, so it takes them as
/// they are (an MPC predicting with one sub-step skips both products).
#[inline(always)]
fn chain_substep<const NX: usize, const NU: usize>(
    s: usize,
    (sx, su): (&mut SMatrix<f64, NX, NX>, &mut SMatrix<f64, NX, NU>),
    phi_x: SMatrix<f64, NX, NX>,
    phi_u: SMatrix<f64, NX, NU>,
) {
    if s == 0 {
        *su = phi_u;
        *sx = phi_x;
    } else {
        let mut su_next = phi_u;
        crate::kernels::gemm_acc(&mut su_next, 1.0, &phi_x, su);
        *su = su_next;
        *sx = phi_x * *sx;
    }
}

impl<M> Rk4<M> {
    simd_dispatch! {
        /// Integrates one sample and returns `(dF/dx)^T lambda` and `(dF/du)^T lambda` by a
        /// reverse sweep through the RK4 stages (reverse-mode differentiation of the
        /// integrator): per sub-step, four stage evaluations forward, then four continuous
        /// vector-Jacobian products backward. No Jacobian matrix is formed or multiplied.
        ///
        /// With several sub-steps the states at the sub-step starts are recomputed from the
        /// sample's start for each sub-step of the backward sweep (no tape, no allocation):
        /// S (S + 1) / 2 forward sub-steps for S sub-steps; an MPC predicting with one sub-step
        /// per sample pays one.
        ///
        /// # Errors
        /// Whatever the model reports.
        pub fn integrate_with_adjoint / integrate_with_adjoint_avx2 / integrate_with_adjoint_portable (
            x: &SVector<f64, NX>,
            u: &SVector<f64, NU>,
            t: f64,
            lambda: &SVector<f64, NX>
        ) -> Result<Adjoint<NX, NU>, Error>
        where M: ContinuousJacobian;
    }

    #[inline(always)]
    fn integrate_with_adjoint_portable<const NX: usize, const NU: usize>(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
        lambda: &SVector<f64, NX>,
    ) -> Result<Adjoint<NX, NU>, Error>
    where
        M: ContinuousJacobian<NX, NU>,
    {
        let h = self.dt / self.substeps as f64;
        // The value is the last sub-step's result, assembled in the first backward pass.
        let mut value = *x;
        let mut gx = *lambda;
        let mut gu = SVector::<f64, NU>::zeros();
        for s in (0..self.substeps).rev() {
            // The start of sub-step s (recomputed: no tape).
            let mut xs = *x;
            for r in 0..s {
                xs = rk4(
                    &self.model,
                    &xs,
                    u,
                    TimeStep {
                        t: t + r as f64 * h,
                        h,
                    },
                )?;
            }
            let ts = t + s as f64 * h;
            let stages = first_stages(&self.model, &xs, u, ts, h)?;
            let last = s + 1 == self.substeps;
            let end = self.sweep_substep(&xs, stages, u, ts, h, last, &mut gx, &mut gu)?;
            if last {
                value = end;
            }
        }
        crate::check_finite("RK4 adjoint", gx.as_slice())?;
        crate::check_finite("RK4 adjoint", gu.as_slice())?;
        Ok(Adjoint {
            value,
            x: gx,
            u: gu,
        })
    }
}

impl<M> Rk4<M> {
    /// One RK4 sub-step of length `h` from `xs` at `ts`, backwards: given its first three
    /// stage derivatives, the four vector-Jacobian products push the co-vector `gx` on the
    /// sub-step's end back to its start (in place) and add the input part to `gu`.
    /// Returns the sub-step's end state xs + h/6 (k1 + 2 k2 + 2 k3 + k4), checked finite
    /// right after k4 when `check_end` (the sample's value).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // private: the sweep's state, passed in place
    fn sweep_substep<const NX: usize, const NU: usize>(
        &self,
        xs: &SVector<f64, NX>,
        [k1, k2, k3]: [SVector<f64, NX>; 3],
        u: &SVector<f64, NU>,
        ts: f64,
        h: f64,
        check_end: bool,
        gx: &mut SVector<f64, NX>,
        gu: &mut SVector<f64, NU>,
    ) -> Result<SVector<f64, NX>, Error>
    where
        M: ContinuousJacobian<NX, NU>,
    {
        let x2 = xs + k1 * (h / 2.0);
        let x3 = xs + k2 * (h / 2.0);
        let x4 = xs + k3 * h;
        // x+ = xs + h/6 (k1 + 2 k2 + 2 k3 + k4); adjoints of the stages:
        let g4 = *gx * (h / 6.0);
        let a4 = self.model.derivative_adjoint(&x4, u, ts + h, &g4)?;
        let end = xs + (k1 + k2 * 2.0 + k3 * 2.0 + a4.value) * (h / 6.0);
        if check_end {
            crate::check_finite("RK4 result", end.as_slice())?;
        }
        let g3 = *gx * (h / 3.0) + a4.x * h;
        let a3 = self.model.derivative_adjoint(&x3, u, ts + h / 2.0, &g3)?;
        let g2 = *gx * (h / 3.0) + a3.x * (h / 2.0);
        let a2 = self.model.derivative_adjoint(&x2, u, ts + h / 2.0, &g2)?;
        let g1 = *gx * (h / 6.0) + a2.x * (h / 2.0);
        let a1 = self.model.derivative_adjoint(xs, u, ts, &g1)?;
        *gx += a4.x + a3.x + a2.x + a1.x;
        *gu += a4.u + a3.u + a2.u + a1.u;
        Ok(end)
    }

    simd_dispatch! {
        /// [`Rk4::integrate`] that records k1, k2, k3 in `tape` for
        /// [`Rk4::integrate_with_adjoint_taped`] (one sub-step; with several it records
        /// nothing and integrates as `integrate`). The same value to the bit.
        ///
        /// # Errors
        /// As [`Rk4::integrate`].
        pub fn integrate_taped / integrate_taped_avx2 / integrate_taped_portable (
            x: &SVector<f64, NX>,
            u: &SVector<f64, NU>,
            t: f64,
            tape: &mut StepTape<NX>
        ) -> Result<SVector<f64, NX>, Error>
        where M: ContinuousDynamics;
    }

    #[inline(always)]
    fn integrate_taped_portable<const NX: usize, const NU: usize>(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
        tape: &mut StepTape<NX>,
    ) -> Result<SVector<f64, NX>, Error>
    where
        M: ContinuousDynamics<NX, NU>,
    {
        tape.recorded = false;
        if self.substeps != 1 {
            return self.integrate_portable(x, u, t);
        }
        // rk4_step's operations, keeping the stages.
        let h = self.dt / self.substeps as f64;
        let stages = first_stages(&self.model, x, u, t, h)?;
        let value = last_stage(&self.model, x, &stages, u, t, h)?;
        crate::check_finite("RK4 result", value.as_slice())?;
        tape.stages = stages;
        tape.recorded = true;
        Ok(value)
    }

    simd_dispatch! {
        /// [`Rk4::integrate_with_adjoint`] from a tape that [`Rk4::integrate_taped`]
        /// recorded at the same `x`, `u`, `t`: the four vector-Jacobian products only, no
        /// forward stage recomputed; the same values to the bit. Without a recorded tape it
        /// is `integrate_with_adjoint`.
        ///
        /// # Errors
        /// As [`Rk4::integrate_with_adjoint`].
        pub fn integrate_with_adjoint_taped / integrate_with_adjoint_taped_avx2 / integrate_with_adjoint_taped_portable (
            x: &SVector<f64, NX>,
            u: &SVector<f64, NU>,
            t: f64,
            lambda: &SVector<f64, NX>,
            tape: &StepTape<NX>
        ) -> Result<Adjoint<NX, NU>, Error>
        where M: ContinuousJacobian;
    }

    #[inline(always)]
    fn integrate_with_adjoint_taped_portable<const NX: usize, const NU: usize>(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
        lambda: &SVector<f64, NX>,
        tape: &StepTape<NX>,
    ) -> Result<Adjoint<NX, NU>, Error>
    where
        M: ContinuousJacobian<NX, NU>,
    {
        if self.substeps != 1 || !tape.recorded {
            return self.integrate_with_adjoint_portable(x, u, t, lambda);
        }
        // integrate_with_adjoint's sweep for one sub-step, its stages from the tape.
        let h = self.dt / self.substeps as f64;
        let mut gx = *lambda;
        let mut gu = SVector::<f64, NU>::zeros();
        let value = self.sweep_substep(x, tape.stages, u, t, h, true, &mut gx, &mut gu)?;
        crate::check_finite("RK4 adjoint", gx.as_slice())?;
        crate::check_finite("RK4 adjoint", gu.as_slice())?;
        Ok(Adjoint {
            value,
            x: gx,
            u: gu,
        })
    }
}

/// One RK4 sub-step's sensitivity increment in a block of directions: with the stage
/// Jacobians A_2, A_3, A_4 (df/dx at the second to fourth stages) and the direct partials
/// B_1..B_4 of the stage derivatives in those directions (df/du for an input, df/dp for a
/// parameter held over the step, the A_i themselves for the start state),
/// k_1 = B_1, k_i = B_i + c_i h A_i k_{i-1} (c = 1/2, 1/2, 1), it returns
/// h/6 (k_1 + 2 k_2 + 2 k_3 + k_4): the derivative of the sub-step's increment. The start
/// state's sensitivity adds the identity. Accumulated in place (no temporaries of the
/// products) and summed entry by entry; `#[inline(always)]`, so it is compiled into the
/// callers' AVX2 builds. [`Rk4`]'s linearisation is built on it.
///
/// ```
/// use control_core::rk4_sensitivity_increment;
/// use nalgebra::{Matrix1, Vector1};
/// // x' = -x: every stage Jacobian is -1, and the increment's derivative is the RK4
/// // polynomial minus one, -h + h^2/2 - h^3/6 + h^4/24.
/// let (a, h) = (Matrix1::new(-1.0), 0.1);
/// let phi = rk4_sensitivity_increment(h, [&a; 3], [&a; 4]);
/// let exact: f64 = -h + h * h / 2.0 - h.powi(3) / 6.0 + h.powi(4) / 24.0;
/// assert!((phi[0] - exact).abs() < 1e-15);
/// // The input direction of x' = -x + u: B = 1 at every stage.
/// let b = Vector1::new(1.0);
/// let phi_u = rk4_sensitivity_increment(h, [&a; 3], [&b; 4]);
/// assert!((phi_u[0] - (h - h * h / 2.0 + h.powi(3) / 6.0 - h.powi(4) / 24.0)).abs() < 1e-15);
/// ```
#[inline(always)]
pub fn rk4_sensitivity_increment<const NX: usize, const C: usize>(
    h: f64,
    a: [&SMatrix<f64, NX, NX>; 3],
    b: [&SMatrix<f64, NX, C>; 4],
) -> SMatrix<f64, NX, C> {
    let mut k2 = *b[1];
    crate::kernels::gemm_acc(&mut k2, h / 2.0, a[0], b[0]);
    let mut k3 = *b[2];
    crate::kernels::gemm_acc(&mut k3, h / 2.0, a[1], &k2);
    let mut k4 = *b[3];
    crate::kernels::gemm_acc(&mut k4, h, a[2], &k3);
    let mut phi = SMatrix::<f64, NX, C>::zeros();
    weighted_stage_sum(
        phi.as_mut_slice(),
        [b[0].as_slice(), k2.as_slice(), k3.as_slice(), k4.as_slice()],
        h / 6.0,
    );
    phi
}

/// out = w (k1 + 2 k2 + 2 k3 + k4), entry by entry (slices of equal length).
#[inline]
fn weighted_stage_sum(out: &mut [f64], k: [&[f64]; 4], w: f64) {
    for (i, o) in out.iter_mut().enumerate() {
        *o = (k[0][i] + (k[1][i] + k[2][i]) * 2.0 + k[3][i]) * w;
    }
}

/// The time interval of one integration step: from `t`, of length `h` (s).
///
/// ```
/// use control_core::TimeStep;
/// // The third of four sub-steps of a 0.5 s sample starting at t = 10 s.
/// let h = 0.5 / 4.0;
/// let step = TimeStep { t: 10.0 + 2.0 * h, h };
/// assert_eq!(step.t + step.h, 10.375);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeStep {
    /// The step's start time, s.
    pub t: f64,
    /// Its length, s.
    pub h: f64,
}

/// One classical RK4 step over `step` (from `step.t`, length `step.h`) with the input held
/// at `u`.
///
/// # Example
/// x_dot = -x from 1 over h = 0.1: RK4 is the degree-4 Taylor polynomial of e^-h, so it
/// misses e^-0.1 by about h^5 / 120.
/// ```
/// use control_core::{ContinuousDynamics, Error, TimeStep, rk4};
/// use nalgebra::Vector1;
/// struct Decay;
/// impl ContinuousDynamics<1, 1> for Decay {
///     fn derivative(&self, x: &Vector1<f64>, _u: &Vector1<f64>, _t: f64) -> Result<Vector1<f64>, Error> {
///         Ok(-x)
///     }
/// }
/// let h = 0.1;
/// let x1 = rk4(&Decay, &Vector1::new(1.0), &Vector1::zeros(), TimeStep { t: 0.0, h })?;
/// let taylor = 1.0 - h + h * h / 2.0 - h.powi(3) / 6.0 + h.powi(4) / 24.0;
/// assert!((x1[0] - taylor).abs() < 1e-15);
/// assert!((x1[0] - (-h).exp()).abs() < h.powi(5) / 120.0 * 1.01);
/// # Ok::<(), Error>(())
/// ```
///
/// # Errors
/// Whatever the model reports at one of the four stages.
#[inline(always)]
pub fn rk4<M, const NX: usize, const NU: usize>(
    model: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    step: TimeStep,
) -> Result<SVector<f64, NX>, Error>
where
    M: ContinuousDynamics<NX, NU> + ?Sized,
{
    let stages = first_stages(model, x, u, step.t, step.h)?;
    last_stage(model, x, &stages, u, step.t, step.h)
}

/// One classical RK4 step of length `h` from time `t` (five positional arguments; [`rk4`]
/// takes the interval as a [`TimeStep`]).
///
/// # Errors
/// Whatever the model reports at one of the four stages.
#[deprecated(since = "0.1.0", note = "use `rk4(model, x, u, TimeStep { t, h })`")]
#[inline(always)]
pub fn rk4_step<M, const NX: usize, const NU: usize>(
    model: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    t: f64,
    h: f64,
) -> Result<SVector<f64, NX>, Error>
where
    M: ContinuousDynamics<NX, NU> + ?Sized,
{
    rk4(model, x, u, TimeStep { t, h })
}

/// RK4's first three stage derivatives k1, k2, k3 (what a taped step keeps and a
/// recomputing adjoint sweep needs).
#[inline(always)]
fn first_stages<M, const NX: usize, const NU: usize>(
    model: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    t: f64,
    h: f64,
) -> Result<[SVector<f64, NX>; 3], Error>
where
    M: ContinuousDynamics<NX, NU> + ?Sized,
{
    let k1 = model.derivative(x, u, t)?;
    let k2 = model.derivative(&(x + k1 * (h / 2.0)), u, t + h / 2.0)?;
    let k3 = model.derivative(&(x + k2 * (h / 2.0)), u, t + h / 2.0)?;
    Ok([k1, k2, k3])
}

/// The step's end x + h/6 (k1 + 2 k2 + 2 k3 + k4) from its first three stages.
#[inline(always)]
fn last_stage<M, const NX: usize, const NU: usize>(
    model: &M,
    x: &SVector<f64, NX>,
    [k1, k2, k3]: &[SVector<f64, NX>; 3],
    u: &SVector<f64, NU>,
    t: f64,
    h: f64,
) -> Result<SVector<f64, NX>, Error>
where
    M: ContinuousDynamics<NX, NU> + ?Sized,
{
    let k4 = model.derivative(&(x + k3 * h), u, t + h)?;
    Ok(x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0))
}

impl<M, const NX: usize, const NU: usize> DiscreteDynamics<NX, NU> for Rk4<M>
where
    M: ContinuousDynamics<NX, NU>,
{
    fn sample_time(&self) -> f64 {
        self.dt
    }

    fn step(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<SVector<f64, NX>, Error> {
        self.integrate(x, u, self.time_of(k))
    }
}

impl<M, const NX: usize, const NU: usize> Linearize<NX, NU> for Rk4<M>
where
    M: ContinuousJacobian<NX, NU>,
{
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<Linearization<NX, NU>, Error> {
        crate::check_finite("linearisation state", x.as_slice())?;
        crate::check_finite("linearisation input", u.as_slice())?;
        self.integrate_with_jacobian(x, u, self.time_of(k))
    }

    /// The reverse sweep through the RK4 stages ([`Rk4::integrate_with_adjoint`]).
    fn step_adjoint(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
        lambda: &SVector<f64, NX>,
    ) -> Result<Adjoint<NX, NU>, Error> {
        crate::check_finite("adjoint state", x.as_slice())?;
        crate::check_finite("adjoint input", u.as_slice())?;
        crate::check_finite("adjoint co-vector", lambda.as_slice())?;
        self.integrate_with_adjoint(x, u, self.time_of(k), lambda)
    }

    /// [`Rk4::integrate_taped`]: with one sub-step the tape holds k1, k2, k3.
    #[inline(always)]
    fn step_taped(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
        tape: &mut StepTape<NX>,
    ) -> Result<SVector<f64, NX>, Error> {
        self.integrate_taped(x, u, self.time_of(k), tape)
    }

    /// [`Rk4::integrate_with_adjoint_taped`]: four vector-Jacobian products, no forward
    /// stage recomputed.
    #[inline(always)]
    fn step_adjoint_taped(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
        lambda: &SVector<f64, NX>,
        tape: &StepTape<NX>,
    ) -> Result<Adjoint<NX, NU>, Error> {
        crate::check_finite("adjoint state", x.as_slice())?;
        crate::check_finite("adjoint input", u.as_slice())?;
        crate::check_finite("adjoint co-vector", lambda.as_slice())?;
        self.integrate_with_adjoint_taped(x, u, self.time_of(k), lambda, tape)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix2x1, Vector1, Vector2};

    /// A damped pendulum with a torque input: nonlinear in the state, so every chain-rule
    /// product and every stage of the reverse sweep carries information.
    struct Pendulum;
    impl ContinuousDynamics<2, 1> for Pendulum {
        fn derivative(
            &self,
            x: &Vector2<f64>,
            u: &Vector1<f64>,
            _t: f64,
        ) -> Result<Vector2<f64>, Error> {
            Ok(Vector2::new(
                x[1],
                -9.81 * x[0].sin() - 0.3 * x[1] * x[1].abs() + u[0],
            ))
        }
    }
    impl ContinuousJacobian<2, 1> for Pendulum {
        fn jacobian(
            &self,
            x: &Vector2<f64>,
            u: &Vector1<f64>,
            t: f64,
        ) -> Result<Linearization<2, 1>, Error> {
            Ok(Linearization {
                value: self.derivative(x, u, t)?,
                a: Matrix2::new(0.0, 1.0, -9.81 * x[0].cos(), -0.6 * x[1].abs()),
                b: Matrix2x1::new(0.0, 1.0),
            })
        }
    }

    /// The first-order linearisation: the exact one's value to the bit; I + h A and h B
    /// from the model's own Jacobian with one sub-step; the product of the sub-steps'
    /// transitions with several (each at its sub-step's start, along the RK4 path); an
    /// O(h^2) distance from the exact Jacobian (halving h quarters it); the exact one's
    /// input checks.
    #[test]
    fn first_order_linearisation() {
        let (x, u) = (Vector2::new(0.7, -0.4), Vector1::new(0.3));
        let h = 0.05;
        let exact = Rk4::new(Pendulum, h, 1).unwrap();
        let first = Rk4FirstOrder::new(Rk4::new(Pendulum, h, 1).unwrap());
        let (e, f) = (
            exact.linearize(&x, &u, 0).unwrap(),
            first.linearize(&x, &u, 0).unwrap(),
        );
        assert_eq!(e.value, f.value);
        assert_eq!(f.value, exact.step(&x, &u, 0).unwrap());
        let j = Pendulum.jacobian(&x, &u, 0.0).unwrap();
        assert_eq!(f.a, j.a * h + Matrix2::identity());
        assert_eq!(f.b, j.b * h);
        // Three sub-steps of a 0.15 s sample: the chained transitions along the RK4 path.
        let three = Rk4FirstOrder::new(Rk4::new(Pendulum, 3.0 * h, 3).unwrap());
        let l3 = three.linearize(&x, &u, 0).unwrap();
        let (mut xs, mut a, mut b) = (x, Matrix2::identity(), Matrix2x1::zeros());
        for s in 0..3 {
            let js = Pendulum.jacobian(&xs, &u, s as f64 * h).unwrap();
            let phi = js.a * h + Matrix2::identity();
            b = phi * b + js.b * h;
            a = phi * a;
            xs = Rk4::new(Pendulum, h, 1).unwrap().step(&xs, &u, 0).unwrap();
        }
        approx::assert_relative_eq!(l3.a, a, epsilon = 1e-14);
        approx::assert_relative_eq!(l3.b, b, epsilon = 1e-14);
        approx::assert_relative_eq!(l3.value, xs, epsilon = 1e-14);
        // The distance from the exact Jacobian is second order in h.
        let gap = |h: f64| {
            let e = Rk4::new(Pendulum, h, 1)
                .unwrap()
                .linearize(&x, &u, 0)
                .unwrap();
            let f = Rk4FirstOrder::new(Rk4::new(Pendulum, h, 1).unwrap())
                .linearize(&x, &u, 0)
                .unwrap();
            (e.a - f.a).amax()
        };
        let ratio = gap(0.02) / gap(0.01);
        assert!((ratio - 4.0).abs() < 0.2, "ratio {ratio}");
        assert!(
            first
                .linearize(&Vector2::new(f64::NAN, 0.0), &u, 0)
                .is_err()
        );
        assert!(
            first
                .linearize(&x, &Vector1::new(f64::INFINITY), 0)
                .is_err()
        );
        assert_eq!(first.sample_time(), h);
        assert_eq!(first.step(&x, &u, 0).unwrap(), e.value);
    }

    /// A taped step gives the plain step's value to the bit and records k1, k2, k3 (with
    /// one sub-step); the sweep from the tape gives the recomputing sweep's value and
    /// products to the bit. With several sub-steps nothing is recorded and both fall back.
    #[test]
    fn taped_steps_and_sweeps_equal_the_recomputing_ones_to_the_bit() {
        let lambda = Vector2::new(1.5, -0.25);
        for substeps in [1, 3] {
            let rk = Rk4::new(Pendulum, 0.2, substeps).unwrap();
            for (x, u, k) in [
                (Vector2::new(0.7, -1.3), Vector1::new(0.4), 0),
                (Vector2::new(-2.9, 0.8), Vector1::new(-1.7), 5),
            ] {
                let mut tape = StepTape::default();
                let taped = rk.step_taped(&x, &u, k, &mut tape).unwrap();
                assert_eq!(taped, rk.step(&x, &u, k).unwrap());
                assert_eq!(tape.recorded, substeps == 1);
                if substeps == 1 {
                    let k1 = Pendulum.derivative(&x, &u, rk.time_of(k)).unwrap();
                    assert_eq!(tape.stages[0], k1);
                }
                let from_tape = rk.step_adjoint_taped(&x, &u, k, &lambda, &tape).unwrap();
                let recomputed = rk.step_adjoint(&x, &u, k, &lambda).unwrap();
                assert_eq!(from_tape, recomputed);
                assert_eq!(from_tape.value, taped);
            }
        }
        // The provided methods (a model that is not an RK4) record nothing and recompute.
        struct Linear;
        impl DiscreteDynamics<2, 1> for Linear {
            fn sample_time(&self) -> f64 {
                0.1
            }
            fn step(
                &self,
                x: &Vector2<f64>,
                u: &Vector1<f64>,
                _k: usize,
            ) -> Result<Vector2<f64>, Error> {
                Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
            }
        }
        impl Linearize<2, 1> for Linear {}
        let mut tape = StepTape {
            recorded: true,
            ..Default::default()
        };
        let (x, u) = (Vector2::new(1.0, 2.0), Vector1::new(3.0));
        assert_eq!(
            Linear.step_taped(&x, &u, 0, &mut tape).unwrap(),
            Linear.step(&x, &u, 0).unwrap()
        );
        assert!(!tape.recorded);
        assert_eq!(
            Linear
                .step_adjoint_taped(&x, &u, 0, &lambda, &tape)
                .unwrap(),
            Linear.step_adjoint(&x, &u, 0, &lambda).unwrap()
        );
        // A non-finite co-vector is refused as by step_adjoint.
        let rk = Rk4::new(Pendulum, 0.2, 1).unwrap();
        let mut tape = StepTape::default();
        rk.step_taped(&x, &u, 0, &mut tape).unwrap();
        assert!(matches!(
            rk.step_adjoint_taped(&x, &u, 0, &Vector2::new(f64::NAN, 0.0), &tape),
            Err(Error::NonFinite { .. })
        ));
    }

    /// The AVX2 builds compute the same operations in the same order as the portable
    /// code, so their results are bit-identical (not merely close).
    #[test]
    fn avx2_builds_are_bit_identical_to_the_portable_code() {
        if !crate::avx2_fma() {
            return; // Nothing to compare on this CPU: only the portable code runs.
        }
        let x = Vector2::new(0.7, -1.3);
        let u = Vector1::new(0.4);
        let lambda = Vector2::new(1.5, -0.25);
        for substeps in [1, 3] {
            let rk = Rk4::new(Pendulum, 0.2, substeps).unwrap();
            #[cfg(all(feature = "std", target_arch = "x86_64"))]
            #[allow(unsafe_code)]
            // SAFETY: `avx2_fma` returned true above.
            unsafe {
                assert_eq!(
                    rk.integrate_avx2(&x, &u, 0.1).unwrap(),
                    rk.integrate_portable(&x, &u, 0.1).unwrap()
                );
                let (fast, plain) = (
                    rk.integrate_with_jacobian_avx2(&x, &u, 0.1).unwrap(),
                    rk.integrate_with_jacobian_portable(&x, &u, 0.1).unwrap(),
                );
                assert_eq!(
                    (fast.value, fast.a, fast.b),
                    (plain.value, plain.a, plain.b)
                );
                let (fast, plain) = (
                    rk.integrate_with_adjoint_avx2(&x, &u, 0.1, &lambda)
                        .unwrap(),
                    rk.integrate_with_adjoint_portable(&x, &u, 0.1, &lambda)
                        .unwrap(),
                );
                assert_eq!(
                    (fast.value, fast.x, fast.u),
                    (plain.value, plain.x, plain.u)
                );
            }
        }
    }
}
