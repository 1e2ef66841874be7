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
        })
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
