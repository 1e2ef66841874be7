//! The extended Kalman filter.

use crate::common::{
    Estimate, check_pd_symmetric_factor, check_reading, check_spd, check_spd_verdict, symmetrize,
};
use crate::sparse::Pattern;
use crate::{Error, FilterSettings, FilterStats, Prior, UpdateOutcome};
use control_core::kernels::{gemm_acc, gemm_nt_acc, mul};
use control_core::{Linearize, MeasurementModel};
use nalgebra::{SMatrix, SVector};

/// The covariance's time update A P A^T + Q: A P, then (A P) A^T, whose lower triangle is
/// mirrored onto the upper (the result is symmetric; the upper triangle's sums differ from
/// the lower's only by rounding). The whole square product runs in full vector lanes; its
/// lower triangle alone, in ragged columns, took longer for half the flops (about a sixth
/// of the 13-state cycle). The lower triangle's values are the same sums in the same order
/// either way.
#[inline(always)]
fn propagate<const N: usize>(
    a: &SMatrix<f64, N, N>,
    p: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) -> SMatrix<f64, N, N> {
    let ap = mul(a, p);
    let mut out = *q;
    gemm_nt_acc(&mut out, 1.0, &ap, a);
    for j in 0..N {
        for i in (j + 1)..N {
            out[(j, i)] = out[(i, j)];
        }
    }
    out
}

/// The Joseph form (I - K H) P (I - K H)^T + K R K^T for a gain K of any accuracy,
/// expanded so that it costs O(N^2 NY) instead of O(N^3): with W = (I - K H) P =
/// P - K (P H^T)^T (P symmetric), it is W + (K R - W H^T) K^T. The second term is zero
/// for the exact optimal gain; in floating point it is the first-order correction for the
/// gain's rounding that the short form W lacks (the Joseph form's reason to be).
/// K R and W H^T run over R's and H's nonzero entries (`hp` is H's [`Pattern`]): the same
/// values as the dense products.
#[inline(always)]
fn joseph<const N: usize, const NY: usize>(
    p: &SMatrix<f64, N, N>,
    h: &SMatrix<f64, NY, N>,
    hp: &Pattern<NY, N>,
    r: &SMatrix<f64, NY, NY>,
    ph: &SMatrix<f64, N, NY>,
    k: &SMatrix<f64, N, NY>,
) -> SMatrix<f64, N, N> {
    let mut w = *p;
    gemm_nt_acc(&mut w, -1.0, k, ph);
    // K R as K (R^T)^T: the pattern of R^T's rows is that of R's columns.
    let rt = r.transpose();
    let mut g = SMatrix::<f64, N, NY>::zeros();
    Pattern::of(&rt).gemm_nt_acc(&mut g, 1.0, k, &rt);
    hp.gemm_nt_acc(&mut g, -1.0, &w, h);
    gemm_nt_acc(&mut w, 1.0, &g, k);
    w
}

/// An extended Kalman filter over a discrete model x(k+1) = F(x(k), u(k), k) + w,
/// w ~ N(0, Q), usually a continuous model discretised by [`control_core::Rk4`], whose
/// [`Linearize`] is the exact derivative of the RK4 map (no finite differences).
///
/// Predict: $`x \leftarrow F(x, u, k)`$, $`P \leftarrow A P A^\top + Q`$ with
/// $`A = \partial F / \partial x`$. Update with a reading $`y`$ of a
/// [`MeasurementModel`] $`h`$ (Jacobian $`H`$, noise $`R`$): innovation
/// $`r = y - h(x)`$ (the model's residual), $`S = H P H^\top + R`$, gain
/// $`K = P H^\top S^{-1}`$, and the Joseph form
/// ```math
/// P \leftarrow (I - K H) P (I - K H)^\top + K R K^\top
/// ```
/// which stays symmetric positive semidefinite whatever the rounding (the short form
/// $`(I - K H) P`$ does not). A reading whose normalised innovation squared
/// $`r^\top S^{-1} r`$ exceeds the chi-square gate ([`FilterSettings::gate_probability`])
/// is rejected and counted. Every call works on fixed-size matrices: nothing is allocated
/// after construction. A failed call (a model error, an indefinite matrix) leaves the
/// state and covariance as they were.
///
/// # Example
/// A cart whose position is measured, its velocity estimated:
/// ```
/// use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
/// use nalgebra::{Matrix1, Matrix2, SMatrix, SVector, Vector1, Vector2};
/// use state_estimation::{Ekf, FilterSettings, Prior};
/// struct Cart;
/// impl ContinuousDynamics<2, 1> for Cart {
///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
///         Ok(Vector2::new(x[1], u[0]))
///     }
/// }
/// impl ContinuousJacobian<2, 1> for Cart {}
/// struct Position;
/// impl MeasurementModel<2, 1> for Position {
///     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
///     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
/// }
/// let model = Rk4::new(Cart, 0.1, 1).unwrap();
/// let mut ekf = Ekf::from_prior(model, Prior::new(Vector2::zeros(), Matrix2::identity()), Matrix2::identity() * 1e-4,
///     FilterSettings::default()).unwrap();
/// // The cart moves at 1 m/s; the filter sees its position only.
/// for k in 1..=100 {
///     ekf.predict(&Vector1::zeros()).unwrap();
///     ekf.update(&Position, &Vector1::new(0.1 * k as f64)).unwrap();
/// }
/// assert!((ekf.state()[1] - 1.0).abs() < 0.05);
/// assert_eq!(ekf.stats().accepted, 100);
/// ```
#[derive(Debug, Clone)]
#[doc(alias = "Kalman")]
#[doc(alias = "kalman filter")]
#[doc(alias = "extended Kalman filter")]
pub struct Ekf<M, const NX: usize, const NU: usize> {
    model: M,
    e: Estimate<NX>,
    clones: Clones<NX>,
}

/// A snapshot of the estimate taken at the instant a delayed reading will describe (an
/// acoustic ping), returned by [`Ekf::snapshot`] and consumed by [`Ekf::update_delayed`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Snapshot {
    slot: usize,
    sample: usize,
}

impl Snapshot {
    /// The filter sample at which it was taken.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, Rk4};
    /// # use nalgebra::{Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart;
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?
    /// #     .with_delayed_slots(1);
    /// ekf.predict(&Vector1::zeros())?;
    /// let ping = ekf.snapshot()?;
    /// assert_eq!(ping.sample(), 1);                   // taken after one prediction
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn sample(&self) -> usize {
        self.sample
    }
}

/// Stochastic clones (Roumeliotis and Burdick, 2002): for each pending delayed reading,
/// the state at its instant kept in the filter as an augmented block, with its covariance
/// and its cross-covariances with the current state and with the other clones. Exact for
/// linear models (the same estimate as fusing the reading at its own time and
/// re-propagating); fixed-size blocks in buffers sized at construction.
#[derive(Debug, Clone)]
struct Clones<const NX: usize> {
    /// The clones' states (updated by every later reading, as augmented states are).
    x: Vec<SVector<f64, NX>>,
    /// cov(x_now, x_clone i).
    c: Vec<SMatrix<f64, NX, NX>>,
    /// cov(x_clone i, x_clone j), row-major over slots.
    d: Vec<SMatrix<f64, NX, NX>>,
    /// The sample each active clone was taken at.
    taken: Vec<Option<usize>>,
}

impl<const NX: usize> Clones<NX> {
    fn new(slots: usize) -> Self {
        Self {
            x: vec![SVector::zeros(); slots],
            c: vec![SMatrix::zeros(); slots],
            d: vec![SMatrix::zeros(); slots * slots],
            taken: vec![None; slots],
        }
    }

    fn slots(&self) -> usize {
        self.taken.len()
    }

    fn active(&self, i: usize) -> bool {
        self.taken[i].is_some()
    }

    /// Corrects every active clone for a fused reading, as the augmented filter does:
    /// x_i += K_i r and cov(x_i, x_j) -= K_i S K_j^T, with K_i = `gain(self, i)` (which must
    /// not read the blocks changed here: the caller's gains read the cross-covariances
    /// with the current state, or a consumed clone's row). The caller updates those
    /// cross-covariances itself.
    fn correct<const NY: usize>(
        &mut self,
        gain: impl Fn(&Self, usize) -> SMatrix<f64, NX, NY>,
        s: &SMatrix<f64, NY, NY>,
        r: &SVector<f64, NY>,
    ) {
        let n = self.slots();
        for i in 0..n {
            if !self.active(i) {
                continue;
            }
            let ki = gain(self, i);
            for j in 0..n {
                if self.active(j) {
                    let kj = gain(self, j);
                    self.d[i * n + j] -= ki * s * kj.transpose();
                }
            }
            self.x[i] += ki * r;
        }
    }
}

impl<M: Linearize<NX, NU>, const NX: usize, const NU: usize> Ekf<M, NX, NU> {
    /// A filter starting from `prior` (x0 and its covariance P0), with process noise `q`
    /// (per sample) and `settings`.
    ///
    /// # Errors
    /// A non-finite x0; P0 not symmetric positive definite; `q` not symmetric positive
    /// semidefinite; invalid settings.
    ///
    /// ```
    /// use control_core::{ContinuousDynamics, ContinuousJacobian, Error, Rk4};
    /// use nalgebra::{Matrix2, Vector1, Vector2};
    /// use state_estimation::{Ekf, FilterSettings, Prior};
    /// struct Cart;
    /// impl ContinuousDynamics<2, 1> for Cart {
    ///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    ///         Ok(Vector2::new(x[1], u[0]))
    ///     }
    /// }
    /// impl ContinuousJacobian<2, 1> for Cart {}
    /// // Position known to 1 m, velocity to 0.5 m/s; a small process noise per 0.1 s sample.
    /// let prior = Prior::new(Vector2::new(3.0, 0.0), Matrix2::new(1.0, 0.0, 0.0, 0.25));
    /// let ekf: Ekf<_, 2, 1> = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// assert_eq!(ekf.state()[0], 3.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_prior(
        model: M,
        prior: Prior<NX>,
        q: SMatrix<f64, NX, NX>,
        settings: FilterSettings,
    ) -> Result<Self, Error> {
        Ok(Self {
            model,
            e: Estimate::new(prior.state, prior.covariance, q, &settings)?,
            clones: Clones::new(0),
        })
    }

    /// A filter at `x0` with covariance `p0` and process noise `q` (five positional
    /// arguments; [`Ekf::from_prior`] names the initial estimate).
    ///
    /// # Errors
    /// As [`Ekf::from_prior`].
    #[deprecated(
        since = "0.1.0",
        note = "use `Ekf::from_prior(model, Prior::new(x0, p0), q, settings)`"
    )]
    pub fn new(
        model: M,
        x0: SVector<f64, NX>,
        p0: SMatrix<f64, NX, NX>,
        q: SMatrix<f64, NX, NX>,
        settings: FilterSettings,
    ) -> Result<Self, Error> {
        Self::from_prior(model, Prior::new(x0, p0), q, settings)
    }

    /// Room for `slots` delayed readings pending at once ([`Ekf::snapshot`]); allocated
    /// here, once. An acoustic fix at 1 Hz with 1 s latency needs 1 or 2.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// let mut ekf = ekf.with_delayed_slots(2);
    /// let a = ekf.snapshot()?;                        // two pings in flight
    /// let _b = ekf.snapshot()?;
    /// assert!(ekf.snapshot().is_err());               // no third slot: a typed error
    /// ekf.drop_snapshot(a)?;                          // a lost ping frees its slot
    /// assert!(ekf.snapshot().is_ok());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[must_use]
    pub fn with_delayed_slots(mut self, slots: usize) -> Self {
        self.clones = Clones::new(slots);
        self
    }

    /// Marks now as the instant a delayed reading will describe: the estimate is cloned
    /// into a free slot and tracked (with its correlations) until the reading arrives.
    ///
    /// # Errors
    /// [`Error::NoFreeSlot`] when every slot holds a pending reading (drop one, or build
    /// the filter with more slots).
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// let mut ekf = ekf.with_delayed_slots(1);
    /// let ping = ekf.snapshot()?;                     // the instant the fix describes
    /// assert_eq!(ping.sample(), 0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn snapshot(&mut self) -> Result<Snapshot, Error> {
        let n = self.clones.slots();
        let j = (0..n)
            .find(|&i| !self.clones.active(i))
            .ok_or(Error::NoFreeSlot { slots: n })?;
        self.clones.x[j] = self.e.x;
        self.clones.c[j] = self.e.p;
        self.clones.d[j * n + j] = self.e.p;
        for i in 0..n {
            if i == j || !self.clones.active(i) {
                continue;
            }
            // cov(x_i, x_j) = cov(x_i, x_now).
            self.clones.d[i * n + j] = self.clones.c[i].transpose();
            self.clones.d[j * n + i] = self.clones.c[i];
        }
        self.clones.taken[j] = Some(self.e.k);
        Ok(Snapshot {
            slot: j,
            sample: self.e.k,
        })
    }

    /// Forgets a snapshot whose reading will not come (a lost ping).
    ///
    /// # Errors
    /// [`Error::UnknownSnapshot`] for a snapshot already used or dropped.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// let mut ekf = ekf.with_delayed_slots(1);
    /// let ping = ekf.snapshot()?;
    /// ekf.drop_snapshot(ping)?;                       // its reply never came
    /// assert!(ekf.drop_snapshot(ping).is_err());      // and cannot be fused or dropped again
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn drop_snapshot(&mut self, snapshot: Snapshot) -> Result<(), Error> {
        self.check_snapshot(snapshot)?;
        self.clones.taken[snapshot.slot] = None;
        Ok(())
    }

    fn check_snapshot(&self, s: Snapshot) -> Result<(), Error> {
        match self.clones.taken.get(s.slot) {
            Some(Some(k)) if *k == s.sample => Ok(()),
            _ => Err(Error::UnknownSnapshot { sample: s.sample }),
        }
    }

    /// Fuses a reading `y` of `sensor` that describes the instant of `snapshot` (taken
    /// samples ago) into the current estimate, at its own time: the innovation is formed
    /// against the snapshot's state (itself corrected by every reading since), and the
    /// correction reaches the current state through their cross-covariance. Gated like
    /// [`Ekf::update`]; the snapshot is consumed either way (fused, gated, or an error past
    /// its checks of the reading).
    ///
    /// # Errors
    /// [`Error::UnknownSnapshot`]; as [`Ekf::update`].
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// // The cart at rest; a fix of position 0 taken now arrives three samples later.
    /// let mut ekf = ekf.with_delayed_slots(1);
    /// let ping = ekf.snapshot()?;
    /// for _ in 0..3 {
    ///     ekf.predict(&Vector1::zeros())?;
    /// }
    /// let before = ekf.covariance()[(0, 0)];
    /// ekf.update_delayed(ping, &Position, &Vector1::new(0.0))?; // fused at its own time
    /// assert!(ekf.covariance()[(0, 0)] < before);     // and it still informs the present
    /// assert_eq!(ekf.stats().accepted, 1);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn update_delayed<H, const NY: usize>(
        &mut self,
        snapshot: Snapshot,
        sensor: &H,
        y: &SVector<f64, NY>,
    ) -> Result<UpdateOutcome, Error>
    where
        H: MeasurementModel<NX, NY> + ?Sized,
    {
        self.check_snapshot(snapshot)?;
        check_reading(y)?;
        let r_noise = sensor.noise();
        check_spd_verdict("measurement noise R", &r_noise)?;
        let m = snapshot.slot;
        let n = self.clones.slots();
        let (predicted, h) = sensor.jacobian(&self.clones.x[m])?;
        let r = sensor.residual(y, &predicted);
        let mut s = h * self.clones.d[m * n + m] * h.transpose() + r_noise;
        symmetrize(&mut s);
        let chol = check_spd("innovation covariance S", &s)?;
        let nis = r.dot(&chol.solve(&r));
        self.clones.taken[m] = None;
        if let Some(rejected) = self.e.gate(nis, NY) {
            return Ok(rejected);
        }
        // Gains of the current state and of every other clone: cov(., x_m) H^T S^-1.
        let k = chol.solve(&(h * self.clones.c[m].transpose())).transpose();
        let outcome = self
            .e
            .accept(self.e.x + k * r, self.e.p - k * s * k.transpose(), nis)?;
        // cov(x_i, x_m) = D[i][m] = D[m][i]^T; row m (consumed) is not changed below.
        let gain = |c: &Clones<NX>, i: usize| chol.solve(&(h * c.d[m * n + i])).transpose();
        for i in 0..n {
            if self.clones.active(i) {
                let ki = gain(&self.clones, i);
                self.clones.c[i] -= k * s * ki.transpose();
            }
        }
        self.clones.correct(gain, &s, &r);
        Ok(outcome)
    }

    /// The time update over one sample with input `u`.
    ///
    /// # Errors
    /// The model's (outside its domain); a non-finite input; a covariance that is no longer
    /// finite.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// // One sample of 1 m/s^2 from rest: x = [0.005, 0.1], and the uncertainty grows.
    /// ekf.predict(&Vector1::new(1.0))?;
    /// assert!((ekf.state() - Vector2::new(0.005, 0.1)).amax() < 1e-12);
    /// assert!(ekf.covariance()[(0, 0)] > 1.0);
    /// assert!(ekf.predict(&Vector1::new(f64::NAN)).is_err()); // refused, estimate kept
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn predict(&mut self, u: &SVector<f64, NU>) -> Result<(), Error> {
        control_core::check_finite("filter input", u.as_slice())?;
        let lin = self.model.linearize(&self.e.x, u, self.e.k)?;
        // The dense algebra in its AVX2 build where the CPU has it (bit-identical).
        let p = control_core::with_avx2_fma(
            #[inline(always)]
            || propagate(&lin.a, &self.e.p, &self.e.q),
        );
        control_core::check_finite("predicted state", lin.value.as_slice())?;
        if let Some(i) = (!control_core::all_finite(p.as_slice()))
            .then(|| p.iter().position(|v| !v.is_finite()))
            .flatten()
        {
            return Err(Error::NotPositiveDefinite {
                what: "predicted covariance",
                detail: format!(": entry {i} is {}", p.as_slice()[i]),
            });
        }
        self.e.advance(lin.value, p);
        for i in 0..self.clones.slots() {
            if self.clones.active(i) {
                self.clones.c[i] = lin.a * self.clones.c[i];
            }
        }
        Ok(())
    }

    /// The measurement update with reading `y` of `sensor`.
    ///
    /// # Errors
    /// [`Error::NonFiniteMeasurement`]; the sensor's noise or the innovation covariance
    /// not positive definite; the updated covariance not positive definite; the sensor
    /// model's errors.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// let fused = ekf.update(&Position, &Vector1::new(0.3))?;
    /// assert!(fused.accepted());
    /// assert!((ekf.state()[0] - 0.3 / 1.01).abs() < 1e-12); // the Kalman gain P / (P + R)
    /// // A reading 100 m off is gated (chi-square at 99.99 %), counted, and changes nothing.
    /// let x = *ekf.state();
    /// assert!(!ekf.update(&Position, &Vector1::new(100.0))?.accepted());
    /// assert_eq!(*ekf.state(), x);
    /// assert_eq!((ekf.stats().accepted, ekf.stats().rejected), (1, 1));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn update<H, const NY: usize>(
        &mut self,
        sensor: &H,
        y: &SVector<f64, NY>,
    ) -> Result<UpdateOutcome, Error>
    where
        H: MeasurementModel<NX, NY> + ?Sized,
    {
        check_reading(y)?;
        let r_noise = sensor.noise();
        check_spd_verdict("measurement noise R", &r_noise)?;
        let (predicted, h) = sensor.jacobian(&self.e.x)?;
        let r = sensor.residual(y, &predicted);
        // H's products over its nonzero entries (a selection's are copies).
        let hp = Pattern::of(&h);
        let (ph, mut s) = control_core::with_avx2_fma(
            #[inline(always)]
            || {
                let mut ph = SMatrix::<f64, NX, NY>::zeros();
                hp.gemm_nt_acc(&mut ph, 1.0, &self.e.p, &h);
                let s = hp.mul(&h, &ph) + r_noise;
                (ph, s)
            },
        );
        symmetrize(&mut s);
        // S's factor and solves in the AVX2 build (bit-identical to nalgebra's).
        let chol = check_pd_symmetric_factor("innovation covariance S", &s)?;
        let nis = r.dot(&control_core::with_avx2_fma(
            #[inline(always)]
            || chol.solve(&r),
        ));
        if let Some(rejected) = self.e.gate(nis, NY) {
            return Ok(rejected);
        }
        // K = P H^T S^-1, i.e. K^T = S^-1 H P (S and P symmetric).
        let k = control_core::with_avx2_fma(
            #[inline(always)]
            || chol.solve(&ph.transpose()).transpose(),
        );
        let outcome = self.e.accept(
            self.e.x + k * r,
            control_core::with_avx2_fma(
                #[inline(always)]
                || joseph(&self.e.p, &h, &hp, &r_noise, &ph, &k),
            ),
            nis,
        )?;
        // The clones are augmented states: this reading corrects them too, through their
        // cross-covariance with the current state (gain cov(x_i, x) H^T S^-1).
        self.clones
            .correct(|c, i| chol.solve(&(h * c.c[i])).transpose(), &s, &r);
        let n = self.clones.slots();
        for i in 0..n {
            if self.clones.active(i) {
                // (I - K H) C_i without forming I - K H.
                let hc = hp.mul(&h, &self.clones.c[i]);
                gemm_acc(&mut self.clones.c[i], -1.0, &k, &hc);
            }
        }
        Ok(outcome)
    }

    /// The state estimate.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// assert_eq!(ekf.state(), &Vector2::zeros());     // the prior's mean before any reading
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.e.x
    }

    /// Its covariance.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// ekf.update(&Position, &Vector1::new(0.0))?;
    /// let p = ekf.covariance();
    /// assert!(p[(0, 0)] < 0.01);                      // below the fix's own variance
    /// assert_eq!(p[(0, 1)], p[(1, 0)]);                // kept symmetric
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn covariance(&self) -> &SMatrix<f64, NX, NX> {
        &self.e.p
    }

    /// Predictions, fused and rejected readings, the last NIS.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// ekf.predict(&Vector1::zeros())?;
    /// ekf.update(&Position, &Vector1::new(0.05))?;
    /// let stats = ekf.stats();
    /// assert_eq!((stats.predictions, stats.accepted, stats.rejected), (1, 1, 0));
    /// assert!(stats.last_nis >= 0.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn stats(&self) -> &FilterStats {
        &self.e.stats
    }

    /// Samples predicted so far (the model's time index).
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// for _ in 0..3 {
    ///     ekf.predict(&Vector1::zeros())?;
    /// }
    /// assert_eq!(ekf.sample(), 3);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn sample(&self) -> usize {
        self.e.k
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Replaces the estimate (a reset from an external fix).
    ///
    /// # Errors
    /// A non-finite state; a covariance that is not symmetric positive definite.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{Ekf, FilterSettings, Prior};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for Cart {}
    /// # struct Position; // a position fix with 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Position {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[0])) }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::zeros(), Matrix2::identity());
    /// # let mut ekf = Ekf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// ekf.reset(Vector2::new(12.0, 0.0), Matrix2::identity() * 0.04)?;
    /// assert_eq!(ekf.state()[0], 12.0);
    /// assert!(ekf.reset(Vector2::zeros(), -Matrix2::identity()).is_err()); // not a covariance
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn reset(&mut self, x: SVector<f64, NX>, p: SMatrix<f64, NX, NX>) -> Result<(), Error> {
        self.e.reset(x, p)
    }
}

#[cfg(test)]
mod tests {
    use super::{joseph, propagate};
    use crate::sparse::Pattern;
    use approx::assert_relative_eq;
    use nalgebra::SMatrix;

    /// A symmetric positive definite matrix from any square one: B B^T + n I.
    fn spd<const N: usize>(b: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
        b * b.transpose() + SMatrix::<f64, N, N>::identity() * N as f64
    }

    proptest::proptest! {
        #[test]
        fn the_time_update_is_a_p_a_transpose_plus_q(
            a in proptest::collection::vec(-2.0f64..2.0, 49),
            b in proptest::collection::vec(-1.0f64..1.0, 49),
            c in proptest::collection::vec(-1.0f64..1.0, 49),
        ) {
            let a = SMatrix::<f64, 7, 7>::from_column_slice(&a);
            let p = spd(&SMatrix::<f64, 7, 7>::from_column_slice(&b));
            let q = spd(&SMatrix::<f64, 7, 7>::from_column_slice(&c)) * 1e-3;
            let out = propagate(&a, &p, &q);
            assert_relative_eq!(out, a * p * a.transpose() + q, epsilon = 1e-10, max_relative = 1e-12);
            assert_eq!(out, out.transpose()); // exactly symmetric
        }

        #[test]
        fn the_expanded_joseph_form_equals_the_textbook_one_for_any_gain(
            b in proptest::collection::vec(-1.0f64..1.0, 49),
            h in proptest::collection::vec(-1.0f64..1.0, 21),
            rn in proptest::collection::vec(-1.0f64..1.0, 9),
            kerr in proptest::collection::vec(-0.3f64..0.3, 21),
        ) {
            let p = spd(&SMatrix::<f64, 7, 7>::from_column_slice(&b));
            let h = SMatrix::<f64, 3, 7>::from_column_slice(&h);
            let r = spd(&SMatrix::<f64, 3, 3>::from_column_slice(&rn));
            let ph = p * h.transpose();
            let s = h * ph + r;
            let optimal = ph * s.try_inverse().unwrap();
            // The optimal gain and a perturbed one: the Joseph form holds for both.
            for k in [optimal, optimal + SMatrix::<f64, 7, 3>::from_column_slice(&kerr)] {
                let i_kh = SMatrix::<f64, 7, 7>::identity() - k * h;
                let textbook = i_kh * p * i_kh.transpose() + k * r * k.transpose();
                assert_relative_eq!(joseph(&p, &h, &Pattern::of(&h), &r, &ph, &k), textbook, epsilon = 1e-9, max_relative = 1e-10);
            }
            // With the optimal gain it is the short form P - K S K^T.
            let short = p - optimal * s * optimal.transpose();
            assert_relative_eq!(joseph(&p, &h, &Pattern::of(&h), &r, &ph, &optimal), short, epsilon = 1e-9);
        }
    }
}
