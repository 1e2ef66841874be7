//! The extended Kalman filter.

use crate::common::{Gates, check_psd, check_reading, check_spd, symmetrize};
use crate::{Error, FilterSettings, FilterStats, UpdateOutcome};
use control_core::{Linearize, MeasurementModel};
use nalgebra::{SMatrix, SVector};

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
/// use state_estimation::{Ekf, FilterSettings};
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
/// let mut ekf = Ekf::new(model, Vector2::zeros(), Matrix2::identity(), Matrix2::identity() * 1e-4,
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
pub struct Ekf<M, const NX: usize, const NU: usize> {
    model: M,
    x: SVector<f64, NX>,
    p: SMatrix<f64, NX, NX>,
    q: SMatrix<f64, NX, NX>,
    k: usize,
    gates: Gates,
    stats: FilterStats,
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
}

impl<M: Linearize<NX, NU>, const NX: usize, const NU: usize> Ekf<M, NX, NU> {
    /// A filter at `x0` with covariance `p0` and process noise `q` (per sample).
    ///
    /// # Errors
    /// A non-finite `x0`; `p0` not symmetric positive definite; `q` not symmetric positive
    /// semidefinite; invalid settings.
    pub fn new(
        model: M,
        x0: SVector<f64, NX>,
        p0: SMatrix<f64, NX, NX>,
        q: SMatrix<f64, NX, NX>,
        settings: FilterSettings,
    ) -> Result<Self, Error> {
        control_core::check_finite("initial state", x0.as_slice())?;
        check_spd("initial covariance P0", &p0)?;
        check_psd("process noise Q", &q)?;
        Ok(Self {
            model,
            x: x0,
            p: p0,
            q,
            k: 0,
            gates: Gates::new(&settings)?,
            stats: FilterStats::default(),
            clones: Clones::new(0),
        })
    }

    /// Room for `slots` delayed readings pending at once ([`Ekf::snapshot`]); allocated
    /// here, once. An acoustic fix at 1 Hz with 1 s latency needs 1 or 2.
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
    pub fn snapshot(&mut self) -> Result<Snapshot, Error> {
        let n = self.clones.slots();
        let j = (0..n)
            .find(|&i| !self.clones.active(i))
            .ok_or(Error::NoFreeSlot { slots: n })?;
        self.clones.x[j] = self.x;
        self.clones.c[j] = self.p;
        self.clones.d[j * n + j] = self.p;
        for i in 0..n {
            if i == j || !self.clones.active(i) {
                continue;
            }
            // cov(x_i, x_j) = cov(x_i, x_now).
            self.clones.d[i * n + j] = self.clones.c[i].transpose();
            self.clones.d[j * n + i] = self.clones.c[i];
        }
        self.clones.taken[j] = Some(self.k);
        Ok(Snapshot {
            slot: j,
            sample: self.k,
        })
    }

    /// Forgets a snapshot whose reading will not come (a lost ping).
    ///
    /// # Errors
    /// [`Error::UnknownSnapshot`] for a snapshot already used or dropped.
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
    /// [`Ekf::update`]; the snapshot is consumed either way.
    ///
    /// # Errors
    /// [`Error::UnknownSnapshot`]; as [`Ekf::update`].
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
        check_spd("measurement noise R", &r_noise)?;
        let m = snapshot.slot;
        let n = self.clones.slots();
        let (predicted, h) = sensor.jacobian(&self.clones.x[m])?;
        let r = sensor.residual(y, &predicted);
        let mut s = h * self.clones.d[m * n + m] * h.transpose() + r_noise;
        symmetrize(&mut s);
        let chol = check_spd("innovation covariance S", &s)?;
        let nis = r.dot(&chol.solve(&r));
        self.stats.last_nis = nis;
        let threshold = self.gates.threshold(NY);
        self.clones.taken[m] = None;
        if nis.is_nan() || nis > threshold {
            self.stats.rejected += 1;
            return Ok(UpdateOutcome::Rejected { nis, threshold });
        }
        // Gains of the current state and of every other clone: cov(., x_m) H^T S^-1.
        let k = chol.solve(&(h * self.clones.c[m].transpose())).transpose();
        let mut p = self.p - k * s * k.transpose();
        symmetrize(&mut p);
        check_spd("updated covariance", &p)?;
        let x = self.x + k * r;
        control_core::check_finite("updated state", x.as_slice())?;
        let gain = |c: &Clones<NX>, i: usize| {
            chol.solve(&(h * c.d[m * n + i])).transpose() // cov(x_i, x_m) = D[i][m] = D[m][i]^T
        };
        // Cross terms first, from the gains before any block changes.
        for i in 0..n {
            if !self.clones.active(i) {
                continue;
            }
            let ki = gain(&self.clones, i);
            for j in 0..n {
                if !self.clones.active(j) {
                    continue;
                }
                let kj = gain(&self.clones, j);
                self.clones.d[i * n + j] -= ki * s * kj.transpose();
            }
            self.clones.c[i] -= k * s * ki.transpose();
            self.clones.x[i] += ki * r;
        }
        self.x = x;
        self.p = p;
        self.stats.accepted += 1;
        Ok(UpdateOutcome::Accepted { nis })
    }

    /// The time update over one sample with input `u`.
    ///
    /// # Errors
    /// The model's (outside its domain); a non-finite input; a covariance that is no longer
    /// finite.
    pub fn predict(&mut self, u: &SVector<f64, NU>) -> Result<(), Error> {
        control_core::check_finite("filter input", u.as_slice())?;
        let lin = self.model.linearize(&self.x, u, self.k)?;
        let mut p = lin.a * self.p * lin.a.transpose() + self.q;
        symmetrize(&mut p);
        control_core::check_finite("predicted state", lin.value.as_slice())?;
        if let Some(i) = p.iter().position(|v| !v.is_finite()) {
            return Err(Error::NotPositiveDefinite {
                what: "predicted covariance",
                detail: format!(": entry {i} is {}", p.as_slice()[i]),
            });
        }
        self.x = lin.value;
        self.p = p;
        for i in 0..self.clones.slots() {
            if self.clones.active(i) {
                self.clones.c[i] = lin.a * self.clones.c[i];
            }
        }
        self.k += 1;
        self.stats.predictions += 1;
        Ok(())
    }

    /// The measurement update with reading `y` of `sensor`.
    ///
    /// # Errors
    /// [`Error::NonFiniteMeasurement`]; the sensor's noise or the innovation covariance
    /// not positive definite; the updated covariance not positive definite; the sensor
    /// model's errors.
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
        check_spd("measurement noise R", &r_noise)?;
        let (predicted, h) = sensor.jacobian(&self.x)?;
        let r = sensor.residual(y, &predicted);
        let ph = self.p * h.transpose();
        let mut s = h * ph + r_noise;
        symmetrize(&mut s);
        let chol = check_spd("innovation covariance S", &s)?;
        let nis = r.dot(&chol.solve(&r));
        self.stats.last_nis = nis;
        let threshold = self.gates.threshold(NY);
        if nis.is_nan() || nis > threshold {
            self.stats.rejected += 1;
            return Ok(UpdateOutcome::Rejected { nis, threshold });
        }
        // K = P H^T S^-1, i.e. K^T = S^-1 H P (S and P symmetric).
        let k = chol.solve(&ph.transpose()).transpose();
        let i_kh = SMatrix::<f64, NX, NX>::identity() - k * h;
        let mut p = i_kh * self.p * i_kh.transpose() + k * r_noise * k.transpose();
        symmetrize(&mut p);
        check_spd("updated covariance", &p)?;
        let x = self.x + k * r;
        control_core::check_finite("updated state", x.as_slice())?;
        // The clones are augmented states: this reading corrects them too, through their
        // cross-covariance with the current state (gain cov(x_i, x) H^T S^-1).
        let n = self.clones.slots();
        let gain = |c: &Clones<NX>, i: usize| chol.solve(&(h * c.c[i])).transpose();
        for i in 0..n {
            if !self.clones.active(i) {
                continue;
            }
            let ki = gain(&self.clones, i);
            for j in 0..n {
                if !self.clones.active(j) {
                    continue;
                }
                let kj = gain(&self.clones, j);
                self.clones.d[i * n + j] -= ki * s * kj.transpose();
            }
            self.clones.x[i] += ki * r;
        }
        for i in 0..n {
            if self.clones.active(i) {
                self.clones.c[i] = i_kh * self.clones.c[i];
            }
        }
        self.x = x;
        self.p = p;
        self.stats.accepted += 1;
        Ok(UpdateOutcome::Accepted { nis })
    }

    /// The state estimate.
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.x
    }

    /// Its covariance.
    pub fn covariance(&self) -> &SMatrix<f64, NX, NX> {
        &self.p
    }

    /// Predictions, fused and rejected readings, the last NIS.
    pub fn stats(&self) -> &FilterStats {
        &self.stats
    }

    /// Samples predicted so far (the model's time index).
    pub fn sample(&self) -> usize {
        self.k
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Replaces the estimate (a reset from an external fix).
    ///
    /// # Errors
    /// A non-finite state; a covariance that is not symmetric positive definite.
    pub fn reset(&mut self, x: SVector<f64, NX>, p: SMatrix<f64, NX, NX>) -> Result<(), Error> {
        control_core::check_finite("reset state", x.as_slice())?;
        check_spd("reset covariance", &p)?;
        self.x = x;
        self.p = p;
        Ok(())
    }
}
